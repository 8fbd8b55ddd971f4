//! Knot vectors and B-spline basis functions (The NURBS Book, Piegl & Tiller 1997, A2.1–A2.3).
//!
//! The evaluation routines work on plain slices with fixed-size stack buffers so that the hot
//! loops (grid evaluation, point inversion over 409,600 points) never allocate; the degree is
//! therefore capped at [`MAX_DEGREE`].

use serde::{Deserialize, Serialize};

use crate::{Error, Result};

/// Highest supported degree in either direction.
pub const MAX_DEGREE: usize = 9;
/// Size of the per-direction stack buffers (`MAX_DEGREE + 1`).
pub(crate) const NB: usize = MAX_DEGREE + 1;

/// A validated, clamped knot vector of a given degree.
///
/// Invariants: at least `2(p + 1)` knots, all finite, non-decreasing, the first and last `p + 1`
/// knots equal (clamped), no knot with multiplicity above `p + 1`, and a non-empty domain.
///
/// ```
/// use terraplan::nurbs::KnotVector;
/// let k = KnotVector::new(2, vec![0.0, 0.0, 0.0, 0.5, 1.0, 1.0, 1.0]).unwrap();
/// assert_eq!(k.n_ctrl(), 4);
/// assert!(KnotVector::new(2, vec![0.0, 0.0, 0.5, 1.0, 1.0, 1.0]).is_err()); // not clamped
/// ```
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "RawKnots", into = "RawKnots")]
pub struct KnotVector {
    degree: usize,
    knots: Vec<f64>,
}

#[derive(Serialize, Deserialize)]
struct RawKnots {
    degree: usize,
    knots: Vec<f64>,
}

impl TryFrom<RawKnots> for KnotVector {
    type Error = Error;
    fn try_from(r: RawKnots) -> Result<Self> {
        KnotVector::new(r.degree, r.knots)
    }
}

impl From<KnotVector> for RawKnots {
    fn from(k: KnotVector) -> Self {
        RawKnots { degree: k.degree, knots: k.knots }
    }
}

impl KnotVector {
    /// A knot vector after checking every invariant; the error names the offending knot.
    pub fn new(degree: usize, knots: Vec<f64>) -> Result<Self> {
        check_knots(degree, &knots)?;
        Ok(KnotVector { degree, knots })
    }

    /// The clamped knot vector `{0,…,0, ū_1, …, ū_{n−1}, 1,…,1}` of eq. 10 for degree 1, or in general
    /// a clamped vector with the given interior knots.
    pub fn clamped(degree: usize, interior: &[f64], a: f64, b: f64) -> Result<Self> {
        let mut k = vec![a; degree + 1];
        k.extend_from_slice(interior);
        k.extend(std::iter::repeat_n(b, degree + 1));
        KnotVector::new(degree, k)
    }

    pub fn degree(&self) -> usize {
        self.degree
    }
    pub fn knots(&self) -> &[f64] {
        &self.knots
    }
    /// Number of control points (basis functions) `n + 1 = m − p`.
    pub fn n_ctrl(&self) -> usize {
        self.knots.len() - self.degree - 1
    }
    /// Parameter domain `[u_p, u_{n+1}]`.
    pub fn domain(&self) -> (f64, f64) {
        (self.knots[self.degree], self.knots[self.knots.len() - self.degree - 1])
    }
    /// Number of distinct interior knot values.
    pub fn distinct_interior(&self) -> usize {
        let (a, b) = self.domain();
        let mut n = 0;
        let mut last = a;
        for &k in &self.knots {
            if k > a && k < b && k != last {
                n += 1;
                last = k;
            }
        }
        n
    }
    /// Knot span index containing `u` (A2.1).
    pub fn find_span(&self, u: f64) -> usize {
        find_span(self.degree, &self.knots, u)
    }
    /// The `p + 1` non-zero basis functions at `u` in `span` (A2.2).
    pub fn basis(&self, span: usize, u: f64) -> Vec<f64> {
        let mut n = [0.0; NB];
        basis_funs(self.degree, &self.knots, span, u, &mut n);
        n[..=self.degree].to_vec()
    }
    /// Basis functions and derivatives up to order `n ≤ 2` at `u` in `span` (A2.3): `ders[k][r]` is the
    /// k-th derivative of `N_{span−p+r, p}(u)`.
    pub fn ders_basis(&self, span: usize, u: f64, n: usize) -> Vec<Vec<f64>> {
        let mut d = [[0.0; NB]; 3];
        ders_basis_funs(self.degree, &self.knots, span, u, n.min(2), &mut d);
        d[..=n.min(2)].iter().map(|r| r[..=self.degree].to_vec()).collect()
    }
    /// Greville abscissae `(u_{i+1} + … + u_{i+p}) / p`, the parameters at which the control points of a
    /// linear function sit (linear precision).
    pub fn greville(&self) -> Vec<f64> {
        greville(self.degree, &self.knots)
    }
}

