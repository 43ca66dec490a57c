//! SO(3) on unit quaternions.
//!
//! Chart: right perturbation, `R ⊕ ω = R · Exp(ω)`, `local(R, S) = Log(R⁻¹ S)`, with
//! `ω ∈ ℝ³` in the body frame of `R`. `Log` returns angles in `[0, π]`.

use nalgebra::{Matrix3, Quaternion, UnitQuaternion, Vector3};

use super::coefficients::{jl_coeffs, jr_inv_coeff};

/// The skew-symmetric matrix `⌊w⌋×` with `⌊w⌋× v = w × v`.
pub fn skew(w: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -w.z, w.y, w.z, 0.0, -w.x, -w.y, w.x, 0.0)
}

/// A rotation in 3-D, stored as a unit quaternion `q = (w, x, y, z)` (Hamilton convention,
/// `v_world = q ⊗ v_body ⊗ q*`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Rot3 {
    q: UnitQuaternion<f64>,
}

impl Default for Rot3 {
    fn default() -> Self {
        Self::identity()
    }
}

impl Rot3 {
    pub fn identity() -> Self {
        Self {
            q: UnitQuaternion::identity(),
        }
    }

    /// From quaternion components; they are normalised. Returns `None` when the norm is zero
    /// or a component is not finite.
    pub fn from_quaternion(w: f64, x: f64, y: f64, z: f64) -> Option<Self> {
        let q = Quaternion::new(w, x, y, z);
        let n = q.norm();
        if !n.is_finite() || n < 1e-12 {
            return None;
        }
        // A quaternion that is unit to rounding keeps its bits, so saved graphs reload exactly.
        let q = if (n - 1.0).abs() <= 4.0 * f64::EPSILON {
            UnitQuaternion::new_unchecked(q)
        } else {
            UnitQuaternion::new_normalize(q)
        };
        Some(Self { q })
    }

    pub fn from_unit_quaternion(q: UnitQuaternion<f64>) -> Self {
        Self { q }
    }

    /// From an axis (any non-zero length) and an angle in radians.
    pub fn from_axis_angle(axis: &Vector3<f64>, angle: f64) -> Self {
        let n = axis.norm();
        if n < 1e-300 {
            return Self::identity();
        }
        Self::exp(&(axis * (angle / n)))
    }

    /// `R = Rz(yaw) · Ry(pitch) · Rx(roll)`.
    pub fn from_rpy(roll: f64, pitch: f64, yaw: f64) -> Self {
        Self::exp(&Vector3::new(0.0, 0.0, yaw))
            .compose(&Self::exp(&Vector3::new(0.0, pitch, 0.0)))
            .compose(&Self::exp(&Vector3::new(roll, 0.0, 0.0)))
    }

    /// From a rotation matrix (assumed orthonormal).
    pub fn from_matrix(m: &Matrix3<f64>) -> Self {
        let r = nalgebra::Rotation3::from_matrix_unchecked(*m);
        Self {
            q: UnitQuaternion::from_rotation_matrix(&r),
        }
    }

    pub fn quaternion(&self) -> &UnitQuaternion<f64> {
        &self.q
    }

    /// Components `[w, x, y, z]`.
    pub fn wxyz(&self) -> [f64; 4] {
        let q = self.q.quaternion();
        [q.w, q.i, q.j, q.k]
    }

    pub fn matrix(&self) -> Matrix3<f64> {
        self.q.to_rotation_matrix().into_inner()
    }

    pub fn compose(&self, other: &Self) -> Self {
        Self {
            q: self.q * other.q,
        }
    }

    pub fn inverse(&self) -> Self {
        Self {
            q: self.q.inverse(),
        }
    }

    /// `R⁻¹ S`.
    pub fn between(&self, other: &Self) -> Self {
        Self {
            q: self.q.inverse() * other.q,
        }
    }

    pub fn rotate(&self, v: &Vector3<f64>) -> Vector3<f64> {
        self.q.transform_vector(v)
    }

    pub fn unrotate(&self, v: &Vector3<f64>) -> Vector3<f64> {
        self.q.inverse_transform_vector(v)
    }

