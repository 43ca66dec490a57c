//! The FG-RCL application: configurations, `run` and `ablate` (results as plain Python data,
//! output files as the command line writes them), pose-graph files, association and the
//! plugin listings.

use std::path::PathBuf;

use fg_assoc::Scan;
use fg_factors::io::{
    read_pose_graph, write_g2o, write_pose_graph, Format, ReadOptions, Toro3Info,
};
use fgrcl_app::ablation::{ablate as run_ablation, Ablation, Progress};
use fgrcl_app::config::Config as AppConfig;
use fgrcl_app::outputs::{table, write_all};
use numpy::PyArray2;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};
use serde_json::json;

use crate::convert::{config_err, from_json, input_err, settings_json, to_json};
use crate::graph::FactorGraph;
use crate::values::Values;

/// A validated FG-RCL configuration (`fgrcl config --default` prints every field).
#[pyclass(module = "fgrcl", frozen)]
#[derive(Clone)]
pub struct Config(pub AppConfig);

fn sets_of(sets: Option<Vec<String>>) -> Vec<String> {
    sets.unwrap_or_default()
}

#[pymethods]
impl Config {
    /// The built-in default (the simulation of the paper's experiment), with `sets`
    /// (`"association.method=gnn"`, as `--set`).
    #[staticmethod]
    #[pyo3(signature = (sets = None))]
    fn default(sets: Option<Vec<String>>) -> PyResult<Self> {
        AppConfig::load(None, &sets_of(sets))
            .map(Self)
            .map_err(config_err)
    }
    /// From TOML text.
    #[staticmethod]
    #[pyo3(signature = (text, sets = None))]
    fn from_toml(text: &str, sets: Option<Vec<String>>) -> PyResult<Self> {
        AppConfig::from_toml("<toml>", text, &sets_of(sets))
            .map(Self)
            .map_err(config_err)
    }
    /// From a TOML file (relative dataset paths resolved against its folder).
    #[staticmethod]
    #[pyo3(signature = (path, sets = None))]
    fn from_file(py: Python<'_>, path: PathBuf, sets: Option<Vec<String>>) -> PyResult<Self> {
        py.detach(|| AppConfig::load(Some(&path), &sets_of(sets)))
            .map(Self)
            .map_err(config_err)
    }
    /// From a dict of the TOML's tables (`{"association": {"method": "gnn"}, ...}`); what it
    /// leaves out keeps the default.
    #[staticmethod]
    #[pyo3(signature = (d, sets = None))]
    fn from_dict(d: &Bound<'_, PyAny>, sets: Option<Vec<String>>) -> PyResult<Self> {
        let v = to_json(d)?;
        if let Some(path) = null_at(&v, String::new()) {
            return Err(config_err(format!(
                "{path}: None has no TOML form; leave the field out for its default"
            )));
        }
        let text = toml::to_string(&v)
            .map_err(|e| config_err(format!("the dict is not a TOML table: {e}")))?;
        AppConfig::from_toml("<dict>", &text, &sets_of(sets))
            .map(Self)
            .map_err(config_err)
    }
    /// A copy with `path=value` overrides.
    fn with_sets(&self, sets: Vec<String>) -> PyResult<Self> {
        self.0.with_sets(&sets).map(Self).map_err(config_err)
    }
    fn to_toml(&self) -> PyResult<String> {
        toml::to_string(&self.0).map_err(config_err)
    }
    fn to_dict<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        from_json(py, &serde_json::to_value(&self.0).map_err(config_err)?)
    }
    #[getter]
    fn seed(&self) -> u64 {
        self.0.seed()
    }
    #[getter]
    fn robots(&self) -> usize {
        self.0.robots()
    }
}

/// The path of the first `null` in `v`.
fn null_at(v: &serde_json::Value, path: String) -> Option<String> {
    let join = |k: &str| {
        if path.is_empty() {
            k.to_string()
        } else {
            format!("{path}.{k}")
        }
    };
    match v {
        serde_json::Value::Null => Some(path),
        serde_json::Value::Object(m) => m.iter().find_map(|(k, x)| null_at(x, join(k))),
        serde_json::Value::Array(xs) => xs
            .iter()
            .enumerate()
            .find_map(|(i, x)| null_at(x, format!("{path}[{i}]"))),
        _ => None,
    }
}

fn config_or_default(c: Option<&Config>) -> PyResult<AppConfig> {
    match c {
        Some(c) => Ok(c.0.clone()),
        None => AppConfig::load(None, &[]).map_err(config_err),
    }
}

fn poses<'py>(py: Python<'py>, p: &[fg_core::Pose2]) -> PyResult<Bound<'py, PyAny>> {
    if p.is_empty() {
        return Ok(PyArray2::<f64>::zeros(py, [0, 3], false).into_any());
    }
    let rows: Vec<Vec<f64>> = p.iter().map(|x| vec![x.t.x, x.t.y, x.theta]).collect();
    Ok(PyArray2::from_vec2(py, &rows)?.into_any())
}

