//! The gRPC server (DESIGN §9): the Bemdem service, health and reflection, the bearer token.
//!
//! Wire types (`bemdem_proto::v1`) are converted to domain types here and only here; the one
//! mapping from the service's errors to `tonic::Status` is [`ServiceError`]'s `From` impl.

use crate::error::ServiceError;
use crate::executor::{Executor, OperatorSummary};
use crate::jobs::Jobs;
use crate::record::{JobRecord, JobState};
use crate::store::Store;
use bemdem_proto::v1 as pb;
use bemdem_proto::v1::bemdem_server::{Bemdem, BemdemServer};
use std::path::{Path, PathBuf};
use std::pin::Pin;
use std::sync::Arc;
use tokio_stream::Stream;
use tokio_stream::wrappers::ReceiverStream;
use tonic::{Request, Response, Status};

impl From<ServiceError> for Status {
    fn from(e: ServiceError) -> Self {
        let m = e.to_string();
        match e {
            ServiceError::Invalid(_) | ServiceError::MalformedId { .. } => Status::invalid_argument(m),
            ServiceError::UnknownJob(_) | ServiceError::UnknownOperators(_) => Status::not_found(m),
            ServiceError::QueueFull { .. } => Status::resource_exhausted(m),
            ServiceError::NotDone { .. } | ServiceError::InUse { .. } => Status::failed_precondition(m),
            ServiceError::Internal { .. } | ServiceError::Insecure { .. } => Status::internal(m),
        }
    }
}

impl From<JobState> for pb::JobState {
    fn from(s: JobState) -> Self {
        match s {
            JobState::Queued => Self::Queued,
            JobState::Running => Self::Running,
            JobState::Done => Self::Done,
            JobState::Failed => Self::Failed,
            JobState::Cancelled => Self::Cancelled,
        }
    }
}

impl From<&JobRecord> for pb::JobStatus {
    fn from(r: &JobRecord) -> Self {
        Self {
            job_id: r.id.clone(),
            state: pb::JobState::from(r.state) as i32,
            progress: if r.steps == 0 { 0.0 } else { r.step as f64 / r.steps as f64 },
            step: r.step,
            steps: r.steps,
            reason: r.reason.clone(),
            operator_id: r.operator_id.clone(),
            case_name: r.case_name.clone(),
            submitted_unix_ms: r.submitted_unix_ms,
            attempts: r.attempts,
        }
    }
}

impl From<OperatorSummary> for pb::OperatorSet {
    fn from(o: OperatorSummary) -> Self {
        Self {
            id: o.id,
            fingerprint: o.fingerprint,
            dt: o.dt,
            steps: o.steps as u32,
            cq_method: o.cq_method,
            young: o.young,
            poisson: o.poisson,
            density: o.density,
            thickness: o.thickness,
            kind: o.kind,
            geometry: o.geometry,
            case_name: o.case_name,
            size_bytes: o.size_bytes,
            created_unix_ms: o.created_unix_ms,
            last_used_unix_ms: o.last_used_unix_ms,
            in_use: o.in_use,
        }
    }
}

/// Server settings (`dem-runner serve`).
#[derive(Debug, Clone)]
pub struct ServeConfig {
    /// Store directory: operator files and job records.
    pub store: PathBuf,
    /// Workers running jobs at once (0: accept and queue only).
    pub workers: usize,
    /// Jobs that may wait in the queue.
    pub queue: usize,
    /// Bearer token every Bemdem call must carry, if any.
    pub token: Option<String>,
    /// Schema version of the operator files the executor reads (GetServerInfo).
    pub store_schema_version: u32,
    /// Serve a non-loopback address without a token (`--insecure`); refused otherwise.
    pub insecure: bool,
}

/// The service implementation.
pub struct BemdemService {
    store: Store,
    executor: Arc<dyn Executor>,
    jobs: Arc<Jobs>,
    store_schema_version: u32,
}

type Stream2<T> = Pin<Box<dyn Stream<Item = Result<T, Status>> + Send>>;

