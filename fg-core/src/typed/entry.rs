//! The registry entry of a named model: build from a configuration and a measurement, load a
//! saved factor, schema, sample, and [`crate::register_model!`].

use std::borrow::Cow;

use rand::RngCore;
use serde::de::DeserializeOwned;
use serde_json::{Map, Value as Json};

use super::{default_noise, keys_field, Model, Named, Residual, Typed, Vars};
use crate::builder::{deserialize_fields, FactorBuilder, Reading};
use crate::factor::{validate_factor, Factor};
use crate::key::Key;
use crate::manifold::VariableKind;
use crate::noise::NoiseModel;
use crate::registry::{
    deserialize_section, path_message, BuildError, FactorPlugin, FactorSample, FieldDoc,
    FieldError, Schema,
};
use crate::robust::RobustKernel;
use crate::values::Values;

/// Removes `field` from `map` and reads it, naming the field (and the path inside it) on
/// failure.
fn take<T: DeserializeOwned>(
    map: &mut Map<String, Json>,
    field: &str,
) -> Result<Option<T>, FieldError> {
    let Some(v) = map.remove(field) else {
        return Ok(None);
    };
    serde_path_to_error::deserialize(v).map(Some).map_err(|e| {
        let inner = e.path().to_string();
        let path = match inner.as_str() {
            "." => field.to_string(),
            p if p.starts_with('[') => format!("{field}{p}"),
            p => format!("{field}.{p}"),
        };
        FieldError::new(path, e.into_inner().to_string())
    })
}

fn take_keys<M: Model>(map: &mut Map<String, Json>) -> Result<<M::Vars as Vars>::Keys, FieldError> {
    let field = keys_field::<M>();
    let keys: Vec<Key> = match take::<Key>(map, "key")? {
        // One variable: `key`, or a one-key `keys` list (as graphs before format 1.1 saved it).
        Some(k) if M::Vars::N == 1 => vec![k],
        Some(_) => {
            let m = format!("this kind takes {} keys, as `keys`", M::Vars::N);
            return Err(FieldError::new("key", m));
        }
        None => take::<Vec<Key>>(map, "keys")?.unwrap_or_default(),
    };
    M::Vars::keys_from(&keys).ok_or_else(|| match keys.len() {
        0 => FieldError::new("", format!("missing field `{field}`")),
        n => FieldError::new(
            "keys",
            format!("{n} keys, this kind takes {} (`{field}`)", M::Vars::N),
        ),
    })
}

fn object(section: &'static str, v: &Json) -> Result<Map<String, Json>, BuildError> {
    match v {
        Json::Object(m) => Ok(m.clone()),
        Json::Null => Ok(Map::new()),
        other => Err(BuildError::Field {
            section,
            path: String::new(),
            message: format!("expected an object, got {other}"),
        }),
    }
}

fn field_error(section: &'static str) -> impl Fn(FieldError) -> BuildError {
    move |e| e.in_section(section)
}

/// A typed kind with its configuration read.
pub(crate) struct TypedBuilder<M: Model> {
    settings: M::Config,
    noise: NoiseModel,
    robust: Option<RobustKernel>,
    /// The model's documented measurement fields, read once (not per measurement).
    fields: Vec<&'static str>,
}

impl<M: Model> std::fmt::Debug for TypedBuilder<M> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("TypedBuilder")
            .field("noise", &self.noise)
            .field("robust", &self.robust)
            .finish_non_exhaustive()
    }
}

