//! [`fleet_size`]: the fewest UAVs that can fly an instance, from the MST bound upwards.

use serde::Serialize;

use super::solve::{Clock, heuristic_params, to_routes};
use super::{
    Formulation, Instance, Objective, Route, SolveStatus, SolverSettings, WarmStart, bounds, heuristic, progress,
    solve, tol,
};
use crate::Result;

/// One fleet size tried by [`fleet_size`].
#[derive(Debug, Clone, Serialize)]
pub struct FleetAttempt {
    pub uavs: usize,
    /// "feasible (heuristic)", "feasible (HiGHS …)", "infeasible (HiGHS)", "undecided (…)".
    pub outcome: String,
}

/// The fewest UAVs that can fly the instance.
#[derive(Debug, Clone, Serialize)]
pub struct FleetSizing {
    /// The fewest UAVs found feasible (`None`: no fleet size can do, or none found).
    pub uavs: Option<usize>,
    /// Whether one fewer is proven infeasible.
    pub proven: bool,
    /// Why one fewer UAV cannot do (the MST bound ⌈MST / D⌉, or HiGHS's infeasibility proof).
    pub why_not_fewer: String,
    /// The MST bound on the fleet: ⌈MST / D⌉.
    pub mst_bound_uavs: usize,
    pub mst_m: f64,
    /// A feasible solution (min-sum) with `uavs` UAVs.
    pub routes: Vec<Route>,
    pub attempts: Vec<FleetAttempt>,
    /// The sizing's time limit ran out before a feasible size was found or all sizes were tried.
    pub timed_out: bool,
}

/// Share of the sizing's time left that the heuristic may take on the MST bound's fleet size, and
/// on one UAV per waypoint (a safety net: its budget is its iterations, and it stops at its first
/// solution within D).
const HEURISTIC_SHARE_PER_SIZE: f64 = 0.3;

