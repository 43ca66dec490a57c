//! What a run or an ablation writes: `summary.json`, `summary.csv`, TUM trajectories per run
//! and robot, the plots (SVG and PNG) and `report.md`.

mod figures;
pub mod plots;

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use fg_core::Pose2;

use crate::ablation::{Ablation, Row};
use crate::config::ConfigError;

fn io(path: &Path, e: impl std::fmt::Display) -> ConfigError {
    ConfigError::Io {
        file: path.display().to_string(),
        message: e.to_string(),
    }
}

fn write(path: &Path, text: &str) -> Result<(), ConfigError> {
    std::fs::write(path, text).map_err(|e| io(path, e))
}

/// A case label usable as a folder name.
pub fn slug(label: &str) -> String {
    label
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '-' || c == '_' || c == '.' {
                c
            } else {
                '_'
            }
        })
        .collect()
}

/// TUM trajectory lines: `timestamp tx ty tz qx qy qz qw` (planar: z = 0, yaw about z).
pub fn tum(times: &[f64], poses: &[Pose2]) -> String {
    let mut s = String::new();
    for (t, p) in times.iter().zip(poses) {
        let (qz, qw) = (0.5 * p.theta).sin_cos();
        let _ = writeln!(
            s,
            "{t:.6} {:.9} {:.9} 0 0 0 {qz:.12} {qw:.12}",
            p.t.x, p.t.y
        );
    }
    s
}

/// Reads TUM lines back as `(t, x, y, yaw)`; for tests and the reproduction check.
pub fn read_tum(text: &str) -> Vec<(f64, f64, f64, f64)> {
    text.lines()
        .filter(|l| !l.starts_with('#') && !l.trim().is_empty())
        .filter_map(|l| {
            let v: Vec<f64> = l
                .split_whitespace()
                .filter_map(|x| x.parse().ok())
                .collect();
            (v.len() == 8).then(|| (v[0], v[1], v[2], 2.0 * v[6].atan2(v[7])))
        })
        .collect()
}

const CSV_HEADER: [&str; 31] = [
    "case",
    "robot",
    "seeds",
    "position_rmse_mean",
    "position_rmse_std",
    "position_rmse_min",
    "position_rmse_max",
    "aligned_position_rmse_mean",
    "formation_rmse_mean",
    "relative_position_rmse_mean",
    "smoothed_position_rmse_mean",
    "smoothed_heading_rmse_deg_mean",
    "smoothed_formation_rmse_mean",
    "heading_rmse_deg_mean",
    "heading_rmse_deg_std",
    "heading_rmse_deg_min",
    "heading_rmse_deg_max",
    "formation_heading_rmse_deg_mean",
    "smoothed_formation_heading_rmse_deg_mean",
    "max_position_error",
    "step_ms_median",
    "step_ms_p99",
    "detections_total",
    "detections_validated",
    "correct",
    "wrong_target",
    "clutter_accepted",
    "missed",
    "clutter_rejected",
    "solve_failures",
    "all_finite",
];

/// One row of `summary.csv`, in the header's order (fixed decimals, as printed before).
fn csv_row(r: &Row) -> [String; CSV_HEADER.len()] {
    let i = &r.identity;
    let f6 = |x: f64| format!("{x:.6}");
    let f4 = |x: f64| format!("{x:.4}");
    [
        r.case.clone(),
        r.robot.to_string(),
        r.seeds.to_string(),
        f6(r.position_rmse.mean),
        f6(r.position_rmse.std),
        f6(r.position_rmse.min),
        f6(r.position_rmse.max),
        f6(r.aligned_position_rmse.mean),
        f6(r.formation_rmse.mean),
        f6(r.relative_position_rmse.mean),
        f6(r.smoothed_position_rmse.mean),
        f4(r.smoothed_heading_rmse_deg.mean),
        f6(r.smoothed_formation_rmse.mean),
        f4(r.heading_rmse_deg.mean),
        f4(r.heading_rmse_deg.std),
        f4(r.heading_rmse_deg.min),
        f4(r.heading_rmse_deg.max),
        f4(r.formation_heading_rmse_deg.mean),
        f4(r.smoothed_formation_heading_rmse_deg.mean),
        f4(r.max_position_error),
        f4(r.step_ms_median),
        f4(r.step_ms_p99),
        r.detections_total.to_string(),
        r.detections_validated.to_string(),
        i.correct.to_string(),
        i.wrong_target.to_string(),
        i.clutter_accepted.to_string(),
        i.missed.to_string(),
        i.clutter_rejected.to_string(),
        r.solve_failures.to_string(),
        r.all_finite.to_string(),
    ]
}

