//! Typed factors: a measurement model written over its variables' types, and the one
//! container, [`Typed`], that makes any model a [`Factor`].
//!
//! A [`Model`] states `r(x₁, …, x_n)` as a fixed-size vector and, when asked, the blocks
//! `∂r/∂δ_k` (fixed-size `dim(r) × dim(x_k)` matrices) with respect to each variable's canonical
//! retraction ([`crate::manifold`]). The container owns what every factor has: the keys, the
//! noise model, the robust kernel and the association weight `w`. [`crate::register_model!`]
//! names the model once and registers it: build from a configuration and a measurement, load
//! from a saved graph, schema, sample for the Jacobian sweep.
//!
//! The measurement a user writes is the model's measurement fields plus `keys` (`key` for one
//! variable), an optional `noise` overriding the configuration's, and `weight` (default 1); the
//! configuration is the model's settings plus `noise` (default: diagonal [`Model::SIGMAS`]) and
//! `robust` (default none).

mod entry;

use nalgebra::{SMatrix, SVector};
use rand::RngCore;
use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};
use serde_json::Value as Json;

pub use entry::plugin;

use crate::factor::{Factor, FactorError, FactorResult};
use crate::key::Key;
use crate::manifold::{Point2, Point3, Pose2, Pose3, Rot3, Variable, VariableKind};
use crate::noise::{NoiseError, NoiseModel};
use crate::registry::{Capabilities, Schema};
use crate::robust::RobustKernel;
use crate::values::{Values, ValuesError};

/// A variable of fixed tangent dimension `D`: its Jacobian block of an `R`-row residual is an
/// `R × D` matrix.
pub trait Fixed: Variable {
    type Block<const R: usize>: Block;
}

/// A fixed-size, column-major Jacobian block.
pub trait Block: Clone + std::fmt::Debug {
    fn zeros() -> Self;
    fn entries(&self) -> &[f64];
}

impl<const R: usize, const C: usize> Block for SMatrix<f64, R, C> {
    fn zeros() -> Self {
        SMatrix::zeros()
    }
    fn entries(&self) -> &[f64] {
        self.as_slice()
    }
}

macro_rules! fixed {
    ($($t:ty => $d:literal),*) => {
        $(impl Fixed for $t {
            type Block<const R: usize> = SMatrix<f64, R, $d>;
        })*
    };
}
fixed!(Rot3 => 3, Pose2 => 3, Pose3 => 6, Point2 => 2, Point3 => 3);

/// The variables a model reads: `(A,)`, `(A, B)` or `(A, B, C)` of [`Fixed`] types.
pub trait Vars: 'static {
    const N: usize;
    /// The variables' kinds, in order.
    const KINDS: &'static [VariableKind];
    /// `[Key; N]`.
    type Keys: AsRef<[Key]> + Clone + std::fmt::Debug + Send + Sync;
    /// `(&A, &B, …)`.
    type Refs<'a>;
    /// The Jacobian blocks of an `R`-row residual, one per variable.
    type Blocks<const R: usize>: Clone + std::fmt::Debug;
    /// `(A, B, …)`, for samples.
    type Owned;
    fn fetch<'a>(values: &'a Values, keys: &Self::Keys) -> Result<Self::Refs<'a>, ValuesError>;
    fn zero_blocks<const R: usize>() -> Self::Blocks<R>;
    /// Writes the blocks side by side into a column-major `R × Σ_k D_k` buffer; a buffer of
    /// another length is left alone and its expected length returned.
    fn write_blocks<const R: usize>(blocks: &Self::Blocks<R>, out: &mut [f64])
        -> Result<(), usize>;
    fn keys_from(keys: &[Key]) -> Option<Self::Keys>;
    fn insert(values: &mut Values, keys: &Self::Keys, x: Self::Owned);
}

