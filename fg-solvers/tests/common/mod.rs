//! Helpers shared by the solver tests: a linear factor, a random linear-Gaussian problem and
//! the dense whitened system of a graph.
#![allow(dead_code)]

use fg_core::factor::{linearize, Factor};
use fg_core::typed::{Inputs, JacobiansOut};
use fg_core::{
    random, FactorGraph, Key, Model, NoiseModel, Point2, Pose2, PoseChart, Schema, Typed, Values,
};
use fg_factors::between::Between;
use fg_factors::pose::Pose;
use fg_factors::prior::{Prior, PriorPoint2};
use nalgebra::{DMatrix, Matrix2, Vector2};
use rand::rngs::StdRng;
use rand::{RngCore, SeedableRng};
use serde::{Deserialize, Serialize};

/// `√(Σ_i ‖t_i − t̂_i‖² / n)` over robot 0's poses `x0:i` of `v` against `truth`.
pub fn position_rmse(v: &Values, truth: &[Pose2]) -> f64 {
    let s: f64 = truth
        .iter()
        .enumerate()
        .map(|(i, t)| (v.get::<Pose2>(Key::pose(0, i as u64)).unwrap().t - t.t).norm_squared())
        .sum();
    (s / truth.len() as f64).sqrt()
}

/// A linear model `r = p_j − p_i − z` on Point2 (for linear-Gaussian tests).
#[derive(Clone, Debug, Serialize, Deserialize, Schema)]
pub struct Difference {
    pub z: Point2,
}

/// test: p_j - p_i - z
#[fg_core::model(vars = (Point2, Point2), sigmas = [1.0, 1.0])]
impl Model for Difference {
    fn residual(&self, (a, b): Inputs<'_, Self>, j: JacobiansOut<'_, Self>) -> Vector2<f64> {
        if let Some(j) = j {
            *j = (-Matrix2::identity(), Matrix2::identity());
        }
        b - a - self.z
    }
    fn sample(rng: &mut dyn RngCore) -> (Self, (Point2, Point2)) {
        let z = random::point2(rng);
        (Self { z }, (random::point2(rng), random::point2(rng)))
    }
}

fg_core::register_model!("test_point_difference" => Difference);

/// The `test_point_difference` factor.
pub type PointDifference = Typed<Difference>;

/// The factor `r = p_j − p_i − z` on `keys = [i, j]` with `noise` (no kernel, weight 1).
pub fn difference(keys: [Key; 2], z: Point2, noise: NoiseModel) -> PointDifference {
    PointDifference {
        keys,
        model: Difference { z },
        noise,
        robust: None,
        weight: 1.0,
    }
}

/// The prior `r = Log(Z⁻¹ X)` (Lie chart) on the pose `key`, no kernel, weight 1.
pub fn pose_prior<P: Pose>(key: Key, z: P, noise: NoiseModel) -> Typed<Prior<P>> {
    Typed::new(
        [key],
        Prior {
            z,
            chart: PoseChart::Lie,
        },
        noise,
    )
}

/// The between factor `r = Log(Z⁻¹ X_i⁻¹ X_j)` (Lie chart) on `keys = [i, j]`, no kernel,
/// weight 1.
pub fn pose_between<P: Pose>(keys: [Key; 2], z: P, noise: NoiseModel) -> Typed<Between<P>> {
    Typed::new(
        keys,
        Between {
            z,
            chart: PoseChart::Lie,
        },
        noise,
    )
}

/// A random linear-Gaussian chain-and-loops problem on Point2 with correlated noise.
pub fn linear_problem(n: usize, seed: u64) -> (FactorGraph, Values) {
    let (g, v, _) = linear_stream(n, seed);
    let mut graph = FactorGraph::new();
    for f in g {
        graph.add(f).unwrap();
    }
    (graph, v)
}

