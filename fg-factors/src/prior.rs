//! Priors: `r = chart(Z⁻¹ X)` on every [`Pose`] type (Jacobian `H_E` of the chart at
//! `E = Z⁻¹ X`, right perturbation), `r = p − z` on every [`Point`] type (Jacobian `I`).

use std::borrow::Cow;

use fg_core::factor::{check_finite, FactorError};
use fg_core::typed::{Inputs, Jacobians, NoConfig};
use fg_core::{FieldDoc, Model, Point2, Point3, Pose2, Pose3, PoseChart, Typed};
use rand::RngCore;
use serde::{Deserialize, Serialize};

use crate::between::Measured;
use crate::common::{docs, PoseSettings};
use crate::pose::{Point, Pose};

/// A measured pose and the chart of the residual.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields, bound = "")]
pub struct Prior<P: Pose> {
    pub z: P,
    #[serde(default)]
    pub chart: PoseChart,
}

/// The `prior_pose2` factor.
pub type PriorPose2 = Typed<Prior<Pose2>>;
/// The `prior_pose3` factor.
pub type PriorPose3 = Typed<Prior<Pose3>>;

const Z_FIELD: FieldDoc = FieldDoc {
    name: "z",
    ty: "pose or point",
    default: Cow::Borrowed("required"),
    doc: "the prior value",
};

impl<P: Pose> Model for Prior<P> {
    type Vars = (P,);
    type Residual = P::Tangent;
    type Config = PoseSettings;
    type Measurement = Measured<P>;
    const DESCRIPTION: &'static str = "Prior on a pose: chart(Z^-1 X)";
    const SIGMAS: &'static [f64] = P::SIGMAS;
    const MEASUREMENT_FIELDS: &'static [FieldDoc] = &[Z_FIELD];
    const CONFIG_FIELDS: &'static [FieldDoc] = &[docs::CHART];

    fn from_parts(c: &PoseSettings, m: Measured<P>) -> Result<Self, FactorError> {
        Ok(Self {
            z: m.z,
            chart: c.chart,
        })
    }

    fn residual(&self, (x,): Inputs<'_, Self>, j: Option<&mut Jacobians<Self>>) -> P::Tangent {
        let (e, h) = x.prior_error(&self.z, self.chart);
        if let Some(j) = j {
            *j = h;
        }
        e
    }

    fn sample(rng: &mut dyn RngCore) -> (Measured<P>, (P,)) {
        let x = P::random(rng);
        let e = P::random(rng);
        (
            Measured {
                z: x.compose(&e.inverse()),
            },
            (x,),
        )
    }
}

fg_core::register_model!("prior_pose2" => Prior<Pose2>, pose3: "prior_pose3");
fg_core::register_model!("prior_pose3" => Prior<Pose3>);

/// A measured point.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields, bound = "")]
pub struct PointPrior<P: Point> {
    pub z: P,
}

/// The `prior_point2` factor.
pub type PriorPoint2 = Typed<PointPrior<Point2>>;
/// The `prior_point3` factor.
pub type PriorPoint3 = Typed<PointPrior<Point3>>;

impl<P: Point> Model for PointPrior<P> {
    type Vars = (P,);
    type Residual = P::Diff;
    type Config = NoConfig;
    type Measurement = Self;
    const DESCRIPTION: &'static str = "Prior on a point: p - z";
    const SIGMAS: &'static [f64] = P::SIGMAS;
    const MEASUREMENT_FIELDS: &'static [FieldDoc] = &[Z_FIELD];

    fn from_parts(_: &NoConfig, m: Self) -> Result<Self, FactorError> {
        Ok(m)
    }

    fn residual(&self, (p,): Inputs<'_, Self>, j: Option<&mut Jacobians<Self>>) -> P::Diff {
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
