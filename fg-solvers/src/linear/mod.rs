//! Sparse Cholesky of the (Jacobi-scaled) normal equations on faer.
//!
//! The fill-reducing order is applied when the structure is built ([`crate::structure`]), so
//! faer factorises in the given order. The symbolic analysis (elimination tree, supernodes) is
//! done once per sparsity pattern and reused by every numeric factorisation; the numeric
//! factor and the scratch memory are allocated once.

use faer::dyn_stack::{MemBuffer, MemStack, StackReq};
use faer::linalg::cholesky::llt::factor::LltRegularization;
use faer::sparse::linalg::cholesky::{
    factorize_symbolic_cholesky, CholeskySymbolicParams, LltRef, SymbolicCholesky,
    SymbolicCholeskyRaw, SymmetricOrdering,
};
use faer::sparse::linalg::SupernodalThreshold;
use faer::sparse::{SparseColMatRef, SymbolicSparseColMatRef};
use faer::{Conj, MatMut, Par, Side};

/// Which sparse Cholesky to run.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Factorization {
    /// faer's flop-ratio rule with the threshold [`AUTO_SUPERNODAL_RATIO`].
    #[default]
    Auto,
    Supernodal,
    Simplicial,
    /// Dense `L Lᵀ` (small problems).
    Dense,
}

/// `Auto` factorises densely up to this many unknowns (measured: pose3example, 30 unknowns,
/// LM 0.12 ms dense against 0.16 ms sparse).
pub const AUTO_DENSE_MAX_DIM: usize = 48;

/// Supernodal when `flops / nnz(L)` exceeds this times faer's factor (40); faer's own default
/// is 1.0, which picks simplicial for the team problems, where supernodal is 2.4× faster
/// (multirobot_N10_K200: 0.17 s against 0.41 s of factorisation); on w20000 both are equal.
pub const AUTO_SUPERNODAL_RATIO: f64 = 0.25;

/// Numeric failure: a pivot was not positive.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NotPositiveDefinite {
    /// The scalar column (elimination order) whose pivot failed.
    pub column: usize,
}

/// A reusable `L Lᵀ` factorisation: sparse (faer) or dense (small problems).
pub struct SparseCholesky {
    inner: Inner,
    n: usize,
    factorized: bool,
}

enum Inner {
    Sparse(Box<SparseFactor>),
    /// Column-major `n × n`; the lower triangle holds `L` after factorisation.
    Dense {
        l: Vec<f64>,
    },
}

struct SparseFactor {
    symbolic: SymbolicCholesky<usize>,
    l_values: Vec<f64>,
    /// Index of each `L_kk` in `l_values`.
    diag: Vec<usize>,
    mem: MemBuffer,
    /// Scratch for solves with several right-hand sides (capacity in columns).
    mem_k: (usize, MemBuffer),
    nnz_a: usize,
}

impl std::fmt::Debug for SparseCholesky {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SparseCholesky")
            .field("n", &self.n)
            .field("nnz_l", &self.nnz_l())
            .finish()
    }
}

impl SparseCholesky {
    /// Symbolic analysis of the upper-triangular pattern (`col_ptr`, `row_idx`), factorised in
    /// the given order.
    pub fn analyze(
        n: usize,
        col_ptr: &[usize],
        row_idx: &[usize],
        kind: Factorization,
    ) -> Result<Self, String> {
        if kind == Factorization::Dense || (kind == Factorization::Auto && n <= AUTO_DENSE_MAX_DIM)
        {
            return Ok(Self {
                inner: Inner::Dense {
                    l: vec![0.0; n * n],
                },
                n,
                factorized: false,
            });
        }
        let sym = SymbolicSparseColMatRef::new_checked(n, n, col_ptr, None, row_idx);
        let params = CholeskySymbolicParams {
            supernodal_flop_ratio_threshold: match kind {
                Factorization::Supernodal => SupernodalThreshold::FORCE_SUPERNODAL,
                Factorization::Simplicial => SupernodalThreshold::FORCE_SIMPLICIAL,
                _ => SupernodalThreshold(AUTO_SUPERNODAL_RATIO),
            },
            ..Default::default()
        };
        let symbolic =
            factorize_symbolic_cholesky(sym, Side::Upper, SymmetricOrdering::Identity, params)
                .map_err(|e| format!("symbolic Cholesky failed: {e:?}"))?;
        let diag = diagonal_positions(&symbolic);
        let req = StackReq::any_of(&[
            symbolic.factorize_numeric_llt_scratch::<f64>(Par::Seq, Default::default()),
            symbolic.solve_in_place_scratch::<f64>(1, Par::Seq),
        ]);
        let l_values = vec![0.0; symbolic.len_val()];
        let inner = Inner::Sparse(Box::new(SparseFactor {
            symbolic,
            l_values,
            diag,
            mem: MemBuffer::new(req),
            mem_k: (0, MemBuffer::new(StackReq::EMPTY)),
            nnz_a: row_idx.len(),
        }));
        Ok(Self {
            inner,
            n,
            factorized: false,
        })
    }

    pub fn dim(&self) -> usize {
        self.n
    }

    pub fn is_supernodal(&self) -> bool {
        matches!(&self.inner, Inner::Sparse(f) if matches!(f.symbolic.raw(), SymbolicCholeskyRaw::Supernodal(_)))
    }

    pub fn is_dense(&self) -> bool {
        matches!(self.inner, Inner::Dense { .. })
    }

    /// Stored entries of `L`.
    pub fn nnz_l(&self) -> usize {
        match &self.inner {
            Inner::Sparse(f) => f.l_values.len(),
            Inner::Dense { .. } => self.n * (self.n + 1) / 2,
        }
    }

