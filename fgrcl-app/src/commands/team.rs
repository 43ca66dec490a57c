//! `fgrcl team`: one `fgrcl node` OS process per robot on this machine over Zenoh
//! (robot `R` listens on `tcp/127.0.0.1:<base-port + R>` and connects to the others), then
//! their outputs gathered into the `summary.json`, `summary.csv`, TUM files, plots and report
//! of `fgrcl run`.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitCode, Stdio};
use std::time::{Duration, Instant};

use clap::Args;

use super::node::{Clock, NodeOutput, Sensors, TransportKind};
use super::replay::ReplayOutput;
use crate::ablation::{Ablation, Case};
use crate::config::{field, ConfigError};
use crate::pipeline::RunResult;
use crate::team::message::Encoding;
use crate::EXIT_BAD_INPUT;

#[derive(Args, Debug, Clone)]
pub struct TeamArgs {
    /// The configuration (the same for every process of a team).
    #[command(flatten)]
    pub file: super::ConfigFile,
    #[arg(long, value_enum, default_value_t = TransportKind::Zenoh)]
    pub transport: TransportKind,
    #[arg(long, value_enum, default_value_t = Clock::Lockstep)]
    pub clock: Clock,
    /// `transport`: the nodes read their sensors from the live sensor keys, published by an
    /// `fgrcl replay` process started with them.
    #[arg(long, value_enum, default_value_t = Sensors::Recorded)]
    pub sensors: Sensors,
    /// Realtime clock: replay speed.
    #[arg(long, default_value_t = 1.0)]
    pub speed: f64,
    /// Robot R listens on tcp/127.0.0.1:<base-port + R>.
    #[arg(long, default_value_t = 7447)]
    pub base_port: u16,
    #[arg(long, default_value_t = 5.0)]
    pub peer_timeout: f64,
    #[arg(long, value_enum, default_value_t = Encoding::Postcard)]
    pub encoding: Encoding,
    /// Passed to every node (`fgrcl node --spin-ms`).
    #[arg(long, default_value_t = 2.0)]
    pub spin_ms: f64,
    /// Output folder (default: the config's output.dir); the nodes' own outputs and logs go
    /// to its `nodes/`.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Print the summary as JSON instead of the table.
    #[arg(long)]
    pub json: bool,
    /// A fault: SIGKILL robot R's process SECONDS after the start (`R@SECONDS`).
    #[arg(long, value_name = "R@SECONDS")]
    pub kill: Vec<String>,
    /// A fault: start robot R's node again SECONDS after the start, with `--rejoin`.
    #[arg(long, value_name = "R@SECONDS")]
    pub restart: Vec<String>,
}

/// A scheduled fault on one node's process.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Action {
    Kill,
    Restart,
}

fn schedule(args: &TeamArgs, robots: usize) -> Result<Vec<(f64, usize, Action)>, ConfigError> {
    let mut out = Vec::new();
    for (flag, list, action) in [
        ("--kill", &args.kill, Action::Kill),
        ("--restart", &args.restart, Action::Restart),
    ] {
        for s in list {
            let bad = || field(flag, format!("expected R@SECONDS, got `{s}`"));
            let (r, t) = s.split_once('@').ok_or_else(bad)?;
            let r: usize = r.trim().parse().map_err(|_| bad())?;
            let t: f64 = t.trim().parse().map_err(|_| bad())?;
            if r >= robots || !(t.is_finite() && t >= 0.0) {
                return Err(field(
                    flag,
                    format!("robot {r} of {robots}, at {t} s: needs a robot of the team and seconds >= 0"),
                ));
            }
            out.push((t, r, action));
        }
    }
    out.sort_by(|a, b| a.0.total_cmp(&b.0));
    Ok(out)
}

pub fn team(args: &TeamArgs) -> ExitCode {
    match team_inner(args) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::from(EXIT_BAD_INPUT)
        }
    }
}

fn io(p: &Path, e: impl std::fmt::Display) -> ConfigError {
    ConfigError::Io {
        file: p.display().to_string(),
        message: e.to_string(),
    }
}

/// `fgrcl <sub>` with the team's configuration, clock, timeouts, encoding and output folder.
fn command(args: &TeamArgs, sub: &str, out: &Path) -> Command {
    let exe = std::env::current_exe().unwrap_or_else(|_| PathBuf::from("fgrcl"));
    let mut cmd = Command::new(exe);
    cmd.arg(sub);
    if let Some(c) = &args.file.config {
        cmd.arg("--config").arg(c);
    }
    for s in &args.file.sets {
        cmd.arg("--set").arg(s);
    }
    cmd.arg("--clock")
        .arg(format!("{:?}", args.clock).to_lowercase())
        .arg("--speed")
        .arg(args.speed.to_string())
        .arg("--peer-timeout")
        .arg(args.peer_timeout.to_string())
        .arg("--encoding")
        .arg(format!("{:?}", args.encoding).to_lowercase())
        .arg("--out")
        .arg(out);
    cmd
}

