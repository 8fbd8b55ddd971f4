//! Experiments: typed configs and the pipeline run.

pub mod config;
pub mod plots;
pub mod results;
pub mod run;
pub mod tables;

pub use config::{Config, Variant};
pub use run::{Summary, run};
