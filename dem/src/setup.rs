//! From a case and its packing to a DEM model at t = 0 (paper §4.1-4.2, DESIGN §3):
//! effective density (eqs. 50, 52), masses, micro moduli (eq. 51 or per-bond scaling),
//! bonds, fixities and loads.

use crate::V2;
use crate::contact::{ContactLaw, ContactProps, ContactState, Contacts};
use crate::detect::near_pairs;
use crate::particles::{Kinematics, Particles};
use crate::system::{DemSystem, ExternalLoad, LoadTerm, StiffnessRule};
use crate::{Error, Result};
use bemdem_model::case::{Case, LoadKind, StiffnessScaling};
use bemdem_model::packing::Packing;

pub use bemdem_model::geometry::INTERFACE;

/// Verlet skin as a fraction of the smallest radius.
const SKIN_FRACTION: f64 = 0.2;

/// Builds the DEM model of `case` on `packing`.
pub fn build_system(case: &Case, packing: &Packing) -> Result<DemSystem> {
    let contact =
        case.contact.as_ref().ok_or_else(|| Error::case("contact", "the DEM needs a [contact] section"))?;
    let region = case.region()?.ok_or_else(|| Error::case("geometry", "this geometry has no DEM region"))?;
    let th = case.model.thickness;
    let mat = &case.material;
    let masses = packing.masses(region.area(), mat.density, th);
    let mut particles = Particles::default();
    for (q, &m) in masses.iter().enumerate() {
        particles.push(packing.centre[q], packing.radius[q], m, packing.alpha[q]);
    }
    let fixed = case.fixed_boundaries();
    for node in &packing.lining {
        let q = node.particle;
        if fixed.iter().any(|b| node.on(b)) {
            particles.kinematics[q] = Kinematics::Fixed;
            particles.rotation_fixed[q] = true;
        } else if node.on(INTERFACE) {
            // Paper §4.1: interface translations are coupled, rotations fixed.
            particles.kinematics[q] = Kinematics::Coupled;
            particles.rotation_fixed[q] = true;
        }
    }
    let e_micro: Vec<f64> = match contact.stiffness_scaling {
        StiffnessScaling::Bond => vec![mat.young * contact.f_e; packing.len()],
        StiffnessScaling::Particle => packing.alpha.iter().map(|a| mat.young * contact.f_e * a).collect(),
    };
    let stiffness = StiffnessRule {
        prefactor: contact.stiffness_prefactor.value(),
        e_micro,
        eta: contact.eta,
        scale_by_alpha: contact.stiffness_scaling == StiffnessScaling::Bond,
        thickness: th,
    };
    let rmin = packing.radius.iter().copied().fold(f64::INFINITY, f64::min);
    let mut contacts = Contacts::default();
    for (i, j) in near_pairs(
        &particles.x,
        &particles.radius,
        contact.bond_gap * packing.radius.iter().copied().fold(0.0, f64::max),
    ) {
        let (a, b) = (i as usize, j as usize);
        let gap = (particles.x[a] - particles.x[b]).norm() - particles.radius[a] - particles.radius[b];
        if gap < contact.bond_gap * particles.radius[a].min(particles.radius[b]) {
            let (kn, ks) = stiffness.pair(&particles, a, b);
            contacts.push(
                ContactProps { i, j, kn, ks },
                ContactState { bonded: true, alive: true, ..Default::default() },
            );
            particles.initial_bonds[a] += 1;
            particles.initial_bonds[b] += 1;
        }
    }
    let law = ContactLaw {
        phi_n: contact.normal_cohesion.0,
        phi_s: contact.shear_cohesion.0,
        tan_friction: contact.friction_angle.to_radians().tan(),
    };
    let load = external_load(case, packing)?;
    Ok(DemSystem::new(particles, contacts, law, stiffness, load, case.time.dt, SKIN_FRACTION * rmin))
}

