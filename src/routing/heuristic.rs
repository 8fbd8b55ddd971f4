//! Construction + local search for min-sum and min-max: sweep and savings starts, then a
//! ruin-and-recreate search whose local search uses 2-opt, or-opt/relocate (segments of 1–3, either
//! direction, within and between routes), swap and cross-exchange (segments of 1–3 between two
//! routes) and 2-opt* (tail exchange). The route bound D is a penalty during the search (so tight
//! instances can be crossed), and only solutions within D are kept as the best. Deterministic for a
//! seed, an iteration count and a work budget (unless the wall-clock cap, a safety net, is hit).
//!
//! Above [`HeuristicKnobs::granular_above`] waypoints the local search is granular: moves only
//! between a waypoint and its k nearest ([`HeuristicKnobs::neighbours`]), priced in O(1) from
//! per-route prefix lengths, driven by a queue of the waypoints whose arcs changed, so a descent
//! costs O(k) per waypoint it touches instead of O(n²) per pass; the ruin adds SISR-style strings.
//!
//! Move deltas assume a symmetric distance matrix (true for the 3D Euclidean one); every applied
//! move is re-measured exactly and undone if it did not improve, so an asymmetric matrix only makes
//! the search weaker, never wrong.

use std::time::Instant;

use super::{Instance, Objective, progress, tol};

/// Penalty per metre over D during the search.
const PENALTY: f64 = 20.0;
/// Weight of the total length in the min-max search (tie-breaker among equal longest routes).
const MINMAX_SUM_WEIGHT: f64 = 1e-3;

/// Knobs for [`run`].
#[derive(Debug, Clone, Copy)]
pub struct HeuristicParams {
    pub objective: Objective,
    pub allow_empty_routes: bool,
    pub iterations: usize,
    /// The wall-clock safety net, seconds (the budget is `iterations` and `work_limit`).
    pub time_limit_s: f64,
    /// A budget of work units (move and insertion evaluations, waypoints re-measured: see
    /// [`HeuristicSolution::work`]), counted the same on every machine: the iterations stop, and the
    /// acceptance threshold cools, by whichever of `iterations` and this is used up first, so a run
    /// that a time share would have cut is cut at the same point everywhere. `None`: iterations only.
    pub work_limit: Option<u64>,
    pub seed: u64,
    /// Return the first solution within D (fleet sizing needs feasibility only).
    pub stop_when_feasible: bool,
}

/// The heuristic's best solution.
#[derive(Debug, Clone)]
pub struct HeuristicSolution {
    /// `m` routes (some possibly empty), waypoint node indices.
    pub routes: Vec<Vec<usize>>,
    pub lengths: Vec<f64>,
    /// Sum (min-sum) or max (min-max) of the lengths.
    pub objective: f64,
    pub seconds: f64,
    pub iterations: usize,
    /// Work units spent, starts included: pair moves evaluated by the granular search, insertion
    /// slots priced, waypoints re-measured after a change, and for the full search the pairs of
    /// each neighbourhood scan. A function of the instance, the seed and the budgets only.
    pub work: u64,
    /// The work budget ended the iterations (deterministic, unlike `stopped_by_clock`).
    pub stopped_by_work: bool,
    /// The safety net stopped the starts or the iterations before they were done, or (when it
    /// was clearly going to) paced the acceptance threshold: the result then depends on the
    /// machine's speed.
    pub stopped_by_clock: bool,
    /// The best objective among the construction starts (savings, sweeps) within D, before any
    /// local search (`None` when none was within D); the result is never worse.
    pub construction_objective: Option<f64>,
}

/// A small deterministic generator (SplitMix64).
#[derive(Debug, Clone)]
pub struct SplitMix64(u64);

impl SplitMix64 {
    pub fn new(seed: u64) -> Self {
        SplitMix64(seed ^ 0x9E37_79B9_7F4A_7C15)
    }
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    /// Uniform in [0, 1).
    pub fn next_f64(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }
    /// Uniform in lo..hi (hi exclusive, hi > lo).
    pub fn range(&mut self, lo: usize, hi: usize) -> usize {
        lo + (self.next_u64() % (hi - lo) as u64) as usize
    }
}

struct Search<'a> {
    inst: &'a Instance,
    obj: Objective,
    allow_empty: bool,
    d_max: f64,
    routes: Vec<Vec<usize>>,
    lens: Vec<f64>,
    /// The wall-clock safety net (`time_limit_s` from the start): local search and the starts
    /// stop here even mid-descent, so no instance size can hold the solve past its limit.
    deadline: Instant,
    /// Set when the deadline cut a descent, a start or the iterations short.
    clock_stopped: bool,
    /// See [`HeuristicSolution::work`].
    work: u64,
    /// See [`HeuristicKnobs::route_elimination`].
    eliminate: bool,
    /// Full search only: apply the first improving move found instead of the best (large
    /// instances, where one scan of a neighbourhood is O(n²)).
    first_improvement: bool,
    /// Granular search: each waypoint's `k` nearest waypoints (empty for the depot); moves are
    /// only tried between a waypoint and these. Empty: the full O(n²) neighbourhoods.
    near: Vec<Vec<usize>>,
    /// Route caches, kept by [`Search::refresh`]: `pre[k][t]` = length depot → routes[k][0] → … →
    /// routes[k][t-1] (`pre[k][0]` = 0), and each waypoint's (route, position) (`usize::MAX` as
    /// route when it is out, during a ruin).
    pre: Vec<Vec<f64>>,
    pos: Vec<(usize, usize)>,
    /// Granular search: the waypoints whose neighbourhoods are to be scanned (in order, once
    /// each: `queued`), and each waypoint's (predecessor, successor) (0: the depot) as of the last
    /// refresh of its route. A waypoint is queued when its arcs or those of the two after it
    /// changed (a move at a pair reads only those arcs), or when its route is critical.
    queue: std::collections::VecDeque<usize>,
    queued: Vec<bool>,
    adj: Vec<(usize, usize)>,
    /// Routes whose length bears on moves elsewhere: within 10 % of D or over it, or (min-max)
    /// within 3 % of the longest ([`CRITICAL_D`], [`CRITICAL_MAX`]). A change to a critical route
    /// queues all its waypoints; to any other route, only those whose arcs changed (the gains of
    /// moves there are local).
    critical: Vec<bool>,
    /// Sum, summed excess over D and the three longest routes (length, route) of `lens`.
    st_sum: f64,
    st_pen: f64,
    st_top: [(f64, usize); 3],
    /// The order in which the granular search visits waypoints (shuffled per descent).
    rng: SplitMix64,
    /// See [`HeuristicSolution::construction_objective`].
    construction_objective: Option<f64>,
}

/// Above this many waypoints the min-sum local search takes the first improving move. Measured on
/// a 306-waypoint grid, 6 UAVs, 150 iterations (deterministic): min-sum 47,258 m first-improvement
/// against 47,762 m best-improvement; min-max 8,131 m against 8,055 m and 3.4× slower, so min-max
/// keeps best-improvement.
const FIRST_IMPROVEMENT_ABOVE: usize = 200;

#[inline]
fn at(r: &[usize], p: isize) -> usize {
    if p < 0 || p as usize >= r.len() { 0 } else { r[p as usize] }
}

