//! The estimator's side of the team messages: its own message `M_i(k)` before each keyframe,
//! and what a team mate's message `M_j(s)` adds to the window.

use fg_core::manifold::se2::adjoint2;
use fg_core::Pose2;

use super::inputs::RobotStream;
use super::EstimatorError;
use super::{pose, Outcome, RobotEstimator, Sensed, Why, RECEIVED_DETECTION, RECEIVED_UWB};
use crate::team::message::{
    symmetric, upper, Header, OdometryIncrement, PoseEstimate, RangeMeasurement, Recall, Slot,
    TeamMessage, SCHEMA,
};

impl RobotEstimator {
    /// The own message at keyframe `k`, sent before the update at `k`: slot `k` (odometry into
    /// `k`, ranges at `k` to higher ids, the detection factors associated at `k − 1`) and the
    /// older slots some team mate has not acknowledged, back to the window's oldest keyframe.
    /// Call once per keyframe, also when the message will not go out.
    pub fn outbox(&mut self, k: usize, own: &RobotStream) -> TeamMessage {
        let me = self.id;
        let odometry = own.odometry[k].as_ref().map(|o| OdometryIncrement {
            z: [o.z.t.x, o.z.t.y, o.z.theta],
            cov: upper(&o.cov),
            steps: o.steps as u32,
            explicit: o.explicit,
        });
        let ranges = own.ranges[k]
            .iter()
            .filter(|r| r.a == me)
            .map(|r| RangeMeasurement {
                to: r.b as u16,
                range: r.range,
            })
            .collect();
        self.history.push_back(Slot {
            step: k as u32,
            odometry,
            ranges,
            detections: std::mem::take(&mut self.logged),
        });
        let horizon = self.first_kept(k);
        while self
            .history
            .front()
            .is_some_and(|s| (s.step as usize) < horizon)
        {
            self.history.pop_front();
        }
        // The oldest slot a team mate may still need.
        let from = (0..self.n)
            .filter(|&i| i != me)
            .map(|i| self.acked_by[i].map_or(0, |a| a + 1))
            .min()
            .unwrap_or(k)
            .max(horizon);
        let has_estimate = k > 0 && !self.relocalizing && !self.track.estimate.is_empty();
        let estimate = has_estimate.then(|| {
            let (x, p) = self.broadcast_estimate();
            PoseEstimate {
                step: k as u32 - 1,
                pose: [x.t.x, x.t.y, x.theta],
                cov: upper(&p),
            }
        });
        TeamMessage {
            header: Header {
                schema: SCHEMA,
                team: self.team.clone(),
                robot: me as u16,
                step: k as u32,
                stamp: own.times[k],
                sent_unix_ns: crate::team::message::unix_ns(),
            },
            detection_kind: self.detection_kind.clone(),
            acks: self.received.iter().map(|r| r.map(|s| s as u32)).collect(),
            slots: self
                .history
                .iter()
                .filter(|s| s.step as usize >= from)
                .cloned()
                .collect(),
            estimate,
            odometry_scale: self.track.odometry_scale,
            rejoining: self.relocalizing,
            recall: (0..self.n)
                .filter(|&j| self.asks_recall[j])
                .filter_map(|j| {
                    self.last_broadcast[j].clone().map(|estimate| Recall {
                        robot: j as u16,
                        estimate,
                    })
                })
                .collect(),
        }
    }

    /// Starts over at keyframe `k0` without state (a restarted node): the team mates'
    /// chains rejoin from their messages, and the own pose comes back from a team mate's
    /// recall of the own last estimate, predicted to the current keyframe by the own
    /// odometry. The own measurements before `k0` are counted as `rejected.node_down`.
    pub fn restart(&mut self, k0: usize, own: &RobotStream) -> Result<(), EstimatorError> {
        self.static_variables()?;
        self.relocalizing = true;
        self.chain.iter_mut().for_each(|c| *c = None);
        for u in 0..k0.min(own.keyframes()) {
            self.reject_own(u, own, Why::NodeDown);
        }
        Ok(())
    }

    /// Counts the own measurements of keyframe `u` as `<sensor>.rejected.<why>`.
    fn reject_own(&mut self, u: usize, own: &RobotStream, why: Why) {
        let c = &mut self.track.counts;
        if let Some(o) = &own.odometry[u] {
            c.add(Outcome::rejected(Sensed::Odometry, why), o.steps);
        }
        c.add(Outcome::rejected(Sensed::Uwb, why), own.ranges[u].len());
        c.add(
            Outcome::rejected(Sensed::Detection, why),
            own.detections[u].len(),
        );
        c.add(
            Outcome::rejected(Sensed::Landmark, why),
            own.landmark_observations[u].len(),
        );
        self.track.detections_total.push(own.detections[u].len());
        self.track.detections_validated.push(0);
    }

