//! Range (UWB) between two robots' positions (paper eqs. 26-30, NOTES item 1).
//!
//! `r = ‖p_j − p_i‖ − z`. With `u = (p_j − p_i)/d`: `∂r/∂p_i = −uᵀ`, `∂r/∂p_j = uᵀ`; through the
//! right perturbation `p ← p + R v` the blocks are `−uᵀR_i` and `uᵀR_j` on `v` and zero on the
//! rotation. Below [`MIN_DISTANCE`] the direction is taken as zero (finite residual, zero
//! Jacobian).

use fg_core::factor::{Factor, FactorError};
use fg_core::registry::{Capabilities, FieldDoc};
use fg_core::{random, FactorKind, Key, NoiseModel, Pose2, Pose3, RobustKernel, Values};
use nalgebra::{Vector2, Vector3};
use rand::RngCore;
use serde::{Deserialize, Serialize};

use crate::common::{docs, noise_config, pick_noise, MIN_DISTANCE};

/// A measured range between two keys.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RangeMeasurement {
    pub keys: [Key; 2],
    /// Measured distance (m); a noisy measurement of a short distance may be negative.
    pub range: f64,
    #[serde(default)]
    pub noise: Option<NoiseModel>,
}

const MEASUREMENT_FIELDS: &[FieldDoc] = &[
    docs::KEYS2,
    FieldDoc {
        name: "range",
        ty: "f64 >= 0",
        default: "required",
        doc: "measured distance (m)",
    },
    docs::NOISE_OVERRIDE,
];

noise_config!(
    /// UWB range settings: `σ = 0.1` m by default.
    RangeConfig,
    [0.1]
);

const CONFIG_FIELDS: &[FieldDoc] = &[
    FieldDoc {
        name: "noise",
        ty: "noise model (1-D)",
        default: "{\"type\": \"diagonal\", \"sigmas\": [0.1]}",
        doc: "range noise (m)",
    },
    docs::ROBUST,
];

fn check_range(z: f64) -> Result<(), FactorError> {
    fg_core::factor::check_finite("measurement.range", &[z])
}

/// The unit direction and distance of `d`, with the zero direction below [`MIN_DISTANCE`].
pub(crate) fn unit3(d: &Vector3<f64>) -> (Vector3<f64>, f64) {
    let n = d.norm();
    if n < MIN_DISTANCE {
        (Vector3::zeros(), n)
    } else {
        (d / n, n)
    }
}

pub(crate) fn unit2(d: &Vector2<f64>) -> (Vector2<f64>, f64) {
    let n = d.norm();
    if n < MIN_DISTANCE {
        (Vector2::zeros(), n)
    } else {
        (d / n, n)
    }
}

/// Range between two Pose3 positions.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RangePose3 {
    pub keys: [Key; 2],
    pub range: f64,
    pub noise: NoiseModel,
    pub robust: Option<RobustKernel>,
}

#[typetag::serde(name = "range_pose3")]
impl Factor for RangePose3 {
    fg_core::factor_common!(1);

    fn evaluate(
        &self,
        values: &Values,
        r: &mut [f64],
        j: Option<&mut [f64]>,
    ) -> Result<(), FactorError> {
        let xi: &Pose3 = values.get(self.keys[0])?;
        let xj: &Pose3 = values.get(self.keys[1])?;
        let (u, d) = unit3(&(xj.t - xi.t));
        r[0] = d - self.range;
        if let Some(j) = j {
            let gi = -(xi.rot.unrotate(&u));
            let gj = xj.rot.unrotate(&u);
            j[..3].fill(0.0);
            j[3..6].copy_from_slice(gi.as_slice());
            j[6..9].fill(0.0);
            j[9..12].copy_from_slice(gj.as_slice());
        }
        Ok(())
    }

    fn validate(&self) -> Result<(), FactorError> {
        check_range(self.range)
    }
}

