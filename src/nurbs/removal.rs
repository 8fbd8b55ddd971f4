//! Knot removal for surfaces with Tiller's error bound (eqs 11–14) and the paper's Algorithm 1, in
//! both parameter directions.
//!
//! Removing one occurrence of the knot `u_r` (multiplicity `s`) from every row curve of the net gives
//! per-row distances `B_r^j` (The NURBS Book A5.8 with one removal). Tiller's bound on the change of the
//! surface at `(u, v)` is
//!
//! * `(p + s)` even, `k = (p + s)/2`: `φ₁ = N_{r−k,p}(u) Σ_j N_{j,q}(v) B_r^j`,
//! * `(p + s)` odd, `k = (p + s + 1)/2`: `φ₂ = (1 − α_{r−k+1}) N_{r−k+1,p}(u) Σ_j N_{j,q}(v) B_r^j`,
//!
//! with the basis functions of the knot vectors *before* the removal. Each data point carries an
//! accumulated error `e_kl` (its error before removal plus every bound added since); a knot is removed
//! only if every affected `e_kl + φ ≤ E`, so after the call no data point's error exceeds `E` unless it
//! did before. Candidates are tried smallest bound first across both directions (the ranking key of a
//! knot is `c · max_j B_r^j`, refreshed exactly before each attempt); a knot that fails is flagged
//! (`B_r = ∞`) and never tried again in this call, as in Algorithm 1.
//!
//! The control net of a height-field fit is handled through its z coordinates only: x and y are linear
//! in u and v, linear functions are reproduced exactly by every knot vector, so their part of every
//! `B_r^j` is zero and their new control values are again the Greville abscissae.
//!
//! Removal never moves memory: control columns and rows stay in place and an index list of the live
//! ones is edited, so one removal costs O(p · rows) rather than O(size of the net).

use super::knots::{NB, basis_funs, find_span};
use super::tol;

/// Counters returned by [`remove_knots`].
#[derive(Debug, Clone, Copy, Default, serde::Serialize)]
pub struct RemovalStats {
    /// Knot occurrences removed along u and v.
    pub removed: [usize; 2],
    /// Attempts refused because some data point's accumulated error would exceed E.
    pub flagged: [usize; 2],
    /// Exact key evaluations (one pass over every curve each), including re-rankings of stale keys.
    pub key_evaluations: usize,
}

/// One parameter direction of the removal state.
struct Dir {
    p: usize,
    knots: Vec<f64>,
    /// Physical indices of the live control columns (u) or rows (v), in order.
    live: Vec<usize>,
    params: Vec<f64>,
    spans: Vec<usize>,
    basis: Vec<[f64; NB]>,
    /// Distinct interior knot values still present and not flagged, with their ranking keys.
    cands: Vec<(f64, f64)>,
}

impl Dir {
    fn new(p: usize, knots: Vec<f64>, params: &[f64]) -> Self {
        let n = knots.len() - p - 1;
        let (a, b) = (knots[p], knots[n]);
        let mut cands: Vec<(f64, f64)> = Vec::new();
        for &k in &knots {
            if k > a && k < b && cands.last().is_none_or(|c| c.0 != k) {
                cands.push((k, 0.0));
            }
        }
        let mut d = Dir {
            p,
            knots,
            live: (0..n).collect(),
            params: params.to_vec(),
            spans: vec![0; params.len()],
            basis: vec![[0.0; NB]; params.len()],
            cands,
        };
        d.refresh_basis();
        d
    }

    fn refresh_basis(&mut self) {
        for (k, &u) in self.params.iter().enumerate() {
            let s = find_span(self.p, &self.knots, u);
            self.spans[k] = s;
            basis_funs(self.p, &self.knots, s, u, &mut self.basis[k]);
        }
    }

