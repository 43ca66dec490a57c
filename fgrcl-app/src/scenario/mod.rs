//! Sources of data for the estimator: the paper's simulation (more sources follow).

pub mod simulation;
