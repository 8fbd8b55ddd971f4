//! The tensor-product NURBS surface: evaluation with exact first and second derivatives (A3.6 on
//! homogeneous points, A4.4 for the rational quotient), batched evaluation on a grid, the terrain
//! [`Surface`] trait, and JSON storage.
//!
//! Control points are 3D `[x, y, z]` with weights. A surface fitted to a height field (see
//! [`super::fit_grid`]) is a *graph*: its weights are all 1 and its control points' x and y sit at the
//! Greville abscissae mapped onto the grid's extent, so by linear precision `x(u, v)` and `y(u, v)` are
//! exactly affine and `height(x, y)` is a direct evaluation. Any other surface (a rational one, or x/y
//! control coordinates moved) is still a valid terrain model: `height` then solves `(x, y)(u, v) = (x, y)`
//! by Newton's method.

use std::path::Path;

use serde::{Deserialize, Serialize};

use super::knots::{NB, basis_funs, binom, check_knots, ders_basis_funs, find_span, greville};
use crate::terrain::{Rect, Surface};
use crate::{Error, Result};

/// Derivatives of the surface point up to second order at one parameter pair.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct SurfaceDerivs {
    pub s: [f64; 3],
    pub su: [f64; 3],
    pub sv: [f64; 3],
    pub suu: [f64; 3],
    pub suv: [f64; 3],
    pub svv: [f64; 3],
}

/// A `p × q` NURBS surface over clamped knot vectors.
///
/// Stored in JSON as degrees, knot vectors, control points (index `j·n_u + i`, `i` along u), weights and
/// the metric extent that the parameter domain maps onto; loading re-validates everything.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(try_from = "RawSurface", into = "RawSurface")]
pub struct NurbsSurface {
    raw: RawSurface,
    /// Whether the surface is a graph over its extent (weights 1, x/y affine in u/v).
    graph: bool,
    /// z coordinates of the control points (the graph fast path).
    cz: Vec<f64>,
}

/// The serialised form of a [`NurbsSurface`].
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawSurface {
    degree_u: usize,
    degree_v: usize,
    knots_u: Vec<f64>,
    knots_v: Vec<f64>,
    n_u: usize,
    n_v: usize,
    control: Vec<[f64; 3]>,
    weights: Vec<f64>,
    extent: Rect,
}

impl TryFrom<RawSurface> for NurbsSurface {
    type Error = Error;
    fn try_from(r: RawSurface) -> Result<Self> {
        NurbsSurface::new(r.degree_u, r.degree_v, r.knots_u, r.knots_v, r.control, r.weights, r.extent)
    }
}

impl From<NurbsSurface> for RawSurface {
    fn from(s: NurbsSurface) -> Self {
        s.raw
    }
}

impl NurbsSurface {
    /// A surface after validating knots, sizes, finiteness and positive weights. The parameter domain
    /// maps affinely onto `extent` (u to x, v to y) for [`Surface`] queries.
    pub fn new(
        degree_u: usize,
        degree_v: usize,
        knots_u: Vec<f64>,
        knots_v: Vec<f64>,
        control: Vec<[f64; 3]>,
        weights: Vec<f64>,
        extent: Rect,
    ) -> Result<Self> {
        check_knots(degree_u, &knots_u).map_err(|e| Error::input("surface knots_u", e.to_string()))?;
        check_knots(degree_v, &knots_v).map_err(|e| Error::input("surface knots_v", e.to_string()))?;
        let n_u = knots_u.len() - degree_u - 1;
        let n_v = knots_v.len() - degree_v - 1;
        if control.len() != n_u * n_v {
            return Err(Error::input(
                "surface",
                format!("{} control points; the knot vectors need {n_u} × {n_v}", control.len()),
            ));
        }
        if weights.len() != control.len() {
            return Err(Error::input(
                "surface",
                format!("{} weights for {} control points", weights.len(), control.len()),
            ));
        }
        if let Some(k) = control.iter().position(|c| c.iter().any(|v| !v.is_finite())) {
            return Err(Error::input("surface", format!("control point {k} is not finite")));
        }
        if let Some(k) = weights.iter().position(|w| !(w.is_finite() && *w > 0.0)) {
            return Err(Error::input("surface", format!("weight {k} = {} must be positive", weights[k])));
        }
        let extent = Rect::new(extent.x_min, extent.y_min, extent.x_max, extent.y_max)?;
        let raw = RawSurface { degree_u, degree_v, knots_u, knots_v, n_u, n_v, control, weights, extent };
        let graph = is_graph(&raw);
        let cz = raw.control.iter().map(|c| c[2]).collect();
        Ok(NurbsSurface { raw, graph, cz })
    }

