//! The job service's Slurm backend (`dem-runner serve --backend slurm`): each accepted job runs
//! as one Slurm batch job, the command `dem-runner run` of the same case, operator file and
//! overrides, instead of in the server's process. States, cancel (`scancel`), checkpoints
//! and results are the in-process worker's: the run writes the job's `out.tmp` and keeps its
//! checkpoint beside it, so a job whose server restarts continues from its last checkpoint.
//!
//! The job folder gets `slurm/case.toml`, `slurm/run.sh`, `slurm/run.log` (the run's stderr:
//! its progress lines feed the job's progress) and `slurm/job` (the Slurm job id): a server
//! that restarts while the Slurm job still runs follows that job instead of starting another.
//! The store, the job folders and the `dem-runner` executable must be at the same paths on the
//! compute nodes.

use crate::job::CaseExecutor;
use bem_assembler::slurm::{command_output, queue, sbatch, shell_quote, wait_for};
use bemdem_model::case::Case;
use bemdem_service::{CheckError, Executor, JobProgress, JobSpec, OperatorSummary, RunFailure, RunSeries};
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// Runs the service's jobs as Slurm batch jobs; checks, listings and results as
/// [`CaseExecutor`].
#[derive(Debug, Clone)]
pub struct SlurmExecutor {
    /// Checks and describes as the in-process executor does.
    pub local: CaseExecutor,
    /// The `dem-runner` executable the batch jobs run.
    pub exe: PathBuf,
    /// Threads (and CPUs) of each batch job.
    pub threads: usize,
    /// More sbatch options (`--partition=...`), passed as they are.
    pub sbatch_args: Vec<String>,
}

/// Seconds between two looks at a batch job.
const POLL: f64 = 0.5;

fn failed(what: impl std::fmt::Display) -> RunFailure {
    RunFailure::Failed(what.to_string())
}

/// The last `step DONE/TOTAL` progress line of a run's log.
fn last_progress(log: &Path) -> Option<(usize, usize)> {
    let text = std::fs::read_to_string(log).ok()?;
    text.lines().rev().find_map(|l| {
        let rest = l.strip_prefix("step ")?;
        let (done, total) = rest.split_whitespace().next()?.split_once('/')?;
        Some((done.parse().ok()?, total.parse().ok()?))
    })
}

fn log_tail(log: &Path) -> String {
    let text = std::fs::read_to_string(log).unwrap_or_default();
    let lines: Vec<&str> = text.lines().filter(|l| !l.trim().is_empty() && !l.starts_with("step ")).collect();
    lines[lines.len().saturating_sub(3)..].join(" | ")
}

impl SlurmExecutor {
    /// Writes the batch script of a job whose outputs go to `out` and submits it.
    fn submit(
        &self,
        case: &Case,
        case_file: &Path,
        overrides: &[String],
        operators: &Path,
        out: &Path,
        resume: bool,
    ) -> Result<String, RunFailure> {
        let dir = case_file.parent().expect("the job's slurm folder");
        let ckpt = out.with_file_name("checkpoint.h5");
        let mut words = vec![self.exe.display().to_string(), "run".into(), case_file.display().to_string()];
        words.extend([
            "--out".into(),
            out.display().to_string(),
            "--operators".into(),
            operators.display().to_string(),
        ]);
        for o in overrides {
            words.extend(["--set".into(), o.clone()]);
        }
        words.extend(["--threads".into(), self.threads.to_string()]);
        if case.has_dem() {
            // As the in-process worker: ten checkpoints over the run.
            let every = (case.time.steps() / 10).max(1);
            words.extend([
                "--checkpoint-every".into(),
                every.to_string(),
                "--checkpoint".into(),
                ckpt.display().to_string(),
            ]);
            if resume {
                words.extend(["--resume".into(), ckpt.display().to_string()]);
            }
        }
        let quoted: Vec<String> = words.iter().map(|w| shell_quote(w)).collect();
        let log = dir.join("run.log");
        let script = dir.join("run.sh");
        let text = format!(
            "#!/bin/sh\n#SBATCH --job-name=bemdem-job\n#SBATCH --cpus-per-task={}\nexec {} > {} 2>&1\n",
            self.threads,
            quoted.join(" "),
            shell_quote(&log.display().to_string())
        );
        std::fs::write(&script, text).map_err(|e| failed(format!("writing {}: {e}", script.display())))?;
        let mut args = vec!["--output=/dev/null".to_owned()];
        args.extend(self.sbatch_args.iter().cloned());
        let job = sbatch(&args, &script).map_err(|e| failed(format!("submitting to Slurm: {e}")))?;
        let id_file = dir.join("job");
        std::fs::write(&id_file, &job).map_err(|e| failed(format!("writing {}: {e}", id_file.display())))?;
        Ok(job)
    }

