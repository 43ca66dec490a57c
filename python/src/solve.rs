//! The registered solvers, marginal covariances and the fixed-lag smoothers. Every call that
//! runs in Rust releases the GIL.

use std::sync::Mutex;

use fg_core::Key;
use fg_solvers::{FixedLagSmoother, IncrementalSettings, IncrementalSmoother, Optimizer};
use fgrcl_app::config::SmootherKind;
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::convert::{
    array2, config_err, from_json, key_of, keys_of, settings_json, solve_err, Matrix,
};
use crate::graph::FactorGraph;
use crate::values::{value_of, Values};

/// A solver's result: the optimised values and the report.
#[pyclass(module = "fgrcl", name = "Result", frozen)]
pub struct Result_ {
    #[pyo3(get)]
    values: Py<Values>,
    report: serde_json::Value,
}

#[pymethods]
impl Result_ {
    /// The report as a dict: `solver`, `size`, `initial_cost`, `final_cost`, `iterations`,
    /// `history`, `times`, `solve_seconds`, `termination`, `symbolic_reused`, `warnings`.
    #[getter]
    fn report<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        from_json(py, &self.report)
    }
    #[getter]
    fn initial_cost(&self) -> f64 {
        self.report["initial_cost"].as_f64().unwrap_or(f64::NAN)
    }
    #[getter]
    fn final_cost(&self) -> f64 {
        self.report["final_cost"].as_f64().unwrap_or(f64::NAN)
    }
    #[getter]
    fn iterations(&self) -> u64 {
        self.report["iterations"].as_u64().unwrap_or(0)
    }
    #[getter]
    fn termination(&self) -> String {
        self.report["termination"]
            .as_str()
            .unwrap_or("")
            .to_string()
    }
    fn __repr__(&self) -> String {
        format!(
            "Result({} iterations, cost {} -> {}, {})",
            self.iterations(),
            self.initial_cost(),
            self.final_cost(),
            self.termination()
        )
    }
}

/// A registered solver (`fgrcl.solvers()`), configured once and reused: the symbolic
/// factorisation is kept between calls on graphs of one pattern.
#[pyclass(module = "fgrcl")]
pub struct Solver {
    name: String,
    inner: Mutex<Box<dyn Optimizer>>,
}

#[pymethods]
impl Solver {
    /// `Solver("levenberg-marquardt", max_iterations=50)`: settings as keywords or a dict.
    #[new]
    #[pyo3(signature = (name = "levenberg-marquardt", settings = None, **kwargs))]
    fn new(
        name: &str,
        settings: Option<&Bound<'_, PyAny>>,
        kwargs: Option<&Bound<'_, PyDict>>,
    ) -> PyResult<Self> {
        let mut s = settings_json(settings)?;
        if let Some(k) = kwargs {
            if let serde_json::Value::Object(m) = settings_json(Some(k.as_any()))? {
                for (a, b) in m {
                    s[a] = b;
                }
            }
        }
        let inner = fg_solvers::build_solver(name, &s)
            .map_err(|e| config_err(format!("solver {name}: {e}")))?;
        Ok(Self {
            name: name.to_string(),
            inner: Mutex::new(inner),
        })
    }
    #[getter]
    fn name(&self) -> &str {
        &self.name
    }
    /// Optimises a copy of `values`; returns `Result(values, report)`.
    fn optimize(&self, py: Python<'_>, graph: &FactorGraph, values: &Values) -> PyResult<Result_> {
        let mut v = values.0.clone();
        let g = &graph.0;
        let inner = &self.inner;
        crate::custom::epoch();
        let report = py
            .detach(|| {
                let mut s = inner.lock().unwrap_or_else(|p| p.into_inner());
                s.optimize(g, &mut v)
            })
            .map_err(solve_err)?;
        let report = serde_json::to_value(&report).map_err(solve_err)?;
        Ok(Result_ {
            values: Py::new(py, Values(v))?,
            report,
        })
    }
}

