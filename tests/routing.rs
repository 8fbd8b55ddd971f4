//! Routing: formulations against brute force, against each other, the checker against bad
//! solutions, and every status path. Every MILP here is tiny; no timed assertions.

use terraplan::routing::generate::{GridSpec, random_instance};
use terraplan::routing::{
    self, Fleet, Formulation, Instance, Objective, ProbeModel, Route, SolveStatus, SolverSettings, WarmStart, checker,
    solve,
};

mod common;
use common::brute_force;

fn exact(formulation: Formulation, warm: WarmStart) -> SolverSettings {
    SolverSettings {
        time_limit_s: 20.0,
        mip_rel_gap: 0.0,
        formulation,
        warm_start: warm,
        heuristic_iterations: 200,
        ..SolverSettings::default()
    }
}

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() <= 1e-6 * a.abs().max(1.0)
}

/// A tiny instance where D binds: m UAVs, D = `frac` × the single-tour length.
fn tiny(n: usize, m: usize, seed: u64, frac: f64) -> Instance {
    let mut inst = random_instance(n, 800.0, m, 1e9, seed).unwrap();
    let one = brute_force(&inst, Objective::MinSum, true).unwrap();
    inst.fleet.route_bound_m = frac * one;
    inst
}

#[test]
fn formulations_match_brute_force_on_tiny_instances() {
    let forms = [
        Formulation::Paper,
        Formulation::PaperSym,
        Formulation::TwoIndex,
        Formulation::TwoCommodity,
        Formulation::Heuristic,
    ];
    let mut compared = 0;
    for (seed, n, m, frac) in [(1, 6, 2, 0.75), (2, 7, 2, 0.7), (3, 8, 3, 0.6), (4, 5, 3, 0.9)] {
        let inst = tiny(n, m, seed, frac);
        for objective in [Objective::MinSum, Objective::MinMax] {
            let Some(opt) = brute_force(&inst, objective, true) else { continue };
            for f in forms {
                let ws = if f == Formulation::Heuristic { WarmStart::Heuristic } else { WarmStart::None };
                let r = solve(&inst, objective, &exact(f, ws)).unwrap();
                assert!(r.checked, "{f} {objective} seed {seed}: {:?}", r.check.violations);
                let v = r.objective_value.unwrap();
                if f == Formulation::Heuristic {
                    assert_eq!(r.status, SolveStatus::HeuristicOnly);
                    assert!(v >= opt - 1e-6, "heuristic {v} below the optimum {opt}");
                } else {
                    assert_eq!(r.status, SolveStatus::Optimal, "{f} {objective} seed {seed}");
                    // bisection (two-commodity min-max) resolves L to 1e-5 relative
                    let tol =
                        if f == Formulation::TwoCommodity && objective == Objective::MinMax { 1e-5 } else { 1e-6 };
                    assert!((v - opt).abs() <= tol * opt, "{f} {objective} seed {seed}: {v} vs brute force {opt}");
                    assert!(r.bound.unwrap() <= opt + 1e-6 * opt);
                }
                compared += 1;
            }
        }
    }
    assert!(compared >= 30);
}

#[test]
fn warm_start_and_no_empty_routes_match_brute_force() {
    let inst = tiny(7, 3, 11, 0.8);
    for objective in [Objective::MinSum, Objective::MinMax] {
        for allow_empty in [true, false] {
            let opt = brute_force(&inst, objective, allow_empty).unwrap();
            for f in [Formulation::Paper, Formulation::TwoIndex, Formulation::TwoCommodity] {
                let s = SolverSettings { allow_empty_routes: allow_empty, ..exact(f, WarmStart::Heuristic) };
                let r = solve(&inst, objective, &s).unwrap();
                assert_eq!(r.status, SolveStatus::Optimal);
                assert!(r.checked, "{:?}", r.check.violations);
                assert!(close(r.objective_value.unwrap(), opt), "{f} {objective} empty={allow_empty}");
                assert_eq!(r.start_accepted, Some(true), "{f} {objective} empty={allow_empty}");
                if !allow_empty {
                    assert_eq!(r.routes.len(), 3);
                    assert!(r.routes.iter().all(|r| !r.nodes.is_empty()));
                }
            }
        }
    }
}

#[test]
fn all_formulations_agree_on_small_instances() {
    // 12 waypoints on a grid, 2 UAVs, D binding
    let spec = GridSpec {
        cols: 4,
        rows: 3,
        spacing_m: 130.0,
        relief_m: 20.0,
        seed: 5,
        uavs: 2,
        route_bound_m: 1000.0,
        ..GridSpec::default()
    };
    let inst = spec.generate().unwrap();
    for objective in [Objective::MinSum, Objective::MinMax] {
        let mut values = Vec::new();
        for f in [Formulation::Paper, Formulation::PaperSym, Formulation::TwoIndex, Formulation::TwoCommodity] {
            let r = solve(&inst, objective, &exact(f, WarmStart::Heuristic)).unwrap();
            assert_eq!(r.status, SolveStatus::Optimal, "{f} {objective}");
            assert!(r.checked, "{:?}", r.check.violations);
            values.push((f, r.objective_value.unwrap()));
        }
        let h = solve(&inst, objective, &exact(Formulation::Heuristic, WarmStart::Heuristic)).unwrap();
        for &(f, v) in &values {
            assert!(close(v, values[0].1), "{objective}: {f} {v} vs {} {}", values[0].0, values[0].1);
        }
        assert!(h.objective_value.unwrap() >= values[0].1 - 1e-6);
    }
    // 13 random waypoints, 2 UAVs: two-index against the symmetric paper model
    let mut inst = random_instance(13, 900.0, 2, 1e9, 22).unwrap();
    let one = routing::heuristic::run(
        &{
            let mut i = inst.clone();
            i.fleet.uavs = 1;
            i
        },
        &routing::heuristic::HeuristicParams {
            objective: Objective::MinSum,
            allow_empty_routes: true,
            iterations: 100,
            time_limit_s: 2.0,
            work_limit: None,
            seed: 0,
            stop_when_feasible: false,
        },
    )
    .unwrap();
    inst.fleet.route_bound_m = 0.7 * one.objective;
    let a = solve(&inst, Objective::MinSum, &exact(Formulation::TwoIndex, WarmStart::Heuristic)).unwrap();
    let b = solve(&inst, Objective::MinSum, &exact(Formulation::PaperSym, WarmStart::Heuristic)).unwrap();
    assert_eq!((a.status, b.status), (SolveStatus::Optimal, SolveStatus::Optimal));
    assert!(a.checked && b.checked);
    assert!(close(a.objective_value.unwrap(), b.objective_value.unwrap()));
}

fn good_solution(inst: &Instance) -> Vec<Route> {
    let r = solve(inst, Objective::MinSum, &exact(Formulation::Heuristic, WarmStart::Heuristic)).unwrap();
    assert!(r.checked);
    r.routes
}

