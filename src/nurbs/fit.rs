//! [`fit_grid`]: Algorithm 3 and the max-error guarantee (see the [`super`] module docs), as stage
//! functions over a `Net` (degrees, knots, control heights) that each stage takes and hands on.

use std::time::Instant;

use serde::{Deserialize, Serialize};

use super::report::{FitReport, HistogramBin, StageReport, Timings, histogram};
use super::{Derivatives, GuaranteeReport, InversionSettings, KnotVector, MAX_DEGREE, NurbsSurface, PlacementStats};
use super::{RemovalStats, UnmetPoint, elevate, guarantee, insertion, invert_grid, lsq, placement, removal, spend};
use crate::terrain::GridCloud;
use crate::{Error, Result};

/// Knot placement is skipped when the net has more than one control point per this many data points.
pub const PLACEMENT_MAX_DENSITY: usize = 8;

/// `adaptive`: the guarantee is skipped when the net is at its control cap (no knot can be inserted)
/// or growth could not refine it further, and more than this many data points are above E; on
/// Algorithm 3's net with room to grow, it is deferred to the grown net, tried first (and runs on
/// Algorithm 3's only if that is kept).
pub const GUARANTEE_MAX_POINTS_AT_CAP: usize = 500;

/// `adaptive`: removal that spends the bound refits at most this many data points in all per call
/// (each refit is a least-squares fit and an evaluation over the whole grid): its refits are
/// [`FitOptions::verified_removal_max_refits`] but at most this over the data points, and it is
/// skipped when that leaves fewer than [`VERIFIED_REMOVAL_MIN_REFITS`] (or than the option, if
/// smaller). With the defaults it runs on grids of up to 125,000 points (up to 187,500 with fewer
/// refits). On the synthetic 512² and 640² scenes it is then skipped: there its refits cost more
/// time than FITPACK's whole fit (desert at E = 1 m: 0.50 s against FITPACK's 0.24 s and 0.13 s
/// without it) and the truth RMSE it gives up costs more than the control points it saves (0.75 ×
/// FITPACK at equal truth RMSE against 0.44). The exchange of knot lines for a net that misses E at
/// its cap is not limited by it.
pub const VERIFIED_REMOVAL_WORK_POINTS: usize = 6_000_000;
/// See [`VERIFIED_REMOVAL_WORK_POINTS`].
pub const VERIFIED_REMOVAL_MIN_REFITS: usize = 32;

/// At most this many unmet points are listed in a [`FitReport`] (all are counted).
pub const MAX_LISTED_UNMET: usize = 1000;

/// How [`fit_grid`] builds the net.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FitMethod {
    /// The paper's Algorithm 3: degree-1 interpolation, knot removal and degree elevation up to the
    /// target degree, then the final passes (with this crate's extras as the other options say).
    /// On real terrain the elevated net can be larger than the data (kept as it is, for reference).
    Paper,
    /// Beyond the paper: the net grown by knot insertion at the target degree ([`insertion`]), then
    /// the same final passes (Tiller removal on refreshed errors, knot placement) and the guarantee,
    /// never with more than [`FitOptions::max_control_share`] of the data points as control points.
    #[default]
    Adaptive,
}

/// Settings of [`fit_grid`]. Every field has a default; unknown fields are refused.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FitOptions {
    /// How the net is built: `adaptive` (default) or `paper` (Algorithm 3).
    pub method: FitMethod,
    /// `adaptive` only: the net never has more control points than this share of the data points
    /// (the guarantee's knot insertions included); if E cannot be met within it, the report says so.
    pub max_control_share: f64,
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
    /// Wall-clock limit of the guarantee's QP rounds, seconds (10 by default, a safety net: thousands
    /// of points above E make each round slow; `None`: no limit). The rounds stop at it and the points
    /// still above E are reported.
    pub guarantee_time_limit_s: Option<f64>,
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
    /// `adaptive` only, beyond the paper: least-squares refits that removal which spends the bound
    /// ([`spend`]: knot lines removed or merged, ranked by L2 error, each batch verified by a refit
    /// against every data point) and the exchange of knot lines at the cap may use, per call. 0 turns
    /// both off.
    pub verified_removal_max_refits: usize,
}

