//! The one error type of the assembler crate.

use std::path::PathBuf;

/// Result alias of this crate.
pub type Result<T, E = Error> = std::result::Result<T, E>;

/// Everything that can go wrong in the assembler, with the data needed to say what and where.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// An HDF5 call failed on a file.
    #[error("{path}: {what}: {source}")]
    Hdf5 {
        /// The HDF5 file.
        path: PathBuf,
        /// What was being done, e.g. "reading dataset /cq/G".
        what: String,
        /// The library's error.
        #[source]
        source: hdf5::Error,
    },
    /// An operating-system I/O call failed on a file.
    #[error("{path}: {what}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// What was being done.
        what: String,
        /// The OS error.
        #[source]
        source: std::io::Error,
    },
    /// A dataset exists but cannot be memory-mapped or read as the store expects.
    #[error("{path}: dataset {dataset}: {problem}")]
    Dataset {
        /// The HDF5 file.
        path: PathBuf,
        /// Full name of the dataset inside the file.
        dataset: String,
        /// What is wrong with it.
        problem: String,
    },
    /// A matrix that must be invertible is not (numerically).
    #[error("singular matrix: pivot {index} is {pivot:e} (largest pivot {largest:e})")]
    Singular {
        /// Index of the first pivot found too small.
        index: usize,
        /// Its modulus.
        pivot: f64,
        /// The largest pivot modulus.
        largest: f64,
    },
    /// Arrays of the wrong shape were passed to a numerical routine.
    #[error("{what}: expected {expected}")]
    Shape {
        /// The routine or object.
        what: &'static str,
        /// What was expected, and what came.
        expected: String,
    },
    /// A kernel could not be evaluated (Bessel function failure).
    #[error("kernel evaluation failed: {what}")]
    Kernel {
        /// What and where.
        what: String,
    },
    /// A boundary mesh that the BEM cannot use.
    #[error("boundary mesh: {problem}")]
    Mesh {
        /// What is wrong.
        problem: String,
    },
    /// A case value the assembler cannot use, with its key.
    #[error("{key}: {problem}")]
    Case {
        /// Dotted case key.
        key: String,
        /// What is wrong.
        problem: String,
    },
    /// An invalid case found by the model crate.
    #[error(transparent)]
    Model(#[from] bemdem_model::Error),
    /// An operator file built for another case.
    #[error("{path}: operators were built for another {field}: file has {file}, the case {case}")]
    Mismatch {
        /// The operator file.
        path: PathBuf,
        /// The case field that differs.
        field: String,
        /// Value in the file.
        file: String,
        /// Value of the case.
        case: String,
    },
}
