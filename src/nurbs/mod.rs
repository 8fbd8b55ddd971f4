//! NURBS terrain model (§2.1): Piegl & Tiller's global surface approximation to within a tolerance,
//! as the paper's Algorithm 3, plus a max-error guarantee the paper does not have.
//!
//! [`fit_grid`] runs, on a gridded height field:
//!
//! 1. degree-1 interpolation with every data point a control point (eq. 10 knots);
//! 2. for each degree up to the target: knot removal with Tiller's bound in both directions
//!    (Algorithm 1, [`removal`]), degree elevation (A5.9/A5.10, [`elevate`]), a least-squares refit on
//!    the elevated knots (eqs 15–17, [`lsq`]) and an update of the per-point errors;
//! 3. a final least-squares fit and a last removal when the last removal changed the knots, repeated
//!    while removal still removes knots; then (beyond the paper, [`FitOptions::knot_placement_sweeps`])
//!    the knots are moved to where the least-squares residual is lowest ([`placement`]) and the
//!    "fit, then remove" passes run again;
//! 4. optionally ([`FitOptions::max_error_guarantee`]) a constrained refit in clarabel that brings every
//!    point's vertical error within E, or names the points that cannot be met ([`guarantee`]);
//! 5. the report: the paper's metric (MSE of point-inversion distances, eqs 18–26, [`inversion`]),
//!    vertical RMSE, max error, the share of points above E, and time per stage.
//!
//! ## Where this departs from the paper (PAPER-NOTES)
//!
//! * **Parametrisation.** Eq. 10 uses chord length on 3D points; for a height field over a regular grid
//!   the parameters are `u = (x − x₀)/W`, `v = (y − y₀)/H`. The fit is then a graph `z = f(x, y)`, the
//!   row-then-column least squares applies (one parameter vector per direction) and the parameters stay
//!   at the nodes: the paper's "update ū, v̄ by point inversion" would give every point its own
//!   parameters and break the tensor-product structure of eqs 15–17.
//! * **Error measure.** The per-point error budget that knot removal spends is the *vertical* error
//!   `|z_kl − S_z(ū_k, v̄_l)|`. For a graph surface it is an upper bound on the 3D point-inversion
//!   distance, so bounding it by E bounds the paper's error too. Both are reported.
//! * **Error refresh** ([`FitOptions::refresh_errors`], on by default). Algorithm 1 only accumulates
//!   Tiller's bounds, which add the magnitudes of changes of either sign; when a knot fails against the
//!   accumulated bounds, the bounds of the failing points are replaced by their actual errors and the
//!   check repeated.
//!   Still rigorous (`|z − Ŝ| ≤ |z − S| + φ`); on the 640 × 640 desert at E = 1 m it halves the
//!   control points. `false` runs the paper's version.
//! * **Derivatives.** Exact basis-function derivatives everywhere; the paper's finite differences are an
//!   option of the point inversion ([`Derivatives::FiniteDifference`]).
//! * **Knot placement** ([`FitOptions::knot_placement_sweeps`], 2 by default). Removal only deletes
//!   knots, so every final knot sits where the degree-1 interpolant had one. A coordinate search moves
//!   each distinct interior knot within its neighbours' interval to lower the least-squares residual
//!   (count and multiplicities unchanged); the fit, the errors, removal and the guarantee then run on
//!   the moved knots as before, so the bound E still holds. On the 640 × 640 desert at E = 1 m it takes
//!   the control grid from 36 × 40 to 35 × 38 and the RMSE against the noise-free surface from
//!   0.045 m to 0.033 m, in about 12 ms. `0` keeps the knots where removal left them.
//! * **Singular refits.** When the elevated knot vector (every multiplicity raised by one) has more
//!   control points than the data can determine (Schoenberg–Whitney fails) — typical of noisy data,
//!   where the degree-1 removal keeps more than half of the knots — the refit uses the same breakpoints
//!   with simple knots; if that fails too the exactly elevated surface is kept. Either way the actual
//!   errors replace the accumulated bounds, and the stage report says what happened.

// The numerical kernels follow the book's pseudocode index for index.
#![allow(clippy::needless_range_loop, clippy::explicit_counter_loop, clippy::too_many_arguments)]

