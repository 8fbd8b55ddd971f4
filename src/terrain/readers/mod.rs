//! Real terrain in: every raster GDAL reads (GeoTIFF in any layout, SRTM `.hgt`/`.hgt.zip`,
//! ESRI ASCII grids, ERDAS IMG, VRT, …), LAS/LAZ point clouds and XYZ/CSV points, all read into
//! the shared [`GridCloud`] in local east-north metres, with a [`GeoRef`] that maps the local
//! frame back to latitude/longitude and a [`ReadReport`] that says what was read, kept, filled
//! and assumed.
//!
//! - Rasters are read by GDAL ([`gdal_raster`]); their CRS comes from GDAL's spatial reference
//!   and every coordinate goes through GDAL/PROJ ([`crate::geo`]).
//!   - Geographic DEMs (SRTM, geographic GeoTIFF or ASCII grid) are regular in degrees: the
//!     window is cut, voids are filled from their neighbours (or refused), and the heights are
//!     resampled bilinearly onto a regular metre grid in a local transverse Mercator frame
//!     centred on the window, at `cell_m` (default: the native spacing east and north).
//!   - Projected rasters keep their own grid (local = projected − origin, in metres).
//! - LiDAR (LAS/LAZ, [`las`]): the ground returns are triangulated ([`crate::terrain::tin`]) and
//!   the TIN is sampled on the grid (the DTM); the highest return per cell gives a DSM beside it
//!   ([`TerrainData::dsm`]).
//! - XYZ/CSV points are binned: the mean height of the points in each cell; empty cells are
//!   holes, filled from their neighbours and counted.
//!
//! A void, nodata value, empty bin or node out of reach of the TIN never reaches the grid as a
//! number: it is filled (counted in [`GridCloud::filled`] and [`ReadReport::holes_filled`],
//! marked `false` in [`TerrainData::measured`]) or the read fails when `fill_holes` is off or the
//! window is more void than `max_void_fraction`.

pub mod gdal_raster;
pub mod las;
mod resample;
pub mod srtm;
pub mod xyz;

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::geo::{GeoRef, VerticalDatum};
use crate::terrain::GridCloud;
use crate::terrain::tin::TinInterpolation;
use crate::{Error, Result};

/// The file formats read.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TerrainFormat {
    /// From the file name's extension (`.hgt`, `.hgt.zip`, `.tif`/`.tiff`, `.las`/`.laz`,
    /// `.xyz`/`.csv`/`.txt`, `.asc`, and `.img`/`.vrt`/`.bil`/`.dem`/`.dt0`–`.dt2`/`.nc`/`.bt`
    /// for other GDAL rasters).
    #[default]
    Auto,
    /// NASA SRTM tiles (`.hgt`, `.hgt.zip`), read by GDAL with the tile checked against its name.
    Srtm,
    /// GeoTIFF (any layout GDAL reads: tiled or striped, LZW/DEFLATE/ZSTD, predictors, COG).
    #[serde(rename = "geotiff", alias = "geo_tiff")]
    GeoTiff,
    /// LAS/LAZ point clouds.
    Las,
    /// XYZ/CSV points.
    Xyz,
    /// ESRI ASCII grid (`.asc`), read by GDAL (CRS from a `.prj` sidecar).
    AsciiGrid,
    /// Any other single-band raster GDAL opens (ERDAS IMG, VRT, USGS DEM, DTED, netCDF, …).
    Gdal,
}

