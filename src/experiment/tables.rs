//! Result tables in the layout of the paper's Tables 3–4, read from a saved results folder
//! (`summary.json`), never from in-memory state.
//!
//! Rows: `UAV-1` … `UAV-m` (scanning time in seconds), then `total` and `max` (of the UAV rows),
//! `status` (the solver's, never collapsed), `gap` (as the solver reported it, a fraction),
//! `objective`, `bound` and `checked` (whether the independent checker accepted the routes).
//! Columns: the variants in the order minsum-vertical, minsum-normal, minmax-vertical,
//! minmax-normal (those present; any other variant follows in summary order).
//!
//! A variant without routes (the solver found none) has empty UAV cells and no total or maximum.
//! Routes with `uav == 0` (the numbering is 1-based) are ignored; two routes for the same UAV are
//! added up (the UAV flies both).

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use polars::prelude::{Column, CsvWriter, DataFrame, SerWriter};

use super::results::{ResultRow, Summary, VariantResult};
use crate::io::write_atomic;
use crate::{Error, Result};

/// File names written by [`write_tables`].
pub const TIMES_CSV: &str = "table_times.csv";
pub const TIMES_MD: &str = "table_times.md";
pub const TIMES_TEX: &str = "table_times.tex";

/// The variants of `summary` in table order: min-sum before min-max, vertical before normal,
/// anything else after, ties in summary order.
pub fn ordered_variants(summary: &Summary) -> Vec<&VariantResult> {
    fn rank(s: &str, order: &[&str]) -> usize {
        order.iter().position(|o| *o == s).unwrap_or(order.len())
    }
    let mut v: Vec<&VariantResult> = summary.variants.iter().collect();
    v.sort_by_key(|r| (rank(&r.objective, &["minsum", "minmax"]), rank(&r.view, &["vertical", "normal"])));
    v
}

/// The table's content, one entry per column (variant).
#[derive(Debug, Clone)]
pub struct TimesTable {
    /// `uav_times[k][c]`: scanning time of UAV k+1 in column c, `None` if it has no route there.
    pub uav_times: Vec<Vec<Option<f64>>>,
    pub total: Vec<Option<f64>>,
    pub max: Vec<Option<f64>>,
    /// Column c's variant and how its solve ended.
    pub results: Vec<ResultRow>,
}

impl TimesTable {
    /// Collects the table from a summary.
    pub fn new(summary: &Summary) -> TimesTable {
        let vs = ordered_variants(summary);
        let m = vs.iter().flat_map(|v| v.routes.iter().map(|r| r.uav)).max().unwrap_or(0).max(summary.uavs);
        let mut uav_times = vec![vec![None; vs.len()]; m];
        for (c, v) in vs.iter().enumerate() {
            for r in v.routes.iter().filter(|r| r.uav >= 1) {
                let cell: &mut Option<f64> = &mut uav_times[r.uav - 1][c];
                *cell = Some(cell.unwrap_or(0.0) + r.time_s);
            }
        }
        let col = |c: usize| uav_times.iter().filter_map(move |row| row[c]);
        let total = (0..vs.len()).map(|c| col(c).reduce(|a, b| a + b)).collect();
        let max = (0..vs.len()).map(|c| col(c).reduce(f64::max)).collect();
        TimesTable { total, max, uav_times, results: vs.iter().map(|v| v.row.clone()).collect() }
    }

    /// The column names: the variants.
    pub fn variants(&self) -> Vec<&str> {
        self.results.iter().map(|r| r.variant.as_str()).collect()
    }

