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
use crate::config::{field, ConfigError};

mod files;
use crate::estimator::{Counts, Outcome};
pub use files::{Landmark, MrclamData, RobotData};

/// Settings of the MRCLAM source.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MrclamConfig {
    /// The dataset folder (the original files).
    pub path: PathBuf,
    /// Robot subjects (1-5).
    pub robots: Vec<u32>,
    /// Seconds after the start of the common span; and how long (0: to the end).
    pub start: f64,
    pub duration: f64,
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
    pub odometry_sigma_fraction: [f64; 3],
    /// Camera noise (robust spread measured against Vicon: 0.1 m, 0.37°).
    pub range_sigma: f64,
    pub bearing_sigma: f64,
    /// Full field of view (deg) and farthest detection (m) of the cameras.
    pub field_of_view_deg: f64,
    pub detection_range: f64,
    /// UWB between every pair, synthesised from ground truth (as the paper did for AirMuseum).
    pub uwb_rate_hz: f64,
    pub uwb_sigma: f64,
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
    /// Nominal noise: the odometry floor, synthetic UWB, the camera's range and bearing.
    pub fn noise(&self) -> SensorNoise {
        SensorNoise {
            odometry: self.odometry_sigma_floor,
            uwb: self.uwb_sigma,
            bearing: self.bearing_sigma,
            range: self.range_sigma,
        }
    }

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
            crate::config::check_sigma(name, v)?;
        }
        self.check_folder()?;
        self.check_values()
    }

    /// Rates, sigmas and spans: finite, and positive or non-negative as each needs.
    fn check_values(&self) -> Result<(), FieldError> {
        for (name, v) in [
            ("keyframe_rate_hz", self.keyframe_rate_hz),
            ("range_sigma", self.range_sigma),
            ("bearing_sigma", self.bearing_sigma),
            ("field_of_view_deg", self.field_of_view_deg),
            ("detection_range", self.detection_range),
            ("uwb_rate_hz", self.uwb_rate_hz),
            ("uwb_sigma", self.uwb_sigma),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(FieldError::new(
                    name,
                    format!("must be finite and positive, got {v}"),
                ));
            }
        }
        for (name, v) in [
            ("start", self.start),
            ("duration", self.duration),
            ("odometry_lag", self.odometry_lag.abs()),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(FieldError::new(
                    name,
                    format!("must be finite and non-negative, got {v}"),
                ));
            }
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

/// Ground truth at `t`, interpolated linearly (heading on the circle).
fn truth_at(gt: &[(f64, f64, f64, f64)], t: f64) -> Pose2 {
    let i = gt.partition_point(|g| g.0 <= t);
    if i == 0 {
        return Pose2::new(gt[0].1, gt[0].2, gt[0].3);
    }
    if i == gt.len() {
        let g = gt[gt.len() - 1];
        return Pose2::new(g.1, g.2, g.3);
    }
    let (a, b) = (gt[i - 1], gt[i]);
    let u = if b.0 > a.0 {
        (t - a.0) / (b.0 - a.0)
    } else {
        0.0
    };
    Pose2::new(
        a.1 + u * (b.1 - a.1),
        a.2 + u * (b.2 - a.2),
        wrap_angle(a.3 + u * wrap_angle(b.3 - a.3)),
    )
}

/// The robot's motion from `ta` to `tb` (`T(ta)⁻¹ T(tb)`) from its odometry, each sample held
/// until the next one, timestamps shifted forward by `lag`, velocities scaled by `scale`.
fn integrate(odo: &[(f64, f64, f64)], lag: f64, scale: (f64, f64), ta: f64, tb: f64) -> Pose2 {
    if tb < ta {
        return integrate(odo, lag, scale, tb, ta).inverse();
    }
    let mut x = Pose2::identity();
    let mut i = odo.partition_point(|o| o.0 + lag <= ta).saturating_sub(1);
    let mut t = ta;
    loop {
        let next = odo.get(i + 1).map_or(f64::INFINITY, |o| o.0 + lag);
        let end = next.min(tb);
        if end > t {
            let (v, w) = (odo[i].1 * scale.0, odo[i].2 * scale.1);
            let dt = end - t;
            x = x.compose(&Pose2::exp(&Vector3::new(v * dt, 0.0, w * dt)));
        }
        t = end;
        if t >= tb {
            break;
        }
        i += 1;
    }
    x
}

