//! The fast histories (issue 15, docs/fast-history.md): a near window of direct weights and a
//! tail of geometric sequences, or every d-th weight beyond it interpolated (decimated),
//! against the direct history of the same coupled cavity, from operator files; the file says
//! which history it holds and a case of another is refused; the history's keys are checked.

mod common;

use bem_assembler::operators::Wanted;
use bem_assembler::store::build::assemble;
use bem_assembler::store::operator_file::OperatorFile;
use bemdem_model::case::Case;
use common::{case, error};
use dem_runner::run::{RunOptions, RunResult, run_dem};
use std::path::{Path, PathBuf};

fn build(case: &Case, dir: &Path, name: &str) -> PathBuf {
    let built = assemble(case, Wanted { g_and_h: false }, &|_| {}).unwrap();
    let path = dir.join(name);
    built.write(&path, case).unwrap();
    path
}

/// Largest difference of column `col` between two runs, over its largest value in `a`.
fn difference(a: &RunResult, b: &RunResult, col: &str) -> f64 {
    let k = a.columns.iter().position(|c| c == col).unwrap();
    let scale = a.rows.iter().map(|r| r[k].abs()).fold(0.0, f64::max);
    a.rows.iter().zip(&b.rows).map(|(x, y)| (x[k] - y[k]).abs()).fold(0.0, f64::max) / scale
}

fn run(case: &Case, ops: &Path) -> dem_runner::Result<RunResult> {
    run_dem(case, &RunOptions { operators: Some(ops.to_path_buf()), ..Default::default() })
}

/// The 35 cm cavity over 1.5 s (N = 1500): long enough for a tail beyond the windows, which
/// are the S wave's time across the interface (J) and from it to probe C (J_P).
const LONG: [&str; 2] = ["time.duration=1.5", "output.frames=0"];
const FAST: &str = "bem.history=\"fast\"";
const DECIMATED: &str = "bem.history=\"decimated\"";
const SINGLE: &str = "bem.history_precision=\"f32\"";

#[test]
fn a_decimated_history_is_the_direct_one_to_a_few_millionths_from_a_smaller_file() {
    let dir = tempfile::tempdir().unwrap();
    let direct_case = case("cavity-coupled-35cm.toml", &LONG);
    let dec_case = case("cavity-coupled-35cm.toml", &[LONG[0], LONG[1], DECIMATED]);
    let (direct_ops, dec_ops) =
        (build(&direct_case, dir.path(), "d.h5"), build(&dec_case, dir.path(), "x.h5"));
    let file = OperatorFile::open(&dec_ops).unwrap();
    let grid = file.meta.decimation.expect("a decimated file");
    let (window, _) = file.meta.fast_history.unwrap();
    drop(file);
    let size = |p: &Path| std::fs::metadata(p).unwrap().len() as f64;
    let smaller = size(&direct_ops) / size(&dec_ops);
    let (d, x) = (run(&direct_case, &direct_ops).unwrap(), run(&dec_case, &dec_ops).unwrap());
    for col in ["A.ur", "B.ur", "C.ux"] {
        let diff = difference(&d, &x, col);
        let (ed, ex) = (error(&d, col), error(&x, col));
        eprintln!(
            "{col}: decimated vs direct {diff:.2e} of the largest value; RMS {:.4} / {:.4} %, max {:.4} / {:.4} % (direct / decimated); file {smaller:.2}x smaller (J = {window}, {grid:?})",
            100.0 * ed.0,
            100.0 * ex.0,
            100.0 * ed.1,
            100.0 * ex.1
        );
        // Measured 4.2e-7, 6.5e-7 and 9.3e-7 at the default history_tol (1e-7); the floor,
        // about 3e-7, is the longer contour the grid's last samples need.
        assert!(diff < 1e-5, "{col}: {diff:e}");
    }
    // Stride 4 from J = 211: 558 weights of S against 1501; measured 2.57x.
    assert!(grid.stride >= 3 && smaller > 2.0, "{grid:?}, {smaller}");
    // The far lags by FFT (default) and by matrix products, from the same file: two ways of
    // one sum, apart by rounding only (measured 3e-14 to 1.7e-13); the summary says which ran
    // and what the FFT kept.
    let products_case =
        case("cavity-coupled-35cm.toml", &[LONG[0], LONG[1], DECIMATED, "bem.history_sum=\"products\""]);
    let p = run(&products_case, &dec_ops).unwrap();
    for col in ["A.ur", "B.ur", "C.ux"] {
        let diff = difference(&x, &p, col);
        eprintln!("{col}: decimated by FFT vs by products {diff:.2e} of the largest value");
        assert!(diff < 1e-11, "{col}: {diff:e}");
    }
    let history = |r: &RunResult| r.stats.history.clone().expect("a coupled run says its history");
    let (hd, hx, hp) = (history(&d), history(&x), history(&p));
    assert_eq!((hd.kind, hd.summed_by, hd.spectra_mib), ("direct", "products", 0.0));
    assert_eq!((hx.kind, hx.precision, hx.summed_by), ("decimated", "f64", "fft"));
    assert_eq!((hp.kind, hp.summed_by, hp.spectra_mib), ("decimated", "products", 0.0));
    // Making the spectra is part of the history's time: the run's BEM seconds hold it.
    let bem_seconds = x.stats.coupled.expect("a coupled run's timings").bem;
    assert!(hx.made_seconds > 0.0 && hx.made_seconds < bem_seconds, "{hx:?}, BEM {bem_seconds} s");
    // So are its sums and the internal points' convolutions, and they add up to its seconds.
    for h in [&hd, &hx, &hp] {
        assert!(h.sums_seconds > 0.0 && h.internal_seconds > 0.0, "{h:?}");
        assert_eq!(h.seconds, h.made_seconds + h.sums_seconds + h.internal_seconds, "{h:?}");
    }
    assert!(hx.seconds < bem_seconds, "{hx:?}, BEM {bem_seconds} s");
    // Spectra of about twice the weights they stand for (lags from one block on, in memory).
    let weights_mib = size(&dec_ops) / 1048576.0;
    assert!(
        hx.spectra_mib > 0.1 * weights_mib && hx.spectra_mib < 3.0 * weights_mib,
        "{hx:?}, {weights_mib}"
    );
    // Neither a direct nor a fast case runs from it, and the error says which history it holds.
    for c in [&direct_case, &case("cavity-coupled-35cm.toml", &[LONG[0], LONG[1], FAST])] {
        let Err(e) = run(c, &dec_ops) else { panic!("not refused") };
        assert!(e.to_string().contains("bem.history") && e.to_string().contains("decimated"), "{e}");
    }
    // In single precision: about half the file, the probes still within 1e-5 of the direct
    // history's, a run from the file the same bits as one from memory, and a case in the other
    // precision refused naming the key.
    let single_case = case("cavity-coupled-35cm.toml", &[LONG[0], LONG[1], DECIMATED, SINGLE]);
    let single_ops = build(&single_case, dir.path(), "s.h5");
    let halved = size(&dec_ops) / size(&single_ops);
    let s = run(&single_case, &single_ops).unwrap();
    let in_memory = run_dem(&single_case, &RunOptions::default()).unwrap();
    assert!(in_memory.rows == s.rows, "a single-precision run from the file differs from one in memory");
    for col in ["A.ur", "B.ur", "C.ux"] {
        let (diff, moved) = (difference(&d, &s, col), difference(&x, &s, col));
        eprintln!(
            "{col}: single precision vs direct {diff:.2e}, vs decimated in f64 {moved:.2e}; file {halved:.2}x smaller than in f64, {:.2}x than direct",
            size(&direct_ops) / size(&single_ops)
        );
        assert!(diff < 1e-5, "{col}: {diff:e}");
    }
    assert!(halved > 1.7, "{halved}");
    assert_eq!(history(&s).precision, "f32");
    for (c, ops) in [(&dec_case, &single_ops), (&single_case, &dec_ops)] {
        let Err(e) = run(c, ops) else { panic!("not refused") };
        assert!(e.to_string().contains("bem.history_precision"), "{e}");
    }
}

