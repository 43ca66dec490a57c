//! `fgrcl._native`: the Python module behind the `fgrcl` package (the package's
//! `__init__.py` re-exports it with a few pure-Python helpers).

mod app;
mod convert;
mod custom;
mod graph;
mod manifold;
mod solve;
mod values;

use pyo3::prelude::*;

use crate::convert::from_json;

/// Every registered factor kind: name, description, default config, config and measurement
/// fields (as `fgrcl plugins --json`).
#[pyfunction]
fn factor_kinds(py: Python<'_>) -> PyResult<Bound<'_, PyAny>> {
    from_json(py, &fgrcl_app::commands::plugins::listing()["factors"])
}

/// Every registered solver with its settings.
#[pyfunction]
fn solvers(py: Python<'_>) -> PyResult<Bound<'_, PyAny>> {
    from_json(py, &fgrcl_app::commands::plugins::listing()["solvers"])
}

/// Every registered association method with its settings.
#[pyfunction]
fn associators(py: Python<'_>) -> PyResult<Bound<'_, PyAny>> {
    from_json(py, &fgrcl_app::commands::plugins::listing()["associators"])
}

/// Checks every registered factor kind's Jacobians on `cases` random cases each (as `fgrcl
/// check-jacobians --json`): `[{"kind", "cases", "max_rel_error"}, ...]`.
#[pyfunction]
#[pyo3(signature = (cases = 64, seed = 0, kind = None))]
fn check_registered_jacobians(
    py: Python<'_>,
    cases: usize,
    seed: u64,
    kind: Option<String>,
) -> PyResult<Bound<'_, PyAny>> {
    if cases == 0 || cases > 1_000_000 {
        return Err(convert::config_err("cases: expected 1 to 1000000"));
    }
    let plugins = match &kind {
        None => fg_core::registry::factor_plugins(),
        Some(k) => vec![fg_core::registry::factor_plugin(k).map_err(convert::config_err)?],
    };
    let opts = fg_core::CheckOptions::default();
    let out = py.detach(|| -> Result<serde_json::Value, String> {
        let mut all = Vec::new();
        for p in plugins {
            let r = fg_core::jacobian_check::check_plugin(p, cases, seed, &opts)
                .map_err(|e| format!("{}: {e}", p.name))?;
            all.push(serde_json::to_value(&r).map_err(|e| e.to_string())?);
        }
        Ok(serde_json::Value::Array(all))
    });
    let out = out.map_err(convert::input_err)?;
    from_json(py, &out)
}

#[pymodule]
fn _native(m: &Bound<'_, PyModule>) -> PyResult<()> {
    fg_solvers::link();
    fg_assoc::link();
    fg_core::registry::check_linked(&[&fg_factors::PLUGINS])
        .map_err(|e| pyo3::exceptions::PyImportError::new_err(e.to_string()))?;
    let py = m.py();
    m.add("FgrclError", py.get_type::<convert::FgrclError>())?;
    m.add("ConfigError", py.get_type::<convert::ConfigError>())?;
    m.add("InputError", py.get_type::<convert::InputError>())?;
    m.add("SolveError", py.get_type::<convert::SolveError>())?;
    m.add_class::<manifold::Pose2>()?;
    m.add_class::<manifold::Pose3>()?;
    m.add_class::<manifold::Rot3>()?;
    m.add_class::<values::Values>()?;
    m.add_class::<graph::Factor>()?;
    m.add_class::<graph::FactorGraph>()?;
    m.add_class::<custom::CustomFactors>()?;
    m.add_function(wrap_pyfunction!(custom::custom_factor, m)?)?;
    m.add_function(wrap_pyfunction!(graph::check_jacobians, m)?)?;
    m.add_class::<solve::Solver>()?;
    m.add_class::<solve::Result_>()?;
    m.add_class::<solve::Marginals>()?;
    m.add_class::<solve::Smoother>()?;
    m.add_class::<app::Config>()?;
    m.add_class::<app::Associator>()?;
    m.add_function(wrap_pyfunction!(app::run, m)?)?;
    m.add_function(wrap_pyfunction!(app::ablate, m)?)?;
    m.add_function(wrap_pyfunction!(app::read_g2o, m)?)?;
    m.add_function(wrap_pyfunction!(app::write_g2o_file, m)?)?;
    m.add_function(wrap_pyfunction!(app::write_toro, m)?)?;
    m.add_function(wrap_pyfunction!(app::plugins, m)?)?;
    m.add_function(wrap_pyfunction!(factor_kinds, m)?)?;
    m.add_function(wrap_pyfunction!(solvers, m)?)?;
    m.add_function(wrap_pyfunction!(associators, m)?)?;
    m.add_function(wrap_pyfunction!(check_registered_jacobians, m)?)?;
    Ok(())
}
