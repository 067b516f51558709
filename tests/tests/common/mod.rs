//! Helpers shared by the end-to-end tests (`mod common;` in each file that uses them).
#![allow(dead_code)] // each test file uses some of them

use bemdem_model::case::Case;
use dem_runner::run::RunResult;
use std::path::Path;

/// `data/cases/NAME` with `key=value` overrides.
pub(crate) fn case(name: &str, set: &[&str]) -> Case {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../data/cases").join(name);
    let o: Vec<String> = set.iter().map(|s| s.to_string()).collect();
    Case::load(&path, &o).unwrap()
}

/// (RMS, max) error of `column` against the analytic solution, relative to its static scale.
pub(crate) fn error(r: &RunResult, column: &str) -> (f64, f64) {
    let e = r.errors.iter().find(|e| e.column == column).unwrap();
    (e.rms, e.max)
}

/// Largest energy residual over the frames, relative to the largest work of the loads.
pub(crate) fn energy_error(r: &RunResult) -> f64 {
    let work = r.frames.iter().map(|f| f.energy.work_of_loads.abs()).fold(0.0, f64::max);
    r.frames.iter().map(|f| f.energy.residual().abs()).fold(0.0, f64::max) / work
}
