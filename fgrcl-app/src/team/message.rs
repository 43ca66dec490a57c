//! The team message, schema 1: what robot `j` sends at the start of its keyframe `s`, before
//! its own update at `s`. Everything it carries is grouped in slots by keyframe: slot `u`
//! holds what the sender learned between its keyframes `u − 1` and `u`, i.e.
//! - its odometry increment into `u` (`T_{u−1}⁻¹ T_u`, covariance in the right-perturbation
//!   tangent `[x, y, θ]`),
//! - the UWB ranges it measured at `u` to robots with a higher id (the lower id of a pair
//!   sends the pair's ranges),
//! - the weighted detection factors it associated during its update at `u − 1`.
//!
//! A message `M_j(s)` carries the slots from the oldest one some team mate has not
//! acknowledged (bounded by the sender's window) to `s`, so a lost message costs nothing once
//! a later one arrives, and a steady team sends about one slot per message. It also carries
//! the sender's own pose estimate after its update at `s − 1` with its marginal covariance,
//! its odometry scale estimate, and per team mate the newest step it took from that team
//! mate (`acks`).
//!
//! Encodings: postcard (compact binary, the default on the wire) or JSON (debugging). Both
//! start with the schema version, so a receiver rejects another schema before decoding the
//! rest.

use serde::{Deserialize, Serialize};

/// The schema this build writes and reads.
pub const SCHEMA: u16 = 1;
/// Largest encoded message a receiver accepts (bytes).
pub const MAX_MESSAGE_BYTES: usize = 1 << 16;
/// Largest number of slots in one message.
pub const MAX_SLOTS: usize = 4096;
/// Largest number of robots in a team.
pub const MAX_ROBOTS: usize = 1024;

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Header {
    /// [`SCHEMA`]; always the first field.
    pub schema: u16,
    pub team: String,
    pub robot: u16,
    /// The sender's keyframe `s`.
    pub step: u32,
    /// Time of keyframe `s` on the sender's clock (s since the run's start).
    pub stamp: f64,
    /// Wall-clock time the message was written (ns since the Unix epoch), for latency and
    /// clock-offset diagnostics.
    pub sent_unix_ns: u64,
}

/// `T_{u−1}⁻¹ T_u` as `[x, y, θ]` and its covariance's upper triangle
/// `[xx, xy, xθ, yy, yθ, θθ]`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct OdometryIncrement {
    pub z: [f64; 3],
    pub cov: [f64; 6],
    /// Source steps composed into it.
    pub steps: u32,
    /// The covariance is the sender's own (composed, or given by its source) rather than the
    /// nominal one of the team's configuration.
    pub explicit: bool,
}

/// A range from the sender to robot `to` (`to` > sender) at the slot's keyframe (m).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RangeMeasurement {
    pub to: u16,
    pub range: f64,
}

/// A weighted detection factor between the sender's pose at keyframe `step` and `target`'s
/// pose at the same keyframe: the bearing (rad; world frame for world-frame kinds, else the
/// sender's body frame), the range when the camera measures one, and the association weight.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct DetectionFactor {
    pub step: u32,
    pub target: u16,
    pub bearing: f64,
    pub range: Option<f64>,
    pub weight: f64,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Slot {
    pub step: u32,
    /// None at keyframe 0.
    pub odometry: Option<OdometryIncrement>,
    pub ranges: Vec<RangeMeasurement>,
    pub detections: Vec<DetectionFactor>,
}

/// A pose `[x, y, θ]` with its marginal covariance's upper triangle (as in
/// [`OdometryIncrement`]).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PoseEstimate {
    pub step: u32,
    pub pose: [f64; 3],
    pub cov: [f64; 6],
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TeamMessage {
    pub header: Header,
    /// The registered factor kind of the detection factors (the team's
    /// `front_end.detection.kind`).
    pub detection_kind: String,
    /// `acks[i]`: the newest step of this sender's messages that robot `i` took (own entry
    /// and team mates not heard from: none). One entry per robot of the team.
    pub acks: Vec<Option<u32>>,
    /// Ascending by step, the last one at `header.step`.
    pub slots: Vec<Slot>,
    /// After the sender's update at `header.step − 1` (none at keyframe 0).
    pub estimate: Option<PoseEstimate>,
    /// `[forward, yaw]`, with self-calibrating odometry.
    pub odometry_scale: Option<[f64; 2]>,
    /// The sender restarted without its state and asks for its last pose.
    pub rejoining: bool,
    /// For each rejoining team mate, its own last estimate as this sender received it.
    pub recall: Vec<Recall>,
}

