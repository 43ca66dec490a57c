//! Live sensor input: a recording as the sensor messages a robot's drivers would publish
//! ([`recorded_streams`], what `fgrcl replay` sends), and the [`Cutter`] that turns one
//! robot's received sensor messages into its keyframe stream online, by the same rules as
//! [`super::inputs::KeyframeInputs`]: odometry composed over `keyframe_every` steps, a range
//! attached to the nearest keyframe, the camera frame of a keyframe's step.

use std::collections::BTreeMap;

use fg_core::manifold::se2::adjoint2;
use fg_core::Pose2;
use nalgebra::Matrix3;

use super::inputs::{beyond_ends, camera_frames, sensor_off, Odometry, Range, RobotStream};
use super::{Counts, Outcome, Sensed, Why};
use crate::config::{Config, Sensor, UwbAttach};
use crate::scenario::recording::{Detection, LandmarkObservation, Recording};
use crate::team::message::{symmetric, upper};
use crate::team::sensors::{
    SensedDetection, SensedLandmark, SensorBody, SensorMessage, Stream, SENSOR_SCHEMA,
};

/// One sensor message due at `time` on `stream`.
#[derive(Clone, Debug)]
pub struct Timed {
    pub stream: Stream,
    pub message: SensorMessage,
}

/// Per robot, its drivers' messages in time order (a tick on the UWB and camera streams after
/// each step, an end on every stream), with the sensor faults applied as the sensors would:
/// what a `sensor_off` fault removes is not sent but counted here, with the source's own
/// rejections.
pub fn recorded_streams(rec: &Recording, c: &Config) -> (Vec<Vec<Timed>>, Vec<Counts>) {
    let n = rec.truth.len();
    let mut counts = rec.counts.clone();
    counts.resize(n, Counts::default());
    let frames = camera_frames(rec, c);
    let msg = |r: usize, time: f64, stream: Stream, body: SensorBody| Timed {
        stream,
        message: SensorMessage {
            schema: SENSOR_SCHEMA,
            team: c.team.name.clone(),
            robot: r as u16,
            time,
            body,
        },
    };
    let mut out = vec![Vec::new(); n];
    let mut next_range = 0;
    let every = c.front_end.keyframe_every.max(1);
    for (step, &t) in rec.times.iter().enumerate() {
        // The ranges up to this step's time, then the step's odometry and frame, then ticks.
        while let Some(u) = rec.ranges.get(next_range).filter(|u| u.time <= t) {
            next_range += 1;
            let off =
                sensor_off(c, Sensor::Uwb, u.a, u.time) || sensor_off(c, Sensor::Uwb, u.b, u.time);
            for (me, peer) in [(u.a, u.b), (u.b, u.a)] {
                if off {
                    counts[me].add(Outcome::UwbInput, 1);
                    counts[me].add(Outcome::UwbRejectedSensorOff, 1);
                    continue;
                }
                let body = SensorBody::Range {
                    peer: peer as u16,
                    range: u.range,
                };
                out[me].push(msg(me, u.time, Stream::Uwb, body));
            }
        }
        for r in 0..n {
            let (z, cov) = match step {
                0 => (Pose2::identity(), Matrix3::zeros()),
                s => rec.odometry[r][s - 1],
            };
            let body = SensorBody::Odometry {
                seq: step as u32,
                z: [z.t.x, z.t.y, z.theta],
                cov: upper(&cov),
                explicit: rec.odometry_cov_explicit,
            };
            out[r].push(msg(r, t, Stream::Odometry, body));
            let d = &frames[r][step];
            let l = &rec.landmark_observations[r][step];
            if step % every == 0 && sensor_off(c, Sensor::Camera, r, t) {
                for (what, k) in [(Sensed::Detection, d.len()), (Sensed::Landmark, l.len())] {
                    counts[r].add(Outcome::input(what), k);
                    counts[r].add(Outcome::rejected(what, Why::SensorOff), k);
                }
            } else {
                let body = SensorBody::Frame {
                    seq: step as u32,
                    detections: d.iter().map(sensed_detection).collect(),
                    landmarks: l.iter().map(sensed_landmark).collect(),
                };
                out[r].push(msg(r, t, Stream::Camera, body));
            }
            for s in [Stream::Uwb, Stream::Camera] {
                out[r].push(msg(r, t, s, SensorBody::Tick));
            }
        }
    }
    let end = rec.times.last().copied().unwrap_or(0.0);
    for u in &rec.ranges[next_range..] {
        for (me, peer) in [(u.a, u.b), (u.b, u.a)] {
            let body = SensorBody::Range {
                peer: peer as u16,
                range: u.range,
            };
            out[me].push(msg(me, u.time, Stream::Uwb, body));
        }
    }
    for (r, o) in out.iter_mut().enumerate() {
        let last = o.last().map_or(end, |m| m.message.time.max(end));
        for s in Stream::ALL {
            o.push(msg(r, last, s, SensorBody::End));
        }
    }
    (out, counts)
}

