//! Step 4 of a keyframe: the own scan associated to the team mates in view, and its weighted
//! detection factors added.

use fg_assoc::gating::chi2_quantile;
use fg_assoc::metrics::{decisions, identity_metrics};
use fg_assoc::problem::{Scan, Space, Target};
use fg_assoc::weights::{factor_weights, WeightedMeasurement};
use fg_assoc::{Association, Hypotheses};
use fg_core::Key;
use nalgebra::{DMatrix, DVector};

use super::inputs::RobotStream;
use super::EstimatorError;
use super::{pose, Outcome, RobotEstimator};
use crate::team::message::DetectionFactor;
use fg_solvers::Covariances;

/// The validation gate `γ` for gate probability `p_g` on a `dim`-dimensional measurement: the
/// χ² quantile with `dim` degrees of freedom (range and bearing: 2); none for `p_g = 1`.
pub(super) fn gate(p_g: f64, dim: usize) -> f64 {
    if p_g < 1.0 {
        chi2_quantile(p_g, dim as f64)
    } else {
        f64::INFINITY
    }
}

/// The team mates predicted in view of one scan: their predicted measurements and
/// innovation covariances, and their robot ids.
struct Predicted {
    targets: Vec<Target>,
    ids: Vec<usize>,
}

impl RobotEstimator {
    /// Associates the own scan of keyframe `u`; adds its detection factors. Returns whether
    /// any was added.
    pub(super) fn associate(
        &mut self,
        u: usize,
        k: usize,
        own: &RobotStream,
        marginals: &mut Covariances,
    ) -> Result<bool, EstimatorError> {
        let dets = &own.detections[u];
        let Predicted { mut targets, ids } = self.predict(u, k, marginals)?;
        let mates = targets.len();
        if mates == 0 {
            self.track
                .counts
                .add(Outcome::DetectionRejectedNoTargetInView, dets.len());
            self.take_clutter(u, own, &vec![None; dets.len()], 0, &[]);
            return Ok(false);
        }
        let tracked = self.clutter_targets(u, &mut targets);
        let truth: Vec<Option<usize>> = dets
            .iter()
            .map(|d| d.truth.and_then(|t| ids.iter().position(|&j| j == t)))
            .collect();
        let mut scan = self.scan(own, u, targets, truth.clone());
        let assoc = match self.associator.associate(&scan) {
            Ok(x) => x,
            Err(e) => {
                self.track
                    .counts
                    .add(Outcome::DetectionRejectedAssociationFailed, dets.len());
                tracing::warn!(robot = self.id, keyframe = u, error = %e, "association failed");
                return Ok(false);
            }
        };
        // The clutter tracks' columns leave the association: what they took is clutter.
        let full = decisions(&assoc);
        let assoc = team_mates_only(assoc, mates);
        scan.targets.truncate(mates);
        self.count_decisions(u, &scan, &assoc, mates, &full);
        self.take_clutter(u, own, &full, mates, &tracked);
        self.track.identity.add(&identity_metrics(&assoc, &truth));
        let a = &self.assoc;
        let weighted = factor_weights(&scan, &assoc, a.weight_rule, a.min_weight);
        self.add_weighted(u, &ids, weighted)
    }

