//! Probes (DESIGN §7): what goes into probes.csv, one or two columns each.
//!
//! Over particles: a `section` probe averages u_x of the particles centred within r_p / 2 of
//! the line x = at; a `ring` probe averages the radial displacement of the particles centred
//! within r_p / 2 of the circle |x| = radius; a `point` probe follows the nearest particle.

use crate::{Error, Result};
use bemdem_dem::Particles;
use bemdem_model::case::{At, Case, ProbeKind};

/// What a probe averages.
#[derive(Debug, Clone, PartialEq)]
enum Select {
    /// Mean x-displacement of these particles.
    MeanX(Vec<usize>),
    /// Mean radial displacement of these particles about a centre (the cavity's).
    MeanRadial(Vec<usize>, nalgebra::Vector2<f64>),
    /// Both components of one particle.
    Particle(usize),
}

/// A probe over particles.
#[derive(Debug, Clone, PartialEq)]
pub struct Probe {
    /// Probe name.
    pub name: String,
    select: Select,
}

impl Probe {
    /// Column names, e.g. `tip.ux` or `C.ux`, `C.uy`.
    pub fn columns(&self) -> Vec<String> {
        match self.select {
            Select::MeanX(_) => vec![format!("{}.ux", self.name)],
            Select::MeanRadial(..) => vec![format!("{}.ur", self.name)],
            Select::Particle(_) => vec![format!("{}.ux", self.name), format!("{}.uy", self.name)],
        }
    }

    /// Appends this probe's values at the current state.
    pub fn sample(&self, p: &Particles, out: &mut Vec<f64>) {
        match &self.select {
            Select::MeanX(ids) => {
                out.push(ids.iter().map(|&q| p.displacement(q).x).sum::<f64>() / ids.len() as f64)
            }
            Select::MeanRadial(ids, o) => out.push(
                ids.iter().map(|&q| p.displacement(q).dot(&(p.x0[q] - o).normalize())).sum::<f64>()
                    / ids.len() as f64,
            ),
            Select::Particle(q) => {
                let u = p.displacement(*q);
                out.push(u.x);
                out.push(u.y);
            }
        }
    }

    /// The particles the probe reads.
    pub fn particles(&self) -> &[usize] {
        match &self.select {
            Select::MeanX(ids) | Select::MeanRadial(ids, _) => ids,
            Select::Particle(q) => std::slice::from_ref(q),
        }
    }
}

/// The case's probes, resolved against the particles at t = 0, except those numbered in
/// `elsewhere` (read by the BEM).
pub fn particle_probes(case: &Case, p: &Particles, elsewhere: &[usize]) -> Result<Vec<Probe>> {
    case.probes
        .iter()
        .enumerate()
        .filter(|(i, _)| !elsewhere.contains(i))
        .map(|(i, spec)| {
            let select = match (spec.kind, spec.at, spec.radius) {
                (ProbeKind::Section, Some(At::X(x)), _) => {
                    let ids: Vec<usize> =
                        (0..p.len()).filter(|&q| (p.x0[q].x - x).abs() < 0.5 * p.radius[q]).collect();
                    if ids.is_empty() {
                        return Err(Error::case(
                            format!("probe[{i}].at"),
                            format!("no particle is centred near x = {x}"),
                        ));
                    }
                    Select::MeanX(ids)
                }
                (ProbeKind::Ring, _, Some(r)) => {
                    let o = case.geometry.centre();
                    let ids: Vec<usize> = (0..p.len())
                        .filter(|&q| ((p.x0[q] - o).norm() - r).abs() < 0.5 * p.radius[q])
                        .collect();
                    if ids.is_empty() {
                        return Err(Error::case(
                            format!("probe[{i}].radius"),
                            format!("no particle is centred near r = {r}"),
                        ));
                    }
                    Select::MeanRadial(ids, o)
                }
                (ProbeKind::Point, Some(At::Point([x, y])), _) => {
                    let at = nalgebra::Vector2::new(x, y);
                    let q = (0..p.len())
                        .min_by(|&a, &b| (p.x0[a] - at).norm().total_cmp(&(p.x0[b] - at).norm()))
                        .ok_or_else(|| Error::case(format!("probe[{i}]"), "there are no particles"))?;
                    Select::Particle(q)
                }
                _ => return Err(Error::case(format!("probe[{i}]"), "kind and position do not match")),
            };
            Ok(Probe { name: spec.name.clone(), select })
        })
        .collect()
}
