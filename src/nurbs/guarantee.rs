//! Beyond the paper: a max-error guarantee by constrained refit.
//!
//! Least squares bounds no single error, so after Algorithm 3 some points can lie more than E from the
//! surface. For those, a QP in clarabel moves the z of the control points that influence them (plus
//! one ring of neighbours, widened to three when a QP is infeasible):
//!
//! ```text
//! minimise  ½‖r_R − B δ‖² + ½λ‖δ‖²        over the free control values δ
//! subject to −E′ ≤ r_a − B_a δ ≤ E′        for every point a in the active set
//! ```
//!
//! where `r = z − S` are the residuals, `R` every data point the free control points touch (so the
//! objective is the least-squares fit of that region with the rest of the net fixed), `E′ = E(1 − 10⁻⁶)`
//! a margin for the solver's tolerance, λ a tiny ridge that keeps the Hessian definite, and a trust
//! region `|δ| ≤ 10 (max error + E)`. The active set starts with the violators; after each solve the
//! errors are recomputed and new violators added, round after round, until none remain. The QP splits
//! into independent parts (free control points whose supports share no node share no term), each
//! solved on its own and only when it has a new point or a wider ring: the QP over all of them,
//! part by part (the ridge and the penalty scale with each part's own Hessian), at the cost of the
//! parts that change. If a part is infeasible, its free neighbourhood is widened (up to three
//! rings, one for all its points); if it still is, a penalised version
//! (`+ M Σ t`, `|·| ≤ E′ + t`) names the points that cannot be met with these knots; their
//! constraints are dropped and they are reported. A solve that ends otherwise (iteration limit,
//! numerical error) stops the loop with its status recorded; a round that makes the worst error ten
//! times larger is undone. Points still unmet then get knots: the u and v parameters of each unmet
//! point are inserted exactly (Boehm's algorithm, multiplicity at most the degree) and the rounds run
//! again, up to [`super::FitOptions::guarantee_insertion_rounds`] times; what is left is listed.

use clarabel::algebra::CscMatrix;
use clarabel::solver::{DefaultSettings, DefaultSolver, IPSolver, NonnegativeConeT, SolverStatus, SupportedConeT};
use serde::Serialize;

use super::knots::{NB, basis_funs, find_span};
use crate::terrain::GridCloud;
use crate::{Error, Result};

/// A data point whose vertical error exceeds E.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct UnmetPoint {
    pub i: usize,
    pub j: usize,
    pub x: f64,
    pub y: f64,
    pub error_m: f64,
}

/// What the guarantee did.
#[derive(Debug, Clone, Serialize)]
pub struct GuaranteeReport {
    /// Points above E before the guarantee.
    pub violators_before: usize,
    pub max_error_before_m: f64,
    pub rounds: usize,
    pub qp_solves: usize,
    /// Points constrained in the parts solved in the last round (a part with nothing new is not
    /// solved again).
    pub constrained_points: usize,
    /// Free control points of the parts solved in the last round.
    pub free_control_points: usize,
    /// The clarabel statuses of the last round's parts, each once (`"none needed"` when there was
    /// nothing to do).
    pub status: String,
    pub qp_seconds: f64,
    pub qp_iterations: u32,
    /// Knots inserted `[u, v]` at unmet points before further QP rounds.
    pub knots_inserted: [usize; 2],
    /// How many points could not be brought within E.
    pub unmet_count: usize,
    /// Those points, worst first (at most [`super::MAX_LISTED_UNMET`]).
    pub unmet: Vec<UnmetPoint>,
    pub max_error_after_m: f64,
    /// Its net was not kept: it left more points above E or a larger max error than the net it
    /// started from, which the fit kept instead (`unmet_count` and `max_error_after_m` are then
    /// that net's, the QP's own result is in `status`).
    pub reverted: bool,
}

struct Basis {
    spans: Vec<usize>,
    vals: Vec<[f64; NB]>,
}

fn basis(p: usize, k: &[f64], params: &[f64]) -> Basis {
    let mut spans = Vec::with_capacity(params.len());
    let mut vals = Vec::with_capacity(params.len());
    for &u in params {
        let s = find_span(p, k, u);
        let mut b = [0.0; NB];
        basis_funs(p, k, s, u, &mut b);
        spans.push(s);
        vals.push(b);
    }
    Basis { spans, vals }
}

