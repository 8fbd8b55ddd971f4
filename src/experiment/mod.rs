//! Experiments: typed configs and the pipeline run.

pub mod check;
pub mod config;
pub mod report;
pub mod results;
pub mod run;

pub use config::{Config, Variant};
pub use results::Summary;
pub use run::run;
