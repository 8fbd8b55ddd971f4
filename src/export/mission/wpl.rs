//! Mission Planner / ArduPilot `QGC WPL 110` text: a header line, then one item per line of 12
//! tab-separated fields `seq current frame command p1 p2 p3 p4 lat lon alt autocontinue`. Line 0
//! is the home position (current = 1, frame 0, AMSL). The items are those of the `.plan` export
//! (`mission_items`). The format has no comments: metadata goes to a JSON sidecar.
//!
//! Unset parameters. The text has no null. The yaw (param4) of NAV_TAKEOFF and NAV_WAYPOINT is
//! written `NaN` when unset: MAVLink reads a NaN yaw as "keep the current heading / yaw mode",
//! while 0 would mean "face north". `NaN` is the spelling Mission Planner itself writes and reads
//! (.NET's invariant-culture number format), and QGroundControl's and MAVProxy's readers accept
//! it too. Every other unset parameter is written 0: for the commands used here ArduPilot reads 0
//! as "not set", and it stores some of them (capture counts, gimbal rates) in fields where a NaN
//! has no defined value.

use super::{GeoWaypoint, Item, Prepared, check_items, cmd};

/// The header line.
pub const HEADER: &str = "QGC WPL 110";

/// Whether an unset parameter `index` (0-based) of `command` is written as NaN rather than 0.
fn unset_is_nan(command: u32, index: usize) -> bool {
    index == 3 && matches!(command, cmd::NAV_TAKEOFF | cmd::NAV_WAYPOINT)
}

/// A parameter p1–p4 as text: NaN as `NaN`, else rounded to 1e-6.
fn param(v: f64) -> String {
    if v.is_nan() { "NaN".to_string() } else { format!("{}", (v * 1e6).round() / 1e6) }
}

fn line(out: &mut String, seq: usize, current: u8, it: &Item) {
    let p: Vec<f64> = it
        .params
        .iter()
        .enumerate()
        .map(|(i, v)| v.unwrap_or(if unset_is_nan(it.command, i) { f64::NAN } else { 0.0 }))
        .collect();
    out.push_str(&format!(
        "{seq}\t{current}\t{}\t{}\t{}\t{}\t{}\t{}\t{:.8}\t{:.8}\t{:.3}\t1\n",
        it.frame,
        it.command,
        param(p[0]),
        param(p[1]),
        param(p[2]),
        param(p[3]),
        p[4],
        p[5],
        p[6]
    ));
}

/// The WPL text of one UAV.
pub(crate) fn text(p: &Prepared, wps: &[GeoWaypoint]) -> String {
    let mut out = format!("{HEADER}\n");
    let h = p.home;
    let home = Item {
        command: cmd::NAV_WAYPOINT,
        frame: cmd::FRAME_GLOBAL,
        params: [Some(0.0), Some(0.0), Some(0.0), Some(0.0), Some(h.lat), Some(h.lon), Some(h.amsl)],
    };
    line(&mut out, 0, 1, &home);
    for (k, it) in super::mission_items(p, wps).iter().enumerate() {
        line(&mut out, k + 1, 0, it);
    }
    out
}

/// Checks WPL text against Mission Planner's loader: the `QGC WPL 110` header, then lines of
/// exactly 12 tab-separated fields, sequence numbers 0, 1, 2, … , integer current/frame/command/
/// autocontinue, numeric parameters, line 0 the home position with current = 1, and navigation
/// items with a latitude/longitude in range. Parameters are finite except the yaw (p4) of
/// NAV_TAKEOFF and NAV_WAYPOINT, which may be `NaN` ("unchanged"). Then, on the items after home,
/// what terraplan's missions need to be flown as planned (`check_items`): the
/// DO_CHANGE_SPEED after take-off, gimbal commands with PITCH_LOCK and YAW_LOCK, and each capture
/// after its waypoint's gimbal command and NAV_DELAY.
pub fn check_wpl(s: &str) -> Result<(), String> {
    let mut lines = s.lines();
    if lines.next() != Some(HEADER) {
        return Err(format!("first line must be `{HEADER}`"));
    }
    let mut n = 0;
    let mut seq = Vec::new();
    for (k, l) in lines.enumerate() {
        let f: Vec<&str> = l.split('\t').collect();
        if f.len() != 12 {
            return Err(format!("line {}: {} tab-separated fields, 12 are required", k + 1, f.len()));
        }
        let int = |i: usize| {
            f[i].parse::<u64>().map_err(|_| format!("line {}: field {} `{}` is not an integer", k + 1, i + 1, f[i]))
        };
        if int(0)? != k as u64 {
            return Err(format!("line {}: sequence number {} should be {k}", k + 1, f[0]));
        }
        let (current, _frame, command, auto) = (int(1)?, int(2)?, int(3)?, int(11)?);
        if current > 1 || auto > 1 {
            return Err(format!("line {}: current and autocontinue must be 0 or 1", k + 1));
        }
        let mut v = [0.0; 7];
        for (j, x) in v.iter_mut().enumerate() {
            *x = f[4 + j]
                .parse::<f64>()
                .map_err(|_| format!("line {}: field {} `{}` is not a number", k + 1, j + 5, f[4 + j]))?;
            let nan_ok = k > 0 && x.is_nan() && command <= u32::MAX as u64 && unset_is_nan(command as u32, j);
            if !x.is_finite() && !nan_ok {
                return Err(format!("line {}: field {} `{}` is not finite", k + 1, j + 5, f[4 + j]));
            }
        }
        if k == 0 && (current != 1 || command != cmd::NAV_WAYPOINT as u64) {
            return Err("line 1 (seq 0) must be the home position: current 1, command 16".into());
        }
        if matches!(command as u32, cmd::NAV_WAYPOINT | cmd::NAV_TAKEOFF)
            && !(v[4].abs() <= 90.0 && v[5].abs() <= 180.0 && (v[4], v[5]) != (0.0, 0.0))
        {
            return Err(format!("line {}: ({}, {}) is not a usable latitude/longitude", k + 1, v[4], v[5]));
        }
        n += 1;
        if k > 0 {
            seq.push((command, v));
        }
    }
    if n < 2 {
        return Err("no mission items after the home line".into());
    }
    // Item j of `seq` is sequence number j + 1, on line j + 2 counting from the home line as 1.
    check_items(&seq).map_err(|(j, m)| format!("line {} (seq {}): {m}", j + 2, j + 1))
}