/// Brings every node's vertical error within `tol` by changing the control values `cz` (see the
/// module docs). Returns what happened; points that cannot be met are listed, not an error.
#[allow(clippy::too_many_arguments)]
pub(crate) fn enforce(
    grid: &GridCloud,
    pu: usize,
    ku: &mut Vec<f64>,
    pv: usize,
    kv: &mut Vec<f64>,
    cz: &mut Vec<f64>,
    ubar: &[f64],
    vbar: &[f64],
    tol: f64,
    max_rounds: usize,
    insertion_rounds: usize,
    max_ctrl: usize,
    deadline: Option<std::time::Instant>,
) -> Result<GuaranteeReport> {
    let mut rep = enforce_fixed(grid, pu, ku, pv, kv, cz, ubar, vbar, tol, max_rounds, deadline)?;
    for _ in 0..insertion_rounds {
        if rep.unmet_count == 0 {
            break;
        }
        // Knots at the parameters of the unmet points (each value once, multiplicity kept ≤ the
        // degree), inserted exactly (Boehm), then the QP again with the extra freedom.
        let mut us: Vec<f64> = rep.unmet.iter().map(|p| ubar[p.i]).collect();
        let mut vs: Vec<f64> = rep.unmet.iter().map(|p| vbar[p.j]).collect();
        let mut added = [0usize; 2];
        for (dir, vals) in [(0usize, &mut us), (1, &mut vs)] {
            vals.sort_by(f64::total_cmp);
            vals.dedup();
            for &x in vals.iter() {
                let (k, deg) = if dir == 0 { (&*ku, pu) } else { (&*kv, pv) };
                let mult = k.iter().filter(|&&y| y == x).count();
                if x <= k[0] || x >= k[k.len() - 1] || mult >= deg {
                    continue;
                }
                let (nu, nv) = (ku.len() - pu - 1, kv.len() - pv - 1);
                let grown = if dir == 0 { (nu + 1) * nv } else { nu * (nv + 1) };
                if grown > max_ctrl {
                    continue;
                }
                if dir == 0 {
                    let (k2, z2) = super::elevate::insert_knot_surface_u(pu, ku, cz, nu, nv, x);
                    (*ku, *cz) = (k2, z2);
                } else {
                    let (k2, z2) = super::elevate::insert_knot_surface_v(pv, kv, cz, nu, x);
                    (*kv, *cz) = (k2, z2);
                }
                added[dir] += 1;
            }
        }
        if added == [0, 0] {
            break;
        }
        if deadline.is_some_and(|d| std::time::Instant::now() >= d) {
            break;
        }
        let next = enforce_fixed(grid, pu, ku, pv, kv, cz, ubar, vbar, tol, max_rounds, deadline)?;
        rep = GuaranteeReport {
            violators_before: rep.violators_before,
            max_error_before_m: rep.max_error_before_m,
            rounds: rep.rounds + next.rounds,
            qp_solves: rep.qp_solves + next.qp_solves,
            qp_seconds: rep.qp_seconds + next.qp_seconds,
            qp_iterations: rep.qp_iterations + next.qp_iterations,
            knots_inserted: [rep.knots_inserted[0] + added[0], rep.knots_inserted[1] + added[1]],
            status: format!("{}; after inserting {added:?} knots: {}", rep.status, next.status),
            ..next
        };
    }
    Ok(rep)
}

/// Sparse matrix entries as triplets (row, column, value).
#[derive(Default)]
struct Triplets {
    rows: Vec<usize>,
    cols: Vec<usize>,
    vals: Vec<f64>,
}

impl Triplets {
    fn push(&mut self, row: usize, col: usize, val: f64) {
        self.rows.push(row);
        self.cols.push(col);
        self.vals.push(val);
    }

    fn csc(&self, m: usize, n: usize) -> CscMatrix<f64> {
        CscMatrix::new_from_triplets(m, n, self.rows.clone(), self.cols.clone(), self.vals.clone())
    }
}

/// What stays fixed over the rounds: the data, the degrees and knots, the basis at the nodes.
struct Fixed<'a> {
    grid: &'a GridCloud,
    pu: usize,
    ku: &'a [f64],
    pv: usize,
    kv: &'a [f64],
    ubar: &'a [f64],
    vbar: &'a [f64],
    nu: usize,
    nv: usize,
    bu: Basis,
    bv: Basis,
    tol: f64,
}

/// One independent part of a round's QP ([`Fixed::components`]): its free control points and its
/// active points, ascending.
struct Component {
    ctrl: Vec<usize>,
    points: Vec<usize>,
}

/// One part's QP over the free control values δ (`nvar` of them) with `na` constrained points:
/// the Hessian's upper triangle `p`, the linear term, the constraints `a δ ≤ b` (`nrows` rows).
struct Qp {
    p: Triplets,
    lin: Vec<f64>,
    a: Triplets,
    b: Vec<f64>,
    nvar: usize,
    na: usize,
    nrows: usize,
    /// The largest diagonal entry of BᵀB over the free values.
    diag_max: f64,
}

