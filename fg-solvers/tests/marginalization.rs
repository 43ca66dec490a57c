//! Sliding-window marginalisation: on a linear-Gaussian problem the window's estimate equals
//! the batch solution; the prior it leaves is a registered, serialisable factor.

use crate::common::{linear_stream, WindowProblem};
use fg_core::{FactorGraph, Key, Point2, Values};
use fg_factors::linearized_prior::PriorJacobian;
use fg_solvers::{build_solver, marginalize};

#[test]
fn windowed_solution_equals_batch_on_a_linear_gaussian_problem() {
    let p = WindowProblem::new();
    let (n, window) = (p.n, p.window);
    // Window: add each variable and its factors, solve, marginalise the oldest beyond `window`.
    let mut g = FactorGraph::new();
    let mut v = Values::new();
    let mut gn = build_solver("gauss-newton", &serde_json::json!({})).unwrap();
    let k = |i: usize| Key::pose(0, i as u64);
    let mut oldest = 0;
    let mut marginalised = 0;
    for i in 0..n {
        v.set(k(i), *p.initial.get::<Point2>(k(i)).unwrap());
        for f in p.arriving(i) {
            g.add(f).unwrap();
        }
        gn.optimize(&g, &mut v).unwrap();
        if i + 1 - oldest > window {
            let m = marginalize(&mut g, &mut v, &[k(oldest)], 1e-12, PriorJacobian::Exact).unwrap();
            assert!(m.prior.is_some() && !m.removed.is_empty());
            oldest += 1;
            marginalised += 1;
        }
    }
    gn.optimize(&g, &mut v).unwrap();
    assert_eq!(marginalised, n - window);
    assert_eq!(v.len(), window);
    for i in oldest..n {
        let (a, b) = (
            v.get::<Point2>(k(i)).unwrap(),
            p.batch.get::<Point2>(k(i)).unwrap(),
        );
        assert!((a - b).norm() < 1e-9, "{}: window {a} vs batch {b}", k(i));
    }
    // The priors survive a JSON round trip with the same cost.
    let (g2, v2) = FactorGraph::from_json(&g.to_json(&v).unwrap()).unwrap();
    assert!((g2.error(&v2).unwrap() - g.error(&v).unwrap()).abs() < 1e-12);
}

#[test]
fn marginalising_an_unknown_key_is_an_error_naming_it() {
    let (factors, initial, _) = linear_stream(4, 1);
    let mut g = FactorGraph::new();
    for f in &factors {
        g.add(f.clone()).unwrap();
    }
    let mut v = initial.clone();
    let e = marginalize(
        &mut g,
        &mut v,
        &[Key::landmark(5)],
        1e-12,
        PriorJacobian::Exact,
    )
    .unwrap_err();
    assert!(e.to_string().contains("l5"), "{e}");
}