/// A move of the granular search, on the routes as they are when it was evaluated.
#[derive(Debug, Clone, Copy)]
enum Move {
    /// The segment routes[a][i..i+len] (reversed if `rev`) goes after position `after` of route
    /// `b` (-1: after the depot); in the same route, `after` is a position of the route before the move.
    Relocate { a: usize, i: usize, len: usize, b: usize, after: isize, rev: bool },
    /// routes[a][i..i+la] and routes[b][j..j+lb] trade places (non-overlapping, not adjacent).
    Swap { a: usize, i: usize, la: usize, b: usize, j: usize, lb: usize },
    /// routes[a][lo..=hi] reversed.
    TwoOpt { a: usize, lo: usize, hi: usize },
    /// Tails: a = a[..=i] + b[j..], b = b[..j] + a[i+1..] (`rev`: a = a[..=i] + reversed b[..=j],
    /// b = reversed a[i+1..] + b[j+1..]).
    TwoOptStar { a: usize, i: usize, b: usize, j: usize, rev: bool },
}

impl<'a> Search<'a> {
    fn new(inst: &'a Instance, p: &HeuristicParams, k: &HeuristicKnobs, deadline: Instant) -> Self {
        let (n, m) = (inst.n(), inst.fleet.uavs);
        let near =
            if k.neighbours == 0 || n <= k.granular_above { Vec::new() } else { neighbour_lists(inst, k.neighbours) };
        Search {
            inst,
            obj: p.objective,
            allow_empty: p.allow_empty_routes,
            d_max: inst.fleet.route_bound_m,
            routes: vec![Vec::new(); m],
            lens: vec![0.0; m],
            deadline,
            clock_stopped: false,
            work: 0,
            eliminate: k.route_elimination,
            first_improvement: n > FIRST_IMPROVEMENT_ABOVE && p.objective == Objective::MinSum,
            near,
            pre: vec![vec![0.0]; m],
            pos: vec![(usize::MAX, 0); n + 1],
            queue: std::collections::VecDeque::with_capacity(n + 1),
            queued: vec![false; n + 1],
            adj: vec![(usize::MAX, usize::MAX); n + 1],
            critical: vec![true; m],
            st_sum: 0.0,
            st_pen: 0.0,
            st_top: [(0.0, usize::MAX); 3],
            rng: SplitMix64::new(p.seed ^ 0x5EED_0F_6A1A),
            construction_objective: None,
        }
    }

    #[inline]
    fn d(&self, i: usize, j: usize) -> f64 {
        self.inst.d(i, j)
    }

    fn f_of(&self, lens: &[f64]) -> f64 {
        let pen: f64 = lens.iter().map(|&l| (l - self.d_max).max(0.0)).sum::<f64>() * PENALTY;
        let sum: f64 = lens.iter().sum();
        match self.obj {
            Objective::MinSum => sum + pen,
            Objective::MinMax => lens.iter().copied().fold(0.0, f64::max) + MINMAX_SUM_WEIGHT * sum + pen,
        }
    }

    /// Recomputes the sum, the excess and the longest routes from `lens`.
    fn restat(&mut self) {
        self.st_sum = self.lens.iter().sum();
        self.st_pen = self.lens.iter().map(|&l| (l - self.d_max).max(0.0)).sum();
        let mut top = [(f64::NEG_INFINITY, usize::MAX); 3];
        for (k, &l) in self.lens.iter().enumerate() {
            if l > top[0].0 {
                top = [(l, k), top[0], top[1]];
            } else if l > top[1].0 {
                top = [top[0], (l, k), top[1]];
            } else if l > top[2].0 {
                top[2] = (l, k);
            }
        }
        self.st_top = top;
        let mx = top[0].0.max(0.0);
        for (k, &l) in self.lens.iter().enumerate() {
            self.critical[k] =
                l >= CRITICAL_D * self.d_max || (self.obj == Objective::MinMax && l >= CRITICAL_MAX * mx);
        }
    }

    /// f with route `a` at length `la` and route `b` (if any) at `lb`: O(1) from the statistics.
    #[inline]
    /// [`Self::f_with`] after route a's length changes by `da` and route b's by `db` (both on a
    /// when a = b).
    fn f_moved(&self, a: usize, da: f64, b: usize, db: f64) -> f64 {
        if a == b {
            self.f_with(a, self.lens[a] + da + db, None)
        } else {
            self.f_with(a, self.lens[a] + da, Some((b, self.lens[b] + db)))
        }
    }

    fn f_with(&self, a: usize, la: f64, b: Option<(usize, f64)>) -> f64 {
        let ex = |l: f64| (l - self.d_max).max(0.0);
        let mut sum = self.st_sum - self.lens[a] + la;
        let mut pen = self.st_pen - ex(self.lens[a]) + ex(la);
        let mut mx = la;
        let bk = match b {
            Some((bk, lb)) if bk != a => {
                sum += lb - self.lens[bk];
                pen += ex(lb) - ex(self.lens[bk]);
                mx = mx.max(lb);
                bk
            }
            _ => a,
        };
        match self.obj {
            Objective::MinSum => sum + PENALTY * pen,
            Objective::MinMax => {
                let rest = self.st_top.iter().find(|t| t.1 != a && t.1 != bk).map_or(0.0, |t| t.0.max(0.0));
                mx.max(rest) + MINMAX_SUM_WEIGHT * sum + PENALTY * pen
            }
        }
    }

    fn f(&self) -> f64 {
        self.f_of(&self.lens)
    }

    fn feasible(&self) -> bool {
        self.lens.iter().all(|&l| l <= self.d_max * (1.0 + tol::LENGTH_REL))
            && (self.allow_empty || self.routes.iter().all(|r| !r.is_empty()))
    }

    fn true_objective(&self) -> f64 {
        match self.obj {
            Objective::MinSum => self.lens.iter().sum(),
            Objective::MinMax => self.lens.iter().copied().fold(0.0, f64::max),
        }
    }

    /// Route `k` changed: its exact length, prefix lengths, its waypoints' positions, its change
    /// time and the statistics.
    fn refresh(&mut self, k: usize) {
        self.work += (self.routes[k].len() + self.routes.len()) as u64;
        let r = &self.routes[k];
        let pre = &mut self.pre[k];
        pre.clear();
        pre.push(0.0);
        let mut prev = 0;
        let mut acc = 0.0;
        for (t, &v) in r.iter().enumerate() {
            if t > 0 {
                acc += self.inst.d(prev, v);
            } else {
                acc = self.inst.d(0, v);
            }
            pre.push(acc);
            self.pos[v] = (k, t);
            prev = v;
        }
        self.lens[k] = if r.is_empty() { 0.0 } else { acc + self.inst.d(prev, 0) };
        self.restat();
        let r = &self.routes[k];
        let all = self.critical[k];
        for t in 0..r.len() {
            let a = (at(r, t as isize - 1), at(r, t as isize + 1));
            if self.adj[r[t]] != a || all {
                self.adj[r[t]] = a;
                for x in if all { t..=t } else { t.saturating_sub(2)..=t } {
                    if !self.queued[r[x]] {
                        self.queued[r[x]] = true;
                        self.queue.push_back(r[x]);
                    }
                }
            }
        }
    }

    /// Puts `saved` routes back, refreshing only the routes that differ.
    fn restore(&mut self, saved: Vec<Vec<usize>>) {
        for (k, r) in saved.into_iter().enumerate() {
            if self.routes[k] != r {
                self.routes[k] = r;
                self.refresh(k);
            }
        }
    }

