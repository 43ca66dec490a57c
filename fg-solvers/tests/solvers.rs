//! Gauss-Newton and Levenberg-Marquardt: exactness on linear problems, agreement with each
//! other and with GTSAM's reference figures, marginals against the dense inverse, and the
//! failures (under-constrained systems, non-finite residuals) naming what is wrong.

use std::path::Path;

use crate::common::{dense_system, linear_problem, pose_between, pose_prior};
use fg_core::{random, FactorGraph, Key, NoiseModel, Point2, Pose2, Values};
use fg_factors::io::{read_pose_graph, ReadOptions};
use fg_factors::prior::PriorPoint2;
use fg_solvers::{build_solver, Marginals, SolveError, Termination};
use nalgebra::DMatrix;
use rand::rngs::StdRng;
use rand::SeedableRng;

/// The error `solver` (default settings) stops with on `g` from `v`.
fn solve_error(solver: &str, g: &FactorGraph, v: &mut Values) -> SolveError {
    build_solver(solver, &serde_json::json!({}))
        .unwrap()
        .optimize(g, v)
        .unwrap_err()
}

/// Asserts that the error `solver` stops with on `g` from `v` says every one of `parts`.
fn assert_error_says(solver: &str, g: &FactorGraph, v: &mut Values, parts: &[&str]) {
    let msg = solve_error(solver, g, v).to_string();
    assert!(parts.iter().all(|p| msg.contains(p)), "{msg}");
}

/// The message building `solver` with `settings` fails with.
fn settings_error(solver: &str, settings: &serde_json::Value) -> String {
    build_solver(solver, settings).err().unwrap().to_string()
}

fn fixture(name: &str) -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures")
        .join(name)
}

#[test]
fn gauss_newton_solves_a_linear_problem_in_one_step() {
    let (g, mut v) = linear_problem(40, 1);
    let keys: Vec<Key> = v.keys().collect();
    let (j, r) = dense_system(&g, &v, &keys);
    let h = j.transpose() * &j;
    let dx = -h.clone().cholesky().unwrap().solve(&(j.transpose() * &r));
    let mut expected = v.clone();
    let mut off = 0;
    for &k in &keys {
        expected
            .retract_key(k, &dx.as_slice()[off..off + 2])
            .unwrap();
        off += 2;
    }
    let mut gn = build_solver("gauss-newton", &serde_json::json!({})).unwrap();
    let rep = gn.optimize(&g, &mut v).unwrap();
    for &k in &keys {
        let (a, b): (&Point2, &Point2) = (v.get(k).unwrap(), expected.get(k).unwrap());
        assert!((a - b).norm() < 1e-10, "{k}: {a} vs {b}");
    }
    assert!(rep.final_cost <= rep.initial_cost);
    // The second linearisation finds nothing left to gain.
    assert!(rep.iterations <= 2, "{rep}");
}

