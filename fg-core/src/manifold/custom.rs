//! Variable types from plugins. A plugin implements [`Manifold`] (retraction `x ⊕ δ`, its
//! inverse `local(x, y)` with `x ⊕ local(x, y) = y`, and `∂ local(x, y ⊕ δ)/∂δ` at `δ = 0`) and
//! registers it with [`crate::register_variable!`]; the value then lives in [`Values`] as
//! [`Value::Custom`], is saved as its fields plus `"type"`, and takes part in every solver,
//! typed model and the Jacobian checker like a built-in type. The built-in types stay enum
//! variants of [`Value`], so their speed does not change.
//!
//! [`Values`]: crate::Values

use std::any::Any;
use std::fmt::Debug;

use serde::de::DeserializeOwned;
use serde::Serialize;

use crate::registry::{FieldDoc, RegistryError, Schema};
use crate::values::Value;

/// A variable type defined outside fg-core. Its stored fields are its serde form, documented by
/// its [`Schema`].
pub trait Manifold:
    Clone + Debug + PartialEq + Send + Sync + Serialize + DeserializeOwned + Schema + 'static
{
    /// The registered name, also the `"type"` of a saved value.
    const NAME: &'static str;
    const DESCRIPTION: &'static str;
    /// Tangent dimension.
    const DIM: usize;
    /// `x ⊕ δ`, `δ.len() == DIM`.
    fn retract(&self, delta: &[f64]) -> Self;
    /// `local(x, y)` into `out` (`out.len() == DIM`).
    fn local(&self, other: &Self, out: &mut [f64]);
    /// `∂ local(x, y ⊕ δ)/∂δ` at `δ = 0`, column-major `DIM × DIM` into `out`. The default is
    /// the identity, right for a vector space (`x ⊕ δ = x + δ`); a curved manifold overrides it.
    fn local_jacobian(&self, other: &Self, out: &mut [f64]) {
        let _ = other;
        out.fill(0.0);
        for i in 0..Self::DIM {
            out[i * Self::DIM + i] = 1.0;
        }
    }
    /// Whether every stored component is finite.
    fn is_finite(&self) -> bool;
}

/// The object-safe face of a [`Manifold`], as [`Value::Custom`] holds it.
trait DynManifold: Debug + Send + Sync + erased_serde::Serialize {
    fn name(&self) -> &'static str;
    fn dim(&self) -> usize;
    fn retract(&self, delta: &[f64]) -> CustomValue;
    fn local(&self, other: &CustomValue, out: &mut [f64]) -> bool;
    fn local_jacobian(&self, other: &CustomValue, out: &mut [f64]) -> bool;
    fn is_finite(&self) -> bool;
    fn eq(&self, other: &CustomValue) -> bool;
    fn clone_box(&self) -> CustomValue;
    fn as_any(&self) -> &dyn Any;
}

impl<T: Manifold> DynManifold for T {
    fn name(&self) -> &'static str {
        T::NAME
    }
    fn dim(&self) -> usize {
        T::DIM
    }
    fn retract(&self, delta: &[f64]) -> CustomValue {
        CustomValue::new(Manifold::retract(self, delta))
    }
    fn local(&self, other: &CustomValue, out: &mut [f64]) -> bool {
        other
            .downcast_ref::<T>()
            .map(|o| Manifold::local(self, o, out))
            .is_some()
    }
    fn local_jacobian(&self, other: &CustomValue, out: &mut [f64]) -> bool {
        other
            .downcast_ref::<T>()
            .map(|o| Manifold::local_jacobian(self, o, out))
            .is_some()
    }
    fn is_finite(&self) -> bool {
        Manifold::is_finite(self)
    }
    fn eq(&self, other: &CustomValue) -> bool {
        other.downcast_ref::<T>() == Some(self)
    }
    fn clone_box(&self) -> CustomValue {
        CustomValue::new(self.clone())
    }
    fn as_any(&self) -> &dyn Any {
        self
    }
}

/// A value of a plugin's variable type.
#[derive(Debug)]
pub struct CustomValue(Box<dyn DynManifold>);

