//! `bemdem.run`: one case through the same code path as `dem-runner run`, its result as numpy
//! arrays (the same f64 values that probes.csv prints in shortest round-trip form).

use crate::case::PyCase;
use crate::detached::{monitor, run_detached};
use crate::errors::{RunError, from_runner};
use bemdem_dem::V2;
use dem_runner::run::{CouplingPath, Frame, RunOptions, RunResult, run_case};
use numpy::{PyArray1, PyArrayMethods};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use std::path::PathBuf;

/// Runs a case; see `bemdem.run` for the arguments. Returns the result's parts in a dict
/// (`bemdem.Result` wraps it).
#[pyfunction]
#[pyo3(signature = (case, operators = None, threads = None, progress = None, coupling = "fast", allow_unstable = false, out = None, max_memory = None))]
#[allow(clippy::too_many_arguments)]
pub(crate) fn run<'py>(
    py: Python<'py>,
    case: &PyCase,
    operators: Option<PathBuf>,
    threads: Option<usize>,
    progress: Option<&Bound<'py, PyAny>>,
    coupling: &str,
    allow_unstable: bool,
    out: Option<PathBuf>,
    max_memory: Option<MemorySize>,
) -> PyResult<Bound<'py, PyDict>> {
    let coupling: CouplingPath = coupling
        .parse()
        .map_err(|e: String| pyo3::exceptions::PyValueError::new_err(format!("coupling: {e}")))?;
    let limits =
        max_memory.map(|m| bemdem_model::limits::Limits::for_this_machine().with_max_memory(Some(m.0)));
    let c = &case.case;
    let file = case.path.as_deref();
    let result = run_detached(py, threads, progress, |watch| {
        let opts = RunOptions {
            allow_unstable,
            operators,
            coupling,
            monitor: Some(monitor(watch)),
            limits,
            ..Default::default()
        };
        let r = run_case(c, &opts)?;
        if let Some(dir) = &out {
            dem_runner::output::write_outputs(dir, c, &r)?;
        }
        Ok::<_, dem_runner::Error>(r)
    })?
    .map_err(|e| from_runner(&e, file))?;
    let summary = serde_json::to_string(&dem_runner::output::summary(c, &result))
        .map_err(|e| RunError::new_err(format!("summary: {e}")))?;
    result_dict(py, &result, &summary)
}

/// A memory size from Python: bytes as a number, or text as `--max-memory` takes it ("8GiB").
pub(crate) struct MemorySize(pub(crate) f64);

impl<'a, 'py> FromPyObject<'a, 'py> for MemorySize {
    type Error = PyErr;

    fn extract(v: pyo3::Borrowed<'a, 'py, PyAny>) -> PyResult<Self> {
        if let Ok(s) = v.extract::<String>() {
            let bytes = bemdem_model::limits::parse_bytes(&s)
                .map_err(|e| pyo3::exceptions::PyValueError::new_err(format!("max_memory: {e}")))?;
            return Ok(Self(bytes));
        }
        Ok(Self(v.extract::<f64>()?))
    }
}

/// A 1-D float array.
pub(crate) fn array1<'py>(py: Python<'py>, v: Vec<f64>) -> Bound<'py, PyAny> {
    PyArray1::from_vec(py, v).into_any()
}

/// An array of `shape` from row-major `v`.
pub(crate) fn array_nd<'py>(py: Python<'py>, v: Vec<f64>, shape: &[usize]) -> PyResult<Bound<'py, PyAny>> {
    Ok(PyArray1::from_vec(py, v).reshape(shape)?.into_any())
}

/// The columns of `rows` as arrays, keyed by `columns`.
pub(crate) fn columns_dict<'py>(
    py: Python<'py>,
    columns: &[String],
    rows: &[Vec<f64>],
) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    for (k, c) in columns.iter().enumerate() {
        d.set_item(c, array1(py, rows.iter().map(|r| r[k]).collect()))?;
    }
    Ok(d)
}