impl Fixed<'_> {
    /// Residuals `z − S` at every node for the net `cz`.
    fn residuals(&self, cz: &[f64]) -> Result<Vec<f64>> {
        let (g, ku, kv) = (self.grid, self.ku, self.kv);
        let s = super::NurbsSurface::from_heights(self.pu, self.pv, ku.to_vec(), kv.to_vec(), cz.to_vec(), g.extent())?;
        let e = s.eval_grid_z(self.ubar, self.vbar);
        Ok(g.z.iter().zip(&e).map(|(z, s)| z - s).collect())
    }

    /// The nodes whose surface value depends on one of the free control points `ctrl`, ascending:
    /// the only ones a solve's δ changes, and the only ones with a term in its objective.
    fn touched(&self, ctrl: &[usize], mask: &mut [bool]) -> Vec<usize> {
        let (nx, nu, pu, pv) = (self.grid.nx, self.nu, self.pu, self.pv);
        let mut out = Vec::new();
        for &c in ctrl {
            let (ci, cj) = (c % nu, c / nu);
            // Node k depends on control point (ci, cj) iff span − p ≤ ci ≤ span in both directions;
            // the spans do not decrease along the nodes, so those nodes form a rectangle.
            let i0 = self.bu.spans.partition_point(|&s| s < ci);
            let i1 = self.bu.spans.partition_point(|&s| s <= ci + pu);
            let j0 = self.bv.spans.partition_point(|&s| s < cj);
            let j1 = self.bv.spans.partition_point(|&s| s <= cj + pv);
            for j in j0..j1 {
                for k in j * nx + i0..j * nx + i1 {
                    if !mask[k] {
                        mask[k] = true;
                        out.push(k);
                    }
                }
            }
        }
        for &k in &out {
            mask[k] = false;
        }
        out.sort_unstable();
        out
    }

    /// [`Self::residuals`] after a change of the control values that influence only the nodes `pts`
    /// ([`Self::touched`]): `r` holds the residuals before it and gets those of `pts` anew, by the
    /// arithmetic of the grid evaluation (`surface::grid_heights`), so `r` is what
    /// [`Self::residuals`] would return, bit for bit. A net that is not finite goes to
    /// [`Self::residuals`] (and its error).
    fn update_residuals(&self, cz: &[f64], r: &mut [f64], pts: &[usize]) -> Result<()> {
        if cz.iter().any(|c| !c.is_finite()) {
            r.copy_from_slice(&self.residuals(cz)?);
            return Ok(());
        }
        let (nx, nu, pu, pv) = (self.grid.nx, self.nu, self.pu, self.pv);
        for &k in pts {
            let (su, bk) = (self.bu.spans[k % nx], &self.bu.vals[k % nx]);
            let (sv, bl) = (self.bv.spans[k / nx], &self.bv.vals[k / nx]);
            // grid_heights: tmp[i] = Σ_t N_t(v) c[s_v − q + t][i] (from 0, t ascending), then
            // S = Σ_r tmp[s_u − p + r] N_r(u).
            let mut tmp = [0.0; NB];
            for (x, i) in tmp.iter_mut().zip(su - pu..=su) {
                for t in 0..=pv {
                    *x += bl[t] * cz[(sv - pv + t) * nu + i];
                }
            }
            let s: f64 = tmp[..=pu].iter().zip(bk).map(|(a, b)| a * b).sum();
            r[k] = self.grid.z[k] - s;
        }
        Ok(())
    }

    /// The data points (filled nodes are not data) whose |residual| exceeds E.
    fn violators(&self, r: &[f64]) -> Vec<usize> {
        (0..r.len()).filter(|&k| r[k].abs() > self.tol && self.grid.is_known(k)).collect()
    }

    /// The first control point (i, j) that influences node `k`.
    fn ctrl_of(&self, k: usize) -> (usize, usize) {
        let nx = self.grid.nx;
        (self.bu.spans[k % nx] - self.pu, self.bv.spans[k / nx] - self.pv)
    }

    /// The free control points of a round, split into independent parts. An active point `k`
    /// (`ring[k] > 0`, not unmet) frees the control points that influence it plus `ring[k]` rings.
    /// Two free control points whose supports share no node (index distance above the degree in u or
    /// in v) share no term of the objective and no constraint, so the QP over all of them is the sum
    /// of independent QPs over the connected parts: each is solved on its own, and only when one of
    /// its points is new or its ring grew. The parts come in ascending order of their first control
    /// point, each with its control points and its active points ascending.
    fn components(&self, act: &[usize], ring: &[u8]) -> Vec<Component> {
        let (nu, nv, pu, pv) = (self.nu, self.nv, self.pu, self.pv);
        let mut free = vec![false; nu * nv];
        for &k in act {
            let (i0, j0) = self.ctrl_of(k);
            let g = ring[k] as usize;
            for j in j0.saturating_sub(g)..(j0 + pv + 1 + g).min(nv) {
                free[j * nu + i0.saturating_sub(g)..j * nu + (i0 + pu + 1 + g).min(nu)].fill(true);
            }
        }
        let mut label = vec![usize::MAX; nu * nv];
        let mut comps: Vec<Component> = Vec::new();
        let mut stack = Vec::new();
        for c0 in 0..nu * nv {
            if !free[c0] || label[c0] != usize::MAX {
                continue;
            }
            let id = comps.len();
            label[c0] = id;
            stack.push(c0);
            while let Some(c) = stack.pop() {
                let (ci, cj) = (c % nu, c / nu);
                for j in cj.saturating_sub(pv)..(cj + pv + 1).min(nv) {
                    for i in ci.saturating_sub(pu)..(ci + pu + 1).min(nu) {
                        let d = j * nu + i;
                        if free[d] && label[d] == usize::MAX {
                            label[d] = id;
                            stack.push(d);
                        }
                    }
                }
            }
            comps.push(Component { ctrl: Vec::new(), points: Vec::new() });
        }
        for c in 0..nu * nv {
            if label[c] != usize::MAX {
                comps[label[c]].ctrl.push(c);
            }
        }
        for &k in act {
            let (i0, j0) = self.ctrl_of(k);
            comps[label[j0 * nu + i0]].points.push(k);
        }
        comps
    }

    /// The QP of one part of a round: the free control points `ctrl` (variable `var[c]` for each),
    /// objective over every node they touch (`pts`), constraints for the part's active points `act`
    /// (within `emargin`) and the trust region `|δ| ≤ d_box`.
    #[allow(clippy::too_many_arguments)]
    fn qp(
        &self,
        var: &[usize],
        ctrl: &[usize],
        pts: &[usize],
        act: &[usize],
        r: &[f64],
        emargin: f64,
        d_box: f64,
    ) -> Qp {
        let nvar = ctrl.len();
        let (hess, lin) = self.objective(var, nvar, pts, r);
        let (wu, wv) = (2 * self.pu + 1, 2 * self.pv + 1);
        let diag_max = (0..nvar).map(|a| hess[a * wu * wv + self.pv * wu + self.pu]).fold(0.0, f64::max);
        let p = self.hessian_triplets(var, ctrl, &hess, 1e-7 * diag_max.max(1e-12));
        let (a, b) = self.constraints(var, nvar, act, r, emargin, d_box);
        Qp { p, lin, a, b, nvar, na: act.len(), nrows: 2 * act.len() + 2 * nvar, diag_max }
    }

    /// Objective: Hessian BᵀB accumulated per variable over neighbour offsets (`(2p + 1)(2q + 1)`
    /// entries per variable), linear term −Bᵀr; over the nodes `pts` ([`Self::touched`]: every
    /// other node has no free value, so no term), in the order of the nodes.
    fn objective(&self, var: &[usize], nvar: usize, pts: &[usize], r: &[f64]) -> (Vec<f64>, Vec<f64>) {
        let (nx, nu, pu, pv) = (self.grid.nx, self.nu, self.pu, self.pv);
        let wu = 2 * pu + 1;
        let wv = 2 * pv + 1;
        let mut hess = vec![0.0; nvar * wu * wv];
        let mut lin = vec![0.0; nvar];
        let mut ids = [0usize; NB * NB];
        let mut vals = [0.0; NB * NB];
        let mut cidx = [(0usize, 0usize); NB * NB];
        for &k in pts {
            let (i0, j0) = self.ctrl_of(k);
            let (bk, bl) = (&self.bu.vals[k % nx], &self.bv.vals[k / nx]);
            let mut m = 0;
            for t in 0..=pv {
                for s in 0..=pu {
                    let c = (j0 + t) * nu + i0 + s;
                    if var[c] != usize::MAX {
                        ids[m] = var[c];
                        vals[m] = bl[t] * bk[s];
                        cidx[m] = (i0 + s, j0 + t);
                        m += 1;
                    }
                }
            }
            if m == 0 {
                continue;
            }
            for a in 0..m {
                lin[ids[a]] -= vals[a] * r[k];
                for b in 0..m {
                    let di = cidx[b].0 as isize - cidx[a].0 as isize + pu as isize;
                    let dj = cidx[b].1 as isize - cidx[a].1 as isize + pv as isize;
                    hess[ids[a] * wu * wv + dj as usize * wu + di as usize] += vals[a] * vals[b];
                }
            }
        }
        (hess, lin)
    }

    /// Upper-triangular P in triplets (row = var a ≤ col = var b), with the ridge `lambda` on the
    /// diagonal.
    fn hessian_triplets(&self, var: &[usize], ctrl: &[usize], hess: &[f64], lambda: f64) -> Triplets {
        let (nu, nv, pu, pv) = (self.nu, self.nv, self.pu, self.pv);
        let (wu, wv) = (2 * pu + 1, 2 * pv + 1);
        let mut p = Triplets::default();
        for &c in ctrl {
            let a = var[c];
            let (ci, cj) = (c % nu, c / nu);
            for dj in 0..wv {
                for di in 0..wu {
                    let h = hess[a * wu * wv + dj * wu + di];
                    let (bi, bj) = (ci as isize + di as isize - pu as isize, cj as isize + dj as isize - pv as isize);
                    if h == 0.0 || bi < 0 || bj < 0 || bi >= nu as isize || bj >= nv as isize {
                        continue;
                    }
                    let b = var[bj as usize * nu + bi as usize];
                    if b == usize::MAX || b < a {
                        continue;
                    }
                    p.push(a, b, if a == b { h + lambda } else { h });
                }
            }
        }
        p
    }

    /// Constraints for the active points: B_a δ ≤ r_a + E′ and −B_a δ ≤ E′ − r_a; then a trust region
    /// |δ| ≤ D, which keeps directions the data hardly see from running away.
    fn constraints(
        &self,
        var: &[usize],
        nvar: usize,
        act: &[usize],
        r: &[f64],
        emargin: f64,
        d_box: f64,
    ) -> (Triplets, Vec<f64>) {
        let (nx, nu, pu, pv) = (self.grid.nx, self.nu, self.pu, self.pv);
        let mut a = Triplets::default();
        let mut b = Vec::new();
        for (row, &k) in act.iter().enumerate() {
            let (i0, j0) = self.ctrl_of(k);
            let (bk, bl) = (&self.bu.vals[k % nx], &self.bv.vals[k / nx]);
            for t in 0..=pv {
                for s in 0..=pu {
                    let v = var[(j0 + t) * nu + i0 + s];
                    let w = bl[t] * bk[s];
                    if v != usize::MAX && w != 0.0 {
                        a.push(2 * row, v, w);
                        a.push(2 * row + 1, v, -w);
                    }
                }
            }
            b.push(r[k] + emargin);
            b.push(emargin - r[k]);
        }
        let na = act.len();
        for v in 0..nvar {
            a.push(2 * na + 2 * v, v, 1.0);
            a.push(2 * na + 2 * v + 1, v, -1.0);
            b.push(d_box);
            b.push(d_box);
        }
        (a, b)
    }
}

