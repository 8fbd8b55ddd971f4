//! Edge pricing: what makes the restricted two-commodity model's bound a bound of the instance.
//!
//! Above `sparse_above` waypoints the min-sum model keeps each waypoint's k nearest edges (and the
//! depot's). Its optimum is that of the instance only if no edge left out would improve it. The
//! LP relaxation decides how much one could:
//!
//! For any row duals y of the restricted LP (min cᵀx, L ≤ Ax ≤ U, l ≤ x ≤ u, all columns bounded),
//! every x of the full model — the same rows, plus the columns and rows of the edges left out —
//! satisfies
//!
//! ```text
//!     cᵀx = yᵀAx + (c − Aᵀy)ᵀx ≥ Σ_r min(y_r L_r, y_r U_r) + Σ_j min over [l_j, u_j] of c̄_j x_j + Σ_e c̄_e x_e
//! ```
//!
//! where c̄_e is the least reduced cost of edge e's group at x_e = 1: its x column and its two flow
//! columns, over the flows its own rows allow (f_ij ∈ [d_0i + d_ij, R − d_j0], f_ij + f_ji = R + d_ij),
//! priced with the duals of the rows it shares with the model (the degree and conservation rows of
//! i and j, the total cap, the subtour cuts). A group scales with x_e ∈ [0, 1], so with
//! `base` the first two sums:
//!
//! * `lp_bound` = base + Σ_e min(0, c̄_e) bounds the full LP, hence the instance's optimum, for any
//!   y at all (an interior-point solve cut short still gives a valid, weaker, bound);
//! * every solution that uses some edge e left out costs at least `outside_bound` = base +
//!   Σ_e min(0, c̄_e) + min_e max(0, c̄_e), and every other one is a solution of the restricted
//!   model; so min(restricted MILP bound, `outside_bound`) is a bound of the instance.
//!
//! The pricing loop adds the edges with c̄_e < 0 (most negative first) and solves the LP again,
//! until none is left or the time is up; then it adds the cheapest edges left out ([`MARGIN_SHARE`]
//! of the model's) and solves once more, which raises `outside_bound` to the LP plus the next c̄
//! (on scale306, 45,083 → 45,139: above the restricted MILP's own bound, 45,100, which is then
//! the instance's). A certificate holds for every larger edge set too (an edge outside the larger set
//! is outside the smaller one).

use std::sync::Arc;
use std::time::Instant;

use highs::{HighsModelStatus, Sense};
use serde::{Deserialize, Serialize};

use super::Instance;
use super::milp::{self, EdgeRows, EdgeSet, LpData, TwoIndexOpts};
use super::tol;

/// What the edge pricing found, for the record (`SolveResult::edge_pricing`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EdgePricing {
    /// A lower bound on the LP relaxation of the full two-commodity model (every edge): a bound on
    /// the instance's min-sum optimum.
    pub lp_bound: f64,
    /// HiGHS's value of the restricted LP in the last round.
    pub restricted_lp: f64,
    /// Every route set using an edge outside the certified set costs at least this.
    pub outside_bound: f64,
    /// Edges outside the certified set with a negative reduced cost (0 when the LP converged).
    pub negative_left: usize,
    /// Usable edges (in some route ≤ R) outside the certified set.
    #[serde(default)]
    pub left_out: usize,
    /// Waypoint–waypoint edges in the certified set, and how many the pricing added to it.
    pub edges: usize,
    pub added: usize,
    /// LP solves, and HiGHS's status of the last one.
    pub rounds: usize,
    pub lp_status: String,
    pub seconds: f64,
}

/// The most edges added per round (the most negative first).
const ADD_PER_ROUND: usize = 2000;
/// Once none prices out, the cheapest edges left out, this share of the model's, are added in one
/// more round.
const MARGIN_SHARE: f64 = 0.05;

