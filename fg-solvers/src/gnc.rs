//! Graduated non-convexity (Yang, Antonante, Tzoumas and Carlone 2020; GTSAM's
//! `GncOptimizer`): a robust cost minimised by a sequence of weighted least-squares solves,
//! each factor `i` weighted by `w_i ∈ [0, 1]` from its cost `c_i = ½‖r_i‖²` (whitened) at the
//! previous estimate, with a control parameter `μ` that starts where the surrogate is convex
//! and moves towards the true loss.
//!
//! - Geman-McClure: `w_i = (μ c̄_i / (c_i + μ c̄_i))²`, `μ₀ = 2 max c_i / c̄`, `μ ← max(1, μ/s)`.
//! - Truncated least squares: `w_i = 1` if `c_i ≤ μ/(μ+1) c̄_i`, `0` if `c_i ≥ (μ+1)/μ c̄_i`,
//!   else `√(c̄_i μ(μ+1)/c_i) − μ`; `μ₀ = c̄ / (2 max c_i − c̄)`, `μ ← μ s`.
//!
//! `c̄_i` is the inlier threshold on the cost: `½ χ²_d(0.99)` for a residual of dimension `d`
//! (GTSAM's `setInlierCostThresholdsAtProbability(0.99)`) unless `inlier_threshold` sets it.
//! It stops when `μ` has converged (Geman-McClure: `μ = 1`), the weights have (TLS: each within
//! `weights_tolerance` of 0 or 1), or the weighted cost changes by less than
//! `relative_cost_tolerance`. Factors of the kinds in `known_inlier_kinds`, and those at the
//! positions in `known_inliers`, keep weight 1. The
//! inner solver is Levenberg-Marquardt with `inner` settings; the report is the last inner
//! solve's (its initial cost the unweighted start's, a warning line counting the down-weighted
//! factors), and [`Gnc::weights`] keeps the final weights.

use fg_core::factor::{Factor, FactorError, FactorResult};
use fg_core::{FactorGraph, Key, NoiseModel, RobustKernel, Values};
use fg_core::{FieldError, Schema};
use serde::{Deserialize, Serialize};

use crate::error::SolveError;
use crate::levenberg_marquardt::{LevenbergMarquardt, LevenbergMarquardtSettings};
use crate::report::Report;
use crate::Optimizer;

#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum GncLoss {
    #[default]
    GemanMcclure,
    TruncatedLeastSquares,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, Schema)]
#[serde(default, deny_unknown_fields)]
pub struct GncSettings {
    /// The robust loss GNC reaches.
    #[schema(ty = "geman_mcclure | truncated_least_squares")]
    pub loss: GncLoss,
    /// The inlier threshold `c̄` on a factor's cost; absent: `½ χ²_d(0.99)` per factor.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(ty = "f64 or null")]
    pub inlier_threshold: Option<f64>,
    /// The factor by which `μ` moves at each outer iteration.
    pub mu_step: f64,
    /// Outer iterations.
    pub max_iterations: usize,
    /// Stop when the weighted cost changes less.
    pub relative_cost_tolerance: f64,
    /// TLS: stop when every weight is this close to 0 or 1.
    pub weights_tolerance: f64,
    /// Kinds never down-weighted (priors by default).
    #[schema(ty = "[string]")]
    pub known_inlier_kinds: Vec<String>,
    /// Factors never down-weighted, by position in the graph's order (GTSAM's
    /// `setKnownInliers`: odometry, typically).
    #[schema(ty = "[usize]")]
    pub known_inliers: Vec<usize>,
    /// The inner Levenberg-Marquardt's settings.
    #[schema(ty = "levenberg-marquardt settings")]
    pub inner: LevenbergMarquardtSettings,
}

impl Default for GncSettings {
    fn default() -> Self {
        Self {
            loss: GncLoss::GemanMcclure,
            inlier_threshold: None,
            mu_step: 1.4,
            max_iterations: 100,
            relative_cost_tolerance: 1e-5,
            weights_tolerance: 1e-4,
            known_inlier_kinds: [
                "prior_pose2",
                "prior_pose3",
                "prior_point2",
                "prior_point3",
                "linearized_prior",
            ]
            .map(String::from)
            .to_vec(),
            known_inliers: Vec::new(),
            inner: LevenbergMarquardtSettings::default(),
        }
    }
}

