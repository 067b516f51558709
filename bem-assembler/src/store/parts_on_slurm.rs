//! `bem-assembler build --backend slurm --parts N`: the parts of a distributed assembly as one
//! Slurm job array (task i samples part i/N), and the merge as a job that depends on it
//! (`afterok`; it is dropped when a part fails). The case, the parts folder, the output and
//! the `bem-assembler` executable must be at the same paths on the compute nodes.
//!
//! The parts folder holds `part.sh`, `merge.sh`, `part-I.h5` and their logs (`part-I.log`,
//! `merge.log`); the merge removes the part files once the operator file is in place.

use crate::slurm::{sbatch, shell_quote, wait_for};
use crate::{Error, Result};
use std::path::{Path, PathBuf};

/// A distributed assembly to submit.
#[derive(Debug, Clone)]
pub struct SlurmAssembly {
    /// The `bem-assembler` executable.
    pub exe: PathBuf,
    /// The case file and its overrides (`--set`).
    pub case: PathBuf,
    /// Overrides of the case.
    pub set: Vec<String>,
    /// Leave out G and H (`--no-g-h`).
    pub no_g_h: bool,
    /// Number of parts.
    pub parts: usize,
    /// Threads (and CPUs) per part.
    pub threads: usize,
    /// Where the part files and scripts go.
    pub parts_dir: PathBuf,
    /// `-o FILE` or `--store DIR` of the merge.
    pub destination: Vec<String>,
    /// More sbatch options, for both jobs.
    pub sbatch_args: Vec<String>,
}

/// The two jobs submitted.
#[derive(Debug, Clone, PartialEq)]
pub struct SubmittedAssembly {
    /// The parts' job array.
    pub parts_job: String,
    /// The merge job.
    pub merge_job: String,
}

fn io(path: &Path, what: &str) -> impl FnOnce(std::io::Error) -> Error {
    let (path, what) = (path.to_path_buf(), what.to_owned());
    move |source| Error::Io { path, what, source }
}

fn words(items: impl IntoIterator<Item = String>) -> String {
    items.into_iter().map(|w| shell_quote(&w)).collect::<Vec<_>>().join(" ")
}

impl SlurmAssembly {
    /// The file of part `i`.
    pub fn part_file(&self, i: usize) -> PathBuf {
        self.parts_dir.join(format!("part-{i}.h5"))
    }

    /// Writes the scripts and submits the parts and the merge; with `wait`, returns when both
    /// have left the queue.
    pub fn submit(&self, wait: bool) -> Result<SubmittedAssembly> {
        if self.parts == 0 {
            return Err(Error::Case { key: "--parts".into(), problem: "needs at least 1 part".into() });
        }
        let d = &self.parts_dir;
        std::fs::create_dir_all(d).map_err(io(d, "creating the parts folder"))?;
        let abs = |p: &Path| std::path::absolute(p).map_err(io(p, "resolving"));
        let (exe, case) = (abs(&self.exe)?, abs(&self.case)?);
        let mut build = vec![exe.display().to_string(), "build".into(), case.display().to_string()];
        for s in &self.set {
            build.extend(["--set".into(), s.clone()]);
        }
        if self.no_g_h {
            build.push("--no-g-h".into());
        }
        build.extend(["--threads".into(), self.threads.to_string()]);
        let dir = shell_quote(&abs(d)?.display().to_string());
        let part = d.join("part.sh");
        let text = format!(
            "#!/bin/sh\n#SBATCH --job-name=bemdem-assembly\n#SBATCH --cpus-per-task={t}\n\
             i=$SLURM_ARRAY_TASK_ID\nexec {build} --part \"$i/{n}\" -o {dir}/part-$i.h5 > {dir}/part-$i.log 2>&1\n",
            t = self.threads,
            build = words(build),
            n = self.parts,
        );
        std::fs::write(&part, text).map_err(io(&part, "writing"))?;
        let files: Vec<String> = (1..=self.parts)
            .map(|i| abs(&self.part_file(i)).map(|p| p.display().to_string()))
            .collect::<Result<_>>()?;
        let mut merge_cmd = vec![exe.display().to_string(), "merge".into()];
        merge_cmd.extend(files.iter().cloned());
        merge_cmd.extend(self.destination.iter().cloned());
        let merge = d.join("merge.sh");
        let text = format!(
            "#!/bin/sh\n#SBATCH --job-name=bemdem-merge\n{merge} > {dir}/merge.log 2>&1 && rm -f {files}\n",
            merge = words(merge_cmd),
            files = words(files),
        );
        std::fs::write(&merge, text).map_err(io(&merge, "writing"))?;
        let mut args = vec![format!("--array=1-{}", self.parts), "--output=/dev/null".into()];
        args.extend(self.sbatch_args.iter().cloned());
        let parts_job = sbatch(&args, &part)?;
        let mut args = vec![
            format!("--dependency=afterok:{parts_job}"),
            "--kill-on-invalid-dep=yes".into(),
            "--output=/dev/null".into(),
        ];
        args.extend(self.sbatch_args.iter().cloned());
        let merge_job = sbatch(&args, &merge)?;
        if wait {
            wait_for(&[&parts_job, &merge_job])?;
        }
        Ok(SubmittedAssembly { parts_job, merge_job })
    }
}
