//! Issue 17: the default fit never keeps a net larger than the data need; `method = "paper"` is
//! Algorithm 3 as before.

use terraplan::nurbs::{FitMethod, FitOptions, error_grid, fit_grid};
use terraplan::terrain::{GridCloud, SyntheticKind, SyntheticSpec};

/// The quick bench's scenes (2555 m square, σ = 0.1 m, seed 7) at `n × n` points.
fn scene(kind: SyntheticKind, n: usize) -> GridCloud {
    SyntheticSpec { kind, width_m: 2555.0, height_m: 2555.0, nx: n, ny: n, noise_sigma_m: 0.1, seed: 7 }
        .generate()
        .unwrap()
}

/// On a small coastal grid (64², 40 m spacing) with its sea cliff the refits on elevated knots are not
/// determinable (Schoenberg–Whitney fails) and Algorithm 3 ends with more than a quarter of the data
/// points as control points. The default method
/// falls back to a determinable net: at most a quarter of the data points as control points, and
/// every data point within E, checked by evaluating the surface at every node.
#[test]
fn fallback_keeps_the_net_determinable_and_small_on_a_cliff() {
    let g = scene(SyntheticKind::Coastal, 64);
    let tol = 2.0;
    let paper = FitOptions { tolerance_m: tol, method: FitMethod::Paper, ..FitOptions::default() };
    let (_, rp) = fit_grid(&g, &paper).unwrap();
    let failed = rp.stages.iter().any(|s| s.note.as_deref().is_some_and(|n| n.contains("not determinable")));
    assert!(failed && 4 * rp.control_points > g.len(), "the case is not reproduced:\n{}", rp.to_text());

    let (s, r) = fit_grid(&g, &FitOptions { tolerance_m: tol, ..FitOptions::default() }).unwrap();
    assert!(
        4 * r.control_points <= g.len(),
        "{} control points for {} data\n{}",
        r.control_points,
        g.len(),
        r.to_text()
    );
    assert_eq!(r.control_cap, Some(g.len() / 4));
    assert_eq!(r.unmet_count, 0, "{}", r.to_text());
    let worst = error_grid(&s, &g).iter().fold(0.0f64, |m, e| m.max(e.abs()));
    assert!(worst <= tol, "max error {worst} > E = {tol}\n{}", r.to_text());
    assert!(r.notes.iter().any(|n| n.contains("grown by insertion")), "{:?}", r.notes);
}

/// At E = 1 m on the same grid Algorithm 3 keeps the elevated surface, with more control points than
/// data points; the default stays within a quarter of the data points, and where E cannot be met
/// within that, the report says so and counts exactly the points above E.
#[test]
fn the_elevated_surface_is_never_kept_and_a_missed_e_is_reported() {
    let g = scene(SyntheticKind::Coastal, 64);
    let paper = FitOptions { tolerance_m: 1.0, method: FitMethod::Paper, ..FitOptions::default() };
    let (_, rp) = fit_grid(&g, &paper).unwrap();
    let kept = rp.stages.iter().any(|s| s.note.as_deref().is_some_and(|n| n.contains("elevated surface kept")));
    assert!(kept && rp.control_points > g.len(), "the case is not reproduced:\n{}", rp.to_text());
    let (s, r) = fit_grid(&g, &FitOptions { tolerance_m: 1.0, ..FitOptions::default() }).unwrap();
    assert!(4 * r.control_points <= g.len(), "{}", r.to_text());
    let above = error_grid(&s, &g).iter().filter(|e| e.abs() > 1.0).count();
    assert_eq!(above, r.unmet_count);
    assert!(above == 0 || r.notes.iter().any(|n| n.contains("not met")), "{:?}", r.notes);
}

/// A cap too small for E is reported, not exceeded.
#[test]
fn a_cap_too_small_for_e_is_reported_not_exceeded() {
    let g = scene(SyntheticKind::Coastal, 48);
    let opts = FitOptions { tolerance_m: 0.2, max_control_share: 0.05, ..FitOptions::default() };
    let (s, r) = fit_grid(&g, &opts).unwrap();
    assert!(r.control_points <= g.len() / 20, "{}", r.to_text());
    let above = error_grid(&s, &g).iter().filter(|e| e.abs() > 0.2).count();
    assert_eq!(above, r.unmet_count);
    assert!(above > 0 && r.notes.iter().any(|n| n.contains("not met")), "{:?}\n{}", r.notes, r.to_text());
}

