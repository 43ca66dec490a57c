//! Global nearest neighbour: the optimal joint assignment on the augmented cost matrix
//! (targets × [detections | one "missed" column per target]) with cost `−ln(P_D N/λ)` for a
//! gated pair and `−ln(1 − P_D P_G)` for a missed target; `β` is 1 on the chosen pairs.

use crate::assignment::{hungarian, FORBIDDEN};
use crate::gating::Hypotheses;
use crate::{AssocError, Association};

pub fn gnn(h: &Hypotheses) -> Result<Association, AssocError> {
    let (n, m) = (h.n_targets, h.n_detections);
    let cols = m + n;
    let mut cost = vec![FORBIDDEN; n * cols];
    for t in 0..n {
        for j in 0..m {
            if let Some(s) = h.log_score[j][t] {
                cost[t * cols + j] = -s;
            }
        }
        cost[t * cols + m + t] = if h.log_miss.is_finite() {
            -h.log_miss
        } else {
            FORBIDDEN
        };
    }
    let (cols_of, total) = hungarian(&cost, n, cols).ok_or(AssocError::Infeasible {
        targets: (0..n).collect(),
    })?;
    let mut a = Association::empty(m, n);
    let mut assignment = vec![None; n];
    for (t, &c) in cols_of.iter().enumerate() {
        if c < m {
            a.beta[c][t] = 1.0;
            assignment[t] = Some(c);
        } else {
            a.beta0[t] = 1.0;
        }
    }
    a.assignment = Some(assignment);
    a.cost = Some(total);
    a.clusters = 1;
    Ok(a)
}
