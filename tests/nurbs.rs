//! Tests of the NURBS terrain model (issue 3): basis and derivative properties, reproduction,
//! interpolation, the knot-removal bound, point inversion, the paper's example and bad input.

use proptest::prelude::*;
use terraplan::nurbs::{
    self, Derivatives, FitOptions, InversionSettings, KnotVector, NurbsSurface, error_grid, fit_grid, project,
};
use terraplan::terrain::{GridCloud, Rect, Surface};

/// A grid sampling `f` on `[x0, x1] × [y0, y1]` with `nx × ny` nodes.
fn sample(nx: usize, ny: usize, r: [f64; 4], mut f: impl FnMut(f64, f64) -> f64) -> GridCloud {
    let dx = (r[1] - r[0]) / (nx - 1) as f64;
    let dy = (r[3] - r[2]) / (ny - 1) as f64;
    let mut z = Vec::with_capacity(nx * ny);
    for j in 0..ny {
        for i in 0..nx {
            z.push(f(r[0] + i as f64 * dx, r[2] + j as f64 * dy));
        }
    }
    let mut g = GridCloud::new(nx, ny, r[0], r[2], dx, dy, z).unwrap();
    g.source = "test".into();
    g
}

/// Random clamped knot vector of degree p with n interior knots (some repeated up to p).
fn knots_strategy() -> impl Strategy<Value = KnotVector> {
    (1usize..=5, prop::collection::vec((0.01f64..0.99, 1usize..=3), 0..6)).prop_map(|(p, raw)| {
        let mut interior: Vec<f64> = Vec::new();
        let mut vals: Vec<(f64, usize)> = raw;
        vals.sort_by(|a, b| a.0.partial_cmp(&b.0).unwrap());
        vals.dedup_by(|a, b| (a.0 - b.0).abs() < 0.02);
        for (v, m) in vals {
            for _ in 0..m.min(p) {
                interior.push(v);
            }
        }
        KnotVector::clamped(p, &interior, 0.0, 1.0).unwrap()
    })
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 64, ..ProptestConfig::default() })]

    /// Σ N_i = 1 everywhere, every N_i ≥ 0, and the derivatives of A2.3 match central differences.
    #[test]
    fn basis_partition_of_unity_and_derivatives(k in knots_strategy(), u in 0.0f64..1.0) {
        let p = k.degree();
        let s = k.find_span(u);
        let n = k.basis(s, u);
        prop_assert!((n.iter().sum::<f64>() - 1.0).abs() < 1e-12);
        prop_assert!(n.iter().all(|&v| v >= -1e-15));
        // Stay inside one span for the difference quotient.
        let kn = k.knots();
        let h = 1e-6;
        prop_assume!(u - h > kn[s] && u + h < kn[s + 1]);
        let d = k.ders_basis(s, u, 2);
        let (np, nm) = (k.basis(s, u + h), k.basis(s, u - h));
        for r in 0..=p {
            let fd1 = (np[r] - nm[r]) / (2.0 * h);
            let fd2 = (np[r] - 2.0 * n[r] + nm[r]) / (h * h);
            prop_assert!((d[0][r] - n[r]).abs() < 1e-14);
            prop_assert!((d[1][r] - fd1).abs() < 1e-6 * (1.0 + fd1.abs()), "N' {} vs {}", d[1][r], fd1);
            prop_assert!((d[2][r] - fd2).abs() < 2e-3 * (1.0 + fd2.abs()), "N'' {} vs {}", d[2][r], fd2);
        }
    }

    /// Rational surface derivatives (A3.6 + A4.4) against central differences of the point.
    #[test]
    fn rational_surface_derivatives_match_central_differences(
        ku in knots_strategy(), kv in knots_strategy(), seed in 0u64..1000, u in 0.05f64..0.95, v in 0.05f64..0.95,
    ) {
        let (nu, nv) = (ku.n_ctrl(), kv.n_ctrl());
        let mut x = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        let mut rnd = || { x = x.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407); (x >> 11) as f64 / (1u64 << 53) as f64 };
        let ctrl: Vec<[f64; 3]> = (0..nu * nv).map(|_| [rnd(), rnd(), rnd() * 2.0 - 1.0]).collect();
        let w: Vec<f64> = (0..nu * nv).map(|_| 0.5 + rnd()).collect();
        let s = NurbsSurface::new(ku.degree(), kv.degree(), ku.knots().to_vec(), kv.knots().to_vec(), ctrl, w,
            Rect::new(0.0, 0.0, 1.0, 1.0).unwrap()).unwrap();
        let h = 1e-5;
        let (su, sv) = (ku.find_span(u), kv.find_span(v));
        prop_assume!(u - h > ku.knots()[su] && u + h < ku.knots()[su + 1]);
        prop_assume!(v - h > kv.knots()[sv] && v + h < kv.knots()[sv + 1]);
        let d = s.derivatives(u, v);
        let p = |u, v| s.point(u, v);
        for t in 0..3 {
            let fu = (p(u + h, v)[t] - p(u - h, v)[t]) / (2.0 * h);
            let fv = (p(u, v + h)[t] - p(u, v - h)[t]) / (2.0 * h);
            let fuu = (p(u + h, v)[t] - 2.0 * p(u, v)[t] + p(u - h, v)[t]) / (h * h);
            let fvv = (p(u, v + h)[t] - 2.0 * p(u, v)[t] + p(u, v - h)[t]) / (h * h);
            let fuv = (p(u + h, v + h)[t] - p(u + h, v - h)[t] - p(u - h, v + h)[t] + p(u - h, v - h)[t]) / (4.0 * h * h);
            let close = |a: f64, b: f64, tol: f64| (a - b).abs() <= tol * (1.0 + b.abs());
            prop_assert!(close(d.su[t], fu, 1e-5), "S_u {} vs {}", d.su[t], fu);
            prop_assert!(close(d.sv[t], fv, 1e-5), "S_v {} vs {}", d.sv[t], fv);
            prop_assert!(close(d.suu[t], fuu, 2e-2), "S_uu {} vs {}", d.suu[t], fuu);
            prop_assert!(close(d.svv[t], fvv, 2e-2), "S_vv {} vs {}", d.svv[t], fvv);
            prop_assert!(close(d.suv[t], fuv, 2e-2), "S_uv {} vs {}", d.suv[t], fuv);
        }
    }
}

