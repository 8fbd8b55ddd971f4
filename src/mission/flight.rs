//! The flight plan over the raw terrain: waypoints checked and repaired (or refused, or dropped
//! over unknown ground), every leg between every pair of nodes planned as it will be flown
//! (straight, or raised over the terrain; see [`super::clearance`]), the legs' lengths closed
//! under shortest paths so the router's matrix is metric, and each route's flown path rebuilt
//! for the exports and the independent checker.

use serde::{Deserialize, Serialize};

use super::clearance::{Envelope, LegProblem, OnUnknown, OnViolation, SafetySettings, plan_leg};
use super::waypoints::{View, Waypoint, pointing};
use crate::{Error, Result};

/// What was done to one waypoint.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct WaypointRepair {
    pub id: usize,
    pub view: View,
    /// `lifted` (along the view ray), `nadir` (normal view over unknown or too-low ground replaced
    /// by the cell's vertical-view waypoint, lifted if needed).
    pub action: String,
    pub from: [f64; 3],
    pub to: [f64; 3],
    /// The highest raw sample within the safety radius of the planned position, if known.
    pub obstacle_m: Option<f64>,
    /// Clearance before the repair (if known) and after it.
    pub clearance_before_m: Option<f64>,
    pub clearance_after_m: f64,
}

/// A cell left out of the mission, and why.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DroppedCell {
    pub id: usize,
    pub col: usize,
    pub row: usize,
    pub reason: String,
}

/// The waypoints of one view after the clearance check.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct SafeWaypoints {
    pub waypoints: Vec<Waypoint>,
    pub repairs: Vec<WaypointRepair>,
    pub dropped: Vec<DroppedCell>,
    /// Lowest waypoint clearance (planner's envelope, metres).
    pub min_clearance_m: Option<f64>,
}

/// Lifts `p` along `dir` (unit vector) from stand-off `h` until it keeps the clearance, in steps
/// of a quarter grid spacing up to `h_max`; `None` if it never does over known ground.
fn lift_along(env: &Envelope, ground: [f64; 3], dir: [f64; 3], h: f64, h_max: f64, c: f64) -> Option<([f64; 3], f64)> {
    let step = 0.25 * env.raw().spacing();
    let mut t = h;
    while t <= h_max {
        let p = [ground[0] + t * dir[0], ground[1] + t * dir[1], ground[2] + t * dir[2]];
        let o = env.obstacle(p[0], p[1])?;
        if p[2] - o >= c {
            // vertical: lift exactly to the clearance
            if dir[0] == 0.0 && dir[1] == 0.0 {
                return Some(([p[0], p[1], p[2].max(o + c)], o));
            }
            return Some((p, o));
        }
        if dir[0] == 0.0 && dir[1] == 0.0 {
            return Some(([p[0], p[1], o + c], o));
        }
        t += step;
    }
    None
}

