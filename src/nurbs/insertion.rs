//! Beyond the paper: the net grown by knot insertion at the target degree (the default
//! [`super::FitMethod::Adaptive`]).
//!
//! Algorithm 3 starts from the degree-1 interpolant and removes knots; on real terrain (integer SRTM
//! heights, LiDAR with cliffs) the degree-1 removal keeps most knots, the elevated knot vectors then
//! carry more control points than the data can determine, and the elevated net — larger than the data
//! — is what is left. Here the net is grown instead, as FITPACK does, but driven by the error bound:
//!
//! 1. start with no interior knot (a single bicubic patch);
//! 2. fit by least squares (eqs 15–17, [`super::lsq`]) and compute every point's vertical error;
//! 3. stop when at most [`STOP_SHARE`] of the points are above E (the guarantee's QP meets those
//!    locally), when no interval can be split, or when the next knots would take the net past its
//!    cap (a quarter of the data points by default);
//! 4. otherwise score each knot interval of each direction by `Σ r²` over the points above E that
//!    fall in it, split the highest-scoring intervals (those holding [`SPLIT_SHARE`] of the total
//!    score) at the score-weighted median of their data parameters — so knots gather at cliffs, where
//!    the violators are — and go to 2.
//!
//! Every knot sits on a data parameter at least [`MIN_GAP`] data spacings from its neighbours, so
//! each knot interval holds data (Schoenberg–Whitney): a net this stage builds is never larger than
//! the data need. Knots packed one spacing apart can still leave the normal equations numerically
//! singular (a range front at 100 m, a coast beside a void); then the round's lower-scoring half of
//! knots is taken back and the fit tried again, a lone knot that fails is never tried again, and
//! growth goes on (at most [`MAX_BACKOFFS`] times) instead of stopping at the net before them.

use serde::Serialize;

use super::lsq;
use crate::Result;

/// Growth stops when at most this share of the data points is above E.
pub const STOP_SHARE: f64 = 0.0005;
/// Each round splits the highest-scoring intervals that together hold this share of the score
/// (0.25 against 0.4, 0.6 and 0.9 on Point Loma at E = 1 m: 6 points left above E at the cap of a
/// quarter of the data instead of 8, 79 and 506; more rounds, each a least-squares fit).
pub const SPLIT_SHARE: f64 = 0.25;
/// A new knot keeps at least this many data spacings from its neighbours.
pub const MIN_GAP: usize = 1;
/// Rounds of growth at most (each at most doubles the knots of a direction).
pub const MAX_ROUNDS: usize = 40;
/// Times growth may take back part of a round whose knots made the least squares not determinable
/// (half of them each time, a lone failing knot for good) before it stops at the net before them.
pub const MAX_BACKOFFS: usize = 24;

/// What growth did.
#[derive(Debug, Clone, Default, Serialize)]
pub struct InsertionStats {
    pub rounds: usize,
    /// Knots inserted `[u, v]`.
    pub inserted: [usize; 2],
    /// Points above E and the largest error after the last fit.
    pub violators: usize,
    pub max_error_m: f64,
    /// Why growth stopped.
    pub stop: String,
    /// Rounds partly taken back because their knots made the least squares not determinable.
    pub backed_off: usize,
    /// Growth stopped with points above E left to the guarantee (at most the stop share of the
    /// data), not at the cap or for want of an interval to split.
    #[serde(skip)]
    pub stopped_at_share: bool,
    /// Growth stopped with points above E because it could not refine the net further: the next
    /// knot would pass the cap, no interval was left to split, or the knots were not determinable
    /// (not at the stop share, nor at [`MAX_ROUNDS`]).
    #[serde(skip)]
    pub cannot_grow: bool,
}

/// The grown net: simple knots `ku`, `kv` (degrees `pu`, `pv`), control heights `cz[j·n_u + i]` and the
/// absolute vertical error of every point.
pub(crate) struct Grown {
    pub ku: Vec<f64>,
    pub kv: Vec<f64>,
    pub cz: Vec<f64>,
    pub err: Vec<f64>,
    pub stats: InsertionStats,
}

/// One direction: data index of each knot (interior knots only), in order.
fn knot_vector(p: usize, at: &[usize], params: &[f64]) -> Vec<f64> {
    let mut k = vec![0.0; p + 1];
    k.extend(at.iter().map(|&i| params[i]));
    k.extend(std::iter::repeat_n(1.0, p + 1));
    k
}

/// A split candidate: direction, interval index, score, data index of the new knot.
struct Split {
    dir: usize,
    at: usize,
    score: f64,
}

