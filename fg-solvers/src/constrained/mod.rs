//! A constrained solver on Clarabel: sequential quadratic programming with a trust region.
//!
//! Each step solves, over the tangent increment `δ` (canonical retraction),
//!
//! `min ½ δᵀHδ + gᵀδ` s.t. `C_E δ = −c_E(x)`, `C_I δ ≤ −c_I(x)`, `‖D δ‖₂ ≤ Δ`,
//!
//! with `H = JᵀJ`, `g = Jᵀr` (Gauss-Newton), the constraints linearised at `x`
//! ([`constraints`]), `D = diag(H)^{½}` and the trust region as a second-order cone. A step is
//! accepted when the exact-penalty merit `φ = F + μ (Σ|c_E| + Σ max(0, c_I))` (`μ` above the
//! largest multiplier) decreases by more than `acceptance` times the predicted decrease; `Δ`
//! doubles after a good step on the boundary and shrinks fourfold after a poor one. It stops
//! when the constraints hold to `constraint_tolerance` and the cost or step stop changing.

pub mod constraints;

use std::time::Instant;

use clarabel::algebra::CscMatrix;
use clarabel::solver::{DefaultSettings, DefaultSolver, IPSolver, SolverStatus, SupportedConeT};
use fg_core::{FactorGraph, Values};
use fg_core::{FieldError, Schema};
use serde::{Deserialize, Serialize};

use crate::error::SolveError;
use crate::gauss_newton::Run;
use crate::linear::Factorization;
use crate::report::{Iteration, PhaseTimes, Report, Termination};
use crate::settings::Stopping;
use crate::system::{norm, LinearSystem};
use crate::Optimizer;
pub use constraints::{build_constraints, Constraint, ConstraintPlugin};

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, Schema)]
#[serde(default, deny_unknown_fields)]
pub struct ConstrainedSettings {
    #[serde(flatten)]
    pub stopping: Stopping,
    /// Constraint specifications, `[{"kind": "planar"}, {"kind": "box", "min": [..], "max": [..]}]`.
    #[schema(ty = "[{kind, ...}]")]
    pub constraints: Vec<serde_json::Value>,
    /// Initial trust radius `Δ` in the scaled norm `‖Dδ‖`.
    pub trust_radius_initial: f64,
    /// Largest trust radius.
    pub trust_radius_max: f64,
    /// Largest violation `max(|c_E|, max(0, c_I))` of a converged solution.
    pub constraint_tolerance: f64,
    /// Smallest ratio of actual to predicted merit decrease that accepts a step.
    pub acceptance: f64,
    /// Clarabel's feasibility and gap tolerances.
    pub qp_tolerance: f64,
}

impl Default for ConstrainedSettings {
    fn default() -> Self {
        Self {
            stopping: Stopping::default(),
            constraints: Vec::new(),
            trust_radius_initial: 1e3,
            trust_radius_max: 1e8,
            constraint_tolerance: 1e-10,
            acceptance: 1e-4,
            qp_tolerance: 1e-10,
        }
    }
}

impl ConstrainedSettings {
    pub fn validate(&self) -> Result<(), FieldError> {
        self.stopping.validate()?;
        fg_core::check_fields!(self, FieldError::positive: trust_radius_initial, trust_radius_max,
            constraint_tolerance, qp_tolerance);
        FieldError::fraction("acceptance", self.acceptance)
    }
}

pub struct Constrained {
    pub settings: ConstrainedSettings,
    /// Constraints given in code, used with those of the settings.
    pub extra: Vec<Box<dyn Constraint>>,
    cache: Option<LinearSystem>,
}

impl Constrained {
    pub fn new(settings: ConstrainedSettings) -> Self {
        Self {
            settings,
            extra: Vec::new(),
            cache: None,
        }
    }

    pub fn with_constraints(
        settings: ConstrainedSettings,
        constraints: Vec<Box<dyn Constraint>>,
    ) -> Self {
        Self {
            settings,
            extra: constraints,
            cache: None,
        }
    }
}

/// The linearised constraints, rows in elimination-order columns.
#[derive(Clone)]
struct Linearized {
    eq: Vec<(f64, Vec<(usize, f64)>)>,
    ineq: Vec<(f64, Vec<(usize, f64)>)>,
}

impl Linearized {
    fn violation(&self) -> f64 {
        let e = self.eq.iter().map(|(c, _)| c.abs()).fold(0.0, f64::max);
        let i = self
            .ineq
            .iter()
            .map(|(c, _)| c.max(0.0))
            .fold(0.0, f64::max);
        e.max(i)
    }