fn sensed_detection(d: &Detection) -> SensedDetection {
    SensedDetection {
        bearing: d.bearing,
        range: d.range,
        truth: d.truth.map(|t| t as u16),
    }
}

fn sensed_landmark(l: &LandmarkObservation) -> SensedLandmark {
    SensedLandmark {
        landmark: l.landmark as u32,
        range: l.range,
        bearing: l.bearing,
    }
}

/// A camera frame waiting for its keyframe.
type Frame = (Vec<Detection>, Vec<LandmarkObservation>);

/// One robot's keyframe stream, cut online from its sensor messages.
pub struct Cutter {
    me: usize,
    every: usize,
    uwb_enabled: bool,
    synchronous: bool,
    detection_enabled: bool,
    landmark_enabled: bool,
    /// Keyframe times so far, and the stream not yet released.
    stream: RobotStream,
    released: usize,
    /// The odometry composed since the newest keyframe: `(z, Σ, steps, explicit)`.
    composing: (Pose2, Matrix3<f64>, usize, bool),
    next_seq: u32,
    ranges: Vec<(f64, usize, f64)>,
    frames: BTreeMap<u32, Frame>,
    /// Per stream, the newest time heard and whether it ended.
    heard: BTreeMap<Stream, (f64, bool)>,
    newest_frame: Option<u32>,
    pub counts: Counts,
}

impl Cutter {
    pub fn new(me: usize, c: &Config) -> Self {
        let fe = &c.front_end;
        Self {
            me,
            every: fe.keyframe_every.max(1),
            uwb_enabled: fe.uwb.enabled,
            synchronous: fe.uwb_attach == UwbAttach::Synchronous,
            detection_enabled: fe.detection.enabled,
            landmark_enabled: fe.landmark.enabled,
            stream: RobotStream::empty(me),
            released: 0,
            composing: (Pose2::identity(), Matrix3::zeros(), 0, false),
            next_seq: 0,
            ranges: Vec::new(),
            frames: BTreeMap::new(),
            heard: Stream::ALL
                .iter()
                .map(|&s| (s, (f64::NEG_INFINITY, false)))
                .collect(),
            newest_frame: None,
            counts: Counts::default(),
        }
    }

