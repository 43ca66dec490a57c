//! Manifold laws for every variable type: `retract(x, local(x, y)) = y`,
//! `local(x, retract(x, d)) = d` for small `d`, exp/log round trips near the identity and π.

use std::f64::consts::PI;

use fg_core::manifold::{se3_left_jacobian, se3_right_jacobian_inv, wrap_angle};
use fg_core::strategies;
use fg_core::{Point2, Point3, Pose2, Pose3, PoseChart, Rot3, Value};
use nalgebra::{DVector, Vector3, Vector6};
use proptest::prelude::*;

fn rot_close(a: &Rot3, b: &Rot3, tol: f64) -> bool {
    a.local(b).norm() < tol
}

fn pose3_close(a: &Pose3, b: &Pose3, tol: f64) -> bool {
    rot_close(&a.rot, &b.rot, tol) && (a.t - b.t).norm() < tol * (1.0 + a.t.norm())
}

fn pose2_close(a: &Pose2, b: &Pose2, tol: f64) -> bool {
    wrap_angle(a.theta - b.theta).abs() < tol && (a.t - b.t).norm() < tol * (1.0 + a.t.norm())
}

fn small3() -> impl Strategy<Value = Vector3<f64>> {
    (-0.5f64..0.5, -0.5f64..0.5, -0.5f64..0.5).prop_map(|(a, b, c)| Vector3::new(a, b, c))
}

fn small6() -> impl Strategy<Value = Vector6<f64>> {
    (small3(), small3()).prop_map(|(w, v)| Vector6::new(w.x, w.y, w.z, v.x, v.y, v.z))
}

fn chart() -> impl Strategy<Value = PoseChart> {
    prop_oneof![Just(PoseChart::Lie), Just(PoseChart::Product)]
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(512))]

    #[test]
    fn rot3_retract_local(x in strategies::rot3(), y in strategies::rot3(), d in small3()) {
        prop_assert!(rot_close(&x.retract(&x.local(&y)), &y, 1e-10));
        prop_assert!((x.local(&x.retract(&d)) - d).norm() < 1e-10);
    }

    #[test]
    fn rot3_rpy_round_trip(r in strategies::rot3()) {
        let [roll, pitch, yaw] = r.rpy();
        prop_assert!(rot_close(&Rot3::from_rpy(roll, pitch, yaw), &r, 1e-9));
        prop_assert!(pitch.abs() <= PI / 2.0);
    }

    #[test]
    fn rot3_exp_log(axis in strategies::unit_vector3(), a in strategies::angle()) {
        let w = axis * a;
        let r = Rot3::exp(&w);
        prop_assert!((r.log() - w).norm() < 1e-10 * (1.0 + a), "angle {a}");
        prop_assert!(rot_close(&Rot3::exp(&r.log()), &r, 1e-12));
        // Quaternion and matrix agree.
        prop_assert!((r.matrix() * r.matrix().transpose() - nalgebra::Matrix3::identity()).norm() < 1e-12);
    }

    #[test]
    fn pose3_between_residual_alone_equals_with_jacobians(x in strategies::pose3(), y in strategies::pose3(), z in strategies::pose3(), c in chart()) {
        let (r, _, _) = x.between_error(&y, &z, c);
        prop_assert!((x.between_residual(&y, &z, c) - r).norm() < 1e-12);
        prop_assert!((Pose3::chart_point(&x, c) - Pose3::chart_coordinates(&x, c).0).norm() < 1e-12);
    }

    #[test]
    fn pose3_retract_local(x in strategies::pose3(), y in strategies::pose3(), d in small6(), c in chart()) {
        prop_assert!(pose3_close(&x.retract_chart(c, &x.local_chart(c, &y)), &y, 1e-9));
        prop_assert!((x.local_chart(c, &x.retract_chart(c, &d)) - d).norm() < 1e-9);
        prop_assert!(pose3_close(&x.retract(&x.local(&y)), &y, 1e-9));
    }

    #[test]
    fn pose3_exp_log(axis in strategies::unit_vector3(), a in strategies::angle(), v in small3()) {
        let w = axis * a;
        let xi = Vector6::new(w.x, w.y, w.z, v.x * 10.0, v.y * 10.0, v.z * 10.0);
        let t = Pose3::exp(&xi);
        prop_assert!((t.log() - xi).norm() < 1e-9 * (1.0 + xi.norm()), "xi {xi:?}");
        // Jr⁻¹(ξ) inverts Jr(ξ) = Jl(−ξ).
        let jr = se3_left_jacobian(&(-xi));
        let err = (se3_right_jacobian_inv(&xi) * jr - nalgebra::Matrix6::identity()).norm();
        prop_assert!(err < 1e-9, "err {err}");
    }

    #[test]
    fn pose3_group(x in strategies::pose3(), y in strategies::pose3(), p in strategies::point3()) {
        prop_assert!(pose3_close(&x.compose(&x.inverse()), &Pose3::identity(), 1e-12));
        prop_assert!(pose3_close(&x.compose(&x.between(&y)), &y, 1e-10));
        prop_assert!((x.transform_to(&x.transform_from(&p)) - p).norm() < 1e-10);
    }

    #[test]
    fn pose2_retract_local(x in strategies::pose2(), y in strategies::pose2(), d in small3(), c in chart()) {
        prop_assert!(pose2_close(&x.retract_chart(c, &x.local_chart(c, &y)), &y, 1e-9));
        prop_assert!((x.local_chart(c, &x.retract_chart(c, &d)) - d).norm() < 1e-9);
    }

    #[test]
    fn pose2_exp_log(a in strategies::heading(), v in small3()) {
        let xi = Vector3::new(v.x * 10.0, v.y * 10.0, a);
        let t = Pose2::exp(&xi);
        prop_assert!((t.log() - xi).norm() < 1e-9 * (1.0 + xi.norm()), "xi {xi:?}");
    }

    #[test]
    fn points_and_vectors(p in strategies::point3(), q in strategies::point3(), a in strategies::point2(), b in strategies::point2()) {
        for (x, y) in [
            (Value::Point3(p), Value::Point3(q)),
            (Value::Point2(a), Value::Point2(b)),
            (Value::Vector(DVector::from_column_slice(p.as_slice())), Value::Vector(DVector::from_column_slice(q.as_slice()))),
        ] {
            let d = x.local(&y).unwrap();
            let back = x.retract(d.as_slice());
            prop_assert!(back.local(&y).unwrap().norm() < 1e-12);
            let small = d * 1e-3;
            prop_assert!((x.local(&x.retract(small.as_slice())).unwrap() - &small).norm() < 1e-12);
        }
        let _: (Point2, Point3) = (a, p);
    }
}