/// A polynomial of degree (3, 3) in (x, y) comes out of the whole of Algorithm 3 reproduced to 1e-9,
/// heights and gradients, at points between the nodes.
#[test]
fn cubic_polynomial_is_reproduced_to_1e_9() {
    let f = |x: f64, y: f64| 1.0 + 0.5 * x - 0.3 * y + 0.2 * x * x * y - 0.05 * x.powi(3) + 0.07 * y.powi(3) * x;
    let fx = |x: f64, y: f64| 0.5 + 0.4 * x * y - 0.15 * x * x + 0.07 * y.powi(3);
    let fy = |x: f64, y: f64| -0.3 + 0.2 * x * x + 0.21 * y * y * x;
    let g = sample(25, 19, [-2.0, 3.0, -1.0, 2.0], f);
    // Degree-1 removal needs a tolerance the piecewise-linear start can spend; the cubic refit is exact.
    let opts = FitOptions { tolerance_m: 0.05, ..FitOptions::default() };
    let (s, rep) = fit_grid(&g, &opts).unwrap();
    assert_eq!((s.degree_u(), s.degree_v()), (3, 3));
    for a in 0..37 {
        for b in 0..29 {
            let (x, y) = (-2.0 + 5.0 * a as f64 / 36.0, -1.0 + 3.0 * b as f64 / 28.0);
            assert!((s.height(x, y) - f(x, y)).abs() < 1e-9, "height at ({x}, {y})");
            let [gx, gy] = s.gradient(x, y);
            assert!((gx - fx(x, y)).abs() < 1e-9 && (gy - fy(x, y)).abs() < 1e-9, "gradient at ({x}, {y})");
        }
    }
    // A cubic needs no interior knot: the removal finds the Bézier patch.
    assert_eq!(rep.control_grid, [4, 4], "{}", rep.to_text());
}

