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
            "waypoint {} (node {i}) needs a round trip of {rt:.1} m from the depot, over the route bound D = {d:.1} m",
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
                 spanning tree, {mst:.1} m, and {m} UAV(s) fly at most {m} × {d:.1} m = {:.1} m",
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

/// A Lagrangian (Held–Karp-style) lower bound on the total length of the routes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Lagrangian {
    /// The best bound found, metres.
    pub value: f64,
    /// Subgradient iterations done.
    pub iterations: usize,
    /// The relaxation's optimum met every degree constraint: `value` is then the optimum of the
    /// routes' total when its edges form routes within D (not checked here).
    pub degrees_met: bool,
}

/// The Lagrangian bound on the total length of k routes from the depot, k between the fewest
/// routes ⌈MST / D⌉ (or m without empty routes) and m. Any such route set is, apart from its 2k
/// depot edge ends, a forest of k paths over the waypoints (n − k edges) in which every waypoint
/// has degree 2 once its depot edges are counted. Relaxing the degrees with multipliers λ_i, every
/// λ gives the bound
///
///   L(λ) = min_k [ F_k(λ) + C_2k(λ) ] − 2 Σ λ_i,
///
/// F_k the lightest forest of n − k edges under d_ij + λ_i + λ_j (the minimum spanning tree less its
/// k − 1 heaviest edges, a matroid basis even for negative weights) and C_2k the 2k smallest of
/// d_0i + λ_i with each waypoint counted at most twice (a one-waypoint route uses its depot edge
/// twice). Subgradient steps (Polyak's rule toward `upper`, a known total, along the subgradient
/// deflected by half the previous direction, the step factor halved after 20 iterations without
/// progress, each halving back at the best multipliers so far) raise it; the best value is kept. Distances are
/// symmetrised by min(d_ij, d_ji), which keeps the bound valid for asymmetric matrices.
/// Deterministic for its arguments; `deadline` is a safety net only. O(n²) per iteration.
pub fn lagrangian(
    inst: &Instance,
    allow_empty: bool,
    upper: Option<f64>,
    max_iters: usize,
    deadline: std::time::Instant,
) -> Lagrangian {
    let n = inst.n();
    let m = inst.fleet.uavs.max(1);
    if n == 0 {
        return Lagrangian { value: 0.0, iterations: 0, degrees_met: true };
    }
    let k_hi = m.min(n);
    let k_lo = if allow_empty { min_uavs_mst(inst).clamp(1, k_hi) } else { k_hi };
    let w = |i: usize, j: usize| inst.d(i, j).min(inst.d(j, i));
    let mut lambda = vec![0.0; n + 1];
    let mut best = Lagrangian { value: f64::NEG_INFINITY, iterations: 0, degrees_met: false };
    let mut mu = 2.0;
    let mut since_best = 0;
    // the previous direction, for Camerini–Fratta–Maffioli deflection (damps the zig-zag)
    let mut dir = vec![0.0; n + 1];
    let mut best_lambda = lambda.clone();
    for it in 0..max_iters.max(1) {
        if it > 0 && std::time::Instant::now() >= deadline {
            break;
        }
        let (value, deg) = relaxed(n, k_lo, k_hi, &lambda, &w);
        best.iterations = it + 1;
        let raw2: f64 = (1..=n).map(|i| (deg[i] as f64 - 2.0).powi(2)).sum();
        for i in 1..=n {
            dir[i] = (deg[i] as f64 - 2.0) + 0.5 * dir[i];
        }
        let norm2: f64 = if raw2 == 0.0 { 0.0 } else { dir[1..].iter().map(|g| g * g).sum() };
        if value > best.value + 1e-9 * value.abs().max(1.0) {
            best.value = value;
            best.degrees_met = raw2 == 0.0;
            since_best = 0;
            best_lambda.clone_from(&lambda);
        } else {
            since_best += 1;
            if since_best >= 20 {
                // the steps were too long: halve them and go back to the best multipliers (without
                // this, the first steps from λ = 0 threw the multipliers far off and the halved steps
                // never found their way back: the bound stayed at its λ = 0 value on the scale grids)
                mu *= 0.5;
                since_best = 0;
                lambda.clone_from(&best_lambda);
                dir.iter_mut().for_each(|d| *d = 0.0);
                continue;
            }
        }
        if norm2 == 0.0 || mu < 1e-6 {
            break;
        }
        let target = upper.filter(|u| *u > best.value).unwrap_or(best.value.abs().max(1.0) * 1.05);
        let t = mu * (target - value).max(1e-9 * target.abs()) / norm2;
        for i in 1..=n {
            lambda[i] += t * dir[i];
        }
    }
    best.value = best.value.max(0.0);
    best
}

