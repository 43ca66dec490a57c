//! One run: the source's recording, cut to keyframes, through every robot's estimator, with
//! the broadcast in between; then the errors against ground truth.

use fg_core::manifold::wrap_angle;
use fg_core::Pose2;
use serde::Serialize;

use crate::config::{Config, ConfigError};
use crate::estimator::inputs::KeyframeInputs;
use crate::estimator::{Log, RobotEstimator, RobotTrack};
use crate::scenario::simulation::Simulation;

/// Errors of one robot's online own-pose estimate against ground truth.
#[derive(Clone, Debug, Default, Serialize)]
pub struct RobotErrors {
    pub position_rmse: f64,
    pub heading_rmse_deg: f64,
    pub max_position_error: f64,
    /// Position error per keyframe (m).
    pub position_error: Vec<f64>,
    /// Every estimate finite.
    pub finite: bool,
}

impl RobotErrors {
    pub fn of(estimate: &[Pose2], truth: &[Pose2]) -> Self {
        let position_error: Vec<f64> = estimate
            .iter()
            .zip(truth)
            .map(|(e, t)| (e.t - t.t).norm())
            .collect();
        let n = position_error.len().max(1) as f64;
        let heading: f64 = estimate
            .iter()
            .zip(truth)
            .map(|(e, t)| wrap_angle(e.theta - t.theta).powi(2))
            .sum();
        Self {
            position_rmse: (position_error.iter().map(|e| e * e).sum::<f64>() / n).sqrt(),
            heading_rmse_deg: (heading / n).sqrt().to_degrees(),
            max_position_error: position_error.iter().fold(0.0, |a, &b| a.max(b)),
            finite: estimate
                .iter()
                .all(|e| e.t.iter().all(|v| v.is_finite()) && e.theta.is_finite()),
            position_error,
        }
    }
}

#[derive(Clone, Debug, Serialize)]
pub struct RunResult {
    pub seed: u64,
    pub times: Vec<f64>,
    pub truth: Vec<Vec<Pose2>>,
    pub robots: Vec<RobotTrack>,
    pub errors: Vec<RobotErrors>,
}

/// A uniform draw in `[0, 1)` from the loss seed and the message's sender, receiver and step,
/// so that losses do not depend on the order of evaluation.
fn loss_draw(seed: u64, from: usize, to: usize, step: usize) -> f64 {
    let mut z = seed
        ^ (from as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15)
        ^ (to as u64).wrapping_mul(0xC2B2_AE3D_27D4_EB4F)
        ^ (step as u64).wrapping_mul(0x1656_67B1_9E37_79F9);
    // splitmix64 finaliser.
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^= z >> 31;
    (z >> 11) as f64 / (1u64 << 53) as f64
}