/// Prices the edges of `inst` left out of `o.edges` on the restricted LP's duals, adding those that
/// price out, for at most `max_rounds` LP solves or until `deadline`. Returns the edge set (a
/// superset of `o.edges`) and the certificate kept (the last round's, unless its LP bound fell);
/// `None` when `o.edges` is `None` or no LP could be solved in time.
pub(crate) fn price_edges(
    inst: &Instance,
    o: &TwoIndexOpts,
    threads: usize,
    deadline: Instant,
    max_rounds: usize,
) -> Option<(Arc<EdgeSet>, EdgePricing)> {
    let t0 = Instant::now();
    let mut edges: EdgeSet = (**o.edges.as_ref()?).clone();
    let mut best: Option<EdgePricing> = None;
    let mut added = 0usize;
    let mut margin_done = false;
    for round in 1..=max_rounds {
        let left = deadline.saturating_duration_since(Instant::now()).as_secs_f64();
        if left < 0.2 {
            break;
        }
        let mut oe = o.clone();
        oe.edges = Some(Arc::new(edges.clone()));
        let (pb, _, data, rows) = milp::two_commodity_lp(inst, &oe);
        let Some((status, value, y)) = solve_lp(pb, threads, left) else {
            break;
        };
        let margin = (MARGIN_SHARE * edges.count() as f64).ceil() as usize;
        let cert = certificate(inst, &oe, &edges, &data, &rows, &y, ADD_PER_ROUND.max(margin));
        let p = EdgePricing {
            lp_bound: cert.lp_bound,
            restricted_lp: value,
            outside_bound: cert.outside_bound,
            negative_left: cert.negative,
            left_out: cert.outside,
            edges: edges.count(),
            added,
            rounds: round,
            lp_status: status,
            seconds: t0.elapsed().as_secs_f64(),
        };
        // every round's certificate is valid; a later one (more edges, better duals) is kept
        // unless its LP bound is lower by more than the interior point's tolerance
        let keep = best.as_ref().is_none_or(|b| p.lp_bound >= b.lp_bound - 1e-7 * b.lp_bound.abs());
        if keep {
            best = Some(p);
        } else if let Some(b) = best.as_mut() {
            b.rounds = round;
            b.seconds = t0.elapsed().as_secs_f64();
        }
        if cert.negative == 0 {
            if margin_done {
                break;
            }
            // converged: the cheapest edges left out next, so that the restricted MILP's bound is
            // the instance's up to their c̄ (outside_bound rises to the LP plus the next one's)
            margin_done = true;
            if margin == 0 || cert.cheapest.is_empty() {
                break;
            }
            for &(_, i, j) in cert.cheapest.iter().take(margin) {
                edges.insert(i, j);
                added += 1;
            }
            continue;
        }
        // the most negative first (`cheapest` is ascending)
        for &(_, i, j) in cert.cheapest.iter().filter(|e| e.0 < -NEG_TOL).take(ADD_PER_ROUND) {
            edges.insert(i, j);
            added += 1;
        }
    }
    best.map(|b| (Arc::new(edges), b))
}

/// Reduced costs below this (metres) count as negative.
const NEG_TOL: f64 = 1e-6;

/// The dual bound of [`price_edges`] for one set of duals.
pub(crate) struct Certificate {
    pub lp_bound: f64,
    pub outside_bound: f64,
    /// The `keep` usable edges left out with the least c̄ (the negative ones first), as (c̄_e, i,
    /// j), i < j, ascending: all that the pricing adds from, in memory O(keep) at any n.
    pub cheapest: Vec<(f64, usize, usize)>,
    /// Usable edges left out, and how many of them have c̄_e < 0.
    pub outside: usize,
    pub negative: usize,
}

