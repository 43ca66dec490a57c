//! Keys, values, noise models, robust kernels, the graph and the Jacobian checker.

use fg_core::factor::{error, linearize, Factor, FactorError};
use fg_core::{
    check_jacobians, CheckOptions, FactorGraph, FactorId, Inputs, JacobiansOut, Key, Model,
    NoiseModel, NoiseSpec, Point3, Pose3, RobustKernel, Schema, Typed, Values, ValuesError,
    VariableKind,
};
use nalgebra::{DMatrix, Matrix3, Vector3};
use serde::{Deserialize, Serialize};

#[test]
fn keys_print_and_parse() {
    let k = Key::pose(2, 15);
    assert_eq!(k.to_string(), "x2:15");
    assert_eq!("x2:15".parse::<Key>().unwrap(), k);
    assert_eq!(Key::landmark(7).to_string(), "l7");
    assert_eq!("l7".parse::<Key>().unwrap(), Key::landmark(7));
    assert_eq!(Key::plain(42).unwrap().to_string(), "42");
    assert_eq!("42".parse::<Key>().unwrap(), Key::plain(42).unwrap());
    assert_eq!(k.robot(), Some(2));
    assert_eq!(k.index(), 15);
    assert_eq!(serde_json::to_string(&k).unwrap(), "\"x2:15\"");
    assert_eq!(
        serde_json::from_str::<Key>("17").unwrap(),
        Key::plain(17).unwrap()
    );
    assert!("X2:1".parse::<Key>().is_err());
    assert!("x99999:1".parse::<Key>().is_err());
    assert!("x2:".parse::<Key>().is_err());
    assert_ne!(Key::pose(0, 1), Key::plain(1).unwrap());
    assert_ne!(Key::symbol('x', 1).unwrap(), Key::pose(0, 1));
}

#[test]
fn typed_access_is_an_error_not_a_panic() {
    let mut v = Values::new();
    v.insert(Key::pose(0, 0), Pose3::identity()).unwrap();
    let e = v.get::<Point3>(Key::pose(0, 0)).unwrap_err();
    assert_eq!(
        e,
        ValuesError::WrongType {
            key: Key::pose(0, 0),
            expected: VariableKind::Point3,
            found: VariableKind::Pose3
        }
    );
    assert!(e.to_string().contains("x0:0 holds a pose3, not a point3"));
    assert_eq!(
        v.get::<Pose3>(Key::pose(0, 1)).unwrap_err(),
        ValuesError::Missing(Key::pose(0, 1))
    );
    assert!(v.insert(Key::pose(0, 0), Pose3::identity()).is_err());
    v.set(Key::pose(0, 1), Point3::new(1.0, 2.0, 3.0));
    assert!(v.remove(Key::pose(0, 0)).is_some());
    assert_eq!(
        v.get::<Point3>(Key::pose(0, 1)).unwrap(),
        &Point3::new(1.0, 2.0, 3.0)
    );
    let json = serde_json::to_string(&v).unwrap();
    assert_eq!(serde_json::from_str::<Values>(&json).unwrap(), v);
}

#[test]
fn noise_models_whiten_consistently() {
    let cov = DMatrix::from_row_slice(3, 3, &[4.0, 1.0, 0.5, 1.0, 3.0, 0.2, 0.5, 0.2, 2.0]);
    let by_cov = NoiseModel::covariance(&cov).unwrap();
    let by_info = NoiseModel::information(&cov.clone().try_inverse().unwrap()).unwrap();
    let r = [0.3, -1.2, 2.5];
    let expected = {
        let rv = nalgebra::DVector::from_column_slice(&r);
        (rv.transpose() * cov.clone().try_inverse().unwrap() * &rv)[0]
    };
    for n in [&by_cov, &by_info] {
        let mut w = r;
        n.whiten(&mut w);
        let got: f64 = w.iter().map(|x| x * x).sum();
        assert!(
            (got - expected).abs() < 1e-12 * expected,
            "{got} vs {expected}"
        );
    }
    let mut a = [1.0, 2.0];
    NoiseModel::diagonal(&[0.5, 4.0]).unwrap().whiten(&mut a);
    assert_eq!(a, [2.0, 0.5]);
    let mut b = [1.0, 2.0];
    NoiseModel::isotropic(2, 0.5).unwrap().whiten(&mut b);
    assert_eq!(b, [2.0, 4.0]);
}

