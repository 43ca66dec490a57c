//! `between_pose3` written once over any scalar, its Jacobian by forward-mode autodiff:
//! `r = Log(Z⁻¹ T_i⁻¹ T_j)` (the full SE(3) log; `fg-factors` has the hand-written form).

use fg_core::autodiff::{self, AutoDiff, Lift, Pose3Of, Real};
use fg_core::{random, Inputs, JacobiansOut, Model, Pose3, Schema};
use nalgebra::{SVector, Vector6};
use serde::{Deserialize, Serialize};

#[derive(Clone, Debug, Serialize, Deserialize, Schema)]
#[serde(deny_unknown_fields)]
pub struct BetweenAutodiff {
    /// Measured T_i^-1 T_j.
    #[schema(ty = "pose3")]
    pub z: Pose3,
}

impl AutoDiff<6> for BetweenAutodiff {
    fn residual_ad<T: Real>(&self, (xi, xj): (Pose3Of<T>, Pose3Of<T>)) -> SVector<T, 6> {
        self.z.constant::<T>().between(&xi.between(&xj)).log()
    }
}

/// Example plugin: between_pose3 by automatic differentiation
#[fg_core::model(vars = (Pose3, Pose3), sigmas = [0.01; 6])]
impl Model for BetweenAutodiff {
    fn residual(&self, x: Inputs<'_, Self>, j: JacobiansOut<'_, Self>) -> Vector6<f64> {
        autodiff::evaluate(self, x, j)
    }

    fn sample(rng: &mut dyn rand::RngCore) -> (Self, (Pose3, Pose3)) {
        let (xi, xj, e) = (random::pose3(rng), random::pose3(rng), random::pose3(rng));
        let z = xi.between(&xj).compose(&e.inverse());
        (Self { z }, (xi, xj))
    }
}

fg_core::register_model!("between_pose3_autodiff" => BetweenAutodiff);
