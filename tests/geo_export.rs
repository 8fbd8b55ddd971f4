//! Ground-station exports, parsed back and checked against the loaders' rules: QGroundControl
//! `.plan`, Mission Planner `QGC WPL 110`, KML and GeoJSON.

use std::path::Path;

use serde_json::Value;
use terraplan::export::geo::{GeoRef, VerticalDatum, geoid_undulation};
use terraplan::export::mission::{
    ExportFormat, ExportOptions, Firmware, MissionRoute, check_qgc_plan, check_wpl, export_mission, export_mission_with,
};
use terraplan::mission::waypoints::{View, Waypoint};
use terraplan::terrain::Rect;

const CELL: f64 = 130.0;

/// A 4 × 3 cell grid south-west of the origin, one waypoint per cell: 150 m above ground,
/// tilted views with varied headings.
fn scene() -> (Vec<Rect>, Vec<Waypoint>) {
    let mut cells = Vec::new();
    let mut wps = Vec::new();
    for row in 0..3 {
        for col in 0..4 {
            let id = row * 4 + col;
            let (x0, y0) = (-300.0 + col as f64 * CELL, -200.0 + row as f64 * CELL);
            cells.push(Rect::new(x0, y0, x0 + CELL, y0 + CELL).unwrap());
            let (cx, cy) = (x0 + CELL / 2.0, y0 + CELL / 2.0);
            let g = 40.0 + 5.0 * id as f64;
            let heading = (id as f64 * 37.0) % 360.0;
            let pitch = -90.0 + (id % 4) as f64 * 5.0;
            wps.push(Waypoint {
                id,
                col,
                row,
                ground: [cx, cy, g],
                position: [cx + 3.0, cy - 2.0, g + 149.0],
                view: View::Normal,
                pitch_deg: pitch,
                heading_deg: heading,
            });
        }
    }
    (cells, wps)
}

fn routes(wps: &[Waypoint]) -> Vec<MissionRoute> {
    vec![
        MissionRoute { uav: 0, waypoints: vec![wps[0], wps[1], wps[5], wps[4], wps[8], wps[9]] },
        MissionRoute { uav: 1, waypoints: vec![wps[2], wps[3], wps[7], wps[6], wps[10], wps[11]] },
        MissionRoute { uav: 2, waypoints: vec![] },
    ]
}

const DEPOT: [f64; 3] = [-300.0, -200.0, 180.0];
const TAKEOFF_GROUND: f64 = 30.0;

fn point_loma() -> GeoRef {
    GeoRef::local_tm(32.71, -117.24, VerticalDatum::Egm96).unwrap()
}

fn read_json(p: &Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(p).unwrap()).unwrap()
}