    /// Removes the knot at index `r` and updates spans and basis values: parameters left of
    /// `knots[r − p]` keep both, those at or right of `knots[r + p]` keep their basis values and
    /// their span index drops by one, and only those in between (and the last one, whose span is
    /// the last non-degenerate one) are recomputed.
    fn remove_knot(&mut self, r: usize) {
        let p = self.p;
        let u_lo = self.knots[r.saturating_sub(p)];
        let u_hi = self.knots[(r + p).min(self.knots.len() - 1)];
        self.knots.remove(r);
        let n = self.params.len();
        let k_lo = self.params.partition_point(|&u| u < u_lo);
        let k_hi = self.params.partition_point(|&u| u < u_hi).max(k_lo);
        for k in k_lo..n {
            if k >= k_hi && k + 1 < n {
                self.spans[k] -= 1;
            } else {
                let u = self.params[k];
                let s = find_span(p, &self.knots, u);
                self.spans[k] = s;
                basis_funs(p, &self.knots, s, u, &mut self.basis[k]);
            }
        }
    }

    /// `(r, s)`: index of the last occurrence of `u` and its multiplicity.
    fn locate(&self, u: f64) -> (usize, usize) {
        let r = self.knots.partition_point(|&k| k <= u) - 1;
        let first = self.knots.partition_point(|&k| k < u);
        (r, r + 1 - first)
    }

    /// `N_{i,p}(params[k])` from the cached basis.
    #[inline]
    fn n_at(&self, i: usize, k: usize) -> f64 {
        let s = self.spans[k];
        if i + self.p >= s && i <= s { self.basis[k][i + self.p - s] } else { 0.0 }
    }
}

/// Visits every data point `(index, N_k · Σ_l)` of a removal strip in memory order; stops early
/// (returning false) when `f` does. `nks` are `(k, N(ū_k))` along `dir`, `sums` the across sums.
#[inline]
fn strip_all(dir: usize, nx: usize, nks: &[(usize, f64)], sums: &[f64], mut f: impl FnMut(usize, f64) -> bool) -> bool {
    if dir == 0 {
        for (l, &sl) in sums.iter().enumerate() {
            let row = l * nx;
            for &(k, nk) in nks {
                if !f(row + k, nk * sl) {
                    return false;
                }
            }
        }
    } else {
        for &(k, nk) in nks {
            let row = k * nx;
            for (l, &sl) in sums.iter().enumerate() {
                if !f(row + l, nk * sl) {
                    return false;
                }
            }
        }
    }
    true
}

/// Data of one removal attempt on one curve (A5.8, one removal).
struct Step {
    first: usize,
    last: usize,
    /// The control point dropped after the save loop. A5.8 drops `fout = (2r − s − p)/2`; in the odd
    /// case `(p + s)` odd that keeps the right-hand recurrence's value of the new point `Q_fout`, and
    /// the deviation then sits on `N_fout`, not where Tiller's bound puts it. Dropping `fout + 1`
    /// instead keeps the left value, every other new point reproduces the old net exactly under knot
    /// reinsertion, and the change is exactly `(1 − α_{fout+1}) N_{fout+1,p}(u) (Q^L − Q^R)` — the
    /// bound of eq. 14. (Checked point by point in `curve_tests`.)
    drop: usize,
    /// Index of the basis function in Tiller's bound and its factor (1 or 1 − α).
    bound_index: usize,
    bound_factor: f64,
}

fn step(d: &Dir, r: usize, s: usize) -> Step {
    let p = d.p;
    let first = r - p;
    let last = r - s;
    let fout = (2 * r - s - p) / 2;
    let u = d.knots[r];
    let (bound_index, bound_factor, drop) = if (p + s).is_multiple_of(2) {
        (fout, 1.0, fout)
    } else {
        let i = fout + 1;
        let alpha = (u - d.knots[i]) / (d.knots[i + p + 1] - d.knots[i]);
        (i, 1.0 - alpha, fout + 1)
    };
    Step { first, last, drop, bound_index, bound_factor }
}

