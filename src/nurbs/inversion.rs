//! Point inversion (projection) by Newton–Raphson, eqs 18–26 and Algorithm 2.
//!
//! Solves `f = r·S_u = 0`, `g = r·S_v = 0` with `r = S(u, v) − P` and the Jacobian of eq. 19. The
//! derivatives are exact by default (basis-function derivatives); [`Derivatives::FiniteDifference`]
//! reproduces the paper's finite differences (eqs 20–22: central inside, forward/backward at the
//! domain boundary) with parameter step `h`. Iteration stops when any criterion holds: the step is
//! small in space (eq. 23, `ε₁`), the point lies on the surface (eq. 24, `ε₁`), or both cosines are
//! zero (eqs 25–26, `ε₂`). Parameters are clamped to the domain (an open surface).

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::surface::{NurbsSurface, SurfaceDerivs};
use super::tol;
use crate::terrain::GridCloud;

/// How the surface derivatives in Newton's method are obtained.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Derivatives {
    /// Exact derivatives of the B-spline basis (A2.3, A3.6, A4.4).
    #[default]
    Exact,
    /// The paper's finite differences (eqs 20–22), for reproduction and cross-checks.
    FiniteDifference,
}

/// Newton settings.
#[derive(Debug, Clone, Copy)]
pub struct InversionSettings {
    pub eps1: f64,
    pub eps2: f64,
    pub max_iter: usize,
    pub derivatives: Derivatives,
    /// Finite-difference step in parameter units.
    pub fd_step: f64,
}

impl Default for InversionSettings {
    fn default() -> Self {
        InversionSettings { eps1: 1e-7, eps2: 1e-9, max_iter: 30, derivatives: Derivatives::Exact, fd_step: 1e-5 }
    }
}

/// The result of projecting one point.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Projection {
    pub u: f64,
    pub v: f64,
    /// 3D distance `|S(u, v) − P|`.
    pub distance: f64,
    pub iterations: u32,
    pub converged: bool,
}

fn sub(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}
fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}
fn norm(a: [f64; 3]) -> f64 {
    dot(a, a).sqrt()
}

/// Surface point and derivatives for Newton, exact or by finite differences.
fn derivs(s: &NurbsSurface, u: f64, v: f64, set: &InversionSettings) -> SurfaceDerivs {
    match set.derivatives {
        Derivatives::Exact => exact(s, u, v),
        Derivatives::FiniteDifference => finite(s, u, v, set.fd_step),
    }
}

#[inline]
fn exact(s: &NurbsSurface, u: f64, v: f64) -> SurfaceDerivs {
    if s.is_graph() {
        // S = (x(u), y(v), z(u, v)) with x, y affine: only z needs the basis functions.
        let ((ua, _), (va, _)) = s.domain();
        let e = crate::terrain::Surface::extent(s);
        let (sx, sy) = s.scale();
        let d = s.z_derivs(u, v);
        SurfaceDerivs {
            s: [e.x_min + (u - ua) * sx, e.y_min + (v - va) * sy, d[0]],
            su: [sx, 0.0, d[1]],
            sv: [0.0, sy, d[2]],
            suu: [0.0, 0.0, d[3]],
            suv: [0.0, 0.0, d[4]],
            svv: [0.0, 0.0, d[5]],
        }
    } else {
        s.derivatives(u, v)
    }
}

/// Finite-difference derivatives of `S` (eqs 20–22 for second order; the matching first-order
/// differences), one-sided where a central stencil would leave the domain.
fn finite(s: &NurbsSurface, u: f64, v: f64, h: f64) -> SurfaceDerivs {
    let ((ua, ub), (va, vb)) = s.domain();
    let p = |u: f64, v: f64| s.point(u, v);
    // Stencil offsets along one parameter: central (−h, 0, h) or one-sided (0, h, 2h) / (−2h, −h, 0).
    let stencil = |x: f64, a: f64, b: f64| -> (f64, f64, f64, u8) {
        if x - h >= a && x + h <= b {
            (x - h, x, x + h, 0)
        } else if x - h < a {
            (x, x + h, x + 2.0 * h, 1)
        } else {
            (x - 2.0 * h, x - h, x, 2)
        }
    };
    let d1 = |f0: [f64; 3], f1: [f64; 3], f2: [f64; 3], kind: u8| -> [f64; 3] {
        let mut o = [0.0; 3];
        for t in 0..3 {
            o[t] = match kind {
                0 => (f2[t] - f0[t]) / (2.0 * h),
                1 => (-3.0 * f0[t] + 4.0 * f1[t] - f2[t]) / (2.0 * h),
                _ => (f0[t] - 4.0 * f1[t] + 3.0 * f2[t]) / (2.0 * h),
            };
        }
        o
    };
    let d2 = |f0: [f64; 3], f1: [f64; 3], f2: [f64; 3]| -> [f64; 3] {
        let mut o = [0.0; 3];
        for t in 0..3 {
            o[t] = (f2[t] - 2.0 * f1[t] + f0[t]) / (h * h);
        }
        o
    };
    let (u0, u1, u2, ku) = stencil(u, ua, ub);
    let (v0, v1, v2, kv) = stencil(v, va, vb);
    let s00 = p(u, v);
    let (a0, a1, a2) = (p(u0, v), p(u1, v), p(u2, v));
    let (b0, b1, b2) = (p(u, v0), p(u, v1), p(u, v2));
    // Mixed derivative from the four corners of the (u, v) stencils' outer points.
    let (ul, uh) = (u0, u2);
    let (vl, vh) = (v0, v2);
    let (c11, c12, c21, c22) = (p(ul, vl), p(ul, vh), p(uh, vl), p(uh, vh));
    let mut suv = [0.0; 3];
    for t in 0..3 {
        suv[t] = (c22[t] - c21[t] - c12[t] + c11[t]) / ((uh - ul) * (vh - vl));
    }
    SurfaceDerivs {
        s: s00,
        su: d1(a0, a1, a2, ku),
        sv: d1(b0, b1, b2, kv),
        suu: d2(a0, a1, a2),
        suv,
        svv: d2(b0, b1, b2),
    }
}