#[test]
fn marginals_equal_the_dense_inverse() {
    // A nonlinear Pose2 graph at its optimum.
    let mut rng = StdRng::seed_from_u64(5);
    let mut g = FactorGraph::new();
    let mut v = Values::new();
    let k = |i: usize| Key::pose(1, i as u64);
    let mut truth = Pose2::identity();
    g.add(Box::new(pose_prior(
        k(0),
        truth,
        NoiseModel::diagonal(&[0.01, 0.01, 0.005]).unwrap(),
    )))
    .unwrap();
    v.set(k(0), truth);
    let mut poses = vec![truth];
    for i in 1..15 {
        let step = Pose2::new(
            1.0,
            0.2 * random::normal(&mut rng),
            0.3 * random::normal(&mut rng),
        );
        truth = truth.compose(&step);
        poses.push(truth);
        v.set(
            k(i),
            truth.retract(&nalgebra::Vector3::new(0.1, -0.1, 0.05)),
        );
        let info =
            DMatrix::from_row_slice(3, 3, &[100.0, 10.0, 0.0, 10.0, 80.0, 5.0, 0.0, 5.0, 400.0]);
        g.add(Box::new(pose_between(
            [k(i - 1), k(i)],
            step,
            NoiseModel::information(&info).unwrap(),
        )))
        .unwrap();
        if i >= 4 && i % 4 == 0 {
            let z = poses[i - 4].between(&poses[i]);
            g.add(Box::new(pose_between(
                [k(i - 4), k(i)],
                z,
                NoiseModel::diagonal(&[0.2, 0.2, 0.05]).unwrap(),
            )))
            .unwrap();
        }
    }
    build_solver(
        "levenberg-marquardt",
        &serde_json::json!({"relative_tolerance": 1e-12, "absolute_tolerance": 1e-14}),
    )
    .unwrap()
    .optimize(&g, &mut v)
    .unwrap();
    let keys: Vec<Key> = v.keys().collect();
    let (j, _) = dense_system(&g, &v, &keys);
    let cov = (j.transpose() * &j).try_inverse().unwrap();
    let mut m = Marginals::new(&g, &v).unwrap();
    for (i, &key) in keys.iter().enumerate() {
        let c = m.covariance(key).unwrap();
        let d = cov.view((3 * i, 3 * i), (3, 3));
        assert!((&c - d).norm() < 1e-9 * d.norm(), "{key}:\n{c}\nvs\n{d}");
    }
    let joint = m.joint_covariance(&[keys[3], keys[9]]).unwrap();
    let cross = cov.view((9, 27), (3, 3));
    assert!((joint.view((0, 3), (3, 3)) - cross).norm() < 1e-9 * cov.view((9, 9), (3, 3)).norm());
}

#[test]
fn lm_and_gn_agree_and_reuse_the_symbolic_factorisation() {
    let pg = read_pose_graph(&fixture("w100.graph"), &ReadOptions::default()).unwrap();
    let mut g = pg.graph;
    g.add(Box::new(pose_prior(
        Key::plain(0).unwrap(),
        Pose2::identity(),
        NoiseModel::diagonal(&[1e-3, 1e-3, 1e-4]).unwrap(),
    )))
    .unwrap();
    let strict = serde_json::json!({"relative_tolerance": 1e-12, "absolute_tolerance": 1e-12});
    let (mut a, mut b) = (pg.values.clone(), pg.values.clone());
    let mut lm = build_solver("levenberg-marquardt", &strict).unwrap();
    let ra = lm.optimize(&g, &mut a).unwrap();
    let rb = build_solver("gauss-newton", &strict)
        .unwrap()
        .optimize(&g, &mut b)
        .unwrap();
    assert!(
        (ra.final_cost - rb.final_cost).abs() < 1e-9 * ra.final_cost,
        "{} vs {}",
        ra.final_cost,
        rb.final_cost
    );
    for k in a.keys() {
        let (x, y): (&Pose2, &Pose2) = (a.get(k).unwrap(), b.get(k).unwrap());
        assert!(x.local(y).norm() < 1e-6, "{k}");
    }
    // GTSAM 4.3's LM on this file (with the same prior): 38.54 → 0.5689 in 3 iterations.
    let mut c = pg.values.clone();
    let rc = lm.optimize(&g, &mut c).unwrap();
    assert!(
        (rc.initial_cost - 38.54457).abs() < 1e-4,
        "{}",
        rc.initial_cost
    );
    assert!((rc.final_cost - 0.5689).abs() < 1e-4, "{}", rc.final_cost);
    assert!(
        rc.symbolic_reused,
        "the second run on the same pattern reuses the symbolic analysis"
    );
    assert!(!ra.symbolic_reused);
    assert_eq!(pg.summary.edge2_toro_layout, 300);
    assert_eq!(pg.summary.ignored.get("EQUIV"), Some(&40));
}

