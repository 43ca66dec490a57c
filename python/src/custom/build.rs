//! Building custom factor batches from Python: `CustomFactors` (a vectorised batch) and
//! `CustomFactor` (one factor).

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};

use fg_core::{Key, NoiseModel, RobustKernel};
use pyo3::prelude::*;

use super::{Batch, Cache, PyFactor};
use crate::convert::{input_err, keys_of, to_json};
use crate::graph::Factor;

/// Factors one batch may hold.
const MAX_FACTORS: usize = 10_000_000;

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
            .take(MAX_FACTORS + 1)
            .map(|r| keys_of(&r?))
            .collect::<PyResult<_>>()?
    } else {
        vec![keys_of(keys)?]
    };
    if rows.len() > MAX_FACTORS {
        return Err(input_err(format!(
            "keys: more than {MAX_FACTORS} factors in one batch"
        )));
    }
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
            // A read-only copy: the cache cannot go stale by the caller changing its array.
            let np = d.py().import("numpy")?;
            let kw = pyo3::types::PyDict::new(d.py());
            kw.set_item("dtype", "float64")?;
            kw.set_item("copy", true)?;
            let a = np
                .call_method("array", (d,), Some(&kw))
                .map_err(|e| input_err(format!("data: not a numeric array ({e})")))?;
            a.getattr("flags")?.setattr("writeable", false)?;
            Some(a.unbind())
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
        calls: AtomicU64::new(0),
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
        self.0.calls.load(Ordering::Relaxed)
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
