//! The UTIAS MRCLAM dataset (Leung et al., IJRR 2011), read from its original files:
//! `RobotK_Odometry.dat` (t, v, ω), `RobotK_Measurement.dat` (t, barcode, range, bearing),
//! `RobotK_Groundtruth.dat` (t, x, y, θ), `Barcodes.dat` (subject, barcode) and
//! `Landmark_Groundtruth.dat` (subject, x, y, σx, σy). Robots are subjects 1-5, landmarks
//! 6-20. Lines starting with `#` are comments; a malformed line is an error naming the file,
//! the line and the token.

use std::path::PathBuf;

use fg_core::FieldError;
use serde::{Deserialize, Serialize};

use fg_core::manifold::wrap_angle;
use fg_core::{random, Pose2};
use nalgebra::{Matrix3, Vector2, Vector3};
use rand::rngs::StdRng;
use rand::SeedableRng;

use super::recording::{
    Detection, LandmarkObservation, MapLandmark, Recording, SensorNoise, UwbRange,
};
use super::Source;
use crate::error::{field, ConfigError};

mod build;
mod files;
use crate::counts::{Counts, Outcome};
pub use build::recording_of;
pub use files::{Landmark, MrclamData, RobotData};

/// Settings of the MRCLAM source.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, fg_core::Schema)]
#[serde(default, deny_unknown_fields)]
pub struct MrclamConfig {
    /// The dataset folder (the original files).
    pub path: PathBuf,
    /// Robot subjects (1-5).
    pub robots: Vec<u32>,
    /// Seconds after the start of the span all robots share.
    pub start: f64,
    /// Seconds of data from `start` (0: to the end).
    pub duration: f64,
    /// Keyframes per second.
    pub keyframe_rate_hz: f64,
    /// The wheel odometry's timestamps lead the motion by this much (s): a sample stamped
    /// `t` describes the motion at `t + lag`, so the samples are shifted forward by it.
    /// Cross-correlating odometry yaw rate with Vicon gives 0.14 s (a calibration against
    /// ground truth; the default 0 does not correct it).
    pub odometry_lag: f64,
    /// `none`, or `ground_truth`: per-robot forward and yaw scale fitted to Vicon (an oracle
    /// calibration, reported as such).
    pub odometry_calibration: OdometryCalibration,
    /// Odometry noise per keyframe: σ = floor + fraction of the motion, for
    /// `[forward (m), lateral (m), yaw (rad)]`.
    pub odometry_sigma_floor: [f64; 3],
    /// See `odometry_sigma_floor`.
    pub odometry_sigma_fraction: [f64; 3],
    /// Camera range noise σ (m; the robust spread measured against Vicon is 0.1 m).
    pub range_sigma: f64,
    /// Camera bearing noise σ (rad; measured against Vicon: 0.37°).
    pub bearing_sigma: f64,
    /// Full field of view of the cameras (deg).
    pub field_of_view_deg: f64,
    /// Farthest detection of the cameras (m).
    pub detection_range: f64,
    /// UWB between every pair, synthesised from ground truth (as the paper did for
    /// AirMuseum): ranges per second.
    pub uwb_rate_hz: f64,
    /// σ of the synthetic ranges (m).
    pub uwb_sigma: f64,
    /// Seed of the synthetic ranges' noise (the seed `fgrcl run --seeds` varies).
    pub uwb_seed: u64,
    /// Landmark detections: `map` (landmark factors, the map known), `clutter` (mixed into the
    /// scans anonymously) or `ignore`.
    pub landmarks: LandmarkUse,
}

#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum OdometryCalibration {
    #[default]
    None,
    GroundTruth,
}

#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LandmarkUse {
    Map,
    #[default]
    Clutter,
    Ignore,
}

