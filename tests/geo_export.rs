//! Ground-station exports, parsed back and checked against the loaders' rules: QGroundControl
//! `.plan`, Mission Planner `QGC WPL 110`, KML (validated against OGC's schema with xmllint) and
//! GeoJSON; and exports of saved runs, validated before anything is written.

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
        MissionRoute { uav: 0, waypoints: vec![wps[0], wps[1], wps[5], wps[4], wps[8], wps[9]], vias: Vec::new() },
        MissionRoute { uav: 1, waypoints: vec![wps[2], wps[3], wps[7], wps[6], wps[10], wps[11]], vias: Vec::new() },
        MissionRoute { uav: 2, waypoints: vec![], vias: Vec::new() },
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

/// OGC's KML 2.2 schema, vendored with the schemas it imports (see tests/data/kml-schema/README.md).
fn kml_schema() -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/kml-schema/ogckml22.xsd")
}

/// Validates a KML file against `ogckml22.xsd` with xmllint; panics with xmllint's report.
fn assert_kml_valid(file: &Path) {
    let out = match std::process::Command::new("xmllint")
        .args(["--noout", "--nonet", "--schema"])
        .arg(kml_schema())
        .arg(file)
        .output()
    {
        Ok(o) => o,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
            panic!("xmllint not found: run scripts/setup-system.sh (it installs libxml2-utils) to validate KML")
        }
        Err(e) => panic!("running xmllint: {e}"),
    };
    assert!(
        out.status.success(),
        "{} does not validate against ogckml22.xsd:\n{}",
        file.display(),
        String::from_utf8_lossy(&out.stderr)
    );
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
        // take-off, speed, 4 per waypoint (waypoint, gimbal, delay, capture), back over the
        // depot, RTL
        assert_eq!(items.len(), 1 + 1 + 4 * n + 1 + 1);
        let cmds: Vec<u64> = items.iter().map(|i| i["command"].as_u64().unwrap()).collect();
        assert_eq!(cmds[0], 22);
        assert_eq!(*cmds.last().unwrap(), 20);
        // DO_CHANGE_SPEED right after take-off: ground speed (1), the cruise speed, throttle unchanged.
        assert_eq!(cmds[1], 178);
        let sp: Vec<f64> = items[1]["params"].as_array().unwrap().iter().map(|p| p.as_f64().unwrap()).collect();
        assert_eq!(sp, [1.0, 8.0, -1.0, 0.0, 0.0, 0.0, 0.0]);
        assert_eq!(items[1]["frame"], 2);
        // Take-off keeps its heading: yaw null, not 0 (north).
        assert!(items[0]["params"][3].is_null());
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
            let (nav, gim, delay, cap) = (&items[2 + 4 * k], &items[3 + 4 * k], &items[4 + 4 * k], &items[5 + 4 * k]);
            assert_eq!(
                (nav["command"].as_u64(), gim["command"].as_u64(), delay["command"].as_u64(), cap["command"].as_u64()),
                (Some(16), Some(1000), Some(93), Some(2000))
            );
            // The vehicle holds 2 s at the waypoint, then 2 s for the gimbal to settle.
            assert_eq!(nav["params"][0].as_f64().unwrap(), 2.0, "hold time");
            assert_eq!(delay["params"][0].as_f64().unwrap(), 2.0, "gimbal settle delay");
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
            assert_eq!(gp[4].as_f64().unwrap(), 28.0, "GIMBAL_MANAGER_FLAGS ROLL_LOCK | PITCH_LOCK | YAW_LOCK");
            assert_eq!(gp[6].as_f64().unwrap(), 0.0, "gimbal device 0: the primary/all");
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
    check_qgc_plan(&v).unwrap();
    assert_eq!(v["mission"]["firmwareType"], 3);
    // take-off, speed, per waypoint: waypoint, delay, capture; the depot; RTL
    assert_eq!(v["mission"]["items"].as_array().unwrap().len(), 1 + 1 + 3 * 6 + 1 + 1);
    assert!(v["mission"]["items"].as_array().unwrap().iter().all(|i| i["command"] != 1000));
}

