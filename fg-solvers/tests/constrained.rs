//! The constrained solver: constraint Jacobians, agreement with LM when constraints are
//! inactive, and the constrained optimum against an augmented-Lagrangian reference when
//! they are active.

use std::sync::Arc;

use crate::common::{pose_between, pose_prior};

use fg_core::factor::{Factor, FactorError, FactorResult};
use fg_core::{
    check_jacobians, random, CheckOptions, FactorGraph, Key, NoiseModel, Pose2, Pose3,
    RobustKernel, Rot3, Values,
};
use fg_solvers::constrained::constraints::{build_constraints, BoxBounds, MaxRange, Planar};
use fg_solvers::{build_solver, Constrained, ConstrainedSettings, Constraint, Optimizer};
use nalgebra::{Vector3, Vector6};
use rand::rngs::StdRng;
use rand::SeedableRng;
use serde::{Deserialize, Serialize};

/// Augmented-Lagrangian term of one constraint as a factor:
/// equality `r = √μ (c + λ/μ)`, inequality `r = √μ max(0, c + λ/μ)`.
#[derive(Clone, Debug, Serialize, Deserialize)]
struct AugmentedLagrangian {
    keys: Vec<Key>,
    mu: f64,
    lambda: Vec<f64>,
    noise: NoiseModel,
    /// Every row active, as for an equality: with `λ = 0`, `μ = 1` the factor is `c` itself.
    all_active: bool,
    #[serde(skip)]
    c: Option<Arc<dyn Constraint>>,
}

impl AugmentedLagrangian {
    /// The term of `c` with penalty `mu` and multipliers `lambda`.
    fn new(c: &Arc<dyn Constraint>, mu: f64, lambda: Vec<f64>, all_active: bool) -> Self {
        Self {
            keys: c.keys().to_vec(),
            mu,
            lambda,
            noise: NoiseModel::isotropic(c.dim(), 1.0).unwrap(),
            all_active,
            c: Some(c.clone()),
        }
    }
}

impl Factor for AugmentedLagrangian {
    fn kind(&self) -> &'static str {
        "test_augmented_lagrangian"
    }
    fn keys(&self) -> &[Key] {
        &self.keys
    }
    fn dim(&self) -> usize {
        self.lambda.len()
    }
    fn noise(&self) -> &NoiseModel {
        &self.noise
    }
    fn robust(&self) -> Option<&RobustKernel> {
        None
    }
    fn evaluate(&self, v: &Values, r: &mut [f64], j: Option<&mut [f64]>) -> FactorResult {
        let c = self.c.as_ref().expect("constraint");
        let m = self.lambda.len();
        let mut jac = j;
        c.evaluate(v, r, jac.as_deref_mut())?;
        let s = self.mu.sqrt();
        for i in 0..m {
            let shifted = r[i] + self.lambda[i] / self.mu;
            let active = self.all_active || c.is_equality() || shifted > 0.0;
            r[i] = if active { s * shifted } else { 0.0 };
            if let Some(j) = jac.as_deref_mut() {
                for col in 0..j.len() / m {
                    j[col * m + i] = if active { s * j[col * m + i] } else { 0.0 };
                }
            }
        }
        Ok(())
    }
    fn validate(&self) -> Result<(), FactorError> {
        Ok(())
    }
    fn clone_box(&self) -> Box<dyn Factor> {
        Box::new(self.clone())
    }
}

/// Minimises the graph subject to `cons` by the augmented Lagrangian with LM inner solves.
fn augmented_lagrangian(graph: &FactorGraph, values: &mut Values, cons: Vec<Arc<dyn Constraint>>) {
    let mu = 1e4;
    let mut lambdas: Vec<Vec<f64>> = cons.iter().map(|c| vec![0.0; c.dim()]).collect();
    let strict = serde_json::json!({"relative_tolerance": 1e-15, "absolute_tolerance": 1e-15, "max_iterations": 200});
    for _ in 0..60 {
        let mut g = graph.clone();
        for (c, l) in cons.iter().zip(&lambdas) {
            g.add(Box::new(AugmentedLagrangian::new(c, mu, l.clone(), false)))
                .unwrap();
        }
        build_solver("levenberg-marquardt", &strict)
            .unwrap()
            .optimize(&g, values)
            .unwrap();
        for (c, l) in cons.iter().zip(lambdas.iter_mut()) {
            let mut cv = vec![0.0; c.dim()];
            c.evaluate(values, &mut cv, None).unwrap();
            for i in 0..cv.len() {
                l[i] += mu * cv[i];
                if !c.is_equality() {
                    l[i] = l[i].max(0.0);
                }
            }
        }
    }
}

