//! `terraplan run`: the pipeline end to end, writing into a staging folder that is renamed into
//! place only when every stage succeeded.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

use serde::Serialize;

use super::config::{Config, TerrainConfig, UavCount};
use crate::export::write_atomic;
use crate::mission::{CellGrid, View, Waypoint, depot, scanning_waypoints};
use crate::routing::{Fleet, Instance};
use crate::terrain::{GridCloud, GridSampler, Surface};
use crate::{Error, Result};

/// Provenance recorded beside every result.
#[derive(Debug, Clone, Serialize)]
pub struct Provenance {
    pub terraplan_version: &'static str,
    pub highs_crate: &'static str,
    pub config_file: String,
    pub started_unix_s: u64,
    pub host_threads: usize,
}

/// What `summary.json` holds.
#[derive(Debug, Clone, Serialize)]
pub struct Summary {
    pub scenario: String,
    pub terrain_source: String,
    pub terrain_points: usize,
    pub terrain_filled_voids: usize,
    pub altitude_m: f64,
    pub gsd_m: f64,
    pub footprint_m: [f64; 2],
    pub cell_size_m: [f64; 2],
    pub cells: [usize; 2],
    pub waypoints: usize,
    pub route_bound_m: f64,
    pub depot: [f64; 3],
    pub uavs: Option<usize>,
    pub timings_s: BTreeMap<String, f64>,
    pub provenance: Provenance,
}

/// Everything the pipeline produced before routing, kept in memory for the later stages.
pub struct Prepared {
    pub grid: GridCloud,
    pub surface: Box<dyn Surface>,
    pub cells: CellGrid,
    pub depot: [f64; 3],
    pub waypoints: BTreeMap<View, Vec<Waypoint>>,
    pub instances: BTreeMap<View, Instance>,
}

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

/// Loads or generates the terrain grid of a config.
pub fn load_terrain(cfg: &Config) -> Result<GridCloud> {
    match &cfg.terrain {
        TerrainConfig::Synthetic { .. } => cfg.synthetic_spec().expect("synthetic").generate(),
        TerrainConfig::File { path } => {
            let p = cfg.resolve_path(path);
            Err(Error::input("terrain.path", format!("{}: file terrain readers are not available yet", p.display())))
        }
    }
}

/// Runs the pipeline for `cfg` into `out` (the config's output folder when `None`).
pub fn run(cfg: &Config, config_file: &Path, out: Option<&Path>) -> Result<Summary> {
    let out: PathBuf = out.map(Path::to_path_buf).unwrap_or_else(|| cfg.output_dir());
    let started = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map(|d| d.as_secs()).unwrap_or(0);
    let staging = Staging::new(&out)?;
    let mut timer = Timer(BTreeMap::new());
    let res = cfg.resolve()?;

    let grid = timer.time("terrain", || load_terrain(cfg))?;
    let surface: Box<dyn Surface> = Box::new(GridSampler::new(grid.clone()));
    let extent = surface.extent();
    let aoi = cfg.aoi_rect().unwrap_or(extent);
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
    let uavs = match cfg.fleet.uavs {
        UavCount::Fixed(n) => Some(n),
        UavCount::Auto => None,
    };
    let instances = timer.time("distances", || {
        let mut m = BTreeMap::new();
        for (view, wps) in &waypoints {
            let fleet = Fleet { uavs: uavs.unwrap_or(1), route_bound_m: res.route_bound_m, speed_mps: cfg.fleet.speed_mps };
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
    })?;

    // Outputs.
    let dir = staging.path();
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
        depot: depot_node,
        uavs,
        timings_s: timer.0.clone(),
        provenance: Provenance {
            terraplan_version: env!("CARGO_PKG_VERSION"),
            highs_crate: "highs 2.4 (HiGHS 1.16 built from source)",
            config_file: config_file.display().to_string(),
            started_unix_s: started,
            host_threads: std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1),
        },
    };
    let text = serde_json::to_string_pretty(&summary).map_err(|e| Error::input("summary", e.to_string()))?;
    write_atomic(&dir.join("summary.json"), text.as_bytes())?;
    staging.commit()?;
    let _ = Prepared { grid, surface, cells, depot: depot_node, waypoints, instances };
    Ok(summary)
}

/// `id,x,y,z,view,pitch_deg,heading_deg` plus the cell and ground height.
pub fn waypoints_csv(wps: &[Waypoint]) -> String {
    let mut s = String::from("id,x,y,z,view,pitch_deg,heading_deg,col,row,ground_z\n");
    for w in wps {
        s.push_str(&format!(
            "{},{:.3},{:.3},{:.3},{},{:.3},{:.3},{},{},{:.3}\n",
            w.id, w.position[0], w.position[1], w.position[2], w.view, w.pitch_deg, w.heading_deg, w.col, w.row, w.ground[2]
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
