//! Wheel odometry with an unknown scale, estimated online (self-calibration).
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

use fg_core::factor::{put_block, Factor, FactorError};
use fg_core::manifold::se2::adjoint2;
use fg_core::registry::{Capabilities, FieldDoc};
use fg_core::{
    random, FactorKind, Key, NoiseModel, Point2, Pose2, PoseChart, RobustKernel, Values,
};
use nalgebra::{Matrix3x2, Vector2};
use rand::{Rng, RngCore};
use serde::{Deserialize, Serialize};

use crate::between::CONFIG_FIELDS_2;
use crate::common::{pick_noise, PoseConfig2};

/// Raw odometry between two poses, with the key of the robot's scale variable.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ScaledOdometryMeasurement {
    /// `[x_i, x_j, c]`.
    pub keys: [Key; 3],
    /// `T_i⁻¹ T_j` as the wheels measured it (unscaled).
    pub z: Pose2,
    #[serde(default)]
    pub noise: Option<NoiseModel>,
}

/// SE(2) odometry with a per-robot `[forward, yaw]` scale variable.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BetweenPose2Scaled {
    pub keys: [Key; 3],
    pub z: Pose2,
    pub noise: NoiseModel,
    pub chart: PoseChart,
    pub robust: Option<RobustKernel>,
}

impl BetweenPose2Scaled {
    /// `Z(c)`: the measured motion scaled by `c = [s_f, s_θ]`.
    pub fn scaled(z: &Pose2, c: &Point2) -> Pose2 {
        Pose2::new(c.x * z.t.x, c.x * z.t.y, c.y * z.theta)
    }
}

#[typetag::serde(name = "between_pose2_scaled")]
impl Factor for BetweenPose2Scaled {
    fg_core::factor_common!(3);

    fn evaluate(
        &self,
        values: &Values,
        r: &mut [f64],
        j: Option<&mut [f64]>,
    ) -> Result<(), FactorError> {
        let xi: &Pose2 = values.get(self.keys[0])?;
        let xj: &Pose2 = values.get(self.keys[1])?;
        let c: &Point2 = values.get(self.keys[2])?;
        let zc = Self::scaled(&self.z, c);
        let (e, hi, hj) = xi.between_error(xj, &zc, self.chart);
        r.copy_from_slice(e.as_slice());
        if let Some(j) = j {
            let err = zc.between(&xi.between(xj));
            let (s, co) = zc.theta.sin_cos();
            let t = Vector2::new(
                co * self.z.t.x + s * self.z.t.y,
                -s * self.z.t.x + co * self.z.t.y,
            );
            let dz = Matrix3x2::new(t.x, 0.0, t.y, 0.0, 0.0, self.z.theta);
            let hc = -hj * adjoint2(&err.inverse()) * dz;
            put_block(j, 0, &hi);
            put_block(j, 3, &hj);
            put_block(j, 6, &hc);
        }
        Ok(())
    }

    fn validate(&self) -> Result<(), FactorError> {
        Ok(())
    }
}

impl FactorKind for BetweenPose2Scaled {
    const NAME: &'static str = "between_pose2_scaled";
    const DESCRIPTION: &'static str =
        "SE(2) wheel odometry with an estimated [forward, yaw] scale c: chart(Z(c)^-1 T_i^-1 T_j)";
    const CAPABILITIES: Capabilities = Capabilities {
        scale_key: true,
        ..Capabilities::NONE
    };
    const CONFIG_FIELDS: &'static [FieldDoc] = CONFIG_FIELDS_2;
    const MEASUREMENT_FIELDS: &'static [FieldDoc] = &[
        FieldDoc {
            name: "keys",
            ty: "[key, key, key]",
            default: "required",
            doc: "[x_i, x_j, c]: the two poses and the robot's scale variable (point2)",
        },
        FieldDoc {
            name: "z",
            ty: "pose2",
            default: "required",
            doc: "measured T_i^-1 T_j, unscaled",
        },
        crate::common::docs::NOISE_OVERRIDE,
    ];
    type Config = PoseConfig2;
    type Measurement = ScaledOdometryMeasurement;

    fn from_parts(c: PoseConfig2, m: Self::Measurement) -> Result<Self, FactorError> {
        Ok(Self {
            keys: m.keys,
            z: m.z,
            noise: pick_noise(c.noise, m.noise),
            chart: c.chart,
            robust: c.robust,
        })
    }

    fn sample(rng: &mut dyn RngCore) -> (Self::Measurement, Values) {
        let (xi, xj) = (random::pose2(rng), random::pose2(rng));
        let c = Point2::new(rng.random_range(0.6..1.4), rng.random_range(0.6..1.4));
        let z = random::pose2(rng);
        let keys = [
            Key::pose(0, 0),
            Key::pose(0, 1),
            Key::symbol('c', 0).expect("valid key"),
        ];
        let mut v = Values::new();
        v.set(keys[0], xi);
        v.set(keys[1], xj);
        v.set(keys[2], c);
        (
            ScaledOdometryMeasurement {
                keys,
                z,
                noise: None,
            },
            v,
        )
    }
}

fg_core::register_factor!(BetweenPose2Scaled);