/// `method = "paper"` gives the control-point counts the fit gave before issue 17 (commit 7e386a7,
/// `terraplan bench fit --quick`): desert 64² 1295 (1365 as printed in the paper), coastal 48² 5734.
#[test]
fn paper_method_is_unchanged() {
    let paper = FitOptions { tolerance_m: 1.0, method: FitMethod::Paper, ..FitOptions::default() };
    let literal = FitOptions {
        max_error_guarantee: false,
        refresh_errors: false,
        extra_final_passes: 0,
        knot_placement_sweeps: 0,
        ..paper.clone()
    };
    let desert = scene(SyntheticKind::Desert, 64);
    assert_eq!(fit_grid(&desert, &paper).unwrap().1.control_points, 1295);
    assert_eq!(fit_grid(&desert, &literal).unwrap().1.control_points, 1365);
    assert_eq!(fit_grid(&scene(SyntheticKind::Coastal, 48), &paper).unwrap().1.control_points, 5734);
}

/// `method` and `max_control_share` are read from a config's `[fit]` table and checked.
#[test]
fn method_and_cap_are_options() {
    let o: FitOptions = toml::from_str("method = \"paper\"\nmax_control_share = 0.1").unwrap();
    assert_eq!(o.method, FitMethod::Paper);
    assert!(toml::from_str::<FitOptions>("method = \"simplest\"").is_err());
    let bad = FitOptions { max_control_share: 0.0, ..FitOptions::default() };
    assert!(bad.validate().unwrap_err().to_string().contains("max_control_share"));
}

/// Every data point's vertical error recomputed from the raw heights through the `Surface` trait
/// (the height at the node's x, y), not from the fit's own error estimate: `(max error, points above
/// E)`. Filled nodes (voids the reader filled) are not data and are left out.
fn raw_check(s: &terraplan::nurbs::NurbsSurface, g: &GridCloud, tol: f64) -> (f64, usize) {
    use terraplan::terrain::Surface;
    let mut worst = 0.0f64;
    let mut above = 0;
    for j in 0..g.ny {
        for i in 0..g.nx {
            if !g.is_known(j * g.nx + i) {
                continue;
            }
            let e = (s.height(g.x(i), g.y(j)) - g.z[j * g.nx + i]).abs();
            worst = worst.max(e);
            above += usize::from(e > tol);
        }
    }
    (worst, above)
}

/// Removal that spends the bound (the default) against the same fit without it
/// (`verified_removal_max_refits = 0`): never more control points when both meet E, every point
/// within E against the raw heights (or, where E is not met within the cap, the report counts
/// exactly the points above E and says so), and never past the cap.
fn check_spend(name: &str, g: &GridCloud, tol: f64) {
    let on = FitOptions { tolerance_m: tol, ..FitOptions::default() };
    let off = FitOptions { verified_removal_max_refits: 0, ..on.clone() };
    let (s1, r1) = fit_grid(g, &on).unwrap();
    let (s0, r0) = fit_grid(g, &off).unwrap();
    let ((m1, a1), (m0, a0)) = (raw_check(&s1, g, tol), raw_check(&s0, g, tol));
    eprintln!(
        "{name} E={tol}: {} → {} control points, max {m0:.3} → {m1:.3} m, above E {a0} → {a1}, RMSE {:.4} → {:.4} m, \
         fit {:.3} → {:.3} s",
        r0.control_points, r1.control_points, r0.rmse_vertical, r1.rmse_vertical, r0.timings.fit, r1.timings.fit
    );
    assert_eq!(a1, r1.unmet_count, "{name} E={tol}\n{}", r1.to_text());
    assert!(4 * r1.control_points <= g.known_count().max(64), "{name} E={tol}\n{}", r1.to_text());
    if a1 > 0 {
        assert!(r1.notes.iter().any(|n| n.contains("not met")), "{name} E={tol}: {:?}", r1.notes);
        assert!(a1 <= a0, "{name} E={tol}: {a1} points above E against {a0} without it\n{}", r1.to_text());
    } else {
        assert!(m1 <= tol, "{name} E={tol}: max error {m1}\n{}", r1.to_text());
    }
    if a0 == 0 && a1 == 0 {
        assert!(
            r1.control_points <= r0.control_points,
            "{name} E={tol}: {} control points against {} without it\n{}",
            r1.control_points,
            r0.control_points,
            r1.to_text()
        );
    }
    let Some(v) = r1.verified_removal.as_ref() else {
        // Not run only when the single patch met E: the smallest net there is.
        assert!(r1.stages.iter().any(|st| st.name == "single patch"), "{name} E={tol}\n{}", r1.to_text());
        assert_eq!(r1.control_points, 16, "{name} E={tol}");
        return;
    };
    if v.inserted == [0, 0] {
        // Removal never adds control points, nor points above E, except those of a knot placement
        // handed to the guarantee (checked above against the raw heights after it).
        assert!(v.control_after <= v.control_before, "{v:?}");
        assert!(v.violators_after <= v.violators_before + v.placed_for_guarantee, "{v:?}");
        assert!(v.placed_for_guarantee <= terraplan::nurbs::spend::PLACEMENT_GUARANTEE_POINTS, "{v:?}");
    }
}

