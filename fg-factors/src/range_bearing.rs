//! Planar range and bearing from a Pose2 observer (ground robots, as in MRCLAM).
//!
//! With `q = R_iᵀ (t_j − t_i)` the target in the observer's body frame, `ρ = ‖q‖` and
//! `β = atan2(q_y, q_x)`:
//! - `range_bearing_pose2` (target a Pose2) and `range_bearing_landmark2` (target a Point2):
//!   `r = [ρ − z_ρ; wrap(β − z_β)]`;
//! - `bearing_pose2`: `r = wrap(β − z_β)`, the planar visual detection;
//! - `bearing_world_pose2`: the world-frame bearing (the paper's form), positions only.
//!
//! Right perturbations `t ← t + R v`, `θ ← θ + ω` give `∂q/∂v_i = −I`, `∂q/∂ω_i = [q_y; −q_x]`,
//! `∂q/∂v_j = R_iᵀR_j`, `∂q/∂l = R_iᵀ` (landmark); then `∂ρ/∂q = qᵀ/ρ`,
//! `∂β/∂q = [−q_y, q_x]/ρ²`. All three carry an association weight. Below [`MIN_DISTANCE`]
//! the derivatives are taken as zero.

use fg_core::factor::{put_block, Factor, FactorError};
use fg_core::manifold::wrap_angle;
use fg_core::registry::{Capabilities, FieldDoc};
use fg_core::{random, FactorKind, Key, NoiseModel, Point2, Pose2, RobustKernel, Values};
use nalgebra::{Matrix2, SMatrix, Vector2};
use rand::RngCore;
use serde::{Deserialize, Serialize};

use crate::common::{check_weight, default_weight, docs, noise_config, pick_noise, MIN_DISTANCE};

/// A measured range and bearing (or bearing alone) between two keys.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RangeBearingMeasurement {
    /// `[observer, target]`.
    pub keys: [Key; 2],
    /// Measured range (m); absent for `bearing_pose2`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub range: Option<f64>,
    /// Measured bearing (rad) in the observer's frame, counter-clockwise from its x axis.
    pub bearing: f64,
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
        name: "range",
        ty: "f64 >= 0",
        default: "required (not for bearing_pose2)",
        doc: "measured range (m)",
    },
    FieldDoc {
        name: "bearing",
        ty: "f64",
        default: "required",
        doc: "measured bearing (rad), body frame",
    },
    docs::WEIGHT,
    docs::NOISE_OVERRIDE,
];

noise_config!(
    /// Range-bearing settings: `σ = (0.1 m, 0.01 rad)` by default.
    RangeBearingConfig,
    [0.1, 0.01]
);
noise_config!(
    /// Bearing settings: `σ = 0.01 rad` by default.
    BearingConfig,
    [0.01]
);

const RB_CONFIG_FIELDS: &[FieldDoc] = &[
    FieldDoc {
        name: "noise",
        ty: "noise model (2-D)",
        default: "{\"type\": \"diagonal\", \"sigmas\": [0.1, 0.01]}",
        doc: "noise on [range (m), bearing (rad)]",
    },
    docs::ROBUST,
];
const B_CONFIG_FIELDS: &[FieldDoc] = &[
    FieldDoc {
        name: "noise",
        ty: "noise model (1-D)",
        default: "{\"type\": \"diagonal\", \"sigmas\": [0.01]}",
        doc: "bearing noise (rad)",
    },
    docs::ROBUST,
];

/// `(ρ, β, ∂ρ/∂q, ∂β/∂q)`; derivatives zero below [`MIN_DISTANCE`].
fn polar(q: &Vector2<f64>) -> (f64, f64, SMatrix<f64, 1, 2>, SMatrix<f64, 1, 2>) {
    let rho = q.norm();
    let beta = q.y.atan2(q.x);
    if rho < MIN_DISTANCE {
        return (rho, beta, SMatrix::zeros(), SMatrix::zeros());
    }
    let dr = SMatrix::<f64, 1, 2>::new(q.x / rho, q.y / rho);
    let db = SMatrix::<f64, 1, 2>::new(-q.y, q.x) / (rho * rho);
    (rho, beta, dr, db)
}

