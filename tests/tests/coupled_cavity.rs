//! The paper's coupled cavity (§4.2) against the analytic solution (DESIGN §10), at two
//! particle sizes, and against the BEM-only solution of the same problem (no reflection at
//! the interface). Each case carries the f_e calibrated for its packing (seed 1).

use bemdem_model::case::Case;
use dem_runner::run::bem::run_bem;
use dem_runner::run::{RunOptions, RunResult, run_dem};
use std::path::Path;

fn case(name: &str, overrides: &[&str]) -> Case {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../data/cases").join(name);
    let o: Vec<String> = overrides.iter().map(|s| s.to_string()).collect();
    Case::load(&path, &o).unwrap()
}

fn error(r: &RunResult, column: &str) -> (f64, f64) {
    let e = r.errors.iter().find(|e| e.column == column).unwrap();
    (e.rms, e.max)
}

fn column(r: &RunResult, name: &str) -> Vec<f64> {
    let k = r.columns.iter().position(|c| c == name).unwrap();
    r.rows.iter().map(|row| row[k]).collect()
}

#[test]
fn coupled_cavity_matches_the_analytic_solution_and_improves_with_smaller_particles() {
    let mut worst = vec![];
    for file in ["cavity-coupled-20cm.toml", "cavity-coupled-10cm.toml"] {
        let r = run_dem(&case(file, &["output.frames=0"]), &RunOptions::default()).unwrap();
        for col in ["A.ur", "B.ur", "C.ux"] {
            let (rms, max) = error(&r, col);
            eprintln!(
                "{file} {col}: RMS {:.2} %, max {:.2} % of the static displacement at A",
                100.0 * rms,
                100.0 * max
            );
        }
        let (a, c) = (error(&r, "A.ur"), error(&r, "C.ux"));
        assert!(a.1 <= 0.05 && c.1 <= 0.05, "{file}: A {a:?}, C {c:?}");
        worst.push((a, c));
    }
    // 10 cm is closer to the continuum than 20 cm, at A (near field) and C (far field).
    assert!(worst[1].0.0 < worst[0].0.0 && worst[1].0.1 < worst[0].0.1, "A: {worst:?}");
    assert!(worst[1].1.0 < worst[0].1.0, "C: {worst:?}");
}

#[test]
fn the_far_field_of_the_coupled_cavity_is_that_of_the_bem_alone() {
    // The same problem in the BEM alone (boundary at r = 1, element 0.1 m): where the DEM-BEM
    // interface reflected, C would see the echo.
    let coupled =
        run_dem(&case("cavity-coupled-10cm.toml", &["output.frames=0"]), &RunOptions::default()).unwrap();
    let bem = run_bem(&case("cavity-bem.toml", &["geometry.element_length=0.1"])).unwrap();
    let (a, b) = (column(&coupled, "C.ux"), column(&bem, "C.ux"));
    let scale = 1.0e3 * 1.0 / (2.0 * 5.0e4); // static displacement at A, p a / (2 mu)
    let diff = a.iter().zip(&b).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max) / scale;
    eprintln!(
        "C.ux coupled vs BEM alone: max difference {:.2} % of the static displacement at A",
        100.0 * diff
    );
    assert!(diff <= 0.05, "{diff}");
}
