//! Bonded regular square lattices built directly (no case file, no packing generator): the
//! model of the lattice tests and of the DEM benchmark.

use crate::V2;
use crate::contact::{ContactLaw, ContactProps, ContactState, Contacts};
use crate::particles::Particles;
use crate::system::{DemSystem, ExternalLoad, StiffnessRule};
use bemdem_model::history::History;

/// An nx x ny lattice of disks of diameter `d` (touching), mass `mass` each, with unbreakable
/// bonds of normal stiffness `kn` and shear stiffness `eta * kn` between lattice neighbours;
/// all particles free, at rest, no load. Time step `dt`.
pub fn bonded_square_lattice(
    nx: usize,
    ny: usize,
    d: f64,
    mass: f64,
    kn: f64,
    eta: f64,
    dt: f64,
) -> DemSystem {
    let mut p = Particles::default();
    for j in 0..ny {
        for i in 0..nx {
            p.push(V2::new(i as f64 * d, j as f64 * d), d / 2.0, mass, 1.0);
        }
    }
    let mut c = Contacts::default();
    let idx = |i: usize, j: usize| (j * nx + i) as u32;
    let bond = ContactState { bonded: true, alive: true, ..Default::default() };
    for j in 0..ny {
        for i in 0..nx {
            if i + 1 < nx {
                c.push(ContactProps { i: idx(i, j), j: idx(i + 1, j), kn, ks: eta * kn }, bond);
            }
            if j + 1 < ny {
                c.push(ContactProps { i: idx(i, j), j: idx(i, j + 1), kn, ks: eta * kn }, bond);
            }
        }
    }
    for k in &c.props {
        p.initial_bonds[k.i as usize] += 1;
        p.initial_bonds[k.j as usize] += 1;
    }
    let n = p.len();
    let law = ContactLaw { phi_n: f64::INFINITY, phi_s: f64::INFINITY, tan_friction: 0.5 };
    // With prefactor 2 and equal disks eq. (23) gives kn = E_p r: E_p = kn / r.
    let stiffness = StiffnessRule {
        prefactor: 2.0,
        e_micro: vec![kn / (d / 2.0); n],
        eta,
        scale_by_alpha: false,
        thickness: 1.0,
    };
    let load = ExternalLoad::single(vec![V2::zeros(); n], 0.0, History::Step);
    DemSystem::new(p, c, law, stiffness, load, dt, 0.1 * d)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Kinematics;
    use bemdem_model::rng::SplitMix64;
    use std::f64::consts::PI;

    #[test]
    fn longitudinal_wave_speed_is_d_sqrt_kn_over_m() {
        // A standing wave u_x = (V / omega) sin(pi x / L) sin(omega t) in a strip fixed at both
        // ends, started by its velocity (the incremental law has no stress at t = 0): every row
        // moves alike, so the period gives the phase speed c = omega / k of the lattice.
        let (nx, ny, d, m, kn) = (101usize, 5usize, 0.01f64, 2.0f64, 3.0e6f64);
        let c_theory = d * (kn / m).sqrt();
        let length = (nx - 1) as f64 * d;
        let k = PI / length;
        let period = 2.0 * PI / (c_theory * k);
        let dt = period / 4000.0;
        let mut sys = bonded_square_lattice(nx, ny, d, m, kn, 1.0, dt);
        for q in 0..sys.particles.len() {
            let x = sys.particles.x0[q].x;
            if q % nx == 0 || q % nx == nx - 1 {
                sys.particles.kinematics[q] = Kinematics::Fixed;
            }
            sys.particles.v[q].x = 1e-3 * (k * x).sin();
        }
        let mid = nx / 2;
        let mut crossings = vec![];
        let mut prev = 0.0;
        for n in 0..12_000 {
            sys.step();
            let u = sys.particles.displacement(mid).x;
            if prev > 0.0 && u <= 0.0 {
                crossings.push((n as f64 + prev / (prev - u)) * dt);
            }
            prev = u;
        }
        assert!(crossings.len() >= 2);
        let measured = (crossings[crossings.len() - 1] - crossings[0]) / (crossings.len() - 1) as f64;
        let c_measured = 2.0 * PI / measured / k;
        let rel = c_measured / c_theory - 1.0;
        eprintln!("lattice wave speed: relative error {rel:e}");
        assert!(rel.abs() < 5e-3, "c = {c_measured} vs {c_theory}: {rel:e}");
    }

    #[test]
    fn undamped_lattice_conserves_energy_over_ten_thousand_steps() {
        let (nx, ny, d, m, kn) = (30, 30, 0.02, 1.0, 1.0e5);
        let mut sys = bonded_square_lattice(nx, ny, d, m, kn, 1.0, 1.0);
        sys.dt = 0.3 * sys.critical_time_step();
        let mut g = SplitMix64::new(11);
        for q in 0..sys.particles.len() {
            sys.particles.v[q] = V2::new(g.range(-1.0, 1.0), g.range(-1.0, 1.0)) * 1e-3;
            sys.particles.omega[q] = g.range(-1.0, 1.0) * 1e-3 / d;
        }
        let mut energies = vec![];
        for _ in 0..10_000 {
            let (v0, w0) = (sys.particles.v.clone(), sys.particles.omega.clone());
            sys.step();
            let p = &sys.particles;
            // Kinetic energy at step n from the mean of the half-step velocities around it.
            let kinetic: f64 = (0..p.len())
                .map(|q| {
                    let v = (v0[q] + p.v[q]) / 2.0;
                    let w = (w0[q] + p.omega[q]) / 2.0;
                    0.5 * p.mass[q] * v.norm_squared() + 0.5 * p.inertia[q] * w * w
                })
                .sum();
            // The contact forces now held are those of step n: pair them with it.
            energies.push(kinetic + sys.elastic_energy());
        }
        let e0 = energies[0];
        let (lo, hi) =
            energies.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &e| (a.min(e), b.max(e)));
        let first: f64 = energies[..1000].iter().sum::<f64>() / 1000.0;
        let last: f64 = energies[9000..].iter().sum::<f64>() / 1000.0;
        eprintln!("energy band {:.3e}, drift {:.3e}", (hi - lo) / e0, (last - first) / e0);
        assert!((hi - lo) / e0 < 2e-2, "energy band {}", (hi - lo) / e0);
        assert!(((last - first) / e0).abs() < 1e-3, "secular drift {}", (last - first) / e0);
    }
}
