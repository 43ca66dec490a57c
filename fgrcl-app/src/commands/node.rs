//! `fgrcl node`: one robot's estimator as its own process, on the Zenoh transport; and
//! `fgrcl team`: one `fgrcl node` process per robot on this machine, their outputs gathered
//! into the outputs of `fgrcl run`.
//!
//! Clocks: `lockstep` (a node waits for its team mates' messages of keyframe `k − delay`,
//! at most `--peer-timeout` seconds, before its update at `k`: a run without loss is
//! reproducible and equals the in-process run) and `realtime` (keyframe `k` at its recorded
//! time divided by `--speed`; what has arrived by then is used, the rest is late).

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::{Duration, Instant};

use clap::{Args, ValueEnum};
use serde::{Deserialize, Serialize};

use crate::config::{field, ConfigError};
use crate::estimator::inputs::RobotStream;
use crate::estimator::live::Cutter;
use crate::estimator::{Outcome, RobotTrack};
use crate::team::message::Encoding;
use crate::team::sensors::{SensorMessage, SensorReceiver};
use crate::team::zenoh::{ZenohOptions, ZenohTransport};
use crate::team::{Node, Transport};
use crate::EXIT_BAD_INPUT;

#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, ValueEnum, Serialize, Deserialize)]
pub enum Clock {
    #[default]
    Lockstep,
    Realtime,
}

/// Where a node's own sensor streams come from.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, ValueEnum)]
pub enum Sensors {
    /// The configured source's recording, read by the node itself.
    #[default]
    Recorded,
    /// The live sensor keys on the transport (`fgrcl replay`, or a robot's drivers).
    Transport,
}

#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, ValueEnum)]
pub enum TransportKind {
    #[default]
    Zenoh,
}

/// Where a process's Zenoh session listens and whom it connects to.
#[derive(Args, Debug, Clone, Default)]
pub struct ZenohArgs {
    /// Zenoh endpoint to listen on, e.g. `tcp/0.0.0.0:7447` (repeatable).
    #[arg(long)]
    pub listen: Vec<String>,
    /// Zenoh endpoint of a team mate, e.g. `tcp/192.168.1.12:7447` (repeatable).
    #[arg(long)]
    pub connect: Vec<String>,
    /// Also find peers by Zenoh's multicast scouting.
    #[arg(long)]
    pub multicast_scouting: bool,
    /// A Zenoh configuration file (JSON5), e.g. with TLS or user-password authentication;
    /// --listen, --connect and peer mode are applied on top.
    #[arg(long)]
    pub zenoh_config: Option<PathBuf>,
}

impl ZenohArgs {
    pub fn options(&self) -> ZenohOptions {
        ZenohOptions {
            listen: self.listen.clone(),
            connect: self.connect.clone(),
            multicast_scouting: self.multicast_scouting,
            config_file: self.zenoh_config.clone(),
        }
    }
}

#[derive(Args, Debug, Clone)]
pub struct NodeArgs {
    /// The configuration (the same for every process of a team).
    #[command(flatten)]
    pub file: super::ConfigFile,
    /// This node's robot (0-based).
    #[arg(long)]
    pub robot: usize,
    #[arg(long, value_enum, default_value_t = TransportKind::Zenoh)]
    pub transport: TransportKind,
    #[command(flatten)]
    pub zenoh: ZenohArgs,
    /// Own sensor streams: read from the source's recording, or received on the live sensor
    /// keys (`fgrcl/<team>/robot/<R>/sensor/{odometry,uwb,camera}`).
    #[arg(long, value_enum, default_value_t = Sensors::Recorded)]
    pub sensors: Sensors,
    #[arg(long, value_enum, default_value_t = Clock::Lockstep)]
    pub clock: Clock,
    /// Realtime clock: the recording replayed this many times faster than recorded.
    #[arg(long, default_value_t = 1.0)]
    pub speed: f64,
    /// Seconds a node waits for a team mate's message before it goes on without it (lockstep);
    /// a silent team mate is waited for again once it is heard.
    #[arg(long, default_value_t = 5.0)]
    pub peer_timeout: f64,
    /// Seconds to wait for the whole team at the start.
    #[arg(long, default_value_t = 30.0)]
    pub start_timeout: f64,
    #[arg(long, value_enum, default_value_t = Encoding::Postcard)]
    pub encoding: Encoding,
    /// Milliseconds a node polls (yielding the core between polls) for what it waits for
    /// before it blocks: the step after a short wait then starts on a warm core instead of
    /// one woken from idle (measured: that costs 35-50% per step). 0 blocks at once.
    #[arg(long, default_value_t = 2.0)]
    pub spin_ms: f64,
    /// Realtime clock: keyframe 0 at this wall-clock time (ms since the Unix epoch; the same
    /// for every node of a team, on clocks kept in sync), else at the node's start.
    #[arg(long)]
    pub start_unix_ms: Option<u64>,
    /// Rejoin a running team after a restart: start at the team's current keyframe without
    /// state, and take the own pose back from the team mates' messages.
    #[arg(long)]
    pub rejoin: bool,
    /// Output folder: `robot<R>.json` (the track: estimates, step times, counts, message
    /// figures) and `robot<R>_estimate.tum`.
    #[arg(long)]
    pub out: PathBuf,
}