#[test]
fn checker_rejects_bad_solutions() {
    let inst = tiny(8, 2, 31, 0.75);
    let routes = good_solution(&inst);
    let total: f64 = routes.iter().map(|r| r.length_m).sum();
    let ok = checker::check(&inst, &routes, Objective::MinSum, total);
    assert!(ok.passed, "{:?}", ok.violations);
    let rebuilt = |rs: Vec<Vec<usize>>| -> Vec<Route> {
        rs.into_iter().enumerate().map(|(k, nodes)| Route::new(&inst, k + 1, nodes)).collect()
    };
    let lists: Vec<Vec<usize>> = routes.iter().map(|r| r.nodes.clone()).collect();
    let sum = |rs: &[Route]| rs.iter().map(|r| r.length_m).sum::<f64>();
    let expect = |rs: &[Route], claimed: f64, word: &str| {
        let c = checker::check(&inst, rs, Objective::MinSum, claimed);
        assert!(!c.passed);
        assert!(c.violations.iter().any(|v| v.contains(word)), "wanted {word:?} in {:?}", c.violations);
    };
    // missed waypoint
    let mut l = lists.clone();
    let gone = l[0].pop().unwrap();
    let rs = rebuilt(l);
    expect(&rs, sum(&rs), "never visited");
    // duplicate
    let mut l = lists.clone();
    l[1].push(gone);
    let rs = rebuilt(l);
    expect(&rs, sum(&rs), "more than once");
    // over-long route: everything on UAV 1
    let rs = rebuilt(vec![lists.concat()]);
    expect(&rs, sum(&rs), "over the bound");
    // wrong objective
    expect(&routes, total + 1.0, "claimed objective");
    // wrong claimed length
    let mut rs = routes.clone();
    rs[0].length_m -= 5.0;
    expect(&rs, total - 5.0, "claims");
    // depot mid-route, unknown node, bad UAV number, too many routes
    let mut l = lists.clone();
    l[0].insert(1, 0);
    let rs = rebuilt(l);
    expect(&rs, sum(&rs), "depot mid-route");
    let mut rs = routes.clone();
    rs[0].nodes.push(99);
    expect(&rs, total, "nodes run");
    let mut rs = routes.clone();
    rs[0].uav = 7;
    expect(&rs, total, "UAV numbers");
    let mut rs = routes.clone();
    rs.push(Route::new(&inst, 2, vec![]));
    expect(&rs, total, "routes for a fleet");
    // min-max objective recomputed as the longest route
    let longest = routes.iter().map(|r| r.length_m).fold(0.0, f64::max);
    assert!(checker::check(&inst, &routes, Objective::MinMax, longest).passed);
    assert!(!checker::check(&inst, &routes, Objective::MinMax, total).passed);
}

fn line_instance(d_max: f64, uavs: usize) -> Instance {
    // depot at 0, waypoints at ±100 m: each round trip 200 m, the MST 200 m, one tour 400 m
    let fleet = Fleet { uavs, route_bound_m: d_max, speed_mps: 8.0 };
    Instance::new("line", [0.0, 0.0, 150.0], vec![[-100.0, 0.0, 150.0], [100.0, 0.0, 150.0]], vec![10, 11], fleet)
        .unwrap()
}

#[test]
fn infeasible_instances_every_path() {
    // a waypoint out of reach: the precheck names it, HiGHS is not run
    let mut inst = line_instance(300.0, 2);
    inst.waypoints[1] = [400.0, 0.0, 150.0];
    inst = Instance::new("far", inst.depot, inst.waypoints.clone(), vec![10, 11], inst.fleet).unwrap();
    let why = routing::explain_infeasibility(&inst).unwrap();
    assert!(why.contains("waypoint 11") && why.contains("round trip"), "{why}");
    let r = solve(&inst, Objective::MinSum, &exact(Formulation::TwoIndex, WarmStart::Heuristic)).unwrap();
    assert_eq!(r.status, SolveStatus::InfeasiblePrecheck);
    assert!(r.highs_status.is_none() && !r.checked && r.routes.is_empty());
    // the same with the precheck off: HiGHS proves it
    let s = SolverSettings { precheck: false, ..exact(Formulation::Paper, WarmStart::None) };
    let r = solve(&inst, Objective::MinSum, &s).unwrap();
    assert_eq!(r.status, SolveStatus::Infeasible);
    assert!(r.infeasibility.unwrap().contains("waypoint 11"));
    // fleet too small by the MST bound
    let inst = line_instance(150.0 + 60.0, 1);
    let inst = Instance::new(
        "mst",
        inst.depot,
        vec![[-100.0, 0.0, 150.0], [100.0, 0.0, 150.0], [0.0, 100.0, 150.0]],
        vec![1, 2, 3],
        inst.fleet,
    )
    .unwrap();
    let why = routing::explain_infeasibility(&inst).unwrap();
    assert!(why.contains("minimum spanning tree"), "{why}");
    // every round trip fits and the MST bound passes, yet one UAV cannot fly both: only HiGHS knows
    let inst = line_instance(300.0, 1);
    assert!(routing::explain_infeasibility(&inst).is_none());
    for f in [Formulation::Paper, Formulation::PaperSym, Formulation::TwoIndex, Formulation::TwoCommodity] {
        for objective in [Objective::MinSum, Objective::MinMax] {
            let r = solve(&inst, objective, &exact(f, WarmStart::Heuristic)).unwrap();
            assert_eq!(r.status, SolveStatus::Infeasible, "{f} {objective}");
            assert_eq!(r.highs_status.as_deref(), Some("Infeasible"));
            assert!(!r.checked && r.routes.is_empty() && r.objective_value.is_none());
            assert!(r.infeasibility.is_some());
        }
    }
    let h = solve(&inst, Objective::MinSum, &exact(Formulation::Heuristic, WarmStart::Heuristic)).unwrap();
    assert_eq!(h.status, SolveStatus::HeuristicNoSolution);
    // two UAVs can
    let r = solve(&line_instance(300.0, 2), Objective::MinMax, &exact(Formulation::TwoIndex, WarmStart::None)).unwrap();
    assert_eq!(r.status, SolveStatus::Optimal);
    assert!(close(r.objective_value.unwrap(), 200.0) && r.checked);
}

