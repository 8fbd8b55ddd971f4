//! Terrain clearance, proven over the raw data, never over the fitted model.
//!
//! The fitted surface may ripple within its error bound, round off a cliff or a spire, and knows
//! nothing of trees; a waypoint placed on it can sit inside the terrain. So every waypoint and
//! every leg as it will be flown is checked against the **source samples**: the DTM grid where it
//! is measured (filled holes are *unknown*, not ground) and, where the source has one, the DSM
//! (highest return: trees, buildings). Clearance at a point p is
//!
//! `p.z − max{ top(s) : s a sample within the safety radius r of p, or a corner of p's grid cell }`
//!
//! and must be at least `min_clearance_m`. If any such sample is unknown, or lies outside the
//! data, p is over **unknown ground** and no clearance can be claimed.
//!
//! Two implementations, on purpose:
//! - [`Envelope`] (planning): a precomputed max filter over a square of half-side
//!   `r + cell diagonal` around every node, queried at the four corners of p's cell. It contains
//!   every sample of the definition above, so it is never less strict than the checker.
//! - [`RawTerrain::highest_within`] (checking): a direct scan of the disk, used by
//!   [`verify_flight`], the independent clearance checker that every route set goes through.
//!
//! Legs are sampled at the grid spacing. A leg whose straight line keeps the clearance is flown
//! straight; otherwise it is **raised**: flown along the upper convex hull, in the leg's vertical
//! plane, of its end points and the required heights (envelope + clearance) of its samples —
//! the shortest path in that plane that keeps the clearance. Its vertices become extra
//! (non-capturing) waypoints in the exports, and its length is what the router is given.

use serde::{Deserialize, Serialize};

use crate::terrain::GridCloud;
use crate::{Error, Result};

/// What to do when a waypoint or leg falls short of the clearance.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum OnViolation {
    /// Lift waypoints along their view ray and raise legs over the terrain, reporting each repair.
    #[default]
    Repair,
    /// Refuse the mission with an error naming the waypoint or leg, the terrain and the clearance.
    Refuse,
}

/// What to do with a cell whose waypoint would be over unknown ground (outside the data or over
/// nodata/filled holes).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum OnUnknown {
    /// Normal view: fall back to the cell's nadir waypoint; if that is unknown too, drop the cell
    /// and list it in `summary.json`.
    #[default]
    Drop,
    /// Refuse the mission, naming the cell.
    Refuse,
}

/// Safety settings (`[safety]` in a config).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SafetySettings {
    /// Least height above the highest sample within `safety_radius_m`, metres (default 30 m).
    pub min_clearance_m: f64,
    /// Horizontal safety radius around every waypoint and leg point, metres (default 10 m).
    pub safety_radius_m: f64,
    /// Highest waypoint above the ground below it, metres (default 120 m, many countries' limit
    /// for small UAVs). A mission planned above it is refused unless the config raises it.
    pub max_agl_m: f64,
    pub on_violation: OnViolation,
    pub on_unknown: OnUnknown,
    /// Gaps in the data (nodes with neither a ground height nor any return) that have a known
    /// node within this distance take the highest known sample within it: a few square metres
    /// of LiDAR with no return (water, dark roofs, occlusion) inside the cloud. 0 leaves every
    /// gap unknown. Default 5 m; nothing larger than that is ever assumed.
    pub fill_gaps_m: f64,
}

impl Default for SafetySettings {
    fn default() -> Self {
        SafetySettings {
            min_clearance_m: 30.0,
            safety_radius_m: 10.0,
            max_agl_m: 120.0,
            on_violation: OnViolation::Repair,
            on_unknown: OnUnknown::Drop,
            fill_gaps_m: 5.0,
        }
    }
}

impl SafetySettings {
    /// Rejects out-of-range values, naming the key.
    pub fn validate(&self) -> Result<()> {
        let c = self.min_clearance_m;
        if !(c >= 0.0 && c.is_finite() && c <= 10_000.0) {
            return Err(Error::input("safety.min_clearance_m", format!("{c} must be in [0, 10000] metres")));
        }
        let r = self.safety_radius_m;
        if !(r >= 0.0 && r.is_finite() && r <= 10_000.0) {
            return Err(Error::input("safety.safety_radius_m", format!("{r} must be in [0, 10000] metres")));
        }
        let g = self.fill_gaps_m;
        if !(g >= 0.0 && g <= 50.0) {
            return Err(Error::input("safety.fill_gaps_m", format!("{g} must be in [0, 50] metres")));
        }
        let a = self.max_agl_m;
        if !(a > 0.0 && a.is_finite()) {
            return Err(Error::input("safety.max_agl_m", format!("{a} must be a positive number of metres")));
        }
        Ok(())
    }
}

