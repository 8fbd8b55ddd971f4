//! The granular heuristic (issue 16): valid routes on random instances (each waypoint once,
//! every route within D, re-checked by the independent checker), deterministic for a seed and an
//! iteration budget, and never worse than its construction start. No timings here: speed is in
//! results/bench/scale.csv.

use terraplan::routing::generate::random_instance;
use terraplan::routing::heuristic::{HeuristicKnobs, HeuristicParams, HeuristicSolution, run_with};
use terraplan::routing::{Instance, Objective, Route, checker};

fn params(objective: Objective, allow_empty: bool, iterations: usize, seed: u64) -> HeuristicParams {
    HeuristicParams {
        objective,
        allow_empty_routes: allow_empty,
        iterations,
        // a safety net far away: every run here is bounded by its iterations (asserted)
        time_limit_s: 3600.0,
        work_limit: None,
        seed,
        stop_when_feasible: false,
    }
}

/// `neighbours` per waypoint, the granular search at every size (0: the full search).
fn knobs(neighbours: usize) -> HeuristicKnobs {
    HeuristicKnobs { neighbours, granular_above: 0, progress: false, route_elimination: true }
}

/// The independent checker's verdict on a heuristic solution, plus the checks it leaves to us
/// (empty routes when they are not allowed, the claimed lengths).
fn assert_valid(inst: &Instance, sol: &HeuristicSolution, objective: Objective, allow_empty: bool, what: &str) {
    assert_eq!(sol.routes.len(), inst.fleet.uavs, "{what}: one list per UAV");
    let routes: Vec<Route> = sol
        .routes
        .iter()
        .zip(&sol.lengths)
        .enumerate()
        .map(|(k, (r, &l))| Route { uav: k + 1, nodes: r.clone(), length_m: l })
        .collect();
    let rep = checker::check(inst, &routes, objective, sol.objective);
    assert!(rep.passed, "{what}: {:?}", rep.violations);
    if !allow_empty {
        assert!(sol.routes.iter().all(|r| !r.is_empty()), "{what}: an empty route where none is allowed");
    }
    assert!(!sol.stopped_by_clock, "{what}: the clock, not the iterations, ended the run");
}

/// Random instances of 40–400 waypoints and 2–9 UAVs, D loose or binding, empty routes allowed
/// or not, granular with 8 and 40 neighbours and the full search: every solution passes the checker.
#[test]
fn granular_search_gives_valid_routes_on_random_instances() {
    let mut tight_checked = 0;
    for seed in 0..6u64 {
        let n = [40, 90, 150, 250, 400, 120][seed as usize];
        let m = 2 + (seed as usize * 3) % 8;
        let mut inst = random_instance(n, 4000.0, m, 1e9, 100 + seed).unwrap();
        for objective in [Objective::MinSum, Objective::MinMax] {
            for neighbours in [8, 40, 0] {
                if neighbours == 0 && n > 150 {
                    continue; // the full search is O(n²) per pass: kept to the small ones
                }
                let allow_empty = seed % 2 == 0;
                let what = format!("n={n} m={m} {objective} k={neighbours} empty={allow_empty} loose D");
                let sol = run_with(&inst, &params(objective, allow_empty, 60, seed), &knobs(neighbours))
                    .unwrap_or_else(|| panic!("{what}: no solution with D = 1e9"));
                assert_valid(&inst, &sol, objective, allow_empty, &what);
            }
        }
        // D binding: 3 % above the longest route of a min-max solution
        let mm = run_with(&inst, &params(Objective::MinMax, false, 60, seed), &knobs(40)).unwrap();
        inst.fleet.route_bound_m = mm.objective * 1.03;
        for objective in [Objective::MinSum, Objective::MinMax] {
            let what = format!("n={n} m={m} {objective} D = {:.0} (binding)", inst.fleet.route_bound_m);
            if let Some(sol) = run_with(&inst, &params(objective, false, 60, seed), &knobs(40)) {
                assert_valid(&inst, &sol, objective, false, &what);
                assert!(sol.lengths.iter().any(|&l| l > 0.9 * inst.fleet.route_bound_m), "{what}: D never close");
                tight_checked += 1;
            }
        }
    }
    assert!(tight_checked >= 8, "only {tight_checked} of 12 runs with a binding D found routes within D");
}

