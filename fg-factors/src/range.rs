//! Range (UWB) between two positions (paper eqs. 26-30, NOTES item 1), for every pair of
//! [`Position`] types: `range_pose2`, `range_pose3`.
//!
//! `r = ‖p_j − p_i‖ − z`. With `u = (p_j − p_i)/d`: `∂r/∂p_i = −uᵀ`, `∂r/∂p_j = uᵀ`; through a
//! pose's right perturbation `p ← p + R v` the blocks are `−uᵀR_i` and `uᵀR_j` on `v` and zero
//! on the rotation. Below [`MIN_DISTANCE`] the direction is taken as zero (finite residual,
//! zero Jacobian).

use std::marker::PhantomData;

use fg_core::factor::{check_finite, FactorError};
use fg_core::typed::{Inputs, JacobiansOut};
use fg_core::{random, Model, Pose2, Pose3, Schema, Typed};
use nalgebra::{Vector1, Vector3};
use rand::RngCore;
use serde::{Deserialize, Serialize};

use crate::common::MIN_DISTANCE;
use crate::pose::Position;

/// A measured distance between the positions of an `A` and a `B`.
#[derive(Clone, Debug, Serialize, Deserialize, Schema)]
#[serde(deny_unknown_fields, bound = "")]
pub struct Range<A, B = A> {
    /// Measured distance (m); a noisy measurement of a short distance may be negative.
    pub range: f64,
    #[serde(skip)]
    vars: PhantomData<fn() -> (A, B)>,
}

impl<A, B> Range<A, B> {
    pub fn new(range: f64) -> Self {
        Self {
            range,
            vars: PhantomData,
        }
    }
}

/// The `range_pose2` factor.
pub type RangePose2 = Typed<Range<Pose2>>;
/// The `range_pose3` factor.
pub type RangePose3 = Typed<Range<Pose3>>;

/// UWB range between two positions: |p_j - p_i| - z
#[fg_core::model(vars = (A, B), sigmas = [0.1])]
impl<A: Position, B: Position> Model for Range<A, B> {
    fn residual(&self, (xi, xj): Inputs<'_, Self>, j: JacobiansOut<'_, Self>) -> Vector1<f64> {
        let (u, d) = unit3(&(xj.position() - xi.position()));
        if let Some((ji, jj)) = j {
            *ji = xi.gradient(&-u);
            *jj = xj.gradient(&u);
        }
        Vector1::new(d - self.range)
    }

    fn validate(&self) -> Result<(), FactorError> {
        check_finite("measurement.range", &[self.range])
    }

    fn sample(rng: &mut dyn RngCore) -> (Self, (A, B)) {
        let xi = A::random_near(rng, &Vector3::zeros(), 0.0, 20.0);
        let xj = B::random_near(rng, &xi.position(), 0.5, 20.0);
        (Self::new(random::uniform(rng, 0.0, 20.0)), (xi, xj))
    }
}

fg_core::register_model!("range_pose2" => Range<Pose2>, pose3: "range_pose3");
fg_core::register_model!("range_pose3" => Range<Pose3>);

/// The unit direction and distance of `d`, with the zero direction below [`MIN_DISTANCE`].
pub(crate) fn unit3(d: &Vector3<f64>) -> (Vector3<f64>, f64) {
    let n = d.norm();
    if n < MIN_DISTANCE {
        (Vector3::zeros(), n)
    } else {
        (d / n, n)
    }
}
