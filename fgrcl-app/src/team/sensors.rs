//! Live sensor input, schema 1: one robot's own sensors as its node reads them from the
//! transport (a driver stack, a bridge from ROS 2, or `fgrcl replay`). Three streams per
//! robot `R`, each on its own key and in time order:
//! - `fgrcl/<team>/robot/<R>/sensor/odometry`: [`SensorBody::Odometry`], the increment
//!   `T_{seq−1}⁻¹ T_seq` (`[x, y, θ]`, covariance upper triangle in the right-perturbation
//!   tangent), `seq` counting from 0 (the start: a zero increment) without gaps;
//! - `.../sensor/uwb`: [`SensorBody::Range`], a range to a team mate at `time`;
//! - `.../sensor/camera`: [`SensorBody::Frame`], the anonymous detections (bearing in the
//!   body frame, range when measured) and landmark observations of the frame taken at
//!   odometry step `seq`.
//!
//! On every key, [`SensorBody::Tick`] says that nothing more before `time` will come (a
//! driver's heartbeat when it has nothing to report) and [`SensorBody::End`] that the
//! stream ended. `time` is seconds since the team's start on the team's clock. A keyframe is
//! every `front_end.keyframe_every` odometry steps; a range belongs to the keyframe nearest
//! in time.

use serde::{Deserialize, Serialize};

use super::message::{check_schema_and_team, decode_versioned, encode, Encoding, MessageError};

/// The sensor schema this build writes and reads.
pub const SENSOR_SCHEMA: u16 = 1;
/// Largest number of detections or landmark observations in one frame.
pub const MAX_FRAME_ITEMS: usize = 4096;

/// The three streams of a robot.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Stream {
    Odometry,
    Uwb,
    Camera,
}

impl Stream {
    pub const ALL: [Stream; 3] = [Stream::Odometry, Stream::Uwb, Stream::Camera];

    /// The last part of its key.
    pub fn name(self) -> &'static str {
        match self {
            Stream::Odometry => "odometry",
            Stream::Uwb => "uwb",
            Stream::Camera => "camera",
        }
    }

    pub fn of_name(s: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|x| x.name() == s)
    }

    /// The stream its measurements are counted in.
    pub fn counted_as(self) -> crate::counts::Sensed {
        use crate::counts::Sensed;
        match self {
            Stream::Odometry => Sensed::Odometry,
            Stream::Uwb => Sensed::Uwb,
            Stream::Camera => Sensed::Detection,
        }
    }
}

/// One anonymous camera detection in the body frame.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SensedDetection {
    pub bearing: f64,
    pub range: Option<f64>,
    /// The robot it really is, when the source knows it (a recording with ground truth: for
    /// the oracle association and the identity figures); a live camera leaves it out.
    pub truth: Option<u16>,
}

/// An observation of map landmark `landmark` (range m, bearing rad in the body frame).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SensedLandmark {
    pub landmark: u32,
    pub range: f64,
    pub bearing: f64,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum SensorBody {
    Odometry {
        seq: u32,
        z: [f64; 3],
        cov: [f64; 6],
        /// The covariance is the driver's own rather than the configuration's nominal one.
        explicit: bool,
    },
    Range {
        peer: u16,
        range: f64,
    },
    Frame {
        seq: u32,
        detections: Vec<SensedDetection>,
        landmarks: Vec<SensedLandmark>,
    },
    Tick,
    End,
}