/// A5.8 on one curve: `local` holds control values `first − 1 ..= last + 1`; returns `B` and writes the
/// new values of `first ..= last` into `out` (the value at `Step::drop` is dropped afterwards by the caller).
#[inline]
fn remove_local(d: &Dir, r: usize, st: &Step, local: &[f64], out: &mut [f64]) -> f64 {
    let p = d.p;
    let kn = &d.knots;
    let u = kn[r];
    let off = st.first - 1;
    let mut temp = [0.0; 2 * NB + 2];
    let nl = st.last + 1 - off;
    temp[0] = local[0];
    temp[nl] = local[nl];
    let (mut i, mut j) = (st.first, st.last);
    let (mut ii, mut jj) = (1usize, nl - 1);
    while j > i {
        let alfi = (u - kn[i]) / (kn[i + p + 1] - kn[i]);
        let alfj = (u - kn[j]) / (kn[j + p + 1] - kn[j]);
        temp[ii] = (local[i - off] - (1.0 - alfi) * temp[ii - 1]) / alfi;
        temp[jj] = (local[j - off] - alfj * temp[jj + 1]) / (1.0 - alfj);
        i += 1;
        ii += 1;
        j -= 1;
        jj -= 1;
    }
    let b = if j < i {
        (temp[ii - 1] - temp[jj + 1]).abs()
    } else {
        let alfi = (u - kn[i]) / (kn[i + p + 1] - kn[i]);
        (local[i - off] - (alfi * temp[ii + 1] + (1.0 - alfi) * temp[ii - 1])).abs()
    };
    // New control values (the book's save loop): left side from the left recurrence, right side
    // from the right one; an untouched middle value (even case) is the one removed.
    out[..=st.last - st.first].copy_from_slice(&local[1..=st.last - st.first + 1]);
    let (mut i, mut j) = (st.first, st.last);
    while j > i {
        out[i - st.first] = temp[i - off];
        out[j - st.first] = temp[j - off];
        i += 1;
        j -= 1;
    }
    b
}

/// Knot removal state over a z control net.
pub(crate) struct Removal<'a> {
    dirs: [Dir; 2],
    /// Physical net, `z[row_phys · stride + col_phys]`.
    z: Vec<f64>,
    stride: usize,
    /// Accumulated error per data point, `err[l·nx + k]`.
    pub(crate) err: &'a mut [f64],
    /// Whether a point's error is an accumulated bound (true) or its actual error (false).
    stale: Vec<bool>,
    nx: usize,
    tol: f64,
    /// Data heights `[l·nx + k]`, for refreshing errors from the actual surface.
    data: Option<&'a [f64]>,
    pub(crate) stats: RemovalStats,
}

impl<'a> Removal<'a> {
    /// Sets up removal for the net `z[j·n_u + i]` with knots `ku`, `kv`, data parameters `ubar`, `vbar`
    /// and accumulated errors `err` (modified in place).
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn new(
        pu: usize,
        ku: Vec<f64>,
        pv: usize,
        kv: Vec<f64>,
        z: Vec<f64>,
        ubar: &[f64],
        vbar: &[f64],
        err: &'a mut [f64],
        tol: f64,
    ) -> Self {
        let stride = ku.len() - pu - 1;
        let du = Dir::new(pu, ku, ubar);
        let dv = Dir::new(pv, kv, vbar);
        let stale = vec![false; err.len()];
        Removal {
            dirs: [du, dv],
            z,
            stride,
            err,
            stale,
            nx: ubar.len(),
            tol,
            data: None,
            stats: RemovalStats::default(),
        }
    }

    /// Lets a failed check refresh the errors on its strip from the actual surface (beyond the
    /// paper, which only accumulates bounds); `data` are the heights `[l·nx + k]`.
    pub(crate) fn with_data(mut self, data: &'a [f64]) -> Self {
        self.data = Some(data);
        self
    }

    /// The surface's height at data node `(k, l)` from the current net.
    #[inline]
    fn eval_at(&self, k: usize, l: usize) -> f64 {
        let (du, dv) = (&self.dirs[0], &self.dirs[1]);
        let (su, sv) = (du.spans[k], dv.spans[l]);
        let mut s = 0.0;
        for t in 0..=dv.p {
            let row = dv.live[sv - dv.p + t] * self.stride;
            let mut r = 0.0;
            for a in 0..=du.p {
                r += du.basis[k][a] * self.z[row + du.live[su - du.p + a]];
            }
            s += dv.basis[l][t] * r;
        }
        s
    }

