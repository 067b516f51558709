//! A BEM step of k DEM steps, and Radau IIA in coupled runs (issue 13): the coupled cavity
//! keeps its accuracy against the analytic solution and its energy balance when the BEM steps
//! 4 DEM steps at a time (BDF2) or 3 (Radau IIA, 2 stages); `bem.dt = "auto"` picks k from β;
//! a sub-stepped run resumes from a checkpoint bit for bit; wrong `bem.dt` values and operator
//! files of another BEM step are refused by name.

use bem_assembler::coupled_problem::CoupledProblem;
use bem_assembler::operators::Wanted;
use bem_assembler::store::build::assemble;
use bemdem_model::case::Case;
use dem_runner::run::{RunOptions, run_case};
use std::path::Path;

mod common;
use common::{energy_error, error};

fn case(set: &[&str]) -> Case {
    common::case("cavity-coupled-20cm.toml", set)
}

#[test]
fn a_bem_step_of_several_dem_steps_keeps_the_cavitys_accuracy_and_energy_balance() {
    let paper = run_case(&case(&["output.frames=60"]), &RunOptions::default()).unwrap();
    let base = energy_error(&paper);
    for (cq, dt, k) in [("bdf2", "4e-3", 4), ("radau2", "3e-3", 3)] {
        let r = run_case(
            &case(&["output.frames=60", &format!("bem.cq=\"{cq}\""), &format!("bem.dt={dt}")]),
            &RunOptions::default(),
        )
        .unwrap();
        let step = r.stats.bem_step.clone().unwrap();
        assert_eq!((step.substeps, step.cq.as_str()), (k, cq));
        // One BEM level per k DEM steps: the probe rows are at the BEM's levels.
        assert_eq!(r.times.len(), 600 / k + 1);
        // Each step agreed after at most a few passes of its sub-steps.
        assert_eq!(step.unconverged_steps, 0, "{step:?}");
        assert!(step.passes <= 3 * 600 / k, "{step:?}");
        for col in ["A.ur", "B.ur", "C.ux"] {
            let (a, b) = (error(&paper, col), error(&r, col));
            eprintln!(
                "{cq} Δt_B = {dt}: {col} RMS {:.3} % max {:.3} % (k = 1 BDF2: {:.3} / {:.3} %)",
                100.0 * b.0,
                100.0 * b.1,
                100.0 * a.0,
                100.0 * a.1
            );
            assert!(b.0 <= a.0 + 0.001 && b.1 <= a.1 + 0.003, "{cq} {col}: {b:?} against {a:?}");
        }
        let e = energy_error(&r);
        eprintln!("{cq}: energy residual {:.3} % of the work (k = 1: {:.3} %)", 100.0 * e, 100.0 * base);
        assert!(e < 0.005 && e < 1.5 * base, "{e} against {base}");
    }
}

#[test]
fn auto_picks_the_smallest_k_whose_beta_reaches_the_schemes_floor() {
    for (cq, expect) in [("bdf2", 4), ("radau2", 9)] {
        let c = case(&["bem.dt=\"auto\"", &format!("bem.cq=\"{cq}\"")]);
        let (cp, _) = CoupledProblem::generate(&c).unwrap();
        let step = cp.step;
        let floor = c.bem.cq.beta_floor();
        let beta_d = step.beta / step.substeps as f64;
        eprintln!("{cq}: β_D = {beta_d:.4}, k = {}, β_B = {:.3} (floor {floor})", step.substeps, step.beta);
        assert!(step.auto && step.substeps == expect, "{step:?}");
        assert!(
            step.beta >= floor && beta_d * (step.substeps - if cq == "bdf2" { 1 } else { 3 }) as f64 <= floor
        );
        let steps = (600.0 / expect as f64).round() as usize;
        assert!(
            (cp.bem.contour.dt / (expect as f64 * 1e-3) - 1.0).abs() < 1e-12 && cp.bem.contour.steps == steps
        );
    }
    // "dem" keeps the paper's step whatever time.dt is.
    let (cp, _) = CoupledProblem::generate(&case(&["time.dt=5e-4"])).unwrap();
    assert_eq!((cp.step.substeps, cp.bem.contour.dt), (1, 5e-4));
}

