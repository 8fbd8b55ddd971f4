//! [`solve()`], the one entry point of the routing, as stages: precheck, heuristic, the min-sum bound
//! for min-max, the model of the chosen formulation (or the bisection on the route bound), HiGHS, and
//! the independent check of the routes read back.

use std::time::Instant;

use super::heuristic::{self, HeuristicSolution};
use super::result::{self, BisectionProbe, LowerBounds, ModelSize, Route, SolveResult, SolveStatus, TrajectoryPoint};
use super::settings::{Formulation, Objective, SolverSettings, WarmStart};
use super::{CheckReport, Instance, bounds, checker, milp, tol};
use crate::Result;

pub(super) fn heuristic_params(objective: Objective, s: &SolverSettings) -> heuristic::HeuristicParams {
    heuristic::HeuristicParams {
        objective,
        allow_empty_routes: s.allow_empty_routes,
        iterations: s.heuristic_iterations,
        time_limit_s: s.heuristic_time_limit_s,
        seed: s.seed,
    }
}

/// HiGHS options from `settings` with this time limit.
fn run_opts(settings: &SolverSettings, time_limit_s: f64) -> milp::RunOpts<'_> {
    milp::RunOpts {
        time_limit_s,
        mip_rel_gap: settings.mip_rel_gap,
        threads: settings.threads,
        seed: settings.seed,
        presolve: settings.presolve,
        log_file: settings.log_file.as_deref(),
    }
}

/// The fewest routes of at most `route_bound` whose total is at least `total_lb` (at least one when
/// there are waypoints), with room for rounding.
fn min_routes(total_lb: f64, route_bound: f64, n: usize) -> usize {
    ((total_lb / route_bound) * (1.0 - tol::CEIL_REL)).ceil().max(if n == 0 { 0.0 } else { 1.0 }) as usize
}