impl FactorKind for RangePose3 {
    const NAME: &'static str = "range_pose3";
    const DESCRIPTION: &'static str = "UWB range between two Pose3 positions: |p_j - p_i| - z";
    const CONFIG_FIELDS: &'static [FieldDoc] = CONFIG_FIELDS;
    const MEASUREMENT_FIELDS: &'static [FieldDoc] = MEASUREMENT_FIELDS;
    type Config = RangeConfig;
    type Measurement = RangeMeasurement;

    fn from_parts(c: RangeConfig, m: RangeMeasurement) -> Result<Self, FactorError> {
        Ok(Self {
            keys: m.keys,
            range: m.range,
            noise: pick_noise(c.noise, m.noise),
            robust: c.robust,
        })
    }

    fn sample(rng: &mut dyn RngCore) -> (RangeMeasurement, Values) {
        let xi = random::pose3(rng);
        let mut xj = random::pose3(rng);
        xj.t = random::point3_at_distance(rng, &xi.t, 0.5, 20.0);
        let keys = [Key::pose(0, 3), Key::pose(1, 3)];
        let mut v = Values::new();
        v.set(keys[0], xi);
        v.set(keys[1], xj);
        let range = random::uniform(rng, 0.0, 20.0);
        (
            RangeMeasurement {
                keys,
                range,
                noise: None,
            },
            v,
        )
    }
}

fg_core::register_factor!(RangePose3);

/// Range between two Pose2 positions.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RangePose2 {
    pub keys: [Key; 2],
    pub range: f64,
    pub noise: NoiseModel,
    pub robust: Option<RobustKernel>,
}

#[typetag::serde(name = "range_pose2")]
impl Factor for RangePose2 {
    fg_core::factor_common!(1);

    fn evaluate(
        &self,
        values: &Values,
        r: &mut [f64],
        j: Option<&mut [f64]>,
    ) -> Result<(), FactorError> {
        let xi: &Pose2 = values.get(self.keys[0])?;
        let xj: &Pose2 = values.get(self.keys[1])?;
        let (u, d) = unit2(&(xj.t - xi.t));
        r[0] = d - self.range;
        if let Some(j) = j {
            let gi = -(xi.rotation().transpose() * u);
            let gj = xj.rotation().transpose() * u;
            j.copy_from_slice(&[gi.x, gi.y, 0.0, gj.x, gj.y, 0.0]);
        }
        Ok(())
    }

    fn validate(&self) -> Result<(), FactorError> {
        check_range(self.range)
    }
}

impl FactorKind for RangePose2 {
    const NAME: &'static str = "range_pose2";
    const DESCRIPTION: &'static str = "UWB range between two Pose2 positions: |t_j - t_i| - z";
    const CONFIG_FIELDS: &'static [FieldDoc] = CONFIG_FIELDS;
    const MEASUREMENT_FIELDS: &'static [FieldDoc] = MEASUREMENT_FIELDS;
    const CAPABILITIES: Capabilities = Capabilities::pose3("range_pose3");
    type Config = RangeConfig;
    type Measurement = RangeMeasurement;

    fn from_parts(c: RangeConfig, m: RangeMeasurement) -> Result<Self, FactorError> {
        Ok(Self {
            keys: m.keys,
            range: m.range,
            noise: pick_noise(c.noise, m.noise),
            robust: c.robust,
        })
    }

    fn sample(rng: &mut dyn RngCore) -> (RangeMeasurement, Values) {
        let xi = random::pose2(rng);
        let mut xj = random::pose2(rng);
        xj.t = random::point2_at_distance(rng, &xi.t, 0.5, 20.0);
        let keys = [Key::pose(0, 3), Key::pose(1, 3)];
        let mut v = Values::new();
        v.set(keys[0], xi);
        v.set(keys[1], xj);
        let range = random::uniform(rng, 0.0, 20.0);
        (
            RangeMeasurement {
                keys,
                range,
                noise: None,
            },
            v,
        )
    }
}

fg_core::register_factor!(RangePose2);
