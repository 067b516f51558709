//! The runner's side of the job service: the [`Executor`] that checks a case against an
//! operator file, runs it with the same library call as `dem-runner run`, and describes the
//! operator files of a store.

use crate::output::write_outputs;
use crate::run::checkpoint::CheckpointPlan;
use crate::run::{Monitor, RunMonitor, RunOptions, run_case};
use bem_assembler::cli::error_chain;
use bem_assembler::problem::BemProblem;
use bem_assembler::store::operator_file::{OperatorFile, read_summary};
use bemdem_model::case::{Case, MAX_CASE_BYTES};
use bemdem_model::limits::{Estimate, Limits, Use};
use bemdem_service::{CheckError, Executor, JobProgress, JobSpec, OperatorSummary, RunFailure};
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// Runs jobs as `dem-runner run` does, each within `limits`.
#[derive(Debug, Clone)]
pub struct CaseExecutor {
    /// What one job may use (memory per job, steps, particles, ...).
    pub limits: Limits,
    /// The one directory whose files cases may name (`load.file`, `packing.file`,
    /// `geometry.mesh`, relative to it; `serve --files DIR`); none: cases naming files are
    /// refused.
    pub files: Option<PathBuf>,
}

impl Default for CaseExecutor {
    fn default() -> Self {
        Self { limits: Limits::for_this_machine(), files: None }
    }
}

impl CaseExecutor {
    /// The case of a job: parsed, validated and, when the server has a files directory, its
    /// named files read from there (and nowhere else); else a case naming a file is refused.
    pub fn case_of(&self, case_toml: &str, overrides: &[String]) -> Result<Case, String> {
        let mut case = Case::from_toml(case_toml, overrides).map_err(|e| format!("case: {e}"))?;
        if let Some(dir) = &self.files {
            case.read_files_within(dir).map_err(|e| format!("case: {e}"))?;
            return Ok(case);
        }
        // A remote case must not make the server read its files (a resolved case carries its
        // mesh's loops and only names the file as a record).
        let refused =
            case.named_files().into_iter().find(|(key, _)| key != "geometry.mesh" || case.mesh_unread());
        if let Some((key, _)) = refused {
            let instead = match key.as_str() {
                "packing.file" => "use a generated packing",
                "geometry.mesh" => {
                    "give the loops as geometry.outer and geometry.holes (a resolved case has them)"
                }
                _ => "give the table as load.points",
            };
            return Err(format!(
                "{key}: a case sent to the service cannot name a file on the server (unless it serves a files directory: serve --files DIR); {instead}"
            ));
        }
        Ok(case)
    }
}

/// A job's progress hooks as a run monitor.
struct Progress(Arc<dyn JobProgress>);

impl RunMonitor for Progress {
    fn progress(&self, step: usize, steps: usize) {
        self.0.progress(step, steps)
    }

    fn cancelled(&self) -> bool {
        self.0.cancelled()
    }
}

impl Executor for CaseExecutor {
    /// Cheap checks only, so that a submit answers at once and cannot pin the server: the
    /// case parses and validates, its estimated sizes are within the limits, and the operator
    /// file's kind, time step and material match. The coupled geometry (which needs the
    /// packing) is checked by the job itself when it starts.
    fn check(&self, case_toml: &str, overrides: &[String], operators: &Path) -> Result<JobSpec, CheckError> {
        if case_toml.len() as u64 > MAX_CASE_BYTES {
            return Err(CheckError::Invalid(format!(
                "case: {} bytes, more than the {MAX_CASE_BYTES} a case file may have",
                case_toml.len()
            )));
        }
        let case = self.case_of(case_toml, overrides).map_err(CheckError::Invalid)?;
        let invalid = |e: &dyn std::error::Error| CheckError::Invalid(error_chain(e));
        if !case.has_bem() {
            return Err(CheckError::Invalid(
                "geometry: this case is DEM-only (no BEM region): it needs no operator set; run it with dem-runner run".into(),
            ));
        }
        self.limits.check(&Estimate::of(&case), Use::RunMapped).map_err(|e| invalid(&e))?;
        let file = OperatorFile::open(operators).map_err(|e| CheckError::Unreadable(error_chain(&e)))?;
        file.check_case_scalars(&case).map_err(|e| invalid(&e))?;
        if !case.has_dem() {
            let p = BemProblem::from_case(&case).map_err(|e| invalid(&e))?;
            file.check_matches(&p).map_err(|e| invalid(&e))?;
        }
        Ok(JobSpec { case_name: case.model.name.clone(), steps: case.time.steps() as u64 })
    }

    fn run(
        &self,
        case_toml: &str,
        overrides: &[String],
        operators: &Path,
        out: &Path,
        progress: Arc<dyn JobProgress>,
    ) -> Result<(), RunFailure> {
        let failed = |e: &dyn std::error::Error| RunFailure::Failed(error_chain(e));
        let case = self.case_of(case_toml, overrides).map_err(RunFailure::Failed)?;
        // Particle runs keep a checkpoint beside their output (in the job's directory), ten
        // over the run: a job restarted after a crash continues from the last one.
        let ckpt = out.with_file_name("checkpoint.h5");
        let plan = case
            .has_dem()
            .then(|| CheckpointPlan { every: (case.time.steps() / 10).max(1), path: ckpt.clone() });
        let mut opts = RunOptions {
            operators: Some(operators.to_path_buf()),
            monitor: Some(Monitor(Arc::new(Progress(progress)))),
            limits: Some(self.limits),
            checkpoint: plan.clone(),
            resume: (plan.is_some() && ckpt.is_file()).then(|| ckpt.clone()),
            ..Default::default()
        };
        let mut outcome = run_case(&case, &opts);
        if opts.resume.is_some()
            && matches!(&outcome, Err(crate::Error::Case { key, .. }) if key == "--resume")
        {
            // A checkpoint this run cannot use (another case, damaged): start from step 0.
            opts.resume = None;
            outcome = run_case(&case, &opts);
        }
        let result = match outcome {
            Ok(r) => r,
            Err(crate::Error::Cancelled) => {
                let _ = std::fs::remove_file(&ckpt);
                return Err(RunFailure::Cancelled);
            }
            Err(e) => {
                let _ = std::fs::remove_file(&ckpt);
                return Err(failed(&e));
            }
        };
        write_outputs(out, &case, &result).map_err(|e| failed(&e))?;
        let _ = std::fs::remove_file(&ckpt);
        Ok(())
    }