/// The `fgrcl node` command line of robot `r`.
/// What every process of one team shares.
struct Launch<'a> {
    args: &'a TeamArgs,
    robots: usize,
    /// The nodes' output folder.
    nodes: PathBuf,
    /// Realtime clock: keyframe 0's wall-clock time.
    start_unix_ms: u64,
}

fn node_command(l: &Launch, r: usize, rejoin: bool) -> Command {
    let (args, robots) = (l.args, l.robots);
    let mut cmd = command(args, "node", &l.nodes);
    cmd.arg("--robot").arg(r.to_string());
    let port = |j: usize| args.base_port as usize + j;
    cmd.arg("--listen")
        .arg(format!("tcp/127.0.0.1:{}", port(r)));
    for j in (0..robots).filter(|&j| j != r) {
        cmd.arg("--connect")
            .arg(format!("tcp/127.0.0.1:{}", port(j)));
    }
    cmd.arg("--spin-ms").arg(args.spin_ms.to_string());
    if rejoin {
        cmd.arg("--rejoin");
    }
    if args.sensors == Sensors::Transport {
        cmd.arg("--sensors").arg("transport");
    }
    if args.clock == Clock::Realtime {
        cmd.arg("--start-unix-ms").arg(l.start_unix_ms.to_string());
    }
    cmd
}

fn spawn(l: &Launch, r: usize, rejoin: bool) -> Result<Child, ConfigError> {
    let log = l.nodes.join(format!(
        "robot{r}{}.log",
        if rejoin { "_rejoin" } else { "" }
    ));
    let f = std::fs::File::create(&log).map_err(|e| io(&log, e))?;
    node_command(l, r, rejoin)
        .stdout(Stdio::null())
        .stderr(f)
        .spawn()
        .map_err(|e| io(Path::new("fgrcl node"), e))
}

/// The `fgrcl replay` process of a team with live sensors: it connects to every node.
fn spawn_replay(l: &Launch) -> Result<Child, ConfigError> {
    let mut cmd = command(l.args, "replay", &l.nodes);
    for j in 0..l.robots {
        cmd.arg("--connect")
            .arg(format!("tcp/127.0.0.1:{}", l.args.base_port as usize + j));
    }
    cmd.arg("--start-unix-ms").arg(l.start_unix_ms.to_string());
    let log = l.nodes.join("replay.log");
    let f = std::fs::File::create(&log).map_err(|e| io(&log, e))?;
    cmd.stdout(Stdio::null())
        .stderr(f)
        .spawn()
        .map_err(|e| io(Path::new("fgrcl replay"), e))
}

