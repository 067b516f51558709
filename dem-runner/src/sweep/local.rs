//! The local backend of a sweep: the pending runs as `dem-runner run` child processes, `jobs` at
//! a time with one thread each (all cores busy, one run per core; a run's numbers do not
//! depend on its thread count). A run that fails is reported with the tail of its log; the
//! others go on.

use super::{Plan, PlannedRun, is_done, log_tail, run_log};
use crate::{Error, Result};
use std::path::Path;
use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};

/// How one run ended.
#[derive(Debug, Clone, PartialEq)]
pub struct Finished {
    /// The run's name.
    pub name: String,
    /// `None` when done; the reason (exit status and log tail) when it failed.
    pub failure: Option<String>,
    /// Wall seconds of the child process.
    pub seconds: f64,
}

/// Runs the pending runs of `plan` in sweep folder `dir` with the `dem-runner` executable
/// `exe`, `jobs` at a time. `report` sees each run as it ends. Returns every ended run.
pub fn run_pending(
    plan: &Plan,
    dir: &Path,
    exe: &Path,
    jobs: usize,
    report: &(dyn Fn(&Finished, usize, usize) + Sync),
) -> Result<Vec<Finished>> {
    let pending: Vec<&PlannedRun> = plan.pending(dir);
    let total = pending.len();
    let next = AtomicUsize::new(0);
    let ended = Mutex::new(Vec::with_capacity(total));
    let spawn_error: Mutex<Option<Error>> = Mutex::new(None);
    std::thread::scope(|scope| {
        for _ in 0..jobs.max(1).min(total.max(1)) {
            scope.spawn(|| {
                loop {
                    let i = next.fetch_add(1, Ordering::Relaxed);
                    let Some(r) = pending.get(i) else { break };
                    match run_one(plan, dir, exe, r) {
                        Ok(f) => {
                            let mut all = ended.lock().expect("sweep lock");
                            all.push(f.clone());
                            report(&f, all.len(), total);
                        }
                        Err(e) => {
                            *spawn_error.lock().expect("sweep lock") = Some(e);
                            break;
                        }
                    }
                }
            });
        }
    });
    if let Some(e) = spawn_error.into_inner().expect("sweep lock") {
        return Err(e);
    }
    Ok(ended.into_inner().expect("sweep lock"))
}

/// One run as a child process, its stderr and stdout in its log.
fn run_one(plan: &Plan, dir: &Path, exe: &Path, r: &PlannedRun) -> Result<Finished> {
    let log_path = run_log(dir, r);
    let io = |what: &str| {
        let (path, what) = (log_path.clone(), what.to_owned());
        move |source| Error::Io { path, what, source }
    };
    let log = std::fs::File::create(&log_path).map_err(io("creating the run's log"))?;
    let err = log.try_clone().map_err(io("opening the run's log"))?;
    let t0 = std::time::Instant::now();
    let status = std::process::Command::new(exe)
        .args(plan.command(dir, r, 1))
        .stdin(std::process::Stdio::null())
        .stdout(log)
        .stderr(err)
        .status()
        .map_err(|source| Error::Io { path: exe.to_path_buf(), what: "starting a run".into(), source })?;
    let seconds = t0.elapsed().as_secs_f64();
    let failure = (!status.success() || !is_done(dir, r))
        .then(|| format!("{status}: {} ({})", log_tail(&log_path, 3), log_path.display()));
    Ok(Finished { name: r.name.clone(), failure, seconds })
}
