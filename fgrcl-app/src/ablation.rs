//! Ablations: cases (sets of `path=value` overrides, from `--vary` products or named
//! `--case`s) crossed with seeds, run on both cores, summarised per case and robot.

use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering};

use fg_assoc::metrics::IdentityMetrics;
use rayon::prelude::*;
use serde::Serialize;

use crate::config::{field, Config, ConfigError};
use crate::estimator::Counts;
use crate::metrics::RobotErrors;
use crate::pipeline::{run_with_progress, RunResult};

/// One case of an ablation.
#[derive(Clone, Debug, Serialize)]
pub struct Case {
    pub label: String,
    pub sets: Vec<String>,
}

impl Case {
    /// `label:path=value;path=value`, or `path=value;...` labelled by its values.
    pub fn parse(s: &str) -> Result<Self, ConfigError> {
        let (label, rest) = match s.split_once(':') {
            Some((l, r)) if !l.contains('=') => (Some(l.trim().to_string()), r),
            _ => (None, s),
        };
        let sets: Vec<String> = rest
            .split(';')
            .map(|x| x.trim().to_string())
            .filter(|x| !x.is_empty())
            .collect();
        if sets.iter().any(|x| !x.contains('=')) {
            return Err(field(s, "a case is [label:]path=value[;path=value...]"));
        }
        Ok(Self {
            label: label.unwrap_or_else(|| label_of(&sets)),
            sets,
        })
    }
}

fn label_of(sets: &[String]) -> String {
    if sets.is_empty() {
        return "base".into();
    }
    sets.iter()
        .map(|s| {
            s.split_once('=')
                .map_or(s.as_str(), |x| x.1)
                .trim_matches('"')
        })
        .collect::<Vec<_>>()
        .join(",")
}

/// The product of `--vary path=v1,v2,...` dimensions (values split on commas outside
/// brackets).
pub fn product(varies: &[String]) -> Result<Vec<Case>, ConfigError> {
    let mut cases = vec![Vec::<String>::new()];
    for v in varies {
        let (path, values) = v
            .split_once('=')
            .ok_or_else(|| field(v.as_str(), "expected --vary path=v1,v2,..."))?;
        let mut parts = Vec::new();
        let (mut depth, mut cur) = (0i32, String::new());
        for ch in values.chars() {
            match ch {
                '[' | '{' => depth += 1,
                ']' | '}' => depth -= 1,
                _ => {}
            }
            if ch == ',' && depth == 0 {
                parts.push(std::mem::take(&mut cur));
            } else {
                cur.push(ch);
            }
        }
        parts.push(cur);
        cases = cases
            .into_iter()
            .flat_map(|c| {
                parts.iter().map(move |p| {
                    let mut c = c.clone();
                    c.push(format!("{}={}", path.trim(), p.trim()));
                    c
                })
            })
            .collect();
    }
    Ok(cases
        .into_iter()
        .map(|sets| Case {
            label: label_of(&sets),
            sets,
        })
        .collect())
}

#[derive(Clone, Debug, Default, Serialize)]
pub struct Stats {
    pub mean: f64,
    pub std: f64,
    pub min: f64,
    pub max: f64,
    /// Per seed, in the order of the summary's `seeds`.
    pub values: Vec<f64>,
}

impl Stats {
    pub fn of(xs: &[f64]) -> Self {
        if xs.is_empty() {
            return Self {
                mean: f64::NAN,
                std: f64::NAN,
                min: f64::NAN,
                max: f64::NAN,
                values: Vec::new(),
            };
        }
        let n = xs.len() as f64;
        let mean = xs.iter().sum::<f64>() / n;
        let var = xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n;
        Self {
            mean,
            std: var.sqrt(),
            min: xs.iter().copied().fold(f64::INFINITY, f64::min),
            max: xs.iter().copied().fold(f64::NEG_INFINITY, f64::max),
            values: xs.to_vec(),
        }
    }
}

fn quantile(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let i = ((sorted.len() - 1) as f64 * q).round() as usize;
    sorted[i]
}

/// The mean of the scales that are known, `None` if none is.
fn mean_scale(scales: impl Iterator<Item = Option<[f64; 2]>>) -> Option<[f64; 2]> {
    let known: Vec<[f64; 2]> = scales.flatten().collect();
    let n = known.len() as f64;
    (!known.is_empty()).then(|| {
        let s = known
            .iter()
            .fold([0.0; 2], |a, c| [a[0] + c[0], a[1] + c[1]]);
        [s[0] / n, s[1] / n]
    })
}

