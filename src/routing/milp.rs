//! The MILP formulations, built sparsely row by row (`highs::RowProblem`), and the HiGHS run.
//!
//! Distances d_ij come from the instance's matrix; the paper's d_ijk carries a vehicle index that
//! identical UAVs do not need (PAPER-NOTES), so d_ijk = d_ij here.

use std::path::{Path, PathBuf};
use std::sync::{Mutex, OnceLock};
use std::time::Instant;

use highs::{Col, HighsModelStatus, HighsSolutionStatus, RowProblem, Sense};

use super::result::{ModelSize, TrajectoryPoint};
use super::{Instance, Objective, SolveStatus, tol};
use crate::{Error, Result};

/// What a built model's columns mean.
pub(crate) struct Built {
    pub size: ModelSize,
    /// (vehicle k (0-based; always 0 for the two-index model), tail i, head j, x column, y column).
    /// Nodes are the model's own: for the paper model the end depot is n + 1.
    pub arcs: Vec<(usize, usize, usize, Col, Col)>,
    /// The min-max variable z (paper) / L (two-index).
    pub z: Option<Col>,
    /// Index of the end depot in the model's node numbering (n + 1 for the paper model, 0 for the
    /// two-index one).
    pub end: usize,
    /// Vehicles in the model (m for the paper model, 1 for the two-index one).
    pub vehicles: usize,
    /// The two-commodity model: each edge {i, j} appears twice in `arcs`, (i, j) and (j, i), with
    /// one shared x column and the flow column of that direction; the value is the route bound R
    /// (f_ij + f_ji = (R + d_ij) x_ij).
    pub undirected: Option<f64>,
}

/// Counts as columns and rows are added, so the model size can be reported.
struct Rows {
    pb: RowProblem,
    size: ModelSize,
    /// LP relaxation: "binary" columns become continuous in [0, 1].
    relax: bool,
    /// The model's data as handed to HiGHS, when kept (for a dual bound from any duals).
    record: Option<LpData>,
}

/// A model's costs, bounds and matrix, column j and row r numbered as HiGHS numbers them.
#[derive(Debug, Clone, Default)]
pub(crate) struct LpData {
    pub cost: Vec<f64>,
    pub col_lo: Vec<f64>,
    pub col_hi: Vec<f64>,
    pub row_lo: Vec<f64>,
    pub row_hi: Vec<f64>,
    /// (row, column, coefficient)
    pub entries: Vec<(u32, u32, f64)>,
}

impl Rows {
    fn new() -> Self {
        Rows { pb: RowProblem::new(), size: ModelSize::default(), relax: false, record: None }
    }
    fn note_col(&mut self, cost: f64, lo: f64, hi: f64) {
        if let Some(d) = self.record.as_mut() {
            d.cost.push(cost);
            d.col_lo.push(lo);
            d.col_hi.push(hi);
        }
    }
    fn binary(&mut self, cost: f64) -> Col {
        self.size.cols += 1;
        self.note_col(cost, 0.0, 1.0);
        if self.relax {
            return self.pb.add_column(cost, 0.0..=1.0);
        }
        self.size.integer_cols += 1;
        self.pb.add_integer_column(cost, 0.0..=1.0)
    }
    fn cont(&mut self, cost: f64, lo: f64, hi: f64) -> Col {
        self.size.cols += 1;
        self.note_col(cost, lo, hi);
        self.pb.add_column(cost, lo..=hi)
    }
    /// Adds a row and returns its index.
    fn row(&mut self, lo: f64, hi: f64, terms: &[(Col, f64)]) -> usize {
        let r = self.size.rows;
        if let Some(d) = self.record.as_mut() {
            d.row_lo.push(lo);
            d.row_hi.push(hi);
            d.entries.extend(terms.iter().map(|&(c, a)| (r as u32, c.index() as u32, a)));
        }
        self.size.rows += 1;
        self.size.nonzeros += terms.len();
        self.pb.add_row(lo..=hi, terms);
        r
    }
}

const INF: f64 = f64::INFINITY;

