//! The autodiff between factor equals the hand-written `between_pose3` (residual and Jacobian,
//! to rounding) on 2000 random pose pairs.

use fg_core::autodiff;
use fg_core::factor::linearize;
use fg_core::jacobian_check::{check_jacobians, CheckOptions};
use fg_core::registry::factor_plugin;
use fg_core::{
    random, Inputs, JacobiansOut, Key, Model, NoiseModel, Point3, Pose2, Rot3, Typed, Values,
};
use nalgebra::{Matrix3, SVector, Vector2, Vector3};

#[test]
fn autodiff_between_equals_the_hand_written_one() {
    let mut worst: f64 = 0.0;
    for (hand, auto, v) in crate::pairs::pairs(11, 2000) {
        let (mut r1, mut j1, mut r2, mut j2) = ([0.0; 6], [0.0; 72], [0.0; 6], [0.0; 72]);
        linearize(&hand, &v, &mut r1, &mut j1).unwrap();
        linearize(&auto, &v, &mut r2, &mut j2).unwrap();
        for (a, b) in r1.iter().chain(&j1).zip(r2.iter().chain(&j2)) {
            worst = worst.max((a - b).abs() / (1.0 + a.abs()));
        }
    }
    assert!(worst < 1e-9, "largest relative difference {worst:e}");
    assert!(factor_plugin("between_pose3_autodiff").is_ok());
}

/// A model over a rotation, a point and a planar pose, written once over any scalar, so every
/// other [`autodiff::Lift`] is exercised: `r = [R p; t_q + Rot(θ_q) p_xy]`.
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize, fg_core::Schema)]
struct Mixed {}

impl autodiff::AutoDiff<5> for Mixed {
    fn residual_ad<T: autodiff::Real>(
        &self,
        (r, p, q): (Matrix3<T>, Vector3<T>, autodiff::Pose2Of<T>),
    ) -> SVector<T, 5> {
        let rp = autodiff::mulv(&r, &p);
        let (s, c) = (q.theta.sin(), q.theta.cos());
        let u = q.t + Vector2::new(c * p.x - s * p.y, s * p.x + c * p.y);
        SVector::<T, 5>::new(rp.x, rp.y, rp.z, u.x, u.y)
    }
}

/// test: rotation, point and planar pose by autodiff
#[fg_core::model(vars = (Rot3, Point3, Pose2), sigmas = [0.1; 5])]
impl Model for Mixed {
    fn residual(&self, x: Inputs<'_, Self>, j: JacobiansOut<'_, Self>) -> SVector<f64, 5> {
        autodiff::evaluate(self, x, j)
    }

    fn sample(rng: &mut dyn rand::RngCore) -> (Self, (Rot3, Point3, Pose2)) {
        (
            Self {},
            (random::rot3(rng), random::point3(rng), random::pose2(rng)),
        )
    }
}

fg_core::register_model!("test_mixed_autodiff" => Mixed);

#[test]
fn autodiff_of_rotation_point_and_planar_pose_passes_the_checker() {
    use rand::SeedableRng;
    let keys = [Key::pose(0, 0), Key::landmark(1), Key::pose(1, 0)];
    let noise = NoiseModel::isotropic(5, 0.1).unwrap();
    let mut rng = rand::rngs::StdRng::seed_from_u64(3);
    for _ in 0..200 {
        let (m, (r, p, q)) = Mixed::sample(&mut rng);
        let mut v = Values::new();
        v.set(keys[0], r);
        v.set(keys[1], p);
        v.set(keys[2], q);
        let f = Typed::new(keys, m, noise.clone());
        let report = check_jacobians(&f, &v, &CheckOptions::default()).unwrap();
        assert!(report.passed(), "{report:?}");
    }
}
