//! A linearised Gaussian prior on several variables, the factor that marginalisation leaves
//! on the Markov blanket of the variables it removes (GTSAM's `LinearContainerFactor`, in
//! square-root form):
//!
//! `r = R δ + e`, `δ = [local(x̄_1, x_1); …; local(x̄_n, x_n)]`,
//!
//! so `½‖r‖² = ½ δᵀ(RᵀR)δ + (Rᵀe)ᵀδ + ½‖e‖²` reproduces the marginal's information `RᵀR` and
//! gradient `Rᵀe` at the linearisation point `x̄`. Block `k` of the Jacobian is
//! `R_{:,k} · ∂local(x̄_k, x_k ⊕ d)/∂d` (`Jr⁻¹` of the offset for poses and rotations, `I` for
//! points), or, with [`PriorJacobian::Transported`], `R_{:,k} · Ad(x̄_k⁻¹ x_k)` for poses and
//! rotations. `R` and `e` are already whitened: the noise model is the identity.

use fg_core::factor::{check_finite, Factor, FactorError, FactorResult};
use fg_core::{random, FactorKind, Key, NoiseModel, RobustKernel, Schema, Value, Values};
use nalgebra::{DMatrix, DVector};
use rand::RngCore;
use serde::{Deserialize, Serialize};

/// How the Jacobian blocks of pose and rotation keys are formed.
///
/// A rigid transform `g = Exp(ξ)` of the whole estimate (the gauge of relative measurements)
/// moves key `k` by the tangent `Ad(x_k⁻¹) ξ`. Relative factors linearised at `x` give it zero
/// information. `Exact` blocks, `R_k Jr⁻¹(d_k)` with `d_k = local(x̄_k, x_k)`, give it
/// `R_k Jl⁻¹(d_k) Ad(x̄_k⁻¹) ξ`, which for `d_k ≠ 0` is more than the marginal had on it at
/// `x̄`: relinearising the factors around the prior invents information on the gauge (the
/// inconsistency first-estimate Jacobians also cure). `Transported` blocks, `R_k Ad(x̄_k⁻¹ x_k)`
/// (the exact block with `Jl⁻¹(d_k)` taken as `I`, equal to it at `x = x̄`), give it
/// `R_k Ad(x̄_k⁻¹) ξ` exactly, whatever the offset: what the marginal had.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PriorJacobian {
    /// The derivative of the residual.
    #[default]
    Exact,
    /// The gauge-consistent block `R_k Ad(x̄_k⁻¹ x_k)`; points and vectors as `Exact`.
    Transported,
}

impl PriorJacobian {
    fn is_exact(&self) -> bool {
        *self == Self::Exact
    }
}

/// The prior as it is written: keys, linearisation point, `R` (rows) and `e`.
#[derive(Clone, Debug, Serialize, Deserialize, Schema)]
#[serde(deny_unknown_fields)]
pub struct LinearizedPriorMeasurement {
    /// The Markov blanket.
    #[schema(ty = "[key, ...]")]
    pub keys: Vec<Key>,
    /// The linearisation point x̄_k, one per key, each a typed value ({"type": "pose3", ...}).
    #[schema(ty = "[typed value, ...]")]
    pub linearization: Vec<Value>,
    /// Square-root information R (m rows of Σ_k dim(x_k) entries), whitened.
    pub r: Vec<Vec<f64>>,
    /// Whitened residual at the linearisation point (m entries).
    pub e: Vec<f64>,
    /// Pose and rotation blocks: R Jr⁻¹(local(x̄, x)), or the gauge-consistent R Ad(x̄⁻¹x).
    #[serde(default, skip_serializing_if = "PriorJacobian::is_exact")]
    #[schema(ty = "\"exact\" | \"transported\"")]
    pub jacobian: PriorJacobian,
}

/// No settings: `R` and `e` are whitened already.
#[derive(Clone, Debug, Default, Serialize, Deserialize, Schema)]
#[serde(deny_unknown_fields)]
pub struct LinearizedPriorConfig {}