    /// Numeric factorisation of the matrix with this pattern and `values`.
    pub fn factorize(
        &mut self,
        col_ptr: &[usize],
        row_idx: &[usize],
        values: &[f64],
    ) -> Result<(), NotPositiveDefinite> {
        self.factorized = false;
        let n = self.n;
        match &mut self.inner {
            Inner::Sparse(f) => {
                debug_assert_eq!(values.len(), f.nnz_a);
                let a = SparseColMatRef::new(
                    SymbolicSparseColMatRef::new_checked(n, n, col_ptr, None, row_idx),
                    values,
                );
                let reg = LltRegularization {
                    dynamic_regularization_delta: 0.0,
                    dynamic_regularization_epsilon: 0.0,
                };
                let stack = MemStack::new(&mut f.mem);
                match f.symbolic.factorize_numeric_llt(
                    &mut f.l_values,
                    a,
                    Side::Upper,
                    reg,
                    Par::Seq,
                    stack,
                    Default::default(),
                ) {
                    Ok(_) => {}
                    Err(faer::linalg::cholesky::llt::factor::LltError::NonPositivePivot {
                        index,
                    }) => {
                        return Err(NotPositiveDefinite {
                            column: index.saturating_sub(1),
                        })
                    }
                }
            }
            Inner::Dense { l } => {
                l.fill(0.0);
                for c in 0..n {
                    for p in col_ptr[c]..col_ptr[c + 1] {
                        // Upper entry (r, c) stored as the lower entry (c, r).
                        l[row_idx[p] * n + c] = values[p];
                    }
                }
                dense_llt(l, n).map_err(|column| NotPositiveDefinite { column })?;
            }
        }
        self.factorized = true;
        Ok(())
    }

    /// `L_kk²` for every column: the pivots.
    pub fn pivots(&self) -> Box<dyn Iterator<Item = f64> + '_> {
        match &self.inner {
            Inner::Sparse(f) => {
                Box::new(f.diag.iter().map(move |&i| f.l_values[i] * f.l_values[i]))
            }
            Inner::Dense { l } => {
                Box::new((0..self.n).map(move |k| l[k * self.n + k] * l[k * self.n + k]))
            }
        }
    }

    /// Solves `A x = b` in place with the last factorisation.
    pub fn solve_in_place(&mut self, rhs: &mut [f64]) {
        self.solve_many_in_place(rhs, 1);
    }

    /// Solves `A X = B` in place for the `k` columns of the column-major `n × k` `rhs`.
    pub fn solve_many_in_place(&mut self, rhs: &mut [f64], k: usize) {
        assert!(self.factorized, "solve before a successful factorisation");
        let n = self.n;
        assert_eq!(rhs.len(), n * k, "right-hand side is not n × k");
        if n == 0 {
            return;
        }
        match &mut self.inner {
            Inner::Sparse(f) => {
                let SparseFactor {
                    symbolic,
                    l_values,
                    mem,
                    mem_k,
                    ..
                } = f.as_mut();
                let llt = LltRef::<usize, f64>::new(symbolic, l_values);
                let stack = if k == 1 {
                    MemStack::new(mem)
                } else {
                    if mem_k.0 < k {
                        *mem_k = (
                            k,
                            MemBuffer::new(symbolic.solve_in_place_scratch::<f64>(k, Par::Seq)),
                        );
                    }
                    MemStack::new(&mut mem_k.1)
                };
                llt.solve_in_place_with_conj(
                    Conj::No,
                    MatMut::from_column_major_slice_mut(rhs, n, k),
                    Par::Seq,
                    stack,
                );
            }
            Inner::Dense { l } => {
                for rhs in rhs.chunks_exact_mut(n) {
                    // L y = b, then Lᵀ x = y (column-major L).
                    for j in 0..n {
                        let y = rhs[j] / l[j * n + j];
                        rhs[j] = y;
                        for i in j + 1..n {
                            rhs[i] -= l[j * n + i] * y;
                        }
                    }
                    for j in (0..n).rev() {
                        let mut s = rhs[j];
                        for i in j + 1..n {
                            s -= l[j * n + i] * rhs[i];
                        }
                        rhs[j] = s / l[j * n + j];
                    }
                }
            }
        }
    }
}

/// In-place lower Cholesky of a column-major `n × n` matrix (lower triangle read); returns the
/// first column whose pivot is not positive.
fn dense_llt(a: &mut [f64], n: usize) -> Result<(), usize> {
    for j in 0..n {
        let mut d = a[j * n + j];
        for k in 0..j {
            d -= a[k * n + j] * a[k * n + j];
        }
        if d.is_nan() || d <= 0.0 {
            return Err(j);
        }
        let d = d.sqrt();
        a[j * n + j] = d;
        for i in j + 1..n {
            let mut s = a[j * n + i];
            for k in 0..j {
                s -= a[k * n + i] * a[k * n + j];
            }
            a[j * n + i] = s / d;
        }
    }
    Ok(())
}

fn diagonal_positions(symbolic: &SymbolicCholesky<usize>) -> Vec<usize> {
    match symbolic.raw() {
        SymbolicCholeskyRaw::Simplicial(s) => s.col_ptr()[..s.nrows()].to_vec(),
        SymbolicCholeskyRaw::Supernodal(s) => {
            let mut d = Vec::with_capacity(s.nrows());
            let (begin, end, val) = (s.supernode_begin(), s.supernode_end(), s.col_ptr_for_val());
            for sn in 0..s.n_supernodes() {
                let ncols = end[sn] - begin[sn];
                let nrows = (val[sn + 1] - val[sn]) / ncols;
                for j in 0..ncols {
                    d.push(val[sn] + j * nrows + j);
                }
            }
            d
        }
    }
}
