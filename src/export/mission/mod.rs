//! Ground-station exports of planned routes, one file per UAV:
//! - [`ExportFormat::Qgc`]: QGroundControl `.plan` JSON;
//! - [`ExportFormat::Wpl`]: Mission Planner `QGC WPL 110` text, the same items, with a JSON
//!   sidecar carrying the metadata the text format has no room for;
//! - [`ExportFormat::Kml`] and [`ExportFormat::GeoJson`]: cells (polygons) and routes
//!   (line strings, waypoints as points) for viewing, per UAV plus one overview of all UAVs. The
//!   KML validates against OGC's `ogckml22.xsd` (tested with xmllint).
//!
//! Mission items (`.plan` and WPL alike, built once by `mission_items`):
//! 1. NAV_TAKEOFF (22) at the take-off point, climbing to the depot's AMSL altitude; yaw NaN
//!    (keep the current heading).
//! 2. DO_CHANGE_SPEED (178): speed type 1 (ground speed), the planned cruise speed, throttle −1
//!    (unchanged). Without it the vehicle flies its own default (PX4's mission default is
//!    5 m/s; `cruiseSpeed` in a `.plan` only feeds QGroundControl's time estimate), and the
//!    routes, planned at `fleet.speed_mps` against the endurance, would not be flown as planned.
//! 3. Per waypoint, in this order:
//!    - NAV_WAYPOINT (16, MAV_FRAME_GLOBAL: altitude AMSL), param1 = [`ExportOptions::hold_s`]
//!      (the vehicle stops and holds), param4 yaw NaN (`null` in `.plan`, `NaN` in WPL: "keep
//!      the yaw mode", never 0, which means "face north");
//!    - DO_GIMBAL_MANAGER_PITCHYAW (1000): pitch and true-north yaw with
//!      [`cmd::GIMBAL_LOCK_FLAGS`] = ROLL_LOCK | PITCH_LOCK | YAW_LOCK (4 + 8 + 16 = 28), see there;
//!    - NAV_DELAY (93), param1 = [`ExportOptions::gimbal_settle_s`]: the vehicle keeps holding
//!      while the gimbal settles;
//!    - IMAGE_START_CAPTURE (2000): one image, sequence number counting from 1.
//! 4. NAV_RETURN_TO_LAUNCH (20).
//!
//! Why a NAV_DELAY and not only the hold time: PX4 runs mission items strictly in turn (the
//! NAV_WAYPOINT completes after arrival and its hold, then the gimbal command, then the delay,
//! then the capture), but ArduPilot starts the DO items that follow a NAV item as soon as that
//! NAV item *starts*: a capture placed right after the NAV_WAYPOINT would fire while the vehicle
//! is still flying to it. With the NAV_DELAY in between, ArduPilot points the gimbal during the
//! leg, holds `hold_s` at the waypoint, and fires the capture when the NAV_DELAY starts; PX4 holds
//! `hold_s`, points the gimbal, waits `gimbal_settle_s` and fires. Either way the capture comes
//! with the vehicle holding and the gimbal settled. Each waypoint so costs about
//! `hold_s + gimbal_settle_s` of flight time that the routing's distance bound does not count.
//!
//! Gimbal command choice. DO_GIMBAL_MANAGER_PITCHYAW is written for both firmwares. PX4 reads the
//! lock flags per axis (absolute, horizon/north-referenced angles where set, vehicle-relative
//! where not). ArduPilot (4.3 and later) runs it in missions, takes the yaw as earth-frame when
//! YAW_LOCK is set and always stabilises pitch and roll to the horizon. The older DO_MOUNT_CONTROL
//! (205), deprecated in MAVLink's common.xml, is *not* the better choice for ArduPilot: Copter's
//! mission handler passes its yaw as vehicle-relative (body frame), so a true-north heading would
//! be turned by the vehicle's own heading.
//!
//! Heights. Local heights are in the terrain's vertical datum ([`GeoRef::vertical_datum`]).
//! SRTM heights are orthometric above the EGM96 geoid, which is what "AMSL" means to
//! QGroundControl, PX4 and ArduPilot (MAV_FRAME_GLOBAL), so `.plan` and WPL altitudes are EGM96
//! heights. KML `absolute` altitudes are above sea level in Google Earth (which uses EGM96), so
//! KML carries the same AMSL heights. GeoJSON (RFC 7946) positions carry heights above the WGS 84
//! ellipsoid: h = H + N with the EGM96 undulation N (about −35 m at San Diego). Every file says
//! which in a `terraplan` metadata block (JSON), the document description (KML) or the sidecar.
//!
//! Headings. Waypoint headings are grid headings (clockwise from local +y); they are turned into
//! true headings with the local grid convergence before export.
//!
//! Saved runs. [`export_saved_run`] (behind `terraplan export` and the `[export]` formats of a
//! run) reads the routes from `routes_<variant>.json` and the waypoints from `mission.json`,
//! validates the one against the other and writes nothing unless everything is valid.

