//! The FG-RCL configuration: one TOML file names the source, the front end's factor kinds,
//! the association method, the solver, the communication model, the faults and the outputs.
//! Every field has a default ([`DEFAULT_TOML`] prints them with their documentation); any
//! field can be overridden with `--set path=value`. Errors name the config path.

use std::path::{Path, PathBuf};

use fg_core::text::clip_words;
use serde::{Deserialize, Serialize};

pub(crate) use crate::error::{check_sigma, field, plugin_error};
pub use crate::error::{ConfigError, MAX_SIGMA};
pub use source::SourceConfig;

mod source;
mod validate;

/// A check of the configuration made by the module or crate that reads a section (the front
/// end builds its factor kinds, say), run by [`Config::validate`] after the configuration's
/// own checks, so that a run cannot fail later on what a check could have named.
pub struct Check {
    /// The section checked.
    pub section: &'static str,
    pub check: fn(&Config) -> Result<(), ConfigError>,
}

fg_core::inventory::collect!(Check);

#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Config {
    pub source: SourceConfig,
    pub front_end: FrontEndConfig,
    pub association: AssociationConfig,
    pub back_end: BackEndConfig,
    pub communication: CommunicationConfig,
    pub team: TeamConfig,
    pub faults: Vec<Fault>,
    pub output: OutputConfig,
}

/// The team: its name on the network and the known start poses (the gauge).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TeamConfig {
    /// Messages of another team are rejected; on Zenoh the name is part of every key.
    pub name: String,
    /// Every robot's start pose `[x, y, θ]`, robot 0 first; empty: the source's poses at the
    /// first keyframe.
    pub start_poses: Vec<[f64; 3]>,
}

impl Default for TeamConfig {
    fn default() -> Self {
        Self {
            name: "fgrcl".into(),
            start_poses: Vec::new(),
        }
    }
}

/// A factor kind chosen for one sensor role, with its plugin settings.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FactorRole {
    pub enabled: bool,
    /// A registered factor kind (`fgrcl plugins`); empty: the role's default.
    pub kind: String,
    /// The kind's settings; fields left out take the source's sensor noise and the kind's
    /// defaults.
    pub config: serde_json::Value,
}

impl Default for FactorRole {
    fn default() -> Self {
        Self::new("")
    }
}

impl FactorRole {
    fn new(kind: &str) -> Self {
        Self {
            enabled: true,
            kind: kind.into(),
            config: serde_json::Value::Object(Default::default()),
        }
    }
}

#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum UwbAttach {
    /// Every range attaches to the keyframe nearest in time (positions taken as simultaneous).
    #[default]
    Nearest,
    /// Only ranges taken at a keyframe's time are used; the others are counted and rejected.
    Synchronous,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FrontEndConfig {
    /// A keyframe every this many odometry steps; odometry between keyframes is composed
    /// with its covariance propagated.
    pub keyframe_every: usize,
    pub uwb_attach: UwbAttach,
    pub odometry: FactorRole,
    pub uwb: FactorRole,
    pub detection: FactorRole,
    /// Known-map landmark observations (sources with a map).
    pub landmark: FactorRole,
    /// Gate probability of a landmark observation: the χ² quantile (2 degrees of freedom) on
    /// its innovation at the predicted pose; 1 disables the gate.
    pub landmark_gate: f64,
    /// σ (m, m, rad) of the prior on every robot's known start pose (the gauge).
    pub start_prior_sigmas: [f64; 3],
    /// Pose3 state: σ of roll, pitch (rad) and z (m) in the odometry and priors.
    pub out_of_plane_sigma: f64,
    /// Odometry kinds with a scale variable (`between_pose2_scaled`): σ of the prior on every
    /// robot's `[forward, yaw]` scale, centred on 1.
    pub odometry_scale_sigmas: [f64; 2],
}

