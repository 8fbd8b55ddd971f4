//! Resumable parameter sweeps over one or two config keys.
//!
//! A sweep file names a base config and one or two parameters (dotted config keys with lists of
//! values). Each point is the base config with those keys set, run as its own `terraplan run`
//! process (so HiGHS's per-process thread pool and any crash stay within the point) into
//! `<out>/points/<point-id>/`. A point whose folder holds a `summary.json` is done: runs stage
//! their output and rename it into place, so a killed sweep leaves no half-finished point, and a
//! restarted sweep runs only the points that are missing — nothing lost, nothing run twice.
//! Every finished run appends one line to `<out>/runs.jsonl`, which the tests read to prove it; a run
//! that finished in a sweep killed before it could log it is logged by the next start
//! (`"logged_on_resume": true`), so every point done has exactly one line.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::Mutex;

use serde::{Deserialize, Serialize};

use super::config::Config;
use super::results::{ResultRow, Summary};
use crate::io::write_atomic;
use crate::{Error, Result};

/// A sweep file.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SweepSpec {
    pub name: String,
    #[serde(default)]
    pub description: String,
    /// The base experiment config, relative to the sweep file.
    pub base: PathBuf,
    /// One or two parameters; the points are their Cartesian product.
    pub parameter: Vec<Parameter>,
    /// How many points run at once (each point's solver uses the base config's threads).
    #[serde(default = "one")]
    pub parallel: usize,
    /// Output folder (relative to the working directory); `results/sweeps/<name>` by default.
    #[serde(default)]
    pub output: Option<PathBuf>,
}

fn one() -> usize {
    1
}

/// A swept config key.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Parameter {
    /// Dotted key of the experiment config, e.g. `fleet.endurance_s`, `mission.overlap`.
    pub key: String,
    pub values: Vec<toml::Value>,
}

/// One point of a sweep.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Point {
    pub id: String,
    pub values: Vec<(String, toml::Value)>,
}

/// The keys a sweep may vary (what the issue names, spelled as config keys).
pub const SWEEPABLE: &[&str] = &[
    "fleet.endurance_s",
    "fleet.speed_mps",
    "fleet.uavs",
    "mission.overlap",
    "mission.gsd_m",
    "mission.altitude_m",
    "fit.tolerance_m",
    "solver.time_limit_s",
    "solver.formulation",
    "solver.mip_rel_gap",
];

fn value_label(v: &toml::Value) -> String {
    match v {
        toml::Value::String(s) => s.clone(),
        other => other.to_string(),
    }
}

fn set_dotted(doc: &mut toml::Table, key: &str, v: toml::Value) -> Result<()> {
    let parts: Vec<&str> = key.split('.').collect();
    let mut t = doc;
    for p in &parts[..parts.len() - 1] {
        t = t
            .entry(p.to_string())
            .or_insert_with(|| toml::Value::Table(toml::Table::new()))
            .as_table_mut()
            .ok_or_else(|| Error::input("sweep parameter", format!("{key}: {p} is not a table")))?;
    }
    t.insert(parts[parts.len() - 1].to_string(), v);
    Ok(())
}

impl SweepSpec {
    pub fn load(path: &Path) -> Result<(SweepSpec, PathBuf)> {
        let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
        let file = path.display().to_string();
        let spec: SweepSpec =
            toml::from_str(&text).map_err(|e| Error::Config { file: file.clone(), message: e.to_string() })?;
        let base = path.parent().unwrap_or(Path::new(".")).join(&spec.base);
        let bad = |m: String| Error::Config { file: file.clone(), message: m };
        if spec.parameter.is_empty() || spec.parameter.len() > 2 {
            return Err(bad(format!("{} [[parameter]] tables: give one or two", spec.parameter.len())));
        }
        for p in &spec.parameter {
            if !SWEEPABLE.contains(&p.key.as_str()) {
                return Err(bad(format!(
                    "parameter.key = {:?}: not sweepable; valid keys are {}",
                    p.key,
                    SWEEPABLE.join(", ")
                )));
            }
            if p.values.is_empty() {
                return Err(bad(format!("parameter {:?} has no values", p.key)));
            }
        }
        if spec.parallel == 0 {
            return Err(bad("parallel = 0: must be ≥ 1".into()));
        }
        if !base.is_file() {
            return Err(bad(format!(
                "base = {:?}: file not found (looked for {})",
                spec.base.display(),
                base.display()
            )));
        }
        Ok((spec, base))
    }

