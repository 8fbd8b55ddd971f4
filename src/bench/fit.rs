//! The fit benchmark: terraplan's fit on the synthetic desert scene at 640 × 640 and the coastal one
//! at 512 × 512 (σ = 0.1 m), written to a CSV that `scripts/fitpack_compare.py` extends with scipy's
//! FITPACK (`RectBivariateSpline`, s = m·σ²) on the very same grids.
//!
//! The grids are dumped beside the CSV in `grids/` (raw little-endian f64 heights `<scene>.bin`, the
//! noise-free heights `<scene>_truth.bin`, a JSON header `<scene>.json`); a `.gitignore` keeps them out
//! of the repository. Rows of other methods already in the CSV are kept, so the bench can be re-run
//! after the script.
//!
//! Columns: `scene, points, method, seconds, control_points, rmse_data, rmse_truth, max_error,
//! tolerance_m, max_error_truth, mse_inversion, inversion_seconds, unmet_points, notes`. Methods:
//! `terraplan E=<E>` (default options), `terraplan E=1 no-guarantee`, `terraplan E=1 no-placement`
//! (the knots where removal left them), `terraplan E=1 paper-literal` (Algorithm 3 as printed: no
//! error refresh, no extra passes, no knot placement, no guarantee). `seconds` is the median
//! wall time ([`REPEATS`] runs) of the fit (Algorithm 3 and the guarantee); the inversion of every data
//! point (the paper's metric) is timed separately in `inversion_seconds` (median too); `seconds_min` is the
//! fastest of the runs.

use std::fmt::Write as _;
use std::path::Path;

use crate::io::write_atomic;
use crate::nurbs::{FitMethod, FitOptions, fit_grid};
use crate::terrain::readers::{GeoWindow, ReadOptions, read_terrain};
use crate::terrain::{GridCloud, SyntheticKind, SyntheticSpec};
use crate::{Error, Result};

/// The CSV header.
pub const COLUMNS: &str = "scene,points,method,seconds,control_points,rmse_data,rmse_truth,max_error,tolerance_m,max_error_truth,mse_inversion,inversion_seconds,unmet_points,notes,seconds_min";

/// Extent of the synthetic scenes, metres (5 m spacing at 512 points).
pub const EXTENT_M: f64 = 2555.0;
/// Noise of the synthetic scenes, metres.
pub const SIGMA_M: f64 = 0.1;
/// Seed of the synthetic scenes.
pub const SEED: u64 = 7;
/// Runs per configuration; the CSV reports the median time (`seconds`) and the fastest
/// (`seconds_min`, the usual estimator on a shared machine, where other load only adds time).
pub const REPEATS: usize = 7;

/// The scenes: `(name, kind, points per side)`.
pub fn scenes(quick: bool) -> Vec<(&'static str, SyntheticKind, usize)> {
    if quick {
        vec![("desert", SyntheticKind::Desert, 64), ("coastal", SyntheticKind::Coastal, 48)]
    } else {
        vec![("desert", SyntheticKind::Desert, 640), ("coastal", SyntheticKind::Coastal, 512)]
    }
}

/// The synthetic scene `kind` with `n` points per side, as the bench generates it.
pub fn scene_spec(kind: SyntheticKind, n: usize) -> SyntheticSpec {
    SyntheticSpec { kind, width_m: EXTENT_M, height_m: EXTENT_M, nx: n, ny: n, noise_sigma_m: SIGMA_M, seed: SEED }
}

/// Tolerances E the bench fits with.
pub fn tolerances(quick: bool) -> Vec<f64> {
    if quick { vec![1.0] } else { vec![0.5, 0.75, 1.0, 1.5, 2.0] }
}

/// Dumps `g` as `<name>.bin` (+ `_truth.bin`) and `<name>.json`; `sigma_m` is the noise of a
/// synthetic scene (`null` for real data).
fn dump_grid(dir: &Path, name: &str, g: &GridCloud, sigma_m: Option<f64>) -> Result<()> {
    let bytes = |v: &[f64]| v.iter().flat_map(|x| x.to_le_bytes()).collect::<Vec<u8>>();
    write_atomic(&dir.join(format!("{name}.bin")), &bytes(&g.z))?;
    if let Some(t) = &g.truth {
        write_atomic(&dir.join(format!("{name}_truth.bin")), &bytes(t))?;
    }
    if let Some(m) = &g.known {
        // one byte per node, 1 where the height is data, 0 where it was filled
        write_atomic(&dir.join(format!("{name}_known.bin")), &m.iter().map(|&k| u8::from(k)).collect::<Vec<u8>>())?;
    }
    let header = serde_json::json!({
        "scene": name, "nx": g.nx, "ny": g.ny, "x0": g.x0, "y0": g.y0, "dx": g.dx, "dy": g.dy,
        "sigma_m": sigma_m, "source": g.source, "dtype": "float64 little-endian, row-major, x fastest",
        "truth": g.truth.is_some(), "known": g.known.is_some(), "filled": g.len() - g.known_count(),
    });
    let s = serde_json::to_vec_pretty(&header).map_err(|e| Error::parse(dir, e.to_string()))?;
    write_atomic(&dir.join(format!("{name}.json")), &s)
}