pub mod bench;
pub mod elevate;
pub mod guarantee;
pub mod inversion;
pub mod knots;
pub mod lsq;
pub mod placement;
pub mod removal;
pub mod surface;

use std::fmt::Write as _;
use std::time::Instant;

use serde::{Deserialize, Serialize};

pub use guarantee::{GuaranteeReport, UnmetPoint};
pub use inversion::{Derivatives, InversionSettings, Projection, invert_grid, project};
pub use knots::{KnotVector, MAX_DEGREE};
pub use placement::PlacementStats;
pub use removal::RemovalStats;
pub use surface::{NurbsSurface, SurfaceDerivs};

use crate::terrain::GridCloud;
use crate::{Error, Result};

/// Knot placement is skipped when the net has more than one control point per this many data points.
pub const PLACEMENT_MAX_DENSITY: usize = 8;

/// At most this many unmet points are listed in a [`FitReport`] (all are counted).
pub const MAX_LISTED_UNMET: usize = 1000;

/// Settings of [`fit_grid`]. Every field has a default; unknown fields are refused.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FitOptions {
    /// The error bound E = Γ in metres (vertical error of every data point).
    pub tolerance_m: f64,
    /// Final degree along x (u).
    pub degree_u: usize,
    /// Final degree along y (v).
    pub degree_v: usize,
    /// Enforce `|error| ≤ E` at every point with a constrained refit after the last fit.
    pub max_error_guarantee: bool,
    /// Derivatives used by the point inversion.
    pub derivatives: Derivatives,
    /// Rounds of the active-set loop of the guarantee.
    pub guarantee_max_rounds: usize,
    /// Times the guarantee may insert knots at points it cannot meet and try again (0: knots fixed).
    pub guarantee_insertion_rounds: usize,
    /// Point-inversion tolerance ε₁ (eqs 23–24), metres.
    pub inversion_eps1_m: f64,
    /// Point-inversion cosine tolerance ε₂ (eqs 25–26).
    pub inversion_eps2: f64,
    /// Newton iterations per point at most.
    pub inversion_max_iter: usize,
    /// Finite-difference step in parameter units (only with `derivatives = finite_difference`).
    pub fd_step: f64,
    /// Compute the paper's metric (point inversion of every data point) for the report.
    pub report_inversion: bool,
    /// Beyond the paper: when a knot fails Tiller's check against the accumulated error bounds, replace
    /// the failing points' bounds by their actual errors and check again (still rigorous). `false` is the
    /// paper's Algorithm 1 literally (bounds only accumulate between fits).
    pub refresh_errors: bool,
    /// Beyond the paper: further "fit, then remove" passes after Algorithm 3's final ones, while they
    /// still remove knots (each fit resets the error budget to the actual errors). 0 is the paper;
    /// the default 8 usually stops earlier, on a pass that removes nothing, so the result is a fit.
    pub extra_final_passes: usize,
    /// Beyond the paper: sweeps of knot placement ([`placement`]) once the final passes have stopped
    /// removing knots; every distinct interior knot moves to where the least-squares residual is
    /// lowest, then the "fit, then remove" passes run again. 0 keeps the knots where removal left them.
    pub knot_placement_sweeps: usize,
}

impl Default for FitOptions {
    fn default() -> Self {
        FitOptions {
            tolerance_m: 1.0,
            degree_u: 3,
            degree_v: 3,
            max_error_guarantee: true,
            derivatives: Derivatives::Exact,
            guarantee_max_rounds: 20,
            guarantee_insertion_rounds: 3,
            inversion_eps1_m: 1e-7,
            inversion_eps2: 1e-9,
            inversion_max_iter: 30,
            fd_step: 1e-5,
            report_inversion: true,
            refresh_errors: true,
            extra_final_passes: 8,
            knot_placement_sweeps: 2,
        }
    }
}

