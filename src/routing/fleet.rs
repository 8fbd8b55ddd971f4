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

/// Finds the fewest UAVs for which `inst` is feasible: starts from the MST bound ⌈MST / D⌉ (which
/// shows that one fewer cannot do), tries the heuristic (stopping at its first solution within D)
/// and then the two-index model in HiGHS for each size upwards. A HiGHS infeasibility proof for k
/// UAVs is the bound for k + 1. `settings.time_limit_s` is the wall clock of the whole sizing:
/// when it runs out, the sizes left are not tried (`uavs` is `None` unless one was found, and
/// `proven` is false). The instance's own `fleet.uavs` is ignored.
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
    let mut proven = true;
    // the sizes to try are not known in advance: a spinner, with the sizing's time left as the ETA
    let bar = progress::Progress::spinner(true, "fleet sizing");
    let left =
        |c: &Clock| if c.left().is_finite() { format!("; at most {:.0} s left", c.left()) } else { String::new() };
    for k in k0..=n {
        bar.message(|| format!("{k} UAVs: heuristic{}", left(&clock)));
        if clock.left() < 0.1 {
            fs.attempts.push(FleetAttempt { uavs: k, outcome: "not tried (the sizing's time limit ran out)".into() });
            fs.why_not_fewer = format!("{k} UAV(s) not tried within the time limit");
            fs.proven = false;
            fs.timed_out = true;
            return Ok(fs);
        }
        let mut ik = inst.clone();
        ik.fleet.uavs = k;
        let s = SolverSettings { allow_empty_routes: true, ..settings.clone() };
        let mut p = heuristic_params(Objective::MinSum, &s);
        p.stop_when_feasible = true;
        p.time_limit_s = clock.heuristic_cap(&s, 0.5);
        if let Some(h) = heuristic::run(&ik, &p) {
            fs.attempts.push(FleetAttempt { uavs: k, outcome: "feasible (heuristic)".into() });
            fs.uavs = Some(k);
            fs.proven = proven;
            fs.routes = to_routes(&ik, &h.routes, false);
            return Ok(fs);
        }
        bar.message(|| format!("{k} UAVs: HiGHS two-index model{}", left(&clock)));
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
            fs.attempts.push(FleetAttempt { uavs: k, outcome: format!("feasible (HiGHS, {})", r.status) });
            fs.uavs = Some(k);
            fs.proven = proven;
            fs.routes = r.routes;
            return Ok(fs);
        }
        if r.status == SolveStatus::Infeasible {
            fs.attempts.push(FleetAttempt { uavs: k, outcome: "infeasible (HiGHS)".into() });
            fs.why_not_fewer = format!("HiGHS proved {k} UAV(s) infeasible (two-index model, {d_max:.1} m per route)");
        } else {
            fs.attempts.push(FleetAttempt { uavs: k, outcome: format!("undecided ({})", r.status) });
            fs.why_not_fewer = format!("{k} UAV(s) undecided within the time limit ({})", r.status);
            proven = false;
        }
    }
    Ok(fs)
}
