//! Trigonometric coefficients of the SO(3), SE(2) and SE(3) exponentials and Jacobians,
//! each with a Taylor series below the angle where the closed form loses digits.

/// `((1 − cos θ)/θ², (θ − sin θ)/θ³)` from `θ²`.
pub(crate) fn jl_coeffs(t2: f64) -> (f64, f64) {
    if t2 < 2.5e-3 {
        (
            0.5 - t2 / 24.0 + t2 * t2 / 720.0 - t2 * t2 * t2 / 40320.0,
            1.0 / 6.0 - t2 / 120.0 + t2 * t2 / 5040.0 - t2 * t2 * t2 / 362880.0,
        )
    } else {
        let t = t2.sqrt();
        ((1.0 - t.cos()) / t2, (t - t.sin()) / (t2 * t))
    }
}

/// `1/θ² − cot(θ/2)/(2θ)` from `θ²` (coefficient of `⌊ω⌋×²` in `Jr⁻¹`).
pub(crate) fn jr_inv_coeff(t2: f64) -> f64 {
    if t2 < 2.5e-3 {
        1.0 / 12.0 + t2 / 720.0 + t2 * t2 / 30240.0 + t2 * t2 * t2 / 1209600.0
    } else {
        let t = t2.sqrt();
        1.0 / t2 - (0.5 * t).cos() / (0.5 * t).sin() / (2.0 * t)
    }
}

/// The coefficients of Barfoot's `Q(ρ, φ)` in the SE(3) left Jacobian:
/// `c1 = (θ − sin θ)/θ³`, `c2 = (θ² + 2 cos θ − 2)/(2θ⁴)`, `c3 = (2θ − 3 sin θ + θ cos θ)/(2θ⁵)`.
pub(crate) fn q_coeffs(t2: f64) -> (f64, f64, f64) {
    if t2 < 2.5e-3 {
        (
            1.0 / 6.0 - t2 / 120.0 + t2 * t2 / 5040.0 - t2 * t2 * t2 / 362880.0,
            1.0 / 24.0 - t2 / 720.0 + t2 * t2 / 40320.0 - t2 * t2 * t2 / 3628800.0,
            1.0 / 120.0 - t2 / 2520.0 + t2 * t2 / 120960.0 - t2 * t2 * t2 / 9979200.0,
        )
    } else {
        let t = t2.sqrt();
        let (s, c) = t.sin_cos();
        (
            (t - s) / (t2 * t),
            (t2 + 2.0 * c - 2.0) / (2.0 * t2 * t2),
            (2.0 * t - 3.0 * s + t * c) / (2.0 * t2 * t2 * t),
        )
    }
}

/// `(sin θ/θ, (1 − cos θ)/θ)` for the SE(2) exponential.
pub(crate) fn se2_v_coeffs(t: f64) -> (f64, f64) {
    let t2 = t * t;
    if t2 < 2.5e-3 {
        (
            1.0 - t2 / 6.0 + t2 * t2 / 120.0 - t2 * t2 * t2 / 5040.0,
            t * (0.5 - t2 / 24.0 + t2 * t2 / 720.0 - t2 * t2 * t2 / 40320.0),
        )
    } else {
        (t.sin() / t, (1.0 - t.cos()) / t)
    }
}

/// `(θ/2) cot(θ/2)` for the SE(2) logarithm; finite for `|θ| < 2π`.
pub(crate) fn half_cot(t: f64) -> f64 {
    let t2 = t * t;
    if t2 < 2.5e-3 {
        1.0 - t2 / 12.0 - t2 * t2 / 720.0 - t2 * t2 * t2 / 30240.0
    } else {
        0.5 * t * (0.5 * t).cos() / (0.5 * t).sin()
    }
}

/// `((θ − sin θ)/θ², (1 − cos θ)/θ²)` for the SE(2) right Jacobian.
pub(crate) fn se2_jr_coeffs(t: f64) -> (f64, f64) {
    let t2 = t * t;
    if t2 < 2.5e-3 {
        (
            t * (1.0 / 6.0 - t2 / 120.0 + t2 * t2 / 5040.0 - t2 * t2 * t2 / 362880.0),
            0.5 - t2 / 24.0 + t2 * t2 / 720.0 - t2 * t2 * t2 / 40320.0,
        )
    } else {
        ((t - t.sin()) / t2, (1.0 - t.cos()) / t2)
    }
}
