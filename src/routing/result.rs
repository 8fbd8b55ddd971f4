//! What a solve returns: routes, HiGHS's status kept apart, bounds, gap, time, trajectory and the
//! independent checker's verdict.

use serde::{Deserialize, Serialize};

use super::Instance;
use super::checker::CheckReport;
use super::settings::{Formulation, Objective, WarmStart};

/// One UAV's route.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Route {
    /// UAV number, 1..=m (the paper's V = {1, …, m}).
    pub uav: usize,
    /// Node indices 1..=n in visiting order; the depot (node 0) at both ends is implied.
    pub nodes: Vec<usize>,
    /// Length depot → nodes → depot, metres.
    pub length_m: f64,
}

impl Route {
    /// A route with its length computed from the instance's distance matrix.
    pub fn new(inst: &Instance, uav: usize, nodes: Vec<usize>) -> Self {
        let length_m = route_length(inst, &nodes);
        Route { uav, nodes, length_m }
    }
    /// Flying time at the fleet's speed, seconds.
    pub fn time_s(&self, inst: &Instance) -> f64 {
        self.length_m / inst.fleet.speed_mps
    }
    /// The waypoint ids (as in waypoints.csv) in visiting order.
    pub fn waypoint_ids(&self, inst: &Instance) -> Vec<usize> {
        self.nodes.iter().map(|&v| inst.waypoint_ids[v - 1]).collect()
    }
}

/// Length of depot → `nodes` → depot (0 for an empty route). Node indices must be ≤ n.
pub fn route_length(inst: &Instance, nodes: &[usize]) -> f64 {
    let mut prev = 0;
    let mut len = 0.0;
    for &v in nodes {
        len += inst.d(prev, v);
        prev = v;
    }
    len + inst.d(prev, 0)
}

/// How a solve ended. HiGHS's statuses are mapped one to one where they matter and never merged:
/// a time limit is not "infeasible", and a time limit with an incumbent is not one without.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SolveStatus {
    /// Proved optimal within `mip_rel_gap`: the gap between the objective of the routes returned
    /// and the bound is at most `mip_rel_gap`.
    Optimal,
    /// The search closed its gap as far as its numerical resolution allows (the bisection's probes
    /// resolve L to 1e-5 relative), which is above the `mip_rel_gap` asked for: routes and bound are
    /// valid, the proof is to that resolution.
    ResolutionLimit,
    /// HiGHS proved optimality on the restricted model (each waypoint's nearest-neighbour edges
    /// only, `settings.sparse_above`): the routes are feasible, but not proven optimal for the full
    /// instance; `bound` is a valid bound of the full instance.
    RestrictedOptimal,
    /// HiGHS proved the restricted model infeasible: not a proof for the full instance.
    RestrictedInfeasible,
    /// HiGHS hit the time limit holding a feasible solution.
    TimeLimitWithIncumbent,
    /// HiGHS hit the time limit without any feasible solution.
    TimeLimitNoIncumbent,
    /// HiGHS proved the model infeasible.
    Infeasible,
    /// terraplan's precheck proved the instance infeasible (see `infeasibility`); HiGHS not run.
    InfeasiblePrecheck,
    /// HiGHS: unbounded or infeasible (should not occur for these models).
    UnboundedOrInfeasible,
    /// HiGHS stopped at another limit (iterations, solutions, memory, interrupt).
    OtherLimitWithIncumbent,
    OtherLimitNoIncumbent,
    /// HiGHS reported a solve/postsolve error or an unknown status.
    NumericalTrouble,
    /// HiGHS could not load or presolve the model.
    SolverError,
    /// No MILP: the heuristic's solution, no optimality claim.
    HeuristicOnly,
    /// No MILP and the heuristic found no feasible solution (the instance may still be feasible).
    HeuristicNoSolution,
    /// The routes returned failed the independent checker (`check` says why): no claim is made of
    /// them, whatever the solver reported (`highs_status` keeps that), and `bound` is not clamped
    /// to their objective.
    CheckFailed,
}

