//! Polygon AOIs as survey teams draw them: a diagonal strip keeps only the cells inside it, on
//! synthetic and real (SRTM) terrain, from inline vertices or GeoJSON/KML files; bad polygons are
//! refused naming the key.

use std::path::{Path, PathBuf};

use terraplan::experiment::Config;
use terraplan::experiment::results::Summary;

fn data(rel: &str) -> Option<PathBuf> {
    let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/data").join(rel);
    if p.is_file() {
        Some(p)
    } else {
        eprintln!("skipped: {} is absent (outside this workplace)", p.display());
        None
    }
}

const SYNTHETIC: &str = r#"
name = "strip"
variants = ["minsum-vertical"]
surface = "bicubic"
[terrain]
source = "synthetic"
kind = "coastal"
width_m = 1400.0
height_m = 1400.0
points_per_side = 141
seed = 3
[mission]
altitude_m = 100.0
overlap = 0.4
[fleet]
uavs = 4
speed_mps = 8.0
endurance_s = 1500.0
takeoff = [700.0, 700.0]
[solver]
time_limit_s = 5.0
threads = 1
"#;

/// Runs `text` (a config) from `dir`; the summary, or the error message.
fn run(dir: &Path, text: &str) -> Result<Summary, String> {
    let p = dir.join("c.toml");
    std::fs::write(&p, text).unwrap();
    let cfg = Config::load(&p).map_err(|e| e.to_string())?;
    terraplan::experiment::run(&cfg, &p, Some(&dir.join("out"))).map_err(|e| e.to_string())
}

/// The diagonal strip from (100, 0)–(300, 0) to (1400, 1100)–(1400, 1300), about 200 m wide.
fn strip() -> Vec<[f64; 2]> {
    vec![[100.0, 0.0], [300.0, 0.0], [1400.0, 1100.0], [1400.0, 1300.0]]
}

fn inside_strip(x: f64, y: f64) -> bool {
    // between the lines y = x − 300 and y = x − 100
    y >= x - 300.0 && y <= x - 100.0
}

#[test]
fn a_diagonal_strip_keeps_only_the_cells_inside() {
    let dir = tempfile::tempdir().unwrap();
    let poly: Vec<String> = strip().iter().map(|p| format!("[{}, {}]", p[0], p[1])).collect();
    let text = format!("{SYNTHETIC}[aoi]\npolygon_local = [{}]\n", poly.join(", "));
    let s = run(dir.path(), &text).unwrap();
    let wps = terraplan::experiment::results::load_waypoints(&dir.path().join("out"), "vertical").unwrap();
    assert!(wps.len() >= 8, "{} cells kept", wps.len());
    for w in &wps {
        assert!(
            inside_strip(w.x, w.y) || inside_strip(w.x + 25.0, w.y) || inside_strip(w.x, w.y - 25.0),
            "cell at ({}, {})",
            w.x,
            w.y
        );
    }
    let safety = s.safety.unwrap();
    let v = &safety.views[0];
    let outside = v.dropped.iter().filter(|d| d.reason.contains("outside the AOI polygon")).count();
    assert!(outside > wps.len(), "{outside} dropped for {} kept", wps.len());
    assert_eq!(v.waypoints + v.dropped.len(), s.cells[0] * s.cells[1]);
    // the plot marks them and the preview carries the polygon
    let prev = terraplan::experiment::results::TerrainPreview::load(&dir.path().join("out")).unwrap();
    assert_eq!(prev.dropped.len(), v.dropped.len());
    assert_eq!(prev.polygon[0].len(), 4);
    // a stricter coverage keeps fewer cells
    let dir2 = tempfile::tempdir().unwrap();
    let s2 = run(dir2.path(), &format!("{text}min_cell_coverage = 0.95\n")).unwrap();
    assert!(s2.safety.unwrap().views[0].waypoints < wps.len());
}