mod geojson;
mod kml;
mod qgc;
mod saved;
mod wpl;

use std::path::{Path, PathBuf};
use std::str::FromStr;

use serde::{Deserialize, Serialize};

pub use qgc::check_qgc_plan;
pub use saved::{SavedVariant, export_saved_run, load_saved_variants, saved_options};
pub use wpl::check_wpl;

use crate::export::geo::GeoRef;
use crate::mission::waypoints::Waypoint;
use crate::terrain::Rect;
use crate::{Error, Result};

/// One UAV's route: its waypoints in flying order (the depot is implied at both ends).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct MissionRoute {
    /// UAV index (as in the routing result); files are named `uav{uav}.*`.
    pub uav: usize,
    pub waypoints: Vec<Waypoint>,
    /// Points flown between the waypoints, without a capture (ENU metres): `vias[k]` before
    /// waypoint k, `vias[n]` on the way back to the depot. Empty: every leg straight. They come
    /// from the clearance check (legs raised over the terrain, detours around unknown ground).
    #[serde(default)]
    pub vias: Vec<Vec<[f64; 3]>>,
}

/// Export formats.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ExportFormat {
    Qgc,
    Wpl,
    Kml,
    GeoJson,
}

impl ExportFormat {
    pub const ALL: [ExportFormat; 4] = [ExportFormat::Qgc, ExportFormat::Wpl, ExportFormat::Kml, ExportFormat::GeoJson];
    pub fn as_str(&self) -> &'static str {
        match self {
            ExportFormat::Qgc => "qgc",
            ExportFormat::Wpl => "wpl",
            ExportFormat::Kml => "kml",
            ExportFormat::GeoJson => "geojson",
        }
    }
    /// File extension of the per-UAV files.
    pub fn extension(&self) -> &'static str {
        match self {
            ExportFormat::Qgc => "plan",
            ExportFormat::Wpl => "waypoints",
            ExportFormat::Kml => "kml",
            ExportFormat::GeoJson => "geojson",
        }
    }
}

/// A ground-station mission (`.plan`, WPL) of a terrain file without a CRS is refused: its routes
/// have no place on the globe, and these formats have no room for the warning the KML and
/// GeoJSON carry, so a ground station would show and fly them at the placeholder 1° N 1° E.
/// `key` names the setting (`export.formats`, `--format`); `file` the terrain file.
pub fn refuse_unreferenced_mission(fmt: ExportFormat, key: &str, file: &std::path::Path) -> Result<()> {
    if matches!(fmt, ExportFormat::Qgc | ExportFormat::Wpl) {
        return Err(Error::input(
            key,
            format!(
                "{fmt}: {} has no CRS, so its routes have no place on the globe, and a .{} file would put them at the \
                 placeholder 1° N 1° E for a ground station to fly; give the file's CRS as terrain.read.crs (e.g. \
                 \"EPSG:32611\") and run again. kml and geojson are written for viewing, marked not georeferenced",
                file.display(),
                fmt.extension()
            ),
        ));
    }
    Ok(())
}

impl std::fmt::Display for ExportFormat {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

impl FromStr for ExportFormat {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        match s.trim().to_ascii_lowercase().as_str() {
            "qgc" | "plan" => Ok(ExportFormat::Qgc),
            "wpl" | "waypoints" | "mission-planner" => Ok(ExportFormat::Wpl),
            "kml" => Ok(ExportFormat::Kml),
            "geojson" | "json" => Ok(ExportFormat::GeoJson),
            _ => Err(Error::input("export format", format!("`{s}`; expected qgc, wpl, kml or geojson"))),
        }
    }
}

/// Autopilot family written into `.plan` files (MAV_AUTOPILOT).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Firmware {
    /// MAV_AUTOPILOT_PX4 = 12.
    Px4,
    /// MAV_AUTOPILOT_ARDUPILOTMEGA = 3.
    ArduPilot,
}

impl Firmware {
    pub fn mav_autopilot(&self) -> u32 {
        match self {
            Firmware::Px4 => 12,
            Firmware::ArduPilot => 3,
        }
    }
}

/// The cruise speed written when neither the options nor the run give one (the paper's 8 m/s).
pub const DEFAULT_CRUISE_SPEED_MPS: f64 = 8.0;

