//! BEM-only runs against the analytic solutions (DESIGN §10), and the operator file round
//! trip: build -> write -> map -> run gives the run of operators built in memory, bitwise.

use bem_assembler::operators::Wanted;
use bem_assembler::problem::BemProblem;
use bem_assembler::store::operator_file::write;
use bemdem_model::case::Case;
use dem_runner::output::probes_csv;
use dem_runner::run::RunResult;
use dem_runner::run::bem::{run_bem, run_bem_from_file};
use std::path::Path;

fn case(name: &str, overrides: &[&str]) -> Case {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../data/cases").join(name);
    let o: Vec<String> = overrides.iter().map(|s| s.to_string()).collect();
    Case::load(&path, &o).unwrap()
}

fn error_of<'a>(r: &'a RunResult, column: &str) -> &'a dem_runner::run::ProbeError {
    r.errors.iter().find(|e| e.column == column).unwrap()
}

fn assert_cavity(r: &RunResult, label: &str) {
    for col in ["A.ur", "C.ux"] {
        let e = error_of(r, col);
        eprintln!("{label} {col}: RMS {:.3} %, max {:.3} %", 100.0 * e.rms, 100.0 * e.max);
        assert!(e.max <= 0.02 && e.rms <= 0.005, "{label} {col}: RMS {}, max {}", e.rms, e.max);
    }
}

#[test]
fn cavity_step_and_pulse_match_the_analytic_solution_for_two_poisson_ratios() {
    // Element 0.1 m (63 nodes), Δt = 1 ms, 0-0.6 s. The committed case uses 0.05 m.
    for (label, extra) in [
        ("nu 0 step", vec![]),
        ("nu 0.3 step", vec!["material.poisson=0.3"]),
        ("nu 0 pulse 10 ms", vec!["load.history=pulse", "load.duration=0.01"]),
        ("nu 0.3 pulse 10 ms", vec!["material.poisson=0.3", "load.history=pulse", "load.duration=0.01"]),
    ] {
        let mut o = vec!["geometry.element_length=0.1"];
        o.extend(extra);
        let r = run_bem(&case("cavity-bem.toml", &o)).unwrap();
        assert_eq!(r.columns, ["A.ur", "C.ux", "C.uy"]);
        assert_cavity(&r, label);
    }
}

#[test]
fn cavity_error_in_time_step_is_first_order_for_a_step_load() {
    // The Heaviside load jumps at t = 0: CQ-BDF2 is then first order at the wave front (the
    // largest error), second order away from it. Max error of A over Δt = 4, 2, 1 ms.
    let max: Vec<f64> = ["4e-3", "2e-3", "1e-3"]
        .iter()
        .map(|dt| {
            let dt_set = format!("time.dt={dt}");
            let r = run_bem(&case("cavity-bem.toml", &["geometry.element_length=0.1", &dt_set])).unwrap();
            error_of(&r, "A.ur").max
        })
        .collect();
    let orders: Vec<f64> = max.windows(2).map(|w| (w[0] / w[1]).log2()).collect();
    eprintln!("cavity A max error vs Δt = 4, 2, 1 ms: {max:?}, observed orders {orders:?}");
    assert!(orders.iter().all(|&p| (0.8..1.3).contains(&p)), "orders {orders:?}");
}

#[test]
fn cavity_error_in_element_length_is_second_order() {
    // RMS error of A over 0-0.3 s at Δt = 0.5 ms (small enough for the mesh error to lead)
    // for elements of 0.2 and 0.1 m. (0.05 m, too slow for the suite, gives order 1.6 more.)
    let rms: Vec<f64> = ["0.2", "0.1"]
        .iter()
        .map(|h| {
            let h_set = format!("geometry.element_length={h}");
            let r =
                run_bem(&case("cavity-bem.toml", &[&h_set, "time.dt=5e-4", "time.duration=0.3"])).unwrap();
            error_of(&r, "A.ur").rms
        })
        .collect();
    let order = (rms[0] / rms[1]).log2();
    eprintln!("cavity A RMS error vs element length 0.2, 0.1 m: {rms:?}, observed order {order:.2}");
    assert!(order > 1.7, "order {order}");
}

#[test]
fn bem_rod_end_matches_the_exact_1d_solution() {
    // The committed case: BDF2 at 2.5e-6 s on 1/24 m elements, measured 0.687 / 4.377 %
    // (0.735 / 4.870 % on the 0.0625 m elements it had before stop 36).
    let r = run_bem(&case("rod-bem.toml", &[])).unwrap();
    let e = error_of(&r, "tip.ux");
    eprintln!("BEM rod tip: RMS {:.3} %, max {:.3} %", 100.0 * e.rms, 100.0 * e.max);
    assert!(e.rms <= 0.01 && e.max <= 0.05, "RMS {}, max {}", e.rms, e.max);
}

