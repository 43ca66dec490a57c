//! One robot's node: its estimator, its own sensor stream and its inbox. The same node runs
//! inside `fgrcl run` (in-process) and as its own process (`fgrcl node`).

use serde::{Deserialize, Serialize};

use super::link::{Faults, Inbox};
use super::message::{Encoding, Receiver};
use crate::config::{Config, ConfigError};
use crate::estimator::inputs::{RobotStream, TeamSetup};
use crate::estimator::{RobotEstimator, RobotTrack};

/// What a node sent and received.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct MessageStats {
    pub sent: usize,
    pub bytes_sent: usize,
    pub max_bytes: usize,
    /// Slots over all sent messages (one per message in a steady team).
    pub slots_sent: usize,
    pub received: usize,
    pub bytes_received: usize,
    /// Messages handed to the estimator after their keyframe (realtime clock).
    pub late: usize,
    /// Seconds of the run (keyframe times), for rates.
    pub duration: f64,
    /// Wall-clock delay from writing to receiving a message (µs): median and 99th percentile.
    pub latency_us_median: f64,
    pub latency_us_p99: f64,
}

impl MessageStats {
    /// Bytes sent per second of the run.
    pub fn bytes_per_second(&self) -> f64 {
        if self.duration > 0.0 {
            self.bytes_sent as f64 / self.duration
        } else {
            0.0
        }
    }
}

pub struct Node {
    /// The own encoded messages still inside the window, oldest first, for re-sending.
    pub sent: std::collections::VecDeque<(usize, Vec<u8>)>,
    pub estimator: RobotEstimator,
    pub stream: RobotStream,
    pub inbox: Inbox,
    pub stats: MessageStats,
}

impl Node {
    pub fn new(
        c: &Config,
        setup: &TeamSetup,
        stream: RobotStream,
        encoding: Encoding,
    ) -> Result<Self, ConfigError> {
        let id = stream.robot;
        let estimator = RobotEstimator::new(id, c, setup, &stream.counts)?;
        let rx = Receiver {
            team: c.team.name.clone(),
            robots: setup.robots,
            me: id,
            detection_kind: c.front_end.detection.kind.clone(),
        };
        let inbox = Inbox::new(rx, encoding, Faults::of(c, setup.robots));
        Ok(Self {
            sent: Default::default(),
            estimator,
            stream,
            inbox,
            stats: MessageStats::default(),
        })
    }

    pub fn id(&self) -> usize {
        self.stream.robot
    }

    pub fn keyframes(&self) -> usize {
        self.stream.keyframes()
    }

    /// Starts over at keyframe `k0` without state (a restarted node).
    pub fn restart(&mut self, k0: usize) -> Result<(), ConfigError> {
        Ok(self.estimator.restart(k0, &self.stream)?)
    }

    /// The own message of keyframe `k`, encoded; call before [`Node::step`] at `k`.
    pub fn publish(&mut self, k: usize) -> Vec<u8> {
        let m = self.estimator.outbox(k, &self.stream);
        let bytes = m.encode(self.inbox.encoding);
        self.stats.sent += 1;
        self.stats.bytes_sent += bytes.len();
        self.stats.max_bytes = self.stats.max_bytes.max(bytes.len());
        self.stats.slots_sent += m.slots.len();
        self.sent.push_back((k, bytes.clone()));
        let lag = self.estimator.lag();
        while self.sent.front().is_some_and(|(s, _)| s + lag < k) {
            self.sent.pop_front();
        }
        bytes
    }

    /// The own messages some team mate (not in `silent`) has not acknowledged.
    pub fn unacknowledged(&self, silent: &[bool]) -> Vec<&[u8]> {
        let from = (0..silent.len())
            .filter(|&j| !silent[j] && j != self.id())
            .map(|j| self.inbox.acked_by(j).map_or(0, |a| a + 1))
            .min()
            .unwrap_or(usize::MAX);
        self.sent
            .iter()
            .filter(|(s, _)| *s >= from)
            .map(|(_, b)| b.as_slice())
            .collect()
    }

    /// Takes received payloads.
    pub fn take(&mut self, payloads: &[Vec<u8>]) {
        for p in payloads {
            self.inbox.push(p);
        }
    }

    /// The update at keyframe `k` with the messages due now.
    pub fn step(&mut self, k: usize) -> Result<(), ConfigError> {
        let due = self.inbox.due(k);
        Ok(self.estimator.step(k, &self.stream, &due)?)
    }

    /// Ends the run: the track with every count.
    pub fn finish(mut self) -> RobotTrack {
        self.estimator.finish(&self.stream);
        self.inbox.finish();
        let mut track = self.estimator.track;
        track.counts.merge(&self.inbox.counts);
        let mut stats = self.stats;
        stats.received = self.inbox.counts.get("message.input");
        stats.bytes_received = self.inbox.bytes_received;
        stats.late = self.inbox.late;
        let mut l = std::mem::take(&mut self.inbox.latency_us);
        l.sort_by(f64::total_cmp);
        let q = |p: f64| {
            l.get(((l.len() as f64 - 1.0) * p).round() as usize)
                .copied()
        };
        stats.latency_us_median = q(0.5).unwrap_or(0.0);
        stats.latency_us_p99 = q(0.99).unwrap_or(0.0);
        let t = &self.stream.times;
        stats.duration = match (t.first(), t.last()) {
            (Some(a), Some(b)) => b - a,
            _ => 0.0,
        };
        track.messages = stats;
        track
    }
}
