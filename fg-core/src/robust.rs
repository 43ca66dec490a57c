//! Robust kernels (M-estimators), attached to any factor as a separate object.
//!
//! With `e = ‖W r‖` the whitened residual norm, a kernel replaces the cost `½e²` by `ρ(e)`
//! (`ρ(e) ≈ ½e²` near zero). Solvers use iteratively reweighted least squares, as GTSAM does:
//! at each linearisation the whitened residual and Jacobian are scaled by `√w(e)`,
//! `w(e) = ρ'(e)/e`, so the Gauss-Newton step minimises `½ w(e) ‖W(r + J δ)‖²`.
//!
//! | kernel | `ρ(e)` | `w(e)` |
//! |---|---|---|
//! | Huber(k) | `½e²` if `e ≤ k`, else `k e − ½k²` | `1`, else `k/e` |
//! | Cauchy(k) | `½k² ln(1 + e²/k²)` | `1/(1 + e²/k²)` |
//! | Tukey(c) | `c²/6 (1 − (1 − e²/c²)³)` if `e ≤ c`, else `c²/6` | `(1 − e²/c²)²`, else `0` |
//! | Geman-McClure(c) | `½c² e²/(c² + e²)` | `c⁴/(c² + e²)²` |
//! | DCS(Φ) | `½e²` if `e² ≤ Φ`, else `Φ(3e² − Φ)/(2(Φ + e²))` | `1`, else `4Φ²/(Φ + e²)²` |

use serde::{Deserialize, Serialize};

/// A robust kernel with its tuning constant (in whitened units).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case", deny_unknown_fields)]
pub enum RobustKernel {
    Huber { k: f64 },
    Cauchy { k: f64 },
    Tukey { c: f64 },
    GemanMcclure { c: f64 },
    Dcs { phi: f64 },
}

impl RobustKernel {
    fn constant(&self) -> f64 {
        match *self {
            Self::Huber { k } | Self::Cauchy { k } => k,
            Self::Tukey { c } | Self::GemanMcclure { c } => c,
            Self::Dcs { phi } => phi,
        }
    }

    /// The tuning constant must be finite and positive.
    pub fn validate(&self) -> Result<(), String> {
        let c = self.constant();
        if c.is_finite() && c > 0.0 {
            Ok(())
        } else {
            Err(format!(
                "robust kernel constant must be finite and positive, got {c}"
            ))
        }
    }

    /// `ρ(e)` for `e = ‖W r‖ ≥ 0`.
    pub fn loss(&self, e: f64) -> f64 {
        let e2 = e * e;
        match *self {
            Self::Huber { k } => {
                if e <= k {
                    0.5 * e2
                } else {
                    k * e - 0.5 * k * k
                }
            }
            Self::Cauchy { k } => 0.5 * k * k * (e2 / (k * k)).ln_1p(),
            Self::Tukey { c } => {
                let c2 = c * c;
                if e <= c {
                    c2 / 6.0 * (1.0 - (1.0 - e2 / c2).powi(3))
                } else {
                    c2 / 6.0
                }
            }
            Self::GemanMcclure { c } => 0.5 * c * c * e2 / (c * c + e2),
            Self::Dcs { phi } => {
                if e2 <= phi {
                    0.5 * e2
                } else {
                    phi * (3.0 * e2 - phi) / (2.0 * (phi + e2))
                }
            }
        }
    }

    /// `w(e) = ρ'(e)/e`.
    pub fn weight(&self, e: f64) -> f64 {
        let e2 = e * e;
        match *self {
            Self::Huber { k } => {
                if e <= k {
                    1.0
                } else {
                    k / e
                }
            }
            Self::Cauchy { k } => 1.0 / (1.0 + e2 / (k * k)),
            Self::Tukey { c } => {
                if e <= c {
                    (1.0 - e2 / (c * c)).powi(2)
                } else {
                    0.0
                }
            }
            Self::GemanMcclure { c } => {
                let d = c * c + e2;
                c.powi(4) / (d * d)
            }
            Self::Dcs { phi } => {
                if e2 <= phi {
                    1.0
                } else {
                    let d = phi + e2;
                    4.0 * phi * phi / (d * d)
                }
            }
        }
    }
}
