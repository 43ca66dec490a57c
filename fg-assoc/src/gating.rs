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

/// Regularised lower incomplete gamma `P(a, x)` (series below `a + 1`, continued fraction above).
pub fn gamma_p(a: f64, x: f64) -> f64 {
    if x <= 0.0 {
        return 0.0;
    }
    let gln = ln_gamma(a);
    if x < a + 1.0 {
        let (mut sum, mut del, mut ap) = (1.0 / a, 1.0 / a, a);
        for _ in 0..1000 {
            ap += 1.0;
            del *= x / ap;
            sum += del;
            if del.abs() < sum.abs() * 1e-16 {
                break;
            }
        }
        (sum.ln() - x + a * x.ln() - gln).exp()
    } else {
        let tiny = 1e-300;
        let mut b = x + 1.0 - a;
        let mut c = 1.0 / tiny;
        let mut d = 1.0 / b;
        let mut h = d;
        for i in 1..1000 {
            let an = -(i as f64) * (i as f64 - a);
            b += 2.0;
            d = an * d + b;
            if d.abs() < tiny {
                d = tiny;
            }
            c = b + an / c;
            if c.abs() < tiny {
                c = tiny;
            }
            d = 1.0 / d;
            let del = d * c;
            h *= del;
            if (del - 1.0).abs() < 1e-16 {
                break;
            }
        }
        1.0 - (-x + a * x.ln() - gln).exp() * h
    }
}

/// `ln Γ(a)` (Lanczos, g = 7), accurate to about 1e-15 for `a > 0`.
pub fn ln_gamma(a: f64) -> f64 {
    const G: [f64; 9] = [
        0.999_999_999_999_809_9,
        676.520_368_121_885_1,
        -1_259.139_216_722_402_8,
        771.323_428_777_653_1,
        -176.615_029_162_140_6,
        12.507_343_278_686_905,
        -0.138_571_095_265_720_12,
        9.984_369_578_019_572e-6,
        1.505_632_735_149_311_6e-7,
    ];
    if a < 0.5 {
        return (std::f64::consts::PI / (std::f64::consts::PI * a).sin()).ln() - ln_gamma(1.0 - a);
    }
    let a = a - 1.0;
    let mut x = G[0];
    for (i, g) in G.iter().enumerate().skip(1) {
        x += g / (a + i as f64);
    }
    let t = a + 7.5;
    0.5 * (2.0 * std::f64::consts::PI).ln() + (a + 0.5) * t.ln() - t + x.ln()
}

/// The `p` quantile of the chi-square distribution with `k` degrees of freedom (bisection on
/// `P(k/2, x/2)` to 1e-12 relative).
pub fn chi2_quantile(p: f64, k: f64) -> f64 {
    let cdf = |x: f64| gamma_p(0.5 * k, 0.5 * x);
    let (mut lo, mut hi) = (0.0, 1.0);
    while cdf(hi) < p {
        hi *= 2.0;
        if hi > 1e6 {
            return f64::INFINITY;
        }
    }
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if cdf(mid) < p {
            lo = mid;
        } else {
            hi = mid;
        }
        if hi - lo <= 1e-13 * hi {
            break;
        }
    }
    0.5 * (lo + hi)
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