    fn l1(&self) -> f64 {
        self.eq.iter().map(|(c, _)| c.abs()).sum::<f64>()
            + self.ineq.iter().map(|(c, _)| c.max(0.0)).sum::<f64>()
    }

    /// `Σ|c + Cδ|_E + Σ max(0, c + Cδ)_I`.
    fn l1_after(&self, delta: &[f64]) -> f64 {
        let lin = |(c, row): &(f64, Vec<(usize, f64)>)| {
            c + row.iter().map(|&(j, v)| v * delta[j]).sum::<f64>()
        };
        self.eq.iter().map(|r| lin(r).abs()).sum::<f64>()
            + self.ineq.iter().map(|r| lin(r).max(0.0)).sum::<f64>()
    }
}

fn linearize_constraints(
    cons: &[&dyn Constraint],
    sys: &LinearSystem,
    values: &Values,
) -> Result<Linearized, SolveError> {
    let s = &sys.structure;
    let mut out = Linearized {
        eq: Vec::new(),
        ineq: Vec::new(),
    };
    let (mut c, mut j) = (Vec::new(), Vec::new());
    for con in cons {
        let m = con.dim();
        let mut cols = Vec::new();
        for &k in con.keys() {
            let i = *s.index.get(&k).ok_or_else(|| {
                SolveError::Linear(format!(
                    "constraint {} on {k}: not a variable of the graph",
                    con.kind()
                ))
            })?;
            cols.extend(s.range(i));
        }
        c.resize(m, 0.0);
        j.resize(m * cols.len(), 0.0);
        con.evaluate(values, &mut c, Some(&mut j))
            .map_err(|e| SolveError::Linear(format!("constraint {}: {e}", con.kind())))?;
        for r in 0..m {
            let row: Vec<(usize, f64)> = cols
                .iter()
                .enumerate()
                .map(|(q, &col)| (col, j[q * m + r]))
                .filter(|(_, v)| *v != 0.0)
                .collect();
            if !c[r].is_finite() || row.iter().any(|(_, v)| !v.is_finite()) {
                return Err(SolveError::Linear(format!(
                    "constraint {} on {:?} is not finite",
                    con.kind(),
                    con.keys()
                )));
            }
            if con.is_equality() {
                out.eq.push((c[r], row));
            } else {
                out.ineq.push((c[r], row));
            }
        }
    }
    Ok(out)
}

/// Solves the trust-region QP; returns the step and the largest constraint multiplier.
fn solve_qp(
    sys: &LinearSystem,
    lin: &Linearized,
    radius: f64,
    tol: f64,
    delta: &mut [f64],
) -> Result<f64, SolveError> {
    let n = delta.len();
    let (cp, ri, hv) = sys.hessian_upper();
    let p = CscMatrix::new(n, n, cp.to_vec(), ri.to_vec(), hv.to_vec());
    let q: Vec<f64> = sys.gradient.clone();
    let (me, mi) = (lin.eq.len(), lin.ineq.len());
    let (mut ii, mut jj, mut vv) = (Vec::new(), Vec::new(), Vec::new());
    let mut b = Vec::with_capacity(me + mi + n + 1);
    for (row, (c, r)) in lin.eq.iter().chain(&lin.ineq).enumerate() {
        for &(j, v) in r {
            ii.push(row);
            jj.push(j);
            vv.push(v);
        }
        b.push(-c);
    }
    // Trust region: s = [Δ; Dδ] ∈ SOC, i.e. rows b = [Δ; 0], A = [0; −D].
    b.push(radius);
    let inv = sys.inv_sqrt_diag();
    for (j, s) in inv.iter().enumerate() {
        ii.push(me + mi + 1 + j);
        jj.push(j);
        vv.push(-1.0 / s);
        b.push(0.0);
    }
    let a = CscMatrix::new_from_triplets(me + mi + n + 1, n, ii, jj, vv);
    let mut cones = Vec::new();
    if me > 0 {
        cones.push(SupportedConeT::ZeroConeT(me));
    }
    if mi > 0 {
        cones.push(SupportedConeT::NonnegativeConeT(mi));
    }
    cones.push(SupportedConeT::SecondOrderConeT(n + 1));
    let settings = DefaultSettings {
        verbose: false,
        tol_gap_abs: tol,
        tol_gap_rel: tol,
        tol_feas: tol,
        max_iter: 200,
        ..DefaultSettings::default()
    };
    let mut qp = DefaultSolver::new(&p, &q, &a, &b, &cones, settings)
        .map_err(|e| SolveError::Linear(format!("QP setup: {e:?}")))?;
    qp.solve();
    match qp.solution.status {
        SolverStatus::Solved | SolverStatus::AlmostSolved => {}
        // An inexact QP solution is still a step candidate: the merit test accepts it or
        // shrinks the trust region.
        SolverStatus::InsufficientProgress | SolverStatus::MaxIterations
            if qp.solution.x.iter().all(|v| v.is_finite()) => {}
        SolverStatus::PrimalInfeasible | SolverStatus::AlmostPrimalInfeasible => {
            return Err(SolveError::Linear(
                "the linearised constraints are infeasible within the trust region".into(),
            ))
        }
        other => return Err(SolveError::Linear(format!("QP not solved: {other:?}"))),
    }
    delta.copy_from_slice(&qp.solution.x);
    Ok(qp.solution.z[..me + mi]
        .iter()
        .fold(0.0f64, |m, z| m.max(z.abs())))
}

