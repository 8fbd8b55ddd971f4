//! Regression checks and sweeps as a user runs them: `terraplan check` passes on the committed
//! baseline and fails, with a readable diff, on a perturbed one; a sweep killed midway and
//! restarted finishes with every point run exactly once.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

fn exe() -> Command {
    Command::new(env!("CARGO_BIN_EXE_terraplan"))
}

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

#[test]
fn check_passes_on_the_committed_baseline_and_fails_on_a_perturbed_one() {
    let base = root().join("results/baselines/quick.json");
    let text = std::fs::read_to_string(&base).expect("committed baseline results/baselines/quick.json");
    let dir = tempfile::tempdir().unwrap();

    let ok = exe()
        .current_dir(root())
        .args(["check", "experiments/quick.toml", "--baselines"])
        .arg(root().join("results/baselines"))
        .output()
        .unwrap();
    assert!(ok.status.success(), "check failed on the committed baseline:\n{}", String::from_utf8_lossy(&ok.stdout));

    // A baseline whose objective is 5 % better than anything reachable must be reported.
    let mut v: serde_json::Value = serde_json::from_str(&text).unwrap();
    let obj = v["variants"][0]["objective_value"].as_f64().unwrap();
    v["variants"][0]["objective_value"] = serde_json::json!(obj * 0.95);
    // …and a gap that was smaller than it can be now.
    v["variants"][1]["gap"] = serde_json::json!(-1.0);
    std::fs::write(dir.path().join("quick.json"), serde_json::to_string_pretty(&v).unwrap()).unwrap();
    let bad = exe()
        .current_dir(root())
        .args(["check", "experiments/quick.toml", "--baselines"])
        .arg(dir.path())
        .output()
        .unwrap();
    let out = String::from_utf8_lossy(&bad.stdout);
    assert!(!bad.status.success(), "check passed on a perturbed baseline:\n{out}");
    let name0 = v["variants"][0]["variant"].as_str().unwrap();
    let name1 = v["variants"][1]["variant"].as_str().unwrap();
    assert!(out.contains("objective") && out.contains(name0), "diff lacks the objective regression:\n{out}");
    assert!(out.contains("gap") && out.contains(name1), "diff lacks the gap regression:\n{out}");
}

fn write_sweep(dir: &Path) -> PathBuf {
    let quick = std::fs::read_to_string(root().join("experiments/quick.toml")).unwrap();
    // A smaller, faster base: 9 cells.
    let base = quick.replace("x_max = 580.0", "x_max = 450.0").replace("y_max = 600.0", "y_max = 470.0");
    std::fs::write(dir.join("base.toml"), base).unwrap();
    let sweep = format!(
        "name = \"t\"\nbase = \"base.toml\"\nparallel = 2\noutput = \"{}\"\n[[parameter]]\nkey = \"fleet.endurance_s\"\nvalues = [500.0, 600.0, 700.0, 800.0, 900.0, 1000.0]\n",
        dir.join("out").display()
    );
    let p = dir.join("sweep.toml");
    std::fs::write(&p, sweep).unwrap();
    p
}

fn runs_per_point(out: &Path) -> BTreeMap<String, usize> {
    let mut m = BTreeMap::new();
    if let Ok(text) = std::fs::read_to_string(out.join("runs.jsonl")) {
        for line in text.lines() {
            let v: serde_json::Value = serde_json::from_str(line).unwrap();
            *m.entry(v["point"].as_str().unwrap().to_string()).or_insert(0) += 1;
        }
    }
    m
}

