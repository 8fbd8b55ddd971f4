//! The benchmark drivers, in one place (`src/bench/`): none is a test, all are `#[ignore]`d and
//! run from the repository root.
//!
//! * The fit benchmark (`results/bench/fit.csv`, `fit_real.csv`):
//!   `cargo test --test bench -- --ignored bench_fit --nocapture`.
//! * The routing benchmark (`results/bench/routing.csv`, tens of minutes):
//!   `cargo test --test bench -- --ignored routing_bench --nocapture`. `TERRAPLAN_BENCH_QUICK=1`
//!   runs the same plan with time limits of seconds; `TERRAPLAN_BENCH_INSTANCES=a.json,b.json`
//!   replaces the generated paper-scale instances; `TERRAPLAN_BENCH_ONLY=bisection` runs only that
//!   formulation's rows and appends them.

use std::path::Path;
use std::path::PathBuf;

/// The full benchmark: desert 640 × 640 and coastal 512 × 512, σ = 0.1 m.
#[test]
#[ignore]
fn bench_fit() {
    terraplan::bench::fit::run(Path::new("results/bench/fit.csv"), false).unwrap();
}

/// The real-data bench (`results/bench/fit_real.csv`; issue 17): the autzen ground DTM, the same
/// ground TIN at 1 m and the Point Loma SRTM window, read from `../shared/data`. Run with
/// `cargo test --test bench -- --ignored bench_fit_real --nocapture`, then
/// `python3 scripts/fitpack_compare.py results/bench/fit_real.csv`.
#[test]
#[ignore]
fn bench_fit_real() {
    let data = Path::new("../shared/data");
    if !data.exists() {
        eprintln!("skipped: {} is absent (the shared real-data folder)", data.display());
        return;
    }
    terraplan::bench::fit::run_real(Path::new("results/bench/fit_real.csv"), data).unwrap();
}

/// The quick mode writes one row per scene and tolerance with every column, and dumps the grids.
#[test]
fn bench_quick_smoke() {
    let dir = tempfile::tempdir().unwrap();
    let csv = dir.path().join("fit.csv");
    std::fs::write(
        &csv,
        format!("{}\ndesert,4096,fitpack s=m*sigma^2,0.1,100,0.1,0.05,0.4,,,,,,,0.1\n", terraplan::bench::fit::COLUMNS),
    )
    .unwrap();
    terraplan::bench::fit::run(&csv, true).unwrap();
    let text = std::fs::read_to_string(&csv).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    let ncol = terraplan::bench::fit::COLUMNS.split(',').count();
    assert_eq!(lines[0], terraplan::bench::fit::COLUMNS);
    let ours: Vec<&&str> = lines.iter().filter(|l| l.contains(",terraplan E=")).collect();
    assert_eq!(ours.len(), 10, "{text}"); // 2 scenes × (defaults, paper, no guarantee, no placement, paper-literal)
    assert!(lines.iter().all(|l| l.split(',').count() == ncol), "{text}");
    // Rows of other methods survive a re-run.
    assert!(text.contains("fitpack s=m*sigma^2"));
    // With the guarantee, no point is above E unless the cap kept it from meeting E.
    for l in ours.iter().filter(|l| !l.contains("no-guarantee") && !l.contains("paper")) {
        let f: Vec<&str> = l.split(',').collect();
        // E met at every point, or the row says it could not be within the control cap (coastal 48²
        // at E = 1 m: the cliff needs more than a quarter of the 2304 points).
        if f[12] == "0" {
            assert!(f[7].parse::<f64>().unwrap() <= f[8].parse::<f64>().unwrap());
        } else {
            assert!(f[13].contains("E not met within the control cap"), "{l}");
            assert!(f[4].parse::<usize>().unwrap() * 4 <= f[1].parse::<usize>().unwrap(), "{l}");
        }
    }
    for g in ["desert.bin", "desert_truth.bin", "desert.json", "coastal.bin"] {
        assert!(dir.path().join("grids").join(g).exists(), "{g}");
    }
    assert_eq!(std::fs::metadata(dir.path().join("grids/desert.bin")).unwrap().len(), 64 * 64 * 8);
    assert!(dir.path().join(".gitignore").exists());
}

