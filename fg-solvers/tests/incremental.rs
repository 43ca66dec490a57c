//! The incremental fixed-lag smoother: exact on a linear-Gaussian problem, one Gauss-Newton
//! iteration of the batch window when it relinearises everything, incremental otherwise, and
//! clear errors.

use std::path::Path;

use crate::common::{difference, WindowProblem};
use fg_core::{Key, NoiseModel, Point2, Pose3, Value};
use fg_factors::io::{read_pose_graph, ReadOptions};
use fg_solvers::window::split_by_step;
use fg_solvers::{
    build_solver, FixedLagSmoother, IncrementalSettings, IncrementalSmoother, Smoother, SolveError,
};

/// Relinearisation checked at every update.
fn settings(threshold: f64) -> IncrementalSettings {
    IncrementalSettings {
        relinearize_threshold: threshold,
        relinearize_skip: 1,
        ..Default::default()
    }
}

#[test]
fn window_equals_batch_on_a_linear_gaussian_problem() {
    let p = WindowProblem::new();
    let (n, window) = (p.n, p.window);
    let k = |i: usize| Key::pose(0, i as u64);
    for threshold in [1e9, 0.0, 0.05] {
        let mut sm = IncrementalSmoother::new(settings(threshold), window).unwrap();
        let mut marginalized = 0;
        for i in 0..n {
            let value = p.initial.value(k(i)).unwrap().clone();
            let r = sm.update(vec![(k(i), value)], p.arriving(i)).unwrap();
            marginalized += r.marginalized;
            // Without relinearisation only the columns from the oldest step a new factor
            // touches are redone (the loop factors reach back 5 steps).
            if threshold == 1e9 && i >= window {
                let oldest = if i % 3 == 0 { i - 5 } else { i - 1 };
                assert_eq!(r.refactored, i - oldest + 1, "step {i}");
            }
        }
        assert_eq!(marginalized, n - window);
        assert_eq!(sm.values().len(), window);
        for i in n - window..n {
            let (a, b) = (
                sm.values().get::<Point2>(k(i)).unwrap(),
                p.batch.get::<Point2>(k(i)).unwrap(),
            );
            assert!(
                (a - b).norm() < 1e-9,
                "threshold {threshold}, {}: incremental {a} vs batch {b}",
                k(i)
            );
        }
    }
}

fn team_fixture_steps(steps: usize) -> (Vec<fg_solvers::window::RecordedStep>, usize) {
    let p = Path::new(env!("CARGO_MANIFEST_DIR")).join(format!(
        "tests/fixtures/multirobot_N3_K200_first{steps}.g2o"
    ));
    let pg = read_pose_graph(&p, &ReadOptions::default()).unwrap();
    let all = split_by_step(&pg.graph, &pg.values, 200);
    (all.into_iter().take(steps).collect(), 10)
}

fn team_fixture() -> (Vec<fg_solvers::window::RecordedStep>, usize) {
    team_fixture_steps(30)
}

/// With the batch Gauss-Newton's rule (a solve that raises the cost is undone) the equality
/// holds through the steps where Gauss-Newton rejects its step (the N3 problem has some
/// between steps 60 and 80).
#[test]
fn with_cost_checks_it_follows_the_batch_window_through_rejected_steps() {
    let (steps, window) = team_fixture_steps(80);
    let gn = build_solver("gauss-newton", &serde_json::json!({"max_iterations": 1})).unwrap();
    let mut batch = FixedLagSmoother::new(gn, window, true);
    let mut st = settings(0.0);
    st.reject_cost_increase = true;
    let mut inc = IncrementalSmoother::new(st, window).unwrap();
    let (mut rejected_batch, mut rejected_inc) = (0, 0);
    for (i, step) in steps.iter().enumerate() {
        let rb = batch
            .update(step.predicted_values(&batch.values), step.factors())
            .unwrap();
        let ri = inc
            .update(step.predicted_values(inc.values()), step.factors())
            .unwrap();
        rejected_batch += rb.rejected as usize;
        rejected_inc += ri.rejected as usize;
        for (k, _) in batch.values.iter() {
            let d = inc
                .values()
                .get::<Pose3>(k)
                .unwrap()
                .local(batch.values.get::<Pose3>(k).unwrap());
            assert!(
                d.iter().all(|x| x.abs() < 1e-7),
                "step {i}, {k}: incremental and batch differ by {d:?}"
            );
        }
    }
    assert!(
        rejected_batch > 0,
        "the fixture should exercise a rejected step"
    );
    assert_eq!(rejected_inc, rejected_batch);
}

