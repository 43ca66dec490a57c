//! `fgrcl solve --input FILE [--solver NAME] [--chart se3|so3xr3] [--json] [--output FILE.g2o]`:
//! loads a pose graph, fixes the gauge with a prior on the first pose unless the file has
//! priors, optimises, prints the report and writes the result.

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

use fg_core::{FactorGraph, Key, NoiseModel, PoseChart, Value, Values};
use fg_factors::io::{read_pose_graph, write_g2o, ReadOptions, Toro3Info};
use fg_factors::prior::{PriorPose2, PriorPose3};
use serde_json::json;

use crate::EXIT_BAD_INPUT;

/// Arguments of `fgrcl solve`.
#[derive(clap::Args, Debug)]
pub struct SolveArgs {
    /// g2o or TORO pose-graph file.
    #[arg(long)]
    pub input: PathBuf,
    /// Registered solver name.
    #[arg(long, default_value = "levenberg-marquardt")]
    pub solver: String,
    /// Residual chart of between and prior factors: se3 (full log, GTSAM's) or so3xr3.
    #[arg(long, default_value = "se3")]
    pub chart: PoseChart,
    /// Solver settings as JSON, e.g. '{"max_iterations": 50}'.
    #[arg(long, default_value = "{}")]
    pub settings: String,
    /// Information order of TORO EDGE3 lines: pose (TORO's) or gtsam (rotation first).
    #[arg(long, default_value = "pose", value_parser = super::by_name::<Toro3Info>)]
    pub toro3_info: Toro3Info,
    #[arg(long)]
    pub json: bool,
    /// Write the optimised graph as g2o.
    #[arg(long)]
    pub output: Option<PathBuf>,
}

fn bad(msg: impl std::fmt::Display) -> ExitCode {
    eprintln!("error: {msg}");
    ExitCode::from(EXIT_BAD_INPUT)
}

/// Adds GTSAM's example gauge prior on the smallest key: σ = 1e-3 rad, 1e-2 m (3-D) or
/// (1e-3 m, 1e-3 m, 1e-4 rad) (2-D). Returns the key.
pub fn add_gauge_prior(graph: &mut FactorGraph, values: &Values, chart: PoseChart) -> Option<Key> {
    let k = values.keys().min()?;
    let f: Box<dyn fg_core::Factor> = match values.value(k).ok()? {
        Value::Pose3(p) => Box::new(PriorPose3 {
            keys: [k],
            model: fg_factors::prior::Prior { z: *p, chart },
            noise: NoiseModel::diagonal(&[1e-3, 1e-3, 1e-3, 1e-2, 1e-2, 1e-2]).ok()?,
            robust: None,
            weight: 1.0,
        }),
        Value::Pose2(p) => Box::new(PriorPose2 {
            keys: [k],
            model: fg_factors::prior::Prior { z: *p, chart },
            noise: NoiseModel::diagonal(&[1e-3, 1e-3, 1e-4]).ok()?,
            robust: None,
            weight: 1.0,
        }),
        _ => return None,
    };
    graph.add(f).ok()?;
    Some(k)
}

pub fn run(a: &SolveArgs) -> ExitCode {
    let (chart, toro3_info) = (a.chart, a.toro3_info);
    let settings: serde_json::Value = match fg_core::text::parse_json(&a.settings) {
        Ok(v) => v,
        Err(e) => return bad(format!("--settings: not JSON: {e}")),
    };
    let mut solver = match fg_solvers::build_solver(&a.solver, &settings) {
        Ok(s) => s,
        Err(e) => {
            let fields = fg_solvers::solver_plugin(&a.solver)
                .map(|p| {
                    (p.config_fields)()
                        .iter()
                        .map(|f| format!("{} ({}, default {})", f.name, f.ty, f.default))
                        .collect::<Vec<_>>()
                        .join(", ")
                })
                .unwrap_or_default();
            let valid = match fields.is_empty() {
                true => String::new(),
                false => format!("; the settings of `{}`: {fields}", a.solver),
            };
            return bad(format!("--solver {} --settings: {e}{valid}", a.solver));
        }
    };
    let t = Instant::now();
    let pg = match read_pose_graph(Path::new(&a.input), &ReadOptions { chart, toro3_info }) {
        Ok(p) => p,
        Err(e) => return bad(e),
    };
    let load_seconds = t.elapsed().as_secs_f64();
    let (mut graph, mut values, summary) = (pg.graph, pg.values, pg.summary);
    let gauge = if summary.priors == 0 {
        add_gauge_prior(&mut graph, &values, chart)
    } else {
        None
    };
    let report = match solver.optimize(&graph, &mut values) {
        Ok(r) => r,
        Err(e) => {
            eprintln!("error: {}: {e}", a.input.display());
            return ExitCode::from(crate::EXIT_CHECK_FAILED);
        }
    };
    if let Some(out) = &a.output {
        if let Err(e) = write_g2o(out, &graph, &values) {
            return bad(e);
        }
    }
    if a.json {
        let mut j = serde_json::to_value(&report).unwrap_or_default();
        j["input"] = json!(a.input.display().to_string());
        j["load_seconds"] = json!(load_seconds);
        j["summary"] = serde_json::to_value(&summary).unwrap_or_default();
        j["gauge_prior"] = json!(gauge.map(|k| k.to_string()));
        j["chart"] = json!(a.chart);
        println!("{}", serde_json::to_string_pretty(&j).unwrap_or_default());
    } else {
        println!(
            "{}: {} poses, {} between, {} priors, {} ranges (loaded in {:.3} s){}",
            a.input.display(),
            values.len(),
            summary.between,
            summary.priors,
            summary.ranges,
            load_seconds,
            gauge
                .map(|k| format!("; gauge prior added on {k}"))
                .unwrap_or_default()
        );
        for n in &summary.notes {
            println!("note: {n}");
        }
        println!("{report}");
    }
    ExitCode::SUCCESS
}
