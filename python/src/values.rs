//! `Values`: the estimate, keyed by `"x2:15"`-style keys. Poses and rotations come back as
//! `Pose2`/`Pose3`/`Rot3`, points and vectors as numpy arrays.

use fg_core::{Key, Value};
use nalgebra::{DVector, Vector2, Vector3};
use numpy::PyArray2;
use pyo3::prelude::*;
use pyo3::types::PyList;

use crate::convert::{array1, input_err, key_of, vector_of};
use crate::manifold::{Pose2, Pose3, Rot3};

/// A Python object as a variable: a manifold class, or an array (2 numbers a point2, 3 a
/// point3, else a vector; `kind="vector"` forces a vector).
pub fn value_of(obj: &Bound<'_, PyAny>, kind: Option<&str>) -> PyResult<Value> {
    let v = value_unchecked(obj, kind)?;
    if !v.is_finite() {
        return Err(input_err("value: a component is not finite"));
    }
    Ok(v)
}

fn value_unchecked(obj: &Bound<'_, PyAny>, kind: Option<&str>) -> PyResult<Value> {
    if let Ok(p) = obj.cast::<Pose2>() {
        return Ok(Value::Pose2(p.get().0));
    }
    if let Ok(p) = obj.cast::<Pose3>() {
        return Ok(Value::Pose3(p.get().0));
    }
    if let Ok(r) = obj.cast::<Rot3>() {
        return Ok(Value::Rot3(r.get().0));
    }
    let v = vector_of(obj, "value")?;
    Ok(match (kind, v.len()) {
        (Some("vector"), _) | (None, 0 | 1) | (None, 4..) => Value::Vector(DVector::from_vec(v)),
        (None | Some("point2"), 2) => Value::Point2(Vector2::new(v[0], v[1])),
        (None | Some("point3"), 3) => Value::Point3(Vector3::new(v[0], v[1], v[2])),
        (Some(k), n) => {
            return Err(input_err(format!(
                "kind `{k}` with {n} numbers: expected point2 (2), point3 (3) or vector"
            )))
        }
    })
}

/// A variable as a Python object.
pub fn value_to_py<'py>(py: Python<'py>, v: &Value) -> PyResult<Bound<'py, PyAny>> {
    Ok(match v {
        Value::Pose2(p) => Bound::new(py, Pose2(*p))?.into_any(),
        Value::Pose3(p) => Bound::new(py, Pose3(*p))?.into_any(),
        Value::Rot3(r) => Bound::new(py, Rot3(*r))?.into_any(),
        Value::Point2(p) => array1(py, p.as_slice()).into_any(),
        Value::Point3(p) => array1(py, p.as_slice()).into_any(),
        Value::Vector(x) => array1(py, x.as_slice()).into_any(),
        // A plugin's variable type: the dict it is saved as (its fields and `type`).
        Value::Custom(_) => {
            let text = serde_json::to_string(v).map_err(crate::convert::input_err)?;
            py.import("json")?.call_method1("loads", (text,))?
        }
    })
}

/// The estimate of every variable.
#[pyclass(module = "fgrcl")]
#[derive(Clone, Default)]
pub struct Values(pub fg_core::Values);

