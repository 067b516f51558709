//! `bemdem.read_results`: a results.h5 written by `dem-runner run` (or `bemdem.run(out=...)`)
//! read back into the same parts as a run's result.

use crate::errors::RunError;
use crate::run::{array_nd, array1};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use std::path::{Path, PathBuf};

fn h5<'a>(path: &'a Path, what: &'a str) -> impl FnOnce(hdf5::Error) -> PyErr + 'a {
    move |e| RunError::new_err(format!("{}: {what}: {e}", path.display()))
}

/// `{column: array}` from named series.
fn series_dict<'py>(py: Python<'py>, series: Vec<(String, Vec<f64>)>) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    for (name, values) in series {
        d.set_item(name, array1(py, values))?;
    }
    Ok(d)
}

/// The datasets `columns` of group `g`, named.
fn named_series(g: &hdf5::Group, columns: &[String]) -> hdf5::Result<Vec<(String, Vec<f64>)>> {
    columns.iter().map(|c| g.dataset(c).and_then(|x| x.read_raw::<f64>()).map(|v| (c.clone(), v))).collect()
}

/// Reads results.h5 (or the run directory holding it); see `bemdem.read_results`.
#[pyfunction]
pub(crate) fn read_results<'py>(py: Python<'py>, path: PathBuf) -> PyResult<Bound<'py, PyDict>> {
    let path = if path.is_dir() { path.join("results.h5") } else { path };
    let p = path.as_path();
    let file = bem_assembler::store::open_read_only(p).map_err(h5(p, "opening"))?;
    let d = PyDict::new(py);
    // The probes in the run's column order, as the job service reads them.
    let (time, probes) = dem_runner::output::read_series(p).map_err(RunError::new_err)?;
    let columns: Vec<String> = probes.iter().map(|(c, _)| c.clone()).collect();
    // Files from before probe velocities were written: computed from the probes, as the runner does.
    let velocity = match file.group("probe_velocity") {
        Ok(g) => named_series(&g, &columns).map_err(h5(p, "reading /probe_velocity"))?,
        Err(_) => {
            let rows: Vec<Vec<f64>> =
                (0..time.len()).map(|i| probes.iter().map(|(_, v)| v[i]).collect()).collect();
            let v = dem_runner::output::velocity_rows(&time, &rows);
            columns.iter().enumerate().map(|(k, c)| (c.clone(), v.iter().map(|r| r[k]).collect())).collect()
        }
    };
    d.set_item("t", array1(py, time))?;
    d.set_item("columns", columns.clone())?;
    d.set_item("probes", series_dict(py, probes)?)?;
    d.set_item("velocity", series_dict(py, velocity)?)?;
    match file.group("analytic") {
        Ok(g) => {
            let exact = named_series(&g, &columns).map_err(h5(p, "reading /analytic"))?;
            d.set_item("analytic", series_dict(py, exact)?)?;
        }
        Err(_) => d.set_item("analytic", py.None())?,
    }
    let radius =
        file.dataset("radius").and_then(|x| x.read_raw::<f64>()).map_err(h5(p, "reading /radius"))?;
    let (f, np) =
        (file.dataset("frames/time").map(|d| d.size()).map_err(h5(p, "reading /frames/time"))?, radius.len());
    let frames = PyDict::new(py);
    let step = file
        .dataset("frames/step")
        .and_then(|d| d.read_raw::<u64>())
        .map_err(h5(p, "reading /frames/step"))?;
    frames.set_item("step", step)?;
    let read = |name: &str| -> PyResult<Vec<f64>> {
        file.dataset(&format!("frames/{name}"))
            .and_then(|d| d.read_raw::<f64>())
            .map_err(h5(p, "reading /frames"))
    };
    frames.set_item("time", array1(py, read("time")?))?;
    for (name, per) in [
        ("position", 2),
        ("displacement", 2),
        ("velocity", 2),
        ("force", 2),
        ("stress", 4),
        ("rotation", 1),
        ("angular_velocity", 1),
        ("damage", 1),
    ] {
        let v = read(name)?;
        if v.len() != f * np * per {
            return Err(RunError::new_err(format!(
                "{}: /frames/{name} does not hold {f} frames of {np} particles",
                p.display()
            )));
        }
        let shape: &[usize] = if per == 1 { &[f, np] } else { &[f, np, per] };
        frames.set_item(name, array_nd(py, v, shape)?)?;
    }
    frames.set_item("radius", array1(py, radius))?;
    d.set_item("frames", frames)?;
    let breaks = PyDict::new(py);
    if let Ok(g) = file.group("broken_bonds") {
        for name in g.member_names().map_err(h5(p, "listing /broken_bonds"))? {
            let ds = g.dataset(&name).map_err(h5(p, "reading /broken_bonds"))?;
            if ds.dtype().map(|t| t.is::<u64>()).unwrap_or(false) {
                breaks.set_item(&name, ds.read_raw::<u64>().map_err(h5(p, "reading /broken_bonds"))?)?;
            } else {
                breaks.set_item(
                    &name,
                    array1(py, ds.read_raw::<f64>().map_err(h5(p, "reading /broken_bonds"))?),
                )?;
            }
        }
    }
    d.set_item("broken_bonds", breaks)?;
    let probe_stress = PyDict::new(py);
    if let Ok(g) = file.group("probe_stress") {
        for name in g.member_names().map_err(h5(p, "listing /probe_stress"))? {
            let v =
                g.dataset(&name).and_then(|d| d.read_raw::<f64>()).map_err(h5(p, "reading /probe_stress"))?;
            let n = v.len() / 4;
            probe_stress.set_item(&name, array_nd(py, v, &[n, 4])?)?;
        }
    }
    d.set_item("probe_stress", probe_stress)?;
    let energy = PyDict::new(py);
    if let Ok(g) = file.group("energy") {
        for name in g.member_names().map_err(h5(p, "listing /energy"))? {
            let v = g.dataset(&name).and_then(|d| d.read_raw::<f64>()).map_err(h5(p, "reading /energy"))?;
            energy.set_item(&name, array1(py, v))?;
        }
    }
    d.set_item("energy", energy)?;
    let case_toml = file
        .attr("case_toml")
        .and_then(|a| a.read_scalar::<hdf5::types::VarLenUnicode>())
        .map(|s| s.as_str().to_owned())
        .map_err(h5(p, "reading attribute case_toml"))?;
    // summary.json beside the file when it is there (a run directory); else the case alone.
    let summary = path.with_file_name("summary.json");
    let summary_json = std::fs::read_to_string(&summary)
        .unwrap_or_else(|_| serde_json::json!({ "resolved_case": case_toml }).to_string());
    d.set_item("summary_json", summary_json)?;
    d.set_item("notices", Vec::<String>::new())?;
    Ok(d)
}