/// Legs raised over the terrain (or detoured) are flown through their via points: plain
/// NAV_WAYPOINTs with no hold, gimbal or capture, in order, and the checkers accept them.
#[test]
fn via_points_are_flown_without_captures() {
    let dir = tempfile::tempdir().unwrap();
    let (_, wps) = scene();
    let g = point_loma();
    let w = vec![wps[0], wps[1]];
    let via_a = [w[0].position[0] + 10.0, w[0].position[1], w[0].position[2] + 40.0];
    let via_b = [w[1].position[0], w[1].position[1] - 5.0, w[1].position[2] + 25.0];
    let rs = vec![MissionRoute { uav: 1, waypoints: w.clone(), vias: vec![vec![], vec![via_a], vec![via_b]] }];
    let files = export_mission_with(
        dir.path(),
        &g,
        DEPOT,
        TAKEOFF_GROUND,
        &rs,
        None,
        ExportFormat::Qgc,
        &ExportOptions::default(),
    )
    .unwrap();
    let v = read_json(&files[0]);
    check_qgc_plan(&v).unwrap();
    let items = v["mission"]["items"].as_array().unwrap();
    let cmds: Vec<u64> = items.iter().map(|i| i["command"].as_u64().unwrap()).collect();
    // take-off, speed, wp0 ×4, via_a, wp1 ×4, via_b, depot, RTL
    assert_eq!(cmds, [22, 178, 16, 1000, 93, 2000, 16, 16, 1000, 93, 2000, 16, 16, 20]);
    let alt = |k: usize| items[k]["params"][6].as_f64().unwrap();
    assert!((alt(6) - via_a[2]).abs() < 0.01 && (alt(11) - via_b[2]).abs() < 0.01, "EGM96 heights are AMSL");
    for k in [6, 11, 12] {
        assert_eq!(items[k]["params"][0].as_f64().unwrap(), 0.0, "no hold at a via point");
    }
    // a via list that does not match the legs is refused
    let bad = vec![MissionRoute { uav: 1, waypoints: w, vias: vec![vec![via_a]] }];
    let e = export_mission_with(
        dir.path(),
        &g,
        DEPOT,
        TAKEOFF_GROUND,
        &bad,
        None,
        ExportFormat::Qgc,
        &ExportOptions::default(),
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("via lists"), "{e}");
}

