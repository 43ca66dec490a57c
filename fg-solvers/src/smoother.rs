//! One interface for the fixed-lag smoothers: the batch one ([`FixedLagSmoother`], re-solved
//! by an optimizer at every step) and the incremental one ([`IncrementalSmoother`], which keeps
//! the window factorised). The estimator and `bench-window` use them through it.

use fg_core::{Factor, Key, Value, Values};
use nalgebra::DMatrix;

use crate::error::SolveError;
use crate::incremental::IncrementalSmoother;
use crate::marginals::Marginals;
use crate::report::PhaseTimes;
use crate::window::FixedLagSmoother;

/// What one [`Smoother::update`] did.
#[derive(Clone, Debug, Default)]
pub struct UpdateSummary {
    /// Wall time of the whole update (insert, marginalise, solve).
    pub seconds: f64,
    /// Solver iterations (batch) or solves (incremental).
    pub iterations: usize,
    /// The batch solver's time per phase (zero for the incremental smoother).
    pub times: PhaseTimes,
    /// Variables relinearised and block columns refactorised (incremental; zero for batch).
    pub relinearized: usize,
    pub refactored: usize,
}

/// Marginal covariances of a solved window, for [`Smoother::joint_covariance`]: a fresh
/// factorisation of the batch window, or nothing for the incremental smoother (its own factor
/// answers).
pub enum Covariances {
    Batch(Box<Marginals>),
    Own,
}

/// A sliding window of steps: variables are inserted with the step they belong to, the
/// window advances to a newest step (marginalising what leaves) and is solved.
pub trait Smoother: Send {
    /// Window length in steps.
    fn lag(&self) -> usize;
    /// The newest step inserted.
    fn newest(&self) -> Option<usize>;
    /// The oldest step the window keeps when `newest` is the newest: `newest + 1 − lag`.
    fn first_kept(&self, newest: usize) -> usize {
        newest.saturating_add(1).saturating_sub(self.lag())
    }
    /// The estimate of the window's variables.
    fn values(&self) -> &Values;
    /// Adds variables of `step` with their initial values and factors on the window's
    /// variables.
    fn insert(
        &mut self,
        step: usize,
        values: Vec<(Key, Value)>,
        factors: Vec<Box<dyn Factor>>,
    ) -> Result<(), SolveError>;
    /// Moves the window to `newest`, marginalising the steps that leave (the incremental
    /// smoother also solves in the same pass).
    fn advance(&mut self, newest: usize) -> Result<(), SolveError>;
    /// Solves the window (the incremental smoother only when something was inserted since
    /// its last solve). On failure, or a non-finite estimate, the values stay as they were
    /// and the error is returned.
    fn solve(&mut self) -> Result<(), SolveError>;
    /// Inserts a step after the newest, advances to it and solves.
    fn update(
        &mut self,
        values: Vec<(Key, Value)>,
        factors: Vec<Box<dyn Factor>>,
    ) -> Result<UpdateSummary, SolveError>;
    /// The covariances of the window as last solved.
    fn covariances(&self) -> Result<Covariances, SolveError>;
    /// The joint covariance of `keys` (canonical right-perturbation tangent) from `c`, which
    /// [`Smoother::covariances`] of this smoother gave.
    fn joint_covariance(
        &self,
        c: &mut Covariances,
        keys: &[Key],
    ) -> Result<DMatrix<f64>, SolveError>;
}

impl Smoother for FixedLagSmoother {
    fn lag(&self) -> usize {
        self.lag
    }
    fn newest(&self) -> Option<usize> {
        FixedLagSmoother::newest(self)
    }
    fn values(&self) -> &Values {
        &self.values
    }
    fn insert(
        &mut self,
        step: usize,
        values: Vec<(Key, Value)>,
        factors: Vec<Box<dyn Factor>>,
    ) -> Result<(), SolveError> {
        FixedLagSmoother::insert(self, step, values, factors)
    }
    fn advance(&mut self, newest: usize) -> Result<(), SolveError> {
        FixedLagSmoother::advance(self, newest).map(|_| ())
    }
    fn solve(&mut self) -> Result<(), SolveError> {
        if self.graph.is_empty() {
            return Ok(());
        }
        let backup = self.values.clone();
        let res = match FixedLagSmoother::solve(self) {
            Ok(_) if self.values.iter().all(|(_, v)| v.is_finite()) => Ok(()),
            Ok(_) => Err(SolveError::Linear(
                "the solve gave a non-finite estimate".into(),
            )),
            Err(e) => Err(e),
        };
        if res.is_err() {
            self.values = backup;
        }
        res
    }
    fn update(
        &mut self,
        values: Vec<(Key, Value)>,
        factors: Vec<Box<dyn Factor>>,
    ) -> Result<UpdateSummary, SolveError> {
        let r = FixedLagSmoother::update(self, values, factors)?;
        Ok(UpdateSummary {
            seconds: r.seconds,
            iterations: r.solve.iterations,
            times: r.solve.times,
            ..UpdateSummary::default()
        })
    }
    fn covariances(&self) -> Result<Covariances, SolveError> {
        Marginals::new(&self.graph, &self.values).map(|m| Covariances::Batch(Box::new(m)))
    }
    fn joint_covariance(
        &self,
        c: &mut Covariances,
        keys: &[Key],
    ) -> Result<DMatrix<f64>, SolveError> {
        match c {
            Covariances::Batch(m) => m.joint_covariance(keys),
            Covariances::Own => Err(SolveError::Linear(
                "the batch window's covariances need its marginals".into(),
            )),
        }
    }
}

impl Smoother for IncrementalSmoother {
    fn lag(&self) -> usize {
        self.lag
    }
    fn newest(&self) -> Option<usize> {
        IncrementalSmoother::newest(self)
    }
    fn values(&self) -> &Values {
        IncrementalSmoother::values(self)
    }
    fn insert(
        &mut self,
        step: usize,
        values: Vec<(Key, Value)>,
        factors: Vec<Box<dyn Factor>>,
    ) -> Result<(), SolveError> {
        self.changed = true;
        IncrementalSmoother::insert(self, step, values, factors)
    }
    fn advance(&mut self, newest: usize) -> Result<(), SolveError> {
        let r = IncrementalSmoother::advance(self, newest).map(|_| ());
        self.changed = r.is_err();
        r
    }
    fn solve(&mut self) -> Result<(), SolveError> {
        match (self.changed, IncrementalSmoother::newest(self)) {
            (true, Some(k)) => Smoother::advance(self, k),
            _ => Ok(()),
        }
    }
    fn update(
        &mut self,
        values: Vec<(Key, Value)>,
        factors: Vec<Box<dyn Factor>>,
    ) -> Result<UpdateSummary, SolveError> {
        let r = IncrementalSmoother::update(self, values, factors)?;
        self.changed = false;
        Ok(UpdateSummary {
            seconds: r.seconds,
            iterations: r.iterations,
            relinearized: r.relinearized,
            refactored: r.refactored,
            ..UpdateSummary::default()
        })
    }
    fn covariances(&self) -> Result<Covariances, SolveError> {
        Ok(Covariances::Own)
    }
    fn joint_covariance(
        &self,
        _: &mut Covariances,
        keys: &[Key],
    ) -> Result<DMatrix<f64>, SolveError> {
        IncrementalSmoother::joint_covariance(self, keys)
    }
}
