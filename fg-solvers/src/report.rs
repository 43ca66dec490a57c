//! The solver's report, in the spirit of Ceres' `Summary`: problem size, one row per
//! iteration, time per phase, and why it stopped. Printable for people and as JSON.

use serde::Serialize;

/// Why the solver stopped.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Termination {
    /// Relative cost decrease below `relative_tolerance`.
    RelativeDecrease,
    /// Absolute cost decrease below `absolute_tolerance`.
    AbsoluteDecrease,
    /// Step norm below `step_tolerance` times the state norm.
    StepSize,
    /// Largest gradient component below `gradient_tolerance`.
    Gradient,
    /// Cost below `absolute_tolerance` (a perfect fit).
    ZeroCost,
    MaxIterations,
    /// Gauss-Newton: the step raised the cost; the previous estimate is kept.
    CostIncreased,
    /// Levenberg-Marquardt: λ reached `lambda_max` without an accepted step.
    LambdaMax,
}

impl std::fmt::Display for Termination {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let s = serde_json::to_value(self)
            .ok()
            .and_then(|v| v.as_str().map(String::from))
            .unwrap_or_default();
        f.write_str(&s)
    }
}

/// One iteration (one linearisation; LM may try several λ).
#[derive(Clone, Debug, Serialize)]
pub struct Iteration {
    pub iteration: usize,
    /// Cost after the iteration.
    pub cost: f64,
    /// Largest absolute component of the gradient `Jᵀ W r` at the iteration's start.
    pub gradient_max: f64,
    pub step_norm: f64,
    /// LM damping used by the accepted (or last) trial; 0 for Gauss-Newton.
    pub lambda: f64,
    /// Gain ratio of the accepted trial (actual / predicted decrease); absent for Gauss-Newton
    /// and for a trial that predicted no decrease.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub gain_ratio: Option<f64>,
    pub accepted: bool,
    pub linear_solves: usize,
    pub seconds: f64,
}

/// Seconds per phase.
#[derive(Clone, Debug, Default, Serialize)]
pub struct PhaseTimes {
    pub structure: f64,
    pub symbolic: f64,
    pub linearize: f64,
    pub factorize: f64,
    pub solve: f64,
    pub evaluate: f64,
}

/// Phase by phase.
impl std::ops::AddAssign<&PhaseTimes> for PhaseTimes {
    fn add_assign(&mut self, o: &PhaseTimes) {
        self.structure += o.structure;
        self.symbolic += o.symbolic;
        self.linearize += o.linearize;
        self.factorize += o.factorize;
        self.solve += o.solve;
        self.evaluate += o.evaluate;
    }
}

/// Problem size.
#[derive(Clone, Debug, Default, Serialize)]
pub struct ProblemSize {
    pub variables: usize,
    pub factors: usize,
    pub tangent_dim: usize,
    pub residual_dim: usize,
    pub jacobian_nnz: usize,
    pub hessian_nnz_lower: usize,
    pub factor_nnz: usize,
}

#[derive(Clone, Debug, Serialize)]
pub struct Report {
    pub solver: &'static str,
    pub size: ProblemSize,
    pub initial_cost: f64,
    pub final_cost: f64,
    pub iterations: usize,
    pub history: Vec<Iteration>,
    pub times: PhaseTimes,
    pub solve_seconds: f64,
    pub termination: Termination,
    /// Whether a cached symbolic factorisation was reused.
    pub symbolic_reused: bool,
    /// What the solver noticed and went on with (absent when nothing).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub warnings: Vec<String>,
}

impl std::fmt::Display for Report {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let s = &self.size;
        writeln!(f, "{} report", self.solver)?;
        writeln!(
            f,
            "  problem: {} variables (tangent dim {}), {} factors (residual dim {}), J nnz {}, H nnz (lower) {}, L nnz {}",
            s.variables, s.tangent_dim, s.factors, s.residual_dim, s.jacobian_nnz, s.hessian_nnz_lower, s.factor_nnz
        )?;
        writeln!(
            f,
            "  {:>4} {:>16} {:>11} {:>11} {:>10} {:>8} {:>5} {:>9}",
            "iter", "cost", "|grad|max", "|step|", "lambda", "rho", "acc", "time(s)"
        )?;
        for it in &self.history {
            let rho = it.gain_ratio.map_or("-".to_string(), |r| format!("{r:.3}"));
            writeln!(
                f,
                "  {:>4} {:>16.9e} {:>11.3e} {:>11.3e} {:>10.2e} {:>8} {:>5} {:>9.4}",
                it.iteration,
                it.cost,
                it.gradient_max,
                it.step_norm,
                it.lambda,
                rho,
                if it.accepted { "yes" } else { "no" },
                it.seconds
            )?;
        }
        let t = &self.times;
        writeln!(
            f,
            "  time: total {:.4} s (structure {:.4}, symbolic {:.4}, linearize {:.4}, factorize {:.4}, solve {:.4}, evaluate {:.4}){}",
            self.solve_seconds,
            t.structure,
            t.symbolic,
            t.linearize,
            t.factorize,
            t.solve,
            t.evaluate,
            if self.symbolic_reused { ", symbolic reused" } else { "" }
        )?;
        for w in &self.warnings {
            writeln!(f, "  warning: {w}")?;
        }
        write!(
            f,
            "  cost: initial {:.9e}, final {:.9e}; {} iterations; termination: {}",
            self.initial_cost, self.final_cost, self.iterations, self.termination
        )
    }
}
