//! From association probabilities to factor weights (NOTES.md item 4: the paper's eqs. 38-39
//! normalise over the "not detected" event too, and a β-weighted sum of unit vectors is not a
//! unit vector). Two rules:
//!
//! - `per_detection`: one factor per validated pair `(j, t)`, measurement `z_j`, weight `β_jt`;
//! - `combined`: one factor per target, measurement the mean of its validated detections with
//!   weights `β_jt / Σ_j β_jt` (on the measurement's manifold: circular mean for bearings (the
//!   bearing of range-bearing pairs; their range arithmetic), the renormalised sum for unit directions), weight `1 − β_0t`, the probability that the target
//!   was detected at all (PDA-style). For `none`, whose rows do not sum to one, `min(1, Σ_j β_jt)`.
//!
//! Pairs with a weight at or below `min_weight` are dropped (and counted by the caller).

use nalgebra::DVector;
use serde::{Deserialize, Serialize};

use crate::problem::{Scan, Space};
use crate::Association;

#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum WeightRule {
    #[default]
    Combined,
    PerDetection,
}

/// A measurement to put in the graph, with its weight.
#[derive(Clone, Debug, PartialEq)]
pub struct WeightedMeasurement {
    pub target: usize,
    /// The detections it comes from, with their `β`.
    pub detections: Vec<(usize, f64)>,
    pub z: DVector<f64>,
    pub weight: f64,
}

fn circular(scan: &Scan, parts: &[(usize, f64)], i: usize) -> f64 {
    let (s, c) = parts.iter().fold((0.0, 0.0), |(s, c), &(j, b)| {
        (
            s + b * scan.detections[j][i].sin(),
            c + b * scan.detections[j][i].cos(),
        )
    });
    s.atan2(c)
}

fn mean(scan: &Scan, parts: &[(usize, f64)]) -> DVector<f64> {
    let total: f64 = parts.iter().map(|p| p.1).sum();
    let d = scan.d;
    match scan.space {
        Space::RangeBearing => DVector::from_vec(vec![
            parts
                .iter()
                .map(|&(j, b)| scan.detections[j][0] * b / total)
                .sum(),
            circular(scan, parts, 1),
        ]),
        Space::Euclidean => parts.iter().fold(DVector::zeros(d), |acc, &(j, b)| {
            acc + &scan.detections[j] * (b / total)
        }),
        Space::Bearing => DVector::from_fn(d, |i, _| circular(scan, parts, i)),
        Space::Direction => {
            let v = parts.iter().fold(DVector::zeros(d), |acc, &(j, b)| {
                acc + &scan.detections[j] * b
            });
            let n = v.norm();
            if n > 0.0 {
                v / n
            } else {
                scan.detections[parts[0].0].clone()
            }
        }
    }
}

/// The weighted measurements of one associated scan.
pub fn factor_weights(
    scan: &Scan,
    a: &Association,
    rule: WeightRule,
    min_weight: f64,
) -> Vec<WeightedMeasurement> {
    let mut out = Vec::new();
    for t in 0..scan.targets.len() {
        let parts: Vec<(usize, f64)> = (0..scan.detections.len())
            .filter(|&j| a.beta[j][t] > 0.0)
            .map(|j| (j, a.beta[j][t]))
            .collect();
        match rule {
            WeightRule::PerDetection => {
                for &(j, b) in &parts {
                    if b > min_weight {
                        out.push(WeightedMeasurement {
                            target: t,
                            detections: vec![(j, b)],
                            z: scan.detections[j].clone(),
                            weight: b.min(1.0),
                        });
                    }
                }
            }
            WeightRule::Combined => {
                if parts.is_empty() {
                    continue;
                }
                let sum: f64 = parts.iter().map(|p| p.1).sum();
                let weight = if sum > 1.0 + 1e-9 {
                    1.0
                } else {
                    (1.0 - a.beta0[t]).clamp(0.0, 1.0).min(sum.max(0.0) + 1e-12)
                };
                if weight > min_weight {
                    out.push(WeightedMeasurement {
                        target: t,
                        z: mean(scan, &parts),
                        detections: parts,
                        weight: weight.min(1.0),
                    });
                }
            }
        }
    }
    out
}
