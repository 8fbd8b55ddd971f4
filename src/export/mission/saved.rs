//! Exports of a saved run (`terraplan export`, and the `[export]` formats of `terraplan run`):
//! one source of truth, validated before anything is written.
//!
//! - The routes come from `routes_<variant>.json`, the full routing result the run saved
//!   ([`crate::routing::SolveResult`]), never from the summary.
//! - The waypoints, depot, cells and georeference come from `mission.json`
//!   ([`MissionFile`]). Route node `k` (1..=n) is the waypoint with id `waypoint_ids[k − 1]` of
//!   the instance the routes were solved on (`instance_<view>.json`, only that field is read);
//!   without an instance file, waypoint `k − 1` of the view's list (the run builds each instance
//!   from that list in that order).
//! - Checked before any file is written: the routes file is complete JSON with routes, the
//!   independent checker passed them, it was solved over as many waypoints as the view holds,
//!   every node is within 1..=n and visited exactly once over all routes, UAV numbers are
//!   distinct and within the fleet, `mission.json` has the view and distinct waypoint ids, and
//!   every waypoint id of the instance exists in the view.
//!   The georeferenced mission of every variant is then prepared (all coordinates converted),
//!   the files are written into a staging folder and only then moved into place, so a failure
//!   leaves no export file behind.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

use serde::Deserialize;

use super::{ExportFormat, ExportOptions, MissionRoute, export_mission_with, prepare};
use crate::experiment::Variant;
use crate::experiment::run::MissionFile;
use crate::export::geo::GeoRef;
use crate::mission::View;
use crate::routing::{Route, SolveStatus};
use crate::{Error, Result};

/// What the export reads of a `routes_<variant>.json`; its other fields are ignored.
#[derive(Debug, Deserialize)]
struct SavedSolve {
    /// Number of waypoints the instance had.
    waypoints: usize,
    uavs: usize,
    status: SolveStatus,
    routes: Vec<Route>,
    checked: bool,
    #[serde(default)]
    infeasibility: Option<String>,
}

/// What the export reads of an `instance_<view>.json`: the waypoint id of each node.
#[derive(Debug, Deserialize)]
struct SavedInstanceIds {
    waypoint_ids: Vec<usize>,
}

/// One variant of a saved run, validated against `mission.json`.
#[derive(Debug, Clone)]
pub struct SavedVariant {
    /// The variant's name, e.g. `minmax-normal`.
    pub variant: String,
    pub view: View,
    /// The routes file read.
    pub path: PathBuf,
    pub status: SolveStatus,
    /// One route per UAV of the routes file (UAV numbers as there, 1..=m), as waypoints of
    /// `mission.json`; a UAV that stays home has an empty route.
    pub routes: Vec<MissionRoute>,
}

fn variant_names() -> String {
    Variant::all().iter().map(|v| v.as_str()).collect::<Vec<_>>().join(", ")
}