/// Per-robot forward and yaw scales fitted to ground truth over the keyframe increments (an
/// oracle calibration): `s = Σ z_gt z_odo / Σ z_odo²`.
fn fit_scales(odo: &[Pose2], gt: &[Pose2]) -> (f64, f64) {
    let (mut fx, mut fxx, mut fw, mut fww) = (0.0, 0.0, 0.0, 0.0);
    for (z, w) in odo.iter().zip(gt.windows(2)) {
        let g = w[0].between(&w[1]);
        fx += g.t.x * z.t.x;
        fxx += z.t.x * z.t.x;
        fw += g.theta * z.theta;
        fww += z.theta * z.theta;
    }
    (
        if fxx > 0.0 { fx / fxx } else { 1.0 },
        if fww > 0.0 { fw / fww } else { 1.0 },
    )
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

/// The span the files give is small enough to hold at the configured rates.
fn check_size(c: &MrclamConfig, robots: usize, span: f64) -> Result<(), ConfigError> {
    let keyframes = span * c.keyframe_rate_hz * robots as f64;
    if keyframes > MAX_ROBOT_KEYFRAMES {
        return Err(field(
            "source.mrclam.keyframe_rate_hz",
            format!(
                "{span:.0} s of data at {} Hz for {robots} robots is {keyframes:.3e} keyframes, \
                 more than {MAX_ROBOT_KEYFRAMES:e} (about 1 GB): lower the rate or set \
                 source.mrclam.duration (the files' times may also be wrong)",
                c.keyframe_rate_hz
            ),
        ));
    }
    let pairs = (robots * robots.saturating_sub(1) / 2) as f64;
    let ranges = span * c.uwb_rate_hz * pairs;
    if ranges > MAX_UWB_RANGES {
        return Err(field(
            "source.mrclam.uwb_rate_hz",
            format!(
                "{span:.0} s of data at {} Hz between {pairs} pairs is {ranges:.3e} ranges, more \
                 than {MAX_UWB_RANGES:e} (about 1 GB): lower the rate or set \
                 source.mrclam.duration",
                c.uwb_rate_hz
            ),
        ));
    }
    Ok(())
}

/// The dataset as a recording at the keyframe rate.
pub fn recording(c: &MrclamConfig) -> Result<Recording, ConfigError> {
    recording_of(c, &MrclamData::read(&c.path, &c.robots)?)
}

/// The recording of data already read.
pub fn recording_of(c: &MrclamConfig, data: &MrclamData) -> Result<Recording, ConfigError> {
    let n = data.robots.len();
    let (s0, s1) = data.common_span();
    let t0 = s0 + c.start;
    let t1 = if c.duration > 0.0 {
        (t0 + c.duration).min(s1)
    } else {
        s1
    };
    if t1 <= t0 {
        return Err(field(
            "source.mrclam.start",
            format!(
                "the span [{t0:.3}, {t1:.3}] is empty (the robots share {:.1} s of data)",
                s1 - s0
            ),
        ));
    }
    let dt = 1.0 / c.keyframe_rate_hz;
    check_size(c, n, t1 - t0)?;
    let k_count = ((t1 - t0) / dt).floor() as usize + 1;
    let abs: Vec<f64> = (0..k_count).map(|k| t0 + k as f64 * dt).collect();
    let truth: Vec<Vec<Pose2>> = data
        .robots
        .iter()
        .map(|r| abs.iter().map(|&t| truth_at(&r.groundtruth, t)).collect())
        .collect();
    let mut odometry = Vec::with_capacity(n);
    for (r, rd) in data.robots.iter().enumerate() {
        let raw: Vec<Pose2> = abs
            .windows(2)
            .map(|w| integrate(&rd.odometry, c.odometry_lag, (1.0, 1.0), w[0], w[1]))
            .collect();
        let scale = match c.odometry_calibration {
            OdometryCalibration::None => (1.0, 1.0),
            OdometryCalibration::GroundTruth => fit_scales(&raw, &truth[r]),
        };
        let (f, p) = (c.odometry_sigma_floor, c.odometry_sigma_fraction);
        odometry.push(
            abs.windows(2)
                .map(|w| {
                    let z = integrate(&rd.odometry, c.odometry_lag, scale, w[0], w[1]);
                    let sig = [
                        f[0] + p[0] * z.t.x.abs(),
                        f[1] + p[1] * z.t.x.abs(),
                        f[2] + p[2] * z.theta.abs(),
                    ];
                    let cov = Matrix3::from_diagonal(&Vector3::new(
                        sig[0] * sig[0],
                        sig[1] * sig[1],
                        sig[2] * sig[2],
                    ));
                    (z, cov)
                })
                .collect(),
        );
    }
    // Camera measurements, moved to the nearest keyframe through the observer's own motion.
    let mut counts = vec![Counts::default(); n];
    let mut detections = vec![vec![Vec::new(); k_count]; n];
    let mut landmark_observations = vec![vec![Vec::new(); k_count]; n];
    for (r, rd) in data.robots.iter().enumerate() {
        for &(t, barcode, range, bearing) in &rd.measurements {
            if t < t0 - 0.5 * dt || t > t1 + 0.5 * dt {
                continue;
            }
            let k = (((t - t0) / dt).round().max(0.0) as usize).min(k_count - 1);
            let delta = integrate(&rd.odometry, c.odometry_lag, (1.0, 1.0), abs[k], t);
            let q =
                delta.transform_from(&Vector2::new(range * bearing.cos(), range * bearing.sin()));
            let (range_k, bearing_k) = (q.norm(), q.y.atan2(q.x));
            let subject = data.barcodes.get(&barcode).copied();
            match subject {
                None => {
                    counts[r].add(Outcome::DetectionInput, 1);
                    counts[r].add(Outcome::DetectionRejectedUnknownBarcode, 1);
                }
                Some(s) if (1..=5).contains(&s) => {
                    let truth = data.subjects.iter().position(|&x| x == s);
                    if truth == Some(r) {
                        counts[r].add(Outcome::DetectionInput, 1);
                        counts[r].add(Outcome::DetectionRejectedSelf, 1);
                        continue;
                    }
                    detections[r][k].push(Detection {
                        bearing: bearing_k,
                        range: Some(range_k),
                        truth,
                    });
                }
                Some(s) => match c.landmarks {
                    LandmarkUse::Map => match data.landmarks.iter().position(|l| l.subject == s) {
                        Some(l) => landmark_observations[r][k].push(LandmarkObservation {
                            landmark: l,
                            range: range_k,
                            bearing: bearing_k,
                        }),
                        None => {
                            counts[r].add(Outcome::LandmarkInput, 1);
                            counts[r].add(Outcome::LandmarkRejectedNotInMap, 1);
                        }
                    },
                    LandmarkUse::Clutter => detections[r][k].push(Detection {
                        bearing: bearing_k,
                        range: Some(range_k),
                        truth: None,
                    }),
                    LandmarkUse::Ignore => {
                        counts[r].add(Outcome::LandmarkInput, 1);
                        counts[r].add(Outcome::LandmarkRejectedIgnored, 1);
                    }
                },
            }
        }
    }
    // UWB between every pair from ground truth.
    let mut rng = StdRng::seed_from_u64(c.uwb_seed);
    let mut ranges = Vec::new();
    let du = 1.0 / c.uwb_rate_hz;
    let mut i = 0usize;
    loop {
        let t = t0 + i as f64 * du;
        if t > t1 + 1e-9 {
            break;
        }
        let k = (((t - t0) / dt).round() as usize).min(k_count - 1);
        let p: Vec<Pose2> = data
            .robots
            .iter()
            .map(|r| truth_at(&r.groundtruth, t))
            .collect();
        for a in 0..n {
            for b in a + 1..n {
                let d = (p[a].t - p[b].t).norm();
                ranges.push(UwbRange {
                    time: t - t0,
                    nearest_step: k,
                    a,
                    b,
                    range: d + random::normal(&mut rng) * c.uwb_sigma,
                    true_range: d,
                });
            }
        }
        i += 1;
    }
    Ok(Recording {
        times: abs.iter().map(|t| t - t0).collect(),
        truth,
        odometry,
        odometry_cov_explicit: true,
        ranges,
        detections,
        landmark_observations,
        landmarks: data
            .landmarks
            .iter()
            .map(|l| MapLandmark {
                x: l.x,
                y: l.y,
                sx: l.sx.max(1e-4),
                sy: l.sy.max(1e-4),
            })
            .collect(),
        noise: c.noise(),
        half_fov: 0.5 * c.field_of_view_deg.to_radians(),
        detection_range: c.detection_range,
        rate_hz: c.keyframe_rate_hz,
        seed: c.uwb_seed,
        counts,
    })
}