impl Qp {
    /// Solves the QP as it is.
    fn solve(&self) -> Result<(SolverStatus, Vec<f64>, u32, f64)> {
        let pm = self.p.csc(self.nvar, self.nvar);
        let am = self.a.csc(self.nrows, self.nvar);
        let cones = [NonnegativeConeT(self.nrows)];
        solve(&pm, &self.lin, &am, &self.b, &cones)
    }

    /// The penalised version: variables [δ, t], |r_a − B_a δ| ≤ E′ + t_a, t ≥ 0, + M Σ t, with M
    /// large against the multipliers of the hard constraints (≈ Hessian × error).
    fn solve_penalised(self, tol: f64, max_before: f64) -> Result<(SolverStatus, Vec<f64>, u32, f64)> {
        let (nvar, na, nrows) = (self.nvar, self.na, self.nrows);
        let big = 100.0 * self.diag_max.max(1.0) * (tol + max_before);
        let mut lin2 = self.lin.clone();
        lin2.extend(std::iter::repeat_n(big, na));
        let p2 = CscMatrix::new_from_triplets(nvar + na, nvar + na, self.p.rows, self.p.cols, self.p.vals);
        let (mut ai2, mut aj2, mut av2) = (self.a.rows, self.a.cols, self.a.vals);
        for row in 0..na {
            for (rr, col) in [(2 * row, nvar + row), (2 * row + 1, nvar + row), (nrows + row, nvar + row)] {
                ai2.push(rr);
                aj2.push(col);
                av2.push(-1.0);
            }
        }
        let mut b2 = self.b.clone();
        b2.extend(std::iter::repeat_n(0.0, na));
        let a2 = CscMatrix::new_from_triplets(nrows + na, nvar + na, ai2, aj2, av2);
        let cones2 = [NonnegativeConeT(nrows + na)];
        solve(&p2, &lin2, &a2, &b2, &cones2)
    }
}

