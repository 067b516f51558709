//! The BEM side of a case: boundary mesh, material, CQ contour and internal probe points.
//! Shared by `bem-assembler build` and the runner, so both derive the same geometry.

use crate::cq::{Contour, CqScheme};
use crate::history_tail::HistoryPlan;
use crate::kernels::Elastic;
use crate::mesh::{BoundaryMesh, P2, Region};
use crate::operators::{Condensation, Operators, Target, Wanted};
use crate::{Error, Result};
use bemdem_model::case::{At, Case, Geometry, ProbeKind};
use bemdem_model::geometry::below_surface;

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
    /// A half-plane's truncation: per point probe, when waves from the loads first come back
    /// to it from the mesh's ends ([`truncation_times`]); empty for other regions.
    pub truncation: Vec<(String, f64)>,
    /// The fast history's settings (`bem.history = "fast"`), or None for the direct one.
    pub history: Option<HistoryPlan>,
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
            Geometry::Domain {
                element_length, surface: Some(surface), surface_element_length, mesh, ..
            } => {
                // A Gmsh mesh's line elements are the BEM's; vertices are cut at element_length.
                if mesh.is_none() && element_length.is_none() {
                    return Err(invalid("geometry.element_length", "a free surface needs element_length"));
                }
                half_plane_mesh(case, surface, surface_element_length.or(*element_length), *element_length)?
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
                if mesh.surface_point(q).is_some() {
                    continue; // read from the surface's own nodes, not an internal point
                }
                point_probe_inside(&mesh, i, q)?;
                points.push(q);
            }
        }
        let truncation = truncation_times(case, &mesh, material.c_p());
        // The history couples every boundary node with every other: J covers the S wave's time
        // across the whole boundary.
        let history =
            crate::history_tail::plan_of(case, &mesh, &contour, material.c_s(), &mesh.nodes, &points)?;
        Ok(Self { mesh, material, thickness: case.model.thickness, contour, points, truncation, history })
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
            loads: &[],
        }
    }

    /// Assembles this problem's CQ operators (see [`Target::build`]).
    pub fn operators(&self, want: Wanted, progress: &(dyn Fn(usize) + Sync)) -> Result<Operators> {
        crate::fast_history::build_operators(self.target(None), self.history, want, progress)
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

/// A domain's free surface as a half-plane mesh's chain: reversed, so that the region is on
/// the left of its elements, every edge cut at `h` (one element per edge without it, as a
/// Gmsh mesh's); with each element's name.
pub fn surface_chain(case: &Case, surface: &[[f64; 2]], h: Option<f64>) -> Result<(Vec<P2>, Vec<String>)> {
    let names = case.surface_edge_names();
    let (mut pts, mut edge_names) = (vec![], vec![]);
    let corners: Vec<P2> = surface.iter().rev().map(|&[x, y]| P2::new(x, y)).collect();
    for (k, w) in corners.windows(2).enumerate() {
        let m = h.map_or(1, |h| (((w[1] - w[0]).norm() / h).round() as usize).max(1));
        for j in 0..m {
            pts.push(w[0] + (w[1] - w[0]) * (j as f64 / m as f64));
            edge_names.push(names[names.len() - 1 - k].clone());
        }
    }
    pts.push(corners[corners.len() - 1]);
    if pts.len() < 3 {
        return Err(invalid("geometry.surface", "needs at least two elements: shorten element_length"));
    }
    Ok((pts, edge_names))
}

/// The half-plane of a BEM-only domain with a free surface: the surface's chain, cut at
/// `h_surface`, and the holes, cut at `h` (each edge one element without them, as a Gmsh
/// mesh's); each hole must lie below the surface.
fn half_plane_mesh(
    case: &Case,
    surface: &[[f64; 2]],
    h_surface: Option<f64>,
    h: Option<f64>,
) -> Result<BoundaryMesh> {
    let chain = surface_chain(case, surface, h_surface)?;
    let holes = if matches!(&case.geometry, Geometry::Domain { holes, .. } if !holes.is_empty()) {
        case.hole_curves().map_err(|e| invalid("geometry.holes", e.to_string()))?
    } else {
        vec![]
    };
    let loops = BoundaryMesh::holes_exterior(&holes, h)?;
    let mesh = BoundaryMesh::half_plane(chain, loops_of(&loops))
        .map_err(|e| invalid("geometry.surface", e.to_string()))?;
    let line: Vec<P2> = surface.iter().map(|&[x, y]| P2::new(x, y)).collect();
    for (k, hole) in loops_of(&loops).iter().enumerate() {
        if hole.0.iter().any(|&q| !below_surface(&line, q)) {
            return Err(invalid(
                &format!("geometry.holes[{k}]"),
                "is not below the free surface's meshed part: the BEM region is the half-plane on the surface's right",
            ));
        }
    }
    Ok(mesh)
}

/// The closed loops of a mesh of loops, as (nodes, edge names) in order.
fn loops_of(mesh: &BoundaryMesh) -> Vec<(Vec<P2>, Vec<String>)> {
    let mut out: Vec<(Vec<P2>, Vec<String>)> = vec![];
    let mut start = 0;
    for (e, &[a, b]) in mesh.elements.iter().enumerate() {
        if e == start {
            out.push((vec![], vec![]));
        }
        let last = out.last_mut().expect("a loop was started");
        last.0.push(mesh.nodes[a]);
        last.1.push(mesh.element_names[e].clone());
        if b == mesh.elements[start][0] {
            start = e + 1;
        }
    }
    out
}

/// When the truncation of a half-plane's surface is first felt at each point probe: the
/// shortest path of a P wave from a loaded boundary of the mesh (and, when a load is not on the
/// mesh, as in a coupled case whose DEM applies it, from every boundary but the surface: the
/// interface) to one of the mesh's two ends and on to the probe, over c_p. Until then the
/// truncated mesh gives the half-plane's answer; after it, waves the mesh's ends sent back
/// arrive.
pub fn truncation_times(case: &Case, mesh: &BoundaryMesh, c_p: f64) -> Vec<(String, f64)> {
    let Some(rays) = crate::half_plane::surface_rays(mesh) else { return vec![] };
    let loaded: Vec<&str> = case.load.all().iter().map(|l| l.boundary.as_str()).collect();
    let mut sources: Vec<usize> =
        (0..mesh.elements.len()).filter(|&e| loaded.contains(&mesh.element_names[e].as_str())).collect();
    // A load not on the mesh (there is at least one load) is the DEM's.
    if loaded.iter().any(|&l| !mesh.element_names.iter().any(|n| n == l)) {
        let surface = mesh.surface_elements();
        let interface: Vec<usize> =
            (0..mesh.elements.len()).filter(|e| !surface.contains(e) && !sources.contains(e)).collect();
        sources.extend(interface);
    }
    let from_load =
        |end: P2| sources.iter().map(|&e| mesh.distance_to_element(e, end)).fold(f64::INFINITY, f64::min);
    case.probes
        .iter()
        .filter_map(|p| match (p.kind, p.at) {
            (ProbeKind::Point, Some(At::Point([x, y]))) => {
                let q = P2::new(x, y);
                let path = rays
                    .iter()
                    .map(|r| from_load(r.origin) + (r.origin - q).norm())
                    .fold(f64::INFINITY, f64::min);
                Some((p.name.clone(), path / c_p))
            }
            _ => None,
        })
        .collect()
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
    match mesh.region {
        Region::Exterior => turns == 0,
        Region::Bounded => turns == 1,
        // The open surface winds a fraction of a turn: round the holes' part alone.
        Region::HalfPlane => below_surface(&ground_line(mesh), q) && holes_winding(mesh, q) == 0,
    }
}

/// A half-plane mesh's surface as the case gives it, with the ground on its right: the
/// surface elements' nodes in reverse order.
fn ground_line(mesh: &BoundaryMesh) -> Vec<P2> {
    let surface = mesh.surface_elements();
    let mut line: Vec<P2> = surface.iter().map(|&e| mesh.nodes[mesh.elements[e][0]]).collect();
    if let Some(&e) = surface.last() {
        line.push(mesh.nodes[mesh.elements[e][1]]);
    }
    line.reverse();
    line
}

/// Turns of a half-plane's holes about `q` (-1 inside a clockwise hole).
fn holes_winding(mesh: &BoundaryMesh, q: P2) -> i64 {
    let surface = mesh.surface_elements();
    let wind: f64 = (0..mesh.elements.len())
        .filter(|e| !surface.contains(e))
        .map(|e| {
            let [a, b] = mesh.elements[e];
            let (u, v) = (mesh.nodes[a] - q, mesh.nodes[b] - q);
            u.perp(&v).atan2(u.dot(&v))
        })
        .sum();
    (wind / (2.0 * std::f64::consts::PI)).round() as i64
}
