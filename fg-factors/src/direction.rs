//! Visual detection as a direction from observer `i` to target `j` (paper eqs. 21-25, NOTES
//! items 2-3), weighted by the association probability `w ∈ [0, 1]`.
//!
//! With `d = ‖p_j − p_i‖`, `u = (p_j − p_i)/d` and `P = (I − u uᵀ)/d` (so `∂u/∂p_j = P`):
//! - `direction_world` (the paper's form): `r = u − z_w`, the measured direction already rotated
//!   into the world frame with the observer's rotation estimate at measurement time. Blocks:
//!   `∂r/∂v_i = −P R_i`, `∂r/∂v_j = P R_j`, zero on rotations.
//! - `direction_body`: `r = R_iᵀ u − b`, the bearing `b` in the observer's body frame, which also
//!   constrains the observer's orientation. Blocks: `∂r/∂ω_i = ⌊R_iᵀ u⌋×`,
//!   `∂r/∂v_i = −R_iᵀ P R_i`, `∂r/∂v_j = R_iᵀ P R_j`, `∂r/∂ω_j = 0`.
//!
//! Perturbations are right ones, `R ← R Exp(ω)`, `p ← p + R v`. Below [`MIN_DISTANCE`] the
//! direction is taken as zero: the residual is `−z`, the Jacobian zero.

use fg_core::factor::{put_block, Factor, FactorError};
use fg_core::manifold::skew;
use fg_core::registry::{Capabilities, FieldDoc};
use fg_core::{random, FactorKind, Key, NoiseModel, Pose3, RobustKernel, Values};
use nalgebra::{Matrix3, SMatrix, Vector3};
use rand::RngCore;
use serde::{Deserialize, Serialize};

use crate::common::{check_weight, default_weight, docs, noise_config, pick_noise, unit_direction};
use crate::range::unit3;

/// A measured unit direction between two keys, with its association weight.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DirectionMeasurement {
    /// `[observer, target]`.
    pub keys: [Key; 2],
    /// Unit direction (world frame for `direction_world`, body frame for `direction_body`).
    pub z: [f64; 3],
    #[serde(default = "default_weight")]
    pub weight: f64,
    #[serde(default)]
    pub noise: Option<NoiseModel>,
}

const MEASUREMENT_FIELDS: &[FieldDoc] = &[
    FieldDoc {
        name: "keys",
        ty: "[key, key]",
        default: "required",
        doc: "[observer, target]",
    },
    FieldDoc {
        name: "z",
        ty: "[f64; 3]",
        default: "required",
        doc: "unit direction (norm 1 to 1e-3; renormalised)",
    },
    docs::WEIGHT,
    docs::NOISE_OVERRIDE,
];

noise_config!(
    /// Direction settings: `σ = √0.1 ≈ 0.316` per component by default (the paper's
    /// simulation, covariance 0.1).
    DirectionConfig,
    [0.316_227_766_016_837_94; 3]
);

const CONFIG_FIELDS: &[FieldDoc] = &[
    FieldDoc {
        name: "noise",
        ty: "noise model (3-D)",
        default: "{\"type\": \"diagonal\", \"sigmas\": [0.3162, 0.3162, 0.3162]}",
        doc: "noise on the unit-vector residual",
    },
    docs::ROBUST,
];

fn projector(u: &Vector3<f64>, d: f64) -> Matrix3<f64> {
    if d < crate::common::MIN_DISTANCE {
        Matrix3::zeros()
    } else {
        (Matrix3::identity() - u * u.transpose()) / d
    }
}

fn sample_pair(rng: &mut dyn RngCore, body: bool) -> (DirectionMeasurement, Values) {
    let xi = random::pose3(rng);
    let mut xj = random::pose3(rng);
    xj.t = random::point3_at_distance(rng, &xi.t, 0.3, 20.0);
    let u = (xj.t - xi.t).normalize();
    let noisy = (u + random::unit_vector3(rng) * random::uniform(rng, 0.0, 0.2)).normalize();
    let z = if body { xi.rot.unrotate(&noisy) } else { noisy };
    let keys = [Key::pose(0, 7), Key::pose(2, 7)];
    let mut v = Values::new();
    v.set(keys[0], xi);
    v.set(keys[1], xj);
    let weight = random::uniform(rng, 0.0, 1.0);
    (
        DirectionMeasurement {
            keys,
            z: z.into(),
            weight,
            noise: None,
        },
        v,
    )
}