/// Valid range of [`ExportOptions::hold_s`] and [`ExportOptions::gimbal_settle_s`], seconds.
pub const DWELL_RANGE_S: (f64, f64) = (0.0, 60.0);

/// Export settings; `ExportOptions::default()` is what [`export_mission`] uses.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ExportOptions {
    pub firmware: Firmware,
    /// MAV_TYPE of the vehicle (2 = quadrotor).
    pub vehicle_type: u32,
    /// Cruise speed, m/s: the DO_CHANGE_SPEED at the start of the mission and the plan's
    /// `cruiseSpeed`. Absent (the default): the run's planned `fleet.speed_mps` for saved runs
    /// ([`export_saved_run`]), else [`DEFAULT_CRUISE_SPEED_MPS`]. A value other than the planned
    /// speed flies the routes at another speed than the endurance bound assumed.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub cruise_speed_mps: Option<f64>,
    /// The plan's `hoverSpeed` (QGroundControl's time estimate for multirotors), m/s; absent:
    /// the cruise speed.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub hover_speed_mps: Option<f64>,
    /// Add a MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW per waypoint.
    pub gimbal: bool,
    /// Add a MAV_CMD_IMAGE_START_CAPTURE (one image) per waypoint.
    pub capture: bool,
    /// Hold time at each waypoint before the capture (NAV_WAYPOINT param1), seconds, in
    /// [`DWELL_RANGE_S`]; default 2. ArduPilot keeps whole seconds only, so for
    /// `firmware = "ardupilot"` it is rounded up.
    pub hold_s: f64,
    /// Time for the gimbal to settle after its command, before the capture (the NAV_DELAY),
    /// seconds, in [`DWELL_RANGE_S`]; default 2 (a 180° yaw slew at 90°/s).
    pub gimbal_settle_s: f64,
}

impl Default for ExportOptions {
    fn default() -> Self {
        ExportOptions {
            firmware: Firmware::Px4,
            vehicle_type: 2,
            cruise_speed_mps: None,
            hover_speed_mps: None,
            gimbal: true,
            capture: true,
            hold_s: 2.0,
            gimbal_settle_s: 2.0,
        }
    }
}

impl ExportOptions {
    /// Checks every value; errors name the key (`export.options.<key>`) and the valid range.
    pub fn validate(&self) -> Result<()> {
        for (k, v) in [
            ("export.options.cruise_speed_mps", self.cruise_speed_mps),
            ("export.options.hover_speed_mps", self.hover_speed_mps),
        ] {
            if let Some(v) = v
                && !(v > 0.0 && v.is_finite())
            {
                return Err(Error::input(k, format!("{v} m/s; must be a positive, finite speed")));
            }
        }
        let (lo, hi) = DWELL_RANGE_S;
        for (k, v) in [("export.options.hold_s", self.hold_s), ("export.options.gimbal_settle_s", self.gimbal_settle_s)]
        {
            if !(lo..=hi).contains(&v) {
                return Err(Error::input(k, format!("{v} s; must be within [{lo}, {hi}] s")));
            }
        }
        Ok(())
    }
    /// The cruise speed written: the option, else [`DEFAULT_CRUISE_SPEED_MPS`].
    pub fn cruise_speed(&self) -> f64 {
        self.cruise_speed_mps.unwrap_or(DEFAULT_CRUISE_SPEED_MPS)
    }
    /// The hover speed written: the option, else the cruise speed.
    pub fn hover_speed(&self) -> f64 {
        self.hover_speed_mps.unwrap_or_else(|| self.cruise_speed())
    }
    /// NAV_WAYPOINT param1: `hold_s`, rounded up to whole seconds for ArduPilot.
    pub fn nav_hold_s(&self) -> f64 {
        match self.firmware {
            Firmware::Px4 => self.hold_s,
            Firmware::ArduPilot => self.hold_s.ceil(),
        }
    }

    /// Seconds the vehicle spends at each imaging waypoint as exported: the hold, then (with a
    /// capture) the gimbal's settling delay. The flown endurance model charges this to every
    /// waypoint, so the routes fit the battery as they will be flown.
    pub fn time_at_waypoint_s(&self) -> f64 {
        self.nav_hold_s() + if self.capture { self.gimbal_settle_s } else { 0.0 }
    }
}

