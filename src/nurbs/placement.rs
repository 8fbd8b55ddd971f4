//! Beyond the paper: knot placement at a fixed count.
//!
//! Knot removal (Algorithm 1) only ever deletes knots, so every knot of the result sits where the
//! degree-1 interpolant had one, chosen for a piecewise-linear fit. [`optimise`] moves each distinct
//! interior knot (all copies of a multiple knot together) within the interval between its
//! neighbours, by coordinate search, to the position that lowers the least-squares residual of the
//! tensor-product fit most; the number of knots, their multiplicities and their order never change.
//!
//! The residual of a candidate is computed without fitting the surface. With `B_u`, `B_v` the basis
//! matrices at the data parameters, `A = BᵀB = L Lᵀ` (banded) and `Z` the data (`ny × nx`), the
//! unconstrained tensor least squares is the orthogonal projection `P_v Z P_u`, so
//! `RSS = ‖Z‖² − ‖L_u⁻¹ B_uᵀ Yᵀ‖²` with `Y = L_v⁻¹ B_vᵀ Z` (`n_v × nx`) fixed while the u knots move.
//! A candidate only changes the `p + m + 1` basis functions whose knots include the moved one, so
//! [`Mover`] rebuilds just their rows of `B_uᵀ Yᵀ` and of `A` from the data in their support, and
//! refactors and forward-substitutes from the first of them on: exact, at about 20 µs a candidate on
//! the 640 × 640 desert (612 candidates in 12 ms). The criterion ignores the end-point
//! interpolation of eqs 15–17 (it differs only in two rows and two columns); the fit that follows is
//! the real one, and the errors, the removal and the guarantee all see the real surface.

use serde::Serialize;

use super::knots::{NB, basis_funs, find_span};
use super::lsq::{BandedCholesky, transpose};
use super::tol;
use crate::Result;

/// Fractions of the gap to the neighbouring distinct knot tried on either side of a knot.
const STEPS: [f64; 3] = [0.08, 0.2, 0.4];
/// A moved knot keeps at least this many data spacings from its neighbours.
const MIN_GAP_SPACINGS: f64 = 1.5;

/// What [`optimise`] did.
#[derive(Debug, Clone, Default, Serialize)]
pub struct PlacementStats {
    pub sweeps: usize,
    /// Distinct knots moved `[u, v]` (counted once per move).
    pub moves: [usize; 2],
    /// Candidate positions scored.
    pub evaluations: usize,
    /// Unconstrained least-squares residual (sum of squares, m²) before and after.
    pub rss_before: f64,
    pub rss_after: f64,
}

/// Basis values at the data parameters of one direction and the factor of `BᵀB`.
struct Gram {
    n: usize,
    spans: Vec<usize>,
    basis: Vec<[f64; NB]>,
    chol: BandedCholesky,
}

impl Gram {
    fn new(p: usize, k: &[f64], params: &[f64]) -> Result<Self> {
        let n = k.len() - p - 1;
        let w = p + 1;
        let mut spans = Vec::with_capacity(params.len());
        let mut basis = Vec::with_capacity(params.len());
        let mut a = vec![0.0; n * w];
        for &u in params {
            let s = find_span(p, k, u);
            let mut b = [0.0; NB];
            basis_funs(p, k, s, u, &mut b);
            add_point(p, s, &b, &[], 0, 0, 0, &mut [], 0, &mut a, 0, n);
            spans.push(s);
            basis.push(b);
        }
        let chol = BandedCholesky::factor(n, p, a)?;
        Ok(Gram { n, spans, basis, chol })
    }

    /// `L⁻¹ Bᵀ D` for data `d[k·other + c]` (k along this direction), returned transposed,
    /// `[c·n + i]`.
    fn reduce(&self, p: usize, d: &[f64], other: usize) -> Vec<f64> {
        let mut t = vec![0.0; self.n * other];
        for (kk, (&s, b)) in self.spans.iter().zip(&self.basis).enumerate() {
            let row = &d[kk * other..(kk + 1) * other];
            for r in 0..=p {
                let dst = &mut t[(s - p + r) * other..(s - p + r + 1) * other];
                let w = b[r];
                for (x, &y) in dst.iter_mut().zip(row) {
                    *x += w * y;
                }
            }
        }
        self.chol.forward_multi(&mut t, other);
        transpose(&t, self.n, other)
    }
}

/// One direction's knots being moved against the other direction's reduced data
/// `yt[k·nb + b]` (k over this direction's data parameters): the basis at every parameter,
/// `G = Bᵀ Yᵀ`, the band of `A = BᵀB`, its factor `L` and `X = L⁻¹ G`, so that a candidate position
/// is scored by updating only what it changes (the rows of the `p + m + 1` functions whose support
/// holds the knot, and `L`, `X` from the first of them on): the score `‖X‖²` is exact, not a local
/// approximation.
struct Mover<'a> {
    p: usize,
    k: Vec<f64>,
    params: &'a [f64],
    yt: &'a [f64],
    nb: usize,
    n: usize,
    spans: Vec<usize>,
    basis: Vec<[f64; NB]>,
    g: Vec<f64>,
    a: Vec<f64>,
    l: Vec<f64>,
    x: Vec<f64>,
    /// `prefix[i] = Σ_{r < i} ‖x_r‖²`.
    prefix: Vec<f64>,
    max_diag: f64,
}

