//! Safe missions over terrain that breaks smooth models: a 100 m vertical step, a notch and a
//! spire, written as an ESRI ASCII grid and run through the whole pipeline. Every waypoint and
//! every point of every flown path (take-off column, legs, raised legs, detours) is re-checked
//! here against the terrain *function* itself, by brute force, independently of the library's
//! clearance code.

use std::path::{Path, PathBuf};

use terraplan::experiment::Config;
use terraplan::experiment::results::Summary;
use terraplan::experiment::run::FlightFile;

const SPACING: f64 = 2.0;
const SIZE: f64 = 600.0;
const CLEARANCE: f64 = 30.0;
const RADIUS: f64 = 10.0;

/// The terrain, made to break a smooth model's normals: flat at 0 m in the west, then a moat
/// sloping down at 30° towards a vertical cliff at x = 262 m (from −53 m to +100 m); a notch
/// 20 m wide and 60 m deep across the high side at y ∈ [440, 460]; a spire 90 m tall, 6 m
/// across, at (170, 170). Cell centres fall at 83.3, 170, 256.7, … m, so one column of cells
/// has its centre on the moat 5 m from the cliff (its point normal leans into the cliff) and one
/// cell has the spire at its centre.
fn height(x: f64, y: f64) -> f64 {
    let mut z = if x >= 262.0 {
        100.0
    } else if x >= 170.0 {
        -(30.0f64.to_radians().tan()) * (x - 170.0)
    } else {
        0.0
    };
    if x >= 262.0 && (440.0..=460.0).contains(&y) {
        z -= 60.0;
    }
    if (x - 170.0).abs() <= 3.0 && (y - 170.0).abs() <= 3.0 {
        z = 90.0;
    }
    z
}

fn write_grid(dir: &Path) -> PathBuf {
    let n = (SIZE / SPACING) as usize + 1;
    let mut s = format!("ncols {n}\nnrows {n}\nxllcenter 0\nyllcenter 0\ncellsize {SPACING}\nnodata_value -9999\n");
    for r in 0..n {
        let y = (n - 1 - r) as f64 * SPACING; // rows from the north edge
        let row: Vec<String> = (0..n).map(|c| format!("{}", height(c as f64 * SPACING, y))).collect();
        s.push_str(&row.join(" "));
        s.push('\n');
    }
    let p = dir.join("cliff.asc");
    std::fs::write(&p, s).unwrap();
    p
}

/// The highest grid sample within `RADIUS` of (x, y), or at a corner of its grid cell, straight
/// from the terrain function.
fn highest(x: f64, y: f64) -> f64 {
    let mut hi = f64::NEG_INFINITY;
    let (i0, i1) = (((x - RADIUS) / SPACING).floor() as i64, ((x + RADIUS) / SPACING).ceil() as i64);
    let (j0, j1) = (((y - RADIUS) / SPACING).floor() as i64, ((y + RADIUS) / SPACING).ceil() as i64);
    for j in j0..=j1 {
        for i in i0..=i1 {
            let (px, py) = (i as f64 * SPACING, j as f64 * SPACING);
            let corner = (px - x).abs() < SPACING && (py - y).abs() < SPACING;
            if (px - x).hypot(py - y) <= RADIUS || corner {
                hi = hi.max(height(px, py));
            }
        }
    }
    hi
}

fn config(dir: &Path, grid: &Path, extra_mission: &str, safety: &str) -> Config {
    let text = format!(
        r#"
name = "cliff"
variants = ["minsum-vertical", "minsum-normal"]
# The bicubic interpolant of the grid, not the NURBS fit: the clearance code never looks at the
# model, and fitting a vertical step takes about 100 s (issue 17).
surface = "bicubic"
[terrain]
source = "file"
path = "{}"
[aoi]
x_min = 40.0
y_min = 40.0
x_max = 560.0
y_max = 560.0
[mission]
altitude_m = 100.0
overlap = 0.4
{extra_mission}
[fleet]
uavs = 3
speed_mps = 8.0
endurance_s = 1200.0
takeoff = [100.0, 300.0]
[safety]
min_clearance_m = {CLEARANCE}
safety_radius_m = {RADIUS}
{safety}
[solver]
time_limit_s = 10.0
threads = 1
"#,
        grid.display()
    );
    let p = dir.join("cliff.toml");
    std::fs::write(&p, text).unwrap();
    Config::load(&p).unwrap()
}