async fn blocking<T: Send + 'static>(
    f: impl FnOnce() -> Result<T, ServiceError> + Send + 'static,
) -> Result<T, Status> {
    tokio::task::spawn_blocking(f)
        .await
        .map_err(|e| Status::internal(format!("worker task failed: {e}")))?
        .map_err(Status::from)
}

/// Chunk size of GetResult's files.
const CHUNK: usize = 1 << 20;

/// The output files of a job, relative paths in a fixed order.
fn output_files(dir: &Path) -> Vec<PathBuf> {
    let mut out = vec![];
    let mut stack = vec![PathBuf::new()];
    while let Some(rel) = stack.pop() {
        let Ok(entries) = std::fs::read_dir(dir.join(&rel)) else { continue };
        let mut names: Vec<_> = entries.filter_map(|e| e.ok()).collect();
        names.sort_by_key(|e| e.file_name());
        for e in names {
            let p = rel.join(e.file_name());
            if e.file_type().map(|t| t.is_dir()).unwrap_or(false) {
                stack.push(p);
            } else {
                out.push(p);
            }
        }
    }
    out.sort();
    out
}

/// Streams one output file in chunks of [`CHUNK`] bytes, read as they are sent (a file is never
/// held whole in memory). Returns early, without an error, when the client has gone.
fn send_file(
    out: &Path,
    rel: &Path,
    send: &dyn Fn(Result<pb::ResultPart, Status>) -> bool,
) -> Result<(), Status> {
    use std::io::Read;
    let path = out.join(rel);
    let io = |e: std::io::Error| Status::internal(format!("{}: {e}", rel.display()));
    let mut file = std::fs::File::open(&path).map_err(io)?;
    let len = file.metadata().map_err(io)?.len();
    let name = rel.to_string_lossy().replace('\\', "/");
    let mut offset = 0u64;
    let mut buf = vec![0u8; CHUNK];
    loop {
        let want = CHUNK.min((len - offset) as usize);
        file.read_exact(&mut buf[..want]).map_err(io)?;
        let last = offset + want as u64 == len;
        let chunk = pb::FileChunk { path: name.clone(), offset, data: buf[..want].to_vec(), last };
        if !send(Ok(pb::ResultPart { part: Some(pb::result_part::Part::File(chunk)) })) || last {
            return Ok(());
        }
        offset += want as u64;
    }
}

#[tonic::async_trait]
impl Bemdem for BemdemService {
    async fn get_server_info(
        &self,
        _r: Request<pb::GetServerInfoRequest>,
    ) -> Result<Response<pb::ServerInfo>, Status> {
        Ok(Response::new(pb::ServerInfo {
            name: env!("CARGO_PKG_NAME").into(),
            version: env!("CARGO_PKG_VERSION").into(),
            store_schema_version: self.store_schema_version,
        }))
    }

    async fn list_operators(
        &self,
        _r: Request<pb::ListOperatorsRequest>,
    ) -> Result<Response<pb::ListOperatorsResponse>, Status> {
        let (store, executor) = (self.store.clone(), self.executor.clone());
        let list = blocking(move || Ok(store.list(executor.as_ref()))).await?;
        let busy = self.jobs.operators_in_use();
        let operators = list
            .into_iter()
            .map(|o| {
                let in_use = o.in_use || busy.contains(&o.id);
                pb::OperatorSet { in_use, ..pb::OperatorSet::from(o) }
            })
            .collect();
        Ok(Response::new(pb::ListOperatorsResponse { operators }))
    }

    async fn submit_job(
        &self,
        r: Request<pb::SubmitJobRequest>,
    ) -> Result<Response<pb::SubmitJobResponse>, Status> {
        let r = r.into_inner();
        let jobs = self.jobs.clone();
        let job_id = blocking(move || jobs.submit(&r.case_toml, &r.operator_id, &r.overrides)).await?;
        Ok(Response::new(pb::SubmitJobResponse { job_id }))
    }

    type WatchJobStream = Stream2<pb::JobStatus>;