/// The paper's three-index model (eqs 30–40 for min-sum; 41–52 for min-max), with the errata of
/// PAPER-NOTES fixed:
///
/// * **Arc set.** The paper's A = {(i, j) : i ≠ j} over N = {0, …, n+1}. No arc enters the start
///   depot 0 or leaves the end depot n+1 (they would only allow depot loops the flow equations then
///   mis-handle). The arc 0 → n+1 (a UAV that stays home) is in the paper's A; it is kept when
///   `allow_empty_routes` and dropped otherwise (then every UAV must visit a waypoint).
/// * **g5 (eq. 35/47), distance-flow conservation**, is written for all i ∈ N; at the end depot
///   n+1 it would force the inflow of distance to zero. It is imposed for i ∈ N \ {n+1} (at i = 0
///   it repeats g6, and is kept as written).
/// * **g8** (y_i,n+1,k ≤ D x_i,n+1,k) is missing from the min-max list (41–52); it is still needed
///   and is imposed for both objectives (it coincides with g7 at j = n+1 since d_{n+1,n+1} = 0).
/// * **d_ijk = d_ij** for identical UAVs; **d_{i,n+1} = d_{i0}** (same place).
/// * The min-max objective uses z with ḡ10: Σ_ij d_ij x_ijk ≤ z for every k.
///
/// With `symmetry`, route lengths are ordered: Σ d x_k ≥ Σ d x_{k+1} (a UAV permutation never
/// changes a solution's value, so this removes m! − 1 copies of each without cutting the optimum).
pub(crate) fn build_paper(inst: &Instance, obj: Objective, allow_empty: bool, symmetry: bool) -> (RowProblem, Built) {
    let n = inst.n();
    let m = inst.fleet.uavs;
    let end = n + 1;
    let dmax = inst.fleet.route_bound_m;
    let dd = |i: usize, j: usize| inst.d(if i == end { 0 } else { i }, if j == end { 0 } else { j });
    let mut r = Rows::new();
    let mut arcs = Vec::new();
    // arcs: tails 0..=n, heads 1..=n+1, i ≠ j, 0 → n+1 only with empty routes allowed
    let mut arc_list = Vec::new();
    for i in 0..=n {
        for j in 1..=end {
            if i == j || (i == 0 && j == end && !allow_empty) {
                continue;
            }
            arc_list.push((i, j));
        }
    }
    let min_sum = obj == Objective::MinSum;
    for k in 0..m {
        for &(i, j) in &arc_list {
            let x = r.binary(if min_sum { dd(i, j) } else { 0.0 });
            let y = r.cont(0.0, 0.0, INF);
            arcs.push((k, i, j, x, y));
        }
    }
    let z = if min_sum { None } else { Some(r.cont(1.0, 0.0, INF)) };
    let na = arc_list.len();
    let at = |k: usize, a: usize| arcs[k * na + a];
    let mut out_of: Vec<Vec<usize>> = vec![Vec::new(); end + 1];
    let mut into: Vec<Vec<usize>> = vec![Vec::new(); end + 1];
    for (a, &(i, j)) in arc_list.iter().enumerate() {
        out_of[i].push(a);
        into[j].push(a);
    }
    // g1: every waypoint left exactly once, by some UAV
    for outs in &out_of[1..=n] {
        let t: Vec<(Col, f64)> =
            (0..m).flat_map(|k| outs.iter().map(move |&a| (k, a))).map(|(k, a)| (at(k, a).3, 1.0)).collect();
        r.row(1.0, 1.0, &t);
    }
    for k in 0..m {
        // g2: every UAV leaves the start depot
        let t: Vec<(Col, f64)> = out_of[0].iter().map(|&a| (at(k, a).3, 1.0)).collect();
        r.row(1.0, 1.0, &t);
        // g3: every UAV reaches the end depot
        let t: Vec<(Col, f64)> = into[end].iter().map(|&a| (at(k, a).3, 1.0)).collect();
        r.row(1.0, 1.0, &t);
        // g4: what enters a waypoint leaves it (per UAV)
        for h in 1..=n {
            let mut t: Vec<(Col, f64)> = into[h].iter().map(|&a| (at(k, a).3, 1.0)).collect();
            t.extend(out_of[h].iter().map(|&a| (at(k, a).3, -1.0)));
            r.row(0.0, 0.0, &t);
        }
        // g5 (erratum: i ∈ N \ {n+1}): Σ_j y_ij − Σ_j y_ji − Σ_j d_ij x_ij = 0
        for i in 0..=n {
            let mut t: Vec<(Col, f64)> = Vec::new();
            for &a in &out_of[i] {
                let (_, _, j, x, y) = at(k, a);
                t.push((y, 1.0));
                t.push((x, -dd(i, j)));
            }
            t.extend(into[i].iter().map(|&a| (at(k, a).4, -1.0)));
            r.row(0.0, 0.0, &t);
        }
        for (a, &(i, j)) in arc_list.iter().enumerate() {
            let (_, _, _, x, y) = at(k, a);
            if i == 0 {
                // g6: y_0jk = d_0j x_0jk
                r.row(0.0, 0.0, &[(y, 1.0), (x, -dd(0, j))]);
            }
            // g7: y_ijk ≤ (D − d_j,n+1) x_ijk
            r.row(-INF, 0.0, &[(y, 1.0), (x, -(dmax - dd(j, end)))]);
            if j == end {
                // g8: y_i,n+1,k ≤ D x_i,n+1,k
                r.row(-INF, 0.0, &[(y, 1.0), (x, -dmax)]);
            }
            // g9: y_ijk ≥ (d_0i + d_ij) x_ijk
            r.row(0.0, INF, &[(y, 1.0), (x, -(dd(0, i) + dd(i, j)))]);
        }
        if let Some(z) = z {
            // ḡ10: Σ_ij d_ij x_ijk ≤ z
            let mut t: Vec<(Col, f64)> = (0..na).map(|a| (at(k, a).3, dd(arc_list[a].0, arc_list[a].1))).collect();
            t.push((z, -1.0));
            r.row(-INF, 0.0, &t);
        }
        if symmetry && k + 1 < m {
            // length(k) − length(k+1) ≥ 0
            let mut t: Vec<(Col, f64)> = (0..na).map(|a| (at(k, a).3, dd(arc_list[a].0, arc_list[a].1))).collect();
            t.extend((0..na).map(|a| (at(k + 1, a).3, -dd(arc_list[a].0, arc_list[a].1))));
            r.row(0.0, INF, &t);
        }
    }
    (r.pb, Built { size: r.size, arcs, z, end, vehicles: m, undirected: None })
}

/// Options of the two-index model.
#[derive(Clone)]
pub(crate) struct TwoIndexOpts {
    /// Route bound used for arc elimination and the flow bounds: D, or for min-max the smaller of
    /// D and a known solution's longest route (no better solution has a longer route).
    pub route_bound: f64,
    /// Lower bound on the number of routes, ⌈LB / route_bound⌉.
    pub min_routes: usize,
    /// Lower bound on L (min-max).
    pub l_lower: f64,
    pub allow_empty: bool,
    /// Subtour elimination cuts x(δ⁺(S)) ≥ 1 for these waypoint sets S (found by [`sec_cuts`]).
    pub cuts: Vec<Vec<usize>>,
    /// Build the LP relaxation instead (x continuous).
    pub relax: bool,
    /// A cap on the total distance, Σ d x ≤ cap (the min-sum bisection probe at v: m·v).
    pub total_cap: Option<f64>,
    /// Only these waypoint–waypoint edges (depot edges always stay): a restricted model, whose
    /// solutions are routes of the full instance but whose bound is not a bound of it.
    pub edges: Option<std::sync::Arc<EdgeSet>>,
}

