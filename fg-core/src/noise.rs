//! Gaussian noise models: how a residual `r` is whitened so that its cost is `½‖W r‖²`,
//! `WᵀW = Σ⁻¹`.
//!
//! - `isotropic`: `Σ = σ² I`, `W = I/σ`;
//! - `diagonal`: `Σ = diag(σ²)`, `W = diag(1/σ)`;
//! - `covariance`: `Σ = L Lᵀ` (Cholesky), `W = L⁻¹`;
//! - `information`: `Ω = Σ⁻¹ = C Cᵀ` (Cholesky), `W = Cᵀ`.
//!
//! A matrix that is not symmetric positive definite is an error that says so.

use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};

/// What is wrong with a noise specification.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum NoiseError {
    #[error("{what} must be finite and positive, got {value}")]
    NotPositive { what: &'static str, value: f64 },
    #[error("{what} has a non-finite entry")]
    NonFinite { what: &'static str },
    #[error("{what} must be square, got {rows} rows of lengths {cols:?}")]
    NotSquare {
        what: &'static str,
        rows: usize,
        cols: Vec<usize>,
    },
    #[error("{what} is not symmetric: entry ({row}, {col}) is {a} but ({col}, {row}) is {b}")]
    NotSymmetric {
        what: &'static str,
        row: usize,
        col: usize,
        a: f64,
        b: f64,
    },
    #[error("{what} is not positive definite (Cholesky failed)")]
    NotPositiveDefinite { what: &'static str },
    #[error("noise model has dimension {found}, the residual has {expected}")]
    Dimension { expected: usize, found: usize },
    #[error("isotropic noise needs a dimension of at least 1")]
    ZeroDimension,
}

/// A noise model as it is written in configs and saved graphs.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case", deny_unknown_fields)]
pub enum NoiseSpec {
    /// `σ` in residual units, the same for every component.
    Isotropic { dim: usize, sigma: f64 },
    /// One `σ` per residual component.
    Diagonal { sigmas: Vec<f64> },
    /// The covariance matrix `Σ` (rows).
    Covariance { matrix: Vec<Vec<f64>> },
    /// The information matrix `Ω = Σ⁻¹` (rows).
    Information { matrix: Vec<Vec<f64>> },
}

#[derive(Clone, Debug, PartialEq)]
enum Whitener {
    Scalar(f64),
    Diagonal(DVector<f64>),
    /// Triangular `W` (lower for `covariance`, upper for `information`), row-major `n × n`.
    Triangular(Vec<f64>),
}

/// A validated noise model. Serialises as its [`NoiseSpec`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "NoiseSpec", into = "NoiseSpec")]
pub struct NoiseModel {
    spec: NoiseSpec,
    dim: usize,
    whitener: Whitener,
}

impl From<NoiseModel> for NoiseSpec {
    fn from(n: NoiseModel) -> Self {
        n.spec
    }
}

impl TryFrom<NoiseSpec> for NoiseModel {
    type Error = NoiseError;
    fn try_from(spec: NoiseSpec) -> Result<Self, NoiseError> {
        NoiseModel::new(spec)
    }
}

fn square(what: &'static str, m: &[Vec<f64>]) -> Result<DMatrix<f64>, NoiseError> {
    let n = m.len();
    if n == 0 || m.iter().any(|r| r.len() != n) {
        return Err(NoiseError::NotSquare {
            what,
            rows: n,
            cols: m.iter().map(Vec::len).collect(),
        });
    }
    if m.iter().flatten().any(|v| !v.is_finite()) {
        return Err(NoiseError::NonFinite { what });
    }
    for (i, row) in m.iter().enumerate() {
        for (j, &a) in row.iter().enumerate().take(i) {
            let b = m[j][i];
            if (a - b).abs() > 1e-9 * (1.0 + a.abs().max(b.abs())) {
                return Err(NoiseError::NotSymmetric {
                    what,
                    row: i,
                    col: j,
                    a,
                    b,
                });
            }
        }
    }
    Ok(DMatrix::from_fn(n, n, |i, j| 0.5 * (m[i][j] + m[j][i])))
}

/// The lower Cholesky factor `L` of the square, symmetric `m = L Lᵀ`.
fn cholesky_lower(what: &'static str, m: &[Vec<f64>]) -> Result<DMatrix<f64>, NoiseError> {
    Ok(square(what, m)?
        .cholesky()
        .ok_or(NoiseError::NotPositiveDefinite { what })?
        .l())
}

fn positive(what: &'static str, v: f64) -> Result<f64, NoiseError> {
    if v.is_finite() && v > 0.0 {
        Ok(v)
    } else {
        Err(NoiseError::NotPositive { what, value: v })
    }
}

impl NoiseModel {
    pub fn new(spec: NoiseSpec) -> Result<Self, NoiseError> {
        let (dim, whitener) = match &spec {
            NoiseSpec::Isotropic { dim, sigma } => {
                if *dim == 0 {
                    return Err(NoiseError::ZeroDimension);
                }
                (*dim, Whitener::Scalar(1.0 / positive("sigma", *sigma)?))
            }
            NoiseSpec::Diagonal { sigmas } => {
                if sigmas.is_empty() {
                    return Err(NoiseError::ZeroDimension);
                }
                let inv = sigmas
                    .iter()
                    .map(|&s| positive("sigmas", s).map(|s| 1.0 / s))
                    .collect::<Result<Vec<_>, _>>()?;
                (sigmas.len(), Whitener::Diagonal(DVector::from_vec(inv)))
            }
            NoiseSpec::Covariance { matrix } => {
                let what = "covariance matrix";
                let l = cholesky_lower(what, matrix)?;
                let n = l.nrows();
                let w = l
                    .solve_lower_triangular(&DMatrix::identity(n, n))
                    .ok_or(NoiseError::NotPositiveDefinite { what })?;
                (n, Whitener::Triangular(row_major(&w)))
            }
            NoiseSpec::Information { matrix } => {
                let c = cholesky_lower("information matrix", matrix)?;
                (c.nrows(), Whitener::Triangular(row_major(&c.transpose())))
            }
        };
        Ok(Self {
            spec,
            dim,
            whitener,
        })
    }

    pub fn isotropic(dim: usize, sigma: f64) -> Result<Self, NoiseError> {
        Self::new(NoiseSpec::Isotropic { dim, sigma })
    }

    pub fn diagonal(sigmas: &[f64]) -> Result<Self, NoiseError> {
        Self::new(NoiseSpec::Diagonal {
            sigmas: sigmas.to_vec(),
        })
    }

    pub fn covariance(m: &DMatrix<f64>) -> Result<Self, NoiseError> {
        Self::new(NoiseSpec::Covariance { matrix: rows(m) })
    }

    pub fn information(m: &DMatrix<f64>) -> Result<Self, NoiseError> {
        Self::new(NoiseSpec::Information { matrix: rows(m) })
    }

    pub fn spec(&self) -> &NoiseSpec {
        &self.spec
    }

    pub fn dim(&self) -> usize {
        self.dim
    }

    /// `r ← W r` for a residual of length `dim`.
    pub fn whiten(&self, r: &mut [f64]) {
        match &self.whitener {
            Whitener::Scalar(s) => r.iter_mut().for_each(|x| *x *= s),
            Whitener::Diagonal(d) => r.iter_mut().zip(d.iter()).for_each(|(x, s)| *x *= s),
            Whitener::Triangular(w) => apply_columns(w, self.dim, r),
        }
    }

    /// `J ← W J` for a column-major `dim × cols` Jacobian.
    pub fn whiten_jacobian(&self, j: &mut [f64]) {
        let n = self.dim;
        match &self.whitener {
            Whitener::Scalar(s) => j.iter_mut().for_each(|x| *x *= s),
            Whitener::Diagonal(d) => j
                .chunks_exact_mut(n)
                .for_each(|col| col.iter_mut().zip(d.iter()).for_each(|(x, s)| *x *= s)),
            Whitener::Triangular(w) => apply_columns(w, n, j),
        }
    }

    /// The information matrix `WᵀW`.
    pub fn information_matrix(&self) -> DMatrix<f64> {
        let w = self.whitening_matrix();
        w.transpose() * w
    }

    /// The whitening matrix `W`.
    pub fn whitening_matrix(&self) -> DMatrix<f64> {
        match &self.whitener {
            Whitener::Scalar(s) => DMatrix::identity(self.dim, self.dim) * *s,
            Whitener::Diagonal(d) => DMatrix::from_diagonal(d),
            Whitener::Triangular(w) => DMatrix::from_row_slice(self.dim, self.dim, w),
        }
    }

    /// Checks that the model whitens residuals of dimension `expected`.
    pub fn check_dim(&self, expected: usize) -> Result<(), NoiseError> {
        if self.dim == expected {
            Ok(())
        } else {
            Err(NoiseError::Dimension {
                expected,
                found: self.dim,
            })
        }
    }
}

/// `x ← W x` for every column `x` (length `n`) of the column-major `cols`, `W` row-major
/// `n × n`; the common sizes unroll.
fn apply_columns(w: &[f64], n: usize, cols: &mut [f64]) {
    match n {
        2 => apply_n::<2>(w, cols),
        3 => apply_n::<3>(w, cols),
        6 => apply_n::<6>(w, cols),
        _ => {
            let (mut stack, mut heap) = ([0.0; 16], Vec::new());
            let tmp: &mut [f64] = if n <= 16 {
                &mut stack[..n]
            } else {
                heap.resize(n, 0.0);
                &mut heap
            };
            for col in cols.chunks_exact_mut(n) {
                tmp.copy_from_slice(col);
                for (o, row) in col.iter_mut().zip(w.chunks_exact(n)) {
                    *o = row.iter().zip(tmp.iter()).map(|(a, b)| a * b).sum();
                }
            }
        }
    }
}

fn apply_n<const N: usize>(w: &[f64], cols: &mut [f64]) {
    let mut rows = [[0.0; N]; N];
    for (row, src) in rows.iter_mut().zip(w.chunks_exact(N)) {
        row.copy_from_slice(src);
    }
    for col in cols.chunks_exact_mut(N) {
        let mut x = [0.0; N];
        x.copy_from_slice(col);
        for (o, row) in col.iter_mut().zip(&rows) {
            let mut acc = 0.0;
            for k in 0..N {
                acc += row[k] * x[k];
            }
            *o = acc;
        }
    }
}

fn row_major(m: &DMatrix<f64>) -> Vec<f64> {
    let (r, c) = m.shape();
    (0..r)
        .flat_map(|i| (0..c).map(move |j| (i, j)))
        .map(|(i, j)| m[(i, j)])
        .collect()
}

fn rows(m: &DMatrix<f64>) -> Vec<Vec<f64>> {
    (0..m.nrows())
        .map(|i| m.row(i).iter().copied().collect())
        .collect()
}