    /// Applies `change` to routes; keeps it if f improved, otherwise restores. Returns whether kept.
    fn commit(&mut self, f_old: f64, touched: &[usize], saved: Vec<Vec<usize>>) -> bool {
        for &k in touched {
            self.refresh(k);
        }
        if self.f() < f_old - tol::IMPROVEMENT {
            true
        } else {
            for (&k, r) in touched.iter().zip(saved) {
                self.routes[k] = r;
                self.refresh(k);
            }
            false
        }
    }

    /// Length of the segment routes[a][i..i+len] (either direction: the matrix is symmetric).
    #[inline]
    fn seg_len(&self, a: usize, i: usize, len: usize) -> f64 {
        if len <= 1 { 0.0 } else { self.pre[a][i + len] - self.pre[a][i + 1] }
    }

    /// Length from routes[a][t] to the depot (0 for t = the route's length).
    #[inline]
    fn suffix(&self, a: usize, t: usize) -> f64 {
        if t >= self.routes[a].len() { 0.0 } else { self.lens[a] - self.pre[a][t + 1] }
    }

    /// The first improving move between waypoint `u` and its neighbour `v` (f below `f0`).
    fn pair_move(&self, u: usize, v: usize, f0: f64) -> Option<Move> {
        let (a, i) = self.pos[u];
        let (b, j) = self.pos[v];
        let (ra, rb) = (&self.routes[a], &self.routes[b]);
        let (na, nb) = (ra.len(), rb.len());
        let goal = f0 - tol::MOVE_GAIN;
        let d = |x: usize, y: usize| self.inst.d(x, y);
        // relocate: u's segment (u first) of 1–3, after v or before v, either direction
        for len in 1..=3usize.min(na - i) {
            if a == b && j >= i && j < i + len {
                break;
            }
            if a != b && !self.allow_empty && len == na {
                break;
            }
            let (s0, se) = (ra[i], ra[i + len - 1]);
            let pa = at(ra, i as isize - 1);
            let nx = at(ra, (i + len) as isize);
            let int = self.seg_len(a, i, len);
            let rem = d(pa, nx) - d(pa, s0) - d(se, nx) - int;
            for after in [j as isize, j as isize - 1] {
                if a == b && after >= i as isize - 1 && after <= (i + len - 1) as isize {
                    continue;
                }
                let w = at(rb, after);
                let w2 = at(rb, after + 1);
                let base = -d(w, w2);
                for rev in [false, true] {
                    if rev && len == 1 {
                        continue;
                    }
                    let (first, last) = if rev { (se, s0) } else { (s0, se) };
                    let ins = base + d(w, first) + int + d(last, w2);
                    let fv = self.f_moved(a, rem, b, ins);
                    if fv < goal {
                        return Some(Move::Relocate { a, i, len, b, after, rev });
                    }
                }
            }
        }
        // swap: u's segment of 1–2 with v's segment of 1–2
        for la in 1..=2usize.min(na - i) {
            for lb in 1..=2usize.min(nb - j) {
                if a == b && !(j >= i + la + 1 || i >= j + lb + 1) {
                    continue;
                }
                let (a0, ae) = (ra[i], ra[i + la - 1]);
                let (b0, be) = (rb[j], rb[j + lb - 1]);
                let (pa, xa) = (at(ra, i as isize - 1), at(ra, (i + la) as isize));
                let (pb, xb) = (at(rb, j as isize - 1), at(rb, (j + lb) as isize));
                let (ia, ib) = (self.seg_len(a, i, la), self.seg_len(b, j, lb));
                let da = -d(pa, a0) - d(ae, xa) - ia + d(pa, b0) + ib + d(be, xa);
                let db = -d(pb, b0) - d(be, xb) - ib + d(pb, a0) + ia + d(ae, xb);
                let fv = self.f_moved(a, da, b, db);
                if fv < goal {
                    return Some(Move::Swap { a, i, la, b, j, lb });
                }
            }
        }
        if a == b {
            // 2-opt making the arc u–v: reverse (lo, hi] or [lo, hi)
            let (lo, hi) = if i < j { (i, j) } else { (j, i) };
            if hi >= lo + 2 {
                let (x, y) = (ra[lo], ra[hi]);
                let nh = at(ra, hi as isize + 1);
                let pl = at(ra, lo as isize - 1);
                let d1 = d(x, y) + d(ra[lo + 1], nh) - d(x, ra[lo + 1]) - d(y, nh);
                if self.f_with(a, self.lens[a] + d1, None) < goal {
                    return Some(Move::TwoOpt { a, lo: lo + 1, hi });
                }
                let d2 = d(pl, ra[hi - 1]) + d(x, y) - d(pl, x) - d(ra[hi - 1], y);
                if self.f_with(a, self.lens[a] + d2, None) < goal {
                    return Some(Move::TwoOpt { a, lo, hi: hi - 1 });
                }
            }
        } else {
            // 2-opt*: u then v's tail, v's head then u's tail
            let new_a = self.pre[a][i + 1] + d(u, v) + self.suffix(b, j);
            let new_b = self.pre[b][j] + d(at(rb, j as isize - 1), at(ra, i as isize + 1)) + self.suffix(a, i + 1);
            let size_b = j + na - i - 1;
            if (self.allow_empty || size_b > 0) && self.f_with(a, new_a, Some((b, new_b))) < goal {
                return Some(Move::TwoOptStar { a, i, b, j, rev: false });
            }
            // u then v's head reversed, u's tail reversed then v's tail
            let new_a = self.pre[a][i + 1] + d(u, v) + self.pre[b][j + 1];
            let new_b =
                self.suffix(a, i + 1) + d(at(ra, i as isize + 1), at(rb, j as isize + 1)) + self.suffix(b, j + 1);
            let size_b = (na - i - 1) + (nb - j - 1);
            if (self.allow_empty || size_b > 0) && self.f_with(a, new_a, Some((b, new_b))) < goal {
                return Some(Move::TwoOptStar { a, i, b, j, rev: true });
            }
        }
        None
    }

    /// Moving `u` alone into an empty route, if one is empty and that improves f.
    fn empty_route_move(&self, u: usize, f0: f64) -> Option<Move> {
        let (a, i) = self.pos[u];
        let na = self.routes[a].len();
        if na < 2 {
            return None;
        }
        let e = self.routes.iter().position(|r| r.is_empty())?;
        let ra = &self.routes[a];
        let (p, q) = (at(ra, i as isize - 1), at(ra, i as isize + 1));
        let la = self.lens[a] + self.d(p, q) - self.d(p, u) - self.d(u, q);
        let le = self.d(0, u) + self.d(u, 0);
        (self.f_with(a, la, Some((e, le))) < f0 - tol::MOVE_GAIN).then_some(Move::Relocate {
            a,
            i,
            len: 1,
            b: e,
            after: -1,
            rev: false,
        })
    }