    #[inline]
    fn at(&self, dir: usize, a: usize, c: usize) -> f64 {
        let (along, across) = (&self.dirs[dir].live, &self.dirs[1 - dir].live);
        if dir == 0 { self.z[across[c] * self.stride + along[a]] } else { self.z[along[a] * self.stride + across[c]] }
    }

    #[inline]
    fn set(&mut self, dir: usize, a: usize, c: usize, v: f64) {
        let idx = if dir == 0 {
            self.dirs[1].live[c] * self.stride + self.dirs[0].live[a]
        } else {
            self.dirs[1].live[a] * self.stride + self.dirs[0].live[c]
        };
        self.z[idx] = v;
    }

    /// `B_r^c` for the curves `c` in `curves` (all when `None`) of knot value `u` in direction `dir`.
    fn bounds(&self, dir: usize, u: f64, curves: Option<std::ops::Range<usize>>, out: &mut Vec<f64>) -> Step {
        self.bounds_new(dir, u, curves, out, None)
    }

    /// As [`Self::bounds`], also keeping every curve's new control values `first ..= last` in `newvals`.
    fn bounds_new(
        &self,
        dir: usize,
        u: f64,
        curves: Option<std::ops::Range<usize>>,
        out: &mut Vec<f64>,
        mut newvals: Option<&mut Vec<f64>>,
    ) -> Step {
        let d = &self.dirs[dir];
        let (r, s) = d.locate(u);
        let st = step(d, r, s);
        let nc = self.dirs[1 - dir].live.len();
        let range = curves.unwrap_or(0..nc);
        let w = st.last - st.first + 1;
        out.clear();
        if let Some(nv) = newvals.as_deref_mut() {
            nv.clear();
        }
        let mut local = [0.0; 2 * NB + 2];
        let mut new = [0.0; 2 * NB + 2];
        for c in range {
            for (t, a) in (st.first - 1..=st.last + 1).enumerate() {
                local[t] = self.at(dir, a, c);
            }
            out.push(remove_local(d, r, &st, &local, &mut new));
            if let Some(nv) = newvals.as_deref_mut() {
                nv.extend_from_slice(&new[..w]);
            }
        }
        st
    }

    fn key(&self, dir: usize, u: f64, buf: &mut Vec<f64>) -> f64 {
        let st = self.bounds(dir, u, None, buf);
        st.bound_factor * buf.iter().cloned().fold(0.0, f64::max)
    }

    /// Runs Algorithm 1: removes knots, smallest bound first over both directions, while every data
    /// point's accumulated error stays within the tolerance.
    pub(crate) fn run(&mut self) {
        let mut buf = Vec::new();
        let mut newvals = Vec::new();
        for dir in 0..2 {
            let keys: Vec<f64> = self.dirs[dir].cands.iter().map(|c| self.key(dir, c.0, &mut buf)).collect();
            for (c, k) in self.dirs[dir].cands.iter_mut().zip(keys) {
                c.1 = k;
            }
        }
        loop {
            // Smallest key over both directions.
            let mut best: Option<(usize, usize, f64)> = None;
            for dir in 0..2 {
                for (i, c) in self.dirs[dir].cands.iter().enumerate() {
                    if best.is_none_or(|b| c.1 < b.2) {
                        best = Some((dir, i, c.1));
                    }
                }
            }
            let Some((dir, ci, key)) = best else { break };
            let u = self.dirs[dir].cands[ci].0;
            let st = self.bounds_new(dir, u, None, &mut buf, Some(&mut newvals));
            self.stats.key_evaluations += 1;
            let exact = st.bound_factor * buf.iter().cloned().fold(0.0, f64::max);
            if exact > key * (1.0 + tol::ROUND_REL) + tol::ROUND_ABS {
                // The key was a stale estimate; re-rank with the exact value.
                self.dirs[dir].cands[ci].1 = exact;
                let smaller_elsewhere = self.dirs.iter().flat_map(|d| d.cands.iter()).any(|c| c.1 < exact);
                if smaller_elsewhere {
                    continue;
                }
            }
            if self.try_remove(dir, u, st, &mut buf, &newvals) {
                self.stats.removed[dir] += 1;
            } else {
                self.stats.flagged[dir] += 1;
                self.dirs[dir].cands.remove(ci);
            }
            if self.dirs[0].cands.is_empty() && self.dirs[1].cands.is_empty() {
                break;
            }
        }
    }

