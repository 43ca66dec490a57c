//! A variable type from a plugin: the constant bias `b` (m) a robot's UWB radio adds to every
//! range it measures (antenna delay), `b ⊕ δ = b + δ`; and the range that reads it,
//! `r = ‖t_j − t_i‖ + b − z`. With `t ← t + R v` and `u = (t_j − t_i)/‖t_j − t_i‖`:
//! `∂r/∂v_i = −uᵀ R_i`, `∂r/∂v_j = uᵀ R_j`, `∂r/∂b = 1`; zero on the rotations.

use fg_core::{random, FactorError, Inputs, JacobiansOut, Manifold, Model, Pose3, Schema};
use nalgebra::Vector1;
use serde::{Deserialize, Serialize};

#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize, Schema)]
#[serde(deny_unknown_fields)]
pub struct RangeBias {
    /// The bias (m) added to every range.
    pub b: f64,
}

impl Manifold for RangeBias {
    const NAME: &'static str = "range_bias";
    const DESCRIPTION: &'static str = "Example plugin: a UWB radio's range bias (m)";
    const DIM: usize = 1;
    fn retract(&self, d: &[f64]) -> Self {
        Self { b: self.b + d[0] }
    }
    fn local(&self, other: &Self, out: &mut [f64]) {
        out[0] = other.b - self.b;
    }
    fn is_finite(&self) -> bool {
        self.b.is_finite()
    }
}

fg_core::register_variable!(RangeBias);

#[derive(Clone, Debug, Serialize, Deserialize, Schema)]
#[serde(deny_unknown_fields)]
pub struct BiasedRange {
    /// Measured range (m), bias included.
    pub range: f64,
}

/// Example plugin: UWB range of two Pose3 with a bias variable
#[fg_core::model(vars = (Pose3, Pose3, RangeBias), sigmas = [0.1])]
impl Model for BiasedRange {
    fn residual(&self, (a, b, c): Inputs<'_, Self>, j: JacobiansOut<'_, Self>) -> Vector1<f64> {
        let d = b.t - a.t;
        let n = d.norm().max(1e-9);
        if let Some((ja, jb, jc)) = j {
            let u = (d / n).transpose();
            ja.fixed_view_mut::<1, 3>(0, 3)
                .copy_from(&(-u * a.rot.matrix()));
            jb.fixed_view_mut::<1, 3>(0, 3)
                .copy_from(&(u * b.rot.matrix()));
            jc[0] = 1.0;
        }
        Vector1::new(n + c.b - self.range)
    }

    fn validate(&self) -> Result<(), FactorError> {
        fg_core::factor::check_finite("measurement.range", &[self.range])
    }

    fn sample(rng: &mut dyn rand::RngCore) -> (Self, (Pose3, Pose3, RangeBias)) {
        let bias = RangeBias {
            b: random::uniform(rng, -0.5, 0.5),
        };
        let range = random::uniform(rng, 0.5, 10.0);
        (
            Self { range },
            (random::pose3(rng), random::pose3(rng), bias),
        )
    }
}

fg_core::register_model!("range_biased_pose3" => BiasedRange);
