//! Planar range and bearing from a Pose2 observer (ground robots, as in MRCLAM), to a target
//! that is a Pose2 or a Point2 landmark ([`Target`]).
//!
//! With `q = R_iᵀ (t_j − t_i)` the target in the observer's body frame, `ρ = ‖q‖` and
//! `β = atan2(q_y, q_x)`:
//! - `range_bearing_pose2` and `range_bearing_landmark2`: `r = [ρ − z_ρ; wrap(β − z_β)]`;
//! - `bearing_pose2`: `r = wrap(β − z_β)`, the planar visual detection;
//! - `bearing_world_pose2`: the world-frame bearing (the paper's form), positions only.
//!
//! Right perturbations `t ← t + R v`, `θ ← θ + ω` give `∂q/∂v_i = −I`, `∂q/∂ω_i = [q_y; −q_x]`,
//! `∂q/∂v_j = R_iᵀR_j`, `∂q/∂l = R_iᵀ` (landmark); then `∂ρ/∂q = qᵀ/ρ`,
//! `∂β/∂q = [−q_y, q_x]/ρ²`. Below [`MIN_DISTANCE`] the derivatives are taken as zero.

use std::marker::PhantomData;

use fg_core::factor::{check_finite, FactorError};
use fg_core::manifold::wrap_angle;
use fg_core::typed::{Fixed, Inputs, JacobiansOut};
use fg_core::{random, Capabilities, Model, Point2, Pose2, Schema};
use nalgebra::{Matrix2, SMatrix, Vector1, Vector2};
use rand::RngCore;
use serde::{Deserialize, Serialize};

use crate::common::{check_range, MIN_DISTANCE};

/// What a planar detection sees of its target: a position and the frame its tangent moves it
/// in (`R_j` for a Pose2, `I` for a landmark).
pub trait Target: Fixed {
    fn frame(&self) -> (Vector2<f64>, Matrix2<f64>);
    /// The block of rows `m = ∂r/∂t_j` (`R × 2`) on the target's tangent.
    fn block<const R: usize>(m: &SMatrix<f64, R, 2>) -> Self::Block<R>;
    fn random_near(rng: &mut dyn RngCore, p: &Vector2<f64>) -> Self;
}

impl Target for Pose2 {
    fn frame(&self) -> (Vector2<f64>, Matrix2<f64>) {
        (self.t, self.rotation())
    }
    fn block<const R: usize>(m: &SMatrix<f64, R, 2>) -> SMatrix<f64, R, 3> {
        let mut b = SMatrix::<f64, R, 3>::zeros();
        b.fixed_view_mut::<R, 2>(0, 0).copy_from(m);
        b
    }
    fn random_near(rng: &mut dyn RngCore, p: &Vector2<f64>) -> Self {
        let mut x = random::pose2(rng);
        x.t = random::point2_at_distance(rng, p, 0.3, 15.0);
        x
    }
}

impl Target for Point2 {
    fn frame(&self) -> (Vector2<f64>, Matrix2<f64>) {
        (*self, Matrix2::identity())
    }
    fn block<const R: usize>(m: &SMatrix<f64, R, 2>) -> SMatrix<f64, R, 2> {
        *m
    }
    fn random_near(rng: &mut dyn RngCore, p: &Vector2<f64>) -> Self {
        random::point2_at_distance(rng, p, 0.3, 15.0)
    }
}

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
fn body_target<T: Target>(
    xi: &Pose2,
    target: &T,
) -> (Vector2<f64>, SMatrix<f64, 2, 3>, Matrix2<f64>) {
    let (tj, rj) = target.frame();
    let rit = xi.rotation().transpose();
    let q = rit * (tj - xi.t);
    let dqi = SMatrix::<f64, 2, 3>::new(-1.0, 0.0, q.y, 0.0, -1.0, -q.x);
    (q, dqi, rit * rj)
}

/// A body-frame bearing of `xj` from `xi` with noise, and the range with noise.
fn sample_polar(rng: &mut dyn RngCore, xi: &Pose2, tj: &Vector2<f64>) -> (f64, f64) {
    let q = xi.transform_to(tj);
    let bearing = wrap_angle(q.y.atan2(q.x) + random::uniform(rng, -0.3, 0.3));
    (
        (q.norm() + random::uniform(rng, -0.5, 0.5)).max(0.0),
        bearing,
    )
}

/// Range and bearing of a target `T` from a Pose2.
#[derive(Clone, Debug, Serialize, Deserialize, Schema)]
#[serde(deny_unknown_fields, bound = "")]
pub struct RangeBearing<T> {
    /// Measured range (m), non-negative.
    pub range: f64,
    /// Measured bearing (rad), counter-clockwise from the observer's x axis.
    pub bearing: f64,
    #[serde(skip)]
    target: PhantomData<fn() -> T>,
}

impl<T> RangeBearing<T> {
    pub fn new(range: f64, bearing: f64) -> Self {
        Self {
            range,
            bearing,
            target: PhantomData,
        }
    }
}

/// Camera range and bearing from a Pose2 to a Pose2 or a landmark: [rho - z; wrap(beta - z)]
#[fg_core::model(vars = (Pose2, T), sigmas = [0.1, 0.01])]
impl<T: Target> Model for RangeBearing<T> {
    const CAPABILITIES: Capabilities = Capabilities {
        takes_range: true,
        ..Capabilities::NONE
    };

