//! The `terraplan` command line: a thin layer over the library.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{Context, bail};
use clap::{Parser, Subcommand};

use terraplan::experiment::check::{Baseline, compare};
use terraplan::experiment::{self, Config, Summary};
use terraplan::routing::{self, Formulation, Instance, Objective, SolverSettings, WarmStart};

/// terraplan — plan multi-UAV aerial-imaging missions over irregular terrain: a NURBS terrain
/// model, scanning waypoints from a camera model, and fleet routes from a MILP solved to a
/// proven gap, every route set re-checked independently.
#[derive(Parser)]
#[command(name = "terraplan", version, about, long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Run an experiment config end to end (terrain → waypoints → the four routing variants) and
    /// write its results, tables and plots.
    Run {
        /// Experiment config (TOML), e.g. experiments/quick.toml.
        config: PathBuf,
        /// Output folder; the config's `output` or results/<name> when absent.
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// Fit a NURBS surface (§2.1) to a terrain and print the fit report.
    Fit {
        /// A terrain file the readers accept (.hgt, .hgt.zip, .tif, .las, .laz, .xyz, .csv, .asc) or
        /// an experiment config (.toml), of which only name, [terrain] and [fit] are read. Not needed
        /// with --example.
        input: Option<PathBuf>,
        /// Error bound E (Γ), metres.
        #[arg(long)]
        tolerance: Option<f64>,
        /// Final degrees P,Q (default 3,3).
        #[arg(long, value_parser = parse_degrees)]
        degree: Option<(usize, usize)>,
        /// Write the fitted surface (knots, weights, control points) as JSON here; with
        /// --example, the output folder (default results/fit_example).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Run the paper's §2.1 example (y·sin x − x·cos y, 41 × 41, Γ = 0.1) instead.
        #[arg(long)]
        example: bool,
    },
    /// Solve a saved routing instance (instance_<view>.json of a run) and print the result as JSON.
    Solve {
        /// Instance JSON file.
        instance: PathBuf,
        #[arg(long, default_value = "minsum")]
        objective: Objective,
        /// paper (the paper's three-index model), paper-sym (with symmetry breaking), two-index,
        /// two-commodity (undirected edges; min-max: its min-sum bound, then two-index), bisection,
        /// heuristic.
        #[arg(long, default_value = "two-commodity")]
        formulation: Formulation,
        /// HiGHS time limit, seconds.
        #[arg(long, default_value_t = 300.0)]
        time_limit: f64,
        /// Start HiGHS from the heuristic's solution, or not.
        #[arg(long, default_value = "heuristic")]
        warm_start: WarmStart,
        /// HiGHS relative gap (|ub − lb| / |ub|).
        #[arg(long, default_value_t = 1e-4)]
        gap: f64,
        /// Number of UAVs, overriding the instance's.
        #[arg(long)]
        uavs: Option<usize>,
        /// Require every UAV to fly (no empty routes).
        #[arg(long)]
        no_empty_routes: bool,
        /// HiGHS log file.
        #[arg(long)]
        log: Option<PathBuf>,
        /// Turn HiGHS presolve off.
        #[arg(long)]
        no_presolve: bool,
        /// Any other solver setting, as KEY=VALUE (a TOML value), e.g. --set sec_rounds=5
        /// --set heuristic_time_limit_s=20 --set threads=2; repeatable. Keys are the fields of
        /// `[solver]` in an experiment config.
        #[arg(long = "set", value_name = "KEY=VALUE")]
        set: Vec<String>,
    },
    /// Benchmarks that write CSV files (speed is measured here, never in tests).
    Bench {
        #[command(subcommand)]
        which: BenchCmd,
    },
    /// Write paper/REPRODUCTION.md from the saved results.
    Report {
        /// Results folder.
        #[arg(long, default_value = "results")]
        results: PathBuf,
        /// Report file.
        #[arg(long, default_value = "paper/REPRODUCTION.md")]
        out: PathBuf,
    },
    /// Run or resume a parameter sweep (experiments/sweeps/*.toml); finished points are kept.
    Sweep {
        /// Sweep file (TOML).
        sweep: PathBuf,
        /// Stop after this many newly run points (the rest run on the next call).
        #[arg(long)]
        max_points: Option<usize>,
    },
    /// Re-run configs and compare gaps, objectives and checker verdicts against the committed
    /// baselines in results/baselines/; exits non-zero with a diff on a regression.
    Check {
        /// Configs to check (default: experiments/quick.toml).
        configs: Vec<PathBuf>,
        /// Baselines folder.
        #[arg(long, default_value = "results/baselines")]
        baselines: PathBuf,
        /// Write the fresh results as the new baselines instead of comparing.
        #[arg(long)]
        update: bool,
    },
    /// Export a run's routes for ground stations and viewers, one file per UAV.
    Export {
        /// A results folder written by `terraplan run`.
        results: PathBuf,
        /// qgc (QGroundControl .plan), wpl (Mission Planner QGC WPL 110), kml or geojson.
        #[arg(long, default_value = "qgc")]
        format: String,
        /// Which variant's routes (default: every variant with routes).
        #[arg(long)]
        variant: Option<String>,
        /// Output folder (default: RESULTS/export/<variant>/).
        #[arg(long)]
        out: Option<PathBuf>,
    },
}