    /// Takes one validated message of stream `on` (time order on each stream; what breaks
    /// it is rejected and counted).
    pub fn push(&mut self, on: Stream, m: SensorMessage) {
        let (newest, ended) = self.heard[&on];
        if ended || m.time < newest {
            self.reject_out_of_order(on, &m.body);
            return;
        }
        let ended = matches!(m.body, SensorBody::End);
        match m.body {
            SensorBody::Odometry {
                seq,
                z,
                cov,
                explicit,
            } => {
                if seq != self.next_seq {
                    self.counts.add(Outcome::OdometryInput, 1);
                    self.counts.add(Outcome::OdometryRejectedOutOfOrder, 1);
                    return;
                }
                self.next_seq += 1;
                self.odometry(
                    m.time,
                    seq,
                    Pose2::new(z[0], z[1], z[2]),
                    symmetric(&cov),
                    explicit,
                );
            }
            SensorBody::Range { peer, range } => {
                self.counts.add(Outcome::UwbInput, 1);
                self.ranges.push((m.time, peer as usize, range));
            }
            SensorBody::Frame {
                seq,
                detections,
                landmarks,
            } => self.frame(seq, detections, landmarks),
            SensorBody::Tick => {}
            SensorBody::End => {}
        }
        self.heard.insert(on, (m.time, ended));
        self.attach_ranges();
    }

    fn reject_out_of_order(&mut self, on: Stream, body: &SensorBody) {
        let (n, landmarks) = match body {
            SensorBody::Frame {
                detections,
                landmarks,
                ..
            } => (detections.len(), landmarks.len()),
            SensorBody::Odometry { .. } | SensorBody::Range { .. } => (1, 0),
            SensorBody::Tick | SensorBody::End => (0, 0),
        };
        let what = on.counted_as();
        for (what, n) in [(what, n), (Sensed::Landmark, landmarks)] {
            self.counts.add(Outcome::input(what), n);
            self.counts.add(Outcome::rejected(what, Why::OutOfOrder), n);
        }
    }

    fn odometry(&mut self, t: f64, seq: u32, z: Pose2, cov: Matrix3<f64>, explicit: bool) {
        if seq > 0 {
            // z = z1 z2, Σ = Ad(z2⁻¹) Σ1 Ad(z2⁻¹)ᵀ + Σ2.
            self.counts.add(Outcome::OdometryInput, 1);
            let (zc, cc, steps, ex) = &mut self.composing;
            let ad = adjoint2(&z.inverse());
            *cc = ad * *cc * ad.transpose() + cov;
            *zc = zc.compose(&z);
            *steps += 1;
            *ex |= explicit;
        }
        if !(seq as usize).is_multiple_of(self.every) {
            return;
        }
        let odometry = (seq > 0).then(|| {
            let (z, cov, steps, explicit) = self.composing;
            Odometry {
                z,
                cov,
                steps,
                explicit: explicit || steps > 1,
            }
        });
        self.composing = (Pose2::identity(), Matrix3::zeros(), 0, false);
        let s = &mut self.stream;
        s.times.push(t);
        s.odometry.push(odometry);
        s.ranges.push(Vec::new());
        let (d, l) = self.frames.remove(&seq).unwrap_or_default();
        s.detections.push(d);
        s.landmark_observations.push(l);
    }

    fn frame(&mut self, seq: u32, d: Vec<SensedDetection>, l: Vec<SensedLandmark>) {
        self.counts.add(Outcome::DetectionInput, d.len());
        self.counts.add(Outcome::LandmarkInput, l.len());
        let k = seq as usize / self.every;
        let why = if self.newest_frame.is_some_and(|f| seq <= f) {
            Some(Why::OutOfOrder)
        } else if !(seq as usize).is_multiple_of(self.every) {
            Some(Why::BetweenKeyframes)
        } else if k < self.released {
            Some(Why::Late)
        } else {
            None
        };
        self.newest_frame = Some(seq);
        let why_d = why.or((!self.detection_enabled).then_some(Why::Disabled));
        let why_l = why.or((!self.landmark_enabled).then_some(Why::Disabled));
        if let Some(w) = why_d {
            self.counts
                .add(Outcome::rejected(Sensed::Detection, w), d.len());
        }
        if let Some(w) = why_l {
            self.counts
                .add(Outcome::rejected(Sensed::Landmark, w), l.len());
        }
        if why.is_some() {
            return;
        }
        let d: Vec<Detection> = match why_d {
            Some(_) => Vec::new(),
            None => d
                .iter()
                .map(|d| Detection {
                    bearing: d.bearing,
                    range: d.range,
                    truth: d.truth.map(usize::from),
                })
                .collect(),
        };
        let l: Vec<LandmarkObservation> = match why_l {
            Some(_) => Vec::new(),
            None => l
                .iter()
                .map(|l| LandmarkObservation {
                    landmark: l.landmark as usize,
                    range: l.range,
                    bearing: l.bearing,
                })
                .collect(),
        };
        match self.stream.times.len() > k {
            true => {
                self.stream.detections[k] = d;
                self.stream.landmark_observations[k] = l;
            }
            false => {
                self.frames.insert(seq, (d, l));
            }
        }
    }

