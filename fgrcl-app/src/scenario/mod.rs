//! Sources of data for the estimator, registered as plugins (`fgrcl plugins`): the paper's
//! simulation and the MRCLAM dataset, each producing a [`recording::Recording`]. A source in
//! another crate registers a [`SourcePlugin`] and reads its settings from `source.settings`.

pub mod mrclam;
pub mod recording;
pub mod simulation;

use crate::config::{field, Config, ConfigError};

/// Builds the recording from the configuration (its `source` section).
pub type SourceBuildFn = fn(&Config) -> Result<recording::Recording, ConfigError>;

fg_core::plugin_category!(
    /// A registered data source.
    SourcePlugin,
    "source",
    SourceBuildFn
);

/// The recording of the configured source.
pub fn recording_of(c: &Config) -> Result<recording::Recording, ConfigError> {
    let p = SourcePlugin::find(&c.source.kind).map_err(|e| field("source.kind", e.to_string()))?;
    (p.build)(c)
}

fn build_simulation(c: &Config) -> Result<recording::Recording, ConfigError> {
    simulation::Simulation::generate(&c.source.simulation)
        .map(|s| s.recording())
        .map_err(|e| field(format!("source.simulation.{}", e.path), e.message))
}

fn build_mrclam(c: &Config) -> Result<recording::Recording, ConfigError> {
    mrclam::recording(&c.source.mrclam)
}

fn simulation_default() -> serde_json::Value {
    serde_json::to_value(simulation::SimulationConfig::default()).unwrap_or_default()
}

fn mrclam_default() -> serde_json::Value {
    serde_json::to_value(mrclam::MrclamConfig::default()).unwrap_or_default()
}

fg_core::inventory::submit! {
    SourcePlugin {
        name: "simulation",
        description: "The paper's Section 3.1 simulation: VO, UWB between every pair, anonymous bearings with clutter (settings in source.simulation)",
        config_fields: <fg_core::NoConfig as fg_core::Schema>::fields,
        default_config: simulation_default,
        build: build_simulation,
    }
}

fg_core::inventory::submit! {
    SourcePlugin {
        name: "mrclam",
        description: "UTIAS MRCLAM dataset: wheel odometry, camera range-bearing detections, Vicon truth, synthetic UWB (settings in source.mrclam)",
        config_fields: <fg_core::NoConfig as fg_core::Schema>::fields,
        default_config: mrclam_default,
        build: build_mrclam,
    }
}

/// All registered sources.
pub fn source_plugins() -> Vec<&'static SourcePlugin> {
    SourcePlugin::all()
}