#[test]
fn a_sub_stepped_run_resumes_from_its_checkpoint_bit_for_bit() {
    let dir = tempfile::tempdir().unwrap();
    let ckpt = dir.path().join("ck.h5");
    // "average" keeps the last step's interpolated force at t_N - Δt_D as well.
    let c =
        case(&["time.duration=0.2", "bem.dt=4e-3", "output.frames=20", "bem.interface_force=\"average\""]);
    let plan = dem_runner::run::checkpoint::CheckpointPlan { every: 90, path: ckpt.clone() };
    let whole = run_case(&c, &RunOptions { checkpoint: Some(plan), ..Default::default() }).unwrap();
    // The last checkpoint due was passed at DEM step 180 (BEM level 45 ends at 180).
    let step = hdf5::File::open(&ckpt).unwrap().attr("step").unwrap().read_scalar::<u64>().unwrap();
    assert_eq!(step, 180);
    let resumed = run_case(&c, &RunOptions { resume: Some(ckpt), ..Default::default() }).unwrap();
    assert_eq!(resumed.rows, whole.rows);
    assert_eq!(resumed.times, whole.times);
    assert_eq!(resumed.frames.len(), whole.frames.len());
    for (a, b) in resumed.frames.iter().zip(&whole.frames) {
        assert_eq!((a.step, &a.position, a.energy.into_bem), (b.step, &b.position, b.energy.into_bem));
    }
}

#[test]
fn a_radau_file_stores_the_lags_its_march_reads_and_runs_as_in_memory() {
    // Radau IIA at Δt_B = 4 ms over 0.2 s: 50 BEM steps, whose stage levels U_0..U_49 read
    // W_0..W_49 of S and P; a BDF2 file of the same steps keeps omega_0..=omega_50.
    let dir = tempfile::tempdir().unwrap();
    for (cq, lags) in [("radau2", 50), ("bdf2", 51)] {
        let c = case(&["time.duration=0.2", "bem.dt=4e-3", &format!("bem.cq=\"{cq}\""), "output.frames=0"]);
        let file = dir.path().join(format!("{cq}.h5"));
        assemble(&c, Wanted { g_and_h: false }, &|_| {}).unwrap().write(&file, &c).unwrap();
        let h5 = hdf5::File::open(&file).unwrap();
        for name in ["cq/S", "cq/P"] {
            assert_eq!(h5.dataset(name).unwrap().shape()[0], lags, "{cq} {name}");
        }
        drop(h5);
        let in_memory = run_case(&c, &RunOptions::default()).unwrap();
        let from_file = run_case(&c, &RunOptions { operators: Some(file), ..Default::default() }).unwrap();
        assert!(in_memory.columns.iter().any(|c| c == "C.ux"), "an internal point reads P");
        assert!(from_file.rows == in_memory.rows, "{cq}: a run from the file differs from one in memory");
    }
}

#[test]
fn wrong_bem_steps_and_operator_files_of_another_step_are_refused_by_name() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../data/cases/cavity-coupled-20cm.toml");
    for (set, key, says) in [
        ("bem.dt=1.5e-3", "bem.dt", "whole multiple of time.dt"),
        ("bem.dt=\"often\"", "bem.dt", "\"auto\" or \"dem\""),
        ("bem.cq=\"radau4\"", "bem.cq", "radau4"),
        ("bem.interface_force=\"middle\"", "bem.interface_force", "middle"),
    ] {
        let e = Case::load(&path, &[set.to_string()]).unwrap_err().to_string();
        assert!(e.contains(key) && e.contains(says), "{set}: {e}");
    }
    // An operator file of Δt_B = 4 ms against a case stepping its BEM at 2 ms.
    let dir = tempfile::tempdir().unwrap();
    let built = case(&["time.duration=0.1", "bem.dt=4e-3"]);
    let ops = assemble(&built, Wanted { g_and_h: false }, &|_| {}).unwrap();
    let file = dir.path().join("ops.h5");
    ops.write(&file, &built).unwrap();
    let other = case(&["time.duration=0.1", "bem.dt=2e-3"]);
    let e = run_case(&other, &RunOptions { operators: Some(file), ..Default::default() })
        .unwrap_err()
        .to_string();
    assert!(e.contains("bem.dt") && e.contains("0.004") && e.contains("0.002"), "{e}");
}
