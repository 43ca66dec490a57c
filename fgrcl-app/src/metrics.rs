//! Errors of a run against ground truth: per robot the position and heading RMSE, the RMSE
//! after one alignment of the whole run, the formation RMSE (each keyframe's team aligned to
//! that keyframe's truth), the heading RMSE after that alignment, and the relative position
//! RMSE (world frame).

use fg_core::manifold::wrap_angle;
use fg_core::Pose2;
use nalgebra::{Matrix2, Vector2};
use serde::Serialize;

use crate::estimator::RobotTrack;

/// Errors of one robot's online own-pose estimate against ground truth.
#[derive(Clone, Debug, Default, Serialize)]
pub struct RobotErrors {
    pub position_rmse: f64,
    /// After one SE(2) alignment of the whole team's estimates to ground truth.
    pub aligned_position_rmse: f64,
    /// Formation RMSE: at each keyframe the team's own estimates rigidly aligned (SE(2), no
    /// scale) to that keyframe's ground truth; this robot's residuals over its keyframes.
    pub formation_rmse: f64,
    /// Heading RMSE after each keyframe's formation alignment, `wrap(θ̂ + φ_k − θ)` with `φ_k`
    /// the alignment's rotation: the team's common heading drift removed (deg).
    pub formation_heading_rmse_deg: f64,
    /// Of the positions relative to every other robot in the world frame (includes the
    /// team's common heading drift).
    pub relative_position_rmse: f64,
    pub heading_rmse_deg: f64,
    /// Of the fixed-lag estimates ([`RobotTrack::smoothed`]).
    pub smoothed_position_rmse: f64,
    pub smoothed_heading_rmse_deg: f64,
    pub smoothed_formation_rmse: f64,
    pub smoothed_formation_heading_rmse_deg: f64,
    pub max_position_error: f64,
    /// Position error per keyframe (m).
    pub position_error: Vec<f64>,
    /// Every estimate finite.
    pub finite: bool,
}

impl RobotErrors {
    pub fn of(estimate: &[Pose2], truth: &[Pose2]) -> Self {
        let position_error: Vec<f64> = estimate
            .iter()
            .zip(truth)
            .map(|(e, t)| (e.t - t.t).norm())
            .collect();
        if estimate.is_empty() {
            // A robot without estimates (its node was killed): no figures.
            return Self {
                position_error,
                ..Self::none()
            };
        }
        let (position_rmse, heading_rmse_deg) = rmse(estimate, truth);
        Self {
            position_rmse,
            heading_rmse_deg,
            max_position_error: position_error.iter().fold(0.0, |a, &b| a.max(b)),
            finite: estimate
                .iter()
                .all(|e| e.t.iter().all(|v| v.is_finite()) && e.theta.is_finite()),
            position_error,
            ..Self::none()
        }
    }

    /// No figures (NaN); the team's ([`team_errors`]) are set later.
    fn none() -> Self {
        let v = f64::NAN;
        Self {
            position_rmse: v,
            aligned_position_rmse: v,
            formation_rmse: v,
            formation_heading_rmse_deg: v,
            relative_position_rmse: v,
            heading_rmse_deg: v,
            smoothed_position_rmse: v,
            smoothed_heading_rmse_deg: v,
            smoothed_formation_rmse: v,
            smoothed_formation_heading_rmse_deg: v,
            max_position_error: v,
            position_error: Vec::new(),
            finite: false,
        }
    }
}

/// Position RMSE (m) and heading RMSE (deg) of `estimate` against `truth`, keyframe by keyframe.
fn rmse(estimate: &[Pose2], truth: &[Pose2]) -> (f64, f64) {
    let n = estimate.len().min(truth.len()).max(1) as f64;
    let (p, h) = estimate
        .iter()
        .zip(truth)
        .fold((0.0, 0.0), |(p, h), (e, t)| {
            (
                p + (e.t - t.t).norm_squared(),
                h + wrap_angle(e.theta - t.theta).powi(2),
            )
        });
    ((p / n).sqrt(), (h / n).sqrt().to_degrees())
}

/// An estimated position and its ground truth.
type Pair = (Vector2<f64>, Vector2<f64>);