impl FitOptions {
    /// Rejects values no fit can use; the error names the field.
    pub fn validate(&self) -> Result<()> {
        let bad = |field: &str, value: String, why: &str| {
            Err(Error::input("fit options", format!("fit.{field} = {value}: {why}")))
        };
        if !(self.tolerance_m > 0.0 && self.tolerance_m.is_finite()) {
            return bad("tolerance_m", self.tolerance_m.to_string(), "must be > 0 and finite");
        }
        for (f, d) in [("degree_u", self.degree_u), ("degree_v", self.degree_v)] {
            if d == 0 || d > MAX_DEGREE {
                return bad(f, d.to_string(), &format!("must be in 1..={MAX_DEGREE}"));
            }
        }
        if !(self.inversion_eps1_m > 0.0 && self.inversion_eps1_m.is_finite()) {
            return bad("inversion_eps1_m", self.inversion_eps1_m.to_string(), "must be > 0");
        }
        if !(self.inversion_eps2 > 0.0 && self.inversion_eps2 < 1.0) {
            return bad("inversion_eps2", self.inversion_eps2.to_string(), "must be in (0, 1)");
        }
        if self.inversion_max_iter == 0 {
            return bad("inversion_max_iter", "0".into(), "must be ≥ 1");
        }
        if !(self.fd_step > 0.0 && self.fd_step < 0.1) {
            return bad("fd_step", self.fd_step.to_string(), "must be in (0, 0.1) (parameter units)");
        }
        Ok(())
    }

    fn inversion(&self) -> InversionSettings {
        InversionSettings {
            eps1: self.inversion_eps1_m,
            eps2: self.inversion_eps2,
            max_iter: self.inversion_max_iter,
            derivatives: self.derivatives,
            fd_step: self.fd_step,
        }
    }
}

/// One stage of Algorithm 3.
#[derive(Debug, Clone, Serialize)]
pub struct StageReport {
    pub name: String,
    pub degree_u: usize,
    pub degree_v: usize,
    pub knots_u: usize,
    pub knots_v: usize,
    pub control_u: usize,
    pub control_v: usize,
    /// Knots removed `[u, v]` (removal stages).
    pub removed: [usize; 2],
    /// Removal attempts refused `[u, v]`.
    pub flagged: [usize; 2],
    /// Exact bound evaluations of a candidate knot over every curve (removal stages).
    pub key_evaluations: usize,
    /// Largest per-point error after the stage (the accumulated bound after a removal, the actual
    /// vertical error after a fit), metres.
    pub max_error_m: f64,
    pub seconds: f64,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub note: Option<String>,
}

impl StageReport {
    /// A stage that fits or moves knots but removes none: degrees, knots and control grid of
    /// `(du, ku) × (dv, kv)`, the largest error after it, its time and note.
    fn fit(
        name: String,
        du: usize,
        ku: &[f64],
        dv: usize,
        kv: &[f64],
        max_error_m: f64,
        seconds: f64,
        note: Option<String>,
    ) -> Self {
        StageReport {
            name,
            degree_u: du,
            degree_v: dv,
            knots_u: ku.len(),
            knots_v: kv.len(),
            control_u: ku.len() - du - 1,
            control_v: kv.len() - dv - 1,
            removed: [0; 2],
            flagged: [0; 2],
            key_evaluations: 0,
            max_error_m,
            seconds,
            note,
        }
    }
}

/// A histogram bin of absolute errors.
#[derive(Debug, Clone, Serialize)]
pub struct HistogramBin {
    pub lo: f64,
    pub hi: f64,
    pub count: usize,
}

/// Wall time per stage, seconds.
#[derive(Debug, Clone, Default, Serialize)]
pub struct Timings {
    pub interpolation: f64,
    pub knot_removal: f64,
    pub degree_elevation: f64,
    pub least_squares: f64,
    pub knot_placement: f64,
    pub guarantee: f64,
    /// Algorithm 3 and the guarantee: everything that produces the surface.
    pub fit: f64,
    /// Point inversion of every data point for the report.
    pub inversion: f64,
    pub total: f64,
}

