//! The radial bound (src/routing/scale_bound.rs): never above a brute-force optimum on random small
//! instances (central and corner depots, D binding, non-metric asymmetric matrices), and its
//! status paths through `solve`.

use terraplan::routing::generate::random_instance;
use terraplan::routing::scale_bound::{minmax_bound, radial_lagrangian};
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
            let inst = instance(kind, seed);
            let d = inst.fleet.route_bound_m;
            for allow_empty in [true, false] {
                let Some(opt) = brute_force(&inst, Objective::MinSum, allow_empty) else { continue };
                // the Polyak target at the optimum itself pushes the multipliers hardest
                for upper in [None, Some(opt)] {
                    let r = radial_lagrangian(&inst, allow_empty, d, upper, None, 2000, far());
                    assert!(
                        r.value <= opt * (1.0 + 1e-9) + 1e-9,
                        "{} (allow_empty {allow_empty}): bound {} above the optimum {opt}",
                        inst.name,
                        r.value
                    );
                    let forest = bounds::lagrangian(&inst, allow_empty, upper, 2000, far()).value;
                    if r.value > forest * (1.0 + 1e-6) {
                        tight += 1;
                    }
                }
                let opt_max = brute_force(&inst, Objective::MinMax, allow_empty).unwrap();
                let (_, frt) = bounds::farthest_round_trip(&inst);
                let r = minmax_bound(&inst, allow_empty, frt.min(opt_max), d, 300, far());
                assert!(
                    r.value <= opt_max * (1.0 + 1e-9) + 1e-9,
                    "{} (allow_empty {allow_empty}): min-max bound {} above the optimum {opt_max}",
                    inst.name,
                    r.value
                );
                *count += 1;
            }
        }
    }
    assert!(checked.iter().all(|&c| c >= 50), "feasible instances per kind: {checked:?}");
    // the cuts must do something somewhere, or this test tests only the forest bound
    assert!(tight > 20, "the radial bound beat the forest bound only {tight} times");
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