/// Per-particle force of a unit load magnitude on each load's boundary: a pressure acts on
/// tributary lengths along the inward normal (p * l * t_h); a force is shared by tributary
/// length along the outward normal (positive pulls).
fn external_load(case: &Case, packing: &Packing) -> Result<ExternalLoad> {
    let mut terms = vec![];
    // Loads on the free surface of a coupled case act on the BEM, through its operators.
    for (key, load) in case.load.keyed().filter(|(_, l)| !case.load_on_bem_side(l)) {
        let name = load.boundary.as_str();
        let mut unit_force = vec![V2::zeros(); packing.len()];
        let total: f64 = packing
            .lining
            .iter()
            .flat_map(|n| &n.tributaries)
            .filter(|t| t.boundary == name)
            .map(|t| t.half_length)
            .sum();
        if total == 0.0 {
            // The free surface's edges are loadable too (by the BEM).
            let surface = case.surface_edge_names();
            let mut names: Vec<&str> = packing
                .lining
                .iter()
                .flat_map(|n| &n.tributaries)
                .map(|t| t.boundary.as_str())
                .chain(surface.iter().map(String::as_str))
                .collect();
            names.sort_unstable();
            names.dedup();
            return Err(Error::case(
                format!("{key}.boundary"),
                format!("no boundary called \"{name}\"; this geometry has {}", names.join(", ")),
            ));
        }
        for node in &packing.lining {
            for t in node.tributaries.iter().filter(|t| t.boundary == name) {
                unit_force[node.particle] += match load.kind {
                    LoadKind::Pressure => t.inward_normal * (t.half_length * case.model.thickness),
                    LoadKind::Force => -t.inward_normal * (t.half_length / total),
                };
            }
        }
        terms.push(LoadTerm { unit_force, magnitude: load.magnitude, history: load.history_at(&key)? });
    }
    if terms.is_empty() {
        // Every load is on the BEM side: the DEM's external load is zero (one term, as always).
        terms.push(LoadTerm {
            unit_force: vec![V2::zeros(); packing.len()],
            magnitude: 0.0,
            history: bemdem_model::history::History::Step,
        });
    }
    Ok(ExternalLoad { terms })
}

#[cfg(test)]
mod tests {
    use super::*;
    use bemdem_model::case::Case;

    const ROD: &str = include_str!("../../data/cases/rod-dem.toml");

    fn system(overrides: &[&str]) -> (Case, DemSystem) {
        let o: Vec<String> = overrides.iter().map(|s| s.to_string()).collect();
        let case = Case::from_toml(ROD, &o).unwrap();
        let region = case.region().unwrap().unwrap();
        let packing = bemdem_model::packing::generate(&region, &case.packing_spec().unwrap()).unwrap();
        let sys = build_system(&case, &packing).unwrap();
        (case, sys)
    }

    #[test]
    fn particles_carry_exactly_the_continuum_mass() {
        for kind in ["regular", "irregular"] {
            let (case, sys) =
                system(&[&format!("packing.kind={kind}"), "geometry.length=0.5", "geometry.dem_length=0.5"]);
            let total: f64 = sys.particles.mass.iter().sum();
            let want = case.material.density * 0.5 * 0.25 * case.model.thickness;
            assert!((total / want - 1.0).abs() < 1e-12, "{kind}: {total} vs {want}");
        }
    }

    #[test]
    fn regular_lattice_bonds_have_the_exact_stiffness_of_the_continuum() {
        // f_E = 2 / D with the YADE prefactor: kn = E t_h inside, E t_h / 2 along the edges.
        let (case, sys) = system(&[]);
        let e = case.material.young;
        let mut kinds = std::collections::BTreeMap::new();
        for c in &sys.contacts.props {
            *kinds.entry((c.kn / e * 1e6).round() as i64).or_insert(0) += 1;
            assert_eq!(c.kn, c.ks, "eta = 1");
        }
        // 1690 bonds: 2 * (80 + 10) along the boundary at half stiffness, the rest full.
        assert_eq!(kinds.get(&500_000), Some(&180));
        assert_eq!(kinds.get(&1_000_000), Some(&(1690 - 180)));
        let (_, paper) = system(&["contact.stiffness_prefactor=paper", "contact.stiffness_scaling=particle"]);
        let kmax = paper.contacts.props.iter().map(|c| c.kn).fold(0.0, f64::max);
        assert!((kmax / (2.0 * e) - 1.0).abs() < 1e-12, "paper's eq. (23): twice as stiff inside");
    }

    #[test]
    fn end_force_and_pressure_loads_add_up_to_their_totals() {
        let (_, sys) = system(&[]);
        let total = sys.load.terms[0].unit_force.iter().fold(V2::zeros(), |a, f| a + f);
        assert!((total - V2::new(1.0, 0.0)).norm() < 1e-12, "a force pulls along +x: {total:?}");
        let (case, sys) = system(&["load.kind=pressure", "load.boundary=top"]);
        let total = sys.load.terms[0].unit_force.iter().fold(V2::zeros(), |a, f| a + f);
        let want = V2::new(0.0, -2.0 * case.model.thickness);
        assert!((total - want).norm() < 1e-12, "pressure pushes into the rod: {total:?}");
    }

    #[test]
    fn the_fixed_end_is_held_and_nothing_is_coupled_in_a_dem_only_rod() {
        let (_, sys) = system(&[]);
        let p = &sys.particles;
        let fixed: Vec<usize> = (0..p.len()).filter(|&q| p.kinematics[q] == Kinematics::Fixed).collect();
        assert_eq!(fixed.len(), 11);
        assert!(fixed.iter().all(|&q| p.x0[q].x == 0.0 && p.rotation_fixed[q]));
        assert!(!p.kinematics.contains(&Kinematics::Coupled));
    }
}