    /// Applies `mv` (kept only if the exact f improved). Returns whether kept.
    fn apply(&mut self, mv: Move, f0: f64) -> bool {
        match mv {
            Move::Relocate { a, i, len, b, after, rev } => {
                let saved: Vec<Vec<usize>> = if a == b {
                    vec![self.routes[a].clone()]
                } else {
                    vec![self.routes[a].clone(), self.routes[b].clone()]
                };
                let mut seg: Vec<usize> = self.routes[a].drain(i..i + len).collect();
                if rev {
                    seg.reverse();
                }
                let slot = if a == b && after >= i as isize { after as usize + 1 - len } else { (after + 1) as usize };
                self.routes[b].splice(slot..slot, seg);
                if a == b { self.commit(f0, &[a], saved) } else { self.commit(f0, &[a, b], saved) }
            }
            Move::Swap { a, i, la, b, j, lb } => {
                if a == b {
                    let saved = vec![self.routes[a].clone()];
                    let r = &self.routes[a];
                    // the earlier segment first
                    let ((i1, l1), (i2, l2)) = if i < j { ((i, la), (j, lb)) } else { ((j, lb), (i, la)) };
                    let mut out = Vec::with_capacity(r.len());
                    out.extend_from_slice(&r[..i1]);
                    out.extend_from_slice(&r[i2..i2 + l2]);
                    out.extend_from_slice(&r[i1 + l1..i2]);
                    out.extend_from_slice(&r[i1..i1 + l1]);
                    out.extend_from_slice(&r[i2 + l2..]);
                    self.routes[a] = out;
                    self.commit(f0, &[a], saved)
                } else {
                    let saved = vec![self.routes[a].clone(), self.routes[b].clone()];
                    let sa: Vec<usize> = self.routes[a][i..i + la].to_vec();
                    let sb: Vec<usize> = self.routes[b][j..j + lb].to_vec();
                    self.routes[a].splice(i..i + la, sb);
                    self.routes[b].splice(j..j + lb, sa);
                    self.commit(f0, &[a, b], saved)
                }
            }
            Move::TwoOpt { a, lo, hi } => {
                let saved = vec![self.routes[a].clone()];
                self.routes[a][lo..=hi].reverse();
                self.commit(f0, &[a], saved)
            }
            Move::TwoOptStar { a, i, b, j, rev } => {
                let saved = vec![self.routes[a].clone(), self.routes[b].clone()];
                if rev {
                    let mut tail_a = self.routes[a].split_off(i + 1);
                    let tail_b = self.routes[b].split_off(j + 1);
                    let mut head_b = std::mem::take(&mut self.routes[b]);
                    head_b.reverse();
                    tail_a.reverse();
                    self.routes[a].extend(head_b);
                    tail_a.extend(tail_b);
                    self.routes[b] = tail_a;
                } else {
                    let tail_a = self.routes[a].split_off(i + 1);
                    let tail_b = self.routes[b].split_off(j);
                    self.routes[a].extend(tail_b);
                    self.routes[b].extend(tail_a);
                }
                self.commit(f0, &[a, b], saved)
            }
        }
    }

    /// f from the statistics (O(1); [`Search::f`] sums the lengths afresh).
    #[inline]
    fn f_fast(&self) -> f64 {
        match self.obj {
            Objective::MinSum => self.st_sum + PENALTY * self.st_pen,
            Objective::MinMax => self.st_top[0].0.max(0.0) + MINMAX_SUM_WEIGHT * self.st_sum + PENALTY * self.st_pen,
        }
    }

    /// Granular local search: each queued waypoint against its `k` nearest, first improvement,
    /// until the queue is empty (a move queues the waypoints whose arcs it changed). O(k) per
    /// waypoint scanned, so a descent after a ruin costs O(k) per waypoint it touches, not O(n²).
    fn granular_search(&mut self) {
        let mut todo: Vec<usize> = self.queue.drain(..).collect();
        for t in (1..todo.len()).rev() {
            let s = self.rng.range(0, t + 1);
            todo.swap(t, s);
        }
        self.queue.extend(todo);
        let mut steps = 0usize;
        while let Some(u) = self.queue.pop_front() {
            self.queued[u] = false;
            steps += 1;
            if steps % 64 == 0 && Instant::now() >= self.deadline {
                self.clock_stopped = true;
                return;
            }
            if self.pos[u].0 == usize::MAX {
                continue;
            }
            self.work += self.near[u].len() as u64 + 1;
            for t in 0..self.near[u].len() {
                let v = self.near[u][t];
                if self.pos[v].0 == usize::MAX {
                    continue;
                }
                let f0 = self.f_fast();
                if let Some(mv) = self.pair_move(u, v, f0) {
                    self.apply(mv, f0);
                }
            }
            if self.routes.iter().any(|r| r.is_empty()) {
                let f0 = self.f_fast();
                if let Some(mv) = self.empty_route_move(u, f0) {
                    self.apply(mv, f0);
                }
            }
        }
    }

