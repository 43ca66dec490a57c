//! The block factorisation: assembling `H` and `−g` into `L` and `y`, the left-looking
//! block Cholesky with forward substitution, and the back substitution `δ = L⁻ᵀ y`.

use super::*;

impl IncrementalSmoother {
    /// Writes `H` into the columns of `L` from position `p` on, and `−g` into `y`.
    pub(super) fn assemble(&mut self, p: usize) {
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
    pub(super) fn factorize(&mut self, p: usize) -> Result<(), SolveError> {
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

    pub(super) fn unconstrained(&self, j: usize, cols: &[usize]) -> SolveError {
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

    /// `δ = L⁻ᵀ y` over the window and `x = x̄ ⊕ δ`.
    pub(super) fn back_substitute(&mut self) {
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
