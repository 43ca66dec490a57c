//! `fgrcl config`, `fgrcl run`, `fgrcl ablate`, and the main command (no arguments: the
//! paper's ablation on the built-in simulation).

use std::path::PathBuf;
use std::process::ExitCode;

use clap::Args;

use crate::ablation::{ablate, paper_cases, product, Case};
use crate::config::{ConfigError, DEFAULT_TOML};
use crate::outputs::{table, write_all};
use crate::EXIT_BAD_INPUT;

/// Seeds of the main command.
pub const DEFAULT_SEEDS: usize = 20;

#[derive(Args, Debug, Clone, Default)]
pub struct ConfigArgs {
    #[command(flatten)]
    pub file: super::ConfigFile,
    /// Output folder (default: the config's output.dir).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Threads running cases in parallel.
    #[arg(long, default_value_t = 2)]
    pub threads: usize,
    /// Threads sharing the robots of each keyframe within one run (`run` uses 2).
    #[arg(long)]
    pub robot_threads: Option<usize>,
    /// Print the summary as JSON instead of the table.
    #[arg(long)]
    pub json: bool,
}

#[derive(Args, Debug, Clone, Default)]
pub struct AblateArgs {
    #[command(flatten)]
    pub common: ConfigArgs,
    /// A dimension of the product: `--vary association.method=oracle,none,jpda` (repeatable).
    #[arg(long)]
    pub vary: Vec<String>,
    /// A named case: `--case 'no-uwb:front_end.uwb.enabled=false'` (repeatable; `;` between
    /// several settings). Cases come after the `--vary` product.
    #[arg(long = "case")]
    pub cases: Vec<String>,
    /// The paper's cases (oracle, none without gate, none, gnn, pda, jpda, jpda-robust); the default when
    /// neither --vary nor --case is given.
    #[arg(long)]
    pub paper_cases: bool,
    /// The paper's Table 1 rows (odometry only, without UWB, without detection, proposed JPDA,
    /// GNN, none, oracle), for a dataset source.
    #[arg(long)]
    pub table1: bool,
    /// Seeds per case: the config's seed and the next ones.
    #[arg(long, default_value_t = DEFAULT_SEEDS)]
    pub seeds: usize,
}

fn fail(e: ConfigError) -> ExitCode {
    eprintln!("error: {e}");
    ExitCode::from(EXIT_BAD_INPUT)
}

pub fn print_default() -> ExitCode {
    print!("{DEFAULT_TOML}");
    ExitCode::SUCCESS
}

/// `fgrcl run`: one configuration, one seed, the same outputs as an ablation.
pub fn run(args: &ConfigArgs) -> ExitCode {
    let mut common = args.clone();
    common.robot_threads = Some(args.robot_threads.unwrap_or(2));
    let a = AblateArgs {
        common,
        cases: vec!["run:".into()],
        seeds: 1,
        ..Default::default()
    };
    ablate_cmd(&a)
}

pub fn ablate_cmd(args: &AblateArgs) -> ExitCode {
    match ablate_inner(args) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => fail(e),
    }
}

/// Runs (cases × seeds) one ablation may ask for.
pub const MAX_RUNS: usize = 10_000;

/// The cases of an ablation: the `--vary` product, then the named `--case`s (`label:` alone is
/// the configuration as it is), then Table 1's rows, then the paper's cases (also when nothing
/// else is asked); refused when there are no seeds, more than [`MAX_RUNS`] runs, or two labels
/// naming one output folder.
pub fn cases_of(
    vary: &[String],
    named: &[String],
    table1: bool,
    paper: bool,
    seeds: usize,
) -> Result<Vec<Case>, ConfigError> {
    if seeds == 0 {
        return Err(crate::config::field("--seeds", "must be at least 1"));
    }
    let mut cases: Vec<Case> = if vary.is_empty() {
        Vec::new()
    } else {
        product(vary)?
    };
    for s in named {
        if s.ends_with(':') {
            cases.push(Case {
                label: s.trim_end_matches(':').into(),
                sets: Vec::new(),
            });
        } else {
            cases.push(Case::parse(s)?);
        }
    }
    if table1 {
        cases.extend(crate::ablation::table1_cases());
    }
    if cases.is_empty() || paper {
        cases.extend(paper_cases());
    }
    // Every run's results are kept for the summary: bound the product before anything runs.
    let runs = cases.len().saturating_mul(seeds);
    if runs > MAX_RUNS {
        return Err(crate::config::field(
            "--seeds",
            format!(
                "{} cases × {seeds} seeds is {runs} runs, more than {MAX_RUNS} (each keeps its \
                 trajectories and figures for the summary)",
                cases.len(),
            ),
        ));
    }
    // Each case has its own row and its own `runs/` folder.
    let mut seen = std::collections::BTreeMap::new();
    for c in &cases {
        if let Some(other) = seen.insert(crate::outputs::slug(&c.label), &c.label) {
            return Err(crate::config::field(
                "--case",
                format!(
                    "the labels `{other}` and `{}` name the same case (folder runs/{}); give each case its own label",
                    c.label,
                    crate::outputs::slug(&c.label)
                ),
            ));
        }
    }
    Ok(cases)
}

fn ablate_inner(args: &AblateArgs) -> Result<(), ConfigError> {
    let c = &args.common;
    let base = c.file.load()?;
    let cases = cases_of(
        &args.vary,
        &args.cases,
        args.table1,
        args.paper_cases,
        args.seeds,
    )?;
    let out = c.out.clone().unwrap_or_else(|| base.output.dir.clone());
    // The output folder is made before anything runs: a path that cannot hold it fails now.
    std::fs::create_dir_all(&out).map_err(|e| ConfigError::Io {
        file: out.display().to_string(),
        message: format!("cannot create the output folder: {e}"),
    })?;
    let progress = match std::io::IsTerminal::is_terminal(&std::io::stderr()) {
        true => crate::ablation::Progress::Bar,
        false => crate::ablation::Progress::Lines,
    };
    let a = ablate(
        &base,
        cases,
        args.seeds,
        c.threads,
        c.robot_threads.unwrap_or(1),
        progress,
    )?;
    let n = a.cases.len() * a.seeds.len();
    let what = format!("{n} run{}", if n == 1 { "" } else { "s" });
    write_and_print(&a, &out, c.json, &what)?;
    let bad: Vec<String> = a
        .rows
        .iter()
        .filter(|r| !r.all_finite)
        .map(|r| format!("{} robot {}", r.case, r.robot))
        .collect();
    if !bad.is_empty() {
        eprintln!("warning: non-finite estimates in {}", bad.join(", "));
    }
    Ok(())
}

/// Writes an ablation's outputs to `out` and prints its table (or its rows as JSON), with a
/// closing line naming `what` ran.
pub fn write_and_print(
    a: &crate::ablation::Ablation,
    out: &std::path::Path,
    json: bool,
    what: &str,
) -> Result<(), ConfigError> {
    write_all(a, out)?;
    if json {
        println!(
            "{}",
            serde_json::to_string_pretty(&a.rows).unwrap_or_default()
        );
    } else {
        print!("{}", table(a));
        println!(
            "\n{what} in {:.1} s; summary.json, summary.csv, report.md, plots/ and runs/ in {}",
            a.wall_seconds,
            out.display()
        );
    }
    Ok(())
}