impl CustomValue {
    pub fn new<T: Manifold>(x: T) -> Self {
        Self(Box::new(x))
    }
    /// The registered name of the type.
    pub fn name(&self) -> &'static str {
        self.0.name()
    }
    pub fn dim(&self) -> usize {
        self.0.dim()
    }
    pub fn retract(&self, delta: &[f64]) -> Self {
        self.0.retract(delta)
    }
    /// `local(self, other)` into `out`; `false` when the types differ.
    pub fn local(&self, other: &CustomValue, out: &mut [f64]) -> bool {
        self.0.local(other, out)
    }
    /// `∂ local(self, other ⊕ δ)/∂δ` at 0 into `out`; `false` when the types differ.
    pub fn local_jacobian(&self, other: &CustomValue, out: &mut [f64]) -> bool {
        self.0.local_jacobian(other, out)
    }
    pub fn is_finite(&self) -> bool {
        self.0.is_finite()
    }
    /// The held value, when it is a `T`.
    pub fn downcast_ref<T: Manifold>(&self) -> Option<&T> {
        self.0.as_any().downcast_ref::<T>()
    }
    /// The stored fields, for saving.
    pub(crate) fn fields(&self) -> Result<serde_json::Value, serde_json::Error> {
        serde_json::to_value(Erased(&*self.0))
    }
}

struct Erased<'a>(&'a dyn DynManifold);

impl Serialize for Erased<'_> {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        erased_serde::serialize(self.0, s)
    }
}

impl Clone for CustomValue {
    fn clone(&self) -> Self {
        self.0.clone_box()
    }
}

impl PartialEq for CustomValue {
    fn eq(&self, other: &Self) -> bool {
        self.0.eq(other)
    }
}

/// A registered variable type.
pub struct VariablePlugin {
    pub name: &'static str,
    pub description: &'static str,
    pub dim: usize,
    /// The stored fields.
    pub fields: fn() -> Vec<FieldDoc>,
    /// Reads a saved value (its fields, without `"type"`), checked finite.
    pub load: fn(serde_json::Value) -> Result<Value, String>,
}

inventory::collect!(VariablePlugin);

crate::registry_entry!(
    VariablePlugin,
    "variable",
    |self| (self.fields)(),
    serde_json::Value::Null
);

fn load<T: Manifold>(v: serde_json::Value) -> Result<Value, String> {
    let x: T =
        serde_path_to_error::deserialize(v).map_err(|e| crate::registry::path_message(&e))?;
    if !Manifold::is_finite(&x) {
        return Err("value has a non-finite component".into());
    }
    Ok(Value::Custom(CustomValue::new(x)))
}

impl VariablePlugin {
    /// The registry entry of a [`Manifold`].
    pub const fn of<T: Manifold>() -> Self {
        Self {
            name: T::NAME,
            description: T::DESCRIPTION,
            dim: T::DIM,
            fields: T::fields,
            load: load::<T>,
        }
    }
}

/// The variable type registered under `name`.
pub fn variable_plugin(name: &str) -> Result<&'static VariablePlugin, RegistryError> {
    crate::registry::find_plugin::<VariablePlugin>(name)
}

/// Registers a [`Manifold`] as a variable type: `fg_core::register_variable!(RangeBias);`. It
/// implements [`crate::Variable`] and [`crate::typed::Fixed`] (so typed models take it) and
/// submits the registry entry.
#[macro_export]
macro_rules! register_variable {
    ($ty:ty) => {
        impl $crate::Variable for $ty {
            const KIND: $crate::VariableKind =
                $crate::VariableKind::Custom(<$ty as $crate::manifold::Manifold>::NAME);
            fn dim(&self) -> usize {
                <$ty as $crate::manifold::Manifold>::DIM
            }
            fn retract(&self, delta: &[f64]) -> Self {
                $crate::manifold::Manifold::retract(self, delta)
            }
            fn local(&self, other: &Self, out: &mut [f64]) {
                $crate::manifold::Manifold::local(self, other, out)
            }
            fn from_value(v: &$crate::Value) -> Option<&Self> {
                match v {
                    $crate::Value::Custom(c) => c.downcast_ref::<$ty>(),
                    _ => None,
                }
            }
            fn into_value(self) -> $crate::Value {
                $crate::Value::Custom($crate::manifold::CustomValue::new(self))
            }
        }
        impl $crate::typed::Fixed for $ty {
            type Block<const R: usize> =
                $crate::nalgebra::SMatrix<f64, R, { <$ty as $crate::manifold::Manifold>::DIM }>;
        }
        impl $crate::registry::KindName for $ty {
            const CATEGORY: &'static str = "variable";
            const KIND: &'static str = <$ty as $crate::manifold::Manifold>::NAME;
        }
        $crate::inventory::submit! { $crate::manifold::VariablePlugin::of::<$ty>() }
    };
}
