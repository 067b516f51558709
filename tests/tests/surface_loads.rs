//! Loads on the BEM side of a coupled case (issue 14): a load on the free surface reaches the
//! interface through its response L^(k) = CQ weights of S_IF S_FF^-1 b, and the probes through
//! Q^(k) = P_F S_FF^-1 b ([`bem_assembler::operators::LoadResponse`]).
//!
//! - The response against the BEM alone with the interface held: the same half-plane marched
//!   with the ring's nodes fixed gives the ring's reactions and the probes' motion, which the
//!   convolutions of L and Q with the load must reproduce (BDF2 and Radau IIA stage blocks),
//!   to the CQ contour's accuracy (and closer as its eps falls).
//! - End to end: a strip load on the surface over a tunnel whose surrounding rock is DEM,
//!   against the same half-plane with the tunnel alone (BEM only).
//! - The refusals: the paper's path, and an operator file built for other surface loads.

use bem_assembler::assembly::traction_to_force;
use bem_assembler::boundary_load::{load_levels, unit_nodal_forces};
use bem_assembler::history::full_convolution;
use bem_assembler::march::{Prescribed, march, stage_ends};
use bem_assembler::operators::{Condensation, Target, Wanted};
use bem_assembler::problem::BemProblem;
use bem_assembler::traction_space::TractionSpace;
use bemdem_model::case::Case;
use dem_runner::run::bem::run_bem;
use dem_runner::run::{CouplingPath, RunOptions, run_dem};

mod common;

/// The largest |a - b| over the largest |b|, over every level and entry.
fn relative_gap(a: &[Vec<f64>], b: &[Vec<f64>]) -> f64 {
    assert_eq!(a.len(), b.len());
    let scale = b.iter().flatten().fold(0.0f64, |m, x| m.max(x.abs()));
    let gap =
        a.iter().zip(b).flat_map(|(x, y)| x.iter().zip(y).map(|(p, q)| (p - q).abs())).fold(0.0, f64::max);
    assert!(scale > 0.0);
    gap / scale
}

/// A half-plane (surface |x| < 6 m, the strip |x| < 0.5 m loaded by a 1 kPa step) with a hole
/// of radius 1 m at depth 4 m named `ring` (held by the test); probes on the surface at x = 2 m and in the
/// ground at (0, -6). E = 1e5 Pa, ν = 0.25, ρ = 1000 kg/m³ (c_p = 11 m/s), 0.3 s.
fn held_ring_case(cq: &str, dt: f64, eps: f64) -> Case {
    let text = format!(
        "[model]\nname = \"held\"\n[material]\nyoung = 1.0e5\npoisson = 0.25\ndensity = 1000.0\n\
         [time]\ndt = {dt:e}\nduration = 0.3\n[bem]\ncq = \"{cq}\"\ncq_eps = {eps:e}\n\
         [load]\nkind = \"pressure\"\nboundary = \"strip\"\nmagnitude = 1.0e3\nhistory = \"step\"\n\
         [[probe]]\nname = \"x2\"\nkind = \"point\"\nat = [2.0, 0.0]\n\
         [[probe]]\nname = \"deep\"\nkind = \"point\"\nat = [0.0, -6.0]\n\
         [geometry]\nkind = \"domain\"\nsurface = [[-6.0, 0.0], [-0.5, 0.0], [0.5, 0.0], [6.0, 0.0]]\n\
         surface_names = [\"ground\", \"strip\", \"ground\"]\nelement_length = 0.5\n\
         holes = [{}]\nhole_names = [\"ring\"]\n",
        common::polygon_about_depth_4(1.0, 16)
    );
    Case::from_toml(&text, &[]).unwrap()
}