/// `q` and its derivatives with respect to the observer's `[v; ω]` and the target's tangent.
fn body_target(
    xi: &Pose2,
    tj: &Vector2<f64>,
    target_rot: &Matrix2<f64>,
) -> (Vector2<f64>, SMatrix<f64, 2, 3>, Matrix2<f64>) {
    let rit = xi.rotation().transpose();
    let q = rit * (tj - xi.t);
    let dqi = SMatrix::<f64, 2, 3>::new(-1.0, 0.0, q.y, 0.0, -1.0, -q.x);
    (q, dqi, rit * target_rot)
}

fn check_range(z: Option<f64>) -> Result<f64, FactorError> {
    match z {
        Some(z) if z.is_finite() && z >= 0.0 => Ok(z),
        Some(z) => Err(FactorError::Invalid {
            field: "measurement.range".into(),
            reason: format!("must be finite and non-negative, got {z}"),
        }),
        None => Err(FactorError::Invalid {
            field: "measurement.range".into(),
            reason: "missing field".into(),
        }),
    }
}

fn check_bearing(b: f64) -> Result<(), FactorError> {
    fg_core::factor::check_finite("measurement.bearing", &[b])
}

fn sample_rb(
    rng: &mut dyn RngCore,
    with_range: bool,
    keys: [Key; 2],
    tj: &Vector2<f64>,
    xi: &Pose2,
) -> RangeBearingMeasurement {
    let q = xi.transform_to(tj);
    let bearing = wrap_angle(q.y.atan2(q.x) + random::uniform(rng, -0.3, 0.3));
    let range = with_range.then(|| (q.norm() + random::uniform(rng, -0.5, 0.5)).max(0.0));
    RangeBearingMeasurement {
        keys,
        range,
        bearing,
        weight: random::uniform(rng, 0.0, 1.0),
        noise: None,
    }
}

macro_rules! weight_methods {
    () => {
        fn weight(&self) -> f64 {
            self.weight
        }
        fn set_weight(&mut self, w: f64) -> Result<(), FactorError> {
            check_weight(w)?;
            self.weight = w;
            Ok(())
        }
    };
}

/// Range and bearing from one Pose2 to another.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RangeBearingPose2 {
    pub keys: [Key; 2],
    pub range: f64,
    pub bearing: f64,
    pub weight: f64,
    pub noise: NoiseModel,
    pub robust: Option<RobustKernel>,
}

#[typetag::serde(name = "range_bearing_pose2")]
impl Factor for RangeBearingPose2 {
    fg_core::factor_common!(2);
    weight_methods!();

    fn evaluate(
        &self,
        values: &Values,
        r: &mut [f64],
        j: Option<&mut [f64]>,
    ) -> Result<(), FactorError> {
        let xi: &Pose2 = values.get(self.keys[0])?;
        let xj: &Pose2 = values.get(self.keys[1])?;
        let (q, dqi, dqj) = body_target(xi, &xj.t, &xj.rotation());
        let (rho, beta, dr, db) = polar(&q);
        r[0] = rho - self.range;
        r[1] = wrap_angle(beta - self.bearing);
        if let Some(j) = j {
            let mut hi = SMatrix::<f64, 2, 3>::zeros();
            hi.fixed_view_mut::<1, 3>(0, 0).copy_from(&(dr * dqi));
            hi.fixed_view_mut::<1, 3>(1, 0).copy_from(&(db * dqi));
            let mut hj = SMatrix::<f64, 2, 3>::zeros();
            hj.fixed_view_mut::<1, 2>(0, 0).copy_from(&(dr * dqj));
            hj.fixed_view_mut::<1, 2>(1, 0).copy_from(&(db * dqj));
            put_block(j, 0, &hi);
            put_block(j, 3, &hj);
        }
        Ok(())
    }

