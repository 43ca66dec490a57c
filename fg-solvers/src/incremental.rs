//! An incremental fixed-lag smoother. The window's normal equations stay factorised between
//! updates, `H = L Lᵀ` in dense blocks `L_ij` by step (oldest first, so `i ≥ j` are steps),
//! and an update redoes only what changed, with iSAM2's fluid relinearisation:
//!
//! - a variable is relinearised when its offset from the linearisation point,
//!   `δ = local(x̄, x)`, exceeds `relinearize_threshold` in any component (`‖δ‖∞`): `x̄ ← x̄ ⊕ δ`
//!   and the factors touching it are linearised again; the others keep `H_f = JᵀJ`,
//!   `g_f = Jᵀr` (whitened, robust-reweighted) from their linearisation point;
//! - block columns of `L` from the oldest step that changed onwards are refactorised
//!   (left-looking), `y = L⁻¹(−g)` likewise;
//! - a leaving step `M` becomes a prior on its Markov blanket `B` read off the factor:
//!   `Λ = Σ_{f∋M} H_f|_BB − L_BM L_BMᵀ`, `γ = Σ_{f∋M} g_f|_B + L_BM y_M` (the Schur complement
//!   of [`crate::marginalization`]); the rest of `L` and `y` stays as it is;
//! - `δ = L⁻ᵀ y` over the whole window and `x = x̄ ⊕ δ`.
//!
//! With `relinearize_threshold = 0` and `relinearize_skip = 1` every variable that moved is
//! relinearised at each update, which makes an update one Gauss-Newton iteration of
//! [`crate::FixedLagSmoother`] where that iteration is accepted (the batch solver keeps the old
//! values when the cost rises; this smoother, like iSAM2, does not evaluate the nonlinear cost
//! unless `reject_cost_increase` asks it to, and then follows the batch window exactly).
//! `max_iterations > 1` repeats relinearise-and-solve within an update (Gauss-Newton).

use std::collections::{BTreeMap, HashMap};
use std::hash::BuildHasherDefault;
use std::time::Instant;

use faer::dyn_stack::{MemBuffer, MemStack};
use faer::linalg::cholesky::llt::factor::{
    cholesky_in_place, cholesky_in_place_scratch, LltError, LltRegularization,
};
use faer::linalg::matmul::matmul;
use faer::linalg::triangular_solve::{
    solve_lower_triangular_in_place, solve_upper_triangular_in_place,
};
use faer::{Accum, MatMut, MatRef, Par};
use fg_core::factor::{format_keys, linearize_sized};
use fg_core::values::KeyHasher;
use fg_core::{Factor, FactorGraph, FactorId, GraphError, Key, KeyMap, Value, Values};
use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};

use crate::error::{SolveError, Unconstrained};
use crate::marginalization::{prior_from_information, Marginalized};
use crate::system::dot;
use fg_factors::linearized_prior::PriorJacobian;

/// Settings of the incremental smoother.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct IncrementalSettings {
    /// Relinearise a variable when `‖local(x̄, x)‖∞` exceeds this (tangent units: rad, m).
    /// `0` relinearises every variable that moved. The defaults are iSAM2's (0.1, every 10th
    /// update).
    pub relinearize_threshold: f64,
    /// Check for relinearisation at every `relinearize_skip`-th update only (iSAM2's
    /// `relinearizeSkip`; 1 checks at every update).
    pub relinearize_skip: usize,
    /// Solves per update: after the first, the variables beyond the threshold are relinearised
    /// and the window re-solved, until none is or this many solves are done (1: iSAM2's one
    /// step per update; with threshold 0, Gauss-Newton to convergence).
    pub max_iterations: usize,
    /// Evaluate the nonlinear cost around every solve and undo a solve that raises it, which
    /// ends the update (the batch Gauss-Newton's rule); off, like iSAM2, by default.
    pub reject_cost_increase: bool,
    /// A pivot `L_pp² ≤ rank_tolerance · H_pp` marks an undetermined direction; marginal priors
    /// keep the eigen-directions above `rank_tolerance · λ_max`.
    pub rank_tolerance: f64,
    /// The Jacobian of the marginal priors (`exact` or the gauge-consistent `transported`); set
    /// by the caller, not read from the settings' text.
    #[serde(skip)]
    pub prior_jacobian: PriorJacobian,
}

impl Default for IncrementalSettings {
    fn default() -> Self {
        Self {
            relinearize_threshold: 0.1,
            relinearize_skip: 10,
            max_iterations: 1,
            reject_cost_increase: false,
            rank_tolerance: 1e-12,
            prior_jacobian: PriorJacobian::Exact,
        }
    }
}

impl IncrementalSettings {
    pub fn validate(&self) -> Result<(), String> {
        for (name, v) in [
            ("relinearize_threshold", self.relinearize_threshold),
            ("rank_tolerance", self.rank_tolerance),
        ] {
            if !v.is_finite() || v < 0.0 {
                return Err(format!("{name} must be finite and ≥ 0, got {v}"));
            }
        }
        if self.relinearize_skip == 0 {
            return Err("relinearize_skip must be at least 1".into());
        }
        if self.max_iterations == 0 {
            return Err("max_iterations must be at least 1".into());
        }
        Ok(())
    }
}

