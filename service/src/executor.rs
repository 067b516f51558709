//! The seam between the service and the physics: what the runner must provide for the
//! service to check, run and list cases. The service calls it from blocking tasks only.

use std::path::Path;
use std::sync::Arc;

/// What the job record keeps about an accepted case.
#[derive(Debug, Clone, PartialEq)]
pub struct JobSpec {
    /// The case's model name.
    pub case_name: String,
    /// Steps the run will take.
    pub steps: u64,
}

/// Why a case was not accepted.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CheckError {
    /// A bad case or override, or a case the operator set was not built for (the field named).
    #[error("{0}")]
    Invalid(String),
    /// The operator file could not be read.
    #[error("{0}")]
    Unreadable(String),
}

/// How a run ended without results.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RunFailure {
    /// Its progress hook said to stop.
    #[error("cancelled")]
    Cancelled,
    /// It failed; the error chain on one line.
    #[error("{0}")]
    Failed(String),
}

/// What the service tells a running job and asks it.
pub trait JobProgress: Send + Sync {
    /// Called every few steps with the steps done and the steps in all.
    fn progress(&self, step: usize, steps: usize);
    /// Whether the job should stop now.
    fn cancelled(&self) -> bool;
}

/// One operator file of the store, as ListOperators tells it.
#[derive(Debug, Clone, PartialEq)]
pub struct OperatorSummary {
    /// Store id (file stem); filled in by the store.
    pub id: String,
    /// Fingerprint of what the operators depend on.
    pub fingerprint: String,
    /// Δt, s.
    pub dt: f64,
    /// N, steps.
    pub steps: usize,
    /// CQ method name (bdf1, bdf2).
    pub cq_method: String,
    /// Young's modulus, Pa.
    pub young: f64,
    /// Poisson's ratio.
    pub poisson: f64,
    /// Density, kg/m^3.
    pub density: f64,
    /// Thickness, m.
    pub thickness: f64,
    /// "bem" or "coupled".
    pub kind: String,
    /// Geometry in words.
    pub geometry: String,
    /// The model name of the case it was built from.
    pub case_name: String,
    /// File size, bytes; filled in by the store.
    pub size_bytes: u64,
    /// Written, ms since the Unix epoch.
    pub created_unix_ms: i64,
    /// Last opened by a run, ms since the Unix epoch.
    pub last_used_unix_ms: i64,
    /// Open in a run now (the service adds its queued and running jobs).
    pub in_use: bool,
}

/// The physics behind the service.
pub trait Executor: Send + Sync + 'static {
    /// Checks a case (TOML text plus `key=value` overrides) against the operator file at
    /// `operators`. It may generate a packing: it is called from a blocking task.
    fn check(&self, case_toml: &str, overrides: &[String], operators: &Path) -> Result<JobSpec, CheckError>;

    /// Runs an accepted case against `operators` and writes its outputs into the directory
    /// `out` (created by the call), reporting to `progress`.
    fn run(
        &self,
        case_toml: &str,
        overrides: &[String],
        operators: &Path,
        out: &Path,
        progress: Arc<dyn JobProgress>,
    ) -> Result<(), RunFailure>;

    /// Describes the operator file at `path` (the store fills in id and size).
    fn describe(&self, path: &Path) -> Result<OperatorSummary, String>;

    /// Removes the operator file at `path`; refused (with the reason) while a run has it open.
    fn remove(&self, path: &Path) -> Result<(), String>;

    /// The probe series of a finished run whose outputs are in `out`, read from the run's own
    /// data (not parsed back from its CSV).
    fn series(&self, out: &Path) -> Result<RunSeries, String>;
}

/// The probe histories of a run, as GetResult sends them.
#[derive(Debug, Clone, PartialEq)]
pub struct RunSeries {
    /// Times t_n, s.
    pub times: Vec<f64>,
    /// `(column, values)` in the run's column order.
    pub probes: Vec<(String, Vec<f64>)>,
}
