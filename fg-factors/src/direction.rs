//! Visual detection in 3-D as a direction from observer `i` to target `j` (paper eqs. 21-25,
//! NOTES items 2-3), weighted by the association probability `w ∈ [0, 1]` (the container's).
//!
//! With `d = ‖p_j − p_i‖`, `u = (p_j − p_i)/d` and `P = (I − u uᵀ)/d` (so `∂u/∂p_j = P`):
//! - `direction_world` (the paper's form): `r = u − z_w`, the measured direction already rotated
//!   into the world frame with the observer's rotation estimate at measurement time. Blocks:
//!   `∂r/∂v_i = −P R_i`, `∂r/∂v_j = P R_j`, zero on rotations.
//! - `direction_body`: `r = R_iᵀ u − b`, the bearing `b` in the observer's body frame, which also
//!   constrains the observer's orientation. Blocks: `∂r/∂ω_i = ⌊R_iᵀ u⌋×`,
//!   `∂r/∂v_i = −R_iᵀ P R_i`, `∂r/∂v_j = R_iᵀ P R_j`, `∂r/∂ω_j = 0`.
//! - `range_direction_pose3` (the Pose3 counterpart of `range_bearing_pose2`):
//!   `r = [R_iᵀ u − b; d − ρ]`, the body-frame blocks then `∂d/∂v_i = −uᵀ R_i`,
//!   `∂d/∂v_j = uᵀ R_j`.
//!
//! Perturbations are right ones, `R ← R Exp(ω)`, `p ← p + R v`, tangent `[ω; v]`. Below
//! [`MIN_DISTANCE`] the direction is taken as zero: the residual is `−z`, the Jacobian zero.

use std::marker::PhantomData;

use fg_core::factor::FactorError;
use fg_core::manifold::skew;
use fg_core::typed::{Inputs, JacobiansOut, NoConfig};
use fg_core::{random, Capabilities, Model, Pose3, Schema};
use nalgebra::{Matrix3, SMatrix, Vector3, Vector4};
use rand::RngCore;
use serde::{Deserialize, Serialize};

use crate::common::{check_range, unit_direction, MIN_DISTANCE};
use crate::range::unit3;

/// `σ = √0.1 ≈ 0.316` per component (the paper's simulation, covariance 0.1).
const SIGMA: f64 = 0.316_227_766_016_837_94;

fn projector(u: &Vector3<f64>, d: f64) -> Matrix3<f64> {
    if d < MIN_DISTANCE {
        Matrix3::zeros()
    } else {
        (Matrix3::identity() - u * u.transpose()) / d
    }
}

/// An observer and a target at 0.3-20 m, and the direction between them with noise.
fn sample_pair(rng: &mut dyn RngCore) -> (Pose3, Pose3, Vector3<f64>) {
    let xi = random::pose3(rng);
    let mut xj = random::pose3(rng);
    xj.t = random::point3_at_distance(rng, &xi.t, 0.3, 20.0);
    let u = (xj.t - xi.t).normalize();
    let noisy = (u + random::unit_vector3(rng) * random::uniform(rng, 0.0, 0.2)).normalize();
    (xi, xj, noisy)
}

/// Where a measured direction is expressed: [`World`] or [`Body`].
pub trait Frame: Clone + std::fmt::Debug + Send + Sync + 'static {
    const DESCRIPTION: &'static str;
    const CAPABILITIES: Capabilities;
    /// The predicted direction of `xj` from `xi` and, when asked, its blocks.
    fn predict(xi: &Pose3, xj: &Pose3, j: Option<&mut Blocks>) -> Vector3<f64>;
    /// The measurement of a world direction `u` seen from `xi`.
    fn measure(xi: &Pose3, u: &Vector3<f64>) -> Vector3<f64>;
}

type Blocks = (SMatrix<f64, 3, 6>, SMatrix<f64, 3, 6>);

