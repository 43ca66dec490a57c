//! The team message's decoder as a fuzz target: a valid message of three robots, encoded in
//! both encodings, is the corpus; an input's first byte picks the encoding.

use fgrcl_app::team::message::{Encoding, Receiver, TeamMessage};

use crate::targets::Outcome;

fn receiver() -> Receiver {
    Receiver {
        team: "t".into(),
        robots: 3,
        me: 2,
        detection_kind: "range_bearing_pose2".into(),
    }
}

fn sample() -> TeamMessage {
    TeamMessage::example("range_bearing_pose2")
}

/// A seed is the encoding's byte (0 postcard, 1 JSON), then the encoded message.
pub fn seeds() -> Vec<Vec<u8>> {
    let m = sample();
    [(0u8, Encoding::Postcard), (1, Encoding::Json)]
        .into_iter()
        .map(|(b, e)| [vec![b], m.encode(e)].concat())
        .collect()
}

pub fn run(b: &[u8]) -> Outcome {
    let Some((&first, rest)) = b.split_first() else {
        return Outcome::Rejected;
    };
    let encoding = match first % 2 {
        0 => Encoding::Postcard,
        _ => Encoding::Json,
    };
    match TeamMessage::decode(rest, encoding, &receiver()) {
        Ok(m) => {
            // What was accepted encodes and decodes to itself.
            let again = TeamMessage::decode(&m.encode(encoding), encoding, &receiver());
            assert!(
                again.as_ref() == Ok(&m),
                "a decoded message does not round-trip"
            );
            Outcome::Accepted
        }
        Err(_) => Outcome::Rejected,
    }
}

/// The live sensor streams' decoder: one message of each stream is the corpus; an input's
/// first byte picks the encoding and the stream it arrives on.
pub mod sensors {
    use fgrcl_app::team::message::Encoding;
    use fgrcl_app::team::sensors::{
        SensorBody, SensorMessage, SensorReceiver, Stream, SENSOR_SCHEMA,
    };

    use crate::targets::Outcome;

    fn receiver() -> SensorReceiver {
        SensorReceiver {
            team: "t".into(),
            robots: 3,
            me: 1,
            landmarks: 2,
        }
    }

    fn bodies() -> [(Stream, SensorBody); 4] {
        SensorBody::examples()
    }

    fn pick(b: u8) -> (Encoding, Stream) {
        let e = if b.is_multiple_of(2) {
            Encoding::Postcard
        } else {
            Encoding::Json
        };
        (e, Stream::ALL[(b as usize / 2) % 3])
    }

    /// A seed is the byte naming the encoding and stream, then the encoded message.
    pub fn seeds() -> Vec<Vec<u8>> {
        let mut out = Vec::new();
        for (stream, body) in bodies() {
            let m = SensorMessage {
                schema: SENSOR_SCHEMA,
                team: "t".into(),
                robot: 1,
                time: 0.5,
                body,
            };
            for b in 0u8..6 {
                let (e, s) = pick(b);
                if s == stream {
                    out.push([vec![b], m.encode(e)].concat());
                }
            }
        }
        out
    }

    pub fn run(b: &[u8]) -> Outcome {
        let Some((&first, rest)) = b.split_first() else {
            return Outcome::Rejected;
        };
        let (e, s) = pick(first);
        match SensorMessage::decode(rest, e, s, &receiver()) {
            Ok(m) => {
                let again = SensorMessage::decode(&m.encode(e), e, s, &receiver());
                assert!(
                    again.as_ref() == Ok(&m),
                    "a decoded message does not round-trip"
                );
                Outcome::Accepted
            }
            Err(_) => Outcome::Rejected,
        }
    }
}
