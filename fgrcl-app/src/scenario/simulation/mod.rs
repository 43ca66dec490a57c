//! The paper's simulation (Section 3.1): robots on one ground plane with visual odometry at the
//! keyframe rate, UWB ranges between every pair at a higher rate, and camera detections
//! (bearings in the observer's frame) at the keyframe rate: the true ones for robots inside the
//! field of view and range, and clutter up to a random count per robot and keyframe (the
//! paper: "1-4 visual detection measurements for each robot"). Every detection keeps its true
//! identity (for the oracle and the metrics). Fixed seeds make runs repeatable.
//!
//! Motion: the team moves as a staggered column (robot `i` starts `spacing · i` behind the
//! leader, alternately left and right by `spacing / 2`, all heading along x), at `speed`, turning
//! at `ω_i(t) = A sin(2π t / T + φ) + ε_i sin(2π t / T_i + φ_i)`: a turn shared by the team plus a
//! small individual wander, integrated at the UWB rate, with `A`, `T`, `φ`, `ε_i`, `T_i`, `φ_i`
//! drawn from the seed. Followers see the robots ahead when they are in the field of view. The paper gives the sensors'
//! covariances (VO diag[0.01, 0.01], UWB and detections diag[0.1, 0.1]); the defaults take
//! σ = √0.01 m on the VO translation, σ = √0.1 m on UWB, and σ = √0.1 rad on bearings only where
//! it says so; the VO heading noise and the camera's field of view are not in the paper and are
//! settings.

use fg_core::manifold::wrap_angle;
use fg_core::{random, FieldError, Pose2};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use serde::{Deserialize, Serialize};

use super::recording::{Recording, SensorNoise};
use super::Source;
use crate::counts::Counts;
use crate::error::ConfigError;
use nalgebra::Matrix3;

/// The most measurements a simulated run may hold (about 4 GB with the keyframe inputs).
pub const MAX_MEASUREMENTS: f64 = 2e7;
/// The farthest a simulated robot may go from the origin (m): beyond it positions lose the
/// precision the estimator's millimetre-level increments need.
pub const MAX_EXTENT: f64 = 1e6;
/// The largest share of false detections (19 false for each true one).
pub const MAX_FALSE_FRACTION: f64 = 0.95;
/// The slowest odometry (one step a minute).
pub const MIN_VO_RATE_HZ: f64 = 1.0 / 60.0;

/// Settings of the simulation, with the paper's values where it gives them.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, fg_core::Schema)]
#[serde(default, deny_unknown_fields)]
pub struct SimulationConfig {
    /// Robots of the team.
    pub robots: usize,
    /// Keyframes (VO steps).
    pub steps: usize,
    /// VO steps (keyframes) per second.
    pub vo_rate_hz: f64,
    /// UWB ranges per second between every pair.
    pub uwb_rate_hz: f64,
    /// VO noise per keyframe: σ of (x, y) in m.
    pub vo_sigma_xy: f64,
    /// VO noise per keyframe: σ of the heading in rad.
    pub vo_sigma_theta: f64,
    /// σ of the UWB ranges (m).
    pub uwb_sigma: f64,
    /// σ of the camera's bearings (rad).
    pub bearing_sigma: f64,
    /// Detections per robot and keyframe, drawn uniformly in `[min, max]` (true ones first,
    /// clutter for the rest; all true ones are kept if there are more).
    pub detections_min: usize,
    /// See `detections_min`.
    pub detections_max: usize,
    /// False detections as a fraction `f` of all detections (the outlier breakdown
    /// experiment): with `f > 0` each robot and keyframe gets `n_true · f / (1 − f)` clutter
    /// bearings (rounded at random to keep the mean) instead of the `[min, max]` count; 0 is off.
    pub false_fraction: f64,
    /// Full field of view of the camera (deg), centred on the robot's heading.
    pub field_of_view_deg: f64,
    /// Farthest robot the camera detects (m).
    pub detection_range: f64,
    /// Speed of every robot (m/s).
    pub speed: f64,
    /// Distance between consecutive robots of the column (m).
    pub spacing: f64,
    /// Seed of the motion, noise and clutter draws (the seed `fgrcl run --seeds` varies).
    pub seed: u64,
}

impl Default for SimulationConfig {
    fn default() -> Self {
        Self {
            robots: 3,
            steps: 200,
            vo_rate_hz: 20.0,
            uwb_rate_hz: 80.0,
            vo_sigma_xy: 0.1,
            vo_sigma_theta: 0.01,
            uwb_sigma: 0.1f64.sqrt(),
            bearing_sigma: 0.1f64.sqrt(),
            detections_min: 1,
            detections_max: 4,
            false_fraction: 0.0,
            field_of_view_deg: 90.0,
            detection_range: 20.0,
            speed: 1.0,
            spacing: 3.0,
            seed: 1,
        }
    }
}

