//! Priors: `r = chart(Z⁻¹ X)` on every [`Pose`] type (Jacobian `H_E` of the chart at
//! `E = Z⁻¹ X`, right perturbation), `r = p − z` on every [`Point`] type (Jacobian `I`).

use fg_core::factor::{check_finite, FactorError};
use fg_core::typed::{Inputs, JacobiansOut};
use fg_core::{Model, Point2, Point3, Pose2, Pose3, PoseChart, Schema, Typed};
use rand::RngCore;
use serde::{Deserialize, Serialize};

use crate::common::PoseSettings;
use crate::pose::{Point, Pose};

/// A measured pose and the chart of the residual.
#[derive(Clone, Debug, Serialize, Deserialize, Schema)]
#[serde(deny_unknown_fields, bound = "")]
pub struct Prior<P: Pose> {
    /// The prior value.
    #[schema(ty = "pose")]
    pub z: P,
    /// The configuration's chart.
    #[serde(default)]
    #[schema(skip)]
    pub chart: PoseChart,
}

/// The `prior_pose2` factor.
pub type PriorPose2 = Typed<Prior<Pose2>>;
/// The `prior_pose3` factor.
pub type PriorPose3 = Typed<Prior<Pose3>>;

/// Prior on a pose: chart(Z^-1 X)
#[fg_core::model(vars = (P,), residual = P::Tangent, config = PoseSettings, sigmas = P::SIGMAS)]
impl<P: Pose> Model for Prior<P> {
    fn configure(&mut self, c: &PoseSettings) -> Result<(), FactorError> {
        self.chart = c.chart;
        Ok(())
    }

    fn residual(&self, (x,): Inputs<'_, Self>, j: JacobiansOut<'_, Self>) -> P::Tangent {
        let (e, h) = x.prior_error(&self.z, self.chart);
        if let Some(j) = j {
            *j = h;
        }
        e
    }

    fn sample(rng: &mut dyn RngCore) -> (Self, (P,)) {
        let x = P::random(rng);
        let e = P::random(rng);
        (
            Self {
                z: x.compose(&e.inverse()),
                chart: PoseChart::Lie,
            },
            (x,),
        )
    }
}

fg_core::register_model!("prior_pose2" => Prior<Pose2>, pose3: "prior_pose3");
fg_core::register_model!("prior_pose3" => Prior<Pose3>);

/// A measured point.
#[derive(Clone, Debug, Serialize, Deserialize, Schema)]
#[serde(deny_unknown_fields, bound = "")]
pub struct PointPrior<P: Point> {
    /// The prior value.
    #[schema(ty = "point")]
    pub z: P,
}

/// The `prior_point2` factor.
pub type PriorPoint2 = Typed<PointPrior<Point2>>;
/// The `prior_point3` factor.
pub type PriorPoint3 = Typed<PointPrior<Point3>>;

/// Prior on a point: p - z
#[fg_core::model(vars = (P,), residual = P::Diff, sigmas = P::SIGMAS)]
impl<P: Point> Model for PointPrior<P> {
    fn residual(&self, (p,): Inputs<'_, Self>, j: JacobiansOut<'_, Self>) -> P::Diff {
        if let Some(j) = j {
            *j = P::identity();
        }
        p.minus(&self.z)
    }

    fn validate(&self) -> Result<(), FactorError> {
        check_finite("measurement.z", self.z.entries())
    }

    fn sample(rng: &mut dyn RngCore) -> (Self, (P,)) {
        (Self { z: P::random(rng) }, (P::random(rng),))
    }
}

fg_core::register_model!("prior_point2" => PointPrior<Point2>);
fg_core::register_model!("prior_point3" => PointPrior<Point3>);
