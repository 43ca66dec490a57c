//! Self-calibrating wheel odometry (`between_pose2_scaled`): with an absolute reference the
//! scale of a biased odometry is recovered, and the trajectory with it.

use crate::common::position_rmse;
use fg_core::registry::build_factor;
use fg_core::{FactorGraph, Key, Point2, Pose2, Values};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use serde_json::json;

/// A curved drive whose odometry reads `1/scale` of the motion, with a position fix every
/// tenth pose; solved from dead reckoning.
fn solve(scaled: bool) -> (Vec<Pose2>, Values, FactorGraph) {
    fg_factors::link();
    fg_solvers::link();
    let (sf, sy) = (1.1, 0.9);
    let mut rng = StdRng::seed_from_u64(7);
    let mut truth = vec![Pose2::new(0.0, 0.0, 0.0)];
    for k in 1..150 {
        let w = 0.3 * (k as f64 * 0.07).sin();
        let step = Pose2::new(0.2, 0.0, w);
        truth.push(truth[k - 1].compose(&step));
    }
    let c = Key::new('c', 0, 0).unwrap();
    let kind = if scaled {
        "between_pose2_scaled"
    } else {
        "between_pose2"
    };
    let odo_noise = json!({"noise": {"type": "diagonal", "sigmas": [0.002, 0.002, 0.002]}});
    let fix_noise = json!({"noise": {"type": "diagonal", "sigmas": [0.05, 0.05, 10.0]}});
    let mut g = FactorGraph::new();
    let mut v = Values::new();
    let mut x = truth[0];
    v.set(Key::pose(0, 0), x);
    let first = json!({"noise": {"type": "diagonal", "sigmas": [0.01, 0.01, 0.01]}});
    g.add(
        build_factor(
            "prior_pose2",
            &first,
            &json!({"key": Key::pose(0, 0), "z": x}),
        )
        .unwrap(),
    )
    .unwrap();
    for k in 1..truth.len() {
        let t = truth[k - 1].between(&truth[k]);
        let mut n = || 0.002 * (rng.random::<f64>() - 0.5) * 3.46;
        let z = Pose2::new(t.t.x / sf + n(), t.t.y / sf + n(), t.theta / sy + n());
        let (a, b) = (Key::pose(0, k as u64 - 1), Key::pose(0, k as u64));
        let keys = if scaled {
            json!([a, b, c])
        } else {
            json!([a, b])
        };
        g.add(build_factor(kind, &odo_noise, &json!({"keys": keys, "z": z})).unwrap())
            .unwrap();
        x = x.compose(&z);
        v.set(b, x);
        if k % 10 == 0 {
            let fix = json!({"key": b, "z": truth[k]});
            g.add(build_factor("prior_pose2", &fix_noise, &fix).unwrap())
                .unwrap();
        }
    }
    if scaled {
        let prior = json!({"noise": {"type": "diagonal", "sigmas": [0.3, 0.3]}});
        g.add(build_factor("prior_point2", &prior, &json!({"key": c, "z": [1.0, 1.0]})).unwrap())
            .unwrap();
        v.set(c, Point2::new(1.0, 1.0));
    }
    let mut lm = fg_solvers::build_solver("levenberg-marquardt", &json!({})).unwrap();
    lm.optimize(&g, &mut v).unwrap();
    (truth, v, g)
}

#[test]
fn a_biased_odometry_scale_is_recovered() {
    let (truth, v, _) = solve(true);
    let c: &Point2 = v.get(Key::new('c', 0, 0).unwrap()).unwrap();
    assert!((c.x - 1.1).abs() < 0.01, "forward scale {}", c.x);
    assert!((c.y - 0.9).abs() < 0.01, "yaw scale {}", c.y);
    let (truth_plain, plain, _) = solve(false);
    let (cal, unc) = (
        position_rmse(&v, &truth),
        position_rmse(&plain, &truth_plain),
    );
    assert!(
        cal < 0.05 && cal < 0.5 * unc,
        "calibrated {cal} m, plain {unc} m"
    );
}
