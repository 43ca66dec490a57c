//! `fg-fuzz [--target NAME] [--cases N] [--seed S] [--crashes DIR]`: runs the fuzz targets
//! (all by default) and prints, per target, the cases tried, accepted and refused, the panics,
//! the largest single allocation and the rate. Inputs that panicked are written to DIR. Exit
//! code 1 if any input panicked, 2 for an unknown target.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::Parser;
use fg_fuzz::{run, TARGETS};

#[derive(Parser)]
#[command(about = "Fuzz every parser and decoder (stable toolchain)")]
struct Args {
    /// One target (g2o, graph, scan, config, set, mrclam, message, sensors) or `all`.
    #[arg(long, default_value = "all")]
    target: String,
    /// Inputs per target.
    #[arg(long, default_value_t = 100_000)]
    cases: u64,
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Where inputs that panicked are written.
    #[arg(long, default_value = "fuzz/crashes")]
    crashes: PathBuf,
}

fn main() -> ExitCode {
    let a = Args::parse();
    let chosen: Vec<_> = TARGETS
        .iter()
        .filter(|t| a.target == "all" || a.target == t.name)
        .collect();
    if chosen.is_empty() {
        let names: Vec<_> = TARGETS.iter().map(|t| t.name).collect();
        eprintln!(
            "error: --target {}: expected all or one of {}",
            a.target,
            names.join(", ")
        );
        return ExitCode::from(2);
    }
    println!(
        "| target | cases | accepted | refused | panics | largest allocation | seconds | cases/s |"
    );
    println!("|---|---:|---:|---:|---:|---:|---:|---:|");
    let mut failed = false;
    for t in chosen {
        let r = run(t, a.cases, a.seed, |n| eprint!("\r{}: {n} cases", t.name));
        eprint!("\r");
        println!(
            "| {} | {} | {} | {} | {} | {:.1} MB | {:.1} | {:.0} |",
            t.name,
            r.cases,
            r.accepted,
            r.rejected,
            r.panic_count,
            r.largest_allocation as f64 / 1e6,
            r.seconds,
            r.cases as f64 / r.seconds.max(1e-9)
        );
        for (i, (message, input)) in r.panics.iter().enumerate() {
            failed = true;
            let _ = std::fs::create_dir_all(&a.crashes);
            let p = a.crashes.join(format!("{}-{i}", t.name));
            let _ = std::fs::write(&p, input);
            eprintln!("{}: panic, input in {}: {message}", t.name, p.display());
        }
        failed |= r.panic_count > 0;
    }
    match failed {
        true => ExitCode::from(1),
        false => ExitCode::SUCCESS,
    }
}
