//! The binary as a user meets it: help, a run of the default scenario, and refusals of bad
//! configs that name the problem and leave nothing behind.

use std::path::{Path, PathBuf};
use std::process::Command;

fn exe() -> Command {
    Command::new(env!("CARGO_BIN_EXE_terraplan"))
}

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn write_config(dir: &Path, name: &str, text: &str) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

fn quick_text() -> String {
    std::fs::read_to_string(root().join("experiments/quick.toml")).unwrap()
}

#[test]
fn help_names_every_command() {
    let out = exe().arg("--help").output().unwrap();
    assert!(out.status.success());
    let text = String::from_utf8_lossy(&out.stdout);
    for cmd in ["run"] {
        assert!(text.contains(cmd), "--help lacks {cmd}: {text}");
    }
    let out = exe().args(["run", "--help"]).output().unwrap();
    assert!(String::from_utf8_lossy(&out.stdout).contains("--out"));
}

#[test]
fn bad_configs_are_refused_by_name_and_leave_no_output() {
    let dir = tempfile::tempdir().unwrap();
    let out_dir = dir.path().join("out");
    let cases = [
        (
            "unknown.toml",
            quick_text().replace("overlap = 0.4", "overlap = 0.4\nsidelap = 0.3"),
            vec!["unknown.toml", "sidelap"],
        ),
        (
            "negative.toml",
            quick_text().replace("overlap = 0.4", "overlap = -0.2"),
            vec!["mission.overlap = -0.2", "[0, 1)"],
        ),
        (
            "missing.toml",
            quick_text().replace("source = \"synthetic\"", "source = \"file\"\npath = \"nowhere.hgt\"\n[unused]"),
            vec!["missing.toml"],
        ),
        ("outside.toml", quick_text().replace("x_max = 580.0", "x_max = 5800.0"), vec!["aoi", "extent"]),
    ];
    for (name, text, needles) in cases {
        let cfg = write_config(dir.path(), name, &text);
        let out = exe().arg("run").arg(&cfg).arg("--out").arg(&out_dir).output().unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "{name} was accepted");
        for n in needles {
            assert!(err.contains(n), "{name}: message lacks {n:?}: {err}");
        }
        assert!(!out_dir.exists(), "{name}: output folder left behind");
        let leftovers: Vec<_> = std::fs::read_dir(dir.path())
            .unwrap()
            .flatten()
            .filter(|e| e.file_name().to_string_lossy().contains("partial"))
            .collect();
        assert!(leftovers.is_empty(), "{name}: staging left behind");
    }
}

#[test]
fn missing_terrain_file_is_named() {
    let dir = tempfile::tempdir().unwrap();
    let text = quick_text();
    let start = text.find("[terrain]").unwrap();
    let end = text.find("[aoi]").unwrap();
    let text =
        format!("{}[terrain]\nsource = \"file\"\npath = \"no/such/tile.hgt\"\n\n{}", &text[..start], &text[end..]);
    let cfg = write_config(dir.path(), "nofile.toml", &text);
    let out = exe().arg("run").arg(&cfg).output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(err.contains("terrain.path") && err.contains("no/such/tile.hgt") && err.contains("not found"), "{err}");
}

#[test]
fn run_writes_config_waypoints_and_summary() {
    let dir = tempfile::tempdir().unwrap();
    let out_dir = dir.path().join("quick");
    let out = exe().arg("run").arg(root().join("experiments/quick.toml")).arg("--out").arg(&out_dir).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out_dir.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["waypoints"], 16);
    assert!((summary["cell_size_m"][0].as_f64().unwrap() - 130.0).abs() < 0.05);
    assert_eq!(summary["altitude_m"], 150.0);
    assert_eq!(summary["terrain_points"], 96 * 96);
    for stage in ["terrain", "waypoints"] {
        assert!(summary["timings_s"][stage].as_f64().is_some(), "timing of {stage}");
    }
    for view in ["vertical", "normal"] {
        let csv = std::fs::read_to_string(out_dir.join(format!("waypoints_{view}.csv"))).unwrap();
        let mut lines = csv.lines();
        assert!(lines.next().unwrap().starts_with("id,x,y,z,view,pitch_deg,heading_deg"));
        assert_eq!(lines.filter(|l| l.contains(view)).count(), 16);
    }
    assert!(out_dir.join("config.toml").is_file());
    // quick.toml asks for QGroundControl and KML exports: one plan per flying UAV, loadable.
    let plan = out_dir.join("export/minmax-normal/uav1.plan");
    let v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&plan).unwrap()).unwrap();
    terraplan::export::mission::check_qgc_plan(&v).unwrap();
    assert!(out_dir.join("export/minmax-normal/mission.kml").is_file());
    // Every variant was solved and independently checked.
    let variants = summary["variants"].as_array().unwrap();
    assert_eq!(variants.len(), 4);
    for v in variants {
        assert_eq!(v["checked"], true, "{v}");
        let routes = v["routes"].as_array().unwrap();
        let visited: usize = routes.iter().map(|r| r["waypoint_ids"].as_array().unwrap().len()).sum();
        assert_eq!(visited, 16);
    }
}