#[test]
fn operators_from_the_file_give_the_in_memory_run_bitwise_and_a_mismatch_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("ops.h5");
    let c = case("cavity-bem.toml", &["geometry.element_length=0.2", "time.duration=0.05"]);
    let problem = BemProblem::from_case(&c).unwrap();
    let ops = problem.operators(Wanted { g_and_h: true }, &|_| {}).unwrap();
    write(&path, &problem, None, &ops, &c.to_toml()).unwrap();
    assert!(!dir.path().join("ops.h5.tmp").exists());
    let from_file = run_bem_from_file(&c, &path).unwrap();
    let in_memory = run_bem(&c).unwrap();
    assert_eq!(probes_csv(&from_file), probes_csv(&in_memory));
    // Two load cases on one file: another magnitude and history run against it.
    let other = case(
        "cavity-bem.toml",
        &[
            "geometry.element_length=0.2",
            "time.duration=0.05",
            "load.magnitude=2e3",
            "load.history=pulse",
            "load.duration=0.01",
        ],
    );
    assert!(run_bem_from_file(&other, &path).is_ok());
    // What the operators depend on is checked, and named.
    for (set, field) in [
        ("time.dt=2e-3", "time.dt"),
        ("material.young=2e5", "material.young"),
        ("geometry.element_length=0.25", "geometry"),
    ] {
        let bad = case("cavity-bem.toml", &["geometry.element_length=0.2", "time.duration=0.05", set]);
        let e = run_bem_from_file(&bad, &path).unwrap_err().to_string();
        assert!(e.contains(field) && e.contains("ops.h5"), "{set}: {e}");
    }
    // A truncated file is an error, not a panic.
    let cut = dir.path().join("cut.h5");
    let bytes = std::fs::read(&path).unwrap();
    std::fs::write(&cut, &bytes[..bytes.len() / 3]).unwrap();
    let e = run_bem_from_file(&c, &cut).unwrap_err().to_string();
    assert!(e.contains("cut.h5"), "{e}");
}

#[test]
fn point_probes_on_the_boundary_are_refused() {
    let e =
        BemProblem::from_case(&case("cavity-bem.toml", &["probe.1.at=[1.0, 0.0]"])).unwrap_err().to_string();
    assert!(e.starts_with("probe[1].at:") && e.contains("boundary"), "{e}");
    let e =
        BemProblem::from_case(&case("cavity-bem.toml", &["probe.1.at=[0.2, 0.0]"])).unwrap_err().to_string();
    assert!(e.contains("outside"), "{e}");
}

#[test]
fn paper_path_with_g_and_h_agrees_with_the_condensed_stiffness_path() {
    use bem_assembler::march::{Prescribed, march, march_paper};
    // The rod (mixed: fixed end, free sides, loaded end) and the cavity (Neumann), with a
    // tight contour (eps 1e-14) so that both paths are accurate to about 1e-7.
    for (file, sets) in [
        (
            "rod-bem.toml",
            vec!["geometry.element_length=0.125", "time.dt=1e-5", "time.duration=1e-3", "bem.cq_eps=1e-14"],
        ),
        ("cavity-bem.toml", vec!["geometry.element_length=0.2", "time.duration=0.1", "bem.cq_eps=1e-14"]),
    ] {
        let c = case(file, &sets);
        let problem = BemProblem::from_case(&c).unwrap();
        let ops = problem.operators(Wanted { g_and_h: true }, &|_| {}).unwrap();
        let kinds = dem_runner::run::bem::kinds(&problem.mesh);
        // A smooth-in-time load on the loaded boundary's nodes (any force vector will do).
        let steps = problem.contour.steps;
        let load = |n: usize, v: &mut [f64]| {
            let g = (n as f64 / steps as f64 * 3.0).sin();
            for (i, x) in v.iter_mut().enumerate() {
                *x = if kinds[i] == Prescribed::Force { g * ((i % 7) as f64 - 3.0) } else { 0.0 };
            }
        };
        let fast = march(ops.stiffness.view().into(), None, &kinds, steps, load).unwrap();
        let (g, h) = ops.g_and_h.as_ref().unwrap();
        let (paper, _) =
            march_paper(g.view(), h.view(), &ops.traction_to_force, &kinds, steps, load).unwrap();
        let scale = fast.iter().flatten().fold(0.0f64, |a, &b| a.max(b.abs()));
        let diff =
            fast.iter().flatten().zip(paper.iter().flatten()).fold(0.0f64, |a, (x, y)| a.max((x - y).abs()));
        eprintln!("{file}: paper vs fast path, max difference {:.2e} of max |u|", diff / scale);
        // Measured: 7.2e-7 (rod), 5.5e-8 (cavity). Before the Gauss orders were fixed per
        // contour the rod gave 5e-5 whatever eps (see the next test).
        assert!(diff <= 2e-6 * scale, "{file}: {diff:e} of {scale:e}");
    }
}

