//! Stopping rules shared by the solvers.

use fg_core::{FieldError, Schema};
use serde::{Deserialize, Serialize};

use crate::linear::Factorization;
use crate::report::Termination;

/// Termination settings (GTSAM's defaults where it has them).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, Schema)]
#[serde(default, deny_unknown_fields)]
pub struct Stopping {
    /// Iteration limit.
    pub max_iterations: usize,
    /// Stop when `(F_prev − F)/F_prev` falls below this.
    pub relative_tolerance: f64,
    /// Stop when `F_prev − F` (or `F` itself) falls below this.
    pub absolute_tolerance: f64,
    /// Stop when `‖δ‖₂` falls below this (tangent units).
    pub step_tolerance: f64,
    /// Stop when `max |g_i|` falls below this.
    pub gradient_tolerance: f64,
    /// A Cholesky pivot of the unit-diagonal-scaled normal equations below this marks an
    /// undetermined direction (rank deficiency).
    pub rank_tolerance: f64,
    /// Sparse Cholesky variant.
    #[schema(ty = "\"auto\" | \"supernodal\" | \"simplicial\"")]
    pub factorization: Factorization,
}

impl Default for Stopping {
    fn default() -> Self {
        Self {
            max_iterations: 100,
            relative_tolerance: 1e-5,
            absolute_tolerance: 1e-5,
            step_tolerance: 1e-12,
            gradient_tolerance: 0.0,
            rank_tolerance: 1e-12,
            factorization: Factorization::Auto,
        }
    }
}

impl Stopping {
    pub fn validate(&self) -> Result<(), FieldError> {
        fg_core::check_fields!(self, FieldError::non_negative: relative_tolerance,
            absolute_tolerance, step_tolerance, gradient_tolerance, rank_tolerance);
        if self.max_iterations == 0 {
            return Err(FieldError::new("max_iterations", "must be at least 1"));
        }
        Ok(())
    }

    /// The stopping rule met by an accepted step from `prev` to `cost` with step norm `step`.
    pub fn converged(&self, prev: f64, cost: f64, step: f64) -> Option<Termination> {
        if cost <= self.absolute_tolerance {
            return Some(Termination::ZeroCost);
        }
        let dec = prev - cost;
        if dec.abs() < self.absolute_tolerance {
            return Some(Termination::AbsoluteDecrease);
        }
        if dec.abs() < self.relative_tolerance * prev {
            return Some(Termination::RelativeDecrease);
        }
        if step < self.step_tolerance {
            return Some(Termination::StepSize);
        }
        None
    }
}