/// Reads and validates `mission.json` and the routes of `variant` (or of every variant with a
/// `routes_<variant>.json` file and a solution, when `None`) in the run folder `results`.
/// Errors name the file and what is wrong; see the module documentation for the checks.
pub fn load_saved_variants(results: &Path, variant: Option<&str>) -> Result<(MissionFile, Vec<SavedVariant>)> {
    let routes_path = |v: &Variant| results.join(format!("routes_{}.json", v.as_str()));
    let saved_names = || {
        let names: Vec<&str> =
            Variant::all().into_iter().filter(|v| routes_path(v).exists()).map(|v| v.as_str()).collect();
        if names.is_empty() { "none".to_string() } else { names.join(", ") }
    };
    let wanted: Vec<Variant> = match variant {
        Some(name) => {
            let v = Variant::all()
                .into_iter()
                .find(|v| v.as_str() == name)
                .ok_or_else(|| Error::input("--variant", format!("`{name}`; expected one of {}", variant_names())))?;
            if !routes_path(&v).exists() && results.join("mission.json").exists() {
                return Err(Error::input(
                    "--variant",
                    format!(
                        "`{name}`: the run in {} did not solve it (no {}); its variants: {}",
                        results.display(),
                        routes_path(&v).display(),
                        saved_names()
                    ),
                ));
            }
            vec![v]
        }
        None => {
            let found: Vec<Variant> = Variant::all().into_iter().filter(|v| routes_path(v).exists()).collect();
            if found.is_empty() {
                return Err(Error::input(
                    "export",
                    format!(
                        "{}: no routes_<variant>.json file (variants: {}); is this the output folder of `terraplan run`?",
                        results.display(),
                        variant_names()
                    ),
                ));
            }
            found
        }
    };
    let mission_path = results.join("mission.json");
    let mission: MissionFile = crate::export::read_json(&mission_path)?;
    let mut out = Vec::new();
    let mut without = Vec::new();
    for v in &wanted {
        let path = routes_path(v);
        let saved = read_routes(&path)?;
        if !saved.status.has_solution() {
            let why = format!(
                "{}: status {}{}",
                v.as_str(),
                saved.status,
                saved.infeasibility.as_deref().map(|r| format!(" ({r})")).unwrap_or_default()
            );
            if variant.is_some() {
                return Err(Error::input("--variant", format!("{}: no routes to export: {why}", path.display())));
            }
            without.push(why);
            continue;
        }
        let ids = read_instance_ids(results, v.view())?;
        let mut routes = validate(&path, &saved, &mission_path, &mission, v.view(), ids.as_ref())?;
        attach_vias(results, v, &mut routes, mission.depot)?;
        out.push(SavedVariant { variant: v.as_str().to_string(), view: v.view(), path, status: saved.status, routes });
    }
    if out.is_empty() {
        return Err(Error::input(
            "export",
            format!("{}: no variant has routes to export: {}", results.display(), without.join("; ")),
        ));
    }
    Ok((mission, out))
}

/// Sets each route's via points from the run's `flight_<variant>.json` (the legs as flown,
/// raised over the terrain or detoured). A run that checked clearance (its summary has a
/// `safety` section) must have that file: exporting its routes as straight legs would fly legs
/// nobody checked.
fn attach_vias(results: &Path, v: &Variant, routes: &mut [MissionRoute], depot: [f64; 3]) -> Result<()> {
    let p = results.join(format!("flight_{}.json", v.as_str()));
    if !p.is_file() {
        let checked = crate::experiment::Summary::load(results).map(|s| s.safety.is_some()).unwrap_or(false);
        if checked {
            return Err(Error::parse(
                &p,
                "missing: the run checked clearance, and its legs as flown (raised over the terrain) are in this file; \
                 re-run the experiment",
            ));
        }
        return Ok(());
    }
    let flight: crate::experiment::run::FlightFile = crate::io::read_json(&p)?;
    for r in routes.iter_mut().filter(|r| !r.waypoints.is_empty()) {
        let f = flight
            .routes
            .iter()
            .find(|f| f.uav == r.uav)
            .ok_or_else(|| Error::parse(&p, format!("no flown route for UAV {}", r.uav)))?;
        if f.legs.len() != r.waypoints.len() + 1 {
            return Err(Error::parse(
                &p,
                format!(
                    "UAV {}: {} legs for {} waypoints (expected one more leg)",
                    r.uav,
                    f.legs.len(),
                    r.waypoints.len()
                ),
            ));
        }
        // The legs belong to the route the check flew: its path is the depot, each leg's points,
        // the waypoint it ends at, …, the depot. Routes in another order (reversed, or another
        // solve's) would get another route's legs: raised over other ground, or none.
        let mut want = vec![depot];
        for (k, leg) in f.legs.iter().enumerate() {
            want.extend_from_slice(leg);
            want.push(r.waypoints.get(k).map_or(depot, |w| w.position));
        }
        let body = if f.takeoff_column && f.path.len() >= 2 { &f.path[1..f.path.len() - 1] } else { &f.path[..] };
        let same = body.len() == want.len()
            && body.iter().zip(&want).all(|(a, b)| (0..3).all(|c| (a[c] - b[c]).abs() <= 1e-6 * b[c].abs().max(1.0)));
        if !same {
            return Err(Error::parse(
                &p,
                format!(
                    "UAV {}: the legs checked for clearance are those of another route (the route in {} is not the one \
                     this run flew and checked: edited, reordered or from another solve); exporting it would fly \
                     unchecked legs: re-run the experiment",
                    r.uav,
                    results.join(format!("routes_{}.json", v.as_str())).display()
                ),
            ));
        }
        r.vias = f.legs.clone();
    }
    Ok(())
}