#[test]
fn the_load_response_is_the_bem_alone_with_the_interface_held() {
    for (cq, dt, eps) in [("bdf2", 5e-3, 1e-10), ("bdf2", 5e-3, 1e-14), ("radau2", 2e-2, 1e-10)] {
        let t0 = std::time::Instant::now();
        let case = held_ring_case(cq, dt, eps);
        let problem = BemProblem::from_case(&case).unwrap();
        let mesh = &problem.mesh;
        let scheme = problem.contour.method;
        let (st, nodes) = (scheme.stages(), scheme.butcher().1);
        // The ring's nodes, as the interface of a condensation.
        let mut ring: Vec<usize> = (0..mesh.elements.len())
            .filter(|&e| mesh.element_names[e] == "ring")
            .flat_map(|e| mesh.elements[e])
            .collect();
        ring.sort_unstable();
        ring.dedup();
        let n = traction_to_force(mesh, &TractionSpace::new(mesh), case.model.thickness);
        let n_mat = bem_assembler::linalg::row_major(n.as_ref());
        let load = &case.load.all()[0];
        let b = unit_nodal_forces(mesh, &n_mat, case.model.thickness, load, "load").unwrap();
        let cond = Condensation { interface: ring.clone(), fixed: vec![] };
        let forces = [b.clone()];
        let target = Target { condensation: Some(&cond), loads: &forces, ..problem.target(None) };
        let condensed = target.build(Wanted { g_and_h: false }, &|_| {}).unwrap();
        let response = condensed.loads.expect("a target with loads has their response");
        let steps = problem.contour.steps;
        let p = load_levels(|t| vec![load.magnitude * load.history().unwrap().factor(t)], dt, &nodes, steps);
        let reaction_c = full_convolution(response.stiffness.view(), None, &p);
        let probes_c = full_convolution(response.probes.view(), None, &p);

        // The BEM alone, ring held, every DOF marched.
        let full = problem.target(None).build(Wanted { g_and_h: false }, &|_| {}).unwrap();
        let dofs = 2 * mesh.node_count();
        let mut kinds = vec![Prescribed::Force; dofs];
        for &k in &ring {
            kinds[2 * k] = Prescribed::Displacement;
            kinds[2 * k + 1] = Prescribed::Displacement;
        }
        let stage_kinds: Vec<Prescribed> = (0..st).flat_map(|_| kinds.iter().copied()).collect();
        let levels = if st == 1 { steps } else { steps - 1 };
        let u = march(full.stiffness.view().into(), None, &stage_kinds, levels, |n, v| {
            for (i, &c) in nodes.iter().enumerate() {
                let t = if st == 1 { n as f64 * dt } else { (n as f64 + c) * dt };
                let g = load.magnitude * load.history().unwrap().factor(t);
                for d in 0..dofs {
                    v[i * dofs + d] = if kinds[d] == Prescribed::Force { b[d] * g } else { 0.0 };
                }
            }
        })
        .unwrap();
        let f = full_convolution(full.stiffness.view(), None, &u);
        let reaction: Vec<Vec<f64>> = f
            .iter()
            .map(|x| {
                (0..st)
                    .flat_map(|i| {
                        ring.iter().flat_map(move |&k| [x[i * dofs + 2 * k], x[i * dofs + 2 * k + 1]])
                    })
                    .collect()
            })
            .collect();
        let probes = full_convolution(full.probes.view(), None, &u);
        let (gap_r, gap_p) = (relative_gap(&reaction_c, &reaction), relative_gap(&probes_c, &probes));
        eprintln!(
            "{cq}, eps {eps:e}: ring reactions within {gap_r:.1e}, probes within {gap_p:.1e} of the BEM alone ({:.1} s)",
            t0.elapsed().as_secs_f64()
        );
        // Both are exact CQ of one problem (the Schur complement of S(δ(ζ)/Δt) is the march's
        // elimination); their weights carry the contour's error, R^L = sqrt(eps), so they agree
        // to a few sqrt(eps): measured 4.9 and 12 sqrt(eps) with BDF2 at eps = 1e-10 and 1e-14,
        // 3.2 and 6.0 with radau2.
        let tol = 20.0 * eps.sqrt();
        assert!(gap_r < tol && gap_p < tol, "{cq}, eps {eps:e}: reactions {gap_r:e}, probes {gap_p:e}");
        if st > 1 {
            // The step ends are the last stage (stiffly accurate), as a run reports them.
            let rows = response.probes.rows / st;
            assert_eq!(stage_ends(&probes_c, rows).len(), steps + 1);
        }
    }
}

/// The shallow tunnel of [`common::shallow_tunnel`] under the surface |x| < 10 m, its wall
/// free and a 1 kPa step on the surface strip -2.6 < x < -1.4 m, 0-1 s: the waves reach the
/// probe below the tunnel and the one aside through and around the DEM region.
fn strip_over_tunnel(dem: bool, overrides: &[&str]) -> Case {
    let text = common::shallow_tunnel(
        dem,
        1.0,
        "surface = [[-10.0, 0.0], [-2.6, 0.0], [-1.4, 0.0], [10.0, 0.0]]\nsurface_names = [\"ground\", \"strip\", \"ground\"]",
        "kind = \"pressure\"\nboundary = \"strip\"\nmagnitude = 1.0e3\nhistory = \"step\"",
    );
    Case::from_toml(&text, &overrides.iter().map(|s| s.to_string()).collect::<Vec<_>>()).unwrap()
}