/// What [`fit_grid`] did and how good the result is.
#[derive(Debug, Clone, Serialize)]
pub struct FitReport {
    pub source: String,
    pub points: usize,
    /// Data grid `[nx, ny]`.
    pub grid: [usize; 2],
    pub tolerance_m: f64,
    pub degree_u: usize,
    pub degree_v: usize,
    /// Knot-vector sizes `[u, v]` of the degree-1 interpolant (`n + 3` each, the paper's 43 × 43).
    pub initial_knot_vector_sizes: [usize; 2],
    /// Knot-vector sizes `[u, v]` of the result.
    pub knot_vector_sizes: [usize; 2],
    /// Distinct interior knots `[u, v]`.
    pub distinct_interior_knots: [usize; 2],
    /// Control grid `[n_u, n_v]`.
    pub control_grid: [usize; 2],
    pub control_points: usize,
    /// The paper's metric: mean of squared point-inversion (3D closest-point) distances, m².
    pub mse_inversion: Option<f64>,
    pub max_inversion_distance: Option<f64>,
    pub inversion_not_converged: usize,
    pub inversion_mean_iterations: f64,
    /// RMSE of vertical errors against the data, m.
    pub rmse_vertical: f64,
    /// RMSE against the noise-free heights when the grid has them, m.
    pub rmse_truth: Option<f64>,
    pub max_error_truth: Option<f64>,
    /// Largest vertical error against the data, m.
    pub max_error: f64,
    /// Share of data points whose vertical error exceeds E.
    pub share_above_tolerance: f64,
    /// Histogram of vertical |error| (10 bins over [0, E], then one bin above E).
    pub error_histogram: Vec<HistogramBin>,
    /// Histogram of point-inversion distances (same bins).
    pub inversion_histogram: Vec<HistogramBin>,
    pub guarantee: Option<GuaranteeReport>,
    /// What knot placement did, when it ran.
    pub placement: Option<PlacementStats>,
    /// How many points' vertical error exceeds E in the result (0 when the guarantee holds).
    pub unmet_count: usize,
    /// Those points, worst first, at most [`MAX_LISTED_UNMET`] of them.
    pub unmet_points: Vec<UnmetPoint>,
    pub stages: Vec<StageReport>,
    pub timings: Timings,
}

impl FitReport {
    /// A human-readable report (what `terraplan fit` prints).
    pub fn to_text(&self) -> String {
        let mut s = String::new();
        let _ =
            writeln!(s, "NURBS fit of {} ({} × {} = {} points)", self.source, self.grid[0], self.grid[1], self.points);
        let _ = writeln!(s, "  tolerance E = {} m, degrees {} × {}", self.tolerance_m, self.degree_u, self.degree_v);
        let _ = writeln!(
            s,
            "  control grid {} × {} = {} (knot vectors {} × {}, from {} × {}; distinct interior knots {} × {})",
            self.control_grid[0],
            self.control_grid[1],
            self.control_points,
            self.knot_vector_sizes[0],
            self.knot_vector_sizes[1],
            self.initial_knot_vector_sizes[0],
            self.initial_knot_vector_sizes[1],
            self.distinct_interior_knots[0],
            self.distinct_interior_knots[1]
        );
        let _ = writeln!(
            s,
            "  vertical: RMSE {:.4} m, max {:.4} m, {:.4}% above E",
            self.rmse_vertical,
            self.max_error,
            100.0 * self.share_above_tolerance
        );
        if let (Some(r), Some(m)) = (self.rmse_truth, self.max_error_truth) {
            let _ = writeln!(s, "  against the noise-free surface: RMSE {r:.4} m, max {m:.4} m");
        }
        if let (Some(mse), Some(mx)) = (self.mse_inversion, self.max_inversion_distance) {
            let _ = writeln!(
                s,
                "  point inversion (paper's metric): MSE {mse:.6} m², max distance {mx:.4} m, mean {:.2} Newton steps, {} not converged",
                self.inversion_mean_iterations, self.inversion_not_converged
            );
        }
        if let Some(g) = &self.guarantee {
            let _ = writeln!(
                s,
                "  guarantee: {} violators before, {} rounds, {} constrained points, knots inserted {:?}, {} unmet, status {}",
                g.violators_before, g.rounds, g.constrained_points, g.knots_inserted, g.unmet_count, g.status
            );
        }
        for u in self.unmet_points.iter().take(10) {
            let _ =
                writeln!(s, "    unmet: node ({}, {}) at ({:.2}, {:.2}) error {:.4} m", u.i, u.j, u.x, u.y, u.error_m);
        }
        if self.unmet_count > 10 {
            let _ = writeln!(s, "    … {} more unmet points", self.unmet_count - 10);
        }
        let _ = writeln!(s, "  stages:");
        for st in &self.stages {
            let _ = writeln!(
                s,
                "    {:<22} deg {}×{} ctrl {:>5}×{:<5} removed {:>5}/{:<5} refused {:>4}/{:<4} keys {:>5} max err {:.4} m  {:.3} s{}",
                st.name,
                st.degree_u,
                st.degree_v,
                st.control_u,
                st.control_v,
                st.removed[0],
                st.removed[1],
                st.flagged[0],
                st.flagged[1],
                st.key_evaluations,
                st.max_error_m,
                st.seconds,
                st.note.as_ref().map(|n| format!("  ({n})")).unwrap_or_default()
            );
        }
        let t = &self.timings;
        let _ = writeln!(
            s,
            "  time: fit {:.3} s (removal {:.3}, elevation {:.3}, least squares {:.3}, knot placement {:.3}, guarantee {:.3}), inversion {:.3} s, total {:.3} s",
            t.fit,
            t.knot_removal,
            t.degree_elevation,
            t.least_squares,
            t.knot_placement,
            t.guarantee,
            t.inversion,
            t.total
        );
        let _ = writeln!(s, "  |vertical error| histogram:");
        for b in &self.error_histogram {
            let _ = writeln!(s, "    [{:.4}, {:.4}) {}", b.lo, b.hi, b.count);
        }
        s
    }
}

