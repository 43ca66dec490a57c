//! Custom factors whose residual is a Python function, usable in every solver and smoother.
//!
//! A batch of `N` factors of one shape shares one function. The function is called once for
//! every factor of the batch whose keys are in the values being evaluated, with numpy arrays
//! stacked over those factors: `f(x, data)` with `x[k]` of shape `(M, *shape_k)` (`Pose2`:
//! `[x, y, θ]`; `Pose3`: the 4×4 matrix; `Rot3`: 3×3; points and vectors as they are) and
//! `data` the matching rows of the batch's data (or `None`). It returns the residuals
//! `(M, dim)` or, with `jacobians=True`, `(r, [J_1, ..., J_k])` with `J_k` of shape
//! `(M, dim, d_k)`, the derivative with respect to the key's canonical retraction (right
//! perturbations for poses and rotations). Without Jacobians they are central differences on
//! the manifold, taken in the same stacked calls. The results are kept until a factor of the
//! batch is evaluated at other values, so a solver's linearisation of `N` factors costs one
//! call (or `1 + 2 Σ d_k` without Jacobians), not `N`.
//!
//! A single factor (`vectorized=False`) gets the arrays without the leading axis, as GTSAM's
//! `CustomFactor` does.

use std::sync::{Arc, Mutex};

use fg_core::factor::FactorError;
use fg_core::{Key, NoiseModel, RobustKernel, Value, Values, VariableKind};
use numpy::ndarray::{ArrayD, IxDyn};
use numpy::{PyArrayDyn, PyArrayMethods, PyUntypedArrayMethods};
use pyo3::prelude::*;
use pyo3::types::{PyList, PyTuple};
use serde::{Deserialize, Serialize};

use crate::convert::{input_err, keys_of, to_json};
use crate::graph::Factor;

/// The variable of one key slot: kind, numbers passed to Python, tangent dimension.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Slot {
    kind: VariableKind,
    ambient: usize,
    tangent: usize,
}

fn slot_of(v: &Value) -> Slot {
    let (ambient, tangent) = match v {
        Value::Pose2(_) => (3, 3),
        Value::Pose3(_) => (16, 6),
        Value::Rot3(_) => (9, 3),
        Value::Point2(_) => (2, 2),
        Value::Point3(_) => (3, 3),
        Value::Vector(x) => (x.len(), x.len()),
    };
    Slot {
        kind: v.kind(),
        ambient,
        tangent,
    }
}

fn shape_of(s: Slot) -> Vec<usize> {
    match s.kind {
        VariableKind::Pose3 => vec![4, 4],
        VariableKind::Rot3 => vec![3, 3],
        _ => vec![s.ambient],
    }
}

/// Appends the numbers Python sees for `v`.
fn push_ambient(v: &Value, out: &mut Vec<f64>) {
    match v {
        Value::Pose2(p) => out.extend_from_slice(&[p.t.x, p.t.y, p.theta]),
        Value::Pose3(p) => {
            let r = p.rot.matrix();
            for i in 0..3 {
                out.extend_from_slice(&[r[(i, 0)], r[(i, 1)], r[(i, 2)], p.t[i]]);
            }
            out.extend_from_slice(&[0.0, 0.0, 0.0, 1.0]);
        }
        Value::Rot3(q) => {
            let r = q.matrix();
            for i in 0..3 {
                out.extend_from_slice(&[r[(i, 0)], r[(i, 1)], r[(i, 2)]]);
            }
        }
        Value::Point2(p) => out.extend_from_slice(p.as_slice()),
        Value::Point3(p) => out.extend_from_slice(p.as_slice()),
        Value::Vector(x) => out.extend_from_slice(x.as_slice()),
    }
}

/// What the last call computed.
#[derive(Default)]
struct Cache {
    slots: Option<Vec<Slot>>,
    /// Per factor: its inputs at the last call (empty when not evaluated).
    inputs: Vec<Vec<f64>>,
    /// Per factor: residual, then (when computed) the column-major Jacobian.
    residuals: Vec<Vec<f64>>,
    jacobians: Vec<Option<Vec<f64>>>,
    /// Python calls made (for the cost measurements).
    calls: u64,
}