impl SensorBody {
    /// One body of each stream (a camera frame with a detection and a landmark, odometry, a
    /// UWB range, a tick): for tests, fuzz seeds and examples.
    pub fn examples() -> [(Stream, SensorBody); 4] {
        [
            (
                Stream::Camera,
                SensorBody::Frame {
                    seq: 3,
                    detections: vec![SensedDetection {
                        bearing: 0.1,
                        range: Some(2.0),
                        truth: Some(0),
                    }],
                    landmarks: vec![SensedLandmark {
                        landmark: 1,
                        range: 3.0,
                        bearing: -0.2,
                    }],
                },
            ),
            (
                Stream::Odometry,
                SensorBody::Odometry {
                    seq: 1,
                    z: [0.1, 0.0, 0.01],
                    cov: [1e-4, 0.0, 0.0, 1e-4, 0.0, 1e-5],
                    explicit: false,
                },
            ),
            (
                Stream::Uwb,
                SensorBody::Range {
                    peer: 2,
                    range: 4.0,
                },
            ),
            (Stream::Uwb, SensorBody::Tick),
        ]
    }
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SensorMessage {
    /// [`SENSOR_SCHEMA`]; always the first field.
    pub schema: u16,
    pub team: String,
    pub robot: u16,
    pub time: f64,
    pub body: SensorBody,
}

/// What a node checks a sensor message against.
#[derive(Clone, Debug)]
pub struct SensorReceiver {
    pub team: String,
    pub robots: usize,
    pub me: usize,
    pub landmarks: usize,
}

impl SensorMessage {
    pub fn encode(&self, encoding: Encoding) -> Vec<u8> {
        encode(self, encoding)
    }

    /// Decodes and validates a message on stream `on` for `rx`.
    pub fn decode(
        bytes: &[u8],
        encoding: Encoding,
        on: Stream,
        rx: &SensorReceiver,
    ) -> Result<Self, MessageError> {
        let m: SensorMessage = decode_versioned(bytes, encoding, SENSOR_SCHEMA, &["schema"])?;
        m.validate(on, rx)?;
        Ok(m)
    }

