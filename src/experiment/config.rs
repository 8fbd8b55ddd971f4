//! Typed experiment configs (TOML). Unknown keys and bad values are errors that name the file,
//! the key, the value and what would be valid.
//!
//! Paths inside a config (a terrain file) are relative to the config file's folder; the output
//! folder is relative to the working directory (by default `results/<name>`).

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::mission::Camera;
use crate::terrain::{Rect, SyntheticKind, SyntheticSpec};
use crate::{Error, Result};

/// A `[[lat, lon], …]` ring in approximate metres (an equirectangular scale at its first
/// vertex), for the shape checks before the terrain places it: the checks' "no area" threshold
/// is in square metres, which in degrees refused every zone under about a hectare.
fn metres_for_checks(ring: &[[f64; 2]], lat0: f64) -> Vec<[f64; 2]> {
    let (my, mx) = (110_574.0, 111_320.0 * lat0.clamp(-89.0, 89.0).to_radians().cos());
    ring.iter().map(|p| [p[1] * mx, p[0] * my]).collect()
}

/// The shape checks of a polygon and its holes ([`crate::mission::area::Polygon::new`]); one
/// in latitude/longitude that fails only for its area is checked again in metres (messages
/// about its vertices keep their degrees).
fn check_polygon(ring: &[[f64; 2]], holes: &[Vec<[f64; 2]>], key: &str, latlon: bool) -> Result<()> {
    match crate::mission::area::Polygon::new(ring.to_vec(), holes.to_vec(), key) {
        Err(e) if latlon && e.to_string().contains("encloses no area") => {
            let lat0 = ring.first().map_or(0.0, |p| p[0]);
            let m: Vec<Vec<[f64; 2]>> = holes.iter().map(|h| metres_for_checks(h, lat0)).collect();
            crate::mission::area::Polygon::new(metres_for_checks(ring, lat0), m, key).map(|_| ())
        }
        r => r.map(|_| ()),
    }
}

/// A whole experiment.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Config {
    /// Scenario name; names the default output folder `results/<name>`.
    pub name: String,
    #[serde(default)]
    pub description: String,
    pub terrain: TerrainConfig,
    /// Area of interest in local metres; the whole terrain extent when absent.
    #[serde(default)]
    pub aoi: Option<AoiConfig>,
    /// Which surface places the waypoints: the NURBS fit (default) or a bicubic sampler of the grid.
    #[serde(default)]
    pub surface: SurfaceKind,
    /// NURBS fit options (tolerance E, degrees, the max-error guarantee, …).
    #[serde(default)]
    pub fit: crate::nurbs::FitOptions,
    #[serde(default)]
    pub camera: CameraConfig,
    pub mission: MissionConfig,
    pub fleet: FleetConfig,
    /// Routing solver settings (HiGHS time limit, gap, threads, seed, formulation, warm start, …).
    #[serde(default)]
    pub solver: crate::routing::SolverSettings,
    /// Which of the four variants to run.
    #[serde(default = "Variant::all")]
    pub variants: Vec<Variant>,
    /// Terrain clearance over the raw data, unknown ground and the altitude limit.
    #[serde(default)]
    pub safety: crate::mission::clearance::SafetySettings,
    /// No-fly zones (`[[no_fly]]`): no waypoint inside one (or within the safety radius), no leg
    /// across one; legs go around them.
    #[serde(default)]
    pub no_fly: Vec<NoFlyConfig>,
    /// Ground-station / viewer exports written by every run (none by default).
    #[serde(default)]
    pub export: ExportConfig,
    /// Output folder (relative to the working directory); `results/<name>` when absent.
    #[serde(default)]
    pub output: Option<PathBuf>,
    /// The folder of the config file, for resolving relative paths (not read from TOML).
    #[serde(skip)]
    pub base_dir: PathBuf,
}

/// Which exports a run writes, and how.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ExportConfig {
    /// Any of `qgc`, `wpl`, `kml`, `geojson`.
    #[serde(default)]
    pub formats: Vec<crate::export::mission::ExportFormat>,
    /// Firmware, vehicle type, speeds, gimbal and capture commands.
    #[serde(default)]
    pub options: crate::export::mission::ExportOptions,
}

/// The terrain model waypoints and normals come from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SurfaceKind {
    /// The paper's NURBS surface fitted to the grid (§2.1).
    #[default]
    Nurbs,
    /// A C¹ bicubic interpolant of the grid (no fit): a baseline and a fallback.
    Bicubic,
}

/// Where the terrain comes from.
///
/// Read through [`TerrainToml`], a plain table with every key of either source, so that a bad
/// value is reported by TOML with its key and line (an internally tagged enum buffers the table
/// and reports only `[terrain]`), then checked to belong to its `source`.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(try_from = "TerrainToml", into = "TerrainToml")]
pub enum TerrainConfig {
    /// A deterministic synthetic terrain.
    Synthetic {
        kind: SyntheticKind,
        width_m: f64,
        height_m: f64,
        points_per_side: usize,
        noise_sigma_m: f64,
        seed: u64,
    },
    /// A terrain file (path relative to the config file), with how to read it.
    File { path: PathBuf, read: crate::terrain::readers::ReadOptions },
}

/// Which terrain source a `[terrain]` table names.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TerrainSource {
    Synthetic,
    File,
}

/// The `[terrain]` table as written: every key of both sources.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TerrainToml {
    source: TerrainSource,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    kind: Option<SyntheticKind>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    width_m: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    height_m: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    points_per_side: Option<usize>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    noise_sigma_m: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    seed: Option<u64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    path: Option<PathBuf>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    read: Option<crate::terrain::readers::ReadOptions>,
}