    /// `(row label, cells)` with `fmt_num` for times, `fmt_gap` for gaps and `fmt_val` for
    /// objective and bound; `missing` for absent values.
    fn rows(
        &self,
        fmt_num: &dyn Fn(f64) -> String,
        fmt_gap: &dyn Fn(f64) -> String,
        fmt_val: &dyn Fn(f64) -> String,
        missing: &str,
    ) -> Vec<(String, Vec<String>)> {
        let nums = |v: &[Option<f64>], f: &dyn Fn(f64) -> String| -> Vec<String> {
            v.iter().map(|x| x.map(f).unwrap_or_else(|| missing.to_string())).collect()
        };
        let of = |f: &dyn Fn(&ResultRow) -> Option<f64>| -> Vec<Option<f64>> { self.results.iter().map(f).collect() };
        let mut rows = Vec::new();
        for (k, t) in self.uav_times.iter().enumerate() {
            rows.push((format!("UAV-{}", k + 1), nums(t, fmt_num)));
        }
        rows.push(("total".into(), nums(&self.total, fmt_num)));
        rows.push(("max".into(), nums(&self.max, fmt_num)));
        rows.push(("status".into(), self.results.iter().map(|r| r.status.clone()).collect()));
        rows.push(("gap".into(), nums(&of(&|r| r.gap), fmt_gap)));
        rows.push(("objective".into(), nums(&of(&|r| r.objective_value), fmt_val)));
        rows.push(("bound".into(), nums(&of(&|r| r.bound), fmt_val)));
        let checked = self.results.iter().map(|r| if r.checked { "yes" } else { "no" }.to_string()).collect();
        rows.push(("checked".into(), checked));
        rows
    }
}

fn caption(summary: &Summary) -> String {
    format!(
        "Scanning time per UAV (s), scenario {}, {} UAVs, endurance {} s; gap as reported by the solver.",
        summary.scenario,
        summary.uavs,
        fmt_g(summary.endurance_s)
    )
}

/// A short number: no trailing zeros beyond two decimals.
fn fmt_g(x: f64) -> String {
    let s = format!("{x:.2}");
    s.trim_end_matches('0').trim_end_matches('.').to_string()
}

/// The times table as Markdown (a caption line, then the table).
pub fn times_markdown(summary: &Summary) -> String {
    let t = TimesTable::new(summary);
    let rows = t.rows(&|x| format!("{x:.2}"), &|g| format!("{:.2} %", 100.0 * g), &|x| format!("{x:.2}"), "—");
    let esc = |s: &str| s.replace('|', "\\|");
    let mut out = String::new();
    let _ = writeln!(out, "_{}_\n", caption(summary));
    let names = t.variants();
    let _ = writeln!(out, "| |{}|", names.iter().map(|v| format!(" {} ", esc(v))).collect::<Vec<_>>().join("|"));
    let _ = writeln!(out, "|---|{}|", vec!["---:"; names.len()].join("|"));
    for (label, cells) in rows {
        let label = if label == "total" || label == "max" { format!("**{label}**") } else { label };
        let _ = writeln!(
            out,
            "| {label} |{}|",
            cells.iter().map(|c| format!(" {} ", esc(c))).collect::<Vec<_>>().join("|")
        );
    }
    out
}

/// Escapes LaTeX special characters.
fn tex_escape(s: &str) -> String {
    let mut o = String::with_capacity(s.len());
    for ch in s.chars() {
        match ch {
            '\\' => o.push_str("\\textbackslash{}"),
            '&' | '%' | '$' | '#' | '_' | '{' | '}' => {
                o.push('\\');
                o.push(ch);
            }
            '~' => o.push_str("\\textasciitilde{}"),
            '^' => o.push_str("\\textasciicircum{}"),
            _ => o.push(ch),
        }
    }
    o
}

/// The times table as a LaTeX `table` with a `tabular` (no packages beyond LaTeX itself).
pub fn times_latex(summary: &Summary) -> String {
    let t = TimesTable::new(summary);
    let rows = t.rows(&|x| format!("{x:.2}"), &|g| format!("{:.2}\\,\\%", 100.0 * g), &|x| format!("{x:.2}"), "--");
    let mut out = String::new();
    let _ = writeln!(out, "\\begin{{table}}[ht]\n\\centering");
    let _ = writeln!(out, "\\caption{{{}}}", tex_escape(&caption(summary)));
    let names = t.variants();
    let _ = writeln!(out, "\\begin{{tabular}}{{l{}}}\n\\hline", "r".repeat(names.len()));
    let head: Vec<String> = names.iter().map(|v| tex_escape(v)).collect();
    let _ = writeln!(out, " & {} \\\\\n\\hline", head.join(" & "));
    let m = t.uav_times.len();
    for (i, (label, cells)) in rows.into_iter().enumerate() {
        let cells: Vec<String> = cells.iter().map(|c| if label == "gap" { c.clone() } else { tex_escape(c) }).collect();
        let _ = writeln!(out, "{} & {} \\\\", tex_escape(&label), cells.join(" & "));
        if i + 1 == m || i == m + 1 {
            let _ = writeln!(out, "\\hline");
        }
    }
    let _ = writeln!(out, "\\hline\n\\end{{tabular}}\n\\end{{table}}");
    out
}