fn pose3_graph(seed: u64, planar_truth: bool) -> (FactorGraph, Values) {
    let mut rng = StdRng::seed_from_u64(seed);
    let mut g = FactorGraph::new();
    let mut v = Values::new();
    let k = |i: u64| Key::pose(0, i);
    let noise = NoiseModel::diagonal(&[0.05, 0.05, 0.05, 0.1, 0.1, 0.1]).unwrap();
    let mut x = Pose3::identity();
    g.add(Box::new(pose_prior(
        k(0),
        x,
        NoiseModel::diagonal(&[0.01; 6]).unwrap(),
    )))
    .unwrap();
    v.set(k(0), x);
    let mut truth = vec![x];
    for i in 1..8 {
        let yaw = 0.3 * random::normal(&mut rng);
        let (roll, pitch, dz) = if planar_truth {
            (0.0, 0.0, 0.0)
        } else {
            (0.05, -0.04, 0.2)
        };
        let step = Pose3::new(
            Rot3::from_rpy(roll, pitch, yaw),
            Vector3::new(1.0, 0.1 * random::normal(&mut rng), dz),
        );
        x = x.compose(&step);
        truth.push(x);
        let noisy = step.retract(&Vector6::from_fn(|_, _| 0.02 * random::normal(&mut rng)));
        g.add(Box::new(pose_between(
            [k(i - 1), k(i)],
            noisy,
            noise.clone(),
        )))
        .unwrap();
        v.set(
            k(i),
            x.retract(&Vector6::from_fn(|_, _| 0.05 * random::normal(&mut rng))),
        );
    }
    let z = truth[1]
        .between(&truth[7])
        .retract(&Vector6::from_fn(|_, _| 0.02 * random::normal(&mut rng)));
    g.add(Box::new(pose_between([k(1), k(7)], z, noise)))
        .unwrap();
    (g, v)
}

#[test]
fn constraint_jacobians_match_central_differences() {
    let mut rng = StdRng::seed_from_u64(1);
    for _ in 0..200 {
        let (a, b) = (Key::pose(0, 0), Key::pose(1, 0));
        let mut v = Values::new();
        v.set(a, random::pose3(&mut rng));
        v.set(b, random::pose3(&mut rng));
        let mut v2 = Values::new();
        v2.set(a, random::pose2(&mut rng));
        let cases: Vec<(Arc<dyn Constraint>, &Values)> = vec![
            (
                Arc::new(Planar {
                    keys: [a],
                    height: 0.3,
                }),
                &v,
            ),
            (
                Arc::new(BoxBounds {
                    keys: [a],
                    min: vec![-1.0, -2.0, -3.0],
                    max: vec![1.0, 2.0, 3.0],
                }),
                &v,
            ),
            (
                Arc::new(MaxRange {
                    keys: [a, b],
                    max: 4.0,
                }),
                &v,
            ),
            (
                Arc::new(BoxBounds {
                    keys: [a],
                    min: vec![-1.0, -2.0],
                    max: vec![1.0, 2.0],
                }),
                &v2,
            ),
        ];
        for (c, vals) in cases {
            // With λ = 0, μ = 1 and every row active the factor is c itself (an inequality's
            // inactive rows would be 0).
            let f = AugmentedLagrangian::new(&c, 1.0, vec![0.0; c.dim()], true);
            let rep = check_jacobians(&f, vals, &CheckOptions::default()).unwrap();
            assert!(rep.passed(), "{}:\n{rep}", c.kind());
        }
    }
}

fn max_pose_diff(a: &Values, b: &Values) -> f64 {
    a.keys()
        .map(|k| {
            a.value(k)
                .unwrap()
                .local(b.value(k).unwrap())
                .unwrap()
                .amax()
        })
        .fold(0.0, f64::max)
}

#[test]
fn inactive_constraints_reproduce_levenberg_marquardt() {
    let (g, v0) = pose3_graph(3, false);
    let mut lm = v0.clone();
    let strict = serde_json::json!({"relative_tolerance": 1e-15, "absolute_tolerance": 1e-15, "max_iterations": 200});
    build_solver("levenberg-marquardt", &strict)
        .unwrap()
        .optimize(&g, &mut lm)
        .unwrap();
    let mut c = v0.clone();
    let settings = serde_json::json!({
        "relative_tolerance": 1e-15, "absolute_tolerance": 1e-15, "max_iterations": 200,
        "constraints": [{"kind": "box", "min": [-100.0, -100.0, -100.0], "max": [100.0, 100.0, 100.0]}]
    });
    let rep = build_solver("constrained", &settings)
        .unwrap()
        .optimize(&g, &mut c)
        .unwrap();
    let d = max_pose_diff(&lm, &c);
    assert!(d < 1e-8, "max difference {d:e}\n{rep}");
}