/// The SE(2) transform `(R, t)` minimising `Σ ‖R p̂ + t − p‖²` (2-D Umeyama, no scale).
fn align(pairs: &[Pair]) -> (Matrix2<f64>, Vector2<f64>) {
    let n = pairs.len().max(1) as f64;
    let ce = pairs.iter().fold(Vector2::zeros(), |a, p| a + p.0) / n;
    let ct = pairs.iter().fold(Vector2::zeros(), |a, p| a + p.1) / n;
    let (mut sc, mut ss) = (0.0, 0.0);
    for (e, t) in pairs {
        let (de, dt) = (e - ce, t - ct);
        sc += de.dot(&dt);
        ss += de.x * dt.y - de.y * dt.x;
    }
    let r = fg_core::manifold::rot2(ss.atan2(sc));
    (r, ct - r * ce)
}

/// The aligned, formation and relative errors, which need the whole team (each track from
/// its `first_keyframe`).
pub fn team_errors(tracks: &[RobotTrack], truth: &[Vec<Pose2>], errors: &mut [RobotErrors]) {
    let own = |i: usize| truth[i].get(tracks[i].first_keyframe..).unwrap_or(&[]);
    let pairs: Vec<Pair> = (0..tracks.len())
        .flat_map(|i| {
            tracks[i]
                .estimate
                .iter()
                .zip(own(i))
                .map(|(e, g)| (e.t, g.t))
        })
        .collect();
    let (r, t) = align(&pairs);
    let formation = formation_errors(tracks, truth, |t| &t.estimate);
    let smoothed = formation_errors(tracks, truth, |t| &t.smoothed);
    for (i, e) in errors.iter_mut().enumerate() {
        let est = &tracks[i].estimate;
        if est.is_empty() {
            continue;
        }
        let k = est.len().min(own(i).len()).max(1) as f64;
        let sq: f64 = est
            .iter()
            .zip(own(i))
            .map(|(x, g)| (r * x.t + t - g.t).norm_squared())
            .sum();
        e.aligned_position_rmse = (sq / k).sqrt();
        (e.formation_rmse, e.formation_heading_rmse_deg) = formation[i].rmse();
        if tracks[i].smoothed.len() == est.len() {
            (e.smoothed_position_rmse, e.smoothed_heading_rmse_deg) =
                rmse(&tracks[i].smoothed, own(i));
            (
                e.smoothed_formation_rmse,
                e.smoothed_formation_heading_rmse_deg,
            ) = smoothed[i].rmse();
        }
        let (mut f, mut m) = (0.0, 0usize);
        let fi = tracks[i].first_keyframe;
        for j in (0..tracks.len()).filter(|&j| j != i) {
            let fj = tracks[j].first_keyframe;
            let end = (fi + est.len()).min(fj + tracks[j].estimate.len());
            for step in fi.max(fj)..end {
                let (xi, xj) = (est[step - fi].t, tracks[j].estimate[step - fj].t);
                let (gi, gj) = (truth[i][step].t, truth[j][step].t);
                f += ((xj - xi) - (gj - gi)).norm_squared();
                m += 1;
            }
        }
        e.relative_position_rmse = (f / m.max(1) as f64).sqrt();
    }
}

/// Per robot, over the keyframes `k` with at least two robots' estimates, `(R_k, t_k)`
/// aligning that keyframe's team to its ground truth: the sums of `‖R_k x̂_ik + t_k − x_ik‖²`
/// and of `wrap(θ̂_ik + φ_k − θ_ik)²` (`φ_k` the angle of `R_k`), and their count.
#[derive(Clone, Copy, Debug, Default)]
struct Formation {
    position: f64,
    heading: f64,
    n: usize,
}

impl Formation {
    /// The position RMSE (m) and the heading RMSE (deg); NaN without a keyframe.
    fn rmse(&self) -> (f64, f64) {
        if self.n == 0 {
            return (f64::NAN, f64::NAN);
        }
        let n = self.n as f64;
        (
            (self.position / n).sqrt(),
            (self.heading / n).sqrt().to_degrees(),
        )
    }
}

