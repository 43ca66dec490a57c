//! Levenberg-Marquardt as a trust-region method: each trial solves `(H + λD)δ = −g`
//! (`D = diag(H)` clamped, Marquardt's scaling, or `I`), and the gain ratio
//! `ρ = (F(x) − F(x ⊕ δ)) / (L(0) − L(δ))` accepts (`ρ > min_gain_ratio`) or rejects the step;
//! a rejected trial whose cost change is below `relative_tolerance · F` ends the run.
//! λ follows Nielsen's rule: on acceptance `λ ← λ max(1/3, 1 − (2ρ − 1)³)`, `ν ← 2`; on
//! rejection `λ ← λν`, `ν ← 2ν`. The `fixed` update multiplies or divides λ by
//! `lambda_factor` on acceptance or rejection. The defaults are GTSAM's: isotropic damping
//! and the fixed update, which reproduce its iterates on the benchmark pose graphs.

use std::time::Instant;

use fg_core::{FactorGraph, Values};
use fg_core::{FieldError, Schema};
use serde::{Deserialize, Serialize};

use crate::error::SolveError;
use crate::gauss_newton::{anchored, factorize_checked, Run};
use crate::report::{Iteration, PhaseTimes, Report, Termination};
use crate::settings::Stopping;
use crate::system::{norm, Damping, LinearSystem};
use crate::Optimizer;

/// How λ changes between trials.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LambdaUpdate {
    Nielsen,
    #[default]
    Fixed,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, Schema)]
#[serde(default, deny_unknown_fields)]
pub struct LevenbergMarquardtSettings {
    #[serde(flatten)]
    pub stopping: Stopping,
    /// Initial damping.
    pub lambda_initial: f64,
    /// Factor of the fixed lambda update.
    pub lambda_factor: f64,
    /// Smallest damping.
    pub lambda_min: f64,
    /// Stop when damping exceeds this.
    pub lambda_max: f64,
    /// Gain-ratio (Nielsen) or fixed-factor (GTSAM) lambda update.
    #[schema(ty = "\"nielsen\" | \"fixed\"")]
    pub lambda_update: LambdaUpdate,
    /// H + lambda diag(H) (Marquardt) or H + lambda I (GTSAM's default).
    #[schema(ty = "\"marquardt\" | \"isotropic\"")]
    pub damping: Damping,
    /// Clamp of diag(H) in Marquardt damping.
    pub min_diagonal: f64,
    /// Clamp of diag(H) in Marquardt damping.
    pub max_diagonal: f64,
    /// A trial is accepted when its gain ratio exceeds this (GTSAM's `minModelFidelity`).
    pub min_gain_ratio: f64,
    /// Factorise the undamped system once at the start and fail on undetermined directions.
    pub rank_check: bool,
}

impl Default for LevenbergMarquardtSettings {
    fn default() -> Self {
        Self {
            stopping: Stopping::default(),
            lambda_initial: 1e-5,
            lambda_factor: 10.0,
            lambda_min: 1e-12,
            lambda_max: 1e10,
            lambda_update: LambdaUpdate::Fixed,
            damping: Damping::Isotropic,
            min_diagonal: 1e-6,
            max_diagonal: 1e32,
            min_gain_ratio: 1e-3,
            rank_check: true,
        }
    }
}

impl LevenbergMarquardtSettings {
    pub fn validate(&self) -> Result<(), FieldError> {
        self.stopping.validate()?;
        let pos = FieldError::positive;
        pos("lambda_initial", self.lambda_initial)?;
        pos("lambda_max", self.lambda_max)?;
        pos("min_diagonal", self.min_diagonal)?;
        pos("max_diagonal", self.max_diagonal)?;
        if !(self.lambda_factor.is_finite() && self.lambda_factor > 1.0) {
            return Err(FieldError::new(
                "lambda_factor",
                format!("must be greater than 1, got {}", self.lambda_factor),
            ));
        }
        FieldError::fraction("min_gain_ratio", self.min_gain_ratio)?;
        if !(self.lambda_min >= 0.0 && self.lambda_min <= self.lambda_initial) {
            return Err(FieldError::new(
                "lambda_min",
                format!("must be in [0, lambda_initial], got {}", self.lambda_min),
            ));
        }
        Ok(())
    }
}

