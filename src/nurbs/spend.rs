//! Beyond the paper (issue 17): knot removal that spends the bound, and knot lines moved to where
//! the error is (the default [`super::FitMethod::Adaptive`] only).
//!
//! Tiller's bound (Algorithm 1, [`super::removal`]) adds the magnitude of every change and does not
//! refit, so it stops while the bound still has room: on the autzen DTM at E = 5 m the net keeps
//! 6 × 7 control points at a max error of 2.9 m. [`spend`] removes whole knot lines and verifies each
//! removal by the real refit instead:
//!
//! 1. every distinct interior knot of either direction is a candidate to remove, and every pair of
//!    neighbouring knots no farther apart than the direction's median gap a candidate to merge into
//!    one knot at their midpoint; each is scored by the exact least-squares residual after it
//!    ([`super::placement::line_edits`], from the data in the knot spans it touches:
//!    [`super::placement::LocalScorer`]), lowest first (ranked by L2 error);
//! 2. a batch of the best candidates (no two touching the same knot) is applied, the surface refitted
//!    (eqs 15–17) and every data point's vertical error recomputed against the raw heights; the batch
//!    is kept if no point is above E — or, for a net that already misses E somewhere, if no more
//!    points are above E than before and the max error is no larger — otherwise halved, down to a
//!    single candidate, which is then refused (the errors stop at the first point beyond E, or beyond
//!    the max error, so a refused batch costs its least squares and part of the grid);
//! 3. the candidates are scored again when the list is used up after a kept batch; it stops when no
//!    candidate is left, after [`MAX_REFUSED_IN_A_ROW`] single refusals in a row, or after the refit
//!    budget ([`super::FitOptions::verified_removal_max_refits`]).
//!
//! So the count of control points never grows and the bound is never broken: the net returned is
//! either the one given or a refit whose errors against the data are checked point by point.
//!
//! [`place_and_spend`] then moves the knots ([`super::placement`]) to lower the residual at the same
//! count, kept if its refit keeps the bound, and removes again. When no share of the move keeps it but
//! one leaves at most [`PLACEMENT_GUARANTEE_POINTS`] points above E, that net goes to the guarantee's
//! QP, and the fit goes back to the net before placement if the QP does not meet E (autzen 1 m at
//! E = 1 m: RMSE 0.103 → 0.089 m at 962 control points, one point for the QP).
//!
//! [`exchange`] moves knot lines for a net that misses E at its control cap: lines the error does not
//! need are removed ([`spend`], which frees room without adding points above E), lines are inserted
//! where the points above E are ([`super::insertion::split_round`], within the cap), and the exchange
//! is kept while it lowers the number of points above E.

use serde::Serialize;

use super::lsq;
use super::placement::{LineEdit, line_edits};
use crate::Result;

/// [`spend`] stops after this many single candidates refused in a row (those further down the list
/// cost more residual and rarely pass).
pub const MAX_REFUSED_IN_A_ROW: usize = 4;
/// The first batch holds this share of the candidates.
pub const FIRST_BATCH_SHARE: f64 = 0.25;
/// Shares of knot placement's move tried by [`place_and_spend`], in order.
pub const PLACEMENT_STEPS: [f64; 3] = [1.0, 0.5, 0.25];
/// [`place_and_spend`] hands a placed net with at most this many points above E to the guarantee.
pub const PLACEMENT_GUARANTEE_POINTS: usize = 20;
/// Rounds of [`exchange`] at most.
pub const MAX_EXCHANGE_ROUNDS: usize = 6;

