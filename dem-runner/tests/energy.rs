//! The energy account (issue 16, item 4): the DEM-only rod and the elastic coupled cavity
//! balance the work of their loads, and the energy the cavity sends into the BEM region is the
//! energy the analytic solution radiates through the interface circle r = 2 m.

use bemdem_model::case::Case;
use dem_runner::analytic::cavity_step_displacement;
use dem_runner::run::{RunOptions, RunResult, run_case};

fn run(text: &str, set: &[&str]) -> RunResult {
    let o: Vec<String> = set.iter().map(|s| s.to_string()).collect();
    run_case(&Case::from_toml(text, &o).unwrap(), &RunOptions::default()).unwrap()
}

fn max_error(r: &RunResult) -> f64 {
    let work = r.frames.iter().map(|f| f.energy.work_of_loads.abs()).fold(0.0, f64::max);
    r.frames.iter().map(|f| f.energy.residual().abs()).fold(0.0, f64::max) / work
}

#[test]
fn the_dem_only_rod_balances_the_work_of_its_load() {
    let r = run(include_str!("../../data/cases/rod-dem.toml"), &["output.frames=50"]);
    let e = max_error(&r);
    eprintln!("rod: largest energy residual {:.4} % of the work", 100.0 * e);
    assert!(e < 0.005, "{e}");
    // The load does work and the rod stores it: kinetic and elastic both take part.
    let last = r.frames.last().unwrap().energy;
    assert!(last.work_of_loads > 0.0 && last.kinetic > 0.0 && last.elastic > 0.0);
    assert_eq!((last.friction, last.broken_bonds, last.into_bem), (0.0, 0.0, 0.0));
}

/// The energy radiated through the circle r = `radius` by the analytic cavity solution up to
/// each of `times`: the integral of 2 pi r (-σ_rr v_r) (ν = 0: σ_rr = E ∂u/∂r), by central
/// differences of u(r, t) and the trapezoid rule.
fn analytic_radiated(case: &Case, radius: f64, times: &[f64]) -> Vec<f64> {
    let (e, rho) = (case.material.young, case.material.density);
    assert_eq!(case.material.poisson, 0.0);
    let p0 = case.load.single().unwrap().magnitude;
    let u = |r: f64, t: f64| cavity_step_displacement(e, 0.0, rho, 1.0, r, p0, t);
    let dt = times[1] - times[0];
    let (dr, dtt) = (1e-5 * radius, 1e-3 * dt);
    let power = |t: f64| {
        if t <= dtt {
            return 0.0;
        }
        let sigma = e * (u(radius + dr, t) - u(radius - dr, t)) / (2.0 * dr);
        let v = (u(radius, t + dtt) - u(radius, t - dtt)) / (2.0 * dtt);
        2.0 * std::f64::consts::PI * radius * case.model.thickness * (-sigma * v)
    };
    let p: Vec<f64> = times.iter().map(|&t| power(t)).collect();
    let mut acc = vec![0.0; times.len()];
    for k in 1..times.len() {
        acc[k] = acc[k - 1] + 0.5 * (p[k - 1] + p[k]) * dt;
    }
    acc
}

/// The energy into the BEM against the analytic radiated energy: the final error and the
/// worst over the frames, both as fractions of the final analytic value.
fn transmitted_error(text: &str) -> (f64, f64, f64) {
    let r = run(text, &["output.frames=30"]);
    let e = max_error(&r);
    let case = Case::from_toml(text, &[]).unwrap();
    let radiated = analytic_radiated(&case, 2.0, &r.times);
    let scale = radiated.last().copied().unwrap();
    let worst =
        r.frames.iter().map(|f| (f.energy.into_bem - radiated[f.step]).abs() / scale).fold(0.0, f64::max);
    let last = r.frames.last().unwrap().energy.into_bem;
    eprintln!(
        "{}: residual {:.3} % of the work; into the BEM {last:.4} J, analytic {scale:.4} J at the end ({:+.2} %), worst over the frames {:.2} % of the final",
        case.model.name,
        100.0 * e,
        100.0 * (last - scale) / scale,
        100.0 * worst
    );
    (e, (last - scale) / scale, worst)
}

#[test]
fn the_coupled_cavity_balances_and_sends_the_analytic_energy_into_the_bem() {
    // Measured: 20 cm residual 0.31 %, into the BEM -6.55 % at 0.6 s (worst 10.3 % over the
    // frames, at the front); 10 cm residual 0.23 %, -3.73 % (worst 5.8 %). The DEM's own error
    // (its displacements at A and B are off by up to 5 % at 20 cm) sets the figure, and it
    // falls with the particle size.
    let (e20, end20, worst20) = transmitted_error(include_str!("../../data/cases/cavity-coupled-20cm.toml"));
    let (e10, end10, worst10) = transmitted_error(include_str!("../../data/cases/cavity-coupled-10cm.toml"));
    assert!(e20 < 0.01 && e10 < 0.01, "{e20} {e10}");
    assert!(end20.abs() < 0.08 && worst20 < 0.12, "{end20} {worst20}");
    assert!(
        end10.abs() < end20.abs() && worst10 < worst20,
        "10 cm: {end10} {worst10}; 20 cm: {end20} {worst20}"
    );
}
