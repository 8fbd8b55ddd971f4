//! Kill tests: `terraplan run` is killed by SIGKILL, SIGTERM and SIGINT mid-run (once its
//! staging folder holds part of the new result) into an `--out` that already holds a good
//! result. The previous result must be intact (every file, byte for byte), and the next run
//! into the same `--out` must succeed and leave no `.out.partial-*`, `.out.old-*` or
//! `.out.lock` behind: the killed run's leftovers are recognised by their dead PID and tidied.
//! Signals are sent with `kill(1)`.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

fn exe() -> Command {
    Command::new(env!("CARGO_BIN_EXE_terraplan"))
}

/// The quick scenario with two variants, no exports and a solver limit long enough that the
/// run is still going when it is killed.
fn config_text() -> String {
    let q = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/experiments/quick.toml")).unwrap();
    let mut t: toml::Table = q.parse().unwrap();
    t.insert("name".into(), "killed".into());
    t.insert("variants".into(), toml::Value::Array(vec!["minsum-vertical".into(), "minmax-normal".into()]));
    t.remove("export");
    t["solver"].as_table_mut().unwrap().insert("time_limit_s".into(), 4.0.into());
    toml::to_string(&t).unwrap()
}

fn snapshot(dir: &Path) -> BTreeMap<PathBuf, Vec<u8>> {
    let mut m = BTreeMap::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap().flatten() {
            if e.file_type().unwrap().is_dir() {
                stack.push(e.path());
            } else {
                m.insert(e.path().strip_prefix(dir).unwrap().to_path_buf(), std::fs::read(e.path()).unwrap());
            }
        }
    }
    m
}

/// Names beside the output folder that a run leaves while it runs (or when killed).
fn run_litter(d: &Path) -> Vec<String> {
    std::fs::read_dir(d)
        .unwrap()
        .flatten()
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| n.starts_with(".out.partial-") || n.starts_with(".out.old-") || n == ".out.lock")
        .collect()
}

fn run_ok(d: &Path) {
    let out = exe().args(["run", "c.toml", "--out", "out"]).current_dir(d).output().unwrap();
    assert!(out.status.success(), "run failed: {:?}\n{}", out.status, String::from_utf8_lossy(&out.stderr));
}

/// Waits until the child's staging folder holds a file of the new result beyond its marker.
fn wait_for_staging(child: &mut Child, d: &Path) -> PathBuf {
    let staging = d.join(format!(".out.partial-{}", child.id()));
    let t0 = Instant::now();
    loop {
        if let Ok(rd) = std::fs::read_dir(&staging)
            && rd.flatten().any(|e| e.file_name() != ".terraplan-staging")
        {
            return staging;
        }
        if let Some(s) = child.try_wait().unwrap() {
            panic!("the run ended ({s:?}) before it could be killed mid-run; make config_text() slower");
        }
        assert!(t0.elapsed() < Duration::from_secs(60), "no staging folder after 60 s");
        std::thread::sleep(Duration::from_millis(10));
    }
}

fn kill_mid_run(signal: &str) {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    std::fs::write(d.join("c.toml"), config_text()).unwrap();
    run_ok(d);
    let good = snapshot(&d.join("out"));
    assert!(good.contains_key(Path::new("summary.json")));

    let mut child = exe()
        .args(["run", "c.toml", "--out", "out"])
        .current_dir(d)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let staging = wait_for_staging(&mut child, d);
    let k = Command::new("kill").arg(format!("-{signal}")).arg(child.id().to_string()).status().unwrap();
    assert!(k.success(), "kill -{signal} failed");
    let status = child.wait().unwrap();
    assert!(!status.success(), "SIG{signal}: the run exited 0");
    let err = String::from_utf8_lossy(
        &child
            .stderr
            .take()
            .map(|mut e| {
                let mut s = Vec::new();
                std::io::Read::read_to_end(&mut e, &mut s).unwrap();
                s
            })
            .unwrap_or_default(),
    )
    .to_string();
    assert!(!err.contains("panicked at"), "SIG{signal}: {err}");
    assert_eq!(snapshot(&d.join("out")), good, "SIG{signal}: the previous result changed");
    println!("SIG{signal}: exit {status:?}; left {:?} (staging there: {})", run_litter(d), staging.exists());

    // The next run tidies what the killed one left and replaces the result.
    run_ok(d);
    assert_eq!(run_litter(d), Vec::<String>::new(), "SIG{signal}: the next run left these behind");
    let fresh = snapshot(&d.join("out"));
    assert!(fresh.contains_key(Path::new("summary.json")) && fresh.contains_key(Path::new(".terraplan-result")));
    let names: Vec<String> =
        std::fs::read_dir(d).unwrap().flatten().map(|e| e.file_name().to_string_lossy().into_owned()).collect();
    let mut names = names;
    names.sort();
    assert_eq!(names, ["c.toml", "out"], "SIG{signal}: the folder holds only the config and the result");
}

