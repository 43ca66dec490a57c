//! Keyframe inputs: a source's [`Recording`] cut to keyframes, with the faults applied and
//! every measurement that does not reach an estimator counted with its reason.

use fg_core::manifold::se2::adjoint2;
use fg_core::Pose2;
use nalgebra::Matrix3;
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};

use crate::config::{Config, Fault, Sensor, UwbAttach};
use crate::counts::{Counts, Outcome, Sensed, Why};
use crate::scenario::recording::{
    Detection, LandmarkObservation, MapLandmark, Recording, SensorNoise,
};

/// One robot's odometry into a keyframe: `T_{k−1}⁻¹ T_k` and its covariance (right
/// perturbation, `[x, y, θ]`), composed over the VO steps in between.
#[derive(Clone, Debug)]
pub struct Odometry {
    pub z: Pose2,
    pub cov: Matrix3<f64>,
    /// Source steps composed.
    pub steps: usize,
    /// The covariance differs from the nominal one (composed, or given by the source).
    pub explicit: bool,
}

/// A range between two robots attached to a keyframe.
#[derive(Clone, Copy, Debug)]
pub struct Range {
    pub a: usize,
    pub b: usize,
    pub range: f64,
}

/// One robot's own sensor stream cut to keyframes: all that its estimator reads of the
/// recording.
#[derive(Clone, Debug)]
pub struct RobotStream {
    pub robot: usize,
    pub times: Vec<f64>,
    /// Into each keyframe (`None` at 0).
    pub odometry: Vec<Option<Odometry>>,
    /// At each keyframe, the ranges between this robot and another.
    pub ranges: Vec<Vec<Range>>,
    pub detections: Vec<Vec<Detection>>,
    pub landmark_observations: Vec<Vec<LandmarkObservation>>,
    /// Measurements removed before estimation, by reason.
    pub counts: Counts,
}

impl RobotStream {
    /// A stream without keyframes yet (live input).
    pub fn empty(robot: usize) -> Self {
        Self {
            robot,
            times: Vec::new(),
            odometry: Vec::new(),
            ranges: Vec::new(),
            detections: Vec::new(),
            landmark_observations: Vec::new(),
            counts: Counts::default(),
        }
    }

    pub fn keyframes(&self) -> usize {
        self.times.len()
    }
}

/// What every robot of a team knows before the run: the roster's size, the known start poses
/// (the gauge), the map, and the sensors' nominal noise and field of view.
#[derive(Clone, Debug)]
pub struct TeamSetup {
    pub robots: usize,
    pub start_poses: Vec<Pose2>,
    pub landmarks: Vec<MapLandmark>,
    pub noise: SensorNoise,
    pub half_fov: f64,
    pub detection_range: f64,
}

pub struct KeyframeInputs {
    pub robots: usize,
    pub times: Vec<f64>,
    /// `truth[robot][keyframe]`.
    pub truth: Vec<Vec<Pose2>>,
    /// `odometry[robot][keyframe]` into that keyframe (`None` at 0).
    pub odometry: Vec<Vec<Option<Odometry>>>,
    /// `ranges[keyframe]`.
    pub ranges: Vec<Vec<Range>>,
    /// `detections[robot][keyframe]`.
    pub detections: Vec<Vec<Vec<Detection>>>,
    /// `landmark_observations[robot][keyframe]` (map mode) and the map.
    pub landmark_observations: Vec<Vec<Vec<LandmarkObservation>>>,
    pub landmarks: Vec<MapLandmark>,
    pub noise: SensorNoise,
    /// Per robot, the measurements removed before estimation, by reason.
    pub counts: Vec<Counts>,
    pub half_fov: f64,
    pub detection_range: f64,
    /// Broadcast outages per robot, `[start, end)` seconds (outages and `leave` faults).
    pub outages: Vec<Vec<(f64, f64)>>,
}

/// Whether `sensor` of robot `r` is off at `t` (a `sensor_off` fault).
pub fn sensor_off(c: &Config, sensor: Sensor, r: usize, t: f64) -> bool {
    c.faults.iter().any(|f| match f {
        Fault::SensorOff {
            sensor: s,
            robots,
            start,
            end,
        } => *s == sensor && applies(robots, r) && active(t, *start, *end),
        _ => false,
    })
}

/// The keyframe nearest to `t` (times ascending, not empty); within 1 ns of a tie, the later.
pub fn nearest_keyframe(times: &[f64], t: f64) -> usize {
    let after = times.partition_point(|&x| x < t);
    match (after.checked_sub(1), times.get(after)) {
        (Some(b), Some(&a)) if (t - times[b]) + 1e-9 < a - t => b,
        (Some(b), None) => b,
        _ => after,
    }
}