fn read_routes(path: &Path) -> Result<SavedSolve> {
    let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
    if text.trim().is_empty() {
        return Err(Error::parse(path, "empty file; expected the routing result saved by `terraplan run`"));
    }
    serde_json::from_str(&text).map_err(|e| {
        Error::parse(path, format!("not a complete routing result ({e}); the file may be truncated or corrupt"))
    })
}

/// The node → waypoint id map of `instance_<view>.json`, when the file exists.
fn read_instance_ids(results: &Path, view: View) -> Result<Option<(PathBuf, Vec<usize>)>> {
    let path = results.join(format!("instance_{view}.json"));
    if !path.exists() {
        return Ok(None);
    }
    let text = std::fs::read_to_string(&path).map_err(|e| Error::io(&path, e))?;
    let inst: SavedInstanceIds = serde_json::from_str(&text).map_err(|e| {
        Error::parse(&path, format!("not a complete routing instance ({e}); the file may be truncated or corrupt"))
    })?;
    Ok(Some((path, inst.waypoint_ids)))
}

/// The routes of `saved` as waypoints of `mission`'s `view`, after every check; node `k` is
/// the waypoint with id `ids[k − 1]` when the instance's ids are given, else the `k − 1`-th.
fn validate(
    path: &Path,
    saved: &SavedSolve,
    mission_path: &Path,
    mission: &MissionFile,
    view: View,
    ids: Option<&(PathBuf, Vec<usize>)>,
) -> Result<Vec<MissionRoute>> {
    let wps = mission.waypoints.get(&view).ok_or_else(|| {
        let have: Vec<&str> = mission.waypoints.keys().map(|v| v.as_str()).collect();
        Error::parse(
            mission_path,
            format!(
                "no {view} view (views present: {}), which {} needs",
                if have.is_empty() { "none".to_string() } else { have.join(", ") },
                path.display()
            ),
        )
    })?;
    let mut distinct = BTreeSet::new();
    for w in wps {
        if !distinct.insert(w.id) {
            return Err(Error::parse(mission_path, format!("{view} view: waypoint id {} appears twice", w.id)));
        }
    }
    let n = wps.len();
    if saved.waypoints != n {
        return Err(Error::parse(
            path,
            format!(
                "solved over {} waypoints, but the {view} view of {} has {n}",
                saved.waypoints,
                mission_path.display()
            ),
        ));
    }
    // The waypoint of each node 1..=n (index 0 unused).
    let node_wp: Vec<usize> = match ids {
        None => (0..n).collect(),
        Some((ipath, ids)) => {
            if ids.len() != n {
                return Err(Error::parse(
                    ipath,
                    format!("{} waypoint ids, but {} was solved over {n} waypoints", ids.len(), path.display()),
                ));
            }
            let mut once = BTreeSet::new();
            if let Some(id) = ids.iter().find(|id| !once.insert(**id)) {
                return Err(Error::parse(ipath, format!("waypoint id {id} belongs to two nodes")));
            }
            ids.iter()
                .map(|id| {
                    wps.iter().position(|w| w.id == *id).ok_or_else(|| {
                        Error::parse(
                            ipath,
                            format!("waypoint id {id} is not in the {view} view of {}", mission_path.display()),
                        )
                    })
                })
                .collect::<Result<_>>()?
        }
    };
    if !saved.checked {
        return Err(Error::parse(
            path,
            "the independent checker did not pass these routes (`checked: false`); refusing to export them",
        ));
    }
    let mut uavs = BTreeSet::new();
    let mut seen = vec![None; n + 1];
    let mut routes = Vec::with_capacity(saved.routes.len());
    for r in &saved.routes {
        if !(1..=saved.uavs).contains(&r.uav) || !uavs.insert(r.uav) {
            return Err(Error::parse(
                path,
                format!("UAV {} is out of range 1..={} or has two routes", r.uav, saved.uavs),
            ));
        }
        if !(r.length_m.is_finite() && r.length_m >= 0.0) {
            return Err(Error::parse(path, format!("UAV {}: route length {} m is not a length", r.uav, r.length_m)));
        }
        let mut route = Vec::with_capacity(r.nodes.len());
        for &node in &r.nodes {
            if !(1..=n).contains(&node) {
                return Err(Error::parse(
                    path,
                    format!("UAV {}: node {node} is out of range 1..={n} (the {view} view's waypoints)", r.uav),
                ));
            }
            if let Some(other) = seen[node].replace(r.uav) {
                return Err(Error::parse(
                    path,
                    format!("node {node} is visited twice (UAV {other} and UAV {})", r.uav),
                ));
            }
            route.push(wps[node_wp[node - 1]]);
        }
        routes.push(MissionRoute { uav: r.uav, waypoints: route, vias: Vec::new() });
    }
    let missed: Vec<String> = (1..=n).filter(|&k| seen[k].is_none()).map(|k| k.to_string()).collect();
    if !missed.is_empty() {
        return Err(Error::parse(path, format!("waypoint nodes in no route: {}", missed.join(", "))));
    }
    Ok(routes)
}

