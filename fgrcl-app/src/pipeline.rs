//! One run: the source's recording, cut to keyframes, through every robot's node, with the
//! team messages in between; then the errors against ground truth.

use fg_core::Pose2;
use serde::Serialize;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Barrier};
use std::time::Duration;

use crate::config::{Config, ConfigError};
use crate::estimator::inputs::{KeyframeInputs, TeamSetup};
use crate::estimator::RobotTrack;
use crate::metrics::team_errors;
pub use crate::metrics::RobotErrors;
use crate::team::message::Encoding;
use crate::team::{Bus, InProcess, Node, Transport, TransportError};

#[derive(Clone, Debug, Serialize)]
pub struct RunResult {
    pub seed: u64,
    pub times: Vec<f64>,
    pub truth: Vec<Vec<Pose2>>,
    pub robots: Vec<RobotTrack>,
    pub errors: Vec<RobotErrors>,
}

/// One worker: its robots' updates at every keyframe; each keyframe's messages are all
/// published before any is received (every worker passes the barrier, also after a failure,
/// so that none waits forever).
fn drive(
    chunk: &mut [(Node, InProcess)],
    barrier: &Barrier,
    failed: &AtomicBool,
    progress: Option<&Progress<'_>>,
) -> Result<(), ConfigError> {
    let mut result = Ok(());
    let keyframes = chunk.first().map_or(0, |(n, _)| n.keyframes());
    let transport_error = |e: TransportError| crate::config::field("communication", e.to_string());
    for k in 0..keyframes {
        let ok = result.is_ok() && !failed.load(Ordering::Relaxed);
        if ok {
            result = chunk.iter_mut().try_for_each(|(node, link)| {
                let bytes = node.publish(k);
                link.publish(k, &bytes).map_err(transport_error)
            });
        }
        barrier.wait();
        if ok && result.is_ok() {
            result = chunk.iter_mut().try_for_each(|(node, link)| {
                let got = link.receive(Duration::ZERO).map_err(transport_error)?;
                node.take(&got);
                node.step(k)
            });
        }
        if result.is_err() {
            failed.store(true, Ordering::Relaxed);
        }
        if let Some(p) = progress {
            p(k + 1, keyframes);
        }
    }
    result
}

/// Told `(keyframes done, keyframes)` after every keyframe of a run.
pub type Progress<'a> = dyn Fn(usize, usize) + Sync + 'a;

/// The recording of a configuration cut to keyframes, and the team's setup.
pub fn team_inputs(c: &Config) -> Result<(KeyframeInputs, TeamSetup), ConfigError> {
    let rec = c.source()?.recording()?;
    let inputs = KeyframeInputs::new(&rec, c);
    if !c.team.start_poses.is_empty() && c.team.start_poses.len() != inputs.robots {
        return Err(crate::config::field(
            "team.start_poses",
            format!(
                "needs one pose per robot ({}), got {}",
                inputs.robots,
                c.team.start_poses.len()
            ),
        ));
    }
    let setup = inputs.setup(&c.team.start_poses);
    Ok((inputs, setup))
}

/// Runs one configuration in this process, the robots of each keyframe on up to
/// `robot_threads` threads, exchanging their messages over the in-process transport.
pub fn run(c: &Config, robot_threads: usize) -> Result<RunResult, ConfigError> {
    run_with_progress(c, robot_threads, &|_, _| ())
}

/// [`run`], reporting each keyframe to `progress`.
pub fn run_with_progress(
    c: &Config,
    robot_threads: usize,
    progress: &Progress<'_>,
) -> Result<RunResult, ConfigError> {
    let (inputs, setup) = team_inputs(c)?;
    let n = inputs.robots;
    let bus = Arc::new(Bus::default());
    let mut nodes: Vec<(Node, InProcess)> = (0..n)
        .map(|i| {
            Node::new(c, &setup, inputs.stream(i), Encoding::Postcard)
                .map(|node| (node, InProcess::new(bus.clone(), i)))
        })
        .collect::<Result<_, _>>()?;
    // The robots' keyframe updates only read what was sent before them, so they run in
    // parallel: each worker keeps its robots for the whole run. The workers meet at a barrier
    // every keyframe, so each is its own thread (scoped, not a pool's task: tasks waiting at a
    // barrier could hold every thread of a pool while the task they wait for is queued).
    let per = n.div_ceil(robot_threads.clamp(1, n));
    let workers = n.div_ceil(per);
    let barrier = Barrier::new(workers);
    let failed = AtomicBool::new(false);
    let results: Vec<Result<(), ConfigError>> = if workers == 1 {
        vec![drive(&mut nodes, &barrier, &failed, Some(progress))]
    } else {
        std::thread::scope(|scope| {
            let handles: Vec<_> = nodes
                .chunks_mut(per)
                .enumerate()
                .map(|(i, chunk)| {
                    let (barrier, failed) = (&barrier, &failed);
                    // The first worker speaks for all: they move in lockstep.
                    let progress = (i == 0).then_some(progress);
                    scope.spawn(move || drive(chunk, barrier, failed, progress))
                })
                .collect();
            handles
                .into_iter()
                .map(|h| {
                    h.join().unwrap_or_else(|_| {
                        Err(crate::config::field("", "a robot thread panicked"))
                    })
                })
                .collect()
        })
    };
    results.into_iter().collect::<Result<Vec<()>, _>>()?;
    let tracks: Vec<RobotTrack> = nodes.into_iter().map(|(n, _)| n.finish()).collect();
    Ok(RunResult::of(
        c.seed(),
        inputs.times.clone(),
        inputs.truth.clone(),
        tracks,
    ))
}

