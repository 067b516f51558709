//! A BEM mesh from Gmsh (issue 14, `geometry.mesh`): the paper's cavity meshed by Gmsh
//! (data/cases/meshes/make-meshes.py, 126 line elements on r = 1 m, Physical Curve "inner")
//! is as accurate against the analytic solution as the built-in circle of the same element
//! count, and the ASCII and binary MSH 4.1 files give the same mesh (to the 16 digits Gmsh
//! writes in ASCII).

use bemdem_model::case::{Case, Geometry};
use dem_runner::analytic::{case_solution, normalised_errors};
use dem_runner::run::bem::run_bem;
use std::path::Path;

fn case(name: &str, set: &[&str]) -> Case {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../data/cases").join(name);
    let o: Vec<String> = set.iter().map(|s| s.to_string()).collect();
    Case::load(&path, &o).unwrap()
}

#[test]
fn a_gmsh_cavity_is_as_accurate_as_the_built_in_circle() {
    let circle = case("cavity-bem.toml", &[]);
    let meshed = case("cavity-bem-gmsh.toml", &[]);
    let Geometry::Domain { holes, edge_names, .. } = &meshed.geometry else { panic!("a domain") };
    assert_eq!((holes.len(), holes[0].len()), (1, 126));
    assert!(edge_names[0].iter().all(|n| n == "inner"));
    let (g, c) = (run_bem(&meshed).unwrap(), run_bem(&circle).unwrap());
    let (exact, scale) = case_solution(&circle, &g.times).unwrap();
    for (k, col) in g.columns.iter().enumerate() {
        let ex: Vec<f64> = exact.iter().map(|r| r[k]).collect();
        let (rms, max) = normalised_errors(&g.rows.iter().map(|r| r[k]).collect::<Vec<_>>(), &ex, scale);
        let (rms_c, max_c) = normalised_errors(&c.rows.iter().map(|r| r[k]).collect::<Vec<_>>(), &ex, scale);
        eprintln!(
            "{col}: Gmsh mesh RMS {:.3} % max {:.3} %, built-in circle {:.3} % / {:.3} %",
            100.0 * rms,
            100.0 * max,
            100.0 * rms_c,
            100.0 * max_c
        );
        assert!(rms <= rms_c + 5e-4 && max <= max_c + 5e-4, "{col}");
    }
}

#[test]
fn the_ascii_and_binary_gmsh_files_give_the_same_mesh() {
    let ascii = case("cavity-bem-gmsh.toml", &[]);
    let binary = case("cavity-bem-gmsh.toml", &["geometry.mesh=\"meshes/cavity-r1-binary.msh\""]);
    let loops = |c: &Case| match &c.geometry {
        Geometry::Domain { holes, edge_names, .. } => (holes.clone(), edge_names.clone()),
        _ => panic!("a domain"),
    };
    let (a, b) = (loops(&ascii), loops(&binary));
    let worst =
        a.0.iter()
            .flatten()
            .flatten()
            .zip(b.0.iter().flatten().flatten())
            .map(|(x, y)| (x - y).abs())
            .fold(0.0, f64::max);
    assert!(a.0.len() == b.0.len() && a.0[0].len() == b.0[0].len() && worst < 1e-15, "{worst:e}");
    assert_eq!(a.1, b.1);
    // The resolved case names the file it read and carries its loops: it reads back without it.
    let again = Case::from_toml(&binary.to_toml(), &[]).unwrap();
    assert_eq!(loops(&again), b);
}

#[test]
fn element_length_sets_a_coupled_meshs_interface_and_is_refused_for_a_bem_only_mesh() {
    let c = case("tunnel-horseshoe-gmsh.toml", &["geometry.element_length=0.5"]);
    let (cp, _) = bem_assembler::coupled_problem::CoupledProblem::generate(&c).unwrap();
    let m = cp.mortar.expect("a non-conforming interface");
    assert!(m.bem_nodes < m.particles && cp.bem.mesh.node_count() == m.bem_nodes, "{m:?}");
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../data/cases/cavity-bem-gmsh.toml");
    let e = Case::load(&path, &["geometry.element_length=0.1".into()]).unwrap_err().to_string();
    assert!(e.contains("geometry.element_length") && e.contains("BEM-only mesh"), "{e}");
}