impl TryFrom<TerrainToml> for TerrainConfig {
    type Error = String;
    fn try_from(t: TerrainToml) -> std::result::Result<Self, String> {
        let synthetic_keys = [
            ("kind", t.kind.is_some()),
            ("width_m", t.width_m.is_some()),
            ("height_m", t.height_m.is_some()),
            ("points_per_side", t.points_per_side.is_some()),
            ("noise_sigma_m", t.noise_sigma_m.is_some()),
            ("seed", t.seed.is_some()),
        ];
        let file_keys = [("path", t.path.is_some()), ("read", t.read.is_some())];
        let stray = |keys: &[(&str, bool)], source: &str, other: &str| -> std::result::Result<(), String> {
            match keys.iter().find(|k| k.1) {
                Some((k, _)) => Err(format!("terrain.{k} belongs to source = \"{other}\", not source = \"{source}\"")),
                None => Ok(()),
            }
        };
        let need = |k: &str, source: &str| format!("terrain.{k} is missing: source = \"{source}\" needs it");
        match t.source {
            TerrainSource::Synthetic => {
                stray(&file_keys, "synthetic", "file")?;
                Ok(TerrainConfig::Synthetic {
                    kind: t.kind.ok_or_else(|| need("kind (coastal or desert)", "synthetic"))?,
                    width_m: t.width_m.ok_or_else(|| need("width_m", "synthetic"))?,
                    height_m: t.height_m.ok_or_else(|| need("height_m", "synthetic"))?,
                    points_per_side: t.points_per_side.ok_or_else(|| need("points_per_side", "synthetic"))?,
                    noise_sigma_m: t.noise_sigma_m.unwrap_or(0.0),
                    seed: t.seed.unwrap_or(0),
                })
            }
            TerrainSource::File => {
                stray(&synthetic_keys, "file", "synthetic")?;
                Ok(TerrainConfig::File {
                    path: t.path.ok_or_else(|| need("path", "file"))?,
                    read: t.read.unwrap_or_default(),
                })
            }
        }
    }
}

impl From<TerrainConfig> for TerrainToml {
    fn from(t: TerrainConfig) -> Self {
        let none = TerrainToml {
            source: TerrainSource::File,
            kind: None,
            width_m: None,
            height_m: None,
            points_per_side: None,
            noise_sigma_m: None,
            seed: None,
            path: None,
            read: None,
        };
        match t {
            TerrainConfig::Synthetic { kind, width_m, height_m, points_per_side, noise_sigma_m, seed } => TerrainToml {
                source: TerrainSource::Synthetic,
                kind: Some(kind),
                width_m: Some(width_m),
                height_m: Some(height_m),
                points_per_side: Some(points_per_side),
                noise_sigma_m: Some(noise_sigma_m),
                seed: Some(seed),
                ..none
            },
            TerrainConfig::File { path, read } => TerrainToml { path: Some(path), read: Some(read), ..none },
        }
    }
}

/// The area of interest: a rectangle in local metres, a latitude/longitude box (for
/// georeferenced terrain files; converted to the local frame's bounding rectangle), or a polygon
/// with holes (inline in degrees or metres, or from a GeoJSON/KML file) whose cells are kept by
/// their overlap with it.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AoiConfig {
    pub x_min: Option<f64>,
    pub y_min: Option<f64>,
    pub x_max: Option<f64>,
    pub y_max: Option<f64>,
    pub lat_min: Option<f64>,
    pub lat_max: Option<f64>,
    pub lon_min: Option<f64>,
    pub lon_max: Option<f64>,
    /// The polygon's vertices as `[lat, lon]` (WGS 84 degrees).
    pub polygon: Option<Vec<[f64; 2]>>,
    /// The polygon's vertices as `[x, y]` in local metres.
    pub polygon_local: Option<Vec<[f64; 2]>>,
    /// Holes, in the convention of `polygon` or `polygon_local`.
    pub holes: Option<Vec<Vec<[f64; 2]>>>,
    /// A GeoJSON or KML file holding the polygon (path relative to the config file).
    pub polygon_file: Option<PathBuf>,
    /// Least share of a cell's footprint inside the polygon for the cell to be kept (0.5).
    pub min_cell_coverage: Option<f64>,
    /// Largest share of a cell's raw terrain nodes that may be unknown (nodata, filled holes)
    /// for the cell to be kept (0.5; also for rectangles).
    pub max_cell_void: Option<f64>,
}

impl AoiConfig {
    /// `Some(rect)` for local metres, `None` when given in degrees.
    pub fn local(&self) -> Option<[f64; 4]> {
        Some([self.x_min?, self.y_min?, self.x_max?, self.y_max?])
    }
    /// The latitude/longitude box, when given in degrees.
    pub fn geographic(&self) -> Option<crate::terrain::readers::GeoWindow> {
        Some(crate::terrain::readers::GeoWindow {
            lat_min: self.lat_min?,
            lat_max: self.lat_max?,
            lon_min: self.lon_min?,
            lon_max: self.lon_max?,
        })
    }
    /// Whether a polygon is given (inline or as a file).
    pub fn has_polygon(&self) -> bool {
        self.polygon.is_some() || self.polygon_local.is_some() || self.polygon_file.is_some()
    }
    /// The cell coverage threshold.
    pub fn min_cell_coverage(&self) -> f64 {
        self.min_cell_coverage.unwrap_or(0.5)
    }
    /// The cell void threshold.
    pub fn max_cell_void(&self) -> f64 {
        self.max_cell_void.unwrap_or(0.5)
    }
}

/// One no-fly zone: a polygon in degrees or metres, or from a GeoJSON/KML file.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NoFlyConfig {
    /// A name for messages and plots (default `zone N`).
    pub name: Option<String>,
    /// Vertices as `[lat, lon]`.
    pub polygon: Option<Vec<[f64; 2]>>,
    /// Vertices as `[x, y]` in local metres.
    pub polygon_local: Option<Vec<[f64; 2]>>,
    /// A GeoJSON or KML file (path relative to the config file; its first polygon).
    pub file: Option<PathBuf>,
}

/// Named cameras.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CameraPreset {
    ZenmuseX5s,
}

/// A camera: a preset, explicit values, or a preset with some values overridden.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CameraConfig {
    pub preset: Option<CameraPreset>,
    pub sensor_width_mm: Option<f64>,
    pub sensor_height_mm: Option<f64>,
    pub image_width_px: Option<u32>,
    pub image_height_px: Option<u32>,
    pub focal_mm: Option<f64>,
}

