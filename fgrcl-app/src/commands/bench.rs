//! `fgrcl bench-window --input multirobot_N{N}_K{K}.g2o [--window 10]`: replays a team problem
//! step by step through the fixed-lag smoother (one step adds every robot's pose, odometry and
//! ranges, marginalises the oldest step and re-solves) and prints the per-step time. New poses
//! start at the window's estimate of the previous pose composed with the odometry.

use std::path::PathBuf;
use std::process::ExitCode;

use fg_factors::io::{read_pose_graph, ReadOptions};
use fg_solvers::window::split_by_step;
use fg_solvers::FixedLagSmoother;
use serde_json::json;

use crate::EXIT_BAD_INPUT;

#[derive(clap::Args, Debug)]
pub struct BenchWindowArgs {
    /// A synthetic team problem (`multirobot_N{N}_K{K}.g2o`: pose id = robot * K + step).
    #[arg(long)]
    pub input: PathBuf,
    /// Window length in steps.
    #[arg(long, default_value_t = 10)]
    pub window: usize,
    /// Steps per robot (default: read from the file name `..._K{K}`).
    #[arg(long)]
    pub steps: Option<u64>,
    #[arg(long, default_value = "gauss-newton")]
    pub solver: String,
    /// Solver settings as JSON.
    #[arg(long, default_value = "{}")]
    pub settings: String,
    /// Drop leaving variables instead of marginalising them.
    #[arg(long)]
    pub no_marginalize: bool,
    /// Repeat the replay this many times (times are pooled).
    #[arg(long, default_value_t = 3)]
    pub repeats: usize,
    #[arg(long)]
    pub json: bool,
}

fn steps_from_name(p: &std::path::Path) -> Option<u64> {
    let s = p.file_stem()?.to_str()?;
    s.rsplit('_')
        .find_map(|t| t.strip_prefix('K'))
        .and_then(|k| k.parse().ok())
}

/// Percentile (nearest rank) of sorted data.
pub fn percentile(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let i = ((q * sorted.len() as f64).ceil() as usize).clamp(1, sorted.len()) - 1;
    sorted[i]
}

pub fn run(a: &BenchWindowArgs) -> ExitCode {
    let bad = |m: String| {
        eprintln!("error: {m}");
        ExitCode::from(EXIT_BAD_INPUT)
    };
    let Some(k_steps) = a.steps.or_else(|| steps_from_name(&a.input)) else {
        return bad(format!(
            "{}: cannot tell the steps per robot; pass --steps",
            a.input.display()
        ));
    };
    if a.window == 0 {
        return bad("--window must be at least 1".into());
    }
    let settings: serde_json::Value = match serde_json::from_str(&a.settings) {
        Ok(v) => v,
        Err(e) => return bad(format!("--settings: {e}")),
    };
    let pg = match read_pose_graph(&a.input, &ReadOptions::default()) {
        Ok(p) => p,
        Err(e) => return bad(e.to_string()),
    };
    let steps = split_by_step(&pg.graph, &pg.values, k_steps);
    let mut times = Vec::new();
    // Steps after the window is full (every one marginalises; the pattern repeats).
    let mut steady = Vec::new();
    let mut iterations = 0;
    let mut phases = fg_solvers::report::PhaseTimes::default();
    for _ in 0..a.repeats.max(1) {
        let solver = match fg_solvers::build_solver(&a.solver, &settings) {
            Ok(s) => s,
            Err(e) => return bad(format!("--solver {}: {e}", a.solver)),
        };
        let mut sm = FixedLagSmoother::new(solver, a.window, !a.no_marginalize);
        for (i, step) in steps.iter().enumerate() {
            let (vals, fs) = (step.predicted_values(&sm.values), step.factors());
            match sm.update(vals, fs) {
                Ok(r) => {
                    times.push(r.seconds);
                    if i >= a.window {
                        steady.push(r.seconds);
                    }
                    iterations += r.solve.iterations;
                    let t = &r.solve.times;
                    phases.structure += t.structure;
                    phases.symbolic += t.symbolic;
                    phases.linearize += t.linearize;
                    phases.factorize += t.factorize;
                    phases.solve += t.solve;
                    phases.evaluate += t.evaluate;
                }
                Err(e) => {
                    eprintln!("error: step {}: {e}", times.len());
                    return ExitCode::from(crate::EXIT_CHECK_FAILED);
                }
            }
        }
    }
    let n = times.len();
    let total: f64 = times.iter().sum();
    let mut sorted = times.clone();
    sorted.sort_by(f64::total_cmp);
    let ms = |x: f64| x * 1e3;
    steady.sort_by(f64::total_cmp);
    let out = json!({
        "input": a.input.display().to_string(),
        "window": a.window,
        "solver": a.solver,
        "marginalize": !a.no_marginalize,
        "steps": n,
        "median_ms": ms(percentile(&sorted, 0.5)),
        "p99_ms": ms(percentile(&sorted, 0.99)),
        "max_ms": ms(*sorted.last().unwrap_or(&f64::NAN)),
        "mean_ms": ms(total / n as f64),
        "iterations_per_step": iterations as f64 / n as f64,
        "steady_steps": steady.len(),
        "steady_median_ms": ms(percentile(&steady, 0.5)),
        "steady_p99_ms": ms(percentile(&steady, 0.99)),
        "mean_phase_ms": {
            "structure": ms(phases.structure / n as f64),
            "symbolic": ms(phases.symbolic / n as f64),
            "linearize": ms(phases.linearize / n as f64),
            "factorize": ms(phases.factorize / n as f64),
            "solve": ms(phases.solve / n as f64),
            "evaluate": ms(phases.evaluate / n as f64),
        },
    });
    if a.json {
        println!("{}", serde_json::to_string_pretty(&out).unwrap_or_default());
    } else {
        println!(
            "{}: window {} steps, {} updates: median {:.3} ms, p99 {:.3} ms, max {:.3} ms, mean {:.3} ms, {:.2} iterations per step; window full: median {:.3} ms, p99 {:.3} ms",
            a.input.display(),
            a.window,
            n,
            out["median_ms"].as_f64().unwrap_or(f64::NAN),
            out["p99_ms"].as_f64().unwrap_or(f64::NAN),
            out["max_ms"].as_f64().unwrap_or(f64::NAN),
            out["mean_ms"].as_f64().unwrap_or(f64::NAN),
            out["iterations_per_step"].as_f64().unwrap_or(f64::NAN),
            out["steady_median_ms"].as_f64().unwrap_or(f64::NAN),
            out["steady_p99_ms"].as_f64().unwrap_or(f64::NAN)
        );
    }
    ExitCode::SUCCESS
}