#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(
    try_from = "LinearizedPriorMeasurement",
    into = "LinearizedPriorMeasurement"
)]
pub struct LinearizedPrior {
    pub keys: Vec<Key>,
    pub linearization: Vec<Value>,
    pub r: DMatrix<f64>,
    pub e: DVector<f64>,
    pub jacobian: PriorJacobian,
    offsets: Vec<usize>,
    noise: NoiseModel,
    robust: Option<RobustKernel>,
}

impl From<LinearizedPrior> for LinearizedPriorMeasurement {
    fn from(p: LinearizedPrior) -> Self {
        let rows = (0..p.r.nrows())
            .map(|i| p.r.row(i).iter().copied().collect())
            .collect();
        Self {
            keys: p.keys,
            linearization: p.linearization,
            r: rows,
            e: p.e.as_slice().to_vec(),
            jacobian: p.jacobian,
        }
    }
}

impl TryFrom<LinearizedPriorMeasurement> for LinearizedPrior {
    type Error = FactorError;
    fn try_from(m: LinearizedPriorMeasurement) -> Result<Self, FactorError> {
        let rows = m.e.len();
        if m.r.len() != rows {
            return Err(invalid(
                "r",
                format!("{} rows, e has {rows} entries", m.r.len()),
            ));
        }
        let n: usize = m.linearization.iter().map(|v| v.dim()).sum();
        for (i, row) in m.r.iter().enumerate() {
            if row.len() != n {
                return Err(invalid(
                    &format!("r[{i}]"),
                    format!("{} entries, the keys' tangent dimension is {n}", row.len()),
                ));
            }
        }
        let r = DMatrix::from_fn(rows, n, |i, j| m.r[i][j]);
        Self::new(m.keys, m.linearization, r, DVector::from_vec(m.e))
            .map(|p| p.with_jacobian(m.jacobian))
    }
}

fn invalid(field: &str, reason: String) -> FactorError {
    FactorError::Invalid {
        field: format!("measurement.{field}"),
        reason,
    }
}

impl LinearizedPrior {
    /// From its parts, checked: one linearisation value per key, `R` with `e.len()` rows and
    /// `Σ_k dim(x̄_k)` columns, finite entries.
    pub fn new(
        keys: Vec<Key>,
        linearization: Vec<Value>,
        r: DMatrix<f64>,
        e: DVector<f64>,
    ) -> Result<Self, FactorError> {
        if keys.is_empty() {
            return Err(invalid("keys", "at least one key is needed".into()));
        }
        if linearization.len() != keys.len() {
            return Err(invalid(
                "linearization",
                format!("{} values for {} keys", linearization.len(), keys.len()),
            ));
        }
        let mut offsets = vec![0];
        for v in &linearization {
            offsets.push(offsets.last().unwrap() + v.dim());
        }
        let n = *offsets.last().unwrap();
        let rows = e.len();
        if rows == 0 {
            return Err(invalid("e", "at least one row is needed".into()));
        }
        if r.nrows() != rows || r.ncols() != n {
            return Err(invalid(
                "r",
                format!(
                    "{}×{}, expected {rows}×{n} (rows of e × the keys' tangent dimension)",
                    r.nrows(),
                    r.ncols()
                ),
            ));
        }
        if let Some(i) = (0..rows).find(|&i| r.row(i).iter().any(|x| !x.is_finite())) {
            let row: Vec<f64> = r.row(i).iter().copied().collect();
            check_finite(&format!("measurement.r[{i}]"), &row)?;
        }
        check_finite("measurement.e", e.as_slice())?;
        let noise = NoiseModel::isotropic(rows, 1.0)?;
        Ok(Self {
            keys,
            linearization,
            r,
            e,
            jacobian: PriorJacobian::Exact,
            offsets,
            noise,
            robust: None,
        })
    }

    pub fn with_jacobian(mut self, jacobian: PriorJacobian) -> Self {
        self.jacobian = jacobian;
        self
    }

