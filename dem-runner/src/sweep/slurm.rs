//! The Slurm backend of a sweep: the pending runs as one job array (`sbatch --array`), each
//! task the same `dem-runner run` command as the local backend's, against the operator file on
//! the shared file system. The sweep folder, the case, the operator file and the `dem-runner`
//! executable must be at the same paths on the compute nodes (a shared file system).
//!
//! `slurm/run-NNNN.sh` is run NNNN's command (its output in `runs/run-NNNN.log`),
//! `slurm/array.sh` the array's script (task id = run index), `slurm/jobs.txt` one line
//! per submission: the job id and the run indices it holds. States come from `squeue` (live
//! tasks) and, where the cluster keeps accounting, `sacct`; a run that is neither done nor
//! live failed or was cancelled, and `--resume` submits it again.

use super::{Plan, PlannedRun, is_done, run_log};
use crate::{Error, Result};
pub use bem_assembler::slurm::shell_quote;
use bem_assembler::slurm::{command_output, queue, sbatch, wait_for};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

fn slurm_dir(dir: &Path) -> PathBuf {
    dir.join("slurm")
}

fn io(path: &Path, what: &str) -> impl FnOnce(std::io::Error) -> Error {
    let (path, what) = (path.to_path_buf(), what.to_owned());
    move |source| Error::Io { path, what, source }
}

/// The index of a run from its name `run-NNNN`.
fn index_of(r: &PlannedRun) -> usize {
    r.name.trim_start_matches("run-").parse().unwrap_or(0)
}

/// Options of a submission.
#[derive(Debug, Clone, Default)]
pub struct SubmitOptions {
    /// Block until every task has ended.
    pub wait: bool,
    /// More `sbatch` options (`--partition=...`, `--time=...`), passed as they are.
    pub sbatch_args: Vec<String>,
}

/// What [`submit`] submitted.
#[derive(Debug, Clone, PartialEq)]
pub struct Submitted {
    /// The Slurm job id of the array.
    pub job: String,
    /// The runs it holds.
    pub runs: Vec<String>,
}

/// Submits the runs of `plan` that are neither done nor live in the queue as one job array.
/// `None` when there is nothing to submit.
pub fn submit(plan: &Plan, dir: &Path, exe: &Path, opts: &SubmitOptions) -> Result<Option<Submitted>> {
    let live = live_tasks(dir)?;
    let todo: Vec<&PlannedRun> =
        plan.pending(dir).into_iter().filter(|r| !live.contains_key(&r.name)).collect();
    if todo.is_empty() {
        return Ok(None);
    }
    let sd = slurm_dir(dir);
    std::fs::create_dir_all(&sd).map_err(io(&sd, "creating"))?;
    let exe = std::path::absolute(exe).map_err(io(exe, "resolving"))?;
    for r in &todo {
        let words: Vec<String> = std::iter::once(exe.display().to_string())
            .chain(plan.command(dir, r, 1))
            .map(|w| shell_quote(&w))
            .collect();
        let script = format!(
            "#!/bin/sh\n# bemdem sweep {}: the command of its run, as the local backend runs it.\nexec {} > {} 2>&1\n",
            r.name,
            words.join(" "),
            shell_quote(&run_log(dir, r).display().to_string())
        );
        let path = sd.join(format!("{}.sh", r.name));
        std::fs::write(&path, script).map_err(io(&path, "writing"))?;
    }
    let array = sd.join("array.sh");
    let script = format!(
        "#!/bin/sh\n#SBATCH --job-name=bemdem-sweep\n#SBATCH --cpus-per-task=1\n#SBATCH --output=/dev/null\nexec sh {}/run-$(printf %04d \"$SLURM_ARRAY_TASK_ID\").sh\n",
        shell_quote(&sd.display().to_string())
    );
    std::fs::write(&array, script).map_err(io(&array, "writing"))?;
    let list: Vec<String> = todo.iter().map(|r| index_of(r).to_string()).collect();
    let mut args = vec![format!("--array={}", list.join(","))];
    args.extend(opts.sbatch_args.iter().cloned());
    let job = sbatch(&args, &array)?;
    let line = format!("{job} {}\n", list.join(","));
    let jobs = sd.join("jobs.txt");
    let mut text = std::fs::read_to_string(&jobs).unwrap_or_default();
    text.push_str(&line);
    std::fs::write(&jobs, text).map_err(io(&jobs, "writing"))?;
    if opts.wait {
        wait_for(&[&job])?;
    }
    Ok(Some(Submitted { job, runs: todo.iter().map(|r| r.name.clone()).collect() }))
}