    /// `Exp(ω) = (cos(θ/2), sin(θ/2) ω/θ)`, `θ = ‖ω‖`.
    pub fn exp(w: &Vector3<f64>) -> Self {
        let t2 = w.norm_squared();
        let t = t2.sqrt();
        let (c, k) = if t2 < 1e-8 {
            (1.0 - t2 / 8.0, 0.5 - t2 / 48.0)
        } else {
            ((0.5 * t).cos(), (0.5 * t).sin() / t)
        };
        Self {
            q: UnitQuaternion::new_normalize(Quaternion::new(c, k * w.x, k * w.y, k * w.z)),
        }
    }

    /// `Log(R) = θ a` with `θ ∈ [0, π]`; the quaternion sign is chosen with `w ≥ 0`.
    pub fn log(&self) -> Vector3<f64> {
        let q = self.q.quaternion();
        let (w, v) = if q.w < 0.0 {
            (-q.w, -q.imag())
        } else {
            (q.w, q.imag())
        };
        let n2 = v.norm_squared();
        let n = n2.sqrt();
        let scale = if n < 1e-8 {
            // 2 atan(n/w)/n with atan(x) = x - x³/3.
            2.0 / w * (1.0 - n2 / (3.0 * w * w))
        } else {
            2.0 * n.atan2(w) / n
        };
        v * scale
    }

    /// The rotation angle in `[0, π]`.
    pub fn angle(&self) -> f64 {
        self.log().norm()
    }

    /// Yaw of `R = Rz(yaw) Ry(pitch) Rx(roll)`.
    pub fn yaw(&self) -> f64 {
        let m = self.matrix();
        m[(1, 0)].atan2(m[(0, 0)])
    }

    /// `[roll, pitch, yaw]` of `R = Rz(yaw) Ry(pitch) Rx(roll)`, pitch in `[−π/2, π/2]`:
    /// `roll = atan2(R₃₂, R₃₃)`, `pitch = −asin(R₃₁)`, `yaw = atan2(R₂₁, R₁₁)`.
    pub fn rpy(&self) -> [f64; 3] {
        let m = self.matrix();
        [
            m[(2, 1)].atan2(m[(2, 2)]),
            (-m[(2, 0)]).clamp(-1.0, 1.0).asin(),
            m[(1, 0)].atan2(m[(0, 0)]),
        ]
    }
}

right_perturbation!(Rot3, Vector3<f64>);

/// Right Jacobian of SO(3): `Exp(ω + δ) ≈ Exp(ω) Exp(Jr(ω) δ)`.
/// `Jr(ω) = I − a ⌊ω⌋× + b ⌊ω⌋×²`, `a = (1 − cos θ)/θ²`, `b = (θ − sin θ)/θ³`.
pub fn right_jacobian(w: &Vector3<f64>) -> Matrix3<f64> {
    let (a, b) = jl_coeffs(w.norm_squared());
    let s = skew(w);
    Matrix3::identity() - s * a + s * s * b
}

/// Left Jacobian of SO(3), `Jl(ω) = Jr(−ω)`; it is the `V` of the SE(3) exponential.
pub fn left_jacobian(w: &Vector3<f64>) -> Matrix3<f64> {
    let (a, b) = jl_coeffs(w.norm_squared());
    let s = skew(w);
    Matrix3::identity() + s * a + s * s * b
}

/// `Jr(ω)⁻¹ = I + ½⌊ω⌋× + c ⌊ω⌋×²`, `c = 1/θ² − cot(θ/2)/(2θ)`; finite for `θ < 2π`.
pub fn right_jacobian_inv(w: &Vector3<f64>) -> Matrix3<f64> {
    let c = jr_inv_coeff(w.norm_squared());
    let s = skew(w);
    Matrix3::identity() + s * 0.5 + s * s * c
}

/// `Jl(ω)⁻¹ = Jr(−ω)⁻¹`.
pub fn left_jacobian_inv(w: &Vector3<f64>) -> Matrix3<f64> {
    let c = jr_inv_coeff(w.norm_squared());
    let s = skew(w);
    Matrix3::identity() - s * 0.5 + s * s * c
}