/// The best split of each interval of one direction with a positive score. `knots` are the data
/// indices of the interior knots, `w[k]` the score of data index `k` (summed across).
fn splits(dir: usize, knots: &[usize], w: &[f64], min_gap: usize, out: &mut Vec<Split>) {
    let n = w.len();
    let mut bounds = Vec::with_capacity(knots.len() + 2);
    bounds.push(0);
    bounds.extend_from_slice(knots);
    bounds.push(n - 1);
    for b in bounds.windows(2) {
        let (a, c) = (b[0], b[1]);
        if c < a + 2 * min_gap {
            continue;
        }
        let score: f64 = w[a..=c].iter().sum();
        if score <= 0.0 {
            continue;
        }
        // Weighted median of the data indices, kept MIN_GAP from both ends.
        let mut acc = 0.0;
        let mut m = a;
        for (k, &x) in w.iter().enumerate().take(c + 1).skip(a) {
            acc += x;
            if acc >= 0.5 * score {
                m = k;
                break;
            }
        }
        let at = m.clamp(a + min_gap, c - min_gap);
        out.push(Split { dir, at, score });
    }
}

/// Grows the net for the grid `z[l·nx + k]` at parameters `ubar × vbar` (see the module docs);
/// `eval` gives the absolute vertical errors of a net `(ku, kv, cz)` (0 at filled nodes). Growth
/// stops when at most `stop_share` of the `n_data` data points are above E ([`STOP_SHARE`], or 0:
/// until every point is within E). The net never has more than `max_ctrl` control points.
pub(crate) fn grow(
    z: &[f64],
    ubar: &[f64],
    vbar: &[f64],
    pu: usize,
    pv: usize,
    tol: f64,
    max_ctrl: usize,
    stop_share: f64,
    n_data: usize,
    eval: impl Fn(&[f64], &[f64], &[f64]) -> Result<Vec<f64>>,
) -> Result<Grown> {
    let (nx, ny) = (ubar.len(), vbar.len());
    let (split_share, min_gap) = (SPLIT_SHARE, MIN_GAP);
    let mut at: [Vec<usize>; 2] = [Vec::new(), Vec::new()];
    let mut stats = InsertionStats::default();
    let mut last: Vec<(usize, usize)> = Vec::new();
    let (mut backoffs, mut banned): (usize, [Vec<usize>; 2]) = (0, [Vec::new(), Vec::new()]);
    // The same least squares as `lsq::fit_surface`, the grid transposed once and the row fits of a
    // round that inserted no u knot kept.
    let fitter = lsq::GridLsq::new(z, ubar, vbar);
    loop {
        let (ku, kv) = (knot_vector(pu, &at[0], ubar), knot_vector(pv, &at[1], vbar));
        let cz = match fitter.fit(pu, &ku, pv, &kv) {
            Ok(cz) => cz,
            Err(_) if !last.is_empty() && backoffs < MAX_BACKOFFS => {
                // The last knots made the least squares not determinable (knots one data spacing
                // apart where the data are dense, e.g. a range front at 100 m): keep the better-scoring
                // half of them and fit again; a single knot that fails alone is never tried again.
                backoffs += 1;
                let keep = last.len() / 2;
                for (d, k) in last.drain(keep..) {
                    at[d].retain(|&x| x != k);
                    stats.inserted[d] -= 1;
                    if keep == 0 {
                        banned[d].push(k);
                    }
                }
                stats.backed_off += 1;
                continue;
            }
            Err(e) if !last.is_empty() => {
                // The last knots made the least squares not determinable: back to the net before them.
                for (d, k) in last.iter() {
                    at[*d].retain(|x| x != k);
                    stats.inserted[*d] -= 1;
                }
                let g = grow_fixed(z, ubar, vbar, pu, pv, &at, &eval)?;
                stats.stop = format!("the next knots made the least squares not determinable ({e})");
                stats.cannot_grow = true;
                stats.violators = g.5.iter().filter(|&&e| e > tol).count();
                stats.max_error_m = g.4;
                return Ok(Grown { ku: g.0, kv: g.1, cz: g.2, err: g.5, stats });
            }
            Err(e) => return Err(e),
        };
        let err = eval(&ku, &kv, &cz)?;
        stats.rounds += 1;
        let violators = err.iter().filter(|&&e| e > tol).count();
        stats.violators = violators;
        stats.max_error_m = err.iter().cloned().fold(0.0, f64::max);
        let stop = if violators == 0 {
            Some("every point within E".to_string())
        } else if violators as f64 <= stop_share * n_data as f64 {
            stats.stopped_at_share = true;
            Some(format!("{violators} points above E (at most {stop_share} of the data)"))
        } else if stats.rounds >= MAX_ROUNDS {
            Some(format!("{MAX_ROUNDS} rounds"))
        } else {
            None
        };
        if let Some(s) = stop {
            stats.stop = s;
            return Ok(Grown { ku, kv, cz, err, stats });
        }
        // Scores per data column (u) and row (v).
        let (mut wu, mut wv) = (vec![0.0; nx], vec![0.0; ny]);
        for (idx, &e) in err.iter().enumerate() {
            if e > tol {
                wu[idx % nx] += e * e;
                wv[idx / nx] += e * e;
            }
        }
        let mut cands = Vec::new();
        splits(0, &at[0], &wu, min_gap, &mut cands);
        splits(1, &at[1], &wv, min_gap, &mut cands);
        cands.sort_by(|a, b| b.score.total_cmp(&a.score));
        let total: f64 = cands.iter().map(|c| c.score).sum();
        let (mut nu, mut nv) = (ku.len() - pu - 1, kv.len() - pv - 1);
        let mut acc = 0.0;
        let mut added = [0usize; 2];
        let mut capped = false;
        last.clear();
        for c in &cands {
            if acc >= split_share * total {
                break;
            }
            if banned[c.dir].contains(&c.at) {
                continue;
            }
            let (nu2, nv2) = if c.dir == 0 { (nu + 1, nv) } else { (nu, nv + 1) };
            if nu2 > nx || nv2 > ny {
                // more control points than data across a strip: never determinable
                continue;
            }
            if nu2 * nv2 > max_ctrl {
                capped = true;
                continue;
            }
            (nu, nv) = (nu2, nv2);
            at[c.dir].push(c.at);
            last.push((c.dir, c.at));
            added[c.dir] += 1;
            acc += c.score;
        }
        if added == [0, 0] {
            stats.cannot_grow = true;
            stats.stop = if capped {
                format!("{violators} points above E; the next knot would pass the cap of {max_ctrl} control points")
            } else {
                format!("{violators} points above E; no knot interval left to split")
            };
            return Ok(Grown { ku, kv, cz, err, stats });
        }
        for d in 0..2 {
            at[d].sort_unstable();
            at[d].dedup();
            stats.inserted[d] += added[d];
        }
    }
}