#[test]
fn qgc_plan_follows_the_loader_rules() {
    let dir = tempfile::tempdir().unwrap();
    let g = point_loma();
    let (cells, wps) = scene();
    let rs = routes(&wps);
    let files = export_mission(dir.path(), &g, DEPOT, TAKEOFF_GROUND, &rs, Some(&cells), ExportFormat::Qgc).unwrap();
    // One file per UAV with a route; the UAV that stays home gets none.
    let names: Vec<String> = files.iter().map(|p| p.file_name().unwrap().to_string_lossy().to_string()).collect();
    assert_eq!(names, ["uav0.plan", "uav1.plan"]);
    for (f, r) in files.iter().zip(&rs) {
        let v = read_json(f);
        check_qgc_plan(&v).unwrap();
        assert_eq!(v["fileType"], "Plan");
        assert_eq!(v["version"], 1);
        assert_eq!(v["groundStation"], "QGroundControl");
        let m = &v["mission"];
        assert_eq!(m["version"], 2);
        assert_eq!(m["firmwareType"], 12);
        assert_eq!(m["vehicleType"], 2);
        assert_eq!(m["cruiseSpeed"], 8.0);
        assert!(v["geoFence"].is_object() && v["rallyPoints"].is_object());
        let home = m["plannedHomePosition"].as_array().unwrap();
        let (hlat, hlon) = g.to_geographic(DEPOT[0], DEPOT[1]);
        assert!((home[0].as_f64().unwrap() - hlat).abs() < 1e-9 && (home[1].as_f64().unwrap() - hlon).abs() < 1e-9);
        assert_eq!(home[2].as_f64().unwrap(), TAKEOFF_GROUND);
        let items = m["items"].as_array().unwrap();
        let n = r.waypoints.len();
        assert_eq!(items.len(), 1 + 3 * n + 1);
        let cmds: Vec<u64> = items.iter().map(|i| i["command"].as_u64().unwrap()).collect();
        assert_eq!(cmds[0], 22);
        assert_eq!(*cmds.last().unwrap(), 20);
        for (k, it) in items.iter().enumerate() {
            assert_eq!(it["type"], "SimpleItem");
            assert_eq!(it["params"].as_array().unwrap().len(), 7);
            assert_eq!(it["doJumpId"].as_u64().unwrap(), k as u64 + 1);
            assert_eq!(it["autoContinue"], true);
        }
        // Take-off climbs to the depot's altitude AMSL.
        assert_eq!(items[0]["frame"], 0);
        assert_eq!(items[0]["params"][6].as_f64().unwrap(), DEPOT[2]);
        for (k, w) in r.waypoints.iter().enumerate() {
            let (nav, gim, cap) = (&items[1 + 3 * k], &items[2 + 3 * k], &items[3 + 3 * k]);
            assert_eq!(
                (nav["command"].as_u64(), gim["command"].as_u64(), cap["command"].as_u64()),
                (Some(16), Some(1000), Some(2000))
            );
            // NAV_WAYPOINT: MAV_FRAME_GLOBAL, AMSL = the EGM96 height of the position.
            assert_eq!(nav["frame"], 0);
            let (lat, lon) = g.to_geographic(w.position[0], w.position[1]);
            let p = nav["params"].as_array().unwrap();
            assert!((p[4].as_f64().unwrap() - lat).abs() < 1e-10 && (p[5].as_f64().unwrap() - lon).abs() < 1e-10);
            assert!((p[6].as_f64().unwrap() - w.position[2]).abs() < 1e-9);
            assert!(p[3].is_null(), "yaw NaN is written as null");
            // Gimbal: pitch as planned, yaw = true heading (grid convergence < 0.01° this close to the origin).
            let gp = gim["params"].as_array().unwrap();
            assert_eq!(gp[0].as_f64().unwrap(), w.pitch_deg);
            let yaw = gp[1].as_f64().unwrap().rem_euclid(360.0);
            let dyaw = (yaw - w.heading_deg + 540.0).rem_euclid(360.0) - 180.0;
            assert!(dyaw.abs() < 0.01, "yaw {yaw} vs heading {}", w.heading_deg);
            assert!(gp[1].as_f64().unwrap() > -180.0 && gp[1].as_f64().unwrap() <= 180.0);
            assert_eq!(gp[4].as_f64().unwrap(), 16.0, "GIMBAL_MANAGER_FLAGS_YAW_LOCK");
            // One image per waypoint.
            let cp = cap["params"].as_array().unwrap();
            assert_eq!(cp[2].as_f64().unwrap(), 1.0);
            assert_eq!(cp[3].as_f64().unwrap(), (k + 1) as f64);
        }
        let meta = &v["terraplan"];
        assert!(meta["vertical_datum"].as_str().unwrap().contains("EGM96"));
        assert!(meta["altitude_reference"].as_str().unwrap().contains("AMSL"));
        assert!(meta["crs"].as_str().unwrap().contains("transverse Mercator"));
        assert_eq!(meta["synthetic"], false);
    }
    // ArduPilot firmware and options.
    let o = ExportOptions { firmware: Firmware::ArduPilot, gimbal: false, ..Default::default() };
    let files = export_mission_with(dir.path(), &g, DEPOT, TAKEOFF_GROUND, &rs, None, ExportFormat::Qgc, &o).unwrap();
    let v = read_json(&files[0]);
    assert_eq!(v["mission"]["firmwareType"], 3);
    assert_eq!(v["mission"]["items"].as_array().unwrap().len(), 1 + 2 * 6 + 1);
}

