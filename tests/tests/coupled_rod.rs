//! The coupled rod (data/cases/rod-coupled-regular-2.5cm.toml): DEM on [1, 2] m, BEM on [0, 1] m, against
//! the exact 1D solution at the free end and at the interface. 1 ms here (the wave crosses
//! the interface, reflects at the BEM's fixed end and comes back through it); the full 5 ms
//! run: tip RMS 0.408 %, max 2.796 % (1.041 / 4.244 % under the paper's "end" force).

use bemdem_model::case::Case;
use dem_runner::run::{RunOptions, run_dem};
use std::path::Path;

#[test]
fn coupled_rod_matches_the_exact_solution_through_the_interface() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../data/cases/rod-coupled-regular-2.5cm.toml");
    let case = Case::load(&path, &["time.duration=1e-3".to_string()]).unwrap();
    let r = run_dem(&case, &RunOptions::default()).unwrap();
    assert_eq!(r.columns, ["tip.ux", "interface.ux"]);
    for e in &r.errors {
        eprintln!("coupled rod {}: RMS {:.3} %, max {:.3} %", e.column, 100.0 * e.rms, 100.0 * e.max);
        assert!(e.rms <= 0.015 && e.max <= 0.06, "{}: RMS {}, max {}", e.column, e.rms, e.max);
    }
}

/// Amplitude of `x` (sampled every `dt` s, mean removed, Hann window) at the strongest
/// frequency of `band` Hz, by a direct DFT every 10 Hz.
fn band_amplitude(x: &[f64], dt: f64, band: (f64, f64)) -> f64 {
    use std::f64::consts::TAU;
    let n = x.len();
    let mean = x.iter().sum::<f64>() / n as f64;
    let hann = |i: usize| 0.5 - 0.5 * (TAU * i as f64 / (n - 1) as f64).cos();
    let mut best: f64 = 0.0;
    let mut f = band.0;
    while f <= band.1 {
        let (mut re, mut im) = (0.0, 0.0);
        for (i, v) in x.iter().enumerate() {
            let (s, c) = (TAU * f * i as f64 * dt).sin_cos();
            re += hann(i) * (v - mean) * c;
            im -= hann(i) * (v - mean) * s;
        }
        best = best.max(4.0 * re.hypot(im) / n as f64);
        f += 10.0;
    }
    best
}

/// The paper's interface force f_B^(n+1) (eq. 43) is one step ahead of the central difference
/// it enters, which draws energy from a bounded BEM region: modes of the rod at 4.4 and
/// 6.9 kHz grow from the first step (docs/multirate.md: x1.7 per 10 ms at Δt = 2 µs, the case's
/// step, 1950 times the static displacement after 1e5 steps). The default "average" force
/// damps them and keeps the energy balance. A small instance: Δt = 4 µs, BEM elements of
/// 0.125 m, 30 ms (7500 steps), the bands compared between the first and last 10 ms.
#[test]
fn the_average_interface_force_damps_the_rod_modes_that_the_papers_force_grows() {
    use bem_assembler::operators::Wanted;
    use bem_assembler::store::build::assemble;
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../data/cases/rod-coupled-regular-12.5cm.toml");
    let base = ["time.duration=0.03", "time.dt=4e-6", "geometry.element_length=0.125", "output.frames=30"];
    let case = |force: &str| {
        let mut o: Vec<String> = base.iter().map(|s| s.to_string()).collect();
        o.push(format!("bem.interface_force=\"{force}\""));
        Case::load(&path, &o).unwrap()
    };
    let dir = tempfile::tempdir().unwrap();
    let built = assemble(&case("average"), Wanted { g_and_h: false }, &|_| {}).unwrap();
    let ops = dir.path().join("rod.h5");
    built.write(&ops, &case("average")).unwrap();
    let window = 2500; // 10 ms
    for (force, bands_grow) in [("average", false), ("end", true)] {
        let opts = RunOptions { operators: Some(ops.clone()), ..Default::default() };
        let r = run_dem(&case(force), &opts).unwrap();
        let u: Vec<f64> = r.rows.iter().map(|row| row[1]).collect(); // interface.ux
        for band in [(4200.0, 4700.0), (6600.0, 7200.0)] {
            let early = band_amplitude(&u[1..=window], 4e-6, band);
            let late = band_amplitude(&u[u.len() - window..], 4e-6, band);
            eprintln!(
                "{force}: band {band:?} Hz, {early:.3e} m in the first 10 ms, {late:.3e} m in the last"
            );
            if bands_grow {
                assert!(late > 2.0 * early, "{force}: {band:?} grew only from {early:e} to {late:e}");
            } else {
                assert!(late < 0.8 * early, "{force}: {band:?} went from {early:e} to {late:e}");
            }
        }
        if !bands_grow {
            let work = r.frames.iter().map(|f| f.energy.work_of_loads.abs()).fold(0.0, f64::max);
            let residual = r.frames.iter().map(|f| f.energy.residual().abs()).fold(0.0, f64::max) / work;
            // The balance holds to the scheme's accuracy: 0.47 % here (0.30 % for the case's
            // own 5 ms at Δt = 2 µs under either force); "end" reaches 1.8 % by 30 ms.
            eprintln!("{force}: largest energy residual {residual:.2e} of the work of the load");
            assert!(residual < 1e-2, "{force}: energy residual {residual:e} of the work");
        }
    }
}
