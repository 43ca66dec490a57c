//! An example third-party sensor plugin: a compass (magnetometer heading) on a Pose3.
//!
//! It lives outside the framework's crates and touches none of them: it implements
//! [`Factor`] and [`FactorKind`], registers itself with `fg_core::register_factor!`, and is
//! then listed by `fgrcl plugins`, checked by `fgrcl check-jacobians` and the registry sweep,
//! and can be named in a config as `compass_pose3`.
//!
//! `r = wrap(ψ(R) − z)`, `ψ = atan2(R₁₀, R₀₀)` the yaw of `R = Rz(ψ) Ry(θ) Rx(φ)`. With the
//! right perturbation `R ← R Exp(ω)`, the first column changes by `−R ⌊e₁⌋× ω`, so
//! `∂R₀₀/∂ω = [0, −R₀₂, R₀₁]`, `∂R₁₀/∂ω = [0, −R₁₂, R₁₁]` and
//! `∂ψ/∂ω = (R₀₀ ∂R₁₀ − R₁₀ ∂R₀₀)/(R₀₀² + R₁₀²)`; zero on the translation. At pitch ±90° the
//! heading is undefined (`R₀₀² + R₁₀² < 10⁻¹²`): the Jacobian is then zero.

use fg_core::factor::{check_finite, Factor, FactorError};
use fg_core::manifold::wrap_angle;
use fg_core::registry::FieldDoc;
use fg_core::{random, FactorKind, Key, NoiseModel, Pose3, RobustKernel, Values};
use rand::RngCore;
use serde::{Deserialize, Serialize};

/// Compass settings.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CompassConfig {
    /// Heading noise (rad); default `σ = 0.05`.
    pub noise: NoiseModel,
    pub robust: Option<RobustKernel>,
}

impl Default for CompassConfig {
    fn default() -> Self {
        let noise = NoiseModel::isotropic(1, 0.05).unwrap_or_else(|_| unreachable!("0.05 > 0"));
        Self {
            noise,
            robust: None,
        }
    }
}

/// One heading reading.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CompassMeasurement {
    pub key: Key,
    /// Measured heading (rad), counter-clockwise from the world x axis.
    pub heading: f64,
}

/// The compass factor.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CompassPose3 {
    pub keys: [Key; 1],
    pub heading: f64,
    pub noise: NoiseModel,
    pub robust: Option<RobustKernel>,
}

#[typetag::serde(name = "compass_pose3")]
impl Factor for CompassPose3 {
    fg_core::factor_common!(1);

    fn evaluate(
        &self,
        values: &Values,
        r: &mut [f64],
        j: Option<&mut [f64]>,
    ) -> Result<(), FactorError> {
        let x: &Pose3 = values.get(self.keys[0])?;
        let m = x.rot.matrix();
        r[0] = wrap_angle(m[(1, 0)].atan2(m[(0, 0)]) - self.heading);
        if let Some(j) = j {
            j.fill(0.0);
            let n2 = m[(0, 0)].powi(2) + m[(1, 0)].powi(2);
            if n2 > 1e-12 {
                let d00 = [0.0, -m[(0, 2)], m[(0, 1)]];
                let d10 = [0.0, -m[(1, 2)], m[(1, 1)]];
                for k in 0..3 {
                    j[k] = (m[(0, 0)] * d10[k] - m[(1, 0)] * d00[k]) / n2;
                }
            }
        }
        Ok(())
    }

    fn validate(&self) -> Result<(), FactorError> {
        check_finite("measurement.heading", &[self.heading])
    }
}

impl FactorKind for CompassPose3 {
    const NAME: &'static str = "compass_pose3";
    const DESCRIPTION: &'static str =
        "Example plugin: compass heading of a Pose3, wrap(yaw(R) - z)";
    const CONFIG_FIELDS: &'static [FieldDoc] = &[
        FieldDoc {
            name: "noise",
            ty: "noise model (1-D)",
            default: "{\"type\": \"isotropic\", \"dim\": 1, \"sigma\": 0.05}",
            doc: "heading noise (rad)",
        },
        FieldDoc {
            name: "robust",
            ty: "robust kernel or null",
            default: "null",
            doc: "robust kernel",
        },
    ];
    const MEASUREMENT_FIELDS: &'static [FieldDoc] = &[
        FieldDoc {
            name: "key",
            ty: "key",
            default: "required",
            doc: "the pose",
        },
        FieldDoc {
            name: "heading",
            ty: "f64",
            default: "required",
            doc: "measured heading (rad)",
        },
    ];
    type Config = CompassConfig;
    type Measurement = CompassMeasurement;

    fn from_parts(c: CompassConfig, m: CompassMeasurement) -> Result<Self, FactorError> {
        Ok(Self {
            keys: [m.key],
            heading: m.heading,
            noise: c.noise,
            robust: c.robust,
        })
    }

    fn sample(rng: &mut dyn RngCore) -> (CompassMeasurement, Values) {
        let x = random::pose3(rng);
        let key = Key::pose(0, 0);
        let heading = wrap_angle(x.rot.yaw() + random::uniform(rng, -0.5, 0.5));
        let mut v = Values::new();
        v.set(key, x);
        (CompassMeasurement { key, heading }, v)
    }
}

fg_core::register_factor!(CompassPose3);

/// Call once from a binary so the linker keeps the registration.
#[inline(never)]
pub fn link() {
    std::hint::black_box(CompassPose3::NAME);
}
