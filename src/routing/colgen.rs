//! A lower bound on the longest route (min-max) by column generation on the set-covering LP.
//!
//! For a route bound v, let R(v) be the routes from the depot of length ≤ v. The LP
//!
//! ```text
//!     z(v) = min Σ_r λ_r   s.t.  Σ_r a_ir λ_r ≥ 1  (every waypoint i),  λ ≥ 0,  r ∈ R(v)
//! ```
//!
//! is a lower bound on the number of routes ≤ v that cover every waypoint, so z(v) > m proves
//! L* > v. The LP is solved over ng-routes (routes that may revisit a waypoint only after leaving
//! its ng-neighbourhood: a relaxation of elementary routes, so still a valid bound) by column
//! generation: HiGHS solves the restricted master, and the pricing problem, max Σ_i a_ir π_i over
//! R(v) for the master's duals π, is an orienteering problem solved exactly by ng-route labelling
//! with a completion bound. Where the distances are symmetric bit for bit the labelling is
//! bidirectional ([`Colgen::join`]): labels are extended only below v/2, and the routes are joined
//! from a label and another read backwards (of a second labelling on the reversed arcs where
//! branch-and-price forbids arcs), over the arc across the route's midpoint. Labels multiply with
//! their length, so the two halves are far fewer than one whole (on san_diego vertical at
//! v = 4,066, 116,000 labels in an exact pricing against 295,000).
//!
//! The bound never needs the LP to converge: for any duals π ≥ 0 and any upper bound P on the
//! pricing maximum, π / P is feasible for the dual of the full LP, so z(v) ≥ Σ π / P (Farley's
//! bound). Labelling stopped early still gives a valid P (the best completed route, or the best
//! completion bound over the labels left open), so a stopped run is a weaker bound, never a wrong one.
//! Routes ≤ v are fewer as v falls, so the bound on L* is found by bisection on v.
//!
//! Two families of cuts tighten the LP where it converges below m, both valid for every set of
//! elementary routes ≤ v and kept for the whole search: limited-memory subset-row cuts over three
//! waypoints ([`Cut`]: at most one route visits two of them; penalties in the labelling), and
//! distance-capacity cuts ([`CapCut`]: the routes that visit a set S enter it at least
//! ⌈MST(S ∪ {0}) / (v − d_S)⌉ times; their duals are arc prizes in the labelling, so Farley's bound
//! adds Σ σ_S·k(S, v) to the dual objective).
//!
//! Where the LP alone cannot show L* > v (its optimum z(v) ≤ m while no m routes ≤ v exist), a
//! branch-and-price search decides it at the proof point v = L̄·(1 − ε) below the incumbent L̄
//! ([`Colgen::branch_and_price`]): each node forbids a set of arcs, its LP is the same column
//! generation over the ng-routes that use none of them, and a node is pruned when Farley's bound
//! exceeds m. A node branches on an arc (a, b) whose flow Σ_r λ_r·(uses of (a, b) in r) is
//! fractional: one child forbids (a, b), the other forbids every other arc out of a and into b. Every
//! partition of the waypoints into routes either uses (a, b) or not, so every feasible route set lives
//! in one child: a tree whose leaves are all pruned proves L* > v, and the gap ≤ ε. An integral node
//! with at most m elementary routes ≤ v is a better incumbent. No triangle inequality is assumed:
//! the length left to return to the depot is the shortest path, not the direct leg.

use std::cmp::Ordering;
use std::collections::{BinaryHeap, HashMap, HashSet};
use std::time::Instant;

use highs::{ColProblem, HighsModelStatus, Model, Row, Sense};

use super::Instance;

/// Knobs of the column-generation bound.
#[derive(Debug, Clone, Copy)]
pub struct ColgenOpts {
    /// Size of each waypoint's ng-neighbourhood (itself included), at most 32.
    pub ng_size: usize,
    /// Dynamic ng-neighbourhoods: where a converged LP's routes revisit a waypoint i, i joins the
    /// neighbourhood of every waypoint the cycle passes, up to this size (at most [`NG_MAX`]; at
    /// most `ng_size`, the default: the neighbourhoods stay as they are). The grown LP is higher
    /// at each v, but its pricing is slower, and within the benches' time limits that cost more
    /// than it gained (benches/README.md, "Dynamic ng-neighbourhoods").
    pub ng_grow: usize,
    /// Labels kept per pricing call before it stops with the completion bound as its answer.
    pub max_labels: usize,
    /// Columns added per pricing call (the best ones with negative reduced cost).
    pub columns_per_pricing: usize,
    /// Stop the bisection when the bound is within this relative distance of the target.
    pub resolution_rel: f64,
    /// Branch-and-price tries to prove L* > L̄·(1 − `prove_rel`) for the incumbent's L̄ (a gap of
    /// `prove_rel`, below `mip_rel_gap`, is "optimal").
    pub prove_rel: f64,
    /// Whether to branch where the LP cannot decide (false: the LP bound alone, as before).
    pub branch: bool,
    /// Weight of the previous pricing duals in the smoothed ones (Wentges/Neame dual smoothing).
    pub smoothing: f64,
    /// The most subset-row cuts (over three waypoints) added to the master, at most [`MAX_CUTS`]; 0:
    /// none (the plain set-covering LP, as before).
    pub sr_cuts: usize,
    /// The most distance-capacity cuts ([`CapCut`]) added to the master; 0: none.
    pub cap_cuts: usize,
    /// Bidirectional labelling where the distances are exactly symmetric: labels are extended only
    /// up to v/2 and routes are joined from two of them (false: every label is extended up to v,
    /// as before).
    pub bidirectional: bool,
    pub threads: usize,
}

impl Default for ColgenOpts {
    fn default() -> Self {
        ColgenOpts {
            ng_size: 12,
            ng_grow: 12,
            max_labels: 2_000_000,
            columns_per_pricing: 200,
            resolution_rel: 1e-5,
            prove_rel: 0.9e-4,
            branch: true,
            smoothing: SMOOTHING,
            sr_cuts: MAX_CUTS,
            cap_cuts: MAX_CAP_CUTS,
            bidirectional: true,
            threads: 1,
        }
    }
}

/// What a test at one route bound v found.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case", tag = "verdict")]
pub enum Verdict {
    /// z(v) > m: no m routes of length ≤ v cover every waypoint, so L* > v.
    Exceeds { routes_lb: f64 },
    /// The LP converged with z(v) ≤ m: this LP cannot show L* > v.
    Fits { lp: f64 },
    /// The clock ran out first; `routes_lb` is the best valid bound on z(v) so far.
    Undecided { routes_lb: f64 },
    /// Branch-and-price pruned every node: no m elementary routes ≤ v cover the waypoints, L* > v
    /// (the root LP was `root_lp` ≤ m).
    Branched { root_lp: f64 },
    /// Branch-and-price found at most m routes ≤ v covering every waypoint: a better incumbent,
    /// whose longest route is `longest`.
    Improved { longest: f64 },
}

/// One bisection step, for the record.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ColgenStep {
    pub route_bound: f64,
    pub verdict: Verdict,
    pub iterations: usize,
    pub columns: usize,
    /// Branch-and-price nodes solved (1: the LP alone).
    #[serde(default = "one")]
    pub nodes: usize,
    /// Subset-row cuts in the master by the end of the step.
    #[serde(default)]
    pub cuts: usize,
    /// Distance-capacity cuts in the master by the end of the step.
    #[serde(default)]
    pub cap_cuts: usize,
    /// Waypoints that had joined an ng-neighbourhood by the end of the step ([`ColgenOpts::ng_grow`]).
    #[serde(default)]
    pub ng_added: usize,
    /// The exact labelling's label cap by the end of the step, and how many exact pricings of the
    /// search had stopped at it so far (each one with nothing priced out doubles the cap).
    #[serde(default)]
    pub label_cap: usize,
    #[serde(default)]
    pub cap_stops: usize,
    pub seconds: f64,
}

fn one() -> usize {
    1
}

/// The outcome of [`lower_bound`].
#[derive(Debug, Clone)]
pub struct ColgenBound {
    /// A valid lower bound on L* (at least the `lo` it started from).
    pub bound: f64,
    pub steps: Vec<ColgenStep>,
    /// Routes in the column pool at the end (for an incumbent search).
    pub pool: Vec<Vec<usize>>,
    /// Routes that branch-and-price found with a longest route below `hi` (a partition of the
    /// waypoints into at most m elementary routes), the best of them.
    pub incumbent: Option<Vec<Vec<usize>>>,
}

/// A route of the pool: its waypoint sequence and length.
#[derive(Debug, Clone)]
struct Column {
    nodes: Vec<usize>,
    length: f64,
    /// An ng-route of the neighbourhoods as they are ([`Colgen::ng_allows`]): only those are in
    /// the masters, and bound the pricing from below (the others are out of its route set).
    ng_ok: bool,
}

/// Raises the lower bound `lo` on the longest route L* of `inst` toward `hi` (an incumbent's
/// longest route, or D) by bisection on v with [`Colgen::test`] at each v, until `deadline`.
/// `start` routes (e.g. the heuristic's) seed the column pool. With `o.branch`, branch-and-price
/// then tries to prove the incumbent within `o.prove_rel`, with half the time left: first, when
/// the bound starts within [`NEAR_REL`] of `hi`, or else once the plain LP's bisection has brought
/// it there (its root the LP with cuts at the proof point: on rugged60 of the bench it exceeds m
/// there, where the climb with cuts from below would not reach it); then after the bisection with
/// what is left. The better incumbents it finds lower `hi`.
pub fn lower_bound(
    inst: &Instance,
    lo: f64,
    hi: f64,
    start: &[Vec<usize>],
    o: &ColgenOpts,
    deadline: Instant,
) -> ColgenBound {
    let mut cg = Colgen::new(inst, o);
    for r in start {
        cg.add_column(r.clone());
    }
    let mut s = Search { lo, hi, ceiling: hi, steps: Vec::new(), incumbent: None, proven: false };
    let m = inst.fleet.uavs as f64;
    let res = |hi: f64| o.resolution_rel * hi.abs().max(1.0);
    let near = |s: &Search| (s.hi - s.lo) <= NEAR_REL * s.hi.abs();
    let mut proof_tried = false;
    if o.branch && near(&s) {
        // near already: the proof first, with half the time
        let now = Instant::now();
        s.prove(&mut cg, o, now + deadline.saturating_duration_since(now) / 2);
        proof_tried = true;
    }
    let mut first = true;
    // the plain LP first (its pricing is fastest), then, with cuts, again up from its bound
    cg.cuts_on = false;
    loop {
        while !s.proven && !s.gave_up(m) && Instant::now() < deadline && (s.ceiling - s.lo) > res(s.hi) {
            // first just below the incumbent when the bound is near it (and no proof was tried), else bisect
            let v = if first && !o.branch && (s.hi - s.lo) <= NEAR_REL * s.hi.abs() {
                s.hi * (1.0 - o.resolution_rel)
            } else if cg.cuts_on {
                // with cuts, a quarter of the way up from the plain LP's bound: the cut LP is
                // slower to price, and most likely to exceed m just above where the plain one fits
                s.lo + 0.25 * (s.ceiling - s.lo)
            } else {
                0.5 * (s.lo + s.ceiling)
            };
            // each test gets half the time left: an undecided test near the incumbent leaves time
            // for the lower route bounds, where z(v) > m is easier to show
            let t0 = Instant::now();
            let test_deadline = t0 + deadline.saturating_duration_since(t0) / 2;
            let (verdict, iterations) = cg.test(v, test_deadline);
            s.record(v, verdict, iterations, &cg, 1, t0);
            first = false;
            match verdict {
                Verdict::Exceeds { .. } => s.lo = s.lo.max(v),
                _ => {
                    s.ceiling = v;
                    // the duals at v bound z at every smaller v too (Farley): bisect on them alone
                    let now = Instant::now();
                    let dual_deadline = now + deadline.saturating_duration_since(now) / 8;
                    s.lo = s.lo.max(cg.dual_bisection(s.lo, v, m, res(s.hi), dual_deadline));
                }
            }
        }
        if cg.cuts_on || o.sr_cuts == 0 || s.proven || s.gave_up(m) || Instant::now() >= deadline {
            break;
        }
        // the cuts hold at every v: where the plain LP fits, the LP with cuts may not
        cg.cuts_on = true;
        s.ceiling = s.hi;
        if o.branch && !proof_tried && near(&s) {
            // the plain LP's bound is near the incumbent: the proof point with cuts (the root of
            // its tree) first, with half the time left, then the climb with cuts below it
            let now = Instant::now();
            s.prove(&mut cg, o, now + deadline.saturating_duration_since(now) / 2);
            proof_tried = true;
            if s.proven {
                break;
            }
        }
    }
    cg.cuts_on = o.sr_cuts > 0;
    if o.branch && !s.proven && !s.gave_up(m) && Instant::now() < deadline {
        // the LP has said what it can: branch at the proof point with the time left (its integral
        // nodes are better incumbents, which move the proof point down)
        s.prove(&mut cg, o, deadline);
    }
    ColgenBound {
        bound: s.lo,
        steps: s.steps,
        pool: cg.columns.into_iter().map(|c| c.nodes).collect(),
        incumbent: s.incumbent,
    }
}

/// The state of [`lower_bound`]'s search.
struct Search {
    lo: f64,
    /// The incumbent's longest route.
    hi: f64,
    /// The smallest v at which the LP could not show z(v) > m.
    ceiling: f64,
    steps: Vec<ColgenStep>,
    incumbent: Option<Vec<Vec<usize>>>,
    /// Whether `lo` is within `prove_rel` of `hi`.
    proven: bool,
}

impl Search {
    /// The first test ended undecided far from converged (Farley's bound under
    /// [`GIVE_UP_SHARE`]·m): the LP will not be solved in this time; the rest is left to the solve
    /// that follows.
    fn gave_up(&self, m: f64) -> bool {
        matches!(self.steps.as_slice(), [ColgenStep { verdict: Verdict::Undecided { routes_lb }, .. }]
            if *routes_lb < GIVE_UP_SHARE * m)
    }

    fn record(&mut self, v: f64, verdict: Verdict, iterations: usize, cg: &Colgen<'_>, nodes: usize, t0: Instant) {
        let seconds = t0.elapsed().as_secs_f64();
        let (columns, cuts, label_cap, cap_stops) = (cg.columns.len(), cg.cuts.len(), cg.label_cap, cg.cap_stops);
        self.steps.push(ColgenStep {
            route_bound: v,
            verdict,
            iterations,
            columns,
            nodes,
            cuts,
            cap_cuts: cg.caps.len(),
            ng_added: cg.ng_added,
            label_cap,
            cap_stops,
            seconds,
        });
    }

    /// Branch-and-price at the proof point below the incumbent until it is proven, undecided, or
    /// `deadline`; each better incumbent found lowers the proof point and the search goes on there.
    fn prove(&mut self, cg: &mut Colgen<'_>, o: &ColgenOpts, deadline: Instant) {
        while Instant::now() < deadline {
            let v = self.hi * (1.0 - o.prove_rel);
            if self.lo >= v {
                self.proven = true;
                return;
            }
            let t0 = Instant::now();
            let bp = cg.branch_and_price(v, deadline);
            self.record(v, bp.verdict, bp.iterations, cg, bp.nodes, t0);
            match bp.verdict {
                Verdict::Exceeds { .. } | Verdict::Branched { .. } => {
                    self.lo = self.lo.max(v);
                    self.proven = true;
                    return;
                }
                Verdict::Improved { longest } => {
                    self.hi = longest;
                    self.ceiling = self.ceiling.min(longest);
                    self.incumbent = bp.routes;
                }
                Verdict::Fits { .. } | Verdict::Undecided { .. } => {
                    self.ceiling = self.ceiling.min(v);
                    // the last master's duals bound z below v too (Farley), as in the bisection
                    let now = Instant::now();
                    let dual_deadline = now + deadline.saturating_duration_since(now) / 8;
                    let (m, step) = (cg.inst.fleet.uavs as f64, o.resolution_rel * self.hi.abs().max(1.0));
                    self.lo = self.lo.max(cg.dual_bisection(self.lo, v, m, step, dual_deadline));
                    return;
                }
            }
        }
    }
}

/// An incumbent from the column pool: at most m elementary routes of the pool, each shorter than
/// `below`, that cover the waypoints (a set-covering MILP in HiGHS, least total length first;
/// repeats are then dropped), then repeated below the new longest route while time is left. `None` when the pool
/// holds no such cover (or HiGHS finds none in time).
pub fn pool_incumbent(
    inst: &Instance,
    pool: &[Vec<usize>],
    below: f64,
    threads: usize,
    seed: u64,
    deadline: Instant,
) -> Option<Vec<Vec<usize>>> {
    let n = inst.n();
    let m = inst.fleet.uavs as f64;
    let mut best: Option<(f64, Vec<Vec<usize>>)> = None;
    let mut cap = below;
    loop {
        let left = deadline.saturating_duration_since(Instant::now()).as_secs_f64();
        if left < 0.2 {
            break;
        }
        let cols: Vec<(&Vec<usize>, f64)> = pool
            .iter()
            .filter(|r| is_elementary(r, n))
            .map(|r| (r, super::result::route_length(inst, r)))
            .filter(|&(_, l)| l < cap * (1.0 - 1e-7))
            .collect();
        let mut pb = highs::RowProblem::default();
        let vars: Vec<highs::Col> = cols.iter().map(|&(_, l)| pb.add_integer_column(l, 0.0..=1.0)).collect();
        let mut rows: Vec<Vec<(highs::Col, f64)>> = vec![Vec::new(); n];
        for (k, (r, _)) in cols.iter().enumerate() {
            for &i in r.iter() {
                rows[i - 1].push((vars[k], 1.0));
            }
        }
        if rows.iter().any(|r| r.is_empty()) {
            break;
        }
        for r in rows {
            pb.add_row(1.0.., r);
        }
        pb.add_row(..=m, vars.iter().map(|&c| (c, 1.0)));
        let ro = super::milp::RunOpts {
            time_limit_s: left,
            mip_rel_gap: 1e-2,
            threads,
            seed,
            presolve: true,
            log_file: None,
        };
        let Ok(out) = super::milp::run(pb, None, &ro) else { break };
        let Some(x) = out.cols else { break };
        let mut routes: Vec<Vec<usize>> =
            cols.iter().zip(&x).filter(|&(_, &v)| v > 0.5).map(|((r, _), _)| (*r).clone()).collect();
        drop_repeats(inst, &mut routes);
        let longest = routes.iter().map(|r| super::result::route_length(inst, r)).fold(0.0, f64::max);
        if longest >= cap {
            break;
        }
        cap = longest;
        best = Some((longest, routes));
    }
    best.map(|b| b.1)
}

