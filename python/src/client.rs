//! `bemdem.Client`: the job service's client (the same Rust client as `dem-runner submit`), with
//! wire messages turned into dicts here, at the edge.

use crate::case::PyCase;
use crate::errors::{ServiceError, from_client};
use bemdem_proto::v1 as pb;
use bemdem_service::client::{Client, ClientError, read_token, state_name};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use std::path::PathBuf;

/// A connection to `dem-runner serve`.
#[pyclass(name = "Client", module = "bemdem", frozen)]
pub(crate) struct PyClient {
    rt: tokio::runtime::Runtime,
    client: Client,
    url: String,
}

fn status_dict<'py>(py: Python<'py>, s: &pb::JobStatus) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("job_id", &s.job_id)?;
    d.set_item("state", state_name(s.state))?;
    d.set_item("progress", s.progress)?;
    d.set_item("step", s.step)?;
    d.set_item("steps", s.steps)?;
    d.set_item("reason", &s.reason)?;
    d.set_item("operator_id", &s.operator_id)?;
    d.set_item("case_name", &s.case_name)?;
    d.set_item("submitted_unix_ms", s.submitted_unix_ms)?;
    d.set_item("attempts", s.attempts)?;
    Ok(d)
}

fn operator_dict<'py>(py: Python<'py>, o: &pb::OperatorSet) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("id", &o.id)?;
    d.set_item("fingerprint", &o.fingerprint)?;
    d.set_item("dt", o.dt)?;
    d.set_item("steps", o.steps)?;
    d.set_item("cq_method", &o.cq_method)?;
    d.set_item("young", o.young)?;
    d.set_item("poisson", o.poisson)?;
    d.set_item("density", o.density)?;
    d.set_item("thickness", o.thickness)?;
    d.set_item("kind", &o.kind)?;
    d.set_item("geometry", &o.geometry)?;
    d.set_item("case_name", &o.case_name)?;
    d.set_item("size_bytes", o.size_bytes)?;
    d.set_item("created_unix_ms", o.created_unix_ms)?;
    d.set_item("last_used_unix_ms", o.last_used_unix_ms)?;
    d.set_item("in_use", o.in_use)?;
    Ok(d)
}

impl PyClient {
    /// Runs one call on the client's runtime with the GIL released.
    fn call<T: Send>(
        &self,
        py: Python<'_>,
        f: impl AsyncFnOnce(&mut Client) -> Result<T, ClientError> + Send,
    ) -> PyResult<T> {
        let mut c = self.client.clone();
        py.detach(|| self.rt.block_on(async move { f(&mut c).await })).map_err(|e| from_client(&e))
    }
}

#[pymethods]
impl PyClient {
    /// Connects to a server: `url` is `http://host:port` or `host:port`; `token` or
    /// `token_file` gives the bearer token of a server that requires one.
    #[new]
    #[pyo3(signature = (url, token = None, token_file = None))]
    fn new(
        py: Python<'_>,
        url: String,
        token: Option<String>,
        token_file: Option<PathBuf>,
    ) -> PyResult<Self> {
        let token = match (token, token_file) {
            (Some(_), Some(_)) => return Err(ServiceError::new_err("give token= or token_file=, not both")),
            (Some(t), None) => Some(t),
            (None, Some(f)) => Some(read_token(&f).map_err(|e| from_client(&e))?),
            (None, None) => None,
        };
        let rt = tokio::runtime::Builder::new_multi_thread()
            .worker_threads(1)
            .enable_all()
            .build()
            .map_err(|e| ServiceError::new_err(format!("starting the client's runtime: {e}")))?;
        let client = py.detach(|| rt.block_on(Client::connect(&url, token))).map_err(|e| from_client(&e))?;
        Ok(Self { rt, client, url })
    }

    /// The server's operator sets, as dicts (id, dt, steps, cq_method, kind, geometry, ...).
    fn operators<'py>(&self, py: Python<'py>) -> PyResult<Vec<Bound<'py, PyDict>>> {
        let sets = self.call(py, async |c: &mut Client| c.operators().await)?;
        sets.iter().map(|o| operator_dict(py, o)).collect()
    }

    /// Submits a case (a Case, whose overrides go with it, or TOML text) against the operator
    /// set `operator_id` (empty for a DEM-only case); returns the job id.
    #[pyo3(signature = (case, operator_id = String::new(), overrides = None))]
    fn submit(
        &self,
        py: Python<'_>,
        case: &Bound<'_, PyAny>,
        operator_id: String,
        overrides: Option<Vec<String>>,
    ) -> PyResult<String> {
        let (text, mut all) = match case.extract::<PyRef<'_, PyCase>>() {
            Ok(c) => (c.text.clone(), c.overrides.clone()),
            Err(_) => (case.extract::<String>()?, vec![]),
        };
        all.extend(overrides.unwrap_or_default());
        self.call(py, async move |c: &mut Client| c.submit(text, operator_id, all).await)
    }

    /// Follows a job to its end; `callback(status)` sees every status. Returns the last status.
    #[pyo3(signature = (job_id, callback = None))]
    fn watch<'py>(
        &self,
        py: Python<'py>,
        job_id: String,
        callback: Option<Py<PyAny>>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let mut raised: Option<PyErr> = None;
        let last = self.call(py, async |c: &mut Client| {
            c.watch(&job_id, |s| {
                if let (Some(cb), None) = (&callback, &raised) {
                    Python::attach(|py| {
                        if let Err(e) = status_dict(py, s).and_then(|d| cb.call1(py, (d,))) {
                            raised = Some(e);
                        }
                    });
                }
            })
            .await
        })?;
        if let Some(e) = raised {
            return Err(e);
        }
        status_dict(py, &last)
    }

    /// A job's current status.
    fn status<'py>(&self, py: Python<'py>, job_id: String) -> PyResult<Bound<'py, PyDict>> {
        let s = self.call(py, async move |c: &mut Client| c.show(&job_id).await)?;
        status_dict(py, &s)
    }

    /// Cancels a job; returns its status.
    fn cancel<'py>(&self, py: Python<'py>, job_id: String) -> PyResult<Bound<'py, PyDict>> {
        let s = self.call(py, async move |c: &mut Client| c.cancel(&job_id).await)?;
        status_dict(py, &s)
    }

    /// Every job's status.
    fn jobs<'py>(&self, py: Python<'py>) -> PyResult<Vec<Bound<'py, PyDict>>> {
        let all = self.call(py, async |c: &mut Client| c.list().await)?;
        all.iter().map(|s| status_dict(py, s)).collect()
    }

    /// Writes a done job's output files into `out`; returns summary.json's text.
    fn fetch(&self, py: Python<'_>, job_id: String, out: PathBuf) -> PyResult<String> {
        let s = self.call(py, async move |c: &mut Client| c.fetch(&job_id, &out).await)?;
        Ok(s.summary_json)
    }

    /// Removes an operator set from the server's store (refused while a job uses it).
    fn delete_operators(&self, py: Python<'_>, operator_id: String) -> PyResult<()> {
        self.call(py, async move |c: &mut Client| c.delete_operators(&operator_id).await)
    }

    fn __repr__(&self) -> String {
        format!("Client({:?})", self.url)
    }
}
