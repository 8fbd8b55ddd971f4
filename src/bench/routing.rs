//! The routing benchmark: formulations × objectives on paper-scale instances, one CSV row per
//! solve (and the full result JSON beside it). Not a test: it takes tens of minutes.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use crate::routing::generate::GridSpec;
use crate::routing::{Formulation, Instance, Objective, SolveResult, SolverSettings, WarmStart, solve};
use crate::{Error, Result};

/// CSV columns, in order.
pub const COLUMNS: &[&str] = &[
    "instance",
    "waypoints",
    "uavs",
    "objective",
    "formulation",
    "warm_start",
    "time_limit_s",
    "minsum_bound_share",
    "status",
    "highs_status",
    "objective_value",
    "bound",
    "bound_source",
    "gap",
    "best_bound",
    "best_gap",
    "seconds",
    "first_feasible_s",
    "time_to_1pct_gap_s",
    "gap_at_60s",
    "gap_at_300s",
    "heuristic_objective",
    "heuristic_seconds",
    "nodes",
    "checked",
    "cols",
    "rows",
    "heuristic_iterations",
    "heuristic_stopped_by_clock",
];

/// The generated paper-scale instances used when no instance files are given: 10 × 10 waypoints
/// 130 m apart at 150 m over two reliefs (rougher, "san-diego-like", and milder,
/// "death-valley-like"), 3 UAVs, D = 4800 m.
pub fn paper_scale_instances() -> Result<Vec<Instance>> {
    let mut out = Vec::new();
    for (seed, relief, label) in [(1u64, 40.0, "sd-like"), (2, 12.0, "dv-like")] {
        let spec = GridSpec { seed, relief_m: relief, ..GridSpec::default() };
        let mut inst = spec.generate()?;
        inst.name = format!("{}-{label}", spec.name());
        out.push(inst);
    }
    Ok(out)
}

/// One planned run.
#[derive(Debug, Clone)]
pub struct BenchRun {
    pub objective: Objective,
    pub formulation: Formulation,
    pub warm_start: WarmStart,
    pub time_limit_s: f64,
    /// For min-max: share of the time limit for the min-sum bound solve.
    pub minsum_bound_share: f64,
    /// Wall-clock cap on each heuristic run (the heuristic alone; the start of a MILP).
    pub heuristic_time_limit_s: f64,
}

/// The runs per instance: the heuristic alone, the paper's model as written (no start), the
/// two-index model with the heuristic start (for min-max with a min-sum bound solve of up to 30 %
/// of the time first), the two-commodity model (for min-max: its min-sum bound, then the two-index
/// min-max model), and min-max by bisection on two-index probes. `quick` shrinks the time limits
/// to seconds for a smoke run.
pub fn plan(quick: bool) -> Vec<BenchRun> {
    let (paper_t, best_t) = if quick { (10.0, 20.0) } else { (120.0, 300.0) };
    let mut v = Vec::new();
    for objective in [Objective::MinSum, Objective::MinMax] {
        let share = if objective == Objective::MinMax { 0.3 } else { 0.0 };
        let run = |formulation, warm_start, time_limit_s, minsum_bound_share, heuristic_time_limit_s| BenchRun {
            objective,
            formulation,
            warm_start,
            time_limit_s,
            minsum_bound_share,
            heuristic_time_limit_s,
        };
        v.push(run(Formulation::Heuristic, WarmStart::Heuristic, 5.0, 0.0, 5.0));
        v.push(run(Formulation::Paper, WarmStart::None, paper_t, 0.0, 5.0));
        v.push(run(Formulation::TwoIndex, WarmStart::Heuristic, best_t, share, 5.0));
        // terraplan's best methods: the time limit is the whole solve (heuristic starts, bound
        // solves, probes and HiGHS); the heuristic's safety net is the default's
        let h = if quick { 2.0 } else { SolverSettings::default().heuristic_time_limit_s };
        v.push(run(Formulation::TwoCommodity, WarmStart::Heuristic, best_t, share, h));
        if objective == Objective::MinMax {
            v.push(run(Formulation::Bisection, WarmStart::Heuristic, best_t, share, h));
        }
    }
    v
}

/// The plan's runs of the formulations in `only` (all of them when `only` is empty).
pub fn plan_only(quick: bool, only: &[Formulation]) -> Vec<BenchRun> {
    plan(quick).into_iter().filter(|r| only.is_empty() || only.contains(&r.formulation)).collect()
}

fn opt(v: Option<f64>) -> String {
    v.map_or(String::new(), |x| format!("{x:.6}"))
}

