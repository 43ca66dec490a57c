//! Pieces shared by the factor families: the pose settings, guards.

use fg_core::{FactorError, PoseChart};
use serde::{Deserialize, Serialize};

/// Below this distance (m) range and direction factors are singular (`d → 0`): the unit
/// direction is taken as zero, so the residual stays finite (`−z`) and the Jacobian is zero;
/// the factor then exerts no force until the solver separates the two positions.
pub const MIN_DISTANCE: f64 = 1e-9;

/// Settings of the pose factors (between and prior) besides noise and kernel: the residual
/// chart, `lie` by default.
#[derive(Clone, Debug, Default, Serialize, Deserialize, fg_core::Schema)]
#[serde(default, deny_unknown_fields)]
pub struct PoseSettings {
    /// Residual chart: lie = full Lie log (se3/se2), product = [Log(R); t] (so3xr3/so2xr2).
    #[schema(ty = "\"lie\" | \"product\"")]
    pub chart: PoseChart,
}

/// A measured range must be finite and non-negative.
pub(crate) fn check_range(range: f64) -> Result<(), FactorError> {
    match range.is_finite() && range >= 0.0 {
        true => Ok(()),
        false => Err(FactorError::Invalid {
            field: "measurement.range".into(),
            reason: format!("must be finite and non-negative, got {range}"),
        }),
    }
}

/// A unit 3-vector from a measured direction: finite, and of norm 1 to 1e-3 (renormalised).
pub(crate) fn unit_direction(
    field: &str,
    z: [f64; 3],
) -> Result<nalgebra::Vector3<f64>, FactorError> {
    fg_core::factor::check_finite(field, &z)?;
    let v = nalgebra::Vector3::from(z);
    let n = v.norm();
    if (n - 1.0).abs() > 1e-3 {
        return Err(FactorError::Invalid {
            field: field.to_string(),
            reason: format!("must be a unit vector, has norm {n}"),
        });
    }
    Ok(v / n)
}
