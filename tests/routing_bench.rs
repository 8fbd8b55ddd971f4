//! The routing benchmark (not a test; takes tens of minutes). Run with
//! `cargo test --test routing_bench -- --ignored --nocapture`; it writes results/bench/routing.csv
//! (and per-solve JSON and HiGHS logs in results/bench/routing/). `TERRAPLAN_BENCH_QUICK=1` runs
//! the same plan with time limits of seconds; `TERRAPLAN_BENCH_INSTANCES=a.json,b.json` replaces the
//! generated paper-scale instances; `TERRAPLAN_BENCH_ONLY=bisection` runs only that formulation's
//! rows and appends them.

use std::path::PathBuf;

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
            let plan = terraplan::routing::bench::plan_only(quick, &[f]);
            let insts = terraplan::routing::bench::load_or_generate(&instances).unwrap();
            terraplan::routing::bench::run_plan(
                &insts,
                &out,
                &plan,
                true,
                &terraplan::routing::SolverSettings::default(),
            )
            .unwrap();
        }
        Err(_) => terraplan::routing::bench::run(&instances, &out, quick).unwrap(),
    }
    eprintln!("wrote {}", out.display());
}
