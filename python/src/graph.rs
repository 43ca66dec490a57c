//! `Factor` (any registered kind, by name, with its config and measurement as for `fgrcl
//! plugins`) and `FactorGraph`.

use fg_core::factor::{error as factor_error, jacobian_cols, linearize};
use fg_core::registry::build_factor;
use fg_core::CheckOptions;
use numpy::PyArray2;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};
use serde_json::Value as Json;

use crate::convert::{
    array1, config_err, factor_err, from_json, input_err, keys_of, settings_json, to_json,
};
use crate::custom::CustomFactors;
use crate::values::Values;

/// One factor of a registered kind (or a custom Python factor).
#[pyclass(module = "fgrcl")]
pub struct Factor(pub Box<dyn fg_core::Factor>);

impl Clone for Factor {
    fn clone(&self) -> Self {
        Self(self.0.clone_box())
    }
}

fn rows_of(dim: usize, cols: usize, colmajor: &[f64]) -> Vec<Vec<f64>> {
    (0..dim)
        .map(|i| (0..cols).map(|j| colmajor[j * dim + i]).collect())
        .collect()
}

fn matrix<'py>(
    py: Python<'py>,
    rows: usize,
    cols: usize,
    colmajor: &[f64],
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    if rows == 0 || cols == 0 {
        return Ok(PyArray2::zeros(py, [rows, cols], false));
    }
    Ok(PyArray2::from_vec2(py, &rows_of(rows, cols, colmajor))?)
}

#[pymethods]
impl Factor {
    /// `Factor("between_pose2", ["x0", "x1"], z=Pose2(1, 0, 0), config={"noise": ...})`: the
    /// measurement's fields as keyword arguments, the kind's shared settings as `config`
    /// (`fgrcl.factor_kinds()` lists both schemas).
    #[new]
    #[pyo3(signature = (kind, keys, config = None, **measurement))]
    fn new(
        kind: &str,
        keys: &Bound<'_, PyAny>,
        config: Option<&Bound<'_, PyAny>>,
        measurement: Option<&Bound<'_, PyDict>>,
    ) -> PyResult<Self> {
        let keys: Vec<String> = keys_of(keys)?.iter().map(|k| k.to_string()).collect();
        let mut m = match measurement {
            Some(d) => to_json(d.as_any())?,
            None => Json::Object(Default::default()),
        };
        // Unary kinds name their variable `key`, the others `keys`.
        let unary = fg_core::registry::factor_plugin(kind)
            .map(|p| (p.measurement_fields)().iter().any(|f| f.name == "key"))
            .unwrap_or(false);
        match (unary, keys.as_slice()) {
            (true, [k]) => m["key"] = Json::from(k.clone()),
            _ => m["keys"] = Json::from(keys),
        }
        let c = settings_json(config)?;
        build_factor(kind, &c, &m)
            .map(Self)
            .map_err(|e| input_err(format!("factor {kind}: {e}")))
    }
    #[getter]
    fn kind(&self) -> &'static str {
        self.0.kind()
    }
    #[getter]
    fn keys(&self) -> Vec<String> {
        self.0.keys().iter().map(|k| k.to_string()).collect()
    }
    /// Residual dimension.
    #[getter]
    fn dim(&self) -> usize {
        self.0.dim()
    }
    #[getter]
    fn weight(&self) -> f64 {
        self.0.weight()
    }
    /// The cost `w ρ(‖W r‖)` at `values`.
    fn error(&self, py: Python<'_>, values: &Values) -> PyResult<f64> {
        let (f, v) = (&*self.0, &values.0);
        crate::custom::epoch();
        py.detach(|| factor_error(f, v)).map_err(factor_err)
    }
    /// The unwhitened residual `r(x)`.
    fn residual<'py>(&self, py: Python<'py>, values: &Values) -> PyResult<Bound<'py, PyAny>> {
        let (f, v) = (&*self.0, &values.0);
        let mut r = vec![0.0; f.dim()];
        crate::custom::epoch();
        py.detach(|| f.evaluate(v, &mut r, None))
            .map_err(factor_err)?;
        Ok(array1(py, &r).into_any())
    }
    /// `(r, [J_1, ..., J_k])`: the unwhitened residual and the Jacobian block of each key
    /// with respect to its canonical retraction.
    fn jacobians<'py>(&self, py: Python<'py>, values: &Values) -> PyResult<Bound<'py, PyAny>> {
        let (f, v) = (&*self.0, &values.0);
        let (mut r, mut j) = buffers(f, v)?;
        crate::custom::epoch();
        py.detach(|| f.evaluate(v, &mut r, Some(&mut j)))
            .map_err(factor_err)?;
        blocks(py, f, v, &r, &j)
    }
    /// `(b, [A_1, ..., A_k], cost)`: the whitened, weighted residual and Jacobian blocks
    /// (what the solvers assemble) and the cost.
    fn linearize<'py>(&self, py: Python<'py>, values: &Values) -> PyResult<Bound<'py, PyAny>> {
        let (f, v) = (&*self.0, &values.0);
        let (mut r, mut j) = buffers(f, v)?;
        crate::custom::epoch();
        let cost = py
            .detach(|| linearize(f, v, &mut r, &mut j))
            .map_err(factor_err)?;
        let t = blocks(py, f, v, &r, &j)?;
        let (b, a): (Bound<'_, PyAny>, Bound<'_, PyAny>) = t.extract()?;
        Ok((b, a, cost).into_pyobject(py)?.into_any())
    }
    /// The factor's JSON form (as in a saved graph).
    fn to_dict<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let v = serde_json::to_value(&self.0).map_err(input_err)?;
        from_json(py, &v)
    }
    fn __repr__(&self) -> String {
        format!(
            "Factor({}, [{}])",
            self.0.kind(),
            fg_core::factor::format_keys(self.0.keys())
        )
    }
}