    /// One attempt: checks Tiller's bound against the accumulated errors and removes the knot if it fits.
    /// `st`, `buf` and `newvals` are the step, the bounds `B^c` and the new control values of every
    /// curve, as computed by [`Self::bounds_new`] on the current state.
    fn try_remove(&mut self, dir: usize, u: f64, st: Step, buf: &mut [f64], newvals: &[f64]) -> bool {
        let (d, o) = (&self.dirs[dir], &self.dirs[1 - dir]);
        // Σ_j N_{j,q}(v̄_l) B^j for every across-direction data parameter l.
        let sums: Vec<f64> = (0..o.params.len())
            .map(|l| {
                let s = o.spans[l];
                (0..=o.p).map(|t| o.basis[l][t] * buf[s - o.p + t]).sum::<f64>()
            })
            .collect();
        // Data parameters along `dir` inside the support of N_{bound_index}.
        let (lo, hi) = (d.knots[st.bound_index], d.knots[st.bound_index + d.p + 1]);
        let k0 = d.params.partition_point(|&t| t < lo);
        let k1 = d.params.partition_point(|&t| t <= hi);
        let nx = self.nx;
        // N_{bound_index}(ū_k) times the bound factor on the strip.
        let nks: Vec<(usize, f64)> =
            (k0..k1).map(|k| (k, st.bound_factor * d.n_at(st.bound_index, k))).filter(|&(_, nk)| nk != 0.0).collect();
        let tol = self.tol;
        let mut violators: Vec<(usize, f64)> = Vec::new();
        strip_all(dir, nx, &nks, &sums, |i, phi| {
            if self.err[i] + phi > tol {
                violators.push((i, phi));
            }
            true
        });
        if !violators.is_empty() {
            // The accumulated bounds over-count (they add magnitudes of changes of either sign). With
            // the data at hand, replace a violator's bound by its actual error and check again: still
            // rigorous, since |z − Ŝ| ≤ |z − S| + φ. A violator whose error is already the actual one
            // cannot improve, so the knot stays.
            let Some(data) = self.data else { return false };
            if violators.iter().any(|&(i, _)| !self.stale[i]) {
                return false;
            }
            for &(i, phi) in &violators {
                let actual = (data[i] - self.eval_at(i % nx, i / nx)).abs();
                self.err[i] = self.err[i].min(actual);
                self.stale[i] = false;
                if self.err[i] + phi > tol {
                    return false;
                }
            }
        }
        let (err, stale) = (&mut *self.err, &mut self.stale);
        strip_all(dir, nx, &nks, &sums, |i, phi| {
            err[i] += phi;
            stale[i] = true;
            true
        });
        // Apply the removal to every curve.
        let (r, _) = self.dirs[dir].locate(u);
        let nc = self.dirs[1 - dir].live.len();
        let w = st.last - st.first + 1;
        for c in 0..nc {
            for a in st.first..=st.last {
                self.set(dir, a, c, newvals[c * w + a - st.first]);
            }
        }
        {
            let dm = &mut self.dirs[dir];
            dm.live.remove(st.drop);
            dm.remove_knot(r);
            if !dm.knots.contains(&u) {
                dm.cands.retain(|c| c.0 != u);
            }
            if cfg!(test) {
                let (spans, basis) = (dm.spans.clone(), dm.basis.clone());
                dm.refresh_basis();
                debug_assert!(spans == dm.spans && basis == dm.basis, "incremental basis refresh differs");
            }
        }
        // Keys are not refreshed here (neither the neighbours' nor the other direction's): the exact key
        // of a candidate is recomputed before every attempt and a stale one re-ranked (see `run`), so
        // the knot tried is always the one with the smallest exact bound among the current keys.
        true
    }

