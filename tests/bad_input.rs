//! The bad-input suite: the binary as a hostile but fair user meets it. Each case is an input (a
//! config, a terrain file, an instance, a results folder, an `--out`), the exit code it must end
//! with (2: bad input, the user's to fix; 1: a failure) and the words its message must hold (the
//! file, key or value, and what would be valid). Every case also must not panic (no "panicked
//! at", no death by a signal), must end within [`LIMIT_S`], and must leave nothing behind: no
//! output folder it did not have before (or the one it had, byte for byte), no staging, swap or
//! lock file beside it.
//!
//! The cases cover issue 14's classes: the data safety of `--out`, the caps, the panics and
//! aborts, non-metric instances, exports of broken results, the misleading messages, and every
//! config key's bounds (a walk over the resolved `experiments/quick.toml`: each numeric key at
//! −1e300, 1e300 and NaN, each key with a value of the wrong type, an unknown key in each table).
//! A case whose fix is in progress can be marked `pending` (reported, not failed). The summary line counts inputs tried, clean errors,
//! panics, hangs and wrong answers.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::OnceLock;
use std::time::{Duration, Instant};

/// A case slower than this is a hang (the refusals take milliseconds; the few that run the
/// pipeline on the tiny config a few seconds).
const LIMIT_S: f64 = 60.0;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn shared(rel: &str) -> Option<PathBuf> {
    let p = root().join("../shared/data").join(rel);
    p.exists().then_some(p)
}

/// The quick scenario shrunk: one minute of solver time at most, two variants, no exports.
fn tiny_text() -> String {
    let q = std::fs::read_to_string(root().join("experiments/quick.toml")).unwrap();
    let mut t: toml::Table = q.parse().unwrap();
    t.insert("name".into(), "tiny".into());
    t.insert("variants".into(), toml::Value::Array(vec!["minsum-vertical".into(), "minmax-normal".into()]));
    t.remove("export");
    t["solver"].as_table_mut().unwrap().insert("time_limit_s".into(), 2.0.into());
    toml::to_string(&t).unwrap()
}

fn tiny() -> toml::Table {
    tiny_text().parse().unwrap()
}

/// What the output folder must look like afterwards.
#[derive(Clone)]
enum Out {
    /// `out/` must not exist.
    Absent,
    /// `out/` exists before (these files) and must be unchanged after.
    Kept(Vec<(String, Vec<u8>)>),
    /// `out` is a file before (these bytes) and must be unchanged after.
    File(Vec<u8>),
}

#[derive(Clone)]
struct Case {
    name: String,
    /// Files written into the case's folder (relative path, bytes).
    files: Vec<(String, Vec<u8>)>,
    /// A results folder copied into the case's folder as `res/` (exports), with edits.
    results: bool,
    /// Arguments; the case's folder is the working directory.
    args: Vec<String>,
    code: i32,
    words: Vec<String>,
    out: Out,
    /// Why the case is known to fail today (the lead is fixing it), if it is.
    pending: Option<&'static str>,
}

fn case(name: &str, args: &[&str], code: i32, words: &[&str]) -> Case {
    Case {
        name: name.into(),
        files: Vec::new(),
        results: false,
        args: args.iter().map(|s| s.to_string()).collect(),
        code,
        words: words.iter().map(|s| s.to_string()).collect(),
        out: Out::Absent,
        pending: None,
    }
}

impl Case {
    fn file(mut self, rel: &str, bytes: impl Into<Vec<u8>>) -> Self {
        self.files.push((rel.into(), bytes.into()));
        self
    }
    fn out(mut self, out: Out) -> Self {
        self.out = out;
        self
    }
    fn results(mut self) -> Self {
        self.results = true;
        self
    }
    #[allow(dead_code)] // no case is pending today
    fn pending(mut self, why: &'static str) -> Self {
        self.pending = Some(why);
        self
    }
}

/// `terraplan run c.toml --out out` on a config.
fn run_config(name: &str, cfg: &str, code: i32, words: &[&str]) -> Case {
    case(name, &["run", "c.toml", "--out", "out"], code, words).file("c.toml", cfg)
}

/// The tiny config with `key` (dotted) set to `value` (TOML text), or removed when `None`.
fn with(key: &str, value: Option<&str>) -> String {
    let mut t = tiny();
    set(&mut t, key, value);
    toml::to_string(&t).unwrap()
}