#[test]
fn pose3example_matches_gtsam() {
    let pg = read_pose_graph(&fixture("pose3example_prior.g2o"), &ReadOptions::default()).unwrap();
    let mut v = pg.values;
    let rep = build_solver("levenberg-marquardt", &serde_json::json!({}))
        .unwrap()
        .optimize(&pg.graph, &mut v)
        .unwrap();
    // GTSAM 4.3 LM (ANCHORS.md): 64941.32 → 18853.07, 7 iterations.
    assert!((rep.initial_cost - 64941.322888).abs() < 1e-5);
    assert!((rep.final_cost - 18853.067380).abs() < 1e-5, "{rep}");
    assert_eq!(rep.iterations, 7);
    assert!(matches!(
        rep.termination,
        Termination::RelativeDecrease | Termination::AbsoluteDecrease
    ));
    let j = serde_json::to_value(&rep).unwrap();
    for field in [
        "initial_cost",
        "final_cost",
        "iterations",
        "solve_seconds",
        "termination",
    ] {
        assert!(!j[field].is_null(), "{field}");
    }
}

#[test]
fn gauge_freedom_is_reported_with_the_variables() {
    let pg = read_pose_graph(&fixture("w100.graph"), &ReadOptions::default()).unwrap();
    for name in ["gauss-newton", "levenberg-marquardt"] {
        let mut v = pg.values.clone();
        let e = solve_error(name, &pg.graph, &mut v);
        match &e {
            SolveError::Unconstrained { variables } => assert!(!variables.is_empty()),
            other => panic!("{name}: expected Unconstrained, got {other}"),
        }
        let msg = e.to_string();
        assert!(
            msg.contains("under-constrained") && msg.contains("add a prior"),
            "{msg}"
        );
        assert!(
            msg.contains("between_pose2"),
            "names the factors around: {msg}"
        );
    }
}

#[test]
fn a_variable_no_factor_touches_is_named() {
    let (g, mut v) = linear_problem(5, 2);
    v.set(Key::landmark(9), Point2::new(1.0, 2.0));
    assert_error_says("gauss-newton", &g, &mut v, &["l9", "no factor touches it"]);
}

#[test]
fn an_unobservable_direction_is_named() {
    // A landmark seen only through one difference along x and a prior on x: its y is free.
    let (mut g, mut v) = linear_problem(4, 3);
    let l = Key::landmark(2);
    v.set(l, Point2::new(0.0, 0.0));
    g.add(Box::new(PriorPoint2 {
        keys: [l],
        model: fg_factors::prior::PointPrior {
            z: Point2::new(1.0, 1.0),
        },
        noise: NoiseModel::diagonal(&[0.1, 1e300]).unwrap(),
        robust: None,
        weight: 1.0,
    }))
    .unwrap();
    assert_error_says("gauss-newton", &g, &mut v, &["l2 (tangent directions [1]"]);
}

#[test]
fn non_finite_values_name_the_factor() {
    let (g, mut v) = linear_problem(5, 4);
    v.set(Key::pose(0, 3), Point2::new(f64::NAN, 0.0));
    let parts = ["test_point_difference on [x0:2, x0:3]", "non-finite"];
    assert_error_says("levenberg-marquardt", &g, &mut v, &parts);
}

#[test]
fn solver_registry_and_settings_errors() {
    fg_solvers::link();
    let e = settings_error("newton", &serde_json::json!({}));
    assert!(
        e.contains("unknown solver `newton`")
            && e.contains("levenberg-marquardt")
            && e.contains("gauss-newton"),
        "{e}"
    );
    let e = settings_error(
        "levenberg-marquardt",
        &serde_json::json!({"lambda_factor": 0.5}),
    );
    assert!(
        e.contains("lambda_factor") && e.contains("greater than 1"),
        "{e}"
    );
    let e = settings_error("gauss-newton", &serde_json::json!({"max_iter": 3}));
    assert!(e.contains("unknown field `max_iter`"), "{e}");
    let e = settings_error(
        "gauss-newton",
        &serde_json::json!({"relative_tolerance": -1.0}),
    );
    assert!(e.contains("relative_tolerance"), "{e}");
}