/// Re-checks a finished run: every waypoint, and every path point at 0.5 m steps.
fn assert_clear(out: &Path) -> (usize, f64) {
    let summary = Summary::load(out).unwrap();
    let mut checked = 0;
    let mut lowest = f64::INFINITY;
    for v in &summary.variants {
        assert!(v.row.checked, "{}: checker failed", v.row.variant);
        let flight: FlightFile =
            serde_json::from_str(&std::fs::read_to_string(out.join(format!("flight_{}.json", v.row.variant))).unwrap())
                .unwrap();
        assert_eq!(flight.routes.len(), v.routes.len());
        for r in &flight.routes {
            for w in r.path.windows(2) {
                let (a, b) = (w[0], w[1]);
                let l = (b[0] - a[0]).hypot(b[1] - a[1]).max((b[2] - a[2]).abs());
                let k = (l / 0.5).ceil().max(1.0) as usize;
                for t in 0..=k {
                    let f = t as f64 / k as f64;
                    let p = [a[0] + f * (b[0] - a[0]), a[1] + f * (b[1] - a[1]), a[2] + f * (b[2] - a[2])];
                    let c = p[2] - highest(p[0], p[1]);
                    lowest = lowest.min(c);
                    assert!(c >= CLEARANCE - 1e-6, "{} UAV {}: clearance {c:.2} m at {p:?}", v.row.variant, r.uav);
                    checked += 1;
                }
            }
        }
    }
    (checked, lowest)
}

#[test]
fn cliff_notch_and_spire_keep_the_clearance_in_both_views() {
    let dir = tempfile::tempdir().unwrap();
    let grid = write_grid(dir.path());
    let cfg = config(dir.path(), &grid, "", "");
    let out = dir.path().join("out");
    let summary = terraplan::experiment::run(&cfg, &dir.path().join("cliff.toml"), Some(&out)).unwrap();
    let (points, lowest) = assert_clear(&out);
    assert!(points > 10_000, "{points}");
    assert!(lowest < CLEARANCE + 5.0, "something flew near the clearance: {lowest}");
    let safety = summary.safety.expect("safety summary");
    // The six vertical waypoints on the moat 5 m from the cliff's foot are lifted to the clearance
    // above the cliff top; legs over the cliff are raised.
    let vertical = safety.views.iter().find(|v| v.view == "vertical").unwrap();
    assert_eq!(vertical.repairs.len(), 6, "{:?}", vertical.repairs);
    for r in &vertical.repairs {
        assert!((r.from[0] - 256.67).abs() < 0.1 && (r.to[2] - (100.0 + CLEARANCE)).abs() < 1e-6, "{r:?}");
    }
    assert!(vertical.raised_legs > 0);
    // The cell normal of the cells holding the cliff leans away from it, steeply (the cliff
    // dominates the cell's plane), and 100 m along it falls short of the plateau behind: those
    // waypoints are lifted along their rays, never left low.
    let normal = safety.views.iter().find(|v| v.view == "normal").unwrap();
    for r in &normal.repairs {
        assert!(r.from[0] < 256.0 && r.to[0] < r.from[0] && r.clearance_after_m >= CLEARANCE - 1e-9, "{r:?}");
    }
    for v in &summary.variants {
        for r in &v.routes {
            let c = r.min_clearance_m.expect("clearance recorded");
            assert!(c >= CLEARANCE - 1e-6);
            assert!(r.endurance_used_of_usable.unwrap() <= 1.0 + 1e-9);
        }
    }
}