#[test]
fn time_limit_statuses_are_kept_apart() {
    // the paper model of a 60-waypoint instance, no start, a tiny time limit: no incumbent
    let spec = GridSpec { cols: 10, rows: 6, seed: 3, ..GridSpec::default() };
    let inst = spec.generate().unwrap();
    let s = SolverSettings { time_limit_s: 0.2, ..exact(Formulation::Paper, WarmStart::None) };
    let r = solve(&inst, Objective::MinMax, &s).unwrap();
    assert_eq!(r.status, SolveStatus::TimeLimitNoIncumbent, "{:?}", r.highs_status);
    assert_eq!(r.highs_status.as_deref(), Some("ReachedTimeLimit"));
    assert!(r.routes.is_empty() && !r.checked && r.objective_value.is_none());
    // with the heuristic start the same limit leaves an incumbent, checked
    let s = SolverSettings { time_limit_s: 0.2, ..exact(Formulation::Paper, WarmStart::Heuristic) };
    let r = solve(&inst, Objective::MinMax, &s).unwrap();
    assert_eq!(r.status, SolveStatus::TimeLimitWithIncumbent, "{:?}", r.highs_status);
    assert!(r.checked, "{:?}", r.check.violations);
    // (HiGHS may not even have a bound yet)
    assert!(r.gap.is_none_or(|g| g > 0.0));
    assert!(r.lower_bounds.best >= r.lower_bounds.farthest_round_trip_m);
    assert!(r.first_feasible_s.unwrap() <= r.seconds);
}

#[test]
fn fleet_sizing_finds_the_fewest_uavs() {
    let inst = line_instance(300.0, 5);
    let s = SolverSettings { time_limit_s: 5.0, ..SolverSettings::default() };
    let fs = routing::fleet_size(&inst, &s).unwrap();
    // one UAV: proven infeasible by HiGHS (the MST bound allows it); two suffice
    assert_eq!(fs.uavs, Some(2));
    assert!(fs.proven);
    assert_eq!(fs.mst_bound_uavs, 1);
    assert!(fs.why_not_fewer.contains("HiGHS proved 1"), "{}", fs.why_not_fewer);
    assert_eq!(fs.routes.len(), 2);
    // a grid that needs 3 by the MST bound alone
    let spec = GridSpec { cols: 5, rows: 4, route_bound_m: 1100.0, uavs: 1, ..GridSpec::default() };
    let inst = spec.generate().unwrap();
    let fs = routing::fleet_size(&inst, &s).unwrap();
    assert!(fs.uavs.unwrap() >= fs.mst_bound_uavs && fs.mst_bound_uavs >= 3, "{fs:?}");
    assert!(fs.why_not_fewer.contains("spanning tree") || fs.why_not_fewer.contains("HiGHS"));
}

#[test]
fn fleet_sizing_under_a_short_time_limit_keeps_the_heuristics_fleet() {
    // 306 waypoints 104 m apart with the take-off 2 km away: every route commutes 4 km, which the
    // MST bound counts once, so it says 4 UAVs where about 10 are needed. The sizing used to try
    // each size upwards with the heuristic and HiGHS, and a 2 s sizing gave up at the MST bound's
    // size ("not tried within the time limit") with no fleet at all
    let (cols, rows, sp) = (17, 18, 104.0);
    let wps: Vec<[f64; 3]> =
        (0..rows).flat_map(|r| (0..cols).map(move |c| [c as f64 * sp, r as f64 * sp, 150.0])).collect();
    let ids = (1..=wps.len()).collect();
    let fleet = Fleet { uavs: 1, route_bound_m: 9000.0, speed_mps: 8.0 };
    let inst = Instance::new("far take-off", [-2000.0, 0.0, 150.0], wps, ids, fleet).unwrap();
    let s = SolverSettings { time_limit_s: 2.0, ..SolverSettings::default() };
    let t = std::time::Instant::now();
    let fs = routing::fleet_size(&inst, &s).unwrap();
    let secs = t.elapsed().as_secs_f64();
    let k = fs.uavs.unwrap_or_else(|| panic!("no fleet: {fs:?}"));
    assert!(k > fs.mst_bound_uavs, "{:?}", fs.attempts);
    // a wall-clock promise (a probe is not started in less time than the longest took)
    assert!(secs < 2.0 + 2.0, "{secs} s for a 2 s sizing");
    // the fleet flies: every waypoint once, every route within D
    let mut ik = inst.clone();
    ik.fleet.uavs = k;
    let total: f64 = fs.routes.iter().map(|r| r.length_m).sum();
    let c = checker::check(&ik, &fs.routes, Objective::MinSum, total);
    assert!(c.passed && fs.routes.len() == k, "{c:?}");
    // every size from the MST bound to the answer is accounted for, once, in order; the answer's
    // says feasible, and no size below it does
    let sizes: Vec<usize> = fs.attempts.iter().map(|a| a.uavs).collect();
    assert_eq!(sizes, (fs.mst_bound_uavs..=k).collect::<Vec<_>>(), "{:?}", fs.attempts);
    assert!(fs.attempts.last().unwrap().outcome.contains("feasible ("), "{:?}", fs.attempts);
    assert!(fs.attempts[..sizes.len() - 1].iter().all(|a| !a.outcome.starts_with("feasible")), "{:?}", fs.attempts);
    // above 250 waypoints HiGHS solves a restricted model, which proves nothing infeasible
    assert!(!fs.proven && fs.why_not_fewer.contains("not proven"), "{}", fs.why_not_fewer);
    // a run's fixed fleet is probed: the fewest found is never above it
    let hinted = routing::fleet_size_with_hint(&inst, &s, Some(k + 3)).unwrap();
    assert!(hinted.uavs.is_some_and(|h| h <= k + 3), "{:?}", hinted.attempts);
    // and a fixed fleet too small to fly it does not keep the sizing from a fleet (probed before
    // the one-per-waypoint size, it took the time that one needed, and the sizing found none)
    let small = routing::fleet_size_with_hint(&inst, &s, Some(fs.mst_bound_uavs + 1)).unwrap();
    assert!(small.uavs.is_some(), "{:?}", small.attempts);
    eprintln!("{k} UAVs (MST bound {}) in {secs:.2} s: {:?}", fs.mst_bound_uavs, fs.attempts);
}

#[test]
fn instances_replay_from_json() {
    let inst = tiny(6, 2, 41, 0.8);
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("i.json");
    inst.save_json(&p).unwrap();
    let back = Instance::load_json(&p).unwrap();
    let s = exact(Formulation::TwoIndex, WarmStart::Heuristic);
    let a = solve(&inst, Objective::MinSum, &s).unwrap();
    let b = solve(&back, Objective::MinSum, &s).unwrap();
    assert_eq!(a.objective_value, b.objective_value);
    let text = serde_json::to_string(&a).unwrap();
    assert!(text.contains("\"status\":\"optimal\"") && text.contains("\"formulation\":\"two-index\""));
    // the two-commodity model needs d_ij = d_ji: an asymmetric matrix is refused by name, and the
    // two-index model still solves it
    let mut v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&p).unwrap()).unwrap();
    let d01 = v["dist"]["data"][1].as_f64().unwrap();
    v["dist"]["data"][1] = serde_json::json!(d01 + 25.0);
    let asym: Instance = serde_json::from_value(v).unwrap();
    assert!(!asym.is_symmetric() && back.is_symmetric());
    let e = solve(&asym, Objective::MinSum, &exact(Formulation::TwoCommodity, WarmStart::Heuristic)).unwrap_err();
    assert!(e.to_string().contains("symmetric") && e.to_string().contains("two-index"), "{e}");
    let r = solve(&asym, Objective::MinSum, &s).unwrap();
    assert!(r.checked && r.status == SolveStatus::Optimal);
}

