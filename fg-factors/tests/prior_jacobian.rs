//! The linearised prior's transported Jacobian keeps the information the marginal had on a
//! rigid transform of the whole estimate (the gauge), at any distance from its linearisation
//! point; the exact derivative does not.

use fg_core::manifold::adjoint2;
use fg_core::{random, Factor, Key, Pose2, Value, Values};
use fg_factors::linearized_prior::{LinearizedPrior, PriorJacobian};
use nalgebra::{DMatrix, DVector, Vector3};
use rand::rngs::StdRng;
use rand::SeedableRng;

/// The prior on two poses and its Jacobian at `x` (6 columns).
fn jacobian(p: &LinearizedPrior, x: &[Pose2]) -> DMatrix<f64> {
    let mut v = Values::new();
    for (i, xi) in x.iter().enumerate() {
        v.set_value(Key::pose(i as u16, 0), Value::Pose2(*xi));
    }
    let m = p.dim();
    let (mut r, mut j) = (vec![0.0; m], vec![0.0; m * 6]);
    p.evaluate(&v, &mut r, Some(&mut j)).unwrap();
    DMatrix::from_column_slice(m, 6, &j)
}

/// The tangent by which each pose moves under the global transform `Exp(ξ)`: `Ad(x⁻¹) ξ`.
fn gauge(x: &[Pose2], xi: &Vector3<f64>) -> DVector<f64> {
    let mut n = DVector::zeros(6);
    for (i, xi_k) in x.iter().map(|p| adjoint2(&p.inverse()) * xi).enumerate() {
        n.rows_mut(3 * i, 3).copy_from(&xi_k);
    }
    n
}

#[test]
fn the_transported_jacobian_keeps_the_gauge_information_of_the_marginal() {
    let mut rng = StdRng::seed_from_u64(7);
    let xbar = [random::pose2(&mut rng), random::pose2(&mut rng)];
    let r = DMatrix::from_fn(6, 6, |_, _| random::normal(&mut rng));
    let exact = LinearizedPrior::new(
        vec![Key::pose(0, 0), Key::pose(1, 0)],
        xbar.iter().map(|p| Value::Pose2(*p)).collect(),
        r.clone(),
        DVector::zeros(6),
    )
    .unwrap();
    let transported = exact.clone().with_jacobian(PriorJacobian::Transported);
    // At the linearisation point both are R.
    assert!((jacobian(&transported, &xbar) - &r).norm() < 1e-12);
    assert!((jacobian(&exact, &xbar) - &r).norm() < 1e-12);
    let (mut worst_exact, mut worst_transported) = (0.0f64, 0.0f64);
    for _ in 0..50 {
        // The window has moved the poses by up to about 0.5 rad and 0.5 m since x̄.
        let x: Vec<Pose2> = xbar
            .iter()
            .map(|p| {
                let d = Vector3::from_fn(|_, _| 0.3 * random::normal(&mut rng));
                p.compose(&Pose2::new(d.x, d.y, d.z))
            })
            .collect();
        let xi = Vector3::from_fn(|_, _| random::normal(&mut rng));
        let had = &r * gauge(&xbar, &xi);
        let scale = had.norm();
        worst_transported = worst_transported
            .max((jacobian(&transported, &x) * gauge(&x, &xi) - &had).norm() / scale);
        worst_exact =
            worst_exact.max((jacobian(&exact, &x) * gauge(&x, &xi) - &had).norm() / scale);
    }
    assert!(worst_transported < 1e-12, "{worst_transported}");
    // The exact derivative sees the gauge differently once x has moved: the inconsistency.
    assert!(worst_exact > 1e-2, "{worst_exact}");
}

#[test]
fn the_jacobian_rule_survives_serialization() {
    let p = LinearizedPrior::new(
        vec![Key::pose(0, 0)],
        vec![Value::Pose2(Pose2::new(1.0, 2.0, 0.3))],
        DMatrix::identity(3, 3),
        DVector::zeros(3),
    )
    .unwrap()
    .with_jacobian(PriorJacobian::Transported);
    let text = serde_json::to_string(&(Box::new(p) as Box<dyn Factor>)).unwrap();
    assert!(text.contains("\"jacobian\":\"transported\""), "{text}");
    let back: Box<dyn Factor> = serde_json::from_str(&text).unwrap();
    assert!(serde_json::to_string(&back)
        .unwrap()
        .contains("transported"));
}