#[derive(Subcommand)]
enum BenchCmd {
    /// The terrain-fit benchmark → results/bench/fit.csv (synthetic desert 640², coastal 512², σ = 0.1 m).
    Fit {
        #[arg(long, default_value = "results/bench/fit.csv")]
        out: PathBuf,
        /// Small grids, for a smoke test.
        #[arg(long)]
        quick: bool,
    },
    /// The routing benchmark → results/bench/routing.csv (formulations × objectives).
    Routing {
        /// Instance JSON files (default: generated paper-scale instances).
        instances: Vec<PathBuf>,
        #[arg(long, default_value = "results/bench/routing.csv")]
        out: PathBuf,
        /// Short time limits, for a smoke test.
        #[arg(long)]
        quick: bool,
        /// Solver settings for every solve, as KEY=VALUE (see `solve --set`); the keys the plan
        /// sets per run (time limits, formulation, start, min-sum bound share, log) are refused.
        #[arg(long = "set", value_name = "KEY=VALUE")]
        set: Vec<String>,
        /// Add rows to an existing CSV instead of starting a new one.
        #[arg(long)]
        append: bool,
        /// Only the plan's runs of these formulations (comma-separated, e.g. two-index,paper).
        #[arg(long, value_delimiter = ',')]
        only: Vec<Formulation>,
    },
}

/// Exit codes: 0 success, 2 bad input (a config, a file, a value, an option: the user's to fix),
/// 1 any other failure (a solver or numerical failure, an I/O error).
fn main() -> ExitCode {
    match run() {
        Ok(code) => code,
        Err(e) => {
            eprintln!("error: {e:#}");
            let bad_input = e.chain().any(|c| {
                matches!(
                    c.downcast_ref::<terraplan::Error>(),
                    Some(
                        terraplan::Error::Config { .. }
                            | terraplan::Error::Input { .. }
                            | terraplan::Error::Parse { .. }
                    )
                )
            });
            if bad_input { ExitCode::from(2) } else { ExitCode::FAILURE }
        }
    }
}