/// With a tolerance below any removable bound, Algorithm 3's degree-1 start interpolates: the result
/// passes through every data point (the refits cannot be determined and the exact elevations are
/// kept). The default method keeps no such net: at most a quarter of the data points, E reported missed.
#[test]
fn interpolation_passes_through_every_point() {
    let mut x = 12345u64;
    let g = sample(9, 7, [0.0, 8.0, 0.0, 6.0], |_, _| {
        x = x.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        (x >> 11) as f64 / (1u64 << 53) as f64
    });
    let opts = FitOptions { tolerance_m: 1e-10, max_error_guarantee: false, ..FitOptions::default() };
    let (s, rep) = fit_grid(&g, &FitOptions { method: nurbs::FitMethod::Paper, ..opts.clone() }).unwrap();
    for j in 0..g.ny {
        for i in 0..g.nx {
            assert!((s.height(g.x(i), g.y(j)) - g.at(i, j)).abs() < 1e-10);
        }
    }
    assert_eq!(rep.unmet_count, 0);
    assert!(rep.control_points > g.len());
    let (_, ad) = fit_grid(&g, &opts).unwrap();
    // 63 points: the cap is the single bicubic patch, 16 control points.
    assert!(ad.control_cap == Some(16) && ad.control_points == 16 && ad.unmet_count > 0, "{}", ad.to_text());
}

/// After knot removal no data point's error exceeds E (nor its error before, where that was larger),
/// at degree 1 from the interpolant and at degree 3 from a least-squares fit.
#[test]
fn knot_removal_respects_the_bound() {
    let f = |x: f64, y: f64| (1.3 * x).sin() * (0.7 * y).cos() + 0.1 * x * y;
    let g = sample(33, 29, [0.0, 4.0, 0.0, 3.0], f);
    // Degree 1: the interpolant, every node a control point.
    let ku = KnotVector::clamped(1, &(1..32).map(|k| k as f64 / 32.0).collect::<Vec<_>>(), 0.0, 1.0).unwrap();
    let kv = KnotVector::clamped(1, &(1..28).map(|k| k as f64 / 28.0).collect::<Vec<_>>(), 0.0, 1.0).unwrap();
    let s1 =
        NurbsSurface::from_heights(1, 1, ku.knots().to_vec(), kv.knots().to_vec(), g.z.clone(), g.extent()).unwrap();
    for tol in [0.01, 0.05, 0.2] {
        let (r, st) = nurbs::removal::remove_knots(&s1, &g, tol).unwrap();
        let e = error_grid(&r, &g);
        let max = e.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        assert!(max <= tol * (1.0 + 1e-12), "degree 1, E = {tol}: max error {max}");
        assert!(st.removed[0] > 0 && st.removed[1] > 0, "{st:?}");
        assert!(r.n_u() < 33 && r.n_v() < 29);
    }
    // Degree 3: a fitted surface whose errors are not zero to begin with (without the removal that
    // spends the bound, which would leave Tiller's removal at E = 0.05 little to remove).
    let opts = FitOptions {
        tolerance_m: 0.02,
        max_error_guarantee: false,
        verified_removal_max_refits: 0,
        ..FitOptions::default()
    };
    let (s3, _) = fit_grid(&g, &opts).unwrap();
    let before: Vec<f64> = error_grid(&s3, &g).iter().map(|v| v.abs()).collect();
    let tol = 0.05;
    let (r, st) = nurbs::removal::remove_knots(&s3, &g, tol).unwrap();
    assert!(st.removed[0] + st.removed[1] > 0);
    for (a, b) in error_grid(&r, &g).iter().zip(&before) {
        assert!(a.abs() <= tol.max(*b) * (1.0 + 1e-12), "error {a} (before {b})");
    }
}