/// A cover into a partition: a waypoint in several routes stays only in the one that is shortest
/// with it (it leaves the longer ones first; a shortcut never lengthens a route under the triangle
/// inequality, and the caller measures the result anyway).
fn drop_repeats(inst: &Instance, routes: &mut [Vec<usize>]) {
    let n = inst.n();
    loop {
        let mut count = vec![0usize; n + 1];
        for r in routes.iter() {
            for &i in r {
                count[i] += 1;
            }
        }
        let Some(i) = (1..=n).find(|&i| count[i] > 1) else { return };
        let longest = (0..routes.len()).filter(|&k| routes[k].contains(&i)).max_by(|&a, &b| {
            super::result::route_length(inst, &routes[a]).total_cmp(&super::result::route_length(inst, &routes[b]))
        });
        if let Some(k) = longest {
            routes[k].retain(|&j| j != i);
        }
    }
}

/// Routes made a partition: within a route a waypoint stays at its first visit, then
/// [`drop_repeats`] across routes; empty routes are dropped.
fn partition(inst: &Instance, routes: Vec<Vec<usize>>) -> Vec<Vec<usize>> {
    let mut routes: Vec<Vec<usize>> = routes
        .into_iter()
        .map(|r| {
            let mut seen = HashSet::new();
            r.into_iter().filter(|&i| seen.insert(i)).collect()
        })
        .collect();
    drop_repeats(inst, &mut routes);
    routes.retain(|r| !r.is_empty());
    routes
}

/// Every waypoint 1..=n is on a route.
fn covers(routes: &[Vec<usize>], n: usize) -> bool {
    let mut seen = vec![false; n + 1];
    for &i in routes.iter().flatten() {
        seen[i] = true;
    }
    seen[1..].iter().all(|&s| s)
}

/// Visits no waypoint twice (ng-routes may).
fn is_elementary(r: &[usize], n: usize) -> bool {
    let mut seen = vec![false; n + 1];
    r.iter().all(|&i| !std::mem::replace(&mut seen[i], true))
}

/// The column pool and the pricing data of one instance.
struct Colgen<'a> {
    inst: &'a Instance,
    o: ColgenOpts,
    columns: Vec<Column>,
    seen: HashSet<Vec<usize>>,
    /// ng-neighbourhoods: `ng[i]` lists node i first, then its nearest waypoints.
    ng: Vec<Vec<usize>>,
    /// `ng_pos[j * size + k]`: position of k in ng[j], or −1.
    ng_pos: Vec<i8>,
    /// Set when a growth of the ng-neighbourhoods raised the LP by less than [`CUT_MIN_GAIN`] of
    /// its distance to m: they grow no more.
    ng_tailed: bool,
    /// The LP's value where the neighbourhoods last grew (within one [`Colgen::node_lp`]).
    ng_at: Option<f64>,
    /// How many waypoints joined a neighbourhood, in all (for the record).
    ng_added: usize,
    /// The duals of the last master solved: the rows' π (n of them), then the cuts' penalties.
    last_pi: Option<Vec<f64>>,
    /// The last master duals of a root LP (no forbidden arc): the first stability centre of the
    /// next root LP, at a nearby v.
    root_pi: Option<Vec<f64>>,
    /// Limited-memory subset-row cuts, each over three waypoints: valid for every partition into
    /// elementary routes, at every v and every node, so they are kept for the whole search.
    cuts: Vec<Cut>,
    /// Distance-capacity cuts: valid at every v (their right-hand sides depend on it) and every
    /// node, kept for the whole search.
    caps: Vec<CapCut>,
    /// All-pairs shortest paths, row-major over 0..=n (the capacity cuts' spanning trees).
    sp: Vec<f64>,
    /// Whether a converged LP is cut (up to `o.sr_cuts` cuts in all).
    cuts_on: bool,
    /// Set when a round of cuts raised the LP by less than [`CUT_MIN_GAIN`] of its distance to m:
    /// no more cuts are separated at this v (those held stay). Cleared at each test and each
    /// branch-and-price at a new v: cuts that gain little at one v may lift the LP above m at
    /// another (on point_loma_cliffs' vertical view, a tree at the proof point 0.3 % above the bound
    /// tailed its cuts at 8, and the climb below it then separated none where 16 had raised the
    /// bound from 2,938.37 to 2,938.69 and proved the optimum).
    cuts_tailed: bool,
    /// `ret[k]`: the shortest path from k back to the depot (the direct leg under the triangle
    /// inequality); `reach[k]`: the shortest round trip through k.
    ret: Vec<f64>,
    reach: Vec<f64>,
    /// `lead[k]`: the shortest path from the depot to k (the backward labelling's `ret`).
    lead: Vec<f64>,
    /// `near[j]`: the [`HEURISTIC_SUCCESSORS`] waypoints nearest j (the heuristic pricing's
    /// successors); `all`: every waypoint.
    near: Vec<Vec<usize>>,
    all: Vec<usize>,
    /// d(i, j) = d(j, i) bit for bit: a label read backwards is a path of the same length, so the
    /// pricing may join two labels ([`ColgenOpts::bidirectional`]).
    symmetric: bool,
    /// The exact labelling's label cap: `o.max_labels`, doubled (up to [`CAP_GROWTH`] times it)
    /// each time an exact pricing stopped at it with no route priced out, so the LP goes on
    /// instead of ending undecided.
    label_cap: usize,
    /// Exact pricing calls that stopped at the label cap (for the record).
    cap_stops: usize,
    /// The master's dual feasibility tolerance, HiGHS's 1e-7 when `None` (a test loosens it).
    dual_tol: Option<f64>,
    /// Routes the node LPs' pricings found pricing out that were in the pool already (read by the
    /// tests).
    #[cfg_attr(not(test), allow(dead_code))]
    repeats: usize,
}

/// How far [`Colgen::label_cap`] may grow over `max_labels`: about 80 bytes a label with its front
/// entry and heap item, so 4 × the default 2,000,000 is about 0.65 GB a labelling, 1.3 GB at a
/// branch-and-price node (two labellings) at the most. The cap stays raised for the search.
const CAP_GROWTH: usize = 4;

/// Arcs a branch-and-price node forbids (i → j, depot 0), as a bitset.
#[derive(Debug, Clone)]
struct Forbidden {
    size: usize,
    bits: Vec<u64>,
    any: bool,
}

impl Forbidden {
    fn none(size: usize) -> Self {
        Forbidden { size, bits: vec![0; (size * size).div_ceil(64)], any: false }
    }
    fn has(&self, i: usize, j: usize) -> bool {
        let k = i * self.size + j;
        self.any && (self.bits[k >> 6] >> (k & 63)) & 1 == 1
    }
    fn set(&mut self, i: usize, j: usize) {
        let k = i * self.size + j;
        self.bits[k >> 6] |= 1 << (k & 63);
        self.any = true;
    }
    /// The route 0 → nodes → 0 uses no forbidden arc.
    fn allows(&self, nodes: &[usize]) -> bool {
        if !self.any {
            return true;
        }
        let mut prev = 0;
        for &i in nodes {
            if self.has(prev, i) {
                return false;
            }
            prev = i;
        }
        !self.has(prev, 0)
    }
    /// The child that uses arc a → b: every other arc out of a (a waypoint) and into b (a waypoint)
    /// is forbidden.
    fn using(&self, a: usize, b: usize) -> Self {
        let mut f = self.clone();
        for k in 0..self.size {
            if a != 0 && k != b {
                f.set(a, k);
            }
            if b != 0 && k != a {
                f.set(k, b);
            }
        }
        f
    }
    fn without(&self, a: usize, b: usize) -> Self {
        let mut f = self.clone();
        f.set(a, b);
        f
    }
}

/// The all-pairs shortest paths of the instance (Floyd–Warshall), row-major over 0..=n.
fn shortest_paths(inst: &Instance) -> Vec<f64> {
    let size = inst.n() + 1;
    let mut d = vec![0.0; size * size];
    for i in 0..size {
        for j in 0..size {
            if i != j {
                d[i * size + j] = inst.d(i, j);
            }
        }
    }
    for k in 0..size {
        for i in 0..size {
            let dik = d[i * size + k];
            for j in 0..size {
                let via = dik + d[k * size + j];
                if via < d[i * size + j] {
                    d[i * size + j] = via;
                }
            }
        }
    }
    d
}

/// What [`Colgen::node_lp`] found.
struct NodeLp {
    verdict: Verdict,
    iterations: usize,
    /// The master's nonzero columns at the end: (pool index, value).
    x: Vec<(usize, f64)>,
    /// The total value of the artificial columns.
    artificial: f64,
    /// The ng-neighbourhoods grew at convergence: the LP is to be solved again over the routes
    /// they allow (`verdict` is then `Undecided` with the bound so far).
    regrow: bool,
}

/// What [`Colgen::branch_and_price`] decided.
struct Bp {
    verdict: Verdict,
    iterations: usize,
    nodes: usize,
    routes: Option<Vec<Vec<usize>>>,
}

impl<'a> Colgen<'a> {
    fn new(inst: &'a Instance, o: &ColgenOpts) -> Self {
        let n = inst.n();
        let size = n + 1;
        let ng_size = o.ng_size.clamp(1, 32).min(n.max(1));
        let mut ng = vec![Vec::new(); size];
        let mut ng_pos = vec![-1i8; size * size];
        for i in 1..=n {
            let mut others: Vec<usize> = (1..=n).filter(|&j| j != i).collect();
            others.sort_by(|&a, &b| (inst.d(i, a) + inst.d(a, i)).total_cmp(&(inst.d(i, b) + inst.d(b, i))));
            let mut list = vec![i];
            list.extend(others.into_iter().take(ng_size - 1));
            for (p, &k) in list.iter().enumerate() {
                ng_pos[i * size + k] = p as i8;
            }
            ng[i] = list;
        }
        let sp = shortest_paths(inst);
        let ret: Vec<f64> = (0..size).map(|k| sp[k * size]).collect();
        let reach: Vec<f64> = (0..size).map(|k| sp[k] + sp[k * size]).collect();
        let lead: Vec<f64> = (0..size).map(|k| sp[k]).collect();
        let all: Vec<usize> = (1..=n).collect();
        let near: Vec<Vec<usize>> = (0..size)
            .map(|j| {
                let mut others: Vec<usize> = (1..=n).filter(|&k| k != j).collect();
                others.sort_by(|&a, &b| inst.d(j, a).total_cmp(&inst.d(j, b)));
                others.truncate(HEURISTIC_SUCCESSORS);
                others
            })
            .collect();
        let mut cg = Colgen {
            inst,
            o: *o,
            columns: Vec::new(),
            seen: HashSet::new(),
            ng,
            ng_pos,
            ng_tailed: false,
            ng_at: None,
            ng_added: 0,
            last_pi: None,
            root_pi: None,
            cuts: Vec::new(),
            caps: Vec::new(),
            sp,
            cuts_on: o.sr_cuts > 0,
            cuts_tailed: false,
            ret,
            reach,
            lead,
            near,
            all,
            symmetric: (0..size).all(|i| (i + 1..size).all(|j| inst.d(i, j).to_bits() == inst.d(j, i).to_bits())),
            label_cap: o.max_labels,
            cap_stops: 0,
            dual_tol: None,
            repeats: 0,
        };
        for i in 1..=n {
            cg.add_column(vec![i]);
        }
        cg
    }

    fn add_column(&mut self, nodes: Vec<usize>) -> bool {
        if nodes.is_empty() || !self.seen.insert(nodes.clone()) {
            return false;
        }
        let length = super::result::route_length(self.inst, &nodes);
        let ng_ok = self.ng_allows(&nodes);
        self.columns.push(Column { nodes, length, ng_ok });
        true
    }

    /// The largest v in [lo, hi] (to within `step`) at which the last master's duals show z(v) > m
    /// by Farley's bound with exact pricing; `lo` if none.
    fn dual_bisection(&self, lo: f64, hi: f64, m: f64, step: f64, deadline: Instant) -> f64 {
        let Some(pi) = self.last_pi.clone() else { return lo };
        let (mut lo, mut hi) = (lo, hi);
        while hi - lo > step && Instant::now() < deadline {
            let v = 0.5 * (lo + hi);
            // the capacity cuts' right-hand sides are those at v
            let sum_pi = self.dual_objective(&pi, v);
            let price = self.price(&pi, v, deadline, false, &Forbidden::none(self.inst.n() + 1));
            let lb = if price.upper.is_finite() && price.upper > 0.0 { sum_pi / price.upper.max(1e-12) } else { 0.0 };
            if above(lb, m) {
                lo = v;
            } else {
                hi = v;
            }
        }
        lo
    }

    /// The dual objective of `duals` (the master's layout: π, the subset-row cuts' penalties, the
    /// capacity cuts' duals) in the LP at route bound v: Σ π − Σ penalties + Σ σ_S·k(S, v).
    fn dual_objective(&self, duals: &[f64], v: f64) -> f64 {
        let n = self.inst.n();
        let nc = self.cuts.len().min(duals.len().saturating_sub(n));
        let pi: f64 = duals[..n].iter().sum();
        let pen: f64 = duals[n..n + nc].iter().sum();
        let cap: f64 = duals.iter().skip(n + nc).zip(&self.caps).map(|(&y, c)| y * c.rhs(v)).sum();
        pi - pen + cap
    }

    /// Column generation at route bound v: is z(v) > m?
    fn test(&mut self, v: f64, deadline: Instant) -> (Verdict, usize) {
        // whether cuts tail off is judged at each v anew ([`Colgen::cuts_tailed`])
        self.cuts_tailed = false;
        let lp = self.node_lp(v, &Forbidden::none(self.inst.n() + 1), deadline);
        (lp.verdict, lp.iterations)
    }

    /// Branch-and-price at route bound v (depth first, the child that uses the arc first): are
    /// there at most m elementary routes ≤ v that cover every waypoint? `Branched` when every node
    /// is pruned (L* > v), `Improved` with the routes when a node's LP is integral, else the root's
    /// verdict (`Fits` with the root LP when the tree was cut short by `deadline`).
    fn branch_and_price(&mut self, v: f64, deadline: Instant) -> Bp {
        self.cuts_tailed = false;
        let size = self.inst.n() + 1;
        let m = self.inst.fleet.uavs;
        let mut stack = vec![Forbidden::none(size)];
        let (mut nodes, mut iterations) = (0usize, 0usize);
        let mut root: Option<Verdict> = None;
        let cut_short = |root: Option<Verdict>, nodes, iterations| Bp {
            verdict: match root {
                Some(Verdict::Fits { lp }) => Verdict::Fits { lp },
                Some(r) => r,
                None => Verdict::Undecided { routes_lb: 0.0 },
            },
            iterations,
            nodes,
            routes: None,
        };
        while let Some(fb) = stack.pop() {
            if Instant::now() >= deadline {
                return cut_short(root, nodes, iterations);
            }
            let lp = self.node_lp(v, &fb, deadline);
            nodes += 1;
            iterations += lp.iterations;
            root.get_or_insert(lp.verdict);
            match lp.verdict {
                Verdict::Exceeds { .. } => continue,
                Verdict::Fits { .. } => {}
                _ => return cut_short(root, nodes, iterations),
            }
            if lp.artificial <= 1e-9 && lp.x.iter().all(|&(_, x)| (x - x.round()).abs() <= 1e-6) {
                // integral: the routes, made elementary, are a route set ≤ v if they still fit
                let mut routes: Vec<Vec<usize>> = Vec::new();
                for &(k, x) in &lp.x {
                    for _ in 0..x.round() as usize {
                        routes.push(self.columns[k].nodes.clone());
                    }
                }
                let routes = partition(self.inst, routes);
                let fits = routes.len() <= m
                    && routes.iter().all(|r| super::result::route_length(self.inst, r) <= v)
                    && covers(&routes, self.inst.n());
                if fits {
                    let longest = routes.iter().map(|r| super::result::route_length(self.inst, r)).fold(0.0, f64::max);
                    return Bp { verdict: Verdict::Improved { longest }, iterations, nodes, routes: Some(routes) };
                }
                // an integral cover that is no route set ≤ v (its repeats cost length): undecided
                return cut_short(root, nodes, iterations);
            }
            let Some((a, b)) = self.branching_arc(&lp.x) else {
                return cut_short(root, nodes, iterations);
            };
            stack.push(fb.without(a, b));
            stack.push(fb.using(a, b));
        }
        let root_lp = match root {
            Some(Verdict::Fits { lp }) => lp,
            _ => f64::NAN,
        };
        if root_lp.is_nan() {
            // the root itself exceeded: the LP alone decided
            return Bp {
                verdict: root.unwrap_or(Verdict::Undecided { routes_lb: 0.0 }),
                iterations,
                nodes,
                routes: None,
            };
        }
        Bp { verdict: Verdict::Branched { root_lp }, iterations, nodes, routes: None }
    }