fn team_inner(args: &TeamArgs) -> Result<(), ConfigError> {
    let c = args.file.load()?;
    let (inputs, _) = crate::pipeline::team_inputs(&c)?;
    let robots = inputs.robots;
    if args.base_port as usize + robots > u16::MAX as usize {
        return Err(field("--base-port", "the robots' ports pass 65535"));
    }
    let out = args.out.clone().unwrap_or_else(|| c.output.dir.clone());
    let nodes = out.join("nodes");
    std::fs::create_dir_all(&nodes).map_err(|e| io(&nodes, e))?;
    let start = Instant::now();
    let plan = schedule(args, robots)?;
    // Realtime: keyframe 0 two seconds from now, for every node.
    let t0 = crate::team::message::unix_ns() / 1_000_000 + 2000;
    let launch = Launch {
        args,
        robots,
        nodes: nodes.clone(),
        start_unix_ms: t0,
    };
    let mut children: Vec<Option<Child>> = (0..robots)
        .map(|r| spawn(&launch, r, false).map(Some))
        .collect::<Result<_, _>>()?;
    let mut replay = match args.sensors {
        Sensors::Transport => Some(spawn_replay(&launch)?),
        Sensors::Recorded => None,
    };
    let mut killed = vec![false; robots];
    for &(t, r, action) in &plan {
        let wait = Duration::from_secs_f64(t).saturating_sub(start.elapsed());
        std::thread::sleep(wait);
        match action {
            Action::Kill => {
                if let Some(mut ch) = children[r].take() {
                    // SIGKILL: the process ends at once, its state with it.
                    let _ = ch.kill();
                    let _ = ch.wait();
                    killed[r] = true;
                    let _ = std::fs::remove_file(nodes.join(format!("robot{r}.json")));
                }
            }
            Action::Restart => {
                if children[r].is_none() {
                    children[r] = Some(spawn(&launch, r, true)?);
                    killed[r] = false;
                }
            }
        }
    }
    let mut failed = Vec::new();
    for (r, ch) in children.iter_mut().enumerate() {
        if let Some(ch) = ch {
            match ch.wait() {
                Ok(s) if s.success() => {}
                Ok(s) => failed.push(format!("robot {r} ({s})")),
                Err(e) => failed.push(format!("robot {r} ({e})")),
            }
        }
    }
    if let Some(ch) = &mut replay {
        match ch.wait() {
            Ok(s) if s.success() => {}
            Ok(s) => failed.push(format!("replay ({s})")),
            Err(e) => failed.push(format!("replay ({e})")),
        }
    }
    if !failed.is_empty() {
        return Err(field(
            "team",
            format!(
                "node failed: {}; see {}",
                failed.join(", "),
                nodes.join("robot<R>.log").display()
            ),
        ));
    }
    let mut tracks = Vec::new();
    for (r, &gone) in killed.iter().enumerate() {
        if gone {
            // Killed and not restarted: no estimates.
            eprintln!("robot {r}: killed, no output");
            tracks.push(crate::estimator::RobotTrack {
                first_keyframe: inputs.keyframes(),
                ..Default::default()
            });
            continue;
        }
        let p = nodes.join(format!("robot{r}.json"));
        let text = std::fs::read_to_string(&p).map_err(|e| io(&p, e))?;
        let o: NodeOutput = serde_json::from_str(&text).map_err(|e| io(&p, e))?;
        tracks.push(o.track);
    }
    if replay.is_some() {
        // What the sensors dropped before publishing belongs to each robot's counts.
        let p = nodes.join("replay.json");
        let text = std::fs::read_to_string(&p).map_err(|e| io(&p, e))?;
        let o: ReplayOutput = serde_json::from_str(&text).map_err(|e| io(&p, e))?;
        for (t, c) in tracks.iter_mut().zip(&o.counts) {
            t.counts.merge(c);
        }
    }
    let run = RunResult::of(c.seed(), inputs.times.clone(), inputs.truth.clone(), tracks);
    let a = Ablation::of(
        &c,
        vec![Case {
            label: "run".into(),
            sets: Vec::new(),
        }],
        vec![c.seed()],
        vec![vec![run]],
        start.elapsed().as_secs_f64(),
    );
    let what = format!("{robots} node processes");
    super::run::write_and_print(&a, &out, args.json, &what)?;
    Ok(())
}

#[derive(Args, Debug, Clone)]
pub struct BenchTransportArgs {
    /// Messages to time.
    #[arg(long, default_value_t = 2000)]
    pub messages: usize,
    /// Payload size (bytes; MRCLAM's team messages average about 400).
    #[arg(long, default_value_t = 400)]
    pub bytes: usize,
    /// Between two messages (ms).
    #[arg(long, default_value_t = 2.0)]
    pub interval_ms: f64,
    #[arg(long, default_value_t = 17400)]
    pub port: u16,
    #[arg(long)]
    pub json: bool,
}

pub fn bench_transport(args: &BenchTransportArgs) -> ExitCode {
    let ok = args.interval_ms.is_finite()
        && (0.0..=1000.0).contains(&args.interval_ms)
        && (1..=1_000_000).contains(&args.messages)
        && (8..=1 << 20).contains(&args.bytes);
    if !ok {
        eprintln!("error: --messages 1..=1e6, --bytes 8..=1 MiB, --interval-ms 0..=1000");
        return ExitCode::from(EXIT_BAD_INPUT);
    }
    let interval = Duration::from_secs_f64(args.interval_ms * 1e-3);
    let mut l = match crate::team::zenoh::loopback_latency(
        args.port,
        args.messages,
        args.bytes,
        interval,
    ) {
        Ok(l) => l,
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::from(EXIT_BAD_INPUT);
        }
    };
    l.sort_by(f64::total_cmp);
    let q = |p: f64| {
        l.get(((l.len() as f64 - 1.0) * p).round() as usize)
            .copied()
            .unwrap_or(0.0)
    };
    let (median, p99, max) = (q(0.5), q(0.99), q(1.0));
    if args.json {
        println!(
            "{}",
            serde_json::json!({"messages": l.len(), "bytes": args.bytes,
                "median_us": median, "p99_us": p99, "max_us": max})
        );
    } else {
        println!(
            "zenoh loopback, {} messages of {} bytes: median {median:.1} µs, p99 {p99:.1} µs, max {max:.1} µs",
            l.len(),
            args.bytes
        );
    }
    ExitCode::SUCCESS
}
