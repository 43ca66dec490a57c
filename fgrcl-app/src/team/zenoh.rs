//! The Zenoh transport (feature `zenoh`): a peer-mode session (no router), one key expression
//! per team and robot:
//! - `fgrcl/<team>/robot/<R>/team`: robot `R`'s team messages ([`super::message`]),
//! - `fgrcl/<team>/robot/<R>/done`: robot `R` finished its last keyframe (empty payload).
//!
//! A node subscribes to `fgrcl/<team>/robot/*/team` and `.../done`; its own samples are
//! skipped. Endpoints are explicit (`--listen`, `--connect`); multicast scouting is off
//! unless asked for, so a node talks only to the endpoints it is given and the peers they
//! gossip.

use std::collections::BTreeSet;
use std::time::{Duration, Instant};

use zenoh::handlers::FifoChannelHandler;
use zenoh::pubsub::{Publisher, Subscriber};
use zenoh::sample::Sample;
use zenoh::{Session, Wait};

use zenoh::qos::CongestionControl;

use super::sensors::{sensor_key, Stream};
use super::{Transport, TransportError};

/// Where a node listens and whom it connects to.
#[derive(Clone, Debug, Default)]
pub struct ZenohOptions {
    pub listen: Vec<String>,
    pub connect: Vec<String>,
    /// Zenoh's multicast scouting (off: explicit endpoints only).
    pub multicast_scouting: bool,
    /// A Zenoh configuration file (JSON5) to start from, e.g. with TLS or authentication.
    pub config_file: Option<std::path::PathBuf>,
}

pub struct ZenohTransport {
    session: Session,
    publisher: Publisher<'static>,
    done_publisher: Publisher<'static>,
    messages: Subscriber<FifoChannelHandler<Sample>>,
    done_marks: Subscriber<FifoChannelHandler<Sample>>,
    prefix: String,
    me: usize,
    done: BTreeSet<usize>,
    /// The own sensor streams (live input), once subscribed.
    sensors: Option<Subscriber<FifoChannelHandler<Sample>>>,
    team: String,
}

fn failed(what: &str, e: impl std::fmt::Display) -> TransportError {
    TransportError::Failed(format!("zenoh {what}: {e}"))
}

/// A received sensor payload and its stream (`None`: an unknown key).
pub type SensorPayload = (Option<Stream>, Vec<u8>);

/// A peer-mode session on `o`'s endpoints.
fn open_session(o: &ZenohOptions) -> Result<Session, TransportError> {
    let mut config = match &o.config_file {
        Some(p) => zenoh::Config::from_file(p).map_err(|e| failed("config file", e))?,
        None => zenoh::Config::default(),
    };
    let set = |c: &mut zenoh::Config, k: &str, v: String| {
        c.insert_json5(k, &v)
            .map_err(|e| failed(&format!("config {k}"), e))
    };
    set(&mut config, "mode", "\"peer\"".into())?;
    let list = |v: &[String]| serde_json::to_string(v).unwrap_or_else(|_| "[]".into());
    if !o.listen.is_empty() {
        set(&mut config, "listen/endpoints", list(&o.listen))?;
    }
    if !o.connect.is_empty() {
        set(&mut config, "connect/endpoints", list(&o.connect))?;
    }
    set(
        &mut config,
        "scouting/multicast/enabled",
        o.multicast_scouting.to_string(),
    )?;
    // Open at once and keep trying the team mates' endpoints in the background: a peer's
    // default is to wait for every one of them, forever, and a team mate may be down.
    set(&mut config, "connect/timeout_ms", "0".into())?;
    set(&mut config, "connect/exit_on_failure", "false".into())?;
    // Zenoh reassembles fragmented messages up to 1 GiB by default; ours are at most
    // MAX_MESSAGE_BYTES, so a peer cannot make a node allocate more than this.
    set(
        &mut config,
        "transport/link/rx/max_message_size",
        (4 * super::message::MAX_MESSAGE_BYTES).to_string(),
    )?;
    zenoh::open(config).wait().map_err(|e| failed("open", e))
}

/// `fgrcl/<team>/robot/<R>/<what>`.
pub fn key(team: &str, robot: usize, what: &str) -> String {
    format!("fgrcl/{team}/robot/{robot}/{what}")
}

impl ZenohTransport {
    pub fn open(team: &str, me: usize, o: &ZenohOptions) -> Result<Self, TransportError> {
        let session = open_session(o)?;
        let publisher = session
            .declare_publisher(key(team, me, "team"))
            .wait()
            .map_err(|e| failed("publisher", e))?;
        let done_publisher = session
            .declare_publisher(key(team, me, "done"))
            .wait()
            .map_err(|e| failed("publisher", e))?;
        let messages = session
            .declare_subscriber(format!("fgrcl/{team}/robot/*/team"))
            .wait()
            .map_err(|e| failed("subscriber", e))?;
        let done_marks = session
            .declare_subscriber(format!("fgrcl/{team}/robot/*/done"))
            .wait()
            .map_err(|e| failed("subscriber", e))?;
        Ok(Self {
            session,
            publisher,
            done_publisher,
            messages,
            done_marks,
            prefix: format!("fgrcl/{team}/robot/"),
            me,
            done: BTreeSet::new(),
            sensors: None,
            team: team.to_string(),
        })
    }