impl TerrainFormat {
    /// The format a path's extension names, if any.
    pub fn from_path(path: &Path) -> Option<TerrainFormat> {
        let name = path.file_name()?.to_string_lossy().to_ascii_lowercase();
        let f = if name.ends_with(".hgt") || name.ends_with(".hgt.zip") {
            TerrainFormat::Srtm
        } else if name.ends_with(".tif") || name.ends_with(".tiff") {
            TerrainFormat::GeoTiff
        } else if name.ends_with(".las") || name.ends_with(".laz") {
            TerrainFormat::Las
        } else if name.ends_with(".xyz") || name.ends_with(".csv") || name.ends_with(".txt") {
            TerrainFormat::Xyz
        } else if name.ends_with(".asc") {
            TerrainFormat::AsciiGrid
        } else if [".img", ".vrt", ".bil", ".dt0", ".dt1", ".dt2", ".nc", ".bt", ".ter", ".flt", ".gpkg"]
            .iter()
            .any(|e| name.ends_with(e))
        {
            TerrainFormat::Gdal
        } else {
            return None;
        };
        Some(f)
    }
}

/// A latitude/longitude box (WGS 84 degrees, longitude east positive).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GeoWindow {
    /// Southern edge, degrees.
    pub lat_min: f64,
    /// Northern edge, degrees.
    pub lat_max: f64,
    /// Western edge, degrees east.
    pub lon_min: f64,
    /// Eastern edge, degrees east.
    pub lon_max: f64,
}

impl GeoWindow {
    /// Errors unless the box is finite, non-empty and within ±90° / ±180°.
    pub fn validate(&self) -> Result<()> {
        let ok = [self.lat_min, self.lat_max, self.lon_min, self.lon_max].iter().all(|v| v.is_finite())
            && self.lat_min < self.lat_max
            && self.lon_min < self.lon_max
            && self.lat_min >= -90.0
            && self.lat_max <= 90.0
            && self.lon_min >= -180.0
            && self.lon_max <= 180.0;
        if ok {
            Ok(())
        } else {
            Err(Error::input(
                "window",
                format!(
                    "lat {}..{}, lon {}..{} must be finite with min < max, |lat| ≤ 90, |lon| ≤ 180",
                    self.lat_min, self.lat_max, self.lon_min, self.lon_max
                ),
            ))
        }
    }
    /// Centre (lat, lon).
    pub fn centre(&self) -> (f64, f64) {
        (0.5 * (self.lat_min + self.lat_max), 0.5 * (self.lon_min + self.lon_max))
    }
}

/// How to read a terrain file. Every field has a default (`ReadOptions::default()`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ReadOptions {
    /// The file format (default: from the extension).
    pub format: TerrainFormat,
    /// Grid spacing in metres: the node spacing for point clouds, the resampling size for
    /// geographic DEMs (default: native spacing), ignored by projected rasters unless given
    /// (then they are resampled too). Point clouds default to twice the mean spacing of the
    /// points the terrain is made from (the ground returns for LiDAR).
    pub cell_m: Option<f64>,
    /// LAS/LAZ: refuse a cloud that has no point of `ground_classes` (by default such an
    /// unclassified cloud is triangulated whole, with a note).
    pub ground_only: bool,
    /// LAS/LAZ: the ASPRS classes that are ground for the DTM (default `[2]`).
    pub ground_classes: Vec<u8>,
    /// LAS/LAZ: the longest TIN edge, metres. Grid nodes in a triangle with a longer edge, or
    /// outside the ground points' hull, stay void (`measured = false`) and go through the hole
    /// policy. Default: 3 × the larger of `cell_m` and the mean ground-point spacing.
    pub max_edge_m: Option<f64>,
    /// LAS/LAZ: how the TIN is sampled (`linear` on the triangles, default, or
    /// `natural_neighbor`).
    pub interpolation: TinInterpolation,
    /// SRTM archives: the `.hgt` inside a `.hgt.zip` to read, needed when it holds several.
    pub archive_member: Option<String>,
    /// Latitude/longitude box to cut; default: the whole file.
    pub window: Option<GeoWindow>,
    /// Fill voids, nodata and empty bins from their neighbours (counted); when false, any such
    /// hole is an error.
    pub fill_holes: bool,
    /// Largest fraction of the window that may be void before the read is refused.
    pub max_void_fraction: f64,
    /// CRS of the horizontal coordinates, overriding the file's: `EPSG:<code>`, a PROJ.4
    /// string (`+proj=...`), or `local` (plain metres, no georeference). Needed for XYZ and
    /// ASCII grids that carry none (else they are read as local metres).
    pub crs: Option<String>,
    /// Metres per horizontal unit, overriding the units found in the file/CRS (e.g.
    /// `0.3048006096` for US survey feet).
    pub xy_unit_m: Option<f64>,
    /// Metres per vertical unit, overriding the file's (default: the horizontal unit for LAS
    /// with a projected CRS in feet, else metres).
    pub z_unit_m: Option<f64>,
    /// Vertical datum of the heights, overriding what the format implies.
    pub vertical_datum: Option<VerticalDatum>,
    /// A stored height value that marks missing data (rasters and XYZ/CSV), besides the
    /// raster's own nodata value: e.g. `-32768` or `-9999` in an XYZ export of a DEM with voids.
    pub nodata: Option<f64>,
    /// The heights a terrain can have, metres `[lowest, highest]` (default `[-1000, 9000]`: the
    /// Dead Sea shore is at −430 m, Everest at 8,849 m). A height outside it is refused, naming
    /// it: it is a nodata marker the file does not declare (set `nodata`), a wrong unit
    /// (`z_unit_m`), or data that is not terrain. Widen it for bathymetry.
    pub z_limits_m: [f64; 2],
}

