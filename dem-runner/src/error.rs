//! The one error type of the runner crate.

/// Result alias of this crate.
pub type Result<T, E = Error> = std::result::Result<T, E>;

/// Everything that can go wrong in the runner.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// An error of the operator store or of the BEM numerics.
    #[error(transparent)]
    Assembler(#[from] bem_assembler::Error),
    /// A case-file value that the runner cannot use, with its key.
    #[error("{key}: {problem}")]
    Case {
        /// Dotted case key.
        key: String,
        /// What is wrong.
        problem: String,
    },
    /// A case the DEM engine cannot model.
    #[error(transparent)]
    Dem(#[from] bemdem_dem::Error),
    /// An invalid case value found by the model crate.
    #[error(transparent)]
    Model(#[from] bemdem_model::Error),
    /// A time step above the explicit stability limit.
    #[error(
        "time.dt = {dt:e} s exceeds the critical time step {dt_cr:e} s (ratio {ratio:.3}); lower dt or pass --allow-unstable"
    )]
    Unstable {
        /// Requested step.
        dt: f64,
        /// Critical step, eq. (13).
        dt_cr: f64,
        /// dt / dt_cr.
        ratio: f64,
    },
    /// Positions or velocities stopped being finite.
    #[error(
        "the run diverged at step {step} (particle {particle} is no longer finite; Δt / Δt_cr = {dt_ratio:.3}): {hint}"
    )]
    Diverged {
        /// Step at which it was found.
        step: usize,
        /// A particle that diverged.
        particle: usize,
        /// Δt / Δt_cr of eq. (13).
        dt_ratio: f64,
        /// What to change.
        hint: &'static str,
    },
    /// A probe value that is not finite: nothing is written.
    #[error(
        "probe {column} is {value} at step {step}: the run diverged or its operators are damaged (bem-assembler verify checks a file); nothing was written"
    )]
    NonFinite {
        /// The probe column.
        column: String,
        /// The step (row of probes.csv).
        step: usize,
        /// The value.
        value: f64,
    },
    /// The run was stopped by its monitor (a cancelled job).
    #[error("cancelled")]
    Cancelled,
    /// A picture that could not be drawn.
    #[error("drawing {what}: {problem}")]
    Plot {
        /// Which picture.
        what: String,
        /// What the plotting library reported.
        problem: String,
    },
    /// An I/O error on a named file or directory.
    #[error("{path}: {what}: {source}")]
    Io {
        /// The file or directory.
        path: std::path::PathBuf,
        /// What was being done.
        what: String,
        /// The OS error.
        #[source]
        source: std::io::Error,
    },
}

impl Error {
    /// Shorthand for [`Error::Case`].
    pub fn case(key: impl Into<String>, problem: impl Into<String>) -> Self {
        Self::Case { key: key.into(), problem: problem.into() }
    }
}
