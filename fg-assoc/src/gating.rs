//! The shared front half (Stone Soup's hypothesiser): innovations on the measurement's
//! manifold, the chi-square gate `ν_jtᵀ S_t⁻¹ ν_jt ≤ γ`, and the log scores every method uses:
//!
//! - detection `j` from target `t`: `ln(P_D) + ln N(ν_jt; 0, S_t) − ln λ` (gated pairs only);
//! - target `t` missed: `ln(1 − P_D P_G)`.
//!
//! `γ` is the `P_G` quantile of the chi-square distribution with `d` degrees of freedom
//! (`d − 1` for unit directions), unless given.

use nalgebra::{DMatrix, DVector};

use crate::problem::{Scan, Space};

/// Gating and scores of one scan.
#[derive(Clone, Debug)]
pub struct Hypotheses {
    pub n_targets: usize,
    pub n_detections: usize,
    /// `log_score[j][t]`: `Some(ln(P_D N / λ))` when detection `j` is in target `t`'s gate.
    pub log_score: Vec<Vec<Option<f64>>>,
    /// Squared Mahalanobis distances `[j][t]`.
    pub mahalanobis2: Vec<Vec<f64>>,
    /// `ln(1 − P_D P_G)` (−∞ when `P_D P_G = 1`).
    pub log_miss: f64,
}

fn wrap(a: f64) -> f64 {
    fg_core::manifold::wrap_angle(a)
}

/// A basis of the tangent plane at the unit vector `u` (columns).
fn tangent_basis(u: &DVector<f64>) -> DMatrix<f64> {
    let u3 = nalgebra::Vector3::new(u[0], u[1], u[2]).normalize();
    let a = if u3.x.abs() < 0.9 {
        nalgebra::Vector3::x()
    } else {
        nalgebra::Vector3::y()
    };
    let e1 = u3.cross(&a).normalize();
    let e2 = u3.cross(&e1);
    DMatrix::from_column_slice(3, 2, &[e1.x, e1.y, e1.z, e2.x, e2.y, e2.z])
}

impl Hypotheses {
    pub fn new(scan: &Scan) -> Self {
        let (nt, nd) = (scan.targets.len(), scan.detections.len());
        let mut log_score = vec![vec![None; nt]; nd];
        let mut mahalanobis2 = vec![vec![f64::INFINITY; nt]; nd];
        let ln_pd_over_lambda = scan.p_d.ln() - scan.clutter_density.ln();
        for (t, tg) in scan.targets.iter().enumerate() {
            // Innovation coordinates and covariance on the measurement's manifold.
            let (basis, s) = match scan.space {
                Space::Direction => {
                    let b = tangent_basis(&tg.zhat);
                    let s = b.transpose() * &tg.s * &b;
                    (Some(b), s)
                }
                _ => (None, tg.s.clone()),
            };
            let k = s.nrows() as f64;
            let Some(chol) = s.clone().cholesky() else {
                continue;
            };
            let logdet: f64 = chol.l_dirty().diagonal().iter().map(|x| 2.0 * x.ln()).sum();
            let norm = -0.5 * (k * (2.0 * std::f64::consts::PI).ln() + logdet);
            for (j, z) in scan.detections.iter().enumerate() {
                let nu = match scan.space {
                    Space::Euclidean => z - &tg.zhat,
                    Space::Bearing => (z - &tg.zhat).map(wrap),
                    Space::RangeBearing => {
                        DVector::from_vec(vec![z[0] - tg.zhat[0], wrap(z[1] - tg.zhat[1])])
                    }
                    Space::Direction => basis
                        .as_ref()
                        .map(|b| b.transpose() * (z - &tg.zhat))
                        .unwrap_or_else(|| z - &tg.zhat),
                };
                let m2 = nu.dot(&chol.solve(&nu));
                mahalanobis2[j][t] = m2;
                if m2 <= scan.gate {
                    log_score[j][t] = Some(ln_pd_over_lambda + norm - 0.5 * m2);
                }
            }
        }
        let miss = 1.0 - scan.p_d * scan.p_g;
        Hypotheses {
            n_targets: nt,
            n_detections: nd,
            log_score,
            mahalanobis2,
            log_miss: if miss > 0.0 {
                miss.ln()
            } else {
                f64::NEG_INFINITY
            },
        }
    }

    pub fn gated(&self, j: usize, t: usize) -> bool {
        self.log_score[j][t].is_some()
    }
}

/// The `p` quantile of the chi-square distribution with `k` degrees of freedom (statrs), the
/// gate `γ` with `P(d² ≤ γ) = p`; `p ≤ 0` is 0, `p ≥ 1` (or `k ≤ 0`) no gate (`∞`).
pub fn chi2_quantile(p: f64, k: f64) -> f64 {
    use statrs::distribution::{ChiSquared, ContinuousCDF};
    match ChiSquared::new(k) {
        Ok(d) if p > 0.0 && p < 1.0 => d.inverse_cdf(p),
        Ok(_) if p <= 0.0 => 0.0,
        _ => f64::INFINITY,
    }
}

/// Clusters of targets linked through shared gated detections (union-find); each cluster lists
/// its targets and the detections gated to any of them.
pub fn clusters(h: &Hypotheses) -> Vec<(Vec<usize>, Vec<usize>)> {
    let nt = h.n_targets;
    let mut parent: Vec<usize> = (0..nt).collect();
    fn find(p: &mut [usize], mut x: usize) -> usize {
        while p[x] != x {
            p[x] = p[p[x]];
            x = p[x];
        }
        x
    }
    for j in 0..h.n_detections {
        let mut first = None;
        for t in 0..nt {
            if h.gated(j, t) {
                match first {
                    None => first = Some(t),
                    Some(f) => {
                        let (a, b) = (find(&mut parent, f), find(&mut parent, t));
                        parent[a] = b;
                    }
                }
            }
        }
    }
    let mut out: Vec<(Vec<usize>, Vec<usize>)> = Vec::new();
    let mut root_of: Vec<Option<usize>> = vec![None; nt];
    for t in 0..nt {
        let r = find(&mut parent, t);
        let c = match root_of[r] {
            Some(c) => c,
            None => {
                out.push((Vec::new(), Vec::new()));
                root_of[r] = Some(out.len() - 1);
                out.len() - 1
            }
        };
        out[c].0.push(t);
    }
    for j in 0..h.n_detections {
        if let Some(t) = (0..nt).find(|&t| h.gated(j, t)) {
            let c = root_of[find(&mut parent, t)].expect("every target has a cluster");
            out[c].1.push(j);
        }
    }
    out
}
