//! Wheel odometry with an unknown scale, estimated online (self-calibration):
//! `between_pose2_scaled`.
//!
//! The wheels measure `z = (x, y, θ)` between two keyframes in their own units; the robot
//! moved `Z(c) = (s_f x, s_f y, s_θ θ)`, with `c = [s_f, s_θ]` (a `Point2` variable per robot:
//! forward scale from the wheel radius, yaw scale from the wheel base):
//!
//! `r = chart(Z(c)⁻¹ · T_i⁻¹ T_j)`.
//!
//! Jacobians with respect to right perturbations of the poses, as for `between_pose2`:
//! `∂r/∂δ_j = H_E`, `∂r/∂δ_i = −H_E Ad(T_j⁻¹ T_i)`, `H_E` the chart's derivative at
//! `E = Z⁻¹ T_i⁻¹ T_j`. A right perturbation of `Z` gives `Exp(−δ) E = E Exp(−Ad(E⁻¹) δ)`, so
//! `∂r/∂δ_Z = −H_E Ad(E⁻¹)`, and `∂δ_Z/∂c = [Rᵀ(x, y)ᵀ 0; 0 θ]` (`R` the rotation of `Z`).

use fg_core::factor::FactorError;
use fg_core::manifold::se2::adjoint2;
use fg_core::typed::{Inputs, JacobiansOut};
use fg_core::{random, Capabilities, Model, Point2, Pose2, PoseChart, Schema};
use nalgebra::{Matrix3x2, Vector2, Vector3};
use rand::{Rng, RngCore};
use serde::{Deserialize, Serialize};

use crate::common::PoseSettings;

/// Raw (unscaled) wheel odometry `z` between two poses.
#[derive(Clone, Debug, Serialize, Deserialize, Schema)]
#[serde(deny_unknown_fields)]
pub struct ScaledBetween {
    /// Measured T_i^-1 T_j, unscaled; the keys are [x_i, x_j, c], c the robot's scale.
    pub z: Pose2,
    /// The configuration's chart.
    #[serde(default)]
    #[schema(skip)]
    pub chart: PoseChart,
}

impl ScaledBetween {
    /// `Z(c)`: the measured motion scaled by `c = [s_f, s_θ]`.
    pub fn scaled(z: &Pose2, c: &Point2) -> Pose2 {
        Pose2::new(c.x * z.t.x, c.x * z.t.y, c.y * z.theta)
    }
}

/// SE(2) wheel odometry with an estimated [forward, yaw] scale c: chart(Z(c)^-1 T_i^-1 T_j)
#[fg_core::model(vars = (Pose2, Pose2, Point2), config = PoseSettings, sigmas = [0.01; 3])]
impl Model for ScaledBetween {
    const CAPABILITIES: Capabilities = Capabilities {
        scale_key: true,
        ..Capabilities::NONE
    };

    fn configure(&mut self, c: &PoseSettings) -> Result<(), FactorError> {
        self.chart = c.chart;
        Ok(())
    }

    fn residual(&self, (xi, xj, c): Inputs<'_, Self>, j: JacobiansOut<'_, Self>) -> Vector3<f64> {
        let zc = Self::scaled(&self.z, c);
        let (e, hi, hj) = xi.between_error(xj, &zc, self.chart);
        if let Some((ji, jj, jc)) = j {
            let err = zc.between(&xi.between(xj));
            let (s, co) = zc.theta.sin_cos();
            let t = Vector2::new(
                co * self.z.t.x + s * self.z.t.y,
                -s * self.z.t.x + co * self.z.t.y,
            );
            let dz = Matrix3x2::new(t.x, 0.0, t.y, 0.0, 0.0, self.z.theta);
            *jc = -hj * adjoint2(&err.inverse()) * dz;
            *ji = hi;
            *jj = hj;
        }
        e
    }

    fn sample(rng: &mut dyn RngCore) -> (Self, (Pose2, Pose2, Point2)) {
        let (xi, xj) = (random::pose2(rng), random::pose2(rng));
        let c = Point2::new(rng.random_range(0.6..1.4), rng.random_range(0.6..1.4));
        (
            Self {
                z: random::pose2(rng),
                chart: PoseChart::Lie,
            },
            (xi, xj, c),
        )
    }
}

fg_core::register_model!("between_pose2_scaled" => ScaledBetween);
