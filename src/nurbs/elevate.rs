//! Degree elevation (The NURBS Book A5.9 for curves, A5.10 for surfaces): exact, the surface does not
//! change; every distinct knot gains `t` in multiplicity.
//!
//! The curve routine works on "points" of any dimension `dim` stored contiguously (`pts[i·dim + c]`),
//! so elevating a surface in one direction is a single call in which each point is a whole row (or
//! column) of the control net, which is what A5.10 does row by row.

use super::knots::binom;

/// Bezier degree-elevation coefficients from degree `p` to `p + t` (A5.9's `bezalfs`).
fn bezier_alphas(p: usize, t: usize) -> Vec<Vec<f64>> {
    let ph = p + t;
    let ph2 = ph / 2;
    let mut bezalfs = vec![vec![0.0; p + 1]; ph + 1];
    bezalfs[0][0] = 1.0;
    bezalfs[ph][p] = 1.0;
    for i in 1..=ph2 {
        let inv = 1.0 / binom(ph, i);
        let mpi = p.min(i);
        for j in i.saturating_sub(t)..=mpi {
            bezalfs[i][j] = inv * binom(p, j) * binom(t, i - j);
        }
    }
    for i in ph2 + 1..ph {
        let mpi = p.min(i);
        for j in i.saturating_sub(t)..=mpi {
            bezalfs[i][j] = bezalfs[ph - i][p - j];
        }
    }
    bezalfs
}

/// A5.9's knot insertion: inserts `ub` `r` times into the segment `bpts` (knots `k` from span `a`,
/// `ub` of multiplicity `mul`) to get the Bezier segment; the points the next segment starts with go
/// to `next_bpts`.
fn insert_to_bezier(
    k: &[f64],
    p: usize,
    a: usize,
    mul: usize,
    r: usize,
    ua: f64,
    ub: f64,
    dim: usize,
    alfs: &mut [f64],
    bpts: &mut [f64],
    next_bpts: &mut [f64],
) {
    let numer = ub - ua;
    for kk in (mul + 1..=p).rev() {
        alfs[kk - mul - 1] = numer / (k[a + kk] - ua);
    }
    for j in 1..=r {
        let save = r - j;
        let s = mul + j;
        for kk in (s..=p).rev() {
            let al = alfs[kk - s];
            for c in 0..dim {
                bpts[kk * dim + c] = al * bpts[kk * dim + c] + (1.0 - al) * bpts[(kk - 1) * dim + c];
            }
        }
        let src = bpts[p * dim..(p + 1) * dim].to_vec();
        next_bpts[save * dim..(save + 1) * dim].copy_from_slice(&src);
    }
}

/// Degree-elevates the Bezier segment `bpts` of degree `p` by `t` into `ebpts` (from index `lbz`).
fn elevate_bezier(bezalfs: &[Vec<f64>], p: usize, t: usize, lbz: usize, dim: usize, bpts: &[f64], ebpts: &mut [f64]) {
    let ph = p + t;
    for i in lbz..=ph {
        let e = &mut ebpts[i * dim..(i + 1) * dim];
        e.fill(0.0);
        let mpi = p.min(i);
        for j in i.saturating_sub(t)..=mpi {
            let c0 = bezalfs[i][j];
            for c in 0..dim {
                e[c] += c0 * bpts[j * dim + c];
            }
        }
    }
}

/// A5.9's knot removal: removes `ua` `oldr − 1` times between the points written so far (`qw`, up to
/// `cind`, knots `uh` up to `kind`) and the elevated segment `ebpts`.
fn remove_knot_ua(
    oldr: isize,
    ph: usize,
    lbz: usize,
    kind: usize,
    cind: usize,
    ua: f64,
    ub: f64,
    dim: usize,
    uh: &[f64],
    qw: &mut [f64],
    ebpts: &mut [f64],
) {
    let oldr_u = oldr as usize;
    let mut first = kind - 2;
    let mut last = kind;
    let den = ub - ua;
    let bet = (ub - uh[kind - 1]) / den;
    for tr in 1..oldr_u {
        let mut i = first;
        let mut j = last;
        let mut kj = j as isize - kind as isize + 1;
        while j as isize - i as isize > tr as isize {
            if i < cind {
                let alf = (ub - uh[i]) / (ua - uh[i]);
                for c in 0..dim {
                    qw[i * dim + c] = alf * qw[i * dim + c] + (1.0 - alf) * qw[(i - 1) * dim + c];
                }
            }
            if j >= lbz {
                let kju = kj as usize;
                if j as isize - tr as isize <= kind as isize - ph as isize + oldr {
                    let gam = (ub - uh[j - tr]) / den;
                    for c in 0..dim {
                        ebpts[kju * dim + c] = gam * ebpts[kju * dim + c] + (1.0 - gam) * ebpts[(kju + 1) * dim + c];
                    }
                } else {
                    for c in 0..dim {
                        ebpts[kju * dim + c] = bet * ebpts[kju * dim + c] + (1.0 - bet) * ebpts[(kju + 1) * dim + c];
                    }
                }
            }
            i += 1;
            j -= 1;
            kj -= 1;
        }
        first -= 1;
        last += 1;
    }
}

