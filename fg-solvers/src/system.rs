//! The linearised system: residuals and Jacobians of every factor in preallocated buffers,
//! the normal equations `H = JᵀJ`, `g = Jᵀr` (whitened, weighted, robust-reweighted), their
//! Jacobi scaling `H̃ = D^{-½} H D^{-½}` with `D = diag(H)`, damping, factorisation and step.

use std::time::Instant;

use fg_core::factor::evaluate_whitened;
use fg_core::{FactorGraph, GraphError, Values, ValuesError};
use serde::{Deserialize, Serialize};

use crate::error::{SolveError, Unconstrained};
use crate::linear::{Factorization, SparseCholesky};
use crate::report::PhaseTimes;
use crate::structure::{FactorSlot, Structure};

/// How Levenberg-Marquardt damps: `H + λ D` (Marquardt, `D = diag(H)` clamped to
/// `[min_diagonal, max_diagonal]`) or `H + λ I`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Damping {
    Marquardt,
    #[default]
    Isotropic,
}

pub struct LinearSystem {
    pub structure: Structure,
    residuals: Vec<f64>,
    jacobians: Vec<f64>,
    h: Vec<f64>,
    scaled: Vec<f64>,
    pub gradient: Vec<f64>,
    diag: Vec<f64>,
    inv_sqrt: Vec<f64>,
    damp: Vec<f64>,
    pub chol: SparseCholesky,
    pub symbolic_reused: bool,
}

impl LinearSystem {
    /// The system of `graph` linearised at `values` (see [`LinearSystem::new`]) with its
    /// cost, a direction no factor informs an error: how every solve begins.
    pub fn linearized(
        graph: &FactorGraph,
        values: &Values,
        cache: Option<LinearSystem>,
        kind: Factorization,
        times: &mut PhaseTimes,
    ) -> Result<(Self, f64), SolveError> {
        let mut sys = Self::new(graph, values, cache, kind, times)?;
        let t = Instant::now();
        let cost = sys.linearize(graph, values)?;
        times.linearize += t.elapsed().as_secs_f64();
        sys.check_structural(graph)?;
        Ok((sys, cost))
    }

    /// Builds buffers for `graph` over `values`, reusing `cache`'s symbolic factorisation when
    /// the sparsity pattern is unchanged.
    pub fn new(
        graph: &FactorGraph,
        values: &Values,
        cache: Option<LinearSystem>,
        kind: Factorization,
        times: &mut PhaseTimes,
    ) -> Result<Self, SolveError> {
        if graph.is_empty() {
            return Err(SolveError::Empty);
        }
        let t = Instant::now();
        // Same pattern under other keys (a sliding window's next step): keep everything.
        let cache = match cache {
            Some(mut c) => {
                if c.structure.try_rebind(graph, values) {
                    c.symbolic_reused = true;
                    times.structure += t.elapsed().as_secs_f64();
                    return Ok(c);
                }
                Some(c)
            }
            None => None,
        };
        let structure = Structure::new(graph, values)?;
        times.structure += t.elapsed().as_secs_f64();
        let t = Instant::now();
        let (chol, reused) = match cache {
            Some(c) if c.structure.same_pattern(&structure) => (c.chol, true),
            _ => (
                SparseCholesky::analyze(
                    structure.n_scalar(),
                    &structure.col_ptr,
                    &structure.row_idx,
                    kind,
                )
                .map_err(SolveError::Linear)?,
                false,
            ),
        };
        times.symbolic += t.elapsed().as_secs_f64();
        let n = structure.n_scalar();
        let nnz = structure.row_idx.len();
        Ok(Self {
            residuals: vec![0.0; structure.residual_dim],
            jacobians: vec![0.0; structure.jacobian_len],
            h: vec![0.0; nnz],
            scaled: vec![0.0; nnz],
            gradient: vec![0.0; n],
            diag: vec![0.0; n],
            inv_sqrt: vec![0.0; n],
            damp: vec![0.0; n],
            structure,
            chol,
            symbolic_reused: reused,
        })
    }