/// Checks the knot-vector invariants listed on [`KnotVector`].
pub(crate) fn check_knots(p: usize, k: &[f64]) -> Result<()> {
    let what = "knot vector";
    if p == 0 || p > MAX_DEGREE {
        return Err(Error::input(what, format!("degree {p} must be in 1..={MAX_DEGREE}")));
    }
    if k.len() < 2 * (p + 1) {
        return Err(Error::input(what, format!("{} knots; degree {p} needs at least {}", k.len(), 2 * (p + 1))));
    }
    if let Some(i) = k.iter().position(|v| !v.is_finite()) {
        return Err(Error::input(what, format!("knot {i} is {}", k[i])));
    }
    if let Some(i) = (1..k.len()).find(|&i| k[i] < k[i - 1]) {
        return Err(Error::input(
            what,
            format!("knot {i} = {} < knot {} = {}: not non-decreasing", k[i], i - 1, k[i - 1]),
        ));
    }
    let m = k.len();
    if k[..=p].iter().any(|&v| v != k[0]) || k[m - p - 1..].iter().any(|&v| v != k[m - 1]) {
        return Err(Error::input(what, format!("not clamped: the first and last {} knots must be equal", p + 1)));
    }
    if k[0] >= k[m - 1] {
        return Err(Error::input(what, "empty parameter domain"));
    }
    let mut i = 0;
    while i < m {
        let mut j = i;
        while j + 1 < m && k[j + 1] == k[i] {
            j += 1;
        }
        if j - i + 1 > p + 1 {
            return Err(Error::input(
                what,
                format!("knot {} has multiplicity {} > p + 1 = {}", k[i], j - i + 1, p + 1),
            ));
        }
        i = j + 1;
    }
    Ok(())
}

/// A2.1: the span index `i` with `u_i ≤ u < u_{i+1}` (the last non-empty span for `u` at the end).
#[inline]
pub(crate) fn find_span(p: usize, k: &[f64], u: f64) -> usize {
    let n = k.len() - p - 2; // index of the last control point
    if u >= k[n + 1] {
        // Last non-degenerate span.
        let mut s = n;
        while s > p && k[s] == k[s + 1] {
            s -= 1;
        }
        return s;
    }
    if u <= k[p] {
        let mut s = p;
        while s < n && k[s] == k[s + 1] {
            s += 1;
        }
        return s;
    }
    // Binary search: largest i in [p, n] with k[i] <= u.
    let (mut lo, mut hi) = (p, n + 1);
    while hi - lo > 1 {
        let mid = (lo + hi) / 2;
        if u < k[mid] { hi = mid } else { lo = mid }
    }
    lo
}

/// A2.2: the non-zero basis functions `N_{span−p..=span, p}(u)` into `out[0..=p]`.
#[inline]
pub(crate) fn basis_funs(p: usize, k: &[f64], span: usize, u: f64, out: &mut [f64]) {
    let mut left = [0.0; NB];
    let mut right = [0.0; NB];
    out[0] = 1.0;
    for j in 1..=p {
        left[j] = u - k[span + 1 - j];
        right[j] = k[span + j] - u;
        let mut saved = 0.0;
        for r in 0..j {
            let temp = out[r] / (right[r + 1] + left[j - r]);
            out[r] = saved + right[r + 1] * temp;
            saved = left[j - r] * temp;
        }
        out[j] = saved;
    }
}