#[test]
fn log_at_exactly_pi_and_identity() {
    for axis in [
        Vector3::x(),
        Vector3::y(),
        Vector3::z(),
        Vector3::new(1.0, 2.0, -3.0).normalize(),
    ] {
        let r = Rot3::from_axis_angle(&axis, PI);
        assert!((r.angle() - PI).abs() < 1e-12);
        assert!(rot_close(&Rot3::exp(&r.log()), &r, 1e-12));
    }
    assert_eq!(Rot3::identity().log(), Vector3::zeros());
    assert_eq!(Pose3::identity().log(), Vector6::zeros());
    assert_eq!(Pose2::identity().log(), Vector3::zeros());
    let tiny = Vector3::new(1e-12, -2e-12, 3e-12);
    assert!((Rot3::exp(&tiny).log() - tiny).norm() < 1e-24);
}

#[test]
fn rpy_convention() {
    let r = Rot3::from_rpy(0.1, -0.2, 0.3);
    assert!((r.yaw() - 0.3).abs() < 1e-12);
    let m = r.matrix();
    let (cy, sy) = (0.3f64.cos(), 0.3f64.sin());
    let rz = nalgebra::Matrix3::new(cy, -sy, 0.0, sy, cy, 0.0, 0.0, 0.0, 1.0);
    let (cp, sp) = ((-0.2f64).cos(), (-0.2f64).sin());
    let ry = nalgebra::Matrix3::new(cp, 0.0, sp, 0.0, 1.0, 0.0, -sp, 0.0, cp);
    let (cr, sr) = (0.1f64.cos(), 0.1f64.sin());
    let rx = nalgebra::Matrix3::new(1.0, 0.0, 0.0, 0.0, cr, -sr, 0.0, sr, cr);
    assert!((m - rz * ry * rx).norm() < 1e-12);
}