/// Image quality and overlap.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MissionConfig {
    /// Required ground sampling distance, metres; gives the altitude. Exclusive with `altitude_m`.
    pub gsd_m: Option<f64>,
    /// Flight altitude above ground (stand-off distance H), metres.
    pub altitude_m: Option<f64>,
    /// Overlap ratio for square cells, (1 − overlap) · min(footprint) as the paper does.
    #[serde(default = "default_overlap")]
    pub overlap: f64,
    /// Separate front (north-south) overlap; with `side_overlap`, gives rectangular cells.
    pub front_overlap: Option<f64>,
    /// Separate side (east-west) overlap.
    pub side_overlap: Option<f64>,
    /// The normal the normal view follows: `cell` (default: the least-squares plane of the
    /// terrain over the cell) or `point` (the paper's normal at the cell centre).
    #[serde(default)]
    pub view_normal: crate::mission::NormalMode,
    /// Most cells (waypoints per view) a run may plan: checked before anything is placed or a
    /// distance matrix allocated (n² entries per view).
    #[serde(default = "default_max_cells")]
    pub max_cells: usize,
}

/// Default of [`MissionConfig::max_cells`].
pub const DEFAULT_MAX_CELLS: usize = 3000;
/// Highest value [`MissionConfig::max_cells`] accepts (two 10,000² distance matrices are 1.6 GB).
pub const MAX_CELLS_LIMIT: usize = 10_000;

fn default_max_cells() -> usize {
    DEFAULT_MAX_CELLS
}

fn default_overlap() -> f64 {
    0.4
}

/// UAV count: a number or `"auto"` (the fewest that can do the mission).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum UavCount {
    Fixed(usize),
    Auto,
}

impl Serialize for UavCount {
    fn serialize<S: serde::Serializer>(&self, s: S) -> std::result::Result<S::Ok, S::Error> {
        match self {
            UavCount::Fixed(n) => s.serialize_u64(*n as u64),
            UavCount::Auto => s.serialize_str("auto"),
        }
    }
}

impl<'de> Deserialize<'de> for UavCount {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> std::result::Result<Self, D::Error> {
        #[derive(Deserialize)]
        #[serde(untagged)]
        enum Raw {
            N(i64),
            F(f64),
            S(String),
            Other(toml::Value),
        }
        match Raw::deserialize(d)? {
            Raw::N(n) if (1..=1000).contains(&n) => Ok(UavCount::Fixed(n as usize)),
            Raw::N(n) => Err(serde::de::Error::custom(format!("uavs = {n}: must be in 1..=1000 or \"auto\""))),
            Raw::F(f) => Err(serde::de::Error::custom(format!(
                "uavs = {f}: must be a whole number of UAVs (1..=1000) or \"auto\""
            ))),
            Raw::Other(v) => {
                Err(serde::de::Error::custom(format!("uavs = {v}: must be a number in 1..=1000 or \"auto\"")))
            }
            Raw::S(s) if s == "auto" => Ok(UavCount::Auto),
            Raw::S(s) => Err(serde::de::Error::custom(format!("uavs = \"{s}\": must be a number ≥ 1 or \"auto\""))),
        }
    }
}

/// The fleet.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FleetConfig {
    pub uavs: UavCount,
    /// Cruise speed, m/s.
    pub speed_mps: f64,
    /// Endurance of the imaging segment, seconds (take-off and landing excluded, as in the paper).
    pub endurance_s: f64,
    /// Take-off point in local metres; the depot node sits at mission altitude above it.
    /// The AOI's centre when absent.
    pub takeoff: Option<[f64; 2]>,
    /// `flown` (default: climb, transit with holds, descent and a reserve) or `paper`
    /// (D = endurance · speed, cruise only, as Tables 3–4 assume).
    #[serde(default)]
    pub endurance_model: crate::mission::endurance::EnduranceModel,
    /// Climb rate from take-off to mission altitude, m/s (flown model).
    #[serde(default = "default_climb")]
    pub climb_rate_mps: f64,
    /// Descent rate back to the take-off point, m/s (flown model).
    #[serde(default = "default_descent")]
    pub descent_rate_mps: f64,
    /// Share of the battery kept in reserve (flown model; default 0.2).
    #[serde(default = "default_reserve")]
    pub reserve: f64,
}

fn default_climb() -> f64 {
    3.0
}
fn default_descent() -> f64 {
    2.0
}
fn default_reserve() -> f64 {
    0.2
}
impl Config {
    /// The fleet's endurance model; the time at each waypoint is what the exported missions
    /// spend there (`[export.options]` `hold_s` and `gimbal_settle_s`, see
    /// [`crate::export::mission::ExportOptions::time_at_waypoint_s`]).
    pub fn endurance(&self) -> crate::mission::endurance::Endurance {
        let f = &self.fleet;
        crate::mission::endurance::Endurance {
            model: f.endurance_model,
            endurance_s: f.endurance_s,
            speed_mps: f.speed_mps,
            climb_rate_mps: f.climb_rate_mps,
            descent_rate_mps: f.descent_rate_mps,
            reserve: f.reserve,
            hold_s: self.export.options.time_at_waypoint_s(),
        }
    }
}

/// One of the paper's four variants.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum Variant {
    #[serde(rename = "minsum-vertical")]
    MinSumVertical,
    #[serde(rename = "minsum-normal")]
    MinSumNormal,
    #[serde(rename = "minmax-vertical")]
    MinMaxVertical,
    #[serde(rename = "minmax-normal")]
    MinMaxNormal,
}

impl Variant {
    pub fn all() -> Vec<Variant> {
        vec![Variant::MinSumVertical, Variant::MinSumNormal, Variant::MinMaxVertical, Variant::MinMaxNormal]
    }
    pub fn view(&self) -> crate::mission::View {
        use crate::mission::View;
        match self {
            Variant::MinSumVertical | Variant::MinMaxVertical => View::Vertical,
            _ => View::Normal,
        }
    }
    pub fn is_minmax(&self) -> bool {
        matches!(self, Variant::MinMaxVertical | Variant::MinMaxNormal)
    }
    pub fn objective(&self) -> crate::routing::Objective {
        if self.is_minmax() { crate::routing::Objective::MinMax } else { crate::routing::Objective::MinSum }
    }
    pub fn as_str(&self) -> &'static str {
        match self {
            Variant::MinSumVertical => "minsum-vertical",
            Variant::MinSumNormal => "minsum-normal",
            Variant::MinMaxVertical => "minmax-vertical",
            Variant::MinMaxNormal => "minmax-normal",
        }
    }
}