    fn validate(&self) -> Result<(), FactorError> {
        check_weight(self.weight)?;
        check_range(Some(self.range))?;
        check_bearing(self.bearing)
    }
}

impl FactorKind for RangeBearingPose2 {
    const NAME: &'static str = "range_bearing_pose2";
    const DESCRIPTION: &'static str =
        "Camera range and bearing from one Pose2 to another (weighted)";
    const CONFIG_FIELDS: &'static [FieldDoc] = RB_CONFIG_FIELDS;
    const MEASUREMENT_FIELDS: &'static [FieldDoc] = MEASUREMENT_FIELDS;
    const CAPABILITIES: Capabilities = Capabilities {
        takes_range: true,
        ..Capabilities::pose3("range_direction_pose3")
    };
    type Config = RangeBearingConfig;
    type Measurement = RangeBearingMeasurement;

    fn from_parts(c: RangeBearingConfig, m: RangeBearingMeasurement) -> Result<Self, FactorError> {
        let range = check_range(m.range)?;
        Ok(Self {
            keys: m.keys,
            range,
            bearing: m.bearing,
            weight: m.weight,
            noise: pick_noise(c.noise, m.noise),
            robust: c.robust,
        })
    }

    fn sample(rng: &mut dyn RngCore) -> (RangeBearingMeasurement, Values) {
        let xi = random::pose2(rng);
        let mut xj = random::pose2(rng);
        xj.t = random::point2_at_distance(rng, &xi.t, 0.3, 15.0);
        let keys = [Key::pose(1, 2), Key::pose(3, 2)];
        let m = sample_rb(rng, true, keys, &xj.t, &xi);
        let mut v = Values::new();
        v.set(keys[0], xi);
        v.set(keys[1], xj);
        (m, v)
    }
}

fg_core::register_factor!(RangeBearingPose2);

/// Bearing alone from one Pose2 to another: the planar visual detection.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BearingPose2 {
    pub keys: [Key; 2],
    pub bearing: f64,
    pub weight: f64,
    pub noise: NoiseModel,
    pub robust: Option<RobustKernel>,
}

#[typetag::serde(name = "bearing_pose2")]
impl Factor for BearingPose2 {
    fg_core::factor_common!(1);
    weight_methods!();

    fn evaluate(
        &self,
        values: &Values,
        r: &mut [f64],
        j: Option<&mut [f64]>,
    ) -> Result<(), FactorError> {
        let xi: &Pose2 = values.get(self.keys[0])?;
        let xj: &Pose2 = values.get(self.keys[1])?;
        let (q, dqi, dqj) = body_target(xi, &xj.t, &xj.rotation());
        let (_, beta, _, db) = polar(&q);
        r[0] = wrap_angle(beta - self.bearing);
        if let Some(j) = j {
            let hi = db * dqi;
            let hj = db * dqj;
            put_block(j, 0, &hi);
            put_block(j, 3, &SMatrix::<f64, 1, 3>::new(hj[0], hj[1], 0.0));
        }
        Ok(())
    }

    fn validate(&self) -> Result<(), FactorError> {
        check_weight(self.weight)?;
        check_bearing(self.bearing)
    }
}

impl FactorKind for BearingPose2 {
    const NAME: &'static str = "bearing_pose2";
    const DESCRIPTION: &'static str =
        "Planar visual detection: bearing from one Pose2 to another (weighted)";
    const CONFIG_FIELDS: &'static [FieldDoc] = B_CONFIG_FIELDS;
    const MEASUREMENT_FIELDS: &'static [FieldDoc] = MEASUREMENT_FIELDS;
    const CAPABILITIES: Capabilities = Capabilities::pose3("direction_body");
    type Config = BearingConfig;
    type Measurement = RangeBearingMeasurement;