    /// The arc whose flow in the master's solution `x` is nearest ½ among those strictly between 0
    /// and 1, if any. Such an arc is cut off in both children: forbidding it removes its columns,
    /// and using it removes the other arcs out of a (or into b, for a = 0), which carry the rest of
    /// a's cover (a flow of 1.5 on one arc, by routes that cover a twice, would be left unchanged
    /// by the child that uses it).
    fn branching_arc(&self, x: &[(usize, f64)]) -> Option<(usize, usize)> {
        let mut flow: HashMap<(usize, usize), f64> = HashMap::new();
        for &(k, val) in x {
            let mut prev = 0;
            for &i in &self.columns[k].nodes {
                *flow.entry((prev, i)).or_default() += val;
                prev = i;
            }
            *flow.entry((prev, 0)).or_default() += val;
        }
        let mut best: Option<((usize, usize), f64)> = None;
        for (&arc, &f) in &flow {
            if f > 1e-6 && f < 1.0 - 1e-6 {
                let score = (f - 0.5).abs();
                // ties by arc, so the search is deterministic
                if best.is_none_or(|(a, s)| score < s - 1e-12 || (score <= s + 1e-12 && arc < a)) {
                    best = Some((arc, score));
                }
            }
        }
        best.map(|b| b.0)
    }

    /// Column generation at route bound v over the routes that use no arc of `fb`: is z(v) > m?
    /// Where the LP converges at z ≤ m, the ng-neighbourhoods grow over the cycles of its routes
    /// ([`Colgen::grow_ng`]), then violated cuts are added (up to `o.cap_cuts` and `o.sr_cuts` in
    /// all), and the column generation goes on.
    fn node_lp(&mut self, v: f64, fb: &Forbidden, deadline: Instant) -> NodeLp {
        self.ng_at = None;
        let (mut iterations, mut floor) = (0, 0.0);
        loop {
            let lp = self.node_lp_pass(v, fb, deadline, floor);
            iterations += lp.iterations;
            match (lp.regrow, lp.verdict) {
                // Farley's bounds over the larger route set bound this one's LP from below too
                (true, Verdict::Undecided { routes_lb }) => floor = routes_lb,
                _ => return NodeLp { iterations, ..lp },
            }
        }
    }

    /// One column generation of [`Colgen::node_lp`] with the ng-neighbourhoods as they are (a
    /// master of the pool's routes they allow), from Farley's bound `floor`.
    fn node_lp_pass(&mut self, v: f64, fb: &Forbidden, deadline: Instant, floor: f64) -> NodeLp {
        let n = self.inst.n();
        let m = self.inst.fleet.uavs as f64;
        let end = |verdict, iterations| NodeLp { verdict, iterations, x: Vec::new(), artificial: 0.0, regrow: false };
        if (1..=n).any(|i| self.reach[i] > v) {
            // a waypoint out of reach: no route set ≤ v covers it
            return end(Verdict::Exceeds { routes_lb: f64::INFINITY }, 0);
        }
        let mut pb = ColProblem::default();
        let rows: Vec<Row> = (0..n).map(|_| pb.add_row(1.0..)).collect();
        // the cuts so far, one row each: the subset-row cuts', then the capacity cuts' (at this v);
        // `extra` says which cut each row after the first n is, in the model's order
        let mut sr_rows: Vec<Row> = (0..self.cuts.len()).map(|_| pb.add_row(..=1.0)).collect();
        let mut cap_rows: Vec<Row> = self.caps.iter().map(|c| pb.add_row(c.rhs(v)..)).collect();
        let mut extra: Vec<Extra> =
            (0..self.cuts.len()).map(Extra::Sr).chain((0..self.caps.len()).map(Extra::Cap)).collect();
        let mut model = pb.optimise(Sense::Minimise);
        model.make_quiet();
        model.set_option("threads", self.o.threads as i32);
        if let Some(t) = self.dual_tol {
            model.set_option("dual_feasibility_tolerance", t);
        }
        // artificial columns keep the master feasible where the node's arcs leave a waypoint no
        // route of the pool (the bound is Farley's over real routes, so they cannot weaken it)
        let mut map: Vec<usize> = Vec::new();
        let mut cols: Vec<highs::Col> = Vec::new();
        for (i, r) in rows.iter().enumerate() {
            // in the capacity cuts as the route to waypoint i + 1 alone
            let mut f = vec![(*r, 1.0)];
            f.extend(self.caps.iter().zip(&cap_rows).filter(|(c, _)| c.member[i + 1]).map(|(_, &row)| (row, 1.0)));
            cols.push(model.add_col(ARTIFICIAL_COST * (n as f64 + 1.0), 0.0..f64::INFINITY, f));
            map.push(usize::MAX);
        }
        let mut model = Some(model);
        let mut scanned = 0usize;
        let mut best_lb: f64 = floor;
        let mut iterations = 0;
        // a root LP starts its smoothing from the last root LP's duals (a nearby v: near its optimum)
        let mut sep: Option<Vec<f64>> = if fb.any {
            None
        } else {
            self.root_pi.clone().filter(|p| p.len() == n + self.cuts.len() + self.caps.len())
        };
        // the LP's value where the last capacity cuts were added, and whether they tailed off
        let mut cap_at: Option<f64> = None;
        let mut caps_tailed = false;
        // the LP's value where the last cuts were added
        let mut cut_at: Option<f64> = None;
        loop {
            // columns of the pool within v, allowed at this node, not yet in the model
            for (k, c) in self.columns.iter().enumerate().skip(scanned) {
                if c.length > v || !c.ng_ok || !fb.allows(&c.nodes) {
                    continue;
                }
                let mut counts: Vec<(Row, f64)> = Vec::new();
                for &i in &c.nodes {
                    match counts.iter_mut().find(|(r, _)| *r == rows[i - 1]) {
                        Some(e) => e.1 += 1.0,
                        None => counts.push((rows[i - 1], 1.0)),
                    }
                }
                for (ci, cut) in self.cuts.iter().enumerate() {
                    let coef = cut_coefficient(cut, &c.nodes);
                    if coef > 0.0 {
                        counts.push((sr_rows[ci], coef));
                    }
                }
                for (ci, cap) in self.caps.iter().enumerate() {
                    let coef = cap.coefficient(&c.nodes);
                    if coef > 0.0 {
                        counts.push((cap_rows[ci], coef));
                    }
                }
                if let Some(md) = model.as_mut() {
                    cols.push(md.add_col(1.0, 0.0..f64::INFINITY, counts));
                    map.push(k);
                }
            }
            scanned = self.columns.len();
            let layout = (n, self.cuts.len(), self.caps.len());
            let Some((z, duals, x)) = model.take().and_then(|md| solve_master(md, layout, &extra, &mut model)) else {
                return end(Verdict::Undecided { routes_lb: best_lb }, iterations);
            };
            iterations += 1;
            self.last_pi = Some(duals.clone());
            if !fb.any {
                self.root_pi = Some(duals.clone());
            }
            // price on smoothed duals (fewer iterations), keeping the columns that price out on
            // the master's own; on a mispricing the master's duals, then the exact labelling
            let center = match sep.take() {
                Some(c) if c.len() == duals.len() => {
                    c.iter().zip(&duals).map(|(a, b)| self.o.smoothing * a + (1.0 - self.o.smoothing) * b).collect()
                }
                _ => duals.clone(),
            };
            // (each pricing returns only routes not in the pool: see `Colgen::price`)
            let mut price = self.price(&center, v, deadline, true, fb);
            self.repeats += price.repeats;
            // (the active cuts and arc prizes of the master's duals once, not per route)
            let (cuts_now, beta_now) = (self.active_cuts(&duals), self.arc_prizes(&duals));
            price.routes.retain(|r| route_value(r, &duals[..n], &cuts_now, &beta_now) > 1.0 + 1e-9);
            sep = Some(center);
            if price.routes.is_empty() {
                sep = None;
                price = self.price(&duals, v, deadline, true, fb);
                self.repeats += price.repeats;
            }
            if price.routes.is_empty() {
                price = self.price(&duals, v, deadline, false, fb);
                self.repeats += price.repeats;
                // stopped at the label cap with nothing priced out: a larger cap, while the clock
                // allows (the labels it did not reach may hold the routes that price out)
                while price.routes.is_empty() && price.capped {
                    self.cap_stops += 1;
                    if self.label_cap >= self.o.max_labels.saturating_mul(CAP_GROWTH) || Instant::now() >= deadline {
                        break;
                    }
                    self.label_cap = self.label_cap.saturating_mul(2);
                    price = self.price(&duals, v, deadline, false, fb);
                    self.repeats += price.repeats;
                }
            }
            // the dual objective: Σ π less the subset-row cuts' penalties (their rows' right-hand
            // sides are 1), plus the capacity cuts' duals times their right-hand sides
            let dual_obj = self.dual_objective(&duals, v);
            if price.upper.is_finite() && price.upper > 0.0 {
                best_lb = best_lb.max(dual_obj / price.upper.max(1.0));
            }
            if above(best_lb, m) {
                return end(Verdict::Exceeds { routes_lb: best_lb }, iterations);
            }
            let mut added = 0;
            for r in price.routes {
                if self.add_column(r) {
                    added += 1;
                }
            }
            if price.exact && added == 0 {
                // converged: no column prices out, z(v) = z; cuts, or the answer
                let real: Vec<(usize, f64)> = x
                    .iter()
                    .zip(&map)
                    .filter(|&(&val, &k)| k != usize::MAX && val > 1e-9)
                    .map(|(&val, &k)| (k, val))
                    .collect();
                if let Some(z0) = cut_at.take() {
                    if z - z0 < CUT_MIN_GAIN * (m - z0) {
                        self.cuts_tailed = true;
                    }
                }
                if let Some(z0) = cap_at.take() {
                    if z - z0 < CUT_MIN_GAIN * (m - z0) {
                        caps_tailed = true;
                    }
                }
                if let Some(z0) = self.ng_at.take() {
                    if z - z0 < CUT_MIN_GAIN * (m - z0) {
                        self.ng_tailed = true;
                    }
                }
                // the routes' cycles first: the cuts are separated on routes the LP will keep
                if !self.ng_tailed && !above(z, m) && Instant::now() < deadline && self.grow_ng(&real) {
                    self.ng_at = Some(z);
                    return NodeLp { regrow: true, ..end(Verdict::Undecided { routes_lb: best_lb }, iterations) };
                }
                // capacity cuts first: they leave the pricing's labels as they are (arc prizes)
                let caps: Vec<CapCut> =
                    if !caps_tailed && !above(z, m) && self.caps.len() < self.o.cap_cuts && Instant::now() < deadline {
                        self.separate_caps(&real, v)
                    } else {
                        Vec::new()
                    };
                if !caps.is_empty() {
                    if let Some(md) = model.as_mut() {
                        for cap in caps {
                            let factors = self.row_factors(&cols, &map, |r| cap.coefficient(r));
                            cap_rows.push(md.add_row(cap.rhs(v).., factors));
                            extra.push(Extra::Cap(self.caps.len()));
                            self.caps.push(cap);
                        }
                    }
                    sep = None;
                    cap_at = Some(z);
                    continue;
                }
                let found: Vec<Cut> = if self.cuts_on
                    && !self.cuts_tailed
                    // not shown above m (a converged z of m + 4e-16 is m: cuts may raise it)
                    && !above(z, m)
                    && self.cuts.len() < self.o.sr_cuts.min(MAX_CUTS)
                    && Instant::now() < deadline
                {
                    self.separate(&real)
                } else {
                    Vec::new()
                };
                if !found.is_empty() {
                    if let Some(md) = model.as_mut() {
                        for cut in found {
                            let factors = self.row_factors(&cols, &map, |r| cut_coefficient(&cut, r));
                            sr_rows.push(md.add_row(..=1.0, factors));
                            extra.push(Extra::Sr(self.cuts.len()));
                            self.cuts.push(cut);
                        }
                    }
                    sep = None;
                    cut_at = Some(z);
                    continue;
                }
                let artificial = x.iter().zip(&map).filter(|&(_, &k)| k == usize::MAX).map(|(v, _)| *v).sum();
                return NodeLp { verdict: Verdict::Fits { lp: z }, iterations, x: real, artificial, regrow: false };
            }
            if Instant::now() >= deadline || added == 0 {
                // out of time, or stopped pricing found nothing new (no progress at this label cap)
                return end(Verdict::Undecided { routes_lb: best_lb }, iterations);
            }
        }
    }

    /// Subset-row cuts over three waypoints that the master's solution `x` (pool index, value)
    /// violates by more than [`CUT_VIOLATION`], most violated first, each waypoint in at most
    /// [`CUTS_PER_WAYPOINT`] of them and at most [`CUTS_PER_ROUND`] (nor more than the cap leaves).
    fn separate(&self, x: &[(usize, f64)]) -> Vec<Cut> {
        let n = self.inst.n();
        // the waypoints of fractional columns; only their triples can be violated
        let mut cand: Vec<usize> = x
            .iter()
            .filter(|&&(_, val)| val < 1.0 - 1e-6)
            .flat_map(|&(k, _)| self.columns[k].nodes.iter().copied())
            .collect();
        cand.sort_unstable();
        cand.dedup();
        let mut pos = vec![usize::MAX; n + 1];
        for (p, &i) in cand.iter().enumerate() {
            pos[i] = p;
        }
        let c = cand.len();
        // visits of each column to each candidate
        let mut count = vec![0u8; x.len() * c];
        for (r, &(k, _)) in x.iter().enumerate() {
            for &i in &self.columns[k].nodes {
                if pos[i] != usize::MAX {
                    count[r * c + pos[i]] = count[r * c + pos[i]].saturating_add(1);
                }
            }
        }
        let have: HashSet<[usize; 3]> = self.cuts.iter().map(|c| c.set).collect();
        let mut viol: Vec<(f64, [usize; 3])> = Vec::new();
        for a in 0..c {
            for b in a + 1..c {
                for d in b + 1..c {
                    let mut lhs = 0.0;
                    for (r, &(_, val)) in x.iter().enumerate() {
                        let t = count[r * c + a] as u32 + count[r * c + b] as u32 + count[r * c + d] as u32;
                        if t >= 2 {
                            lhs += val * (t / 2) as f64;
                        }
                    }
                    let cut = [cand[a], cand[b], cand[d]];
                    if lhs > 1.0 + CUT_VIOLATION && !have.contains(&cut) {
                        viol.push((lhs, cut));
                    }
                }
            }
        }
        viol.sort_by(|p, q| q.0.total_cmp(&p.0).then(p.1.cmp(&q.1)));
        let room = self.o.sr_cuts.min(MAX_CUTS).saturating_sub(self.cuts.len()).min(CUTS_PER_ROUND);
        let mut uses = vec![0usize; n + 1];
        let mut picked = Vec::new();
        for (_, set) in viol {
            if picked.len() >= room {
                break;
            }
            if set.iter().all(|&i| uses[i] < CUTS_PER_WAYPOINT) {
                for &i in &set {
                    uses[i] += 1;
                }
                picked.push(self.with_memory(set, x));
            }
        }
        picked
    }

    /// The master's columns' nonzero coefficients in a new row, `coef` of each column's route: the
    /// pool's (`map[pos]`), or for an artificial column (the first n) the route to its waypoint
    /// alone (in no subset-row cut, in the capacity cuts whose set holds it).
    fn row_factors(
        &self,
        cols: &[highs::Col],
        map: &[usize],
        coef: impl Fn(&[usize]) -> f64,
    ) -> Vec<(highs::Col, f64)> {
        cols.iter()
            .zip(map)
            .enumerate()
            .map(|(pos, (&c, &k))| (c, if k == usize::MAX { coef(&[pos + 1]) } else { coef(&self.columns[k].nodes) }))
            .filter(|&(_, x)| x > 0.0)
            .collect()
    }

    /// Capacity cuts ([`CapCut`]) at route bound v that the master's solution `x` (pool index,
    /// value) violates by more than [`CAP_VIOLATION`], most violated first, at most
    /// [`CAPS_PER_ROUND`] (nor more than `o.cap_cuts` leaves), none already held. The sets are
    /// grown from each waypoint, adding the waypoint with the most flow to the set (the nearest
    /// of those with none), and every set on the way is tried: its spanning tree is kept up to date
    /// (the tree of S ∪ {j} is within the tree of S and j's edges).
    fn separate_caps(&self, x: &[(usize, f64)], v: f64) -> Vec<CapCut> {
        let n = self.inst.n();
        let size = n + 1;
        let room = self.o.cap_cuts.saturating_sub(self.caps.len()).min(CAPS_PER_ROUND);
        if room == 0 || n < 2 {
            return Vec::new();
        }
        let d = |a: usize, b: usize| self.sp[a * size + b].min(self.sp[b * size + a]);
        let m = self.inst.fleet.uavs as f64;
        // the flow on each edge (either way), and each node's total
        let mut flow = vec![0.0; size * size];
        for &(k, val) in x {
            let mut prev = 0;
            for &i in self.columns[k].nodes.iter().chain(std::iter::once(&0)) {
                flow[prev * size + i] += val;
                flow[i * size + prev] += val;
                prev = i;
            }
        }
        let deg: Vec<f64> = (0..size).map(|j| flow[j * size..(j + 1) * size].iter().sum()).collect();
        let key = |member: &[bool]| -> Vec<u64> {
            let mut bits = vec![0u64; size.div_ceil(64)];
            for i in (0..member.len()).filter(|&i| member[i]) {
                bits[i >> 6] |= 1 << (i & 63);
            }
            bits
        };
        let mut seen: HashSet<Vec<u64>> = self.caps.iter().map(|c| key(&c.member)).collect();
        let mut found: Vec<(f64, CapCut)> = Vec::new();
        let mut parent = vec![0usize; size];
        for seed in 1..=n {
            let mut member = vec![false; size];
            member[seed] = true;
            let mut inside = vec![seed];
            let mut conn: Vec<f64> = flow[seed * size..(seed + 1) * size].to_vec();
            let mut near: Vec<f64> = (0..size).map(|k| d(seed, k)).collect();
            // 2 × the entries into S, and the spanning tree of S ∪ {0} as (length, a, b)
            let mut cross = deg[seed];
            let mut tree: Vec<(f64, usize, usize)> = vec![(d(0, seed), 0, seed)];
            let mut d_min = d(0, seed);
            for _ in 1..n {
                let Some(j) = (1..=n)
                    .filter(|&j| !member[j])
                    .max_by(|&a, &b| conn[a].total_cmp(&conn[b]).then(near[b].total_cmp(&near[a])).then(b.cmp(&a)))
                else {
                    break;
                };
                cross += deg[j] - 2.0 * conn[j];
                for k in 0..size {
                    conn[k] += flow[j * size + k];
                    near[k] = near[k].min(d(j, k));
                }
                d_min = d_min.min(d(0, j));
                // Kruskal over the old tree and j's edges to it
                let mut edges = std::mem::take(&mut tree);
                edges.push((d(0, j), 0, j));
                edges.extend(inside.iter().map(|&i| (d(i, j), i, j)));
                edges.sort_by(|p, q| p.0.total_cmp(&q.0));
                member[j] = true;
                inside.push(j);
                for &i in inside.iter().chain(std::iter::once(&0)) {
                    parent[i] = i;
                }
                fn root(parent: &mut [usize], mut i: usize) -> usize {
                    while parent[i] != i {
                        parent[i] = parent[parent[i]];
                        i = parent[i];
                    }
                    i
                }
                let mut mst = 0.0;
                for (len, a, b) in edges {
                    let (ra, rb) = (root(&mut parent, a), root(&mut parent, b));
                    if ra != rb {
                        parent[ra] = rb;
                        mst += len;
                        tree.push((len, a, b));
                    }
                }
                let cut = CapCut { member: member.clone(), mst, d_min };
                let violation = cut.rhs(v) - 0.5 * cross;
                // a set that needs m routes or more says little more than Σ λ ≥ m: it pins the LP
                // at exactly m (rugged58 of the bench: 3.73 → 4.0 routes), where the subset-row
                // cuts that can lift it above m then tail off (rugged55's proof point, proven in
                // 37 s without it, stayed at 3.0 after 34 nodes with it)
                if cut.rhs(v) >= m {
                    continue;
                }
                if violation > CAP_VIOLATION && seen.insert(key(&member)) {
                    found.push((violation, cut));
                }
            }
        }
        found.sort_by(|p, q| q.0.total_cmp(&p.0));
        found.into_iter().take(room).map(|(_, c)| c).collect()
    }