/// Residual and Jacobian buffers of a factor at `values`, refused past 10⁷ Jacobian entries.
fn buffers(f: &dyn fg_core::Factor, v: &fg_core::Values) -> PyResult<(Vec<f64>, Vec<f64>)> {
    let cols = jacobian_cols(f, v).map_err(input_err)?;
    let n = f.dim().saturating_mul(cols);
    if n > 10_000_000 {
        return Err(input_err(format!(
            "factor {} on [{}]: its Jacobian would have {} × {cols} entries, more than 10⁷",
            f.kind(),
            fg_core::factor::format_keys(f.keys()),
            f.dim()
        )));
    }
    Ok((vec![0.0; f.dim()], vec![0.0; n]))
}

fn blocks<'py>(
    py: Python<'py>,
    f: &dyn fg_core::Factor,
    v: &fg_core::Values,
    r: &[f64],
    j: &[f64],
) -> PyResult<Bound<'py, PyAny>> {
    let m = f.dim();
    let list = PyList::empty(py);
    let mut c0 = 0;
    for &k in f.keys() {
        let d = v.value(k).map_err(input_err)?.dim();
        list.append(matrix(py, m, d, &j[c0 * m..(c0 + d) * m])?)?;
        c0 += d;
    }
    Ok((array1(py, r), list).into_pyobject(py)?.into_any())
}

/// A factor graph.
#[pyclass(module = "fgrcl")]
#[derive(Default)]
pub struct FactorGraph(pub fg_core::FactorGraph);

impl FactorGraph {
    /// Adds a `Factor`, a `CustomFactors` batch or a list of either; returns the ids.
    pub fn add_any(&mut self, obj: &Bound<'_, PyAny>) -> PyResult<Vec<u64>> {
        if let Ok(f) = obj.cast::<Factor>() {
            let id = self.0.add(f.borrow().0.clone_box()).map_err(input_err)?;
            return Ok(vec![id.0]);
        }
        if let Ok(c) = obj.cast::<CustomFactors>() {
            let mut ids = Vec::new();
            for f in c.borrow().factors() {
                ids.push(self.0.add(f).map_err(input_err)?.0);
            }
            return Ok(ids);
        }
        if obj.is_instance_of::<PyList>() || obj.is_instance_of::<pyo3::types::PyTuple>() {
            let mut ids = Vec::new();
            for x in obj.try_iter()? {
                ids.extend(self.add_any(&x?)?);
            }
            return Ok(ids);
        }
        Err(input_err(format!(
            "add: expected a Factor, CustomFactors or a list of them, got a {}",
            obj.get_type().name()?
        )))
    }
}

