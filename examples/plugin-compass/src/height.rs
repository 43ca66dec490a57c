//! A barometric height difference between two Pose3: `r = (t_j − t_i)_z − Δz`. With
//! `t ← t + R v`, `∂r/∂v_i = −e₃ᵀ R_i`, `∂r/∂v_j = e₃ᵀ R_j`; zero on the rotations.

use fg_core::{random, Inputs, JacobiansOut, Model, Pose3, Schema};
use nalgebra::Vector1;
use serde::{Deserialize, Serialize};

#[derive(Clone, Debug, Serialize, Deserialize, Schema)]
#[serde(deny_unknown_fields)]
pub struct Height {
    /// Measured height of the second pose above the first (m).
    pub dz: f64,
}

/// Example plugin: height difference of two Pose3, dz(j - i) - z
#[fg_core::model(vars = (Pose3, Pose3), sigmas = [0.05])]
impl Model for Height {
    fn residual(&self, (a, b): Inputs<'_, Self>, j: JacobiansOut<'_, Self>) -> Vector1<f64> {
        if let Some((ja, jb)) = j {
            ja.fixed_view_mut::<1, 3>(0, 3)
                .copy_from(&-a.rot.matrix().row(2));
            jb.fixed_view_mut::<1, 3>(0, 3)
                .copy_from(&b.rot.matrix().row(2));
        }
        Vector1::new(b.t.z - a.t.z - self.dz)
    }

    fn sample(rng: &mut dyn rand::RngCore) -> (Self, (Pose3, Pose3)) {
        let dz = random::uniform(rng, -3.0, 3.0);
        (Self { dz }, (random::pose3(rng), random::pose3(rng)))
    }
}

fg_core::register_model!("height_pose3" => Height);
