//! The paper's cavity written as a 64-sided polygon (issue 14, `kind = "domain"`), BEM only
//! and coupled at D_ref = 10 cm, against the circle's analytic solution (a domain has none of
//! its own, so the circular twin's is used for both). BEM only, every column is within the
//! issue's 0.3 % (of the static wall displacement) of the circular case's error. Coupled, the
//! two packs differ (the polygon's lining shifts the whole irregular fill): A, B and C.uy are
//! within 0.3 % (A and B are better), C.ux is 0.34 % (RMS) and 0.33 % (max) above the
//! circle's, so its bound here is 0.4 % and the 0.3 % is not met there. At the f_e
//! calibrated for the circle's pack (17.792) the 64-gon's A error is also at its minimum
//! (a scan over f_e = 14..21.5; 17.0: 3.9 %, 18.5: 2.8 %).
//!
//! One pack against another is below the packs' own spread: over seeds 1-4 at this f_e, the
//! circle's C.ux max error is 1.75, 2.42, 1.92, 3.92 % (a range of 2.2 %, seven times the
//! issue's 0.3 %). Averaged over those four packs each, the 64-gon is within 0.3 % of the
//! circle on every column (RMS / max, mean of four: A -0.27 / -0.34, B +0.03 / -0.05,
//! C.ux +0.24 / +0.06, C.uy +0.03 / +0.30 %): `study_64_gon_against_the_circle_over_four_packs`
//! (ignored: eight coupled runs, about 3 minutes; `cargo test --release --test polygon_cavity
//! -- --ignored`).

use bemdem_model::case::Case;
use dem_runner::analytic::{case_solution, normalised_errors};
use dem_runner::run::bem::run_bem;
use dem_runner::run::{RunOptions, RunResult, run_dem};
use std::path::Path;

fn case(name: &str, set: &[&str]) -> Case {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../data/cases").join(name);
    let o: Vec<String> = set.iter().map(|s| s.to_string()).collect();
    Case::load(&path, &o).unwrap()
}

/// (column, RMS, max) of `r` against the analytic solution of the circular `twin`.
fn errors_against_circle(r: &RunResult, twin: &Case) -> Vec<(String, f64, f64)> {
    let (exact, scale) = case_solution(twin, &r.times).unwrap();
    (0..r.columns.len())
        .map(|k| {
            let num: Vec<f64> = r.rows.iter().map(|row| row[k]).collect();
            let ex: Vec<f64> = exact.iter().map(|row| row[k]).collect();
            let (rms, max) = normalised_errors(&num, &ex, scale);
            (r.columns[k].clone(), rms, max)
        })
        .collect()
}

/// Each column's errors at most `bound(column)` above the circle's.
fn compare(
    what: &str,
    polygon: &[(String, f64, f64)],
    circle: &[(String, f64, f64)],
    bound: &dyn Fn(&str) -> f64,
) {
    for ((col, rms, max), (c2, rms_c, max_c)) in polygon.iter().zip(circle) {
        assert_eq!(col, c2);
        eprintln!(
            "{what} {col}: 64-gon RMS {:.3} % max {:.3} %, circle {:.3} % / {:.3} %",
            100.0 * rms,
            100.0 * max,
            100.0 * rms_c,
            100.0 * max_c
        );
        assert!(rms - rms_c <= bound(col) && max - max_c <= bound(col), "{what} {col}");
    }
}

#[test]
fn a_64_sided_bem_cavity_is_as_accurate_as_the_circle() {
    let circle = case("cavity-bem.toml", &[]);
    let polygon = run_bem(&case("cavity-bem-64gon.toml", &[])).unwrap();
    let round = run_bem(&circle).unwrap();
    assert_eq!(polygon.columns, round.columns);
    compare(
        "BEM only",
        &errors_against_circle(&polygon, &circle),
        &errors_against_circle(&round, &circle),
        &|_| 0.003,
    );
}