impl Default for FrontEndConfig {
    fn default() -> Self {
        Self {
            keyframe_every: 1,
            uwb_attach: UwbAttach::Nearest,
            odometry: FactorRole::new("between_pose2"),
            uwb: FactorRole::new("range_pose2"),
            detection: FactorRole::new("bearing_world_pose2"),
            landmark: FactorRole::new("range_bearing_landmark2"),
            landmark_gate: 0.999,
            start_prior_sigmas: [0.01, 0.01, 0.001],
            out_of_plane_sigma: 0.001,
            odometry_scale_sigmas: [0.1, 0.1],
        }
    }
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct AssociationConfig {
    /// A registered associator (`jpda`, `gnn`, `pda`, `none`, `oracle`).
    pub method: String,
    /// The method's settings.
    pub settings: serde_json::Value,
    /// Probability that a robot inside the field of view is detected.
    pub p_d: f64,
    /// Gate probability; 1 disables the gate.
    pub p_g: f64,
    /// Clutter detections per radian of bearing.
    pub clutter_density: f64,
    pub weight_rule: fg_assoc::weights::WeightRule,
    /// Detection factors with a weight at or below this are not added.
    pub min_weight: f64,
    /// A robot is a target of a scan when its predicted bearing lies inside the field of view
    /// widened by this many predicted standard deviations (and within range).
    pub fov_margin_sigmas: f64,
    /// Static clutter tracks (`estimator/clutter.rs`).
    pub clutter_tracks: ClutterTrackConfig,
}

/// The settings of the static clutter tracks (off by default).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ClutterTrackConfig {
    /// Keep static clutter tracks (needs detections with a range).
    pub enabled: bool,
    /// Hits with no team mate's estimate within `mate_radius` of the point before a track is
    /// a target of the association (a team mate standing still is not clutter).
    pub confirm_hits: u32,
    /// How near a team mate's estimated position keeps a hit from counting (m).
    pub mate_radius: f64,
    /// Keyframes without a hit before a track is dropped.
    pub max_age_steps: usize,
    /// Gate probability of merging a detection into a track (χ², 2 dof).
    pub merge_gate: f64,
    /// `g` (m): a track's covariance is `Σ + (1 + a) g² I` after `a` keyframes without a
    /// hit, for the jitter and drift of the observer's own estimate.
    pub growth_sigma: f64,
    /// Tracks kept at most per observer (the oldest hit is dropped first).
    pub max_tracks: usize,
}

impl Default for ClutterTrackConfig {
    fn default() -> Self {
        Self {
            enabled: false,
            confirm_hits: 3,
            mate_radius: 0.5,
            max_age_steps: 25,
            merge_gate: 0.99,
            growth_sigma: 0.1,
            max_tracks: 128,
        }
    }
}

impl Default for AssociationConfig {
    fn default() -> Self {
        Self {
            method: "jpda".into(),
            settings: serde_json::Value::Object(Default::default()),
            p_d: 0.9,
            p_g: 0.99,
            clutter_density: 1.0,
            weight_rule: fg_assoc::weights::WeightRule::Combined,
            min_weight: 0.01,
            fov_margin_sigmas: 2.0,
            clutter_tracks: ClutterTrackConfig::default(),
        }
    }
}

#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Initialization {
    /// New poses start at the origin (the paper's setting).
    #[default]
    Zero,
    /// New poses start at the previous estimate composed with the odometry.
    DeadReckoning,
}

