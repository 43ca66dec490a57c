//! Gauss-Newton: `x ← x ⊕ δ`, `(JᵀJ) δ = −Jᵀr`, until a stopping rule holds. A step that
//! raises the cost is rejected and ends the run (`cost_increased`), keeping the better
//! estimate.

use std::time::Instant;

use fg_core::Schema;
use fg_core::{FactorGraph, Key, KeyMap, Values};
use serde::{Deserialize, Serialize};

use crate::error::{SolveError, Unconstrained};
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

/// The report of a finished run.
#[allow(clippy::too_many_arguments)]
pub(crate) fn finish_report(
    solver: &'static str,
    sys: &LinearSystem,
    initial_cost: f64,
    final_cost: f64,
    history: Vec<Iteration>,
    times: PhaseTimes,
    start: Instant,
    termination: Termination,
) -> Report {
    Report {
        solver,
        size: size_of(sys),
        initial_cost,
        final_cost,
        iterations: history.len(),
        history,
        times,
        solve_seconds: start.elapsed().as_secs_f64(),
        termination,
        symbolic_reused: sys.symbolic_reused,
        warnings: Vec::new(),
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
        let start = Instant::now();
        let mut times = PhaseTimes::default();
        let (mut sys, mut cost) = LinearSystem::linearized(
            graph,
            values,
            self.cache.take(),
            st.factorization,
            &mut times,
        )?;
        let initial_cost = cost;
        let mut history = Vec::new();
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
                times.linearize += t.elapsed().as_secs_f64();
            }
            // Rank first: an exact fit with a free direction is still under-constrained.
            factorize_checked(&mut sys, graph, st.rank_tolerance, &mut times)?;
            let gmax = sys.gradient_max();
            if gmax <= st.gradient_tolerance {
                termination = Termination::Gradient;
                break;
            }
            let t = Instant::now();
            sys.solve_step(&mut delta);
            times.solve += t.elapsed().as_secs_f64();
            let t = Instant::now();
            sys.retract_into(values, &delta, &mut candidate);
            let new_cost = sys.cost(graph, &candidate);
            times.evaluate += t.elapsed().as_secs_f64();
            let new_cost = new_cost?;
            if !new_cost.is_finite() {
                return Err(SolveError::Diverged {
                    iteration: it,
                    cost: new_cost,
                    initial: initial_cost,
                });
            }
            let step = norm(&delta);
            let accepted = new_cost <= cost;
            history.push(Iteration {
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
        let report = finish_report(
            "gauss-newton",
            &sys,
            initial_cost,
            cost,
            history,
            times,
            start,
            termination,
        );
        self.cache = Some(sys);
        Ok(report)
    }
}