/// `summary.csv`: the header and one row per case and robot (fields quoted as CSV needs).
fn summary_csv(rows: &[Row]) -> Result<String, csv::Error> {
    let mut w = csv::Writer::from_writer(Vec::new());
    w.write_record(CSV_HEADER)?;
    for r in rows {
        w.write_record(csv_row(r))?;
    }
    let bytes = w.into_inner().map_err(|e| e.into_error())?;
    Ok(String::from_utf8_lossy(&bytes).into_owned())
}

/// The table printed and put in the report.
pub fn table(a: &Ablation) -> String {
    // One seed: the values alone (a spread over one seed says nothing).
    let single = a.seeds.len() == 1;
    let (pos_head, head_head) = match single {
        true => ("position RMSE (m)", "heading RMSE (deg)"),
        false => (
            "position RMSE (m) mean ± std [min, max]",
            "heading RMSE (deg) mean ± std",
        ),
    };
    let mut s = String::new();
    let _ = writeln!(
        s,
        "| case | robot | {pos_head} | aligned / formation / relative RMSE (m) | {head_head} | step ms median / p99 | detections validated / total | correct / wrong / clutter accepted |"
    );
    let _ = writeln!(s, "|---|---|---|---|---|---|---|---|");
    for r in &a.rows {
        let (p, h) = (&r.position_rmse, &r.heading_rmse_deg);
        let (pos, head) = match single {
            true => (format!("{:.3}", p.mean), format!("{:.2}", h.mean)),
            false => (
                format!("{:.3} ± {:.3} [{:.3}, {:.3}]", p.mean, p.std, p.min, p.max),
                format!("{:.2} ± {:.2}", h.mean, h.std),
            ),
        };
        let _ = writeln!(
            s,
            "| {} | {} | {pos} | {:.3} / {:.3} / {:.3} | {head} | {:.3} / {:.3} | {} / {} | {} / {} / {} |",
            r.case,
            r.robot,
            r.aligned_position_rmse.mean,
            r.formation_rmse.mean,
            r.relative_position_rmse.mean,
            r.step_ms_median,
            r.step_ms_p99,
            r.detections_validated,
            r.detections_total,
            r.identity.correct,
            r.identity.wrong_target,
            r.identity.clutter_accepted,
        );
    }
    s
}

