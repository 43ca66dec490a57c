//! The decentralised estimator (paper Section 2.2, eq. 6): every robot runs its own
//! sliding-window estimate of the whole team's poses from its own sensor stream
//! ([`inputs::RobotStream`]) and the team messages it receives ([`crate::team::message`]);
//! it reads nothing else of its team mates.
//!
//! One keyframe `k` of robot `i` (its own message `M_i(k)` was sent just before):
//! 1. messages delivered now (`M_j(s)`) extend robot `j`'s chain with its odometry up to `s`,
//!    add its ranges to the others up to `s` and its weighted detections associated before
//!    `s`; a robot whose chain left the window rejoins with a prior from its own broadcast
//!    estimate (mean and covariance);
//! 2. own odometry, own UWB ranges to the robots of the available set (a robot is available
//!    while its newest data is at most `timeout_steps` old);
//! 3. the window moves (oldest keyframes marginalised) and is solved;
//! 4. own detection scans whose targets all have poses are associated: the predicted bearing
//!    and its innovation covariance `S = H P Hᵀ + R` come from the estimate and its joint
//!    marginal covariance; the method's probabilities weight the detection factors;
//! 5. the window is solved again; the own pose estimate and the step's wall time are recorded.
//!
//! Factors that wait for a pose not yet received are kept pending, and counted as late when
//! their keyframe leaves the window. Every measurement ends in [`Counts`].

mod associate;
mod clutter;
mod cpu;
mod error;
pub mod frontend;
pub mod inputs;
mod keyframe;
pub mod live;
mod messages;

use std::collections::VecDeque;
use std::time::Instant;

use fg_assoc::metrics::IdentityMetrics;
use fg_assoc::Associator;
use fg_core::factor::Factor;
use fg_core::{Key, Pose2, Value};
use fg_solvers::{FixedLagSmoother, IncrementalSmoother, Smoother};
use nalgebra::{DMatrix, Matrix3};
use serde::Serialize;

use crate::config::{AssociationConfig, Config, ConfigError, Initialization, SmootherKind};
use crate::team::message::{DetectionFactor, Slot, TeamMessage};
pub use error::EstimatorError;
use frontend::FrontEnd;
use inputs::{RobotStream, TeamSetup};

pub use crate::counts::{Counts, Outcome, Sensed, Why};
pub use cpu::thread_cpu_seconds;

/// What one robot recorded over a run.
#[derive(Clone, Debug, Default, Serialize, serde::Deserialize)]
pub struct RobotTrack {
    /// Own pose as estimated at each keyframe (online).
    pub estimate: Vec<Pose2>,
    /// Own pose of each keyframe as the fixed-lag window last had it, when it left the window
    /// (the newest ones: at the end of the run).
    #[serde(default)]
    pub smoothed: Vec<Pose2>,
    /// Wall time of each keyframe's update (s).
    pub step_seconds: Vec<f64>,
    /// CPU time of the updating thread in each keyframe's update (s): the update's own work,
    /// without the time the thread waited for a core.
    #[serde(default)]
    pub step_cpu_seconds: Vec<f64>,
    pub detections_total: Vec<usize>,
    pub detections_validated: Vec<usize>,
    pub identity: IdentityMetrics,
    pub counts: Counts,
    pub solve_failures: usize,
    /// Own odometry scale `[forward, yaw]` as estimated at the last keyframe (self-calibrating
    /// odometry kinds only).
    pub odometry_scale: Option<[f64; 2]>,
    /// The team messages it sent and received.
    pub messages: crate::team::MessageStats,
    /// The keyframe of `estimate[0]` and `step_seconds[0]` (after a restart: where the node
    /// had its pose again); 0 otherwise.
    #[serde(default)]
    pub first_keyframe: usize,
}

/// The outcomes of one stream of factors that may wait for their poses.
#[derive(Clone, Copy)]
struct Stream {
    used: Outcome,
    late: Outcome,
    at_end: Outcome,
}