#[test]
fn the_plan_checker_rejects_what_qgroundcontrol_rejects() {
    let dir = tempfile::tempdir().unwrap();
    let (cells, wps) = scene();
    let files = export_mission(
        dir.path(),
        &point_loma(),
        DEPOT,
        TAKEOFF_GROUND,
        &routes(&wps),
        Some(&cells),
        ExportFormat::Qgc,
    )
    .unwrap();
    let good = read_json(&files[0]);
    let mut v = good.clone();
    v["mission"]["items"][1]["params"].as_array_mut().unwrap().pop();
    assert!(check_qgc_plan(&v).unwrap_err().contains("exactly 7"));
    let mut v = good.clone();
    v["fileType"] = "Mission".into();
    assert!(check_qgc_plan(&v).is_err());
    let mut v = good.clone();
    v["mission"].as_object_mut().unwrap().remove("plannedHomePosition");
    assert!(check_qgc_plan(&v).is_err());
    let mut v = good.clone();
    v["mission"].as_object_mut().unwrap().remove("firmwareType");
    assert!(check_qgc_plan(&v).is_err());
    let mut v = good;
    v["mission"]["items"][1]["params"][4] = 123.0.into();
    assert!(check_qgc_plan(&v).unwrap_err().contains("latitude"));
}

#[test]
fn wpl_has_twelve_fields_and_a_home_line() {
    let dir = tempfile::tempdir().unwrap();
    let g = point_loma();
    let (cells, wps) = scene();
    let rs = routes(&wps);
    let files = export_mission(dir.path(), &g, DEPOT, TAKEOFF_GROUND, &rs, Some(&cells), ExportFormat::Wpl).unwrap();
    let names: Vec<String> = files.iter().map(|p| p.file_name().unwrap().to_string_lossy().to_string()).collect();
    assert_eq!(names, ["uav0.waypoints", "uav0.waypoints.json", "uav1.waypoints", "uav1.waypoints.json"]);
    let text = std::fs::read_to_string(&files[0]).unwrap();
    check_wpl(&text).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    assert_eq!(lines[0], "QGC WPL 110");
    // home + take-off + 3 per waypoint + RTL
    assert_eq!(lines.len(), 1 + 1 + 1 + 3 * 6 + 1);
    for (k, l) in lines[1..].iter().enumerate() {
        let f: Vec<&str> = l.split('\t').collect();
        assert_eq!(f.len(), 12, "line {k}: {l}");
        assert_eq!(f[0].parse::<usize>().unwrap(), k);
    }
    let home: Vec<f64> = lines[1].split('\t').map(|x| x.parse().unwrap()).collect();
    assert_eq!((home[1], home[2], home[3]), (1.0, 0.0, 16.0));
    assert!((home[10] - TAKEOFF_GROUND).abs() < 1e-3);
    let w0 = &rs[0].waypoints[0];
    let (lat, lon) = g.to_geographic(w0.position[0], w0.position[1]);
    let nav: Vec<f64> = lines[3].split('\t').map(|x| x.parse().unwrap()).collect();
    assert_eq!(nav[3], 16.0);
    assert!((nav[8] - lat).abs() < 1e-8 && (nav[9] - lon).abs() < 1e-8 && (nav[10] - w0.position[2]).abs() < 1e-3);
    let gim: Vec<f64> = lines[4].split('\t').map(|x| x.parse().unwrap()).collect();
    assert_eq!((gim[3], gim[4]), (1000.0, w0.pitch_deg));
    let cap: Vec<f64> = lines[5].split('\t').map(|x| x.parse().unwrap()).collect();
    assert_eq!((cap[3], cap[6]), (2000.0, 1.0));
    assert!(lines.last().unwrap().split('\t').nth(3) == Some("20"));
    let side = read_json(&files[1]);
    assert!(side["terraplan"]["vertical_datum"].as_str().unwrap().contains("EGM96"));
    // The checker catches a short line and a missing header.
    assert!(check_wpl(&text.replacen("\t1\n", "\n", 1)).unwrap_err().contains("12"));
    assert!(check_wpl(&text.replacen("QGC WPL 110", "QGC WPL 100", 1)).is_err());
}