/// What moving one knot group would give.
struct Moved {
    start: usize,
    mult: usize,
    to: f64,
    /// Data parameters `d0..d1` get new spans and basis values.
    d0: usize,
    spans: Vec<usize>,
    basis: Vec<[f64; NB]>,
    /// Functions `f0..f1` get new rows of `G`.
    f0: usize,
    g: Vec<f64>,
    a: Vec<f64>,
    l: Vec<f64>,
    /// Rows `f0..n` of `X`.
    x: Vec<f64>,
    score: f64,
}

impl<'a> Mover<'a> {
    fn new(p: usize, k: Vec<f64>, params: &'a [f64], yt: &'a [f64], nb: usize) -> Option<Self> {
        let n = k.len() - p - 1;
        let w = p + 1;
        let mut spans = Vec::with_capacity(params.len());
        let mut basis = Vec::with_capacity(params.len());
        for &u in params {
            let s = find_span(p, &k, u);
            let mut b = [0.0; NB];
            basis_funs(p, &k, s, u, &mut b);
            spans.push(s);
            basis.push(b);
        }
        let mut g = vec![0.0; n * nb];
        let mut a = vec![0.0; n * w];
        for kk in 0..params.len() {
            add_point(p, spans[kk], &basis[kk], &yt[kk * nb..(kk + 1) * nb], nb, 0, n, &mut g, 0, &mut a, 0, n);
        }
        let max_diag = (0..n).map(|i| a[i * w]).fold(0.0, f64::max);
        let mut l = a.clone();
        factor_from(&mut l, n, p, 0, max_diag)?;
        let mut x = g.clone();
        forward_from(&l, n, p, nb, 0, &mut x, &[]);
        let mut m = Mover { p, k, params, yt, nb, n, spans, basis, g, a, l, x, prefix: vec![0.0; n + 1], max_diag };
        m.refresh_prefix(0);
        Some(m)
    }

    fn score(&self) -> f64 {
        self.prefix[self.n]
    }

    fn refresh_prefix(&mut self, from: usize) {
        for i in from..self.n {
            let r: f64 = self.x[i * self.nb..(i + 1) * self.nb].iter().map(|v| v * v).sum();
            self.prefix[i + 1] = self.prefix[i] + r;
        }
    }

    /// Scores moving the `mult` equal knots at `start..start + mult` to `to`; `None` if `BᵀB` would be
    /// (near) singular.
    fn eval(&self, start: usize, mult: usize, to: f64) -> Option<Moved> {
        let (p, n, nb, w) = (self.p, self.n, self.nb, self.p + 1);
        let mut k2 = self.k.clone();
        k2[start..start + mult].fill(to);
        // Functions whose knots include a moved one, and the data in their supports.
        let f0 = start.saturating_sub(p + 1);
        let f1 = (start + mult).min(n);
        let (lo, hi) = (self.k[f0], self.k[(start + mult + p).min(self.k.len() - 1)]);
        let d0 = self.params.partition_point(|&u| u < lo);
        let d1 = self.params.partition_point(|&u| u <= hi);
        let mut spans = Vec::with_capacity(d1 - d0);
        let mut basis = Vec::with_capacity(d1 - d0);
        let mut g = vec![0.0; (f1 - f0) * nb];
        let mut a = self.a.clone();
        // Band entries touching an affected function are rebuilt from the data in range.
        for i in f0..f1 {
            for d in 0..w {
                a[i * w + d] = 0.0;
            }
            for d in 1..w {
                if i + d < n && i + d >= f1 {
                    a[(i + d) * w + d] = 0.0;
                }
            }
        }
        for kk in d0..d1 {
            let u = self.params[kk];
            let s = find_span(p, &k2, u);
            let mut b = [0.0; NB];
            basis_funs(p, &k2, s, u, &mut b);
            add_point(p, s, &b, &self.yt[kk * nb..(kk + 1) * nb], nb, f0, f1, &mut g, f0, &mut a, f0, f1);
            spans.push(s);
            basis.push(b);
        }
        let mut l = self.l.clone();
        l[f0 * w..].copy_from_slice(&a[f0 * w..]);
        factor_from(&mut l, n, p, f0, self.max_diag)?;
        let mut x = vec![0.0; (n - f0) * nb];
        x[..(f1 - f0) * nb].copy_from_slice(&g);
        x[(f1 - f0) * nb..].copy_from_slice(&self.g[f1 * nb..]);
        forward_from(&l, n, p, nb, f0, &mut x, &self.x);
        let score = self.prefix[f0] + x.iter().map(|v| v * v).sum::<f64>();
        score.is_finite().then_some(Moved { start, mult, to, d0, spans, basis, f0, g, a, l, x, score })
    }

    fn commit(&mut self, m: Moved) {
        let nb = self.nb;
        self.k[m.start..m.start + m.mult].fill(m.to);
        let d1 = m.d0 + m.spans.len();
        self.spans[m.d0..d1].copy_from_slice(&m.spans);
        self.basis[m.d0..d1].copy_from_slice(&m.basis);
        self.g[m.f0 * nb..m.f0 * nb + m.g.len()].copy_from_slice(&m.g);
        self.a = m.a;
        self.l = m.l;
        self.x[m.f0 * nb..].copy_from_slice(&m.x);
        self.refresh_prefix(m.f0);
    }
}

