//! fg-core: the foundation of the factor-graph framework.
//!
//! - [`manifold`]: variables ([`Rot3`], [`Pose3`], [`Pose2`], points, vectors, and plugins'
//!   [`Manifold`] types) with their retractions and charts;
//! - [`key`]: variable names (`x2:15`, `l7`, plain integers);
//! - [`values`]: the estimate, with typed access;
//! - [`factor`]: the object-safe [`Factor`] trait, linearisation into caller buffers;
//! - [`noise`] and [`robust`]: noise models and robust kernels;
//! - [`graph`]: the factor graph, its cost and structure, versioned JSON;
//! - [`typed`]: typed measurement models and the container that makes them factors;
//! - [`registry`]: plugin registries on `inventory`; [`builder`]: a kind configured once,
//!   then a factor per measurement;
//! - [`jacobian_check`]: the public Jacobian checker;
//! - [`random`] (and [`strategies`] with the `proptest` feature): random test inputs.

// The derive macros name `::fg_core`, also inside this crate.
extern crate self as fg_core;

#[cfg(feature = "autodiff")]
pub mod autodiff;
pub mod builder;
pub mod factor;
pub mod graph;
pub mod jacobian_check;
pub mod key;
mod key_index;
pub mod manifold;
pub mod noise;
pub mod random;
pub mod registry;
pub mod robust;
#[cfg(feature = "proptest")]
pub mod strategies;
pub mod text;
pub mod typed;
pub mod values;

pub use builder::{FactorBuilder, Measured, Reading};
pub use factor::{Factor, FactorError, FactorResult};
pub use fg_derive::{model, Schema};
pub use graph::{FactorGraph, FactorId, GraphError};
pub use jacobian_check::{check_jacobians, CheckOptions, JacobianReport};
pub use key::Key;
pub use key_index::KeyIndex;
pub use manifold::{
    CustomValue, Manifold, Point2, Point3, Pose2, Pose3, PoseChart, Rot3, Variable, VariableKind,
};
pub use noise::{NoiseError, NoiseModel, NoiseSpec};
pub use registry::{
    BuildError, Capabilities, FactorKind, FactorPlugin, FieldDoc, FieldError, Plugin,
    RegistryError, Schema,
};
pub use robust::RobustKernel;
pub use typed::{Inputs, Jacobians, JacobiansOut, Model, NoConfig, Typed};
pub use values::{KeyMap, Value, Values, ValuesError};

#[doc(hidden)]
pub use inventory;
#[doc(hidden)]
pub use nalgebra;
#[doc(hidden)]
pub use serde_json;
