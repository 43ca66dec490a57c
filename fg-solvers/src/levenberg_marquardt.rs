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
use crate::gauss_newton::{anchored, factorize_checked, finish_report};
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
        if !(self.min_gain_ratio.is_finite() && (0.0..1.0).contains(&self.min_gain_ratio)) {
            return Err(FieldError::new(
                "min_gain_ratio",
                format!("must be in [0, 1), got {}", self.min_gain_ratio),
            ));
        }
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
        let start = Instant::now();
        let mut times = PhaseTimes::default();
        let (mut sys, mut cost) = LinearSystem::linearized(
            graph,
            values,
            self.cache.take(),
            st.factorization,
            &mut times,
        )?;
        let mut warnings = Vec::new();
        if cfg.rank_check {
            match factorize_checked(&mut sys, graph, st.rank_tolerance, &mut times) {
                // Damping determines what the undamped equations leave to round-off.
                Err(SolveError::Unconstrained { variables }) if anchored(graph, &variables) => {
                    warnings.push(format!(
                        "the undamped normal equations are singular to working precision in \
                         {}: no measurement determines these directions, or they are known to \
                         less than double precision (the far end of a long chain); they stay \
                         where the damped steps take them",
                        crate::error::list(&variables)
                    ))
                }
                r => r?,
            }
        }
        let initial_cost = cost;
        let mut history = Vec::new();
        let mut delta = vec![0.0; sys.structure.n_scalar()];
        let mut candidate = values.clone();
        let mut lambda = cfg.lambda_initial;
        let mut nu = 2.0;
        let mut termination = Termination::MaxIterations;
        let mut stale = false;
        'outer: for it in 1..=st.max_iterations {
            let it_start = Instant::now();
            if stale {
                let t = Instant::now();
                sys.linearize(graph, values)?;
                times.linearize += t.elapsed().as_secs_f64();
            }
            let gmax = sys.gradient_max();
            if gmax <= st.gradient_tolerance {
                termination = Termination::Gradient;
                break;
            }
            let mut solves = 0;
            loop {
                let t = Instant::now();
                let fact = sys.factorize(lambda, cfg.damping, cfg.min_diagonal, cfg.max_diagonal);
                times.factorize += t.elapsed().as_secs_f64();
                let mut accepted = None;
                let mut negligible = false;
                if fact.is_ok() {
                    let t = Instant::now();
                    sys.solve_step(&mut delta);
                    times.solve += t.elapsed().as_secs_f64();
                    solves += 1;
                    let predicted = sys.predicted_decrease(&delta, lambda);
                    let t = Instant::now();
                    sys.retract_into(values, &delta, &mut candidate);
                    let new_cost = sys.cost(graph, &candidate).ok().filter(|c| c.is_finite());
                    times.evaluate += t.elapsed().as_secs_f64();
                    if let Some(new_cost) = new_cost {
                        let rho = (cost - new_cost) / predicted;
                        if rho > cfg.min_gain_ratio && predicted > 0.0 {
                            accepted = Some((new_cost, rho));
                        }
                        // GTSAM's rule: a rejected trial whose cost change is within the
                        // relative tolerance means the model has nothing left to gain.
                        negligible = (cost - new_cost).abs() < st.relative_tolerance * cost;
                    }
                }
                match accepted {
                    Some((new_cost, rho)) => {
                        let step = norm(&delta);
                        history.push(Iteration {
                            iteration: it,
                            cost: new_cost,
                            gradient_max: gmax,
                            step_norm: step,
                            lambda,
                            gain_ratio: Some(rho),
                            accepted: true,
                            linear_solves: solves,
                            seconds: it_start.elapsed().as_secs_f64(),
                        });
                        lambda = match cfg.lambda_update {
                            LambdaUpdate::Nielsen => {
                                lambda * (1.0f64 / 3.0).max(1.0 - (2.0 * rho - 1.0).powi(3))
                            }
                            LambdaUpdate::Fixed => lambda / cfg.lambda_factor,
                        }
                        .max(cfg.lambda_min);
                        nu = 2.0;
                        std::mem::swap(values, &mut candidate);
                        let prev = cost;
                        cost = new_cost;
                        stale = true;
                        if let Some(term) = st.converged(prev, cost, step) {
                            termination = term;
                            break 'outer;
                        }
                        break;
                    }
                    None if negligible => {
                        history.push(Iteration {
                            iteration: it,
                            cost,
                            gradient_max: gmax,
                            step_norm: norm(&delta),
                            lambda,
                            gain_ratio: None,
                            accepted: false,
                            linear_solves: solves,
                            seconds: it_start.elapsed().as_secs_f64(),
                        });
                        termination = Termination::RelativeDecrease;
                        break 'outer;
                    }
                    None => {
                        match cfg.lambda_update {
                            LambdaUpdate::Nielsen => {
                                lambda *= nu;
                                nu *= 2.0;
                            }
                            LambdaUpdate::Fixed => lambda *= cfg.lambda_factor,
                        }
                        if lambda > cfg.lambda_max {
                            history.push(Iteration {
                                iteration: it,
                                cost,
                                gradient_max: gmax,
                                step_norm: 0.0,
                                lambda,
                                gain_ratio: None,
                                accepted: false,
                                linear_solves: solves,
                                seconds: it_start.elapsed().as_secs_f64(),
                            });
                            termination = Termination::LambdaMax;
                            break 'outer;
                        }
                    }
                }
            }
        }
        let mut report = finish_report(
            "levenberg-marquardt",
            &sys,
            initial_cost,
            cost,
            history,
            times,
            start,
            termination,
        );
        report.warnings = warnings;
        self.cache = Some(sys);
        Ok(report)
    }
}
