//! `terraplan run`: the pipeline end to end, writing into a staging folder that is renamed into
//! place only when every stage succeeded.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

use super::config::{Config, Resolved, SurfaceKind, TerrainConfig, UavCount, Variant};
use super::results::{
    FitSummary, FleetSizingSummary, Provenance, ResultRow, RouteSummary, SafetySummary, Summary, TerrainPreview,
    VariantResult, ViewSafety,
};
use crate::export::geo::GeoRef;
use crate::io::{Staging, write_atomic, write_json, write_json_compact};
use crate::mission::area::{Polygon, read_polygon_file};
use crate::mission::clearance::{Envelope, OnViolation, RawTerrain, SafetySettings};
use crate::mission::endurance::Endurance;
use crate::mission::flight::{DroppedCell, FlownRoute, LegPlan, SafeWaypoints, check_waypoints, verify_route};
use crate::mission::{CellGrid, View, Waypoint, depot, scanning_waypoints_with};
use crate::routing::result::route_length;
use crate::routing::{self, DistanceMatrix, Fleet, Instance, Route, SolveResult, SolverSettings};
use crate::terrain::readers::{ReadReport, TerrainFormat, read_terrain};
use crate::terrain::{GridCloud, GridSampler, Rect, Surface};
use crate::{Error, Result};

/// Stage timer.
struct Timer(BTreeMap<String, f64>);
impl Timer {
    fn time<T>(&mut self, stage: &str, f: impl FnOnce() -> Result<T>) -> Result<T> {
        let t = Instant::now();
        let r = f();
        self.0.insert(stage.to_string(), t.elapsed().as_secs_f64());
        r
    }
}

/// A loaded terrain: the grid and, for georeferenced files, how local metres map to the globe.
pub struct LoadedTerrain {
    pub grid: GridCloud,
    pub georef: Option<GeoRef>,
    pub read_report: Option<ReadReport>,
    /// Per grid node: true where the height is data, false where a hole was filled.
    pub measured: Vec<bool>,
    /// The surface model (highest return per node, `NaN` where none), for point clouds.
    pub dsm: Option<Vec<f64>>,
}

/// What exports need of a run, saved as `mission.json`: the georeference (absent for synthetic
/// terrain), depot, cells and the full waypoints of both views.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct MissionFile {
    pub georef: Option<GeoRef>,
    pub depot: [f64; 3],
    pub takeoff_ground_z: f64,
    pub cells: Vec<Rect>,
    pub waypoints: BTreeMap<View, Vec<Waypoint>>,
    pub read_report: Option<ReadReport>,
}

/// `terraplan export`: routes of a saved run as ground-station or viewer files, one per UAV,
/// in `out` (default `RESULTS/export/<variant>/`), with the run's own `[export.options]` (from
/// its saved `config.toml`). Synthetic terrain is placed at the placeholder location of
/// [`GeoRef::synthetic_default`], and every file says so.
pub fn export_results(results: &Path, format: &str, variant: Option<&str>, out: Option<&Path>) -> Result<Vec<PathBuf>> {
    let opts = crate::export::mission::saved_options(results)?;
    export_results_with(results, format.parse()?, variant, out, &opts)
}

/// [`export_results`] with explicit export options: reads the routes from
/// `routes_<variant>.json` and validates them against `mission.json` before writing anything.
pub use crate::export::mission::export_saved_run as export_results_with;

/// Loads or generates the terrain grid of a config.
pub fn load_terrain(cfg: &Config) -> Result<LoadedTerrain> {
    load_terrain_of(&cfg.terrain, &cfg.base_dir, &cfg.name)
}

/// Loads or generates a `[terrain]` table's grid (a file's path relative to `base_dir`; `name`
/// prefixes the read's notes).
pub fn load_terrain_of(terrain: &TerrainConfig, base_dir: &Path, name: &str) -> Result<LoadedTerrain> {
    match terrain {
        TerrainConfig::Synthetic { .. } => {
            let grid = terrain.synthetic_spec().expect("synthetic").generate()?;
            let measured = vec![true; grid.len()];
            Ok(LoadedTerrain { grid, georef: None, read_report: None, measured, dsm: None })
        }
        TerrainConfig::File { path, read } => {
            let p = if path.is_absolute() { path.clone() } else { base_dir.join(path) };
            let d = read_terrain(&p, read)?;
            for n in &d.report.notes {
                eprintln!("[{name}] {}: {n}", p.display());
            }
            Ok(LoadedTerrain {
                grid: d.grid,
                georef: d.georef,
                read_report: Some(d.report),
                measured: d.measured,
                dsm: d.dsm,
            })
        }
    }
}

/// The area to survey in local metres: its bounding rectangle and, when given as one, the polygon.
#[derive(Debug, Clone)]
pub struct Area {
    pub rect: Rect,
    pub polygon: Option<Polygon>,
}

/// The AOI in local metres: as given, converted from latitude/longitude, a polygon (inline or
/// from a file) with its bounding rectangle, or, when none is given, the whole extent less
/// `inset_m` at each edge (the clearance check's reach: the safety radius and a grid diagonal; a
/// waypoint nearer the data's edge than that is over unknown ground and would be dropped, so
/// cells there only lose the outer ring).
pub fn resolve_aoi(cfg: &Config, extent: Rect, georef: Option<&GeoRef>, inset_m: f64) -> Result<Area> {
    let to_local = |key: &str, ring: &[[f64; 2]], lat_first: bool| ring_to_local(georef, key, ring, lat_first);
    let geo = |key: &str| {
        georef.ok_or_else(|| Error::input(key, "given in latitude/longitude, but the terrain has no georeference"))
    };
    let a = cfg.aoi.clone().unwrap_or_default();
    let polygon = if let Some(v) = &a.polygon_local {
        Some(Polygon::new(v.clone(), a.holes.clone().unwrap_or_default(), "aoi.polygon_local")?)
    } else if let Some(v) = &a.polygon {
        let holes = a.holes.clone().unwrap_or_default();
        let holes = holes.iter().map(|h| to_local("aoi.holes", h, true)).collect::<Result<_>>()?;
        Some(Polygon::new(to_local("aoi.polygon", v, true)?, holes, "aoi.polygon")?)
    } else if let Some(f) = &a.polygon_file {
        let path = cfg.resolve_path(f);
        let (outer, holes) = read_polygon_file(&path)?;
        let holes = holes.iter().map(|h| to_local("aoi.polygon_file", h, false)).collect::<Result<_>>()?;
        let p = Polygon::new(to_local("aoi.polygon_file", &outer, false)?, holes, "aoi.polygon_file")
            .map_err(|e| Error::parse(&path, e.to_string()))?;
        Some(p)
    } else {
        None
    };
    if let Some(p) = polygon {
        let rect = p.bbox();
        if !extent.contains_rect(&rect) {
            let key = if a.polygon_local.is_some() {
                "aoi.polygon_local"
            } else if a.polygon.is_some() {
                "aoi.polygon"
            } else {
                "aoi.polygon_file"
            };
            return Err(Error::input(
                key,
                format!(
                    "the polygon's bounding box [{:.1}, {:.1}, {:.1}, {:.1}] reaches outside the terrain's extent [{:.1}, {:.1}, {:.1}, {:.1}]",
                    rect.x_min,
                    rect.y_min,
                    rect.x_max,
                    rect.y_max,
                    extent.x_min,
                    extent.y_min,
                    extent.x_max,
                    extent.y_max
                ),
            ));
        }
        return Ok(Area { rect, polygon: Some(p) });
    }
    let rect = match (cfg.aoi_rect(), a.geographic()) {
        (Some(r), _) => r,
        (None, Some(w)) => geo("aoi")?.window_to_local(&w)?,
        (None, None) => {
            Rect::new(extent.x_min + inset_m, extent.y_min + inset_m, extent.x_max - inset_m, extent.y_max - inset_m)
                .unwrap_or(extent)
        }
    };
    if !extent.contains_rect(&rect) {
        // Never planned over ground with no data: refused, with the data's extent to cut it to.
        let latlon = georef
            .and_then(|g| {
                let sw = g.try_to_geographic(extent.x_min, extent.y_min).ok()?;
                let ne = g.try_to_geographic(extent.x_max, extent.y_max).ok()?;
                Some(format!(" (about lat {:.5}…{:.5}, lon {:.5}…{:.5})", sw.0, ne.0, sw.1, ne.1))
            })
            .unwrap_or_default();
        return Err(Error::input(
            "aoi",
            format!(
                "[{:.1}, {:.1}, {:.1}, {:.1}] (local metres) reaches outside the terrain's extent [{:.1}, {:.1}, {:.1}, \
                 {:.1}]{latlon}: nothing is planned over ground with no data; cut the AOI to the data, or read more \
                 terrain (a larger file or read.window)",
                rect.x_min, rect.y_min, rect.x_max, rect.y_max, extent.x_min, extent.y_min, extent.x_max, extent.y_max
            ),
        ));
    }
    Ok(Area { rect, polygon: None })
}

