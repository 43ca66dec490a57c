//! The estimator's runtime errors, apart from the configuration's ([`ConfigError`]): a
//! measurement its role's kind refused, a fixed factor refused, a smoother that refused an
//! insertion. At the command line they read as before, by the setting they come from.

use fg_core::registry::BuildError;
use fg_solvers::SolveError;

use crate::config::{field, plugin_error, ConfigError};

#[derive(Clone, Debug, thiserror::Error)]
pub enum EstimatorError {
    /// A measurement of a role (`front_end.uwb`, ...) that the role's kind refused.
    #[error("{}", ConfigError::from(self.clone()))]
    Measurement {
        role: &'static str,
        error: BuildError,
    },
    /// A factor of fixed kind (a prior, the association probe) refused, by its setting.
    #[error("{path}: {message}")]
    Fixed { path: &'static str, message: String },
    /// The smoother refused variables or factors.
    #[error("robot {robot}: the smoother refused an insertion: {error}")]
    Smoother {
        robot: usize,
        error: std::sync::Arc<SolveError>,
    },
}

impl From<EstimatorError> for ConfigError {
    fn from(e: EstimatorError) -> Self {
        match e {
            EstimatorError::Measurement { role, error } => {
                plugin_error(role, section(&error), error)
            }
            EstimatorError::Fixed { path, message } => field(path, message),
            e @ EstimatorError::Smoother { .. } => field("estimator", e.to_string()),
        }
    }
}

fn section(e: &BuildError) -> &'static str {
    match e {
        BuildError::Field { section, .. } => section,
        BuildError::Registry(_) => "measurement",
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_refused_measurement_reads_as_its_setting() {
        let e = |section, path: &str| EstimatorError::Measurement {
            role: "front_end.uwb",
            error: BuildError::Field {
                section,
                path: path.into(),
                message: "bad".into(),
            },
        };
        let text = e("measurement", "range").to_string();
        assert_eq!(text, "front_end.uwb.measurement.range: bad");
        assert_eq!(
            ConfigError::from(e("measurement", "range")).to_string(),
            text
        );
        assert_eq!(
            e("config", "noise").to_string(),
            "front_end.uwb.config.noise: bad"
        );
        assert_eq!(
            e("measurement", "").to_string(),
            "front_end.uwb.measurement: bad"
        );
    }
}
