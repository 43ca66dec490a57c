//! Plugin registries on `inventory`.
//!
//! A plugin category (factors here; associators and solvers in their crates) is a struct that
//! implements [`Plugin`] and is collected with `inventory::collect!`. Each plugin registers a
//! name, a one-line description, its documented configuration fields with defaults, and a
//! constructor from a configuration value. [`plugins`] lists a category sorted by name;
//! [`find_plugin`] looks one up, and an unknown name is an error listing the known ones.

use std::borrow::Cow;

use rand::RngCore;
use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};

use crate::builder::{DocumentBuilder, FactorBuilder};
use crate::factor::{validate_factor, Factor, FactorError};
use crate::values::Values;

mod linked;
pub use linked::{check_linked, field_problems, same_name, KindName, PluginCrate};

/// One documented field of a configuration or measurement.
#[derive(Clone, Debug, Serialize)]
pub struct FieldDoc {
    pub name: &'static str,
    #[serde(rename = "type")]
    pub ty: &'static str,
    /// The default, as it would be written in JSON; `"required"` when there is none.
    pub default: Cow<'static, str>,
    pub doc: &'static str,
}

/// A type whose fields are documented: a configuration or a measurement. Derive it with
/// `#[derive(fg_core::Schema)]` (see `fg-derive`): names, types, doc comments and defaults
/// come from the type, so the documented default is the actual one.
pub trait Schema {
    fn fields() -> Vec<FieldDoc>;
}

/// `v` as JSON text, for documented defaults.
pub fn json_text<T: Serialize>(v: &T) -> String {
    serde_json::to_string(v).unwrap_or_else(|e| format!("\"{e}\""))
}

/// The common face of every registered plugin.
pub trait Plugin: Sync + 'static {
    /// The category, for messages: `"factor"`, `"associator"`, `"solver"`.
    const CATEGORY: &'static str;
    fn name(&self) -> &'static str;
    fn description(&self) -> &'static str;
    fn config_fields(&self) -> Vec<FieldDoc>;
    /// The default configuration as JSON.
    fn default_config(&self) -> serde_json::Value;
}

/// Registry lookups that failed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RegistryError {
    #[error("unknown {category} `{name}`; registered: {}", known.join(", "))]
    Unknown {
        category: &'static str,
        name: String,
        known: Vec<&'static str>,
    },
    #[error("{category} `{name}` is registered more than once")]
    Duplicate {
        category: &'static str,
        name: &'static str,
    },
    #[error(
        "plugin crate {krate} declares {category} `{kind}`, but it is not registered: the \
         linker dropped its registration (reference the crate's declaration from the binary)"
    )]
    Missing {
        krate: &'static str,
        category: &'static str,
        kind: &'static str,
    },
    #[error("`{kind}` has a {section} field `{field}` that the container reads itself")]
    Reserved {
        kind: &'static str,
        section: &'static str,
        field: &'static str,
    },
    #[error("variable type `{name}` takes the name of a built-in type")]
    BuiltInName { name: &'static str },
}

/// All registered plugins of a category, sorted by name.
pub fn plugins<P: Plugin + inventory::Collect>() -> Vec<&'static P> {
    let mut v: Vec<&'static P> = inventory::iter::<P>.into_iter().collect();
    v.sort_by_key(|p| p.name());
    v
}

/// The plugin registered under `name`.
pub fn find_plugin<P: Plugin + inventory::Collect>(
    name: &str,
) -> Result<&'static P, RegistryError> {
    if let Some(p) = inventory::iter::<P>.into_iter().find(|p| p.name() == name) {
        return Ok(p);
    }
    Err(RegistryError::Unknown {
        category: P::CATEGORY,
        name: name.to_string(),
        known: plugins::<P>().iter().map(|p| p.name()).collect(),
    })
}

