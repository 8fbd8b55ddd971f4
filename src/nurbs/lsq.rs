//! Global least-squares approximation (eqs 15–17; The NURBS Book §9.4.1/§9.4.3): each curve keeps its
//! end points on the end data points, the interior control points solve `(NᵀN) P = R`. `NᵀN` is banded
//! (half-bandwidth p) and the same for every row of a grid, so it is factored once (banded Cholesky)
//! and the factor is reused for every row, then for every column: never a dense system over all
//! control points.

use super::knots::{NB, basis_funs, find_span};
use crate::{Error, Result};

/// A banded symmetric positive definite matrix factored as `L Lᵀ`.
#[derive(Debug, Clone)]
pub(crate) struct BandedCholesky {
    n: usize,
    bw: usize,
    /// `l[i·(bw+1) + d] = L(i, i − d)`.
    l: Vec<f64>,
}

impl BandedCholesky {
    /// Factors the matrix given in the same band layout (`a[i·(bw+1) + d] = A(i, i − d)`).
    pub(crate) fn factor(n: usize, bw: usize, mut a: Vec<f64>) -> Result<Self> {
        let w = bw + 1;
        let max_diag = (0..n).map(|i| a[i * w]).fold(0.0, f64::max);
        for i in 0..n {
            let j0 = i.saturating_sub(bw);
            for j in j0..=i {
                let mut s = a[i * w + (i - j)];
                let k0 = j0.max(j.saturating_sub(bw));
                for k in k0..j {
                    s -= a[i * w + (i - k)] * a[j * w + (j - k)];
                }
                if i == j {
                    if s.is_nan() || s <= 1e-13 * max_diag {
                        return Err(Error::numerical(
                            "least squares",
                            format!(
                                "NᵀN is singular at control point {} (pivot {s:e}): too few data in its support",
                                i + 1
                            ),
                        ));
                    }
                    a[i * w] = s.sqrt();
                } else {
                    a[i * w + (i - j)] = s / a[j * w];
                }
            }
        }
        Ok(BandedCholesky { n, bw, l: a })
    }

    /// Solves `A X = B` in place for `nrhs` right-hand sides stored `b[i·nrhs + c]`.
    pub(crate) fn solve_multi(&self, b: &mut [f64], nrhs: usize) {
        self.forward_multi(b, nrhs);
        let w = self.bw + 1;
        let mut acc = vec![0.0; nrhs];
        for i in (0..self.n).rev() {
            acc.copy_from_slice(&b[i * nrhs..(i + 1) * nrhs]);
            for k in i + 1..(i + 1 + self.bw).min(self.n) {
                let lki = self.l[k * w + (k - i)];
                let bk = &b[k * nrhs..(k + 1) * nrhs];
                for (a, &x) in acc.iter_mut().zip(bk) {
                    *a -= lki * x;
                }
            }
            let d = self.l[i * w];
            for (dst, a) in b[i * nrhs..(i + 1) * nrhs].iter_mut().zip(&acc) {
                *dst = a / d;
            }
        }
    }

    /// Forward substitution only: `B ← L⁻¹ B` (same layout as [`Self::solve_multi`]).
    pub(crate) fn forward_multi(&self, b: &mut [f64], nrhs: usize) {
        let w = self.bw + 1;
        let mut acc = vec![0.0; nrhs];
        for i in 0..self.n {
            acc.copy_from_slice(&b[i * nrhs..(i + 1) * nrhs]);
            for k in i.saturating_sub(self.bw)..i {
                let lik = self.l[i * w + (i - k)];
                let bk = &b[k * nrhs..(k + 1) * nrhs];
                for (a, &x) in acc.iter_mut().zip(bk) {
                    *a -= lik * x;
                }
            }
            let d = self.l[i * w];
            for (dst, a) in b[i * nrhs..(i + 1) * nrhs].iter_mut().zip(&acc) {
                *dst = a / d;
            }
        }
    }
}

