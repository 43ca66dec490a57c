//! The simulation's unit tests.

use super::*;

#[test]
fn repeatable_and_shaped_as_configured() {
    let c = SimulationConfig::default();
    let (a, b) = (
        Simulation::generate(&c).unwrap(),
        Simulation::generate(&c).unwrap(),
    );
    assert_eq!(a.truth, b.truth);
    assert_eq!(a.odometry, b.odometry);
    assert_eq!(a.detections, b.detections);
    let other = Simulation::generate(&SimulationConfig {
        seed: 2,
        ..c.clone()
    })
    .unwrap();
    assert_ne!(a.odometry, other.odometry);
    assert_eq!(a.truth.len(), 3);
    assert!(a.truth.iter().all(|t| t.len() == 200));
    assert!(a.odometry.iter().all(|o| o.len() == 199));
    // 80 Hz against 20 Hz: four ranges per pair per keyframe interval, plus both ends.
    assert_eq!(a.ranges.len(), 3 * (199 * 4 + 1));
    assert!((a.times[199] - 199.0 / 20.0).abs() < 1e-9);
    for r in &a.ranges {
        assert!(
            (r.time - a.times[r.nearest_step]).abs() <= 0.5 / 20.0 + 1e-9,
            "{r:?}"
        );
    }
}

#[test]
fn a_false_fraction_makes_that_share_of_the_detections_clutter() {
    for f in [0.5, 0.8, 0.9] {
        let c = SimulationConfig {
            false_fraction: f,
            ..SimulationConfig::default()
        };
        let s = Simulation::generate(&c).unwrap();
        let all: Vec<&Detection> = s.detections.iter().flatten().flatten().collect();
        let clutter = all.iter().filter(|d| d.truth.is_none()).count() as f64;
        let share = clutter / all.len() as f64;
        assert!((share - f).abs() < 0.03, "f = {f}: share {share}");
        // A keyframe without a true detection gets no clutter either.
        for dets in s.detections.iter().flatten() {
            assert!(dets.is_empty() || dets.iter().any(|d| d.truth.is_some()));
        }
    }
    let bad = SimulationConfig {
        false_fraction: 0.99,
        ..SimulationConfig::default()
    };
    assert!(Simulation::generate(&bad)
        .unwrap_err()
        .to_string()
        .contains("false_fraction"));
}

#[test]
fn detections_respect_field_of_view_and_counts() {
    let c = SimulationConfig {
        field_of_view_deg: 60.0,
        ..SimulationConfig::default()
    };
    let s = Simulation::generate(&c).unwrap();
    let half = 30f64.to_radians();
    let (mut true_seen, mut clutter) = (0, 0);
    for i in 0..3 {
        for k in 0..200 {
            let dets = &s.detections[i][k];
            let n_true = dets.iter().filter(|d| d.truth.is_some()).count();
            assert!(!dets.is_empty() && (dets.len() <= 4 || dets.len() == n_true));
            for d in dets {
                match d.truth {
                    Some(j) => {
                        let q = s.truth[i][k].transform_to(&s.truth[j][k].t);
                        assert!(
                            q.y.atan2(q.x).abs() <= half,
                            "true detection outside the field of view"
                        );
                        true_seen += 1;
                    }
                    None => {
                        assert!(d.bearing.abs() <= half);
                        clutter += 1;
                    }
                }
            }
            // Every robot inside the field of view and range is detected.
            for j in (0..3).filter(|&j| j != i) {
                let q = s.truth[i][k].transform_to(&s.truth[j][k].t);
                if q.y.atan2(q.x).abs() <= half && q.norm() <= c.detection_range {
                    assert!(dets.iter().any(|d| d.truth == Some(j)));
                }
            }
        }
    }
    eprintln!("{true_seen} true detections, {clutter} clutter");
    assert!(
        true_seen > 0 && clutter > 0,
        "{true_seen} true, {clutter} clutter"
    );
}

#[test]
fn noise_has_the_configured_spread() {
    let s = Simulation::generate(&SimulationConfig {
        steps: 2000,
        ..SimulationConfig::default()
    })
    .unwrap();
    let errs: Vec<f64> = s.ranges.iter().map(|r| r.range - r.true_range).collect();
    let sd = (errs.iter().map(|e| e * e).sum::<f64>() / errs.len() as f64).sqrt();
    assert!((sd - 0.1f64.sqrt()).abs() < 0.02, "UWB σ {sd}");
    let mut vo = Vec::new();
    for i in 0..3 {
        for k in 1..2000 {
            let z = s.truth[i][k - 1].between(&s.truth[i][k]);
            vo.push(s.odometry[i][k - 1].t.x - z.t.x);
        }
    }
    let sd = (vo.iter().map(|e| e * e).sum::<f64>() / vo.len() as f64).sqrt();
    assert!((sd - 0.1).abs() < 0.01, "VO σ {sd}");
}

#[test]
fn bad_settings_are_named() {
    type Change = fn(&mut SimulationConfig);
    let cases: [(Change, &str); 5] = [
        (|c| c.robots = 1, "robots"),
        (|c| c.uwb_sigma = -1.0, "uwb_sigma"),
        (|c| c.field_of_view_deg = 0.0, "field_of_view_deg"),
        (|c| c.detections_min = 5, "detections_min"),
        (|c| c.uwb_rate_hz = 10.0, "uwb_rate_hz"),
    ];
    for (set, want) in cases {
        let mut c = SimulationConfig::default();
        set(&mut c);
        assert!(Simulation::generate(&c).unwrap_err().path == want, "{want}");
    }
}
