//! Marginalisation for sliding windows: the variables leaving the window are removed with
//! the factors touching them, and replaced by a dense Gaussian prior on their Markov blanket
//! (a registered [`LinearizedPrior`]), by the Schur complement of the linearised system:
//!
//! with `H = JᵀJ`, `g = Jᵀr` of those factors at the current values, ordered `[M; B]`
//! (leaving, blanket):
//! `Λ = H_BB − H_BM H_MM⁻¹ H_MB`, `γ = g_B − H_BM H_MM⁻¹ g_M`.
//! The prior is `r = R δ_B + e` with `RᵀR = Λ` and `Rᵀe = γ`: from the Cholesky factor
//! `Λ = L Lᵀ` (`R = Lᵀ`, `e = L⁻¹γ`) when `Λ` is well conditioned, else from the
//! eigendecomposition `Λ = V S Vᵀ` restricted to eigenvalues above `rank_tolerance · max(S)`
//! (`R = S^{½} Vᵀ`, `e = S^{-½} Vᵀ γ`). The cost's constant term is not kept.
//! On a linear-Gaussian problem this is exact: a window's estimate equals the batch solution.

use fg_core::factor::{format_keys, linearize};
use fg_core::{FactorGraph, FactorId, Key, Values};
use fg_factors::linearized_prior::LinearizedPrior;
use nalgebra::{DMatrix, DVector};

use crate::error::{SolveError, Unconstrained};

/// What a marginalisation did.
#[derive(Clone, Debug)]
pub struct Marginalized {
    /// Factors removed (they touched a leaving variable).
    pub removed: Vec<FactorId>,
    /// The Markov blanket, in the prior's key order.
    pub blanket: Vec<Key>,
    /// The prior added on the blanket, if it carries any information.
    pub prior: Option<FactorId>,
    /// Rank of the blanket's marginal information.
    pub rank: usize,
}

