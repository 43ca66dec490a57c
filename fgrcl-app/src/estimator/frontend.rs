//! The front end: turns measurements into factors of the kinds the config names, through the
//! factor registry, so a kind from another crate works as long as it reads the role's
//! measurement fields:
//!
//! | role | measurement fields |
//! |---|---|
//! | odometry | `keys = [x_{k−1}, x_k]`, `z` (Pose2 `T_{k−1}⁻¹ T_k`), optional `noise`; kinds declaring `scale_key` add the robot's scale key ([`scale_key`]) |
//! | uwb | `keys = [x_i, x_j]`, `range` |
//! | detection | `keys = [observer, target]`, `bearing` (observer's frame), `weight`; `range` for kinds declaring `takes_range` |
//! | landmark | `keys = [observer, landmark]`, `range`, `bearing` |
//!
//! A detection kind declaring `world_frame_bearing` takes the bearing in the world frame instead: the
//! front end adds the observer's current heading estimate to the measured bearing (the
//! paper's eq. 21). A role's noise left out of its config is the source's sensor noise.
//!
//! With the Pose3 state the planar kinds become the 3-D counterparts they declare ([`lift_kind`]): poses
//! are lifted to `(Rz(θ), [x, y, 0])`, planar covariances `[x, y, θ]` are embedded in the
//! `[ω; v]` tangent (`θ → ω_z`, `x, y → v_x, v_y`) with `out_of_plane_sigma` on roll, pitch
//! and z, and a bearing `b` becomes the unit direction `(cos b, sin b, 0)` (with its range for
//! `range_direction_pose3`, the 3-D counterpart of `range_bearing_pose2`).

use std::sync::Arc;

use fg_core::factor::Factor;
use fg_core::registry::{configure_factor, factor_plugin, BuildError, Capabilities};
use fg_core::{FactorBuilder, Key, Measured, NoiseModel, NoiseSpec, Pose2, Pose3, Reading, Rot3};
use nalgebra::{Matrix3, Vector3};
use serde_json::{json, Value as Json};

use super::EstimatorError;
use crate::config::{field, plugin_error, Config, ConfigError, FactorRole, StateKind};
use crate::scenario::recording::SensorNoise;

/// What a registered kind declares it can do (nothing for an unknown kind: the build that
/// follows names it).
fn capabilities(kind: &str) -> Capabilities {
    factor_plugin(kind)
        .map(|p| p.capabilities)
        .unwrap_or(Capabilities::NONE)
}

/// Robot `r`'s odometry scale variable `[s_forward, s_yaw]` (a Point2): `c{r}:0`.
pub fn scale_key(r: u16) -> Key {
    Key::new('c', r, 0).expect("robot ids are valid key robots")
}

/// The 3-D counterpart of a planar kind, as the kind declares it (others are kept).
pub fn lift_kind(kind: &str) -> &str {
    capabilities(kind).pose3_counterpart.unwrap_or(kind)
}

/// A pose lifted to the plane `z = 0`.
pub fn lift(p: &Pose2) -> Pose3 {
    Pose3::new(
        Rot3::from_axis_angle(&Vector3::z(), p.theta),
        Vector3::new(p.t.x, p.t.y, 0.0),
    )
}

/// A Pose3 projected on the plane: `(x, y, yaw)`.
pub fn project(p: &Pose3) -> Pose2 {
    let r = p.rot.matrix();
    Pose2::new(p.t.x, p.t.y, r[(1, 0)].atan2(r[(0, 0)]))
}

/// Tangent indices of the planar `[x, y, θ]` in the Pose3 `[ω; v]`.
pub const PLANAR_IN_POSE3: [usize; 3] = [3, 4, 2];

/// A planar covariance embedded in the Pose3 tangent, `oop²` on the other axes (rows).
fn embed(c: &Matrix3<f64>, oop: f64) -> Vec<Vec<f64>> {
    let mut m = vec![vec![0.0; 6]; 6];
    for i in [0, 1, 5] {
        m[i][i] = oop * oop;
    }
    for (a, &i) in PLANAR_IN_POSE3.iter().enumerate() {
        for (b, &j) in PLANAR_IN_POSE3.iter().enumerate() {
            m[i][j] = c[(a, b)];
        }
    }
    m
}

fn rows3(c: &Matrix3<f64>) -> Vec<Vec<f64>> {
    (0..3)
        .map(|i| (0..3).map(|j| c[(i, j)]).collect())
        .collect()
}