/// A ring in degrees (`[lat, lon]` when `lat_first`, else `[lon, lat]` as files have it) in
/// local metres; errors name `key`.
fn ring_to_local(georef: Option<&GeoRef>, key: &str, ring: &[[f64; 2]], lat_first: bool) -> Result<Vec<[f64; 2]>> {
    let g =
        georef.ok_or_else(|| Error::input(key, "given in latitude/longitude, but the terrain has no georeference"))?;
    ring.iter()
        .map(|p| {
            let (lat, lon) = if lat_first { (p[0], p[1]) } else { (p[1], p[0]) };
            if !(lat.abs() <= 90.0 && lon.abs() <= 180.0) {
                return Err(Error::input(key, format!("vertex {p:?} is not a latitude/longitude")));
            }
            g.try_to_local(lat, lon).map(|(x, y)| [x, y])
        })
        .collect()
}

/// The no-fly zones in local metres, with their names.
pub fn resolve_no_fly(cfg: &Config, georef: Option<&GeoRef>) -> Result<Vec<(String, Polygon)>> {
    cfg.no_fly
        .iter()
        .enumerate()
        .map(|(k, z)| {
            let key = format!("no_fly[{k}]");
            let name = z.name.clone().unwrap_or_else(|| format!("zone {}", k + 1));
            let ring = if let Some(v) = &z.polygon_local {
                v.clone()
            } else if let Some(v) = &z.polygon {
                ring_to_local(georef, &format!("{key}.polygon"), v, true)?
            } else if let Some(f) = &z.file {
                let path = cfg.resolve_path(f);
                let (outer, _) = read_polygon_file(&path)?;
                ring_to_local(georef, &format!("{key}.file"), &outer, false)?
            } else {
                return Err(Error::input(key, "give polygon, polygon_local or file"));
            };
            Ok((name, Polygon::new(ring, vec![], &key)?))
        })
        .collect()
}

/// Cells left out before any waypoint is placed: outside the polygon (less than
/// `min_cell_coverage` of the footprint inside it) or over too much unknown ground (more than
/// `max_cell_void` of the raw nodes under it), each with the reason.
fn area_cells(cfg: &Config, cells: &CellGrid, area: &Area, raw: &RawTerrain) -> Vec<DroppedCell> {
    let a = cfg.aoi.clone().unwrap_or_default();
    let (min_cov, max_void) = (a.min_cell_coverage(), a.max_cell_void());
    let mut out = Vec::new();
    for row in 0..cells.rows {
        for col in 0..cells.cols {
            let r = cells.cell_rect(col, row);
            let id = row * cells.cols + col;
            if let Some(p) = &area.polygon {
                let c = p.coverage(&r);
                if c < min_cov {
                    out.push(DroppedCell {
                        id,
                        col,
                        row,
                        reason: format!(
                            "outside the AOI polygon: {:.0} % of it inside, less than min_cell_coverage = {:.0} %",
                            100.0 * c,
                            100.0 * min_cov
                        ),
                    });
                    continue;
                }
            }
            let v = raw.unknown_share(&r);
            if v > max_void {
                out.push(DroppedCell {
                    id,
                    col,
                    row,
                    reason: format!("over unknown ground: {:.0} % of its terrain nodes are unknown (nodata, a void of the source beside them, or outside the data), more than max_cell_void = {:.0} %", 100.0 * v, 100.0 * max_void),
                });
            }
        }
    }
    out
}

/// Grid points above which a terrain file read without `read.window` is fitted only if the AOI
/// covers at least [`FIT_AOI_SHARE`] of it: a 1° SRTM tile at 30 m is 11 million points, minutes of
/// fitting for an AOI of a few square kilometres.
pub const FIT_POINTS_WITHOUT_WINDOW: usize = 2_000_000;
/// See [`FIT_POINTS_WITHOUT_WINDOW`].
pub const FIT_AOI_SHARE: f64 = 0.25;

/// Refuses to fit a whole large file (no `read.window`, more than [`FIT_POINTS_WITHOUT_WINDOW`]
/// points) for an AOI that covers less than [`FIT_AOI_SHARE`] of it, suggesting the window: the
/// AOI's box with 1 km around it, in latitude/longitude.
fn check_fit_size(cfg: &Config, grid: &GridCloud, aoi: &Rect, georef: Option<&GeoRef>) -> Result<()> {
    let TerrainConfig::File { read, .. } = &cfg.terrain else { return Ok(()) };
    // nothing is fitted with the bicubic sampler, and a window needs a georeference
    if cfg.surface == SurfaceKind::Bicubic || georef.is_none() {
        return Ok(());
    }
    let e = grid.extent();
    let share = (aoi.width() * aoi.height()) / (e.width() * e.height()).max(f64::MIN_POSITIVE);
    if read.window.is_some() || grid.len() <= FIT_POINTS_WITHOUT_WINDOW || share >= FIT_AOI_SHARE {
        return Ok(());
    }
    let margin = 1000.0;
    let (x0, x1) = ((aoi.x_min - margin).max(e.x_min), (aoi.x_max + margin).min(e.x_max));
    let (y0, y1) = ((aoi.y_min - margin).max(e.y_min), (aoi.y_max + margin).min(e.y_max));
    let window = georef.and_then(|g| {
        let corners = [(x0, y0), (x0, y1), (x1, y0), (x1, y1)].map(|(x, y)| g.try_to_geographic(x, y).ok());
        let c: Vec<(f64, f64)> = corners.into_iter().collect::<Option<_>>()?;
        let lat = c.iter().map(|p| p.0);
        let lon = c.iter().map(|p| p.1);
        Some(format!(
            "terrain.read.window = {{ lat_min = {:.5}, lat_max = {:.5}, lon_min = {:.5}, lon_max = {:.5} }} (the AOI's \
             box with 1 km around it; local metres, as in fleet.takeoff or aoi.x_min, then start from the window)",
            lat.clone().fold(f64::INFINITY, f64::min),
            lat.fold(f64::NEG_INFINITY, f64::max),
            lon.clone().fold(f64::INFINITY, f64::min),
            lon.fold(f64::NEG_INFINITY, f64::max)
        ))
    });
    Err(Error::input(
        "terrain.read.window",
        format!(
            "not given, so the whole file would be fitted: {} × {} = {} points at {:.1} × {:.1} m, while the AOI covers \
             {:.2} % of it; give {}, or a larger terrain.read.cell_m",
            grid.nx,
            grid.ny,
            grid.len(),
            grid.dx,
            grid.dy,
            100.0 * share,
            window.unwrap_or_else(|| "a window (latitude/longitude)".into())
        ),
    ))
}

