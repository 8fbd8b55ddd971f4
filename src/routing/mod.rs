//! Multi-UAV routing (§2.3): instances, MILP formulations in HiGHS, heuristics and an independent
//! checker.

pub mod instance;

pub use instance::{DistanceMatrix, Fleet, Instance};