    pub fn output_dir(&self) -> PathBuf {
        self.output.clone().unwrap_or_else(|| PathBuf::from("results/sweeps").join(&self.name))
    }

    /// The Cartesian product of the parameters' values.
    pub fn points(&self) -> Vec<Point> {
        let mut pts: Vec<Vec<(String, toml::Value)>> = vec![vec![]];
        for p in &self.parameter {
            pts = pts
                .into_iter()
                .flat_map(|acc| {
                    p.values.iter().map(move |v| {
                        let mut a = acc.clone();
                        a.push((p.key.clone(), v.clone()));
                        a
                    })
                })
                .collect();
        }
        pts.into_iter()
            .map(|values| {
                let id = values
                    .iter()
                    .map(|(k, v)| format!("{}={}", k, value_label(v)))
                    .collect::<Vec<_>>()
                    .join(",")
                    .replace(['/', ' '], "_");
                Point { id, values }
            })
            .collect()
    }
}

/// Writes the point's config (base with the swept keys set), validating it.
fn point_config(base: &Path, point: &Point, dir: &Path) -> Result<PathBuf> {
    let text = std::fs::read_to_string(base).map_err(|e| Error::io(base, e))?;
    let mut doc: toml::Table = toml::from_str(&text).map_err(|e| Error::parse(base, e.to_string()))?;
    for (k, v) in &point.values {
        set_dotted(&mut doc, k, v.clone())?;
    }
    // Relative terrain paths are relative to the base config: make them absolute.
    if let Some(t) = doc.get_mut("terrain").and_then(|t| t.as_table_mut()) {
        if let Some(toml::Value::String(p)) = t.get("path").cloned() {
            let abs = base.parent().unwrap_or(Path::new(".")).join(p);
            t.insert("path".into(), toml::Value::String(abs.display().to_string()));
        }
    }
    doc.insert("name".into(), toml::Value::String(point.id.replace([',', '='], "_")));
    doc.remove("output");
    let out = dir.join(format!("{}.toml", point.id));
    let text = toml::to_string(&doc).map_err(|e| Error::input("sweep point", e.to_string()))?;
    write_atomic(&out, text.as_bytes())?;
    Config::load(&out).map_err(|e| Error::input(format!("sweep point {}", point.id), e.to_string()))?;
    Ok(out)
}

/// Whether the point folder holds a finished result of the point config `cfg`: its summary,
/// and the resolved config it was run from equal to `cfg` resolved now.
fn point_is_current(cfg: &Path, dir: &Path) -> bool {
    if !dir.join("summary.json").is_file() {
        return false;
    }
    let (Ok(now), Ok(then)) = (Config::load(cfg), std::fs::read_to_string(dir.join("config.toml"))) else {
        return false;
    };
    toml::to_string_pretty(&now).is_ok_and(|t| t == then)
}

/// What one row of the sweep table holds.
#[derive(Debug, Clone, Serialize)]
pub struct SweepRow {
    pub point: String,
    pub values: Vec<String>,
    /// The point's result for one variant, as in its `summary.json`.
    #[serde(flatten)]
    pub row: ResultRow,
    pub total_time_s: f64,
    pub max_time_s: f64,
    pub uavs_used: usize,
    pub waypoints: usize,
}