/// When the single bicubic patch meets E the default fit is that patch, its least-squares heights
/// (nothing smaller exists; the removal that spends the bound ended there on autzen at E = 5 m); when
/// it misses E at some point the fit goes on as before.
#[test]
fn the_single_patch_ends_the_fit_only_when_it_meets_e() {
    let g = scene(SyntheticKind::Desert, 64);
    let single = |tol: f64| {
        let (s, r) = fit_grid(&g, &FitOptions { tolerance_m: tol, ..FitOptions::default() }).unwrap();
        (s, r.stages.iter().any(|st| st.name == "single patch"), r)
    };
    let (s, taken, r) = single(1000.0);
    assert!(taken && r.control_points == 16 && r.verified_removal.is_none(), "{}", r.to_text());
    let (m, above) = raw_check(&s, &g, 1000.0);
    assert_eq!(above, 0);
    // Its own max error just above and just below E.
    let (s_at, taken, r) = single(m * (1.0 + 1e-9));
    assert!(taken && r.control_points == 16, "{}", r.to_text());
    assert_eq!(s_at.control_z(), s.control_z());
    let tol = m * 0.99;
    let (s_below, taken, r) = single(tol);
    assert!(!taken && r.verified_removal.is_some(), "{}", r.to_text());
    let (m_below, above) = raw_check(&s_below, &g, tol);
    assert!(above == r.unmet_count && (above > 0 || m_below <= tol), "{}", r.to_text());
    // Without the removal that spends the bound (the fit as it was), the single patch is not tried.
    let off = FitOptions { tolerance_m: 1000.0, verified_removal_max_refits: 0, ..FitOptions::default() };
    let (_, r) = fit_grid(&g, &off).unwrap();
    assert!(!r.stages.iter().any(|st| st.name == "single patch"));
}

/// On the synthetic scenes (cliff and dunes), at E = 0.5, 1 and 2 m.
#[test]
fn verified_removal_keeps_the_bound_on_synthetic_grids() {
    for (name, kind, n) in [("desert", SyntheticKind::Desert, 64), ("coastal", SyntheticKind::Coastal, 48)] {
        let g = scene(kind, n);
        for tol in [0.5, 1.0, 2.0] {
            check_spend(name, &g, tol);
        }
    }
}

/// On the real scenes of the bench (autzen ground DTM, autzen at 1 m, the Point Loma SRTM window;
/// read in place from the shared data folder, skipped when it is absent), at E = 1 and 5 m.
#[test]
fn verified_removal_keeps_the_bound_on_real_grids() {
    let data = std::path::Path::new("../shared/data");
    if !data.exists() {
        eprintln!("skipped: {} is absent (the shared real-data folder)", data.display());
        return;
    }
    for (name, file, ro) in terraplan::bench::fit::real_scenes() {
        let g = terraplan::terrain::readers::read_terrain(&data.join(file), &ro).unwrap().grid;
        for tol in [1.0, 5.0] {
            check_spend(name, &g, tol);
        }
    }
}

