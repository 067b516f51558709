//! Helpers shared by the end-to-end tests (`mod common;` in each file that uses them).
#![allow(dead_code)] // each test file uses some of them

use bemdem_model::case::Case;
use dem_runner::run::RunResult;
use std::path::Path;

/// `data/cases/NAME` with `key=value` overrides.
pub(crate) fn case(name: &str, set: &[&str]) -> Case {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../data/cases").join(name);
    let o: Vec<String> = set.iter().map(|s| s.to_string()).collect();
    Case::load(&path, &o).unwrap()
}

/// (RMS, max) error of `column` against the analytic solution, relative to its static scale.
pub(crate) fn error(r: &RunResult, column: &str) -> (f64, f64) {
    let e = r.errors.iter().find(|e| e.column == column).unwrap();
    (e.rms, e.max)
}

/// Largest energy residual over the frames, relative to the largest work of the loads.
pub(crate) fn energy_error(r: &RunResult) -> f64 {
    let work = r.frames.iter().map(|f| f.energy.work_of_loads.abs()).fold(0.0, f64::max);
    r.frames.iter().map(|f| f.energy.residual().abs()).fold(0.0, f64::max) / work
}

/// A TOML array of the `sides` vertices of the circle of radius `r` about (0, -4).
pub(crate) fn polygon_about_depth_4(r: f64, sides: usize) -> String {
    let v: Vec<String> = (0..sides)
        .map(|k| {
            let a = std::f64::consts::TAU * k as f64 / sides as f64;
            format!("[{}, {}]", r * a.cos(), -4.0 + r * a.sin())
        })
        .collect();
    format!("[{}]", v.join(", "))
}

/// A tunnel of radius 1 m (a 64-gon named `wall`) with its axis 4 m under the free surface
/// `surface` (a `geometry` line, with its names), elements of 0.3 m on it, the cavity's
/// material (E = 1e5 Pa, ν = 0, ρ = 1000 kg/m³), Δt = 1 ms to `duration`, the load `load` (its
/// `[load]` fields); probes on the surface above the axis and 3 m aside, and 3 m below the
/// tunnel. `dem`: the rock out to r = 2 m is an irregular pack of 20 cm with the f_e
/// calibrated for the cavity's (data/cases/cavity-coupled-20cm.toml), else BEM only.
pub(crate) fn shallow_tunnel(dem: bool, duration: f64, surface: &str, load: &str) -> String {
    let region = if dem {
        format!(
            "outer = {}\n[packing]\nkind = \"irregular\"\nd_ref = 0.2\nseed = 1\n[contact]\nf_e = 10.892\neta = 1.0\nfriction_angle = 30.0\n\
             normal_cohesion = \"inf\"\nshear_cohesion = \"inf\"\n[bem]\ndt = \"dem\"\ninterface_force = \"end\"",
            polygon_about_depth_4(2.0, 64)
        )
    } else {
        "element_length = 0.2".to_owned()
    };
    let probes: String = [("top", 0.0, 0.0), ("side", 3.0, 0.0), ("deep", 0.0, -7.0)]
        .iter()
        .map(|(n, x, y)| format!("[[probe]]\nname = \"{n}\"\nkind = \"point\"\nat = [{x:?}, {y:?}]\n"))
        .collect();
    format!(
        "[model]\nname = \"shallow\"\n[material]\nyoung = 1.0e5\npoisson = 0.0\ndensity = 1000.0\n\
         [time]\ndt = 1.0e-3\nduration = {duration:?}\n[load]\n{load}\n{probes}[geometry]\nkind = \"domain\"\n{surface}\n\
         surface_element_length = 0.3\nholes = [{}]\nhole_names = [\"wall\"]\n{region}\n",
        polygon_about_depth_4(1.0, 64)
    )
}
