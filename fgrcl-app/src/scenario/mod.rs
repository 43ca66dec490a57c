//! Sources of data for the estimator: the paper's simulation and the MRCLAM dataset, each
//! producing a [`recording::Recording`].

pub mod mrclam;
pub mod recording;
pub mod simulation;

use crate::config::{field, Config, ConfigError};

/// The recording of the configured source.
pub fn recording_of(c: &Config) -> Result<recording::Recording, ConfigError> {
    match c.source.kind.as_str() {
        "mrclam" => mrclam::recording(&c.source.mrclam),
        _ => simulation::Simulation::generate(&c.source.simulation)
            .map(|s| s.recording())
            .map_err(|m| field("source.simulation", m)),
    }
}