/// A mistyped `--out` must never cost a user a file: a folder holding anyone else's files, a
/// file in the way, or the config's own folder are refused (exit code 2, bad input) before any
/// work, and left exactly as they were.
#[test]
fn out_never_replaces_what_terraplan_did_not_write() {
    let dir = tempfile::tempdir().unwrap();
    let victim = dir.path().join("victim");
    std::fs::create_dir(&victim).unwrap();
    std::fs::write(victim.join("thesis.txt"), b"years of work").unwrap();
    let cfg = write_config(&victim, "quick.toml", &quick_text());
    let file = dir.path().join("notes.txt");
    std::fs::write(&file, b"mine").unwrap();
    for out in [&victim, &file] {
        let o = exe().arg("run").arg(root().join("experiments/quick.toml")).arg("--out").arg(out).output().unwrap();
        assert_eq!(o.status.code(), Some(2), "{}", String::from_utf8_lossy(&o.stderr));
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(err.contains("--out") && (err.contains("did not write") || err.contains("is a file")), "{err}");
    }
    // run from the config's own folder into it
    let o = exe().current_dir(&victim).arg("run").arg(&cfg).arg("--out").arg(&victim).output().unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert_eq!(std::fs::read(victim.join("thesis.txt")).unwrap(), b"years of work");
    assert!(cfg.is_file());
    assert_eq!(std::fs::read(&file).unwrap(), b"mine");
    let mut names: Vec<String> =
        std::fs::read_dir(dir.path()).unwrap().map(|e| e.unwrap().file_name().to_string_lossy().into_owned()).collect();
    names.sort();
    assert_eq!(names, ["notes.txt", "victim"], "nothing was added beside them");
}

/// `fit --out` writes the surface to a file: a file there that is not a surface terraplan wrote,
/// or a folder, is refused before the fit (it was overwritten); its own surface is replaced.
/// `fit --example --out` likewise keeps a user's report.md.
#[test]
fn fit_out_never_replaces_what_terraplan_did_not_write() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = root().join("experiments/quick.toml");
    let mine = dir.path().join("surface.json");
    std::fs::write(&mine, b"my surface notes").unwrap();
    for out in [&mine, &dir.path().to_path_buf()] {
        let o = exe().arg("fit").arg(&cfg).arg("--out").arg(out).output().unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(o.status.code() == Some(2) && err.contains("--out"), "bad input, exit 2: {err}");
        assert!(err.contains("not a surface terraplan wrote") || err.contains("is a folder"), "{err}");
    }
    assert_eq!(std::fs::read(&mine).unwrap(), b"my surface notes");
    let ours = dir.path().join("ours.json");
    for _ in 0..2 {
        let o = exe().arg("fit").arg(&cfg).arg("--out").arg(&ours).output().unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        assert!(terraplan::nurbs::NurbsSurface::load_json(&ours).is_ok());
    }
    let ex = dir.path().join("example");
    std::fs::create_dir(&ex).unwrap();
    std::fs::write(ex.join("report.md"), b"my report").unwrap();
    let o = exe().arg("fit").arg("--example").arg("--out").arg(&ex).output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && err.contains("report.md"), "{err}");
    assert_eq!(std::fs::read(ex.join("report.md")).unwrap(), b"my report");
    assert!(!ex.join("report.json").exists());
    // a report.json that is not the example's, beside no report.md
    let ex2 = dir.path().join("example2");
    std::fs::create_dir(&ex2).unwrap();
    std::fs::write(ex2.join("report.json"), b"{\"mine\": 1}").unwrap();
    let o = exe().arg("fit").arg("--example").arg("--out").arg(&ex2).output().unwrap();
    assert!(!o.status.success() && String::from_utf8_lossy(&o.stderr).contains("report.json"));
    assert_eq!(std::fs::read(ex2.join("report.json")).unwrap(), b"{\"mine\": 1}");
    assert!(!ex2.join("report.md").exists());
}