impl SolveStatus {
    pub fn as_str(&self) -> &'static str {
        match self {
            SolveStatus::Optimal => "optimal",
            SolveStatus::ResolutionLimit => "resolution_limit",
            SolveStatus::RestrictedOptimal => "restricted_optimal",
            SolveStatus::RestrictedInfeasible => "restricted_infeasible",
            SolveStatus::TimeLimitWithIncumbent => "time_limit_with_incumbent",
            SolveStatus::TimeLimitNoIncumbent => "time_limit_no_incumbent",
            SolveStatus::Infeasible => "infeasible",
            SolveStatus::InfeasiblePrecheck => "infeasible_precheck",
            SolveStatus::UnboundedOrInfeasible => "unbounded_or_infeasible",
            SolveStatus::OtherLimitWithIncumbent => "other_limit_with_incumbent",
            SolveStatus::OtherLimitNoIncumbent => "other_limit_no_incumbent",
            SolveStatus::NumericalTrouble => "numerical_trouble",
            SolveStatus::SolverError => "solver_error",
            SolveStatus::HeuristicOnly => "heuristic_only",
            SolveStatus::HeuristicNoSolution => "heuristic_no_solution",
            SolveStatus::CheckFailed => "check_failed",
        }
    }
    /// Whether the status comes with routes.
    pub fn has_solution(&self) -> bool {
        matches!(
            self,
            SolveStatus::Optimal
                | SolveStatus::ResolutionLimit
                | SolveStatus::RestrictedOptimal
                | SolveStatus::TimeLimitWithIncumbent
                | SolveStatus::OtherLimitWithIncumbent
                | SolveStatus::HeuristicOnly
        )
    }
}

impl std::fmt::Display for SolveStatus {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

/// One point of the incumbent/bound trajectory, read from the HiGHS log.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TrajectoryPoint {
    /// Seconds since HiGHS started.
    pub t_s: f64,
    pub incumbent: Option<f64>,
    pub bound: Option<f64>,
}

/// Lower bounds beside HiGHS's own.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct LowerBounds {
    /// Minimum spanning tree over depot and waypoints: a bound on the total distance of any set of
    /// routes from the depot (min-sum), and so ⌈MST / D⌉ on the number of UAVs.
    pub mst_m: f64,
    /// Farthest round trip max_i (d_0i + d_i0): a bound on the longest route (min-max).
    pub farthest_round_trip_m: f64,
    /// Min-max only: a min-sum lower bound (MST, or a HiGHS min-sum bound when computed) / m.
    pub minsum_over_m: Option<f64>,
    /// The min-sum bound used for `minsum_over_m` when it came from a HiGHS solve.
    pub minsum_highs_bound: Option<f64>,
    /// The Lagrangian forest bound on the total ([`super::bounds::lagrangian`]), when computed.
    #[serde(default)]
    pub lagrangian_m: Option<f64>,
    /// Min-max: the column-generation bound on the longest route ([`super::colgen`]), when run.
    #[serde(default)]
    pub colgen_m: Option<f64>,
    /// Min-sum: the Lagrangian forest bound with nested depot cuts on the total
    /// ([`super::scale_bound::radial_lagrangian`]), when computed.
    #[serde(default)]
    pub radial_total_m: Option<f64>,
    /// Min-max: the bound on the longest route from it by bisection on the route bound
    /// ([`super::scale_bound::minmax_bound`]), when computed.
    #[serde(default)]
    pub radial_longest_m: Option<f64>,
    /// Min-sum: the LP bound of the full two-commodity model from the restricted model's duals
    /// ([`super::edge_pricing`]), when computed.
    #[serde(default)]
    pub edge_lp_m: Option<f64>,
    /// The best of these and HiGHS's bound, for the objective solved.
    pub best: f64,
}

/// One probe of the min-max bisection: HiGHS on the model restricted to routes ≤ `route_bound`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BisectionProbe {
    pub route_bound: f64,
    pub status: SolveStatus,
    pub highs_status: String,
    /// Longest route of the probe's solution, if any.
    pub objective: Option<f64>,
    pub bound: Option<f64>,
    pub seconds: f64,
}

/// Model size handed to HiGHS.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct ModelSize {
    pub cols: usize,
    pub integer_cols: usize,
    pub rows: usize,
    pub nonzeros: usize,
}

