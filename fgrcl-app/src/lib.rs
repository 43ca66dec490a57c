//! The `fgrcl` command line, as a library so that a plugin crate can build its own `fgrcl`
//! with its factors linked in (see `examples/plugin-compass`).

pub mod ablation;
pub mod commands;
pub mod config;
pub mod counts;
pub mod error;
pub mod estimator;
pub mod metrics;
pub mod outputs;
pub mod pipeline;
pub mod scenario;
pub mod team;

use std::io::Write;
use std::process::ExitCode;

use fg_core::registry::PluginCrate;

use clap::{Parser, Subcommand};

/// Exit code for bad input (configs, files, arguments).
pub const EXIT_BAD_INPUT: u8 = 2;
/// Exit code when a check ran and failed.
pub const EXIT_CHECK_FAILED: u8 = 1;

#[derive(Parser, Debug)]
#[command(
    name = "fgrcl",
    version,
    about = "FG-RCL: resilient cooperative localization on factor graphs",
    args_conflicts_with_subcommands = true
)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Option<Command>,
    /// Without a command: the paper's ablation on the built-in simulation (these options as
    /// for `ablate`).
    #[command(flatten)]
    pub main: commands::run::AblateArgs,
}

#[derive(Subcommand, Debug)]
pub enum Command {
    /// Print the complete default configuration, commented (`--default`).
    Config {
        /// Print the built-in default (the only form for now).
        #[arg(long)]
        default: bool,
    },
    /// Run one configuration (one seed) and write its outputs.
    Run(commands::run::ConfigArgs),
    /// Run cases (a --vary product and/or named --case's) over seeds and write the summary,
    /// trajectories, plots and report.
    Ablate(commands::run::AblateArgs),
    /// List the registered plugins (factors, associators, solvers).
    Plugins {
        /// Print JSON: {"factors": [...], "associators": [...], "solvers": [...]}.
        #[arg(long)]
        json: bool,
    },
    /// Check every registered factor kind's analytic Jacobians against central differences.
    CheckJacobians {
        /// Print JSON: [{"kind", "cases", "max_rel_error"}, ...].
        #[arg(long)]
        json: bool,
        /// Random cases per kind.
        #[arg(long, default_value_t = 256)]
        cases: usize,
        /// First seed; case i uses seed + i.
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Largest accepted relative error.
        #[arg(long, default_value_t = 1e-6)]
        tolerance: f64,
        /// Check only this kind.
        #[arg(long)]
        kind: Option<String>,
    },
    /// Optimise a g2o or TORO pose graph and print the solver's report.
    Solve(commands::solve::SolveArgs),
    /// Associate detections to targets for one scan or an array of scans (JSON).
    Assoc(commands::assoc::AssocArgs),
    /// Write the centralized batch problem of a run (identities known) as JSON, for an
    /// offline reference (`bench/offline_gtsam.py`).
    Graph(commands::graph::GraphArgs),
    /// Time sliding-window steps on a synthetic team problem (median and p99 per step).
    BenchWindow(commands::bench::BenchWindowArgs),
    /// Run one robot's estimator as its own process, exchanging messages with its team
    /// mates over Zenoh.
    #[cfg(feature = "zenoh")]
    Node(commands::node::NodeArgs),
    /// Run one `fgrcl node` process per robot on this machine over Zenoh and gather their
    /// outputs like `fgrcl run`.
    #[cfg(feature = "zenoh")]
    Team(commands::team::TeamArgs),
    /// Publish a source's recorded sensor streams on the live sensor keys, for nodes run
    /// with `--sensors transport`.
    #[cfg(feature = "zenoh")]
    Replay(commands::replay::ReplayArgs),
    /// Publish-to-receive latency of Zenoh on loopback (median, p99, max).
    #[cfg(feature = "zenoh")]
    BenchTransport(commands::team::BenchTransportArgs),
    /// `node` and `team` need a build with the `zenoh` feature.
    #[cfg(not(feature = "zenoh"))]
    #[command(name = "node", aliases = ["team", "replay"], disable_help_flag = true)]
    NeedsZenoh {
        #[arg(trailing_var_arg = true, allow_hyphen_values = true, hide = true)]
        rest: Vec<String>,
    },
}

/// Runs the command line and exits with its code: 0 done, [`EXIT_CHECK_FAILED`] a failed
/// check, [`EXIT_BAD_INPUT`] bad input or a broken plugin registration. It never returns, so
/// a `main` that calls it exits with the command's code in every form it can be written.
pub fn main() -> ! {
    main_with(&[])
}

/// [`main`] with the plugin crates a binary links (`&[&my_plugins::PLUGINS]`, declared with
/// `fg_core::plugin_crate!`): each declared kind must be registered, and no name twice.
pub fn main_with(plugins: &[&PluginCrate]) -> ! {
    let code = run_command(plugins);
    // The process ends here; a failed flush has nowhere left to be reported.
    let _ = std::io::stdout().flush();
    let _ = std::io::stderr().flush();
    std::process::exit(code_number(code))
}

/// The number of an exit code this crate returns.
fn code_number(code: ExitCode) -> i32 {
    [0, EXIT_CHECK_FAILED, EXIT_BAD_INPUT]
        .into_iter()
        .find(|&n| ExitCode::from(n) == code)
        .map_or(1, i32::from)
}