/// The same seed and iteration budget give the same routes (twice, and with other runs between);
/// another seed gives other routes on at least one instance.
#[test]
fn granular_search_is_deterministic_for_a_seed() {
    let mut differs = false;
    for (n, m) in [(200, 4), (500, 8)] {
        let inst = random_instance(n, 6000.0, m, 1e9, n as u64).unwrap();
        for objective in [Objective::MinSum, Objective::MinMax] {
            let p = params(objective, true, 80, 7);
            let a = run_with(&inst, &p, &knobs(30)).unwrap();
            let _other = run_with(&inst, &params(objective, true, 10, 99), &knobs(30)).unwrap();
            let b = run_with(&inst, &p, &knobs(30)).unwrap();
            assert!(!a.stopped_by_clock && !b.stopped_by_clock);
            assert_eq!(a.routes, b.routes, "n={n} {objective}: two runs of seed 7 differ");
            assert_eq!(a.objective.to_bits(), b.objective.to_bits());
            assert_eq!(a.iterations, 80);
            let c = run_with(&inst, &params(objective, true, 80, 8), &knobs(30)).unwrap();
            differs |= c.routes != a.routes;
        }
    }
    assert!(differs, "the seed changes nothing: the search ignores it");
}

/// The result is never worse than the best construction start within D (min-sum exactly; min-max
/// up to its tie-breaker, which trades at most 1e-3 × the total for the longest route), and on
/// these instances the search improves on it by more than 1 %.
#[test]
fn granular_search_is_never_worse_than_its_construction() {
    for seed in 0..5u64 {
        let n = 80 + 100 * seed as usize;
        let m = 3 + seed as usize;
        let inst = random_instance(n, 5000.0, m, 1e9, 300 + seed).unwrap();
        for objective in [Objective::MinSum, Objective::MinMax] {
            let sol = run_with(&inst, &params(objective, seed % 2 == 1, 40, seed), &knobs(40)).unwrap();
            let c = sol.construction_objective.expect("D = 1e9: every construction is within D");
            let slack = match objective {
                Objective::MinSum => 1e-9 * c,
                Objective::MinMax => 1e-3 * sol.lengths.iter().sum::<f64>(),
            };
            assert!(sol.objective <= c + slack, "n={n} {objective}: {} worse than the construction {c}", sol.objective);
            assert!(sol.objective < 0.99 * c, "n={n} {objective}: {} hardly below the construction {c}", sol.objective);
        }
    }
}

/// The knobs: one neighbour cannot work and is rejected; 0 (full search) and 2 are valid.
#[test]
fn knobs_validate() {
    assert!(knobs(1).validate().is_err());
    assert!(knobs(0).validate().is_ok() && knobs(2).validate().is_ok());
    assert_eq!(HeuristicKnobs::default().neighbours, terraplan::routing::heuristic::DEFAULT_NEIGHBOURS);
}