/// Runs (or resumes) a sweep with `exe` as the `terraplan` binary. `max_new` stops after that
/// many newly run points (a controlled interruption, for tests). Returns the output folder.
pub fn run_sweep(sweep_file: &Path, exe: &Path, max_new: Option<usize>) -> Result<PathBuf> {
    let (spec, base) = SweepSpec::load(sweep_file)?;
    let out = spec.output_dir();
    let points_dir = out.join("points");
    let cfg_dir = out.join("configs");
    claim_sweep_folder(&out, &spec.name)?;
    std::fs::create_dir_all(&points_dir).map_err(|e| Error::io(&points_dir, e))?;
    let points = spec.points();
    let mut todo = Vec::new();
    let mut finished = std::collections::HashSet::new();
    for p in &points {
        let cfg = point_config(&base, p, &cfg_dir)?;
        // finished: a result of this very config (an edited base or sweep file reruns the point)
        if point_is_current(&cfg, &points_dir.join(&p.id)) {
            finished.insert(p.id.clone());
        } else {
            todo.push((p.clone(), cfg));
        }
    }
    log_unlogged_points(&out, &points, &finished)?;
    if let Some(m) = max_new {
        todo.truncate(m);
    }
    eprintln!("sweep {}: {} points, {} to run", spec.name, points.len(), todo.len());
    let errors = run_points(&spec, todo, exe, &out, &points_dir);
    if !errors.is_empty() {
        return Err(Error::Solver(format!("sweep {}: {}", spec.name, errors.join("; "))));
    }
    write_table(&spec, &points, &points_dir, &out)?;
    Ok(out)
}

/// The marker of a sweep's output folder: the folder is resumed (its tables replaced, its points
/// kept) only when it holds it. A killed point's staging folder is tidied by the point's own
/// `run` when the point runs again (it knows its own by their marker and dead PID).
pub const SWEEP_MARKER: &str = ".terraplan-sweep";

/// Makes `out` a sweep's folder, or checks that it is this sweep's: a folder that exists, is not
/// empty and has no [`SWEEP_MARKER`] is someone else's and is refused, naming what is in it
/// (a sweep used to delete any `points/*.partial-*` folder and replace a user's `sweep.csv`).
fn claim_sweep_folder(out: &Path, name: &str) -> Result<()> {
    let marker = out.join(SWEEP_MARKER);
    let mark = format!("terraplan sweep {name}\n");
    if out.exists() && !out.is_dir() {
        return Err(Error::input(
            "sweep output",
            format!("{}: is a file, not a folder; choose another `output`", out.display()),
        ));
    }
    if marker.is_file() {
        let text = std::fs::read_to_string(&marker).map_err(|e| Error::io(&marker, e))?;
        if text.trim() != mark.trim() {
            return Err(Error::input(
                "sweep output",
                format!(
                    "{} is the folder of another sweep ({}); give this sweep its own `output` folder",
                    out.display(),
                    text.trim().trim_start_matches("terraplan sweep ")
                ),
            ));
        }
        return Ok(());
    }
    if out.is_dir() {
        let mut names: Vec<String> = std::fs::read_dir(out)
            .map_err(|e| Error::io(out, e))?
            .flatten()
            .map(|e| e.file_name().to_string_lossy().into_owned())
            .collect();
        if !names.is_empty() {
            names.sort();
            let shown = names.iter().take(5).cloned().collect::<Vec<_>>().join(", ");
            return Err(Error::input(
                "sweep output",
                format!(
                    "{} holds {} entr{} and no {SWEEP_MARKER} ({shown}{}): a sweep writes only into a new or empty \
                     folder, or its own; choose another `output` (if it is this sweep's folder from an earlier \
                     terraplan, write \"terraplan sweep {name}\" into {} to resume it)",
                    out.display(),
                    names.len(),
                    if names.len() == 1 { "y" } else { "ies" },
                    if names.len() > 5 { ", …" } else { "" },
                    marker.display()
                ),
            ));
        }
    }
    write_atomic(&marker, mark.as_bytes())
}

/// A point can finish (its summary renamed into place) in a sweep killed before it logged the
/// run: logs it now, once, so the log still has one line per point run.
fn log_unlogged_points(out: &Path, points: &[Point], finished: &std::collections::HashSet<String>) -> Result<()> {
    let logged: std::collections::HashSet<String> = std::fs::read_to_string(out.join("runs.jsonl"))
        .unwrap_or_default()
        .lines()
        .filter_map(|l| serde_json::from_str::<serde_json::Value>(l).ok())
        .filter_map(|v| v["point"].as_str().map(str::to_string))
        .collect();
    let unlogged: Vec<String> = points
        .iter()
        .filter(|p| !logged.contains(&p.id) && finished.contains(&p.id))
        .map(|p| serde_json::json!({"point": p.id, "seconds": null, "logged_on_resume": true}).to_string())
        .collect();
    if !unlogged.is_empty() {
        use std::io::Write;
        let mut f = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(out.join("runs.jsonl"))
            .map_err(|e| Error::io(out.join("runs.jsonl"), e))?;
        for line in unlogged {
            writeln!(f, "{line}").map_err(|e| Error::io(out.join("runs.jsonl"), e))?;
        }
    }
    Ok(())
}

