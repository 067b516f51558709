//! Loads on BEM boundaries as nodal forces: a BEM-only case's loads, and the loads on the
//! free surface of a coupled case (the BEM side of its interface, issue 14).
//!
//! A load of unit magnitude is a traction on the traction nodes of its boundary's elements:
//! a pressure t = -n (n the outward normal of the BEM domain: it pushes into the ground), a
//! force t = n / (L t_h) spread over the boundary's length L. N (eqs. 37-38,
//! [`crate::assembly::traction_to_force`]) turns it into nodal forces; the load at t is that
//! vector times magnitude * history(t).

use crate::mesh::BoundaryMesh;
use crate::traction_space::TractionSpace;
use crate::{Error, Result};
use bemdem_model::case::{LoadKind, LoadSection};

/// The nodal forces (2n, x and y per node) of `load` at unit magnitude on `mesh`; `n_mat` is N
/// (2n x 2nt, row-major), `thickness` t_h. Errors name `key.boundary` when no element of the
/// mesh has the load's boundary name.
pub fn unit_nodal_forces(
    mesh: &BoundaryMesh,
    n_mat: &[f64],
    thickness: f64,
    load: &LoadSection,
    key: &str,
) -> Result<Vec<f64>> {
    let name = load.boundary.as_str();
    let loaded: Vec<usize> = (0..mesh.elements.len()).filter(|&e| mesh.element_names[e] == name).collect();
    if loaded.is_empty() {
        let mut names = mesh.element_names.clone();
        names.sort();
        names.dedup();
        return Err(Error::Case {
            key: format!("{key}.boundary"),
            problem: format!("no boundary called \"{name}\"; this geometry has {}", names.join(", ")),
        });
    }
    let total: f64 = loaded.iter().map(|&e| mesh.length(e)).sum();
    // Traction nodes take the traction of their element (the load's ends are corners of the
    // traction space, so no node is shared by a loaded and an unloaded element).
    let ts = TractionSpace::new(mesh);
    let mut t = vec![0.0; 2 * ts.len()];
    for (k, &e) in ts.owner.iter().enumerate() {
        if mesh.element_names[e] != name {
            continue;
        }
        let n = ts.normal(mesh, k);
        let v = match load.kind {
            LoadKind::Pressure => -n,
            LoadKind::Force => n / (total * thickness),
        };
        t[2 * k] = v.x;
        t[2 * k + 1] = v.y;
    }
    let cols = t.len();
    Ok((0..2 * mesh.node_count()).map(|i| (0..cols).map(|j| n_mat[i * cols + j] * t[j]).sum()).collect())
}

/// The loads' values at the levels of a march's history, for the convolutions with their
/// response ([`crate::operators::LoadResponse`]): `factors(t)` gives each load's magnitude
/// times history at t. A multistep scheme (one stage, c = 1) samples t_j = j Δt for
/// j = 0..=steps, as a BEM-only march does; a Runge-Kutta scheme the stage times
/// t_j + c_i Δt of each step j < steps, stage-major (entry i loads + l), as its stage blocks.
pub fn load_levels(factors: impl Fn(f64) -> Vec<f64>, dt: f64, nodes: &[f64], steps: usize) -> Vec<Vec<f64>> {
    if nodes.len() == 1 {
        return (0..=steps).map(|j| factors(j as f64 * dt)).collect();
    }
    (0..steps).map(|j| nodes.iter().flat_map(|&c| factors((j as f64 + c) * dt)).collect()).collect()
}