/// What [`spend`] and [`exchange`] did.
#[derive(Debug, Clone, Default, Serialize)]
pub struct SpendStats {
    /// Knot lines removed `[u, v]`.
    pub removed: [usize; 2],
    /// Pairs of knot lines merged into one `[u, v]`.
    pub merged: [usize; 2],
    /// Knot lines inserted at points above E by [`exchange`] `[u, v]`.
    pub inserted: [usize; 2],
    /// Single candidates refused by their refit.
    pub refused: usize,
    /// Least-squares refits (each with the errors of every data point, or of the points up to the first
    /// one beyond the bound), and the seconds they took.
    pub refits: usize,
    pub refit_seconds: f64,
    /// Refits whose row fits (along u) were those of an earlier refit on the same u knots.
    pub row_fits_kept: usize,
    /// Refits refused at the points nearest the bound, checked before the grid.
    pub refused_at_hot_points: usize,
    /// Times every candidate was scored, and the seconds that took.
    pub scorings: usize,
    pub scoring_seconds: f64,
    /// Control points, points above E and max error before and after.
    pub control_before: usize,
    pub control_after: usize,
    pub violators_before: usize,
    pub violators_after: usize,
    pub max_error_before_m: f64,
    pub max_error_after_m: f64,
    /// Whether knot placement on the spent net was kept ([`place_and_spend`]).
    pub placed: bool,
    /// Points above E after a placement kept for the guarantee to meet (0: none was).
    pub placed_for_guarantee: usize,
    /// Why the last removal stopped.
    pub stop: String,
}

/// A net being edited: knots, control heights and every point's absolute vertical error.
pub(crate) struct Lines {
    pub ku: Vec<f64>,
    pub kv: Vec<f64>,
    pub cz: Vec<f64>,
    pub err: Vec<f64>,
}

/// The data a refit needs: heights, node parameters, degrees, E, and the errors of a net.
pub(crate) struct Data<'a, F: Fn(&[f64], &[f64], &[f64]) -> Result<Vec<f64>>> {
    /// The heights the least squares fits (filled nodes included).
    pub z: &'a [f64],
    /// The heights bounds are checked against: `z` with NaN at filled nodes (no check there).
    pub zc: &'a [f64],
    /// `false` at filled nodes, whose errors count as 0 (`None`: every node is data).
    pub known: Option<&'a [bool]>,
    pub ubar: &'a [f64],
    pub vbar: &'a [f64],
    pub pu: usize,
    pub pv: usize,
    pub tol: f64,
    /// Absolute vertical errors of the net `(ku, kv, cz)` at every data point.
    pub eval: F,
    /// The least squares of `z` (row fits kept between refits).
    pub lsq: lsq::GridLsq<'a>,
    /// Refits refused at the points checked first ([`Self::refit_within`]).
    pub hot_refusals: std::cell::Cell<usize>,
}

/// At most this many points of a net are checked first by [`Data::refit_within`]: those whose error
/// is above [`HOT_SHARE`] of the limit, in grid order.
pub const HOT_POINTS: usize = 256;
/// See [`HOT_POINTS`].
pub const HOT_SHARE: f64 = 0.8;

/// The points of `err` checked first against `limit` (see [`HOT_POINTS`]).
fn hot_points(err: &[f64], limit: f64) -> Vec<usize> {
    err.iter().enumerate().filter(|(_, e)| **e > HOT_SHARE * limit).map(|(k, _)| k).take(HOT_POINTS).collect()
}

/// The height at `(u, v)` of the net `cz` on `ku × kv`, by the arithmetic of
/// `surface::grid_heights` for a grid node (the same bits).
fn point_height(p: usize, ku: &[f64], q: usize, kv: &[f64], cz: &[f64], u: f64, v: f64) -> f64 {
    use super::knots::{NB, basis_funs, find_span};
    let n_u = ku.len() - p - 1;
    let (su, sv) = (find_span(p, ku, u), find_span(q, kv, v));
    let (mut bu, mut bv) = ([0.0; NB], [0.0; NB]);
    basis_funs(p, ku, su, u, &mut bu);
    basis_funs(q, kv, sv, v, &mut bv);
    // grid_heights: tmp[i] = Σ_t N_t(v) c[s_v − q + t][i] (from 0, t ascending), then Σ_r tmp N_r(u).
    let mut tmp = [0.0; NB];
    for (x, i) in tmp.iter_mut().zip(su - p..=su) {
        for t in 0..=q {
            *x += bv[t] * cz[(sv - q + t) * n_u + i];
        }
    }
    tmp[..=p].iter().zip(&bu).map(|(a, b)| a * b).sum()
}