#[test]
fn hold_time_speed_and_dwell_options() {
    let dir = tempfile::tempdir().unwrap();
    let (_, wps) = scene();
    let rs = routes(&wps);
    let g = point_loma();
    let plan = |o: &ExportOptions| {
        let files =
            export_mission_with(dir.path(), &g, DEPOT, TAKEOFF_GROUND, &rs, None, ExportFormat::Qgc, o).unwrap();
        read_json(&files[0])
    };
    // PX4 keeps a fractional hold; ArduPilot stores whole seconds, so it is rounded up.
    let o = ExportOptions { hold_s: 2.5, gimbal_settle_s: 0.5, cruise_speed_mps: Some(6.0), ..Default::default() };
    let v = plan(&o);
    let items = &v["mission"]["items"];
    assert_eq!(items[2]["params"][0].as_f64().unwrap(), 2.5);
    assert_eq!(items[4]["params"][0].as_f64().unwrap(), 0.5);
    assert_eq!(items[1]["params"][1].as_f64().unwrap(), 6.0, "DO_CHANGE_SPEED at the cruise speed");
    assert_eq!(v["mission"]["cruiseSpeed"], 6.0);
    assert_eq!(v["mission"]["hoverSpeed"], 6.0, "hover speed defaults to the cruise speed");
    let v = plan(&ExportOptions { firmware: Firmware::ArduPilot, ..o.clone() });
    assert_eq!(v["mission"]["items"][2]["params"][0].as_f64().unwrap(), 3.0);
    // No capture: no delay either; the speed item stays.
    let v = plan(&ExportOptions { capture: false, ..Default::default() });
    check_qgc_plan(&v).unwrap();
    let cmds: Vec<u64> =
        v["mission"]["items"].as_array().unwrap().iter().map(|i| i["command"].as_u64().unwrap()).collect();
    assert_eq!(&cmds[..4], [22, 178, 16, 1000]);
    assert!(!cmds.contains(&93) && !cmds.contains(&2000));
    // Out-of-range values are refused, naming the key and the valid range.
    for (o, key) in [
        (ExportOptions { hold_s: -1.0, ..Default::default() }, "export.options.hold_s"),
        (ExportOptions { hold_s: f64::NAN, ..Default::default() }, "export.options.hold_s"),
        (ExportOptions { gimbal_settle_s: 61.0, ..Default::default() }, "export.options.gimbal_settle_s"),
    ] {
        let e =
            export_mission_with(dir.path(), &g, DEPOT, TAKEOFF_GROUND, &rs, None, ExportFormat::Wpl, &o).unwrap_err();
        let m = e.to_string();
        assert!(m.contains(key) && m.contains("[0, 60]"), "{m}");
    }
    let o = ExportOptions { cruise_speed_mps: Some(0.0), ..Default::default() };
    let m = o.validate().unwrap_err().to_string();
    assert!(m.contains("export.options.cruise_speed_mps") && m.contains("positive"), "{m}");
    // The same through a config file.
    let text = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/experiments/quick.toml")).unwrap();
    let bad =
        text.replace("formats = [\"qgc\", \"kml\"]", "formats = [\"qgc\", \"kml\"]\noptions = { hold_s = 100.0 }");
    assert_ne!(bad, text);
    let path = dir.path().join("bad.toml");
    std::fs::write(&path, bad).unwrap();
    let m = terraplan::experiment::Config::load(&path).unwrap_err().to_string();
    assert!(m.contains("bad.toml") && m.contains("hold_s") && m.contains("[0, 60]"), "{m}");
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
    let mut v = good.clone();
    v["mission"]["items"][2]["params"][4] = 123.0.into();
    assert!(check_qgc_plan(&v).unwrap_err().contains("latitude"));
    // What flying as planned needs: the speed item, the lock flags, the capture after gimbal and delay.
    let mut v = good.clone();
    v["mission"]["items"].as_array_mut().unwrap().remove(1);
    assert!(check_qgc_plan(&v).unwrap_err().contains("DO_CHANGE_SPEED"));
    let mut v = good.clone();
    v["mission"]["items"].as_array_mut().unwrap().swap(0, 1); // speed before the take-off
    v["mission"]["items"][0]["doJumpId"] = 1.into();
    v["mission"]["items"][1]["doJumpId"] = 2.into();
    assert!(check_qgc_plan(&v).unwrap_err().contains("between the take-off and the first NAV_WAYPOINT"));
    let mut v = good.clone();
    v["mission"]["items"][1]["params"][1] = 0.0.into();
    assert!(check_qgc_plan(&v).unwrap_err().contains("speed"));
    let mut v = good.clone();
    v["mission"]["items"][3]["params"][4] = 16.0.into();
    assert!(check_qgc_plan(&v).unwrap_err().contains("PITCH_LOCK"));
    let mut v = good.clone();
    v["mission"]["items"][3]["params"][4] = 29.0.into();
    assert!(check_qgc_plan(&v).unwrap_err().contains("RETRACT"));
    let mut v = good.clone();
    v["mission"]["items"].as_array_mut().unwrap().remove(4); // the first NAV_DELAY
    assert!(check_qgc_plan(&v).unwrap_err().contains("NAV_DELAY"));
    let mut v = good.clone();
    v["mission"]["items"].as_array_mut().unwrap().swap(3, 4); // gimbal after the delay
    v["mission"]["items"][3]["doJumpId"] = 4.into();
    v["mission"]["items"][4]["doJumpId"] = 5.into();
    assert!(check_qgc_plan(&v).unwrap_err().contains("gimbal command"));
    let mut v = good;
    v["mission"]["items"][6]["params"][6] = serde_json::Value::Null; // second waypoint's altitude
    assert!(check_qgc_plan(&v).unwrap_err().contains("altitude"));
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
    // home + take-off + speed + 4 per waypoint + the depot + RTL
    assert_eq!(lines.len(), 1 + 1 + 1 + 1 + 4 * 6 + 1 + 1);
    for (k, l) in lines[1..].iter().enumerate() {
        let f: Vec<&str> = l.split('\t').collect();
        assert_eq!(f.len(), 12, "line {k}: {l}");
        assert_eq!(f[0].parse::<usize>().unwrap(), k);
    }
    let fields = |l: &str| -> Vec<f64> { l.split('\t').map(|x| x.parse().unwrap()).collect() };
    let home = fields(lines[1]);
    assert_eq!((home[1], home[2], home[3]), (1.0, 0.0, 16.0));
    assert!((home[10] - TAKEOFF_GROUND).abs() < 1e-3);
    // Take-off and waypoint yaw: NaN ("keep the heading mode"), never 0 ("face north").
    let takeoff = fields(lines[2]);
    assert_eq!(takeoff[3], 22.0);
    assert_eq!(lines[2].split('\t').nth(7), Some("NaN"));
    let speed = fields(lines[3]);
    assert_eq!(&speed[2..8], [2.0, 178.0, 1.0, 8.0, -1.0, 0.0]);
    let w0 = &rs[0].waypoints[0];
    let (lat, lon) = g.to_geographic(w0.position[0], w0.position[1]);
    let nav = fields(lines[4]);
    assert_eq!((nav[3], nav[4]), (16.0, 2.0), "NAV_WAYPOINT with a 2 s hold");
    assert!(nav[7].is_nan());
    assert!((nav[8] - lat).abs() < 1e-8 && (nav[9] - lon).abs() < 1e-8 && (nav[10] - w0.position[2]).abs() < 1e-3);
    let gim = fields(lines[5]);
    assert_eq!((gim[3], gim[4], gim[8]), (1000.0, w0.pitch_deg, 28.0));
    let delay = fields(lines[6]);
    assert_eq!((delay[3], delay[4]), (93.0, 2.0));
    let cap = fields(lines[7]);
    assert_eq!((cap[3], cap[6]), (2000.0, 1.0));
    // Every NaN in the file is a navigation item's yaw.
    for l in &lines[1..] {
        for (j, x) in l.split('\t').enumerate() {
            if x == "NaN" {
                assert_eq!(j, 7, "{l}");
                assert!(matches!(l.split('\t').nth(3), Some("16" | "22")), "{l}");
            }
        }
    }
    assert!(lines.last().unwrap().split('\t').nth(3) == Some("20"));
    let side = read_json(&files[1]);
    assert!(side["terraplan"]["vertical_datum"].as_str().unwrap().contains("EGM96"));
    // The checker catches a short line and a missing header.
    assert!(check_wpl(&text.replacen("\t1\n", "\n", 1)).unwrap_err().contains("12"));
    assert!(check_wpl(&text.replacen("QGC WPL 110", "QGC WPL 100", 1)).is_err());
    // … a NaN where it means nothing, a wrong speed type, missing lock flags, a capture not held.
    let edit = |line: usize, field: usize, to: &str| -> String {
        let mut ls: Vec<String> = text.lines().map(str::to_string).collect();
        let mut f: Vec<String> = ls[line].split('\t').map(str::to_string).collect();
        f[field] = to.to_string();
        ls[line] = f.join("\t");
        ls.join("\n") + "\n"
    };
    assert_eq!(check_wpl(&edit(4, 4, "2")), Ok(()), "the edit helper keeps the text valid");
    assert!(check_wpl(&edit(4, 4, "NaN")).unwrap_err().contains("not finite"));
    assert!(check_wpl(&edit(3, 4, "3")).unwrap_err().contains("speed type"));
    assert!(check_wpl(&edit(5, 8, "16")).unwrap_err().contains("PITCH_LOCK"));
    let e = check_wpl(&edit(6, 3, "112")).unwrap_err(); // the NAV_DELAY turned into a CONDITION_DELAY
    assert!(e.contains("NAV_DELAY") && e.contains("seq"), "{e}");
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
    // Every file validates against OGC's schema (element order included).
    for f in &files {
        assert_kml_valid(f);
    }
    // … and the validator is not a rubber stamp: the old order (ExtendedData before Style) fails.
    let ext_start = kml.find("<ExtendedData>").unwrap();
    let ext_end = kml.find("</ExtendedData>\n").unwrap() + "</ExtendedData>\n".len();
    let style = kml.find("<Style ").unwrap();
    assert!(style < ext_start, "styles come first");
    let old = format!("{}{}{}", &kml[..style], &kml[ext_start..ext_end], &kml[style..ext_start]) + &kml[ext_end..];
    let bad = dir.path().join("old-order.kml");
    std::fs::write(&bad, old).unwrap();
    let out = std::process::Command::new("xmllint")
        .args(["--noout", "--nonet", "--schema"])
        .arg(kml_schema())
        .arg(&bad)
        .output()
        .unwrap();
    assert!(!out.status.success(), "the old element order must not validate");
    std::fs::remove_file(&bad).unwrap();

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
            if fmt == ExportFormat::Kml {
                assert_kml_valid(f);
            }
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
    let rs = vec![MissionRoute { uav: 3, waypoints: wps[..2].to_vec(), vias: Vec::new() }];
    let files = export_mission(dir.path(), &g, DEPOT, TAKEOFF_GROUND, &rs, None, ExportFormat::Qgc).unwrap();
    let v = read_json(&files[0]);
    assert!(files[0].ends_with("uav3.plan"));
    assert_eq!(v["mission"]["items"][3]["command"], 1000);
    let yaw = v["mission"]["items"][3]["params"][1].as_f64().unwrap();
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
        MissionRoute { uav: 1, waypoints: wps[..1].to_vec(), vias: Vec::new() },
        MissionRoute { uav: 1, waypoints: wps[1..2].to_vec(), vias: Vec::new() },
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
    let rs: Vec<MissionRoute> = wps
        .chunks(per)
        .enumerate()
        .map(|(k, c)| MissionRoute { uav: k + 1, waypoints: c.to_vec(), vias: Vec::new() })
        .collect();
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
        assert_eq!(items[1]["command"], 178);
        for (k, w) in r.waypoints.iter().enumerate() {
            assert_eq!(items[2 + 4 * k]["command"], 16);
            let p = items[2 + 4 * k]["params"].as_array().unwrap();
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
    for r in &rs {
        assert_kml_valid(&dir.path().join(format!("uav{}.kml", r.uav)));
    }
    assert_kml_valid(&dir.path().join("mission.kml"));
    println!("{} cells, {} waypoints, depot {:.1} m AMSL over ground {:.1} m", cells.len(), wps.len(), dep[2], ground);
}

/// A saved run folder as `terraplan run` leaves it, for the scene: `mission.json` with both
/// views, `routes_minsum-normal.json` (UAV 1: nodes 1, 2, 6, 5, 9, 10; UAV 2: the rest; UAV 3
/// stays home) and a `summary.json` with the planned speed.
fn saved_run(dir: &Path) {
    let (cells, wps) = scene();
    let vertical: Vec<Waypoint> =
        wps.iter().map(|w| Waypoint { view: View::Vertical, pitch_deg: -90.0, ..*w }).collect();
    let mission = serde_json::json!({
        "georef": point_loma(),
        "depot": DEPOT,
        "takeoff_ground_z": TAKEOFF_GROUND,
        "cells": cells,
        "waypoints": { "normal": wps, "vertical": vertical },
        "read_report": null,
    });
    std::fs::write(dir.join("mission.json"), serde_json::to_string(&mission).unwrap()).unwrap();
    write_routes(dir, &[vec![1, 2, 6, 5, 9, 10], vec![3, 4, 8, 7, 11, 12], vec![]], "optimal", true);
    std::fs::write(dir.join("summary.json"), r#"{"scenario": "test", "speed_mps": 6.5}"#).unwrap();
}

fn write_routes(dir: &Path, nodes: &[Vec<usize>], status: &str, checked: bool) {
    let routes: Vec<Value> = nodes
        .iter()
        .enumerate()
        .map(|(k, n)| serde_json::json!({ "uav": k + 1, "nodes": n, "length_m": 100.0 * n.len() as f64 }))
        .collect();
    let v = serde_json::json!({
        "instance": "test-normal", "waypoints": 12, "uavs": nodes.len(), "status": status,
        "routes": routes, "checked": checked, "infeasibility": if checked { Value::Null } else { "UAV range".into() },
        "seconds": 0.1,
    });
    std::fs::write(dir.join("routes_minsum-normal.json"), serde_json::to_string_pretty(&v).unwrap()).unwrap();
}

#[test]
fn saved_runs_export_from_the_routes_file() {
    use terraplan::experiment::run::export_results_with;
    let dir = tempfile::tempdir().unwrap();
    saved_run(dir.path());
    let (_, wps) = scene();
    let o = ExportOptions::default();
    let files = export_results_with(dir.path(), ExportFormat::Qgc, None, None, &o).unwrap();
    let out = dir.path().join("export/minsum-normal");
    assert_eq!(files, [out.join("uav1.plan"), out.join("uav2.plan")]);
    // Node k is waypoint k − 1 of the normal view; the speed is the run's planned 6.5 m/s.
    let g = point_loma();
    for (f, nodes) in files.iter().zip([[1, 2, 6, 5, 9, 10], [3, 4, 8, 7, 11, 12]]) {
        let v = read_json(f);
        check_qgc_plan(&v).unwrap();
        let items = v["mission"]["items"].as_array().unwrap();
        assert_eq!(items[1]["params"][1].as_f64().unwrap(), 6.5);
        let navs: Vec<&Value> = items.iter().filter(|i| i["command"] == 16).collect();
        assert_eq!(navs.len(), 6 + 1, "six waypoints, then back over the depot");
        for (nav, node) in navs.iter().zip(nodes) {
            let w = &wps[node - 1];
            let (lat, lon) = g.to_geographic(w.position[0], w.position[1]);
            assert!((nav["params"][4].as_f64().unwrap() - lat).abs() < 1e-10, "node {node}");
            assert!((nav["params"][5].as_f64().unwrap() - lon).abs() < 1e-10, "node {node}");
        }
    }
    // A second format lands beside the first; no staging folder is left behind.
    let kml = export_results_with(dir.path(), ExportFormat::Kml, Some("minsum-normal"), None, &o).unwrap();
    assert_eq!(kml.len(), 3);
    for f in &kml {
        assert_kml_valid(f);
    }
    let mut names: Vec<String> = std::fs::read_dir(dir.path().join("export"))
        .unwrap()
        .map(|e| e.unwrap().file_name().into_string().unwrap())
        .collect();
    names.sort();
    // (and the record of the files the exports wrote, which a later export may replace)
    assert_eq!(names, [".terraplan-export.json", "minsum-normal"]);
    assert!(out.join("uav1.plan").is_file() && out.join("mission.kml").is_file());
    // An explicit cruise speed wins over the run's, and then no summary is needed.
    std::fs::remove_file(dir.path().join("summary.json")).unwrap();
    let o7 = ExportOptions { cruise_speed_mps: Some(7.0), ..Default::default() };
    let other = dir.path().join("elsewhere");
    let files = export_results_with(dir.path(), ExportFormat::Wpl, None, Some(&other), &o7).unwrap();
    assert!(files[0].starts_with(other.join("minsum-normal")));
    let text = std::fs::read_to_string(&files[0]).unwrap();
    check_wpl(&text).unwrap();
    assert_eq!(text.lines().nth(3).unwrap().split('\t').nth(5), Some("7"));
    // Without it, the missing summary is named.
    let e = export_results_with(dir.path(), ExportFormat::Wpl, None, Some(&dir.path().join("x")), &o).unwrap_err();
    assert!(e.to_string().contains("summary.json"), "{e}");
    assert!(!dir.path().join("x").exists());
}

/// An export replaces a file only if an earlier export wrote it and it is unchanged since: a user's
/// file, an edited one, or a folder where a file goes stops the export before anything moves (they
/// were overwritten, or the export stopped half way with some files moved).
#[test]
fn an_export_replaces_only_the_files_it_wrote_unchanged() {
    use terraplan::experiment::run::export_results_with;
    let dir = tempfile::tempdir().unwrap();
    saved_run(dir.path());
    let o = ExportOptions::default();
    let out = dir.path().join("mine");
    let plans = out.join("minsum-normal");
    let listing = |d: &Path| {
        let mut v: Vec<String> =
            std::fs::read_dir(d).unwrap().map(|e| e.unwrap().file_name().into_string().unwrap()).collect();
        v.sort();
        v
    };
    // A user's file where uav1.plan goes: refused by name, the file as it was, nothing else written.
    std::fs::create_dir_all(&plans).unwrap();
    std::fs::write(plans.join("uav1.plan"), "USER PLAN").unwrap();
    let e = export_results_with(dir.path(), ExportFormat::Qgc, None, Some(&out), &o).unwrap_err().to_string();
    assert!(e.contains("uav1.plan") && e.contains("did not write"), "{e}");
    assert_eq!(std::fs::read_to_string(plans.join("uav1.plan")).unwrap(), "USER PLAN");
    assert_eq!(listing(&plans), ["uav1.plan"]);
    assert_eq!(listing(&out), ["minsum-normal"]);
    // Gone: the export writes, and writes again over its own files.
    std::fs::remove_file(plans.join("uav1.plan")).unwrap();
    let first = export_results_with(dir.path(), ExportFormat::Qgc, None, Some(&out), &o).unwrap();
    let again = export_results_with(dir.path(), ExportFormat::Qgc, None, Some(&out), &o).unwrap();
    assert_eq!(first, again);
    assert_eq!(listing(&plans), ["uav1.plan", "uav2.plan"]);
    assert_eq!(listing(&out), [".terraplan-export.json", "minsum-normal"]);
    // A plan with three UAVs, then with two again: the third UAV's file of the earlier plan goes
    // (it was terraplan's and unchanged); the other formats' files stay.
    write_routes(dir.path(), &[vec![1, 2, 6, 5], vec![9, 10, 3, 4], vec![8, 7, 11, 12]], "optimal", true);
    export_results_with(dir.path(), ExportFormat::Qgc, None, Some(&out), &o).unwrap();
    export_results_with(dir.path(), ExportFormat::Kml, None, Some(&out), &o).unwrap();
    assert_eq!(
        listing(&plans),
        ["mission.kml", "uav1.kml", "uav1.plan", "uav2.kml", "uav2.plan", "uav3.kml", "uav3.plan"]
    );
    write_routes(dir.path(), &[vec![1, 2, 6, 5, 9, 10], vec![3, 4, 8, 7, 11, 12], vec![]], "optimal", true);
    export_results_with(dir.path(), ExportFormat::Qgc, None, Some(&out), &o).unwrap();
    assert_eq!(listing(&plans), ["mission.kml", "uav1.kml", "uav1.plan", "uav2.kml", "uav2.plan", "uav3.kml"]);
    // ... but an edited one stays
    std::fs::write(plans.join("uav3.kml"), "my edit").unwrap();
    export_results_with(dir.path(), ExportFormat::Kml, None, Some(&out), &o).unwrap();
    assert_eq!(std::fs::read_to_string(plans.join("uav3.kml")).unwrap(), "my edit");
    std::fs::remove_file(plans.join("uav3.kml")).unwrap();
    // Edited since: refused, the edit kept.
    let edited = format!("{}\n// my edit", std::fs::read_to_string(plans.join("uav2.plan")).unwrap());
    std::fs::write(plans.join("uav2.plan"), &edited).unwrap();
    let e = export_results_with(dir.path(), ExportFormat::Qgc, None, Some(&out), &o).unwrap_err().to_string();
    assert!(e.contains("uav2.plan") && e.contains("changed since"), "{e}");
    assert_eq!(std::fs::read_to_string(plans.join("uav2.plan")).unwrap(), edited);
    // A folder where uav2.plan goes: refused before uav1.plan moves.
    let out2 = dir.path().join("other");
    std::fs::create_dir_all(out2.join("minsum-normal/uav2.plan")).unwrap();
    std::fs::write(out2.join("minsum-normal/uav2.plan/inner"), "x").unwrap();
    let e = export_results_with(dir.path(), ExportFormat::Qgc, None, Some(&out2), &o).unwrap_err().to_string();
    assert!(e.contains("uav2.plan") && e.contains("not a file"), "{e}");
    assert_eq!(listing(&out2.join("minsum-normal")), ["uav2.plan"]);
    assert_eq!(listing(&out2), ["minsum-normal"]);
    // A record that is not terraplan's is not overwritten either.
    let out3 = dir.path().join("third");
    std::fs::create_dir_all(&out3).unwrap();
    std::fs::write(out3.join(".terraplan-export.json"), "my notes").unwrap();
    let e = export_results_with(dir.path(), ExportFormat::Qgc, None, Some(&out3), &o).unwrap_err().to_string();
    assert!(e.contains(".terraplan-export.json"), "{e}");
    assert_eq!(std::fs::read_to_string(out3.join(".terraplan-export.json")).unwrap(), "my notes");
    assert_eq!(listing(&out3), [".terraplan-export.json"]);
}

/// Every bad saved run is refused with an error naming the file and the fault, and no export
/// file (nor the export folder) is written.
#[test]
fn bad_saved_runs_are_refused_before_anything_is_written() {
    use terraplan::experiment::run::export_results_with;
    type Spoil = Box<dyn Fn(&Path)>;
    let routes = |d: &Path| d.join("routes_minsum-normal.json");
    let cases: Vec<(&str, Spoil, Vec<&str>)> = vec![
        (
            "truncated routes file",
            Box::new(move |d: &Path| {
                let t = std::fs::read_to_string(routes(d)).unwrap();
                std::fs::write(routes(d), &t[..t.len() / 2]).unwrap();
            }),
            vec!["routes_minsum-normal.json", "truncated"],
        ),
        (
            "empty routes file",
            Box::new(move |d: &Path| std::fs::write(routes(d), "").unwrap()),
            vec!["routes_minsum-normal.json", "empty"],
        ),
        (
            "corrupt routes file",
            Box::new(move |d: &Path| std::fs::write(routes(d), "{\"routes\": 3}").unwrap()),
            vec!["routes_minsum-normal.json", "not a complete routing result"],
        ),
        (
            "node 99",
            Box::new(|d: &Path| {
                write_routes(d, &[vec![1, 2, 6, 5, 9, 99], vec![3, 4, 8, 7, 11, 12, 10]], "optimal", true)
            }),
            vec!["routes_minsum-normal.json", "node 99 is out of range 1..=12"],
        ),
        (
            "node 0 (the depot)",
            Box::new(|d: &Path| {
                write_routes(d, &[vec![0, 1, 2, 6, 5, 9, 10], vec![3, 4, 8, 7, 11, 12]], "optimal", true)
            }),
            vec!["node 0 is out of range"],
        ),
        (
            "a node visited twice",
            Box::new(|d: &Path| {
                write_routes(d, &[vec![1, 2, 6, 5, 9, 10], vec![3, 4, 8, 7, 11, 12, 5]], "optimal", true)
            }),
            vec!["node 5 is visited twice (UAV 1 and UAV 2)"],
        ),
        (
            "a node in no route",
            Box::new(|d: &Path| write_routes(d, &[vec![1, 2, 6, 5, 9], vec![3, 4, 8, 7, 11, 12]], "optimal", true)),
            vec!["waypoint nodes in no route: 10"],
        ),
        (
            "routes the checker refused",
            Box::new(|d: &Path| {
                write_routes(d, &[vec![1, 2, 6, 5, 9, 10], vec![3, 4, 8, 7, 11, 12]], "optimal", false)
            }),
            vec!["checked: false"],
        ),
        (
            "no solution",
            Box::new(|d: &Path| write_routes(d, &[], "infeasible_precheck", false)),
            vec!["no variant has routes", "infeasible_precheck", "UAV range"],
        ),
        (
            "mission.json lacking the normal view",
            Box::new(|d: &Path| {
                let mut m = read_json(&d.join("mission.json"));
                m["waypoints"].as_object_mut().unwrap().remove("normal");
                std::fs::write(d.join("mission.json"), m.to_string()).unwrap();
            }),
            vec!["mission.json", "no normal view (views present: vertical)"],
        ),
        (
            "mission.json with fewer waypoints than the routes",
            Box::new(|d: &Path| {
                let mut m = read_json(&d.join("mission.json"));
                m["waypoints"]["normal"].as_array_mut().unwrap().pop();
                std::fs::write(d.join("mission.json"), m.to_string()).unwrap();
            }),
            vec!["solved over 12 waypoints", "has 11"],
        ),
        (
            "no mission.json",
            Box::new(|d: &Path| std::fs::remove_file(d.join("mission.json")).unwrap()),
            vec!["mission.json"],
        ),
        (
            "a waypoint that cannot be located",
            Box::new(|d: &Path| {
                let mut m = read_json(&d.join("mission.json"));
                m["waypoints"]["normal"][11]["position"][0] = 1e12.into();
                std::fs::write(d.join("mission.json"), m.to_string()).unwrap();
            }),
            vec!["invalid input export of minsum-normal: UAV 2 waypoint 11"],
        ),
    ];
    for (what, spoil, words) in &cases {
        let dir = tempfile::tempdir().unwrap();
        saved_run(dir.path());
        spoil(dir.path());
        for fmt in ExportFormat::ALL {
            let e = export_results_with(dir.path(), fmt, None, None, &ExportOptions::default())
                .expect_err(&format!("{what}: {fmt} export should fail"));
            let m = e.to_string();
            if fmt == ExportFormat::Qgc {
                println!("{what}: {m}");
            }
            for w in words {
                assert!(m.contains(w), "{what}: `{m}` lacks `{w}`");
            }
            assert!(!dir.path().join("export").exists(), "{what}: {fmt} export left files behind");
        }
    }
    // A variant name that does not exist, or whose routes file is missing.
    let dir = tempfile::tempdir().unwrap();
    saved_run(dir.path());
    let e =
        export_results_with(dir.path(), ExportFormat::Qgc, Some("bogus"), None, &ExportOptions::default()).unwrap_err();
    assert!(e.to_string().contains("--variant") && e.to_string().contains("minmax-normal"), "{e}");
    let e =
        export_results_with(dir.path(), ExportFormat::Qgc, Some("minmax-vertical"), None, &ExportOptions::default())
            .unwrap_err();
    assert!(e.to_string().contains("routes_minmax-vertical.json"), "{e}");
    // (the variants it did solve are listed)
    assert!(e.to_string().contains("did not solve") && e.to_string().contains("minsum-normal"), "{e}");
    assert!(!dir.path().join("export").exists());
}

/// With the run's `instance_<view>.json`, route nodes are mapped through its waypoint ids.
#[test]
fn saved_runs_map_nodes_through_the_instance_ids() {
    use terraplan::experiment::run::export_results_with;
    let dir = tempfile::tempdir().unwrap();
    saved_run(dir.path());
    let (_, wps) = scene();
    // The instance lists the waypoints in reverse: node k is waypoint id 12 − k.
    let ids: Vec<usize> = (0..12).rev().collect();
    let inst = dir.path().join("instance_normal.json");
    std::fs::write(&inst, serde_json::json!({ "name": "test-normal", "waypoint_ids": ids }).to_string()).unwrap();
    let files = export_results_with(dir.path(), ExportFormat::Qgc, None, None, &ExportOptions::default()).unwrap();
    let v = read_json(&files[0]);
    let first = v["mission"]["items"].as_array().unwrap().iter().find(|i| i["command"] == 16).unwrap();
    // UAV 1 starts at node 1 = id 11.
    let (lat, _) = point_loma().to_geographic(wps[11].position[0], wps[11].position[1]);
    assert!((first["params"][4].as_f64().unwrap() - lat).abs() < 1e-10);
    std::fs::remove_dir_all(dir.path().join("export")).unwrap();
    // An id the mission does not have, a repeated id, a truncated instance: refused, nothing written.
    for (text, words) in [
        (
            serde_json::json!({ "waypoint_ids": [0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 40] }).to_string(),
            "waypoint id 40 is not in the normal view",
        ),
        (
            serde_json::json!({ "waypoint_ids": [0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 10] }).to_string(),
            "waypoint id 10 belongs to two nodes",
        ),
        (serde_json::json!({ "waypoint_ids": [0, 1, 2] }).to_string(), "3 waypoint ids"),
        ("{\"waypoint_ids\": [0, 1,".to_string(), "truncated"),
    ] {
        std::fs::write(&inst, text).unwrap();
        let e = export_results_with(dir.path(), ExportFormat::Qgc, None, None, &ExportOptions::default()).unwrap_err();
        assert!(e.to_string().contains(words) && e.to_string().contains("instance_normal.json"), "{e}");
        assert!(!dir.path().join("export").exists());
    }
}

/// `terraplan export` writes with the run's own `[export.options]` from its saved config.toml.
#[test]
fn saved_runs_export_with_the_runs_options() {
    use terraplan::experiment::run::export_results;
    let dir = tempfile::tempdir().unwrap();
    saved_run(dir.path());
    let cfg = "name = \"t\"\n[export]\nformats = [\"qgc\"]\n[export.options]\nfirmware = \"ardupilot\"\nhold_s = 2.5\n";
    std::fs::write(dir.path().join("config.toml"), cfg).unwrap();
    let files = export_results(dir.path(), "qgc", None, None).unwrap();
    let v = read_json(&files[0]);
    assert_eq!(v["mission"]["firmwareType"], 3);
    assert_eq!(v["mission"]["items"][2]["params"][0].as_f64().unwrap(), 3.0, "ArduPilot: whole seconds, rounded up");
    assert_eq!(v["mission"]["items"][1]["params"][1].as_f64().unwrap(), 6.5, "the run's planned speed");
    std::fs::remove_dir_all(dir.path().join("export")).unwrap();
    std::fs::write(dir.path().join("config.toml"), cfg.replace("2.5", "-2.5")).unwrap();
    let e = export_results(dir.path(), "qgc", None, None).unwrap_err().to_string();
    assert!(e.contains("config.toml") && e.contains("hold_s"), "{e}");
    std::fs::write(dir.path().join("config.toml"), cfg.replace("hold_s", "hold_seconds")).unwrap();
    let e = export_results(dir.path(), "qgc", None, None).unwrap_err().to_string();
    assert!(e.contains("config.toml") && e.contains("hold_seconds"), "{e}");
    assert!(!dir.path().join("export").exists());
}