/// The run's planned cruise speed: `speed_mps` of its `summary.json`.
fn planned_speed(results: &Path) -> Result<f64> {
    let path = results.join("summary.json");
    let v: serde_json::Value = crate::export::read_json(&path)?;
    v.get("speed_mps").and_then(|s| s.as_f64()).filter(|s| s.is_finite() && *s > 0.0).ok_or_else(|| {
        Error::parse(
            &path,
            "no positive `speed_mps` (the planned cruise speed); give [export.options] cruise_speed_mps instead",
        )
    })
}

/// The `[export.options]` of the run's saved `config.toml` (the resolved config `terraplan run`
/// writes), so that `terraplan export` writes what the run did; the defaults when the file or
/// the table is absent. Keys missing from older configs take their defaults.
pub fn saved_options(results: &Path) -> Result<ExportOptions> {
    let path = results.join("config.toml");
    if !path.exists() {
        return Ok(ExportOptions::default());
    }
    let text = std::fs::read_to_string(&path).map_err(|e| Error::io(&path, e))?;
    let v: toml::Value = toml::from_str(&text).map_err(|e| Error::parse(&path, e.to_string()))?;
    let Some(o) = v.get("export").and_then(|e| e.get("options")) else {
        return Ok(ExportOptions::default());
    };
    let opts: ExportOptions =
        o.clone().try_into().map_err(|e| Error::parse(&path, format!("[export.options]: {e}")))?;
    opts.validate().map_err(|e| Error::parse(&path, format!("[export.options]: {e}")))?;
    Ok(opts)
}