    /// A non-rational graph surface `z = f(x, y)` from z control values (index `j·n_u + i`): x and y of
    /// the control points are placed at the Greville abscissae mapped onto `extent`.
    pub fn from_heights(
        degree_u: usize,
        degree_v: usize,
        knots_u: Vec<f64>,
        knots_v: Vec<f64>,
        z: Vec<f64>,
        extent: Rect,
    ) -> Result<Self> {
        check_knots(degree_u, &knots_u)?;
        check_knots(degree_v, &knots_v)?;
        let gu = greville(degree_u, &knots_u);
        let gv = greville(degree_v, &knots_v);
        if z.len() != gu.len() * gv.len() {
            return Err(Error::input(
                "surface",
                format!("{} heights for {} × {} control points", z.len(), gu.len(), gv.len()),
            ));
        }
        let (ua, ub) = (knots_u[degree_u], knots_u[knots_u.len() - 1]);
        let (va, vb) = (knots_v[degree_v], knots_v[knots_v.len() - 1]);
        let mut control = Vec::with_capacity(z.len());
        for (j, &v) in gv.iter().enumerate() {
            let y = extent.y_min + (v - va) / (vb - va) * extent.height();
            for (i, &u) in gu.iter().enumerate() {
                let x = extent.x_min + (u - ua) / (ub - ua) * extent.width();
                control.push([x, y, z[j * gu.len() + i]]);
            }
        }
        let w = vec![1.0; control.len()];
        NurbsSurface::new(degree_u, degree_v, knots_u, knots_v, control, w, extent)
    }

    pub fn degree_u(&self) -> usize {
        self.raw.degree_u
    }
    pub fn degree_v(&self) -> usize {
        self.raw.degree_v
    }
    pub fn knots_u(&self) -> &[f64] {
        &self.raw.knots_u
    }
    pub fn knots_v(&self) -> &[f64] {
        &self.raw.knots_v
    }
    /// Control points along u.
    pub fn n_u(&self) -> usize {
        self.raw.n_u
    }
    /// Control points along v.
    pub fn n_v(&self) -> usize {
        self.raw.n_v
    }
    /// Control points `[x, y, z]`, index `j·n_u + i`.
    pub fn control(&self) -> &[[f64; 3]] {
        &self.raw.control
    }
    pub fn weights(&self) -> &[f64] {
        &self.raw.weights
    }
    /// Whether every weight is 1.
    pub fn is_rational(&self) -> bool {
        self.raw.weights.iter().any(|&w| w != 1.0)
    }
    /// Whether the surface is a graph with x, y affine in u, v (the fast path for height queries).
    pub fn is_graph(&self) -> bool {
        self.graph
    }
    /// z of the control points, index `j·n_u + i`.
    pub fn control_z(&self) -> &[f64] {
        &self.cz
    }
    /// Parameter domains `((u_a, u_b), (v_a, v_b))`.
    pub fn domain(&self) -> ((f64, f64), (f64, f64)) {
        let r = &self.raw;
        (
            (r.knots_u[r.degree_u], r.knots_u[r.knots_u.len() - 1]),
            (r.knots_v[r.degree_v], r.knots_v[r.knots_v.len() - 1]),
        )
    }
    /// Metres of x per unit of u and of y per unit of v (the affine map of the extent).
    pub(crate) fn scale(&self) -> (f64, f64) {
        let ((ua, ub), (va, vb)) = self.domain();
        (self.raw.extent.width() / (ub - ua), self.raw.extent.height() / (vb - va))
    }
    /// The parameters `(u, v)` of the affine map of `(x, y)`, clamped to the domain.
    pub fn affine_params(&self, x: f64, y: f64) -> (f64, f64) {
        let ((ua, ub), (va, vb)) = self.domain();
        let e = &self.raw.extent;
        let u = ua + (x - e.x_min) / e.width() * (ub - ua);
        let v = va + (y - e.y_min) / e.height() * (vb - va);
        (u.clamp(ua, ub), v.clamp(va, vb))
    }