    fn residual(&self, (xi, xj): Inputs<'_, Self>, j: JacobiansOut<'_, Self>) -> Vector2<f64> {
        let (q, dqi, dqj) = body_target(xi, xj);
        let (rho, beta, dr, db) = polar(&q);
        if let Some((hi, hj)) = j {
            hi.fixed_view_mut::<1, 3>(0, 0).copy_from(&(dr * dqi));
            hi.fixed_view_mut::<1, 3>(1, 0).copy_from(&(db * dqi));
            let mut m = SMatrix::<f64, 2, 2>::zeros();
            m.fixed_view_mut::<1, 2>(0, 0).copy_from(&(dr * dqj));
            m.fixed_view_mut::<1, 2>(1, 0).copy_from(&(db * dqj));
            *hj = T::block(&m);
        }
        Vector2::new(rho - self.range, wrap_angle(beta - self.bearing))
    }

    fn validate(&self) -> Result<(), FactorError> {
        check_range(self.range)?;
        check_finite("measurement.bearing", &[self.bearing])
    }

    fn sample(rng: &mut dyn RngCore) -> (Self, (Pose2, T)) {
        let xi = random::pose2(rng);
        let xj = T::random_near(rng, &xi.t);
        let (range, bearing) = sample_polar(rng, &xi, &xj.frame().0);
        (Self::new(range, bearing), (xi, xj))
    }
}

fg_core::register_model!("range_bearing_pose2" => RangeBearing<Pose2>, pose3: "range_direction_pose3");
fg_core::register_model!("range_bearing_landmark2" => RangeBearing<Point2>);

/// A measured bearing.
#[derive(Clone, Debug, Serialize, Deserialize, Schema)]
#[serde(deny_unknown_fields)]
pub struct Bearing {
    /// Measured bearing (rad), counter-clockwise from the observer's x axis.
    pub bearing: f64,
}

/// Planar visual detection: bearing from one Pose2 to another, wrap(beta - z)
#[fg_core::model(vars = (Pose2, Pose2), sigmas = [0.01])]
impl Model for Bearing {
    fn residual(&self, (xi, xj): Inputs<'_, Self>, j: JacobiansOut<'_, Self>) -> Vector1<f64> {
        let (q, dqi, dqj) = body_target(xi, xj);
        let (_, beta, _, db) = polar(&q);
        if let Some((hi, hj)) = j {
            *hi = db * dqi;
            *hj = Pose2::block(&(db * dqj));
        }
        Vector1::new(wrap_angle(beta - self.bearing))
    }

    fn validate(&self) -> Result<(), FactorError> {
        check_finite("measurement.bearing", &[self.bearing])
    }

    fn sample(rng: &mut dyn RngCore) -> (Self, (Pose2, Pose2)) {
        let xi = random::pose2(rng);
        let xj = Pose2::random_near(rng, &xi.t);
        let (_, bearing) = sample_polar(rng, &xi, &xj.t);
        (Self { bearing }, (xi, xj))
    }
}

fg_core::register_model!("bearing_pose2" => Bearing, pose3: "direction_body");

/// The paper's visual detection in the plane (eqs. 21-23): the bearing of the target in the
/// world frame, `r = wrap(atan2(Δ_y, Δ_x) − z_w)` with `Δ = t_j − t_i`; the front end makes
/// `z_w` from the measured body bearing and the observer's current heading estimate, so the
/// factor constrains positions only. `∂α/∂Δ = [−Δ_y, Δ_x]/d²`, `∂Δ/∂v_i = −R_i`,
/// `∂Δ/∂v_j = R_j`, no heading derivative.
#[derive(Clone, Debug, Serialize, Deserialize, Schema)]
#[serde(deny_unknown_fields)]
pub struct BearingWorld {
    /// World-frame bearing (rad).
    pub bearing: f64,
}

/// The paper's planar visual detection: world-frame bearing between two Pose2 positions
#[fg_core::model(vars = (Pose2, Pose2), sigmas = [0.01])]
impl Model for BearingWorld {
    const CAPABILITIES: Capabilities = Capabilities {
        world_frame_bearing: true,
        ..Capabilities::NONE
    };

    fn residual(&self, (xi, xj): Inputs<'_, Self>, j: JacobiansOut<'_, Self>) -> Vector1<f64> {
        let (_, alpha, _, da) = polar(&(xj.t - xi.t));
        if let Some((hi, hj)) = j {
            *hi = Pose2::block(&-(da * xi.rotation()));
            *hj = Pose2::block(&(da * xj.rotation()));
        }
        Vector1::new(wrap_angle(alpha - self.bearing))
    }

    fn validate(&self) -> Result<(), FactorError> {
        check_finite("measurement.bearing", &[self.bearing])
    }

    fn sample(rng: &mut dyn RngCore) -> (Self, (Pose2, Pose2)) {
        let xi = random::pose2(rng);
        let xj = Pose2::random_near(rng, &xi.t);
        let d = xj.t - xi.t;
        let bearing = wrap_angle(d.y.atan2(d.x) + random::uniform(rng, -0.3, 0.3));
        (Self { bearing }, (xi, xj))
    }
}

fg_core::register_model!("bearing_world_pose2" => BearingWorld, pose3: "direction_world");