/// The bound of the module docs from duals `y` (any values; those of the wrong sign for a row's
/// infinite side count as 0) of the LP `data` built with `o` (whose edges are `edges`), keeping
/// the `keep` edges left out with the least c̄.
pub(crate) fn certificate(
    inst: &Instance,
    o: &TwoIndexOpts,
    edges: &EdgeSet,
    data: &LpData,
    rows: &EdgeRows,
    y: &[f64],
    keep: usize,
) -> Certificate {
    let nr = data.row_lo.len();
    let y: Vec<f64> = (0..nr)
        .map(|r| {
            let v = y.get(r).copied().unwrap_or(0.0);
            if (v > 0.0 && data.row_lo[r] == f64::NEG_INFINITY) || (v < 0.0 && data.row_hi[r] == f64::INFINITY) {
                0.0
            } else {
                v
            }
        })
        .collect();
    let mut base = 0.0;
    for r in 0..nr {
        base += match y[r] {
            v if v > 0.0 => v * data.row_lo[r],
            v if v < 0.0 => v * data.row_hi[r],
            _ => 0.0,
        };
    }
    let mut reduced = data.cost.clone();
    for &(r, c, a) in &data.entries {
        reduced[c as usize] -= y[r as usize] * a;
    }
    for (j, &dj) in reduced.iter().enumerate() {
        base += match dj {
            v if v > 0.0 => v * data.col_lo[j],
            v if v < 0.0 => v * data.col_hi[j],
            _ => 0.0,
        };
    }
    let n = inst.n();
    let big_r = o.route_bound;
    let yr = |r: usize| if r == usize::MAX { 0.0 } else { y[r] };
    let cap = o.total_cap.map(|_| rows.total_cap.map_or(0.0, yr)).unwrap_or(0.0);
    let mut cheapest: Vec<(f64, usize, usize)> = Vec::new();
    let by_cost =
        |a: &(f64, usize, usize), b: &(f64, usize, usize)| a.0.total_cmp(&b.0).then((a.1, a.2).cmp(&(b.1, b.2)));
    let (mut outside, mut negative) = (0usize, 0usize);
    let (mut neg, mut least_pos) = (0.0, f64::INFINITY);
    for i in 1..=n {
        for j in i + 1..=n {
            if edges.has(i, j) {
                continue;
            }
            let dij = inst.d(i, j);
            if inst.d(0, i) + dij + inst.d(j, 0) > big_r * (1.0 + tol::LENGTH_REL) {
                continue; // in no route ≤ R: not in the full model either
            }
            let (wi, wj) = (yr(rows.conservation[i]), yr(rows.conservation[j]));
            // the x column: cost d, degree rows of i and j, −d in both conservation rows, the cap, the cuts
            let mut cx = dij - yr(rows.degree[i]) - yr(rows.degree[j]) + dij * (wi + wj) - cap * dij;
            for (row, in_s) in &rows.cuts {
                if in_s[i] != in_s[j] {
                    cx -= y[*row];
                }
            }
            // f_ij: +1 in i's conservation row, −1 in j's; f_ji the opposite; f_ji = R + d − f_ij
            let (cf, cg) = (wj - wi, wi - wj);
            let lo = inst.d(0, i) + dij;
            let hi = (big_r - inst.d(j, 0)).max(0.0);
            let (lo, hi) = (lo.min(hi), lo.max(hi));
            let slope = cf - cg;
            let f = if slope >= 0.0 { lo } else { hi };
            let c = cx + cg * (big_r + dij) + slope * f;
            if c < 0.0 {
                neg += c;
            } else {
                least_pos = least_pos.min(c);
            }
            outside += 1;
            negative += (c < -NEG_TOL) as usize;
            if keep > 0 {
                cheapest.push((c, i, j));
                if cheapest.len() >= keep.saturating_mul(4).max(1024) {
                    cheapest.select_nth_unstable_by(keep - 1, by_cost);
                    cheapest.truncate(keep);
                }
            }
        }
    }
    // rounding in sums of this many terms
    let slack = 1e-9 * (base.abs() + 1.0);
    let lp_bound = base + neg - slack;
    // a solution using an edge left out pays its c̄ on top of the negative ones (or nothing more
    // when that edge's c̄ is itself negative)
    cheapest.sort_by(by_cost);
    cheapest.truncate(keep);
    let least = if outside == 0 {
        f64::INFINITY
    } else if neg < 0.0 {
        0.0
    } else {
        least_pos
    };
    let outside_bound = lp_bound + least;
    Certificate { lp_bound, outside_bound, cheapest, outside, negative }
}

