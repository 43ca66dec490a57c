//! The team network: every robot's estimator is a [`Node`] that knows its team mates only
//! through [`message::TeamMessage`]s sent over a [`Transport`]: `in-process` (the default:
//! every robot of a run in one process, in lockstep), or `zenoh` (feature `zenoh`: one OS
//! process per robot, `fgrcl node` and `fgrcl team`).

pub mod link;
pub mod message;
pub mod node;
mod rejection;
pub mod sensors;
#[cfg(feature = "zenoh")]
pub mod zenoh;

use std::collections::BTreeMap;
use std::sync::{Arc, Mutex};
use std::time::Duration;

pub use node::{MessageStats, Node};

/// A transport's failure.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TransportError {
    #[error("transport: {0}")]
    Failed(String),
}

/// One robot's connection to its team.
pub trait Transport {
    /// Sends the own message of keyframe `step` to every team mate.
    fn publish(&mut self, step: usize, bytes: &[u8]) -> Result<(), TransportError>;
    /// The payloads received since the last call, waiting at most `timeout` for the first
    /// when there is none.
    fn receive(&mut self, timeout: Duration) -> Result<Vec<Vec<u8>>, TransportError>;
}

/// Encoded messages by `(keyframe, sender)`.
type Messages = BTreeMap<(usize, usize), Arc<Vec<u8>>>;

/// The in-process transport: the messages of every robot of one process, by keyframe.
#[derive(Default)]
pub struct Bus {
    messages: Mutex<Messages>,
}

/// One robot's end of a [`Bus`]. With the lockstep of [`crate::pipeline::run`] (every robot
/// publishes keyframe `k` before any receives), `receive` returns the team mates' messages of
/// the keyframes up to its own newest.
pub struct InProcess {
    bus: Arc<Bus>,
    me: usize,
    published: Option<usize>,
    read: Option<usize>,
}

impl InProcess {
    pub fn new(bus: Arc<Bus>, me: usize) -> Self {
        Self {
            bus,
            me,
            published: None,
            read: None,
        }
    }
}

impl Transport for InProcess {
    fn publish(&mut self, step: usize, bytes: &[u8]) -> Result<(), TransportError> {
        let mut m = self
            .bus
            .messages
            .lock()
            .map_err(|_| TransportError::Failed("in-process bus poisoned".into()))?;
        m.insert((step, self.me), Arc::new(bytes.to_vec()));
        // Every robot has read the keyframes before step − 1.
        if let Some(old) = step.checked_sub(1) {
            *m = m.split_off(&(old, 0));
        }
        self.published = Some(step);
        Ok(())
    }

    fn receive(&mut self, _timeout: Duration) -> Result<Vec<Vec<u8>>, TransportError> {
        let Some(upto) = self.published else {
            return Ok(Vec::new());
        };
        let from = self.read.map_or(0, |r| r + 1);
        let m = self
            .bus
            .messages
            .lock()
            .map_err(|_| TransportError::Failed("in-process bus poisoned".into()))?;
        let out = m
            .range((from, 0)..=(upto, usize::MAX))
            .filter(|((_, j), _)| *j != self.me)
            .map(|(_, b)| b.to_vec())
            .collect();
        self.read = Some(upto);
        Ok(out)
    }
}
