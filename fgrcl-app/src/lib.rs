//! The `fgrcl` command line, as a library so that a plugin crate can build its own `fgrcl`
//! with its factors linked in (see `examples/plugin-compass`).

pub mod commands;
pub mod scenario;

use std::process::ExitCode;

use clap::{Parser, Subcommand};

/// Exit code for bad input (configs, files, arguments).
pub const EXIT_BAD_INPUT: u8 = 2;
/// Exit code when a check ran and failed.
pub const EXIT_CHECK_FAILED: u8 = 1;

#[derive(Parser, Debug)]
#[command(
    name = "fgrcl",
    version,
    about = "FG-RCL: resilient cooperative localization on factor graphs"
)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Option<Command>,
}

#[derive(Subcommand, Debug)]
pub enum Command {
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
    /// Time sliding-window steps on a synthetic team problem (median and p99 per step).
    BenchWindow(commands::bench::BenchWindowArgs),
}

/// Runs the command line; call from `main`.
pub fn main() -> ExitCode {
    fg_factors::link();
    fg_solvers::link();
    fg_assoc::link();
    let cli = Cli::parse();
    match cli.command {
        None => commands::plugins::run(false),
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
        Some(Command::Assoc(args)) => commands::assoc::run(&args),
    }
}