    async fn watch_job(
        &self,
        r: Request<pb::WatchJobRequest>,
    ) -> Result<Response<Self::WatchJobStream>, Status> {
        let mut rx = self.jobs.watch(&r.into_inner().job_id)?;
        let (tx, out) = tokio::sync::mpsc::channel(16);
        tokio::spawn(async move {
            loop {
                let record = rx.borrow_and_update().clone();
                if tx.send(Ok(pb::JobStatus::from(&record))).await.is_err() || record.state.is_final() {
                    return;
                }
                if rx.changed().await.is_err() {
                    return;
                }
            }
        });
        Ok(Response::new(Box::pin(ReceiverStream::new(out))))
    }

    type GetResultStream = Stream2<pb::ResultPart>;

    async fn get_result(
        &self,
        r: Request<pb::GetResultRequest>,
    ) -> Result<Response<Self::GetResultStream>, Status> {
        let r = r.into_inner();
        let record = self.jobs.get(&r.job_id)?;
        if record.state != JobState::Done {
            return Err(
                ServiceError::NotDone { id: record.id, state: record.state, reason: record.reason }.into()
            );
        }
        let out = self.jobs.job_dir(&record.id).join("out");
        let (tx, rx) = tokio::sync::mpsc::channel(4);
        let executor = self.executor.clone();
        tokio::task::spawn_blocking(move || {
            let send = |m: Result<pb::ResultPart, Status>| tx.blocking_send(m).is_ok();
            let summary =
                executor.series(&out).map_err(|e| ServiceError::internal("results", e)).and_then(|s| {
                    let summary_json = std::fs::read_to_string(out.join("summary.json"))
                        .map_err(|e| ServiceError::internal("summary.json", e))?;
                    let probes =
                        s.probes.into_iter().map(|(name, values)| pb::ProbeSeries { name, values }).collect();
                    Ok(pb::RunSummary { times: s.times, probes, summary_json })
                });
            match summary {
                Ok(s) => {
                    if !send(Ok(pb::ResultPart { part: Some(pb::result_part::Part::Summary(s)) })) {
                        return;
                    }
                }
                Err(e) => {
                    send(Err(e.into()));
                    return;
                }
            }
            if !r.include_files {
                return;
            }
            for rel in output_files(&out) {
                if let Err(e) = send_file(&out, &rel, &send) {
                    send(Err(e));
                    return;
                }
            }
        });
        Ok(Response::new(Box::pin(ReceiverStream::new(rx))))
    }

    async fn delete_operators(
        &self,
        r: Request<pb::DeleteOperatorsRequest>,
    ) -> Result<Response<pb::DeleteOperatorsResponse>, Status> {
        let id = r.into_inner().operator_id;
        let path = self.store.path_of(&id)?;
        if self.jobs.operators_in_use().contains(&id) {
            return Err(ServiceError::InUse { id, reason: "a queued or running job uses it".into() }.into());
        }
        let executor = self.executor.clone();
        blocking(move || executor.remove(&path).map_err(|reason| ServiceError::InUse { id, reason })).await?;
        Ok(Response::new(pb::DeleteOperatorsResponse {}))
    }

    async fn cancel_job(&self, r: Request<pb::CancelJobRequest>) -> Result<Response<pb::JobStatus>, Status> {
        let record = self.jobs.cancel(&r.into_inner().job_id)?;
        Ok(Response::new(pb::JobStatus::from(&record)))
    }

    async fn list_jobs(
        &self,
        _r: Request<pb::ListJobsRequest>,
    ) -> Result<Response<pb::ListJobsResponse>, Status> {
        let jobs = self.jobs.list().iter().map(pb::JobStatus::from).collect();
        Ok(Response::new(pb::ListJobsResponse { jobs }))
    }
}

/// Checks the bearer token of every call, in constant time over the token's length.
#[derive(Clone)]
struct TokenCheck(Option<Arc<str>>);

impl tonic::service::Interceptor for TokenCheck {
    fn call(&mut self, r: Request<()>) -> Result<Request<()>, Status> {
        let Some(token) = &self.0 else { return Ok(r) };
        let given = r.metadata().get("authorization").and_then(|v| v.to_str().ok()).unwrap_or("");
        let expected = format!("Bearer {token}");
        let same = given.len() == expected.len()
            && given.bytes().zip(expected.bytes()).fold(0u8, |acc, (a, b)| acc | (a ^ b)) == 0;
        if same { Ok(r) } else { Err(Status::unauthenticated("missing or wrong bearer token")) }
    }
}