fn set(t: &mut toml::Table, key: &str, value: Option<&str>) {
    let (path, leaf) = key.rsplit_once('.').map(|(p, l)| (Some(p), l)).unwrap_or((None, key));
    let mut table = t;
    if let Some(path) = path {
        for part in path.split('.') {
            table = table.entry(part).or_insert_with(|| toml::Value::Table(Default::default())).as_table_mut().unwrap();
        }
    }
    match value {
        Some(v) => {
            let parsed: toml::Table = format!("v = {v}").parse().unwrap();
            table.insert(leaf.into(), parsed["v"].clone());
        }
        None => {
            table.remove(leaf);
        }
    }
}

/// A results folder of one run of the tiny config, made once per test binary.
fn results_fixture() -> &'static Path {
    static DIR: OnceLock<(tempfile::TempDir, PathBuf)> = OnceLock::new();
    let (_, p) = DIR.get_or_init(|| {
        let d = tempfile::tempdir().unwrap();
        std::fs::write(d.path().join("tiny.toml"), tiny_text()).unwrap();
        let res = d.path().join("res");
        let out = Command::new(env!("CARGO_BIN_EXE_terraplan"))
            .args(["run", "tiny.toml", "--out", "res"])
            .current_dir(d.path())
            .output()
            .unwrap();
        assert!(out.status.success(), "the fixture run failed: {}", String::from_utf8_lossy(&out.stderr));
        (d, res)
    });
    p
}

fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for e in std::fs::read_dir(from).unwrap().flatten() {
        let t = to.join(e.file_name());
        if e.file_type().unwrap().is_dir() {
            copy_dir(&e.path(), &t)
        } else {
            std::fs::copy(e.path(), &t).map(|_| ()).unwrap()
        }
    }
}

/// Every file under `dir` with its bytes.
fn snapshot(dir: &Path) -> BTreeMap<PathBuf, Vec<u8>> {
    let mut m = BTreeMap::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).into_iter().flatten().flatten() {
            let p = e.path();
            if e.file_type().unwrap().is_dir() {
                stack.push(p);
            } else {
                m.insert(p.strip_prefix(dir).unwrap().to_path_buf(), std::fs::read(&p).unwrap());
            }
        }
    }
    m
}

#[derive(Debug, PartialEq)]
enum Verdict {
    Clean,
    Panic,
    Hang,
    Wrong,
}

/// Runs one case in a fresh folder: the verdict and what went wrong.
fn check(c: &Case) -> (Verdict, String) {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    for (rel, bytes) in &c.files {
        let p = d.join(rel);
        std::fs::create_dir_all(p.parent().unwrap()).unwrap();
        std::fs::write(p, bytes).unwrap();
    }
    match &c.out {
        Out::Absent => {}
        Out::Kept(files) => {
            for (rel, bytes) in files {
                let p = d.join("out").join(rel);
                std::fs::create_dir_all(p.parent().unwrap()).unwrap();
                std::fs::write(p, bytes).unwrap();
            }
        }
        Out::File(bytes) => std::fs::write(d.join("out"), bytes).unwrap(),
    }
    if c.results {
        copy_dir(results_fixture(), &d.join("res"));
        for (rel, bytes) in &c.files {
            if let Some(r) = rel.strip_prefix("res/") {
                std::fs::write(d.join("res").join(r), bytes).unwrap();
            }
        }
    }
    let res_before = c.results.then(|| snapshot(&d.join("res")));
    let before = snapshot(d);
    let t0 = Instant::now();
    let args: Vec<String> = c.args.iter().map(|a| a.replace("{dir}", &d.display().to_string())).collect();
    let mut child = Command::new(env!("CARGO_BIN_EXE_terraplan"))
        .args(&args)
        .current_dir(d)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let status = loop {
        if let Some(s) = child.try_wait().unwrap() {
            break Some(s);
        }
        if t0.elapsed().as_secs_f64() > LIMIT_S {
            let _ = child.kill();
            let _ = child.wait();
            break None;
        }
        std::thread::sleep(Duration::from_millis(5));
    };
    let out = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr).to_string();
    let Some(status) = status else { return (Verdict::Hang, format!("still running after {LIMIT_S} s")) };
    if err.contains("panicked at") || status.code().is_none() {
        return (Verdict::Panic, format!("{status:?}: {err}"));
    }
    let mut wrong = Vec::new();
    if status.code() != Some(c.code) {
        wrong.push(format!("exit code {:?}, expected {}", status.code(), c.code));
    }
    let missing: Vec<&String> = c.words.iter().filter(|w| !err.contains(w.as_str())).collect();
    if !missing.is_empty() {
        wrong.push(format!("message lacks {missing:?}"));
    }
    wrong.extend(leftovers(c, d, &before, res_before.as_ref()));
    if wrong.is_empty() {
        (Verdict::Clean, err)
    } else {
        (Verdict::Wrong, format!("{}; stderr: {err}", wrong.join("; ")))
    }
}

