//! Graduated non-convexity: twelve wrong loop closures (against eight true ones) that pull
//! Levenberg-Marquardt metres away lose their weight, and the trajectory is recovered, with
//! either loss, the odometry given as known inliers.

use crate::common::{pose_between, pose_prior, position_rmse};
use fg_core::{FactorGraph, Key, NoiseModel, Pose2, Values};
use fg_factors::between::BetweenPose2;
use fg_solvers::{build_solver, Gnc, GncLoss, GncSettings, Optimizer};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};

fn between(a: u64, b: u64, z: Pose2, sigma: f64) -> Box<BetweenPose2> {
    Box::new(pose_between(
        [Key::pose(0, a), Key::pose(0, b)],
        z,
        NoiseModel::diagonal(&[sigma, sigma, 0.2 * sigma]).unwrap(),
    ))
}

/// A 60-pose loop with true closures every 6 poses, `outliers` wrong closures (the last
/// factors), and the initial values from the odometry.
fn problem(outliers: usize) -> (FactorGraph, Values, Vec<Pose2>, usize) {
    let mut rng = StdRng::seed_from_u64(3);
    let n = 60u64;
    let truth: Vec<Pose2> = (0..n)
        .map(|i| {
            let a = std::f64::consts::TAU * i as f64 / n as f64;
            Pose2::new(
                10.0 * a.cos(),
                10.0 * a.sin(),
                a + std::f64::consts::FRAC_PI_2,
            )
        })
        .collect();
    let mut g = FactorGraph::new();
    g.add(Box::new(pose_prior(
        Key::pose(0, 0),
        truth[0],
        NoiseModel::diagonal(&[1e-3; 3]).unwrap(),
    )))
    .unwrap();
    for i in 1..n {
        g.add(between(
            i - 1,
            i,
            truth[i as usize - 1].between(&truth[i as usize]),
            0.05,
        ))
        .unwrap();
        if i % 6 == 0 && i >= 12 {
            let j = i - 12;
            g.add(between(
                j,
                i,
                truth[j as usize].between(&truth[i as usize]),
                0.05,
            ))
            .unwrap();
        }
    }
    let mut added = 0;
    while added < outliers {
        let (a, b) = (rng.random_range(0..n), rng.random_range(0..n));
        if a.abs_diff(b) < 2 {
            continue;
        }
        added += 1;
        let z = Pose2::new(
            rng.random_range(-5.0..5.0),
            rng.random_range(-5.0..5.0),
            rng.random_range(-3.0..3.0),
        );
        g.add(between(a, b, z, 0.05)).unwrap();
    }
    let mut v = Values::new();
    for (i, t) in truth.iter().enumerate() {
        v.set(
            Key::pose(0, i as u64),
            t.compose(&Pose2::new(0.3, -0.2, 0.05)),
        );
    }
    (g, v, truth, added)
}

#[test]
fn gnc_rejects_wrong_loop_closures() {
    fg_solvers::link();
    let (g, v0, truth, outliers) = problem(12);
    let mut lm = v0.clone();
    build_solver("levenberg-marquardt", &serde_json::json!({}))
        .unwrap()
        .optimize(&g, &mut lm)
        .unwrap();
    let lm_err = position_rmse(&lm, &truth);
    assert!(lm_err > 0.5, "the outliers pull plain LM away: {lm_err}");
    let n = g.len();
    for loss in [GncLoss::GemanMcclure, GncLoss::TruncatedLeastSquares] {
        // The odometry is known to hold (GTSAM's setKnownInliers).
        let known: Vec<usize> = g
            .iter()
            .enumerate()
            .filter(|(_, (_, f))| {
                f.keys().len() == 2 && f.keys()[0].index() + 1 == f.keys()[1].index()
            })
            .map(|(i, _)| i)
            .collect();
        let mut gnc = Gnc::new(GncSettings {
            loss,
            known_inliers: known,
            ..GncSettings::default()
        });
        let mut v = v0.clone();
        gnc.optimize(&g, &mut v).unwrap();
        let err = position_rmse(&v, &truth);
        assert!(err < 1e-3, "{loss:?}: {err} (LM {lm_err})");
        // The wrong closures (the last factors) end with small weights, the rest near 1.
        let w = &gnc.weights;
        assert!(
            w[n - outliers..].iter().all(|x| *x < 0.1),
            "{loss:?}: {:?}",
            &w[n - outliers..]
        );
        assert!(w[1..n - outliers].iter().all(|x| *x > 0.9), "{loss:?}");
    }
    // Without outliers GNC is Levenberg-Marquardt.
    let (g, v0, _, _) = problem(0);
    let (mut a, mut b) = (v0.clone(), v0);
    build_solver("gnc", &serde_json::json!({}))
        .unwrap()
        .optimize(&g, &mut a)
        .unwrap();
    build_solver("levenberg-marquardt", &serde_json::json!({}))
        .unwrap()
        .optimize(&g, &mut b)
        .unwrap();
    let (_, _, truth0, _) = problem(0);
    assert!(position_rmse(&b, &truth0) < 1e-6);
    for (k, _) in a.iter() {
        let d = a.get::<Pose2>(k).unwrap().local(b.get::<Pose2>(k).unwrap());
        assert!(d.norm() < 1e-9, "{k}: {d:?}");
    }
}

#[test]
fn the_default_threshold_is_half_the_099_chi_square_quantile() {
    // χ²(0.99) for 1, 3 and 6 degrees of freedom (tables), and 12.
    for (d, chi2) in [
        (1, 6.634897),
        (3, 11.344867),
        (6, 16.811894),
        (12, 26.216967),
    ] {
        let t = fg_solvers::gnc::default_threshold(d);
        assert!((t - 0.5 * chi2).abs() < 1e-5, "{d}: {t}");
    }
}
