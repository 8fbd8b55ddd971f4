//! `terraplan report`: `paper/REPRODUCTION.md` from saved results — the paper's numbers beside
//! ours, each qualitative claim tested against our figures, and how to regenerate everything.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use super::results::{Summary, VariantResult};
use crate::io::write_atomic;
use crate::{Error, Result};

/// The paper's Table 4 (Death Valley), seconds per UAV, columns min-vertical, min-normal,
/// minmax-vertical, minmax-normal (PAPER-NOTES).
pub const PAPER_TABLE4: [[f64; 4]; 3] =
    [[572.53, 459.92, 554.64, 580.50], [593.36, 595.25, 542.08, 581.56], [442.92, 599.44, 556.15, 572.09]];
/// The rows of the paper's Table 3 (San Diego) that survived conversion: UAV-2 and UAV-3.
pub const PAPER_TABLE3_SURVIVING: [[f64; 4]; 2] = [[553.34, 550.52, 573.67, 542.17], [597.74, 403.72, 579.28, 548.84]];
/// The paper's fit MSE (point-inversion distances), m²: San Diego, Death Valley.
pub const PAPER_MSE: [f64; 2] = [8.966, 0.760];
/// Column order of the paper's tables.
pub const VARIANT_ORDER: [&str; 4] = ["minsum-vertical", "minsum-normal", "minmax-vertical", "minmax-normal"];

fn fmt_opt(v: Option<f64>, digits: usize) -> String {
    v.map(|x| format!("{x:.digits$}")).unwrap_or_else(|| "—".into())
}

fn variant<'a>(s: &'a Summary, name: &str) -> Option<&'a VariantResult> {
    s.variant(name).filter(|v| !v.routes.is_empty())
}

fn total(v: &VariantResult) -> f64 {
    v.routes.iter().map(|r| r.time_s).sum()
}

fn longest(v: &VariantResult) -> f64 {
    v.routes.iter().map(|r| r.time_s).fold(0.0, f64::max)
}

/// Our table in the paper's layout, with the paper's figures beside it where they exist.
fn scenario_table(out: &mut String, s: &Summary, paper: &[(usize, [f64; 4])]) {
    let _ = writeln!(out, "| UAV | {} |", VARIANT_ORDER.map(|v| format!("{v} (ours) | paper")).join(" | "));
    let _ = writeln!(out, "|---|{}", "---|---|".repeat(4));
    let m = s.variants.iter().map(|v| v.routes.len()).max().unwrap_or(0).max(paper.len());
    for k in 0..m {
        let mut row = format!("| UAV-{} |", k + 1);
        for (c, name) in VARIANT_ORDER.iter().enumerate() {
            let ours = variant(s, name).and_then(|v| v.routes.get(k)).map(|r| r.time_s);
            let theirs = paper.iter().find(|(u, _)| *u == k + 1).map(|(_, r)| r[c]);
            let _ = write!(row, " {} | {} |", fmt_opt(ours, 2), fmt_opt(theirs, 2));
        }
        let _ = writeln!(out, "{row}");
    }
    let full = paper.len() == 3;
    let agg = |f: &dyn Fn(&VariantResult) -> f64, g: &dyn Fn(&[f64]) -> f64, label: &str, out: &mut String| {
        let mut row = format!("| **{label}** |");
        for (c, name) in VARIANT_ORDER.iter().enumerate() {
            let ours = variant(s, name).map(f);
            let col: Vec<f64> = paper.iter().map(|(_, r)| r[c]).collect();
            let theirs = if full { Some(g(&col)) } else { None };
            let _ = write!(row, " {} | {} |", fmt_opt(ours, 2), fmt_opt(theirs, 2));
        }
        let _ = writeln!(out, "{row}");
    };
    agg(&total, &|c| c.iter().sum(), "total", out);
    agg(&longest, &|c| c.iter().cloned().fold(0.0, f64::max), "max", out);
    let mut row = String::from("| status, gap |");
    for name in VARIANT_ORDER {
        let cell = s
            .variant(name)
            .map(|v| {
                format!("{} {}", v.row.status, v.row.gap.map(|g| format!("{:.2} %", 100.0 * g)).unwrap_or_default())
            })
            .unwrap_or_else(|| "not run".into());
        let _ = write!(row, " {cell} | |");
    }
    let _ = writeln!(out, "{row}");
}