/// MAVLink command ids and flags used (MAVLink `common.xml`).
pub mod cmd {
    pub const NAV_WAYPOINT: u32 = 16;
    pub const NAV_RETURN_TO_LAUNCH: u32 = 20;
    pub const NAV_TAKEOFF: u32 = 22;
    pub const NAV_DELAY: u32 = 93;
    pub const DO_CHANGE_SPEED: u32 = 178;
    pub const DO_GIMBAL_MANAGER_PITCHYAW: u32 = 1000;
    pub const IMAGE_START_CAPTURE: u32 = 2000;
    /// MAV_FRAME_GLOBAL: altitude above mean sea level.
    pub const FRAME_GLOBAL: u32 = 0;
    /// MAV_FRAME_MISSION: a command without a position.
    pub const FRAME_MISSION: u32 = 2;
    /// DO_CHANGE_SPEED param1: speed type 1 = ground speed (0 = airspeed).
    pub const SPEED_TYPE_GROUND: u32 = 1;
    /// GIMBAL_MANAGER_FLAGS_RETRACT: retract the gimbal (overrides the angles; never written).
    pub const GIMBAL_RETRACT: u32 = 1;
    /// GIMBAL_MANAGER_FLAGS_NEUTRAL: neutral position (overrides the angles; never written).
    pub const GIMBAL_NEUTRAL: u32 = 2;
    /// GIMBAL_MANAGER_FLAGS_ROLL_LOCK: roll relative to the horizon, not to the vehicle.
    pub const GIMBAL_ROLL_LOCK: u32 = 4;
    /// GIMBAL_MANAGER_FLAGS_PITCH_LOCK: pitch relative to the horizon, not to the vehicle.
    pub const GIMBAL_PITCH_LOCK: u32 = 8;
    /// GIMBAL_MANAGER_FLAGS_YAW_LOCK: yaw relative to north, not to the vehicle.
    pub const GIMBAL_YAW_LOCK: u32 = 16;
    /// The flags written with every gimbal command: 28. The planned pitch is an angle below the
    /// horizon and the yaw a true heading, so both must be earth-referenced: without PITCH_LOCK
    /// PX4 applies the pitch relative to the vehicle body (which tilts as it brakes and holds
    /// against wind), without YAW_LOCK the yaw is taken relative to the vehicle's heading.
    /// ROLL_LOCK keeps the image level (roll 0 to the horizon) on 3-axis gimbals; a 2-axis
    /// gimbal has no roll axis and ignores it. ArduPilot reads only YAW_LOCK and always
    /// stabilises pitch and roll to the horizon, so the flags agree with it too.
    pub const GIMBAL_LOCK_FLAGS: u32 = GIMBAL_ROLL_LOCK | GIMBAL_PITCH_LOCK | GIMBAL_YAW_LOCK;
}

/// One mission item as both writers emit it: `None` is a parameter left unset (`null` in a
/// `.plan`; in WPL `NaN` where MAVLink gives NaN a meaning, else 0, see the `wpl` module).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Item {
    pub command: u32,
    pub frame: u32,
    pub params: [Option<f64>; 7],
}

/// Yaw in (−180, 180].
pub(crate) fn signed_deg(a: f64) -> f64 {
    let a = a.rem_euclid(360.0);
    if a > 180.0 { a - 360.0 } else { a }
}