/// A whole large file (no `read.window`) for a small AOI is refused before the fit, with the
/// window to give (a 1° SRTM tile read at 30 m was 11 million points, fitted for minutes with no
/// bound); with that window the run goes on.
#[test]
fn a_large_file_without_a_window_is_refused_with_the_window_to_give() {
    use gdal::DriverManager;
    use gdal::raster::Buffer;
    let dir = tempfile::tempdir().unwrap();
    let tif = dir.path().join("big.tif");
    // 1,500 × 1,500 pixels of 10 m in UTM 11N (2.25 million points, lat 32.67–32.80), a gentle tilt
    let (w, h) = (1500usize, 1500usize);
    let drv = DriverManager::get_driver_by_name("GTiff").unwrap();
    let mut ds = drv.create_with_band_type::<f32, _>(&tif, w, h, 1).unwrap();
    ds.set_geo_transform(&[470_000.0, 10.0, 0.0, 3_630_000.0, 0.0, -10.0]).unwrap();
    ds.set_spatial_ref(&gdal::spatial_ref::SpatialRef::from_epsg(32611).unwrap()).unwrap();
    let data: Vec<f32> = (0..w * h).map(|k| (50.0 + 0.01 * (k % w) as f64 + 0.02 * (k / w) as f64) as f32).collect();
    ds.rasterband(1).unwrap().write((0, 0), (w, h), &mut Buffer::new((w, h), data)).unwrap();
    drop(ds);
    let config = |read: &str| {
        format!(
            "name = \"big\"\nvariants = [\"minsum-vertical\"]\n[terrain]\nsource = \"file\"\npath = \"{}\"\n{read}\
             [aoi]\nlat_min = 32.735\nlat_max = 32.74\nlon_min = -117.245\nlon_max = -117.24\n\
             [camera]\npreset = \"zenmuse_x5s\"\n[mission]\naltitude_m = 120.0\noverlap = 0.4\n\
             [fleet]\nuavs = 1\nspeed_mps = 8.0\nendurance_s = 900.0\n[solver]\ntime_limit_s = 5.0\n",
            tif.display()
        )
    };
    let cfg = write_config(dir.path(), "big.toml", &config(""));
    let out = dir.path().join("out");
    let o = exe().arg("run").arg(&cfg).arg("--out").arg(&out).output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("terrain.read.window") && err.contains("2250000 points") && !err.contains("fitting"), "{err}");
    assert!(!out.exists());
    // the window it suggests, as given
    let at = err.find("terrain.read.window = {").unwrap() + "terrain.read.window = ".len();
    let window = &err[at..=at + err[at..].find('}').unwrap()];
    let cfg = write_config(dir.path(), "windowed.toml", &config(&format!("[terrain.read]\nwindow = {window}\n")));
    let o = exe().arg("run").arg(&cfg).arg("--out").arg(&out).output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!err.contains("terrain.read.window") && err.contains("fitting a NURBS surface"), "{err}");
}

