//! What to solve (objective, formulation, warm start) and how (HiGHS options), validated before any
//! work starts.

use std::fmt;
use std::path::PathBuf;
use std::str::FromStr;

use serde::{Deserialize, Serialize};

use crate::{Error, Result};

/// The routing objective.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Objective {
    /// Minimise the total distance of all routes (eq. 30): best when the UAVs fly one after another.
    MinSum,
    /// Minimise the longest route (eq. 41/42): best when the UAVs fly at once.
    MinMax,
}

/// The model handed to HiGHS (or none, for the heuristic alone).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Formulation {
    /// The paper's three-index arc-flow model x_ijk, y_ijk (eqs 30–40, 41–52), errata fixed.
    Paper,
    /// The paper's model plus symmetry breaking: route lengths non-increasing in k.
    PaperSym,
    /// Two-index single-commodity distance-flow model for identical UAVs, with arc elimination,
    /// a rounded fleet bound, two-cycle cuts and (min-max) y_i0 ≤ L.
    TwoIndex,
    /// Two-commodity distance flow on undirected edges (min-sum, symmetric distances): half the
    /// binaries of `TwoIndex` and no route orientations to branch over. For min-max the main solve
    /// is `TwoIndex`'s; only its min-sum bound solve uses this model.
    TwoCommodity,
    /// The construction + local-search heuristic alone; no MILP, no proof.
    Heuristic,
    /// Min-max: bisection on the route bound L; each probe decides whether m routes of at most L
    /// cover every waypoint, with the model `bisection_probe` names. For min-sum it is the
    /// two-index model.
    Bisection,
}

/// The model of a min-max bisection probe at route bound v.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ProbeModel {
    /// The min-sum distance-constrained model with route bound R = v and at most m routes, its total
    /// capped at m·v (two-commodity for a symmetric matrix, two-index otherwise): infeasible, or a
    /// proven bound above m·v, shows L* > v; any solution has every route ≤ v. Its LP is much
    /// stronger than the min-max model's, whose L only bounds each route's flow from above.
    MinSum,
    /// The min-max two-index model restricted to routes ≤ v.
    MinMax,
}

/// Whether HiGHS gets a starting solution.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum WarmStart {
    /// Run the heuristic first and hand its routes to HiGHS as a full start (`Model::set_solution`).
    Heuristic,
    /// No start: HiGHS on its own.
    None,
}

macro_rules! text_enum {
    ($t:ty, $what:literal, $($v:path => $s:literal),+) => {
        impl $t {
            /// The name used in JSON, CSV and on the command line.
            pub fn as_str(&self) -> &'static str {
                match self { $($v => $s),+ }
            }
        }
        impl fmt::Display for $t {
            fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                f.write_str(self.as_str())
            }
        }
        impl FromStr for $t {
            type Err = Error;
            fn from_str(s: &str) -> Result<Self> {
                match s {
                    $($s => Ok($v),)+
                    _ => Err(Error::input($what, format!("unknown value {s:?}; expected one of: {}", [$($s),+].join(", ")))),
                }
            }
        }
    };
}

text_enum!(Objective, "objective", Objective::MinSum => "minsum", Objective::MinMax => "minmax");
text_enum!(Formulation, "formulation", Formulation::Paper => "paper", Formulation::PaperSym => "paper-sym",
    Formulation::TwoIndex => "two-index", Formulation::TwoCommodity => "two-commodity", Formulation::Heuristic => "heuristic", Formulation::Bisection => "bisection");
text_enum!(ProbeModel, "bisection_probe", ProbeModel::MinSum => "minsum", ProbeModel::MinMax => "minmax");
text_enum!(WarmStart, "warm_start", WarmStart::Heuristic => "heuristic", WarmStart::None => "none");

