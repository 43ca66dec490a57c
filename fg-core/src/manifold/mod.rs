//! Manifold variables: [`Rot3`], [`Pose3`], [`Pose2`], [`Point2`], [`Point3`] and plain vectors.
//!
//! Every type has one canonical retraction `x ⊕ δ` and its inverse `local(x, y)`, with
//! `x ⊕ local(x, y) = y`. Poses and rotations use right perturbations (`x · Exp(δ)`), points and
//! vectors addition. Factors give their Jacobians with respect to this retraction.

/// The canonical chart of a Lie group type, the right perturbation: `x ⊕ δ = x · Exp(δ)` and
/// its inverse `local(x, y) = Log(x⁻¹ y)`, from the type's `compose`, `between`, `exp` and
/// `log`. With `$jacobian` and the adjoint `$adjoint`, a pose's `between_error` too.
macro_rules! right_perturbation {
    ($ty:ident, $tangent:ty) => {
        impl $ty {
            /// Canonical retraction `x · Exp(δ)`.
            pub fn retract(&self, xi: &$tangent) -> Self {
                self.compose(&Self::exp(xi))
            }

            #[doc = concat!("Inverse of [`", stringify!($ty), "::retract`]: `Log(x⁻¹ y)`.")]
            pub fn local(&self, other: &Self) -> $tangent {
                self.between(other).log()
            }
        }
    };
    ($ty:ident, $tangent:ty, $jacobian:ty, $adjoint:path) => {
        right_perturbation!($ty, $tangent);

        impl $ty {
            /// `r = chart(Z⁻¹ T⁻¹ S)` with the Jacobians with respect to right perturbations of
            /// `T` and `S`: `H_S = H_E`, `H_T = −H_E Ad((T⁻¹S)⁻¹)`. This is the between residual.
            pub fn between_error(
                &self,
                other: &Self,
                measured: &Self,
                chart: PoseChart,
            ) -> ($tangent, $jacobian, $jacobian) {
                let b = self.between(other);
                let e = measured.between(&b);
                let (r, he) = Self::chart_coordinates(&e, chart);
                (r, -he * $adjoint(&b.inverse()), he)
            }
        }
    };
}

mod coefficients;
mod custom;
pub mod se2;
pub mod se3;
mod serde_impls;
pub mod so3;

use nalgebra::{DVector, Vector2, Vector3, Vector6};

pub use custom::{variable_plugin, CustomValue, Manifold, VariablePlugin};
pub use se2::{adjoint2, rot2, se2_right_jacobian_inv, wrap_angle, Pose2};
pub use se3::{adjoint, se3_left_jacobian, se3_right_jacobian_inv, Pose3, PoseChart};
pub use so3::{left_jacobian, left_jacobian_inv, right_jacobian, right_jacobian_inv, skew, Rot3};

use crate::values::Value;

/// A 2-D point (retraction: `p + δ`).
pub type Point2 = Vector2<f64>;
/// A 3-D point (retraction: `p + δ`).
pub type Point3 = Vector3<f64>;

/// What kind of variable a [`Value`] holds; saved as its name.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum VariableKind {
    Rot3,
    Pose2,
    Pose3,
    Point2,
    Point3,
    Vector,
    /// A plugin's [`Manifold`], by its registered name.
    Custom(&'static str),
}

impl serde::Serialize for VariableKind {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(self.name())
    }
}

impl VariableKind {
    pub const fn name(self) -> &'static str {
        match self {
            Self::Rot3 => "rot3",
            Self::Pose2 => "pose2",
            Self::Pose3 => "pose3",
            Self::Point2 => "point2",
            Self::Point3 => "point3",
            Self::Vector => "vector",
            Self::Custom(name) => name,
        }
    }

    /// Central-difference step for the Jacobian checker, per unit of tangent coordinate.
    /// Rotational coordinates are radians (curvature of order one); translational ones are
    /// scaled by the magnitude of the value in [`crate::jacobian_check`].
    pub fn default_step(self) -> f64 {
        match self {
            Self::Rot3 | Self::Pose2 | Self::Pose3 => 1e-5,
            Self::Point2 | Self::Point3 | Self::Vector | Self::Custom(_) => 1e-5,
        }
    }
}

impl std::fmt::Display for VariableKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// A variable type that can live in [`crate::Values`].
pub trait Variable: Clone + std::fmt::Debug + Send + Sync + 'static {
    const KIND: VariableKind;
    /// Tangent dimension.
    fn dim(&self) -> usize;
    /// `x ⊕ δ`, `δ.len() == self.dim()`.
    fn retract(&self, delta: &[f64]) -> Self;
    /// `local(x, y)` written into `out` (`out.len() == self.dim()`).
    fn local(&self, other: &Self, out: &mut [f64]);
    fn from_value(v: &Value) -> Option<&Self>;
    fn into_value(self) -> Value;
}

/// `from_value` and `into_value` of a type stored as `Value::$variant`.
macro_rules! stored_as {
    ($variant:ident) => {
        fn from_value(v: &Value) -> Option<&Self> {
            match v {
                Value::$variant(x) => Some(x),
                _ => None,
            }
        }
        fn into_value(self) -> Value {
            Value::$variant(self)
        }
    };
}

/// A Lie group with a `$dim`-vector tangent: `x ⊕ δ` and `local` are the type's own
/// (right perturbation `x · Exp(δ)`).
macro_rules! lie_variable {
    ($ty:ident, $dim:literal, $tangent:ident) => {
        impl Variable for $ty {
            const KIND: VariableKind = VariableKind::$ty;
            fn dim(&self) -> usize {
                $dim
            }
            fn retract(&self, d: &[f64]) -> Self {
                $ty::retract(self, &$tangent::from_column_slice(d))
            }
            fn local(&self, other: &Self, out: &mut [f64]) {
                out.copy_from_slice($ty::local(self, other).as_slice());
            }
            stored_as!($ty);
        }
    };
}

lie_variable!(Rot3, 3, Vector3);
lie_variable!(Pose3, 6, Vector6);
lie_variable!(Pose2, 3, Vector3);

macro_rules! additive_variable {
    ($ty:ty, $variant:ident, $kind:ident) => {
        impl Variable for $ty {
            const KIND: VariableKind = VariableKind::$kind;
            fn dim(&self) -> usize {
                self.len()
            }
            fn retract(&self, d: &[f64]) -> Self {
                let mut x = self.clone();
                for (xi, di) in x.iter_mut().zip(d) {
                    *xi += di;
                }
                x
            }
            fn local(&self, other: &Self, out: &mut [f64]) {
                for ((o, a), b) in out.iter_mut().zip(self.iter()).zip(other.iter()) {
                    *o = b - a;
                }
            }
            stored_as!($variant);
        }
    };
}

additive_variable!(Point2, Point2, Point2);
additive_variable!(Point3, Point3, Point3);
additive_variable!(DVector<f64>, Vector, Vector);
