//! The DEM-only rod of data/cases/rod-dem.toml against the exact 1D solution, and the
//! determinism of a run across thread counts.

use bemdem_model::case::Case;
use dem_runner::output::probes_csv;
use dem_runner::run::{RunOptions, run_dem};
use std::path::Path;

fn rod_case(overrides: &[&str]) -> Case {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../data/cases/rod-dem.toml");
    let o: Vec<String> = overrides.iter().map(|s| s.to_string()).collect();
    Case::load(&path, &o).unwrap()
}

#[test]
fn dem_rod_end_matches_the_exact_solution() {
    let case = rod_case(&[]);
    let r = run_dem(&case, &RunOptions::default()).unwrap();
    assert_eq!(r.columns, ["tip.ux"]);
    assert_eq!(r.times.len(), 5001);
    let e = &r.errors[0];
    eprintln!("DEM rod tip: RMS {:.3} %, max {:.3} % of P0 L/(EA)", 100.0 * e.rms, 100.0 * e.max);
    assert!(e.rms <= 0.01, "RMS {}", e.rms);
    assert!(e.max <= 0.06, "max {}", e.max);
    assert!(r.stats.dt_ratio < 1.0);
}

#[test]
fn probes_are_bitwise_identical_on_one_and_two_threads() {
    // Finer lattice (3381 particles, 6.6e3 bonds) so that the parallel loops really split.
    let case = rod_case(&["packing.d_ref=0.0125", "contact.f_e=160", "time.duration=4e-4", "time.dt=5e-7"]);
    let run = |threads| {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
        pool.install(|| probes_csv(&run_dem(&case, &RunOptions::default()).unwrap()))
    };
    let (one, two) = (run(1), run(2));
    assert!(one.lines().count() > 100);
    assert!(one == two, "probes.csv differs between 1 and 2 threads");
}

#[test]
fn unstable_time_step_is_refused_with_the_ratio() {
    let case = rod_case(&["time.dt=5e-6", "time.duration=1e-4"]);
    let e = run_dem(&case, &RunOptions::default()).unwrap_err().to_string();
    assert!(e.contains("time.dt") && e.contains("--allow-unstable"), "{e}");
    assert!(run_dem(&case, &RunOptions { allow_unstable: true, ..Default::default() }).is_ok());
}

#[test]
fn a_run_forced_past_the_stability_limit_stops_with_an_error_not_a_panic() {
    // Δt = 4 Δt_cr, allowed: the leapfrog blows up to infinity within a few hundred steps.
    let case = rod_case(&["time.dt=7e-6", "time.duration=5e-3"]);
    let e =
        run_dem(&case, &RunOptions { allow_unstable: true, ..Default::default() }).unwrap_err().to_string();
    assert!(e.contains("diverged at step") && e.contains("lower time.dt"), "{e}");
}

#[test]
fn unknown_load_boundary_lists_the_boundaries() {
    let case = rod_case(&["load.boundary=tip", "time.duration=1e-5"]);
    let e = run_dem(&case, &RunOptions::default()).unwrap_err().to_string();
    assert!(e.starts_with("load.boundary:") && e.contains("end"), "{e}");
}