/// The raw terrain clearance is checked against: per grid node the highest known surface
/// (the measured DTM height, or the DSM where it is higher), `NaN` where nothing is known.
#[derive(Debug, Clone)]
pub struct RawTerrain {
    pub nx: usize,
    pub ny: usize,
    pub x0: f64,
    pub y0: f64,
    pub dx: f64,
    pub dy: f64,
    /// Highest known surface per node, row-major with x fastest; `NaN` = unknown.
    pub top: Vec<f64>,
    /// The DTM heights where measured (`NaN` elsewhere), for heights above ground.
    pub ground: Vec<f64>,
    /// The terrain a height limit is measured from ([`Self::highest_ground_within`]): the DTM, or
    /// for rasters, whose surface model is the highest *terrain* sample behind each node, that
    /// ([`Self::surface_is_terrain`]).
    pub limit_ground: Vec<f64>,
    /// Gap nodes given the highest known sample around them ([`RawTerrain::fill_gaps`]).
    pub gaps_filled: usize,
}

impl RawTerrain {
    /// From a grid, its measured mask (`false` = filled hole) and an optional DSM on the same grid.
    pub fn new(grid: &GridCloud, measured: &[bool], dsm: Option<&[f64]>) -> Result<Self> {
        let n = grid.len();
        if measured.len() != n {
            return Err(Error::input("terrain", format!("measured mask has {} entries for {n} nodes", measured.len())));
        }
        if let Some(d) = dsm
            && d.len() != n
        {
            return Err(Error::input("terrain", format!("DSM has {} entries for {n} nodes", d.len())));
        }
        let ground: Vec<f64> = (0..n).map(|k| if measured[k] { grid.z[k] } else { f64::NAN }).collect();
        let top = (0..n)
            .map(|k| {
                let s = dsm.map(|d| d[k]).filter(|v| v.is_finite());
                match (ground[k].is_finite(), s) {
                    (true, Some(s)) => ground[k].max(s),
                    (true, None) => ground[k],
                    (false, Some(s)) => s,
                    (false, None) => f64::NAN,
                }
            })
            .collect();
        Ok(RawTerrain {
            nx: grid.nx,
            ny: grid.ny,
            x0: grid.x0,
            y0: grid.y0,
            dx: grid.dx,
            dy: grid.dy,
            top,
            limit_ground: ground.clone(),
            ground,
            gaps_filled: 0,
        })
    }

    /// Marks the surface model as terrain, not returns above it: a resampled raster's highest
    /// source sample behind each node is ground (a coarse DEM's node can sit tens of metres
    /// below a sample beside it), where a point cloud's highest return is a tree, a roof or a
    /// bird. Height limits are then measured from it.
    pub fn surface_is_terrain(mut self) -> Self {
        self.limit_ground = self.top.clone();
        self
    }

    /// Gives every unknown node that has a known node within `r` metres the highest known sample
    /// within `r` (conservative for clearance: a gap is taken to be as high as the highest thing
    /// beside it). Ground heights stay unknown: no cell is centred on a gap. Returns how many.
    pub fn fill_gaps(&mut self, r: f64) -> usize {
        let (wi, wj) = ((r / self.dx).floor() as i64, (r / self.dy).floor() as i64);
        if r <= 0.0 || (wi == 0 && wj == 0) {
            return 0;
        }
        let (nx, ny) = (self.nx as i64, self.ny as i64);
        let mut fills = Vec::new();
        for j in 0..ny {
            for i in 0..nx {
                if self.top[(j * nx + i) as usize].is_finite() {
                    continue;
                }
                let mut hi = f64::NEG_INFINITY;
                for b in (j - wj).max(0)..=(j + wj).min(ny - 1) {
                    for a in (i - wi).max(0)..=(i + wi).min(nx - 1) {
                        let d = ((a - i) as f64 * self.dx).hypot((b - j) as f64 * self.dy);
                        let v = self.top[(b * nx + a) as usize];
                        if d <= r && v.is_finite() {
                            hi = hi.max(v);
                        }
                    }
                }
                if hi.is_finite() {
                    fills.push(((j * nx + i) as usize, hi));
                }
            }
        }
        for &(k, v) in &fills {
            self.top[k] = v;
        }
        self.gaps_filled += fills.len();
        fills.len()
    }

