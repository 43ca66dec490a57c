//! A robot's receiving side of the team network, common to every transport: received bytes
//! decoded and validated, the configured faults injected (message loss, delay, outages:
//! deterministic from the seed), and the messages due at a keyframe handed to the estimator.
//! Every received message ends in one outcome under `message.`.

use std::collections::BTreeMap;

use super::message::{Encoding, Receiver, TeamMessage};
use crate::config::Config;
use crate::counts::{Counts, Outcome};

/// The injected communication faults (`communication`, `faults.leave`).
#[derive(Clone, Debug)]
pub struct Faults {
    pub seed: u64,
    pub loss_probability: f64,
    pub delay_steps: usize,
    /// Per robot, `[start, end)` seconds in which its messages are lost.
    pub outages: Vec<Vec<(f64, f64)>>,
    /// `[start, end)` seconds and each robot's group (`None`: alone) while the team is split.
    pub partitions: Vec<(f64, f64, Vec<Option<usize>>)>,
}

impl Faults {
    pub fn of(c: &Config, robots: usize) -> Self {
        let comm = &c.communication;
        let mut outages = vec![Vec::new(); robots];
        for o in &comm.outages {
            outages[o.robot].push((o.start, o.end));
        }
        for f in &c.faults {
            if let crate::config::Fault::Leave { robot, start, end } = f {
                outages[*robot].push((*start, *end));
            }
        }
        let partitions = comm
            .partitions
            .iter()
            .map(|p| {
                let mut group = vec![None; robots];
                for (g, members) in p.groups.iter().enumerate() {
                    for &r in members.iter().filter(|&&r| r < robots) {
                        group[r] = Some(g);
                    }
                }
                (p.start, p.end, group)
            })
            .collect();
        Self {
            partitions,
            seed: c.seed().wrapping_add(comm.seed_offset),
            loss_probability: comm.loss_probability,
            delay_steps: comm.delay_steps,
            outages,
        }
    }

    /// Whether `from`'s message of keyframe `step` at time `stamp` reaches `to`; else the
    /// reason it is dropped.
    pub fn drop_reason(&self, from: usize, to: usize, step: usize, stamp: f64) -> Option<Outcome> {
        if self.outages[from]
            .iter()
            .any(|&(a, b)| stamp >= a && stamp < b)
        {
            Some(Outcome::MessageDroppedOutage)
        } else if self
            .partitions
            .iter()
            .any(|(a, b, g)| stamp >= *a && stamp < *b && (g[from].is_none() || g[from] != g[to]))
        {
            Some(Outcome::MessageDroppedPartition)
        } else if loss_draw(self.seed, from, to, step) < self.loss_probability {
            Some(Outcome::MessageDroppedLoss)
        } else {
            None
        }
    }
}

/// A uniform draw in `[0, 1)` from the loss seed and the message's sender, receiver and step,
/// so that losses do not depend on the order of evaluation or on the transport.
pub fn loss_draw(seed: u64, from: usize, to: usize, step: usize) -> f64 {
    let mut z = seed
        ^ (from as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15)
        ^ (to as u64).wrapping_mul(0xC2B2_AE3D_27D4_EB4F)
        ^ (step as u64).wrapping_mul(0x1656_67B1_9E37_79F9);
    // splitmix64 finaliser.
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^= z >> 31;
    (z >> 11) as f64 / (1u64 << 53) as f64
}

/// Received messages waiting for their keyframe, per sender by step.
pub struct Inbox {
    pub rx: Receiver,
    pub encoding: Encoding,
    pub faults: Faults,
    waiting: Vec<BTreeMap<usize, TeamMessage>>,
    /// Per sender, the newest step handed to the estimator or dropped.
    done: Vec<Option<usize>>,
    pub counts: Counts,
    pub bytes_received: usize,
    /// Messages handed over after their keyframe `k − delay` (realtime clock).
    pub late: usize,
    /// Wall-clock delay from writing to receiving of each message taken (µs; first copies).
    pub latency_us: Vec<f64>,
    /// Per sender: its newest message's step and what it acknowledged of ours.
    newest: Vec<Option<(usize, Option<usize>)>>,
}