/// Least-squares approximation of many curves sampled at the same parameters with one knot vector.
#[derive(Debug, Clone)]
pub(crate) struct CurveFitter {
    p: usize,
    n_ctrl: usize,
    spans: Vec<usize>,
    basis: Vec<[f64; NB]>,
    chol: Option<BandedCholesky>,
}

impl CurveFitter {
    /// Sets up and factors `NᵀN` for knots `k` (degree `p`) and data parameters `params` (first and last
    /// at the domain ends). Fails when the Schoenberg–Whitney condition does not hold.
    pub(crate) fn new(p: usize, k: &[f64], params: &[f64]) -> Result<Self> {
        let n_ctrl = k.len() - p - 1;
        let m = params.len();
        if m < n_ctrl {
            return Err(Error::numerical(
                "least squares",
                format!("{n_ctrl} control points for {m} data points: the system is underdetermined"),
            ));
        }
        let mut spans = Vec::with_capacity(m);
        let mut basis = Vec::with_capacity(m);
        for &u in params {
            let s = find_span(p, k, u);
            let mut b = [0.0; NB];
            basis_funs(p, k, s, u, &mut b);
            spans.push(s);
            basis.push(b);
        }
        schoenberg_whitney(p, n_ctrl, &spans, &basis)?;
        let ni = n_ctrl.saturating_sub(2); // interior unknowns 1..=n-1
        let chol = if ni > 0 {
            let w = p + 1;
            let mut a = vec![0.0; ni * w];
            for kk in 1..m - 1 {
                let s = spans[kk];
                for r1 in 0..=p {
                    let i1 = s - p + r1;
                    if i1 == 0 || i1 >= n_ctrl - 1 {
                        continue;
                    }
                    for r2 in 0..=r1 {
                        let i2 = s - p + r2;
                        if i2 == 0 {
                            continue;
                        }
                        a[(i1 - 1) * w + (i1 - i2)] += basis[kk][r1] * basis[kk][r2];
                    }
                }
            }
            Some(BandedCholesky::factor(ni, p, a)?)
        } else {
            None
        };
        Ok(CurveFitter { p, n_ctrl, spans, basis, chol })
    }

    pub(crate) fn n_ctrl(&self) -> usize {
        self.n_ctrl
    }

    /// Fits `nrhs` curves at once: `data[k·nrhs + c]` is curve `c` at parameter `k`; returns control
    /// values `[i·nrhs + c]` (eqs 15–17, end points interpolated).
    pub(crate) fn fit(&self, data: &[f64], nrhs: usize) -> Vec<f64> {
        let m = self.spans.len();
        let n = self.n_ctrl - 1;
        let p = self.p;
        let mut out = vec![0.0; self.n_ctrl * nrhs];
        let q0 = &data[..nrhs];
        let qm = &data[(m - 1) * nrhs..m * nrhs];
        out[..nrhs].copy_from_slice(q0);
        out[n * nrhs..].copy_from_slice(qm);
        if let Some(chol) = &self.chol {
            let rhs = &mut out[nrhs..n * nrhs];
            let mut rk = vec![0.0; nrhs];
            for kk in 1..m - 1 {
                let s = self.spans[kk];
                let b = &self.basis[kk];
                // R_k = Q_k − N_0(ū_k) Q_0 − N_n(ū_k) Q_m.
                let n0 = if s - p == 0 { b[0] } else { 0.0 };
                let nn = if s == n { b[p] } else { 0.0 };
                let qk = &data[kk * nrhs..(kk + 1) * nrhs];
                for c in 0..nrhs {
                    rk[c] = qk[c] - n0 * q0[c] - nn * qm[c];
                }
                for (r, &bv) in b.iter().enumerate().take(p + 1) {
                    let i = s - p + r;
                    if i == 0 || i >= n {
                        continue;
                    }
                    let dst = &mut rhs[(i - 1) * nrhs..i * nrhs];
                    for (d, &x) in dst.iter_mut().zip(&rk) {
                        *d += bv * x;
                    }
                }
            }
            chol.solve_multi(rhs, nrhs);
        }
        out
    }
}