#[cfg(test)]
impl TwoIndexOpts {
    /// The LP relaxation's options at route bound R, with empty routes allowed and nothing else
    /// added (no cuts, no total cap, no l_lower).
    pub(crate) fn lp(route_bound: f64, min_routes: usize, edges: Option<std::sync::Arc<EdgeSet>>) -> Self {
        TwoIndexOpts {
            route_bound,
            min_routes,
            l_lower: 0.0,
            allow_empty: true,
            cuts: Vec::new(),
            relax: true,
            total_cap: None,
            edges,
        }
    }
}

/// A symmetric set of waypoint–waypoint edges over nodes 0..=n.
#[derive(Debug, Clone)]
pub(crate) struct EdgeSet {
    size: usize,
    keep: Vec<bool>,
}

impl EdgeSet {
    /// Each waypoint's `k` nearest waypoints (both directions), plus the consecutive pairs of
    /// `routes` (so a start from those routes stays feasible in the restricted model).
    pub(crate) fn nearest(inst: &Instance, k: usize, routes: &[Vec<usize>]) -> Self {
        let n = inst.n();
        let size = n + 1;
        let mut keep = vec![false; size * size];
        let mut add = |i: usize, j: usize| {
            keep[i * size + j] = true;
            keep[j * size + i] = true;
        };
        for i in 1..=n {
            let mut near: Vec<usize> = (1..=n).filter(|&j| j != i).collect();
            let k = k.min(near.len());
            if k == 0 {
                continue;
            }
            near.select_nth_unstable_by(k - 1, |&a, &b| inst.d(i, a).total_cmp(&inst.d(i, b)).then(a.cmp(&b)));
            for &j in &near[..k] {
                add(i, j);
            }
        }
        for r in routes {
            for w in r.windows(2) {
                add(w[0], w[1]);
            }
        }
        EdgeSet { size, keep }
    }
    /// Whether edge {i, j} is in the model (always for the depot, 0, and the end copy ≥ size).
    pub(crate) fn has(&self, i: usize, j: usize) -> bool {
        i == 0 || j == 0 || i >= self.size || j >= self.size || self.keep[i * self.size + j]
    }
    /// Keeps edge {i, j} too.
    pub(crate) fn insert(&mut self, i: usize, j: usize) {
        self.keep[i * self.size + j] = true;
        self.keep[j * self.size + i] = true;
    }
    /// Number of waypoint–waypoint edges kept.
    pub(crate) fn count(&self) -> usize {
        self.keep.iter().filter(|&&b| b).count() / 2
    }
}

fn edge_kept(o: &TwoIndexOpts, i: usize, j: usize) -> bool {
    o.edges.as_ref().is_none_or(|e| e.has(i, j))
}

