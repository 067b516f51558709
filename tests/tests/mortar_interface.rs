//! The non-conforming interface (issue 14, `bem_assembler::mortar`): BEM elements along the
//! coupled cavity's interface 2 and 4 times the particle spacing keep its accuracy against the
//! analytic solution and its energy balance, with 4.1 and 15.5 times smaller interface operators;
//! an element length below the spacing is the conforming interface bit for bit; a
//! non-conforming operator file runs as the operators in memory, resumes from a checkpoint,
//! and is refused for another element length.

use bem_assembler::coupled_problem::CoupledProblem;
use bem_assembler::operators::Wanted;
use bem_assembler::store::build::assemble;
use bemdem_model::case::Case;
use dem_runner::run::checkpoint::CheckpointPlan;
use dem_runner::run::{CouplingPath, RunOptions, run_case};

mod common;
use common::{energy_error, error};

/// The coupled cavity at D_ref = 20 cm: 63 interface particles about 0.2 m apart.
fn case(set: &[&str]) -> Case {
    common::case("cavity-coupled-20cm.toml", set)
}

#[test]
fn longer_bem_elements_on_the_interface_keep_the_cavitys_accuracy_and_energy_balance() {
    let conforming = run_case(&case(&["output.frames=60"]), &RunOptions::default()).unwrap();
    let base = energy_error(&conforming);
    let particles = CoupledProblem::generate(&case(&[])).unwrap().0.particles.len();
    for (set, shrink) in [
        (vec!["geometry.element_length=0.4"], 3.5),
        (vec!["geometry.element_length=0.8"], 12.0),
        // Sub-stepped Radau IIA with the default force: the march of docs/multirate.md.
        (
            vec![
                "geometry.element_length=0.4",
                "bem.cq=\"radau2\"",
                "bem.dt=3e-3",
                "bem.interface_force=\"average\"",
            ],
            3.5,
        ),
    ] {
        let mut all = set.clone();
        all.push("output.frames=60");
        let c = case(&all);
        let (cp, _) = CoupledProblem::generate(&c).unwrap();
        let nodes = cp.mortar.as_ref().expect("non-conforming").bem_nodes;
        // The interface sequence S^(k) is (2 n_B)^2 per weight instead of (2 n_D)^2.
        let ratio = (particles as f64 / nodes as f64).powi(2);
        assert!(cp.bem.mesh.node_count() == nodes && ratio >= shrink, "{set:?}: {nodes} nodes, ×{ratio:.1}");
        let r = run_case(&c, &RunOptions::default()).unwrap();
        for col in ["A.ur", "B.ur", "C.ux"] {
            let (a, b) = (error(&conforming, col), error(&r, col));
            eprintln!(
                "{set:?} ({nodes} BEM nodes for {particles} particles): {col} RMS {:.3} % max {:.3} % (conforming {:.3} / {:.3} %)",
                100.0 * b.0,
                100.0 * b.1,
                100.0 * a.0,
                100.0 * a.1
            );
            // The bound: max errors at most 1 % (of the static wall displacement) above.
            assert!(b.1 <= a.1 + 0.01 && b.0 <= a.0 + 0.005, "{set:?} {col}: {b:?} against {a:?}");
        }
        // P^T keeps the power at the interface: the energy balance holds as it does conforming.
        let e = energy_error(&r);
        eprintln!(
            "{set:?}: energy residual {:.3} % of the work (conforming {:.3} %)",
            100.0 * e,
            100.0 * base
        );
        assert!(e < 0.005 && e < 1.5 * base + 1e-4, "{e} against {base}");
    }
}

#[test]
fn an_element_length_below_the_particle_spacing_is_the_conforming_interface_bit_for_bit() {
    let set = ["time.duration=0.1", "output.frames=0"];
    let conforming = run_case(&case(&set), &RunOptions::default()).unwrap();
    let mut short = set.to_vec();
    short.push("geometry.element_length=0.1");
    let c = case(&short);
    assert!(CoupledProblem::generate(&c).unwrap().0.mortar.is_none());
    let r = run_case(&c, &RunOptions::default()).unwrap();
    assert_eq!(r.rows, conforming.rows);
}

#[test]
fn a_non_conforming_operator_file_runs_as_in_memory_resumes_and_refuses_another_element_length() {
    let dir = tempfile::tempdir().unwrap();
    let set = [
        "time.duration=0.1",
        "output.frames=10",
        "geometry.element_length=0.4",
        "bem.interface_force=\"average\"",
    ];
    let c = case(&set);
    let built = assemble(&c, Wanted { g_and_h: true }, &|_| {}).unwrap();
    let ops = dir.path().join("ops.h5");
    built.write(&ops, &c).unwrap();
    let with_file =
        |c: &Case, extra: RunOptions| run_case(c, &RunOptions { operators: Some(ops.clone()), ..extra });
    let memory = run_case(&c, &RunOptions::default()).unwrap();
    let file = with_file(&c, RunOptions::default()).unwrap();
    assert_eq!(file.rows, memory.rows);
    // Checkpoint at step 40, resume: the same rows and frames.
    let ckpt = dir.path().join("ck.h5");
    let plan = CheckpointPlan { every: 40, path: ckpt.clone() };
    let whole = with_file(&c, RunOptions { checkpoint: Some(plan), ..Default::default() }).unwrap();
    let resumed = with_file(&c, RunOptions { resume: Some(ckpt), ..Default::default() }).unwrap();
    assert_eq!((&resumed.rows, &resumed.times), (&whole.rows, &whole.times));
    for (a, b) in resumed.frames.iter().zip(&whole.frames) {
        assert_eq!((a.step, &a.position, a.energy.into_bem), (b.step, &b.position, b.energy.into_bem));
    }
    // Another element length is another BEM mesh: refused by the geometry's fingerprint.
    let mut other = set.to_vec();
    other[2] = "geometry.element_length=0.8";
    let err = with_file(&case(&other), RunOptions::default()).unwrap_err().to_string();
    assert!(err.contains("geometry") && err.contains("ops.h5"), "{err}");
    // A sub-stepped Radau IIA march keeps its forces on the BEM nodes and the motion on the
    // particles: it resumes bit for bit as well.
    let mut staged = set.to_vec();
    staged.extend(["bem.cq=\"radau2\"", "bem.dt=3e-3"]);
    let c3 = case(&staged);
    let ckpt3 = dir.path().join("ck3.h5");
    let plan = CheckpointPlan { every: 45, path: ckpt3.clone() };
    let whole = run_case(&c3, &RunOptions { checkpoint: Some(plan), ..Default::default() }).unwrap();
    let resumed = run_case(&c3, &RunOptions { resume: Some(ckpt3), ..Default::default() }).unwrap();
    assert_eq!((&resumed.rows, &resumed.times), (&whole.rows, &whole.times));
    // The paper's path couples one particle per BEM node.
    let err = with_file(&c, RunOptions { coupling: CouplingPath::Paper, ..Default::default() })
        .unwrap_err()
        .to_string();
    assert!(err.contains("--coupling paper") && err.contains("non-conforming"), "{err}");
}
