//! `fgrcl bench-window --input multirobot_N{N}_K{K}.g2o [--window 10] [--smoother batch|incremental]`:
//! replays a team problem step by step through a fixed-lag smoother (one step adds every
//! robot's pose, odometry and ranges, marginalises the oldest step and re-solves) and prints
//! the per-step time. New poses start at the window's estimate of the previous pose composed
//! with the odometry. With `--ground-truth` it also prints the position RMSE of the newest
//! poses right after their update (filtering) and of every pose at its last update in the
//! window (smoothed over the lag).

use std::path::PathBuf;
use std::process::ExitCode;

use fg_core::{Key, Pose3, Values};
use fg_factors::io::{read_pose_graph, ReadOptions};
use fg_factors::linearized_prior::PriorJacobian;
use fg_solvers::window::split_by_step;
use fg_solvers::{FixedLagSmoother, IncrementalSettings, IncrementalSmoother, Smoother};
use serde_json::json;

use crate::config::SmootherKind;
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
    /// `batch` (re-solve the window with `--solver`) or `incremental` (keep it factorised,
    /// relinearise what moved; `--settings` are then the incremental smoother's).
    #[arg(long, value_enum, default_value = "batch")]
    pub smoother: SmootherKind,
    #[arg(long, default_value = "gauss-newton")]
    pub solver: String,
    /// Ground-truth poses (`multirobot_..._gt.g2o`) for the estimate's RMSE.
    #[arg(long)]
    pub ground_truth: Option<PathBuf>,
    /// Solver (or incremental smoother) settings as JSON.
    #[arg(long, default_value = "{}")]
    pub settings: String,
    /// The marginal priors' Jacobian: `transported` or `exact` (see `back_end.prior_jacobian`).
    #[arg(long, default_value = "transported", value_parser = super::by_name::<PriorJacobian>)]
    pub prior_jacobian: PriorJacobian,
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

/// Replays of the whole problem one command may ask for.
const MAX_REPEATS: usize = 1000;

/// A failed bench: bad input (exit 2) or a step that did not solve (exit 1).
enum Failure {
    Input(String),
    Step(String),
}

impl From<String> for Failure {
    fn from(m: String) -> Self {
        Failure::Input(m)
    }
}

pub fn run(a: &BenchWindowArgs) -> ExitCode {
    match bench(a) {
        Ok(()) => ExitCode::SUCCESS,
        Err(Failure::Input(m)) => {
            eprintln!("error: {m}");
            ExitCode::from(EXIT_BAD_INPUT)
        }
        Err(Failure::Step(m)) => {
            eprintln!("error: {m}");
            ExitCode::from(crate::EXIT_CHECK_FAILED)
        }
    }
}

/// The arguments checked and the problem read.
struct Problem {
    k_steps: u64,
    settings: serde_json::Value,
    graph: fg_factors::io::PoseGraph,
    truth: Option<Values>,
}

fn problem(a: &BenchWindowArgs) -> Result<Problem, String> {
    let k_steps = a
        .steps
        .or_else(|| steps_from_name(&a.input))
        .ok_or_else(|| {
            format!(
                "{}: cannot tell the steps per robot; pass --steps",
                a.input.display()
            )
        })?;
    if k_steps == 0 {
        return Err("--steps must be at least 1".into());
    }
    if a.window == 0 {
        return Err("--window must be at least 1".into());
    }
    if a.repeats > MAX_REPEATS {
        return Err(format!(
            "--repeats: at most {MAX_REPEATS} (each repeat replays the whole problem), got {}",
            a.repeats
        ));
    }
    let settings =
        fg_core::text::parse_json(&a.settings).map_err(|e| format!("--settings: {e}"))?;
    let graph = read_pose_graph(&a.input, &ReadOptions::default()).map_err(|e| e.to_string())?;
    let truth = a
        .ground_truth
        .as_deref()
        .map(read_ground_truth)
        .transpose()?;
    Ok(Problem {
        k_steps,
        settings,
        graph,
        truth,
    })
}