#[test]
fn a_fast_history_follows_the_direct_one_from_a_smaller_file() {
    let dir = tempfile::tempdir().unwrap();
    let direct_case = case("cavity-coupled-35cm.toml", &LONG);
    let fast_case = case("cavity-coupled-35cm.toml", &[LONG[0], LONG[1], FAST]);
    let (direct_ops, fast_ops) =
        (build(&direct_case, dir.path(), "d.h5"), build(&fast_case, dir.path(), "f.h5"));
    let file = OperatorFile::open(&fast_ops).unwrap();
    let (window, probe_window) = file.meta.fast_history.expect("a fast file");
    assert!(window < 1500 && probe_window < 1500 && file.tail_views().is_some(), "{window} {probe_window}");
    drop(file);
    let size = |p: &Path| std::fs::metadata(p).unwrap().len() as f64;
    let smaller = size(&direct_ops) / size(&fast_ops);
    let (d, f) = (run(&direct_case, &direct_ops).unwrap(), run(&fast_case, &fast_ops).unwrap());
    for col in ["A.ur", "B.ur", "C.ux"] {
        let diff = difference(&d, &f, col);
        let (ed, ef) = (error(&d, col), error(&f, col));
        eprintln!(
            "{col}: fast vs direct {diff:.2e} of the largest value; against the analytic solution RMS {:.3} / {:.3} %, max {:.3} / {:.3} % (direct / fast); file {smaller:.2}x smaller (J = {window}, J_P = {probe_window})",
            100.0 * ed.0,
            100.0 * ef.0,
            100.0 * ed.1,
            100.0 * ef.1
        );
        // The tail leaves out the mesh's band near c_s / (2h) (docs/fast-history.md): measured
        // 1.5e-3 to 6e-3 here; the errors against the analytic solution move by less than
        // 0.05 % of the static displacement.
        assert!(diff < 1e-2, "{col}: {diff:e}");
        assert!((ef.0 - ed.0).abs() < 5e-4 && (ef.1 - ed.1).abs() < 5e-4, "{col}: {ed:?} vs {ef:?}");
    }
    assert!(smaller > 1.3, "{smaller}");
    // A file of one history serves no case of the other, and says so.
    for (c, ops) in [(&fast_case, &direct_ops), (&direct_case, &fast_ops)] {
        let Err(e) = run(c, ops) else { panic!("not refused") };
        assert!(e.to_string().contains("bem.history"), "{e}");
    }
}