/// Exports the routes of a saved run in `fmt`: for each variant (or the one named), one file
/// per UAV with a route into `<out>/<variant>/` (default `out`: `<results>/export`). The
/// cruise speed is `opts.cruise_speed_mps`, else the run's planned `speed_mps`. Everything is
/// read and validated first ([`load_saved_variants`], then every variant's geographic
/// mission); files are written into a staging folder and moved into place at the end, so on
/// any error no export file is left. A file already at a target is replaced only when an earlier
/// export wrote it and it is unchanged since (the folder's `.terraplan-export.json` records the
/// files it wrote, with their sizes and hashes); any other file there stops the export, naming it,
/// before anything moves. Returns the paths written.
pub fn export_saved_run(
    results: &Path,
    fmt: ExportFormat,
    variant: Option<&str>,
    out: Option<&Path>,
    opts: &ExportOptions,
) -> Result<Vec<PathBuf>> {
    opts.validate()?;
    let (mission, variants) = load_saved_variants(results, variant)?;
    let mut opts = opts.clone();
    if opts.cruise_speed_mps.is_none() {
        opts.cruise_speed_mps = Some(planned_speed(results)?);
    }
    // No georeference: synthetic terrain, or a terrain file without a CRS (it has a read report).
    if let (None, Some(r)) = (&mission.georef, &mission.read_report) {
        super::refuse_unreferenced_mission(fmt, "--format", &r.path)?;
    }
    let georef = mission.georef.clone().unwrap_or_else(|| {
        if mission.read_report.is_some() { GeoRef::unreferenced_default() } else { GeoRef::synthetic_default() }
    });
    for v in &variants {
        prepare(&georef, mission.depot, mission.takeoff_ground_z, &v.routes, Some(&mission.cells), &opts).map_err(
            |e| match e {
                Error::Input { message, .. } => Error::input(format!("export of {}", v.variant), message),
                e => e,
            },
        )?;
    }
    let base = out.map(Path::to_path_buf).unwrap_or_else(|| results.join("export"));
    let created = !base.exists();
    let result = stage_and_move(&base, &variants, &georef, &mission, fmt, &opts);
    if result.is_err() && created {
        // Only removes the folder if it is still empty (nothing else was ever in it).
        let _ = std::fs::remove_dir(&base);
    }
    result
}

fn stage_and_move(
    base: &Path,
    variants: &[SavedVariant],
    georef: &GeoRef,
    mission: &MissionFile,
    fmt: ExportFormat,
    opts: &ExportOptions,
) -> Result<Vec<PathBuf>> {
    crate::io::create_folders(base, "--out")?;
    let staging = tempfile::Builder::new().prefix(".staging-").tempdir_in(base).map_err(|e| Error::io(base, e))?;
    let mut staged = Vec::new();
    for v in variants {
        let dir = staging.path().join(&v.variant);
        for f in export_mission_with(
            &dir,
            georef,
            mission.depot,
            mission.takeoff_ground_z,
            &v.routes,
            Some(&mission.cells),
            fmt,
            opts,
        )? {
            let name = f.file_name().ok_or_else(|| Error::input("export", format!("{}: no file name", f.display())))?;
            let rel = PathBuf::from(&v.variant).join(name);
            staged.push((f, rel));
        }
    }
    let mut manifest = Manifest::load(base)?;
    // Every target first: a file there is replaced only if terraplan wrote it and it is unchanged
    // since (the manifest's size and hash); anything else stops the export before a file moves.
    for (_, rel) in &staged {
        let target = base.join(rel);
        if let Some(dir) = target.parent()
            && std::fs::symlink_metadata(dir).is_ok_and(|m| !m.is_dir())
        {
            return Err(not_ours(dir, "is not a folder (or is a symbolic link)"));
        }
        match std::fs::symlink_metadata(&target) {
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
            Err(e) => return Err(Error::io(&target, e)),
            Ok(m) if !m.is_file() => return Err(not_ours(&target, "exists and is not a file")),
            Ok(_) if !manifest.holds(base, rel)? => {
                return Err(not_ours(
                    &target,
                    "exists, and terraplan did not write it, or it was changed since (or an export before \
                     terraplan kept a record of its files wrote it)",
                ));
            }
            Ok(_) => {}
        }
    }
    // An earlier export's files of the same format in the same variant folders that this one does
    // not write (uav3.plan of a plan with three UAVs, beside a new one with two) would be missions of
    // another plan: they go too, if terraplan wrote them and they are unchanged (else they stay).
    let new_keys: BTreeSet<String> = staged.iter().map(|(_, rel)| Manifest::key(rel)).collect();
    let kinds: BTreeSet<(String, String)> = staged.iter().map(|(_, rel)| kind_of(rel)).collect();
    let mut stale: Vec<PathBuf> = Vec::new();
    for key in manifest.files.keys() {
        let rel = PathBuf::from(key);
        if !new_keys.contains(key)
            && kinds.contains(&kind_of(&rel))
            && std::fs::symlink_metadata(base.join(&rel)).is_ok_and(|m| m.is_file())
            && manifest.holds(base, &rel)?
        {
            stale.push(rel);
        }
    }
    // The record's marks from the staged files, so that nothing is read again after the moves.
    // Then the moves: an earlier export's file goes into the staging folder, the new one takes its
    // place; on an error every move is undone, so the folder is as it was.
    let marks: Vec<FileMark> = staged.iter().map(|(f, _)| file_mark(f)).collect::<Result<_>>()?;
    let replaced = staging.path().join(".replaced");
    move_into_place(base, &staged, &stale, &marks, &mut manifest, &replaced, &mut |a, b| std::fs::rename(a, b))?;
    Ok(staged.iter().map(|(_, rel)| base.join(rel)).collect())
}

