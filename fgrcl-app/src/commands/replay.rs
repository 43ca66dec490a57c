//! `fgrcl replay`: publishes a source's recorded sensor streams on the live sensor keys
//! ([`crate::team::sensors`]) for nodes started with `--sensors transport`, as a team's
//! drivers would. Clocks: `lockstep` (at most `--ahead` keyframes ahead of the slowest node,
//! paced by the nodes' team messages) and `realtime` (each message at its recorded time
//! divided by `--speed`).

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::{Duration, Instant};

use clap::Args;
use serde::{Deserialize, Serialize};

use super::node::{epoch_of, Clock, ZenohArgs};
use crate::config::{field, ConfigError};
use crate::estimator::live::{recorded_streams, Timed};
use crate::estimator::Counts;
use crate::team::message::{Encoding, Receiver, TeamMessage};
use crate::team::zenoh::SensorPublishers;
use crate::EXIT_BAD_INPUT;

#[derive(Args, Debug, Clone)]
pub struct ReplayArgs {
    /// The configuration (the same for every process of a team).
    #[command(flatten)]
    pub file: super::ConfigFile,
    #[command(flatten)]
    pub zenoh: ZenohArgs,
    #[arg(long, value_enum, default_value_t = Clock::Lockstep)]
    pub clock: Clock,
    #[arg(long, default_value_t = 1.0)]
    pub speed: f64,
    /// Lockstep: keyframes published ahead of the slowest node (at least 2).
    #[arg(long, default_value_t = 3)]
    pub ahead: usize,
    /// Seconds to wait for every node to subscribe.
    #[arg(long, default_value_t = 30.0)]
    pub start_timeout: f64,
    /// Lockstep: a node silent this long no longer holds the replay back.
    #[arg(long, default_value_t = 5.0)]
    pub peer_timeout: f64,
    #[arg(long, value_enum, default_value_t = Encoding::Postcard)]
    pub encoding: Encoding,
    /// Realtime clock: keyframe 0 at this wall-clock time (ms since the Unix epoch).
    #[arg(long)]
    pub start_unix_ms: Option<u64>,
    /// Writes `replay.json` here: per robot what the sensors dropped (a `sensor_off` fault,
    /// the source's own rejections) and what was published.
    #[arg(long)]
    pub out: Option<PathBuf>,
}

/// What `fgrcl replay` writes.
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
pub struct ReplayOutput {
    /// Per robot, the measurements the sensors dropped before publishing, by reason.
    pub counts: Vec<Counts>,
    /// Per robot, messages and bytes published.
    pub messages: Vec<usize>,
    pub bytes: Vec<usize>,
    pub wall_seconds: f64,
}

pub fn replay(args: &ReplayArgs) -> ExitCode {
    match replay_inner(args) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::from(EXIT_BAD_INPUT)
        }
    }
}

fn transport(e: crate::team::TransportError) -> ConfigError {
    field("transport", e.to_string())
}