    /// Share of the grid nodes inside `r` that are unknown; a rectangle holding no node counts
    /// the nodes of the cells it touches, and a rectangle beyond the data counts as unknown.
    pub fn unknown_share(&self, r: &crate::terrain::Rect) -> f64 {
        let fx = |x: f64| (x - self.x0) / self.dx;
        let fy = |y: f64| (y - self.y0) / self.dy;
        let (i0, i1) = (fx(r.x_min).ceil(), fx(r.x_max).floor());
        let (j0, j1) = (fy(r.y_min).ceil(), fy(r.y_max).floor());
        let (i0, i1) = if i1 < i0 { (fx(r.x_min).floor(), fx(r.x_max).ceil()) } else { (i0, i1) };
        let (j0, j1) = if j1 < j0 { (fy(r.y_min).floor(), fy(r.y_max).ceil()) } else { (j0, j1) };
        if ![i0, i1, j0, j1].iter().all(|v| v.is_finite()) || i1 < i0 || j1 < j0 {
            return 1.0;
        }
        // Nodes of the rectangle, in all (as a float: a rectangle far larger than the grid must not
        // be walked), and the known ones, counted over the part inside the grid only.
        let n = (i1 - i0 + 1.0) * (j1 - j0 + 1.0);
        let (ci0, ci1) = (i0.max(0.0), i1.min(self.nx as f64 - 1.0));
        let (cj0, cj1) = (j0.max(0.0), j1.min(self.ny as f64 - 1.0));
        let mut known = 0usize;
        if ci0 <= ci1 && cj0 <= cj1 {
            for j in cj0 as usize..=cj1 as usize {
                for i in ci0 as usize..=ci1 as usize {
                    known += self.top[j * self.nx + i].is_finite() as usize;
                }
            }
        }
        1.0 - known as f64 / n
    }

    /// The sample spacing legs are sampled at: the smaller grid spacing.
    pub fn spacing(&self) -> f64 {
        self.dx.min(self.dy)
    }

    /// The grid cell holding `(x, y)`: its lower-left node, or `None` outside the data.
    fn cell_of(&self, x: f64, y: f64) -> Option<(usize, usize)> {
        let fx = (x - self.x0) / self.dx;
        let fy = (y - self.y0) / self.dy;
        let eps = 1e-9;
        if !(fx >= -eps && fy >= -eps && fx <= (self.nx - 1) as f64 + eps && fy <= (self.ny - 1) as f64 + eps) {
            return None;
        }
        let i = (fx.max(0.0).floor() as usize).min(self.nx - 2);
        let j = (fy.max(0.0).floor() as usize).min(self.ny - 2);
        Some((i, j))
    }

    /// The ground height (DTM, bilinear between the cell's measured corners) at `(x, y)`, or
    /// `None` over unknown ground.
    pub fn ground_at(&self, x: f64, y: f64) -> Option<f64> {
        let (i, j) = self.cell_of(x, y)?;
        let tx = ((x - self.x0) / self.dx - i as f64).clamp(0.0, 1.0);
        let ty = ((y - self.y0) / self.dy - j as f64).clamp(0.0, 1.0);
        let g = |a: usize, b: usize| self.ground[b * self.nx + a];
        let v = (1.0 - tx) * (1.0 - ty) * g(i, j)
            + tx * (1.0 - ty) * g(i + 1, j)
            + (1.0 - tx) * ty * g(i, j + 1)
            + tx * ty * g(i + 1, j + 1);
        v.is_finite().then_some(v)
    }