/// A quarter cylinder of radius 1 (rational, degree 2 × 1): the closest point of any point is its
/// radial projection; exact derivatives and the paper's finite differences both find it.
#[test]
fn point_inversion_recovers_closest_points_on_a_rational_cylinder() {
    let w = std::f64::consts::FRAC_1_SQRT_2;
    let ku = vec![0.0, 0.0, 0.0, 1.0, 1.0, 1.0];
    let kv = vec![0.0, 0.0, 1.0, 1.0];
    // u: the quarter circle from (1, ·, 0) to (0, ·, 1) in the x-z plane; v: y from 0 to 2.
    let arc = [[1.0, 0.0], [1.0, 1.0], [0.0, 1.0]];
    let mut ctrl = Vec::new();
    let mut wts = Vec::new();
    for y in [0.0, 2.0] {
        for (i, a) in arc.iter().enumerate() {
            ctrl.push([a[0], y, a[1]]);
            wts.push(if i == 1 { w } else { 1.0 });
        }
    }
    let s = NurbsSurface::new(2, 1, ku, kv, ctrl, wts, Rect::new(0.0, 0.0, 1.0, 2.0).unwrap()).unwrap();
    assert!(s.is_rational() && !s.is_graph());
    for (k, deriv) in [Derivatives::Exact, Derivatives::FiniteDifference].into_iter().enumerate() {
        let set = InversionSettings { derivatives: deriv, ..InversionSettings::default() };
        for (theta, rho, y) in [(0.3, 1.5, 0.4), (1.1, 0.6, 1.7), (0.8, 2.5, 1.0), (0.05, 1.2, 0.1)] {
            let p = [rho * f64::cos(theta), y, rho * f64::sin(theta)];
            let pr = project(&s, p, 0.5, 0.5, &set);
            let tol = if k == 0 { 1e-9 } else { 1e-5 };
            assert!(pr.converged, "{deriv:?} {pr:?}");
            assert!(
                (pr.distance - (rho - 1.0).abs()).abs() < tol,
                "{deriv:?}: {} vs {}",
                pr.distance,
                (rho - 1.0).abs()
            );
            let q = s.point(pr.u, pr.v);
            assert!((q[0] - theta.cos()).abs() < 1e-4 && (q[1] - y).abs() < 1e-4 && (q[2] - theta.sin()).abs() < 1e-4);
        }
    }
}

/// On a paraboloid graph the projection satisfies the closest-point conditions and beats a dense
/// brute-force search.
#[test]
fn point_inversion_on_a_paraboloid_graph() {
    let g = sample(21, 21, [-1.0, 1.0, -1.0, 1.0], |x, y| x * x + 0.5 * y * y);
    let (s, _) = fit_grid(&g, &FitOptions { tolerance_m: 0.05, ..FitOptions::default() }).unwrap();
    assert!(s.is_graph());
    // The fit reproduces the quadratic exactly.
    assert!((s.height(0.123, -0.456) - (0.123f64.powi(2) + 0.5 * 0.456f64.powi(2))).abs() < 1e-9);
    for p in [[0.3, -0.2, 1.0], [-0.7, 0.5, -0.4], [0.1, 0.9, 2.0], [0.1, 0.3, 0.6]] {
        let (u0, v0) = s.params_at(p[0], p[1]);
        let pr = project(&s, p, u0, v0, &InversionSettings::default());
        let mut best = f64::INFINITY;
        for a in 0..=400 {
            for b in 0..=400 {
                let (x, y) = (-1.0 + a as f64 / 200.0, -1.0 + b as f64 / 200.0);
                let z = x * x + 0.5 * y * y;
                best = best.min(((x - p[0]).powi(2) + (y - p[1]).powi(2) + (z - p[2]).powi(2)).sqrt());
            }
        }
        assert!(
            pr.converged && pr.distance <= best + 1e-9 && pr.distance > best - 2e-3,
            "{pr:?} vs brute force {best}"
        );
        let d = s.derivatives(pr.u, pr.v);
        let r = [d.s[0] - p[0], d.s[1] - p[1], d.s[2] - p[2]];
        let dot = |a: [f64; 3], b: [f64; 3]| a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
        if pr.u > 0.0 && pr.u < 1.0 && pr.v > 0.0 && pr.v < 1.0 {
            assert!(dot(r, d.su).abs() < 1e-6 && dot(r, d.sv).abs() < 1e-6, "{pr:?}");
        }
    }
}