/// A team mate's last broadcast estimate, sent back to it after its restart.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Recall {
    pub robot: u16,
    pub estimate: PoseEstimate,
}

/// How a message is written on the wire.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "snake_case")]
pub enum Encoding {
    #[default]
    Postcard,
    Json,
}

/// Why a received message was rejected; [`MessageError::reason`] is its count key.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum MessageError {
    #[error("message of {0} bytes, more than {MAX_MESSAGE_BYTES}")]
    TooLarge(usize),
    #[error("schema version {found}, this build reads {SCHEMA}")]
    Schema { found: u16 },
    #[error("cannot decode: {0}")]
    Decode(String),
    #[error("message of team `{found}`, this node is in team `{expected}`")]
    Team { found: String, expected: String },
    #[error("sender robot {robot} is not in the roster of {robots}")]
    Roster { robot: u16, robots: usize },
    #[error("the node's own message")]
    Own,
    #[error("detection kind `{found}`, the team uses `{expected}`")]
    Kind { found: String, expected: String },
    #[error("non-finite number in {0}")]
    NonFinite(&'static str),
    #[error("inconsistent: {0}")]
    Inconsistent(String),
}

/// What a receiver checks a message against.
#[derive(Clone, Debug)]
pub struct Receiver {
    pub team: String,
    pub robots: usize,
    /// The receiving robot.
    pub me: usize,
    pub detection_kind: String,
}

impl TeamMessage {
    /// A message of this schema with every part filled in (two slots with odometry, a range and
    /// a detection each, an estimate, a recall): for tests, fuzz seeds and examples.
    pub fn example(detection_kind: &str) -> Self {
        Self {
            header: Header {
                schema: SCHEMA,
                team: "t".into(),
                robot: 0,
                step: 7,
                stamp: 0.35,
                sent_unix_ns: 1,
            },
            detection_kind: detection_kind.into(),
            acks: vec![None, Some(6), Some(5)],
            slots: (6..=7)
                .map(|s| Slot {
                    step: s,
                    odometry: Some(OdometryIncrement {
                        z: [0.05, 0.001, -0.002],
                        cov: [1e-4, 0.0, 0.0, 1e-4, 0.0, 1e-4],
                        steps: 1,
                        explicit: false,
                    }),
                    ranges: vec![RangeMeasurement { to: 1, range: 3.1 }],
                    detections: vec![DetectionFactor {
                        step: s - 1,
                        target: 2,
                        bearing: 0.4,
                        range: Some(2.0),
                        weight: 0.8,
                    }],
                })
                .collect(),
            estimate: Some(PoseEstimate {
                step: 6,
                pose: [1.0, 2.0, 0.1],
                cov: [1e-3, 0.0, 0.0, 1e-3, 0.0, 1e-4],
            }),
            odometry_scale: None,
            rejoining: false,
            recall: vec![Recall {
                robot: 1,
                estimate: PoseEstimate {
                    step: 3,
                    pose: [0.0, 1.0, 0.0],
                    cov: [1e-3, 0.0, 0.0, 1e-3, 0.0, 1e-4],
                },
            }],
        }
    }

    pub fn encode(&self, encoding: Encoding) -> Vec<u8> {
        encode(self, encoding)
    }

    /// Decodes and validates a message for `rx`.
    pub fn decode(bytes: &[u8], encoding: Encoding, rx: &Receiver) -> Result<Self, MessageError> {
        let m: TeamMessage = decode_versioned(bytes, encoding, SCHEMA, &["header", "schema"])?;
        m.validate(rx)?;
        Ok(m)
    }

