//! Steps 2-5 of a keyframe after the own motion: own ranges and landmark observations, the
//! pending factors released, the window moved and solved, the ready scans associated, and
//! the own estimate recorded.

use std::time::Instant;

use fg_core::factor::{jacobian_cols, Factor};
use fg_core::manifold::se2::adjoint2;
use fg_core::{Key, Pose2};
use fg_solvers::Covariances;
use nalgebra::{DMatrix, DVector, Matrix3};

use super::cpu::thread_cpu_seconds;
use super::inputs::RobotStream;
use super::EstimatorError;
use super::{pose, to_matrix3, Outcome, RobotEstimator, LANDMARK, UWB};

impl RobotEstimator {
    /// Own ranges and landmarks, the window moved and solved, own scans associated, the own
    /// estimate recorded.
    pub(super) fn own_measurements(
        &mut self,
        k: usize,
        own: &RobotStream,
        (start, cpu): (Instant, f64),
    ) -> Result<(), EstimatorError> {
        self.own_ranges_and_landmarks(k, own)?;
        self.scans.push(k);
        self.track.detections_total.push(own.detections[k].len());
        self.track.detections_validated.push(0);
        self.release_pending(k)?;
        if let Err(e) = self.smoother.advance(k) {
            self.track
                .counts
                .add(Outcome::EstimatorMarginalizationFailed, 1);
            tracing::warn!(robot = self.id, keyframe = k, error = %e, "marginalization failed");
        }
        self.solve();
        let (marginals, added) = self.associate_ready_scans(k, own)?;
        if added {
            self.solve();
        }
        self.record_estimate(k, own, marginals);
        self.track.step_seconds.push(start.elapsed().as_secs_f64());
        self.track.step_cpu_seconds.push(thread_cpu_seconds() - cpu);
        Ok(())
    }

    /// The own UWB ranges to available team mates and the own observations of known
    /// landmarks, as factors (or waiting for the team mate's pose).
    fn own_ranges_and_landmarks(
        &mut self,
        k: usize,
        own: &RobotStream,
    ) -> Result<(), EstimatorError> {
        let me = self.id;
        for r in &own.ranges[k] {
            let other = match (r.a == me, r.b == me) {
                (true, _) => r.b,
                (_, true) => r.a,
                _ => continue,
            };
            if !self.available(other, k) {
                self.track.counts.add(Outcome::UwbRejectedUnavailable, 1);
                continue;
            }
            let f = self.front.uwb(pose(r.a, k), pose(r.b, k), r.range)?;
            self.add_or_wait(k, vec![pose(r.a, k), pose(r.b, k)], f, UWB)?;
        }
        let observations = &own.landmark_observations[k];
        let p = if observations.is_empty() {
            Matrix3::zeros()
        } else {
            self.predicted_own_cov(k, own)
        };
        for o in observations {
            let key = Key::landmark(o.landmark as u64);
            if !self.has(key) {
                self.track.counts.add(Outcome::LandmarkRejectedNotInMap, 1);
                continue;
            }
            let f = self.front.landmark(pose(me, k), key, o.range, o.bearing)?;
            if !self.landmark_in_gate(f.as_ref(), &p) {
                self.track.counts.add(Outcome::LandmarkRejectedGatedOut, 1);
                continue;
            }
            self.add_or_wait(k, vec![pose(me, k), key], f, LANDMARK)?;
        }
        Ok(())
    }

    /// The own pose's covariance at keyframe `k` before its update: the last one propagated
    /// through this keyframe's odometry, `Ad(z⁻¹) P Ad(z⁻¹)ᵀ + Q` (conservative).
    fn predicted_own_cov(&self, k: usize, own: &RobotStream) -> Matrix3<f64> {
        match &own.odometry[k] {
            Some(odo) => {
                let ad = adjoint2(&self.scaled(self.id, &odo.z).inverse());
                ad * self.own_cov * ad.transpose() + odo.cov
            }
            None => self.own_cov,
        }
    }

