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

use faer::dyn_stack::{MemBuffer, MemStack};
use faer::linalg::cholesky::llt::factor::{
    cholesky_in_place, cholesky_in_place_scratch, LltRegularization,
};
use faer::linalg::matmul::matmul;
use faer::linalg::triangular_solve::solve_lower_triangular_in_place;
use faer::{Accum, Mat, MatMut, Par};
use fg_core::factor::{format_keys, linearize};
use fg_core::{FactorGraph, FactorId, Key, Values};
use fg_factors::linearized_prior::{LinearizedPrior, PriorJacobian};
use nalgebra::{DMatrix, DVector};

use crate::error::{SolveError, Unconstrained};
use crate::system::dot;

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

/// Removes `leaving` from `graph` and `values`, adding their marginal as a prior whose
/// Jacobian follows `jacobian`.
pub fn marginalize(
    graph: &mut FactorGraph,
    values: &mut Values,
    leaving: &[Key],
    rank_tolerance: f64,
    jacobian: PriorJacobian,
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
    let nm = offs[leaving.len()];
    let (mut h, mut g) = information(graph, values, &touching, &order, &offs)?;
    let unconstrained = || SolveError::Unconstrained {
        variables: leaving
            .iter()
            .map(|&k| Unconstrained {
                key: k,
                directions: vec![],
                factors: touching.iter().map(|id| id.to_string()).collect(),
            })
            .collect(),
    };
    let (lambda, gamma) = schur(&mut h, &mut g, nm).ok_or_else(unconstrained)?;
    graph.remove_all(&touching);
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
    if let Some((prior, rank, _)) =
        prior_from_information(blanket, blanket_values, &lambda, &gamma, rank_tolerance)?
    {
        out.rank = rank;
        out.prior = Some(graph.add(Box::new(prior.with_jacobian(jacobian)))?);
    }
    Ok(out)
}

/// `H = Σ JᵀJ` (column-major, both triangles) and `g = Σ Jᵀr` of the factors `touching`
/// over the variables `order`, whose scalar offsets are `offs`.
fn information(
    graph: &FactorGraph,
    values: &Values,
    touching: &[FactorId],
    order: &[Key],
    offs: &[usize],
) -> Result<(Vec<f64>, Vec<f64>), SolveError> {
    let n = *offs.last().unwrap();
    let (mut h, mut g) = (vec![0.0; n * n], vec![0.0; n]);
    let (mut r, mut j) = (Vec::new(), Vec::new());
    let mut cols: Vec<(usize, usize, usize)> = Vec::new();
    for &id in touching {
        let f = graph.get(id).expect("live factor");
        // (global offset, dimension, column in the factor's Jacobian) per key.
        cols.clear();
        let mut width = 0;
        for k in f.keys() {
            let i = order.iter().position(|o| o == k).expect("key in order");
            let d = offs[i + 1] - offs[i];
            cols.push((offs[i], d, width));
            width += d;
        }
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
        // Upper triangle of H += JᵀJ (mirrored below), g += Jᵀr, column by column.
        let col = |c: usize| &j[c * m..(c + 1) * m];
        for &(ob, db, cb) in &cols {
            for q in 0..db {
                let jq = col(cb + q);
                let hc = &mut h[(ob + q) * n..(ob + q + 1) * n];
                g[ob + q] += dot(jq, &r);
                for &(oa, da, ca) in &cols {
                    for p in 0..da {
                        if oa + p <= ob + q {
                            hc[oa + p] += dot(col(ca + p), jq);
                        }
                    }
                }
            }
        }
    }
    for c in 0..n {
        for rr in c + 1..n {
            h[c * n + rr] = h[rr * n + c];
        }
    }
    Ok((h, g))
}

/// The Schur complement of the first `nm` variables: `H_MM = L Lᵀ`, `Y = L⁻¹ H_MB`,
/// `Λ = H_BB − YᵀY`, `γ = g_B − Yᵀ L⁻¹ g_M`; none when `H_MM` is not positive definite.
fn schur(h: &mut [f64], g: &mut [f64], nm: usize) -> Option<(DMatrix<f64>, DVector<f64>)> {
    let n = g.len();
    let nb = n - nm;
    let mut h = MatMut::from_column_major_slice_mut(h, n, n);
    let mut g = MatMut::from_column_major_slice_mut(g, n, 1);
    let (hm, hb) = h.as_mut().split_at_col_mut(nm);
    let (mut l_mm, _) = hm.split_at_row_mut(nm);
    llt_in_place(l_mm.as_mut()).ok()?;
    let (mut y, mut lambda) = hb.split_at_row_mut(nm);
    solve_lower_triangular_in_place(l_mm.as_ref(), y.as_mut(), Par::Seq);
    let (mut g_m, g_b) = g.as_mut().split_at_row_mut(nm);
    solve_lower_triangular_in_place(l_mm.as_ref(), g_m.as_mut(), Par::Seq);
    matmul(
        lambda.as_mut(),
        Accum::Add,
        y.as_ref().transpose(),
        y.as_ref(),
        -1.0,
        Par::Seq,
    );
    let mut gamma = g_b.to_owned();
    matmul(
        gamma.as_mut(),
        Accum::Add,
        y.as_ref().transpose(),
        g_m.as_ref(),
        -1.0,
        Par::Seq,
    );
    let lambda = DMatrix::from_fn(nb, nb, |a, b| 0.5 * (lambda[(a, b)] + lambda[(b, a)]));
    let gamma = DVector::from_fn(nb, |a, _| gamma[(a, 0)]);
    Some((lambda, gamma))
}

