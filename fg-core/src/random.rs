//! Random variables for tests and the Jacobian sweep, from any `rand` generator.
//!
//! Rotation angles are drawn from a mixture: a quarter near the identity (`10⁻⁹` to `10⁻³`
//! rad, log-uniform), a quarter near π (`π − 10⁻³` to `π − 10⁻¹`), the rest uniform on
//! `[0, π)`; axes are uniform on the sphere. Translations are uniform on `[−10, 10]` per axis.

use std::f64::consts::PI;

use nalgebra::{Vector2, Vector3};
use rand::Rng;
use rand_distr::StandardNormal;

use crate::manifold::{wrap_angle, Point2, Point3, Pose2, Pose3, Rot3};

/// A standard normal sample (`rand_distr`'s ziggurat).
pub fn normal<R: Rng + ?Sized>(rng: &mut R) -> f64 {
    rng.sample(StandardNormal)
}

/// Uniform on `[lo, hi)`.
pub fn uniform<R: Rng + ?Sized>(rng: &mut R, lo: f64, hi: f64) -> f64 {
    lo + (hi - lo) * rng.random::<f64>()
}

/// A rotation angle in `[0, π)` from the mixture above.
pub fn angle<R: Rng + ?Sized>(rng: &mut R) -> f64 {
    match rng.random_range(0..4) {
        0 => 10f64.powf(uniform(rng, -9.0, -3.0)),
        1 => PI - 10f64.powf(uniform(rng, -3.0, -1.0)),
        _ => uniform(rng, 0.0, PI),
    }
}

/// A heading in `(−π, π]` from the same mixture, with a random sign.
pub fn heading<R: Rng + ?Sized>(rng: &mut R) -> f64 {
    let a = angle(rng);
    wrap_angle(if rng.random::<bool>() { a } else { -a })
}

pub fn unit_vector3<R: Rng + ?Sized>(rng: &mut R) -> Vector3<f64> {
    loop {
        let v = Vector3::new(normal(rng), normal(rng), normal(rng));
        let n = v.norm();
        if n > 1e-6 {
            return v / n;
        }
    }
}

pub fn rot3<R: Rng + ?Sized>(rng: &mut R) -> Rot3 {
    let axis = unit_vector3(rng);
    Rot3::from_axis_angle(&axis, angle(rng))
}

pub fn point3<R: Rng + ?Sized>(rng: &mut R) -> Point3 {
    Vector3::new(
        uniform(rng, -10.0, 10.0),
        uniform(rng, -10.0, 10.0),
        uniform(rng, -10.0, 10.0),
    )
}

pub fn point2<R: Rng + ?Sized>(rng: &mut R) -> Point2 {
    Vector2::new(uniform(rng, -10.0, 10.0), uniform(rng, -10.0, 10.0))
}

pub fn pose3<R: Rng + ?Sized>(rng: &mut R) -> Pose3 {
    Pose3::new(rot3(rng), point3(rng))
}

pub fn pose2<R: Rng + ?Sized>(rng: &mut R) -> Pose2 {
    let t = point2(rng);
    Pose2::new(t.x, t.y, heading(rng))
}

/// A second position at a distance in `[d_min, d_max]` from `p`, in a uniform direction.
pub fn point3_at_distance<R: Rng + ?Sized>(
    rng: &mut R,
    p: &Point3,
    d_min: f64,
    d_max: f64,
) -> Point3 {
    p + unit_vector3(rng) * uniform(rng, d_min, d_max)
}

/// As [`point3_at_distance`], in the plane.
pub fn point2_at_distance<R: Rng + ?Sized>(
    rng: &mut R,
    p: &Point2,
    d_min: f64,
    d_max: f64,
) -> Point2 {
    let a = uniform(rng, -PI, PI);
    p + Vector2::new(a.cos(), a.sin()) * uniform(rng, d_min, d_max)
}