/// The fitted model and what the run keeps of the fit.
struct Fitted {
    surface: Box<dyn Surface>,
    summary: Option<FitSummary>,
    errors: Option<Vec<f64>>,
    knots: Option<(Vec<f64>, Vec<f64>)>,
}

/// Fits the terrain model (or builds the bicubic sampler), writing the fit's files into `dir`.
fn fit_stage(cfg: &Config, grid: &GridCloud, dir: &Path, timer: &mut Timer) -> Result<Fitted> {
    if cfg.surface == SurfaceKind::Bicubic {
        return Ok(Fitted {
            surface: Box::new(GridSampler::new(grid.clone())),
            summary: None,
            errors: None,
            knots: None,
        });
    }
    let filled = grid.len() - grid.known_count();
    let filled = if filled > 0 { format!(" (and {filled} filled nodes, fitted but not data)") } else { String::new() };
    eprintln!(
        "[{}] fitting a NURBS surface to {} points{filled} (E = {} m)…",
        cfg.name,
        grid.known_count(),
        cfg.fit.tolerance_m
    );
    let t = Instant::now();
    let (surf, report) = timer.time("fit", || crate::nurbs::fit_grid(grid, &cfg.fit))?;
    let secs = t.elapsed().as_secs_f64();
    eprintln!(
        "[{}] fit: {} × {} control points, vertical RMSE {:.3} m, max {:.3} m ({:.1} s)",
        cfg.name, report.control_grid[0], report.control_grid[1], report.rmse_vertical, report.max_error, secs
    );
    if report.unmet_count > 0 {
        eprintln!(
            "[{}] warning: the fit misses fit.tolerance_m = {} m at {} points (max {:.2} m): waypoints sit on the model, \
             so their height above the ground there differs from the planned altitude by up to that much (clearance \
             is checked against the raw data regardless); fit_report.txt lists the worst of them",
            cfg.name, cfg.fit.tolerance_m, report.unmet_count, report.max_error
        );
    }
    write_json(&dir.join("fit_report.json"), &report)?;
    write_atomic(&dir.join("fit_report.txt"), report.to_text().as_bytes())?;
    surf.save_json(&dir.join("surface.json"))?;
    let summary = FitSummary {
        control_points: report.control_grid,
        degrees: [report.degree_u, report.degree_v],
        tolerance_m: report.tolerance_m,
        mse_inversion_m2: report.mse_inversion.unwrap_or(f64::NAN),
        rmse_vertical_m: report.rmse_vertical,
        rmse_truth_m: report.rmse_truth,
        max_error_m: report.max_error,
        seconds: secs,
    };
    // the error map shows 0 at filled nodes, which are fitted but are not data
    let errors: Vec<f64> = crate::nurbs::error_grid(&surf, grid)
        .into_iter()
        .enumerate()
        .map(|(k, e)| if grid.is_known(k) { e } else { 0.0 })
        .collect();
    let (u0, u1) = (grid.x0, grid.x(grid.nx - 1));
    let (v0, v1) = (grid.y0, grid.y(grid.ny - 1));
    let distinct = |k: &[f64], a: f64, b: f64| -> Vec<f64> {
        let mut out: Vec<f64> = Vec::new();
        for &t in k {
            let x = a + t * (b - a);
            if out.last().is_none_or(|l| (x - l).abs() > 1e-9) {
                out.push(x);
            }
        }
        out
    };
    let knots = (distinct(surf.knots_u(), u0, u1), distinct(surf.knots_v(), v0, v1));
    Ok(Fitted { surface: Box::new(surf), summary: Some(summary), errors: Some(errors), knots: Some(knots) })
}

/// The mission as it will be flown: waypoints checked over the raw terrain, the depot, every
/// leg planned, and the route bound from the endurance model.
struct Planned {
    cells: CellGrid,
    safe: BTreeMap<View, SafeWaypoints>,
    legs: BTreeMap<View, LegPlan>,
    depot: [f64; 3],
    depot_lifted: Option<([f64; 3], [f64; 3])>,
    takeoff_ground: [f64; 3],
    endurance: Endurance,
    route_bound_m: f64,
    /// The no-fly zones (names, local polygons).
    zones: Vec<(String, Polygon)>,
}

/// The cell grid over the AOI, refused before anything is allocated when it is over
/// `mission.max_cells`.
fn cell_grid(cfg: &Config, res: &Resolved, aoi: Rect) -> Result<CellGrid> {
    check_cell_count(cfg, res, aoi)?;
    CellGrid::cover(aoi, res.cell_m)
}

/// Refuses a cell grid over `mission.max_cells` (before the fit, too: the count needs only the AOI).
fn check_cell_count(cfg: &Config, res: &Resolved, aoi: Rect) -> Result<()> {
    let (cols, rows) = CellGrid::count(aoi, res.cell_m)?;
    let n = cols.saturating_mul(rows);
    if n > cfg.mission.max_cells {
        return Err(Error::input(
            "mission.max_cells",
            format!(
                "the AOI needs {cols} × {rows} = {n} cells of {:.1} × {:.1} m, more than max_cells = {} (the distance \
                 matrices alone would take {:.1} GB); enlarge the cells (altitude, overlap), shrink the AOI, or raise \
                 mission.max_cells (up to {})",
                res.cell_m[0],
                res.cell_m[1],
                cfg.mission.max_cells,
                2.0 * 2.0 * 8.0 * (n as f64 + 1.0).powi(2) / 1e9,
                super::config::MAX_CELLS_LIMIT
            ),
        ));
    }
    Ok(())
}

/// One view's waypoints: placed on the model for the cells not left out, checked (and repaired)
/// over the raw terrain, and kept out of the no-fly zones.
fn view_waypoints(
    cfg: &Config,
    surface: &dyn Surface,
    cells: &CellGrid,
    h: f64,
    view: View,
    left_out: &[DroppedCell],
    zones: &[(String, Polygon)],
    env: &Envelope,
) -> Result<SafeWaypoints> {
    let s = &cfg.safety;
    let out_ids: std::collections::BTreeSet<usize> = left_out.iter().map(|d| d.id).collect();
    let mut wps = scanning_waypoints_with(surface, cells, h, view, cfg.mission.view_normal)?;
    wps.retain(|w| !out_ids.contains(&w.id));
    let mut sw = check_waypoints(env, &wps, h, s)?;
    sw.dropped.splice(0..0, left_out.iter().cloned());
    // No waypoint in a no-fly zone, nor within the safety radius of one.
    let mut kept = Vec::with_capacity(sw.waypoints.len());
    for w in std::mem::take(&mut sw.waypoints) {
        let p = [w.position[0], w.position[1]];
        match zones.iter().find(|(_, z)| !z.segment_clear(p, p, s.safety_radius_m)) {
            Some((name, _)) => sw.dropped.push(DroppedCell {
                id: w.id,
                col: w.col,
                row: w.row,
                reason: format!("its waypoint is in no-fly zone {name} or within {} m of it", s.safety_radius_m),
            }),
            None => kept.push(w),
        }
    }
    sw.waypoints = kept;
    if sw.waypoints.is_empty() {
        return Err(Error::input(
            "aoi",
            format!(
                "no cell of the {view} view is left to fly ({} dropped: {})",
                sw.dropped.len(),
                sw.dropped.first().map(|d| d.reason.as_str()).unwrap_or("")
            ),
        ));
    }
    Ok(sw)
}