    /// The reduced net: knots `(ku, kv)` and control values `[j·n_u + i]`.
    pub(crate) fn into_net(self) -> (Vec<f64>, Vec<f64>, Vec<f64>, RemovalStats) {
        let [du, dv] = self.dirs;
        let mut z = Vec::with_capacity(du.live.len() * dv.live.len());
        for &rj in &dv.live {
            for &ci in &du.live {
                z.push(self.z[rj * self.stride + ci]);
            }
        }
        (du.knots, dv.knots, z, self.stats)
    }
}

/// Algorithm 1 on its own: removes knots from a graph surface fitted to `grid` (nodes at the affine
/// parameters of their x, y) while no node whose vertical error is within `tol` gets past it. The
/// starting error of each node is its current vertical error. Returns the reduced surface.
pub fn remove_knots(
    surface: &super::NurbsSurface,
    grid: &crate::terrain::GridCloud,
    tol: f64,
) -> crate::Result<(super::NurbsSurface, RemovalStats)> {
    if !surface.is_graph() {
        return Err(crate::Error::input("knot removal", "needs a non-rational graph surface (a height-field fit)"));
    }
    let ubar: Vec<f64> = (0..grid.nx).map(|i| surface.affine_params(grid.x(i), grid.y0).0).collect();
    let vbar: Vec<f64> = (0..grid.ny).map(|j| surface.affine_params(grid.x0, grid.y(j)).1).collect();
    let mut err: Vec<f64> = super::error_grid(surface, grid).iter().map(|e| e.abs()).collect();
    let mut rm = Removal::new(
        surface.degree_u(),
        surface.knots_u().to_vec(),
        surface.degree_v(),
        surface.knots_v().to_vec(),
        surface.control_z().to_vec(),
        &ubar,
        &vbar,
        &mut err,
        tol,
    )
    .with_data(&grid.z);
    rm.run();
    let (ku, kv, z, st) = rm.into_net();
    let s = super::NurbsSurface::from_heights(
        surface.degree_u(),
        surface.degree_v(),
        ku,
        kv,
        z,
        crate::terrain::Surface::extent(surface),
    )?;
    Ok((s, st))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nurbs::elevate::elevate_surface;

    /// Surface value at `(u, v)` of the net `z[j·n_u + i]`.
    fn eval(pu: usize, ku: &[f64], pv: usize, kv: &[f64], z: &[f64], u: f64, v: f64) -> f64 {
        let nu = ku.len() - pu - 1;
        let (su, sv) = (find_span(pu, ku, u), find_span(pv, kv, v));
        let (mut bu, mut bv) = ([0.0; NB], [0.0; NB]);
        basis_funs(pu, ku, su, u, &mut bu);
        basis_funs(pv, kv, sv, v, &mut bv);
        let mut s = 0.0;
        for t in 0..=pv {
            for r in 0..=pu {
                s += bv[t] * bu[r] * z[(sv - pv + t) * nu + su - pu + r];
            }
        }
        s
    }

    /// Removal from multiple knots (s = 1..p, both parities of p + s): the actual change at every data
    /// point stays within the accumulated bound, hence within E.
    #[test]
    fn bound_holds_for_multiple_knots_of_either_parity() {
        let n = 24;
        let params: Vec<f64> = (0..n).map(|k| k as f64 / (n - 1) as f64).collect();
        let interior: Vec<f64> = (1..8).map(|k| k as f64 / 8.0).collect();
        let k1: Vec<f64> = [vec![0.0; 2], interior.clone(), vec![1.0; 2]].concat();
        let n1 = k1.len() - 2;
        let g = crate::nurbs::knots::greville(1, &k1);
        let z1: Vec<f64> =
            (0..n1 * n1).map(|k| 0.3 * (3.0 * g[k % n1]).sin() * (2.0 * g[k / n1]).cos() + 0.05 * g[k % n1]).collect();
        for (t, tol) in [(1usize, 0.02), (2, 0.05), (1, 0.2)] {
            let (ku, kv, z) = elevate_surface(1, &k1, 1, &k1, &z1, t, t);
            let p = 1 + t;
            let mut err = vec![0.0; n * n];
            let mut rm = Removal::new(p, ku.clone(), p, kv.clone(), z.clone(), &params, &params, &mut err, tol);
            rm.run();
            let (ku2, kv2, z2, st) = rm.into_net();
            assert!(st.removed[0] + st.removed[1] > 0, "degree {p}, E {tol}: nothing removed");
            for l in 0..n {
                for k in 0..n {
                    let (u, v) = (params[k], params[l]);
                    let d = (eval(p, &ku, p, &kv, &z, u, v) - eval(p, &ku2, p, &kv2, &z2, u, v)).abs();
                    assert!(
                        d <= err[l * n + k] + 1e-12 && d <= tol + 1e-12,
                        "degree {p}: change {d} at ({k}, {l}) bound {} stats {st:?} ku {ku:?} ku2 {ku2:?} kv2 {kv2:?}",
                        err[l * n + k]
                    );
                }
            }
        }
    }
}