impl GncSettings {
    pub fn validate(&self) -> Result<(), FieldError> {
        if !(self.mu_step.is_finite() && self.mu_step > 1.0) {
            return Err(FieldError::new(
                "mu_step",
                format!("must be above 1, got {}", self.mu_step),
            ));
        }
        if self.max_iterations == 0 {
            return Err(FieldError::new("max_iterations", "must be at least 1"));
        }
        if let Some(t) = self.inlier_threshold {
            FieldError::positive("inlier_threshold", t)?;
        }
        self.inner.validate().map_err(|e| e.under("inner"))
    }
}

/// `½ χ²_d(0.99)` (statrs), the cost `½ ‖W r‖²` below which a `d`-dimensional residual is an
/// inlier with probability 0.99 (`d = 0`, no residual, is taken as 1).
pub fn default_threshold(d: usize) -> f64 {
    use statrs::distribution::{ChiSquared, ContinuousCDF};
    match ChiSquared::new(d.max(1) as f64) {
        Ok(c) => 0.5 * c.inverse_cdf(0.99),
        Err(_) => f64::INFINITY,
    }
}

/// The GNC weights of one solve, shared by the weighted graph's factors: the outer loop sets
/// them in place (bits of an `f64` each), so the graph is built once.
type SharedWeights = std::sync::Arc<[std::sync::atomic::AtomicU64]>;

/// A factor with its information scaled by its GNC weight `weights[index]`.
#[derive(Clone, Debug)]
struct Weighted {
    inner: Box<dyn Factor>,
    weights: SharedWeights,
    index: usize,
}

/// Saved as the factor it wraps: the GNC weight is the solver's state, not the graph's.
impl Serialize for Weighted {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        self.inner.as_ref().serialize(s)
    }
}

impl Factor for Weighted {
    fn kind(&self) -> &'static str {
        self.inner.kind()
    }
    fn keys(&self) -> &[Key] {
        self.inner.keys()
    }
    fn dim(&self) -> usize {
        self.inner.dim()
    }
    fn noise(&self) -> &NoiseModel {
        self.inner.noise()
    }
    fn robust(&self) -> Option<&RobustKernel> {
        self.inner.robust()
    }
    fn weight(&self) -> f64 {
        let w = self.weights[self.index].load(std::sync::atomic::Ordering::Relaxed);
        self.inner.weight() * f64::from_bits(w)
    }
    fn evaluate(&self, values: &Values, r: &mut [f64], j: Option<&mut [f64]>) -> FactorResult {
        self.inner.evaluate(values, r, j)
    }
    fn validate(&self) -> Result<(), FactorError> {
        self.inner.validate()
    }
    fn clone_box(&self) -> Box<dyn Factor> {
        Box::new(self.clone())
    }
}

/// The GNC solver.
pub struct Gnc {
    pub settings: GncSettings,
    /// The weights of the last run, by factor in graph order.
    pub weights: Vec<f64>,
}

impl Gnc {
    pub fn new(settings: GncSettings) -> Self {
        Self {
            settings,
            weights: Vec::new(),
        }
    }

    fn weight(&self, mu: f64, cost: f64, bar: f64) -> f64 {
        match self.settings.loss {
            GncLoss::GemanMcclure => (mu * bar / (cost + mu * bar)).powi(2),
            GncLoss::TruncatedLeastSquares => {
                if cost >= (mu + 1.0) / mu * bar {
                    0.0
                } else if cost <= mu / (mu + 1.0) * bar {
                    1.0
                } else {
                    (bar * mu * (mu + 1.0) / cost).sqrt() - mu
                }
            }
        }
    }
}

/// Weights below this keep a factor's variables determined (a zero would leave a variable
/// seen only by outliers without information).
const MIN_WEIGHT: f64 = 1e-9;