/// Everything the pipeline needs, resolved and validated.
#[derive(Debug, Clone, Serialize)]
pub struct Resolved {
    pub camera: Camera,
    /// Stand-off distance H, metres.
    pub altitude_m: f64,
    /// Cell size east-west and north-south, metres.
    pub cell_m: [f64; 2],
    /// Route bound D = endurance · speed, metres (the paper's; the flown model's bound also
    /// needs the climb, known only once the depot is placed: see `run`).
    pub route_bound_m: f64,
}

/// Largest synthetic terrain side, metres.
const MAX_SYNTHETIC_M: f64 = 1e6;
/// Largest synthetic noise, metres (the terrains' relief is a few hundred metres).
const MAX_NOISE_M: f64 = 1000.0;
/// Largest AOI coordinate in local metres (10,000 km from the frame's origin).
const MAX_LOCAL_M: f64 = 1e7;

/// The AOI's coordinates: finite and within [`MAX_LOCAL_M`] (local metres) or ±90° / ±180°
/// (degrees), and each kind given whole (all of x_min…y_max or of lat_min…lon_max) or not at all.
fn aoi_coordinates(file: &str, a: &AoiConfig) -> Result<()> {
    let local = [("x_min", a.x_min), ("y_min", a.y_min), ("x_max", a.x_max), ("y_max", a.y_max)];
    let geo = [("lat_min", a.lat_min), ("lat_max", a.lat_max), ("lon_min", a.lon_min), ("lon_max", a.lon_max)];
    for (k, v) in local {
        if let Some(v) = v
            && !(v.abs() <= MAX_LOCAL_M)
        {
            return Err(bad(
                file,
                &format!("aoi.{k}"),
                num(v),
                &format!("must be local metres within ±{MAX_LOCAL_M:e}"),
            ));
        }
    }
    for (k, v) in geo {
        let lim = if k.starts_with("lat") { 90.0 } else { 180.0 };
        if let Some(v) = v
            && !(v.abs() <= lim)
        {
            return Err(bad(file, &format!("aoi.{k}"), num(v), &format!("must be degrees within ±{lim}")));
        }
    }
    for (set, what) in [(&local, "x_min, y_min, x_max, y_max"), (&geo, "lat_min, lat_max, lon_min, lon_max")] {
        let given: Vec<&str> = set.iter().filter(|(_, v)| v.is_some()).map(|(k, _)| *k).collect();
        if !given.is_empty() && given.len() < 4 {
            return Err(bad(
                file,
                &format!("aoi.{}", given.join(", aoi.")),
                "given alone",
                &format!("give all four of {what}, or none"),
            ));
        }
    }
    Ok(())
}

/// A number as a user would write it: `1e300` and `1e-6` rather than 301 digits or `0.0`, and
/// otherwise at most a few decimals.
fn num(v: f64) -> String {
    if v != 0.0 && v.is_finite() && (v.abs() >= 1e15 || v.abs() < 1e-3) {
        format!("{v:e}")
    } else if v.is_finite() {
        format!("{:?}", (v * 1e6).round() / 1e6)
    } else {
        format!("{v}")
    }
}

/// An altitude to a decimetre, or as given when below a metre (`1e-6`, not `0.0`).
fn alt(h: f64) -> String {
    if h.abs() >= 1.0 { format!("{h:.1}") } else { num(h) }
}

/// A validation error of the table `table` as a config error: an invalid key named under its
/// table (`terrain.read.cell_m: 0 must be …`), anything else after the table's name.
fn scoped(file: &str, table: &str, e: Error) -> Error {
    let message = match e {
        Error::Input { what, message } => format!("{table}.{what}: {message}"),
        e => format!("{table}: {e}"),
    };
    Error::Config { file: file.to_string(), message }
}

fn bad(file: &str, key: &str, value: impl std::fmt::Display, valid: &str) -> Error {
    Error::Config { file: file.to_string(), message: format!("{key} = {value}: {valid}") }
}

impl Config {
    /// Reads, parses and validates a config file.
    pub fn load(path: &Path) -> Result<Config> {
        let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
        let mut cfg = Config::parse(&text, &path.display().to_string())?;
        cfg.base_dir = path.parent().map(Path::to_path_buf).unwrap_or_default();
        cfg.validate(&path.display().to_string())?;
        Ok(cfg)
    }

    /// Parses TOML text (without validation); `file` names the source in errors.
    pub fn parse(text: &str, file: &str) -> Result<Config> {
        toml::from_str(text).map_err(|e| Error::Config { file: file.to_string(), message: e.to_string() })
    }

    /// The output folder: `output` if given, else `results/<name>`.
    pub fn output_dir(&self) -> PathBuf {
        self.output.clone().unwrap_or_else(|| PathBuf::from("results").join(&self.name))
    }

    /// A terrain file's path resolved against the config's folder.
    pub fn resolve_path(&self, p: &Path) -> PathBuf {
        if p.is_absolute() { p.to_path_buf() } else { self.base_dir.join(p) }
    }

    /// The synthetic spec, when the terrain is synthetic.
    pub fn synthetic_spec(&self) -> Option<SyntheticSpec> {
        self.terrain.synthetic_spec()
    }
}

impl TerrainConfig {
    /// The synthetic spec, when the terrain is synthetic.
    pub fn synthetic_spec(&self) -> Option<SyntheticSpec> {
        match self {
            TerrainConfig::Synthetic { kind, width_m, height_m, points_per_side, noise_sigma_m, seed } => {
                Some(SyntheticSpec {
                    kind: *kind,
                    width_m: *width_m,
                    height_m: *height_m,
                    nx: *points_per_side,
                    ny: *points_per_side,
                    noise_sigma_m: *noise_sigma_m,
                    seed: *seed,
                })
            }
            TerrainConfig::File { .. } => None,
        }
    }
}