impl Default for FitOptions {
    fn default() -> Self {
        FitOptions {
            method: FitMethod::Adaptive,
            max_control_share: 0.25,
            tolerance_m: 1.0,
            degree_u: 3,
            degree_v: 3,
            max_error_guarantee: true,
            derivatives: Derivatives::Exact,
            guarantee_max_rounds: 20,
            guarantee_time_limit_s: Some(10.0),
            guarantee_insertion_rounds: 3,
            inversion_eps1_m: 1e-7,
            inversion_eps2: 1e-9,
            inversion_max_iter: 30,
            fd_step: 1e-5,
            report_inversion: true,
            refresh_errors: true,
            extra_final_passes: 8,
            knot_placement_sweeps: 2,
            verified_removal_max_refits: 48,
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
        if !(self.max_control_share > 0.0 && self.max_control_share <= 1.0) {
            return bad("max_control_share", self.max_control_share.to_string(), "must be in (0, 1]");
        }
        for (f, d) in [("degree_u", self.degree_u), ("degree_v", self.degree_v)] {
            if d == 0 || d > MAX_DEGREE {
                return bad(f, d.to_string(), &format!("must be in 1..={MAX_DEGREE}"));
            }
        }
        if let Some(t) = self.guarantee_time_limit_s
            && !(t > 0.0 && t.is_finite())
        {
            return bad("guarantee_time_limit_s", t.to_string(), "must be > 0 and finite");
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

/// `|s − z|` at every node from the surface heights `s` (same order), 0 where `known` is false
/// (filled nodes, [`GridCloud::known`]): a filled height is not data, so no bound is owed to it.
pub(super) fn abs_errors(s: &[f64], z: &[f64], known: Option<&[bool]>) -> Vec<f64> {
    let mut e: Vec<f64> = s.iter().zip(z).map(|(s, z)| (s - z).abs()).collect();
    if let Some(m) = known {
        for (e, &k) in e.iter_mut().zip(m) {
            if !k {
                *e = 0.0;
            }
        }
    }
    e
}

/// The heights against which early-stopping checks compare (`surface::grid_heights`' `stop`, the
/// hot points): `grid.z` with NaN at filled nodes, so that no comparison there is ever above a limit;
/// `None` when every node is data.
fn check_heights(grid: &GridCloud) -> Option<Vec<f64>> {
    grid.known.as_ref().map(|m| grid.z.iter().zip(m).map(|(&z, &k)| if k { z } else { f64::NAN }).collect())
}

/// The largest value of `e` (0 for none).
fn max_of(e: &[f64]) -> f64 {
    e.iter().cloned().fold(0.0, f64::max)
}

/// A control net of a height surface: degrees, clamped knot vectors and the control heights
/// `cz[j·n_u + i]`.
#[derive(Debug, Clone)]
struct Net {
    du: usize,
    ku: Vec<f64>,
    dv: usize,
    kv: Vec<f64>,
    cz: Vec<f64>,
}

impl Net {
    fn n_u(&self) -> usize {
        self.ku.len() - self.du - 1
    }

    fn n_v(&self) -> usize {
        self.kv.len() - self.dv - 1
    }

    /// |z − S| at the nodes `ubar × vbar` of `grid`.
    fn vertical_abs(&self, grid: &GridCloud, ubar: &[f64], vbar: &[f64]) -> Result<Vec<f64>> {
        let s = NurbsSurface::from_heights(
            self.du,
            self.dv,
            self.ku.to_vec(),
            self.kv.to_vec(),
            self.cz.to_vec(),
            grid.extent(),
        )?;
        let e = s.eval_grid_z(ubar, vbar);
        Ok(abs_errors(&e, &grid.z, grid.known.as_deref()))
    }

    /// The report of a stage that fits or moves knots but removes none.
    fn stage(&self, name: String, max_error_m: f64, seconds: f64, note: Option<String>) -> StageReport {
        StageReport::fit(name, self.du, &self.ku, self.dv, &self.kv, max_error_m, seconds, note)
    }
}

/// What the stages share: the data and its node parameters, the options, the per-point error budget
/// (the accumulated bounds after a removal, the actual vertical errors after a fit) and the report so
/// far.
struct Fit<'a> {
    grid: &'a GridCloud,
    /// [`check_heights`] of the grid (`None`: every node is data, check against `grid.z`).
    zc: Option<Vec<f64>>,
    opts: &'a FitOptions,
    ubar: Vec<f64>,
    vbar: Vec<f64>,
    err: Vec<f64>,
    timings: Timings,
    stages: Vec<StageReport>,
    insertion: Option<insertion::InsertionStats>,
    verified: Option<spend::SpendStats>,
    /// Whether knot lines were exchanged at the cap (the guarantee then counts as at the cap).
    exchanged: bool,
    /// The net (and its errors) before a knot placement handed to the guarantee with points above E.
    pre_placement: Option<(Net, Vec<f64>)>,
    /// Points above E on Algorithm 3's net when the guarantee was left for the grown net (more
    /// than [`GUARANTEE_MAX_POINTS_AT_CAP`] of them, with room to grow).
    deferred: Option<usize>,
    /// Set when Algorithm 3's net is kept after a deferral: its guarantee then runs.
    defer_done: bool,
    notes: Vec<String>,
}

/// The point inversion of every data point, summarised for the report.
struct InversionSummary {
    mse: Option<f64>,
    max_distance: Option<f64>,
    not_converged: usize,
    mean_iterations: f64,
    histogram: Vec<HistogramBin>,
}

/// Fits a NURBS surface to a gridded height field with Algorithm 3 (see the module docs).
pub fn fit_grid(grid: &GridCloud, opts: &FitOptions) -> Result<(NurbsSurface, FitReport)> {
    let t_all = Instant::now();
    check_inputs(grid, opts)?;
    let mut fit = Fit::new(grid, opts);
    let initial_sizes = [grid.nx + 2, grid.ny + 2];
    // `adaptive`: the single patch first, when it meets E nothing smaller exists (one fit, stopped at
    // the first point above E when it does not).
    let single = if opts.method == FitMethod::Adaptive && opts.verified_removal_max_refits > 0 {
        fit.single_patch()?
    } else {
        None
    };
    let (mut net, mut placement) = match single {
        Some(net) => (net, None),
        None => {
            let (net, removed_last) = match opts.method {
                FitMethod::Paper => {
                    let net = fit.interpolate()?;
                    fit.remove_and_elevate(net)?
                }
                FitMethod::Adaptive => {
                    let net = fit.interpolate()?;
                    match fit.remove_and_elevate_strict(net)? {
                        Some(r) => r,
                        None => (fit.grow()?, 1),
                    }
                }
            };
            let (mut net, mut placement) = fit.final_passes(net, removed_last)?;
            let ctrl = net.n_u() * net.n_v();
            if fit.insertion.is_none() && ctrl > fit.max_ctrl() {
                fit.notes.push(format!(
                    "Algorithm 3 left {ctrl} control points, more than the cap of {}: the net was grown by insertion instead",
                    fit.max_ctrl()
                ));
                let grown = fit.grow()?;
                (net, placement) = fit.final_passes(grown, 1)?;
            }
            fit.spend(&mut net)?;
            (net, placement)
        }
    };
    let mut guarantee = fit.guarantee(&mut net)?;
    let unmet = |g: &Option<GuaranteeReport>| g.as_ref().map_or(0, |g| g.unmet_count);
    if let Some((pre, err)) = fit.pre_placement.take()
        && unmet(&guarantee) > 0
    {
        // The placed net was handed to the guarantee, which did not meet E: back to the net before
        // placement, within E by its own refit.
        fit.notes.push(format!(
            "knot placement after verified removal left {} points above E: the net before it is kept",
            unmet(&guarantee)
        ));
        (net, fit.err) = (pre, err);
        guarantee = fit.guarantee(&mut net)?;
    }
    let mut deferred = fit.deferred.take();
    if deferred.is_none() && guarantee.is_none() && opts.max_error_guarantee && opts.method == FitMethod::Adaptive {
        // The guarantee was skipped (more than GUARANTEE_MAX_POINTS_AT_CAP points above E at the
        // cap): the net's own points above E count, so that the grown net is still tried.
        let above = net.vertical_abs(grid, &fit.ubar, &fit.vbar)?.iter().filter(|&&e| e > opts.tolerance_m).count();
        deferred = (above > 0).then_some(above);
    }
    if opts.method == FitMethod::Adaptive && fit.insertion.is_none() && deferred.unwrap_or(unmet(&guarantee)) > 0 {
        // Algorithm 3's net misses E somewhere (the cap kept the guarantee from inserting knots):
        // try the grown net too and keep the one that misses E at fewer points.
        let (err, exchanged) = (fit.err.clone(), fit.exchanged);
        let grown = fit.grow()?;
        let (mut net2, placement2) = fit.final_passes(grown, 1)?;
        let verified = fit.verified.take();
        fit.spend(&mut net2)?;
        let guarantee2 = fit.guarantee(&mut net2)?;
        // a guarantee skipped on the grown net (at its cap) met nothing: its points above E count
        let b = match &guarantee2 {
            Some(g) => g.unmet_count,
            None => fit.err.iter().filter(|&&e| e > opts.tolerance_m).count(),
        };
        let a = deferred.unwrap_or(unmet(&guarantee));
        if b < a || (b == a && net2.n_u() * net2.n_v() < net.n_u() * net.n_v()) {
            fit.notes
                .push(format!("Algorithm 3's net left {a} points above E, the grown one {b}: the grown one is kept"));
            (net, placement, guarantee) = (net2, placement2, guarantee2);
        } else {
            fit.notes
                .push(format!("Algorithm 3's net left {a} points above E, the grown one {b}: Algorithm 3's is kept"));
            fit.insertion = None;
            fit.verified = verified;
            (fit.err, fit.exchanged) = (err, exchanged);
            if deferred.is_some() {
                // the guarantee left for the grown net: on Algorithm 3's after all
                fit.defer_done = true;
                guarantee = fit.guarantee(&mut net)?;
            }
        }
    }
    if opts.method == FitMethod::Adaptive && opts.max_error_guarantee && fit.last_resorts(&mut net, &mut guarantee)? {
        // the knot placement reported was of a net no longer kept
        placement = None;
    }
    let surface =
        NurbsSurface::from_heights(net.du, net.dv, net.ku.clone(), net.kv.clone(), net.cz.clone(), grid.extent())?;
    fit.timings.fit = t_all.elapsed().as_secs_f64();
    let report = fit.report(&surface, &net, initial_sizes, guarantee, placement, t_all)?;
    Ok((surface, report))
}

/// The knot vector of a single patch of degree `p`: no interior knot.
fn patch_knots(p: usize) -> Vec<f64> {
    [vec![0.0; p + 1], vec![1.0; p + 1]].concat()
}

/// Valid options, a valid grid, and at least degree + 1 points in each direction.
fn check_inputs(grid: &GridCloud, opts: &FitOptions) -> Result<()> {
    opts.validate()?;
    grid.validate()?;
    let (p, q) = (opts.degree_u, opts.degree_v);
    let data = grid.known_count();
    if data < (p + 1) * (q + 1) {
        let src = if grid.source.is_empty() { String::new() } else { format!("{}: ", grid.source) };
        return Err(Error::input(
            "grid",
            format!(
                "{src}{data} of the grid's {} nodes are data (the rest are filled voids), fewer than the {} a \
                 surface of degrees {p} × {q} needs: choose a window with data, a finer read.cell_m, or a larger \
                 read.max_edge_m",
                grid.len(),
                (p + 1) * (q + 1)
            ),
        ));
    }
    if grid.nx < p + 1 || grid.ny < q + 1 {
        let src = if grid.source.is_empty() { String::new() } else { format!("{}: ", grid.source) };
        return Err(Error::input(
            "grid",
            format!(
                "{src}the terrain grid is {} × {} points, fewer than degree + 1 = {} × {} in some direction: a strip \
                 this narrow needs lower degrees (`--degree P,Q` or fit.degree_u / fit.degree_v, e.g. 2 or 1) or \
                 more source data across it (a wider window; a smaller read.cell_m only interpolates)",
                grid.nx,
                grid.ny,
                p + 1,
                q + 1
            ),
        ));
    }
    Ok(())
}

impl<'a> Fit<'a> {
    fn new(grid: &'a GridCloud, opts: &'a FitOptions) -> Self {
        Fit {
            grid,
            zc: check_heights(grid),
            opts,
            ubar: node_params(grid.nx),
            vbar: node_params(grid.ny),
            err: Vec::new(),
            timings: Timings::default(),
            stages: Vec::new(),
            insertion: None,
            verified: None,
            exchanged: false,
            pre_placement: None,
            deferred: None,
            defer_done: false,
            notes: Vec::new(),
        }
    }

    /// The largest net the options allow: `max_control_share` of the data points, but at least the
    /// single patch of degree p × q (`usize::MAX` for the paper's method).
    fn max_ctrl(&self) -> usize {
        match self.opts.method {
            FitMethod::Paper => usize::MAX,
            // Never below the single patch of degree p × q, the smallest net there is.
            FitMethod::Adaptive => ((self.opts.max_control_share * self.grid.known_count() as f64).floor() as usize)
                .max((self.opts.degree_u + 1) * (self.opts.degree_v + 1)),
        }
    }

    /// `adaptive`, beyond the paper: the single patch of degree p × q (no interior knot, the smallest
    /// net there is) when its least-squares fit is within E at every data point; `None` otherwise, after
    /// one fit whose errors stop at the first point above E (autzen at E = 5 m ends there anyway, after
    /// Algorithm 3 and the removal that spends the bound).
    fn single_patch(&mut self) -> Result<Option<Net>> {
        let grid = self.grid;
        let (du, dv) = (self.opts.degree_u, self.opts.degree_v);
        let t = Instant::now();
        let (ku, kv) = (patch_knots(du), patch_knots(dv));
        let Ok(cz) = lsq::fit_surface(&grid.z, &self.ubar, &self.vbar, du, &ku, dv, &kv) else {
            return Ok(None);
        };
        let within = super::surface::grid_heights(
            du,
            &ku,
            dv,
            &kv,
            &cz,
            &self.ubar,
            &self.vbar,
            Some((self.zc.as_deref().unwrap_or(&grid.z), self.opts.tolerance_m)),
        );
        let secs = t.elapsed().as_secs_f64();
        self.timings.least_squares += secs;
        let Some(s) = within else {
            return Ok(None);
        };
        self.err = abs_errors(&s, &grid.z, grid.known.as_deref());
        let net = Net { du, ku, dv, kv, cz };
        let note = "within E at every data point: the smallest net there is".to_string();
        self.stages.push(net.stage("single patch".into(), max_of(&self.err), secs, Some(note)));
        Ok(Some(net))
    }

    /// `adaptive`, when the net kept misses E somewhere: two more candidates, each replacing the
    /// net kept only when no worse in points above E and in max error and better in one (or as good,
    /// with fewer control points). Returns whether one did; the report's stages and notes then
    /// describe it, and a rejected one leaves only a note.
    /// - The net grown until every point is within E (or the cap), and then the guarantee, when
    ///   growth so far stopped with points above E left to the guarantee, or never ran. A guarantee
    ///   that cannot meet a few points on a small net (its QP only inserts knots near them for a few
    ///   rounds) otherwise left one 50 m spike at 48.7 m with E = 5 m, where E = 2 m met it.
    /// - The single patch of degree p × q by least squares, the smallest net there is, and then the
    ///   guarantee: on noise of ±5 m at E = 5 m, the net at the cap left 503 points above E where a
    ///   constant meets E.
    fn last_resorts(&mut self, net: &mut Net, guarantee: &mut Option<GuaranteeReport>) -> Result<bool> {
        let tol = self.opts.tolerance_m;
        let (grid, ubar, vbar) = (self.grid, self.ubar.clone(), self.vbar.clone());
        let score = |n: &Net| -> Result<(usize, f64, usize)> {
            let e = n.vertical_abs(grid, &ubar, &vbar)?;
            Ok((e.iter().filter(|&&x| x > tol).count(), max_of(&e), n.n_u() * n.n_v()))
        };
        // a candidate replaces the net kept only if it is no worse in points above E and in max
        // error, and better in one of them (or as good in both, with fewer control points)
        let better = |a: (usize, f64, usize), b: (usize, f64, usize)| {
            a.0 <= b.0 && a.1 <= b.1 && (a.0 < b.0 || a.1 < b.1 || a.2 < b.2)
        };
        let mut best = score(net)?;
        if best.0 == 0 {
            return Ok(false);
        }
        let mut replaced = false;
        // what a rejected candidate must not leave behind for the report (the time it took stays
        // in the timings: it was spent)
        let saved = |f: &Self| (f.insertion.clone(), f.err.clone(), f.stages.len(), f.notes.len());
        if self.insertion.as_ref().is_none_or(|s| s.stopped_at_share) {
            let before = saved(self);
            let mut grown = self.grow_until(0.0, "grow until within E (last resort)")?;
            let g = self.guarantee(&mut grown)?;
            let s = score(&grown)?;
            self.stages.truncate(before.2);
            self.notes.truncate(before.3);
            if better(s, best) {
                self.stages.push(grown.stage(
                    "grow until within E (last resort)".into(),
                    s.1,
                    0.0,
                    Some(format!("{} points above E, max error {:.3} m, after the guarantee", s.0, s.1)),
                ));
                self.notes.push(format!(
                    "the net kept left {} points above E (max {:.3} m); the net grown until within E, {} ({:.3} m, {} \
                     control points): the latter is kept",
                    best.0, best.1, s.0, s.1, s.2
                ));
                (*net, *guarantee, best) = (grown, g, s);
                self.verified = None;
                replaced = true;
            } else {
                (self.insertion, self.err) = (before.0, before.1);
                self.notes.push(format!(
                    "the net grown until within E, tried as a last resort, left {} points above E (max {:.3} m): \
                     not kept",
                    s.0, s.1
                ));
            }
        }
        if best.0 > 0 {
            let (du, dv) = (self.opts.degree_u, self.opts.degree_v);
            let (ku, kv) = (patch_knots(du), patch_knots(dv));
            if let Ok(cz) = lsq::fit_surface(&grid.z, &ubar, &vbar, du, &ku, dv, &kv) {
                let before = saved(self);
                let mut patch = Net { du, ku, dv, kv, cz };
                // with the guarantee, whose QP may meet E on it (a constant meets ±5 m noise at E = 5)
                self.err = patch.vertical_abs(grid, &ubar, &vbar)?;
                let above = self.err.iter().filter(|&&x| x > tol).count();
                // (its QP over more points than this takes its whole time limit for little)
                let g = if above <= GUARANTEE_MAX_POINTS_AT_CAP { self.guarantee(&mut patch)? } else { None };
                let s = score(&patch)?;
                self.stages.truncate(before.2);
                self.notes.truncate(before.3);
                if better(s, best) {
                    self.stages.push(patch.stage(
                        "single patch (last resort)".into(),
                        s.1,
                        0.0,
                        Some(format!("{} points above E, max error {:.3} m, after the guarantee", s.0, s.1)),
                    ));
                    self.notes.push(format!(
                        "the net kept left {} points above E (max {:.3} m); the single patch of degree {du} × {dv} \
                         with the guarantee, {} ({:.3} m, {} control points): the latter is kept",
                        best.0, best.1, s.0, s.1, s.2
                    ));
                    (*net, *guarantee) = (patch, g);
                    (self.verified, self.insertion) = (None, None);
                    replaced = true;
                } else {
                    (self.insertion, self.err) = (before.0, before.1);
                }
            }
        }
        Ok(replaced)
    }

    /// `adaptive`, steps 1–2: the net grown by knot insertion at the target degree ([`insertion`]).
    fn grow(&mut self) -> Result<Net> {
        self.grow_until(insertion::STOP_SHARE, "grow by insertion")
    }

    /// [`Self::grow`], stopping when at most `stop_share` of the points are above E.
    fn grow_until(&mut self, stop_share: f64, name: &str) -> Result<Net> {
        let grid = self.grid;
        let (du, dv) = (self.opts.degree_u, self.opts.degree_v);
        let t = Instant::now();
        let max_ctrl = self.max_ctrl();
        let eval = |ku: &[f64], kv: &[f64], cz: &[f64]| {
            Net { du, ku: ku.to_vec(), dv, kv: kv.to_vec(), cz: cz.to_vec() }.vertical_abs(grid, &self.ubar, &self.vbar)
        };
        let g = insertion::grow(
            &grid.z,
            &self.ubar,
            &self.vbar,
            du,
            dv,
            self.opts.tolerance_m,
            max_ctrl,
            stop_share,
            grid.known_count(),
            eval,
        )?;
        let net = Net { du, ku: g.ku, dv, kv: g.kv, cz: g.cz };
        self.err = g.err;
        let secs = t.elapsed().as_secs_f64();
        self.timings.knot_insertion += secs;
        let st = &g.stats;
        let backed = if st.backed_off > 0 {
            format!(", {} rounds partly taken back (knots not determinable)", st.backed_off)
        } else {
            String::new()
        };
        let note = format!(
            "{} rounds, {}/{} knots inserted{backed}, max error {:.3} m; stopped: {}",
            st.rounds, st.inserted[0], st.inserted[1], st.max_error_m, st.stop
        );
        self.stages.push(net.stage(name.into(), max_of(&self.err), secs, Some(note)));
        self.insertion = Some(g.stats);
        Ok(net)
    }

    /// Step 1: degree-1 interpolation, every data point a control point (eq. 10).
    fn interpolate(&mut self) -> Result<Net> {
        let grid = self.grid;
        let (nx, ny) = (grid.nx, grid.ny);
        let t = Instant::now();
        let ku = KnotVector::clamped(1, &self.ubar[1..nx - 1], 0.0, 1.0)?.knots().to_vec();
        let kv = KnotVector::clamped(1, &self.vbar[1..ny - 1], 0.0, 1.0)?.knots().to_vec();
        let net = Net { du: 1, ku, dv: 1, kv, cz: grid.z.clone() };
        self.err = vec![0.0; grid.len()];
        self.timings.interpolation = t.elapsed().as_secs_f64();
        self.stages.push(StageReport {
            name: "interpolate degree 1".into(),
            degree_u: 1,
            degree_v: 1,
            knots_u: net.ku.len(),
            knots_v: net.kv.len(),
            control_u: nx,
            control_v: ny,
            removed: [0; 2],
            flagged: [0; 2],
            key_evaluations: 0,
            max_error_m: 0.0,
            seconds: self.timings.interpolation,
            note: None,
        });
        Ok(net)
    }

    /// Knot removal with Tiller's bound in both directions (Algorithm 1), spending the error budget.
    fn remove(&mut self, net: Net, name: String) -> (Net, RemovalStats) {
        let t = Instant::now();
        let Net { du, ku, dv, kv, cz } = net;
        let tol = self.opts.tolerance_m;
        let mut rm = removal::Removal::new(du, ku, dv, kv, cz, &self.ubar, &self.vbar, &mut self.err, tol);
        if self.opts.refresh_errors {
            rm = rm.with_data(&self.grid.z);
        }
        rm.run();
        let (ku, kv, cz, st) = rm.into_net();
        let secs = t.elapsed().as_secs_f64();
        self.timings.knot_removal += secs;
        self.stages.push(StageReport {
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
            max_error_m: max_of(&self.err),
            seconds: secs,
            note: None,
        });
        (Net { du, ku, dv, kv, cz }, st)
    }

    /// `adaptive`: step 2 as in [`Self::remove_and_elevate`], but `None` as soon as a refit after
    /// elevation is not determinable, neither on the elevated knots nor on simple knots (the net is
    /// then grown by insertion instead: the elevated surface is never kept).
    fn remove_and_elevate_strict(&mut self, mut net: Net) -> Result<Option<(Net, usize)>> {
        let deg_max = self.opts.degree_u.max(self.opts.degree_v);
        for deg in 1..=deg_max {
            let st;
            (net, st) = self.remove(net, format!("remove knots (deg {deg})"));
            if deg == deg_max {
                return Ok(Some((net, st.removed[0] + st.removed[1])));
            }
            let n = net.n_u() * net.n_v();
            if deg == 1 && n > self.max_ctrl() {
                // Elevation keeps or adds lines, and Tiller removal at degree 2 and 3 takes out
                // only a few (real terrain: 0–11 knots), so the degree-3 net would end above the
                // cap too and be replaced by the grown one: grow it now.
                self.notes.push(format!(
                    "the degree-1 removal left {n} control points, more than the cap of {}: \
                     the net was grown by insertion instead",
                    self.max_ctrl()
                ));
                return Ok(None);
            }
            net = self.elevate(net);
            if !self.refit_elevated(&mut net, true)? {
                let n = net.n_u() * net.n_v();
                self.notes.push(format!(
                    "the refit on elevated knots (degree {}×{}, {n} control points) is not determinable: \
                     the net was grown by insertion instead",
                    net.du, net.dv
                ));
                return Ok(None);
            }
        }
        Ok(Some((net, 0)))
    }

    /// Step 2: for each degree up to the target, knot removal, then degree elevation and a refit;
    /// ends with the removal at the final degree. Returns the net and the knots that removal removed.
    fn remove_and_elevate(&mut self, mut net: Net) -> Result<(Net, usize)> {
        let deg_max = self.opts.degree_u.max(self.opts.degree_v);
        let mut removed_last = 0;
        for deg in 1..=deg_max {
            let st;
            (net, st) = self.remove(net, format!("remove knots (deg {deg})"));
            removed_last = st.removed[0] + st.removed[1];
            if deg == deg_max {
                break;
            }
            net = self.elevate(net);
            self.refit_elevated(&mut net, false)?;
        }
        Ok((net, removed_last))
    }

    /// Degree elevation (A5.9/A5.10) of the directions still below their target.
    fn elevate(&mut self, net: Net) -> Net {
        let t = Instant::now();
        let (tu, tv) = (usize::from(net.du < self.opts.degree_u), usize::from(net.dv < self.opts.degree_v));
        let (ku, kv, cz) = elevate::elevate_surface(net.du, &net.ku, net.dv, &net.kv, &net.cz, tu, tv);
        let net = Net { du: net.du + tu, ku, dv: net.dv + tv, kv, cz };
        self.timings.degree_elevation += t.elapsed().as_secs_f64();
        net
    }

    /// Least-squares refit on the elevated knot vectors (eqs 15–17), then the errors; when those are
    /// not determinable, on the same breakpoints with simple knots. Returns whether either refit was
    /// determinable; when neither was, the elevated surface is kept, unless `strict`, which leaves the
    /// net as elevated for the caller to replace.
    fn refit_elevated(&mut self, net: &mut Net, strict: bool) -> Result<bool> {
        let grid = self.grid;
        let t = Instant::now();
        let mut determinable = true;
        let note = match lsq::fit_surface(&grid.z, &self.ubar, &self.vbar, net.du, &net.ku, net.dv, &net.kv) {
            Ok(cz) => {
                net.cz = cz;
                self.err = net.vertical_abs(grid, &self.ubar, &self.vbar)?;
                None
            }
            Err(e) => {
                // The elevated knots (every multiplicity + 1) carry more control points than the data
                // determine. Refit on the same breakpoints with simple knots; if even that fails, keep
                // the elevated surface, which is the removed one exactly.
                let (su, sv) = (simple_knots(&net.ku, net.du), simple_knots(&net.kv, net.dv));
                match lsq::fit_surface(&grid.z, &self.ubar, &self.vbar, net.du, &su, net.dv, &sv) {
                    Ok(cz) => {
                        (net.ku, net.kv, net.cz) = (su, sv, cz);
                        self.err = net.vertical_abs(grid, &self.ubar, &self.vbar)?;
                        Some(format!("elevated knots not determinable ({e}); refit with simple knots"))
                    }
                    Err(e2) if strict => {
                        determinable = false;
                        Some(format!("elevated knots not determinable: {e}; simple knots: {e2}"))
                    }
                    Err(e2) => {
                        // Actual errors of the kept surface replace the accumulated bounds (the
                        // paper's "update the error" after every fit).
                        self.err = net.vertical_abs(grid, &self.ubar, &self.vbar)?;
                        Some(format!("refit skipped, elevated surface kept: {e}; simple knots: {e2}"))
                    }
                }
            }
        };
        let secs = t.elapsed().as_secs_f64();
        self.timings.least_squares += secs;
        let name = format!("elevate + fit (deg {}×{})", net.du, net.dv);
        self.stages.push(net.stage(name, max_of(&self.err), secs, note));
        Ok(determinable)
    }

    /// Step 3: final fit with the reduced knot vectors, then a last removal (Algorithm 3's tail),
    /// repeated `extra_final_passes` more times while the removal still removes knots; then knot
    /// placement once and the passes again. Returns the net and what placement did.
    fn final_passes(&mut self, mut net: Net, mut removed_last: usize) -> Result<(Net, Option<PlacementStats>)> {
        let mut pass = 0;
        let mut placed = self.opts.knot_placement_sweeps == 0;
        let mut placement = None;
        loop {
            if removed_last == 0 || pass > self.opts.extra_final_passes {
                if placed {
                    break;
                }
                placed = true;
                let dense;
                (dense, placement) = self.place_knots(&mut net);
                if dense {
                    break;
                }
                pass = 0;
            }
            pass += 1;
            let suffix = if pass > 1 { format!(" {pass}") } else { String::new() };
            if !self.final_fit(&mut net, &suffix)? {
                break;
            }
            let st;
            (net, st) = self.remove(net, format!("final removal{suffix}"));
            removed_last = st.removed[0] + st.removed[1];
        }
        Ok((net, placement))
    }

    /// Beyond the paper: move the knots ([`placement`]), so that the fit and removal can run again; not
    /// for a near-interpolant (more than one control point per [`PLACEMENT_MAX_DENSITY`] data), where
    /// there is little residual to lower and every candidate costs a solve over the whole large net.
    /// Returns whether the net was too dense, and what placement did when it ran.
    fn place_knots(&mut self, net: &mut Net) -> (bool, Option<PlacementStats>) {
        let grid = self.grid;
        let ctrl = net.n_u() * net.n_v();
        let dense = ctrl * PLACEMENT_MAX_DENSITY > grid.len();
        let t = Instant::now();
        let mut stats = None;
        let note = if dense {
            format!("skipped: {ctrl} control points for {} data, more than 1 in {PLACEMENT_MAX_DENSITY}", grid.len())
        } else {
            let sweeps = self.opts.knot_placement_sweeps;
            match placement::optimise(&grid.z, &self.ubar, &self.vbar, net.du, &mut net.ku, net.dv, &mut net.kv, sweeps)
            {
                Ok(st) => {
                    let note = format!(
                        "{} sweeps, {}/{} knots moved, {} candidates, residual {:.1} → {:.1} m²",
                        st.sweeps, st.moves[0], st.moves[1], st.evaluations, st.rss_before, st.rss_after
                    );
                    stats = Some(st);
                    note
                }
                Err(e) => format!("skipped: {e}"),
            }
        };
        let secs = t.elapsed().as_secs_f64();
        self.timings.knot_placement += secs;
        self.stages.push(net.stage("place knots".into(), max_of(&self.err), secs, Some(note)));
        (dense, stats)
    }

    /// A least-squares fit on the net's knots and the actual errors after it; `false` (net unchanged)
    /// when the fit fails.
    fn final_fit(&mut self, net: &mut Net, suffix: &str) -> Result<bool> {
        let grid = self.grid;
        let t = Instant::now();
        let fitted = lsq::fit_surface(&grid.z, &self.ubar, &self.vbar, net.du, &net.ku, net.dv, &net.kv);
        let ok = fitted.is_ok();
        let note = match fitted {
            Ok(cz) => {
                net.cz = cz;
                self.err = net.vertical_abs(grid, &self.ubar, &self.vbar)?;
                None
            }
            Err(e) => Some(format!("final fit skipped: {e}")),
        };
        let secs = t.elapsed().as_secs_f64();
        self.timings.least_squares += secs;
        self.stages.push(net.stage(format!("final fit{suffix}"), max_of(&self.err), secs, note));
        Ok(ok)
    }

    /// `adaptive`, beyond the paper: removal that spends the bound, and, when points are still above E,
    /// knot lines moved to them ([`spend`]). The net is replaced only by a refit whose errors against
    /// every data point keep the bound (see [`spend::spend`]); `self.err` becomes its actual errors.
    fn spend(&mut self, net: &mut Net) -> Result<()> {
        let refits = self.opts.verified_removal_max_refits;
        if self.opts.method != FitMethod::Adaptive || refits == 0 {
            return Ok(());
        }
        let t = Instant::now();
        let (grid, tol, max_ctrl) = (self.grid, self.opts.tolerance_m, self.max_ctrl());
        let (du, dv) = (net.du, net.dv);
        // At the cap (no room for a line either way) the guarantee cannot insert knots: move lines.
        let full = (net.n_u() + 1) * net.n_v() > max_ctrl && net.n_u() * (net.n_v() + 1) > max_ctrl;
        let budget = refits.min(VERIFIED_REMOVAL_WORK_POINTS / grid.len());
        let run = budget >= VERIFIED_REMOVAL_MIN_REFITS.min(refits);
        let skipped = format!(
            "skipped: {budget} refits of {} points within {VERIFIED_REMOVAL_WORK_POINTS} point evaluations, \
             fewer than {}",
            grid.len(),
            VERIFIED_REMOVAL_MIN_REFITS.min(refits)
        );
        if !run && !full {
            self.notes.push(format!("verified removal {skipped}"));
            return Ok(());
        }
        let err = net.vertical_abs(grid, &self.ubar, &self.vbar)?;
        let n0 = net.n_u() * net.n_v();
        let mut st = spend::SpendStats {
            control_before: n0,
            violators_before: err.iter().filter(|&&e| e > tol).count(),
            max_error_before_m: max_of(&err),
            ..Default::default()
        };
        let mut lines = spend::Lines { ku: net.ku.clone(), kv: net.kv.clone(), cz: net.cz.clone(), err };
        let mut pre_placement = None;
        {
            let (ubar, vbar) = (&self.ubar, &self.vbar);
            let eval = |ku: &[f64], kv: &[f64], cz: &[f64]| {
                Net { du, ku: ku.to_vec(), dv, kv: kv.to_vec(), cz: cz.to_vec() }.vertical_abs(grid, ubar, vbar)
            };
            let d = spend::Data {
                z: &grid.z,
                zc: self.zc.as_deref().unwrap_or(&grid.z),
                known: grid.known.as_deref(),
                ubar,
                vbar,
                pu: du,
                pv: dv,
                tol,
                eval,
                lsq: lsq::GridLsq::new(&grid.z, ubar, vbar),
                hot_refusals: Default::default(),
            };
            // The exchange goes on with the batch size the removal ended with.
            let mut batch = 0;
            if run {
                spend::spend(&d, &mut lines, budget, &mut st, &mut batch)?;
            } else {
                st.stop = skipped;
            }
            if full && lines.err.iter().any(|&e| e > tol) {
                self.exchanged = true;
                spend::exchange(&d, &mut lines, max_ctrl, refits, &mut st, &mut batch)?;
            }
            let sweeps = self.opts.knot_placement_sweeps;
            let ctrl = (lines.ku.len() - du - 1) * (lines.kv.len() - dv - 1);
            if run && sweeps > 0 && ctrl * PLACEMENT_MAX_DENSITY <= grid.len() && ctrl < n0 {
                let pre = Net { du, ku: lines.ku.clone(), dv, kv: lines.kv.clone(), cz: lines.cz.clone() };
                let pre_err = lines.err.clone();
                spend::place_and_spend(&d, &mut lines, sweeps, budget, &mut st)?;
                if st.placed_for_guarantee > 0 {
                    pre_placement = Some((pre, pre_err));
                }
            }
            st.row_fits_kept = d.lsq.hits.get();
            st.refused_at_hot_points = d.hot_refusals.get();
        }
        (net.ku, net.kv, net.cz) = (lines.ku, lines.kv, lines.cz);
        self.err = lines.err;
        self.pre_placement = pre_placement;
        st.control_after = net.n_u() * net.n_v();
        st.violators_after = self.err.iter().filter(|&&e| e > tol).count();
        st.max_error_after_m = max_of(&self.err);
        let secs = t.elapsed().as_secs_f64();
        self.timings.verified_removal += secs;
        let note = format!(
            "{} → {} control points: {}/{} lines removed, {}/{} merged, {}/{} inserted, {} refused, {} refits ({:.3} s, {} on kept row fits, {} refused at the points nearest E), \
             {} scorings ({:.3} s), knot placement {} ({} points above E left to the guarantee); above E {} → {}, max error {:.3} → {:.3} m; stopped: {}",
            st.control_before,
            st.control_after,
            st.removed[0],
            st.removed[1],
            st.merged[0],
            st.merged[1],
            st.inserted[0],
            st.inserted[1],
            st.refused,
            st.refits,
            st.refit_seconds,
            st.row_fits_kept,
            st.refused_at_hot_points,
            st.scorings,
            st.scoring_seconds,
            if st.placed { "kept" } else { "not kept" },
            st.placed_for_guarantee,
            st.violators_before,
            st.violators_after,
            st.max_error_before_m,
            st.max_error_after_m,
            st.stop
        );
        self.stages.push(net.stage("verified removal".into(), st.max_error_after_m, secs, Some(note)));
        self.verified = Some(st);
        Ok(())
    }

    /// Step 4, beyond the paper: the max-error guarantee ([`guarantee`]), when the options ask for it.
    fn guarantee(&mut self, net: &mut Net) -> Result<Option<GuaranteeReport>> {
        if !self.opts.max_error_guarantee {
            return Ok(None);
        }
        let above = self.err.iter().filter(|&&e| e > self.opts.tolerance_m).count();
        let full = (net.n_u() + 1) * net.n_v() > self.max_ctrl() && net.n_u() * (net.n_v() + 1) > self.max_ctrl();
        // Growth that ended with points above E, not at its stop share: one direction at the cap, no
        // interval left to split, knots not determinable.
        let stuck = self.insertion.as_ref().filter(|s| s.cannot_grow && s.violators > 0);
        if self.opts.method == FitMethod::Adaptive
            && (full || self.exchanged || stuck.is_some())
            && above > GUARANTEE_MAX_POINTS_AT_CAP
        {
            // No knot can be inserted, or growth could not refine the net further: the guarantee's
            // local QP over this many points takes its whole time limit to change next to nothing
            // (Point Loma at E = 0.5 m: 1077 points above E before and after, 13 s; the Death Valley
            // range front at 100 m, E = 1 m: 8,266 points above E, 10 s, a net not kept).
            let why = match stuck {
                Some(st) if !full && !self.exchanged => {
                    format!("on a net that growth could not refine further (stopped: {})", st.stop)
                }
                _ => "with the net at the cap".to_string(),
            };
            self.notes.push(format!(
                "guarantee skipped: {above} points above E {why}, more than {GUARANTEE_MAX_POINTS_AT_CAP}"
            ));
            return Ok(None);
        }
        if self.opts.method == FitMethod::Adaptive
            && self.insertion.is_none()
            && self.deferred.is_none()
            && !self.defer_done
            && above > GUARANTEE_MAX_POINTS_AT_CAP
        {
            // Algorithm 3's net this far from E, with room to grow: the grown net is tried first
            // (an SRTM tile at 3″ resampled to 30 m, E = 2 m: 1,361 points above E, which the
            // guarantee's QP took its whole 10 s to leave at 184, against 0.03 s for the grown
            // net, within E after one round), and Algorithm 3's gets the guarantee only if kept.
            self.notes.push(format!(
                "guarantee deferred: {above} points above E on Algorithm 3's net, more than \
                 {GUARANTEE_MAX_POINTS_AT_CAP}: the grown net is tried first"
            ));
            self.deferred = Some(above);
            return Ok(None);
        }
        let t = Instant::now();
        let before = (self.opts.method == FitMethod::Adaptive).then(|| net.clone());
        let g = guarantee::enforce(
            self.grid,
            net.du,
            &mut net.ku,
            net.dv,
            &mut net.kv,
            &mut net.cz,
            &self.ubar,
            &self.vbar,
            self.opts.tolerance_m,
            self.opts.guarantee_max_rounds,
            self.opts.guarantee_insertion_rounds,
            self.max_ctrl(),
            self.opts.guarantee_time_limit_s.map(|s| t + std::time::Duration::from_secs_f64(s.min(1e9))),
        )?;
        self.timings.guarantee += t.elapsed().as_secs_f64();
        if let Some(b) = before
            && g.unmet_count > 0
            && (g.max_error_after_m > g.max_error_before_m || g.unmet_count > g.violators_before)
        {
            // Points it could not meet, and more of them or a larger max error than before: keep the
            // net it started from.
            self.notes.push(format!(
                "the guarantee left {} points above E (max error {:.3} m), against {} ({:.3} m) before it: \
                 the net before the guarantee is kept",
                g.unmet_count, g.max_error_after_m, g.violators_before, g.max_error_before_m
            ));
            *net = b;
            // the report describes the net kept: the one before the guarantee
            let mut g = g;
            g.reverted = true;
            g.unmet_count = g.violators_before;
            g.max_error_after_m = g.max_error_before_m;
            g.unmet.clear();
            return Ok(Some(g));
        }
        Ok(Some(g))
    }

    /// Step 5: the report on the finished `surface`, made from `net`.
    fn report(
        mut self,
        surface: &NurbsSurface,
        net: &Net,
        initial_sizes: [usize; 2],
        guarantee: Option<GuaranteeReport>,
        placement: Option<PlacementStats>,
        t_all: Instant,
    ) -> Result<FitReport> {
        let (grid, tol) = (self.grid, self.opts.tolerance_m);
        let (du, ku, dv, kv) = (net.du, &net.ku, net.dv, &net.kv);
        let signed = error_grid(surface, grid);
        // Errors at the data points only: a filled node is not data (its error counts as 0 in
        // `abs`, and neither in the RMSE nor in the histogram).
        let known = grid.known_count();
        let n = known as f64;
        let rmse_vertical =
            ((0..grid.len()).filter(|&k| grid.is_known(k)).map(|k| signed[k] * signed[k]).sum::<f64>() / n).sqrt();
        let abs: Vec<f64> = (0..grid.len()).map(|k| if grid.is_known(k) { signed[k].abs() } else { 0.0 }).collect();
        let max_error = max_of(&abs);
        let (unmet_count, unmet_points) = unmet_points(grid, &abs, tol);
        let abs_known: Vec<f64> = (0..grid.len()).filter(|&k| grid.is_known(k)).map(|k| abs[k]).collect();
        let (rmse_truth, max_error_truth) = truth_errors(grid, &signed);
        let cap = self.max_ctrl();
        let control_cap = (cap != usize::MAX).then_some(cap);
        let mut notes = std::mem::take(&mut self.notes);
        if let Some(c) = control_cap
            && unmet_count > 0
            && self.opts.max_error_guarantee
        {
            // (also when the guarantee was skipped at the cap)
            notes.push(format!(
                "E = {tol} m is not met at {unmet_count} points within the cap of {c} control points \
                 ({} of {} data points): this is the best bounded fit found (of the nets tried, none with \
                 fewer points above E and a smaller max error), not a proven best",
                self.opts.max_control_share, known
            ));
        }
        let t = Instant::now();
        let inv = self.inversion_summary(surface);
        self.timings.inversion = t.elapsed().as_secs_f64();
        self.timings.total = t_all.elapsed().as_secs_f64();
        Ok(FitReport {
            source: grid.source.clone(),
            points: known,
            filled_nodes: grid.len() - known,
            grid: [grid.nx, grid.ny],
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
            mse_inversion: inv.mse,
            max_inversion_distance: inv.max_distance,
            inversion_not_converged: inv.not_converged,
            inversion_mean_iterations: inv.mean_iterations,
            rmse_vertical,
            rmse_truth,
            max_error_truth,
            max_error,
            share_above_tolerance: unmet_count as f64 / n,
            unmet_count,
            error_histogram: histogram(&abs_known, tol),
            inversion_histogram: inv.histogram,
            guarantee,
            placement,
            method: self.opts.method,
            insertion: self.insertion.take(),
            verified_removal: self.verified.take(),
            control_cap,
            notes,
            unmet_points,
            stages: self.stages,
            timings: self.timings,
        })
    }

    /// The paper's metric: point inversion of every data point (when the options ask for it).
    fn inversion_summary(&self, surface: &NurbsSurface) -> InversionSummary {
        if !self.opts.report_inversion {
            return InversionSummary {
                mse: None,
                max_distance: None,
                not_converged: 0,
                mean_iterations: 0.0,
                histogram: Vec::new(),
            };
        }
        let grid = self.grid;
        let n = grid.known_count() as f64;
        let pr = invert_grid(surface, grid, &self.opts.inversion());
        // the data points only (filled nodes are not data)
        let pr: Vec<_> = pr.iter().enumerate().filter(|(k, _)| grid.is_known(*k)).map(|(_, p)| p).collect();
        let d: Vec<f64> = pr.iter().map(|p| p.distance).collect();
        let mse = d.iter().map(|x| x * x).sum::<f64>() / n;
        let nc = pr.iter().filter(|p| !p.converged).count();
        let it = pr.iter().map(|p| p.iterations as f64).sum::<f64>() / n;
        InversionSummary {
            mse: Some(mse),
            max_distance: Some(max_of(&d)),
            not_converged: nc,
            mean_iterations: it,
            histogram: histogram(&d, self.opts.tolerance_m),
        }
    }
}

/// How many nodes' vertical error `abs` exceeds `tol`, and those points, worst first, at most
/// [`MAX_LISTED_UNMET`] of them.
fn unmet_points(grid: &GridCloud, abs: &[f64], tol: f64) -> (usize, Vec<UnmetPoint>) {
    let nx = grid.nx;
    let mut unmet: Vec<UnmetPoint> = abs
        .iter()
        .enumerate()
        .filter(|(_, e)| **e > tol)
        .map(|(k, &e)| {
            let (i, j) = (k % nx, k / nx);
            UnmetPoint { i, j, x: grid.x(i), y: grid.y(j), error_m: e }
        })
        .collect();
    let count = unmet.len();
    unmet.sort_by(|a, b| b.error_m.total_cmp(&a.error_m));
    unmet.truncate(MAX_LISTED_UNMET);
    (count, unmet)
}

/// RMSE and max error against the noise-free heights, when the grid has them (`signed` = S − z).
fn truth_errors(grid: &GridCloud, signed: &[f64]) -> (Option<f64>, Option<f64>) {
    match &grid.truth {
        Some(tr) => {
            let n = grid.len() as f64;
            let d: Vec<f64> = signed.iter().zip(&grid.z).zip(tr).map(|((e, z), t)| e + z - t).collect();
            (
                Some((d.iter().map(|e| e * e).sum::<f64>() / n).sqrt()),
                Some(d.iter().fold(0.0f64, |m, e| m.max(e.abs()))),
            )
        }
        None => (None, None),
    }
}