    fn from_parts(c: BearingConfig, m: RangeBearingMeasurement) -> Result<Self, FactorError> {
        if m.range.is_some() {
            return Err(FactorError::Invalid {
                field: "measurement.range".into(),
                reason: "bearing_pose2 takes no range; use range_bearing_pose2".into(),
            });
        }
        Ok(Self {
            keys: m.keys,
            bearing: m.bearing,
            weight: m.weight,
            noise: pick_noise(c.noise, m.noise),
            robust: c.robust,
        })
    }

    fn sample(rng: &mut dyn RngCore) -> (RangeBearingMeasurement, Values) {
        let xi = random::pose2(rng);
        let mut xj = random::pose2(rng);
        xj.t = random::point2_at_distance(rng, &xi.t, 0.3, 15.0);
        let keys = [Key::pose(1, 2), Key::pose(3, 2)];
        let m = sample_rb(rng, false, keys, &xj.t, &xi);
        let mut v = Values::new();
        v.set(keys[0], xi);
        v.set(keys[1], xj);
        (m, v)
    }
}

fg_core::register_factor!(BearingPose2);

/// The paper's visual detection in the plane (eqs. 21-23): the bearing of the target in the
/// world frame, `r = wrap(atan2(Δ_y, Δ_x) − z_w)` with `Δ = t_j − t_i`; the front end makes
/// `z_w` from the measured body bearing and the observer's current heading estimate, so the
/// factor constrains positions only. `∂α/∂Δ = [−Δ_y, Δ_x]/d²`, `∂Δ/∂v_i = −R_i`,
/// `∂Δ/∂v_j = R_j`, no heading derivative.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BearingWorldPose2 {
    pub keys: [Key; 2],
    /// World-frame bearing (rad).
    pub bearing: f64,
    pub weight: f64,
    pub noise: NoiseModel,
    pub robust: Option<RobustKernel>,
}

#[typetag::serde(name = "bearing_world_pose2")]
impl Factor for BearingWorldPose2 {
    fg_core::factor_common!(1);
    weight_methods!();

    fn evaluate(
        &self,
        values: &Values,
        r: &mut [f64],
        j: Option<&mut [f64]>,
    ) -> Result<(), FactorError> {
        let xi: &Pose2 = values.get(self.keys[0])?;
        let xj: &Pose2 = values.get(self.keys[1])?;
        let (_, alpha, _, da) = polar(&(xj.t - xi.t));
        r[0] = wrap_angle(alpha - self.bearing);
        if let Some(j) = j {
            let hi = -(da * xi.rotation());
            let hj = da * xj.rotation();
            put_block(j, 0, &SMatrix::<f64, 1, 3>::new(hi[0], hi[1], 0.0));
            put_block(j, 3, &SMatrix::<f64, 1, 3>::new(hj[0], hj[1], 0.0));
        }
        Ok(())
    }

    fn validate(&self) -> Result<(), FactorError> {
        check_weight(self.weight)?;
        check_bearing(self.bearing)
    }
}

impl FactorKind for BearingWorldPose2 {
    const NAME: &'static str = "bearing_world_pose2";
    const DESCRIPTION: &'static str =
        "The paper's planar visual detection: world-frame bearing between two Pose2 positions (weighted)";
    const CONFIG_FIELDS: &'static [FieldDoc] = B_CONFIG_FIELDS;
    const MEASUREMENT_FIELDS: &'static [FieldDoc] = MEASUREMENT_FIELDS;
    const CAPABILITIES: Capabilities = Capabilities {
        world_frame_bearing: true,
        ..Capabilities::pose3("direction_world")
    };
    type Config = BearingConfig;
    type Measurement = RangeBearingMeasurement;

    fn from_parts(c: BearingConfig, m: RangeBearingMeasurement) -> Result<Self, FactorError> {
        if m.range.is_some() {
            return Err(FactorError::Invalid {
                field: "measurement.range".into(),
                reason: "bearing_world_pose2 takes no range".into(),
            });
        }
        Ok(Self {
            keys: m.keys,
            bearing: m.bearing,
            weight: m.weight,
            noise: pick_noise(c.noise, m.noise),
            robust: c.robust,
        })
    }