    /// The highest ground ([`Self::limit_ground`]: the DTM, not a point cloud's returns) at the
    /// nodes within horizontal distance `r` of `(x, y)` and the corners of its grid cell,
    /// ignoring unknown nodes; `None` when none is known. The ground a height limit is measured
    /// from near steep terrain.
    pub fn highest_ground_within(&self, x: f64, y: f64, r: f64) -> Option<f64> {
        if !(x.is_finite() && y.is_finite() && r.is_finite()) {
            return None;
        }
        let fi = |v: f64| ((v - self.x0) / self.dx).clamp(0.0, (self.nx - 1) as f64);
        let fj = |v: f64| ((v - self.y0) / self.dy).clamp(0.0, (self.ny - 1) as f64);
        let (i0, i1) = (fi(x - r).floor() as usize, fi(x + r).ceil() as usize);
        let (j0, j1) = (fj(y - r).floor() as usize, fj(y + r).ceil() as usize);
        let (ci, cj) = (fi(x).floor() as usize, fj(y).floor() as usize);
        let mut hi = f64::NEG_INFINITY;
        for j in j0..=j1 {
            for i in i0..=i1 {
                let (px, py) = (self.x0 + i as f64 * self.dx, self.y0 + j as f64 * self.dy);
                let corner = (i == ci || i == ci + 1) && (j == cj || j == cj + 1);
                let v = self.limit_ground[j * self.nx + i];
                if v.is_finite() && (corner || (px - x).hypot(py - y) <= r) {
                    hi = hi.max(v);
                }
            }
        }
        hi.is_finite().then_some(hi)
    }

    /// The highest sample within horizontal distance `r` of `(x, y)` or at a corner of its grid
    /// cell, by direct scan: `None` when any of them is unknown or `(x, y)` is outside the data.
    /// This is the checker's definition; the planner uses the stricter [`Envelope`].
    pub fn highest_within(&self, x: f64, y: f64, r: f64) -> Option<f64> {
        let (ci, cj) = self.cell_of(x, y)?;
        let mut hi = f64::NEG_INFINITY;
        for (a, b) in [(ci, cj), (ci + 1, cj), (ci, cj + 1), (ci + 1, cj + 1)] {
            let v = self.top[b * self.nx + a];
            if !v.is_finite() {
                return None;
            }
            hi = hi.max(v);
        }
        // a disk that reaches beyond the data holds unknown ground
        let (xe, ye) = (self.x0 + (self.nx - 1) as f64 * self.dx, self.y0 + (self.ny - 1) as f64 * self.dy);
        let eps = 1e-9;
        if x - r < self.x0 - eps || y - r < self.y0 - eps || x + r > xe + eps || y + r > ye + eps {
            return None;
        }
        let i0 = ((x - r - self.x0) / self.dx).ceil().max(0.0) as usize;
        let i1 = (((x + r - self.x0) / self.dx).floor().max(0.0) as usize).min(self.nx - 1);
        let j0 = ((y - r - self.y0) / self.dy).ceil().max(0.0) as usize;
        let j1 = (((y + r - self.y0) / self.dy).floor().max(0.0) as usize).min(self.ny - 1);
        for j in j0..=j1 {
            let py = self.y0 + j as f64 * self.dy;
            for i in i0..=i1 {
                let px = self.x0 + i as f64 * self.dx;
                if (px - x).hypot(py - y) <= r {
                    let v = self.top[j * self.nx + i];
                    if !v.is_finite() {
                        return None;
                    }
                    hi = hi.max(v);
                }
            }
        }
        Some(hi)
    }
}

/// The planner's clearance envelope: per node the highest sample within a square of half-side
/// `r + cell diagonal` (`+∞` when any sample there is unknown or the square leaves the data).
/// Queried at the four corners of a point's cell, it bounds [`RawTerrain::highest_within`] from
/// above (every sample within r of p is within r + diagonal of each corner of p's cell).
#[derive(Debug, Clone)]
pub struct Envelope<'a> {
    raw: &'a RawTerrain,
    hi: Vec<f64>,
    /// Half-widths of the window of nodes each envelope value is the highest of.
    window: [usize; 2],
}

impl<'a> Envelope<'a> {
    /// The distance from a point to the farthest corner of the window of nodes its obstacle
    /// height is taken over: everything an obstacle it reports can come from lies within it.
    pub fn window_radius_m(&self) -> f64 {
        (self.window[0] as f64 * self.raw.dx).hypot(self.window[1] as f64 * self.raw.dy)
    }