/// Exact scores of knot vectors that differ from a reference one only in a window (a knot line
/// removed, two merged, one moved), without a solve over the whole direction.
///
/// With `A = BᵀB` and `G = Bᵀ Yᵀ` of the reference knots, the score is `Φ = tr(Gᵀ A⁻¹ G)` (= ‖X‖² of
/// [`Mover`]). An edit replaces the basis functions whose knots it touches (the window `W`); the
/// functions before it (`T`) are the reference's, those after it (`Bt`) the reference's shifted by the
/// functions it takes away, and `A_T,Bt = 0` (more than `p` apart). Eliminating `T` and `Bt`,
///
/// ```text
/// Φ = G_Tᵀ A_TT⁻¹ G_T + G_Btᵀ A_BtBt⁻¹ G_Bt + hᵀ S⁻¹ h,
/// S = A_WW − A_WT A_TT⁻¹ A_TW − A_WBt A_BtBt⁻¹ A_BtW,   h = G_W − A_WT A_TT⁻¹ G_T − A_WBt A_BtBt⁻¹ G_Bt.
/// ```
///
/// The first two terms are prefix sums of the forward (`A = L Lᵀ`, `X = L⁻¹ G`) and of the reversed
/// factorisation (the same on the reversed order, whose leading blocks are the trailing blocks of
/// `A`); `W` couples only to the last `p` functions of `T`, and the last `p × p` block of `A_TT⁻¹` is
/// `L_q⁻ᵀ L_q⁻¹` with `L_q` the last `p × p` diagonal block of `L`'s leading part (so `A_WT A_TT⁻¹ A_TW =
/// CᵀC`, `A_WT A_TT⁻¹ G_T = Cᵀ X_q` with `C = L_q⁻¹ A_qW`), the same for `Bt` with the reversed factor.
/// A candidate then costs the data in its window and a `|W| × |W|` solve.
pub(crate) struct LocalScorer<'a> {
    p: usize,
    k: Vec<f64>,
    params: &'a [f64],
    yt: &'a [f64],
    nb: usize,
    n: usize,
    fwd_l: Vec<f64>,
    fwd_x: Vec<f64>,
    fwd_prefix: Vec<f64>,
    rev_l: Vec<f64>,
    rev_x: Vec<f64>,
    rev_prefix: Vec<f64>,
    max_diag: f64,
}

impl<'a> LocalScorer<'a> {
    /// The reference knots `k`; `None` if `BᵀB` is (near) singular on them.
    pub(crate) fn new(p: usize, k: Vec<f64>, params: &'a [f64], yt: &'a [f64], nb: usize) -> Option<Self> {
        let mv = Mover::new(p, k, params, yt, nb)?;
        let (n, w) = (mv.n, p + 1);
        // Reversed order: row i is the reference's n − 1 − i; entry (i, i − d) is A(o + d, o), o = n − 1 − i.
        let mut rl = vec![0.0; n * w];
        for i in 0..n {
            let o = n - 1 - i;
            for d in 0..w.min(i + 1) {
                rl[i * w + d] = mv.a[(o + d) * w + d];
            }
        }
        factor_from(&mut rl, n, p, 0, mv.max_diag)?;
        let mut rx = vec![0.0; n * nb];
        for i in 0..n {
            rx[i * nb..(i + 1) * nb].copy_from_slice(&mv.g[(n - 1 - i) * nb..(n - i) * nb]);
        }
        forward_from(&rl, n, p, nb, 0, &mut rx, &[]);
        let prefix = |x: &[f64]| {
            let mut out = vec![0.0; n + 1];
            for i in 0..n {
                out[i + 1] = out[i] + x[i * nb..(i + 1) * nb].iter().map(|v| v * v).sum::<f64>();
            }
            out
        };
        let rev_prefix = prefix(&rx);
        Some(LocalScorer {
            p,
            params,
            yt,
            nb,
            n,
            fwd_prefix: mv.prefix,
            fwd_l: mv.l,
            fwd_x: mv.x,
            k: mv.k,
            rev_l: rl,
            rev_x: rx,
            rev_prefix,
            max_diag: mv.max_diag,
        })
    }

    /// The score of the reference knots.
    pub(crate) fn score_now(&self) -> f64 {
        self.fwd_prefix[self.n]
    }