/// The mission items of one UAV, home excluded (see the module documentation for the order).
pub(crate) fn mission_items(p: &Prepared, wps: &[GeoWaypoint]) -> Vec<Item> {
    let o = &p.opts;
    let (h, d) = (p.home, p.depot);
    let it = |command, frame, params| Item { command, frame, params };
    let mut items = vec![
        it(cmd::NAV_TAKEOFF, cmd::FRAME_GLOBAL, [Some(0.0), None, None, None, Some(h.lat), Some(h.lon), Some(d.amsl)]),
        it(
            cmd::DO_CHANGE_SPEED,
            cmd::FRAME_MISSION,
            [
                Some(cmd::SPEED_TYPE_GROUND as f64),
                Some(o.cruise_speed()),
                Some(-1.0),
                Some(0.0),
                Some(0.0),
                Some(0.0),
                Some(0.0),
            ],
        ),
    ];
    let mut captures = 0;
    for w in wps {
        let a = w.at;
        if w.transit {
            items.push(it(
                cmd::NAV_WAYPOINT,
                cmd::FRAME_GLOBAL,
                [Some(0.0), Some(0.0), Some(0.0), None, Some(a.lat), Some(a.lon), Some(a.amsl)],
            ));
            continue;
        }
        captures += 1;
        items.push(it(
            cmd::NAV_WAYPOINT,
            cmd::FRAME_GLOBAL,
            [Some(o.nav_hold_s()), Some(0.0), Some(0.0), None, Some(a.lat), Some(a.lon), Some(a.amsl)],
        ));
        if o.gimbal {
            items.push(it(
                cmd::DO_GIMBAL_MANAGER_PITCHYAW,
                cmd::FRAME_MISSION,
                [
                    Some(w.pitch_deg),
                    Some(signed_deg(w.heading_true_deg)),
                    None,
                    None,
                    Some(cmd::GIMBAL_LOCK_FLAGS as f64),
                    Some(0.0),
                    Some(0.0),
                ],
            ));
        }
        if o.capture {
            items.push(it(
                cmd::NAV_DELAY,
                cmd::FRAME_MISSION,
                [Some(o.gimbal_settle_s), Some(-1.0), Some(-1.0), Some(-1.0), Some(0.0), Some(0.0), Some(0.0)],
            ));
            items.push(it(
                cmd::IMAGE_START_CAPTURE,
                cmd::FRAME_MISSION,
                [Some(0.0), Some(0.0), Some(1.0), Some(captures as f64), None, None, None],
            ));
        }
    }
    if !wps.is_empty() {
        // Back over the depot before returning: RTL flies straight home at its own return
        // altitude, which is not the leg that was checked; from above home it only descends.
        items.push(it(
            cmd::NAV_WAYPOINT,
            cmd::FRAME_GLOBAL,
            [Some(0.0), Some(0.0), Some(0.0), None, Some(d.lat), Some(d.lon), Some(d.amsl)],
        ));
    }
    items.push(it(cmd::NAV_RETURN_TO_LAUNCH, cmd::FRAME_MISSION, [Some(0.0); 7]));
    items
}

/// Checks what both validators require of the item sequence (`params` with unset values as
/// NaN), home excluded; an error gives the index of the offending item:
/// - navigation items (NAV_TAKEOFF, NAV_WAYPOINT) have a finite latitude, longitude and
///   altitude, NAV_WAYPOINT a finite hold time ≥ 0 and a yaw that is NaN or finite;
/// - a DO_CHANGE_SPEED with speed type 0 or 1 and a positive finite speed comes after the
///   take-off and before the first NAV_WAYPOINT;
/// - every gimbal command has a pitch within ±90° (ArduPilot ignores others), a yaw within
///   ±180°, [`cmd::GIMBAL_LOCK_FLAGS`]' PITCH_LOCK and YAW_LOCK set and RETRACT/NEUTRAL unset;
/// - every IMAGE_START_CAPTURE follows a NAV_WAYPOINT, with a NAV_DELAY (finite, ≥ 0) in
///   between; if the mission has gimbal commands, one comes between that NAV_WAYPOINT and the
///   NAV_DELAY, so the capture is pointed, settled and taken holding.
pub(crate) fn check_items(items: &[(u64, [f64; 7])]) -> std::result::Result<(), (usize, String)> {
    let is = |c: u64, x: u32| c == x as u64;
    let first_nav = items.iter().position(|(c, _)| is(*c, cmd::NAV_WAYPOINT));
    let takeoff = items.iter().position(|(c, _)| is(*c, cmd::NAV_TAKEOFF));
    let any_gimbal = items.iter().any(|(c, _)| is(*c, cmd::DO_GIMBAL_MANAGER_PITCHYAW));
    let mut speed_ok = false;
    for (k, (c, p)) in items.iter().enumerate() {
        let c = *c;
        if is(c, cmd::NAV_WAYPOINT) || is(c, cmd::NAV_TAKEOFF) {
            if !(p[4].is_finite() && p[5].is_finite() && p[4].abs() <= 90.0 && p[5].abs() <= 180.0) {
                return Err((k, format!("({}, {}) is not a latitude/longitude", p[4], p[5])));
            }
            if !p[6].is_finite() {
                return Err((k, format!("altitude {} is not finite", p[6])));
            }
            if p[3].is_infinite() {
                return Err((k, "yaw is infinite (NaN keeps the heading mode)".into()));
            }
        }
        if is(c, cmd::NAV_WAYPOINT) && !(p[0].is_finite() && p[0] >= 0.0) {
            return Err((k, format!("hold time {} s must be finite and ≥ 0", p[0])));
        }
        if is(c, cmd::DO_CHANGE_SPEED) {
            if !(p[0] == 0.0 || p[0] == 1.0) {
                return Err((k, format!("DO_CHANGE_SPEED speed type {} must be 0 (air) or 1 (ground)", p[0])));
            }
            if !(p[1].is_finite() && p[1] > 0.0) {
                return Err((k, format!("DO_CHANGE_SPEED speed {} m/s must be positive", p[1])));
            }
            if takeoff.is_none_or(|t| t < k) && first_nav.is_none_or(|n| k < n) {
                speed_ok = true;
            }
        }
        if is(c, cmd::DO_GIMBAL_MANAGER_PITCHYAW) {
            if !(p[0].is_finite() && p[0].abs() <= 90.0) {
                return Err((k, format!("gimbal pitch {}° must be within ±90°", p[0])));
            }
            if !(p[1].is_finite() && p[1].abs() <= 180.0) {
                return Err((k, format!("gimbal yaw {}° must be within ±180°", p[1])));
            }
            let f = p[4];
            if !(f.is_finite() && f >= 0.0 && f.fract() == 0.0) {
                return Err((k, format!("gimbal flags {f} are not an integer")));
            }
            let f = f as u64;
            let need = (cmd::GIMBAL_PITCH_LOCK | cmd::GIMBAL_YAW_LOCK) as u64;
            if f & need != need {
                return Err((k, format!("gimbal flags {f} lack PITCH_LOCK (8) and YAW_LOCK (16)")));
            }
            if f & (cmd::GIMBAL_RETRACT | cmd::GIMBAL_NEUTRAL) as u64 != 0 {
                return Err((k, format!("gimbal flags {f} set RETRACT (1) or NEUTRAL (2), which override the angles")));
            }
        }
        if is(c, cmd::IMAGE_START_CAPTURE) {
            let nav = items[..k]
                .iter()
                .rposition(|(c, _)| is(*c, cmd::NAV_WAYPOINT))
                .ok_or((k, "image capture before any NAV_WAYPOINT".to_string()))?;
            let delay = (nav + 1..k).rev().find(|&j| is(items[j].0, cmd::NAV_DELAY)).ok_or((
                k,
                format!("image capture without a NAV_DELAY after its NAV_WAYPOINT (item {nav}): it would not wait for the hold"),
            ))?;
            let d = items[delay].1[0];
            if !(d.is_finite() && d >= 0.0) {
                return Err((delay, format!("NAV_DELAY {d} s must be finite and ≥ 0")));
            }
            if any_gimbal && !(nav + 1..delay).any(|j| is(items[j].0, cmd::DO_GIMBAL_MANAGER_PITCHYAW)) {
                return Err((
                    k,
                    format!(
                        "image capture without a gimbal command between its NAV_WAYPOINT (item {nav}) and NAV_DELAY"
                    ),
                ));
            }
        }
    }
    if let Some(n) = first_nav
        && !speed_ok
    {
        return Err((n, "no DO_CHANGE_SPEED (178) between the take-off and the first NAV_WAYPOINT".into()));
    }
    Ok(())
}