/// What a node writes at the end: its track and how its run went.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct NodeOutput {
    pub robot: usize,
    pub clock: Clock,
    /// Keyframe times (s from the start).
    pub times: Vec<f64>,
    pub track: RobotTrack,
    /// Keyframes at which it went on without a silent team mate.
    pub peer_timeouts: usize,
    /// Its own message re-sent while it waited.
    pub republished: usize,
    /// Realtime clock: keyframes whose update ended after the next keyframe's time.
    pub keyframes_late: usize,
    /// Realtime clock: from a keyframe's time to the start of its update (the own message
    /// sent and the team mates' awaited), median and 99th percentile (ms).
    pub wait_ms_median: f64,
    pub wait_ms_p99: f64,
    pub wall_seconds: f64,
}

fn fail(e: impl std::fmt::Display) -> ExitCode {
    eprintln!("error: {e}");
    ExitCode::from(EXIT_BAD_INPUT)
}

pub fn node(args: &NodeArgs) -> ExitCode {
    match node_inner(args) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => fail(e),
    }
}

fn check(args: &NodeArgs) -> Result<(), ConfigError> {
    if !(args.speed.is_finite() && args.speed > 0.0) {
        return Err(field("--speed", "must be finite and positive"));
    }
    if !(args.spin_ms.is_finite() && (0.0..=1000.0).contains(&args.spin_ms)) {
        return Err(field("--spin-ms", "must be 0 to 1000 ms"));
    }
    for (name, v) in [
        ("--peer-timeout", args.peer_timeout),
        ("--start-timeout", args.start_timeout),
    ] {
        if !(v.is_finite() && v > 0.0 && v < 1e6) {
            return Err(field(name, "must be positive seconds below 1e6"));
        }
    }
    Ok(())
}

/// A node process once its configuration is read and its session open.
struct Running {
    node: Node,
    net: ZenohTransport,
    /// Live sensors: the keyframe cutter and what its messages are checked against.
    cutter: Option<(Cutter, SensorReceiver)>,
    /// Team mates gone silent (and the own id).
    silent: Vec<bool>,
    delay: usize,
    out: NodeOutput,
}

fn node_inner(args: &NodeArgs) -> Result<(), ConfigError> {
    check(args)?;
    let start = Instant::now();
    let mut run = open(args)?;
    let epoch = epoch_of(args.start_unix_ms);
    let first = if args.rejoin {
        let mut k0 = join_running_team(&mut run.node, &mut run.net, args.start_timeout)?;
        if args.clock == Clock::Realtime {
            // The keyframe that is due next on the team's clock.
            let times = &run.node.stream.times;
            k0 = (0..times.len())
                .find(|&k| due(args, epoch, times, k) >= Instant::now())
                .unwrap_or(times.len());
        }
        run.node.restart(k0)?;
        k0
    } else {
        0
    };
    let (last, mut waits) = keyframes(args, &mut run, first, epoch)?;
    let Running {
        node,
        mut net,
        cutter,
        silent,
        mut out,
        ..
    } = run;
    finish_with_team(&mut net, &silent, args.peer_timeout, &last)?;
    out.times = node.stream.times.clone();
    out.track = node.finish();
    if let Some((mut cut, _)) = cutter {
        out.track.counts.merge(&cut.finish());
    }
    waits.sort_by(f64::total_cmp);
    let q = |p: f64| {
        waits
            .get(((waits.len() as f64 - 1.0) * p).round() as usize)
            .copied()
    };
    out.wait_ms_median = q(0.5).unwrap_or(0.0);
    out.wait_ms_p99 = q(0.99).unwrap_or(0.0);
    out.wall_seconds = start.elapsed().as_secs_f64();
    net.close();
    write_output(args, &out)
}

