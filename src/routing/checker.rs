//! An independent solution checker. It trusts nothing the solver reported: from the raw routes and
//! the raw distance matrix it verifies that every waypoint is visited exactly once, that every route
//! starts and ends at the depot and stays within D, and it recomputes every route length and the
//! objective and compares them to the claimed ones.

use serde::{Deserialize, Serialize};

use super::{Instance, Objective, Route};

/// Relative tolerance on the route bound D and on claimed lengths/objective.
pub const REL_TOL: f64 = 1e-6;

/// The checker's verdict.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct CheckReport {
    /// True when there is no violation.
    pub passed: bool,
    /// Every violation found, in words.
    pub violations: Vec<String>,
    /// Route lengths recomputed from the distance matrix, in the order given.
    pub route_lengths_m: Vec<f64>,
    /// The objective recomputed from the routes (sum or max of the recomputed lengths).
    pub recomputed_objective: f64,
    /// The objective the solver claimed.
    pub claimed_objective: f64,
}

/// Relative tolerance between the objective a solver claims and the one recomputed from the
/// routes. HiGHS accepts binaries within its `mip_feasibility_tolerance` (1e-6) of 0 or 1, and
/// each such x carries a distance coefficient of up to a few kilometres into the objective row
/// (for min-max, into the rows that bound L): the claimed value can sit a few millimetres off the
/// exact length of the rounded routes (seen: 1523.2984 vs 1523.3004 m, 1.35e-6). 1e-5 admits
/// that and is still ten times tighter than HiGHS's default `mip_rel_gap` (1e-4), so no verdict
/// on optimality depends on it. Route lengths and the route bound are checked at [`REL_TOL`].
pub const OBJECTIVE_REL_TOL: f64 = 1e-5;

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() <= OBJECTIVE_REL_TOL * a.abs().max(b.abs()).max(1.0)
}

/// Checks `routes` against `inst`. A route's nodes are waypoint indices 1..=n; the depot at both
/// ends is implied, so "starts and ends at the depot" means: no node index outside 1..=n (a 0
/// inside a route would be an unrecorded depot visit).
pub fn check(inst: &Instance, routes: &[Route], objective: Objective, claimed_objective: f64) -> CheckReport {
    let n = inst.n();
    let m = inst.fleet.uavs;
    let d_max = inst.fleet.route_bound_m;
    let mut v = Vec::new();
    if routes.len() > m {
        v.push(format!("{} routes for a fleet of {m} UAVs", routes.len()));
    }
    let mut uav_seen = vec![false; m + 1];
    let mut visits = vec![0usize; n + 1];
    let mut lengths = Vec::with_capacity(routes.len());
    for r in routes {
        if r.uav == 0 || r.uav > m {
            v.push(format!("route of UAV {}: UAV numbers run 1..={m}", r.uav));
        } else if uav_seen[r.uav] {
            v.push(format!("UAV {} has more than one route", r.uav));
        } else {
            uav_seen[r.uav] = true;
        }
        let mut len = 0.0;
        let mut prev = 0usize;
        let mut ok_nodes = true;
        for &node in &r.nodes {
            if node == 0 {
                v.push(format!("route of UAV {} passes the depot mid-route", r.uav));
                ok_nodes = false;
            } else if node > n {
                v.push(format!("route of UAV {} visits node {node}, but nodes run 1..={n}", r.uav));
                ok_nodes = false;
                continue;
            } else {
                visits[node] += 1;
            }
            len += inst.d(prev, node);
            prev = node;
        }
        len += inst.d(prev, 0);
        if ok_nodes && len > d_max * (1.0 + REL_TOL) {
            v.push(format!("route of UAV {} is {len:.3} m long, over the bound D = {d_max} m", r.uav));
        }
        if !close(len, r.length_m) {
            v.push(format!("route of UAV {} claims {:.6} m, recomputed {len:.6} m", r.uav, r.length_m));
        }
        lengths.push(len);
    }
    let missed: Vec<usize> = (1..=n).filter(|&i| visits[i] == 0).collect();
    let dup: Vec<usize> = (1..=n).filter(|&i| visits[i] > 1).collect();
    if !missed.is_empty() {
        v.push(format!("{} waypoint(s) never visited: nodes {}", missed.len(), list(&missed)));
    }
    if !dup.is_empty() {
        v.push(format!("{} waypoint(s) visited more than once: nodes {}", dup.len(), list(&dup)));
    }
    let recomputed = match objective {
        Objective::MinSum => lengths.iter().sum(),
        Objective::MinMax => lengths.iter().copied().fold(0.0, f64::max),
    };
    if !close(recomputed, claimed_objective) {
        v.push(format!("claimed objective {claimed_objective:.6}, recomputed {recomputed:.6} ({objective})"));
    }
    CheckReport {
        passed: v.is_empty(),
        violations: v,
        route_lengths_m: lengths,
        recomputed_objective: recomputed,
        claimed_objective,
    }
}

fn list(nodes: &[usize]) -> String {
    let mut s: Vec<String> = nodes.iter().take(20).map(|i| i.to_string()).collect();
    if nodes.len() > 20 {
        s.push("…".into());
    }
    s.join(", ")
}