    /// The surface point `S(u, v)`.
    pub fn point(&self, u: f64, v: f64) -> [f64; 3] {
        self.derivs_order(u, v, 0).s
    }

    /// `S` and its exact partial derivatives up to second order (A3.6 on the homogeneous control net,
    /// then A4.4 for the rational quotient).
    pub fn derivatives(&self, u: f64, v: f64) -> SurfaceDerivs {
        self.derivs_order(u, v, 2)
    }

    fn derivs_order(&self, u: f64, v: f64, d: usize) -> SurfaceDerivs {
        let r = &self.raw;
        let (p, q) = (r.degree_u, r.degree_v);
        let ((ua, ub), (va, vb)) = self.domain();
        let (u, v) = (u.clamp(ua, ub), v.clamp(va, vb));
        let su = find_span(p, &r.knots_u, u);
        let sv = find_span(q, &r.knots_v, v);
        let mut nu = [[0.0; NB]; 3];
        let mut nv = [[0.0; NB]; 3];
        ders_basis_funs(p, &r.knots_u, su, u, d, &mut nu);
        ders_basis_funs(q, &r.knots_v, sv, v, d, &mut nv);
        // Homogeneous derivatives A[k][l] = (w·P, w) differentiated k times in u, l times in v.
        let mut a = [[[0.0f64; 4]; 3]; 3];
        for (l, nvl) in nv.iter().enumerate().take(d + 1) {
            for s in 0..=q {
                let row = (sv - q + s) * r.n_u;
                let mut temp = [[0.0f64; 4]; 3];
                for ri in 0..=p {
                    let idx = row + su - p + ri;
                    let c = r.control[idx];
                    let w = r.weights[idx];
                    let pw = [c[0] * w, c[1] * w, c[2] * w, w];
                    for (k, tk) in temp.iter_mut().enumerate().take(d + 1) {
                        let b = nu[k][ri];
                        for t in 0..4 {
                            tk[t] += b * pw[t];
                        }
                    }
                }
                for k in 0..=(d - l) {
                    for t in 0..4 {
                        a[k][l][t] += nvl[s] * temp[k][t];
                    }
                }
            }
        }
        // A4.4: S^{(k,l)} = (A^{(k,l)} − Σ binomial terms) / w.
        let mut skl = [[[0.0f64; 3]; 3]; 3];
        let w0 = a[0][0][3];
        for k in 0..=d {
            for l in 0..=(d - k) {
                let mut val = [a[k][l][0], a[k][l][1], a[k][l][2]];
                for j in 1..=l {
                    let c = binom(l, j) * a[0][j][3];
                    for t in 0..3 {
                        val[t] -= c * skl[k][l - j][t];
                    }
                }
                for i in 1..=k {
                    let c = binom(k, i) * a[i][0][3];
                    for t in 0..3 {
                        val[t] -= c * skl[k - i][l][t];
                    }
                    let mut v2 = [0.0; 3];
                    for j in 1..=l {
                        let c2 = binom(l, j) * a[i][j][3];
                        for t in 0..3 {
                            v2[t] += c2 * skl[k - i][l - j][t];
                        }
                    }
                    for t in 0..3 {
                        val[t] -= binom(k, i) * v2[t];
                    }
                }
                for t in 0..3 {
                    skl[k][l][t] = val[t] / w0;
                }
            }
        }
        SurfaceDerivs { s: skl[0][0], su: skl[1][0], sv: skl[0][1], suu: skl[2][0], suv: skl[1][1], svv: skl[0][2] }
    }