/// Reads the configuration, builds the robot's node and opens its Zenoh session.
fn open(args: &NodeArgs) -> Result<Running, ConfigError> {
    let live = args.sensors == Sensors::Transport;
    if live && args.rejoin {
        return Err(field(
            "--rejoin",
            "not with --sensors transport (the drivers' streams cannot be asked again for what a restarted node missed)",
        ));
    }
    let c = args.file.load()?;
    // With live sensors, only the team's setup (start poses, map, nominal noise) is taken.
    let (inputs, setup) = crate::pipeline::team_inputs(&c)?;
    if args.robot >= setup.robots {
        return Err(field(
            "--robot",
            format!(
                "robot {} is not in the team of {}",
                args.robot, setup.robots
            ),
        ));
    }
    let stream = match live {
        false => inputs.stream(args.robot),
        true => RobotStream::empty(args.robot),
    };
    drop(inputs);
    let cutter = live.then(|| {
        let rx = SensorReceiver {
            team: c.team.name.clone(),
            robots: setup.robots,
            me: args.robot,
            landmarks: setup.landmarks.len(),
        };
        (Cutter::new(args.robot, &c), rx)
    });
    let node = Node::new(&c, &setup, stream, args.encoding)?;
    std::fs::create_dir_all(&args.out).map_err(|e| io(&args.out, e))?;
    let opts = args.zenoh.options();
    let mut net = ZenohTransport::open(&c.team.name, args.robot, &opts)
        .map_err(|e| field("--listen/--connect", e.to_string()))?;
    if live {
        net.subscribe_sensors().map_err(transport)?;
    }
    let mut silent = vec![false; setup.robots];
    silent[args.robot] = true;
    Ok(Running {
        node,
        net,
        cutter,
        silent,
        delay: c.communication.delay_steps,
        out: NodeOutput {
            robot: args.robot,
            clock: args.clock,
            times: Vec::new(),
            track: RobotTrack::default(),
            peer_timeouts: 0,
            republished: 0,
            keyframes_late: 0,
            wait_ms_median: 0.0,
            wait_ms_p99: 0.0,
            wall_seconds: 0.0,
        },
    })
}

/// Keyframe `k`'s recorded time on the realtime clock.
fn due(args: &NodeArgs, epoch: Instant, times: &[f64], k: usize) -> Instant {
    let t0 = times.first().copied().unwrap_or(0.0);
    epoch + Duration::from_secs_f64((times[k] - t0).max(0.0) / args.speed)
}

/// Every keyframe from `first`: the own message out, the team mates' in, the update. Returns
/// the last message sent and, on the realtime clock, the waits before each update (ms).
fn keyframes(
    args: &NodeArgs,
    run: &mut Running,
    first: usize,
    epoch: Instant,
) -> Result<(Vec<u8>, Vec<f64>), ConfigError> {
    let spin = Duration::from_secs_f64(args.spin_ms * 1e-3);
    let (mut last, mut waits) = (Vec::new(), Vec::new());
    let Running {
        node,
        net,
        cutter,
        silent,
        out,
        ..
    } = run;
    let mut k = first;
    loop {
        let timeout = if k == first {
            args.start_timeout
        } else {
            args.peer_timeout
        };
        if let Some((cut, rx)) = cutter {
            if !next_keyframe(cut, node, net, (k, timeout, spin), rx)? {
                break;
            }
        } else if k >= node.keyframes() {
            break;
        }
        let ready_at = match args.clock == Clock::Realtime && cutter.is_none() {
            true => due(args, epoch, &node.stream.times, k),
            false => Instant::now(),
        };
        sleep_until(ready_at, spin);
        let bytes = node.publish(k);
        net.publish(k, &bytes).map_err(transport)?;
        let wait = match args.clock {
            Clock::Lockstep => Wait::Lockstep(timeout),
            // What arrives within half a frame is on time; the rest is late.
            Clock::Realtime => Wait::Until(
                ready_at + Duration::from_secs_f64(0.5 * frame(&node.stream.times, k) / args.speed),
            ),
        };
        let need = k.checked_sub(run.delay);
        wait_for_team(node, net, (need, spin), wait, silent, out)?;
        last = bytes;
        let ready = Instant::now();
        node.step(k)?;
        if args.clock == Clock::Realtime {
            waits.push(ready.saturating_duration_since(ready_at).as_secs_f64() * 1e3);
            let behind = match cutter {
                Some((cut, _)) => cut.ready(k + 1),
                None => {
                    k + 1 < node.keyframes()
                        && Instant::now() > due(args, epoch, &node.stream.times, k + 1)
                }
            };
            out.keyframes_late += behind as usize;
        }
        k += 1;
    }
    Ok((last, waits))
}