/// The result of [`super::solve()`].
#[derive(Debug, Clone, Serialize)]
pub struct SolveResult {
    pub instance: String,
    pub waypoints: usize,
    pub uavs: usize,
    pub objective: Objective,
    pub formulation: Formulation,
    pub warm_start: WarmStart,
    pub status: SolveStatus,
    /// HiGHS's model status verbatim (`None` when HiGHS was not run).
    pub highs_status: Option<String>,
    /// Objective of the routes returned, recomputed from the distance matrix: the total, or the
    /// longest route (never a solver's auxiliary variable, which only bounds it from above).
    pub objective_value: Option<f64>,
    /// The objective HiGHS (or the heuristic) reported for these routes, beside the recomputed one.
    pub solver_objective: Option<f64>,
    /// The best valid lower bound on the optimum (HiGHS's, the bisection's or a combinatorial
    /// one: `bound_source` says which), never above `objective_value`.
    pub bound: Option<f64>,
    /// Where `bound` comes from: "highs", "bisection", "minsum_bound/m", "mst", "farthest_round_trip".
    pub bound_source: Option<String>,
    /// Relative gap (objective − bound) / objective.
    pub gap: Option<f64>,
    /// HiGHS's own dual bound (`mip_dual_bound`) and gap on its last model, as it reported them.
    pub highs_bound: Option<f64>,
    pub highs_gap: Option<f64>,
    /// Our bounds beside HiGHS's; `best_gap` is the gap against `lower_bounds.best`.
    pub lower_bounds: LowerBounds,
    pub best_gap: Option<f64>,
    /// Branch-and-bound nodes.
    pub nodes: Option<i64>,
    /// Total wall time (heuristic + model building + HiGHS), seconds.
    pub seconds: f64,
    pub heuristic_seconds: f64,
    pub highs_seconds: f64,
    /// Time from the start of the solve to the first feasible solution (the heuristic's, when it
    /// ran and succeeded), seconds.
    pub first_feasible_s: Option<f64>,
    /// The heuristic's objective (when it ran).
    pub heuristic_objective: Option<f64>,
    /// The number of waypoint–waypoint edges of a restricted model (`None`: the full model). A
    /// restricted model's HiGHS bound is not a bound of the instance and is not used as one.
    pub restricted_edges: Option<usize>,
    /// The heuristic's ruin-and-recreate iterations done (its budgets are `heuristic_iterations` and
    /// `heuristic_work_per_s`).
    pub heuristic_iterations: Option<usize>,
    /// Whether a heuristic run was stopped by its wall-clock safety net before its iterations were
    /// done (its result then depends on the machine's speed).
    pub heuristic_stopped_by_clock: bool,
    /// The heuristic's work units spent (its budget is `heuristic_work_per_s` times its share of
    /// `time_limit_s`), and whether that budget ended its iterations: both machine-independent.
    pub heuristic_work: Option<u64>,
    pub heuristic_stopped_by_work: bool,
    /// Min-max with `minsum_bound_share > 0`: seconds spent on the min-sum bound solve (included in
    /// `seconds`, not in `highs_seconds`).
    pub minsum_bound_seconds: Option<f64>,
    /// Two-index: subtour elimination cuts found at the root and added as rows, the LP bound
    /// with them, and the seconds spent finding them (included in `seconds`).
    pub sec_cuts: usize,
    pub sec_lp_bound: Option<f64>,
    pub sec_seconds: f64,
    /// Min-max by bisection: every probe (route bound, HiGHS status, objective, bound, time).
    /// `bound` and `gap` are then the bisection's, built from these HiGHS results.
    pub bisection: Vec<BisectionProbe>,
    /// Min-max: the column-generation bound's bisection on v (route bound, verdict, iterations,
    /// pool size, seconds), when it ran; its time is included in `seconds`.
    #[serde(default)]
    pub colgen: Vec<super::colgen::ColgenStep>,
    #[serde(default)]
    pub colgen_seconds: Option<f64>,
    /// The longest route of the column pool's incumbent, when it beat the heuristic's.
    #[serde(default)]
    pub colgen_incumbent: Option<f64>,
    /// Seconds of the radial bound stage ([`super::scale_bound`]), when it ran.
    #[serde(default)]
    pub radial_seconds: Option<f64>,
    /// The restricted min-sum model's edge pricing and its certificate
    /// ([`super::edge_pricing`]), when run.
    #[serde(default)]
    pub edge_pricing: Option<super::edge_pricing::EdgePricing>,
    /// Whether HiGHS accepted the heuristic start as feasible (when one was given).
    pub start_accepted: Option<bool>,
    pub routes: Vec<Route>,
    /// The independent checker passed on `routes` (false when there are no routes).
    pub checked: bool,
    pub check: CheckReport,
    /// Incumbent and bound over HiGHS's run.
    pub trajectory: Vec<TrajectoryPoint>,
    pub model: ModelSize,
    /// Why the instance is infeasible, when known.
    pub infeasibility: Option<String>,
    pub settings: super::SolverSettings,
}

impl SolveResult {
    /// The first time (since HiGHS started) at which the trajectory's gap was ≤ `gap`.
    pub fn time_to_gap(&self, gap: f64) -> Option<f64> {
        self.trajectory.iter().find_map(|p| match (p.incumbent, p.bound) {
            (Some(u), Some(l)) if u.abs() > 0.0 && (u - l).abs() / u.abs() <= gap + 1e-12 => Some(p.t_s),
            _ => None,
        })
    }
    /// The gap in the trajectory at `t` seconds since HiGHS started (last point at or before `t`).
    pub fn gap_at(&self, t: f64) -> Option<f64> {
        let p = self.trajectory.iter().rev().find(|p| p.t_s <= t)?;
        match (p.incumbent, p.bound) {
            (Some(u), Some(l)) if u.abs() > 0.0 => Some(((u - l) / u.abs()).max(0.0)),
            _ => None,
        }
    }
}