/// What one update did.
#[derive(Debug, Default, Clone)]
pub struct IncrementalReport {
    /// Variables relinearised (their offset exceeded the threshold).
    pub relinearized: usize,
    /// Factors linearised (new ones and those around relinearised variables).
    pub linearized: usize,
    /// Block columns of `L` refactorised (summed over the solves), of `blocks`.
    pub refactored: usize,
    /// Solves done (at most `max_iterations`).
    pub iterations: usize,
    /// A solve raised the cost and was undone (`reject_cost_increase`).
    pub rejected: bool,
    pub blocks: usize,
    pub marginalized: Vec<Marginalized>,
    /// `Σ` of the factors' costs at their linearisation points.
    pub linearized_cost: f64,
    /// Wall time of the whole update.
    pub seconds: f64,
}

struct Var {
    step: usize,
    /// Offset in its block.
    off: usize,
    dim: usize,
    factors: Vec<FactorId>,
}

/// A factor's cached linearisation at `x̄`.
struct Lin {
    /// `JᵀJ`, `w × w` column-major (`w` the factor's tangent width).
    h: Vec<f64>,
    /// `Jᵀr`.
    g: Vec<f64>,
    cost: f64,
    stale: bool,
    /// Oldest and newest step of its variables.
    lo: usize,
    hi: usize,
}

/// One step's variables: a block column of `L`.
struct Block {
    step: usize,
    keys: Vec<Key>,
    dim: usize,
    /// `L_jj` (`dim × dim`, column-major, lower triangle).
    diag: Vec<f64>,
    /// Steps `i` of the nonzero blocks `L_ij` below the diagonal, increasing.
    rows: Vec<usize>,
    /// `U_ji = L_ijᵀ` per row (`dim × dim_i`, column-major: the triangular solves that make
    /// them have contiguous right-hand sides).
    right: Vec<Vec<f64>>,
    /// Positions `k < j` with this block among their rows (valid after `symbolic`).
    deps: Vec<usize>,
    y: Vec<f64>,
    delta: Vec<f64>,
    /// Factors whose newest step is this one.
    newest_of: Vec<FactorId>,
}

impl Block {
    fn new(step: usize) -> Self {
        Self {
            step,
            keys: Vec::new(),
            dim: 0,
            diag: Vec::new(),
            rows: Vec::new(),
            right: Vec::new(),
            deps: Vec::new(),
            y: Vec::new(),
            delta: Vec::new(),
            newest_of: Vec::new(),
        }
    }
}

type IdMap<V> = HashMap<FactorId, V, BuildHasherDefault<KeyHasher>>;

pub struct IncrementalSmoother {
    pub settings: IncrementalSettings,
    /// Window length in steps.
    pub lag: usize,
    graph: FactorGraph,
    lins: IdMap<Lin>,
    stale: Vec<FactorId>,
    vars: KeyMap<Var>,
    /// `x̄`.
    linearization: Values,
    /// `x̄ ⊕ δ`.
    values: Values,
    /// Oldest first.
    blocks: Vec<Block>,
    /// Pairs of steps `(older, newer)` sharing a factor, with the number of such factors.
    pairs: BTreeMap<(usize, usize), usize>,
    symbolic_stale: bool,
    /// Oldest step whose column of `L` must be refactorised.
    dirty: Option<usize>,
    residual: Vec<f64>,
    jacobian: Vec<f64>,
    chol_mem: MemBuffer,
    chol_mem_dim: usize,
    /// Updates so far.
    updates: usize,
    /// `L` is a complete factorisation (false from the start of an assembly to the end of a
    /// successful factorisation).
    factor_valid: bool,
    /// The newest step inserted.
    last: Option<usize>,
}

impl IncrementalSmoother {
    pub fn new(settings: IncrementalSettings, lag: usize) -> Result<Self, SolveError> {
        settings.validate().map_err(SolveError::Settings)?;
        Ok(Self {
            settings,
            lag: lag.max(1),
            graph: FactorGraph::new(),
            lins: IdMap::default(),
            stale: Vec::new(),
            vars: KeyMap::default(),
            linearization: Values::new(),
            values: Values::new(),
            blocks: Vec::new(),
            pairs: BTreeMap::new(),
            symbolic_stale: false,
            dirty: None,
            residual: Vec::new(),
            jacobian: Vec::new(),
            chol_mem: MemBuffer::new(cholesky_in_place_scratch::<f64>(
                0,
                Par::Seq,
                Default::default(),
            )),
            chol_mem_dim: 0,
            updates: 0,
            factor_valid: false,
            last: None,
        })
    }

    /// The estimate `x̄ ⊕ δ` of the window's variables.
    pub fn values(&self) -> &Values {
        &self.values
    }

    /// The linearisation points `x̄`.
    pub fn linearization(&self) -> &Values {
        &self.linearization
    }

    /// The window's factors (marginal priors included).
    pub fn graph(&self) -> &FactorGraph {
        &self.graph
    }

    /// The newest step given to [`insert`](Self::insert) or [`update`](Self::update), with or
    /// without variables (step `usize::MAX`, for variables that never leave, is not counted).
    pub fn newest(&self) -> Option<usize> {
        self.last
    }

    /// The oldest step the window keeps when `newest` is the newest: `newest + 1 − lag`.
    pub fn first_kept(&self, newest: usize) -> usize {
        newest.saturating_add(1).saturating_sub(self.lag)
    }

    /// Keys of the steps in the window, oldest first.
    pub fn window(&self) -> impl Iterator<Item = &Vec<Key>> {
        self.blocks.iter().map(|b| &b.keys)
    }