#[test]
fn fast_history_keys_are_checked() {
    let refused = |set: &[&str], key: &str| {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../data/cases/cavity-coupled-35cm.toml");
        let o: Vec<String> = set.iter().map(|s| s.to_string()).collect();
        let Err(e) = Case::load(&path, &o) else { panic!("{key}: not refused") };
        assert!(format!("{e:#}").contains(key), "{key}: {e:#}");
    };
    refused(&["bem.history_window=50"], "bem.history_window");
    refused(&[FAST, "bem.history_poles=0"], "bem.history_poles");
    refused(&[FAST, "bem.history_window=100", "bem.history_fit_lags=110"], "bem.history_fit_lags");
    refused(&[FAST, "bem.history_tol=-1"], "bem.history_tol");
    refused(&[FAST, "bem.history_stride=4"], "bem.history_stride");
    refused(&[DECIMATED, "bem.history_poles=8"], "bem.history_poles");
    refused(&[DECIMATED, "bem.history_stride=1"], "bem.history_stride");
    refused(&["bem.history_stride=4"], "bem.history_stride");
    refused(&[FAST, SINGLE], "bem.history_precision");
    refused(&[SINGLE], "bem.history_precision");
    refused(&[DECIMATED, "bem.history_precision=\"f16\""], "bem.history_precision");
    refused(&["bem.history_sum=\"products\""], "bem.history_sum");
    refused(&[DECIMATED, "bem.history_sum=\"dft\""], "bem.history_sum");
}

#[test]
fn a_bem_only_cavity_with_a_fast_history_keeps_its_accuracy_and_a_ringing_rod_is_refused() {
    use dem_runner::run::bem::run_bem;
    // 1.2 s at Δt = 2 ms (N = 600): J = 190 (the boundary's diameter) and J_P = 444 (to C).
    let set = ["time.dt=2e-3", "time.duration=1.2", "geometry.element_length=0.1"];
    let direct = run_bem(&case("cavity-bem.toml", &set)).unwrap();
    let fast = run_bem(&case("cavity-bem.toml", &[set[0], set[1], set[2], FAST])).unwrap();
    for col in ["A.ur", "C.ux"] {
        let diff = difference(&direct, &fast, col);
        let (ed, ef) = (error(&direct, col), error(&fast, col));
        eprintln!(
            "BEM-only cavity {col}: fast vs direct {diff:.2e}; RMS {:.3} / {:.3} %, max {:.3} / {:.3} % (direct / fast)",
            100.0 * ed.0,
            100.0 * ef.0,
            100.0 * ed.1,
            100.0 * ef.1
        );
        assert!(diff < 1e-2, "{col}: {diff:e}");
        assert!((ef.0 - ed.0).abs() < 5e-4 && (ef.1 - ed.1).abs() < 1e-3, "{col}: {ed:?} vs {ef:?}");
    }
    // A decimated history needs no decaying tail, only a band-limited one.
    let dec = run_bem(&case("cavity-bem.toml", &[set[0], set[1], set[2], DECIMATED])).unwrap();
    let single = run_bem(&case("cavity-bem.toml", &[set[0], set[1], set[2], DECIMATED, SINGLE])).unwrap();
    for col in ["A.ur", "C.ux"] {
        let (diff, single) = (difference(&direct, &dec, col), difference(&direct, &single, col));
        eprintln!("BEM-only cavity {col}: decimated vs direct {diff:.2e}, in single precision {single:.2e}");
        assert!(diff < 1e-5 && single < 1e-5, "{col}: {diff:e}, {single:e}");
    }
    // The rod's bounded BEM region rings on: no decaying tail stands for its weights (a fit
    // at Δt = 1e-5 s passed the tolerance and took the tip's RMS error from 2.4 to 372 %).
    for rod in [case("rod-bem.toml", &[FAST]), case("rod-coupled-regular-12.5cm.toml", &[FAST])] {
        let Err(e) = bem_assembler::store::build::problem_of(&rod) else { panic!("not refused") };
        assert!(e.to_string().contains("bem.history") && e.to_string().contains("bounded"), "{e}");
    }
}

#[test]
fn a_tail_that_grows_past_its_fitted_lags_is_refused() {
    // Fitted over fewer lags than the run: the tail of this cavity is mostly the mesh's band,
    // which real poles do not extrapolate (docs/fast-history.md).
    let c = case("cavity-coupled-35cm.toml", &["time.duration=3.0", FAST, "bem.history_fit_lags=1300"]);
    let Err(e) = assemble(&c, Wanted { g_and_h: false }, &|_| {}) else { panic!("not refused") };
    assert!(e.to_string().contains("bem.history_fit_lags"), "{e}");
}
