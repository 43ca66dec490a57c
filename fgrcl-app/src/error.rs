//! The error of bad input: a config path, a file and line, or a message, with what was
//! expected. Every module that reads input reports it as a [`ConfigError`].

use fg_core::text::clip_words;
use fg_core::FieldError;

/// A bad configuration: the path of the offending field and what was expected.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ConfigError {
    #[error("{file}: {message}")]
    Syntax { file: String, message: String },
    #[error("{path}: {message}")]
    Field { path: String, message: String },
    #[error("{file}: {message}")]
    Io { file: String, message: String },
}

/// The largest standard deviation a sensor may be given (m or rad): beyond it the sensor
/// carries no information and its simulated or scaled values overflow.
pub const MAX_SIGMA: f64 = 1e3;

/// A standard deviation: finite, positive and at most [`MAX_SIGMA`].
pub(crate) fn check_sigma(name: &str, v: f64) -> Result<(), FieldError> {
    match v.is_finite() && v > 0.0 && v <= MAX_SIGMA {
        true => Ok(()),
        false => Err(FieldError::new(
            name,
            format!("must be positive and at most {MAX_SIGMA:e} (a standard deviation), got {v}"),
        )),
    }
}

/// A field error; long values in the path or message are cut.
pub(crate) fn field(path: impl Into<String>, message: impl Into<String>) -> ConfigError {
    ConfigError::Field {
        path: clip_words(&path.into()),
        message: clip_words(&message.into()),
    }
}

/// A field error at its full config path (see [`FieldError::under`]).
impl From<FieldError> for ConfigError {
    fn from(e: FieldError) -> Self {
        field(e.path, e.message)
    }
}

/// A plugin build error under the config section that named it.
pub(crate) fn plugin_error(
    section: &str,
    settings: &str,
    e: fg_core::registry::BuildError,
) -> ConfigError {
    use fg_core::registry::BuildError;
    match e {
        BuildError::Field { path, message, .. } if path.is_empty() => {
            field(format!("{section}.{settings}"), message)
        }
        BuildError::Field { path, message, .. } => {
            field(format!("{section}.{settings}.{path}"), message)
        }
        BuildError::Registry(r) => {
            let name = match section {
                "association" => "association.method",
                "back_end" => "back_end.solver",
                s => return field(format!("{s}.kind"), r.to_string()),
            };
            field(name, r.to_string())
        }
    }
}
