//! The `source` section: the kind of source and every registered source's own section
//! (`source.simulation`, `source.mrclam`, or a section of a source from another crate), each
//! read, checked and documented by its source's type ([`crate::scenario::Source`]).

use std::collections::BTreeMap;
use std::path::Path;

use serde::{Deserialize, Serialize};

use super::{field, Config, ConfigError};
use crate::scenario::recording::SensorNoise;
use crate::scenario::{ConfiguredSource, SourcePlugin};

/// Where the measurements come from.
#[derive(Clone, Debug, PartialEq)]
pub struct SourceConfig {
    /// A registered source (`fgrcl plugins`): `simulation` (the paper's Section 3.1) or
    /// `mrclam` (the UTIAS dataset).
    pub kind: String,
    /// Each registered source's section by its name: the file's, or the source's defaults.
    pub sections: BTreeMap<String, toml::Value>,
}

impl Default for SourceConfig {
    fn default() -> Self {
        Self {
            kind: "simulation".into(),
            sections: SourcePlugin::all()
                .into_iter()
                .filter_map(|p| Some((p.name.to_string(), (p.build.default_section)().ok()?)))
                .collect(),
        }
    }
}

impl Serialize for SourceConfig {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        use serde::ser::SerializeMap;
        let mut m = s.serialize_map(Some(1 + self.sections.len()))?;
        m.serialize_entry("kind", &self.kind)?;
        for (name, section) in &self.sections {
            m.serialize_entry(name, section)?;
        }
        m.end()
    }
}

impl<'de> Deserialize<'de> for SourceConfig {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let mut sections = BTreeMap::<String, toml::Value>::deserialize(d)?;
        let mut c = SourceConfig::default();
        if let Some(kind) = sections.remove("kind") {
            c.kind = match kind {
                toml::Value::String(k) => k,
                other => {
                    return Err(serde::de::Error::custom(format!(
                        "kind: expected a source's name (a string), got {other}"
                    )))
                }
            };
        }
        c.sections.extend(sections);
        Ok(c)
    }
}

impl SourceConfig {
    /// Every section read as its source's type and written back (so that equal settings
    /// compare equal however the file spelt them); a section no source registered is an
    /// error.
    pub(crate) fn canonicalize(&mut self) -> Result<(), ConfigError> {
        for (name, section) in &mut self.sections {
            let p = SourcePlugin::find(name)
                .map_err(|e| field(format!("source.{name}"), e.to_string()))?;
            *section = (p.build.canonical)(section)
                .map_err(|e| ConfigError::from(e.under(&format!("source.{name}"))))?;
        }
        Ok(())
    }
}

/// Relative paths in the sources' path fields, made relative to `base` (the config file's
/// folder).
pub(super) fn resolve_paths(table: &mut toml::Table, base: &Path) {
    if base.as_os_str().is_empty() {
        return;
    }
    let Some(toml::Value::Table(source)) = table.get_mut("source") else {
        return;
    };
    for p in SourcePlugin::all() {
        let Some(toml::Value::Table(section)) = source.get_mut(p.name) else {
            continue;
        };
        for f in p.build.path_fields {
            if let Some(toml::Value::String(v)) = section.get_mut(*f) {
                if Path::new(v.as_str()).is_relative() {
                    *v = base.join(v.as_str()).display().to_string();
                }
            }
        }
    }
}

impl Config {
    /// The configured source, its section read and checked.
    pub fn source(&self) -> Result<Box<dyn ConfiguredSource>, ConfigError> {
        let kind = &self.source.kind;
        let p = SourcePlugin::find(kind).map_err(|e| field("source.kind", e.to_string()))?;
        let under = |e: fg_core::FieldError| ConfigError::from(e.under(&format!("source.{kind}")));
        let default;
        let section = match self.source.sections.get(kind) {
            Some(s) => s,
            None => {
                default = (p.build.default_section)().map_err(under)?;
                &default
            }
        };
        (p.build.read)(section).map_err(under)
    }

    /// Robots of the source (`usize::MAX` when its section does not read: a configuration
    /// that passed [`Config::validate`] always reads).
    pub fn robots(&self) -> usize {
        self.source().map_or(usize::MAX, |s| s.robots())
    }

    /// The seed a run varies: the simulation's, or the synthetic UWB's on a dataset (0 when
    /// the source's section does not read).
    pub fn seed(&self) -> u64 {
        self.source().map_or(0, |s| s.seed())
    }

    /// The configuration with another seed (unchanged when the source's section does not
    /// read).
    pub fn set_seed(&mut self, seed: u64) {
        if let Ok(s) = self.source() {
            let section = s.with_seed(seed);
            self.source
                .sections
                .insert(self.source.kind.clone(), section);
        }
    }

    /// The source's nominal sensor noise.
    pub fn nominal_noise(&self) -> Result<SensorNoise, ConfigError> {
        Ok(self.source()?.noise())
    }
}
