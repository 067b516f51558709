//! The native part of the `bemdem` Python package (PyO3): cases, operator builds, runs,
//! results and the job-service client, on the same Rust code paths as the binaries. The
//! Python package `python/bemdem` wraps it (result classes, documentation, type stubs).

mod case;
mod client;
mod detached;
mod errors;
mod operators;
mod results;
mod run;

use pyo3::prelude::*;

/// The extension module `bemdem._native`.
#[pymodule]
fn _native(m: &Bound<'_, PyModule>) -> PyResult<()> {
    errors::register(m)?;
    m.add_class::<case::PyCase>()?;
    m.add_class::<operators::PyOperators>()?;
    m.add_class::<client::PyClient>()?;
    m.add_function(wrap_pyfunction!(run::run, m)?)?;
    m.add_function(wrap_pyfunction!(operators::build_operators, m)?)?;
    m.add_function(wrap_pyfunction!(results::read_results, m)?)?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
