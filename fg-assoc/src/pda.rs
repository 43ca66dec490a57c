//! Probabilistic data association, each target on its own: `β_jt ∝ P_D N(ν_jt; 0, S_t)/λ` over
//! its gated detections and `β_0t ∝ 1 − P_D P_G`, normalised per target (log-sum-exp).

use crate::gating::Hypotheses;
use crate::Association;

pub fn pda(h: &Hypotheses) -> Association {
    let mut a = Association::empty(h.n_detections, h.n_targets);
    for t in 0..h.n_targets {
        let scores: Vec<(usize, f64)> = (0..h.n_detections)
            .filter_map(|j| h.log_score[j][t].map(|s| (j, s)))
            .collect();
        let mx = scores.iter().map(|x| x.1).fold(h.log_miss, f64::max);
        let miss = (h.log_miss - mx).exp();
        let z = miss + scores.iter().map(|(_, s)| (s - mx).exp()).sum::<f64>();
        for (j, s) in scores {
            a.beta[j][t] = (s - mx).exp() / z;
        }
        a.beta0[t] = miss / z;
    }
    a.clusters = h.n_targets;
    a
}
