//! Joint probabilistic data association (Bar-Shalom and Fortmann; the paper's eqs. 31-37),
//! parametric, per cluster.
//!
//! A joint event assigns each target one of its gated detections or "missed", each detection
//! to at most one target. Its weight is `Π_{j→t} P_D N(ν_jt; 0, S_t)/λ · Π_{t missed}
//! (1 − P_D P_G)` (unassigned detections are clutter, factor 1). `β_jt` is the total weight
//! of the events with `j → t` over the total, `β_0t` that of the events where `t` is missed.
//!
//! Exact: rather than enumerating events, a forward-backward recursion over the detections with
//! the set of already-assigned targets as state (`O(m 2ⁿ n)` for `n` targets and `m`
//! detections in a cluster) sums them all. Each detection's options are scaled by their
//! largest log score and every state vector is renormalised, so neither tiny clutter
//! densities nor distant detections underflow; the scale factors cancel in every `β`.
//! Above `max_exact_targets` targets, Murty's `k` best events give an approximate JPDA, and
//! the result reports a lower bound on the probability mass those events cover.

use fg_core::Schema;
use serde::{Deserialize, Serialize};

use crate::assignment::{murty, FORBIDDEN};
use crate::gating::{clusters, Hypotheses};
use crate::{AssocError, Association};

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, Schema)]
#[serde(default, deny_unknown_fields)]
pub struct JpdaSettings {
    /// Clusters with more targets use Murty's k-best approximation (exact cost grows as
    /// `2ⁿ`: 0.13 ms at 8 targets and 16 detections, 1.8 ms at 10 and 20); at most 20
    /// (`MAX_EXACT_TARGETS`).
    pub max_exact_targets: usize,
    /// Joint events kept by the approximation, 1 to 10000 (`MAX_K_BEST`).
    pub k_best: usize,
}

impl Default for JpdaSettings {
    fn default() -> Self {
        Self {
            max_exact_targets: 8,
            k_best: 50,
        }
    }
}

/// The largest `max_exact_targets`: the exact sum visits `2ⁿ` target sets per detection.
pub const MAX_EXACT_TARGETS: usize = 20;
/// The largest `k_best`: each event keeps its matching and duals (`3(m + n)` numbers).
pub const MAX_K_BEST: usize = 10_000;
/// The exact sum's tables hold `(m + 1) 2ⁿ` numbers each (two tables): a cluster above this
/// many states (64 MiB) uses the k-best approximation whatever `max_exact_targets` says.
pub const MAX_EXACT_STATES: usize = 1 << 22;

/// Whether a cluster of `n` targets and `m` detections is summed exactly.
fn exact_fits(n: usize, m: usize, settings: &JpdaSettings) -> bool {
    n <= settings.max_exact_targets.min(MAX_EXACT_TARGETS)
        && (m + 1).saturating_mul(1 << n) <= MAX_EXACT_STATES
}

/// JPDA over the clusters of `h`.
pub fn jpda(h: &Hypotheses, settings: &JpdaSettings) -> Result<Association, AssocError> {
    let mut a = Association::empty(h.n_detections, h.n_targets);
    let mut covered: f64 = 1.0;
    let cl = clusters(h);
    a.clusters = cl.len();
    for (targets, dets) in &cl {
        if exact_fits(targets.len(), dets.len(), settings) {
            exact_cluster(h, targets, dets, &mut a)?;
        } else {
            covered = covered.min(approximate_cluster(
                h,
                targets,
                dets,
                settings.k_best.min(MAX_K_BEST),
                &mut a,
            )?);
        }
    }
    if covered < 1.0 {
        a.covered_mass = Some(covered);
    }
    Ok(a)
}