/// The paper's example (§2.1, Fig. 2): f = y·sin x − x·cos y on 41 × 41 points, Γ = 0.1. The paper
/// gives neither the domain nor (consistently) the degrees: here x, y ∈ [−π, π] and degrees 3 × 3.
/// The paper reports 23 × 21 control points (knot vectors 43 × 43 → 26 × 23).
#[test]
fn paper_example_y_sin_x_minus_x_cos_y() {
    use std::f64::consts::PI;
    let g = sample(41, 41, [-PI, PI, -PI, PI], |x, y| y * x.sin() - x * y.cos());
    let opts = FitOptions { tolerance_m: 0.1, ..FitOptions::default() };
    let (s, rep) = fit_grid(&g, &opts).unwrap();
    eprintln!("{}", rep.to_text());
    eprintln!("paper: 23 × 21 control points, knot vectors 26 × 23 (from 43 × 43)");
    assert_eq!(rep.initial_knot_vector_sizes, [43, 43]);
    // The bound holds at every point, vertically and so in 3D.
    assert!(rep.max_error <= 0.1 && rep.unmet_count == 0, "max error {}", rep.max_error);
    assert!(rep.max_inversion_distance.unwrap() <= rep.max_error + 1e-9);
    assert_eq!(rep.inversion_not_converged, 0);
    // Far fewer control points than data points.
    assert!(rep.control_points * 3 <= 41 * 41, "{:?}", rep.control_grid);
    assert!(s.n_u() < 41 && s.n_v() < 41);
    // The error histogram covers every point; the report serialises.
    assert_eq!(rep.error_histogram.iter().map(|b| b.count).sum::<usize>(), 41 * 41);
    let json = serde_json::to_string(&rep).unwrap();
    assert!(json.contains("\"mse_inversion\"") && json.contains("\"stages\""));
    // The paper's Algorithm 3 literally (no error refresh, no extra passes, no knot placement, no
    // guarantee).
    let literal = FitOptions {
        refresh_errors: false,
        extra_final_passes: 0,
        knot_placement_sweeps: 0,
        max_error_guarantee: false,
        ..opts.clone()
    };
    let (_, plain) = fit_grid(&g, &literal).unwrap();
    eprintln!("paper-literal Algorithm 3:\n{}", plain.to_text());
    assert!(plain.control_points < 41 * 41 && plain.max_inversion_distance.unwrap() <= plain.max_error + 1e-9);
    // The paper's literal degrees (2 × 1, from the knot and control counts).
    let (_, lit) = fit_grid(&g, &FitOptions { degree_u: 2, degree_v: 1, ..opts }).unwrap();
    eprintln!("degrees 2 × 1:\n{}", lit.to_text());
    assert!(lit.max_error <= 0.1);
}