/// Algorithm 2: projects `pt` onto the surface starting from `(u0, v0)`.
pub fn project(s: &NurbsSurface, pt: [f64; 3], u0: f64, v0: f64, set: &InversionSettings) -> Projection {
    let ((ua, ub), (va, vb)) = s.domain();
    let (mut u, mut v) = (u0.clamp(ua, ub), v0.clamp(va, vb));
    let mut d = derivs(s, u, v, set);
    let zero_cos = |d: &SurfaceDerivs, r: [f64; 3], dist: f64| -> bool {
        dot(d.su, r).abs() <= set.eps2 * norm(d.su) * dist && dot(d.sv, r).abs() <= set.eps2 * norm(d.sv) * dist
    };
    let mut r = sub(d.s, pt);
    let mut dist = norm(r);
    if dist <= set.eps1 || zero_cos(&d, r, dist) {
        return Projection { u, v, distance: dist, iterations: 0, converged: true };
    }
    for it in 1..=set.max_iter as u32 {
        let f = dot(r, d.su);
        let g = dot(r, d.sv);
        let j11 = dot(d.su, d.su) + dot(r, d.suu);
        let j12 = dot(d.su, d.sv) + dot(r, d.suv);
        let j22 = dot(d.sv, d.sv) + dot(r, d.svv);
        // Newton step of eq. 19; where J is not positive definite (a point far above a concave patch)
        // or the step does not descend, the diagonal is shifted (Levenberg–Marquardt) until it does.
        let scale = (j11.abs() + j22.abs()).max(1e-300);
        let mut mu = 0.0;
        let (mut nu, mut nv, mut nd, mut ndist) = (u, v, d, dist);
        let mut descended = false;
        for _ in 0..12 {
            let (a11, a22) = (j11 + mu, j22 + mu);
            let det = a11 * a22 - j12 * j12;
            if !(a11 > 0.0 && det > 0.0) {
                mu = if mu == 0.0 { 1e-3 * scale + (-j11.min(j22)).max(0.0) + j12.abs() } else { mu * 10.0 };
                continue;
            }
            let mut du = (-f * a22 + g * j12) / det;
            let mut dv = (-g * a11 + f * j12) / det;
            // A parameter pushed out of the domain stays on its boundary; the other one then takes
            // the Newton step of the remaining equation (the closest point lies on the boundary).
            let u_out = u + du < ua || u + du > ub;
            let v_out = v + dv < va || v + dv > vb;
            if u_out && !v_out {
                du = (u + du).clamp(ua, ub) - u;
                dv = (-g - j12 * du) / a22;
            } else if v_out && !u_out {
                dv = (v + dv).clamp(va, vb) - v;
                du = (-f - j12 * dv) / a11;
            }
            // Damped step: halve until the distance does not grow.
            let mut lam = 1.0;
            for _ in 0..4 {
                nu = (u + lam * du).clamp(ua, ub);
                nv = (v + lam * dv).clamp(va, vb);
                nd = derivs(s, nu, nv, set);
                ndist = norm(sub(nd.s, pt));
                if ndist <= dist * (1.0 + tol::ROUND_REL) + tol::ROUND_ABS {
                    descended = true;
                    break;
                }
                lam *= 0.5;
            }
            if descended {
                break;
            }
            mu = if mu == 0.0 { 1e-3 * scale } else { mu * 10.0 };
        }
        if !descended {
            // No descent in any direction tried: the current point is a minimum to rounding.
            // Converged if the gradient vanishes, except components blocked by the domain boundary.
            let fe = if (u <= ua && f > 0.0) || (u >= ub && f < 0.0) { 0.0 } else { f };
            let ge = if (v <= va && g > 0.0) || (v >= vb && g < 0.0) { 0.0 } else { g };
            let small = fe.abs().max(ge.abs()) <= 1e3 * set.eps2 * dist * scale.sqrt();
            return Projection { u, v, distance: dist, iterations: it, converged: small };
        }
        // Eq. 23 with the step actually taken.
        let mut step = [0.0; 3];
        for t in 0..3 {
            step[t] = (nu - u) * d.su[t] + (nv - v) * d.sv[t];
        }
        let nr = sub(nd.s, pt);
        u = nu;
        v = nv;
        d = nd;
        r = nr;
        dist = ndist;
        if norm(step) <= set.eps1 || dist <= set.eps1 || zero_cos(&d, r, dist) {
            return Projection { u, v, distance: dist, iterations: it, converged: true };
        }
    }
    Projection { u, v, distance: dist, iterations: set.max_iter as u32, converged: false }
}

/// Projects every node of `grid` (in parallel), each starting from the parameters of its own (x, y):
/// for a height field the vertical foot point, close to the closest one.
pub fn invert_grid(s: &NurbsSurface, grid: &GridCloud, set: &InversionSettings) -> Vec<Projection> {
    (0..grid.len())
        .into_par_iter()
        .with_min_len(256)
        .map(|k| {
            let (i, j) = (k % grid.nx, k / grid.nx);
            let (x, y) = (grid.x(i), grid.y(j));
            let (u0, v0) = s.params_at(x, y);
            project(s, [x, y, grid.z[k]], u0, v0, set)
        })
        .collect()
}
