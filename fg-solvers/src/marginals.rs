//! Marginal covariances, like GTSAM's `Marginals`: the blocks of `H⁻¹` at the given values,
//! from one sparse factorisation of `H = JᵀJ`, column by column (`H x = e_c`), never the dense
//! inverse. A covariance is in the variable's tangent space of the canonical retraction
//! ([`fg_core::manifold`]): for a Pose3 the order is `[ω; v]` with right perturbations.

use fg_core::{FactorGraph, Key, PoseChart, Values};
use nalgebra::DMatrix;

use crate::error::SolveError;
use crate::gauss_newton::factorize_checked;
use crate::report::PhaseTimes;
use crate::system::LinearSystem;

pub struct Marginals {
    sys: LinearSystem,
}

impl Marginals {
    /// Linearises and factorises at `values`; an undetermined direction is an error naming it.
    pub fn new(graph: &FactorGraph, values: &Values) -> Result<Self, SolveError> {
        let mut times = PhaseTimes::default();
        let kind = crate::linear::Factorization::Auto;
        let (mut sys, _) = LinearSystem::linearized(graph, values, None, kind, &mut times)?;
        factorize_checked(&mut sys, graph, 1e-12, &mut times)?;
        Ok(Self { sys })
    }

    /// The chart of every covariance: the canonical right-perturbation tangent.
    pub fn chart(&self) -> PoseChart {
        PoseChart::Lie
    }

    /// The joint covariance of `keys`, in the given order.
    pub fn joint_covariance(&mut self, keys: &[Key]) -> Result<DMatrix<f64>, SolveError> {
        let s = &self.sys.structure;
        let mut cols = Vec::new();
        for &k in keys {
            let i = *s.index.get(&k).ok_or(SolveError::Linear(format!(
                "key {k} is not a variable of this graph"
            )))?;
            cols.extend(s.range(i));
        }
        let n = s.n_scalar();
        let m = cols.len();
        // All unit columns in one multi-right-hand-side solve.
        let mut rhs = vec![0.0; n * m];
        for (j, &c) in cols.iter().enumerate() {
            rhs[j * n + c] = 1.0;
        }
        self.sys.solve_unit_many(&mut rhs, m);
        let out = DMatrix::from_fn(m, m, |i, j| rhs[j * n + cols[i]]);
        // Symmetrise the rounding.
        Ok((&out + out.transpose()) * 0.5)
    }

    /// The marginal covariance of one variable.
    pub fn covariance(&mut self, key: Key) -> Result<DMatrix<f64>, SolveError> {
        self.joint_covariance(&[key])
    }
}
