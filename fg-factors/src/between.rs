//! Between factors: odometry, the paper's local state estimation (eqs. 9-20), and the
//! pose-graph edge, for every [`Pose`] type: `between_pose2`, `between_pose3`.
//!
//! `r = chart(Z⁻¹ · T_i⁻¹ T_j)`, zero at a perfect fit (NOTES item 5: the paper's eq. 12 with
//! the measured relative pose `Z = T_{k−1}⁻¹ T_k`). The chart is `lie` (full SE(3)/SE(2) log,
//! GTSAM's) or `product` (`[Log(R); t]`, the paper's). Jacobians are with respect to right
//! perturbations `T ← T Exp(δ)`: `∂r/∂δ_j = H_E`, `∂r/∂δ_i = −H_E Ad(T_j⁻¹ T_i)`, `H_E` the
//! chart's derivative at `E = Z⁻¹ T_i⁻¹ T_j`.

use fg_core::factor::FactorError;
use fg_core::typed::{Inputs, JacobiansOut};
use fg_core::{Model, Pose2, Pose3, PoseChart, Schema, Typed};
use rand::RngCore;
use serde::{Deserialize, Serialize};

use crate::common::PoseSettings;
use crate::pose::Pose;

/// A measured relative pose `Z = T_i⁻¹ T_j` and the chart of the residual.
#[derive(Clone, Debug, Serialize, Deserialize, Schema)]
#[serde(deny_unknown_fields, bound = "")]
pub struct Between<P: Pose> {
    /// Measured T_i^-1 T_j.
    #[schema(ty = "pose")]
    pub z: P,
    /// The configuration's chart.
    #[serde(default)]
    #[schema(skip)]
    pub chart: PoseChart,
}

/// The `between_pose2` factor.
pub type BetweenPose2 = Typed<Between<Pose2>>;
/// The `between_pose3` factor.
pub type BetweenPose3 = Typed<Between<Pose3>>;

/// Odometry / local state estimation / pose-graph edge: chart(Z^-1 T_i^-1 T_j)
#[fg_core::model(vars = (P, P), residual = P::Tangent, config = PoseSettings, sigmas = P::SIGMAS)]
impl<P: Pose> Model for Between<P> {
    fn configure(&mut self, c: &PoseSettings) -> Result<(), FactorError> {
        self.chart = c.chart;
        Ok(())
    }

    fn residual(&self, (xi, xj): Inputs<'_, Self>, j: JacobiansOut<'_, Self>) -> P::Tangent {
        let Some(j) = j else {
            return xi.between_residual(xj, &self.z, self.chart);
        };
        let (e, h) = xi.between_error(xj, &self.z, self.chart);
        *j = h;
        e
    }

    fn sample(rng: &mut dyn RngCore) -> (Self, (P, P)) {
        let (xi, xj) = (P::random(rng), P::random(rng));
        // The error E = Z⁻¹ T_i⁻¹ T_j is drawn from the rotation mixture, so Log is exercised
        // near the identity and near π.
        let e = P::random(rng);
        let z = xi.between(&xj).compose(&e.inverse());
        (
            Self {
                z,
                chart: PoseChart::Lie,
            },
            (xi, xj),
        )
    }
}

fg_core::register_model!("between_pose2" => Between<Pose2>, pose3: "between_pose3");
fg_core::register_model!("between_pose3" => Between<Pose3>);
