//! What the factor models need of a variable type, so that one model serves `Pose2` and
//! `Pose3` (and points where a position is all it reads).
//!
//! Perturbations are the canonical ones of [`fg_core::manifold`]: `T ← T Exp(δ)` for poses
//! (so a position moves by `R v`), `p ← p + δ` for points.

use fg_core::typed::{Fixed, Residual};
use fg_core::{random, Point2, Point3, Pose2, Pose3, PoseChart};
use nalgebra::{SMatrix, SVector, Vector3};
use rand::RngCore;
use serde::de::DeserializeOwned;
use serde::Serialize;

/// The blocks of a residual `r` on one variable `P`.
pub type Unary<R, P> = <R as Residual>::Blocks<(P,)>;
/// The blocks of a residual `r` on two variables `(P, Q)`.
pub type Binary<R, P, Q> = <R as Residual>::Blocks<(P, Q)>;

/// A pose group: relative poses, the chart of a relative pose, samples.
pub trait Pose: Fixed + Serialize + DeserializeOwned {
    /// The tangent vector, which is also the residual of a pose factor.
    type Tangent: Residual;
    /// `σ = 0.01` on every tangent axis (rad, m): the default of the pose factors.
    const SIGMAS: &'static [f64];
    /// `r = chart(Z⁻¹ T⁻¹ S)` and its blocks `(H_T, H_S)` (see `between`).
    fn between_error(
        &self,
        other: &Self,
        z: &Self,
        chart: PoseChart,
    ) -> (Self::Tangent, Binary<Self::Tangent, Self, Self>);
    /// `r = chart(Z⁻¹ T⁻¹ S)` alone.
    fn between_residual(&self, other: &Self, z: &Self, chart: PoseChart) -> Self::Tangent;
    /// `r = chart(Z⁻¹ X)` and its block `H_E` (right perturbation of `X`).
    fn prior_error(
        &self,
        z: &Self,
        chart: PoseChart,
    ) -> (Self::Tangent, Unary<Self::Tangent, Self>);
    fn compose(&self, other: &Self) -> Self;
    fn inverse(&self) -> Self;
    fn between(&self, other: &Self) -> Self;
    /// A random pose (rotations from a mixture that reaches the identity and π).
    fn random(rng: &mut dyn RngCore) -> Self;
}

/// [`Pose`] from a pose type's own operations: `$n` tangent axes, `$residual` its
/// `between_residual`, `$random` its sampler.
macro_rules! pose_impl {
    ($p:ident, $n:literal, $residual:path, $random:path) => {
        impl Pose for $p {
            type Tangent = SVector<f64, $n>;
            const SIGMAS: &'static [f64] = &[0.01; $n];
            fn between_error(
                &self,
                other: &Self,
                z: &Self,
                chart: PoseChart,
            ) -> (Self::Tangent, Binary<Self::Tangent, Self, Self>) {
                let (r, hi, hj) = $p::between_error(self, other, z, chart);
                (r, (hi, hj))
            }
            fn between_residual(&self, other: &Self, z: &Self, chart: PoseChart) -> Self::Tangent {
                $residual(self, other, z, chart)
            }
            fn prior_error(
                &self,
                z: &Self,
                chart: PoseChart,
            ) -> (Self::Tangent, Unary<Self::Tangent, Self>) {
                let (r, h) = $p::chart_coordinates(&z.between(self), chart);
                (r, (h,))
            }
            fn compose(&self, other: &Self) -> Self {
                $p::compose(self, other)
            }
            fn inverse(&self) -> Self {
                $p::inverse(self)
            }
            fn between(&self, other: &Self) -> Self {
                $p::between(self, other)
            }
            fn random(rng: &mut dyn RngCore) -> Self {
                $random(rng)
            }
        }
    };
}

/// `r = chart(Z⁻¹ T⁻¹ S)` of `Pose2::between_error` without its blocks.
fn pose2_between_residual(a: &Pose2, b: &Pose2, z: &Pose2, chart: PoseChart) -> Vector3<f64> {
    Pose2::between_error(a, b, z, chart).0
}

pose_impl!(Pose3, 6, Pose3::between_residual, random::pose3);
pose_impl!(Pose2, 3, pose2_between_residual, random::pose2);

