//! What every source hands to the front end: per robot and step, the odometry increment with
//! its covariance, ranges between robots, camera detections (anonymous, their true identity
//! kept for the oracle and the metrics), landmark observations, ground truth, and the sensors'
//! nominal noise. Steps are the source's own rate (VO steps for the simulation, keyframes for
//! a dataset); the front end cuts them to keyframes.

use fg_core::Pose2;
use nalgebra::Matrix3;
use serde::Serialize;

use crate::counts::Counts;

/// One UWB range, at a time between steps.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct UwbRange {
    pub time: f64,
    /// The step whose time is nearest.
    pub nearest_step: usize,
    pub a: usize,
    pub b: usize,
    pub range: f64,
    pub true_range: f64,
}

/// One camera detection in the observer's frame.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Detection {
    pub bearing: f64,
    /// Measured range, when the camera gives one.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub range: Option<f64>,
    /// The robot it really is, `None` for clutter.
    pub truth: Option<usize>,
}

/// A detection of a known landmark (map mode).
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct LandmarkObservation {
    pub landmark: usize,
    pub range: f64,
    pub bearing: f64,
}

/// A landmark of the known map: position and its standard deviations.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct MapLandmark {
    pub x: f64,
    pub y: f64,
    pub sx: f64,
    pub sy: f64,
}

/// The sensors' nominal noise (σ), the default of the factor roles' noise.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct SensorNoise {
    /// `[x, y, θ]` per step.
    pub odometry: [f64; 3],
    pub uwb: f64,
    pub bearing: f64,
    pub range: f64,
}

#[derive(Clone, Debug, Serialize)]
pub struct Recording {
    /// Step times (s, from the start).
    pub times: Vec<f64>,
    /// `truth[robot][step]`.
    pub truth: Vec<Vec<Pose2>>,
    /// `odometry[robot][step − 1]`: the measured `T_{k−1}⁻¹ T_k` and its covariance.
    #[serde(skip)]
    pub odometry: Vec<Vec<(Pose2, Matrix3<f64>)>>,
    /// Whether each increment's covariance is its own (datasets) rather than the nominal one.
    pub odometry_cov_explicit: bool,
    pub ranges: Vec<UwbRange>,
    /// `detections[robot][step]`.
    pub detections: Vec<Vec<Vec<Detection>>>,
    /// `landmark_observations[robot][step]` (map mode).
    pub landmark_observations: Vec<Vec<Vec<LandmarkObservation>>>,
    pub landmarks: Vec<MapLandmark>,
    pub noise: SensorNoise,
    /// Half the field of view (rad) and the farthest detection (m).
    pub half_fov: f64,
    pub detection_range: f64,
    /// Step rate (Hz).
    pub rate_hz: f64,
    /// Seed for what the front end draws (clutter bursts).
    pub seed: u64,
    /// Per robot, measurements the source rejected (misreads, ...), by reason.
    #[serde(skip)]
    pub counts: Vec<Counts>,
}