pub struct LevenbergMarquardt {
    pub settings: LevenbergMarquardtSettings,
    cache: Option<LinearSystem>,
}

impl LevenbergMarquardt {
    pub fn new(settings: LevenbergMarquardtSettings) -> Self {
        Self {
            settings,
            cache: None,
        }
    }
}

impl Optimizer for LevenbergMarquardt {
    fn name(&self) -> &'static str {
        "levenberg-marquardt"
    }

    fn optimize(&mut self, graph: &FactorGraph, values: &mut Values) -> Result<Report, SolveError> {
        let cfg = &self.settings;
        let st = &cfg.stopping;
        let mut run = Run::start();
        let (mut sys, mut cost) =
            run.linearize(graph, values, self.cache.take(), st.factorization)?;
        let warnings = match cfg.rank_check {
            true => rank_warning(&mut sys, graph, st.rank_tolerance, &mut run.times)?,
            false => Vec::new(),
        };
        let mut delta = vec![0.0; sys.structure.n_scalar()];
        let mut candidate = values.clone();
        let mut schedule = Schedule::new(cfg);
        let mut termination = Termination::MaxIterations;
        let mut stale = false;
        'outer: for it in 1..=st.max_iterations {
            let it_start = Instant::now();
            if stale {
                let t = Instant::now();
                sys.linearize(graph, values)?;
                run.times.linearize += t.elapsed().as_secs_f64();
            }
            let gmax = sys.gradient_max();
            if gmax <= st.gradient_tolerance {
                termination = Termination::Gradient;
                break;
            }
            let mut solves = 0;
            loop {
                let mut trial = Trial {
                    sys: &mut sys,
                    graph,
                    values,
                    candidate: &mut candidate,
                    delta: &mut delta,
                    times: &mut run.times,
                };
                let outcome = trial.run(cfg, schedule.lambda, cost, &mut solves)?;
                let record = |cost, step_norm, lambda, gain_ratio: Option<f64>| Iteration {
                    iteration: it,
                    cost,
                    gradient_max: gmax,
                    step_norm,
                    lambda,
                    gain_ratio,
                    accepted: gain_ratio.is_some(),
                    linear_solves: solves,
                    seconds: it_start.elapsed().as_secs_f64(),
                };
                match outcome {
                    Outcome::Accepted {
                        cost: new_cost,
                        rho,
                    } => {
                        let step = norm(&delta);
                        run.history
                            .push(record(new_cost, step, schedule.lambda, Some(rho)));
                        schedule.accept(rho);
                        std::mem::swap(values, &mut candidate);
                        let prev = std::mem::replace(&mut cost, new_cost);
                        stale = true;
                        if let Some(term) = st.converged(prev, cost, step) {
                            termination = term;
                            break 'outer;
                        }
                        break;
                    }
                    Outcome::Negligible => {
                        run.history
                            .push(record(cost, norm(&delta), schedule.lambda, None));
                        termination = Termination::RelativeDecrease;
                        break 'outer;
                    }
                    Outcome::Rejected => {
                        if schedule.reject() {
                            run.history.push(record(cost, 0.0, schedule.lambda, None));
                            termination = Termination::LambdaMax;
                            break 'outer;
                        }
                    }
                }
            }
        }
        let mut report = run.finish("levenberg-marquardt", &sys, cost, termination);
        report.warnings = warnings;
        self.cache = Some(sys);
        Ok(report)
    }
}

/// The rank check of the undamped system: an undetermined direction is an error unless the
/// graph is anchored, where it is left to the damping (a warning).
fn rank_warning(
    sys: &mut LinearSystem,
    graph: &FactorGraph,
    tolerance: f64,
    times: &mut PhaseTimes,
) -> Result<Vec<String>, SolveError> {
    match factorize_checked(sys, graph, tolerance, times) {
        // Damping determines what the undamped equations leave to round-off.
        Err(SolveError::Unconstrained { variables }) if anchored(graph, &variables) => {
            Ok(vec![format!(
                "the undamped normal equations are singular to working precision in \
                 {}: no measurement determines these directions, or they are known to \
                 less than double precision (the far end of a long chain); they stay \
                 where the damped steps take them",
                crate::error::list(&variables)
            )])
        }
        r => r.map(|_| Vec::new()),
    }
}