#[test]
fn bad_polygons_are_refused_by_key_and_value() {
    let dir = tempfile::tempdir().unwrap();
    for (aoi, words) in [
        (
            "polygon_local = [[0.0, 0.0], [500.0, 500.0], [500.0, 0.0], [0.0, 500.0]]",
            vec!["aoi.polygon_local", "intersects itself"],
        ),
        ("polygon_local = [[0.0, 0.0], [500.0, 500.0]]", vec!["aoi.polygon_local", "at least 3"]),
        ("polygon_local = []", vec!["aoi.polygon_local", "at least 3"]),
        (
            "polygon_local = [[100.0, 100.0], [3000.0, 100.0], [3000.0, 900.0]]",
            vec!["aoi.polygon_local", "outside the terrain"],
        ),
        ("polygon = [[32.7, -117.2], [32.8, -117.2], [32.8, -117.1]]", vec!["aoi.polygon", "no georeference"]),
        ("polygon_file = \"nowhere.geojson\"", vec!["aoi.polygon_file", "no georeference"]),
        (
            "x_min = 0.0\ny_min = 0.0\nx_max = 100.0\ny_max = 100.0\npolygon_local = [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0]]",
            vec!["aoi", "more than one"],
        ),
        (
            "polygon_local = [[100.0, 100.0], [900.0, 100.0], [900.0, 900.0]]\nmin_cell_coverage = 1.5",
            vec!["aoi.min_cell_coverage", "[0, 1]"],
        ),
    ] {
        let e = run(dir.path(), &format!("{SYNTHETIC}[aoi]\n{aoi}\n")).unwrap_err();
        for w in &words {
            assert!(e.contains(w), "{aoi}: {e}");
        }
        assert!(!dir.path().join("out").exists(), "{aoi}: output left behind");
    }
}

/// Point Loma (SRTM 1″): a strip drawn diagonally across the peninsula, as GeoJSON and as KML,
/// keeps only the cells inside it; both files give the same cells.
#[test]
fn a_strip_on_the_srtm_tile_from_geojson_and_kml() {
    let Some(tile) = data("srtm/N32W118.hgt.zip") else { return };
    let ring = [[-117.2500, 32.6800], [-117.2440, 32.6800], [-117.2300, 32.6980], [-117.2360, 32.6980]];
    let dir = tempfile::tempdir().unwrap();
    let closed: Vec<[f64; 2]> = ring.iter().chain(std::iter::once(&ring[0])).copied().collect();
    let gj = serde_json::json!({"type": "Feature", "properties": {}, "geometry": {"type": "Polygon", "coordinates": [closed]}});
    std::fs::write(dir.path().join("strip.geojson"), gj.to_string()).unwrap();
    let coords: Vec<String> = closed.iter().map(|p| format!("{},{},0", p[0], p[1])).collect();
    std::fs::write(
        dir.path().join("strip.kml"),
        format!(
            "<?xml version=\"1.0\"?><kml xmlns=\"http://www.opengis.net/kml/2.2\"><Placemark><Polygon><outerBoundaryIs>\
             <LinearRing><coordinates>{}</coordinates></LinearRing></outerBoundaryIs></Polygon></Placemark></kml>",
            coords.join(" ")
        ),
    )
    .unwrap();
    let mut kept = Vec::new();
    for file in ["strip.geojson", "strip.kml"] {
        let text = format!(
            r#"
name = "pl_strip"
variants = ["minsum-vertical"]
[terrain]
source = "file"
path = "{}"
[terrain.read]
cell_m = 15.0
window = {{ lat_min = 32.67, lat_max = 32.71, lon_min = -117.262, lon_max = -117.225 }}
[aoi]
polygon_file = "{file}"
[fit]
tolerance_m = 2.0
[mission]
altitude_m = 100.0
[fleet]
uavs = 4
speed_mps = 8.0
endurance_s = 1500.0
[solver]
time_limit_s = 5.0
threads = 1
"#,
            tile.display()
        );
        let s = run(dir.path(), &text).unwrap_or_else(|e| panic!("{file}: {e}"));
        let v = &s.safety.as_ref().unwrap().views[0];
        assert!(v.dropped.iter().any(|d| d.reason.contains("outside the AOI polygon")), "{file}");
        let wps = terraplan::experiment::results::load_waypoints(&dir.path().join("out"), "vertical").unwrap();
        kept.push(wps.iter().map(|w| w.id).collect::<Vec<_>>());
        std::fs::remove_dir_all(dir.path().join("out")).unwrap();
    }
    assert!(kept[0].len() >= 6, "{:?}", kept[0]);
    assert_eq!(kept[0], kept[1], "GeoJSON and KML give the same cells");
}

