//! A cavity off the origin (issue 14): `geometry.centre` moves the cavity, its BEM mesh, its
//! packing and its ring probes; the point probes are where the case puts them. Moved by
//! (7, -3) with its point probe moved alike, the BEM-only and the coupled cavity give the same
//! probe histories to 1e-9 of their largest value (the motion only rounds the coordinates),
//! and both still match the analytic solution about the new centre.

use bemdem_model::case::Case;
use dem_runner::run::bem::run_bem;
use dem_runner::run::{RunOptions, RunResult, run_dem};
use std::path::Path;

/// The case `name`, moved by `(dx, dy)`: the cavity's centre and its point probes.
fn moved(name: &str, (dx, dy): (f64, f64), set: &[&str]) -> Case {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../data/cases").join(name);
    let text = std::fs::read_to_string(path).unwrap();
    let text = text
        .replace("kind = \"cavity\"", &format!("kind = \"cavity\"\ncentre = [{dx:?}, {dy:?}]"))
        .replace("at = [4.0, 0.0]", &format!("at = [{:?}, {dy:?}]", 4.0 + dx));
    let o: Vec<String> = set.iter().map(|s| s.to_string()).collect();
    Case::from_toml(&text, &o).unwrap()
}

/// max |a - b| over every probe value, relative to the largest |a|.
fn difference(a: &RunResult, b: &RunResult) -> f64 {
    assert_eq!(a.columns, b.columns);
    assert_eq!(a.rows.len(), b.rows.len());
    let scale = a.rows.iter().flatten().map(|v| v.abs()).fold(0.0, f64::max);
    let diff =
        a.rows.iter().flatten().zip(b.rows.iter().flatten()).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max);
    diff / scale
}

fn errors(r: &RunResult) -> Vec<(String, f64, f64)> {
    r.errors.iter().map(|e| (e.column.clone(), e.rms, e.max)).collect()
}

#[test]
fn a_bem_only_cavity_moved_to_7_m3_gives_the_same_probes() {
    let set = ["geometry.element_length=0.1", "time.duration=0.3"];
    let here = run_bem(&moved("cavity-bem.toml", (0.0, 0.0), &set)).unwrap();
    let there = run_bem(&moved("cavity-bem.toml", (7.0, -3.0), &set)).unwrap();
    let d = difference(&here, &there);
    eprintln!("BEM-only cavity moved by (7, -3): probes differ by {d:.2e} of their largest value");
    assert!(d < 1e-9, "{d:e}");
    // The analytic solution follows the centre: the same errors.
    for (a, b) in errors(&here).iter().zip(errors(&there)) {
        assert!((a.1 - b.1).abs() < 1e-9 && (a.2 - b.2).abs() < 1e-9, "{a:?} against {b:?}");
    }
    assert!(errors(&there).iter().all(|e| e.2 < 0.05), "{:?}", errors(&there));
}

#[test]
fn a_coupled_cavity_moved_to_7_m3_gives_the_same_probes() {
    let set = ["output.frames=0", "time.duration=0.3"];
    let here = run_dem(&moved("cavity-coupled-35cm.toml", (0.0, 0.0), &set), &RunOptions::default()).unwrap();
    let there =
        run_dem(&moved("cavity-coupled-35cm.toml", (7.0, -3.0), &set), &RunOptions::default()).unwrap();
    assert_eq!(here.stats.particles, there.stats.particles);
    let d = difference(&here, &there);
    eprintln!("coupled cavity moved by (7, -3): probes differ by {d:.2e} of their largest value");
    assert!(d < 1e-9, "{d:e}");
    for (a, b) in errors(&here).iter().zip(errors(&there)) {
        assert!((a.1 - b.1).abs() < 1e-9 && (a.2 - b.2).abs() < 1e-9, "{a:?} against {b:?}");
    }
}

#[test]
fn a_centre_that_is_not_a_finite_point_is_refused_by_key() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../data/cases/cavity-bem.toml");
    for bad in ["geometry.centre=[1e300, 0.0]", "geometry.centre=[0.0, nan]"] {
        let e = Case::load(&path, &[bad.to_string()]).unwrap_err().to_string();
        assert!(e.contains("cavity-bem.toml") && e.contains("geometry.centre"), "{bad}: {e}");
    }
}
