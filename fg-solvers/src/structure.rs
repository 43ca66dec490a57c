//! The problem's structure: which variables are optimised, their fill-reducing order (AMD on
//! the variable graph), where every factor's Jacobian lives, and the sparsity of the
//! upper triangle of `H = JᵀJ` with the scatter positions of every block.
//!
//! Built once per sparsity structure; every iteration then linearises into preallocated
//! buffers and scatters without searching.

use faer::dyn_stack::{MemBuffer, MemStack};
use faer::sparse::linalg::amd;
use faer::sparse::SymbolicSparseColMatRef;
use fg_core::factor::format_keys;
use fg_core::{FactorGraph, FactorId, Key, KeyMap, Values};

use crate::error::{SolveError, Unconstrained};

/// A short list stored inline up to `N` entries (most factors touch one to three variables),
/// on the heap beyond: building a structure allocates per window, not per factor.
#[derive(Clone, Debug)]
pub(crate) struct Small<T: Copy + Default, const N: usize> {
    len: usize,
    inline: [T; N],
    heap: Vec<T>,
}

impl<T: Copy + Default, const N: usize> Small<T, N> {
    pub fn new() -> Self {
        Self {
            len: 0,
            inline: [T::default(); N],
            heap: Vec::new(),
        }
    }

    pub fn push(&mut self, x: T) {
        if self.heap.is_empty() && self.len < N {
            self.inline[self.len] = x;
        } else {
            if self.heap.is_empty() {
                self.heap.extend_from_slice(&self.inline[..self.len]);
            }
            self.heap.push(x);
        }
        self.len += 1;
    }
}

impl<T: Copy + Default, const N: usize> std::ops::Deref for Small<T, N> {
    type Target = [T];
    fn deref(&self) -> &[T] {
        if self.heap.is_empty() {
            &self.inline[..self.len]
        } else {
            &self.heap
        }
    }
}

impl<'a, T: Copy + Default, const N: usize> IntoIterator for &'a Small<T, N> {
    type Item = &'a T;
    type IntoIter = std::slice::Iter<'a, T>;
    fn into_iter(self) -> Self::IntoIter {
        self.iter()
    }
}

impl<T: Copy + Default, const N: usize> FromIterator<T> for Small<T, N> {
    fn from_iter<I: IntoIterator<Item = T>>(it: I) -> Self {
        let mut s = Self::new();
        for x in it {
            s.push(x);
        }
        s
    }
}

/// Where one factor's linearisation lives and how it scatters into `H`.
#[derive(Clone, Debug)]
pub(crate) struct FactorSlot {
    pub id: FactorId,
    /// Position of the factor in the graph's iteration order (a lookup hint).
    pub pos: usize,
    /// Permuted variable index of each key.
    pub vars: Small<usize, 4>,
    /// Column offset of each key's block inside the factor's Jacobian.
    pub cols: Small<usize, 4>,
    pub rows: usize,
    pub width: usize,
    pub res_off: usize,
    pub jac_off: usize,
    /// `(slot_row, slot_col, rel)`: block `H[var(slot_row), var(slot_col)]` of the upper
    /// triangle (`var(slot_row) <= var(slot_col)`); `rel` is the block's first row inside the
    /// columns of `var(slot_col)`.
    pub pairs: Small<(usize, usize, usize), 10>,
}

/// Variables, order and sparsity.
#[derive(Clone, Debug)]
pub struct Structure {
    /// Optimised keys in elimination order.
    pub keys: Vec<Key>,
    pub dims: Vec<usize>,
    /// Scalar offset of each variable (length `keys.len() + 1`).
    pub offsets: Vec<usize>,
    pub index: KeyMap<usize>,
    pub(crate) factors: Vec<FactorSlot>,
    /// Upper triangle of `H`, CSC, scalar indices in elimination order; the diagonal is the
    /// last entry of each column.
    pub col_ptr: Vec<usize>,
    pub row_idx: Vec<usize>,
    /// Block-level upper pattern (for reusing a symbolic factorisation).
    pub block_pattern: (Vec<usize>, Vec<usize>),
    pub residual_dim: usize,
    pub jacobian_len: usize,
    /// Nonzeros of `J` (sum over factors of rows × width).
    pub jacobian_nnz: usize,
    /// Per factor in graph order: its arity, then the first-seen index of each key.
    pattern: Vec<u32>,
    /// `first_seen[p]`: first-seen index of the variable at elimination position `p`.
    first_seen: Vec<usize>,
    /// Tangent dimensions in first-seen order.
    dims_first_seen: Vec<usize>,
}