fn opt(v: Option<f64>) -> String {
    v.map(|x| format!("{x:.6}")).unwrap_or_default()
}

/// Fits `g` with `opts` `repeats` times and appends the CSV row (median time; the fits are
/// deterministic, so the last report stands for all).
fn bench_row(
    csv: &mut String,
    name: &str,
    g: &GridCloud,
    method: &str,
    opts: &FitOptions,
    repeats: usize,
) -> Result<()> {
    let tol = opts.tolerance_m;
    let mut times = Vec::new();
    let mut last = None;
    for _ in 0..repeats.max(1) {
        let (_, rep) = fit_grid(g, opts)?;
        times.push((rep.timings.fit, rep.timings.inversion));
        last = Some(rep);
    }
    let mut rep = last.expect("at least one run");
    let median = |mut v: Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    let fastest = times.iter().map(|t| t.0).fold(f64::INFINITY, f64::min);
    rep.timings.fit = median(times.iter().map(|t| t.0).collect());
    rep.timings.inversion = median(times.iter().map(|t| t.1).collect());
    eprintln!("{name} {method}: {}", rep.to_text());
    let notes = format!(
        "ctrl {}x{}; knots {}x{}; insertion {:.3}s removal {:.3}s verified {:.3}s lsq {:.3}s placement {:.3}s qp {:.3}s; inversion not converged {}{}",
        rep.control_grid[0],
        rep.control_grid[1],
        rep.knot_vector_sizes[0],
        rep.knot_vector_sizes[1],
        rep.timings.knot_insertion,
        rep.timings.knot_removal,
        rep.timings.verified_removal,
        rep.timings.least_squares,
        rep.timings.knot_placement,
        rep.timings.guarantee,
        rep.inversion_not_converged,
        if rep.unmet_count > 0 { "; E not met within the control cap" } else { "" }
    );
    let _ = writeln!(
        csv,
        "{name},{},{method},{:.4},{},{:.6},{},{:.6},{tol},{},{},{:.4},{},{notes},{fastest:.4}",
        rep.points,
        rep.timings.fit,
        rep.control_points,
        rep.rmse_vertical,
        opt(rep.rmse_truth),
        rep.max_error,
        opt(rep.max_error_truth),
        opt(rep.mse_inversion),
        rep.timings.inversion,
        rep.unmet_count,
    );
    Ok(())
}

/// The real scenes of [`run_real`]: `(name, file under the data folder, read options)`. The autzen
/// ground DTM at the reader's default spacing (twice the mean ground-point spacing), the same ground
/// TIN gridded at 1 m (real 1 m LiDAR), and the Point Loma SRTM window of
/// `experiments/point_loma_srtm.toml`.
pub fn real_scenes() -> Vec<(&'static str, &'static str, ReadOptions)> {
    let tin = |cell: Option<f64>| ReadOptions { cell_m: cell, max_edge_m: Some(30.0), ..ReadOptions::default() };
    vec![
        ("autzen_dtm", "las/autzen_trim.laz", tin(None)),
        ("autzen_1m", "las/autzen_trim.laz", tin(Some(1.0))),
        (
            "point_loma_srtm",
            "srtm/N32W118.hgt.zip",
            ReadOptions {
                cell_m: Some(15.0),
                window: Some(GeoWindow { lat_min: 32.67, lat_max: 32.71, lon_min: -117.262, lon_max: -117.225 }),
                ..ReadOptions::default()
            },
        ),
    ]
}

/// Tolerances of the real-data bench.
pub const REAL_TOLERANCES: [f64; 4] = [0.5, 1.0, 2.0, 5.0];
/// Runs per configuration of the real-data bench.
pub const REAL_REPEATS: usize = 5;