fn replay_inner(args: &ReplayArgs) -> Result<(), ConfigError> {
    if !(args.speed.is_finite() && args.speed > 0.0) {
        return Err(field("--speed", "must be finite and positive"));
    }
    if args.ahead < 2 {
        return Err(field(
            "--ahead",
            "at least 2 (a keyframe needs the next one's time)",
        ));
    }
    let c = args.file.load()?;
    let rec = c.source()?.recording()?;
    let robots = rec.truth.len();
    let every = c.front_end.keyframe_every.max(1);
    let keyframe_times: Vec<f64> = rec.times.iter().step_by(every).copied().collect();
    let (streams, counts) = recorded_streams(&rec, &c);
    drop(rec);
    // One time-ordered list; a stable sort keeps each robot's order.
    let mut all: Vec<(usize, Timed)> = streams
        .into_iter()
        .enumerate()
        .flat_map(|(r, v)| v.into_iter().map(move |m| (r, m)))
        .collect();
    all.sort_by(|a, b| a.1.message.time.total_cmp(&b.1.message.time));
    let opts = args.zenoh.options();
    let mut net = SensorPublishers::open(&c.team.name, robots, &opts).map_err(transport)?;
    let start = Instant::now();
    wait_for_nodes(&net, robots, args.start_timeout)?;
    let mut out = ReplayOutput {
        counts,
        messages: vec![0; robots],
        bytes: vec![0; robots],
        wall_seconds: 0.0,
    };
    let rx = Receiver {
        team: c.team.name.clone(),
        robots,
        me: robots,
        detection_kind: c.front_end.detection.kind.clone(),
    };
    let mut pace = Pace::new(robots, args.peer_timeout);
    let epoch = epoch_of(args.start_unix_ms);
    for (r, m) in all {
        let t = m.message.time;
        match args.clock {
            Clock::Lockstep => {
                // Publish up to keyframe `slowest + ahead`'s time.
                loop {
                    let limit = pace.slowest().map_or(usize::MAX, |s| s + args.ahead);
                    let until = keyframe_times.get(limit).copied().unwrap_or(f64::INFINITY);
                    if t <= until {
                        break;
                    }
                    pace.hear(&mut net, args.encoding, &rx)?;
                }
            }
            Clock::Realtime => {
                let due = epoch + Duration::from_secs_f64(t.max(0.0) / args.speed);
                // Listening to the team while waiting (its done marks end the replay).
                while due.saturating_duration_since(Instant::now()) > Duration::from_millis(25) {
                    pace.hear(&mut net, args.encoding, &rx)?;
                }
                std::thread::sleep(due.saturating_duration_since(Instant::now()));
            }
        }
        let bytes = m.message.encode(args.encoding);
        out.messages[r] += 1;
        out.bytes[r] += bytes.len();
        net.publish(r, m.stream, bytes).map_err(transport)?;
    }
    // Until every node is done (or silent), so the last messages are not cut.
    while pace.slowest().is_some() {
        pace.hear(&mut net, args.encoding, &rx)?;
    }
    out.wall_seconds = start.elapsed().as_secs_f64();
    net.close();
    if let Some(dir) = &args.out {
        std::fs::create_dir_all(dir).map_err(|e| io(dir, e))?;
        let p = dir.join("replay.json");
        let text = serde_json::to_string(&out).map_err(|e| field("output", e.to_string()))?;
        std::fs::write(&p, text).map_err(|e| io(&p, e))?;
    }
    Ok(())
}

fn io(p: &std::path::Path, e: std::io::Error) -> ConfigError {
    ConfigError::Io {
        file: p.display().to_string(),
        message: e.to_string(),
    }
}

fn wait_for_nodes(net: &SensorPublishers, robots: usize, timeout: f64) -> Result<(), ConfigError> {
    let start = Instant::now();
    loop {
        let mut missing = Vec::new();
        for r in 0..robots {
            if !net.matched(r).map_err(transport)? {
                missing.push(r.to_string());
            }
        }
        if missing.is_empty() {
            return Ok(());
        }
        if start.elapsed().as_secs_f64() > timeout {
            return Err(field(
                "--connect",
                format!(
                    "no node subscribed to the sensors of robot(s) {} within {timeout} s",
                    missing.join(", ")
                ),
            ));
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// Lockstep pacing: the newest keyframe each node has sent a team message of.
struct Pace {
    newest: Vec<Option<usize>>,
    heard: Vec<Instant>,
    done: Vec<bool>,
    timeout: Duration,
}

impl Pace {
    fn new(robots: usize, timeout: f64) -> Self {
        Self {
            newest: vec![None; robots],
            heard: vec![Instant::now(); robots],
            done: vec![false; robots],
            timeout: Duration::from_secs_f64(timeout),
        }
    }

    /// The slowest node's newest keyframe (`Some(0)` before it sent any; `None` once every
    /// node is done or silent).
    fn slowest(&self) -> Option<usize> {
        (0..self.newest.len())
            .filter(|&r| !self.done[r] && self.heard[r].elapsed() < self.timeout)
            .map(|r| self.newest[r].unwrap_or(0))
            .min()
    }

    fn hear(
        &mut self,
        net: &mut SensorPublishers,
        encoding: Encoding,
        rx: &Receiver,
    ) -> Result<(), ConfigError> {
        let got = net
            .team_messages(Duration::from_millis(20))
            .map_err(transport)?;
        for (j, bytes) in got {
            // Foreign or broken traffic does not pace the replay.
            let Ok(m) = TeamMessage::decode(&bytes, encoding, rx) else {
                continue;
            };
            if m.sender() == j && j < self.newest.len() {
                self.newest[j] = Some(self.newest[j].map_or(m.step(), |s| s.max(m.step())));
                self.heard[j] = Instant::now();
            }
        }
        for j in net.done() {
            if let Some(d) = self.done.get_mut(j) {
                *d = true;
            }
        }
        Ok(())
    }
}