    /// Prediction: every team mate available at `k` with an estimate at `u`, its predicted
    /// body-frame measurement `ẑ` and innovation covariance `S = H P Hᵀ + R`, kept when it is
    /// within the field of view and range by the margin of `fov_margin_sigmas` σ.
    fn predict(
        &self,
        u: usize,
        k: usize,
        marginals: &mut Covariances,
    ) -> Result<Predicted, EstimatorError> {
        let (me, margin) = (self.id, self.assoc.fov_margin_sigmas);
        let mut out = Predicted {
            targets: Vec::new(),
            ids: Vec::new(),
        };
        let ki = pose(me, u);
        let candidates: Vec<usize> = (0..self.n)
            .filter(|&j| j != me && self.available(j, k) && self.estimate(j, u).is_some())
            .collect();
        // One joint covariance of the observer and every candidate (one multi-column solve).
        let keys: Vec<Key> = std::iter::once(ki)
            .chain(candidates.iter().map(|&j| pose(j, u)))
            .collect();
        let joint = self.smoother.joint_covariance(marginals, &keys).ok();
        for (c, &j) in candidates.iter().enumerate() {
            let kj = pose(j, u);
            let (Some(xi), Some(xj)) = (self.estimate(me, u), self.estimate(j, u)) else {
                continue;
            };
            let p = match &joint {
                Some(m) => {
                    let dim = m.nrows() / keys.len();
                    let idx: Vec<usize> = (0..dim).chain((c + 1) * dim..(c + 2) * dim).collect();
                    DMatrix::from_fn(2 * dim, 2 * dim, |a, b| m[(idx[a], idx[b])])
                }
                None => match self.smoother.joint_covariance(marginals, &[ki, kj]) {
                    Ok(m) => m,
                    Err(_) => continue,
                },
            };
            let p = self.planar(p, 2);
            let probe = self.front.body_probe(ki, kj)?;
            let d = probe.dim();
            let mut r = vec![0.0; d];
            let mut jac = vec![0.0; d * 6];
            // The planar prediction, on the poses as Pose2.
            let mut planar = fg_core::Values::new();
            planar.set(ki, xi);
            planar.set(kj, xj);
            if probe.evaluate(&planar, &mut r, Some(&mut jac)).is_err() {
                continue;
            }
            let h = DMatrix::from_column_slice(d, 6, &jac);
            let noise_cov = probe
                .noise()
                .information_matrix()
                .try_inverse()
                .unwrap_or_else(|| DMatrix::identity(d, d));
            let s = &h * &p * h.transpose() + noise_cov;
            // The bearing is the last component.
            let sd = s[(d - 1, d - 1)].max(0.0).sqrt();
            let dist = (xj.t - xi.t).norm();
            if r[d - 1].abs() > self.half_fov + margin * sd
                || dist > self.detection_range + margin * sd * dist.max(1.0)
            {
                continue;
            }
            out.targets.push(Target {
                id: None,
                zhat: DVector::from_vec(r),
                s,
            });
            out.ids.push(j);
        }
        Ok(out)
    }

    /// The scan: the detections of keyframe `u` (range and bearing when detections carry
    /// ranges, else the bearing) against the predicted targets, gated at the χ² quantile.
    fn scan(
        &self,
        own: &RobotStream,
        u: usize,
        targets: Vec<Target>,
        truth: Vec<Option<usize>>,
    ) -> Scan {
        let a = &self.assoc;
        let ranged = self.front.detection_range;
        let d = if ranged { 2 } else { 1 };
        Scan {
            d,
            targets,
            detections: own.detections[u]
                .iter()
                .map(|d| {
                    if ranged {
                        DVector::from_vec(vec![d.range.unwrap_or(0.0), d.bearing])
                    } else {
                        DVector::from_element(1, d.bearing)
                    }
                })
                .collect(),
            p_d: a.p_d,
            p_g: a.p_g,
            gate: gate(a.p_g, d),
            clutter_density: a.clutter_density,
            space: if ranged {
                Space::RangeBearing
            } else {
                Space::Bearing
            },
            truth: Some(truth),
        }
    }

    /// The confirmed clutter tracks in view of keyframe `u`, appended to `targets` after the
    /// team mates; returns their track indices.
    fn clutter_targets(&mut self, u: usize, targets: &mut Vec<Target>) -> Vec<usize> {
        let (half_fov, range) = (self.half_fov, self.detection_range);
        match self.estimate(self.id, u) {
            Some(x) if self.clutter.enabled() => {
                let in_view = |z: &nalgebra::Vector2<f64>| z[1].abs() <= half_fov && z[0] <= range;
                let (t, tracked) = self.clutter.targets(u, &x, in_view);
                targets.extend(t);
                tracked
            }
            _ => Vec::new(),
        }
    }