/// Signed vertical error `S(x, y) − z` at every node of `grid` (row-major like `grid.z`; positive where
/// the surface lies above the data).
pub fn error_grid(surface: &NurbsSurface, grid: &GridCloud) -> Vec<f64> {
    let us: Vec<f64> = (0..grid.nx).map(|i| surface.affine_params(grid.x(i), grid.y0).0).collect();
    let vs: Vec<f64> = (0..grid.ny).map(|j| surface.affine_params(grid.x0, grid.y(j)).1).collect();
    let s = if surface.is_graph() {
        surface.eval_grid_z(&us, &vs)
    } else {
        use crate::terrain::Surface;
        (0..grid.len()).map(|k| surface.height(grid.x(k % grid.nx), grid.y(k / grid.nx))).collect()
    };
    s.iter().zip(&grid.z).map(|(s, z)| s - z).collect()
}

/// The clamped knot vector of degree `p` with every distinct interior knot of `k` once.
fn simple_knots(k: &[f64], p: usize) -> Vec<f64> {
    let (a, b) = (k[0], k[k.len() - 1]);
    let mut out = vec![a; p + 1];
    for &x in k {
        if x > a && x < b && out.last() != Some(&x) {
            out.push(x);
        }
    }
    out.extend(std::iter::repeat_n(b, p + 1));
    out
}

/// Node parameters `ū_k = k/(n − 1)`.
fn node_params(n: usize) -> Vec<f64> {
    let mut p: Vec<f64> = (0..n).map(|k| k as f64 / (n - 1) as f64).collect();
    p[n - 1] = 1.0;
    p
}

/// |z − S| at the nodes for the net `cz` on `(ku, kv)`.
fn vertical_abs(
    grid: &GridCloud,
    pu: usize,
    ku: &[f64],
    pv: usize,
    kv: &[f64],
    cz: &[f64],
    ubar: &[f64],
    vbar: &[f64],
) -> Result<Vec<f64>> {
    let s = NurbsSurface::from_heights(pu, pv, ku.to_vec(), kv.to_vec(), cz.to_vec(), grid.extent())?;
    let e = s.eval_grid_z(ubar, vbar);
    Ok(e.iter().zip(&grid.z).map(|(s, z)| (s - z).abs()).collect())
}

fn histogram(vals: &[f64], tol: f64) -> Vec<HistogramBin> {
    let mut bins: Vec<HistogramBin> = (0..10)
        .map(|b| HistogramBin { lo: tol * b as f64 / 10.0, hi: tol * (b + 1) as f64 / 10.0, count: 0 })
        .collect();
    bins.push(HistogramBin { lo: tol, hi: f64::INFINITY, count: 0 });
    for &v in vals {
        let b = if v > tol { 10 } else { ((v / tol * 10.0) as usize).min(9) };
        bins[b].count += 1;
    }
    bins
}

