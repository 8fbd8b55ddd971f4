//! The paper's §2.1 fit example, f(x, y) = y·sin x − x·cos y on 41 × 41 points with Γ = 0.1,
//! run in three set-ups and saved as `report.md` + `report.json` for the reproduction report.
//!
//! The paper states neither the domain nor (consistently) the degrees; we use x, y ∈ [−π, π]
//! and report degrees 3 × 3 (what the text implies), 2 × 1 (what its knot counts imply, per
//! PAPER-NOTES) and the paper's literal Algorithm 3 (no error refresh, no extra passes, no
//! max-error guarantee).

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use crate::io::write_atomic;
use crate::nurbs::{FitOptions, FitReport, fit_grid};
use crate::terrain::GridCloud;
use crate::{Error, Result};

/// The example's grid.
pub fn example_grid() -> Result<GridCloud> {
    use std::f64::consts::PI;
    let n = 41;
    let d = 2.0 * PI / (n - 1) as f64;
    let z = (0..n)
        .flat_map(|j| (0..n).map(move |i| (-PI + i as f64 * d, -PI + j as f64 * d)))
        .map(|(x, y)| y * x.sin() - x * y.cos())
        .collect();
    let mut g = GridCloud::new(n, n, -PI, -PI, d, d, z)?;
    g.source = "y·sin x − x·cos y on [−π, π]², 41 × 41".into();
    Ok(g)
}

/// Runs the example into `out` (a folder) and returns the files written.
pub fn run(out: &Path) -> Result<Vec<PathBuf>> {
    // a report.md or report.json already there is replaced only if it is this example's
    for (name, ours) in [
        ("report.md", (|t: &str| t.starts_with("| set-up | control grid")) as fn(&str) -> bool),
        ("report.json", |t: &str| {
            serde_json::from_str::<Vec<(String, serde_json::Value)>>(t).is_ok_and(|r| !r.is_empty())
        }),
    ] {
        let p = out.join(name);
        if std::fs::symlink_metadata(&p).is_ok() && !std::fs::read_to_string(&p).is_ok_and(|t| ours(&t)) {
            return Err(Error::input(
                "fit --example --out",
                format!("{} exists and is not this example's report; move it away or give another folder", p.display()),
            ));
        }
    }
    let g = example_grid()?;
    let base = FitOptions { tolerance_m: 0.1, ..FitOptions::default() };
    let setups: Vec<(&str, FitOptions)> = vec![
        ("degrees 3 × 3 (terraplan defaults)", base.clone()),
        ("degrees 2 × 1 (the paper's knot counts)", FitOptions { degree_u: 2, degree_v: 1, ..base.clone() }),
        (
            "degrees 3 × 3, the paper's Algorithm 3 literally",
            FitOptions {
                refresh_errors: false,
                extra_final_passes: 0,
                knot_placement_sweeps: 0,
                max_error_guarantee: false,
                ..base.clone()
            },
        ),
    ];
    let mut reports: Vec<(String, FitReport)> = Vec::new();
    for (name, o) in setups {
        let (_, r) = fit_grid(&g, &o)?;
        reports.push((name.to_string(), r));
    }
    let mut md = String::new();
    let _ = writeln!(
        md,
        "| set-up | control grid | knot vectors (initial → final) | max error | share > Γ | MSE (inversion) | share of points with vertical error > 0.03 |\n|---|---|---|---|---|---|---|"
    );
    for (name, r) in &reports {
        // The paper: "only a small portion of the points have an error greater than 0.03".
        let above_003: usize = r.error_histogram.iter().filter(|b| b.lo >= 0.03 - 1e-12).map(|b| b.count).sum();
        let _ = writeln!(
            md,
            "| {name} | {} × {} | {} × {} → {} × {} | {:.4} | {:.2} % | {} | {} |",
            r.control_grid[0],
            r.control_grid[1],
            r.initial_knot_vector_sizes[0],
            r.initial_knot_vector_sizes[1],
            r.knot_vector_sizes[0],
            r.knot_vector_sizes[1],
            r.max_error,
            100.0 * r.share_above_tolerance,
            r.mse_inversion.map(|m| format!("{m:.2e}")).unwrap_or_else(|| "—".into()),
            if r.error_histogram.is_empty() {
                "—".into()
            } else {
                format!("{:.1} %", 100.0 * above_003 as f64 / r.points as f64)
            }
        );
    }
    let _ = writeln!(md, "| paper (Fig. 2) | 23 × 21 | 43 × 43 → 26 × 23 | ≤ 0.1 | — | — | \"a small portion\" |");
    std::fs::create_dir_all(out).map_err(|e| Error::io(out, e))?;
    let p_md = out.join("report.md");
    write_atomic(&p_md, md.as_bytes())?;
    let p_json = out.join("report.json");
    crate::io::write_json(&p_json, &reports)?;
    Ok(vec![p_md, p_json])
}