/// Fails when two plugins of a category share a name.
pub fn check_unique<P: Plugin + inventory::Collect>() -> Result<(), RegistryError> {
    let all = plugins::<P>();
    for w in all.windows(2) {
        if w[0].name() == w[1].name() {
            return Err(RegistryError::Duplicate {
                category: P::CATEGORY,
                name: w[0].name(),
            });
        }
    }
    Ok(())
}

/// A bad value at a field path inside one section (`max_iterations`, `inner.mu_step`);
/// printed `path: message`.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{}", if path.is_empty() { message.clone() } else { format!("{path}: {message}") })]
pub struct FieldError {
    pub path: String,
    pub message: String,
}

impl FieldError {
    pub fn new(path: impl Into<String>, message: impl Into<String>) -> Self {
        Self {
            path: path.into(),
            message: message.into(),
        }
    }

    /// `v` finite and positive, or the error naming `path`.
    pub fn positive(path: &str, v: f64) -> Result<(), FieldError> {
        match v.is_finite() && v > 0.0 {
            true => Ok(()),
            false => Err(Self::new(
                path,
                format!("must be finite and positive, got {v}"),
            )),
        }
    }

    /// `v` finite and `≥ 0`, or the error naming `path`.
    pub fn non_negative(path: &str, v: f64) -> Result<(), FieldError> {
        match v.is_finite() && v >= 0.0 {
            true => Ok(()),
            false => Err(Self::new(
                path,
                format!("must be finite and non-negative, got {v}"),
            )),
        }
    }

    /// `v` in `[0, 1)` (a fraction), or the error naming `path`.
    pub fn fraction(path: &str, v: f64) -> Result<(), FieldError> {
        if (0.0..1.0).contains(&v) {
            Ok(())
        } else {
            Err(Self::new(path, format!("must be in [0, 1), got {v}")))
        }
    }

    /// The same error one level down: `inner` + `mu_step` is `inner.mu_step`.
    pub fn under(self, parent: &str) -> Self {
        let path = match self.path.is_empty() {
            true => parent.to_string(),
            false => format!("{parent}.{}", self.path),
        };
        Self { path, ..self }
    }

    /// The error as a plugin's build error in `section`.
    pub fn in_section(self, section: &'static str) -> BuildError {
        BuildError::Field {
            section,
            path: self.path,
            message: self.message,
        }
    }
}

/// One check on each named field of a settings value, the first failure returned naming its
/// field: `check_fields!(self, FieldError::positive: a, b)` is
/// `FieldError::positive("a", self.a)?; FieldError::positive("b", self.b)?;`.
#[macro_export]
macro_rules! check_fields {
    ($s:expr, $check:path: $($field:ident),+ $(,)?) => {
        $($check(stringify!($field), $s.$field)?;)+
    };
}

/// Why a plugin could not be built from its configuration.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum BuildError {
    #[error("{}: {message}", if path.is_empty() { section.to_string() } else { format!("{section}.{path}") })]
    Field {
        section: &'static str,
        path: String,
        message: String,
    },
    #[error(transparent)]
    Registry(#[from] RegistryError),
}

impl BuildError {
    pub(crate) fn from_factor(e: FactorError) -> Self {
        match e {
            FactorError::Invalid { field, reason } => {
                let (section, path) = match field.split_once('.') {
                    Some(("config", p)) => ("config", p.to_string()),
                    Some(("measurement", p)) => ("measurement", p.to_string()),
                    _ => ("measurement", field),
                };
                BuildError::Field {
                    section,
                    path,
                    message: reason,
                }
            }
            FactorError::Noise(n) => BuildError::Field {
                section: "config",
                path: "noise".into(),
                message: n.to_string(),
            },
            other => BuildError::Field {
                section: "measurement",
                path: String::new(),
                message: other.to_string(),
            },
        }
    }
}

/// Deserialises one section of a plugin's input, naming the offending path.
pub fn deserialize_section<T: DeserializeOwned>(
    section: &'static str,
    v: &serde_json::Value,
) -> Result<T, BuildError> {
    serde_path_to_error::deserialize(v).map_err(|e| {
        let path = e.path().to_string();
        BuildError::Field {
            section,
            path: if path == "." { String::new() } else { path },
            message: e.into_inner().to_string(),
        }
    })
}