/// One CSV row for a result.
pub fn csv_row(r: &SolveResult) -> String {
    let fields = [
        r.instance.clone(),
        r.waypoints.to_string(),
        r.uavs.to_string(),
        r.objective.to_string(),
        r.formulation.to_string(),
        r.warm_start.to_string(),
        format!("{}", r.settings.time_limit_s),
        format!("{}", r.settings.minsum_bound_share),
        r.status.to_string(),
        r.highs_status.clone().unwrap_or_default(),
        opt(r.objective_value),
        opt(r.bound),
        r.bound_source.clone().unwrap_or_default(),
        opt(r.gap),
        format!("{:.6}", r.lower_bounds.best),
        opt(r.best_gap),
        format!("{:.3}", r.seconds),
        opt(r.first_feasible_s),
        opt(r.time_to_gap(0.01)),
        opt(r.gap_at(60.0)),
        opt(r.gap_at(300.0)),
        opt(r.heuristic_objective),
        format!("{:.3}", r.heuristic_seconds),
        r.nodes.map_or(String::new(), |x| x.to_string()),
        r.checked.to_string(),
        r.model.cols.to_string(),
        r.model.rows.to_string(),
        r.heuristic_iterations.map_or(String::new(), |x| x.to_string()),
        r.heuristic_stopped_by_clock.to_string(),
    ];
    fields.iter().map(|f| if f.contains(',') { format!("\"{f}\"") } else { f.clone() }).collect::<Vec<_>>().join(",")
}

/// Runs the plan on `instances` (Instance JSON files; generated paper-scale instances when empty)
/// and writes `out_csv` after every solve, plus each result's JSON in `<out_csv stem>/`.
pub fn run(instances: &[PathBuf], out_csv: &Path, quick: bool) -> Result<()> {
    run_plan(&load_or_generate(instances)?, out_csv, &plan(quick), false, &SolverSettings::default())
}

/// The instances from files, or the generated paper-scale ones when `instances` is empty.
pub fn load_or_generate(instances: &[PathBuf]) -> Result<Vec<Instance>> {
    if instances.is_empty() {
        paper_scale_instances()
    } else {
        instances.iter().map(|p| Instance::load_json(p)).collect()
    }
}

/// Before any solve: `out_csv` is replaced (or appended to) only if it is a routing bench CSV (its
/// header), and its folder of per-solve files (`out_csv` without the extension) may hold only such
/// files (`.json`, `.log`); anything else of the user's there is named and left alone.
fn check_outputs(out_csv: &Path, json_dir: &Path) -> Result<()> {
    let refuse = |what: String| {
        Err(Error::input("bench routing --out", format!("{what}; nothing was run: move it away or give another path")))
    };
    if let Ok(m) = std::fs::symlink_metadata(out_csv) {
        if !m.is_file() {
            return refuse(format!("{} is not a file", out_csv.display()));
        }
        if !std::fs::read_to_string(out_csv).is_ok_and(|t| t.starts_with("instance,")) {
            return refuse(format!("{} exists and is not a routing bench CSV", out_csv.display()));
        }
    }
    if let Ok(m) = std::fs::symlink_metadata(json_dir) {
        if !m.is_dir() {
            return refuse(format!("{} (the folder of per-solve files) is not a folder", json_dir.display()));
        }
        let entries = std::fs::read_dir(json_dir).map_err(|e| Error::io(json_dir, e))?;
        for e in entries {
            let e = e.map_err(|e| Error::io(json_dir, e))?;
            let name = e.file_name().to_string_lossy().into_owned();
            if !(e.path().is_file() && (name.ends_with(".json") || name.ends_with(".log"))) {
                return refuse(format!("{} holds {name}, which this bench does not write", json_dir.display()));
            }
        }
    }
    Ok(())
}

/// Runs `plan` on `insts`; with `append`, adds rows to an existing `out_csv` instead of starting
/// a new one. Every solve starts from `base` (e.g. with `--set` overrides), then takes the run's
/// time limit, formulation, start and min-sum bound share from `plan`.
pub fn run_plan(
    insts: &[Instance],
    out_csv: &Path,
    plan: &[BenchRun],
    append: bool,
    base: &SolverSettings,
) -> Result<()> {
    let json_dir = out_csv.with_extension("");
    check_outputs(out_csv, &json_dir)?;
    let mut csv = match std::fs::read_to_string(out_csv) {
        Ok(old) if append && old.starts_with("instance,") => old,
        _ => format!("{}\n", COLUMNS.join(",")),
    };
    for inst in insts {
        inst.save_json(&json_dir.join(format!("{}.instance.json", inst.name)))?;
        for br in plan {
            let settings = SolverSettings {
                time_limit_s: br.time_limit_s,
                minsum_bound_share: br.minsum_bound_share,
                heuristic_time_limit_s: br.heuristic_time_limit_s,
                formulation: br.formulation,
                warm_start: br.warm_start,
                log_file: Some(
                    json_dir
                        .join(format!("{}_{}_{}_{}.highs.log", inst.name, br.objective, br.formulation, br.warm_start)),
                ),
                ..base.clone()
            };
            let r = solve(inst, br.objective, &settings)?;
            eprintln!(
                "{} {} {} {}: {} obj {:?} bound {:?} best_gap {:?} {:.1}s checked {}",
                inst.name,
                br.objective,
                br.formulation,
                br.warm_start,
                r.status,
                r.objective_value,
                r.bound,
                r.best_gap,
                r.seconds,
                r.checked
            );
            let _ = writeln!(csv, "{}", csv_row(&r));
            crate::io::write_atomic(out_csv, csv.as_bytes())?;
            let text = serde_json::to_string_pretty(&r).map_err(|e| Error::Solver(format!("result JSON: {e}")))?;
            crate::io::write_atomic(
                &json_dir.join(format!("{}_{}_{}_{}.json", inst.name, br.objective, br.formulation, br.warm_start)),
                text.as_bytes(),
            )?;
        }
    }
    Ok(())
}