    fn two_opt(&mut self) -> bool {
        let f0 = self.f();
        let mut best = (f0 - tol::MOVE_GAIN, usize::MAX, 0, 0);
        'scan: for a in 0..self.routes.len() {
            let r = &self.routes[a];
            let n = r.len();
            for i in 0..n {
                let p = at(r, i as isize - 1);
                for j in i + 1..n {
                    let q = at(r, j as isize + 1);
                    let nl = self.lens[a] - self.d(p, r[i]) - self.d(r[j], q) + self.d(p, r[j]) + self.d(r[i], q);
                    let fv = self.f_with(a, nl, None);
                    if fv < best.0 {
                        best = (fv, a, i, j);
                        if self.first_improvement {
                            break 'scan;
                        }
                    }
                }
            }
        }
        if best.1 == usize::MAX {
            return false;
        }
        let (_, a, i, j) = best;
        let saved = vec![self.routes[a].clone()];
        self.routes[a][i..=j].reverse();
        self.commit(f0, &[a], saved)
    }

    fn relocate(&mut self) -> bool {
        let f0 = self.f();
        // (f, a, i, l, b, slot, rev)
        let mut best = (f0 - tol::MOVE_GAIN, usize::MAX, 0, 0, 0, 0, false);
        let m = self.routes.len();
        'scan: for a in 0..m {
            let ra = &self.routes[a];
            let la_n = ra.len();
            for l in 1..=3.min(la_n) {
                for i in 0..=la_n - l {
                    let prev = at(ra, i as isize - 1);
                    let next = at(ra, (i + l) as isize);
                    let s0 = ra[i];
                    let sl = ra[i + l - 1];
                    let mut int_f = 0.0;
                    let mut int_r = 0.0;
                    for t in i..i + l - 1 {
                        int_f += self.d(ra[t], ra[t + 1]);
                        int_r += self.d(ra[t + 1], ra[t]);
                    }
                    let rem = self.d(prev, next) - self.d(prev, s0) - self.d(sl, next) - int_f;
                    for b in 0..m {
                        if b != a && !self.allow_empty && l == la_n {
                            continue;
                        }
                        let rb = &self.routes[b];
                        let reduced_len = if b == a { la_n - l } else { rb.len() };
                        let node =
                            |k: usize| -> usize { if b == a { if k < i { ra[k] } else { ra[k + l] } } else { rb[k] } };
                        for slot in 0..=reduced_len {
                            let p = if slot == 0 { 0 } else { node(slot - 1) };
                            let q = if slot == reduced_len { 0 } else { node(slot) };
                            let base = -self.d(p, q);
                            for rev in [false, true] {
                                if rev && l == 1 {
                                    continue;
                                }
                                if b == a && slot == i && !rev {
                                    continue;
                                }
                                let (first, last, int) = if rev { (sl, s0, int_r) } else { (s0, sl, int_f) };
                                let ins = base + self.d(p, first) + int + self.d(last, q);
                                let fv = self.f_moved(a, rem, b, ins);
                                if fv < best.0 {
                                    best = (fv, a, i, l, b, slot, rev);
                                    if self.first_improvement {
                                        break 'scan;
                                    }
                                }
                            }
                        }
                    }
                }
            }
        }
        if best.1 == usize::MAX {
            return false;
        }
        let (_, a, i, l, b, slot, rev) = best;
        let saved: Vec<Vec<usize>> =
            if a == b { vec![self.routes[a].clone()] } else { vec![self.routes[a].clone(), self.routes[b].clone()] };
        let mut seg: Vec<usize> = self.routes[a].drain(i..i + l).collect();
        if rev {
            seg.reverse();
        }
        let rb = &mut self.routes[b];
        rb.splice(slot..slot, seg);
        if a == b { self.commit(f0, &[a], saved) } else { self.commit(f0, &[a, b], saved) }
    }

    fn prefix(&self, r: &[usize]) -> Vec<f64> {
        // pre[k] = length of the path r[0] → … → r[k]
        let mut pre = Vec::with_capacity(r.len());
        let mut acc = 0.0;
        for t in 0..r.len() {
            if t > 0 {
                acc += self.d(r[t - 1], r[t]);
            }
            pre.push(acc);
        }
        pre
    }

    fn cross_exchange(&mut self) -> bool {
        let f0 = self.f();
        let m = self.routes.len();
        let mut best = (f0 - tol::MOVE_GAIN, usize::MAX, 0, 0, 0, 0, 0);
        let pres: Vec<Vec<f64>> = self.routes.iter().map(|r| self.prefix(r)).collect();
        'scan: for a in 0..m {
            for b in a + 1..m {
                let (ra, rb) = (&self.routes[a], &self.routes[b]);
                for la in 1..=3.min(ra.len()) {
                    for i in 0..=ra.len() - la {
                        let pa = at(ra, i as isize - 1);
                        let na = at(ra, (i + la) as isize);
                        let (sa0, sae) = (ra[i], ra[i + la - 1]);
                        let int_a = pres[a][i + la - 1] - pres[a][i];
                        let out_a = self.d(pa, sa0) + self.d(sae, na) + int_a;
                        for lb in 1..=3.min(rb.len()) {
                            for j in 0..=rb.len() - lb {
                                let pb = at(rb, j as isize - 1);
                                let nb = at(rb, (j + lb) as isize);
                                let (sb0, sbe) = (rb[j], rb[j + lb - 1]);
                                let int_b = pres[b][j + lb - 1] - pres[b][j];
                                let out_b = self.d(pb, sb0) + self.d(sbe, nb) + int_b;
                                let new_a = self.lens[a] - out_a + self.d(pa, sb0) + int_b + self.d(sbe, na);
                                let new_b = self.lens[b] - out_b + self.d(pb, sa0) + int_a + self.d(sae, nb);
                                let fv = self.f_with(a, new_a, Some((b, new_b)));
                                if fv < best.0 {
                                    best = (fv, a, b, i, la, j, lb);
                                    if self.first_improvement {
                                        break 'scan;
                                    }
                                }
                            }
                        }
                    }
                }
            }
        }
        if best.1 == usize::MAX {
            return false;
        }
        let (_, a, b, i, la, j, lb) = best;
        let saved = vec![self.routes[a].clone(), self.routes[b].clone()];
        let sa: Vec<usize> = self.routes[a][i..i + la].to_vec();
        let sb: Vec<usize> = self.routes[b][j..j + lb].to_vec();
        self.routes[a].splice(i..i + la, sb);
        self.routes[b].splice(j..j + lb, sa);
        self.commit(f0, &[a, b], saved)
    }

    fn two_opt_star(&mut self) -> bool {
        let f0 = self.f();
        let m = self.routes.len();
        let mut best = (f0 - tol::MOVE_GAIN, usize::MAX, 0, 0, 0);
        // pre[i] = depot → r[0..i] ending at r[i-1] (pre[0] = 0); suf[j] = r[j..] → depot (suf[len] = 0)
        let cum: Vec<(Vec<f64>, Vec<f64>)> = self
            .routes
            .iter()
            .map(|r| {
                let n = r.len();
                let mut pre = vec![0.0; n + 1];
                for i in 1..=n {
                    pre[i] = pre[i - 1] + self.d(at(r, i as isize - 2), r[i - 1]);
                }
                let mut suf = vec![0.0; n + 1];
                for j in (0..n).rev() {
                    suf[j] = suf[j + 1] + self.d(r[j], at(r, j as isize + 1));
                }
                (pre, suf)
            })
            .collect();
        'scan: for a in 0..m {
            for b in a + 1..m {
                let (ra, rb) = (&self.routes[a], &self.routes[b]);
                for i in 0..=ra.len() {
                    let la = at(ra, i as isize - 1);
                    let fa = at(ra, i as isize);
                    for j in 0..=rb.len() {
                        if (i == 0 && j == 0) || (i == ra.len() && j == rb.len()) {
                            continue;
                        }
                        if !self.allow_empty && (i + rb.len() - j == 0 || j + ra.len() - i == 0) {
                            continue;
                        }
                        let lb = at(rb, j as isize - 1);
                        let fb = at(rb, j as isize);
                        let new_a = cum[a].0[i] + self.d(la, fb) + cum[b].1[j];
                        let new_b = cum[b].0[j] + self.d(lb, fa) + cum[a].1[i];
                        let fv = self.f_with(a, new_a, Some((b, new_b)));
                        if fv < best.0 {
                            best = (fv, a, b, i, j);
                            if self.first_improvement {
                                break 'scan;
                            }
                        }
                    }
                }
            }
        }
        if best.1 == usize::MAX {
            return false;
        }
        let (_, a, b, i, j) = best;
        let saved = vec![self.routes[a].clone(), self.routes[b].clone()];
        let tail_a = self.routes[a].split_off(i);
        let tail_b = self.routes[b].split_off(j);
        self.routes[a].extend(tail_b);
        self.routes[b].extend(tail_a);
        self.commit(f0, &[a, b], saved)
    }

    fn local_search(&mut self) {
        if !self.near.is_empty() {
            self.granular_search();
            return;
        }
        for _ in 0..10_000 {
            if Instant::now() >= self.deadline {
                self.clock_stopped = true;
                break;
            }
            // one pass of the scans below is O(n²): n²/4 units keeps a unit about as long as
            // one of the granular search (measured: benches/README.md, "The heuristic's work budget")
            let n = self.inst.n() as u64;
            self.work += n * n / 4;
            if self.two_opt() || self.relocate() || self.cross_exchange() || self.two_opt_star() {
                continue;
            }
            break;
        }
    }

    /// Best insertion of `v` into the current routes by penalised f.
    fn insert_best(&mut self, v: usize) {
        let mut best = (f64::INFINITY, 0, 0);
        if !self.near.is_empty() {
            // granular: next to v's routed neighbours, and at both ends of every route
            let try_slot = |s: &Self, b: usize, slot: usize, best: &mut (f64, usize, usize)| {
                let r = &s.routes[b];
                let (p, q) = (at(r, slot as isize - 1), at(r, slot as isize));
                let fv = s.f_with(b, s.lens[b] - s.d(p, q) + s.d(p, v) + s.d(v, q), None);
                if fv < best.0 {
                    *best = (fv, b, slot);
                }
            };
            for &w in &self.near[v] {
                let (b, j) = self.pos[w];
                if b != usize::MAX {
                    try_slot(self, b, j, &mut best);
                    try_slot(self, b, j + 1, &mut best);
                }
            }
            for b in 0..self.routes.len() {
                try_slot(self, b, 0, &mut best);
                try_slot(self, b, self.routes[b].len(), &mut best);
            }
            self.work += 2 * (self.near[v].len() + self.routes.len()) as u64;
            self.routes[best.1].insert(best.2, v);
            self.refresh(best.1);
            return;
        }
        self.work += (self.inst.n() + 2 * self.routes.len()) as u64;
        for b in 0..self.routes.len() {
            let r = &self.routes[b];
            for slot in 0..=r.len() {
                let p = at(r, slot as isize - 1);
                let q = at(r, slot as isize);
                let nl = self.lens[b] - self.d(p, q) + self.d(p, v) + self.d(v, q);
                let fv = self.f_with(b, nl, None);
                if fv < best.0 {
                    best = (fv, b, slot);
                }
            }
        }
        self.routes[best.1].insert(best.2, v);
        self.refresh(best.1);
    }

    /// Gives every empty route one waypoint (when empty routes are not allowed).
    fn fill_empty(&mut self) {
        if self.allow_empty {
            return;
        }
        while let Some(e) = self.routes.iter().position(|r| r.is_empty()) {
            // take the waypoint from a route with ≥ 2 nodes whose move to e costs least
            let mut best = (f64::INFINITY, usize::MAX, 0);
            for a in 0..self.routes.len() {
                if self.routes[a].len() < 2 {
                    continue;
                }
                for i in 0..self.routes[a].len() {
                    let r = &self.routes[a];
                    let (p, v, q) = (at(r, i as isize - 1), r[i], at(r, i as isize + 1));
                    let nl = self.lens[a] - self.d(p, v) - self.d(v, q) + self.d(p, q);
                    let fv = self.f_with(a, nl, Some((e, self.d(0, v) + self.d(v, 0))));
                    if fv < best.0 {
                        best = (fv, a, i);
                    }
                }
            }
            if best.1 == usize::MAX {
                return;
            }
            let v = self.routes[best.1].remove(best.2);
            self.routes[e].push(v);
            self.refresh(best.1);
            self.refresh(e);
        }
    }
}