    /// Adds one step after the newest, moves the window and solves.
    pub fn update(
        &mut self,
        new_values: Vec<(Key, Value)>,
        new_factors: Vec<Box<dyn Factor>>,
    ) -> Result<IncrementalReport, SolveError> {
        let start = Instant::now();
        let step = self.newest().map_or(0, |s| s + 1);
        if step == usize::MAX {
            return Err(SolveError::Linear(
                "step usize::MAX is reserved for variables that never leave".into(),
            ));
        }
        self.insert(step, new_values, new_factors)?;
        let mut report = self.advance(step)?;
        report.seconds = start.elapsed().as_secs_f64();
        Ok(report)
    }

    /// Adds variables that belong to `step` (a value for a key already in the window
    /// re-initialises it) and factors on any variables of the window.
    pub fn insert(
        &mut self,
        step: usize,
        new_values: Vec<(Key, Value)>,
        new_factors: Vec<Box<dyn Factor>>,
    ) -> Result<(), SolveError> {
        if step != usize::MAX {
            self.last = Some(self.last.map_or(step, |l| l.max(step)));
        }
        for (k, v) in new_values {
            if v.dim() == 0 {
                return Err(SolveError::Linear(format!(
                    "{k}: a variable needs at least one tangent dimension"
                )));
            }
            if let Some(var) = self.vars.get(&k) {
                if v.dim() != var.dim {
                    return Err(SolveError::Linear(format!(
                        "{k}: re-initialised with a {}-dimensional value, it has {}",
                        v.dim(),
                        var.dim
                    )));
                }
                let (s, off, dim) = (var.step, var.off, var.dim);
                let ids = var.factors.clone();
                self.mark_stale(&ids);
                let p = self.pos(s).expect("block of a variable");
                self.blocks[p].delta[off..off + dim].fill(0.0);
                self.linearization.set_value(k, v.clone());
                self.values.set_value(k, v);
                continue;
            }
            let p = match self.blocks.binary_search_by_key(&step, |b| b.step) {
                Ok(p) => {
                    if !self.blocks[p].diag.is_empty() {
                        // A factorised block's layout changes: refactorise everything (rare:
                        // late data).
                        let first = self.blocks[0].step;
                        self.mark_dirty(first);
                        self.symbolic_stale = true;
                        self.factor_valid = false;
                    }
                    p
                }
                Err(p) => {
                    self.blocks.insert(p, Block::new(step));
                    self.symbolic_stale = true;
                    p
                }
            };
            let b = &mut self.blocks[p];
            let d = v.dim();
            self.vars.insert(
                k,
                Var {
                    step,
                    off: b.dim,
                    dim: d,
                    factors: Vec::new(),
                },
            );
            b.keys.push(k);
            b.dim += d;
            b.delta.resize(b.dim, 0.0);
            b.y.resize(b.dim, 0.0);
            self.linearization.set_value(k, v.clone());
            self.values.set_value(k, v);
        }
        for f in new_factors {
            self.add_factor(f)?;
        }
        Ok(())
    }

    fn add_factor(&mut self, f: Box<dyn Factor>) -> Result<FactorId, SolveError> {
        let keys = f.keys().to_vec();
        if keys.is_empty() {
            return Err(SolveError::Linear(format!("factor {}: no keys", f.kind())));
        }
        let (mut lo, mut hi) = (usize::MAX, 0);
        for (i, &k) in keys.iter().enumerate() {
            if keys[..i].contains(&k) {
                return Err(SolveError::DuplicateKey {
                    factor: format!("{} [{}]", f.kind(), format_keys(&keys)),
                    key: k,
                });
            }
            let var = self.vars.get(&k).ok_or_else(|| SolveError::MissingValue {
                key: k,
                factor: format!("{} [{}]", f.kind(), format_keys(&keys)),
            })?;
            lo = lo.min(var.step);
            hi = hi.max(var.step);
        }
        let id = self.graph.add(f)?;
        let mut steps: Vec<usize> = keys.iter().map(|k| self.vars[k].step).collect();
        steps.sort_unstable();
        steps.dedup();
        for (i, &a) in steps.iter().enumerate() {
            for &b in &steps[i + 1..] {
                *self.pairs.entry((a, b)).or_insert(0) += 1;
                self.symbolic_stale = true;
            }
        }
        for k in &keys {
            self.vars.get_mut(k).expect("checked").factors.push(id);
        }
        let p = self.pos(hi).expect("block of a variable");
        self.blocks[p].newest_of.push(id);
        self.lins.insert(
            id,
            Lin {
                h: Vec::new(),
                g: Vec::new(),
                cost: 0.0,
                stale: true,
                lo,
                hi,
            },
        );
        self.stale.push(id);
        Ok(id)
    }

    fn remove_factors(&mut self, ids: &[FactorId]) {
        for &id in ids {
            let Some(lin) = self.lins.remove(&id) else {
                continue;
            };
            let keys = self
                .graph
                .get(id)
                .map(|f| f.keys().to_vec())
                .unwrap_or_default();
            let mut steps: Vec<usize> = Vec::new();
            for k in &keys {
                if let Some(v) = self.vars.get_mut(k) {
                    v.factors.retain(|&f| f != id);
                    steps.push(v.step);
                }
            }
            steps.sort_unstable();
            steps.dedup();
            for (i, &a) in steps.iter().enumerate() {
                for &b in &steps[i + 1..] {
                    if let Some(c) = self.pairs.get_mut(&(a, b)) {
                        *c -= 1;
                        if *c == 0 {
                            self.pairs.remove(&(a, b));
                        }
                    }
                    self.symbolic_stale = true;
                }
            }
            if let Some(p) = self.pos(lin.hi) {
                self.blocks[p].newest_of.retain(|&f| f != id);
            }
        }
        self.graph.remove_all(ids);
    }