    /// The cut over `set` with the least memory that keeps its left-hand side at `x`: the waypoints
    /// each route of `x` visits between its first and last visit to the set, where it visits two or
    /// more of them (a route's count of the set is then never reset between those visits).
    fn with_memory(&self, set: [usize; 3], x: &[(usize, f64)]) -> Cut {
        let mut memory = vec![false; self.inst.n() + 1];
        for &i in &set {
            memory[i] = true;
        }
        for &(k, _) in x {
            let r = &self.columns[k].nodes;
            let at: Vec<usize> = (0..r.len()).filter(|&p| set.contains(&r[p])).collect();
            if at.len() >= 2 {
                for &i in &r[at[0]..=at[at.len() - 1]] {
                    memory[i] = true;
                }
            }
        }
        Cut { set, memory }
    }

    /// The active cuts of `duals` (those with a positive penalty, at most 64): for each waypoint the
    /// masks of the active cuts that hold it in their set and in their memory, and each active cut's
    /// penalty.
    fn active_cuts(&self, duals: &[f64]) -> Cuts {
        let n = self.inst.n();
        let mut cuts = Cuts { member: vec![0; n + 1], keep: vec![0; n + 1], pen: Vec::new() };
        for (c, &p) in duals.iter().skip(n).enumerate() {
            if p > 1e-9 && cuts.pen.len() < 64 && c < self.cuts.len() {
                let bit = 1u64 << cuts.pen.len();
                for &i in &self.cuts[c].set {
                    cuts.member[i] |= bit;
                }
                for (i, &m) in self.cuts[c].memory.iter().enumerate() {
                    if m {
                        cuts.keep[i] |= bit;
                    }
                }
                cuts.pen.push(p);
            }
        }
        cuts
    }

    /// Σ π over the route's visits less its cuts' penalties (a cut's penalty once per second visit
    /// to its set): the route's value against the duals, 1 − its reduced cost.
    #[cfg(test)]
    fn route_value(&self, nodes: &[usize], duals: &[f64]) -> f64 {
        let cuts = self.active_cuts(duals);
        route_value(nodes, &duals[..self.inst.n()], &cuts, &self.arc_prizes(duals))
    }

    /// The capacity cuts' duals as arc prizes: σ/2 on each arc across a cut's boundary, both ways
    /// (row-major over 0..=n); empty when no capacity cut has a positive dual in `duals`.
    fn arc_prizes(&self, duals: &[f64]) -> Vec<f64> {
        let n = self.inst.n();
        let size = n + 1;
        let first = n + self.cuts.len();
        let active: Vec<(&CapCut, f64)> =
            duals.iter().skip(first).zip(&self.caps).filter(|p| *p.0 > 1e-12).map(|(&y, c)| (c, y)).collect();
        if active.is_empty() {
            return Vec::new();
        }
        let mut beta = vec![0.0; size * size];
        for (c, y) in active {
            let (ins, outs): (Vec<usize>, Vec<usize>) = (0..size).partition(|&i| c.member[i]);
            for &a in &ins {
                for &b in &outs {
                    beta[a * size + b] += 0.5 * y;
                    beta[b * size + a] += 0.5 * y;
                }
            }
        }
        beta
    }

    /// Exact ng-route labelling for max Σ π − cut penalties over routes ≤ v (with a completion
    /// bound), returning the best routes with a value > 1 (negative reduced cost) and an upper bound
    /// on the maximum. `duals` holds the rows' π, then the penalties of the first cuts (none when it
    /// holds n values). Routes using an arc of `fb` are left out. Bidirectional
    /// ([`ColgenOpts::bidirectional`], [`Colgen::join`]) where the distances are symmetric: with no
    /// arc forbidden one labelling serves both halves, otherwise a second one runs on the reversed
    /// arcs.
    fn price(&self, duals: &[f64], v: f64, deadline: Instant, heuristic: bool, fb: &Forbidden) -> Pricing {
        let bidir = self.o.bidirectional && self.symmetric;
        // labels are extended only below half (the joins make the routes)
        let half = if bidir { 0.5 * v } else { f64::INFINITY };
        let inst = self.inst;
        let n = inst.n();
        let size = n + 1;
        let mut pi = vec![0.0; size];
        for i in 1..=n {
            pi[i] = duals[i - 1];
        }
        let cuts = self.active_cuts(duals);
        // the capacity cuts' arc prizes (empty: none)
        let beta = self.arc_prizes(duals);
        // the heuristic's table is coarser (it bounds nothing; it only prunes); the penalties only
        // lower a route's value, so a bound on Σ π and the arc prizes bounds it
        let ops = if heuristic { COMPLETION_OPS / 8 } else { COMPLETION_OPS };
        let comp = Completion::new(inst, &pi, &beta, v, ops, &self.ng_pos);
        // the pool's best route within v is a lower bound on the maximum: prune against it from
        // the start (labels grow by length, so completed routes come late)
        let mut best = self
            .columns
            .iter()
            .filter(|c| c.length <= v && c.ng_ok && fb.allows(&c.nodes))
            .map(|c| route_value(&c.nodes, &duals[..n], &cuts, &beta))
            .fold(0.0f64, f64::max);
        let run = |backward: bool, best: &mut f64| {
            self.label(&pi, &beta, &cuts, &comp, v, half, heuristic, fb, backward, best, deadline)
        };
        let fwd = run(false, &mut best);
        let bwd = (bidir && fb.any && !fwd.stopped).then(|| run(true, &mut best));
        let mut stopped = fwd.stopped || bwd.as_ref().is_some_and(|b| b.stopped);
        let capped = fwd.capped || bwd.as_ref().is_some_and(|b| b.capped);
        let mut joined: Vec<(f64, u32, u32)> = Vec::new();
        if bidir && !stopped {
            let second = bwd.as_ref().unwrap_or(&fwd);
            stopped = self.join(v, heuristic, &beta, &cuts, &comp, &fwd, second, fb, &mut best, &mut joined, deadline);
        }
        let mut upper = best;
        if stopped && bidir {
            // every route's two halves (or labels dominating them) are alive: either bounds it
            for side in std::iter::once(&fwd).chain(bwd.as_ref()) {
                for (id, l) in side.arena.iter().enumerate().skip(1) {
                    if !side.dead[id] {
                        upper = upper.max(l.prize + comp.bound(l.node as usize, v - l.len));
                    }
                }
            }
        } else if stopped {
            for HeapItem(_, id) in fwd.heap.iter() {
                let l = &fwd.arena[*id as usize];
                if !fwd.dead[*id as usize] {
                    upper = upper.max(l.prize + comp.bound(l.node as usize, v - l.len));
                }
            }
        }
        if heuristic || (stopped && !comp.valid) {
            // a relaxed dominance bounds nothing, nor a stopped search without a completion bound
            upper = f64::INFINITY;
        }
        // every candidate by value: a forward label closed, a backward one closed (its path read
        // backwards), or a join
        #[derive(Clone, Copy)]
        enum Cand {
            Closed(u32),
            ClosedBack(u32),
            Joined(u32, u32),
        }
        let mut cands: Vec<(f64, Cand)> = fwd.found.iter().map(|&(val, id)| (val, Cand::Closed(id))).collect();
        if let Some(b) = &bwd {
            cands.extend(b.found.iter().map(|&(val, id)| (val, Cand::ClosedBack(id))));
        }
        cands.extend(joined.iter().map(|&(val, x, y)| (val, Cand::Joined(x, y))));
        cands.sort_by(|a, b| b.0.total_cmp(&a.0));
        let second = bwd.as_ref().unwrap_or(&fwd);
        // the best ones, at most a few ending at each waypoint (the best routes are near copies);
        // a joined route once (two splits may give it) and within v as summed
        let mut per_end = vec![0usize; size];
        let mut routes: Vec<Vec<usize>> = Vec::new();
        let mut taken: HashSet<Vec<usize>> = HashSet::new();
        let mut from_joins = 0;
        let mut repeats = 0;
        for &(_, cand) in &cands {
            if routes.len() >= self.o.columns_per_pricing {
                break;
            }
            let nodes = match cand {
                Cand::Closed(id) => fwd.path(id),
                Cand::ClosedBack(id) => second.path(id).into_iter().rev().collect(),
                Cand::Joined(x, y) => {
                    let mut nodes = fwd.path(x);
                    nodes.extend(second.path(y).into_iter().rev());
                    nodes
                }
            };
            // within v as the pool sums it (a path read backwards or joined is summed in another
            // order), and not in the pool: a column of the master may still price out by HiGHS's
            // dual feasibility tolerance (1e-7, against `WORTH`), and such repeats would take the
            // places of new routes and, alone, end the LP with nothing added
            if !matches!(cand, Cand::Closed(_)) && super::result::route_length(inst, &nodes) > v {
                continue;
            }
            if self.seen.contains(&nodes) {
                repeats += 1;
                continue;
            }
            let e = &mut per_end[*nodes.last().unwrap_or(&0)];
            if *e < PER_END && taken.insert(nodes.clone()) {
                *e += 1;
                routes.push(nodes);
                from_joins += usize::from(matches!(cand, Cand::Joined(..)));
            }
        }
        Pricing {
            upper,
            exact: !stopped && !heuristic,
            capped: capped && !heuristic,
            routes,
            joined: from_joins,
            repeats,
        }
    }

    /// One labelling of [`Colgen::price`], from the depot, extending labels below `half` (to v
    /// without the joins). `backward`: on the reversed arcs (a label's path, read backwards, ends at
    /// the depot), for the second halves when arcs are forbidden. The best closed route's value
    /// into `best`.
    #[allow(clippy::too_many_arguments)]
    fn label(
        &self,
        pi: &[f64],
        beta: &[f64],
        cuts: &Cuts,
        comp: &Completion,
        v: f64,
        half: f64,
        heuristic: bool,
        fb: &Forbidden,
        backward: bool,
        best: &mut f64,
        deadline: Instant,
    ) -> Side {
        let inst = self.inst;
        let n = inst.n();
        let size = n + 1;
        // the arc a → b as the route uses it, and the shortest way on from k to the route's end
        let forbidden = |a: usize, b: usize| if backward { fb.has(b, a) } else { fb.has(a, b) };
        let ret = if backward { &self.lead } else { &self.ret };
        // the arc prize of a → b (symmetric: either way round)
        let bonus = |a: usize, b: usize| if beta.is_empty() { 0.0 } else { beta[a * size + b] };
        let mut arena: Vec<Label> = vec![Label { node: 0, parent: u32::MAX, len: 0.0, prize: 0.0, mem: 0, cs: 0 }];
        let mut at: Vec<Vec<Group>> = (0..size).map(|_| Vec::new()).collect();
        let mut dead: Vec<bool> = vec![false];
        let mut heap = BinaryHeap::new();
        let mut found: Vec<(f64, u32)> = Vec::new();
        // first legs from the depot
        for k in 1..=n {
            let len = inst.d(0, k);
            if !forbidden(0, k) && len + ret[k] <= v {
                let mem = 1u32 << self.ng_pos[k * size + k];
                let lab = Label { node: k as u16, parent: 0, len, prize: pi[k] + bonus(0, k), mem, cs: cuts.member[k] };
                self.insert(lab, heuristic, cuts, &mut arena, &mut at, &mut dead, &mut heap);
            }
        }
        let mut stopped = false;
        let mut capped = false;
        let mut popped = 0usize;
        let cap = if heuristic { self.o.max_labels } else { self.label_cap };
        while let Some(HeapItem(_, id)) = heap.pop() {
            if dead[id as usize] {
                continue;
            }
            popped += 1;
            capped = arena.len() > cap;
            if capped || (popped % 256 == 0 && Instant::now() >= deadline) {
                heap.push(HeapItem(OrdF(arena[id as usize].len), id));
                stopped = true;
                break;
            }
            let lab = arena[id as usize];
            let j = lab.node as usize;
            if lab.prize + comp.bound(j, v - lab.len) <= *best + 1e-12 {
                continue;
            }
            // close the route here
            if !forbidden(j, 0) && lab.len + inst.d(j, 0) <= v {
                let value = lab.prize + bonus(j, 0);
                if value > *best {
                    *best = value;
                }
                if value > WORTH {
                    found.push((value, id));
                }
            }
            if lab.len >= half {
                continue;
            }
            // the heuristic extends to the nearest waypoints only; the exact labelling to all
            let succ: &[usize] = if heuristic { &self.near[j] } else { &self.all };
            for &k in succ {
                let p = self.ng_pos[j * size + k];
                if (p >= 0 && lab.mem & (1u32 << p) != 0) || forbidden(j, k) {
                    continue;
                }
                let len = lab.len + inst.d(j, k);
                if len + ret[k] > v {
                    continue;
                }
                // a cut whose memory k is not in forgets the route's count; a second visit to a
                // cut's set pays its penalty (and starts its count again)
                let cs = lab.cs & cuts.keep[k];
                let prize = lab.prize + pi[k] + bonus(j, k) - cuts.sum(cs & cuts.member[k]);
                if prize + comp.bound(k, v - len) <= *best + 1e-12 {
                    continue;
                }
                let mut mem = 1u32 << self.ng_pos[k * size + k];
                let mut bits = lab.mem;
                while bits != 0 {
                    let b = bits.trailing_zeros();
                    bits &= bits - 1;
                    let q = self.ng_pos[k * size + self.ng[j][b as usize]];
                    if q >= 0 {
                        mem |= 1u32 << q;
                    }
                }
                let new = Label { node: k as u16, parent: id, len, prize, mem, cs: cs ^ cuts.member[k] };
                self.insert(new, heuristic, cuts, &mut arena, &mut at, &mut dead, &mut heap);
            }
        }
        Side { arena, at, dead, found, heap, stopped, capped }
    }