fn write_output(args: &NodeArgs, out: &NodeOutput) -> Result<(), ConfigError> {
    let json = serde_json::to_string(out).map_err(|e| field("output", e.to_string()))?;
    let path = args.out.join(format!("robot{}.json", args.robot));
    std::fs::write(&path, json).map_err(|e| io(&path, e))?;
    let tum = args.out.join(format!("robot{}_estimate.tum", args.robot));
    let own_times = out.times.get(out.track.first_keyframe..).unwrap_or(&[]);
    std::fs::write(&tum, crate::outputs::tum(own_times, &out.track.estimate))
        .map_err(|e| io(&tum, e))
}

/// Live sensors: receives until keyframe `k` is complete and appends it to the node's
/// stream; false once the streams ended before it (or stayed silent for `timeout` s).
fn next_keyframe(
    cut: &mut Cutter,
    node: &mut Node,
    net: &mut ZenohTransport,
    (k, timeout, spin): (usize, f64, Duration),
    rx: &SensorReceiver,
) -> Result<bool, ConfigError> {
    let start = Instant::now();
    loop {
        if cut.ready(k) {
            cut.release(&mut node.stream);
            return Ok(true);
        }
        if cut.ended_before(k) {
            return Ok(false);
        }
        if start.elapsed().as_secs_f64() > timeout {
            eprintln!(
                "robot {}: no sensor data for keyframe {k} within {timeout} s; the run ends",
                rx.me
            );
            cut.counts.add(Outcome::EstimatorSensorTimeout, 1);
            return Ok(false);
        }
        for (stream, bytes) in net.receive_sensors(poll(start + spin)).map_err(transport)? {
            cut.counts.add(Outcome::SensorInput, 1);
            let Some(on) = stream else {
                cut.counts.add(Outcome::SensorRejectedUnknownKey, 1);
                continue;
            };
            match SensorMessage::decode(&bytes, node.inbox.encoding, on, rx) {
                Ok(m) => {
                    cut.counts.add(Outcome::SensorAccepted, 1);
                    cut.push(on, m);
                }
                Err(e) => cut.counts.add(e.sensor_outcome(), 1),
            }
        }
    }
}

/// Listens until a team mate's message arrives; the keyframe after the newest one heard is
/// where a restarted node starts.
fn join_running_team(
    node: &mut Node,
    net: &mut ZenohTransport,
    timeout: f64,
) -> Result<usize, ConfigError> {
    let start = Instant::now();
    loop {
        let got = net.receive(Duration::from_millis(50)).map_err(transport)?;
        node.take(&got);
        if let Some(s) = node.inbox.newest() {
            return Ok((s + 1).min(node.keyframes()));
        }
        if start.elapsed().as_secs_f64() > timeout {
            return Err(field(
                "--rejoin",
                format!("no team mate heard within {timeout} s"),
            ));
        }
    }
}

/// The recorded time between keyframes `k` and `k + 1` (or `k − 1` and `k` at the end).
fn frame(times: &[f64], k: usize) -> f64 {
    match (times.get(k), times.get(k + 1), k.checked_sub(1)) {
        (Some(a), Some(b), _) => b - a,
        (Some(b), None, Some(p)) => b - times[p],
        _ => 0.0,
    }
}

fn io(p: &std::path::Path, e: std::io::Error) -> ConfigError {
    ConfigError::Io {
        file: p.display().to_string(),
        message: e.to_string(),
    }
}

fn transport(e: crate::team::TransportError) -> ConfigError {
    field("transport", e.to_string())
}