/// One round of growth from any net (knots not necessarily on data parameters, as after knot
/// placement or a merge): the knot intervals of each direction are scored and split as in [`grow`]
/// (score `Σ r²` of the points above E, split at the weighted median data parameter, highest score
/// first until [`SPLIT_SHARE`] of the score), never past `max_ctrl` control points. Each new knot is
/// a data parameter strictly between its neighbours. Returns the new knot vectors and the knots
/// inserted per direction, or `None` when no interval can be split within the cap.
pub(crate) fn split_round(
    pu: usize,
    ku: &[f64],
    pv: usize,
    kv: &[f64],
    ubar: &[f64],
    vbar: &[f64],
    err: &[f64],
    tol: f64,
    max_ctrl: usize,
) -> Option<(Vec<f64>, Vec<f64>, [usize; 2])> {
    let nx = ubar.len();
    let (mut wu, mut wv) = (vec![0.0; nx], vec![0.0; vbar.len()]);
    for (idx, &e) in err.iter().enumerate() {
        if e > tol {
            wu[idx % nx] += e * e;
            wv[idx / nx] += e * e;
        }
    }
    // Interval bounds as data indices: the last parameter at or below each knot, so that a split at
    // an index strictly inside (a, c) lies strictly between the two knots.
    let bounds = |k: &[f64], params: &[f64]| -> Vec<usize> {
        let (a, b) = (k[0], k[k.len() - 1]);
        let mut out: Vec<usize> = Vec::new();
        for &x in k.iter().filter(|&&x| x > a && x < b) {
            let i = params.partition_point(|&u| u <= x).saturating_sub(1);
            if out.last() != Some(&i) {
                out.push(i);
            }
        }
        out
    };
    let mut cands = Vec::new();
    let (bu, bv) = (bounds(ku, ubar), bounds(kv, vbar));
    splits(0, &bu, &wu, MIN_GAP, &mut cands);
    splits(1, &bv, &wv, MIN_GAP, &mut cands);
    cands.sort_by(|a, b| b.score.total_cmp(&a.score));
    let total: f64 = cands.iter().map(|c| c.score).sum();
    let (mut nu, mut nv) = (ku.len() - pu - 1, kv.len() - pv - 1);
    let (mut ku2, mut kv2) = (ku.to_vec(), kv.to_vec());
    let mut acc = 0.0;
    let mut added = [0usize; 2];
    for c in &cands {
        if acc >= SPLIT_SHARE * total {
            break;
        }
        let (nu2, nv2) = if c.dir == 0 { (nu + 1, nv) } else { (nu, nv + 1) };
        let (k, params) = if c.dir == 0 { (&mut ku2, ubar) } else { (&mut kv2, vbar) };
        let x = params[c.at];
        if nu2 * nv2 > max_ctrl || nu2 > nx || nv2 > vbar.len() || k.contains(&x) {
            continue;
        }
        (nu, nv) = (nu2, nv2);
        let at = k.partition_point(|&y| y < x);
        k.insert(at, x);
        added[c.dir] += 1;
        acc += c.score;
    }
    (added != [0, 0]).then_some((ku2, kv2, added))
}