    /// Graph fast path: `[z, z_u, z_v, z_uu, z_uv, z_vv]` of a non-rational surface at `(u, v)`.
    #[inline]
    pub(crate) fn z_derivs(&self, u: f64, v: f64) -> [f64; 6] {
        let r = &self.raw;
        let (p, q) = (r.degree_u, r.degree_v);
        let su = find_span(p, &r.knots_u, u);
        let sv = find_span(q, &r.knots_v, v);
        let mut nu = [[0.0; NB]; 3];
        let mut nv = [[0.0; NB]; 3];
        ders_basis_funs(p, &r.knots_u, su, u, 2, &mut nu);
        ders_basis_funs(q, &r.knots_v, sv, v, 2, &mut nv);
        let mut out = [0.0; 6];
        for s in 0..=q {
            let row = &self.cz[(sv - q + s) * r.n_u + su - p..][..=p];
            let (mut t0, mut t1, mut t2) = (0.0, 0.0, 0.0);
            for (ri, &c) in row.iter().enumerate() {
                t0 += nu[0][ri] * c;
                t1 += nu[1][ri] * c;
                t2 += nu[2][ri] * c;
            }
            out[0] += nv[0][s] * t0;
            out[1] += nv[0][s] * t1;
            out[2] += nv[1][s] * t0;
            out[3] += nv[0][s] * t2;
            out[4] += nv[1][s] * t1;
            out[5] += nv[2][s] * t0;
        }
        out
    }

    /// `z` at every pair of `us × vs` (row-major, u fastest), for a graph surface: one pass of
    /// precomputed basis functions per parameter, then two small contractions.
    pub fn eval_grid_z(&self, us: &[f64], vs: &[f64]) -> Vec<f64> {
        if !self.graph || self.is_rational() {
            return vs
                .iter()
                .flat_map(|&v| us.iter().map(move |&u| (u, v)))
                .map(|(u, v)| self.point(u, v)[2])
                .collect();
        }
        let r = &self.raw;
        grid_heights(r.degree_u, &r.knots_u, r.degree_v, &r.knots_v, &self.cz, us, vs, None)
            .expect("without a limit the evaluation never stops early")
    }

    /// Parameters `(u, v)` whose surface point lies above `(x, y)`: the affine map for a graph, Newton's
    /// method on `(x, y)(u, v)` otherwise (clamped to the domain).
    pub fn params_at(&self, x: f64, y: f64) -> (f64, f64) {
        let (mut u, mut v) = self.affine_params(x, y);
        if self.graph {
            return (u, v);
        }
        let ((ua, ub), (va, vb)) = self.domain();
        for _ in 0..30 {
            let d = self.derivs_order(u, v, 1);
            let (fx, fy) = (d.s[0] - x, d.s[1] - y);
            let det = d.su[0] * d.sv[1] - d.sv[0] * d.su[1];
            if fx.abs() + fy.abs() < 1e-10 * (1.0 + x.abs() + y.abs()) || det.abs() < 1e-300 {
                break;
            }
            let du = (d.sv[1] * fx - d.sv[0] * fy) / det;
            let dv = (-d.su[1] * fx + d.su[0] * fy) / det;
            u = (u - du).clamp(ua, ub);
            v = (v - dv).clamp(va, vb);
        }
        (u, v)
    }

    /// Writes the surface as JSON (atomically).
    pub fn save_json(&self, path: &Path) -> Result<()> {
        let s = serde_json::to_vec_pretty(self).map_err(|e| Error::parse(path, e.to_string()))?;
        crate::io::write_atomic(path, &s)
    }

    /// Reads and validates a surface written by [`NurbsSurface::save_json`].
    pub fn load_json(path: &Path) -> Result<Self> {
        let s = std::fs::read(path).map_err(|e| Error::io(path, e))?;
        serde_json::from_slice(&s).map_err(|e| Error::parse(path, e.to_string()))
    }
}

fn is_graph(r: &RawSurface) -> bool {
    if r.weights.iter().any(|&w| w != 1.0) {
        return false;
    }
    let gu = greville(r.degree_u, &r.knots_u);
    let gv = greville(r.degree_v, &r.knots_v);
    let (ua, ub) = (r.knots_u[r.degree_u], r.knots_u[r.knots_u.len() - 1]);
    let (va, vb) = (r.knots_v[r.degree_v], r.knots_v[r.knots_v.len() - 1]);
    let tol = 1e-9 * (r.extent.width() + r.extent.height());
    gv.iter().enumerate().all(|(j, &v)| {
        let y = r.extent.y_min + (v - va) / (vb - va) * r.extent.height();
        gu.iter().enumerate().all(|(i, &u)| {
            let x = r.extent.x_min + (u - ua) / (ub - ua) * r.extent.width();
            let c = r.control[j * r.n_u + i];
            (c[0] - x).abs() <= tol && (c[1] - y).abs() <= tol
        })
    })
}