impl Source for SimulationConfig {
    const NAME: &'static str = "simulation";
    const DESCRIPTION: &'static str = "The paper's Section 3.1 simulation: VO, UWB between every pair, anonymous bearings with clutter (settings in source.simulation)";
    fn check(&self) -> Result<(), FieldError> {
        self.validate()
    }
    fn robots(&self) -> usize {
        self.robots
    }
    fn seed(&self) -> u64 {
        self.seed
    }
    fn set_seed(&mut self, seed: u64) {
        self.seed = seed;
    }
    /// The sensors' noise as simulated.
    fn noise(&self) -> SensorNoise {
        SensorNoise {
            odometry: [self.vo_sigma_xy, self.vo_sigma_xy, self.vo_sigma_theta],
            uwb: self.uwb_sigma,
            bearing: self.bearing_sigma,
            range: self.uwb_sigma,
        }
    }
    fn recording(&self) -> Result<Recording, ConfigError> {
        Simulation::generate(self)
            .map(|s| s.recording())
            .map_err(|e| e.under("source.simulation").into())
    }
}

crate::register_source!(SimulationConfig);

impl SimulationConfig {
    /// Checks every setting, naming the first bad one.
    pub fn validate(&self) -> Result<(), FieldError> {
        let pos = FieldError::positive;
        if self.robots < 2 {
            return Err(FieldError::new(
                "robots",
                format!("at least 2 are needed, got {}", self.robots),
            ));
        }
        if self.steps < 2 {
            return Err(FieldError::new(
                "steps",
                format!("at least 2 are needed, got {}", self.steps),
            ));
        }
        pos("vo_rate_hz", self.vo_rate_hz)?;
        if self.vo_rate_hz < MIN_VO_RATE_HZ {
            return Err(FieldError::new(
                "vo_rate_hz",
                format!(
                    "at least {MIN_VO_RATE_HZ} Hz (one odometry step is one keyframe; \
                 slower, a step spans more than a minute of motion), got {}",
                    self.vo_rate_hz
                ),
            ));
        }
        pos("uwb_rate_hz", self.uwb_rate_hz)?;
        if self.uwb_rate_hz < self.vo_rate_hz {
            return Err(FieldError::new(
                "uwb_rate_hz",
                format!(
                    "must be at least vo_rate_hz ({}), got {}",
                    self.vo_rate_hz, self.uwb_rate_hz
                ),
            ));
        }
        fg_core::check_fields!(self, crate::error::check_sigma: vo_sigma_xy, vo_sigma_theta,
            uwb_sigma, bearing_sigma);
        pos("detection_range", self.detection_range)?;
        pos("speed", self.speed)?;
        pos("spacing", self.spacing)?;
        if !(self.field_of_view_deg > 0.0 && self.field_of_view_deg <= 360.0) {
            return Err(FieldError::new(
                "field_of_view_deg",
                format!("must be in (0, 360], got {}", self.field_of_view_deg),
            ));
        }
        if !(0.0..=MAX_FALSE_FRACTION).contains(&self.false_fraction) {
            return Err(FieldError::new("false_fraction", format!(
                "must be in [0, {MAX_FALSE_FRACTION}] (the share of detections that are false), got {}",
                self.false_fraction
            )));
        }
        if self.detections_min > self.detections_max {
            return Err(FieldError::new(
                "detections_min",
                format!(
                    "must not exceed detections_max ({}), got {}",
                    self.detections_max, self.detections_min
                ),
            ));
        }
        self.check_size()
    }

    /// The most detections one robot can have at one keyframe.
    fn detections_per_step(&self) -> f64 {
        let by_fraction = (self.robots as f64 - 1.0) / (1.0 - self.false_fraction) + 1.0;
        match self.false_fraction > 0.0 {
            true => by_fraction,
            false => self.detections_max as f64,
        }
    }

