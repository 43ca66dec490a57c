//! `fgrcl check-jacobians [--json] [--cases N]`: the public Jacobian checker over every
//! registered factor kind, each built from its default configuration with random measurements.

use std::process::ExitCode;

use fg_core::jacobian_check::{check_plugin, CheckOptions};
use fg_core::registry::{factor_plugin, factor_plugins};

use crate::{EXIT_BAD_INPUT, EXIT_CHECK_FAILED};

/// Cases per kind one check may ask for.
const MAX_CASES: usize = 1_000_000;

pub fn run(as_json: bool, cases: usize, seed: u64, tolerance: f64, kind: Option<&str>) -> ExitCode {
    let plugins = match kind {
        None => factor_plugins(),
        Some(k) => match factor_plugin(k) {
            Ok(p) => vec![p],
            Err(e) => {
                eprintln!("error: {e}");
                return ExitCode::from(EXIT_BAD_INPUT);
            }
        },
    };
    if cases == 0 {
        eprintln!("error: --cases must be at least 1 (no case checks nothing)");
        return ExitCode::from(EXIT_BAD_INPUT);
    }
    if cases > MAX_CASES {
        eprintln!("error: --cases: at most {MAX_CASES} per kind (about a minute for each kind), got {cases}");
        return ExitCode::from(EXIT_BAD_INPUT);
    }
    if !(tolerance.is_finite() && tolerance > 0.0) {
        eprintln!("error: --tolerance must be finite and positive, got {tolerance}");
        return ExitCode::from(EXIT_BAD_INPUT);
    }
    let options = CheckOptions {
        step: None,
        tolerance,
    };
    let mut results = Vec::new();
    let mut failed = false;
    for p in plugins {
        match check_plugin(p, cases, seed, &options) {
            Ok(r) => {
                if r.max_rel_error.is_nan() || r.max_rel_error > tolerance {
                    failed = true;
                    if let Some(w) = &r.worst {
                        eprintln!("FAILED {} (seed {}):\n{w}", r.kind, r.worst_seed);
                    }
                }
                results.push(r);
            }
            Err(e) => {
                failed = true;
                eprintln!("error: {}: {e}", p.name);
            }
        }
    }
    if as_json {
        println!(
            "{}",
            serde_json::to_string_pretty(&results).unwrap_or_default()
        );
    } else {
        println!(
            "{:<26} {:>6} {:>14}  status",
            "kind", "cases", "max_rel_error"
        );
        for r in &results {
            let ok = if r.max_rel_error <= tolerance {
                "ok"
            } else {
                "FAILED"
            };
            println!(
                "{:<26} {:>6} {:>14.3e}  {ok}",
                r.kind, r.cases, r.max_rel_error
            );
        }
    }
    if failed {
        ExitCode::from(EXIT_CHECK_FAILED)
    } else {
        ExitCode::SUCCESS
    }
}
