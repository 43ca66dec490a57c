// Side-by-side driver for factrs 0.3.0 (not part of the project; see bench/compare_rust_peers.sh).
use std::io::Write;
use std::time::Instant;

use factrs::core::{GaussianNoise, LevenMarquardt, PriorResidual, SE2, SE3, SO3};
use factrs::linalg::{Matrix3, Matrix6, Vector3};
use factrs::optimizers::LevenParams;
use factrs::traits::Optimizer;
use factrs::{assign_symbols, fac};

assign_symbols!(X: SE2, SE3);

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let (input, output) = (&args[1], &args[2]);
    let (mut graph, init) = factrs::utils::load_g20(input);
    // Priors (factrs's loader skips them).
    for line in std::fs::read_to_string(input).unwrap().lines() {
        let t: Vec<&str> = line.split_whitespace().collect();
        if t.first() == Some(&"PRIOR_SE3:QUAT") {
            let f: Vec<f64> = t[2..].iter().map(|x| x.parse().unwrap()).collect();
            let m = &f[7..28];
            let up = |i: usize, j: usize| {
                let (i, j) = if i <= j { (i, j) } else { (j, i) };
                m[i * 6 - i * (i + 1) / 2 + j]
            };
            let p = [3, 4, 5, 0, 1, 2];
            let inf = Matrix6::from_fn(|i, j| up(p[i], p[j]));
            let pose = SE3::from_rot_trans(SO3::from_xyzw(f[3], f[4], f[5], f[6]), Vector3::new(f[0], f[1], f[2]));
            let id: u32 = t[1].parse().unwrap();
            graph.add_factor(fac![PriorResidual::new(pose), X(id), GaussianNoise::from_matrix_inf(inf.as_view()).unwrap()]);
        } else if t.first() == Some(&"PRIOR_SE2") {
            let f: Vec<f64> = t[2..].iter().map(|x| x.parse().unwrap()).collect();
            let m = &f[3..9];
            let inf = Matrix3::new(m[0], m[1], m[2], m[1], m[3], m[4], m[2], m[4], m[5]);
            let id: u32 = t[1].parse().unwrap();
            graph.add_factor(fac![PriorResidual::new(SE2::new(f[2], f[0], f[1])), X(id), GaussianNoise::from_matrix_inf(inf.as_view()).unwrap()]);
        }
    }
    let mut params = LevenParams::default();
    params.base.max_iterations = 200;
    params.base.error_tol_relative = 1e-5;
    params.base.error_tol_absolute = 1e-5;
    let mut opt = LevenMarquardt::new(params, graph);
    let t = Instant::now();
    let res = opt.optimize(init);
    let secs = t.elapsed().as_secs_f64();
    let values = match res {
        Ok(v) => v,
        Err(e) => {
            eprintln!("factrs did not converge: {e:?}");
            std::process::exit(3)
        }
    };
    let mut out = std::fs::File::create(output).unwrap();
    for line in std::fs::read_to_string(input).unwrap().lines() {
        let t: Vec<&str> = line.split_whitespace().collect();
        match t.first() {
            Some(&"VERTEX_SE3:QUAT") => {
                let id: u32 = t[1].parse().unwrap();
                let v: &SE3 = values.get(X(id)).unwrap();
                let (r, x) = (v.rot(), v.xyz());
                writeln!(out, "VERTEX_SE3:QUAT {id} {:?} {:?} {:?} {:?} {:?} {:?} {:?}", x[0], x[1], x[2], r.x(), r.y(), r.z(), r.w()).unwrap();
            }
            Some(&"VERTEX_SE2") => {
                let id: u32 = t[1].parse().unwrap();
                let v: &SE2 = values.get(X(id)).unwrap();
                writeln!(out, "VERTEX_SE2 {id} {:?} {:?} {:?}", v.x(), v.y(), v.theta()).unwrap();
            }
            _ => writeln!(out, "{line}").unwrap(),
        }
    }
    println!("{{\"library\": \"factrs 0.3.0 LM\", \"seconds\": {secs}}}");
}