    /// The detections of keyframe `u` into the clutter tracks: `decided[j]` is the
    /// association's target of detection `j` (the `mates_n` team mates, then the clutter
    /// tracks `tracked`).
    fn take_clutter(
        &mut self,
        u: usize,
        own: &RobotStream,
        decided: &[Option<usize>],
        mates_n: usize,
        tracked: &[usize],
    ) {
        if !self.clutter.enabled() {
            return;
        }
        let Some(x) = self.estimate(self.id, u) else {
            return;
        };
        let mates: Vec<nalgebra::Vector2<f64>> = (0..self.n)
            .filter(|&j| j != self.id)
            .filter_map(|j| self.estimate(j, u).map(|e| e.t))
            .collect();
        // Hits of existing tracks first: a new track may displace the oldest.
        for hits in [true, false] {
            for (d, det) in decided.iter().zip(&own.detections[u]) {
                let Some(range) = det.range else { continue };
                let track = match *d {
                    Some(t) if t >= mates_n => tracked.get(t - mates_n).copied(),
                    _ => None,
                };
                if track.is_some() == hits {
                    let z = nalgebra::Vector2::new(range, det.bearing);
                    self.clutter.take(u, &x, &z, track, &mates);
                }
            }
        }
    }

    /// Counts each detection's outcome (validated, gated out, rejected as clutter, taken by a
    /// clutter track); `full` are the decisions with the clutter tracks' columns.
    fn count_decisions(
        &mut self,
        u: usize,
        scan: &Scan,
        assoc: &Association,
        targets: usize,
        full: &[Option<usize>],
    ) {
        let hyp = Hypotheses::new(scan);
        let decided = decisions(assoc);
        for (jd, d) in decided.iter().enumerate() {
            let gated = (0..targets).any(|t| hyp.gated(jd, t));
            let why = match (d, gated) {
                (Some(_), _) => Outcome::DetectionValidated,
                (None, _) if full[jd].is_some_and(|t| t >= targets) => {
                    Outcome::DetectionRejectedClutterTrack
                }
                (None, false) => Outcome::DetectionGatedOut,
                (None, true) => Outcome::DetectionRejectedAsClutter,
            };
            self.track.counts.add(why, 1);
        }
        let validated = decided.iter().filter(|d| d.is_some()).count();
        if let Some(v) = self.track.detections_validated.get_mut(u) {
            *v = validated;
        }
    }

    /// Weighting: one detection factor per weighted pairing, its information scaled by the
    /// association weight; world-frame kinds take the bearing plus the observer's heading.
    fn add_weighted(
        &mut self,
        u: usize,
        ids: &[usize],
        weighted: Vec<WeightedMeasurement>,
    ) -> Result<bool, EstimatorError> {
        let me = self.id;
        let ranged = self.front.detection_range;
        let heading = self.estimate(me, u).map_or(0.0, |x| x.theta);
        let mut added = false;
        for w in weighted {
            let target = ids[w.target];
            let (range, body) = if ranged {
                (Some(w.z[0]), w.z[1])
            } else {
                (None, w.z[0])
            };
            let bearing = if self.front.detection_world {
                fg_core::manifold::wrap_angle(heading + body)
            } else {
                body
            };
            let f = self
                .front
                .detection(pose(me, u), pose(target, u), bearing, range, w.weight)?;
            self.smoother
                .insert(u, Vec::new(), vec![f])
                .map_err(|e| EstimatorError::Smoother {
                    robot: me,
                    error: e.into(),
                })?;
            self.track.counts.add(Outcome::DetectionFactorsAdded, 1);
            self.logged.push(DetectionFactor {
                step: u as u32,
                target: target as u16,
                bearing,
                range,
                weight: w.weight,
            });
            added = true;
        }
        Ok(added)
    }
}

/// The association without its columns after the first `mates` (the clutter tracks').
fn team_mates_only(mut a: Association, mates: usize) -> Association {
    for row in &mut a.beta {
        row.truncate(mates);
    }
    a.beta0.truncate(mates);
    if let Some(assignment) = &mut a.assignment {
        assignment.truncate(mates);
    }
    a
}

#[cfg(test)]
mod tests {
    #[test]
    fn the_gate_has_the_measurements_dimension() {
        // χ² quantiles at 0.99: 6.635 (1 dof, a bearing), 9.210 (2 dof, range and bearing).
        assert!((super::gate(0.99, 1) - 6.635).abs() < 1e-3);
        assert!((super::gate(0.99, 2) - 9.210).abs() < 1e-3);
        assert!(super::gate(1.0, 2).is_infinite());
    }
}
