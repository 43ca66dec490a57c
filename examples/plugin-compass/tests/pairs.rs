//! Random pose pairs with the hand-written `between_pose3` and the autodiff one on the same
//! measurement, for the equality test and the benchmark (`benches/autodiff.rs` includes this
//! file).

use fg_core::{random, Key, NoiseModel, PoseChart, Typed, Values};
use fg_factors::between::{Between, BetweenPose3};
use plugin_compass::BetweenAutodiff;
use rand::rngs::StdRng;
use rand::SeedableRng;

/// `n` cases `(hand-written, autodiff, values)` from `seed`: `x_i`, `x_j` and a measurement
/// `z = x_i⁻¹ x_j e⁻¹` off by a random `e`.
pub fn pairs(seed: u64, n: usize) -> Vec<(BetweenPose3, Typed<BetweenAutodiff>, Values)> {
    let mut rng = StdRng::seed_from_u64(seed);
    let keys = [Key::pose(0, 0), Key::pose(0, 1)];
    let noise = NoiseModel::isotropic(6, 0.1).unwrap();
    (0..n)
        .map(|_| {
            let (xi, xj, e) = (
                random::pose3(&mut rng),
                random::pose3(&mut rng),
                random::pose3(&mut rng),
            );
            let z = xi.between(&xj).compose(&e.inverse());
            let mut v = Values::new();
            v.set(keys[0], xi);
            v.set(keys[1], xj);
            let chart = PoseChart::Lie;
            let hand: BetweenPose3 = Typed::new(keys, Between { z, chart }, noise.clone());
            let auto = Typed::new(keys, BetweenAutodiff { z }, noise.clone());
            (hand, auto, v)
        })
        .collect()
}
