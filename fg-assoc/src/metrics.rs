//! Identity metrics against ground truth. Each detection is decided by the largest of its
//! target probabilities and its clutter probability `1 − Σ_t β_jt` (for `none`, any target with
//! `β_jt = 1` is a decision). Against the true identity:
//! `correct` (the true target), `wrong_target` (another target), `clutter_accepted` (clutter
//! given to a target), `missed` (a true detection decided clutter or ungated),
//! `clutter_rejected`. Precision = correct / validated, recall = correct / true detections.

use serde::Serialize;

use crate::Association;

#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, serde::Deserialize)]
pub struct IdentityMetrics {
    pub detections: usize,
    pub correct: usize,
    pub wrong_target: usize,
    pub clutter_accepted: usize,
    pub missed: usize,
    pub clutter_rejected: usize,
}

impl IdentityMetrics {
    /// Validated detections (given to a target).
    pub fn validated(&self) -> usize {
        self.correct + self.wrong_target + self.clutter_accepted
    }

    pub fn precision(&self) -> f64 {
        if self.validated() == 0 {
            f64::NAN
        } else {
            self.correct as f64 / self.validated() as f64
        }
    }

    pub fn recall(&self) -> f64 {
        let truths = self.correct + self.wrong_target + self.missed;
        if truths == 0 {
            f64::NAN
        } else {
            self.correct as f64 / truths as f64
        }
    }

    pub fn add(&mut self, o: &IdentityMetrics) {
        self.detections += o.detections;
        self.correct += o.correct;
        self.wrong_target += o.wrong_target;
        self.clutter_accepted += o.clutter_accepted;
        self.missed += o.missed;
        self.clutter_rejected += o.clutter_rejected;
    }
}

/// The target each detection is given to (`None`: clutter).
pub fn decisions(a: &Association) -> Vec<Option<usize>> {
    a.beta
        .iter()
        .map(|row| {
            let (best, b) = row
                .iter()
                .enumerate()
                .fold(
                    (None, 0.0),
                    |(bi, bb), (t, &v)| if v > bb { (Some(t), v) } else { (bi, bb) },
                );
            let clutter = 1.0 - row.iter().sum::<f64>();
            if b > clutter || (b >= 1.0) {
                best
            } else {
                None
            }
        })
        .collect()
}

/// Metrics of one scan against its truth (per detection, the true target or `None`).
pub fn identity_metrics(a: &Association, truth: &[Option<usize>]) -> IdentityMetrics {
    let mut m = IdentityMetrics {
        detections: truth.len(),
        ..Default::default()
    };
    for (d, t) in decisions(a).into_iter().zip(truth) {
        match (d, t) {
            (Some(d), Some(t)) if d == *t => m.correct += 1,
            (Some(_), Some(_)) => m.wrong_target += 1,
            (Some(_), None) => m.clutter_accepted += 1,
            (None, Some(_)) => m.missed += 1,
            (None, None) => m.clutter_rejected += 1,
        }
    }
    m
}