/// Marginal covariances at `values`, in the framework's tangent coordinates.
#[pyclass(module = "fgrcl")]
pub struct Marginals(Mutex<fg_solvers::Marginals>);

#[pymethods]
impl Marginals {
    #[new]
    fn new(py: Python<'_>, graph: &FactorGraph, values: &Values) -> PyResult<Self> {
        let (g, v) = (&graph.0, &values.0);
        crate::custom::epoch();
        let m = py
            .detach(|| fg_solvers::Marginals::new(g, v))
            .map_err(solve_err)?;
        Ok(Self(Mutex::new(m)))
    }
    /// The `d × d` covariance of one key.
    fn covariance<'py>(&self, py: Python<'py>, key: &Bound<'_, PyAny>) -> PyResult<Matrix<'py>> {
        self.joint(py, &[key_of(key)?])
    }
    /// The joint covariance of several keys, blocks in the given order.
    fn joint_covariance<'py>(
        &self,
        py: Python<'py>,
        keys: &Bound<'_, PyAny>,
    ) -> PyResult<Matrix<'py>> {
        self.joint(py, &keys_of(keys)?)
    }
}

impl Marginals {
    fn joint<'py>(&self, py: Python<'py>, keys: &[Key]) -> PyResult<Matrix<'py>> {
        let m = &self.0;
        let c = py
            .detach(|| {
                m.lock()
                    .unwrap_or_else(|p| p.into_inner())
                    .joint_covariance(keys)
            })
            .map_err(solve_err)?;
        array2(py, &c)
    }
}

fn new_values(obj: &Bound<'_, PyAny>) -> PyResult<Vec<(Key, fg_core::Value)>> {
    if let Ok(v) = obj.cast::<Values>() {
        let v = v.borrow();
        let mut out: Vec<_> = v.0.iter().map(|(k, x)| (k, x.clone())).collect();
        out.sort_by_key(|(k, _)| *k);
        return Ok(out);
    }
    let mut out = Vec::new();
    for kv in obj.call_method0("items")?.try_iter()? {
        let (k, x): (Bound<'_, PyAny>, Bound<'_, PyAny>) = kv?.extract()?;
        out.push((key_of(&k)?, value_of(&x, None)?));
    }
    Ok(out)
}

fn factor_list(obj: &Bound<'_, PyAny>) -> PyResult<Vec<Box<dyn fg_core::Factor>>> {
    let mut g = FactorGraph::default();
    g.add_any(obj)?;
    Ok(g.0.iter().map(|(_, f)| f.clone_box()).collect())
}

/// A fixed-lag smoother behind the framework's one smoother interface: `"batch"` (re-solved
/// window with Schur-complement marginalisation) or `"incremental"` (kept factorised).
#[pyclass(module = "fgrcl")]
pub struct Smoother {
    kind: String,
    inner: Mutex<Box<dyn fg_solvers::Smoother>>,
}

