//! An example third-party sensor plugin: a compass (magnetometer heading) on a Pose3.
//!
//! It lives outside the framework's crates and touches none of them: a typed model, one
//! registration line, and `fgrcl plugins`, `fgrcl check-jacobians`, the registry sweep and
//! configs know `compass_pose3`.
//!
//! `r = wrap(ψ(R) − z)`, `ψ = atan2(R₁₀, R₀₀)` the yaw of `R = Rz(ψ) Ry(θ) Rx(φ)`. With the
//! right perturbation `R ← R Exp(ω)`, the first column changes by `−R ⌊e₁⌋× ω`, so
//! `∂R₀₀/∂ω = [0, −R₀₂, R₀₁]`, `∂R₁₀/∂ω = [0, −R₁₂, R₁₁]` and
//! `∂ψ/∂ω = (R₀₀ ∂R₁₀ − R₁₀ ∂R₀₀)/(R₀₀² + R₁₀²)`; zero on the translation. At pitch ±90° the
//! heading is undefined (`R₀₀² + R₁₀² < 10⁻¹²`): the Jacobian is then zero.

use std::borrow::Cow;

use fg_core::factor::{check_finite, FactorError};
use fg_core::manifold::wrap_angle;
use fg_core::typed::{Inputs, Jacobians, NoConfig};
use fg_core::{random, FieldDoc, Model, Pose3};
use nalgebra::Vector1;
use serde::{Deserialize, Serialize};

/// One heading reading.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Compass {
    /// Measured heading (rad), counter-clockwise from the world x axis.
    pub heading: f64,
}

impl Model for Compass {
    type Vars = (Pose3,);
    type Residual = Vector1<f64>;
    type Config = NoConfig;
    type Measurement = Self;
    const DESCRIPTION: &'static str =
        "Example plugin: compass heading of a Pose3, wrap(yaw(R) - z)";
    const SIGMAS: &'static [f64] = &[0.05];
    const MEASUREMENT_FIELDS: &'static [FieldDoc] = &[FieldDoc {
        name: "heading",
        ty: "f64",
        default: Cow::Borrowed("required"),
        doc: "measured heading (rad)",
    }];

    fn from_parts(_: &NoConfig, m: Self) -> Result<Self, FactorError> {
        Ok(m)
    }

    fn residual(&self, (x,): Inputs<'_, Self>, j: Option<&mut Jacobians<Self>>) -> Vector1<f64> {
        let m = x.rot.matrix();
        let n2 = m[(0, 0)].powi(2) + m[(1, 0)].powi(2);
        if let (Some((h,)), true) = (j, n2 > 1e-12) {
            let d00 = [0.0, -m[(0, 2)], m[(0, 1)]];
            let d10 = [0.0, -m[(1, 2)], m[(1, 1)]];
            for k in 0..3 {
                h[k] = (m[(0, 0)] * d10[k] - m[(1, 0)] * d00[k]) / n2;
            }
        }
        Vector1::new(wrap_angle(m[(1, 0)].atan2(m[(0, 0)]) - self.heading))
    }

    fn validate(&self) -> Result<(), FactorError> {
        check_finite("measurement.heading", &[self.heading])
    }

    fn sample(rng: &mut dyn rand::RngCore) -> (Self, (Pose3,)) {
        let x = random::pose3(rng);
        let heading = wrap_angle(x.rot.yaw() + random::uniform(rng, -0.5, 0.5));
        (Self { heading }, (x,))
    }
}

fg_core::register_model!("compass_pose3" => Compass);

/// The compass factor.
pub type CompassPose3 = fg_core::Typed<Compass>;

/// Call once from a binary so the linker keeps the registration.
#[inline(never)]
pub fn link() {
    std::hint::black_box(Compass { heading: 0.0 });
}