/// Relinearising every variable that moved makes each update one Gauss-Newton iteration of the
/// batch window (same marginalisation, same linearisation points).
#[test]
fn threshold_zero_is_one_gauss_newton_iteration_of_the_batch_window() {
    let (steps, window) = team_fixture();
    let gn = build_solver("gauss-newton", &serde_json::json!({"max_iterations": 1})).unwrap();
    let mut batch = FixedLagSmoother::new(gn, window, true);
    let mut inc = IncrementalSmoother::new(settings(0.0), window).unwrap();
    for (i, st) in steps.iter().enumerate() {
        batch
            .update(st.predicted_values(&batch.values), st.factors())
            .unwrap();
        inc.update(st.predicted_values(inc.values()), st.factors())
            .unwrap();
        assert_eq!(inc.values().len(), batch.values.len(), "step {i}");
        for (k, _) in batch.values.iter() {
            let (a, b) = (
                inc.values().get::<Pose3>(k).unwrap(),
                batch.values.get::<Pose3>(k).unwrap(),
            );
            let d = a.local(b);
            assert!(
                d.iter().all(|x| x.abs() < 1e-8),
                "step {i}, {k}: incremental and batch differ by {d:?}"
            );
        }
    }
}

/// With a threshold the update keeps most of the factorisation and stays within a few
/// millimetres of the converged batch window.
#[test]
fn relinearising_what_moved_refactorises_only_the_newest_steps() {
    let (steps, window) = team_fixture();
    for st in [settings(0.1), IncrementalSettings::default()] {
        let lm = build_solver("levenberg-marquardt", &serde_json::json!({})).unwrap();
        let mut batch = FixedLagSmoother::new(lm, window, true);
        let mut inc = IncrementalSmoother::new(st.clone(), window).unwrap();
        let (mut refactored, mut blocks, mut worst) = (0, 0, 0.0f64);
        for (i, step) in steps.iter().enumerate() {
            batch
                .update(step.predicted_values(&batch.values), step.factors())
                .unwrap();
            let r = inc
                .update(step.predicted_values(inc.values()), step.factors())
                .unwrap();
            if i >= window {
                refactored += r.refactored;
                blocks += inc.window().count();
            }
            for (k, _) in batch.values.iter() {
                let (a, b) = (
                    inc.values().get::<Pose3>(k).unwrap(),
                    batch.values.get::<Pose3>(k).unwrap(),
                );
                worst = worst.max((a.t - b.t).norm());
            }
        }
        assert!(
            refactored * 2 < blocks,
            "{st:?}: refactorised {refactored} of {blocks} block columns"
        );
        assert!(
            worst < 0.01,
            "{st:?}: {worst} m from the converged batch window"
        );
    }
}

#[test]
fn a_gauge_freedom_names_the_variable() {
    let mut sm = IncrementalSmoother::new(settings(0.01), 5).unwrap();
    let (a, b) = (Key::pose(0, 0), Key::pose(0, 1));
    let f = difference(
        [a, b],
        Point2::new(1.0, 0.0),
        NoiseModel::isotropic(2, 0.1).unwrap(),
    );
    let e = sm
        .update(
            vec![
                (a, Value::Point2(Point2::zeros())),
                (b, Value::Point2(Point2::zeros())),
            ],
            vec![Box::new(f)],
        )
        .unwrap_err();
    let SolveError::Unconstrained { variables } = &e else {
        panic!("{e}")
    };
    assert!(!variables.is_empty(), "{e}");
    assert!(e.to_string().contains("test_point_difference"), "{e}");
}