/// Checks that the interior basis functions can be matched to strictly increasing interior data
/// parameters inside their supports (the Schoenberg–Whitney condition for the constrained system).
fn schoenberg_whitney(p: usize, n_ctrl: usize, spans: &[usize], basis: &[[f64; NB]]) -> Result<()> {
    let m = spans.len();
    let mut k = 1;
    for i in 1..n_ctrl.saturating_sub(1) {
        loop {
            if k >= m - 1 {
                return Err(Error::numerical(
                    "least squares",
                    format!("Schoenberg–Whitney condition fails: no data parameter left for control point {i}"),
                ));
            }
            let s = spans[k];
            if i + p >= s && i <= s && basis[k][i + p - s] > 1e-12 {
                k += 1;
                break;
            }
            if s > i + p {
                // Passed the support of N_i without finding a free parameter.
                return Err(Error::numerical(
                    "least squares",
                    format!(
                        "Schoenberg–Whitney condition fails: no data parameter inside the support of control point {i}"
                    ),
                ));
            }
            k += 1;
        }
    }
    Ok(())
}

/// Row-then-column least squares of a grid `z[l·nx + k]` at parameters `ubar × vbar`: returns the
/// control net `[j·n_u + i]`.
pub(crate) fn fit_surface(
    z: &[f64],
    ubar: &[f64],
    vbar: &[f64],
    pu: usize,
    ku: &[f64],
    pv: usize,
    kv: &[f64],
) -> Result<Vec<f64>> {
    let (nx, ny) = (ubar.len(), vbar.len());
    let fu = CurveFitter::new(pu, ku, ubar)?;
    let fv = CurveFitter::new(pv, kv, vbar)?;
    let nu = fu.n_ctrl();
    // Rows: data[k·h + l] = z[l·nx + k] for a block of h rows, fitted along k for every row l of
    // the block; the two halves of the grid go to two threads (each row is independent, so the
    // result is the same as in one block). Then tt[l·nu + i] = t[i·h + l] is the block's part of
    // the column data.
    let rows_block = |z_block: &[f64]| {
        let h = z_block.len() / nx;
        let t = fu.fit(&transpose(z_block, h, nx), h); // [i·h + l]
        transpose(&t, nu, h)
    };
    let half = (ny / 2) * nx;
    let tt = if ny >= 64 {
        let (a, b) = rayon::join(|| rows_block(&z[..half]), || rows_block(&z[half..]));
        [a, b].concat()
    } else {
        rows_block(z)
    };
    // Columns: data[l·nu + i], fitted along l for every i.
    Ok(fv.fit(&tt, nu)) // [j·nu + i]
}

/// [`fit_surface`] on one grid, fitted many times on different knots (the refits of [`super::spend`]):
/// the grid's row blocks are transposed once, and the row fits (along u) of the last few u knot
/// vectors are kept, so a refit whose u knots did not change fits only the columns. Every step is
/// the arithmetic of [`fit_surface`] on the same operands, so the net is the same bit for bit.
pub(crate) struct GridLsq<'a> {
    ubar: &'a [f64],
    vbar: &'a [f64],
    /// The row blocks of [`fit_surface`] (two halves from 64 rows on), each transposed `[k·h + l]`.
    blocks: Vec<Vec<f64>>,
    /// `(pu, ku, row fits [l·n_u + i])`, most recent last.
    rows: std::cell::RefCell<Vec<(usize, Vec<f64>, std::rc::Rc<Vec<f64>>)>>,
    /// Refits whose row fits were kept from an earlier one.
    pub(crate) hits: std::cell::Cell<usize>,
}

/// Row fits [`GridLsq`] keeps.
const ROW_FITS_KEPT: usize = 3;