    /// Linearises every factor at `values` and assembles `H` and `g`; returns the cost.
    pub fn linearize(&mut self, graph: &FactorGraph, values: &Values) -> Result<f64, SolveError> {
        let s = &self.structure;
        let slots = &s.factors;
        let cost = if slots.len() < PARALLEL_MIN_FACTORS {
            linearize_chunk(
                slots,
                graph,
                values,
                &mut self.residuals,
                &mut self.jacobians,
                0,
                0,
            )?
        } else {
            let mid = slots.len() / 2;
            let (r0, j0) = (slots[mid].res_off, slots[mid].jac_off);
            let (r1, r2) = self.residuals.split_at_mut(r0);
            let (j1, j2) = self.jacobians.split_at_mut(j0);
            std::thread::scope(|sc| {
                let other =
                    sc.spawn(|| linearize_chunk(&slots[mid..], graph, values, r2, j2, r0, j0));
                let a = linearize_chunk(&slots[..mid], graph, values, r1, j1, 0, 0);
                let b = other
                    .join()
                    .unwrap_or_else(|p| std::panic::resume_unwind(p));
                Ok::<f64, SolveError>(a? + b?)
            })?
        };
        self.h.fill(0.0);
        self.gradient.fill(0.0);
        for slot in &s.factors {
            let m = slot.rows;
            let r = &self.residuals[slot.res_off..slot.res_off + m];
            let jac = &self.jacobians[slot.jac_off..slot.jac_off + m * slot.width];
            let (h, g) = (&mut self.h[..], &mut self.gradient[..]);
            match m {
                1 => accumulate_rows::<1>(s, slot, r, jac, h, g),
                2 => accumulate_rows::<2>(s, slot, r, jac, h, g),
                3 => accumulate_rows::<3>(s, slot, r, jac, h, g),
                6 => accumulate_rows::<6>(s, slot, r, jac, h, g),
                _ => accumulate_rows::<0>(s, slot, r, jac, h, g),
            }
        }
        for c in 0..s.n_scalar() {
            let d = self.h[s.col_ptr[c + 1] - 1];
            self.diag[c] = d;
            self.inv_sqrt[c] = if d > 0.0 { 1.0 / d.sqrt() } else { 0.0 };
        }
        Ok(cost)
    }

    /// Largest absolute gradient component.
    pub fn gradient_max(&self) -> f64 {
        self.gradient.iter().fold(0.0, |m, g| m.max(g.abs()))
    }

    /// Tangent directions with no information at all (`diag(H) = 0`).
    pub fn check_structural(&self, graph: &FactorGraph) -> Result<(), SolveError> {
        let cols: Vec<usize> = (0..self.diag.len())
            .filter(|&c| self.diag[c].is_nan() || self.diag[c] <= 0.0)
            .collect();
        if cols.is_empty() {
            Ok(())
        } else {
            Err(self.unconstrained(graph, &cols))
        }
    }

    pub(crate) fn unconstrained(&self, graph: &FactorGraph, cols: &[usize]) -> SolveError {
        let s = &self.structure;
        let mut vars: Vec<Unconstrained> = Vec::new();
        for &c in cols {
            let k = s.offsets.partition_point(|&o| o <= c) - 1;
            let dir = c - s.offsets[k];
            match vars.iter_mut().find(|u| u.key == s.keys[k]) {
                Some(u) => u.directions.push(dir),
                None => vars.push(Unconstrained {
                    key: s.keys[k],
                    directions: vec![dir],
                    factors: s.factors_around(graph, k),
                }),
            }
        }
        SolveError::Unconstrained { variables: vars }
    }