impl Optimizer for Constrained {
    fn name(&self) -> &'static str {
        "constrained"
    }

    fn optimize(&mut self, graph: &FactorGraph, values: &mut Values) -> Result<Report, SolveError> {
        let mut run = Run::start();
        let cfg = &self.settings;
        let st = &cfg.stopping;
        let built = build_constraints(&cfg.constraints, values)?;
        let cons: Vec<&dyn Constraint> = built
            .iter()
            .chain(&self.extra)
            .map(|c| c.as_ref())
            .collect();
        let (mut sys, mut cost) =
            run.linearize(graph, values, self.cache.take(), Factorization::Auto)?;
        let mut lin = linearize_constraints(&cons, &sys, values)?;
        let n = sys.structure.n_scalar();
        let mut delta = vec![0.0; n];
        let mut candidate = values.clone();
        let mut radius = cfg.trust_radius_initial;
        let mut mu: f64 = 1.0;
        let mut termination = Termination::MaxIterations;
        for it in 1..=st.max_iterations {
            let it_start = Instant::now();
            let gmax = sys.gradient_max();
            let t = Instant::now();
            let ymax = solve_qp(&sys, &lin, radius, cfg.qp_tolerance, &mut delta)?;
            run.times.solve += t.elapsed().as_secs_f64();
            mu = mu.max(2.0 * ymax + 1e-6);
            // Predicted merit decrease: −gᵀδ − ½δᵀHδ + μ (‖c‖₁ − ‖c + Cδ‖₁).
            let quad = quadratic(&sys, &delta);
            let predicted = -quad + mu * (lin.l1() - lin.l1_after(&delta));
            let t = Instant::now();
            sys.retract_into(values, &delta, &mut candidate)?;
            let new_cost = sys.cost(graph, &candidate);
            run.times.evaluate += t.elapsed().as_secs_f64();
            let mut new_cost = new_cost?;
            let merit = cost + mu * lin.l1();
            // The candidate's constraint values (Jacobians are recomputed on acceptance).
            let cand_lin = linearize_constraints(&cons, &sys, &candidate)?;
            let mut new_merit = new_cost + mu * cand_lin.l1();
            // A step the model says does not decrease the merit (an inexact QP solution near
            // the optimum) has no ratio: it is rejected, whatever the merit does.
            let ratio = |new_merit: f64| {
                if predicted > 0.0 {
                    (merit - new_merit) / predicted
                } else {
                    f64::NAN
                }
            };
            let mut rho = ratio(new_merit);
            if (rho.is_nan() || rho <= 0.25) && lin.eq.len() + lin.ineq.len() > 0 {
                let at = Point {
                    sys: &sys,
                    graph,
                    cons: &cons,
                    values,
                    radius,
                    tolerance: cfg.qp_tolerance,
                };
                let soc = at.second_order_correction(&lin, &cand_lin, &delta, &mut run.times)?;
                if let Some((soc, soc_values, soc_cost, soc_l1)) = soc {
                    let soc_merit = soc_cost + mu * soc_l1;
                    let soc_rho = ratio(soc_merit);
                    if soc_rho > rho || rho.is_nan() {
                        rho = soc_rho;
                        new_cost = soc_cost;
                        new_merit = soc_merit;
                        delta.copy_from_slice(&soc);
                        candidate = soc_values;
                    }
                }
            }
            let step = norm(&delta);
            let scaled_step = scaled_norm(&sys, &delta);
            let accepted = new_cost.is_finite()
                && (rho > cfg.acceptance
                    || (predicted.abs() < 1e-14 * merit.abs().max(1.0) && new_merit <= merit));
            run.history.push(Iteration {
                iteration: it,
                cost: if accepted { new_cost } else { cost },
                gradient_max: gmax,
                step_norm: step,
                lambda: radius,
                gain_ratio: Some(rho).filter(|r| r.is_finite()),
                accepted,
                linear_solves: 1,
                seconds: it_start.elapsed().as_secs_f64(),
            });
            if accepted {
                radius = next_radius(radius, rho, scaled_step, cfg.trust_radius_max);
                std::mem::swap(values, &mut candidate);
                let prev = cost;
                let t = Instant::now();
                cost = sys.linearize(graph, values)?;
                run.times.linearize += t.elapsed().as_secs_f64();
                lin = linearize_constraints(&cons, &sys, values)?;
                if lin.violation() <= cfg.constraint_tolerance {
                    if let Some(term) = st.converged(prev, cost, step) {
                        termination = term;
                        break;
                    }
                }
            } else {
                // At a feasible point where the model sees no decrease worth a step, the
                // estimate is converged to the model's accuracy.
                if predicted <= st.absolute_tolerance && lin.violation() <= cfg.constraint_tolerance
                {
                    termination = Termination::AbsoluteDecrease;
                    break;
                }
                radius *= 0.25;
                if radius < 1e-14 {
                    termination = Termination::StepSize;
                    break;
                }
            }
        }
        let report = run.finish("constrained", &sys, cost, termination);
        self.cache = Some(sys);
        Ok(report)
    }
}