/// Whether `t` is more than half a keyframe spacing (plus 1 ns) before the first keyframe or
/// after the last one.
pub fn beyond_ends(times: &[f64], t: f64) -> bool {
    let (Some(&first), Some(&last)) = (times.first(), times.last()) else {
        return true;
    };
    let n = times.len();
    let (head, tail) = if n > 1 {
        (times[1] - times[0], times[n - 1] - times[n - 2])
    } else {
        (0.0, 0.0)
    };
    t < first - 0.5 * head - 1e-9 || t > last + 0.5 * tail + 1e-9
}

/// Every robot's camera frames by source step, clutter bursts added (drawn from the
/// recording's seed, robot after robot).
pub fn camera_frames(rec: &Recording, c: &Config) -> Vec<Vec<Vec<Detection>>> {
    let half_fov = rec.half_fov;
    let ranged = rec
        .detections
        .iter()
        .flatten()
        .flatten()
        .any(|d| d.range.is_some());
    let mut rng = StdRng::seed_from_u64(rec.seed ^ 0x005e_edc1_u64);
    let mut out = vec![Vec::with_capacity(rec.times.len()); rec.truth.len()];
    for (r, frames) in out.iter_mut().enumerate() {
        for (step, &t) in rec.times.iter().enumerate() {
            let mut d = rec.detections[r][step].clone();
            for f in &c.faults {
                if let Fault::ClutterBurst {
                    robots,
                    start,
                    end,
                    extra,
                } = f
                {
                    if applies(robots, r) && active(t, *start, *end) {
                        for _ in 0..*extra {
                            d.push(Detection {
                                bearing: rng.random_range(-half_fov..=half_fov),
                                range: ranged.then(|| rng.random_range(0.0..rec.detection_range)),
                                truth: None,
                            });
                        }
                    }
                }
            }
            frames.push(d);
        }
    }
    out
}

fn active(t: f64, start: f64, end: f64) -> bool {
    t >= start && t < end
}

fn applies(robots: &[usize], r: usize) -> bool {
    robots.is_empty() || robots.contains(&r)
}

/// Robot `r`'s odometry composed between keyframes `kf`: `z = z1 z2`,
/// `Σ = Ad(z2⁻¹) Σ1 Ad(z2⁻¹)ᵀ + Σ2`; none before the first.
fn composed_odometry(
    rec: &Recording,
    r: usize,
    kf: &[usize],
    counts: &mut Counts,
) -> Vec<Option<Odometry>> {
    let mut out = vec![None];
    for w in kf.windows(2) {
        let mut z = Pose2::identity();
        let mut cov = Matrix3::zeros();
        for step in w[0] + 1..=w[1] {
            let (zi, ci) = rec.odometry[r][step - 1];
            let ad = adjoint2(&zi.inverse());
            cov = ad * cov * ad.transpose() + ci;
            z = z.compose(&zi);
        }
        counts.add(Outcome::OdometryInput, w[1] - w[0]);
        out.push(Some(Odometry {
            z,
            cov,
            steps: w[1] - w[0],
            explicit: rec.odometry_cov_explicit || w[1] - w[0] > 1,
        }));
    }
    let after = rec.times.len() - 1 - kf[kf.len() - 1];
    counts.add(Outcome::OdometryInput, after);
    counts.add(Outcome::OdometryRejectedAfterLastKeyframe, after);
    out
}

/// The ranges attached to their nearest keyframe, or counted as rejected with the reason.
fn attached_ranges(
    rec: &Recording,
    c: &Config,
    times: &[f64],
    counts: &mut [Counts],
) -> Vec<Vec<Range>> {
    let mut ranges = vec![Vec::new(); times.len()];
    let off = |r: usize, t: f64| sensor_off(c, Sensor::Uwb, r, t);
    for r in &rec.ranges {
        for who in [r.a, r.b] {
            counts[who].add(Outcome::UwbInput, 1);
        }
        let k = nearest_keyframe(times, r.time);
        let sync = (r.time - times[k]).abs() < 1e-9;
        let reason = if off(r.a, r.time) || off(r.b, r.time) {
            Some(Outcome::UwbRejectedSensorOff)
        } else if c.front_end.uwb_attach == UwbAttach::Synchronous && !sync {
            Some(Outcome::UwbRejectedNotSynchronous)
        } else if !c.front_end.uwb.enabled {
            Some(Outcome::UwbRejectedDisabled)
        } else if beyond_ends(times, r.time) {
            Some(Outcome::UwbRejectedAfterLastKeyframe)
        } else {
            None
        };
        match reason {
            Some(why) => {
                counts[r.a].add(why, 1);
                counts[r.b].add(why, 1);
            }
            None => ranges[k].push(Range {
                a: r.a,
                b: r.b,
                range: r.range,
            }),
        }
    }
    ranges
}