/// `N` factors sharing one Python function.
pub struct Batch {
    name: String,
    func: Py<PyAny>,
    arity: usize,
    dim: usize,
    keys: Vec<Key>,
    data: Option<Py<PyAny>>,
    vectorized: bool,
    analytic: bool,
    noise: NoiseModel,
    robust: Option<RobustKernel>,
    cache: Mutex<Cache>,
}

impl Batch {
    fn len(&self) -> usize {
        self.keys.len() / self.arity
    }

    fn row_keys(&self, i: usize) -> &[Key] {
        &self.keys[i * self.arity..(i + 1) * self.arity]
    }

    fn fail(&self, i: usize, reason: impl std::fmt::Display) -> FactorError {
        FactorError::Invalid {
            field: format!(
                "custom factor `{}` on [{}]",
                self.name,
                fg_core::factor::format_keys(self.row_keys(i))
            ),
            reason: reason.to_string(),
        }
    }

    /// Row `i`'s inputs, or `None` when a key is missing or of another shape.
    fn gather(&self, values: &Values, i: usize, slots: &[Slot]) -> Option<Vec<f64>> {
        let mut out = Vec::with_capacity(slots.iter().map(|s| s.ambient).sum());
        for (k, s) in self.row_keys(i).iter().zip(slots) {
            let v = values.value(*k).ok()?;
            if slot_of(v) != *s {
                return None;
            }
            push_ambient(v, &mut out);
        }
        Some(out)
    }

    fn evaluate(
        &self,
        i: usize,
        values: &Values,
        r: &mut [f64],
        jac: Option<&mut [f64]>,
    ) -> Result<(), FactorError> {
        let own: Vec<Slot> = self
            .row_keys(i)
            .iter()
            .map(|k| values.value(*k).map(slot_of))
            .collect::<Result<_, _>>()?;
        let mut c = self.cache.lock().unwrap_or_else(|p| p.into_inner());
        let slots = c.slots.get_or_insert_with(|| own.clone()).clone();
        if slots != own {
            return Err(self.fail(
                i,
                format!(
                    "its variables are {:?}, the batch's first evaluated factor had {:?}",
                    own.iter().map(|s| s.kind.name()).collect::<Vec<_>>(),
                    slots.iter().map(|s| s.kind.name()).collect::<Vec<_>>()
                ),
            ));
        }
        let x = self
            .gather(values, i, &slots)
            .ok_or_else(|| self.fail(i, "a key is missing"))?;
        let want_jac = jac.is_some();
        let fresh = c.inputs[i] == x && (!want_jac || c.jacobians[i].is_some());
        if !fresh {
            self.recompute(&mut c, values, &slots, want_jac)?;
        }
        if c.inputs[i] != x {
            return Err(self.fail(i, "was not evaluated (internal)"));
        }
        r.copy_from_slice(&c.residuals[i]);
        if let Some(j) = jac {
            match &c.jacobians[i] {
                Some(cj) if cj.len() == j.len() => j.copy_from_slice(cj),
                _ => return Err(self.fail(i, "no Jacobian was computed")),
            }
        }
        Ok(())
    }