/// The fit, verified removal and exchange included, is deterministic: the same knots and control
/// heights bit for bit on a second run.
#[test]
fn verified_removal_is_deterministic() {
    let g = scene(SyntheticKind::Coastal, 48);
    let opts = FitOptions { tolerance_m: 1.0, ..FitOptions::default() };
    let (a, ra) = fit_grid(&g, &opts).unwrap();
    let (b, _) = fit_grid(&g, &opts).unwrap();
    assert!(ra.verified_removal.is_some());
    assert_eq!(a.knots_u(), b.knots_u());
    assert_eq!(a.knots_v(), b.knots_v());
    assert_eq!(a.control_z(), b.control_z());
}

/// Any refit budget is valid (the refits are bounded by the candidates, the refusals in a row and
/// the work limit): the largest one fits like the default here and keeps the bound.
#[test]
fn a_huge_refit_budget_is_bounded() {
    let g = scene(SyntheticKind::Coastal, 48);
    let base = FitOptions { tolerance_m: 1.0, ..FitOptions::default() };
    let huge = FitOptions { verified_removal_max_refits: usize::MAX, ..base.clone() };
    let (s, r) = fit_grid(&g, &huge).unwrap();
    let (_, above) = raw_check(&s, &g, 1.0);
    assert_eq!(above, r.unmet_count, "{}", r.to_text());
    assert!(4 * r.control_points <= g.len(), "{}", r.to_text());
    let o: FitOptions = toml::from_str("verified_removal_max_refits = 0").unwrap();
    assert_eq!(o.verified_removal_max_refits, 0);
    assert!(toml::from_str::<FitOptions>("verified_removal_max_refits = -1").is_err());
}

/// Death Valley's 3″ SRTM window read at 30 m (bilinear between samples 90 m apart, so creased
/// every third node): Algorithm 3's net leaves 1,361 points above E = 2 m with room to grow. The
/// guarantee's QP over them took its whole 10 s time limit to leave 184, and the net was then
/// grown anyway; the grown net is now tried first, and it meets E with one QP round.
#[test]
fn a_guarantee_hopeless_on_algorithm_3s_net_is_left_for_the_grown_one() {
    use terraplan::terrain::readers::{GeoWindow, ReadOptions, read_terrain};
    let p = std::path::Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../shared/data/srtm/N36W117_sub6.hgt"));
    if !p.exists() {
        eprintln!("skipped: {} is absent (the shared real-data folder)", p.display());
        return;
    }
    let window = GeoWindow { lat_min: 36.21593, lat_max: 36.24453, lon_min: -116.78569, lon_max: -116.74895 };
    let g =
        read_terrain(p, &ReadOptions { cell_m: Some(30.0), window: Some(window), ..Default::default() }).unwrap().grid;
    let tol = 2.0;
    let (s, r) = fit_grid(&g, &FitOptions { tolerance_m: tol, ..FitOptions::default() }).unwrap();
    assert!(r.notes.iter().any(|n| n.contains("guarantee deferred")), "the case is not reproduced:\n{}", r.to_text());
    assert!(r.notes.iter().any(|n| n.contains("the grown one is kept")), "{:?}", r.notes);
    let q = r.guarantee.as_ref().expect("the guarantee ran on the grown net");
    assert!(q.rounds <= 2, "{q:?}");
    assert_eq!(r.unmet_count, 0, "{}", r.to_text());
    let (worst, above) = raw_check(&s, &g, tol);
    assert!(worst <= tol && above == 0, "max error {worst}, {above} above E");
    assert!(4 * r.control_points <= g.len());
}

