//! The camera's detection in 3-D with its range: the body-frame direction and the distance
//! from observer `i` to target `j`, weighted by the association probability `w ∈ [0, 1]`
//! (the Pose3 counterpart of `range_bearing_pose2`).
//!
//! With `d = ‖p_j − p_i‖`, `u = (p_j − p_i)/d`, `P = (I − u uᵀ)/d` and `b̂ = R_iᵀ u`:
//! `r = [b̂ − b; d − ρ]` (4 rows: the direction as `direction_body`, then the range).
//! Blocks, perturbations `R ← R Exp(ω)`, `p ← p + R v`, tangent `[ω; v]`:
//! `∂b̂/∂ω_i = ⌊b̂⌋×`, `∂b̂/∂v_i = −R_iᵀ P R_i`, `∂b̂/∂v_j = R_iᵀ P R_j`;
//! `∂d/∂v_i = −uᵀ R_i`, `∂d/∂v_j = uᵀ R_j`; nothing on `ω_j`. Below
//! [`crate::common::MIN_DISTANCE`] the direction and its Jacobian are zero.

use fg_core::factor::{put_block, Factor, FactorError};
use fg_core::manifold::skew;
use fg_core::registry::{Capabilities, FieldDoc};
use fg_core::{random, FactorKind, Key, NoiseModel, Pose3, RobustKernel, Values};
use nalgebra::{Matrix3, SMatrix, Vector3};
use rand::RngCore;
use serde::{Deserialize, Serialize};

use crate::common::{check_weight, default_weight, docs, noise_config, pick_noise, unit_direction};
use crate::range::unit3;

/// A measured body-frame direction and range between two keys, with its association weight.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RangeDirectionMeasurement {
    /// `[observer, target]`.
    pub keys: [Key; 2],
    /// Unit direction in the observer's body frame.
    pub z: [f64; 3],
    /// Distance (m).
    pub range: f64,
    #[serde(default = "default_weight")]
    pub weight: f64,
    #[serde(default)]
    pub noise: Option<NoiseModel>,
}

const MEASUREMENT_FIELDS: &[FieldDoc] = &[
    docs::KEYS2,
    FieldDoc {
        name: "z",
        ty: "[f64; 3]",
        default: "required",
        doc: "unit direction in the observer's body frame (norm 1 to 1e-3; renormalised)",
    },
    FieldDoc {
        name: "range",
        ty: "f64",
        default: "required",
        doc: "distance (m), non-negative",
    },
    docs::WEIGHT,
    docs::NOISE_OVERRIDE,
];

noise_config!(
    /// Settings: `σ = √0.1` on each direction component and on the range by default.
    RangeDirectionConfig,
    [0.316_227_766_016_837_94; 4]
);

const CONFIG_FIELDS: &[FieldDoc] = &[
    FieldDoc {
        name: "noise",
        ty: "noise model (4-D)",
        default: "{\"type\": \"diagonal\", \"sigmas\": [0.3162, 0.3162, 0.3162, 0.3162]}",
        doc: "noise on [direction (3), range (m)]",
    },
    docs::ROBUST,
];

/// Body-frame direction and range of a target, with its association weight.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RangeDirectionPose3 {
    pub keys: [Key; 2],
    pub z: Vector3<f64>,
    pub range: f64,
    pub weight: f64,
    pub noise: NoiseModel,
    pub robust: Option<RobustKernel>,
}

#[typetag::serde(name = "range_direction_pose3")]
impl Factor for RangeDirectionPose3 {
    fg_core::factor_common!(4);

    fn weight(&self) -> f64 {
        self.weight
    }

    fn set_weight(&mut self, w: f64) -> Result<(), FactorError> {
        check_weight(w)?;
        self.weight = w;
        Ok(())
    }

