//! `bemdem.Case`: a case file, with the same overrides as `--set`, validated as the binaries
//! validate it.

use crate::errors::{case_error, from_model};
use bemdem_model::case::Case;
use pyo3::exceptions::PyTypeError;
use pyo3::prelude::*;
use pyo3::types::{PyBool, PyDict, PyFloat, PyInt, PyList, PyString, PyTuple};
use std::path::PathBuf;

/// A validated case: its text, where it came from, and the overrides applied to it.
#[pyclass(name = "Case", module = "bemdem")]
#[derive(Clone)]
pub(crate) struct PyCase {
    pub(crate) text: String,
    pub(crate) path: Option<PathBuf>,
    pub(crate) overrides: Vec<String>,
    pub(crate) case: Case,
}

impl PyCase {
    fn parse(text: String, path: Option<PathBuf>, overrides: Vec<String>) -> PyResult<Self> {
        let mut case = Case::from_toml(&text, &overrides).map_err(|e| from_model(&e, path.as_deref()))?;
        // Files the case names are relative to its folder, as for Case::load.
        if let Some(p) = &path {
            case.resolve_paths(p.parent().unwrap_or(std::path::Path::new("")));
        }
        Ok(Self { text, path, overrides, case })
    }

    /// The case with one more override, validated; `self` is unchanged when it fails.
    fn with(&self, assignment: String) -> PyResult<Self> {
        let mut overrides = self.overrides.clone();
        overrides.push(assignment);
        Self::parse(self.text.clone(), self.path.clone(), overrides)
    }
}

/// Overrides as the command line takes them: `["contact.f_e=80", ...]` or `{"contact.f_e": 80}`.
fn overrides_of(set: Option<&Bound<'_, PyAny>>) -> PyResult<Vec<String>> {
    let Some(set) = set else { return Ok(vec![]) };
    if let Ok(d) = set.cast::<PyDict>() {
        return d
            .iter()
            .map(|(k, v)| Ok(format!("{}={}", k.extract::<String>()?, toml_literal(&v)?)))
            .collect();
    }
    set.extract::<Vec<String>>()
        .map_err(|_| PyTypeError::new_err("set takes a dict {key: value} or a list of \"key=value\" strings"))
}

/// A Python value as a TOML literal: bool, int, float, str, and lists or tuples of them.
fn toml_literal(v: &Bound<'_, PyAny>) -> PyResult<String> {
    Ok(toml_value(v)?.to_string())
}

fn toml_value(v: &Bound<'_, PyAny>) -> PyResult<toml::Value> {
    // bool before int: a Python bool is an int.
    if v.is_instance_of::<PyBool>() {
        return Ok(toml::Value::Boolean(v.extract()?));
    }
    if v.is_instance_of::<PyInt>() {
        return Ok(toml::Value::Integer(v.extract()?));
    }
    if v.is_instance_of::<PyFloat>() {
        return Ok(toml::Value::Float(v.extract()?));
    }
    if v.is_instance_of::<PyString>() {
        return Ok(toml::Value::String(v.extract()?));
    }
    if v.is_instance_of::<PyList>() || v.is_instance_of::<PyTuple>() {
        let items: Vec<Bound<'_, PyAny>> = v.extract()?;
        return Ok(toml::Value::Array(items.iter().map(toml_value).collect::<PyResult<_>>()?));
    }
    // numpy scalars and other numbers.
    if let Ok(x) = v.extract::<f64>() {
        return Ok(toml::Value::Float(x));
    }
    Err(PyTypeError::new_err(format!(
        "a case value is a bool, int, float, str or a list of them, not {}",
        v.get_type().name()?
    )))
}

/// A TOML value as a Python object.
fn to_python<'py>(py: Python<'py>, v: &toml::Value) -> PyResult<Bound<'py, PyAny>> {
    Ok(match v {
        toml::Value::String(s) => s.into_pyobject(py)?.into_any(),
        toml::Value::Integer(i) => i.into_pyobject(py)?.into_any(),
        toml::Value::Float(x) => x.into_pyobject(py)?.into_any(),
        toml::Value::Boolean(b) => b.into_pyobject(py)?.to_owned().into_any(),
        toml::Value::Datetime(d) => d.to_string().into_pyobject(py)?.into_any(),
        toml::Value::Array(a) => {
            let items: Vec<Bound<'py, PyAny>> =
                a.iter().map(|x| to_python(py, x)).collect::<PyResult<_>>()?;
            PyList::new(py, items)?.into_any()
        }
        toml::Value::Table(t) => {
            let d = PyDict::new(py);
            for (k, x) in t {
                d.set_item(k, to_python(py, x)?)?;
            }
            d.into_any()
        }
    })
}

