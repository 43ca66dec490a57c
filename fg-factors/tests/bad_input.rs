//! Malformed configurations and measurements are errors naming the field, never panics.

use fg_core::registry::build_factor;
use serde_json::json;

fn err(kind: &str, config: serde_json::Value, m: serde_json::Value) -> String {
    fg_factors::link();
    build_factor(kind, &config, &m)
        .map(|_| ())
        .unwrap_err()
        .to_string()
}

const K: [&str; 2] = ["x0:0", "x0:1"];

#[test]
fn unknown_kind_lists_the_known_ones() {
    let e = err("compas", json!({}), json!({}));
    assert!(
        e.contains("unknown factor `compas`") && e.contains("range_pose3"),
        "{e}"
    );
}

#[test]
fn missing_and_unknown_fields() {
    let e = err("range_pose3", json!({}), json!({"keys": K}));
    assert!(
        e.contains("measurement") && e.contains("missing field `range`"),
        "{e}"
    );
    let e = err(
        "range_pose3",
        json!({"nosie": {}}),
        json!({"keys": K, "range": 1.0}),
    );
    assert!(
        e.starts_with("config") && e.contains("unknown field `nosie`"),
        "{e}"
    );
    let e = err(
        "between_pose3",
        json!({"chart": "euler"}),
        json!({"keys": K, "z": {"q": [1, 0, 0, 0], "t": [0, 0, 0]}}),
    );
    assert!(e.contains("config.chart") && e.contains("euler"), "{e}");
}

#[test]
fn wrong_dimensions() {
    let e = err(
        "direction_world",
        json!({}),
        json!({"keys": K, "z": [1.0, 0.0]}),
    );
    assert!(e.contains("measurement.z") && e.contains("length"), "{e}");
    let e = err(
        "range_pose3",
        json!({"noise": {"type": "diagonal", "sigmas": [0.1, 0.1]}}),
        json!({"keys": K, "range": 1.0}),
    );
    assert!(
        e.contains("config.noise") && e.contains("dimension 2") && e.contains("has 1"),
        "{e}"
    );
    // A measurement's override of the wrong dimension is the measurement's error.
    let e = err(
        "range_pose3",
        json!({}),
        json!({"keys": K, "range": 1.0, "noise": {"type": "diagonal", "sigmas": [0.1, 0.1]}}),
    );
    assert!(
        e.contains("measurement.noise") && e.contains("dimension 2"),
        "{e}"
    );
    // A kernel's bad parameter is the configuration's.
    let e = err(
        "range_pose3",
        json!({"robust": {"type": "huber", "k": -1.0}}),
        json!({"keys": K, "range": 1.0}),
    );
    assert!(e.starts_with("config.robust"), "{e}");
    let e = err(
        "between_pose3",
        json!({}),
        json!({"keys": ["x0:0"], "z": {"q": [1, 0, 0, 0], "t": [0, 0, 0]}}),
    );
    assert!(e.contains("measurement.keys"), "{e}");
}

#[test]
fn non_finite_and_out_of_range_values() {
    // A camera range is a distance (UWB ranges may be negative: noise on a short distance).
    let e = err(
        "range_bearing_pose2",
        json!({}),
        json!({"keys": K, "range": -1.0, "bearing": 0.0}),
    );
    assert!(
        e.contains("measurement.range") && e.contains("non-negative"),
        "{e}"
    );
    let e = err(
        "direction_body",
        json!({}),
        json!({"keys": K, "z": [0.5, 0.0, 0.0]}),
    );
    assert!(
        e.contains("measurement.z") && e.contains("unit vector"),
        "{e}"
    );
    let e = err(
        "direction_body",
        json!({}),
        json!({"keys": K, "z": [1.0, 0.0, 0.0], "weight": 2.0}),
    );
    assert!(e.contains("weight") && e.contains("[0, 1]"), "{e}");
    let e = err(
        "between_pose3",
        json!({}),
        json!({"keys": K, "z": {"q": [2, 0, 0, 0], "t": [0, 0, 0]}}),
    );
    assert!(e.contains("measurement.z") && e.contains("not unit"), "{e}");
    // A NaN built in code (or read from TOML) is refused when the factor enters a graph.
    let f = fg_factors::range::RangePose3 {
        keys: [fg_core::Key::pose(0, 0), fg_core::Key::pose(1, 0)],
        model: fg_factors::range::Range::new(f64::NAN),
        noise: fg_core::NoiseModel::isotropic(1, 0.1).unwrap(),
        robust: None,
        weight: 1.0,
    };
    let e = fg_core::FactorGraph::new()
        .add(Box::new(f))
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("range_pose3 on [x0:0, x1:0]")
            && e.contains("measurement.range")
            && e.contains("NaN"),
        "{e}"
    );
}