/// Checks and repairs the waypoints of one view against the raw terrain.
///
/// `h_m` is the planned stand-off; `ground_z_model` of each waypoint is its model ground point.
/// Repairs lift along the view ray (at most to a stand-off of `h + relief + clearance`), and a
/// normal-view waypoint that cannot be repaired on its ray falls back to nadir above the cell.
/// Cells whose centre is over unknown ground are dropped (or refused, per `on_unknown`). With
/// `on_violation = refuse`, any waypoint short of the clearance is an error naming it.
pub fn check_waypoints(env: &Envelope, wps: &[Waypoint], h_m: f64, s: &SafetySettings) -> Result<SafeWaypoints> {
    let raw = env.raw();
    let relief = raw
        .top
        .iter()
        .filter(|v| v.is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &v| (a.min(v), b.max(v)));
    let h_max = h_m + (relief.1 - relief.0).max(0.0) + s.min_clearance_m;
    let c = s.min_clearance_m;
    let mut out =
        SafeWaypoints { waypoints: Vec::new(), repairs: Vec::new(), dropped: Vec::new(), min_clearance_m: None };
    for w in wps {
        let drop = |why: String, out: &mut SafeWaypoints| -> Result<()> {
            if s.on_unknown == OnUnknown::Refuse {
                return Err(Error::input(
                    "safety.on_unknown",
                    format!("refuse: cell {} (col {}, row {}) {why}", w.id, w.col, w.row),
                ));
            }
            out.dropped.push(DroppedCell { id: w.id, col: w.col, row: w.row, reason: why });
            Ok(())
        };
        // The cell centre must be on known terrain: measured ground, or a surface model's return
        // (a roof, a canopy) where the ground under it was never seen.
        if raw.ground_at(w.ground[0], w.ground[1]).is_none()
            && raw.highest_within(w.ground[0], w.ground[1], 0.0).is_none()
        {
            drop("lies over unknown ground (outside the data, nodata or a filled hole)".into(), &mut out)?;
            continue;
        }
        let obstacle = env.obstacle(w.position[0], w.position[1]);
        let clearance = obstacle.map(|o| w.position[2] - o);
        if let Some(cl) = clearance
            && cl >= c
        {
            out.min_clearance_m = Some(out.min_clearance_m.map_or(cl, |m: f64| m.min(cl)));
            out.waypoints.push(*w);
            continue;
        }
        if s.on_violation == OnViolation::Refuse {
            return Err(Error::input(
                "safety.on_violation",
                format!(
                    "refuse: waypoint {} ({} view) at ({:.1}, {:.1}, {:.1}) {}",
                    w.id,
                    w.view,
                    w.position[0],
                    w.position[1],
                    w.position[2],
                    match obstacle {
                        Some(o) => format!(
                            "has {:.1} m of clearance over terrain at {o:.1} m within {} m, less than min_clearance_m = {c}",
                            w.position[2] - o,
                            s.safety_radius_m
                        ),
                        None => "is over unknown ground".to_string(),
                    }
                ),
            ));
        }
        let dir = [
            (w.position[0] - w.ground[0]) / h_m,
            (w.position[1] - w.ground[1]) / h_m,
            (w.position[2] - w.ground[2]) / h_m,
        ];
        let on_ray = if w.view == View::Vertical {
            lift_along(env, w.ground, [0.0, 0.0, 1.0], h_m, h_max, c)
        } else {
            lift_along(env, w.ground, dir, h_m, h_max, c)
        };
        let (to, o, action, look) = match on_ray {
            Some((p, o)) => (p, o, "lifted", None),
            None => match lift_along(env, w.ground, [0.0, 0.0, 1.0], h_m, h_max, c) {
                Some((p, o)) => (p, o, "nadir", Some((-90.0, 0.0))),
                None => {
                    drop(
                        "has no position with the clearance over known ground on its view ray or above it".into(),
                        &mut out,
                    )?;
                    continue;
                }
            },
        };
        let mut nw = *w;
        nw.position = to;
        if let Some((p, hd)) = look {
            nw.pitch_deg = p;
            nw.heading_deg = hd;
        } else if w.view == View::Normal {
            let l = [w.ground[0] - to[0], w.ground[1] - to[1], w.ground[2] - to[2]];
            if let Some((p, hd)) = pointing(l) {
                nw.pitch_deg = p;
                nw.heading_deg = hd;
            }
        }
        // A lift is bounded by the height limit, measured from the highest ground near the
        // waypoint (the clearance check's reach): a cliff top beside it is ground, but a return
        // standing far above the ground (an unclassified bird, a mast) is not, and a waypoint
        // lifted hundreds of metres over one is not flown: its cell is dropped, naming it.
        // Over the envelope's own window, so the ground counted is all that the obstacle it
        // clears can come from.
        let window = env.window_radius_m();
        if let Some(g) = raw.highest_ground_within(to[0], to[1], window)
            && to[2] - g > s.max_agl_m + 1e-6
        {
            drop(
                format!(
                    "would have to be lifted to {:.1} m above the highest ground within {window:.1} m (to clear \
                     terrain or returns up to {o:.1} m near it), above safety.max_agl_m = {} m; an unclassified \
                     return standing this far above the ground may be noise (classify it 7 or 18)",
                    to[2] - g,
                    s.max_agl_m
                ),
                &mut out,
            )?;
            continue;
        }
        let after = to[2] - o;
        out.min_clearance_m = Some(out.min_clearance_m.map_or(after, |m: f64| m.min(after)));
        out.repairs.push(WaypointRepair {
            id: w.id,
            view: w.view,
            action: action.into(),
            from: w.position,
            to,
            obstacle_m: obstacle,
            clearance_before_m: clearance,
            clearance_after_m: after,
        });
        out.waypoints.push(nw);
    }
    Ok(out)
}