#[test]
fn settings_are_validated_and_threads_fixed_per_process() {
    let inst = tiny(5, 2, 51, 0.8);
    let s = SolverSettings { time_limit_s: -1.0, ..SolverSettings::default() };
    assert!(solve(&inst, Objective::MinSum, &s).unwrap_err().to_string().contains("time_limit_s"));
    // the cut caps: the pricing's cut state holds 64 subset-row cuts; the capacity cuts stop at 256
    for (s, key) in [
        (SolverSettings { colgen_sr_cuts: 65, ..SolverSettings::default() }, "colgen_sr_cuts"),
        (SolverSettings { colgen_cap_cuts: 257, ..SolverSettings::default() }, "colgen_cap_cuts"),
        // an ng-memory is 32 bits
        (SolverSettings { colgen_ng_max: 33, ..SolverSettings::default() }, "colgen_ng_max"),
    ] {
        let e = solve(&inst, Objective::MinMax, &s).unwrap_err().to_string();
        assert!(e.contains(key) && e.contains("at most"), "{e}");
    }
    // the first solve fixed threads = 1 (every test uses the default); another count is refused
    let _ = solve(&inst, Objective::MinSum, &exact(Formulation::TwoIndex, WarmStart::None)).unwrap();
    let s = SolverSettings { threads: 2, ..exact(Formulation::TwoIndex, WarmStart::None) };
    assert!(solve(&inst, Objective::MinSum, &s).unwrap_err().to_string().contains("threads"));
}

#[test]
fn two_index_options_match_brute_force() {
    // root subtour cuts, and for min-max the min-sum bound solve first
    let inst = tiny(8, 2, 61, 0.7);
    for objective in [Objective::MinSum, Objective::MinMax] {
        let opt = brute_force(&inst, objective, true).unwrap();
        let s = SolverSettings {
            sec_rounds: 5,
            minsum_bound_share: 0.3,
            ..exact(Formulation::TwoIndex, WarmStart::Heuristic)
        };
        let r = solve(&inst, objective, &s).unwrap();
        assert_eq!(r.status, SolveStatus::Optimal);
        assert!(r.checked && close(r.objective_value.unwrap(), opt), "{objective}");
        assert!(r.lower_bounds.best <= opt * (1.0 + 1e-9));
        if objective == Objective::MinMax {
            let b = r.lower_bounds.minsum_over_m.unwrap();
            assert!(r.lower_bounds.minsum_highs_bound.is_some() && b <= opt * (1.0 + 1e-9));
        }
    }
}

#[test]
fn highs_log_trajectory_is_parsed() {
    let log = "\
        Nodes      |    B&B Tree     |            Objective Bounds              |  Dynamic Constraints |       Work
Src  Proc. InQueue |  Leaves   Expl. | BestBound       BestSol              Gap |   Cuts   InLp Confl. | LpIters     Time

         0       0         0   0.00%   0               13417.127481     100.00%        0      0      0         0     1.2s
 R       0       0         0   0.00%   13390.537977    13417.127481       0.20%        0      0      0     22738    14.6s
      3702       6       967  97.78%   13415.709562    inf                  inf     3113    164    626     1602k   182.9s
MIP start solution is feasible: objective value is 13417.127481
";
    let (t, accepted) = routing::parse_log(log, true);
    assert_eq!(t.len(), 3);
    assert_eq!((t[0].t_s, t[0].bound, t[0].incumbent), (1.2, Some(0.0), Some(13417.127481)));
    assert_eq!(t[1].bound, Some(13390.537977));
    assert_eq!((t[2].t_s, t[2].incumbent), (182.9, None));
    assert_eq!(accepted, Some(true));
}

#[test]
fn bench_writes_its_csv() {
    let inst = tiny(6, 2, 71, 0.8);
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("i.json");
    inst.save_json(&p).unwrap();
    let out = dir.path().join("bench/routing.csv");
    terraplan::bench::routing::run(&[p], &out, true).unwrap();
    let text = std::fs::read_to_string(&out).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    assert_eq!(lines.len(), 1 + terraplan::bench::routing::plan(true).len());
    assert!(lines[0].starts_with("instance,waypoints,uavs,objective,formulation,warm_start"));
    assert!(lines[1..].iter().all(|l| l.contains(",true,")), "{text}");
}

#[test]
fn bisection_matches_brute_force_for_min_max() {
    let mut at_resolution = 0;
    for (seed, n, m, frac) in [(81, 7, 2, 0.7), (82, 8, 3, 0.6)] {
        let inst = tiny(n, m, seed, frac);
        let Some(opt) = brute_force(&inst, Objective::MinMax, true) else { continue };
        for warm in [WarmStart::Heuristic, WarmStart::None] {
            for probe in [ProbeModel::MinSum, ProbeModel::MinMax] {
                // optimal only within mip_rel_gap: at 1e-6 the probes (resolving 1e-5) stop at their
                // resolution unless one probe's restricted optimum is the global one
                for gap in [1e-6, 1e-4] {
                    let s = SolverSettings {
                        mip_rel_gap: gap,
                        bisection_probe: probe,
                        // the bisection's own bound (the colgen stage has its own test)
                        colgen_share: 0.0,
                        ..exact(Formulation::Bisection, warm)
                    };
                    let r = solve(&inst, Objective::MinMax, &s).unwrap();
                    let within = r.gap.unwrap() <= gap + routing::tol::CLAIM_REL;
                    let want = if within { SolveStatus::Optimal } else { SolveStatus::ResolutionLimit };
                    at_resolution += usize::from(!within);
                    assert_eq!(r.status, want, "seed {seed} {warm} {probe} gap {:?}: {:?}", r.gap, r.bisection);
                    assert!(r.checked, "{:?}", r.check.violations);
                    let v = r.objective_value.unwrap();
                    assert!(v <= opt * (1.0 + gap.max(1e-5)) + 1e-9, "{probe}: {v} vs {opt}");
                    assert!(v >= opt * (1.0 - 1e-9), "{probe}: {v} below the optimum {opt}");
                    let b = r.bound.unwrap();
                    assert!(b <= opt * (1.0 + 1e-9) && b <= v, "{probe}: bound {b} vs optimum {opt}");
                    assert!(r.gap.unwrap() <= gap.max(1e-5) * (1.0 + 1e-6) + 1e-12, "{probe}: gap {:?}", r.gap);
                    assert_eq!(r.bound_source.as_deref(), Some("bisection"));
                }
            }
        }
    }
    assert!(at_resolution > 0, "the resolution-limit path was exercised");
    // an instance no fleet can fly: the probe at D is infeasible
    let s = exact(Formulation::Bisection, WarmStart::Heuristic);
    let r = solve(&line_instance(300.0, 1), Objective::MinMax, &s).unwrap();
    assert_eq!(r.status, SolveStatus::Infeasible);
    assert_eq!(r.bisection.len(), 1);
}