    /// The joins of the bidirectional pricing (distances symmetric bit for bit). A route
    /// 0 → … → i → j → … → 0 within v has an arc (i, j) over its midpoint: the part up to i and the
    /// part from j, read backwards from the depot, are both at most v/2, so the first is a label of
    /// `first` and the second one of `second` (labellings that extend labels below v/2), or each is
    /// dominated by one; a route whose first or last arc is over its midpoint is a label closed. The
    /// routes joined from a label a at i and a label b at j, read backwards, with
    /// len a + d(i, j) + len b ≤ v, both ≤ v/2, (i, j) not in `fb` and disjoint ng-memories,
    /// therefore hold every elementary route; each is an ng-route (a waypoint it revisits too soon
    /// would be in both memories). With no arc forbidden one labelling is both sides, and a route
    /// and its reverse are the same column, so only len b ≤ len a is joined (of the two halves'
    /// dominating labels, one order has the shorter second). A join pays the penalty of every cut
    /// whose set both ends have visited an odd number of times: the count runs on across the arc.
    /// The best join's value into `best` (joins worth no more than it, or than 1, are cut off:
    /// `best` is exact); those worth a column (value > 1, at most `columns_per_pricing` of the best
    /// kept track of) into `joined` as (value, a, b). Whether the deadline stopped it.
    #[allow(clippy::too_many_arguments)]
    fn join(
        &self,
        v: f64,
        heuristic: bool,
        beta: &[f64],
        cuts: &Cuts,
        comp: &Completion,
        first: &Side,
        second: &Side,
        fb: &Forbidden,
        best: &mut f64,
        joined: &mut Vec<(f64, u32, u32)>,
        deadline: Instant,
    ) -> bool {
        let inst = self.inst;
        let half = 0.5 * v;
        // one labelling for both halves: a route and its reverse are the same column (length, Σ π
        // and cut coefficients), so the second half is the shorter one
        let same = std::ptr::eq(first, second);
        let (arena, dead) = (&first.arena, &first.dead);
        let at = &second.at;
        // each node's groups by their best prize within v/2, best first (a front's prizes rise
        // with its lengths): (prize, group, labels within v/2)
        let by_prize: Vec<Vec<(f64, usize, usize)>> = at
            .iter()
            .map(|groups| {
                let mut g: Vec<(f64, usize, usize)> = groups
                    .iter()
                    .enumerate()
                    .filter_map(|(gi, g)| {
                        let p = g.front.partition_point(|e| e.len <= half);
                        (p > 0).then(|| (g.front[p - 1].prize, gi, p))
                    })
                    .collect();
                g.sort_by(|a, b| b.0.total_cmp(&a.0).then(a.1.cmp(&b.1)));
                g
            })
            .collect();
        // each node's labels within v/2 by length, with the best prize up to each: (len, prize)
        let reach_best: Vec<Vec<(f64, f64)>> = at
            .iter()
            .map(|groups| {
                let mut e: Vec<(f64, f64)> = groups
                    .iter()
                    .flat_map(|g| g.front.iter().filter(|e| e.len <= half).map(|e| (e.len, e.prize)))
                    .collect();
                e.sort_by(|a, b| a.0.total_cmp(&b.0));
                let mut run = f64::NEG_INFINITY;
                for x in e.iter_mut() {
                    run = run.max(x.1);
                    x.1 = run;
                }
                e
            })
            .collect();
        // first halves, the most promising first
        let mut firsts: Vec<(f64, u32)> = (1..arena.len())
            .filter(|&id| !dead[id] && arena[id].len <= half)
            .map(|id| {
                let l = &arena[id];
                (l.prize + comp.bound(l.node as usize, v - l.len), id as u32)
            })
            .collect();
        firsts.sort_by(|a, b| b.0.total_cmp(&a.0).then(a.1.cmp(&b.1)));
        let keep = JOIN_KEEP * self.o.columns_per_pricing.max(1);
        // the values of the best `keep` columns so far (a min-heap)
        let mut top: BinaryHeap<std::cmp::Reverse<OrdF>> = BinaryHeap::new();
        for (count, &(ub, id)) in firsts.iter().enumerate() {
            if count % 256 == 255 && Instant::now() >= deadline {
                return true;
            }
            // below it a join can neither raise `best` nor make a column among the best kept
            let cutoff = join_cutoff(&top, keep, *best);
            if ub <= cutoff + 1e-12 {
                break;
            }
            let a = &arena[id as usize];
            let i = a.node as usize;
            let succ: &[usize] = if heuristic { &self.near[i] } else { &self.all };
            for &j in succ {
                if fb.has(i, j) {
                    continue;
                }
                // the arc prize of the joining arc (i, j)
                let bij = if beta.is_empty() { 0.0 } else { beta[i * (inst.n() + 1) + j] };
                let room = (v - a.len - inst.d(i, j)).min(if same { a.len } else { half });
                if room < 0.0 {
                    continue;
                }
                let rb = &reach_best[j];
                let r = rb.partition_point(|e| e.0 <= room);
                if r == 0 {
                    continue;
                }
                let mut cutoff = join_cutoff(&top, keep, *best);
                if a.prize + bij + rb[r - 1].1 <= cutoff + 1e-12 {
                    continue;
                }
                // a's memory as positions in ng[j]: a label b at j shares no waypoint with it iff
                // b.mem & mask = 0
                let mask = self.memory_at(i, a.mem, j);
                for &(gp, gi, p) in &by_prize[j] {
                    if a.prize + bij + gp <= cutoff + 1e-12 {
                        break;
                    }
                    let g = &at[j][gi];
                    // exact: one memory and cut state per group; the heuristic's one group holds
                    // every memory, so its best few labels are tried
                    if !heuristic && g.mem & mask != 0 {
                        continue;
                    }
                    let q = g.front[..p].partition_point(|e| e.len <= room);
                    if q == 0 {
                        continue;
                    }
                    let tries = if heuristic { q.min(HEURISTIC_JOIN_TRIES) } else { 1 };
                    for e in g.front[q - tries..q].iter().rev() {
                        let b = &second.arena[e.id as usize];
                        if b.mem & mask != 0 {
                            continue;
                        }
                        let value = a.prize + bij + e.prize - cuts.sum(a.cs & b.cs);
                        if value > *best {
                            *best = value;
                        }
                        if value > WORTH {
                            joined.push((value, id, e.id));
                            top.push(std::cmp::Reverse(OrdF(value)));
                            if top.len() > keep {
                                top.pop();
                            }
                        }
                        cutoff = join_cutoff(&top, keep, *best);
                        break;
                    }
                }
            }
        }
        false
    }

    /// Whether the route 0 → nodes → 0 is an ng-route of the neighbourhoods as they are: it
    /// returns to no waypoint its ng-memory holds.
    fn ng_allows(&self, nodes: &[usize]) -> bool {
        let size = self.inst.n() + 1;
        let mut mem = 1u32;
        for w in nodes.windows(2) {
            let (j, k) = (w[0], w[1]);
            let p = self.ng_pos[j * size + k];
            if p >= 0 && mem & (1u32 << p) != 0 {
                return false;
            }
            mem = 1 | self.memory_at(j, mem, k);
        }
        true
    }

    /// Dynamic ng-neighbourhoods (Roberti & Mingozzi): for each cycle i → … → i of the routes in
    /// `x` (pool index, value), i joins the neighbourhood of every waypoint on the cycle, so no
    /// ng-route makes that cycle again; a cycle is left as it is where a neighbourhood on it is
    /// full (`o.ng_grow`, at most [`NG_MAX`]). Whether any neighbourhood grew. Every set of
    /// neighbourhoods relaxes the elementary routes, so the bounds stay valid as they grow, and
    /// they are kept for the whole search.
    fn grow_ng(&mut self, x: &[(usize, f64)]) -> bool {
        let size = self.inst.n() + 1;
        let cap = self.o.ng_grow.min(NG_MAX);
        if self.ng[1..].iter().all(|l| l.len() >= cap) {
            // no room anywhere (growth off: `ng_grow` ≤ `ng_size`, the default)
            return false;
        }
        let mut grown = false;
        let mut last = vec![usize::MAX; size];
        for &(k, _) in x {
            let nodes = self.columns[k].nodes.clone();
            last.iter_mut().for_each(|l| *l = usize::MAX);
            for (q, &i) in nodes.iter().enumerate() {
                let p = std::mem::replace(&mut last[i], q);
                if p == usize::MAX {
                    continue;
                }
                let mut missing: Vec<usize> =
                    nodes[p + 1..q].iter().copied().filter(|&j| self.ng_pos[j * size + i] < 0).collect();
                missing.sort_unstable();
                missing.dedup();
                if missing.is_empty() || missing.iter().any(|&j| self.ng[j].len() >= cap) {
                    continue;
                }
                for j in missing {
                    self.ng_pos[j * size + i] = self.ng[j].len() as i8;
                    self.ng[j].push(i);
                    self.ng_added += 1;
                }
                grown = true;
            }
        }
        if grown {
            for k in 0..self.columns.len() {
                self.columns[k].ng_ok = self.columns[k].ng_ok && self.ng_allows(&self.columns[k].nodes);
            }
        }
        grown
    }

    /// The ng-memory `mem_i` (positions in ng[i]) as positions in ng[j]: its waypoints that ng[j]
    /// holds (a memory at j holds only those).
    fn memory_at(&self, i: usize, mem_i: u32, j: usize) -> u32 {
        let size = self.inst.n() + 1;
        let mut mask = 0u32;
        let mut bits = mem_i;
        while bits != 0 {
            let b = bits.trailing_zeros();
            bits &= bits - 1;
            let q = self.ng_pos[j * size + self.ng[i][b as usize]];
            if q >= 0 {
                mask |= 1u32 << q;
            }
        }
        mask
    }

    /// Adds `lab` at its node unless a label there dominates it (no longer, no more ng-memory, and
    /// no less prize after the penalties it may still pay that `lab` will not: those of the cuts
    /// whose sets it has visited once where `lab` has not); marks the labels it dominates dead.
    #[allow(clippy::too_many_arguments)]
    fn insert(
        &self,
        lab: Label,
        heuristic: bool,
        cuts: &Cuts,
        arena: &mut Vec<Label>,
        at: &mut [Vec<Group>],
        dead: &mut Vec<bool>,
        heap: &mut BinaryHeap<HeapItem>,
    ) {
        // labels at a node are kept in groups of equal ng-memory and cut states (one group when
        // both are ignored), each a Pareto front in (length ↑, prize ↑)
        let (key, cs) = if heuristic { (0, 0) } else { (lab.mem, lab.cs) };
        let groups = &mut at[lab.node as usize];
        let mut own: Option<usize> = None;
        for (gi, g) in groups.iter().enumerate() {
            if g.mem & !key == 0 {
                if g.mem == key && g.cs == cs {
                    own = Some(gi);
                }
                // the front's prizes rise with its lengths: its best label no longer than `lab`
                // is the last of those; the ends of the front decide most groups at once
                if g.first_len > lab.len || g.last_prize < lab.prize {
                    continue;
                }
                let p = g.front.partition_point(|e| e.len <= lab.len);
                if g.front[p - 1].prize - cuts.sum(g.cs & !cs) >= lab.prize {
                    return;
                }
            }
        }
        for g in groups.iter_mut() {
            if key & !g.mem == 0 {
                // the new label dominates the longer, poorer labels of every group it is a subset of
                if g.last_len < lab.len || g.first_prize > lab.prize {
                    continue;
                }
                let bar = lab.prize - cuts.sum(cs & !g.cs);
                let p = g.front.partition_point(|e| e.len < lab.len);
                let mut q = p;
                while q < g.front.len() && g.front[q].prize <= bar {
                    dead[g.front[q].id as usize] = true;
                    q += 1;
                }
                if q > p {
                    g.front.drain(p..q);
                    g.ends();
                }
            }
        }
        let id = arena.len() as u32;
        arena.push(lab);
        dead.push(false);
        let entry = Entry { len: lab.len, prize: lab.prize, id };
        match own {
            Some(gi) => {
                let g = &mut groups[gi];
                let p = g.front.partition_point(|e| e.len <= lab.len);
                g.front.insert(p, entry);
                g.ends();
            }
            None => groups.push(Group::new(key, cs, entry)),
        }
        heap.push(HeapItem(OrdF(lab.len), id));
    }
}

/// A limited-memory subset-row cut (Pecin, Pessoa, Poggi & Uchoa): Σ_r α_r λ_r ≤ 1, where α_r
/// counts the route's visits to `set` and adds 1 at every second, but forgets the count whenever
/// the route visits a waypoint outside `memory` (which holds `set`). α_r ≤ ⌊|r ∩ set| / 2⌋, and in a
/// partition into elementary routes at most one route visits two of the three, so the cut holds
/// for every route set the bound is about; a smaller memory only weakens the cut where the LP's
/// routes do not need it, and keeps more labels comparable in the pricing.
#[derive(Debug, Clone)]
struct Cut {
    set: [usize; 3],
    /// `memory[i]`: waypoint i (0..=n) keeps the count.
    memory: Vec<bool>,
}

/// The active cuts of one pricing call: `member[i]`, the cuts whose set holds waypoint i (bits);
/// `keep[i]`, those whose memory holds it; `pen[c]`, cut c's penalty (minus its dual, > 0).
struct Cuts {
    member: Vec<u64>,
    keep: Vec<u64>,
    pen: Vec<f64>,
}

impl Cuts {
    /// The penalties of the cuts in `bits`.
    fn sum(&self, mut bits: u64) -> f64 {
        let mut s = 0.0;
        while bits != 0 {
            s += self.pen[bits.trailing_zeros() as usize];
            bits &= bits - 1;
        }
        s
    }
}

/// A distance-capacity cut over a set S of waypoints (the rounded capacity cut of the CVRP, with
/// route length for load): the routes that visit S enter it at least
/// k(S, v) = ⌈MST(S ∪ {0}) / (v − d_S)⌉ times in all, where MST is the minimum spanning tree over
/// the shortest paths and d_S the shortest leg between the depot and S. Why: shortcut to S ∪ {0}
/// (the shortest paths obey the triangle inequality), the k routes that visit S are tours through
/// the depot, each at most v; dropping one depot leg of each (each ≥ d_S) leaves k paths from the
/// depot that together span S ∪ {0}, so k·v − k·d_S ≥ MST. A route's coefficient is its crossings
/// of S's boundary halved (its entries, read either way); in the pricing that is a prize of σ/2 on
/// every arc across the boundary.
#[derive(Debug, Clone)]
struct CapCut {
    /// `member[i]`: node i (0..=n) is in S (never the depot).
    member: Vec<bool>,
    mst: f64,
    d_min: f64,
}

impl CapCut {
    /// k(S, v), rounded down by 10⁻⁹ relative first (never above the exact ceiling), at least 1
    /// (every waypoint of S is covered).
    fn rhs(&self, v: f64) -> f64 {
        let room = v - self.d_min;
        if room <= 0.0 {
            return 1.0;
        }
        let q = self.mst / room;
        (q * (1.0 - 1e-9) - 1e-9).ceil().max(1.0)
    }

    /// The route 0 → nodes → 0's crossings of the boundary of S, halved.
    fn coefficient(&self, nodes: &[usize]) -> f64 {
        let mut inside = false;
        let mut cross = 0u32;
        for &i in nodes.iter().chain(std::iter::once(&0)) {
            if self.member[i] != inside {
                cross += 1;
                inside = self.member[i];
            }
        }
        0.5 * f64::from(cross)
    }
}

/// Σ π over a route's visits less the penalty of each cut once per second visit to its set, plus
/// the arc prizes `beta` (row-major over 0..=n; empty: none) of its arcs.
fn route_value(nodes: &[usize], pi_rows: &[f64], cuts: &Cuts, beta: &[f64]) -> f64 {
    let mut cs = 0u64;
    let mut val = 0.0;
    for &i in nodes {
        cs &= cuts.keep[i];
        val += pi_rows[i - 1] - cuts.sum(cs & cuts.member[i]);
        cs ^= cuts.member[i];
    }
    if !beta.is_empty() {
        let size = pi_rows.len() + 1;
        let mut prev = 0;
        for &i in nodes.iter().chain(std::iter::once(&0)) {
            val += beta[prev * size + i];
            prev = i;
        }
    }
    val
}

/// Labels of one ng-memory and cut state at one node: a Pareto front, length ascending and prize
/// ascending.
struct Group {
    mem: u32,
    cs: u64,
    /// The front's ends, kept beside it (the dominance tests read them for every group at the
    /// node, and most stop there): its first label's length and prize and its last label's, or
    /// (∞, ∞, −∞, −∞) when the front is empty, which fails both tests as no front at all does.
    first_len: f64,
    first_prize: f64,
    last_len: f64,
    last_prize: f64,
    front: Vec<Entry>,
}

impl Group {
    fn new(mem: u32, cs: u64, entry: Entry) -> Self {
        let mut g =
            Group { mem, cs, first_len: 0.0, first_prize: 0.0, last_len: 0.0, last_prize: 0.0, front: vec![entry] };
        g.ends();
        g
    }

    /// Sets the front's ends after a change of the front.
    fn ends(&mut self) {
        let inf = f64::INFINITY;
        (self.first_len, self.first_prize) = self.front.first().map_or((inf, inf), |e| (e.len, e.prize));
        (self.last_len, self.last_prize) = self.front.last().map_or((-inf, -inf), |e| (e.len, e.prize));
    }
}

/// A label of a [`Group`]'s front, with its length and prize beside its arena index (the
/// dominance tests read them without a look-up in the arena).
#[derive(Debug, Clone, Copy)]
struct Entry {
    len: f64,
    prize: f64,
    id: u32,
}

/// A row of the master after its n covering rows: subset-row cut c, or capacity cut c.
#[derive(Debug, Clone, Copy)]
enum Extra {
    Sr(usize),
    Cap(usize),
}

/// Solves the restricted master; puts the model back for more columns; returns z, the duals and
/// the columns' values, or `None` when HiGHS does not reach an optimum. The duals are laid out as
/// `layout` = (n, subset-row cuts, capacity cuts) says, whatever the rows' order (`extra`, the
/// rows after the first n): the covering rows' π clipped at 0, each subset-row cut's penalty (minus
/// its dual, clipped at 0), then each capacity cut's dual clipped at 0.
fn solve_master(
    model: Model,
    layout: (usize, usize, usize),
    extra: &[Extra],
    slot: &mut Option<Model>,
) -> Option<(f64, Vec<f64>, Vec<f64>)> {
    let (n, n_sr, n_cap) = layout;
    let solved = {
        let _guard = super::milp::SOLVE_LOCK.lock().unwrap_or_else(|e| e.into_inner());
        model.try_solve().ok()?
    };
    let ok = solved.status() == HighsModelStatus::Optimal;
    let z = solved.objective_value();
    let sol = solved.get_solution();
    let y = sol.dual_rows();
    let mut duals = vec![0.0; n + n_sr + n_cap];
    for r in 0..n {
        duals[r] = y[r].max(0.0);
    }
    for (e, kind) in extra.iter().enumerate() {
        match *kind {
            Extra::Sr(c) => duals[n + c] = (-y[n + e]).max(0.0),
            Extra::Cap(c) => duals[n + n_sr + c] = y[n + e].max(0.0),
        }
    }
    let x = sol.columns().to_vec();
    *slot = Some(Model::from(solved));
    ok.then_some((z, duals, x))
}

/// A route's coefficient in a limited-memory subset-row cut ([`Cut`]).
fn cut_coefficient(cut: &Cut, nodes: &[usize]) -> f64 {
    let (mut odd, mut alpha) = (false, 0usize);
    for &i in nodes {
        if !cut.memory[i] {
            odd = false;
        } else if cut.set.contains(&i) {
            if odd {
                alpha += 1;
            }
            odd = !odd;
        }
    }
    alpha as f64
}