    fn mark_stale(&mut self, ids: &[FactorId]) {
        for id in ids {
            if let Some(l) = self.lins.get_mut(id) {
                if !l.stale {
                    l.stale = true;
                    self.stale.push(*id);
                }
            }
        }
    }

    fn pos(&self, step: usize) -> Option<usize> {
        self.blocks.binary_search_by_key(&step, |b| b.step).ok()
    }

    fn mark_dirty(&mut self, step: usize) {
        self.dirty = Some(self.dirty.map_or(step, |d| d.min(step)));
    }

    /// Marginalises the steps older than `newest + 1 − lag`, relinearises and solves.
    pub fn advance(&mut self, newest: usize) -> Result<IncrementalReport, SolveError> {
        let start = Instant::now();
        let first_kept = self.first_kept(newest);
        // iSAM2: checked at updates skip, 2·skip, … (the first has nothing to relinearise).
        self.updates += 1;
        let check = self.updates.is_multiple_of(self.settings.relinearize_skip);
        let mut report = IncrementalReport {
            relinearized: if check { self.relinearize() } else { 0 },
            ..Default::default()
        };
        loop {
            self.refresh(&mut report)?;
            match self.blocks.first() {
                Some(b) if b.step < first_kept && self.blocks.len() > 1 => {
                    let m = self.marginalize_first()?;
                    report.marginalized.push(m);
                }
                Some(b) if b.step < first_kept => {
                    // Nothing is left to carry the information: drop the step.
                    let keys = b.keys.clone();
                    let ids: Vec<FactorId> = self.lins.keys().copied().collect();
                    self.remove_factors(&ids);
                    for k in keys {
                        self.vars.remove(&k);
                        self.values.remove(k);
                        self.linearization.remove(k);
                    }
                    self.blocks.clear();
                    self.pairs.clear();
                }
                _ => break,
            }
        }
        report.iterations = 1;
        if !self.solve_checked()? {
            report.rejected = true;
        }
        // Further Gauss-Newton passes: relinearise what moved beyond the threshold and re-solve.
        while !report.rejected && report.iterations < self.settings.max_iterations {
            let moved = self.relinearize();
            if moved == 0 {
                break;
            }
            report.relinearized += moved;
            self.refresh(&mut report)?;
            report.iterations += 1;
            if !self.solve_checked()? {
                report.rejected = true;
            }
        }
        report.blocks = self.blocks.len();
        report.linearized_cost = self.lins.values().map(|l| l.cost).sum();
        report.seconds = start.elapsed().as_secs_f64();
        Ok(report)
    }

    /// Back substitution; with `reject_cost_increase`, undone (and `false` returned) when the
    /// nonlinear cost rises.
    fn solve_checked(&mut self) -> Result<bool, SolveError> {
        if !self.settings.reject_cost_increase {
            self.back_substitute();
            return Ok(true);
        }
        let before = self.graph.error(&self.values)?;
        let deltas: Vec<Vec<f64>> = self.blocks.iter().map(|b| b.delta.clone()).collect();
        let values = self.values.clone();
        self.back_substitute();
        let after = self.graph.error(&self.values)?;
        if after > before {
            for (b, d) in self.blocks.iter_mut().zip(deltas) {
                b.delta = d;
            }
            self.values = values;
            return Ok(false);
        }
        Ok(true)
    }

    /// Linearises the stale factors, updates the pattern and refactorises what is dirty.
    fn refresh(&mut self, report: &mut IncrementalReport) -> Result<(), SolveError> {
        report.linearized += self.linearize_stale()?;
        if self.symbolic_stale {
            self.symbolic();
        }
        if let Some(d) = self.dirty {
            let p = self.blocks.partition_point(|b| b.step < d);
            report.refactored += self.blocks.len() - p;
            self.factor_valid = false;
            self.assemble(p);
            self.factorize(p)?;
            self.factor_valid = true;
            self.dirty = None;
        }
        Ok(())
    }

    /// Moves `x̄` to `x` for the variables whose `‖δ‖∞` exceeds the threshold.
    fn relinearize(&mut self) -> usize {
        let thr = self.settings.relinearize_threshold;
        let mut moved = Vec::new();
        for b in &mut self.blocks {
            for &k in &b.keys {
                let v = &self.vars[&k];
                let d = &mut b.delta[v.off..v.off + v.dim];
                if d.iter().any(|x| x.abs() > thr) {
                    // x̄ ⊕ δ is the estimate already.
                    if let Ok(x) = self.values.value(k) {
                        self.linearization.set_value(k, x.clone());
                    }
                    d.fill(0.0);
                    moved.push(k);
                }
            }
        }
        for k in &moved {
            let ids = self.vars[k].factors.clone();
            self.mark_stale(&ids);
        }
        moved.len()
    }