/// The depot node at mission altitude above the take-off point (lifted to the clearance, or
/// refused), whether it was lifted, and the raw ground at the take-off point.
#[allow(clippy::type_complexity)]
/// The take-off point (`fleet.takeoff`, else the AOI's centre) and, for messages, where it came
/// from: a user who never set fleet.takeoff meets the default.
fn takeoff_point(cfg: &Config, aoi: Rect) -> ([f64; 2], &'static str) {
    match cfg.fleet.takeoff {
        Some(t) => (t, ""),
        None => (
            [(aoi.x_min + aoi.x_max) / 2.0, (aoi.y_min + aoi.y_max) / 2.0],
            " (not set: the default is the centre of the AOI; set fleet.takeoff = [x, y] in local metres)",
        ),
    }
}

fn place_depot(
    cfg: &Config,
    surface: &dyn Surface,
    aoi: Rect,
    h: f64,
    env: &Envelope,
) -> Result<([f64; 3], Option<([f64; 3], [f64; 3])>, [f64; 3])> {
    let s = &cfg.safety;
    let (takeoff, whence) = takeoff_point(cfg, aoi);
    let mut depot_node = depot(surface, takeoff, h)?;
    // gaps are filled from known nodes within safety.fill_gaps_m: on a grid coarser than that,
    // none is, which the messages say
    let (dx, dy) = (env.raw().dx, env.raw().dy);
    let gaps = if dx.min(dy) > s.fill_gaps_m {
        format!(
            "; the grid's {:.1} m cells are wider than safety.fill_gaps_m = {} m, so no gap between its nodes is \
             filled: a fill_gaps_m of at least {:.1} m would",
            dx.min(dy),
            s.fill_gaps_m,
            dx.max(dy)
        )
    } else {
        String::new()
    };
    let g = env.raw().ground_at(takeoff[0], takeoff[1]).ok_or_else(|| {
        Error::input(
            "fleet.takeoff",
            format!(
                "[{:.1}, {:.1}]{whence} is over unknown ground (nodata or a filled hole): take off where the data is",
                takeoff[0], takeoff[1]
            ),
        )
    })?;
    let o = env.obstacle(depot_node[0], depot_node[1]).ok_or_else(|| {
        Error::input(
            "fleet.takeoff",
            format!(
                "[{:.1}, {:.1}]{whence}: the depot's safety radius reaches unknown ground{gaps}",
                takeoff[0], takeoff[1]
            ),
        )
    })?;
    let mut lifted = None;
    if depot_node[2] - o < s.min_clearance_m {
        if s.on_violation == OnViolation::Refuse {
            return Err(Error::input(
                "safety.on_violation",
                format!(
                    "refuse: the depot at {:.1} m above the take-off point has {:.1} m of clearance over terrain at {o:.1} m, \
                     less than min_clearance_m = {}",
                    h,
                    depot_node[2] - o,
                    s.min_clearance_m
                ),
            ));
        }
        let from = depot_node;
        depot_node[2] = o + s.min_clearance_m;
        lifted = Some((from, depot_node));
    }
    Ok((depot_node, lifted, [takeoff[0], takeoff[1], g]))
}

/// Transit nodes at the zones' corners, at mission altitude or the clearance, whichever is
/// higher, where the ground is known and no zone is near.
fn transit_nodes(
    polys: &[Polygon],
    surface: &dyn Surface,
    h: f64,
    env: &Envelope,
    s: &SafetySettings,
) -> Vec<[f64; 3]> {
    let ext = surface.extent();
    let mut transit = Vec::new();
    for z in polys {
        for c in z.corner_points(s.safety_radius_m) {
            if !(c[0] >= ext.x_min && c[0] <= ext.x_max && c[1] >= ext.y_min && c[1] <= ext.y_max) {
                continue;
            }
            let (Some(o), true) =
                (env.obstacle(c[0], c[1]), polys.iter().all(|q| q.segment_clear(c, c, s.safety_radius_m)))
            else {
                continue;
            };
            transit.push([c[0], c[1], (surface.height(c[0], c[1]) + h).max(o + s.min_clearance_m)]);
        }
    }
    transit
}

/// Every leg of a view as flown (depot, waypoints, then transit nodes); waypoints that no path
/// over known ground reaches from the depot are dropped first (no path between reachable nodes
/// passes over them, so the others' legs are unchanged).
fn view_legs(
    sw: &mut SafeWaypoints,
    view: View,
    depot_node: [f64; 3],
    transit: &[[f64; 3]],
    polys: &[Polygon],
    env: &Envelope,
    s: &SafetySettings,
    forbidden_m: f64,
) -> Result<LegPlan> {
    let plan_for = |wps: &[Waypoint]| {
        let mut nodes = vec![depot_node];
        nodes.extend(wps.iter().map(|w| w.position));
        let routed = nodes.len();
        nodes.extend(transit.iter().copied());
        LegPlan::with_zones(env, nodes, routed, polys, s, forbidden_m)
    };
    let plan = plan_for(&sw.waypoints)?;
    let cut: Vec<usize> = (1..plan.routed).filter(|&k| plan.length_m[k] >= forbidden_m).collect();
    if cut.is_empty() {
        return Ok(plan);
    }
    for &k in cut.iter().rev() {
        let w = sw.waypoints.remove(k - 1);
        // with zones, the way around them may be what leaves the known ground
        let reason = if polys.is_empty() {
            "no leg over known ground reaches it from the depot (unknown ground all around)"
        } else {
            "no leg over known ground and clear of the no-fly zones reaches it from the depot (the way around \
             the zones leaves the data, or unknown ground all around)"
        };
        if s.on_unknown == crate::mission::clearance::OnUnknown::Refuse {
            return Err(Error::input(
                "safety.on_unknown",
                format!("refuse: cell {} (col {}, row {}): {reason}", w.id, w.col, w.row),
            ));
        }
        sw.dropped.push(DroppedCell { id: w.id, col: w.col, row: w.row, reason: reason.into() });
    }
    if sw.waypoints.is_empty() {
        return Err(Error::input("aoi", format!("no cell of the {view} view can be reached over known ground")));
    }
    plan_for(&sw.waypoints)
}

