//! Multi-UAV routing (§2.3): instances, MILP formulations in HiGHS, a construction + local-search
//! heuristic, lower bounds, fleet sizing and an independent checker.
//!
//! [`solve`] is the one entry point: it runs the precheck, the heuristic (as a warm start or
//! alone), the chosen formulation in HiGHS, reads the routes back and always runs
//! [`checker::check`] on them.

pub mod bench;
pub mod bounds;
pub mod checker;
pub mod generate;
pub mod heuristic;
pub mod instance;
mod milp;
pub mod result;
pub mod settings;

use std::time::Instant;

use serde::Serialize;

pub use bounds::{explain_infeasibility, explain_infeasibility_with};
pub use checker::CheckReport;
pub use instance::{DistanceMatrix, Fleet, Instance};
pub use milp::parse_log;
pub use result::{BisectionProbe, LowerBounds, ModelSize, Route, SolveResult, SolveStatus, TrajectoryPoint};
pub use settings::{Formulation, Objective, SolverSettings, WarmStart};

use crate::Result;

fn heuristic_params(objective: Objective, s: &SolverSettings) -> heuristic::HeuristicParams {
    heuristic::HeuristicParams {
        objective,
        allow_empty_routes: s.allow_empty_routes,
        iterations: s.heuristic_iterations,
        time_limit_s: s.heuristic_time_limit_s,
        seed: s.seed,
    }
}