/// One row of the summary: a case and a robot over all seeds.
#[derive(Clone, Debug, Default, Serialize)]
pub struct Row {
    pub case: String,
    pub robot: usize,
    pub seeds: usize,
    pub position_rmse: Stats,
    pub aligned_position_rmse: Stats,
    /// Per-keyframe aligned formation RMSE.
    pub formation_rmse: Stats,
    /// Heading after each keyframe's formation alignment (deg).
    pub formation_heading_rmse_deg: Stats,
    /// Relative positions in the world frame.
    pub relative_position_rmse: Stats,
    /// Of the fixed-lag estimates (each keyframe as it left the window).
    pub smoothed_position_rmse: Stats,
    pub smoothed_heading_rmse_deg: Stats,
    pub smoothed_formation_rmse: Stats,
    pub smoothed_formation_heading_rmse_deg: Stats,
    pub heading_rmse_deg: Stats,
    pub max_position_error: f64,
    pub step_ms_median: f64,
    /// The update's thread CPU time, median and 99th percentile (ms).
    pub step_cpu_ms_median: f64,
    pub step_cpu_ms_p99: f64,
    pub step_ms_p99: f64,
    /// Summed over seeds.
    pub detections_total: usize,
    pub detections_validated: usize,
    pub identity: IdentityMetrics,
    pub solve_failures: usize,
    pub all_finite: bool,
    pub counts: Counts,
    /// Own odometry scale `[forward, yaw]` at the end, mean over seeds (self-calibrating
    /// odometry only).
    pub odometry_scale: Option<[f64; 2]>,
    /// The team messages this robot sent, over all seeds.
    pub messages: MessageSummary,
}

/// What a robot sent over its runs.
#[derive(Clone, Debug, Default, Serialize)]
pub struct MessageSummary {
    pub sent: usize,
    pub mean_bytes: f64,
    pub max_bytes: usize,
    pub slots_per_message: f64,
    /// Bytes sent per second of the runs.
    pub bytes_per_second: f64,
}

impl MessageSummary {
    fn of<'a>(stats: impl Iterator<Item = &'a crate::team::MessageStats>) -> Self {
        let (mut sent, mut bytes, mut max, mut slots, mut secs) = (0, 0, 0, 0, 0.0);
        for s in stats {
            sent += s.sent;
            bytes += s.bytes_sent;
            max = max.max(s.max_bytes);
            slots += s.slots_sent;
            secs += s.duration;
        }
        let per = |x: usize| x as f64 / sent.max(1) as f64;
        Self {
            sent,
            mean_bytes: per(bytes),
            max_bytes: max,
            slots_per_message: per(slots),
            bytes_per_second: if secs > 0.0 { bytes as f64 / secs } else { 0.0 },
        }
    }
}

pub struct Ablation {
    pub base: Config,
    pub cases: Vec<Case>,
    pub seeds: Vec<u64>,
    /// `runs[case][seed]`.
    pub runs: Vec<Vec<RunResult>>,
    pub rows: Vec<Row>,
    pub wall_seconds: f64,
}

/// What an ablation tells while it runs.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Progress {
    /// A progress bar on standard error (a terminal).
    Bar,
    /// One status line per run on standard error (a log).
    Lines,
    /// Nothing (a library caller).
    Quiet,
}