#[test]
fn non_positive_definite_covariance() {
    let cov = json!({"type": "covariance", "matrix": [[1.0, 2.0], [2.0, 1.0]]});
    let e = err(
        "range_bearing_pose2",
        json!({"noise": cov}),
        json!({"keys": K, "range": 1.0, "bearing": 0.1}),
    );
    assert!(
        e.contains("config.noise") && e.contains("not positive definite"),
        "{e}"
    );
    let cov = json!({"type": "covariance", "matrix": [[1.0, 0.0], [0.0, -1.0]]});
    let e = err(
        "range_bearing_pose2",
        json!({}),
        json!({"keys": K, "range": 1.0, "bearing": 0.1, "noise": cov}),
    );
    assert!(
        e.contains("measurement.noise") && e.contains("not positive definite"),
        "{e}"
    );
}

#[test]
fn a_setting_of_the_configuration_is_not_a_measurement_field() {
    let z = json!({"t": [1.0, 0.0], "theta": 0.0});
    let e = err(
        "between_pose2",
        json!({}),
        json!({"keys": K, "z": z, "chart": "product"}),
    );
    assert!(
        e.contains("measurement.chart") && e.contains("unknown field"),
        "{e}"
    );
    // A null noise override is no override.
    fg_factors::link();
    build_factor(
        "between_pose2",
        &json!({"noise": null}),
        &json!({"keys": K, "z": z, "noise": null}),
    )
    .unwrap();
    // One-variable kinds take `key`; a one-key `keys` list (older graph files) loads too.
    build_factor("prior_pose2", &json!({}), &json!({"key": "x0:0", "z": z})).unwrap();
    build_factor(
        "prior_pose2",
        &json!({}),
        &json!({"keys": ["x0:0"], "z": z}),
    )
    .unwrap();
    let e = err("prior_pose2", json!({}), json!({"keys": K, "z": z}));
    assert!(e.contains("2 keys") && e.contains("`key`"), "{e}");
}

#[test]
fn a_bad_value_inside_a_container_field_is_named_by_its_path() {
    let e = err(
        "range_pose2",
        json!({}),
        json!({"keys": K, "range": 1.0, "weight": "high"}),
    );
    assert!(e.starts_with("measurement.weight:"), "{e}");
    let e = err(
        "range_pose2",
        json!({}),
        json!({"keys": ["x0:0", 7.5], "range": 1.0}),
    );
    assert!(e.starts_with("measurement.keys[1]:"), "{e}");
    let e = err(
        "range_pose2",
        json!({"robust": {"type": "huber", "k": "wide"}}),
        json!({"keys": K, "range": 1.0}),
    );
    assert!(e.starts_with("config.robust"), "{e}");
}

#[test]
fn a_wrong_buffer_is_an_error_not_a_panic() {
    let f = fg_core::registry::build_factor(
        "range_pose2",
        &json!({}),
        &json!({"keys": K, "range": 1.0}),
    )
    .unwrap();
    let mut v = fg_core::Values::new();
    v.set("x0:0".parse().unwrap(), fg_core::Pose2::new(0.0, 0.0, 0.0));
    v.set("x0:1".parse().unwrap(), fg_core::Pose2::new(1.0, 0.5, 0.2));
    let (mut r, mut j) = (vec![0.0; 1], vec![0.0; 6]);
    f.evaluate(&v, &mut r, Some(&mut j)).unwrap();
    let e = f
        .evaluate(&v, &mut r, Some(&mut j[..5]))
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("jacobian") && e.contains("5 entries, expected 6"),
        "{e}"
    );
    let e = f.evaluate(&v, &mut [0.0; 2], None).unwrap_err().to_string();
    assert!(e.contains("residual") && e.contains("expected 1"), "{e}");
}