/// Diagnostics (a solve that failed, a message rejected, with the robot, keyframe and
/// reason as fields) go to standard error at the levels `FGRCL_LOG` names, as
/// `fgrcl_app=warn` (ours) or `warn` (Zenoh's too); without it nothing is shown (the counts
/// in the outputs hold every outcome).
fn init_logging(filter: Option<&str>) -> Result<(), String> {
    use tracing_subscriber::filter::{LevelFilter, Targets};
    use tracing_subscriber::prelude::*;
    let targets = match filter {
        None => Targets::new().with_default(LevelFilter::OFF),
        Some(text) => text.parse::<Targets>().map_err(|e| {
            format!(
                "FGRCL_LOG={}: {e} (expected levels as `fgrcl_app=warn` or `fgrcl_app::team=debug,warn`)",
                fg_core::text::clip(text)
            )
        })?,
    };
    let fmt = tracing_subscriber::fmt::layer()
        .with_writer(std::io::stderr)
        .with_ansi(false)
        .without_time();
    // A subscriber set before (a test harness) is kept.
    let _ = tracing_subscriber::registry()
        .with(fmt.with_filter(targets))
        .try_init();
    Ok(())
}

/// Every registry whole and free of duplicate names.
fn check_registries(plugins: &[&PluginCrate]) -> Result<(), fg_core::RegistryError> {
    let mut crates = vec![&fg_factors::PLUGINS];
    crates.extend_from_slice(plugins);
    fg_core::registry::check_linked(&crates)?;
    fg_core::registry::check_unique::<fg_solvers::SolverPlugin>()?;
    fg_core::registry::check_unique::<fg_solvers::ConstraintPlugin>()?;
    fg_core::registry::check_unique::<fg_assoc::AssociatorPlugin>()?;
    fg_core::registry::check_unique::<scenario::SourcePlugin>()
}

fn run_command(plugins: &[&PluginCrate]) -> ExitCode {
    // Rust ignores SIGPIPE, so printing into a closed pipe (`fgrcl solve --json | head`) would
    // panic; the default action ends the process quietly, as other command-line tools do.
    #[cfg(unix)]
    // SAFETY: setting a signal's disposition to the default before any thread starts.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
    fg_solvers::link();
    fg_assoc::link();
    if let Err(e) = init_logging(std::env::var("FGRCL_LOG").ok().as_deref()) {
        eprintln!("error: {e}");
        return ExitCode::from(EXIT_BAD_INPUT);
    }
    if let Err(e) = check_registries(plugins) {
        eprintln!("error: {e}");
        return ExitCode::from(EXIT_BAD_INPUT);
    }
    let cli = Cli::parse();
    match cli.command {
        None => commands::run::ablate_cmd(&cli.main),
        Some(Command::Config { .. }) => commands::run::print_default(),
        Some(Command::Run(args)) => commands::run::run(&args),
        Some(Command::Ablate(args)) => commands::run::ablate_cmd(&args),
        Some(Command::Plugins { json }) => commands::plugins::run(json),
        Some(Command::CheckJacobians {
            json,
            cases,
            seed,
            tolerance,
            kind,
        }) => commands::check_jacobians::run(json, cases, seed, tolerance, kind.as_deref()),
        Some(Command::Solve(args)) => commands::solve::run(&args),
        Some(Command::BenchWindow(args)) => commands::bench::run(&args),
        Some(Command::Graph(args)) => commands::graph::run(&args),
        Some(Command::Assoc(args)) => commands::assoc::run(&args),
        #[cfg(feature = "zenoh")]
        Some(Command::Node(args)) => commands::node::node(&args),
        #[cfg(feature = "zenoh")]
        Some(Command::Team(args)) => commands::team::team(&args),
        #[cfg(feature = "zenoh")]
        Some(Command::Replay(args)) => commands::replay::replay(&args),
        #[cfg(feature = "zenoh")]
        Some(Command::BenchTransport(args)) => commands::team::bench_transport(&args),
        #[cfg(not(feature = "zenoh"))]
        Some(Command::NeedsZenoh { .. }) => {
            eprintln!(
                "error: `fgrcl node`, `fgrcl team` and `fgrcl replay` need the zenoh feature: \
                 cargo build --release -p fgrcl-app --features zenoh"
            );
            ExitCode::from(EXIT_BAD_INPUT)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_exit_code_keeps_its_number() {
        for n in [0, EXIT_CHECK_FAILED, EXIT_BAD_INPUT] {
            assert_eq!(code_number(ExitCode::from(n)), i32::from(n));
        }
        assert_eq!(code_number(ExitCode::SUCCESS), 0);
        assert_eq!(code_number(ExitCode::FAILURE), 1);
    }

    #[test]
    fn a_bad_log_filter_is_refused_naming_the_variable() {
        let e = init_logging(Some("fgrcl_app=loud")).unwrap_err();
        assert!(
            e.starts_with("FGRCL_LOG=fgrcl_app=loud:") && e.contains("warn"),
            "{e}"
        );
        init_logging(Some("fgrcl_app::team=debug,warn")).unwrap();
        init_logging(None).unwrap();
    }
}