impl Config {
    /// The AOI rectangle in local metres, if given so.
    pub fn aoi_rect(&self) -> Option<Rect> {
        self.aoi.as_ref().and_then(|a| a.local()).map(|[x_min, y_min, x_max, y_max]| Rect {
            x_min,
            y_min,
            x_max,
            y_max,
        })
    }

    /// Checks every value, naming the key and what would be valid.
    pub fn validate(&self, file: &str) -> Result<()> {
        if self.name.trim().is_empty() || self.name.contains(['/', '\\']) || self.name == "." || self.name == ".." {
            return Err(bad(file, "name", format!("{:?}", self.name), "must be a non-empty name without slashes"));
        }
        self.validate_terrain(file)?;
        if let Some(a) = &self.aoi {
            self.validate_aoi(file, a)?;
        }
        self.validate_no_fly(file)?;
        self.validate_mission_and_fleet(file)
    }

    /// The `[terrain]` table: see [`validate_terrain`].
    fn validate_terrain(&self, file: &str) -> Result<()> {
        validate_terrain(&self.terrain, &self.base_dir, file)
    }

    /// The `[aoi]` table: one kind of area, whole, in range, and a polygon that is one.
    fn validate_aoi(&self, file: &str, a: &AoiConfig) -> Result<()> {
        for (k, v) in [("aoi.min_cell_coverage", a.min_cell_coverage), ("aoi.max_cell_void", a.max_cell_void)] {
            if let Some(v) = v
                && !(0.0..=1.0).contains(&v)
            {
                return Err(bad(file, k, num(v), "must be a share in [0, 1]"));
            }
        }
        aoi_coordinates(file, a)?;
        let kinds = [
            a.local().is_some(),
            a.geographic().is_some(),
            a.polygon.is_some(),
            a.polygon_local.is_some(),
            a.polygon_file.is_some(),
        ];
        if kinds.iter().filter(|k| **k).count() > 1 {
            return Err(bad(
                file,
                "aoi",
                "more than one area",
                "give one of: x_min…y_max, lat_min…lon_max, polygon, polygon_local or polygon_file",
            ));
        }
        if a.holes.is_some() && !(a.polygon.is_some() || a.polygon_local.is_some()) {
            return Err(bad(
                file,
                "aoi.holes",
                "without a polygon",
                "holes go with polygon or polygon_local (files carry their own)",
            ));
        }
        let geographic_polygon = a.polygon.is_some() || a.polygon_file.is_some();
        if geographic_polygon && matches!(self.terrain, TerrainConfig::Synthetic { .. }) {
            return Err(bad(
                file,
                if a.polygon.is_some() { "aoi.polygon" } else { "aoi.polygon_file" },
                "in latitude/longitude",
                "a synthetic terrain has no georeference: give aoi.polygon_local in metres",
            ));
        }
        if let Some(f) = &a.polygon_file {
            let p = self.resolve_path(f);
            if !p.is_file() {
                return Err(bad(
                    file,
                    "aoi.polygon_file",
                    format!("{:?}", f.display().to_string()),
                    &format!("file not found (looked for {}; paths are relative to the config file)", p.display()),
                ));
            }
        }
        if let Some(v) = a.polygon_local.as_ref().or(a.polygon.as_ref()) {
            let key = if a.polygon_local.is_some() { "aoi.polygon_local" } else { "aoi.polygon" };
            let holes = a.holes.clone().unwrap_or_default();
            check_polygon(v, &holes, key, a.polygon.is_some())
                .map_err(|e| Error::Config { file: file.to_string(), message: e.to_string() })?;
        }
        if a.has_polygon() {
            // nothing more to check here: the polygon is placed on the terrain when it is loaded
        } else {
            match (a.local(), a.geographic()) {
                (Some(r), None) => {
                    if Rect::new(r[0], r[1], r[2], r[3]).is_err() {
                        return Err(bad(file, "aoi", format!("{r:?}"), "needs finite x_min < x_max and y_min < y_max"));
                    }
                }
                (None, Some(w)) => {
                    w.validate().map_err(|e| bad(file, "aoi", "lat/lon box", &e.to_string()))?;
                    if matches!(self.terrain, TerrainConfig::Synthetic { .. }) {
                        return Err(bad(
                            file,
                            "aoi",
                            "lat/lon box",
                            "a synthetic terrain has no georeference: give x_min, y_min, x_max, y_max in metres",
                        ));
                    }
                }
                (None, None) if a.min_cell_coverage.is_some() || a.max_cell_void.is_some() => {}
                _ => {
                    return Err(bad(
                        file,
                        "aoi",
                        "incomplete",
                        "give all of x_min, y_min, x_max, y_max (local metres), all of lat_min, lat_max, lon_min, \
                     lon_max, or a polygon (polygon, polygon_local, polygon_file)",
                    ));
                }
            }
        }
        Ok(())
    }

    /// The `[[no_fly]]` zones: one polygon each, and files that are there.
    fn validate_no_fly(&self, file: &str) -> Result<()> {
        for (k, z) in self.no_fly.iter().enumerate() {
            let key = format!("no_fly[{k}]");
            let given = [z.polygon.is_some(), z.polygon_local.is_some(), z.file.is_some()];
            if given.iter().filter(|g| **g).count() != 1 {
                return Err(bad(file, &key, "zone", "give exactly one of polygon, polygon_local or file"));
            }
            if (z.polygon.is_some() || z.file.is_some()) && matches!(self.terrain, TerrainConfig::Synthetic { .. }) {
                return Err(bad(
                    file,
                    &key,
                    "in latitude/longitude",
                    "a synthetic terrain has no georeference: give polygon_local",
                ));
            }
            if let Some(v) = z.polygon_local.as_ref().or(z.polygon.as_ref()) {
                let which = if z.polygon_local.is_some() { "polygon_local" } else { "polygon" };
                check_polygon(v, &[], &format!("{key}.{which}"), z.polygon.is_some())
                    .map_err(|e| Error::Config { file: file.to_string(), message: e.to_string() })?;
            }
            if let Some(f) = &z.file {
                let p = self.resolve_path(f);
                if !p.is_file() {
                    return Err(bad(
                        file,
                        &format!("{key}.file"),
                        format!("{:?}", f.display().to_string()),
                        &format!("file not found (looked for {})", p.display()),
                    ));
                }
            }
        }
        Ok(())
    }