fn configure<M: Named>(config: &Json) -> Result<TypedBuilder<M>, BuildError> {
    let mut c = object("config", config)?;
    let noise = take::<Option<NoiseModel>>(&mut c, "noise")
        .map_err(field_error("config"))?
        .flatten();
    let robust = take::<Option<RobustKernel>>(&mut c, "robust").map_err(field_error("config"))?;
    // A partial configuration is read over the default (whether or not the type says
    // `#[serde(default)]`).
    let mut full = match serde_json::to_value(M::Config::default()) {
        Ok(Json::Object(d)) => d,
        _ => Map::new(),
    };
    full.extend(c);
    let settings: M::Config = deserialize_section("config", &Json::Object(full))?;
    let noise = match noise {
        Some(n) => n,
        None => default_noise::<M>().map_err(|e| BuildError::Field {
            section: "config",
            path: "noise".into(),
            message: format!("the kind's default: {e}"),
        })?,
    };
    let bad = |path: &str, message: String| BuildError::Field {
        section: "config",
        path: path.into(),
        message,
    };
    noise
        .check_dim(M::Residual::DIM)
        .map_err(|e| bad("noise", e.to_string()))?;
    let robust = robust.flatten();
    if let Some(k) = &robust {
        k.validate().map_err(|m| bad("robust", m))?;
    }
    Ok(TypedBuilder {
        settings,
        noise,
        robust,
        fields: M::fields().iter().map(|f| f.name).collect(),
    })
}

/// Only the documented fields: a model field the configuration sets (as a chart) is not the
/// measurement's to give.
fn check_fields<'a, M: Model>(
    known: &[&'static str],
    mut names: impl Iterator<Item = &'a str>,
) -> Result<(), BuildError> {
    let Some(k) = names.find(|k| !known.contains(k)) else {
        return Ok(());
    };
    Err(BuildError::Field {
        section: "measurement",
        path: crate::text::clip(k).into(),
        message: format!(
            "unknown field, expected {}",
            [keys_field::<M>()]
                .into_iter()
                .chain(known.iter().copied())
                .chain(["noise", "weight"])
                .collect::<Vec<_>>()
                .join(", ")
        ),
    })
}

impl<M: Named> TypedBuilder<M> {
    fn finish(
        &self,
        keys: <M::Vars as Vars>::Keys,
        mut model: M,
        noise: Option<NoiseModel>,
        weight: f64,
    ) -> Result<Box<dyn Factor>, BuildError> {
        if let Some(n) = &noise {
            n.check_dim(M::Residual::DIM)
                .map_err(|e| BuildError::Field {
                    section: "measurement",
                    path: "noise".into(),
                    message: e.to_string(),
                })?;
        }
        model
            .configure(&self.settings)
            .map_err(BuildError::from_factor)?;
        let f = Typed::<M> {
            keys,
            model,
            noise: noise.unwrap_or_else(|| self.noise.clone()),
            robust: self.robust,
            weight,
        };
        validate_factor(&f).map_err(BuildError::from_factor)?;
        Ok(Box::new(f))
    }

    fn build_document(&self, measurement: &Json) -> Result<Box<dyn Factor>, BuildError> {
        let mut m = object("measurement", measurement)?;
        let keys = take_keys::<M>(&mut m).map_err(field_error("measurement"))?;
        let noise = take::<Option<NoiseModel>>(&mut m, "noise")
            .map_err(field_error("measurement"))?
            .flatten();
        let weight = take::<f64>(&mut m, "weight").map_err(field_error("measurement"))?;
        check_fields::<M>(&self.fields, m.keys().map(String::as_str))?;
        let model: M = deserialize_section("measurement", &Json::Object(m))?;
        self.finish(keys, model, noise, weight.unwrap_or(1.0))
    }
}

impl<M: Named> FactorBuilder for TypedBuilder<M> {
    fn kind(&self) -> &'static str {
        M::NAME
    }
    fn build(&self, r: &Reading<'_>) -> Result<Box<dyn Factor>, BuildError> {
        let keys = M::Vars::keys_from(r.keys).ok_or_else(|| BuildError::Field {
            section: "measurement",
            path: keys_field::<M>().into(),
            message: format!("{} keys, this kind takes {}", r.keys.len(), M::Vars::N),
        })?;
        check_fields::<M>(&self.fields, r.fields.iter().map(|(k, _)| *k))?;
        let model: M = deserialize_fields(r.fields)?;
        self.finish(keys, model, r.noise.clone(), r.weight)
    }
}

fn build<M: Named>(config: &Json, measurement: &Json) -> Result<Box<dyn Factor>, BuildError> {
    configure::<M>(config)?.build_document(measurement)
}

fn configure_boxed<M: Named>(config: &Json) -> Result<Box<dyn FactorBuilder>, BuildError> {
    Ok(Box::new(configure::<M>(config)?))
}