/// One 640 × 640 desert fit, printed (a probe while tuning; not part of the bench CSV).
#[test]
#[ignore]
fn probe_desert_640() {
    use terraplan::terrain::{SyntheticKind, SyntheticSpec};
    let kind = if std::env::var("PROBE_SCENE").as_deref() == Ok("coastal") {
        SyntheticKind::Coastal
    } else {
        SyntheticKind::Desert
    };
    let n: usize = std::env::var("PROBE_N").ok().and_then(|s| s.parse().ok()).unwrap_or(640);
    let tol: f64 = std::env::var("PROBE_E").ok().and_then(|s| s.parse().ok()).unwrap_or(1.0);
    let extra: usize = std::env::var("PROBE_PASSES").ok().and_then(|s| s.parse().ok()).unwrap_or(0);
    let g = SyntheticSpec { kind, width_m: 2555.0, height_m: 2555.0, nx: n, ny: n, noise_sigma_m: 0.1, seed: 7 }
        .generate()
        .unwrap();
    let t = std::time::Instant::now();
    let (_, rep) = terraplan::nurbs::fit_grid(
        &g,
        &terraplan::nurbs::FitOptions { tolerance_m: tol, extra_final_passes: extra, ..Default::default() },
    )
    .unwrap();
    eprintln!("{}\nwall {:.3} s", rep.to_text(), t.elapsed().as_secs_f64());
}

/// The real scenes of the fit bench, each fit printed with its stages (a probe while tuning; not part
/// of the bench CSV): `PROBE_SCENE` (one name, default all), `PROBE_E` (default 0.5, 1, 2, 5),
/// `PROBE_ROUNDS` (default 3, the fastest printed).
#[test]
#[ignore]
fn probe_real() {
    let data = Path::new("../shared/data");
    if !data.exists() {
        eprintln!("skipped: {} is absent (the shared real-data folder)", data.display());
        return;
    }
    let scene = std::env::var("PROBE_SCENE").ok();
    let tols: Vec<f64> = std::env::var("PROBE_E")
        .ok()
        .map(|s| s.split(',').filter_map(|t| t.parse().ok()).collect())
        .unwrap_or_else(|| terraplan::bench::fit::REAL_TOLERANCES.to_vec());
    let rounds: usize = std::env::var("PROBE_ROUNDS").ok().and_then(|s| s.parse().ok()).unwrap_or(3);
    for (name, file, ro) in terraplan::bench::fit::real_scenes() {
        if scene.as_deref().is_some_and(|s| s != name) {
            continue;
        }
        let g = terraplan::terrain::readers::read_terrain(&data.join(file), &ro).unwrap().grid;
        for &tol in &tols {
            let opts = terraplan::nurbs::FitOptions { tolerance_m: tol, ..Default::default() };
            let mut best = f64::INFINITY;
            let mut text = String::new();
            for _ in 0..rounds.max(1) {
                let (_, rep) = terraplan::nurbs::fit_grid(&g, &opts).unwrap();
                if rep.timings.fit < best {
                    best = rep.timings.fit;
                    text = rep.to_text();
                }
            }
            eprintln!("=== {name} E={tol}: fastest fit {best:.4} s of {rounds}\n{text}");
            if std::env::var("PROBE_JSON").is_ok() {
                let (_, rep) = terraplan::nurbs::fit_grid(&g, &opts).unwrap();
                eprintln!("{}", serde_json::to_string(&rep.guarantee).unwrap());
            }
        }
    }
}