#[test]
fn bad_noise_is_a_clear_error() {
    let not_pd = DMatrix::from_row_slice(2, 2, &[1.0, 2.0, 2.0, 1.0]);
    let e = NoiseModel::covariance(&not_pd).unwrap_err();
    assert!(e.to_string().contains("not positive definite"), "{e}");
    let e = NoiseModel::new(NoiseSpec::Covariance {
        matrix: vec![vec![1.0, 0.5], vec![0.0, 1.0]],
    })
    .unwrap_err();
    assert!(e.to_string().contains("not symmetric"), "{e}");
    let e = NoiseModel::new(NoiseSpec::Information {
        matrix: vec![vec![1.0, 0.0], vec![0.0]],
    })
    .unwrap_err();
    assert!(e.to_string().contains("square"), "{e}");
    let e = NoiseModel::diagonal(&[0.1, f64::NAN]).unwrap_err();
    assert!(e.to_string().contains("finite and positive"), "{e}");
    assert!(NoiseModel::isotropic(3, -1.0).is_err());
    assert!(NoiseModel::isotropic(0, 1.0).is_err());
    let e =
        serde_json::from_str::<NoiseModel>(r#"{"type": "diagonal", "sigmas": [0.0]}"#).unwrap_err();
    assert!(e.to_string().contains("finite and positive"), "{e}");
}

#[test]
fn robust_weights_are_the_derivative_of_the_loss() {
    let kernels = [
        RobustKernel::Huber { k: 1.345 },
        RobustKernel::Cauchy { k: 0.8 },
        RobustKernel::Tukey { c: 4.685 },
        RobustKernel::GemanMcclure { c: 1.5 },
        RobustKernel::Dcs { phi: 2.0 },
    ];
    for k in kernels {
        assert!(
            (k.loss(1e-4) - 0.5e-8).abs() < 1e-12,
            "{k:?} is not ½e² near zero"
        );
        for &e in &[0.1, 0.7, 1.2, 2.5, 4.0, 9.0] {
            let h = 1e-6;
            let d = (k.loss(e + h) - k.loss(e - h)) / (2.0 * h);
            assert!(
                (k.weight(e) - d / e).abs() < 1e-6,
                "{k:?} at {e}: w {} vs ρ'/e {}",
                k.weight(e),
                d / e
            );
        }
    }
    assert!(RobustKernel::Huber { k: -1.0 }.validate().is_err());
}

/// The residual `p²` (per axis) of a point with a deliberately wrong Jacobian, to show the
/// checker catches it.
#[derive(Clone, Debug, Serialize, Deserialize, Schema)]
struct WrongJacobian {}

/// test: p² with a wrong Jacobian
#[fg_core::model(vars = (Point3,), sigmas = [1.0; 3])]
impl Model for WrongJacobian {
    fn residual(&self, (p,): Inputs<'_, Self>, j: JacobiansOut<'_, Self>) -> Vector3<f64> {
        if let Some((h,)) = j {
            // Correct would be diag(2p); this is diag(2p) plus a wrong off-diagonal entry.
            *h = Matrix3::from_diagonal(&(p * 2.0));
            h[(0, 1)] = 0.25;
        }
        p.map(|x| x * x)
    }
    fn sample(_: &mut dyn rand::RngCore) -> (Self, (Point3,)) {
        (Self {}, (Point3::zeros(),))
    }
}

fg_core::register_model!("test_wrong_jacobian" => WrongJacobian);

/// The factor on `key`, isotropic noise `sigma`.
fn wrong_jacobian(key: Key, sigma: f64, robust: Option<RobustKernel>) -> Typed<WrongJacobian> {
    Typed {
        keys: [key],
        model: WrongJacobian {},
        noise: NoiseModel::isotropic(3, sigma).unwrap(),
        robust,
        weight: 1.0,
    }
}

#[test]
fn checker_reports_a_wrong_jacobian_with_key_and_entry() {
    let key = Key::landmark(3);
    let f = wrong_jacobian(key, 1.0, None);
    let mut v = Values::new();
    v.set(key, Point3::new(1.0, -2.0, 0.5));
    let rep = check_jacobians(&f, &v, &CheckOptions::default()).unwrap();
    assert!(!rep.passed());
    assert_eq!(rep.blocks[0].key, key);
    assert_eq!((rep.blocks[0].row, rep.blocks[0].col), (0, 1));
    assert!(
        (rep.max_rel_error - 0.25).abs() < 1e-6,
        "{}",
        rep.max_rel_error
    );
    assert!(rep.to_string().contains("l3"));
}

#[test]
fn graph_handles_cost_and_robust_reweighting() {
    let key = Key::landmark(0);
    let mut g = FactorGraph::new();
    let mk = |robust| Box::new(wrong_jacobian(key, 0.5, robust)) as Box<dyn Factor>;
    let a = g.add(mk(None)).unwrap();
    let b = g.add(mk(Some(RobustKernel::Huber { k: 1.0 }))).unwrap();
    let mut v = Values::new();
    v.set(key, Point3::new(1.0, 1.0, 1.0));
    // r = [1, 1, 1], W r = [2, 2, 2], e² = 12.
    assert!((error(g.get(a).unwrap(), &v).unwrap() - 6.0).abs() < 1e-12);
    let e = 12f64.sqrt();
    assert!((error(g.get(b).unwrap(), &v).unwrap() - (e - 0.5)).abs() < 1e-12);
    assert!((g.error(&v).unwrap() - (6.0 + e - 0.5)).abs() < 1e-12);
    // IRLS: the linearised residual is √w(e) W r.
    let (mut r, mut j) = ([0.0; 3], [0.0; 9]);
    let cost = linearize(g.get(b).unwrap(), &v, &mut r, &mut j).unwrap();
    assert!((cost - (e - 0.5)).abs() < 1e-12);
    assert!((r[0] - 2.0 * (1.0 / e).sqrt()).abs() < 1e-12);
    // Handles stay valid after removal; the removed one is gone.
    let c = g.add(mk(None)).unwrap();
    assert!(g.remove(a).is_some());
    assert!(g.get(a).is_none() && g.get(b).is_some() && g.get(c).is_some());
    assert_eq!(g.len(), 2);
    assert_eq!(g.factors_of(key), vec![b, c]);
    // Wrong buffer sizes and missing keys are errors.
    assert!(matches!(
        linearize(g.get(b).unwrap(), &v, &mut [0.0; 2], &mut j),
        Err(FactorError::Buffer { .. })
    ));
    assert!(g
        .error(&Values::new())
        .unwrap_err()
        .to_string()
        .contains("no value for key l0"));
}

#[test]
fn graph_handles_survive_a_sliding_window() {
    let key = Key::landmark(0);
    let mk = || Box::new(wrong_jacobian(key, 1.0, None)) as Box<dyn Factor>;
    let mut g = FactorGraph::new();
    // A long-lived factor at the front, then a window of 3 sliding over 100 additions.
    let pinned = g.add(mk()).unwrap();
    let mut window = std::collections::VecDeque::new();
    let mut all = vec![pinned];
    for _ in 0..100 {
        let id = g.add(mk()).unwrap();
        assert!(!all.contains(&id), "handle {id} reused");
        all.push(id);
        window.push_back(id);
        if window.len() > 3 {
            let old = window.pop_front().unwrap();
            assert!(g.remove(old).is_some());
            assert!(g.remove(old).is_none(), "removed twice");
            assert!(g.get(old).is_none());
        }
    }
    let live: Vec<_> = g.iter().map(|(id, _)| id).collect();
    let mut expected = vec![pinned];
    expected.extend(window.iter().copied());
    assert_eq!(live, expected);
    assert_eq!(g.len(), 4);
    // Removing the pinned front factor trims the dead prefix; the others stay reachable.
    assert!(g.remove(pinned).is_some());
    for &id in &window {
        assert!(g.get(id).is_some());
    }
    assert!(g.get(FactorId(0)).is_none() && g.remove(FactorId(10_000)).is_none());
    let next = g.add(mk()).unwrap();
    assert!(next.0 > window.back().unwrap().0);
    // Several at once, a dead one among them.
    let ids: Vec<_> = window.iter().copied().chain([pinned]).collect();
    assert_eq!(g.remove_all(&ids), window.len());
    assert_eq!(g.iter().map(|(id, _)| id).collect::<Vec<_>>(), vec![next]);
}

#[test]
fn non_finite_residuals_name_the_factor() {
    let key = Key::landmark(0);
    let f = wrong_jacobian(key, 1.0, None);
    let mut v = Values::new();
    v.set(key, Point3::new(f64::INFINITY, 0.0, 0.0));
    let e = error(&f, &v).unwrap_err();
    assert!(
        e.to_string()
            .contains("test_wrong_jacobian on [l0] produced a non-finite residual"),
        "{e}"
    );
}

#[test]
fn a_plugin_variable_does_not_grow_the_built_in_values() {
    // A plugin's value is boxed: `Value` stays the size its largest built-in (Pose3) makes it.
    assert!(
        std::mem::size_of::<fg_core::Value>() <= std::mem::size_of::<Pose3>() + 8,
        "{} bytes",
        std::mem::size_of::<fg_core::Value>()
    );
}
