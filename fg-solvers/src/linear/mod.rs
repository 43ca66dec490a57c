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
}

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

/// A reusable sparse `L Lᵀ` factorisation.
pub struct SparseCholesky {
    symbolic: SymbolicCholesky<usize>,
    l_values: Vec<f64>,
    /// Index of each `L_kk` in `l_values`.
    diag: Vec<usize>,
    mem: MemBuffer,
    n: usize,
    nnz_a: usize,
    factorized: bool,
}

impl std::fmt::Debug for SparseCholesky {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SparseCholesky")
            .field("n", &self.n)
            .field("nnz_l", &self.l_values.len())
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
        let sym = SymbolicSparseColMatRef::new_checked(n, n, col_ptr, None, row_idx);
        let params = CholeskySymbolicParams {
            supernodal_flop_ratio_threshold: match kind {
                Factorization::Supernodal => SupernodalThreshold::FORCE_SUPERNODAL,
                Factorization::Simplicial => SupernodalThreshold::FORCE_SIMPLICIAL,
                Factorization::Auto => SupernodalThreshold(AUTO_SUPERNODAL_RATIO),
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
        Ok(Self {
            symbolic,
            l_values,
            diag,
            mem: MemBuffer::new(req),
            n,
            nnz_a: row_idx.len(),
            factorized: false,
        })
    }

    pub fn dim(&self) -> usize {
        self.n
    }

    /// Nonzeros of `L`.
    pub fn is_supernodal(&self) -> bool {
        matches!(self.symbolic.raw(), SymbolicCholeskyRaw::Supernodal(_))
    }

    pub fn nnz_l(&self) -> usize {
        self.l_values.len()
    }

    /// Numeric factorisation of the matrix with this pattern and `values`.
    pub fn factorize(
        &mut self,
        col_ptr: &[usize],
        row_idx: &[usize],
        values: &[f64],
    ) -> Result<(), NotPositiveDefinite> {
        debug_assert_eq!(values.len(), self.nnz_a);
        self.factorized = false;
        let a = SparseColMatRef::new(
            SymbolicSparseColMatRef::new_checked(self.n, self.n, col_ptr, None, row_idx),
            values,
        );
        let reg = LltRegularization {
            dynamic_regularization_delta: 0.0,
            dynamic_regularization_epsilon: 0.0,
        };
        let stack = MemStack::new(&mut self.mem);
        match self.symbolic.factorize_numeric_llt(
            &mut self.l_values,
            a,
            Side::Upper,
            reg,
            Par::Seq,
            stack,
            Default::default(),
        ) {
            Ok(_) => {
                self.factorized = true;
                Ok(())
            }
            Err(faer::linalg::cholesky::llt::factor::LltError::NonPositivePivot { index }) => {
                Err(NotPositiveDefinite {
                    column: index.saturating_sub(1),
                })
            }
        }
    }

    /// `L_kk²` for every column: the pivots.
    pub fn pivots(&self) -> impl Iterator<Item = f64> + '_ {
        self.diag
            .iter()
            .map(|&i| self.l_values[i] * self.l_values[i])
    }

    /// Solves `A x = b` in place with the last factorisation.
    pub fn solve_in_place(&mut self, rhs: &mut [f64]) {
        assert!(self.factorized, "solve before a successful factorisation");
        let llt = LltRef::<usize, f64>::new(&self.symbolic, &self.l_values);
        let stack = MemStack::new(&mut self.mem);
        let n = rhs.len();
        llt.solve_in_place_with_conj(
            Conj::No,
            MatMut::from_column_major_slice_mut(rhs, n, 1),
            Par::Seq,
            stack,
        );
    }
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
