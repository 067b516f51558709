//! Coupled operator files: one file, many load cases; mismatches refused; the two coupled
//! algorithms of DESIGN §5 (fast and paper path) give the same probe histories.

use bem_assembler::operators::Wanted;
use bem_assembler::store::build::assemble;
use bemdem_model::case::Case;
use dem_runner::output::probes_csv;
use dem_runner::run::{CouplingPath, RunOptions, RunResult, run_dem};
use std::path::{Path, PathBuf};

fn rod(overrides: &[&str]) -> Case {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../data/cases/rod-coupled-regular-2.5cm.toml");
    let o: Vec<String> = overrides.iter().map(|s| s.to_string()).collect();
    Case::load(&path, &o).unwrap()
}

fn build(case: &Case, dir: &Path, g_and_h: bool) -> PathBuf {
    let built = assemble(case, Wanted { g_and_h }, &|_| {}).unwrap();
    let path = dir.join(format!("{}.h5", built.id));
    built.write(&path, case).unwrap();
    path
}

fn run(case: &Case, ops: Option<&Path>, coupling: CouplingPath) -> dem_runner::Result<RunResult> {
    run_dem(case, &RunOptions { operators: ops.map(Path::to_path_buf), coupling, ..Default::default() })
}

/// Largest difference of each column, relative to that column's largest magnitude.
fn relative_differences(a: &RunResult, b: &RunResult) -> Vec<f64> {
    (0..a.columns.len())
        .map(|c| {
            let scale = a.rows.iter().map(|r| r[c].abs()).fold(0.0, f64::max);
            a.rows.iter().zip(&b.rows).map(|(x, y)| (x[c] - y[c]).abs()).fold(0.0, f64::max) / scale
        })
        .collect()
}

const SHORT: &str = "time.duration=4e-4";

#[test]
fn two_load_cases_run_against_one_operator_file() {
    let dir = tempfile::tempdir().unwrap();
    let base = rod(&[SHORT]);
    let ops = build(&base, dir.path(), false);
    // The file's run is the in-memory run, bitwise.
    let from_file = run(&base, Some(&ops), CouplingPath::Fast).unwrap();
    let in_memory = run(&base, None, CouplingPath::Fast).unwrap();
    assert_eq!(probes_csv(&from_file), probes_csv(&in_memory));
    // The run on the file took the assembler's packing from it (the same bits, above).
    assert_eq!(from_file.stats.packing.as_deref(), Some("operator file"));
    assert_eq!(in_memory.stats.packing.as_deref(), Some("generated"));
    // Another magnitude, history and cohesion against the same file. The response is linear
    // up to the contact geometry following the displaced particles (u / D ~ 1e-5 here), so
    // twice the load gives twice the response to well below that.
    let other = rod(&[SHORT, "load.magnitude=42e3", "contact.normal_cohesion=1e12"]);
    let doubled = run(&other, Some(&ops), CouplingPath::Fast).unwrap();
    let scale = from_file.rows.iter().flatten().map(|x| x.abs()).fold(0.0, f64::max);
    let worst = from_file
        .rows
        .iter()
        .flatten()
        .zip(doubled.rows.iter().flatten())
        .map(|(a, b)| (2.0 * a - b).abs() / scale)
        .fold(0.0, f64::max);
    assert!(worst < 1e-6, "doubling the load: {worst:e}");
    let pulse = rod(&[SHORT, "load.history=pulse", "load.duration=1e-4"]);
    let p = run(&pulse, Some(&ops), CouplingPath::Fast).unwrap();
    assert_ne!(probes_csv(&p), probes_csv(&from_file));
}

