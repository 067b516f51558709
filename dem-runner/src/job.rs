//! The runner's side of the job service: the [`Executor`] that checks a case against an
//! operator file, runs it with the same library call as `dem-runner run`, and describes the
//! operator files of a store.

use crate::output::write_outputs;
use crate::run::{Monitor, RunMonitor, RunOptions, run_case};
use bem_assembler::cli::error_chain;
use bem_assembler::coupled_problem::CoupledProblem;
use bem_assembler::problem::BemProblem;
use bem_assembler::store::operator_file::OperatorFile;
use bemdem_model::case::Case;
use bemdem_service::{CheckError, Executor, JobProgress, JobSpec, OperatorSummary, RunFailure};
use std::path::Path;
use std::sync::Arc;

/// Runs jobs as `dem-runner run` does.
#[derive(Debug, Clone, Copy, Default)]
pub struct CaseExecutor;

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
    fn check(&self, case_toml: &str, overrides: &[String], operators: &Path) -> Result<JobSpec, CheckError> {
        let case =
            Case::from_toml(case_toml, overrides).map_err(|e| CheckError::Invalid(format!("case: {e}")))?;
        let invalid = |e: &dyn std::error::Error| CheckError::Invalid(error_chain(e));
        let file = OperatorFile::open(operators).map_err(|e| CheckError::Unreadable(error_chain(&e)))?;
        if case.has_dem() {
            let (cp, _) = CoupledProblem::generate(&case).map_err(|e| invalid(&e))?;
            file.check_matches_coupled(&cp).map_err(|e| invalid(&e))?;
        } else {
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
        let case = Case::from_toml(case_toml, overrides).map_err(|e| failed(&e))?;
        let opts = RunOptions {
            operators: Some(operators.to_path_buf()),
            monitor: Some(Monitor(Arc::new(Progress(progress)))),
            ..Default::default()
        };
        let result = match run_case(&case, &opts) {
            Ok(r) => r,
            Err(crate::Error::Cancelled) => return Err(RunFailure::Cancelled),
            Err(e) => return Err(failed(&e)),
        };
        write_outputs(out, &case, &result).map_err(|e| failed(&e))
    }

    fn describe(&self, path: &Path) -> Result<OperatorSummary, String> {
        let f = OperatorFile::open(path).map_err(|e| error_chain(&e))?;
        let case_name = Case::from_toml(&f.meta.case_toml, &[]).map(|c| c.model.name).unwrap_or_default();
        let geometry = format!(
            "{} domain, {} nodes{}",
            if f.mesh.exterior { "exterior" } else { "bounded" },
            f.mesh.node_count(),
            f.coupling
                .as_ref()
                .map(|c| format!(", {} interface nodes", c.interface.len()))
                .unwrap_or_default()
        );
        let m = &f.meta;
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
            geometry,
            case_name,
            size_bytes: 0,
        })
    }
}