/// One labelling of a pricing call: its labels (index 0 the depot), each node's groups, which
/// labels are dominated, the routes closed with a value > 1, the labels left unextended and
/// whether the clock or the label cap stopped it.
struct Side {
    arena: Vec<Label>,
    at: Vec<Vec<Group>>,
    dead: Vec<bool>,
    found: Vec<(f64, u32)>,
    heap: BinaryHeap<HeapItem>,
    stopped: bool,
    /// Stopped by the label cap (not the clock).
    capped: bool,
}

impl Side {
    /// The waypoints of label `id`'s path from the depot.
    fn path(&self, id: u32) -> Vec<usize> {
        let mut nodes = Vec::new();
        let mut c = id;
        while c != 0 {
            nodes.push(self.arena[c as usize].node as usize);
            c = self.arena[c as usize].parent;
        }
        nodes.reverse();
        nodes
    }
}

/// What one pricing call found.
struct Pricing {
    /// An upper bound on max Σ π over ng-routes ≤ v (the maximum itself when `exact`).
    upper: f64,
    exact: bool,
    /// The exact labelling stopped at the label cap (not the clock).
    capped: bool,
    /// Routes that priced out but are in the pool already (left out of `routes`).
    repeats: usize,
    routes: Vec<Vec<usize>>,
    /// How many of `routes` the bidirectional joins made (read by the tests).
    #[cfg_attr(not(test), allow(dead_code))]
    joined: usize,
}

#[derive(Debug, Clone, Copy)]
struct Label {
    node: u16,
    parent: u32,
    len: f64,
    prize: f64,
    /// ng-memory, as positions in ng[node].
    mem: u32,
    /// The active cuts whose set the route has visited an odd number of times.
    cs: u64,
}

/// A min-heap entry by label length.
#[derive(Debug, PartialEq)]
struct HeapItem(OrdF, u32);
impl Eq for HeapItem {}
impl PartialOrd for HeapItem {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}
impl Ord for HeapItem {
    fn cmp(&self, other: &Self) -> Ordering {
        other.0.0.total_cmp(&self.0.0).then(other.1.cmp(&self.1))
    }
}
#[derive(Debug, PartialEq, Clone, Copy)]
struct OrdF(f64);
impl Eq for OrdF {}
impl PartialOrd for OrdF {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}
impl Ord for OrdF {
    fn cmp(&self, other: &Self) -> Ordering {
        self.0.total_cmp(&other.0)
    }
}

/// Within this of the incumbent (relative) the bound is near it: the proof is tried first (at the
/// start, or once the plain LP's bisection gets there); farther, bisection starts at the
/// midpoint, where z(v) > m is quicker to show.
const NEAR_REL: f64 = 0.01;

/// A first test (near the incumbent) that ends undecided with Farley's bound under this share of m
/// ends the search: seen on the normal-view scenario instances, where no later test decided either.
const GIVE_UP_SHARE: f64 = 0.9;

/// Whether a bound on the routes needed shows more than m: beyond the LP's rounding. The one test
/// for Farley's bound, the dual bisection and whether cuts are worth separating (an exact `z <= m`
/// there once skipped the cuts at z = 2.0000000000000004 with m = 2, and point_loma_cliffs lost its
/// proof).
fn above(z: f64, m: f64) -> bool {
    z > m * (1.0 + 1e-7) + 1e-7
}

/// The cost of an artificial column, per waypoint of the instance (more than any real cover).
const ARTIFICIAL_COST: f64 = 2.0;

/// Successors per waypoint in the heuristic pricing (its nearest waypoints).
const HEURISTIC_SUCCESSORS: usize = 24;

/// The heuristic pricing's joins try this many of the best labels within reach at a node (its
/// dominance ignores memories, so the best may share a waypoint with the first half).
const HEURISTIC_JOIN_TRIES: usize = 4;

/// The least value of a column that prices out (reduced cost 1 − value < 0).
const WORTH: f64 = 1.0 + 1e-9;

/// Below this value a join can neither raise `best` (the maximum so far) nor make a column among
/// the best `keep` (the values of those found so far in `top`): their least value once there are
/// `keep`, [`WORTH`] before, and never above `best`, so the maximum stays exact.
fn join_cutoff(top: &BinaryHeap<std::cmp::Reverse<OrdF>>, keep: usize, best: f64) -> f64 {
    match top.peek() {
        Some(std::cmp::Reverse(OrdF(k))) if top.len() >= keep => k.min(best),
        _ => best.min(WORTH),
    }
}

/// The joins keep track of this many times `columns_per_pricing` of their best routes (several
/// end at one waypoint, or are one route from two splits, and only a few of each are taken).
const JOIN_KEEP: usize = 4;

/// Columns per pricing call that end at one waypoint.
const PER_END: usize = 4;

/// Weight of the previous pricing duals in the smoothed ones (Neame's dual smoothing).
const SMOOTHING: f64 = 0.5;

/// The most subset-row cuts (the pricing's cut state is a 64-bit set).
pub const MAX_CUTS: usize = 64;
/// A subset-row cut is added when the master's solution exceeds its right-hand side by this much.
const CUT_VIOLATION: f64 = 0.05;
/// A round of cuts that raises the LP by less than this share of its distance to m ends the cutting
/// (san_diego vertical: 8 cuts, none active, 2.98265 before and after, while 16 made the exact
/// pricing 8 × slower; rugged45: 8–48 cuts raised it 4–19 % of the distance a round).
const CUT_MIN_GAIN: f64 = 0.02;
/// The most capacity cuts ([`CapCut`]) in the master.
pub const MAX_CAP_CUTS: usize = 256;
/// The largest ng-neighbourhood (an ng-memory is a `u32` over its positions).
pub const NG_MAX: usize = 32;
/// Capacity cuts added per separation round.
const CAPS_PER_ROUND: usize = 8;
/// A capacity cut is added when the master's solution is short of its right-hand side by this much.
const CAP_VIOLATION: f64 = 0.02;
/// Cuts added per separation round, and the most of them that hold one waypoint.
const CUTS_PER_ROUND: usize = 8;
const CUTS_PER_WAYPOINT: usize = 2;

/// Operations allowed for one completion-bound table (n² · buckets).
const COMPLETION_OPS: usize = 30_000_000;
/// The most buckets of a completion-bound table.
const COMPLETION_BUCKETS: usize = 4000;

/// An upper bound on the prize a route can still collect: h[j][b] = the most Σ π over walks (not
/// necessarily elementary) from j back to the depot whose arc lengths, each rounded down to a
/// multiple of δ, sum to at most b·δ, and that never step i → k → i where i is in k's
/// ng-neighbourhood (an ng-route cannot: i is in its memory at k). Any real completion of length ≤ r
/// has rounded length ≤ ⌊r/δ⌋, so h[j][⌊r/δ⌋] bounds it. δ is at most the shortest arc, so every arc
/// costs ≥ 1 bucket. The 2-cycles are kept out by the best value and the best with another next
/// node (Christofides, Mingozzi & Toth's q-routes): bouncing between two waypoints of high π made the
/// plain walk bound loose.
struct Completion {
    valid: bool,
    delta: f64,
    buckets: usize,
    h: Vec<f64>,
}

impl Completion {
    fn new(inst: &Instance, pi: &[f64], beta: &[f64], v: f64, ops: usize, ng_pos: &[i8]) -> Self {
        let n = inst.n();
        let size = n + 1;
        let mut min_arc = f64::INFINITY;
        for i in 0..size {
            for j in 0..size {
                if i != j {
                    min_arc = min_arc.min(inst.d(i, j));
                }
            }
        }
        let buckets = (ops / (size * size).max(1)).clamp(16, COMPLETION_BUCKETS);
        let delta = (v / buckets as f64).min(min_arc);
        if delta <= 0.0 || !delta.is_finite() || v / delta > (4 * COMPLETION_BUCKETS) as f64 {
            return Completion { valid: false, delta: 1.0, buckets: 0, h: Vec::new() };
        }
        let nb = (v / delta).floor() as usize + 1;
        let cost = |i: usize, j: usize| ((inst.d(i, j) / delta).floor() as usize).max(1);
        let mut c = vec![0usize; size * size];
        for i in 0..size {
            for j in 0..size {
                c[i * size + j] = cost(i, j);
            }
        }
        let neg = f64::NEG_INFINITY;
        let bonus = |a: usize, b: usize| if beta.is_empty() { 0.0 } else { beta[a * size + b] };
        // best value, the best value with another next node, and the best's next node (0: the
        // depot), side by side: the recursion reads all three of one cell at a time
        #[derive(Clone, Copy)]
        struct Cell {
            h: f64,
            h2: f64,
            next: u32,
        }
        let mut cell = vec![Cell { h: neg, h2: neg, next: u32::MAX }; size * nb];
        for b in 0..nb {
            for j in 1..=n {
                let (mut best, mut best_next, mut second) =
                    if c[j * size] <= b { (bonus(j, 0), 0u32, neg) } else { (neg, u32::MAX, neg) };
                for k in 1..=n {
                    let ck = c[j * size + k];
                    if k == j || ck > b {
                        continue;
                    }
                    let at = cell[k * nb + b - ck];
                    // from k, not straight back to j when j is in k's ng-neighbourhood
                    let cont = if at.next == j as u32 && ng_pos[k * size + j] >= 0 { at.h2 } else { at.h };
                    let val = pi[k] + bonus(j, k) + cont;
                    if val > best {
                        second = best;
                        best = val;
                        best_next = k as u32;
                    } else if val > second {
                        second = val;
                    }
                }
                cell[j * nb + b] = Cell { h: best, h2: second, next: best_next };
            }
        }
        Completion { valid: true, delta, buckets: nb, h: cell.iter().map(|x| x.h).collect() }
    }