/// One sensor role's factor kind, its merged settings, and the builder they configure.
#[derive(Clone, Debug)]
pub struct Role {
    pub enabled: bool,
    pub kind: String,
    pub config: Json,
    builder: Arc<dyn FactorBuilder>,
    path: &'static str,
}

/// A builder of a fixed kind and configuration; a bad setting names `path`.
fn fixed(
    kind: &str,
    config: Json,
    path: &'static str,
) -> Result<Arc<dyn FactorBuilder>, ConfigError> {
    configure_factor(kind, &config)
        .map(Arc::from)
        .map_err(|e| field(path, e.to_string()))
}

/// The factor makers of a configuration.
#[derive(Clone, Debug)]
pub struct FrontEnd {
    pub odometry: Role,
    pub uwb: Role,
    pub detection: Role,
    pub landmark: Role,
    /// The detection kind takes world-frame bearings.
    pub detection_world: bool,
    /// The detection kind takes the range too.
    pub detection_range: bool,
    /// The odometry kind takes the robot's scale variable.
    pub odometry_scaled: bool,
    /// `prior_point2` on the odometry scale.
    scale_prior: Arc<dyn FactorBuilder>,
    /// `prior_point2` on map landmarks (noise given per landmark).
    landmark_prior: Arc<dyn FactorBuilder>,
    /// `prior_pose2` or `prior_pose3`.
    prior: Arc<dyn FactorBuilder>,
    /// `bearing_pose2`, or `range_bearing_pose2` when detections carry ranges.
    probe: Arc<dyn FactorBuilder>,
    pose3: bool,
    oop: f64,
}

fn merged(
    role: &FactorRole,
    pose3: bool,
    default_kind: &str,
    noise_sigmas: &[f64],
    path: &'static str,
) -> Result<Role, ConfigError> {
    let kind = if role.kind.is_empty() {
        default_kind
    } else {
        &role.kind
    };
    let kind = if pose3 { lift_kind(kind) } else { kind };
    let mut config = match &role.config {
        Json::Object(m) => Json::Object(m.clone()),
        Json::Null => json!({}),
        _ => return Err(field(format!("{path}.config"), "must be a table")),
    };
    if config.get("noise").is_none() {
        config["noise"] = json!({"type": "diagonal", "sigmas": noise_sigmas});
    }
    factor_plugin(kind).map_err(|e| field(format!("{path}.kind"), e.to_string()))?;
    let builder = configure_factor(kind, &config).map_err(|e| plugin_error(path, "config", e))?;
    Ok(Role {
        enabled: role.enabled,
        kind: kind.to_string(),
        config,
        builder: Arc::from(builder),
        path,
    })
}

/// The front end's factor kinds and settings, built once when the configuration is read.
fn check_front_end(c: &Config) -> Result<(), ConfigError> {
    FrontEnd::new(c, &c.nominal_noise()?).map(|_| ())
}

fg_core::inventory::submit! {
    crate::config::Check { section: "front_end", check: check_front_end }
}