macro_rules! stream {
    ($name:ident, $used:ident, $late:ident, $at_end:ident) => {
        const $name: Stream = Stream {
            used: Outcome::$used,
            late: Outcome::$late,
            at_end: Outcome::$at_end,
        };
    };
}
stream!(UWB, UwbUsed, UwbRejectedLate, UwbRejectedPendingAtEnd);
stream!(
    LANDMARK,
    LandmarkUsed,
    LandmarkRejectedLate,
    LandmarkRejectedPendingAtEnd
);
stream!(
    RECEIVED_UWB,
    ReceivedUwbUsed,
    ReceivedUwbRejectedLate,
    ReceivedUwbRejectedPendingAtEnd
);
stream!(
    RECEIVED_DETECTION,
    ReceivedDetectionUsed,
    ReceivedDetectionRejectedLate,
    ReceivedDetectionRejectedPendingAtEnd
);

struct Pending {
    step: usize,
    keys: Vec<Key>,
    factor: Box<dyn Factor>,
    stream: Stream,
}

pub struct RobotEstimator {
    pub id: usize,
    n: usize,
    /// The sliding window (`back_end.smoother`): the batch fixed-lag smoother, re-solved by
    /// the configured solver at every keyframe, or the incremental one (`back_end.incremental`).
    smoother: Box<dyn Smoother>,
    front: FrontEnd,
    associator: Box<dyn Associator>,
    assoc: AssociationConfig,
    /// Static clutter tracks of the own detections (`association.clutter_tracks`).
    clutter: clutter::ClutterTracks,
    init: Initialization,
    timeout: usize,
    /// Newest keyframe of each robot's chain in this window.
    chain: Vec<Option<usize>>,
    /// Newest message step received from each robot.
    received: Vec<Option<usize>>,
    /// Per sender: detections produced before this step were taken.
    det_watermark: Vec<usize>,
    /// Per sender: ranges up to this step were taken.
    range_watermark: Vec<Option<usize>>,
    /// Per team mate: the newest step of our messages it reports having taken.
    acked_by: Vec<Option<usize>>,
    /// Our own slots still inside the window, for the next messages.
    history: VecDeque<Slot>,
    /// Detection factors associated at the last keyframe, for the next slot.
    logged: Vec<DetectionFactor>,
    team: String,
    detection_kind: String,
    /// Per team mate: its newest own estimate received, and whether it asks for it back.
    last_broadcast: Vec<Option<crate::team::message::PoseEstimate>>,
    asks_recall: Vec<bool>,
    /// Restarted without state: waiting for a team mate's recall of the own pose.
    relocalizing: bool,
    pending: Vec<Pending>,
    scans: Vec<usize>,
    own_cov: Matrix3<f64>,
    start_poses: Vec<Pose2>,
    landmarks: Vec<crate::scenario::recording::MapLandmark>,
    /// The χ² threshold of a landmark observation's innovation (`front_end.landmark_gate`).
    landmark_gate: f64,
    half_fov: f64,
    detection_range: f64,
    pub track: RobotTrack,
}

pub(crate) fn pose(r: usize, k: usize) -> Key {
    Key::pose(r as u16, k as u64)
}

fn to_matrix3(m: &DMatrix<f64>) -> Matrix3<f64> {
    Matrix3::from_fn(|i, j| m[(i, j)])
}

/// The clutter tracks of `association.clutter_tracks`, with the detection factor's noise
/// (the same for every pair of robots); they need detections with a range.
fn clutter_tracks(c: &Config, front: &FrontEnd) -> Result<clutter::ClutterTracks, ConfigError> {
    let cfg = c.association.clutter_tracks.clone();
    let mut r = nalgebra::Matrix2::identity();
    if cfg.enabled {
        if !front.detection_range {
            return Err(crate::config::field(
                "association.clutter_tracks.enabled",
                format!(
                    "needs a detection kind with a range (e.g. range_bearing_pose2), not {}",
                    c.front_end.detection.kind
                ),
            ));
        }
        let probe = front
            .body_probe(Key::pose(0, 0), Key::pose(1, 0))
            .map_err(|e| crate::config::field("front_end.detection.config.noise", e.to_string()))?;
        let info = probe.noise().information_matrix();
        if let Some(cov) = info.try_inverse().filter(|m| m.nrows() == 2) {
            r = nalgebra::Matrix2::from_fn(|i, j| cov[(i, j)]);
        }
    }
    Ok(clutter::ClutterTracks::new(cfg, r))
}