/// (job id, run indices) of every submission of the sweep in `dir`.
fn submissions(dir: &Path) -> Vec<(String, Vec<usize>)> {
    let text = std::fs::read_to_string(slurm_dir(dir).join("jobs.txt")).unwrap_or_default();
    text.lines()
        .filter_map(|l| {
            let (job, list) = l.split_once(' ')?;
            Some((job.to_owned(), list.split(',').filter_map(|x| x.trim().parse().ok()).collect()))
        })
        .collect()
}

/// The runs of the sweep's submissions that Slurm still holds (pending or running), with
/// their state.
pub fn live_tasks(dir: &Path) -> Result<BTreeMap<String, String>> {
    let subs = submissions(dir);
    if subs.is_empty() {
        return Ok(BTreeMap::new());
    }
    let mut live = BTreeMap::new();
    for (job, task, state) in queue()? {
        if subs.iter().any(|(j, _)| *j == job) {
            for t in expand_tasks(&task) {
                live.insert(format!("run-{t:04}"), state.clone());
            }
        }
    }
    Ok(live)
}

/// Task ids of squeue's `4`, `[1-3,7]` or `[1-3%2]`.
fn expand_tasks(s: &str) -> Vec<usize> {
    let s = s.trim_start_matches('[').trim_end_matches(']');
    let s = s.split('%').next().unwrap_or_default();
    s.split(',')
        .flat_map(|part| match part.split_once('-') {
            Some((a, b)) => match (a.parse::<usize>(), b.parse::<usize>()) {
                (Ok(a), Ok(b)) => (a..=b).collect(),
                _ => vec![],
            },
            None => part.parse().ok().into_iter().collect(),
        })
        .collect()
}

/// The state of every run: "done", Slurm's state while it is queued or running, or "failed
/// or cancelled" (with `sacct`'s state where accounting is kept), or "not submitted".
pub fn states(plan: &Plan, dir: &Path) -> Result<Vec<(String, String)>> {
    let live = live_tasks(dir)?;
    let subs = submissions(dir);
    let submitted: std::collections::BTreeSet<usize> =
        subs.iter().flat_map(|(_, l)| l.iter().copied()).collect();
    let accounted = accounted_states(&subs);
    Ok(plan
        .runs
        .iter()
        .map(|r| {
            let state = if is_done(dir, r) {
                "done".to_owned()
            } else if let Some(s) = live.get(&r.name) {
                s.to_lowercase()
            } else if submitted.contains(&index_of(r)) {
                match accounted.get(&index_of(r)) {
                    Some(s) => format!("failed or cancelled ({s})"),
                    None => "failed or cancelled".to_owned(),
                }
            } else {
                "not submitted".to_owned()
            };
            (r.name.clone(), state)
        })
        .collect())
}

/// `sacct`'s last state per task index, where the cluster keeps accounting (none otherwise).
fn accounted_states(subs: &[(String, Vec<usize>)]) -> BTreeMap<usize, String> {
    let mut out = BTreeMap::new();
    for (job, _) in subs {
        let args = ["-n", "-P", "-X", "-o", "JobID,State", "-j", job.as_str()].map(String::from);
        let Ok(text) = command_output("sacct", &args) else { continue };
        for line in text.lines() {
            let Some((id, state)) = line.split_once('|') else { continue };
            if let Some(t) = id.split_once('_').and_then(|(_, t)| t.parse::<usize>().ok()) {
                out.insert(t, state.to_owned());
            }
        }
    }
    out
}

/// Cancels the sweep's live tasks (`scancel`).
pub fn cancel(dir: &Path) -> Result<()> {
    for (job, _) in submissions(dir) {
        command_output("scancel", &[job])?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn squeue_task_lists_expand() {
        assert_eq!(expand_tasks("4"), vec![4]);
        assert_eq!(expand_tasks("[1-3,7]"), vec![1, 2, 3, 7]);
        assert_eq!(expand_tasks("[0-2%1]"), vec![0, 1, 2]);
    }
}