/// A5.9: elevates a degree-`p` curve (knots `k`, `n + 1` points of dimension `dim`) by `t`.
/// Returns the new knots and points.
pub(crate) fn elevate_curve(p: usize, k: &[f64], pts: &[f64], dim: usize, t: usize) -> (Vec<f64>, Vec<f64>) {
    if t == 0 {
        return (k.to_vec(), pts.to_vec());
    }
    let m = k.len() - 1;
    let ph = p + t;
    let bezalfs = bezier_alphas(p, t);
    // Upper bounds on the output sizes: every distinct interior knot gains t.
    let distinct = {
        let mut d = 0;
        for i in 1..k.len() {
            if k[i] != k[i - 1] {
                d += 1;
            }
        }
        d
    };
    let n_pts = pts.len() / dim;
    let cap_pts = n_pts + distinct * t + t + 1;
    let mut qw = vec![0.0; cap_pts * dim];
    let mut uh = vec![0.0; cap_pts + ph + 1];
    let mut bpts = vec![0.0; (p + 1) * dim];
    let mut ebpts = vec![0.0; (ph + 1) * dim];
    let mut next_bpts = vec![0.0; p.saturating_sub(1).max(1) * dim];
    let mut alfs = vec![0.0; p.max(1)];

    let mut mh = ph;
    let mut kind = ph + 1;
    let mut r: isize = -1;
    let mut a = p;
    let mut b = p + 1;
    let mut cind = 1usize;
    let mut ua = k[0];
    qw[..dim].copy_from_slice(&pts[..dim]);
    for x in uh.iter_mut().take(ph + 1) {
        *x = ua;
    }
    bpts.copy_from_slice(&pts[..(p + 1) * dim]);
    // Helpers on point slices.
    macro_rules! pt {
        ($v:expr, $i:expr) => {
            $v[($i) * dim..($i + 1) * dim]
        };
    }
    while b < m {
        let i0 = b;
        while b < m && k[b] == k[b + 1] {
            b += 1;
        }
        let mul = b - i0 + 1;
        mh += mul + t;
        let ub = k[b];
        let oldr = r;
        r = p as isize - mul as isize;
        let lbz = if oldr > 0 { ((oldr + 2) / 2) as usize } else { 1 };
        let rbz = if r > 0 { ph - ((r + 1) / 2) as usize } else { ph };
        if r > 0 {
            // Insert knot ub r times to get the Bezier segment.
            insert_to_bezier(k, p, a, mul, r as usize, ua, ub, dim, &mut alfs, &mut bpts, &mut next_bpts);
        }
        elevate_bezier(&bezalfs, p, t, lbz, dim, &bpts, &mut ebpts);
        if oldr > 1 {
            remove_knot_ua(oldr, ph, lbz, kind, cind, ua, ub, dim, &uh, &mut qw, &mut ebpts);
        }
        if a != p {
            // Load the knot ua.
            for _ in 0..(ph as isize - oldr) as usize {
                uh[kind] = ua;
                kind += 1;
            }
        }
        for j in lbz..=rbz {
            let src = pt!(ebpts, j).to_vec();
            pt!(qw, cind).copy_from_slice(&src);
            cind += 1;
        }
        if b < m {
            // Set up for the next pass.
            for j in 0..r.max(0) as usize {
                let src = pt!(next_bpts, j).to_vec();
                pt!(bpts, j).copy_from_slice(&src);
            }
            for j in r.max(0) as usize..=p {
                pt!(bpts, j).copy_from_slice(&pts[(b - p + j) * dim..(b - p + j + 1) * dim]);
            }
            a = b;
            b += 1;
            ua = ub;
        } else {
            for i in 0..=ph {
                uh[kind + i] = ub;
            }
        }
    }
    let nh = mh - ph - 1; // index of the last control point
    uh.truncate(mh + 1);
    qw.truncate((nh + 1) * dim);
    (uh, qw)
}

/// A5.10: elevates a surface net `z[j·n_u + i]` by `tu` in u and `tv` in v.
pub(crate) fn elevate_surface(
    pu: usize,
    ku: &[f64],
    pv: usize,
    kv: &[f64],
    z: &[f64],
    tu: usize,
    tv: usize,
) -> (Vec<f64>, Vec<f64>, Vec<f64>) {
    let nu = ku.len() - pu - 1;
    let nv = kv.len() - pv - 1;
    // u direction: points are columns i, each of dimension nv (transpose so a column is contiguous).
    let (ku2, zu) = if tu > 0 {
        let zt = super::lsq::transpose(z, nv, nu); // [i·nv + j]
        let (k2, e) = elevate_curve(pu, ku, &zt, nv, tu);
        let nu2 = k2.len() - pu - tu - 1;
        (k2, super::lsq::transpose(&e, nu2, nv)) // back to [j·nu2 + i]
    } else {
        (ku.to_vec(), z.to_vec())
    };
    let nu2 = ku2.len() - (pu + tu) - 1;
    // v direction: points are rows j, each of dimension nu2, already contiguous.
    let (kv2, zv) = if tv > 0 { elevate_curve(pv, kv, &zu, nu2, tv) } else { (kv.to_vec(), zu) };
    (ku2, kv2, zv)
}