impl Structure {
    pub fn n_scalar(&self) -> usize {
        *self.offsets.last().unwrap_or(&0)
    }

    pub fn n_vars(&self) -> usize {
        self.keys.len()
    }

    /// Scalar range of variable `k` (elimination order).
    pub fn range(&self, k: usize) -> std::ops::Range<usize> {
        self.offsets[k]..self.offsets[k + 1]
    }

    /// Handles of the factors touching variable `k`, formatted for messages.
    pub(crate) fn factors_around(&self, graph: &FactorGraph, k: usize) -> Vec<String> {
        self.factors
            .iter()
            .filter(|f| f.vars.contains(&k))
            .take(8)
            .filter_map(|f| {
                graph
                    .get(f.id)
                    .map(|g| format!("{} {} [{}]", f.id, g.kind(), format_keys(g.keys())))
            })
            .collect()
    }

    /// Builds the structure of `graph` over `values`: every value must be touched by a factor,
    /// every factor key must have a value.
    pub fn new(graph: &FactorGraph, values: &Values) -> Result<Self, SolveError> {
        let seen = FirstSeen::of(graph, values)?;
        let n = seen.keys.len();
        // Block adjacency (both triangles and the diagonal) for AMD.
        let mut adj: Vec<Vec<usize>> = (0..n).map(|i| vec![i]).collect();
        let mut factor_vars: Vec<(FactorId, Small<usize, 4>)> = Vec::with_capacity(graph.len());
        for (id, f) in graph.iter() {
            let vs: Small<usize, 4> = f.keys().iter().map(|k| seen.index[k]).collect();
            for &a in &vs {
                for &b in &vs {
                    if a != b {
                        adj[a].push(b);
                    }
                }
            }
            factor_vars.push((id, vs));
        }
        for a in adj.iter_mut() {
            a.sort_unstable();
            a.dedup();
        }
        let perm = amd_order(&adj)?;
        let mut inv = vec![0; n];
        for (new, &old) in perm.iter().enumerate() {
            inv[old] = new;
        }
        let keys: Vec<Key> = perm.iter().map(|&o| seen.keys[o]).collect();
        let dims: Vec<usize> = perm.iter().map(|&o| seen.dims[o]).collect();
        let index: KeyMap<usize> = keys.iter().enumerate().map(|(i, &k)| (k, i)).collect();
        let mut offsets = Vec::with_capacity(n + 1);
        offsets.push(0);
        for d in &dims {
            offsets.push(offsets.last().unwrap() + d);
        }
        // Upper block pattern: for each block column b, the row blocks a < b, then b itself.
        let mut upper: Vec<Vec<usize>> = vec![Vec::new(); n];
        for old_a in 0..n {
            for &old_b in &adj[old_a] {
                let (a, b) = (inv[old_a], inv[old_b]);
                if a < b {
                    upper[b].push(a);
                }
            }
        }
        for (b, u) in upper.iter_mut().enumerate() {
            u.sort_unstable();
            u.dedup();
            u.push(b);
        }
        let (col_ptr, row_idx) = scalar_upper(&upper, &dims, &offsets);
        let slots = FactorSlots::of(graph, factor_vars, &inv, &dims, &upper);
        let mut bcol = vec![0];
        let mut brow = Vec::new();
        for l in &upper {
            brow.extend(l.iter().copied());
            bcol.push(brow.len());
        }
        Ok(Self {
            keys,
            dims,
            offsets,
            index,
            factors: slots.factors,
            col_ptr,
            row_idx,
            block_pattern: (bcol, brow),
            residual_dim: slots.residual_dim,
            jacobian_len: slots.jacobian_len,
            jacobian_nnz: slots.jacobian_len,
            pattern: seen.pattern,
            first_seen: perm,
            dims_first_seen: seen.dims,
        })
    }

