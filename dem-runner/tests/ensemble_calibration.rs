//! Ensemble calibration (issue 18): over one seed it is the single-pack calibration, value
//! for value; over several, its value minimises the mean error, so it lies between the seeds'
//! own optima, and the spread it reports is theirs.

use dem_runner::calibrate::{Calibration, calibrate, calibrate_ensemble};
use dem_runner::run::RunOptions;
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