    /// Builds the envelope of `raw` (borrowed, not copied) for safety radius `r`.
    pub fn new(raw: &'a RawTerrain, r: f64) -> Self {
        let reach = r + raw.dx.hypot(raw.dy);
        let wx = (reach / raw.dx).ceil() as usize;
        let wy = (reach / raw.dy).ceil() as usize;
        let (nx, ny) = (raw.nx, raw.ny);
        // Unknown samples are +∞, so they dominate every max they enter.
        let top: Vec<f64> = raw.top.iter().map(|v| if v.is_finite() { *v } else { f64::INFINITY }).collect();
        let mut rows = vec![0.0; nx * ny];
        for j in 0..ny {
            sliding_max(&top[j * nx..(j + 1) * nx], wx, &mut rows[j * nx..(j + 1) * nx]);
        }
        let mut hi = vec![0.0; nx * ny];
        let mut col = vec![0.0; ny];
        let mut out = vec![0.0; ny];
        for i in 0..nx {
            for j in 0..ny {
                col[j] = rows[j * nx + i];
            }
            sliding_max(&col, wy, &mut out);
            for j in 0..ny {
                hi[j * nx + i] = out[j];
            }
        }
        Envelope { raw, hi, window: [wx, wy] }
    }

    /// The raw terrain behind the envelope.
    pub fn raw(&self) -> &'a RawTerrain {
        self.raw
    }

    /// An upper bound on the highest sample within r of `(x, y)`; `None` over unknown ground.
    pub fn obstacle(&self, x: f64, y: f64) -> Option<f64> {
        let (i, j) = self.raw.cell_of(x, y)?;
        let nx = self.raw.nx;
        let v = [(i, j), (i + 1, j), (i, j + 1), (i + 1, j + 1)]
            .iter()
            .map(|&(a, b)| self.hi[b * nx + a])
            .fold(f64::NEG_INFINITY, f64::max);
        v.is_finite().then_some(v)
    }
}

/// `out[k] = max(a[k−w ..= k+w])`, `+∞` where the window leaves `a` (no data beyond the grid).
fn sliding_max(a: &[f64], w: usize, out: &mut [f64]) {
    let n = a.len();
    // monotone deque of indices with decreasing values
    let mut dq: std::collections::VecDeque<usize> = std::collections::VecDeque::new();
    let mut next = 0;
    for k in 0..n {
        let hi_end = k + w;
        while next <= hi_end.min(n - 1) {
            while dq.back().is_some_and(|&b| a[b] <= a[next]) {
                dq.pop_back();
            }
            dq.push_back(next);
            next += 1;
        }
        while dq.front().is_some_and(|&f| f + w < k) {
            dq.pop_front();
        }
        out[k] = if k < w || hi_end >= n { f64::INFINITY } else { a[dq[0]] };
    }
}

/// A leg as it will be flown: its end points and the vertices between them (empty when straight).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FlownLeg {
    /// Intermediate points (ENU metres) where the leg is raised over the terrain; empty: straight.
    pub via: Vec<[f64; 3]>,
    /// Length of the polyline from start through `via` to end, metres.
    pub length_m: f64,
}

/// Why a leg cannot be flown.
#[derive(Debug, Clone, PartialEq)]
pub enum LegProblem {
    /// A sampled point at this position is over unknown ground.
    Unknown([f64; 2]),
    /// The straight leg falls short (only reported when raising is not allowed): the lowest
    /// clearance and where.
    TooLow { clearance_m: f64, at: [f64; 3], obstacle_m: f64 },
    /// The leg enters a no-fly zone or comes within the safety radius of one.
    NoFly,
}

