//! The saved results of a run: what `summary.json` and its sibling files hold. Tables, plots,
//! reports and regression checks read these files back; they never use in-memory state.

use std::collections::BTreeMap;
use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::routing::SolveResult;
use crate::{Error, Result};

/// Provenance recorded beside every result.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Provenance {
    pub terraplan_version: String,
    pub highs: String,
    pub config_file: String,
    pub started_unix_s: u64,
    pub host_threads: usize,
    /// `git describe --always --dirty` of the working tree, when available.
    #[serde(default)]
    pub git: Option<String>,
}

/// One UAV's route in a variant.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
pub struct RouteSummary {
    /// 1-based UAV number.
    pub uav: usize,
    /// Waypoint ids (as in `waypoints_<view>.csv`) in flying order; the depot is implied at both ends.
    pub waypoint_ids: Vec<usize>,
    pub length_m: f64,
    /// Scanning time = length / speed.
    pub time_s: f64,
    /// Lowest clearance over the raw terrain along the route as flown (take-off column, legs,
    /// raised legs and detours), and where; from the independent clearance check.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub min_clearance_m: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub min_clearance_at: Option<[f64; 3]>,
    /// Highest height above the raw ground along the route, metres.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_agl_m: Option<f64>,
    /// Time in the air: climb, transit, holds and descent (the endurance model's), seconds.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub flight_time_s: Option<f64>,
    /// Share of the battery the route uses, and share of the battery less the reserve.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub endurance_used: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub endurance_used_of_usable: Option<f64>,
}

/// How one variant's solve ended: the figures that `summary.json`, the baselines, the times
/// tables and the sweep rows all carry, defined once. On disk it is flattened into its holder:
/// each variant record of `summary.json`, each variant of a baseline (without `seconds`: a time
/// is not a regression) and each row of `sweep.json`; the scenario is the holder's.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ResultRow {
    /// e.g. `minsum-vertical`.
    pub variant: String,
    /// The solver's status, never collapsed (e.g. `optimal`, `time_limit_with_incumbent`).
    pub status: String,
    /// Objective of the routes returned (HiGHS's, or the heuristic's); `None` without routes.
    pub objective_value: Option<f64>,
    /// The solver's bound, and its relative gap as the solver reported it (a fraction).
    pub bound: Option<f64>,
    pub gap: Option<f64>,
    /// Whether the independent checker, and the clearance check as flown, accepted the routes.
    pub checked: bool,
    /// Wall time of the solve, seconds (absent from baselines).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub seconds: Option<f64>,
}

impl ResultRow {
    /// The row of a solve of `variant` (after the flown-route check has had its say on `checked`).
    pub fn of_solve(variant: &str, r: &SolveResult) -> ResultRow {
        ResultRow {
            variant: variant.to_string(),
            status: r.status.to_string(),
            objective_value: r.objective_value,
            bound: r.bound,
            gap: r.gap,
            checked: r.checked,
            seconds: Some(r.seconds),
        }
    }
}

/// One solved variant (objective × view).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct VariantResult {
    /// Variant, status, objective, bound, gap, checker verdict and time.
    #[serde(flatten)]
    pub row: ResultRow,
    /// `minsum` or `minmax`.
    pub objective: String,
    /// `vertical` or `normal`.
    pub view: String,
    pub formulation: String,
    /// Where `bound` comes from (the solve's `bound_source`: HiGHS, the bisection, the
    /// column-generation or radial bound, …); absent in summaries written before it was recorded.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub bound_source: Option<String>,
    pub routes: Vec<RouteSummary>,
}

/// The fit, in brief (the full report is `fit_report.json`).
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
pub struct FitSummary {
    pub control_points: [usize; 2],
    pub degrees: [usize; 2],
    pub tolerance_m: f64,
    pub mse_inversion_m2: f64,
    pub rmse_vertical_m: f64,
    pub rmse_truth_m: Option<f64>,
    pub max_error_m: f64,
    pub seconds: f64,
}

/// Fleet sizing in brief.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct FleetSizingSummary {
    pub view: String,
    /// The fewest UAVs for which a feasible route set was found (by the heuristic or HiGHS, every
    /// route within D; a fixed fleet is probed too, so this is never above one the run flies).
    pub min_uavs: Option<usize>,
    /// Why one fewer cannot do it (a lower bound against the fleet's total range), if proven.
    pub fewer_infeasible_because: Option<String>,
    /// Why one fewer is not proven infeasible (what HiGHS found, or that it was not tried).
    /// (These three are absent from summaries written before them.)
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub why_not_proven: Option<String>,
    /// The sizing's time limit ended it before every size below `min_uavs` was decided.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub timed_out: bool,
    /// Each size from the MST bound up and what the sizing knows of it.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub attempts: Vec<(usize, String)>,
    /// With `uavs = "auto"` and a normal-view variant: the fewest UAVs found for the normal view
    /// (sized below the vertical's answer); the fleet is the larger of the two.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub normal_view_min_uavs: Option<usize>,
}