/// The moves of an export: each stale file (`stale`, relative to `base`) and each earlier file at
/// a target goes into `replaced`, each staged file `(file, rel)` takes its place, and the record
/// gets the new files' `marks`; on any error every move is undone, so `base` is as it was. Every
/// move goes through `rename` (`std::fs::rename`; a test makes one fail).
fn move_into_place(
    base: &Path,
    staged: &[(PathBuf, PathBuf)],
    stale: &[PathBuf],
    marks: &[FileMark],
    manifest: &mut Manifest,
    replaced: &Path,
    rename: &mut dyn FnMut(&Path, &Path) -> std::io::Result<()>,
) -> Result<()> {
    let mut done: Vec<(PathBuf, Option<PathBuf>)> = Vec::with_capacity(staged.len());
    let mut made_dirs: Vec<PathBuf> = Vec::new();
    let before = manifest.files.clone();
    let mut moved = || -> Result<()> {
        for (k, rel) in stale.iter().enumerate() {
            let target = base.join(rel);
            std::fs::create_dir_all(replaced).map_err(|e| Error::io(replaced, e))?;
            let keep = replaced.join(format!("stale-{k}"));
            rename(&target, &keep).map_err(|e| Error::io(&target, e))?;
            // undone as a replaced file: the (absent) target removed, the old one moved back
            done.push((target, Some(keep)));
            manifest.files.remove(&Manifest::key(rel));
        }
        for (k, (f, rel)) in staged.iter().enumerate() {
            let target = base.join(rel);
            let dir = target.parent().unwrap_or(base);
            if !dir.exists() {
                std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
                made_dirs.push(dir.to_path_buf());
            }
            let old = if target.exists() {
                std::fs::create_dir_all(replaced).map_err(|e| Error::io(replaced, e))?;
                let keep = replaced.join(k.to_string());
                rename(&target, &keep).map_err(|e| Error::io(&target, e))?;
                Some(keep)
            } else {
                None
            };
            if let Err(e) = rename(f, &target) {
                if let Some(keep) = &old {
                    let _ = std::fs::rename(keep, &target);
                }
                return Err(Error::io(&target, e));
            }
            done.push((target, old));
        }
        // the record last: if it cannot be written, the moves are undone too
        for ((_, rel), mark) in staged.iter().zip(marks) {
            manifest.files.insert(Manifest::key(rel), *mark);
        }
        manifest.save(base)
    };
    let result = moved();
    if result.is_err() {
        for (target, old) in done.iter().rev() {
            if let Some(keep) = old {
                // the old file back over the new one (a stale one's target is absent); should that
                // fail, the new file stays rather than neither
                let _ = std::fs::rename(keep, target);
            } else {
                let _ = std::fs::remove_file(target);
            }
        }
        for dir in made_dirs.iter().rev() {
            let _ = std::fs::remove_dir(dir);
        }
        manifest.files = before;
    }
    result
}

