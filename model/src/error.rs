//! The one error type of the model crate.

/// Result alias of this crate.
pub type Result<T, E = Error> = std::result::Result<T, E>;

/// Invalid case data, with the key at fault.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// A value is present but not acceptable.
    #[error("{key}: {problem}")]
    Invalid {
        /// Dotted case key, e.g. `load.points`.
        key: String,
        /// What is wrong, with the value.
        problem: String,
    },
}

impl Error {
    /// Shorthand for [`Error::Invalid`].
    pub fn invalid(key: impl Into<String>, problem: impl Into<String>) -> Self {
        Self::Invalid { key: key.into(), problem: problem.into() }
    }
}