impl Surface for NurbsSurface {
    fn height(&self, x: f64, y: f64) -> f64 {
        let (u, v) = self.params_at(x, y);
        if self.graph { self.z_derivs(u, v)[0] } else { self.point(u, v)[2] }
    }

    /// Exact gradient from the basis-function derivatives: `(z_u / x_u, z_v / y_v)` for a graph, the
    /// chain rule through the inverse Jacobian of `(x, y)(u, v)` otherwise.
    fn gradient(&self, x: f64, y: f64) -> [f64; 2] {
        let (u, v) = self.params_at(x, y);
        if self.graph {
            let (sx, sy) = self.scale();
            let d = self.z_derivs(u, v);
            return [d[1] / sx, d[2] / sy];
        }
        let d = self.derivs_order(u, v, 1);
        let det = d.su[0] * d.sv[1] - d.sv[0] * d.su[1];
        // [z_x z_y] = [z_u z_v] · J⁻¹ with J = ∂(x, y)/∂(u, v).
        let zx = (d.su[2] * d.sv[1] - d.sv[2] * d.su[1]) / det;
        let zy = (-d.su[2] * d.sv[0] + d.sv[2] * d.su[0]) / det;
        [zx, zy]
    }

    fn extent(&self) -> Rect {
        self.raw.extent
    }
}

/// The heights of the non-rational height net `(ku, kv, cz)` (degrees `p`, `q`, `cz[j·n_u + i]`) at
/// every pair of `us × vs` (row-major, u fastest): one pass of basis functions per parameter, then two
/// small contractions per row ([`NurbsSurface::eval_grid_z`] is this). With `stop = Some((z, limit))`
/// (`z` the data on the same grid) it gives `None` as soon as a row has a point with `|S − z| > limit`
/// (rows run in parallel; whether it stops does not depend on which row is seen first).
pub(crate) fn grid_heights(
    p: usize,
    ku: &[f64],
    q: usize,
    kv: &[f64],
    cz: &[f64],
    us: &[f64],
    vs: &[f64],
    stop: Option<(&[f64], f64)>,
) -> Option<Vec<f64>> {
    use rayon::prelude::*;
    use std::sync::atomic::{AtomicBool, Ordering};
    let n_u = ku.len() - p - 1;
    let bu: Vec<(usize, [f64; NB])> = us
        .iter()
        .map(|&u| {
            let s = find_span(p, ku, u);
            let mut b = [0.0; NB];
            basis_funs(p, ku, s, u, &mut b);
            (s, b)
        })
        .collect();
    let nx = us.len().max(1);
    let mut out = vec![0.0; us.len() * vs.len()];
    let over = AtomicBool::new(false);
    out.par_chunks_mut(nx).zip(vs.par_iter()).enumerate().for_each_init(
        || vec![0.0; n_u],
        |tmp, (j, (orow, &v))| {
            if stop.is_some() && over.load(Ordering::Relaxed) {
                return;
            }
            let s = find_span(q, kv, v);
            let mut b = [0.0; NB];
            basis_funs(q, kv, s, v, &mut b);
            tmp.fill(0.0);
            for t in 0..=q {
                let crow = &cz[(s - q + t) * n_u..][..n_u];
                for (x, &c) in tmp.iter_mut().zip(crow) {
                    *x += b[t] * c;
                }
            }
            for (o, (su, bb)) in orow.iter_mut().zip(&bu) {
                let seg = &tmp[su - p..=*su];
                *o = seg.iter().zip(bb).map(|(a, b)| a * b).sum();
            }
            if let Some((z, limit)) = stop
                && orow.iter().zip(&z[j * nx..(j + 1) * nx]).any(|(s, z)| (s - z).abs() > limit)
            {
                over.store(true, Ordering::Relaxed);
            }
        },
    );
    (!over.load(Ordering::Relaxed)).then_some(out)
}