/// Places the waypoints on the model, then proves (or repairs) their clearance over the raw
/// terrain, places the depot, plans every leg and derives the route bound.
fn plan_stage(
    cfg: &Config,
    res: &Resolved,
    surface: &dyn Surface,
    area: &Area,
    zones: &[(String, Polygon)],
    env: &Envelope,
) -> Result<Planned> {
    let (s, h, aoi) = (&cfg.safety, res.altitude_m, area.rect);
    // the take-off in (or within the safety radius of) a no-fly zone: named here, not later as
    // cells that cannot be reached
    let (takeoff, whence) = takeoff_point(cfg, aoi);
    if let Some((name, _)) = zones.iter().find(|(_, z)| !z.segment_clear(takeoff, takeoff, s.safety_radius_m)) {
        return Err(Error::input(
            "fleet.takeoff",
            format!(
                "[{:.1}, {:.1}]{whence} is inside no-fly zone `{name}` or within safety.safety_radius_m = {} m of it",
                takeoff[0], takeoff[1], s.safety_radius_m
            ),
        ));
    }
    let cells = cell_grid(cfg, res, aoi)?;
    let left_out = area_cells(cfg, &cells, area, env.raw());
    let mut safe = BTreeMap::new();
    for view in View::ALL {
        safe.insert(view, view_waypoints(cfg, surface, &cells, h, view, &left_out, zones, env)?);
    }
    let (depot_node, depot_lifted, takeoff_ground) = place_depot(cfg, surface, aoi, h, env)?;
    let endurance = cfg.endurance();
    let climb = depot_node[2] - takeoff_ground[2];
    let route_bound_m = endurance.route_bound_m(climb, climb)?;
    let polys: Vec<Polygon> = zones.iter().map(|z| z.1.clone()).collect();
    let transit = transit_nodes(&polys, surface, h, env, s);
    let mut legs = BTreeMap::new();
    for (view, sw) in safe.iter_mut() {
        let plan = view_legs(sw, *view, depot_node, &transit, &polys, env, s, 2.0 * route_bound_m + 1.0)?;
        legs.insert(*view, plan);
    }
    Ok(Planned {
        cells,
        safe,
        legs,
        depot: depot_node,
        depot_lifted,
        takeoff_ground,
        endurance,
        route_bound_m,
        zones: zones.to_vec(),
    })
}

/// The routing instance of a view: the legs' flown lengths plus the holds.
fn instance_of(cfg: &Config, p: &Planned, view: View, uavs: usize) -> Result<Instance> {
    let plan = &p.legs[&view];
    let wps = &p.safe[&view].waypoints;
    let (n1, all) = (plan.routed, plan.nodes.len());
    let hold = p.endurance.hold_m();
    let data = (0..n1 * n1)
        .map(|k| {
            let (i, j) = (k / n1, k % n1);
            if i == j {
                0.0
            } else {
                plan.length_m[i * all + j] + 0.5 * hold * ((i != 0) as u8 + (j != 0) as u8) as f64
            }
        })
        .collect();
    let fleet = Fleet { uavs, route_bound_m: p.route_bound_m, speed_mps: cfg.fleet.speed_mps };
    Instance::with_distances(
        format!("{}-{}", cfg.name, view),
        p.depot,
        wps.iter().map(|w| w.position).collect(),
        wps.iter().map(|w| w.id).collect(),
        fleet,
        DistanceMatrix { size: n1, data },
    )
}

/// The flown routes of one solve, as saved in `flight_<variant>.json`.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct FlightFile {
    pub variant: String,
    pub view: View,
    pub routes: Vec<FlownRoute>,
}

/// The independent clearance check of every route of a solve: failures are added to the
/// checker's verdict, and the flown routes are returned.
fn verify_flights(
    raw: &RawTerrain,
    p: &Planned,
    cfg: &Config,
    view: View,
    inst: &Instance,
    r: &mut SolveResult,
) -> Vec<FlownRoute> {
    let plan = &p.legs[&view];
    let flights: Vec<FlownRoute> = r
        .routes
        .iter()
        .map(|rt| {
            verify_route(
                raw,
                plan,
                rt.uav,
                &rt.nodes,
                &cfg.safety,
                p.takeoff_ground,
                p.endurance.hold_m(),
                route_length(inst, &rt.nodes),
                &p.zones,
            )
        })
        .collect();
    for f in &flights {
        if !f.violations.is_empty() {
            r.checked = false;
            r.check.passed = false;
            r.check.violations.extend(f.violations.iter().cloned());
            if r.status.has_solution() {
                r.status = crate::routing::SolveStatus::CheckFailed;
            }
        }
    }
    flights
}

/// Runs the pipeline for `cfg` into `out` (the config's output folder when `None`).
pub fn run(cfg: &Config, config_file: &Path, out: Option<&Path>) -> Result<Summary> {
    let out: PathBuf = out.map(Path::to_path_buf).unwrap_or_else(|| cfg.output_dir());
    let started = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map(|d| d.as_secs()).unwrap_or(0);
    let staging = Staging::new(&out)?;
    let dir = staging.path().to_path_buf();
    // every error names the folder the user gave, not the staging one
    run_staged(cfg, config_file, staging, started).map_err(|e| e.relocated(&dir, &out))
}

