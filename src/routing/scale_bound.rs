//! A Lagrangian bound for large instances that sees the route bound D: the forest bound of
//! [`super::bounds::lagrangian`] with nested depot cuts ("radial" cuts) relaxed beside the degrees.
//!
//! Rank the waypoints by ρ_j = min(sp(0, j), sp(j, 0)), their shortest-path distance from the depot
//! (Dijkstra on the matrix as given; no triangle inequality assumed), and let A_t be the depot with
//! the t nearest waypoints, B_t the other n − t. Every route that visits B_t leaves and re-enters
//! A_t, so the route set has at least 2 N_t edges across the cut (A_t, B_t), N_t any lower bound on
//! the number of routes that visit B_t. A route visiting q waypoints of B_t is at least
//! 2 s_t + (q − 1) δ_t long (s_t = min_{B_t} ρ, δ_t = the least length of an edge into a waypoint of
//! B_t from another waypoint: the route reaches its first B_t waypoint from the depot, returns
//! from its last, and enters every other one by an edge), so within D it visits at most q_t = ⌊(D − 2 s_t) / δ_t⌋ + 1 and
//! N_t = ⌈|B_t| / q_t⌉.
//!
//! Relaxing the cut constraints x(δ(A_t)) ≥ 2 N_t with multipliers g_t ≥ 0 beside the degree
//! multipliers λ turns every edge weight into w_ij + λ_i + λ_j − |φ_i − φ_j|, φ the potential
//! φ_i = Σ_{t < rank i} g_t (φ_0 = 0), and adds 2 Σ_t g_t N_t: with g = 0 this is the forest bound
//! exactly. The relaxed problem is the same forest plus 2k depot edge ends (valid for any weights,
//! negative too), so every (λ, g ≥ 0) gives a valid bound on the total length of routes within D.
//! Where D binds, the cuts near the depot are crossed by many routes while the forest attaches only
//! its 2k depot ends there: the potential prices that deadheading in.

use std::time::Instant;

use super::{Instance, bounds, tol};

/// Up to this many waypoints the weights are copied in rank order for the subgradient loop.
const COPY_MAX: usize = 2048;

/// The outcome of [`radial_lagrangian`].
#[derive(Debug, Clone, PartialEq)]
pub struct RadialBound {
    /// The best bound found on the total length, metres.
    pub value: f64,
    /// Subgradient iterations done.
    pub iterations: usize,
    /// The value at the first iteration: the plain forest bound at λ = 0, g = 0 (when not started
    /// from an earlier run's multipliers), metres.
    pub first_value: f64,
    /// The largest N_t: the most routes some cut must see.
    pub max_routes_needed: usize,
    /// The fewest routes the relaxation considered (⌈MST / route bound⌉, or min(m, n) without
    /// empty routes).
    pub min_routes: usize,
    pub seconds: f64,
}

/// The nested cuts of `inst` for route bound `route_bound`: the waypoints in rank order (nearest
/// the depot first) and N_t for t = 0..n (N_t for the cut after the first t waypoints).
pub(crate) fn radial_cuts(inst: &Instance, route_bound: f64) -> (Vec<usize>, Vec<f64>) {
    let n = inst.n();
    let from = dijkstra(inst, false);
    let to = dijkstra(inst, true);
    let rho: Vec<f64> = (0..=n).map(|j| from[j].min(to[j])).collect();
    let mut order: Vec<usize> = (1..=n).collect();
    order.sort_by(|&a, &b| rho[a].total_cmp(&rho[b]).then(a.cmp(&b)));
    // least edge into each waypoint from another waypoint
    let nn_in: Vec<f64> =
        (0..=n)
            .map(|j| {
                if j == 0 {
                    0.0
                } else {
                    (1..=n).filter(|&k| k != j).map(|k| inst.d(k, j)).fold(f64::INFINITY, f64::min)
                }
            })
            .collect();
    let cap = route_bound * (1.0 + tol::LENGTH_REL);
    let mut need = vec![0.0; n];
    // suffix minima over ranks t..n-1 (B_t = order[t..])
    let mut delta = f64::INFINITY;
    for t in (0..n).rev() {
        let j = order[t];
        delta = delta.min(nn_in[j]);
        let s = rho[j]; // order is by rho, so the least rho of B_t is at rank t
        let size = (n - t) as f64;
        let room = cap - 2.0 * s;
        let q = if room < 0.0 {
            1.0 // out of reach: the precheck reports it; one route at least
        } else if delta.is_finite() && delta > 0.0 {
            (room / delta * (1.0 + 1e-9)).floor() + 1.0
        } else {
            size
        };
        need[t] = ((size / q) * (1.0 - tol::CEIL_REL)).ceil().max(1.0);
    }
    (order, need)
}