fn nearest_neighbour_order(inst: &Instance, mut nodes: Vec<usize>) -> Vec<usize> {
    let mut out = Vec::with_capacity(nodes.len());
    let mut cur = 0;
    while !nodes.is_empty() {
        let (k, _) = nodes
            .iter()
            .enumerate()
            .map(|(k, &v)| (k, inst.d(cur, v)))
            .fold((0, f64::INFINITY), |a, b| if b.1 < a.1 { b } else { a });
        cur = nodes.swap_remove(k);
        out.push(cur);
    }
    out
}

/// Sweep start: waypoints by angle around the depot from `offset`, cut into m chunks of equal
/// count, each ordered by nearest neighbour.
fn sweep_start(inst: &Instance, m: usize, offset: f64) -> Vec<Vec<usize>> {
    let n = inst.n();
    let mut by_angle: Vec<(f64, usize)> = (1..=n)
        .map(|i| {
            let w = inst.waypoints[i - 1];
            let a = (w[1] - inst.depot[1]).atan2(w[0] - inst.depot[0]) - offset;
            (a.rem_euclid(std::f64::consts::TAU), i)
        })
        .collect();
    by_angle.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
    let mut routes = Vec::with_capacity(m);
    for k in 0..m {
        let lo = k * n / m;
        let hi = (k + 1) * n / m;
        routes.push(nearest_neighbour_order(inst, by_angle[lo..hi].iter().map(|x| x.1).collect()));
    }
    routes
}

/// Clarke–Wright savings under the route bound, then the shortest routes merged until at most m
/// remain (the penalty takes care of any excess).
fn savings_start(inst: &Instance, m: usize) -> Vec<Vec<usize>> {
    let n = inst.n();
    let d_max = inst.fleet.route_bound_m;
    let mut routes: Vec<Option<Vec<usize>>> = (1..=n).map(|i| Some(vec![i])).collect();
    let mut lens: Vec<f64> = (1..=n).map(|i| inst.d(0, i) + inst.d(i, 0)).collect();
    let mut owner: Vec<usize> = (0..=n).map(|i| i.saturating_sub(1)).collect();
    let mut savings = Vec::with_capacity(n * n / 2);
    for i in 1..=n {
        for j in i + 1..=n {
            let s = inst.d(i, 0) + inst.d(0, j) - inst.d(i, j);
            savings.push((s, i, j));
        }
    }
    savings.sort_by(|a, b| b.0.total_cmp(&a.0).then((a.1, a.2).cmp(&(b.1, b.2))));
    for &(s, i, j) in &savings {
        let (ri, rj) = (owner[i], owner[j]);
        if ri == rj {
            continue;
        }
        let (Some(a), Some(b)) = (&routes[ri], &routes[rj]) else { continue };
        // join ends: i must be an end of a, j an end of b
        let a_end_i = *a.last().unwrap() == i;
        let a_start_i = a[0] == i;
        let b_start_j = b[0] == j;
        let b_end_j = *b.last().unwrap() == j;
        if !(a_end_i || a_start_i) || !(b_start_j || b_end_j) {
            continue;
        }
        let new_len = lens[ri] + lens[rj] - s;
        if new_len > d_max {
            continue;
        }
        let mut a = routes[ri].take().unwrap();
        let mut b = routes[rj].take().unwrap();
        if !a_end_i {
            a.reverse();
        }
        if !b_start_j {
            b.reverse();
        }
        a.extend(b);
        for &v in &a {
            owner[v] = ri;
        }
        routes[ri] = Some(a);
        lens[ri] = new_len;
    }
    let mut rs: Vec<Vec<usize>> = routes.into_iter().flatten().collect();
    while rs.len() > m {
        rs.sort_by_key(|r| std::cmp::Reverse(r.len()));
        let last = rs.pop().unwrap();
        let prev = rs.pop().unwrap();
        let mut merged = prev;
        merged.extend(last);
        rs.push(merged);
    }
    while rs.len() < m {
        rs.push(Vec::new());
    }
    rs
}
/// A solution and its search objective.
type Scored = (f64, Vec<Vec<usize>>);