/// What a failed case left behind or changed.
fn leftovers(
    c: &Case,
    d: &Path,
    before: &BTreeMap<PathBuf, Vec<u8>>,
    res_before: Option<&BTreeMap<PathBuf, Vec<u8>>>,
) -> Vec<String> {
    let mut wrong = Vec::new();
    let after = snapshot(d);
    let new: Vec<&PathBuf> = after.keys().filter(|k| !before.contains_key(*k)).collect();
    let changed: Vec<&PathBuf> = before.keys().filter(|k| after.get(*k) != before.get(*k)).collect();
    if !new.is_empty() {
        wrong.push(format!("left behind {new:?}"));
    }
    if !changed.is_empty() {
        wrong.push(format!("changed or removed {changed:?}"));
    }
    let names: Vec<String> =
        std::fs::read_dir(d).unwrap().flatten().map(|e| e.file_name().to_string_lossy().into_owned()).collect();
    if let Some(n) = names.iter().find(|n| n.contains(".partial-") || n.contains(".old-") || n.ends_with(".lock")) {
        wrong.push(format!("left {n} beside the output"));
    }
    match &c.out {
        Out::Absent if d.join("out").exists() => wrong.push("made the output folder".into()),
        _ => {}
    }
    if let Some(rb) = res_before
        && &snapshot(&d.join("res")) != rb
    {
        wrong.push("changed the results folder (a partial export?)".into());
    }
    wrong
}

// ---------------------------------------------------------------- the cases

fn data_safety() -> Vec<Case> {
    let cfg = tiny_text();
    vec![
        run_config("out is a user's folder", &cfg, 2, &["out", "thesis.txt", "did not write"])
            .out(Out::Kept(vec![("thesis.txt".into(), b"years of work".to_vec())])),
        run_config("out is a user's file", &cfg, 2, &["out", "is a file"]).out(Out::File(b"mine".to_vec())),
        run_config("out is a result a user added to", &cfg, 2, &["notes.txt", "did not write"]).out(Out::Kept(vec![
            ("summary.json".into(), b"{}".to_vec()),
            (".terraplan-result".into(), b"summary.json\n".to_vec()),
            ("notes.txt".into(), b"mine".to_vec()),
        ])),
        // --out "." from the config's own folder: the config is the user's file
        case("out is .", &["run", "c.toml", "--out", "."], 2, &["--out", "folder name"]).file("c.toml", cfg.clone()),
        // --out "$PWD" from the config's own folder: the config is the user's file
        case("out is the working folder", &["run", "c.toml", "--out", "{dir}"], 2, &["c.toml", "did not write"])
            .file("c.toml", cfg.clone()),
        case("out is ..", &["run", "c.toml", "--out", ".."], 2, &["--out", ".."]).file("c.toml", cfg.clone()),
        case("out is /", &["run", "c.toml", "--out", "/"], 2, &["--out"]).file("c.toml", cfg.clone()),
    ]
}