/// `‖δ / s‖`, `s` the Jacobi scaling of the system: the step in the trust region's metric.
fn scaled_norm(sys: &LinearSystem, delta: &[f64]) -> f64 {
    delta
        .iter()
        .zip(sys.inv_sqrt_diag())
        .map(|(d, s)| (d / s).powi(2))
        .sum::<f64>()
        .sqrt()
}

/// The trust radius after an accepted step: doubled (up to `max`) when the model predicted
/// well (`ρ > 0.75`) and the step reached the radius, a quarter when it predicted badly.
fn next_radius(radius: f64, rho: f64, scaled_step: f64, max: f64) -> f64 {
    if rho > 0.75 && scaled_step > 0.9 * radius {
        (2.0 * radius).min(max)
    } else if rho < 0.25 {
        radius * 0.25
    } else {
        radius
    }
}

/// The iterate a step is taken from.
struct Point<'a> {
    sys: &'a LinearSystem,
    graph: &'a FactorGraph,
    cons: &'a [&'a dyn Constraint],
    values: &'a Values,
    radius: f64,
    tolerance: f64,
}

impl Point<'_> {
    /// Second-order correction (Nocedal & Wright 18.3) of step `delta`: the QP re-solved with
    /// the candidate's constraint values, `ĉ = c(x ⊕ δ) − C δ`, against the Maratos effect.
    /// `(δ̂, x ⊕ δ̂, its cost, its ‖c‖₁)`, or none when the QP or the cost fails.
    #[allow(clippy::type_complexity)]
    fn second_order_correction(
        &self,
        lin: &Linearized,
        cand_lin: &Linearized,
        delta: &[f64],
        times: &mut PhaseTimes,
    ) -> Result<Option<(Vec<f64>, Values, f64, f64)>, SolveError> {
        let mut corrected = Linearized {
            eq: lin.eq.clone(),
            ineq: lin.ineq.clone(),
        };
        for (row, cand) in corrected
            .eq
            .iter_mut()
            .chain(corrected.ineq.iter_mut())
            .zip(cand_lin.eq.iter().chain(&cand_lin.ineq))
        {
            row.0 = cand.0 - row.1.iter().map(|&(j, v)| v * delta[j]).sum::<f64>();
        }
        let mut soc = vec![0.0; delta.len()];
        let t = Instant::now();
        let solved = solve_qp(self.sys, &corrected, self.radius, self.tolerance, &mut soc);
        times.solve += t.elapsed().as_secs_f64();
        if solved.is_err() {
            return Ok(None);
        }
        let mut soc_values = self.values.clone();
        self.sys.retract_into(self.values, &soc, &mut soc_values)?;
        let Ok(soc_cost) = self.sys.cost(self.graph, &soc_values) else {
            return Ok(None);
        };
        let l1 = linearize_constraints(self.cons, self.sys, &soc_values)?.l1();
        Ok(Some((soc, soc_values, soc_cost, l1)))
    }
}

/// `gᵀδ + ½δᵀHδ` with the upper-triangular `H`.
fn quadratic(sys: &LinearSystem, d: &[f64]) -> f64 {
    let (cp, ri, hv) = sys.hessian_upper();
    let mut q = 0.0;
    for c in 0..d.len() {
        for p in cp[c]..cp[c + 1] {
            let r = ri[p];
            let v = hv[p] * d[r] * d[c];
            q += if r == c { 0.5 * v } else { v };
        }
    }
    q + sys.gradient.iter().zip(d).map(|(g, x)| g * x).sum::<f64>()
}