/// Solves `inst` for `objective` as `settings` say, and checks the routes independently.
///
/// Errors only for invalid settings or instance, or when HiGHS cannot be run at all; every way a
/// solve can end (infeasible, time limit with or without a solution, …) is a [`SolveStatus`].
pub fn solve(inst: &Instance, objective: Objective, settings: &SolverSettings) -> Result<SolveResult> {
    settings.validate()?;
    inst.validate()?;
    if settings.formulation == Formulation::TwoCommodity && !inst.is_symmetric() {
        return Err(crate::Error::input(
            format!("instance {}", inst.name),
            "formulation two-commodity needs a symmetric distance matrix (d_ij = d_ji); use two-index",
        ));
    }
    let t0 = Instant::now();
    let n = inst.n();
    let m = inst.fleet.uavs;
    let d_max = inst.fleet.route_bound_m;
    let mst = bounds::mst_length(inst);
    let (_, frt) = bounds::farthest_round_trip(inst);
    let mut lb = LowerBounds {
        mst_m: mst,
        farthest_round_trip_m: frt,
        minsum_over_m: (objective == Objective::MinMax).then(|| mst / m as f64),
        minsum_highs_bound: None,
        best: 0.0,
    };
    let mut res = SolveResult {
        instance: inst.name.clone(),
        waypoints: n,
        uavs: m,
        objective,
        formulation: settings.formulation,
        warm_start: settings.warm_start,
        status: SolveStatus::SolverError,
        highs_status: None,
        objective_value: None,
        bound: None,
        gap: None,
        lower_bounds: lb,
        best_gap: None,
        nodes: None,
        seconds: 0.0,
        heuristic_seconds: 0.0,
        highs_seconds: 0.0,
        first_feasible_s: None,
        heuristic_objective: None,
        minsum_bound_seconds: None,
        sec_cuts: 0,
        sec_lp_bound: None,
        sec_seconds: 0.0,
        bisection: Vec::new(),
        start_accepted: None,
        routes: Vec::new(),
        checked: false,
        check: CheckReport::default(),
        trajectory: Vec::new(),
        model: ModelSize::default(),
        infeasibility: None,
        settings: settings.clone(),
    };
    let why = bounds::explain_infeasibility_with(inst, settings.allow_empty_routes);
    if settings.precheck
        && let Some(why) = why
    {
        res.status = SolveStatus::InfeasiblePrecheck;
        res.infeasibility = Some(why);
        return Ok(finish(inst, res, lb, t0));
    }

    // the heuristic: as a start, or alone
    let heur = if settings.warm_start == WarmStart::Heuristic || settings.formulation == Formulation::Heuristic {
        let h = heuristic::run(inst, &heuristic_params(objective, settings));
        res.heuristic_seconds = t0.elapsed().as_secs_f64();
        if let Some(h) = &h {
            res.heuristic_objective = Some(h.objective);
            res.first_feasible_s = Some(res.heuristic_seconds);
        }
        h
    } else {
        None
    };
    if settings.formulation == Formulation::Heuristic {
        match heur {
            Some(h) => {
                res.status = SolveStatus::HeuristicOnly;
                res.objective_value = Some(h.objective);
                res.routes = to_routes(inst, &h.routes, false);
            }
            None => res.status = SolveStatus::HeuristicNoSolution,
        }
        return Ok(finish(inst, res, lb, t0));
    }

    let run_opts = |time_limit_s: f64| milp::RunOpts {
        time_limit_s,
        mip_rel_gap: settings.mip_rel_gap,
        threads: settings.threads,
        seed: settings.seed,
        presolve: settings.presolve,
        log_file: settings.log_file.as_deref(),
    };
    let mut main_time = settings.time_limit_s;
    // min-max: a min-sum bound / m as a lower bound on the longest route
    if objective == Objective::MinMax
        && matches!(settings.formulation, Formulation::TwoIndex | Formulation::TwoCommodity | Formulation::Bisection)
        && settings.minsum_bound_share > 0.0
    {
        // the min-sum solve gets at most this share of the time limit; the min-max solve gets the
        // rest, including what the min-sum solve did not use
        let share = settings.time_limit_s * settings.minsum_bound_share;
        let mut o = milp::TwoIndexOpts {
            route_bound: d_max,
            min_routes: bounds::min_uavs_mst(inst),
            l_lower: 0.0,
            allow_empty: settings.allow_empty_routes,
            cuts: Vec::new(),
            relax: false,
        };
        let t_cuts = Instant::now();
        if settings.sec_rounds > 0 {
            let cap = 0.2 * share;
            let (cuts, _) = milp::sec_cuts(inst, Objective::MinSum, &o, settings.sec_rounds, cap, &run_opts(cap))?;
            o.cuts = cuts;
        }
        let cut_s = t_cuts.elapsed().as_secs_f64();
        let (pb, built) = build_flow_model(inst, Objective::MinSum, settings.formulation, &o);
        let start = if settings.warm_start == WarmStart::Heuristic {
            let t = Instant::now();
            let hs = heuristic::run(inst, &heuristic_params(Objective::MinSum, settings));
            res.heuristic_seconds += t.elapsed().as_secs_f64();
            hs.or(heur.clone()).and_then(|h| built.start(inst, &h.routes))
        } else {
            None
        };
        let mut ro = run_opts((share - cut_s).max(1.0));
        let log2 = settings.log_file.as_ref().map(|p| p.with_extension("minsum-bound.log"));
        ro.log_file = log2.as_deref();
        let out = milp::run(pb, start.as_deref(), &ro)?;
        main_time = (settings.time_limit_s - out.seconds - cut_s).max(1.0);
        let b = out.bound.or(match out.status {
            SolveStatus::Optimal => out.objective.map(|v| v * (1.0 - settings.mip_rel_gap)),
            _ => None,
        });
        if let Some(b) = b {
            lb.minsum_highs_bound = Some(b);
            lb.minsum_over_m = Some(b.max(mst) / m as f64);
        }
        res.minsum_bound_seconds = Some(out.seconds);
    }
    if settings.formulation == Formulation::Bisection && objective == Objective::MinMax {
        bisection(inst, settings, &mut res, &mut lb, heur.as_ref(), main_time, t0)?;
        return Ok(finish(inst, res, lb, t0));
    }
    let (pb, built) = match settings.formulation {
        Formulation::Paper | Formulation::PaperSym => milp::build_paper(
            inst,
            objective,
            settings.allow_empty_routes,
            settings.formulation == Formulation::PaperSym,
        ),
        Formulation::TwoIndex | Formulation::TwoCommodity | Formulation::Heuristic | Formulation::Bisection => {
            let route_bound = match (objective, &heur) {
                (Objective::MinMax, Some(h)) => d_max.min(h.objective * (1.0 + 1e-7)),
                _ => d_max,
            };
            let total_lb = mst.max(lb.minsum_highs_bound.unwrap_or(0.0));
            let min_routes =
                ((total_lb / route_bound) * (1.0 - 1e-9)).ceil().max(if n == 0 { 0.0 } else { 1.0 }) as usize;
            let mut o = milp::TwoIndexOpts {
                route_bound,
                min_routes,
                l_lower: frt.max(lb.minsum_over_m.unwrap_or(0.0)),
                allow_empty: settings.allow_empty_routes,
                cuts: Vec::new(),
                relax: false,
            };
            if settings.sec_rounds > 0 {
                let t = Instant::now();
                let cap = 0.2 * main_time;
                let (cuts, lp) = milp::sec_cuts(inst, objective, &o, settings.sec_rounds, cap, &run_opts(cap))?;
                res.sec_cuts = cuts.len();
                res.sec_lp_bound = lp;
                o.cuts = cuts;
                let used = t.elapsed().as_secs_f64();
                res.sec_seconds = used;
                main_time = (main_time - used).max(1.0);
            }
            build_flow_model(inst, objective, settings.formulation, &o)
        }
    };
    res.model = built.size;
    let start = heur.as_ref().and_then(|h| {
        let mut routes = h.routes.clone();
        if settings.formulation == Formulation::PaperSym {
            routes.sort_by(|a, b| {
                result::route_length(inst, b).total_cmp(&result::route_length(inst, a)).then(b.len().cmp(&a.len()))
            });
        }
        built.start(inst, &routes)
    });
    let t_highs = t0.elapsed().as_secs_f64();
    let mut main_opts = run_opts(main_time);
    if objective == Objective::MinMax {
        main_opts.presolve = settings.presolve_minmax.unwrap_or(settings.presolve);
    }
    let out = milp::run(pb, start.as_deref(), &main_opts)?;
    res.status = out.status;
    res.highs_status = Some(out.highs_status);
    res.objective_value = out.objective;
    res.bound = out.bound;
    res.gap = out.gap;
    res.nodes = out.nodes;
    res.highs_seconds = out.seconds;
    res.trajectory = out.trajectory;
    res.start_accepted = if start.is_some() { Some(out.start_accepted.unwrap_or(true)) } else { None };
    if res.first_feasible_s.is_none() {
        res.first_feasible_s = res.trajectory.iter().find(|p| p.incumbent.is_some()).map(|p| t_highs + p.t_s);
    }
    if let Some(cols) = &out.cols {
        res.routes = to_routes(inst, &built.routes(cols), built.vehicles > 1);
    }
    if res.status == SolveStatus::Infeasible {
        res.infeasibility = Some(match why {
            Some(w) => w,
            None => format!(
                "HiGHS proved the {} model infeasible: no {m} routes from the depot, each at most D = {d_max} m, \
                 cover all {n} waypoints",
                settings.formulation
            ),
        });
    }
    Ok(finish(inst, res, lb, t0))
}

