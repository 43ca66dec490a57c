//! Static clutter tracks (`association.clutter_tracks`): every range-bearing detection is
//! kept as a point in the frame of the observer's own estimate,
//! `p = t + ρ (cos(θ + β), sin(θ + β))` with covariance `Σ = J R Jᵀ` (`J = ∂p/∂(ρ, β)`),
//! merged with later ones inside a χ² gate (Kalman update of a static point). A track's
//! covariance is `Σ + (1 + a) g² I` after `a` keyframes without a hit (`g = growth_sigma`: the
//! jitter and drift of the observer's estimate); it is dropped after `max_age_steps`. A track
//! hit `confirm_hits` times with no team mate's estimate within `mate_radius` of it (so not a
//! team mate standing still) is a target of the next scans beside the team mates, with
//! `ẑ = [‖p − t‖; wrap(atan2(p − t) − θ)]` and `S = H Σ Hᵀ + R` (`H = ∂ẑ/∂p`): a detection at
//! a static point the observer keeps seeing (a landmark) is taken by its track instead of a
//! team mate. The observer's own pose uncertainty is left out of `S`: the track was placed
//! through the same estimate, whose error changes slowly.

use crate::config::ClutterTrackConfig;
use fg_assoc::gating::chi2_quantile;
use fg_assoc::problem::Target;
use fg_core::manifold::wrap_angle;
use fg_core::Pose2;
use nalgebra::{DMatrix, DVector, Matrix2, Vector2};

#[derive(Clone, Debug)]
struct Track {
    p: Vector2<f64>,
    cov: Matrix2<f64>,
    /// Hits with no team mate's estimate within `mate_radius`.
    clear: u32,
    last: usize,
}

/// One observer's static clutter tracks.
#[derive(Clone, Debug)]
pub(super) struct ClutterTracks {
    cfg: ClutterTrackConfig,
    /// The merge gate `χ²₂(merge_gate)`.
    gate: f64,
    /// `R`, the range-bearing detection's noise covariance.
    r: Matrix2<f64>,
    tracks: Vec<Track>,
}

/// `ẑ(p)` seen from `x` and `H = ∂ẑ/∂p`.
fn predict(x: &Pose2, p: &Vector2<f64>) -> (Vector2<f64>, Matrix2<f64>) {
    let d = p - x.t;
    let q = d.norm_squared().max(1e-12);
    let rho = q.sqrt();
    let zhat = Vector2::new(rho, wrap_angle(d.y.atan2(d.x) - x.theta));
    let h = Matrix2::new(d.x / rho, d.y / rho, -d.y / q, d.x / q);
    (zhat, h)
}

/// The world point of detection `z = (ρ, β)` from `x`, and `J = ∂p/∂z`.
fn place(x: &Pose2, z: &Vector2<f64>) -> (Vector2<f64>, Matrix2<f64>) {
    let (s, c) = (x.theta + z[1]).sin_cos();
    let p = x.t + Vector2::new(c, s) * z[0];
    (p, Matrix2::new(c, -z[0] * s, s, z[0] * c))
}

impl ClutterTracks {
    pub fn new(cfg: ClutterTrackConfig, r: Matrix2<f64>) -> Self {
        let gate = chi2_quantile(cfg.merge_gate, 2.0);
        Self {
            cfg,
            gate,
            r,
            tracks: Vec::new(),
        }
    }

    pub fn enabled(&self) -> bool {
        self.cfg.enabled
    }

    /// A track's covariance at keyframe `u`, grown since its last hit.
    fn cov_at(&self, t: &Track, u: usize) -> Matrix2<f64> {
        let g = self.cfg.growth_sigma;
        t.cov + Matrix2::identity() * (g * g * (1 + u.saturating_sub(t.last)) as f64)
    }

    /// Drops the tracks older than `max_age_steps` at keyframe `u`; returns the confirmed
    /// tracks as targets seen from `x` (those inside `keep`, the field of view test), with
    /// the indices of their tracks.
    pub fn targets(
        &mut self,
        u: usize,
        x: &Pose2,
        keep: impl Fn(&Vector2<f64>) -> bool,
    ) -> (Vec<Target>, Vec<usize>) {
        let max_age = self.cfg.max_age_steps;
        self.tracks.retain(|t| u.saturating_sub(t.last) <= max_age);
        let mut out = (Vec::new(), Vec::new());
        for (i, t) in self.tracks.iter().enumerate() {
            if t.clear < self.cfg.confirm_hits {
                continue;
            }
            let (zhat, h) = predict(x, &t.p);
            if !keep(&zhat) {
                continue;
            }
            let s = h * self.cov_at(t, u) * h.transpose() + self.r;
            out.0.push(Target {
                id: None,
                zhat: DVector::from_column_slice(zhat.as_slice()),
                s: DMatrix::from_column_slice(2, 2, s.as_slice()),
            });
            out.1.push(i);
        }
        out
    }