/// HiGHS's interior point on the LP (no crossover: its duals are all the bound needs), within
/// `time_limit_s`: the status, the value and the row duals, or `None` without duals.
fn solve_lp(pb: highs::RowProblem, threads: usize, time_limit_s: f64) -> Option<(String, f64, Vec<f64>)> {
    let mut model = pb.try_optimise(Sense::Minimise).ok()?;
    model.make_quiet();
    model.set_option("threads", threads as i32);
    model.set_option("solver", "ipm");
    model.set_option("run_crossover", "off");
    model.set_option("time_limit", time_limit_s);
    let solved = {
        let _guard = milp::SOLVE_LOCK.lock().unwrap_or_else(|e| e.into_inner());
        model.try_solve().ok()?
    };
    let status = solved.status();
    let sol = solved.get_solution();
    let y = sol.dual_rows().to_vec();
    // the certificate holds for any finite duals, so any status that leaves some will do (an
    // infeasible restricted LP leaves none worth having)
    if y.is_empty() || y.iter().any(|v| !v.is_finite()) || status == HighsModelStatus::Infeasible {
        return None;
    }
    Some((format!("{status:?}"), solved.objective_value(), y))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::routing::Fleet;

    /// Uniform in [0, 1) from the colgen tests' random stream.
    fn lcg(seed: u64) -> impl FnMut() -> f64 {
        crate::routing::colgen::tests::uniform(seed)
    }

    fn random(n: usize, seed: u64, d_frac: f64) -> Instance {
        let mut next = lcg(seed);
        let pts: Vec<[f64; 3]> = (0..n).map(|_| [1000.0 * next(), 1000.0 * next(), 60.0 * next()]).collect();
        let far = pts.iter().map(|p| (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt()).fold(0.0, f64::max);
        let fleet = Fleet { uavs: 3, route_bound_m: 2.0 * far * d_frac, speed_mps: 10.0 };
        Instance::new("edge-pricing", [0.0, 0.0, 0.0], pts, (1..=n).collect(), fleet).unwrap()
    }

    fn opts(inst: &Instance, edges: Option<EdgeSet>, cap: Option<f64>) -> TwoIndexOpts {
        let mut o = TwoIndexOpts::lp(inst.fleet.route_bound_m, 1, edges.map(Arc::new));
        if inst.n() >= 4 {
            o.cuts = vec![vec![1, 2], vec![2, 3, 4]];
        }
        o.total_cap = cap;
        o
    }

    /// HiGHS's LP value of the model built with `o` (simplex, to optimality).
    fn lp_value(inst: &Instance, o: &TwoIndexOpts) -> f64 {
        let (pb, _, _, _) = milp::two_commodity_lp(inst, o);
        let mut model = pb.optimise(Sense::Minimise);
        model.make_quiet();
        model.set_option("threads", 1);
        let _guard = milp::SOLVE_LOCK.lock().unwrap_or_else(|e| e.into_inner());
        let solved = model.solve();
        assert_eq!(solved.status(), HighsModelStatus::Optimal);
        solved.objective_value()
    }

    /// On the full edge set the certificate from the LP's own duals is the LP's value (so the
    /// signs and the rows are read as HiGHS has them), and no edge is left to price.
    #[test]
    fn the_certificate_of_the_full_model_is_its_lp_value() {
        for seed in 0..6 {
            let inst = random(8, seed, if seed % 2 == 0 { 1.6 } else { 3.0 });
            let all = EdgeSet::nearest(&inst, inst.n(), &[]);
            let cap = (seed % 3 == 0).then_some(1e9);
            let o = opts(&inst, Some(all.clone()), cap);
            let value = lp_value(&inst, &o);
            let (pb, _, data, rows) = milp::two_commodity_lp(&inst, &o);
            let (_, _, y) = solve_lp(pb, 1, 60.0).unwrap();
            let c = certificate(&inst, &o, &all, &data, &rows, &y, 10);
            assert!(c.outside == 0 && c.cheapest.is_empty());
            assert!(c.lp_bound <= value + 1e-6 * value, "seed {seed}: {} > LP {value}", c.lp_bound);
            assert!(c.lp_bound >= value * (1.0 - 1e-5), "seed {seed}: {} far below LP {value}", c.lp_bound);
            assert_eq!(c.outside_bound, f64::INFINITY);
        }
    }

    /// From a restricted edge set, every round's bound is at most the full LP's value (whatever the
    /// duals), the pricing ends with no edge pricing out, and then the bound is the full LP's value.
    /// With zero duals the certificate is still a valid bound.
    #[test]
    fn pricing_from_two_nearest_edges_reaches_the_full_lp() {
        for seed in 0..8 {
            let inst = random(9, 100 + seed, if seed % 2 == 0 { 1.5 } else { 2.5 });
            let cap = (seed % 4 == 1).then(|| 0.8 * 2.0 * (1..=9).map(|i| inst.d(0, i)).sum::<f64>());
            let full = lp_value(&inst, &opts(&inst, None, cap));
            let o = opts(&inst, Some(EdgeSet::nearest(&inst, 2, &[])), cap);
            let far = Instant::now() + std::time::Duration::from_secs(60);
            let (grown, p) = price_edges(&inst, &o, 1, far, 50).unwrap();
            assert!(p.lp_bound <= full * (1.0 + 1e-7), "seed {seed}: {} > full LP {full}", p.lp_bound);
            assert_eq!(p.negative_left, 0, "seed {seed}: {p:?}");
            assert!(p.lp_bound >= full * (1.0 - 1e-4), "seed {seed}: {} vs full LP {full}", p.lp_bound);
            assert!(p.outside_bound >= p.lp_bound);
            assert!(grown.count() >= EdgeSet::nearest(&inst, 2, &[]).count());
            // any duals: zeros
            let oe = opts(&inst, Some(EdgeSet::nearest(&inst, 2, &[])), cap);
            let (_, _, data, rows) = milp::two_commodity_lp(&inst, &oe);
            let zero = vec![0.0; data.row_lo.len()];
            let c = certificate(&inst, &oe, oe.edges.as_ref().unwrap(), &data, &rows, &zero, 0);
            assert!(c.lp_bound <= full + 1e-6, "seed {seed}: zero duals {} > {full}", c.lp_bound);
        }
    }

    /// Bounds from perturbed duals stay below the full LP's value: the certificate never trusts
    /// the duals it is given.
    #[test]
    fn perturbed_duals_give_weaker_bounds_never_wrong_ones() {
        let mut next = lcg(7);
        for seed in 0..6 {
            let inst = random(8, 200 + seed, 2.0);
            let full = lp_value(&inst, &opts(&inst, None, None));
            let o = opts(&inst, Some(EdgeSet::nearest(&inst, 3, &[])), None);
            let (pb, _, data, rows) = milp::two_commodity_lp(&inst, &o);
            let (_, _, y) = solve_lp(pb, 1, 60.0).unwrap();
            for _ in 0..20 {
                let yp: Vec<f64> = y.iter().map(|v| v + 200.0 * (next() - 0.5)).collect();
                let c = certificate(&inst, &o, o.edges.as_ref().unwrap(), &data, &rows, &yp, 3);
                assert!(c.cheapest.len() <= 3 && c.cheapest.windows(2).all(|w| w[0].0 <= w[1].0));
                assert!(c.negative <= c.outside);
                assert!(c.lp_bound <= full * (1.0 + 1e-7), "seed {seed}: {} > {full}", c.lp_bound);
            }
        }
    }
}

#[cfg(test)]
mod measure {
    use super::*;
    use std::path::Path;

    /// The edge pricing on the scale instances (`results/bench/scale/`, made by
    /// scripts/bench_scale.py): LP time, bound, and how many edges left out have c̄ below a few
    /// thresholds. `cargo test --lib edge_pricing::measure -- --ignored --nocapture`
    #[test]
    #[ignore]
    fn measure_scale() {
        for name in ["scale306", "scale729", "scale1024"] {
            let p = format!("results/bench/scale/{name}.instance.json");
            let Ok(inst) = Instance::load_json(Path::new(&p)) else {
                println!("{p}: missing");
                continue;
            };
            let lag = crate::routing::bounds::lagrangian(
                &inst,
                true,
                None,
                3000,
                Instant::now() + std::time::Duration::from_secs(60),
            );
            let min_routes = ((lag.value / inst.fleet.route_bound_m) * (1.0 - tol::CEIL_REL)).ceil() as usize;
            let edges = Some(Arc::new(EdgeSet::nearest(&inst, 12, &[])));
            let o = TwoIndexOpts::lp(inst.fleet.route_bound_m, min_routes, edges);
            let t = Instant::now();
            let (pb, _, data, rows) = milp::two_commodity_lp(&inst, &o);
            let tb = t.elapsed().as_secs_f64();
            let (st, val, y) = solve_lp(pb, 1, 300.0).unwrap();
            let tl = t.elapsed().as_secs_f64() - tb;
            let c = certificate(&inst, &o, o.edges.as_ref().unwrap(), &data, &rows, &y, usize::MAX);
            let tc = t.elapsed().as_secs_f64() - tb - tl;
            let counts: Vec<String> = [0.0, 5.0, 10.0, 20.0, 50.0, 100.0, 200.0, 500.0]
                .iter()
                .map(|&th| format!("<{th}: {}", c.cheapest.iter().filter(|e| e.0 < th).count()))
                .collect();
            println!(
                "{name}: build {tb:.2} s, LP {st} {val:.1} in {tl:.2} s, certificate {tc:.2} s: lp_bound {:.1}, outside {:.1}, {} outside edges; {}",
                c.lp_bound,
                c.outside_bound,
                c.outside,
                counts.join(", ")
            );
            let t = Instant::now();
            let (_, p) = price_edges(&inst, &o, 1, t + std::time::Duration::from_secs(300), 10).unwrap();
            println!("{name}: price_edges to convergence in {:.2} s: {p:?}", t.elapsed().as_secs_f64());
        }
    }
}
