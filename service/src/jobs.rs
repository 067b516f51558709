//! Jobs of the service: records kept on disk under `STORE/jobs/ID/` (`job.json`, the case
//! `case.toml`, the outputs in `out/`), a bounded queue and a fixed set of workers that run
//! each job through the [`Executor`] (the runner's: the same library call as `dem-runner run`).
//!
//! Every state change is written to `job.json` (to a temporary name, then renamed) before it
//! is reported, so after a crash or SIGKILL the records say what was accepted: on start-up,
//! jobs that were queued or running are queued again (their `attempts` count says so), and
//! finished jobs keep their results.

use crate::error::ServiceError;
use crate::executor::{CheckError, Executor, JobProgress, RunFailure};
use crate::record::{JobRecord, JobState};
use crate::store::{Store, check_id, valid_id};
use bemdem_model::files::write_atomic;
use std::collections::{BTreeMap, VecDeque};
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use tokio::sync::{Notify, watch};

struct Entry {
    record: watch::Sender<JobRecord>,
    cancel: Arc<AtomicBool>,
}

/// The service's jobs.
pub struct Jobs {
    store: Store,
    executor: Arc<dyn Executor>,
    dir: PathBuf,
    table: Mutex<BTreeMap<String, Entry>>,
    queue: Mutex<VecDeque<String>>,
    /// Submits between their slot check and their push onto the queue (under `queue`'s
    /// lock with it, so that the bound holds for concurrent submits).
    reserved: Mutex<usize>,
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

impl Jobs {
    /// The jobs of `store`, with a queue of `capacity`: records found on disk are loaded, and
    /// those that had not finished are queued again.
    pub fn open(
        store: Store,
        executor: Arc<dyn Executor>,
        capacity: usize,
    ) -> Result<Arc<Self>, ServiceError> {
        let dir = store.dir().join("jobs");
        std::fs::create_dir_all(&dir).map_err(|e| ServiceError::internal(dir.display(), e))?;
        let jobs = Arc::new(Self {
            store,
            executor,
            dir,
            table: Mutex::new(BTreeMap::new()),
            queue: Mutex::new(VecDeque::new()),
            reserved: Mutex::new(0),
            ready: Notify::new(),
            capacity,
            seq: AtomicU64::new(0),
        });
        let mut found: Vec<JobRecord> = vec![];
        if let Ok(entries) = std::fs::read_dir(&jobs.dir) {
            for e in entries.filter_map(|e| e.ok()) {
                let path = e.path().join("job.json");
                match std::fs::read(&path).map(|b| serde_json::from_slice::<JobRecord>(&b)) {
                    Ok(Ok(r)) if valid_id(&r.id) => found.push(r),
                    Ok(_) => tracing::warn!("jobs: {} is not a job record; left alone", path.display()),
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
        let text = serde_json::to_vec_pretty(r).map_err(|e| ServiceError::internal("job record", e))?;
        std::fs::create_dir_all(&dir)
            .and_then(|_| write_atomic(&dir.join("job.json"), &text))
            .map_err(|e| ServiceError::internal(dir.display(), e))
    }

    /// Changes a job's record: on disk first, then for its watchers.
    fn update(&self, id: &str, f: impl FnOnce(&mut JobRecord)) -> Result<JobRecord, ServiceError> {
        let table = self.table.lock().expect("table lock");
        let entry = table.get(id).ok_or_else(|| ServiceError::UnknownJob(id.to_owned()))?;
        let mut r = entry.record.borrow().clone();
        f(&mut r);
        if let Err(e) = self.persist(&r) {
            // The job cannot go on without its record: it fails, visibly in memory (watchers
            // see it end) though not on disk; a restart queues it again.
            r.state = JobState::Failed;
            r.reason = format!("the job record could not be written: {e}");
            entry.record.send_replace(r);
            let _ = std::fs::remove_dir_all(self.job_dir(id).join("out.tmp"));
            return Err(e);
        }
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
        let spec = self.executor.check(case_toml, overrides, &ops).map_err(|e| match e {
            CheckError::Invalid(m) => ServiceError::Invalid(m),
            CheckError::Unreadable(m) => ServiceError::internal(ops.display(), m),
        })?;
        let slot = self.reserve_slot()?;
        let id = self.new_id();
        let record = JobRecord {
            id: id.clone(),
            operator_id: operator_id.to_owned(),
            overrides: overrides.to_vec(),
            case_name: spec.case_name,
            state: JobState::Queued,
            reason: String::new(),
            step: 0,
            steps: spec.steps,
            submitted_unix_ms: now_ms(),
            attempts: 0,
        };
        let dir = self.job_dir(&id);
        let written = std::fs::create_dir_all(&dir)
            .and_then(|_| write_atomic(&dir.join("case.toml"), case_toml.as_bytes()))
            .map_err(|e| ServiceError::internal(dir.display(), e))
            .and_then(|()| self.persist(&record));
        if let Err(e) = written {
            // Nothing half-made stays behind (a full disk): the folder goes, the slot frees.
            let _ = std::fs::remove_dir_all(&dir);
            return Err(e);
        }
        let (tx, _) = watch::channel(record);
        self.table
            .lock()
            .expect("table lock")
            .insert(id.clone(), Entry { record: tx, cancel: Arc::default() });
        slot.push(id.clone());
        self.ready.notify_one();
        Ok(id)
    }

    /// A place in the queue, or QueueFull: held until pushed or dropped.
    fn reserve_slot(&self) -> Result<Slot<'_>, ServiceError> {
        let queue = self.queue.lock().expect("queue lock");
        let mut reserved = self.reserved.lock().expect("reserved lock");
        if queue.len() + *reserved >= self.capacity {
            return Err(ServiceError::QueueFull { capacity: self.capacity });
        }
        *reserved += 1;
        Ok(Slot { jobs: self, pushed: false })
    }

    /// A job's record.
    pub fn get(&self, id: &str) -> Result<JobRecord, ServiceError> {
        check_id(id, "job id")?;
        let table = self.table.lock().expect("table lock");
        table
            .get(id)
            .map(|e| e.record.borrow().clone())
            .ok_or_else(|| ServiceError::UnknownJob(id.to_owned()))
    }

    /// A watcher of a job's record.
    pub fn watch(&self, id: &str) -> Result<watch::Receiver<JobRecord>, ServiceError> {
        check_id(id, "job id")?;
        let table = self.table.lock().expect("table lock");
        table.get(id).map(|e| e.record.subscribe()).ok_or_else(|| ServiceError::UnknownJob(id.to_owned()))
    }

    /// The operator sets that queued or running jobs will read.
    pub fn operators_in_use(&self) -> std::collections::BTreeSet<String> {
        let table = self.table.lock().expect("table lock");
        table
            .values()
            .map(|e| e.record.borrow().clone())
            .filter(|r| !r.state.is_final())
            .map(|r| r.operator_id)
            .collect()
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
            Ok(()) if cancel.load(Ordering::Relaxed) => Err(RunFailure::Cancelled),
            other => other,
        };
        let _ = self.update(id, |r| match outcome {
            Ok(()) => {
                r.state = JobState::Done;
                r.step = r.steps;
            }
            Err(RunFailure::Cancelled) => {
                r.state = JobState::Cancelled;
                r.reason = "cancelled by a client".into();
            }
            Err(RunFailure::Failed(reason)) => {
                r.state = JobState::Failed;
                r.reason = reason;
            }
        });
    }

    fn execute(self: &Arc<Self>, record: &JobRecord, cancel: Arc<AtomicBool>) -> Result<(), RunFailure> {
        let dir = self.job_dir(&record.id);
        let failed = |what: &str, e: &dyn std::fmt::Display| RunFailure::Failed(format!("{what}: {e}"));
        let text = std::fs::read_to_string(dir.join("case.toml"))
            .map_err(|e| failed(&format!("reading {}", dir.join("case.toml").display()), &e))?;
        let ops = self.store.path_of(&record.operator_id).map_err(|e| failed("operator_id", &e))?;
        let monitor = Arc::new(JobMonitor {
            jobs: self.clone(),
            id: record.id.clone(),
            cancel,
            last: AtomicU64::new(0),
        });
        let out = dir.join("out");
        // Not removed first: the executor replaces a complete earlier `out.tmp` (an attempt
        // that ended while the server was down) or, on Slurm, takes it as the result.
        let tmp = dir.join("out.tmp");
        if let Err(e) = self.executor.run(&text, &record.overrides, &ops, &tmp, monitor) {
            let _ = std::fs::remove_dir_all(&tmp);
            return Err(e);
        }
        let _ = std::fs::remove_dir_all(&out);
        std::fs::rename(&tmp, &out).map_err(|e| failed(&format!("renaming {}", out.display()), &e))
    }
}

/// A reserved place in the queue.
struct Slot<'a> {
    jobs: &'a Jobs,
    pushed: bool,
}

impl Slot<'_> {
    /// Puts the job in its place.
    fn push(mut self, id: String) {
        let mut queue = self.jobs.queue.lock().expect("queue lock");
        *self.jobs.reserved.lock().expect("reserved lock") -= 1;
        queue.push_back(id);
        self.pushed = true;
    }
}

impl Drop for Slot<'_> {
    fn drop(&mut self) {
        if !self.pushed {
            let _queue = self.jobs.queue.lock().expect("queue lock");
            *self.jobs.reserved.lock().expect("reserved lock") -= 1;
        }
    }
}

/// Progress of a running job into its record (not persisted: a restart starts over).
struct JobMonitor {
    jobs: Arc<Jobs>,
    id: String,
    cancel: Arc<AtomicBool>,
    last: AtomicU64,
}

impl JobProgress for JobMonitor {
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
