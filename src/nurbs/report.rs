//! What [`super::fit_grid`] reports: one [`StageReport`] per stage of Algorithm 3, error histograms,
//! wall time per stage and the [`FitReport`] itself with its text form.

use std::fmt::Write as _;

use serde::Serialize;

use super::guarantee::{GuaranteeReport, UnmetPoint};
use super::placement::PlacementStats;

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
    pub(super) fn fit(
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
    /// Growth of the net by knot insertion (`adaptive` only).
    pub knot_insertion: f64,
    /// Removal that spends the bound and the exchange of knot lines (`adaptive` only).
    pub verified_removal: f64,
    pub guarantee: f64,
    /// Algorithm 3 and the guarantee: everything that produces the surface.
    pub fit: f64,
    /// Point inversion of every data point for the report.
    pub inversion: f64,
    pub total: f64,
}

/// What [`super::fit_grid`] did and how good the result is.
#[derive(Debug, Clone, Serialize)]
pub struct FitReport {
    pub source: String,
    /// Data points: the grid's nodes less the filled ones.
    pub points: usize,
    /// Grid nodes whose heights were filled, not measured (in the least squares, so the surface spans
    /// the voids, but not in any error, bound or count of this report).
    #[serde(default)]
    pub filled_nodes: usize,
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
    /// How the net was built (`paper` or `adaptive`).
    pub method: super::FitMethod,
    /// What knot insertion did (`adaptive` only).
    pub insertion: Option<super::insertion::InsertionStats>,
    /// What removal that spends the bound (and the exchange of lines) did (`adaptive` only).
    pub verified_removal: Option<super::spend::SpendStats>,
    /// The control-point cap of `adaptive` (`fit.max_control_share` of the data points), and whether
    /// the guarantee met E within it; `None` for `paper`.
    pub control_cap: Option<usize>,
    /// What the reader should know about this fit (a cap that kept E from being met, …).
    pub notes: Vec<String>,
    /// How many points' vertical error exceeds E in the result (0 when the guarantee holds).
    pub unmet_count: usize,
    /// Those points, worst first, at most [`super::MAX_LISTED_UNMET`] of them.
    pub unmet_points: Vec<UnmetPoint>,
    pub stages: Vec<StageReport>,
    pub timings: Timings,
}

impl FitReport {
    /// A human-readable report (what `terraplan fit` prints).
    pub fn to_text(&self) -> String {
        let mut s = String::new();
        let _ = if self.filled_nodes > 0 {
            writeln!(
                s,
                "NURBS fit of {} ({} × {} nodes: {} data points and {} filled, whose heights the errors, \
                     the bound and the cap leave out)",
                self.source, self.grid[0], self.grid[1], self.points, self.filled_nodes
            )
        } else {
            writeln!(s, "NURBS fit of {} ({} × {} = {} points)", self.source, self.grid[0], self.grid[1], self.points)
        };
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
        let _ = writeln!(s, "  method {}", serde_json::to_string(&self.method).unwrap_or_default().trim_matches('"'));
        for n in &self.notes {
            let _ = writeln!(s, "  note: {n}");
        }
        if let Some(g) = &self.guarantee {
            let _ = writeln!(
                s,
                "  guarantee: {} violators before, {} rounds, {} constrained points, knots inserted {:?}, {} unmet, status {}{}",
                g.violators_before,
                g.rounds,
                g.constrained_points,
                g.knots_inserted,
                g.unmet_count,
                g.status,
                if g.reverted { " (its net not kept: the net before it is)" } else { "" }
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
            "  time: fit {:.4} s (insertion {:.3}, removal {:.3}, verified removal {:.3}, elevation {:.3}, least squares {:.3}, knot placement {:.3}, guarantee {:.3}), inversion {:.3} s, total {:.3} s",
            t.fit,
            t.knot_insertion,
            t.knot_removal,
            t.verified_removal,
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

pub(super) fn histogram(vals: &[f64], tol: f64) -> Vec<HistogramBin> {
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
