//! Cheap lower bounds and infeasibility arguments that need no MILP.

use super::{Instance, tol};

/// Length of a minimum spanning tree over all nodes (depot and waypoints), with edge weight
/// min(d_ij, d_ji). Any set of routes from the depot that visits every waypoint contains a
/// spanning connected subgraph, so its total length is at least this.
pub fn mst_length(inst: &Instance) -> f64 {
    let size = inst.n() + 1;
    let w = |i: usize, j: usize| inst.d(i, j).min(inst.d(j, i));
    let mut in_tree = vec![false; size];
    let mut best = vec![f64::INFINITY; size];
    best[0] = 0.0;
    let mut total = 0.0;
    for _ in 0..size {
        let mut u = usize::MAX;
        let mut bu = f64::INFINITY;
        for v in 0..size {
            if !in_tree[v] && best[v] < bu {
                bu = best[v];
                u = v;
            }
        }
        if u == usize::MAX {
            break;
        }
        in_tree[u] = true;
        total += bu;
        for v in 0..size {
            if !in_tree[v] {
                let c = w(u, v);
                if c < best[v] {
                    best[v] = c;
                }
            }
        }
    }
    total
}

/// The farthest round trip max_i (d_0i + d_i0): every route visiting i is at least this long.
pub fn farthest_round_trip(inst: &Instance) -> (usize, f64) {
    (1..=inst.n()).map(|i| (i, inst.d(0, i) + inst.d(i, 0))).fold((0, 0.0), |a, b| if b.1 > a.1 { b } else { a })
}

/// The fewest UAVs any solution needs by the MST argument: ⌈MST / D⌉ (at least 1 when n ≥ 1).
pub fn min_uavs_mst(inst: &Instance) -> usize {
    if inst.n() == 0 {
        return 0;
    }
    let k = (mst_length(inst) / inst.fleet.route_bound_m * (1.0 - tol::CEIL_REL)).ceil() as usize;
    k.max(1)
}

/// Why the instance cannot be solved, when a quick argument shows it: a waypoint whose round trip
/// exceeds D (named by node index and waypoint id), or a fleet smaller than ⌈MST / D⌉. `None` does
/// not mean feasible, only that no quick argument applies. Empty routes are taken as allowed; see
/// [`explain_infeasibility_with`].
pub fn explain_infeasibility(inst: &Instance) -> Option<String> {
    explain_infeasibility_with(inst, true)
}

/// As [`explain_infeasibility`]; with `allow_empty_routes = false`, also a fleet larger than the
/// number of waypoints.
pub fn explain_infeasibility_with(inst: &Instance, allow_empty_routes: bool) -> Option<String> {
    let d = inst.fleet.route_bound_m;
    let m = inst.fleet.uavs;
    let mut reasons = Vec::new();
    let too_far: Vec<(usize, f64)> = (1..=inst.n())
        .map(|i| (i, inst.d(0, i) + inst.d(i, 0)))
        .filter(|&(_, rt)| rt > d * (1.0 + tol::LENGTH_REL))
        .collect();
    for &(i, rt) in too_far.iter().take(5) {
        reasons.push(format!(
            "waypoint {} (node {i}) needs a round trip of {rt:.1} m from the depot, over the route bound D = {d} m",
            inst.waypoint_ids[i - 1]
        ));
    }
    if too_far.len() > 5 {
        reasons.push(format!("… and {} more waypoints out of reach", too_far.len() - 5));
    }
    if too_far.is_empty() {
        let mst = mst_length(inst);
        let k = min_uavs_mst(inst);
        if k > m {
            reasons.push(format!(
                "the waypoints need at least {k} UAVs: any routes covering them total at least the minimum \
                 spanning tree, {mst:.1} m, and {m} UAV(s) fly at most {m} × {d} m = {:.1} m",
                m as f64 * d
            ));
        }
    }
    if !allow_empty_routes && m > inst.n() {
        reasons.push(format!(
            "{m} UAVs must each fly a non-empty route (empty routes not allowed), but there are only {} waypoints",
            inst.n()
        ));
    }
    if reasons.is_empty() { None } else { Some(reasons.join("; ")) }
}