fn run() -> anyhow::Result<ExitCode> {
    let cli = Cli::parse();
    match cli.command {
        Command::Run { config, out } => {
            let cfg = Config::load(&config)?;
            let summary = experiment::run(&cfg, &config, out.as_deref())
                .with_context(|| format!("running {}", config.display()))?;
            let dir = out.unwrap_or_else(|| cfg.output_dir());
            print_summary(&summary, &dir);
        }
        Command::Solve {
            instance,
            objective,
            formulation,
            time_limit,
            warm_start,
            gap,
            uavs,
            no_empty_routes,
            log,
            no_presolve,
            set,
        } => {
            if let Some(l) = &log
                && let Some(dir) = l.parent().filter(|d| !d.as_os_str().is_empty())
                && !dir.is_dir()
            {
                bail!("--log {}: the folder {} does not exist; no log would be written", l.display(), dir.display());
            }
            let started = std::time::Instant::now();
            let mut inst = Instance::load_json(&instance)?;
            if let Some(m) = uavs {
                inst.fleet.uavs = m;
            }
            // the time limit is the command's wall clock: reading and checking the instance (its
            // triangle inequality is O(n³): 6 s at 1,500 waypoints) comes out of it
            let used = started.elapsed().as_secs_f64();
            let time_limit = if used > 0.5 && time_limit.is_finite() {
                let left = (time_limit - used).max(0.05 * time_limit).max(0.1);
                eprintln!(
                    "{}: reading and checking it took {used:.1} s of the {time_limit} s time limit; the solve gets \
                     {left:.1} s",
                    instance.display()
                );
                left
            } else {
                time_limit
            };
            let settings = SolverSettings {
                time_limit_s: time_limit,
                mip_rel_gap: gap,
                formulation,
                warm_start,
                allow_empty_routes: !no_empty_routes,
                log_file: log,
                presolve: !no_presolve,
                ..SolverSettings::default()
            };
            solve(&inst, objective, settings, &set)?;
        }
        Command::Fit { input, tolerance, degree, out, example } => {
            return fit(input, tolerance, degree, out, example);
        }
        Command::Bench { which } => bench(which)?,
        Command::Report { results, out } => {
            let p = experiment::report::write_report(&results, &out)?;
            println!("wrote {}", p.display());
        }
        Command::Sweep { sweep, max_points } => {
            let exe = std::env::current_exe().context("locating the terraplan binary")?;
            let out = experiment::sweep::run_sweep(&sweep, &exe, max_points)?;
            println!("sweep results in {}", out.display());
        }
        Command::Check { configs, baselines, update } => {
            return check(configs, &baselines, update);
        }
        Command::Export { results, format, variant, out } => {
            let files = experiment::run::export_results(&results, &format, variant.as_deref(), out.as_deref())?;
            for f in files {
                println!("{}", f.display());
            }
        }
    }
    Ok(ExitCode::SUCCESS)
}

/// `solve`: one instance solved with the given settings (and `--set` overrides), the result
/// printed as JSON; an error when the routes fail the independent checker.
fn solve(inst: &Instance, objective: Objective, settings: SolverSettings, set: &[String]) -> anyhow::Result<()> {
    // Keys that `solve` has a flag for: the flag always has a value (its default if not given),
    // so a --set of the same key would silently win over it, or lose; the flag is the one way.
    const FLAGS: [(&str, &str); 7] = [
        ("formulation", "--formulation"),
        ("time_limit_s", "--time-limit"),
        ("warm_start", "--warm-start"),
        ("mip_rel_gap", "--gap"),
        ("allow_empty_routes", "--no-empty-routes"),
        ("presolve", "--no-presolve"),
        ("log_file", "--log"),
    ];
    for pair in set {
        let key = pair.split_once('=').map_or(pair.as_str(), |(k, _)| k).trim();
        if let Some((_, flag)) = FLAGS.iter().find(|(k, _)| *k == key) {
            return Err(terraplan::Error::input(
                format!("--set {pair}"),
                format!("`{key}` is set by `solve`'s own flag {flag}; give it there instead"),
            )
            .into());
        }
    }
    let settings = settings.with_overrides(set)?;
    let r = routing::solve(inst, objective, &settings)?;
    println!("{}", serde_json::to_string_pretty(&r)?);
    if !r.checked && (r.status.has_solution() || r.status == routing::SolveStatus::CheckFailed) {
        bail!("the routes failed the independent checker: {:?}", r.check);
    }
    Ok(())
}