/// The pose variables of the estimator.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum StateKind {
    /// Pose2 `(x, y, θ)`.
    #[default]
    Pose2,
    /// Pose3 on the ground plane: the planar roles' kinds become their 3-D counterparts
    /// (`between_pose3`, `range_pose3`, `direction_world`/`direction_body`, and
    /// `range_direction_pose3` for `range_bearing_pose2`), with `front_end.out_of_plane_sigma`
    /// on roll, pitch and z; use the
    /// `constrained` solver with the `planar` constraint to hold the plane exactly.
    Pose3,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct BackEndConfig {
    /// `pose2` or `pose3`.
    pub state: StateKind,
    /// A registered solver (`gauss-newton`, `levenberg-marquardt`, `constrained`).
    pub solver: String,
    pub settings: serde_json::Value,
    /// Keyframes in the sliding window (m).
    pub window: usize,
    pub initialization: Initialization,
    /// Marginalise the keyframes leaving the window (true) or drop them (false).
    pub marginalize: bool,
    /// The batch window or the incremental smoother.
    pub smoother: SmootherKind,
    /// Settings of the incremental smoother.
    pub incremental: fg_solvers::IncrementalSettings,
    /// The marginal priors' Jacobian, in both smoothers.
    pub prior_jacobian: fg_factors::linearized_prior::PriorJacobian,
}

/// Which sliding window the estimators run.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "snake_case")]
pub enum SmootherKind {
    /// The window re-solved by `back_end.solver` at every keyframe.
    #[default]
    Batch,
    /// The window kept factorised and relinearised where the estimate moved.
    Incremental,
}

impl Default for BackEndConfig {
    fn default() -> Self {
        Self {
            state: StateKind::Pose2,
            solver: "gauss-newton".into(),
            settings: serde_json::Value::Object(Default::default()),
            window: 10,
            initialization: Initialization::Zero,
            marginalize: true,
            smoother: SmootherKind::Batch,
            incremental: fg_solvers::IncrementalSettings::default(),
            prior_jacobian: fg_factors::linearized_prior::PriorJacobian::Transported,
        }
    }
}

/// The team split into groups over `[start, end)` seconds (a robot in no group is alone).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Partition {
    pub groups: Vec<Vec<usize>>,
    pub start: f64,
    pub end: f64,
}

/// A robot's broadcast lost over `[start, end)` seconds.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Outage {
    pub robot: usize,
    pub start: f64,
    pub end: f64,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CommunicationConfig {
    /// Probability that one message from one robot to another is lost.
    pub loss_probability: f64,
    /// Keyframes between sending and receiving.
    pub delay_steps: usize,
    /// A robot whose newest data received is older than this many keyframes leaves the
    /// available set; it returns when its messages resume.
    pub timeout_steps: usize,
    pub outages: Vec<Outage>,
    /// The team split: no message crosses between the groups over `[start, end)` seconds.
    pub partitions: Vec<Partition>,
    /// Added to the source's seed for the loss draws.
    pub seed_offset: u64,
}