#[test]
fn a_killed_sweep_resumes_and_runs_every_point_exactly_once() {
    let dir = tempfile::tempdir().unwrap();
    let sweep = write_sweep(dir.path());
    let out = dir.path().join("out");

    // Start the sweep in its own process group and kill the whole group (as a terminal's Ctrl-C
    // or a batch scheduler would) once the first point has finished; the other point in flight
    // dies half-way.
    use std::os::unix::process::CommandExt;
    let mut child =
        exe().arg("sweep").arg(&sweep).stderr(Stdio::null()).stdout(Stdio::null()).process_group(0).spawn().unwrap();
    let t = Instant::now();
    while runs_per_point(&out).is_empty() && t.elapsed() < Duration::from_secs(120) {
        std::thread::sleep(Duration::from_millis(20));
    }
    let pgid = child.id();
    let _ = Command::new("kill").args(["-KILL", "--", &format!("-{pgid}")]).status();
    let _ = child.wait();
    let before = runs_per_point(&out);
    assert!(!before.is_empty(), "no point finished before the kill");

    // A controlled interruption too: one more point, then stop.
    let st = exe().arg("sweep").arg(&sweep).arg("--max-points").arg("1").stderr(Stdio::null()).status().unwrap();
    assert!(st.success());

    let st = exe().arg("sweep").arg(&sweep).stderr(Stdio::null()).status().unwrap();
    assert!(st.success());
    let after = runs_per_point(&out);
    assert_eq!(after.len(), 6, "every point finished: {after:?}");
    // A point killed mid-run has no summary and is re-run once; a finished one never again.
    for (p, n) in &after {
        assert_eq!(*n, 1, "point {p} ran {n} times");
    }
    let csv = std::fs::read_to_string(out.join("sweep.csv")).unwrap();
    assert_eq!(csv.lines().count(), 1 + 6 * 4, "one row per point and variant:\n{csv}");
    assert!(out.join("sweep.png").is_file() && out.join("sweep.svg").is_file());
    // Nothing half-written is left.
    let partial = std::fs::read_dir(out.join("points"))
        .unwrap()
        .flatten()
        .any(|e| e.file_name().to_string_lossy().contains("partial"));
    // (the point's own run tidies a killed run's staging folder: a zombie PID counts as dead)
    assert!(!partial);
}

/// The race the kill above can hit: a point's run finished (its summary is in place) but the
/// sweep died before logging it. The next start logs it once and runs nothing again.
#[test]
fn a_finished_but_unlogged_point_is_logged_on_resume_not_rerun() {
    let dir = tempfile::tempdir().unwrap();
    let sweep = write_sweep(dir.path());
    let text = std::fs::read_to_string(&sweep).unwrap();
    let two = text.replace("values = [500.0, 600.0, 700.0, 800.0, 900.0, 1000.0]", "values = [500.0, 600.0]");
    assert_ne!(two, text);
    std::fs::write(&sweep, two).unwrap();
    let out = dir.path().join("out");
    assert!(exe().arg("sweep").arg(&sweep).stderr(Stdio::null()).status().unwrap().success());
    assert_eq!(runs_per_point(&out).len(), 2);
    let stamp =
        |p: &str| std::fs::metadata(out.join("points").join(p).join("summary.json")).unwrap().modified().unwrap();
    let before = stamp("fleet.endurance_s=600.0");
    // Drop the second point's log line, as a kill between its rename and its log would.
    let log = std::fs::read_to_string(out.join("runs.jsonl")).unwrap();
    let kept: Vec<&str> = log.lines().filter(|l| !l.contains("endurance_s=600.0")).collect();
    std::fs::write(out.join("runs.jsonl"), kept.join("\n") + "\n").unwrap();
    let res = exe().arg("sweep").arg(&sweep).output().unwrap();
    assert!(res.status.success());
    assert!(String::from_utf8_lossy(&res.stderr).contains("0 to run"), "{}", String::from_utf8_lossy(&res.stderr));
    let after = runs_per_point(&out);
    assert_eq!(after.values().copied().collect::<Vec<_>>(), vec![1, 1], "{after:?}");
    assert!(std::fs::read_to_string(out.join("runs.jsonl")).unwrap().contains("\"logged_on_resume\":true"));
    assert_eq!(stamp("fleet.endurance_s=600.0"), before, "the finished point was run again");
}

