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
    macro_rules! add {
        (classes: $($class:path),*; functions: $($function:path),*) => {
            $(m.add_class::<$class>()?;)*
            $(m.add_function(wrap_pyfunction!($function, m)?)?;)*
        };
    }
    add!(classes: manifold::Pose2, manifold::Pose3, manifold::Rot3, values::Values, graph::Factor,
        graph::FactorGraph, custom::CustomFactors, solve::Solver, solve::Result_, solve::Marginals,
        solve::Smoother, app::Config, app::Associator;
        functions: custom::custom_factor, graph::check_jacobians, app::run, app::ablate,
        app::read_g2o, app::write_g2o_file, app::write_toro, app::plugins, factor_kinds, solvers,
        associators, check_registered_jacobians);
    Ok(())
}