fn caps() -> Vec<Case> {
    vec![
        run_config(
            "max_cells above its limit",
            &with("mission.max_cells", Some("10001")),
            2,
            &["mission.max_cells = 10001", "10000"],
        ),
        run_config("more cells than max_cells", &with("mission.max_cells", Some("5")), 2, &["max_cells", "5"]),
        run_config(
            "a 9,000-cell AOI",
            &{
                let mut t = tiny();
                set(&mut t, "mission.altitude_m", Some("31.0"));
                set(&mut t, "mission.overlap", Some("0.8"));
                toml::to_string(&t).unwrap()
            },
            2,
            &["max_cells = 3000", "10000"],
        ),
        run_config("uavs = 10000", &with("fleet.uavs", Some("10000")), 2, &["uavs = 10000", "1..=1000"]),
        run_config("altitude_m = 1e-6", &with("mission.altitude_m", Some("1e-6")), 2, &["mission.altitude_m", "1e-6"]),
        run_config("altitude_m = 0.02", &with("mission.altitude_m", Some("0.02")), 2, &["mission.altitude_m", "0.02"]),
        run_config(
            "points_per_side = 20001",
            &with("terrain.points_per_side", Some("20001")),
            2,
            &["points_per_side", "4..=20000"],
        ),
        terrain_file_case(
            "an ASCII grid of 10^18 cells",
            "big.asc",
            b"ncols 1000000000\nnrows 1000000000\nxllcorner 0\nyllcorner 0\ncellsize 1\n1 2 3\n",
            2,
            &["big.asc", "ESRI ASCII grid"],
        ),
    ]
}

/// The tiny config reading a terrain file `name` with `bytes`.
fn terrain_file_case(title: &str, name: &str, bytes: &[u8], code: i32, words: &[&str]) -> Case {
    let mut t = tiny();
    t.insert("terrain".into(), toml::Value::Table(format!("source = \"file\"\npath = \"{name}\"").parse().unwrap()));
    t.remove("aoi");
    t["fleet"].as_table_mut().unwrap().remove("takeoff");
    run_config(title, &toml::to_string(&t).unwrap(), code, words).file(name, bytes.to_vec())
}

fn terrain_files() -> Vec<Case> {
    let mut v = vec![
        terrain_file_case("an empty .hgt", "N36W117.hgt", b"", 2, &["N36W117.hgt"]),
        terrain_file_case("a .hgt of a wrong size", "N36W117.hgt", &[0u8; 5000], 2, &["N36W117.hgt", "size"]),
        terrain_file_case("an empty .tif", "a.tif", b"", 2, &["a.tif", "GeoTIFF"]),
        terrain_file_case("a text file named .tif", "a.tif", b"hello", 2, &["a.tif", "GeoTIFF"]),
        terrain_file_case("an empty .las", "a.las", b"", 2, &["a.las", "LAS"]),
        terrain_file_case("a LAS header only", "a.las", b"LASF\x00\x00", 2, &["a.las"]),
        terrain_file_case("an empty .xyz", "a.xyz", b"", 2, &["a.xyz"]),
        terrain_file_case("an XYZ of three points", "a.xyz", b"0 0 1\n1 0 1\n0 1 1\n", 2, &["a.xyz", "points"]),
        terrain_file_case("an XYZ of text", "a.xyz", b"x,y,z\na,b,c\nd,e,f\n", 2, &["a.xyz"]),
        terrain_file_case(
            "an ASCII grid with ncols -5",
            "a.asc",
            b"ncols -5\nnrows 3\nxllcorner 0\nyllcorner 0\ncellsize 1\n1 2 3\n",
            2,
            &["a.asc"],
        ),
        terrain_file_case("a terrain file of unknown type", "a.dat", b"1 2 3", 2, &["a.dat", "read.format"]),
        terrain_file_case(
            "an empty zip",
            "N36W117.hgt.zip",
            b"PK\x05\x06\0\0\0\0\0\0\0\0\0\0\0\0\0\0\0\0\0\0",
            2,
            &["N36W117.hgt.zip"],
        ),
    ];
    let mut dir = tiny();
    dir.insert("terrain".into(), toml::Value::Table("source = \"file\"\npath = \"tiles\"".parse().unwrap()));
    v.push(
        run_config(
            "a terrain path that is a folder",
            &toml::to_string(&dir).unwrap(),
            2,
            &["terrain.path", "tiles", "is a folder"],
        )
        .file("tiles/readme.txt", "x"),
    );
    let mut missing = tiny();
    missing.insert("terrain".into(), toml::Value::Table("source = \"file\"\npath = \"nowhere.hgt\"".parse().unwrap()));
    v.push(run_config(
        "a terrain file that is not there",
        &toml::to_string(&missing).unwrap(),
        2,
        &["terrain.path", "nowhere.hgt", "not found"],
    ));
    if let Some(p) = shared("srtm/N36W117_sub6.hgt") {
        // the Death Valley tile under Point Loma's name, zipped: name and contents disagree
        let mut z = zip::ZipWriter::new(std::io::Cursor::new(Vec::new()));
        z.start_file("N36W117.hgt", zip::write::SimpleFileOptions::default()).unwrap();
        std::io::Write::write_all(&mut z, &std::fs::read(p).unwrap()).unwrap();
        let bytes = z.finish().unwrap().into_inner();
        v.push(terrain_file_case(
            "a zip whose tile disagrees with its name",
            "N32W118.hgt.zip",
            &bytes,
            2,
            &["N32W118.hgt.zip", "N36W117", "disagree"],
        ));
    }
    v
}