/// Runs every case over every seed on up to `threads` threads.
pub fn ablate(
    base: &Config,
    cases: Vec<Case>,
    n_seeds: usize,
    threads: usize,
    robot_threads: usize,
    progress: Progress,
) -> Result<Ablation, ConfigError> {
    let start = std::time::Instant::now();
    let seed0 = base.seed();
    let seeds: Vec<u64> = (0..n_seeds as u64).map(|s| seed0 + s).collect();
    // Every case's config is checked before any runs.
    let configs: Vec<Config> = cases
        .iter()
        .map(|c| base.with_sets(&c.sets))
        .collect::<Result<_, _>>()?;
    // Every source's inputs (dataset files, spans, sizes) are read and checked once before any
    // run: a bad file fails the command, not a run in the middle of it.
    let mut sources = std::collections::BTreeSet::new();
    for c in &configs {
        if sources.insert(serde_json::to_string(&c.source).unwrap_or_default()) {
            c.source()?.recording()?;
        }
    }
    let jobs: Vec<(usize, usize)> = (0..cases.len())
        .flat_map(|c| (0..seeds.len()).map(move |s| (c, s)))
        .collect();
    // The bar moves by keyframes: PER_RUN steps per run.
    const PER_RUN: u64 = 1000;
    let bar = if progress == Progress::Bar {
        indicatif::ProgressBar::new(jobs.len() as u64 * PER_RUN)
    } else {
        indicatif::ProgressBar::hidden()
    };
    bar.set_style(
        indicatif::ProgressStyle::with_template("{bar:40} {msg} {elapsed} (eta {eta})")
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    bar.set_message(format!("0/{} runs", jobs.len()));
    let finished = AtomicUsize::new(0);
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads.max(1))
        .build()
        .map_err(|e| field("--threads", e.to_string()))?;
    let results: Vec<Result<RunResult, ConfigError>> = pool.install(|| {
        jobs.par_iter()
            .map(|&(c, s)| {
                let mut cfg = configs[c].clone();
                cfg.set_seed(seeds[s]);
                let t = std::time::Instant::now();
                let shown = AtomicU64::new(0);
                let report = |k: usize, total: usize| {
                    let now = PER_RUN * k as u64 / total.max(1) as u64;
                    bar.inc(now.saturating_sub(shown.swap(now, Ordering::Relaxed)));
                    if jobs.len() == 1 {
                        bar.set_message(format!("keyframe {k}/{total}"));
                    }
                };
                let r = run_with_progress(&cfg, robot_threads, &report);
                bar.inc(PER_RUN.saturating_sub(shown.load(Ordering::Relaxed)));
                let done = finished.fetch_add(1, Ordering::Relaxed) + 1;
                if jobs.len() > 1 {
                    bar.set_message(format!("{done}/{} runs", jobs.len()));
                }
                if progress == Progress::Lines {
                    // Without a terminal: one status line per run.
                    eprintln!(
                        "run {done}/{}: case `{}` seed {} {} in {:.1} s",
                        jobs.len(),
                        cases[c].label,
                        seeds[s],
                        if r.is_ok() { "done" } else { "failed" },
                        t.elapsed().as_secs_f64()
                    );
                }
                r
            })
            .collect()
    });
    bar.finish_and_clear();
    let mut flat = results.into_iter();
    let mut runs = Vec::new();
    for _ in &cases {
        let mut per = Vec::new();
        for _ in &seeds {
            match flat.next() {
                Some(r) => per.push(r?),
                None => return Err(field("", "a run did not finish")),
            }
        }
        runs.push(per);
    }
    Ok(Ablation::of(
        base,
        cases,
        seeds,
        runs,
        start.elapsed().as_secs_f64(),
    ))
}

impl Ablation {
    /// The ablation of runs made elsewhere (`runs[case][seed]`), with its summary rows.
    pub fn of(
        base: &Config,
        cases: Vec<Case>,
        seeds: Vec<u64>,
        runs: Vec<Vec<RunResult>>,
        wall_seconds: f64,
    ) -> Self {
        let rows = summarise(&cases, &runs);
        Ablation {
            base: base.clone(),
            cases,
            seeds,
            runs,
            rows,
            wall_seconds,
        }
    }
}

fn summarise(cases: &[Case], runs: &[Vec<RunResult>]) -> Vec<Row> {
    let mut rows = Vec::new();
    for (case, per) in cases.iter().zip(runs) {
        let n_robots = per.first().map_or(0, |r| r.robots.len());
        for robot in 0..n_robots {
            let pos: Vec<f64> = per.iter().map(|r| r.errors[robot].position_rmse).collect();
            let head: Vec<f64> = per
                .iter()
                .map(|r| r.errors[robot].heading_rmse_deg)
                .collect();
            let mut times: Vec<f64> = per
                .iter()
                .flat_map(|r| r.robots[robot].step_seconds.iter().map(|s| s * 1e3))
                .collect();
            times.sort_by(f64::total_cmp);
            let mut cpu: Vec<f64> = per
                .iter()
                .flat_map(|r| r.robots[robot].step_cpu_seconds.iter().map(|s| s * 1e3))
                .collect();
            cpu.sort_by(f64::total_cmp);
            let mut identity = IdentityMetrics::default();
            let mut counts = Counts::default();
            for r in per {
                identity.add(&r.robots[robot].identity);
                counts.merge(&r.robots[robot].counts);
            }
            let of = |f: &dyn Fn(&RobotErrors) -> f64| {
                Stats::of(&per.iter().map(|r| f(&r.errors[robot])).collect::<Vec<_>>())
            };
            rows.push(Row {
                case: case.label.clone(),
                robot,
                seeds: per.len(),
                position_rmse: Stats::of(&pos),
                aligned_position_rmse: of(&|e| e.aligned_position_rmse),
                formation_rmse: of(&|e| e.formation_rmse),
                formation_heading_rmse_deg: of(&|e| e.formation_heading_rmse_deg),
                relative_position_rmse: of(&|e| e.relative_position_rmse),
                smoothed_position_rmse: of(&|e| e.smoothed_position_rmse),
                smoothed_heading_rmse_deg: of(&|e| e.smoothed_heading_rmse_deg),
                smoothed_formation_rmse: of(&|e| e.smoothed_formation_rmse),
                smoothed_formation_heading_rmse_deg: of(&|e| e.smoothed_formation_heading_rmse_deg),
                heading_rmse_deg: Stats::of(&head),
                max_position_error: per
                    .iter()
                    .map(|r| r.errors[robot].max_position_error)
                    .fold(0.0, f64::max),
                step_ms_median: quantile(&times, 0.5),
                step_cpu_ms_median: quantile(&cpu, 0.5),
                step_cpu_ms_p99: quantile(&cpu, 0.99),
                step_ms_p99: quantile(&times, 0.99),
                detections_total: per
                    .iter()
                    .map(|r| r.robots[robot].detections_total.iter().sum::<usize>())
                    .sum(),
                detections_validated: per
                    .iter()
                    .map(|r| r.robots[robot].detections_validated.iter().sum::<usize>())
                    .sum(),
                identity,
                solve_failures: per.iter().map(|r| r.robots[robot].solve_failures).sum(),
                all_finite: per.iter().all(|r| r.errors[robot].finite),
                counts,
                odometry_scale: mean_scale(per.iter().map(|r| r.robots[robot].odometry_scale)),
                messages: MessageSummary::of(per.iter().map(|r| &r.robots[robot].messages)),
            });
        }
    }
    rows
}