    /// Whether a landmark observation's factor `f` on (own pose, landmark) is inside the gate
    /// `rᵀ S⁻¹ r ≤ γ` at the predicted pose: `r` its whitened residual, `S = I + J P Jᵀ` with `J`
    /// the whitened Jacobian of the pose block and `P` the predicted own covariance (the map's
    /// landmarks are held by surveyed priors: their uncertainty is left out). A factor whose
    /// variables are not all in the window yet is not gated here.
    fn landmark_in_gate(&self, f: &dyn Factor, p: &Matrix3<f64>) -> bool {
        if self.landmark_gate.is_infinite() {
            return true;
        }
        let values = self.smoother.values();
        let Ok(cols) = jacobian_cols(f, values) else {
            return true;
        };
        let pose = f.keys().first().and_then(|&key| values.value(key).ok());
        if pose.map(|v| v.dim()) != Some(3) {
            // The gate is planar, as the known map is (`back_end.state = "pose2"`).
            return true;
        }
        let m = f.dim();
        let (mut r, mut j) = (vec![0.0; m], vec![0.0; m * cols]);
        if f.evaluate(values, &mut r, Some(&mut j)).is_err() {
            return false;
        }
        f.noise().whiten(&mut r);
        f.noise().whiten_jacobian(&mut j);
        let jp = DMatrix::from_column_slice(m, 3, &j[..3 * m]);
        let p = DMatrix::from_fn(3, 3, |a, b| p[(a, b)]);
        let s = DMatrix::identity(m, m) + &jp * p * jp.transpose();
        let r = DVector::from_vec(r);
        match s.cholesky() {
            Some(c) => r.dot(&c.solve(&r)) <= self.landmark_gate,
            None => false,
        }
    }

    /// Pending factors whose poses arrived are added; those that fell out of the window are
    /// counted late.
    fn release_pending(&mut self, k: usize) -> Result<(), EstimatorError> {
        let first = self.first_kept(k);
        for p in std::mem::take(&mut self.pending) {
            if p.step < first {
                self.track.counts.add(p.stream.late, 1);
            } else {
                self.add_or_wait(p.step, p.keys, p.factor, p.stream)?;
            }
        }
        Ok(())
    }

    /// The own scans ready for association (every available team mate's pose of that keyframe
    /// present, or the scan about to leave the window) associated with one set of marginals.
    /// Returns the marginals (if computed) and whether a detection factor was added.
    fn associate_ready_scans(
        &mut self,
        k: usize,
        own: &RobotStream,
    ) -> Result<(Option<Covariances>, bool), EstimatorError> {
        let (me, first) = (self.id, self.first_kept(k));
        let mut marginals: Option<Covariances> = None;
        let mut added = false;
        for u in std::mem::take(&mut self.scans) {
            let dets = &own.detections[u];
            if u < first {
                self.track
                    .counts
                    .add(Outcome::DetectionRejectedLate, dets.len());
                continue;
            }
            let waiting =
                (0..self.n).any(|j| j != me && self.available(j, k) && !self.has(pose(j, u)));
            if waiting && u > first {
                self.scans.push(u);
                continue;
            }
            if dets.is_empty() {
                continue;
            }
            if marginals.is_none() {
                marginals = self.smoother.covariances().ok();
            }
            match marginals.as_mut() {
                Some(m) => added |= self.associate(u, k, own, m)?,
                None => self
                    .track
                    .counts
                    .add(Outcome::DetectionRejectedNoCovariance, dets.len()),
            }
        }
        Ok((marginals, added))
    }

    /// The own estimate of keyframe `k` and its covariance for the broadcast: the marginal of
    /// this keyframe's association (before its detections: conservative), else a fresh one
    /// once per window, else the last one propagated through the odometry (`Ad P Adᵀ + Q`,
    /// conservative); and the fixed-lag estimates of the keyframes still in the window.
    fn record_estimate(&mut self, k: usize, own: &RobotStream, mut marginals: Option<Covariances>) {
        let me = self.id;
        let x = self.estimate(me, k).unwrap_or_else(Pose2::identity);
        if marginals.is_none() && k.is_multiple_of(self.smoother.lag()) {
            marginals = self.smoother.covariances().ok();
        }
        match marginals
            .as_mut()
            .and_then(|m| self.smoother.joint_covariance(m, &[pose(me, k)]).ok())
        {
            Some(c) => self.own_cov = to_matrix3(&self.planar(c, 1)),
            None => self.own_cov = self.predicted_own_cov(k, own),
        }
        self.track.estimate.push(x);
        self.track.odometry_scale = self
            .front
            .odometry_scaled
            .then(|| self.scale_estimate(me))
            .flatten();
        self.track.smoothed.push(x);
        let f = self.track.first_keyframe;
        for u in self.first_kept(k).max(f)..k {
            if let Some(p) = self.estimate(me, u) {
                self.track.smoothed[u - f] = p;
            }
        }
    }
}
