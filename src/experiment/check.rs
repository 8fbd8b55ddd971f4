//! Regression checks on optimality gaps and objectives against committed baselines.
//!
//! A baseline (`results/baselines/<scenario>.json`) records, per variant, the objective, bound,
//! gap and checker verdict of a reference run. [`compare`] reports every variant whose route set
//! fails the checker, whose gap grew by more than `gap_tol` (absolute, as a fraction), or whose
//! objective is worse than the baseline by more than `objective_rel_tol` (relative).

use std::path::Path;

use serde::{Deserialize, Serialize};

use super::results::Summary;
use crate::Result;
use crate::io::{read_json, write_json};

/// Baseline figures of one variant.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BaselineVariant {
    pub variant: String,
    pub status: String,
    pub objective_value: Option<f64>,
    pub bound: Option<f64>,
    pub gap: Option<f64>,
    pub checked: bool,
}

/// A committed baseline for one scenario.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Baseline {
    pub scenario: String,
    /// Tolerances the check applies.
    pub gap_tol: f64,
    pub objective_rel_tol: f64,
    pub variants: Vec<BaselineVariant>,
}

impl Baseline {
    /// The baseline of a finished run, with default tolerances (gap +0.5 points, objective +0.1 %).
    pub fn from_summary(s: &Summary) -> Baseline {
        Baseline {
            scenario: s.scenario.clone(),
            gap_tol: 0.005,
            objective_rel_tol: 0.001,
            variants: s
                .variants
                .iter()
                .map(|v| BaselineVariant {
                    variant: v.variant.clone(),
                    status: v.status.clone(),
                    objective_value: v.objective_value,
                    bound: v.bound,
                    gap: v.gap,
                    checked: v.checked,
                })
                .collect(),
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
        let Some(v) = now.variants.iter().find(|v| v.variant == b.variant) else {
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