    /// Linearises the stale factors at `x̄`; returns how many.
    fn linearize_stale(&mut self) -> Result<usize, SolveError> {
        let ids = std::mem::take(&mut self.stale);
        let mut n = 0;
        for (i, &id) in ids.iter().enumerate() {
            let Some(lin) = self.lins.get_mut(&id) else {
                continue;
            };
            if !lin.stale {
                continue;
            }
            let f = self.graph.get(id).expect("live factor");
            let w: usize = f.keys().iter().map(|k| self.vars[k].dim).sum();
            let m = f.dim();
            self.residual.resize(m, 0.0);
            self.jacobian.resize(m * w, 0.0);
            let cost = linearize_sized(
                f,
                &self.linearization,
                &mut self.residual,
                &mut self.jacobian,
            );
            let cost = match cost {
                Ok(c) => c,
                Err(source) => {
                    let e = SolveError::Graph(GraphError::Factor {
                        id,
                        kind: f.kind(),
                        keys: format_keys(f.keys()),
                        source,
                    });
                    // Keep what is still to do for the next attempt.
                    self.stale.extend_from_slice(&ids[i..]);
                    return Err(e);
                }
            };
            lin.h.resize(w * w, 0.0);
            lin.g.resize(w, 0.0);
            let (r, j) = (&self.residual[..m], &self.jacobian[..m * w]);
            let col = |c: usize| &j[c * m..(c + 1) * m];
            for b in 0..w {
                lin.g[b] = dot(col(b), r);
                for a in b..w {
                    let v = dot(col(a), col(b));
                    lin.h[b * w + a] = v;
                    lin.h[a * w + b] = v;
                }
            }
            lin.cost = cost;
            lin.stale = false;
            let lo = lin.lo;
            self.mark_dirty(lo);
            n += 1;
        }
        Ok(n)
    }

    /// Block fill of `L` from the step pairs; columns whose rows changed become dirty.
    fn symbolic(&mut self) {
        let n = self.blocks.len();
        let mut rows: Vec<Vec<usize>> = vec![Vec::new(); n];
        for &(a, b) in self.pairs.keys() {
            if let (Some(pa), Some(pb)) = (self.pos(a), self.pos(b)) {
                rows[pa].push(pb);
            }
        }
        for j in 0..n {
            rows[j].sort_unstable();
            rows[j].dedup();
            if let Some((&parent, rest)) = rows[j].split_first() {
                let rest = rest.to_vec();
                rows[parent].extend(rest);
            }
        }
        let mut deps: Vec<Vec<usize>> = vec![Vec::new(); n];
        for (j, r) in rows.iter().enumerate() {
            for &i in r {
                deps[i].push(j);
            }
        }
        let mut dirty = None;
        for (j, (r, d)) in rows.into_iter().zip(deps).enumerate() {
            let steps: Vec<usize> = r.iter().map(|&i| self.blocks[i].step).collect();
            let b = &mut self.blocks[j];
            b.deps = d;
            if steps != b.rows || b.diag.len() != b.dim * b.dim {
                b.rows = steps;
                b.right = vec![Vec::new(); b.rows.len()];
                dirty.get_or_insert(b.step);
            }
        }
        if let Some(d) = dirty {
            self.mark_dirty(d);
        }
        self.symbolic_stale = false;
    }

    /// The joint covariance of `keys` (in that order) from the factor of the last solve:
    /// `H⁻¹ = L⁻ᵀ L⁻¹` on unit columns, in the tangent at the linearisation points `x̄`
    /// (right perturbations, the canonical chart). Factors and variables added since that solve
    /// are not in it; a key that is not is an error.
    pub fn joint_covariance(&self, keys: &[Key]) -> Result<DMatrix<f64>, SolveError> {
        let stale = || {
            SolveError::Linear(
                "the window has no current factorisation (none yet, or a solved step gained \
                 variables): call advance first"
                    .into(),
            )
        };
        if !self.factor_valid {
            return Err(stale());
        }
        let in_factor = |b: &Block| b.dim > 0 && b.diag.len() == b.dim * b.dim;
        let mut cols: Vec<(usize, usize)> = Vec::new();
        for &k in keys {
            let v = self.vars.get(&k).ok_or_else(|| {
                SolveError::Linear(format!("key {k} is not a variable of the window"))
            })?;
            let p = self.pos(v.step).expect("block of a variable");
            if !in_factor(&self.blocks[p]) || v.off + v.dim > self.blocks[p].dim {
                return Err(SolveError::Linear(format!(
                    "key {k} was added after the last solve"
                )));
            }
            cols.extend((0..v.dim).map(|c| (p, v.off + c)));
        }
        let m = cols.len();
        // Y = L⁻¹ E, then X = L⁻ᵀ Y, block by block (m right-hand sides, `dim_j × m` each).
        let mut x: Vec<Vec<f64>> = self
            .blocks
            .iter()
            .map(|b| vec![0.0; if in_factor(b) { b.dim * m } else { 0 }])
            .collect();
        for (c, &(p, r)) in cols.iter().enumerate() {
            let nj = self.blocks[p].dim;
            x[p][c * nj + r] = 1.0;
        }
        // Dependencies from the rows (steps), valid even if blocks were inserted since.
        let mut deps: Vec<Vec<usize>> = vec![Vec::new(); self.blocks.len()];
        for (k, b) in self.blocks.iter().enumerate().filter(|(_, b)| in_factor(b)) {
            for &s in &b.rows {
                deps[self.pos(s).ok_or_else(stale)?].push(k);
            }
        }
        for (j, (b, dj)) in self.blocks.iter().zip(&deps).enumerate() {
            if !in_factor(b) {
                continue;
            }
            let nj = b.dim;
            let (done, rest) = x.split_at_mut(j);
            let mut yj = MatMut::from_column_major_slice_mut(&mut rest[0], nj, m);
            for &k in dj {
                let bk = &self.blocks[k];
                let r = bk.rows.binary_search(&b.step).map_err(|_| stale())?;
                let ukj = MatRef::from_column_major_slice(&bk.right[r], bk.dim, nj);
                let yk = MatRef::from_column_major_slice(&done[k], bk.dim, m);
                matmul(yj.as_mut(), Accum::Add, ukj.transpose(), yk, -1.0, Par::Seq);
            }
            let l = MatRef::from_column_major_slice(&b.diag, nj, nj);
            solve_lower_triangular_in_place(l, yj, Par::Seq);
        }
        for j in (0..self.blocks.len()).rev() {
            let b = &self.blocks[j];
            if !in_factor(b) {
                continue;
            }
            let nj = b.dim;
            let (head, tail) = x.split_at_mut(j + 1);
            let mut xj = MatMut::from_column_major_slice_mut(&mut head[j], nj, m);
            for (ri, &si) in b.rows.iter().enumerate() {
                let i = self.pos(si).ok_or_else(stale)?;
                let bi = &self.blocks[i];
                let uji = MatRef::from_column_major_slice(&b.right[ri], nj, bi.dim);
                let xi = MatRef::from_column_major_slice(&tail[i - j - 1], bi.dim, m);
                matmul(xj.as_mut(), Accum::Add, uji, xi, -1.0, Par::Seq);
            }
            let l = MatRef::from_column_major_slice(&b.diag, nj, nj);
            solve_upper_triangular_in_place(l.transpose(), xj, Par::Seq);
        }
        let out = DMatrix::from_fn(m, m, |a, c| {
            let (p, r) = cols[a];
            x[p][c * self.blocks[p].dim + r]
        });
        Ok((&out + out.transpose()) * 0.5)
    }