#[test]
fn the_papers_point_normal_is_repaired_by_name_or_refused() {
    let dir = tempfile::tempdir().unwrap();
    let grid = write_grid(dir.path());
    let cfg = config(dir.path(), &grid, "view_normal = \"point\"", "");
    let out = dir.path().join("out");
    let summary = terraplan::experiment::run(&cfg, &dir.path().join("cliff.toml"), Some(&out)).unwrap();
    assert_clear(&out);
    let normal = summary.safety.unwrap().views.into_iter().find(|v| v.view == "normal").unwrap();
    // The point normal on the moat leans into the cliff: the waypoint 100 m along it sits 63 m
    // inside the rock, and is lifted along its ray.
    assert_eq!(normal.repairs.len(), 6, "{:?}", normal.repairs);
    assert!(normal.repairs.iter().all(|r| r.clearance_before_m.is_some_and(|c| c < -60.0)));
    for r in &normal.repairs {
        assert!(r.clearance_after_m >= CLEARANCE - 1e-9);
        assert!(r.clearance_before_m.is_none_or(|c| c < CLEARANCE));
    }
    // With repairs off the same mission is refused, naming a waypoint and the clearance.
    let cfg = config(dir.path(), &grid, "view_normal = \"point\"", "on_violation = \"refuse\"");
    let e = terraplan::experiment::run(&cfg, &dir.path().join("cliff.toml"), Some(&dir.path().join("out2")))
        .unwrap_err()
        .to_string();
    assert!(e.contains("waypoint") && e.contains("min_clearance_m"), "{e}");
    assert!(!dir.path().join("out2").exists(), "a refused run leaves no output");
}

#[test]
fn cells_over_nodata_are_dropped_and_listed() {
    let dir = tempfile::tempdir().unwrap();
    let grid = write_grid(dir.path());
    // blank a 150 m square of the grid as nodata
    let text = std::fs::read_to_string(&grid).unwrap();
    let mut lines: Vec<String> = text.lines().map(String::from).collect();
    let n = (SIZE / SPACING) as usize + 1;
    for r in 0..n {
        let y = (n - 1 - r) as f64 * SPACING;
        if (380.0..=530.0).contains(&y) {
            let row: Vec<String> = (0..n)
                .map(|c| {
                    let x = c as f64 * SPACING;
                    if (60.0..=210.0).contains(&x) { "-9999".to_string() } else { format!("{}", height(x, y)) }
                })
                .collect();
            lines[6 + r] = row.join(" ");
        }
    }
    std::fs::write(&grid, lines.join("\n")).unwrap();
    // gaps are not filled here: the void's own edge is what no point may come near
    let cfg = config(dir.path(), &grid, "", "fill_gaps_m = 0.0");
    let out = dir.path().join("out");
    let summary = terraplan::experiment::run(&cfg, &dir.path().join("cliff.toml"), Some(&out)).unwrap();
    assert_clear(&out);
    // no flown point has the void within its safety radius
    for v in &summary.variants {
        let flight: FlightFile =
            serde_json::from_str(&std::fs::read_to_string(out.join(format!("flight_{}.json", v.row.variant))).unwrap())
                .unwrap();
        for r in &flight.routes {
            for w in r.path.windows(2) {
                for t in 0..=200 {
                    let f = t as f64 / 200.0;
                    let (x, y) = (w[0][0] + f * (w[1][0] - w[0][0]), w[0][1] + f * (w[1][1] - w[0][1]));
                    let dx = (60.0 - x).max(x - 210.0).max(0.0);
                    let dy = (380.0 - y).max(y - 530.0).max(0.0);
                    assert!(
                        dx.hypot(dy) > RADIUS,
                        "{} UAV {} flies over the void at ({x:.1}, {y:.1})",
                        v.row.variant,
                        r.uav
                    );
                }
            }
        }
    }
    let safety = summary.safety.unwrap();
    assert!(safety.unknown_nodes > 5000, "{}", safety.unknown_nodes);
    for v in &safety.views {
        assert!(!v.dropped.is_empty(), "{} view kept cells over nodata", v.view);
        assert!(v.dropped.iter().all(|d| d.reason.contains("unknown")));
    }
}

