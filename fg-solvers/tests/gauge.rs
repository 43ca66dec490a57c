//! A fixed-lag smoother must not invent information on what its relative measurements cannot
//! see: a rigid motion of the whole team (the gauge). Only the start priors inform it, and each
//! marginalisation can only keep or lose that information. With the marginal priors' exact
//! Jacobian the window's factors, relinearised around the prior, raise it; with the transported
//! one it never rises.

use crate::common::{pose_between, pose_prior};
use fg_core::factor::linearize;
use fg_core::manifold::adjoint2;
use fg_core::{random, Factor, FactorGraph, Key, NoiseModel, Pose2, Value, Values};
use fg_factors::linearized_prior::PriorJacobian;
use fg_factors::range::RangePose2;
use fg_solvers::{build_solver, FixedLagSmoother, Smoother};
use nalgebra::{DMatrix, Matrix3};
use rand::rngs::StdRng;
use rand::SeedableRng;

const ROBOTS: u16 = 2;

fn truth(r: u16, k: usize) -> Pose2 {
    let (radius, cx, cy) = [(5.0, 0.0, 0.0), (7.0, 3.0, 1.0)][r as usize];
    let a = 0.08 * k as f64 + r as f64;
    Pose2::new(
        cx + radius * a.cos(),
        cy + radius * a.sin(),
        a + std::f64::consts::FRAC_PI_2,
    )
}

/// `Σ_f (J_f N)ᵀ (J_f N)`: the window's information on the global transform, whose tangent at
/// pose `x` is `Ad(x⁻¹) ξ`.
fn gauge_information(graph: &FactorGraph, values: &Values) -> Matrix3<f64> {
    let mut g = Matrix3::zeros();
    for (_, f) in graph.iter() {
        let m = f.dim();
        let n = 3 * f.keys().len();
        let (mut r, mut j) = (vec![0.0; m], vec![0.0; m * n]);
        linearize(f, values, &mut r, &mut j).unwrap();
        let j = DMatrix::from_column_slice(m, n, &j);
        let mut big_n = DMatrix::zeros(n, 3);
        for (i, &k) in f.keys().iter().enumerate() {
            let Ok(Value::Pose2(x)) = values.value(k) else {
                panic!("a pose")
            };
            big_n
                .view_mut((3 * i, 0), (3, 3))
                .copy_from(&adjoint2(&x.inverse()));
        }
        let jn = j * big_n;
        g += Matrix3::from_iterator((jn.transpose() * jn).iter().copied());
    }
    g
}

/// The largest rise of the gauge information from one update to the next, in any direction
/// and relative to the least informed one, once the start priors have left the window (until
/// then they see the gauge at the current estimate).
fn largest_rise(jacobian: PriorJacobian) -> f64 {
    let mut rng = StdRng::seed_from_u64(3);
    let solver = build_solver("gauss-newton", &serde_json::json!({})).unwrap();
    let mut s = FixedLagSmoother::new(solver, 15, true);
    s.prior_jacobian = jacobian;
    let odo = NoiseModel::diagonal(&[0.1, 0.1, 0.05]).unwrap();
    let mut previous: Option<Matrix3<f64>> = None;
    let mut rise = 0.0f64;
    for k in 0..60usize {
        let mut vals: Vec<(Key, Value)> = vec![];
        let mut fs: Vec<Box<dyn Factor>> = vec![];
        for r in 0..ROBOTS {
            let key = Key::pose(r, k as u64);
            if k == 0 {
                vals.push((key, Value::Pose2(truth(r, 0))));
                fs.push(Box::new(pose_prior(
                    key,
                    truth(r, 0),
                    NoiseModel::diagonal(&[0.1, 0.1, 0.05]).unwrap(),
                )));
                continue;
            }
            let step = truth(r, k - 1).between(&truth(r, k));
            let z = step.compose(&Pose2::new(
                0.1 * random::normal(&mut rng),
                0.1 * random::normal(&mut rng),
                0.05 * random::normal(&mut rng),
            ));
            let Ok(Value::Pose2(last)) = s.values.value(Key::pose(r, k as u64 - 1)) else {
                panic!("the previous pose")
            };
            vals.push((key, Value::Pose2(last.compose(&z))));
            fs.push(Box::new(pose_between(
                [Key::pose(r, k as u64 - 1), key],
                z,
                odo.clone(),
            )));
        }
        let d = truth(0, k).t - truth(1, k).t;
        fs.push(Box::new(RangePose2 {
            keys: [Key::pose(0, k as u64), Key::pose(1, k as u64)],
            model: fg_factors::range::Range::new(d.norm() + 0.1 * random::normal(&mut rng)),
            noise: NoiseModel::isotropic(1, 0.1).unwrap(),
            robust: None,
            weight: 1.0,
        }));
        s.update(vals, fs).unwrap();
        let g = gauge_information(&s.graph, &s.values);
        if let Some(p) = previous.filter(|_| k > 15) {
            // In any direction, relative to the least informed one.
            let up = (g - p).symmetric_eigen().eigenvalues.max();
            rise = rise.max(up / p.symmetric_eigen().eigenvalues.min());
        }
        previous = Some(g);
    }
    rise
}

#[test]
fn marginal_priors_keep_the_gauge_information_with_the_transported_jacobian() {
    let transported = largest_rise(PriorJacobian::Transported);
    let exact = largest_rise(PriorJacobian::Exact);
    assert!(transported < 1e-9, "transported: {transported}");
    assert!(exact > 1e-3, "exact: {exact}");
}