#[test]
fn kml_and_geojson_carry_cells_routes_and_datums() {
    let dir = tempfile::tempdir().unwrap();
    let g = point_loma();
    let (cells, wps) = scene();
    let rs = routes(&wps);
    let files = export_mission(dir.path(), &g, DEPOT, TAKEOFF_GROUND, &rs, Some(&cells), ExportFormat::Kml).unwrap();
    let names: Vec<String> = files.iter().map(|p| p.file_name().unwrap().to_string_lossy().to_string()).collect();
    assert_eq!(names, ["uav0.kml", "uav1.kml", "mission.kml"]);
    let kml = std::fs::read_to_string(&files[0]).unwrap();
    assert!(kml.starts_with("<?xml") && kml.contains("<kml xmlns=\"http://www.opengis.net/kml/2.2\">"));
    assert_eq!(kml.matches("<Placemark>").count(), kml.matches("</Placemark>").count());
    // UAV 0: its 6 cells, one route, the depot, 6 waypoints.
    assert_eq!(kml.matches("<Polygon>").count(), 6);
    assert_eq!(kml.matches("<LineString>").count(), 1);
    assert_eq!(kml.matches("<Point>").count(), 7);
    assert!(kml.contains("EGM96") && kml.contains("absolute"));
    let line = kml.split("<LineString>").nth(1).unwrap();
    let coords = line.split("<coordinates>").nth(1).unwrap().split("</coordinates>").next().unwrap();
    let pts: Vec<Vec<f64>> =
        coords.split_whitespace().map(|c| c.split(',').map(|x| x.parse().unwrap()).collect()).collect();
    assert_eq!(pts.len(), 6 + 2);
    assert_eq!(pts[0], pts[7], "the route starts and ends at the depot");
    assert!((pts[0][2] - DEPOT[2]).abs() < 0.01, "KML altitude is AMSL");
    let (lat, lon) = g.to_geographic(rs[0].waypoints[0].position[0], rs[0].waypoints[0].position[1]);
    assert!((pts[1][0] - lon).abs() < 1e-7 && (pts[1][1] - lat).abs() < 1e-7);
    let all = std::fs::read_to_string(&files[2]).unwrap();
    assert_eq!(all.matches("<Polygon>").count(), 12);
    assert_eq!(all.matches("<LineString>").count(), 2);

    let files =
        export_mission(dir.path(), &g, DEPOT, TAKEOFF_GROUND, &rs, Some(&cells), ExportFormat::GeoJson).unwrap();
    assert_eq!(files.len(), 3);
    let v = read_json(&files[1]);
    assert_eq!(v["type"], "FeatureCollection");
    assert!(v["terraplan"]["altitude_reference"].as_str().unwrap().contains("ellipsoid"));
    let feats = v["features"].as_array().unwrap();
    let kinds = |k: &str| feats.iter().filter(|f| f["properties"]["kind"] == k).count();
    assert_eq!((kinds("cell"), kinds("route"), kinds("depot"), kinds("waypoint")), (6, 1, 1, 6));
    let n = geoid_undulation(32.71, -117.24);
    assert!((-38.0..-32.0).contains(&n), "N = {n}");
    for f in feats {
        assert_eq!(f["type"], "Feature");
        let geom = &f["geometry"];
        match geom["type"].as_str().unwrap() {
            "Polygon" => {
                let ring = geom["coordinates"][0].as_array().unwrap();
                assert_eq!(ring.len(), 5);
                assert_eq!(ring[0], ring[4], "closed ring");
            }
            "LineString" => assert_eq!(geom["coordinates"].as_array().unwrap().len(), 8),
            "Point" => {
                let c = geom["coordinates"].as_array().unwrap();
                let (lon, lat, h) = (c[0].as_f64().unwrap(), c[1].as_f64().unwrap(), c[2].as_f64().unwrap());
                assert!((32.69..32.73).contains(&lat) && (-117.26..-117.22).contains(&lon));
                let amsl = f["properties"]["amsl_m"].as_f64().unwrap();
                // RFC 7946 heights are ellipsoidal: h = H + N.
                assert!((h - (amsl + geoid_undulation(lat, lon))).abs() < 0.01, "{h} vs {amsl}");
                assert!((h - amsl - n).abs() < 0.5);
            }
            other => panic!("unexpected geometry {other}"),
        }
    }
}