#[pymethods]
impl PyCase {
    /// Reads and validates a case file, with optional overrides (`set`: a dict or a list of
    /// "key=value" strings, as `--set`).
    #[staticmethod]
    #[pyo3(signature = (path, set = None))]
    fn load(path: PathBuf, set: Option<&Bound<'_, PyAny>>) -> PyResult<Self> {
        let overrides = overrides_of(set)?;
        let text = bemdem_model::files::read_text_capped(&path, bemdem_model::case::MAX_CASE_BYTES)
            .map_err(|e| case_error(Some(&path), "(file)", &e.to_string()))?;
        Self::parse(text, Some(path), overrides)
    }

    /// Parses and validates case text (TOML), with optional overrides.
    #[staticmethod]
    #[pyo3(signature = (text, set = None))]
    fn from_toml(text: String, set: Option<&Bound<'_, PyAny>>) -> PyResult<Self> {
        Self::parse(text, None, overrides_of(set)?)
    }

    /// Sets one key (`"contact.f_e"`, `"probe.0.at"`), as `--set key=value` does, and
    /// validates the case; raises CaseError (and leaves the case unchanged) when it is not valid.
    fn set(&mut self, key: &str, value: &Bound<'_, PyAny>) -> PyResult<()> {
        *self = self.with(format!("{key}={}", toml_literal(value)?))?;
        Ok(())
    }

    /// Sets several keys at once (`{"time.dt": 5e-4, "time.duration": 1.0}`), validating once.
    fn update(&mut self, values: &Bound<'_, PyDict>) -> PyResult<()> {
        let mut overrides = self.overrides.clone();
        overrides.extend(overrides_of(Some(values.as_any()))?);
        *self = Self::parse(self.text.clone(), self.path.clone(), overrides)?;
        Ok(())
    }

    /// Validates the case again; raises CaseError naming the file and the key.
    fn validate(&self) -> PyResult<()> {
        self.case.validate().map_err(|e| from_model(&e, self.path.as_deref()))
    }

    /// A copy with `values` set (the original is unchanged).
    #[pyo3(signature = (values = None))]
    fn with_values(&self, values: Option<&Bound<'_, PyDict>>) -> PyResult<Self> {
        let mut c = self.clone();
        if let Some(v) = values {
            c.update(v)?;
        }
        Ok(c)
    }

    /// The value of a dotted key in the resolved case (defaults filled in).
    fn get<'py>(&self, py: Python<'py>, key: &str) -> PyResult<Bound<'py, PyAny>> {
        let table: toml::Table = self.case.to_toml().parse().map_err(|e: toml::de::Error| {
            crate::errors::RunError::new_err(format!("the resolved case does not parse: {e}"))
        })?;
        let mut node = toml::Value::Table(table);
        for part in key.split('.') {
            node = match node {
                toml::Value::Table(mut t) => t.remove(part),
                toml::Value::Array(mut a) => {
                    part.parse::<usize>().ok().filter(|&i| i < a.len()).map(|i| a.swap_remove(i))
                }
                _ => None,
            }
            .ok_or_else(|| case_error(self.path.as_deref(), key, "no such key in the resolved case"))?;
        }
        to_python(py, &node)
    }

    /// The resolved case as TOML (every default filled in), as the outputs record it.
    fn to_toml(&self) -> String {
        self.case.to_toml()
    }

    /// The case text as given (before overrides).
    #[getter]
    fn text(&self) -> &str {
        &self.text
    }

    /// The case file, or None for a case from text.
    #[getter]
    fn path(&self) -> Option<PathBuf> {
        self.path.clone()
    }

    /// The overrides applied, as "key=value" strings.
    #[getter]
    fn overrides(&self) -> Vec<String> {
        self.overrides.clone()
    }

    /// `model.name`.
    #[getter]
    fn name(&self) -> &str {
        &self.case.model.name
    }

    /// "dem" (DEM only), "bem" (BEM only) or "coupled".
    #[getter]
    fn kind(&self) -> &'static str {
        match (self.case.has_dem(), self.case.has_bem()) {
            (true, true) => "coupled",
            (true, false) => "dem",
            _ => "bem",
        }
    }

    /// Number of time steps N.
    #[getter]
    fn steps(&self) -> usize {
        self.case.time.steps()
    }

    /// The probe names.
    #[getter]
    fn probes(&self) -> Vec<String> {
        self.case.probes.iter().map(|p| p.name.clone()).collect()
    }

    fn __copy__(&self) -> Self {
        self.clone()
    }

    fn __deepcopy__(&self, _memo: &Bound<'_, PyAny>) -> Self {
        self.clone()
    }

    fn __repr__(&self) -> String {
        let from = match &self.path {
            Some(p) => p.display().to_string(),
            None => "<text>".into(),
        };
        format!(
            "Case({:?}, {}, {} steps, from {from}, overrides {:?})",
            self.case.model.name,
            self.kind(),
            self.steps(),
            self.overrides
        )
    }
}
