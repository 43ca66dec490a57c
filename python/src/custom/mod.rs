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
//! the manifold, taken in the same stacked calls. The results are kept while the values stay
//! the same within one call from Python (an [`epoch`]), so a solver's linearisation of `N`
//! factors costs one call (or `1 + 2 Σ d_k` without Jacobians), not `N`.
//!
//! A single factor (`vectorized=False`) gets the arrays without the leading axis, as GTSAM's
//! `CustomFactor` does.

mod build;
mod call;

use std::cell::Cell;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};

use fg_core::factor::{FactorError, FactorResult};
use fg_core::{Key, NoiseModel, RobustKernel, Values, VariableKind};
use pyo3::prelude::*;
use serde::Serialize;

pub use build::{custom_factor, CustomFactors};
use call::{slot_of, Slot};

/// Entries one factor's Jacobian may have (`dim × Σ d_k`): 80 MB.
const MAX_JACOBIAN: usize = 10_000_000;

static EPOCH: AtomicU64 = AtomicU64::new(1);

/// The Python error a custom function raised during the current call, chained to the
/// exception the call raises (or raised as it is when it is not an `Exception`).
static PENDING: Mutex<Option<PyErr>> = Mutex::new(None);

thread_local! {
    /// Set while this thread runs a custom function: a factor evaluation from inside it
    /// would wait for itself.
    static IN_FUNCTION: Cell<bool> = const { Cell::new(false) };
}

/// Starts a new call from Python: cached results of earlier calls are not reused (the data
/// or the function's closure may have changed since) and the pending error is cleared.
pub fn epoch() {
    EPOCH.fetch_add(1, Ordering::Relaxed);
    if let Ok(mut p) = PENDING.lock() {
        *p = None;
    }
}

/// The Python error a custom function raised during this call, if any.
pub fn take_pending() -> Option<PyErr> {
    PENDING.lock().ok().and_then(|mut p| p.take())
}

fn keep_pending(e: PyErr) {
    if let Ok(mut p) = PENDING.lock() {
        if p.is_none() {
            *p = Some(e);
        }
    }
}

/// What the last call computed.
#[derive(Default)]
struct Cache {
    slots: Option<Vec<Slot>>,
    epoch: u64,
    /// Per factor: its inputs at the last call (empty when not evaluated).
    inputs: Vec<Vec<f64>>,
    /// Per factor: residual, then (when computed) the column-major Jacobian.
    residuals: Vec<Vec<f64>>,
    jacobians: Vec<Option<Vec<f64>>>,
}

/// `N` factors sharing one Python function.
pub struct Batch {
    name: String,
    func: Py<PyAny>,
    arity: usize,
    dim: usize,
    keys: Vec<Key>,
    /// A read-only copy of the data (one row per factor when vectorised).
    data: Option<Py<PyAny>>,
    vectorized: bool,
    analytic: bool,
    noise: NoiseModel,
    robust: Option<RobustKernel>,
    cache: Mutex<Cache>,
    /// Python calls made (for the cost measurements).
    calls: AtomicU64,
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
            if slot_of(v) != *s || !v.is_finite() {
                return None;
            }
            call::push_ambient(v, &mut out);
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
        if IN_FUNCTION.with(Cell::get) {
            return Err(self.fail(
                i,
                "a custom factor's function evaluated custom factors (it would wait for itself)",
            ));
        }
        let own: Vec<Slot> = self
            .row_keys(i)
            .iter()
            .map(|k| values.value(*k).map(slot_of))
            .collect::<Result<_, _>>()?;
        if let Some(s) = own
            .iter()
            .find(|s| matches!(s.kind, VariableKind::Custom(_)))
        {
            return Err(self.fail(
                i,
                format!(
                    "a custom factor reads built-in variable types; a key holds a `{}`",
                    s.kind
                ),
            ));
        }
        let cols: usize = own.iter().map(|s| s.tangent).sum();
        if self.dim.saturating_mul(cols) > MAX_JACOBIAN {
            return Err(self.fail(
                i,
                format!(
                    "its Jacobian would have {} × {cols} entries, more than {MAX_JACOBIAN}",
                    self.dim
                ),
            ));
        }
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
            .ok_or_else(|| self.fail(i, "a key is missing or not finite"))?;
        let want_jac = jac.is_some();
        let epoch = EPOCH.load(Ordering::Relaxed);
        let fresh = c.epoch == epoch && c.inputs[i] == x && (!want_jac || c.jacobians[i].is_some());
        if !fresh {
            self.recompute(&mut c, i, values, &slots, want_jac)?;
            c.epoch = epoch;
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

    /// Calls the function for every factor whose keys are in `values` (`i` among them).
    fn recompute(
        &self,
        c: &mut Cache,
        i: usize,
        values: &Values,
        slots: &[Slot],
        want_jac: bool,
    ) -> Result<(), FactorError> {
        let n = self.len();
        let mut rows = Vec::new();
        let mut inputs = Vec::new();
        for r in 0..n {
            match self.gather(values, r, slots) {
                Some(x) => {
                    rows.push(r);
                    inputs.push(x);
                }
                None => c.inputs[r].clear(),
            }
        }
        let cols: usize = slots.iter().map(|s| s.tangent).sum();
        let m = self.dim;
        if rows.len().saturating_mul(m).saturating_mul(cols) > MAX_JACOBIAN.saturating_mul(10) {
            return Err(self.fail(
                i,
                format!(
                    "the batch's Jacobians would have {} × {m} × {cols} entries, more than {}",
                    rows.len(),
                    MAX_JACOBIAN * 10
                ),
            ));
        }
        let batch_fail = |e: PyErr| {
            let msg = Python::attach(|py| {
                let m = e.to_string();
                if e.is_instance_of::<pyo3::exceptions::PyException>(py) {
                    m
                } else {
                    format!("{m} (interrupted)")
                }
            });
            keep_pending(e);
            self.fail(
                i,
                format!(
                    "{msg} (the function evaluates the batch's {} factors at once)",
                    rows.len()
                ),
            )
        };
        IN_FUNCTION.with(|f| f.set(true));
        let out = Python::attach(|py| -> PyResult<_> {
            let data = self.data_rows(py, &rows, n)?;
            let (res, mut jacs) = self.call(py, slots, &inputs, &data)?;
            if jacs.is_none() && want_jac {
                jacs = Some(self.differences(py, values, &rows, slots, &inputs, &data)?);
            }
            Ok((res, jacs))
        });
        IN_FUNCTION.with(|f| f.set(false));
        let (res, jacs) = out.map_err(batch_fail)?;
        for (p, &r) in rows.iter().enumerate() {
            c.residuals[r] = res[p * m..(p + 1) * m].to_vec();
            c.jacobians[r] = jacs
                .as_ref()
                .map(|j| j[p * m * cols..(p + 1) * m * cols].to_vec());
        }
        for (x, &r) in inputs.into_iter().zip(&rows) {
            c.inputs[r] = x;
        }
        Ok(())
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
    fn evaluate(&self, values: &Values, r: &mut [f64], jac: Option<&mut [f64]>) -> FactorResult {
        self.batch.evaluate(self.index, values, r, jac)
    }
    fn validate(&self) -> Result<(), FactorError> {
        Ok(())
    }
    fn clone_box(&self) -> Box<dyn fg_core::Factor> {
        Box::new(self.clone())
    }
}