#[test]
fn synthetic_terrains_export_at_the_documented_placeholder() {
    let dir = tempfile::tempdir().unwrap();
    let g = GeoRef::synthetic_default();
    let (cells, wps) = scene();
    let rs = routes(&wps);
    for fmt in ExportFormat::ALL {
        let files = export_mission(dir.path(), &g, DEPOT, TAKEOFF_GROUND, &rs, Some(&cells), fmt).unwrap();
        assert!(!files.is_empty());
        for f in &files {
            if f.extension().is_some_and(|e| e == "waypoints") {
                continue; // WPL text has no room for metadata: its .waypoints.json sidecar says it.
            }
            let s = std::fs::read_to_string(f).unwrap();
            assert!(s.contains("SYNTHETIC"), "{} does not say the terrain is synthetic", f.display());
        }
    }
    let v = read_json(&dir.path().join("uav0.plan"));
    check_qgc_plan(&v).unwrap();
    assert_eq!(v["terraplan"]["synthetic"], true);
    let home = v["mission"]["plannedHomePosition"].as_array().unwrap();
    assert!((home[0].as_f64().unwrap() - 1.0).abs() < 0.01 && (home[1].as_f64().unwrap() - 1.0).abs() < 0.01);
    check_wpl(&std::fs::read_to_string(dir.path().join("uav1.waypoints")).unwrap()).unwrap();
}

#[test]
fn projected_georef_headings_include_grid_convergence() {
    // A Lambert frame in Oregon far from the central meridian (−120.5°): grid north is rotated.
    let (proj, name) = terraplan::export::geo::epsg_definition(2992).unwrap();
    let g = GeoRef::projected(&proj, Some(2992), &name, 637_000.0, 851_000.0, VerticalDatum::Unknown).unwrap();
    let gamma = g.grid_convergence_deg(0.0, 0.0).unwrap();
    // γ = n·(λ − λ0) with n = sin of a latitude between the standard parallels: ≈ −1.8°.
    assert!((gamma + 1.8).abs() < 0.2, "γ = {gamma}");
    let (_, wps) = scene();
    let dir = tempfile::tempdir().unwrap();
    let rs = vec![MissionRoute { uav: 3, waypoints: wps[..2].to_vec() }];
    let files = export_mission(dir.path(), &g, DEPOT, TAKEOFF_GROUND, &rs, None, ExportFormat::Qgc).unwrap();
    let v = read_json(&files[0]);
    assert!(files[0].ends_with("uav3.plan"));
    let yaw = v["mission"]["items"][2]["params"][1].as_f64().unwrap();
    let want = (wps[0].heading_deg + g.grid_convergence_deg(wps[0].position[0], wps[0].position[1]).unwrap())
        .rem_euclid(360.0);
    assert!(((yaw.rem_euclid(360.0) - want + 540.0).rem_euclid(360.0) - 180.0).abs() < 1e-6);
}

#[test]
fn bad_export_input_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let g = point_loma();
    let (_, mut wps) = scene();
    let e = export_mission(dir.path(), &g, [0.0, 0.0, 10.0], 30.0, &routes(&wps), None, ExportFormat::Qgc).unwrap_err();
    assert!(e.to_string().contains("below the take-off"), "{e}");
    let twice = vec![
        MissionRoute { uav: 1, waypoints: wps[..1].to_vec() },
        MissionRoute { uav: 1, waypoints: wps[1..2].to_vec() },
    ];
    let e = export_mission(dir.path(), &g, DEPOT, TAKEOFF_GROUND, &twice, None, ExportFormat::Kml).unwrap_err();
    assert!(e.to_string().contains("two routes"), "{e}");
    wps[3].position[2] = f64::NAN;
    let e = export_mission(dir.path(), &g, DEPOT, TAKEOFF_GROUND, &routes(&wps), None, ExportFormat::Wpl).unwrap_err();
    assert!(e.to_string().contains("waypoint 3"), "{e}");
    assert_eq!("qgc".parse::<ExportFormat>().unwrap(), ExportFormat::Qgc);
    assert_eq!("GeoJSON".parse::<ExportFormat>().unwrap(), ExportFormat::GeoJson);
    assert!("shp".parse::<ExportFormat>().unwrap_err().to_string().contains("qgc, wpl, kml or geojson"));
    assert_eq!(serde_json::to_string(&ExportFormat::GeoJson).unwrap(), "\"geojson\"");
    assert_eq!(serde_json::from_str::<ExportFormat>("\"wpl\"").unwrap(), ExportFormat::Wpl);
}