    /// Writes `H` into the columns of `L` from position `p` on, and `−g` into `y`.
    fn assemble(&mut self, p: usize) {
        let n = self.blocks.len();
        for j in p..n {
            let dim = self.blocks[j].dim;
            let dims: Vec<usize> = self.blocks[j]
                .rows
                .iter()
                .map(|&s| self.blocks[self.pos(s).expect("row block")].dim)
                .collect();
            let b = &mut self.blocks[j];
            b.diag.clear();
            b.diag.resize(dim * dim, 0.0);
            for (blk, di) in b.right.iter_mut().zip(dims) {
                blk.clear();
                blk.resize(di * dim, 0.0);
            }
            b.y.clear();
            b.y.resize(dim, 0.0);
        }
        // (position, offset in block, dimension, column in the factor) per key.
        let mut at: Vec<(usize, usize, usize, usize)> = Vec::new();
        for j in p..n {
            for fi in 0..self.blocks[j].newest_of.len() {
                let id = self.blocks[j].newest_of[fi];
                let f = self.graph.get(id).expect("live factor");
                let lin = &self.lins[&id];
                at.clear();
                let mut c = 0;
                for k in f.keys() {
                    let v = &self.vars[k];
                    let pos = self.pos(v.step).expect("block of a variable");
                    at.push((pos, v.off, v.dim, c));
                    c += v.dim;
                }
                let w = c;
                for &(pa, oa, da, ca) in &at {
                    if pa < p {
                        continue;
                    }
                    let y = &mut self.blocks[pa].y[oa..oa + da];
                    for (yv, gv) in y.iter_mut().zip(&lin.g[ca..ca + da]) {
                        *yv -= gv;
                    }
                }
                for &(pb, ob, db, cb) in &at {
                    if pb < p {
                        continue;
                    }
                    for &(pa, oa, da, ca) in &at {
                        if pa < pb {
                            continue;
                        }
                        // H_ab into L_bb (column q of b, rows of a), or H_ba into
                        // U_ba = A_ba (column r of a, rows of b).
                        let (dst, ld, cols, src_col, src_row, dst_col, dst_row, len) = if pa == pb {
                            let blk = &mut self.blocks[pb];
                            let ld = blk.dim;
                            (&mut blk.diag, ld, db, cb, ca, ob, oa, da)
                        } else {
                            let step_a = self.blocks[pa].step;
                            let blk = &mut self.blocks[pb];
                            let r = blk.rows.binary_search(&step_a).expect("pattern covers H");
                            let ld = blk.dim;
                            (&mut blk.right[r], ld, da, ca, cb, oa, ob, db)
                        };
                        for q in 0..cols {
                            let s0 = (src_col + q) * w + src_row;
                            let d0 = (dst_col + q) * ld + dst_row;
                            for (x, s) in dst[d0..d0 + len].iter_mut().zip(&lin.h[s0..s0 + len]) {
                                *x += s;
                            }
                        }
                    }
                }
            }
        }
    }