impl<F: Fn(&[f64], &[f64], &[f64]) -> Result<Vec<f64>>> Data<'_, F> {
    fn level(&self, err: &[f64]) -> (usize, f64) {
        (err.iter().filter(|&&e| e > self.tol).count(), err.iter().cloned().fold(0.0, f64::max))
    }

    /// The least-squares net on `ku`, `kv` and its errors; `None` when the fit is not determinable.
    fn refit(&self, ku: Vec<f64>, kv: Vec<f64>) -> Result<Option<Lines>> {
        match self.lsq.fit(self.pu, &ku, self.pv, &kv) {
            Ok(cz) => {
                let err = (self.eval)(&ku, &kv, &cz)?;
                Ok(Some(Lines { ku, kv, cz, err }))
            }
            Err(_) => Ok(None),
        }
    }

    /// [`Self::refit`] for a net that is kept only if no point is more than `limit` from the data:
    /// `None` as soon as one is (the errors of the rest are not computed), or when the fit is not
    /// determinable. The errors it returns are those of [`Self::refit`]'s `eval` for a height net.
    ///
    /// The points `hot` (those nearest the bound in the net before, where a refused edit most often
    /// breaks it) are checked first, each by the arithmetic of the grid evaluation, so a refit they
    /// refuse stops before the grid; the answer is the same either way.
    fn refit_within(&self, ku: Vec<f64>, kv: Vec<f64>, limit: f64, hot: &[usize]) -> Option<Lines> {
        let cz = self.lsq.fit(self.pu, &ku, self.pv, &kv).ok()?;
        let nx = self.ubar.len();
        if hot.iter().any(|&k| {
            (point_height(self.pu, &ku, self.pv, &kv, &cz, self.ubar[k % nx], self.vbar[k / nx]) - self.zc[k]).abs()
                > limit
        }) {
            self.hot_refusals.set(self.hot_refusals.get() + 1);
            return None;
        }
        let s = super::surface::grid_heights(
            self.pu,
            &ku,
            self.pv,
            &kv,
            &cz,
            self.ubar,
            self.vbar,
            Some((self.zc, limit)),
        )?;
        let err = super::fit::abs_errors(&s, self.z, self.known);
        Some(Lines { ku, kv, cz, err })
    }

    fn n_ctrl(&self, l: &Lines) -> usize {
        (l.ku.len() - self.pu - 1) * (l.kv.len() - self.pv - 1)
    }
}

/// Whether errors at level `new` keep the bound of a net at level `base` (points above E, max).
fn keeps(new: (usize, f64), base: (usize, f64)) -> bool {
    if base.0 == 0 { new.0 == 0 } else { new.0 <= base.0 && new.1 <= base.1 }
}