/// Every default-method fit of the fit benches (the 12 real rows, the synthetic desert 640² and
/// coastal 512² at the bench's tolerances), one line each with the control grid, RMSE, max error,
/// points above E and a hash of the surface's JSON (knots and control points bit for bit): a change
/// meant to keep the nets prints the same lines before and after. `DIGEST_ONLY=real` or `synthetic`.
#[test]
#[ignore]
fn digest_fits() {
    use std::hash::{Hash, Hasher};
    let only = std::env::var("DIGEST_ONLY").ok();
    let line = |name: &str, g: &terraplan::terrain::GridCloud, tol: f64| {
        let opts = terraplan::nurbs::FitOptions { tolerance_m: tol, ..Default::default() };
        let (s, rep) = terraplan::nurbs::fit_grid(g, &opts).unwrap();
        let mut h = std::collections::hash_map::DefaultHasher::new();
        serde_json::to_string(&s).unwrap().hash(&mut h);
        println!(
            "{name} E={tol}: ctrl {}x{} = {}, rmse {:e}, max {:e}, above E {}, surface {:016x}",
            rep.control_grid[0],
            rep.control_grid[1],
            rep.control_points,
            rep.rmse_vertical,
            rep.max_error,
            rep.unmet_count,
            h.finish()
        );
    };
    let data = Path::new("../shared/data");
    if only.as_deref() != Some("synthetic") && data.exists() {
        for (name, file, ro) in terraplan::bench::fit::real_scenes() {
            let g = terraplan::terrain::readers::read_terrain(&data.join(file), &ro).unwrap().grid;
            for &tol in &terraplan::bench::fit::REAL_TOLERANCES {
                line(name, &g, tol);
            }
        }
    }
    if only.as_deref() != Some("real") {
        for (name, kind, n) in terraplan::bench::fit::scenes(false) {
            let g = terraplan::bench::fit::scene_spec(kind, n).generate().unwrap();
            for tol in terraplan::bench::fit::tolerances(false) {
                line(name, &g, tol);
            }
        }
    }
}

#[test]
#[ignore]
fn routing_bench() {
    let quick = std::env::var("TERRAPLAN_BENCH_QUICK").is_ok_and(|v| v == "1");
    let instances: Vec<PathBuf> = std::env::var("TERRAPLAN_BENCH_INSTANCES")
        .map(|v| v.split(',').filter(|s| !s.is_empty()).map(PathBuf::from).collect())
        .unwrap_or_default();
    let out = if quick {
        std::env::temp_dir().join("terraplan-bench-quick/routing.csv")
    } else {
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("results/bench/routing.csv")
    };
    // TERRAPLAN_BENCH_ONLY=bisection: only the plan's runs of that formulation, appended to the CSV
    match std::env::var("TERRAPLAN_BENCH_ONLY") {
        Ok(only) => {
            let f: terraplan::routing::Formulation = only.parse().unwrap();
            let plan = terraplan::bench::routing::plan_only(quick, &[f]);
            let insts = terraplan::bench::routing::load_or_generate(&instances).unwrap();
            terraplan::bench::routing::run_plan(
                &insts,
                &out,
                &plan,
                true,
                &terraplan::routing::SolverSettings::default(),
            )
            .unwrap();
        }
        Err(_) => terraplan::bench::routing::run(&instances, &out, quick).unwrap(),
    }
    eprintln!("wrote {}", out.display());
}

/// Fleet sizing on a saved instance, timed: `SIZING_INSTANCE=path/instance_vertical.json
/// SIZING_LIMIT=2 cargo test --test bench -- --ignored probe_fleet_sizing --nocapture`.
#[test]
#[ignore]
fn probe_fleet_sizing() {
    let Ok(path) = std::env::var("SIZING_INSTANCE") else {
        eprintln!("SIZING_INSTANCE not set");
        return;
    };
    let limit: f64 = std::env::var("SIZING_LIMIT").ok().and_then(|s| s.parse().ok()).unwrap_or(2.0);
    let inst = terraplan::routing::Instance::load_json(Path::new(&path)).unwrap();
    let s = terraplan::routing::SolverSettings { time_limit_s: limit, ..Default::default() };
    let t = std::time::Instant::now();
    let fs = terraplan::routing::fleet_size(&inst, &s).unwrap();
    println!(
        "{} waypoints, limit {limit} s: {:?} UAVs (MST bound {}, proven {}) in {:.2} s; {:?}",
        inst.n(),
        fs.uavs,
        fs.mst_bound_uavs,
        fs.proven,
        t.elapsed().as_secs_f64(),
        fs.attempts
    );
}
