//! The client of the job service (`dem-runner submit`, `jobs`, `operators`).

use bemdem_proto::v1 as pb;
use bemdem_proto::v1::bemdem_client::BemdemClient;
use std::path::{Path, PathBuf};
use tonic::Request;
use tonic::metadata::MetadataValue;
use tonic::transport::Channel;

/// A connected client that adds the bearer token to every call. Clones share the connection.
#[derive(Clone)]
pub struct Client {
    inner: BemdemClient<Channel>,
    token: Option<String>,
}

/// What can go wrong in a client call.
#[derive(Debug, thiserror::Error)]
pub enum ClientError {
    /// No connection to the server.
    #[error("connecting to {url}: {source}")]
    Connect {
        /// The server's URL.
        url: String,
        /// The transport's error.
        #[source]
        source: tonic::transport::Error,
    },
    /// The server answered with an error status.
    #[error("{:?}: {}", .0.code(), .0.message())]
    Status(#[from] tonic::Status),
    /// A local file could not be read or written.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The OS error.
        #[source]
        source: std::io::Error,
    },
    /// The token file is empty.
    #[error("{}: the token file is empty", .0.display())]
    EmptyToken(PathBuf),
    /// The token cannot be sent as header text.
    #[error("the token is not valid header text")]
    BadToken,
    /// The server's answer broke the protocol (a bad file path, a missing summary).
    #[error("{0}")]
    Protocol(String),
}

impl ClientError {
    /// The status code, for an error the server answered.
    pub fn code(&self) -> Option<tonic::Code> {
        match self {
            Self::Status(s) => Some(s.code()),
            _ => None,
        }
    }
}

/// Result alias of the client.
pub type Result<T> = std::result::Result<T, ClientError>;

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> ClientError + '_ {
    move |source| ClientError::Io { path: path.to_path_buf(), source }
}

/// Reads a token file (one line; surrounding white space ignored).
pub fn read_token(path: &Path) -> Result<String> {
    let t = std::fs::read_to_string(path).map_err(io(path))?;
    let t = t.trim().to_owned();
    if t.is_empty() {
        return Err(ClientError::EmptyToken(path.to_path_buf()));
    }
    Ok(t)
}

/// The lower-case state name used by `jobs list`.
pub fn state_name(state: i32) -> &'static str {
    match pb::JobState::try_from(state).unwrap_or(pb::JobState::Unspecified) {
        pb::JobState::Queued => "queued",
        pb::JobState::Running => "running",
        pb::JobState::Done => "done",
        pb::JobState::Failed => "failed",
        pb::JobState::Cancelled => "cancelled",
        pb::JobState::Unspecified => "unknown",
    }
}

/// One line per job: id, state, progress, and the reason where there is one.
pub fn job_line(j: &pb::JobStatus) -> String {
    let mut s = format!("{} {} {:.0}%", j.job_id, state_name(j.state), 100.0 * j.progress);
    if !j.reason.is_empty() {
        s.push(' ');
        s.push_str(&j.reason);
    }
    s
}

impl Client {
    /// Connects to `url` (e.g. http://127.0.0.1:50051, or 127.0.0.1:50051).
    pub async fn connect(url: &str, token: Option<String>) -> Result<Self> {
        // A bare host:port means plain HTTP/2, as the server listens by default.
        let full = if url.contains("://") { url.to_owned() } else { format!("http://{url}") };
        let inner = BemdemClient::connect(full)
            .await
            .map_err(|source| ClientError::Connect { url: url.to_owned(), source })?;
        Ok(Self { inner: inner.max_decoding_message_size(64 << 20), token })
    }

    fn request<T>(&self, msg: T) -> Result<Request<T>> {
        let mut r = Request::new(msg);
        if let Some(t) = &self.token {
            let v: MetadataValue<_> = format!("Bearer {t}").parse().map_err(|_| ClientError::BadToken)?;
            r.metadata_mut().insert("authorization", v);
        }
        Ok(r)
    }

    /// The store's operator sets.
    pub async fn operators(&mut self) -> Result<Vec<pb::OperatorSet>> {
        let r = self.request(pb::ListOperatorsRequest {})?;
        Ok(self.inner.list_operators(r).await?.into_inner().operators)
    }

    /// Submits a case; returns the job id.
    pub async fn submit(
        &mut self,
        case_toml: String,
        operator_id: String,
        overrides: Vec<String>,
    ) -> Result<String> {
        let r = self.request(pb::SubmitJobRequest { case_toml, operator_id, overrides })?;
        Ok(self.inner.submit_job(r).await?.into_inner().job_id)
    }