    /// The score `Φ` of `k2` (same degree and ends, at most as many functions as the reference);
    /// `None` if `BᵀB` would be (near) singular.
    pub(crate) fn score(&self, k2: &[f64]) -> Option<f64> {
        let (p, n, nb, w) = (self.p, self.n, self.nb, self.p + 1);
        let n2 = k2.len().checked_sub(p + 1)?;
        if n2 > n || n2 <= p {
            return None;
        }
        let shift = n - n2;
        let c_pre = self.k.iter().zip(k2).take_while(|(a, b)| a == b).count();
        let c_suf = self.k.iter().rev().zip(k2.iter().rev()).take_while(|(a, b)| a == b).count();
        let c_suf = c_suf.min(k2.len() - c_pre.min(k2.len()));
        // Window [t0, b0) of new functions; at least p + 1 wide so that T and Bt do not touch.
        let b0 = (k2.len() - c_suf).min(n2);
        let mut t0 = c_pre.saturating_sub(p + 1).min(b0.saturating_sub(p + 1));
        let b0 = b0.max((t0 + p + 1).min(n2));
        if b0 < t0 + p + 1 {
            t0 = b0.saturating_sub(p + 1);
        }
        let wn = b0 - t0;
        let ob = b0 + shift; // the reference index of the first function after the window
        let (qt, nbot) = (p.min(t0), n - ob);
        let qb = p.min(nbot);
        let mut aww = vec![0.0; wn * wn];
        let mut kt = vec![0.0; qt * wn];
        let mut kb = vec![0.0; qb * wn];
        let mut h = vec![0.0; wn * nb];
        let (lo, hi) = (k2[t0], k2[(b0 + p).min(k2.len() - 1)]);
        let d0 = self.params.partition_point(|&u| u < lo);
        let d1 = self.params.partition_point(|&u| u <= hi);
        for kk in d0..d1 {
            let u = self.params[kk];
            let s = find_span(p, k2, u);
            let mut b = [0.0; NB];
            basis_funs(p, k2, s, u, &mut b);
            let y = &self.yt[kk * nb..(kk + 1) * nb];
            for r1 in 0..=p {
                let i1 = s - p + r1;
                if i1 < t0 || i1 >= b0 {
                    continue;
                }
                let c = b[r1];
                for (v, &yy) in h[(i1 - t0) * nb..(i1 - t0 + 1) * nb].iter_mut().zip(y) {
                    *v += c * yy;
                }
                for r2 in 0..=p {
                    let i2 = s - p + r2;
                    let v = c * b[r2];
                    if (t0..b0).contains(&i2) {
                        aww[(i1 - t0) * wn + (i2 - t0)] += v;
                    } else if i2 < t0 && i2 + qt >= t0 {
                        kt[(i2 + qt - t0) * wn + (i1 - t0)] += v;
                    } else if i2 >= b0 && i2 < b0 + qb {
                        kb[(i2 - b0) * wn + (i1 - t0)] += v;
                    }
                }
            }
        }
        // Top: C = L_q⁻¹ K over the rows t0 − qt..t0 of the forward factor; S −= CᵀC, h −= Cᵀ X_q.
        // Bottom: the same with the reversed factor, whose rows nbot − qb..nbot are the reference's
        // ob + qb − 1 down to ob.
        let corr = |l: &[f64], x: &[f64], end: usize, q: usize, kmat: &[f64], aww: &mut [f64], h: &mut [f64]| {
            let mut c = vec![0.0; q * wn];
            for r in 0..q {
                let i = end - q + r;
                for col in 0..wn {
                    let mut v = kmat[r * wn + col];
                    for r2 in 0..r {
                        v -= l[i * w + (r - r2)] * c[r2 * wn + col];
                    }
                    c[r * wn + col] = v / l[i * w];
                }
            }
            for a in 0..wn {
                for b in 0..wn {
                    aww[a * wn + b] -= (0..q).map(|r| c[r * wn + a] * c[r * wn + b]).sum::<f64>();
                }
                for r in 0..q {
                    let xr = &x[(end - q + r) * nb..(end - q + r + 1) * nb];
                    let ca = c[r * wn + a];
                    for (hv, &xv) in h[a * nb..(a + 1) * nb].iter_mut().zip(xr) {
                        *hv -= ca * xv;
                    }
                }
            }
        };
        corr(&self.fwd_l, &self.fwd_x, t0, qt, &kt, &mut aww, &mut h);
        let kb_rev: Vec<f64> = (0..qb).rev().flat_map(|r| kb[r * wn..(r + 1) * wn].iter().copied()).collect();
        corr(&self.rev_l, &self.rev_x, nbot, qb, &kb_rev, &mut aww, &mut h);
        // ‖L_S⁻¹ h‖² by a dense Cholesky of S.
        for i in 0..wn {
            for j in 0..=i {
                let mut v = aww[i * wn + j];
                for m in 0..j {
                    v -= aww[i * wn + m] * aww[j * wn + m];
                }
                if i == j {
                    if v.is_nan() || v <= 1e-12 * self.max_diag {
                        return None;
                    }
                    aww[i * wn + i] = v.sqrt();
                } else {
                    aww[i * wn + j] = v / aww[j * wn + j];
                }
            }
        }
        let mut win = 0.0;
        for c in 0..nb {
            let mut z = vec![0.0; wn];
            for i in 0..wn {
                let mut v = h[i * nb + c];
                for m in 0..i {
                    v -= aww[i * wn + m] * z[m];
                }
                z[i] = v / aww[i * wn + i];
                win += z[i] * z[i];
            }
        }
        let score = self.fwd_prefix[t0] + self.rev_prefix[nbot] + win;
        score.is_finite().then_some(score)
    }
}