    /// Attaches the ranges whose nearest keyframe is known: one at or before the newest
    /// keyframe's time, or any once the odometry ended.
    fn attach_ranges(&mut self) {
        let times = &self.stream.times;
        let Some(&last) = times.last() else {
            return;
        };
        let odometry_ended = self.heard[&Stream::Odometry].1;
        let mut keep = Vec::new();
        for (t, peer, range) in std::mem::take(&mut self.ranges) {
            if t > last && !odometry_ended {
                keep.push((t, peer, range));
                continue;
            }
            let k = super::inputs::nearest_keyframe(times, t);
            let why = if self.synchronous && (t - times[k]).abs() >= 1e-9 {
                Some(Outcome::UwbRejectedNotSynchronous)
            } else if !self.uwb_enabled {
                Some(Outcome::UwbRejectedDisabled)
            } else if beyond_ends(times, t) {
                Some(Outcome::UwbRejectedAfterLastKeyframe)
            } else if k < self.released {
                Some(Outcome::UwbRejectedLate)
            } else {
                None
            };
            match why {
                Some(w) => self.counts.add(w, 1),
                None => self.stream.ranges[k].push(Range {
                    a: self.me.min(peer),
                    b: self.me.max(peer),
                    range,
                }),
            }
        }
        self.ranges = keep;
    }

    /// Whether keyframe `k` is complete: its odometry step and camera frame are in, and the
    /// UWB stream has passed halfway to the next keyframe (or the streams ended).
    pub fn ready(&self, k: usize) -> bool {
        let times = &self.stream.times;
        let Some(&tk) = times.get(k) else {
            return false;
        };
        let (cam_t, cam_end) = self.heard[&Stream::Camera];
        let frame_in = self
            .newest_frame
            .is_some_and(|f| f as usize >= k * self.every);
        let camera = cam_end || frame_in || cam_t > tk - 1e-9;
        let (uwb_t, uwb_end) = self.heard[&Stream::Uwb];
        let odometry_ended = self.heard[&Stream::Odometry].1;
        let uwb = uwb_end
            || match times.get(k + 1) {
                Some(&next) => uwb_t >= 0.5 * (tk + next) - 1e-9,
                None => odometry_ended && beyond_ends(times, uwb_t),
            };
        camera && uwb && (times.len() > k + 1 || odometry_ended)
    }

    /// Whether no keyframe `k` will come: the odometry ended before it.
    pub fn ended_before(&self, k: usize) -> bool {
        self.heard[&Stream::Odometry].1 && self.stream.times.len() <= k
    }

    /// Appends keyframe `k` (the next one, [`Cutter::ready`]) to `into`; what arrives for it
    /// later is late.
    pub fn release(&mut self, into: &mut RobotStream) {
        let k = self.released;
        let s = &mut self.stream;
        into.times.push(s.times[k]);
        into.odometry.push(s.odometry[k].take());
        into.ranges.push(std::mem::take(&mut s.ranges[k]));
        into.detections.push(std::mem::take(&mut s.detections[k]));
        into.landmark_observations
            .push(std::mem::take(&mut s.landmark_observations[k]));
        self.released += 1;
    }

