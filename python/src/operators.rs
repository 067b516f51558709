//! `bemdem.build_operators` and `bemdem.Operators`: the operator files of the assembler, built
//! through the same function as `bem-assembler build`.

use crate::case::PyCase;
use crate::detached::run_detached;
use crate::errors::{OperatorError, from_assembler};
use bem_assembler::operators::Wanted;
use bem_assembler::store::build::{Destination, build_operators as build};
use bem_assembler::store::operator_file::read_summary;
use pyo3::prelude::*;
use pyo3::types::PyDict;
use std::path::PathBuf;

/// An operator file: its store id (fingerprint), path and metadata.
#[pyclass(name = "Operators", module = "bemdem", frozen)]
pub(crate) struct PyOperators {
    /// The store id.
    #[pyo3(get)]
    id: String,
    /// The file.
    #[pyo3(get)]
    path: PathBuf,
    /// Whether a store file was reused rather than assembled.
    #[pyo3(get)]
    reused: bool,
    /// Seconds of assembly (0 when reused).
    #[pyo3(get)]
    seconds: f64,
    metadata: Vec<(&'static str, Meta)>,
}

#[derive(Clone)]
enum Meta {
    Text(String),
    Number(f64),
    Count(usize),
}

impl PyOperators {
    fn describe(path: PathBuf, reused: bool, seconds: f64) -> PyResult<Self> {
        let s = read_summary(&path).map_err(|e| from_assembler(&e, None))?;
        let m = &s.meta;
        let size = std::fs::metadata(&path).map(|x| x.len() as usize).unwrap_or(0);
        let metadata = vec![
            ("kind", Meta::Text(m.kind.name().into())),
            ("case_name", Meta::Text(s.case_name.clone())),
            ("geometry", Meta::Text(s.geometry.clone())),
            ("cq_method", Meta::Text(m.cq_method.name().into())),
            ("dt", Meta::Number(m.dt)),
            ("steps", Meta::Count(m.steps)),
            ("young", Meta::Number(m.material.young)),
            ("poisson", Meta::Number(m.material.poisson)),
            ("density", Meta::Number(m.material.density)),
            ("thickness", Meta::Number(m.thickness)),
            ("schema_version", Meta::Count(m.schema_version as usize)),
            ("crate_version", Meta::Text(m.crate_version.clone())),
            ("size_bytes", Meta::Count(size)),
        ];
        Ok(Self { id: m.fingerprint.clone(), path, reused, seconds, metadata })
    }
}

#[pymethods]
impl PyOperators {
    /// Describes an existing operator file (reads its attributes; `bem-assembler verify`
    /// checks its data).
    #[staticmethod]
    fn open(path: PathBuf) -> PyResult<Self> {
        Self::describe(path, false, 0.0)
    }

    /// kind, case_name, geometry, cq_method, dt, steps, material, thickness, schema and size.
    #[getter]
    fn metadata<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let d = PyDict::new(py);
        for (k, v) in &self.metadata {
            match v {
                Meta::Text(s) => d.set_item(k, s)?,
                Meta::Number(x) => d.set_item(k, x)?,
                Meta::Count(n) => d.set_item(k, n)?,
            }
        }
        Ok(d)
    }

    fn __fspath__(&self) -> String {
        self.path.display().to_string()
    }

    fn __repr__(&self) -> String {
        format!(
            "Operators(id={:?}, path={:?}, reused={})",
            self.id,
            self.path.display().to_string(),
            self.reused
        )
    }
}

/// Builds (or reuses from `store`) the operators of a case; see `bemdem.build_operators`.
#[pyfunction]
#[pyo3(signature = (case, store = None, path = None, force = false, paper_path = false, threads = None, progress = None, max_memory = None, verbose = false))]
#[allow(clippy::too_many_arguments)]
pub(crate) fn build_operators(
    py: Python<'_>,
    case: &PyCase,
    store: Option<PathBuf>,
    path: Option<PathBuf>,
    force: bool,
    paper_path: bool,
    threads: Option<usize>,
    progress: Option<&Bound<'_, PyAny>>,
    max_memory: Option<crate::run::MemorySize>,
    verbose: bool,
) -> PyResult<PyOperators> {
    let dest = match (&store, &path) {
        (Some(_), Some(_)) => return Err(OperatorError::new_err("give store= or path=, not both")),
        (Some(dir), None) => Destination::Store(dir),
        (None, Some(p)) => Destination::File(p),
        (None, None) => {
            return Err(OperatorError::new_err("give store=DIR (the file is DIR/ID.h5) or path=FILE"));
        }
    };
    let limits = bemdem_model::limits::Limits::for_this_machine().with_max_memory(max_memory.map(|m| m.0));
    let c = &case.case;
    let built = run_detached(py, threads, progress, |watch| {
        let say = |line: &str| {
            if verbose {
                eprintln!("{line}");
            }
        };
        build(c, dest, force, Wanted { g_and_h: paper_path }, &limits, &say, &|d, t| watch.report(d, t))
    })?
    .map_err(|e| from_assembler(&e, case.path.as_deref()))?;
    PyOperators::describe(built.path, built.reused.is_some(), built.seconds)
}