/// The default of [`ReadOptions::z_limits_m`].
pub const Z_LIMITS_M: [f64; 2] = [-1000.0, 9000.0];

impl Default for ReadOptions {
    fn default() -> Self {
        ReadOptions {
            format: TerrainFormat::Auto,
            cell_m: None,
            ground_only: false,
            ground_classes: vec![las::GROUND],
            max_edge_m: None,
            interpolation: TinInterpolation::Linear,
            archive_member: None,
            window: None,
            fill_holes: true,
            max_void_fraction: 0.25,
            crs: None,
            xy_unit_m: None,
            z_unit_m: None,
            vertical_datum: None,
            nodata: None,
            z_limits_m: Z_LIMITS_M,
        }
    }
}

impl ReadOptions {
    /// Rejects out-of-range values before any file is opened.
    pub fn validate(&self) -> Result<()> {
        if let Some(c) = self.cell_m
            && !(c > 0.0 && c.is_finite())
        {
            return Err(Error::input("read.cell_m", format!("{c} must be a positive number of metres")));
        }
        if !(0.0..=1.0).contains(&self.max_void_fraction) {
            return Err(Error::input(
                "read.max_void_fraction",
                format!("{} must be in [0, 1]", self.max_void_fraction),
            ));
        }
        for (k, v) in [("read.xy_unit_m", self.xy_unit_m), ("read.z_unit_m", self.z_unit_m)] {
            if let Some(u) = v
                && !(u > 0.0 && u.is_finite())
            {
                return Err(Error::input(k, format!("{u} must be positive")));
            }
        }
        if let Some(m) = self.max_edge_m
            && !(m > 0.0 && m.is_finite())
        {
            return Err(Error::input("read.max_edge_m", format!("{m} must be a positive number of metres")));
        }
        if self.ground_classes.is_empty() {
            return Err(Error::input("read.ground_classes", "must list at least one ASPRS class, e.g. [2]"));
        }
        if let Some(w) = &self.window {
            w.validate()?;
        }
        if let Some(nd) = self.nodata
            && !nd.is_finite()
        {
            return Err(Error::input("read.nodata", format!("{nd} must be a finite number (NaN is always a void)")));
        }
        let [lo, hi] = self.z_limits_m;
        if !(lo.is_finite() && hi.is_finite() && lo < hi) {
            return Err(Error::input("read.z_limits_m", format!("[{lo}, {hi}] must be finite with lowest < highest")));
        }
        Ok(())
    }
}