/// `fit`: the worked example, or one terrain file or config's grid fitted with a NURBS surface,
/// the report printed (and the surface written with `--out`).
fn fit(
    input: Option<PathBuf>,
    tolerance: Option<f64>,
    degree: Option<(usize, usize)>,
    out: Option<PathBuf>,
    example: bool,
) -> anyhow::Result<ExitCode> {
    if example {
        let dir = out.unwrap_or_else(|| PathBuf::from("results/fit_example"));
        for f in experiment::fit_example::run(&dir)? {
            println!("wrote {}", f.display());
        }
        print!("{}", std::fs::read_to_string(dir.join("report.md"))?);
        return Ok(ExitCode::SUCCESS);
    }
    let Some(input) = input else { bail!("give a terrain file or config to fit, or --example") };
    if let Some(out) = &out {
        // checked before the fit: a file there is replaced only if it is a surface terraplan wrote
        if out.is_dir() {
            return Err(terraplan::Error::input(
                "--out",
                format!(
                    "{}: is a folder; give the surface's file path, e.g. {}",
                    out.display(),
                    out.join("surface.json").display()
                ),
            )
            .into());
        }
        if out.exists() && terraplan::nurbs::NurbsSurface::load_json(out).is_err() {
            return Err(terraplan::Error::input(
                "--out",
                format!(
                    "{}: the file exists and is not a surface terraplan wrote; nothing was fitted: move it away or \
                     give another path",
                    out.display()
                ),
            )
            .into());
        }
    }
    let (grid, mut opts) = if input.extension().is_some_and(|e| e == "toml") {
        // only its [terrain] and [fit]: a config for a fit alone needs no mission or fleet
        let cfg = experiment::config::FitConfig::load(&input)?;
        (experiment::run::load_terrain_of(&cfg.terrain, &cfg.base_dir, &cfg.name)?.grid, cfg.fit.clone())
    } else {
        let d = terraplan::terrain::readers::read_terrain(&input, &Default::default())?;
        for n in &d.report.notes {
            eprintln!("{}: {n}", input.display());
        }
        (d.grid, terraplan::nurbs::FitOptions::default())
    };
    if let Some(t) = tolerance {
        opts.tolerance_m = t;
    }
    if let Some((p, q)) = degree {
        opts.degree_u = p;
        opts.degree_v = q;
    }
    let (surface, report) = terraplan::nurbs::fit_grid(&grid, &opts)?;
    print!("{}", report.to_text());
    if let Some(out) = out {
        surface.save_json(&out)?;
        println!("surface written to {}", out.display());
    }
    Ok(ExitCode::SUCCESS)
}

/// `bench`: the terrain-fit or the routing benchmark, written to its CSV.
fn bench(which: BenchCmd) -> anyhow::Result<()> {
    match which {
        BenchCmd::Fit { out, quick } => {
            terraplan::bench::fit::run(&out, quick)?;
            println!("wrote {}", out.display());
        }
        BenchCmd::Routing { instances, out, quick, set, append, only } => {
            // the plan sets these for each of its runs: a --set of one would be silently replaced
            const PLAN_KEYS: [&str; 6] = [
                "time_limit_s",
                "minsum_bound_share",
                "heuristic_time_limit_s",
                "formulation",
                "warm_start",
                "log_file",
            ];
            for pair in &set {
                let key = pair.split_once('=').map_or(pair.as_str(), |(k, _)| k).trim();
                if PLAN_KEYS.contains(&key) {
                    return Err(terraplan::Error::input(
                        format!("--set {pair}"),
                        format!(
                            "`{key}` is set by the bench plan for each of its runs ({}); use --quick for short \
                             limits, --only for formulations, or `terraplan solve` for one solve of your own settings",
                            PLAN_KEYS.join(", ")
                        ),
                    )
                    .into());
                }
            }
            let base = SolverSettings::default().with_overrides(&set)?;
            let insts = terraplan::bench::routing::load_or_generate(&instances)?;
            terraplan::bench::routing::run_plan(
                &insts,
                &out,
                &terraplan::bench::routing::plan_only(quick, &only),
                append,
                &base,
            )?;
            println!("wrote {}", out.display());
        }
    }
    Ok(())
}