/// Shortest-path distances from the depot (or, with `reverse`, to it) over the full matrix.
fn dijkstra(inst: &Instance, reverse: bool) -> Vec<f64> {
    let size = inst.n() + 1;
    let mut dist = vec![f64::INFINITY; size];
    let mut done = vec![false; size];
    dist[0] = 0.0;
    for _ in 0..size {
        let mut u = usize::MAX;
        let mut bu = f64::INFINITY;
        for v in 0..size {
            if !done[v] && dist[v] < bu {
                bu = dist[v];
                u = v;
            }
        }
        if u == usize::MAX {
            break;
        }
        done[u] = true;
        for v in 0..size {
            if !done[v] {
                let c = bu + if reverse { inst.d(v, u) } else { inst.d(u, v) };
                if c < dist[v] {
                    dist[v] = c;
                }
            }
        }
    }
    dist
}

/// The bound on the total length of at most m routes within `route_bound` from the depot (k between
/// ⌈MST / D⌉, or m without empty routes, and m), by subgradient on (λ, g) as in
/// [`bounds::lagrangian`]: Polyak steps toward `upper`, deflection, the step factor halved after 20
/// iterations without progress. At most `max_iters` iterations and until `deadline`, or until the
/// bound exceeds `stop_above`. O(n²) each.
pub fn radial_lagrangian(
    inst: &Instance,
    allow_empty: bool,
    route_bound: f64,
    upper: Option<f64>,
    stop_above: Option<f64>,
    max_iters: usize,
    deadline: Instant,
) -> RadialBound {
    radial_lagrangian_rule(inst, allow_empty, route_bound, upper, stop_above, max_iters, deadline, &StepRule::default())
}

/// The subgradient's step rule: Polyak steps μ (target − value) / ‖d‖² along the direction d (the
/// subgradient plus `deflection` times the previous direction), μ from `mu0`, halved after
/// `patience` iterations without a better value (back at the best multipliers with `reset`); the
/// cut multipliers g move `g_weight` times as
/// far as the degree multipliers λ per unit of their subgradient (‖d‖² weighs them alike).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepRule {
    pub mu0: f64,
    pub patience: usize,
    pub deflection: f64,
    pub g_weight: f64,
    /// Each halving goes back to the best multipliers so far (as bounds::lagrangian does; off in
    /// both rules here: measured no better for the radial bound, benches/README.md).
    pub reset: bool,
}

impl Default for StepRule {
    /// The rule of the min-sum bound (and of the min-max probes before issue 16's item 1).
    fn default() -> Self {
        StepRule { mu0: 2.0, patience: 20, deflection: 0.5, g_weight: 1.0, reset: false }
    }
}

impl StepRule {
    /// The min-max probes' rule (measured at n = 729, benches/README.md): the cut multipliers at a
    /// tenth of the degree multipliers' step, deflection 0.8, patience 50.
    pub fn minmax() -> Self {
        StepRule { mu0: 2.0, patience: 50, deflection: 0.8, g_weight: 0.1, reset: false }
    }
}

