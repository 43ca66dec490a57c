//! Gauss-Newton: `x ← x ⊕ δ`, `(JᵀJ) δ = −Jᵀr`, until a stopping rule holds. A step that
//! raises the cost is rejected and ends the run (`cost_increased`), keeping the better
//! estimate.

use std::time::Instant;

use fg_core::Schema;
use fg_core::{FactorGraph, Key, KeyMap, Values};
use serde::{Deserialize, Serialize};

use crate::error::{SolveError, Unconstrained};
use crate::linear::Factorization;
use crate::report::{Iteration, PhaseTimes, ProblemSize, Report, Termination};
use crate::settings::Stopping;
use crate::system::{norm, Damping, LinearSystem};
use crate::Optimizer;

#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize, Schema)]
#[serde(default, deny_unknown_fields)]
pub struct GaussNewtonSettings {
    #[serde(flatten)]
    pub stopping: Stopping,
}

pub struct GaussNewton {
    pub settings: GaussNewtonSettings,
    cache: Option<LinearSystem>,
}

impl GaussNewton {
    pub fn new(settings: GaussNewtonSettings) -> Self {
        Self {
            settings,
            cache: None,
        }
    }
}

pub(crate) fn size_of(sys: &LinearSystem) -> ProblemSize {
    let s = &sys.structure;
    ProblemSize {
        variables: s.n_vars(),
        factors: s.factors.len(),
        tangent_dim: s.n_scalar(),
        residual_dim: s.residual_dim,
        jacobian_nnz: s.jacobian_nnz,
        hessian_nnz_lower: sys.nnz_h(),
        factor_nnz: sys.chol.nnz_l(),
    }
}

/// A solver run's bookkeeping: its start, phase times, iterations and the cost it started from.
pub(crate) struct Run {
    start: Instant,
    pub times: PhaseTimes,
    pub history: Vec<Iteration>,
    pub initial_cost: f64,
}

impl Run {
    /// Starts the clock.
    pub fn start() -> Self {
        Self {
            start: Instant::now(),
            times: PhaseTimes::default(),
            history: Vec::new(),
            initial_cost: f64::NAN,
        }
    }

    /// The first linearisation (reusing `cache`'s structure): the system and the initial cost.
    pub fn linearize(
        &mut self,
        graph: &FactorGraph,
        values: &Values,
        cache: Option<LinearSystem>,
        factorization: Factorization,
    ) -> Result<(LinearSystem, f64), SolveError> {
        let (sys, cost) =
            LinearSystem::linearized(graph, values, cache, factorization, &mut self.times)?;
        self.initial_cost = cost;
        Ok((sys, cost))
    }

    /// The report of the finished run, at `final_cost`.
    pub fn finish(
        self,
        solver: &'static str,
        sys: &LinearSystem,
        final_cost: f64,
        termination: Termination,
    ) -> Report {
        Report {
            solver,
            size: size_of(sys),
            initial_cost: self.initial_cost,
            final_cost,
            iterations: self.history.len(),
            history: self.history,
            times: self.times,
            solve_seconds: self.start.elapsed().as_secs_f64(),
            termination,
            symbolic_reused: sys.symbolic_reused,
            warnings: Vec::new(),
        }
    }
}

/// Whether every variable in `vars` is linked, through the factors, to a unary factor (a
/// prior or an absolute measurement). Relative factors leave a component without one free to
/// move as a whole (a gauge freedom, an error for every solver); with one, a failed pivot may
/// also be ill-conditioning (a long chain's far end known to less than double precision),
/// which Levenberg-Marquardt's damping handles.
pub(crate) fn anchored(graph: &FactorGraph, vars: &[Unconstrained]) -> bool {
    let mut parent: KeyMap<Key> = KeyMap::default();
    fn root(parent: &mut KeyMap<Key>, k: Key) -> Key {
        let mut r = k;
        while let Some(&p) = parent.get(&r).filter(|p| **p != r) {
            r = p;
        }
        let mut c = k;
        while let Some(&p) = parent.get(&c).filter(|p| **p != c) {
            parent.insert(c, r);
            c = p;
        }
        r
    }
    let mut unary = Vec::new();
    for (_, f) in graph.iter() {
        let ks = f.keys();
        match ks {
            [k] => unary.push(*k),
            [first, rest @ ..] => {
                let a = root(&mut parent, *first);
                for k in rest {
                    let b = root(&mut parent, *k);
                    if a != b {
                        parent.insert(b, a);
                    }
                }
            }
            [] => {}
        }
    }
    let anchors: std::collections::HashSet<Key> =
        unary.into_iter().map(|k| root(&mut parent, k)).collect();
    vars.iter()
        .all(|v| anchors.contains(&root(&mut parent, v.key)))
}