/// Min-max by bisection on the route bound L. Each probe v asks HiGHS for the min-max two-index
/// model restricted to routes ≤ v (arcs with d_0i + d_ij + d_j0 > v removed, flows bounded by
/// v − d_j0): "infeasible" proves L* > v (the lower bound rises to v); a solution lowers the
/// upper bound to its longest route; a probe's own dual bound b gives L* ≥ min(b, v) in every case;
/// an optimal probe with a solution ends the search. The restricted models are much tighter than
/// the min-max model over D, which is what closes gaps.
fn bisection(
    inst: &Instance,
    settings: &SolverSettings,
    res: &mut SolveResult,
    lb_out: &mut LowerBounds,
    heur: Option<&heuristic::HeuristicSolution>,
    time_s: f64,
    t0: Instant,
) -> Result<()> {
    let n = inst.n();
    let d_max = inst.fleet.route_bound_m;
    // trajectory times here are cumulative HiGHS seconds over the probes
    let t_off = t0.elapsed().as_secs_f64();
    let mst = lb_out.mst_m.max(lb_out.minsum_highs_bound.unwrap_or(0.0));
    let mut lo = lb_out.farthest_round_trip_m.max(lb_out.minsum_over_m.unwrap_or(0.0));
    let mut best: Option<(f64, Vec<Vec<usize>>)> = heur.map(|h| (h.objective, h.routes.clone()));
    let mut hi = best.as_ref().map_or(d_max, |b| b.0);
    let mut undecided = false;
    // probes bisect [lo, ceiling]; an undecided probe at v lowers the ceiling to v, so the next
    // probe is easier; a decided one resets it to the incumbent
    let mut ceiling = hi;
    let mut proven_optimal = false;
    let mut nodes = 0i64;
    let mut highs_s = 0.0;
    let mut infeasible_at_d = false;
    let gap_of = |hi: f64, lo: f64| (hi - lo) / hi.abs().max(1e-12);
    // Probes cannot resolve finer than HiGHS's tolerances (x within 1e-6 of integral, times flow
    // coefficients near R, lets a route come back ~1e-6 R over its bound), so the search resolves
    // L to `step` relative: a gap below 1e-5 means 1e-5 here.
    let step = settings.mip_rel_gap.max(1e-5);
    // closed: within that (with room for rounding in hi · (1 − step))
    let closed = |hi: f64, lo: f64| gap_of(hi, lo) <= step * (1.0 + 1e-6) + 1e-12;
    res.trajectory.push(TrajectoryPoint { t_s: 0.0, incumbent: best.as_ref().map(|b| b.0), bound: Some(lo) });
    loop {
        // the budget counts HiGHS's time only (not waiting for another solve's lock)
        let left = time_s - highs_s;
        if left < 0.5 || proven_optimal {
            break;
        }
        if best.is_some() && closed(hi, lo) {
            proven_optimal = true;
            break;
        }
        // the first probe without any solution is D itself; then bisect (nearer the lower bound after
        // an undecided probe, where infeasibility is easier to prove)
        // The first probe without any solution is D itself. Within 2 % of the incumbent, probe just
        // below it: "infeasible" then proves the incumbent within mip_rel_gap. Otherwise bisect
        // [lo, ceiling].
        let v = if best.is_none() && res.bisection.is_empty() {
            d_max
        } else if best.is_some() && gap_of(hi, lo) < 0.02 && !undecided {
            (hi * (1.0 - step)).max(lo)
        } else {
            lo + 0.5 * (ceiling - lo)
        };
        if v <= lo * (1.0 + 1e-9) && res.bisection.len() > 1 {
            break;
        }
        let probe_t = (left / 3.0).max(left.min(10.0));
        let o = milp::TwoIndexOpts {
            route_bound: v,
            min_routes: ((mst / v) * (1.0 - 1e-9)).ceil().max(if n == 0 { 0.0 } else { 1.0 }) as usize,
            l_lower: lo.min(v),
            allow_empty: settings.allow_empty_routes,
            cuts: Vec::new(),
            relax: false,
        };
        let (pb, built) = milp::build_two_index(inst, Objective::MinMax, &o);
        if res.model.cols == 0 {
            res.model = built.size;
        }
        let ro = milp::RunOpts {
            time_limit_s: probe_t,
            mip_rel_gap: settings.mip_rel_gap,
            threads: settings.threads,
            seed: settings.seed,
            presolve: settings.presolve_minmax.unwrap_or(settings.presolve),
            log_file: None,
        };
        let out = milp::run(pb, None, &ro)?;
        highs_s += out.seconds;
        nodes += out.nodes.unwrap_or(0);
        let mut probe = result::BisectionProbe {
            route_bound: v,
            status: out.status,
            highs_status: out.highs_status.clone(),
            objective: out.objective,
            bound: out.bound,
            seconds: out.seconds,
        };
        undecided = false;
        match out.status {
            SolveStatus::Infeasible => {
                if v >= d_max {
                    infeasible_at_d = true;
                }
                lo = lo.max(v);
            }
            _ => {
                if let Some(b) = out.bound {
                    lo = lo.max(b.min(v));
                }
                if let Some(cols) = &out.cols {
                    let routes = built.routes(cols);
                    let longest = routes.iter().map(|r| result::route_length(inst, r)).fold(0.0, f64::max);
                    probe.objective = Some(longest);
                    if best.as_ref().is_none_or(|b| longest < b.0) {
                        best = Some((longest, routes));
                        hi = longest;
                    }
                    if out.status == SolveStatus::Optimal {
                        // the restricted optimum is the global one: any better solution is within v
                        lo = lo.max(out.bound.unwrap_or(longest).min(longest));
                        proven_optimal = closed(hi, lo) || gap_of(hi, lo) <= 1e-9;
                    }
                } else {
                    undecided = true;
                }
            }
        }
        ceiling = if undecided { v } else { hi };
        res.bisection.push(probe);
        res.trajectory.push(TrajectoryPoint { t_s: highs_s, incumbent: best.as_ref().map(|b| b.0), bound: Some(lo) });
        if infeasible_at_d {
            break;
        }
    }
    res.highs_seconds = highs_s;
    res.nodes = Some(nodes);
    res.highs_status = res.bisection.last().map(|p| p.highs_status.clone());
    res.bound = Some(lo);
    res.status = match (&best, infeasible_at_d) {
        (None, true) => SolveStatus::Infeasible,
        (Some(_), _) if proven_optimal || closed(hi, lo) => SolveStatus::Optimal,
        (Some(_), _) => SolveStatus::TimeLimitWithIncumbent,
        (None, false) => SolveStatus::TimeLimitNoIncumbent,
    };
    if let Some((v, routes)) = best {
        res.objective_value = Some(v);
        res.gap = Some(gap_of(v, lo).max(0.0));
        res.routes = to_routes(inst, &routes, false);
        if res.first_feasible_s.is_none() {
            res.first_feasible_s = res.trajectory.iter().find(|p| p.incumbent.is_some()).map(|p| t_off + p.t_s);
        }
    }
    if res.status == SolveStatus::Infeasible {
        res.infeasibility = Some(format!(
            "HiGHS proved that no {} routes of at most D = {d_max} m cover all {n} waypoints",
            inst.fleet.uavs
        ));
    }
    Ok(())
}