    /// Subscribes to the own sensor streams, `fgrcl/<team>/robot/<me>/sensor/*`.
    pub fn subscribe_sensors(&mut self) -> Result<(), TransportError> {
        let k = format!("fgrcl/{}/robot/{}/sensor/*", self.team, self.me);
        let sub = self
            .session
            .declare_subscriber(k)
            .wait()
            .map_err(|e| failed("subscriber", e))?;
        self.sensors = Some(sub);
        Ok(())
    }

    /// The sensor payloads received since the last call, with their stream (`None`: an
    /// unknown key), waiting at most `timeout` for the first.
    pub fn receive_sensors(
        &mut self,
        timeout: Duration,
    ) -> Result<Vec<SensorPayload>, TransportError> {
        let Some(sub) = &self.sensors else {
            return Ok(Vec::new());
        };
        let mut out = Vec::new();
        let first = sub
            .recv_timeout(timeout)
            .map_err(|e| failed("receive", e))?;
        let mut next = first;
        while let Some(s) = next {
            let stream = s
                .key_expr()
                .as_str()
                .rsplit('/')
                .next()
                .and_then(Stream::of_name);
            out.push((stream, s.payload().to_bytes().into_owned()));
            next = sub.try_recv().map_err(|e| failed("receive", e))?;
        }
        Ok(out)
    }

    /// The robot id in a sample's key, when it is one of the team's.
    fn sender(&self, s: &Sample) -> Option<usize> {
        let k = s.key_expr().as_str().strip_prefix(&self.prefix)?;
        k.split('/').next()?.parse().ok()
    }

    /// Announces that this node finished its last keyframe.
    pub fn announce_done(&mut self) -> Result<(), TransportError> {
        self.done_publisher
            .put(Vec::<u8>::new())
            .wait()
            .map_err(|e| failed("put", e))
    }

    /// The team mates that announced they are done.
    pub fn peers_done(&mut self) -> &BTreeSet<usize> {
        while let Ok(Some(s)) = self.done_marks.try_recv() {
            if let Some(j) = self.sender(&s).filter(|&j| j != self.me) {
                self.done.insert(j);
            }
        }
        &self.done
    }

    pub fn close(self) {
        let _ = self.session.close().wait();
    }
}

impl Transport for ZenohTransport {
    fn publish(&mut self, _step: usize, bytes: &[u8]) -> Result<(), TransportError> {
        self.publisher
            .put(bytes.to_vec())
            .wait()
            .map_err(|e| failed("put", e))
    }

    fn receive(&mut self, timeout: Duration) -> Result<Vec<Vec<u8>>, TransportError> {
        let mut out = Vec::new();
        let deadline = Instant::now() + timeout;
        loop {
            let s = match self.messages.try_recv() {
                Ok(Some(s)) => s,
                Ok(None) if out.is_empty() && Instant::now() < deadline => {
                    match self
                        .messages
                        .recv_timeout(deadline.saturating_duration_since(Instant::now()))
                    {
                        Ok(Some(s)) => s,
                        Ok(None) => break,
                        Err(e) => return Err(failed("receive", e)),
                    }
                }
                Ok(None) => break,
                Err(e) => return Err(failed("receive", e)),
            };
            if self.sender(&s) == Some(self.me) {
                continue;
            }
            out.push(s.payload().to_bytes().into_owned());
        }
        Ok(out)
    }
}