/// Solver settings. Every field has a default; unknown fields are rejected.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SolverSettings {
    /// Wall-clock limit of the whole solve, seconds: the heuristic starts, the min-sum bound solve,
    /// cut rounds, bisection probes and HiGHS all take their time from it.
    pub time_limit_s: f64,
    /// HiGHS `mip_rel_gap`, |ub − lb| / |ub|. HiGHS's own default is 1e-4 (0.01 %): "optimal" then
    /// means within that gap. 0 asks for a strict proof.
    pub mip_rel_gap: f64,
    /// HiGHS threads. The HiGHS thread pool is fixed by the first solve in a process: every later
    /// solve in the same process must ask for the same number (checked).
    pub threads: usize,
    /// HiGHS `random_seed` and the heuristic's seed.
    pub seed: u64,
    /// HiGHS presolve on/off.
    pub presolve: bool,
    /// Presolve for the min-max model (and its min-max bisection probes); off unless set (see
    /// [`SolverSettings::minmax_presolve`]).
    pub presolve_minmax: Option<bool>,
    pub formulation: Formulation,
    pub warm_start: WarmStart,
    /// Whether a UAV may stay at the depot (arc 0 → n+1 in the paper model). The paper's arc set
    /// contains that arc, so its literal model allows it: m is then the fleet available, not the
    /// number that must fly.
    pub allow_empty_routes: bool,
    /// HiGHS log file. Without one, the log goes to a temporary file that is read for the
    /// incumbent/bound trajectory and then deleted.
    pub log_file: Option<PathBuf>,
    /// Local-search iterations (ruin-and-recreate rounds) of the heuristic; deterministic.
    pub heuristic_iterations: usize,
    /// Wall-clock safety net of the heuristic, seconds (a run used as a start also stops at its
    /// share of the solve's time left: a quarter, or above `sparse_above` 0.8 for min-sum and 0.6
    /// for min-max). Its budgets are `heuristic_iterations` and `heuristic_work_per_s`: below the
    /// cap the result depends on them and the seed only, the same on every machine; a result
    /// records its iterations, its work and whether the cap stopped it (`heuristic_stopped_by_clock`).
    /// Not budgeted by work: fleet sizing's runs (they stop at their first routes within D) and
    /// the start of the min-sum bound solve of min-max (a quarter of the iterations, capped by a
    /// quarter of that solve's time; its clock stop is OR-ed into `heuristic_stopped_by_clock`).
    pub heuristic_time_limit_s: f64,
    /// The heuristic's work budget per second of its nominal time share (its share of
    /// `time_limit_s`, at most `heuristic_time_limit_s`): a run stops at whichever of
    /// `heuristic_iterations` and this many work units times its share it reaches first. Work is
    /// counted (moves and insertions priced, waypoints re-measured), not timed, so the result is the
    /// same on every machine that does the work within the share. The default is calibrated to end
    /// at about three quarters of the share on a reference machine (benches/README.md, "The
    /// heuristic's work budget"); a machine too slow for it hits the clock cap instead and the
    /// result says `heuristic_stopped_by_clock`. 0: iterations only.
    pub heuristic_work_per_s: f64,
    /// Run the quick infeasibility arguments (round trip > D, fleet bound) before HiGHS; when one
    /// holds, HiGHS is not run and the status is `InfeasiblePrecheck`.
    pub precheck: bool,
    /// For min-max with the two-index or bisection model: at most this share of the time limit goes
    /// to a min-sum solve whose bound / m is a lower bound on the longest route (0 = skip; the
    /// unused part returns to the min-max solve). Default 0.3, as in the bench.
    pub minsum_bound_share: f64,
    /// Two-index: rounds of root subtour-elimination cut separation (LP, min cuts, re-solve) before
    /// the MILP; 0 = none. Capped at 20 % of the time limit.
    pub sec_rounds: usize,
    /// The model of each min-max bisection probe.
    pub bisection_probe: ProbeModel,
    /// Above this many waypoints the flow models keep only each waypoint's `neighbours` nearest
    /// waypoint edges (and the depot's and the heuristic routes' edges): their size grows as n·k,
    /// not n². Their solutions are routes of the full instance; their HiGHS bound is not a bound of
    /// it, so the reported bound is then the Lagrangian or another combinatorial one.
    pub sparse_above: usize,
    /// Nearest neighbours per waypoint in a restricted model.
    pub neighbours: usize,
    /// Min-max: at most this share of the time left goes to the column-generation bound on the
    /// longest route ([`super::colgen`]: the set-covering LP over routes ≤ v, by bisection on v),
    /// run before the bisection or the MILP (0 = skip). Its unused part returns to them.
    pub colgen_share: f64,
    /// The column-generation bound runs up to this many waypoints (its pricing table grows as n²).
    pub colgen_max_waypoints: usize,
    /// Min-max: where the column-generation LP cannot close the gap, branch-and-price tries to
    /// prove the incumbent within `mip_rel_gap` (false: the LP bound alone).
    pub colgen_branch: bool,
    /// Min-max: the most subset-row cuts (over three waypoints) the column-generation LP adds where
    /// it converges at a fractional solution, at most 64 (0 = none: the plain set-covering LP).
    pub colgen_sr_cuts: usize,
    /// Min-max: the most distance-capacity cuts (the routes that visit a set of waypoints enter
    /// it at least ⌈its spanning tree with the depot / (v − its nearest leg)⌉ times) the
    /// column-generation LP adds, at most 256 (0 = none).
    pub colgen_cap_cuts: usize,
    /// Min-max: the column-generation LP's ng-neighbourhoods (12 nearest waypoints each) grow
    /// over the cycles of its converged routes up to this many waypoints each, at most 32 (12, the
    /// default, or less: they stay as they are).
    pub colgen_ng_max: usize,
    /// Min-max: the column generation's pricing joins two labels of length ≤ v/2 where the
    /// distances are exactly symmetric (false: labels run to v, as before).
    pub colgen_bidirectional: bool,
    /// Above this many waypoints the radial bound stage runs ([`super::scale_bound`]: the forest
    /// bound with nested depot cuts, which prices in the deadheading D forces), after the
    /// heuristic, with at most `radial_share` of the time left (0 = skip).
    pub radial_above: usize,
    pub radial_share: f64,
}

