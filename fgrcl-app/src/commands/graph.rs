//! `fgrcl graph --config FILE --out FILE.json`: the centralized batch problem of a configured
//! run, for an offline reference (`bench/offline_gtsam.py`): the keyframes every estimator
//! uses, every robot's odometry into each keyframe with its covariance, the UWB ranges at each
//! keyframe and the camera detections of team mates with their true identity, each with the
//! noise the online estimator gives it, the known start poses with their prior, and the ground
//! truth. False detections (clutter) are left out, or with `--false-detections nearest` each
//! becomes a detection of the team mate nearest to it in true bearing, flagged `false` (the
//! most plausible wrong identity: the outliers of the breakdown curve, `bench/breakdown_batch.py`).
//!
//! Conventions: poses `[x, y, θ]`; covariances as upper triangles `[xx, xy, xθ, yy, yθ, θθ]`
//! in the right-perturbation tangent; bearings in the observer's body frame (rad).

use std::path::PathBuf;
use std::process::ExitCode;

use clap::Args;
use serde::Serialize;
use serde_json::Value as Json;

use crate::config::{field, ConfigError};
use crate::estimator::frontend::FrontEnd;
use crate::team::message::upper;
use crate::EXIT_BAD_INPUT;

#[derive(Args, Debug, Clone)]
pub struct GraphArgs {
    #[command(flatten)]
    pub file: super::ConfigFile,
    /// The JSON file to write.
    #[arg(long)]
    pub out: PathBuf,
    /// The false detections: left out, or given to the team mate nearest in true bearing.
    #[arg(long, value_enum, default_value_t = FalseDetections::Omit)]
    pub false_detections: FalseDetections,
}

/// What the export makes of the false detections.
#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum FalseDetections {
    /// Left out (identities known: the offline reference).
    Omit,
    /// Each a detection of the team mate nearest to it in true bearing (an outlier).
    Nearest,
}

#[derive(Serialize)]
struct Odometry {
    robot: usize,
    /// Into keyframe `k` from `k − 1`.
    k: usize,
    z: [f64; 3],
    cov: [f64; 6],
}

#[derive(Serialize)]
struct Range {
    k: usize,
    a: usize,
    b: usize,
    range: f64,
}

#[derive(Serialize)]
struct Detection {
    k: usize,
    observer: usize,
    target: usize,
    bearing: f64,
    range: Option<f64>,
    /// A false detection given to the team mate nearest in true bearing.
    #[serde(rename = "false")]
    false_: bool,
}

#[derive(Serialize)]
struct Problem {
    format: &'static str,
    robots: usize,
    times: Vec<f64>,
    truth: Vec<Vec<[f64; 3]>>,
    start: Vec<[f64; 3]>,
    start_sigmas: [f64; 3],
    odometry: Vec<Odometry>,
    uwb_sigma: f64,
    ranges: Vec<Range>,
    /// `[bearing]` or `[range, bearing]`, as the detection kind's noise.
    detection_sigmas: Vec<f64>,
    /// The detection factors' robust kernel (`{"type": "cauchy", "k": 1.0}`), if any.
    detection_kernel: Option<Json>,
    detections: Vec<Detection>,
    /// How many of `detections` are false.
    false_detections: usize,
}

pub fn run(args: &GraphArgs) -> ExitCode {
    match graph(args) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::from(EXIT_BAD_INPUT)
        }
    }
}

/// `sigmas` of a role's diagonal noise.
fn sigmas(config: &Json, path: &str) -> Result<Vec<f64>, ConfigError> {
    let n = &config["noise"];
    let s: Option<Vec<f64>> = (n["type"] == "diagonal")
        .then(|| serde_json::from_value(n["sigmas"].clone()).ok())
        .flatten();
    s.ok_or_else(|| field(path, "the graph export takes a diagonal noise (`sigmas`)"))
}