/// [`radial_lagrangian`] with step rule `rule`.
#[allow(clippy::too_many_arguments)]
pub fn radial_lagrangian_rule(
    inst: &Instance,
    allow_empty: bool,
    route_bound: f64,
    upper: Option<f64>,
    stop_above: Option<f64>,
    max_iters: usize,
    deadline: Instant,
    rule: &StepRule,
) -> RadialBound {
    radial_from(inst, allow_empty, route_bound, upper, stop_above, max_iters, deadline, &mut None, COPY_MAX, rule, 0.0)
}

/// Multipliers (λ by rank, g by cut) to start a run from: the best of an earlier run at another
/// route bound (the ranks do not depend on it).
#[derive(Debug, Clone, Default)]
struct Multipliers {
    lambda: Vec<f64>,
    g: Vec<f64>,
}

/// [`radial_lagrangian`] from `warm`'s multipliers when given; the best multipliers are left there.
/// The weights are copied up to `copy_max` waypoints.
#[allow(clippy::too_many_arguments)]
fn radial_from(
    inst: &Instance,
    allow_empty: bool,
    route_bound: f64,
    upper: Option<f64>,
    stop_above: Option<f64>,
    max_iters: usize,
    deadline: Instant,
    warm: &mut Option<Multipliers>,
    copy_max: usize,
    rule: &StepRule,
    credit: f64,
) -> RadialBound {
    let t0 = Instant::now();
    let n = inst.n();
    let m = inst.fleet.uavs.max(1);
    if n == 0 {
        return RadialBound {
            value: 0.0,
            iterations: 0,
            first_value: 0.0,
            max_routes_needed: 0,
            min_routes: 0,
            seconds: 0.0,
        };
    }
    let k_hi = m.min(n);
    let k_lo = if allow_empty {
        let mst = bounds::mst_length(inst);
        (((mst / route_bound) * (1.0 - tol::CEIL_REL)).ceil() as usize).clamp(1, k_hi)
    } else {
        k_hi
    };
    let (order, need) = radial_cuts(inst, route_bound);
    let mut rank = vec![0usize; n + 1];
    for (t, &j) in order.iter().enumerate() {
        rank[j] = t + 1;
    }
    let max_need = need.iter().fold(0.0f64, |a, &b| a.max(b)) as usize;
    // nodes are ranks from here on (0 the depot); up to COPY_MAX waypoints the symmetrised weights
    // are copied in rank order (local lookups, 34 MB at the cap), above it read from the instance
    let size = n + 1;
    let node: Vec<usize> = std::iter::once(0).chain(order.iter().copied()).collect();
    let copy: Vec<f64> = if n <= copy_max {
        let mut w = vec![0.0f64; size * size];
        for a in 0..size {
            for b in 0..size {
                let (i, j) = (node[a], node[b]);
                w[a * size + b] = inst.d(i, j).min(inst.d(j, i));
            }
        }
        w
    } else {
        Vec::new()
    };
    let w = |a: usize, b: usize| {
        if copy.is_empty() {
            let (i, j) = (node[a], node[b]);
            inst.d(i, j).min(inst.d(j, i))
        } else {
            copy[a * size + b]
        }
    };
    // from here on nodes are ranks 0..=n (0 the depot)
    // g_t for cut t (A_t = ranks 0..=t)
    let (mut lambda, mut g) = match warm.take() {
        Some(w) if w.lambda.len() == size && w.g.len() == n => (w.lambda, w.g),
        _ => (vec![0.0; size], vec![0.0; n]),
    };
    let mut best_mult = Multipliers { lambda: lambda.clone(), g: g.clone() };
    let mut dir_l = vec![0.0; size];
    let mut dir_g = vec![0.0; n];
    let mut best = f64::NEG_INFINITY;
    let mut first_value = f64::NAN;
    let mut mu = rule.mu0;
    let mut since_best = 0;
    let mut iterations = 0;
    let mut phi = vec![0.0; size];
    let mut cross = vec![0i64; n + 1];
    for it in 0..max_iters.max(1) {
        if it > 0 && Instant::now() >= deadline {
            break;
        }
        iterations = it + 1;
        for r in 1..=n {
            phi[r] = phi[r - 1] + g[r - 1];
        }
        let (forest, deg, edges) = relaxed(n, k_lo, k_hi, &lambda, &phi, credit, &w);
        let cut_term: f64 = 2.0 * g.iter().zip(&need).map(|(a, b)| a * b).sum::<f64>();
        let value = forest - 2.0 * lambda[1..].iter().sum::<f64>() + cut_term;
        if it == 0 {
            first_value = value;
        }
        // crossings of every cut by the relaxation's edges (depot ends included)
        cross.iter_mut().for_each(|c| *c = 0);
        for &(a, b) in &edges {
            let (lo, hi) = if a < b { (a, b) } else { (b, a) };
            cross[lo] += 1;
            cross[hi] -= 1;
        }
        let mut run = 0i64;
        let mut sub_g = vec![0.0; n];
        for t in 0..n {
            run += cross[t];
            sub_g[t] = 2.0 * need[t] - run as f64;
        }
        let raw_l: f64 = (1..=n).map(|i| (deg[i] as f64 - 2.0).powi(2)).sum();
        for i in 1..=n {
            dir_l[i] = (deg[i] as f64 - 2.0) + rule.deflection * dir_l[i];
        }
        let mut raw_g = 0.0;
        for t in 0..n {
            // a multiplier at 0 with a negative subgradient stays at 0: no direction there
            let s = if g[t] <= 0.0 && sub_g[t] < 0.0 { 0.0 } else { sub_g[t] };
            raw_g += s * s;
            dir_g[t] = s + rule.deflection * dir_g[t];
        }
        if value > best + 1e-9 * value.abs().max(1.0) {
            best = value;
            since_best = 0;
            best_mult.lambda.clone_from(&lambda);
            best_mult.g.clone_from(&g);
            if stop_above.is_some_and(|s| best > s) {
                break;
            }
        } else {
            since_best += 1;
            if since_best >= rule.patience {
                mu *= 0.5;
                since_best = 0;
                if rule.reset {
                    lambda.clone_from(&best_mult.lambda);
                    g.clone_from(&best_mult.g);
                    dir_l.iter_mut().for_each(|d| *d = 0.0);
                    dir_g.iter_mut().for_each(|d| *d = 0.0);
                    continue;
                }
            }
        }
        if raw_l + raw_g == 0.0 || mu < 1e-6 {
            break;
        }
        let norm2: f64 =
            dir_l[1..].iter().map(|v| v * v).sum::<f64>() + rule.g_weight * dir_g.iter().map(|v| v * v).sum::<f64>();
        let target = upper.filter(|u| *u > best).unwrap_or(best.abs().max(1.0) * 1.05);
        let step = mu * (target - value).max(1e-9 * target.abs()) / norm2.max(1e-12);
        for i in 1..=n {
            lambda[i] += step * dir_l[i];
        }
        for t in 0..n {
            g[t] = (g[t] + rule.g_weight * step * dir_g[t]).max(0.0);
        }
    }
    *warm = Some(best_mult);
    RadialBound {
        value: best.max(0.0),
        iterations,
        first_value,
        max_routes_needed: max_need,
        min_routes: k_lo,
        seconds: t0.elapsed().as_secs_f64(),
    }
}