#[test]
fn dense_and_sparse_paths_agree_and_both_detect_rank_deficiency() {
    let (g, v0) = linear_problem(12, 8);
    let mut results = Vec::new();
    for kind in ["dense", "simplicial", "supernodal", "auto"] {
        let mut v = v0.clone();
        let rep = build_solver("gauss-newton", &serde_json::json!({"factorization": kind}))
            .unwrap()
            .optimize(&g, &mut v)
            .unwrap();
        results.push((kind, v, rep.final_cost));
    }
    for (kind, v, c) in &results[1..] {
        assert!((c - results[0].2).abs() < 1e-12 * c.max(1.0), "{kind}");
        for k in v.keys() {
            let (a, b): (&Point2, &Point2) = (v.get(k).unwrap(), results[0].1.get(k).unwrap());
            assert!((a - b).norm() < 1e-10, "{kind} {k}");
        }
    }
    // A Pose2 chain without a prior: a gauge freedom, found by every path.
    let mut g = FactorGraph::new();
    let mut v = Values::new();
    for i in 0..5u64 {
        v.set(Key::pose(0, i), Pose2::new(i as f64, 0.1, 0.0));
        if i > 0 {
            g.add(Box::new(pose_between(
                [Key::pose(0, i - 1), Key::pose(0, i)],
                Pose2::new(1.0, 0.0, 0.0),
                NoiseModel::diagonal(&[0.1, 0.1, 0.05]).unwrap(),
            )))
            .unwrap();
        }
    }
    for kind in ["dense", "simplicial", "supernodal"] {
        let e = build_solver("gauss-newton", &serde_json::json!({"factorization": kind}))
            .unwrap()
            .optimize(&g, &mut v.clone())
            .unwrap_err();
        assert!(matches!(e, SolveError::Unconstrained { .. }), "{kind}: {e}");
    }
}

#[test]
fn an_anchored_but_ill_conditioned_system_is_solved_by_lm_with_a_warning() {
    // b and c are tied a billion times tighter than b is to the anchored a: c's pivot,
    // relative to its diagonal, falls below the rank tolerance although every direction is
    // determined (as at the far end of a 10^6-pose chain).
    let k = |i| Key::pose(0, i);
    let between = |a, b, z: Pose2, sigma: f64| {
        Box::new(pose_between(
            [k(a), k(b)],
            z,
            NoiseModel::diagonal(&[sigma; 3]).unwrap(),
        ))
    };
    let mut g = FactorGraph::new();
    g.add(Box::new(pose_prior(
        k(0),
        Pose2::identity(),
        NoiseModel::diagonal(&[1e-3; 3]).unwrap(),
    )))
    .unwrap();
    g.add(between(0, 1, Pose2::new(1.0, 0.0, 0.1), 1e-3))
        .unwrap();
    g.add(between(1, 2, Pose2::new(1.0, 0.0, 0.0), 1e-10))
        .unwrap();
    let mut v = Values::new();
    for (i, p) in [
        (0, Pose2::new(0.1, 0.0, 0.0)),
        (1, Pose2::new(1.2, 0.1, 0.0)),
        (2, Pose2::new(2.0, 0.3, 0.2)),
    ] {
        v.set(k(i), p);
    }
    let gn = build_solver("gauss-newton", &serde_json::json!({}))
        .unwrap()
        .optimize(&g, &mut v.clone());
    assert!(
        matches!(gn, Err(SolveError::Unconstrained { .. })),
        "{gn:?}"
    );
    let rep = build_solver("levenberg-marquardt", &serde_json::json!({}))
        .unwrap()
        .optimize(&g, &mut v)
        .unwrap();
    assert!(
        rep.warnings
            .iter()
            .any(|w| w.contains("singular to working precision")),
        "{:?}",
        rep.warnings
    );
    assert!(rep.final_cost < 1e-6 * rep.initial_cost, "{rep}");
}