    /// Factorises `H̃ + λ D̃` (scaled space). `λ = 0` factorises the plain normal equations.
    pub fn factorize(
        &mut self,
        lambda: f64,
        damping: Damping,
        min_diag: f64,
        max_diag: f64,
    ) -> Result<(), usize> {
        let s = &self.structure;
        for c in 0..s.n_scalar() {
            let sc = self.inv_sqrt[c];
            for p in s.col_ptr[c]..s.col_ptr[c + 1] {
                self.scaled[p] = self.h[p] * sc * self.inv_sqrt[s.row_idx[p]];
            }
            let d = self.diag[c];
            self.damp[c] = match damping {
                Damping::Marquardt => d.clamp(min_diag, max_diag),
                Damping::Isotropic => 1.0,
            };
            if lambda > 0.0 {
                self.scaled[s.col_ptr[c + 1] - 1] += lambda * self.damp[c] / d;
            }
        }
        self.chol
            .factorize(&s.col_ptr, &s.row_idx, &self.scaled)
            .map_err(|e| e.column)
    }

    /// Scalar columns whose pivot is below `tol` (in the unit-diagonal scaling).
    pub fn deficient_columns(&self, tol: f64) -> Vec<usize> {
        self.chol
            .pivots()
            .enumerate()
            .filter(|(_, p)| p.is_nan() || *p <= tol)
            .map(|(c, _)| c)
            .collect()
    }

    /// The step `δ = −(H + λD)⁻¹ g` of the last factorisation, in tangent coordinates
    /// (elimination order).
    pub fn solve_step(&mut self, delta: &mut [f64]) {
        for (c, d) in delta.iter_mut().enumerate() {
            *d = -self.gradient[c] * self.inv_sqrt[c];
        }
        self.chol.solve_in_place(delta);
        for (c, d) in delta.iter_mut().enumerate() {
            *d *= self.inv_sqrt[c];
        }
    }

    /// Predicted decrease of the quadratic model for a step solving `(H + λD)δ = −g`:
    /// `−gᵀδ − ½δᵀHδ = ½(−gᵀδ + λ δᵀDδ)`.
    pub fn predicted_decrease(&self, delta: &[f64], lambda: f64) -> f64 {
        let mut gd = 0.0;
        let mut dd = 0.0;
        for ((d, g), w) in delta.iter().zip(&self.gradient).zip(&self.damp) {
            gd += g * d;
            dd += w * d * d;
        }
        0.5 * (-gd + lambda * dd)
    }

    /// `out = values ⊕ δ` (every variable retracted by its slice of `δ`), reusing `out`'s
    /// allocations.
    pub fn retract_into(
        &self,
        values: &Values,
        delta: &[f64],
        out: &mut Values,
    ) -> Result<(), ValuesError> {
        out.clone_from(values);
        for (k, &key) in self.structure.keys.iter().enumerate() {
            out.retract_key(key, &delta[self.structure.range(k)])?;
        }
        Ok(())
    }

    /// The graph's cost at `values` (two threads on large graphs).
    pub fn cost(&self, graph: &FactorGraph, values: &Values) -> Result<f64, SolveError> {
        let slots = &self.structure.factors;
        if slots.len() < PARALLEL_MIN_FACTORS {
            return cost_chunk(slots, graph, values);
        }
        let mid = slots.len() / 2;
        std::thread::scope(|sc| {
            let other = sc.spawn(|| cost_chunk(&slots[mid..], graph, values));
            let a = cost_chunk(&slots[..mid], graph, values);
            let b = other
                .join()
                .unwrap_or_else(|p| std::panic::resume_unwind(p));
            Ok(a? + b?)
        })
    }

    /// The upper triangle of `H` (CSC) as assembled by the last linearisation.
    pub fn hessian_upper(&self) -> (&[usize], &[usize], &[f64]) {
        (&self.structure.col_ptr, &self.structure.row_idx, &self.h)
    }

    /// `1/√diag(H)` of the last linearisation.
    pub fn inv_sqrt_diag(&self) -> &[f64] {
        &self.inv_sqrt
    }

