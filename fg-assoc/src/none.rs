//! No association (the paper's case 3, "interference without data association"): every gated
//! detection is given to every target whose gate it falls in, with weight 1; `β_0t` is 1 when
//! no detection falls in the gate. The rows need not sum to one.

use crate::gating::Hypotheses;
use crate::Association;

pub fn none(h: &Hypotheses) -> Association {
    let mut a = Association::empty(h.n_detections, h.n_targets);
    for t in 0..h.n_targets {
        let mut any = false;
        for j in 0..h.n_detections {
            if h.gated(j, t) {
                a.beta[j][t] = 1.0;
                any = true;
            }
        }
        a.beta0[t] = if any { 0.0 } else { 1.0 };
    }
    a
}
