// Side-by-side driver for apex-solver 1.5.0 (not part of the project; see
// bench/compare_rust_peers.sh): reads a g2o file with PRIOR_SE3:QUAT lines, solves with apex's
// LM weighted by the files' information matrices (g2o order (t, r) = apex's residual order),
// writes the input back with the solved vertices so fgrcl evaluates the cost.
use std::collections::BTreeMap;
use std::io::Write;
use std::time::Instant;

use apex_manifolds::se2::SE2;
use apex_manifolds::se3::SE3;
use apex_solver::core::loss_functions::L2Loss;
use apex_solver::core::problem::Problem;
use apex_solver::factors::pose::{BetweenFactor, PriorFactor};
use apex_solver::linalg::JacobianMode;
use apex_solver::optimizer::levenberg_marquardt::{LevenbergMarquardt, LevenbergMarquardtConfig};
use apex_solver::{ManifoldType, NoiseModel};
use nalgebra::{dvector, DMatrix, Quaternion, Vector3};

fn info(v: &[f64]) -> DMatrix<f64> {
    let mut m = DMatrix::zeros(6, 6);
    let mut k = 0;
    for i in 0..6 {
        for j in i..6 {
            m[(i, j)] = v[k];
            m[(j, i)] = v[k];
            k += 1;
        }
    }
    m
}

fn info3(v: &[f64]) -> DMatrix<f64> {
    DMatrix::from_row_slice(3, 3, &[v[0], v[1], v[2], v[1], v[3], v[4], v[2], v[4], v[5]])
}

fn pose(f: &[f64]) -> SE3 {
    SE3::from_translation_quaternion(Vector3::new(f[0], f[1], f[2]), Quaternion::new(f[6], f[3], f[4], f[5]))
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let (input, output) = (&args[1], &args[2]);
    let text = std::fs::read_to_string(input).unwrap();
    let mut problem = Problem::new(JacobianMode::Sparse);
    let mut keys = BTreeMap::new();
    let num = |t: &[&str]| -> Vec<f64> { t.iter().map(|x| x.parse().unwrap()).collect() };
    for line in text.lines() {
        let t: Vec<&str> = line.split_whitespace().collect();
        if t.first() == Some(&"VERTEX_SE3:QUAT") {
            let f = num(&t[2..9]);
            let q = Quaternion::new(f[6], f[3], f[4], f[5]).normalize();
            let k = problem.add_variable(ManifoldType::SE3, dvector![f[0], f[1], f[2], q.w, q.i, q.j, q.k]);
            keys.insert(t[1].parse::<usize>().unwrap(), k);
        } else if t.first() == Some(&"VERTEX_SE2") {
            let f = num(&t[2..5]);
            let k = problem.add_variable(ManifoldType::SE2, dvector![f[0], f[1], f[2]]);
            keys.insert(t[1].parse::<usize>().unwrap(), k);
        }
    }
    for line in text.lines() {
        let t: Vec<&str> = line.split_whitespace().collect();
        match t.first() {
            Some(&"EDGE_SE3:QUAT") => {
                let f = num(&t[3..]);
                let (a, b) = (keys[&t[1].parse::<usize>().unwrap()], keys[&t[2].parse::<usize>().unwrap()]);
                let noise = NoiseModel::from_information(info(&f[7..28])).unwrap();
                problem.add_residual_block_with_noise(&[a, b], Box::new(BetweenFactor::new(pose(&f))), Some(Box::new(L2Loss)), noise);
            }
            Some(&"PRIOR_SE3:QUAT") => {
                let f = num(&t[2..]);
                let a = keys[&t[1].parse::<usize>().unwrap()];
                let noise = NoiseModel::from_information(info(&f[7..28])).unwrap();
                problem.add_residual_block_with_noise(&[a], Box::new(PriorFactor::new(pose(&f))), Some(Box::new(L2Loss)), noise);
            }
            Some(&"EDGE_SE2") => {
                let f = num(&t[3..]);
                let (a, b) = (keys[&t[1].parse::<usize>().unwrap()], keys[&t[2].parse::<usize>().unwrap()]);
                let noise = NoiseModel::from_information(info3(&f[3..9])).unwrap();
                let z = SE2::from_xy_angle(f[0], f[1], f[2]);
                problem.add_residual_block_with_noise(&[a, b], Box::new(BetweenFactor::new(z)), Some(Box::new(L2Loss)), noise);
            }
            Some(&"PRIOR_SE2") => {
                let f = num(&t[2..]);
                let a = keys[&t[1].parse::<usize>().unwrap()];
                let noise = NoiseModel::from_information(info3(&f[3..9])).unwrap();
                let z = SE2::from_xy_angle(f[0], f[1], f[2]);
                problem.add_residual_block_with_noise(&[a], Box::new(PriorFactor::new(z)), Some(Box::new(L2Loss)), noise);
            }
            _ => {}
        }
    }
    let iters: usize = args.get(3).map_or(200, |s| s.parse().unwrap());
    // apex's own presets: the 2-D pose-graph one (scalar damping) for SE(2) files.
    let base = if text.contains("VERTEX_SE2") {
        LevenbergMarquardtConfig::for_2d_pose_graph()
    } else {
        LevenbergMarquardtConfig::new()
    };
    let config = base
        .with_max_iterations(iters)
        .with_cost_tolerance(1e-5)
        .with_parameter_tolerance(1e-5)
        .with_gradient_tolerance(1e-10);
    let mut solver = LevenbergMarquardt::with_config(config);
    let t0 = Instant::now();
    let result = solver.optimize(&mut problem).expect("apex optimize");
    let secs = t0.elapsed().as_secs_f64();
    let mut out = std::io::BufWriter::new(std::fs::File::create(output).unwrap());
    for line in text.lines() {
        let t: Vec<&str> = line.split_whitespace().collect();
        if t.first() == Some(&"VERTEX_SE3:QUAT") {
            let v = result.parameters[keys[&t[1].parse::<usize>().unwrap()]].to_dvector();
            writeln!(out, "VERTEX_SE3:QUAT {} {} {} {} {} {} {} {}", t[1], v[0], v[1], v[2], v[4], v[5], v[6], v[3]).unwrap();
        } else if t.first() == Some(&"VERTEX_SE2") {
            let v = result.parameters[keys[&t[1].parse::<usize>().unwrap()]].to_dvector();
            writeln!(out, "VERTEX_SE2 {} {} {} {}", t[1], v[0], v[1], v[2]).unwrap();
        } else {
            writeln!(out, "{line}").unwrap();
        }
    }
    println!("{{\"library\": \"apex-solver 1.5.0\", \"seconds\": {secs}, \"iterations\": {}}}", result.iterations);
}
