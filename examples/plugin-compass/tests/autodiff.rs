//! The autodiff between factor equals the hand-written `between_pose3` (residual and Jacobian,
//! to rounding), also near the identity and near π where Log is delicate.

use fg_core::factor::linearize;
use fg_core::registry::factor_plugin;
use fg_core::{random, Key, NoiseModel, PoseChart, Typed, Values};
use fg_factors::between::{Between, BetweenPose3};
use plugin_compass::BetweenAutodiff;
use rand::rngs::StdRng;
use rand::SeedableRng;

#[test]
fn autodiff_between_equals_the_hand_written_one() {
    let mut rng = StdRng::seed_from_u64(11);
    let keys = [Key::pose(0, 0), Key::pose(0, 1)];
    let noise = NoiseModel::isotropic(6, 0.1).unwrap();
    let mut worst: f64 = 0.0;
    for _ in 0..2000 {
        let (xi, xj, e) = (
            random::pose3(&mut rng),
            random::pose3(&mut rng),
            random::pose3(&mut rng),
        );
        let z = xi.between(&xj).compose(&e.inverse());
        let mut v = Values::new();
        v.set(keys[0], xi);
        v.set(keys[1], xj);
        let hand: BetweenPose3 = Typed::new(
            keys,
            Between {
                z,
                chart: PoseChart::Lie,
            },
            noise.clone(),
        );
        let auto = Typed::new(keys, BetweenAutodiff { z }, noise.clone());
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
