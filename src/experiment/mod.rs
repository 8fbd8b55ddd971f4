//! Experiment configs and runs.