/// The surface is a terrain: height and exact gradient agree with central differences, normals are
/// unit, and JSON round-trips (and a broken file is refused).
#[test]
fn surface_trait_gradient_and_json_round_trip() {
    let g = sample(30, 20, [100.0, 400.0, -50.0, 150.0], |x, y| 20.0 * (x / 60.0).sin() + 0.001 * y * y);
    let (s, _) = fit_grid(&g, &FitOptions { tolerance_m: 0.05, ..FitOptions::default() }).unwrap();
    for (x, y) in [(150.0, 0.0), (333.3, 77.7), (101.0, 149.0)] {
        let h = 1e-4;
        let [gx, gy] = s.gradient(x, y);
        let fx = (s.height(x + h, y) - s.height(x - h, y)) / (2.0 * h);
        let fy = (s.height(x, y + h) - s.height(x, y - h)) / (2.0 * h);
        assert!((gx - fx).abs() < 1e-5 && (gy - fy).abs() < 1e-5);
        let n = s.normal(x, y);
        assert!(((n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt() - 1.0).abs() < 1e-12 && n[2] > 0.0);
    }
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("surface.json");
    s.save_json(&path).unwrap();
    let back = NurbsSurface::load_json(&path).unwrap();
    assert_eq!(back.control_z(), s.control_z());
    assert_eq!(back.height(222.0, 33.0), s.height(222.0, 33.0));
    assert_eq!(s.extent(), g.extent());
    let text =
        std::fs::read_to_string(&path).unwrap().replacen("\"knots_u\": [\n    0.0", "\"knots_u\": [\n    2.0", 1);
    std::fs::write(&path, text).unwrap();
    let err = NurbsSurface::load_json(&path).unwrap_err().to_string();
    assert!(err.contains("knot"), "{err}");
}

/// Bad input gets a clear error naming what is wrong.
#[test]
fn bad_input_is_refused_clearly() {
    let good = sample(8, 8, [0.0, 7.0, 0.0, 7.0], |x, y| x + y);
    let msg = |g: &GridCloud, o: &FitOptions| fit_grid(g, o).unwrap_err().to_string();
    // NaN or void heights.
    let mut g = good.clone();
    g.z[10] = f64::NAN;
    assert!(msg(&g, &FitOptions::default()).contains("NaN"));
    // Fewer points than degree + 1.
    let small = sample(3, 8, [0.0, 2.0, 0.0, 7.0], |x, y| x + y);
    assert!(msg(&small, &FitOptions::default()).contains("degree + 1"));
    // A non-monotone grid (negative spacing).
    let mut g = good.clone();
    g.dx = -1.0;
    assert!(msg(&g, &FitOptions::default()).contains("monotone"));
    // E ≤ 0 (and NaN), degree 0, named by field.
    for t in [0.0, -1.0, f64::NAN] {
        let m = msg(&good, &FitOptions { tolerance_m: t, ..FitOptions::default() });
        assert!(m.contains("fit.tolerance_m") && m.contains("must be > 0"), "{m}");
    }
    assert!(msg(&good, &FitOptions { degree_v: 0, ..FitOptions::default() }).contains("fit.degree_v"));
    // Unknown option fields are refused; missing ones default.
    assert!(serde_json::from_str::<FitOptions>(r#"{"tolerance": 1.0}"#).is_err());
    let o: FitOptions = serde_json::from_str(r#"{"tolerance_m": 0.25, "derivatives": "finite_difference"}"#).unwrap();
    assert_eq!((o.tolerance_m, o.degree_u, o.derivatives), (0.25, 3, Derivatives::FiniteDifference));
}

/// The finite-difference inversion reproduces the exact one on a fitted terrain.
#[test]
fn finite_difference_inversion_agrees_with_exact() {
    let g = sample(21, 21, [0.0, 200.0, 0.0, 200.0], |x, y| 5.0 * (x / 40.0).sin() * (y / 55.0).cos());
    let (s, _) =
        fit_grid(&g, &FitOptions { tolerance_m: 0.05, report_inversion: false, ..FitOptions::default() }).unwrap();
    let ex = nurbs::invert_grid(&s, &g, &InversionSettings::default());
    let fd = nurbs::invert_grid(
        &s,
        &g,
        &InversionSettings { derivatives: Derivatives::FiniteDifference, ..Default::default() },
    );
    for (a, b) in ex.iter().zip(&fd) {
        assert!(a.converged && b.converged);
        // The finite differences move the stationary point slightly (h = 1e-5 in parameter units).
        assert!((a.distance - b.distance).abs() < 1e-5, "{a:?} {b:?}");
    }
}

/// Least squares leaves noise residuals above a tight E; the guarantee brings every one within it.
#[test]
fn guarantee_brings_every_point_within_tolerance() {
    let mut x = 99u64;
    let mut noise = move || {
        // Sum of four uniforms: roughly Gaussian, σ ≈ 0.1.
        (0..4)
            .map(|_| {
                x = x.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
                (x >> 11) as f64 / (1u64 << 53) as f64 - 0.5
            })
            .sum::<f64>()
            * 0.17
    };
    let g = sample(40, 40, [0.0, 390.0, 0.0, 390.0], |x, y| 10.0 + 0.02 * x + 3.0 * (y / 80.0).sin() + noise());
    // The first of these tolerances that the fit alone misses somewhere (fixed data, so always the same).
    let base = [0.35, 0.3, 0.25, 0.2]
        .into_iter()
        .map(|t| FitOptions { tolerance_m: t, ..FitOptions::default() })
        .find(|o| {
            fit_grid(&g, &FitOptions { max_error_guarantee: false, ..o.clone() }).unwrap().1.max_error > o.tolerance_m
        })
        .expect("the least-squares fit leaves a violator at some tolerance");
    let tol = base.tolerance_m;
    let (_, plain) = fit_grid(&g, &FitOptions { max_error_guarantee: false, ..base.clone() }).unwrap();
    let (s, rep) = fit_grid(&g, &base).unwrap();
    let gr = rep.guarantee.as_ref().unwrap();
    assert!(gr.violators_before > 0 && gr.qp_solves > 0, "{gr:?}");
    assert!(rep.max_error <= tol && rep.unmet_count == 0, "{}", rep.to_text());
    assert!(error_grid(&s, &g).iter().all(|v| v.abs() <= tol));
    // The constrained refit is still a fit: its RMSE stays near the least-squares one.
    assert!(rep.rmse_vertical < 1.2 * plain.rmse_vertical, "{} vs {}", rep.rmse_vertical, plain.rmse_vertical);
}

/// Knot placement (beyond the paper) moves knots to lower the least-squares residual, never adds
/// any, and the bound still holds: on a small noisy desert it ends with no more control points
/// than without it, a residual that fell, every point within E, and a lower error against the
/// noise-free surface.
#[test]
fn knot_placement_lowers_the_residual_and_keeps_the_bound() {
    use terraplan::terrain::{SyntheticKind, SyntheticSpec};
    let spec = SyntheticSpec {
        kind: SyntheticKind::Desert,
        width_m: 2555.0,
        height_m: 2555.0,
        nx: 256,
        ny: 256,
        noise_sigma_m: 0.1,
        seed: 3,
    };
    let g = spec.generate().unwrap();
    let opts = FitOptions { tolerance_m: 1.0, ..FitOptions::default() };
    let (s, placed) = fit_grid(&g, &opts).unwrap();
    let (_, fixed) = fit_grid(&g, &FitOptions { knot_placement_sweeps: 0, ..opts.clone() }).unwrap();
    eprintln!("placed:\n{}\nfixed:\n{}", placed.to_text(), fixed.to_text());
    let st = placed.placement.as_ref().expect("placement ran");
    assert!(fixed.placement.is_none());
    assert!(st.moves[0] + st.moves[1] > 0 && st.rss_after < st.rss_before, "{st:?}");
    assert!(placed.stages.iter().any(|s| s.name == "place knots"));
    assert!(placed.control_points <= fixed.control_points, "{} > {}", placed.control_points, fixed.control_points);
    assert!(placed.max_error <= 1.0 && placed.unmet_count == 0, "{}", placed.to_text());
    assert!(error_grid(&s, &g).iter().all(|v| v.abs() <= 1.0));
    assert!(
        placed.rmse_truth.unwrap() < fixed.rmse_truth.unwrap(),
        "{:?} vs {:?}",
        placed.rmse_truth,
        fixed.rmse_truth
    );
}