/// Forested LiDAR (autzen_trim.laz, with buildings and trees): the DTM from the ground TIN and
/// the DSM of the highest returns are written as GeoTIFFs, and every flown point keeps the
/// clearance over the DSM read back from that file, by brute force: the mission flies over the
/// trees and roofs, not through them.
#[test]
fn a_lidar_mission_clears_the_dsm_it_writes() {
    let laz = Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/data/las/autzen_trim.laz");
    if !laz.is_file() {
        eprintln!("skipped: {} is absent (outside this workplace)", laz.display());
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let text = format!(
        r#"
name = "autzen"
variants = ["minsum-vertical", "minsum-normal"]
[terrain]
source = "file"
path = "{}"
[terrain.read]
cell_m = 2.0
max_void_fraction = 0.6
[mission]
altitude_m = 60.0
[fleet]
uavs = 2
speed_mps = 6.0
endurance_s = 900.0
[safety]
min_clearance_m = {CLEARANCE}
safety_radius_m = {RADIUS}
[solver]
time_limit_s = 10.0
threads = 1
"#,
        laz.display()
    );
    let p = dir.path().join("autzen.toml");
    std::fs::write(&p, text).unwrap();
    let cfg = Config::load(&p).unwrap();
    let out = dir.path().join("out");
    let summary = terraplan::experiment::run(&cfg, &p, Some(&out)).unwrap();
    assert!(summary.safety.as_ref().unwrap().dsm);
    assert!(out.join("plots/dsm_above_dtm.png").is_file());
    let read = |name: &str| {
        let ds = gdal::Dataset::open(out.join(name)).unwrap();
        let (w, h) = ds.raster_size();
        let gt = ds.geo_transform().unwrap();
        let band = ds.rasterband(1).unwrap();
        let nodata = band.no_data_value().unwrap();
        let v: Vec<f64> = band.read_as::<f64>((0, 0), (w, h), (w, h), None).unwrap().data().to_vec();
        (w, h, gt, v.into_iter().map(|x| if x == nodata { f64::NAN } else { x }).collect::<Vec<f64>>())
    };
    let (w, h, gt, dsm) = read("dsm.tif");
    let (_, _, gt2, dtm) = read("dtm.tif");
    assert_eq!(gt, gt2);
    let trees = (0..dsm.len()).filter(|&k| dsm[k] > dtm[k] + 5.0).count();
    assert!(trees > 500, "{trees} pixels with returns 5 m above the ground");
    assert!((0..dsm.len()).all(|k| !(dsm[k] < dtm[k] - 1e-3)), "DSM below the DTM");
    // The files are in the run's frame: here the LAS's projected CRS in feet, local metres being
    // (E − e0, N − n0) · unit. Pixel centres in local metres, then brute force over them.
    let mission: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("mission.json")).unwrap()).unwrap();
    let pr = &mission["georef"]["projection"];
    let (e0, n0, unit) = (pr["e0"].as_f64().unwrap(), pr["n0"].as_f64().unwrap(), pr["unit_m"].as_f64().unwrap());
    let centre = |col: usize, row: usize| {
        ((gt[0] + (col as f64 + 0.5) * gt[1] - e0) * unit, (gt[3] + (row as f64 + 0.5) * gt[5] - n0) * unit)
    };
    let mut checked = 0;
    for v in &summary.variants {
        assert!(v.row.checked, "{}", v.row.variant);
        let flight: FlightFile =
            serde_json::from_str(&std::fs::read_to_string(out.join(format!("flight_{}.json", v.row.variant))).unwrap())
                .unwrap();
        for r in &flight.routes {
            let body = if r.takeoff_column { &r.path[1..r.path.len() - 1] } else { &r.path[..] };
            for seg in body.windows(2) {
                for t in 0..=100 {
                    let f = t as f64 / 100.0;
                    let q: Vec<f64> = (0..3).map(|k| seg[0][k] + f * (seg[1][k] - seg[0][k])).collect();
                    let mut hi = f64::NEG_INFINITY;
                    for row in 0..h {
                        for col in 0..w {
                            let (px, py) = centre(col, row);
                            if (px - q[0]).hypot(py - q[1]) <= RADIUS {
                                let k = row * w + col;
                                hi = hi.max(dsm[k]).max(dtm[k]);
                            }
                        }
                    }
                    if hi.is_finite() {
                        checked += 1;
                        assert!(
                            q[2] - hi >= CLEARANCE - 1e-3,
                            "{} UAV {}: {:.2} m over the DSM at {q:?}",
                            v.row.variant,
                            r.uav,
                            q[2] - hi
                        );
                    }
                }
            }
        }
    }
    assert!(checked > 1000, "{checked} points checked");
}