    /// The checks every received message passes before it reaches an estimator.
    pub fn validate(&self, rx: &Receiver) -> Result<(), MessageError> {
        let h = &self.header;
        check_schema_and_team((h.schema, SCHEMA), (&h.team, &rx.team))?;
        let sender = h.robot as usize;
        if sender >= rx.robots {
            return Err(MessageError::Roster {
                robot: h.robot,
                robots: rx.robots,
            });
        }
        if sender == rx.me {
            return Err(MessageError::Own);
        }
        if self.detection_kind != rx.detection_kind {
            return Err(MessageError::Kind {
                found: cut(&self.detection_kind),
                expected: rx.detection_kind.clone(),
            });
        }
        let bad = |what: String| Err(MessageError::Inconsistent(what));
        if !h.stamp.is_finite() {
            return Err(MessageError::NonFinite("header.stamp"));
        }
        if self.acks.len() != rx.robots {
            return bad(format!(
                "{} acks for a team of {}",
                self.acks.len(),
                rx.robots
            ));
        }
        if self.acks.iter().any(|a| a.is_some_and(|a| a > h.step)) {
            return bad("an ack newer than the message".into());
        }
        if self.slots.is_empty() || self.slots.len() > MAX_SLOTS {
            return bad(format!("{} slots", self.slots.len()));
        }
        if self.slots.windows(2).any(|w| w[0].step >= w[1].step)
            || self.slots.last().map(|s| s.step) != Some(h.step)
        {
            return bad("slots not ascending to the message's step".into());
        }
        for s in &self.slots {
            if let Some(o) = &s.odometry {
                if !o.z.iter().chain(&o.cov).all(|v| v.is_finite()) {
                    return Err(MessageError::NonFinite("odometry"));
                }
                if !covariance_ok(&o.cov) {
                    return bad(format!("odometry covariance at step {}", s.step));
                }
            }
            for r in &s.ranges {
                if !r.range.is_finite() {
                    return Err(MessageError::NonFinite("ranges"));
                }
                if r.to as usize >= rx.robots || r.to <= h.robot || r.range < 0.0 {
                    return bad(format!("range to {} of {} m", r.to, r.range));
                }
            }
            for d in &s.detections {
                let finite = d.bearing.is_finite()
                    && d.weight.is_finite()
                    && d.range.is_none_or(|r| r.is_finite());
                if !finite {
                    return Err(MessageError::NonFinite("detections"));
                }
                if d.target as usize >= rx.robots
                    || d.target == h.robot
                    || d.step >= s.step
                    || !(0.0..=1.0).contains(&d.weight)
                    || d.range.is_some_and(|r| r < 0.0)
                {
                    return bad(format!(
                        "detection of {} at step {} in slot {}",
                        d.target, d.step, s.step
                    ));
                }
            }
        }
        if let Some(e) = &self.estimate {
            if !e.pose.iter().chain(&e.cov).all(|v| v.is_finite()) {
                return Err(MessageError::NonFinite("estimate"));
            }
            if e.step.checked_add(1) != Some(h.step) || !covariance_ok(&e.cov) {
                return bad("estimate".into());
            }
        }
        if self.recall.len() > rx.robots {
            return bad(format!("{} recalls", self.recall.len()));
        }
        for r in &self.recall {
            let e = &r.estimate;
            if !e.pose.iter().chain(&e.cov).all(|v| v.is_finite()) {
                return Err(MessageError::NonFinite("recall"));
            }
            if r.robot as usize >= rx.robots || e.step > h.step || !covariance_ok(&e.cov) {
                return bad(format!("recall of robot {}", r.robot));
            }
        }
        if let Some(c) = &self.odometry_scale {
            if !c.iter().all(|v| v.is_finite()) {
                return Err(MessageError::NonFinite("odometry_scale"));
            }
        }
        Ok(())
    }

    /// The slot of keyframe `u`, if carried.
    pub fn slot(&self, u: usize) -> Option<&Slot> {
        let u = u32::try_from(u).ok()?;
        self.slots
            .binary_search_by_key(&u, |s| s.step)
            .ok()
            .map(|i| &self.slots[i])
    }

    pub fn sender(&self) -> usize {
        self.header.robot as usize
    }

    pub fn step(&self) -> usize {
        self.header.step as usize
    }
}

/// Now, in ns since the Unix epoch (0 if the clock is before it).
pub fn unix_ns() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos().min(u64::MAX as u128) as u64)
}

