//! The subcommands of the `dem-runner` binary, one module each with its arguments (the
//! library, `dem_runner`, does the work; these modules parse, call it and print).

pub(crate) mod bench;
pub(crate) mod calibrate;
pub(crate) mod demo;
pub(crate) mod packing;
#[cfg(feature = "server")]
pub(crate) mod remote;
pub(crate) mod run;
pub(crate) mod sweep;

use dem_runner::run::{Monitor, ProbeError, RunMonitor};

/// The run limits of this machine, with `--max-memory` when given.
fn limits(max_memory: Option<f64>) -> Option<bemdem_model::limits::Limits> {
    max_memory.map(|m| bemdem_model::limits::Limits::for_this_machine().with_max_memory(Some(m)))
}

/// The errors against the analytic solution, one line per probe column.
fn print_errors(errors: &[ProbeError]) {
    for e in errors {
        eprintln!(
            "{}: RMS {:.3} %, max {:.3} % of the static displacement",
            e.column,
            100.0 * e.rms,
            100.0 * e.max
        );
    }
}

/// The run's progress on stderr (a bar on a terminal, a line every few seconds elsewhere).
struct StepProgress(bem_assembler::cli::Progress);

impl RunMonitor for StepProgress {
    fn progress(&self, step: usize, steps: usize) {
        self.0.report(step, steps);
    }

    fn cancelled(&self) -> bool {
        false
    }
}

/// Runs `f` with a progress monitor, clearing its bar after.
pub(crate) fn with_progress<T>(f: impl FnOnce(Option<Monitor>) -> T) -> T {
    let p = std::sync::Arc::new(StepProgress(bem_assembler::cli::Progress::new("step")));
    let out = f(Some(Monitor(p.clone() as std::sync::Arc<dyn RunMonitor>)));
    p.0.finish();
    out
}
