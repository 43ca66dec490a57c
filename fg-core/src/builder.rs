//! Configured factor builders: a kind's configuration is read once
//! ([`crate::FactorPlugin::configure`]), then each measurement becomes a factor from its typed
//! numbers ([`Reading`]) without a JSON document. A reading's fields are the kind's measurement
//! fields by name (`z`, `range`, `bearing`, ...), as in its schema.

use serde::de::value::{Error as ValueError, MapDeserializer, SeqDeserializer};
use serde::de::{DeserializeOwned, IntoDeserializer, Visitor};
use serde::Deserializer;

use crate::factor::Factor;
use crate::key::Key;
use crate::manifold::{Pose2, Pose3};
use crate::noise::NoiseModel;
use crate::registry::BuildError;

/// One measured field's value.
#[derive(Clone, Copy, Debug)]
pub enum Measured<'a> {
    Scalar(f64),
    Vector(&'a [f64]),
    Pose2(Pose2),
    Pose3(Pose3),
}

/// One measurement as an application has it.
#[derive(Clone, Debug)]
pub struct Reading<'a> {
    /// The variables, in the kind's order.
    pub keys: &'a [Key],
    /// The measured fields by name.
    pub fields: &'a [(&'static str, Measured<'a>)],
    /// Overrides the configuration's noise.
    pub noise: Option<NoiseModel>,
    /// Association weight `w ∈ [0, 1]`.
    pub weight: f64,
}

impl Reading<'_> {
    /// The reading as a measurement document of the kind's schema (`key` for one variable).
    pub fn to_json(&self) -> serde_json::Value {
        let mut m = serde_json::Map::new();
        let keys = match self.keys {
            [k] => ("key", serde_json::json!(k)),
            ks => ("keys", serde_json::json!(ks)),
        };
        m.insert(keys.0.into(), keys.1);
        for (name, v) in self.fields {
            let v = match v {
                Measured::Scalar(x) => serde_json::json!(x),
                Measured::Vector(x) => serde_json::json!(x),
                Measured::Pose2(p) => serde_json::json!(p),
                Measured::Pose3(p) => serde_json::json!(p),
            };
            m.insert((*name).into(), v);
        }
        if let Some(n) = &self.noise {
            m.insert("noise".into(), serde_json::json!(n));
        }
        m.insert("weight".into(), serde_json::json!(self.weight));
        serde_json::Value::Object(m)
    }
}

/// A factor kind with its configuration read: one factor per reading.
pub trait FactorBuilder: Send + Sync + std::fmt::Debug {
    fn kind(&self) -> &'static str;
    /// A validated factor; errors name `measurement.<field>`.
    fn build(&self, reading: &Reading<'_>) -> Result<Box<dyn Factor>, BuildError>;
}

/// Reads a `T` from a reading's fields, naming the offending field.
pub(crate) fn deserialize_fields<T: DeserializeOwned>(
    fields: &[(&'static str, Measured<'_>)],
) -> Result<T, BuildError> {
    let map = MapDeserializer::new(fields.iter().map(|(k, v)| (*k, Node::of(*v))));
    serde_path_to_error::deserialize(map).map_err(|e| BuildError::Field {
        section: "measurement",
        path: match e.path().to_string().as_str() {
            "." => String::new(),
            p => p.to_string(),
        },
        message: e.into_inner().to_string(),
    })
}

/// A value inside a measured field, as serde reads it: poses are their saved maps
/// (`{"t": [x, y], "theta": θ}`, `{"q": [w, x, y, z], "t": [x, y, z]}`).
#[derive(Clone, Copy)]
enum Node<'a> {
    F(f64),
    Slice(&'a [f64]),
    Arr([f64; 4], usize),
    Pose2(Pose2),
    Pose3(Pose3),
}

impl<'a> Node<'a> {
    fn of(m: Measured<'a>) -> Self {
        match m {
            Measured::Scalar(x) => Node::F(x),
            Measured::Vector(x) => Node::Slice(x),
            Measured::Pose2(p) => Node::Pose2(p),
            Measured::Pose3(p) => Node::Pose3(p),
        }
    }
}

impl<'de> IntoDeserializer<'de, ValueError> for Node<'_> {
    type Deserializer = Self;
    fn into_deserializer(self) -> Self {
        self
    }
}

impl<'de> Deserializer<'de> for Node<'_> {
    type Error = ValueError;

    /// Sequences and maps are read whole: a list longer than its target is an error, as in
    /// JSON (`SeqDeserializer::end`), not silently cut. A non-finite number is refused.
    fn deserialize_any<V: Visitor<'de>>(self, v: V) -> Result<V::Value, ValueError> {
        fn finite(xs: &[f64]) -> Result<(), ValueError> {
            match xs.iter().find(|x| !x.is_finite()) {
                Some(x) => Err(serde::de::Error::custom(format!("non-finite number {x}"))),
                None => Ok(()),
            }
        }
        fn seq<'de, V: Visitor<'de>>(xs: &[f64], v: V) -> Result<V::Value, ValueError> {
            finite(xs)?;
            let mut s = SeqDeserializer::new(xs.iter().copied());
            let out = v.visit_seq(&mut s)?;
            s.end()?;
            Ok(out)
        }
        fn map<'de, V: Visitor<'de>>(
            entries: [(&'static str, Node<'_>); 2],
            v: V,
        ) -> Result<V::Value, ValueError> {
            let mut m = MapDeserializer::new(entries.into_iter());
            let out = v.visit_map(&mut m)?;
            m.end()?;
            Ok(out)
        }
        match self {
            Node::F(x) => {
                finite(&[x])?;
                v.visit_f64(x)
            }
            Node::Slice(xs) => seq(xs, v),
            Node::Arr(xs, n) => seq(&xs[..n], v),
            Node::Pose2(p) => map(
                [
                    ("t", Node::Arr([p.t.x, p.t.y, 0.0, 0.0], 2)),
                    ("theta", Node::F(p.theta)),
                ],
                v,
            ),
            Node::Pose3(p) => map(
                [
                    ("q", Node::Arr(p.rot.wxyz(), 4)),
                    ("t", Node::Arr([p.t.x, p.t.y, p.t.z, 0.0], 3)),
                ],
                v,
            ),
        }
    }

    fn deserialize_option<V: Visitor<'de>>(self, v: V) -> Result<V::Value, ValueError> {
        v.visit_some(self)
    }

    serde::forward_to_deserialize_any! {
        bool i8 i16 i32 i64 i128 u8 u16 u32 u64 u128 f32 f64 char str string
        bytes byte_buf unit unit_struct newtype_struct seq tuple
        tuple_struct map struct enum identifier ignored_any
    }
}

/// The builder of a hand-written kind ([`crate::FactorKind`]): its configuration kept, each
/// reading built as its measurement document.
#[derive(Debug)]
pub(crate) struct DocumentBuilder {
    pub(crate) kind: &'static str,
    pub(crate) config: serde_json::Value,
    pub(crate) build: crate::registry::BuildFn,
}

impl FactorBuilder for DocumentBuilder {
    fn kind(&self) -> &'static str {
        self.kind
    }
    fn build(&self, reading: &Reading<'_>) -> Result<Box<dyn Factor>, BuildError> {
        (self.build)(&self.config, &reading.to_json())
    }
}