/// Writes a message on the wire.
pub(crate) fn encode<T: Serialize>(m: &T, encoding: Encoding) -> Vec<u8> {
    match encoding {
        // Writing plain data to a Vec cannot fail.
        Encoding::Postcard => postcard::to_allocvec(m).unwrap_or_default(),
        Encoding::Json => serde_json::to_vec(m).unwrap_or_default(),
    }
}

/// Decodes a message whose first field is its schema version (in JSON, at `json_schema`):
/// another version is rejected before the rest is decoded; at most [`MAX_MESSAGE_BYTES`].
pub(crate) fn decode_versioned<T: serde::de::DeserializeOwned>(
    bytes: &[u8],
    encoding: Encoding,
    schema: u16,
    json_schema: &[&str],
) -> Result<T, MessageError> {
    if bytes.len() > MAX_MESSAGE_BYTES {
        return Err(MessageError::TooLarge(bytes.len()));
    }
    match encoding {
        Encoding::Postcard => {
            let (found, _) = postcard::take_from_bytes::<u16>(bytes)
                .map_err(|e| MessageError::Decode(e.to_string()))?;
            if found != schema {
                return Err(MessageError::Schema { found });
            }
            let (m, rest) = postcard::take_from_bytes(bytes)
                .map_err(|e| MessageError::Decode(e.to_string()))?;
            if !rest.is_empty() {
                return Err(MessageError::Decode(format!(
                    "{} bytes after the message",
                    rest.len()
                )));
            }
            Ok(m)
        }
        Encoding::Json => {
            let v: serde_json::Value =
                serde_json::from_slice(bytes).map_err(|e| MessageError::Decode(e.to_string()))?;
            let found = json_schema.iter().fold(&v, |v, k| &v[*k]).as_u64();
            if found != Some(schema as u64) {
                let found = found.map_or(u16::MAX, |s| s.min(u16::MAX as u64) as u16);
                return Err(MessageError::Schema { found });
            }
            serde_json::from_value(v).map_err(|e| MessageError::Decode(e.to_string()))
        }
    }
}

/// The first checks of a received message: its schema `(found, expected)`, and its team
/// `(found, the receiver's)`.
pub(crate) fn check_schema_and_team(
    schema: (u16, u16),
    team: (&str, &str),
) -> Result<(), MessageError> {
    if schema.0 != schema.1 {
        return Err(MessageError::Schema { found: schema.0 });
    }
    if team.0 != team.1 {
        return Err(MessageError::Team {
            found: cut(team.0),
            expected: team.1.to_string(),
        });
    }
    Ok(())
}

/// A foreign string cut for an error message.
pub(crate) fn cut(s: &str) -> String {
    if s.chars().count() <= 40 {
        s.to_string()
    } else {
        format!("{}…", s.chars().take(40).collect::<String>())
    }
}

/// The upper triangle `[xx, xy, xθ, yy, yθ, θθ]` has a non-negative diagonal.
fn covariance_ok(c: &[f64; 6]) -> bool {
    c[0] >= 0.0 && c[3] >= 0.0 && c[5] >= 0.0
}

/// The upper triangle of a symmetric 3×3 matrix.
pub fn upper(m: &nalgebra::Matrix3<f64>) -> [f64; 6] {
    [
        m[(0, 0)],
        m[(0, 1)],
        m[(0, 2)],
        m[(1, 1)],
        m[(1, 2)],
        m[(2, 2)],
    ]
}