impl Default for SolverSettings {
    fn default() -> Self {
        SolverSettings {
            time_limit_s: 300.0,
            mip_rel_gap: 1e-4,
            threads: 1,
            seed: 0,
            presolve: true,
            presolve_minmax: None,
            formulation: Formulation::TwoCommodity,
            warm_start: WarmStart::Heuristic,
            allow_empty_routes: true,
            log_file: None,
            heuristic_iterations: 20000,
            heuristic_time_limit_s: 60.0,
            heuristic_work_per_s: super::heuristic::DEFAULT_WORK_PER_S,
            precheck: true,
            minsum_bound_share: 0.3,
            sec_rounds: 0,
            bisection_probe: ProbeModel::MinSum,
            sparse_above: 250,
            neighbours: 12,
            colgen_share: 0.9,
            colgen_max_waypoints: 150,
            colgen_branch: true,
            colgen_sr_cuts: 64,
            colgen_cap_cuts: super::colgen::MAX_CAP_CUTS,
            colgen_ng_max: 12,
            colgen_bidirectional: true,
            radial_above: 250,
            radial_share: 0.3,
        }
    }
}

impl SolverSettings {
    /// Whether HiGHS presolves the two-index min-max model: `presolve_minmax`, off when unset. On
    /// that model HiGHS's presolve can run far past its time limit without reaching the root LP,
    /// and the time limit is a promise: on san_diego, normal view, it took 92 s where 15 s were
    /// left (a 300 s run ended at 376.6 s), and on point_loma_srtm, normal view, the whole 120 s
    /// (no bound; a 2.97 % gap in 90 s without it).
    pub fn minmax_presolve(&self) -> bool {
        self.presolve_minmax.unwrap_or(false)
    }

    /// These settings with `KEY=VALUE` overrides applied (VALUE a TOML value; a bare word is read
    /// as a string), validated. Unknown keys and wrongly typed values are refused by name.
    pub fn with_overrides(&self, pairs: &[String]) -> Result<Self> {
        if pairs.is_empty() {
            return Ok(self.clone());
        }
        let mut table = toml::Table::try_from(self)
            .map_err(|e| Error::input("solver settings", format!("cannot represent as TOML: {e}")))?;
        for pair in pairs {
            let Some((key, value)) = pair.split_once('=') else {
                return Err(Error::input(format!("--set {pair}"), "expected KEY=VALUE, e.g. sec_rounds=5"));
            };
            let key = key.trim();
            let value = value.trim();
            let parsed: toml::Value = match toml::from_str::<toml::Table>(&format!("v = {value}")) {
                Ok(mut t) => t.remove("v").unwrap_or(toml::Value::String(value.into())),
                Err(_) => toml::Value::String(value.into()),
            };
            table.insert(key.to_string(), parsed);
        }
        let s: SolverSettings = table.try_into().map_err(|e: toml::de::Error| {
            Error::input(format!("--set {}", pairs.join(" ")), e.message().to_string())
        })?;
        s.validate()?;
        Ok(s)
    }