/// The relaxation at (λ, φ) over rank-ordered nodes: the forest of n − k edges plus 2k depot ends
/// under w_ab + λ_a + λ_b − |φ_a − φ_b| (depot ends w_0a + λ_a − φ_a), the best k; its value
/// (without the constants), every waypoint's degree and the chosen edges (depot ends as (0, a)).
fn relaxed(
    n: usize,
    k_lo: usize,
    k_hi: usize,
    lambda: &[f64],
    phi: &[f64],
    credit: f64,
    w: &impl Fn(usize, usize) -> f64,
) -> (f64, Vec<usize>, Vec<(usize, usize)>) {
    let tree_edges =
        bounds::spanning_tree_heaviest_first(n, |u, v| w(u, v) + lambda[u] + lambda[v] - (phi[u] - phi[v]).abs());
    let tree: f64 = tree_edges.iter().map(|e| e.0).sum();
    let mut depot: Vec<(f64, usize)> = (1..=n).map(|a| (w(0, a) + lambda[a] - phi[a], a)).collect();
    depot.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
    let mut best: Option<(f64, usize)> = None;
    let mut dropped = 0.0;
    for k in 1..=k_hi {
        if k > 1 {
            dropped += tree_edges.get(k - 2).map_or(0.0, |e| e.0);
        }
        if k < k_lo {
            continue;
        }
        // the 2k cheapest depot ends, each waypoint twice: the k cheapest waypoints, doubled
        let c: f64 = 2.0 * depot.iter().take(k).map(|e| e.0).sum::<f64>();
        let v = tree - dropped + c + credit * (k_hi - k) as f64;
        if best.is_none_or(|b| v < b.0) {
            best = Some((v, k));
        }
    }
    let (v, k) = best.unwrap_or((0.0, k_lo));
    let mut deg = vec![0usize; n + 1];
    let mut edges = Vec::with_capacity(n + k);
    for &(_, a, b) in tree_edges.iter().skip(k - 1) {
        deg[a] += 1;
        deg[b] += 1;
        edges.push((a, b));
    }
    for &(_, a) in depot.iter().take(k) {
        deg[a] += 2;
        edges.push((0, a));
        edges.push((0, a));
    }
    (v, deg, edges)
}

