//! Regression checks on optimality gaps and objectives against committed baselines.
//!
//! A baseline (`results/baselines/<scenario>.json`) records, per variant, the objective, bound,
//! gap and checker verdict of a reference run. [`compare`] reports every variant whose route set
//! fails the checker, whose gap grew by more than `gap_tol` (absolute, as a fraction), or whose
//! objective is worse than the baseline by more than `objective_rel_tol` (relative).

use std::path::Path;

use serde::{Deserialize, Serialize};

use super::results::{ResultRow, Summary};
use crate::Result;
use crate::io::{read_json, write_json};

/// A committed baseline for one scenario.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Baseline {
    pub scenario: String,
    /// Tolerances the check applies.
    pub gap_tol: f64,
    pub objective_rel_tol: f64,
    /// The reference rows, without their times.
    pub variants: Vec<ResultRow>,
}

impl Baseline {
    /// The baseline of a finished run, with default tolerances (gap +0.5 points, objective +0.1 %).
    pub fn from_summary(s: &Summary) -> Baseline {
        Baseline {
            scenario: s.scenario.clone(),
            gap_tol: 0.005,
            objective_rel_tol: 0.001,
            variants: s.rows().map(|r| ResultRow { seconds: None, ..r.clone() }).collect(),
        }
    }
    pub fn load(path: &Path) -> Result<Baseline> {
        read_json(path)
    }
    pub fn save(&self, path: &Path) -> Result<()> {
        write_json(path, self)
    }
}

/// One regression found.
#[derive(Debug, Clone, Serialize)]
pub struct Regression {
    pub variant: String,
    pub what: String,
    pub baseline: String,
    pub now: String,
}

impl std::fmt::Display for Regression {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{:<16} {:<10} baseline {:>14}  now {:>14}", self.variant, self.what, self.baseline, self.now)
    }
}

fn show(v: Option<f64>) -> String {
    v.map(|x| format!("{x:.4}")).unwrap_or_else(|| "none".into())
}

/// Compares a fresh run with its baseline.
pub fn compare(base: &Baseline, now: &Summary) -> Vec<Regression> {
    let mut out = Vec::new();
    for b in &base.variants {
        let Some(v) = now.rows().find(|v| v.variant == b.variant) else {
            out.push(Regression {
                variant: b.variant.clone(),
                what: "missing".into(),
                baseline: b.status.clone(),
                now: "not run".into(),
            });
            continue;
        };
        if !v.checked {
            out.push(Regression {
                variant: b.variant.clone(),
                what: "checker".into(),
                baseline: b.checked.to_string(),
                now: format!("failed ({})", v.status),
            });
        }
        match (b.objective_value, v.objective_value) {
            (Some(bo), Some(vo)) if vo > bo * (1.0 + base.objective_rel_tol) + 1e-9 => out.push(Regression {
                variant: b.variant.clone(),
                what: "objective".into(),
                baseline: show(Some(bo)),
                now: format!("{} (+{:.3} %)", show(Some(vo)), 100.0 * (vo - bo) / bo),
            }),
            (Some(bo), None) => out.push(Regression {
                variant: b.variant.clone(),
                what: "objective".into(),
                baseline: show(Some(bo)),
                now: format!("none ({})", v.status),
            }),
            _ => {}
        }
        let bg = b.gap.unwrap_or(f64::INFINITY);
        let vg = v.gap.unwrap_or(f64::INFINITY);
        if vg > bg + base.gap_tol && !(bg.is_infinite() && vg.is_infinite()) {
            out.push(Regression {
                variant: b.variant.clone(),
                what: "gap".into(),
                baseline: show(b.gap),
                now: show(v.gap),
            });
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The committed baseline reads, and a baseline written from a summary has the committed
    /// layout: the six keys per variant, no time.
    #[test]
    fn baselines_keep_their_layout_without_times() {
        let committed = Path::new(env!("CARGO_MANIFEST_DIR")).join("results/baselines/quick.json");
        let b = Baseline::load(&committed).unwrap();
        assert!(!b.variants.is_empty() && b.variants.iter().all(|r| r.seconds.is_none()));
        let tmp = tempfile::tempdir().unwrap();
        let s = crate::experiment::tables::tests::synthetic_results(tmp.path());
        let fresh = serde_json::to_value(Baseline::from_summary(&s)).unwrap();
        let keys: Vec<&str> = fresh["variants"][0].as_object().unwrap().keys().map(String::as_str).collect();
        let mut want = vec!["variant", "status", "objective_value", "bound", "gap", "checked"];
        let mut got = keys.clone();
        want.sort_unstable();
        got.sort_unstable();
        assert_eq!(got, want);
        let mut typo = fresh.clone();
        typo["variants"][0]["chekced"] = serde_json::json!(true);
        assert!(serde_json::from_value::<Baseline>(typo).is_err(), "a misspelt key is refused");
    }

    #[test]
    fn a_worse_objective_or_a_wider_gap_is_a_regression() {
        let tmp = tempfile::tempdir().unwrap();
        let s = crate::experiment::tables::tests::synthetic_results(tmp.path());
        let base = Baseline::from_summary(&s);
        let clean: Vec<String> = compare(&base, &s).iter().map(|r| r.variant.clone()).collect();
        // Only the variant that found no routes fails, on the checker.
        assert_eq!(clean, ["minmax-normal"]);
        let mut worse = s.clone();
        let v = worse.variants.iter_mut().find(|v| v.row.variant == "minsum-vertical").unwrap();
        v.row.objective_value = v.row.objective_value.map(|o| o * 1.01);
        v.row.gap = Some(0.5);
        let found: Vec<String> =
            compare(&base, &worse).iter().filter(|r| r.variant == "minsum-vertical").map(|r| r.what.clone()).collect();
        assert_eq!(found, ["objective", "gap"]);
    }
}
