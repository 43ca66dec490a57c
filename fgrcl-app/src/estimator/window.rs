//! The estimator's sliding window (`back_end.smoother`): the batch fixed-lag smoother, re-solved
//! by the configured solver at every keyframe, or the incremental one, which keeps the window
//! factorised and relinearises only what moved (`back_end.incremental`).

use fg_core::{Factor, Key, Value, Values};
use fg_solvers::{FixedLagSmoother, IncrementalSmoother, Marginals, SolveError};
use nalgebra::DMatrix;

/// Marginal covariances of the window as last solved: a fresh batch factorisation
/// ([`Marginals`]), or the incremental smoother's own factor (nothing to compute).
pub(crate) enum Covariances {
    Batch(Box<Marginals>),
    Incremental,
}

pub(crate) enum Window {
    Batch(FixedLagSmoother),
    Incremental {
        smoother: Box<IncrementalSmoother>,
        /// Factors or values were added since the last solve.
        changed: bool,
    },
}

impl Window {
    pub fn values(&self) -> &Values {
        match self {
            Window::Batch(b) => &b.values,
            Window::Incremental { smoother, .. } => smoother.values(),
        }
    }

    /// Covariances of the window as last solved (none when the factorisation fails).
    pub fn covariances(&self) -> Option<Covariances> {
        match self {
            Window::Batch(b) => Marginals::new(&b.graph, &b.values)
                .ok()
                .map(|m| Covariances::Batch(Box::new(m))),
            Window::Incremental { .. } => Some(Covariances::Incremental),
        }
    }

    /// The joint covariance of `keys` (canonical right-perturbation tangent).
    pub fn joint_covariance(
        &self,
        c: &mut Covariances,
        keys: &[Key],
    ) -> Result<DMatrix<f64>, SolveError> {
        match (c, self) {
            (Covariances::Batch(m), _) => m.joint_covariance(keys),
            (Covariances::Incremental, Window::Incremental { smoother, .. }) => {
                smoother.joint_covariance(keys)
            }
            (Covariances::Incremental, Window::Batch(_)) => Err(SolveError::Linear(
                "covariances of the incremental smoother asked of the batch window".into(),
            )),
        }
    }

    pub fn lag(&self) -> usize {
        match self {
            Window::Batch(b) => b.lag,
            Window::Incremental { smoother, .. } => smoother.lag,
        }
    }

    /// The oldest keyframe the window keeps when `newest` is the newest.
    pub fn first_kept(&self, newest: usize) -> usize {
        match self {
            Window::Batch(b) => b.first_kept(newest),
            Window::Incremental { smoother, .. } => smoother.first_kept(newest),
        }
    }

    pub fn insert(
        &mut self,
        step: usize,
        values: Vec<(Key, Value)>,
        factors: Vec<Box<dyn Factor>>,
    ) -> Result<(), SolveError> {
        match self {
            Window::Batch(b) => b.insert(step, values, factors),
            Window::Incremental { smoother, changed } => {
                *changed = true;
                smoother.insert(step, values, factors)
            }
        }
    }

    /// Moves the window to keyframe `k`, marginalising what leaves; the incremental smoother
    /// solves in the same pass.
    pub fn advance(&mut self, k: usize) -> Result<(), SolveError> {
        match self {
            Window::Batch(b) => b.advance(k).map(|_| ()),
            Window::Incremental { smoother, changed } => {
                let r = smoother.advance(k).map(|_| ());
                *changed = r.is_err();
                r
            }
        }
    }

    /// Solves the window in place; on failure (or a non-finite result of the batch solver) the
    /// values are left as they were and the error is returned.
    pub fn solve(&mut self) -> Result<(), String> {
        match self {
            Window::Batch(b) => {
                if b.graph.is_empty() {
                    return Ok(());
                }
                let backup = b.values.clone();
                let res = match b.solve() {
                    Ok(_) if b.values.iter().all(|(_, v)| v.is_finite()) => Ok(()),
                    Ok(_) => Err("non-finite estimate".to_string()),
                    Err(e) => Err(e.to_string()),
                };
                if res.is_err() {
                    b.values = backup;
                }
                res
            }
            Window::Incremental { smoother, changed } => {
                if !*changed {
                    return Ok(());
                }
                let Some(k) = smoother.newest() else {
                    return Ok(());
                };
                let r = smoother.advance(k).map(|_| ()).map_err(|e| e.to_string());
                *changed = r.is_err();
                r
            }
        }
    }
}