fn instance_cases() -> Vec<Case> {
    let text = std::fs::read_to_string(results_fixture().join("instance_vertical.json")).unwrap();
    let inst: serde_json::Value = serde_json::from_str(&text).unwrap();
    let edit = |f: &dyn Fn(&mut serde_json::Value)| {
        let mut i = inst.clone();
        f(&mut i);
        serde_json::to_string(&i).unwrap()
    };
    let size = inst["dist"]["size"].as_u64().unwrap() as usize;
    let solve = |name: &str, json: String, code: i32, words: &[&str]| {
        case(name, &["solve", "i.json", "--time-limit", "2"], code, words).file("i.json", json)
    };
    let d01 = inst["dist"]["data"][1].as_f64().unwrap();
    let d12 = inst["dist"]["data"][size + 2].as_f64().unwrap();
    vec![
        solve(
            "a broken triangle inequality",
            edit(&|i| i["dist"]["data"][size + 2] = (d12 / 10.0).into()),
            2,
            &["i.json", "d[1][2]", "shorter than the straight line"],
        ),
        solve(
            "a nonzero diagonal",
            edit(&|i| i["dist"]["data"][0] = 50.0.into()),
            2,
            &["i.json", "d[0][0] = 50", "must be 0"],
        ),
        solve(
            "a depot distance ×10",
            edit(&|i| i["dist"]["data"][1] = (10.0 * d01).into()),
            2,
            &["i.json", "d[0][1]", "triangle inequality"],
        ),
        solve(
            "a short data array",
            edit(&|i| {
                i["dist"]["data"].as_array_mut().unwrap().pop();
            }),
            2,
            &["i.json", "entries", &format!("{size} × {size}")],
        ),
        solve("a negative distance", edit(&|i| i["dist"]["data"][1] = (-1.0).into()), 2, &["i.json", "-1", "≥ 0"]),
        solve("no UAVs", edit(&|i| i["fleet"]["uavs"] = 0.into()), 2, &["i.json", "uavs", "≥ 1"]),
        solve("an unknown key", edit(&|i| i["colour"] = "red".into()), 2, &["i.json", "colour"]),
        solve("a truncated instance", text[..text.len() / 2].to_string(), 2, &["i.json"]),
        solve("an empty instance", String::new(), 2, &["i.json"]),
        solve(
            "0 waypoints without a warm start",
            edit(&|i| {
                i["waypoints"] = serde_json::json!([]);
                i["waypoint_ids"] = serde_json::json!([]);
                i["dist"] = serde_json::json!({"size": 1, "data": [0.0]});
            }),
            // nothing to visit is a valid instance: the empty route set, optimal (HiGHS not run)
            0,
            &[],
        )
        .then_args(&["--warm-start", "none"]),
        case("a missing instance", &["solve", "nowhere.json"], 1, &["nowhere.json"]),
    ]
}

impl Case {
    fn then_args(mut self, more: &[&str]) -> Self {
        self.args.extend(more.iter().map(|s| s.to_string()));
        self
    }
}

