//! Python objects to and from JSON values (configs, measurements, results), keys, and the
//! exceptions every call raises.

use fg_core::Key;
use numpy::{PyArray1, PyArray2, PyArrayMethods, PyUntypedArrayMethods};
use pyo3::exceptions::PyException;
use pyo3::prelude::*;
use pyo3::types::{PyBool, PyDict, PyFloat, PyInt, PyList, PyString, PyTuple};
use serde_json::{Map, Number, Value};

use crate::manifold::{Pose2, Pose3, Rot3};

pyo3::create_exception!(
    fgrcl,
    FgrclError,
    PyException,
    "Every error of the fgrcl package (the message is the command line's)."
);
pyo3::create_exception!(
    fgrcl,
    ConfigError,
    FgrclError,
    "A configuration, a setting or an argument was refused (the message names its path)."
);
pyo3::create_exception!(
    fgrcl,
    InputError,
    FgrclError,
    "A file or a measurement was refused (the message names the file and line or the field)."
);
pyo3::create_exception!(
    fgrcl,
    SolveError,
    FgrclError,
    "A solve, smoother update or marginal covariance failed."
);

/// `ConfigError(message)`.
pub fn config_err(e: impl std::fmt::Display) -> PyErr {
    ConfigError::new_err(e.to_string())
}

/// `InputError(message)`.
pub fn input_err(e: impl std::fmt::Display) -> PyErr {
    InputError::new_err(e.to_string())
}

/// `SolveError(message)`, chained to the exception a custom factor's function raised in the
/// call (or that exception itself when it is not an `Exception`, e.g. `KeyboardInterrupt`).
pub fn solve_err(e: impl std::fmt::Display) -> PyErr {
    chain(SolveError::new_err(e.to_string()))
}

/// `InputError(message)` for a failed factor evaluation, chained as [`solve_err`].
pub fn factor_err(e: impl std::fmt::Display) -> PyErr {
    chain(InputError::new_err(e.to_string()))
}

fn chain(err: PyErr) -> PyErr {
    let Some(cause) = crate::custom::take_pending() else {
        return err;
    };
    Python::attach(|py| {
        if !cause.is_instance_of::<PyException>(py) {
            return cause;
        }
        err.set_cause(py, Some(cause));
        err
    })
}

/// Nesting accepted in a configuration or measurement (a deeper object is refused, so a
/// self-referencing list cannot recurse without end).
const MAX_DEPTH: usize = 64;

/// A Python value as JSON: dicts (string keys), lists, tuples, numbers, strings, `None`,
/// numpy arrays and scalars, and the manifold classes (in their serialised forms).
pub fn to_json(obj: &Bound<'_, PyAny>) -> PyResult<Value> {
    to_json_at(obj, 0, "")
}