impl Search<'_> {
    /// Takes `routes` as the current solution (lengths refreshed, empty routes filled).
    fn set_routes(&mut self, routes: Vec<Vec<usize>>) {
        self.routes = routes;
        for k in 0..self.inst.fleet.uavs {
            self.refresh(k);
        }
        self.fill_empty();
    }

    /// Keeps the current solution in `best` when it is within D and better.
    fn note_best(&self, best: &mut Option<Scored>) {
        if self.feasible() {
            let f = self.f();
            if best.as_ref().is_none_or(|b| f < b.0 - tol::IMPROVEMENT) {
                *best = Some((f, self.routes.clone()));
            }
        }
    }

    /// Starts: savings and 8 sweep rotations, each improved by local search; the best of them.
    fn best_start(&mut self, stop_when_feasible: bool, work_limit: Option<u64>, best: &mut Option<Scored>) -> Scored {
        let (inst, m) = (self.inst, self.inst.fleet.uavs);
        let mut cur: Option<Scored> = None;
        for k in 0..9 {
            if k > 0 && work_limit.is_some_and(|w| self.work >= w) {
                break;
            }
            if k > 0 && Instant::now() >= self.deadline {
                self.clock_stopped = true;
                break;
            }
            // each start built when its turn comes (the savings are O(n² log n): at n = 2,916 the
            // nine built up front took most of a short run's time)
            let st = if k == 0 {
                savings_start(inst, m)
            } else {
                sweep_start(inst, m, (k - 1) as f64 * std::f64::consts::TAU / 8.0 / m as f64)
            };
            self.set_routes(st);
            if self.feasible() {
                let c = self.true_objective();
                self.construction_objective = Some(self.construction_objective.map_or(c, |b: f64| b.min(c)));
            }
            // a start within D is a candidate as it is (local search may trade D for length)
            self.note_best(best);
            self.local_search();
            self.note_best(best);
            let f = self.f();
            if cur.as_ref().is_none_or(|c| f < c.0) {
                cur = Some((f, self.routes.clone()));
            }
            if stop_when_feasible && self.feasible() {
                let f = self.f();
                cur = Some((f, self.routes.clone()));
                break;
            }
        }
        cur.unwrap()
    }

    /// One ruin-and-recreate step: removes about `q` waypoints (strings of consecutive waypoints
    /// from the routes nearest a seed waypoint, SISR-style; or a seed waypoint and its nearest
    /// neighbours `neigh`; or random ones), reinserts them (random order, or farthest from the
    /// depot first) and improves the result by local search.
    fn ruin_and_recreate(&mut self, rng: &mut SplitMix64, neigh: &[Vec<usize>], qmin: usize, qmax: usize) {
        let (inst, n, m) = (self.inst, self.inst.n(), self.inst.fleet.uavs);
        let q = rng.range(qmin, qmax + 1);
        let seed_v = rng.range(1, n + 1);
        let kind = rng.next_f64();
        let mut removed: Vec<usize> = Vec::with_capacity(2 * q);
        let mut ruined = vec![false; m];
        // route elimination (granular min-sum with empty routes allowed): every waypoint of the
        // shortest route, plus a string ruin around its first one, so that a search stuck with
        // one route too many (each costs its deadhead from the depot) can try without it
        let elim = self.eliminate
            && !self.near.is_empty()
            && self.obj == Objective::MinSum
            && self.allow_empty
            && self.routes.iter().filter(|r| !r.is_empty()).count() >= 2
            && rng.next_f64() < ELIMINATE_SHARE;
        let mut seed_v = seed_v;
        if elim {
            let k =
                (0..m).filter(|&k| !self.routes[k].is_empty()).min_by(|&a, &b| self.lens[a].total_cmp(&self.lens[b]));
            if let Some(k) = k {
                seed_v = self.routes[k][0];
                removed.extend(self.routes[k].drain(..));
                ruined[k] = true;
            }
        }
        if elim || (!self.near.is_empty() && kind < 0.5) {
            // strings: from each route met along seed_v's neighbour list, a string of 1..=l_max
            // consecutive waypoints through the neighbour met, until about q are out
            let l_max = (n / m.max(1)).clamp(1, 10);
            let q = q + removed.len();
            for &w in std::iter::once(&seed_v).chain(neigh[seed_v].iter()) {
                if removed.len() >= q {
                    break;
                }
                let (r, t) = self.pos[w];
                if r == usize::MAX || ruined[r] {
                    continue;
                }
                let len_r = self.routes[r].len();
                let l = rng.range(1, l_max.min(len_r) + 1);
                let lo = t.saturating_sub(rng.range(0, l)).min(len_r - l);
                removed.extend(self.routes[r].drain(lo..lo + l));
                ruined[r] = true;
            }
        } else {
            // radial 70 % of the time without strings (the full search's mix), 35 % of 50 % with
            let radial = if self.near.is_empty() { 0.7 } else { 0.85 };
            let chosen: Vec<usize> = if kind < radial {
                std::iter::once(seed_v).chain(neigh[seed_v].iter().copied()).take(q).collect()
            } else {
                let mut v: Vec<usize> = Vec::with_capacity(q);
                while v.len() < q {
                    let c = rng.range(1, n + 1);
                    if !v.contains(&c) {
                        v.push(c);
                    }
                }
                v
            };
            let mut out = vec![false; n + 1];
            for &v in &chosen {
                out[v] = true;
            }
            for (k, r) in self.routes.iter_mut().enumerate() {
                let before = r.len();
                r.retain(|&v| !out[v]);
                ruined[k] = r.len() != before;
            }
            removed = chosen;
        }
        for &v in &removed {
            self.pos[v] = (usize::MAX, 0);
            self.adj[v] = (usize::MAX, usize::MAX);
        }
        for k in 0..m {
            if ruined[k] {
                self.refresh(k);
            }
        }
        // recreate: random order, or farthest from the depot first
        let mut order = removed;
        if rng.next_f64() < 0.5 {
            order.sort_by(|&a, &b| inst.d(0, b).total_cmp(&inst.d(0, a)).then(a.cmp(&b)));
        } else {
            for k in (1..order.len()).rev() {
                let j = rng.range(0, k + 1);
                order.swap(k, j);
            }
        }
        for v in order {
            self.insert_best(v);
        }
        self.fill_empty();
        self.local_search();
    }
}

/// Each waypoint's `k` nearest other waypoints, nearest first (empty for the depot); ties by index.
/// O(n² log k) time, O(n·k) memory.
fn neighbour_lists(inst: &Instance, k: usize) -> Vec<Vec<usize>> {
    let n = inst.n();
    let k = k.min(n.saturating_sub(1));
    (0..=n)
        .map(|i| {
            if i == 0 || k == 0 {
                return Vec::new();
            }
            let mut v: Vec<usize> = (1..=n).filter(|&j| j != i).collect();
            let key = |a: &usize, b: &usize| inst.d(i, *a).total_cmp(&inst.d(i, *b)).then(a.cmp(b));
            if k < v.len() {
                v.select_nth_unstable_by(k - 1, key);
                v.truncate(k);
            }
            v.sort_by(key);
            v
        })
        .collect()
}

/// Knobs of the search that [`HeuristicParams`] does not carry (yet): the granular
/// neighbourhood's size, route elimination and the progress bar.
#[derive(Debug, Clone, Copy)]
pub struct HeuristicKnobs {
    /// Moves are tried between a waypoint and its `neighbours` nearest waypoints only (granular
    /// neighbourhoods, O(n·k) per pass); 0: the full O(n²) neighbourhoods of every pair.
    pub neighbours: usize,
    /// The granular search only above this many waypoints; at or below, the full neighbourhoods
    /// with best improvement (cheap there, and measured better for min-max at n = 90).
    pub granular_above: usize,
    /// Draw a progress bar of the iterations on stderr (only ever when stderr is a terminal).
    pub progress: bool,
    /// Granular min-sum with empty routes allowed: 5 % of the ruins remove the shortest route
    /// whole (measured at n = 1,024: benches/README.md, "Route elimination").
    pub route_elimination: bool,
}