    pub fn nnz_h(&self) -> usize {
        self.h.len()
    }
}

/// Graphs with fewer factors are linearised on one thread.
pub const PARALLEL_MIN_FACTORS: usize = 2000;

fn factor_error(
    slot: &FactorSlot,
    f: &dyn fg_core::Factor,
    source: fg_core::FactorError,
) -> SolveError {
    SolveError::Graph(GraphError::Factor {
        id: slot.id,
        kind: f.kind(),
        keys: fg_core::factor::format_keys(f.keys()),
        source,
    })
}

/// Linearises `slots` into buffers that start at residual offset `r0` and Jacobian offset `j0`.
fn linearize_chunk(
    slots: &[FactorSlot],
    graph: &FactorGraph,
    values: &Values,
    residuals: &mut [f64],
    jacobians: &mut [f64],
    r0: usize,
    j0: usize,
) -> Result<f64, SolveError> {
    let mut cost = 0.0;
    for slot in slots {
        let f = graph
            .get_hinted(slot.id, slot.pos)
            .expect("structure matches graph");
        let r = &mut residuals[slot.res_off - r0..slot.res_off - r0 + slot.rows];
        let j = &mut jacobians[slot.jac_off - j0..slot.jac_off - j0 + slot.rows * slot.width];
        cost += evaluate_whitened(f, values, r, Some(j)).map_err(|e| factor_error(slot, f, e))?;
    }
    Ok(cost)
}

fn cost_chunk(
    slots: &[FactorSlot],
    graph: &FactorGraph,
    values: &Values,
) -> Result<f64, SolveError> {
    let mut buf = [0.0; 64];
    let mut big = Vec::new();
    let mut cost = 0.0;
    for slot in slots {
        let f = graph
            .get_hinted(slot.id, slot.pos)
            .expect("structure matches graph");
        let r = if slot.rows <= buf.len() {
            &mut buf[..slot.rows]
        } else {
            big.resize(slot.rows, 0.0);
            &mut big[..]
        };
        cost += evaluate_whitened(f, values, r, None).map_err(|e| factor_error(slot, f, e))?;
    }
    Ok(cost)
}

/// A factor's Jacobian as columns of its `m` rows: fixed-size arrays for the common residual
/// sizes (the dot products unroll) or slices of any length. (Slices for every size measured
/// 4-10% more instructions per window step; one generic body, `linearize` 2-5% fewer than two
/// hand-written copies.)
trait Columns: Copy {
    type Col: Copy;
    /// Columns `start..start + n`.
    fn range(self, start: usize, n: usize) -> impl Iterator<Item = Self::Col>;
    fn dot(a: Self::Col, b: Self::Col) -> f64;
}

#[derive(Clone, Copy)]
struct Fixed<'a, const M: usize>(&'a [[f64; M]]);

impl<'a, const M: usize> Columns for Fixed<'a, M> {
    type Col = &'a [f64; M];
    #[inline(always)]
    fn range(self, start: usize, n: usize) -> impl Iterator<Item = Self::Col> {
        self.0[start..start + n].iter()
    }
    #[inline(always)]
    fn dot(a: Self::Col, b: Self::Col) -> f64 {
        let mut acc = 0.0;
        for k in 0..M {
            acc += a[k] * b[k];
        }
        acc
    }
}

/// Columns of `m ≥ 1` rows.
#[derive(Clone, Copy)]
struct Sliced<'a>(&'a [f64], usize);

impl<'a> Columns for Sliced<'a> {
    type Col = &'a [f64];
    #[inline(always)]
    fn range(self, start: usize, n: usize) -> impl Iterator<Item = Self::Col> {
        let m = self.1;
        self.0[start * m..(start + n) * m].chunks_exact(m)
    }
    #[inline(always)]
    fn dot(a: Self::Col, b: Self::Col) -> f64 {
        dot(a, b)
    }
}