/// Runs one configuration.
pub fn run(c: &Config) -> Result<RunResult, ConfigError> {
    let sim = Simulation::generate(&c.source.simulation)
        .map_err(|m| crate::config::field("source.simulation", m))?;
    let inputs = KeyframeInputs::new(&sim, c);
    let n = inputs.robots;
    let mut robots: Vec<RobotEstimator> = (0..n)
        .map(|i| RobotEstimator::new(i, c, &inputs))
        .collect::<Result<_, _>>()?;
    let mut logs = vec![Log::default(); n];
    let comm = &c.communication;
    let seed = c.source.simulation.seed.wrapping_add(comm.seed_offset);
    let mut delivered = vec![None; n];
    for k in 0..inputs.keyframes() {
        for (i, robot) in robots.iter_mut().enumerate() {
            for (j, d) in delivered.iter_mut().enumerate() {
                *d = k.checked_sub(comm.delay_steps).filter(|&s| {
                    j != i
                        && !inputs.in_outage(j, s)
                        && loss_draw(seed, j, i, s) >= comm.loss_probability
                });
            }
            robot.step(k, &inputs, &logs, &delivered)?;
            logs[i].detections.extend(robot.take_logged());
            logs[i].estimates.push(robot.broadcast_estimate());
        }
    }
    for r in &mut robots {
        r.finish(&inputs);
    }
    let tracks: Vec<RobotTrack> = robots.into_iter().map(|r| r.track).collect();
    let errors = tracks
        .iter()
        .zip(&inputs.truth)
        .map(|(t, tr)| RobotErrors::of(&t.estimate, tr))
        .collect();
    Ok(RunResult {
        seed: c.source.simulation.seed,
        times: inputs.times.clone(),
        truth: inputs.truth.clone(),
        robots: tracks,
        errors,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn short(sets: &[&str]) -> Config {
        fg_factors::link();
        fg_solvers::link();
        fg_assoc::link();
        let mut all = vec!["source.simulation.steps=60".to_string()];
        all.extend(sets.iter().map(|s| s.to_string()));
        Config::load(None, &all).unwrap()
    }

    /// Every input measurement of every robot ends in exactly one outcome.
    fn balanced(r: &RunResult) {
        for (i, t) in r.robots.iter().enumerate() {
            for sensor in ["odometry", "uwb", "detection"] {
                assert_eq!(
                    t.counts.get(&format!("{sensor}.input")),
                    t.counts.outcomes(sensor),
                    "robot {i} {sensor}: {:?}",
                    t.counts
                );
            }
        }
    }

    #[test]
    fn measurements_are_all_accounted_for() {
        for sets in [
            vec!["association.method=jpda"],
            vec!["association.method=none", "association.p_g=1.0"],
            vec![
                "front_end.keyframe_every=3",
                "front_end.uwb_attach=\"synchronous\"",
            ],
            vec![
                "communication.loss_probability=0.3",
                "communication.delay_steps=2",
                "back_end.initialization=\"dead_reckoning\"",
            ],
        ] {
            let r = run(&short(&sets)).unwrap();
            balanced(&r);
            assert!(r.errors.iter().all(|e| e.finite), "{sets:?}");
            assert!(
                r.robots[2].counts.get("detection.validated") > 0,
                "{sets:?}"
            );
        }
    }

    #[test]
    fn faults_are_applied_and_counted() {
        let mut c = short(&[]);
        c.faults = vec![
            crate::config::Fault::SensorOff {
                sensor: crate::config::Sensor::Uwb,
                robots: vec![],
                start: 0.5,
                end: 1.5,
            },
            crate::config::Fault::Leave {
                robot: 1,
                start: 1.0,
                end: 2.0,
            },
            crate::config::Fault::ClutterBurst {
                robots: vec![2],
                start: 0.0,
                end: 1.0,
                extra: 3,
            },
        ];
        let r = run(&c).unwrap();
        balanced(&r);
        let t0 = &r.robots[0].counts;
        // UWB off for 1 s at 80 Hz: 80 ranges per pair and robot.
        let off = t0.get("uwb.rejected.sensor_off");
        assert!((2 * 80..=2 * 82).contains(&off), "{off}");
        // Robot 1 left for 1 s: robot 0 rejects ranges to it after the timeout, and robot 1
        // rejoins with a prior once its messages resume.
        assert!(t0.get("uwb.rejected.unavailable") > 0, "{t0:?}");
        assert!(t0.get("received.rejoin") >= 1, "{t0:?}");
        // Three extra clutter detections per keyframe for robot 2 during the first second.
        let plain = run(&short(&[])).unwrap();
        let extra = r.robots[2].counts.get("detection.input")
            - plain.robots[2].counts.get("detection.input");
        // 20 keyframes in [0, 1) s; the accumulated times may put a 21st just below 1.
        assert!(extra == 3 * 20 || extra == 3 * 21, "{extra}");
        assert!(r.errors.iter().all(|e| e.finite && e.position_rmse < 10.0));
    }

    #[test]
    fn the_oracle_beats_no_association_without_gate() {
        // Seed-averaged over a few short runs: false detections at weight 1 hurt, through the
        // body-frame bearing, the observer's heading most.
        let (mut oracle, mut none) = (0.0, 0.0);
        for seed in 1..=3 {
            let s = format!("source.simulation.seed={seed}");
            let body = "front_end.detection.kind=bearing_pose2";
            oracle += run(&short(&["association.method=oracle", body, &s]))
                .unwrap()
                .errors[2]
                .heading_rmse_deg;
            none += run(&short(&[
                "association.method=none",
                "association.p_g=1.0",
                body,
                &s,
            ]))
            .unwrap()
            .errors[2]
                .heading_rmse_deg;
        }
        assert!(oracle < none, "oracle {oracle} none {none}");
    }
}
