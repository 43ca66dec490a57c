//! A plugin author's property test, in a few lines, with the framework's public checker and
//! strategies.

use fg_core::{check_jacobians, strategies, CheckOptions, Key, NoiseModel, Values};
use plugin_compass::{Compass, CompassPose3};
use proptest::prelude::*;

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]
    #[test]
    fn compass_jacobian(x in strategies::pose3(), z in strategies::heading()) {
        // Near pitch ±90° the heading is ill-defined and its derivative grows as 1/cos(pitch),
        // beyond what central differences resolve: keep |pitch| < 75° (cos² > 0.067), as the
        // model's own sample does.
        let m = x.rot.matrix();
        prop_assume!(m[(0, 0)].powi(2) + m[(1, 0)].powi(2) > 0.067);
        let key = Key::pose(0, 0);
        let f = CompassPose3::new([key], Compass { heading: z }, NoiseModel::isotropic(1, 0.05).unwrap());
        let mut v = Values::new();
        v.set(key, x);
        let rep = check_jacobians(&f, &v, &CheckOptions::default()).unwrap();
        // A residual at the ±π wrap is discontinuous: skip those rare inputs.
        let mut r = [0.0];
        fg_core::Factor::evaluate(&f, &v, &mut r, None).unwrap();
        prop_assume!(r[0].abs() < 3.1);
        prop_assert!(rep.passed(), "{rep}");
    }
}
