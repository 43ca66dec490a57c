//! The dataset at the keyframe rate: ground truth interpolated, odometry integrated between
//! keyframes, camera measurements moved to the nearest keyframe, synthetic UWB.

use super::*;

/// Ground truth at `t`, interpolated linearly (heading on the circle).
fn truth_at(gt: &[(f64, f64, f64, f64)], t: f64) -> Pose2 {
    let i = gt.partition_point(|g| g.0 <= t);
    if i == 0 {
        return Pose2::new(gt[0].1, gt[0].2, gt[0].3);
    }
    if i == gt.len() {
        let g = gt[gt.len() - 1];
        return Pose2::new(g.1, g.2, g.3);
    }
    let (a, b) = (gt[i - 1], gt[i]);
    let u = if b.0 > a.0 {
        (t - a.0) / (b.0 - a.0)
    } else {
        0.0
    };
    Pose2::new(
        a.1 + u * (b.1 - a.1),
        a.2 + u * (b.2 - a.2),
        wrap_angle(a.3 + u * wrap_angle(b.3 - a.3)),
    )
}

/// The robot's motion from `ta` to `tb` (`T(ta)⁻¹ T(tb)`) from its odometry, each sample held
/// until the next one, timestamps shifted forward by `lag`, velocities scaled by `scale`.
fn integrate(odo: &[(f64, f64, f64)], lag: f64, scale: (f64, f64), ta: f64, tb: f64) -> Pose2 {
    if tb < ta {
        return integrate(odo, lag, scale, tb, ta).inverse();
    }
    let mut x = Pose2::identity();
    let mut i = odo.partition_point(|o| o.0 + lag <= ta).saturating_sub(1);
    let mut t = ta;
    loop {
        let next = odo.get(i + 1).map_or(f64::INFINITY, |o| o.0 + lag);
        let end = next.min(tb);
        if end > t {
            let (v, w) = (odo[i].1 * scale.0, odo[i].2 * scale.1);
            let dt = end - t;
            x = x.compose(&Pose2::exp(&Vector3::new(v * dt, 0.0, w * dt)));
        }
        t = end;
        if t >= tb {
            break;
        }
        i += 1;
    }
    x
}

/// Per-robot forward and yaw scales fitted to ground truth over the keyframe increments (an
/// oracle calibration): `s = Σ z_gt z_odo / Σ z_odo²`.
fn fit_scales(odo: &[Pose2], gt: &[Pose2]) -> (f64, f64) {
    let (mut fx, mut fxx, mut fw, mut fww) = (0.0, 0.0, 0.0, 0.0);
    for (z, w) in odo.iter().zip(gt.windows(2)) {
        let g = w[0].between(&w[1]);
        fx += g.t.x * z.t.x;
        fxx += z.t.x * z.t.x;
        fw += g.theta * z.theta;
        fww += z.theta * z.theta;
    }
    (
        if fxx > 0.0 { fx / fxx } else { 1.0 },
        if fww > 0.0 { fw / fww } else { 1.0 },
    )
}

/// The span the files give is small enough to hold at the configured rates.
fn check_size(c: &MrclamConfig, robots: usize, span: f64) -> Result<(), ConfigError> {
    let keyframes = span * c.keyframe_rate_hz * robots as f64;
    if keyframes > MAX_ROBOT_KEYFRAMES {
        return Err(field(
            "source.mrclam.keyframe_rate_hz",
            format!(
                "{span:.0} s of data at {} Hz for {robots} robots is {keyframes:.3e} keyframes, \
                 more than {MAX_ROBOT_KEYFRAMES:e} (about 1 GB): lower the rate or set \
                 source.mrclam.duration (the files' times may also be wrong)",
                c.keyframe_rate_hz
            ),
        ));
    }
    let pairs = (robots * robots.saturating_sub(1) / 2) as f64;
    let ranges = span * c.uwb_rate_hz * pairs;
    if ranges > MAX_UWB_RANGES {
        return Err(field(
            "source.mrclam.uwb_rate_hz",
            format!(
                "{span:.0} s of data at {} Hz between {pairs} pairs is {ranges:.3e} ranges, more \
                 than {MAX_UWB_RANGES:e} (about 1 GB): lower the rate or set \
                 source.mrclam.duration",
                c.uwb_rate_hz
            ),
        ));
    }
    Ok(())
}