/// Boehm's knot insertion (A5.1 with one insertion): the curve is unchanged, `x` is added to the knots.
/// Points of dimension `dim`, stored `pts[i·dim + c]`.
pub(crate) fn insert_knot_curve(p: usize, k: &[f64], pts: &[f64], dim: usize, x: f64) -> (Vec<f64>, Vec<f64>) {
    let n = k.len() - p - 1;
    let s = super::knots::find_span(p, k, x);
    let mut out = vec![0.0; (n + 1) * dim];
    for i in 0..=n {
        let dst = &mut out[i * dim..(i + 1) * dim];
        if i + p <= s {
            dst.copy_from_slice(&pts[i * dim..(i + 1) * dim]);
        } else if i > s {
            dst.copy_from_slice(&pts[(i - 1) * dim..i * dim]);
        } else {
            let a = (x - k[i]) / (k[i + p] - k[i]);
            for c in 0..dim {
                dst[c] = a * pts[i * dim + c] + (1.0 - a) * pts[(i - 1) * dim + c];
            }
        }
    }
    let mut k2 = k.to_vec();
    k2.insert(s + 1, x);
    (k2, out)
}

/// Inserts `x` into the u knots of the net `z[j·n_u + i]` (every row curve).
pub(crate) fn insert_knot_surface_u(
    p: usize,
    ku: &[f64],
    z: &[f64],
    nu: usize,
    nv: usize,
    x: f64,
) -> (Vec<f64>, Vec<f64>) {
    let zt = super::lsq::transpose(z, nv, nu);
    let (k2, e) = insert_knot_curve(p, ku, &zt, nv, x);
    (k2, super::lsq::transpose(&e, nu + 1, nv))
}

/// Inserts `x` into the v knots of the net `z[j·n_u + i]` (every column curve).
pub(crate) fn insert_knot_surface_v(q: usize, kv: &[f64], z: &[f64], nu: usize, x: f64) -> (Vec<f64>, Vec<f64>) {
    insert_knot_curve(q, kv, z, nu, x)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nurbs::knots::{NB, basis_funs, find_span};

    fn eval(p: usize, k: &[f64], c: &[f64], u: f64) -> f64 {
        let s = find_span(p, k, u);
        let mut b = [0.0; NB];
        basis_funs(p, k, s, u, &mut b);
        (0..=p).map(|r| b[r] * c[s - p + r]).sum()
    }

    #[test]
    fn knot_insertion_keeps_the_curve() {
        let k = vec![0.0, 0.0, 0.0, 0.2, 0.5, 0.5, 0.8, 1.0, 1.0, 1.0];
        let c = vec![0.0, 1.0, -1.0, 2.0, 0.5, 3.0, 1.0];
        for x in [0.1, 0.2, 0.5, 0.65, 0.99] {
            let (k2, c2) = insert_knot_curve(2, &k, &c, 1, x);
            assert_eq!((k2.len(), c2.len()), (k.len() + 1, c.len() + 1));
            assert!(k2.windows(2).all(|w| w[0] <= w[1]));
            for s in 0..=100 {
                let u = s as f64 / 100.0;
                assert!((eval(2, &k, &c, u) - eval(2, &k2, &c2, u)).abs() < 1e-12, "x {x} u {u}");
            }
        }
    }

    #[test]
    fn elevation_keeps_the_curve_and_raises_multiplicities() {
        let k = vec![0.0, 0.0, 0.0, 0.2, 0.5, 0.5, 0.8, 1.0, 1.0, 1.0];
        let c = vec![0.0, 1.0, -1.0, 2.0, 0.5, 3.0, 1.0];
        for t in 1..=3 {
            let (k2, c2) = elevate_curve(2, &k, &c, 1, t);
            assert_eq!(k2.len() - (2 + t) - 1, c2.len());
            // Distinct knots 0, .2, .5, .8, 1 with multiplicities 3, 1, 2, 1, 3 become +t.
            assert_eq!(k2.len(), 10 + 5 * t);
            for s in 0..=100 {
                let u = s as f64 / 100.0;
                assert!((eval(2, &k, &c, u) - eval(2 + t, &k2, &c2, u)).abs() < 1e-12, "t {t} u {u}");
            }
        }
        // Degree 1 with every interior knot simple.
        let k = vec![0.0, 0.0, 0.25, 0.5, 0.75, 1.0, 1.0];
        let c = vec![0.0, 1.0, 0.0, 2.0, -1.0];
        let (k2, c2) = elevate_curve(1, &k, &c, 1, 2);
        for s in 0..=100 {
            let u = s as f64 / 100.0;
            assert!((eval(1, &k, &c, u) - eval(3, &k2, &c2, u)).abs() < 1e-12);
        }
    }
}
