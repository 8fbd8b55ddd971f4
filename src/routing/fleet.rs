//! [`fleet_size`]: the fewest UAVs that can fly an instance: the heuristic finds a fleet, HiGHS
//! works below it.

use std::collections::BTreeMap;
use std::time::Instant;

use serde::Serialize;

use super::solve::{Clock, heuristic_params, to_routes};
use super::{
    Formulation, Instance, Objective, Route, SolveStatus, SolverSettings, WarmStart, bounds, heuristic, progress,
    solve, tol,
};
use crate::Result;

/// One fleet size and what the sizing knows of it.
#[derive(Debug, Clone, Serialize)]
pub struct FleetAttempt {
    pub uavs: usize,
    /// What was tried and found: "no solution (heuristic)", "feasible (heuristic)", "feasible
    /// (HiGHS, …)", "infeasible (HiGHS)", "undecided (…)", or "not tried: …" with the reason.
    pub outcome: String,
}

/// The fewest UAVs that can fly the instance.
#[derive(Debug, Clone, Serialize)]
pub struct FleetSizing {
    /// The fewest UAVs found feasible (`None`: no fleet size can do, or none found).
    pub uavs: Option<usize>,
    /// Whether one fewer is proven infeasible.
    pub proven: bool,
    /// Why one fewer UAV cannot do (the MST bound ⌈MST / D⌉, or HiGHS's infeasibility proof), or
    /// why that is not known.
    pub why_not_fewer: String,
    /// The MST bound on the fleet: ⌈MST / D⌉.
    pub mst_bound_uavs: usize,
    pub mst_m: f64,
    /// A feasible solution (min-sum) with `uavs` UAVs: every route within D, every waypoint once
    /// (not yet through the independent checker; the run's solves are).
    pub routes: Vec<Route>,
    /// Every size from the MST bound to the answer (or to the last size tried), in order.
    pub attempts: Vec<FleetAttempt>,
    /// The sizing's time limit ended it before every size below the answer was decided.
    pub timed_out: bool,
}

/// Share of the sizing's time left that the heuristic may take on the MST bound's fleet size (a
/// safety net: its budget is its iterations, and it stops at its first solution within D).
const HEURISTIC_SHARE_PER_SIZE: f64 = 0.3;

/// Seconds of HiGHS setup per waypoint, which runs past its time limit: the sizing does not start a
/// solve with less time left, and gives a solve the time left less that. At 2,916 waypoints the
/// two-index solve given 0.6 s took 1.9–2.1 s, and given 17 s, 20.4 s (measured with
/// `cargo test --test bench -- --ignored probe_fleet_sizing` on the 2-core machine).
const HIGHS_SETUP_S_PER_WAYPOINT: f64 = 1.2e-3;

/// [`fleet_size_with_hint`] without a hint.
pub fn fleet_size(inst: &Instance, settings: &SolverSettings) -> Result<FleetSizing> {
    fleet_size_with_hint(inst, settings, None)
}