/// Serves the job service, health and reflection on `listener` until `shutdown` resolves;
/// starts `config.workers` workers, which run jobs through `executor`. Jobs that were queued or running when the server last
/// stopped are queued again first.
pub async fn serve(
    config: ServeConfig,
    executor: Arc<dyn Executor>,
    listener: tokio::net::TcpListener,
    shutdown: impl std::future::Future<Output = ()> + Send + 'static,
) -> Result<(), ServiceError> {
    let addr = listener.local_addr().map_err(|e| ServiceError::internal("local address", e))?;
    if config.token.is_none() && !addr.ip().is_loopback() && !config.insecure {
        return Err(ServiceError::Insecure { addr: addr.to_string() });
    }
    let store = Store::new(&config.store);
    let jobs = Jobs::open(store.clone(), executor.clone(), config.queue)?;
    let mut workers = vec![];
    for _ in 0..config.workers {
        workers.push(tokio::spawn(jobs.clone().work()));
    }
    let service = BemdemService { store, executor, jobs, store_schema_version: config.store_schema_version };
    let (health_reporter, health) = tonic_health::server::health_reporter();
    health_reporter.set_serving::<BemdemServer<BemdemService>>().await;
    let reflection = tonic_reflection::server::Builder::configure()
        .register_encoded_file_descriptor_set(bemdem_proto::FILE_DESCRIPTOR_SET)
        .register_encoded_file_descriptor_set(tonic_health::pb::FILE_DESCRIPTOR_SET)
        .build_v1()
        .map_err(|e| ServiceError::internal("reflection", e))?;
    // v1alpha too: Python's stock reflection client (grpcio-reflection) asks for it.
    let reflection_alpha = tonic_reflection::server::Builder::configure()
        .register_encoded_file_descriptor_set(bemdem_proto::FILE_DESCRIPTOR_SET)
        .register_encoded_file_descriptor_set(tonic_health::pb::FILE_DESCRIPTOR_SET)
        .build_v1alpha()
        .map_err(|e| ServiceError::internal("reflection", e))?;
    let guarded = tonic::service::interceptor::InterceptedService::new(
        BemdemServer::new(service),
        TokenCheck(config.token.map(Arc::from)),
    );
    let result = tonic::transport::Server::builder()
        .add_service(health)
        .add_service(reflection)
        .add_service(reflection_alpha)
        .add_service(guarded)
        .serve_with_incoming_shutdown(tokio_stream::wrappers::TcpListenerStream::new(listener), shutdown)
        .await
        .map_err(|e| ServiceError::internal("transport", e));
    for w in workers {
        w.abort();
    }
    result
}

/// Resolves on SIGINT or SIGTERM.
pub async fn shutdown_signal() {
    let ctrl_c = tokio::signal::ctrl_c();
    #[cfg(unix)]
    {
        let mut term = match tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate()) {
            Ok(s) => s,
            Err(_) => {
                let _ = ctrl_c.await;
                return;
            }
        };
        tokio::select! {
            _ = ctrl_c => {}
            _ = term.recv() => {}
        }
    }
    #[cfg(not(unix))]
    {
        let _ = ctrl_c.await;
    }
}

/// For command-line programs: binds `listen`, tells `on_listening` the address (port 0 picks
/// one), and serves on a runtime of its own until SIGINT or SIGTERM.
pub fn serve_until_signalled(
    config: ServeConfig,
    executor: Arc<dyn Executor>,
    listen: &str,
    on_listening: impl FnOnce(std::net::SocketAddr),
) -> Result<(), ServiceError> {
    let rt = tokio::runtime::Runtime::new().map_err(|e| ServiceError::internal("starting the runtime", e))?;
    rt.block_on(async {
        let listener = tokio::net::TcpListener::bind(listen)
            .await
            .map_err(|e| ServiceError::internal(format!("listening on {listen}"), e))?;
        let addr = listener.local_addr().map_err(|e| ServiceError::internal("local address", e))?;
        on_listening(addr);
        serve(config, executor, listener, shutdown_signal()).await
    })
}
