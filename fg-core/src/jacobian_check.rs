//! The public Jacobian checker: analytic Jacobians against central differences taken through
//! the canonical retraction of each variable's manifold,
//! `∂r/∂δ_i ≈ (r(x ⊕ h e_i) − r(x ⊕ −h e_i)) / 2h`.
//!
//! The error of an entry is `|a − n| / max(1, |a|, |n|)`: relative for large entries, absolute
//! for small ones. The report gives the worst entry of every block, with its key.

use rand::rngs::StdRng;
use rand::SeedableRng;
use serde::Serialize;

use crate::factor::{jacobian_cols, Factor, FactorError};
use crate::key::Key;
use crate::manifold::VariableKind;
use crate::registry::{BuildError, FactorPlugin};
use crate::values::Values;

/// `a` is a worse error than `b`; NaN is worse than anything.
fn is_worse(a: f64, b: f64) -> bool {
    a.is_nan() || (!b.is_nan() && a > b)
}

/// Settings of [`check_jacobians`].
#[derive(Clone, Debug)]
pub struct CheckOptions {
    /// Difference step for every variable; `None` takes [`VariableKind::default_step`].
    pub step: Option<f64>,
    /// The largest error [`JacobianReport::passed`] accepts.
    pub tolerance: f64,
}

impl Default for CheckOptions {
    fn default() -> Self {
        Self {
            step: None,
            tolerance: 1e-6,
        }
    }
}

/// The worst entry of one Jacobian block.
#[derive(Clone, Debug, Serialize)]
pub struct BlockReport {
    pub key: Key,
    pub variable: VariableKind,
    pub step: f64,
    pub max_rel_error: f64,
    /// Row and column (within the block) of the worst entry.
    pub row: usize,
    pub col: usize,
    pub analytic: f64,
    pub numeric: f64,
}

#[derive(Clone, Debug, Serialize)]
pub struct JacobianReport {
    pub kind: &'static str,
    pub residual_dim: usize,
    pub blocks: Vec<BlockReport>,
    pub max_rel_error: f64,
    pub tolerance: f64,
}

impl JacobianReport {
    pub fn passed(&self) -> bool {
        self.max_rel_error <= self.tolerance
    }
}

impl std::fmt::Display for JacobianReport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        writeln!(
            f,
            "{}: max relative error {:.3e} (tolerance {:.1e})",
            self.kind, self.max_rel_error, self.tolerance
        )?;
        for b in &self.blocks {
            writeln!(
                f,
                "  {} ({}): {:.3e} at ({}, {}): analytic {:.12e}, numeric {:.12e}, step {:.1e}",
                b.key, b.variable, b.max_rel_error, b.row, b.col, b.analytic, b.numeric, b.step
            )?;
        }
        Ok(())
    }
}

/// Why a check could not run.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CheckError {
    #[error(transparent)]
    Factor(#[from] FactorError),
    #[error("{kind}: residual is not finite at the check point")]
    NonFinite { kind: &'static str },
    #[error(transparent)]
    Build(#[from] BuildError),
}

/// Compares the analytic Jacobian of `factor` at `values` with central differences.
pub fn check_jacobians(
    factor: &dyn Factor,
    values: &Values,
    options: &CheckOptions,
) -> Result<JacobianReport, CheckError> {
    let m = factor.dim();
    let cols = jacobian_cols(factor, values)?;
    let mut r0 = vec![0.0; m];
    let mut jac = vec![0.0; m * cols];
    factor.evaluate(values, &mut r0, Some(&mut jac))?;
    if !r0.iter().chain(&jac).all(|x| x.is_finite()) {
        return Err(CheckError::NonFinite {
            kind: factor.kind(),
        });
    }
    let mut work = values.clone();
    let (mut rp, mut rm) = (vec![0.0; m], vec![0.0; m]);
    let mut blocks = Vec::new();
    let mut col0 = 0;
    for &key in factor.keys() {
        let x = values.value(key).map_err(FactorError::from)?.clone();
        let d = x.dim();
        let h = options.step.unwrap_or(x.kind().default_step());
        let mut block = BlockReport {
            key,
            variable: x.kind(),
            step: h,
            max_rel_error: 0.0,
            row: 0,
            col: 0,
            analytic: 0.0,
            numeric: 0.0,
        };
        let mut delta = vec![0.0; d];
        for c in 0..d {
            delta[c] = h;
            work.set_value(key, x.retract(&delta));
            factor.evaluate(&work, &mut rp, None)?;
            delta[c] = -h;
            work.set_value(key, x.retract(&delta));
            factor.evaluate(&work, &mut rm, None)?;
            delta[c] = 0.0;
            for row in 0..m {
                let n = (rp[row] - rm[row]) / (2.0 * h);
                let a = jac[(col0 + c) * m + row];
                let err = (a - n).abs() / 1f64.max(a.abs()).max(n.abs());
                if is_worse(err, block.max_rel_error) {
                    block = BlockReport {
                        max_rel_error: err,
                        row,
                        col: c,
                        analytic: a,
                        numeric: n,
                        ..block
                    };
                }
            }
        }
        work.set_value(key, x);
        col0 += d;
        blocks.push(block);
    }
    let max_rel_error =
        blocks
            .iter()
            .map(|b| b.max_rel_error)
            .fold(0.0, |a, b| if is_worse(b, a) { b } else { a });
    Ok(JacobianReport {
        kind: factor.kind(),
        residual_dim: m,
        blocks,
        max_rel_error,
        tolerance: options.tolerance,
    })
}

/// The outcome of checking a registered kind over random cases.
#[derive(Clone, Debug, Serialize)]
pub struct KindCheck {
    pub kind: &'static str,
    pub cases: usize,
    pub max_rel_error: f64,
    /// The report of the worst case.
    #[serde(skip)]
    pub worst: Option<JacobianReport>,
    #[serde(skip)]
    pub worst_seed: u64,
}

/// One random case of a registered kind: builds it from its default configuration and a
/// sampled measurement (seeded by `seed`) and checks it.
pub fn check_plugin_case(
    plugin: &FactorPlugin,
    seed: u64,
    options: &CheckOptions,
) -> Result<JacobianReport, CheckError> {
    let mut rng = StdRng::seed_from_u64(seed);
    let sample = (plugin.sample)(&mut rng);
    let factor = plugin.build_default(&sample.measurement)?;
    check_jacobians(factor.as_ref(), &sample.values, options)
}

/// Checks a registered kind over `cases` random cases with seeds `seed, seed + 1, ...`.
pub fn check_plugin(
    plugin: &FactorPlugin,
    cases: usize,
    seed: u64,
    options: &CheckOptions,
) -> Result<KindCheck, CheckError> {
    let mut out = KindCheck {
        kind: plugin.name,
        cases,
        max_rel_error: 0.0,
        worst: None,
        worst_seed: seed,
    };
    for i in 0..cases as u64 {
        let s = seed.wrapping_add(i);
        let rep = check_plugin_case(plugin, s, options)?;
        if out.worst.is_none() || is_worse(rep.max_rel_error, out.max_rel_error) {
            out.max_rel_error = rep.max_rel_error;
            out.worst = Some(rep);
            out.worst_seed = s;
        }
    }
    Ok(out)
}