/// Closes the row-major `n1`² lengths `len` under shortest paths (Floyd–Warshall) and returns the
/// next hop of each pair's path (`j` itself for a direct leg). A path via k replaces a length
/// only when shorter by more than a relative 1e-12, so that direct legs stay direct on ties.
///
/// Blocked by rounds of [`FW_BLOCK`] values of k, so that the matrix (136 MB at 2,900 nodes) is
/// streamed once per block rather than once per k: first the block's own rows are relaxed over
/// each of its k in turn, then every other row (in parallel) over the block's k, its columns of
/// the block first. A row may be relaxed with values already shorter than the plain loop's at
/// that step; each is the length of a real path, so the closure is the same shortest paths (up
/// to rounding). Next hops are `u32` (half the traffic of `usize`).
///
/// `cand`: per row, the sorted columns whose length can shorten at all. A straight leg is as
/// short as the straight line between its ends, and any path is at least that long, so only
/// raised and forbidden legs can; rows of few such legs are relaxed on those alone (gathered
/// from row k), with the same result.
fn closure_with_next_hops(len: &mut [f64], n1: usize, cand: Option<&[Vec<u32>]>) -> Vec<u32> {
    use rayon::prelude::*;
    assert!(n1 < u32::MAX as usize && len.len() == n1 * n1);
    assert!(cand.is_none_or(|c| c.len() == n1));
    let mut next: Vec<u32> = (0..n1 * n1).map(|k| (k % n1) as u32).collect();
    // one row relaxed via k (with the row of k given): the plain loop's step, branch-free
    #[inline(always)]
    fn relax(li: &mut [f64], ni: &mut [u32], k: usize, row_k: &[f64]) {
        let (dik, nik) = (li[k], ni[k]);
        if !dik.is_finite() {
            return;
        }
        for ((l, nx), &dkj) in li.iter_mut().zip(ni.iter_mut()).zip(row_k) {
            let via = dik + dkj;
            let better = via < *l * (1.0 - 1e-12);
            *l = if better { via } else { *l };
            *nx = if better { nik } else { *nx };
        }
    }
    let mut block_rows = vec![0.0; FW_BLOCK * n1];
    for k0 in (0..n1).step_by(FW_BLOCK) {
        let k1 = (k0 + FW_BLOCK).min(n1);
        // the block's rows over each of its k in turn (row k is then relaxed over k' < k)
        for k in k0..k1 {
            let row_k = len[k * n1..(k + 1) * n1].to_vec();
            for i in k0..k1 {
                let (li, ni) = (&mut len[i * n1..(i + 1) * n1], &mut next[i * n1..(i + 1) * n1]);
                relax(li, ni, k, &row_k);
            }
        }
        block_rows[..(k1 - k0) * n1].copy_from_slice(&len[k0 * n1..k1 * n1]);
        let rows = &block_rows;
        // every other row over the block's k: first its columns k0..k1 (each d[i][k] then
        // relaxed over the block's other k before it is used), then all of it
        len.par_chunks_mut(n1).zip(next.par_chunks_mut(n1)).enumerate().with_min_len(16).for_each(|(i, (li, ni))| {
            if (k0..k1).contains(&i) {
                return;
            }
            // a row with few entries that can shorten: only those (gathered), else all of it
            let sparse = cand.map(|c| &c[i][..]).filter(|c| c.len() * 4 < n1);
            for k in k0..k1 {
                let row_k = &rows[(k - k0) * n1..(k - k0 + 1) * n1];
                match sparse {
                    Some(c) => {
                        let (a, b) =
                            (c.partition_point(|&j| (j as usize) < k0), c.partition_point(|&j| (j as usize) < k1));
                        relax_at(li, ni, k, row_k, &c[a..b]);
                    }
                    None => relax_part(li, ni, k, row_k, k0, k1),
                }
            }
            for k in k0..k1 {
                let row_k = &rows[(k - k0) * n1..(k - k0 + 1) * n1];
                match sparse {
                    Some(c) => relax_at(li, ni, k, row_k, c),
                    None => relax(li, ni, k, row_k),
                }
            }
        });
    }
    next
}

/// [`closure_with_next_hops`]'s step on the columns `c0..c1` of a row only.
#[inline(always)]
fn relax_part(li: &mut [f64], ni: &mut [u32], k: usize, row_k: &[f64], c0: usize, c1: usize) {
    let (dik, nik) = (li[k], ni[k]);
    if !dik.is_finite() {
        return;
    }
    for j in c0..c1 {
        let via = dik + row_k[j];
        if via < li[j] * (1.0 - 1e-12) {
            li[j] = via;
            ni[j] = nik;
        }
    }
}

/// [`closure_with_next_hops`]'s step on the columns `js` of a row only.
#[inline(always)]
fn relax_at(li: &mut [f64], ni: &mut [u32], k: usize, row_k: &[f64], js: &[u32]) {
    let (dik, nik) = (li[k], ni[k]);
    if !dik.is_finite() {
        return;
    }
    for &j in js {
        let j = j as usize;
        let via = dik + row_k[j];
        if via < li[j] * (1.0 - 1e-12) {
            li[j] = via;
            ni[j] = nik;
        }
    }
}

/// Values of k per round of [`closure_with_next_hops`].
const FW_BLOCK: usize = 64;

/// Every leg between nodes 0..=n (0 = depot) as it will be flown, and the metric closure of
/// their lengths.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct LegPlan {
    /// Nodes: the depot, then the waypoints in instance order (ENU metres).
    pub nodes: Vec<[f64; 3]>,
    /// Raised legs: `(i, j, via)` with i < j, the intermediate points from i to j.
    pub raised: Vec<(usize, usize, Vec<[f64; 3]>)>,
    /// Legs that cannot be flown directly (over unknown ground, or too low with repairs off).
    pub forbidden: Vec<(usize, usize)>,
    /// Legs whose shortest flown path passes over other nodes: `(i, j, chain)`, the nodes strictly
    /// between i and j in flying order from i (i < j).
    pub detours: Vec<(usize, usize, Vec<usize>)>,
    /// Leg lengths as flown (after closure), row-major (n+1)²; `forbidden_m` where none exists.
    pub length_m: Vec<f64>,
    /// The value given to legs with no flyable path (greater than any route bound).
    pub forbidden_m: f64,
    /// Nodes 0..routed are the depot and the waypoints; the rest are transit nodes (no-fly
    /// zones' corners) that paths may turn at but routes never visit.
    #[serde(default)]
    pub routed: usize,
}