#[test]
fn sigkill_mid_run_keeps_the_previous_result() {
    kill_mid_run("KILL");
}

#[test]
fn sigterm_mid_run_keeps_the_previous_result() {
    kill_mid_run("TERM");
}

#[test]
fn sigint_mid_run_keeps_the_previous_result() {
    kill_mid_run("INT");
}

/// A signal to a sweep's process alone (not its group, as `kill PID` or a job scheduler sends)
/// ends the point's child run too; it went on to its end, unowned.
#[test]
fn a_sweep_killed_alone_ends_its_child_run() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    // a point slow enough to be running when the sweep is killed: 100 cells, 4 UAVs, a 0 gap (~40 s)
    let mut t: toml::Table = config_text().parse().unwrap();
    t["mission"].as_table_mut().unwrap().insert("altitude_m".into(), 60.0.into());
    t["fleet"].as_table_mut().unwrap().insert("uavs".into(), 4.into());
    t["fleet"].as_table_mut().unwrap().insert("endurance_s".into(), 1500.0.into());
    t["solver"].as_table_mut().unwrap().insert("time_limit_s".into(), 30.0.into());
    t["solver"].as_table_mut().unwrap().insert("mip_rel_gap".into(), 0.0.into());
    std::fs::write(d.join("c.toml"), toml::to_string(&t).unwrap()).unwrap();
    std::fs::write(
        d.join("s.toml"),
        "name = \"killed\"\nbase = \"c.toml\"\nparallel = 1\n[[parameter]]\nkey = \"fleet.speed_mps\"\nvalues = [8.0]\n",
    )
    .unwrap();
    let mut sweep =
        exe().args(["sweep", "s.toml"]).current_dir(d).stdout(Stdio::null()).stderr(Stdio::null()).spawn().unwrap();
    let children = |pid: u32| -> Vec<u32> {
        let mut out = Vec::new();
        for task in std::fs::read_dir(format!("/proc/{pid}/task")).into_iter().flatten().flatten() {
            if let Ok(s) = std::fs::read_to_string(task.path().join("children")) {
                out.extend(s.split_whitespace().filter_map(|c| c.parse::<u32>().ok()));
            }
        }
        out
    };
    let t0 = Instant::now();
    let child = loop {
        if let Some(&c) = children(sweep.id()).first() {
            break c;
        }
        assert!(sweep.try_wait().unwrap().is_none(), "the sweep ended before its point started");
        assert!(t0.elapsed() < Duration::from_secs(60), "no child run after 60 s");
        std::thread::sleep(Duration::from_millis(20));
    };
    std::thread::sleep(Duration::from_millis(1500));
    let alive = |pid: u32| {
        std::fs::read_to_string(format!("/proc/{pid}/stat"))
            .map(|s| s.rsplit_once(')').map(|(_, rest)| !rest.trim_start().starts_with('Z')).unwrap_or(false))
            .unwrap_or(false)
    };
    assert!(alive(child), "the point's run ended by itself before the kill: make the point slower");
    let k = Command::new("kill").arg("-TERM").arg(sweep.id().to_string()).status().unwrap();
    assert!(k.success());
    sweep.wait().unwrap();
    let t1 = Instant::now();
    while alive(child) && t1.elapsed() < Duration::from_secs(10) {
        std::thread::sleep(Duration::from_millis(50));
    }
    let still = alive(child);
    if still {
        let _ = Command::new("kill").arg("-KILL").arg(child.to_string()).status();
    }
    assert!(!still, "the point's run {child} outlived its sweep by 10 s");
}