/// `report --out` and `bench routing --out` replace only their own files (they overwrote any);
/// a take-off inside a no-fly zone is named as such (it was "no cell can be reached").
#[test]
fn report_and_bench_outputs_and_a_takeoff_in_a_zone_are_refused_by_name() {
    let dir = tempfile::tempdir().unwrap();
    let mine = dir.path().join("mine.md");
    std::fs::write(&mine, b"my notes").unwrap();
    let o = exe().arg("report").arg("--results").arg(root().join("results")).arg("--out").arg(&mine).output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && err.contains("mine.md") && err.contains("not a report"), "{err}");
    assert_eq!(std::fs::read(&mine).unwrap(), b"my notes");
    let ours = dir.path().join("ours.md");
    for _ in 0..2 {
        let o =
            exe().arg("report").arg("--results").arg(root().join("results")).arg("--out").arg(&ours).output().unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    }
    // bench routing: a user's CSV, and a user's file in the folder of per-solve files
    let inst = root().join("results/bench/routing/grid10x10-s130-seed1-sd-like.instance.json");
    let csv = dir.path().join("my.csv");
    std::fs::write(&csv, b"precious,data").unwrap();
    let bench = |out: &Path| {
        exe()
            .args(["bench", "routing"])
            .arg(&inst)
            .args(["--quick", "--only", "heuristic", "--out"])
            .arg(out)
            .output()
            .unwrap()
    };
    let o = bench(&csv);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && err.contains("my.csv") && err.contains("not a routing bench CSV"), "{err}");
    assert_eq!(std::fs::read(&csv).unwrap(), b"precious,data");
    let folder = dir.path().join("b");
    std::fs::create_dir(&folder).unwrap();
    std::fs::write(folder.join("notes.txt"), b"mine").unwrap();
    let o = bench(&dir.path().join("b.csv"));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && err.contains("notes.txt"), "{err}");
    assert!(!dir.path().join("b.csv").exists());
    let names: Vec<_> = std::fs::read_dir(&folder).unwrap().map(|e| e.unwrap().file_name()).collect();
    assert_eq!(names, ["notes.txt"]);
    // a --set of a key the plan sets per run is refused (it was accepted and then replaced)
    let o = exe()
        .args(["bench", "routing"])
        .arg(&inst)
        .args(["--quick", "--set", "time_limit_s=5", "--out"])
        .arg(dir.path().join("c.csv"))
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("time_limit_s=5") && err.contains("--quick"), "{err}");
    assert!(!dir.path().join("c.csv").exists());
    // the take-off (quick's, at [320, 340]) inside a no-fly zone
    let text = format!(
        "{}\n[[no_fly]]\nname = \"tower\"\npolygon_local = [[300.0, 300.0], [360.0, 300.0], [360.0, 380.0], [300.0, 380.0]]\n",
        quick_text()
    );
    let cfg = write_config(dir.path(), "zone.toml", &text);
    let o = exe().arg("run").arg(&cfg).arg("--out").arg(dir.path().join("zone_out")).output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("fleet.takeoff") && err.contains("tower"), "{err}");
}

/// A run whose every variant is infeasible, with exports configured, writes its results (the
/// statuses and why are its answer) and says no mission files were written; it used to fail on
/// the export, leaving nothing, which stopped a sweep at that point.
#[test]
fn a_run_with_nothing_to_fly_keeps_its_results_and_writes_no_mission_files() {
    let dir = tempfile::tempdir().unwrap();
    let text = quick_text().replace("endurance_s = 600.0", "endurance_s = 250.0");
    assert!(text.contains("formats = [\"qgc\", \"kml\"]"), "quick exports: the test needs them");
    let cfg = write_config(dir.path(), "short.toml", &text);
    let out = dir.path().join("short_out");
    let o = exe().arg("run").arg(&cfg).arg("--out").arg(&out).output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{err}");
    assert!(err.contains("no mission files written") && err.contains("no variant has routes"), "{err}");
    for why in ["infeasible", "waypoint 0 (node 1)", "round trip", "out of reach"] {
        assert!(err.contains(why), "the warning says why: {why}: {err}");
    }
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    let variants = summary["variants"].as_array().unwrap();
    assert_eq!(variants.len(), 4);
    assert!(variants.iter().all(|v| v["status"].as_str().unwrap().starts_with("infeasible")), "{summary}");
    assert!(!out.join("export").exists());
}

