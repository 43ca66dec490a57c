//! A compass (magnetometer heading) on a Pose3: `r = wrap(ψ(R) − z)`, `ψ = atan2(R₁₀, R₀₀)` the
//! yaw of `R = Rz(ψ) Ry(θ) Rx(φ)`. With `R ← R Exp(ω)` the first column changes by
//! `−R ⌊e₁⌋× ω`: `∂R₀₀/∂ω = [0, −R₀₂, R₀₁]`, `∂R₁₀/∂ω = [0, −R₁₂, R₁₁]`,
//! `∂ψ/∂ω = (R₀₀ ∂R₁₀ − R₁₀ ∂R₀₀)/(R₀₀² + R₁₀²)`; zero on the translation, and zero at pitch
//! ±90° (`R₀₀² + R₁₀² < 10⁻¹²`), where the heading is undefined.

use fg_core::manifold::wrap_angle;
use fg_core::{random, FactorError, Inputs, JacobiansOut, Model, Pose3, Rot3, Schema};
use nalgebra::Vector1;
use serde::{Deserialize, Serialize};

#[derive(Clone, Debug, Serialize, Deserialize, Schema)]
#[serde(deny_unknown_fields)]
pub struct Compass {
    /// Measured heading (rad), counter-clockwise from the world x axis.
    pub heading: f64,
}

/// Example plugin: compass heading of a Pose3
#[fg_core::model(vars = (Pose3,), sigmas = [0.05])]
impl Model for Compass {
    fn residual(&self, (x,): Inputs<'_, Self>, j: JacobiansOut<'_, Self>) -> Vector1<f64> {
        let m = x.rot.matrix();
        let n2 = m[(0, 0)].powi(2) + m[(1, 0)].powi(2);
        if let (Some((h,)), true) = (j, n2 > 1e-12) {
            h[1] = (-m[(0, 0)] * m[(1, 2)] + m[(1, 0)] * m[(0, 2)]) / n2;
            h[2] = (m[(0, 0)] * m[(1, 1)] - m[(1, 0)] * m[(0, 1)]) / n2;
        }
        Vector1::new(wrap_angle(m[(1, 0)].atan2(m[(0, 0)]) - self.heading))
    }

    fn validate(&self) -> Result<(), FactorError> {
        fg_core::factor::check_finite("measurement.heading", &[self.heading])
    }

    fn sample(rng: &mut dyn rand::RngCore) -> (Self, (Pose3,)) {
        let (roll, yaw) = (random::heading(rng), random::heading(rng));
        let rot = Rot3::from_rpy(roll, random::uniform(rng, -1.3, 1.3), yaw); // |pitch| < 75°
        let heading = wrap_angle(yaw + random::uniform(rng, -0.5, 0.5));
        (Self { heading }, (Pose3::new(rot, random::point3(rng)),))
    }
}

fg_core::register_model!("compass_pose3" => Compass);