fn exact_cluster(
    h: &Hypotheses,
    targets: &[usize],
    dets: &[usize],
    a: &mut Association,
) -> Result<(), AssocError> {
    let n = targets.len();
    let m = dets.len();
    let states = 1usize << n;
    let miss = h.log_miss.exp();
    // Scaled option weights: w[j][i] for target i of the cluster, c[j] for clutter.
    let mut w = vec![vec![0.0; n]; m];
    let mut c = vec![0.0; m];
    for (jj, &j) in dets.iter().enumerate() {
        let mx = targets
            .iter()
            .filter_map(|&t| h.log_score[j][t])
            .fold(0.0f64, f64::max);
        c[jj] = (-mx).exp();
        for (i, &t) in targets.iter().enumerate() {
            w[jj][i] = h.log_score[j][t].map(|s| (s - mx).exp()).unwrap_or(0.0);
        }
    }
    let normalise = |v: &mut [f64]| {
        let mx = v.iter().fold(0.0f64, |a, &b| a.max(b));
        if mx > 0.0 {
            v.iter_mut().for_each(|x| *x /= mx);
        }
    };
    // Forward: f[j][S] = weight of assigning detections < j using exactly the targets S.
    let mut f = vec![vec![0.0; states]; m + 1];
    f[0][0] = 1.0;
    for jj in 0..m {
        let (prev, next) = f.split_at_mut(jj + 1);
        let (prev, next) = (&prev[jj], &mut next[0]);
        for s in 0..states {
            let mut v = prev[s] * c[jj];
            let mut bits = s;
            while bits != 0 {
                let i = bits.trailing_zeros() as usize;
                bits &= bits - 1;
                if w[jj][i] > 0.0 {
                    v += prev[s & !(1 << i)] * w[jj][i];
                }
            }
            next[s] = v;
        }
        normalise(next);
    }
    // Terminal factor: Π over unassigned targets of the miss weight.
    let miss_factor: Vec<f64> = (0..states)
        .map(|s| miss.powi((n - (s as u32).count_ones() as usize) as i32))
        .collect();
    // Backward: b[j][S] = weight of completing detections >= j from the used set S.
    let mut b = vec![vec![0.0; states]; m + 1];
    b[m].copy_from_slice(&miss_factor);
    normalise(&mut b[m]);
    for jj in (0..m).rev() {
        let (cur, after) = b.split_at_mut(jj + 1);
        let (cur, after) = (&mut cur[jj], &after[0]);
        for s in 0..states {
            let mut v = after[s] * c[jj];
            for i in 0..n {
                if s & (1 << i) == 0 && w[jj][i] > 0.0 {
                    v += after[s | (1 << i)] * w[jj][i];
                }
            }
            cur[s] = v;
        }
        normalise(cur);
    }
    if b[0][0] <= 0.0 {
        return Err(AssocError::Infeasible {
            targets: targets.to_vec(),
        });
    }
    // β per detection: its options' shares of the total (the scales cancel within a row).
    for (jj, &j) in dets.iter().enumerate() {
        let mut num = vec![0.0; n];
        let mut clutter = 0.0;
        for s in 0..states {
            let fs = f[jj][s];
            if fs == 0.0 {
                continue;
            }
            clutter += fs * c[jj] * b[jj + 1][s];
            for i in 0..n {
                if s & (1 << i) == 0 && w[jj][i] > 0.0 {
                    num[i] += fs * w[jj][i] * b[jj + 1][s | (1 << i)];
                }
            }
        }
        let z = clutter + num.iter().sum::<f64>();
        for (i, &t) in targets.iter().enumerate() {
            a.beta[j][t] = num[i] / z;
        }
    }
    // β₀: the share of final sets without the target.
    let total: f64 = (0..states).map(|s| f[m][s] * miss_factor[s]).sum();
    for (i, &t) in targets.iter().enumerate() {
        let missed: f64 = (0..states)
            .filter(|s| s & (1 << i) == 0)
            .map(|s| f[m][s] * miss_factor[s])
            .sum();
        a.beta0[t] = missed / total;
    }
    Ok(())
}

/// Murty's k best joint events of a cluster; returns a lower bound on the covered mass.
fn approximate_cluster(
    h: &Hypotheses,
    targets: &[usize],
    dets: &[usize],
    k: usize,
    a: &mut Association,
) -> Result<f64, AssocError> {
    let (n, m) = (targets.len(), dets.len());
    let cols = m + n;
    let mut cost = vec![FORBIDDEN; n * cols];
    for (i, &t) in targets.iter().enumerate() {
        for (jj, &j) in dets.iter().enumerate() {
            if let Some(s) = h.log_score[j][t] {
                cost[i * cols + jj] = -s;
            }
        }
        if h.log_miss.is_finite() {
            cost[i * cols + m + i] = -h.log_miss;
        }
    }
    let events = murty(&cost, n, cols, k);
    if events.is_empty() {
        return Err(AssocError::Infeasible {
            targets: targets.to_vec(),
        });
    }
    let best = events[0].1;
    let weights: Vec<f64> = events.iter().map(|(_, c)| (best - c).exp()).collect();
    let z: f64 = weights.iter().sum();
    for ((assign, _), wt) in events.iter().zip(&weights) {
        for (i, &col) in assign.iter().enumerate() {
            if col < m {
                a.beta[dets[col]][targets[i]] += wt / z;
            } else {
                a.beta0[targets[i]] += wt / z;
            }
        }
    }
    // Upper bound of the total, ignoring exclusivity: Π_t (miss + Σ_j w_jt), relative to the best.
    let mut log_upper = 0.0;
    for &t in targets {
        let mut terms: Vec<f64> = dets.iter().filter_map(|&j| h.log_score[j][t]).collect();
        if h.log_miss.is_finite() {
            terms.push(h.log_miss);
        }
        let mx = terms.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
        log_upper += mx + terms.iter().map(|x| (x - mx).exp()).sum::<f64>().ln();
    }
    Ok((z.ln() - best - log_upper).exp().min(1.0))
}
