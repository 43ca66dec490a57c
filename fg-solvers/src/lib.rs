//! fg-solvers: nonlinear least squares on sparse faer factorisations, behind one
//! [`Optimizer`] trait and registered as plugins (`gauss-newton`, `levenberg-marquardt`,
//! `constrained`), with constraint plugins (`planar`, `box`, `max_range`).
//!
//! - [`structure`]: variables, AMD order, sparsity and scatter positions (once per pattern);
//! - [`linear`]: sparse Cholesky with symbolic reuse;
//! - [`system`]: linearisation, normal equations, scaling, damping, step;
//! - [`gauss_newton`], [`levenberg_marquardt`]: the methods; [`report`]: what they return;
//! - [`marginals`]: marginal covariances from the factorisation;
//! - [`marginalization`]: Schur-complement marginalisation for sliding windows;
//! - [`constrained`]: SQP on Clarabel with constraint plugins;
//! - [`window`]: a fixed-lag smoother (sliding window) with marginalisation;
//! - [`incremental`]: the same window kept factorised between updates, relinearising only
//!   the variables that moved.

pub mod constrained;
pub mod error;
pub mod gauss_newton;
pub mod gnc;
pub mod incremental;
pub mod levenberg_marquardt;
pub mod linear;
pub mod marginalization;
pub mod marginals;
pub mod report;
pub mod settings;
pub mod smoother;
pub mod structure;
pub mod system;
pub mod window;

use fg_core::registry::{deserialize_section, BuildError, RegistryError};
use fg_core::{FactorGraph, Values};

pub use constrained::{Constrained, ConstrainedSettings, Constraint, ConstraintPlugin};
pub use error::{SolveError, Unconstrained};
pub use gauss_newton::{GaussNewton, GaussNewtonSettings};
pub use gnc::{Gnc, GncLoss, GncSettings};
pub use incremental::{IncrementalReport, IncrementalSettings, IncrementalSmoother};
pub use levenberg_marquardt::{LevenbergMarquardt, LevenbergMarquardtSettings};
pub use marginalization::{marginalize, Marginalized};
pub use marginals::Marginals;
pub use report::{Report, Termination};
pub use smoother::{Covariances, Smoother, UpdateSummary};
pub use window::FixedLagSmoother;

/// A nonlinear least-squares method. `optimize` updates `values` in place and keeps what it
/// can reuse (the symbolic factorisation) for the next call on a graph of the same pattern.
pub trait Optimizer: Send {
    fn name(&self) -> &'static str;
    fn optimize(&mut self, graph: &FactorGraph, values: &mut Values) -> Result<Report, SolveError>;
}

/// Builds a solver from its configuration.
pub type SolverBuildFn = fn(&serde_json::Value) -> Result<Box<dyn Optimizer>, BuildError>;

fg_core::plugin_category!(
    /// A registered solver.
    SolverPlugin,
    "solver",
    SolverBuildFn
);

/// All registered solvers.
pub fn solver_plugins() -> Vec<&'static SolverPlugin> {
    SolverPlugin::all()
}

/// Builds the solver registered under `name` from a (possibly partial) configuration.
pub fn build_solver(
    name: &str,
    config: &serde_json::Value,
) -> Result<Box<dyn Optimizer>, BuildError> {
    (SolverPlugin::find(name)?.build)(config)
}

/// The solver registered under `name`.
pub fn solver_plugin(name: &str) -> Result<&'static SolverPlugin, RegistryError> {
    SolverPlugin::find(name)
}

/// A solver type that registers itself: its settings (with their schema and defaults), its
/// check of them, and its constructor; [`register_solver!`] submits the registry entry.
pub trait SolverKind: Optimizer + Sized + 'static {
    const NAME: &'static str;
    const DESCRIPTION: &'static str;
    type Settings: serde::Serialize + serde::de::DeserializeOwned + Default + fg_core::Schema;
    fn check(settings: &Self::Settings) -> Result<(), fg_core::FieldError>;
    fn new(settings: Self::Settings) -> Self;
}

fn build_kind<K: SolverKind>(v: &serde_json::Value) -> Result<Box<dyn Optimizer>, BuildError> {
    let s: K::Settings = deserialize_section("config", v)?;
    K::check(&s).map_err(|e| e.in_section("config"))?;
    Ok(Box::new(K::new(s)))
}

fn default_config_kind<K: SolverKind>() -> serde_json::Value {
    serde_json::to_value(K::Settings::default()).unwrap_or(serde_json::Value::Null)
}

impl SolverPlugin {
    /// The registry entry of a [`SolverKind`].
    pub const fn of<K: SolverKind>() -> Self {
        Self {
            name: K::NAME,
            description: K::DESCRIPTION,
            config_fields: <K::Settings as fg_core::Schema>::fields,
            default_config: default_config_kind::<K>,
            build: build_kind::<K>,
        }
    }
}

/// Registers a [`SolverKind`]: `fg_solvers::register_solver!(GaussNewton);`.
#[macro_export]
macro_rules! register_solver {
    ($ty:ty) => {
        $crate::__inventory::submit! { $crate::SolverPlugin::of::<$ty>() }
    };
}

#[doc(hidden)]
pub use fg_core::inventory as __inventory;

macro_rules! solver_kind {
    ($ty:ty, $settings:ty, $name:literal, $description:literal, $check:expr) => {
        impl SolverKind for $ty {
            const NAME: &'static str = $name;
            const DESCRIPTION: &'static str = $description;
            type Settings = $settings;
            fn check(s: &$settings) -> Result<(), fg_core::FieldError> {
                $check(s)
            }
            fn new(s: $settings) -> Self {
                <$ty>::new(s)
            }
        }
        register_solver!($ty);
    };
}

solver_kind!(
    GaussNewton,
    GaussNewtonSettings,
    "gauss-newton",
    "Gauss-Newton on sparse Cholesky (AMD order, symbolic reuse); stops when a step raises the cost",
    |s: &GaussNewtonSettings| s.stopping.validate()
);
solver_kind!(
    LevenbergMarquardt,
    LevenbergMarquardtSettings,
    "levenberg-marquardt",
    "Levenberg-Marquardt trust region: GTSAM's scheme by default (lambda I, times or divided by 10); Nielsen update and Marquardt scaling as options",
    LevenbergMarquardtSettings::validate
);
solver_kind!(
    Gnc,
    GncSettings,
    "gnc",
    "Graduated non-convexity (Geman-McClure or truncated least squares, as GTSAM's GncOptimizer) over Levenberg-Marquardt: outliers lose their weight",
    GncSettings::validate
);
solver_kind!(
    Constrained,
    ConstrainedSettings,
    "constrained",
    "SQP on Clarabel: Gauss-Newton QP with linearised constraint plugins and a second-order-cone trust region",
    ConstrainedSettings::validate
);

/// All registered constraint kinds.
pub fn constraint_plugins() -> Vec<&'static ConstraintPlugin> {
    ConstraintPlugin::all()
}

/// Call once from a binary so the linker keeps this crate's registrations.
#[inline(never)]
pub fn link() {
    std::hint::black_box(solver_plugins as fn() -> _);
}