#[cfg(test)]
mod curve_tests {
    use super::*;
    use crate::nurbs::elevate::elevate_curve;

    fn eval1(p: usize, k: &[f64], c: &[f64], u: f64) -> f64 {
        let s = find_span(p, k, u);
        let mut b = [0.0; NB];
        basis_funs(p, k, s, u, &mut b);
        (0..=p).map(|r| b[r] * c[s - p + r]).sum()
    }
    fn n_i(p: usize, k: &[f64], i: usize, u: f64) -> f64 {
        let s = find_span(p, k, u);
        let mut b = [0.0; NB];
        basis_funs(p, k, s, u, &mut b);
        if i + p >= s && i <= s { b[i + p - s] } else { 0.0 }
    }

    #[test]
    fn single_removal_bound_on_curves() {
        let k1 = vec![0.0, 0.0, 0.2, 0.4, 0.6, 0.8, 1.0, 1.0];
        let c1 = vec![0.0, 0.3, 0.1, 0.5, 0.2, 0.6];
        for t in 0..3 {
            let (k, c) = elevate_curve(1, &k1, &c1, 1, t);
            let p = 1 + t;
            let params: Vec<f64> = (0..=200).map(|i| i as f64 / 200.0).collect();
            // Remove every knot occurrence in turn (multiplicities p, p − 1, …, 1), checking each step.
            let (mut k, mut c) = (k, c);
            let values: Vec<f64> = Dir::new(p, k.clone(), &params).cands.iter().map(|c| c.0).collect();
            for u in values.into_iter().flat_map(|u| std::iter::repeat_n(u, p)) {
                let d = Dir::new(p, k.clone(), &params);
                if !d.knots.contains(&u) {
                    continue;
                }
                let (r, s) = d.locate(u);
                let st = step(&d, r, s);
                let local: Vec<f64> = (st.first - 1..=st.last + 1).map(|i| c[i]).collect();
                let mut out = [0.0; 2 * NB + 2];
                let b = remove_local(&d, r, &st, &local, &mut out);
                let mut c2 = c.clone();
                for a in st.first..=st.last {
                    c2[a] = out[a - st.first];
                }
                c2.remove(st.drop);
                let mut k2 = k.clone();
                k2.remove(r);
                for &x in &params {
                    let diff = (eval1(p, &k, &c, x) - eval1(p, &k2, &c2, x)).abs();
                    let bound = st.bound_factor * n_i(p, &k, st.bound_index, x) * b;
                    assert!(diff <= bound + 1e-12, "p {p} s {s} r {r} u {u}: diff {diff} bound {bound} at {x}; {k:?}");
                }
                (k, c) = (k2, c2);
            }
        }
    }
}