/// A terrain file without a CRS: the KML is written (marked not georeferenced, for viewing), but
/// a `.plan` or WPL mission, which has no room for that warning and would put the routes at the
/// placeholder 1° N 1° E for a ground station, is refused, by `run` before any work and by
/// `export`, naming terrain.read.crs.
#[test]
fn a_terrain_without_a_crs_gets_no_ground_station_mission() {
    let dir = tempfile::tempdir().unwrap();
    let asc = dir.path().join("flat.asc");
    let mut text = String::from("ncols 61\nnrows 61\nxllcenter 0\nyllcenter 0\ncellsize 5\n");
    for _ in 0..61 {
        text.push_str(&vec!["10"; 61].join(" "));
        text.push('\n');
    }
    std::fs::write(&asc, text).unwrap();
    let config = |formats: &str| {
        format!(
            "name = \"flat\"\nvariants = [\"minsum-vertical\"]\nsurface = \"bicubic\"\n[terrain]\nsource = \
             \"file\"\npath = \"{}\"\n[mission]\naltitude_m = 40.0\noverlap = 0.4\n[fleet]\nuavs = 2\nspeed_mps = \
             8.0\nendurance_s = 1500.0\n[solver]\ntime_limit_s = 5.0\nthreads = 1\n[export]\nformats = [{formats}]\n",
            asc.display()
        )
    };
    let out = dir.path().join("out");
    let cfg = write_config(dir.path(), "kml.toml", &config("\"kml\""));
    let o = exe().arg("run").arg(&cfg).arg("--out").arg(&out).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let kml = std::fs::read_to_string(out.join("export/minsum-vertical/uav1.kml")).unwrap();
    assert!(kml.contains("NOT GEOREFERENCED"), "the KML says so");
    for format in ["qgc", "wpl"] {
        let o = exe().arg("export").arg(&out).args(["--format", format]).output().unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{err}");
        assert!(err.contains("--format") && err.contains("flat.asc") && err.contains("terrain.read.crs"), "{err}");
    }
    let files: Vec<_> =
        std::fs::read_dir(out.join("export/minsum-vertical")).unwrap().map(|e| e.unwrap().file_name()).collect();
    assert!(files.iter().all(|f| !f.to_string_lossy().ends_with(".plan")), "{files:?}");
    let cfg = write_config(dir.path(), "plan.toml", &config("\"kml\", \"qgc\""));
    let o = exe().arg("run").arg(&cfg).arg("--out").arg(dir.path().join("plan_out")).output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("export.formats") && err.contains("terrain.read.crs"), "{err}");
    assert!(!err.contains("solving") && !err.contains("time limit"), "refused before the solve: {err}");
    assert!(!dir.path().join("plan_out").exists());
}

/// `export` flies each route with the legs the run checked for it: a routes file whose order is
/// not the one flown (here reversed: the same length, so the checker passes it) is refused. It
/// got the other route's raised legs by leg number, and flew 25 m inside a cliff.
#[test]
fn an_export_refuses_routes_other_than_those_checked() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("q");
    let cfg = write_config(dir.path(), "q.toml", &format!("variants = [\"minsum-vertical\"]\n{}", quick_text()));
    let o = exe().arg("run").arg(&cfg).arg("--out").arg(&out).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let p = out.join("routes_minsum-vertical.json");
    let mut v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&p).unwrap()).unwrap();
    let mut reversed = 0;
    for r in v["routes"].as_array_mut().unwrap() {
        let nodes = r["nodes"].as_array_mut().unwrap();
        if nodes.len() > 1 {
            nodes.reverse();
            reversed += 1;
        }
    }
    assert!(reversed > 0, "no route to reverse");
    std::fs::write(&p, serde_json::to_string(&v).unwrap()).unwrap();
    let x = dir.path().join("x");
    let o = exe().arg("export").arg(&out).args(["--format", "qgc", "--out"]).arg(&x).output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("flight_minsum-vertical.json") && err.contains("another route"), "{err}");
    assert!(!x.exists());
}

/// An output path under a file is named as such (the OS said only "File exists").
#[test]
fn an_output_under_a_file_is_named() {
    let dir = tempfile::tempdir().unwrap();
    let f = dir.path().join("afile");
    std::fs::write(&f, b"mine").unwrap();
    let o =
        exe().arg("run").arg(root().join("experiments/quick.toml")).arg("--out").arg(f.join("sub")).output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("--out") && err.contains("afile is a file, not a folder"), "{err}");
    let o = exe()
        .arg("export")
        .arg(root().join("results/quick"))
        .args(["--format", "kml", "--out"])
        .arg(&f)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("afile is a file, not a folder"), "{err}");
    assert_eq!(std::fs::read(&f).unwrap(), b"mine");
}

