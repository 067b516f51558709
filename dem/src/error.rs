//! The one error type of the DEM engine: a case that cannot make a DEM model.

/// Result alias of this crate.
pub type Result<T, E = Error> = std::result::Result<T, E>;

/// What can stop a DEM model from being built.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// A case-file value the DEM cannot use, with its dotted key.
    #[error("{key}: {problem}")]
    Case {
        /// Dotted case key.
        key: String,
        /// What is wrong.
        problem: String,
    },
    /// An invalid case value found by the model crate.
    #[error(transparent)]
    Model(#[from] bemdem_model::Error),
}

impl Error {
    /// Shorthand for [`Error::Case`].
    pub fn case(key: impl Into<String>, problem: impl Into<String>) -> Self {
        Self::Case { key: key.into(), problem: problem.into() }
    }
}
