//! Priors: `r = chart(Z⁻¹ X)` on poses (Jacobian `H_E` of the chart at `E = Z⁻¹ X`, right
//! perturbation), `r = p − z` on points (Jacobian `I`).

use fg_core::factor::{put_block, Factor, FactorError};
use fg_core::registry::{Capabilities, FieldDoc};
use fg_core::{
    random, FactorKind, Key, NoiseModel, Point2, Point3, Pose2, Pose3, PoseChart, RobustKernel,
    Values,
};
use nalgebra::{Matrix2, Matrix3};
use rand::RngCore;
use serde::{Deserialize, Serialize};

use crate::between::{CONFIG_FIELDS_2, CONFIG_FIELDS_3};
use crate::common::{docs, noise_config, pick_noise, PoseConfig2, PoseConfig3};

/// A measured value of one variable.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PriorMeasurement<P> {
    pub key: Key,
    pub z: P,
    #[serde(default)]
    pub noise: Option<NoiseModel>,
}

const MEASUREMENT_FIELDS: &[FieldDoc] = &[
    docs::KEY,
    FieldDoc {
        name: "z",
        ty: "pose or point",
        default: "required",
        doc: "the prior value",
    },
    docs::NOISE_OVERRIDE,
];

macro_rules! pose_prior {
    ($name:ident, $tag:literal, $pose:ty, $d:literal, $cfg:ty, $fields:expr, $desc:literal, $rand:path, $caps:expr) => {
        #[doc = $desc]
        #[derive(Clone, Debug, Serialize, Deserialize)]
        #[serde(deny_unknown_fields)]
        pub struct $name {
            pub keys: [Key; 1],
            pub z: $pose,
            pub noise: NoiseModel,
            pub chart: PoseChart,
            pub robust: Option<RobustKernel>,
        }

        #[typetag::serde(name = $tag)]
        impl Factor for $name {
            fg_core::factor_common!($d);

            fn evaluate(
                &self,
                values: &Values,
                r: &mut [f64],
                j: Option<&mut [f64]>,
            ) -> Result<(), FactorError> {
                let x: &$pose = values.get(self.keys[0])?;
                let (e, h) = <$pose>::chart_coordinates(&self.z.between(x), self.chart);
                r.copy_from_slice(e.as_slice());
                if let Some(j) = j {
                    put_block(j, 0, &h);
                }
                Ok(())
            }

            fn validate(&self) -> Result<(), FactorError> {
                Ok(())
            }
        }

        impl FactorKind for $name {
            const NAME: &'static str = $tag;
            const DESCRIPTION: &'static str = $desc;
            const CONFIG_FIELDS: &'static [FieldDoc] = $fields;
            const MEASUREMENT_FIELDS: &'static [FieldDoc] = MEASUREMENT_FIELDS;
            const CAPABILITIES: Capabilities = $caps;
            type Config = $cfg;
            type Measurement = PriorMeasurement<$pose>;

            fn from_parts(c: $cfg, m: Self::Measurement) -> Result<Self, FactorError> {
                Ok(Self {
                    keys: [m.key],
                    z: m.z,
                    noise: pick_noise(c.noise, m.noise),
                    chart: c.chart,
                    robust: c.robust,
                })
            }

            fn sample(rng: &mut dyn RngCore) -> (Self::Measurement, Values) {
                let x = $rand(rng);
                let e = $rand(rng);
                let key = Key::pose(0, 0);
                let mut v = Values::new();
                v.set(key, x);
                (
                    PriorMeasurement {
                        key,
                        z: x.compose(&e.inverse()),
                        noise: None,
                    },
                    v,
                )
            }
        }

        fg_core::register_factor!($name);
    };
}