/// `check`: each config run and compared with its baseline (or, with `--update`, its baseline
/// written); failure when any regressed.
fn check(configs: Vec<PathBuf>, baselines: &Path, update: bool) -> anyhow::Result<ExitCode> {
    let configs = if configs.is_empty() { vec![PathBuf::from("experiments/quick.toml")] } else { configs };
    let mut failed = false;
    for config in &configs {
        let cfg = Config::load(config)?;
        let path = baselines.join(format!("{}.json", cfg.name));
        // the baseline is read before the run: a missing or broken one is named at once
        let base =
            if update {
                None
            } else {
                Some(Baseline::load(&path).with_context(|| {
                    format!("no baseline for {} (create it with `terraplan check --update`)", cfg.name)
                })?)
            };
        let tmp = tempfile::tempdir()?;
        let out = tmp.path().join(&cfg.name);
        let summary = experiment::run(&cfg, config, Some(&out))?;
        let Some(base) = base else {
            Baseline::from_summary(&cfg, &summary).save(&path)?;
            println!("{}: baseline written to {}", cfg.name, path.display());
            continue;
        };
        let regressions = compare(&base, &cfg, &summary);
        if regressions.is_empty() {
            println!(
                "{}: ok — {} variants within tolerance (gap +{:.2} points, objective +{:.2} %)",
                cfg.name,
                base.variants.len(),
                100.0 * base.gap_tol,
                100.0 * base.objective_rel_tol
            );
        } else {
            failed = true;
            println!("{}: {} regression(s) against {}:", cfg.name, regressions.len(), path.display());
            for r in &regressions {
                println!("  {r}");
            }
        }
    }
    if failed {
        return Ok(ExitCode::FAILURE);
    }
    Ok(ExitCode::SUCCESS)
}

fn parse_degrees(s: &str) -> Result<(usize, usize), String> {
    let parts: Vec<&str> = s.split(',').collect();
    match parts.as_slice() {
        [p, q] => match (p.trim().parse::<usize>(), q.trim().parse::<usize>()) {
            (Ok(p), Ok(q)) if (1..=9).contains(&p) && (1..=9).contains(&q) => Ok((p, q)),
            _ => Err(format!("{s:?}: degrees must be two integers in 1..=9, e.g. 3,3")),
        },
        _ => Err(format!("{s:?}: expected P,Q, e.g. 3,3")),
    }
}

fn print_summary(s: &Summary, dir: &Path) {
    println!(
        "{}: {} terrain points ({} surface), altitude {:.1} m, cells {:.1} m, {} waypoints ({} × {}), {} UAVs, D = {:.0} m",
        s.scenario,
        s.terrain_points,
        s.surface,
        s.altitude_m,
        s.cell_size_m[0],
        s.waypoints,
        s.cells[0],
        s.cells[1],
        s.uavs,
        s.route_bound_m
    );
    if let Some(sf) = &s.safety {
        for v in &sf.views {
            println!(
                "{} view: {} waypoints, lowest planned clearance {}, {} lifted, {} cells dropped; {} legs raised, {} detoured",
                v.view,
                v.waypoints,
                v.min_waypoint_clearance_m.map(|c| format!("{c:.1} m")).unwrap_or_else(|| "-".into()),
                v.repairs.len(),
                v.dropped.len(),
                v.raised_legs,
                v.detour_legs
            );
        }
    }
    println!(
        "{:<16} {:<10} {:<26} {:>12} {:>12} {:>9} {:>7} {:>8} {:>10} {:>9}",
        "variant", "formul.", "status", "objective", "bound", "gap", "checked", "time_s", "min_clr_m", "battery"
    );
    for v in &s.variants {
        let clr = v.routes.iter().filter_map(|r| r.min_clearance_m).fold(f64::INFINITY, f64::min);
        let used = v.routes.iter().filter_map(|r| r.endurance_used).fold(f64::NEG_INFINITY, f64::max);
        println!(
            "{:<16} {:<10} {:<26} {:>12} {:>12} {:>9} {:>7} {:>8} {:>10} {:>9}",
            v.row.variant,
            v.formulation,
            v.row.status,
            v.row.objective_value.map(|x| format!("{x:.2}")).unwrap_or_else(|| "-".into()),
            v.row.bound.map(|x| format!("{x:.2}")).unwrap_or_else(|| "-".into()),
            v.row.gap.map(|g| format!("{:.3}%", 100.0 * g)).unwrap_or_else(|| "-".into()),
            if v.row.checked { "yes" } else { "NO" },
            v.row.seconds.map(|t| format!("{t:.1}")).unwrap_or_else(|| "-".into()),
            if clr.is_finite() { format!("{clr:.1}") } else { "-".into() },
            if used.is_finite() { format!("{:.0}%", 100.0 * used) } else { "-".into() }
        );
    }
    println!("results in {}", dir.display());
}