/// The square-root prior `r = R δ + e` with `RᵀR = Λ`, `Rᵀe = γ` on `blanket` at
/// `linearization`, with its rank and whether it is exact (`RᵀR = Λ` to rounding: the
/// Cholesky path) or truncated to the eigen-directions above `rank_tolerance · max(S)`.
/// `None` when `Λ` carries no information (or the blanket is empty).
pub fn prior_from_information(
    blanket: Vec<Key>,
    linearization: Vec<fg_core::Value>,
    lambda: &DMatrix<f64>,
    gamma: &DVector<f64>,
    rank_tolerance: f64,
) -> Result<Option<(LinearizedPrior, usize, bool)>, SolveError> {
    let nb = lambda.nrows();
    if blanket.is_empty() || nb == 0 {
        return Ok(None);
    }
    // Positive definite (the usual case): R = Lᵀ, e = L⁻¹γ from Λ = L Lᵀ. Otherwise keep the
    // eigen-directions above the rank tolerance.
    let mut l = Mat::<f64>::from_fn(nb, nb, |a, b| if a >= b { lambda[(a, b)] } else { 0.0 });
    let well_conditioned = llt_in_place(l.as_mut()).is_ok() && {
        let (lo, hi) = (0..nb).fold((f64::INFINITY, 0.0f64), |(a, b), i| {
            let d = l[(i, i)] * l[(i, i)];
            (a.min(d), b.max(d))
        });
        lo > rank_tolerance * hi
    };
    let (rm, e) = match well_conditioned {
        true => {
            let mut e = Mat::<f64>::from_fn(nb, 1, |a, _| gamma[a]);
            solve_lower_triangular_in_place(l.as_ref(), e.as_mut(), Par::Seq);
            (
                DMatrix::from_fn(nb, nb, |a, b| if a <= b { l[(b, a)] } else { 0.0 }),
                DVector::from_fn(nb, |a, _| e[(a, 0)]),
            )
        }
        false => {
            let eig = lambda.clone().symmetric_eigen();
            let smax = eig.eigenvalues.iter().fold(0.0f64, |a, &b| a.max(b));
            let keep: Vec<usize> = (0..eig.eigenvalues.len())
                .filter(|&i| eig.eigenvalues[i] > rank_tolerance * smax && eig.eigenvalues[i] > 0.0)
                .collect();
            if keep.is_empty() {
                return Ok(None);
            }
            let mut rm = DMatrix::zeros(keep.len(), nb);
            let mut e = DVector::zeros(keep.len());
            for (row, &i) in keep.iter().enumerate() {
                let s = eig.eigenvalues[i];
                let v = eig.eigenvectors.column(i);
                rm.row_mut(row).copy_from(&(v.transpose() * s.sqrt()));
                e[row] = v.dot(gamma) / s.sqrt();
            }
            (rm, e)
        }
    };
    let rank = e.len();
    let prior = LinearizedPrior::new(blanket, linearization, rm, e)
        .map_err(|e| SolveError::Linear(e.to_string()))?;
    Ok(Some((prior, rank, well_conditioned)))
}

/// In-place lower Cholesky (faer, blocked); the strict upper triangle is not referenced.
pub(crate) fn llt_in_place(a: MatMut<'_, f64>) -> Result<(), ()> {
    let n = a.nrows();
    let mut mem = MemBuffer::new(cholesky_in_place_scratch::<f64>(
        n,
        Par::Seq,
        Default::default(),
    ));
    let reg = LltRegularization {
        dynamic_regularization_delta: 0.0,
        dynamic_regularization_epsilon: 0.0,
    };
    cholesky_in_place(
        a,
        reg,
        Par::Seq,
        MemStack::new(&mut mem),
        Default::default(),
    )
    .map(|_| ())
    .map_err(|_| ())
}
