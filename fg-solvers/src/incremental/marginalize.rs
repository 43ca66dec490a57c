//! A leaving step replaced by a prior on its Markov blanket, read off the factor.

use super::*;

impl IncrementalSmoother {
    /// Replaces the oldest step by a prior on its Markov blanket (module docs).
    pub(super) fn marginalize_first(&mut self) -> Result<Marginalized, SolveError> {
        let leaving = self.blocks[0].keys.clone();
        let mut touching: Vec<FactorId> = leaving
            .iter()
            .flat_map(|k| self.vars[k].factors.iter().copied())
            .collect();
        touching.sort_unstable();
        touching.dedup();
        let (blanket, boff) = self.blanket(&touching);
        let nb = *boff.last().unwrap();
        let (mut lambda, mut gamma) = self.blanket_information(&touching, &blanket, &boff);
        self.subtract_leaving(&blanket, &boff, &mut lambda, &mut gamma);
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

    /// The Markov blanket of the leaving step (the other variables of the factors touching
    /// it), in (step, offset) order, and each one's offset in the blanket's vector.
    fn blanket(&self, touching: &[FactorId]) -> (Vec<Key>, Vec<usize>) {
        let mut blanket: Vec<Key> = Vec::new();
        for &id in touching {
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
        (blanket, boff)
    }

    /// `Σ_{f∋M} H_f|_BB` and `g_f|_B`: the touching factors' information on the blanket.
    fn blanket_information(
        &self,
        touching: &[FactorId],
        blanket: &[Key],
        boff: &[usize],
    ) -> (DMatrix<f64>, DVector<f64>) {
        let nb = *boff.last().unwrap();
        let index: KeyMap<usize> = blanket.iter().enumerate().map(|(i, &k)| (k, i)).collect();
        let mut lambda = DMatrix::<f64>::zeros(nb, nb);
        let mut gamma = DVector::<f64>::zeros(nb);
        let mut at: Vec<(usize, usize, usize)> = Vec::new();
        for &id in touching {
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
        (lambda, gamma)
    }

    /// `Λ −= U_MBᵀ U_MB`, `γ += U_MBᵀ y_M`, with `U_MB = L_BMᵀ` the blanket's columns of the
    /// leaving block's row of the factor and `y_M` its right-hand side.
    fn subtract_leaving(
        &self,
        blanket: &[Key],
        boff: &[usize],
        lambda: &mut DMatrix<f64>,
        gamma: &mut DVector<f64>,
    ) {
        let nb = *boff.last().unwrap();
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
        let lam = MatMut::from_column_major_slice_mut(lambda.as_mut_slice(), nb, nb);
        matmul(lam, Accum::Add, umb.transpose(), umb, -1.0, Par::Seq);
        let gam = MatMut::from_column_major_slice_mut(gamma.as_mut_slice(), nb, 1);
        let y0 = MatRef::from_column_major_slice(&b0.y, n0, 1);
        matmul(gam, Accum::Add, umb.transpose(), y0, 1.0, Par::Seq);
    }
}