/// Neighbours per waypoint in the granular search (measured: see benches/README.md, "Routing at
/// survey scale").
pub const DEFAULT_NEIGHBOURS: usize = 40;
/// See [`HeuristicKnobs::granular_above`].
pub const DEFAULT_GRANULAR_ABOVE: usize = 200;

impl Default for HeuristicKnobs {
    fn default() -> Self {
        HeuristicKnobs {
            neighbours: DEFAULT_NEIGHBOURS,
            granular_above: DEFAULT_GRANULAR_ABOVE,
            progress: true,
            route_elimination: true,
        }
    }
}

impl HeuristicKnobs {
    /// Rejects knobs that cannot work.
    pub fn validate(&self) -> Result<(), String> {
        if self.neighbours == 1 {
            return Err(
                "neighbours = 1: the granular search needs at least 2 neighbours (or 0 for the full search)".into()
            );
        }
        Ok(())
    }
}

/// Runs the heuristic with the default [`HeuristicKnobs`]; `None` when no solution within D was
/// found.
pub fn run(inst: &Instance, p: &HeuristicParams) -> Option<HeuristicSolution> {
    run_with(inst, p, &HeuristicKnobs::default())
}

/// Runs the heuristic; `None` when no solution within D was found.
pub fn run_with(inst: &Instance, p: &HeuristicParams, knobs: &HeuristicKnobs) -> Option<HeuristicSolution> {
    let t0 = Instant::now();
    let n = inst.n();
    let m = inst.fleet.uavs;
    if !p.allow_empty_routes && m > n {
        return None;
    }
    let mut rng = SplitMix64::new(p.seed);
    let deadline = t0 + std::time::Duration::from_secs_f64(p.time_limit_s.clamp(0.0, 1e9));
    let knobs = HeuristicKnobs { neighbours: if knobs.neighbours == 1 { 2 } else { knobs.neighbours }, ..*knobs };
    let mut s = Search::new(inst, p, &knobs, deadline);
    let mut best: Option<Scored> = None;
    let (mut f_cur, routes) = s.best_start(p.stop_when_feasible, p.work_limit, &mut best);
    s.set_routes(routes);
    // the ruin's neighbour lists: as long as the largest ruin, or the granular lists if longer
    // (not needed when the loop below will not run)
    let done = n < 2 || (p.stop_when_feasible && best.is_some()) || Instant::now() >= s.deadline;
    let neigh = if done { Vec::new() } else { neighbour_lists(inst, RUIN_MAX.max(knobs.neighbours)) };
    let qmax = (n / 5).clamp(1, RUIN_MAX);
    let qmin = 2.min(qmax);
    let mut iters = 0;
    // the bar shows the budget used, in permille: the iterations or the work, whichever is further
    let bar = progress::Progress::bar(
        knobs.progress && !p.stop_when_feasible,
        1000,
        &format!("heuristic {} n={n} m={m}", p.objective),
    );
    let mut shown = 0u64;
    // record-to-record acceptance: within 0.5 % of the best, shrinking to 0 (measured on the paper-scale
    // grids: 2 % and 5 % wander off and occasionally end 1–2 % worse)
    let t_start = 0.005;
    // The threshold shrinks with the share of the budget used: the iterations done or the work
    // spent since the starts, whichever is further (both the same on every machine). When the
    // clock cap will clearly cut them (more than 5 % of the cap used, 20 % under a work budget, and
    // twice that share), it
    // shrinks with the time used instead, so a run the clock ends still cools down to plain
    // descent; the result then depends on the machine's speed, and says so (`stopped_by_clock`).
    let loop_t0 = Instant::now();
    let cap_s = s.deadline.saturating_duration_since(loop_t0).as_secs_f64();
    let mut paced_by_clock = false;
    let mut stopped_by_work = false;
    // the starts' work counts against the budget; the loop's share is what is left of it
    let work0 = s.work;
    let loop_work = p.work_limit.map(|w| w.saturating_sub(work0));
    for it in 0..p.iterations {
        if n < 2 || (p.stop_when_feasible && best.is_some()) {
            break;
        }
        if loop_work.is_some_and(|w| s.work - work0 >= w) {
            stopped_by_work = true;
            break;
        }
        if Instant::now() >= s.deadline {
            s.clock_stopped = true;
            break;
        }
        iters = it + 1;
        let saved = s.routes.clone();
        s.ruin_and_recreate(&mut rng, &neigh, qmin, qmax);
        let f_new = s.f();
        s.note_best(&mut best);
        let by_work = loop_work.map_or(0.0, |w| (s.work - work0) as f64 / w.max(1) as f64);
        let by_budget = (it as f64 / p.iterations as f64).max(by_work);
        let by_clock = if cap_s > 0.0 { loop_t0.elapsed().as_secs_f64() / cap_s } else { 0.0 };
        // with a work budget, only a clock that is clearly ahead of it (a fifth of the cap used, twice
        // the budget's share) paces the threshold: an early slow iteration must not latch it
        let early = if loop_work.is_some() { 0.2 } else { 0.05 };
        if !paced_by_clock && by_clock > early && by_clock > 2.0 * by_budget {
            paced_by_clock = true;
            s.clock_stopped = true;
        }
        let progress = if paced_by_clock { by_clock.max(by_budget) } else { by_budget };
        let temp = t_start * (1.0 - progress).max(0.0);
        let f_ref = best.as_ref().map_or(f_cur, |b| b.0);
        if f_new < f_cur - tol::IMPROVEMENT || f_new <= f_ref * (1.0 + temp) {
            f_cur = f_new;
        } else {
            s.restore(saved);
        }
        let pos = ((by_budget * 1000.0) as u64).min(1000);
        if pos > shown {
            bar.inc(pos - shown);
            shown = pos;
        }
        if it % 100 == 0 {
            bar.message(|| {
                // the iterations and the work are the budget; the clock cap may end the run first
                let cap = s.deadline.saturating_duration_since(Instant::now()).as_secs_f64();
                let b = best.as_ref().map_or("no solution within D yet".into(), |b| format!("best f {:.1}", b.0));
                if cap < 1e6 { format!("{b} (clock cap in {cap:.0} s)") } else { b }
            });
        }
    }
    drop(bar);
    let (_, routes) = best?;
    s.set_routes(routes);
    Some(HeuristicSolution {
        objective: s.true_objective(),
        lengths: s.lens.clone(),
        routes: s.routes,
        seconds: t0.elapsed().as_secs_f64(),
        iterations: iters,
        work: s.work,
        stopped_by_work,
        stopped_by_clock: s.clock_stopped,
        construction_objective: s.construction_objective,
    })
}

/// Work units per second of a heuristic's time share, the default of
/// `SolverSettings::heuristic_work_per_s` (calibrated: benches/README.md, "The heuristic's work
/// budget").
pub const DEFAULT_WORK_PER_S: f64 = 5.5e6;

/// A route at least this share of D is critical: a move elsewhere may cross D (the penalty makes
/// the gains of every move on it depend on its length).
const CRITICAL_D: f64 = 0.9;
/// Min-max: a route at least this share of the longest is critical (a move may make it the longest).
const CRITICAL_MAX: f64 = 0.97;

/// The share of the granular min-sum ruins that eliminate the shortest route.
const ELIMINATE_SHARE: f64 = 0.05;

/// The most waypoints one ruin removes.
const RUIN_MAX: usize = 25;