/// A claim and whether our figures support it.
struct Claim {
    text: String,
    holds: Option<bool>,
    figures: String,
}

fn claims(s: &Summary) -> Vec<Claim> {
    let mut out = Vec::new();
    for view in ["vertical", "normal"] {
        let sum = variant(s, &format!("minsum-{view}"));
        let max = variant(s, &format!("minmax-{view}"));
        if let (Some(a), Some(b)) = (sum, max) {
            out.push(Claim {
                text: format!("min-sum gives the smaller total time ({view} view)"),
                holds: Some(total(a) <= total(b) + 1e-6),
                figures: format!("total {:.2} s (min-sum) vs {:.2} s (min-max)", total(a), total(b)),
            });
            out.push(Claim {
                text: format!("min-max gives the smaller longest route ({view} view)"),
                holds: Some(longest(b) <= longest(a) + 1e-6),
                figures: format!("longest {:.2} s (min-max) vs {:.2} s (min-sum)", longest(b), longest(a)),
            });
        }
    }
    let all: Vec<&VariantResult> = s.variants.iter().filter(|v| !v.routes.is_empty()).collect();
    if !all.is_empty() {
        let worst = all.iter().map(|v| longest(v)).fold(0.0, f64::max);
        out.push(Claim {
            text: "every route meets the endurance bound, and every route set passes the independent checker".into(),
            holds: Some(worst <= s.endurance_s + 1e-6 && all.iter().all(|v| v.row.checked)),
            figures: format!(
                "longest route {:.2} s against {:.0} s; checker passed {}/{}",
                worst,
                s.endurance_s,
                all.iter().filter(|v| v.row.checked).count(),
                all.len()
            ),
        });
    }
    if let Some(fs) = &s.fleet_sizing {
        out.push(Claim {
            text: "three UAVs are needed".into(),
            holds: match (fs.min_uavs, &fs.fewer_infeasible_because) {
                (Some(3), Some(_)) => Some(true),
                (Some(_), Some(_)) => Some(false),
                _ => None,
            },
            figures: format!(
                "fewest UAVs found: {}; one fewer: {}",
                fs.min_uavs.map(|m| m.to_string()).unwrap_or_else(|| "none found".into()),
                fs.fewer_infeasible_because.clone().unwrap_or_else(|| "not proven infeasible".into())
            ),
        });
    }
    out
}

fn verdict(h: Option<bool>) -> &'static str {
    match h {
        Some(true) => "holds",
        Some(false) => "does not hold",
        None => "undecided",
    }
}