    /// Calls the function for every factor whose keys are in `values`.
    fn recompute(
        &self,
        c: &mut Cache,
        values: &Values,
        slots: &[Slot],
        want_jac: bool,
    ) -> Result<(), FactorError> {
        let n = self.len();
        let mut rows = Vec::new();
        let mut inputs = Vec::new();
        for i in 0..n {
            match self.gather(values, i, slots) {
                Some(x) => {
                    rows.push(i);
                    inputs.push(x);
                }
                None => c.inputs[i].clear(),
            }
        }
        let cols: usize = slots.iter().map(|s| s.tangent).sum();
        let (res, jacs) = Python::attach(|py| -> Result<_, FactorError> {
            let data = self
                .data_rows(py, &rows, n)
                .map_err(|e| self.fail(rows[0], e))?;
            let (res, mut jacs) = self
                .call(py, slots, &inputs, &data, &mut c.calls)
                .map_err(|e| self.fail(rows[0], e))?;
            if jacs.is_none() && want_jac {
                jacs = Some(
                    self.differences(py, values, &rows, slots, &inputs, &data, &mut c.calls)
                        .map_err(|e| self.fail(rows[0], e))?,
                );
            }
            Ok((res, jacs))
        })?;
        let m = self.dim;
        for (p, &i) in rows.iter().enumerate() {
            c.residuals[i] = res[p * m..(p + 1) * m].to_vec();
            c.jacobians[i] = jacs
                .as_ref()
                .map(|j| j[p * m * cols..(p + 1) * m * cols].to_vec());
        }
        for (x, &i) in inputs.into_iter().zip(&rows) {
            c.inputs[i] = x;
        }
        Ok(())
    }