/// Min-max without presolve (`presolve_minmax = false`) still proves the brute-force optimum, for
/// the two-index model and for bisection, and reads back from TOML.
#[test]
fn min_max_without_presolve_matches_brute_force() {
    let s: SolverSettings = toml::from_str("presolve_minmax = false").unwrap();
    assert_eq!(s.presolve_minmax, Some(false));
    let mut compared = 0;
    for (seed, n, m, frac) in [(81, 7, 2, 0.7), (82, 8, 3, 0.6)] {
        let inst = tiny(n, m, seed, frac);
        let Some(want) = brute_force(&inst, Objective::MinMax, true) else { continue };
        for f in [Formulation::TwoIndex, Formulation::Bisection] {
            // the min-max probes are the ones presolve_minmax applies to
            let settings = SolverSettings {
                presolve_minmax: Some(false),
                mip_rel_gap: 1e-4,
                bisection_probe: ProbeModel::MinMax,
                ..exact(f, WarmStart::None)
            };
            let r = solve(&inst, Objective::MinMax, &settings).unwrap();
            assert_eq!(r.status, SolveStatus::Optimal, "{f:?} seed {seed}: {:?}", r.bisection);
            assert!(r.checked, "{:?}", r.check);
            let v = r.objective_value.unwrap();
            assert!(v >= want * (1.0 - 1e-9) && v <= want * (1.0 + 1e-4), "{f:?} seed {seed}: {v} vs {want}");
            compared += 1;
        }
    }
    assert!(compared >= 2, "no feasible tiny instance to compare");
}

/// The heuristic's wall clock is a promise at any size: 2,500 waypoints (a 6.25 M-entry matrix,
/// local search from nine starts would take minutes) with a 0.5 s limit stop well before 20 s.
/// A missing deadline check makes this test run for minutes, not fail by a margin.
#[test]
fn the_heuristic_keeps_its_time_limit_on_a_large_instance() {
    use terraplan::routing::heuristic::{HeuristicParams, run};
    let inst = random_instance(2500, 20_000.0, 12, 1e9, 3).unwrap();
    let p = HeuristicParams {
        objective: Objective::MinSum,
        allow_empty_routes: true,
        iterations: 1_000_000,
        time_limit_s: 0.5,
        work_limit: None,
        seed: 1,
        stop_when_feasible: false,
    };
    let t = std::time::Instant::now();
    let sol = run(&inst, &p).expect("a solution");
    let secs = t.elapsed().as_secs_f64();
    assert!(secs < 20.0, "took {secs:.1} s on a 0.5 s limit");
    let visited: usize = sol.routes.iter().map(|r| r.len()).sum();
    assert_eq!(visited, 2500, "every waypoint routed even when stopped early");
    assert!(sol.stopped_by_clock, "the safety net is reported when it fires");
}

/// The Lagrangian forest bound never exceeds the brute-force optimum of the total (nor, / m, of
/// the longest route), on 50 random instances of 5–8 waypoints with 1–3 UAVs, with and without
/// empty routes and with D binding or not; and it is at least as strong as the MST bound on most.
#[test]
fn lagrangian_bound_never_exceeds_the_optimum() {
    use terraplan::routing::bounds::{lagrangian, mst_length};
    let far = std::time::Instant::now() + std::time::Duration::from_secs(3600);
    let (mut compared, mut above_mst) = (0, 0);
    for seed in 0..50u64 {
        let n = 5 + (seed % 4) as usize;
        let m = 1 + (seed % 3) as usize;
        let frac = if seed % 2 == 0 { 0.8 } else { 1e3 };
        let inst = tiny(n, m, 500 + seed, frac);
        for allow_empty in [true, false] {
            let Some(opt) = brute_force(&inst, Objective::MinSum, allow_empty) else { continue };
            let lag = lagrangian(&inst, allow_empty, Some(opt * 1.05), 300, far);
            assert!(lag.value <= opt * (1.0 + 1e-9), "seed {seed} empty={allow_empty}: {} > optimum {opt}", lag.value);
            let mm = brute_force(&inst, Objective::MinMax, allow_empty).unwrap();
            assert!(lag.value / m as f64 <= mm * (1.0 + 1e-9), "seed {seed}: {} / {m} > min-max {mm}", lag.value);
            compared += 1;
            above_mst += usize::from(lag.value > mst_length(&inst) * (1.0 + 1e-6));
        }
    }
    assert!(compared >= 60, "{compared} comparisons");
    assert!(above_mst * 2 >= compared, "stronger than the MST on only {above_mst} of {compared}");
}

/// A single route: the bound is the Held–Karp bound of the TSP through depot and waypoints, so on
/// points on a circle (where the tour is optimal and every degree is met) it is exact.
#[test]
fn lagrangian_bound_is_exact_on_a_circle() {
    use terraplan::routing::bounds::lagrangian;
    let k = 9;
    let wps: Vec<[f64; 3]> = (1..k)
        .map(|i| {
            let a = std::f64::consts::TAU * i as f64 / k as f64;
            [500.0 * a.cos(), 500.0 * a.sin(), 0.0]
        })
        .collect();
    let fleet = Fleet { uavs: 1, route_bound_m: 1e9, speed_mps: 8.0 };
    let inst = Instance::new("circle", [500.0, 0.0, 0.0], wps, (0..k - 1).collect(), fleet).unwrap();
    let tour = k as f64 * 2.0 * 500.0 * (std::f64::consts::PI / k as f64).sin();
    let far = std::time::Instant::now() + std::time::Duration::from_secs(3600);
    let lag = lagrangian(&inst, true, Some(tour), 1000, far);
    assert!((lag.value - tour).abs() <= 1e-3 * tour, "{} vs the tour {tour}", lag.value);
}

/// Every solve's bound is valid and never above its objective, on 50 random small instances
/// (5–8 waypoints, 1–3 UAVs, D binding or not), both objectives, the default formulation and the
/// bisection with min-sum probes.
#[test]
fn reported_bounds_never_exceed_the_optimum() {
    let mut compared = 0;
    for seed in 0..50u64 {
        let n = 5 + (seed % 4) as usize;
        let m = 1 + (seed % 3) as usize;
        let inst = tiny(n, m, 900 + seed, if seed % 2 == 0 { 0.75 } else { 1e3 });
        for objective in [Objective::MinSum, Objective::MinMax] {
            let Some(opt) = brute_force(&inst, objective, true) else { continue };
            for f in [Formulation::TwoCommodity, Formulation::Bisection] {
                let s =
                    SolverSettings { time_limit_s: 5.0, heuristic_iterations: 50, ..exact(f, WarmStart::Heuristic) };
                let r = solve(&inst, objective, &s).unwrap();
                let b = r.bound.expect("a bound");
                assert!(b <= opt * (1.0 + 1e-7), "seed {seed} {objective} {f}: bound {b} > optimum {opt}");
                if let Some(v) = r.objective_value {
                    assert!(b <= v, "seed {seed} {objective} {f}: bound {b} above the objective {v}");
                    assert!(v >= opt * (1.0 - 1e-9), "seed {seed}: objective {v} below the optimum {opt}");
                    assert!(r.checked, "{:?}", r.check.violations);
                }
                compared += 1;
            }
        }
    }
    assert!(compared >= 150, "{compared}");
}