    /// Takes detection `z` of keyframe `u` seen from `x`: into track `track` when the
    /// association gave it to one, else into the nearest track inside the merge gate, else as
    /// a new track. `mates` are the team mates' estimated positions: a hit counts towards
    /// confirmation when none is within `mate_radius` of the point.
    pub fn take(
        &mut self,
        u: usize,
        x: &Pose2,
        z: &Vector2<f64>,
        track: Option<usize>,
        mates: &[Vector2<f64>],
    ) {
        let (p, j) = place(x, z);
        let clear = u32::from(mates.iter().all(|m| (m - p).norm() > self.cfg.mate_radius));
        let cov_z = j * self.r * j.transpose();
        let nearest = || {
            self.tracks
                .iter()
                .enumerate()
                .filter_map(|(i, t)| {
                    let s = self.cov_at(t, u) + cov_z;
                    let e = p - t.p;
                    let d2 = s.try_inverse().map(|si| (e.transpose() * si * e)[0])?;
                    (d2 <= self.gate).then_some((i, d2))
                })
                .min_by(|a, b| a.1.total_cmp(&b.1))
                .map(|(i, _)| i)
        };
        match track.or_else(nearest) {
            Some(i) => {
                let cov = self.cov_at(&self.tracks[i], u);
                let Some(si) = (cov + cov_z).try_inverse() else {
                    return;
                };
                let k = cov * si;
                let t = &mut self.tracks[i];
                t.p += k * (p - t.p);
                t.cov = (Matrix2::identity() - k) * cov;
                t.clear = t.clear.saturating_add(clear);
                t.last = u;
            }
            None => {
                if self.tracks.len() >= self.cfg.max_tracks {
                    if let Some(oldest) =
                        (0..self.tracks.len()).min_by_key(|&i| self.tracks[i].last)
                    {
                        self.tracks.swap_remove(oldest);
                    }
                }
                self.tracks.push(Track {
                    p,
                    cov: cov_z,
                    clear,
                    last: u,
                });
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tracks(confirm: u32) -> ClutterTracks {
        let cfg = ClutterTrackConfig {
            enabled: true,
            confirm_hits: confirm,
            ..Default::default()
        };
        ClutterTracks::new(cfg, Matrix2::from_diagonal(&Vector2::new(0.01, 1e-4)))
    }

    /// `(ρ, β)` of world point `p` from `x`.
    fn seen(x: &Pose2, p: Vector2<f64>) -> Vector2<f64> {
        predict(x, &p).0
    }

    #[test]
    fn a_static_point_seen_from_a_moving_observer_becomes_one_confirmed_track() {
        let mut c = tracks(3);
        let landmark = Vector2::new(4.0, 1.0);
        for u in 0..3 {
            let x = Pose2::new(0.3 * u as f64, 0.1, 0.2 * u as f64);
            assert!(
                c.targets(u, &x, |_| true).0.is_empty(),
                "confirmed too early"
            );
            c.take(u, &x, &seen(&x, landmark), None, &[]);
        }
        let x = Pose2::new(1.0, 0.0, 0.5);
        let (t, idx) = c.targets(3, &x, |_| true);
        assert_eq!((t.len(), idx.len(), c.tracks.len()), (1, 1, 1));
        let z = seen(&x, landmark);
        assert!((t[0].zhat[0] - z[0]).abs() < 1e-9 && (t[0].zhat[1] - z[1]).abs() < 1e-9);
        // A point 1 m away is another track.
        c.take(
            3,
            &x,
            &seen(&x, landmark + Vector2::new(0.0, 1.0)),
            None,
            &[],
        );
        assert_eq!(c.tracks.len(), 2);
    }

    #[test]
    fn a_team_mate_standing_still_is_no_clutter_track() {
        let mut c = tracks(2);
        let mate = Vector2::new(3.0, 0.5);
        for u in 0..10 {
            let x = Pose2::new(0.2 * u as f64, 0.0, 0.1);
            c.take(
                u,
                &x,
                &seen(&x, mate),
                None,
                &[mate + Vector2::new(0.1, 0.0)],
            );
            assert!(c.targets(u + 1, &x, |_| true).0.is_empty());
        }
        // Once the mate has left, two more hits confirm the point.
        for u in 10..12 {
            let x = Pose2::new(0.2 * u as f64, 0.0, 0.1);
            c.take(u, &x, &seen(&x, mate), None, &[Vector2::new(-5.0, 0.0)]);
        }
        assert_eq!(c.targets(12, &Pose2::identity(), |_| true).0.len(), 1);
    }

    #[test]
    fn tracks_age_out_and_are_bounded() {
        let mut c = tracks(1);
        let x = Pose2::identity();
        c.take(0, &x, &Vector2::new(3.0, 0.1), None, &[]);
        assert_eq!(c.targets(25, &x, |_| true).0.len(), 1);
        assert_eq!(c.targets(26, &x, |_| true).0.len(), 0);
        // 200 points on circles, 0.3 m apart: each its own track, `max_tracks` kept.
        c.cfg.growth_sigma = 0.0;
        for i in 0..200 {
            let z = Vector2::new(5.0 + (i / 100) as f64, 0.06 * (i % 100) as f64);
            c.take(30, &x, &z, None, &[]);
        }
        assert_eq!(c.tracks.len(), c.cfg.max_tracks);
    }

    #[test]
    fn place_and_predict_are_inverse_with_their_jacobians() {
        let x = Pose2::new(0.4, -1.2, 2.9);
        let z = Vector2::new(2.5, -0.3);
        let (p, j) = place(&x, &z);
        let (back, h) = predict(&x, &p);
        assert!((back - z).norm() < 1e-12);
        // H J = I: ẑ(p(z)) = z.
        assert!((h * j - Matrix2::identity()).norm() < 1e-9);
        let eps = 1e-6;
        for k in 0..2 {
            let mut zp = z;
            zp[k] += eps;
            let num = (place(&x, &zp).0 - p) / eps;
            assert!((num - j.column(k)).norm() < 1e-5);
        }
    }
}
