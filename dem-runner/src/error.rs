//! The one error type of the runner crate.

/// Result alias of this crate.
pub type Result<T, E = Error> = std::result::Result<T, E>;

/// Everything that can go wrong in the runner.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// An error of the operator store or of the BEM numerics.
    #[error(transparent)]
    Assembler(#[from] bem_assembler::Error),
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
