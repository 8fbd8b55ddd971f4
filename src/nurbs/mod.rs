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
//!   errors replace the accumulated bounds, and the stage report says what happened. That is
//!   [`FitMethod::Paper`], kept as it was.
//! * **Never a net larger than it need be** ([`FitMethod::Adaptive`], the default; issue 17). On real
//!   terrain the paper's path can end with more control points than data points (Point Loma SRTM at
//!   E = 0.5 m: 51,480 for 68,672). The default runs the same stages but, when no refit after an
//!   elevation is determinable (neither elevated nor simple knots), or when the net ends with more
//!   than [`FitOptions::max_control_share`] (¼) of the data points, it grows the net instead by knot
//!   insertion at the target degree ([`insertion`]: knots where the points above E are, always
//!   determinable, never past the cap), then the same final passes and the guarantee, whose knot
//!   insertions respect the cap too. Where Algorithm 3's net misses E, the grown one is tried and the
//!   one missing E at fewer points kept; where E cannot be met within the cap, the report's `notes`
//!   say so and the fit returned is the best bounded one found.
//! * **Removal that spends the bound** ([`FitOptions::verified_removal_max_refits`], `adaptive` only;
//!   issue 17). Tiller's bound adds the magnitude of every change and does not refit, so it stops while
//!   E still has room (autzen DTM at E = 5 m: 6 × 7 control points at a max error of 2.9 m). After the
//!   final passes, whole knot lines are removed or merged with a neighbour, ranked by the exact L2
//!   residual after each, in batches verified by a least-squares refit and the errors of every data
//!   point ([`spend`]): the net is replaced only when no point goes above E (autzen DTM at E = 5 m:
//!   16 control points, max error 3.4 m). Then knot placement, kept only if its refit keeps the bound,
//!   and removal again. A net at its cap that misses E gets its lines exchanged: removed where the
//!   error does not need them, inserted where the points above E are (Point Loma at E = 1 m: E met
//!   with 16,616 control points, where growth alone left 6 points above E at the cap). Its refits are
//!   limited to [`fit::VERIFIED_REMOVAL_WORK_POINTS`] point evaluations per call, so it is skipped on
//!   grids of more than about 190,000 points (the exchange at the cap is not).
//! * **Filled nodes are not data** ([`crate::terrain::GridCloud::known`], set by the readers when they
//!   fill voids). Their heights stay in every least squares, so the surface spans the voids, but the
//!   bound is owed to the data points only: the errors that growth, the refit-verified removal and the
//!   guarantee judge, the report's RMSE, max error, histogram and point inversion, and the control
//!   cap (¼ of the *data* points) leave them out. Tiller's removal still bounds them (which only
//!   keeps more knots). The autzen ground TIN at 1 m has 12,288 filled nodes of 61,748; a Mexican
//!   SRTM tile's coast half of its nodes.

// The numerical kernels follow the book's pseudocode index for index.
#![allow(clippy::needless_range_loop, clippy::explicit_counter_loop, clippy::too_many_arguments)]

pub mod elevate;
pub mod fit;
pub mod guarantee;
pub mod insertion;
pub mod inversion;
pub mod knots;
pub mod lsq;
pub mod placement;
pub mod removal;
pub mod report;
pub mod spend;
pub mod surface;
pub mod tol;

pub use fit::{
    FitMethod, FitOptions, GUARANTEE_MAX_POINTS_AT_CAP, MAX_LISTED_UNMET, PLACEMENT_MAX_DENSITY,
    VERIFIED_REMOVAL_MIN_REFITS, VERIFIED_REMOVAL_WORK_POINTS, error_grid, fit_grid,
};
pub use guarantee::{GuaranteeReport, UnmetPoint};
pub use inversion::{Derivatives, InversionSettings, Projection, invert_grid, project};
pub use knots::{KnotVector, MAX_DEGREE};
pub use placement::PlacementStats;
pub use removal::RemovalStats;
pub use report::{FitReport, HistogramBin, StageReport, Timings};
pub use spend::SpendStats;
pub use surface::{NurbsSurface, SurfaceDerivs};