/// Detections and landmark observations at the keyframes (clutter bursts added); those
/// between keyframes, with the camera off or with the role disabled are counted as rejected.
type Frames = (Vec<Vec<Vec<Detection>>>, Vec<Vec<Vec<LandmarkObservation>>>);

fn keyframe_camera(rec: &Recording, c: &Config, keyframes: usize, counts: &mut [Counts]) -> Frames {
    let every = c.front_end.keyframe_every;
    let frames = camera_frames(rec, c);
    let n = rec.truth.len();
    let mut detections = vec![Vec::with_capacity(keyframes); n];
    let mut landmark_observations = vec![Vec::with_capacity(keyframes); n];
    for (r, dets) in detections.iter_mut().enumerate() {
        for (step, mut d) in frames[r].iter().cloned().enumerate() {
            let t = rec.times[step];
            let mut l = rec.landmark_observations[r][step].clone();
            counts[r].add(Outcome::DetectionInput, d.len());
            counts[r].add(Outcome::LandmarkInput, l.len());
            let why = if step % every != 0 {
                Some(Why::BetweenKeyframes)
            } else if sensor_off(c, Sensor::Camera, r, t) {
                Some(Why::SensorOff)
            } else {
                None
            };
            let why_d = why.or((!c.front_end.detection.enabled).then_some(Why::Disabled));
            let why_l = why.or((!c.front_end.landmark.enabled).then_some(Why::Disabled));
            if let Some(w) = why_d {
                counts[r].add(Outcome::rejected(Sensed::Detection, w), d.len());
                d.clear();
            }
            if let Some(w) = why_l {
                counts[r].add(Outcome::rejected(Sensed::Landmark, w), l.len());
                l.clear();
            }
            if step % every == 0 {
                dets.push(d);
                landmark_observations[r].push(l);
            }
        }
    }
    (detections, landmark_observations)
}

impl KeyframeInputs {
    pub fn new(rec: &Recording, c: &Config) -> Self {
        let n = rec.truth.len();
        let kf: Vec<usize> = (0..rec.times.len())
            .step_by(c.front_end.keyframe_every)
            .collect();
        let mut counts = rec.counts.clone();
        counts.resize(n, Counts::default());
        let odometry = (0..n)
            .map(|r| composed_odometry(rec, r, &kf, &mut counts[r]))
            .collect();
        let times: Vec<f64> = kf.iter().map(|&k| rec.times[k]).collect();
        let ranges = attached_ranges(rec, c, &times, &mut counts);
        let (detections, landmark_observations) = keyframe_camera(rec, c, kf.len(), &mut counts);
        let mut outages = vec![Vec::new(); n];
        for o in &c.communication.outages {
            outages[o.robot].push((o.start, o.end));
        }
        for f in &c.faults {
            if let Fault::Leave { robot, start, end } = f {
                outages[*robot].push((*start, *end));
            }
        }
        Self {
            robots: n,
            times,
            truth: rec
                .truth
                .iter()
                .map(|tr| kf.iter().map(|&k| tr[k]).collect())
                .collect(),
            odometry,
            ranges,
            detections,
            landmark_observations,
            landmarks: rec.landmarks.clone(),
            noise: rec.noise,
            counts,
            half_fov: rec.half_fov,
            detection_range: rec.detection_range,
            outages,
        }
    }

    pub fn keyframes(&self) -> usize {
        self.times.len()
    }

    /// Robot `r`'s own stream.
    pub fn stream(&self, r: usize) -> RobotStream {
        RobotStream {
            robot: r,
            times: self.times.clone(),
            odometry: self.odometry[r].clone(),
            ranges: self
                .ranges
                .iter()
                .map(|at| {
                    at.iter()
                        .filter(|x| x.a == r || x.b == r)
                        .copied()
                        .collect()
                })
                .collect(),
            detections: self.detections[r].clone(),
            landmark_observations: self.landmark_observations[r].clone(),
            counts: self.counts[r].clone(),
        }
    }

    /// The team's setup; the start poses from `start_poses` when given, else the source's
    /// poses at the first keyframe.
    pub fn setup(&self, start_poses: &[[f64; 3]]) -> TeamSetup {
        TeamSetup {
            robots: self.robots,
            start_poses: if start_poses.is_empty() {
                self.truth.iter().map(|t| t[0]).collect()
            } else {
                start_poses
                    .iter()
                    .map(|p| Pose2::new(p[0], p[1], p[2]))
                    .collect()
            },
            landmarks: self.landmarks.clone(),
            noise: self.noise,
            half_fov: self.half_fov,
            detection_range: self.detection_range,
        }
    }

    /// Whether robot `r`'s broadcast at keyframe `k` is out.
    pub fn in_outage(&self, r: usize, k: usize) -> bool {
        let t = self.times[k];
        self.outages[r].iter().any(|&(a, b)| active(t, a, b))
    }
}