    /// Follows a job to its end, calling `each` with every status; returns the last.
    pub async fn watch(
        &mut self,
        job_id: &str,
        mut each: impl FnMut(&pb::JobStatus),
    ) -> Result<pb::JobStatus> {
        let r = self.request(pb::WatchJobRequest { job_id: job_id.to_owned() })?;
        let mut stream = self.inner.watch_job(r).await?.into_inner();
        let mut last = None;
        while let Some(s) = stream.message().await? {
            each(&s);
            last = Some(s);
        }
        last.ok_or_else(|| ClientError::Protocol("the server closed the watch without a status".into()))
    }

    /// Writes a done job's output files into `out` (each through a temporary name) and
    /// returns the run summary.
    pub async fn fetch(&mut self, job_id: &str, out: &Path) -> Result<pb::RunSummary> {
        let r = self.request(pb::GetResultRequest { job_id: job_id.to_owned(), include_files: true })?;
        let mut stream = self.inner.get_result(r).await?.into_inner();
        let mut summary = None;
        let mut current: Option<(String, Vec<u8>)> = None;
        while let Some(part) = stream.message().await? {
            match part.part {
                Some(pb::result_part::Part::Summary(s)) => summary = Some(s),
                Some(pb::result_part::Part::File(c)) => {
                    // The server's paths are relative and plain; refuse anything else.
                    if c.path.split('/').any(|p| p.is_empty() || p == ".." || p == ".")
                        || c.path.starts_with('/')
                    {
                        return Err(ClientError::Protocol(format!(
                            "the server sent a file path that is not plain: {}",
                            c.path
                        )));
                    }
                    let buf = match &mut current {
                        Some((p, b)) if *p == c.path => b,
                        _ => {
                            current = Some((c.path.clone(), Vec::new()));
                            &mut current.as_mut().expect("just set").1
                        }
                    };
                    if buf.len() as u64 != c.offset {
                        return Err(ClientError::Protocol(format!(
                            "{}: chunk at {} after {} bytes",
                            c.path,
                            c.offset,
                            buf.len()
                        )));
                    }
                    buf.extend_from_slice(&c.data);
                    if c.last {
                        let (p, b) = current.take().expect("a file in progress");
                        let path = out.join(&p);
                        if let Some(dir) = path.parent() {
                            std::fs::create_dir_all(dir).map_err(io(dir))?;
                        }
                        let tmp = path.with_extension("part");
                        std::fs::write(&tmp, &b)
                            .and_then(|_| std::fs::rename(&tmp, &path))
                            .map_err(io(&path))?;
                    }
                }
                None => {}
            }
        }
        summary.ok_or_else(|| ClientError::Protocol("the server sent no summary".into()))
    }

    /// A job's status.
    pub async fn show(&mut self, job_id: &str) -> Result<pb::JobStatus> {
        // WatchJob's first message is the current status.
        let r = self.request(pb::WatchJobRequest { job_id: job_id.to_owned() })?;
        let mut stream = self.inner.watch_job(r).await?.into_inner();
        stream.message().await?.ok_or_else(|| ClientError::Protocol("no status".into()))
    }

    /// Cancels a job.
    pub async fn cancel(&mut self, job_id: &str) -> Result<pb::JobStatus> {
        let r = self.request(pb::CancelJobRequest { job_id: job_id.to_owned() })?;
        Ok(self.inner.cancel_job(r).await?.into_inner())
    }

    /// Removes an operator set from the server's store (refused while in use).
    pub async fn delete_operators(&mut self, operator_id: &str) -> Result<()> {
        let req = self.request(pb::DeleteOperatorsRequest { operator_id: operator_id.to_owned() })?;
        self.inner.delete_operators(req).await?;
        Ok(())
    }

    /// Every job.
    pub async fn list(&mut self) -> Result<Vec<pb::JobStatus>> {
        let r = self.request(pb::ListJobsRequest {})?;
        Ok(self.inner.list_jobs(r).await?.into_inner().jobs)
    }
}

/// For command-line programs: connects to `url` and runs `f` on a runtime of its own.
pub fn call<T>(url: &str, token: Option<String>, f: impl AsyncFnOnce(&mut Client) -> Result<T>) -> Result<T> {
    let rt = tokio::runtime::Runtime::new()
        .map_err(|source| ClientError::Io { path: PathBuf::from("(tokio runtime)"), source })?;
    rt.block_on(async {
        let mut c = Client::connect(url, token).await?;
        f(&mut c).await
    })
}