#[pymethods]
impl Smoother {
    /// `Smoother("incremental", lag=10, settings={...})`; the batch smoother takes a `solver`
    /// and its `settings`, and `marginalize=False` drops leaving variables instead.
    #[new]
    #[pyo3(signature = (kind = "incremental", lag = 10, solver = "levenberg-marquardt", settings = None, marginalize = true))]
    fn new(
        kind: &str,
        lag: usize,
        solver: &str,
        settings: Option<&Bound<'_, PyAny>>,
        marginalize: bool,
    ) -> PyResult<Self> {
        if lag == 0 {
            return Err(config_err("lag: must be at least 1"));
        }
        let s = settings_json(settings)?;
        let known: SmootherKind =
            fgrcl_app::commands::by_name(kind).map_err(|e| config_err(format!("kind: {e}")))?;
        let inner: Box<dyn fg_solvers::Smoother> = match known {
            SmootherKind::Batch => {
                let opt = fg_solvers::build_solver(solver, &s)
                    .map_err(|e| config_err(format!("solver {solver}: {e}")))?;
                Box::new(FixedLagSmoother::new(opt, lag, marginalize))
            }
            SmootherKind::Incremental => {
                if !marginalize {
                    return Err(config_err("marginalize=False is for the batch smoother"));
                }
                let st: IncrementalSettings =
                    fg_core::registry::deserialize_section("settings", &s).map_err(config_err)?;
                Box::new(IncrementalSmoother::new(st, lag).map_err(config_err)?)
            }
        };
        Ok(Self {
            kind: kind.to_string(),
            inner: Mutex::new(inner),
        })
    }
    #[getter]
    fn kind(&self) -> &str {
        &self.kind
    }
    #[getter]
    fn lag(&self, py: Python<'_>) -> usize {
        py.detach(|| self.lock().lag())
    }
    /// The newest step, or `None` before the first.
    #[getter]
    fn newest(&self, py: Python<'_>) -> Option<usize> {
        py.detach(|| self.lock().newest())
    }
    /// A copy of the window's estimate.
    fn values(&self, py: Python<'_>) -> Values {
        Values(py.detach(|| self.lock().values().clone()))
    }
    /// Adds one step after the newest (its new variables with initial values, as `Values` or
    /// a dict, and its new factors), moves the window and solves; returns the step's summary
    /// (`seconds`, `iterations`, `relinearized`, `refactored`, `marginalized` steps, `rejected`).
    fn update<'py>(
        &self,
        py: Python<'py>,
        values: &Bound<'_, PyAny>,
        factors: &Bound<'_, PyAny>,
    ) -> PyResult<Bound<'py, PyAny>> {
        let (vs, fs) = (new_values(values)?, factor_list(factors)?);
        let r = self.detached(py, |s| s.update(vs, fs))?;
        let d = serde_json::json!({
            "seconds": r.seconds, "iterations": r.iterations,
            "relinearized": r.relinearized, "refactored": r.refactored,
            "marginalized": r.marginalized, "rejected": r.rejected,
        });
        from_json(py, &d)
    }
    /// Adds variables of `step` (possibly older than the newest) and factors, without solving.
    fn insert(
        &self,
        py: Python<'_>,
        step: usize,
        values: &Bound<'_, PyAny>,
        factors: &Bound<'_, PyAny>,
    ) -> PyResult<()> {
        let (vs, fs) = (new_values(values)?, factor_list(factors)?);
        self.detached(py, |s| s.insert(step, vs, fs))
    }
    /// Marginalises every step older than `newest + 1 − lag`.
    fn advance(&self, py: Python<'_>, newest: usize) -> PyResult<()> {
        self.detached(py, |s| s.advance(newest).map(|_| ()))
    }
    /// Solves the window in place.
    fn solve(&self, py: Python<'_>) -> PyResult<()> {
        self.detached(py, |s| s.solve().map(|_| ()))
    }
    /// The joint marginal covariance of keys of the window.
    fn joint_covariance<'py>(
        &self,
        py: Python<'py>,
        keys: &Bound<'_, PyAny>,
    ) -> PyResult<Matrix<'py>> {
        let ks = keys_of(keys)?;
        let c = self.detached(py, |s| {
            let mut c = s.covariances()?;
            s.joint_covariance(&mut c, &ks)
        })?;
        array2(py, &c)
    }
}

type SmootherBox = Box<dyn fg_solvers::Smoother>;

impl Smoother {
    fn lock(&self) -> std::sync::MutexGuard<'_, SmootherBox> {
        self.inner.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// Runs `f` on the smoother with the GIL released.
    fn detached<T: Send>(
        &self,
        py: Python<'_>,
        f: impl FnOnce(&mut SmootherBox) -> Result<T, fg_solvers::SolveError> + Send,
    ) -> PyResult<T> {
        crate::custom::epoch();
        py.detach(|| f(&mut self.lock())).map_err(solve_err)
    }
}
