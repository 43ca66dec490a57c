//! proptest strategies for rotations (near the identity, near π, and uniform), poses and
//! points, for plugin authors' property tests. Enabled by the `proptest` feature.

use std::f64::consts::PI;

use nalgebra::{Vector2, Vector3};
use proptest::prelude::*;

use crate::manifold::{Point2, Point3, Pose2, Pose3, Rot3};

/// A rotation angle in `[0, π)`: near 0 (`10⁻⁹`-`10⁻³`), near π (`π − 10⁻³`-`π − 10⁻¹`), or
/// uniform.
pub fn angle() -> impl Strategy<Value = f64> {
    prop_oneof![
        1 => (-9.0f64..-3.0).prop_map(|e| 10f64.powf(e)),
        1 => (-3.0f64..-1.0).prop_map(|e| PI - 10f64.powf(e)),
        2 => 0.0f64..PI,
    ]
}

/// A unit vector, uniform on the sphere.
pub fn unit_vector3() -> impl Strategy<Value = Vector3<f64>> {
    (-PI..PI, -1.0f64..1.0).prop_map(|(az, z)| {
        let s = (1.0 - z * z).sqrt();
        Vector3::new(s * az.cos(), s * az.sin(), z)
    })
}

pub fn rot3() -> impl Strategy<Value = Rot3> {
    (unit_vector3(), angle()).prop_map(|(axis, a)| Rot3::from_axis_angle(&axis, a))
}

pub fn point3() -> impl Strategy<Value = Point3> {
    (-10.0f64..10.0, -10.0f64..10.0, -10.0f64..10.0).prop_map(|(x, y, z)| Vector3::new(x, y, z))
}

pub fn point2() -> impl Strategy<Value = Point2> {
    (-10.0f64..10.0, -10.0f64..10.0).prop_map(|(x, y)| Vector2::new(x, y))
}

pub fn pose3() -> impl Strategy<Value = Pose3> {
    (rot3(), point3()).prop_map(|(r, t)| Pose3::new(r, t))
}

/// A heading in `(−π, π]`, with the angle mixture above and a random sign.
pub fn heading() -> impl Strategy<Value = f64> {
    (angle(), any::<bool>()).prop_map(|(a, s)| if s { a } else { -a })
}

pub fn pose2() -> impl Strategy<Value = Pose2> {
    (point2(), heading()).prop_map(|(t, h)| Pose2::new(t.x, t.y, h))
}

/// A seed for [`crate::jacobian_check::check_plugin_case`] and [`crate::random`].
pub fn seed() -> impl Strategy<Value = u64> {
    any::<u64>()
}
