//! One problem's Gauss-Newton iterations or window steps, with the shipped (typed) factors or
//! the hand-written ones they replaced, for instruction counts under callgrind
//! (`bench/container_cost.sh` runs it and prints the counts side by side).
//!
//! `container_cost <typed|handwritten> <gn|window> <problem> <repeats>`; `--bench` (what
//! `cargo bench` passes) does nothing.

mod handwritten;

use std::path::PathBuf;
use std::process::ExitCode;

use fg_factors::io::{read_pose_graph, ReadOptions};
use fg_solvers::linear::Factorization;
use fg_solvers::report::PhaseTimes;
use fg_solvers::system::{Damping, LinearSystem};
use fg_solvers::window::split_by_step;
use fg_solvers::{build_solver, FixedLagSmoother, Smoother};

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    if args.first().is_none_or(|a| a == "--bench") {
        return ExitCode::SUCCESS;
    }
    let [which, what, name, repeats] = args.as_slice() else {
        eprintln!("usage: container_cost <typed|handwritten> <gn|window> <problem> <repeats>");
        return ExitCode::from(2);
    };
    let Ok(repeats) = repeats.parse::<usize>() else {
        eprintln!("repeats: expected a count, got {repeats}");
        return ExitCode::from(2);
    };
    let dir = std::env::var_os("FG_PROBLEMS")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../data/problems"));
    let path = dir.join(format!("{name}.g2o"));
    let pg = match read_pose_graph(&path, &ReadOptions::default()) {
        Ok(pg) => pg,
        Err(e) => {
            eprintln!("{e}");
            return ExitCode::from(2);
        }
    };
    let Some(g) = handwritten::rebuilt_graph(&pg.graph, which == "handwritten") else {
        eprintln!("{name}: a factor could not be rebuilt");
        return ExitCode::from(1);
    };
    let v = pg.values;
    match what.as_str() {
        "gn" => {
            let Ok(mut sys) = LinearSystem::new(
                &g,
                &v,
                None,
                Factorization::Auto,
                &mut PhaseTimes::default(),
            ) else {
                return ExitCode::from(1);
            };
            let mut delta = vec![0.0; sys.structure.n_scalar()];
            for _ in 0..repeats {
                if sys.linearize(&g, &v).is_err()
                    || sys.factorize(0.0, Damping::Isotropic, 0.0, 0.0).is_err()
                {
                    return ExitCode::from(1);
                }
                sys.solve_step(&mut delta);
            }
        }
        _ => {
            let steps = split_by_step(&g, &v, 200);
            let Ok(solver) = build_solver("gauss-newton", &serde_json::json!({})) else {
                return ExitCode::from(1);
            };
            let mut sm = FixedLagSmoother::new(solver, 10, true);
            for st in steps.iter().take(repeats) {
                if sm
                    .update(st.predicted_values(&sm.values), st.factors())
                    .is_err()
                {
                    return ExitCode::from(1);
                }
            }
        }
    }
    ExitCode::SUCCESS
}
