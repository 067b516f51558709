//! Ensemble calibration (issue 18): over one seed it is the single-pack calibration, value
//! for value; over several, its value minimises the mean error, so it lies between the seeds'
//! own optima, and the spread it reports is theirs. Against a reference history (a case with
//! no analytic solution), the search recovers the value that made the reference.

use bemdem_model::case::Case;
use dem_runner::calibrate::{Calibration, calibrate, calibrate_ensemble};
use dem_runner::output::probes_csv;
use dem_runner::reference::Reference;
use dem_runner::run::{RunOptions, run_case};
use std::path::Path;

/// The DEM rod on an irregular pack, 1 ms: a case with an exact solution whose f_e depends on
/// the pack.
fn setup() -> (std::path::PathBuf, Vec<String>) {
    let case = Path::new(env!("CARGO_MANIFEST_DIR")).join("../data/cases/rod-dem.toml");
    (case, vec!["time.duration=1e-3".into(), "time.dt=5e-7".into(), "packing.kind=\"irregular\"".into()])
}

#[test]
fn over_one_seed_the_ensemble_is_the_single_calibration() {
    let (case, set) = setup();
    let c = Calibration {
        case: &case,
        overrides: &set,
        param: "contact.f_e",
        range: (40.0, 160.0),
        probe: "tip",
        tolerance: 1e-2,
        reference: None,
    };
    let found = calibrate_ensemble(&c, &[3], &RunOptions::default(), &mut |_| {}).unwrap();
    let mut seeded = set.clone();
    seeded.push("packing.seed=3".into());
    let single = Calibration { overrides: &seeded, ..c.clone() };
    let evals = calibrate(&single, &RunOptions::default(), &mut |_| {}).unwrap();
    let best = evals.iter().min_by(|a, b| a.rms.total_cmp(&b.rms)).unwrap();
    assert_eq!(found.value, best.value);
    assert_eq!(found.mean_rms, best.rms);
    assert_eq!(found.seeds[0].best.value, best.value);
    assert_eq!(found.optimum_spread, 0.0);
}

#[test]
fn the_ensemble_value_lies_between_the_seeds_optima_and_their_spread_is_reported() {
    let (case, set) = setup();
    let c = Calibration {
        case: &case,
        overrides: &set,
        param: "contact.f_e",
        range: (40.0, 160.0),
        probe: "tip",
        tolerance: 1e-2,
        reference: None,
    };
    let found = calibrate_ensemble(&c, &[1, 2], &RunOptions::default(), &mut |_| {}).unwrap();
    let (a, b) = (found.seeds[0].best.value, found.seeds[1].best.value);
    // Golden section ends within a bracket of relative width `tolerance`.
    let slack = 1e-2 * 160.0;
    assert!(found.value >= a.min(b) - slack && found.value <= a.max(b) + slack, "{found:?}");
    assert!((found.optimum_spread - (a - b).abs() / 2f64.sqrt()).abs() < 1e-12);
    let mean_at = (found.seeds[0].at_ensemble.rms + found.seeds[1].at_ensemble.rms) / 2.0;
    assert!((found.mean_rms - mean_at).abs() < 1e-15, "{} vs {mean_at}", found.mean_rms);
    assert!(found.evaluations.iter().all(|&(_, m)| m >= found.mean_rms));
}

#[test]
fn a_reference_history_recovers_the_value_that_made_it_where_no_analytic_solution_exists() {
    let (case, mut set) = setup();
    // Two loads: the analytic comparison needs one, so only a reference can calibrate this.
    set.push(
        r#"load=[{kind = "force", boundary = "end", magnitude = 1.0, history = "step"}, {kind = "pressure", boundary = "top", magnitude = 3.0, history = "pulse", duration = 2e-4}]"#
            .into(),
    );
    let mut at_70 = set.clone();
    at_70.push("contact.f_e=70".into());
    let made = run_case(&Case::load(&case, &at_70).unwrap(), &RunOptions::default()).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("probes.csv");
    std::fs::write(&path, probes_csv(&made)).unwrap();
    let reference = Reference::read(&path).unwrap();
    let c = Calibration {
        case: &case,
        overrides: &set,
        param: "contact.f_e",
        range: (40.0, 160.0),
        probe: "tip",
        tolerance: 1e-4,
        reference: Some(&reference),
    };
    let evals = calibrate(&c, &RunOptions::default(), &mut |_| {}).unwrap();
    let best = evals.iter().min_by(|a, b| a.rms.total_cmp(&b.rms)).unwrap();
    eprintln!("f_e = {} (reference made at 70), RMS {:.2e}, {} runs", best.value, best.rms, evals.len());
    assert!((best.value / 70.0 - 1.0).abs() < 1e-3 && best.rms < 1e-3, "{best:?}");
    let without = Calibration { reference: None, ..c };
    let e = calibrate(&without, &RunOptions::default(), &mut |_| {}).unwrap_err().to_string();
    assert!(e.contains("no analytic solution") && e.contains("--reference"), "{e}");
}