/// The paper's world-frame detection: `(p_j − p_i)/d − z_w` (positions only).
#[derive(Clone, Debug)]
pub struct World;

impl Frame for World {
    const DESCRIPTION: &'static str =
        "Visual detection, the paper's world-frame form: (p_j - p_i)/d - z_w (positions only)";
    const CAPABILITIES: Capabilities = Capabilities {
        world_frame_bearing: true,
        ..Capabilities::NONE
    };
    fn predict(xi: &Pose3, xj: &Pose3, j: Option<&mut Blocks>) -> Vector3<f64> {
        let (u, d) = unit3(&(xj.t - xi.t));
        if let Some((hi, hj)) = j {
            let p = projector(&u, d);
            hi.fixed_view_mut::<3, 3>(0, 3)
                .copy_from(&(-p * xi.rot.matrix()));
            hj.fixed_view_mut::<3, 3>(0, 3)
                .copy_from(&(p * xj.rot.matrix()));
        }
        u
    }
    fn measure(_: &Pose3, u: &Vector3<f64>) -> Vector3<f64> {
        *u
    }
}

/// The body-frame detection: `R_iᵀ (p_j − p_i)/d − b` (also constrains `R_i`).
#[derive(Clone, Debug)]
pub struct Body;

impl Frame for Body {
    const DESCRIPTION: &'static str =
        "Visual detection as a body-frame bearing: R_i^T (p_j - p_i)/d - b (also constrains R_i)";
    const CAPABILITIES: Capabilities = Capabilities::NONE;
    fn predict(xi: &Pose3, xj: &Pose3, j: Option<&mut Blocks>) -> Vector3<f64> {
        let (b, u, d) = body_direction(xi, xj);
        if let Some((hi, hj)) = j {
            let (bi, bj) = body_blocks(xi, xj, &b, &projector(&u, d));
            *hi = bi;
            hj.fixed_view_mut::<3, 3>(0, 3).copy_from(&bj);
        }
        b
    }
    fn measure(xi: &Pose3, u: &Vector3<f64>) -> Vector3<f64> {
        xi.rot.unrotate(u)
    }
}

/// A measured unit direction from observer to target, in the frame `F`.
#[derive(Clone, Debug, Serialize, Deserialize, Schema)]
#[serde(deny_unknown_fields, bound = "")]
pub struct Direction<F> {
    /// Unit direction (norm 1 to 1e-3; renormalised): world frame for `direction_world`, the
    /// observer's body frame for `direction_body`.
    #[schema(ty = "[f64; 3]")]
    pub z: Vector3<f64>,
    #[serde(skip)]
    frame: PhantomData<fn() -> F>,
}

impl<F> Direction<F> {
    pub fn new(z: Vector3<f64>) -> Self {
        Self {
            z,
            frame: PhantomData,
        }
    }
}

/// The `direction_world` model.
pub type DirectionWorld = Direction<World>;
/// The `direction_body` model.
pub type DirectionBody = Direction<Body>;

#[fg_core::model(vars = (Pose3, Pose3), sigmas = [SIGMA; 3])]
impl<F: Frame> Model for Direction<F> {
    const DESCRIPTION: &'static str = F::DESCRIPTION;
    const CAPABILITIES: Capabilities = F::CAPABILITIES;

    fn configure(&mut self, _: &NoConfig) -> Result<(), FactorError> {
        self.z = unit_direction("measurement.z", self.z.into())?;
        Ok(())
    }

    fn residual(&self, (xi, xj): Inputs<'_, Self>, j: JacobiansOut<'_, Self>) -> Vector3<f64> {
        F::predict(xi, xj, j) - self.z
    }

    fn validate(&self) -> Result<(), FactorError> {
        unit_direction("measurement.z", self.z.into()).map(|_| ())
    }

    fn sample(rng: &mut dyn RngCore) -> (Self, (Pose3, Pose3)) {
        let (xi, xj, u) = sample_pair(rng);
        (Self::new(F::measure(&xi, &u)), (xi, xj))
    }
}

