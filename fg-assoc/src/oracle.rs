//! The oracle (the paper's case 2): the true identities decide, gate or not; a detection of
//! clutter goes to no target. Needs the scan's `truth`.

use crate::problem::Scan;
use crate::{AssocError, Association};

pub fn oracle(scan: &Scan) -> Result<Association, AssocError> {
    let truth = scan.truth.as_ref().ok_or(AssocError::Field {
        path: "truth".into(),
        message: "the oracle needs the true identities".into(),
    })?;
    let (m, n) = (scan.detections.len(), scan.targets.len());
    let mut a = Association::empty(m, n);
    a.beta0.iter_mut().for_each(|b| *b = 1.0);
    for (j, t) in truth.iter().enumerate() {
        if let Some(t) = *t {
            a.beta[j][t] = 1.0;
            a.beta0[t] = 0.0;
        }
    }
    Ok(a)
}