/// The guarantee with the knot vectors fixed (see the module docs).
#[allow(clippy::too_many_arguments)]
fn enforce_fixed(
    grid: &GridCloud,
    pu: usize,
    ku: &[f64],
    pv: usize,
    kv: &[f64],
    cz: &mut [f64],
    ubar: &[f64],
    vbar: &[f64],
    tol: f64,
    max_rounds: usize,
    deadline: Option<std::time::Instant>,
) -> Result<GuaranteeReport> {
    let (nx, ny) = (grid.nx, grid.ny);
    let (nu, nv) = (ku.len() - pu - 1, kv.len() - pv - 1);
    let (bu, bv) = (basis(pu, ku, ubar), basis(pv, kv, vbar));
    let fx = Fixed { grid, pu, ku, pv, kv, ubar, vbar, nu, nv, bu, bv, tol };
    let mut r = fx.residuals(cz)?;
    let v0 = fx.violators(&r);
    let max_before = worst_known(grid, &r);
    let mut rep = GuaranteeReport {
        violators_before: v0.len(),
        max_error_before_m: max_before,
        rounds: 0,
        qp_solves: 0,
        constrained_points: 0,
        free_control_points: 0,
        status: "none needed".into(),
        qp_seconds: 0.0,
        qp_iterations: 0,
        knots_inserted: [0, 0],
        unmet_count: 0,
        unmet: Vec::new(),
        max_error_after_m: max_before,
        reverted: false,
    };
    if v0.is_empty() {
        return Ok(rep);
    }
    let emargin = tol * (1.0 - 1e-6);
    let d_box = 10.0 * (max_before + tol);
    // Each point's ring (0: not active), whether the part holding it must be solved (again), and
    // whether it is named unmet.
    let mut ring: Vec<u8> = vec![0; nx * ny];
    let mut dirty: Vec<bool> = vec![false; nx * ny];
    let mut unmet: Vec<bool> = vec![false; nx * ny];
    for &k in &v0 {
        ring[k] = 1;
        dirty[k] = true;
    }
    let mut var = vec![usize::MAX; nu * nv];
    let mut mask = vec![false; nx * ny];
    let worst = |r: &[f64]| worst_known(grid, r);
    for round in 1..=max_rounds {
        if deadline.is_some_and(|d| std::time::Instant::now() >= d) {
            rep.status.push_str("; time limit");
            break;
        }
        rep.rounds = round;
        let act: Vec<usize> = (0..nx * ny).filter(|&k| ring[k] > 0 && !unmet[k]).collect();
        let mut comps = fx.components(&act, &ring);
        // a point that joins a part takes the part's widest ring (as one ring for all did before)
        let mut raised = false;
        for c in &comps {
            let top = c.points.iter().map(|&k| ring[k]).max().unwrap_or(1);
            for &k in &c.points {
                raised |= ring[k] < top;
                ring[k] = top;
            }
        }
        if raised {
            comps = fx.components(&act, &ring);
        }
        let before = cz.to_vec();
        let mut r_new = r.clone();
        let (mut na, mut nfree, mut widened, mut stop) = (0usize, 0usize, false, false);
        let mut statuses: Vec<String> = Vec::new();
        let todo: Vec<&Component> = comps.iter().filter(|c| c.points.iter().any(|&k| dirty[k])).collect();
        for comp in todo {
            for (a, &c) in comp.ctrl.iter().enumerate() {
                var[c] = a;
            }
            let nvar = comp.ctrl.len();
            let pts = fx.touched(&comp.ctrl, &mut mask);
            let qp = fx.qp(&var, &comp.ctrl, &pts, &comp.points, &r, emargin, d_box);
            for &c in &comp.ctrl {
                var[c] = usize::MAX;
            }
            na += qp.na;
            nfree += nvar;
            let (status, x, iters, secs) = qp.solve()?;
            rep.qp_solves += 1;
            rep.qp_seconds += secs;
            rep.qp_iterations += iters;
            let infeasible = matches!(status, SolverStatus::PrimalInfeasible | SolverStatus::AlmostPrimalInfeasible);
            let top = comp.points.iter().map(|&k| ring[k]).max().unwrap_or(1);
            let delta = match status {
                SolverStatus::Solved | SolverStatus::AlmostSolved => {
                    statuses.push(format!("{status:?}"));
                    x
                }
                _ if infeasible && top < 3 => {
                    // More freedom first: widen this part's ring and solve it again next round.
                    statuses.push(format!("{status:?}"));
                    for &k in &comp.points {
                        ring[k] = top + 1;
                    }
                    widened = true;
                    continue;
                }
                _ if infeasible => {
                    let (st2, x2, it2, s2) = qp.solve_penalised(tol, max_before)?;
                    rep.qp_solves += 1;
                    rep.qp_seconds += s2;
                    rep.qp_iterations += it2;
                    statuses.push(format!("{status:?}; penalised: {st2:?}"));
                    if !matches!(st2, SolverStatus::Solved | SolverStatus::AlmostSolved) {
                        // Keep this part as it is (the other parts are still solved, then the
                        // rounds end); the report carries the status and the unmet points.
                        stop = true;
                        continue;
                    }
                    for (row, &k) in comp.points.iter().enumerate() {
                        if x2[nvar + row] > 1e-6 * tol {
                            unmet[k] = true;
                        }
                    }
                    x2[..nvar].to_vec()
                }
                // MaxIterations, NumericalError, …: this part stays as it is, the others are still
                // solved, then the rounds end; the status and the points still above E go into the
                // report.
                _ => {
                    statuses.push(format!("{status:?}"));
                    stop = true;
                    continue;
                }
            };
            for (a, &c) in comp.ctrl.iter().enumerate() {
                cz[c] += delta[a];
            }
            fx.update_residuals(cz, &mut r_new, &pts)?;
            for &k in &comp.points {
                dirty[k] = false;
            }
        }
        let mut distinct: Vec<String> = Vec::new();
        for st in statuses {
            if !distinct.contains(&st) {
                distinct.push(st);
            }
        }
        rep.status = distinct.join(", ");
        rep.constrained_points = na;
        rep.free_control_points = nfree;
        // Safeguard against an inaccurate solve: points outside the active set may get worse (the next
        // round constrains them), but not by an order of magnitude; such a round is undone.
        if worst(&r_new) > 10.0 * worst(&r).max(tol) {
            cz.copy_from_slice(&before);
            rep.status.push_str("; round undone (max error grew)");
            break;
        }
        r = r_new;
        if stop {
            break;
        }
        let new: Vec<usize> = fx.violators(&r).into_iter().filter(|&k| !unmet[k]).collect();
        if new.is_empty() && !widened {
            break;
        }
        for k in new {
            ring[k] = ring[k].max(1);
            dirty[k] = true;
        }
    }
    finish_report(&mut rep, grid, &r, tol);
    Ok(rep)
}

