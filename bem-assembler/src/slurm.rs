//! What the programs need of Slurm (issue 18): submit a batch script (`sbatch --parsable`),
//! read the queue (`squeue`), wait for a job to leave it. The sweep's job arrays
//! (`dem_runner::sweep::slurm`) and the distributed assembly (`bem-assembler build --backend
//! slurm`) submit through these.

use crate::{Error, Result};
use std::process::Command;

/// A shell word: `s` in single quotes.
pub fn shell_quote(s: &str) -> String {
    format!("'{}'", s.replace('\'', "'\\''"))
}

fn backend_error(problem: String) -> Error {
    Error::Case { key: "--backend".into(), problem }
}

/// Runs `program args`, its stdout on success; an error naming the command otherwise.
pub fn command_output(program: &str, args: &[String]) -> Result<String> {
    let out = Command::new(program)
        .args(args)
        .output()
        .map_err(|e| backend_error(format!("{program}: {e} (is Slurm installed and on PATH here?)")))?;
    if !out.status.success() {
        return Err(backend_error(format!(
            "{program} {}: {}: {}",
            args.join(" "),
            out.status,
            String::from_utf8_lossy(&out.stderr).trim()
        )));
    }
    Ok(String::from_utf8_lossy(&out.stdout).into_owned())
}

/// Submits `script` with `sbatch --parsable` and `args` before it; the job id.
pub fn sbatch(args: &[String], script: &std::path::Path) -> Result<String> {
    let mut all = vec!["--parsable".to_owned()];
    all.extend(args.iter().cloned());
    all.push(script.display().to_string());
    let out = command_output("sbatch", &all)?;
    let job = out.lines().next().unwrap_or_default().trim().split(';').next().unwrap_or_default().to_owned();
    if job.is_empty() || !job.chars().all(|c| c.is_ascii_digit()) {
        return Err(backend_error(format!("sbatch printed no job id: {out:?}")));
    }
    Ok(job)
}

/// Every task Slurm holds: (job id, array task list as squeue writes it, or "" for a job
/// that is not an array, state). The whole queue is read: `squeue -j` fails on a job id that
/// Slurm has already forgotten.
pub fn queue() -> Result<Vec<(String, String, String)>> {
    let out = command_output("squeue", &["-h".into(), "-r".into(), "-o".into(), "%i %T".into()])?;
    Ok(out
        .lines()
        .filter_map(|line| {
            let (id, state) = line.split_once(' ')?;
            let (job, task) = id.split_once('_').unwrap_or((id, ""));
            Some((job.to_owned(), task.to_owned(), state.trim().to_owned()))
        })
        .collect())
}

/// Seconds between two looks at the queue while waiting.
const POLL: f64 = 0.5;

/// Waits until Slurm holds no task of `jobs` (polling `squeue` every `POLL` s: `sbatch
/// --wait` backs off to far longer intervals).
pub fn wait_for(jobs: &[&str]) -> Result<()> {
    while queue()?.iter().any(|(j, _, _)| jobs.contains(&j.as_str())) {
        std::thread::sleep(std::time::Duration::from_secs_f64(POLL));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shell_words_survive_quotes() {
        assert_eq!(shell_quote("a b"), "'a b'");
        assert_eq!(shell_quote("it's"), "'it'\\''s'");
    }
}