/// A work budget ends the iterations at the same point whatever the machine's speed: a run alone
/// and a run while two threads keep both cores busy give the same routes, work and iterations,
/// stopped by the work (not the iterations, not the clock); a budget twice as large does more
/// iterations. Both search modes (granular and full). The clock cap stays far away (no timed test):
/// what this shows is that the work counted and the stop do not depend on the machine's speed.
#[test]
fn a_work_budget_ends_the_run_at_the_same_point_on_a_busy_machine() {
    use std::sync::atomic::{AtomicBool, Ordering};
    for (n, m, neighbours) in [(300, 5, 40), (60, 3, 0)] {
        let inst = random_instance(n, 6000.0, m, 1e9, 11 + n as u64).unwrap();
        for objective in [Objective::MinSum, Objective::MinMax] {
            let what = format!("n={n} {objective} k={neighbours}");
            // the work of 40 iterations, then a budget that ends about halfway through them
            let full = run_with(&inst, &params(objective, true, 40, 3), &knobs(neighbours)).unwrap();
            assert_eq!(full.iterations, 40, "{what}");
            let starts = run_with(&inst, &params(objective, true, 0, 3), &knobs(neighbours)).unwrap().work;
            assert!(starts > 0 && full.work > starts, "{what}: work {starts} / {}", full.work);
            let budget = starts + (full.work - starts) / 2;
            let p = HeuristicParams { work_limit: Some(budget), ..params(objective, true, 200, 3) };
            let alone = run_with(&inst, &p, &knobs(neighbours)).unwrap();
            let stop = AtomicBool::new(false);
            // stops the spinners however the run below ends (a panic too: the scope would
            // otherwise wait for them for ever)
            struct Stop<'a>(&'a AtomicBool);
            impl Drop for Stop<'_> {
                fn drop(&mut self) {
                    self.0.store(true, Ordering::Relaxed);
                }
            }
            let busy = std::thread::scope(|sc| {
                for _ in 0..2 {
                    sc.spawn(|| {
                        let mut x = 1u64;
                        while !stop.load(Ordering::Relaxed) {
                            x = x.wrapping_mul(6364136223846793005).wrapping_add(1);
                            std::hint::black_box(x);
                        }
                    });
                }
                let _stop = Stop(&stop);
                run_with(&inst, &p, &knobs(neighbours)).unwrap()
            });
            for (sol, how) in [(&alone, "alone"), (&busy, "busy")] {
                assert!(sol.stopped_by_work && !sol.stopped_by_clock, "{what} {how}: not ended by its work");
                assert!(sol.iterations > 0 && sol.iterations < 40, "{what} {how}: {} iterations", sol.iterations);
                assert!(sol.work >= budget, "{what} {how}: stopped at {} of {budget}", sol.work);
                assert_valid(&inst, sol, objective, true, &format!("{what} {how}"));
            }
            assert_eq!(alone.routes, busy.routes, "{what}: the busy machine's run differs");
            assert_eq!((alone.work, alone.iterations), (busy.work, busy.iterations), "{what}");
            // a budget twice as large goes on further
            let more = HeuristicParams { work_limit: Some(2 * budget), ..p };
            let more = run_with(&inst, &more, &knobs(neighbours)).unwrap();
            assert!(more.iterations > alone.iterations, "{what}: {} vs {}", more.iterations, alone.iterations);
        }
    }
}

/// Route elimination: on instances where D forces several routes but each costs its deadhead, the
/// search with it ends with no more routes than without (summed over the seeds, strictly fewer),
/// and its routes pass the checker.
#[test]
fn route_elimination_drops_routes_the_search_was_stuck_with() {
    let (mut with, mut without) = (0usize, 0usize);
    let (mut f_with, mut f_without) = (0.0, 0.0);
    for seed in 0..4u64 {
        let mut inst = random_instance(300, 4000.0, 10, 1e9, 500 + seed).unwrap();
        let mm = run_with(&inst, &params(Objective::MinMax, true, 30, seed), &knobs(40)).unwrap();
        inst.fleet.route_bound_m = mm.objective * 1.5;
        let used = |s: &HeuristicSolution| s.routes.iter().filter(|r| !r.is_empty()).count();
        let a = run_with(&inst, &params(Objective::MinSum, true, 150, seed), &knobs(40)).unwrap();
        let off = HeuristicKnobs { route_elimination: false, ..knobs(40) };
        let b = run_with(&inst, &params(Objective::MinSum, true, 150, seed), &off).unwrap();
        assert_valid(&inst, &a, Objective::MinSum, true, &format!("seed {seed} with elimination"));
        println!(
            "seed {seed}: with {} routes {:.1}, without {} routes {:.1}",
            used(&a),
            a.objective,
            used(&b),
            b.objective
        );
        with += used(&a);
        without += used(&b);
        f_with += a.objective;
        f_without += b.objective;
    }
    assert!(with < without, "{with} routes with elimination, {without} without");
    assert!(f_with < f_without, "{f_with} with elimination, {f_without} without");
}
