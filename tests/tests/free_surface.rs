//! The free surface (issue 14): a half-plane's BEM against Lamb's problem for a strip, whose
//! reference comes from the Laplace/Fourier solution independent of the BEM
//! (data/studies/lamb-strip.py, committed as data/studies/results/lamb-strip-reference.csv);
//! a DEM region under the surface against the BEM alone; and the refusals of surfaces the
//! half-plane cannot be.

use bem_assembler::problem::BemProblem;
use bemdem_model::case::Case;
use dem_runner::run::bem::run_bem;
use dem_runner::run::{RunOptions, run_dem};
use std::path::Path;

mod common;

fn root() -> &'static Path {
    Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/.."))
}

fn lamb(overrides: &[&str]) -> Result<Case, String> {
    let path = root().join("data/cases/lamb-strip-bem.toml");
    let o: Vec<String> = overrides.iter().map(|s| s.to_string()).collect();
    Case::load(&path, &o).map_err(|e| e.to_string())
}

/// The reference's columns by name, rows at t = 0.005, 0.010, ... s.
fn reference() -> (Vec<String>, Vec<Vec<f64>>) {
    let text = std::fs::read_to_string(root().join("data/studies/results/lamb-strip-reference.csv")).unwrap();
    let mut lines = text.lines();
    let header = lines.next().unwrap().split(',').map(str::to_owned).collect();
    let rows = lines.map(|l| l.split(',').map(|v| v.parse().unwrap()).collect()).collect();
    (header, rows)
}

/// RMS and max error (of the component's largest value) of u_z and u_x at x = 5 m against the
/// reference, surface |x| < 10 m, elements `h`, Δt = 5 ms on the reference's grid, 0-1.2 s:
/// before the mesh's ends are heard there.
fn lamb_errors_at_5m(h: &str) -> [(f64, f64); 2] {
    let h_set = format!("geometry.element_length={h}");
    let case = lamb(&[
        "geometry.surface=[[-10.0, 0.0], [-0.5, 0.0], [0.5, 0.0], [10.0, 0.0]]",
        &h_set,
        "time.dt=5e-3",
        "time.duration=1.2",
        "probe.1.at=[7.5, 0.0]",
    ])
    .unwrap();
    let truncation = BemProblem::from_case(&case).unwrap().truncation;
    let x5 = truncation.iter().find(|(p, _)| p == "x5").unwrap().1;
    assert!(x5 > 1.2, "the mesh's ends are heard at x = 5 m from {x5} s, within the run");
    let run = run_bem(&case).unwrap();
    assert!(run.notices.iter().all(|n| !n.starts_with("probe x5:")), "{:?}", run.notices);
    let (header, refs) = reference();
    let col = |name: &str| header.iter().position(|c| c == name).unwrap();
    let ours = |name: &str| run.columns.iter().position(|c| c == name).unwrap();
    // z is down in the reference, y up in the case: u_z = -u_y.
    [("uz_5", "x5.uy", -1.0), ("ux_5", "x5.ux", 1.0)].map(|(name, b, sign)| {
        let (r, b) = (col(name), ours(b));
        let (mut worst, mut sq, mut scale) = (0.0f64, 0.0, 0.0f64);
        for (n, row) in refs.iter().enumerate().take(240) {
            assert!((row[0] - run.times[n + 1]).abs() < 1e-12, "time grids differ at row {n}");
            let d = sign * run.rows[n + 1][b] - row[r];
            worst = worst.max(d.abs());
            sq += d * d;
            scale = scale.max(row[r].abs());
        }
        let (rms, max) = ((sq / 240.0).sqrt() / scale, worst / scale);
        eprintln!(
            "Lamb strip, h = {h} m, {name}: RMS {:.3} %, max {:.3} % of its largest",
            100.0 * rms,
            100.0 * max
        );
        (rms, max)
    })
}