    /// Left-looking block Cholesky of the columns from position `p` on, with the forward
    /// substitution `y_j ← L_jj⁻¹ (y_j − Σ_k L_jk y_k)`.
    fn factorize(&mut self, p: usize) -> Result<(), SolveError> {
        let n = self.blocks.len();
        for j in p..n {
            let (done, rest) = self.blocks.split_at_mut(j);
            let b = &mut rest[0];
            let nj = b.dim;
            if nj == 0 {
                continue;
            }
            let h_diag: Vec<f64> = (0..nj).map(|c| b.diag[c * nj + c]).collect();
            for &k in &b.deps {
                let bk = &done[k];
                let nk = bk.dim;
                let r = bk.rows.binary_search(&b.step).expect("dependency row");
                // U_kj = L_jkᵀ: L_jj −= U_kjᵀ U_kj, U_ji −= U_kjᵀ U_ki, y_j −= U_kjᵀ y_k.
                let ukj = MatRef::from_column_major_slice(&bk.right[r], nk, nj);
                let d = MatMut::from_column_major_slice_mut(&mut b.diag, nj, nj);
                matmul(d, Accum::Add, ukj.transpose(), ukj, -1.0, Par::Seq);
                for (ri, &si) in b.rows.iter().enumerate() {
                    if let Ok(rk) = bk.rows.binary_search(&si) {
                        let uki = &bk.right[rk];
                        let ni = uki.len() / nk;
                        let uki = MatRef::from_column_major_slice(uki, nk, ni);
                        let uji = MatMut::from_column_major_slice_mut(&mut b.right[ri], nj, ni);
                        matmul(uji, Accum::Add, ukj.transpose(), uki, -1.0, Par::Seq);
                    }
                }
                let yk = MatRef::from_column_major_slice(&bk.y, nk, 1);
                let yj = MatMut::from_column_major_slice_mut(&mut b.y, nj, 1);
                matmul(yj, Accum::Add, ukj.transpose(), yk, -1.0, Par::Seq);
            }
            if self.chol_mem_dim < nj {
                self.chol_mem = MemBuffer::new(cholesky_in_place_scratch::<f64>(
                    nj,
                    Par::Seq,
                    Default::default(),
                ));
                self.chol_mem_dim = nj;
            }
            let reg = LltRegularization {
                dynamic_regularization_delta: 0.0,
                dynamic_regularization_epsilon: 0.0,
            };
            let tol = self.settings.rank_tolerance;
            let mut l = MatMut::from_column_major_slice_mut(&mut b.diag, nj, nj);
            let res = cholesky_in_place(
                l.as_mut(),
                reg,
                Par::Seq,
                MemStack::new(&mut self.chol_mem),
                Default::default(),
            );
            let mut bad: Vec<usize> = match res {
                Err(LltError::NonPositivePivot { index }) => vec![index],
                Ok(_) => (0..nj)
                    .filter(|&c| {
                        let piv = l[(c, c)] * l[(c, c)];
                        piv.is_nan() || piv <= tol * h_diag[c]
                    })
                    .collect(),
            };
            if !bad.is_empty() {
                bad.dedup();
                let step = b.step;
                self.dirty = Some(self.dirty.map_or(step, |d| d.min(step)));
                return Err(self.unconstrained(j, &bad));
            }
            let l = l.as_ref();
            for u in b.right.iter_mut() {
                let ni = u.len() / nj;
                // L_ij = A_ij L_jj⁻ᵀ  ⇔  L_jj U_ji = A_ji.
                solve_lower_triangular_in_place(
                    l,
                    MatMut::from_column_major_slice_mut(u, nj, ni),
                    Par::Seq,
                );
            }
            let yj = MatMut::from_column_major_slice_mut(&mut b.y, nj, 1);
            solve_lower_triangular_in_place(l, yj, Par::Seq);
        }
        Ok(())
    }

    fn unconstrained(&self, j: usize, cols: &[usize]) -> SolveError {
        let b = &self.blocks[j];
        let mut out: Vec<Unconstrained> = Vec::new();
        for &c in cols {
            let Some(&k) = b.keys.iter().find(|k| {
                let v = &self.vars[*k];
                (v.off..v.off + v.dim).contains(&c)
            }) else {
                continue;
            };
            let dir = c - self.vars[&k].off;
            match out.iter_mut().find(|u| u.key == k) {
                Some(u) => u.directions.push(dir),
                None => out.push(Unconstrained {
                    key: k,
                    directions: vec![dir],
                    factors: self.vars[&k]
                        .factors
                        .iter()
                        .take(8)
                        .filter_map(|&id| {
                            self.graph
                                .get(id)
                                .map(|f| format!("{id} {} [{}]", f.kind(), format_keys(f.keys())))
                        })
                        .collect(),
                }),
            }
        }
        SolveError::Unconstrained { variables: out }
    }