fn graph(args: &GraphArgs) -> Result<(), ConfigError> {
    let c = args.file.load()?;
    let (inputs, setup) = crate::pipeline::team_inputs(&c)?;
    let fe = FrontEnd::new(&c, &inputs.noise)?;
    let odo = sigmas(&fe.odometry.config, "front_end.odometry.config.noise")?;
    let uwb = sigmas(&fe.uwb.config, "front_end.uwb.config.noise")?;
    let det = sigmas(&fe.detection.config, "front_end.detection.config.noise")?;
    let pose = |p: &fg_core::Pose2| [p.t.x, p.t.y, p.theta];
    let mut p = Problem {
        format: "fgrcl-graph",
        robots: inputs.robots,
        times: inputs.times.clone(),
        truth: inputs
            .truth
            .iter()
            .map(|t| t.iter().map(pose).collect())
            .collect(),
        start: setup.start_poses.iter().map(pose).collect(),
        start_sigmas: c.front_end.start_prior_sigmas,
        odometry: Vec::new(),
        uwb_sigma: uwb.first().copied().unwrap_or(setup.noise.uwb),
        ranges: Vec::new(),
        detection_sigmas: det,
        detection_kernel: fe.detection.config.get("robust").cloned(),
        detections: Vec::new(),
        false_detections: 0,
    };
    for (r, per) in inputs.odometry.iter().enumerate() {
        for (k, o) in per.iter().enumerate() {
            let Some(o) = o.as_ref().filter(|_| c.front_end.odometry.enabled) else {
                continue;
            };
            let cov = match o.explicit {
                true => upper(&o.cov),
                false => [
                    odo[0] * odo[0],
                    0.0,
                    0.0,
                    odo[1] * odo[1],
                    0.0,
                    odo[2] * odo[2],
                ],
            };
            p.odometry.push(Odometry {
                robot: r,
                k,
                z: pose(&o.z),
                cov,
            });
        }
    }
    if c.front_end.uwb.enabled {
        for (k, at) in inputs.ranges.iter().enumerate() {
            p.ranges.extend(at.iter().map(|x| Range {
                k,
                a: x.a,
                b: x.b,
                range: x.range,
            }));
        }
    }
    let nearest = args.false_detections == FalseDetections::Nearest;
    for (observer, per) in inputs.detections.iter().enumerate() {
        for (k, dets) in per.iter().enumerate() {
            for d in dets {
                let target = match d.truth {
                    Some(t) if t != observer => Some(t),
                    None if nearest => nearest_in_bearing(&inputs.truth, observer, k, d.bearing),
                    _ => None,
                };
                if let Some(target) = target {
                    p.false_detections += usize::from(d.truth.is_none());
                    p.detections.push(Detection {
                        k,
                        observer,
                        target,
                        bearing: d.bearing,
                        range: d.range.filter(|_| fe.detection_range),
                        false_: d.truth.is_none(),
                    });
                }
            }
        }
    }
    let text = serde_json::to_string(&p).map_err(|e| field("output", e.to_string()))?;
    std::fs::write(&args.out, text).map_err(|e| ConfigError::Io {
        file: args.out.display().to_string(),
        message: e.to_string(),
    })?;
    eprintln!(
        "{}: {} robots, {} keyframes, {} odometry, {} ranges, {} detections of team mates ({} false)",
        args.out.display(),
        p.robots,
        p.times.len(),
        p.odometry.len(),
        p.ranges.len(),
        p.detections.len(),
        p.false_detections
    );
    Ok(())
}

/// The team mate whose true bearing from `observer` at keyframe `k` is nearest `bearing`
/// (body frame).
fn nearest_in_bearing(
    truth: &[Vec<fg_core::Pose2>],
    observer: usize,
    k: usize,
    bearing: f64,
) -> Option<usize> {
    let me = truth[observer][k];
    let off = |j: usize| {
        let q = me.transform_to(&truth[j][k].t);
        fg_core::manifold::wrap_angle(q.y.atan2(q.x) - bearing).abs()
    };
    (0..truth.len())
        .filter(|&j| j != observer)
        .min_by(|&a, &b| off(a).total_cmp(&off(b)))
}