/// Above `sparse_above` waypoints the model keeps nearest-neighbour edges only: its optimum is
/// reported as restricted (not proven for the instance) unless a valid bound closes the gap, its
/// infeasibility as restricted, and HiGHS's bound of it is never the reported bound unless the
/// edge pricing's certificate caps it.
#[test]
fn restricted_models_never_claim_proofs_for_the_instance() {
    let inst = tiny(8, 2, 77, 1e3);
    let opt = brute_force(&inst, Objective::MinSum, true).unwrap();
    let s = SolverSettings { sparse_above: 5, neighbours: 3, ..exact(Formulation::TwoCommodity, WarmStart::Heuristic) };
    let r = solve(&inst, Objective::MinSum, &s).unwrap();
    assert!(r.restricted_edges.is_some());
    assert!(matches!(r.status, SolveStatus::RestrictedOptimal | SolveStatus::Optimal), "{}", r.status);
    assert!(r.checked);
    assert_ne!(r.bound_source.as_deref(), Some("highs"));
    assert!(r.bound.unwrap() <= opt * (1.0 + 1e-9));
    if r.status == SolveStatus::Optimal {
        assert!(r.gap.unwrap() <= s.mip_rel_gap + 1e-12);
    }
    // two clusters far apart and one UAV: the route must join them by an edge no waypoint's
    // nearest neighbour gives, so the restricted model (without a start) is infeasible while the
    // instance is not
    let wps = vec![[0.0, 0.0, 0.0], [10.0, 0.0, 0.0], [1000.0, 0.0, 0.0], [1010.0, 0.0, 0.0]];
    let fleet = Fleet { uavs: 1, route_bound_m: 1e6, speed_mps: 8.0 };
    let inst = Instance::new("clusters", [500.0, 500.0, 0.0], wps, (0..4).collect(), fleet).unwrap();
    let s = SolverSettings { sparse_above: 2, neighbours: 1, ..exact(Formulation::TwoCommodity, WarmStart::None) };
    let r = solve(&inst, Objective::MinSum, &s).unwrap();
    assert_eq!(r.status, SolveStatus::RestrictedInfeasible);
    assert!(r.infeasibility.is_none() || !r.infeasibility.as_deref().unwrap().contains("proved"));
    let full = solve(&inst, Objective::MinSum, &exact(Formulation::TwoCommodity, WarmStart::None)).unwrap();
    assert_eq!(full.status, SolveStatus::Optimal);
}

/// The edge pricing (src/routing/edge_pricing.rs) makes a restricted min-sum model's bound a bound
/// of the instance: on 50 random instances (n = 6–9, 1–3 UAVs, D binding or loose) kept to their
/// 2 nearest edges per waypoint, the reported bound is never above the brute-force optimum, the
/// LP bound from the duals is below it too, "optimal" is claimed only at the optimum, and the
/// certificate proves at least half of them; with and without the heuristic's start (whose edges
/// the restricted model keeps), the latter with 1 or 2 nearest edges.
#[test]
fn edge_pricing_certifies_restricted_bounds_against_brute_force() {
    for warm in [WarmStart::Heuristic, WarmStart::None] {
        let (mut certified, mut proven, mut restricted_worse, mut feasible) = (0, 0, 0, 0);
        for seed in 0..50u64 {
            let n = 6 + (seed % 4) as usize;
            let m = 1 + (seed % 3) as usize;
            let frac = [1e3, 0.7, 0.55][(seed / 3 % 3) as usize];
            let inst = tiny(n, m, 500 + seed, frac);
            let Some(opt) = brute_force(&inst, Objective::MinSum, true) else {
                continue;
            };
            let k = if warm == WarmStart::Heuristic { 2 } else { 1 + (seed % 2) as usize };
            let s = SolverSettings { sparse_above: 3, neighbours: k, ..exact(Formulation::TwoCommodity, warm) };
            let r = solve(&inst, Objective::MinSum, &s).unwrap();
            assert!(r.restricted_edges.is_some());
            let what = format!(
                "{warm} seed {seed} (n {n}, m {m}, D ×{frac}): opt {opt:.3}, {} {:?} {:?}",
                r.status, r.bound, r.edge_pricing
            );
            if let Some(b) = r.bound {
                assert!(b <= opt * (1.0 + 1e-9), "{what}");
            }
            if let Some(lp) = r.lower_bounds.edge_lp_m {
                assert!(lp <= opt * (1.0 + 1e-9), "{what}");
            }
            if r.status == SolveStatus::Optimal {
                assert!(r.objective_value.unwrap() <= opt * (1.0 + 1e-6), "{what}");
                proven += 1;
            }
            if r.status.has_solution() {
                assert!(r.checked, "{what}");
                if r.objective_value.unwrap() > opt * (1.0 + 1e-6) {
                    restricted_worse += 1;
                    assert_ne!(r.status, SolveStatus::Optimal, "{what}");
                }
            }
            certified += r.edge_pricing.is_some() as usize;
            feasible += 1;
        }
        println!(
            "{warm}: {feasible} feasible, certified {certified}, proven {proven}, restricted above the optimum {restricted_worse}"
        );
        assert!(feasible >= 30, "{feasible}");
        if warm == WarmStart::Heuristic {
            // the heuristic's edges keep the restricted LP feasible
            assert_eq!(certified, feasible);
        } else {
            // one nearest edge leaves some restricted LPs infeasible: no certificate there
            assert!(certified >= feasible / 2, "{certified} of {feasible}");
        }
        assert!(2 * proven >= feasible, "{proven} of {feasible}");
    }
}

/// Min-max bisection after the column-generation bound: with less than 30 s left no HiGHS probe
/// starts (HiGHS overran such probes' limits by up to 19 s and they found nothing), so the column
/// generation takes that time too; without the column generation the probes run as before.
#[test]
fn no_bisection_probe_starts_short_of_time_after_column_generation() {
    let inst = random_instance(40, 2500.0, 3, 1e9, 31).unwrap();
    let base = SolverSettings { time_limit_s: 8.0, formulation: Formulation::Bisection, ..SolverSettings::default() };
    let t = std::time::Instant::now();
    let r = solve(&inst, Objective::MinMax, &base).unwrap();
    let wall = t.elapsed().as_secs_f64();
    assert!(!r.colgen.is_empty());
    assert!(r.bisection.is_empty(), "{:?}", r.bisection);
    assert!(r.checked && r.status.has_solution(), "{}", r.status);
    assert!(wall <= 8.0 * 1.05 + 2.0, "{wall:.1} s");
    let s = SolverSettings { colgen_share: 0.0, ..base };
    let r = solve(&inst, Objective::MinMax, &s).unwrap();
    assert!(r.colgen.is_empty());
    assert!(!r.bisection.is_empty() || r.status == SolveStatus::Optimal, "{}", r.status);
    assert!(r.checked);
}