fg_core::register_model!("direction_world" => Direction<World>);
fg_core::register_model!("direction_body" => Direction<Body>);

/// `R_iᵀ u`, `u` and `d`.
fn body_direction(xi: &Pose3, xj: &Pose3) -> (Vector3<f64>, Vector3<f64>, f64) {
    let (u, d) = unit3(&(xj.t - xi.t));
    (xi.rot.matrix().transpose() * u, u, d)
}

/// The blocks of `R_iᵀ u` on `[ω_i; v_i]` and on `v_j`.
fn body_blocks(
    xi: &Pose3,
    xj: &Pose3,
    b: &Vector3<f64>,
    p: &Matrix3<f64>,
) -> (SMatrix<f64, 3, 6>, SMatrix<f64, 3, 3>) {
    let (ri, rj) = (xi.rot.matrix(), xj.rot.matrix());
    let mut hi = SMatrix::<f64, 3, 6>::zeros();
    hi.fixed_view_mut::<3, 3>(0, 0).copy_from(&skew(b));
    hi.fixed_view_mut::<3, 3>(0, 3)
        .copy_from(&(-ri.transpose() * p * ri));
    (hi, ri.transpose() * p * rj)
}

/// The detection with its range: `[R_iᵀ (p_j − p_i)/d − b; d − ρ]`.
#[derive(Clone, Debug, Serialize, Deserialize, Schema)]
#[serde(deny_unknown_fields)]
pub struct RangeDirection {
    /// Unit direction in the observer's body frame (norm 1 to 1e-3; renormalised).
    #[schema(ty = "[f64; 3]")]
    pub z: Vector3<f64>,
    /// Distance (m), non-negative.
    pub range: f64,
}

/// Visual detection with range in 3-D: [R_i^T (p_j - p_i)/d - b; d - range]
#[fg_core::model(vars = (Pose3, Pose3), sigmas = [SIGMA; 4])]
impl Model for RangeDirection {
    const CAPABILITIES: Capabilities = Capabilities {
        takes_range: true,
        ..Capabilities::NONE
    };

    fn configure(&mut self, _: &NoConfig) -> Result<(), FactorError> {
        self.z = unit_direction("measurement.z", self.z.into())?;
        Ok(())
    }

    fn residual(&self, (xi, xj): Inputs<'_, Self>, j: JacobiansOut<'_, Self>) -> Vector4<f64> {
        let (b, u, d) = body_direction(xi, xj);
        if let Some((hi, hj)) = j {
            let (bi, bj) = body_blocks(xi, xj, &b, &projector(&u, d));
            hi.fixed_view_mut::<3, 6>(0, 0).copy_from(&bi);
            hi.fixed_view_mut::<1, 3>(3, 3)
                .copy_from(&(-u.transpose() * xi.rot.matrix()));
            hj.fixed_view_mut::<3, 3>(0, 3).copy_from(&bj);
            hj.fixed_view_mut::<1, 3>(3, 3)
                .copy_from(&(u.transpose() * xj.rot.matrix()));
        }
        let e = b - self.z;
        Vector4::new(e.x, e.y, e.z, d - self.range)
    }

    fn validate(&self) -> Result<(), FactorError> {
        check_range(self.range)?;
        unit_direction("measurement.z", self.z.into()).map(|_| ())
    }

    fn sample(rng: &mut dyn RngCore) -> (Self, (Pose3, Pose3)) {
        let (xi, xj, z) = sample_pair(rng);
        let range = ((xj.t - xi.t).norm() + random::uniform(rng, -0.2, 0.2)).max(0.0);
        let m = Self {
            z: xi.rot.unrotate(&z),
            range,
        };
        (m, (xi, xj))
    }
}

fg_core::register_model!("range_direction_pose3" => RangeDirection);
