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
pub use window::{FixedLagSmoother, StepReport};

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

fn invalid(e: fg_core::FieldError) -> BuildError {
    e.in_section("config")
}

fn build_gn(v: &serde_json::Value) -> Result<Box<dyn Optimizer>, BuildError> {
    let s: GaussNewtonSettings = deserialize_section("config", v)?;
    s.stopping.validate().map_err(invalid)?;
    Ok(Box::new(GaussNewton::new(s)))
}

fn build_lm(v: &serde_json::Value) -> Result<Box<dyn Optimizer>, BuildError> {
    let s: LevenbergMarquardtSettings = deserialize_section("config", v)?;
    s.validate().map_err(invalid)?;
    Ok(Box::new(LevenbergMarquardt::new(s)))
}

fn build_constrained(v: &serde_json::Value) -> Result<Box<dyn Optimizer>, BuildError> {
    let s: ConstrainedSettings = deserialize_section("config", v)?;
    s.validate().map_err(invalid)?;
    Ok(Box::new(Constrained::new(s)))
}

fn build_gnc(v: &serde_json::Value) -> Result<Box<dyn Optimizer>, BuildError> {
    let s: GncSettings = deserialize_section("config", v)?;
    s.validate().map_err(invalid)?;
    Ok(Box::new(Gnc::new(s)))
}

fn to_json<T: serde::Serialize + Default>() -> serde_json::Value {
    serde_json::to_value(T::default()).unwrap_or(serde_json::Value::Null)
}

inventory::submit! {
    SolverPlugin {
        name: "gauss-newton",
        description: "Gauss-Newton on sparse Cholesky (AMD order, symbolic reuse); stops when a step raises the cost",
        config_fields: <GaussNewtonSettings as fg_core::Schema>::fields,
        default_config: to_json::<GaussNewtonSettings>,
        build: build_gn,
    }
}

inventory::submit! {
    SolverPlugin {
        name: "levenberg-marquardt",
        description: "Levenberg-Marquardt trust region: GTSAM's scheme by default (lambda I, times or divided by 10); Nielsen update and Marquardt scaling as options",
        config_fields: <LevenbergMarquardtSettings as fg_core::Schema>::fields,
        default_config: to_json::<LevenbergMarquardtSettings>,
        build: build_lm,
    }
}

inventory::submit! {
    SolverPlugin {
        name: "gnc",
        description: "Graduated non-convexity (Geman-McClure or truncated least squares, as GTSAM's GncOptimizer) over Levenberg-Marquardt: outliers lose their weight",
        config_fields: <GncSettings as fg_core::Schema>::fields,
        default_config: to_json::<GncSettings>,
        build: build_gnc,
    }
}

inventory::submit! {
    SolverPlugin {
        name: "constrained",
        description: "SQP on Clarabel: Gauss-Newton QP with linearised constraint plugins and a second-order-cone trust region",
        config_fields: <ConstrainedSettings as fg_core::Schema>::fields,
        default_config: to_json::<ConstrainedSettings>,
        build: build_constrained,
    }
}

/// All registered constraint kinds.
pub fn constraint_plugins() -> Vec<&'static ConstraintPlugin> {
    ConstraintPlugin::all()
}

/// Call once from a binary so the linker keeps this crate's registrations.
#[inline(never)]
pub fn link() {
    std::hint::black_box(solver_plugins as fn() -> _);
}
