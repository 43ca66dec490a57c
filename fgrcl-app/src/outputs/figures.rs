//! The figures of an ablation: per robot its trajectories against ground truth and its
//! detections (a panel per case), its position error over time, and the RMSE bars of every
//! case with their spread over seeds.

use std::path::{Path, PathBuf};

use super::io;
use super::plots::{self, color, Bar, BarChart, Figure, Panel, Series, Style, GREY};
use crate::ablation::Ablation;
use crate::config::ConfigError;
use crate::pipeline::RunResult;

/// "over N seeds" or "seed S".
fn seeds_phrase(a: &Ablation) -> String {
    match a.seeds.as_slice() {
        [s] => format!("seed {s}"),
        s => format!("{} seeds", s.len()),
    }
}

fn first_seed(a: &Ablation) -> u64 {
    a.seeds.first().copied().unwrap_or(0)
}

/// A panel per case, drawn from the case's first run.
fn per_case(a: &Ablation, series: impl Fn(usize, &RunResult) -> Vec<Series>) -> Vec<Panel> {
    a.cases
        .iter()
        .enumerate()
        .map(|(c, case)| Panel {
            title: case.label.clone(),
            series: series(c, &a.runs[c][0]),
        })
        .collect()
}

fn trajectories(a: &Ablation, r: usize) -> Figure {
    let panels = per_case(a, |c, run| {
        vec![
            Series {
                name: "ground truth".into(),
                points: run.truth[r].iter().map(|p| (p.t.x, p.t.y)).collect(),
                color: GREY,
                style: Style::Dashed,
                ends: true,
            },
            Series {
                name: "estimate".into(),
                points: run.robots[r]
                    .estimate
                    .iter()
                    .map(|p| (p.t.x, p.t.y))
                    .collect(),
                color: color(c + 1),
                style: Style::Solid,
                ends: true,
            },
        ]
    });
    Figure {
        title: format!(
            "Robot {r}: online estimate and ground truth, seed {} (circle: start, cross: end)",
            first_seed(a)
        ),
        x_label: "x (m)".into(),
        y_label: "y (m)".into(),
        panels,
        equal_axes: true,
        integer_y: false,
    }
}

fn position_error(a: &Ablation, r: usize) -> Figure {
    let series = a
        .cases
        .iter()
        .enumerate()
        .map(|(c, case)| {
            let per = &a.runs[c];
            let steps = per[0].times.len();
            Series {
                name: case.label.clone(),
                points: (0..steps)
                    .filter_map(|k| {
                        // A restarted node's errors begin at its first keyframe.
                        let mut sq = 0.0;
                        for run in per {
                            let i = k.checked_sub(run.robots[r].first_keyframe)?;
                            sq += run.errors[r].position_error.get(i)?.powi(2);
                        }
                        Some((per[0].times[k], (sq / per.len() as f64).sqrt()))
                    })
                    .collect(),
                color: color(c + 1),
                style: Style::Solid,
                ends: false,
            }
        })
        .collect();
    let over = if a.seeds.len() == 1 {
        seeds_phrase(a)
    } else {
        format!("RMS over {}", seeds_phrase(a))
    };
    Figure {
        title: format!("Robot {r}: position error of its online estimate ({over})"),
        x_label: "time (s)".into(),
        y_label: "position error (m)".into(),
        panels: vec![Panel {
            title: String::new(),
            series,
        }],
        equal_axes: false,
        integer_y: false,
    }
}

/// Counts per keyframe summed over bins of `bin` keyframes, as steps over each bin's time span.
fn binned(times: &[f64], counts: &[usize], bin: usize) -> Vec<(f64, f64)> {
    let n = counts.len().min(times.len());
    let dt = if n > 1 { times[1] - times[0] } else { 0.0 };
    let mut out = Vec::new();
    for start in (0..n).step_by(bin.max(1)) {
        let end = (start + bin).min(n);
        let sum: usize = counts[start..end].iter().sum();
        let t1 = times.get(end).copied().unwrap_or(times[end - 1] + dt);
        out.push((times[start], sum as f64));
        out.push((t1, sum as f64));
    }
    out
}