/// The fit on the knots at data indices `at`: knots `u`, `v`, net, (unused), max error, errors.
type Fixed = (Vec<f64>, Vec<f64>, Vec<f64>, usize, f64, Vec<f64>);

fn grow_fixed(
    z: &[f64],
    ubar: &[f64],
    vbar: &[f64],
    pu: usize,
    pv: usize,
    at: &[Vec<usize>; 2],
    eval: &impl Fn(&[f64], &[f64], &[f64]) -> Result<Vec<f64>>,
) -> Result<Fixed> {
    let (ku, kv) = (knot_vector(pu, &at[0], ubar), knot_vector(pv, &at[1], vbar));
    let cz = lsq::fit_surface(z, ubar, vbar, pu, &ku, pv, &kv)?;
    let err = eval(&ku, &kv, &cz)?;
    let max = err.iter().cloned().fold(0.0, f64::max);
    Ok((ku, kv, cz, 0, max, err))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A strip with a 1 km front and 100 m of noise on every node (like an SRTM range front at
    /// 100 m): growth packs knots one data spacing apart, some rounds' knots make the least squares
    /// not determinable, and growth takes back part of those rounds and goes on to the cap instead
    /// of stopping at the net before them.
    #[test]
    fn knots_that_are_not_determinable_are_taken_back_and_growth_goes_on() {
        let (nx, ny) = (40usize, 120usize);
        let mut st = 4u64.wrapping_mul(0x9E37_79B9_7F4A_7C15);
        let mut z = Vec::new();
        for j in 0..ny {
            for i in 0..nx {
                st ^= st << 13;
                st ^= st >> 7;
                st ^= st << 17;
                let r = (st >> 11) as f64 / (1u64 << 53) as f64;
                let front = if (i as f64) > 0.4 * nx as f64 + 0.2 * j as f64 { 1000.0 } else { 0.0 };
                z.push(front + 100.0 * r);
            }
        }
        let ubar: Vec<f64> = (0..nx).map(|i| i as f64 / (nx - 1) as f64).collect();
        let vbar: Vec<f64> = (0..ny).map(|j| j as f64 / (ny - 1) as f64).collect();
        let eval = |ku: &[f64], kv: &[f64], cz: &[f64]| -> Result<Vec<f64>> {
            let s = crate::nurbs::surface::grid_heights(3, ku, 3, kv, cz, &ubar, &vbar, None).unwrap();
            Ok(s.iter().zip(&z).map(|(s, z)| (s - z).abs()).collect())
        };
        let cap = nx * ny / 4;
        let g = grow(&z, &ubar, &vbar, 3, 3, 1.0, cap, STOP_SHARE, nx * ny, eval).unwrap();
        assert!(g.stats.cannot_grow);
        assert!(g.stats.backed_off > 0, "{:?}", g.stats);
        assert!(g.stats.stop.contains("would pass the cap"), "{}", g.stats.stop);
        let (nu, nv) = (g.ku.len() - 4, g.kv.len() - 4);
        assert!(nu * nv <= cap && ((nu + 1) * nv > cap || nu * (nv + 1) > cap), "{nu} × {nv}");
        // the net kept is the least-squares fit on its knots, which is determinable
        let cz = lsq::fit_surface(&z, &ubar, &vbar, 3, &g.ku, 3, &g.kv).unwrap();
        let d = cz.iter().zip(&g.cz).fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
        assert!(d < 1e-6, "{d}");
        assert_eq!(g.stats.inserted, [nu - 4, nv - 4]);
    }

    #[test]
    fn splits_go_to_the_weighted_median_and_keep_their_gap() {
        let mut w = vec![0.0; 40];
        w[30] = 5.0;
        w[31] = 1.0;
        let mut out = Vec::new();
        splits(0, &[10], &w, MIN_GAP, &mut out);
        assert_eq!(out.len(), 1);
        assert_eq!(out[0].at, 30);
        // Weight at the end of an interval: the knot stays MIN_GAP inside.
        let mut w = vec![0.0; 40];
        w[39] = 1.0;
        out.clear();
        splits(0, &[], &w, MIN_GAP, &mut out);
        assert_eq!(out[0].at, 39 - MIN_GAP);
        // An interval too short to split is left alone.
        out.clear();
        splits(0, &[39 - 2 * MIN_GAP + 1], &w, MIN_GAP, &mut out);
        assert!(out.is_empty());
    }
}
