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

use fg_core::factor::Factor;
use fg_core::registry::{factor_plugin, BuildError, Capabilities};
use fg_core::{Key, Pose2, Pose3, Rot3};
use nalgebra::{Matrix3, Vector3};
use serde_json::{json, Value as Json};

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

/// One sensor role's factor kind and its merged settings.
#[derive(Clone, Debug)]
pub struct Role {
    pub enabled: bool,
    pub kind: String,
    pub config: Json,
    path: &'static str,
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
    scale_prior: Json,
    prior: Json,
    probe: Json,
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
    Ok(Role {
        enabled: role.enabled,
        kind: kind.to_string(),
        config,
        path,
    })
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
        let this = Self {
            odometry_scaled,
            scale_prior: json!({"noise": {"type": "diagonal", "sigmas": fe.odometry_scale_sigmas}}),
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
            probe: json!({ "noise": probe_noise }),
            detection,
            prior: json!({"noise": {"type": "diagonal", "sigmas": prior_sigmas}}),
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

    /// A planar covariance as the rows of the state's covariance.
    fn rows(&self, c: &Matrix3<f64>) -> Vec<Vec<f64>> {
        if self.pose3 {
            embed(c, self.oop)
        } else {
            rows3(c)
        }
    }

    fn build(role: &Role, m: Json) -> Result<Box<dyn Factor>, ConfigError> {
        fg_core::registry::build_factor(&role.kind, &role.config, &m).map_err(|e| match e {
            BuildError::Field {
                section: "config",
                path,
                message,
            } => field(format!("{}.config.{path}", role.path), message),
            e => plugin_error(role.path, "measurement", e),
        })
    }

    /// Odometry `z` from `a` to `b`, with its covariance when it differs from the config's.
    pub fn odometry(
        &self,
        a: Key,
        b: Key,
        z: &Pose2,
        cov: Option<&Matrix3<f64>>,
    ) -> Result<Box<dyn Factor>, ConfigError> {
        let mut m = if self.pose3 {
            json!({"keys": [a, b], "z": lift(z)})
        } else if self.odometry_scaled {
            let c = scale_key(a.robot().unwrap_or_default());
            json!({"keys": [a, b, c], "z": z})
        } else {
            json!({"keys": [a, b], "z": z})
        };
        if let Some(c) = cov {
            m["noise"] = json!({"type": "covariance", "matrix": self.rows(c)});
        }
        Self::build(&self.odometry, m)
    }

    pub fn uwb(&self, a: Key, b: Key, range: f64) -> Result<Box<dyn Factor>, ConfigError> {
        Self::build(&self.uwb, json!({"keys": [a, b], "range": range}))
    }

    /// A detection; the range is used when the kind takes one.
    pub fn detection(
        &self,
        observer: Key,
        target: Key,
        bearing: f64,
        range: Option<f64>,
        weight: f64,
    ) -> Result<Box<dyn Factor>, ConfigError> {
        if self.pose3 {
            let z = [bearing.cos(), bearing.sin(), 0.0];
            let mut m = json!({"keys": [observer, target], "z": z, "weight": weight});
            if self.detection_range {
                m["range"] = json!(range.unwrap_or(0.0));
            }
            return Self::build(&self.detection, m);
        }
        let mut m = json!({"keys": [observer, target], "bearing": bearing, "weight": weight});
        if self.detection_range {
            m["range"] = json!(range.unwrap_or(0.0));
        }
        Self::build(&self.detection, m)
    }

    pub fn landmark(
        &self,
        observer: Key,
        landmark: Key,
        range: f64,
        bearing: f64,
    ) -> Result<Box<dyn Factor>, ConfigError> {
        Self::build(
            &self.landmark,
            json!({"keys": [observer, landmark], "range": range, "bearing": bearing}),
        )
    }

    /// The prior `N(1, σ²)` on robot `r`'s odometry scale `[s_forward, s_yaw]`.
    pub fn scale_prior(&self, r: u16) -> Result<Box<dyn Factor>, ConfigError> {
        fg_core::registry::build_factor(
            "prior_point2",
            &self.scale_prior,
            &json!({"key": scale_key(r), "z": [1.0, 1.0]}),
        )
        .map_err(|e| field("front_end.odometry_scale_sigmas", e.to_string()))
    }

    /// A prior on a map landmark.
    pub fn landmark_prior(
        &self,
        key: Key,
        x: f64,
        y: f64,
        sigmas: [f64; 2],
    ) -> Result<Box<dyn Factor>, ConfigError> {
        fg_core::registry::build_factor(
            "prior_point2",
            &json!({"noise": {"type": "diagonal", "sigmas": sigmas}}),
            &json!({"key": key, "z": [x, y]}),
        )
        .map_err(|e| field("source.mrclam.path", format!("landmark map: {e}")))
    }

    /// A body-frame factor (`bearing_pose2`, or `range_bearing_pose2` when detections carry
    /// ranges) with the detection noise at a zero measurement: its residual and Jacobian are
    /// the predicted measurement and `H` for association.
    pub fn body_probe(&self, observer: Key, target: Key) -> Result<Box<dyn Factor>, ConfigError> {
        let (kind, m) = if self.detection_range {
            (
                "range_bearing_pose2",
                json!({"keys": [observer, target], "range": 0.0, "bearing": 0.0, "weight": 1.0}),
            )
        } else {
            (
                "bearing_pose2",
                json!({"keys": [observer, target], "bearing": 0.0, "weight": 1.0}),
            )
        };
        fg_core::registry::build_factor(kind, &self.probe, &m)
            .map_err(|e| field("front_end.detection.config.noise", e.to_string()))
    }

    /// A prior on a pose: the start prior, or a received estimate with its covariance.
    pub fn prior(
        &self,
        key: Key,
        z: &Pose2,
        cov: Option<&Matrix3<f64>>,
    ) -> Result<Box<dyn Factor>, ConfigError> {
        let (kind, mut m) = if self.pose3 {
            ("prior_pose3", json!({"key": key, "z": lift(z)}))
        } else {
            ("prior_pose2", json!({"key": key, "z": z}))
        };
        if let Some(c) = cov {
            m["noise"] = json!({"type": "covariance", "matrix": self.rows(c)});
        }
        fg_core::registry::build_factor(kind, &self.prior, &m)
            .map_err(|e| field("front_end.start_prior_sigmas", e.to_string()))
    }
}