/// `time_limit_s` is the wall clock of the whole solve (heuristics, bound solves, probes and
/// HiGHS): a 3 s limit on 150 waypoints, both objectives, ends within 5 % + 2 s. A stage without a
/// clock would run for its own limit (the heuristic's alone is 60 s).
#[test]
fn the_time_limit_holds_for_the_whole_solve() {
    let inst = random_instance(150, 3000.0, 4, 1e9, 8).unwrap();
    for (objective, f) in [
        (Objective::MinSum, Formulation::TwoCommodity),
        (Objective::MinMax, Formulation::Bisection),
        (Objective::MinMax, Formulation::TwoIndex),
    ] {
        let s = SolverSettings { time_limit_s: 3.0, heuristic_iterations: 1_000_000, ..SolverSettings::default() };
        let s = SolverSettings { formulation: f, ..s };
        let t = std::time::Instant::now();
        let r = solve(&inst, objective, &s).unwrap();
        let wall = t.elapsed().as_secs_f64();
        assert!(wall <= 3.0 * 1.05 + 2.0, "{objective} {f}: {wall:.1} s on a 3 s limit");
        assert!(r.seconds <= wall + 1e-6);
    }
}

/// An instance without waypoints is solved without HiGHS (whose bindings panic on an empty model):
/// the empty route set, objective 0, for every formulation and start.
#[test]
fn zero_waypoints_is_the_empty_route_set() {
    let fleet = Fleet { uavs: 2, route_bound_m: 1000.0, speed_mps: 8.0 };
    let inst = Instance::new("empty", [0.0, 0.0, 0.0], Vec::new(), Vec::new(), fleet).unwrap();
    for f in [Formulation::Paper, Formulation::TwoIndex, Formulation::TwoCommodity, Formulation::Bisection] {
        for warm in [WarmStart::None, WarmStart::Heuristic] {
            for objective in [Objective::MinSum, Objective::MinMax] {
                let r = solve(&inst, objective, &exact(f, warm)).unwrap();
                assert_eq!(r.status, SolveStatus::Optimal, "{f} {warm} {objective}");
                assert_eq!(r.objective_value, Some(0.0));
                assert!(r.routes.is_empty() && r.checked, "{:?}", r.check.violations);
            }
        }
    }
}

/// The column-generation bound on the longest route is never above the brute-force optimum, on 50
/// random small instances (D binding on most), started far above it (hi = 2 L*).
#[test]
fn colgen_bound_never_exceeds_the_optimum() {
    use std::time::{Duration, Instant};
    use terraplan::routing::colgen::{ColgenOpts, lower_bound};
    let mut tight = 0;
    let mut tried = 0;
    let mut from_pool = 0;
    let mut with_caps = 0;
    let (mut with_growth, mut tight_grown) = (0, 0);
    for seed in 0..50u64 {
        let n = 5 + (seed % 5) as usize;
        let m = 2 + (seed % 2) as usize;
        let frac = 0.6 + 0.05 * (seed % 7) as f64;
        let inst = tiny(n, m, 900 + seed, frac);
        let Some(opt) = brute_force(&inst, Objective::MinMax, true) else { continue };
        tried += 1;
        let lo = terraplan::routing::bounds::farthest_round_trip(&inst).1;
        let out =
            lower_bound(&inst, lo, 2.0 * opt, &[], &ColgenOpts::default(), Instant::now() + Duration::from_secs(20));
        assert!(out.bound <= opt * (1.0 + 1e-9), "seed {seed}: colgen bound {} above the optimum {opt}", out.bound);
        assert!(out.bound >= lo, "seed {seed}: the bound fell below its start");
        with_caps += usize::from(out.steps.iter().any(|s| s.cap_cuts > 0));
        if out.bound >= opt * (1.0 - 1e-4) {
            tight += 1;
        }
        // neighbourhoods of 2 that grow over the LP's cycles: routes revisit waypoints, the bound
        // holds as they grow, and the grown LP is as tight
        let o = ColgenOpts { ng_size: 2, ng_grow: terraplan::routing::colgen::NG_MAX, ..Default::default() };
        let grown = lower_bound(&inst, lo, 2.0 * opt, &[], &o, Instant::now() + Duration::from_secs(20));
        assert!(
            grown.bound <= opt * (1.0 + 1e-9),
            "seed {seed}: grown ng, bound {} above the optimum {opt}",
            grown.bound
        );
        with_growth += usize::from(grown.steps.iter().any(|s| s.ng_added > 0));
        tight_grown += usize::from(grown.bound >= opt * (1.0 - 1e-4));
        // the pool's incumbent: a partition into ≤ m routes, none under the optimum's longest
        let deadline = Instant::now() + Duration::from_secs(10);
        if let Some(routes) = terraplan::routing::colgen::pool_incumbent(&inst, &out.pool, 2.0 * opt, 1, 0, deadline) {
            from_pool += 1;
            assert!(routes.len() <= m, "seed {seed}: {} routes", routes.len());
            let mut seen: Vec<usize> = routes.concat();
            seen.sort();
            assert_eq!(seen, (1..=n).collect::<Vec<_>>(), "seed {seed}: not a partition");
            let longest = routes.iter().map(|r| terraplan::routing::result::route_length(&inst, r)).fold(0.0, f64::max);
            assert!(longest >= opt * (1.0 - 1e-9) && longest < 2.0 * opt, "seed {seed}: {longest} vs {opt}");
        }
    }
    assert!(tried >= 40, "only {tried} feasible instances");
    assert!(from_pool * 2 >= tried, "the pool gave an incumbent on only {from_pool} of {tried}");
    // the distance-capacity cuts (on by default) were in the LP on some: the bound above holds with them
    eprintln!("capacity cuts in {with_caps} of {tried}");
    assert!(with_caps >= 3, "capacity cuts in only {with_caps} of {tried}: the test shows nothing of them");
    // the LP bound meets L* (to the bisection's 1e-5) on nearly all at this size; a regression to a
    // weak bound shows here
    assert!(tight * 10 >= tried * 9, "colgen within 0.01 % of L* on only {tight} of {tried}");
    eprintln!("ng-neighbourhoods grew on {with_growth} of {tried}, tight on {tight_grown}");
    assert!(with_growth * 2 >= tried, "the neighbourhoods grew on only {with_growth} of {tried}");
    assert!(tight_grown * 10 >= tried * 9, "grown ng: within 0.01 % of L* on only {tight_grown} of {tried}");
}