impl RobotEstimator {
    /// Robot `id`'s estimator; `counts` are its stream's measurements removed before
    /// estimation.
    pub fn new(
        id: usize,
        c: &Config,
        setup: &TeamSetup,
        counts: &Counts,
    ) -> Result<Self, ConfigError> {
        let solver = fg_solvers::build_solver(&c.back_end.solver, &c.back_end.settings)
            .map_err(|e| crate::config::plugin_error("back_end", "settings", e))?;
        let smoother: Box<dyn Smoother> = match c.back_end.smoother {
            SmootherKind::Batch => {
                let mut w =
                    FixedLagSmoother::new(solver, c.back_end.window, c.back_end.marginalize);
                w.prior_jacobian = c.back_end.prior_jacobian;
                Box::new(w)
            }
            SmootherKind::Incremental => Box::new(
                IncrementalSmoother::new(
                    fg_solvers::IncrementalSettings {
                        prior_jacobian: c.back_end.prior_jacobian,
                        ..c.back_end.incremental.clone()
                    },
                    c.back_end.window,
                )
                .map_err(|e| crate::config::field("back_end.incremental", e.to_string()))?,
            ),
        };
        let associator = fg_assoc::build_associator(&c.association.method, &c.association.settings)
            .map_err(|e| crate::config::plugin_error("association", "settings", e))?;
        let n = setup.robots;
        let mut track = RobotTrack {
            counts: counts.clone(),
            ..Default::default()
        };
        track.counts.0.retain(|_, v| *v > 0);
        let front = FrontEnd::new(c, &setup.noise)?;
        let clutter = clutter_tracks(c, &front)?;
        Ok(Self {
            id,
            n,
            smoother,
            front,
            associator,
            assoc: c.association.clone(),
            clutter,
            init: c.back_end.initialization,
            timeout: c.communication.timeout_steps,
            chain: vec![None; n],
            received: vec![None; n],
            det_watermark: vec![0; n],
            range_watermark: vec![None; n],
            acked_by: vec![None; n],
            history: VecDeque::new(),
            logged: Vec::new(),
            team: c.team.name.clone(),
            detection_kind: c.front_end.detection.kind.clone(),
            last_broadcast: vec![None; n],
            asks_recall: vec![false; n],
            relocalizing: false,
            pending: Vec::new(),
            scans: Vec::new(),
            own_cov: Matrix3::from_diagonal(&nalgebra::Vector3::from_iterator(
                c.front_end.start_prior_sigmas.iter().map(|s| s * s),
            )),
            start_poses: setup.start_poses.clone(),
            landmarks: setup.landmarks.clone(),
            landmark_gate: associate::gate(c.front_end.landmark_gate, 2),
            half_fov: setup.half_fov,
            detection_range: setup.detection_range,
            track,
        })
    }

    /// Keyframes in the window.
    pub fn lag(&self) -> usize {
        self.smoother.lag()
    }

    fn first_kept(&self, k: usize) -> usize {
        self.smoother.first_kept(k)
    }

    fn has(&self, key: Key) -> bool {
        self.smoother.values().contains(key)
    }

    fn estimate(&self, r: usize, k: usize) -> Option<Pose2> {
        if self.front.is_pose3() {
            self.smoother
                .values()
                .get::<fg_core::Pose3>(pose(r, k))
                .ok()
                .map(frontend::project)
        } else {
            self.smoother
                .values()
                .get::<Pose2>(pose(r, k))
                .ok()
                .copied()
        }
    }