fn export_cases() -> Vec<Case> {
    let res = results_fixture();
    let mission = std::fs::read_to_string(res.join("mission.json")).unwrap();
    let routes = std::fs::read_to_string(res.join("routes_minsum-vertical.json")).unwrap();
    let mut m: serde_json::Value = serde_json::from_str(&mission).unwrap();
    let one_view = {
        // a mission file lacking the vertical view
        let views = m.get_mut("waypoints").and_then(|v| v.as_object_mut());
        if let Some(v) = views {
            v.remove("vertical");
        }
        serde_json::to_string(&m).unwrap()
    };
    let mut r: serde_json::Value = serde_json::from_str(&routes).unwrap();
    if let Some(first) = r.pointer_mut("/routes/0/nodes/1") {
        *first = 99.into();
    }
    let node99 = serde_json::to_string(&r).unwrap();
    let export = |name: &str, file: &str, bytes: String, words: &[&str]| {
        case(name, &["export", "res", "--format", "qgc", "--variant", "minsum-vertical"], 2, words)
            .file(&format!("res/{file}"), bytes)
            .results()
    };
    vec![
        export("a mission lacking a view", "mission.json", one_view, &["mission.json", "vertical"]),
        export(
            "truncated routes",
            "routes_minsum-vertical.json",
            routes[..routes.len() / 2].into(),
            &["routes_minsum-vertical.json"],
        ),
        export("empty routes", "routes_minsum-vertical.json", String::new(), &["routes_minsum-vertical.json"]),
        export("routes naming node 99", "routes_minsum-vertical.json", node99, &["99"]),
        case(
            "an unknown variant",
            &["export", "res", "--format", "qgc", "--variant", "minsum-sideways"],
            2,
            &["minsum-sideways"],
        )
        .results(),
        case("an unknown format", &["export", "res", "--format", "shp"], 2, &["shp", "qgc"]).results(),
        case("a folder that is no result", &["export", "res", "--format", "qgc"], 2, &["res"])
            .file("res/readme.txt", "x"),
    ]
}

fn misleading_messages() -> Vec<Case> {
    // (an infeasible fleet with exports is a run's result, not a refusal: tests/cli.rs
    // a_run_with_nothing_to_fly_keeps_its_results_and_writes_no_mission_files)
    vec![
        run_config(
            "an endurance spent on the climb",
            &with("fleet.endurance_s", Some("120.0")),
            2,
            &["fleet.endurance_s", "nothing is left"],
        ),
        run_config(
            "endurance_s = 1e300",
            &with("fleet.endurance_s", Some("1e300")),
            2,
            &["fleet.endurance_s = 1e300", "86400"],
        ),
        run_config("uavs = 2.5", &with("fleet.uavs", Some("2.5")), 2, &["uavs = 2.5", "whole number"]),
        run_config("uavs = \"many\"", &with("fleet.uavs", Some("\"many\"")), 2, &["many", "auto"]),
        run_config("name = \"..\"", &with("name", Some("\"..\"")), 2, &["name", "\"..\""]),
        run_config("name = \"a/b\"", &with("name", Some("\"a/b\"")), 2, &["name", "slashes"]),
        run_config("name = \"\"", &with("name", Some("\"\"")), 2, &["name"]),
        case("a config that is not there", &["run", "nowhere.toml"], 1, &["nowhere.toml"]),
        case("a config that is a folder", &["run", "cfg"], 1, &["cfg"]).file("cfg/x", "x"),
        run_config("a config that is not TOML", "name = [", 2, &["c.toml"]),
        run_config("an empty config", "", 2, &["c.toml", "name"]),
        case("an unknown command", &["fly"], 2, &["fly"]),
        case("solve --objective sideways", &["solve", "i.json", "--objective", "sideways"], 2, &["sideways", "minsum"]),
        case("fit --degree 0,3", &["fit", "a.xyz", "--degree", "0,3"], 2, &["0,3", "1..=9"]),
        case("solve --set of an unknown key", &["solve", "i.json", "--set", "colour=3"], 2, &["colour"])
            .file("i.json", std::fs::read(results_fixture().join("instance_vertical.json")).unwrap()),
        case(
            "solve --set of a key its own flag sets",
            &["solve", "i.json", "--formulation", "paper", "--set", "formulation=heuristic"],
            2,
            &["formulation", "--formulation"],
        )
        .file("i.json", std::fs::read(results_fixture().join("instance_vertical.json")).unwrap()),
    ]
}

/// Keys for which 1e300 is a meaningful value ("no limit"), not refused; runs of them are not
/// part of this suite (they would run the whole pipeline).
const HUGE_IS_VALID: [(&str, &str); 6] = [
    ("fit.tolerance_m", "any fit error is accepted: the coarsest surface"),
    ("fit.inversion_eps1_m", "a point-inversion convergence tolerance: converged at once"),
    ("safety.max_agl_m", "no altitude limit, where the airspace allows it"),
    ("solver.time_limit_s", "no time limit (src/routing/settings.rs, the lead's)"),
    ("solver.heuristic_time_limit_s", "no heuristic time limit (src/routing/settings.rs, the lead's)"),
    ("fit.guarantee_time_limit_s", "no time limit on the max-error guarantee (a safety net only)"),
];