/// Adds data point `y` (basis `b` on span `s`) to the rows `f0..f1` of `g` (stored from row `g0`) and
/// to the band entries of `a` that touch a function in `a0..a1`.
fn add_point(
    p: usize,
    s: usize,
    b: &[f64; NB],
    y: &[f64],
    nb: usize,
    f0: usize,
    f1: usize,
    g: &mut [f64],
    g0: usize,
    a: &mut [f64],
    a0: usize,
    a1: usize,
) {
    let w = p + 1;
    for r1 in 0..=p {
        let i1 = s - p + r1;
        if i1 >= f0 && i1 < f1 {
            let dst = &mut g[(i1 - g0) * nb..(i1 - g0 + 1) * nb];
            let c = b[r1];
            for (v, &yy) in dst.iter_mut().zip(y) {
                *v += c * yy;
            }
        }
        for r2 in 0..=r1 {
            let i2 = s - p + r2;
            if (i1 >= a0 && i1 < a1) || (i2 >= a0 && i2 < a1) {
                a[i1 * w + (r1 - r2)] += b[r1] * b[r2];
            }
        }
    }
}

/// Banded Cholesky in place (layout of [`BandedCholesky`]) of rows `from..n`, rows before `from`
/// already factored; `None` on a pivot below `1e-12 · max_diag`.
fn factor_from(l: &mut [f64], n: usize, bw: usize, from: usize, max_diag: f64) -> Option<()> {
    let w = bw + 1;
    for i in from..n {
        let j0 = i.saturating_sub(bw);
        for j in j0..=i {
            let mut s = l[i * w + (i - j)];
            for k in j0.max(j.saturating_sub(bw))..j {
                s -= l[i * w + (i - k)] * l[j * w + (j - k)];
            }
            if i == j {
                if s.is_nan() || s <= 1e-12 * max_diag {
                    return None;
                }
                l[i * w] = s.sqrt();
            } else {
                l[i * w + (i - j)] = s / l[j * w];
            }
        }
    }
    Some(())
}

/// Forward substitution `X = L⁻¹ G` for rows `from..n`: `x` holds rows `from..` (the right-hand
/// sides on entry), `prev` the solved rows before `from` (all of `X`; only rows `< from` are read).
fn forward_from(l: &[f64], n: usize, bw: usize, nb: usize, from: usize, x: &mut [f64], prev: &[f64]) {
    let w = bw + 1;
    let mut acc = vec![0.0; nb];
    for i in from..n {
        let r = i - from;
        acc.copy_from_slice(&x[r * nb..(r + 1) * nb]);
        for k in i.saturating_sub(bw)..i {
            let lik = l[i * w + (i - k)];
            let xk = if k >= from { &x[(k - from) * nb..(k - from + 1) * nb] } else { &prev[k * nb..(k + 1) * nb] };
            for (a, &v) in acc.iter_mut().zip(xk) {
                *a -= lik * v;
            }
        }
        let d = l[i * w];
        for (dst, a) in x[r * nb..(r + 1) * nb].iter_mut().zip(&acc) {
            *dst = a / d;
        }
    }
}

/// Groups of equal interior knots: `(first index, multiplicity)`.
fn groups(k: &[f64]) -> Vec<(usize, usize)> {
    let (a, b) = (k[0], k[k.len() - 1]);
    let mut out: Vec<(usize, usize)> = Vec::new();
    for (i, &x) in k.iter().enumerate() {
        if x <= a || x >= b {
            continue;
        }
        match out.last_mut() {
            Some((s, m)) if k[*s] == x => *m += 1,
            _ => out.push((i, 1)),
        }
    }
    out
}

/// Moves the distinct interior knots of `ku` and `kv` (degrees `pu`, `pv`) to lower the least-squares
/// residual of the grid `z[l·nx + k]` at parameters `ubar × vbar`, for `sweeps` sweeps over both
/// directions (fewer when a sweep moves nothing). Fails only if the current knots already make `BᵀB`
/// singular.
pub(crate) fn optimise(
    z: &[f64],
    ubar: &[f64],
    vbar: &[f64],
    pu: usize,
    ku: &mut Vec<f64>,
    pv: usize,
    kv: &mut Vec<f64>,
    sweeps: usize,
) -> Result<PlacementStats> {
    let (nx, ny) = (ubar.len(), vbar.len());
    let zt = transpose(z, ny, nx); // [i·ny + j]
    let total: f64 = z.iter().map(|x| x * x).sum();
    let mut stats = PlacementStats::default();
    let mut best = f64::NAN;
    for sweep in 0..sweeps {
        let mut moved = 0;
        for dir in 0..2 {
            // The direction whose knots move, and the other one, reduced once for this sweep.
            let (p, params, po, ko, paro, data, other) =
                if dir == 0 { (pu, ubar, pv, &*kv, vbar, z, nx) } else { (pv, vbar, pu, &*ku, ubar, &zt[..], ny) };
            let go = Gram::new(po, ko, paro)?;
            let yt = go.reduce(po, data, other);
            let nb = go.n;
            let k = if dir == 0 { &mut *ku } else { &mut *kv };
            let mut mv = Mover::new(p, k.clone(), params, &yt, nb).ok_or_else(|| {
                crate::Error::numerical("knot placement", "the knots make the least squares singular")
            })?;
            let mut cur = mv.score();
            if sweep == 0 && dir == 0 {
                stats.rss_before = total - cur;
            }
            let gap = MIN_GAP_SPACINGS / (params.len() - 1) as f64;
            for (start, mult) in groups(k) {
                let (x, lo, hi) = (mv.k[start], mv.k[start - 1], mv.k[start + mult]);
                let cands: Vec<f64> = STEPS
                    .iter()
                    .flat_map(|f| [x + f * (hi - x), x - f * (x - lo)])
                    .filter(|c| c - lo >= gap && hi - c >= gap)
                    .collect();
                stats.evaluations += cands.len();
                // Sequential: a candidate costs tens of microseconds, less than handing it to a thread.
                let best_move =
                    cands.iter().filter_map(|&c| mv.eval(start, mult, c)).max_by(|a, b| a.score.total_cmp(&b.score));
                if let Some(m) = best_move
                    && m.score > cur * (1.0 + tol::ROUND_REL)
                {
                    cur = m.score;
                    mv.commit(m);
                    stats.moves[dir] += 1;
                    moved += 1;
                }
            }
            *k = mv.k;
            best = cur;
        }
        stats.sweeps = sweep + 1;
        if moved == 0 {
            break;
        }
    }
    stats.rss_after = if best.is_nan() { stats.rss_before } else { total - best };
    Ok(stats)
}