    /// Exports, fit, camera, mission, fleet, safety, solver and variants.
    fn validate_mission_and_fleet(&self, file: &str) -> Result<()> {
        self.export.options.validate().map_err(|e| Error::Config { file: file.to_string(), message: e.to_string() })?;
        self.fit.validate().map_err(|e| scoped(file, "fit", e))?;
        self.camera(file)?;
        let m = &self.mission;
        match (m.gsd_m, m.altitude_m) {
            (Some(_), Some(_)) => {
                return Err(bad(file, "mission", "gsd_m and altitude_m", "give one of gsd_m or altitude_m, not both"));
            }
            (None, None) => return Err(bad(file, "mission", "{}", "give gsd_m or altitude_m")),
            (Some(g), None) if !(g > 0.0 && g.is_finite()) => {
                return Err(bad(file, "mission.gsd_m", num(g), "must be a positive number of metres per pixel"));
            }
            (None, Some(h)) if !(h > 0.0 && h.is_finite()) => {
                return Err(bad(file, "mission.altitude_m", num(h), "must be a positive number of metres"));
            }
            _ => {}
        }
        for (k, v) in [
            ("mission.overlap", Some(m.overlap)),
            ("mission.front_overlap", m.front_overlap),
            ("mission.side_overlap", m.side_overlap),
        ] {
            if let Some(v) = v {
                if !(0.0..1.0).contains(&v) {
                    return Err(bad(file, k, num(v), "must be in [0, 1)"));
                }
            }
        }
        if m.front_overlap.is_some() != m.side_overlap.is_some() {
            return Err(bad(file, "mission.front_overlap/side_overlap", "only one given", "give both or neither"));
        }
        let f = &self.fleet;
        if !(f.speed_mps > 0.0 && f.speed_mps <= 100.0) {
            return Err(bad(file, "fleet.speed_mps", num(f.speed_mps), "must be a speed in (0, 100] m/s"));
        }
        if !(f.endurance_s > 0.0 && f.endurance_s <= 86_400.0) {
            return Err(bad(file, "fleet.endurance_s", num(f.endurance_s), "must be in (0, 86400] seconds (a day)"));
        }
        for (k, v) in [("fleet.climb_rate_mps", f.climb_rate_mps), ("fleet.descent_rate_mps", f.descent_rate_mps)] {
            if !(v > 0.0 && v <= 100.0) {
                return Err(bad(file, k, num(v), "must be a vertical speed in (0, 100] m/s"));
            }
        }
        if !(1..=MAX_CELLS_LIMIT).contains(&m.max_cells) {
            return Err(bad(file, "mission.max_cells", m.max_cells, &format!("must be in 1..={MAX_CELLS_LIMIT}")));
        }
        self.endurance().validate().map_err(|e| Error::Config { file: file.to_string(), message: e.to_string() })?;
        self.safety.validate().map_err(|e| Error::Config { file: file.to_string(), message: e.to_string() })?;
        let h = self.resolve()?.altitude_m;
        if h > self.safety.max_agl_m {
            return Err(bad(
                file,
                "mission.altitude_m",
                alt(h),
                &format!(
                    "is above safety.max_agl_m = {} m (the default 120 m is many countries' limit for small \
                     UAVs); fly lower, or raise safety.max_agl_m where your airspace allows it",
                    self.safety.max_agl_m
                ),
            ));
        }
        if h < self.safety.min_clearance_m {
            return Err(bad(
                file,
                "mission.altitude_m",
                alt(h),
                &format!(
                    "is below safety.min_clearance_m = {} m: no waypoint could keep it",
                    self.safety.min_clearance_m
                ),
            ));
        }
        self.solver.validate().map_err(|e| Error::Config { file: file.to_string(), message: e.to_string() })?;
        if self.variants.is_empty() {
            return Err(bad(
                file,
                "variants",
                "[]",
                "list at least one of minsum-vertical, minsum-normal, minmax-vertical, minmax-normal",
            ));
        }
        Ok(())
    }

    /// The camera: a preset with overrides, or all five values given.
    pub fn camera(&self, file: &str) -> Result<Camera> {
        let c = &self.camera;
        let base = match c.preset {
            Some(CameraPreset::ZenmuseX5s) => Some(Camera::ZENMUSE_X5S),
            None if c.sensor_width_mm.is_none()
                && c.sensor_height_mm.is_none()
                && c.image_width_px.is_none()
                && c.image_height_px.is_none()
                && c.focal_mm.is_none() =>
            {
                Some(Camera::ZENMUSE_X5S) // no [camera] table: the paper's camera
            }
            None => None,
        };
        let need = |v: Option<f64>, k: &str, b: Option<f64>| {
            v.or(b).ok_or_else(|| bad(file, k, "missing", "give it, or set camera.preset = \"zenmuse_x5s\""))
        };
        let needu = |v: Option<u32>, k: &str, b: Option<u32>| {
            v.or(b).ok_or_else(|| bad(file, k, "missing", "give it, or set camera.preset = \"zenmuse_x5s\""))
        };
        let cam = Camera {
            sensor_width_mm: need(c.sensor_width_mm, "camera.sensor_width_mm", base.map(|b| b.sensor_width_mm))?,
            sensor_height_mm: need(c.sensor_height_mm, "camera.sensor_height_mm", base.map(|b| b.sensor_height_mm))?,
            image_width_px: needu(c.image_width_px, "camera.image_width_px", base.map(|b| b.image_width_px))?,
            image_height_px: needu(c.image_height_px, "camera.image_height_px", base.map(|b| b.image_height_px))?,
            focal_mm: need(c.focal_mm, "camera.focal_mm", base.map(|b| b.focal_mm))?,
        };
        cam.validate().map_err(|e| Error::Config { file: file.to_string(), message: e.to_string() })?;
        Ok(cam)
    }

