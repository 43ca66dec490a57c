//! The Python side of a custom factor batch: the numbers each variable is passed as, the
//! stacked call, the checks on what it returns, and the central differences.

use fg_core::{Value, Values, VariableKind};
use numpy::ndarray::{ArrayD, IxDyn};
use numpy::{PyArrayDyn, PyArrayMethods, PyUntypedArrayMethods};
use pyo3::prelude::*;
use pyo3::types::{PyList, PyTuple};

use super::Batch;
use crate::convert::input_err;

/// The variable of one key slot: kind, numbers passed to Python, tangent dimension.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) struct Slot {
    pub(super) kind: VariableKind,
    pub(super) ambient: usize,
    pub(super) tangent: usize,
}

pub(super) fn slot_of(v: &Value) -> Slot {
    let (ambient, tangent) = match v {
        Value::Pose2(_) => (3, 3),
        Value::Pose3(_) => (16, 6),
        Value::Rot3(_) => (9, 3),
        Value::Point2(_) => (2, 2),
        Value::Point3(_) => (3, 3),
        Value::Vector(x) => (x.len(), x.len()),
        // Refused before a call (`Batch::evaluate`): Python sees built-in types only.
        Value::Custom(x) => (0, x.dim()),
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
pub(super) fn push_ambient(v: &Value, out: &mut Vec<f64>) {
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
        Value::Custom(_) => {}
    }
}

impl Batch {
    /// The data rows of `rows` (all of it when every factor is evaluated).
    pub(super) fn data_rows<'py>(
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
    pub(super) fn call(
        &self,
        py: Python<'_>,
        slots: &[Slot],
        inputs: &[Vec<f64>],
        data: &Bound<'_, PyAny>,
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
        self.calls
            .fetch_add(1, std::sync::atomic::Ordering::Relaxed);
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
        // At most one more than expected is read: an endless iterator is refused, not collected.
        let js: Vec<Bound<'_, PyAny>> = js
            .try_iter()?
            .take(slots.len() + 1)
            .collect::<PyResult<_>>()?;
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
    pub(super) fn differences(
        &self,
        py: Python<'_>,
        values: &Values,
        rows: &[usize],
        slots: &[Slot],
        inputs: &[Vec<f64>],
        data: &Bound<'_, PyAny>,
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
                    sides.push(self.call(py, slots, &xs, data)?.0);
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
