//! Multi-UAV routing (§2.3): instances, MILP formulations in HiGHS, a construction + local-search
//! heuristic, lower bounds, fleet sizing and an independent checker.
//!
//! [`solve()`] is the one entry point: it runs the precheck, the heuristic (as a warm start or
//! alone), the chosen formulation in HiGHS, reads the routes back and always runs
//! [`checker::check`] on them.

pub mod bounds;
pub mod checker;
pub mod colgen;
pub mod edge_pricing;
pub mod fleet;
pub mod generate;
pub mod heuristic;
pub mod instance;
mod milp;
pub mod progress;
pub mod result;
pub mod scale_bound;
pub mod settings;
mod solve;
pub mod tol;

pub use bounds::{explain_infeasibility, explain_infeasibility_with};
pub use checker::CheckReport;
pub use fleet::{FleetAttempt, FleetSizing, fleet_size, fleet_size_with_hint};
pub use instance::{DistanceMatrix, Fleet, Instance};
pub use milp::{parse_log, parse_log_row};
pub use result::{BisectionProbe, LowerBounds, ModelSize, Route, SolveResult, SolveStatus, TrajectoryPoint};
pub use settings::{Formulation, Objective, ProbeModel, SolverSettings, WarmStart};
pub use solve::{PAPER_SETUP_NNZ_PER_S, solve};