#[test]
fn a_factor_on_an_unknown_key_is_an_error_naming_it() {
    let mut sm = IncrementalSmoother::new(settings(0.01), 5).unwrap();
    let f = difference(
        [Key::pose(0, 0), Key::landmark(7)],
        Point2::new(1.0, 0.0),
        NoiseModel::isotropic(2, 0.1).unwrap(),
    );
    let e = sm
        .update(
            vec![(Key::pose(0, 0), Value::Point2(Point2::zeros()))],
            vec![Box::new(f)],
        )
        .unwrap_err();
    assert!(e.to_string().contains("l7"), "{e}");
    let bad = IncrementalSmoother::new(settings(f64::NAN), 5)
        .err()
        .unwrap();
    assert!(bad.to_string().contains("relinearize_threshold"), "{bad}");
    let empty = Value::Vector(nalgebra::DVector::zeros(0));
    let e = sm
        .insert(3, vec![(Key::pose(1, 3), empty)], vec![])
        .unwrap_err();
    assert!(e.to_string().contains("x1:3"), "{e}");
}

#[test]
fn a_non_finite_residual_names_the_factor_and_the_smoother_recovers() {
    let mut sm = IncrementalSmoother::new(settings(0.1), 5).unwrap();
    let a = Key::pose(0, 0);
    let prior = fg_factors::prior::PriorPoint2 {
        keys: [a],
        model: fg_factors::prior::PointPrior {
            z: Point2::new(1.0, 2.0),
        },
        noise: NoiseModel::isotropic(2, 0.1).unwrap(),
        robust: None,
        weight: 1.0,
    };
    let e = sm
        .update(
            vec![(a, Value::Point2(Point2::new(f64::NAN, 0.0)))],
            vec![Box::new(prior)],
        )
        .unwrap_err();
    assert!(e.to_string().contains("prior_point2"), "{e}");
    // Re-initialised, the same factor is linearised again and solved.
    sm.insert(0, vec![(a, Value::Point2(Point2::zeros()))], vec![])
        .unwrap();
    sm.advance(0).unwrap();
    let x = sm.values().get::<Point2>(a).unwrap();
    assert!((x - Point2::new(1.0, 2.0)).norm() < 1e-12, "{x}");
}

/// Covariances from the incremental factor equal `Marginals` at the linearisation points.
#[test]
fn covariances_from_the_factor_match_marginals() {
    let (steps, window) = team_fixture();
    let mut inc = IncrementalSmoother::new(IncrementalSettings::default(), window).unwrap();
    assert!(inc.joint_covariance(&[]).is_err(), "no factorisation yet");
    for st in &steps[..25] {
        inc.update(st.predicted_values(inc.values()), st.factors())
            .unwrap();
    }
    let keys: Vec<Key> = inc.window().flatten().copied().step_by(7).collect();
    assert!(keys.len() >= 4);
    let got = inc.joint_covariance(&keys).unwrap();
    let mut m = fg_solvers::Marginals::new(inc.graph(), inc.linearization()).unwrap();
    let want = m.joint_covariance(&keys).unwrap();
    let scale = want.abs().max();
    assert!(
        (&got - &want).abs().max() < 1e-8 * scale,
        "{}",
        (&got - &want).abs().max()
    );
    // A variable of a new step is not in the factor; the others still are.
    let late = Key::pose(7, 0);
    inc.insert(25, vec![(late, Value::Pose3(Pose3::default()))], vec![])
        .unwrap();
    let e = inc.joint_covariance(&[late]).unwrap_err();
    assert!(e.to_string().contains("x7:0"), "{e}");
    assert!(inc.joint_covariance(&keys[..2]).is_ok());
    // A solved step that gains a variable invalidates the factor until the next solve.
    inc.insert(
        24,
        vec![(Key::pose(8, 0), Value::Pose3(Pose3::default()))],
        vec![],
    )
    .unwrap();
    assert!(inc.joint_covariance(&keys[..2]).is_err());
}