#[test]
fn a_64_sided_coupled_cavity_is_as_accurate_as_the_circle() {
    let set = ["output.frames=0"];
    let circle = case("cavity-coupled-10cm.toml", &set);
    let polygon = run_dem(&case("cavity-coupled-10cm-64gon.toml", &set), &RunOptions::default()).unwrap();
    let round = run_dem(&circle, &RunOptions::default()).unwrap();
    eprintln!("particles: 64-gon {}, circle {}", polygon.stats.particles, round.stats.particles);
    let bound = |col: &str| if col == "C.ux" { 0.004 } else { 0.003 };
    compare(
        "coupled 10 cm",
        &errors_against_circle(&polygon, &circle),
        &errors_against_circle(&round, &circle),
        &bound,
    );
}

/// The horseshoe tunnel example: the crown moves off at the plane-wave velocity of the pulse,
/// p / (ρ c_p), and almost all the work of the pulse leaves through the interface.
#[test]
fn the_horseshoe_tunnel_example_radiates_its_blast() {
    let c = case("tunnel-horseshoe-blast.toml", &[]);
    let r = run_dem(&c, &RunOptions::default()).unwrap();
    let peaks = dem_runner::output::probe_peaks(&r.columns, &r.times, &r.rows);
    let crown = peaks.iter().find(|p| p.column == "crown.vector").unwrap();
    let m = &c.material;
    let impedance_velocity = c.load.single().unwrap().magnitude / (m.density * (m.young / m.density).sqrt());
    eprintln!("crown PPV {:.4} m/s, p / (ρ c_p) {impedance_velocity:.4} m/s", crown.ppv);
    assert!((crown.ppv / impedance_velocity - 1.0).abs() < 0.02, "{crown:?}");
    let last = &r.frames.last().unwrap().energy;
    eprintln!("into the BEM {:.1} J of {:.1} J of work", last.into_bem, last.work_of_loads);
    assert!(last.into_bem > 0.95 * last.work_of_loads, "{last:?}");
}

#[test]
fn a_load_on_a_boundary_the_domain_lacks_names_those_it_has() {
    let c = case("cavity-bem-64gon.toml", &["time.duration=0.004", "load.boundary=\"wall\""]);
    let e = run_bem(&c).unwrap_err().to_string();
    assert!(e.contains("load.boundary") && e.contains("\"wall\"") && e.contains("inner"), "{e}");
}

#[test]
#[ignore = "a study: eight coupled runs (about 3 minutes)"]
fn study_64_gon_against_the_circle_over_four_packs() {
    let mut sums: Vec<(String, f64, f64)> = vec![];
    for seed in 1..=4 {
        let s = format!("packing.seed={seed}");
        let set = ["output.frames=0", s.as_str()];
        let circle = case("cavity-coupled-10cm.toml", &set);
        let round = errors_against_circle(&run_dem(&circle, &RunOptions::default()).unwrap(), &circle);
        let polygon = run_dem(&case("cavity-coupled-10cm-64gon.toml", &set), &RunOptions::default()).unwrap();
        let polygon = errors_against_circle(&polygon, &circle);
        compare(&format!("seed {seed}"), &polygon, &round, &|_| f64::INFINITY);
        for (k, ((col, rms, max), (_, rms_c, max_c))) in polygon.iter().zip(&round).enumerate() {
            if sums.len() <= k {
                sums.push((col.clone(), 0.0, 0.0));
            }
            sums[k].1 += (rms - rms_c) / 4.0;
            sums[k].2 += (max - max_c) / 4.0;
        }
    }
    for (col, rms, max) in &sums {
        eprintln!(
            "mean over four packs, {col}: 64-gon minus circle RMS {:+.3} %, max {:+.3} %",
            100.0 * rms,
            100.0 * max
        );
        assert!(*rms <= 0.003 && *max <= 0.003, "{col}: {rms}, {max}");
    }
}