/// A new smoother of the kind and settings asked for.
fn smoother(a: &BenchWindowArgs, p: &Problem) -> Result<Box<dyn Smoother>, String> {
    if a.smoother == SmootherKind::Batch {
        let solver = fg_solvers::build_solver(&a.solver, &p.settings)
            .map_err(|e| format!("--solver {}: {e}", a.solver))?;
        let mut w = FixedLagSmoother::new(solver, a.window, !a.no_marginalize);
        w.prior_jacobian = a.prior_jacobian;
        return Ok(Box::new(w));
    }
    if a.no_marginalize {
        return Err("--no-marginalize is for the batch smoother".into());
    }
    let st: IncrementalSettings = serde_json::from_value(p.settings.clone())
        .map_err(|e| format!("--settings (incremental smoother): {e}"))?;
    let st = IncrementalSettings {
        prior_jacobian: a.prior_jacobian,
        ..st
    };
    IncrementalSmoother::new(st, a.window)
        .map(|s| Box::new(s) as Box<dyn Smoother>)
        .map_err(|e| format!("--settings: {e}"))
}

/// What the replays measured.
#[derive(Default)]
struct Tally {
    times: Vec<f64>,
    /// Steps after the window is full (every one marginalises; the pattern repeats).
    steady: Vec<f64>,
    iterations: usize,
    relinearized: usize,
    refactored: usize,
    phases: fg_solvers::report::PhaseTimes,
    /// The newest poses right after their update, and every pose at its last update.
    filtered: Vec<(Key, Pose3)>,
    smoothed: Values,
}

impl Tally {
    fn add(&mut self, r: &fg_solvers::UpdateSummary, steady: bool) {
        self.iterations += r.iterations;
        self.phases += &r.times;
        self.relinearized += r.relinearized;
        self.refactored += r.refactored;
        self.times.push(r.seconds);
        if steady {
            self.steady.push(r.seconds);
        }
    }

    fn summary(mut self, a: &BenchWindowArgs, truth: Option<&Values>) -> serde_json::Value {
        let n = self.times.len();
        let total: f64 = self.times.iter().sum();
        self.times.sort_by(f64::total_cmp);
        self.steady.sort_by(f64::total_cmp);
        let (sorted, steady, p) = (&self.times, &self.steady, &self.phases);
        let ms = |x: f64| x * 1e3;
        let mut out = json!({
            "input": a.input.display().to_string(),
            "window": a.window,
            "solver": a.solver,
            "marginalize": !a.no_marginalize,
            "steps": n,
            "median_ms": ms(percentile(sorted, 0.5)),
            "p99_ms": ms(percentile(sorted, 0.99)),
            "max_ms": ms(*sorted.last().unwrap_or(&f64::NAN)),
            "mean_ms": ms(total / n as f64),
            "smoother": a.smoother,
            "iterations_per_step": self.iterations as f64 / n as f64,
            "relinearized_per_step": self.relinearized as f64 / n as f64,
            "refactored_blocks_per_step": self.refactored as f64 / n as f64,
            "steady_steps": steady.len(),
            "steady_median_ms": ms(percentile(steady, 0.5)),
            "steady_p99_ms": ms(percentile(steady, 0.99)),
            "mean_phase_ms": {
                "structure": ms(p.structure / n as f64),
                "symbolic": ms(p.symbolic / n as f64),
                "linearize": ms(p.linearize / n as f64),
                "factorize": ms(p.factorize / n as f64),
                "solve": ms(p.solve / n as f64),
                "evaluate": ms(p.evaluate / n as f64),
            },
        });
        if let Some(t) = truth {
            let sm = &self.smoothed;
            let smoothed: Vec<(Key, Pose3)> = sm
                .iter()
                .filter_map(|(k, _)| sm.get::<Pose3>(k).ok().map(|p| (k, *p)))
                .collect();
            out["filtered_rmse_m"] = json!(position_rmse(&self.filtered, t));
            out["smoothed_rmse_m"] = json!(position_rmse(&smoothed, t));
        }
        out
    }
}

