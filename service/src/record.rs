//! What the service keeps about a job (`job.json`): its state and progress.

use serde::{Deserialize, Serialize};

/// Where a job is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum JobState {
    /// Waiting for a worker.
    Queued,
    /// Being run.
    Running,
    /// Finished with results.
    Done,
    /// Stopped with an error.
    Failed,
    /// Cancelled by a client.
    Cancelled,
}

impl JobState {
    /// Whether the job will not change any more.
    pub fn is_final(self) -> bool {
        matches!(self, Self::Done | Self::Failed | Self::Cancelled)
    }
}

/// What is kept about a job (`job.json`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct JobRecord {
    /// Job id.
    pub id: String,
    /// Operator set id.
    pub operator_id: String,
    /// Overrides applied to the case.
    pub overrides: Vec<String>,
    /// The case's model name.
    pub case_name: String,
    /// State.
    pub state: JobState,
    /// Why it failed or was cancelled.
    pub reason: String,
    /// Steps done.
    pub step: u64,
    /// Steps in all.
    pub steps: u64,
    /// Accepted at, ms since the Unix epoch.
    pub submitted_unix_ms: i64,
    /// Times a worker started it.
    pub attempts: u32,
}
