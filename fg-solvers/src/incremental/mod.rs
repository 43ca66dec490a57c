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
use fg_core::factor::{evaluate_whitened, format_keys};
use fg_core::values::KeyHasher;
use fg_core::{Factor, FactorGraph, FactorId, GraphError, Key, KeyMap, Value, Values};
use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};

use crate::error::{SolveError, Unconstrained};
use crate::marginalization::{prior_from_information, Marginalized};
use crate::system::dot;
use crate::Smoother;
use fg_factors::linearized_prior::PriorJacobian;

mod covariance;
mod factorization;
mod marginalize;
mod relinearize;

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
    /// Factors or values were inserted since the last solve ([`crate::Smoother::solve`]).
    pub(crate) changed: bool,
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
            changed: false,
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

    /// The newest step given to [`insert`](Self::insert), with or without variables (step
    /// `usize::MAX`, for variables that never leave, is not counted).
    pub fn newest(&self) -> Option<usize> {
        self.last
    }

    /// Keys of the steps in the window, oldest first.
    pub fn window(&self) -> impl Iterator<Item = &Vec<Key>> {
        self.blocks.iter().map(|b| &b.keys)
    }

    /// Adds variables that belong to `step` (a value for a key already in the window
    /// re-initialises it) and factors on any variables of the window.
    pub fn insert(
        &mut self,
        step: usize,
        new_values: Vec<(Key, Value)>,
        new_factors: Vec<Box<dyn Factor>>,
    ) -> Result<(), SolveError> {
        self.changed = true;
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
        // Cleared on success only: after a failure the next `Smoother::solve` tries again.
        self.changed = true;
        let start = Instant::now();
        let first_kept = Smoother::first_kept(self, newest);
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
        self.changed = false;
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
}