fn result_dict<'py>(py: Python<'py>, r: &RunResult, summary_json: &str) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("t", array1(py, r.times.clone()))?;
    d.set_item("columns", r.columns.clone())?;
    d.set_item("probes", columns_dict(py, &r.columns, &r.rows)?)?;
    let velocity = dem_runner::output::velocity_rows(&r.times, &r.rows);
    d.set_item("velocity", columns_dict(py, &r.columns, &velocity)?)?;
    match &r.analytic {
        Some(a) => d.set_item("analytic", columns_dict(py, &r.columns, a)?)?,
        None => d.set_item("analytic", py.None())?,
    }
    let errors = PyDict::new(py);
    for e in &r.errors {
        let one = PyDict::new(py);
        one.set_item("rms", e.rms)?;
        one.set_item("max", e.max)?;
        one.set_item("scale", e.scale)?;
        errors.set_item(&e.column, one)?;
    }
    d.set_item("errors", errors)?;
    let (f, p) = (r.frames.len(), r.radius.len());
    let frames = PyDict::new(py);
    frames.set_item("step", r.frames.iter().map(|x| x.step as u64).collect::<Vec<_>>())?;
    frames.set_item("time", array1(py, r.frames.iter().map(|x| x.time).collect()))?;
    let stack = |get: fn(&Frame) -> &Vec<V2>| -> Vec<f64> {
        r.frames.iter().flat_map(|x| get(x).iter().flat_map(|v| [v.x, v.y])).collect()
    };
    frames.set_item("position", array_nd(py, stack(|x| &x.position), &[f, p, 2])?)?;
    frames.set_item("displacement", array_nd(py, stack(|x| &x.displacement), &[f, p, 2])?)?;
    frames.set_item("velocity", array_nd(py, stack(|x| &x.velocity), &[f, p, 2])?)?;
    frames.set_item("force", array_nd(py, stack(|x| &x.force), &[f, p, 2])?)?;
    let stress = r.frames.iter().flat_map(|x| x.stress.iter().flatten().copied()).collect();
    frames.set_item("stress", array_nd(py, stress, &[f, p, 4])?)?;
    let scalars = |get: fn(&Frame) -> &Vec<f64>| -> Vec<f64> {
        r.frames.iter().flat_map(|x| get(x).iter().copied()).collect()
    };
    frames.set_item("rotation", array_nd(py, scalars(|x| &x.rotation), &[f, p])?)?;
    frames.set_item("angular_velocity", array_nd(py, scalars(|x| &x.angular_velocity), &[f, p])?)?;
    frames.set_item("damage", array_nd(py, scalars(|x| &x.damage), &[f, p])?)?;
    frames.set_item("radius", array1(py, r.radius.clone()))?;
    d.set_item("frames", frames)?;
    let b = &r.breaks;
    let breaks = PyDict::new(py);
    breaks.set_item("time", array1(py, b.iter().map(|x| x.step as f64 * r.stats.dt).collect()))?;
    breaks.set_item("step", b.iter().map(|x| x.step as u64).collect::<Vec<_>>())?;
    breaks.set_item("i", b.iter().map(|x| u64::from(x.i)).collect::<Vec<_>>())?;
    breaks.set_item("j", b.iter().map(|x| u64::from(x.j)).collect::<Vec<_>>())?;
    breaks.set_item(
        "mode",
        b.iter().map(|x| dem_runner::output::mode_code(x.mode) as u64).collect::<Vec<_>>(),
    )?;
    breaks.set_item("x", array1(py, b.iter().map(|x| x.point.x).collect()))?;
    breaks.set_item("y", array1(py, b.iter().map(|x| x.point.y).collect()))?;
    breaks.set_item("normal_force", array1(py, b.iter().map(|x| x.f_n).collect()))?;
    breaks.set_item("shear_force", array1(py, b.iter().map(|x| x.f_s).collect()))?;
    d.set_item("broken_bonds", breaks)?;
    let probe_stress = PyDict::new(py);
    if f > 0 {
        for (k, name) in r.stress_probes.iter().enumerate() {
            let v = r.frames.iter().flat_map(|x| x.probe_stress[k]).collect();
            probe_stress.set_item(name, array_nd(py, v, &[f, 4])?)?;
        }
    }
    d.set_item("probe_stress", probe_stress)?;
    let energy = PyDict::new(py);
    for (name, get, _) in dem_runner::run::ENERGY_FIELDS {
        energy.set_item(name, array1(py, r.frames.iter().map(|x| get(&x.energy)).collect()))?;
    }
    d.set_item("energy", energy)?;
    d.set_item("summary_json", summary_json)?;
    d.set_item("notices", r.notices.clone())?;
    Ok(d)
}