/// The real-data bench: every scene of [`real_scenes`] read from `data_dir` (the shared data folder),
/// fitted at [`REAL_TOLERANCES`] with the default method and with `method = "paper"`, written to
/// `out_csv` (same columns as [`run`]; the grids dumped to `grids/` beside it for
/// `scripts/fitpack_compare.py`). Rows of other methods already in the file are kept.
pub fn run_real(out_csv: &Path, data_dir: &Path) -> Result<()> {
    let dir = match out_csv.parent() {
        Some(d) if !d.as_os_str().is_empty() => d.to_path_buf(),
        _ => Path::new(".").to_path_buf(),
    };
    let kept = other_rows(out_csv);
    let mut csv = String::new();
    csv.push_str(COLUMNS);
    csv.push('\n');
    for (name, file, ro) in real_scenes() {
        let path = data_dir.join(file);
        let g = read_terrain(&path, &ro)?.grid;
        dump_grid(&dir.join("grids"), name, &g, None)?;
        // A config that reads the same grid (filled nodes and all), for `terraplan fit` in the
        // timing scripts.
        #[derive(serde::Serialize)]
        struct Cfg<'a> {
            name: &'a str,
            terrain: Terrain<'a>,
        }
        #[derive(serde::Serialize)]
        struct Terrain<'a> {
            source: &'a str,
            path: String,
            read: &'a ReadOptions,
        }
        let abs = std::fs::canonicalize(&path).map_err(|e| Error::io(&path, e))?;
        let cfg = Cfg { name, terrain: Terrain { source: "file", path: abs.display().to_string(), read: &ro } };
        let text = toml::to_string(&cfg).map_err(|e| Error::parse(&path, e.to_string()))?;
        let cfg = format!("# written by the real-data bench: the grid of {name}, as `terraplan fit` reads it\n{text}");
        write_atomic(&dir.join("grids").join(format!("{name}.toml")), cfg.as_bytes())?;
        for tol in REAL_TOLERANCES {
            for (label, method) in [("", FitMethod::Adaptive), (" paper", FitMethod::Paper)] {
                let opts = FitOptions { tolerance_m: tol, method, ..FitOptions::default() };
                bench_row(&mut csv, name, &g, &format!("terraplan E={tol}{label}"), &opts, REAL_REPEATS)?;
            }
        }
    }
    for line in kept {
        csv.push_str(&line);
        csv.push('\n');
    }
    write_atomic(out_csv, csv.as_bytes())
}

/// The rows of methods other than terraplan's already in `csv` (FITPACK's), to keep on a re-run.
fn other_rows(csv: &Path) -> Vec<String> {
    let mut kept = Vec::new();
    if let Ok(old) = std::fs::read_to_string(csv) {
        for line in old.lines().skip(1) {
            let method = line.split(',').nth(2).unwrap_or("");
            if !line.is_empty() && !method.starts_with("terraplan") {
                kept.push(line.to_string());
            }
        }
    }
    kept
}

/// Runs the benchmark and writes `out_csv` (see the module docs); `quick` uses small grids.
pub fn run(out_csv: &Path, quick: bool) -> Result<()> {
    // a file there is replaced only if it is this bench's CSV (its header)
    if std::fs::symlink_metadata(out_csv).is_ok()
        && !std::fs::read_to_string(out_csv).is_ok_and(|t| t.starts_with("scene,points,method,"))
    {
        return Err(Error::input(
            "bench fit --out",
            format!("{} exists and is not a fit bench CSV; move it away or give another path", out_csv.display()),
        ));
    }
    let dir = match out_csv.parent() {
        Some(d) if !d.as_os_str().is_empty() => d.to_path_buf(),
        _ => Path::new(".").to_path_buf(),
    };
    let grids = dir.join("grids");
    let ignore = dir.join(".gitignore");
    if !ignore.exists() {
        write_atomic(&ignore, b"grids/\n")?;
    }
    // Keep the rows of other methods (FITPACK) already in the file.
    let kept = other_rows(out_csv);
    let mut csv = String::new();
    csv.push_str(COLUMNS);
    csv.push('\n');
    for (name, kind, n) in scenes(quick) {
        let g = scene_spec(kind, n).generate()?;
        dump_grid(&grids, name, &g, Some(SIGMA_M))?;
        // (label, options): the defaults at every E, and at E = 1 m without the guarantee and the
        // paper's Algorithm 3 literally.
        let mut configs: Vec<(String, FitOptions)> = tolerances(quick)
            .into_iter()
            .map(|t| (format!("terraplan E={t}"), FitOptions { tolerance_m: t, ..FitOptions::default() }))
            .collect();
        let one = FitOptions { tolerance_m: 1.0, ..FitOptions::default() };
        configs.push(("terraplan E=1 paper".into(), FitOptions { method: FitMethod::Paper, ..one.clone() }));
        configs.push(("terraplan E=1 no-guarantee".into(), FitOptions { max_error_guarantee: false, ..one.clone() }));
        configs.push(("terraplan E=1 no-placement".into(), FitOptions { knot_placement_sweeps: 0, ..one.clone() }));
        configs.push((
            "terraplan E=1 paper-literal".into(),
            FitOptions {
                method: FitMethod::Paper,
                max_error_guarantee: false,
                refresh_errors: false,
                extra_final_passes: 0,
                knot_placement_sweeps: 0,
                ..one
            },
        ));
        for (method, opts) in configs {
            bench_row(&mut csv, name, &g, &method, &opts, REPEATS)?;
        }
    }
    for line in kept {
        csv.push_str(&line);
        csv.push('\n');
    }
    write_atomic(out_csv, csv.as_bytes())
}