/// The factors of [`linear_problem`] in the order they arrive, each with the newest key it needs.
pub fn linear_stream(n: usize, seed: u64) -> (Vec<Box<dyn Factor>>, Values, Vec<usize>) {
    let mut rng = StdRng::seed_from_u64(seed);
    let mut fs: Vec<Box<dyn Factor>> = Vec::new();
    let mut newest = Vec::new();
    let mut v = Values::new();
    let k = |i: usize| Key::pose(0, i as u64);
    let cov = DMatrix::from_row_slice(2, 2, &[0.04, 0.01, 0.01, 0.09]);
    fs.push(Box::new(PriorPoint2 {
        keys: [k(0)],
        model: fg_factors::prior::PointPrior {
            z: random::point2(&mut rng),
        },
        noise: NoiseModel::covariance(&cov).unwrap(),
        robust: None,
        weight: 1.0,
    }));
    newest.push(0);
    for i in 0..n {
        v.set(k(i), random::point2(&mut rng));
        if i > 0 {
            fs.push(Box::new(difference(
                [k(i - 1), k(i)],
                random::point2(&mut rng) * 0.1,
                NoiseModel::covariance(&cov).unwrap(),
            )));
            newest.push(i);
        }
        if i >= 5 && i % 3 == 0 {
            fs.push(Box::new(difference(
                [k(i - 5), k(i)],
                random::point2(&mut rng) * 0.3,
                NoiseModel::diagonal(&[0.3, 0.2]).unwrap(),
            )));
            newest.push(i);
        }
    }
    (fs, v, newest)
}

/// The window tests' problem: [`linear_stream`]`(40, 9)`, a window of 7 steps, and the batch
/// solution of all its factors.
pub struct WindowProblem {
    pub n: usize,
    pub window: usize,
    pub factors: Vec<Box<dyn Factor>>,
    pub initial: Values,
    /// Per factor, the newest step it needs.
    pub newest: Vec<usize>,
    pub batch: Values,
}

impl WindowProblem {
    pub fn new() -> Self {
        let n = 40;
        let (factors, initial, newest) = linear_stream(n, 9);
        let batch = batch_solution(&factors, &initial);
        Self {
            n,
            window: 7,
            factors,
            initial,
            newest,
            batch,
        }
    }

    /// The factors whose newest step is `i`, in order.
    pub fn arriving(&self, i: usize) -> Vec<Box<dyn Factor>> {
        self.factors
            .iter()
            .zip(&self.newest)
            .filter(|(_, &t)| t == i)
            .map(|(f, _)| f.clone())
            .collect()
    }
}

/// The Gauss-Newton solution of all `factors` from `initial` (the batch reference of the
/// window tests).
pub fn batch_solution(factors: &[Box<dyn Factor>], initial: &Values) -> Values {
    let mut graph = FactorGraph::new();
    for f in factors {
        graph.add(f.clone()).unwrap();
    }
    let mut batch = initial.clone();
    fg_solvers::build_solver("gauss-newton", &serde_json::json!({}))
        .unwrap()
        .optimize(&graph, &mut batch)
        .unwrap();
    batch
}

/// Dense whitened Jacobian and residual of the graph, columns in `keys` order.
pub fn dense_system(g: &FactorGraph, v: &Values, keys: &[Key]) -> (DMatrix<f64>, DMatrix<f64>) {
    let dims: Vec<usize> = keys.iter().map(|&k| v.value(k).unwrap().dim()).collect();
    let offs: Vec<usize> = dims
        .iter()
        .scan(0, |s, d| {
            let o = *s;
            *s += d;
            Some(o)
        })
        .collect();
    let n: usize = dims.iter().sum();
    let m: usize = g.iter().map(|(_, f)| f.dim()).sum();
    let (mut jd, mut rd) = (DMatrix::zeros(m, n), DMatrix::zeros(m, 1));
    let mut row = 0;
    for (_, f) in g.iter() {
        let width: usize = f.keys().iter().map(|&k| v.value(k).unwrap().dim()).sum();
        let (mut r, mut j) = (vec![0.0; f.dim()], vec![0.0; f.dim() * width]);
        linearize(f, v, &mut r, &mut j).unwrap();
        let mut col = 0;
        for &key in f.keys() {
            let i = keys.iter().position(|&k| k == key).unwrap();
            for c in 0..dims[i] {
                for rr in 0..f.dim() {
                    jd[(row + rr, offs[i] + c)] = j[(col + c) * f.dim() + rr];
                }
            }
            col += dims[i];
        }
        for rr in 0..f.dim() {
            rd[(row + rr, 0)] = r[rr];
        }
        row += f.dim();
    }
    (jd, rd)
}
