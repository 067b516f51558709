//! The coupled rod (data/cases/rod-coupled-regular-2.5cm.toml): DEM on [1, 2] m, BEM on [0, 1] m, against
//! the exact 1D solution at the free end and at the interface. 1 ms here (the wave crosses
//! the interface, reflects at the BEM's fixed end and comes back through it); the full 5 ms
//! run is in the issue note (tip RMS 1.04 %, max 4.24 %).

use bemdem_model::case::Case;
use dem_runner::run::{RunOptions, run_dem};
use std::path::Path;

#[test]
fn coupled_rod_matches_the_exact_solution_through_the_interface() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../data/cases/rod-coupled-regular-2.5cm.toml");
    let case = Case::load(&path, &["time.duration=1e-3".to_string()]).unwrap();
    let r = run_dem(&case, &RunOptions::default()).unwrap();
    assert_eq!(r.columns, ["tip.ux", "interface.ux"]);
    for e in &r.errors {
        eprintln!("coupled rod {}: RMS {:.3} %, max {:.3} %", e.column, 100.0 * e.rms, 100.0 * e.max);
        assert!(e.rms <= 0.015 && e.max <= 0.06, "{}: RMS {}, max {}", e.column, e.rms, e.max);
    }
}