/// [`run`] into its staging folder, committed at the end.
fn run_staged(cfg: &Config, config_file: &Path, staging: Staging, started: u64) -> Result<Summary> {
    let dir = staging.path().to_path_buf();
    let mut timer = Timer(BTreeMap::new());
    let res = cfg.resolve()?;

    let terrain = timer.time("terrain", || load_terrain(cfg))?;
    if let (None, Some(r)) = (&terrain.georef, &terrain.read_report) {
        for f in &cfg.export.formats {
            crate::export::mission::refuse_unreferenced_mission(*f, "export.formats", &r.path)?;
        }
    }
    let grid = &terrain.grid;
    let inset = cfg.safety.safety_radius_m + grid.dx.hypot(grid.dy);
    // the AOI before the fit (the model spans the grid's extent): a mistake in it, or a fit far
    // larger than the AOI needs, is named before minutes of fitting
    let area = resolve_aoi(cfg, grid.extent(), terrain.georef.as_ref(), inset)?;
    check_fit_size(cfg, grid, &area.rect, terrain.georef.as_ref())?;
    check_cell_count(cfg, &res, area.rect)?;
    let fitted = fit_stage(cfg, grid, &dir, &mut timer)?;
    if cfg.aoi.is_none() {
        eprintln!(
            "[{}] no [aoi]: the terrain's extent less {inset:.1} m at each edge (the safety radius and a grid \
             diagonal, the clearance check's reach beyond a waypoint)",
            cfg.name
        );
    }
    let mut raw = RawTerrain::new(grid, &terrain.measured, terrain.dsm.as_deref())?;
    // A raster's surface model is terrain (its highest samples); a point cloud's is returns.
    let returns =
        terrain.read_report.as_ref().is_some_and(|r| matches!(r.format, TerrainFormat::Las | TerrainFormat::Xyz));
    if !returns {
        raw = raw.surface_is_terrain();
    }
    raw.fill_gaps(cfg.safety.fill_gaps_m);
    let planned = timer.time("waypoints", || {
        let env = Envelope::new(&raw, cfg.safety.safety_radius_m);
        let zones = resolve_no_fly(cfg, terrain.georef.as_ref())?;
        plan_stage(cfg, &res, fitted.surface.as_ref(), &area, &zones, &env)
    })?;
    log_plan(cfg, &planned);
    std::fs::create_dir_all(dir.join("logs")).map_err(|e| Error::io(dir.join("logs"), e))?;
    let mut instances = BTreeMap::new();
    for view in View::ALL {
        instances.insert(view, instance_of(cfg, &planned, view, 1)?);
    }
    // Fleet sizing on the vertical view decides the fleet when it is "auto". Its whole budget is a
    // tenth of a solve's time limit (2–60 s): the sizing is a wall-clock promise too.
    let sizing_settings = SolverSettings {
        time_limit_s: (0.1 * cfg.solver.time_limit_s).clamp(2.0, 60.0),
        log_file: None,
        ..cfg.solver.clone()
    };
    eprintln!("[{}] fleet sizing on {} waypoints (vertical view)…", cfg.name, instances[&View::Vertical].n());
    // a fixed fleet is probed too, so that the fewest found is never above the fleet the run flies
    let hint = match cfg.fleet.uavs {
        UavCount::Fixed(n) => Some(n),
        UavCount::Auto => None,
    };
    // With "auto" and a normal-view variant, the normal view is sized too, below the vertical's
    // answer as a hint, in what is left of the budget (the vertical gets 70 % of it): its legs
    // differ, and 14 UAVs that fly the vertical view of a 36-waypoint mission left its normal view
    // infeasible.
    let size_normal = matches!(cfg.fleet.uavs, UavCount::Auto) && cfg.variants.iter().any(|v| v.view() == View::Normal);
    let budget = sizing_settings.time_limit_s;
    let t_sizing = std::time::Instant::now();
    let vertical_settings =
        SolverSettings { time_limit_s: if size_normal { 0.7 * budget } else { budget }, ..sizing_settings.clone() };
    let (sizing, normal_uavs) = timer.time("fleet_sizing", || -> Result<_> {
        let v = routing::fleet_size_with_hint(&instances[&View::Vertical], &vertical_settings, hint)?;
        let mut normal = None;
        if size_normal && let Some(kv) = v.uavs {
            let left = (budget - t_sizing.elapsed().as_secs_f64()).max(0.5);
            let s = SolverSettings { time_limit_s: left, ..sizing_settings.clone() };
            normal = routing::fleet_size_with_hint(&instances[&View::Normal], &s, Some(kv))?.uavs;
        }
        Ok((v, normal))
    })?;
    let uavs = match cfg.fleet.uavs {
        UavCount::Fixed(n) => n,
        UavCount::Auto if normal_uavs.zip(sizing.uavs).is_some_and(|(n, v)| n > v) => {
            let n = normal_uavs.unwrap_or_default();
            eprintln!(
                "[{}] fleet sizing: the vertical view needs {} UAV(s), the normal view {n}: {n} fly both",
                cfg.name,
                sizing.uavs.unwrap_or_default()
            );
            n
        }
        UavCount::Auto => sizing.uavs.ok_or_else(|| {
            if sizing.timed_out {
                Error::input(
                    "fleet.uavs",
                    format!(
                        "\"auto\": fleet sizing found no feasible fleet within its {} s ({}); set fleet.uavs to a \
                         number, or raise solver.time_limit_s (sizing gets a tenth of it)",
                        sizing_settings.time_limit_s, sizing.why_not_fewer
                    ),
                )
            } else {
                Error::input(
                    "fleet.uavs",
                    format!("\"auto\": no fleet size can fly this mission: {}", sizing.why_not_fewer),
                )
            }
        })?,
    };
    for inst in instances.values_mut() {
        inst.fleet.uavs = uavs;
    }
    let fleet_sizing = FleetSizingSummary {
        view: View::Vertical.to_string(),
        min_uavs: sizing.uavs,
        fewer_infeasible_because: sizing.proven.then(|| sizing.why_not_fewer.clone()),
        why_not_proven: (!sizing.proven && sizing.uavs.is_some()).then(|| sizing.why_not_fewer.clone()),
        timed_out: sizing.timed_out,
        attempts: sizing.attempts.iter().map(|a| (a.uavs, a.outcome.clone())).collect(),
        normal_view_min_uavs: normal_uavs,
    };

    let variants = solve_variants(cfg, &dir, &instances, &raw, &planned, &mut timer)?;

    // Outputs.
    write_plan_files(cfg, &dir, &planned, &instances)?;
    let fp = res.camera.footprint(res.altitude_m);
    let cells = &planned.cells;
    let summary = Summary {
        scenario: cfg.name.clone(),
        terrain_source: grid.source.clone(),
        terrain_points: grid.len(),
        terrain_filled_voids: grid.filled,
        altitude_m: res.altitude_m,
        gsd_m: res.camera.gsd_at(res.altitude_m),
        footprint_m: [fp.width_m, fp.height_m],
        cell_size_m: res.cell_m,
        cells: [cells.cols, cells.rows],
        waypoints: cells.len(),
        route_bound_m: planned.route_bound_m,
        speed_mps: cfg.fleet.speed_mps,
        endurance_s: cfg.fleet.endurance_s,
        depot: planned.depot,
        uavs,
        surface: match cfg.surface {
            SurfaceKind::Nurbs => "nurbs".into(),
            SurfaceKind::Bicubic => "bicubic".into(),
        },
        fit: fitted.summary.clone(),
        variants,
        fleet_sizing: Some(fleet_sizing),
        timings_s: timer.0.clone(),
        provenance: provenance(config_file, started),
        safety: Some(safety_summary(cfg, &planned, &raw, terrain.dsm.is_some())),
    };
    write_mission(&dir, &terrain, &planned)?;
    write_preview(&dir, &terrain, &planned, &area, fitted.errors.as_deref(), fitted.knots)?;
    let summary = tables_plots_exports(cfg, &dir, summary, &mut timer)?;
    staging.commit()?;
    Ok(summary)
}

/// The resolved `config.toml`, and per view `waypoints_<view>.csv` and `instance_<view>.json`.
fn write_plan_files(cfg: &Config, dir: &Path, planned: &Planned, instances: &BTreeMap<View, Instance>) -> Result<()> {
    let resolved_cfg = toml::to_string_pretty(cfg).map_err(|e| Error::input("config", e.to_string()))?;
    write_atomic(&dir.join("config.toml"), resolved_cfg.as_bytes())?;
    for (view, sw) in &planned.safe {
        write_atomic(&dir.join(format!("waypoints_{view}.csv")), waypoints_csv(&sw.waypoints).as_bytes())?;
        instances[view].save_json(&dir.join(format!("instance_{view}.json")))?;
    }
    Ok(())
}

/// Saves `summary.json`, then the tables, plots and exports from the files just saved (not from
/// memory), and saves the summary again with the plots' time.
fn tables_plots_exports(cfg: &Config, dir: &Path, summary: Summary, timer: &mut Timer) -> Result<Summary> {
    write_json(&dir.join("summary.json"), &summary)?;
    timer.time("tables", || super::tables::write_tables(dir).map(|_| ()))?;
    eprintln!("[{}] plots…", cfg.name);
    let t = Instant::now();
    super::plots::render_all(dir)?;
    let mut summary = summary;
    summary.timings_s.insert("plots".into(), t.elapsed().as_secs_f64());
    let nothing_to_fly = summary.variants.iter().all(|v| v.routes.is_empty());
    for f in &cfg.export.formats {
        match export_results_with(dir, *f, None, None, &cfg.export.options) {
            // Nothing to fly: the results (the statuses and why) are the run's answer, as they
            // are without exports (a sweep point past the fleet's reach is a result, not a failure).
            Err(e) if nothing_to_fly => {
                eprintln!("[{}] warning: no mission files written: {e}", cfg.name);
                break;
            }
            r => {
                r?;
            }
        }
    }
    write_json(&dir.join("summary.json"), &summary)?;
    Ok(summary)
}

/// How the plan came out per view, on stderr.
fn log_plan(cfg: &Config, planned: &Planned) {
    for (view, sw) in &planned.safe {
        eprintln!(
            "[{}] {view}: {} waypoints, {} repaired, {} cells dropped; legs: {} raised, {} with no direct path",
            cfg.name,
            sw.waypoints.len(),
            sw.repairs.len(),
            sw.dropped.len(),
            planned.legs[view].raised.len(),
            planned.legs[view].forbidden.len()
        );
    }
}