    /// The data rows of `rows` (all of it when every factor is evaluated).
    fn data_rows<'py>(
        &self,
        py: Python<'py>,
        rows: &[usize],
        n: usize,
    ) -> PyResult<Bound<'py, PyAny>> {
        let Some(d) = &self.data else {
            return Ok(py.None().into_bound(py));
        };
        let d = d.bind(py).clone();
        if !self.vectorized {
            return Ok(d);
        }
        if rows.len() == n {
            return Ok(d);
        }
        let idx = numpy::PyArray1::from_vec(py, rows.iter().map(|&i| i as i64).collect());
        d.get_item(idx)
    }

    /// One call: stacked inputs in, residuals (row-major `M × dim`) and, when the function
    /// gives them, Jacobians (per row column-major `dim × cols`) out.
    fn call(
        &self,
        py: Python<'_>,
        slots: &[Slot],
        inputs: &[Vec<f64>],
        data: &Bound<'_, PyAny>,
        calls: &mut u64,
    ) -> PyResult<(Vec<f64>, Option<Vec<f64>>)> {
        let m = inputs.len();
        let xs = PyList::empty(py);
        let mut off = 0;
        for s in slots {
            let mut buf = Vec::with_capacity(m * s.ambient);
            for x in inputs {
                buf.extend_from_slice(&x[off..off + s.ambient]);
            }
            off += s.ambient;
            let mut shape = shape_of(*s);
            if self.vectorized {
                shape.insert(0, m);
            }
            let a = ArrayD::from_shape_vec(IxDyn(&shape), buf)
                .map_err(|e| input_err(format!("input array: {e}")))?;
            xs.append(PyArrayDyn::from_owned_array(py, a))?;
        }
        *calls += 1;
        let out = self.func.bind(py).call1((xs, data))?;
        let (r, js) = if self.analytic {
            let t = out.cast::<PyTuple>().map_err(|_| {
                input_err(
                    "with jacobians=True the function must return (residual, [J_1, ..., J_k])",
                )
            })?;
            if t.len() != 2 {
                return Err(input_err("expected (residual, [J_1, ..., J_k])"));
            }
            (t.get_item(0)?, Some(t.get_item(1)?))
        } else {
            (out, None)
        };
        let lead = |what: &str| {
            if self.vectorized {
                format!("({m}, {what})")
            } else {
                format!("({what})")
            }
        };
        let res = self.read(&r, &[self.dim], m, &lead(&self.dim.to_string()), "residual")?;
        let Some(js) = js else {
            return Ok((res, None));
        };
        let js: Vec<Bound<'_, PyAny>> = js.try_iter()?.collect::<PyResult<_>>()?;
        if js.len() != slots.len() {
            return Err(input_err(format!(
                "expected {} Jacobian blocks (one per key), got {}",
                slots.len(),
                js.len()
            )));
        }
        let cols: usize = slots.iter().map(|s| s.tangent).sum();
        let dim = self.dim;
        let mut jac = vec![0.0; m * dim * cols];
        let mut c0 = 0;
        for (k, (j, s)) in js.iter().zip(slots).enumerate() {
            let d = s.tangent;
            let block = self.read(
                j,
                &[dim, d],
                m,
                &lead(&format!("{dim}, {d}")),
                &format!("J_{}", k + 1),
            )?;
            for p in 0..m {
                for row in 0..dim {
                    for col in 0..d {
                        jac[p * dim * cols + (c0 + col) * dim + row] =
                            block[(p * dim + row) * d + col];
                    }
                }
            }
            c0 += d;
        }
        Ok((res, Some(jac)))
    }

    /// A returned array of shape `(m, *shape)` (or `shape` for a single factor), row-major.
    fn read(
        &self,
        obj: &Bound<'_, PyAny>,
        shape: &[usize],
        m: usize,
        expect: &str,
        what: &str,
    ) -> PyResult<Vec<f64>> {
        let py = obj.py();
        let arr = match obj.cast::<PyArrayDyn<f64>>() {
            Ok(a) if a.is_c_contiguous() => a.clone(),
            _ => py
                .import("numpy")?
                .call_method1("ascontiguousarray", (obj, "float64"))
                .map_err(|e| input_err(format!("{what}: not a numeric array ({e})")))?
                .cast_into::<PyArrayDyn<f64>>()
                .map_err(|_| input_err(format!("{what}: not a float array")))?,
        };
        let mut want: Vec<usize> = shape.to_vec();
        if self.vectorized {
            want.insert(0, m);
        }
        // A residual of dimension 1 may come without its last axis.
        let ok = arr.shape() == want.as_slice()
            || (shape == [1] && arr.shape() == &want[..want.len() - 1]);
        if !ok {
            return Err(input_err(format!(
                "{what}: expected shape {expect}, got {:?}",
                arr.shape()
            )));
        }
        let ro = arr.readonly();
        let v = ro
            .as_slice()
            .map_err(|e| input_err(format!("{what}: {e}")))?
            .to_vec();
        if let Some(x) = v.iter().find(|x| !x.is_finite()) {
            return Err(input_err(format!("{what}: entry {x} is not finite")));
        }
        Ok(v)
    }

    /// Central differences on each key's retraction, stacked: two calls per tangent column.
    #[allow(clippy::too_many_arguments)]
    fn differences(
        &self,
        py: Python<'_>,
        values: &Values,
        rows: &[usize],
        slots: &[Slot],
        inputs: &[Vec<f64>],
        data: &Bound<'_, PyAny>,
        calls: &mut u64,
    ) -> PyResult<Vec<f64>> {
        let (m, dim) = (rows.len(), self.dim);
        let cols: usize = slots.iter().map(|s| s.tangent).sum();
        let mut jac = vec![0.0; m * dim * cols];
        let (mut c0, mut a0) = (0, 0);
        for (k, s) in slots.iter().enumerate() {
            let h = s.kind.default_step();
            for t in 0..s.tangent {
                let mut e = vec![0.0; s.tangent];
                let mut sides = Vec::with_capacity(2);
                for sign in [1.0, -1.0] {
                    e[t] = sign * h;
                    let mut xs = inputs.to_vec();
                    for (p, &i) in rows.iter().enumerate() {
                        let v = values
                            .value(self.row_keys(i)[k])
                            .map_err(input_err)?
                            .retract(&e);
                        let mut amb = Vec::with_capacity(s.ambient);
                        push_ambient(&v, &mut amb);
                        xs[p][a0..a0 + s.ambient].copy_from_slice(&amb);
                    }
                    sides.push(self.call(py, slots, &xs, data, calls)?.0);
                }
                for p in 0..m {
                    for row in 0..dim {
                        let d = (sides[0][p * dim + row] - sides[1][p * dim + row]) / (2.0 * h);
                        jac[p * dim * cols + (c0 + t) * dim + row] = d;
                    }
                }
            }
            c0 += s.tangent;
            a0 += s.ambient;
        }
        Ok(jac)
    }
}

/// One factor of a [`Batch`].
#[derive(Clone)]
pub struct PyFactor {
    batch: Arc<Batch>,
    index: usize,
    keys: Vec<Key>,
}

