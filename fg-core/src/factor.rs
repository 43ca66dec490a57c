//! The object-safe factor trait.
//!
//! A factor states its residual `r(x)` and the Jacobian blocks `∂r/∂δ_k` with respect to the
//! canonical retraction of each key's variable ([`crate::manifold`]). The framework whitens
//! (`W r`, `W J`), applies the factor's weight `w` and robust kernel `ρ`, and assembles the
//! system. A factor's cost is `w · ρ(‖W r‖)`, with `ρ(e) = ½e²` when it has no kernel.
//!
//! Jacobians are written into one caller-provided, column-major buffer of
//! `dim() × Σ_k dim(key_k)` entries, the blocks side by side in key order, so block `k` is the
//! contiguous range of columns `[Σ_{i<k} d_i, Σ_{i≤k} d_i)`. Nothing is allocated per call.

use nalgebra::SMatrix;

use crate::key::Key;
use crate::noise::{NoiseError, NoiseModel};
use crate::robust::RobustKernel;
use crate::values::{Values, ValuesError};

/// Errors while validating, evaluating or linearising a factor.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FactorError {
    #[error(transparent)]
    Values(#[from] ValuesError),
    #[error("{field}: {reason}")]
    Invalid { field: String, reason: String },
    #[error("noise: {0}")]
    Noise(#[from] NoiseError),
    #[error("factor {kind} on [{keys}] produced a non-finite {what}")]
    NonFinite {
        kind: &'static str,
        keys: String,
        what: &'static str,
    },
    #[error("buffer for {what} has {found} entries, expected {expected}")]
    Buffer {
        what: &'static str,
        expected: usize,
        found: usize,
    },
}

/// What evaluating or validating a factor returns.
pub type FactorResult<T = ()> = Result<T, FactorError>;

/// Formats keys as `x0:1, x0:2`.
pub fn format_keys(keys: &[Key]) -> String {
    keys.iter()
        .map(|k| k.to_string())
        .collect::<Vec<_>>()
        .join(", ")
}

/// A measurement constraint on some variables.
///
/// Saved as its fields plus `"kind": kind()`, and loaded through the kind's registry entry
/// ([`crate::registry::FactorPlugin::load`]); a factor that cannot be saved says so from
/// its `Serialize` impl.
pub trait Factor: erased_serde::Serialize + Send + Sync + std::fmt::Debug {
    /// The registered kind name (also the `kind` tag of the serialised form).
    fn kind(&self) -> &'static str;
    /// The variables, in the order of the Jacobian blocks.
    fn keys(&self) -> &[Key];
    /// Residual dimension.
    fn dim(&self) -> usize;
    fn noise(&self) -> &NoiseModel;
    fn robust(&self) -> Option<&RobustKernel> {
        None
    }
    /// Weight `w ∈ [0, 1]` scaling the information (association probabilities set it; the
    /// typed container [`crate::typed::Typed`] holds it).
    fn weight(&self) -> f64 {
        1.0
    }
    /// Residual `r(x)` (unwhitened) and, when asked, `∂r/∂δ` (see the module doc).
    fn evaluate(
        &self,
        values: &Values,
        residual: &mut [f64],
        jacobian: Option<&mut [f64]>,
    ) -> FactorResult;
    /// Checks the measurement (finite, right dimensions); the noise dimension is checked by
    /// [`validate_factor`].
    fn validate(&self) -> Result<(), FactorError>;
    fn clone_box(&self) -> Box<dyn Factor>;
}

impl Clone for Box<dyn Factor> {
    fn clone(&self) -> Self {
        self.clone_box()
    }
}

/// Full validation: the factor's own checks, the noise dimension, weight and kernel.
pub fn validate_factor(f: &dyn Factor) -> Result<(), FactorError> {
    f.noise().check_dim(f.dim())?;
    let w = f.weight();
    if !(0.0..=1.0).contains(&w) {
        return Err(FactorError::Invalid {
            field: "weight".into(),
            reason: format!("must be in [0, 1], got {w}"),
        });
    }
    if let Some(k) = f.robust() {
        k.validate().map_err(|reason| FactorError::Invalid {
            field: "robust".into(),
            reason,
        })?;
    }
    f.validate()
}

/// Tangent dimensions of the factor's keys in `values`, summed.
pub fn jacobian_cols(f: &dyn Factor, values: &Values) -> Result<usize, FactorError> {
    f.keys().iter().map(|&k| Ok(values.value(k)?.dim())).sum()
}

fn finish(f: &dyn Factor, r: &mut [f64], j: Option<&mut [f64]>) -> Result<f64, FactorError> {
    let noise = f.noise();
    noise.whiten(r);
    let e2: f64 = r.iter().map(|x| x * x).sum();
    let w = f.weight();
    let (loss, kernel_weight) = match f.robust() {
        None => (0.5 * e2, 1.0),
        Some(k) => {
            let e = e2.sqrt();
            (k.loss(e), k.weight(e))
        }
    };
    let cost = w * loss;
    let s = (w * kernel_weight).sqrt();
    if s != 1.0 {
        r.iter_mut().for_each(|x| *x *= s);
    }
    let nonfinite = |what| FactorError::NonFinite {
        kind: f.kind(),
        keys: format_keys(f.keys()),
        what,
    };
    if !r.iter().all(|x| x.is_finite()) || !cost.is_finite() {
        return Err(nonfinite("residual"));
    }
    if let Some(j) = j {
        noise.whiten_jacobian(j);
        if s != 1.0 {
            j.iter_mut().for_each(|x| *x *= s);
        }
        if !j.iter().all(|x| x.is_finite()) {
            return Err(nonfinite("jacobian"));
        }
    }
    Ok(cost)
}

/// Linearises: writes the whitened, weighted residual `√s W r` and Jacobian `√s W J` (`s` the
/// weight times the kernel's IRLS weight) and returns the factor's cost `w ρ(‖W r‖)`.
pub fn linearize(
    f: &dyn Factor,
    values: &Values,
    residual: &mut [f64],
    jacobian: &mut [f64],
) -> Result<f64, FactorError> {
    check_len("residual", f.dim(), residual.len())?;
    check_len(
        "jacobian",
        f.dim() * jacobian_cols(f, values)?,
        jacobian.len(),
    )?;
    evaluate_whitened(f, values, residual, Some(jacobian))
}

/// Writes the whitened, weighted residual `√s W r` (and Jacobian `√s W J` when given, sized
/// by the caller: `dim() × Σ_k dim(key_k)`) and returns the cost `w ρ(‖W r‖)`; only the
/// residual length is checked. Without a Jacobian, `residual` is scratch of length `dim()`.
pub fn evaluate_whitened(
    f: &dyn Factor,
    values: &Values,
    residual: &mut [f64],
    mut jacobian: Option<&mut [f64]>,
) -> Result<f64, FactorError> {
    check_len("residual", f.dim(), residual.len())?;
    f.evaluate(values, residual, jacobian.as_deref_mut())?;
    finish(f, residual, jacobian)
}

/// The factor's cost (allocates a residual; use [`evaluate_whitened`] in loops).
pub fn error(f: &dyn Factor, values: &Values) -> Result<f64, FactorError> {
    let mut r = vec![0.0; f.dim()];
    evaluate_whitened(f, values, &mut r, None)
}

fn check_len(what: &'static str, expected: usize, found: usize) -> Result<(), FactorError> {
    if expected == found {
        Ok(())
    } else {
        Err(FactorError::Buffer {
            what,
            expected,
            found,
        })
    }
}

/// Writes an `R × C` block at column offset `col` of a column-major Jacobian with `R` rows.
pub fn put_block<const R: usize, const C: usize>(
    j: &mut [f64],
    col: usize,
    m: &SMatrix<f64, R, C>,
) {
    j[col * R..(col + C) * R].copy_from_slice(m.as_slice());
}

/// Checks that every entry is finite, naming the field otherwise.
pub fn check_finite(field: &str, xs: &[f64]) -> Result<(), FactorError> {
    match xs.iter().position(|x| !x.is_finite()) {
        None => Ok(()),
        Some(i) => Err(FactorError::Invalid {
            field: field.to_string(),
            reason: format!("component {i} is {}, expected a finite number", xs[i]),
        }),
    }
}