fn bench(a: &BenchWindowArgs) -> Result<(), Failure> {
    let p = problem(a)?;
    let mut steps = split_by_step(&p.graph.graph, &p.graph.values, p.k_steps);
    // A trimmed file (the first steps of a problem) ends early.
    let used = steps
        .iter()
        .rposition(|s| !s.values.is_empty())
        .map_or(0, |i| i + 1);
    steps.truncate(used);
    let mut tally = Tally::default();
    for rep in 0..a.repeats.max(1) {
        let mut sm = smoother(a, &p)?;
        for (i, step) in steps.iter().enumerate() {
            let (vals, fs) = (step.predicted_values(sm.values()), step.factors());
            let new_keys: Vec<Key> = vals.iter().map(|(k, _)| *k).collect();
            let r = sm
                .update(vals, fs)
                .map_err(|e| Failure::Step(format!("step {i}: {e}")))?;
            tally.add(&r, i >= a.window);
            if rep == 0 && p.truth.is_some() {
                for k in &new_keys {
                    if let Ok(x) = sm.values().get::<Pose3>(*k) {
                        tally.filtered.push((*k, *x));
                    }
                }
                for (k, v) in sm.values().iter() {
                    tally.smoothed.set_value(k, v.clone());
                }
            }
        }
    }
    let out = tally.summary(a, p.truth.as_ref());
    if a.json {
        println!("{}", serde_json::to_string_pretty(&out).unwrap_or_default());
        return Ok(());
    }
    let f = |k: &str| out[k].as_f64().unwrap_or(f64::NAN);
    println!(
        "{}: window {} steps, {} updates: median {:.3} ms, p99 {:.3} ms, max {:.3} ms, mean {:.3} ms, {:.2} iterations per step; window full: median {:.3} ms, p99 {:.3} ms",
        a.input.display(),
        a.window,
        out["steps"],
        f("median_ms"),
        f("p99_ms"),
        f("max_ms"),
        f("mean_ms"),
        f("iterations_per_step"),
        f("steady_median_ms"),
        f("steady_p99_ms")
    );
    if p.truth.is_some() {
        println!(
            "position RMSE against the ground truth: newest poses {:.4} m, at the end of the lag {:.4} m",
            f("filtered_rmse_m"),
            f("smoothed_rmse_m")
        );
    }
    Ok(())
}

/// The `VERTEX_SE3:QUAT` poses of a ground-truth file.
fn read_ground_truth(p: &std::path::Path) -> Result<Values, String> {
    let text = std::fs::read_to_string(p).map_err(|e| format!("{}: {e}", p.display()))?;
    let mut out = Values::new();
    for (no, line) in text.lines().enumerate() {
        let t: Vec<&str> = line.split_whitespace().collect();
        if t.first() != Some(&"VERTEX_SE3:QUAT") {
            continue;
        }
        let at = |what: &str| format!("{}:{}: {what}", p.display(), no + 1);
        if t.len() != 9 {
            return Err(at(&format!(
                "expected 8 fields after the tag, found {}",
                t.len() - 1
            )));
        }
        let id: u64 = t[1]
            .parse()
            .map_err(|_| at(&format!("bad id {:?}", t[1])))?;
        let mut x = [0.0; 7];
        for (i, v) in x.iter_mut().enumerate() {
            *v = t[2 + i]
                .parse()
                .map_err(|_| at(&format!("bad number {:?}", t[2 + i])))?;
        }
        let rot = fg_core::Rot3::from_quaternion(x[6], x[3], x[4], x[5])
            .ok_or_else(|| at("zero quaternion"))?;
        let key = Key::plain(id).map_err(|e| at(&e.to_string()))?;
        out.set(
            key,
            Pose3::new(rot, nalgebra::Vector3::new(x[0], x[1], x[2])),
        );
    }
    if out.is_empty() {
        return Err(format!("{}: no VERTEX_SE3:QUAT lines", p.display()));
    }
    Ok(out)
}

/// RMSE of the translations against `truth` (poses it lacks are skipped).
fn position_rmse(est: &[(Key, Pose3)], truth: &Values) -> f64 {
    let (mut s, mut n) = (0.0, 0);
    for (k, p) in est {
        if let Ok(t) = truth.get::<Pose3>(*k) {
            s += (p.t - t.t).norm_squared();
            n += 1;
        }
    }
    (s / n.max(1) as f64).sqrt()
}