impl FrontEnd {
    pub fn new(c: &Config, s: &SensorNoise) -> Result<Self, ConfigError> {
        let fe = &c.front_end;
        let pose3 = c.back_end.state == StateKind::Pose3;
        let oop = fe.out_of_plane_sigma;
        let kind = if fe.detection.kind.is_empty() {
            "bearing_world_pose2"
        } else {
            &fe.detection.kind
        };
        let ranged = capabilities(kind).takes_range;
        let sigmas: Vec<f64> = if pose3 && ranged {
            vec![s.bearing, s.bearing, s.bearing, s.range]
        } else if pose3 {
            vec![s.bearing; 3]
        } else if ranged {
            vec![s.range, s.bearing]
        } else {
            vec![s.bearing]
        };
        let detection = merged(&fe.detection, pose3, kind, &sigmas, "front_end.detection")?;
        let odo_sigmas: Vec<f64> = if pose3 {
            vec![oop, oop, s.odometry[2], s.odometry[0], s.odometry[1], oop]
        } else {
            s.odometry.to_vec()
        };
        let p = fe.start_prior_sigmas;
        let prior_sigmas: Vec<f64> = if pose3 {
            vec![oop, oop, p[2], p[0], p[1], oop]
        } else {
            p.to_vec()
        };
        let world = capabilities(&detection.kind).world_frame_bearing;
        let probe_noise = if pose3 && ranged {
            json!({"type": "diagonal", "sigmas": [s.range, s.bearing]})
        } else if pose3 {
            json!({"type": "diagonal", "sigmas": [s.bearing]})
        } else {
            detection.config["noise"].clone()
        };
        let probe_kind = if ranged {
            "range_bearing_pose2"
        } else {
            "bearing_pose2"
        };
        let odometry_kind = if fe.odometry.kind.is_empty() {
            "between_pose2"
        } else {
            &fe.odometry.kind
        };
        let odometry_scaled = capabilities(odometry_kind).scale_key;
        if pose3 && odometry_scaled {
            return Err(field(
                "front_end.odometry.kind",
                format!("{odometry_kind} has no Pose3 counterpart; use back_end.state = \"pose2\""),
            ));
        }
        let diagonal = |sigmas: &[f64]| json!({"noise": {"type": "diagonal", "sigmas": sigmas}});
        let this = Self {
            odometry_scaled,
            scale_prior: fixed(
                "prior_point2",
                diagonal(&fe.odometry_scale_sigmas),
                "front_end.odometry_scale_sigmas",
            )?,
            landmark_prior: fixed("prior_point2", json!({}), "source.mrclam.path")?,
            odometry: merged(
                &fe.odometry,
                pose3,
                "between_pose2",
                &odo_sigmas,
                "front_end.odometry",
            )?,
            uwb: merged(&fe.uwb, pose3, "range_pose2", &[s.uwb], "front_end.uwb")?,
            landmark: merged(
                &fe.landmark,
                false,
                "range_bearing_landmark2",
                &[s.range, s.bearing],
                "front_end.landmark",
            )?,
            detection_range: ranged,
            detection_world: world,
            probe: fixed(
                probe_kind,
                json!({ "noise": probe_noise }),
                "front_end.detection.config.noise",
            )?,
            detection,
            prior: fixed(
                if pose3 { "prior_pose3" } else { "prior_pose2" },
                diagonal(&prior_sigmas),
                "front_end.start_prior_sigmas",
            )?,
            pose3,
            oop,
        };
        // Build one factor of each role so that bad settings fail here, naming the field.
        let (a, b) = (Key::pose(0, 0), Key::pose(1, 0));
        this.odometry(a, b, &Pose2::new(1.0, 0.0, 0.0), None)?;
        if odometry_scaled {
            this.scale_prior(0)?;
        }
        this.uwb(a, b, 1.0)?;
        this.detection(a, b, 0.0, Some(1.0), 1.0)?;
        this.body_probe(a, b)?;
        if !pose3 {
            this.landmark(a, Key::landmark(0), 1.0, 0.0)?;
        }
        Ok(this)
    }

    pub fn is_pose3(&self) -> bool {
        self.pose3
    }

    /// A planar covariance as the state's noise model.
    fn covariance(&self, c: &Matrix3<f64>) -> Result<NoiseModel, BuildError> {
        let matrix = if self.pose3 {
            embed(c, self.oop)
        } else {
            rows3(c)
        };
        NoiseModel::new(NoiseSpec::Covariance { matrix }).map_err(|e| BuildError::Field {
            section: "measurement",
            path: "noise".into(),
            message: e.to_string(),
        })
    }

    /// The noise model of a covariance sent with a measurement (`None`: the role's own).
    fn given_noise(&self, cov: Option<&Matrix3<f64>>) -> Result<Option<NoiseModel>, BuildError> {
        cov.map(|c| self.covariance(c)).transpose()
    }

    fn build(role: &Role, r: &Reading<'_>) -> Result<Box<dyn Factor>, EstimatorError> {
        role.builder
            .build(r)
            .map_err(|error| EstimatorError::Measurement {
                role: role.path,
                error,
            })
    }

    /// Odometry `z` from `a` to `b`, with its covariance when it differs from the config's.
    pub fn odometry(
        &self,
        a: Key,
        b: Key,
        z: &Pose2,
        cov: Option<&Matrix3<f64>>,
    ) -> Result<Box<dyn Factor>, EstimatorError> {
        let noise = self
            .given_noise(cov)
            .map_err(|error| EstimatorError::Measurement {
                role: self.odometry.path,
                error,
            })?;
        let c = scale_key(a.robot().unwrap_or_default());
        let (keys, z): (&[Key], _) = if self.pose3 {
            (&[a, b], Measured::Pose3(lift(z)))
        } else if self.odometry_scaled {
            (&[a, b, c], Measured::Pose2(*z))
        } else {
            (&[a, b], Measured::Pose2(*z))
        };
        let fields = [("z", z)];
        Self::build(&self.odometry, &reading(keys, &fields, noise, 1.0))
    }