/// max over k of |sum_i G^(i) X^(k-i) - H^(k)| / max |H^(0)|, X^(k) = N^-1 S^(k) the weights of
/// G^-1 H, for the cavity at contour tolerance `eps`.
fn product_identity_residual(eps: &str) -> f64 {
    use nalgebra::DMatrix;
    let c = case(
        "cavity-bem.toml",
        &["geometry.element_length=0.2", "time.duration=0.2", &format!("bem.cq_eps={eps}")],
    );
    let problem = BemProblem::from_case(&c).unwrap();
    let ops = problem.operators(Wanted { g_and_h: true }, &|_| {}).unwrap();
    let (g, h) = ops.g_and_h.as_ref().unwrap();
    let at = |v: bem_assembler::march::StackView<'_>, k: usize| {
        DMatrix::from_row_slice(v.rows, v.cols, v.matrix(k))
    };
    let n = 2 * problem.mesh.node_count();
    let n_lu = DMatrix::from_row_slice(n, n, &ops.traction_to_force).lu();
    let steps = ops.stiffness.view().len();
    let x: Vec<DMatrix<f64>> =
        (0..steps).map(|k| n_lu.solve(&at(ops.stiffness.view(), k)).unwrap()).collect();
    let gs: Vec<DMatrix<f64>> = (0..steps).map(|k| at(g.view(), k)).collect();
    let h0 = at(h.view(), 0).amax();
    (0..steps)
        .map(|k| {
            let sum = (0..=k).fold(-at(h.view(), k), |acc, i| acc + &gs[i] * &x[k - i]);
            sum.amax() / h0
        })
        .fold(0.0, f64::max)
}

#[test]
fn cq_weights_of_g_h_and_g_inv_h_obey_the_product_rule_to_the_contour_error() {
    // CQ weights of analytic functions multiply like the functions: G(s) X(s) = H(s) gives
    // sum_i G^(i) X^(k-i) = H^(k) up to the contour's aliasing, about sqrt(eps). This holds
    // only if G(s) and H(s) are analytic in s as assembled: Gauss orders that changed with |s|
    // made them piecewise and left a 1e-6 residual at any eps. Measured here: 2.55e-5 at
    // 1e-8, 2.55e-8 at 1e-14; with the old orders 2.55e-5 and 8.7e-7.
    let (loose, tight) = (product_identity_residual("1e-8"), product_identity_residual("1e-14"));
    eprintln!("product rule residual: {loose:.2e} at eps 1e-8, {tight:.2e} at eps 1e-14");
    assert!(loose < 1e-3, "{loose:e}");
    assert!(tight < loose / 300.0, "residual does not follow sqrt(eps): {loose:e} -> {tight:e}");
}

/// Runge-Kutta CQ (issue 13, BEM-only part): Radau IIA at four times BDF2's step.
#[test]
fn radau_iia_at_a_four_times_larger_step_beats_bdf2() {
    // The rod over three periods at Δt = 1e-5 s. Issue 13's line on the committed case (1/24 m
    // elements, β = 1.24): max <= 4 %, RMS <= 0.45 %. Measured 0.438 / 3.810 %; CQ of the exact
    // transfer function gives 0.33 / 3.15 %: the mesh's part is 0.11 of the 0.12 % left.
    let run = |cq: &str, dt: &str, sets: &[&str]| {
        let (cq_set, dt_set) = (format!("bem.cq={cq}"), format!("time.dt={dt}"));
        let sets: Vec<&str> =
            [cq_set.as_str(), dt_set.as_str()].into_iter().chain(sets.iter().copied()).collect();
        let r = run_bem(&case("rod-bem.toml", &sets)).unwrap();
        let e = error_of(&r, "tip.ux").clone();
        eprintln!("rod {cq} at {dt} s {sets:?}: RMS {:.3} %, max {:.3} %", 100.0 * e.rms, 100.0 * e.max);
        e
    };
    let committed = run("radau2", "1e-5", &[]);
    assert!(committed.rms <= 0.0045 && committed.max <= 0.04, "radau2 on the committed mesh: {committed:?}");
    // The schemes side by side on 0.0625 m elements (β = 0.83), where BDF2 is 2.39 / 10.5 %.
    let coarse_mesh = "geometry.element_length=0.0625";
    let (r2, r3, b2) = (
        run("radau2", "1e-5", &[coarse_mesh]),
        run("radau3", "1e-5", &[coarse_mesh]),
        run("bdf2", "1e-5", &[coarse_mesh]),
    );
    assert!(r2.rms <= 0.006 && r2.max <= 0.047, "radau2: {r2:?}");
    assert!(r3.rms <= 0.005 && r3.max <= 0.03, "radau3: {r3:?}");
    assert!(r2.rms < b2.rms / 4.0 && r2.max < b2.max / 2.0, "radau2 {r2:?} vs bdf2 {b2:?}");
    // The finer mesh is what took radau2 under the line: the error falls with the element.
    assert!(committed.rms < r2.rms - 0.0008, "{committed:?} vs {r2:?}");
    // Time convergence, loosely (the spatial error floors it near 0.45 %).
    let coarse = run("radau2", "4e-5", &[coarse_mesh]);
    let mid = run("radau2", "2e-5", &[coarse_mesh]);
    assert!(coarse.rms / mid.rms > 1.7, "{coarse:?} {mid:?}");
}