/// A probe column's RMS and largest difference of `a` from `b` at a's times (a sub-stepped run
/// records its BEM levels; `b` steps `dt`), over b's largest value.
fn column_errors(
    a: &dem_runner::run::RunResult,
    b: &dem_runner::run::RunResult,
    col: &str,
    dt: f64,
) -> (f64, f64) {
    let (ka, kb) =
        (a.columns.iter().position(|x| x == col).unwrap(), b.columns.iter().position(|x| x == col).unwrap());
    let scale = b.rows.iter().map(|r| r[kb].abs()).fold(0.0, f64::max);
    let d: Vec<f64> = a
        .rows
        .iter()
        .zip(&a.times)
        .map(|(x, t)| (x[ka] - b.rows[(t / dt).round() as usize][kb]) / scale)
        .collect();
    let rms = (d.iter().map(|v| v * v).sum::<f64>() / d.len() as f64).sqrt();
    (rms, d.iter().fold(0.0f64, |m, v| m.max(v.abs())))
}

#[test]
fn a_surface_load_over_a_dem_region_gives_the_motion_of_the_bem_alone() {
    // Measured at this 20 cm pack, RMS / max % of each column's largest, BDF2 at k = 1:
    // top.ux 2.58 / 8.21, top.uy 1.49 / 4.53, side.ux 1.12 / 3.25, side.uy 7.24 / 25.7,
    // deep.ux 5.66 / 19.6, deep.uy 6.12 / 14.1; radau2 with bem.dt = "auto" (k = 9) within
    // 0.3 % of those. The pack's own accuracy, as for a load on the tunnel's wall
    // (free_surface.rs): a 10 cm pack takes them to 0.41-0.63 of these (1.37 / 3.46,
    // 0.94 / 2.78, 0.69 / 1.94, 2.98 / 10.1, 2.92 / 9.40, 2.67 / 6.72; docs/free-surface.md).
    let bem = run_bem(&strip_over_tunnel(false, &[])).unwrap();
    for overrides in [&[][..], &["bem.dt=auto", "bem.cq=radau2"][..]] {
        let coupled = run_dem(&strip_over_tunnel(true, overrides), &RunOptions::default()).unwrap();
        assert!(coupled.notices.iter().all(|n| !n.contains("come back")), "{:?}", coupled.notices);
        for (col, rms_bound, max_bound) in [
            ("top.ux", 0.035, 0.10),
            ("top.uy", 0.02, 0.06),
            ("side.ux", 0.015, 0.04),
            ("side.uy", 0.09, 0.30),
            ("deep.ux", 0.07, 0.24),
            ("deep.uy", 0.075, 0.17),
        ] {
            let (rms, max) = column_errors(&coupled, &bem, col, 1e-3);
            eprintln!(
                "strip over tunnel {overrides:?} {col}: coupled against BEM alone: RMS {:.2} %, max {:.2} %",
                100.0 * rms,
                100.0 * max
            );
            assert!(rms < rms_bound && max < max_bound, "{overrides:?} {col}: RMS {rms}, max {max}");
        }
    }
}

#[test]
fn the_papers_path_refuses_a_load_on_the_bem_side() {
    let case = strip_over_tunnel(true, &[]);
    let opts = RunOptions { coupling: CouplingPath::Paper, ..RunOptions::default() };
    let e = run_dem(&case, &opts).unwrap_err().to_string();
    assert!(e.contains("--coupling paper") && e.contains("free surface"), "{e}");
}

#[test]
fn an_operator_file_holds_the_load_response_and_refuses_other_surface_loads() {
    let dir = tempfile::tempdir().unwrap();
    let case = strip_over_tunnel(true, &[]);
    let case = Case::from_toml(&case.to_toml(), &["time.duration=0.3".to_owned()]).unwrap();
    let built = bem_assembler::store::build::assemble(&case, Wanted { g_and_h: false }, &|_| {}).unwrap();
    let path = dir.path().join("strip.h5");
    built.write(&path, &case).unwrap();
    let with_file = RunOptions { operators: Some(path.clone()), ..RunOptions::default() };
    let (from_file, in_memory) =
        (run_dem(&case, &with_file).unwrap(), run_dem(&case, &RunOptions::default()).unwrap());
    assert_eq!(from_file.rows, in_memory.rows, "the stored response is the assembled one");
    // The same file for a load on the rest of the surface, or for a case without surface load.
    for (set, field) in [
        ("load.boundary=ground", "load (on the free surface"),
        ("load.boundary=wall", "load (on the free surface"),
    ] {
        let other = Case::from_toml(&case.to_toml(), &[set.to_owned()]).unwrap();
        let e = run_dem(&other, &with_file).unwrap_err().to_string();
        assert!(e.contains(field), "{set}: {e}");
    }
}

#[test]
fn a_load_on_no_edge_names_the_surface_edges_among_the_choices() {
    let case =
        Case::from_toml(&strip_over_tunnel(true, &[]).to_toml(), &["load.boundary=nowhere".to_owned()])
            .unwrap();
    let e = run_dem(&case, &RunOptions::default()).unwrap_err().to_string();
    assert!(
        e.contains("load.boundary") && e.contains("nowhere") && e.contains("strip") && e.contains("wall"),
        "{e}"
    );
}

