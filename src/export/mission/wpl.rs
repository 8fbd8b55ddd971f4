//! Mission Planner / ArduPilot `QGC WPL 110` text: a header line, then one item per line of 12
//! tab-separated fields `seq current frame command p1 p2 p3 p4 lat lon alt autocontinue`. Line 0
//! is the home position (current = 1, frame 0, AMSL). The items match the `.plan` export; NaN
//! parameters are written as 0 (the text format has no null), which ArduPilot reads as "not set"
//! for these commands. The format has no comments: metadata goes to a JSON sidecar.

use super::qgc::signed_deg;
use super::{GeoWaypoint, Prepared, cmd};

/// The header line.
pub const HEADER: &str = "QGC WPL 110";

fn line(out: &mut String, seq: usize, current: u8, frame: u32, command: u32, p: [f64; 7]) {
    out.push_str(&format!(
        "{seq}\t{current}\t{frame}\t{command}\t{}\t{}\t{}\t{}\t{:.8}\t{:.8}\t{:.3}\t1\n",
        p[0], p[1], p[2], p[3], p[4], p[5], p[6]
    ));
}

/// The WPL text of one UAV.
pub(crate) fn text(p: &Prepared, wps: &[GeoWaypoint]) -> String {
    let mut out = format!("{HEADER}\n");
    let (h, d) = (p.home, p.depot);
    line(&mut out, 0, 1, cmd::FRAME_GLOBAL, cmd::NAV_WAYPOINT, [0.0, 0.0, 0.0, 0.0, h.lat, h.lon, h.amsl]);
    let mut seq = 1;
    line(&mut out, seq, 0, cmd::FRAME_GLOBAL, cmd::NAV_TAKEOFF, [0.0, 0.0, 0.0, 0.0, h.lat, h.lon, d.amsl]);
    for (k, w) in wps.iter().enumerate() {
        seq += 1;
        line(
            &mut out,
            seq,
            0,
            cmd::FRAME_GLOBAL,
            cmd::NAV_WAYPOINT,
            [0.0, 0.0, 0.0, 0.0, w.at.lat, w.at.lon, w.at.amsl],
        );
        if p.opts.gimbal {
            seq += 1;
            let yaw = (signed_deg(w.heading_true_deg) * 1e6).round() / 1e6;
            let pitch = (w.pitch_deg * 1e6).round() / 1e6;
            line(
                &mut out,
                seq,
                0,
                cmd::FRAME_MISSION,
                cmd::DO_GIMBAL_MANAGER_PITCHYAW,
                [pitch, yaw, 0.0, 0.0, cmd::GIMBAL_YAW_LOCK as f64, 0.0, 0.0],
            );
        }
        if p.opts.capture {
            seq += 1;
            line(
                &mut out,
                seq,
                0,
                cmd::FRAME_MISSION,
                cmd::IMAGE_START_CAPTURE,
                [0.0, 0.0, 1.0, (k + 1) as f64, 0.0, 0.0, 0.0],
            );
        }
    }
    seq += 1;
    line(&mut out, seq, 0, cmd::FRAME_MISSION, cmd::NAV_RETURN_TO_LAUNCH, [0.0; 7]);
    out
}

/// Checks WPL text against Mission Planner's loader: the `QGC WPL 110` header, then lines of
/// exactly 12 tab-separated fields, sequence numbers 0, 1, 2, … , integer current/frame/command/
/// autocontinue, numeric parameters, line 0 the home position with current = 1, and navigation
/// items with a latitude/longitude in range.
pub fn check_wpl(s: &str) -> Result<(), String> {
    let mut lines = s.lines();
    if lines.next() != Some(HEADER) {
        return Err(format!("first line must be `{HEADER}`"));
    }
    let mut n = 0;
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
            if !x.is_finite() {
                return Err(format!("line {}: field {} is not finite", k + 1, j + 5));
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
    }
    if n < 2 {
        return Err("no mission items after the home line".into());
    }
    Ok(())
}