/// The two-index single-commodity distance-flow model for identical UAVs. x_ij = 1 when some UAV
/// flies i → j (i, j ∈ {0, …, n}, 0 the depot at both ends); y_ij is the distance flown from the
/// depot on arrival at j along i → j.
///
/// * degree: every waypoint entered and left once; min_routes ≤ x(δ⁺(0)) ≤ m (= m without empty
///   routes);
/// * flow: Σ_j y_ij − Σ_j y_ji = Σ_j d_ij x_ij at every waypoint; y_0j = d_0j x_0j;
///   (d_0i + d_ij) x_ij ≤ y_ij ≤ (R − d_j0) x_ij, R the route bound;
/// * arc elimination: no arc with d_0i + d_ij + d_j0 > R;
/// * two-cycle cuts x_ij + x_ji ≤ 1 between waypoints;
/// * min-max: min L with y_i0 ≤ L (route lengths), Σ d x ≤ m L, L ≥ l_lower, L ≤ R;
/// * subtour elimination cuts x(δ⁺(S)) ≥ 1 for the sets in `cuts` (the distance flow implies them
///   only weakly in the LP: a near-integral subtour needs only a sliver of flow out of S).
pub(crate) fn build_two_index(inst: &Instance, obj: Objective, o: &TwoIndexOpts) -> (RowProblem, Built) {
    let n = inst.n();
    let m = inst.fleet.uavs;
    let big_r = o.route_bound;
    let d = |i: usize, j: usize| inst.d(i, j);
    let mut r = Rows::new();
    r.relax = o.relax;
    let min_sum = obj == Objective::MinSum;
    let mut arcs = Vec::new();
    let mut id = vec![usize::MAX; (n + 1) * (n + 1)];
    for i in 0..=n {
        for j in 0..=n {
            if i == j || (i == 0 && j == 0) || !edge_kept(o, i, j) {
                continue;
            }
            if d(0, i) + d(i, j) + d(j, 0) > big_r * (1.0 + tol::LENGTH_REL) {
                continue;
            }
            let x = r.binary(if min_sum { d(i, j) } else { 0.0 });
            let y = r.cont(0.0, 0.0, (big_r - d(j, 0)).max(0.0));
            id[i * (n + 1) + j] = arcs.len();
            arcs.push((0, i, j, x, y));
        }
    }
    let z = if min_sum { None } else { Some(r.cont(1.0, o.l_lower.min(big_r), big_r)) };
    let mut out_of: Vec<Vec<usize>> = vec![Vec::new(); n + 1];
    let mut into: Vec<Vec<usize>> = vec![Vec::new(); n + 1];
    for (a, &(_, i, j, _, _)) in arcs.iter().enumerate() {
        out_of[i].push(a);
        into[j].push(a);
    }
    for i in 1..=n {
        let t: Vec<(Col, f64)> = out_of[i].iter().map(|&a| (arcs[a].3, 1.0)).collect();
        r.row(1.0, 1.0, &t);
        let t: Vec<(Col, f64)> = into[i].iter().map(|&a| (arcs[a].3, 1.0)).collect();
        r.row(1.0, 1.0, &t);
    }
    let t: Vec<(Col, f64)> = out_of[0].iter().map(|&a| (arcs[a].3, 1.0)).collect();
    let lo = if o.allow_empty { o.min_routes.min(m) as f64 } else { m as f64 };
    r.row(lo, m as f64, &t);
    for i in 1..=n {
        let mut t: Vec<(Col, f64)> = Vec::new();
        for &a in &out_of[i] {
            let (_, _, j, x, y) = arcs[a];
            t.push((y, 1.0));
            t.push((x, -d(i, j)));
        }
        t.extend(into[i].iter().map(|&a| (arcs[a].4, -1.0)));
        r.row(0.0, 0.0, &t);
    }
    for &(_, i, j, x, y) in &arcs {
        if i == 0 {
            r.row(0.0, 0.0, &[(y, 1.0), (x, -d(0, j))]);
            continue;
        }
        r.row(-INF, 0.0, &[(y, 1.0), (x, -(big_r - d(j, 0)))]);
        r.row(0.0, INF, &[(y, 1.0), (x, -(d(0, i) + d(i, j)))]);
        if let (Some(l), 0) = (z, j) {
            r.row(-INF, 0.0, &[(y, 1.0), (l, -1.0)]);
        }
    }
    for i in 1..=n {
        for j in i + 1..=n {
            let (a, b) = (id[i * (n + 1) + j], id[j * (n + 1) + i]);
            if a != usize::MAX && b != usize::MAX {
                r.row(-INF, 1.0, &[(arcs[a].3, 1.0), (arcs[b].3, 1.0)]);
            }
        }
    }
    if let Some(l) = z {
        let mut t: Vec<(Col, f64)> = arcs.iter().map(|&(_, i, j, x, _)| (x, d(i, j))).collect();
        t.push((l, -(m as f64)));
        r.row(-INF, 0.0, &t);
    }
    if let Some(cap) = o.total_cap {
        let t: Vec<(Col, f64)> = arcs.iter().map(|&(_, i, j, x, _)| (x, d(i, j))).collect();
        r.row(-INF, cap, &t);
    }
    let mut in_s = vec![false; n + 1];
    for set in &o.cuts {
        for &v in set {
            in_s[v] = true;
        }
        let t: Vec<(Col, f64)> = set
            .iter()
            .flat_map(|&i| out_of[i].iter().copied())
            .filter(|&a| !in_s[arcs[a].2])
            .map(|a| (arcs[a].3, 1.0))
            .collect();
        r.row(1.0, INF, &t);
        for &v in set {
            in_s[v] = false;
        }
    }
    (r.pb, Built { size: r.size, arcs, z, end: 0, vehicles: 1, undirected: None })
}

/// The two-commodity distance-flow model on undirected edges, after the two-commodity flow
/// formulation of Baldacci, Hadjiconstantinou & Mingozzi (2004) for the CVRP, with distance as the
/// commodity; min-sum, symmetric distances. Nodes: the depot as start 0 and as end n + 1, waypoints
/// 1..=n. x_e ∈ {0, 1} for every edge e = {i, j} (no edge {0, n+1}); two flows per edge, f_ij and
/// f_ji ≥ 0. On a route 0 → … → i → j → … → n+1, f_ij = t_j (the distance flown on reaching j) and
/// f_ji = R − t_i (what is left of the route bound R on leaving i), so:
///
/// * degree: x(δ(j)) = 2 at every waypoint; x(δ(0)) = x(δ(n+1)) = K with min_routes ≤ K ≤ m;
/// * f_ij + f_ji = (R + d_ij) x_e on every edge;
/// * Σ_h (f_jh − f_hj) = Σ_h d_jh x_jh at every waypoint j (with the edge sums this says
///   f_jk = f_ij + d_jk along a route: the outward flow grows by each leg);
/// * f_0j = d_0j x_0j out of the start depot;
/// * (d_0i + d_ij) x_e ≤ f_ij ≤ (R − d_j0) x_e in both directions (so every route is ≤ R);
/// * edges with d_0i + d_ij + d_j0 > R are left out.
///
/// Compared with the directed two-index model this halves the binaries and removes the two
/// orientations of every route from the search. Every integer solution is a set of closed routes
/// through the depot, each ≤ R (a route may run 0 → … → 0 only with length exactly R, or
/// n+1 → … → n+1; both are valid routes and are read back as such).
pub(crate) fn build_two_commodity(inst: &Instance, o: &TwoIndexOpts) -> (RowProblem, Built) {
    let (r, built, _) = two_commodity_rows(inst, o, false);
    (r.pb, built)
}

/// Where the rows that a waypoint–waypoint edge {i, j} of the two-commodity model enters, beyond
/// its own five, are (row indices of [`LpData`]): what pricing an edge left out of a restricted
/// model needs.
#[derive(Debug, Clone)]
pub(crate) struct EdgeRows {
    /// x(δ(j)) = 2, per node (`usize::MAX` for the depots).
    pub degree: Vec<usize>,
    /// Σ_h (f_jh − f_hj) − Σ_h d_jh x_jh = 0, per node (`usize::MAX` for the depots).
    pub conservation: Vec<usize>,
    /// Σ d x ≤ cap, when the model has it.
    pub total_cap: Option<usize>,
    /// x(δ(S)) ≥ 2: the row and the membership of S, per cut.
    pub cuts: Vec<(usize, Vec<bool>)>,
}