fn load<M: Named>(v: Json) -> Result<Box<dyn Factor>, String> {
    let Json::Object(mut map) = v else {
        return Err("expected an object of fields".into());
    };
    let text = |e: FieldError| e.to_string();
    let keys = take_keys::<M>(&mut map).map_err(text)?;
    let noise = take::<Option<NoiseModel>>(&mut map, "noise")
        .map_err(text)?
        .flatten();
    let robust = take::<Option<RobustKernel>>(&mut map, "robust").map_err(text)?;
    let weight = take::<f64>(&mut map, "weight").map_err(text)?;
    let model: M =
        serde_path_to_error::deserialize(Json::Object(map)).map_err(|e| path_message(&e))?;
    let noise = match noise {
        Some(n) => n,
        None => default_noise::<M>().map_err(|e| format!("noise: the kind's default: {e}"))?,
    };
    let f = Typed::<M> {
        keys,
        model,
        noise,
        robust: robust.flatten(),
        weight: weight.unwrap_or(1.0),
    };
    validate_factor(&f).map_err(|e| e.to_string())?;
    Ok(Box::new(f))
}

fn default_config<M: Model>() -> Json {
    let mut map = match serde_json::to_value(M::Config::default()) {
        Ok(Json::Object(m)) => m,
        _ => Map::new(),
    };
    map.insert(
        "noise".into(),
        default_noise::<M>()
            .ok()
            .and_then(|n| serde_json::to_value(n).ok())
            .unwrap_or(Json::Null),
    );
    map.insert("robust".into(), Json::Null);
    Json::Object(map)
}

fn config_fields<M: Model>() -> Vec<FieldDoc> {
    let noise = match default_noise::<M>() {
        Ok(n) => serde_json::to_string(&n).unwrap_or_default(),
        Err(e) => format!("\"invalid: {e}\""),
    };
    let mut v = vec![
        FieldDoc {
            name: "noise",
            ty: "noise model",
            default: Cow::Owned(noise),
            doc: "noise of the residual",
        },
        FieldDoc {
            name: "robust",
            ty: "null | {type: huber|cauchy|tukey|geman_mcclure|dcs, k|c|phi}",
            default: Cow::Borrowed("null"),
            doc: "robust kernel on the whitened residual norm",
        },
    ];
    // A field the type leaves required is read over the default (see `configure`): document
    // that default.
    let defaults = serde_json::to_value(M::Config::default()).unwrap_or(Json::Null);
    v.extend(M::Config::fields().into_iter().map(|mut f| {
        if let (true, Some(d)) = (f.default == "required", defaults.get(f.name)) {
            f.default = Cow::Owned(d.to_string());
        }
        f
    }));
    v
}

/// Text put together at compile time, for the `&'static str` of a registry entry.
struct Text {
    bytes: [u8; 256],
    len: usize,
}

impl Text {
    const fn new() -> Self {
        Self {
            bytes: [0; 256],
            len: 0,
        }
    }

    const fn push(mut self, s: &str) -> Self {
        let s = s.as_bytes();
        assert!(
            self.len + s.len() <= self.bytes.len(),
            "a registry text of over 256 bytes"
        );
        let mut i = 0;
        while i < s.len() {
            self.bytes[self.len + i] = s[i];
            i += 1;
        }
        self.len += s.len();
        self
    }

    /// Each kind's name followed by `suffix`, joined by `", "`.
    const fn kinds(mut self, kinds: &[VariableKind], suffix: &str) -> Self {
        let mut i = 0;
        while i < kinds.len() {
            if i > 0 {
                self = self.push(", ");
            }
            self = self.push(kinds[i].name()).push(suffix);
            i += 1;
        }
        self
    }