#[test]
fn a_fast_history_under_a_free_surface_windows_the_whole_mesh() {
    // The condensed S of a half-plane carries the surface's echoes: J covers the S wave's
    // time across the mesh (20 m of surface), not across the interface (4 m).
    let set = ["bem.history=fast", "time.dt=2e-3", "time.duration=4.8"];
    let (cp, _) =
        bem_assembler::coupled_problem::CoupledProblem::generate(&strip_over_tunnel(true, &set)).unwrap();
    let plan = cp.bem.history.expect("a fast history at N = 2400");
    let c_s = cp.bem.material.c_s();
    let across_mesh = (1.2 * 20.0 / (c_s * 2e-3)) as usize;
    eprintln!("J = {}, J_P = {}, the mesh's crossing {across_mesh}", plan.window, plan.probe_window);
    assert!(
        plan.window >= across_mesh && plan.window < 2400,
        "J = {}, the mesh's crossing {across_mesh}",
        plan.window
    );
}

#[test]
fn the_truncation_is_felt_first_from_the_nearer_of_both_loads() {
    // shallow-tunnel-surface-load.toml: a footing on the surface (BEM) and a blast on the
    // tunnel's wall (DEM, entering the BEM through the interface): each probe's time is the
    // earlier of the two loads' alone. With the footing over the axis, 14 m from the mesh's
    // ends, the interface (13.5 m) sends the first echo.
    use bemdem_model::case::Loads;
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../data/cases/shallow-tunnel-surface-load.toml");
    let set = "geometry.surface=[[-15.0, 0.0], [-1.0, 0.0], [1.0, 0.0], [15.0, 0.0]]".to_owned();
    let both = Case::load(&path, &[set]).unwrap();
    let times = |case: &Case| {
        let (cp, _) = bem_assembler::coupled_problem::CoupledProblem::generate(case).unwrap();
        cp.bem.truncation
    };
    let alone = |i: usize| Case { load: Loads::One(both.load.all()[i].clone()), ..both.clone() };
    let (t, footing, wall) = (times(&both), times(&alone(0)), times(&alone(1)));
    assert_eq!(t.len(), 3);
    for ((a, b), c) in t.iter().zip(&footing).zip(&wall) {
        eprintln!("{}: both {:.5} s, footing {:.5} s, wall {:.5} s", a.0, a.1, b.1, c.1);
        assert_eq!(a.1, b.1.min(c.1), "{}", a.0);
    }
    assert!(t.iter().zip(&footing).any(|(a, b)| a.1 < b.1), "the wall's waves come back first somewhere");
}

#[test]
fn a_fast_history_fitted_over_fewer_lags_than_the_run_refuses_a_surface_load() {
    let set = ["bem.history=fast", "bem.history_fit_lags=2000", "time.dt=2e-3", "time.duration=4.8"];
    let e =
        bem_assembler::coupled_problem::CoupledProblem::generate(&strip_over_tunnel(true, &set)).unwrap_err();
    let e = e.to_string();
    assert!(e.contains("bem.history_fit_lags") && e.contains("free surface"), "{e}");
}

#[test]
#[ignore = "a study: the 10 cm pack (about 2 minutes)"]
fn study_the_strip_over_a_dem_region_converges_with_the_pack() {
    // The pack's error falls from 20 to 10 cm (docs/free-surface.md): each column's RMS at
    // 10 cm (f_e calibrated for that pack, data/cases/cavity-coupled-10cm.toml) below 0.7 of
    // its RMS at 20 cm. Measured: 1.37, 0.94, 0.69, 2.98, 2.92, 2.67 % against 2.58, 1.49,
    // 1.12, 7.24, 5.66, 6.12 % (ratios 0.41 to 0.63).
    let bem = run_bem(&strip_over_tunnel(false, &[])).unwrap();
    let coarse = run_dem(&strip_over_tunnel(true, &[]), &RunOptions::default()).unwrap();
    let fine = run_dem(
        &strip_over_tunnel(true, &["packing.d_ref=0.1", "contact.f_e=17.792"]),
        &RunOptions::default(),
    )
    .unwrap();
    for col in ["top.ux", "top.uy", "side.ux", "side.uy", "deep.ux", "deep.uy"] {
        let (c, f) = (column_errors(&coarse, &bem, col, 1e-3), column_errors(&fine, &bem, col, 1e-3));
        eprintln!(
            "{col}: 20 cm RMS {:.2} % max {:.2} %, 10 cm RMS {:.2} % max {:.2} %",
            100.0 * c.0,
            100.0 * c.1,
            100.0 * f.0,
            100.0 * f.1
        );
        assert!(f.0 < 0.7 * c.0, "{col}: {f:?} against {c:?}");
    }
}