/// A variable with a position in the world (`[x, y, 0]` for planar types).
pub trait Position: Fixed {
    fn position(&self) -> Vector3<f64>;
    /// `gᵀ ∂p/∂δ`: the block of a scalar function of the position with gradient `g`.
    fn gradient(&self, g: &Vector3<f64>) -> Self::Block<1>;
    /// A random value at a distance in `[lo, hi]` from `p` (`p`'s height ignored in 2-D).
    fn random_near(rng: &mut dyn RngCore, p: &Vector3<f64>, lo: f64, hi: f64) -> Self;
}

impl Position for Pose3 {
    fn position(&self) -> Vector3<f64> {
        self.t
    }
    fn gradient(&self, g: &Vector3<f64>) -> SMatrix<f64, 1, 6> {
        let v = self.rot.unrotate(g);
        SMatrix::<f64, 1, 6>::new(0.0, 0.0, 0.0, v.x, v.y, v.z)
    }
    fn random_near(rng: &mut dyn RngCore, p: &Vector3<f64>, lo: f64, hi: f64) -> Self {
        let mut x = random::pose3(rng);
        x.t = random::point3_at_distance(rng, p, lo, hi);
        x
    }
}

impl Position for Pose2 {
    fn position(&self) -> Vector3<f64> {
        Vector3::new(self.t.x, self.t.y, 0.0)
    }
    fn gradient(&self, g: &Vector3<f64>) -> SMatrix<f64, 1, 3> {
        let v = self.rotation().transpose() * g.xy();
        SMatrix::<f64, 1, 3>::new(v.x, v.y, 0.0)
    }
    fn random_near(rng: &mut dyn RngCore, p: &Vector3<f64>, lo: f64, hi: f64) -> Self {
        let mut x = random::pose2(rng);
        x.t = random::point2_at_distance(rng, &p.xy(), lo, hi);
        x
    }
}

impl Position for Point3 {
    fn position(&self) -> Vector3<f64> {
        *self
    }
    fn gradient(&self, g: &Vector3<f64>) -> SMatrix<f64, 1, 3> {
        g.transpose()
    }
    fn random_near(rng: &mut dyn RngCore, p: &Vector3<f64>, lo: f64, hi: f64) -> Self {
        random::point3_at_distance(rng, p, lo, hi)
    }
}

impl Position for Point2 {
    fn position(&self) -> Vector3<f64> {
        Vector3::new(self.x, self.y, 0.0)
    }
    fn gradient(&self, g: &Vector3<f64>) -> SMatrix<f64, 1, 2> {
        SMatrix::<f64, 1, 2>::new(g.x, g.y)
    }
    fn random_near(rng: &mut dyn RngCore, p: &Vector3<f64>, lo: f64, hi: f64) -> Self {
        random::point2_at_distance(rng, &p.xy(), lo, hi)
    }
}

/// A point: `p − z` with the identity as its Jacobian.
pub trait Point: Fixed + Serialize + DeserializeOwned {
    type Diff: Residual;
    /// `σ = 0.1` m per axis: the default of the point prior.
    const SIGMAS: &'static [f64];
    fn minus(&self, z: &Self) -> Self::Diff;
    fn identity() -> Unary<Self::Diff, Self>;
    fn entries(&self) -> &[f64];
    fn random(rng: &mut dyn RngCore) -> Self;
}

/// [`Point`] for the `$n`-vector point type `$p`, `$random` its sampler.
macro_rules! point_impl {
    ($p:ident, $n:literal, $random:path) => {
        impl Point for $p {
            type Diff = SVector<f64, $n>;
            const SIGMAS: &'static [f64] = &[0.1; $n];
            fn minus(&self, z: &Self) -> SVector<f64, $n> {
                self - z
            }
            fn identity() -> (SMatrix<f64, $n, $n>,) {
                (SMatrix::identity(),)
            }
            fn entries(&self) -> &[f64] {
                self.as_slice()
            }
            fn random(rng: &mut dyn RngCore) -> Self {
                $random(rng)
            }
        }
    };
}

point_impl!(Point2, 2, random::point2);
point_impl!(Point3, 3, random::point3);
