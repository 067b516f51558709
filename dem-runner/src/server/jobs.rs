//! Jobs of the service: records kept on disk under `STORE/jobs/ID/` (`job.json`, the case
//! `case.toml`, the outputs in `out/`), a bounded queue and a fixed set of workers that run
//! each job with the same library call as `dem-runner run`.
//!
//! Every state change is written to `job.json` (to a temporary name, then renamed) before it
//! is reported, so after a crash or SIGKILL the records say what was accepted: on start-up,
//! jobs that were queued or running are queued again (their `attempts` count says so), and
//! finished jobs keep their results.

use super::ServiceError;
use super::store::{Store, check_id};
use crate::output::write_outputs;
use crate::run::{Monitor, RunMonitor, RunOptions, run_case};
use bemdem_model::case::Case;
use serde::{Deserialize, Serialize};
use std::collections::{BTreeMap, VecDeque};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use tokio::sync::{Notify, watch};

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

struct Entry {
    record: watch::Sender<JobRecord>,
    cancel: Arc<AtomicBool>,
}

/// The service's jobs.
pub struct Jobs {
    store: Store,
    dir: PathBuf,
    table: Mutex<BTreeMap<String, Entry>>,
    queue: Mutex<VecDeque<String>>,
    ready: Notify,
    capacity: usize,
    seq: AtomicU64,
}

fn now_ms() -> i64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_millis() as i64)
        .unwrap_or(0)
}

fn write_atomic(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    let tmp = path.with_extension("tmp");
    std::fs::write(&tmp, bytes)?;
    std::fs::rename(&tmp, path)
}

impl Jobs {
    /// The jobs of `store`, with a queue of `capacity`: records found on disk are loaded, and
    /// those that had not finished are queued again.
    pub fn open(store: Store, capacity: usize) -> Result<Arc<Self>, ServiceError> {
        let dir = store.dir().join("jobs");
        std::fs::create_dir_all(&dir)
            .map_err(|e| ServiceError::Internal(format!("{}: {e}", dir.display())))?;
        let jobs = Arc::new(Self {
            store,
            dir,
            table: Mutex::new(BTreeMap::new()),
            queue: Mutex::new(VecDeque::new()),
            ready: Notify::new(),
            capacity,
            seq: AtomicU64::new(0),
        });
        let mut found: Vec<JobRecord> = vec![];
        if let Ok(entries) = std::fs::read_dir(&jobs.dir) {
            for e in entries.filter_map(|e| e.ok()) {
                let path = e.path().join("job.json");
                match std::fs::read(&path).map(|b| serde_json::from_slice::<JobRecord>(&b)) {
                    Ok(Ok(r)) if super::store::valid_id(&r.id) => found.push(r),
                    Ok(_) => eprintln!("jobs: {} is not a job record; left alone", path.display()),
                    Err(_) => {} // a directory without a record: a submit that did not complete
                }
            }
        }
        found.sort_by(|a, b| a.id.cmp(&b.id));
        for mut r in found {
            if !r.state.is_final() {
                r.state = JobState::Queued;
                r.step = 0;
                jobs.persist(&r)?;
                jobs.queue.lock().expect("queue lock").push_back(r.id.clone());
            }
            let (tx, _) = watch::channel(r.clone());
            jobs.table.lock().expect("table lock").insert(r.id, Entry { record: tx, cancel: Arc::default() });
        }
        Ok(jobs)
    }

    /// The directory of job `id`.
    pub fn job_dir(&self, id: &str) -> PathBuf {
        self.dir.join(id)
    }

    fn persist(&self, r: &JobRecord) -> Result<(), ServiceError> {
        let dir = self.job_dir(&r.id);
        let text = serde_json::to_vec_pretty(r).map_err(|e| ServiceError::Internal(e.to_string()))?;
        std::fs::create_dir_all(&dir)
            .and_then(|_| write_atomic(&dir.join("job.json"), &text))
            .map_err(|e| ServiceError::Internal(format!("{}: {e}", dir.display())))
    }

    /// Changes a job's record: on disk first, then for its watchers.
    fn update(&self, id: &str, f: impl FnOnce(&mut JobRecord)) -> Result<JobRecord, ServiceError> {
        let table = self.table.lock().expect("table lock");
        let entry = table.get(id).ok_or_else(|| ServiceError::NotFound(format!("no job \"{id}\"")))?;
        let mut r = entry.record.borrow().clone();
        f(&mut r);
        self.persist(&r)?;
        entry.record.send_replace(r.clone());
        Ok(r)
    }

