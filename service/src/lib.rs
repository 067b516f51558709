//! The gRPC job service of bemdem (DESIGN §9): cases submitted against the operator sets of a
//! store directory, queued, run by a fixed set of workers, watched and fetched.
//!
//! The service knows jobs, files and the wire; it does not know the physics. What a job *is*
//! (checking a case against an operator file, running it, describing an operator file) comes
//! from an [`Executor`] that the runner supplies, so tokio and tonic live in this crate only.
//! Wire types (`bemdem_proto::v1`) are converted to domain types in [`server`] and only there.

pub mod client;
pub mod error;
pub mod executor;
pub mod jobs;
pub mod record;
pub mod server;
pub mod store;

pub use client::{Client, ClientError};
pub use error::ServiceError;
pub use executor::{CheckError, Executor, JobProgress, JobSpec, OperatorSummary, RunFailure, RunSeries};
pub use record::{JobRecord, JobState};
pub use server::{ServeConfig, serve, serve_until_signalled, shutdown_signal};