/// The minimum spanning tree over the waypoints 1..=n under `cost` (Prim, O(n²), from waypoint 1),
/// as edges (cost, parent, child) sorted heaviest first (ties by the nodes, so deterministic).
pub(crate) fn spanning_tree_heaviest_first(n: usize, cost: impl Fn(usize, usize) -> f64) -> Vec<(f64, usize, usize)> {
    let mut in_tree = vec![false; n + 1];
    let mut key = vec![f64::INFINITY; n + 1];
    let mut parent = vec![0usize; n + 1];
    if n >= 1 {
        key[1] = 0.0;
    }
    let mut edges: Vec<(f64, usize, usize)> = Vec::with_capacity(n);
    for _ in 0..n {
        let mut u = 0;
        let mut bu = f64::INFINITY;
        for v in 1..=n {
            if !in_tree[v] && key[v] < bu {
                bu = key[v];
                u = v;
            }
        }
        if u == 0 {
            break;
        }
        in_tree[u] = true;
        if parent[u] != 0 {
            edges.push((bu, parent[u], u));
        }
        for v in 1..=n {
            if !in_tree[v] {
                let c = cost(u, v);
                if c < key[v] {
                    key[v] = c;
                    parent[v] = u;
                }
            }
        }
    }
    edges.sort_by(|a, b| b.0.total_cmp(&a.0).then(a.1.cmp(&b.1)).then(a.2.cmp(&b.2)));
    edges
}

/// The relaxation at multipliers `lambda`: its value L(λ) and every waypoint's degree in its
/// optimum (forest edges plus depot edge ends).
fn relaxed(n: usize, k_lo: usize, k_hi: usize, lambda: &[f64], w: &impl Fn(usize, usize) -> f64) -> (f64, Vec<usize>) {
    // Prim over the waypoints 1..=n under d_ij + λ_i + λ_j; heaviest edges first: F_k drops the
    // first k − 1
    let edges = spanning_tree_heaviest_first(n, |u, v| w(u, v) + lambda[u] + lambda[v]);
    let tree: f64 = edges.iter().map(|e| e.0).sum();
    // depot edge ends, cheapest first, each waypoint twice
    let mut depot: Vec<(f64, usize)> = (1..=n).map(|i| (w(0, i) + lambda[i], i)).collect();
    depot.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
    let ends: Vec<(f64, usize)> = depot.iter().flat_map(|&e| [e, e]).collect();
    let mut best: Option<(f64, usize)> = None;
    for k in k_lo..=k_hi {
        let dropped: f64 = edges.iter().take(k - 1).map(|e| e.0).sum();
        let c: f64 = ends.iter().take(2 * k).map(|e| e.0).sum();
        let v = tree - dropped + c;
        if best.is_none_or(|b| v < b.0) {
            best = Some((v, k));
        }
    }
    let (v, k) = best.unwrap_or((0.0, k_lo));
    let mut deg = vec![0usize; n + 1];
    for &(_, a, b) in edges.iter().skip(k - 1) {
        deg[a] += 1;
        deg[b] += 1;
    }
    for &(_, i) in ends.iter().take(2 * k) {
        deg[i] += 1;
    }
    let penalty: f64 = lambda[1..].iter().sum();
    (v - 2.0 * penalty, deg)
}