macro_rules! direction_factor {
    ($name:ident, $tag:literal, $desc:literal, $body:literal, $caps:expr) => {
        #[doc = $desc]
        #[derive(Clone, Debug, Serialize, Deserialize)]
        #[serde(deny_unknown_fields)]
        pub struct $name {
            pub keys: [Key; 2],
            pub z: Vector3<f64>,
            pub weight: f64,
            pub noise: NoiseModel,
            pub robust: Option<RobustKernel>,
        }

        #[typetag::serde(name = $tag)]
        impl Factor for $name {
            fg_core::factor_common!(3);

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
                if $body {
                    let b = ri.transpose() * u;
                    r.copy_from_slice((b - self.z).as_slice());
                    if let Some(j) = j {
                        let p = projector(&u, d);
                        let mut hi = SMatrix::<f64, 3, 6>::zeros();
                        hi.fixed_view_mut::<3, 3>(0, 0).copy_from(&skew(&b));
                        hi.fixed_view_mut::<3, 3>(0, 3)
                            .copy_from(&(-ri.transpose() * p * ri));
                        let mut hj = SMatrix::<f64, 3, 6>::zeros();
                        hj.fixed_view_mut::<3, 3>(0, 3)
                            .copy_from(&(ri.transpose() * p * rj));
                        put_block(j, 0, &hi);
                        put_block(j, 6, &hj);
                    }
                } else {
                    r.copy_from_slice((u - self.z).as_slice());
                    if let Some(j) = j {
                        let p = projector(&u, d);
                        let mut hi = SMatrix::<f64, 3, 6>::zeros();
                        hi.fixed_view_mut::<3, 3>(0, 3).copy_from(&(-p * ri));
                        let mut hj = SMatrix::<f64, 3, 6>::zeros();
                        hj.fixed_view_mut::<3, 3>(0, 3).copy_from(&(p * rj));
                        put_block(j, 0, &hi);
                        put_block(j, 6, &hj);
                    }
                }
                Ok(())
            }

            fn validate(&self) -> Result<(), FactorError> {
                check_weight(self.weight)?;
                unit_direction("measurement.z", self.z.into()).map(|_| ())
            }
        }

        impl FactorKind for $name {
            const NAME: &'static str = $tag;
            const DESCRIPTION: &'static str = $desc;
            const CONFIG_FIELDS: &'static [FieldDoc] = CONFIG_FIELDS;
            const MEASUREMENT_FIELDS: &'static [FieldDoc] = MEASUREMENT_FIELDS;
            const CAPABILITIES: Capabilities = $caps;
            type Config = DirectionConfig;
            type Measurement = DirectionMeasurement;

            fn from_parts(
                c: DirectionConfig,
                m: DirectionMeasurement,
            ) -> Result<Self, FactorError> {
                check_weight(m.weight)?;
                let z = unit_direction("measurement.z", m.z)?;
                Ok(Self {
                    keys: m.keys,
                    z,
                    weight: m.weight,
                    noise: pick_noise(c.noise, m.noise),
                    robust: c.robust,
                })
            }

            fn sample(rng: &mut dyn RngCore) -> (DirectionMeasurement, Values) {
                sample_pair(rng, $body)
            }
        }

        fg_core::register_factor!($name);
    };
}

direction_factor!(
    DirectionWorld,
    "direction_world",
    "Visual detection, the paper's world-frame form: (p_j - p_i)/d - z_w (positions only)",
    false,
    Capabilities {
        world_frame_bearing: true,
        ..Capabilities::NONE
    }
);
direction_factor!(
    DirectionBody,
    "direction_body",
    "Visual detection as a body-frame bearing: R_i^T (p_j - p_i)/d - b (also constrains R_i)",
    true,
    Capabilities::NONE
);
