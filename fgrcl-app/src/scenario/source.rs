//! The source registry: a data source is a settings type that implements [`Source`] and is
//! registered with [`register_source!`](crate::register_source); its settings are the config
//! section `source.<name>`, read, checked and documented from the type, as the built-in
//! `simulation` and `mrclam` are.

use serde::de::DeserializeOwned;
use serde::Serialize;

use super::recording::{Recording, SensorNoise};
use crate::error::ConfigError;
use fg_core::FieldError;

/// A data source: its settings (the section `source.<NAME>`) and the recording they give.
pub trait Source:
    Serialize + DeserializeOwned + Default + Clone + fg_core::Schema + 'static
{
    const NAME: &'static str;
    const DESCRIPTION: &'static str;
    /// Fields holding a file or folder path: in a config file, relative to the file's folder.
    const PATH_FIELDS: &'static [&'static str] = &[];
    /// Checks the settings, naming the first bad field.
    fn check(&self) -> Result<(), FieldError>;
    /// Robots in the recording.
    fn robots(&self) -> usize;
    /// The seed a run varies (`fgrcl run --seeds`).
    fn seed(&self) -> u64;
    fn set_seed(&mut self, seed: u64);
    /// The sensors' nominal noise, the default of every factor kind's noise.
    fn noise(&self) -> SensorNoise;
    /// The field that makes the recording carry a known map, when it does (the map's
    /// landmark factor is planar: it needs `back_end.state = "pose2"`).
    fn known_map_field(&self) -> Option<&'static str> {
        None
    }
    /// The recording; errors name the config path (`source.<NAME>.…`) or the file and line.
    fn recording(&self) -> Result<Recording, ConfigError>;
}

/// A source's settings read from its section: what the app asks of the configured source.
pub trait ConfiguredSource {
    fn robots(&self) -> usize;
    fn seed(&self) -> u64;
    /// The section with another seed.
    fn with_seed(&self, seed: u64) -> toml::Value;
    fn noise(&self) -> SensorNoise;
    fn known_map_field(&self) -> Option<&'static str>;
    /// The recording, holding as many robots as [`ConfiguredSource::robots`] says.
    fn recording(&self) -> Result<Recording, ConfigError>;
}

impl<S: Source> ConfiguredSource for S {
    fn robots(&self) -> usize {
        Source::robots(self)
    }
    fn seed(&self) -> u64 {
        Source::seed(self)
    }
    fn with_seed(&self, seed: u64) -> toml::Value {
        let mut s = self.clone();
        s.set_seed(seed);
        section_of(&s).unwrap_or_else(|_| toml::Value::Table(Default::default()))
    }
    fn noise(&self) -> SensorNoise {
        Source::noise(self)
    }
    fn known_map_field(&self) -> Option<&'static str> {
        Source::known_map_field(self)
    }
    fn recording(&self) -> Result<Recording, ConfigError> {
        let r = Source::recording(self)?;
        let (said, got) = (Source::robots(self), r.truth.len());
        let wrong = if got != said {
            format!("the source says {said} robots but its recording holds {got}")
        } else if r.times.is_empty() {
            "the recording holds no keyframe".to_string()
        } else {
            return Ok(r);
        };
        Err(crate::error::field(format!("source.{}", S::NAME), wrong))
    }
}

/// A source's entry points, generic code instantiated for its settings type. Sections are TOML
/// values, as the file gives them (infinite and NaN numbers kept, no nulls).
pub struct SourceFns {
    /// The section in its canonical form (read as the type and written back), or the field
    /// that does not read, its path inside the section.
    pub canonical: fn(&toml::Value) -> Result<toml::Value, FieldError>,
    /// The section read and checked.
    pub read: fn(&toml::Value) -> Result<Box<dyn ConfiguredSource>, FieldError>,
    /// The default section.
    pub default_section: fn() -> Result<toml::Value, FieldError>,
    /// Top-level string fields holding a path (see [`Source::PATH_FIELDS`]).
    pub path_fields: &'static [&'static str],
}

fg_core::plugin_category!(
    /// A registered data source.
    SourcePlugin,
    "source",
    SourceFns
);

fn typed<S: Source>(v: &toml::Value) -> Result<S, FieldError> {
    serde_path_to_error::deserialize(v.clone()).map_err(|e| {
        let path = e.path().to_string();
        let path = if path == "." { String::new() } else { path };
        FieldError::new(path, e.into_inner().to_string())
    })
}

/// The settings as a TOML table (a `None` field left out).
fn section_of<S: Source>(s: &S) -> Result<toml::Value, FieldError> {
    toml::Value::try_from(s).map_err(|e| FieldError::new("", e.to_string()))
}

fn canonical<S: Source>(v: &toml::Value) -> Result<toml::Value, FieldError> {
    section_of(&typed::<S>(v)?)
}

fn read<S: Source>(v: &toml::Value) -> Result<Box<dyn ConfiguredSource>, FieldError> {
    let s: S = typed(v)?;
    s.check()?;
    Ok(Box::new(s))
}

fn default_json<S: Source>() -> serde_json::Value {
    serde_json::to_value(S::default()).unwrap_or_default()
}

impl SourcePlugin {
    /// The registry entry of a [`Source`].
    pub const fn of<S: Source>() -> Self {
        Self {
            name: S::NAME,
            description: S::DESCRIPTION,
            config_fields: <S as fg_core::Schema>::fields,
            default_config: default_json::<S>,
            build: SourceFns {
                canonical: canonical::<S>,
                read: read::<S>,
                default_section: || section_of(&S::default()),
                path_fields: S::PATH_FIELDS,
            },
        }
    }
}

/// Registers a [`Source`]: `fgrcl_app::register_source!(MySettings);`.
#[macro_export]
macro_rules! register_source {
    ($ty:ty) => {
        $crate::scenario::__inventory::submit! {
            $crate::scenario::SourcePlugin::of::<$ty>()
        }
    };
}
