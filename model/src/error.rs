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
    /// Work given up because its caller asked (a cancelled job).
    #[error("stopped before it finished")]
    Stopped,
    /// A size the case implies is above a limit (`limits`).
    #[error("{key}: {what} would be about {estimate}, above the limit of {limit} ({hint})")]
    TooLarge {
        /// The case key that sets the size.
        key: &'static str,
        /// Which size.
        what: &'static str,
        /// The estimate, with its unit.
        estimate: String,
        /// The limit, with its unit.
        limit: String,
        /// What to change.
        hint: &'static str,
    },
}

impl Error {
    /// Shorthand for [`Error::Invalid`].
    pub fn invalid(key: impl Into<String>, problem: impl Into<String>) -> Self {
        Self::Invalid { key: key.into(), problem: problem.into() }
    }
}