/// The paper's Section 3.1 cases (case 1, ground truth, is drawn in the plots): case 2
/// `oracle` (true detections only), case 3 `none` without a gate (no association at all),
/// case 4 `jpda`, with `none` gated, `gnn` and `pda` as extra rows, and `jpda-robust`: JPDA
/// with a 90% gate and a Cauchy kernel on the detection factors (ours, not the paper's).
pub fn paper_cases() -> Vec<Case> {
    [
        "oracle:association.method=oracle",
        "none-ungated:association.method=none;association.p_g=1.0",
        "none:association.method=none",
        "gnn:association.method=gnn",
        "pda:association.method=pda",
        "jpda:association.method=jpda",
        "jpda-robust:association.method=jpda;association.p_g=0.9;front_end.detection.config.robust={type=\"cauchy\",k=1.0}",
    ]
    .iter()
    .filter_map(|s| Case::parse(s).ok())
    .collect()
}

/// The paper's Table 1 rows on real data (without UWB, without detection, proposed), with
/// odometry alone, GNN, no association and the oracle identities.
pub fn table1_cases() -> Vec<Case> {
    [
        "odometry-only:front_end.uwb.enabled=false;front_end.detection.enabled=false",
        "without-uwb:front_end.uwb.enabled=false;association.method=jpda",
        "without-detection:front_end.detection.enabled=false",
        "proposed-jpda:association.method=jpda",
        "gnn:association.method=gnn",
        "none:association.method=none",
        "oracle:association.method=oracle",
    ]
    .iter()
    .filter_map(|s| Case::parse(s).ok())
    .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cases_from_vary_and_case_strings() {
        let c = product(&[
            "association.method=gnn,jpda".into(),
            "back_end.window=5,10".into(),
        ])
        .unwrap();
        assert_eq!(c.len(), 4);
        assert_eq!(c[0].label, "gnn,5");
        assert_eq!(
            c[3].sets,
            vec!["association.method=jpda", "back_end.window=10"]
        );
        let c = product(&["front_end.start_prior_sigmas=[0.1,0.1,0.01],[1,1,1]".into()]).unwrap();
        assert_eq!(c.len(), 2);
        let c = Case::parse("no-uwb:front_end.uwb.enabled=false;association.method=jpda").unwrap();
        assert_eq!(c.label, "no-uwb");
        assert_eq!(c.sets.len(), 2);
        assert!(Case::parse("x:bad").is_err());
        assert_eq!(paper_cases().len(), 7);
        assert_eq!(table1_cases().len(), 7);
    }

    #[test]
    fn stats_and_quantiles() {
        let s = Stats::of(&[1.0, 2.0, 3.0]);
        assert!((s.mean - 2.0).abs() < 1e-12 && s.min == 1.0 && s.max == 3.0);
        assert!((s.std - (2.0f64 / 3.0).sqrt()).abs() < 1e-12);
        let v: Vec<f64> = (0..101).map(f64::from).collect();
        assert_eq!(quantile(&v, 0.99), 99.0);
        assert_eq!(quantile(&v, 0.5), 50.0);
    }
}