fn detections(a: &Ablation, r: usize) -> Figure {
    let keyframes = a.runs[0][0].times.len();
    let bin = keyframes.div_ceil(40).max(1);
    let times = &a.runs[0][0].times;
    let span = if keyframes > bin {
        times[bin] - times[0]
    } else {
        0.0
    };
    let panels = per_case(a, |c, run| {
        let track = &run.robots[r];
        // A restarted node's counts begin at its first keyframe.
        let times = run.times.get(track.first_keyframe..).unwrap_or(&[]);
        vec![
            Series {
                name: "total".into(),
                points: binned(times, &track.detections_total, bin),
                color: GREY,
                style: Style::Area,
                ends: false,
            },
            Series {
                name: "validated".into(),
                points: binned(times, &track.detections_validated, bin),
                color: color(c + 1),
                style: Style::Solid,
                ends: false,
            },
        ]
    });
    Figure {
        title: format!(
            "Robot {r}: detections, total and validated by the association, per {span:.2} s \
             ({bin} keyframes), seed {}",
            first_seed(a)
        ),
        x_label: "time (s)".into(),
        y_label: format!("detections per {span:.2} s"),
        panels,
        equal_axes: false,
        integer_y: true,
    }
}

fn ablation_bars(a: &Ablation, robots: usize) -> BarChart {
    let spread = a.seeds.len() > 1;
    BarChart {
        title: if spread {
            format!(
                "Position RMSE of each robot's online estimate, mean ± std over {}",
                seeds_phrase(a)
            )
        } else {
            format!(
                "Position RMSE of each robot's online estimate, {}",
                seeds_phrase(a)
            )
        },
        x_label: "position RMSE (m)".into(),
        groups: a.cases.iter().map(|c| c.label.clone()).collect(),
        bars: (0..robots)
            .map(|r| {
                let bars = a
                    .cases
                    .iter()
                    .map(|c| {
                        let row = a.rows.iter().find(|w| w.case == c.label && w.robot == r);
                        Bar {
                            value: row.map_or(f64::NAN, |w| w.position_rmse.mean),
                            error: row.filter(|_| spread).map(|w| w.position_rmse.std),
                        }
                    })
                    .collect();
                (format!("robot {r}"), bars)
            })
            .collect(),
    }
}

/// Writes every figure into `dir/plots`; returns their stems.
pub fn write(a: &Ablation, dir: &Path) -> Result<Vec<PathBuf>, ConfigError> {
    let pd = dir.join("plots");
    std::fs::create_dir_all(&pd).map_err(|e| io(&pd, e))?;
    let mut out = Vec::new();
    let Some(first) = a.runs.first().and_then(|r| r.first()) else {
        return Ok(out);
    };
    let n = first.robots.len();
    let mut put = |name: String, f: &Figure| {
        let stem = pd.join(name);
        plots::figure(&stem, f).map_err(|e| io(&stem, e))?;
        out.push(stem);
        Ok::<(), ConfigError>(())
    };
    for r in 0..n {
        put(format!("trajectories_robot{r}"), &trajectories(a, r))?;
        put(format!("rmse_robot{r}"), &position_error(a, r))?;
        put(format!("detections_robot{r}"), &detections(a, r))?;
    }
    let stem = pd.join("ablation");
    plots::bar_chart(&stem, &ablation_bars(a, n)).map_err(|e| io(&stem, e))?;
    out.push(stem);
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bins_keep_every_count_and_span_the_keyframes() {
        let times: Vec<f64> = (0..7).map(|k| 0.5 * k as f64).collect();
        let counts = [1, 0, 2, 3, 0, 0, 4];
        let b = binned(&times, &counts, 3);
        // Bins [0, 3), [3, 6), [6, 7): two points each, at the bin's start and end times.
        assert_eq!(
            b,
            vec![
                (0.0, 3.0),
                (1.5, 3.0),
                (1.5, 3.0),
                (3.0, 3.0),
                (3.0, 4.0),
                (3.5, 4.0)
            ]
        );
    }
}