macro_rules! vars {
    ($n:literal; $($v:ident $i:tt),+) => {
        impl<$($v: Fixed),+> Vars for ($($v,)+) {
            const N: usize = $n;
            const KINDS: &'static [VariableKind] = &[$($v::KIND),+];
            type Keys = [Key; $n];
            type Refs<'a> = ($(&'a $v,)+);
            type Blocks<const R: usize> = ($(<$v as Fixed>::Block<R>,)+);
            type Owned = ($($v,)+);
            fn fetch<'a>(
                values: &'a Values,
                keys: &[Key; $n],
            ) -> Result<Self::Refs<'a>, ValuesError> {
                Ok(($(values.get::<$v>(keys[$i])?,)+))
            }
            fn zero_blocks<const R: usize>() -> Self::Blocks<R> {
                ($(<<$v as Fixed>::Block<R> as Block>::zeros(),)+)
            }
            fn write_blocks<const R: usize>(
                blocks: &Self::Blocks<R>,
                out: &mut [f64],
            ) -> Result<(), usize> {
                let total = 0 $(+ blocks.$i.entries().len())+;
                if out.len() != total {
                    return Err(total);
                }
                let mut at = 0;
                $(
                    let b = blocks.$i.entries();
                    out[at..at + b.len()].copy_from_slice(b);
                    at += b.len();
                )+
                debug_assert_eq!(at, total);
                Ok(())
            }
            fn keys_from(keys: &[Key]) -> Option<[Key; $n]> {
                keys.try_into().ok()
            }
            fn insert(values: &mut Values, keys: &[Key; $n], x: Self::Owned) {
                $(values.set(keys[$i], x.$i);)+
            }
        }
    };
}
vars!(1; A 0);
vars!(2; A 0, B 1);
vars!(3; A 0, B 1, C 2);

/// A fixed-size residual `r ∈ ℝᴿ` (`SVector<f64, R>`), which fixes the blocks' row count.
pub trait Residual: Clone + std::fmt::Debug + Send + Sync + 'static {
    const DIM: usize;
    /// The Jacobian blocks of this residual with respect to the variables `V`.
    type Blocks<V: Vars>: Clone + std::fmt::Debug;
    fn zero_blocks<V: Vars>() -> Self::Blocks<V>;
    fn write_blocks<V: Vars>(blocks: &Self::Blocks<V>, out: &mut [f64]) -> Result<(), usize>;
    fn entries(&self) -> &[f64];
}

impl<const R: usize> Residual for SVector<f64, R> {
    const DIM: usize = R;
    type Blocks<V: Vars> = V::Blocks<R>;
    fn zero_blocks<V: Vars>() -> V::Blocks<R> {
        V::zero_blocks::<R>()
    }
    fn write_blocks<V: Vars>(blocks: &V::Blocks<R>, out: &mut [f64]) -> Result<(), usize> {
        V::write_blocks::<R>(blocks, out)
    }
    fn entries(&self) -> &[f64] {
        self.as_slice()
    }
}

/// The references a model's residual reads: `(&A, &B)`.
pub type Inputs<'a, M> = <<M as Model>::Vars as Vars>::Refs<'a>;
/// The Jacobian blocks a model's residual fills: `(R × D_A, R × D_B)` matrices.
pub type Jacobians<M> = <<M as Model>::Residual as Residual>::Blocks<<M as Model>::Vars>;
/// The blocks to fill when the caller asks for them (`None`: the residual only).
pub type JacobiansOut<'a, M> = Option<&'a mut Jacobians<M>>;

/// A measurement model: one measurement's values (its fields are the measurement's, with
/// their [`Schema`]) and its residual.
pub trait Model:
    Clone + std::fmt::Debug + Send + Sync + Serialize + DeserializeOwned + Schema + 'static
{
    /// The variables, e.g. `(Pose3, Pose3)`.
    type Vars: Vars;
    /// The residual, e.g. `Vector1<f64>`.
    type Residual: Residual;
    /// Settings shared by many measurements, besides noise and kernel ([`NoConfig`] if none).
    type Config: Serialize + DeserializeOwned + Default + Schema + Send + Sync + 'static;
    /// One line for `fgrcl plugins`; the registry entry appends the variables' kinds
    /// (`[pose2, pose2]`).
    const DESCRIPTION: &'static str;
    /// The default noise: `σ` per residual component (diagonal).
    const SIGMAS: &'static [f64];
    /// What an application may do with the kind beyond its schema.
    const CAPABILITIES: Capabilities = Capabilities::NONE;

    /// `r(x)` and, when `j` is given, `∂r/∂δ_k` into its blocks (they start at zero).
    fn residual(&self, x: Inputs<'_, Self>, j: JacobiansOut<'_, Self>) -> Self::Residual;
    /// Takes the configuration's settings (and normalises measured values) when a measurement
    /// is built; a saved factor is loaded as it was saved.
    fn configure(&mut self, config: &Self::Config) -> Result<(), FactorError> {
        let _ = config;
        Ok(())
    }
    /// Checks the measured values; fields are named `measurement.<field>`.
    fn validate(&self) -> Result<(), FactorError> {
        Ok(())
    }
    /// A random measurement and values of its variables, for the Jacobian sweep.
    fn sample(rng: &mut dyn RngCore) -> (Self, <Self::Vars as Vars>::Owned);
}