/// The largest |residual| at a data point (filled nodes are not data).
fn worst_known(grid: &GridCloud, r: &[f64]) -> f64 {
    r.iter().enumerate().filter(|(k, _)| grid.is_known(*k)).fold(0.0f64, |m, (_, e)| m.max(e.abs()))
}

/// The largest error after the rounds and the data points still above `tol`, worst first.
fn finish_report(rep: &mut GuaranteeReport, grid: &GridCloud, r: &[f64], tol: f64) {
    let nx = grid.nx;
    rep.max_error_after_m = worst_known(grid, r);
    rep.unmet = (0..grid.nx * grid.ny)
        .filter(|&k| r[k].abs() > tol && grid.is_known(k))
        .map(|k| {
            let (i, j) = (k % nx, k / nx);
            UnmetPoint { i, j, x: grid.x(i), y: grid.y(j), error_m: r[k].abs() }
        })
        .collect();
    rep.unmet_count = rep.unmet.len();
    rep.unmet.sort_by(|a, b| b.error_m.total_cmp(&a.error_m));
    rep.unmet.truncate(super::MAX_LISTED_UNMET);
}

fn solve(
    p: &CscMatrix<f64>,
    q: &[f64],
    a: &CscMatrix<f64>,
    b: &[f64],
    cones: &[SupportedConeT<f64>],
) -> Result<(SolverStatus, Vec<f64>, u32, f64)> {
    let settings = DefaultSettings { verbose: false, max_iter: 200, ..DefaultSettings::default() };
    let mut solver = DefaultSolver::new(p, q, a, b, cones, settings)
        .map_err(|e| Error::numerical("max-error guarantee", format!("clarabel setup: {e:?}")))?;
    solver.solve();
    let s = &solver.solution;
    Ok((s.status, s.x.clone(), s.iterations, s.solve_time))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn grid(f: impl Fn(usize, usize) -> f64) -> GridCloud {
        let z = (0..25).map(|k| f(k % 5, k / 5)).collect();
        GridCloud::new(5, 5, 0.0, 0.0, 1.0, 1.0, z).unwrap()
    }
    const P: [f64; 5] = [0.0, 0.25, 0.5, 0.75, 1.0];
    const K: [f64; 4] = [0.0, 0.0, 1.0, 1.0];

    #[test]
    fn nothing_to_do_when_every_point_is_within() {
        let g = grid(|i, j| i as f64 + 2.0 * j as f64);
        // The bilinear patch through the corners reproduces the plane.
        let mut cz = vec![0.0, 4.0, 8.0, 12.0];
        let r = enforce_fixed(&g, 1, &K, 1, &K, &mut cz, &P, &P, 0.1, 5, None).unwrap();
        assert_eq!((r.violators_before, r.qp_solves, r.status.as_str()), (0, 0, "none needed"));
    }

    #[test]
    fn violators_are_brought_within_or_named() {
        // A bump the flat patch misses: feasible with four free control values.
        let g = grid(|i, j| 0.05 * (i + j) as f64);
        let mut cz = vec![1.0; 4];
        let r = enforce_fixed(&g, 1, &K, 1, &K, &mut cz, &P, &P, 0.1, 5, None).unwrap();
        assert!(r.violators_before == 25 && r.unmet.is_empty() && r.max_error_after_m <= 0.1, "{r:?}");
        // A checkerboard of ±1 cannot be met by a bilinear patch within 0.1: the points are named.
        let g = grid(|i, j| if (i + j) % 2 == 0 { 1.0 } else { -1.0 });
        let mut cz = vec![0.0; 4];
        let r = enforce_fixed(&g, 1, &K, 1, &K, &mut cz, &P, &P, 0.1, 8, None).unwrap();
        assert!(!r.unmet.is_empty() && r.status.contains("Infeasible"), "{r:?}");
        assert!(r.unmet.iter().all(|u| u.error_m > 0.1));
    }

    /// Two violations far apart are independent parts: the guarantee over both changes the net by
    /// exactly what it changes for each alone (bit for bit), in as many rounds as the slower one,
    /// solving each part only as often as that part needs: the narrow spike takes two rounds, the
    /// wide bump one, so the wide bump's part is not solved again in the second round. (Both are
    /// 0.3 high: the trust region scales with the largest error.)
    #[test]
    fn far_apart_violations_are_solved_as_independent_parts() {
        let n = 81;
        let params: Vec<f64> = (0..n).map(|k| k as f64 / (n - 1) as f64).collect();
        let p = 2;
        let knots: Vec<f64> = [vec![0.0; p + 1], (1..24).map(|k| k as f64 / 24.0).collect(), vec![1.0; p + 1]].concat();
        let nc = knots.len() - p - 1;
        // 0.3 (1 − d²/r²)² within r of node (ci, cj), 0 beyond: exactly 0 at the other one
        let bump = |ci: usize, cj: usize, r2: f64, i: usize, j: usize| {
            let d2 = (i as f64 - ci as f64).powi(2) + (j as f64 - cj as f64).powi(2);
            0.3 * (1.0 - d2 / r2).max(0.0).powi(2)
        };
        let fit = |f: &dyn Fn(usize, usize) -> f64| {
            let z = (0..n * n).map(|k| f(k % n, k / n)).collect();
            let g = GridCloud::new(n, n, 0.0, 0.0, 1.0, 1.0, z).unwrap();
            let mut cz = vec![0.0; nc * nc];
            let r = enforce_fixed(&g, p, &knots, p, &knots, &mut cz, &params, &params, 0.1, 20, None).unwrap();
            assert!(r.unmet.is_empty() && r.max_error_after_m <= 0.1, "{r:?}");
            (cz, r)
        };
        let (a, ra) = fit(&|i, j| bump(9, 10, 8.0, i, j));
        let (b, rb) = fit(&|i, j| -bump(70, 68, 60.0, i, j));
        let (both, r2) = fit(&|i, j| bump(9, 10, 8.0, i, j) - bump(70, 68, 60.0, i, j));
        for c in 0..nc * nc {
            assert!(a[c] == 0.0 || b[c] == 0.0, "the parts overlap at control point {c}");
            assert_eq!(both[c].to_bits(), (a[c] + b[c]).to_bits(), "control point {c}");
        }
        assert!(ra.rounds >= 2 && rb.rounds == 1, "{ra:?}\n{rb:?}");
        assert_eq!(r2.rounds, ra.rounds);
        assert_eq!(r2.qp_solves, ra.qp_solves + rb.qp_solves, "{ra:?}\n{rb:?}\n{r2:?}");
    }

    /// The residuals of a round, updated at the nodes its free values touch, are those of a full
    /// evaluation bit for bit; the objective over those nodes is the one over every node.
    #[test]
    fn residuals_updated_where_the_free_values_touch_are_a_full_evaluation() {
        let (nx, ny) = (37, 29);
        let ubar: Vec<f64> = (0..nx).map(|k| k as f64 / (nx - 1) as f64).collect();
        let vbar: Vec<f64> = (0..ny).map(|k| k as f64 / (ny - 1) as f64).collect();
        let z: Vec<f64> = (0..nx * ny).map(|k| ((k % nx) as f64 * 0.37).sin() * 3.0 + (k / nx) as f64 * 0.1).collect();
        let g = GridCloud::new(nx, ny, 0.0, 0.0, 1.0, 1.0, z).unwrap();
        for p in [2usize, 3] {
            let ku = [vec![0.0; p + 1], vec![0.2, 0.35, 0.5, 0.5, 0.8], vec![1.0; p + 1]].concat();
            let kv = [vec![0.0; p + 1], vec![0.3, 0.6], vec![1.0; p + 1]].concat();
            let (nu, nv) = (ku.len() - p - 1, kv.len() - p - 1);
            let (bu, bv) = (basis(p, &ku, &ubar), basis(p, &kv, &vbar));
            let fx =
                Fixed { grid: &g, pu: p, ku: &ku, pv: p, kv: &kv, ubar: &ubar, vbar: &vbar, nu, nv, bu, bv, tol: 0.1 };
            let mut cz: Vec<f64> = (0..nu * nv).map(|c| (c as f64 * 0.7).cos()).collect();
            let mut r = fx.residuals(&cz).unwrap();
            // Free values around two control points, one at a corner.
            let mut var = vec![usize::MAX; nu * nv];
            let ctrl = [0, 1, nu, 3 * nu + 4, 3 * nu + 5, 4 * nu + 4];
            let nvar = ctrl.len();
            for (a, &c) in ctrl.iter().enumerate() {
                var[c] = a;
            }
            let mut mask = vec![false; nx * ny];
            let pts = fx.touched(&ctrl, &mut mask);
            assert!(mask.iter().all(|m| !m));
            assert!(!pts.is_empty() && pts.len() < nx * ny);
            let all: Vec<usize> = (0..nx * ny).collect();
            assert_eq!(fx.objective(&var, nvar, &pts, &r), fx.objective(&var, nvar, &all, &r));
            for (c, &a) in var.iter().enumerate() {
                if a != usize::MAX {
                    cz[c] += 0.3 + a as f64 * 0.01;
                }
            }
            let full = fx.residuals(&cz).unwrap();
            assert_ne!(full, r);
            fx.update_residuals(&cz, &mut r, &pts).unwrap();
            assert_eq!(
                r.iter().map(|x| x.to_bits()).collect::<Vec<_>>(),
                full.iter().map(|x| x.to_bits()).collect::<Vec<_>>()
            );
        }
    }
}
