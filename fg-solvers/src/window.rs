//! A fixed-lag smoother (sliding window): each update adds a step's variables and factors,
//! marginalises the variables of the steps that fall out of the window into a
//! [`fg_factors::linearized_prior::LinearizedPrior`] on their Markov blanket (or drops them
//! with their factors when marginalisation is off), and re-solves. The symbolic
//! factorisation is reused while the window's pattern repeats.

use std::collections::BTreeMap;

use fg_core::{Factor, FactorGraph, Key, Value, Values};
use fg_factors::linearized_prior::PriorJacobian;

use crate::error::SolveError;
use crate::marginalization::{marginalize, Marginalized};
use crate::report::Report;
use crate::{Optimizer, Smoother};

pub struct FixedLagSmoother {
    pub graph: FactorGraph,
    pub values: Values,
    optimizer: Box<dyn Optimizer>,
    /// The window's variables by step.
    steps: BTreeMap<usize, Vec<Key>>,
    /// Window length in steps.
    pub lag: usize,
    /// Marginalise leaving variables (true) or drop them with their factors (false).
    pub marginalize: bool,
    pub rank_tolerance: f64,
    /// The Jacobian of the marginal priors ([`PriorJacobian`]).
    pub prior_jacobian: PriorJacobian,
}

impl FixedLagSmoother {
    pub fn new(optimizer: Box<dyn Optimizer>, lag: usize, marginalize: bool) -> Self {
        Self {
            graph: FactorGraph::new(),
            values: Values::new(),
            optimizer,
            steps: BTreeMap::new(),
            lag: lag.max(1),
            marginalize,
            rank_tolerance: 1e-12,
            prior_jacobian: PriorJacobian::Exact,
        }
    }

    /// Adds variables that belong to `step` (which may be older than the newest, for data
    /// that arrive late) and factors on any variables of the window.
    pub fn insert(
        &mut self,
        step: usize,
        new_values: Vec<(Key, Value)>,
        new_factors: Vec<Box<dyn Factor>>,
    ) -> Result<(), SolveError> {
        let group = self.steps.entry(step).or_default();
        for (k, v) in new_values {
            if !self.values.contains(k) {
                group.push(k);
            }
            self.values.set_value(k, v);
        }
        for f in new_factors {
            self.graph.add(f)?;
        }
        Ok(())
    }

    /// The newest step holding variables (step `usize::MAX`, for variables that never leave,
    /// is not counted).
    pub fn newest(&self) -> Option<usize> {
        self.steps.range(..usize::MAX).next_back().map(|(&s, _)| s)
    }

    /// Marginalises (or drops) the variables of every step older than
    /// [`Smoother::first_kept`]`(newest)`, oldest first.
    pub fn advance(&mut self, newest: usize) -> Result<Vec<Marginalized>, SolveError> {
        let first = Smoother::first_kept(self, newest);
        let mut marginalized = Vec::new();
        while let Some(entry) = self.steps.first_entry() {
            if *entry.key() >= first {
                break;
            }
            let old = entry.remove();
            if old.is_empty() {
                continue;
            }
            if self.marginalize {
                marginalized.push(marginalize(
                    &mut self.graph,
                    &mut self.values,
                    &old,
                    self.rank_tolerance,
                    self.prior_jacobian,
                )?);
            } else {
                let ids: Vec<_> = self
                    .graph
                    .iter()
                    .filter(|(_, f)| f.keys().iter().any(|k| old.contains(k)))
                    .map(|(id, _)| id)
                    .collect();
                self.graph.remove_all(&ids);
                for k in &old {
                    self.values.remove(*k);
                }
            }
        }
        Ok(marginalized)
    }

    /// Solves the window in place.
    pub fn solve(&mut self) -> Result<Report, SolveError> {
        self.optimizer.optimize(&self.graph, &mut self.values)
    }

    /// Keys of the steps in the window, oldest first.
    pub fn window(&self) -> impl Iterator<Item = &Vec<Key>> {
        self.steps.values()
    }
}

/// One step of a recorded problem: its new variables (with initial values), its new factors
/// and the odometry that predicts each new pose from the previous one.
pub struct RecordedStep {
    pub values: Vec<(Key, Value)>,
    pub factors: Vec<Box<dyn Factor>>,
    pub odometry: Vec<(Key, Key, fg_core::Pose3)>,
}

impl RecordedStep {
    /// The step's variables, new poses predicted from `estimate` through the odometry where
    /// the previous pose is known (else the recorded initial value).
    pub fn predicted_values(&self, estimate: &Values) -> Vec<(Key, Value)> {
        let mut vals = self.values.clone();
        for (prev, new, z) in &self.odometry {
            if let (Ok(p), Some(slot)) = (
                estimate.get::<fg_core::Pose3>(*prev),
                vals.iter_mut().find(|(k, _)| k == new),
            ) {
                slot.1 = Value::Pose3(p.compose(z));
            }
        }
        vals
    }

    pub fn factors(&self) -> Vec<Box<dyn Factor>> {
        self.factors.iter().map(|f| f.clone_box()).collect()
    }
}

/// Splits a synthetic team problem (pose id = robot · K + step) into its `K` steps; a factor
/// belongs to the newest step it touches (`k_steps` 0 is taken as 1).
pub fn split_by_step(graph: &FactorGraph, values: &Values, k_steps: u64) -> Vec<RecordedStep> {
    let k_steps = k_steps.max(1);
    let step_of = |k: Key| (k.index() % k_steps) as usize;
    // Only the steps the values reach (a `k_steps` far above them holds nothing more).
    let used = values.keys().map(step_of).max().map_or(0, |s| s + 1);
    let mut steps: Vec<RecordedStep> = (0..used)
        .map(|_| RecordedStep {
            values: Vec::new(),
            factors: Vec::new(),
            odometry: Vec::new(),
        })
        .collect();
    for (k, v) in values.iter() {
        steps[step_of(k)].values.push((k, v.clone()));
    }
    for (_, f) in graph.iter() {
        let s = f.keys().iter().map(|&k| step_of(k)).max().unwrap_or(0);
        let Some(step) = steps.get_mut(s) else {
            continue;
        };
        if f.kind() == "between_pose3" {
            if let Some(z) = serde_json::to_value(f)
                .ok()
                .and_then(|j| serde_json::from_value::<fg_core::Pose3>(j["z"].clone()).ok())
            {
                step.odometry.push((f.keys()[0], f.keys()[1], z));
            }
        }
        step.factors.push(f.clone_box());
    }
    steps
}