/// Adds one factor's `Jᵀr` into `g` and its upper `JᵀJ` blocks into `H`, with its rows known
/// at compile time when it has `M > 0` of them.
fn accumulate_rows<const M: usize>(
    s: &Structure,
    slot: &FactorSlot,
    r: &[f64],
    jac: &[f64],
    h: &mut [f64],
    g: &mut [f64],
) {
    if M > 0 {
        if let (Some(r), (cols, [])) = (r.first_chunk::<M>(), jac.as_chunks::<M>()) {
            return accumulate(s, slot, Fixed(cols), r, h, g);
        }
    }
    if slot.rows > 0 {
        accumulate(s, slot, Sliced(jac, slot.rows), r, h, g)
    }
}

#[inline(always)]
fn accumulate<C: Columns>(
    s: &Structure,
    slot: &FactorSlot,
    cols: C,
    r: C::Col,
    h: &mut [f64],
    g: &mut [f64],
) {
    for (i, &a) in slot.vars.iter().enumerate() {
        let off = s.offsets[a];
        let gi = &mut g[off..off + s.dims[a]];
        for (gv, c) in gi.iter_mut().zip(cols.range(slot.cols[i], s.dims[a])) {
            *gv += C::dot(c, r);
        }
    }
    for &(i, j, rel) in slot.pairs.iter() {
        let (a, b) = (slot.vars[i], slot.vars[j]);
        let (da, db) = (s.dims[a], s.dims[b]);
        for (cc, jc) in cols.range(slot.cols[j], db).enumerate() {
            let start = s.col_ptr[s.offsets[b] + cc] + rel;
            let rows = if a == b { cc + 1 } else { da };
            for (hv, c) in h[start..start + rows]
                .iter_mut()
                .zip(cols.range(slot.cols[i], da))
            {
                *hv += C::dot(c, jc);
            }
        }
    }
}

/// Dot product with four independent accumulators (vectorisable; `m` is small but the
/// marginal priors have up to a few dozen rows).
#[inline]
pub(crate) fn dot(a: &[f64], b: &[f64]) -> f64 {
    let n = a.len().min(b.len());
    let (a, b) = (&a[..n], &b[..n]);
    if n < 4 {
        return a.iter().zip(b).map(|(x, y)| x * y).sum();
    }
    let mut acc = [0.0; 4];
    let (ca, cb) = (a.chunks_exact(4), b.chunks_exact(4));
    let (ra, rb) = (ca.remainder(), cb.remainder());
    for (x, y) in ca.zip(cb) {
        for k in 0..4 {
            acc[k] += x[k] * y[k];
        }
    }
    let tail: f64 = ra.iter().zip(rb).map(|(x, y)| x * y).sum();
    (acc[0] + acc[1]) + (acc[2] + acc[3]) + tail
}

/// `‖x‖₂`.
pub fn norm(x: &[f64]) -> f64 {
    x.iter().map(|v| v * v).sum::<f64>().sqrt()
}

impl LinearSystem {
    /// `x = H⁻¹ b` in place with the last (undamped) factorisation.
    pub fn solve_unit(&mut self, b: &mut [f64]) {
        self.solve_unit_many(b, 1);
    }

    /// `X = H⁻¹ B` in place for the `k` columns of the column-major `n × k` `b`.
    pub fn solve_unit_many(&mut self, b: &mut [f64], k: usize) {
        let n = self.inv_sqrt.len();
        if n == 0 {
            return;
        }
        for col in b.chunks_exact_mut(n) {
            for (v, s) in col.iter_mut().zip(&self.inv_sqrt) {
                *v *= s;
            }
        }
        self.chol.solve_many_in_place(b, k);
        for col in b.chunks_exact_mut(n) {
            for (v, s) in col.iter_mut().zip(&self.inv_sqrt) {
                *v *= s;
            }
        }
    }
}
