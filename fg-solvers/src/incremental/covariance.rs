//! Joint covariances read off the factor of the last solve.

use super::*;

impl IncrementalSmoother {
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
}