/// Finds the fewest UAVs for which `inst` is feasible: starts from the MST bound ⌈MST / D⌉ (which
/// shows that one fewer cannot do), tries the heuristic upwards (stopping at its first solution
/// within D, each size with a share of the time left) and then the two-index model in HiGHS on
/// each size below the heuristic's, upwards. A HiGHS infeasibility proof for k UAVs is the bound
/// for k + 1. `settings.time_limit_s` is the wall clock of the whole sizing: when it runs out, or
/// HiGHS cannot decide a size, the heuristic's fleet is the answer, unproven (`proven` false);
/// without one, `uavs` is `None` and `timed_out` says whether time ran out. The instance's own
/// `fleet.uavs` is ignored.
pub fn fleet_size(inst: &Instance, settings: &SolverSettings) -> Result<FleetSizing> {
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
    fs.why_not_fewer = if k0 > 1 {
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
    // Two passes, so that a sizing whose time runs out still has a fleet when the heuristic found
    // one: first the heuristic (it stops at its first solution within D, so a size that is easy
    // takes little), which finds the fewest UAVs it can fly; then HiGHS on each size below that,
    // upwards, to prove it infeasible or find it feasible. The first size HiGHS cannot decide ends
    // the sizing with the heuristic's fleet, unproven. (Trying each size upwards with both, as
    // before, spent a short sizing on the MST bound's size and ended with no fleet at all.)
    let bar = progress::Progress::spinner(true, "fleet sizing");
    let left =
        |c: &Clock| if c.left().is_finite() { format!("; at most {:.0} s left", c.left()) } else { String::new() };
    let hs = SolverSettings { allow_empty_routes: true, ..settings.clone() };
    let mut heuristic_fleet: Option<(usize, Vec<Route>)> = None;
    let mut heuristic_tried = Vec::new();
    // the heuristic at k UAVs (empty routes allowed): the routes it flies, if within D
    let probe = |k: usize, share: f64| -> Option<Vec<Route>> {
        bar.message(|| format!("{k} UAVs: heuristic{}", left(&clock)));
        let mut ik = inst.clone();
        ik.fleet.uavs = k;
        let mut p = heuristic_params(Objective::MinSum, &hs);
        p.stop_when_feasible = true;
        p.time_limit_s = clock.heuristic_cap(&hs, share);
        heuristic::run(&ik, &p).map(|h| to_routes(&ik, &h.routes, false))
    };
    // the MST bound first (often enough, and then proven), then one UAV per waypoint at most
    // (always within D here: every round trip is), which gives the routes a search narrows down:
    // a bisection between the sizes the heuristic failed and the fewest routes it flew
    let mut lo = k0;
    let mut hi = None;
    for k in [k0, n] {
        if clock.left() < 0.1 || hi.is_some() || k < lo {
            break;
        }
        match probe(k, HEURISTIC_SHARE_PER_SIZE) {
            Some(r) => hi = Some((r.len().max(k0), r)),
            None if k == k0 => {
                heuristic_tried.push(k);
                lo = k0 + 1;
            }
            None => {}
        }
    }
    if let Some((mut h, mut routes)) = hi {
        while lo < h && clock.left() >= 0.1 {
            let mid = (lo + h) / 2;
            // each probe gets its share of the probes left, and HiGHS one more
            let probes_left = ((h - lo) as f64).log2().ceil().max(1.0);
            match probe(mid, 1.0 / (probes_left + 1.0)) {
                Some(r) => {
                    // fewer routes than a size the heuristic failed at is still a fleet
                    h = r.len().clamp(k0, mid);
                    routes = r;
                }
                None => {
                    heuristic_tried.push(mid);
                    lo = mid + 1;
                }
            }
        }
        heuristic_fleet = Some((h, routes));
    }
    let top = heuristic_fleet.as_ref().map_or(n, |(k, _)| *k - 1);
    let mut proven = true;
    for k in k0..=top {
        let tried = if heuristic_tried.contains(&k) { "no solution (heuristic); " } else { "" };
        if clock.left() < 0.1 {
            fs.attempts.push(FleetAttempt {
                uavs: k,
                outcome: format!("{tried}not tried by HiGHS (the sizing's time limit ran out)"),
            });
            fs.why_not_fewer = format!("{k} UAV(s) not decided within the time limit");
            fs.timed_out = heuristic_fleet.is_none();
            proven = false;
            break;
        }
        bar.message(|| format!("{k} UAVs: HiGHS two-index model{}", left(&clock)));
        let mut ik = inst.clone();
        ik.fleet.uavs = k;
        let s = SolverSettings {
            formulation: Formulation::TwoIndex,
            warm_start: WarmStart::None,
            allow_empty_routes: true,
            precheck: false,
            time_limit_s: clock.left().max(0.1),
            ..settings.clone()
        };
        let r = solve(&ik, Objective::MinSum, &s)?;
        if r.status.has_solution() {
            fs.attempts.push(FleetAttempt { uavs: k, outcome: format!("{tried}feasible (HiGHS, {})", r.status) });
            fs.uavs = Some(k);
            fs.proven = proven;
            fs.routes = r.routes;
            return Ok(fs);
        }
        if r.status == SolveStatus::Infeasible {
            fs.attempts.push(FleetAttempt { uavs: k, outcome: format!("{tried}infeasible (HiGHS)") });
            fs.why_not_fewer = format!("HiGHS proved {k} UAV(s) infeasible (two-index model, {d_max:.1} m per route)");
        } else {
            fs.attempts.push(FleetAttempt { uavs: k, outcome: format!("{tried}undecided ({})", r.status) });
            fs.why_not_fewer = format!("{k} UAV(s) undecided within the time limit ({})", r.status);
            proven = false;
            if heuristic_fleet.is_some() {
                // a larger size below the heuristic's is no more decidable in less time: the
                // heuristic's fleet stands
                break;
            }
        }
    }
    for &k in &heuristic_tried {
        if !fs.attempts.iter().any(|a| a.uavs == k) {
            fs.attempts.push(FleetAttempt { uavs: k, outcome: "no solution (heuristic); not tried by HiGHS".into() });
        }
    }
    if let Some((h, _)) = &heuristic_fleet {
        for k in k0..*h {
            if !fs.attempts.iter().any(|a| a.uavs == k) {
                fs.attempts.push(FleetAttempt {
                    uavs: k,
                    outcome: "not tried (the heuristic found none at a larger size)".into(),
                });
            }
        }
    }
    fs.attempts.sort_by_key(|a| a.uavs);
    if let Some((k, routes)) = heuristic_fleet {
        fs.attempts.push(FleetAttempt { uavs: k, outcome: "feasible (heuristic)".into() });
        fs.uavs = Some(k);
        fs.proven = proven;
        fs.routes = routes;
        return Ok(fs);
    }
    Ok(fs)
}