    const fn as_str(&'static self) -> &'static str {
        match std::str::from_utf8(self.bytes.split_at(self.len).0) {
            Ok(s) => s,
            Err(_) => panic!("registry text is not UTF-8"),
        }
    }
}

/// The texts of a model's entry that name its variables' kinds: one generic model registers
/// several kinds (`prior_pose2`, `prior_pose3`), and each kind's texts tell which it is.
struct KindTexts<M>(std::marker::PhantomData<M>);

impl<M: Model> KindTexts<M> {
    /// `DESCRIPTION [pose2, point2]`.
    const DESCRIPTION: &'static Text = &Text::new()
        .push(M::DESCRIPTION)
        .push(" [")
        .kinds(M::Vars::KINDS, "")
        .push("]");
    /// `pose2 key` or `[pose2 key, point2 key]`.
    const KEYS_TYPE: &'static Text = &match M::Vars::N {
        1 => Text::new().kinds(M::Vars::KINDS, " key"),
        _ => Text::new()
            .push("[")
            .kinds(M::Vars::KINDS, " key")
            .push("]"),
    };
}

fn measurement_fields<M: Model>() -> Vec<FieldDoc> {
    let name = if M::Vars::N == 1 { "key" } else { "keys" };
    let mut v = vec![FieldDoc {
        name,
        ty: KindTexts::<M>::KEYS_TYPE.as_str(),
        default: Cow::Borrowed("required"),
        doc: "the variables, in the model's order",
    }];
    v.extend(M::fields());
    v.push(FieldDoc {
        name: "noise",
        ty: "noise model",
        default: Cow::Borrowed("null"),
        doc: "overrides the configuration's noise for this measurement",
    });
    v.push(FieldDoc {
        name: "weight",
        ty: "f64 in [0, 1]",
        default: Cow::Borrowed("1.0"),
        doc: "association weight scaling the information",
    });
    v
}

fn sample<M: Model>(rng: &mut dyn RngCore) -> FactorSample {
    let (m, x) = M::sample(rng);
    let keys: Vec<Key> = (0..M::Vars::N as u16).map(|i| Key::pose(i, 7)).collect();
    let mut values = Values::new();
    if let Some(k) = M::Vars::keys_from(&keys) {
        M::Vars::insert(&mut values, &k, x);
    }
    let mut measurement = match serde_json::to_value(m) {
        Ok(Json::Object(map)) => map,
        _ => Map::new(),
    };
    // The measurement's fields only (settings the configuration gives are not in it).
    let fields = M::fields();
    measurement.retain(|k, _| fields.iter().any(|f| f.name == k.as_str()));
    let keys = match keys.as_slice() {
        [k] => serde_json::to_value(k),
        ks => serde_json::to_value(ks),
    };
    measurement.insert(keys_field::<M>().into(), keys.unwrap_or(Json::Null));
    FactorSample {
        measurement: Json::Object(measurement),
        values,
    }
}

/// The registry entry of a named model.
pub const fn plugin<M: Named>() -> FactorPlugin {
    assert!(
        M::SIGMAS.len() == M::Residual::DIM,
        "a model's SIGMAS has one sigma per residual component"
    );
    let mut capabilities = M::CAPABILITIES;
    if M::POSE3.is_some() {
        capabilities.pose3_counterpart = M::POSE3;
    }
    FactorPlugin {
        name: M::NAME,
        description: KindTexts::<M>::DESCRIPTION.as_str(),
        config_fields: config_fields::<M>,
        measurement_fields: measurement_fields::<M>,
        capabilities,
        default_config: default_config::<M>,
        build: build::<M>,
        configure: configure_boxed::<M>,
        load: load::<M>,
        sample: sample::<M>,
    }
}

/// Names and registers a [`Model`]: `fg_core::register_model!("compass_pose3" => Compass);`,
/// or with the kind taking a planar kind's place in a Pose3 state,
/// `fg_core::register_model!("range_pose2" => Range<Pose2>, pose3: "range_pose3");`.
#[macro_export]
macro_rules! register_model {
    ($name:literal => $ty:ty $(, pose3: $p3:literal)?) => {
        impl $crate::typed::Named for $ty {
            const NAME: &'static str = $name;
            $(const POSE3: Option<&'static str> = Some($p3);)?
        }
        impl $crate::registry::KindName for $ty {
            const KIND: &'static str = $name;
        }
        $crate::inventory::submit! { $crate::typed::plugin::<$ty>() }
    };
}
