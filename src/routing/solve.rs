//! [`solve()`], the one entry point of the routing, as stages: precheck, heuristic, the min-sum bound
//! for min-max, the model of the chosen formulation (or the bisection on the route bound), HiGHS, and
//! the independent check of the routes read back.

use std::time::Instant;

use super::heuristic::{self, HeuristicSolution};
use super::result::{self, BisectionProbe, LowerBounds, ModelSize, Route, SolveResult, SolveStatus, TrajectoryPoint};
use super::settings::{Formulation, Objective, ProbeModel, SolverSettings, WarmStart};
use super::{CheckReport, Instance, bounds, checker, colgen, milp, scale_bound, tol};
use crate::Result;

pub(super) fn heuristic_params(objective: Objective, s: &SolverSettings) -> heuristic::HeuristicParams {
    heuristic::HeuristicParams {
        objective,
        allow_empty_routes: s.allow_empty_routes,
        iterations: s.heuristic_iterations,
        time_limit_s: s.heuristic_time_limit_s,
        work_limit: None,
        seed: s.seed,
        stop_when_feasible: false,
    }
}

/// Share of the time left that a heuristic run used as a start may take (its budgets are its
/// iterations and its work, [`work_budget`]; this and `heuristic_time_limit_s` are safety nets).
const HEURISTIC_SHARE: f64 = 0.25;
/// The heuristic's share above `sparse_above` waypoints, where HiGHS's restricted models rarely
/// improve on the heuristic's routes in the time left (measured at n = 729 and 1,024: the solve
/// was +2–3.6 % over the heuristic run alone for the same time, benches/README.md). Min-sum takes
/// 0.8 (n = 1,024 at 60 s: 161,916.5 against 163,331.0 at 0.6; n = 729: 114,880.5 against
/// 115,332.1); min-max keeps 0.6, where the bisection's probes still improved the routes (0.8 gave
/// 10,553.0 against 10,519.2 at n = 729, one run each).
const HEURISTIC_SHARE_LARGE: [f64; 2] = [0.8, 0.6];

/// The work budget of a heuristic run that may take `share` of the solve's time: from the nominal
/// share of `time_limit_s` (not of the time left, which varies by milliseconds from run to run), so
/// that it is the same number on every run and machine.
pub(super) fn work_budget(settings: &SolverSettings, share: f64) -> Option<u64> {
    let secs = settings.heuristic_time_limit_s.min(share * settings.time_limit_s);
    let w = settings.heuristic_work_per_s * secs;
    (settings.heuristic_work_per_s > 0.0 && w.is_finite()).then(|| w.max(1.0) as u64)
}

/// The heuristic's share of the time left, for a start.
fn heuristic_share(inst: &Instance, objective: Objective, settings: &SolverSettings) -> f64 {
    if inst.n() <= settings.sparse_above {
        HEURISTIC_SHARE
    } else if objective == Objective::MinSum {
        HEURISTIC_SHARE_LARGE[0]
    } else {
        HEURISTIC_SHARE_LARGE[1]
    }
}
/// The least time left for the bisection's HiGHS probes after the column-generation bound.
const MIN_PROBES_S: f64 = 30.0;
/// The share of the time left that the restricted min-sum model's edge pricing may take, and its
/// most LP solves.
const EDGE_PRICING_SHARE: f64 = 0.6;
const EDGE_PRICING_ROUNDS: usize = 6;
/// Seconds kept back from HiGHS's time limit for reading its solution and checking the routes.
const FINISH_MARGIN_S: f64 = 0.25;

/// The wall clock of one solve: `time_limit_s` is the whole solve (heuristics, bound solves, cuts,
/// HiGHS), so every stage takes its time from what is left.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Clock {
    t0: Instant,
    limit_s: f64,
}