/// Solves every variant of the config on its view's instance, checks each route set as flown,
/// and writes its routes, flights and log into `dir`.
fn solve_variants(
    cfg: &Config,
    dir: &Path,
    instances: &BTreeMap<View, Instance>,
    raw: &RawTerrain,
    planned: &Planned,
    timer: &mut Timer,
) -> Result<Vec<VariantResult>> {
    let mut variants = Vec::new();
    for v in &cfg.variants {
        let inst = &instances[&v.view()];
        let settings = SolverSettings {
            log_file: Some(dir.join("logs").join(format!("{}.log", v.as_str()))),
            ..cfg.solver.clone()
        };
        eprintln!(
            "[{}] {}: {} formulation, time limit {} s…",
            cfg.name,
            v.as_str(),
            settings.formulation,
            settings.time_limit_s
        );
        let mut r = timer.time(&format!("solve_{}", v.as_str()), || routing::solve(inst, v.objective(), &settings))?;
        let flights = verify_flights(raw, planned, cfg, v.view(), inst, &mut r);
        eprintln!(
            "[{}] {}: {} objective {} bound {}{} gap {} checked {} ({:.1} s)",
            cfg.name,
            v.as_str(),
            r.status,
            r.objective_value.map(|x| format!("{x:.2}")).unwrap_or_else(|| "-".into()),
            r.bound.map(|x| format!("{x:.2}")).unwrap_or_else(|| "-".into()),
            r.bound_source.as_deref().map(|b| format!(" ({b})")).unwrap_or_default(),
            r.gap.map(|g| format!("{:.3}%", 100.0 * g)).unwrap_or_else(|| "-".into()),
            r.checked,
            r.seconds
        );
        write_json(&dir.join(format!("routes_{}.json", v.as_str())), &r)?;
        write_atomic(&dir.join(format!("routes_{}.csv", v.as_str())), routes_csv(inst, &r.routes).as_bytes())?;
        write_json_compact(
            &dir.join(format!("flight_{}.json", v.as_str())),
            &FlightFile { variant: v.as_str().to_string(), view: v.view(), routes: flights.clone() },
        )?;
        if let Some(w) = agl_warning(cfg, v.as_str(), &flights, [raw.dx, raw.dy]) {
            eprintln!("[{}] warning: {w}", cfg.name);
        }
        variants.push(variant_result(v, inst, &r, &flights, planned));
    }
    Ok(variants)
}

/// The warning when a variant's routes, as flown, rise higher above the raw ground than
/// `safety.max_agl_m` (which bounds the planned altitude; raised legs over valleys and the
/// normal view's offsets can climb above it), naming the route and the height.
/// On a grid much coarser than the safety radius the clearance envelope (the highest sample
/// within the radius and a cell diagonal) is what lifts the flight: the warning says so, with
/// the `read.cell_m` that resamples it.
fn agl_warning(cfg: &Config, variant: &str, flights: &[FlownRoute], spacing: [f64; 2]) -> Option<String> {
    let limit = cfg.safety.max_agl_m;
    let (uav, agl) =
        flights.iter().filter_map(|f| f.max_agl_m.map(|a| (f.uav, a))).max_by(|a, b| a.1.total_cmp(&b.1))?;
    let r = cfg.safety.safety_radius_m;
    let diag = spacing[0].hypot(spacing[1]);
    let coarse = if diag > 5.0 * r.max(5.0) {
        format!(
            "; the terrain grid ({:.0} × {:.0} m) is coarse for the clearance envelope, which plans over the highest sample \
             within {:.0} m of each point flown: terrain.read.cell_m = {:.0} resamples it and flies closer to the \
             planned altitude",
            spacing[0],
            spacing[1],
            r + diag,
            r.max(5.0).round()
        )
    } else {
        String::new()
    };
    (agl > limit + 0.5).then(|| {
        format!(
            "{variant}: UAV {uav} flies up to {agl:.1} m above the raw ground, above safety.max_agl_m = {limit} m \
             (the limit bounds the planned altitude; raised legs over low ground and normal-view offsets climb \
             above it): check it against your airspace limit (each route's max_agl_m is in summary.json){coarse}"
        )
    })
}

/// `mission.json`: what exports need of the run.
fn write_mission(dir: &Path, terrain: &LoadedTerrain, planned: &Planned) -> Result<()> {
    let cells = &planned.cells;
    let mission = MissionFile {
        georef: terrain.georef.clone(),
        depot: planned.depot,
        takeoff_ground_z: planned.takeoff_ground[2],
        cells: (0..cells.rows)
            .flat_map(|r| (0..cells.cols).map(move |c| (c, r)))
            .map(|(c, r)| cells.cell_rect(c, r))
            .collect(),
        waypoints: planned.safe.iter().map(|(v, s)| (*v, s.waypoints.clone())).collect(),
        read_report: terrain.read_report.clone(),
    };
    let text = serde_json::to_string(&mission).map_err(|e| Error::input("mission", e.to_string()))?;
    write_atomic(&dir.join("mission.json"), text.as_bytes())?;
    Ok(())
}

/// `terrain_preview.json` (with the dropped cells, AOI polygon, no-fly zones and knots) and, for
/// point clouds, `dtm.tif` and `dsm.tif`.
fn write_preview(
    dir: &Path,
    terrain: &LoadedTerrain,
    planned: &Planned,
    area: &Area,
    fit_errors: Option<&[f64]>,
    knots: Option<(Vec<f64>, Vec<f64>)>,
) -> Result<()> {
    let (grid, cells) = (&terrain.grid, &planned.cells);
    let mut preview = terrain_preview(grid, cells, fit_errors);
    preview.dropped = planned.safe.values().flat_map(|s| s.dropped.iter().map(|d| d.id)).collect();
    preview.dropped.sort_unstable();
    preview.dropped.dedup();
    if let Some(p) = &area.polygon {
        preview.polygon = std::iter::once(p.outer.clone()).chain(p.holes.iter().cloned()).collect();
    }
    preview.no_fly = planned.zones.iter().map(|z| z.1.outer.clone()).collect();
    let point_cloud = terrain.read_report.as_ref().is_some_and(|r| r.dsm_points > 0);
    if let (true, Some(dsm)) = (point_cloud, &terrain.dsm) {
        // The DTM and DSM the mission was checked against, for a GIS, and the canopy plot.
        let dtm: Vec<f64> = (0..grid.len()).map(|k| if terrain.measured[k] { grid.z[k] } else { f64::NAN }).collect();
        crate::export::raster::write_geotiff(&dir.join("dtm.tif"), grid, &dtm, terrain.georef.as_ref())?;
        crate::export::raster::write_geotiff(&dir.join("dsm.tif"), grid, dsm, terrain.georef.as_ref())?;
        let above: Vec<f64> =
            (0..grid.len()).map(|k| if (dsm[k] - dtm[k]).is_finite() { dsm[k] - dtm[k] } else { 0.0 }).collect();
        preview.dsm_above_dtm = Some(downsample(grid, &above));
    }
    if let Some((kx, ky)) = knots {
        preview.knots_x = Some(kx);
        preview.knots_y = Some(ky);
    }
    let text = serde_json::to_string(&preview).map_err(|e| Error::input("preview", e.to_string()))?;
    write_atomic(&dir.join("terrain_preview.json"), text.as_bytes())?;
    Ok(())
}