impl std::fmt::Debug for PyFactor {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "PyFactor({} #{})", self.batch.name, self.index)
    }
}

impl Serialize for PyFactor {
    fn serialize<S: serde::Serializer>(&self, _s: S) -> Result<S::Ok, S::Error> {
        Err(serde::ser::Error::custom(format!(
            "custom factor `{}` cannot be saved: its residual is a Python function",
            self.batch.name
        )))
    }
}

impl<'de> Deserialize<'de> for PyFactor {
    fn deserialize<D: serde::Deserializer<'de>>(_d: D) -> Result<Self, D::Error> {
        Err(serde::de::Error::custom(
            "a custom Python factor cannot be loaded from a file",
        ))
    }
}

#[typetag::serde(name = "python")]
impl fg_core::Factor for PyFactor {
    fn kind(&self) -> &'static str {
        "python"
    }
    fn keys(&self) -> &[Key] {
        &self.keys
    }
    fn dim(&self) -> usize {
        self.batch.dim
    }
    fn noise(&self) -> &NoiseModel {
        &self.batch.noise
    }
    fn robust(&self) -> Option<&RobustKernel> {
        self.batch.robust.as_ref()
    }
    fn evaluate(
        &self,
        values: &Values,
        r: &mut [f64],
        jac: Option<&mut [f64]>,
    ) -> Result<(), FactorError> {
        self.batch.evaluate(self.index, values, r, jac)
    }
    fn validate(&self) -> Result<(), FactorError> {
        Ok(())
    }
    fn clone_box(&self) -> Box<dyn fg_core::Factor> {
        Box::new(self.clone())
    }
}

fn noise_of(obj: Option<&Bound<'_, PyAny>>, dim: usize) -> PyResult<NoiseModel> {
    match obj {
        Some(o) if !o.is_none() => {
            let n: NoiseModel = serde_json::from_value(to_json(o)?)
                .map_err(|e| input_err(format!("noise: {e}")))?;
            n.check_dim(dim)
                .map_err(|e| input_err(format!("noise: {e}")))?;
            Ok(n)
        }
        _ => NoiseModel::isotropic(dim, 1.0).map_err(|e| input_err(format!("noise: {e}"))),
    }
}

/// `N` custom factors sharing one vectorised Python function (see the module doc).
#[pyclass(module = "fgrcl", frozen)]
pub struct CustomFactors(pub Arc<Batch>);

impl CustomFactors {
    /// The batch's factors, for a graph.
    pub fn factors(&self) -> Vec<Box<dyn fg_core::Factor>> {
        (0..self.0.len()).map(|i| self.factor_box(i)).collect()
    }
    fn factor_box(&self, i: usize) -> Box<dyn fg_core::Factor> {
        Box::new(PyFactor {
            batch: self.0.clone(),
            index: i,
            keys: self.0.row_keys(i).to_vec(),
        })
    }
}