impl LegPlan {
    /// Plans every leg (in parallel) and closes the lengths under shortest paths.
    pub fn new(env: &Envelope, nodes: Vec<[f64; 3]>, s: &SafetySettings, forbidden_m: f64) -> Result<Self> {
        let routed = nodes.len();
        Self::with_zones(env, nodes, routed, &[], s, forbidden_m)
    }

    /// [`LegPlan::new`] around no-fly zones: a leg that enters a zone or comes within the safety
    /// radius of one is not flown directly, and shortest paths may turn at transit nodes (nodes
    /// given after the depot and waypoints, not visited by routes: the zones' corner points).
    pub fn with_zones(
        env: &Envelope,
        nodes: Vec<[f64; 3]>,
        routed: usize,
        zones: &[super::area::Polygon],
        s: &SafetySettings,
        forbidden_m: f64,
    ) -> Result<Self> {
        use rayon::prelude::*;
        let n1 = nodes.len();
        let raise = s.on_violation == OnViolation::Repair;
        let pairs: Vec<(usize, usize)> = (0..n1).flat_map(|i| (i + 1..n1).map(move |j| (i, j))).collect();
        let planned: Vec<_> = pairs
            .par_iter()
            .map(|&(i, j)| {
                let (a, b) = ([nodes[i][0], nodes[i][1]], [nodes[j][0], nodes[j][1]]);
                if zones.iter().any(|z| !z.segment_clear(a, b, s.safety_radius_m)) {
                    return (i, j, Err(LegProblem::NoFly));
                }
                (i, j, plan_leg(env, nodes[i], nodes[j], s.min_clearance_m, raise))
            })
            .collect();
        let mut len = vec![f64::INFINITY; n1 * n1];
        let mut raised = Vec::new();
        let mut forbidden = Vec::new();
        for k in 0..n1 {
            len[k * n1 + k] = 0.0;
        }
        for (i, j, r) in planned {
            match r {
                Ok(leg) => {
                    len[i * n1 + j] = leg.length_m;
                    len[j * n1 + i] = leg.length_m;
                    if !leg.via.is_empty() {
                        raised.push((i, j, leg.via));
                    }
                }
                Err(_) => forbidden.push((i, j)),
            }
        }
        // Floyd–Warshall with next hops: flying i → j over k (without a capture) is a real path.
        // only raised and forbidden legs can shorten (a straight leg is the straight line)
        let mut cand: Vec<Vec<u32>> = vec![Vec::new(); n1];
        for (i, j) in raised.iter().map(|r| (r.0, r.1)).chain(forbidden.iter().copied()) {
            cand[i].push(j as u32);
            cand[j].push(i as u32);
        }
        for c in &mut cand {
            c.sort_unstable();
        }
        let next = closure_with_next_hops(&mut len, n1, Some(&cand));
        let mut detours = Vec::new();
        for i in 0..n1 {
            for j in i + 1..n1 {
                if len[i * n1 + j].is_finite() && next[i * n1 + j] as usize != j {
                    let mut chain = Vec::new();
                    let mut u = next[i * n1 + j] as usize;
                    while u != j && chain.len() <= n1 {
                        chain.push(u);
                        u = next[u * n1 + j] as usize;
                    }
                    detours.push((i, j, chain));
                }
            }
        }
        for v in len.iter_mut() {
            if !v.is_finite() {
                *v = forbidden_m;
            }
        }
        Ok(LegPlan { nodes, raised, forbidden, detours, length_m: len, forbidden_m, routed })
    }

    /// The flown path of the leg from node `i` to node `j`: intermediate points (vias of raised
    /// legs, and the nodes passed over on a detour, without capture), excluding both ends.
    pub fn leg_path(&self, i: usize, j: usize) -> Vec<[f64; 3]> {
        let (a, b, rev) = if i < j { (i, j, false) } else { (j, i, true) };
        let chain: Vec<usize> =
            self.detours.iter().find(|d| d.0 == a && d.1 == b).map(|d| d.2.clone()).unwrap_or_default();
        let mut hops = vec![a];
        hops.extend(chain);
        hops.push(b);
        let mut pts = Vec::new();
        for w in hops.windows(2) {
            let (u, v) = (w[0], w[1]);
            let (p, q) = if u < v { (u, v) } else { (v, u) };
            let mut via = self.raised.iter().find(|r| r.0 == p && r.1 == q).map(|r| r.2.clone()).unwrap_or_default();
            if u > v {
                via.reverse();
            }
            pts.extend(via);
            if v != b {
                pts.push(self.nodes[v]);
            }
        }
        if rev {
            pts.reverse();
        }
        pts
    }

