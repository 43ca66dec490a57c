//! Values: the current estimate of every variable, under its [`Key`], with typed access.

use std::collections::HashMap;
use std::hash::{BuildHasherDefault, Hasher};

use nalgebra::DVector;
use serde::{Deserialize, Serialize};

use crate::key::Key;
use crate::key_index::KeyIndex;
use crate::manifold::{
    variable_plugin, CustomValue, Point2, Point3, Pose2, Pose3, Rot3, Variable, VariableKind,
};

/// One variable of any supported type.
#[derive(Clone, Debug, PartialEq)]
pub enum Value {
    Rot3(Rot3),
    Pose2(Pose2),
    Pose3(Pose3),
    Point2(Point2),
    Point3(Point3),
    Vector(DVector<f64>),
    /// A plugin's variable type ([`crate::Manifold`]).
    Custom(CustomValue),
}

/// Errors of typed access to [`Values`].
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ValuesError {
    #[error("no value for key {0}")]
    Missing(Key),
    #[error("key {key} holds a {found}, not a {expected}")]
    WrongType {
        key: Key,
        expected: VariableKind,
        found: VariableKind,
    },
    #[error("key {0} already has a value")]
    Duplicate(Key),
    #[error("tangent increment for key {key} has dimension {found}, expected {expected}")]
    Dimension {
        key: Key,
        expected: usize,
        found: usize,
    },
}

impl Value {
    pub fn kind(&self) -> VariableKind {
        match self {
            Self::Rot3(_) => VariableKind::Rot3,
            Self::Pose2(_) => VariableKind::Pose2,
            Self::Pose3(_) => VariableKind::Pose3,
            Self::Point2(_) => VariableKind::Point2,
            Self::Point3(_) => VariableKind::Point3,
            Self::Vector(_) => VariableKind::Vector,
            Self::Custom(c) => VariableKind::Custom(c.name()),
        }
    }

    /// Tangent dimension.
    pub fn dim(&self) -> usize {
        match self {
            Self::Rot3(x) => x.dim(),
            Self::Pose2(x) => x.dim(),
            Self::Pose3(x) => x.dim(),
            Self::Point2(x) => x.dim(),
            Self::Point3(x) => x.dim(),
            Self::Vector(x) => x.dim(),
            Self::Custom(x) => x.dim(),
        }
    }

    /// The canonical retraction of the held type (see [`crate::manifold`]).
    pub fn retract(&self, d: &[f64]) -> Value {
        match self {
            Self::Rot3(x) => Self::Rot3(Variable::retract(x, d)),
            Self::Pose2(x) => Self::Pose2(Variable::retract(x, d)),
            Self::Pose3(x) => Self::Pose3(Variable::retract(x, d)),
            Self::Point2(x) => Self::Point2(x.retract(d)),
            Self::Point3(x) => Self::Point3(x.retract(d)),
            Self::Vector(x) => Self::Vector(x.retract(d)),
            Self::Custom(x) => Self::Custom(x.retract(d)),
        }
    }

    /// `local(self, other)`, or `None` when the types (or vector lengths) differ.
    pub fn local(&self, other: &Value) -> Option<DVector<f64>> {
        let mut out = DVector::zeros(self.dim());
        let o = out.as_mut_slice();
        match (self, other) {
            (Self::Rot3(a), Self::Rot3(b)) => Variable::local(a, b, o),
            (Self::Pose2(a), Self::Pose2(b)) => Variable::local(a, b, o),
            (Self::Pose3(a), Self::Pose3(b)) => Variable::local(a, b, o),
            (Self::Point2(a), Self::Point2(b)) => a.local(b, o),
            (Self::Point3(a), Self::Point3(b)) => a.local(b, o),
            (Self::Vector(a), Self::Vector(b)) if a.len() == b.len() => a.local(b, o),
            (Self::Custom(a), Self::Custom(b)) => {
                if !a.local(b, o) {
                    return None;
                }
            }
            _ => return None,
        }
        Some(out)
    }

    /// `∂ local(self, y ⊕ d) / ∂d` at `d = 0`: `Jr⁻¹(local(self, y))` for rotations and poses
    /// (right perturbations), the identity for points and vectors, the type's own for a plugin's
    /// type. `None` when the types differ.
    pub fn local_jacobian(&self, y: &Value) -> Option<nalgebra::DMatrix<f64>> {
        use crate::manifold::{right_jacobian_inv, se2_right_jacobian_inv, se3_right_jacobian_inv};
        let d = self.local(y)?;
        Some(match self {
            Self::Rot3(_) => {
                let m = right_jacobian_inv(&nalgebra::Vector3::from_column_slice(d.as_slice()));
                nalgebra::DMatrix::from_column_slice(3, 3, m.as_slice())
            }
            Self::Pose2(_) => {
                let m = se2_right_jacobian_inv(&nalgebra::Vector3::from_column_slice(d.as_slice()));
                nalgebra::DMatrix::from_column_slice(3, 3, m.as_slice())
            }
            Self::Pose3(_) => {
                let m = se3_right_jacobian_inv(&nalgebra::Vector6::from_column_slice(d.as_slice()));
                nalgebra::DMatrix::from_column_slice(6, 6, m.as_slice())
            }
            Self::Custom(a) => {
                let Value::Custom(b) = y else { return None };
                let mut m = nalgebra::DMatrix::zeros(d.len(), d.len());
                if !a.local_jacobian(b, m.as_mut_slice()) {
                    return None;
                }
                m
            }
            _ => nalgebra::DMatrix::identity(d.len(), d.len()),
        })
    }