    fn validate(&self, on: Stream, rx: &SensorReceiver) -> Result<(), MessageError> {
        check_schema_and_team((self.schema, SENSOR_SCHEMA), (&self.team, &rx.team))?;
        if self.robot as usize != rx.me {
            return Err(MessageError::Inconsistent(format!(
                "sensor message of robot {} on robot {}'s key",
                self.robot, rx.me
            )));
        }
        if !(self.time.is_finite() && self.time >= 0.0) {
            return Err(MessageError::NonFinite("time"));
        }
        let bad = |what: String| Err(MessageError::Inconsistent(what));
        let finite = |v: &[f64]| v.iter().all(|x| x.is_finite());
        let stream = match &self.body {
            SensorBody::Odometry { z, cov, .. } => {
                if !finite(z) || !finite(cov) {
                    return Err(MessageError::NonFinite("odometry"));
                }
                if cov[0] < 0.0 || cov[3] < 0.0 || cov[5] < 0.0 {
                    return bad("odometry covariance with a negative variance".into());
                }
                Some(Stream::Odometry)
            }
            SensorBody::Range { peer, range } => {
                if !(range.is_finite() && *range >= 0.0) {
                    return Err(MessageError::NonFinite("range"));
                }
                let p = *peer as usize;
                if p >= rx.robots || p == rx.me {
                    return bad(format!("range to robot {p}, not a team mate"));
                }
                Some(Stream::Uwb)
            }
            SensorBody::Frame {
                detections,
                landmarks,
                ..
            } => {
                if detections.len() > MAX_FRAME_ITEMS || landmarks.len() > MAX_FRAME_ITEMS {
                    return bad(format!("more than {MAX_FRAME_ITEMS} items in a frame"));
                }
                for d in detections {
                    let range_ok = d.range.is_none_or(|r| r.is_finite() && r >= 0.0);
                    if !d.bearing.is_finite() || !range_ok {
                        return Err(MessageError::NonFinite("detection"));
                    }
                    if d.truth.is_some_and(|t| t as usize >= rx.robots) {
                        return bad("detection of a robot not in the roster".into());
                    }
                }
                for l in landmarks {
                    if !(l.range.is_finite() && l.range >= 0.0 && l.bearing.is_finite()) {
                        return Err(MessageError::NonFinite("landmark"));
                    }
                    if l.landmark as usize >= rx.landmarks {
                        return bad(format!("landmark {} not in the map", l.landmark));
                    }
                }
                Some(Stream::Camera)
            }
            SensorBody::Tick | SensorBody::End => None,
        };
        if stream.is_some_and(|s| s != on) {
            return bad(format!("a {:?} message on the {} key", stream, on.name()));
        }
        Ok(())
    }
}

/// `fgrcl/<team>/robot/<R>/sensor/<stream>`.
pub fn sensor_key(team: &str, robot: usize, s: Stream) -> String {
    format!("fgrcl/{team}/robot/{robot}/sensor/{}", s.name())
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn rx() -> SensorReceiver {
        SensorReceiver {
            team: "t".into(),
            robots: 3,
            me: 1,
            landmarks: 2,
        }
    }

    fn msg(body: SensorBody) -> SensorMessage {
        SensorMessage {
            schema: SENSOR_SCHEMA,
            team: "t".into(),
            robot: 1,
            time: 0.5,
            body,
        }
    }

    fn frame() -> SensorBody {
        SensorBody::examples()[0].1.clone()
    }

    #[test]
    fn round_trips_and_rejects_with_reasons() {
        let good = SensorBody::examples();
        for enc in [Encoding::Postcard, Encoding::Json] {
            for (on, b) in &good {
                let m = msg(b.clone());
                let back = SensorMessage::decode(&m.encode(enc), enc, *on, &rx()).unwrap();
                assert_eq!(back, m);
            }
        }
        let cases: Vec<(Stream, SensorMessage, &str)> = vec![
            (
                Stream::Camera,
                SensorMessage {
                    team: "other".into(),
                    ..msg(frame())
                },
                "message.rejected.other_team",
            ),
            (
                Stream::Camera,
                SensorMessage {
                    schema: 9,
                    ..msg(frame())
                },
                "message.rejected.schema",
            ),
            (
                Stream::Camera,
                SensorMessage {
                    robot: 2,
                    ..msg(frame())
                },
                "message.rejected.inconsistent",
            ),
            (
                Stream::Odometry,
                msg(frame()),
                "message.rejected.inconsistent",
            ),
            (
                Stream::Uwb,
                msg(SensorBody::Range {
                    peer: 1,
                    range: 1.0,
                }),
                "message.rejected.inconsistent",
            ),
            (
                Stream::Uwb,
                msg(SensorBody::Range {
                    peer: 0,
                    range: f64::NAN,
                }),
                "message.rejected.non_finite",
            ),
            (
                Stream::Camera,
                SensorMessage {
                    time: f64::INFINITY,
                    ..msg(frame())
                },
                "message.rejected.non_finite",
            ),
        ];
        for (on, m, why) in cases {
            let e =
                SensorMessage::decode(&m.encode(Encoding::Postcard), Encoding::Postcard, on, &rx())
                    .unwrap_err();
            assert_eq!(e.reason(), why, "{m:?}");
        }
        let mut landmark = msg(frame());
        if let SensorBody::Frame { landmarks, .. } = &mut landmark.body {
            landmarks[0].landmark = 7;
        }
        let bytes = landmark.encode(Encoding::Json);
        assert!(SensorMessage::decode(&bytes, Encoding::Json, Stream::Camera, &rx()).is_err());
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(2000))]
        /// Random and mutated bytes never panic; what decodes is valid.
        #[test]
        fn decoding_never_panics(
            noise in proptest::collection::vec(any::<u8>(), 0..256),
            flips in proptest::collection::vec((any::<usize>(), any::<u8>()), 0..8),
            cut_at in any::<usize>(),
        ) {
            for on in Stream::ALL {
                let _ = SensorMessage::decode(&noise, Encoding::Postcard, on, &rx());
                let _ = SensorMessage::decode(&noise, Encoding::Json, on, &rx());
            }
            let mut bytes = msg(frame()).encode(Encoding::Postcard);
            for (i, x) in flips {
                let n = bytes.len();
                bytes[i % n] ^= x;
            }
            bytes.truncate(cut_at % (bytes.len() + 1));
            if let Ok(m) = SensorMessage::decode(&bytes, Encoding::Postcard, Stream::Camera, &rx()) {
                prop_assert!(m.time.is_finite());
            }
        }
    }
}