/// What an application may do with a factor kind beyond its measurement schema; a kind
/// declares them, so that no application needs a list of kind names.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize)]
pub struct Capabilities {
    /// A bearing kind whose bearing is in the world frame (the caller adds the observer's
    /// heading estimate to the measured bearing).
    pub world_frame_bearing: bool,
    /// A detection kind that takes the camera's range with the bearing (`range`).
    pub takes_range: bool,
    /// An odometry kind with the robot's scale variable as a third key.
    pub scale_key: bool,
    /// The kind that takes this planar kind's place in a Pose3 state.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub pose3_counterpart: Option<&'static str>,
}

impl Capabilities {
    /// Nothing beyond the schema.
    pub const NONE: Self = Self {
        world_frame_bearing: false,
        takes_range: false,
        scale_key: false,
        pose3_counterpart: None,
    };

    /// A planar kind with a 3-D counterpart.
    pub const fn pose3(counterpart: &'static str) -> Self {
        Self {
            pose3_counterpart: Some(counterpart),
            ..Self::NONE
        }
    }
}

/// Random variables and a measurement on them, for the Jacobian sweep.
pub struct FactorSample {
    /// The measurement in the plugin's measurement schema (including its keys).
    pub measurement: serde_json::Value,
    pub values: Values,
}

/// Builds a factor from a configuration and a measurement.
pub type BuildFn =
    fn(&serde_json::Value, &serde_json::Value) -> Result<Box<dyn Factor>, BuildError>;

/// Reads a configuration once into a builder of factors.
pub type ConfigureFn = fn(&serde_json::Value) -> Result<Box<dyn FactorBuilder>, BuildError>;

/// Loads a saved factor (its fields, without `kind`).
pub type LoadFn = fn(serde_json::Value) -> Result<Box<dyn Factor>, String>;

/// A registered factor kind.
pub struct FactorPlugin {
    pub name: &'static str,
    pub description: &'static str,
    pub config_fields: fn() -> Vec<FieldDoc>,
    pub measurement_fields: fn() -> Vec<FieldDoc>,
    pub capabilities: Capabilities,
    pub default_config: fn() -> serde_json::Value,
    /// Builds a validated factor from a (possibly partial) configuration and a measurement.
    pub build: BuildFn,
    /// Reads a configuration once; the builder makes a factor per [`crate::Reading`].
    pub configure: ConfigureFn,
    /// Loads what the factor's `Serialize` wrote, validated.
    pub load: LoadFn,
    /// A random measurement and random values for its keys.
    pub sample: fn(&mut dyn RngCore) -> FactorSample,
}

inventory::collect!(FactorPlugin);

crate::registry_entry!(
    FactorPlugin,
    "factor",
    |self| (self.config_fields)(),
    (self.default_config)()
);

/// A factor type that registers itself: implement this and call [`crate::register_factor!`].
pub trait FactorKind: Factor + Clone + DeserializeOwned + Sized + 'static {
    const NAME: &'static str;
    const DESCRIPTION: &'static str;
    /// What an application may do with the kind beyond its schema.
    const CAPABILITIES: Capabilities = Capabilities::NONE;
    /// Settings shared by many measurements (noise, chart, kernel), with documented defaults.
    type Config: Serialize + DeserializeOwned + Default + Schema;
    /// One measurement: its keys and measured value.
    type Measurement: Serialize + DeserializeOwned + Schema;
    fn from_parts(
        config: Self::Config,
        measurement: Self::Measurement,
    ) -> Result<Self, FactorError>;
    fn sample(rng: &mut dyn RngCore) -> (Self::Measurement, Values);
}