    /// Cheap: attributes and shapes, no verification (a listing of 100 files stays fast);
    /// runs verify when they open a file.
    fn describe(&self, path: &Path) -> Result<OperatorSummary, String> {
        let entry = bem_assembler::store::catalog::entry(path)
            .map_err(|e| error_chain(&e))?
            .ok_or_else(|| format!("{}: no such file", path.display()))?;
        // Read again only to say why it is not an operator file.
        let s = match &entry.summary {
            Some(s) => s,
            None => {
                return Err(read_summary(path).map(|_| String::new()).unwrap_or_else(|e| error_chain(&e)));
            }
        };
        let m = &s.meta;
        Ok(OperatorSummary {
            id: String::new(),
            fingerprint: m.fingerprint.clone(),
            dt: m.dt,
            steps: m.steps,
            cq_method: m.cq_method.name().into(),
            young: m.material.young,
            poisson: m.material.poisson,
            density: m.material.density,
            thickness: m.thickness,
            kind: m.kind.name().into(),
            geometry: s.geometry.clone(),
            case_name: s.case_name.clone(),
            size_bytes: 0,
            created_unix_ms: unix_ms(entry.created),
            last_used_unix_ms: unix_ms(entry.last_used),
            in_use: entry.in_use,
        })
    }

    fn remove(&self, path: &Path) -> Result<(), String> {
        bem_assembler::store::catalog::remove_file(path).map_err(|e| error_chain(&e))
    }

    fn series(&self, out: &Path) -> Result<bemdem_service::RunSeries, String> {
        let (times, probes) = crate::output::read_series(&out.join("results.h5"))?;
        Ok(bemdem_service::RunSeries { times, probes })
    }
}

/// Milliseconds since the Unix epoch (0 before it).
fn unix_ms(t: std::time::SystemTime) -> i64 {
    t.duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.as_millis() as i64)
}

#[cfg(test)]
mod tests {
    use super::*;
    use bemdem_model::case::Geometry;

    const ROD: &str = include_str!("../../data/cases/rod-dem.toml");
    const GMSH: &str = include_str!("../../data/cases/cavity-bem-gmsh.toml");

    fn served(dir: &Path) -> CaseExecutor {
        CaseExecutor { files: Some(dir.to_path_buf()), ..Default::default() }
    }

    fn table(file: &str) -> Vec<String> {
        vec!["load.history=\"table\"".into(), format!("load.file=\"{file}\"")]
    }

    #[test]
    fn a_server_reads_named_files_from_its_directory_only() {
        let root = tempfile::tempdir().unwrap();
        let dir = root.path().join("files");
        std::fs::create_dir_all(dir.join("loads")).unwrap();
        std::fs::write(dir.join("loads/blast.csv"), "0,0\n1e-3,1\n2e-3,0\n").unwrap();
        std::fs::write(root.path().join("outside.csv"), "0,0\n1e-3,1\n").unwrap();
        std::fs::create_dir(dir.join("meshes")).unwrap();
        let msh = Path::new(env!("CARGO_MANIFEST_DIR")).join("../data/cases/meshes/cavity-r1.msh");
        std::fs::copy(msh, dir.join("meshes/cavity-r1.msh")).unwrap();
        // Inside: read, and resolved to where it was read.
        let case = served(&dir).case_of(ROD, &table("loads/blast.csv")).unwrap();
        let f = case.load.single().unwrap().file.clone().unwrap();
        assert!(Path::new(&f).starts_with(dir.canonicalize().unwrap()), "{f}");
        let mesh = served(&dir).case_of(GMSH, &[]).unwrap();
        assert!(matches!(&mesh.geometry, Geometry::Domain { holes, .. } if !holes.is_empty()));
        // Outside, by a path or by a link, or missing: refused naming the key.
        #[cfg(unix)]
        std::os::unix::fs::symlink(root.path().join("outside.csv"), dir.join("link.csv")).unwrap();
        let mut refused = vec![("../outside.csv", "is outside"), ("none.csv", "cannot read")];
        if cfg!(unix) {
            refused.push(("link.csv", "is outside"));
        }
        for (file, says) in refused {
            let e = served(&dir).case_of(ROD, &table(file)).unwrap_err();
            assert!(e.contains("load.file") && e.contains(says), "{file}: {e}");
        }
        // Without a files directory nothing is read.
        let e = CaseExecutor::default().case_of(ROD, &table("loads/blast.csv")).unwrap_err();
        assert!(e.contains("load.file") && e.contains("serve --files"), "{e}");
        let e = CaseExecutor::default().case_of(GMSH, &[]).unwrap_err();
        assert!(e.contains("geometry.mesh"), "{e}");
    }
}
