//! The estimator's runtime errors, apart from the configuration's ([`ConfigError`]): a
//! measurement its role's kind refused, a fixed factor refused, a smoother that refused an
//! insertion. At the command line they read as before, by the setting they come from.

use fg_core::registry::BuildError;
use fg_solvers::SolveError;

use crate::config::{field, plugin_error, ConfigError};

#[derive(Debug, thiserror::Error)]
pub enum EstimatorError {
    /// A measurement of a role (`front_end.uwb`, ...) that the role's kind refused.
    #[error("{role}.measurement: {error}")]
    Measurement {
        role: &'static str,
        error: BuildError,
    },
    /// A factor of fixed kind (a prior, the association probe) refused, by its setting.
    #[error("{path}: {message}")]
    Fixed { path: &'static str, message: String },
    /// The smoother refused variables or factors.
    #[error("robot {robot}: the smoother refused an insertion: {error}")]
    Smoother { robot: usize, error: SolveError },
}

impl From<EstimatorError> for ConfigError {
    fn from(e: EstimatorError) -> Self {
        match e {
            EstimatorError::Measurement { role, error } => plugin_error(role, "measurement", error),
            EstimatorError::Fixed { path, message } => field(path, message),
            e @ EstimatorError::Smoother { .. } => field("estimator", e.to_string()),
        }
    }
}
