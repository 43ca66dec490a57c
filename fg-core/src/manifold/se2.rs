//! SE(2): a heading and a translation, `T = [R(θ) t; 0 1]` (body to world).
//!
//! Tangent vectors are ordered `ξ = [x, y, θ]` (GTSAM's order). The canonical retraction is the
//! right perturbation `T ⊕ ξ = T · Exp(ξ)`; the product chart `(t + R v, θ + ω)` has the same
//! derivative at `ξ = 0`. Charts of a relative pose `E` ([`PoseChart`]): `Lie` is `Log(E)`,
//! `Product` is `[t_E; θ_E]`. Headings are wrapped to `(−π, π]`.

use nalgebra::{Matrix2, Matrix3, Vector2, Vector3};

use super::coefficients::{half_cot, se2_jr_coeffs, se2_v_coeffs};
use super::se3::PoseChart;

/// Wraps an angle to `(−π, π]`.
pub fn wrap_angle(a: f64) -> f64 {
    let two_pi = std::f64::consts::TAU;
    let mut r = a % two_pi;
    if r > std::f64::consts::PI {
        r -= two_pi;
    } else if r <= -std::f64::consts::PI {
        r += two_pi;
    }
    r
}

/// The 2-D rotation matrix of `θ`.
pub fn rot2(theta: f64) -> Matrix2<f64> {
    let (s, c) = theta.sin_cos();
    Matrix2::new(c, -s, s, c)
}

/// A rigid transform in 2-D.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Pose2 {
    pub t: Vector2<f64>,
    /// Heading in `(−π, π]`.
    pub theta: f64,
}

/// The SE(2) adjoint in `[x, y, θ]` order: `[R [y; −x]; 0 1]`.
pub fn adjoint2(p: &Pose2) -> Matrix3<f64> {
    let (s, c) = p.theta.sin_cos();
    Matrix3::new(c, -s, p.t.y, s, c, -p.t.x, 0.0, 0.0, 1.0)
}

/// Inverse right Jacobian of SE(2): `Log(E Exp(δ)) ≈ Log(E) + Jr⁻¹ δ`, from the closed-form
/// `Jr = [A b; 0 1]`, `A = [sθ/θ (1−cθ)/θ; −(1−cθ)/θ sθ/θ]`.
pub fn se2_right_jacobian_inv(xi: &Vector3<f64>) -> Matrix3<f64> {
    let (r1, r2, t) = (xi.x, xi.y, xi.z);
    let (f1, f2) = se2_jr_coeffs(t);
    let b = Vector2::new(r1 * f1 - r2 * f2, r1 * f2 + r2 * f1);
    let hc = half_cot(t);
    let ht = 0.5 * t;
    let a_inv = Matrix2::new(hc, -ht, ht, hc);
    let c = -a_inv * b;
    Matrix3::new(
        a_inv[(0, 0)],
        a_inv[(0, 1)],
        c.x,
        a_inv[(1, 0)],
        a_inv[(1, 1)],
        c.y,
        0.0,
        0.0,
        1.0,
    )
}

impl Pose2 {
    pub fn new(x: f64, y: f64, theta: f64) -> Self {
        Self {
            t: Vector2::new(x, y),
            theta: wrap_angle(theta),
        }
    }

    pub fn identity() -> Self {
        Self::default()
    }

    pub fn rotation(&self) -> Matrix2<f64> {
        rot2(self.theta)
    }

    pub fn compose(&self, other: &Self) -> Self {
        Self {
            t: self.t + self.rotation() * other.t,
            theta: wrap_angle(self.theta + other.theta),
        }
    }

    pub fn inverse(&self) -> Self {
        Self {
            t: -(self.rotation().transpose() * self.t),
            theta: wrap_angle(-self.theta),
        }
    }

    /// `T⁻¹ S`.
    pub fn between(&self, other: &Self) -> Self {
        Self {
            t: self.rotation().transpose() * (other.t - self.t),
            theta: wrap_angle(other.theta - self.theta),
        }
    }

    /// `T p`.
    pub fn transform_from(&self, p: &Vector2<f64>) -> Vector2<f64> {
        self.t + self.rotation() * p
    }

    /// `T⁻¹ p`.
    pub fn transform_to(&self, p: &Vector2<f64>) -> Vector2<f64> {
        self.rotation().transpose() * (p - self.t)
    }

    /// `Exp([v; ω]) = (V(ω) v, ω)`, `V = [sθ/θ −(1−cθ)/θ; (1−cθ)/θ sθ/θ]`.
    pub fn exp(xi: &Vector3<f64>) -> Self {
        let (a, b) = se2_v_coeffs(xi.z);
        let v = Matrix2::new(a, -b, b, a) * Vector2::new(xi.x, xi.y);
        Self {
            t: v,
            theta: wrap_angle(xi.z),
        }
    }

    /// `Log(T) = [V(θ)⁻¹ t; θ]`, `V⁻¹ = [h θ/2; −θ/2 h]`, `h = (θ/2) cot(θ/2)`.
    pub fn log(&self) -> Vector3<f64> {
        let t = self.theta;
        let h = half_cot(t);
        let v = Matrix2::new(h, 0.5 * t, -0.5 * t, h) * self.t;
        Vector3::new(v.x, v.y, t)
    }

    /// Retraction of a chart: `Lie` is [`Pose2::retract`]; `Product` is `(t + R v, θ + ω)`.
    pub fn retract_chart(&self, chart: PoseChart, xi: &Vector3<f64>) -> Self {
        match chart {
            PoseChart::Lie => self.retract(xi),
            PoseChart::Product => Self {
                t: self.t + self.rotation() * Vector2::new(xi.x, xi.y),
                theta: wrap_angle(self.theta + xi.z),
            },
        }
    }

    /// Chart coordinates of a relative pose `E`, with the Jacobian with respect to a right
    /// perturbation of `E`.
    pub fn chart_coordinates(e: &Self, chart: PoseChart) -> (Vector3<f64>, Matrix3<f64>) {
        match chart {
            PoseChart::Lie => {
                let r = e.log();
                (r, se2_right_jacobian_inv(&r))
            }
            PoseChart::Product => {
                let (s, c) = e.theta.sin_cos();
                let h = Matrix3::new(c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0);
                (Vector3::new(e.t.x, e.t.y, e.theta), h)
            }
        }
    }

    /// Inverse of [`Pose2::retract_chart`].
    pub fn local_chart(&self, chart: PoseChart, other: &Self) -> Vector3<f64> {
        Self::chart_coordinates(&self.between(other), chart).0
    }
}

right_perturbation!(Pose2, Vector3<f64>, Matrix3<f64>, adjoint2);