    fn sample(rng: &mut dyn RngCore) -> (RangeBearingMeasurement, Values) {
        let (mut m, v) = BearingPose2::sample(rng);
        if let (Ok(xi), Ok(xj)) = (v.get::<Pose2>(m.keys[0]), v.get::<Pose2>(m.keys[1])) {
            let d = xj.t - xi.t;
            m.bearing = wrap_angle(d.y.atan2(d.x) + random::uniform(rng, -0.3, 0.3));
        }
        (m, v)
    }
}

fg_core::register_factor!(BearingWorldPose2);

/// Range and bearing from a Pose2 to a Point2 landmark.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RangeBearingLandmark2 {
    pub keys: [Key; 2],
    pub range: f64,
    pub bearing: f64,
    pub weight: f64,
    pub noise: NoiseModel,
    pub robust: Option<RobustKernel>,
}

#[typetag::serde(name = "range_bearing_landmark2")]
impl Factor for RangeBearingLandmark2 {
    fg_core::factor_common!(2);
    weight_methods!();

    fn evaluate(
        &self,
        values: &Values,
        r: &mut [f64],
        j: Option<&mut [f64]>,
    ) -> Result<(), FactorError> {
        let xi: &Pose2 = values.get(self.keys[0])?;
        let l: &Point2 = values.get(self.keys[1])?;
        let (q, dqi, dql) = body_target(xi, l, &Matrix2::identity());
        let (rho, beta, dr, db) = polar(&q);
        r[0] = rho - self.range;
        r[1] = wrap_angle(beta - self.bearing);
        if let Some(j) = j {
            let mut hi = SMatrix::<f64, 2, 3>::zeros();
            hi.fixed_view_mut::<1, 3>(0, 0).copy_from(&(dr * dqi));
            hi.fixed_view_mut::<1, 3>(1, 0).copy_from(&(db * dqi));
            let mut hl = SMatrix::<f64, 2, 2>::zeros();
            hl.fixed_view_mut::<1, 2>(0, 0).copy_from(&(dr * dql));
            hl.fixed_view_mut::<1, 2>(1, 0).copy_from(&(db * dql));
            put_block(j, 0, &hi);
            put_block(j, 3, &hl);
        }
        Ok(())
    }

    fn validate(&self) -> Result<(), FactorError> {
        check_weight(self.weight)?;
        check_range(Some(self.range))?;
        check_bearing(self.bearing)
    }
}

impl FactorKind for RangeBearingLandmark2 {
    const NAME: &'static str = "range_bearing_landmark2";
    const DESCRIPTION: &'static str =
        "Camera range and bearing from a Pose2 to a Point2 landmark (weighted)";
    const CONFIG_FIELDS: &'static [FieldDoc] = RB_CONFIG_FIELDS;
    const MEASUREMENT_FIELDS: &'static [FieldDoc] = MEASUREMENT_FIELDS;
    type Config = RangeBearingConfig;
    type Measurement = RangeBearingMeasurement;

    fn from_parts(c: RangeBearingConfig, m: RangeBearingMeasurement) -> Result<Self, FactorError> {
        let range = check_range(m.range)?;
        Ok(Self {
            keys: m.keys,
            range,
            bearing: m.bearing,
            weight: m.weight,
            noise: pick_noise(c.noise, m.noise),
            robust: c.robust,
        })
    }

    fn sample(rng: &mut dyn RngCore) -> (RangeBearingMeasurement, Values) {
        let xi = random::pose2(rng);
        let l = random::point2_at_distance(rng, &xi.t, 0.3, 15.0);
        let keys = [Key::pose(0, 9), Key::landmark(11)];
        let m = sample_rb(rng, true, keys, &l, &xi);
        let mut v = Values::new();
        v.set(keys[0], xi);
        v.set(keys[1], l);
        (m, v)
    }
}

fg_core::register_factor!(RangeBearingLandmark2);