/// Finds the fewest UAVs for which `inst` is feasible (empty routes allowed, so a size that can
/// fly it makes every larger one able to). The MST bound ⌈MST / D⌉ shows that one fewer cannot do.
/// 1. The heuristic (stopping at its first solution within D) at the MST bound's size, at one UAV
///    per waypoint (always within D here: every round trip is), at `hint` (a run's fixed fleet, so
///    the answer is never above a fleet the heuristic flies), then a bisection between the sizes
///    it failed at and the fewest routes it flew.
/// 2. HiGHS's two-index model on the sizes below the heuristic's, downwards: a feasible size is
///    the new answer, an infeasible one proves the answer (and every size below it infeasible),
///    and one it cannot decide ends the sizing with the answer unproven. Without a heuristic
///    fleet, HiGHS tries each size upwards from the MST bound.
///
/// `settings.time_limit_s` is the wall clock of the whole sizing: a heuristic probe is not
/// started when the time left is less than the longest probe so far took, and a HiGHS solve gets
/// the time left. The instance's own `fleet.uavs` is ignored.
pub fn fleet_size_with_hint(inst: &Instance, settings: &SolverSettings, hint: Option<usize>) -> Result<FleetSizing> {
    settings.validate()?;
    inst.validate()?;
    let clock = Clock::new(settings.time_limit_s);
    let n = inst.n();
    let d_max = inst.fleet.route_bound_m;
    let mst = bounds::mst_length(inst);
    let k0 = bounds::min_uavs_mst(inst);
    let mut fs = FleetSizing {
        uavs: None,
        proven: false,
        why_not_fewer: String::new(),
        mst_bound_uavs: k0,
        mst_m: mst,
        routes: Vec::new(),
        attempts: Vec::new(),
        timed_out: false,
    };
    let (far, frt) = bounds::farthest_round_trip(inst);
    if frt > d_max * (1.0 + tol::LENGTH_REL) {
        fs.why_not_fewer = format!(
            "no fleet size can do: waypoint {} (node {far}) needs a round trip of {frt:.1} m, over D = {d_max:.1} m",
            inst.waypoint_ids[far - 1]
        );
        return Ok(fs);
    }
    if n == 0 {
        fs.uavs = Some(0);
        fs.proven = true;
        fs.why_not_fewer = "no waypoints".into();
        return Ok(fs);
    }
    let mst_why = if k0 > 1 {
        format!(
            "{} UAV(s) fly at most {} × {d_max:.1} m = {:.1} m, less than the minimum spanning tree over depot and \
             waypoints, {mst:.1} m, which any covering routes exceed",
            k0 - 1,
            k0 - 1,
            (k0 - 1) as f64 * d_max
        )
    } else {
        "one UAV is the fewest possible".into()
    };
    let bar = progress::Progress::spinner(true, "fleet sizing");
    let left =
        |c: &Clock| if c.left().is_finite() { format!("; at most {:.0} s left", c.left()) } else { String::new() };
    let mut outcome: BTreeMap<usize, String> = BTreeMap::new();

    // 1. The heuristic.
    let hs = SolverSettings { allow_empty_routes: true, ..settings.clone() };
    let mut longest_probe = 0.0f64;
    let mut failed: Vec<usize> = Vec::new();
    let probe = |k: usize, share: f64, longest: &mut f64| -> Option<Option<Vec<Route>>> {
        if clock.left() < longest.max(0.1) {
            return None;
        }
        bar.message(|| format!("{k} UAVs: heuristic{}", left(&clock)));
        let mut ik = inst.clone();
        ik.fleet.uavs = k;
        let mut p = heuristic_params(Objective::MinSum, &hs);
        p.stop_when_feasible = true;
        p.time_limit_s = clock.heuristic_cap(&hs, share);
        let t = Instant::now();
        let r = heuristic::run(&ik, &p).map(|h| to_routes(&ik, &h.routes, false));
        *longest = longest.max(t.elapsed().as_secs_f64());
        Some(r)
    };
    let mut best: Option<(usize, Vec<Route>, String)> = None;
    let mut lo = k0;
    let mut out_of_time = false;
    // (the fixed fleet after the one that always flies: probed first, a fleet too small took the
    // time that one needed, and the sizing found nothing)
    let mut firsts = vec![k0];
    if n > k0 {
        firsts.push(n);
    }
    for k in firsts {
        if k < lo {
            continue;
        }
        let share = if k == k0 { HEURISTIC_SHARE_PER_SIZE } else { 0.5 };
        match probe(k, share, &mut longest_probe) {
            None => {
                out_of_time = true;
                break;
            }
            Some(Some(r)) => {
                best = Some((r.len().max(k0), r, "heuristic".into()));
                break;
            }
            Some(None) => {
                failed.push(k);
                lo = lo.max(k + 1);
            }
        }
    }
    if let Some((mut h, mut routes, _)) = best.take() {
        // the fixed fleet first (half the time left), then the bisection's midpoints
        let mut next = hint.filter(|&m| m >= lo && m < h);
        while lo < h {
            let (mid, share) = match next.take() {
                Some(m) => (m, 0.5),
                None => {
                    // each probe gets its share of the probes left, and HiGHS one more
                    let probes_left = ((h - lo) as f64).log2().ceil().max(1.0);
                    ((lo + h) / 2, 1.0 / (probes_left + 1.0))
                }
            };
            match probe(mid, share, &mut longest_probe) {
                None => {
                    out_of_time = true;
                    break;
                }
                Some(Some(r)) => {
                    // fewer routes than a size the heuristic failed at is still a fleet
                    h = r.len().clamp(k0, mid);
                    routes = r;
                }
                Some(None) => {
                    failed.push(mid);
                    lo = mid + 1;
                }
            }
        }
        best = Some((h, routes, "heuristic".into()));
    }
    if let Some((h, _, _)) = &best {
        // a size the heuristic failed at but a fleet of fewer flies is feasible after all
        failed.retain(|&k| k < *h);
    }
    for &k in &failed {
        note(&mut outcome, k, "no solution (heuristic)");
    }

    // 2. HiGHS below the heuristic's fleet, downwards (or upwards from the MST bound without one).
    let highs_setup_s = HIGHS_SETUP_S_PER_WAYPOINT * n as f64;
    let setup_s = highs_setup_s;
    let highs = |k: usize, bar: &progress::Progress| -> Result<super::SolveResult> {
        bar.message(|| format!("{k} UAVs: HiGHS two-index model{}", left(&clock)));
        let mut ik = inst.clone();
        ik.fleet.uavs = k;
        let s = SolverSettings {
            formulation: Formulation::TwoIndex,
            warm_start: WarmStart::None,
            allow_empty_routes: true,
            precheck: false,
            // HiGHS's presolve runs past its time limit here: at 225 waypoints a solve given 1 s
            // took 2.0 s, given 2.5 s 6.0 s ("time limit reached in probing" after 4.8 s of
            // presolve); without it, 2.1 s and 2.7 s
            presolve: false,
            // its setup (which runs past a time limit) within the sizing's
            time_limit_s: (clock.left() - setup_s).max(0.1),
            ..settings.clone()
        };
        solve(&ik, Objective::MinSum, &s)
    };
    // the size below which every size is infeasible, with the reason
    let mut proof: Option<(usize, String)> = Some((k0, mst_why));
    let mut stopped_at: Option<(usize, String)> = None;
    let sizes: Vec<usize> = match &best {
        Some((h, _, _)) => (k0..*h).rev().collect(),
        None => (k0..=n).collect(),
    };
    let downwards = best.is_some();
    for k in sizes {
        if clock.left() < 0.1 {
            out_of_time = true;
            stopped_at = Some((k, "the sizing's time limit ran out".into()));
            break;
        }
        if clock.left() < highs_setup_s {
            out_of_time = true;
            stopped_at = Some((
                k,
                format!("less time left than HiGHS's setup takes at {n} waypoints (about {highs_setup_s:.1} s)"),
            ));
            break;
        }
        let r = match highs(k, &bar) {
            Ok(r) => r,
            Err(e) if best.is_some() => {
                note(&mut outcome, k, &format!("HiGHS failed: {e}"));
                stopped_at = Some((k, String::new()));
                break;
            }
            Err(e) => return Err(e),
        };
        if r.status.has_solution() {
            note(&mut outcome, k, &format!("feasible (HiGHS, {})", r.status));
            best = Some((k, r.routes, format!("HiGHS, {}", r.status)));
            if !downwards {
                break;
            }
        } else if r.status == SolveStatus::Infeasible {
            note(&mut outcome, k, "infeasible (HiGHS)");
            proof =
                Some((k + 1, format!("HiGHS proved {k} UAV(s) infeasible (two-index model, {d_max:.1} m per route)")));
            if downwards {
                break;
            }
        } else {
            note(&mut outcome, k, &format!("undecided (HiGHS, {})", r.status));
            if matches!(r.status, SolveStatus::TimeLimitNoIncumbent) {
                out_of_time = true;
            }
            if downwards {
                stopped_at = Some((k, String::new()));
                break;
            }
        }
    }
    let answer = best.as_ref().map(|b| b.0);
    // every size from the MST bound to the answer (or the last tried) accounted for
    let top = answer.or_else(|| outcome.keys().next_back().copied()).unwrap_or(k0);
    let floor = proof.as_ref().map_or(k0, |p| p.0);
    for k in k0..=top {
        let by_highs = outcome.get(&k).is_some_and(|o| o.contains("HiGHS"));
        if Some(k) == answer || by_highs {
            continue;
        }
        let tried = outcome.contains_key(&k);
        if k < floor {
            note(&mut outcome, k, "infeasible (fewer than a size HiGHS proved infeasible)");
        } else if let Some((s, why)) = &stopped_at
            && k <= *s
        {
            let why = if why.is_empty() { "HiGHS could not decide a larger size" } else { why };
            let why = why.strip_prefix("not tried: ").unwrap_or(why);
            note(&mut outcome, k, &format!("{}: {why}", if tried { "not tried by HiGHS" } else { "not tried" }));
        } else if !tried {
            note(&mut outcome, k, "not tried: the heuristic found no fleet at a larger size");
        }
    }
    if let Some((k, routes, how)) = best {
        note(&mut outcome, k, &format!("feasible ({how})"));
        fs.uavs = Some(k);
        fs.routes = routes;
        match &proof {
            Some((f, why)) if *f == k => {
                fs.proven = true;
                fs.why_not_fewer = why.clone();
            }
            _ => {
                fs.why_not_fewer = format!(
                    "{} UAV(s) not proven infeasible ({})",
                    k - 1,
                    outcome.get(&(k - 1)).map_or("not tried", |s| s.as_str())
                );
            }
        }
    } else {
        fs.why_not_fewer = match outcome.keys().next_back() {
            Some(&k) => format!("no fleet found; {k} UAV(s): {}", outcome[&k]),
            None => "no fleet found: the sizing's time limit ran out before a size was tried".into(),
        };
    }
    fs.timed_out = out_of_time;
    fs.attempts = outcome.into_iter().map(|(uavs, outcome)| FleetAttempt { uavs, outcome }).collect();
    Ok(fs)
}

/// Adds `what` to what is known of size `k`.
fn note(outcome: &mut BTreeMap<usize, String>, k: usize, what: &str) {
    let e = outcome.entry(k).or_default();
    if !e.is_empty() {
        e.push_str("; ");
    }
    e.push_str(what);
}