/// `fit CONFIG` reads only the config's `[terrain]` and `[fit]`: a config for a fit alone needs
/// no mission, camera or fleet, and a mission value the fit does not use is not held against it
/// (an independent check found both refused). A mistake in what it does read is still refused
/// by name.
#[test]
fn fit_of_a_config_reads_only_its_terrain_and_fit() {
    let dir = tempfile::tempdir().unwrap();
    let terrain = "[terrain]\nsource = \"synthetic\"\nkind = \"coastal\"\nwidth_m = 1000.0\nheight_m = 1000.0\n\
                   points_per_side = 40\nnoise_sigma_m = 0.1\nseed = 3\n";
    let fit_only = dir.path().join("fit_only.toml");
    std::fs::write(&fit_only, format!("name = \"f\"\n{terrain}[fit]\ntolerance_m = 2.0\n")).unwrap();
    let o = exe().arg("fit").arg(&fit_only).output().unwrap();
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(text.contains("tolerance E = 2 m") && text.contains("40 × 40"), "{text}");
    // a whole experiment whose mission a run would refuse still fits
    let q = std::fs::read_to_string(root().join("experiments/quick.toml")).unwrap();
    let bad_mission = dir.path().join("bad_mission.toml");
    std::fs::write(&bad_mission, q.replace("[mission]", "[mission]\nmax_agl_m_not_a_key = 1")).unwrap();
    let o = exe().arg("run").arg(&bad_mission).arg("--out").arg(dir.path().join("r")).output().unwrap();
    assert_eq!(o.status.code(), Some(2), "the run refuses it");
    let o = exe().arg("fit").arg(&bad_mission).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    // what the fit reads is checked
    for (toml, key) in [
        (format!("{terrain}[fit]\ntolerance_m = -1.0\n"), "tolerance_m"),
        (format!("{terrain}[fit]\ntolerence_m = 1.0\n"), "tolerence_m"),
        (terrain.replace("points_per_side = 40", "points_per_side = 2"), "points_per_side"),
    ] {
        let p = dir.path().join("bad.toml");
        std::fs::write(&p, toml).unwrap();
        let o = exe().arg("fit").arg(&p).output().unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{key}: {err}");
        assert!(err.contains(key) && err.contains("bad.toml"), "{key}: {err}");
    }
}

/// With `uavs = "auto"` and a normal-view variant, the normal view is sized too: on this mission
/// (36 waypoints, an endurance that barely covers the farthest round trip) 14 UAVs fly the
/// vertical view and the normal view needs 15, so 14 left the normal-view variant infeasible
/// (found by a sweep of fleet sizing). The fleet is the larger, and every variant flies.
#[test]
fn auto_fleet_sizes_the_normal_view_too() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = dir.path().join("tight.toml");
    std::fs::write(
        &cfg,
        r#"name = "tight"
variants = ["minsum-vertical", "minsum-normal"]
[terrain]
source = "synthetic"
kind = "coastal"
width_m = 700.0
height_m = 700.0
points_per_side = 96
noise_sigma_m = 0.1
seed = 7
[camera]
preset = "zenmuse_x5s"
[mission]
altitude_m = 150.0
overlap = 0.4
[fleet]
uavs = "auto"
speed_mps = 8.0
endurance_s = 311
[safety]
min_clearance_m = 30.0
max_agl_m = 150.0
[solver]
time_limit_s = 5
threads = 1
"#,
    )
    .unwrap();
    let out = dir.path().join("out");
    let o = exe().arg("run").arg(&cfg).arg("--out").arg(&out).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    let fs = &s["fleet_sizing"];
    let (v, n) = (fs["min_uavs"].as_u64().unwrap(), fs["normal_view_min_uavs"].as_u64().unwrap());
    assert_eq!(s["uavs"].as_u64(), Some(v.max(n)), "{fs}");
    for variant in s["variants"].as_array().unwrap() {
        assert_eq!(variant["checked"], true, "{} with {} UAVs: {}", variant["variant"], s["uavs"], variant["status"]);
    }
}

/// Input mistakes are exit code 2 and named where they are: a missing terrain file given on the
/// command line (was 1, as for an I/O failure; 2 when a config named it), and a bad `[terrain.read]`
/// value under its table's path (was "terrain.invalid input read.cell_m").
#[test]
fn a_missing_terrain_file_and_a_bad_read_value_are_input_errors_named_by_path() {
    let dir = tempfile::tempdir().unwrap();
    let missing = dir.path().join("nowhere.tif");
    let o = exe().arg("fit").arg(&missing).output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("nowhere.tif") && err.contains("not found"), "{err}");
    let cfg = dir.path().join("cell0.toml");
    std::fs::write(
        &cfg,
        format!(
            "name = \"c\"\n[terrain]\nsource = \"file\"\npath = {:?}\n[terrain.read]\ncell_m = 0.0\n",
            missing.display().to_string()
        ),
    )
    .unwrap();
    let o = exe().arg("fit").arg(&cfg).output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("cell0.toml") && err.contains("terrain.read.cell_m: 0"), "{err}");
}
