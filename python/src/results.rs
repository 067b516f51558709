//! `bemdem.read_results`: a results.h5 written by `dem-runner run` (or `bemdem.run(out=...)`)
//! read back into the same parts as a run's result.

use crate::errors::RunError;
use crate::run::{array_nd, array1, columns_dict};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use std::path::{Path, PathBuf};

fn h5<'a>(path: &'a Path, what: &'a str) -> impl FnOnce(hdf5::Error) -> PyErr + 'a {
    move |e| RunError::new_err(format!("{}: {what}: {e}", path.display()))
}

/// Reads the series of every dataset of `group`, in name order.
fn series(file: &hdf5::File, path: &Path, group: &str) -> PyResult<(Vec<String>, Vec<Vec<f64>>)> {
    let g = file.group(group).map_err(h5(path, "opening a group"))?;
    let mut names = g.member_names().map_err(h5(path, "listing a group"))?;
    names.sort();
    let cols = names
        .iter()
        .map(|n| g.dataset(n).and_then(|d| d.read_raw::<f64>()))
        .collect::<hdf5::Result<Vec<_>>>()
        .map_err(h5(path, "reading a series"))?;
    Ok((names, cols))
}

/// Column series as rows.
fn rows(cols: &[Vec<f64>], len: usize) -> Vec<Vec<f64>> {
    (0..len).map(|i| cols.iter().map(|c| c.get(i).copied().unwrap_or(f64::NAN)).collect()).collect()
}

/// Reads results.h5 (or the run directory holding it); see `bemdem.read_results`.
#[pyfunction]
pub(crate) fn read_results<'py>(py: Python<'py>, path: PathBuf) -> PyResult<Bound<'py, PyDict>> {
    let path = if path.is_dir() { path.join("results.h5") } else { path };
    let p = path.as_path();
    let file = hdf5::File::open(p).map_err(h5(p, "opening"))?;
    let d = PyDict::new(py);
    let time = file.dataset("time").and_then(|x| x.read_raw::<f64>()).map_err(h5(p, "reading /time"))?;
    let n = time.len();
    let (columns, cols) = series(&file, p, "probes")?;
    d.set_item("t", array1(py, time))?;
    d.set_item("columns", columns.clone())?;
    d.set_item("probes", columns_dict(py, &columns, &rows(&cols, n))?)?;
    if file.group("analytic").is_ok() {
        let (names, exact) = series(&file, p, "analytic")?;
        d.set_item("analytic", columns_dict(py, &names, &rows(&exact, n))?)?;
    } else {
        d.set_item("analytic", py.None())?;
    }
    let radius =
        file.dataset("radius").and_then(|x| x.read_raw::<f64>()).map_err(h5(p, "reading /radius"))?;
    let frames_group = file.group("frames").map_err(h5(p, "opening /frames"))?;
    let mut names = frames_group.member_names().map_err(h5(p, "listing /frames"))?;
    names.sort();
    let (mut step, mut times) = (vec![], vec![]);
    let mut stacked: [Vec<f64>; 4] = Default::default();
    for name in &names {
        let g = frames_group.group(name).map_err(h5(p, "opening a frame"))?;
        times.push(
            g.attr("time").and_then(|a| a.read_scalar::<f64>()).map_err(h5(p, "reading a frame's time"))?,
        );
        // Files of bemdem before 0.1.0's step attribute have none.
        step.push(g.attr("step").and_then(|a| a.read_scalar::<u64>()).map(|s| s as i64).unwrap_or(-1));
        for (k, what) in ["position", "displacement", "velocity", "damage"].iter().enumerate() {
            let v = g.dataset(what).and_then(|x| x.read_raw::<f64>()).map_err(h5(p, "reading frame data"))?;
            stacked[k].extend(v);
        }
    }
    let (f, np) = (names.len(), radius.len());
    let frames = PyDict::new(py);
    frames.set_item("step", step)?;
    frames.set_item("time", array1(py, times))?;
    let [position, displacement, velocity, damage] = stacked;
    for (name, v) in [("position", position), ("displacement", displacement), ("velocity", velocity)] {
        if v.len() != f * np * 2 {
            return Err(RunError::new_err(format!(
                "{}: frames/*/{name} do not all hold {np} particles",
                p.display()
            )));
        }
        frames.set_item(name, array_nd(py, v, &[f, np, 2])?)?;
    }
    frames.set_item(
        "damage",
        array_nd(py, damage, &[f, np]).map_err(|_| {
            RunError::new_err(format!("{}: frames/*/damage do not all hold {np} particles", p.display()))
        })?,
    )?;
    frames.set_item("radius", array1(py, radius))?;
    d.set_item("frames", frames)?;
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