#[pymethods]
impl FactorGraph {
    #[new]
    fn new() -> Self {
        Self::default()
    }
    /// Adds a `Factor`, a `CustomFactors` batch or a list of them; returns the new factor ids
    /// (one int for a single `Factor`).
    fn add<'py>(
        &mut self,
        py: Python<'py>,
        factor: &Bound<'_, PyAny>,
    ) -> PyResult<Bound<'py, PyAny>> {
        let ids = self.add_any(factor)?;
        if factor.cast::<Factor>().is_ok() {
            return Ok(ids[0].into_pyobject(py)?.into_any());
        }
        Ok(ids.into_pyobject(py)?.into_any())
    }
    /// Removes a factor by id; returns it, or `None` when there is none.
    fn remove(&mut self, id: u64) -> Option<Factor> {
        self.0.remove(fg_core::FactorId(id)).map(Factor)
    }
    fn __len__(&self) -> usize {
        self.0.len()
    }
    /// The factor with this id.
    fn __getitem__(&self, id: u64) -> PyResult<Factor> {
        self.0
            .get(fg_core::FactorId(id))
            .map(|f| Factor(f.clone_box()))
            .ok_or_else(|| pyo3::exceptions::PyKeyError::new_err(format!("no factor {id}")))
    }
    /// The factors' ids in insertion order.
    fn ids(&self) -> Vec<u64> {
        self.0.iter().map(|(id, _)| id.0).collect()
    }
    /// `Σ w ρ(‖W r‖)` at `values`.
    fn error(&self, py: Python<'_>, values: &Values) -> PyResult<f64> {
        let (g, v) = (&self.0, &values.0);
        crate::custom::epoch();
        py.detach(|| g.error(v)).map_err(factor_err)
    }
    /// Linearises every factor at `values` (what a solver does once per iteration):
    /// `{"cost", "b", "rows", "cols", "data", "keys", "offsets", "shape"}`, the whitened
    /// Jacobian `A` in coordinate form (`scipy.sparse.coo_matrix((data, (rows, cols)),
    /// shape)`), columns ordered by key (`offsets[i]` the first column of `keys[i]`), and `b`
    /// the whitened residual, so that the Gauss-Newton step solves `min ‖A δ + b‖`.
    fn linearize<'py>(&self, py: Python<'py>, values: &Values) -> PyResult<Bound<'py, PyAny>> {
        let (g, v) = (&self.0, &values.0);
        crate::custom::epoch();
        let lin = py.detach(|| linearize_all(g, v)).map_err(factor_err)?;
        let d = PyDict::new(py);
        d.set_item("cost", lin.cost)?;
        d.set_item("b", array1(py, &lin.b))?;
        d.set_item("rows", numpy::PyArray1::from_vec(py, lin.rows))?;
        d.set_item("cols", numpy::PyArray1::from_vec(py, lin.cols))?;
        d.set_item("data", numpy::PyArray1::from_vec(py, lin.data))?;
        d.set_item(
            "keys",
            lin.keys.iter().map(|k| k.to_string()).collect::<Vec<_>>(),
        )?;
        d.set_item("offsets", lin.offsets)?;
        d.set_item("shape", (lin.b.len(), lin.width))?;
        Ok(d.into_any())
    }
    /// The graph and `values` as versioned JSON text (`fgrcl graph` and the solvers read it).
    fn to_json(&self, py: Python<'_>, values: &Values) -> PyResult<String> {
        let (g, v) = (&self.0, &values.0);
        py.detach(|| g.to_json(v)).map_err(input_err)
    }
    /// `(graph, values)` from the versioned JSON text.
    #[staticmethod]
    fn from_json(py: Python<'_>, text: &str) -> PyResult<(FactorGraph, Values)> {
        let (g, v) = py
            .detach(|| fg_core::FactorGraph::from_json(text))
            .map_err(input_err)?;
        Ok((FactorGraph(g), Values(v)))
    }
    /// Adds the gauge prior `fgrcl solve` adds to a graph without priors (on the smallest key:
    /// σ 1e-3 rad / 1e-2 m in 3-D, (1e-3 m, 1e-3 m, 1e-4 rad) in 2-D); returns the key.
    #[pyo3(signature = (values, chart = "se3"))]
    fn add_gauge_prior(&mut self, values: &Values, chart: &str) -> PyResult<Option<String>> {
        let c: fg_core::PoseChart = chart
            .parse()
            .map_err(|e: String| config_err(format!("chart: {e}")))?;
        Ok(
            fgrcl_app::commands::solve::add_gauge_prior(&mut self.0, &values.0, c)
                .map(|k| k.to_string()),
        )
    }
    fn __repr__(&self) -> String {
        format!("FactorGraph({} factors)", self.0.len())
    }
}