/// The damping `λ` and, for Nielsen's rule, its growth factor `ν`.
struct Schedule<'a> {
    cfg: &'a LevenbergMarquardtSettings,
    lambda: f64,
    nu: f64,
}

impl<'a> Schedule<'a> {
    fn new(cfg: &'a LevenbergMarquardtSettings) -> Self {
        Self {
            cfg,
            lambda: cfg.lambda_initial,
            nu: 2.0,
        }
    }

    /// After an accepted step of gain ratio `ρ`: Nielsen's
    /// `λ · max(1/3, 1 − (2ρ − 1)³)`, or `λ / factor`; at least `lambda_min`.
    fn accept(&mut self, rho: f64) {
        let cfg = self.cfg;
        self.lambda = match cfg.lambda_update {
            LambdaUpdate::Nielsen => {
                self.lambda * (1.0f64 / 3.0).max(1.0 - (2.0 * rho - 1.0).powi(3))
            }
            LambdaUpdate::Fixed => self.lambda / cfg.lambda_factor,
        }
        .max(cfg.lambda_min);
        self.nu = 2.0;
    }

    /// After a rejected trial: `λ ν`, `ν ← 2ν` (Nielsen) or `λ · factor`; true when `λ` passes
    /// `lambda_max`.
    fn reject(&mut self) -> bool {
        let cfg = self.cfg;
        match cfg.lambda_update {
            LambdaUpdate::Nielsen => {
                self.lambda *= self.nu;
                self.nu *= 2.0;
            }
            LambdaUpdate::Fixed => self.lambda *= cfg.lambda_factor,
        }
        self.lambda > cfg.lambda_max
    }
}

/// What one damped trial step came to.
enum Outcome {
    Accepted {
        cost: f64,
        rho: f64,
    },
    /// Rejected, and its cost change within the relative tolerance: nothing left to gain.
    Negligible,
    Rejected,
}

/// One damped step from `values` into `candidate`.
struct Trial<'a> {
    sys: &'a mut LinearSystem,
    graph: &'a FactorGraph,
    values: &'a Values,
    candidate: &'a mut Values,
    delta: &'a mut Vec<f64>,
    times: &'a mut PhaseTimes,
}

impl Trial<'_> {
    /// Factorises `H + λ D`, solves, retracts and evaluates; accepted when the gain ratio
    /// `ρ = (cost − new cost) / predicted decrease` exceeds `min_gain_ratio`.
    fn run(
        &mut self,
        cfg: &LevenbergMarquardtSettings,
        lambda: f64,
        cost: f64,
        solves: &mut usize,
    ) -> Result<Outcome, SolveError> {
        let t = Instant::now();
        let fact = self
            .sys
            .factorize(lambda, cfg.damping, cfg.min_diagonal, cfg.max_diagonal);
        self.times.factorize += t.elapsed().as_secs_f64();
        if fact.is_err() {
            return Ok(Outcome::Rejected);
        }
        let t = Instant::now();
        self.sys.solve_step(self.delta);
        self.times.solve += t.elapsed().as_secs_f64();
        *solves += 1;
        let predicted = self.sys.predicted_decrease(self.delta, lambda);
        let t = Instant::now();
        self.sys
            .retract_into(self.values, self.delta, self.candidate)?;
        let new_cost = self
            .sys
            .cost(self.graph, self.candidate)
            .ok()
            .filter(|c| c.is_finite());
        self.times.evaluate += t.elapsed().as_secs_f64();
        let Some(new_cost) = new_cost else {
            return Ok(Outcome::Rejected);
        };
        let rho = (cost - new_cost) / predicted;
        if rho > cfg.min_gain_ratio && predicted > 0.0 {
            Ok(Outcome::Accepted {
                cost: new_cost,
                rho,
            })
        } else if (cost - new_cost).abs() < cfg.stopping.relative_tolerance * cost {
            // GTSAM's rule: a rejected trial whose cost change is within the relative
            // tolerance means the model has nothing left to gain.
            Ok(Outcome::Negligible)
        } else {
            Ok(Outcome::Rejected)
        }
    }
}