    /// Altitude, cell size and route bound from the camera, mission and fleet sections.
    pub fn resolve(&self) -> Result<Resolved> {
        let camera = self.camera("config")?;
        let m = &self.mission;
        let altitude_m = match (m.gsd_m, m.altitude_m) {
            (Some(g), _) => camera.altitude_for_gsd(g),
            (None, Some(h)) => h,
            (None, None) => unreachable!("validated"),
        };
        let cell_m = match (m.front_overlap, m.side_overlap) {
            (Some(fo), Some(so)) => camera.cell_size_xy(altitude_m, fo, so),
            _ => {
                let c = camera.cell_size(altitude_m, m.overlap);
                [c, c]
            }
        };
        Ok(Resolved { camera, altitude_m, cell_m, route_bound_m: self.fleet.endurance_s * self.fleet.speed_mps })
    }
}

/// The `[terrain]` table: the synthetic spec in range, or a terrain file that is a file (paths
/// relative to `base_dir`, the config's folder).
fn validate_terrain(terrain: &TerrainConfig, base_dir: &Path, file: &str) -> Result<()> {
    match terrain {
        TerrainConfig::Synthetic { width_m, height_m, points_per_side, noise_sigma_m, .. } => {
            for (k, v) in [("terrain.width_m", *width_m), ("terrain.height_m", *height_m)] {
                if !(v > 0.0 && v <= MAX_SYNTHETIC_M) {
                    return Err(bad(file, k, num(v), &format!("must be in (0, {MAX_SYNTHETIC_M:e}] metres")));
                }
            }
            if *points_per_side < 4 || *points_per_side > 20_000 {
                return Err(bad(file, "terrain.points_per_side", points_per_side, "must be in 4..=20000"));
            }
            if !(*noise_sigma_m >= 0.0 && *noise_sigma_m <= MAX_NOISE_M) {
                return Err(bad(
                    file,
                    "terrain.noise_sigma_m",
                    num(*noise_sigma_m),
                    &format!("must be in [0, {MAX_NOISE_M}] metres"),
                ));
            }
        }
        TerrainConfig::File { path, read } => {
            read.validate().map_err(|e| scoped(file, "terrain", e))?;
            let p = if path.is_absolute() { path.clone() } else { base_dir.join(path) };
            if p.is_dir() {
                return Err(bad(
                    file,
                    "terrain.path",
                    format!("{:?}", path.display().to_string()),
                    &format!("{} is a folder; give a terrain file in it", p.display()),
                ));
            }
            if !p.is_file() {
                return Err(bad(
                    file,
                    "terrain.path",
                    format!("{:?}", path.display().to_string()),
                    &format!("file not found (looked for {}; paths are relative to the config file)", p.display()),
                ));
            }
        }
    }
    Ok(())
}

/// What `terraplan fit CONFIG` reads of an experiment config: its name, `[terrain]` and `[fit]`.
/// Every other table is ignored, so a config written for a fit alone needs no mission or fleet,
/// and a mission's values that a fit does not use are not held against it.
#[derive(Debug, Clone, Deserialize)]
pub struct FitConfig {
    #[serde(default = "FitConfig::default_name")]
    pub name: String,
    pub terrain: TerrainConfig,
    #[serde(default)]
    pub fit: crate::nurbs::FitOptions,
    #[serde(skip)]
    pub base_dir: PathBuf,
}

impl FitConfig {
    fn default_name() -> String {
        "fit".into()
    }