/// Removes `leaving` from `graph` and `values`, adding their marginal as a prior.
pub fn marginalize(
    graph: &mut FactorGraph,
    values: &mut Values,
    leaving: &[Key],
    rank_tolerance: f64,
) -> Result<Marginalized, SolveError> {
    let touching: Vec<FactorId> = graph
        .iter()
        .filter(|(_, f)| f.keys().iter().any(|k| leaving.contains(k)))
        .map(|(id, _)| id)
        .collect();
    let mut blanket: Vec<Key> = Vec::new();
    for &id in &touching {
        for &k in graph.get(id).map(|f| f.keys()).unwrap_or(&[]) {
            if !leaving.contains(&k) && !blanket.contains(&k) {
                blanket.push(k);
            }
        }
    }
    let order: Vec<Key> = leaving.iter().chain(&blanket).copied().collect();
    let mut offs = vec![0];
    for &k in &order {
        let v = values.value(k).map_err(|_| SolveError::MissingValue {
            key: k,
            factor: "marginalisation".into(),
        })?;
        offs.push(offs.last().unwrap() + v.dim());
    }
    let (nm, n) = (offs[leaving.len()], *offs.last().unwrap());
    let mut h = DMatrix::<f64>::zeros(n, n);
    let mut g = DVector::<f64>::zeros(n);
    let (mut r, mut j) = (Vec::new(), Vec::new());
    for &id in &touching {
        let f = graph.get(id).expect("live factor");
        let cols: Vec<(usize, usize)> = f
            .keys()
            .iter()
            .map(|k| {
                let i = order.iter().position(|o| o == k).expect("key in order");
                (offs[i], offs[i + 1] - offs[i])
            })
            .collect();
        let width: usize = cols.iter().map(|c| c.1).sum();
        let m = f.dim();
        r.resize(m, 0.0);
        j.resize(m * width, 0.0);
        linearize(f, values, &mut r, &mut j).map_err(|source| {
            SolveError::Graph(fg_core::GraphError::Factor {
                id,
                kind: f.kind(),
                keys: format_keys(f.keys()),
                source,
            })
        })?;
        let jm = DMatrix::from_column_slice(m, width, &j);
        let rv = DVector::from_column_slice(&r);
        let mut ca = 0;
        for &(oa, da) in &cols {
            let ja = jm.columns(ca, da);
            let mut g_block = g.rows_mut(oa, da);
            g_block += ja.transpose() * &rv;
            let mut cb = 0;
            for &(ob, db) in &cols {
                let jb = jm.columns(cb, db);
                let mut hb = h.view_mut((oa, ob), (da, db));
                hb += ja.transpose() * jb;
                cb += db;
            }
            ca += da;
        }
    }
    let hmm = h.view((0, 0), (nm, nm)).into_owned();
    let chol = hmm.cholesky().ok_or_else(|| SolveError::Unconstrained {
        variables: leaving
            .iter()
            .map(|&k| Unconstrained {
                key: k,
                directions: vec![],
                factors: touching.iter().map(|id| id.to_string()).collect(),
            })
            .collect(),
    })?;
    let hbm = h.view((nm, 0), (n - nm, nm));
    let x = chol.solve(&hbm.transpose());
    let lambda = h.view((nm, nm), (n - nm, n - nm)) - hbm * &x;
    let gamma = g.rows(nm, n - nm) - x.transpose() * g.rows(0, nm);
    for id in &touching {
        graph.remove(*id);
    }
    let blanket_values: Vec<_> = blanket
        .iter()
        .map(|&k| values.value(k).cloned())
        .collect::<Result<_, _>>()
        .map_err(|e| SolveError::Linear(e.to_string()))?;
    for k in leaving {
        values.remove(*k);
    }
    let mut out = Marginalized {
        removed: touching,
        blanket: blanket.clone(),
        prior: None,
        rank: 0,
    };
    if blanket.is_empty() {
        return Ok(out);
    }
    let sym = (&lambda + lambda.transpose()) * 0.5;
    let nb = n - nm;
    // Positive definite (the usual case): R = Lᵀ, e = L⁻¹γ from Λ = L Lᵀ. Otherwise keep the
    // eigen-directions above the rank tolerance.
    let (rm, e) = match sym.clone().cholesky().filter(|c| {
        let d = c.l_dirty().diagonal();
        let (lo, hi) = d.iter().fold((f64::INFINITY, 0.0f64), |(a, b), &x| {
            (a.min(x * x), b.max(x * x))
        });
        lo > rank_tolerance * hi
    }) {
        Some(c) => {
            let l = c.l();
            let e = l
                .solve_lower_triangular(&gamma)
                .unwrap_or_else(|| DVector::zeros(nb));
            (l.transpose(), e)
        }
        None => {
            let eig = sym.symmetric_eigen();
            let smax = eig.eigenvalues.iter().fold(0.0f64, |a, &b| a.max(b));
            let keep: Vec<usize> = (0..eig.eigenvalues.len())
                .filter(|&i| eig.eigenvalues[i] > rank_tolerance * smax && eig.eigenvalues[i] > 0.0)
                .collect();
            if keep.is_empty() {
                return Ok(out);
            }
            let mut rm = DMatrix::zeros(keep.len(), nb);
            let mut e = DVector::zeros(keep.len());
            for (row, &i) in keep.iter().enumerate() {
                let s = eig.eigenvalues[i];
                let v = eig.eigenvectors.column(i);
                rm.row_mut(row).copy_from(&(v.transpose() * s.sqrt()));
                e[row] = v.dot(&gamma) / s.sqrt();
            }
            (rm, e)
        }
    };
    let rank = e.len();
    let prior = LinearizedPrior::new(blanket, blanket_values, rm, e)
        .map_err(|e| SolveError::Linear(e.to_string()))?;
    out.rank = rank;
    out.prior = Some(graph.add(Box::new(prior))?);
    Ok(out)
}