/// A variant's entry in `summary.json`, with each route's clearance and endurance as flown.
fn variant_result(v: &Variant, inst: &Instance, r: &SolveResult, flights: &[FlownRoute], p: &Planned) -> VariantResult {
    let climb = p.depot[2] - p.takeoff_ground[2];
    let e = &p.endurance;
    VariantResult {
        row: ResultRow::of_solve(v.as_str(), r),
        objective: r.objective.to_string(),
        view: v.view().to_string(),
        formulation: r.formulation.to_string(),
        bound_source: r.bound_source.clone(),
        routes: r
            .routes
            .iter()
            .zip(flights)
            .map(|(rt, f)| {
                let t = e.route_time_s(rt.length_m, climb, climb);
                RouteSummary {
                    uav: rt.uav,
                    waypoint_ids: rt.waypoint_ids(inst),
                    length_m: rt.length_m,
                    time_s: rt.time_s(inst),
                    min_clearance_m: f.lowest.map(|l| l.clearance_m),
                    min_clearance_at: f.lowest.map(|l| l.at),
                    max_agl_m: f.max_agl_m,
                    flight_time_s: Some(t),
                    endurance_used: Some(t / e.endurance_s),
                    endurance_used_of_usable: Some(t / e.usable_s()),
                }
            })
            .collect(),
    }
}

/// What the clearance stage did, for `summary.json`.
fn safety_summary(cfg: &Config, p: &Planned, raw: &RawTerrain, dsm: bool) -> SafetySummary {
    SafetySummary {
        settings: cfg.safety,
        endurance: p.endurance,
        view_normal: cfg.mission.view_normal,
        takeoff_ground_m: p.takeoff_ground[2],
        climb_m: p.depot[2] - p.takeoff_ground[2],
        dsm,
        unknown_nodes: raw.top.iter().filter(|v| !v.is_finite()).count(),
        gaps_filled: raw.gaps_filled,
        views: p
            .safe
            .iter()
            .map(|(view, s)| ViewSafety {
                view: view.to_string(),
                waypoints: s.waypoints.len(),
                min_waypoint_clearance_m: s.min_clearance_m,
                repairs: s.repairs.clone(),
                dropped: s.dropped.clone(),
                raised_legs: p.legs[view].raised.len(),
                forbidden_legs: p.legs[view].forbidden.len(),
                detour_legs: p.legs[view].detours.len(),
            })
            .collect(),
        depot_lifted: p.depot_lifted,
    }
}

/// Provenance of this process.
pub fn provenance(config_file: &Path, started_unix_s: u64) -> Provenance {
    let git = std::process::Command::new("git")
        .args(["describe", "--always", "--dirty"])
        .output()
        .ok()
        .filter(|o| o.status.success())
        .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string());
    Provenance {
        terraplan_version: env!("CARGO_PKG_VERSION").to_string(),
        highs: "HiGHS 1.16 (crate highs 2.4, built from source)".to_string(),
        config_file: config_file.display().to_string(),
        started_unix_s,
        host_threads: std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1),
        git,
    }
}

/// Every how many nodes the preview keeps one (at most 160 per side).
fn preview_step(grid: &GridCloud) -> usize {
    grid.nx.max(grid.ny).div_ceil(160).max(1)
}

/// `v` (one value per grid node) at the preview's nodes.
fn downsample(grid: &GridCloud, v: &[f64]) -> Vec<f64> {
    let step = preview_step(grid);
    (0..grid.ny).step_by(step).flat_map(|j| (0..grid.nx).step_by(step).map(move |i| v[j * grid.nx + i])).collect()
}

/// A copy of the grid down-sampled to at most 160 nodes per side, with the AOI and cells, and
/// the signed fit error (surface − data) per full-resolution node when given.
pub fn terrain_preview(grid: &GridCloud, cells: &CellGrid, fit_error: Option<&[f64]>) -> TerrainPreview {
    let step = preview_step(grid);
    let xs: Vec<usize> = (0..grid.nx).step_by(step).collect();
    let ys: Vec<usize> = (0..grid.ny).step_by(step).collect();
    let pick = |v: &[f64]| downsample(grid, v);
    let histogram = fit_error.map(|e| {
        // the data points only: a filled node is not data (its error is not a fit error)
        let data = || e.iter().enumerate().filter(|(k, _)| grid.is_known(*k)).map(|(_, v)| *v);
        let lim = data().fold(0.0f64, |m, v| m.max(v.abs())).max(1e-9);
        let bins = 40;
        let w = 2.0 * lim / bins as f64;
        let mut h = vec![0usize; bins];
        for v in data() {
            h[(((v + lim) / w) as usize).min(bins - 1)] += 1;
        }
        h.into_iter().enumerate().map(|(k, c)| (-lim + k as f64 * w, -lim + (k + 1) as f64 * w, c)).collect()
    });
    let a = cells.aoi;
    TerrainPreview {
        nx: xs.len(),
        ny: ys.len(),
        x0: grid.x0,
        y0: grid.y0,
        dx: grid.dx * step as f64,
        dy: grid.dy * step as f64,
        z: pick(&grid.z),
        fit_error: fit_error.map(pick),
        fit_error_histogram: histogram,
        knots_x: None,
        knots_y: None,
        dropped: Vec::new(),
        dsm_above_dtm: None,
        polygon: Vec::new(),
        no_fly: Vec::new(),
        aoi: [a.x_min, a.y_min, a.x_max, a.y_max],
        cells: (0..cells.rows)
            .flat_map(|r| (0..cells.cols).map(move |c| (c, r)))
            .map(|(c, r)| {
                let q = cells.cell_rect(c, r);
                [q.x_min, q.y_min, q.x_max, q.y_max]
            })
            .collect(),
    }
}

/// One row per route stop: `uav,order,waypoint_id,x,y,z` (the depot, id `depot`, first and last).
pub fn routes_csv(inst: &Instance, routes: &[Route]) -> String {
    let mut s = String::from("uav,order,waypoint_id,x,y,z\n");
    let d = inst.depot;
    for r in routes {
        s.push_str(&format!("{},0,depot,{:.3},{:.3},{:.3}\n", r.uav, d[0], d[1], d[2]));
        for (k, &node) in r.nodes.iter().enumerate() {
            let p = inst.waypoints[node - 1];
            s.push_str(&format!(
                "{},{},{},{:.3},{:.3},{:.3}\n",
                r.uav,
                k + 1,
                inst.waypoint_ids[node - 1],
                p[0],
                p[1],
                p[2]
            ));
        }
        s.push_str(&format!("{},{},depot,{:.3},{:.3},{:.3}\n", r.uav, r.nodes.len() + 1, d[0], d[1], d[2]));
    }
    s
}

/// `id,x,y,z,view,pitch_deg,heading_deg` plus the cell and ground height.
pub fn waypoints_csv(wps: &[Waypoint]) -> String {
    let mut s = String::from("id,x,y,z,view,pitch_deg,heading_deg,col,row,ground_z\n");
    for w in wps {
        s.push_str(&format!(
            "{},{:.3},{:.3},{:.3},{},{:.3},{:.3},{},{},{:.3}\n",
            w.id,
            w.position[0],
            w.position[1],
            w.position[2],
            w.view,
            w.pitch_deg,
            w.heading_deg,
            w.col,
            w.row,
            w.ground[2]
        ));
    }
    s
}