impl Optimizer for Gnc {
    fn name(&self) -> &'static str {
        "gnc"
    }

    fn optimize(&mut self, graph: &FactorGraph, values: &mut Values) -> Result<Report, SolveError> {
        let st = self.settings.clone();
        let mut inner = LevenbergMarquardt::new(st.inner.clone());
        let factors: Vec<&dyn Factor> = graph.iter().map(|(_, f)| f).collect();
        let listed: std::collections::BTreeSet<usize> = st.known_inliers.iter().copied().collect();
        let known: Vec<bool> = factors
            .iter()
            .enumerate()
            .map(|(i, f)| {
                listed.contains(&i) || st.known_inlier_kinds.iter().any(|k| k == f.kind())
            })
            .collect();
        let bar: Vec<f64> = factors
            .iter()
            .map(|f| {
                st.inlier_threshold
                    .unwrap_or_else(|| default_threshold(f.dim()))
            })
            .collect();
        let shared: SharedWeights = factors
            .iter()
            .map(|_| std::sync::atomic::AtomicU64::new(1f64.to_bits()))
            .collect();
        let mut weighted = FactorGraph::new();
        for (index, f) in factors.iter().enumerate() {
            weighted.add(Box::new(Weighted {
                inner: f.clone_box(),
                weights: shared.clone(),
                index,
            }))?;
        }
        let solve = |inner: &mut LevenbergMarquardt, w: &[f64], values: &mut Values| {
            for (slot, &w) in shared.iter().zip(w) {
                slot.store(
                    w.max(MIN_WEIGHT).to_bits(),
                    std::sync::atomic::Ordering::Relaxed,
                );
            }
            inner.optimize(&weighted, values)
        };
        let costs = |values: &Values| -> Result<Vec<f64>, SolveError> {
            factors
                .iter()
                .map(|f| {
                    fg_core::factor::error(*f, values)
                        .map_err(|e| SolveError::Linear(e.to_string()))
                })
                .collect()
        };
        let mut w = vec![1.0; factors.len()];
        let mut report = solve(&mut inner, &w, values)?;
        let initial_cost = report.initial_cost;
        let c = costs(values)?;
        let worst = c
            .iter()
            .zip(&known)
            .filter(|(_, k)| !**k)
            .map(|(c, _)| *c)
            .fold(0.0, f64::max);
        let bar_max = bar.iter().cloned().fold(0.0, f64::max);
        let mut mu = match st.loss {
            GncLoss::GemanMcclure => 2.0 * worst / bar_max,
            GncLoss::TruncatedLeastSquares => bar_max / (2.0 * worst - bar_max),
        };
        // Every factor within its threshold (or TLS's start not positive): nothing to reject.
        if worst <= bar_max || !(mu.is_finite() && mu > 0.0) {
            self.weights = w;
            return Ok(report);
        }
        let mut prev_cost = report.final_cost;
        let mut outer = 0;
        for _ in 0..st.max_iterations {
            outer += 1;
            let c = costs(values)?;
            for i in 0..w.len() {
                w[i] = if known[i] {
                    1.0
                } else {
                    self.weight(mu, c[i], bar[i])
                };
            }
            report = solve(&mut inner, &w, values)?;
            let cost = report.final_cost;
            let mu_done = st.loss == GncLoss::GemanMcclure && (mu - 1.0).abs() < 1e-9;
            let weights_done = st.loss == GncLoss::TruncatedLeastSquares
                && w.iter()
                    .all(|x| *x < st.weights_tolerance || *x > 1.0 - st.weights_tolerance);
            let cost_done =
                (cost - prev_cost).abs() < st.relative_cost_tolerance * prev_cost.max(1e-7);
            if mu_done || weights_done || cost_done {
                break;
            }
            prev_cost = cost;
            mu = match st.loss {
                GncLoss::GemanMcclure => (mu / st.mu_step).max(1.0),
                GncLoss::TruncatedLeastSquares => mu * st.mu_step,
            };
        }
        report.initial_cost = initial_cost;
        report.warnings.push(format!(
            "gnc: {} of {} factors weighted below 0.5 after {outer} outer iterations; the final \
             cost is the weighted graph's",
            w.iter().filter(|x| **x < 0.5).count(),
            w.len()
        ));
        self.weights = w;
        Ok(report)
    }
}