/// The times table as a polars frame: a `row` column of labels and one string column per
/// variant. Numbers are written in full precision (they parse back to the same `f64`), the gap
/// as a fraction, missing values as nulls (empty in CSV), `checked` as `true`/`false`.
pub fn times_frame(summary: &Summary) -> Result<DataFrame> {
    let t = TimesTable::new(summary);
    let full = |x: f64| format!("{x}");
    let rows = t.rows(&full, &full, &full, "");
    let mut cols = vec![Column::new("row".into(), rows.iter().map(|(l, _)| l.clone()).collect::<Vec<String>>())];
    for (c, name) in t.variants().into_iter().enumerate() {
        let vals: Vec<Option<String>> = rows
            .iter()
            .map(|(label, cells)| {
                let s = &cells[c];
                if label == "checked" {
                    Some(if t.results[c].checked { "true" } else { "false" }.to_string())
                } else if s.is_empty() {
                    None
                } else {
                    Some(s.clone())
                }
            })
            .collect();
        if cols.iter().any(|c| c.name().as_str() == name) {
            return Err(Error::input("summary.json", format!("variant name {name:?} is used twice or clashes")));
        }
        cols.push(Column::new(name.into(), vals));
    }
    DataFrame::new_infer_height(cols).map_err(|e| Error::input("times table", e.to_string()))
}

/// Writes `table_times.csv` (through polars), `table_times.md` and `table_times.tex` in `dir`,
/// reading `dir/summary.json`. Returns the paths written.
pub fn write_tables(dir: &Path) -> Result<Vec<PathBuf>> {
    let summary = Summary::load(dir)?;
    let csv_path = dir.join(TIMES_CSV);
    let mut df = times_frame(&summary)?;
    let mut buf: Vec<u8> = Vec::new();
    CsvWriter::new(&mut buf)
        .include_header(true)
        .finish(&mut df)
        .map_err(|e| Error::io(&csv_path, std::io::Error::other(e.to_string())))?;
    write_atomic(&csv_path, &buf)?;
    let md_path = dir.join(TIMES_MD);
    write_atomic(&md_path, times_markdown(&summary).as_bytes())?;
    let tex_path = dir.join(TIMES_TEX);
    write_atomic(&tex_path, times_latex(&summary).as_bytes())?;
    Ok(vec![csv_path, md_path, tex_path])
}

#[cfg(test)]
pub(crate) mod tests {
    use std::collections::BTreeMap;

    use polars::prelude::{CsvReadOptions, SerReader};

    use super::*;
    use crate::experiment::results::{FitSummary, Provenance, RouteSummary, TerrainPreview, WaypointRow};