/// What every point of a sweep runs with: the spec, the `terraplan` binary, the folders, the
/// lock on `runs.jsonl` and the progress bar.
struct PointRunner<'a> {
    spec: &'a SweepSpec,
    exe: &'a Path,
    out: &'a Path,
    points_dir: &'a Path,
    log: Mutex<()>,
    bar: indicatif::ProgressBar,
}

/// Runs the points `todo` (point, config file) on `spec.parallel` threads, each point as its own
/// `exe run` process; returns what failed.
fn run_points(spec: &SweepSpec, todo: Vec<(Point, PathBuf)>, exe: &Path, out: &Path, points_dir: &Path) -> Vec<String> {
    let bar = indicatif::ProgressBar::new(todo.len() as u64);
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "{prefix} [{bar:30}] {pos}/{len} points, {elapsed} elapsed, ~{eta} left",
        )
        .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    bar.set_prefix(format!("sweep {}", spec.name));
    let runner = PointRunner { spec, exe, out, points_dir, log: Mutex::new(()), bar };
    let queue = Mutex::new(todo.into_iter());
    let errors = Mutex::new(Vec::new());
    std::thread::scope(|s| {
        for _ in 0..spec.parallel {
            s.spawn(|| {
                loop {
                    let Some((p, cfg)) = queue.lock().unwrap().next() else { break };
                    if let Err(e) = runner.run(&p, &cfg) {
                        errors.lock().unwrap().push(e);
                    }
                }
            });
        }
    });
    runner.bar.finish_and_clear();
    errors.into_inner().unwrap()
}

/// The child gets SIGTERM when the sweep ends, however it ends (a signal to the sweep alone, not
/// its process group, left the point's `run` going): the killed run leaves its `--out` as it
/// was, and the point runs again on the next call.
fn end_with_parent(cmd: &mut Command) {
    #[cfg(target_os = "linux")]
    {
        use std::os::unix::process::CommandExt;
        // SAFETY: prctl and getppid are async-signal-safe; nothing else runs between fork and exec.
        unsafe {
            let parent = libc::getpid();
            cmd.pre_exec(move || {
                if libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGTERM) != 0 {
                    return Err(std::io::Error::last_os_error());
                }
                // the sweep may have died before the prctl
                if libc::getppid() != parent {
                    // (no allocation between fork and exec)
                    return Err(std::io::Error::from_raw_os_error(libc::ESRCH));
                }
                Ok(())
            });
        }
    }
    #[cfg(not(target_os = "linux"))]
    let _ = cmd;
}

impl PointRunner<'_> {
    /// Runs one point into `points_dir/<id>`, its output in `out/logs/<id>.txt`; on success
    /// appends its line to `runs.jsonl` and advances the bar.
    fn run(&self, p: &Point, cfg: &Path) -> std::result::Result<(), String> {
        let (out, exe) = (self.out, self.exe);
        let dir = self.points_dir.join(&p.id);
        let t = std::time::Instant::now();
        let log_path = out.join("logs").join(format!("{}.txt", p.id));
        let status =
            std::fs::create_dir_all(out.join("logs")).and_then(|_| std::fs::File::create(&log_path)).and_then(|log| {
                let err = log.try_clone()?;
                let mut cmd = Command::new(exe);
                cmd.arg("run").arg(cfg).arg("--out").arg(&dir).stdout(log).stderr(err);
                end_with_parent(&mut cmd);
                cmd.status()
            });
        match status {
            Ok(s) if s.success() => {
                let _g = self.log.lock().unwrap();
                let line = serde_json::json!({"point": p.id, "seconds": t.elapsed().as_secs_f64()});
                use std::io::Write;
                let mut f = std::fs::OpenOptions::new().create(true).append(true).open(out.join("runs.jsonl"));
                if let Ok(f) = f.as_mut() {
                    let _ = writeln!(f, "{line}");
                }
                let secs = t.elapsed().as_secs_f64();
                self.bar.println(format!("sweep {}: {} done in {secs:.1} s", self.spec.name, p.id));
                self.bar.inc(1);
                Ok(())
            }
            Ok(s) => Err(format!("point {} failed ({s}); see {}", p.id, log_path.display())),
            Err(e) => Err(format!("point {}: cannot start {}: {e}", p.id, exe.display())),
        }
    }
}