/// The summary (as `summary.json`) plus the table, and each run's trajectories on request.
fn results<'py>(py: Python<'py>, a: &Ablation, runs: bool) -> PyResult<Bound<'py, PyAny>> {
    let summary = json!({
        "format": "fgrcl-summary", "version": 1, "seeds": a.seeds, "cases": a.cases,
        "wall_seconds": a.wall_seconds, "rows": a.rows,
    });
    let d = from_json(py, &summary)?;
    d.set_item("table", table(a))?;
    if runs {
        let out = PyDict::new(py);
        for (case, per) in a.cases.iter().zip(&a.runs) {
            let l = PyList::empty(py);
            for run in per {
                let r = PyDict::new(py);
                r.set_item("seed", run.seed)?;
                r.set_item("times", numpy::PyArray1::from_slice(py, &run.times))?;
                let (truth, est, smooth, first) = (
                    PyList::empty(py),
                    PyList::empty(py),
                    PyList::empty(py),
                    PyList::empty(py),
                );
                for (i, t) in run.robots.iter().enumerate() {
                    truth.append(poses(
                        py,
                        run.truth.get(i).map(|v| v.as_slice()).unwrap_or(&[]),
                    )?)?;
                    est.append(poses(py, &t.estimate)?)?;
                    smooth.append(poses(py, &t.smoothed)?)?;
                    first.append(t.first_keyframe)?;
                }
                r.set_item("truth", truth)?;
                r.set_item("estimate", est)?;
                r.set_item("smoothed", smooth)?;
                r.set_item("first_keyframe", first)?;
                l.append(r)?;
            }
            out.set_item(&case.label, l)?;
        }
        d.set_item("runs", out)?;
    }
    Ok(d)
}

/// Runs cases over seeds, as `fgrcl ablate` (the same case syntax, checks and outputs).
#[pyfunction]
#[pyo3(signature = (config = None, cases = None, vary = None, seeds = 2, threads = 2, robot_threads = 1, out = None, paper_cases = false, table1 = false, runs = false))]
#[allow(clippy::too_many_arguments)]
pub fn ablate<'py>(
    py: Python<'py>,
    config: Option<&Config>,
    cases: Option<&Bound<'_, PyAny>>,
    vary: Option<Vec<String>>,
    seeds: usize,
    threads: usize,
    robot_threads: usize,
    out: Option<PathBuf>,
    paper_cases: bool,
    table1: bool,
    runs: bool,
) -> PyResult<Bound<'py, PyAny>> {
    let base = config_or_default(config)?;
    let named = case_strings(cases)?;
    let list = fgrcl_app::commands::run::cases_of(
        &vary.unwrap_or_default(),
        &named,
        table1,
        paper_cases,
        seeds,
    )
    .map_err(config_err)?;
    if let Some(o) = &out {
        std::fs::create_dir_all(o).map_err(|e| {
            input_err(format!(
                "{}: cannot create the output folder: {e}",
                o.display()
            ))
        })?;
    }
    let a = py
        .detach(|| {
            run_ablation(
                &base,
                list,
                seeds,
                threads.max(1),
                robot_threads.max(1),
                Progress::Quiet,
            )
        })
        .map_err(config_err)?;
    if let Some(o) = &out {
        py.detach(|| write_all(&a, o)).map_err(input_err)?;
    }
    results(py, &a, runs)
}

/// `cases`: a dict `{label: [sets] or "a=1;b=2"}` or a list of `"label:a=1;b=2"` strings.
fn case_strings(cases: Option<&Bound<'_, PyAny>>) -> PyResult<Vec<String>> {
    let Some(c) = cases.filter(|c| !c.is_none()) else {
        return Ok(Vec::new());
    };
    if let Ok(d) = c.cast::<PyDict>() {
        let mut out = Vec::new();
        for (k, v) in d.iter() {
            let label: String = k
                .extract()
                .map_err(|_| config_err("cases: labels must be strings"))?;
            let sets: Vec<String> = match v.extract::<String>() {
                Ok(s) => vec![s],
                Err(_) => v.extract().map_err(|_| {
                    config_err(format!(
                        "cases.{label}: expected a list of \"path=value\" strings"
                    ))
                })?,
            };
            out.push(format!("{label}:{}", sets.join(";")));
        }
        return Ok(out);
    }
    c.extract().map_err(|_| config_err("cases: expected a dict {label: [\"path=value\", ...]} or a list of \"label:path=value;...\" strings"))
}

/// One configuration, one seed, as `fgrcl run`.
#[pyfunction]
#[pyo3(signature = (config = None, out = None, robot_threads = 2, runs = true))]
pub fn run<'py>(
    py: Python<'py>,
    config: Option<&Config>,
    out: Option<PathBuf>,
    robot_threads: usize,
    runs: bool,
) -> PyResult<Bound<'py, PyAny>> {
    let cases = PyList::new(py, ["run:"])?;
    ablate(
        py,
        config,
        Some(cases.as_any()),
        None,
        1,
        1,
        robot_threads,
        out,
        false,
        false,
        runs,
    )
}