fn build_kind<K: FactorKind>(
    config: &serde_json::Value,
    measurement: &serde_json::Value,
) -> Result<Box<dyn Factor>, BuildError> {
    let c: K::Config = deserialize_section("config", config)?;
    let m: K::Measurement = deserialize_section("measurement", measurement)?;
    let f = K::from_parts(c, m).map_err(BuildError::from_factor)?;
    validate_factor(&f).map_err(BuildError::from_factor)?;
    Ok(Box::new(f))
}

fn configure_kind<K: FactorKind>(
    config: &serde_json::Value,
) -> Result<Box<dyn FactorBuilder>, BuildError> {
    deserialize_section::<K::Config>("config", config)?;
    Ok(Box::new(DocumentBuilder {
        kind: K::NAME,
        config: config.clone(),
        build: build_kind::<K>,
    }))
}

fn load_kind<K: FactorKind>(v: serde_json::Value) -> Result<Box<dyn Factor>, String> {
    let f: K = serde_path_to_error::deserialize(v).map_err(|e| path_message(&e))?;
    validate_factor(&f).map_err(|e| e.to_string())?;
    Ok(Box::new(f))
}

/// `path: message` of a deserialisation error (just the message at the top level).
pub(crate) fn path_message(e: &serde_path_to_error::Error<serde_json::Error>) -> String {
    match e.path().to_string().as_str() {
        "." => e.inner().to_string(),
        p => format!("{p}: {}", e.inner()),
    }
}

fn default_config_kind<K: FactorKind>() -> serde_json::Value {
    serde_json::to_value(K::Config::default()).unwrap_or(serde_json::Value::Null)
}

fn sample_kind<K: FactorKind>(rng: &mut dyn RngCore) -> FactorSample {
    let (m, values) = K::sample(rng);
    FactorSample {
        measurement: serde_json::to_value(m).unwrap_or(serde_json::Value::Null),
        values,
    }
}

impl FactorPlugin {
    /// The registry entry of a [`FactorKind`].
    pub const fn of<K: FactorKind>() -> Self {
        Self {
            name: K::NAME,
            description: K::DESCRIPTION,
            config_fields: K::Config::fields,
            measurement_fields: K::Measurement::fields,
            capabilities: K::CAPABILITIES,
            default_config: default_config_kind::<K>,
            build: build_kind::<K>,
            configure: configure_kind::<K>,
            load: load_kind::<K>,
            sample: sample_kind::<K>,
        }
    }

    /// Builds from this kind's default configuration.
    pub fn build_default(
        &self,
        measurement: &serde_json::Value,
    ) -> Result<Box<dyn Factor>, BuildError> {
        (self.build)(&serde_json::json!({}), measurement)
    }
}

/// All registered factor kinds.
pub fn factor_plugins() -> Vec<&'static FactorPlugin> {
    plugins::<FactorPlugin>()
}

/// The factor kind registered under `name`.
pub fn factor_plugin(name: &str) -> Result<&'static FactorPlugin, RegistryError> {
    find_plugin::<FactorPlugin>(name)
}

/// A builder of factors of a registered kind, its configuration read once.
pub fn configure_factor(
    kind: &str,
    config: &serde_json::Value,
) -> Result<Box<dyn FactorBuilder>, BuildError> {
    (factor_plugin(kind)?.configure)(config)
}

/// Builds a factor of a registered kind.
pub fn build_factor(
    kind: &str,
    config: &serde_json::Value,
    measurement: &serde_json::Value,
) -> Result<Box<dyn Factor>, BuildError> {
    (factor_plugin(kind)?.build)(config, measurement)
}

/// A factor saved as its own fields plus `"kind"`.
impl Serialize for dyn Factor + '_ {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        use serde::ser::Error;
        let fields = serde_json::to_value(Erased(self)).map_err(S::Error::custom)?;
        let serde_json::Value::Object(mut map) = fields else {
            return Err(S::Error::custom(format!(
                "factor {} is not saved as an object of fields",
                self.kind()
            )));
        };
        map.insert("kind".into(), self.kind().into());
        map.serialize(s)
    }
}