/// Plans the leg from `a` to `b`: straight when it keeps `clearance`, raised over the upper hull
/// of the required heights otherwise (when `raise`), or the problem found.
pub fn plan_leg(env: &Envelope, a: [f64; 3], b: [f64; 3], clearance: f64, raise: bool) -> Result<FlownLeg, LegProblem> {
    let lh = (b[0] - a[0]).hypot(b[1] - a[1]);
    let step = env.raw.spacing();
    let k = (lh / step).ceil().max(1.0) as usize;
    // required heights at interior samples (s, q)
    let mut req: Vec<(f64, f64)> = Vec::with_capacity(k + 1);
    let mut worst: Option<(f64, [f64; 3], f64)> = None;
    for t in 0..=k {
        let f = t as f64 / k as f64;
        let (x, y) = (a[0] + f * (b[0] - a[0]), a[1] + f * (b[1] - a[1]));
        let z = a[2] + f * (b[2] - a[2]);
        let Some(o) = env.obstacle(x, y) else { return Err(LegProblem::Unknown([x, y])) };
        let c = z - o;
        if worst.is_none_or(|w| c < w.0) {
            worst = Some((c, [x, y, z], o));
        }
        if t > 0 && t < k {
            req.push((f * lh, o + clearance));
        }
    }
    let straight = (b[0] - a[0]).hypot(b[1] - a[1]).hypot(b[2] - a[2]);
    let (wc, at, o) = worst.expect("at least two samples");
    if wc >= clearance - 1e-9 {
        return Ok(FlownLeg { via: Vec::new(), length_m: straight });
    }
    if !raise {
        return Err(LegProblem::TooLow { clearance_m: wc, at, obstacle_m: o });
    }
    // upper convex hull of (0, a.z), the required points above the chord, (lh, b.z)
    let mut pts = Vec::with_capacity(req.len() + 2);
    pts.push((0.0, a[2]));
    pts.extend(req.into_iter().filter(|&(s, q)| q > a[2] + (s / lh.max(1e-12)) * (b[2] - a[2])));
    pts.push((lh, b[2]));
    let mut hull: Vec<(f64, f64)> = Vec::with_capacity(pts.len());
    for p in pts {
        while hull.len() >= 2 {
            let (o1, o2) = (hull[hull.len() - 2], hull[hull.len() - 1]);
            // keep only right turns (upper hull, left to right)
            let cross = (o2.0 - o1.0) * (p.1 - o1.1) - (o2.1 - o1.1) * (p.0 - o1.0);
            if cross >= 0.0 {
                hull.pop();
            } else {
                break;
            }
        }
        hull.push(p);
    }
    let (ux, uy) = if lh > 0.0 { ((b[0] - a[0]) / lh, (b[1] - a[1]) / lh) } else { (0.0, 0.0) };
    let via: Vec<[f64; 3]> = hull[1..hull.len() - 1].iter().map(|&(s, q)| [a[0] + s * ux, a[1] + s * uy, q]).collect();
    let mut length = 0.0;
    let mut prev = a;
    for p in via.iter().chain(std::iter::once(&b)) {
        length += (p[0] - prev[0]).hypot(p[1] - prev[1]).hypot(p[2] - prev[2]);
        prev = *p;
    }
    Ok(FlownLeg { via, length_m: length })
}

/// The lowest clearance found along a flown path, and where.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct LowestPoint {
    /// Clearance above the highest sample within the safety radius, metres.
    pub clearance_m: f64,
    /// Where (ENU metres).
    pub at: [f64; 3],
    /// The highest sample within the safety radius there, metres.
    pub obstacle_m: f64,
}