/// Removal that spends the bound (see the module docs): edits `net` in place, spending at most
/// `max_refits` refits (adding to `stats.refits`). The first batch holds `*batch` candidates (0:
/// [`FIRST_BATCH_SHARE`] of them); the batch size it ends with is left in `*batch`.
pub(crate) fn spend<F: Fn(&[f64], &[f64], &[f64]) -> Result<Vec<f64>>>(
    d: &Data<'_, F>,
    net: &mut Lines,
    max_refits: usize,
    stats: &mut SpendStats,
    batch: &mut usize,
) -> Result<()> {
    let base = d.level(&net.err);
    let budget_end = stats.refits.saturating_add(max_refits);
    let mut list: Vec<LineEdit> = Vec::new();
    let mut refused: Vec<LineEdit> = Vec::new();
    let mut scored_since_kept = false;
    let mut in_a_row = 0usize;
    // The points checked first by the refits of the net as it is (made again when it changes).
    let mut hot: Option<Vec<usize>> = None;
    loop {
        if stats.refits >= budget_end {
            stats.stop = format!("refit budget of {max_refits} used");
            break;
        }
        if in_a_row >= MAX_REFUSED_IN_A_ROW {
            stats.stop = format!("{MAX_REFUSED_IN_A_ROW} candidates refused in a row");
            break;
        }
        if list.is_empty() {
            if scored_since_kept {
                stats.stop = "no candidate left".into();
                break;
            }
            let t = std::time::Instant::now();
            let (_, edits) = line_edits(d.z, d.ubar, d.vbar, d.pu, &net.ku, d.pv, &net.kv)?;
            stats.scorings += 1;
            stats.scoring_seconds += t.elapsed().as_secs_f64();
            scored_since_kept = true;
            list = edits.into_iter().filter(|e| !refused.iter().any(|r| same(r, e))).collect();
            if list.is_empty() {
                stats.stop = "no candidate left".into();
                break;
            }
            if *batch == 0 {
                *batch = ((list.len() as f64 * FIRST_BATCH_SHARE) as usize).max(1);
            }
        }
        // The batch: the best candidates that still apply, no two touching the same knot.
        let (mut ku, mut kv) = (net.ku.clone(), net.kv.clone());
        let mut chosen: Vec<usize> = Vec::new();
        let mut gone: Vec<usize> = Vec::new();
        for (i, e) in list.iter().enumerate() {
            if chosen.len() >= *batch {
                break;
            }
            let touched = chosen.iter().any(|&c| {
                let o = &list[c];
                o.touches(e.dir, e.a) || e.merge.is_some_and(|(b, _)| o.touches(e.dir, b))
            });
            if touched {
                continue;
            }
            let k = if e.dir == 0 { &mut ku } else { &mut kv };
            match e.apply(k) {
                Some(k2) => {
                    *k = k2;
                    chosen.push(i);
                }
                None => gone.push(i),
            }
        }
        if chosen.is_empty() {
            list.clear();
            continue;
        }
        // Refused as soon as one point is farther than the bound allows (E, or the max error of a net
        // that already misses E).
        let t = std::time::Instant::now();
        let limit = if base.0 == 0 { d.tol } else { base.1 };
        if hot.is_none() {
            hot = Some(hot_points(&net.err, limit));
        }
        let trial = d.refit_within(ku, kv, limit, hot.as_deref().unwrap_or(&[]));
        stats.refits += 1;
        stats.refit_seconds += t.elapsed().as_secs_f64();
        let kept = trial.filter(|t| keeps(d.level(&t.err), base));
        if let Some(t) = kept {
            for &i in &chosen {
                let e = &list[i];
                let slot = if e.merge.is_some() { &mut stats.merged } else { &mut stats.removed };
                slot[e.dir] += 1;
            }
            *net = t;
            hot = None;
            scored_since_kept = false;
            in_a_row = 0;
            gone.extend(&chosen);
        } else if chosen.len() > 1 {
            *batch = chosen.len() / 2;
        } else {
            refused.push(list[chosen[0]]);
            stats.refused += 1;
            in_a_row += 1;
            gone.push(chosen[0]);
        }
        gone.sort_unstable();
        for &i in gone.iter().rev() {
            list.remove(i);
        }
    }
    Ok(())
}

/// Knot placement ([`super::placement::optimise`], `sweeps` sweeps) on the spent net, kept if its
/// refit keeps the bound of the net (checked against every data point), then [`spend`] again: a lower
/// residual at the same count, and often room for more removal. Returns whether placement was kept.
pub(crate) fn place_and_spend<F: Fn(&[f64], &[f64], &[f64]) -> Result<Vec<f64>>>(
    d: &Data<'_, F>,
    net: &mut Lines,
    sweeps: usize,
    max_refits: usize,
    stats: &mut SpendStats,
) -> Result<bool> {
    let (mut ku, mut kv) = (net.ku.clone(), net.kv.clone());
    if super::placement::optimise(d.z, d.ubar, d.vbar, d.pu, &mut ku, d.pv, &mut kv, sweeps).is_err() {
        return Ok(false);
    }
    let base = d.level(&net.err);
    // The whole move first, then PLACEMENT_STEPS of it (a convex combination of two increasing knot
    // vectors with equal ends is one too): the first whose refit keeps the bound is kept.
    let mut fewest: Option<Lines> = None;
    for t in PLACEMENT_STEPS {
        let mix = |a: &[f64], b: &[f64]| -> Vec<f64> { a.iter().zip(b).map(|(x, y)| x + t * (y - x)).collect() };
        let t0 = std::time::Instant::now();
        let trial = d.refit(mix(&net.ku, &ku), mix(&net.kv, &kv))?;
        stats.refits += 1;
        stats.refit_seconds += t0.elapsed().as_secs_f64();
        let Some(tr) = trial else { continue };
        if keeps(d.level(&tr.err), base) {
            *net = tr;
            stats.placed = true;
            spend(d, net, max_refits, stats, &mut 0)?;
            return Ok(true);
        }
        if fewest.as_ref().is_none_or(|f| d.level(&tr.err).0 < d.level(&f.err).0) {
            fewest = Some(tr);
        }
    }
    // None keeps the bound. A net within E whose placed refit leaves at most
    // PLACEMENT_GUARANTEE_POINTS above it is handed to the guarantee's QP (the caller keeps the net
    // before and goes back to it if the QP does not meet E).
    if let Some(f) = fewest
        && base.0 == 0
        && d.level(&f.err).0 <= PLACEMENT_GUARANTEE_POINTS
    {
        stats.placed = true;
        stats.placed_for_guarantee = d.level(&f.err).0;
        *net = f;
        return Ok(true);
    }
    Ok(false)
}

