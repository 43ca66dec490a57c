//! One interface for the fixed-lag smoothers: the batch one ([`FixedLagSmoother`], re-solved
//! by an optimizer at every step) and the incremental one ([`IncrementalSmoother`], which keeps
//! the window factorised). The estimator and `bench-window` use them through it.

use std::time::Instant;

use fg_core::{Factor, Key, Value, Values};
use nalgebra::DMatrix;

use crate::error::SolveError;
use crate::incremental::IncrementalSmoother;
use crate::marginals::Marginals;
use crate::report::{PhaseTimes, Termination};
use crate::window::FixedLagSmoother;

/// What one [`Smoother::update`] (or its advance or solve) did.
#[derive(Clone, Debug, Default)]
pub struct UpdateSummary {
    /// Wall time of the call (of an update: insert, marginalise and solve).
    pub seconds: f64,
    /// Solver iterations (batch) or solves (incremental).
    pub iterations: usize,
    /// The batch solver's time per phase (zero for the incremental smoother).
    pub times: PhaseTimes,
    /// Variables relinearised and block columns refactorised (incremental; zero for batch).
    pub relinearized: usize,
    pub refactored: usize,
    /// Steps whose variables were marginalised into a prior on the window (not counted: steps
    /// dropped, by the batch window without `marginalize` or the incremental smoother's last).
    pub marginalized: usize,
    /// The solve's last step raised the cost and was undone (batch: the solver ended on
    /// [`Termination::CostIncreased`], as Gauss-Newton does; incremental: with
    /// `reject_cost_increase`).
    pub rejected: bool,
}

impl UpdateSummary {
    /// `self` followed by `next`: counts and times added.
    fn then(mut self, next: UpdateSummary) -> UpdateSummary {
        self.seconds += next.seconds;
        self.iterations += next.iterations;
        self.times += &next.times;
        self.relinearized += next.relinearized;
        self.refactored += next.refactored;
        self.marginalized += next.marginalized;
        self.rejected |= next.rejected;
        self
    }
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
    fn advance(&mut self, newest: usize) -> Result<UpdateSummary, SolveError>;
    /// Solves the window (the incremental smoother only when something was inserted since
    /// its last solve). On failure, or a non-finite estimate, the values stay as they were
    /// and the error is returned.
    fn solve(&mut self) -> Result<UpdateSummary, SolveError>;
    /// Inserts a step after the newest (step 0 first), advances to it and solves.
    fn update(
        &mut self,
        values: Vec<(Key, Value)>,
        factors: Vec<Box<dyn Factor>>,
    ) -> Result<UpdateSummary, SolveError> {
        let start = Instant::now();
        let step = match self.newest() {
            None => 0,
            Some(s) if s < usize::MAX - 1 => s + 1,
            Some(_) => {
                return Err(SolveError::Linear(
                    "step usize::MAX is reserved for variables that never leave".into(),
                ))
            }
        };
        self.insert(step, values, factors)?;
        let moved = self.advance(step)?;
        let summary = moved.then(self.solve()?);
        Ok(UpdateSummary {
            seconds: start.elapsed().as_secs_f64(),
            ..summary
        })
    }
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
    fn advance(&mut self, newest: usize) -> Result<UpdateSummary, SolveError> {
        let start = Instant::now();
        let m = FixedLagSmoother::advance(self, newest)?;
        Ok(UpdateSummary {
            seconds: start.elapsed().as_secs_f64(),
            marginalized: m.len(),
            ..UpdateSummary::default()
        })
    }
    fn solve(&mut self) -> Result<UpdateSummary, SolveError> {
        if self.graph.is_empty() {
            return Ok(UpdateSummary::default());
        }
        let backup = self.values.clone();
        let res = match FixedLagSmoother::solve(self) {
            Ok(r) if self.values.iter().all(|(_, v)| v.is_finite()) => Ok(UpdateSummary {
                seconds: r.solve_seconds,
                iterations: r.iterations,
                times: r.times,
                rejected: r.termination == Termination::CostIncreased,
                ..UpdateSummary::default()
            }),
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
        IncrementalSmoother::insert(self, step, values, factors)
    }
    fn advance(&mut self, newest: usize) -> Result<UpdateSummary, SolveError> {
        let r = IncrementalSmoother::advance(self, newest)?;
        Ok(UpdateSummary {
            seconds: r.seconds,
            iterations: r.iterations,
            relinearized: r.relinearized,
            refactored: r.refactored,
            marginalized: r.marginalized.len(),
            rejected: r.rejected,
            ..UpdateSummary::default()
        })
    }
    fn solve(&mut self) -> Result<UpdateSummary, SolveError> {
        match (self.changed, IncrementalSmoother::newest(self)) {
            (true, Some(k)) => Smoother::advance(self, k),
            _ => Ok(UpdateSummary::default()),
        }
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