/// The `terraplan` metadata block of every export.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct ExportMeta {
    pub generator: String,
    pub crs: String,
    /// Vertical datum of the terrain heights.
    pub vertical_datum: String,
    /// What the altitudes in this file are measured from.
    pub altitude_reference: String,
    pub origin_lat: f64,
    pub origin_lon: f64,
    pub synthetic: bool,
    #[serde(default, skip_serializing_if = "String::is_empty")]
    pub note: String,
}

/// A point in geographic coordinates with both kinds of height.
#[derive(Debug, Clone, Copy)]
pub(crate) struct GeoPoint {
    pub lat: f64,
    pub lon: f64,
    /// Above mean sea level (EGM96).
    pub amsl: f64,
    /// Above the WGS 84 ellipsoid.
    pub ell: f64,
}

/// A waypoint located geographically.
#[derive(Debug, Clone, Copy)]
pub(crate) struct GeoWaypoint {
    /// A point flown through without stopping or imaging (a raised leg's vertex, a detour, the
    /// depot on the way home); `wp` is then the waypoint the leg leads to.
    pub transit: bool,
    pub wp: Waypoint,
    pub at: GeoPoint,
    pub pitch_deg: f64,
    /// True heading of the camera's look direction, [0, 360).
    pub heading_true_deg: f64,
}

/// Everything the writers need, in geographic terms.
pub(crate) struct Prepared {
    /// Take-off point on the ground.
    pub home: GeoPoint,
    /// The depot: mission altitude above the take-off point.
    pub depot: GeoPoint,
    pub routes: Vec<(usize, Vec<GeoWaypoint>)>,
    /// Cells as closed lat/lon rings (lon, lat), by index.
    pub cells: Vec<Vec<(f64, f64)>>,
    pub georef: GeoRef,
    pub opts: ExportOptions,
}