/// The registered name of a model; implemented by [`crate::register_model!`] only.
pub trait Named: Model {
    const NAME: &'static str;
    /// The kind that takes this planar kind's place in a Pose3 state.
    const POSE3: Option<&'static str> = None;
}

/// The configuration of a model without settings of its own.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize, crate::Schema)]
#[serde(deny_unknown_fields)]
pub struct NoConfig {}

/// A model as a factor: keys, noise, kernel and weight around it.
pub struct Typed<M: Model> {
    pub keys: <M::Vars as Vars>::Keys,
    pub model: M,
    pub noise: NoiseModel,
    pub robust: Option<RobustKernel>,
    /// Association weight `w ∈ [0, 1]`.
    pub weight: f64,
}

impl<M: Model> Clone for Typed<M> {
    fn clone(&self) -> Self {
        Self {
            keys: self.keys.clone(),
            model: self.model.clone(),
            noise: self.noise.clone(),
            robust: self.robust,
            weight: self.weight,
        }
    }
}

impl<M: Model> std::fmt::Debug for Typed<M> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Typed")
            .field("keys", &self.keys)
            .field("model", &self.model)
            .field("noise", &self.noise)
            .field("robust", &self.robust)
            .field("weight", &self.weight)
            .finish()
    }
}

/// The diagonal noise of the model's default sigmas.
pub fn default_noise<M: Model>() -> Result<NoiseModel, NoiseError> {
    NoiseModel::diagonal(M::SIGMAS)
}

impl<M: Model> Typed<M> {
    /// No kernel, weight 1.
    pub fn new(keys: <M::Vars as Vars>::Keys, model: M, noise: NoiseModel) -> Self {
        Self {
            keys,
            model,
            noise,
            robust: None,
            weight: 1.0,
        }
    }
}

impl<M: Named> Factor for Typed<M> {
    fn kind(&self) -> &'static str {
        M::NAME
    }
    fn keys(&self) -> &[Key] {
        self.keys.as_ref()
    }
    fn dim(&self) -> usize {
        M::Residual::DIM
    }
    fn noise(&self) -> &NoiseModel {
        &self.noise
    }
    fn robust(&self) -> Option<&RobustKernel> {
        self.robust.as_ref()
    }
    fn weight(&self) -> f64 {
        self.weight
    }
    fn evaluate(&self, values: &Values, r: &mut [f64], j: Option<&mut [f64]>) -> FactorResult {
        let x = M::Vars::fetch(values, &self.keys)?;
        if r.len() != M::Residual::DIM {
            return Err(FactorError::Buffer {
                what: "residual",
                expected: M::Residual::DIM,
                found: r.len(),
            });
        }
        match j {
            None => r.copy_from_slice(self.model.residual(x, None).entries()),
            Some(j) => {
                let mut blocks = M::Residual::zero_blocks::<M::Vars>();
                let e = self.model.residual(x, Some(&mut blocks));
                r.copy_from_slice(e.entries());
                let found = j.len();
                M::Residual::write_blocks::<M::Vars>(&blocks, j).map_err(|expected| {
                    FactorError::Buffer {
                        what: "jacobian",
                        expected,
                        found,
                    }
                })?;
            }
        }
        Ok(())
    }
    fn validate(&self) -> Result<(), FactorError> {
        self.model.validate()
    }
    fn clone_box(&self) -> Box<dyn Factor> {
        Box::new(self.clone())
    }
}

/// The field the keys are written under: `key` for one variable, else `keys`.
fn keys_field<M: Model>() -> &'static str {
    if M::Vars::N == 1 {
        "key"
    } else {
        "keys"
    }
}

/// Saved as the model's fields with `keys` (`key` for one variable), `noise`, `robust` and
/// (unless 1) `weight`.
impl<M: Model> Serialize for Typed<M> {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        use serde::ser::Error;
        let mut map = match serde_json::to_value(&self.model).map_err(S::Error::custom)? {
            Json::Object(m) => m,
            _ => return Err(S::Error::custom("a model is saved as an object of fields")),
        };
        let keys = self.keys.as_ref();
        let keys = match keys {
            [k] => serde_json::to_value(k),
            ks => serde_json::to_value(ks),
        };
        map.insert(keys_field::<M>().into(), keys.map_err(S::Error::custom)?);
        let noise = serde_json::to_value(&self.noise).map_err(S::Error::custom)?;
        map.insert("noise".into(), noise);
        let robust = serde_json::to_value(self.robust).map_err(S::Error::custom)?;
        map.insert("robust".into(), robust);
        if self.weight != 1.0 {
            map.insert("weight".into(), self.weight.into());
        }
        map.serialize(s)
    }
}
