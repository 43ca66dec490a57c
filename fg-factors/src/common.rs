//! Pieces shared by the factor families: configurations, measurement wrappers, guards.

use fg_core::{FactorError, NoiseModel, PoseChart, RobustKernel};
use serde::{Deserialize, Serialize};

/// Below this distance (m) range and direction factors are singular (`d → 0`): the unit
/// direction is taken as zero, so the residual stays finite (`−z`) and the Jacobian is zero;
/// the factor then exerts no force until the solver separates the two positions.
pub const MIN_DISTANCE: f64 = 1e-9;

/// Configuration of pose factors (between and prior): noise, residual chart, kernel.
/// Defaults: diagonal noise with `σ = 0.01` on every axis (rad, m), the `lie` chart, no kernel.
macro_rules! pose_config {
    ($(#[$m:meta])* $name:ident, $d:literal) => {
        $(#[$m])*
        #[derive(Clone, Debug, Serialize, Deserialize)]
        #[serde(default, deny_unknown_fields)]
        pub struct $name {
            pub noise: NoiseModel,
            pub chart: PoseChart,
            pub robust: Option<RobustKernel>,
        }

        impl Default for $name {
            fn default() -> Self {
                Self { noise: diag(&[0.01; $d]), chart: PoseChart::Lie, robust: None }
            }
        }
    };
}

pose_config!(
    /// Pose3 factor settings (6-D tangent `[ω; v]`).
    PoseConfig3,
    6
);
pose_config!(
    /// Pose2 factor settings (3-D tangent `[x, y, θ]`).
    PoseConfig2,
    3
);

/// Defines a configuration with only `noise` (defaulting to the given sigmas) and `robust`.
macro_rules! noise_config {
    ($(#[$m:meta])* $name:ident, $sigmas:expr) => {
        $(#[$m])*
        #[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
        #[serde(default, deny_unknown_fields)]
        pub struct $name {
            pub noise: fg_core::NoiseModel,
            pub robust: Option<fg_core::RobustKernel>,
        }

        impl Default for $name {
            fn default() -> Self {
                Self { noise: $crate::common::diag(&$sigmas), robust: None }
            }
        }
    };
}
pub(crate) use noise_config;

/// A diagonal noise model from constant, positive sigmas.
pub(crate) fn diag(sigmas: &[f64]) -> NoiseModel {
    match NoiseModel::diagonal(sigmas) {
        Ok(n) => n,
        Err(_) => unreachable!("constant default sigmas are positive"),
    }
}

/// The measurement's noise if it has one, else the configuration's.
pub(crate) fn pick_noise(config: NoiseModel, measured: Option<NoiseModel>) -> NoiseModel {
    measured.unwrap_or(config)
}

/// An association weight must lie in `[0, 1]`.
pub(crate) fn check_weight(w: f64) -> Result<(), FactorError> {
    if (0.0..=1.0).contains(&w) {
        Ok(())
    } else {
        Err(FactorError::Invalid {
            field: "measurement.weight".into(),
            reason: format!("must be in [0, 1], got {w}"),
        })
    }
}

pub(crate) fn default_weight() -> f64 {
    1.0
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

/// Documentation rows shared by configurations.
pub(crate) mod docs {
    use fg_core::FieldDoc;

    pub const CHART: FieldDoc = FieldDoc {
        name: "chart",
        ty: "\"lie\" | \"product\"",
        default: "\"lie\"",
        doc: "residual chart: lie = full Lie log (se3/se2), product = [Log(R); t] (so3xr3/so2xr2)",
    };
    pub const ROBUST: FieldDoc = FieldDoc {
        name: "robust",
        ty: "null | {type: huber|cauchy|tukey|geman_mcclure|dcs, k|c|phi}",
        default: "null",
        doc: "robust kernel on the whitened residual norm",
    };
    pub const NOISE_OVERRIDE: FieldDoc = FieldDoc {
        name: "noise",
        ty: "noise model",
        default: "null",
        doc: "overrides the configuration's noise for this measurement",
    };
    pub const WEIGHT: FieldDoc = FieldDoc {
        name: "weight",
        ty: "f64 in [0, 1]",
        default: "1.0",
        doc: "association weight scaling the information",
    };
    pub const KEYS2: FieldDoc = FieldDoc {
        name: "keys",
        ty: "[key, key]",
        default: "required",
        doc: "the two variables, e.g. [\"x0:4\", \"x0:5\"]",
    };
    pub const KEY: FieldDoc = FieldDoc {
        name: "key",
        ty: "key",
        default: "required",
        doc: "the variable, e.g. \"x0:0\"",
    };
}