    /// The planar `[x, y, θ]` block of a marginal covariance of `keys.len()` poses.
    fn planar(&self, m: DMatrix<f64>, poses: usize) -> DMatrix<f64> {
        if !self.front.is_pose3() {
            return m;
        }
        let idx: Vec<usize> = (0..poses)
            .flat_map(|p| frontend::PLANAR_IN_POSE3.iter().map(move |i| 6 * p + i))
            .collect();
        DMatrix::from_fn(idx.len(), idx.len(), |a, b| m[(idx[a], idx[b])])
    }

    /// The initial value of a new pose: dead reckoning from `prev` through `z`, scaled by
    /// robot `r`'s current scale estimate when the odometry is self-calibrated.
    fn initial(&self, r: usize, prev: Option<Pose2>, z: &Pose2) -> Pose2 {
        match (self.init, prev) {
            (Initialization::DeadReckoning, Some(p)) => p.compose(&self.scaled(r, z)),
            _ => Pose2::identity(),
        }
    }

    /// `z` scaled by robot `r`'s scale estimate (unchanged without self-calibration).
    fn scaled(&self, r: usize, z: &Pose2) -> Pose2 {
        let key = frontend::scale_key(r as u16);
        match self.smoother.values().get::<fg_core::Point2>(key) {
            Ok(c) if self.front.odometry_scaled => {
                fg_factors::between_scaled::ScaledBetween::scaled(z, c)
            }
            _ => *z,
        }
    }

    /// Robot `r`'s `[forward, yaw]` odometry scale estimate, with self-calibration.
    pub fn scale_estimate(&self, r: usize) -> Option<[f64; 2]> {
        let key = frontend::scale_key(r as u16);
        let c = self.smoother.values().get::<fg_core::Point2>(key).ok()?;
        Some([c.x, c.y])
    }

    fn available(&self, j: usize, k: usize) -> bool {
        j == self.id || self.received[j].is_some_and(|s| s + self.timeout >= k)
    }

    /// Adds a factor now, or keeps it until its poses exist.
    fn add_or_wait(
        &mut self,
        step: usize,
        keys: Vec<Key>,
        factor: Box<dyn Factor>,
        stream: Stream,
    ) -> Result<(), EstimatorError> {
        if keys.iter().all(|&k| self.has(k)) {
            self.smoother
                .insert(step, Vec::new(), vec![factor])
                .map_err(|e| EstimatorError::Smoother {
                    robot: self.id,
                    error: e.into(),
                })?;
            self.track.counts.add(stream.used, 1);
        } else {
            self.pending.push(Pending {
                step,
                keys,
                factor,
                stream,
            });
        }
        Ok(())
    }

    fn insert_pose(&mut self, step: usize, key: Key, x: Pose2, factors: Vec<Box<dyn Factor>>) {
        let v = if self.front.is_pose3() {
            Value::Pose3(frontend::lift(&x))
        } else {
            Value::Pose2(x)
        };
        // Inserting values and factors whose keys are present cannot fail.
        if let Err(e) = self.smoother.insert(step, vec![(key, v)], factors) {
            self.track.counts.add(Outcome::EstimatorInsertFailed, 1);
            tracing::warn!(robot = self.id, step, error = %e, "insert failed");
        }
    }

    /// Adds robot `r`'s pose at keyframe `u` with its odometry from `u − 1`.
    fn extend_chain(
        &mut self,
        r: usize,
        u: usize,
        odo: &inputs::Odometry,
    ) -> Result<(), EstimatorError> {
        let x = self.initial(r, self.estimate(r, u - 1), &odo.z);
        let f = self.front.odometry(
            pose(r, u - 1),
            pose(r, u),
            &odo.z,
            odo.explicit.then_some(&odo.cov),
        )?;
        self.insert_pose(u, pose(r, u), x, vec![f]);
        Ok(())
    }

