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

    #[test]
    fn quick_look() {
        fg_factors::link();
        fg_solvers::link();
        fg_assoc::link();
        for m in ["oracle", "none", "gnn", "pda", "jpda"] {
            let mut sets = vec![format!("association.method={m}")];
            if let Ok(x) = std::env::var("SETS") {
                sets.extend(x.split(' ').map(String::from));
            }
            let c = Config::load(None, &sets).unwrap();
            let t = std::time::Instant::now();
            let r = run(&c).unwrap();
            let e: Vec<String> = r
                .errors
                .iter()
                .map(|e| format!("{:.3}/{:.2}", e.position_rmse, e.heading_rmse_deg))
                .collect();
            eprintln!(
                "{m}: {e:?} fails {:?} {:.2}s {:?}",
                r.robots
                    .iter()
                    .map(|t| t.solve_failures)
                    .collect::<Vec<_>>(),
                t.elapsed().as_secs_f64(),
                r.robots
                    .iter()
                    .map(|t| (
                        t.identity.correct,
                        t.identity.wrong_target,
                        t.identity.clutter_accepted,
                        t.identity.missed,
                        t.identity.clutter_rejected
                    ))
                    .collect::<Vec<_>>()
            );
        }
    }
}