    /// Reads and checks the terrain and fit tables of the config at `path`.
    pub fn load(path: &Path) -> Result<FitConfig> {
        let file = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
        let mut cfg: FitConfig =
            toml::from_str(&text).map_err(|e| Error::Config { file: file.clone(), message: e.to_string() })?;
        // A top-level table or key no experiment config has (a `[window]` meant as
        // `[terrain.read.window]`) is a mistake, not something to ignore: each is tried alone on the
        // full config, whose parse names an unknown one and the valid ones. (What the fit does not
        // read inside a known table, such as a [mission] key, is not held against it.)
        let top: toml::Table =
            toml::from_str(&text).map_err(|e| Error::Config { file: file.clone(), message: e.to_string() })?;
        for key in top.keys() {
            let mut alone = toml::Table::new();
            alone.insert(key.clone(), toml::Value::Table(toml::Table::new()));
            let probe = toml::to_string(&alone).unwrap_or_default();
            if let Err(e) = toml::from_str::<Config>(&probe)
                && e.to_string().contains("unknown field")
            {
                let expected = e.to_string();
                let expected = expected.split("expected").nth(1).map(|x| x.trim().to_string()).unwrap_or_default();
                return Err(Error::Config {
                    file,
                    message: format!("unknown top-level table or key `{key}`: an experiment config has {expected}"),
                });
            }
        }
        cfg.base_dir = path.parent().map(Path::to_path_buf).unwrap_or_default();
        validate_terrain(&cfg.terrain, &cfg.base_dir, &file)?;
        cfg.fit.validate().map_err(|e| scoped(&file, "fit", e))?;
        Ok(cfg)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `terraplan fit CONFIG` reads only name, [terrain] and [fit], but a table no config has (a
    /// window written as `[window]` instead of `[terrain.read.window]`, which read the whole tile) is
    /// refused with its name, while a config without mission or fleet is still fine.
    #[test]
    fn a_fit_config_refuses_tables_no_config_has() {
        let dir = tempfile::tempdir().unwrap();
        let base = "name = \"f\"\n[terrain]\nsource = \"synthetic\"\nkind = \"desert\"\nwidth_m = 700.0\n\
                    height_m = 700.0\npoints_per_side = 32\n";
        let ok = dir.path().join("ok.toml");
        std::fs::write(&ok, base).unwrap();
        FitConfig::load(&ok).unwrap();
        let typo = dir.path().join("typo.toml");
        std::fs::write(&typo, format!("{base}[window]\nlat_min = 32.67\n")).unwrap();
        let e = FitConfig::load(&typo).unwrap_err().to_string();
        assert!(e.contains("typo.toml") && e.contains("`window`") && e.contains("`terrain`"), "{e}");
    }

    /// A no-fly zone or AOI polygon in latitude/longitude of a few hundred square metres is
    /// accepted (the "no area" test, in square metres, was applied to degrees: every zone under
    /// about a hectare was refused); a collinear one is still refused.
    #[test]
    fn small_latlon_polygons_are_accepted_and_flat_ones_refused() {
        let file = concat!(env!("CARGO_MANIFEST_DIR"), "/experiments/point_loma_srtm.toml");
        let text = std::fs::read_to_string(file).unwrap();
        // 22 × 20 m at 32.7° N
        let (d_lat, d_lon) = (20.0 / 110_574.0, 22.0 / (111_320.0 * 32.7f64.to_radians().cos()));
        let zone = |ring: String| format!("{text}\n[[no_fly]]\nname = \"pad\"\npolygon = {ring}\n");
        let small = format!(
            "[[32.7, -117.24], [32.7, {}], [{}, {}], [{}, -117.24]]",
            -117.24 + d_lon,
            32.7 + d_lat,
            -117.24 + d_lon,
            32.7 + d_lat
        );
        let dir = Path::new(file).parent().unwrap().to_path_buf();
        if !dir.join("../../shared/data/srtm/N32W118.hgt.zip").exists() {
            println!("SKIPPED: the SRTM tile is not there");
            return;
        }
        let parsed = |t: String| Config { base_dir: dir.clone(), ..Config::parse(&t, file).unwrap() };
        parsed(zone(small)).validate(file).unwrap();
        let flat = "[[32.7, -117.24], [32.7001, -117.2399], [32.7002, -117.2398]]".to_string();
        let e = parsed(zone(flat)).validate(file).unwrap_err().to_string();
        assert!(e.contains("no_fly[0].polygon") && e.contains("no area"), "{e}");
    }

    const GOOD: &str = r#"
name = "t"
[terrain]
source = "synthetic"
kind = "coastal"
width_m = 1000.0
height_m = 1000.0
points_per_side = 64
noise_sigma_m = 0.1
seed = 3
[camera]
preset = "zenmuse_x5s"
[mission]
altitude_m = 150.0
overlap = 0.4
[fleet]
uavs = 3
speed_mps = 8.0
endurance_s = 600.0
[safety]
max_agl_m = 150.0
"#;

    fn load(text: &str) -> Result<Config> {
        let c = Config::parse(text, "t.toml")?;
        c.validate("t.toml")?;
        Ok(c)
    }

    #[test]
    fn good_config_resolves() {
        let c = load(GOOD).unwrap();
        let r = c.resolve().unwrap();
        assert!((r.cell_m[0] - 130.0).abs() < 0.05 && (r.route_bound_m - 4800.0).abs() < 1e-9);
        assert_eq!(c.variants.len(), 4);
        assert_eq!(c.output_dir(), PathBuf::from("results/t"));
    }

    #[test]
    fn altitude_above_the_agl_limit_or_below_the_clearance_is_refused_by_name() {
        let e = load(&GOOD.replace("max_agl_m = 150.0", "")).unwrap_err().to_string();
        assert!(e.contains("mission.altitude_m = 150.0") && e.contains("safety.max_agl_m = 120"), "{e}");
        let e = load(&GOOD.replace("max_agl_m = 150.0", "max_agl_m = 150.0\nmin_clearance_m = 200.0")).unwrap_err();
        assert!(e.to_string().contains("safety.min_clearance_m = 200"), "{e}");
        let e = load(&GOOD.replace("max_agl_m = 150.0", "max_agl_m = 150.0\nsafety_radius_m = -1.0")).unwrap_err();
        assert!(e.to_string().contains("safety.safety_radius_m"), "{e}");
        let e = load(&GOOD.replace("endurance_s = 600.0", "endurance_s = 600.0\nreserve = 1.5")).unwrap_err();
        assert!(e.to_string().contains("fleet.reserve"), "{e}");
        let e = load(&GOOD.replace("name = \"t\"", "name = \"..\"")).unwrap_err();
        assert!(e.to_string().contains("name"), "{e}");
    }

    #[test]
    fn unknown_key_is_named() {
        let e = load(&GOOD.replace("overlap = 0.4", "overlapp = 0.4")).unwrap_err().to_string();
        assert!(e.contains("t.toml") && e.contains("overlapp") && e.contains("overlap"), "{e}");
    }

    #[test]
    fn negative_overlap_is_named_with_valid_range() {
        let e = load(&GOOD.replace("overlap = 0.4", "overlap = -0.1")).unwrap_err().to_string();
        assert!(e.contains("mission.overlap = -0.1") && e.contains("[0, 1)"), "{e}");
    }

    #[test]
    fn missing_terrain_file_is_named() {
        let text = GOOD.replace(
            "source = \"synthetic\"\nkind = \"coastal\"\nwidth_m = 1000.0\nheight_m = 1000.0\npoints_per_side = 64\nnoise_sigma_m = 0.1\nseed = 3",
            "source = \"file\"\npath = \"no/such/tile.hgt\"",
        );
        let e = load(&text).unwrap_err().to_string();
        assert!(e.contains("terrain.path") && e.contains("no/such/tile.hgt") && e.contains("not found"), "{e}");
    }

    #[test]
    fn bad_uav_count_and_gsd_altitude_conflict() {
        let e = load(&GOOD.replace("uavs = 3", "uavs = \"many\"")).unwrap_err().to_string();
        assert!(e.contains("many") && e.contains("auto"), "{e}");
        assert_eq!(load(&GOOD.replace("uavs = 3", "uavs = \"auto\"")).unwrap().fleet.uavs, UavCount::Auto);
        let e = load(&GOOD.replace("altitude_m = 150.0", "altitude_m = 150.0\ngsd_m = 0.05")).unwrap_err().to_string();
        assert!(e.contains("not both"), "{e}");
        let e = load(&GOOD.replace("kind = \"coastal\"", "kind = \"alpine\"")).unwrap_err().to_string();
        assert!(e.contains("alpine") && e.contains("coastal") && e.contains("desert"), "{e}");
    }
}