/// Publish-to-receive latency on loopback: `messages` payloads of `bytes` bytes, one every
/// `interval`, from one peer-mode session to another over `tcp/127.0.0.1:port`; the one-way
/// delay of each (µs), measured on one clock.
pub fn loopback_latency(
    port: u16,
    messages: usize,
    bytes: usize,
    interval: Duration,
) -> Result<Vec<f64>, TransportError> {
    let endpoint = format!("tcp/127.0.0.1:{port}");
    let open = |listen: bool| {
        let mut c = zenoh::Config::default();
        let list = format!("[\"{endpoint}\"]");
        let key = if listen {
            "listen/endpoints"
        } else {
            "connect/endpoints"
        };
        for (k, v) in [
            ("mode", "\"peer\""),
            (key, list.as_str()),
            ("scouting/multicast/enabled", "false"),
        ] {
            c.insert_json5(k, v).map_err(|e| failed("config", e))?;
        }
        zenoh::open(c).wait().map_err(|e| failed("open", e))
    };
    let a = open(true)?;
    let b = open(false)?;
    let base = Instant::now();
    let (tx, rx) = std::sync::mpsc::channel::<f64>();
    let _sub = b
        .declare_subscriber("fgrcl/bench/latency")
        .callback(move |s: Sample| {
            let now = base.elapsed().as_nanos() as u64;
            let p = s.payload().to_bytes();
            if let Some(t) = p.get(..8).and_then(|x| <[u8; 8]>::try_from(x).ok()) {
                let sent = u64::from_le_bytes(t);
                let _ = tx.send(now.saturating_sub(sent) as f64 * 1e-3);
            }
        })
        .wait()
        .map_err(|e| failed("subscriber", e))?;
    let publisher = a
        .declare_publisher("fgrcl/bench/latency")
        .wait()
        .map_err(|e| failed("publisher", e))?;
    let mut payload = vec![0u8; bytes.max(8)];
    let send = |payload: &mut Vec<u8>| {
        let t = base.elapsed().as_nanos() as u64;
        payload[..8].copy_from_slice(&t.to_le_bytes());
        publisher
            .put(payload.clone())
            .wait()
            .map_err(|e| failed("put", e))
    };
    // Until the route stands.
    let warm = Instant::now();
    loop {
        send(&mut payload)?;
        if rx.recv_timeout(Duration::from_millis(50)).is_ok() {
            break;
        }
        if warm.elapsed() > Duration::from_secs(10) {
            return Err(failed("bench", "no route between the two sessions in 10 s"));
        }
    }
    while rx.try_recv().is_ok() {}
    let mut out = Vec::with_capacity(messages);
    for _ in 0..messages {
        send(&mut payload)?;
        if let Ok(l) = rx.recv_timeout(Duration::from_secs(1)) {
            out.push(l);
        }
        std::thread::sleep(interval);
    }
    drop(publisher);
    let _ = a.close().wait();
    let _ = b.close().wait();
    Ok(out)
}

/// The replay's side of live sensor input: per robot one publisher per stream (reliable,
/// blocking when a node's queue is full rather than dropping), and the team's messages and
/// done marks, to pace the replay in lockstep.
pub struct SensorPublishers {
    session: Session,
    publishers: Vec<Vec<Publisher<'static>>>,
    team_messages: Subscriber<FifoChannelHandler<Sample>>,
    done_marks: Subscriber<FifoChannelHandler<Sample>>,
    prefix: String,
}

impl SensorPublishers {
    pub fn open(team: &str, robots: usize, o: &ZenohOptions) -> Result<Self, TransportError> {
        let session = open_session(o)?;
        let mut publishers = Vec::with_capacity(robots);
        for r in 0..robots {
            let mut per = Vec::new();
            for s in Stream::ALL {
                let p = session
                    .declare_publisher(sensor_key(team, r, s))
                    .congestion_control(CongestionControl::Block)
                    .wait()
                    .map_err(|e| failed("publisher", e))?;
                per.push(p);
            }
            publishers.push(per);
        }
        let sub = |what: &str| {
            session
                .declare_subscriber(format!("fgrcl/{team}/robot/*/{what}"))
                .wait()
                .map_err(|e| failed("subscriber", e))
        };
        Ok(Self {
            team_messages: sub("team")?,
            done_marks: sub("done")?,
            session,
            publishers,
            prefix: format!("fgrcl/{team}/robot/"),
        })
    }

    /// Whether robot `r`'s node subscribes to every one of its streams.
    pub fn matched(&self, r: usize) -> Result<bool, TransportError> {
        for p in &self.publishers[r] {
            let m = p
                .matching_status()
                .wait()
                .map_err(|e| failed("matching", e))?;
            if !m.matching() {
                return Ok(false);
            }
        }
        Ok(true)
    }

    pub fn publish(&self, r: usize, s: Stream, bytes: Vec<u8>) -> Result<(), TransportError> {
        let i = Stream::ALL.iter().position(|&x| x == s).unwrap_or(0);
        self.publishers[r][i]
            .put(bytes)
            .wait()
            .map_err(|e| failed("put", e))
    }

    fn sender(&self, s: &Sample) -> Option<usize> {
        let k = s.key_expr().as_str().strip_prefix(&self.prefix)?;
        k.split('/').next()?.parse().ok()
    }

    /// The team messages heard since the last call (sender by key, payload), waiting at most
    /// `timeout` for the first.
    pub fn team_messages(
        &mut self,
        timeout: Duration,
    ) -> Result<Vec<(usize, Vec<u8>)>, TransportError> {
        let mut out = Vec::new();
        let mut next = self
            .team_messages
            .recv_timeout(timeout)
            .map_err(|e| failed("receive", e))?;
        while let Some(s) = next {
            if let Some(j) = self.sender(&s) {
                out.push((j, s.payload().to_bytes().into_owned()));
            }
            next = self
                .team_messages
                .try_recv()
                .map_err(|e| failed("receive", e))?;
        }
        Ok(out)
    }

    /// The robots whose nodes announced they are done, since the last call.
    pub fn done(&mut self) -> Vec<usize> {
        let mut out = Vec::new();
        while let Ok(Some(s)) = self.done_marks.try_recv() {
            out.extend(self.sender(&s));
        }
        out
    }

    pub fn close(self) {
        drop(self.publishers);
        let _ = self.session.close().wait();
    }
}