    fn evaluate(
        &self,
        values: &Values,
        r: &mut [f64],
        j: Option<&mut [f64]>,
    ) -> Result<(), FactorError> {
        let xi: &Pose3 = values.get(self.keys[0])?;
        let xj: &Pose3 = values.get(self.keys[1])?;
        let (u, d) = unit3(&(xj.t - xi.t));
        let (ri, rj) = (xi.rot.matrix(), xj.rot.matrix());
        let b = ri.transpose() * u;
        r[..3].copy_from_slice((b - self.z).as_slice());
        r[3] = d - self.range;
        if let Some(j) = j {
            let p = if d < crate::common::MIN_DISTANCE {
                Matrix3::zeros()
            } else {
                (Matrix3::identity() - u * u.transpose()) / d
            };
            let mut hi = SMatrix::<f64, 4, 6>::zeros();
            hi.fixed_view_mut::<3, 3>(0, 0).copy_from(&skew(&b));
            hi.fixed_view_mut::<3, 3>(0, 3)
                .copy_from(&(-ri.transpose() * p * ri));
            hi.fixed_view_mut::<1, 3>(3, 3)
                .copy_from(&(-u.transpose() * ri));
            let mut hj = SMatrix::<f64, 4, 6>::zeros();
            hj.fixed_view_mut::<3, 3>(0, 3)
                .copy_from(&(ri.transpose() * p * rj));
            hj.fixed_view_mut::<1, 3>(3, 3)
                .copy_from(&(u.transpose() * rj));
            put_block(j, 0, &hi);
            put_block(j, 6, &hj);
        }
        Ok(())
    }

    fn validate(&self) -> Result<(), FactorError> {
        check_weight(self.weight)?;
        check_range(self.range)?;
        unit_direction("measurement.z", self.z.into()).map(|_| ())
    }
}

fn check_range(range: f64) -> Result<(), FactorError> {
    match range.is_finite() && range >= 0.0 {
        true => Ok(()),
        false => Err(FactorError::Invalid {
            field: "measurement.range".into(),
            reason: format!("must be finite and non-negative, got {range}"),
        }),
    }
}

impl FactorKind for RangeDirectionPose3 {
    const NAME: &'static str = "range_direction_pose3";
    const DESCRIPTION: &'static str =
        "Visual detection with range in 3-D: [R_i^T (p_j - p_i)/d - b; d - range]";
    const CONFIG_FIELDS: &'static [FieldDoc] = CONFIG_FIELDS;
    const MEASUREMENT_FIELDS: &'static [FieldDoc] = MEASUREMENT_FIELDS;
    const CAPABILITIES: Capabilities = Capabilities {
        takes_range: true,
        ..Capabilities::NONE
    };
    type Config = RangeDirectionConfig;
    type Measurement = RangeDirectionMeasurement;

    fn from_parts(
        c: RangeDirectionConfig,
        m: RangeDirectionMeasurement,
    ) -> Result<Self, FactorError> {
        check_weight(m.weight)?;
        check_range(m.range)?;
        Ok(Self {
            keys: m.keys,
            z: unit_direction("measurement.z", m.z)?,
            range: m.range,
            weight: m.weight,
            noise: pick_noise(c.noise, m.noise),
            robust: c.robust,
        })
    }

    fn sample(rng: &mut dyn RngCore) -> (RangeDirectionMeasurement, Values) {
        let xi = random::pose3(rng);
        let mut xj = random::pose3(rng);
        xj.t = random::point3_at_distance(rng, &xi.t, 0.3, 20.0);
        let delta = xj.t - xi.t;
        let noisy = (delta.normalize()
            + random::unit_vector3(rng) * random::uniform(rng, 0.0, 0.2))
        .normalize();
        let keys = [Key::pose(0, 7), Key::pose(2, 7)];
        let mut v = Values::new();
        v.set(keys[0], xi);
        v.set(keys[1], xj);
        let m = RangeDirectionMeasurement {
            keys,
            z: xi.rot.unrotate(&noisy).into(),
            range: (delta.norm() + random::uniform(rng, -0.2, 0.2)).max(0.0),
            weight: random::uniform(rng, 0.0, 1.0),
            noise: None,
        };
        (m, v)
    }
}

fg_core::register_factor!(RangeDirectionPose3);