#[test]
fn lamb_strip_surface_displacements_match_the_fourier_laplace_solution_and_converge_in_h() {
    // Measured: h = 0.25 m: u_z RMS 1.91 %, max 8.44 %; u_x 1.67 %, 7.30 %. h = 0.125 m:
    // 0.81 %, 3.55 %; 0.74 %, 4.28 %. The max sits at the Rayleigh waves' arrivals from the
    // strip's two edges, kinks of log-singular slope in the exact solution, which linear
    // elements resolve at first order (the reference's own error there: 0.3 % and 1.4 %).
    let coarse = lamb_errors_at_5m("0.25");
    let fine = lamb_errors_at_5m("0.125");
    for (k, label) in ["u_z", "u_x"].iter().enumerate() {
        let ((rms_c, max_c), (rms_f, max_f)) = (coarse[k], fine[k]);
        assert!(rms_c < 0.025 && max_c < 0.1, "{label}, h = 0.25 m: RMS {rms_c}, max {max_c}");
        assert!(rms_f < 0.0125 && max_f < 0.05, "{label}, h = 0.125 m: RMS {rms_f}, max {max_f}");
        assert!(rms_c / rms_f > 1.8, "{label}: RMS {rms_c} -> {rms_f} when h halves");
    }
}

#[test]
fn surfaces_the_half_plane_cannot_be_are_refused_with_their_key() {
    for (set, key, words) in [
        (
            "geometry.surface=[[-10.0, 0.0], [-0.5, 0.0], [0.5, 0.0], [10.0, 1.0]]",
            "geometry.surface",
            "one straight line",
        ),
        (
            "geometry.surface=[[-10.0, 0.0], [-0.5, 0.0], [-0.5, 0.0], [10.0, 0.0]]",
            "geometry.surface",
            "zero length",
        ),
        ("geometry.surface_names=[\"ground\", \"strip\"]", "geometry.surface_names", "2 names for 3 edges"),
    ] {
        let e = lamb(&[set]).unwrap_err();
        assert!(e.contains(key) && e.contains(words), "{set}: {e}");
    }
    // A hole above the ground is refused when the mesh is made, one below it is not.
    let holed = |y: f64| {
        let hole = format!(
            "geometry.holes=[[[-6.0, {}], [-4.0, {}], [-4.0, {}], [-6.0, {}]]]",
            y - 1.0,
            y - 1.0,
            y + 1.0,
            y + 1.0
        );
        lamb(&[&hole, "load.boundary=strip"])
            .and_then(|c| BemProblem::from_case(&c).map_err(|e| e.to_string()))
    };
    let e = holed(5.0).err().unwrap();
    assert!(e.contains("geometry.holes[0]") && e.contains("below the free surface"), "{e}");
    assert!(holed(-5.0).is_ok());
}

/// The shallow tunnel of [`common::shallow_tunnel`] under the surface |x| < 6 m, a 1 kPa step
/// on its wall, 0-0.6 s.
fn shallow_tunnel(dem: bool) -> String {
    common::shallow_tunnel(
        dem,
        0.6,
        "surface = [[-6.0, 0.0], [6.0, 0.0]]",
        "kind = \"pressure\"\nboundary = \"wall\"\nmagnitude = 1.0e3\nhistory = \"step\"",
    )
}

