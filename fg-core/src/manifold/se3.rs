//! SE(3) as a unit quaternion and a translation, `T = [R(q) p; 0 1]` (body to world).
//!
//! Tangent vectors are ordered `ξ = [ω; v]` (rotation first, as GTSAM and the paper's
//! `x = [q, p]`). The canonical retraction, used by solvers and the Jacobian checker, is the
//! right perturbation `T ⊕ ξ = T · Exp(ξ)`; its derivative at `ξ = 0` equals that of the
//! product retraction `(R Exp(ω), p + R v)`, so a Jacobian is valid for both.
//!
//! Two charts map a relative pose `E` to a 6-vector, selectable per factor ([`PoseChart`]):
//! - `Lie`: the full SE(3) logarithm, `Log(E)` (GTSAM's pose-graph residual);
//! - `Product`: SO(3) × ℝ³, `[Log(R_E); t_E]` (the chart of the paper's eqs. 13-20).

use nalgebra::{Matrix3, Matrix6, Vector3, Vector6};
use serde::{Deserialize, Serialize};

use super::coefficients::q_coeffs;
use super::so3::{left_jacobian, left_jacobian_inv, right_jacobian_inv, skew, Rot3};

/// Which chart turns a relative pose into a residual vector.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub enum PoseChart {
    /// Full Lie-group logarithm (SE(3) or SE(2)).
    #[default]
    #[serde(rename = "lie", alias = "se3", alias = "se2")]
    Lie,
    /// Rotation logarithm and body-frame translation (SO(3)×ℝ³ or SO(2)×ℝ²).
    #[serde(rename = "product", alias = "so3xr3", alias = "so2xr2")]
    Product,
}

impl std::str::FromStr for PoseChart {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "lie" | "se3" | "se2" => Ok(Self::Lie),
            "product" | "so3xr3" | "so2xr2" => Ok(Self::Product),
            _ => Err(format!(
                "unknown chart `{s}`: expected one of se3 (lie), so3xr3 (product)"
            )),
        }
    }
}

/// A rigid transform in 3-D.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Pose3 {
    pub rot: Rot3,
    pub t: Vector3<f64>,
}

/// The SE(3) adjoint in `[ω; v]` order: `Ad(T) = [R 0; ⌊t⌋× R R]`.
pub fn adjoint(t: &Pose3) -> Matrix6<f64> {
    let r = t.rot.matrix();
    let mut a = Matrix6::zeros();
    a.fixed_view_mut::<3, 3>(0, 0).copy_from(&r);
    a.fixed_view_mut::<3, 3>(3, 3).copy_from(&r);
    a.fixed_view_mut::<3, 3>(3, 0).copy_from(&(skew(&t.t) * r));
    a
}

/// Barfoot's `Q(v, ω)`, the lower-left block of the SE(3) left Jacobian in `[ω; v]` order.
fn q_block(w: &Vector3<f64>, v: &Vector3<f64>) -> Matrix3<f64> {
    let (c1, c2, c3) = q_coeffs(w.norm_squared());
    let p = skew(w);
    let r = skew(v);
    let pr = p * r;
    let rp = r * p;
    let prp = pr * p;
    let pp = p * p;
    r * 0.5 + (pr + rp + prp) * c1 + (pp * r + rp * p - prp * 3.0) * c2 + (prp * p + pp * rp) * c3
}

/// Left Jacobian of SE(3) in `[ω; v]` order: `[Jl 0; Q Jl]`.
pub fn se3_left_jacobian(xi: &Vector6<f64>) -> Matrix6<f64> {
    let w = xi.fixed_rows::<3>(0).into_owned();
    let v = xi.fixed_rows::<3>(3).into_owned();
    let jl = left_jacobian(&w);
    let mut j = Matrix6::zeros();
    j.fixed_view_mut::<3, 3>(0, 0).copy_from(&jl);
    j.fixed_view_mut::<3, 3>(3, 3).copy_from(&jl);
    j.fixed_view_mut::<3, 3>(3, 0).copy_from(&q_block(&w, &v));
    j
}

/// Inverse right Jacobian of SE(3), `Jr(ξ)⁻¹ = Jl(−ξ)⁻¹ = [J⁻¹ 0; −J⁻¹ Q J⁻¹ J⁻¹]` with
/// `J = Jl(−ω)`, `Q = Q(−v, −ω)`: `Log(E Exp(δ)) ≈ Log(E) + Jr⁻¹ δ`.
pub fn se3_right_jacobian_inv(xi: &Vector6<f64>) -> Matrix6<f64> {
    let w = -xi.fixed_rows::<3>(0).into_owned();
    let v = -xi.fixed_rows::<3>(3).into_owned();
    let ji = left_jacobian_inv(&w);
    let q = q_block(&w, &v);
    let mut j = Matrix6::zeros();
    j.fixed_view_mut::<3, 3>(0, 0).copy_from(&ji);
    j.fixed_view_mut::<3, 3>(3, 3).copy_from(&ji);
    j.fixed_view_mut::<3, 3>(3, 0).copy_from(&(-ji * q * ji));
    j
}