#[test]
fn bad_sweep_files_are_refused_by_name() {
    let dir = tempfile::tempdir().unwrap();
    let sweep = write_sweep(dir.path());
    let text = std::fs::read_to_string(&sweep).unwrap().replace("fleet.endurance_s", "fleet.colour");
    std::fs::write(&sweep, text).unwrap();
    let out = exe().arg("sweep").arg(&sweep).output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(err.contains("fleet.colour") && err.contains("fleet.endurance_s"), "{err}");
}

/// A sweep writes only into a new or empty folder, or its own: a user's folder (here with a
/// `points/*.partial-*` folder, which a sweep used to delete, and a `sweep.csv` of theirs, which
/// it replaced) and another sweep's folder are refused before anything runs, and left as they were.
#[test]
fn a_sweep_never_writes_into_a_folder_it_did_not_start() {
    let dir = tempfile::tempdir().unwrap();
    let sweep = write_sweep(dir.path());
    let out = dir.path().join("out");
    std::fs::create_dir_all(out.join("points/site.partial-2024")).unwrap();
    std::fs::write(out.join("points/site.partial-2024/data.csv"), b"field data").unwrap();
    std::fs::write(out.join("sweep.csv"), b"my,own,table").unwrap();
    let res = exe().arg("sweep").arg(&sweep).output().unwrap();
    let err = String::from_utf8_lossy(&res.stderr);
    assert_eq!(res.status.code(), Some(2), "{err}");
    assert!(err.contains("points, sweep.csv") && err.contains("no .terraplan-sweep"), "{err}");
    assert_eq!(std::fs::read(out.join("points/site.partial-2024/data.csv")).unwrap(), b"field data");
    assert_eq!(std::fs::read(out.join("sweep.csv")).unwrap(), b"my,own,table");
    let names: Vec<_> = std::fs::read_dir(&out).unwrap().map(|e| e.unwrap().file_name()).collect();
    assert_eq!(names.len(), 2, "{names:?}");
    // another sweep's folder
    std::fs::remove_dir_all(&out).unwrap();
    std::fs::create_dir_all(&out).unwrap();
    std::fs::write(out.join(".terraplan-sweep"), "terraplan sweep other\n").unwrap();
    let res = exe().arg("sweep").arg(&sweep).output().unwrap();
    let err = String::from_utf8_lossy(&res.stderr);
    assert_eq!(res.status.code(), Some(2), "{err}");
    assert!(err.contains("another sweep (other)"), "{err}");
    assert!(!out.join("points").exists());
}

/// A resumed sweep reruns a point whose config changed since it ran (an edited base here), and
/// only that: a finished point counts as done only for the config it was run from.
#[test]
fn a_resumed_sweep_reruns_points_whose_config_changed() {
    let dir = tempfile::tempdir().unwrap();
    let sweep = write_sweep(dir.path());
    let text = std::fs::read_to_string(&sweep).unwrap();
    std::fs::write(&sweep, text.replace("values = [500.0, 600.0, 700.0, 800.0, 900.0, 1000.0]", "values = [600.0]"))
        .unwrap();
    assert!(exe().arg("sweep").arg(&sweep).stderr(Stdio::null()).status().unwrap().success());
    let again = exe().arg("sweep").arg(&sweep).output().unwrap();
    assert!(String::from_utf8_lossy(&again.stderr).contains("0 to run"), "{}", String::from_utf8_lossy(&again.stderr));
    let base = dir.path().join("base.toml");
    let b = std::fs::read_to_string(&base).unwrap();
    std::fs::write(&base, b.replace("speed_mps = 8.0", "speed_mps = 9.0")).unwrap();
    let res = exe().arg("sweep").arg(&sweep).output().unwrap();
    let err = String::from_utf8_lossy(&res.stderr);
    assert!(res.status.success() && err.contains("1 to run"), "{err}");
    let out = dir.path().join("out");
    let cfg = std::fs::read_to_string(out.join("points/fleet.endurance_s=600.0/config.toml")).unwrap();
    assert!(cfg.contains("speed_mps = 9.0"), "the point was run again with the edited base");
}