impl Prepared {
    pub fn meta(&self, altitude_reference: &str) -> ExportMeta {
        let g = &self.georef;
        ExportMeta {
            generator: format!("terraplan {}", env!("CARGO_PKG_VERSION")),
            crs: g.crs.clone(),
            vertical_datum: g.vertical_datum.describe(),
            altitude_reference: altitude_reference.to_string(),
            origin_lat: g.origin_lat,
            origin_lon: g.origin_lon,
            synthetic: g.synthetic,
            note: if g.synthetic {
                let what = if g.crs.contains(crate::geo::georef::UNREFERENCED) {
                    crate::geo::georef::UNREFERENCED
                } else {
                    "SYNTHETIC terrain"
                };
                format!(
                    "{what}: the local origin is placed at the fixed placeholder {:.1}° N {:.1}° E; \
                     this is not a real site, do not fly it",
                    g.origin_lat, g.origin_lon
                )
            } else {
                String::new()
            },
        }
    }
}

fn point(georef: &GeoRef, x: f64, y: f64, z: f64, what: &str) -> Result<GeoPoint> {
    if !(x.is_finite() && y.is_finite() && z.is_finite()) {
        return Err(Error::input("export", format!("{what} at ({x}, {y}, {z}) is not finite")));
    }
    let (lat, lon) = georef.try_to_geographic(x, y).map_err(|e| Error::input("export", format!("{what}: {e}")))?;
    Ok(GeoPoint { lat, lon, amsl: georef.amsl(lat, lon, z), ell: georef.ellipsoidal(lat, lon, z) })
}

fn prepare(
    georef: &GeoRef,
    depot: [f64; 3],
    takeoff_ground_z: f64,
    routes: &[MissionRoute],
    cells: Option<&[Rect]>,
    opts: &ExportOptions,
) -> Result<Prepared> {
    opts.validate()?;
    if depot[2] < takeoff_ground_z {
        return Err(Error::input(
            "export",
            format!("depot altitude {} m is below the take-off ground {} m", depot[2], takeoff_ground_z),
        ));
    }
    let mut seen = std::collections::BTreeSet::new();
    for r in routes {
        if !seen.insert(r.uav) {
            return Err(Error::input("export", format!("UAV {} has two routes", r.uav)));
        }
    }
    let home = point(georef, depot[0], depot[1], takeoff_ground_z, "take-off point")?;
    let depot_p = point(georef, depot[0], depot[1], depot[2], "depot")?;
    let mut out = Vec::new();
    for r in routes {
        if !r.vias.is_empty() && r.vias.len() != r.waypoints.len() + 1 {
            return Err(Error::input(
                "export",
                format!(
                    "UAV {}: {} via lists for {} waypoints (expected one per leg)",
                    r.uav,
                    r.vias.len(),
                    r.waypoints.len()
                ),
            ));
        }
        let mut wps = Vec::with_capacity(r.waypoints.len());
        let transit = |p: [f64; 3], w: &Waypoint, what: &str| -> Result<GeoWaypoint> {
            let at = point(georef, p[0], p[1], p[2], &format!("UAV {} {what}", r.uav))?;
            Ok(GeoWaypoint { transit: true, wp: *w, at, pitch_deg: w.pitch_deg, heading_true_deg: 0.0 })
        };
        for (k, w) in r.waypoints.iter().enumerate() {
            for v in r.vias.get(k).into_iter().flatten() {
                wps.push(transit(*v, w, &format!("leg to waypoint {}", w.id))?);
            }
            let [x, y, z] = w.position;
            let at = point(georef, x, y, z, &format!("UAV {} waypoint {}", r.uav, w.id))?;
            let heading_true_deg = georef.true_heading_deg(x, y, w.heading_deg)?;
            wps.push(GeoWaypoint { transit: false, wp: *w, at, pitch_deg: w.pitch_deg, heading_true_deg });
        }
        if let Some(last) = r.waypoints.last() {
            for v in r.vias.get(r.waypoints.len()).into_iter().flatten() {
                wps.push(transit(*v, last, "leg back to the depot")?);
            }
        }
        out.push((r.uav, wps));
    }
    let mut rings = Vec::new();
    for (k, c) in cells.unwrap_or(&[]).iter().enumerate() {
        let mut ring = Vec::with_capacity(5);
        for (x, y) in
            [(c.x_min, c.y_min), (c.x_max, c.y_min), (c.x_max, c.y_max), (c.x_min, c.y_max), (c.x_min, c.y_min)]
        {
            let (lat, lon) =
                georef.try_to_geographic(x, y).map_err(|e| Error::input("export", format!("cell {k}: {e}")))?;
            ring.push((lon, lat));
        }
        rings.push(ring);
    }
    Ok(Prepared { home, depot: depot_p, routes: out, cells: rings, georef: georef.clone(), opts: opts.clone() })
}