    /// `∂r_k/∂x_k` without `R`: the chart's derivative, or the transport `Ad(x̄⁻¹x)`.
    fn block(&self, key: Key, xbar: &Value, x: &Value) -> Result<DMatrix<f64>, FactorError> {
        use fg_core::manifold::{adjoint, adjoint2};
        let dense = |m: &[f64], n: usize| DMatrix::from_column_slice(n, n, m);
        if self.jacobian == PriorJacobian::Transported {
            match (xbar, x) {
                (Value::Pose2(a), Value::Pose2(b)) => {
                    return Ok(dense(adjoint2(&a.between(b)).as_slice(), 3))
                }
                (Value::Pose3(a), Value::Pose3(b)) => {
                    return Ok(dense(adjoint(&a.between(b)).as_slice(), 6))
                }
                (Value::Rot3(a), Value::Rot3(b)) => {
                    return Ok(dense(a.between(b).matrix().as_slice(), 3))
                }
                _ => {}
            }
        }
        Ok(xbar
            .local_jacobian(x)
            .ok_or(fg_core::ValuesError::WrongType {
                key,
                expected: xbar.kind(),
                found: x.kind(),
            })?)
    }
}

impl Factor for LinearizedPrior {
    fn kind(&self) -> &'static str {
        Self::NAME
    }
    fn keys(&self) -> &[Key] {
        &self.keys
    }
    fn dim(&self) -> usize {
        self.e.len()
    }
    fn noise(&self) -> &NoiseModel {
        &self.noise
    }
    fn robust(&self) -> Option<&RobustKernel> {
        self.robust.as_ref()
    }
    fn clone_box(&self) -> Box<dyn Factor> {
        Box::new(self.clone())
    }

    fn evaluate(&self, values: &Values, res: &mut [f64], jac: Option<&mut [f64]>) -> FactorResult {
        let n = *self.offsets.last().unwrap_or(&0);
        let mut delta = DVector::zeros(n);
        for (k, (&key, xbar)) in self.keys.iter().zip(&self.linearization).enumerate() {
            let x = values.value(key)?;
            let d = xbar.local(x).ok_or(fg_core::ValuesError::WrongType {
                key,
                expected: xbar.kind(),
                found: x.kind(),
            })?;
            delta.rows_mut(self.offsets[k], d.len()).copy_from(&d);
        }
        let r = &self.r * &delta + &self.e;
        res.copy_from_slice(r.as_slice());
        if let Some(jac) = jac {
            let m = self.e.len();
            for (k, (&key, xbar)) in self.keys.iter().zip(&self.linearization).enumerate() {
                let dl = self.block(key, xbar, values.value(key)?)?;
                let (o, d) = (self.offsets[k], dl.nrows());
                let block = self.r.columns(o, d) * dl;
                jac[o * m..(o + d) * m].copy_from_slice(block.as_slice());
            }
        }
        Ok(())
    }

    fn validate(&self) -> Result<(), FactorError> {
        Ok(())
    }
}

impl FactorKind for LinearizedPrior {
    const NAME: &'static str = "linearized_prior";
    const DESCRIPTION: &'static str =
        "Linearised Gaussian prior left by marginalisation: R [local(xbar_k, x_k)] + e";
    type Config = LinearizedPriorConfig;
    type Measurement = LinearizedPriorMeasurement;

    fn from_parts(
        _: LinearizedPriorConfig,
        m: LinearizedPriorMeasurement,
    ) -> Result<Self, FactorError> {
        Self::try_from(m)
    }

    fn sample(rng: &mut dyn RngCore) -> (LinearizedPriorMeasurement, Values) {
        let keys = vec![Key::pose(0, 4), Key::pose(1, 4), Key::landmark(2)];
        let xbar = vec![
            Value::Pose3(random::pose3(rng)),
            Value::Pose2(random::pose2(rng)),
            Value::Point2(random::point2(rng)),
        ];
        let mut values = Values::new();
        for (&k, x) in keys.iter().zip(&xbar) {
            let d: Vec<f64> = (0..x.dim()).map(|_| 0.3 * random::normal(rng)).collect();
            values.set_value(k, x.retract(&d));
        }
        let (m, n) = (7, 11);
        let r = (0..m)
            .map(|_| (0..n).map(|_| random::normal(rng)).collect())
            .collect();
        let e = (0..m).map(|_| random::normal(rng)).collect();
        (
            LinearizedPriorMeasurement {
                keys,
                linearization: xbar,
                r,
                e,
                jacobian: PriorJacobian::Exact,
            },
            values,
        )
    }
}

fg_core::register_factor!(LinearizedPrior);