/// The flow model for `objective`: the two-commodity one for min-sum with that formulation, the
/// two-index one otherwise (min-max always: the two-commodity model has no min-max form).
fn build_flow_model(
    inst: &Instance,
    objective: Objective,
    formulation: Formulation,
    o: &milp::TwoIndexOpts,
) -> (highs::RowProblem, milp::Built) {
    if formulation == Formulation::TwoCommodity && objective == Objective::MinSum {
        milp::build_two_commodity(inst, o)
    } else {
        milp::build_two_index(inst, objective, o)
    }
}

/// Routes from node lists; with `keep_empty` (the paper model: one route per UAV) empty routes
/// are listed too, otherwise they are dropped and UAVs numbered in order.
fn to_routes(inst: &Instance, lists: &[Vec<usize>], keep_empty: bool) -> Vec<Route> {
    let mut out = Vec::new();
    for (k, r) in lists.iter().enumerate() {
        if r.is_empty() && !keep_empty {
            continue;
        }
        let uav = if keep_empty { k + 1 } else { out.len() + 1 };
        out.push(Route::new(inst, uav, r.clone()));
    }
    out
}

fn finish(inst: &Instance, mut res: SolveResult, mut lb: LowerBounds, t0: Instant) -> SolveResult {
    let claimed = res.objective_value.unwrap_or(f64::NAN);
    res.check = checker::check(inst, &res.routes, res.objective, claimed);
    res.checked = res.check.passed;
    let own = match res.objective {
        Objective::MinSum => lb.mst_m,
        Objective::MinMax => lb.farthest_round_trip_m.max(lb.minsum_over_m.unwrap_or(0.0)),
    };
    lb.best = own.max(res.bound.unwrap_or(f64::NEG_INFINITY));
    if let Some(v) = res.objective_value
        && res.status.has_solution()
    {
        if res.status == SolveStatus::Optimal && res.bound.is_none() {
            lb.best = lb.best.max(v * (1.0 - res.settings.mip_rel_gap));
        }
        res.best_gap = Some(((v - lb.best) / v.abs().max(1e-12)).max(0.0));
    }
    res.lower_bounds = lb;
    res.seconds = t0.elapsed().as_secs_f64();
    res
}