    /// Whether every component is finite.
    pub fn is_finite(&self) -> bool {
        match self {
            Self::Rot3(r) => r.wxyz().iter().all(|c| c.is_finite()),
            Self::Pose2(p) => p.t.iter().all(|c| c.is_finite()) && p.theta.is_finite(),
            Self::Pose3(p) => {
                p.rot.wxyz().iter().all(|c| c.is_finite()) && p.t.iter().all(|c| c.is_finite())
            }
            Self::Point2(p) => p.iter().all(|c| c.is_finite()),
            Self::Point3(p) => p.iter().all(|c| c.is_finite()),
            Self::Vector(v) => v.iter().all(|c| c.is_finite()),
            Self::Custom(c) => c.is_finite(),
        }
    }
}

/// A fast hasher for keys (a `u64` each): one multiply-xorshift, no SipHash.
#[derive(Default, Clone, Copy)]
pub struct KeyHasher(u64);

impl Hasher for KeyHasher {
    fn finish(&self) -> u64 {
        self.0
    }
    fn write(&mut self, bytes: &[u8]) {
        for b in bytes {
            self.0 = (self.0 ^ u64::from(*b)).wrapping_mul(0x100_0000_01b3);
        }
    }
    fn write_u64(&mut self, v: u64) {
        let x = (self.0 ^ v).wrapping_mul(0x9e37_79b9_7f4a_7c15);
        self.0 = x ^ (x >> 29);
    }
}

/// A `HashMap` keyed by [`Key`] with [`KeyHasher`].
pub type KeyMap<V> = HashMap<Key, V, BuildHasherDefault<KeyHasher>>;

/// Variables by key, in insertion order, with O(1) lookup.
#[derive(Debug, Default)]
pub struct Values {
    entries: Vec<(Key, Value)>,
    index: KeyIndex,
}

impl PartialEq for Values {
    fn eq(&self, o: &Self) -> bool {
        self.entries == o.entries
    }
}

impl Clone for Values {
    fn clone(&self) -> Self {
        Self {
            entries: self.entries.clone(),
            index: self.index.clone(),
        }
    }

    /// Reuses the allocations of `self`.
    fn clone_from(&mut self, source: &Self) {
        self.entries.clone_from(&source.entries);
        self.index.clone_from(&source.index);
    }
}

impl Values {
    pub fn new() -> Self {
        Self::default()
    }

    pub fn len(&self) -> usize {
        self.entries.len()
    }

    pub fn is_empty(&self) -> bool {
        self.entries.is_empty()
    }

    pub fn contains(&self, key: Key) -> bool {
        self.index.contains_key(&key)
    }

    /// Adds a new variable; an existing key is an error.
    pub fn insert<V: Variable>(&mut self, key: Key, v: V) -> Result<(), ValuesError> {
        self.insert_value(key, v.into_value())
    }

    pub fn insert_value(&mut self, key: Key, v: Value) -> Result<(), ValuesError> {
        if self.index.contains_key(&key) {
            return Err(ValuesError::Duplicate(key));
        }
        self.index.insert(key, self.entries.len());
        self.entries.push((key, v));
        Ok(())
    }

    /// Inserts or replaces.
    pub fn set<V: Variable>(&mut self, key: Key, v: V) {
        self.set_value(key, v.into_value())
    }

    pub fn set_value(&mut self, key: Key, v: Value) {
        match self.index.get(&key) {
            Some(i) => self.entries[i].1 = v,
            None => {
                self.index.insert(key, self.entries.len());
                self.entries.push((key, v));
            }
        }
    }

    pub fn remove(&mut self, key: Key) -> Option<Value> {
        let i = self.index.remove(&key)?;
        let (_, v) = self.entries.swap_remove(i);
        if i < self.entries.len() {
            self.index.insert(self.entries[i].0, i);
        }
        Some(v)
    }

    pub fn value(&self, key: Key) -> Result<&Value, ValuesError> {
        self.index
            .get(&key)
            .map(|i| &self.entries[i].1)
            .ok_or(ValuesError::Missing(key))
    }

    /// Typed access: asking for the wrong type is an error, not a panic.
    pub fn get<V: Variable>(&self, key: Key) -> Result<&V, ValuesError> {
        let v = self.value(key)?;
        V::from_value(v).ok_or(ValuesError::WrongType {
            key,
            expected: V::KIND,
            found: v.kind(),
        })
    }

    pub fn iter(&self) -> impl Iterator<Item = (Key, &Value)> {
        self.entries.iter().map(|(k, v)| (*k, v))
    }