/// Branch-and-price below an incumbent 2 % above L*: the bound never exceeds L*, every route set
/// it finds is a partition into at most m routes no shorter than L*, and on nearly all instances it
/// ends with L* found and proven (the bound within `prove_rel` of its incumbent).
#[test]
fn branch_and_price_finds_and_proves_the_optimum() {
    use std::time::{Duration, Instant};
    use terraplan::routing::colgen::{ColgenOpts, Verdict, lower_bound};
    let (mut tried, mut proven, mut improved, mut branched) = (0, 0, 0, 0);
    for seed in 0..50u64 {
        let n = 5 + (seed % 5) as usize;
        let m = 2 + (seed % 2) as usize;
        let frac = 0.6 + 0.05 * (seed % 7) as f64;
        let inst = tiny(n, m, 1700 + seed, frac);
        let Some(opt) = brute_force(&inst, Objective::MinMax, true) else { continue };
        tried += 1;
        let lo = terraplan::routing::bounds::farthest_round_trip(&inst).1;
        let hi = 1.02 * opt;
        let o = ColgenOpts::default();
        let out = lower_bound(&inst, lo, hi, &[], &o, Instant::now() + Duration::from_secs(20));
        assert!(out.bound <= opt * (1.0 + 1e-9), "seed {seed}: bound {} above the optimum {opt}", out.bound);
        let mut best = hi;
        if let Some(routes) = &out.incumbent {
            improved += 1;
            assert!(routes.len() <= m, "seed {seed}: {} routes", routes.len());
            let mut seen: Vec<usize> = routes.concat();
            seen.sort();
            assert_eq!(seen, (1..=n).collect::<Vec<_>>(), "seed {seed}: not a partition");
            best = routes.iter().map(|r| terraplan::routing::result::route_length(&inst, r)).fold(0.0, f64::max);
            assert!(best >= opt * (1.0 - 1e-9) && best < hi, "seed {seed}: incumbent {best} vs {opt}");
        }
        branched += out.steps.iter().filter(|s| matches!(s.verdict, Verdict::Branched { .. })).count();
        if out.bound >= best * (1.0 - o.prove_rel) * (1.0 - 1e-12) {
            proven += 1;
            assert!(best <= opt * (1.0 + o.prove_rel), "seed {seed}: proven {best} but L* = {opt}");
        }
    }
    assert!(tried >= 40, "only {tried} feasible instances");
    assert!(proven * 10 >= tried * 9, "proven on only {proven} of {tried}");
    assert!(improved * 2 >= tried, "a better incumbent on only {improved} of {tried}");
    // instances whose LP cannot show L* > v just below L* (found by a scan of 400): only the tree
    // proves them, and a wrong tree (a child dropped, a node pruned wrongly) shows as a bound above L*
    for (seed, n, m, frac) in [(16u64, 9, 3, 0.70), (236, 10, 4, 0.45), (284, 10, 4, 0.60)] {
        let mut inst = random_instance(n, 800.0, m, 1e9, 5000 + seed).unwrap();
        inst.fleet.route_bound_m = frac * brute_force(&inst, Objective::MinSum, true).unwrap();
        let opt = brute_force(&inst, Objective::MinMax, true).unwrap();
        let lo = terraplan::routing::bounds::farthest_round_trip(&inst).1;
        // without cuts: the tree alone
        let o = ColgenOpts { sr_cuts: 0, ..Default::default() };
        let out = lower_bound(&inst, lo, 1.02 * opt, &[], &o, Instant::now() + Duration::from_secs(60));
        assert!(out.bound <= opt * (1.0 + 1e-9), "seed {seed}: bound {} above the optimum {opt}", out.bound);
        assert!(out.bound >= opt * (1.0 - 1e-4), "seed {seed}: bound {} not within 0.01 % of {opt}", out.bound);
        let proof = out.steps.iter().rev().find(|s| matches!(s.verdict, Verdict::Branched { .. }));
        assert!(proof.is_some_and(|s| s.nodes > 1), "seed {seed}: no proof by branching: {:?}", out.steps);
        let nodes_plain: usize = out.steps.iter().map(|s| s.nodes).sum();
        branched += 1;
        // with subset-row cuts (the default): still never above L*, still proven
        let o = ColgenOpts::default();
        let out = lower_bound(&inst, lo, 1.02 * opt, &[], &o, Instant::now() + Duration::from_secs(60));
        assert!(out.bound <= opt * (1.0 + 1e-9), "seed {seed}, cuts: bound {} above the optimum {opt}", out.bound);
        assert!(out.bound >= opt * (1.0 - 1e-4), "seed {seed}, cuts: bound {} not within 0.01 % of {opt}", out.bound);
        let nodes_cuts: usize = out.steps.iter().map(|s| s.nodes).sum();
        eprintln!("seed {seed}: {nodes_plain} nodes without cuts, {nodes_cuts} with");
    }
    eprintln!("tried {tried}, proven {proven}, improved {improved}, proofs by branching {branched}");
}

/// Min-max by bisection with the column-generation stage: the optimum is found and, when the
/// colgen bound closes the gap, the status is optimal with `bound_source = "colgen"`; with
/// `colgen_share = 0` the stage does not run.
#[test]
fn colgen_stage_status_paths() {
    let mut by_colgen = 0;
    for (seed, n, m, frac) in [(81, 7, 2, 0.7), (82, 8, 3, 0.6), (83, 9, 3, 0.5), (84, 8, 2, 0.6)] {
        let inst = tiny(n, m, seed, frac);
        let Some(opt) = brute_force(&inst, Objective::MinMax, true) else { continue };
        // HiGHS's default gap: the colgen bisection resolves L* to 1e-4 and may close it alone
        let s = SolverSettings { mip_rel_gap: 1e-4, ..exact(Formulation::Bisection, WarmStart::Heuristic) };
        let r = solve(&inst, Objective::MinMax, &s).unwrap();
        assert!(r.checked, "seed {seed}: {:?}", r.check);
        assert!(!r.colgen.is_empty() && r.colgen_seconds.is_some(), "seed {seed}: the colgen stage did not run");
        let b = r.lower_bounds.colgen_m.unwrap();
        assert!(b <= opt * (1.0 + 1e-9), "seed {seed}: colgen {b} > optimum {opt}");
        if r.bound_source.as_deref() == Some("colgen") {
            by_colgen += 1;
            assert_eq!(r.status, SolveStatus::Optimal, "seed {seed}");
            assert!(close(r.objective_value.unwrap(), opt), "seed {seed}: {:?} vs {opt}", r.objective_value);
        }
        let off = SolverSettings { colgen_share: 0.0, ..s.clone() };
        let r = solve(&inst, Objective::MinMax, &off).unwrap();
        assert!(r.colgen.is_empty() && r.lower_bounds.colgen_m.is_none(), "seed {seed}: ran with share 0");
        assert_ne!(r.bound_source.as_deref(), Some("colgen"));
    }
    assert!(by_colgen >= 1, "the colgen bound closed no gap on these instances");
}