/// What a read did.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
pub struct ReadReport {
    /// The file read.
    pub path: PathBuf,
    /// The format it was read as.
    pub format: TerrainFormat,
    /// Samples (raster cells in the cut window) or points read from the file.
    pub points_read: u64,
    /// Samples or points used for the grid (valid, in the window, of the right class).
    pub points_kept: u64,
    /// Void / nodata samples in the cut window (rasters), before resampling.
    pub voids_in_source: u64,
    /// Grid nodes not measured, their heights filled from neighbours for the fit (the clearance
    /// check takes them as unknown ground): no data behind them, or, on a grid coarser than its
    /// source, a source void within the node's reach (a cell's diagonal), so one void sample makes
    /// several such nodes. `voids_in_source` is the source's own count.
    pub holes_filled: u64,
    /// Horizontal CRS of the source.
    pub crs: String,
    /// Vertical datum of the heights.
    pub vertical_datum: String,
    /// Metres per horizontal source unit that were applied.
    pub xy_unit_m: f64,
    /// Metres per vertical source unit that were applied.
    pub z_unit_m: f64,
    /// Native sample spacing east and north, metres (approximate for geographic sources).
    pub native_spacing_m: [f64; 2],
    /// Lowest and highest valid source height inside the window, metres, before resampling.
    pub source_z_range: [f64; 2],
    /// Assumptions and choices worth knowing (units guessed, CRS missing, …).
    pub notes: Vec<String>,
    /// Point clouds: returns binned into the DSM (every class but noise, 7 and 18).
    #[serde(default)]
    pub dsm_points: u64,
}

/// A terrain read from a file.
#[derive(Debug, Clone)]
pub struct TerrainData {
    /// Heights on a regular grid in local ENU metres.
    pub grid: GridCloud,
    /// How local metres map to latitude/longitude; `None` for sources without a CRS.
    pub georef: Option<GeoRef>,
    /// What the read did.
    pub report: ReadReport,
    /// Per grid node (same order as `grid.z`): true where the height comes from data, false
    /// where a hole was filled.
    pub measured: Vec<bool>,
    /// A surface model on the same grid (same order as `grid.z`), `NaN` where the source has
    /// none. Point clouds: the highest non-noise return in the cell centred on the node, never
    /// below the DTM there (trees, buildings). Resampled rasters: the highest source sample
    /// behind each node (a bilinear node can sit below a source peak beside it). XYZ points: the
    /// highest point of each bin (the grid is their mean). Rasters read on their own grid give
    /// `None`. Clearance is checked against the higher of it and the ground.
    pub dsm: Option<Vec<f64>>,
}

