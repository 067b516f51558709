//! Several loads (`[[load]]`, issue 14): each on its own boundary with its own history. The
//! problems are linear, so a case with two loads is the sum of the two cases with one each:
//! exactly (to rounding) in the BEM alone, to the DEM's geometric nonlinearity in a bonded
//! rod, whose energy balance holds as it does under one load.

use bem_assembler::operators::Wanted;
use bem_assembler::problem::BemProblem;
use bemdem_model::case::Case;
use dem_runner::run::bem::run_bem_with;
use dem_runner::run::{RunOptions, RunResult, run_case};
use std::time::Instant;

mod common;
use common::energy_error;

/// The largest |a + b - both| over every probe value, relative to the largest |both|.
fn superposition_gap(a: &RunResult, b: &RunResult, both: &RunResult) -> f64 {
    let scale = both.rows.iter().flatten().fold(0.0f64, |m, x| m.max(x.abs()));
    let gap = a
        .rows
        .iter()
        .zip(&b.rows)
        .zip(&both.rows)
        .flat_map(|((ra, rb), rc)| ra.iter().zip(rb).zip(rc).map(|((x, y), z)| (x + y - z).abs()))
        .fold(0.0, f64::max);
    gap / scale
}

/// `case` with its `[load]` replaced by `loads`, inline TOML tables.
fn with_loads(name: &str, set: &[&str], loads: &[&str]) -> Case {
    let mut all: Vec<String> = set.iter().map(|s| s.to_string()).collect();
    all.push(format!("load=[{}]", loads.join(", ")));
    let refs: Vec<&str> = all.iter().map(String::as_str).collect();
    common::case(name, &refs)
}

#[test]
fn two_loads_in_the_bem_alone_are_the_sum_of_each_alone() {
    // The pressurised left cavity (a step) and the right one (a pulse of twice the pressure).
    let set = ["time.duration=0.2"];
    let left = r#"{kind = "pressure", boundary = "left", magnitude = 1.0e3, history = "step"}"#;
    let right =
        r#"{kind = "pressure", boundary = "right", magnitude = 2.0e3, history = "pulse", duration = 0.05}"#;
    let cases = [
        with_loads("two-cavities-bem.toml", &set, &[left]),
        with_loads("two-cavities-bem.toml", &set, &[right]),
        with_loads("two-cavities-bem.toml", &set, &[left, right]),
    ];
    // One geometry: the three cases run against the same operators.
    let problem = BemProblem::from_case(&cases[0]).unwrap();
    let ops = problem.operators(Wanted { g_and_h: false }, &|_| {}).unwrap();
    let runs: Vec<RunResult> =
        cases.iter().map(|c| run_bem_with(c, &problem, (&ops).into(), Instant::now()).unwrap()).collect();
    let gap = superposition_gap(&runs[0], &runs[1], &runs[2]);
    eprintln!("BEM: two loads against the sum of each: {gap:.2e} of the largest value");
    assert!(gap < 1e-12, "{gap}");
    // The right cavity's pulse is not lost: it changes what the probes record.
    let scale = runs[2].rows.iter().flatten().fold(0.0f64, |m, x| m.max(x.abs()));
    let change = runs[0].rows.iter().flatten().zip(runs[2].rows.iter().flatten()).map(|(a, b)| (a - b).abs());
    assert!(change.fold(0.0, f64::max) > 0.1 * scale);
}

#[test]
fn two_loads_on_a_bonded_rod_are_the_sum_of_each_and_balance_their_work() {
    let set = ["time.duration=5e-4", "output.frames=20"];
    let end = r#"{kind = "force", boundary = "end", magnitude = 1.0e3, history = "step"}"#;
    let top =
        r#"{kind = "pressure", boundary = "top", magnitude = 2.0e3, history = "pulse", duration = 1e-4}"#;
    let runs: Vec<RunResult> = [vec![end], vec![top], vec![end, top]]
        .iter()
        .map(|l| run_case(&with_loads("rod-dem.toml", &set, l), &RunOptions::default()).unwrap())
        .collect();
    let gap = superposition_gap(&runs[0], &runs[1], &runs[2]);
    let e = energy_error(&runs[2]);
    let (e0, e1) = (energy_error(&runs[0]), energy_error(&runs[1]));
    eprintln!(
        "DEM: two loads against the sum of each: {gap:.2e}; energy residual {e:.2e} of the work (each alone {e0:.2e}, {e1:.2e})"
    );
    // Strains of 1e-8: the contacts' changing normals leave far less than 1e-6.
    assert!(gap < 1e-6, "{gap}");
    assert!(e <= 2.0 * e0.max(e1), "{e}");
}