/// The outcome of [`minmax_bound`].
#[derive(Debug, Clone, PartialEq)]
pub struct MinmaxRadial {
    /// A valid lower bound on the longest route L*.
    pub value: f64,
    /// The route bounds v tried, each with its bound on the total of routes ≤ v.
    pub probes: Vec<(f64, f64)>,
    pub seconds: f64,
}

/// A lower bound on the longest route from the radial relaxation at route bounds v ≤ D, by
/// [`minmax_bound_with`] with the default step rule ([`StepRule::minmax`]) and the route credit.
pub fn minmax_bound(
    inst: &Instance,
    allow_empty: bool,
    lo: f64,
    hi: f64,
    iters: usize,
    deadline: Instant,
) -> MinmaxRadial {
    minmax_bound_with(inst, allow_empty, lo, hi, iters, deadline, &StepRule::minmax(), true)
}

/// A lower bound on the longest route L* from the radial relaxation at route bounds v ≤ D. If
/// every route were ≤ v, a route set with k non-empty routes (k between ⌈MST / v⌉ and
/// K = min(m, n)) would total at most k·v and at least R_k(v), the relaxation restricted to k
/// routes. With `credit`, each probe raises R(v) = min_k [R_k(v) + (K − k)·v] (every route left
/// empty credited v) and v is infeasible when R(v) > K·v: the test of min_k [R_k(v) − k·v] > 0,
/// at least as strong as B(v) = min_k R_k(v) > K·v without it, since k·v ≤ K·v. When a probe
/// fails, L* ≥ min over k of (R(v) − (K − k)·c) / k (c the credit, 0 or v) still holds if L* ≤ v,
/// so L* ≥ min(v, that). Bisection on v in [lo, hi] for the largest v that fails (each probe
/// starts from the previous probe's best multipliers, steps toward K·v and stops as soon as it
/// exceeds it), `iters` iterations per probe, until `deadline`; `lo` (a bound already known) is
/// returned when no probe beats it.
#[allow(clippy::too_many_arguments)]
pub fn minmax_bound_with(
    inst: &Instance,
    allow_empty: bool,
    lo: f64,
    hi: f64,
    iters: usize,
    deadline: Instant,
    rule: &StepRule,
    credit: bool,
) -> MinmaxRadial {
    let t0 = Instant::now();
    let km = inst.fleet.uavs.max(1).min(inst.n().max(1)) as f64;
    let d_max = inst.fleet.route_bound_m;
    let mut best = lo;
    let (mut a, mut b) = (lo, hi.min(d_max));
    let mut probes = Vec::new();
    // the first probe at the top: B(D) / m is the min-sum bound divided
    let mut v = b;
    let mut warm = None;
    while Instant::now() < deadline && inst.n() > 0 && b > a {
        let target = km * v;
        let c = if credit { v } else { 0.0 };
        // Polyak steps toward just above K·v, the value that decides the probe
        let stop = target * (1.0 + 1e-9);
        let r = radial_from(
            inst,
            allow_empty,
            v,
            Some(target * 1.001),
            Some(stop),
            iters,
            deadline,
            &mut warm,
            COPY_MAX,
            rule,
            c,
        );
        probes.push((v, r.value));
        let k_lo = r.min_routes.max(1) as f64;
        let fallback = if r.value >= km * c { r.value / km } else { c + (r.value - km * c) / k_lo };
        best = best.max(v.min(fallback));
        if r.value > target * (1.0 + 1e-9) {
            a = v;
        } else {
            b = v;
        }
        a = a.max(best);
        if b - a <= 1e-3 * b {
            break;
        }
        v = 0.5 * (a + b);
    }
    MinmaxRadial { value: best, probes, seconds: t0.elapsed().as_secs_f64() }
}

