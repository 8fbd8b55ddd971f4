//! `terraplan run`: the pipeline end to end, writing into a staging folder that is renamed into
//! place only when every stage succeeded.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

use super::config::{Config, SurfaceKind, TerrainConfig, UavCount};
use super::results::{
    FitSummary, FleetSizingSummary, Provenance, RouteSummary, Summary, TerrainPreview, VariantResult,
};
use crate::export::geo::GeoRef;
use crate::export::mission::{ExportFormat, ExportOptions};
use crate::export::{write_atomic, write_json};
use crate::mission::{CellGrid, View, Waypoint, depot, scanning_waypoints};
use crate::routing::{self, Fleet, Instance, Route, SolverSettings};
use crate::terrain::readers::{ReadReport, read_terrain};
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
/// `routes_<variant>.json` and validates them against `mission.json` before writing anything
/// (see [`crate::export::mission::export_saved_run`]).
pub fn export_results_with(
    results: &Path,
    fmt: ExportFormat,
    variant: Option<&str>,
    out: Option<&Path>,
    opts: &ExportOptions,
) -> Result<Vec<PathBuf>> {
    crate::export::mission::export_saved_run(results, fmt, variant, out, opts)
}

/// Loads or generates the terrain grid of a config.
pub fn load_terrain(cfg: &Config) -> Result<LoadedTerrain> {
    match &cfg.terrain {
        TerrainConfig::Synthetic { .. } => {
            let grid = cfg.synthetic_spec().expect("synthetic").generate()?;
            let measured = vec![true; grid.len()];
            Ok(LoadedTerrain { grid, georef: None, read_report: None, measured, dsm: None })
        }
        TerrainConfig::File { path, read } => {
            let p = cfg.resolve_path(path);
            let d = read_terrain(&p, read)?;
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

/// The AOI in local metres: as given, converted from latitude/longitude, or the whole extent.
pub fn resolve_aoi(cfg: &Config, extent: Rect, georef: Option<&GeoRef>) -> Result<Rect> {
    let aoi = match (cfg.aoi_rect(), cfg.aoi.and_then(|a| a.geographic())) {
        (Some(r), _) => r,
        (None, Some(w)) => {
            let g = georef.ok_or_else(|| {
                Error::input("aoi", "given in latitude/longitude, but the terrain has no georeference")
            })?;
            g.window_to_local(&w)?
        }
        (None, None) => extent,
    };
    Ok(aoi)
}

/// Runs the pipeline for `cfg` into `out` (the config's output folder when `None`).
pub fn run(cfg: &Config, config_file: &Path, out: Option<&Path>) -> Result<Summary> {
    let out: PathBuf = out.map(Path::to_path_buf).unwrap_or_else(|| cfg.output_dir());
    let started = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map(|d| d.as_secs()).unwrap_or(0);
    let staging = Staging::new(&out)?;
    let mut timer = Timer(BTreeMap::new());
    let res = cfg.resolve()?;

    let terrain = timer.time("terrain", || load_terrain(cfg))?;
    let grid = terrain.grid.clone();
    let mut fit_summary = None;
    let mut fit_errors = None;
    let mut fit_knots = None;
    let surface: Box<dyn Surface> = match cfg.surface {
        SurfaceKind::Bicubic => Box::new(GridSampler::new(grid.clone())),
        SurfaceKind::Nurbs => {
            eprintln!(
                "[{}] fitting a NURBS surface to {} points (E = {} m)…",
                cfg.name,
                grid.len(),
                cfg.fit.tolerance_m
            );
            let t = Instant::now();
            let (surf, report) = timer.time("fit", || crate::nurbs::fit_grid(&grid, &cfg.fit))?;
            let secs = t.elapsed().as_secs_f64();
            eprintln!(
                "[{}] fit: {} × {} control points, vertical RMSE {:.3} m, max {:.3} m ({:.1} s)",
                cfg.name, report.control_grid[0], report.control_grid[1], report.rmse_vertical, report.max_error, secs
            );
            write_json(&staging.path().join("fit_report.json"), &report)?;
            write_atomic(&staging.path().join("fit_report.txt"), report.to_text().as_bytes())?;
            surf.save_json(&staging.path().join("surface.json"))?;
            fit_summary = Some(FitSummary {
                control_points: report.control_grid,
                degrees: [report.degree_u, report.degree_v],
                tolerance_m: report.tolerance_m,
                mse_inversion_m2: report.mse_inversion.unwrap_or(f64::NAN),
                rmse_vertical_m: report.rmse_vertical,
                rmse_truth_m: report.rmse_truth,
                max_error_m: report.max_error,
                seconds: secs,
            });
            fit_errors = Some(crate::nurbs::error_grid(&surf, &grid));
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
            fit_knots = Some((distinct(surf.knots_u(), u0, u1), distinct(surf.knots_v(), v0, v1)));
            Box::new(surf)
        }
    };
    let extent = surface.extent();
    let aoi = resolve_aoi(cfg, extent, terrain.georef.as_ref())?;
    let (cells, waypoints, depot_node) = timer.time("waypoints", || {
        let cells = CellGrid::cover(aoi, res.cell_m)?;
        let mut wps = BTreeMap::new();
        for view in View::ALL {
            wps.insert(view, scanning_waypoints(surface.as_ref(), &cells, res.altitude_m, view)?);
        }
        let takeoff = cfg.fleet.takeoff.unwrap_or([(aoi.x_min + aoi.x_max) / 2.0, (aoi.y_min + aoi.y_max) / 2.0]);
        let d = depot(surface.as_ref(), takeoff, res.altitude_m)?;
        Ok((cells, wps, d))
    })?;
    // Instances: the vertical view decides the fleet size when it is "auto".
    let make_instances = |uavs: usize| -> Result<BTreeMap<View, Instance>> {
        let mut m = BTreeMap::new();
        for (view, wps) in &waypoints {
            let fleet = Fleet { uavs, route_bound_m: res.route_bound_m, speed_mps: cfg.fleet.speed_mps };
            let inst = Instance::new(
                format!("{}-{}", cfg.name, view),
                depot_node,
                wps.iter().map(|w| w.position).collect(),
                wps.iter().map(|w| w.id).collect(),
                fleet,
            )?;
            m.insert(*view, inst);
        }
        Ok(m)
    };
    let dir = staging.path().to_path_buf();
    std::fs::create_dir_all(dir.join("logs")).map_err(|e| Error::io(dir.join("logs"), e))?;
    let mut instances = timer.time("distances", || make_instances(1))?;
    let sizing_settings =
        SolverSettings { time_limit_s: cfg.solver.time_limit_s.min(60.0), log_file: None, ..cfg.solver.clone() };
    eprintln!("[{}] fleet sizing on {} waypoints (vertical view)…", cfg.name, cells.len());
    let sizing = timer.time("fleet_sizing", || routing::fleet_size(&instances[&View::Vertical], &sizing_settings))?;
    let uavs = match cfg.fleet.uavs {
        UavCount::Fixed(n) => n,
        UavCount::Auto => sizing.uavs.ok_or_else(|| {
            Error::input(
                "fleet.uavs",
                format!("\"auto\": no fleet size can fly this mission: {}", sizing.why_not_fewer),
            )
        })?,
    };
    for inst in instances.values_mut() {
        inst.fleet.uavs = uavs;
    }
    let fleet_sizing = FleetSizingSummary {
        view: View::Vertical.to_string(),
        min_uavs: sizing.uavs,
        fewer_infeasible_because: sizing.proven.then(|| sizing.why_not_fewer.clone()),
    };

    // The variants.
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
        let r = timer.time(&format!("solve_{}", v.as_str()), || routing::solve(inst, v.objective(), &settings))?;
        eprintln!(
            "[{}] {}: {} objective {} bound {} gap {} checked {} ({:.1} s)",
            cfg.name,
            v.as_str(),
            r.status,
            r.objective_value.map(|x| format!("{x:.2}")).unwrap_or_else(|| "-".into()),
            r.bound.map(|x| format!("{x:.2}")).unwrap_or_else(|| "-".into()),
            r.gap.map(|g| format!("{:.3}%", 100.0 * g)).unwrap_or_else(|| "-".into()),
            r.checked,
            r.seconds
        );
        write_json(&dir.join(format!("routes_{}.json", v.as_str())), &r)?;
        write_atomic(&dir.join(format!("routes_{}.csv", v.as_str())), routes_csv(inst, &r.routes).as_bytes())?;
        variants.push(VariantResult {
            variant: v.as_str().to_string(),
            objective: r.objective.to_string(),
            view: v.view().to_string(),
            formulation: r.formulation.to_string(),
            status: r.status.to_string(),
            objective_value: r.objective_value,
            bound: r.bound,
            gap: r.gap,
            checked: r.checked,
            seconds: r.seconds,
            routes: r
                .routes
                .iter()
                .map(|rt| RouteSummary {
                    uav: rt.uav,
                    waypoint_ids: rt.waypoint_ids(inst),
                    length_m: rt.length_m,
                    time_s: rt.time_s(inst),
                })
                .collect(),
        });
    }

    // Outputs.
    let resolved_cfg = toml::to_string_pretty(cfg).map_err(|e| Error::input("config", e.to_string()))?;
    write_atomic(&dir.join("config.toml"), resolved_cfg.as_bytes())?;
    for (view, wps) in &waypoints {
        write_atomic(&dir.join(format!("waypoints_{view}.csv")), waypoints_csv(wps).as_bytes())?;
        instances[view].save_json(&dir.join(format!("instance_{view}.json")))?;
    }
    let fp = res.camera.footprint(res.altitude_m);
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
        route_bound_m: res.route_bound_m,
        speed_mps: cfg.fleet.speed_mps,
        endurance_s: cfg.fleet.endurance_s,
        depot: depot_node,
        uavs,
        surface: match cfg.surface {
            SurfaceKind::Nurbs => "nurbs".into(),
            SurfaceKind::Bicubic => "bicubic".into(),
        },
        fit: fit_summary,
        variants,
        fleet_sizing: Some(fleet_sizing),
        timings_s: timer.0.clone(),
        provenance: provenance(config_file, started),
    };
    let mission = MissionFile {
        georef: terrain.georef.clone(),
        depot: depot_node,
        takeoff_ground_z: depot_node[2] - res.altitude_m,
        cells: (0..cells.rows)
            .flat_map(|r| (0..cells.cols).map(move |c| (c, r)))
            .map(|(c, r)| cells.cell_rect(c, r))
            .collect(),
        waypoints: waypoints.clone(),
        read_report: terrain.read_report.clone(),
    };
    let text = serde_json::to_string(&mission).map_err(|e| Error::input("mission", e.to_string()))?;
    write_atomic(&dir.join("mission.json"), text.as_bytes())?;
    let mut preview = terrain_preview(&grid, &cells, fit_errors.as_deref());
    if let Some((kx, ky)) = fit_knots {
        preview.knots_x = Some(kx);
        preview.knots_y = Some(ky);
    }
    let text = serde_json::to_string(&preview).map_err(|e| Error::input("preview", e.to_string()))?;
    write_atomic(&dir.join("terrain_preview.json"), text.as_bytes())?;
    write_json(&dir.join("summary.json"), &summary)?;
    // Tables and plots, from the files just saved (not from memory).
    timer.time("tables", || super::tables::write_tables(&dir).map(|_| ()))?;
    eprintln!("[{}] plots…", cfg.name);
    let t = Instant::now();
    super::plots::render_all(&dir)?;
    let mut summary = summary;
    summary.timings_s.insert("plots".into(), t.elapsed().as_secs_f64());
    for f in &cfg.export.formats {
        export_results_with(&dir, *f, None, None, &cfg.export.options)?;
    }
    write_json(&dir.join("summary.json"), &summary)?;
    staging.commit()?;
    Ok(summary)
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

/// A copy of the grid down-sampled to at most 160 nodes per side, with the AOI and cells, and
/// the signed fit error (surface − data) per full-resolution node when given.
pub fn terrain_preview(grid: &GridCloud, cells: &CellGrid, fit_error: Option<&[f64]>) -> TerrainPreview {
    let step = grid.nx.max(grid.ny).div_ceil(160).max(1);
    let xs: Vec<usize> = (0..grid.nx).step_by(step).collect();
    let ys: Vec<usize> = (0..grid.ny).step_by(step).collect();
    let pick =
        |v: &[f64]| -> Vec<f64> { ys.iter().flat_map(|&j| xs.iter().map(move |&i| v[j * grid.nx + i])).collect() };
    let histogram = fit_error.map(|e| {
        let lim = e.iter().fold(0.0f64, |m, v| m.max(v.abs())).max(1e-9);
        let bins = 40;
        let w = 2.0 * lim / bins as f64;
        let mut h = vec![0usize; bins];
        for v in e {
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

/// A sibling staging folder `.<name>.partial-<pid>` that replaces the output folder on
/// [`Staging::commit`] and is removed if dropped uncommitted, so a failed run leaves nothing
/// half-written (and an earlier complete result stays in place).
pub struct Staging {
    tmp: PathBuf,
    target: PathBuf,
    done: bool,
}

impl Staging {
    pub fn new(target: &Path) -> Result<Self> {
        let parent = target.parent().filter(|p| !p.as_os_str().is_empty()).unwrap_or(Path::new("."));
        std::fs::create_dir_all(parent).map_err(|e| Error::io(parent, e))?;
        let name = target.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_else(|| "out".into());
        let tmp = parent.join(format!(".{name}.partial-{}", std::process::id()));
        if tmp.exists() {
            std::fs::remove_dir_all(&tmp).map_err(|e| Error::io(&tmp, e))?;
        }
        std::fs::create_dir_all(&tmp).map_err(|e| Error::io(&tmp, e))?;
        Ok(Staging { tmp, target: target.to_path_buf(), done: false })
    }
    pub fn path(&self) -> &Path {
        &self.tmp
    }
    /// Moves the staged folder into place, replacing an older one.
    pub fn commit(mut self) -> Result<()> {
        if self.target.exists() {
            let old = self.tmp.with_extension("old");
            std::fs::rename(&self.target, &old).map_err(|e| Error::io(&self.target, e))?;
            std::fs::rename(&self.tmp, &self.target).map_err(|e| Error::io(&self.target, e))?;
            std::fs::remove_dir_all(&old).map_err(|e| Error::io(&old, e))?;
        } else {
            std::fs::rename(&self.tmp, &self.target).map_err(|e| Error::io(&self.target, e))?;
        }
        self.done = true;
        Ok(())
    }
}

impl Drop for Staging {
    fn drop(&mut self) {
        if !self.done {
            let _ = std::fs::remove_dir_all(&self.tmp);
        }
    }
}