    /// Rejects out-of-range values, naming the field.
    pub fn validate(&self) -> Result<()> {
        let bad = |field: &str, msg: String| Err(Error::input(format!("solver settings field {field}"), msg));
        if self.time_limit_s.is_nan() || self.time_limit_s <= 0.0 {
            return bad("time_limit_s", format!("{} must be > 0 (may be infinite)", self.time_limit_s));
        }
        if !(0.0..1.0).contains(&self.mip_rel_gap) {
            return bad("mip_rel_gap", format!("{} must be in [0, 1)", self.mip_rel_gap));
        }
        if self.threads == 0 || self.threads > 256 {
            return bad("threads", format!("{} must be in 1..=256", self.threads));
        }
        if !(0.0..=1e12).contains(&self.heuristic_work_per_s) {
            return bad(
                "heuristic_work_per_s",
                format!(
                    "{} must be in [0, 1e12] work units per second (default {:e}; 0: iterations only)",
                    self.heuristic_work_per_s,
                    super::heuristic::DEFAULT_WORK_PER_S
                ),
            );
        }
        if self.heuristic_time_limit_s.is_nan() || self.heuristic_time_limit_s <= 0.0 {
            return bad("heuristic_time_limit_s", format!("{} must be > 0", self.heuristic_time_limit_s));
        }
        if !(0.0..1.0).contains(&self.minsum_bound_share) {
            return bad("minsum_bound_share", format!("{} must be in [0, 1)", self.minsum_bound_share));
        }
        if !(0.0..1.0).contains(&self.colgen_share) {
            return bad("colgen_share", format!("{} must be in [0, 1)", self.colgen_share));
        }
        if !(0.0..1.0).contains(&self.radial_share) {
            return bad("radial_share", format!("{} must be in [0, 1)", self.radial_share));
        }
        if self.colgen_sr_cuts > super::colgen::MAX_CUTS {
            return bad(
                "colgen_sr_cuts",
                format!("{} must be at most {}", self.colgen_sr_cuts, super::colgen::MAX_CUTS),
            );
        }
        if self.colgen_cap_cuts > super::colgen::MAX_CAP_CUTS {
            return bad(
                "colgen_cap_cuts",
                format!("{} must be at most {}", self.colgen_cap_cuts, super::colgen::MAX_CAP_CUTS),
            );
        }
        if self.colgen_ng_max > super::colgen::NG_MAX {
            return bad(
                "colgen_ng_max",
                format!("{} must be at most {} (an ng-memory is 32 bits)", self.colgen_ng_max, super::colgen::NG_MAX),
            );
        }
        if self.colgen_max_waypoints > 2000 {
            return bad("colgen_max_waypoints", format!("{} must be at most 2000", self.colgen_max_waypoints));
        }
        if self.neighbours == 0 || self.neighbours > 1000 {
            return bad("neighbours", format!("{} must be in 1..=1000", self.neighbours));
        }
        if self.formulation == Formulation::Heuristic && self.warm_start == WarmStart::None {
            return bad("warm_start", "formulation \"heuristic\" needs warm_start \"heuristic\"".into());
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_round_trip_and_validation_names_field() {
        for f in [
            Formulation::Paper,
            Formulation::PaperSym,
            Formulation::TwoIndex,
            Formulation::TwoCommodity,
            Formulation::Heuristic,
            Formulation::Bisection,
        ] {
            assert_eq!(f.as_str().parse::<Formulation>().unwrap(), f);
            assert_eq!(serde_json::to_string(&f).unwrap(), format!("\"{f}\""));
        }
        assert_eq!("minmax".parse::<Objective>().unwrap(), Objective::MinMax);
        assert!("max".parse::<Objective>().is_err());
        let s = SolverSettings { mip_rel_gap: 2.0, ..Default::default() };
        assert!(s.validate().unwrap_err().to_string().contains("mip_rel_gap"));
        for bad in [-1.0, f64::NAN, f64::INFINITY, 1e300] {
            let s = SolverSettings { heuristic_work_per_s: bad, ..Default::default() };
            assert!(s.validate().unwrap_err().to_string().contains("heuristic_work_per_s"), "{bad}");
        }
        assert!(SolverSettings { heuristic_work_per_s: 0.0, ..Default::default() }.validate().is_ok());
        let s: SolverSettings = serde_json::from_str(r#"{"time_limit_s": 5, "formulation": "paper"}"#).unwrap();
        assert_eq!(s.formulation, Formulation::Paper);
        assert!(serde_json::from_str::<SolverSettings>(r#"{"time_limit": 5}"#).is_err());
        let base = SolverSettings::default();
        let s = base.with_overrides(&["sec_rounds=5".into(), "formulation=bisection".into()]).unwrap();
        assert_eq!((s.sec_rounds, s.formulation), (5, Formulation::Bisection));
        let s = base.with_overrides(&["presolve_minmax=false".into(), "heuristic_time_limit_s=20".into()]).unwrap();
        assert_eq!((s.presolve_minmax, s.heuristic_time_limit_s), (Some(false), 20.0));
        let e = base.with_overrides(&["sec_round=5".into()]).unwrap_err().to_string();
        assert!(e.contains("sec_round"), "{e}");
        let e = base.with_overrides(&["threads=0".into()]).unwrap_err().to_string();
        assert!(e.contains("threads"), "{e}");
        assert!(base.with_overrides(&["threads".into()]).is_err());
    }

    #[test]
    fn minmax_presolve_is_off_unless_set() {
        let base = SolverSettings::default();
        assert!(base.presolve);
        assert!(!base.minmax_presolve());
        for (set, want) in [("presolve_minmax=true", true), ("presolve_minmax=false", false)] {
            assert_eq!(base.with_overrides(&[set.into()]).unwrap().minmax_presolve(), want, "{set}");
        }
    }
}