/// The same edit (knot values compared exactly).
fn same(a: &LineEdit, b: &LineEdit) -> bool {
    a.dir == b.dir && a.a == b.a && a.merge == b.merge
}

/// Knot lines moved for a net that misses E (see the module docs), never past `max_ctrl` control
/// points: [`spend`], then lines inserted at the points above E, kept while the points above E get
/// fewer; at most [`MAX_EXCHANGE_ROUNDS`] rounds, each spend with `max_refits` refits. Each round's
/// spend starts at the batch size the previous one ended with (`*batch`, 0 for the first share): a
/// net at its cap that misses E keeps refusing the large batches (Point Loma at E = 1 m: every round
/// halved from about 100 candidates to 1, all refused, 5–6 refits a round).
pub(crate) fn exchange<F: Fn(&[f64], &[f64], &[f64]) -> Result<Vec<f64>>>(
    d: &Data<'_, F>,
    net: &mut Lines,
    max_ctrl: usize,
    max_refits: usize,
    stats: &mut SpendStats,
    batch: &mut usize,
) -> Result<()> {
    for _ in 0..MAX_EXCHANGE_ROUNDS {
        let (above, _) = d.level(&net.err);
        if above == 0 {
            break;
        }
        spend(d, net, max_refits, stats, batch)?;
        let (above, _) = d.level(&net.err);
        if above == 0 {
            break;
        }
        let Some((ku, kv, added)) =
            super::insertion::split_round(d.pu, &net.ku, d.pv, &net.kv, d.ubar, d.vbar, &net.err, d.tol, max_ctrl)
        else {
            stats.stop = format!("{above} points above E; no knot line fits within the cap of {max_ctrl}");
            break;
        };
        let t = std::time::Instant::now();
        let trial = d.refit(ku, kv)?;
        stats.refits += 1;
        stats.refit_seconds += t.elapsed().as_secs_f64();
        match trial {
            Some(t) if d.level(&t.err).0 < above && d.n_ctrl(&t) <= max_ctrl => {
                stats.inserted[0] += added[0];
                stats.inserted[1] += added[1];
                *net = t;
            }
            _ => {
                stats.stop = format!("{above} points above E; inserting lines at them did not lower that");
                break;
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_bound_of_a_net_within_e_is_zero_points_above_it() {
        assert!(keeps((0, 0.9), (0, 0.5)));
        assert!(!keeps((1, 0.9), (0, 0.5)));
        assert!(keeps((3, 2.0), (4, 2.5)));
        assert!(!keeps((3, 2.6), (4, 2.5)));
        assert!(!keeps((5, 2.0), (4, 2.5)));
    }

    #[test]
    fn a_refit_within_a_limit_is_the_refit_or_stops_beyond_it() {
        let (nx, ny) = (70, 45);
        let ubar: Vec<f64> = (0..nx).map(|k| k as f64 / (nx - 1) as f64).collect();
        let vbar: Vec<f64> = (0..ny).map(|k| k as f64 / (ny - 1) as f64).collect();
        let z: Vec<f64> = (0..nx * ny)
            .map(|k| {
                let (u, v) = (ubar[k % nx], vbar[k / nx]);
                40.0 * (-((u - 0.6).powi(2) + (v - 0.4).powi(2)) / 0.01).exp() + 3.0 * (9.0 * u).sin()
            })
            .collect();
        let rect = crate::terrain::Rect { x_min: 0.0, y_min: 0.0, x_max: 690.0, y_max: 440.0 };
        let eval = |ku: &[f64], kv: &[f64], cz: &[f64]| -> Result<Vec<f64>> {
            let s = crate::nurbs::NurbsSurface::from_heights(3, 3, ku.to_vec(), kv.to_vec(), cz.to_vec(), rect)?;
            Ok(s.eval_grid_z(&ubar, &vbar).iter().zip(&z).map(|(s, z)| (s - z).abs()).collect())
        };
        let d = Data {
            z: &z,
            zc: &z,
            known: None,
            ubar: &ubar,
            vbar: &vbar,
            pu: 3,
            pv: 3,
            tol: 1.0,
            eval,
            lsq: lsq::GridLsq::new(&z, &ubar, &vbar),
            hot_refusals: Default::default(),
        };
        let ku = vec![0.0, 0.0, 0.0, 0.0, 0.3, 0.5, 0.62, 0.8, 1.0, 1.0, 1.0, 1.0];
        let kv = vec![0.0, 0.0, 0.0, 0.0, 0.35, 0.5, 1.0, 1.0, 1.0, 1.0];
        let full = d.refit(ku.clone(), kv.clone()).unwrap().unwrap();
        let max = full.err.iter().cloned().fold(0.0, f64::max);
        assert!(max > 0.5, "{max}");
        // At or above its max error: the same net and the same errors, bit for bit.
        let w = d.refit_within(ku.clone(), kv.clone(), max, &[]).unwrap();
        assert_eq!((&w.cz, &w.err), (&full.cz, &full.err));
        // Below it: stopped.
        assert!(d.refit_within(ku.clone(), kv.clone(), max * (1.0 - 1e-9), &[]).is_none());
        assert_eq!(d.hot_refusals.get(), 0);
        // Points checked first: the worst one refuses before the grid; at the max error they pass
        // and the answer is the same net (each point's height is the grid evaluation's, bit for bit).
        let worst = (0..full.err.len()).max_by(|&a, &b| full.err[a].total_cmp(&full.err[b])).unwrap();
        let hot = hot_points(&full.err, max);
        assert!(hot.contains(&worst) && hot.len() <= HOT_POINTS);
        assert!(d.refit_within(ku.clone(), kv.clone(), max * (1.0 - 1e-9), &hot).is_none());
        assert_eq!(d.hot_refusals.get(), 1);
        let w = d.refit_within(ku.clone(), kv.clone(), max, &hot).unwrap();
        assert_eq!((&w.cz, &w.err), (&full.cz, &full.err));
        assert_eq!(d.hot_refusals.get(), 1);
        let s = super::super::surface::grid_heights(3, &ku, 3, &kv, &full.cz, &ubar, &vbar, None).unwrap();
        for k in (0..s.len()).step_by(7) {
            assert_eq!(point_height(3, &ku, 3, &kv, &full.cz, ubar[k % nx], vbar[k / nx]).to_bits(), s[k].to_bits());
        }
        // Not determinable: none either way.
        let dense: Vec<f64> = [vec![0.0; 4], (1..80).map(|i| i as f64 / 80.0).collect(), vec![1.0; 4]].concat();
        assert!(d.refit(dense.clone(), kv.clone()).unwrap().is_none());
        assert!(d.refit_within(dense, kv, f64::INFINITY, &[]).is_none());
    }

    #[test]
    fn spend_starts_at_the_batch_it_is_given_and_leaves_the_one_it_ended_with() {
        let (nx, ny) = (60, 50);
        let ubar: Vec<f64> = (0..nx).map(|k| k as f64 / (nx - 1) as f64).collect();
        let vbar: Vec<f64> = (0..ny).map(|k| k as f64 / (ny - 1) as f64).collect();
        let z: Vec<f64> = (0..nx * ny)
            .map(|k| {
                let (u, v) = (ubar[k % nx], vbar[k / nx]);
                20.0 * (-((u - 0.3).powi(2) + (v - 0.6).powi(2)) / 0.02).exp() + 2.0 * (5.0 * v).sin()
            })
            .collect();
        let rect = crate::terrain::Rect { x_min: 0.0, y_min: 0.0, x_max: 590.0, y_max: 490.0 };
        let eval = |ku: &[f64], kv: &[f64], cz: &[f64]| -> Result<Vec<f64>> {
            let s = crate::nurbs::NurbsSurface::from_heights(3, 3, ku.to_vec(), kv.to_vec(), cz.to_vec(), rect)?;
            Ok(s.eval_grid_z(&ubar, &vbar).iter().zip(&z).map(|(s, z)| (s - z).abs()).collect())
        };
        let inner = |n: usize| -> Vec<f64> {
            [vec![0.0; 4], (1..n).map(|i| i as f64 / n as f64).collect(), vec![1.0; 4]].concat()
        };
        let d0 = Data {
            z: &z,
            zc: &z,
            known: None,
            ubar: &ubar,
            vbar: &vbar,
            pu: 3,
            pv: 3,
            tol: 0.0,
            eval,
            lsq: lsq::GridLsq::new(&z, &ubar, &vbar),
            hot_refusals: Default::default(),
        };
        let start = d0.refit(inner(14), inner(12)).unwrap().unwrap();
        let tol = 4.0 * start.err.iter().cloned().fold(0.0, f64::max);
        let d = Data { tol, ..d0 };
        let copy = |l: &Lines| Lines { ku: l.ku.clone(), kv: l.kv.clone(), cz: l.cz.clone(), err: l.err.clone() };
        // From the first share: it ends with a batch of at least one.
        let (mut net, mut st, mut batch) = (copy(&start), SpendStats::default(), 0);
        spend(&d, &mut net, 48, &mut st, &mut batch).unwrap();
        assert!(batch >= 1 && st.refits > 0, "{st:?}");
        assert!(net.err.iter().all(|&e| e <= tol));
        // From a batch of one: every refit takes exactly one line out or is a refused single, and
        // the batch stays one.
        let (mut net, mut st, mut batch) = (copy(&start), SpendStats::default(), 1);
        spend(&d, &mut net, 48, &mut st, &mut batch).unwrap();
        let gone = st.removed[0] + st.removed[1] + st.merged[0] + st.merged[1];
        assert!(gone > 0, "{st:?}");
        assert_eq!(gone + st.refused, st.refits, "{st:?}");
        assert_eq!(batch, 1);
        let (lu, lv) = (st.removed[0] + st.merged[0], st.removed[1] + st.merged[1]);
        assert_eq!(d.n_ctrl(&net), (start.ku.len() - 4 - lu) * (start.kv.len() - 4 - lv));
        assert!(net.err.iter().all(|&e| e <= tol));
    }

    #[test]
    fn line_edits_apply_by_value() {
        let k = vec![0.0, 0.0, 0.0, 0.0, 0.2, 0.4, 0.4, 0.7, 1.0, 1.0, 1.0, 1.0];
        let e = LineEdit { dir: 0, a: 0.4, merge: None, rss: 0.0 };
        assert_eq!(e.apply(&k).unwrap(), vec![0.0, 0.0, 0.0, 0.0, 0.2, 0.4, 0.7, 1.0, 1.0, 1.0, 1.0]);
        let m = LineEdit { dir: 0, a: 0.2, merge: Some((0.4, 0.3)), rss: 0.0 };
        assert_eq!(m.apply(&k).unwrap(), vec![0.0, 0.0, 0.0, 0.0, 0.3, 0.4, 0.7, 1.0, 1.0, 1.0, 1.0]);
        // A knot that is not there, and the ends, are not edits.
        assert!(LineEdit { dir: 0, a: 0.5, merge: None, rss: 0.0 }.apply(&k).is_none());
        assert!(LineEdit { dir: 0, a: 1.0, merge: None, rss: 0.0 }.apply(&k).is_none());
        assert!(m.touches(0, 0.3) && m.touches(0, 0.4) && !m.touches(1, 0.4) && !m.touches(0, 0.7));
    }
}
