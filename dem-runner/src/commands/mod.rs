//! The subcommands of the `dem-runner` binary, one module each with its arguments (the
//! library, `dem_runner`, does the work; these modules parse, call it and print).

pub(crate) mod bench;
pub(crate) mod calibrate;
pub(crate) mod demo;
#[cfg(feature = "server")]
pub(crate) mod remote;
pub(crate) mod run;

use dem_runner::run::{Monitor, ProbeError, RunMonitor};

/// The run limits of this machine, with `--max-memory` when given.
fn limits(max_memory: Option<f64>) -> Option<bemdem_model::limits::Limits> {
    max_memory.map(|m| bemdem_model::limits::Limits {
        max_memory: m,
        ..bemdem_model::limits::Limits::for_this_machine()
    })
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

/// A progress bar on the terminal, fed by the run's monitor.
struct Bar(indicatif::ProgressBar);

impl RunMonitor for Bar {
    fn progress(&self, step: usize, steps: usize) {
        self.0.set_length(steps as u64);
        self.0.set_position(step as u64);
    }

    fn cancelled(&self) -> bool {
        false
    }
}

/// A progress bar when stderr is a terminal.
fn progress_bar() -> Option<std::sync::Arc<Bar>> {
    use std::io::IsTerminal;
    if !std::io::stderr().is_terminal() {
        return None;
    }
    let bar = indicatif::ProgressBar::new(0);
    if let Ok(style) =
        indicatif::ProgressStyle::with_template("{elapsed_precise} [{bar:40}] step {pos}/{len} ({eta} left)")
    {
        bar.set_style(style);
    }
    Some(std::sync::Arc::new(Bar(bar)))
}

/// Runs `f` with a progress bar's monitor (if stderr is a terminal), clearing the bar after.
pub(crate) fn with_progress<T>(f: impl FnOnce(Option<Monitor>) -> T) -> T {
    let bar = progress_bar();
    let out = f(bar.clone().map(|b| Monitor(b as std::sync::Arc<dyn RunMonitor>)));
    if let Some(b) = bar {
        b.0.finish_and_clear();
    }
    out
}