/// Keyframe times: `abs[k] = t0 + k dt` over `[t0, t1]`.
struct Span {
    t0: f64,
    t1: f64,
    dt: f64,
    abs: Vec<f64>,
}

impl Span {
    /// The keyframe nearest `t` (clamped to the span).
    fn nearest(&self, t: f64) -> usize {
        (((t - self.t0) / self.dt).round().max(0.0) as usize).min(self.abs.len() - 1)
    }
}

/// The configured span of the robots' common data, checked to be non-empty and small enough.
fn span_of(c: &MrclamConfig, data: &MrclamData) -> Result<Span, ConfigError> {
    let (s0, s1) = data.common_span();
    let t0 = s0 + c.start;
    let t1 = if c.duration > 0.0 {
        (t0 + c.duration).min(s1)
    } else {
        s1
    };
    if t1 <= t0 {
        return Err(field(
            "source.mrclam.start",
            format!(
                "the span [{t0:.3}, {t1:.3}] is empty (the robots share {:.1} s of data)",
                s1 - s0
            ),
        ));
    }
    let dt = 1.0 / c.keyframe_rate_hz;
    check_size(c, data.robots.len(), t1 - t0)?;
    let k_count = ((t1 - t0) / dt).floor() as usize + 1;
    let abs = (0..k_count).map(|k| t0 + k as f64 * dt).collect();
    Ok(Span { t0, t1, dt, abs })
}

/// One robot's odometry between keyframes (scaled as calibrated) with its covariance
/// `σ = floor + fraction · |motion|`.
fn odometry_of(
    c: &MrclamConfig,
    rd: &RobotData,
    span: &Span,
    truth: &[Pose2],
) -> Vec<(Pose2, Matrix3<f64>)> {
    let increments = |scale| {
        span.abs
            .windows(2)
            .map(move |w| integrate(&rd.odometry, c.odometry_lag, scale, w[0], w[1]))
    };
    let scale = match c.odometry_calibration {
        OdometryCalibration::None => (1.0, 1.0),
        OdometryCalibration::GroundTruth => {
            fit_scales(&increments((1.0, 1.0)).collect::<Vec<_>>(), truth)
        }
    };
    let (f, p) = (c.odometry_sigma_floor, c.odometry_sigma_fraction);
    increments(scale)
        .map(|z| {
            let sig = Vector3::new(
                f[0] + p[0] * z.t.x.abs(),
                f[1] + p[1] * z.t.x.abs(),
                f[2] + p[2] * z.theta.abs(),
            );
            (z, Matrix3::from_diagonal(&sig.component_mul(&sig)))
        })
        .collect()
}

/// The camera measurements of every robot, moved to the nearest keyframe through the
/// observer's own motion: `(detections, landmark observations, counts)` per robot.
type Camera = (
    Vec<Vec<Vec<Detection>>>,
    Vec<Vec<Vec<LandmarkObservation>>>,
    Vec<Counts>,
);