/// Writes everything under `dir`; returns the files of the plots.
pub fn write_all(a: &Ablation, dir: &Path) -> Result<Vec<PathBuf>, ConfigError> {
    std::fs::create_dir_all(dir).map_err(|e| io(dir, e))?;
    let summary = serde_json::json!({
        "format": "fgrcl-summary",
        "version": 1,
        "seeds": a.seeds,
        "cases": a.cases,
        "wall_seconds": a.wall_seconds,
        "rows": a.rows,
        "config": a.base,
    });
    let p = dir.join("summary.json");
    write(
        &p,
        &serde_json::to_string_pretty(&summary).map_err(|e| io(&p, e))?,
    )?;
    let p = dir.join("summary.csv");
    write(&p, &summary_csv(&a.rows).map_err(|e| io(&p, e))?)?;
    if a.base.output.tum {
        for (case, per) in a.cases.iter().zip(&a.runs) {
            for run in per {
                let d = dir
                    .join("runs")
                    .join(slug(&case.label))
                    .join(format!("seed{}", run.seed));
                std::fs::create_dir_all(&d).map_err(|e| io(&d, e))?;
                for (r, track) in run.robots.iter().enumerate() {
                    let own = run.times.get(track.first_keyframe..).unwrap_or(&[]);
                    for (what, poses) in
                        [("estimate", &track.estimate), ("smoothed", &track.smoothed)]
                    {
                        write(&d.join(format!("robot{r}_{what}.tum")), &tum(own, poses))?;
                    }
                    write(
                        &d.join(format!("robot{r}_truth.tum")),
                        &tum(&run.times, &run.truth[r]),
                    )?;
                }
            }
        }
    }
    let plots = if a.base.output.plots {
        figures::write(a, dir)?
    } else {
        Vec::new()
    };
    write(&dir.join("report.md"), &report(a, &plots, dir))?;
    Ok(plots)
}

fn report(a: &Ablation, plots: &[PathBuf], dir: &Path) -> String {
    let mut s = String::new();
    let _ = writeln!(s, "# FG-RCL ablation\n");
    let _ = writeln!(
        s,
        "{} case(s) × {} seed(s) ({}..={}), {:.1} s wall time. Cases:\n",
        a.cases.len(),
        a.seeds.len(),
        a.seeds.first().copied().unwrap_or(0),
        a.seeds.last().copied().unwrap_or(0),
        a.wall_seconds
    );
    for c in &a.cases {
        let _ = writeln!(s, "- `{}`: `{}`", c.label, c.sets.join("; "));
    }
    let _ = writeln!(
        s,
        "\nPosition and heading RMSE of each robot's online estimate of its own pose at every \
         keyframe against ground truth (mean ± std, min and max over seeds); the per-step time \
         is one robot's whole keyframe update (association and solves); detections and identity \
         metrics are summed over seeds.\n"
    );
    s.push_str(&table(a));
    s.push('\n');
    for p in plots {
        let rel = p
            .strip_prefix(dir)
            .unwrap_or(p)
            .with_extension("png")
            .display()
            .to_string();
        let name = p
            .file_stem()
            .map(|x| x.to_string_lossy().to_string())
            .unwrap_or_default();
        let _ = writeln!(s, "![{name}]({rel})\n");
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tum_round_trips_poses() {
        let poses = vec![Pose2::new(1.0, -2.0, 0.3), Pose2::new(3.5, 0.25, -2.9)];
        let back = read_tum(&tum(&[0.0, 0.05], &poses));
        assert_eq!(back.len(), 2);
        for (b, p) in back.iter().zip(&poses) {
            assert!((b.1 - p.t.x).abs() < 1e-9 && (b.2 - p.t.y).abs() < 1e-9);
            assert!(fg_core::manifold::wrap_angle(b.3 - p.theta).abs() < 1e-9);
        }
        assert_eq!(slug("a=b,c"), "a_b_c");
    }

    #[test]
    fn a_case_label_with_commas_and_quotes_stays_one_csv_field() {
        let label = "gate=\"0.9,0.99\"";
        let row = Row {
            case: label.into(),
            robot: 2,
            ..Default::default()
        };
        let text = summary_csv(&[row]).unwrap();
        let mut r = csv::Reader::from_reader(text.as_bytes());
        assert_eq!(r.headers().unwrap().len(), CSV_HEADER.len());
        let rows: Vec<csv::StringRecord> = r.records().map(Result::unwrap).collect();
        assert_eq!(rows.len(), 1);
        assert_eq!(rows[0].len(), CSV_HEADER.len());
        assert_eq!(
            (&rows[0][0], &rows[0][1], &rows[0][3]),
            (label, "2", "0.000000")
        );
    }
}