#[allow(clippy::too_many_arguments)]
fn make_batch(
    keys: &Bound<'_, PyAny>,
    dim: usize,
    func: &Bound<'_, PyAny>,
    noise: Option<&Bound<'_, PyAny>>,
    data: Option<&Bound<'_, PyAny>>,
    jacobians: bool,
    robust: Option<&Bound<'_, PyAny>>,
    name: &str,
    vectorized: bool,
) -> PyResult<Batch> {
    if !func.is_callable() {
        return Err(input_err("func: not callable"));
    }
    if dim == 0 || dim > 1000 {
        return Err(input_err(format!("dim: {dim}, expected 1 to 1000")));
    }
    let rows: Vec<Vec<Key>> = if vectorized {
        keys.try_iter()?
            .map(|r| keys_of(&r?))
            .collect::<PyResult<_>>()?
    } else {
        vec![keys_of(keys)?]
    };
    let arity = rows.first().map(|r| r.len()).unwrap_or(0);
    if arity == 0 {
        return Err(input_err("keys: at least one factor with at least one key"));
    }
    if let Some(i) = rows.iter().position(|r| r.len() != arity) {
        return Err(input_err(format!(
            "keys[{i}]: {} keys, the first factor has {arity}",
            rows[i].len()
        )));
    }
    let n = rows.len();
    let data = match data {
        Some(d) if !d.is_none() => {
            if vectorized {
                let len = d
                    .len()
                    .map_err(|_| input_err("data: expected an array with one row per factor"))?;
                if len != n {
                    return Err(input_err(format!("data: {len} rows for {n} factors")));
                }
            }
            let np = d.py().import("numpy")?;
            Some(
                np.call_method1("asarray", (d, "float64"))
                    .map_err(|e| input_err(format!("data: not a numeric array ({e})")))?
                    .unbind(),
            )
        }
        _ => None,
    };
    let robust = match robust {
        Some(r) if !r.is_none() => {
            let k: RobustKernel = serde_json::from_value(to_json(r)?)
                .map_err(|e| input_err(format!("robust: {e}")))?;
            k.validate()
                .map_err(|e| input_err(format!("robust: {e}")))?;
            Some(k)
        }
        _ => None,
    };
    Ok(Batch {
        name: name.to_string(),
        func: func.clone().unbind(),
        arity,
        dim,
        keys: rows.into_iter().flatten().collect(),
        data,
        vectorized,
        analytic: jacobians,
        noise: noise_of(noise, dim)?,
        robust,
        cache: Mutex::new(Cache {
            inputs: vec![Vec::new(); n],
            residuals: vec![Vec::new(); n],
            jacobians: vec![None; n],
            ..Cache::default()
        }),
    })
}

#[pymethods]
impl CustomFactors {
    /// `keys`: one list of keys per factor; `func(x, data)`: see the module doc; `noise`: a
    /// noise model dict (unit isotropic without one); `data`: one row per factor.
    #[new]
    #[pyo3(signature = (keys, dim, func, noise = None, data = None, jacobians = false, robust = None, name = "custom"))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        keys: &Bound<'_, PyAny>,
        dim: usize,
        func: &Bound<'_, PyAny>,
        noise: Option<&Bound<'_, PyAny>>,
        data: Option<&Bound<'_, PyAny>>,
        jacobians: bool,
        robust: Option<&Bound<'_, PyAny>>,
        name: &str,
    ) -> PyResult<Self> {
        Ok(Self(Arc::new(make_batch(
            keys, dim, func, noise, data, jacobians, robust, name, true,
        )?)))
    }
    fn __len__(&self) -> usize {
        self.0.len()
    }
    /// Factor `i` of the batch.
    fn __getitem__(&self, i: usize) -> PyResult<Factor> {
        if i >= self.0.len() {
            return Err(pyo3::exceptions::PyIndexError::new_err(format!(
                "factor {i} of {}",
                self.0.len()
            )));
        }
        Ok(Factor(self.factor_box(i)))
    }
    /// Python calls made so far.
    #[getter]
    fn calls(&self) -> u64 {
        self.0.cache.lock().map(|c| c.calls).unwrap_or(0)
    }
}

/// One custom factor: `func(x, data)` gets one array per key (no leading axis) and returns
/// the residual `(dim,)`, or `(r, [J_1, ..., J_k])` with `jacobians=True`.
#[pyfunction]
#[pyo3(name = "CustomFactor", signature = (keys, dim, func, noise = None, data = None, jacobians = false, robust = None, name = "custom"))]
#[allow(clippy::too_many_arguments)]
pub fn custom_factor(
    keys: &Bound<'_, PyAny>,
    dim: usize,
    func: &Bound<'_, PyAny>,
    noise: Option<&Bound<'_, PyAny>>,
    data: Option<&Bound<'_, PyAny>>,
    jacobians: bool,
    robust: Option<&Bound<'_, PyAny>>,
    name: &str,
) -> PyResult<Factor> {
    let b = CustomFactors(Arc::new(make_batch(
        keys, dim, func, noise, data, jacobians, robust, name, false,
    )?));
    Ok(Factor(b.factor_box(0)))
}