/// Writes the report to `out` from the results under `results`.
pub fn write_report(results: &Path, out: &Path) -> Result<PathBuf> {
    // a file there is replaced only if it is a report this writes (its title line)
    if std::fs::symlink_metadata(out).is_ok()
        && !std::fs::read_to_string(out).is_ok_and(|t| t.starts_with(REPORT_TITLE))
    {
        return Err(Error::input(
            "report --out",
            format!("{} exists and is not a report terraplan wrote; move it away or give another path", out.display()),
        ));
    }
    let load = |name: &str| Summary::load(&results.join(name));
    let sd = load("san_diego");
    let dv = load("death_valley");
    if sd.is_err() && dv.is_err() {
        return Err(Error::input(
            "report",
            format!(
                "no results in {}/san_diego or {}/death_valley: run `terraplan run experiments/san_diego.toml` and `… death_valley.toml` first",
                results.display(),
                results.display()
            ),
        ));
    }
    let mut md = String::new();
    header_section(&mut md, results);
    fit_section(&mut md, results, &sd, &dv);
    for (title, s, paper) in [
        (
            "San Diego — Table 3",
            &sd,
            PAPER_TABLE3_SURVIVING.iter().enumerate().map(|(k, r)| (k + 2, *r)).collect::<Vec<_>>(),
        ),
        ("Death Valley — Table 4", &dv, PAPER_TABLE4.iter().enumerate().map(|(k, r)| (k + 1, *r)).collect::<Vec<_>>()),
    ] {
        let _ = writeln!(md, "## {title}: scanning time per UAV, s\n");
        let Ok(s) = s else {
            let _ = writeln!(md, "No saved results.\n");
            continue;
        };
        paper_scenario_section(&mut md, s, &paper);
        plot_links(&mut md, results, s, out);
    }
    // Real terrain: the same pipeline on SRTM tiles (no paper figures to compare with).
    for (title, name) in
        [("Point Loma from SRTM 1″", "point_loma_srtm"), ("Death Valley from SRTM 6″", "death_valley_srtm")]
    {
        if let Ok(s) = load(name) {
            real_terrain_section(&mut md, title, &s);
        }
    }
    write_atomic(out, md.as_bytes())?;
    Ok(out.to_path_buf())
}

/// The report's first line (also how a report file is known as terraplan's).
const REPORT_TITLE: &str = "# Reproduction of Choi et al. (2019) with terraplan";

/// The report's title, where its figures come from, and how to regenerate them.
fn header_section(md: &mut String, results: &Path) {
    let _ = writeln!(md, "{REPORT_TITLE}\n");
    let _ = writeln!(
        md,
        "Generated by `terraplan report` from the saved results in `{}/` — do not edit by hand. \
         Paper figures are from the paper's text (see `../shared/PAPER-NOTES.md`); ours are from the runs whose \
         `summary.json` (config, seeds, solver settings, versions, timings) sits beside each table's source.\n",
        results.display()
    );
    let _ = writeln!(
        md,
        "## Regenerate\n\n```sh\nbash scripts/reproduce.sh   # runs both scenarios, the fit example and this report\n```\n"
    );
}

/// The terrain fit of both paper scenarios beside the paper's MSE, the §2.1 example, and the
/// claim that Death Valley fits better.
fn fit_section(md: &mut String, results: &Path, sd: &Result<Summary>, dv: &Result<Summary>) {
    let _ = writeln!(md, "## Terrain fit (§2.1)\n");
    let _ = writeln!(
        md,
        "| scenario | points | control grid | degrees | tolerance E, m | MSE (inversion), m² ours | paper | vertical RMSE, m | RMSE vs truth, m | max error, m | fit time, s |"
    );
    let _ = writeln!(md, "|---|---|---|---|---|---|---|---|---|---|---|");
    for (k, (name, s)) in [("San Diego", sd), ("Death Valley", dv)].into_iter().enumerate() {
        match s.as_ref().ok().and_then(|s| s.fit.as_ref().map(|f| (s, f))) {
            Some((s, f)) => {
                let _ = writeln!(
                    md,
                    "| {name} | {} | {} × {} | {} × {} | {} | {:.3} | {} | {:.3} | {} | {:.3} | {:.1} |",
                    s.terrain_points,
                    f.control_points[0],
                    f.control_points[1],
                    f.degrees[0],
                    f.degrees[1],
                    f.tolerance_m,
                    f.mse_inversion_m2,
                    PAPER_MSE[k],
                    f.rmse_vertical_m,
                    fmt_opt(f.rmse_truth_m, 3),
                    f.max_error_m,
                    f.seconds
                );
            }
            None => {
                let _ = writeln!(md, "| {name} | — | not fitted | | | — | {} | | | | |", PAPER_MSE[k]);
            }
        }
    }
    let _ = writeln!(
        md,
        "\nOur synthetic clouds carry Gaussian noise of σ = 0.1 m (MSE floor σ² = 0.01 m²) and the fit is held to E = 1 m at \
         every point by the max-error guarantee, so their MSE sits at the noise floor; the paper's 8.966 and 0.760 m² come from \
         real clouds whose noise and fit bound it does not state. The real-terrain sections below give MSE on SRTM data.\n"
    );
    let ex = results.join("fit_example/report.md");
    if let Ok(text) = std::fs::read_to_string(&ex) {
        let _ = writeln!(md, "\n### The §2.1 example: f(x, y) = y·sin x − x·cos y, 41 × 41 points, Γ = 0.1\n");
        let _ = writeln!(md, "{}", text.trim());
        let _ = writeln!(
            md,
            "\nThe paper reports 23 × 21 control points (knot vectors 43 × 43 → 26 × 23) without stating the domain or degrees; PAPER-NOTES infers degrees 2 × 1 from the knot counts.\n"
        );
    }
    if let (Ok(a), Ok(b)) = (sd, dv) {
        if let (Some(fa), Some(fb)) = (&a.fit, &b.fit) {
            let _ = writeln!(
                md,
                "\nClaim: the Death Valley fit is better than San Diego's (moderate curvature): **{}** — MSE {:.3} vs {:.3} m².\n",
                verdict(Some(fb.mse_inversion_m2 < fa.mse_inversion_m2)),
                fb.mse_inversion_m2,
                fa.mse_inversion_m2
            );
        }
    }
}