/// Reads a g2o or TORO pose graph: `(graph, values, summary)`.
#[pyfunction]
#[pyo3(signature = (path, chart = "se3", toro3_info = "pose"))]
pub fn read_g2o<'py>(
    py: Python<'py>,
    path: PathBuf,
    chart: &str,
    toro3_info: &str,
) -> PyResult<(FactorGraph, Values, Bound<'py, PyAny>)> {
    let chart: fg_core::PoseChart = chart
        .parse()
        .map_err(|e: String| config_err(format!("chart: {e}")))?;
    let toro3_info = toro3_of(toro3_info)?;
    let pg = py
        .detach(|| read_pose_graph(&path, &ReadOptions { chart, toro3_info }))
        .map_err(input_err)?;
    let s = from_json(py, &serde_json::to_value(&pg.summary).map_err(input_err)?)?;
    Ok((FactorGraph(pg.graph), Values(pg.values), s))
}

/// Writes a pose graph as g2o.
#[pyfunction]
pub fn write_g2o_file(
    py: Python<'_>,
    path: PathBuf,
    graph: &FactorGraph,
    values: &Values,
) -> PyResult<()> {
    let (g, v) = (&graph.0, &values.0);
    py.detach(|| write_g2o(&path, g, v)).map_err(input_err)
}

/// Writes a pose graph as TORO (`VERTEX2`/`EDGE2`, `VERTEX3`/`EDGE3` with the information in
/// the order `toro3_info` names: `pose`, TORO's, or `gtsam`, rotation first).
#[pyfunction]
#[pyo3(signature = (path, graph, values, toro3_info = "pose"))]
pub fn write_toro(
    py: Python<'_>,
    path: PathBuf,
    graph: &FactorGraph,
    values: &Values,
    toro3_info: &str,
) -> PyResult<()> {
    let info = toro3_of(toro3_info)?;
    let (g, v) = (&graph.0, &values.0);
    py.detach(|| write_pose_graph(&path, g, v, Format::Toro(info)))
        .map_err(input_err)
}

fn toro3_of(s: &str) -> PyResult<Toro3Info> {
    fgrcl_app::commands::by_name(s).map_err(|e| config_err(format!("toro3_info: {e}")))
}

/// A configured association method (`fgrcl.associators()`).
#[pyclass(module = "fgrcl", frozen)]
pub struct Associator {
    name: String,
    inner: Box<dyn fg_assoc::Associator>,
}

#[pymethods]
impl Associator {
    #[new]
    #[pyo3(signature = (method = "jpda", settings = None))]
    fn new(method: &str, settings: Option<&Bound<'_, PyAny>>) -> PyResult<Self> {
        let s = settings_json(settings)?;
        let inner = fg_assoc::build_associator(method, &s)
            .map_err(|e| config_err(format!("method {method}: {e}")))?;
        Ok(Self {
            name: method.into(),
            inner,
        })
    }
    /// One scan (a dict as `fgrcl assoc` reads: `targets` with `zhat` and `S`, `detections`,
    /// `p_d`, `p_g`, `clutter_density`, ...) in; `{"beta", "beta0", "targets", ...}` out, with
    /// `beta` a numpy array (detections × targets).
    fn associate<'py>(
        &self,
        py: Python<'py>,
        scan: &Bound<'_, PyAny>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let s = Scan::from_json(&to_json(scan)?).map_err(|e| input_err(format!("scan: {e}")))?;
        let inner = &self.inner;
        let r = py
            .detach(|| inner.associate(&s))
            .map_err(|e| input_err(format!("scan: {e}")))?;
        let d = PyDict::new(py);
        d.set_item("method", &self.name)?;
        let targets: Vec<serde_json::Value> = s
            .targets
            .iter()
            .enumerate()
            .map(|(j, t)| t.id.clone().unwrap_or_else(|| json!(j)))
            .collect();
        d.set_item("targets", from_json(py, &json!(targets))?)?;
        let beta = if r.beta.is_empty() {
            PyArray2::<f64>::zeros(py, [0, s.targets.len()], false)
        } else {
            PyArray2::from_vec2(py, &r.beta)?
        };
        d.set_item("beta", beta)?;
        d.set_item("beta0", numpy::PyArray1::from_slice(py, &r.beta0))?;
        if let Some(a) = &r.assignment {
            d.set_item("assignment", a.clone())?;
            d.set_item("cost", r.cost)?;
        }
        if let Some(m) = r.covered_mass {
            d.set_item("covered_mass", m)?;
        }
        Ok(d)
    }
}

/// The registry listing of `fgrcl plugins --json`: factors, associators, solvers,
/// constraints and sources with their descriptions, defaults and documented fields.
#[pyfunction]
pub fn plugins(py: Python<'_>) -> PyResult<Bound<'_, PyAny>> {
    from_json(py, &fgrcl_app::commands::plugins::listing())
}