/// Factorises the undamped system and fails on undetermined directions.
pub(crate) fn factorize_checked(
    sys: &mut LinearSystem,
    graph: &FactorGraph,
    rank_tol: f64,
    times: &mut PhaseTimes,
) -> Result<(), SolveError> {
    let t = Instant::now();
    let res = sys.factorize(0.0, Damping::Isotropic, 0.0, 0.0);
    times.factorize += t.elapsed().as_secs_f64();
    match res {
        Err(col) => {
            let mut cols = vec![col];
            cols.dedup();
            Err(sys.unconstrained(graph, &cols))
        }
        Ok(()) => {
            let cols = sys.deficient_columns(rank_tol);
            if cols.is_empty() {
                Ok(())
            } else {
                Err(sys.unconstrained(graph, &cols))
            }
        }
    }
}

impl Optimizer for GaussNewton {
    fn name(&self) -> &'static str {
        "gauss-newton"
    }

    fn optimize(&mut self, graph: &FactorGraph, values: &mut Values) -> Result<Report, SolveError> {
        let st = &self.settings.stopping;
        let mut run = Run::start();
        let (mut sys, mut cost) =
            run.linearize(graph, values, self.cache.take(), st.factorization)?;
        let mut delta = vec![0.0; sys.structure.n_scalar()];
        let mut candidate = values.clone();
        let mut termination = Termination::MaxIterations;
        let mut stale = false;
        for it in 1..=st.max_iterations {
            let it_start = Instant::now();
            if stale {
                // Linearise at the estimate the last iteration accepted (its cost is known).
                let t = Instant::now();
                sys.linearize(graph, values)?;
                run.times.linearize += t.elapsed().as_secs_f64();
            }
            // Rank first: an exact fit with a free direction is still under-constrained.
            factorize_checked(&mut sys, graph, st.rank_tolerance, &mut run.times)?;
            let gmax = sys.gradient_max();
            if gmax <= st.gradient_tolerance {
                termination = Termination::Gradient;
                break;
            }
            let t = Instant::now();
            sys.solve_step(&mut delta);
            run.times.solve += t.elapsed().as_secs_f64();
            let t = Instant::now();
            sys.retract_into(values, &delta, &mut candidate)?;
            let new_cost = sys.cost(graph, &candidate);
            run.times.evaluate += t.elapsed().as_secs_f64();
            let new_cost = new_cost?;
            if !new_cost.is_finite() {
                return Err(SolveError::Diverged {
                    iteration: it,
                    cost: new_cost,
                    initial: run.initial_cost,
                });
            }
            let step = norm(&delta);
            let accepted = new_cost <= cost;
            run.history.push(Iteration {
                iteration: it,
                cost: if accepted { new_cost } else { cost },
                gradient_max: gmax,
                step_norm: step,
                lambda: 0.0,
                gain_ratio: None,
                accepted,
                linear_solves: 1,
                seconds: it_start.elapsed().as_secs_f64(),
            });
            if !accepted {
                termination = Termination::CostIncreased;
                break;
            }
            std::mem::swap(values, &mut candidate);
            let prev = cost;
            cost = new_cost;
            stale = true;
            if let Some(term) = st.converged(prev, cost, step) {
                termination = term;
                break;
            }
        }
        let report = run.finish("gauss-newton", &sys, cost, termination);
        self.cache = Some(sys);
        Ok(report)
    }
}