/// One fleet size tried by [`fleet_size`].
#[derive(Debug, Clone, Serialize)]
pub struct FleetAttempt {
    pub uavs: usize,
    /// "feasible (heuristic)", "feasible (HiGHS …)", "infeasible (HiGHS)", "undecided (…)".
    pub outcome: String,
}

/// The fewest UAVs that can fly the instance.
#[derive(Debug, Clone, Serialize)]
pub struct FleetSizing {
    /// The fewest UAVs found feasible (`None`: no fleet size can do, or none found).
    pub uavs: Option<usize>,
    /// Whether one fewer is proven infeasible.
    pub proven: bool,
    /// Why one fewer UAV cannot do (the MST bound ⌈MST / D⌉, or HiGHS's infeasibility proof).
    pub why_not_fewer: String,
    /// The MST bound on the fleet: ⌈MST / D⌉.
    pub mst_bound_uavs: usize,
    pub mst_m: f64,
    /// A feasible solution (min-sum) with `uavs` UAVs.
    pub routes: Vec<Route>,
    pub attempts: Vec<FleetAttempt>,
}

/// Finds the fewest UAVs for which `inst` is feasible: starts from the MST bound ⌈MST / D⌉ (which
/// shows that one fewer cannot do), tries the heuristic and then the two-index model in HiGHS
/// (with `settings`' time limit) for each size upwards. A HiGHS infeasibility proof for k UAVs is
/// the bound for k + 1. The instance's own `fleet.uavs` is ignored.
pub fn fleet_size(inst: &Instance, settings: &SolverSettings) -> Result<FleetSizing> {
    settings.validate()?;
    inst.validate()?;
    let n = inst.n();
    let d_max = inst.fleet.route_bound_m;
    let mst = bounds::mst_length(inst);
    let k0 = bounds::min_uavs_mst(inst);
    let mut fs = FleetSizing {
        uavs: None,
        proven: false,
        why_not_fewer: String::new(),
        mst_bound_uavs: k0,
        mst_m: mst,
        routes: Vec::new(),
        attempts: Vec::new(),
    };
    let (far, frt) = bounds::farthest_round_trip(inst);
    if frt > d_max * (1.0 + 1e-9) {
        fs.why_not_fewer = format!(
            "no fleet size can do: waypoint {} (node {far}) needs a round trip of {frt:.1} m, over D = {d_max} m",
            inst.waypoint_ids[far - 1]
        );
        return Ok(fs);
    }
    if n == 0 {
        fs.uavs = Some(0);
        fs.proven = true;
        fs.why_not_fewer = "no waypoints".into();
        return Ok(fs);
    }
    fs.why_not_fewer = if k0 > 1 {
        format!(
            "{} UAV(s) fly at most {} × {d_max} m = {:.1} m, less than the minimum spanning tree over depot and \
             waypoints, {mst:.1} m, which any covering routes exceed",
            k0 - 1,
            k0 - 1,
            (k0 - 1) as f64 * d_max
        )
    } else {
        "one UAV is the fewest possible".into()
    };
    let mut proven = true;
    for k in k0..=n {
        let mut ik = inst.clone();
        ik.fleet.uavs = k;
        let s = SolverSettings { allow_empty_routes: true, ..settings.clone() };
        if let Some(h) = heuristic::run(&ik, &heuristic_params(Objective::MinSum, &s)) {
            fs.attempts.push(FleetAttempt { uavs: k, outcome: "feasible (heuristic)".into() });
            fs.uavs = Some(k);
            fs.proven = proven;
            fs.routes = to_routes(&ik, &h.routes, false);
            return Ok(fs);
        }
        let s = SolverSettings {
            formulation: Formulation::TwoIndex,
            warm_start: WarmStart::None,
            allow_empty_routes: true,
            precheck: false,
            ..settings.clone()
        };
        let r = solve(&ik, Objective::MinSum, &s)?;
        if r.status.has_solution() {
            fs.attempts.push(FleetAttempt { uavs: k, outcome: format!("feasible (HiGHS, {})", r.status) });
            fs.uavs = Some(k);
            fs.proven = proven;
            fs.routes = r.routes;
            return Ok(fs);
        }
        if r.status == SolveStatus::Infeasible {
            fs.attempts.push(FleetAttempt { uavs: k, outcome: "infeasible (HiGHS)".into() });
            fs.why_not_fewer = format!("HiGHS proved {k} UAV(s) infeasible (two-index model, {d_max} m per route)");
        } else {
            fs.attempts.push(FleetAttempt { uavs: k, outcome: format!("undecided ({})", r.status) });
            fs.why_not_fewer = format!("{k} UAV(s) undecided within the time limit ({})", r.status);
            proven = false;
        }
    }
    Ok(fs)
}