    /// One keyframe of the own stream, with the team mates' messages delivered now (each
    /// validated for this robot).
    pub fn step(
        &mut self,
        k: usize,
        own: &RobotStream,
        delivered: &[TeamMessage],
    ) -> Result<(), EstimatorError> {
        let start = (Instant::now(), thread_cpu_seconds());
        if self.relocalizing {
            // The messages first: the own pose comes back through them.
            if !self.relocalize(k, own, delivered)? {
                return Ok(());
            }
        } else {
            self.own_motion(k, own)?;
            for m in delivered {
                self.receive(m, k)?;
            }
        }
        self.own_measurements(k, own, start)
    }

    /// The gauge at keyframe 0 (every start pose, the scale variables, the map), else the own
    /// odometry into `k`.
    fn own_motion(&mut self, k: usize, own: &RobotStream) -> Result<(), EstimatorError> {
        let me = self.id;
        if k == 0 {
            // Every robot's known start pose: the gauge.
            for r in 0..self.n {
                let x = self.start_poses[r];
                let f = self.front.prior(pose(r, 0), &x, None)?;
                self.insert_pose(0, pose(r, 0), x, vec![f]);
                self.chain[r] = Some(0);
            }
            self.static_variables()?;
        } else if let Some(odo) = &own.odometry[k] {
            self.extend_chain(me, k, odo)?;
            self.chain[me] = Some(k);
            self.track.counts.add(Outcome::OdometryUsed, odo.steps);
        }
        Ok(())
    }

    /// The variables that never leave the window: the odometry scales (self-calibration)
    /// and the known map.
    fn static_variables(&mut self) -> Result<(), EstimatorError> {
        // Odometry scale variables (self-calibration): never marginalised.
        if self.front.odometry_scaled {
            for r in 0..self.n {
                let f = self.front.scale_prior(r as u16)?;
                self.smoother
                    .insert(
                        usize::MAX,
                        vec![(
                            frontend::scale_key(r as u16),
                            Value::Point2(nalgebra::Vector2::new(1.0, 1.0)),
                        )],
                        vec![f],
                    )
                    .map_err(|e| EstimatorError::Smoother {
                        robot: self.id,
                        error: e.into(),
                    })?;
            }
        }
        // The known map, if the source has one: never marginalised.
        if self.front.landmark.enabled && !self.front.is_pose3() {
            for (l, m) in std::mem::take(&mut self.landmarks).iter().enumerate() {
                let key = Key::landmark(l as u64);
                let f = self.front.landmark_prior(key, m.x, m.y, [m.sx, m.sy])?;
                self.smoother
                    .insert(
                        usize::MAX,
                        vec![(key, Value::Point2(nalgebra::Vector2::new(m.x, m.y)))],
                        vec![f],
                    )
                    .map_err(|e| EstimatorError::Smoother {
                        robot: self.id,
                        error: e.into(),
                    })?;
            }
        }
        Ok(())
    }

    /// Ends the run: what still waits is counted as pending at the end.
    pub fn finish(&mut self, own: &RobotStream) {
        for p in std::mem::take(&mut self.pending) {
            self.track.counts.add(p.stream.at_end, 1);
        }
        for u in std::mem::take(&mut self.scans) {
            self.track.counts.add(
                Outcome::DetectionRejectedPendingAtEnd,
                own.detections[u].len(),
            );
        }
    }

    /// The own pose estimate and covariance at the newest keyframe, for the log.
    pub fn broadcast_estimate(&self) -> (Pose2, Matrix3<f64>) {
        (
            self.track
                .estimate
                .last()
                .copied()
                .unwrap_or_else(Pose2::identity),
            self.own_cov,
        )
    }

    fn solve(&mut self) {
        if let Err(e) = self.smoother.solve() {
            tracing::warn!(robot = self.id, error = %e, "solve failed");
            self.track.solve_failures += 1;
        }
    }
}