impl Default for CommunicationConfig {
    fn default() -> Self {
        Self {
            loss_probability: 0.0,
            delay_steps: 0,
            timeout_steps: 5,
            outages: Vec::new(),
            partitions: Vec::new(),
            seed_offset: 1000,
        }
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Sensor {
    Uwb,
    Camera,
}

/// An injected fault over `[start, end)` seconds; `robots` empty means every robot.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case", deny_unknown_fields)]
pub enum Fault {
    /// A sensor off.
    SensorOff {
        sensor: Sensor,
        #[serde(default)]
        robots: Vec<usize>,
        start: f64,
        end: f64,
    },
    /// A robot leaves the available set: its broadcast stops and the others reject their
    /// measurements of it.
    Leave { robot: usize, start: f64, end: f64 },
    /// Extra clutter detections per keyframe, uniform over the field of view.
    ClutterBurst {
        #[serde(default)]
        robots: Vec<usize>,
        start: f64,
        end: f64,
        extra: usize,
    },
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct OutputConfig {
    pub dir: PathBuf,
    /// TUM trajectory files per run and robot.
    pub tum: bool,
    /// SVG and PNG plots.
    pub plots: bool,
}

impl Default for OutputConfig {
    fn default() -> Self {
        Self {
            dir: PathBuf::from("fgrcl-out"),
            tum: true,
            plots: true,
        }
    }
}

/// The complete default configuration, with the documentation of every field.
pub const DEFAULT_TOML: &str = include_str!("default_config.toml");

fn path_error<E: std::fmt::Display>(e: serde_path_to_error::Error<E>) -> ConfigError {
    let path = e.path().to_string();
    field(
        if path == "." { String::new() } else { path },
        e.into_inner().to_string(),
    )
}

impl Config {
    /// Reads a TOML file (or the default when `file` is `None`), applies `--set` overrides
    /// and validates.
    pub fn load(file: Option<&Path>, sets: &[String]) -> Result<Self, ConfigError> {
        let (name, text) = match file {
            Some(p) => (
                p.display().to_string(),
                std::fs::read_to_string(p).map_err(|e| ConfigError::Io {
                    file: p.display().to_string(),
                    message: e.to_string(),
                })?,
            ),
            None => ("<default>".into(), DEFAULT_TOML.to_string()),
        };
        let base = file.and_then(Path::parent);
        Self::from_toml_in(&name, &text, base, sets)
    }

    pub fn from_toml(name: &str, text: &str, sets: &[String]) -> Result<Self, ConfigError> {
        Self::from_toml_in(name, text, None, sets)
    }

    /// As [`Config::from_toml`], with the file's relative dataset paths resolved against
    /// `base` (the file's folder) before the `--set` overrides, whose paths stay relative to
    /// the working directory.
    fn from_toml_in(
        name: &str,
        text: &str,
        base: Option<&Path>,
        sets: &[String],
    ) -> Result<Self, ConfigError> {
        let mut table: toml::Table =
            toml::from_str(fg_core::text::strip_bom(text)).map_err(|e| ConfigError::Syntax {
                file: name.into(),
                message: clip_words(&e.to_string()),
            })?;
        if let Some(base) = base {
            source::resolve_paths(&mut table, base);
        }
        for s in sets {
            apply_set(&mut table, s)?;
        }
        let mut c: Config =
            serde_path_to_error::deserialize(toml::Value::Table(table)).map_err(path_error)?;
        c.source.canonicalize()?;
        c.validate()?;
        Ok(c)
    }

    /// The configuration with `path=value` overrides applied (and validated once).
    pub fn with_sets(&self, sets: &[String]) -> Result<Self, ConfigError> {
        let text = toml::to_string(self).map_err(|e| field("", e.to_string()))?;
        Self::from_toml("<config>", &text, sets)
    }
}

/// Applies one `path=value` override; the value is read as TOML (`0.3`, `true`, `"x"`,
/// `[1, 2]`), or as a bare string when it is not TOML.
pub fn apply_set(table: &mut toml::Table, set: &str) -> Result<(), ConfigError> {
    let (path, raw) = set
        .split_once('=')
        .ok_or_else(|| field(set, "expected path=value"))?;
    let path = path.trim();
    let value: toml::Value = match toml::from_str::<toml::Table>(&format!("v = {raw}")) {
        Ok(mut t) => t.remove("v").unwrap_or(toml::Value::String(raw.into())),
        Err(_) => toml::Value::String(raw.trim().into()),
    };
    let parts: Vec<&str> = path.split('.').collect();
    if parts.iter().any(|p| p.is_empty()) {
        return Err(field(path, "empty path component"));
    }
    let mut t = table;
    for (i, p) in parts.iter().enumerate() {
        if i + 1 == parts.len() {
            t.insert((*p).to_string(), value);
            return Ok(());
        }
        let entry = t
            .entry((*p).to_string())
            .or_insert_with(|| toml::Value::Table(Default::default()));
        t = match entry {
            toml::Value::Table(t) => t,
            _ => {
                return Err(field(
                    parts[..=i].join("."),
                    "is not a table, cannot set a field inside it",
                ))
            }
        };
    }
    Ok(())
}

#[cfg(test)]
mod tests;