    /// Rebinds this structure to `graph` and `values` when they have the same pattern (the
    /// same factors in the same order over variables first seen in the same order, with the
    /// same dimensions) under other keys, as consecutive sliding-window steps do. Returns false,
    /// changing nothing, otherwise.
    pub fn try_rebind(&mut self, graph: &FactorGraph, values: &Values) -> bool {
        let n = self.keys.len();
        if graph.len() != self.factors.len() || values.len() != n {
            return false;
        }
        let mut seen: fg_core::KeyMap<u32> = fg_core::KeyMap::default();
        seen.reserve(n);
        let mut keys_fs: Vec<Key> = Vec::with_capacity(n);
        let mut pos = 0;
        for ((_, f), slot) in graph.iter().zip(&self.factors) {
            let ks = f.keys();
            if self.pattern.get(pos) != Some(&(ks.len() as u32)) || f.dim() != slot.rows {
                return false;
            }
            pos += 1;
            for &k in ks {
                let next = keys_fs.len() as u32;
                let i = *seen.entry(k).or_insert(next);
                if i == next {
                    keys_fs.push(k);
                }
                if self.pattern.get(pos) != Some(&i) {
                    return false;
                }
                pos += 1;
            }
        }
        if pos != self.pattern.len() || keys_fs.len() != n {
            return false;
        }
        for (k, &d) in keys_fs.iter().zip(&self.dims_first_seen) {
            match values.value(*k) {
                Ok(v) if v.dim() == d => {}
                _ => return false,
            }
        }
        for (p, &fs) in self.first_seen.iter().enumerate() {
            self.keys[p] = keys_fs[fs];
        }
        self.index.clear();
        for (p, &k) in self.keys.iter().enumerate() {
            self.index.insert(k, p);
        }
        for ((id, _), slot) in graph.iter().zip(self.factors.iter_mut()) {
            slot.id = id;
        }
        true
    }

    /// Whether another structure has the same ordered pattern and dimensions (so a symbolic
    /// factorisation can be reused).
    pub fn same_pattern(&self, other: &Structure) -> bool {
        self.dims == other.dims && self.block_pattern == other.block_pattern
    }
}

/// AMD on the variable graph; returns `perm[new] = old`.
fn amd_order(adj: &[Vec<usize>]) -> Result<Vec<usize>, SolveError> {
    let n = adj.len();
    if n == 0 {
        return Ok(vec![]);
    }
    let mut col_ptr = Vec::with_capacity(n + 1);
    let mut row_idx = Vec::new();
    col_ptr.push(0usize);
    for a in adj {
        row_idx.extend_from_slice(a);
        col_ptr.push(row_idx.len());
    }
    let sym = SymbolicSparseColMatRef::new_checked(n, n, &col_ptr, None, &row_idx);
    let mut perm = vec![0usize; n];
    let mut perm_inv = vec![0usize; n];
    let mut mem = MemBuffer::new(amd::order_scratch::<usize>(n, row_idx.len()));
    amd::order(
        &mut perm,
        &mut perm_inv,
        sym,
        amd::Control::default(),
        MemStack::new(&mut mem),
    )
    .map_err(|e| SolveError::Linear(format!("AMD ordering failed: {e:?}")))?;
    Ok(perm)
}

/// The variables in first-seen order, and the graph's pattern (each factor's arity and
/// variable slots).
struct FirstSeen {
    index: KeyMap<usize>,
    keys: Vec<Key>,
    dims: Vec<usize>,
    pattern: Vec<u32>,
}

