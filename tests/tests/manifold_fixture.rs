//! The manifold operations on fixed inputs, as the Python package's tests expect them
//! (`python/tests/fixtures/manifold_ops.json`): this test fails when the Rust results and the
//! committed file differ, and rewrites the file with `FGRCL_WRITE_FIXTURES=1`.

use fg_core::{Pose2, Pose3, Rot3};
use nalgebra::{Vector2, Vector3, Vector6};
use serde_json::{json, Value};

fn p2(p: &Pose2) -> Value {
    json!([p.t.x, p.t.y, p.theta])
}

fn m3(r: &Rot3) -> Value {
    let m = r.matrix();
    json!((0..3)
        .map(|i| (0..3).map(|j| m[(i, j)]).collect::<Vec<_>>())
        .collect::<Vec<_>>())
}

fn p3(p: &Pose3) -> Value {
    json!({ "rotation": m3(&p.rot), "translation": [p.t.x, p.t.y, p.t.z] })
}

fn ops() -> Value {
    let (a, b) = (Pose2::new(1.0, -2.0, 0.7), Pose2::new(-0.3, 0.5, -2.9));
    let d2 = Vector3::new(0.1, -0.2, 0.3);
    let pt2 = Vector2::new(0.4, -1.5);
    let (ra, rb) = (
        Rot3::from_rpy(0.1, -0.4, 2.0),
        Rot3::from_rpy(-1.2, 0.3, -0.5),
    );
    let w = Vector3::new(0.2, -0.1, 0.4);
    let (ta, tb) = (
        Pose3::new(ra, Vector3::new(1.0, 2.0, -3.0)),
        Pose3::new(rb, Vector3::new(-0.5, 0.25, 4.0)),
    );
    let d6 = Vector6::new(0.05, -0.1, 0.2, 0.3, -0.4, 0.5);
    let pt3 = Vector3::new(0.3, -0.7, 1.1);
    json!({
        "pose2": {
            "a": p2(&a), "b": p2(&b), "delta": d2.as_slice(), "point": pt2.as_slice(),
            "compose": p2(&a.compose(&b)), "inverse": p2(&a.inverse()),
            "between": p2(&a.between(&b)), "retract": p2(&a.retract(&d2)),
            "local": a.local(&b).as_slice(), "log": a.log().as_slice(),
            "exp": p2(&Pose2::exp(&d2)),
            "transform_from": a.transform_from(&pt2).as_slice(),
            "transform_to": a.transform_to(&pt2).as_slice(),
        },
        "rot3": {
            "a_rpy": [0.1, -0.4, 2.0], "b_rpy": [-1.2, 0.3, -0.5], "delta": w.as_slice(),
            "point": pt3.as_slice(),
            "a": m3(&ra), "b": m3(&rb), "quaternion": ra.wxyz(),
            "compose": m3(&ra.compose(&rb)), "inverse": m3(&ra.inverse()),
            "between": m3(&ra.between(&rb)), "retract": m3(&ra.retract(&w)),
            "local": ra.local(&rb).as_slice(), "log": ra.log().as_slice(),
            "exp": m3(&Rot3::exp(&w)),
            "rotate": ra.rotate(&pt3).as_slice(), "unrotate": ra.unrotate(&pt3).as_slice(),
        },
        "pose3": {
            "a_t": [1.0, 2.0, -3.0], "b_t": [-0.5, 0.25, 4.0], "delta": d6.as_slice(),
            "point": pt3.as_slice(),
            "compose": p3(&ta.compose(&tb)), "inverse": p3(&ta.inverse()),
            "between": p3(&ta.between(&tb)), "retract": p3(&ta.retract(&d6)),
            "local": ta.local(&tb).as_slice(), "log": ta.log().as_slice(),
            "exp": p3(&Pose3::exp(&d6)),
            "transform_from": ta.transform_from(&pt3).as_slice(),
            "transform_to": ta.transform_to(&pt3).as_slice(),
        },
    })
}

#[test]
fn python_manifold_fixture_matches_the_rust_results() {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../python/tests/fixtures/manifold_ops.json"
    );
    let now = serde_json::to_string_pretty(&ops()).unwrap();
    if std::env::var_os("FGRCL_WRITE_FIXTURES").is_some() {
        std::fs::write(path, format!("{now}\n")).unwrap();
    }
    let committed: Value = serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap();
    assert_eq!(
        committed,
        ops(),
        "{path} is stale: FGRCL_WRITE_FIXTURES=1 rewrites it"
    );
}