/// The two-commodity LP relaxation with its data kept, and its edge rows (for
/// [`super::edge_pricing`]).
pub(crate) fn two_commodity_lp(inst: &Instance, o: &TwoIndexOpts) -> (RowProblem, Built, LpData, EdgeRows) {
    let mut o = o.clone();
    o.relax = true;
    let (mut r, built, rows) = two_commodity_rows(inst, &o, true);
    let data = r.record.take().unwrap_or_default();
    (r.pb, built, data, rows)
}

fn two_commodity_rows(inst: &Instance, o: &TwoIndexOpts, record: bool) -> (Rows, Built, EdgeRows) {
    let n = inst.n();
    let m = inst.fleet.uavs;
    let end = n + 1;
    let big_r = o.route_bound;
    let d = |i: usize, j: usize| inst.d(if i == end { 0 } else { i }, if j == end { 0 } else { j });
    let mut r = Rows::new();
    r.relax = o.relax;
    if record {
        r.record = Some(LpData::default());
    }
    let mut er = EdgeRows {
        degree: vec![usize::MAX; end + 1],
        conservation: vec![usize::MAX; end + 1],
        total_cap: None,
        cuts: Vec::new(),
    };
    let mut arcs = Vec::new();
    // edges {i, j}, i < j, over 0..=n+1 without {0, n+1}
    let mut edges: Vec<(usize, usize, Col)> = Vec::new();
    let mut incident: Vec<Vec<(usize, usize)>> = vec![Vec::new(); end + 1]; // (edge, other end)
    for i in 0..=n {
        for j in i + 1..=end {
            if (i == 0 && j == end) || !edge_kept(o, i, j) {
                continue;
            }
            if d(0, i) + d(i, j) + d(j, 0) > big_r * (1.0 + tol::LENGTH_REL) {
                continue;
            }
            let x = r.binary(d(i, j));
            let e = edges.len();
            edges.push((i, j, x));
            incident[i].push((e, j));
            incident[j].push((e, i));
            for (a, b) in [(i, j), (j, i)] {
                let lo = d(0, a) + d(a, b);
                let hi = (big_r - d(b, 0)).max(0.0);
                let f = r.cont(0.0, 0.0, hi);
                arcs.push((0, a, b, x, f));
                // bounds as rows with x (the column bounds above allow the x = 0 case)
                r.row(0.0, INF, &[(f, 1.0), (x, -lo)]);
                r.row(-INF, 0.0, &[(f, 1.0), (x, -hi)]);
            }
        }
    }
    // arcs[2e] is (i, j), arcs[2e + 1] is (j, i)
    let flow = |e: usize, from: usize| {
        let (i, _, _) = edges[e];
        if from == i { arcs[2 * e].4 } else { arcs[2 * e + 1].4 }
    };
    for (e, &(i, j, x)) in edges.iter().enumerate() {
        r.row(0.0, 0.0, &[(arcs[2 * e].4, 1.0), (arcs[2 * e + 1].4, 1.0), (x, -(big_r + d(i, j)))]);
        if i == 0 {
            r.row(0.0, 0.0, &[(flow(e, 0), 1.0), (x, -d(0, j))]);
        }
    }
    for j in 1..=n {
        let t: Vec<(Col, f64)> = incident[j].iter().map(|&(e, _)| (edges[e].2, 1.0)).collect();
        er.degree[j] = r.row(2.0, 2.0, &t);
        let mut t: Vec<(Col, f64)> = Vec::new();
        for &(e, h) in &incident[j] {
            t.push((flow(e, j), 1.0));
            t.push((flow(e, h), -1.0));
            t.push((edges[e].2, -d(j, h)));
        }
        er.conservation[j] = r.row(0.0, 0.0, &t);
    }
    let lo = if o.allow_empty { o.min_routes.min(m) as f64 } else { m as f64 };
    let start: Vec<(Col, f64)> = incident[0].iter().map(|&(e, _)| (edges[e].2, 1.0)).collect();
    r.row(lo, m as f64, &start);
    let mut t = start.clone();
    t.extend(incident[end].iter().map(|&(e, _)| (edges[e].2, -1.0)));
    r.row(0.0, 0.0, &t);
    if let Some(cap) = o.total_cap {
        let t: Vec<(Col, f64)> = edges.iter().map(|&(i, j, x)| (x, d(i, j))).collect();
        er.total_cap = Some(r.row(-INF, cap, &t));
    }
    // subtour elimination x(δ(S)) ≥ 2 for the given waypoint sets
    let mut in_s = vec![false; end + 1];
    for set in &o.cuts {
        for &v in set {
            in_s[v] = true;
        }
        let t: Vec<(Col, f64)> = set
            .iter()
            .flat_map(|&v| incident[v].iter().copied())
            .filter(|&(_, h)| !in_s[h])
            .map(|(e, _)| (edges[e].2, 1.0))
            .collect();
        let row = r.row(2.0, INF, &t);
        er.cuts.push((row, in_s.clone()));
        for &v in set {
            in_s[v] = false;
        }
    }
    let size = r.size;
    (r, Built { size, arcs, z: None, end, vehicles: 1, undirected: Some(big_r) }, er)
}