/// Collects the finished points into `sweep.csv` and `sweep.json`, and plots the first
/// parameter against each variant's objective.
fn write_table(spec: &SweepSpec, points: &[Point], points_dir: &Path, out: &Path) -> Result<()> {
    let mut rows = Vec::new();
    for p in points {
        let Ok(s) = Summary::load(&points_dir.join(&p.id)) else { continue };
        for v in &s.variants {
            let times: Vec<f64> = v.routes.iter().map(|r| r.time_s).collect();
            rows.push(SweepRow {
                point: p.id.clone(),
                values: p.values.iter().map(|(_, v)| value_label(v)).collect(),
                row: v.row.clone(),
                total_time_s: times.iter().fold(0.0, |a, t| a + t), // (a sum of none is -0.0)
                max_time_s: times.iter().cloned().fold(0.0, f64::max),
                uavs_used: v.routes.iter().filter(|r| !r.waypoint_ids.is_empty()).count(),
                waypoints: s.waypoints,
            });
        }
    }
    let keys: Vec<String> = spec.parameter.iter().map(|p| p.key.clone()).collect();
    let mut csv = format!(
        "point,{},variant,status,objective_value,bound,gap,checked,total_time_s,max_time_s,uavs_used,waypoints,seconds\n",
        keys.join(",")
    );
    let opt = |v: Option<f64>| v.map(|x| format!("{x:.4}")).unwrap_or_default();
    let opt3 = |used: usize, t: f64| if used == 0 { String::new() } else { format!("{t:.3}") };
    for r in &rows {
        let v = &r.row;
        csv.push_str(&format!(
            "\"{}\",{},{},{},{},{},{},{},{},{},{},{},{}\n",
            r.point,
            r.values.join(","),
            v.variant,
            v.status,
            opt(v.objective_value),
            opt(v.bound),
            opt(v.gap),
            v.checked,
            // no routes: no flight times (not zero)
            opt3(r.uavs_used, r.total_time_s),
            opt3(r.uavs_used, r.max_time_s),
            r.uavs_used,
            r.waypoints,
            v.seconds.map(|t| format!("{t:.2}")).unwrap_or_default()
        ));
    }
    write_atomic(&out.join("sweep.csv"), csv.as_bytes())?;
    crate::io::write_json(&out.join("sweep.json"), &rows)?;
    sweep_plot(spec, &rows, out)
}

/// One line per variant: the first parameter (numeric) against the variant's objective in
/// seconds of flight (total for min-sum, longest for min-max).
fn sweep_plot(spec: &SweepSpec, rows: &[SweepRow], out: &Path) -> Result<()> {
    let mut series: std::collections::BTreeMap<String, Vec<(f64, f64)>> = Default::default();
    for r in rows {
        let Some(x) = r.values.first().and_then(|v| v.parse::<f64>().ok()) else { continue };
        let variant = &r.row.variant;
        let label = if spec.parameter.len() > 1 { format!("{variant} ({})", r.values[1]) } else { variant.clone() };
        let y = if variant.starts_with("minmax") { r.max_time_s } else { r.total_time_s };
        if r.row.objective_value.is_some() {
            series.entry(label).or_default().push((x, y));
        }
    }
    let series: Vec<(String, Vec<(f64, f64)>)> = series
        .into_iter()
        .map(|(k, mut v)| {
            v.sort_by(|a, b| a.0.total_cmp(&b.0));
            (k, v)
        })
        .collect();
    if series.is_empty() {
        return Ok(());
    }
    super::plots::line_plot(
        &out.join("sweep"),
        &format!("sweep {}", spec.name),
        &spec.parameter[0].key,
        "scanning time, s (min-sum: total; min-max: longest)",
        &series,
    )?;
    Ok(())
}