    /// The run's size before anything is allocated: at most [`MAX_MEASUREMENTS`] measurements
    /// (about 100 bytes each in the recording and again in the keyframe inputs) and positions
    /// within [`MAX_EXTENT`] of the origin.
    fn check_size(&self) -> Result<(), FieldError> {
        let uwb_per_step = (self.uwb_rate_hz / self.vo_rate_hz).round().max(1.0);
        let (n, k) = (self.robots as f64, self.steps as f64);
        let per_step = 1.0 + uwb_per_step * (n - 1.0) + self.detections_per_step();
        let total = n * k * per_step;
        if total > MAX_MEASUREMENTS {
            // Name the setting that makes the run this large.
            let (path, got) = if n * k > MAX_MEASUREMENTS / 8.0 {
                if n > k {
                    ("robots", self.robots.to_string())
                } else {
                    ("steps", self.steps.to_string())
                }
            } else if uwb_per_step * (n - 1.0) >= self.detections_per_step() {
                (
                    "uwb_rate_hz",
                    format!("{} (vo_rate_hz {})", self.uwb_rate_hz, self.vo_rate_hz),
                )
            } else {
                ("detections_max", self.detections_max.to_string())
            };
            return Err(FieldError::new(
                path,
                format!(
                    "the run would hold {total:.3e} measurements (robots × steps × (1 + UWB \
                 ranges per step × (robots − 1) + detections_max)), above the bound of \
                 {MAX_MEASUREMENTS:e} (about 100 bytes each, held twice); got {got}"
                ),
            ));
        }
        for (path, extent, what) in [
            (
                "speed",
                self.speed * k / self.vo_rate_hz,
                "speed × steps / vo_rate_hz",
            ),
            ("spacing", self.spacing * n, "spacing × robots"),
        ] {
            if !extent.is_finite() || extent > MAX_EXTENT {
                return Err(FieldError::new(
                    path,
                    format!(
                        "the robots would be up to {extent:.3e} m ({what}) from the origin, \
                     above the bound of {MAX_EXTENT:e} m"
                    ),
                ));
            }
        }
        Ok(())
    }
}

pub use super::recording::{Detection, UwbRange};

/// A generated run.
#[derive(Clone, Debug, Serialize)]
pub struct Simulation {
    pub config: SimulationConfig,
    /// Keyframe times (s).
    pub times: Vec<f64>,
    /// `truth[robot][step]`.
    pub truth: Vec<Vec<Pose2>>,
    /// `odometry[robot][step - 1]`: the measured `T_{k−1}⁻¹ T_k`.
    pub odometry: Vec<Vec<Pose2>>,
    pub ranges: Vec<UwbRange>,
    /// `detections[robot][step]`.
    pub detections: Vec<Vec<Vec<Detection>>>,
}

fn gauss(rng: &mut StdRng, sigma: f64) -> f64 {
    random::normal(rng) * sigma
}

impl Simulation {
    pub fn generate(config: &SimulationConfig) -> Result<Self, FieldError> {
        config.validate()?;
        let mut rng = StdRng::seed_from_u64(config.seed);
        let (times, truth, ranges) = motion(config, &mut rng);
        let odometry = visual_odometry(config, &truth, &mut rng);
        // detections[robot][step], drawn step by step.
        let mut detections = vec![Vec::with_capacity(config.steps); config.robots];
        for k in 0..config.steps {
            for (i, d) in detections.iter_mut().enumerate() {
                d.push(scan(config, &truth, i, k, &mut rng));
            }
        }
        Ok(Simulation {
            config: config.clone(),
            times,
            truth,
            odometry,
            ranges,
            detections,
        })
    }
}

/// Keyframe times, `truth[robot][step]` and the UWB ranges: the column's motion (parameters
/// drawn first) integrated at the UWB rate, ranges between every pair at every sub-step.
fn motion(c: &SimulationConfig, rng: &mut StdRng) -> (Vec<f64>, Vec<Vec<Pose2>>, Vec<UwbRange>) {
    use std::f64::consts::TAU;
    let n = c.robots;
    let sub = (c.uwb_rate_hz / c.vo_rate_hz).round().max(1.0) as usize;
    let dt = 1.0 / c.vo_rate_hz / sub as f64;
    let (shared_a, shared_t, shared_phi) = (
        rng.random_range(0.1..0.3),
        rng.random_range(10.0..20.0),
        rng.random_range(0.0..TAU),
    );
    let params: Vec<(f64, f64, f64)> = (0..n)
        .map(|_| {
            (
                rng.random_range(0.0..0.05),
                rng.random_range(5.0..15.0),
                rng.random_range(0.0..TAU),
            )
        })
        .collect();
    let side = |i: usize| match i {
        0 => 0.0,
        i if i % 2 == 1 => 0.5,
        _ => -0.5,
    };
    let mut state: Vec<Pose2> = (0..n)
        .map(|i| Pose2::new(-c.spacing * i as f64, c.spacing * side(i), 0.0))
        .collect();
    let mut truth: Vec<Vec<Pose2>> = state.iter().map(|s| vec![*s]).collect();
    let mut ranges = Vec::new();
    let mut times = Vec::with_capacity(c.steps);
    times.push(0.0);
    let mut t = 0.0;
    for k in 1..c.steps {
        for s in 0..sub {
            // UWB at every sub-step: ranges between every pair at this time.
            let nearest = if s * 2 < sub { k - 1 } else { k };
            push_ranges(&state, t, nearest, c.uwb_sigma, rng, &mut ranges);
            for (x, &(a, period, phase)) in state.iter_mut().zip(&params) {
                let w = shared_a * (TAU * t / shared_t + shared_phi).sin()
                    + a * (TAU * t / period + phase).sin();
                *x = x.compose(&Pose2::exp(&nalgebra::Vector3::new(
                    c.speed * dt,
                    0.0,
                    w * dt,
                )));
            }
            t += dt;
        }
        times.push(t);
        for (track, x) in truth.iter_mut().zip(&state) {
            track.push(*x);
        }
    }
    // The last keyframe's ranges.
    push_ranges(&state, t, c.steps - 1, c.uwb_sigma, rng, &mut ranges);
    (times, truth, ranges)
}

