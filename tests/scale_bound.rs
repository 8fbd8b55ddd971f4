//! The radial bound (src/routing/scale_bound.rs): never above a brute-force optimum on random small
//! instances (central and corner depots, D binding, non-metric asymmetric matrices), and its
//! status paths through `solve`.

use terraplan::routing::generate::random_instance;
use terraplan::routing::scale_bound::{StepRule, minmax_bound, minmax_bound_with, radial_lagrangian};
use terraplan::routing::{
    DistanceMatrix, Fleet, Formulation, Instance, Objective, SolveStatus, SolverSettings, bounds, solve,
};

mod common;
use common::brute_force;

/// SplitMix64, for the instances' shapes (seeded, deterministic).
struct Rng(u64);
impl Rng {
    fn next(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9E3779B97F4A7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58476D1CE4E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D049BB133111EB);
        ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// Instance `seed` of kind `kind`: 0 central depot, 1 depot off a corner, 2 corner with a
/// perturbed (asymmetric, non-metric) matrix; D between the farthest round trip and 2.5 times it.
fn instance(kind: usize, seed: u64) -> Instance {
    let mut rng = Rng(seed * 7919 + kind as u64);
    let n = 4 + (rng.next() * 6.0) as usize; // 4..=9
    let m = 1 + (rng.next() * 3.0) as usize;
    let base = random_instance(n, 1000.0, m, 1e9, seed).unwrap();
    let depot = if kind == 0 { base.depot } else { [-80.0, -60.0, 150.0] };
    let mut pts = vec![depot];
    pts.extend(base.waypoints.iter().copied());
    let mut dist = DistanceMatrix::euclidean(&pts);
    if kind == 2 {
        for i in 0..dist.size {
            for j in 0..dist.size {
                if i != j {
                    dist.data[i * dist.size + j] *= 0.4 + 1.6 * rng.next();
                }
            }
        }
    }
    let frt = (1..=n).map(|i| dist.data[i] + dist.data[i * dist.size]).fold(0.0, f64::max);
    let fleet = Fleet { uavs: m, route_bound_m: frt * (1.0 + 1.5 * rng.next()), speed_mps: 8.0 };
    Instance::with_distances(
        format!("radial-{kind}-{seed}"),
        depot,
        base.waypoints.clone(),
        base.waypoint_ids.clone(),
        fleet,
        dist,
    )
    .unwrap()
}

fn far() -> std::time::Instant {
    std::time::Instant::now() + std::time::Duration::from_secs(60)
}

#[test]
fn radial_bound_never_exceeds_brute_force_optimum() {
    let mut checked = [0usize; 3];
    let mut tight = 0;
    for (kind, count) in checked.iter_mut().enumerate() {
        for seed in 0..60 {
            let base = instance(kind, seed);
            let (_, frt) = bounds::farthest_round_trip(&base);
            // the instance's D, and D at the farthest round trip and 10 % above it, where the cuts
            // bind (with the forest bound's step rule returning to its best multipliers, the two
            // bounds agree at most of the looser D)
            for (variant, d) in [base.fleet.route_bound_m, frt, 1.1 * frt].into_iter().enumerate() {
                let mut inst = base.clone();
                inst.fleet.route_bound_m = d;
                for allow_empty in [true, false] {
                    let Some(opt) = brute_force(&inst, Objective::MinSum, allow_empty) else { continue };
                    // the Polyak target at the optimum itself pushes the multipliers hardest
                    for upper in [None, Some(opt)] {
                        let r = radial_lagrangian(&inst, allow_empty, d, upper, None, 2000, far());
                        assert!(
                            r.value <= opt * (1.0 + 1e-9) + 1e-9,
                            "{} (D {d}, allow_empty {allow_empty}): bound {} above the optimum {opt}",
                            inst.name,
                            r.value
                        );
                        let forest = bounds::lagrangian(&inst, allow_empty, upper, 2000, far()).value;
                        if r.value > forest * (1.0 + 1e-6) {
                            tight += 1;
                        }
                    }
                    let opt_max = brute_force(&inst, Objective::MinMax, allow_empty).unwrap();
                    let r = minmax_bound(&inst, allow_empty, frt.min(opt_max), d, 300, far());
                    assert!(
                        r.value <= opt_max * (1.0 + 1e-9) + 1e-9,
                        "{} (D {d}, allow_empty {allow_empty}): min-max bound {} above the optimum {opt_max}",
                        inst.name,
                        r.value
                    );
                    if variant == 0 {
                        *count += 1;
                    }
                }
            }
        }
    }
    assert!(checked.iter().all(|&c| c >= 50), "feasible instances per kind: {checked:?}");
    // the cuts must do something somewhere, or this test tests only the forest bound
    assert!(tight > 20, "the radial bound beat the forest bound only {tight} times");
}

/// The min-max bisection with the route credit (each route left empty credited v: the test
/// min_k [R_k(v) − k·v] > 0) and the min-max step rule, and without them, is never above the
/// brute-force longest route; the credit must raise the bound somewhere. Probes from 0 (the
/// farthest round trip is no bound for the non-metric matrices), up to D and up to just above the
/// optimum.
#[test]
fn minmax_route_credit_never_exceeds_brute_force_optimum() {
    let mut checked = 0;
    let mut raised = 0;
    let mut above_frt = 0;
    for kind in 0..3 {
        for seed in 0..60 {
            let inst = instance(kind, seed);
            let d = inst.fleet.route_bound_m;
            let (_, frt) = bounds::farthest_round_trip(&inst);
            for allow_empty in [true, false] {
                let Some(opt) = brute_force(&inst, Objective::MinMax, allow_empty) else { continue };
                for hi in [d, (opt * 1.02).min(d)] {
                    let with = minmax_bound_with(&inst, allow_empty, 0.0, hi, 300, far(), &StepRule::minmax(), true);
                    let without =
                        minmax_bound_with(&inst, allow_empty, 0.0, hi, 300, far(), &StepRule::default(), false);
                    for (label, r) in [("credit", &with), ("no credit", &without)] {
                        assert!(
                            r.value <= opt * (1.0 + 1e-9) + 1e-9,
                            "{} (allow_empty {allow_empty}, hi {hi}, {label}): bound {} above the optimum {opt}; probes {:?}",
                            inst.name,
                            r.value,
                            r.probes
                        );
                    }
                    if with.value > without.value * (1.0 + 1e-6) {
                        raised += 1;
                    }
                    if with.value > frt.min(opt) * (1.0 + 1e-6) {
                        above_frt += 1;
                    }
                    checked += 1;
                }
            }
        }
    }
    assert!(checked >= 300, "{checked} instances checked");
    // the credit and the bisection must do something, or this test tests only the round trip
    println!("credit raised the bound on {raised}, above min(round trip, optimum) on {above_frt} of {checked}");
    assert!(raised > 20 && above_frt > 50, "credit raised {raised}, above the round trip {above_frt} of {checked}");
}

/// A corner-depot grid where D binds: 18 × 18 cells of 130 m, depot 140 m off a corner, 4 UAVs.
fn corner_grid() -> Instance {
    let mut wps = Vec::new();
    for r in 0..18 {
        for c in 0..18 {
            wps.push([c as f64 * 130.0, r as f64 * 130.0, 150.0]);
        }
    }
    let n = wps.len();
    let fleet = Fleet { uavs: 6, route_bound_m: 9000.0, speed_mps: 10.0 };
    Instance::new("corner-grid", [-100.0, -100.0, 150.0], wps, (1..=n).collect(), fleet).unwrap()
}

fn heuristic_settings() -> SolverSettings {
    SolverSettings {
        time_limit_s: 20.0,
        formulation: Formulation::Heuristic,
        heuristic_iterations: 300,
        radial_above: 0,
        ..SolverSettings::default()
    }
}

#[test]
fn radial_stage_reports_its_bound_and_source() {
    let inst = corner_grid();
    let res = solve(&inst, Objective::MinSum, &heuristic_settings()).unwrap();
    assert_eq!(res.status, SolveStatus::HeuristicOnly);
    let radial = res.lower_bounds.radial_total_m.expect("the radial stage ran");
    let forest = res.lower_bounds.lagrangian_m.unwrap();
    assert!(radial > forest, "radial {radial} not above the forest bound {forest}");
    assert_eq!(res.bound_source.as_deref(), Some("radial_lagrangian"));
    assert_eq!(res.bound, Some(radial));
    assert!(res.bound.unwrap() <= res.objective_value.unwrap());
    assert!(res.radial_seconds.is_some());
    assert!(res.checked);

    let res = solve(&inst, Objective::MinMax, &heuristic_settings()).unwrap();
    let longest = res.lower_bounds.radial_longest_m.expect("the radial stage ran");
    assert!(longest <= res.objective_value.unwrap());
    assert!(res.lower_bounds.radial_total_m.is_none());
    assert!(res.bound.unwrap() >= longest);
}

#[test]
fn radial_stage_skipped_when_off_or_small_or_infeasible() {
    let inst = corner_grid();
    let off = SolverSettings { radial_share: 0.0, ..heuristic_settings() };
    let res = solve(&inst, Objective::MinSum, &off).unwrap();
    assert!(res.lower_bounds.radial_total_m.is_none() && res.radial_seconds.is_none());
    assert_ne!(res.bound_source.as_deref(), Some("radial_lagrangian"));
    let small = SolverSettings { radial_above: 1000, ..heuristic_settings() };
    let res = solve(&inst, Objective::MinSum, &small).unwrap();
    assert!(res.lower_bounds.radial_total_m.is_none());
    // out of reach: the precheck answers before any bound stage
    let mut far_inst = corner_grid();
    far_inst.fleet.route_bound_m = 3000.0;
    let res = solve(&far_inst, Objective::MinSum, &heuristic_settings()).unwrap();
    assert_eq!(res.status, SolveStatus::InfeasiblePrecheck);
    assert!(res.lower_bounds.radial_total_m.is_none());
}

#[test]
fn radial_share_is_validated() {
    let s = SolverSettings::default().with_overrides(&["radial_share=1.5".into()]);
    assert!(s.unwrap_err().to_string().contains("radial_share"));
    let s = SolverSettings::default().with_overrides(&["radial_share=0.2".into(), "radial_above=10".into()]).unwrap();
    assert_eq!((s.radial_share, s.radial_above), (0.2, 10));
}

#[test]
fn radial_stage_keeps_the_time_limit() {
    let inst = corner_grid();
    let s = SolverSettings {
        time_limit_s: 1.0,
        heuristic_iterations: 1_000_000_000,
        heuristic_time_limit_s: 1.0,
        ..heuristic_settings()
    };
    let t = std::time::Instant::now();
    let res = solve(&inst, Objective::MinSum, &s).unwrap();
    let wall = t.elapsed().as_secs_f64();
    assert!(wall <= 1.05 + 2.0, "{wall} s on a 1 s limit");
    assert!(res.bound.is_some());
}

/// Step rules of the radial subgradient at one route bound, cold starts:
/// `cargo test --test scale_bound measure_step_rules -- --ignored --nocapture`.
#[test]
#[ignore]
fn measure_step_rules() {
    use terraplan::routing::scale_bound::{StepRule, radial_lagrangian_rule};
    let which = std::env::var("RULES_AT").unwrap_or("scale729:9981".into());
    let (name, v) = which.split_once(':').unwrap();
    let v: f64 = v.parse().unwrap();
    let iters: usize = std::env::var("RULES_ITERS").ok().and_then(|s| s.parse().ok()).unwrap_or(1000);
    let p = format!("results/bench/scale/{name}.instance.json");
    let inst = Instance::load_json(std::path::Path::new(&p)).unwrap();
    let m = inst.fleet.uavs as f64;
    let d = StepRule::default();
    let rules = [
        d,
        StepRule { g_weight: 0.1, deflection: 0.8, ..d },
        StepRule { g_weight: 0.1, patience: 50, ..d },
        StepRule { g_weight: 0.1, deflection: 0.8, patience: 50, ..d },
        StepRule { g_weight: 0.3, deflection: 0.8, patience: 50, ..d },
        StepRule { g_weight: 0.03, deflection: 0.8, patience: 50, ..d },
        StepRule { g_weight: 0.1, deflection: 0.9, patience: 50, ..d },
        StepRule { g_weight: 0.1, deflection: 0.8, patience: 100, ..d },
    ];
    for rule in rules {
        let r = radial_lagrangian_rule(&inst, true, v, Some(m * v * 1.001), None, iters, far(), &rule);
        println!(
            "{name} v {v} {rule:?}: B(v) {:.1} ratio to m·v {:.5} ({} its, {:.1} s)",
            r.value,
            r.value / (m * v),
            r.iterations,
            r.seconds
        );
    }
}

/// Min-max probes at fixed route bounds, cold, with and without the route credit, default and
/// min-max step rules: `cargo test --test scale_bound measure_minmax_probes -- --ignored --nocapture`.
#[test]
#[ignore]
fn measure_minmax_probes() {
    use terraplan::routing::scale_bound::{StepRule, minmax_probe};
    let which = std::env::var("PROBES_AT").unwrap_or("scale729:9960,9981".into());
    let (name, vs) = which.split_once(':').unwrap();
    let iters: usize = std::env::var("PROBES_ITERS").ok().and_then(|s| s.parse().ok()).unwrap_or(1000);
    let p = format!("results/bench/scale/{name}.instance.json");
    let inst = Instance::load_json(std::path::Path::new(&p)).unwrap();
    let km = inst.fleet.uavs.min(inst.n()) as f64;
    for v in vs.split(',').map(|x| x.parse::<f64>().unwrap()) {
        for (rn, rule) in [("default", StepRule::default()), ("minmax", StepRule::minmax())] {
            for credit in [false, true] {
                let r = minmax_probe(&inst, true, v, iters, far(), &rule, credit);
                println!(
                    "{name} v {v} rule {rn} credit {credit}: R(v) {:.1} / K·v {:.5} (k_lo {}, {} its, {:.1} s)",
                    r.value,
                    r.value / (km * v),
                    r.min_routes,
                    r.iterations,
                    r.seconds
                );
            }
        }
    }
}

/// The min-max bisection as the solve's radial stage runs it (300 iterations per probe, from the
/// farthest round trip up to the best known longest route), before (default rule, no credit) and
/// after: `cargo test --test scale_bound measure_minmax_bisection -- --ignored --nocapture`.
#[test]
#[ignore]
fn measure_minmax_bisection() {
    use terraplan::routing::scale_bound::{StepRule, minmax_bound_with};
    let secs: f64 = std::env::var("BISECTION_S").ok().and_then(|s| s.parse().ok()).unwrap_or(10.0);
    for (name, best) in [("scale306", 7940.7), ("scale729", 10506.3), ("scale1024", 12241.3)] {
        let p = format!("results/bench/scale/{name}.instance.json");
        let Ok(inst) = Instance::load_json(std::path::Path::new(&p)) else { continue };
        let (_, frt) = bounds::farthest_round_trip(&inst);
        for (label, rule, credit) in [
            ("before", StepRule::default(), false),
            ("after", StepRule::minmax(), true),
            ("after, with reset", StepRule { reset: true, ..StepRule::minmax() }, true),
        ] {
            let deadline = std::time::Instant::now() + std::time::Duration::from_secs_f64(secs);
            let r = minmax_bound_with(&inst, true, frt, best, 300, deadline, &rule, credit);
            println!(
                "{name} {label}: best known {best} frt {frt:.1} bound {:.1} gap {:.4} ({:.1} s, {} probes) {:?}",
                r.value,
                1.0 - r.value / best,
                r.seconds,
                r.probes.len(),
                r.probes.iter().map(|p| (p.0.round(), p.1.round())).collect::<Vec<_>>()
            );
        }
    }
}

/// Issue 16, item 2: the forest Lagrangian (bounds::lagrangian) against the same subgradient with
/// the cut multipliers frozen at 0 (`g_weight` 0: the forest bound exactly) under other step rules,
/// at D on the scale instances: `cargo test --test scale_bound measure_forest_rules -- --ignored --nocapture`
/// (`FOREST_ONLY=1`: bounds::lagrangian alone).
#[test]
#[ignore]
fn measure_forest_rules() {
    use terraplan::routing::scale_bound::{StepRule, radial_lagrangian_rule};
    for name in ["scale306", "scale729", "scale1024"] {
        let p = format!("results/bench/scale/{name}.instance.json");
        let Ok(inst) = Instance::load_json(std::path::Path::new(&p)) else { continue };
        let d = inst.fleet.route_bound_m;
        let t = std::time::Instant::now();
        let lag = bounds::lagrangian(&inst, true, None, 3000, far());
        println!(
            "{name}: bounds::lagrangian {:.2} ({} its, {:.1} s, degrees met {})",
            lag.value,
            lag.iterations,
            t.elapsed().as_secs_f64(),
            lag.degrees_met
        );
        if std::env::var("FOREST_ONLY").is_ok() {
            continue;
        }
        let f = StepRule { g_weight: 0.0, ..StepRule::default() };
        for rule in [
            f,
            StepRule { mu0: 0.1, ..f },
            StepRule { mu0: 0.01, ..f },
            StepRule { mu0: 0.01, patience: 100, ..f },
            StepRule { mu0: 0.001, patience: 100, deflection: 0.0, ..f },
        ] {
            let r = radial_lagrangian_rule(&inst, true, d, None, None, 3000, far(), &rule);
            println!(
                "{name}: forest {rule:?}: {:.2} (first {:.2}, {} its, {:.1} s)",
                r.value, r.first_value, r.iterations, r.seconds
            );
        }
    }
}

/// The min-sum radial bound as the solve's radial stage runs it (1,000 iterations at D, Polyak
/// target the best known total), with and without the return to the best multipliers at each
/// halving: `cargo test --test scale_bound measure_minsum_reset -- --ignored --nocapture`.
#[test]
#[ignore]
fn measure_minsum_reset() {
    use terraplan::routing::scale_bound::{StepRule, radial_lagrangian_rule};
    for (name, best) in [("scale306", 47106.0), ("scale729", 114609.8), ("scale1024", 161916.5)] {
        let p = format!("results/bench/scale/{name}.instance.json");
        let Ok(inst) = Instance::load_json(std::path::Path::new(&p)) else { continue };
        let d = inst.fleet.route_bound_m;
        for reset in [false, true] {
            let rule = StepRule { reset, ..StepRule::default() };
            // (reset false is the default rule)
            let r = radial_lagrangian_rule(&inst, true, d, Some(best), None, 1000, far(), &rule);
            println!(
                "{name} reset {reset}: radial {:.1} gap to {best} {:.4} ({} its, {:.1} s)",
                r.value,
                1.0 - r.value / best,
                r.iterations,
                r.seconds
            );
        }
    }
}
