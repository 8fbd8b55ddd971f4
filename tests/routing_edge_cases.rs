//! Routing instances nobody had tried (a probe found each): one capture point given twice, and
//! a route bound so large that, used as the models' big-M, it broke HiGHS's tolerances. Both had
//! routes that skip waypoints reported "optimal" (the checker caught them).

use terraplan::routing::generate::random_instance;
use terraplan::routing::{Fleet, Formulation, Instance, Objective, SolveStatus, SolverSettings, solve};

mod common;
use common::brute_force;

#[test]
fn a_capture_point_given_twice_is_refused_by_name() {
    let fleet = Fleet { uavs: 2, route_bound_m: 500.0, speed_mps: 8.0 };
    let wps = vec![[100.0, 0.0, 50.0], [0.0, 100.0, 50.0], [100.0, 1e-5, 50.0]];
    let e = Instance::new("dup", [0.0, 0.0, 50.0], wps, vec![10, 11, 12], fleet).unwrap_err().to_string();
    assert!(e.contains("waypoints 1 and 3") && e.contains("ids 10 and 12") && e.contains("merge"), "{e}");
    // A millimetre apart is two points.
    let wps = vec![[100.0, 0.0, 50.0], [0.0, 100.0, 50.0], [100.0, 2e-3, 50.0]];
    assert!(Instance::new("near", [0.0, 0.0, 50.0], wps, vec![10, 11, 12], fleet).is_ok());
}

#[test]
fn a_huge_route_bound_gives_the_unbounded_optimum_in_every_formulation() {
    for (seed, d) in [(3u64, 1e9), (5, 1e12), (7, 1e15), (9, 1e300)] {
        let inst = random_instance(9, 800.0, 2, d, seed).unwrap();
        let all: f64 = (1..=inst.n()).map(|i| inst.d(0, i) + inst.d(i, 0)).sum();
        assert!(inst.fleet.route_bound_m <= all * (1.0 + 1e-12), "D {d} kept as {}", inst.fleet.route_bound_m);
        let opt = brute_force(&inst, Objective::MinSum, true).unwrap();
        for f in [Formulation::Paper, Formulation::TwoIndex, Formulation::TwoCommodity] {
            let s =
                SolverSettings { time_limit_s: 30.0, mip_rel_gap: 0.0, formulation: f, ..SolverSettings::default() };
            let r = solve(&inst, Objective::MinSum, &s).unwrap();
            assert!(r.checked, "{f} D {d}: {:?}", r.check.violations);
            assert_eq!(r.status, SolveStatus::Optimal, "{f} D {d}");
            let v = r.objective_value.unwrap();
            assert!((v - opt).abs() <= 1e-6 * opt, "{f} D {d}: {v} against brute force {opt}");
        }
    }
}

#[test]
fn a_fleet_far_larger_than_the_waypoints_solves_as_one_uav_per_waypoint() {
    let fleet = Fleet { uavs: 1_000_000, route_bound_m: 500.0, speed_mps: 8.0 };
    let wps = vec![[100.0, 0.0, 50.0], [0.0, 100.0, 50.0], [100.0, 100.0, 50.0]];
    let inst = Instance::new("swarm", [0.0, 0.0, 50.0], wps, vec![1, 2, 3], fleet).unwrap();
    for objective in [Objective::MinSum, Objective::MinMax] {
        let r = solve(&inst, objective, &SolverSettings { time_limit_s: 10.0, ..SolverSettings::default() }).unwrap();
        assert!(r.checked && r.status == SolveStatus::Optimal && r.uavs == 1_000_000, "{objective}: {:?}", r.status);
        let few = Instance { fleet: Fleet { uavs: 3, ..fleet }, ..inst.clone() };
        let s = solve(&few, objective, &SolverSettings { time_limit_s: 10.0, ..SolverSettings::default() }).unwrap();
        assert!((r.objective_value.unwrap() - s.objective_value.unwrap()).abs() < 1e-9);
    }
}

/// A paper model whose HiGHS setup the time left cannot cover is not started (its presolve does
/// not look at the clock): the heuristic's routes come back at the time limit, checked, saying so.
#[test]
fn a_paper_model_too_large_for_the_time_left_is_not_started() {
    let inst = random_instance(60, 2000.0, 4, 1e5, 11).unwrap();
    let s = SolverSettings { time_limit_s: 0.3, formulation: Formulation::Paper, ..SolverSettings::default() };
    let r = solve(&inst, Objective::MinSum, &s).unwrap();
    assert_eq!(r.status, SolveStatus::TimeLimitWithIncumbent);
    // built and not started, or (its size known from n and m beforehand) not even built
    let h = r.highs_status.as_deref().unwrap_or_default();
    assert!(h.starts_with("not started") || h.starts_with("not built"), "{h}");
    if h.starts_with("not started") {
        assert!(r.model.nonzeros as f64 > terraplan::routing::PAPER_SETUP_NNZ_PER_S * 0.3, "{:?}", r.model);
    }
    assert!(r.checked && r.objective_value.is_some());
    // n = 300, m = 4: about 3.6 M nonzeros, far past what 0.3 s covers: never built (at n = 1,500 and
    // m = 10 the build alone took 35 s and 9.7 GB)
    let big = random_instance(300, 4000.0, 4, 1e6, 12).unwrap();
    let r = solve(&big, Objective::MinSum, &s).unwrap();
    let h = r.highs_status.as_deref().unwrap_or_default();
    assert!(h.starts_with("not built") && r.model.nonzeros == 0, "{h} {:?}", r.model);
    assert!(r.checked && r.objective_value.is_some());
}