#[test]
fn active_planar_constraint_is_satisfied_at_the_constrained_optimum() {
    let (g, v0) = pose3_graph(4, false);
    let mut c = v0.clone();
    let strict = serde_json::json!({"relative_tolerance": 1e-15, "absolute_tolerance": 1e-15, "max_iterations": 200, "constraints": [{"kind": "planar"}]});
    let rep = build_solver("constrained", &strict)
        .unwrap()
        .optimize(&g, &mut c)
        .unwrap();
    let cons = build_constraints(&[serde_json::json!({"kind": "planar"})], &c).unwrap();
    for con in &cons {
        let mut cv = [0.0; 3];
        con.evaluate(&c, &mut cv, None).unwrap();
        assert!(
            cv.iter().all(|x| x.abs() < 1e-8),
            "{:?} violates by {cv:?}\n{rep}",
            con.keys()
        );
    }
    let mut reference = v0.clone();
    let arcs: Vec<Arc<dyn Constraint>> = cons.into_iter().map(Arc::from).collect();
    augmented_lagrangian(&g, &mut reference, arcs);
    let d = max_pose_diff(&reference, &c);
    assert!(
        d < 1e-6,
        "constrained vs augmented Lagrangian: {d:e}\n{rep}"
    );
    // The constraints cost something: the unconstrained optimum is lower.
    let mut free = v0.clone();
    let r2 = build_solver("levenberg-marquardt", &serde_json::json!({}))
        .unwrap()
        .optimize(&g, &mut free)
        .unwrap();
    assert!(r2.final_cost < rep.final_cost);
}

#[test]
fn active_box_and_range_inequalities() {
    // Two Pose2 robots pulled to x = 5 and 15 by priors; the arena ends at x = 3 and their
    // distance may not exceed 8.
    let mut g = FactorGraph::new();
    let (a, b) = (Key::pose(0, 0), Key::pose(1, 0));
    let noise = NoiseModel::diagonal(&[0.5, 0.5, 0.1]).unwrap();
    g.add(Box::new(pose_prior(
        a,
        Pose2::new(5.0, 1.0, 0.2),
        noise.clone(),
    )))
    .unwrap();
    g.add(Box::new(pose_prior(
        b,
        Pose2::new(15.0, -1.0, -0.3),
        noise.clone(),
    )))
    .unwrap();
    g.add(Box::new(pose_between(
        [a, b],
        Pose2::new(10.0, -2.0, -0.5),
        noise,
    )))
    .unwrap();
    let mut v0 = Values::new();
    v0.set(a, Pose2::new(0.0, 0.0, 0.0));
    v0.set(b, Pose2::new(2.0, 0.0, 0.0));
    let specs = vec![
        serde_json::json!({"kind": "box", "keys": ["x0:0"], "min": [-10.0, -10.0], "max": [3.0, 10.0]}),
        serde_json::json!({"kind": "max_range", "pairs": [["x0:0", "x1:0"]], "max": 8.0}),
    ];
    let mut s = ConstrainedSettings {
        constraints: specs.clone(),
        ..ConstrainedSettings::default()
    };
    s.stopping.max_iterations = 200;
    s.stopping.relative_tolerance = 1e-15;
    s.stopping.absolute_tolerance = 1e-15;
    let mut c = v0.clone();
    let rep = Constrained::new(s).optimize(&g, &mut c).unwrap();
    let (pa, pb): (&Pose2, &Pose2) = (c.get(a).unwrap(), c.get(b).unwrap());
    assert!(
        (pa.t.x - 3.0).abs() < 1e-8,
        "box active: x = {}\n{rep}",
        pa.t.x
    );
    assert!(
        ((pb.t - pa.t).norm() - 8.0).abs() < 1e-8,
        "range active: {}\n{rep}",
        (pb.t - pa.t).norm()
    );
    let cons = build_constraints(&specs, &v0).unwrap();
    let mut reference = v0.clone();
    augmented_lagrangian(
        &g,
        &mut reference,
        cons.into_iter().map(Arc::from).collect(),
    );
    let d = max_pose_diff(&reference, &c);
    assert!(
        d < 1e-6,
        "constrained vs augmented Lagrangian: {d:e}\n{rep}"
    );
}

/// The message of the error building the one constraint `spec` over `v`.
fn build_error(spec: serde_json::Value, v: &Values) -> String {
    build_constraints(&[spec], v).err().unwrap().to_string()
}

#[test]
fn bad_constraint_configs_name_the_field() {
    let (_, v) = pose3_graph(1, true);
    let e = build_error(serde_json::json!({"kind": "planr"}), &v);
    assert!(
        e.contains("unknown constraint `planr`") && e.contains("planar") && e.contains("max_range"),
        "{e}"
    );
    let e = build_error(
        serde_json::json!({"kind": "box", "min": [0.0, 0.0, 0.0], "max": [1.0, -1.0, 1.0]}),
        &v,
    );
    assert!(
        e.contains("constraints[0].max") && e.contains("axis 1"),
        "{e}"
    );
    let e = build_error(
        serde_json::json!({"kind": "max_range", "pairs": [["x0:0", "x9:9"]], "max": 3.0}),
        &v,
    );
    assert!(
        e.contains("constraints[0].pairs[0]") && e.contains("x9:9"),
        "{e}"
    );
}