    /// Replaces the oldest step by a prior on its Markov blanket (module docs).
    fn marginalize_first(&mut self) -> Result<Marginalized, SolveError> {
        let leaving = self.blocks[0].keys.clone();
        let mut touching: Vec<FactorId> = leaving
            .iter()
            .flat_map(|k| self.vars[k].factors.iter().copied())
            .collect();
        touching.sort_unstable();
        touching.dedup();
        // Blanket in (step, offset) order.
        let mut blanket: Vec<Key> = Vec::new();
        for &id in &touching {
            for k in self.graph.get(id).expect("live factor").keys() {
                if self.vars[k].step != self.blocks[0].step && !blanket.contains(k) {
                    blanket.push(*k);
                }
            }
        }
        blanket.sort_by_key(|k| (self.vars[k].step, self.vars[k].off));
        let mut boff = vec![0];
        for k in &blanket {
            boff.push(boff.last().unwrap() + self.vars[k].dim);
        }
        let nb = *boff.last().unwrap();
        let index: KeyMap<usize> = blanket.iter().enumerate().map(|(i, &k)| (k, i)).collect();
        let mut lambda = DMatrix::<f64>::zeros(nb, nb);
        let mut gamma = DVector::<f64>::zeros(nb);
        // Σ_{f∋M} H_f|_BB, g_f|_B.
        let mut at: Vec<(usize, usize, usize)> = Vec::new();
        for &id in &touching {
            let f = self.graph.get(id).expect("live factor");
            let lin = &self.lins[&id];
            at.clear();
            let mut c = 0;
            for k in f.keys() {
                let d = self.vars[k].dim;
                if let Some(&i) = index.get(k) {
                    at.push((boff[i], d, c));
                }
                c += d;
            }
            let w = c;
            for &(ob, db, cb) in &at {
                for q in 0..db {
                    gamma[ob + q] += lin.g[cb + q];
                    for &(oa, da, ca) in &at {
                        for r in 0..da {
                            lambda[(oa + r, ob + q)] += lin.h[(cb + q) * w + ca + r];
                        }
                    }
                }
            }
        }
        // U_MB = L_BMᵀ: the blanket's columns of the leaving block's U.
        let b0 = &self.blocks[0];
        let n0 = b0.dim;
        let mut umb = vec![0.0; n0 * nb];
        for (i, k) in blanket.iter().enumerate() {
            let v = &self.vars[k];
            let r = b0
                .rows
                .binary_search(&v.step)
                .expect("blanket in the pattern");
            let src = &b0.right[r][v.off * n0..(v.off + v.dim) * n0];
            umb[boff[i] * n0..(boff[i] + v.dim) * n0].copy_from_slice(src);
        }
        let umb = MatRef::from_column_major_slice(&umb, n0, nb);
        {
            let lam = MatMut::from_column_major_slice_mut(lambda.as_mut_slice(), nb, nb);
            matmul(lam, Accum::Add, umb.transpose(), umb, -1.0, Par::Seq);
            let gam = MatMut::from_column_major_slice_mut(gamma.as_mut_slice(), nb, 1);
            let y0 = MatRef::from_column_major_slice(&b0.y, n0, 1);
            matmul(gam, Accum::Add, umb.transpose(), y0, 1.0, Par::Seq);
        }
        let lambda = DMatrix::from_fn(nb, nb, |a, b| 0.5 * (lambda[(a, b)] + lambda[(b, a)]));
        let blanket_values: Vec<Value> = blanket
            .iter()
            .map(|&k| self.linearization.value(k).cloned())
            .collect::<Result<_, _>>()
            .map_err(|e| SolveError::Linear(e.to_string()))?;
        let tol = self.settings.rank_tolerance;
        // Built before anything is removed, so that an error leaves the window as it was.
        let prior = prior_from_information(blanket.clone(), blanket_values, &lambda, &gamma, tol)?;
        self.remove_factors(&touching);
        for k in &leaving {
            self.vars.remove(k);
            self.values.remove(*k);
            self.linearization.remove(*k);
        }
        self.blocks.remove(0);
        self.symbolic_stale = true;
        let mut out = Marginalized {
            removed: touching,
            blanket: blanket.clone(),
            prior: None,
            rank: 0,
        };
        match prior {
            Some((prior, rank, exact)) => {
                let cost = 0.5 * prior.e.norm_squared();
                let id =
                    self.add_factor(Box::new(prior.with_jacobian(self.settings.prior_jacobian)))?;
                if exact {
                    // H_f = RᵀR = Λ and g_f = Rᵀe = γ at x̄: L and y are those of the new
                    // system.
                    let lin = self.lins.get_mut(&id).expect("just added");
                    lin.h = lambda.as_slice().to_vec();
                    lin.g = gamma.as_slice().to_vec();
                    lin.cost = cost;
                    lin.stale = false;
                    self.stale.retain(|&s| s != id);
                }
                out.rank = rank;
                out.prior = Some(id);
            }
            // No information reaches the blanket: the columns that had it through the leaving
            // step change.
            None if !blanket.is_empty() => {
                if let Some(b) = self.blocks.first() {
                    let s = b.step;
                    self.mark_dirty(s);
                }
            }
            None => {}
        }
        Ok(out)
    }

    /// `δ = L⁻ᵀ y` over the window and `x = x̄ ⊕ δ`.
    fn back_substitute(&mut self) {
        let n = self.blocks.len();
        for j in (0..n).rev() {
            let (head, tail) = self.blocks.split_at_mut(j + 1);
            let b = &mut head[j];
            let nj = b.dim;
            if nj == 0 {
                continue;
            }
            b.delta.copy_from_slice(&b.y);
            for (ri, &si) in b.rows.iter().enumerate() {
                let bi = &tail[tail.partition_point(|x| x.step < si)];
                let ni = bi.dim;
                let uji = MatRef::from_column_major_slice(&b.right[ri], nj, ni);
                let di = MatRef::from_column_major_slice(&bi.delta, ni, 1);
                let dj = MatMut::from_column_major_slice_mut(&mut b.delta, nj, 1);
                matmul(dj, Accum::Add, uji, di, -1.0, Par::Seq);
            }
            let l = MatRef::from_column_major_slice(&b.diag, nj, nj);
            let dj = MatMut::from_column_major_slice_mut(&mut b.delta, nj, 1);
            solve_upper_triangular_in_place(l.transpose(), dj, Par::Seq);
        }
        for b in &self.blocks {
            for &k in &b.keys {
                let v = &self.vars[&k];
                if let Ok(x0) = self.linearization.value(k) {
                    let x = x0.retract(&b.delta[v.off..v.off + v.dim]);
                    self.values.set_value(k, x);
                }
            }
        }
    }
}