impl FirstSeen {
    /// Every factor's keys distinct and with a value, every value touched by a factor.
    fn of(graph: &FactorGraph, values: &Values) -> Result<Self, SolveError> {
        let mut index: KeyMap<usize> = KeyMap::default();
        index.reserve(values.len());
        let (mut keys, mut dims, mut pattern) = (Vec::new(), Vec::new(), Vec::new());
        for (id, f) in graph.iter() {
            pattern.push(f.keys().len() as u32);
            for (i, &k) in f.keys().iter().enumerate() {
                if f.keys()[..i].contains(&k) {
                    return Err(SolveError::DuplicateKey {
                        factor: format!("{id} {}", f.kind()),
                        key: k,
                    });
                }
                let slot = match index.entry(k) {
                    std::collections::hash_map::Entry::Occupied(e) => *e.get(),
                    std::collections::hash_map::Entry::Vacant(e) => {
                        let v = values.value(k).map_err(|_| SolveError::MissingValue {
                            key: k,
                            factor: format!("{id} {} [{}]", f.kind(), format_keys(f.keys())),
                        })?;
                        e.insert(keys.len());
                        keys.push(k);
                        dims.push(v.dim());
                        keys.len() - 1
                    }
                };
                pattern.push(slot as u32);
            }
        }
        let untouched: Vec<Unconstrained> = values
            .keys()
            .filter(|k| !index.contains_key(k))
            .map(|k| Unconstrained {
                key: k,
                directions: (0..values.value(k).map(|v| v.dim()).unwrap_or(0)).collect(),
                factors: vec![],
            })
            .collect();
        if !untouched.is_empty() {
            return Err(SolveError::Unconstrained {
                variables: untouched,
            });
        }
        Ok(Self {
            index,
            keys,
            dims,
            pattern,
        })
    }
}

/// The scalar CSC pattern `(col_ptr, row_idx)` of the upper triangle from the upper block
/// pattern; the diagonal is the last entry of every column.
fn scalar_upper(
    upper: &[Vec<usize>],
    dims: &[usize],
    offsets: &[usize],
) -> (Vec<usize>, Vec<usize>) {
    let ns = offsets[upper.len()];
    let mut col_ptr = Vec::with_capacity(ns + 1);
    let mut row_idx = Vec::new();
    col_ptr.push(0);
    for (b, rows) in upper.iter().enumerate() {
        for cc in 0..dims[b] {
            for &a in &rows[..rows.len() - 1] {
                row_idx.extend(offsets[a]..offsets[a + 1]);
            }
            row_idx.extend(offsets[b]..=offsets[b] + cc);
            col_ptr.push(row_idx.len());
        }
    }
    (col_ptr, row_idx)
}

/// Every factor's slot: its variables in the new order, Jacobian columns, residual and
/// Jacobian offsets, and where each of its Hessian blocks lands.
struct FactorSlots {
    factors: Vec<FactorSlot>,
    residual_dim: usize,
    jacobian_len: usize,
}

impl FactorSlots {
    fn of(
        graph: &FactorGraph,
        factor_vars: Vec<(FactorId, Small<usize, 4>)>,
        inv: &[usize],
        dims: &[usize],
        upper: &[Vec<usize>],
    ) -> Self {
        // Position of row block a (a <= b) inside the columns of block b: a binary search in
        // the sorted row blocks and their prefix sums (a scan would be quadratic in a dense
        // column, such as the hub of a star).
        let prefix: Vec<Vec<usize>> = upper
            .iter()
            .map(|u| {
                let mut acc = 0;
                u.iter()
                    .map(|&x| {
                        let p = acc;
                        acc += dims[x];
                        p
                    })
                    .collect()
            })
            .collect();
        let rel = |a: usize, b: usize| -> usize {
            let i = upper[b]
                .binary_search(&a)
                .expect("the pattern holds every pair");
            prefix[b][i]
        };
        let mut factors = Vec::with_capacity(factor_vars.len());
        let (mut res_off, mut jac_off) = (0, 0);
        for (pos, (id, olds)) in factor_vars.into_iter().enumerate() {
            let f = graph.get(id).expect("live factor");
            let vars: Small<usize, 4> = olds.iter().map(|&o| inv[o]).collect();
            let mut cols = Small::new();
            let mut width = 0;
            for &v in &vars {
                cols.push(width);
                width += dims[v];
            }
            let rows = f.dim();
            let mut pairs = Small::new();
            for i in 0..vars.len() {
                for j in 0..vars.len() {
                    let (a, b) = (vars[i], vars[j]);
                    if a <= b {
                        pairs.push((i, j, rel(a, b)));
                    }
                }
            }
            factors.push(FactorSlot {
                id,
                pos,
                vars,
                cols,
                rows,
                width,
                res_off,
                jac_off,
                pairs,
            });
            res_off += rows;
            jac_off += rows * width;
        }
        Self {
            factors,
            residual_dim: res_off,
            jacobian_len: jac_off,
        }
    }
}