/// An edit of one direction's knots that takes one knot line out: `Remove` one occurrence of the
/// knot `a`, or `Merge` the neighbouring distinct knots `a < b` into one knot at `to` (one occurrence
/// of each goes, `to` comes in). `rss` is the unconstrained least-squares residual (m²) after it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct LineEdit {
    pub dir: usize,
    pub a: f64,
    pub merge: Option<(f64, f64)>,
    pub rss: f64,
}

impl LineEdit {
    /// The knot vector `k` with this edit applied; `None` if a knot it names is no longer in `k`.
    pub(crate) fn apply(&self, k: &[f64]) -> Option<Vec<f64>> {
        let mut out = k.to_vec();
        let drop_one = |v: &mut Vec<f64>, x: f64| -> Option<()> {
            let i = v.iter().rposition(|&y| y == x)?;
            (i > 0 && i + 1 < v.len() && x > v[0] && x < v[v.len() - 1]).then(|| {
                v.remove(i);
            })
        };
        drop_one(&mut out, self.a)?;
        if let Some((b, to)) = self.merge {
            drop_one(&mut out, b)?;
            if out.contains(&to) {
                return None;
            }
            let at = out.partition_point(|&y| y < to);
            out.insert(at, to);
        }
        Some(out)
    }

    /// The knot values this edit touches.
    pub(crate) fn touches(&self, dir: usize, x: f64) -> bool {
        dir == self.dir && (x == self.a || self.merge.is_some_and(|(b, to)| x == b || x == to))
    }
}