/// What `summary.json` holds.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Summary {
    pub scenario: String,
    pub terrain_source: String,
    pub terrain_points: usize,
    pub terrain_filled_voids: usize,
    /// Which surface placed the waypoints: `nurbs` or `bicubic`.
    pub surface: String,
    pub fit: Option<FitSummary>,
    pub altitude_m: f64,
    pub gsd_m: f64,
    pub footprint_m: [f64; 2],
    pub cell_size_m: [f64; 2],
    pub cells: [usize; 2],
    pub waypoints: usize,
    pub route_bound_m: f64,
    pub speed_mps: f64,
    pub endurance_s: f64,
    pub depot: [f64; 3],
    pub uavs: usize,
    pub variants: Vec<VariantResult>,
    /// The fewest UAVs that can fly the vertical-view instance, with the proof for one fewer.
    #[serde(default)]
    pub fleet_sizing: Option<FleetSizingSummary>,
    pub timings_s: BTreeMap<String, f64>,
    pub provenance: Provenance,
    /// Clearance over the raw terrain, repairs, dropped cells and the endurance model.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub safety: Option<SafetySummary>,
}

/// What the clearance stage did, per view.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct ViewSafety {
    pub view: String,
    /// Waypoints kept (cells flown).
    pub waypoints: usize,
    /// Lowest waypoint clearance planned (envelope over the raw samples), metres.
    pub min_waypoint_clearance_m: Option<f64>,
    pub repairs: Vec<crate::mission::flight::WaypointRepair>,
    pub dropped: Vec<crate::mission::flight::DroppedCell>,
    /// Legs (pairs of nodes) raised over the terrain, legs with no direct flyable path, and legs
    /// flown over other nodes because that is shorter or the only way.
    pub raised_legs: usize,
    pub forbidden_legs: usize,
    pub detour_legs: usize,
}

/// The safety settings, the endurance model and what they did.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct SafetySummary {
    pub settings: crate::mission::clearance::SafetySettings,
    pub endurance: crate::mission::endurance::Endurance,
    /// Which normal the normal view followed (`cell` or `point`).
    pub view_normal: crate::mission::NormalMode,
    /// Raw ground at the take-off point and the climb from it to the depot node, metres.
    pub takeoff_ground_m: f64,
    pub climb_m: f64,
    /// Whether the terrain had a surface model beside the ground: a point cloud's highest
    /// returns, or a resampled raster's highest source samples behind each node.
    pub dsm: bool,
    /// Nodes of the raw grid that are unknown (filled holes without a DSM return), after small
    /// gaps were given their highest neighbour (`safety.fill_gaps_m`; counted in `gaps_filled`).
    pub unknown_nodes: usize,
    #[serde(default)]
    pub gaps_filled: usize,
    pub views: Vec<ViewSafety>,
    /// The depot node was lifted to keep the clearance (from, to).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub depot_lifted: Option<([f64; 3], [f64; 3])>,
}

impl Summary {
    /// Reads `DIR/summary.json`.
    pub fn load(dir: &Path) -> Result<Summary> {
        crate::io::read_json(&dir.join("summary.json"))
    }
    /// The result row of every variant, in summary order.
    pub fn rows(&self) -> impl Iterator<Item = &ResultRow> {
        self.variants.iter().map(|v| &v.row)
    }
    /// The variant named `name`, if it was run.
    pub fn variant(&self, name: &str) -> Option<&VariantResult> {
        self.variants.iter().find(|v| v.row.variant == name)
    }
}