pose_prior!(
    PriorPose3,
    "prior_pose3",
    Pose3,
    6,
    PoseConfig3,
    CONFIG_FIELDS_3,
    "Prior on a Pose3: chart(Z^-1 X)",
    random::pose3,
    Capabilities::NONE
);
pose_prior!(
    PriorPose2,
    "prior_pose2",
    Pose2,
    3,
    PoseConfig2,
    CONFIG_FIELDS_2,
    "Prior on a Pose2: chart(Z^-1 X)",
    random::pose2,
    Capabilities::pose3("prior_pose3")
);

noise_config!(
    /// Point prior settings: `σ = 0.1` m per axis by default.
    PointConfig2,
    [0.1, 0.1]
);
noise_config!(
    /// Point prior settings: `σ = 0.1` m per axis by default.
    PointConfig3,
    [0.1, 0.1, 0.1]
);

const POINT_FIELDS2: &[FieldDoc] = &[
    FieldDoc {
        name: "noise",
        ty: "noise model",
        default: "{\"type\": \"diagonal\", \"sigmas\": [0.1, 0.1]}",
        doc: "noise per axis (m)",
    },
    docs::ROBUST,
];

const POINT_FIELDS3: &[FieldDoc] = &[
    FieldDoc {
        name: "noise",
        ty: "noise model",
        default: "{\"type\": \"diagonal\", \"sigmas\": [0.1, 0.1, 0.1]}",
        doc: "noise per axis (m)",
    },
    docs::ROBUST,
];

macro_rules! point_prior {
    ($name:ident, $tag:literal, $pt:ty, $d:literal, $cfg:ty, $fields:ident, $ident:ty, $desc:literal, $rand:path) => {
        #[doc = $desc]
        #[derive(Clone, Debug, Serialize, Deserialize)]
        #[serde(deny_unknown_fields)]
        pub struct $name {
            pub keys: [Key; 1],
            pub z: $pt,
            pub noise: NoiseModel,
            pub robust: Option<RobustKernel>,
        }

        #[typetag::serde(name = $tag)]
        impl Factor for $name {
            fg_core::factor_common!($d);

            fn evaluate(
                &self,
                values: &Values,
                r: &mut [f64],
                j: Option<&mut [f64]>,
            ) -> Result<(), FactorError> {
                let p: &$pt = values.get(self.keys[0])?;
                r.copy_from_slice((p - self.z).as_slice());
                if let Some(j) = j {
                    put_block(j, 0, &<$ident>::identity());
                }
                Ok(())
            }

            fn validate(&self) -> Result<(), FactorError> {
                fg_core::factor::check_finite("measurement.z", self.z.as_slice())
            }
        }

        impl FactorKind for $name {
            const NAME: &'static str = $tag;
            const DESCRIPTION: &'static str = $desc;
            const CONFIG_FIELDS: &'static [FieldDoc] = $fields;
            const MEASUREMENT_FIELDS: &'static [FieldDoc] = MEASUREMENT_FIELDS;
            type Config = $cfg;
            type Measurement = PriorMeasurement<$pt>;

            fn from_parts(c: $cfg, m: Self::Measurement) -> Result<Self, FactorError> {
                Ok(Self {
                    keys: [m.key],
                    z: m.z,
                    noise: pick_noise(c.noise, m.noise),
                    robust: c.robust,
                })
            }

            fn sample(rng: &mut dyn RngCore) -> (Self::Measurement, Values) {
                let key = Key::landmark(0);
                let mut v = Values::new();
                v.set(key, $rand(rng));
                (
                    PriorMeasurement {
                        key,
                        z: $rand(rng),
                        noise: None,
                    },
                    v,
                )
            }
        }

        fg_core::register_factor!($name);
    };
}

point_prior!(
    PriorPoint2,
    "prior_point2",
    Point2,
    2,
    PointConfig2,
    POINT_FIELDS2,
    Matrix2<f64>,
    "Prior on a Point2: p - z",
    random::point2
);
point_prior!(
    PriorPoint3,
    "prior_point3",
    Point3,
    3,
    PointConfig3,
    POINT_FIELDS3,
    Matrix3<f64>,
    "Prior on a Point3: p - z",
    random::point3
);