    /// Follows batch job `job` until it leaves the queue, feeding `progress` from its log;
    /// cancels it when asked. `Ok(true)` when it ended, `Ok(false)` when it was cancelled.
    fn follow(&self, job: &str, log: &Path, progress: &dyn JobProgress) -> Result<bool, RunFailure> {
        loop {
            if progress.cancelled() {
                let _ = command_output("scancel", &[job.to_owned()]);
                wait_for(&[job]).map_err(|e| failed(format!("waiting for Slurm job {job}: {e}")))?;
                return Ok(false);
            }
            if let Some((done, total)) = last_progress(log) {
                progress.progress(done, total);
            }
            let live = queue().map_err(|e| failed(format!("reading the Slurm queue: {e}")))?;
            if !live.iter().any(|(j, _, _)| j == job) {
                return Ok(true);
            }
            std::thread::sleep(std::time::Duration::from_secs_f64(POLL));
        }
    }
}

impl Executor for SlurmExecutor {
    fn check(&self, case_toml: &str, overrides: &[String], operators: &Path) -> Result<JobSpec, CheckError> {
        self.local.check(case_toml, overrides, operators)
    }

    fn run(
        &self,
        case_toml: &str,
        overrides: &[String],
        operators: &Path,
        out: &Path,
        progress: Arc<dyn JobProgress>,
    ) -> Result<(), RunFailure> {
        // With a files directory the batch job gets the resolved case (its files by absolute
        // path, overrides applied): relative names would resolve beside case.toml.
        let (case, text, overrides) = if self.local.files.is_some() {
            let case = self.local.case_of(case_toml, overrides).map_err(failed)?;
            let text = case.to_toml();
            (case, text, &[][..])
        } else {
            let case = Case::from_toml(case_toml, overrides).map_err(|e| failed(format!("case: {e}")))?;
            (case, case_toml.to_owned(), overrides)
        };
        let dir = out.with_file_name("slurm");
        std::fs::create_dir_all(&dir).map_err(|e| failed(format!("creating {}: {e}", dir.display())))?;
        let case_file = dir.join("case.toml");
        bemdem_model::files::write_atomic(&case_file, text.as_bytes())
            .map_err(|e| failed(format!("writing {}: {e}", case_file.display())))?;
        let (log, ckpt) = (dir.join("run.log"), out.with_file_name("checkpoint.h5"));
        // A batch job of this job that is still queued or running (the server restarted):
        // follow it rather than start another.
        let earlier = std::fs::read_to_string(dir.join("job")).ok().map(|s| s.trim().to_owned());
        let live = queue().map_err(|e| failed(format!("reading the Slurm queue: {e}")))?;
        let still_live = earlier.as_ref().filter(|j| live.iter().any(|(x, _, _)| x == *j)).cloned();
        if earlier.is_some() && still_live.is_none() && out.join(crate::output_set::MARKER).is_file() {
            // It ended while the server was away: its outputs are the result.
            let _ = std::fs::remove_file(&ckpt);
            return Ok(());
        }
        let mut resumed = ckpt.is_file();
        let mut job = match still_live {
            Some(j) => j,
            None => self.submit(&case, &case_file, overrides, operators, out, resumed)?,
        };
        loop {
            if !self.follow(&job, &log, progress.as_ref())? {
                let _ = std::fs::remove_file(&ckpt);
                return Err(RunFailure::Cancelled);
            }
            if out.join(crate::output_set::MARKER).is_file() {
                let _ = std::fs::remove_file(&ckpt);
                return Ok(());
            }
            let tail = log_tail(&log);
            if resumed && tail.contains("--resume") {
                // A checkpoint this run cannot use (another case, damaged): from step 0.
                let _ = std::fs::remove_file(&ckpt);
                resumed = false;
                job = self.submit(&case, &case_file, overrides, operators, out, false)?;
                continue;
            }
            let _ = std::fs::remove_file(&ckpt);
            return Err(failed(format!("Slurm job {job} ended without outputs: {tail}")));
        }
    }

    fn describe(&self, path: &Path) -> Result<OperatorSummary, String> {
        self.local.describe(path)
    }

    fn remove(&self, path: &Path) -> Result<(), String> {
        self.local.remove(path)
    }

    fn series(&self, out: &Path) -> Result<RunSeries, String> {
        self.local.series(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_last_progress_line_of_a_log_is_read() {
        let dir = tempfile::tempdir().unwrap();
        let log = dir.path().join("run.log");
        std::fs::write(&log, "notice: x\nstep 12/600 (2 %), 5 s\nstep 130/600 (22 %), 10 s\nother\n")
            .unwrap();
        assert_eq!(last_progress(&log), Some((130, 600)));
        std::fs::write(&log, "nothing yet\n").unwrap();
        assert_eq!(last_progress(&log), None);
    }
}
