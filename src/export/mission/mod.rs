//! Ground-station exports of planned routes, one file per UAV:
//! - [`ExportFormat::Qgc`]: QGroundControl `.plan` JSON (take-off, per waypoint a
//!   NAV_WAYPOINT at AMSL altitude, a gimbal pitch/yaw and one image capture, then RTL);
//! - [`ExportFormat::Wpl`]: Mission Planner `QGC WPL 110` text, the same items, with a JSON
//!   sidecar carrying the metadata the text format has no room for;
//! - [`ExportFormat::Kml`] and [`ExportFormat::GeoJson`]: cells (polygons) and routes
//!   (line strings, waypoints as points) for viewing, per UAV plus one overview of all UAVs.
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

mod geojson;
mod kml;
mod qgc;
mod wpl;

use std::path::{Path, PathBuf};
use std::str::FromStr;

use serde::{Deserialize, Serialize};

pub use qgc::check_qgc_plan;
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

/// Export settings; `ExportOptions::default()` is what [`export_mission`] uses.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ExportOptions {
    pub firmware: Firmware,
    /// MAV_TYPE of the vehicle (2 = quadrotor).
    pub vehicle_type: u32,
    /// Cruise and hover speeds written to the plan, m/s (the paper's 8 m/s).
    pub cruise_speed_mps: f64,
    pub hover_speed_mps: f64,
    /// Add a MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW per waypoint.
    pub gimbal: bool,
    /// Add a MAV_CMD_IMAGE_START_CAPTURE (one image) per waypoint.
    pub capture: bool,
}

impl Default for ExportOptions {
    fn default() -> Self {
        ExportOptions {
            firmware: Firmware::Px4,
            vehicle_type: 2,
            cruise_speed_mps: 8.0,
            hover_speed_mps: 8.0,
            gimbal: true,
            capture: true,
        }
    }
}

impl ExportOptions {
    pub fn validate(&self) -> Result<()> {
        for (k, v) in
            [("export.cruise_speed_mps", self.cruise_speed_mps), ("export.hover_speed_mps", self.hover_speed_mps)]
        {
            if !(v > 0.0 && v.is_finite()) {
                return Err(Error::input(k, format!("{v} must be positive")));
            }
        }
        Ok(())
    }
}

/// MAVLink command ids used.
pub mod cmd {
    pub const NAV_WAYPOINT: u32 = 16;
    pub const NAV_RETURN_TO_LAUNCH: u32 = 20;
    pub const NAV_TAKEOFF: u32 = 22;
    pub const DO_GIMBAL_MANAGER_PITCHYAW: u32 = 1000;
    pub const IMAGE_START_CAPTURE: u32 = 2000;
    /// MAV_FRAME_GLOBAL: altitude above mean sea level.
    pub const FRAME_GLOBAL: u32 = 0;
    /// MAV_FRAME_MISSION: a command without a position.
    pub const FRAME_MISSION: u32 = 2;
    /// GIMBAL_MANAGER_FLAGS_YAW_LOCK: yaw is relative to north, not to the vehicle.
    pub const GIMBAL_YAW_LOCK: u32 = 16;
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
                format!(
                    "SYNTHETIC terrain: the local origin is placed at the fixed placeholder {:.1}° N {:.1}° E; \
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
        let mut wps = Vec::with_capacity(r.waypoints.len());
        for w in &r.waypoints {
            let [x, y, z] = w.position;
            let at = point(georef, x, y, z, &format!("UAV {} waypoint {}", r.uav, w.id))?;
            let heading_true_deg = georef.true_heading_deg(x, y, w.heading_deg)?;
            wps.push(GeoWaypoint { wp: *w, at, pitch_deg: w.pitch_deg, heading_true_deg });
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