/// Every key of the resolved tiny config: numeric keys at −1e300, 1e300 and NaN, every key
/// with a value of the wrong type, and an unknown key in every table.
fn config_walk() -> Vec<Case> {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("tiny.toml");
    std::fs::write(&p, tiny_text()).unwrap();
    let cfg = terraplan::experiment::Config::load(&p).unwrap();
    let resolved: toml::Table = toml::from_str(&toml::to_string(&cfg).unwrap()).unwrap();
    let mut leaves = Vec::new();
    walk(&resolved, "", &mut leaves);
    let mut v = Vec::new();
    let base = toml::to_string(&resolved).unwrap();
    for (key, value) in &leaves {
        let leaf = key.rsplit('.').next().unwrap();
        let mut bad = |title: String, val: &str, words: Vec<String>| {
            let mut t: toml::Table = base.parse().unwrap();
            set(&mut t, key, Some(val));
            let w: Vec<&str> = words.iter().map(|s| s.as_str()).collect();
            v.push(run_config(&title, &toml::to_string(&t).unwrap(), 2, &w));
        };
        match value {
            toml::Value::Integer(_) | toml::Value::Float(_) => {
                for x in ["-1e300", "1e300", "nan"] {
                    if x == "1e300" && HUGE_IS_VALID.iter().any(|(k, _)| k == key) {
                        continue;
                    }
                    bad(format!("{key} = {x}"), x, vec![leaf.to_string()]);
                }
                bad(format!("{key} as text"), "\"ten\"", vec![leaf.to_string(), "ten".into()]);
            }
            toml::Value::String(_) => bad(format!("{key} as a number"), "7", vec![leaf.to_string()]),
            toml::Value::Boolean(_) => bad(format!("{key} as text"), "\"yes\"", vec![leaf.to_string()]),
            toml::Value::Array(_) => bad(format!("{key} as a number"), "7", vec![leaf.to_string()]),
            _ => {}
        }
    }
    let mut tables = vec![String::new()];
    collect_tables(&resolved, "", &mut tables);
    for t in tables {
        let key = if t.is_empty() { "colour".to_string() } else { format!("{t}.colour") };
        let mut tt: toml::Table = base.parse().unwrap();
        set(&mut tt, &key, Some("1"));
        v.push(run_config(&format!("unknown key {key}"), &toml::to_string(&tt).unwrap(), 2, &["colour"]));
    }
    v
}

fn walk(t: &toml::Table, prefix: &str, out: &mut Vec<(String, toml::Value)>) {
    for (k, v) in t {
        let key = if prefix.is_empty() { k.clone() } else { format!("{prefix}.{k}") };
        match v {
            toml::Value::Table(sub) => walk(sub, &key, out),
            other => out.push((key, other.clone())),
        }
    }
}

fn collect_tables(t: &toml::Table, prefix: &str, out: &mut Vec<String>) {
    for (k, v) in t {
        if let toml::Value::Table(sub) = v {
            let key = if prefix.is_empty() { k.clone() } else { format!("{prefix}.{k}") };
            out.push(key.clone());
            collect_tables(sub, &key, out);
        }
    }
}

