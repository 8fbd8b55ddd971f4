//! Regression checks on optimality gaps and objectives against committed baselines.
//!
//! A baseline (`results/baselines/<scenario>.json`) records, per variant, the objective, bound,
//! gap and checker verdict of a reference run. [`compare`] reports every variant whose route set
//! fails the checker, whose gap grew by more than `gap_tol` (absolute, as a fraction), or whose
//! objective is worse than the baseline by more than `objective_rel_tol` (relative).
//!
//! A baseline is only comparable with a run of the same problem: it records a digest of the
//! config's settings that shape the results (everything but the description, export formats
//! and output folder) and the instance's size (waypoints, UAVs, route bound). A run whose config or instance
//! differs is reported as such, never as "ok" on objectives of another problem.

use std::path::Path;

use serde::{Deserialize, Serialize};

use super::config::Config;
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
    /// [`config_digest`] of the config the baseline was run from (absent in old baselines, which
    /// then fail the check until rewritten with `--update`).
    #[serde(default)]
    pub config_digest: Option<String>,
    /// The instance the baseline solved.
    #[serde(default)]
    pub instance: Option<BaselineInstance>,
    /// The reference rows, without their times.
    pub variants: Vec<ResultRow>,
}

/// The size of the routing problem a baseline solved: a change of terrain data under the same
/// config shows here.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BaselineInstance {
    // compared with the route bound to 1e-9 relative (it is computed, not read)
    pub waypoints: usize,
    pub uavs: usize,
    pub route_bound_m: f64,
}

impl BaselineInstance {
    fn of(s: &Summary) -> BaselineInstance {
        BaselineInstance { waypoints: s.waypoints, uavs: s.uavs, route_bound_m: s.route_bound_m }
    }
}

/// A digest (64-bit FNV-1a, hex) of the config's settings that shape a run's results: the whole
/// config as JSON with sorted keys, less its description, export formats and output folder.
pub fn config_digest(cfg: &Config) -> String {
    let mut v = serde_json::to_value(cfg).unwrap_or(serde_json::Value::Null);
    if let Some(m) = v.as_object_mut() {
        for k in ["description", "output"] {
            m.remove(k);
        }
        // the export formats shape no result; its options do (the hold at each waypoint is
        // flown time, in the endurance model)
        if let Some(e) = m.get_mut("export").and_then(|e| e.as_object_mut()) {
            e.remove("formats");
        }
    }
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in v.to_string().bytes() {
        h ^= u64::from(b);
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    format!("{h:016x}")
}

impl Baseline {
    /// The baseline of a finished run of `cfg`, with default tolerances (gap +0.5 points,
    /// objective +0.1 %).
    pub fn from_summary(cfg: &Config, s: &Summary) -> Baseline {
        Baseline {
            scenario: s.scenario.clone(),
            gap_tol: 0.005,
            objective_rel_tol: 0.001,
            config_digest: Some(config_digest(cfg)),
            instance: Some(BaselineInstance::of(s)),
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

/// Compares a fresh run of `cfg` with its baseline. A config or instance other than the
/// baseline's is the one regression reported: the objectives of another problem say nothing.
pub fn compare(base: &Baseline, cfg: &Config, now: &Summary) -> Vec<Regression> {
    let digest = config_digest(cfg);
    match &base.config_digest {
        Some(b) if *b == digest => {}
        b => {
            return vec![Regression {
                variant: "(config)".into(),
                what: "config".into(),
                baseline: b.clone().unwrap_or_else(|| "not recorded".into()),
                now: format!("{digest} (a different config: rerun with --update if the change is meant)"),
            }];
        }
    }
    let inst = BaselineInstance::of(now);
    if let Some(b) = &base.instance {
        let same_d = (b.route_bound_m - inst.route_bound_m).abs() <= 1e-9 * b.route_bound_m.abs().max(1.0);
        if b.waypoints != inst.waypoints || b.uavs != inst.uavs || !same_d {
            return vec![Regression {
                variant: "(instance)".into(),
                what: "instance".into(),
                baseline: format!("{} waypoints, {} UAVs, D {:.1} m", b.waypoints, b.uavs, b.route_bound_m),
                now: format!(
                    "{} waypoints, {} UAVs, D {:.1} m (the same config made another problem: terrain data changed?)",
                    inst.waypoints, inst.uavs, inst.route_bound_m
                ),
            }];
        }
    }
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
        let fresh = serde_json::to_value(Baseline::from_summary(&quick(), &s)).unwrap();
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

    fn quick() -> Config {
        Config::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("experiments/quick.toml")).unwrap()
    }

    #[test]
    fn a_worse_objective_or_a_wider_gap_is_a_regression() {
        let tmp = tempfile::tempdir().unwrap();
        let s = crate::experiment::tables::tests::synthetic_results(tmp.path());
        let cfg = quick();
        let base = Baseline::from_summary(&cfg, &s);
        let clean: Vec<String> = compare(&base, &cfg, &s).iter().map(|r| r.variant.clone()).collect();
        // Only the variant that found no routes fails, on the checker.
        assert_eq!(clean, ["minmax-normal"]);
        let mut worse = s.clone();
        let v = worse.variants.iter_mut().find(|v| v.row.variant == "minsum-vertical").unwrap();
        v.row.objective_value = v.row.objective_value.map(|o| o * 1.01);
        v.row.gap = Some(0.5);
        let found: Vec<String> = compare(&base, &cfg, &worse)
            .iter()
            .filter(|r| r.variant == "minsum-vertical")
            .map(|r| r.what.clone())
            .collect();
        assert_eq!(found, ["objective", "gap"]);
    }

    /// A baseline of another config, of another instance under the same config, or with no
    /// config recorded is never "ok"; a changed description or export format is not a change,
    /// a changed hold at the waypoints is.
    #[test]
    fn a_baseline_of_another_problem_is_not_compared() {
        let tmp = tempfile::tempdir().unwrap();
        let s = crate::experiment::tables::tests::synthetic_results(tmp.path());
        let cfg = quick();
        let base = Baseline::from_summary(&cfg, &s);
        let what = |b: &Baseline, c: &Config, s: &Summary| -> Vec<String> {
            compare(b, c, s).iter().filter(|r| r.variant.starts_with('(')).map(|r| r.what.clone()).collect()
        };
        assert!(what(&base, &cfg, &s).is_empty());
        let mut cosmetic = cfg.clone();
        cosmetic.description = "another description".into();
        cosmetic.output = Some("elsewhere".into());
        cosmetic.export.formats.clear();
        assert!(what(&base, &cosmetic, &s).is_empty(), "description, output and formats do not shape results");
        let mut hold = cfg.clone();
        hold.export.options.hold_s += 5.0;
        assert_eq!(what(&base, &hold, &s), ["config"], "the hold at each waypoint is flown time");
        let mut other = cfg.clone();
        other.fleet.speed_mps += 1.0;
        assert_eq!(what(&base, &other, &s), ["config"]);
        let mut solver = cfg.clone();
        solver.solver.time_limit_s *= 2.0;
        assert_eq!(what(&base, &solver, &s), ["config"]);
        let mut moved = s.clone();
        moved.waypoints += 1;
        assert_eq!(what(&base, &cfg, &moved), ["instance"]);
        let old = Baseline { config_digest: None, ..base.clone() };
        assert_eq!(what(&old, &cfg, &s), ["config"], "a baseline without its config is not trusted");
        // and the committed baseline is of the committed quick config
        let committed =
            Baseline::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("results/baselines/quick.json")).unwrap();
        assert_eq!(committed.config_digest.as_deref(), Some(config_digest(&cfg).as_str()));
    }
}