#[test]
fn radau_iia_cavity_at_4_ms_and_its_operator_file() {
    // Element 0.1 m (63 nodes), Δt = 4 ms, 0-0.6 s: 150 steps of 2-stage blocks.
    let c = case("cavity-bem.toml", &["geometry.element_length=0.1", "bem.cq=radau2", "time.dt=4e-3"]);
    let r = run_bem(&c).unwrap();
    // On this mesh the spatial error dominates: radau2 at 4 ms matches BDF2 at 1 ms. (On the
    // committed 0.05 m mesh: A 0.082 / 0.109 %, C 0.074 / 0.769 %; BDF2 at 1 ms 0.172 / 0.658,
    // 0.108 / 0.925 %.)
    let bdf = run_bem(&case("cavity-bem.toml", &["geometry.element_length=0.1"])).unwrap();
    for col in ["A.ur", "C.ux"] {
        let (e, b) = (error_of(&r, col), error_of(&bdf, col));
        eprintln!(
            "cavity {col}: radau2 4 ms RMS {:.3} %, max {:.3} %; bdf2 1 ms RMS {:.3} %, max {:.3} %",
            100.0 * e.rms,
            100.0 * e.max,
            100.0 * b.rms,
            100.0 * b.max
        );
        assert!(e.rms <= b.rms + 0.0005 && e.max <= b.max + 0.001, "{col}: {e:?} vs {b:?}");
        assert!(e.max <= 0.01, "{col}: max {}", e.max);
    }
    // The operator file records the scheme and stage blocks; the mapped run is the same.
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("ops.h5");
    let problem = BemProblem::from_case(&c).unwrap();
    let ops = problem.operators(Wanted { g_and_h: true }, &|_| {}).unwrap();
    assert!(ops.g_and_h.is_none(), "no G, H for a Runge-Kutta scheme");
    assert_eq!(ops.stiffness.rows, 2 * 2 * problem.mesh.node_count());
    write(&path, &problem, None, &ops, &c.to_toml()).unwrap();
    // It stores W_0..W_149 of S and P, the lags the 150 steps' stage levels read (no W_150).
    let h5 = hdf5::File::open(&path).unwrap();
    for name in ["cq/S", "cq/P"] {
        assert_eq!(h5.dataset(name).unwrap().shape()[0], 150, "{name}");
    }
    drop(h5);
    let from_file = run_bem_from_file(&c, &path).unwrap();
    assert_eq!(probes_csv(&from_file), probes_csv(&r));
    // A file of an older build, which stored W_150 too, is refused, saying to rebuild it.
    let mut older = ops;
    older.contour.steps += 1;
    let old_path = dir.path().join("old.h5");
    write(&old_path, &problem, None, &older, &c.to_toml()).unwrap();
    let e = run_bem_from_file(&c, &old_path).unwrap_err().to_string();
    assert!(e.contains("[151, ") && e.contains("rebuild it"), "{e}");
    // A case with another scheme is refused, naming bem.cq.
    let bdf = case("cavity-bem.toml", &["geometry.element_length=0.1", "time.dt=4e-3"]);
    let e = run_bem_from_file(&bdf, &path).unwrap_err().to_string();
    assert!(e.contains("bem.cq") && e.contains("radau2") && e.contains("bdf2"), "{e}");
    // Coupled cases take the Radau schemes too (tests/coupled_multirate.rs runs them); an
    // unknown scheme is refused.
    let coupled = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../data/cases/cavity-coupled-35cm.toml"),
    )
    .unwrap();
    assert!(Case::from_toml(&coupled, &["bem.cq=radau2".into()]).is_ok());
    let e = Case::from_toml(&coupled, &["bem.cq=radau9".into()]).unwrap_err().to_string();
    assert!(e.contains("bem.cq") || e.contains("radau9"), "{e}");
}