/// Compares a factor's Jacobians with central differences on its manifold at `values`;
/// returns `{"kind", "residual_dim", "blocks": [...], "max_rel_error", "tolerance", "passed"}`.
#[pyfunction]
#[pyo3(signature = (factor, values, tolerance = 1e-6, step = None))]
pub fn check_jacobians<'py>(
    py: Python<'py>,
    factor: &Factor,
    values: &Values,
    tolerance: f64,
    step: Option<f64>,
) -> PyResult<Bound<'py, PyAny>> {
    let (f, v) = (&*factor.0, &values.0);
    if !(tolerance.is_finite() && tolerance > 0.0) {
        return Err(config_err(format!(
            "tolerance: {tolerance}, expected a finite positive number"
        )));
    }
    if let Some(h) = step.filter(|h| !(h.is_finite() && *h > 0.0)) {
        return Err(config_err(format!(
            "step: {h}, expected a finite positive number"
        )));
    }
    let opts = CheckOptions { step, tolerance };
    crate::custom::epoch();
    let rep = py
        .detach(|| fg_core::check_jacobians(f, v, &opts))
        .map_err(factor_err)?;
    let mut j = serde_json::to_value(&rep).map_err(input_err)?;
    j["passed"] = Json::Bool(rep.passed());
    from_json(py, &j)
}

/// A graph's linearisation in coordinate form.
struct Linearized {
    cost: f64,
    b: Vec<f64>,
    rows: Vec<i64>,
    cols: Vec<i64>,
    data: Vec<f64>,
    keys: Vec<fg_core::Key>,
    offsets: Vec<usize>,
    width: usize,
}

fn linearize_all(
    g: &fg_core::FactorGraph,
    v: &fg_core::Values,
) -> Result<Linearized, fg_core::FactorError> {
    let mut keys: Vec<fg_core::Key> = v.keys().collect();
    keys.sort();
    let mut offsets = Vec::with_capacity(keys.len());
    let mut col = std::collections::HashMap::with_capacity(keys.len());
    let mut width = 0;
    for &k in &keys {
        offsets.push(width);
        col.insert(k, width);
        width += v.value(k)?.dim();
    }
    let mut out = Linearized {
        cost: 0.0,
        b: Vec::new(),
        rows: Vec::new(),
        cols: Vec::new(),
        data: Vec::new(),
        keys,
        offsets,
        width,
    };
    let (mut r, mut j) = (Vec::new(), Vec::new());
    for (_, f) in g.iter() {
        let m = f.dim();
        let cols = jacobian_cols(f, v)?;
        if m.saturating_mul(cols) > 10_000_000 {
            return Err(fg_core::FactorError::Invalid {
                field: format!(
                    "factor {} on [{}]",
                    f.kind(),
                    fg_core::factor::format_keys(f.keys())
                ),
                reason: format!("its Jacobian would have {m} × {cols} entries, more than 10⁷"),
            });
        }
        r.resize(m, 0.0);
        j.resize(m * cols, 0.0);
        out.cost += linearize(f, v, &mut r, &mut j)?;
        let row0 = out.b.len();
        out.b.extend_from_slice(&r);
        let mut c0 = 0;
        for &k in f.keys() {
            let d = v.value(k)?.dim();
            let base = col[&k];
            for c in 0..d {
                for i in 0..m {
                    out.rows.push((row0 + i) as i64);
                    out.cols.push((base + c) as i64);
                    out.data.push(j[(c0 + c) * m + i]);
                }
            }
            c0 += d;
        }
    }
    Ok(out)
}
