//! The one error type of the service's requests; its mapping to `tonic::Status` is in
//! [`crate::server`].

use crate::record::JobState;

/// What can go wrong in a request.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ServiceError {
    /// A bad case or override, or a case the operator set was not built for (the executor's
    /// message names the key or field).
    #[error("{0}")]
    Invalid(String),
    /// A job or operator id that is not 16 lowercase hex digits.
    #[error("{what} \"{}\" is not 16 lowercase hex digits", id.escape_debug())]
    MalformedId {
        /// "job id" or "operator id".
        what: &'static str,
        /// The id as given.
        id: String,
    },
    /// No job of this id.
    #[error("no job \"{0}\"")]
    UnknownJob(String),
    /// No operator set of this id in the store.
    #[error("no operator set \"{0}\" in the store")]
    UnknownOperators(String),
    /// The queue is full.
    #[error("the queue holds {capacity} jobs already")]
    QueueFull {
        /// Its capacity.
        capacity: usize,
    },
    /// A result asked for a job that is not done.
    #[error("job {id} is {state:?}, not done{}", if reason.is_empty() { String::new() } else { format!(": {reason}") })]
    NotDone {
        /// The job.
        id: String,
        /// Its state.
        state: JobState,
        /// Why it failed or was cancelled.
        reason: String,
    },
    /// An operator set that cannot be removed now.
    #[error("operator set {id} is in use: {reason}")]
    InUse {
        /// The set.
        id: String,
        /// Why.
        reason: String,
    },
    /// A non-loopback address without a token and without `--insecure`.
    #[error(
        "refusing to serve {addr} without a token: any host that reaches it could run jobs; give --token-file, listen on 127.0.0.1, or pass --insecure"
    )]
    Insecure {
        /// The address.
        addr: String,
    },
    /// The server's own failure (disk, corrupt store, transport).
    #[error("{context}: {message}")]
    Internal {
        /// What was being done, or on which file.
        context: String,
        /// The underlying error.
        message: String,
    },
}

impl ServiceError {
    /// Shorthand for [`ServiceError::Internal`].
    pub fn internal(context: impl std::fmt::Display, message: impl std::fmt::Display) -> Self {
        Self::Internal { context: context.to_string(), message: message.to_string() }
    }
}