impl<'a> GridLsq<'a> {
    pub(crate) fn new(z: &[f64], ubar: &'a [f64], vbar: &'a [f64]) -> Self {
        let (nx, ny) = (ubar.len(), vbar.len());
        let half = (ny / 2) * nx;
        let blocks = if ny >= 64 {
            vec![transpose(&z[..half], ny / 2, nx), transpose(&z[half..], ny - ny / 2, nx)]
        } else {
            vec![transpose(z, ny, nx)]
        };
        GridLsq { ubar, vbar, blocks, rows: Default::default(), hits: Default::default() }
    }

    /// [`fit_surface`] of the grid on these knots.
    pub(crate) fn fit(&self, pu: usize, ku: &[f64], pv: usize, kv: &[f64]) -> Result<Vec<f64>> {
        let nx = self.ubar.len();
        let kept = self.rows.borrow().iter().find(|(p, k, _)| *p == pu && k == ku).map(|(_, _, t)| t.clone());
        let (fu, tt) = match kept {
            Some(tt) => {
                self.hits.set(self.hits.get() + 1);
                (None, Some(tt))
            }
            None => (Some(CurveFitter::new(pu, ku, self.ubar)?), None),
        };
        let fv = CurveFitter::new(pv, kv, self.vbar)?;
        let tt = match (tt, fu) {
            (Some(tt), _) => tt,
            (None, Some(fu)) => {
                let nu = fu.n_ctrl();
                let rows_block = |zt: &[f64]| {
                    let h = zt.len() / nx;
                    transpose(&fu.fit(zt, h), nu, h)
                };
                let tt = std::rc::Rc::new(match &self.blocks[..] {
                    [a, b] => {
                        let (a, b) = rayon::join(|| rows_block(a), || rows_block(b));
                        [a, b].concat()
                    }
                    blocks => rows_block(&blocks[0]),
                });
                let mut rows = self.rows.borrow_mut();
                if rows.len() >= ROW_FITS_KEPT {
                    rows.remove(0);
                }
                rows.push((pu, ku.to_vec(), tt.clone()));
                tt
            }
            (None, None) => unreachable!("a fitter or kept row fits"),
        };
        Ok(fv.fit(&tt, tt.len() / self.vbar.len()))
    }
}

/// Transposes a `rows × cols` row-major matrix.
pub(crate) fn transpose(a: &[f64], rows: usize, cols: usize) -> Vec<f64> {
    let mut out = vec![0.0; a.len()];
    const B: usize = 32;
    for r0 in (0..rows).step_by(B) {
        for c0 in (0..cols).step_by(B) {
            for r in r0..(r0 + B).min(rows) {
                for c in c0..(c0 + B).min(cols) {
                    out[c * rows + r] = a[r * cols + c];
                }
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn banded_cholesky_solves_a_tridiagonal_system() {
        // A = tridiag(-1, 4, -1), n = 5; x = 1..5.
        let n = 5;
        let mut a = vec![0.0; n * 2];
        for i in 0..n {
            a[i * 2] = 4.0;
            if i > 0 {
                a[i * 2 + 1] = -1.0;
            }
        }
        let x: Vec<f64> = (1..=n).map(|v| v as f64).collect();
        let mut b: Vec<f64> = (0..n)
            .map(|i| 4.0 * x[i] - if i > 0 { x[i - 1] } else { 0.0 } - if i + 1 < n { x[i + 1] } else { 0.0 })
            .collect();
        BandedCholesky::factor(n, 1, a).unwrap().solve_multi(&mut b, 1);
        for i in 0..n {
            assert!((b[i] - x[i]).abs() < 1e-12);
        }
    }

    #[test]
    fn too_many_control_points_fail_schoenberg_whitney() {
        // Degree 2, 6 control points, but only 5 data parameters.
        let k = [0.0, 0.0, 0.0, 0.25, 0.5, 0.75, 1.0, 1.0, 1.0];
        let params = [0.0, 0.25, 0.5, 0.75, 1.0];
        assert!(CurveFitter::new(2, &k, &params).is_err());
        // Every data parameter bunched into one span leaves interior functions without data.
        let params = [0.0, 0.1, 0.11, 0.12, 0.13, 0.14, 1.0];
        assert!(CurveFitter::new(2, &k, &params).is_err());
    }
}
