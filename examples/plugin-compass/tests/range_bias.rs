//! A variable type from a plugin: its Jacobians checked like any factor's, the bias recovered
//! by a solver, values saved and loaded by the registry, and bad saved values named.

use fg_core::registry::build_factor;
use fg_core::{check_jacobians, CheckOptions, FactorGraph, Key, Pose3, Rot3, Values};
use fg_factors::prior::{Prior, PriorPose3};
use nalgebra::Vector3;
use plugin_compass::RangeBias;
use serde_json::json;

fn bias_key() -> Key {
    Key::symbol('b', 0).unwrap()
}

/// Four robots held by tight priors, every pair ranged by radios with one bias of 0.3 m.
fn ranged_team() -> (FactorGraph, Values) {
    let at = [
        [0.0, 0.0, 0.0],
        [4.0, 0.0, 0.5],
        [1.0, 3.0, 0.0],
        [5.0, 4.0, 1.0],
    ];
    let (mut g, mut v) = (FactorGraph::new(), Values::new());
    for (i, t) in at.iter().enumerate() {
        let x = Pose3::new(Rot3::from_rpy(0.1, -0.2, i as f64), Vector3::from(*t));
        let k = Key::pose(i as u16, 0);
        let prior = Prior {
            z: x,
            chart: Default::default(),
        };
        let noise = fg_core::NoiseModel::isotropic(6, 1e-3).unwrap();
        g.add(Box::new(PriorPose3::new([k], prior, noise))).unwrap();
        v.set(k, x);
    }
    for i in 0..at.len() {
        for j in i + 1..at.len() {
            let range = (Vector3::from(at[j]) - Vector3::from(at[i])).norm() + 0.3;
            let keys = [Key::pose(i as u16, 0), Key::pose(j as u16, 0), bias_key()];
            let m = json!({ "keys": keys, "range": range });
            g.add(build_factor("range_biased_pose3", &json!({}), &m).unwrap())
                .unwrap();
        }
    }
    v.set(bias_key(), RangeBias { b: 0.0 });
    (g, v)
}

#[test]
fn biased_range_jacobians_pass_the_checker() {
    let (g, mut v) = ranged_team();
    v.set(bias_key(), RangeBias { b: -0.2 });
    for (_, f) in g.iter() {
        let rep = check_jacobians(f, &v, &CheckOptions::default()).unwrap();
        assert!(rep.passed(), "{rep}");
    }
}

#[test]
fn gauss_newton_recovers_the_range_bias() {
    let (g, mut v) = ranged_team();
    let mut gn = fg_solvers::build_solver("gauss-newton", &json!({})).unwrap();
    let rep = gn.optimize(&g, &mut v).unwrap();
    let b = v.get::<RangeBias>(bias_key()).unwrap().b;
    assert!((b - 0.3).abs() < 1e-6, "bias {b} after {rep}");
}

#[test]
fn values_with_a_plugin_variable_are_saved_and_loaded() {
    let (g, v) = ranged_team();
    let text = g.to_json(&v).unwrap();
    assert!(text.contains("\"range_bias\""), "{text}");
    let (g2, v2) = FactorGraph::from_json(&text).unwrap();
    assert_eq!(v2, v);
    assert_eq!(g2.len(), g.len());
    assert_eq!(g2.error(&v2).unwrap(), g.error(&v).unwrap());
}

#[test]
fn bad_saved_plugin_values_are_named() {
    let load = |entry: serde_json::Value| {
        serde_json::from_value::<Values>(json!([entry]))
            .unwrap_err()
            .to_string()
    };
    let e = load(json!({ "key": "b0", "type": "range_bias", "b": "high" }));
    assert!(e.contains("range_bias") && e.contains("b"), "{e}");
    let e = load(json!({ "key": "b0", "type": "range_bias", "b": 0.1, "c": 1 }));
    assert!(e.contains("unknown field `c`"), "{e}");
    let e = load(json!({ "key": "b0", "type": "clock_offset", "b": 0.1 }));
    assert!(
        e.contains("unknown variable type `clock_offset`")
            && e.contains("range_bias")
            && e.contains("pose3"),
        "{e}"
    );
    let e = load(json!({ "key": "b0", "b": 0.1 }));
    assert!(e.contains("type"), "{e}");
}

#[test]
fn a_plugin_variable_in_a_pose_slot_is_a_typed_error() {
    let (g, mut v) = ranged_team();
    v.set(Key::pose(0, 0), RangeBias { b: 1.0 });
    let e = g.error(&v).unwrap_err().to_string();
    assert!(e.contains("range_bias") && e.contains("pose3"), "{e}");
}