/// One min-max probe at route bound `v` from cold multipliers (for measurements): R(v) as in
/// [`minmax_bound_with`], with or without the route credit, stepping toward K·v.
#[allow(clippy::too_many_arguments)]
pub fn minmax_probe(
    inst: &Instance,
    allow_empty: bool,
    v: f64,
    iters: usize,
    deadline: Instant,
    rule: &StepRule,
    credit: bool,
) -> RadialBound {
    let km = inst.fleet.uavs.max(1).min(inst.n().max(1)) as f64;
    let c = if credit { v } else { 0.0 };
    radial_from(inst, allow_empty, v, Some(km * v * 1.001), None, iters, deadline, &mut None, COPY_MAX, rule, c)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::Path;

    /// Measurements on the scale bench's instances (results/bench/scale/, written by
    /// scripts/bench_scale.py): `cargo test --lib scale_bound::tests::measure -- --ignored --nocapture`.
    #[test]
    #[ignore]
    fn measure() {
        for (name, best) in [("scale306", 47106.0), ("scale729", 114609.8), ("scale1024", 162144.0)] {
            let p = format!("results/bench/scale/{name}.instance.json");
            if !Path::new(&p).exists() {
                continue;
            }
            let inst = Instance::load_json(Path::new(&p)).unwrap();
            let far = Instant::now() + std::time::Duration::from_secs(120);
            let t = Instant::now();
            let lag = bounds::lagrangian(&inst, true, Some(best), 3000, far);
            let t_lag = t.elapsed().as_secs_f64();
            for iters in [1000, 3000] {
                let r = radial_lagrangian(&inst, true, inst.fleet.route_bound_m, Some(best), None, iters, far);
                println!(
                    "{name}: best {best} forest {:.1} ({t_lag:.1} s) radial[{iters}] {:.1} gap {:.4} (first {:.1}, {} its, {:.1} s, max N_t {})",
                    lag.value,
                    r.value,
                    1.0 - r.value / best,
                    r.first_value,
                    r.iterations,
                    r.seconds,
                    r.max_routes_needed
                );
            }
        }
    }

    /// The weights read from the instance (above COPY_MAX) give the same bound as the copy.
    #[test]
    fn copied_and_direct_weights_agree() {
        let inst = super::super::generate::random_instance(40, 2000.0, 3, 1e9, 5).unwrap();
        let (_, frt) = bounds::farthest_round_trip(&inst);
        let d = 1.6 * frt;
        let far = Instant::now() + std::time::Duration::from_secs(60);
        let a = radial_from(&inst, true, d, None, None, 300, far, &mut None, COPY_MAX, &StepRule::default(), 0.0);
        let b = radial_from(&inst, true, d, None, None, 300, far, &mut None, 0, &StepRule::default(), 0.0);
        assert_eq!(a.value, b.value);
        assert_eq!(a.iterations, b.iterations);
    }

    /// Min-max: the bisection on v at the scale instances, `MM_ITERS` (a comma-separated list,
    /// 300 by default) subgradient iterations per probe, 120 s each at most.
    #[test]
    #[ignore]
    fn measure_minmax() {
        for (name, best) in [("scale306", 7940.7), ("scale729", 10506.3), ("scale1024", 12254.8)] {
            let p = format!("results/bench/scale/{name}.instance.json");
            if !Path::new(&p).exists() {
                continue;
            }
            let inst = Instance::load_json(Path::new(&p)).unwrap();
            let (_, frt) = bounds::farthest_round_trip(&inst);
            let iters_env: Vec<usize> = std::env::var("MM_ITERS")
                .map(|s| s.split(',').filter_map(|x| x.parse().ok()).collect())
                .unwrap_or_else(|_| vec![300]);
            for iters in iters_env {
                let far = Instant::now() + std::time::Duration::from_secs(120);
                let r = minmax_bound(&inst, true, frt, best, iters, far);
                println!(
                    "{name}: best {best} frt {frt:.1} radial-minmax[{iters}] {:.1} gap {:.4} ({:.1} s) probes {:?}",
                    r.value,
                    1.0 - r.value / best,
                    r.seconds,
                    r.probes.iter().map(|p| (p.0.round(), p.1.round())).collect::<Vec<_>>()
                );
            }
        }
    }

    /// Candidates (a) and (b) at n = 306: the two-commodity LP on all arcs (HiGHS IPM, crossover
    /// off) and the column-generation bound of [`super::super::colgen`] for min-max.
    #[test]
    #[ignore]
    fn measure_lp_colgen() {
        let inst = Instance::load_json(Path::new("results/bench/scale/scale306.instance.json")).unwrap();
        let lag = bounds::lagrangian(&inst, true, None, 3000, Instant::now() + std::time::Duration::from_secs(60));
        let min_routes = ((lag.value / inst.fleet.route_bound_m) * (1.0 - tol::CEIL_REL)).ceil() as usize;
        for k in [Some(12usize), None] {
            let edges = k.map(|k| std::sync::Arc::new(super::super::milp::EdgeSet::nearest(&inst, k, &[])));
            let o = super::super::milp::TwoIndexOpts::lp(inst.fleet.route_bound_m, min_routes, edges);
            let (pb, built) = super::super::milp::build_two_commodity(&inst, &o);
            let t = Instant::now();
            let mut model = pb.optimise(highs::Sense::Minimise);
            model.set_option("output_flag", false);
            model.set_option("solver", "ipm");
            model.set_option("run_crossover", "off");
            model.set_option("time_limit", 300.0);
            model.set_option("threads", 1);
            let solved = model.solve();
            println!(
                "scale306 two-commodity LP (kNN {k:?}): {:?} value {:.1} in {:.1} s, {} cols {} rows",
                solved.status(),
                solved.objective_value(),
                t.elapsed().as_secs_f64(),
                built.size.cols,
                built.size.rows
            );
        }
        let (_, frt) = bounds::farthest_round_trip(&inst);
        let t = Instant::now();
        let cg = super::super::colgen::lower_bound(
            &inst,
            frt.max(lag.value / inst.fleet.uavs as f64),
            7940.7,
            &[],
            &super::super::colgen::ColgenOpts::default(),
            Instant::now() + std::time::Duration::from_secs(60),
        );
        println!(
            "scale306 colgen min-max bound {:.1} in {:.1} s, steps {:?}",
            cg.bound,
            t.elapsed().as_secs_f64(),
            cg.steps.iter().map(|s| (s.route_bound.round(), s.verdict, s.iterations, s.columns)).collect::<Vec<_>>()
        );
    }
}