impl Clock {
    pub(crate) fn new(limit_s: f64) -> Self {
        Clock { t0: Instant::now(), limit_s }
    }
    /// A clock that started at `t0`.
    pub(crate) fn since(t0: Instant, limit_s: f64) -> Self {
        Clock { t0, limit_s }
    }
    pub(crate) fn elapsed(&self) -> f64 {
        self.t0.elapsed().as_secs_f64()
    }
    /// Seconds left (0 when past the limit; infinite with an infinite limit).
    pub(crate) fn left(&self) -> f64 {
        (self.limit_s - self.elapsed()).max(0.0)
    }
    /// The time limit for one HiGHS run that may use at most `want` seconds: what is left less
    /// the margin for finishing, never negative.
    pub(crate) fn highs_limit(&self, want: f64) -> f64 {
        want.min(self.left() - FINISH_MARGIN_S).max(0.0)
    }
    /// The heuristic's wall-clock safety net: `heuristic_time_limit_s`, and at most `share` of what
    /// is left.
    pub(crate) fn heuristic_cap(&self, settings: &SolverSettings, share: f64) -> f64 {
        settings.heuristic_time_limit_s.min(share * self.left())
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

/// Nonzeros of the paper's model HiGHS sets up (presolve to the first node) per second on the
/// reference 2-core machine: 3.6 M took 14.9 s (n = 300, m = 4). A paper model whose setup the
/// time left cannot cover is not started (see [`solve`]).
pub const PAPER_SETUP_NNZ_PER_S: f64 = 2.5e5;

/// Solves `inst` for `objective` as `settings` say, and checks the routes independently.
///
/// Errors only for invalid settings or instance, or when HiGHS cannot be run at all; every way a
/// solve can end (infeasible, time limit with or without a solution, …) is a [`SolveStatus`].
pub fn solve(inst: &Instance, objective: Objective, settings: &SolverSettings) -> Result<SolveResult> {
    check_inputs(inst, settings)?;
    // More UAVs than waypoints, with empty routes allowed: the others stay home in every solution,
    // so the instance with one UAV per waypoint is the same problem (and 10⁶ UAVs no longer cost
    // the heuristic O(m²) per start outside its clock). The result keeps the fleet as given.
    if settings.allow_empty_routes && inst.n() > 0 && inst.fleet.uavs > inst.n() {
        let mut fewer = inst.clone();
        fewer.fleet.uavs = inst.n();
        let mut r = solve(&fewer, objective, settings)?;
        r.uavs = inst.fleet.uavs;
        return Ok(r);
    }
    let t0 = Instant::now();
    let clock = Clock::since(t0, settings.time_limit_s);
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
    if inst.n() == 0 {
        // nothing to visit: the empty route set is optimal (HiGHS is not run on an empty model)
        res.status = SolveStatus::Optimal;
        res.objective_value = Some(0.0);
        res.bound = Some(0.0);
        res.gap = Some(0.0);
        return Ok(finish(inst, res, lb, t0));
    }
    let heur = run_heuristic(inst, objective, settings, &mut res, &clock);
    lagrangian_stage(inst, settings, heur.as_ref(), &mut lb, &clock);
    radial_stage(inst, objective, settings, &mut res, heur.as_ref(), &mut lb, &clock);
    let mut heur = heur;
    if objective == Objective::MinMax && settings.formulation != Formulation::Heuristic {
        if let Some(better) = colgen_stage(inst, settings, &mut res, heur.as_ref(), &mut lb, &clock) {
            heur = Some(better);
        }
    }
    let edges = restricted_edges(inst, settings, heur.as_ref());
    res.restricted_edges = edges.as_ref().map(|e| e.count());
    if settings.formulation == Formulation::Heuristic {
        heuristic_only(inst, &mut res, heur);
        return Ok(finish(inst, res, lb, t0));
    }
    // min-max: a min-sum bound / m as a lower bound on the longest route
    if objective == Objective::MinMax
        && matches!(settings.formulation, Formulation::TwoIndex | Formulation::TwoCommodity | Formulation::Bisection)
        && settings.minsum_bound_share > 0.0
        && edges.is_none()
        // min-sum probes bound the same way, each with its route cap: the solve would repeat them
        && !(settings.formulation == Formulation::Bisection && settings.bisection_probe == ProbeModel::MinSum)
    {
        minsum_bound(inst, settings, &mut res, &mut lb, heur.as_ref(), &clock)?;
    }
    if settings.formulation == Formulation::Bisection && objective == Objective::MinMax {
        bisection(inst, settings, &mut res, &lb, heur.as_ref(), edges, &clock)?;
        return Ok(finish(inst, res, lb, t0));
    }
    // The paper model's size is known before it is built (about 10·m·n·(n + 1) nonzeros: 3.6 M at
    // n = 300, m = 4; 225 M at n = 1,500, m = 10, whose build alone took 35 s and 9.7 GB): half of
    // that already past the setup the time left covers, it is not built at all
    let (n, m) = (inst.n() as f64, inst.fleet.uavs as f64);
    let paper_nnz_low = 5.0 * m * n * (n + 1.0);
    if matches!(settings.formulation, Formulation::Paper | Formulation::PaperSym)
        && heur.is_some()
        && paper_nnz_low > PAPER_SETUP_NNZ_PER_S * clock.left()
    {
        let left = clock.left();
        heuristic_only(inst, &mut res, heur);
        res.status = SolveStatus::TimeLimitWithIncumbent;
        res.highs_status = Some(format!(
            "not built: the paper model would have at least {paper_nnz_low:.0} nonzeros, about {:.0} s of HiGHS setup \
             (at {PAPER_SETUP_NNZ_PER_S:e} a second), {left:.1} s were left; the two-index and two-commodity models use \
             sparse edges",
            paper_nnz_low / PAPER_SETUP_NNZ_PER_S
        ));
        return Ok(finish(inst, res, lb, t0));
    }
    let (pb, built) = main_model(inst, objective, settings, &mut res, &lb, heur.as_ref(), edges, &clock)?;
    res.model = built.size;
    // The paper's three-index model ignores the sparse edge sets: at n = 300 it has 722,000
    // columns, whose HiGHS presolve (15 s here) does not look at its clock, so a 15 s solve took
    // 24–43 s. Such a model is not started when the time left cannot cover its setup at
    // PAPER_SETUP_NNZ_PER_S; the heuristic's routes are returned, at the time limit.
    let left = clock.left();
    if matches!(settings.formulation, Formulation::Paper | Formulation::PaperSym)
        && heur.is_some()
        && built.size.nonzeros as f64 > PAPER_SETUP_NNZ_PER_S * left
    {
        heuristic_only(inst, &mut res, heur);
        res.status = SolveStatus::TimeLimitWithIncumbent;
        res.highs_status = Some(format!(
            "not started: the paper model's {} nonzeros need about {:.0} s of HiGHS setup (at {PAPER_SETUP_NNZ_PER_S:e} \
             a second), {left:.1} s were left; the two-index and two-commodity models use sparse edges",
            built.size.nonzeros,
            built.size.nonzeros as f64 / PAPER_SETUP_NNZ_PER_S
        ));
        return Ok(finish(inst, res, lb, t0));
    }
    run_main(inst, objective, settings, &mut res, (pb, built), heur.as_ref(), &clock)?;
    if res.restricted_edges.is_some() {
        // the restricted model's proofs are not proofs for the instance, unless the edge pricing's
        // certificate makes them so: every route set using an edge left out costs at least
        // `outside_bound`, every other one is the restricted model's
        lb.edge_lp_m = res.edge_pricing.as_ref().map(|p| p.lp_bound);
        let certified = res
            .edge_pricing
            .as_ref()
            .and_then(|p| res.bound.filter(|b| b.is_finite()).map(|b| b.min(p.outside_bound).max(p.lp_bound)));
        res.bound = certified;
        res.bound_source = certified.map(|_| "restricted_highs+edge_pricing".into());
        res.gap = None;
        res.status = match res.status {
            SolveStatus::Optimal => SolveStatus::RestrictedOptimal,
            SolveStatus::Infeasible => SolveStatus::RestrictedInfeasible,
            s => s,
        };
    }
    if res.status == SolveStatus::Infeasible {
        let (m, n, d_max) = (inst.fleet.uavs, inst.n(), inst.fleet.route_bound_m);
        res.infeasibility = Some(match why {
            Some(w) => w,
            None => format!(
                "HiGHS proved the {} model infeasible: no {m} routes from the depot, each at most D = {d_max:.1} m, \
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
        lagrangian_m: None,
        colgen_m: None,
        radial_total_m: None,
        radial_longest_m: None,
        edge_lp_m: None,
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
        solver_objective: None,
        bound: None,
        bound_source: None,
        gap: None,
        highs_bound: None,
        highs_gap: None,
        lower_bounds: lb,
        best_gap: None,
        nodes: None,
        seconds: 0.0,
        heuristic_seconds: 0.0,
        highs_seconds: 0.0,
        first_feasible_s: None,
        heuristic_objective: None,
        restricted_edges: None,
        heuristic_iterations: None,
        heuristic_work: None,
        heuristic_stopped_by_work: false,
        heuristic_stopped_by_clock: false,
        minsum_bound_seconds: None,
        sec_cuts: 0,
        sec_lp_bound: None,
        sec_seconds: 0.0,
        bisection: Vec::new(),
        colgen: Vec::new(),
        colgen_seconds: None,
        colgen_incumbent: None,
        radial_seconds: None,
        edge_pricing: None,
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
    clock: &Clock,
) -> Option<HeuristicSolution> {
    if settings.warm_start == WarmStart::Heuristic || settings.formulation == Formulation::Heuristic {
        let alone = settings.formulation == Formulation::Heuristic;
        let mut p = heuristic_params(objective, settings);
        let share = if alone { 1.0 } else { heuristic_share(inst, objective, settings) };
        p.time_limit_s = clock.heuristic_cap(settings, share);
        p.work_limit = work_budget(settings, share);
        let mut h = heuristic::run(inst, &p);
        if h.is_none() && objective == Objective::MinSum && inst.n() > 0 {
            // the min-max search balances the routes, which finds routes within D where the
            // min-sum search does not (seen at 729 waypoints with 12 UAVs, D binding); its first
            // solution within D is the start
            let mut q = heuristic_params(Objective::MinMax, settings);
            q.stop_when_feasible = true;
            q.time_limit_s =
                clock.heuristic_cap(settings, if alone { 1.0 } else { heuristic_share(inst, objective, settings) });
            h = heuristic::run(inst, &q).map(|mut s| {
                s.objective = s.lengths.iter().sum();
                s
            });
        }
        res.heuristic_seconds = clock.elapsed();
        if let Some(h) = &h {
            res.heuristic_objective = Some(h.objective);
            res.first_feasible_s = Some(res.heuristic_seconds);
            res.heuristic_iterations = Some(h.iterations);
            res.heuristic_work = Some(h.work);
            res.heuristic_stopped_by_work = h.stopped_by_work;
            res.heuristic_stopped_by_clock = h.stopped_by_clock;
        }
        h
    } else {
        None
    }
}

/// The restricted model's edge set when the instance has more than `sparse_above` waypoints.
fn restricted_edges(
    inst: &Instance,
    settings: &SolverSettings,
    heur: Option<&HeuristicSolution>,
) -> Option<std::sync::Arc<milp::EdgeSet>> {
    (inst.n() > settings.sparse_above).then(|| {
        let routes = heur.map(|h| h.routes.as_slice()).unwrap_or(&[]);
        std::sync::Arc::new(milp::EdgeSet::nearest(inst, settings.neighbours, routes))
    })
}

/// Subgradient iterations of the Lagrangian bound (deterministic; O(n²) each: about 1 ms at
/// n = 1,000).
const LAGRANGIAN_ITERS: usize = 3000;

/// The Lagrangian forest bound on the total (and / m on the longest route) into `lb`, with at most
/// 5 % of the time left (a safety net: its budget is its iterations).
fn lagrangian_stage(
    inst: &Instance,
    settings: &SolverSettings,
    heur: Option<&HeuristicSolution>,
    lb: &mut LowerBounds,
    clock: &Clock,
) {
    let upper = heur.map(|h| h.lengths.iter().sum::<f64>());
    let deadline = Instant::now() + std::time::Duration::from_secs_f64((0.05 * clock.left()).min(1e6));
    let lag = bounds::lagrangian(inst, settings.allow_empty_routes, upper, LAGRANGIAN_ITERS, deadline);
    lb.lagrangian_m = Some(lag.value);
}

/// The best combinatorial bound on the longest route: the farthest round trip, a min-sum bound / m,
/// the Lagrangian bound / m, the column-generation bound and the radial bound.
fn minmax_lower(lb: &LowerBounds, m: usize) -> f64 {
    let per = |v: Option<f64>| v.unwrap_or(0.0) / m.max(1) as f64;
    lb.farthest_round_trip_m
        .max(lb.minsum_over_m.unwrap_or(0.0))
        .max(per(lb.lagrangian_m))
        .max(lb.colgen_m.unwrap_or(0.0))
        .max(lb.radial_longest_m.unwrap_or(0.0))
}

/// Subgradient iterations of the radial bound for min-sum, and per route bound probed for min-max
/// (O(n²) each: about 4 ms at n = 1,024; measured in benches/README.md).
const RADIAL_ITERS: usize = 1000;
const RADIAL_PROBE_ITERS: usize = 300;

/// Above `radial_above` waypoints: the radial bound ([`scale_bound`]) into `lb` with at most
/// `radial_share` of the time left. Min-sum: the bound on the total at D (Polyak target the
/// heuristic's total); min-max: the bisection on the route bound between the best bound so far and
/// the heuristic's longest route (or D).
fn radial_stage(
    inst: &Instance,
    objective: Objective,
    settings: &SolverSettings,
    res: &mut SolveResult,
    heur: Option<&HeuristicSolution>,
    lb: &mut LowerBounds,
    clock: &Clock,
) {
    if settings.radial_share <= 0.0 || inst.n() <= settings.radial_above || inst.n() == 0 {
        return;
    }
    let t0 = Instant::now();
    let deadline = t0 + std::time::Duration::from_secs_f64((settings.radial_share * clock.left()).clamp(0.0, 1e6));
    let allow_empty = settings.allow_empty_routes;
    match objective {
        Objective::MinSum => {
            let upper = heur.map(|h| h.lengths.iter().sum::<f64>());
            let d = inst.fleet.route_bound_m;
            let r = scale_bound::radial_lagrangian(inst, allow_empty, d, upper, None, RADIAL_ITERS, deadline);
            lb.radial_total_m = Some(r.value);
        }
        Objective::MinMax => {
            let lo = minmax_lower(lb, inst.fleet.uavs);
            let hi = heur.map_or(inst.fleet.route_bound_m, |h| h.objective);
            let r = scale_bound::minmax_bound(inst, allow_empty, lo, hi, RADIAL_PROBE_ITERS, deadline);
            lb.radial_longest_m = Some(r.value);
        }
    }
    res.radial_seconds = Some(t0.elapsed().as_secs_f64());
}

/// Min-max: the column-generation bound on the longest route ([`colgen::lower_bound`]) into `lb`,
/// with at most `colgen_share` of the time left, from the best bound so far up to the heuristic's
/// longest route (or D), its pool seeded with the heuristic's routes; then an incumbent from the
/// pool ([`colgen::pool_incumbent`], a tenth of the time left), returned when it beats the heuristic.
fn colgen_stage(
    inst: &Instance,
    settings: &SolverSettings,
    res: &mut SolveResult,
    heur: Option<&HeuristicSolution>,
    lb: &mut LowerBounds,
    clock: &Clock,
) -> Option<HeuristicSolution> {
    if settings.colgen_share <= 0.0 || inst.n() > settings.colgen_max_waypoints || inst.n() == 0 {
        return None;
    }
    let t0 = Instant::now();
    let lo = minmax_lower(lb, inst.fleet.uavs);
    let hi = heur.map_or(inst.fleet.route_bound_m, |h| h.objective);
    let start: Vec<Vec<usize>> =
        heur.map(|h| h.routes.iter().filter(|r| !r.is_empty()).cloned().collect()).unwrap_or_default();
    let opts = colgen::ColgenOpts {
        threads: settings.threads,
        resolution_rel: settings.mip_rel_gap.max(1e-5),
        // a proof point strictly inside mip_rel_gap, so its gap is "optimal"
        prove_rel: (0.9 * settings.mip_rel_gap).max(1e-9),
        branch: settings.colgen_branch,
        sr_cuts: settings.colgen_sr_cuts,
        cap_cuts: settings.colgen_cap_cuts,
        ng_grow: settings.colgen_ng_max,
        bidirectional: settings.colgen_bidirectional,
        ..Default::default()
    };
    let left = clock.left();
    let mut share_s = settings.colgen_share * left;
    if settings.formulation == Formulation::Bisection && left - share_s < MIN_PROBES_S {
        // the HiGHS probes would not run after it (see `bisection`): its time goes to the column
        // generation too, less a twentieth for the pool's incumbent
        share_s = share_s.max(0.95 * left);
    }
    let deadline = t0 + std::time::Duration::from_secs_f64(share_s.clamp(0.0, 1e6));
    let out = colgen::lower_bound(inst, lo, hi, &start, &opts, deadline);
    lb.colgen_m = Some(out.bound);
    res.colgen = out.steps;
    // branch-and-price's routes, then the pool's, may have a shorter longest route than the heuristic's
    let longest = |r: &[Vec<usize>]| r.iter().map(|r| result::route_length(inst, r)).fold(0.0, f64::max);
    let found = out.incumbent.filter(|r| longest(r) < hi);
    let hi_now = found.as_deref().map_or(hi, longest);
    let pool_deadline = Instant::now() + std::time::Duration::from_secs_f64((0.1 * clock.left()).clamp(0.0, 1e6));
    let better = if gap_of(hi_now, out.bound) > settings.mip_rel_gap {
        colgen::pool_incumbent(inst, &out.pool, hi_now, settings.threads, settings.seed, pool_deadline)
    } else {
        None
    };
    res.colgen_seconds = Some(t0.elapsed().as_secs_f64());
    let routes = better.or(found)?;
    let lengths: Vec<f64> = routes.iter().map(|r| result::route_length(inst, r)).collect();
    let objective = lengths.iter().copied().fold(0.0, f64::max);
    res.colgen_incumbent = Some(objective);
    let (mut routes, mut lengths) = (routes, lengths);
    while routes.len() < inst.fleet.uavs {
        routes.push(Vec::new());
        lengths.push(0.0);
    }
    let (seconds, iterations, work, stopped_by_work, stopped_by_clock) = heur.map_or((0.0, 0, 0, false, false), |h| {
        (h.seconds, h.iterations, h.work, h.stopped_by_work, h.stopped_by_clock)
    });
    let construction_objective = heur.and_then(|h| h.construction_objective);
    Some(HeuristicSolution {
        routes,
        lengths,
        objective,
        seconds,
        iterations,
        work,
        stopped_by_work,
        stopped_by_clock,
        construction_objective,
    })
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
/// `lb`). The min-sum solve (its start, cuts and HiGHS) gets at most `minsum_bound_share` of the
/// time left; what it does not use stays on the clock for the min-max solve.
fn minsum_bound(
    inst: &Instance,
    settings: &SolverSettings,
    res: &mut SolveResult,
    lb: &mut LowerBounds,
    heur: Option<&HeuristicSolution>,
    clock: &Clock,
) -> Result<()> {
    let t_stage = Instant::now();
    let share = clock.left() * settings.minsum_bound_share;
    let mut o = milp::TwoIndexOpts {
        route_bound: inst.fleet.route_bound_m,
        min_routes: bounds::min_uavs_mst(inst),
        l_lower: 0.0,
        allow_empty: settings.allow_empty_routes,
        cuts: Vec::new(),
        relax: false,
        total_cap: None,
        edges: None,
    };
    let t_cuts = Instant::now();
    if settings.sec_rounds > 0 {
        let cap = clock.highs_limit(0.2 * share);
        let (cuts, _) =
            milp::sec_cuts(inst, Objective::MinSum, &o, settings.sec_rounds, cap, &run_opts(settings, cap))?;
        o.cuts = cuts;
    }
    let cut_s = t_cuts.elapsed().as_secs_f64();
    let (pb, built) = build_flow_model(inst, Objective::MinSum, settings.formulation, &o);
    let start = if settings.warm_start == WarmStart::Heuristic {
        let t = Instant::now();
        // a start for the bound solve only: a quarter of the iterations
        let mut p = heuristic_params(Objective::MinSum, settings);
        p.iterations = settings.heuristic_iterations.div_ceil(4);
        p.time_limit_s = settings.heuristic_time_limit_s.min(HEURISTIC_SHARE * (share - cut_s).max(0.0));
        let hs = heuristic::run(inst, &p);
        res.heuristic_seconds += t.elapsed().as_secs_f64();
        res.heuristic_stopped_by_clock |= hs.as_ref().is_some_and(|h| h.stopped_by_clock);
        hs.or(heur.cloned()).and_then(|h| built.start(inst, &h.routes))
    } else {
        None
    };
    let used = t_stage.elapsed().as_secs_f64();
    let mut ro = run_opts(settings, clock.highs_limit(share - used));
    let log2 = settings.log_file.as_ref().map(|p| p.with_extension("minsum-bound.log"));
    ro.log_file = log2.as_deref();
    let out = milp::run(pb, start.as_deref(), &ro)?;
    let b = out.bound.or(match out.status {
        SolveStatus::Optimal => out.objective.map(|v| v * (1.0 - settings.mip_rel_gap)),
        _ => None,
    });
    if let Some(b) = b {
        lb.minsum_highs_bound = Some(b);
        lb.minsum_over_m = Some(b.max(lb.mst_m) / inst.fleet.uavs as f64);
    }
    res.minsum_bound_seconds = Some(t_stage.elapsed().as_secs_f64());
    Ok(())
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
    edges: Option<std::sync::Arc<milp::EdgeSet>>,
    clock: &Clock,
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
            let total_lb = lb.mst_m.max(lb.minsum_highs_bound.unwrap_or(0.0)).max(lb.lagrangian_m.unwrap_or(0.0));
            let mut o = milp::TwoIndexOpts {
                route_bound,
                min_routes: min_routes(total_lb, route_bound, inst.n()),
                l_lower: minmax_lower(lb, inst.fleet.uavs),
                allow_empty: settings.allow_empty_routes,
                cuts: Vec::new(),
                relax: false,
                total_cap: None,
                edges,
            };
            if settings.sec_rounds > 0 {
                let t = Instant::now();
                let cap = clock.highs_limit(0.2 * clock.left());
                let (cuts, lp) =
                    milp::sec_cuts(inst, objective, &o, settings.sec_rounds, cap, &run_opts(settings, cap))?;
                res.sec_cuts = cuts.len();
                res.sec_lp_bound = lp;
                o.cuts = cuts;
                res.sec_seconds = t.elapsed().as_secs_f64();
            }
            if objective == Objective::MinSum && settings.formulation == Formulation::TwoCommodity && o.edges.is_some()
            {
                // the restricted model's bound becomes the instance's through the LP's duals
                let want = clock.highs_limit(EDGE_PRICING_SHARE * clock.left());
                let deadline = Instant::now() + std::time::Duration::from_secs_f64(want);
                if let Some((grown, p)) =
                    super::edge_pricing::price_edges(inst, &o, settings.threads, deadline, EDGE_PRICING_ROUNDS)
                {
                    res.restricted_edges = Some(grown.count());
                    o.edges = Some(grown);
                    res.edge_pricing = Some(p);
                }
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
    clock: &Clock,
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
    let t_highs = clock.elapsed();
    let mut main_opts = run_opts(settings, clock.highs_limit(f64::INFINITY));
    if objective == Objective::MinMax {
        main_opts.presolve = settings.minmax_presolve();
    }
    let out = milp::run(pb, start.as_deref(), &main_opts)?;
    res.status = out.status;
    res.highs_status = Some(out.highs_status);
    res.objective_value = out.objective;
    res.solver_objective = out.objective;
    res.bound = out.bound;
    res.highs_bound = out.bound;
    res.highs_gap = out.gap;
    res.gap = out.gap;
    res.nodes = out.nodes;
    res.highs_seconds = out.seconds;
    res.trajectory = out.trajectory;
    // `None` when no start was given or the log does not say
    res.start_accepted = if start.is_some() { out.start_accepted } else { None };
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
    /// A probe's restricted optimum is the global one (min-max probes only).
    proven_optimal: bool,
    infeasible_at_d: bool,
    nodes: i64,
    /// HiGHS seconds over the probes.
    highs_s: f64,
    /// Probes cannot resolve finer than HiGHS's tolerances (x within 1e-6 of integral, times flow
    /// coefficients near R, lets a route come back ~1e-6 R over its bound), so the search resolves
    /// L to `step` relative: max(mip_rel_gap, 1e-5). Closing at a step above `mip_rel_gap` is
    /// reported as `ResolutionLimit`, not `Optimal`.
    step: f64,
    model: ProbeModel,
    /// A restricted model's edges: its probes steer the search (`lo`) but prove nothing, so the
    /// reported bound stays `proven_lo`.
    edges: Option<std::sync::Arc<milp::EdgeSet>>,
    /// The valid lower bound on L* (equal to `lo` for the full model).
    proven_lo: f64,
}

/// The finest relative step the bisection's probes resolve.
const BISECTION_RESOLUTION: f64 = 1e-5;

impl Bisection {
    fn new(
        lb: &LowerBounds,
        heur: Option<&HeuristicSolution>,
        d_max: f64,
        m: usize,
        settings: &SolverSettings,
        edges: Option<std::sync::Arc<milp::EdgeSet>>,
    ) -> Self {
        let best: Option<(f64, Vec<Vec<usize>>)> = heur.map(|h| (h.objective, h.routes.clone()));
        let hi = best.as_ref().map_or(d_max, |b| b.0);
        Bisection {
            edges,
            proven_lo: minmax_lower(lb, m),
            mst: lb.mst_m.max(lb.minsum_highs_bound.unwrap_or(0.0)).max(lb.lagrangian_m.unwrap_or(0.0)),
            lo: minmax_lower(lb, m),
            best,
            hi,
            ceiling: hi,
            undecided: false,
            proven_optimal: false,
            infeasible_at_d: false,
            nodes: 0,
            highs_s: 0.0,
            step: settings.mip_rel_gap.max(BISECTION_RESOLUTION),
            model: settings.bisection_probe,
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
    /// the incumbent, probe just below it: "infeasible" then proves the incumbent within the step.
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

    /// The probe's model at route bound `v`: min-sum with R = v and Σ d x ≤ m·v (two-commodity
    /// for a symmetric matrix), or the min-max two-index model restricted to routes ≤ v.
    fn probe_model(&self, inst: &Instance, settings: &SolverSettings, v: f64) -> (highs::RowProblem, milp::Built) {
        let minsum = self.model == ProbeModel::MinSum;
        let o = milp::TwoIndexOpts {
            route_bound: v,
            min_routes: min_routes(self.mst, v, inst.n()),
            l_lower: if minsum { 0.0 } else { self.lo.min(v) },
            allow_empty: settings.allow_empty_routes,
            cuts: Vec::new(),
            relax: false,
            total_cap: minsum.then(|| inst.fleet.uavs as f64 * v * (1.0 + tol::LENGTH_REL)),
            edges: self.edges.clone(),
        };
        match (minsum, inst.is_symmetric()) {
            (true, true) => milp::build_two_commodity(inst, &o),
            (true, false) => milp::build_two_index(inst, Objective::MinSum, &o),
            (false, _) => milp::build_two_index(inst, Objective::MinMax, &o),
        }
    }

    /// One probe: HiGHS on the probe model at `v`, for at most `probe_t` seconds; the bounds and
    /// the incumbent are updated from its outcome.
    fn probe(
        &mut self,
        inst: &Instance,
        settings: &SolverSettings,
        res: &mut SolveResult,
        v: f64,
        probe_t: f64,
    ) -> Result<BisectionProbe> {
        let d_max = inst.fleet.route_bound_m;
        let m = inst.fleet.uavs as f64;
        let (pb, built) = self.probe_model(inst, settings, v);
        if res.model.cols == 0 {
            res.model = built.size;
        }
        let ro = milp::RunOpts {
            time_limit_s: probe_t,
            mip_rel_gap: settings.mip_rel_gap,
            threads: settings.threads,
            seed: settings.seed,
            presolve: match self.model {
                ProbeModel::MinSum => settings.presolve,
                ProbeModel::MinMax => settings.minmax_presolve(),
            },
            log_file: None,
        };
        let out = milp::run(pb, None, &ro)?;
        self.highs_s += out.seconds;
        self.nodes += out.nodes.unwrap_or(0);
        let mut probe = BisectionProbe {
            route_bound: v,
            status: out.status,
            highs_status: out.highs_status.clone(),
            objective: None,
            bound: out.bound,
            seconds: out.seconds,
        };
        self.undecided = false;
        if out.status == SolveStatus::Infeasible {
            // no m routes ≤ v (min-sum: none totalling ≤ m·v either, which any such set would)
            if v >= d_max {
                self.infeasible_at_d = true;
            }
            self.lo = self.lo.max(v);
        } else {
            // a valid bound whatever the status: HiGHS's, or an optimum's within mip_rel_gap
            let b = out.bound.or_else(|| {
                (out.status == SolveStatus::Optimal).then(|| out.objective.map(|z| z * (1.0 - settings.mip_rel_gap)))?
            });
            if let Some(b) = b {
                // min-sum: L* ≤ v would give a total ≤ m·L*, and the total is ≥ b, so L* ≥ min(v, b/m);
                // min-max: the restricted optimum is ≥ b, so L* ≥ min(v, b)
                let per_route = if self.model == ProbeModel::MinSum { b / m } else { b };
                self.lo = self.lo.max(per_route.min(v));
            }
            if let Some(cols) = &out.cols {
                let routes = built.routes(cols);
                let longest = routes.iter().map(|r| result::route_length(inst, r)).fold(0.0, f64::max);
                probe.objective = Some(longest);
                if self.best.as_ref().is_none_or(|b| longest < b.0) {
                    self.best = Some((longest, routes));
                    self.hi = longest;
                }
                if out.status == SolveStatus::Optimal && self.model == ProbeModel::MinMax {
                    // the restricted optimum is the global one: any better solution is within v
                    if let Some(b) = b {
                        self.lo = self.lo.max(b.min(longest));
                    }
                    self.proven_optimal = self.closed();
                }
            } else {
                self.undecided = true;
            }
        }
        self.lo = self.lo.min(self.hi);
        if self.edges.is_none() {
            self.proven_lo = self.lo;
        }
        self.ceiling = if self.undecided { v } else { self.hi };
        Ok(probe)
    }

    /// The search's outcome into `res` (trajectory times are offset by `t_off` for the first
    /// feasible time). `Optimal` only within `mip_rel_gap`; see [`finish`].
    fn finish(self, inst: &Instance, res: &mut SolveResult, t_off: f64) {
        res.highs_seconds = self.highs_s;
        res.nodes = Some(self.nodes);
        res.highs_status = res.bisection.last().map(|p| p.highs_status.clone());
        let restricted = self.edges.is_some();
        res.bound = (!restricted).then_some(self.proven_lo);
        res.bound_source = (!restricted).then(|| "bisection".into());
        let closed = self.closed();
        res.status = match (&self.best, self.infeasible_at_d) {
            (None, true) if restricted => SolveStatus::RestrictedInfeasible,
            (None, true) => SolveStatus::Infeasible,
            (Some(_), _) if (self.proven_optimal || closed) && restricted => SolveStatus::RestrictedOptimal,
            (Some(_), _) if self.proven_optimal || closed => SolveStatus::Optimal,
            (Some(_), _) => SolveStatus::TimeLimitWithIncumbent,
            (None, false) => SolveStatus::TimeLimitNoIncumbent,
        };
        if let Some((v, routes)) = self.best {
            res.objective_value = Some(v);
            res.solver_objective = Some(v);
            res.gap = Some(gap_of(v, self.proven_lo).max(0.0));
            res.routes = to_routes(inst, &routes, false);
            if res.first_feasible_s.is_none() {
                res.first_feasible_s = res.trajectory.iter().find(|p| p.incumbent.is_some()).map(|p| t_off + p.t_s);
            }
        }
        if res.status == SolveStatus::Infeasible {
            res.infeasibility = Some(format!(
                "HiGHS proved that no {} routes of at most D = {:.1} m cover all {} waypoints",
                inst.fleet.uavs,
                inst.fleet.route_bound_m,
                inst.n()
            ));
        }
    }
}

/// Min-max by bisection on the route bound L. Each probe v decides (as far as its time allows)
/// whether m routes of at most v cover every waypoint: "infeasible" proves L* > v (the lower
/// bound rises to v); a solution lowers the upper bound to its longest route; a probe's own dual
/// bound gives L* ≥ min(b/m, v) (min-sum probes) or min(b, v) (min-max probes) in every case.
/// Each probe gets a third of the time left (at least 10 s, or all of it when less is left); the
/// search stops when the clock runs out, so `time_limit_s` holds for the whole solve.
fn bisection(
    inst: &Instance,
    settings: &SolverSettings,
    res: &mut SolveResult,
    lb: &LowerBounds,
    heur: Option<&HeuristicSolution>,
    edges: Option<std::sync::Arc<milp::EdgeSet>>,
    clock: &Clock,
) -> Result<()> {
    let d_max = inst.fleet.route_bound_m;
    // trajectory times here are cumulative HiGHS seconds over the probes
    let t_off = clock.elapsed();
    let mut b = Bisection::new(lb, heur, d_max, inst.fleet.uavs, settings, edges);
    res.trajectory.push(b.point(0.0));
    // HiGHS runs past its time limit by seconds at times (san_diego normal: 3–9 s per probe, seen
    // in its root node): the most any probe overran comes off the time of the next, and a probe
    // that could not end in time is not started
    let mut overrun: f64 = 0.0;
    // after the column generation, probes with less than MIN_PROBES_S left are not started: none
    // raised its bound or found routes in the scenario runs, and HiGHS overran such a probe's limit
    // by up to 19 s (death_valley_srtm normal: 27.6 s on 8.5 s, the solve 315.8 s on 300 s)
    let least = if res.colgen.is_empty() { 0.05 } else { MIN_PROBES_S };
    loop {
        let left = clock.highs_limit(f64::INFINITY) - overrun;
        if left < least || b.proven_optimal {
            break;
        }
        if b.best.is_some() && b.closed() {
            break;
        }
        let v = b.next_bound(d_max, res.bisection.is_empty());
        if v <= b.lo * (1.0 + 1e-9) && res.bisection.len() > 1 {
            break;
        }
        let probe_t = (left / 3.0).max(left.min(10.0));
        let probe = b.probe(inst, settings, res, v, probe_t)?;
        overrun = overrun.max(probe.seconds - probe_t);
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

/// The objective recomputed from the routes, the independent check, the best valid bound (never
/// above the objective) with its source and the gap to it, the status claim held to
/// `mip_rel_gap`, and the total time.
fn finish(inst: &Instance, mut res: SolveResult, mut lb: LowerBounds, t0: Instant) -> SolveResult {
    let has_routes = res.status.has_solution() && (!res.routes.is_empty() || inst.n() == 0);
    if has_routes {
        let lens = res.routes.iter().map(|r| r.length_m);
        // from +0.0: an empty sum of f64 is −0.0, which printed as the objective of no routes
        let v = match res.objective {
            Objective::MinSum => lens.fold(0.0, |a, b| a + b),
            Objective::MinMax => lens.fold(0.0, f64::max),
        };
        if res.solver_objective.is_none() {
            res.solver_objective = res.objective_value;
        }
        res.objective_value = Some(v);
    }
    // min-sum: the checker holds the solver's own total to the one it recomputes; min-max: the
    // longest route as reported (the solver's L only bounds it from above)
    let claimed = match res.objective {
        Objective::MinSum => res.solver_objective.or(res.objective_value),
        Objective::MinMax => res.objective_value,
    };
    res.check = checker::check(inst, &res.routes, res.objective, claimed.unwrap_or(f64::NAN));
    res.checked = res.check.passed;
    if !res.checked && res.status.has_solution() {
        res.status = SolveStatus::CheckFailed;
    }
    best_bound(&mut res, &mut lb);
    res.lower_bounds = lb;
    res.seconds = t0.elapsed().as_secs_f64();
    res
}

/// The best of the solver's bound and the combinatorial ones, clamped to the objective, with its
/// source; the gap to it; `Optimal` downgraded to `ResolutionLimit` when that gap exceeds
/// `mip_rel_gap`.
fn best_bound(res: &mut SolveResult, lb: &mut LowerBounds) {
    let mut cands: Vec<(f64, &str)> = Vec::new();
    match res.objective {
        Objective::MinSum => {
            cands.push((lb.mst_m, "mst"));
            if let Some(b) = lb.lagrangian_m {
                cands.push((b, "lagrangian"));
            }
            if let Some(b) = lb.radial_total_m {
                cands.push((b, "radial_lagrangian"));
            }
            if let Some(b) = lb.edge_lp_m {
                cands.push((b, "edge_priced_lp"));
            }
        }
        Objective::MinMax => {
            cands.push((lb.farthest_round_trip_m, "farthest_round_trip"));
            if let Some(b) = lb.minsum_over_m {
                cands.push((b, "minsum_bound/m"));
            }
            if let Some(b) = lb.lagrangian_m {
                cands.push((b / res.uavs.max(1) as f64, "lagrangian/m"));
            }
            if let Some(b) = lb.colgen_m {
                cands.push((b, "colgen"));
            }
            if let Some(b) = lb.radial_longest_m {
                cands.push((b, "radial_lagrangian_bisection"));
            }
        }
    }
    let solver_source = res.bound_source.clone().unwrap_or_else(|| "highs".into());
    let solver_source = solver_source.as_str();
    if let Some(b) = res.bound.filter(|b| b.is_finite()) {
        cands.push((b, solver_source));
    } else if res.status == SolveStatus::Optimal
        && let Some(z) = res.solver_objective
    {
        // HiGHS proved its value within mip_rel_gap without reporting a dual bound
        cands.push((z * (1.0 - res.settings.mip_rel_gap), solver_source));
    }
    // the first of equal bounds names the source: a bisection that never rose above its start
    // reports the bound it started from under that bound's own name
    let Some(&(mut best, src)) = cands.iter().fold(None::<&(f64, &str)>, |acc, c| match acc {
        Some(a) if c.0 <= a.0 => Some(a),
        _ => Some(c),
    }) else {
        return;
    };
    if matches!(
        res.status,
        SolveStatus::Infeasible | SolveStatus::InfeasiblePrecheck | SolveStatus::RestrictedInfeasible
    ) {
        lb.best = best;
        return;
    }
    if let Some(v) = res.objective_value.filter(|_| res.status.has_solution()) {
        // a bound above the routes' own objective is rounding in the solver's tolerances
        best = best.min(v);
        let gap = ((v - best) / v.abs().max(tol::GAP_DENOM_MIN)).max(0.0);
        res.gap = Some(gap);
        res.best_gap = Some(gap);
        if res.status == SolveStatus::Optimal && gap > res.settings.mip_rel_gap + tol::CLAIM_REL {
            res.status = SolveStatus::ResolutionLimit;
        }
        if res.status.has_solution()
            && res.status != SolveStatus::Optimal
            && res.status != SolveStatus::HeuristicOnly
            && gap <= res.settings.mip_rel_gap
        {
            // a valid bound closes the gap: proven, whatever the model that found the routes
            res.status = SolveStatus::Optimal;
        }
    }
    lb.best = best;
    res.bound = Some(best);
    res.bound_source = Some(src.to_string());
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Routes that fail the independent checker are never reported with the solver's status: a
    /// route set that skips a waypoint, claimed optimal, ends `check_failed`, and its bound is the
    /// valid one (the farthest round trip here), not clamped down to the wrong objective.
    #[test]
    fn routes_that_fail_the_checker_lose_their_claim() {
        let fleet = crate::routing::Fleet { uavs: 2, route_bound_m: 1000.0, speed_mps: 8.0 };
        let wps = vec![[100.0, 0.0, 0.0], [0.0, 100.0, 0.0]];
        let inst = Instance::new("skip", [0.0, 0.0, 0.0], wps, vec![1, 2], fleet).unwrap();
        let settings = SolverSettings::default();
        let lb = initial_bounds(&inst, Objective::MinMax);
        let mut res = empty_result(&inst, Objective::MinMax, &settings, lb.clone());
        res.status = SolveStatus::Optimal;
        res.routes = vec![crate::routing::Route { uav: 1, nodes: vec![1], length_m: 200.0 }];
        res.objective_value = Some(200.0);
        let r = finish(&inst, res.clone(), lb.clone(), Instant::now());
        assert!(!r.checked);
        assert_eq!(r.status, SolveStatus::CheckFailed);
        assert!(r.gap.is_none() && r.bound.unwrap() >= 200.0 - 1e-9, "{:?} {:?}", r.gap, r.bound);
        // No waypoints: the objective is +0.0, not the −0.0 of an empty f64 sum.
        let none = Instance::new("none", [0.0; 3], vec![], vec![], fleet).unwrap();
        let r = solve(&none, Objective::MinSum, &settings).unwrap();
        assert_eq!(r.objective_value.map(f64::to_bits), Some(0.0f64.to_bits()));
        // Both waypoints: checked, and the claim stands.
        res.routes.push(crate::routing::Route { uav: 2, nodes: vec![2], length_m: 200.0 });
        let r = finish(&inst, res, lb, Instant::now());
        assert!(r.checked && r.status == SolveStatus::Optimal, "{:?}", r.check.violations);
    }

    /// The work budget is the rate times the nominal share of `time_limit_s` (capped by
    /// `heuristic_time_limit_s`), the same number for every run; rate 0 means no budget.
    #[test]
    fn the_work_budget_is_the_rate_times_the_nominal_share() {
        let s = SolverSettings { time_limit_s: 60.0, heuristic_time_limit_s: 60.0, ..Default::default() };
        assert_eq!(work_budget(&s, 0.6), Some((s.heuristic_work_per_s * 36.0) as u64));
        let capped = SolverSettings { heuristic_time_limit_s: 20.0, ..s.clone() };
        assert_eq!(work_budget(&capped, 0.6), Some((s.heuristic_work_per_s * 20.0) as u64));
        assert_eq!(work_budget(&SolverSettings { heuristic_work_per_s: 0.0, ..s.clone() }, 0.6), None);
        let endless = SolverSettings { time_limit_s: f64::INFINITY, heuristic_time_limit_s: f64::INFINITY, ..s };
        assert_eq!(work_budget(&endless, 0.25), None);
    }
}