impl Inbox {
    pub fn new(rx: Receiver, encoding: Encoding, faults: Faults) -> Self {
        let n = rx.robots;
        Self {
            rx,
            encoding,
            faults,
            waiting: vec![BTreeMap::new(); n],
            done: vec![None; n],
            counts: Counts::default(),
            bytes_received: 0,
            late: 0,
            newest: vec![None; n],
            latency_us: Vec::new(),
        }
    }

    /// Takes one received payload: rejected with its reason, or kept until it is due.
    pub fn push(&mut self, bytes: &[u8]) {
        self.counts.add(Outcome::MessageInput, 1);
        self.bytes_received += bytes.len();
        match TeamMessage::decode(bytes, self.encoding, &self.rx) {
            Err(e) => {
                self.counts.add(e.outcome(), 1);
                tracing::warn!(robot = self.rx.me, reason = e.reason(), error = %e, "message rejected");
            }
            Ok(m) => {
                let (j, s) = (m.sender(), m.step());
                if self.newest[j].is_none_or(|(t, _)| s >= t) {
                    let ack = m.acks[self.rx.me].map(|a| a as usize);
                    self.newest[j] = Some((s, ack));
                }
                let sent = m.header.sent_unix_ns;
                if self.done[j].is_some_and(|d| s <= d) {
                    self.counts.add(Outcome::MessageRejectedOld, 1);
                } else if self.waiting[j].insert(s, m).is_some() {
                    self.counts.add(Outcome::MessageDuplicate, 1);
                } else {
                    let dt = super::message::unix_ns().saturating_sub(sent);
                    self.latency_us.push(dt as f64 * 1e-3);
                }
            }
        }
    }

    /// The newest keyframe of any message received.
    pub fn newest(&self) -> Option<usize> {
        let waiting = self
            .waiting
            .iter()
            .filter_map(|w| w.last_key_value().map(|(s, _)| *s));
        waiting.chain(self.done.iter().flatten().copied()).max()
    }

    /// Whether sender `j`'s message of keyframe `step` itself has arrived (lockstep).
    pub fn has_exactly(&self, j: usize, step: usize) -> bool {
        self.done[j].is_some_and(|d| d >= step) || self.waiting[j].contains_key(&step)
    }

    /// What team mate `j` acknowledged of our messages in its newest message (none: nothing
    /// heard, or it has taken none of ours).
    pub fn acked_by(&self, j: usize) -> Option<usize> {
        self.newest[j].and_then(|(_, a)| a)
    }

    /// The messages due at keyframe `k`, in sender order: of each sender the messages of
    /// keyframes up to `k − delay` not yet handed over, each passed or dropped by the
    /// injected faults (the lockstep clock delivers exactly the one of `k − delay`).
    pub fn due(&mut self, k: usize) -> Vec<TeamMessage> {
        let mut out = Vec::new();
        let Some(upto) = k.checked_sub(self.faults.delay_steps) else {
            return out;
        };
        for j in 0..self.waiting.len() {
            let later = self.waiting[j].split_off(&(upto + 1));
            let now = std::mem::replace(&mut self.waiting[j], later);
            for (s, m) in now {
                self.done[j] = Some(s);
                match self.faults.drop_reason(j, self.rx.me, s, m.header.stamp) {
                    Some(why) => self.counts.add(why, 1),
                    None => {
                        if s < upto {
                            self.late += 1;
                        }
                        out.push(m)
                    }
                }
            }
        }
        out
    }

    /// Ends the run: what still waits is counted.
    pub fn finish(&mut self) {
        let left: usize = self.waiting.iter().map(|w| w.len()).sum();
        self.counts.add(Outcome::MessagePendingAtEnd, left);
        self.waiting.iter_mut().for_each(|w| w.clear());
    }
}