    /// The bound at node j with `left` metres of route left (+∞ without a table).
    fn bound(&self, j: usize, left: f64) -> f64 {
        if !self.valid {
            return f64::INFINITY;
        }
        if left < 0.0 {
            return f64::NEG_INFINITY;
        }
        let b = ((left / self.delta).floor() as usize).min(self.buckets - 1);
        self.h[j * self.buckets + b]
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// The tests' random stream: Knuth's 64-bit linear congruential generator from `seed`, each
    /// call the next state.
    pub(crate) fn lcg(seed: u64) -> impl FnMut() -> u64 {
        let mut rng = seed;
        move || {
            rng = rng.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            rng
        }
    }

    /// Uniform draws in [0, 1) from [`lcg`]`(seed)` (its top 53 bits).
    pub(crate) fn uniform(seed: u64) -> impl FnMut() -> f64 {
        let mut step = lcg(seed);
        move || (step() >> 11) as f64 / (1u64 << 53) as f64
    }

    /// `n` waypoints drawn uniformly from `next` in a `side` × `side` × `height` box, the depot at
    /// its corner, `uavs` UAVs and no route bound.
    fn scattered(next: &mut impl FnMut() -> f64, n: usize, side: f64, height: f64, uavs: usize) -> Instance {
        let pts: Vec<[f64; 3]> = (0..n).map(|_| [side * next(), side * next(), height * next()]).collect();
        let fleet = crate::routing::Fleet { uavs, route_bound_m: 1e9, speed_mps: 10.0 };
        Instance::new("scattered", [0.0, 0.0, 0.0], pts, (1..=n).collect(), fleet).unwrap()
    }

    /// The most Σ π over elementary routes ≤ v, by enumerating every sequence (n ≤ 8).
    fn brute_price(inst: &Instance, pi: &[f64], v: f64, fb: &Forbidden) -> f64 {
        fn go(inst: &Instance, pi: &[f64], v: f64, fb: &Forbidden, path: &mut Vec<usize>, len: f64, best: &mut f64) {
            let last = *path.last().unwrap_or(&0);
            if !path.is_empty() && !fb.has(last, 0) && len + inst.d(last, 0) <= v {
                *best = best.max(path.iter().map(|&i| pi[i]).sum());
            }
            for k in 1..=inst.n() {
                let l = len + inst.d(last, k);
                if !path.contains(&k) && !fb.has(last, k) && l <= v {
                    path.push(k);
                    go(inst, pi, v, fb, path, l, best);
                    path.pop();
                }
            }
        }
        let mut best = 0.0;
        go(inst, pi, v, fb, &mut Vec::new(), 0.0, &mut best);
        best
    }

    /// Exact pricing (labelling pruned by the completion bound) finds the brute-force maximum, with
    /// and without forbidden arcs: a completion bound that is too low would prune the best route
    /// and make Farley's bound wrong.
    #[test]
    fn exact_pricing_matches_enumeration() {
        let mut next = uniform(12345);
        for case in 0..30 {
            let n = 5 + case % 4;
            let inst = scattered(&mut next, n, 800.0, 50.0, 2);
            let o = ColgenOpts { ng_size: 3, ..Default::default() };
            let cg = Colgen::new(&inst, &o);
            let ng_full = Colgen::new(&inst, &ColgenOpts::default());
            let pi: Vec<f64> = (0..n).map(|_| 0.1 + next()).collect();
            let mut pis = vec![0.0];
            pis.extend(&pi);
            let fb = if case % 2 == 1 { random_arcs(&mut next, n) } else { Forbidden::none(n + 1) };
            let far = Instant::now() + std::time::Duration::from_secs(60);
            for frac in [0.4, 0.7, 1.0, 1.6] {
                let v = frac * 2.0 * (1..=n).map(|i| inst.d(0, i)).fold(0.0, f64::max);
                let brute = brute_price(&inst, &pis, v, &fb);
                // elementary routes are ng-routes for any neighbourhood: ng-pricing ≥ brute, and with
                // neighbourhoods of every waypoint (ng = 12 ≥ n) equal to it
                let full = ng_full.price(&pi, v, far, false, &fb);
                assert!(
                    full.exact && (full.upper - brute).abs() <= 1e-9,
                    "case {case} v {v}: {} vs {brute}",
                    full.upper
                );
                let small = cg.price(&pi, v, far, false, &fb);
                assert!(small.exact && small.upper >= brute - 1e-9, "case {case} v {v}: {} < {brute}", small.upper);
                for r in &full.routes {
                    assert!(fb.allows(r), "case {case}: a priced route uses a forbidden arc");
                    assert!(crate::routing::result::route_length(&inst, r) <= v * (1.0 + 1e-12));
                }
            }
        }
    }

    /// With subset-row cuts, the exact labelling (neighbourhoods of every waypoint, so ng-routes
    /// are the elementary routes) finds the enumerated maximum of Σ π − Σ_c p_c ⌊|r ∩ S_c| / 2⌋: a
    /// dominance that ignored the cut states would drop the best route (the pricing maximum would
    /// be too low, and Farley's bound wrong), one that never merged them would still be right.
    #[test]
    fn pricing_with_cuts_matches_enumeration() {
        let mut next = uniform(777);
        let mut cut_bites = 0;
        for case in 0..40 {
            let n = 5 + case % 4;
            let inst = scattered(&mut next, n, 800.0, 50.0, 2);
            let mut cg = Colgen::new(&inst, &ColgenOpts::default());
            let k = 1 + case % 6;
            let mut pens = Vec::new();
            for _ in 0..k {
                let mut cut = [0usize; 3];
                loop {
                    for c in cut.iter_mut() {
                        *c = 1 + (next() * n as f64) as usize % n;
                    }
                    cut.sort_unstable();
                    if cut[0] < cut[1] && cut[1] < cut[2] {
                        break;
                    }
                }
                // full memory, or the set and a random part of the rest (a limited memory)
                let full = next() < 0.3;
                let memory: Vec<bool> = (0..=n).map(|i| cut.contains(&i) || full || next() < 0.4).collect();
                cg.cuts.push(Cut { set: cut, memory });
                // some cuts inactive (penalty 0), the others large enough to matter
                pens.push(if next() < 0.2 { 0.0 } else { 1.5 * next() });
            }
            let pi: Vec<f64> = (0..n).map(|_| 0.2 + next()).collect();
            let mut duals = pi.clone();
            duals.extend(&pens);
            let value = |r: &[usize]| penalised(&pi, &cg.cuts, &pens, r);
            let far = Instant::now() + std::time::Duration::from_secs(60);
            for frac in [0.5, 1.0, 1.6] {
                let v = frac * 2.0 * (1..=n).map(|i| inst.d(0, i)).fold(0.0, f64::max);
                // every elementary route ≤ v, by enumeration
                let none = Forbidden::none(n + 1);
                let best = best_elementary(&inst, v, &none, &value);
                let best_plain = best_elementary(&inst, v, &none, |r: &[usize]| r.iter().map(|&i| pi[i - 1]).sum());
                if best < best_plain - 1e-9 {
                    cut_bites += 1;
                }
                let got = cg.price(&duals, v, far, false, &Forbidden::none(n + 1));
                assert!(got.exact && (got.upper - best).abs() <= 1e-9, "case {case} v {v}: {} vs {best}", got.upper);
                for r in &got.routes {
                    assert!((cg.route_value(r, &duals) - value(r)).abs() <= 1e-9, "case {case}: route value");
                }
            }
        }
        // the cuts changed the maximum often enough for the test to mean something
        assert!(cut_bites >= 20, "{cut_bites}");
    }

    /// Σ π over the route's visits less each subset-row cut's penalty times its coefficient.
    fn penalised(pi: &[f64], cuts: &[Cut], pens: &[f64], r: &[usize]) -> f64 {
        let visits: f64 = r.iter().map(|&i| pi[i - 1]).sum();
        visits - cuts.iter().zip(pens).map(|(cut, &p)| p * cut_coefficient(cut, r)).sum::<f64>()
    }

    /// n random arcs (from any node, into a waypoint) forbidden.
    fn random_arcs(next: &mut impl FnMut() -> f64, n: usize) -> Forbidden {
        let mut fb = Forbidden::none(n + 1);
        for _ in 0..n {
            fb.set((next() * (n + 1) as f64) as usize % (n + 1), 1 + (next() * n as f64) as usize % n);
        }
        fb
    }

    /// The most `value` over the elementary routes ≤ v that use no arc of `fb` (0 for none), by
    /// enumeration.
    fn best_elementary(inst: &Instance, v: f64, fb: &Forbidden, value: impl Fn(&[usize]) -> f64) -> f64 {
        let mut best = 0.0f64;
        let mut stack: Vec<(Vec<usize>, f64)> = vec![(Vec::new(), 0.0)];
        while let Some((path, len)) = stack.pop() {
            let last = *path.last().unwrap_or(&0);
            if !path.is_empty() && !fb.has(last, 0) && len + inst.d(last, 0) <= v {
                best = best.max(value(&path));
            }
            for k in 1..=inst.n() {
                let l = len + inst.d(last, k);
                if !path.contains(&k) && !fb.has(last, k) && l <= v {
                    let mut p = path.clone();
                    p.push(k);
                    stack.push((p, l));
                }
            }
        }
        best
    }

    /// The bidirectional pricing (labels to v/2, routes joined from two) against enumeration and
    /// against the one-way labelling, with limited-memory cuts, and in every other case with
    /// forbidden arcs (a second labelling on the reversed arcs): never below the elementary maximum
    /// (Farley's bound stays valid), never above the one-way ng-route maximum (its joins are
    /// ng-routes), equal to the enumeration when the neighbourhoods hold every waypoint; every route
    /// it returns is within v, uses no forbidden arc and prices out at its recomputed value.
    /// Dropping the cut penalty of a join, the length of its arc, or the reversal of the second
    /// labelling's arcs fails it.
    #[test]
    fn bidirectional_pricing_matches_enumeration_and_the_one_way_labelling() {
        let mut next = uniform(4242);
        let mut joined = [0, 0];
        for case in 0..40 {
            let n = 6 + case % 3;
            let inst = scattered(&mut next, n, 800.0, 50.0, 2);
            let mut cuts = Vec::new();
            let mut pens = Vec::new();
            for _ in 0..case % 5 {
                let mut set = [0usize; 3];
                loop {
                    for c in set.iter_mut() {
                        *c = 1 + (next() * n as f64) as usize % n;
                    }
                    set.sort_unstable();
                    if set[0] < set[1] && set[1] < set[2] {
                        break;
                    }
                }
                let full = next() < 0.3;
                let memory: Vec<bool> = (0..=n).map(|i| set.contains(&i) || full || next() < 0.4).collect();
                cuts.push(Cut { set, memory });
                pens.push(1.5 * next());
            }
            let pi: Vec<f64> = (0..n).map(|_| 0.2 + next()).collect();
            let mut duals = pi.clone();
            duals.extend(&pens);
            let value = |r: &[usize]| penalised(&pi, &cuts, &pens, r);
            let far = Instant::now() + std::time::Duration::from_secs(60);
            let fb = if case % 2 == 1 { random_arcs(&mut next, n) } else { Forbidden::none(n + 1) };
            for ng_size in [3, 12] {
                let make = |bidirectional| {
                    let mut cg = Colgen::new(&inst, &ColgenOpts { ng_size, bidirectional, ..Default::default() });
                    cg.cuts = cuts.clone();
                    cg
                };
                let (bi, one) = (make(true), make(false));
                assert!(bi.symmetric);
                for frac in [0.5, 1.0, 1.6] {
                    let v = frac * 2.0 * (1..=n).map(|i| inst.d(0, i)).fold(0.0, f64::max);
                    let best = best_elementary(&inst, v, &fb, value);
                    let b = bi.price(&duals, v, far, false, &fb);
                    let o = one.price(&duals, v, far, false, &fb);
                    let what = format!("case {case} ng {ng_size} v {v:.1}: {} / {} / {best}", b.upper, o.upper);
                    assert!(b.exact && o.exact, "{what}");
                    assert!(b.upper >= best - 1e-9 && b.upper <= o.upper + 1e-9, "{what}");
                    if ng_size >= n {
                        assert!((b.upper - best).abs() <= 1e-9, "{what}");
                    }
                    for r in &b.routes {
                        assert!(crate::routing::result::route_length(&inst, r) <= v, "{what}: {r:?} too long");
                        assert!(fb.allows(r), "{what}: {r:?} uses a forbidden arc");
                        assert!(value(r) > 1.0 + 1e-9 - 1e-12, "{what}: {r:?} does not price out");
                    }
                    joined[usize::from(fb.any)] += b.joined;
                }
            }
        }
        // the joins made routes often enough, with and without forbidden arcs, for the test to mean
        // something
        assert!(joined[0] >= 100 && joined[1] >= 100, "{joined:?}");
    }

    /// Whether the walk 0 → nodes → 0 is an ng-route by the definition, not the labelling's
    /// memory: no waypoint i is visited twice with i in the neighbourhood of every waypoint
    /// visited between.
    fn ng_route_by_definition(cg: &Colgen<'_>, nodes: &[usize]) -> bool {
        let size = cg.inst.n() + 1;
        (0..nodes.len()).all(|q| {
            let i = nodes[q];
            match nodes[..q].iter().rposition(|&k| k == i) {
                Some(p) => nodes[p + 1..q].iter().any(|&j| cg.ng_pos[j * size + i] < 0),
                None => true,
            }
        })
    }

    /// The most Σ π (a waypoint's π at each visit) over the ng-routes ≤ v of `cg`'s neighbourhoods,
    /// by enumerating every walk within v; each walk is also checked against
    /// [`Colgen::ng_allows`].
    fn brute_ng_price(cg: &Colgen<'_>, pi: &[f64], v: f64) -> f64 {
        let inst = cg.inst;
        let mut best = 0.0f64;
        let mut stack: Vec<(Vec<usize>, f64)> = vec![(Vec::new(), 0.0)];
        while let Some((path, len)) = stack.pop() {
            let last = *path.last().unwrap_or(&0);
            if !path.is_empty() && len + inst.d(last, 0) <= v {
                best = best.max(path.iter().map(|&i| pi[i]).sum());
            }
            for k in 1..=inst.n() {
                let l = len + inst.d(last, k);
                if k == last || l > v {
                    continue;
                }
                let mut p = path.clone();
                p.push(k);
                let by_definition = ng_route_by_definition(cg, &p);
                assert_eq!(cg.ng_allows(&p), by_definition, "{p:?}");
                if by_definition {
                    stack.push((p, l));
                }
            }
        }
        best
    }

    /// Dynamic ng-neighbourhoods: after [`Colgen::grow_ng`] over random walks with cycles, each
    /// walk's cycles are forbidden where the neighbourhoods had room (and the walk is then no
    /// ng-route, so out of the masters), `ng_allows` agrees with the definition on every walk
    /// within v, and the exact pricing, one-way and bidirectional, finds the enumerated maximum
    /// over the ng-routes of the grown neighbourhoods (one-way: equal; bidirectional: never below,
    /// since Farley's bound needs an upper bound, and never above, since its joins are ng-routes).
    /// A growth that skips a cycle's first waypoint fails it. (A pricing bounded from below by pool
    /// walks the growth forbade fails `tests/routing.rs::colgen_bound_never_exceeds_the_optimum`:
    /// the bound with grown neighbourhoods is then within 0.01 % of L* on 36 of 48.)
    #[test]
    fn grown_neighbourhoods_keep_the_pricing_exact() {
        let mut next = uniform(777);
        let mut grew = 0;
        for case in 0..24 {
            let n = 5 + case % 3;
            let inst = scattered(&mut next, n, 800.0, 50.0, 2);
            let o =
                |bidirectional| ColgenOpts { ng_size: 2, ng_grow: 2 + case % 4, bidirectional, ..Default::default() };
            let (mut bi, mut one) = (Colgen::new(&inst, &o(true)), Colgen::new(&inst, &o(false)));
            // walks with a waypoint revisited after one to three others
            let mut walks = Vec::new();
            for _ in 0..3 {
                let len = 3 + (next() * 3.0) as usize;
                let mut w: Vec<usize> = Vec::new();
                while w.len() < len {
                    let k = 1 + (next() * n as f64) as usize % n;
                    if w.last() != Some(&k) {
                        w.push(k);
                    }
                }
                let back = w[(next() * (len - 2) as f64) as usize];
                if w.last() != Some(&back) {
                    w.push(back);
                }
                walks.push(w);
            }
            for cg in [&mut bi, &mut one] {
                let x: Vec<(usize, f64)> = walks
                    .iter()
                    .filter_map(|w| {
                        cg.add_column(w.clone());
                        cg.columns.iter().position(|c| &c.nodes == w).map(|k| (k, 0.5))
                    })
                    .collect();
                let before = cg.ng_added;
                cg.grow_ng(&x);
                grew += usize::from(cg.ng_added > before);
                let size = n + 1;
                for &(k, _) in &x {
                    let c = &cg.columns[k];
                    assert_eq!(c.ng_ok, ng_route_by_definition(cg, &c.nodes), "case {case}: {:?}", c.nodes);
                    // a walk still allowed has a cycle the growth had no room for
                    let full = |j: usize| cg.ng[j].len() >= cg.o.ng_grow;
                    let stuck = (0..c.nodes.len()).any(|q| {
                        let i = c.nodes[q];
                        c.nodes[..q].iter().rposition(|&k| k == i).is_some_and(|p| {
                            let missing: Vec<usize> =
                                c.nodes[p + 1..q].iter().copied().filter(|&j| cg.ng_pos[j * size + i] < 0).collect();
                            !missing.is_empty() && missing.iter().any(|&j| full(j))
                        })
                    });
                    assert!(!c.ng_ok || stuck, "case {case}: {:?} is still an ng-route", c.nodes);
                    assert!(
                        cg.ng.iter().all(|l| l.len() <= cg.o.ng_grow.max(2)),
                        "case {case}: a neighbourhood overgrew"
                    );
                }
            }
            assert_eq!(bi.ng, one.ng);
            let pi: Vec<f64> = (0..n).map(|_| 0.2 + next()).collect();
            let mut pis = vec![0.0];
            pis.extend(&pi);
            let far = Instant::now() + std::time::Duration::from_secs(60);
            for frac in [0.6, 1.0] {
                let v = frac * 2.0 * (1..=n).map(|i| inst.d(0, i)).fold(0.0, f64::max);
                let best = brute_ng_price(&one, &pis, v);
                let (b, u) = (
                    bi.price(&pi, v, far, false, &Forbidden::none(n + 1)),
                    one.price(&pi, v, far, false, &Forbidden::none(n + 1)),
                );
                let what = format!("case {case} v {v:.1}: {} / {} / {best}", b.upper, u.upper);
                assert!(b.exact && u.exact, "{what}");
                assert!((u.upper - best).abs() <= 1e-9, "{what}");
                assert!(b.upper >= best - 1e-9 && b.upper <= u.upper + 1e-9, "{what}");
                for r in b.routes.iter().chain(&u.routes) {
                    assert!(ng_route_by_definition(&one, r), "{what}: {r:?} is no ng-route");
                }
            }
        }
        assert!(grew >= 20, "the neighbourhoods grew in only {grew} of 48 cases");
    }

    /// The capacity cut over S from scratch (Prim over the shortest paths), as the separation
    /// should have it.
    fn cap_cut(cg: &Colgen<'_>, member: Vec<bool>) -> CapCut {
        let size = member.len();
        let d = |a: usize, b: usize| cg.sp[a * size + b].min(cg.sp[b * size + a]);
        let nodes: Vec<usize> = std::iter::once(0).chain((1..size).filter(|&i| member[i])).collect();
        let mut dist: Vec<f64> = nodes.iter().map(|&k| d(0, k)).collect();
        let mut done = vec![false; nodes.len()];
        done[0] = true;
        let mut mst = 0.0;
        for _ in 1..nodes.len() {
            let p = (0..nodes.len()).filter(|&p| !done[p]).min_by(|&a, &b| dist[a].total_cmp(&dist[b])).unwrap();
            done[p] = true;
            mst += dist[p];
            for q in 0..nodes.len() {
                dist[q] = dist[q].min(d(nodes[p], nodes[q]));
            }
        }
        let d_min = nodes[1..].iter().map(|&k| d(0, k)).fold(f64::INFINITY, f64::min);
        CapCut { member, mst, d_min }
    }

    /// k(S, v) of a capacity cut is never above the fewest routes ≤ v that cover S (exact, by a
    /// Held–Karp table of every subset's shortest tour through the depot and a partition DP), on
    /// 30 random instances, every subset S and four route bounds; and it is 2 or more on enough of
    /// them for the test to mean something.
    #[test]
    fn capacity_cut_rhs_never_exceeds_the_routes_needed() {
        let mut next = uniform(2718);
        let (mut checked, mut strong) = (0, 0);
        for case in 0..30 {
            let n = 5 + case % 4;
            let inst = scattered(&mut next, n, 900.0, 60.0, 3);
            let cg = Colgen::new(&inst, &ColgenOpts::default());
            let full = 1usize << n;
            // tour[mask]: the shortest tour 0 → the waypoints of mask → 0 (bit b: waypoint b + 1)
            let mut path = vec![f64::INFINITY; full * n];
            for b in 0..n {
                path[(1 << b) * n + b] = inst.d(0, b + 1);
            }
            for mask in 1..full {
                for b in 0..n {
                    let here = path[mask * n + b];
                    if mask & (1 << b) == 0 || !here.is_finite() {
                        continue;
                    }
                    for c in 0..n {
                        if mask & (1 << c) == 0 {
                            let at = (mask | 1 << c) * n + c;
                            path[at] = path[at].min(here + inst.d(b + 1, c + 1));
                        }
                    }
                }
            }
            let tour: Vec<f64> = (0..full)
                .map(|mask| {
                    (0..n)
                        .filter(|&b| mask & (1 << b) != 0)
                        .map(|b| path[mask * n + b] + inst.d(b + 1, 0))
                        .fold(f64::INFINITY, f64::min)
                })
                .collect();
            let reach = (1..=n).map(|i| inst.d(0, i) + inst.d(i, 0)).fold(0.0, f64::max);
            for frac in [1.0, 1.3, 1.8, 2.6] {
                let v = frac * reach;
                // fewest[mask]: the fewest routes ≤ v covering mask (a partition of it)
                let mut fewest = vec![usize::MAX; full];
                fewest[0] = 0;
                for mask in 1..full {
                    let low = mask & mask.wrapping_neg();
                    let mut sub = mask;
                    while sub > 0 {
                        if sub & low != 0 && tour[sub] <= v && fewest[mask ^ sub] != usize::MAX {
                            fewest[mask] = fewest[mask].min(1 + fewest[mask ^ sub]);
                        }
                        sub = (sub - 1) & mask;
                    }
                }
                for mask in 1..full {
                    let member: Vec<bool> = (0..=n).map(|i| i > 0 && mask & (1 << (i - 1)) != 0).collect();
                    let k = cap_cut(&cg, member).rhs(v);
                    assert!(
                        k <= fewest[mask] as f64,
                        "case {case} v {v:.1} S {mask:b}: k = {k}, {} routes do",
                        fewest[mask]
                    );
                    checked += 1;
                    strong += usize::from(k >= 2.0);
                }
            }
        }
        assert!(checked > 5000 && strong * 20 >= checked, "{strong} of {checked} with k ≥ 2");
    }

    /// The separation on converged LPs of random instances (solved without capacity cuts): every
    /// cut it returns is violated by the LP's solution by more than [`CAP_VIOLATION`], its
    /// spanning tree is the one from scratch, none is already held, and adding it does not make
    /// the LP exceed m where a brute-force route set fits; an integral cover violates none.
    #[test]
    fn capacity_cut_separation_is_sound() {
        let mut next = uniform(31415);
        let (mut found, mut raised) = (0, 0);
        for case in 0..24 {
            let n = 9 + case % 5;
            let inst = scattered(&mut next, n, 1000.0, 40.0, 2 + case % 3);
            let far = Instant::now() + std::time::Duration::from_secs(60);
            let reach = (1..=n).map(|i| inst.d(0, i) + inst.d(i, 0)).fold(0.0, f64::max);
            for frac in [1.05, 1.2, 1.4, 1.7, 2.1, 2.6] {
                let v = frac * reach;
                let fb = Forbidden::none(n + 1);
                let mut cg = Colgen::new(&inst, &ColgenOpts { sr_cuts: 0, cap_cuts: 0, ..Default::default() });
                let lp = cg.node_lp(v, &fb, far);
                let Verdict::Fits { lp: z0 } = lp.verdict else { continue };
                cg.o.cap_cuts = MAX_CAP_CUTS;
                let cuts = cg.separate_caps(&lp.x, v);
                for cut in &cuts {
                    let lhs: f64 = lp.x.iter().map(|&(k, val)| val * cut.coefficient(&cg.columns[k].nodes)).sum();
                    assert!(cut.rhs(v) - lhs > CAP_VIOLATION, "case {case}: not violated ({lhs} vs {})", cut.rhs(v));
                    let scratch = cap_cut(&cg, cut.member.clone());
                    assert!(
                        (scratch.mst - cut.mst).abs() <= 1e-9 * cut.mst,
                        "case {case}: tree {} vs {}",
                        scratch.mst,
                        cut.mst
                    );
                    assert_eq!(scratch.d_min, cut.d_min, "case {case}");
                }
                found += cuts.len();
                cg.caps.extend(cuts);
                let again = cg.separate_caps(&lp.x, v);
                assert!(again.iter().all(|c| cg.caps.iter().all(|h| h.member != c.member)), "case {case}: a repeat");
                // the LP with the cuts (and those it separates) stays a relaxation: never above m
                // where the heuristic's routes fit within v
                let with = cg.node_lp(v, &fb, far);
                let params = crate::routing::heuristic::HeuristicParams {
                    objective: crate::routing::Objective::MinMax,
                    allow_empty_routes: true,
                    iterations: 2000,
                    time_limit_s: 10.0,
                    work_limit: None,
                    seed: 0,
                    stop_when_feasible: false,
                };
                let fits = crate::routing::heuristic::run(&inst, &params)
                    .is_some_and(|h| h.lengths.iter().all(|&l| l <= v) && h.routes.len() <= inst.fleet.uavs);
                match with.verdict {
                    Verdict::Fits { lp: z } => raised += usize::from(z > z0 + 1e-6),
                    Verdict::Exceeds { .. } => {
                        assert!(!fits, "case {case} v {v:.1}: the cuts exceed m where routes fit");
                        raised += 1;
                    }
                    _ => {}
                }
            }
            // an integral cover (each waypoint alone, at the longest round trip) violates none
            let cg = Colgen::new(&inst, &ColgenOpts::default());
            let singles: Vec<(usize, f64)> = (0..n).map(|k| (k, 1.0)).collect();
            assert!(cg.separate_caps(&singles, reach).is_empty(), "case {case}: an integral cover violated");
        }
        eprintln!("{found} cuts found, {raised} LPs raised");
        assert!(found >= 6 && raised >= 3, "{found} cuts found, {raised} LPs raised: the test shows nothing");
    }

    /// The pricing with capacity cuts (arc prizes σ/2 across each set's boundary) and subset-row
    /// cuts: the bidirectional and the one-way labellings both find the elementary maximum (the
    /// neighbourhoods hold every waypoint) of Σ π − penalties + Σ σ·coefficient, with and without
    /// forbidden arcs; the routes they return price out at that value; and the capacity cuts change
    /// the maximum often enough for the test to mean something.
    #[test]
    fn pricing_with_capacity_cuts_matches_enumeration() {
        let mut next = uniform(1618);
        let mut bites = 0;
        for case in 0..40 {
            let n = 5 + case % 4;
            let inst = scattered(&mut next, n, 800.0, 50.0, 2);
            let mut caps = Vec::new();
            let mut sigma = Vec::new();
            let probe = Colgen::new(&inst, &ColgenOpts::default());
            for _ in 0..1 + case % 4 {
                let member: Vec<bool> = (0..=n).map(|i| i > 0 && next() < 0.5).collect();
                if member.iter().any(|&b| b) {
                    caps.push(cap_cut(&probe, member));
                    sigma.push(if next() < 0.2 { 0.0 } else { 0.8 * next() });
                }
            }
            let mut cuts = Vec::new();
            let mut pens = Vec::new();
            if case % 3 == 0 && n >= 3 {
                cuts.push(Cut { set: [1, 2, 3], memory: vec![true; n + 1] });
                pens.push(0.7 * next());
            }
            let pi: Vec<f64> = (0..n).map(|_| 0.2 + next()).collect();
            let mut duals = pi.clone();
            duals.extend(&pens);
            duals.extend(&sigma);
            let plain = |r: &[usize]| penalised(&pi, &cuts, &pens, r);
            let value =
                |r: &[usize]| plain(r) + caps.iter().zip(&sigma).map(|(c, &y)| y * c.coefficient(r)).sum::<f64>();
            let far = Instant::now() + std::time::Duration::from_secs(60);
            let fb = if case % 2 == 1 { random_arcs(&mut next, n) } else { Forbidden::none(n + 1) };
            for bidirectional in [true, false] {
                let mut cg = Colgen::new(&inst, &ColgenOpts { bidirectional, ..Default::default() });
                cg.cuts = cuts.clone();
                cg.caps = caps.clone();
                for frac in [0.5, 1.0, 1.6] {
                    let v = frac * 2.0 * (1..=n).map(|i| inst.d(0, i)).fold(0.0, f64::max);
                    let best = best_elementary(&inst, v, &fb, value);
                    if (best - best_elementary(&inst, v, &fb, plain)).abs() > 1e-9 {
                        bites += 1;
                    }
                    let got = cg.price(&duals, v, far, false, &fb);
                    let what = format!("case {case} bidirectional {bidirectional} v {v:.1}: {} vs {best}", got.upper);
                    assert!(got.exact && (got.upper - best).abs() <= 1e-9, "{what}");
                    for r in &got.routes {
                        assert!((cg.route_value(r, &duals) - value(r)).abs() <= 1e-9, "{what}: route value of {r:?}");
                        assert!(value(r) > 1.0 + 1e-9 - 1e-12 && fb.allows(r), "{what}: {r:?}");
                        assert!(crate::routing::result::route_length(&inst, r) <= v, "{what}: {r:?} too long");
                    }
                }
            }
        }
        assert!(bites >= 40, "the capacity cuts changed the maximum only {bites} times");
    }

    /// Three routes over pairs of three waypoints at ½ each cover every one of them once, and
    /// violate the subset-row cut over the three (lhs 1.5); integral routes violate none.
    /// A limited memory only lowers a route's coefficient: α ≤ ⌊|r ∩ S| / 2⌋, with equality under
    /// the full memory (the subset-row cut) and for routes whose visits to S are not separated by a
    /// waypoint outside the memory; so every cut holds for every partition into elementary routes.
    #[test]
    fn limited_memory_coefficients_are_at_most_the_subset_row_ones() {
        let mut step = lcg(99);
        let mut next = |k: usize| ((step() >> 33) as usize) % k;
        for _ in 0..2000 {
            let n = 8;
            let set = [1, 2, 3];
            let memory: Vec<bool> = (0..=n).map(|i| set.contains(&i) || next(3) == 0).collect();
            let full = Cut { set, memory: vec![true; n + 1] };
            let lm = Cut { set, memory: memory.clone() };
            // ng-routes may revisit: any sequence
            let r: Vec<usize> = (0..1 + next(9)).map(|_| 1 + next(n)).collect();
            let sr = (r.iter().filter(|i| set.contains(i)).count() / 2) as f64;
            assert_eq!(cut_coefficient(&full, &r), sr, "{r:?}");
            assert!(cut_coefficient(&lm, &r) <= sr, "{r:?} {memory:?}");
            if r.iter().all(|&i| memory[i]) {
                assert_eq!(cut_coefficient(&lm, &r), sr, "{r:?} {memory:?}");
            }
        }
    }

    #[test]
    fn separation_finds_the_violated_triple() {
        let pts: Vec<[f64; 3]> = (0..5).map(|i| [100.0 * (i + 1) as f64, 50.0 * (i % 2) as f64, 0.0]).collect();
        let fleet = crate::routing::Fleet { uavs: 2, route_bound_m: 1e9, speed_mps: 10.0 };
        let inst = Instance::new("s", [0.0, 0.0, 0.0], pts, (1..=5).collect(), fleet).unwrap();
        let mut cg = Colgen::new(&inst, &ColgenOpts::default());
        for r in [vec![1, 2], vec![2, 3], vec![1, 3], vec![4, 5]] {
            cg.add_column(r);
        }
        let k = |r: &[usize]| cg.columns.iter().position(|c| c.nodes == r).unwrap();
        let x = vec![(k(&[1, 2]), 0.5), (k(&[2, 3]), 0.5), (k(&[1, 3]), 0.5), (k(&[4, 5]), 1.0)];
        let found = cg.separate(&x);
        assert_eq!(found.iter().map(|c| c.set).collect::<Vec<_>>(), vec![[1, 2, 3]]);
        // the memory keeps every route's count between its visits to the set, so the cut is as
        // violated with it as without: the three pair routes have α = 1 each
        for r in [[1, 2], [2, 3], [1, 3]] {
            assert_eq!(cut_coefficient(&found[0], &r), 1.0);
        }
        assert_eq!(cut_coefficient(&found[0], &[4, 5]), 0.0);
        cg.cuts.push(found[0].clone());
        assert!(cg.separate(&x).is_empty(), "a cut already held is not added again");
        cg.cuts.clear();
        let integral = vec![(k(&[1, 2]), 1.0), (k(&[4, 5]), 1.0)];
        assert!(cg.separate(&integral).is_empty());
    }

    /// Whether cuts tail off is judged at each v anew: a test (and a branch-and-price) that starts
    /// after cuts tailed off at another v separates cuts again where its LP has violated ones.
    #[test]
    fn cuts_that_tailed_off_at_one_route_bound_are_tried_again_at_the_next() {
        let o = ColgenOpts { cap_cuts: 0, ..Default::default() };
        let soon = || Instant::now() + std::time::Duration::from_secs(5);
        // the first small instance and route bound whose converged LP has violated cuts
        let found = (0..40u64).find_map(|seed| {
            let inst = scattered(&mut uniform(seed), 12, 1000.0, 50.0, 3);
            let frt = crate::routing::bounds::farthest_round_trip(&inst).1;
            [1.1, 1.3, 1.6, 2.0].into_iter().map(|f| f * frt).find_map(|v| {
                let mut cg = Colgen::new(&inst, &o);
                cg.cuts_on = true;
                cg.test(v, soon());
                (!cg.cuts.is_empty()).then(|| (inst.clone(), v))
            })
        });
        let (inst, v) = found.expect("no instance among 40 with violated cuts at its LP");
        let mut cg = Colgen::new(&inst, &o);
        cg.cuts_on = true;
        cg.cuts_tailed = true;
        cg.test(v, soon());
        assert!(!cg.cuts.is_empty(), "the test at v separated no cut: the tailing off of another v held");
        let mut cg = Colgen::new(&inst, &o);
        cg.cuts_on = true;
        cg.cuts_tailed = true;
        cg.branch_and_price(v, soon());
        assert!(!cg.cuts.is_empty(), "branch-and-price at v separated no cut");
    }

    /// The root LP at one route bound of a saved instance, with and without subset-row cuts (a
    /// measurement, not a check): `COLGEN_INSTANCE=results/san_diego/instance_vertical.json
    /// COLGEN_V=4066.19 cargo test --lib measure_cuts -- --ignored --nocapture`; `COLGEN_CUTS=64`
    /// (or 0) runs only that cut cap, `COLGEN_NG` sets the ng-neighbourhood (12), `COLGEN_SECS` the
    /// time limit (120), `COLGEN_BIDIR=0` turns the bidirectional pricing off, `COLGEN_BP=1` runs
    /// branch-and-price at v instead of the root LP alone, `COLGEN_CAPS` caps the capacity cuts
    /// (256; 0: none), and `COLGEN_DUMP=FILE` writes the root LP's columns (waypoints, length,
    /// value) as JSON.
    #[test]
    #[ignore]
    fn measure_cuts() {
        let path = std::env::var("COLGEN_INSTANCE").unwrap_or("results/san_diego/instance_vertical.json".into());
        let inst = Instance::load_json(std::path::Path::new(&path)).unwrap();
        let v: f64 = std::env::var("COLGEN_V").ok().and_then(|s| s.parse().ok()).unwrap_or(4066.19);
        let secs: u64 = std::env::var("COLGEN_SECS").ok().and_then(|s| s.parse().ok()).unwrap_or(120);
        let which: Vec<usize> = match std::env::var("COLGEN_CUTS") {
            Ok(c) => vec![c.parse().unwrap()],
            Err(_) => vec![0, MAX_CUTS],
        };
        let ng: usize = std::env::var("COLGEN_NG").ok().and_then(|s| s.parse().ok()).unwrap_or(12);
        let ng_grow: usize = std::env::var("COLGEN_NG_GROW").ok().and_then(|s| s.parse().ok()).unwrap_or(NG_MAX);
        let bidirectional = std::env::var("COLGEN_BIDIR").map_or(true, |s| s != "0");
        let bp = std::env::var("COLGEN_BP").is_ok_and(|s| s == "1");
        for cuts in which {
            let caps = std::env::var("COLGEN_CAPS").ok().and_then(|s| s.parse().ok()).unwrap_or(MAX_CAP_CUTS);
            let o =
                ColgenOpts { sr_cuts: cuts, cap_cuts: caps, ng_size: ng, ng_grow, bidirectional, ..Default::default() };
            let mut cg = Colgen::new(&inst, &o);
            let t = Instant::now();
            let deadline = t + std::time::Duration::from_secs(secs);
            // branch-and-price, or the root LP alone (one node)
            let (what, verdict, nodes, iterations) = if bp {
                let r = cg.branch_and_price(v, deadline);
                ("branch-and-price, ", r.verdict, r.nodes, r.iterations)
            } else {
                let lp = cg.node_lp(v, &Forbidden::none(inst.n() + 1), deadline);
                if let Ok(dump) = std::env::var("COLGEN_DUMP") {
                    let cols: Vec<_> = lp.x.iter().filter(|(k, _)| *k != usize::MAX).map(|(k, x)| serde_json::json!({"nodes": cg.columns[*k].nodes, "length": cg.columns[*k].length, "x": x})).collect();
                    std::fs::write(&dump, serde_json::to_string(&serde_json::json!({"v": v, "cols": cols})).unwrap())
                        .unwrap();
                }
                ("", lp.verdict, 1, lp.iterations)
            };
            eprintln!(
                "{what}sr_cuts {cuts}: {verdict:?} after {nodes} nodes, {iterations} iterations, {:.1} s, {} columns, {} cuts, {} capacity cuts, {} ng added, {} repeats, {} cap stops (cap {})",
                t.elapsed().as_secs_f64(),
                cg.columns.len(),
                cg.cuts.len(),
                cg.caps.len(),
                cg.ng_added,
                cg.repeats,
                cg.cap_stops,
                cg.label_cap
            );
        }
    }

    /// An exact pricing that stops at the label cap with nothing priced out doubles the cap and the
    /// LP goes on: with a cap well below what the labelling needs, the root LP ends as it does with
    /// the default cap (the same verdict and value), not undecided.
    #[test]
    fn a_pricing_stopped_at_the_label_cap_raises_it() {
        let mut next = uniform(4242);
        let n = 16;
        let inst = scattered(&mut next, n, 1000.0, 30.0, 3);
        let far = Instant::now() + std::time::Duration::from_secs(60);
        let fb = Forbidden::none(n + 1);
        let v = 2.5 * (1..=n).map(|i| inst.d(0, i)).fold(0.0, f64::max);
        let plain = ColgenOpts { sr_cuts: 0, bidirectional: false, ..Default::default() };
        let mut reference = Colgen::new(&inst, &plain);
        let want = reference.node_lp(v, &fb, far).verdict;
        assert_eq!(reference.cap_stops, 0, "the default cap is ample here");
        // the reference's exact labellings keep up to about 4,900 labels: 3,000 stops, 12,000 does not
        let cap = 3000;
        let mut cg = Colgen::new(&inst, &ColgenOpts { max_labels: cap, ..plain });
        let got = cg.node_lp(v, &fb, far).verdict;
        assert!(cg.cap_stops > 0 && cg.label_cap > cap, "{} stops, cap {}", cg.cap_stops, cg.label_cap);
        match (want, got) {
            (Verdict::Fits { lp: a }, Verdict::Fits { lp: b }) => assert!((a - b).abs() <= 1e-6 * a, "{a} vs {b}"),
            (Verdict::Exceeds { .. }, Verdict::Exceeds { .. }) => {}
            (a, b) => panic!("default cap {a:?}, raised cap {b:?}"),
        }
    }

    /// A column already in the master may price out by up to HiGHS's dual feasibility tolerance; a
    /// heuristic pricing that finds only such columns must fall through to the exact one, not end
    /// the LP undecided with nothing added (on san_diego vertical at v = 4,064.16 that happened
    /// after 13 iterations). With the tolerance loosened to 5e-2 (so such columns are common) the
    /// LP still ends as it does with HiGHS's own: the same verdict, its value within the tolerance;
    /// without the filter case 3 ends undecided with a bound of 0.
    #[test]
    fn columns_in_the_master_do_not_stop_the_pricing() {
        let mut next = uniform(9001);
        let (mut loose_cases, mut repeats) = (0, 0);
        for case in 0..12 {
            let n = 12 + case % 5;
            let inst = scattered(&mut next, n, 1000.0, 30.0, 3);
            let far = Instant::now() + std::time::Duration::from_secs(60);
            let fb = Forbidden::none(n + 1);
            let v = (2.0 + 0.2 * (case % 4) as f64) * (1..=n).map(|i| inst.d(0, i)).fold(0.0, f64::max);
            let o = ColgenOpts { sr_cuts: 0, ..Default::default() };
            let want = Colgen::new(&inst, &o).node_lp(v, &fb, far).verdict;
            let mut cg = Colgen::new(&inst, &o);
            cg.dual_tol = Some(5e-2);
            let got = cg.node_lp(v, &fb, far).verdict;
            repeats += cg.repeats;
            match (want, got) {
                (Verdict::Fits { lp: a }, Verdict::Fits { lp: b }) => {
                    assert!((a - b).abs() <= 5e-2 * a, "case {case}: {a} vs {b}");
                    loose_cases += 1;
                }
                (Verdict::Exceeds { .. }, Verdict::Exceeds { .. }) => loose_cases += 1,
                (a, b) => panic!("case {case}: HiGHS's tolerance {a:?}, loosened {b:?}"),
            }
        }
        assert_eq!(loose_cases, 12);
        // the loosened tolerance left columns of the master pricing out, which the pricing dropped
        assert!(repeats > 0, "no pricing found a column of the master: the test shows nothing");
    }

    #[test]
    fn farley_bound_is_valid_and_tight_on_a_line() {
        // waypoints on a line at 100, 200, …: a route ≤ v reaches at most ⌊v/200⌋ of them
        let pts: Vec<[f64; 3]> = (1..=6).map(|i| [100.0 * i as f64, 0.0, 0.0]).collect();
        let fleet = crate::routing::Fleet { uavs: 3, route_bound_m: 10_000.0, speed_mps: 10.0 };
        let inst = Instance::new("line", [0.0, 0.0, 0.0], pts, (1..=6).collect(), fleet).unwrap();
        let deadline = Instant::now() + std::time::Duration::from_secs(20);
        let mut cg = Colgen::new(&inst, &ColgenOpts::default());
        // L* = 1200 with one UAV visiting all: with 3 UAVs, routes 0-6-0 (1200) … the longest
        // route must reach 600: L* = 1200
        let (v, _) = cg.test(1199.0, deadline);
        assert!(matches!(v, Verdict::Exceeds { .. }), "{v:?}");
        let (v, _) = cg.test(1200.0, deadline);
        assert!(matches!(v, Verdict::Fits { .. }), "{v:?}");
    }
}
