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

/// The object `$own` with the group operations of `$a`, `$b` and the tangent `$d` added,
/// group elements encoded by `$enc`: `compose`, `inverse`, `between`, `retract`, `local`,
/// `log`, `exp` (of `$d`).
macro_rules! with_group_ops {
    ($t:ty, $a:ident, $b:ident, $d:ident, $enc:ident, $own:tt) => {
        merged(
            json!($own),
            json!({
                "compose": $enc(&$a.compose(&$b)), "inverse": $enc(&$a.inverse()),
                "between": $enc(&$a.between(&$b)), "retract": $enc(&$a.retract(&$d)),
                "local": $a.local(&$b).as_slice(), "log": $a.log().as_slice(),
                "exp": $enc(&<$t>::exp(&$d)),
            }),
        )
    };
}

/// `a` with the entries of `b` added (both objects).
fn merged(mut a: Value, b: Value) -> Value {
    if let (Value::Object(a), Value::Object(b)) = (&mut a, b) {
        a.extend(b);
    }
    a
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
        "pose2": with_group_ops!(Pose2, a, b, d2, p2, {
            "a": p2(&a), "b": p2(&b), "delta": d2.as_slice(), "point": pt2.as_slice(),
            "transform_from": a.transform_from(&pt2).as_slice(),
            "transform_to": a.transform_to(&pt2).as_slice(),
        }),
        "rot3": with_group_ops!(Rot3, ra, rb, w, m3, {
            "a_rpy": [0.1, -0.4, 2.0], "b_rpy": [-1.2, 0.3, -0.5], "delta": w.as_slice(),
            "point": pt3.as_slice(),
            "a": m3(&ra), "b": m3(&rb), "quaternion": ra.wxyz(),
            "rotate": ra.rotate(&pt3).as_slice(), "unrotate": ra.unrotate(&pt3).as_slice(),
        }),
        "pose3": with_group_ops!(Pose3, ta, tb, d6, p3, {
            "a_t": [1.0, 2.0, -3.0], "b_t": [-0.5, 0.25, 4.0], "delta": d6.as_slice(),
            "point": pt3.as_slice(),
            "transform_from": ta.transform_from(&pt3).as_slice(),
            "transform_to": ta.transform_to(&pt3).as_slice(),
        }),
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