/// One paper scenario: what was run, our table beside the paper's, every variant's solve, and
/// the paper's claims tested.
fn paper_scenario_section(md: &mut String, s: &Summary, paper: &[(usize, [f64; 4])]) {
    let _ = writeln!(
        md,
        "Scenario `{}`: {} terrain points ({}), {} waypoints ({} × {} cells of {:.1} m at {:.1} m), {} UAVs, D = {:.0} m; surface `{}`.\n",
        s.scenario,
        s.terrain_points,
        s.terrain_source,
        s.waypoints,
        s.cells[0],
        s.cells[1],
        s.cell_size_m[0],
        s.altitude_m,
        s.uavs,
        s.route_bound_m,
        s.surface
    );
    scenario_table(md, s, paper);
    let _ = writeln!(
        md,
        "\n| variant | formulation | status | objective | bound | gap | checked | solve time, s |\n|---|---|---|---|---|---|---|---|"
    );
    for v in &s.variants {
        let _ = writeln!(
            md,
            "| {} | {} | {} | {} | {} | {} | {} | {} |",
            v.row.variant,
            v.formulation,
            v.row.status,
            fmt_opt(v.row.objective_value, 2),
            fmt_opt(v.row.bound, 2),
            v.row.gap.map(|g| format!("{:.3} %", 100.0 * g)).unwrap_or_else(|| "—".into()),
            v.row.checked,
            fmt_opt(v.row.seconds, 1)
        );
    }
    let _ = writeln!(md, "\n### The paper's claims, tested\n\n| claim | verdict | our figures |\n|---|---|---|");
    claim_rows(md, s);
}

/// The claims of `s` as table rows, then a blank line.
fn claim_rows(md: &mut String, s: &Summary) {
    for c in claims(s) {
        let _ = writeln!(md, "| {} | **{}** | {} |", c.text, verdict(c.holds), c.figures);
    }
    let _ = writeln!(md);
}

/// The scenario's PNG plots (sorted by name), linked relative to the report.
fn plot_links(md: &mut String, results: &Path, s: &Summary, out: &Path) {
    let plots = results.join(&s.scenario).join("plots");
    let Ok(rd) = std::fs::read_dir(&plots) else { return };
    let mut pngs: Vec<String> =
        rd.flatten().map(|e| e.file_name().to_string_lossy().into_owned()).filter(|n| n.ends_with(".png")).collect();
    pngs.sort();
    for p in pngs {
        let rel = pathdiff(&plots.join(&p), out.parent().unwrap_or(Path::new(".")));
        let _ = writeln!(md, "![{p}]({rel})");
    }
    let _ = writeln!(md);
}