    /// The whole flown path of a route (node indices 1..=n in flying order), depot to depot.
    pub fn route_path(&self, route: &[usize]) -> Vec<[f64; 3]> {
        let mut seq = vec![0];
        seq.extend_from_slice(route);
        seq.push(0);
        let mut pts = vec![self.nodes[0]];
        for w in seq.windows(2) {
            pts.extend(self.leg_path(w[0], w[1]));
            pts.push(self.nodes[w[1]]);
        }
        pts
    }
}

/// One route as it will be flown, checked over the raw terrain by [`verify_route`].
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct FlownRoute {
    pub uav: usize,
    /// The take-off column (from the clearance height above the highest sample around the
    /// take-off point up to the depot node), the route depot → … → depot with raised legs and detours, and the column back down.
    pub path: Vec<[f64; 3]>,
    /// The intermediate points of each leg (raised legs' vertices, nodes passed over on a
    /// detour), in flying order: leg k ends at the route's k-th waypoint, the last leg at the
    /// depot. Exports fly them as plain waypoints, without a capture.
    #[serde(default)]
    pub legs: Vec<Vec<[f64; 3]>>,
    /// Whether `path` starts and ends with the take-off column's base (else at the depot node,
    /// when the mission altitude is below the clearance above the take-off point).
    #[serde(default)]
    pub takeoff_column: bool,
    /// Lowest clearance along the route from depot node to depot node (raw samples within the
    /// safety radius, scanned directly); the take-off column is checked too, on its own.
    pub lowest: Option<super::clearance::LowestPoint>,
    /// Length of the path between the depot nodes recomputed from its geometry, metres.
    pub flown_length_m: f64,
    /// Highest height above the raw ground along the path, metres (`None` if never over
    /// measured ground).
    pub max_agl_m: Option<f64>,
    /// What the check found wrong; empty when the route keeps the clearance everywhere.
    pub violations: Vec<String>,
    /// The terrain under the path from depot to depot, for profile plots: `(distance flown,
    /// raw ground, highest raw sample within the safety radius)`, `None` where unknown, at the
    /// grid spacing, thinned to at most [`PROFILE_POINTS`] by keeping each
    /// bin's highest obstacle.
    #[serde(default)]
    pub profile: Vec<(f64, Option<f64>, Option<f64>)>,
}

/// Most points kept in a [`FlownRoute::profile`].
pub const PROFILE_POINTS: usize = 2000;