/// A2.3: basis functions and their derivatives up to order `nd ≤ 2` (`ders[k][r]` is the k-th derivative
/// of `N_{span−p+r, p}` at `u`; orders above `p` are zero).
#[inline]
pub(crate) fn ders_basis_funs(p: usize, k: &[f64], span: usize, u: f64, nd: usize, ders: &mut [[f64; NB]; 3]) {
    let mut ndu = [[0.0; NB]; NB];
    let mut left = [0.0; NB];
    let mut right = [0.0; NB];
    ndu[0][0] = 1.0;
    for j in 1..=p {
        left[j] = u - k[span + 1 - j];
        right[j] = k[span + j] - u;
        let mut saved = 0.0;
        for r in 0..j {
            ndu[j][r] = right[r + 1] + left[j - r];
            let temp = ndu[r][j - 1] / ndu[j][r];
            ndu[r][j] = saved + right[r + 1] * temp;
            saved = left[j - r] * temp;
        }
        ndu[j][j] = saved;
    }
    for (j, d) in ders[0].iter_mut().enumerate().take(p + 1) {
        *d = ndu[j][p];
    }
    for row in ders.iter_mut().skip(1) {
        row.fill(0.0);
    }
    let nd = nd.min(2);
    let pi = p as isize;
    let mut a = [[0.0; NB]; 2];
    for r in 0..=pi {
        let (mut s1, mut s2) = (0usize, 1usize);
        a[0][0] = 1.0;
        for kk in 1..=(nd.min(p) as isize) {
            let mut d = 0.0;
            let rk = r - kk;
            let pk = pi - kk;
            if r >= kk {
                a[s2][0] = a[s1][0] / ndu[(pk + 1) as usize][rk as usize];
                d = a[s2][0] * ndu[rk as usize][pk as usize];
            }
            let j1 = if rk >= -1 { 1 } else { -rk };
            let j2 = if r - 1 <= pk { kk - 1 } else { pi - r };
            for j in j1..=j2 {
                let (ju, rkj) = (j as usize, (rk + j) as usize);
                a[s2][ju] = (a[s1][ju] - a[s1][ju - 1]) / ndu[(pk + 1) as usize][rkj];
                d += a[s2][ju] * ndu[rkj][pk as usize];
            }
            if r <= pk {
                let ku = kk as usize;
                a[s2][ku] = -a[s1][ku - 1] / ndu[(pk + 1) as usize][r as usize];
                d += a[s2][ku] * ndu[r as usize][pk as usize];
            }
            ders[kk as usize][r as usize] = d;
            std::mem::swap(&mut s1, &mut s2);
        }
    }
    let mut f = p as f64;
    for kk in 1..=nd.min(p) {
        for d in ders[kk].iter_mut().take(p + 1) {
            *d *= f;
        }
        f *= (p - kk) as f64;
    }
}

/// Greville abscissae of a knot vector.
pub(crate) fn greville(p: usize, k: &[f64]) -> Vec<f64> {
    let n = k.len() - p - 1;
    (0..n).map(|i| k[i + 1..=i + p].iter().sum::<f64>() / p as f64).collect()
}

/// Binomial coefficient as f64.
pub(crate) fn binom(n: usize, k: usize) -> f64 {
    if k > n {
        return 0.0;
    }
    let mut r = 1.0;
    for i in 0..k.min(n - k) {
        r = r * (n - i) as f64 / (i + 1) as f64;
    }
    r
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn span_and_basis_match_the_book_example() {
        // The NURBS Book Ex. 2.3: U = {0,0,0,1,2,3,4,4,5,5,5}, p = 2, u = 5/2.
        let k = [0.0, 0.0, 0.0, 1.0, 2.0, 3.0, 4.0, 4.0, 5.0, 5.0, 5.0];
        let s = find_span(2, &k, 2.5);
        assert_eq!(s, 4);
        let mut n = [0.0; NB];
        basis_funs(2, &k, s, 2.5, &mut n);
        assert!(
            (n[0] - 1.0 / 8.0).abs() < 1e-15 && (n[1] - 6.0 / 8.0).abs() < 1e-15 && (n[2] - 1.0 / 8.0).abs() < 1e-15
        );
        // End of the domain falls in the last non-empty span.
        assert_eq!(find_span(2, &k, 5.0), 7);
        assert_eq!(find_span(2, &k, 0.0), 2);
        let mut d = [[0.0; NB]; 3];
        ders_basis_funs(2, &k, s, 2.5, 2, &mut d);
        // N'_{2,2}(5/2) = -1/2, N'_{3,2} = 0, N'_{4,2} = 1/2; N'' = 1, -2, 1.
        assert!((d[1][0] + 0.5).abs() < 1e-14 && d[1][1].abs() < 1e-14 && (d[1][2] - 0.5).abs() < 1e-14);
        assert!((d[2][0] - 1.0).abs() < 1e-14 && (d[2][1] + 2.0).abs() < 1e-14 && (d[2][2] - 1.0).abs() < 1e-14);
    }

    #[test]
    fn bad_knot_vectors_are_refused_with_a_reason() {
        assert!(
            KnotVector::new(1, vec![0.0, 0.0, 0.5, 0.4, 1.0, 1.0]).unwrap_err().to_string().contains("non-decreasing")
        );
        assert!(KnotVector::new(1, vec![0.0, 0.0, f64::NAN, 1.0, 1.0]).is_err());
        assert!(KnotVector::new(1, vec![0.0, 0.5, 0.5, 0.5, 1.0, 1.0]).is_err());
        assert!(
            KnotVector::new(1, vec![0.0, 0.0, 0.5, 0.5, 0.5, 1.0, 1.0])
                .unwrap_err()
                .to_string()
                .contains("multiplicity")
        );
        assert!(KnotVector::new(0, vec![0.0, 1.0]).is_err());
        assert!(KnotVector::new(2, vec![0.0, 0.0, 0.0, 1.0, 1.0, 1.0]).is_ok());
    }
}