    /// A synthetic results folder: 3 UAVs, four variants (minmax-normal found no routes),
    /// written in scrambled order to test the column order, a preview with fit error and knots,
    /// and both waypoint files.
    pub(crate) fn synthetic_results(dir: &Path) -> Summary {
        let (nx, ny) = (5usize, 4usize);
        let cell = 100.0;
        write_synthetic_waypoints(dir, nx, ny, cell);
        let summary = Summary {
            scenario: "synthetic".into(),
            terrain_source: "test".into(),
            terrain_points: 400,
            terrain_filled_voids: 0,
            surface: "nurbs".into(),
            fit: Some(FitSummary { control_points: [7, 6], degrees: [3, 3], ..Default::default() }),
            altitude_m: 150.0,
            gsd_m: 0.05,
            footprint_m: [288.3, 216.7],
            cell_size_m: [cell, cell],
            cells: [nx, ny],
            waypoints: nx * ny,
            route_bound_m: 4800.0,
            speed_mps: 8.0,
            endurance_s: 600.0,
            depot: [250.0, 200.0, ground(250.0, 200.0) + 150.0],
            uavs: 3,
            variants: synthetic_variants(),
            fleet_sizing: None,
            timings_s: BTreeMap::new(),
            provenance: Provenance {
                terraplan_version: "test".into(),
                highs: "none".into(),
                config_file: "none".into(),
                started_unix_s: 0,
                host_threads: 1,
                git: None,
            },
            safety: None,
        };
        std::fs::write(dir.join("summary.json"), serde_json::to_string_pretty(&summary).unwrap()).unwrap();
        write_synthetic_preview(dir, nx, ny, cell);
        summary
    }

    /// `waypoints_vertical.csv` and `waypoints_normal.csv` of an `nx` × `ny` cell grid.
    fn write_synthetic_waypoints(dir: &Path, nx: usize, ny: usize, cell: f64) {
        let mut wps: BTreeMap<&str, Vec<WaypointRow>> = BTreeMap::new();
        for (view, dz) in [("vertical", 0.0), ("normal", 5.0)] {
            let mut rows = Vec::new();
            for r in 0..ny {
                for c in 0..nx {
                    let (x, y) = (50.0 + cell * c as f64, 50.0 + cell * r as f64);
                    let g = ground(x, y);
                    rows.push(WaypointRow {
                        id: r * nx + c,
                        x,
                        y,
                        z: g + 150.0 + dz,
                        view: view.into(),
                        pitch_deg: -90.0,
                        heading_deg: 0.0,
                        col: c,
                        row: r,
                        ground_z: g,
                    });
                }
            }
            wps.insert(view, rows);
        }
        let mut csv_text = BTreeMap::new();
        for (view, rows) in &wps {
            let mut s = String::from("id,x,y,z,view,pitch_deg,heading_deg,col,row,ground_z\n");
            for w in rows {
                s.push_str(&format!(
                    "{},{},{},{},{},{},{},{},{},{}\n",
                    w.id, w.x, w.y, w.z, w.view, w.pitch_deg, w.heading_deg, w.col, w.row, w.ground_z
                ));
            }
            csv_text.insert(*view, s);
        }
        for (view, s) in &csv_text {
            std::fs::write(dir.join(format!("waypoints_{view}.csv")), s).unwrap();
        }
    }

    /// Five variants in scrambled order; minmax-normal found no routes.
    fn synthetic_variants() -> Vec<VariantResult> {
        let route = |uav: usize, ids: Vec<usize>, t: f64| RouteSummary {
            uav,
            waypoint_ids: ids,
            length_m: 8.0 * t,
            time_s: t,
            ..Default::default()
        };
        let variant = |objective: &str, view: &str, routes: Vec<RouteSummary>| VariantResult {
            row: ResultRow {
                variant: format!("{objective}-{view}"),
                status: if routes.is_empty() { "TimeLimitNoSolution".into() } else { "Optimal".into() },
                objective_value: if routes.is_empty() { None } else { Some(routes.iter().map(|r| r.length_m).sum()) },
                bound: Some(1000.0),
                gap: if routes.is_empty() { None } else { Some(0.0123) },
                checked: !routes.is_empty(),
                seconds: Some(1.5),
            },
            objective: objective.into(),
            view: view.into(),
            formulation: "flow".into(),
            bound_source: None,
            routes,
        };
        vec![
            variant("minmax-x", "vertical", vec![route(1, vec![0, 1, 2], 100.0)]),
            variant("minmax", "normal", vec![]),
            variant(
                "minsum",
                "normal",
                vec![
                    route(1, vec![0, 1, 2, 3, 4], 450.5),
                    route(2, (5..12).collect(), 512.25),
                    route(3, (12..20).collect(), 599.0),
                ],
            ),
            variant(
                "minmax",
                "vertical",
                vec![
                    route(3, vec![19, 18, 17, 16, 15, 14, 13], 556.15),
                    route(1, (0..6).collect(), 554.64),
                    route(2, (6..13).collect(), 542.08),
                ],
            ),
            variant(
                "minsum",
                "vertical",
                vec![route(1, (0..10).collect(), 572.53), route(2, (10..20).collect(), 593.36), route(3, vec![], 0.0)],
            ),
        ]
    }