/// Fits a NURBS surface to a gridded height field with Algorithm 3 (see the module docs).
pub fn fit_grid(grid: &GridCloud, opts: &FitOptions) -> Result<(NurbsSurface, FitReport)> {
    let t_all = Instant::now();
    opts.validate()?;
    grid.validate()?;
    let (p, q) = (opts.degree_u, opts.degree_v);
    if grid.nx < p + 1 || grid.ny < q + 1 {
        return Err(Error::input(
            "grid",
            format!(
                "{} × {} points is fewer than degree + 1 = {} × {} in some direction",
                grid.nx,
                grid.ny,
                p + 1,
                q + 1
            ),
        ));
    }
    let tol = opts.tolerance_m;
    let (nx, ny) = (grid.nx, grid.ny);
    let ubar = node_params(nx);
    let vbar = node_params(ny);
    let mut timings = Timings::default();
    let mut stages = Vec::new();

    // Step 1: degree-1 interpolation, every data point a control point (eq. 10).
    let t = Instant::now();
    let mut ku = KnotVector::clamped(1, &ubar[1..nx - 1], 0.0, 1.0)?.knots().to_vec();
    let mut kv = KnotVector::clamped(1, &vbar[1..ny - 1], 0.0, 1.0)?.knots().to_vec();
    let initial_sizes = [ku.len(), kv.len()];
    let mut cz = grid.z.clone();
    let mut err = vec![0.0; grid.len()];
    let (mut du, mut dv) = (1usize, 1usize);
    timings.interpolation = t.elapsed().as_secs_f64();
    let nctrl = |k: &Vec<f64>, d: usize| k.len() - d - 1;
    let maxf = |e: &[f64]| e.iter().cloned().fold(0.0, f64::max);
    stages.push(StageReport {
        name: "interpolate degree 1".into(),
        degree_u: 1,
        degree_v: 1,
        knots_u: ku.len(),
        knots_v: kv.len(),
        control_u: nx,
        control_v: ny,
        removed: [0; 2],
        flagged: [0; 2],
        key_evaluations: 0,
        max_error_m: 0.0,
        seconds: timings.interpolation,
        note: None,
    });

    let remove = |du: usize,
                  ku: Vec<f64>,
                  dv: usize,
                  kv: Vec<f64>,
                  cz: Vec<f64>,
                  err: &mut [f64],
                  name: String,
                  timings: &mut Timings,
                  stages: &mut Vec<StageReport>| {
        let t = Instant::now();
        let mut rm = removal::Removal::new(du, ku, dv, kv, cz, &ubar, &vbar, err, tol);
        if opts.refresh_errors {
            rm = rm.with_data(&grid.z);
        }
        rm.run();
        let (ku, kv, cz, st) = rm.into_net();
        let secs = t.elapsed().as_secs_f64();
        timings.knot_removal += secs;
        stages.push(StageReport {
            name,
            degree_u: du,
            degree_v: dv,
            knots_u: ku.len(),
            knots_v: kv.len(),
            control_u: ku.len() - du - 1,
            control_v: kv.len() - dv - 1,
            removed: st.removed,
            flagged: st.flagged,
            key_evaluations: st.key_evaluations,
            max_error_m: maxf(err),
            seconds: secs,
            note: None,
        });
        (ku, kv, cz, st)
    };

    let deg_max = p.max(q);
    let mut removed_last = 0;
    for deg in 1..=deg_max {
        let (k1, k2, c, st) =
            remove(du, ku, dv, kv, cz, &mut err, format!("remove knots (deg {deg})"), &mut timings, &mut stages);
        (ku, kv, cz) = (k1, k2, c);
        removed_last = st.removed[0] + st.removed[1];
        if deg == deg_max {
            break;
        }
        // Degree elevation of the directions still below their target.
        let t = Instant::now();
        let (tu, tv) = (usize::from(du < p), usize::from(dv < q));
        let (k1, k2, c) = elevate::elevate_surface(du, &ku, dv, &kv, &cz, tu, tv);
        (ku, kv, cz) = (k1, k2, c);
        du += tu;
        dv += tv;
        timings.degree_elevation += t.elapsed().as_secs_f64();
        // Least-squares refit on the elevated knot vectors, then the errors.
        let t = Instant::now();
        let note = match lsq::fit_surface(&grid.z, &ubar, &vbar, du, &ku, dv, &kv) {
            Ok(net) => {
                cz = net;
                err = vertical_abs(grid, du, &ku, dv, &kv, &cz, &ubar, &vbar)?;
                None
            }
            Err(e) => {
                // The elevated knots (every multiplicity + 1) carry more control points than the data
                // determine. Refit on the same breakpoints with simple knots; if even that fails, keep
                // the elevated surface, which is the removed one exactly.
                let (su, sv) = (simple_knots(&ku, du), simple_knots(&kv, dv));
                match lsq::fit_surface(&grid.z, &ubar, &vbar, du, &su, dv, &sv) {
                    Ok(net) => {
                        (ku, kv, cz) = (su, sv, net);
                        err = vertical_abs(grid, du, &ku, dv, &kv, &cz, &ubar, &vbar)?;
                        Some(format!("elevated knots not determinable ({e}); refit with simple knots"))
                    }
                    Err(e2) => {
                        // Actual errors of the kept surface replace the accumulated bounds (the
                        // paper's "update the error" after every fit).
                        err = vertical_abs(grid, du, &ku, dv, &kv, &cz, &ubar, &vbar)?;
                        Some(format!("refit skipped, elevated surface kept: {e}; simple knots: {e2}"))
                    }
                }
            }
        };
        let secs = t.elapsed().as_secs_f64();
        timings.least_squares += secs;
        stages.push(StageReport::fit(
            format!("elevate + fit (deg {du}×{dv})"),
            du,
            &ku,
            dv,
            &kv,
            maxf(&err),
            secs,
            note,
        ));
    }
    // Final fit with the reduced knot vectors, then a last removal (Algorithm 3's tail), repeated
    // `extra_final_passes` more times while the removal still removes knots.
    let mut pass = 0;
    let mut placed = opts.knot_placement_sweeps == 0;
    let mut placement = None;
    loop {
        if removed_last == 0 || pass > opts.extra_final_passes {
            if placed {
                break;
            }
            // Beyond the paper: move the knots, then fit and remove again; not for a near-interpolant
            // (more than one control point per PLACEMENT_MAX_DENSITY data), where there is little
            // residual to lower and every candidate costs a solve over the whole large net.
            placed = true;
            let ctrl = nctrl(&ku, du) * nctrl(&kv, dv);
            let dense = ctrl * PLACEMENT_MAX_DENSITY > grid.len();
            let t = Instant::now();
            let note = if dense {
                format!(
                    "skipped: {ctrl} control points for {} data, more than 1 in {PLACEMENT_MAX_DENSITY}",
                    grid.len()
                )
            } else {
                match placement::optimise(&grid.z, &ubar, &vbar, du, &mut ku, dv, &mut kv, opts.knot_placement_sweeps) {
                    Ok(st) => {
                        let note = format!(
                            "{} sweeps, {}/{} knots moved, {} candidates, residual {:.1} → {:.1} m²",
                            st.sweeps, st.moves[0], st.moves[1], st.evaluations, st.rss_before, st.rss_after
                        );
                        placement = Some(st);
                        note
                    }
                    Err(e) => format!("skipped: {e}"),
                }
            };
            let secs = t.elapsed().as_secs_f64();
            timings.knot_placement += secs;
            stages.push(StageReport::fit("place knots".into(), du, &ku, dv, &kv, maxf(&err), secs, Some(note)));
            if dense {
                break;
            }
            pass = 0;
        }
        pass += 1;
        let t = Instant::now();
        let fitted = lsq::fit_surface(&grid.z, &ubar, &vbar, du, &ku, dv, &kv);
        let ok = fitted.is_ok();
        let note = match fitted {
            Ok(net) => {
                cz = net;
                err = vertical_abs(grid, du, &ku, dv, &kv, &cz, &ubar, &vbar)?;
                None
            }
            Err(e) => Some(format!("final fit skipped: {e}")),
        };
        let secs = t.elapsed().as_secs_f64();
        timings.least_squares += secs;
        let suffix = if pass > 1 { format!(" {pass}") } else { String::new() };
        stages.push(StageReport::fit(format!("final fit{suffix}"), du, &ku, dv, &kv, maxf(&err), secs, note));
        if !ok {
            break;
        }
        let (k1, k2, c, st) =
            remove(du, ku, dv, kv, cz, &mut err, format!("final removal{suffix}"), &mut timings, &mut stages);
        (ku, kv, cz) = (k1, k2, c);
        removed_last = st.removed[0] + st.removed[1];
    }

    // Beyond the paper: the max-error guarantee.
    let guarantee = if opts.max_error_guarantee {
        let t = Instant::now();
        let g = guarantee::enforce(
            grid,
            du,
            &mut ku,
            dv,
            &mut kv,
            &mut cz,
            &ubar,
            &vbar,
            tol,
            opts.guarantee_max_rounds,
            opts.guarantee_insertion_rounds,
        )?;
        timings.guarantee = t.elapsed().as_secs_f64();
        Some(g)
    } else {
        None
    };
    let surface = NurbsSurface::from_heights(du, dv, ku.clone(), kv.clone(), cz, grid.extent())?;
    timings.fit = t_all.elapsed().as_secs_f64();

    // The report.
    let signed = error_grid(&surface, grid);
    let n = grid.len() as f64;
    let rmse_vertical = (signed.iter().map(|e| e * e).sum::<f64>() / n).sqrt();
    let abs: Vec<f64> = signed.iter().map(|e| e.abs()).collect();
    let max_error = maxf(&abs);
    let mut unmet_points: Vec<UnmetPoint> = abs
        .iter()
        .enumerate()
        .filter(|(_, e)| **e > tol)
        .map(|(k, &e)| {
            let (i, j) = (k % nx, k / nx);
            UnmetPoint { i, j, x: grid.x(i), y: grid.y(j), error_m: e }
        })
        .collect();
    let unmet_count = unmet_points.len();
    unmet_points.sort_by(|a, b| b.error_m.total_cmp(&a.error_m));
    unmet_points.truncate(MAX_LISTED_UNMET);
    let (rmse_truth, max_error_truth) = match &grid.truth {
        Some(tr) => {
            let d: Vec<f64> = signed.iter().zip(&grid.z).zip(tr).map(|((e, z), t)| e + z - t).collect();
            (
                Some((d.iter().map(|e| e * e).sum::<f64>() / n).sqrt()),
                Some(d.iter().fold(0.0f64, |m, e| m.max(e.abs()))),
            )
        }
        None => (None, None),
    };
    let t = Instant::now();
    let (mse_inversion, max_inv, not_conv, mean_it, inv_hist) = if opts.report_inversion {
        let pr = invert_grid(&surface, grid, &opts.inversion());
        let d: Vec<f64> = pr.iter().map(|p| p.distance).collect();
        let mse = d.iter().map(|x| x * x).sum::<f64>() / n;
        let nc = pr.iter().filter(|p| !p.converged).count();
        let it = pr.iter().map(|p| p.iterations as f64).sum::<f64>() / n;
        (Some(mse), Some(maxf(&d)), nc, it, histogram(&d, tol))
    } else {
        (None, None, 0, 0.0, Vec::new())
    };
    timings.inversion = t.elapsed().as_secs_f64();
    timings.total = t_all.elapsed().as_secs_f64();
    let report = FitReport {
        source: grid.source.clone(),
        points: grid.len(),
        grid: [nx, ny],
        tolerance_m: tol,
        degree_u: du,
        degree_v: dv,
        initial_knot_vector_sizes: initial_sizes,
        knot_vector_sizes: [ku.len(), kv.len()],
        distinct_interior_knots: [
            KnotVector::new(du, ku.clone())?.distinct_interior(),
            KnotVector::new(dv, kv.clone())?.distinct_interior(),
        ],
        control_grid: [surface.n_u(), surface.n_v()],
        control_points: surface.n_u() * surface.n_v(),
        mse_inversion,
        max_inversion_distance: max_inv,
        inversion_not_converged: not_conv,
        inversion_mean_iterations: mean_it,
        rmse_vertical,
        rmse_truth,
        max_error_truth,
        max_error,
        share_above_tolerance: unmet_count as f64 / n,
        unmet_count,
        error_histogram: histogram(&abs, tol),
        inversion_histogram: inv_hist,
        guarantee,
        placement,
        unmet_points,
        stages,
        timings,
    };
    Ok((surface, report))
}