/// Checks one route (node indices 1..=n) as flown, trusting only the raw terrain and the
/// geometry: every point of the path (and the take-off column) is sampled at the grid spacing
/// and must keep `min_clearance_m` above the highest raw sample within the safety radius, over
/// known ground; no segment may cross a no-fly zone; the flown length plus the holds must equal
/// `router_length_m` (the length the router was given and bounded by D).
pub fn verify_route(
    raw: &super::clearance::RawTerrain,
    plan: &LegPlan,
    uav: usize,
    route: &[usize],
    s: &SafetySettings,
    takeoff_ground: [f64; 3],
    hold_m: f64,
    router_length_m: f64,
    zones: &[(String, super::area::Polygon)],
) -> FlownRoute {
    use super::clearance::verify_flight;
    let mut violations = Vec::new();
    let body = plan.route_path(route);
    let mut seq = vec![0];
    seq.extend_from_slice(route);
    seq.push(0);
    let legs: Vec<Vec<[f64; 3]>> = seq.windows(2).map(|w| plan.leg_path(w[0], w[1])).collect();
    let flown_length_m: f64 =
        body.windows(2).map(|w| (w[1][0] - w[0][0]).hypot(w[1][1] - w[0][1]).hypot(w[1][2] - w[0][2])).sum();
    let depot = plan.nodes[0];
    // Below the clearance above the highest sample around the take-off point the UAV is taking
    // off or landing, necessarily near the ground; from there up the column must keep it.
    let around = raw.highest_within(takeoff_ground[0], takeoff_ground[1], s.safety_radius_m);
    if around.is_none() {
        violations.push(format!(
            "UAV {uav}: the take-off point ({:.1}, {:.1}) has unknown ground within {} m",
            takeoff_ground[0], takeoff_ground[1], s.safety_radius_m
        ));
    }
    let base = around.unwrap_or(takeoff_ground[2]).max(takeoff_ground[2]);
    let column_base = [takeoff_ground[0], takeoff_ground[1], base + s.min_clearance_m];
    let takeoff_column = column_base[2] < depot[2];
    let mut path = Vec::with_capacity(body.len() + 2);
    if takeoff_column {
        path.push(column_base);
    }
    path.extend(body.iter().copied());
    if takeoff_column {
        path.push(column_base);
    }
    // The route proper (depot node to depot node), then the take-off column on its own: the
    // column's base sits at the clearance by construction, so it would always be the lowest.
    let mut check = |pts: &[[f64; 3]], what: &str| -> Option<super::clearance::LowestPoint> {
        match verify_flight(raw, pts, s.safety_radius_m) {
            Ok(Some(l)) if l.clearance_m < s.min_clearance_m - 1e-6 => {
                violations.push(format!(
                    "UAV {uav}: {what}: clearance {:.2} m at ({:.1}, {:.1}, {:.1}) over terrain at {:.1} m, less than {} m",
                    l.clearance_m, l.at[0], l.at[1], l.at[2], l.obstacle_m, s.min_clearance_m
                ));
                Some(l)
            }
            Ok(l) => l,
            Err(at) => {
                violations.push(format!("UAV {uav}: {what}: over unknown ground at ({:.1}, {:.1})", at[0], at[1]));
                None
            }
        }
    };
    let lowest = check(&body, "route");
    if takeoff_column {
        check(&[column_base, depot], "take-off column");
    }
    for w in body.windows(2) {
        for (name, z) in zones {
            if !z.segment_clear([w[0][0], w[0][1]], [w[1][0], w[1][1]], 0.0) {
                violations.push(format!(
                    "UAV {uav}: the leg from ({:.1}, {:.1}) to ({:.1}, {:.1}) crosses no-fly zone {name}",
                    w[0][0], w[0][1], w[1][0], w[1][1]
                ));
            }
        }
    }
    let want = flown_length_m + hold_m * route.len() as f64;
    if (want - router_length_m).abs() > 1e-6 * want.max(1.0) {
        violations.push(format!(
            "UAV {uav}: the router's length {router_length_m:.3} m is not the flown length {flown_length_m:.3} m \
             plus {} holds of {hold_m:.1} m",
            route.len()
        ));
    }
    let step = raw.spacing();
    let mut max_agl: Option<f64> = None;
    let mut profile: Vec<(f64, Option<f64>, Option<f64>)> = Vec::new();
    let mut s0 = 0.0;
    for w in body.windows(2) {
        let l3 = (w[1][0] - w[0][0]).hypot(w[1][1] - w[0][1]).hypot(w[1][2] - w[0][2]);
        let lh = (w[1][0] - w[0][0]).hypot(w[1][1] - w[0][1]);
        let k = (lh / step).ceil().max(1.0) as usize;
        for t in 0..=k {
            let f = t as f64 / k as f64;
            let p = [
                w[0][0] + f * (w[1][0] - w[0][0]),
                w[0][1] + f * (w[1][1] - w[0][1]),
                w[0][2] + f * (w[1][2] - w[0][2]),
            ];
            let g = raw.ground_at(p[0], p[1]);
            if let Some(g) = g {
                max_agl = Some(max_agl.map_or(p[2] - g, |m: f64| m.max(p[2] - g)));
            }
            let top = raw.highest_within(p[0], p[1], s.safety_radius_m);
            profile.push((s0 + f * l3, g, top));
        }
        s0 += l3;
    }
    FlownRoute {
        uav,
        path,
        legs,
        takeoff_column,
        lowest,
        flown_length_m,
        max_agl_m: max_agl,
        violations,
        profile: thin(profile),
    }
}