/// Uniform numbers in [0, 1) from a xorshift64 generator started at `state` (deterministic).
fn xorshift(mut state: u64) -> impl FnMut() -> f64 {
    move || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        (state >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// A grid of `nx × ny` nodes 10 m apart with heights `z(i, j)`.
fn grid_of(nx: usize, ny: usize, z: impl Fn(usize, usize) -> f64) -> GridCloud {
    let zs = (0..ny).flat_map(|j| (0..nx).map(move |i| (i, j))).map(|(i, j)| z(i, j)).collect();
    GridCloud::new(nx, ny, 0.0, 0.0, 10.0, 10.0, zs).unwrap()
}

/// Found by an independent check of the fit (session 21): data a net within the cap can meet E on,
/// where the default fit ended with points above E and called it the best bounded fit. Each is
/// now within E at every node, by evaluating the surface.
/// - One 50 m spike on a flat 100 × 100 grid: E = 2 m was met with 81 control points, but E = 5 m
///   ended at 48.7 m (the growth left the spike to the guarantee, whose QP could not meet it).
/// - Noise of ±5 m at E = 5 m: 5400 control points and 503 points above E, where a constant meets E.
/// - A strip 3 nodes wide at degrees 2 × 2: a knot across the strip made the least squares
///   underdetermined and stopped the growth at the single patch (13.9 m at E = 2 m).
#[test]
fn a_fit_that_can_meet_e_within_the_cap_meets_it() {
    let spike = grid_of(100, 100, |i, j| if (i, j) == (61, 37) { 50.0 } else { 0.0 });
    let mut uniform = xorshift(0x2545_f491_4f6c_dd1du64);
    let noise_z: Vec<f64> = (0..150 * 150).map(|_| 10.0 * uniform() - 5.0).collect();
    let noise = grid_of(150, 150, |i, j| noise_z[j * 150 + i]);
    let strip = grid_of(3, 500, |i, j| 10.0 * (j as f64 / 25.0).sin() + 0.1 * i as f64);
    for (name, g, tol, deg) in [("spike", &spike, 5.0, 3), ("noise", &noise, 5.0, 3), ("strip", &strip, 2.0, 2)] {
        let opts = FitOptions { tolerance_m: tol, degree_u: deg, degree_v: deg, ..FitOptions::default() };
        let (s, r) = fit_grid(g, &opts).unwrap();
        let (worst, above) = raw_check(&s, g, tol);
        assert!(
            worst <= tol && above == 0 && r.unmet_count == 0 && 4 * r.control_points <= g.len(),
            "{name}: max error {worst} against E = {tol}, {} control points\n{}",
            r.control_points,
            r.to_text()
        );
    }
}

/// A 1 km front with 100 m of noise on every node of a 40 × 120 strip (like an SRTM range front
/// resampled to 100 m, where E = 1 m cannot be met within a quarter of the data). Growth used to stop
/// where its knots made the least squares not determinable, short of the cap, and the guarantee's QP
/// then spent its whole 10 s time limit on thousands of points and was not kept. Now growth takes
/// those knots back and goes on to the cap, the guarantee is skipped there, and the report names
/// every point above E, as an evaluation of the surface counts them.
#[test]
fn a_front_that_cannot_meet_e_grows_to_the_cap_and_skips_the_guarantee() {
    let mut uniform = xorshift(4u64.wrapping_mul(0x9E37_79B9_7F4A_7C15));
    let mut zs = Vec::new();
    for j in 0..120 {
        for i in 0..40 {
            let front = if i as f64 > 16.0 + 0.2 * j as f64 { 1000.0 } else { 0.0 };
            zs.push(front + 100.0 * uniform());
        }
    }
    let g = GridCloud::new(40, 120, 0.0, 0.0, 100.0, 100.0, zs).unwrap();
    let tol = 1.0;
    let (s, r) = fit_grid(&g, &FitOptions { tolerance_m: tol, ..FitOptions::default() }).unwrap();
    let grow = r.stages.iter().find(|s| s.name == "grow by insertion").expect("grown");
    let note = grow.note.as_deref().unwrap_or("");
    assert!(note.contains("taken back") && note.contains("pass the cap"), "{}", r.to_text());
    let [nu, nv] = r.control_grid;
    let cap = g.len() / 4;
    assert!(nu * nv <= cap && ((nu + 1) * nv > cap || nu * (nv + 1) > cap), "{}", r.to_text());
    assert!(r.guarantee.is_none(), "{}", r.to_text());
    assert!(r.notes.iter().any(|n| n.starts_with("guarantee skipped")), "{:?}", r.notes);
    let (worst, above) = raw_check(&s, &g, tol);
    assert_eq!(r.unmet_count, above);
    assert!(above > terraplan::nurbs::GUARANTEE_MAX_POINTS_AT_CAP, "{above}");
    assert!((r.max_error - worst).abs() < 1e-6 * worst.max(1.0), "{} vs {worst}", r.max_error);
}

/// Filled nodes are not data. A 60 × 60 hill whose 20 × 20 centre is a void the reader filled, here
/// with ±30 m of noise (a bad fill): the fit still spans the void (the filled heights are in its
/// least squares), but its bound, its report and its control cap count only the 3,200 data points,
/// so it neither chases the fill nor counts it as data. Every data point is within E by evaluating
/// the surface; the fill is not (it is not met, nor need it be).
#[test]
fn filled_nodes_are_fitted_but_owe_no_bound_and_do_not_raise_the_cap() {
    let mut uniform = xorshift(0x0dd_ba11_5eed_u64);
    let (nx, ny) = (60usize, 60usize);
    let void = |k: usize| (20..40).contains(&(k % nx)) && (20..40).contains(&(k / nx));
    let hill = |i: usize, j: usize| {
        let (x, y) = (i as f64 / 59.0 - 0.5, j as f64 / 59.0 - 0.5);
        80.0 * (-(x * x + y * y) * 6.0).exp() + 10.0 * (3.0 * x).sin()
    };
    let mut z = Vec::new();
    for j in 0..ny {
        for i in 0..nx {
            let k = j * nx + i;
            z.push(hill(i, j) + if void(k) { 60.0 * (uniform() - 0.5) } else { 0.0 });
        }
    }
    let mut g = GridCloud::new(nx, ny, 0.0, 0.0, 10.0, 10.0, z).unwrap();
    g.known = Some((0..nx * ny).map(|k| !void(k)).collect());
    g.filled = 400;
    let tol = 0.5;
    let (s, r) = fit_grid(&g, &FitOptions { tolerance_m: tol, ..FitOptions::default() }).unwrap();
    assert_eq!((r.points, r.filled_nodes), (3200, 400));
    assert_eq!(r.control_cap, Some(800), "{}", r.to_text());
    assert!(4 * r.control_points <= 3200, "{}", r.to_text());
    let err = error_grid(&s, &g);
    let worst = |data: bool| (0..nx * ny).filter(|&k| void(k) != data).fold(0.0f64, |m, k| m.max(err[k].abs()));
    assert!(worst(true) <= tol, "data max {} > E\n{}", worst(true), r.to_text());
    assert_eq!(r.unmet_count, 0, "{}", r.to_text());
    assert!((r.max_error - worst(true)).abs() < 1e-9, "{} vs {}", r.max_error, worst(true));
    assert!(worst(false) > 10.0 * tol, "the fill is met: {}", worst(false));
    let n_data = 3200.0;
    let rmse = ((0..nx * ny).filter(|&k| !void(k)).map(|k| err[k] * err[k]).sum::<f64>() / n_data).sqrt();
    assert!((r.rmse_vertical - rmse).abs() < 1e-9, "{} vs {rmse}", r.rmse_vertical);
}

/// A grid with (almost) no data point (every node but a few filled, as a checkerboard of voids
/// read coarse can give) is refused by name: the fit reported "0 data points", an RMSE of NaN and a
/// single patch "within E at every data point".
#[test]
fn a_grid_with_too_few_data_points_is_refused() {
    let mut g = grid_of(32, 32, |i, j| (i + j) as f64);
    g.known = Some((0..32 * 32).map(|k| k < 10).collect());
    let e = fit_grid(&g, &FitOptions::default()).unwrap_err().to_string();
    assert!(e.contains("10 of the grid's 1024 nodes are data") && e.contains("16"), "{e}");
    g.known = Some((0..32 * 32).map(|k| k < 16).collect());
    assert!(fit_grid(&g, &FitOptions::default()).is_ok());
}
