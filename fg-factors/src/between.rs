//! Between factors: odometry, the paper's local state estimation (eqs. 9-20), and the
//! pose-graph edge.
//!
//! `r = chart(Z⁻¹ · T_i⁻¹ T_j)`, zero at a perfect fit (NOTES item 5: the paper's eq. 12 with
//! the measured relative pose `Z = T_{k−1}⁻¹ T_k`). The chart is `lie` (full SE(3)/SE(2) log,
//! GTSAM's) or `product` (`[Log(R); t]`, the paper's). Jacobians are with respect to right
//! perturbations `T ← T Exp(δ)`: `∂r/∂δ_j = H_E`, `∂r/∂δ_i = −H_E Ad(T_j⁻¹ T_i)`, `H_E` the
//! chart's derivative at `E = Z⁻¹ T_i⁻¹ T_j`.

use fg_core::factor::{put_block, Factor, FactorError};
use fg_core::registry::{Capabilities, FieldDoc};
use fg_core::{random, FactorKind, Key, NoiseModel, Pose2, Pose3, PoseChart, RobustKernel, Values};
use rand::RngCore;
use serde::{Deserialize, Serialize};

use crate::common::{docs, pick_noise, PoseConfig2, PoseConfig3};

/// A measured relative pose between two keys.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PoseMeasurement<P> {
    pub keys: [Key; 2],
    /// `T_i⁻¹ T_j` as measured.
    pub z: P,
    #[serde(default)]
    pub noise: Option<NoiseModel>,
}

const MEASUREMENT_FIELDS: &[FieldDoc] = &[
    docs::KEYS2,
    FieldDoc {
        name: "z",
        ty: "pose",
        default: "required",
        doc: "measured T_i^-1 T_j",
    },
    docs::NOISE_OVERRIDE,
];

/// SE(3) between factor.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BetweenPose3 {
    pub keys: [Key; 2],
    pub z: Pose3,
    pub noise: NoiseModel,
    pub chart: PoseChart,
    pub robust: Option<RobustKernel>,
}

pub(crate) const CONFIG_FIELDS_3: &[FieldDoc] = &[
    FieldDoc {
        name: "noise",
        ty: "noise model",
        default: "{\"type\": \"diagonal\", \"sigmas\": [0.01, 0.01, 0.01, 0.01, 0.01, 0.01]}",
        doc: "6-D noise on [rotation (rad); translation (m)]",
    },
    docs::CHART,
    docs::ROBUST,
];

pub(crate) const CONFIG_FIELDS_2: &[FieldDoc] = &[
    FieldDoc {
        name: "noise",
        ty: "noise model",
        default: "{\"type\": \"diagonal\", \"sigmas\": [0.01, 0.01, 0.01]}",
        doc: "3-D noise on [x (m), y (m), theta (rad)]",
    },
    docs::CHART,
    docs::ROBUST,
];

#[typetag::serde(name = "between_pose3")]
impl Factor for BetweenPose3 {
    fg_core::factor_common!(6);

    fn evaluate(
        &self,
        values: &Values,
        r: &mut [f64],
        j: Option<&mut [f64]>,
    ) -> Result<(), FactorError> {
        let xi: &Pose3 = values.get(self.keys[0])?;
        let xj: &Pose3 = values.get(self.keys[1])?;
        let Some(j) = j else {
            r.copy_from_slice(xi.between_residual(xj, &self.z, self.chart).as_slice());
            return Ok(());
        };
        let (e, hi, hj) = xi.between_error(xj, &self.z, self.chart);
        r.copy_from_slice(e.as_slice());
        put_block(j, 0, &hi);
        put_block(j, 6, &hj);
        Ok(())
    }

    fn validate(&self) -> Result<(), FactorError> {
        Ok(())
    }
}

impl FactorKind for BetweenPose3 {
    const NAME: &'static str = "between_pose3";
    const DESCRIPTION: &'static str =
        "SE(3) odometry / local state estimation / pose-graph edge: chart(Z^-1 T_i^-1 T_j)";
    const CONFIG_FIELDS: &'static [FieldDoc] = CONFIG_FIELDS_3;
    const MEASUREMENT_FIELDS: &'static [FieldDoc] = MEASUREMENT_FIELDS;
    type Config = PoseConfig3;
    type Measurement = PoseMeasurement<Pose3>;

    fn from_parts(c: PoseConfig3, m: Self::Measurement) -> Result<Self, FactorError> {
        Ok(Self {
            keys: m.keys,
            z: m.z,
            noise: pick_noise(c.noise, m.noise),
            chart: c.chart,
            robust: c.robust,
        })
    }

    fn sample(rng: &mut dyn RngCore) -> (Self::Measurement, Values) {
        let (xi, xj) = (random::pose3(rng), random::pose3(rng));
        // The error E = Z⁻¹ T_i⁻¹ T_j is drawn from the rotation mixture, so Log is exercised
        // near the identity and near π.
        let e = random::pose3(rng);
        let z = xi.between(&xj).compose(&e.inverse());
        let keys = [Key::pose(0, 0), Key::pose(0, 1)];
        let mut v = Values::new();
        v.set(keys[0], xi);
        v.set(keys[1], xj);
        (
            PoseMeasurement {
                keys,
                z,
                noise: None,
            },
            v,
        )
    }
}

fg_core::register_factor!(BetweenPose3);

/// SE(2) between factor.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BetweenPose2 {
    pub keys: [Key; 2],
    pub z: Pose2,
    pub noise: NoiseModel,
    pub chart: PoseChart,
    pub robust: Option<RobustKernel>,
}

#[typetag::serde(name = "between_pose2")]
impl Factor for BetweenPose2 {
    fg_core::factor_common!(3);

    fn evaluate(
        &self,
        values: &Values,
        r: &mut [f64],
        j: Option<&mut [f64]>,
    ) -> Result<(), FactorError> {
        let xi: &Pose2 = values.get(self.keys[0])?;
        let xj: &Pose2 = values.get(self.keys[1])?;
        let (e, hi, hj) = xi.between_error(xj, &self.z, self.chart);
        r.copy_from_slice(e.as_slice());
        if let Some(j) = j {
            put_block(j, 0, &hi);
            put_block(j, 3, &hj);
        }
        Ok(())
    }

    fn validate(&self) -> Result<(), FactorError> {
        Ok(())
    }
}

impl FactorKind for BetweenPose2 {
    const NAME: &'static str = "between_pose2";
    const DESCRIPTION: &'static str = "SE(2) odometry / pose-graph edge: chart(Z^-1 T_i^-1 T_j)";
    const CONFIG_FIELDS: &'static [FieldDoc] = CONFIG_FIELDS_2;
    const MEASUREMENT_FIELDS: &'static [FieldDoc] = MEASUREMENT_FIELDS;
    const CAPABILITIES: Capabilities = Capabilities::pose3("between_pose3");
    type Config = PoseConfig2;
    type Measurement = PoseMeasurement<Pose2>;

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
        let e = random::pose2(rng);
        let z = xi.between(&xj).compose(&e.inverse());
        let keys = [Key::pose(0, 0), Key::pose(0, 1)];
        let mut v = Values::new();
        v.set(keys[0], xi);
        v.set(keys[1], xj);
        (
            PoseMeasurement {
                keys,
                z,
                noise: None,
            },
            v,
        )
    }
}

fg_core::register_factor!(BetweenPose2);
