//! The autodiff between factor equals the hand-written `between_pose3` (residual and Jacobian,
//! to rounding) on 2000 random pose pairs.

use fg_core::factor::linearize;
use fg_core::registry::factor_plugin;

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