#[pymethods]
impl Values {
    /// Empty, or from a dict `{key: value}`.
    #[new]
    #[pyo3(signature = (items = None))]
    fn new(items: Option<&Bound<'_, PyAny>>) -> PyResult<Self> {
        let mut v = Self::default();
        if let Some(d) = items {
            for kv in d.call_method0("items")?.try_iter()? {
                let (k, x): (Bound<'_, PyAny>, Bound<'_, PyAny>) = kv?.extract()?;
                v.insert(&k, &x, None)?;
            }
        }
        Ok(v)
    }
    /// Adds a variable; a key that already has one is refused.
    #[pyo3(signature = (key, value, kind = None))]
    fn insert(
        &mut self,
        key: &Bound<'_, PyAny>,
        value: &Bound<'_, PyAny>,
        kind: Option<&str>,
    ) -> PyResult<()> {
        let k = key_of(key)?;
        self.0
            .insert_value(k, value_of(value, kind)?)
            .map_err(input_err)
    }
    /// Sets (adds or replaces) a variable.
    #[pyo3(signature = (key, value, kind = None))]
    fn update(
        &mut self,
        key: &Bound<'_, PyAny>,
        value: &Bound<'_, PyAny>,
        kind: Option<&str>,
    ) -> PyResult<()> {
        self.0.set_value(key_of(key)?, value_of(value, kind)?);
        Ok(())
    }
    fn __setitem__(&mut self, key: &Bound<'_, PyAny>, value: &Bound<'_, PyAny>) -> PyResult<()> {
        self.update(key, value, None)
    }
    fn __getitem__<'py>(
        &self,
        py: Python<'py>,
        key: &Bound<'_, PyAny>,
    ) -> PyResult<Bound<'py, PyAny>> {
        let k = key_of(key)?;
        match self.0.value(k) {
            Ok(v) => value_to_py(py, v),
            Err(e) => Err(pyo3::exceptions::PyKeyError::new_err(e.to_string())),
        }
    }
    fn __delitem__(&mut self, key: &Bound<'_, PyAny>) -> PyResult<()> {
        let k = key_of(key)?;
        match self.0.remove(k) {
            Some(_) => Ok(()),
            None => Err(pyo3::exceptions::PyKeyError::new_err(format!(
                "no value for key {k}"
            ))),
        }
    }
    fn __contains__(&self, key: &Bound<'_, PyAny>) -> PyResult<bool> {
        Ok(self.0.contains(key_of(key)?))
    }
    fn __len__(&self) -> usize {
        self.0.len()
    }
    /// The keys, sorted, as strings.
    fn keys(&self) -> Vec<String> {
        sorted_keys(&self.0).iter().map(|k| k.to_string()).collect()
    }
    /// `(key, value)` pairs in key order.
    fn items<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyList>> {
        let l = PyList::empty(py);
        for k in sorted_keys(&self.0) {
            let v = self.0.value(k).map_err(input_err)?;
            l.append((k.to_string(), value_to_py(py, v)?))?;
        }
        Ok(l)
    }
    /// The tangent dimension of a key's variable.
    fn dim(&self, key: &Bound<'_, PyAny>) -> PyResult<usize> {
        Ok(self.0.value(key_of(key)?).map_err(input_err)?.dim())
    }
    /// The variable's kind: `pose2`, `pose3`, `rot3`, `point2`, `point3` or `vector`.
    fn kind(&self, key: &Bound<'_, PyAny>) -> PyResult<&'static str> {
        Ok(self.0.value(key_of(key)?).map_err(input_err)?.kind().name())
    }
    /// A copy with `key ⊕ delta` (the canonical retraction).
    fn retract(&self, key: &Bound<'_, PyAny>, delta: &Bound<'_, PyAny>) -> PyResult<Values> {
        let mut out = self.clone();
        let d = vector_of(delta, "delta")?;
        out.0.retract_key(key_of(key)?, &d).map_err(input_err)?;
        Ok(out)
    }
    /// The positions of the poses and points (2-D or 3-D) in key order, an `N × 2` or `N × 3`
    /// array; `kind` picks the variables (`pose2`, `pose3`, `point2`, `point3`; default: the
    /// kind of the first key).
    #[pyo3(signature = (kind = None))]
    fn positions<'py>(
        &self,
        py: Python<'py>,
        kind: Option<&str>,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let keys = sorted_keys(&self.0);
        let want = match kind {
            Some(k) => k.to_string(),
            None => match keys.first() {
                Some(k) => self
                    .0
                    .value(*k)
                    .map_err(input_err)?
                    .kind()
                    .name()
                    .to_string(),
                None => return Ok(PyArray2::zeros(py, [0, 3], false)),
            },
        };
        let mut rows: Vec<Vec<f64>> = Vec::new();
        for k in keys {
            let v = self.0.value(k).map_err(input_err)?;
            if v.kind().name() != want {
                continue;
            }
            rows.push(match v {
                Value::Pose2(p) => p.t.as_slice().to_vec(),
                Value::Pose3(p) => p.t.as_slice().to_vec(),
                Value::Point2(p) => p.as_slice().to_vec(),
                Value::Point3(p) => p.as_slice().to_vec(),
                _ => {
                    return Err(input_err(format!(
                        "positions: {want} variables have no position"
                    )))
                }
            });
        }
        if rows.is_empty() {
            return Ok(PyArray2::zeros(py, [0, 3], false));
        }
        Ok(PyArray2::from_vec2(py, &rows)?)
    }
    fn copy(&self) -> Values {
        self.clone()
    }
    fn __repr__(&self) -> String {
        format!("Values({} variables)", self.0.len())
    }
}

/// Keys in order.
pub fn sorted_keys(v: &fg_core::Values) -> Vec<Key> {
    let mut keys: Vec<Key> = v.keys().collect();
    keys.sort();
    keys
}