/// Separates subtour elimination cuts x(δ⁺(S)) ≥ 1 (S a set of waypoints) at the root: solve the
/// LP relaxation of the two-index model, find for every waypoint t the minimum cut between t and
/// the depot in the support graph (capacities x*), add each cut below 1 − 1e-4, and repeat for up
/// to `rounds` rounds or `time_cap_s` seconds. HiGHS has no lazy-constraint callback, so the cuts
/// are found here and then added as rows to the MILP. Returns the cuts and the last LP bound.
pub(crate) fn sec_cuts(
    inst: &Instance,
    obj: Objective,
    base: &TwoIndexOpts,
    rounds: usize,
    time_cap_s: f64,
    ro: &RunOpts,
) -> Result<(Vec<Vec<usize>>, Option<f64>)> {
    let t0 = Instant::now();
    let n = inst.n();
    let mut cuts: Vec<Vec<usize>> = base.cuts.clone();
    let mut seen: std::collections::HashSet<Vec<usize>> = cuts.iter().cloned().collect();
    let mut lp_bound = None;
    for _ in 0..rounds {
        let left = time_cap_s - t0.elapsed().as_secs_f64();
        if left <= 0.0 {
            break;
        }
        let o = TwoIndexOpts { cuts: cuts.clone(), relax: true, edges: base.edges.clone(), ..*base };
        let (pb, built) = build_two_index(inst, obj, &o);
        let out = run(pb, None, &RunOpts { time_limit_s: left, log_file: None, ..*ro })?;
        let Some(cols) = out.cols.filter(|_| out.status == SolveStatus::Optimal) else { break };
        lp_bound = out.objective;
        let mut cap = vec![0.0; (n + 1) * (n + 1)];
        for &(_, i, j, x, _) in &built.arcs {
            cap[i * (n + 1) + j] += cols[x.index()];
        }
        let mut added = 0;
        for t in 1..=n {
            if let Some(set) = min_cut_set(&cap, n + 1, t, 0, 1.0 - 1e-4)
                && seen.insert(set.clone())
            {
                cuts.push(set);
                added += 1;
            }
        }
        if added == 0 {
            break;
        }
    }
    Ok((cuts, lp_bound))
}

/// If the maximum flow from `s` to `t` under `cap` (dense, row-major) is below `limit`, the source
/// side of a minimum cut (sorted); otherwise `None`. Augments only until the flow reaches `limit`.
fn min_cut_set(cap: &[f64], size: usize, s: usize, t: usize, limit: f64) -> Option<Vec<usize>> {
    let mut res = cap.to_vec();
    let mut flow = 0.0;
    let mut parent = vec![usize::MAX; size];
    loop {
        parent.iter_mut().for_each(|p| *p = usize::MAX);
        parent[s] = s;
        let mut queue = std::collections::VecDeque::from([s]);
        while let Some(u) = queue.pop_front() {
            if u == t {
                break;
            }
            for v in 0..size {
                if parent[v] == usize::MAX && res[u * size + v] > 1e-9 {
                    parent[v] = u;
                    queue.push_back(v);
                }
            }
        }
        if parent[t] == usize::MAX {
            let set: Vec<usize> = (0..size).filter(|&v| parent[v] != usize::MAX).collect();
            return Some(set);
        }
        let mut aug = f64::INFINITY;
        let mut v = t;
        while v != s {
            let u = parent[v];
            aug = aug.min(res[u * size + v]);
            v = u;
        }
        let mut v = t;
        while v != s {
            let u = parent[v];
            res[u * size + v] -= aug;
            res[v * size + u] += aug;
            v = u;
        }
        flow += aug;
        if flow >= limit {
            return None;
        }
    }
}

impl Built {
    /// A full column vector for the given routes (waypoint node lists, one per vehicle for the
    /// paper model; any number ≤ m for the two-index one). `None` if a route uses an arc the model
    /// does not have.
    pub fn start(&self, inst: &Instance, routes: &[Vec<usize>]) -> Option<Vec<f64>> {
        if let Some(big_r) = self.undirected {
            return self.start_undirected(inst, routes, big_r);
        }
        let mut cols = vec![0.0; self.size.cols];
        let mut index = std::collections::HashMap::with_capacity(self.arcs.len());
        for &(k, i, j, x, y) in &self.arcs {
            index.insert((k, i, j), (x, y));
        }
        let mut longest: f64 = 0.0;
        let mut used = 0;
        for (k, r) in routes.iter().enumerate() {
            let k = if self.vehicles == 1 { 0 } else { k };
            if r.is_empty() && self.vehicles == 1 {
                continue;
            }
            used += 1;
            let mut prev = 0;
            let mut cum = 0.0;
            for &v in r.iter().chain(std::iter::once(&self.end)) {
                let real = if v == self.end { 0 } else { v };
                cum += inst.d(prev_real(prev, self.end), real);
                let &(x, y) = index.get(&(k, prev, v))?;
                cols[x.index()] = 1.0;
                cols[y.index()] = cum;
                prev = v;
            }
            longest = longest.max(cum);
        }
        if self.vehicles > 1 && used != self.vehicles {
            return None;
        }
        if let Some(z) = self.z {
            cols[z.index()] = longest;
        }
        Some(cols)
    }

    fn start_undirected(&self, inst: &Instance, routes: &[Vec<usize>], big_r: f64) -> Option<Vec<f64>> {
        let mut cols = vec![0.0; self.size.cols];
        let index: std::collections::HashMap<(usize, usize), (Col, Col)> =
            self.arcs.iter().map(|&(_, i, j, x, f)| ((i, j), (x, f))).collect();
        for r in routes.iter().filter(|r| !r.is_empty()) {
            let mut prev = 0;
            let mut cum = 0.0;
            for &v in r.iter().chain(std::iter::once(&self.end)) {
                let leg = inst.d(prev_real(prev, self.end), prev_real(v, self.end));
                let before = cum;
                cum += leg;
                let &(x, fwd) = index.get(&(prev, v))?;
                let &(_, back) = index.get(&(v, prev))?;
                cols[x.index()] = 1.0;
                cols[fwd.index()] = cum;
                cols[back.index()] = big_r - before;
                prev = v;
            }
        }
        Some(cols)
    }