impl Default for MrclamConfig {
    fn default() -> Self {
        Self {
            path: PathBuf::from("data/MRCLAM_Dataset6"),
            robots: vec![1, 2, 3, 4, 5],
            start: 0.0,
            duration: 0.0,
            keyframe_rate_hz: 5.0,
            odometry_lag: 0.0,
            odometry_calibration: OdometryCalibration::None,
            odometry_sigma_floor: [0.005, 0.005, 0.02],
            odometry_sigma_fraction: [0.1, 0.05, 0.25],
            range_sigma: 0.1,
            bearing_sigma: 0.37f64.to_radians(),
            field_of_view_deg: 60.0,
            detection_range: 7.0,
            uwb_rate_hz: 10.0,
            uwb_sigma: 0.1,
            uwb_seed: 1,
            landmarks: LandmarkUse::Clutter,
        }
    }
}

impl MrclamConfig {
    /// The dataset folder exists and holds the files of the configured robots.
    fn check_folder(&self) -> Result<(), FieldError> {
        let mut files = vec![
            "Barcodes.dat".to_string(),
            "Landmark_Groundtruth.dat".to_string(),
        ];
        for r in &self.robots {
            for f in ["Odometry", "Measurement", "Groundtruth"] {
                files.push(format!("Robot{r}_{f}.dat"));
            }
        }
        let missing: Vec<&str> = files
            .iter()
            .filter(|f| !self.path.join(f).is_file())
            .map(String::as_str)
            .collect();
        if missing.is_empty() {
            return Ok(());
        }
        let what = if self.path.is_dir() {
            format!("`{}` lacks {}", self.path.display(), missing.join(", "))
        } else {
            format!("no folder `{}`", self.path.display())
        };
        Err(FieldError::new(
            "path",
            format!(
                "{what}; download MRCLAM_Dataset6.zip from the UTIAS MRCLAM page \
             (http://asrl.utias.utoronto.ca/datasets/mrclam/), unpack it and set \
             source.mrclam.path to its folder (in a config file, relative to the file's folder)"
            ),
        ))
    }

    pub fn validate(&self) -> Result<(), FieldError> {
        let mut seen = self.robots.clone();
        seen.sort_unstable();
        if let Some(w) = seen.windows(2).find(|w| w[0] == w[1]) {
            return Err(FieldError::new(
                "robots",
                format!(
                    "subject {} is listed twice in {:?}; each robot once",
                    w[0], self.robots
                ),
            ));
        }
        for (name, rate, bound, why) in [
            (
                "keyframe_rate_hz",
                self.keyframe_rate_hz,
                MAX_KEYFRAME_RATE_HZ,
                "keyframes cannot come faster than the odometry (about 65 Hz)",
            ),
            (
                "uwb_rate_hz",
                self.uwb_rate_hz,
                MAX_UWB_RATE_HZ,
                "synthetic ranges between every pair over the whole dataset are kept in memory",
            ),
        ] {
            if rate > bound {
                return Err(FieldError::new(
                    name,
                    format!("at most {bound} Hz ({why}), got {rate}"),
                ));
            }
        }
        if self.robots.len() < 2 || self.robots.iter().any(|r| !(1..=5).contains(r)) {
            return Err(FieldError::new(
                "robots",
                format!(
                    "at least 2 subjects in 1..=5 are needed, got {:?}",
                    self.robots
                ),
            ));
        }
        if self.keyframe_rate_hz < MIN_KEYFRAME_RATE_HZ {
            return Err(FieldError::new(
                "keyframe_rate_hz",
                format!(
                    "at least {MIN_KEYFRAME_RATE_HZ} Hz (keyframes further apart \
                 integrate odometry beyond its noise model), got {}",
                    self.keyframe_rate_hz
                ),
            ));
        }
        if self.odometry_lag.is_nan() || self.odometry_lag.abs() > MAX_ODOMETRY_LAG {
            return Err(FieldError::new(
                "odometry_lag",
                format!(
                    "at most {MAX_ODOMETRY_LAG} s either way (the measured lag is \
                 0.14 s), got {}",
                    self.odometry_lag
                ),
            ));
        }
        for (name, v) in [
            ("range_sigma", self.range_sigma),
            ("bearing_sigma", self.bearing_sigma),
            ("uwb_sigma", self.uwb_sigma),
            ("odometry_sigma_floor[0]", self.odometry_sigma_floor[0]),
            ("odometry_sigma_floor[1]", self.odometry_sigma_floor[1]),
            ("odometry_sigma_floor[2]", self.odometry_sigma_floor[2]),
        ] {
            crate::error::check_sigma(name, v)?;
        }
        self.check_folder()?;
        self.check_values()
    }