    pub fn keys(&self) -> impl Iterator<Item = Key> + '_ {
        self.entries.iter().map(|(k, _)| *k)
    }

    /// Retracts one variable in place.
    pub fn retract_key(&mut self, key: Key, delta: &[f64]) -> Result<(), ValuesError> {
        let i = self.index.get(&key).ok_or(ValuesError::Missing(key))?;
        let v = &mut self.entries[i].1;
        if delta.len() != v.dim() {
            return Err(ValuesError::Dimension {
                key,
                expected: v.dim(),
                found: delta.len(),
            });
        }
        *v = v.retract(delta);
        Ok(())
    }
}

// ---- serde: `{"key": "x0:3", "type": "pose3", "q": [w,x,y,z], "t": [x,y,z]}` per entry ----

#[derive(Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case")]
enum ValueRepr {
    Rot3 {
        q: Rot3,
    },
    Pose2 {
        #[serde(flatten)]
        pose: Pose2,
    },
    Pose3 {
        #[serde(flatten)]
        pose: Pose3,
    },
    Point2 {
        p: [f64; 2],
    },
    Point3 {
        p: [f64; 3],
    },
    Vector {
        v: Vec<f64>,
    },
}

impl Serialize for Value {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        use serde::ser::Error;
        let repr = match self {
            Value::Rot3(r) => ValueRepr::Rot3 { q: *r },
            Value::Pose2(p) => ValueRepr::Pose2 { pose: *p },
            Value::Pose3(p) => ValueRepr::Pose3 { pose: *p },
            Value::Point2(p) => ValueRepr::Point2 { p: [p.x, p.y] },
            Value::Point3(p) => ValueRepr::Point3 { p: [p.x, p.y, p.z] },
            Value::Vector(v) => ValueRepr::Vector {
                v: v.as_slice().to_vec(),
            },
            Value::Custom(c) => {
                let Ok(serde_json::Value::Object(mut map)) = c.fields() else {
                    return Err(S::Error::custom(format!(
                        "variable type {} is not saved as an object of fields",
                        c.name()
                    )));
                };
                map.insert("type".into(), c.name().into());
                return map.serialize(s);
            }
        };
        repr.serialize(s)
    }
}

/// The `type`s of the built-in variables.
pub(crate) const BUILT_IN: [&str; 6] = ["rot3", "pose2", "pose3", "point2", "point3", "vector"];

impl<'de> Deserialize<'de> for Value {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        use serde::de::Error;
        let mut map = serde_json::Map::<String, serde_json::Value>::deserialize(d)?;
        let ty = match map.get("type") {
            Some(serde_json::Value::String(t)) => t.clone(),
            Some(other) => return Err(D::Error::custom(format!("type: {other} is not a string"))),
            None => return Err(D::Error::missing_field("type")),
        };
        if !BUILT_IN.contains(&ty.as_str()) {
            map.remove("type");
            let plugin = variable_plugin(&ty).map_err(|e| match e {
                crate::registry::RegistryError::Unknown {
                    name, mut known, ..
                } => {
                    known.extend(BUILT_IN);
                    known.sort_unstable();
                    D::Error::custom(format!(
                        "unknown variable type `{name}`; known: {}",
                        known.join(", ")
                    ))
                }
                e => D::Error::custom(e),
            })?;
            return (plugin.load)(serde_json::Value::Object(map))
                .map_err(|e| D::Error::custom(format!("{ty}: {e}")));
        }
        let repr =
            ValueRepr::deserialize(serde_json::Value::Object(map)).map_err(D::Error::custom)?;
        let v = match repr {
            ValueRepr::Rot3 { q } => Value::Rot3(q),
            ValueRepr::Pose2 { pose } => Value::Pose2(pose),
            ValueRepr::Pose3 { pose } => Value::Pose3(pose),
            ValueRepr::Point2 { p } => Value::Point2(p.into()),
            ValueRepr::Point3 { p } => Value::Point3(p.into()),
            ValueRepr::Vector { v } => Value::Vector(DVector::from_vec(v)),
        };
        if !v.is_finite() {
            return Err(D::Error::custom("value has a non-finite component"));
        }
        Ok(v)
    }
}

#[derive(Serialize, Deserialize)]
struct Entry {
    key: Key,
    #[serde(flatten)]
    value: Value,
}

impl Serialize for Values {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        use serde::ser::SerializeSeq;
        let mut seq = s.serialize_seq(Some(self.entries.len()))?;
        for (k, v) in &self.entries {
            seq.serialize_element(&EntryRef { key: *k, value: v })?;
        }
        seq.end()
    }
}

#[derive(Serialize)]
struct EntryRef<'a> {
    key: Key,
    #[serde(flatten)]
    value: &'a Value,
}

impl<'de> Deserialize<'de> for Values {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        use serde::de::Error;
        let entries = Vec::<Entry>::deserialize(d)?;
        let mut values = Values::new();
        for e in entries {
            values
                .insert_value(e.key, e.value)
                .map_err(D::Error::custom)?;
        }
        Ok(values)
    }
}