/// Every robot's true increments with VO noise.
fn visual_odometry(
    c: &SimulationConfig,
    truth: &[Vec<Pose2>],
    rng: &mut StdRng,
) -> Vec<Vec<Pose2>> {
    truth
        .iter()
        .map(|tr| {
            tr.windows(2)
                .map(|w| {
                    let z = w[0].between(&w[1]);
                    Pose2::new(
                        z.t.x + gauss(rng, c.vo_sigma_xy),
                        z.t.y + gauss(rng, c.vo_sigma_xy),
                        z.theta + gauss(rng, c.vo_sigma_theta),
                    )
                })
                .collect()
        })
        .collect()
}

/// Robot `i`'s camera at keyframe `k`: the robots in its field of view and range, clutter up
/// to the drawn count (or the false fraction), in a random order.
fn scan(
    c: &SimulationConfig,
    truth: &[Vec<Pose2>],
    i: usize,
    k: usize,
    rng: &mut StdRng,
) -> Vec<Detection> {
    let half_fov = 0.5 * c.field_of_view_deg.to_radians();
    let me = truth[i][k];
    let mut dets: Vec<Detection> = (0..c.robots)
        .filter(|&j| j != i)
        .filter_map(|j| {
            let q = me.transform_to(&truth[j][k].t);
            let b = q.y.atan2(q.x);
            (b.abs() <= half_fov && q.norm() <= c.detection_range).then(|| Detection {
                bearing: wrap_angle(b + gauss(rng, c.bearing_sigma)),
                range: None,
                truth: Some(j),
            })
        })
        .collect();
    let count = if c.false_fraction > 0.0 {
        let x = dets.len() as f64 * c.false_fraction / (1.0 - c.false_fraction);
        let extra = x.floor() as usize + usize::from(rng.random::<f64>() < x.fract());
        dets.len() + extra
    } else {
        rng.random_range(c.detections_min..=c.detections_max)
    };
    while dets.len() < count {
        dets.push(Detection {
            bearing: rng.random_range(-half_fov..=half_fov),
            range: None,
            truth: None,
        });
    }
    // Anonymous order: the camera does not sort its boxes by identity.
    for a in (1..dets.len()).rev() {
        let b = rng.random_range(0..=a);
        dets.swap(a, b);
    }
    dets
}

impl Simulation {
    /// The run as the front end takes it.
    pub fn recording(&self) -> Recording {
        let c = &self.config;
        let n = self.truth.len();
        let cov = Matrix3::from_diagonal(&nalgebra::Vector3::new(
            c.vo_sigma_xy.powi(2),
            c.vo_sigma_xy.powi(2),
            c.vo_sigma_theta.powi(2),
        ));
        Recording {
            times: self.times.clone(),
            truth: self.truth.clone(),
            odometry: self
                .odometry
                .iter()
                .map(|o| o.iter().map(|z| (*z, cov)).collect())
                .collect(),
            odometry_cov_explicit: false,
            ranges: self.ranges.clone(),
            detections: self.detections.clone(),
            landmark_observations: vec![vec![Vec::new(); self.times.len()]; n],
            landmarks: Vec::new(),
            noise: c.noise(),
            half_fov: 0.5 * c.field_of_view_deg.to_radians(),
            detection_range: c.detection_range,
            rate_hz: c.vo_rate_hz,
            seed: c.seed,
            counts: vec![Counts::default(); n],
        }
    }
}

fn push_ranges(
    state: &[Pose2],
    t: f64,
    nearest: usize,
    sigma: f64,
    rng: &mut StdRng,
    out: &mut Vec<UwbRange>,
) {
    for a in 0..state.len() {
        for b in a + 1..state.len() {
            let d = (state[a].t - state[b].t).norm();
            out.push(UwbRange {
                time: t,
                nearest_step: nearest,
                a,
                b,
                range: d + gauss(rng, sigma),
                true_range: d,
            });
        }
    }
}

#[cfg(test)]
mod tests;