fn formation_errors(
    tracks: &[RobotTrack],
    truth: &[Vec<Pose2>],
    poses: impl Fn(&RobotTrack) -> &Vec<Pose2>,
) -> Vec<Formation> {
    let mut out = vec![Formation::default(); tracks.len()];
    let keyframes = truth.iter().map(Vec::len).max().unwrap_or(0);
    let at = |i: usize, k: usize| {
        let tr = &tracks[i];
        k.checked_sub(tr.first_keyframe)
            .and_then(|s| poses(tr).get(s))
            .zip(truth[i].get(k))
    };
    for k in 0..keyframes {
        let present: Vec<(usize, (&Pose2, &Pose2))> = (0..tracks.len())
            .filter_map(|i| at(i, k).map(|p| (i, p)))
            .collect();
        if present.len() < 2 {
            continue;
        }
        let pairs: Vec<Pair> = present.iter().map(|(_, (e, g))| (e.t, g.t)).collect();
        let (r, t) = align(&pairs);
        let phi = r[(1, 0)].atan2(r[(0, 0)]);
        for (i, (e, g)) in present {
            out[i].position += (r * e.t + t - g.t).norm_squared();
            out[i].heading += wrap_angle(e.theta + phi - g.theta).powi(2);
            out[i].n += 1;
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn track(first_keyframe: usize, estimate: Vec<Pose2>) -> RobotTrack {
        RobotTrack {
            estimate,
            first_keyframe,
            ..RobotTrack::default()
        }
    }

    /// Every robot's errors, the team's included.
    fn errors(tracks: &[RobotTrack], truth: &[Vec<Pose2>]) -> Vec<RobotErrors> {
        let mut e: Vec<RobotErrors> = (0..tracks.len())
            .map(|i| RobotErrors::of(&tracks[i].estimate, &truth[i]))
            .collect();
        team_errors(tracks, truth, &mut e);
        e
    }

    #[test]
    fn formation_rmse_aligns_each_keyframe() {
        // Three robots over two keyframes; the estimates are the truth moved rigidly, by a
        // different motion at each keyframe: zero formation error, not zero otherwise.
        let truth: Vec<Vec<Pose2>> = [(0.0, 0.0), (4.0, 0.0), (0.0, 3.0)]
            .iter()
            .map(|&(x, y)| vec![Pose2::new(x, y, 0.1), Pose2::new(x + 1.0, y, 0.2)])
            .collect();
        let moved = |k: usize, m: &Pose2| {
            let g = [Pose2::new(5.0, -2.0, 0.7), Pose2::new(-1.0, 3.0, -2.0)][k];
            g.compose(m)
        };
        let tracks: Vec<RobotTrack> = truth
            .iter()
            .map(|t| track(0, t.iter().enumerate().map(|(k, p)| moved(k, p)).collect()))
            .collect();
        for x in &errors(&tracks, &truth) {
            assert!(x.formation_rmse < 1e-12, "{x:?}");
            // The team's common heading is removed with the alignment.
            assert!(x.formation_heading_rmse_deg < 1e-9, "{x:?}");
            assert!(x.heading_rmse_deg > 30.0, "{x:?}");
            assert!(x.relative_position_rmse > 1.0, "{x:?}");
        }
        // Two robots, one keyframe: robot 1's estimate 0.2 m farther along the baseline;
        // aligned, each robot is off by 0.1 m.
        let truth = vec![
            vec![Pose2::new(0.0, 0.0, 0.0)],
            vec![Pose2::new(2.0, 0.0, 0.0)],
        ];
        let tracks = vec![
            track(0, vec![Pose2::new(0.0, 0.0, 0.0)]),
            track(0, vec![Pose2::new(2.2, 0.0, 0.0)]),
        ];
        for x in &errors(&tracks, &truth) {
            assert!((x.formation_rmse - 0.1).abs() < 1e-12, "{x:?}");
        }
        // Positions exact, robot 1's heading 0.2 rad off: the alignment does not rotate, and
        // only robot 1 has a formation heading error, of 0.2 rad.
        let tracks = vec![
            track(0, vec![Pose2::new(0.0, 0.0, 0.0)]),
            track(0, vec![Pose2::new(2.0, 0.0, 0.2)]),
        ];
        let e = errors(&tracks, &truth);
        assert!(e[0].formation_heading_rmse_deg.abs() < 1e-9, "{:?}", e[0]);
        let want = 0.2f64.to_degrees();
        assert!(
            (e[1].formation_heading_rmse_deg - want).abs() < 1e-9,
            "{:?}",
            e[1]
        );
        // A keyframe with one robot's estimate only (the other restarted later) is left out.
        let truth = vec![
            vec![Pose2::new(0.0, 0.0, 0.0); 2],
            vec![Pose2::new(2.0, 0.0, 0.0); 2],
        ];
        let tracks = vec![
            track(
                0,
                vec![Pose2::new(9.0, 9.0, 0.0), Pose2::new(0.0, 0.0, 0.0)],
            ),
            track(1, vec![Pose2::new(2.2, 0.0, 0.0)]),
        ];
        let f = formation_errors(&tracks, &truth, |t| &t.estimate);
        assert_eq!(f[0].n, 1);
        assert!(
            (f[0].position - 0.01).abs() < 1e-12 && (f[1].position - 0.01).abs() < 1e-12,
            "{f:?}"
        );
    }
}