    /// While relocalising: takes the messages and, once a team mate recalls the own pose,
    /// puts it back at keyframe `k` (returns true); else counts the own keyframe as rejected.
    pub(super) fn relocalize(
        &mut self,
        k: usize,
        own: &RobotStream,
        delivered: &[TeamMessage],
    ) -> Result<bool, EstimatorError> {
        let me = self.id;
        for m in delivered {
            self.receive(m, k)?;
        }
        let recall = delivered
            .iter()
            .flat_map(|m| m.recall.iter())
            .filter(|r| r.robot as usize == me && (r.estimate.step as usize) < k)
            .map(|r| &r.estimate)
            .max_by_key(|e| e.step);
        let Some(e) = recall.cloned() else {
            self.reject_own(k, own, Why::Relocalizing);
            return Ok(false);
        };
        // The recalled pose predicted through the own odometry to k (what the robot's
        // driver integrated while the estimator was down).
        let mut x = Pose2::new(e.pose[0], e.pose[1], e.pose[2]);
        let mut p = symmetric(&e.cov);
        for u in e.step as usize + 1..=k {
            if let Some(o) = &own.odometry[u] {
                let z = self.scaled(me, &o.z);
                let ad = adjoint2(&z.inverse());
                x = x.compose(&z);
                p = ad * p * ad.transpose() + o.cov;
            }
        }
        let f = self.front.prior(pose(me, k), &x, Some(&p))?;
        self.insert_pose(k, pose(me, k), x, vec![f]);
        self.own_cov = p;
        self.chain[me] = Some(k);
        self.relocalizing = false;
        self.track.first_keyframe = k;
        self.track.counts.add(Outcome::EstimatorRelocalized, 1);
        if let Some(o) = &own.odometry[k] {
            self.track.counts.add(Outcome::OdometryUsed, o.steps);
        }
        Ok(true)
    }

    /// What the message `M_j(s)` adds at keyframe `k`: `j`'s chain extended with its odometry
    /// up to `s` (or, when the chain left the window or a slot is missing, a rejoin prior
    /// from `j`'s own estimate predicted to `s`), its ranges up to `s` and the detection
    /// factors it associated before `s`.
    pub(super) fn receive(&mut self, m: &TeamMessage, k: usize) -> Result<(), EstimatorError> {
        let (j, s) = (m.sender(), m.step());
        self.track.counts.add(Outcome::MessageUsed, 1);
        if let Some(e) = &m.estimate {
            self.last_broadcast[j] = Some(e.clone());
        }
        self.asks_recall[j] = m.rejoining;
        if let Some(a) = m.acks[self.id] {
            let a = a as usize;
            self.acked_by[j] = Some(self.acked_by[j].map_or(a, |b| b.max(a)));
        }
        self.received[j] = Some(self.received[j].map_or(s, |r| r.max(s)));
        let first = self.first_kept(k);
        if s < first {
            return Ok(());
        }
        let extend = match self.chain[j] {
            Some(h) if h >= first && self.has(pose(j, h)) => {
                let complete = (h + 1..=s).all(|u| m.slot(u).is_some());
                if !complete {
                    self.track.counts.add(Outcome::ReceivedGap, 1);
                }
                complete.then_some(h)
            }
            _ => None,
        };
        match extend {
            Some(h) => {
                for u in h + 1..=s {
                    if let Some(odo) = m.slot(u).and_then(|x| x.odometry.as_ref()) {
                        let odo = odometry(odo);
                        self.extend_chain(j, u, &odo)?;
                        self.track.counts.add(Outcome::ReceivedOdometryUsed, 1);
                    }
                }
                if s > h {
                    self.chain[j] = Some(s);
                }
            }
            None => {
                // Rejoin: a prior from the sender's own estimate at s − 1, predicted by its
                // odometry to s.
                let Some(e) = &m.estimate else {
                    return Ok(());
                };
                let x_prev = Pose2::new(e.pose[0], e.pose[1], e.pose[2]);
                let p_prev = symmetric(&e.cov);
                let (x, p) = match m.slot(s).and_then(|x| x.odometry.as_ref()) {
                    None => (x_prev, p_prev),
                    Some(odo) => {
                        let odo = odometry(odo);
                        // Through the scale estimate when the odometry is self-calibrated.
                        let z = self.scaled(j, &odo.z);
                        let ad = adjoint2(&z.inverse());
                        (x_prev.compose(&z), ad * p_prev * ad.transpose() + odo.cov)
                    }
                };
                let f = self.front.prior(pose(j, s), &x, Some(&p))?;
                self.insert_pose(s, pose(j, s), x, vec![f]);
                self.chain[j] = Some(s);
                self.track.counts.add(Outcome::ReceivedRejoin, 1);
            }
        }
        // Ranges j measured to robots other than us, then the detections j associated.
        let from = self.range_watermark[j].map_or(0, |w| w + 1);
        let det_from = self.det_watermark[j];
        for slot in m.slots.iter().filter(|x| x.step as usize >= from) {
            let u = slot.step as usize;
            let me = self.id;
            for r in slot.ranges.iter().filter(|r| r.to as usize != me) {
                if u < first {
                    self.track.counts.add(RECEIVED_UWB.late, 1);
                    continue;
                }
                let b = r.to as usize;
                let f = self.front.uwb(pose(j, u), pose(b, u), r.range)?;
                self.add_or_wait(u, vec![pose(j, u), pose(b, u)], f, RECEIVED_UWB)?;
            }
        }
        self.range_watermark[j] = Some(s);
        for slot in m.slots.iter().filter(|x| x.step as usize > det_from) {
            for d in &slot.detections {
                let (step, target) = (d.step as usize, d.target as usize);
                if step < first {
                    self.track.counts.add(RECEIVED_DETECTION.late, 1);
                    continue;
                }
                let keys = vec![pose(j, step), pose(target, step)];
                let f = self
                    .front
                    .detection(keys[0], keys[1], d.bearing, d.range, d.weight)?;
                self.add_or_wait(step, keys, f, RECEIVED_DETECTION)?;
            }
        }
        self.det_watermark[j] = self.det_watermark[j].max(s);
        Ok(())
    }
}

fn odometry(o: &OdometryIncrement) -> super::inputs::Odometry {
    super::inputs::Odometry {
        z: Pose2::new(o.z[0], o.z[1], o.z[2]),
        cov: symmetric(&o.cov),
        steps: o.steps as usize,
        explicit: o.explicit,
    }
}