/// The symmetric 3×3 matrix of an upper triangle.
pub fn symmetric(c: &[f64; 6]) -> nalgebra::Matrix3<f64> {
    nalgebra::Matrix3::new(c[0], c[1], c[2], c[1], c[3], c[4], c[2], c[4], c[5])
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn rx() -> Receiver {
        Receiver {
            team: "t".into(),
            robots: 3,
            me: 2,
            detection_kind: "bearing_world_pose2".into(),
        }
    }

    fn sample() -> TeamMessage {
        TeamMessage::example("bearing_world_pose2")
    }

    #[test]
    fn round_trips_in_both_encodings() {
        let m = sample();
        for e in [Encoding::Postcard, Encoding::Json] {
            let b = m.encode(e);
            assert_eq!(TeamMessage::decode(&b, e, &rx()).unwrap(), m);
        }
        // Compact: the floats are 8 bytes each (45 here), the rest about 60.
        let n = m.encode(Encoding::Postcard).len();
        assert!(n < 45 * 8 + 100, "{n} bytes");
        assert_eq!(m.slot(6).unwrap().step, 6);
        assert!(m.slot(5).is_none());
    }

    #[test]
    fn foreign_and_bad_messages_are_rejected_with_their_reason() {
        let reason = |m: &TeamMessage| {
            TeamMessage::decode(&m.encode(Encoding::Postcard), Encoding::Postcard, &rx())
                .unwrap_err()
                .reason()
        };
        let mut m = sample();
        m.header.team = "other".into();
        assert_eq!(reason(&m), "message.rejected.other_team");
        let mut m = sample();
        m.header.robot = 3;
        assert_eq!(reason(&m), "message.rejected.not_in_roster");
        let mut m = sample();
        m.header.robot = 2;
        assert_eq!(reason(&m), "message.rejected.own");
        let mut m = sample();
        m.header.schema = 2;
        assert_eq!(reason(&m), "message.rejected.schema");
        let mut m = sample();
        m.slots[0].odometry.as_mut().unwrap().z[2] = f64::NAN;
        assert_eq!(reason(&m), "message.rejected.non_finite");
        let mut m = sample();
        m.slots[1].detections[0].weight = f64::INFINITY;
        assert_eq!(reason(&m), "message.rejected.non_finite");
        let mut m = sample();
        m.slots[1].detections[0].target = 0;
        assert_eq!(reason(&m), "message.rejected.inconsistent");
        let mut m = sample();
        m.slots.swap(0, 1);
        assert_eq!(reason(&m), "message.rejected.inconsistent");
        let mut m = sample();
        m.acks.pop();
        assert_eq!(reason(&m), "message.rejected.inconsistent");
        let mut m = sample();
        m.detection_kind = "bearing_pose2".into();
        assert_eq!(reason(&m), "message.rejected.detection_kind");
        // Every truncation is malformed, never a panic.
        let b = sample().encode(Encoding::Postcard);
        for n in 0..b.len() {
            let e = TeamMessage::decode(&b[..n], Encoding::Postcard, &rx()).unwrap_err();
            assert_eq!(e.reason(), "message.rejected.malformed", "{n} bytes");
        }
        let mut long = b.clone();
        long.push(0);
        assert!(TeamMessage::decode(&long, Encoding::Postcard, &rx()).is_err());
        let huge = vec![0u8; MAX_MESSAGE_BYTES + 1];
        assert_eq!(
            TeamMessage::decode(&huge, Encoding::Postcard, &rx())
                .unwrap_err()
                .reason(),
            "message.rejected.too_large"
        );
        let json = br#"{"header":{"schema":9}}"#;
        assert_eq!(
            TeamMessage::decode(json, Encoding::Json, &rx())
                .unwrap_err()
                .reason(),
            "message.rejected.schema"
        );
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(3000))]

        /// The decoder's fuzz test: random bytes, and a valid message with random bytes
        /// overwritten, inserted or cut, never panic; what decodes passes validation.
        #[test]
        fn the_decoder_survives_arbitrary_bytes(
            noise in proptest::collection::vec(any::<u8>(), 0..400),
            edits in proptest::collection::vec((any::<u16>(), any::<u8>(), 0u8..3), 0..8),
        ) {
            for e in [Encoding::Postcard, Encoding::Json] {
                if let Ok(m) = TeamMessage::decode(&noise, e, &rx()) {
                    prop_assert!(m.validate(&rx()).is_ok());
                }
                let mut b = sample().encode(e);
                for &(at, v, op) in &edits {
                    let i = at as usize % (b.len() + 1);
                    match op {
                        0 if i < b.len() => b[i] = v,
                        1 => b.insert(i, v),
                        _ => b.truncate(i),
                    }
                }
                if let Ok(m) = TeamMessage::decode(&b, e, &rx()) {
                    prop_assert!(m.validate(&rx()).is_ok());
                    prop_assert!(m.slots.len() <= MAX_SLOTS);
                }
            }
        }
    }
}