    /// A preview with fit error, histogram and knots over the `nx` × `ny` cells.
    fn write_synthetic_preview(dir: &Path, nx: usize, ny: usize, cell: f64) {
        let (gx, gy) = (26usize, 21usize);
        let (dx, dy) = (20.0, 20.0);
        let mut z = Vec::new();
        let mut err = Vec::new();
        for j in 0..gy {
            for i in 0..gx {
                let (x, y) = (i as f64 * dx, j as f64 * dy);
                z.push(ground(x, y));
                err.push(0.5 * ((x / 90.0).sin() * (y / 70.0).cos()));
            }
        }
        let mut cells = Vec::new();
        for r in 0..ny {
            for c in 0..nx {
                let (x0, y0) = (cell * c as f64, cell * r as f64);
                cells.push([x0, y0, x0 + cell, y0 + cell]);
            }
        }
        let preview = TerrainPreview {
            nx: gx,
            ny: gy,
            x0: 0.0,
            y0: 0.0,
            dx,
            dy,
            z,
            fit_error: Some(err),
            fit_error_histogram: Some(
                (0..10).map(|k| (-0.5 + 0.1 * k as f64, -0.4 + 0.1 * k as f64, 10 + k * (9 - k))).collect(),
            ),
            knots_x: Some(vec![0.0, 125.0, 250.0, 375.0, 500.0]),
            knots_y: Some(vec![0.0, 100.0, 200.0, 300.0, 400.0]),
            aoi: [0.0, 0.0, 500.0, 400.0],
            cells,
            dropped: vec![],
            dsm_above_dtm: None,
            polygon: vec![],
            no_fly: vec![],
        };
        std::fs::write(dir.join("terrain_preview.json"), serde_json::to_string(&preview).unwrap()).unwrap();
    }

    pub(crate) fn ground(x: f64, y: f64) -> f64 {
        100.0 + 40.0 * (x / 120.0).sin() * (y / 150.0).cos() + 0.05 * x
    }

    fn read_csv(path: &Path) -> DataFrame {
        CsvReadOptions::default()
            .with_has_header(true)
            .try_into_reader_with_file_path(Some(path.into()))
            .unwrap()
            .finish()
            .unwrap()
    }

    fn cell(df: &DataFrame, col: &str, row: &str) -> Option<String> {
        let labels = df.column("row").unwrap().str().unwrap().clone();
        let k = labels.iter().position(|l| l == Some(row)).unwrap_or_else(|| panic!("no row {row}"));
        let c = df.column(col).unwrap().cast(&polars::prelude::DataType::String).unwrap();
        c.str().unwrap().get(k).map(str::to_string)
    }

