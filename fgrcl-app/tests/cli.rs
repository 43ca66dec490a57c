//! The `fgrcl` binary end to end: config errors, `run` and `ablate` outputs; and the MRCLAM
//! reader on spoiled copies of the fixture.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use fgrcl_app::scenario::mrclam::MrclamData;

fn fgrcl(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_fgrcl"))
        .args(args)
        .output()
        .expect("the fgrcl binary runs")
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("fgrcl-cli-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Runs `fgrcl` with `args`, which must succeed, and reads the JSON file it wrote at `path`.
fn run_and_read(args: &[&str], path: &Path) -> serde_json::Value {
    let o = fgrcl(args);
    assert!(o.status.success(), "{}", stderr(&o));
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).to_string()
}

#[test]
fn default_config_prints_and_bad_configs_exit_2_naming_the_field() {
    let o = fgrcl(&["config", "--default"]);
    assert!(o.status.success());
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(text.contains("[association]") && text.contains("# "));
    for (set, want) in [
        ("association.p_d=2", "association.p_d"),
        ("association.method=magic", "jpda"),
        ("back_end.window=0", "back_end.window"),
        ("front_end.detection.kind=nope", "front_end.detection.kind"),
        (
            "source.simulation.bearing_sigma=-0.1",
            "source.simulation.bearing_sigma",
        ),
        ("association.typo=1", "typo"),
        // Sizes checked before anything is allocated.
        (
            "source.simulation.steps=9223372036854775807",
            "source.simulation.steps",
        ),
        (
            "source.simulation.robots=4294967296",
            "source.simulation.robots",
        ),
        (
            "source.simulation.uwb_rate_hz=1e12",
            "source.simulation.uwb_rate_hz",
        ),
        (
            "source.simulation.detections_max=1000000",
            "source.simulation.detections_max",
        ),
        ("source.simulation.speed=1e308", "source.simulation.speed"),
        (
            "source.simulation.spacing=1e308",
            "source.simulation.spacing",
        ),
        // Standard deviations and rates bounded where they are set.
        (
            "source.simulation.uwb_sigma=1e308",
            "source.simulation.uwb_sigma: must be positive and at most",
        ),
        (
            "source.simulation.vo_rate_hz=1e-9",
            "source.simulation.vo_rate_hz: at least",
        ),
        (
            "front_end.start_prior_sigmas=[1e308, 1e308, 1e308]",
            "front_end.start_prior_sigmas[0]",
        ),
    ] {
        let o = fgrcl(&["run", "--set", set, "--out", "/nonexistent/never"]);
        assert_eq!(o.status.code(), Some(2), "{set}");
        assert!(stderr(&o).contains(want), "{set}: {}", stderr(&o));
    }
    // Command-line counts bounded before anything is allocated.
    for args in [
        &["ablate", "--seeds", "18446744073709551615"][..],
        &["check-jacobians", "--cases", "1000000000"][..],
        &[
            "bench-window",
            "--input",
            concat!(
                env!("CARGO_MANIFEST_DIR"),
                "/../fg-solvers/tests/fixtures/multirobot_N3_K200_first30.g2o"
            ),
            "--steps",
            "0",
        ][..],
    ] {
        let o = fgrcl(args);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {}", stderr(&o));
        assert!(!stderr(&o).contains("panicked"), "{args:?}");
    }
    let d = tmp("badfile");
    let f = d.join("bad.toml");
    std::fs::write(&f, "[association]\nmethod = \"jpda\"\np_d = [oops\n").unwrap();
    let o = fgrcl(&["run", "--config", f.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    let e = stderr(&o);
    assert!(e.contains("bad.toml") && e.contains("line 3"), "{e}");
    std::fs::write(&f, "[back_end]\nwindow = \"ten\"\n").unwrap();
    let o = fgrcl(&["run", "--config", f.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("back_end.window"), "{}", stderr(&o));
    let o = fgrcl(&[
        "ablate",
        "--vary",
        "association.method=jpda,magic",
        "--seeds",
        "1",
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("association.method"), "{}", stderr(&o));
    // Two cases with one label (or labels with one folder) are refused before anything runs.
    for (a, b) in [
        ("x:association.p_d=0.5", "x:association.p_d=0.6"),
        ("a b:", "a_b:"),
    ] {
        let o = fgrcl(&[
            "ablate",
            "--case",
            a,
            "--case",
            b,
            "--out",
            "/nonexistent/never",
        ]);
        assert_eq!(o.status.code(), Some(2), "{a} {b}");
        assert!(stderr(&o).contains("name the same case"), "{}", stderr(&o));
    }
}

#[test]
fn dataset_paths_resolve_against_the_config_file() {
    let d = tmp("relative-dataset");
    let fixture = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/mrclam6_60s");
    std::os::unix::fs::symlink(&fixture, d.join("fixture")).unwrap();
    let cfg = |name: &str, folder: &str| {
        let f = d.join(name);
        std::fs::write(
            &f,
            format!(
                "[source]\nkind = \"mrclam\"\n[source.mrclam]\npath = \"{folder}\"\nduration = 2.0\n\
                 [output]\nplots = false\n"
            ),
        )
        .unwrap();
        f
    };
    let run = |f: &Path| {
        Command::new(env!("CARGO_BIN_EXE_fgrcl"))
            .args(["run", "--config", f.to_str().unwrap(), "--out"])
            .arg(d.join("out"))
            .current_dir("/")
            .output()
            .unwrap()
    };
    let o = run(&cfg("good.toml", "fixture"));
    assert!(o.status.success(), "{}", stderr(&o));
    // Duplicate robots and rates beyond what the data can give are refused, naming the path.
    for (set, want) in [
        ("source.mrclam.robots=[1,1]", "listed twice"),
        (
            "source.mrclam.keyframe_rate_hz=1e9",
            "source.mrclam.keyframe_rate_hz",
        ),
        ("source.mrclam.uwb_rate_hz=1e9", "source.mrclam.uwb_rate_hz"),
        (
            "source.mrclam.keyframe_rate_hz=0.001",
            "source.mrclam.keyframe_rate_hz: at least",
        ),
        (
            "source.mrclam.odometry_lag=1e308",
            "source.mrclam.odometry_lag",
        ),
        ("source.mrclam.uwb_sigma=1e308", "source.mrclam.uwb_sigma"),
        ("source.mrclam.robots=[1,6]", "1..=5"),
    ] {
        let f = d.join("good.toml");
        let o = fgrcl(&["run", "--config", f.to_str().unwrap(), "--set", set]);
        assert_eq!(o.status.code(), Some(2), "{set}");
        assert!(stderr(&o).contains(want), "{set}: {}", stderr(&o));
    }
    // A missing folder fails before the run, naming the path, the folder and what to do.
    let o = run(&cfg("missing.toml", "no-such-folder"));
    assert_eq!(o.status.code(), Some(2));
    let e = stderr(&o);
    assert!(
        e.contains("source.mrclam.path")
            && e.contains("relative-dataset/no-such-folder")
            && e.contains("MRCLAM_Dataset6.zip"),
        "{e}"
    );
    // A folder without the files names the missing ones.
    std::fs::create_dir_all(d.join("empty")).unwrap();
    let o = run(&cfg("empty.toml", "empty"));
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("lacks Barcodes.dat"), "{}", stderr(&o));
}

fn rmse_from_tum(est: &Path, gt: &Path) -> f64 {
    let e = fgrcl_app::outputs::read_tum(&std::fs::read_to_string(est).unwrap());
    let g = fgrcl_app::outputs::read_tum(&std::fs::read_to_string(gt).unwrap());
    assert_eq!(e.len(), g.len());
    let s: f64 = e
        .iter()
        .zip(&g)
        .map(|(a, b)| {
            assert!((a.0 - b.0).abs() < 1e-9, "timestamps match");
            (a.1 - b.1).powi(2) + (a.2 - b.2).powi(2)
        })
        .sum();
    (s / e.len() as f64).sqrt()
}

#[test]
fn run_writes_summary_trajectories_plots_and_report() {
    let d = tmp("run");
    let s = run_and_read(
        &[
            "run",
            "--set",
            "source.simulation.steps=40",
            "--out",
            d.to_str().unwrap(),
        ],
        &d.join("summary.json"),
    );
    let rows = s["rows"].as_array().unwrap();
    assert_eq!(rows.len(), 3);
    for (r, row) in rows.iter().enumerate() {
        let run = d.join("runs/run/seed1");
        let rmse = rmse_from_tum(
            &run.join(format!("robot{r}_estimate.tum")),
            &run.join(format!("robot{r}_truth.tum")),
        );
        let reported = row["position_rmse"]["mean"].as_f64().unwrap();
        assert!(
            (rmse - reported).abs() < 1e-6,
            "robot {r}: {rmse} vs {reported}"
        );
        assert!(row["step_ms_median"].as_f64().unwrap() > 0.0);
    }
    for f in [
        "summary.csv",
        "report.md",
        "plots/ablation.svg",
        "plots/trajectories_robot0.png",
    ] {
        assert!(d.join(f).exists(), "{f}");
    }
    let png = std::fs::read(d.join("plots/rmse_robot1.png")).unwrap();
    assert_eq!(&png[1..4], b"PNG");
    let report = std::fs::read_to_string(d.join("report.md")).unwrap();
    assert!(report.contains("plots/trajectories_robot2.png"));
}

#[test]
fn ablate_runs_the_product_over_seeds() {
    let d = tmp("ablate");
    let o = fgrcl(&[
        "ablate",
        "--set",
        "source.simulation.steps=30",
        "--vary",
        "association.method=oracle,jpda",
        "--case",
        "no-uwb:front_end.uwb.enabled=false",
        "--seeds",
        "2",
        "--out",
        d.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let csv = std::fs::read_to_string(d.join("summary.csv")).unwrap();
    let lines: Vec<&str> = csv.lines().collect();
    assert_eq!(lines.len(), 1 + 3 * 3);
    assert!(lines[0].starts_with("case,robot,seeds,position_rmse_mean"));
    assert!(lines[1].starts_with("oracle,0,2,"));
    assert!(lines.iter().any(|l| l.starts_with("no-uwb,2,2,")));
    assert!(d.join("runs/jpda/seed2/robot1_estimate.tum").exists());
    let table = String::from_utf8_lossy(&o.stdout);
    assert!(table.contains("| jpda | 2 |"), "{table}");
}

/// A misspelt solver setting is refused with the solver's valid settings.
#[test]
fn solve_settings_errors_list_the_valid_fields() {
    let d = tmp("solve-settings");
    std::fs::create_dir_all(&d).unwrap();
    let f = d.join("two.g2o");
    std::fs::write(
        &f,
        "VERTEX_SE2 0 0 0 0\nVERTEX_SE2 1 1 0 0\nEDGE_SE2 0 1 1 0 0 1 0 0 1 0 1\n",
    )
    .unwrap();
    let input = f.to_string_lossy().to_string();
    let o = fgrcl(&[
        "solve",
        "--input",
        &input,
        "--settings",
        r#"{"max_iter": 3}"#,
    ]);
    assert_eq!(o.status.code(), Some(2));
    let e = stderr(&o);
    assert!(
        e.contains("max_iter") && e.contains("max_iterations (usize, default 100)"),
        "{e}"
    );
    let o = fgrcl(&[
        "solve",
        "--input",
        &input,
        "--settings",
        r#"{"max_iterations": 3}"#,
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
}

/// `fgrcl graph`: the centralized problem of a run, every measurement the online estimators
/// use with its noise, detections of team mates only.
#[test]
fn reports_carry_no_placeholders_and_empty_checks_are_refused() {
    let g2o = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../fg-solvers/tests/fixtures/pose3example_prior.g2o"
    );
    for solver in ["gauss-newton", "levenberg-marquardt"] {
        let o = fgrcl(&["solve", "--input", g2o, "--solver", solver, "--json"]);
        assert!(o.status.success(), "{}", stderr(&o));
        let d: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
        for it in d["history"].as_array().unwrap() {
            // A gain ratio is a number when there is one, and absent otherwise: never null.
            assert!(
                it.get("gain_ratio").is_none_or(|r| r.is_f64()),
                "{solver}: {it}"
            );
        }
    }
    let o = fgrcl(&["check-jacobians", "--cases", "0"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("--cases"), "{}", stderr(&o));
}

#[test]
fn graph_writes_the_centralized_problem() {
    let out = tmp("graph").join("g.json");
    std::fs::create_dir_all(out.parent().unwrap()).unwrap();
    let o_s = out.to_string_lossy().to_string();
    let g = run_and_read(
        &[
            "graph",
            "--set",
            "source.simulation.steps=40",
            "--out",
            &o_s,
        ],
        &out,
    );
    assert_eq!(g["format"], "fgrcl-graph");
    let (n, k) = (
        g["robots"].as_u64().unwrap() as usize,
        g["times"].as_array().unwrap().len(),
    );
    assert_eq!((n, k), (3, 40));
    assert_eq!(g["odometry"].as_array().unwrap().len(), n * (k - 1));
    assert_eq!(g["truth"].as_array().unwrap().len(), n);
    // 80 Hz UWB between 3 pairs: 4 per VO step over 39 steps, and at the last one.
    assert_eq!(g["ranges"].as_array().unwrap().len(), 3 * (4 * 39 + 1));
    let dets = g["detections"].as_array().unwrap();
    assert!(!dets.is_empty());
    assert!(dets
        .iter()
        .all(|d| d["observer"] != d["target"] && d["bearing"].is_f64()));
    assert_eq!(g["detection_sigmas"].as_array().unwrap().len(), 1);
    assert_eq!(g["false_detections"], 0);
    // The false detections, each given to the team mate nearest in true bearing.
    let h = run_and_read(
        &[
            "graph",
            "--false-detections",
            "nearest",
            "--set",
            "source.simulation.steps=40",
            "--out",
            &o_s,
        ],
        &out,
    );
    let all = h["detections"].as_array().unwrap();
    let (wrong, right): (Vec<_>, Vec<_>) = all.iter().partition(|d| d["false"] == true);
    assert_eq!(right.len(), dets.len());
    assert_eq!(
        h["false_detections"].as_u64().unwrap() as usize,
        wrong.len()
    );
    assert!(!wrong.is_empty());
    let pose = |r: &serde_json::Value, k: &serde_json::Value| -> [f64; 3] {
        let p = &h["truth"][r.as_u64().unwrap() as usize][k.as_u64().unwrap() as usize];
        [0, 1, 2].map(|i| p[i].as_f64().unwrap())
    };
    for d in wrong {
        let me = pose(&d["observer"], &d["k"]);
        let off = |j: usize| {
            let t = pose(&serde_json::json!(j), &d["k"]);
            let b = (t[1] - me[1]).atan2(t[0] - me[0]) - me[2] - d["bearing"].as_f64().unwrap();
            b.sin().atan2(b.cos()).abs()
        };
        let target = d["target"].as_u64().unwrap() as usize;
        assert!(
            (0..n).all(|j| j == d["observer"].as_u64().unwrap() as usize || off(target) <= off(j)),
            "{d}"
        );
    }
    // A config the export cannot express is refused with its path.
    let o = fgrcl(&[
        "graph",
        "--set",
        r#"front_end.uwb.config={noise={type="isotropic",sigma=0.1,dim=1}}"#,
        "--out",
        &o_s,
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
}

/// `fgrcl team` over Zenoh on loopback: one process per robot.
#[cfg(feature = "zenoh")]
mod team {
    use super::*;
    use fgrcl_app::commands::node::NodeOutput;
    use fgrcl_app::config::Config;

    fn port(offset: u16) -> String {
        (20000 + (std::process::id() % 2000) as u16 * 20 + offset).to_string()
    }

    /// The team of processes in lockstep gives the in-process run's estimates.
    fn equivalent(
        name: &str,
        config: Option<&str>,
        sets: &[&str],
        extra: &[&str],
        base_port: String,
    ) {
        fg_factors::link();
        fg_solvers::link();
        fg_assoc::link();
        let owned: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
        let c = Config::load(config.map(Path::new), &owned).unwrap();
        let reference = fgrcl_app::pipeline::run(&c, 1).unwrap();
        let out = tmp(name);
        let mut args = vec!["team", "--base-port", &base_port, "--peer-timeout", "20"];
        if let Some(f) = config {
            args.extend(["--config", f]);
        }
        for s in sets {
            args.extend(["--set", s]);
        }
        let o_s = out.to_string_lossy().to_string();
        args.extend(["--out", &o_s]);
        args.extend(extra);
        let o = fgrcl(&args);
        assert!(o.status.success(), "{}", stderr(&o));
        // With live sensors, what the sensors dropped is counted by the replay.
        let replayed: Option<fgrcl_app::commands::replay::ReplayOutput> =
            std::fs::read_to_string(out.join("nodes/replay.json"))
                .ok()
                .map(|t| serde_json::from_str(&t).unwrap());
        for (r, want) in reference.robots.iter().enumerate() {
            let text = std::fs::read_to_string(out.join(format!("nodes/robot{r}.json"))).unwrap();
            let mut got: NodeOutput = serde_json::from_str(&text).unwrap();
            if let Some(p) = &replayed {
                got.track.counts.merge(&p.counts[r]);
            }
            assert_eq!(got.track.estimate.len(), want.estimate.len());
            for (a, b) in got.track.estimate.iter().zip(&want.estimate) {
                assert!(
                    (a.t - b.t).norm() <= 1e-9 && (a.theta - b.theta).abs() <= 1e-9,
                    "robot {r}: {a:?} vs {b:?}"
                );
            }
            let plain = |t: &fgrcl_app::estimator::RobotTrack| {
                let mut c = t.counts.clone();
                c.0.retain(|k, _| !k.starts_with("message.") && !k.starts_with("sensor."));
                c
            };
            assert_eq!(plain(&got.track), plain(want), "robot {r}");
            assert_eq!(got.peer_timeouts, 0);
            // Every received message ends in one outcome.
            let c = &got.track.counts;
            assert_eq!(c.get("message.input"), c.outcomes("message"), "{c:?}");
            assert!(c.get("message.used") > 0);
        }
        assert!(out.join("summary.json").exists() && out.join("report.md").exists());
    }

    #[test]
    fn a_team_of_processes_equals_the_in_process_run_on_the_simulation() {
        equivalent(
            "team-sim",
            None,
            &[
                "source.simulation.steps=60",
                "communication.loss_probability=0.2",
                "communication.delay_steps=1",
            ],
            &[],
            port(0),
        );
    }

    /// The same with the nodes reading their sensors from the transport (`fgrcl replay`), with
    /// sensor faults on the replay's side: the counts add up to the in-process run's.
    #[test]
    fn live_sensor_input_equals_the_in_process_run() {
        equivalent(
            "team-live-sim",
            None,
            &[
                "source.simulation.steps=60",
                "communication.delay_steps=1",
                r#"faults=[{type="sensor_off",sensor="uwb",robots=[1],start=0.5,end=1.5},{type="sensor_off",sensor="camera",start=2.0,end=2.6},{type="clutter_burst",start=1.0,end=2.0,extra=3}]"#,
            ],
            &["--sensors", "transport"],
            port(15),
        );
        let fixture = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/fixtures/mrclam6_60s");
        let cfg = concat!(env!("CARGO_MANIFEST_DIR"), "/../configs/mrclam.toml");
        let set = format!("source.mrclam.path=\"{fixture}\"");
        equivalent(
            "team-live-mrclam",
            Some(cfg),
            &[&set],
            &["--sensors", "transport"],
            port(15),
        );
    }

    #[test]
    fn a_team_of_processes_equals_the_in_process_run_on_mrclam() {
        let fixture = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/fixtures/mrclam6_60s");
        let cfg = concat!(env!("CARGO_MANIFEST_DIR"), "/../configs/mrclam.toml");
        let set = format!("source.mrclam.path=\"{fixture}\"");
        equivalent("team-mrclam", Some(cfg), &[&set], &[], port(5));
        // The team split in two groups for 10 s and healed: the same over Zenoh.
        let split = "communication.partitions=[{groups=[[0,1],[2,3,4]],start=20.0,end=30.0}]";
        equivalent("team-split", Some(cfg), &[&set, split], &[], port(5));
    }

    /// A node SIGKILLed in the middle of a realtime run and started again: its team mates
    /// go on, drop it after the timeout and count what they reject; it rebuilds its pose from
    /// their messages and rejoins; nothing goes NaN and every measurement is counted.
    #[test]
    fn a_killed_node_restarts_and_rejoins() {
        fg_factors::link();
        fg_solvers::link();
        fg_assoc::link();
        let fixture = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/fixtures/mrclam6_60s");
        let cfg = concat!(env!("CARGO_MANIFEST_DIR"), "/../configs/mrclam.toml");
        let set = format!("source.mrclam.path=\"{fixture}\"");
        let c = Config::load(Some(Path::new(cfg)), std::slice::from_ref(&set)).unwrap();
        let reference = fgrcl_app::pipeline::run(&c, 1).unwrap();
        let out = tmp("team-kill");
        let o_s = out.to_string_lossy().to_string();
        let base = port(10);
        // 60 s at 20x: 3 s; the run starts 2 s after the team.
        let o = fgrcl(&[
            "team",
            "--config",
            cfg,
            "--set",
            &set,
            "--clock",
            "realtime",
            "--speed",
            "20",
            "--base-port",
            &base,
            "--kill",
            "2@3.0",
            "--restart",
            "2@3.6",
            "--out",
            &o_s,
        ]);
        assert!(o.status.success(), "{}", stderr(&o));
        let node = |r: usize| -> NodeOutput {
            let t = std::fs::read_to_string(out.join(format!("nodes/robot{r}.json"))).unwrap();
            serde_json::from_str(&t).unwrap()
        };
        let back = node(2);
        let t = &back.track;
        let k0 = t.first_keyframe;
        assert!((40..250).contains(&k0), "rejoined at keyframe {k0}");
        assert_eq!(t.counts.get("estimator.relocalized"), 1, "{:?}", t.counts);
        assert!(t.counts.get("odometry.rejected.node_down") > 0);
        for sensor in ["odometry", "uwb", "detection"] {
            assert_eq!(
                t.counts.get(&format!("{sensor}.input")),
                t.counts.outcomes(sensor)
            );
        }
        // After rejoining: within 0.3 m of the uninterrupted run's error on those keyframes.
        let truth = &reference.truth[2][k0..];
        let rms = |e: &[fg_core::Pose2]| {
            let s: f64 = e
                .iter()
                .zip(truth)
                .map(|(a, b)| (a.t - b.t).norm_squared())
                .sum();
            (s / e.len() as f64).sqrt()
        };
        assert!(t.estimate.iter().all(|p| p.t.iter().all(|v| v.is_finite())));
        let (after, plain) = (rms(&t.estimate), rms(&reference.robots[2].estimate[k0..]));
        assert!(
            after < plain + 0.3,
            "after rejoining {after} m, uninterrupted {plain} m"
        );
        for r in [0, 1, 3, 4] {
            let o = node(r);
            let c = &o.track.counts;
            assert_eq!(o.track.estimate.len(), reference.truth[r].len());
            assert!(c.get("uwb.rejected.unavailable") > 0, "robot {r}: {c:?}");
            assert!(c.get("received.rejoin") >= 1, "robot {r}: {c:?}");
            assert_eq!(
                c.get("message.input"),
                c.outcomes("message"),
                "robot {r}: {c:?}"
            );
        }
        let s = std::fs::read_to_string(out.join("summary.json")).unwrap();
        assert!(!s.contains("NaN"));
    }

    /// Foreign and broken traffic injected into a running team (another team, a robot not in
    /// the roster, another schema, truncated, non-finite; bad sensor messages) is rejected and
    /// counted and never reaches an estimate.
    #[test]
    fn foreign_traffic_is_rejected_and_counted() {
        use fgrcl_app::team::message::{Encoding, Header, RangeMeasurement, Slot, TeamMessage};
        use fgrcl_app::team::sensors::{SensedDetection, SensorBody, SensorMessage};
        use zenoh::Wait;
        fg_factors::link();
        let c = Config::load(None, &[]).unwrap();
        let base = port(20);
        let out = tmp("team-foreign");
        let o_s = out.to_string_lossy().to_string();
        let exe = env!("CARGO_BIN_EXE_fgrcl");
        // 80 steps at 20 Hz in real time: 4 s, after a 2 s start.
        let mut team = std::process::Command::new(exe)
            .args([
                "team",
                "--set",
                "source.simulation.steps=80",
                "--clock",
                "realtime",
                "--sensors",
                "transport",
                "--base-port",
                &base,
                "--out",
                &o_s,
            ])
            .env("FGRCL_LOG", "fgrcl_app=warn")
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::piped())
            .spawn()
            .unwrap();
        let good = TeamMessage {
            header: Header {
                schema: fgrcl_app::team::message::SCHEMA,
                team: c.team.name.clone(),
                robot: 1,
                step: 3,
                stamp: 0.1,
                sent_unix_ns: 0,
            },
            detection_kind: c.front_end.detection.kind.clone(),
            acks: vec![None; 3],
            slots: vec![Slot {
                step: 3,
                odometry: None,
                ranges: vec![RangeMeasurement { to: 2, range: 1.0 }],
                detections: Vec::new(),
            }],
            estimate: None,
            odometry_scale: None,
            rejoining: false,
            recall: Vec::new(),
        };
        let mut variants = Vec::new();
        let mut m = good.clone();
        m.header.team = "other".into();
        variants.push(m.encode(Encoding::Postcard));
        let mut m = good.clone();
        m.header.robot = 9;
        variants.push(m.encode(Encoding::Postcard));
        let mut m = good.clone();
        m.header.schema = 2;
        variants.push(m.encode(Encoding::Postcard));
        let bytes = good.encode(Encoding::Postcard);
        variants.push(bytes[..bytes.len() / 2].to_vec());
        let mut m = good.clone();
        m.slots[0].ranges[0].range = f64::NAN;
        variants.push(m.encode(Encoding::Postcard));
        let frame = |robot: u16, bearing: f64| SensorMessage {
            schema: fgrcl_app::team::sensors::SENSOR_SCHEMA,
            team: c.team.name.clone(),
            robot,
            time: 100.0,
            body: SensorBody::Frame {
                seq: 10_000,
                detections: vec![SensedDetection {
                    bearing,
                    range: None,
                    truth: None,
                }],
                landmarks: Vec::new(),
            },
        };
        let sensor_variants = [
            frame(0, f64::NAN).encode(Encoding::Postcard),
            frame(2, 0.1).encode(Encoding::Postcard),
            vec![1, 0, 0xff, 0xff, 0xff],
        ];
        let mut zc = zenoh::Config::default();
        for (k, v) in [
            ("mode", "\"peer\"".to_string()),
            ("connect/endpoints", format!("[\"tcp/127.0.0.1:{base}\"]")),
            ("scouting/multicast/enabled", "false".into()),
        ] {
            zc.insert_json5(k, &v).unwrap();
        }
        let session = zenoh::open(zc).wait().unwrap();
        let team_pub = session
            .declare_publisher(format!("fgrcl/{}/robot/1/team", c.team.name))
            .wait()
            .unwrap();
        let sensor_pub = session
            .declare_publisher(format!("fgrcl/{}/robot/0/sensor/camera", c.team.name))
            .wait()
            .unwrap();
        let start = std::time::Instant::now();
        let mut sent = 0;
        while team.try_wait().unwrap().is_none() && start.elapsed().as_secs() < 60 {
            let matched =
                |p: &zenoh::pubsub::Publisher| p.matching_status().wait().unwrap().matching();
            if matched(&team_pub) && matched(&sensor_pub) {
                for v in &variants {
                    team_pub.put(v.clone()).wait().unwrap();
                }
                for v in &sensor_variants {
                    sensor_pub.put(v.clone()).wait().unwrap();
                }
                sent += 1;
            }
            std::thread::sleep(std::time::Duration::from_millis(200));
        }
        let status = team.wait_with_output().unwrap();
        assert!(
            status.status.success(),
            "{}",
            String::from_utf8_lossy(&status.stderr)
        );
        drop((team_pub, sensor_pub));
        let _ = session.close().wait();
        assert!(sent >= 3, "injected {sent} times");
        // With FGRCL_LOG=warn each rejection is also a diagnostic (in the node's log), its
        // reason a field.
        let log = std::fs::read_to_string(out.join("nodes/robot0.log")).unwrap();
        assert!(
            log.contains("message rejected") && log.contains("message.rejected.other_team"),
            "{log}"
        );
        let t = std::fs::read_to_string(out.join("nodes/robot0.json")).unwrap();
        let got: NodeOutput = serde_json::from_str(&t).unwrap();
        let counts = &got.track.counts;
        for why in [
            "other_team",
            "not_in_roster",
            "schema",
            "malformed",
            "non_finite",
        ] {
            assert!(
                counts.get(&format!("message.rejected.{why}")) > 0,
                "{why}: {counts:?}"
            );
        }
        for why in ["non_finite", "inconsistent", "malformed"] {
            assert!(
                counts.get(&format!("sensor.rejected.{why}")) > 0,
                "{why}: {counts:?}"
            );
        }
        assert_eq!(
            counts.get("message.input"),
            counts.outcomes("message"),
            "{counts:?}"
        );
        assert_eq!(
            counts.get("sensor.input"),
            counts.outcomes("sensor"),
            "{counts:?}"
        );
        assert_eq!(got.track.estimate.len(), 80);
        assert!(got
            .track
            .estimate
            .iter()
            .all(|p| p.t.iter().all(|v| v.is_finite())));
    }
}

#[test]
fn an_unusable_output_folder_fails_before_the_run_and_a_closed_pipe_is_no_panic() {
    let o = fgrcl(&["run", "--out", "/proc/fgrcl-no-such/out"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    let e = stderr(&o);
    assert!(
        e.contains("cannot create the output folder") && !e.contains("done"),
        "{e}"
    );
    // The reader goes away before the output is written: the process ends by SIGPIPE (or
    // exits), it does not panic (exit code 101).
    let mut child = Command::new(env!("CARGO_BIN_EXE_fgrcl"))
        .args(["plugins", "--json"])
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    drop(child.stdout.take());
    let o = child.wait_with_output().unwrap();
    assert_ne!(o.status.code(), Some(101), "{}", stderr(&o));
    assert!(!stderr(&o).contains("panicked"), "{}", stderr(&o));
}

/// The 60 s MRCLAM fixture.
const MRCLAM: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/fixtures/mrclam6_60s");

/// A fresh copy of the MRCLAM fixture with `line` appended to `file`: the copy and the spoiled
/// file's text.
fn spoiled_mrclam(name: &str, file: &str, line: &str) -> (PathBuf, String) {
    let d = tmp(name);
    for e in std::fs::read_dir(MRCLAM).unwrap() {
        let e = e.unwrap();
        std::fs::copy(e.path(), d.join(e.file_name())).unwrap();
    }
    let f = d.join(file);
    let mut text = std::fs::read_to_string(&f).unwrap();
    text.push_str(line);
    std::fs::write(&f, &text).unwrap();
    (d, text)
}

#[test]
fn mrclam_malformed_lines_name_file_line_and_token() {
    let (dir, text) = spoiled_mrclam(
        "mrclam-bad",
        "Robot3_Measurement.dat",
        "1248444200.5 \t 14 \t 2.5x \t 0.1\n",
    );
    let f = dir.join("Robot3_Measurement.dat");
    let lines = text.lines().count();
    let e = MrclamData::read(&dir, &[1, 2, 3]).unwrap_err();
    let msg = e.to_string();
    assert!(
        msg.contains(&format!("Robot3_Measurement.dat:{lines}")) && msg.contains("`2.5x`"),
        "{msg}"
    );
    std::fs::write(&f, "1 2 3\n").unwrap();
    let msg = MrclamData::read(&dir, &[3]).unwrap_err().to_string();
    assert!(
        msg.contains("Robot3_Measurement.dat:1") && msg.contains("expected 4 columns"),
        "{msg}"
    );
    // An empty odometry file is named as itself (not the ground truth read after it).
    std::fs::copy(format!("{MRCLAM}/Robot3_Measurement.dat"), &f).unwrap();
    std::fs::write(dir.join("Robot2_Odometry.dat"), "# header only\n").unwrap();
    let msg = MrclamData::read(&dir, &[1, 2]).unwrap_err().to_string();
    assert!(
        msg.contains("Robot2_Odometry.dat") && msg.contains("no odometry rows"),
        "{msg}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_bad_dataset_file_fails_the_command_before_any_run() {
    let (d, text) = spoiled_mrclam(
        "bad-dataset",
        "Robot2_Odometry.dat",
        "1248444300.0 9.5 0.0\n",
    );
    let config = concat!(env!("CARGO_MANIFEST_DIR"), "/../configs/mrclam.toml");
    let path = format!("source.mrclam.path={:?}", d.display().to_string());
    let out = d.join("out");
    let o = fgrcl(&[
        "ablate",
        "--config",
        config,
        "--set",
        &path,
        "--case",
        "a:",
        "--case",
        "b:source.mrclam.uwb_seed=2",
        "--out",
        out.to_str().unwrap(),
    ]);
    let e = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{e}");
    let line = text.lines().count();
    assert!(
        e.contains(&format!("Robot2_Odometry.dat:{line}")) && e.contains("forward speed 9.5"),
        "{e}"
    );
    assert!(!e.contains("run 1/"), "no run started: {e}");
}