fn to_json_at(obj: &Bound<'_, PyAny>, depth: usize, path: &str) -> PyResult<Value> {
    let here = || if path.is_empty() { "the value" } else { path };
    if depth > MAX_DEPTH {
        return Err(input_err(format!(
            "{}: nested more than {MAX_DEPTH} levels deep",
            here()
        )));
    }
    if obj.is_none() {
        return Ok(Value::Null);
    }
    if obj.is_instance_of::<PyBool>() {
        return Ok(Value::Bool(obj.extract()?));
    }
    if obj.is_instance_of::<PyInt>() {
        if let Ok(i) = obj.extract::<i64>() {
            return Ok(Value::from(i));
        }
        return Ok(Value::from(obj.extract::<u64>().map_err(|_| {
            input_err(format!("{}: integer out of the 64-bit range", here()))
        })?));
    }
    if obj.is_instance_of::<PyFloat>() {
        let x: f64 = obj.extract()?;
        return Number::from_f64(x)
            .map(Value::Number)
            .ok_or_else(|| input_err(format!("{}: {x} is not a finite number", here())));
    }
    if let Ok(s) = obj.cast::<PyString>() {
        return Ok(Value::String(s.to_cow()?.into_owned()));
    }
    if let Ok(p) = obj.cast::<Pose2>() {
        return Ok(serde_json::to_value(p.get().0).unwrap_or(Value::Null));
    }
    if let Ok(p) = obj.cast::<Pose3>() {
        return Ok(serde_json::to_value(p.get().0).unwrap_or(Value::Null));
    }
    if let Ok(r) = obj.cast::<Rot3>() {
        return Ok(serde_json::to_value(r.get().0).unwrap_or(Value::Null));
    }
    if let Ok(d) = obj.cast::<PyDict>() {
        let mut m = Map::new();
        for (k, v) in d.iter() {
            let k: String = k
                .extract()
                .map_err(|_| input_err(format!("{}: dictionary keys must be strings", here())))?;
            let sub = if path.is_empty() {
                k.clone()
            } else {
                format!("{path}.{k}")
            };
            m.insert(k, to_json_at(&v, depth + 1, &sub)?);
        }
        return Ok(Value::Object(m));
    }
    if obj.is_instance_of::<PyList>() || obj.is_instance_of::<PyTuple>() {
        let mut out = Vec::new();
        for (i, v) in obj.try_iter()?.enumerate() {
            out.push(to_json_at(&v?, depth + 1, &format!("{}[{i}]", here()))?);
        }
        return Ok(Value::Array(out));
    }
    // numpy arrays and scalars: `tolist()` gives plain lists, `item()` a plain number.
    if obj.hasattr("tolist")? && obj.hasattr("shape")? {
        return to_json_at(&obj.call_method0("tolist")?, depth + 1, path);
    }
    if obj.hasattr("item")? {
        return to_json_at(&obj.call_method0("item")?, depth + 1, path);
    }
    Err(input_err(format!(
        "{}: cannot use a {} here (expected a number, string, list, dict, numpy array, None or a pose)",
        here(),
        obj.get_type().name()?
    )))
}

/// A JSON value as plain Python data (dicts, lists, floats, ints, strings, `None`).
pub fn from_json<'py>(py: Python<'py>, v: &Value) -> PyResult<Bound<'py, PyAny>> {
    Ok(match v {
        Value::Null => py.None().into_bound(py),
        Value::Bool(b) => PyBool::new(py, *b).to_owned().into_any(),
        Value::Number(n) => match (n.as_i64(), n.as_u64()) {
            (Some(i), _) => i.into_pyobject(py)?.into_any(),
            (None, Some(u)) => u.into_pyobject(py)?.into_any(),
            _ => n.as_f64().unwrap_or(f64::NAN).into_pyobject(py)?.into_any(),
        },
        Value::String(s) => PyString::new(py, s).into_any(),
        Value::Array(a) => {
            let l = PyList::empty(py);
            for x in a {
                l.append(from_json(py, x)?)?;
            }
            l.into_any()
        }
        Value::Object(m) => {
            let d = PyDict::new(py);
            for (k, x) in m {
                d.set_item(k, from_json(py, x)?)?;
            }
            d.into_any()
        }
    })
}

/// An optional dict (or `None`) as a JSON object.
pub fn settings_json(obj: Option<&Bound<'_, PyAny>>) -> PyResult<Value> {
    match obj {
        None => Ok(Value::Object(Map::new())),
        Some(o) if o.is_none() => Ok(Value::Object(Map::new())),
        Some(o) => match to_json(o)? {
            v @ Value::Object(_) => Ok(v),
            _ => Err(config_err("settings: expected a dict")),
        },
    }
}

/// A key from `"x2:15"`, `"l7"` or a plain non-negative integer.
pub fn key_of(obj: &Bound<'_, PyAny>) -> PyResult<Key> {
    if let Ok(s) = obj.cast::<PyString>() {
        let s = s.to_cow()?;
        let s: &str = &s;
        return s
            .parse::<Key>()
            .map_err(|e| input_err(format!("key `{}`: {e}", fg_core::text::clip(s))));
    }
    if obj.is_instance_of::<PyInt>() {
        let i: u64 = obj
            .extract()
            .map_err(|_| input_err("key: a negative or too large integer"))?;
        return Key::plain(i).map_err(|e| input_err(format!("key {i}: {e}")));
    }
    Err(input_err(format!(
        "key: expected a string such as \"x2:15\" or an integer, got a {}",
        obj.get_type().name()?
    )))
}