    /// After the last keyframe: what never reached one is counted.
    pub fn finish(&mut self) -> Counts {
        self.attach_ranges();
        let pending = self.ranges.len();
        self.counts
            .add(Outcome::UwbRejectedAfterLastKeyframe, pending);
        for (d, l) in std::mem::take(&mut self.frames).into_values() {
            self.counts
                .add(Outcome::DetectionRejectedAfterLastKeyframe, d.len());
            self.counts
                .add(Outcome::LandmarkRejectedAfterLastKeyframe, l.len());
        }
        let steps = self.composing.2;
        self.counts
            .add(Outcome::OdometryRejectedAfterLastKeyframe, steps);
        std::mem::take(&mut self.counts)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::estimator::inputs::KeyframeInputs;

    /// The recording through sensor messages and the cutter gives every robot the stream
    /// the batch cut gives it, and the same counts.
    fn same_as_batch(c: &Config) {
        let rec = c.source().unwrap().recording().unwrap();
        let batch = KeyframeInputs::new(&rec, c);
        let (streams, sent_counts) = recorded_streams(&rec, c);
        for (r, msgs) in streams.into_iter().enumerate() {
            let mut cut = Cutter::new(r, c);
            let mut live = RobotStream::empty(r);
            for m in msgs {
                // Through the wire format too.
                let bytes = m.message.encode(crate::team::message::Encoding::Postcard);
                let rx = crate::team::sensors::SensorReceiver {
                    team: c.team.name.clone(),
                    robots: batch.robots,
                    me: r,
                    landmarks: batch.landmarks.len(),
                };
                let back = SensorMessage::decode(
                    &bytes,
                    crate::team::message::Encoding::Postcard,
                    m.stream,
                    &rx,
                )
                .unwrap();
                cut.push(m.stream, back);
                while cut.ready(live.times.len()) {
                    cut.release(&mut live);
                }
            }
            assert!(cut.ended_before(live.times.len()));
            let mut counts = cut.finish();
            counts.merge(&sent_counts[r]);
            let want = batch.stream(r);
            assert_eq!(counts, want.counts, "robot {r}");
            assert_eq!(format!("{:?}", live.times), format!("{:?}", want.times));
            assert_eq!(
                format!("{:?}", live.odometry),
                format!("{:?}", want.odometry)
            );
            assert_eq!(format!("{:?}", live.ranges), format!("{:?}", want.ranges));
            assert_eq!(
                format!("{:?}", live.detections),
                format!("{:?}", want.detections)
            );
            assert_eq!(
                format!("{:?}", live.landmark_observations),
                format!("{:?}", want.landmark_observations)
            );
        }
    }

    fn config(sets: &[&str]) -> Config {
        fg_factors::link();
        let mut all = vec!["source.simulation.steps=80".to_string()];
        all.extend(sets.iter().map(|s| s.to_string()));
        Config::load(None, &all).unwrap()
    }

    #[test]
    fn live_cut_equals_the_batch_cut() {
        same_as_batch(&config(&[]));
        same_as_batch(&config(&[
            r#"faults=[{type="sensor_off",sensor="uwb",robots=[1],start=0.5,end=1.5},{type="sensor_off",sensor="camera",start=2.0,end=2.6},{type="clutter_burst",robots=[0,2],start=1.0,end=2.0,extra=3}]"#,
        ]));
        same_as_batch(&config(&["front_end.keyframe_every=3"]));
        same_as_batch(&config(&[
            "front_end.uwb_attach=\"synchronous\"",
            "front_end.detection.enabled=false",
        ]));
        let fixture = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/fixtures/mrclam6_60s");
        let text = include_str!("../../../configs/mrclam.toml");
        let c = Config::from_toml(
            "configs/mrclam.toml",
            text,
            &[format!("source.mrclam.path=\"{fixture}\"")],
        )
        .unwrap();
        same_as_batch(&c);
    }
}