/// A file's variant folder and extension: files of one export format in one variant.
fn kind_of(rel: &Path) -> (String, String) {
    let dir = rel.parent().map(|d| d.to_string_lossy().into_owned()).unwrap_or_default();
    let ext = rel.extension().map(|e| e.to_string_lossy().into_owned()).unwrap_or_default();
    (dir, ext)
}

fn not_ours(path: &Path, what: &str) -> Error {
    Error::input(
        "export",
        format!("{} {what}; nothing was exported: move it away, or export into another folder", path.display()),
    )
}

/// The export files terraplan wrote into an export folder (`.terraplan-export.json` in it): each
/// file's path under the folder, its size and FNV-1a hash, so that a later export replaces only
/// those files, and only while they are as terraplan wrote them.
#[derive(Debug, Default, serde::Serialize, Deserialize)]
struct Manifest {
    files: std::collections::BTreeMap<String, FileMark>,
}

#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, Deserialize)]
struct FileMark {
    bytes: u64,
    fnv1a64: u64,
}

const MANIFEST: &str = ".terraplan-export.json";

impl Manifest {
    fn load(base: &Path) -> Result<Manifest> {
        let path = base.join(MANIFEST);
        match std::fs::read_to_string(&path) {
            Ok(text) => serde_json::from_str(&text).map_err(|e| {
                Error::parse(&path, format!("not the export record terraplan writes ({e}); move it away"))
            }),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(Manifest::default()),
            Err(e) => Err(Error::io(&path, e)),
        }
    }

    fn key(rel: &Path) -> String {
        rel.components().map(|c| c.as_os_str().to_string_lossy()).collect::<Vec<_>>().join("/")
    }

    /// Whether the file at `base/rel` is one this record holds, unchanged.
    fn holds(&self, base: &Path, rel: &Path) -> Result<bool> {
        let Some(mark) = self.files.get(&Self::key(rel)) else { return Ok(false) };
        let path = base.join(rel);
        // the size first: a user's large file is not read through
        let len = std::fs::metadata(&path).map_err(|e| Error::io(&path, e))?.len();
        Ok(len == mark.bytes && file_mark(&path)? == *mark)
    }

    /// Written to a temporary file beside it, then renamed over it.
    fn save(&self, base: &Path) -> Result<()> {
        let path = base.join(MANIFEST);
        let text = serde_json::to_string_pretty(self).map_err(|e| Error::parse(&path, e.to_string()))?;
        let mut tmp =
            tempfile::Builder::new().prefix(".terraplan-export-").tempfile_in(base).map_err(|e| Error::io(base, e))?;
        std::io::Write::write_all(&mut tmp, text.as_bytes()).map_err(|e| Error::io(tmp.path(), e))?;
        tmp.persist(&path).map_err(|e| Error::io(&path, e.error))?;
        Ok(())
    }
}

