//! The package's exceptions and the one mapping from the library errors to them. Every error
//! of the Rust code reaches Python as one of these, with the message chain; none is a panic.

use pyo3::exceptions::{PyException, PyKeyboardInterrupt};
use pyo3::prelude::*;
use std::path::Path;

pyo3::create_exception!(bemdem, BemdemError, PyException, "Base class of every bemdem error.");
pyo3::create_exception!(
    bemdem,
    CaseError,
    BemdemError,
    "A case that cannot be read or used. Attributes: file (str or None), key (dotted case key), problem."
);
pyo3::create_exception!(
    bemdem,
    OperatorError,
    BemdemError,
    "An operator file that cannot be built, read or used for a case (damaged, of another case or method)."
);
pyo3::create_exception!(
    bemdem,
    RunError,
    BemdemError,
    "A run that failed: unstable time step, divergence, non-finite probes, output that could not be written."
);
pyo3::create_exception!(
    bemdem,
    ServiceError,
    BemdemError,
    "A job-service call that failed. Attribute: code (the gRPC status name, or None when there was no answer)."
);

/// The message chain of an error: `outer: cause: cause`.
pub(crate) fn chain(e: &dyn std::error::Error) -> String {
    bem_assembler::cli::error_chain(e)
}

/// A [`CaseError`] with its attributes.
pub(crate) fn case_error(file: Option<&Path>, key: &str, problem: &str) -> PyErr {
    let msg = match file {
        Some(f) => format!("{}: {key}: {problem}", f.display()),
        None => format!("{key}: {problem}"),
    };
    let err = CaseError::new_err(msg);
    Python::attach(|py| {
        let v = err.value(py);
        let file = file.map(|f| f.display().to_string());
        // Setting attributes on a fresh exception object cannot fail in practice.
        let _ = v.setattr("file", file);
        let _ = v.setattr("key", key);
        let _ = v.setattr("problem", problem);
    });
    err
}

/// An invalid case value of the model crate.
pub(crate) fn from_model(e: &bemdem_model::Error, file: Option<&Path>) -> PyErr {
    use bemdem_model::Error as E;
    match e {
        E::Invalid { key, problem } => case_error(file, key, problem),
        E::TooLarge { key, .. } => case_error(file, key, &e.to_string()),
        E::Stopped => PyKeyboardInterrupt::new_err("stopped"),
    }
}

/// An error of the assembler or of the operator store.
pub(crate) fn from_assembler(e: &bem_assembler::Error, file: Option<&Path>) -> PyErr {
    use bem_assembler::Error as E;
    match e {
        E::Case { key, problem } => case_error(file, key, problem),
        E::Model(m) => from_model(m, file),
        _ => OperatorError::new_err(chain(e)),
    }
}

/// An error of a run; `file` is the case file, when the case came from one.
pub(crate) fn from_runner(e: &dem_runner::Error, file: Option<&Path>) -> PyErr {
    use dem_runner::Error as E;
    match e {
        E::Case { key, problem } => case_error(file, key, problem),
        E::Model(m) => from_model(m, file),
        E::Assembler(a) => from_assembler(a, file),
        E::Cancelled => PyKeyboardInterrupt::new_err("the run was stopped"),
        _ => RunError::new_err(chain(e)),
    }
}

/// An error of a job-service call.
pub(crate) fn from_client(e: &bemdem_service::client::ClientError) -> PyErr {
    let err = ServiceError::new_err(chain(e));
    let code = e.code().map(|c| format!("{c:?}"));
    Python::attach(|py| {
        let _ = err.value(py).setattr("code", code);
    });
    err
}

/// Registers the exceptions on the module.
pub(crate) fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = m.py();
    m.add("BemdemError", py.get_type::<BemdemError>())?;
    m.add("CaseError", py.get_type::<CaseError>())?;
    m.add("OperatorError", py.get_type::<OperatorError>())?;
    m.add("RunError", py.get_type::<RunError>())?;
    m.add("ServiceError", py.get_type::<ServiceError>())?;
    Ok(())
}