impl RunResult {
    /// The result of a run from its tracks, with the errors against ground truth.
    pub fn of(seed: u64, times: Vec<f64>, truth: Vec<Vec<Pose2>>, robots: Vec<RobotTrack>) -> Self {
        let mut errors: Vec<RobotErrors> = robots
            .iter()
            .zip(&truth)
            .map(|(t, tr)| RobotErrors::of(&t.estimate, tr.get(t.first_keyframe..).unwrap_or(&[])))
            .collect();
        team_errors(&robots, &truth, &mut errors);
        Self {
            seed,
            times,
            truth,
            robots,
            errors,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn run1(c: &Config) -> Result<RunResult, ConfigError> {
        run(c, 1)
    }

    fn short(sets: &[&str]) -> Config {
        fg_factors::link();
        fg_solvers::link();
        fg_assoc::link();
        let mut all = vec!["source.simulation.steps=60".to_string()];
        all.extend(sets.iter().map(|s| s.to_string()));
        Config::load(None, &all).unwrap()
    }

    /// Every input measurement of every robot ends in exactly one outcome.
    fn balanced(r: &RunResult) {
        for (i, t) in r.robots.iter().enumerate() {
            for sensor in ["odometry", "uwb", "detection", "landmark"] {
                assert_eq!(
                    t.counts.get(&format!("{sensor}.input")),
                    t.counts.outcomes(sensor),
                    "robot {i} {sensor}: {:?}",
                    t.counts
                );
            }
        }
    }

    #[test]
    fn measurements_are_all_accounted_for() {
        for sets in [
            vec!["association.method=jpda"],
            vec!["association.method=none", "association.p_g=1.0"],
            vec![
                "front_end.keyframe_every=3",
                "front_end.uwb_attach=\"synchronous\"",
            ],
            vec![
                "communication.loss_probability=0.3",
                "communication.delay_steps=2",
                "back_end.initialization=\"dead_reckoning\"",
            ],
        ] {
            let r = run1(&short(&sets)).unwrap();
            balanced(&r);
            assert!(r.errors.iter().all(|e| e.finite), "{sets:?}");
            assert!(
                r.robots[2].counts.get("detection.validated") > 0,
                "{sets:?}"
            );
        }
    }

    #[test]
    fn faults_are_applied_and_counted() {
        let mut c = short(&[]);
        c.faults = vec![
            crate::config::Fault::SensorOff {
                sensor: crate::config::Sensor::Uwb,
                robots: vec![],
                start: 0.5,
                end: 1.5,
            },
            crate::config::Fault::Leave {
                robot: 1,
                start: 1.0,
                end: 2.0,
            },
            crate::config::Fault::ClutterBurst {
                robots: vec![2],
                start: 0.0,
                end: 1.0,
                extra: 3,
            },
        ];
        let r = run1(&c).unwrap();
        balanced(&r);
        let t0 = &r.robots[0].counts;
        // UWB off for 1 s at 80 Hz: 80 ranges per pair and robot.
        let off = t0.get("uwb.rejected.sensor_off");
        assert!((2 * 80..=2 * 82).contains(&off), "{off}");
        // Robot 1 left for 1 s: robot 0 rejects ranges to it after the timeout, and robot 1
        // rejoins with a prior once its messages resume.
        assert!(t0.get("uwb.rejected.unavailable") > 0, "{t0:?}");
        assert!(t0.get("received.rejoin") >= 1, "{t0:?}");
        // Three extra clutter detections per keyframe for robot 2 during the first second.
        let plain = run1(&short(&[])).unwrap();
        let extra = r.robots[2].counts.get("detection.input")
            - plain.robots[2].counts.get("detection.input");
        // 20 keyframes in [0, 1) s; the accumulated times may put a 21st just below 1.
        assert!(extra == 3 * 20 || extra == 3 * 21, "{extra}");
        assert!(r.errors.iter().all(|e| e.finite && e.position_rmse < 10.0));
    }

    #[test]
    fn the_oracle_beats_no_association_without_gate() {
        // Seed-averaged over a few short runs: false detections at weight 1 hurt, through the
        // body-frame bearing, the observer's heading most.
        let (mut oracle, mut none) = (0.0, 0.0);
        for seed in 1..=3 {
            let s = format!("source.simulation.seed={seed}");
            let body = "front_end.detection.kind=bearing_pose2";
            oracle += run1(&short(&["association.method=oracle", body, &s]))
                .unwrap()
                .errors[2]
                .heading_rmse_deg;
            none += run1(&short(&[
                "association.method=none",
                "association.p_g=1.0",
                body,
                &s,
            ]))
            .unwrap()
            .errors[2]
                .heading_rmse_deg;
        }
        assert!(oracle < none, "oracle {oracle} none {none}");
    }

    /// The MRCLAM fixture run (one thread) with `sets`, every measurement accounted for.
    fn mrclam_run(sets: &[&str]) -> RunResult {
        let r = run1(&mrclam(sets)).unwrap();
        balanced(&r);
        r
    }

    fn mrclam(sets: &[&str]) -> Config {
        fg_factors::link();
        fg_solvers::link();
        fg_assoc::link();
        let fixture = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/fixtures/mrclam6_60s");
        let text = std::fs::read_to_string(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../configs/mrclam.toml"
        ))
        .unwrap();
        let mut all = vec![format!("source.mrclam.path=\"{fixture}\"")];
        all.extend(sets.iter().map(|s| s.to_string()));
        Config::from_toml("configs/mrclam.toml", &text, &all).unwrap()
    }

    #[test]
    fn mrclam_fixture_runs_accounted_and_cooperation_helps() {
        let r = run(&mrclam(&[]), 2).unwrap();
        balanced(&r);
        assert_eq!(r.robots.len(), 5);
        // About 60 s at 5 Hz.
        assert!((300..=310).contains(&r.times.len()), "{}", r.times.len());
        let alone = mrclam_run(&[
            "front_end.uwb.enabled=false",
            "front_end.detection.enabled=false",
        ]);
        for (i, (e, a)) in r.errors.iter().zip(&alone.errors).enumerate() {
            assert!(e.finite && e.position_rmse < 0.5, "robot {i}: {e:?}");
            // Cooperation keeps the formation far better than odometry alone.
            assert!(e.formation_rmse < a.formation_rmse, "robot {i}");
        }
        // The fixed-lag estimates: one per keyframe, the newest equal to the online one, and
        // with odometry and UWB alone a tighter formation than the online estimates.
        let uwb = run1(&mrclam(&["front_end.detection.enabled=false"])).unwrap();
        for (i, (t, e)) in uwb.robots.iter().zip(&uwb.errors).enumerate() {
            assert_eq!(t.smoothed.len(), t.estimate.len());
            assert_eq!(t.smoothed.last(), t.estimate.last());
            assert!(t.smoothed[..10] != t.estimate[..10], "robot {i}");
            assert!(
                e.smoothed_formation_rmse < e.formation_rmse,
                "robot {i}: {} vs {}",
                e.smoothed_formation_rmse,
                e.formation_rmse
            );
        }
        // The same run on one thread, or on more threads than fit, gives the same estimates.
        for threads in [1, 4] {
            let other = run(&mrclam(&[]), threads).unwrap();
            for (a, b) in other.robots.iter().zip(&r.robots) {
                assert_eq!(a.estimate, b.estimate, "{threads} threads");
            }
        }
        // Landmarks as a map: the landmark observations become factors.
        let m = mrclam_run(&["source.mrclam.landmarks=\"map\""]);
        assert!(
            m.robots
                .iter()
                .map(|t| t.counts.get("landmark.used"))
                .sum::<usize>()
                > 100
        );
    }

    /// The team split in two groups for 10 s and healed: no message crosses meanwhile, every
    /// message and measurement is counted, the groups rejoin each other afterwards.
    #[test]
    fn a_split_team_heals() {
        let split = "communication.partitions=[{groups=[[0,1],[2,3,4]],start=20.0,end=30.0}]";
        let r = run(&mrclam(&[split]), 2).unwrap();
        balanced(&r);
        for (i, t) in r.robots.iter().enumerate() {
            let c = &t.counts;
            // 50 keyframes from each robot of the other group.
            let other = if i < 2 { 3 } else { 2 };
            assert_eq!(
                c.get("message.dropped.partition"),
                50 * other,
                "robot {i}: {c:?}"
            );
            assert_eq!(c.get("message.input"), c.outcomes("message"), "robot {i}");
            assert!(c.get("received.rejoin") >= other, "robot {i}: {c:?}");
            assert!(r.errors[i].finite && r.errors[i].position_rmse < 0.5);
        }
        let bad = "communication.partitions=[{groups=[[0,1],[1,2]],start=0.0,end=1.0}]";
        let msg = Config::from_toml("x", "", &[bad.into()])
            .unwrap_err()
            .to_string();
        assert!(msg.contains("partitions[0].groups[1][0]"), "{msg}");
    }

    #[test]
    fn self_calibrating_odometry_on_real_data() {
        let sets = ["front_end.odometry.kind=\"between_pose2_scaled\""];
        let r = mrclam_run(&sets);
        for (i, (t, e)) in r.robots.iter().zip(&r.errors).enumerate() {
            assert!(e.finite && e.position_rmse < 0.5, "robot {i}: {e:?}");
            // Weakly observable in 60 s (the whole dataset gives 0.92-0.96 forward, 0.85-0.94
            // yaw): within two prior sigmas (0.1).
            let [f, y] = t.odometry_scale.expect("scale estimated");
            assert!(
                (0.8..1.2).contains(&f) && (0.8..1.2).contains(&y),
                "robot {i}: {f} {y}"
            );
        }
        // Odometry alone cannot tell the scale: it stays at the prior's 1.
        let alone = run1(&mrclam(&[
            sets[0],
            "front_end.uwb.enabled=false",
            "front_end.detection.enabled=false",
        ]))
        .unwrap();
        for t in &alone.robots {
            let [f, y] = t.odometry_scale.unwrap();
            assert!((f - 1.0).abs() < 1e-6 && (y - 1.0).abs() < 1e-6, "{f} {y}");
        }
        // Pose3 has no scaled odometry kind: a clear error naming the field.
        let mut c = mrclam(&sets);
        c.back_end.state = crate::config::StateKind::Pose3;
        let msg = crate::estimator::frontend::FrontEnd::new(&c, &c.nominal_noise().unwrap())
            .unwrap_err()
            .to_string();
        assert!(msg.contains("front_end.odometry.kind"), "{msg}");
    }

    /// The incremental smoother in the estimators: on the MRCLAM fixture as accurate as the
    /// batch window (robust detections and self-calibration included).
    #[test]
    fn incremental_smoother_matches_the_batch_window_on_real_data() {
        let batch = run1(&mrclam(&[])).unwrap();
        let inc = mrclam_run(&[
            "back_end.smoother=\"incremental\"",
            "back_end.incremental.max_iterations=5",
        ]);
        for (i, (a, b)) in inc.errors.iter().zip(&batch.errors).enumerate() {
            assert!(a.finite, "robot {i}: {a:?}");
            assert!(
                a.position_rmse < 1.5 * b.position_rmse + 0.05,
                "robot {i}: incremental {} m, batch {} m",
                a.position_rmse,
                b.position_rmse
            );
        }
    }

    #[test]
    fn pose3_state_on_the_plane_matches_pose2() {
        let p2 = run1(&short(&["source.simulation.steps=30"])).unwrap();
        let p3 = run1(&short(&[
            "source.simulation.steps=30",
            "back_end.state=\"pose3\"",
            "back_end.solver=\"constrained\"",
            "back_end.settings={constraints=[{kind=\"planar\"}]}",
        ]))
        .unwrap();
        balanced(&p3);
        for (a, b) in p2.errors.iter().zip(&p3.errors) {
            assert!(b.finite);
            // Bearing vs unit-direction residuals differ slightly; the estimates agree closely.
            assert!(
                (a.position_rmse - b.position_rmse).abs() < 0.05 * a.position_rmse.max(0.1),
                "{} vs {}",
                a.position_rmse,
                b.position_rmse
            );
        }
        assert!(p3.robots.iter().all(|t| t.solve_failures == 0));
        // On MRCLAM, the camera's range reaches the Pose3 pipeline (range_direction_pose3):
        // the same association, and the estimates of the planar range-bearing pipeline.
        let odo = "front_end.odometry.kind=\"between_pose2\"";
        let m2 = run1(&mrclam(&[odo])).unwrap();
        let m3 = mrclam_run(&[odo, "back_end.state=\"pose3\""]);
        for (t2, t3) in m2.robots.iter().zip(&m3.robots) {
            assert_eq!(t2.detections_validated, t3.detections_validated);
        }
        for (a, b) in m2.errors.iter().zip(&m3.errors) {
            assert!(
                (a.position_rmse - b.position_rmse).abs() < 0.02 * a.position_rmse,
                "{} vs {}",
                a.position_rmse,
                b.position_rmse
            );
        }
        // The map needs Pose2.
        let mut c = mrclam(&["source.mrclam.landmarks=\"map\""]);
        c.back_end.state = crate::config::StateKind::Pose3;
        assert!(c
            .validate()
            .unwrap_err()
            .to_string()
            .starts_with("source.mrclam.landmarks"));
    }

    /// A landmark observation the map contradicts (a planted copy of one with its bearing
    /// turned by π, like the dataset's barcodes seen behind the camera) is gated out and
    /// counted; with the gate off it is used.
    #[test]
    fn a_landmark_observation_the_map_contradicts_is_gated_out() {
        let fixture = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/fixtures/mrclam6_60s");
        let dir = std::env::temp_dir().join(format!("fgrcl-gate-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        for e in std::fs::read_dir(fixture).unwrap() {
            let e = e.unwrap();
            std::fs::copy(e.path(), dir.join(e.file_name())).unwrap();
        }
        // Robot 0's first observation of landmark 14 (barcode 61) 30 s in, then its copy.
        let path = dir.join("Robot1_Measurement.dat");
        let mut planted = false;
        let mut out = String::new();
        for line in std::fs::read_to_string(&path).unwrap().lines() {
            out += line;
            out += "\n";
            let v: Vec<f64> = line
                .split_whitespace()
                .filter_map(|x| x.parse().ok())
                .collect();
            if !planted && v.len() == 4 && v[1] == 61.0 && v[0] > 1248444220.0 {
                let b = fg_core::manifold::wrap_angle(v[3] + std::f64::consts::PI);
                out += &format!("{:.3}\t61\t{}\t{b:.3}\n", v[0], v[2]);
                planted = true;
            }
        }
        assert!(planted);
        std::fs::write(&path, out).unwrap();
        let at = format!("source.mrclam.path=\"{}\"", dir.display());
        let map = "source.mrclam.landmarks=\"map\"";
        let gated = mrclam_run(&[&at, map]);
        let open = mrclam_run(&[&at, map, "front_end.landmark_gate=1.0"]);
        std::fs::remove_dir_all(&dir).unwrap();
        let count = |r: &RunResult, i: usize, what: &str| r.robots[i].counts.get(what);
        assert!(count(&gated, 0, "landmark.rejected.gated_out") >= 1);
        for i in 0..5 {
            assert_eq!(count(&open, i, "landmark.rejected.gated_out"), 0);
        }
        assert_eq!(
            count(&open, 0, "landmark.used"),
            count(&gated, 0, "landmark.used") + count(&gated, 0, "landmark.rejected.gated_out")
        );
    }

    /// Static clutter tracks (on in the shipped setup) take landmark detections on the fixture
    /// and not the team mates':
    /// no more clutter accepted as robots and at most 5% more true detections missed than
    /// without them; every outcome still counted.
    #[test]
    fn clutter_tracks_take_landmarks_not_team_mates() {
        let plain = mrclam_run(&["association.clutter_tracks.enabled=false"]);
        let tracks = mrclam_run(&[]);
        let sum = |r: &RunResult, f: fn(&fg_assoc::metrics::IdentityMetrics) -> usize| {
            r.robots.iter().map(|x| f(&x.identity)).sum::<usize>()
        };
        let taken: usize = (0..5)
            .map(|i| {
                tracks.robots[i]
                    .counts
                    .get("detection.rejected.clutter_track")
            })
            .sum();
        assert!(taken > 100, "{taken}");
        assert!(sum(&tracks, |m| m.clutter_accepted) <= sum(&plain, |m| m.clutter_accepted));
        let true_detections = sum(&plain, |m| m.correct + m.wrong_target + m.missed);
        let missed = (sum(&plain, |m| m.missed), sum(&tracks, |m| m.missed));
        assert!(
            missed.1 <= missed.0 + true_detections / 20,
            "{missed:?} of {true_detections}"
        );
        // Tracks need a range: the simulation's bearings refuse them, naming the setting.
        fg_factors::link();
        fg_assoc::link();
        fg_solvers::link();
        let c = Config::load(None, &["association.clutter_tracks.enabled=true".into()]).unwrap();
        let e = run1(&c).unwrap_err().to_string();
        assert!(e.contains("association.clutter_tracks.enabled"), "{e}");
    }
}