/// A list of keys.
pub fn keys_of(obj: &Bound<'_, PyAny>) -> PyResult<Vec<Key>> {
    if obj.is_instance_of::<PyString>() {
        return Ok(vec![key_of(obj)?]);
    }
    let keys: Vec<Key> = obj
        .try_iter()?
        .take(MAX_KEYS + 1)
        .map(|k| key_of(&k?))
        .collect::<PyResult<_>>()?;
    if keys.len() > MAX_KEYS {
        return Err(input_err(format!("keys: more than {MAX_KEYS} in one list")));
    }
    Ok(keys)
}

/// Keys one list may hold (a factor's keys, the keys of a joint covariance).
pub const MAX_KEYS: usize = 1000;

/// A numeric array (any nested sequence) of `ndim` dimensions: its shape and its finite
/// entries in row-major order.
fn float_array(
    obj: &Bound<'_, PyAny>,
    what: &str,
    ndim: usize,
) -> PyResult<(Vec<usize>, Vec<f64>)> {
    let np = obj.py().import("numpy")?;
    let a = np
        .call_method1("asarray", (obj, "float64"))
        .map_err(|e| input_err(format!("{what}: not a numeric array ({e})")))?
        .cast_into::<numpy::PyArrayDyn<f64>>()
        .map_err(|_| input_err(format!("{what}: not a float array")))?;
    if a.ndim() != ndim {
        return Err(input_err(format!(
            "{what}: expected a {ndim}-D array, got shape {:?}",
            a.shape()
        )));
    }
    let v: Vec<f64> = a.readonly().as_array().iter().copied().collect();
    if let Some(x) = v.iter().find(|x| !x.is_finite()) {
        return Err(input_err(format!("{what}: entry {x} is not finite")));
    }
    Ok((a.shape().to_vec(), v))
}

/// A 1-D float array (any numeric sequence) as a vector.
pub fn vector_of(obj: &Bound<'_, PyAny>, what: &str) -> PyResult<Vec<f64>> {
    Ok(float_array(obj, what, 1)?.1)
}

/// A vector of length `n`.
pub fn fixed_of<const N: usize>(obj: &Bound<'_, PyAny>, what: &str) -> PyResult<[f64; N]> {
    let v = vector_of(obj, what)?;
    v.as_slice()
        .try_into()
        .map_err(|_| input_err(format!("{what}: expected {N} numbers, got {}", v.len())))
}

/// A 2-D float array as (rows, cols, row-major entries).
pub fn matrix_of(obj: &Bound<'_, PyAny>, what: &str) -> PyResult<(usize, usize, Vec<f64>)> {
    let (shape, v) = float_array(obj, what, 2)?;
    Ok((shape[0], shape[1], v))
}

/// A vector as a 1-D numpy array.
pub fn array1<'py>(py: Python<'py>, v: &[f64]) -> Bound<'py, PyArray1<f64>> {
    PyArray1::from_slice(py, v)
}

/// A NumPy `float64` matrix.
pub type Matrix<'py> = Bound<'py, PyArray2<f64>>;

/// A column-major nalgebra matrix as a 2-D numpy array.
pub fn array2<'py>(py: Python<'py>, m: &nalgebra::DMatrix<f64>) -> PyResult<Matrix<'py>> {
    if m.nrows() == 0 || m.ncols() == 0 {
        return Ok(PyArray2::zeros(py, [m.nrows(), m.ncols()], false));
    }
    let rows: Vec<Vec<f64>> = (0..m.nrows())
        .map(|i| (0..m.ncols()).map(|j| m[(i, j)]).collect())
        .collect();
    PyArray2::from_vec2(py, &rows).map_err(|e| solve_err(e.to_string()))
}