    fn new_id(&self) -> String {
        loop {
            let seq = self.seq.fetch_add(1, Ordering::Relaxed) & 0xfffff;
            let id = format!("{:011x}{seq:05x}", now_ms() as u64 & 0xfff_ffff_ffff);
            if !self.job_dir(&id).exists() && !self.table.lock().expect("table lock").contains_key(&id) {
                return id;
            }
        }
    }

    /// Checks a case against an operator set and queues it. Blocking (it may generate a
    /// packing to compare the interface): call from a blocking task.
    pub fn submit(
        &self,
        case_toml: &str,
        operator_id: &str,
        overrides: &[String],
    ) -> Result<String, ServiceError> {
        let ops = self.store.path_of(operator_id)?;
        let case =
            Case::from_toml(case_toml, overrides).map_err(|e| ServiceError::Invalid(format!("case: {e}")))?;
        check_compatible(&case, &ops)?;
        if self.queue.lock().expect("queue lock").len() >= self.capacity {
            return Err(ServiceError::Full(format!("the queue holds {} jobs already", self.capacity)));
        }
        let id = self.new_id();
        let record = JobRecord {
            id: id.clone(),
            operator_id: operator_id.to_owned(),
            overrides: overrides.to_vec(),
            case_name: case.model.name.clone(),
            state: JobState::Queued,
            reason: String::new(),
            step: 0,
            steps: case.time.steps() as u64,
            submitted_unix_ms: now_ms(),
            attempts: 0,
        };
        let dir = self.job_dir(&id);
        std::fs::create_dir_all(&dir)
            .and_then(|_| write_atomic(&dir.join("case.toml"), case_toml.as_bytes()))
            .map_err(|e| ServiceError::Internal(format!("{}: {e}", dir.display())))?;
        self.persist(&record)?;
        let (tx, _) = watch::channel(record);
        self.table
            .lock()
            .expect("table lock")
            .insert(id.clone(), Entry { record: tx, cancel: Arc::default() });
        self.queue.lock().expect("queue lock").push_back(id.clone());
        self.ready.notify_one();
        Ok(id)
    }

    /// A job's record.
    pub fn get(&self, id: &str) -> Result<JobRecord, ServiceError> {
        check_id(id, "job id")?;
        let table = self.table.lock().expect("table lock");
        table
            .get(id)
            .map(|e| e.record.borrow().clone())
            .ok_or_else(|| ServiceError::NotFound(format!("no job \"{id}\"")))
    }

    /// A watcher of a job's record.
    pub fn watch(&self, id: &str) -> Result<watch::Receiver<JobRecord>, ServiceError> {
        check_id(id, "job id")?;
        let table = self.table.lock().expect("table lock");
        table
            .get(id)
            .map(|e| e.record.subscribe())
            .ok_or_else(|| ServiceError::NotFound(format!("no job \"{id}\"")))
    }

    /// Every job, oldest first.
    pub fn list(&self) -> Vec<JobRecord> {
        self.table.lock().expect("table lock").values().map(|e| e.record.borrow().clone()).collect()
    }

    /// Cancels a queued or running job; a finished one is returned as it is.
    pub fn cancel(&self, id: &str) -> Result<JobRecord, ServiceError> {
        let r = self.get(id)?;
        if r.state.is_final() {
            return Ok(r);
        }
        if let Some(e) = self.table.lock().expect("table lock").get(id) {
            e.cancel.store(true, Ordering::Relaxed);
        }
        let was_queued = {
            let mut q = self.queue.lock().expect("queue lock");
            let before = q.len();
            q.retain(|x| x != id);
            q.len() < before
        };
        if was_queued || r.state == JobState::Queued {
            return self.update(id, |r| {
                r.state = JobState::Cancelled;
                r.reason = "cancelled by a client".into();
            });
        }
        // Running: the worker stops at its next checkpoint and records the cancellation.
        Ok(r)
    }

    /// The next queued job, waiting for one.
    async fn next(&self) -> String {
        loop {
            if let Some(id) = self.queue.lock().expect("queue lock").pop_front() {
                return id;
            }
            self.ready.notified().await;
        }
    }

    /// Runs queued jobs until the task is dropped.
    pub async fn work(self: Arc<Self>) {
        loop {
            let id = self.next().await;
            let me = self.clone();
            let _ = tokio::task::spawn_blocking(move || me.run(&id)).await;
        }
    }