fn camera_of(c: &MrclamConfig, data: &MrclamData, span: &Span) -> Camera {
    let (n, k_count) = (data.robots.len(), span.abs.len());
    let mut counts = vec![Counts::default(); n];
    let mut detections = vec![vec![Vec::new(); k_count]; n];
    let mut landmark_observations = vec![vec![Vec::new(); k_count]; n];
    for (r, rd) in data.robots.iter().enumerate() {
        let counts = &mut counts[r];
        let mut reject = |input, why| {
            counts.add(input, 1);
            counts.add(why, 1);
        };
        for &(t, barcode, range, bearing) in &rd.measurements {
            if t < span.t0 - 0.5 * span.dt || t > span.t1 + 0.5 * span.dt {
                continue;
            }
            let k = span.nearest(t);
            let delta = integrate(&rd.odometry, c.odometry_lag, (1.0, 1.0), span.abs[k], t);
            let q =
                delta.transform_from(&Vector2::new(range * bearing.cos(), range * bearing.sin()));
            let (range_k, bearing_k) = (q.norm(), q.y.atan2(q.x));
            let detection = |truth| Detection {
                bearing: bearing_k,
                range: Some(range_k),
                truth,
            };
            match data.barcodes.get(&barcode).copied() {
                None => reject(
                    Outcome::DetectionInput,
                    Outcome::DetectionRejectedUnknownBarcode,
                ),
                Some(s) if (1..=5).contains(&s) => {
                    let truth = data.subjects.iter().position(|&x| x == s);
                    match truth == Some(r) {
                        true => reject(Outcome::DetectionInput, Outcome::DetectionRejectedSelf),
                        false => detections[r][k].push(detection(truth)),
                    }
                }
                Some(s) => match c.landmarks {
                    LandmarkUse::Map => match data.landmarks.iter().position(|l| l.subject == s) {
                        Some(l) => landmark_observations[r][k].push(LandmarkObservation {
                            landmark: l,
                            range: range_k,
                            bearing: bearing_k,
                        }),
                        None => reject(Outcome::LandmarkInput, Outcome::LandmarkRejectedNotInMap),
                    },
                    LandmarkUse::Clutter => detections[r][k].push(detection(None)),
                    LandmarkUse::Ignore => {
                        reject(Outcome::LandmarkInput, Outcome::LandmarkRejectedIgnored)
                    }
                },
            }
        }
    }
    (detections, landmark_observations, counts)
}

/// UWB between every pair at `uwb_rate_hz`, synthesised from ground truth.
fn synthetic_uwb(c: &MrclamConfig, data: &MrclamData, span: &Span) -> Vec<UwbRange> {
    let n = data.robots.len();
    let mut rng = StdRng::seed_from_u64(c.uwb_seed);
    let mut ranges = Vec::new();
    let du = 1.0 / c.uwb_rate_hz;
    for i in 0usize.. {
        let t = span.t0 + i as f64 * du;
        if t > span.t1 + 1e-9 {
            break;
        }
        let k = span.nearest(t);
        let p: Vec<Pose2> = data
            .robots
            .iter()
            .map(|r| truth_at(&r.groundtruth, t))
            .collect();
        for a in 0..n {
            for b in a + 1..n {
                let d = (p[a].t - p[b].t).norm();
                ranges.push(UwbRange {
                    time: t - span.t0,
                    nearest_step: k,
                    a,
                    b,
                    range: d + random::normal(&mut rng) * c.uwb_sigma,
                    true_range: d,
                });
            }
        }
    }
    ranges
}

/// The recording of data already read.
pub fn recording_of(c: &MrclamConfig, data: &MrclamData) -> Result<Recording, ConfigError> {
    let span = span_of(c, data)?;
    let truth: Vec<Vec<Pose2>> = data
        .robots
        .iter()
        .map(|r| {
            span.abs
                .iter()
                .map(|&t| truth_at(&r.groundtruth, t))
                .collect()
        })
        .collect();
    let odometry = data
        .robots
        .iter()
        .zip(&truth)
        .map(|(rd, truth)| odometry_of(c, rd, &span, truth))
        .collect();
    let (detections, landmark_observations, counts) = camera_of(c, data, &span);
    Ok(Recording {
        times: span.abs.iter().map(|t| t - span.t0).collect(),
        truth,
        odometry,
        odometry_cov_explicit: true,
        ranges: synthetic_uwb(c, data, &span),
        detections,
        landmark_observations,
        landmarks: data
            .landmarks
            .iter()
            .map(|l| MapLandmark {
                x: l.x,
                y: l.y,
                sx: l.sx.max(1e-4),
                sy: l.sy.max(1e-4),
            })
            .collect(),
        noise: c.noise(),
        half_fov: 0.5 * c.field_of_view_deg.to_radians(),
        detection_range: c.detection_range,
        rate_hz: c.keyframe_rate_hz,
        seed: c.uwb_seed,
        counts,
    })
}