impl Pose3 {
    pub fn identity() -> Self {
        Self::default()
    }

    pub fn new(rot: Rot3, t: Vector3<f64>) -> Self {
        Self { rot, t }
    }

    pub fn compose(&self, other: &Self) -> Self {
        Self {
            rot: self.rot.compose(&other.rot),
            t: self.t + self.rot.rotate(&other.t),
        }
    }

    pub fn inverse(&self) -> Self {
        let ri = self.rot.inverse();
        Self {
            rot: ri,
            t: -ri.rotate(&self.t),
        }
    }

    /// `T⁻¹ S`.
    pub fn between(&self, other: &Self) -> Self {
        Self {
            rot: self.rot.between(&other.rot),
            t: self.rot.unrotate(&(other.t - self.t)),
        }
    }

    /// `T p` (a point from the body frame to the world frame).
    pub fn transform_from(&self, p: &Vector3<f64>) -> Vector3<f64> {
        self.t + self.rot.rotate(p)
    }

    /// `T⁻¹ p`.
    pub fn transform_to(&self, p: &Vector3<f64>) -> Vector3<f64> {
        self.rot.unrotate(&(p - self.t))
    }

    /// `Exp([ω; v]) = (Exp(ω), Jl(ω) v)`.
    pub fn exp(xi: &Vector6<f64>) -> Self {
        let w = xi.fixed_rows::<3>(0).into_owned();
        let v = xi.fixed_rows::<3>(3).into_owned();
        Self {
            rot: Rot3::exp(&w),
            t: left_jacobian(&w) * v,
        }
    }

    /// `Log(T) = [ω; Jl(ω)⁻¹ t]`, `ω = Log(R)`.
    pub fn log(&self) -> Vector6<f64> {
        let w = self.rot.log();
        let v = left_jacobian_inv(&w) * self.t;
        Vector6::new(w.x, w.y, w.z, v.x, v.y, v.z)
    }

    /// Retraction of a chart: `Lie` is [`Pose3::retract`]; `Product` is `(R Exp(ω), p + R v)`.
    pub fn retract_chart(&self, chart: PoseChart, xi: &Vector6<f64>) -> Self {
        match chart {
            PoseChart::Lie => self.retract(xi),
            PoseChart::Product => {
                let w = xi.fixed_rows::<3>(0).into_owned();
                let v = xi.fixed_rows::<3>(3).into_owned();
                Self {
                    rot: self.rot.retract(&w),
                    t: self.t + self.rot.rotate(&v),
                }
            }
        }
    }

    /// Chart coordinates of a relative pose `E`: `Log(E)` or `[Log(R_E); t_E]`, with the
    /// Jacobian with respect to a right perturbation of `E`.
    pub fn chart_coordinates(e: &Self, chart: PoseChart) -> (Vector6<f64>, Matrix6<f64>) {
        match chart {
            PoseChart::Lie => {
                let r = e.log();
                (r, se3_right_jacobian_inv(&r))
            }
            PoseChart::Product => {
                let w = e.rot.log();
                let mut h = Matrix6::zeros();
                h.fixed_view_mut::<3, 3>(0, 0)
                    .copy_from(&right_jacobian_inv(&w));
                h.fixed_view_mut::<3, 3>(3, 3).copy_from(&e.rot.matrix());
                (Vector6::new(w.x, w.y, w.z, e.t.x, e.t.y, e.t.z), h)
            }
        }
    }

    /// The coordinates of [`Pose3::chart_coordinates`] without the Jacobian.
    pub fn chart_point(e: &Self, chart: PoseChart) -> Vector6<f64> {
        match chart {
            PoseChart::Lie => e.log(),
            PoseChart::Product => {
                let w = e.rot.log();
                Vector6::new(w.x, w.y, w.z, e.t.x, e.t.y, e.t.z)
            }
        }
    }

    /// Inverse of [`Pose3::retract_chart`]: chart coordinates of `T⁻¹ S`.
    pub fn local_chart(&self, chart: PoseChart, other: &Self) -> Vector6<f64> {
        Self::chart_point(&self.between(other), chart)
    }

    /// The residual of [`Pose3::between_error`] alone: `chart(Z⁻¹ T⁻¹ S)`.
    pub fn between_residual(
        &self,
        other: &Self,
        measured: &Self,
        chart: PoseChart,
    ) -> Vector6<f64> {
        Self::chart_point(&measured.between(&self.between(other)), chart)
    }
}

right_perturbation!(Pose3, Vector6<f64>, Matrix6<f64>, adjoint);