#[test]
fn both_smoothers_through_one_interface() {
    use fg_solvers::Smoother;
    let (steps, window) = team_fixture();
    let gn = build_solver("gauss-newton", &serde_json::json!({"max_iterations": 1})).unwrap();
    let mut smoothers: Vec<Box<dyn Smoother>> = vec![
        Box::new(FixedLagSmoother::new(gn, window, true)),
        Box::new(IncrementalSmoother::new(settings(0.0), window).unwrap()),
    ];
    for st in &steps[..30] {
        for s in smoothers.iter_mut() {
            let r = s
                .update(st.predicted_values(s.values()), st.factors())
                .unwrap();
            assert!(r.iterations >= 1 && r.seconds > 0.0);
        }
    }
    // Nothing new: the incremental smoother's solve changes nothing.
    let before = smoothers[1].values().clone();
    smoothers[1].solve().unwrap();
    assert_eq!(smoothers[1].values(), &before);
    let newest = smoothers[0].newest().unwrap();
    assert_eq!(smoothers[1].newest(), Some(newest));
    assert_eq!(smoothers[0].first_kept(newest), newest + 1 - window);
    let keys: Vec<Key> = smoothers[0].values().keys().step_by(11).collect();
    let joint: Vec<_> = smoothers
        .iter()
        .map(|s| {
            let mut c = s.covariances().unwrap();
            s.joint_covariance(&mut c, &keys).unwrap()
        })
        .collect();
    // The batch marginals are taken at the estimate, the incremental factor at its
    // linearisation point one Gauss-Newton step before: close, not equal.
    let scale = joint[0].abs().max();
    assert_eq!(joint[0].shape(), (6 * keys.len(), 6 * keys.len()));
    let diff = (&joint[0] - &joint[1]).abs().max();
    assert!(diff < 1e-2 * scale, "{diff} of {scale}");
    // The incremental smoother relinearised at threshold 0: the same estimates as one
    // Gauss-Newton iteration of the batch window.
    for k in &keys {
        let a = smoothers[0].values().get::<Pose3>(*k).unwrap();
        let b = smoothers[1].values().get::<Pose3>(*k).unwrap();
        assert!(a.local(b).iter().all(|x| x.abs() < 1e-8), "{k}");
    }
}

/// Variables that never leave (step `usize::MAX`) are not the newest step of either smoother:
/// updates after them number their steps from 0 and marginalise as usual.
#[test]
fn steps_number_past_the_variables_that_never_leave() {
    let noise = || NoiseModel::isotropic(2, 0.1).unwrap();
    let gn = build_solver("gauss-newton", &serde_json::json!({})).unwrap();
    let smoothers: [Box<dyn Smoother>; 2] = [
        Box::new(FixedLagSmoother::new(gn, 2, true)),
        Box::new(IncrementalSmoother::new(settings(0.0), 2).unwrap()),
    ];
    let k = |i: u64| Key::pose(0, i);
    for mut sm in smoothers {
        let anchor = Key::landmark(0);
        let prior = fg_factors::prior::PriorPoint2 {
            keys: [anchor],
            model: fg_factors::prior::PointPrior { z: Point2::zeros() },
            noise: noise(),
            robust: None,
            weight: 1.0,
        };
        sm.insert(
            usize::MAX,
            vec![(anchor, Value::Point2(Point2::zeros()))],
            vec![Box::new(prior)],
        )
        .unwrap();
        assert_eq!(sm.newest(), None);
        let mut marginalized = 0;
        for i in 0..4u64 {
            let from = if i == 0 { anchor } else { k(i - 1) };
            let f = difference([from, k(i)], Point2::new(1.0, 0.0), noise());
            let r = sm
                .update(
                    vec![(k(i), Value::Point2(Point2::zeros()))],
                    vec![Box::new(f)],
                )
                .unwrap();
            assert_eq!(sm.newest(), Some(i as usize));
            marginalized += r.marginalized;
        }
        assert_eq!(marginalized, 2);
        let x3 = sm.values().get::<Point2>(k(3)).unwrap();
        assert!((x3 - Point2::new(4.0, 0.0)).norm() < 1e-9, "{x3}");
        assert!(sm.values().get::<Point2>(anchor).is_ok());
    }
}