/// Writes one file per UAV with a non-empty route into `dir` (plus, for KML and GeoJSON, an
/// overview `mission.kml` / `mission.geojson`, and for WPL a metadata sidecar per UAV), through
/// [`crate::export::write_atomic`]; returns the paths written. UAVs with an empty route (they stay
/// home) get no file. Uses [`ExportOptions::default`].
pub fn export_mission(
    dir: &Path,
    georef: &GeoRef,
    depot: [f64; 3],
    takeoff_ground_z: f64,
    routes: &[MissionRoute],
    cells: Option<&[Rect]>,
    format: ExportFormat,
) -> Result<Vec<PathBuf>> {
    export_mission_with(dir, georef, depot, takeoff_ground_z, routes, cells, format, &ExportOptions::default())
}

/// [`export_mission`] with explicit options.
#[allow(clippy::too_many_arguments)]
pub fn export_mission_with(
    dir: &Path,
    georef: &GeoRef,
    depot: [f64; 3],
    takeoff_ground_z: f64,
    routes: &[MissionRoute],
    cells: Option<&[Rect]>,
    format: ExportFormat,
    opts: &ExportOptions,
) -> Result<Vec<PathBuf>> {
    let p = prepare(georef, depot, takeoff_ground_z, routes, cells, opts)?;
    let mut written = Vec::new();
    for (uav, wps) in &p.routes {
        if wps.is_empty() {
            continue;
        }
        let path = dir.join(format!("uav{uav}.{}", format.extension()));
        match format {
            ExportFormat::Qgc => {
                let v = qgc::plan(&p, wps);
                check_qgc_plan(&v).map_err(|m| Error::numerical("export qgc", m))?;
                let s = serde_json::to_string_pretty(&v).map_err(|e| Error::numerical("export qgc", e.to_string()))?;
                crate::export::write_atomic(&path, s.as_bytes())?;
            }
            ExportFormat::Wpl => {
                let s = wpl::text(&p, wps);
                check_wpl(&s).map_err(|m| Error::numerical("export wpl", m))?;
                crate::export::write_atomic(&path, s.as_bytes())?;
                let side = dir.join(format!("uav{uav}.waypoints.json"));
                let meta = serde_json::json!({ "terraplan": p.meta("AMSL: EGM96 orthometric metres (MAV_FRAME_GLOBAL)"), "file": path.file_name().map(|f| f.to_string_lossy().to_string()) });
                let s =
                    serde_json::to_string_pretty(&meta).map_err(|e| Error::numerical("export wpl", e.to_string()))?;
                crate::export::write_atomic(&side, s.as_bytes())?;
                written.push(path.clone());
                written.push(side);
                continue;
            }
            ExportFormat::Kml => {
                let own = own_cells(&p, wps);
                crate::export::write_atomic(
                    &path,
                    kml::document(&p, &[(*uav, wps)], &own, &format!("UAV {uav}")).as_bytes(),
                )?;
            }
            ExportFormat::GeoJson => {
                let own = own_cells(&p, wps);
                let v = geojson::collection(&p, &[(*uav, wps)], &own);
                let s =
                    serde_json::to_string_pretty(&v).map_err(|e| Error::numerical("export geojson", e.to_string()))?;
                crate::export::write_atomic(&path, s.as_bytes())?;
            }
        }
        written.push(path);
    }
    if matches!(format, ExportFormat::Kml | ExportFormat::GeoJson) {
        let all: Vec<(usize, &Vec<GeoWaypoint>)> =
            p.routes.iter().filter(|(_, w)| !w.is_empty()).map(|(u, w)| (*u, w)).collect();
        let all_cells: Vec<usize> = (0..p.cells.len()).collect();
        let path = dir.join(format!("mission.{}", format.extension()));
        let bytes = match format {
            ExportFormat::Kml => kml::document(&p, &all, &all_cells, "all UAVs").into_bytes(),
            _ => serde_json::to_string_pretty(&geojson::collection(&p, &all, &all_cells))
                .map_err(|e| Error::numerical("export geojson", e.to_string()))?
                .into_bytes(),
        };
        crate::export::write_atomic(&path, &bytes)?;
        written.push(path);
    }
    Ok(written)
}

/// The cells a UAV images: `cells[id]` for each of its waypoint ids that indexes a cell.
fn own_cells(p: &Prepared, wps: &[GeoWaypoint]) -> Vec<usize> {
    wps.iter().map(|w| w.wp.id).filter(|&id| id < p.cells.len()).collect()
}