    /// Rates, sigmas and spans: finite, and positive or non-negative as each needs.
    fn check_values(&self) -> Result<(), FieldError> {
        fg_core::check_fields!(self, FieldError::positive: keyframe_rate_hz, range_sigma,
            bearing_sigma, field_of_view_deg, detection_range, uwb_rate_hz, uwb_sigma);
        for (name, v) in [
            ("start", self.start),
            ("duration", self.duration),
            ("odometry_lag", self.odometry_lag.abs()),
        ] {
            FieldError::non_negative(name, v)?;
        }
        for (i, (a, b)) in self
            .odometry_sigma_floor
            .iter()
            .zip(&self.odometry_sigma_fraction)
            .enumerate()
        {
            if !(a.is_finite() && *a > 0.0) {
                return Err(FieldError::new(
                    format!("odometry_sigma_floor[{i}]"),
                    format!("must be positive, got {a}"),
                ));
            }
            if !(b.is_finite() && *b >= 0.0) {
                return Err(FieldError::new(
                    format!("odometry_sigma_fraction[{i}]"),
                    format!("must be non-negative, got {b}"),
                ));
            }
        }
        Ok(())
    }
}

/// Keyframes cannot come faster than the odometry (about 65 Hz).
pub const MAX_KEYFRAME_RATE_HZ: f64 = 100.0;
/// Synthetic UWB: 1 kHz between every pair over the dataset is 1.5·10^7 ranges.
pub const MAX_UWB_RATE_HZ: f64 = 1000.0;
/// Keyframes at least every 10 s.
pub const MIN_KEYFRAME_RATE_HZ: f64 = 0.1;
/// The odometry's time lag, either way (s).
pub const MAX_ODOMETRY_LAG: f64 = 10.0;

/// Keyframes × robots held in memory (about 200 bytes each: 1 GB).
pub const MAX_ROBOT_KEYFRAMES: f64 = 5e6;
/// Synthetic UWB ranges held in memory (about 48 bytes each: 1 GB).
pub const MAX_UWB_RANGES: f64 = 2e7;

impl Source for MrclamConfig {
    const NAME: &'static str = "mrclam";
    const DESCRIPTION: &'static str = "UTIAS MRCLAM dataset: wheel odometry, camera range-bearing detections, Vicon truth, synthetic UWB (settings in source.mrclam)";
    const PATH_FIELDS: &'static [&'static str] = &["path"];
    fn check(&self) -> Result<(), FieldError> {
        self.validate()
    }
    fn robots(&self) -> usize {
        self.robots.len()
    }
    fn seed(&self) -> u64 {
        self.uwb_seed
    }
    fn set_seed(&mut self, seed: u64) {
        self.uwb_seed = seed;
    }
    /// Nominal noise: the odometry floor, synthetic UWB, the camera's range and bearing.
    fn noise(&self) -> SensorNoise {
        SensorNoise {
            odometry: self.odometry_sigma_floor,
            uwb: self.uwb_sigma,
            bearing: self.bearing_sigma,
            range: self.range_sigma,
        }
    }
    fn known_map_field(&self) -> Option<&'static str> {
        (self.landmarks == LandmarkUse::Map).then_some("landmarks")
    }
    /// The dataset as a recording at the keyframe rate.
    fn recording(&self) -> Result<Recording, ConfigError> {
        recording_of(self, &MrclamData::read(&self.path, &self.robots)?)
    }
}

crate::register_source!(MrclamConfig);