/// Whether segment a–b enters the axis-aligned box (brute force at 0.5 m steps).
fn crosses_box(a: [f64; 3], b: [f64; 3], bx: [f64; 4]) -> bool {
    let l = (b[0] - a[0]).hypot(b[1] - a[1]);
    let k = (l / 0.5).ceil().max(1.0) as usize;
    (0..=k).any(|t| {
        let f = t as f64 / k as f64;
        let (x, y) = (a[0] + f * (b[0] - a[0]), a[1] + f * (b[1] - a[1]));
        x > bx[0] && x < bx[2] && y > bx[1] && y < bx[3]
    })
}

/// A no-fly box across the middle of the area: no waypoint in it, every flown leg goes around it
/// (the straight line between the cells on either side would cross it), and the plot draws it.
#[test]
fn a_no_fly_box_forces_a_detour() {
    let dir = tempfile::tempdir().unwrap();
    let bx = [500.0, 200.0, 900.0, 1200.0];
    let text = format!(
        "{SYNTHETIC}[aoi]\nx_min = 100.0\ny_min = 300.0\nx_max = 1300.0\ny_max = 1100.0\n\
         [[no_fly]]\nname = \"stadium\"\npolygon_local = [[{0}, {1}], [{2}, {1}], [{2}, {3}], [{0}, {3}]]\n",
        bx[0], bx[1], bx[2], bx[3]
    )
    .replace("takeoff = [700.0, 700.0]", "takeoff = [300.0, 700.0]");
    let s = run(dir.path(), &text).unwrap();
    let out = dir.path().join("out");
    let v = &s.safety.as_ref().unwrap().views[0];
    assert!(v.dropped.iter().any(|d| d.reason.contains("no-fly zone stadium")), "{:?}", v.dropped);
    assert!(v.detour_legs > 0, "legs across the box are flown around it");
    let wps = terraplan::experiment::results::load_waypoints(&out, "vertical").unwrap();
    assert!(wps.iter().any(|w| w.x > bx[2]) && wps.iter().any(|w| w.x < bx[0]), "cells on both sides are flown");
    assert!(
        wps.iter().all(|w| !(w.x > bx[0] - 10.0 && w.x < bx[2] + 10.0 && w.y > bx[1] - 10.0 && w.y < bx[3] + 10.0))
    );
    let flight: terraplan::experiment::run::FlightFile =
        serde_json::from_str(&std::fs::read_to_string(out.join("flight_minsum-vertical.json")).unwrap()).unwrap();
    for r in &flight.routes {
        for w in r.path.windows(2) {
            assert!(!crosses_box(w[0], w[1], bx), "UAV {} crosses the zone: {:?} → {:?}", r.uav, w[0], w[1]);
        }
    }
    assert!(s.variants[0].row.checked);
    let prev = terraplan::experiment::results::TerrainPreview::load(&out).unwrap();
    assert_eq!(prev.no_fly.len(), 1);
}