/// Every line edit of both directions scored by the exact unconstrained least-squares residual after
/// it, the other direction's knots fixed (the tensor projection of the module docs, with one function
/// fewer): each distinct interior knot removed, and each pair of neighbouring distinct knots no
/// farther apart than the direction's median gap merged at its midpoint. Returns the residual of the
/// knots as they are and the edits, lowest residual first (edits that make `BᵀB` singular are left
/// out).
pub(crate) fn line_edits(
    z: &[f64],
    ubar: &[f64],
    vbar: &[f64],
    pu: usize,
    ku: &[f64],
    pv: usize,
    kv: &[f64],
) -> Result<(f64, Vec<LineEdit>)> {
    let (nx, ny) = (ubar.len(), vbar.len());
    let total: f64 = z.iter().map(|x| x * x).sum();
    // The two directions are independent (each against the other's knots as they are): one thread
    // each, joined in order, so the list is the same as one after the other.
    let scored = |dir: usize| -> Result<(f64, Vec<LineEdit>)> {
        let mut rss_now = f64::NAN;
        let zt = if dir == 0 { Vec::new() } else { transpose(z, ny, nx) }; // [i·ny + j]
        let (p, params, po, ko, paro, data, other, k) =
            if dir == 0 { (pu, ubar, pv, kv, vbar, z, nx, ku) } else { (pv, vbar, pu, ku, ubar, &zt[..], ny, kv) };
        let go = Gram::new(po, ko, paro)?;
        let yt = go.reduce(po, data, other);
        let nb = go.n;
        // One forward and one reversed factorisation of the knots as they are; each candidate is then
        // scored from the data in its window ([`LocalScorer`], exact). Without them (singular knots),
        // every candidate is scored by a solve of its own.
        let local = LocalScorer::new(p, k.to_vec(), params, &yt, nb);
        if dir == 0 {
            rss_now = local.as_ref().map_or(f64::NAN, |m| total - m.score_now());
        }
        let gs = groups(k);
        let mut gaps: Vec<f64> = gs.windows(2).map(|w| k[w[1].0] - k[w[0].0]).collect();
        gaps.sort_by(f64::total_cmp);
        let close = gaps.get(gaps.len() / 2).copied().unwrap_or(0.0);
        let mut cands = Vec::with_capacity(2 * gs.len());
        for (gi, &(start, _)) in gs.iter().enumerate() {
            let a = k[start];
            cands.push(LineEdit { dir, a, merge: None, rss: 0.0 });
            if let Some(&(next, _)) = gs.get(gi + 1)
                && k[next] - a <= close
            {
                let b = k[next];
                cands.push(LineEdit { dir, a, merge: Some((b, 0.5 * (a + b))), rss: 0.0 });
            }
        }
        // Sequential: a candidate costs microseconds, less than handing it to a thread.
        let scored: Vec<LineEdit> = cands
            .iter()
            .filter_map(|e| {
                let k2 = e.apply(k)?;
                let score = match &local {
                    Some(l) => l.score(&k2)?,
                    None => Mover::new(p, k2, params, &yt, nb)?.score(),
                };
                Some(LineEdit { rss: total - score, ..*e })
            })
            .collect();
        Ok((rss_now, scored))
    };
    let (a, b) = rayon::join(|| scored(0), || scored(1));
    let ((rss_now, mut out), (_, b)) = (a?, b?);
    out.extend(b);
    out.sort_by(|a, b| a.rss.total_cmp(&b.rss));
    Ok((rss_now, out))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nurbs::lsq;

    /// The unconstrained residual by brute force: fit every row, then every column, with dense
    /// normal equations (nalgebra), then sum the squared residuals.
    fn rss_dense(z: &[f64], ubar: &[f64], vbar: &[f64], p: usize, ku: &[f64], kv: &[f64]) -> f64 {
        use nalgebra::DMatrix;
        let bmat = |k: &[f64], params: &[f64]| {
            let n = k.len() - p - 1;
            let mut m = DMatrix::zeros(params.len(), n);
            for (r, &u) in params.iter().enumerate() {
                let s = find_span(p, k, u);
                let mut b = [0.0; NB];
                basis_funs(p, k, s, u, &mut b);
                for q in 0..=p {
                    m[(r, s - p + q)] = b[q];
                }
            }
            m
        };
        let (bu, bv) = (bmat(ku, ubar), bmat(kv, vbar));
        let proj = |b: &DMatrix<f64>| b * (b.transpose() * b).try_inverse().unwrap() * b.transpose();
        let zm = DMatrix::from_row_slice(vbar.len(), ubar.len(), z);
        let f = proj(&bv) * &zm * proj(&bu);
        (zm - f).iter().map(|e| e * e).sum()
    }

    fn data(nx: usize, ny: usize) -> (Vec<f64>, Vec<f64>, Vec<f64>) {
        let ubar: Vec<f64> = (0..nx).map(|k| k as f64 / (nx - 1) as f64).collect();
        let vbar: Vec<f64> = (0..ny).map(|k| k as f64 / (ny - 1) as f64).collect();
        // A bump off-centre and a ridge: something the knots should move towards.
        let z = (0..nx * ny)
            .map(|k| {
                let (u, v) = (ubar[k % nx], vbar[k / nx]);
                (-((u - 0.7).powi(2) + (v - 0.3).powi(2)) / 0.004).exp() + (8.0 * (u + 0.5 * v)).sin() * 0.1
            })
            .collect();
        (ubar, vbar, z)
    }

    #[test]
    fn the_fast_residual_matches_a_dense_fit_and_updates_exactly() {
        let (nx, ny) = (37, 29);
        let (ubar, vbar, z) = data(nx, ny);
        let ku = vec![0.0, 0.0, 0.0, 0.0, 0.2, 0.45, 0.45, 0.7, 1.0, 1.0, 1.0, 1.0];
        let kv = vec![0.0, 0.0, 0.0, 0.0, 0.3, 0.6, 1.0, 1.0, 1.0, 1.0];
        let gv = Gram::new(3, &kv, &vbar).unwrap();
        let yt = gv.reduce(3, &z, nx);
        let total: f64 = z.iter().map(|x| x * x).sum();
        let mut mv = Mover::new(3, ku.clone(), &ubar, &yt, gv.n).unwrap();
        let dense = rss_dense(&z, &ubar, &vbar, 3, &ku, &kv);
        assert!(((total - mv.score()) - dense).abs() <= 1e-9 * total, "fast {} dense {dense}", total - mv.score());
        // Moving each group by the local update scores exactly what a fresh setup on the moved knots
        // scores, and committing leaves the same state.
        for (start, mult, to) in [(4, 1, 0.27), (5, 2, 0.52), (7, 1, 0.81), (4, 1, 0.05)] {
            let m = mv.eval(start, mult, to).unwrap();
            let mut k2 = mv.k.clone();
            k2[start..start + mult].fill(to);
            let fresh = Mover::new(3, k2.clone(), &ubar, &yt, gv.n).unwrap();
            assert!((m.score - fresh.score()).abs() <= 1e-10 * fresh.score(), "{} vs {}", m.score, fresh.score());
            mv.commit(m);
            assert_eq!(mv.k, k2);
            assert!((mv.score() - fresh.score()).abs() <= 1e-10 * fresh.score());
            for (a, b) in mv.x.iter().zip(&fresh.x) {
                assert!((a - b).abs() <= 1e-9 * (1.0 + b.abs()));
            }
            let dense = rss_dense(&z, &ubar, &vbar, 3, &k2, &kv);
            assert!(((total - mv.score()) - dense).abs() <= 1e-9 * total);
        }
    }

    #[test]
    fn local_scores_are_the_scores_of_a_full_solve() {
        // Every removal, merge and move of a net with a double knot and knots next to the ends (empty
        // or short blocks before and after the window), in both degrees used: the local score must be
        // the score of a fresh solve on the edited knots, and line_edits must rank by it.
        let (nx, ny) = (47, 31);
        let (ubar, vbar, z) = data(nx, ny);
        for p in [2usize, 3] {
            let mut ku = vec![0.0; p + 1];
            ku.extend([0.05, 0.2, 0.33, 0.45, 0.45, 0.52, 0.7, 0.81, 0.95]);
            ku.extend(vec![1.0; p + 1]);
            let kv: Vec<f64> = [vec![0.0; p + 1], vec![0.3, 0.6], vec![1.0; p + 1]].concat();
            let gv = Gram::new(p, &kv, &vbar).unwrap();
            let yt = gv.reduce(p, &z, nx);
            let local = LocalScorer::new(p, ku.clone(), &ubar, &yt, gv.n).unwrap();
            let fresh = |k: Vec<f64>| Mover::new(p, k, &ubar, &yt, gv.n).map(|m| m.score());
            assert!((local.score_now() - fresh(ku.clone()).unwrap()).abs() <= 1e-12 * local.score_now());
            let gs = groups(&ku);
            let mut edits = Vec::new();
            for (gi, &(start, _)) in gs.iter().enumerate() {
                let a = ku[start];
                edits.push(LineEdit { dir: 0, a, merge: None, rss: 0.0 });
                if let Some(&(next, _)) = gs.get(gi + 1) {
                    let b = ku[next];
                    edits.push(LineEdit { dir: 0, a, merge: Some((b, 0.5 * (a + b))), rss: 0.0 });
                }
            }
            let mut checked = 0;
            for e in &edits {
                let Some(k2) = e.apply(&ku) else { continue };
                let (l, f) = (local.score(&k2), fresh(k2.clone()));
                assert_eq!(l.is_some(), f.is_some(), "p {p} {e:?}");
                if let (Some(l), Some(f)) = (l, f) {
                    assert!((l - f).abs() <= 1e-10 * f, "p {p} {e:?}: local {l} full {f}");
                    checked += 1;
                }
            }
            assert!(checked >= 15, "{checked}");
            // A moved knot (same count) and the reference itself.
            let mut k2 = ku.clone();
            k2[p + 3] = 0.29;
            assert!((local.score(&k2).unwrap() - fresh(k2).unwrap()).abs() <= 1e-10 * local.score_now());
            assert!((local.score(&ku).unwrap() - local.score_now()).abs() <= 1e-10 * local.score_now());
        }
        // line_edits: the rss it reports is the dense residual after each edit, lowest first.
        let ku = vec![0.0, 0.0, 0.0, 0.0, 0.2, 0.45, 0.45, 0.7, 1.0, 1.0, 1.0, 1.0];
        let kv = vec![0.0, 0.0, 0.0, 0.0, 0.3, 0.6, 1.0, 1.0, 1.0, 1.0];
        let (now, edits) = line_edits(&z, &ubar, &vbar, 3, &ku, 3, &kv).unwrap();
        let total: f64 = z.iter().map(|x| x * x).sum();
        assert!((now - rss_dense(&z, &ubar, &vbar, 3, &ku, &kv)).abs() <= 1e-9 * total);
        assert!(edits.len() >= 4 && edits.windows(2).all(|w| w[0].rss <= w[1].rss));
        for e in &edits {
            let (k2u, k2v) =
                if e.dir == 0 { (e.apply(&ku).unwrap(), kv.clone()) } else { (ku.clone(), e.apply(&kv).unwrap()) };
            let dense = rss_dense(&z, &ubar, &vbar, 3, &k2u, &k2v);
            assert!((e.rss - dense).abs() <= 1e-9 * total, "{e:?}: {dense}");
        }
    }

    #[test]
    fn moving_knots_lowers_the_residual_and_keeps_the_structure() {
        let (nx, ny) = (61, 53);
        let (ubar, vbar, z) = data(nx, ny);
        let (ku0, kv0) = (
            vec![0.0, 0.0, 0.0, 0.0, 0.2, 0.4, 0.4, 0.6, 0.8, 1.0, 1.0, 1.0, 1.0],
            vec![0.0, 0.0, 0.0, 0.0, 0.25, 0.5, 0.75, 1.0, 1.0, 1.0, 1.0],
        );
        let (mut ku, mut kv) = (ku0.clone(), kv0.clone());
        let st = optimise(&z, &ubar, &vbar, 3, &mut ku, 3, &mut kv, 3).unwrap();
        assert!(st.moves[0] + st.moves[1] > 0, "{st:?}");
        assert!(st.rss_after < 0.9 * st.rss_before, "{st:?}");
        // The reported residuals are the dense ones.
        assert!((st.rss_before - rss_dense(&z, &ubar, &vbar, 3, &ku0, &kv0)).abs() < 1e-8);
        assert!((st.rss_after - rss_dense(&z, &ubar, &vbar, 3, &ku, &kv)).abs() < 1e-8);
        // Same length, still sorted and clamped, the double knot still double.
        assert_eq!((ku.len(), kv.len()), (ku0.len(), kv0.len()));
        assert!(ku.windows(2).all(|w| w[0] <= w[1]) && kv.windows(2).all(|w| w[0] <= w[1]));
        assert_eq!(groups(&ku).iter().map(|g| g.1).collect::<Vec<_>>(), vec![1, 2, 1, 1]);
        crate::nurbs::knots::check_knots(3, &ku).unwrap();
        // The real (end-interpolating) least squares still solves on the moved knots.
        lsq::fit_surface(&z, &ubar, &vbar, 3, &ku, 3, &kv).unwrap();
    }
}