    /// Routes read from a column vector: for each vehicle, follow x > 0.5 from the depot.
    pub fn routes(&self, cols: &[f64]) -> Vec<Vec<usize>> {
        if self.undirected.is_some() {
            return self.routes_undirected(cols);
        }
        let mut succ: Vec<std::collections::HashMap<usize, Vec<usize>>> = vec![Default::default(); self.vehicles];
        for &(k, i, j, x, _) in &self.arcs {
            if cols[x.index()] > 0.5 {
                succ[k].entry(i).or_default().push(j);
            }
        }
        let mut out = Vec::new();
        for (k, s) in succ.iter().enumerate() {
            let _ = k;
            for &first in s.get(&0).map(|v| v.as_slice()).unwrap_or(&[]) {
                let mut route = Vec::new();
                let mut cur = first;
                let mut steps = 0;
                while cur != self.end && steps <= self.arcs.len() {
                    route.push(cur);
                    cur = match s.get(&cur).and_then(|v| v.first()) {
                        Some(&nx) => nx,
                        None => break,
                    };
                    steps += 1;
                }
                out.push(route);
            }
            if self.vehicles > 1 && s.get(&0).is_none_or(|v| v.is_empty()) {
                out.push(Vec::new());
            }
        }
        out
    }
}

impl Built {
    /// Routes of the two-commodity model: walk the chosen edges from the start depot (and then from
    /// the end depot, for routes that run n+1 → … → n+1) until a depot is reached again.
    fn routes_undirected(&self, cols: &[f64]) -> Vec<Vec<usize>> {
        let mut adj: std::collections::HashMap<usize, Vec<(usize, usize)>> = Default::default();
        let mut used = Vec::new();
        for (a, &(_, i, j, x, _)) in self.arcs.iter().enumerate() {
            if a % 2 == 0 && cols[x.index()] > 0.5 {
                let e = used.len();
                used.push(false);
                adj.entry(i).or_default().push((e, j));
                adj.entry(j).or_default().push((e, i));
            }
        }
        let mut out = Vec::new();
        for depot in [0, self.end] {
            let firsts: Vec<(usize, usize)> = adj.get(&depot).cloned().unwrap_or_default();
            for (e0, first) in firsts {
                if used[e0] {
                    continue;
                }
                used[e0] = true;
                let mut route = Vec::new();
                let mut cur = first;
                while cur != 0 && cur != self.end && route.len() <= used.len() {
                    route.push(cur);
                    let next = adj.get(&cur).and_then(|v| v.iter().find(|&&(e, _)| !used[e]).copied());
                    match next {
                        Some((e, h)) => {
                            used[e] = true;
                            cur = h;
                        }
                        None => break,
                    }
                }
                out.push(route);
            }
        }
        out
    }
}

fn prev_real(prev: usize, end: usize) -> usize {
    if prev == end { 0 } else { prev }
}

/// What came back from HiGHS.
pub(crate) struct HighsOutcome {
    pub status: SolveStatus,
    pub highs_status: String,
    pub objective: Option<f64>,
    pub bound: Option<f64>,
    pub gap: Option<f64>,
    pub nodes: Option<i64>,
    pub cols: Option<Vec<f64>>,
    pub seconds: f64,
    pub trajectory: Vec<TrajectoryPoint>,
    pub start_accepted: Option<bool>,
}

/// HiGHS settings for one run.
pub(crate) struct RunOpts<'a> {
    pub time_limit_s: f64,
    pub mip_rel_gap: f64,
    pub threads: usize,
    pub seed: u64,
    pub presolve: bool,
    pub log_file: Option<&'a Path>,
}

pub(crate) static SOLVE_LOCK: Mutex<()> = Mutex::new(());
static THREADS: OnceLock<usize> = OnceLock::new();