/// A down-sampled copy of the terrain (and, after a fit, of its error), saved as
/// `terrain_preview.json` for plots.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct TerrainPreview {
    pub nx: usize,
    pub ny: usize,
    pub x0: f64,
    pub y0: f64,
    pub dx: f64,
    pub dy: f64,
    /// Heights, row-major with x fastest (row 0 = south).
    pub z: Vec<f64>,
    /// Signed vertical fit error (surface − data) at the same nodes, when a fit ran.
    pub fit_error: Option<Vec<f64>>,
    /// Every signed vertical fit error at full resolution, binned: `(bin_lo_m, bin_hi_m, count)`.
    pub fit_error_histogram: Option<Vec<(f64, f64, usize)>>,
    /// Knot positions (distinct, in metres) of the fitted surface along x and y.
    pub knots_x: Option<Vec<f64>>,
    pub knots_y: Option<Vec<f64>>,
    /// AOI rectangle `[x_min, y_min, x_max, y_max]` and cell rectangles.
    pub aoi: [f64; 4],
    pub cells: Vec<[f64; 4]>,
    /// Indices into `cells` of the cells left out (outside the polygon, over unknown ground, or
    /// with no clearance to be had), in either view.
    #[serde(default)]
    pub dropped: Vec<usize>,
    /// Point clouds: the DSM's height above the DTM per preview node (0 where either is
    /// unknown), for the canopy plot.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub dsm_above_dtm: Option<Vec<f64>>,
    /// The AOI polygon's rings (outer first) in local metres, when the AOI is a polygon.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub polygon: Vec<Vec<[f64; 2]>>,
    /// The no-fly zones' rings in local metres.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub no_fly: Vec<Vec<[f64; 2]>>,
}

impl TerrainPreview {
    pub fn load(dir: &Path) -> Result<TerrainPreview> {
        crate::io::read_json(&dir.join("terrain_preview.json"))
    }
}

/// One row of `waypoints_<view>.csv`.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct WaypointRow {
    pub id: usize,
    pub x: f64,
    pub y: f64,
    pub z: f64,
    pub view: String,
    pub pitch_deg: f64,
    pub heading_deg: f64,
    pub col: usize,
    pub row: usize,
    pub ground_z: f64,
}

/// Reads `DIR/waypoints_<view>.csv`.
pub fn load_waypoints(dir: &Path, view: &str) -> Result<Vec<WaypointRow>> {
    let p = dir.join(format!("waypoints_{view}.csv"));
    let text = std::fs::read_to_string(&p).map_err(|e| Error::io(&p, e))?;
    let mut out = Vec::new();
    for (k, line) in text.lines().enumerate().skip(1) {
        let f: Vec<&str> = line.split(',').collect();
        let num = |i: usize| -> Result<f64> {
            f.get(i)
                .and_then(|s| s.parse::<f64>().ok())
                .ok_or_else(|| Error::parse(&p, format!("line {}: field {} is not a number", k + 1, i + 1)))
        };
        if f.len() < 10 {
            return Err(Error::parse(&p, format!("line {}: {} fields, expected 10", k + 1, f.len())));
        }
        out.push(WaypointRow {
            id: num(0)? as usize,
            x: num(1)?,
            y: num(2)?,
            z: num(3)?,
            view: f[4].to_string(),
            pitch_deg: num(5)?,
            heading_deg: num(6)?,
            col: num(7)? as usize,
            row: num(8)? as usize,
            ground_z: num(9)?,
        });
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every committed `summary.json` reads into the flattened row and writes back the same
    /// document: no key lost, renamed or added.
    #[test]
    fn committed_summaries_round_trip_through_the_result_row() {
        let results = Path::new(env!("CARGO_MANIFEST_DIR")).join("results");
        let mut read = 0;
        for e in std::fs::read_dir(&results).unwrap().flatten() {
            let path = e.path().join("summary.json");
            if !path.is_file() {
                continue;
            }
            let text = std::fs::read_to_string(&path).unwrap();
            let before: serde_json::Value = serde_json::from_str(&text).unwrap();
            let s = Summary::load(&e.path()).unwrap();
            assert!(s.rows().all(|r| r.seconds.is_some()), "{}: a variant without its time", path.display());
            let after = serde_json::to_value(&s).unwrap();
            assert_eq!(before, after, "{} changes on a round trip", path.display());
            read += 1;
        }
        assert!(read >= 3, "only {read} committed summaries under {}", results.display());
    }

    #[test]
    fn a_variant_record_with_an_unknown_key_still_reads_but_a_row_refuses_it() {
        let record = r#"{"variant":"minsum-vertical","objective":"minsum","view":"vertical","formulation":"paper",
            "status":"optimal","objective_value":10.0,"bound":9.5,"gap":0.05,"checked":true,"seconds":1.0,
            "routes":[],"note":"from a later version"}"#;
        let v: VariantResult = serde_json::from_str(record).unwrap();
        assert_eq!(v.row.variant, "minsum-vertical");
        assert_eq!((v.row.bound, v.row.gap, v.row.seconds), (Some(9.5), Some(0.05), Some(1.0)));
        let row = r#"{"variant":"a","status":"optimal","objective_value":null,"bound":null,"gap":null,"checked":false,"note":1}"#;
        let e = serde_json::from_str::<ResultRow>(row).unwrap_err().to_string();
        assert!(e.contains("note"), "{e}");
    }
}