    #[test]
    fn csv_totals_and_maxima_match_route_times() {
        let tmp = tempfile::tempdir().unwrap();
        let summary = synthetic_results(tmp.path());
        let files = write_tables(tmp.path()).unwrap();
        assert_eq!(files.len(), 3);
        for f in &files {
            assert!(std::fs::metadata(f).unwrap().len() > 0, "{} is empty", f.display());
        }
        let df = read_csv(&tmp.path().join(TIMES_CSV));
        let names: Vec<String> = df.get_column_names().iter().map(|s| s.to_string()).collect();
        assert_eq!(
            names,
            ["row", "minsum-vertical", "minsum-normal", "minmax-vertical", "minmax-normal", "minmax-x-vertical"]
        );
        assert_eq!(df.height(), 3 + 7);
        for v in &summary.variants {
            let num = |row: &str| cell(&df, &v.row.variant, row).map(|s| s.parse::<f64>().unwrap());
            if v.routes.is_empty() {
                assert_eq!(num("total"), None);
                assert_eq!(num("max"), None);
                assert_eq!(num("UAV-1"), None);
            } else {
                let sum: f64 = v.routes.iter().map(|r| r.time_s).sum();
                let max = v.routes.iter().map(|r| r.time_s).fold(f64::MIN, f64::max);
                assert!((num("total").unwrap() - sum).abs() < 1e-9, "{}: total", v.row.variant);
                assert!((num("max").unwrap() - max).abs() < 1e-9, "{}: max", v.row.variant);
                for r in &v.routes {
                    assert_eq!(num(&format!("UAV-{}", r.uav)), Some(r.time_s));
                }
            }
            assert_eq!(cell(&df, &v.row.variant, "status").as_deref(), Some(v.row.status.as_str()));
            assert_eq!(num("gap"), v.row.gap);
            assert_eq!(num("bound"), v.row.bound);
            assert_eq!(num("objective"), v.row.objective_value);
        }
        // The UAV that a variant does not use at all has an empty cell.
        assert_eq!(cell(&df, "minmax-x-vertical", "UAV-2"), None);
    }

    #[test]
    fn markdown_has_a_row_per_uav_plus_total_and_max() {
        let tmp = tempfile::tempdir().unwrap();
        let summary = synthetic_results(tmp.path());
        let md = times_markdown(&summary);
        let rows: Vec<&str> = md.lines().filter(|l| l.starts_with('|')).collect();
        let header = rows[0];
        assert!(header.find("minsum-vertical").unwrap() < header.find("minsum-normal").unwrap());
        assert!(header.find("minsum-normal").unwrap() < header.find("minmax-vertical").unwrap());
        assert!(header.find("minmax-vertical").unwrap() < header.find("minmax-normal").unwrap());
        for k in 1..=3 {
            assert_eq!(rows.iter().filter(|l| l.starts_with(&format!("| UAV-{k} |"))).count(), 1);
        }
        assert!(!md.contains("UAV-4"));
        assert_eq!(rows.iter().filter(|l| l.starts_with("| **total** |")).count(), 1);
        assert_eq!(rows.iter().filter(|l| l.starts_with("| **max** |")).count(), 1);
        let total = rows.iter().find(|l| l.starts_with("| **total** |")).unwrap();
        assert!(total.contains(" 1165.89 "), "{total}"); // 572.53 + 593.36 + 0
        let n_cols = header.matches('|').count();
        assert!(rows.iter().all(|l| l.matches('|').count() == n_cols), "ragged table:\n{md}");
        assert!(md.contains("1.23 %"));
        assert!(md.contains("TimeLimitNoSolution"));
    }

    #[test]
    fn latex_has_a_tabular_with_every_row() {
        let tmp = tempfile::tempdir().unwrap();
        let summary = synthetic_results(tmp.path());
        let tex = times_latex(&summary);
        assert!(tex.contains("\\begin{tabular}{lrrrrr}"), "{tex}");
        assert!(tex.contains("\\end{tabular}"));
        assert!(tex.contains("minsum-vertical & minsum-normal & minmax-vertical & minmax-normal"));
        for label in ["UAV-1 &", "UAV-2 &", "UAV-3 &", "total &", "max &", "status &", "gap &"] {
            assert_eq!(tex.matches(label).count(), 1, "{label}");
        }
        assert!(tex.contains("1.23\\,\\%"));
        assert!(!tex.contains("_"), "unescaped underscore:\n{tex}");
    }

    #[test]
    fn missing_or_corrupt_summary_is_an_error_naming_it() {
        let tmp = tempfile::tempdir().unwrap();
        let e = write_tables(tmp.path()).unwrap_err().to_string();
        assert!(e.contains("summary.json"), "{e}");
        std::fs::write(tmp.path().join("summary.json"), "{ not json").unwrap();
        let e = write_tables(tmp.path()).unwrap_err().to_string();
        assert!(e.contains("summary.json"), "{e}");
    }
}