/// How long the next receive may block: not at all until `spin_until` (the thread yields
/// its core and polls again), then 20 ms.
fn poll(spin_until: Instant) -> Duration {
    if Instant::now() < spin_until {
        std::thread::yield_now();
        Duration::ZERO
    } else {
        Duration::from_millis(20)
    }
}

/// Sleeps until `spin` before `t`, then polls the clock (yielding) until `t`.
fn sleep_until(t: Instant, spin: Duration) {
    std::thread::sleep(t.saturating_duration_since(Instant::now() + spin));
    while Instant::now() < t {
        std::thread::yield_now();
    }
}

/// How long a node waits for its team mates' messages.
#[derive(Clone, Copy, Debug)]
enum Wait {
    /// At most these seconds; then the missing team mates become silent.
    Lockstep(f64),
    /// Until this instant (realtime clock).
    Until(Instant),
}

/// The realtime clock's start: `start_unix_ms` on this machine's clock, else now.
pub(crate) fn epoch_of(start_unix_ms: Option<u64>) -> Instant {
    let now = Instant::now();
    let Some(ms) = start_unix_ms else {
        return now;
    };
    let target = ms as i128 * 1_000_000;
    let offset = target - crate::team::message::unix_ns() as i128;
    let d = Duration::from_nanos(offset.unsigned_abs().min(u64::MAX as u128) as u64);
    if offset >= 0 {
        now + d
    } else {
        now.checked_sub(d).unwrap_or(now)
    }
}

/// Receives until every team mate that is not silent has sent its message of keyframe
/// `need`. Lockstep: re-sends every 100 ms the own messages a team mate has not
/// acknowledged (it may have started after they went out), and a team mate still missing
/// after the timeout becomes silent. Realtime: stops at the deadline.
fn wait_for_team(
    node: &mut Node,
    net: &mut ZenohTransport,
    (need, spin): (Option<usize>, Duration),
    wait: Wait,
    silent: &mut [bool],
    out: &mut NodeOutput,
) -> Result<(), ConfigError> {
    let start = Instant::now();
    let mut last_sent = start;
    loop {
        let got = net.receive(poll(start + spin)).map_err(transport)?;
        node.take(&got);
        let Some(s) = need else {
            // Nothing is due yet (delay); take what came.
            return Ok(());
        };
        for (j, q) in silent.iter_mut().enumerate() {
            if *q && j != node.id() && node.inbox.has_exactly(j, s) {
                *q = false;
            }
        }
        let missing: Vec<usize> = (0..silent.len())
            .filter(|&j| !silent[j] && !node.inbox.has_exactly(j, s))
            .collect();
        if missing.is_empty() {
            return Ok(());
        }
        match wait {
            Wait::Until(t) if Instant::now() >= t => return Ok(()),
            Wait::Until(_) => continue,
            Wait::Lockstep(timeout) if start.elapsed().as_secs_f64() > timeout => {
                for j in missing {
                    silent[j] = true;
                }
                out.peer_timeouts += 1;
                return Ok(());
            }
            Wait::Lockstep(_) => {}
        }
        if last_sent.elapsed() > Duration::from_millis(100) {
            for b in node.unacknowledged(silent) {
                net.publish(s, b).map_err(transport)?;
                out.republished += 1;
            }
            last_sent = Instant::now();
        }
    }
}

/// After the last keyframe: announces it and waits (at most `timeout` seconds) until every
/// team mate that is not silent has too, so that no one waits for a message that was still
/// in flight when this process ended.
fn finish_with_team(
    net: &mut ZenohTransport,
    silent: &[bool],
    timeout: f64,
    last: &[u8],
) -> Result<(), ConfigError> {
    let start = Instant::now();
    loop {
        if !last.is_empty() {
            net.publish(0, last).map_err(transport)?;
        }
        net.announce_done().map_err(transport)?;
        let done = net.peers_done();
        if (0..silent.len()).all(|j| silent[j] || done.contains(&j)) {
            // Once more, for a team mate that got here just before us.
            net.announce_done().map_err(transport)?;
            std::thread::sleep(Duration::from_millis(50));
            return Ok(());
        }
        if start.elapsed().as_secs_f64() > timeout {
            return Ok(());
        }
        std::thread::sleep(Duration::from_millis(100));
    }
}