/// Thins a profile to at most [`PROFILE_POINTS`], keeping in each bin the point with the
/// highest obstacle (so no peak is lost from a plot).
fn thin(p: Vec<(f64, Option<f64>, Option<f64>)>) -> Vec<(f64, Option<f64>, Option<f64>)> {
    if p.len() <= PROFILE_POINTS {
        return p;
    }
    let per = p.len().div_ceil(PROFILE_POINTS);
    p.chunks(per)
        .map(|c| {
            let key = |q: &(f64, Option<f64>, Option<f64>)| q.2.unwrap_or(f64::INFINITY);
            *c.iter().max_by(|a, b| key(a).total_cmp(&key(b))).unwrap_or(&c[0])
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mission::clearance::{RawTerrain, verify_flight};
    use crate::terrain::GridCloud;

    fn wall_terrain() -> RawTerrain {
        let (nx, ny, d) = (301, 61, 1.0);
        let z =
            (0..ny).flat_map(|_| (0..nx).map(move |i| if (148..=152).contains(&i) { 120.0 } else { 0.0 })).collect();
        let g = GridCloud::new(nx, ny, 0.0, 0.0, d, d, z).unwrap();
        RawTerrain::new(&g, &vec![true; g.len()], None).unwrap()
    }

    /// The blocked closure against the plain Floyd–Warshall loop on random non-metric matrices
    /// (points in the plane, legs raised up to 3× their straight line, some forbidden), across
    /// several blocks: the same lengths to 1e-12, and every next-hop path is a real path of
    /// direct legs, without a loop, whose length is the closed length.
    #[test]
    fn the_blocked_closure_is_the_plain_one() {
        use rand::{RngExt, SeedableRng};
        // (raised share 0.45: rows relaxed whole; 0.05: on their few raised or forbidden legs)
        let cases = [
            (1u64, 7usize, 0.45),
            (2, 64, 0.45),
            (3, 65, 0.45),
            (4, 150, 0.45),
            (5, 200, 0.45),
            (6, 130, 0.05),
            (7, 200, 0.05),
        ];
        for (seed, n1, raised) in cases {
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
            let pts: Vec<[f64; 2]> =
                (0..n1).map(|_| [rng.random::<f64>() * 1000.0, rng.random::<f64>() * 1000.0]).collect();
            let mut direct = vec![0.0; n1 * n1];
            for i in 0..n1 {
                for j in i + 1..n1 {
                    let e = (pts[i][0] - pts[j][0]).hypot(pts[i][1] - pts[j][1]);
                    let r: f64 = rng.random();
                    let v = if r < 0.05 {
                        f64::INFINITY
                    } else if r < 0.05 + raised {
                        e * (1.0 + 2.0 * rng.random::<f64>())
                    } else {
                        e
                    };
                    direct[i * n1 + j] = v;
                    direct[j * n1 + i] = v;
                }
            }
            let mut plain = direct.clone();
            for k in 0..n1 {
                for i in 0..n1 {
                    for j in 0..n1 {
                        let via = plain[i * n1 + k] + plain[k * n1 + j];
                        if via < plain[i * n1 + j] * (1.0 - 1e-12) {
                            plain[i * n1 + j] = via;
                        }
                    }
                }
            }
            let mut len = direct.clone();
            // the legs that can shorten: those longer than the straight line, or forbidden
            let cand: Vec<Vec<u32>> = (0..n1)
                .map(|i| {
                    (0..n1)
                        .filter(|&j| direct[i * n1 + j] > (pts[i][0] - pts[j][0]).hypot(pts[i][1] - pts[j][1]))
                        .map(|j| j as u32)
                        .collect()
                })
                .collect();
            let mut dense = direct.clone();
            let dense_next = closure_with_next_hops(&mut dense, n1, None);
            let next = closure_with_next_hops(&mut len, n1, Some(&cand));
            assert!(len == dense && next == dense_next, "n1 {n1}: the sparse rows differ from the dense ones");
            let mut detours = 0;
            for i in 0..n1 {
                for j in 0..n1 {
                    let (a, b) = (len[i * n1 + j], plain[i * n1 + j]);
                    assert!(
                        a == b || (b.is_finite() && (a - b).abs() <= 1e-12 * b),
                        "n1 {n1}: d[{i}][{j}] {a} vs plain {b}"
                    );
                    if i == j || !a.is_finite() {
                        continue;
                    }
                    let (mut u, mut walked, mut hops) = (i, 0.0, 0);
                    while u != j {
                        let v = next[u * n1 + j] as usize;
                        walked += direct[u * n1 + v];
                        u = v;
                        hops += 1;
                        assert!(hops <= n1, "n1 {n1}: the path {i} → {j} loops");
                    }
                    detours += usize::from(hops > 1);
                    assert!((walked - a).abs() <= 1e-9 * a, "n1 {n1}: path {i} → {j} walks {walked}, closed {a}");
                }
            }
            assert!(n1 < 64 || detours > n1, "n1 {n1}: only {detours} detours: the test has no teeth");
        }
    }

    #[test]
    fn legs_over_a_wall_are_raised_and_paths_rebuilt_both_ways() {
        let raw = wall_terrain();
        let env = Envelope::new(&raw, 5.0);
        let s = SafetySettings { safety_radius_m: 5.0, ..SafetySettings::default() };
        let nodes = vec![[50.0, 30.0, 60.0], [100.0, 30.0, 60.0], [250.0, 30.0, 60.0]];
        let plan = LegPlan::new(&env, nodes.clone(), &s, 1e6).unwrap();
        assert!(plan.raised.iter().any(|r| (r.0, r.1) == (1, 2)));
        assert!(plan.forbidden.is_empty());
        for route in [vec![1, 2], vec![2, 1]] {
            let path = plan.route_path(&route);
            let low = verify_flight(&raw, &path, 5.0).unwrap().unwrap();
            assert!(low.clearance_m >= 30.0 - 1e-9, "{low:?}");
            // the path length equals the matrix length
            let mut seq = vec![0];
            seq.extend(&route);
            seq.push(0);
            let want: f64 = seq.windows(2).map(|w| plan.length_m[w[0] * 3 + w[1]]).sum();
            let got: f64 =
                path.windows(2).map(|w| (w[1][0] - w[0][0]).hypot(w[1][1] - w[0][1]).hypot(w[1][2] - w[0][2])).sum();
            assert!((want - got).abs() < 1e-6, "{want} vs {got}");
        }
    }

    #[test]
    fn legs_over_unknown_ground_are_forbidden_or_detoured() {
        let (nx, ny) = (200, 200);
        let g = GridCloud::new(nx, ny, 0.0, 0.0, 1.0, 1.0, vec![0.0; nx * ny]).unwrap();
        // a void square in the middle
        let measured: Vec<bool> =
            (0..nx * ny).map(|k| !((80..120).contains(&(k % nx)) && (80..120).contains(&(k / nx)))).collect();
        let raw = RawTerrain::new(&g, &measured, None).unwrap();
        let env = Envelope::new(&raw, 5.0);
        let s = SafetySettings { safety_radius_m: 5.0, ..SafetySettings::default() };
        // 0 and 1 face each other across the void; 2 sits off to the side
        let nodes = vec![[40.0, 100.0, 50.0], [160.0, 100.0, 50.0], [100.0, 170.0, 50.0]];
        let plan = LegPlan::new(&env, nodes, &s, 1e6).unwrap();
        assert_eq!(plan.forbidden, vec![(0, 1)]);
        assert_eq!(plan.detours, vec![(0, 1, vec![2])]);
        let path = plan.route_path(&[1]);
        assert!(verify_flight(&raw, &path, 5.0).is_ok(), "the detour avoids the void");
        assert!(plan.length_m[1] < 1e6 && plan.length_m[1] > 120.0);
    }

    /// A lone return 500 m above flat ground (a point cloud's unclassified bird) would lift the
    /// waypoint past the height limit: the cell is dropped, naming the limit. The same spike as
    /// terrain (a raster's highest sample) lifts it, as a cliff top would; and a wall of ground
    /// 120 m high under the waypoint is ground, so the lift over it is kept either way.
    #[test]
    fn a_lift_past_the_height_limit_over_a_lone_return_drops_the_cell() {
        let (nx, ny) = (61, 61);
        let g = GridCloud::new(nx, ny, 0.0, 0.0, 1.0, 1.0, vec![0.0; nx * ny]).unwrap();
        let mut dsm = vec![f64::NAN; nx * ny];
        dsm[30 * nx + 32] = 500.0;
        let w = Waypoint {
            id: 3,
            col: 0,
            row: 0,
            ground: [30.0, 30.0, 0.0],
            position: [30.0, 30.0, 100.0],
            view: View::Vertical,
            pitch_deg: -90.0,
            heading_deg: 0.0,
        };
        let s = SafetySettings { safety_radius_m: 5.0, ..SafetySettings::default() };
        let cloud = RawTerrain::new(&g, &vec![true; g.len()], Some(&dsm)).unwrap();
        let r = check_waypoints(&Envelope::new(&cloud, 5.0), &[w], 100.0, &s).unwrap();
        assert!(r.waypoints.is_empty() && r.repairs.is_empty(), "{r:?}");
        assert_eq!(r.dropped.len(), 1);
        assert!(
            r.dropped[0].reason.contains("safety.max_agl_m = 120") && r.dropped[0].reason.contains("530.0"),
            "{r:?}"
        );
        let raster = RawTerrain::new(&g, &vec![true; g.len()], Some(&dsm)).unwrap().surface_is_terrain();
        let r = check_waypoints(&Envelope::new(&raster, 5.0), &[w], 100.0, &s).unwrap();
        assert_eq!((r.waypoints.len(), r.repairs.len()), (1, 1), "{r:?}");
        assert!((r.waypoints[0].position[2] - 530.0).abs() < 1e-9);
        let wall = wall_terrain();
        let w = Waypoint { ground: [150.0, 30.0, 0.0], position: [150.0, 30.0, 100.0], ..w };
        let r = check_waypoints(&Envelope::new(&wall, 5.0), &[w], 100.0, &s).unwrap();
        assert_eq!((r.waypoints.len(), r.repairs.len()), (1, 1), "{r:?}");
    }

    #[test]
    fn a_waypoint_inside_a_cliff_is_lifted_or_refused_by_name() {
        let raw = wall_terrain();
        let env = Envelope::new(&raw, 5.0);
        let w = Waypoint {
            id: 7,
            col: 1,
            row: 0,
            ground: [150.0, 30.0, 0.0],
            position: [150.0, 30.0, 100.0],
            view: View::Vertical,
            pitch_deg: -90.0,
            heading_deg: 0.0,
        };
        let s = SafetySettings { safety_radius_m: 5.0, ..SafetySettings::default() };
        let r = check_waypoints(&env, &[w], 100.0, &s).unwrap();
        assert_eq!(r.repairs.len(), 1);
        assert!((r.waypoints[0].position[2] - 150.0).abs() < 1e-9, "{:?}", r.waypoints[0].position);
        let refuse = SafetySettings { on_violation: OnViolation::Refuse, ..s };
        let e = check_waypoints(&env, &[w], 100.0, &refuse).unwrap_err().to_string();
        assert!(e.contains("waypoint 7") && e.contains("120.0") && e.contains("min_clearance_m"), "{e}");
    }
}