/// Runs HiGHS on `built`, with `start` as a full starting solution if given. Solves are
/// serialised within the process (HiGHS's thread pool is global), and the thread count is fixed by
/// the first solve.
pub(crate) fn run(pb: RowProblem, start: Option<&[f64]>, o: &RunOpts) -> Result<HighsOutcome> {
    let fixed = *THREADS.get_or_init(|| o.threads);
    if fixed != o.threads {
        return Err(Error::input(
            "solver settings field threads",
            format!(
                "{} requested, but this process's HiGHS thread pool was fixed at {fixed} by its first solve; \
                 use one thread count per process",
                o.threads
            ),
        ));
    }
    let _guard = SOLVE_LOCK.lock().unwrap_or_else(|e| e.into_inner());
    let (log_path, _tmp): (PathBuf, Option<tempfile::TempPath>) = match o.log_file {
        Some(p) => {
            if let Some(dir) = p.parent().filter(|d| !d.as_os_str().is_empty()) {
                std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
            }
            (p.to_path_buf(), None)
        }
        None => {
            let t = tempfile::Builder::new()
                .prefix("terraplan-highs-")
                .suffix(".log")
                .tempfile()
                .map_err(|e| Error::io(std::env::temp_dir(), e))?
                .into_temp_path();
            (t.to_path_buf(), Some(t))
        }
    };
    let mut model = pb.try_optimise(Sense::Minimise).map_err(|e| Error::Solver(format!("loading the model: {e:?}")))?;
    let tl = if o.time_limit_s.is_finite() { o.time_limit_s } else { f64::INFINITY };
    let log_str = log_path.to_string_lossy().to_string();
    opt(&mut model, "output_flag", true)?;
    opt(&mut model, "log_to_console", false)?;
    opt(&mut model, "log_file", log_str.as_str())?;
    opt(&mut model, "time_limit", tl)?;
    opt(&mut model, "mip_rel_gap", o.mip_rel_gap)?;
    opt(&mut model, "threads", o.threads as i32)?;
    opt(&mut model, "random_seed", (o.seed % (i32::MAX as u64)) as i32)?;
    opt(&mut model, "presolve", if o.presolve { "on" } else { "off" })?;
    if let Some(s) = start {
        model.try_set_solution(Some(s), None, None, None).map_err(|e| Error::Solver(format!("set_solution: {e:?}")))?;
    }
    let t0 = Instant::now();
    // a spinner with the incumbent, bound and gap from the log, only on a terminal
    let watch = super::progress::HighsWatch::start(true, &log_path, tl, "HiGHS");
    let solved = model.try_solve().map_err(|e| Error::Solver(format!("Highs_run: {e:?}")))?;
    drop(watch);
    let seconds = t0.elapsed().as_secs_f64();
    let hs = solved.status();
    let has_sol = solved.primal_solution_status() == HighsSolutionStatus::Feasible;
    let status = match hs {
        HighsModelStatus::Optimal => SolveStatus::Optimal,
        HighsModelStatus::ReachedTimeLimit if has_sol => SolveStatus::TimeLimitWithIncumbent,
        HighsModelStatus::ReachedTimeLimit => SolveStatus::TimeLimitNoIncumbent,
        HighsModelStatus::Infeasible => SolveStatus::Infeasible,
        HighsModelStatus::UnboundedOrInfeasible | HighsModelStatus::Unbounded => SolveStatus::UnboundedOrInfeasible,
        HighsModelStatus::ReachedIterationLimit
        | HighsModelStatus::ReachedSolutionLimit
        | HighsModelStatus::ReachedInterrupt
        | HighsModelStatus::ReachedMemoryLimit
        | HighsModelStatus::ObjectiveBound
        | HighsModelStatus::ObjectiveTarget => {
            if has_sol {
                SolveStatus::OtherLimitWithIncumbent
            } else {
                SolveStatus::OtherLimitNoIncumbent
            }
        }
        HighsModelStatus::SolveError | HighsModelStatus::PostsolveError | HighsModelStatus::Unknown => {
            SolveStatus::NumericalTrouble
        }
        _ => SolveStatus::SolverError,
    };
    let finite = |v: f64| if v.is_finite() { Some(v) } else { None };
    let objective = if has_sol { Some(solved.objective_value()) } else { None };
    let bound = solved.double_info_value(c"mip_dual_bound").ok().and_then(finite);
    let gap = if has_sol { solved.double_info_value(c"mip_gap").ok().and_then(finite) } else { None };
    let cols = if has_sol { Some(solved.get_solution().columns().to_vec()) } else { None };
    drop(solved); // closes the log
    let log = std::fs::read_to_string(&log_path).unwrap_or_default();
    let (trajectory, start_accepted) = parse_log(&log, start.is_some());
    // mip_node_count is an int64 info, which the crate's int_info_value cannot read; the solving
    // report in the log has it ("  Nodes             1523")
    let nodes = log.lines().rev().find_map(|l| {
        let mut t = l.split_whitespace();
        (t.next() == Some("Nodes")).then(|| t.next().and_then(|v| v.parse::<i64>().ok())).flatten()
    });
    Ok(HighsOutcome {
        status,
        highs_status: format!("{hs:?}"),
        objective,
        bound,
        gap,
        nodes,
        cols,
        seconds,
        trajectory,
        start_accepted,
    })
}

fn opt<V: highs::HighsOptionValue>(model: &mut highs::Model, name: &str, v: V) -> Result<()> {
    model.try_set_option(name, v).map_err(|_| Error::Solver(format!("HiGHS rejected option {name}")))
}

/// Reads the B&B table of a HiGHS log: each row's BestBound, BestSol and Time (see
/// [`parse_log_row`]). Also reports whether a given start was accepted ("MIP start solution is
/// feasible").
pub fn parse_log(log: &str, had_start: bool) -> (Vec<TrajectoryPoint>, Option<bool>) {
    let mut traj = Vec::new();
    let mut accepted = None;
    for line in log.lines() {
        let l = line.trim();
        if had_start && l.to_ascii_lowercase().contains("start solution") {
            let low = l.to_ascii_lowercase();
            if low.contains("infeasible") || low.contains("not feasible") || low.contains("rejected") {
                accepted = Some(false);
            } else if low.contains("feasible") || low.contains("objective") {
                accepted = accepted.or(Some(true));
            }
        }
        if let Some(p) = parse_log_row(l) {
            traj.push(p);
        }
    }
    (traj, accepted)
}

/// One row of the B&B table of a HiGHS log, or `None` for any other line. Rows look like
/// ` R   0  0  0   0.00%   7439.1   7612.3   2.27%   0  0  0   512   0.3s`: the first token
/// ending in '%' is the explored share, followed by BestBound and BestSol; the last token is the
/// time. `inf` and `Large` read as unknown.
pub fn parse_log_row(line: &str) -> Option<TrajectoryPoint> {
    let num = |s: &str| -> Option<f64> {
        match s {
            "inf" | "-inf" | "Large" => None,
            _ => s.parse::<f64>().ok().filter(|v| v.is_finite()),
        }
    };
    let toks: Vec<&str> = line.split_whitespace().collect();
    if toks.len() < 8 {
        return None;
    }
    let t = toks.last()?.strip_suffix('s').and_then(|s| s.parse::<f64>().ok())?;
    let p = toks.iter().position(|s| s.ends_with('%'))?;
    if p + 2 >= toks.len() || toks[p].trim_end_matches('%').parse::<f64>().is_err() {
        return None;
    }
    // the tokens before the first % must be numbers (or a one-letter source)
    if !toks[..p].iter().all(|s| s.parse::<f64>().is_ok() || (s.len() == 1 && s.chars().all(|c| c.is_alphabetic()))) {
        return None;
    }
    Some(TrajectoryPoint { t_s: t, incumbent: num(toks[p + 2]), bound: num(toks[p + 1]) })
}