    pub fn uwb(&self, a: Key, b: Key, range: f64) -> Result<Box<dyn Factor>, EstimatorError> {
        let fields = [("range", Measured::Scalar(range))];
        Self::build(&self.uwb, &reading(&[a, b], &fields, None, 1.0))
    }

    /// A detection; the range is used when the kind takes one.
    pub fn detection(
        &self,
        observer: Key,
        target: Key,
        bearing: f64,
        range: Option<f64>,
        weight: f64,
    ) -> Result<Box<dyn Factor>, EstimatorError> {
        let z = [bearing.cos(), bearing.sin(), 0.0];
        let seen = if self.pose3 {
            ("z", Measured::Vector(&z))
        } else {
            ("bearing", Measured::Scalar(bearing))
        };
        let range = ("range", Measured::Scalar(range.unwrap_or(0.0)));
        let fields = [seen, range];
        let n = if self.detection_range { 2 } else { 1 };
        let keys = [observer, target];
        Self::build(&self.detection, &reading(&keys, &fields[..n], None, weight))
    }

    pub fn landmark(
        &self,
        observer: Key,
        landmark: Key,
        range: f64,
        bearing: f64,
    ) -> Result<Box<dyn Factor>, EstimatorError> {
        let fields = [
            ("range", Measured::Scalar(range)),
            ("bearing", Measured::Scalar(bearing)),
        ];
        Self::build(
            &self.landmark,
            &reading(&[observer, landmark], &fields, None, 1.0),
        )
    }

    /// The prior `N(1, σ²)` on robot `r`'s odometry scale `[s_forward, s_yaw]`.
    pub fn scale_prior(&self, r: u16) -> Result<Box<dyn Factor>, EstimatorError> {
        let fields = [("z", Measured::Vector(&[1.0, 1.0]))];
        self.scale_prior
            .build(&reading(&[scale_key(r)], &fields, None, 1.0))
            .map_err(|e| fixed_error("front_end.odometry_scale_sigmas", e))
    }

    /// A prior on a map landmark.
    pub fn landmark_prior(
        &self,
        key: Key,
        x: f64,
        y: f64,
        sigmas: [f64; 2],
    ) -> Result<Box<dyn Factor>, EstimatorError> {
        let bad = |e: String| EstimatorError::Fixed {
            path: "source.mrclam.path",
            message: format!("landmark map: {e}"),
        };
        let noise = NoiseModel::diagonal(&sigmas).map_err(|e| bad(e.to_string()))?;
        let fields = [("z", Measured::Vector(&[x, y]))];
        self.landmark_prior
            .build(&reading(&[key], &fields, Some(noise), 1.0))
            .map_err(|e| bad(e.to_string()))
    }

    /// A body-frame factor (`bearing_pose2`, or `range_bearing_pose2` when detections carry
    /// ranges) with the detection noise at a zero measurement: its residual and Jacobian are
    /// the predicted measurement and `H` for association.
    pub fn body_probe(
        &self,
        observer: Key,
        target: Key,
    ) -> Result<Box<dyn Factor>, EstimatorError> {
        let fields = [
            ("bearing", Measured::Scalar(0.0)),
            ("range", Measured::Scalar(0.0)),
        ];
        let n = if self.detection_range { 2 } else { 1 };
        self.probe
            .build(&reading(&[observer, target], &fields[..n], None, 1.0))
            .map_err(|e| fixed_error("front_end.detection.config.noise", e))
    }

    /// A prior on a pose: the start prior, or a received estimate with its covariance.
    pub fn prior(
        &self,
        key: Key,
        z: &Pose2,
        cov: Option<&Matrix3<f64>>,
    ) -> Result<Box<dyn Factor>, EstimatorError> {
        let z = if self.pose3 {
            Measured::Pose3(lift(z))
        } else {
            Measured::Pose2(*z)
        };
        let noise = self
            .given_noise(cov)
            .map_err(|e| fixed_error("front_end.start_prior_sigmas", e))?;
        self.prior
            .build(&reading(&[key], &[("z", z)], noise, 1.0))
            .map_err(|e| fixed_error("front_end.start_prior_sigmas", e))
    }
}

fn reading<'a>(
    keys: &'a [Key],
    fields: &'a [(&'static str, Measured<'a>)],
    noise: Option<NoiseModel>,
    weight: f64,
) -> Reading<'a> {
    Reading {
        keys,
        fields,
        noise,
        weight,
    }
}

fn fixed_error(path: &'static str, e: BuildError) -> EstimatorError {
    EstimatorError::Fixed {
        path,
        message: e.to_string(),
    }
}