/// Reads a terrain file into a local metre grid.
pub fn read_terrain(path: &Path, opts: &ReadOptions) -> Result<TerrainData> {
    opts.validate()?;
    if !path.exists() {
        // the user's to fix (exit code 2), as when a config names it
        return Err(Error::parse(path, "terrain file not found"));
    }
    if path.is_dir() {
        return Err(Error::parse(path, "is a directory; give a terrain file"));
    }
    let format = match opts.format {
        TerrainFormat::Auto => TerrainFormat::from_path(path).ok_or_else(|| {
            Error::parse(
                path,
                "cannot tell the terrain format from the file name; expected .hgt, .hgt.zip, .tif, .las, .laz, \
                 .xyz, .csv, .txt, .asc, .img or .vrt, or set read.format (\"gdal\" for any raster GDAL reads)",
            )
        })?,
        f => f,
    };
    let mut data = match format {
        TerrainFormat::Srtm | TerrainFormat::GeoTiff | TerrainFormat::AsciiGrid | TerrainFormat::Gdal => {
            gdal_raster::read(path, opts, format)?
        }
        TerrainFormat::Las => las::read(path, opts)?,
        TerrainFormat::Xyz => xyz::read(path, opts)?,
        TerrainFormat::Auto => return Err(Error::parse(path, "the format was not resolved")),
    };
    data.report.path = path.to_path_buf();
    data.report.format = format;
    data.grid.source = path.display().to_string();
    // The fit's data points: the reader's own mask when it has one (a resampled raster: nodes whose
    // height rests on data, though a void under their footprint makes them unknown ground for
    // clearance), else the measured flags.
    if data.grid.known.is_none() && data.measured.len() == data.grid.len() && data.measured.contains(&false) {
        data.grid.known = Some(data.measured.clone());
    }
    data.grid.validate().map_err(|e| Error::parse(path, e.to_string()))?;
    check_z_limits(path, &data, opts.z_limits_m)?;
    let [sx, sy] = data.report.native_spacing_m;
    let (gx, gy) = (data.grid.dx, data.grid.dy);
    if matches!(format, TerrainFormat::Srtm | TerrainFormat::GeoTiff | TerrainFormat::AsciiGrid | TerrainFormat::Gdal)
        && sx > 0.0
        && sy > 0.0
        && gx * gy < 0.98 * sx * sy
    {
        // Said, not refused (a finer grid is a choice): its nodes are interpolated, and the fit
        // counts them as its data points.
        data.report.notes.push(format!(
            "read.cell_m gives a {gx:.1} × {gy:.1} m grid, finer than the source's {sx:.1} × {sy:.1} m: each source \
             sample becomes about {:.1} grid nodes, interpolated bilinearly, and the fit takes every node as a data \
             point (its ¼ cap too); leave cell_m out for the source's own spacing",
            sx * sy / (gx * gy)
        ));
    }
    Ok(data)
}

/// Refuses heights outside `limits` (see [`ReadOptions::z_limits_m`]): the grid's, the surface
/// model's and the source's range, naming the worst value, where it is and what to set.
fn check_z_limits(path: &Path, data: &TerrainData, limits: [f64; 2]) -> Result<()> {
    let [lo, hi] = limits;
    let g = &data.grid;
    let mut worst: Option<(f64, Option<usize>)> = None;
    let mut count = 0usize;
    let mut consider = |v: f64, at: Option<usize>| {
        if v.is_finite() && (v < lo || v > hi) {
            count += at.is_some() as usize;
            let dist = |v: f64| if v < lo { lo - v } else { v - hi };
            if worst.is_none_or(|(w, _)| dist(v) > dist(w)) {
                worst = Some((v, at));
            }
        }
    };
    for (k, &z) in g.z.iter().enumerate() {
        consider(z, Some(k));
    }
    if let Some(d) = &data.dsm {
        for (k, &z) in d.iter().enumerate() {
            consider(z, Some(k));
        }
    }
    for v in data.report.source_z_range {
        consider(v, None);
    }
    let Some((v, at)) = worst else { return Ok(()) };
    let place = match at {
        Some(k) => {
            format!(" at local ({:.1}, {:.1}) m, {count} grid values out of range in all", g.x(k % g.nx), g.y(k / g.nx))
        }
        None => " in the source".into(),
    };
    Err(Error::parse(
        path,
        format!(
            "a height of {v} m{place} is outside read.z_limits_m = [{lo}, {hi}]: if the file marks missing data \
             with a value it does not declare, set read.nodata to that stored value (e.g. -32768 or -9999); if \
             the heights are in another unit, set read.z_unit_m; if they are real (bathymetry), widen \
             read.z_limits_m"
        ),
    ))
}