/// A real-terrain scenario: its terrain and fit in brief, its times table and the claims.
fn real_terrain_section(md: &mut String, title: &str, s: &Summary) {
    let _ = writeln!(md, "## Real terrain: {title}\n");
    let _ = writeln!(
        md,
        "Scenario `{}`: {} ({} grid nodes, {} holes filled), {} waypoints, {} UAVs.",
        s.scenario, s.terrain_source, s.terrain_points, s.terrain_filled_voids, s.waypoints, s.uavs
    );
    if let Some(f) = &s.fit {
        let _ = writeln!(
            md,
            "Fit: {} × {} control points at E = {} m, vertical RMSE {:.3} m, max {:.3} m, MSE (inversion) {:.3} m².",
            f.control_points[0],
            f.control_points[1],
            f.tolerance_m,
            f.rmse_vertical_m,
            f.max_error_m,
            f.mse_inversion_m2
        );
    }
    let _ = writeln!(md, "\n{}\n", super::tables::times_markdown(s).trim());
    let _ = writeln!(md, "| claim | verdict | our figures |\n|---|---|---|");
    claim_rows(md, s);
}

/// `target` relative to `base` (both relative to the working directory).
fn pathdiff(target: &Path, base: &Path) -> String {
    let t: Vec<_> = target.components().collect();
    let b: Vec<_> = base.components().collect();
    let common = t.iter().zip(&b).take_while(|(a, b)| a == b).count();
    let mut p = PathBuf::new();
    for _ in common..b.len() {
        p.push("..");
    }
    for c in &t[common..] {
        p.push(c);
    }
    p.display().to_string()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn report_tests_claims_against_saved_figures() {
        let tmp = tempfile::tempdir().unwrap();
        let results = tmp.path().join("results");
        let dv = results.join("death_valley");
        std::fs::create_dir_all(&dv).unwrap();
        let mut s = crate::experiment::tables::tests::synthetic_results(&dv);
        s.scenario = "death_valley".into();
        s.variants.retain(|v| VARIANT_ORDER.contains(&v.row.variant.as_str()));
        std::fs::write(dv.join("summary.json"), serde_json::to_string(&s).unwrap()).unwrap();
        let out = tmp.path().join("paper/REPRODUCTION.md");
        write_report(&results, &out).unwrap();
        let md = std::fs::read_to_string(&out).unwrap();
        // The paper's Table 4 figures sit beside ours.
        assert!(md.contains("572.53") && md.contains("1608.81"), "{md}");
        // Each claim is decided from the saved routes.
        let mut decided = 0;
        for view in ["vertical", "normal"] {
            let sum = s.variants.iter().find(|v| v.row.variant == format!("minsum-{view}"));
            let max = s.variants.iter().find(|v| v.row.variant == format!("minmax-{view}"));
            if let (Some(a), Some(b)) = (sum, max) {
                if a.routes.is_empty() || b.routes.is_empty() {
                    continue;
                }
                let holds = total(a) <= total(b) + 1e-6;
                let line = md
                    .lines()
                    .find(|l| l.contains(&format!("min-sum gives the smaller total time ({view} view)")))
                    .unwrap_or_else(|| panic!("claim for {view} missing:\n{md}"));
                assert!(line.contains(if holds { "**holds**" } else { "**does not hold**" }), "{line}");
                decided += 1;
            }
        }
        assert!(decided >= 1, "no claim could be decided from the synthetic results");
        assert!(md.contains("No saved results") || md.contains("San Diego"));
        // Without any results the report refuses, naming what to run.
        let e = write_report(&tmp.path().join("nothing"), &out).unwrap_err().to_string();
        assert!(e.contains("terraplan run"), "{e}");
    }
}
