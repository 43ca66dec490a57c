//! Fluid relinearisation: which variables move their linearisation point, the factors
//! linearised again, and the block pattern of `L`.

use super::*;

impl IncrementalSmoother {
    /// Moves `x̄` to `x` for the variables whose `‖δ‖∞` exceeds the threshold.
    pub(super) fn relinearize(&mut self) -> usize {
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
    pub(super) fn linearize_stale(&mut self) -> Result<usize, SolveError> {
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
            let cost = evaluate_whitened(
                f,
                &self.linearization,
                &mut self.residual,
                Some(&mut self.jacobian),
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
    pub(super) fn symbolic(&mut self) {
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
}