/// A file's size and 64-bit FNV-1a hash.
fn file_mark(path: &Path) -> Result<FileMark> {
    let (bytes, fnv1a64) = crate::io::file_fnv1a64(path)?;
    Ok(FileMark { bytes, fnv1a64 })
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::BTreeMap;

    /// Every file under `dir` with its bytes.
    fn snapshot(dir: &Path) -> BTreeMap<PathBuf, Vec<u8>> {
        let mut out = BTreeMap::new();
        let mut stack = vec![dir.to_path_buf()];
        while let Some(d) = stack.pop() {
            for e in std::fs::read_dir(&d).unwrap().flatten() {
                let p = e.path();
                if p.is_dir() {
                    stack.push(p);
                } else {
                    out.insert(p.strip_prefix(dir).unwrap().to_path_buf(), std::fs::read(&p).unwrap());
                }
            }
        }
        out
    }

    /// An earlier export (three missions and its record) with a user's file beside them, and a new
    /// export staged: two missions replacing earlier ones, one in a new folder, one earlier mission
    /// stale. Returns (base, staging, staged, stale, marks, manifest).
    #[allow(clippy::type_complexity)]
    fn setup() -> (tempfile::TempDir, tempfile::TempDir, Vec<(PathBuf, PathBuf)>, Vec<PathBuf>, Vec<FileMark>, Manifest)
    {
        let base = tempfile::tempdir().unwrap();
        let staging = tempfile::tempdir().unwrap();
        let v = base.path().join("minsum-vertical");
        std::fs::create_dir_all(&v).unwrap();
        let mut manifest = Manifest::default();
        for (name, text) in [("uav1.plan", "old 1"), ("uav2.plan", "old 2"), ("uav3.plan", "old 3")] {
            std::fs::write(v.join(name), text).unwrap();
            let rel = PathBuf::from("minsum-vertical").join(name);
            manifest.files.insert(Manifest::key(&rel), file_mark(&base.path().join(&rel)).unwrap());
        }
        manifest.save(base.path()).unwrap();
        std::fs::write(v.join("notes.txt"), "a user's notes").unwrap();
        let mut staged = Vec::new();
        for (rel, text) in [
            ("minsum-vertical/uav1.plan", "new 1"),
            ("minsum-vertical/uav2.plan", "new 2"),
            ("minmax-vertical/uav1.plan", "new 3"),
        ] {
            let f = staging.path().join(rel.replace('/', "_"));
            std::fs::write(&f, text).unwrap();
            staged.push((f, PathBuf::from(rel)));
        }
        let marks = staged.iter().map(|(f, _)| file_mark(f).unwrap()).collect();
        let stale = vec![PathBuf::from("minsum-vertical/uav3.plan")];
        let manifest = Manifest::load(base.path()).unwrap();
        (base, staging, staged, stale, marks, manifest)
    }

    /// A move that fails half way (any one of the six: the stale file aside, an earlier file aside,
    /// a new file into place) leaves the export folder exactly as it was, the user's file and the
    /// earlier export and its record included; without a failure the new export is in place, the
    /// stale mission gone and the user's file untouched.
    #[test]
    fn an_export_that_fails_half_way_leaves_the_folder_as_it_was() {
        for fail_at in 0..7 {
            let (base, staging, staged, stale, marks, mut manifest) = setup();
            let before = snapshot(base.path());
            let replaced = staging.path().join(".replaced");
            let mut calls = 0;
            let mut rename = |a: &Path, b: &Path| {
                calls += 1;
                if calls == fail_at + 1 {
                    return Err(std::io::Error::other("injected failure"));
                }
                std::fs::rename(a, b)
            };
            let r = move_into_place(base.path(), &staged, &stale, &marks, &mut manifest, &replaced, &mut rename);
            let after = snapshot(base.path());
            if fail_at < 6 {
                let e = r.unwrap_err().to_string();
                assert!(e.contains("injected failure"), "{e}");
                assert_eq!(before, after, "a failure at move {fail_at} changed the folder");
            } else {
                r.unwrap();
                let text = |rel: &str| String::from_utf8(after[&PathBuf::from(rel)].clone()).unwrap();
                assert_eq!(text("minsum-vertical/uav1.plan"), "new 1");
                assert_eq!(text("minsum-vertical/uav2.plan"), "new 2");
                assert_eq!(text("minmax-vertical/uav1.plan"), "new 3");
                assert_eq!(text("minsum-vertical/notes.txt"), "a user's notes");
                assert!(!after.contains_key(&PathBuf::from("minsum-vertical/uav3.plan")));
                let record = Manifest::load(base.path()).unwrap();
                assert_eq!(record.files.len(), 3, "{record:?}");
                assert!(record.holds(base.path(), Path::new("minmax-vertical/uav1.plan")).unwrap());
            }
        }
    }
}