/// Refuses a source read as local metres (no CRS given, none in the file) whose spacing and
/// coordinates look like degrees: a 1″ grid read as metres is a few centimetres across, and a
/// mission over it is nonsense. `spacing` is the smaller sample spacing (for points, the larger
/// extent over √(number of points)), `xr` and `yr` the coordinate ranges.
pub(crate) fn refuse_degrees_as_metres(path: &Path, spacing: f64, xr: [f64; 2], yr: [f64; 2]) -> Result<()> {
    let lon = |r: [f64; 2]| r[0] >= -180.0 && r[1] <= 360.0;
    let lat = |r: [f64; 2]| r[0] >= -90.0 && r[1] <= 90.0;
    let (lonlat, latlon) = (lon(xr) && lat(yr), lat(xr) && lon(yr));
    if (lonlat || latlon) && spacing < 0.01 {
        let swapped = if lonlat {
            ""
        } else {
            " (in the order latitude, longitude: x, y are longitude, latitude, so swap the columns or name them \
             lat and lon in a header)"
        };
        return Err(Error::parse(
            path,
            format!(
                "no CRS (read.crs or a .prj sidecar), and the coordinates (x {:.6}…{:.6}, y {:.6}…{:.6}, spacing \
                 {spacing:.3e}) look like degrees{swapped}, not metres; set read.crs (\"EPSG:4326\" for WGS 84 \
                 longitude/latitude), or read.crs = \"local\" with read.xy_unit_m if they really are local units",
                xr[0], xr[1], yr[0], yr[1]
            ),
        ));
    }
    Ok(())
}

/// Fills `NaN` entries of a `nx × ny` row-major array from their valid 8-neighbours, pass after
/// pass, and returns how many were filled. Errors when nothing at all is valid.
///
/// Hand-written rather than GDAL's `GDALFillNodata`: it fills in-memory arrays from every
/// source alike (raster windows, XYZ bins, TIN nodes of a point cloud, which are not GDAL
/// bands), its result does not depend on GDAL's search-distance and smoothing settings, and
/// `GDALFillNodata` is not wrapped by the `gdal` crate. Which nodes were filled is recorded
/// (`measured`) before it runs.
pub(crate) fn fill_holes(z: &mut [f64], nx: usize, ny: usize) -> Result<u64> {
    let holes = z.iter().filter(|v| !v.is_finite()).count() as u64;
    if holes == 0 {
        return Ok(0);
    }
    if holes as usize == z.len() {
        return Err(Error::input("terrain", "every node is void: nothing to fill from"));
    }
    let mut todo: Vec<usize> = (0..z.len()).filter(|&k| !z[k].is_finite()).collect();
    while !todo.is_empty() {
        let mut updates = Vec::new();
        let mut rest = Vec::new();
        for &k in &todo {
            let (i, j) = ((k % nx) as isize, (k / nx) as isize);
            let (mut s, mut n) = (0.0, 0);
            for dj in -1..=1 {
                for di in -1..=1 {
                    let (a, b) = (i + di, j + dj);
                    if (di, dj) != (0, 0) && a >= 0 && b >= 0 && (a as usize) < nx && (b as usize) < ny {
                        let v = z[b as usize * nx + a as usize];
                        if v.is_finite() {
                            s += v;
                            n += 1;
                        }
                    }
                }
            }
            if n > 0 { updates.push((k, s / n as f64)) } else { rest.push(k) }
        }
        for (k, v) in updates {
            z[k] = v;
        }
        todo = rest;
    }
    Ok(holes)
}

/// The hole policy: errors when holes exceed the allowed fraction or filling is off.
pub(crate) fn check_holes(path: &Path, holes: u64, total: u64, opts: &ReadOptions, what: &str) -> Result<()> {
    if holes == 0 {
        return Ok(());
    }
    let frac = holes as f64 / total.max(1) as f64;
    if frac > opts.max_void_fraction {
        return Err(Error::parse(
            path,
            format!(
                "{holes} of {total} {what} ({:.2} %) are void or empty, more than max_void_fraction = {:.2} %; \
                 choose a window with data{}",
                100.0 * frac,
                100.0 * opts.max_void_fraction,
                if what.contains("bin") {
                    " or a larger cell_m"
                } else if what.contains("max_edge_m") {
                    ", a larger read.max_edge_m, or allow more with read.max_void_fraction"
                } else {
                    ""
                }
            ),
        ));
    }
    if !opts.fill_holes {
        return Err(Error::parse(path, format!("{holes} of {total} {what} are void or empty and fill_holes is off")));
    }
    Ok(())
}