#[test]
fn a_mismatched_operator_file_is_refused_naming_the_field() {
    let dir = tempfile::tempdir().unwrap();
    let ops = build(&rod(&[SHORT]), dir.path(), false);
    for (set, field) in [
        ("time.dt=5e-7", "time.dt"),
        ("material.young=200e9", "material.young"),
        ("geometry.dem_length=1.5", "geometry"),
        ("time.duration=5e-4", "time.duration"),
    ] {
        let e = run(&rod(&[SHORT, set]), Some(&ops), CouplingPath::Fast).unwrap_err().to_string();
        assert!(e.contains(field) && e.contains(&*ops.to_string_lossy()), "{set}: {e}");
    }
    // The paper path needs G and H.
    let e = run(&rod(&[SHORT]), Some(&ops), CouplingPath::Paper).unwrap_err().to_string();
    assert!(e.contains("--no-g-h"), "{e}");
    // A file of another schema version is refused with the versions named.
    let old = dir.path().join("old.h5");
    std::fs::copy(&ops, &old).unwrap();
    {
        let f = hdf5::File::open_rw(&old).unwrap();
        f.attr("schema_version").unwrap().write_scalar(&1.0f64).unwrap();
    }
    let e = run(&rod(&[SHORT]), Some(&old), CouplingPath::Fast).unwrap_err().to_string();
    assert!(e.contains("old.h5") && e.contains("schema version 1"), "{e}");
    // A BEM-only case against a coupled file is refused by kind.
    let bem_case = {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../data/cases/rod-bem.toml");
        Case::load(&path, &[]).unwrap()
    };
    let e = dem_runner::run::bem::run_bem_from_file(&bem_case, &ops).unwrap_err().to_string();
    assert!(e.contains("kind"), "{e}");
    // A truncated coupled file is an error, not a panic.
    let cut = dir.path().join("cut.h5");
    let bytes = std::fs::read(&ops).unwrap();
    std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
    let e = run(&rod(&[SHORT]), Some(&cut), CouplingPath::Fast).unwrap_err().to_string();
    assert!(e.contains("cut.h5"), "{e}");
}

#[test]
fn other_interface_masses_refactorise_k_and_still_match_memory() {
    // The irregular cavity: another interior seed keeps the interface ring (the BEM nodes)
    // but changes rho_bar, so the interface masses differ and K is refactorised.
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../data/cases/cavity-coupled-35cm.toml");
    let load = |o: &[&str]| {
        let o: Vec<String> = o.iter().map(|s| s.to_string()).collect();
        Case::load(&path, &o).unwrap()
    };
    let short = ["time.duration=0.05", "output.frames=0"];
    let dir = tempfile::tempdir().unwrap();
    let ops = build(&load(&short), dir.path(), false);
    let seed2 = load(&[short[0], short[1], "packing.seed=2"]);
    let from_file = run(&seed2, Some(&ops), CouplingPath::Fast).unwrap();
    let in_memory = run(&seed2, None, CouplingPath::Fast).unwrap();
    assert_eq!(probes_csv(&from_file), probes_csv(&in_memory));
    // The file keeps seed 1's packing: seed 2 generates its own, seed 1 takes the file's.
    assert_eq!(from_file.stats.packing.as_deref(), Some("generated"));
    let seed1 = run(&load(&short), Some(&ops), CouplingPath::Fast).unwrap();
    assert_eq!(seed1.stats.packing.as_deref(), Some("operator file"));
}

#[test]
fn paper_and_fast_coupling_give_the_same_probe_histories() {
    // 1000 steps: the wave crosses the interface, reflects at the fixed end and comes back
    // twice. The difference is the CQ contour's (it scales with sqrt(eps): over 2000 steps
    // 9e-6 at eps 1e-10, 2.9e-7 at 1e-13); eps = 1e-13 here.
    let case = rod(&["time.duration=1e-3", "bem.cq_eps=1e-13"]);
    let fast = run(&case, None, CouplingPath::Fast).unwrap();
    let paper = run(&case, None, CouplingPath::Paper).unwrap();
    let d = relative_differences(&fast, &paper);
    eprintln!("paper vs fast path, largest relative difference per probe: {d:?}");
    assert!(d.iter().all(|&x| x < 1e-6), "{d:?}");
}