struct Erased<'a>(&'a (dyn Factor + 'a));

impl Serialize for Erased<'_> {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        erased_serde::serialize(self.0, s)
    }
}

/// A factor loaded by the registry entry its `"kind"` names.
impl<'de> Deserialize<'de> for Box<dyn Factor> {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        use serde::de::Error;
        let mut map = serde_json::Map::<String, serde_json::Value>::deserialize(d)?;
        let kind = match map.remove("kind") {
            Some(serde_json::Value::String(k)) => k,
            Some(other) => return Err(D::Error::custom(format!("kind: {other} is not a string"))),
            None => return Err(D::Error::missing_field("kind")),
        };
        let plugin = factor_plugin(&kind).map_err(D::Error::custom)?;
        (plugin.load)(serde_json::Value::Object(map))
            .map_err(|e| D::Error::custom(format!("{kind}: {e}")))
    }
}

/// Registers a [`FactorKind`]: `fg_core::register_factor!(MyFactor);`.
#[macro_export]
macro_rules! register_factor {
    ($ty:ty) => {
        impl $crate::registry::KindName for $ty {
            const KIND: &'static str = <$ty as $crate::FactorKind>::NAME;
        }
        $crate::inventory::submit! { $crate::registry::FactorPlugin::of::<$ty>() }
    };
}

/// `Debug` (the type and the entry's name) and [`Plugin`] for a registry entry type `$ty` with
/// `name` and `description` fields: `$fields` and `$default` give its configuration's
/// documented fields and default, read from the entry `$s` (`self`).
#[doc(hidden)]
#[macro_export]
macro_rules! registry_entry {
    ($ty:ident, $category:literal, |$s:ident| $fields:expr, $default:expr) => {
        impl ::std::fmt::Debug for $ty {
            fn fmt(&self, f: &mut ::std::fmt::Formatter<'_>) -> ::std::fmt::Result {
                f.debug_struct(stringify!($ty))
                    .field("name", &self.name)
                    .finish_non_exhaustive()
            }
        }

        impl $crate::Plugin for $ty {
            const CATEGORY: &'static str = $category;
            fn name(&self) -> &'static str {
                self.name
            }
            fn description(&self) -> &'static str {
                self.description
            }
            fn config_fields(&$s) -> Vec<$crate::FieldDoc> {
                $fields
            }
            fn default_config(&$s) -> $crate::serde_json::Value {
                $default
            }
        }
    };
}

/// Declares a plugin category: a registry entry struct `$name` (`name`, `description`,
/// `config_fields`, `default_config`, and `build` of type `$build`), collected by `inventory`,
/// implementing `Debug` and [`Plugin`], with `$name::all()` listing the registered entries by name and
/// `$name::find(name)` looking one up (an unknown name lists the known ones).
///
/// `fg_core::plugin_category!(/// doc
///     SolverPlugin, "solver", fn(&serde_json::Value) -> Result<Box<dyn Optimizer>, BuildError>);`
#[macro_export]
macro_rules! plugin_category {
    ($(#[$m:meta])* $name:ident, $category:literal, $build:ty) => {
        $(#[$m])*
        pub struct $name {
            pub name: &'static str,
            pub description: &'static str,
            /// The documented configuration fields (`<Settings as Schema>::fields`).
            pub config_fields: fn() -> Vec<$crate::FieldDoc>,
            /// The default configuration as JSON.
            pub default_config: fn() -> $crate::serde_json::Value,
            pub build: $build,
        }

        $crate::inventory::collect!($name);

        $crate::registry_entry!(
            $name,
            $category,
            |self| (self.config_fields)(),
            (self.default_config)()
        );

        impl $name {
            /// Every registered entry of this category, sorted by name.
            pub fn all() -> Vec<&'static $name> {
                $crate::registry::plugins::<$name>()
            }

            /// The entry registered under `name`.
            pub fn find(name: &str) -> Result<&'static $name, $crate::RegistryError> {
                $crate::registry::find_plugin::<$name>(name)
            }
        }
    };
}
