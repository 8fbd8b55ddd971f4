//! Experiments: typed configs, the pipeline run, saved results, tables, plots, reports, sweeps
//! and regression checks.

pub mod check;
pub mod config;
pub mod fit_example;
pub mod plots;
pub mod report;
pub mod results;
pub mod run;
pub mod sweep;
pub mod tables;

pub use config::{Config, Variant};
pub use results::Summary;
pub use run::run;