/// The independent clearance check of a flown polyline: samples every segment at the grid
/// spacing and scans the raw samples within the safety radius of each point directly (not the
/// planner's envelope). Errors name the first point over unknown ground.
pub fn verify_flight(raw: &RawTerrain, path: &[[f64; 3]], r: f64) -> Result<Option<LowestPoint>, [f64; 2]> {
    let mut low: Option<LowestPoint> = None;
    let step = raw.spacing();
    for w in path.windows(2) {
        let (a, b) = (w[0], w[1]);
        let lh = (b[0] - a[0]).hypot(b[1] - a[1]).max((b[2] - a[2]).abs());
        let k = (lh / step).ceil().max(1.0) as usize;
        for t in 0..=k {
            let f = t as f64 / k as f64;
            let p = [a[0] + f * (b[0] - a[0]), a[1] + f * (b[1] - a[1]), a[2] + f * (b[2] - a[2])];
            let o = raw.highest_within(p[0], p[1], r).ok_or([p[0], p[1]])?;
            let c = p[2] - o;
            if low.is_none_or(|l| c < l.clearance_m) {
                low = Some(LowestPoint { clearance_m: c, at: p, obstacle_m: o });
            }
        }
    }
    Ok(low)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn grid(nx: usize, ny: usize, d: f64, f: impl Fn(f64, f64) -> f64) -> GridCloud {
        let z =
            (0..ny).flat_map(|j| (0..nx).map(move |i| (i, j))).map(|(i, j)| f(i as f64 * d, j as f64 * d)).collect();
        GridCloud::new(nx, ny, 0.0, 0.0, d, d, z).unwrap()
    }

    #[test]
    fn sliding_max_matches_brute_force() {
        let a: Vec<f64> = (0..37).map(|k| ((k * 7919) % 31) as f64).collect();
        for w in 0..6 {
            let mut out = vec![0.0; a.len()];
            sliding_max(&a, w, &mut out);
            for k in 0..a.len() {
                let want = if k < w || k + w >= a.len() {
                    f64::INFINITY
                } else {
                    a[k - w..=k + w].iter().cloned().fold(f64::NEG_INFINITY, f64::max)
                };
                assert_eq!(out[k], want, "w {w} k {k}");
            }
        }
    }

    #[test]
    fn envelope_is_never_below_the_direct_scan() {
        let g =
            grid(80, 70, 2.0, |x, y| 20.0 * ((x / 17.0).sin() * (y / 13.0).cos()) + if x > 90.0 { 60.0 } else { 0.0 });
        let raw = RawTerrain::new(&g, &vec![true; g.len()], None).unwrap();
        let r = 7.0;
        let env = Envelope::new(&raw, r);
        let mut compared = 0;
        for k in 0..400 {
            let x = 1.0 + (k as f64 * 0.618_034 % 1.0) * 156.0;
            let y = 1.0 + (k as f64 * 0.414_214 % 1.0) * 136.0;
            match (env.obstacle(x, y), raw.highest_within(x, y, r)) {
                (Some(e), Some(d)) => {
                    assert!(e >= d - 1e-12, "envelope {e} below direct {d} at ({x}, {y})");
                    compared += 1;
                }
                (None, _) => {} // planner stricter near the edge
                (Some(_), None) => panic!("planner claims known ground the checker does not at ({x}, {y})"),
            }
        }
        assert!(compared > 250, "{compared}");
    }

    /// The share of unknown nodes under a rectangle, against a walk over every node of it; a
    /// rectangle millions of spacings across (a degree grid read as metres: 130 m cells over
    /// 0.0003-unit spacing) is counted without walking it.
    #[test]
    fn unknown_share_counts_outside_nodes_without_walking_them() {
        let g = grid(30, 20, 1.0, |_, _| 5.0);
        let mut measured = vec![true; g.len()];
        for k in [0, 31, 45, 200, 599] {
            measured[k] = false;
        }
        let raw = RawTerrain::new(&g, &measured, None).unwrap();
        let walk = |r: &crate::terrain::Rect| {
            let (i0, i1) = (r.x_min.ceil() as i64, r.x_max.floor() as i64);
            let (j0, j1) = (r.y_min.ceil() as i64, r.y_max.floor() as i64);
            let (mut n, mut unknown) = (0, 0);
            for j in j0..=j1 {
                for i in i0..=i1 {
                    n += 1;
                    let inside = i >= 0 && j >= 0 && i < 30 && j < 20;
                    unknown += (!inside || !measured[j as usize * 30 + i as usize]) as usize;
                }
            }
            unknown as f64 / n as f64
        };
        for (x0, x1, y0, y1) in
            [(0.0, 29.0, 0.0, 19.0), (-5.2, 3.5, -2.0, 4.0), (10.0, 40.0, 15.0, 25.0), (2.0, 8.0, 1.0, 3.0)]
        {
            let r = crate::terrain::Rect { x_min: x0, x_max: x1, y_min: y0, y_max: y1 };
            let (a, b) = (raw.unknown_share(&r), walk(&r));
            assert!((a - b).abs() < 1e-12, "{r:?}: {a} against {b}");
        }
        let tiny = grid(30, 20, 0.000_277_8, |_, _| 5.0);
        let raw = RawTerrain::new(&tiny, &vec![true; tiny.len()], None).unwrap();
        let r = crate::terrain::Rect { x_min: -65.0, x_max: 65.0, y_min: -65.0, y_max: 65.0 };
        let share = raw.unknown_share(&r);
        assert!(share > 0.999_999 && share < 1.0, "{share}");
    }

    #[test]
    fn unknown_nodes_and_outside_are_unknown() {
        let g = grid(30, 30, 1.0, |_, _| 5.0);
        let mut measured = vec![true; g.len()];
        measured[15 * 30 + 15] = false;
        let raw = RawTerrain::new(&g, &measured, None).unwrap();
        assert_eq!(raw.highest_within(15.2, 15.3, 0.5), None);
        assert_eq!(raw.highest_within(10.0, 10.0, 2.0), Some(5.0));
        assert_eq!(raw.highest_within(-1.0, 10.0, 2.0), None);
        assert_eq!(raw.highest_within(1.0, 10.0, 2.0), None, "disk reaches beyond the data");
        let env = Envelope::new(&raw, 2.0);
        assert_eq!(env.obstacle(15.5, 15.5), None);
        assert!(env.obstacle(8.0, 8.0).is_some());
        // a DSM return makes a filled DTM node known, at the DSM height
        let mut dsm = vec![f64::NAN; g.len()];
        dsm[15 * 30 + 15] = 25.0;
        let raw = RawTerrain::new(&g, &measured, Some(&dsm)).unwrap();
        assert_eq!(raw.highest_within(15.2, 15.3, 0.5), Some(25.0));
        assert_eq!(raw.ground_at(15.2, 15.3), None, "ground under the tree is still unknown");
    }

    #[test]
    fn small_gaps_take_their_highest_neighbour_and_large_voids_stay_unknown() {
        let g = grid(40, 40, 1.0, |x, _| x);
        let mut measured = vec![true; g.len()];
        measured[20 * 40 + 20] = false; // a one-node gap
        for j in 0..40 {
            for i in 0..12 {
                measured[j * 40 + i] = false; // a 12 m wide void along the west edge
            }
        }
        let mut raw = RawTerrain::new(&g, &measured, None).unwrap();
        let n = raw.fill_gaps(2.0);
        assert_eq!(raw.top[20 * 40 + 20], 22.0, "the highest known sample within 2 m");
        assert!(raw.ground_at(20.0, 20.0).is_none(), "ground stays unknown");
        // the void's inner nodes (more than 2 m from data) stay unknown, its rim is filled
        assert!(!raw.top[20 * 40 + 5].is_finite());
        assert_eq!(raw.top[20 * 40 + 11], 13.0);
        assert_eq!(n, 1 + 2 * 40);
    }

    #[test]
    fn a_leg_over_a_wall_is_raised_to_the_clearance_and_no_lower() {
        // a 100 m wall 4 m thick across x = 100
        let g = grid(201, 41, 1.0, |x, _| if (98.0..=102.0).contains(&x) { 100.0 } else { 0.0 });
        let raw = RawTerrain::new(&g, &vec![true; g.len()], None).unwrap();
        let env = Envelope::new(&raw, 5.0);
        let (a, b) = ([20.0, 20.0, 50.0], [180.0, 20.0, 50.0]);
        assert!(matches!(plan_leg(&env, a, b, 30.0, false), Err(LegProblem::TooLow { .. })));
        let leg = plan_leg(&env, a, b, 30.0, true).unwrap();
        assert!(!leg.via.is_empty());
        assert!(leg.length_m > 160.0 + 2.0 * 0.0);
        let mut path = vec![a];
        path.extend(&leg.via);
        path.push(b);
        let low = verify_flight(&raw, &path, 5.0).unwrap().unwrap();
        assert!(low.clearance_m >= 30.0 - 1e-9, "{low:?}");
        // no higher than needed: the top vertex sits at wall + clearance + the envelope's margin
        let top = leg.via.iter().map(|p| p[2]).fold(f64::NEG_INFINITY, f64::max);
        assert!((130.0..=130.0 + 1e-9).contains(&top), "{top}");
        // a clear leg is straight
        let leg = plan_leg(&env, [20.0, 20.0, 50.0], [60.0, 30.0, 55.0], 30.0, false).unwrap();
        assert!(leg.via.is_empty() && (leg.length_m - (40.0f64.hypot(10.0).hypot(5.0))).abs() < 1e-9);
    }
}