#[test]
fn a_dem_region_under_the_free_surface_gives_the_surface_motion_of_the_bem_alone() {
    // Measured at this 20 cm pack (each column's RMS and max difference, % of its largest):
    // top.uy 5.1 / 11.2, side.ux 5.0 / 14.0, side.uy 6.7 / 16.3, deep.uy 5.0 / 11.4: the pack's
    // own accuracy (the 20 cm cavity against the analytic solution: RMS 5.1 %, max 10.7 % at
    // A); a 10 cm pack gives 1.2 / 2.9, 1.1 / 4.3, 1.4 / 5.4, 2.7 / 5.2 (docs/free-surface.md).
    let coupled = Case::from_toml(&shallow_tunnel(true), &[]).unwrap();
    let bem = Case::from_toml(&shallow_tunnel(false), &[]).unwrap();
    let (c, b) = (run_dem(&coupled, &RunOptions::default()).unwrap(), run_bem(&bem).unwrap());
    assert!(c.notices.iter().all(|n| !n.contains("come back")), "{:?}", c.notices);
    for col in ["top.uy", "side.ux", "side.uy", "deep.uy"] {
        let (kc, kb) = (
            c.columns.iter().position(|x| x == col).unwrap(),
            b.columns.iter().position(|x| x == col).unwrap(),
        );
        let scale = b.rows.iter().map(|r| r[kb].abs()).fold(0.0, f64::max);
        let d: Vec<f64> = c.rows.iter().zip(&b.rows).map(|(x, y)| (x[kc] - y[kb]) / scale).collect();
        let rms = (d.iter().map(|v| v * v).sum::<f64>() / d.len() as f64).sqrt();
        let max = d.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        eprintln!(
            "shallow tunnel {col}: coupled against BEM alone: RMS {:.2} %, max {:.2} %",
            100.0 * rms,
            100.0 * max
        );
        assert!(rms < 0.08 && max < 0.2, "{col}: RMS {rms}, max {max}");
    }
    // Nothing moves on the surface before the P wave from the wall (3 m at c_p = 10 m/s).
    let top = c.columns.iter().position(|x| x == "top.uy").unwrap();
    let early = c
        .rows
        .iter()
        .zip(&c.times)
        .filter(|(_, t)| **t < 0.25)
        .map(|(r, _)| r[top].abs())
        .fold(0.0, f64::max);
    assert!(early < 1e-3 * 1e-2, "{early}");
}

#[test]
fn a_free_surface_that_crosses_the_dem_region_is_refused() {
    let text = shallow_tunnel(true)
        .replace("surface = [[-6.0, 0.0], [6.0, 0.0]]", "surface = [[-6.0, -3.0], [6.0, -3.0]]");
    let e = Case::from_toml(&text, &[]).unwrap_err().to_string();
    assert!(e.contains("geometry.surface") && e.contains("crosses the DEM region"), "{e}");
}

#[test]
fn a_gmsh_free_surface_gives_the_run_of_the_same_surface_given_by_its_vertices() {
    // data/cases/meshes/lamb-strip.msh: the open chain over |x| < 10 m in elements of 0.25 m,
    // the strip named; against the vertex case cut at 0.25 m (nodes equal to the last bits or
    // so: Gmsh places them along the line itself).
    let path = root().join("data/cases/lamb-strip-bem-gmsh.toml");
    let meshed = Case::load(&path, &[]).unwrap();
    let vertices = lamb(&[
        "geometry.surface=[[-10.0, 0.0], [-0.5, 0.0], [0.5, 0.0], [10.0, 0.0]]",
        "time.dt=5e-3",
        "time.duration=1.2",
    ])
    .unwrap();
    let (g, v) = (run_bem(&meshed).unwrap(), run_bem(&vertices).unwrap());
    let scale = v.rows.iter().flatten().fold(0.0f64, |m, x| m.max(x.abs())); // the run's largest
    for name in ["x5.ux", "x5.uy", "deep.ux", "deep.uy"] {
        let (kg, kv) = (
            g.columns.iter().position(|c| c == name).unwrap(),
            v.columns.iter().position(|c| c == name).unwrap(),
        );
        let diff = g.rows.iter().zip(&v.rows).map(|(a, b)| (a[kg] - b[kv]).abs()).fold(0.0, f64::max);
        eprintln!(
            "{name}: Gmsh against vertices, max difference {:.1e} of the largest displacement",
            diff / scale
        );
        assert!(diff <= 1e-9 * scale, "{name}: {diff} of {scale}");
    }
}
