//! The BEM side of a case: boundary mesh, material, CQ contour and internal probe points.
//! Shared by `bem-assembler build` and the runner, so both derive the same geometry.

use crate::cq::{Contour, CqScheme};
use crate::kernels::Elastic;
use crate::mesh::{BoundaryMesh, P2};
use crate::operators::{Condensation, Operators, Target, Wanted};
use crate::{Error, Result};
use bemdem_model::case::{At, Case, Geometry, ProbeKind};

/// A BEM-only problem (coupled cases come with the coupling).
#[derive(Debug, Clone)]
pub struct BemProblem {
    /// Boundary mesh.
    pub mesh: BoundaryMesh,
    /// Material.
    pub material: Elastic,
    /// Thickness t_h, m.
    pub thickness: f64,
    /// CQ contour.
    pub contour: Contour,
    /// Internal points of the case's point probes, in case order.
    pub points: Vec<P2>,
}

fn invalid(key: &str, problem: impl Into<String>) -> Error {
    Error::Case { key: key.to_owned(), problem: problem.into() }
}

impl BemProblem {
    /// The BEM problem of a case without `[packing]`.
    pub fn from_case(case: &Case) -> Result<Self> {
        let m = &case.material;
        let material = Elastic::from_young(m.young, m.poisson, m.density);
        let mesh = match &case.geometry {
            Geometry::Cavity { inner_radius, element_length, .. } => {
                let h = element_length
                    .ok_or_else(|| invalid("geometry.element_length", "a BEM cavity needs element_length"))?;
                BoundaryMesh::circle_exterior(*inner_radius, h, "inner")?.translated(case.geometry.centre())
            }
            Geometry::Rod { length, height, element_length, .. } => {
                let h = element_length
                    .ok_or_else(|| invalid("geometry.element_length", "a BEM rod needs element_length"))?;
                BoundaryMesh::rectangle(0.0, *length, *height, h, ["bottom", "end", "top", "fixed"])?
            }
            Geometry::Domain { element_length, mesh, holes, .. } => {
                if holes.is_empty() {
                    return Err(invalid("geometry.mesh", "not read: load the case from its file"));
                }
                if mesh.is_none() && element_length.is_none() {
                    return Err(invalid("geometry.element_length", "a BEM-only domain needs element_length"));
                }
                let holes = case.hole_curves().map_err(|e| invalid("geometry.holes", e.to_string()))?;
                BoundaryMesh::holes_exterior(&holes, *element_length)?
            }
            Geometry::Polygon { .. } => {
                return Err(invalid("geometry.kind", "polygon geometries are DEM-only"));
            }
        };
        let contour = contour_of(case, 1)?;
        let mut points = vec![];
        for (i, p) in case.probes.iter().enumerate() {
            if let (ProbeKind::Point, Some(At::Point([x, y]))) = (p.kind, p.at) {
                let q = P2::new(x, y);
                point_probe_inside(&mesh, i, q)?;
                points.push(q);
            }
        }
        Ok(Self { mesh, material, thickness: case.model.thickness, contour, points })
    }

    /// What its assembly samples, with `condensation` for a coupled case.
    pub fn target<'a>(&'a self, condensation: Option<&'a Condensation>) -> Target<'a> {
        Target {
            mesh: &self.mesh,
            material: &self.material,
            thickness: self.thickness,
            contour: &self.contour,
            points: &self.points,
            condensation,
        }
    }

    /// Assembles this problem's CQ operators (see [`Target::build`]).
    pub fn operators(&self, want: Wanted, progress: &(dyn Fn(usize) + Sync)) -> Result<Operators> {
        self.target(None).build(want, progress)
    }

    /// beta = c_p Δt / (smallest element length): CQ-BEM accuracy degrades for small beta
    /// (below about 0.1) and, with BDF2, for very large ones.
    pub fn beta(&self) -> f64 {
        let min_len =
            (0..self.mesh.elements.len()).map(|e| self.mesh.length(e)).fold(f64::INFINITY, f64::min);
        self.material.c_p() * self.contour.dt / min_len
    }
}

/// The CQ contour of a case whose BEM steps `substeps` DEM steps at a time: method,
/// Δt_B = k time.dt, N_B = round(duration / Δt_B), eps and L from `[bem]` and `[time]`.
pub fn contour_of(case: &Case, substeps: usize) -> Result<Contour> {
    let method = CqScheme::from(case.bem.cq);
    if !(case.bem.cq_eps > 0.0 && case.bem.cq_eps < 1e-2) {
        return Err(invalid("bem.cq_eps", format!("must be in (0, 0.01), got {}", case.bem.cq_eps)));
    }
    let dt = case.time.dt * substeps as f64;
    let steps = case.time.steps_of(dt);
    if steps == 0 {
        return Err(invalid(
            "bem.dt",
            format!("the BEM step {dt} s is longer than twice time.duration = {} s", case.time.duration),
        ));
    }
    if let Some(l) = case.bem.cq_points
        && l < steps + 1
    {
        return Err(invalid("bem.cq_points", format!("must be at least N + 1 = {}, got {l}", steps + 1)));
    }
    Ok(Contour::with_points(method, dt, steps, case.bem.cq_eps, case.bem.cq_points.unwrap_or(steps + 1)))
}

/// Refuses point probe number `i` at `q` unless it lies inside the BEM domain of `mesh`, at
/// least half an element from its boundary (closer, eq. (35)'s integrals are nearly singular).
pub fn point_probe_inside(mesh: &BoundaryMesh, i: usize, q: P2) -> Result<()> {
    let near = (0..mesh.elements.len()).map(|e| mesh.distance_to_element(e, q)).fold(f64::INFINITY, f64::min);
    let min_len = (0..mesh.elements.len()).map(|e| mesh.length(e)).fold(f64::INFINITY, f64::min);
    let (x, y) = (q.x, q.y);
    if near < 0.5 * min_len {
        return Err(invalid(
            &format!("probe[{i}].at"),
            format!(
                "({x}, {y}) lies on or next to the boundary; a point probe must be inside the BEM domain (use a ring or section probe on the boundary)"
            ),
        ));
    }
    if !inside(mesh, q) {
        return Err(invalid(&format!("probe[{i}].at"), format!("({x}, {y}) is outside the BEM domain")));
    }
    Ok(())
}

/// Whether q is in the BEM domain (winding number of the boundary; exterior meshes wind -1
/// around points of the hole).
fn inside(mesh: &BoundaryMesh, q: P2) -> bool {
    let mut wind = 0.0;
    for &[a, b] in &mesh.elements {
        let (u, v) = (mesh.nodes[a] - q, mesh.nodes[b] - q);
        wind += u.perp(&v).atan2(u.dot(&v));
    }
    let turns = (wind / (2.0 * std::f64::consts::PI)).round() as i64;
    if mesh.exterior { turns == 0 } else { turns == 1 }
}