/// The independent check rejects a leg that crosses a zone, whatever the planner did.
#[test]
fn the_checker_rejects_a_leg_across_a_no_fly_zone() {
    use terraplan::mission::area::Polygon;
    use terraplan::mission::clearance::{Envelope, RawTerrain, SafetySettings};
    use terraplan::mission::flight::{LegPlan, verify_route};
    let g = terraplan::terrain::GridCloud::new(101, 101, 0.0, 0.0, 10.0, 10.0, vec![0.0; 101 * 101]).unwrap();
    let raw = RawTerrain::new(&g, &vec![true; g.len()], None).unwrap();
    let s = SafetySettings::default();
    let env = Envelope::new(&raw, s.safety_radius_m);
    let nodes = vec![[200.0, 500.0, 100.0], [800.0, 500.0, 100.0]];
    // planned without the zone: straight across
    let plan = LegPlan::new(&env, nodes, &s, 1e9).unwrap();
    let zone =
        Polygon::new(vec![[450.0, 300.0], [550.0, 300.0], [550.0, 700.0], [450.0, 700.0]], vec![], "no_fly").unwrap();
    let f = verify_route(&raw, &plan, 1, &[1], &s, [200.0, 500.0, 0.0], 0.0, 1200.0, &[("box".into(), zone.clone())]);
    assert!(f.violations.iter().any(|v| v.contains("crosses no-fly zone box")), "{:?}", f.violations);
    // planned with it: around, and accepted
    let routed = 2;
    let mut nodes = vec![[200.0, 500.0, 100.0], [800.0, 500.0, 100.0]];
    nodes.extend(zone.corner_points(s.safety_radius_m).into_iter().map(|c| [c[0], c[1], 100.0]));
    let plan = LegPlan::with_zones(&env, nodes, routed, std::slice::from_ref(&zone), &s, 1e9).unwrap();
    assert!(plan.forbidden.contains(&(0, 1)));
    let len = 2.0 * plan.length_m[1];
    let f = verify_route(&raw, &plan, 1, &[1], &s, [200.0, 500.0, 0.0], 0.0, len, &[("box".into(), zone)]);
    assert!(f.violations.is_empty(), "{:?}", f.violations);
    assert!(len > 1200.0 + 1.0);
}

/// Without an `[aoi]`, the area is the data's extent less the clearance check's reach: on flat,
/// complete data no cell is dropped at the edge (the whole extent lost its outer ring of cells,
/// over "unknown ground" beyond the data). An AOI reaching beyond the data is refused with the
/// data's extent.
#[test]
fn without_an_aoi_the_edge_cells_are_kept_and_an_aoi_beyond_the_data_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let asc = dir.path().join("flat.asc");
    let mut text = String::from("ncols 61\nnrows 61\nxllcenter 0\nyllcenter 0\ncellsize 5\n");
    for _ in 0..61 {
        text.push_str(&vec!["10"; 61].join(" "));
        text.push('\n');
    }
    std::fs::write(&asc, text).unwrap();
    let base = format!(
        "name = \"flat\"\nvariants = [\"minsum-vertical\"]\nsurface = \"bicubic\"\n[terrain]\nsource = \"file\"\npath = \
         \"{}\"\n[mission]\naltitude_m = 40.0\noverlap = 0.4\n[fleet]\nuavs = 2\nspeed_mps = 8.0\nendurance_s = \
         1500.0\n[solver]\ntime_limit_s = 5.0\nthreads = 1\n",
        asc.display()
    );
    let s = run(dir.path(), &base).unwrap();
    let v = &s.safety.unwrap().views[0];
    assert!(v.dropped.is_empty(), "{:?}", v.dropped);
    assert!(v.waypoints >= 25, "{} waypoints", v.waypoints);
    let e = run(dir.path(), &format!("{base}[aoi]\nx_min = 100.0\ny_min = 100.0\nx_max = 400.0\ny_max = 250.0\n"))
        .unwrap_err();
    assert!(e.contains("aoi") && e.contains("reaches outside the terrain's extent") && e.contains("300.0"), "{e}");
}