/// Real terrain in, flyable mission out: the Point Loma window, an AOI given in lat/lon, normal
/// view waypoints 150 m off the ground, three UAVs, every format.
#[test]
fn point_loma_end_to_end() {
    use terraplan::mission::waypoints::{CellGrid, depot, scanning_waypoints};
    use terraplan::terrain::readers::{GeoWindow, ReadOptions, read_terrain};
    use terraplan::terrain::{GridSampler, Surface};
    let src = Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../shared/data/srtm/N32W118.hgt.zip"));
    if !src.exists() {
        println!("SKIPPED: {} not found", src.display());
        return;
    }
    let win = GeoWindow { lat_min: 32.66, lat_max: 32.76, lon_min: -117.26, lon_max: -117.22 };
    let t = read_terrain(src, &ReadOptions { window: Some(win), ..Default::default() }).unwrap();
    let g = t.georef.clone().unwrap();
    let sampler = GridSampler::new(t.grid.clone());
    // The AOI over the ridge, in degrees.
    let aoi =
        g.window_to_local(&GeoWindow { lat_min: 32.68, lat_max: 32.69, lon_min: -117.250, lon_max: -117.235 }).unwrap();
    let cells = CellGrid::cover(aoi, [130.0, 130.0]).unwrap();
    let wps = scanning_waypoints(&sampler, &cells, 150.0, View::Normal).unwrap();
    let (tx, ty) = g.to_local(32.685, -117.24);
    let dep = depot(&sampler, [tx, ty], 150.0).unwrap();
    let ground = sampler.height(tx, ty);
    let rects: Vec<Rect> = (0..cells.rows)
        .flat_map(|r| (0..cells.cols).map(move |c| (c, r)))
        .map(|(c, r)| cells.cell_rect(c, r))
        .collect();
    let per = wps.len().div_ceil(3);
    let rs: Vec<MissionRoute> =
        wps.chunks(per).enumerate().map(|(k, c)| MissionRoute { uav: k + 1, waypoints: c.to_vec() }).collect();
    let dir = tempfile::tempdir().unwrap();
    for fmt in ExportFormat::ALL {
        export_mission(dir.path(), &g, dep, ground, &rs, Some(&rects), fmt).unwrap();
    }
    let mut seen = 0;
    for r in &rs {
        let v = read_json(&dir.path().join(format!("uav{}.plan", r.uav)));
        check_qgc_plan(&v).unwrap();
        check_wpl(&std::fs::read_to_string(dir.path().join(format!("uav{}.waypoints", r.uav))).unwrap()).unwrap();
        let items = v["mission"]["items"].as_array().unwrap();
        for (k, w) in r.waypoints.iter().enumerate() {
            let p = items[1 + 3 * k]["params"].as_array().unwrap();
            let (lat, lon, alt) = (p[4].as_f64().unwrap(), p[5].as_f64().unwrap(), p[6].as_f64().unwrap());
            // AMSL altitude = EGM96 ground under the camera's target + the stand-off along the normal.
            assert!((alt - w.position[2]).abs() < 1e-9);
            assert!(alt > 140.0 && alt < 127.0 + 151.0, "alt {alt}"); // sea (0 m) to the ridge
            // The UAV is 150 m from its cell centre on the ground.
            let (x, y) = g.to_local(lat, lon);
            let d = ((x - w.ground[0]).powi(2) + (y - w.ground[1]).powi(2) + (alt - w.ground[2]).powi(2)).sqrt();
            assert!((d - 150.0).abs() < 0.01, "stand-off {d}");
            assert!((32.67..32.70).contains(&lat) && (-117.26..-117.225).contains(&lon));
            seen += 1;
        }
    }
    assert_eq!(seen, wps.len());
    let overview = read_json(&dir.path().join("mission.geojson"));
    let feats = overview["features"].as_array().unwrap();
    assert_eq!(feats.iter().filter(|f| f["properties"]["kind"] == "cell").count(), cells.len());
    assert_eq!(feats.iter().filter(|f| f["properties"]["kind"] == "route").count(), 3);
    println!("{} cells, {} waypoints, depot {:.1} m AMSL over ground {:.1} m", cells.len(), wps.len(), dep[2], ground);
}