/// Solves `inst` for `objective` as `settings` say, and checks the routes independently.
///
/// Errors only for invalid settings or instance, or when HiGHS cannot be run at all; every way a
/// solve can end (infeasible, time limit with or without a solution, …) is a [`SolveStatus`].
pub fn solve(inst: &Instance, objective: Objective, settings: &SolverSettings) -> Result<SolveResult> {
    check_inputs(inst, settings)?;
    let t0 = Instant::now();
    let mut lb = initial_bounds(inst, objective);
    let mut res = empty_result(inst, objective, settings, lb);
    let why = bounds::explain_infeasibility_with(inst, settings.allow_empty_routes);
    if settings.precheck
        && let Some(why) = why
    {
        res.status = SolveStatus::InfeasiblePrecheck;
        res.infeasibility = Some(why);
        return Ok(finish(inst, res, lb, t0));
    }
    let heur = run_heuristic(inst, objective, settings, &mut res, t0);
    if settings.formulation == Formulation::Heuristic {
        heuristic_only(inst, &mut res, heur);
        return Ok(finish(inst, res, lb, t0));
    }
    let mut main_time = settings.time_limit_s;
    // min-max: a min-sum bound / m as a lower bound on the longest route
    if objective == Objective::MinMax
        && matches!(settings.formulation, Formulation::TwoIndex | Formulation::TwoCommodity | Formulation::Bisection)
        && settings.minsum_bound_share > 0.0
    {
        main_time = minsum_bound(inst, settings, &mut res, &mut lb, heur.as_ref())?;
    }
    if settings.formulation == Formulation::Bisection && objective == Objective::MinMax {
        bisection(inst, settings, &mut res, &lb, heur.as_ref(), main_time, t0)?;
        return Ok(finish(inst, res, lb, t0));
    }
    let (pb, built) = main_model(inst, objective, settings, &mut res, &lb, heur.as_ref(), &mut main_time)?;
    res.model = built.size;
    run_main(inst, objective, settings, &mut res, (pb, built), heur.as_ref(), main_time, t0)?;
    if res.status == SolveStatus::Infeasible {
        let (m, n, d_max) = (inst.fleet.uavs, inst.n(), inst.fleet.route_bound_m);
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

/// Valid settings and instance, and a symmetric matrix for the two-commodity formulation.
fn check_inputs(inst: &Instance, settings: &SolverSettings) -> Result<()> {
    settings.validate()?;
    inst.validate()?;
    if settings.formulation == Formulation::TwoCommodity && !inst.is_symmetric() {
        return Err(crate::Error::input(
            format!("instance {}", inst.name),
            "formulation two-commodity needs a symmetric distance matrix (d_ij = d_ji); use two-index",
        ));
    }
    Ok(())
}

/// The combinatorial lower bounds: MST, farthest round trip, and for min-max MST / m.
fn initial_bounds(inst: &Instance, objective: Objective) -> LowerBounds {
    let mst = bounds::mst_length(inst);
    let (_, frt) = bounds::farthest_round_trip(inst);
    LowerBounds {
        mst_m: mst,
        farthest_round_trip_m: frt,
        minsum_over_m: (objective == Objective::MinMax).then(|| mst / inst.fleet.uavs as f64),
        minsum_highs_bound: None,
        best: 0.0,
    }
}

/// A result with nothing solved yet (status `SolverError` until a stage sets it).
fn empty_result(inst: &Instance, objective: Objective, settings: &SolverSettings, lb: LowerBounds) -> SolveResult {
    SolveResult {
        instance: inst.name.clone(),
        waypoints: inst.n(),
        uavs: inst.fleet.uavs,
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
    }
}

/// The heuristic, as a start or alone (when the settings ask for it); its time and objective go into
/// `res`.
fn run_heuristic(
    inst: &Instance,
    objective: Objective,
    settings: &SolverSettings,
    res: &mut SolveResult,
    t0: Instant,
) -> Option<HeuristicSolution> {
    if settings.warm_start == WarmStart::Heuristic || settings.formulation == Formulation::Heuristic {
        let h = heuristic::run(inst, &heuristic_params(objective, settings));
        res.heuristic_seconds = t0.elapsed().as_secs_f64();
        if let Some(h) = &h {
            res.heuristic_objective = Some(h.objective);
            res.first_feasible_s = Some(res.heuristic_seconds);
        }
        h
    } else {
        None
    }
}

/// The heuristic's solution as the result (formulation `heuristic`).
fn heuristic_only(inst: &Instance, res: &mut SolveResult, heur: Option<HeuristicSolution>) {
    match heur {
        Some(h) => {
            res.status = SolveStatus::HeuristicOnly;
            res.objective_value = Some(h.objective);
            res.routes = to_routes(inst, &h.routes, false);
        }
        None => res.status = SolveStatus::HeuristicNoSolution,
    }
}

/// Min-max: a min-sum solve in HiGHS whose bound / m bounds the longest route from below (into
/// `lb`). The min-sum solve gets at most `minsum_bound_share` of the time limit; returns the time
/// left for the min-max solve, including what the min-sum solve did not use.
fn minsum_bound(
    inst: &Instance,
    settings: &SolverSettings,
    res: &mut SolveResult,
    lb: &mut LowerBounds,
    heur: Option<&HeuristicSolution>,
) -> Result<f64> {
    let share = settings.time_limit_s * settings.minsum_bound_share;
    let mut o = milp::TwoIndexOpts {
        route_bound: inst.fleet.route_bound_m,
        min_routes: bounds::min_uavs_mst(inst),
        l_lower: 0.0,
        allow_empty: settings.allow_empty_routes,
        cuts: Vec::new(),
        relax: false,
    };
    let t_cuts = Instant::now();
    if settings.sec_rounds > 0 {
        let cap = 0.2 * share;
        let (cuts, _) =
            milp::sec_cuts(inst, Objective::MinSum, &o, settings.sec_rounds, cap, &run_opts(settings, cap))?;
        o.cuts = cuts;
    }
    let cut_s = t_cuts.elapsed().as_secs_f64();
    let (pb, built) = build_flow_model(inst, Objective::MinSum, settings.formulation, &o);
    let start = if settings.warm_start == WarmStart::Heuristic {
        let t = Instant::now();
        let hs = heuristic::run(inst, &heuristic_params(Objective::MinSum, settings));
        res.heuristic_seconds += t.elapsed().as_secs_f64();
        hs.or(heur.cloned()).and_then(|h| built.start(inst, &h.routes))
    } else {
        None
    };
    let mut ro = run_opts(settings, (share - cut_s).max(1.0));
    let log2 = settings.log_file.as_ref().map(|p| p.with_extension("minsum-bound.log"));
    ro.log_file = log2.as_deref();
    let out = milp::run(pb, start.as_deref(), &ro)?;
    let main_time = (settings.time_limit_s - out.seconds - cut_s).max(1.0);
    let b = out.bound.or(match out.status {
        SolveStatus::Optimal => out.objective.map(|v| v * (1.0 - settings.mip_rel_gap)),
        _ => None,
    });
    if let Some(b) = b {
        lb.minsum_highs_bound = Some(b);
        lb.minsum_over_m = Some(b.max(lb.mst_m) / inst.fleet.uavs as f64);
    }
    res.minsum_bound_seconds = Some(out.seconds);
    Ok(main_time)
}

/// The model of the chosen formulation for the main solve; for the flow models with subtour cuts
/// when the settings ask for them (their time comes off `main_time`).
fn main_model(
    inst: &Instance,
    objective: Objective,
    settings: &SolverSettings,
    res: &mut SolveResult,
    lb: &LowerBounds,
    heur: Option<&HeuristicSolution>,
    main_time: &mut f64,
) -> Result<(highs::RowProblem, milp::Built)> {
    Ok(match settings.formulation {
        Formulation::Paper | Formulation::PaperSym => milp::build_paper(
            inst,
            objective,
            settings.allow_empty_routes,
            settings.formulation == Formulation::PaperSym,
        ),
        Formulation::TwoIndex | Formulation::TwoCommodity | Formulation::Heuristic | Formulation::Bisection => {
            let d_max = inst.fleet.route_bound_m;
            let route_bound = match (objective, heur) {
                (Objective::MinMax, Some(h)) => d_max.min(h.objective * (1.0 + 1e-7)),
                _ => d_max,
            };
            let total_lb = lb.mst_m.max(lb.minsum_highs_bound.unwrap_or(0.0));
            let mut o = milp::TwoIndexOpts {
                route_bound,
                min_routes: min_routes(total_lb, route_bound, inst.n()),
                l_lower: lb.farthest_round_trip_m.max(lb.minsum_over_m.unwrap_or(0.0)),
                allow_empty: settings.allow_empty_routes,
                cuts: Vec::new(),
                relax: false,
            };
            if settings.sec_rounds > 0 {
                let t = Instant::now();
                let cap = 0.2 * *main_time;
                let (cuts, lp) =
                    milp::sec_cuts(inst, objective, &o, settings.sec_rounds, cap, &run_opts(settings, cap))?;
                res.sec_cuts = cuts.len();
                res.sec_lp_bound = lp;
                o.cuts = cuts;
                let used = t.elapsed().as_secs_f64();
                res.sec_seconds = used;
                *main_time = (*main_time - used).max(1.0);
            }
            build_flow_model(inst, objective, settings.formulation, &o)
        }
    })
}

/// HiGHS on the main `model`, started from the heuristic's routes when there are any; its outcome
/// and the routes read back go into `res`.
#[allow(clippy::too_many_arguments)]
fn run_main(
    inst: &Instance,
    objective: Objective,
    settings: &SolverSettings,
    res: &mut SolveResult,
    model: (highs::RowProblem, milp::Built),
    heur: Option<&HeuristicSolution>,
    main_time: f64,
    t0: Instant,
) -> Result<()> {
    let (pb, built) = model;
    let start = heur.and_then(|h| {
        let mut routes = h.routes.clone();
        if settings.formulation == Formulation::PaperSym {
            routes.sort_by(|a, b| {
                result::route_length(inst, b).total_cmp(&result::route_length(inst, a)).then(b.len().cmp(&a.len()))
            });
        }
        built.start(inst, &routes)
    });
    let t_highs = t0.elapsed().as_secs_f64();
    let mut main_opts = run_opts(settings, main_time);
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
    Ok(())
}

/// Relative gap `(hi − lo) / |hi|`.
fn gap_of(hi: f64, lo: f64) -> f64 {
    (hi - lo) / hi.abs().max(tol::GAP_DENOM_MIN)
}

/// Where the bisection on the route bound L stands.
struct Bisection {
    /// The min-sum lower bound that sets each probe's fewest routes.
    mst: f64,
    /// Lower bound on L*.
    lo: f64,
    /// The incumbent: its longest route and the routes.
    best: Option<(f64, Vec<Vec<usize>>)>,
    /// Upper bound on L*: the incumbent's longest route, or D.
    hi: f64,
    /// Probes bisect [lo, ceiling]; an undecided probe at v lowers the ceiling to v, so the next
    /// probe is easier; a decided one resets it to the incumbent.
    ceiling: f64,
    undecided: bool,
    proven_optimal: bool,
    infeasible_at_d: bool,
    nodes: i64,
    /// HiGHS seconds over the probes.
    highs_s: f64,
    /// Probes cannot resolve finer than HiGHS's tolerances (x within 1e-6 of integral, times flow
    /// coefficients near R, lets a route come back ~1e-6 R over its bound), so the search resolves
    /// L to `step` relative: a gap below 1e-5 means 1e-5 here.
    step: f64,
}

impl Bisection {
    fn new(lb: &LowerBounds, heur: Option<&HeuristicSolution>, d_max: f64, mip_rel_gap: f64) -> Self {
        let best: Option<(f64, Vec<Vec<usize>>)> = heur.map(|h| (h.objective, h.routes.clone()));
        let hi = best.as_ref().map_or(d_max, |b| b.0);
        Bisection {
            mst: lb.mst_m.max(lb.minsum_highs_bound.unwrap_or(0.0)),
            lo: lb.farthest_round_trip_m.max(lb.minsum_over_m.unwrap_or(0.0)),
            best,
            hi,
            ceiling: hi,
            undecided: false,
            proven_optimal: false,
            infeasible_at_d: false,
            nodes: 0,
            highs_s: 0.0,
            step: mip_rel_gap.max(1e-5),
        }
    }

    /// Closed: the gap within `step` (with room for rounding in hi · (1 − step)).
    fn closed(&self) -> bool {
        gap_of(self.hi, self.lo) <= self.step * (1.0 + 1e-6) + 1e-12
    }

    fn point(&self, t_s: f64) -> TrajectoryPoint {
        TrajectoryPoint { t_s, incumbent: self.best.as_ref().map(|b| b.0), bound: Some(self.lo) }
    }

    /// The next route bound to probe. The first probe without any solution is D itself. Within 2 % of
    /// the incumbent, probe just below it: "infeasible" then proves the incumbent within mip_rel_gap.
    /// Otherwise bisect [lo, ceiling] (nearer the lower bound after an undecided probe, where
    /// infeasibility is easier to prove).
    fn next_bound(&self, d_max: f64, first: bool) -> f64 {
        if self.best.is_none() && first {
            d_max
        } else if self.best.is_some() && gap_of(self.hi, self.lo) < 0.02 && !self.undecided {
            (self.hi * (1.0 - self.step)).max(self.lo)
        } else {
            self.lo + 0.5 * (self.ceiling - self.lo)
        }
    }

    /// One probe: HiGHS on the min-max two-index model restricted to routes ≤ `v`, with a share of
    /// the time `left`; the bounds and the incumbent are updated from its outcome.
    fn probe(
        &mut self,
        inst: &Instance,
        settings: &SolverSettings,
        res: &mut SolveResult,
        v: f64,
        left: f64,
    ) -> Result<BisectionProbe> {
        let d_max = inst.fleet.route_bound_m;
        let probe_t = (left / 3.0).max(left.min(10.0));
        let o = milp::TwoIndexOpts {
            route_bound: v,
            min_routes: min_routes(self.mst, v, inst.n()),
            l_lower: self.lo.min(v),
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
        self.highs_s += out.seconds;
        self.nodes += out.nodes.unwrap_or(0);
        let mut probe = BisectionProbe {
            route_bound: v,
            status: out.status,
            highs_status: out.highs_status.clone(),
            objective: out.objective,
            bound: out.bound,
            seconds: out.seconds,
        };
        self.undecided = false;
        match out.status {
            SolveStatus::Infeasible => {
                if v >= d_max {
                    self.infeasible_at_d = true;
                }
                self.lo = self.lo.max(v);
            }
            _ => {
                if let Some(b) = out.bound {
                    self.lo = self.lo.max(b.min(v));
                }
                if let Some(cols) = &out.cols {
                    let routes = built.routes(cols);
                    let longest = routes.iter().map(|r| result::route_length(inst, r)).fold(0.0, f64::max);
                    probe.objective = Some(longest);
                    if self.best.as_ref().is_none_or(|b| longest < b.0) {
                        self.best = Some((longest, routes));
                        self.hi = longest;
                    }
                    if out.status == SolveStatus::Optimal {
                        // the restricted optimum is the global one: any better solution is within v
                        self.lo = self.lo.max(out.bound.unwrap_or(longest).min(longest));
                        self.proven_optimal = self.closed() || gap_of(self.hi, self.lo) <= 1e-9;
                    }
                } else {
                    self.undecided = true;
                }
            }
        }
        self.ceiling = if self.undecided { v } else { self.hi };
        Ok(probe)
    }

    /// The search's outcome into `res` (trajectory times are offset by `t_off` for the first
    /// feasible time).
    fn finish(self, inst: &Instance, res: &mut SolveResult, t_off: f64) {
        res.highs_seconds = self.highs_s;
        res.nodes = Some(self.nodes);
        res.highs_status = res.bisection.last().map(|p| p.highs_status.clone());
        res.bound = Some(self.lo);
        let closed = self.closed();
        res.status = match (&self.best, self.infeasible_at_d) {
            (None, true) => SolveStatus::Infeasible,
            (Some(_), _) if self.proven_optimal || closed => SolveStatus::Optimal,
            (Some(_), _) => SolveStatus::TimeLimitWithIncumbent,
            (None, false) => SolveStatus::TimeLimitNoIncumbent,
        };
        if let Some((v, routes)) = self.best {
            res.objective_value = Some(v);
            res.gap = Some(gap_of(v, self.lo).max(0.0));
            res.routes = to_routes(inst, &routes, false);
            if res.first_feasible_s.is_none() {
                res.first_feasible_s = res.trajectory.iter().find(|p| p.incumbent.is_some()).map(|p| t_off + p.t_s);
            }
        }
        if res.status == SolveStatus::Infeasible {
            res.infeasibility = Some(format!(
                "HiGHS proved that no {} routes of at most D = {} m cover all {} waypoints",
                inst.fleet.uavs,
                inst.fleet.route_bound_m,
                inst.n()
            ));
        }
    }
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
    lb: &LowerBounds,
    heur: Option<&HeuristicSolution>,
    time_s: f64,
    t0: Instant,
) -> Result<()> {
    let d_max = inst.fleet.route_bound_m;
    // trajectory times here are cumulative HiGHS seconds over the probes
    let t_off = t0.elapsed().as_secs_f64();
    let mut b = Bisection::new(lb, heur, d_max, settings.mip_rel_gap);
    res.trajectory.push(b.point(0.0));
    loop {
        // the budget counts HiGHS's time only (not waiting for another solve's lock)
        let left = time_s - b.highs_s;
        if left < 0.5 || b.proven_optimal {
            break;
        }
        if b.best.is_some() && b.closed() {
            b.proven_optimal = true;
            break;
        }
        let v = b.next_bound(d_max, res.bisection.is_empty());
        if v <= b.lo * (1.0 + 1e-9) && res.bisection.len() > 1 {
            break;
        }
        let probe = b.probe(inst, settings, res, v, left)?;
        res.bisection.push(probe);
        res.trajectory.push(b.point(b.highs_s));
        if b.infeasible_at_d {
            break;
        }
    }
    b.finish(inst, res, t_off);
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
pub(super) fn to_routes(inst: &Instance, lists: &[Vec<usize>], keep_empty: bool) -> Vec<Route> {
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

/// The independent check of the routes, the best lower bound and the gap to it, and the total time.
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
        res.best_gap = Some(((v - lb.best) / v.abs().max(tol::GAP_DENOM_MIN)).max(0.0));
    }
    res.lower_bounds = lb;
    res.seconds = t0.elapsed().as_secs_f64();
    res
}