    fn run(self: &Arc<Self>, id: &str) {
        let cancel = match self.table.lock().expect("table lock").get(id) {
            Some(e) => e.cancel.clone(),
            None => return,
        };
        if cancel.load(Ordering::Relaxed) {
            return;
        }
        let Ok(record) = self.update(id, |r| {
            r.state = JobState::Running;
            r.attempts += 1;
        }) else {
            return;
        };
        let outcome = self.execute(&record, cancel.clone());
        // A BEM-only run is one march call with no checkpoints: a cancel that came while it
        // ran is honoured when it ends.
        let outcome = match outcome {
            Ok(()) if cancel.load(Ordering::Relaxed) => Err(crate::Error::Cancelled),
            other => other,
        };
        let _ = self.update(id, |r| match outcome {
            Ok(()) => {
                r.state = JobState::Done;
                r.step = r.steps;
            }
            Err(crate::Error::Cancelled) => {
                r.state = JobState::Cancelled;
                r.reason = "cancelled by a client".into();
            }
            Err(e) => {
                r.state = JobState::Failed;
                r.reason = error_chain(&e);
            }
        });
    }

    fn execute(self: &Arc<Self>, record: &JobRecord, cancel: Arc<AtomicBool>) -> crate::Result<()> {
        let dir = self.job_dir(&record.id);
        let text = std::fs::read_to_string(dir.join("case.toml")).map_err(|source| crate::Error::Io {
            path: dir.join("case.toml"),
            what: "reading".into(),
            source,
        })?;
        let case = Case::from_toml(&text, &record.overrides)?;
        let ops = self
            .store
            .path_of(&record.operator_id)
            .map_err(|e| crate::Error::case("operator_id", e.to_string()))?;
        let monitor =
            JobMonitor { jobs: self.clone(), id: record.id.clone(), cancel, last: AtomicU64::new(0) };
        let opts = RunOptions {
            operators: Some(ops),
            monitor: Some(Monitor(Arc::new(monitor))),
            ..Default::default()
        };
        let result = run_case(&case, &opts)?;
        let out = dir.join("out");
        let tmp = dir.join("out.tmp");
        let _ = std::fs::remove_dir_all(&tmp);
        write_outputs(&tmp, &case, &result)?;
        let _ = std::fs::remove_dir_all(&out);
        std::fs::rename(&tmp, &out).map_err(|source| crate::Error::Io {
            path: out,
            what: "renaming".into(),
            source,
        })
    }
}

/// The cause chain of an error, one line.
fn error_chain(e: &dyn std::error::Error) -> String {
    let mut s = e.to_string();
    let mut cur = e.source();
    while let Some(c) = cur {
        let t = c.to_string();
        if !s.contains(&t) {
            s.push_str(": ");
            s.push_str(&t);
        }
        cur = c.source();
    }
    s
}

/// Refuses a case that the operator file was not built for (INVALID_ARGUMENT).
fn check_compatible(case: &Case, ops: &Path) -> Result<(), ServiceError> {
    use bem_assembler::coupled_problem::CoupledProblem;
    use bem_assembler::problem::BemProblem;
    use bem_assembler::store::operator_file::OperatorFile;
    let invalid = |e: &dyn std::error::Error| ServiceError::Invalid(error_chain(e));
    let file = OperatorFile::open(ops).map_err(|e| ServiceError::Internal(error_chain(&e)))?;
    if case.has_dem() {
        let (cp, _) = CoupledProblem::generate(case).map_err(|e| invalid(&e))?;
        file.check_matches_coupled(&cp).map_err(|e| invalid(&e))
    } else {
        let p = BemProblem::from_case(case).map_err(|e| invalid(&e))?;
        file.check_matches(&p).map_err(|e| invalid(&e))
    }
}

/// Progress of a running job into its record (not persisted: a restart starts over).
struct JobMonitor {
    jobs: Arc<Jobs>,
    id: String,
    cancel: Arc<AtomicBool>,
    last: AtomicU64,
}

impl RunMonitor for JobMonitor {
    fn progress(&self, step: usize, steps: usize) {
        // At most every 1 % of the run: watchers need no more.
        let step = step as u64;
        if step * 100 / (steps.max(1) as u64)
            > self.last.load(Ordering::Relaxed) * 100 / (steps.max(1) as u64)
        {
            self.last.store(step, Ordering::Relaxed);
            if let Some(e) = self.jobs.table.lock().expect("table lock").get(&self.id) {
                e.record.send_modify(|r| {
                    r.step = step;
                    r.steps = steps as u64;
                });
            }
        }
    }

    fn cancelled(&self) -> bool {
        self.cancel.load(Ordering::Relaxed)
    }
}