/// Keys the resolved config does not show (absent options) and cross-key rules.
fn optional_keys() -> Vec<Case> {
    let r = |title: &str, key: &str, val: &str, words: &[&str]| run_config(title, &with(key, Some(val)), 2, words);
    vec![
        r("gsd_m with altitude_m", "mission.gsd_m", "0.05", &["gsd_m", "not both"]),
        run_config("neither gsd_m nor altitude_m", &with("mission.altitude_m", None), 2, &["gsd_m", "altitude_m"]),
        r("front_overlap alone", "mission.front_overlap", "0.6", &["front_overlap", "both"]),
        r("front_overlap = 1", "mission.front_overlap", "1.0", &["mission.front_overlap = 1", "[0, 1)"]),
        r("aoi.lat_min on a synthetic terrain", "aoi.lat_min", "32.0", &["aoi"]),
        r("aoi.min_cell_coverage = 2", "aoi.min_cell_coverage", "2.0", &["aoi.min_cell_coverage = 2", "[0, 1]"]),
        r("aoi.max_cell_void = -1", "aoi.max_cell_void", "-1.0", &["aoi.max_cell_void = -1", "[0, 1]"]),
        r("aoi x_max outside the terrain", "aoi.x_max", "5800.0", &["aoi", "extent"]),
        r("aoi x_min > x_max", "aoi.x_min", "590.0", &["aoi", "x_min < x_max"]),
        r("takeoff outside the terrain", "fleet.takeoff", "[1e6, 1e6]", &["takeoff"]),
        r("takeoff of one number", "fleet.takeoff", "[1.0]", &["takeoff"]),
        r("a camera with a zero focal length", "camera.focal_mm", "0.0", &["focal_mm"]),
        r("a camera of 0 pixels", "camera.image_width_px", "0", &["camera.image_", "1 × 1"]),
        r("an unknown camera", "camera.preset", "\"brownie\"", &["brownie", "zenmuse_x5s"]),
        r("no variants", "variants", "[]", &["variants", "minsum-vertical"]),
        r("an unknown variant", "variants", "[\"minsum-sideways\"]", &["minsum-sideways", "minsum-vertical"]),
        r("an unknown export format", "export.formats", "[\"shp\"]", &["shp", "qgc"]),
        r("hold_s = 61", "export.options.hold_s", "61.0", &["hold_s", "60"]),
        r("a no-fly zone without a polygon", "no_fly", "[{name = \"x\"}]", &["no_fly[0]", "polygon"]),
        r("a no-fly zone of two points", "no_fly", "[{polygon_local = [[0.0, 0.0], [1.0, 1.0]]}]", &["no_fly[0]"]),
        r("an aoi polygon file that is not there", "aoi.polygon_file", "\"nowhere.geojson\"", &["polygon_file"]),
        r("a synthetic terrain of an unknown kind", "terrain.kind", "\"alpine\"", &["alpine", "coastal", "desert"]),
        r("an unknown surface", "surface", "\"mesh\"", &["mesh", "nurbs"]),
        r("an unknown formulation", "solver.formulation", "\"magic\"", &["magic", "two-commodity"]),
        r("an unknown endurance model", "fleet.endurance_model", "\"hopeful\"", &["hopeful", "flown"]),
    ]
}

fn all_cases() -> Vec<Case> {
    let mut v = Vec::new();
    for group in [
        data_safety(),
        caps(),
        terrain_files(),
        instance_cases(),
        export_cases(),
        misleading_messages(),
        optional_keys(),
        config_walk(),
    ] {
        v.extend(group);
    }
    v
}

/// Runs `cases` two at a time; returns (case, verdict, detail) per case.
fn run_all(cases: &[Case]) -> Vec<(Case, Verdict, String)> {
    let next = std::sync::atomic::AtomicUsize::new(0);
    let results = std::sync::Mutex::new(Vec::new());
    std::thread::scope(|s| {
        for _ in 0..2 {
            s.spawn(|| {
                loop {
                    let k = next.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                    let Some(c) = cases.get(k) else { break };
                    let (v, detail) = check(c);
                    results.lock().unwrap().push((k, v, detail));
                }
            });
        }
    });
    let mut r = results.into_inner().unwrap();
    r.sort_by_key(|x| x.0);
    r.into_iter().map(|(k, v, d)| (cases[k].clone(), v, d)).collect()
}

fn report(results: &[(Case, Verdict, String)], strict_pending: bool) {
    let count = |v: Verdict| results.iter().filter(|r| r.1 == v).count();
    println!(
        "BAD-INPUT: tried {} clean {} panics {} hangs {} wrong {} (pending: {})",
        results.len(),
        count(Verdict::Clean),
        count(Verdict::Panic),
        count(Verdict::Hang),
        count(Verdict::Wrong),
        results.iter().filter(|r| r.0.pending.is_some()).count()
    );
    let mut failed = Vec::new();
    for (c, v, detail) in results {
        if *v == Verdict::Clean {
            continue;
        }
        let line = format!("[{:?}] {}: {}", v, c.name, detail.chars().take(700).collect::<String>());
        match c.pending {
            Some(why) if !strict_pending => println!("pending ({why}) {line}"),
            _ => failed.push(line),
        }
    }
    assert!(failed.is_empty(), "{} bad-input case(s) failed:\n{}", failed.len(), failed.join("\n\n"));
}

#[test]
fn bad_inputs_are_refused_cleanly() {
    let cases: Vec<Case> = all_cases();
    let results = run_all(&cases);
    report(&results, false);
}
