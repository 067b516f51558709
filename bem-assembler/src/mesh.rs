//! Boundary meshes: polylines of straight 2-node elements, closed loops and (for a half-plane)
//! one open free-surface chain.
//!
//! Element e joins nodes a -> b; its unit normal is the right-hand normal of b - a and points
//! out of the BEM domain, which lies on the left of every element. A bounded domain is
//! therefore traversed counter-clockwise, the exterior of a closed curve (an infinite medium)
//! clockwise, and a ground surface above a half-plane from right to left. Displacements are linear and
//! continuous (nodal), tractions constant per element: G is square (one traction per element,
//! as many elements as nodes on closed curves) and corners need no special treatment.

use crate::{Error, Result};
use nalgebra::Vector2;

/// A point, m.
pub type P2 = Vector2<f64>;

/// Which side of its curves the BEM domain lies on ([`BoundaryMesh::region`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Region {
    /// Inside one counter-clockwise loop.
    Bounded,
    /// The infinite exterior of clockwise loops.
    Exterior,
    /// Below an open free-surface chain and outside clockwise loops (holes): a half-plane
    /// whose surface goes on to infinity along the line of the chain's end elements.
    HalfPlane,
}

impl Region {
    /// The code the operator file stores (attribute `exterior`: 0 and 1 as before).
    pub fn code(self) -> u8 {
        match self {
            Self::Bounded => 0,
            Self::Exterior => 1,
            Self::HalfPlane => 2,
        }
    }

    /// The region of a stored code.
    pub fn from_code(code: f64) -> Option<Self> {
        [Self::Bounded, Self::Exterior, Self::HalfPlane].into_iter().find(|r| f64::from(r.code()) == code)
    }

    /// "bounded", "exterior (infinite)" or "half-plane", for messages.
    pub fn describe(self) -> &'static str {
        match self {
            Self::Bounded => "bounded",
            Self::Exterior => "exterior (infinite)",
            Self::HalfPlane => "half-plane",
        }
    }
}

/// A boundary mesh with named element groups.
#[derive(Debug, Clone, PartialEq)]
pub struct BoundaryMesh {
    /// Node coordinates.
    pub nodes: Vec<P2>,
    /// Elements (a, b).
    pub elements: Vec<[usize; 2]>,
    /// Boundary name of each element ("interface", "end", "fixed", "inner", ...).
    pub element_names: Vec<String>,
    /// Which side of the curves the domain is.
    pub region: Region,
}

impl BoundaryMesh {
    /// A mesh from closed loops of nodes, each with one name per edge (edge k joins node k to
    /// k + 1). Checks orientation against `exterior`, zero-length edges and self-intersection.
    pub fn from_loops(loops: Vec<(Vec<P2>, Vec<String>)>, exterior: bool) -> Result<Self> {
        let region = if exterior { Region::Exterior } else { Region::Bounded };
        let mut mesh = Self { nodes: vec![], elements: vec![], element_names: vec![], region };
        for (k, (pts, names)) in loops.into_iter().enumerate() {
            let n = pts.len();
            if n < 3 || names.len() != n {
                return Err(Error::Mesh {
                    problem: format!("loop {k}: needs >= 3 nodes and one name per edge"),
                });
            }
            let area: f64 = 0.5 * (0..n).map(|i| pts[i].perp(&pts[(i + 1) % n])).sum::<f64>();
            if (area > 0.0) == exterior {
                return Err(Error::Mesh {
                    problem: format!(
                        "loop {k} runs {}: a {} domain needs it {}",
                        if area > 0.0 { "counter-clockwise" } else { "clockwise" },
                        if exterior { "exterior" } else { "bounded" },
                        if exterior { "clockwise" } else { "counter-clockwise" }
                    ),
                });
            }
            let base = mesh.nodes.len();
            for i in 0..n {
                let (a, b) = (pts[i], pts[(i + 1) % n]);
                if (b - a).norm() <= 1e-12 * (a.norm() + b.norm() + 1e-300) {
                    return Err(Error::Mesh { problem: format!("loop {k}: element {i} has zero length") });
                }
                mesh.elements.push([base + i, base + (i + 1) % n]);
                mesh.element_names.push(names[i].clone());
            }
            mesh.nodes.extend(pts);
        }
        mesh.check_intersections()?;
        Ok(mesh)
    }

    /// A half-plane: the open free-surface chain `surface` (nodes in order, one name per
    /// edge; the domain on its left, so a horizontal ground surface runs from right to left)
    /// and clockwise holes below it. The chain's first and last elements must lie on one
    /// straight line, along which the surface continues to infinity
    /// ([`crate::half_plane::surface_tail`]).
    pub fn half_plane(surface: (Vec<P2>, Vec<String>), holes: Vec<(Vec<P2>, Vec<String>)>) -> Result<Self> {
        let (pts, names) = surface;
        let n = pts.len();
        if n < 3 || names.len() + 1 != n {
            return Err(Error::Mesh {
                problem: "the free surface needs >= 3 nodes and one name per edge".into(),
            });
        }
        let mut mesh = Self::from_loops(holes, true)?;
        mesh.region = Region::HalfPlane;
        let base = mesh.nodes.len();
        for i in 0..n - 1 {
            let (a, b) = (pts[i], pts[i + 1]);
            if (b - a).norm() <= 1e-12 * (a.norm() + b.norm() + 1e-300) {
                return Err(Error::Mesh { problem: format!("free surface: element {i} has zero length") });
            }
            mesh.elements.push([base + i, base + i + 1]);
            mesh.element_names.push(names[i].clone());
        }
        if !bemdem_model::geometry::ends_collinear(&pts) {
            return Err(Error::Mesh {
                problem: "free surface: its first and last elements must lie on one straight line \
                          (the surface goes on along it to infinity)"
                    .into(),
            });
        }
        mesh.nodes.extend(pts);
        mesh.check_intersections()?;
        Ok(mesh)
    }

    /// Where `q` lies on a half-plane's free surface: (element, local coordinate), within
    /// 1e-9 of the element's length; none elsewhere or for other regions. Point probes there
    /// read the surface's nodal displacements, interpolated.
    pub fn surface_point(&self, q: P2) -> Option<(usize, f64)> {
        if self.region != Region::HalfPlane {
            return None;
        }
        self.surface_elements().into_iter().find_map(|e| {
            let [a, b] = self.elements[e];
            let (pa, pb) = (self.nodes[a], self.nodes[b]);
            let t = (q - pa).dot(&(pb - pa)) / (pb - pa).norm_squared();
            let on = (0.0..=1.0).contains(&t) && self.distance_to_element(e, q) <= 1e-9 * self.length(e);
            on.then_some((e, t))
        })
    }

    /// The free surface's two ends, where it goes on to infinity: (end node, direction away
    /// from the mesh) for its first and its last node; none unless a half-plane.
    pub fn surface_rays(&self) -> Option<[(P2, P2); 2]> {
        if self.region != Region::HalfPlane {
            return None;
        }
        let chain = self.surface_elements();
        let (&e_first, &e_last) = (chain.first()?, chain.last()?);
        let dir = |e: usize| (self.nodes[self.elements[e][1]] - self.nodes[self.elements[e][0]]).normalize();
        let node = |e: usize, end: usize| self.nodes[self.elements[e][end]];
        Some([(node(e_first, 0), -dir(e_first)), (node(e_last, 1), dir(e_last))])
    }

    /// The free surface's elements in order along it (a half-plane's open chain; none for
    /// closed loops).
    pub fn surface_elements(&self) -> Vec<usize> {
        let n = self.nodes.len();
        let (mut outgoing, mut has_in) = (vec![usize::MAX; n], vec![false; n]);
        for (e, &[a, b]) in self.elements.iter().enumerate() {
            outgoing[a] = e;
            has_in[b] = true;
        }
        let Some(mut node) = (0..n).find(|&j| outgoing[j] != usize::MAX && !has_in[j]) else { return vec![] };
        let mut out = vec![];
        while outgoing[node] != usize::MAX && out.len() < self.elements.len() {
            out.push(outgoing[node]);
            node = self.elements[outgoing[node]][1];
        }
        out
    }

    fn check_intersections(&self) -> Result<()> {
        let seg = |e: &[usize; 2]| (self.nodes[e[0]], self.nodes[e[1]]);
        for (i, ei) in self.elements.iter().enumerate() {
            for (j, ej) in self.elements.iter().enumerate().skip(i + 1) {
                if ei.iter().any(|a| ej.contains(a)) {
                    continue;
                }
                let ((p, q), (r, s)) = (seg(ei), seg(ej));
                let d = |a: P2, b: P2, c: P2| (b - a).perp(&(c - a));
                let (d1, d2, d3, d4) = (d(p, q, r), d(p, q, s), d(r, s, p), d(r, s, q));
                let crossing = if d1 == 0.0 && d2 == 0.0 {
                    // Collinear: they meet where their projections on p -> q overlap.
                    let t = |x: P2| (x - p).dot(&(q - p)) / (q - p).norm_squared();
                    let (lo, hi) = (t(r).min(t(s)), t(r).max(t(s)));
                    hi >= 0.0 && lo <= 1.0
                } else {
                    d1 * d2 <= 0.0 && d3 * d4 <= 0.0
                };
                if crossing {
                    return Err(Error::Mesh {
                        problem: format!("the boundary intersects itself: elements {i} and {j}"),
                    });
                }
            }
        }
        Ok(())
    }

    /// Number of nodes.
    pub fn node_count(&self) -> usize {
        self.nodes.len()
    }

    /// Length of element e.
    pub fn length(&self, e: usize) -> f64 {
        let [a, b] = self.elements[e];
        (self.nodes[b] - self.nodes[a]).norm()
    }

    /// Distance from `q` to element e (to its nearest point, an end point included).
    pub fn distance_to_element(&self, e: usize, q: P2) -> f64 {
        let [a, b] = self.elements[e];
        let (pa, pb) = (self.nodes[a], self.nodes[b]);
        let t = ((q - pa).dot(&(pb - pa)) / (pb - pa).norm_squared()).clamp(0.0, 1.0);
        (pa + (pb - pa) * t - q).norm()
    }

    /// Unit outward normal of element e (right-hand normal of b - a).
    pub fn normal(&self, e: usize) -> P2 {
        let [a, b] = self.elements[e];
        let t = (self.nodes[b] - self.nodes[a]) / self.length(e);
        P2::new(t.y, -t.x)
    }

    /// The exterior of a circle of `radius` about the origin: n = max(8, round(2 pi R / h))
    /// nodes at angles 2 pi j / n (node 0 at angle 0), traversed clockwise.
    pub fn circle_exterior(radius: f64, element_length: f64, name: &str) -> Result<Self> {
        let n = ((2.0 * std::f64::consts::PI * radius / element_length).round() as usize).max(8);
        let pts: Vec<P2> = (0..n)
            .map(|j| {
                let t = -2.0 * std::f64::consts::PI * j as f64 / n as f64;
                P2::new(t.cos(), t.sin()) * radius
            })
            .collect();
        Self::from_loops(vec![(pts, vec![name.to_owned(); n])], true)
    }

    /// The exterior of polygonal holes (curves of [`bemdem_model::geometry::Curve::polygon`],
    /// counter-clockwise), each edge cut into round(length / element_length) elements that
    /// keep its name (one element per edge without `element_length`: a Gmsh mesh's own); the
    /// loops run clockwise, as an exterior domain needs.
    pub fn holes_exterior(
        holes: &[bemdem_model::geometry::Curve],
        element_length: Option<f64>,
    ) -> Result<Self> {
        let mut loops = vec![];
        for hole in holes {
            let bemdem_model::geometry::Curve::Polygon { vertices, edge_names } = hole else {
                return Err(Error::Mesh { problem: "a domain's holes are polygons".into() });
            };
            let (mut pts, mut names) = (vec![], vec![]);
            let n = vertices.len();
            // Clockwise: vertices in reverse, edge k of the reversed loop is edge n - 1 - k.
            for k in 0..n {
                let (a, b) = (vertices[(n - k) % n], vertices[(2 * n - k - 1) % n]);
                let name = &edge_names[(2 * n - k - 1) % n];
                let m = element_length.map_or(1, |h| (((b - a).norm() / h).round() as usize).max(1));
                for j in 0..m {
                    pts.push(a + (b - a) * (j as f64 / m as f64));
                    names.push(name.clone());
                }
            }
            loops.push((pts, names));
        }
        Self::from_loops(loops, true)
    }

    /// The mesh moved by `d` (a cavity off the origin).
    pub fn translated(mut self, d: P2) -> Self {
        for p in &mut self.nodes {
            *p += d;
        }
        self
    }

    /// A rectangle [x0, x1] x [0, h], counter-clockwise from (x0, 0), each side cut into
    /// round(length / element_length) elements, sides named bottom, right, top, left.
    pub fn rectangle(x0: f64, x1: f64, h: f64, element_length: f64, names: [&str; 4]) -> Result<Self> {
        let corners = [P2::new(x0, 0.0), P2::new(x1, 0.0), P2::new(x1, h), P2::new(x0, h)];
        let (mut pts, mut nm) = (vec![], vec![]);
        for k in 0..4 {
            let (a, b) = (corners[k], corners[(k + 1) % 4]);
            let m = (((b - a).norm() / element_length).round() as usize).max(1);
            for j in 0..m {
                pts.push(a + (b - a) * (j as f64 / m as f64));
                nm.push(names[k].to_owned());
            }
        }
        Self::from_loops(vec![(pts, nm)], false)
    }

    /// Elements touching each node (two on closed curves, one at a free surface's ends).
    pub fn node_elements(&self) -> Vec<Vec<usize>> {
        let mut out = vec![vec![]; self.nodes.len()];
        for (e, el) in self.elements.iter().enumerate() {
            out[el[0]].push(e);
            out[el[1]].push(e);
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn circle_exterior_normals_point_into_the_cavity() {
        let m = BoundaryMesh::circle_exterior(1.0, 0.1, "inner").unwrap();
        assert_eq!(m.node_count(), 63);
        for e in 0..m.elements.len() {
            let [a, b] = m.elements[e];
            let mid = (m.nodes[a] + m.nodes[b]) / 2.0;
            assert!(m.normal(e).dot(&mid) < 0.0);
        }
    }

    #[test]
    fn rectangle_normals_point_out_and_names_follow_the_sides() {
        let m = BoundaryMesh::rectangle(0.0, 2.0, 0.25, 0.125, ["bottom", "end", "top", "fixed"]).unwrap();
        assert_eq!(m.elements.len(), 2 * (16 + 2));
        for e in 0..m.elements.len() {
            let [a, _] = m.elements[e];
            let n = m.normal(e);
            let want = match m.element_names[e].as_str() {
                "bottom" => P2::new(0.0, -1.0),
                "end" => P2::new(1.0, 0.0),
                "top" => P2::new(0.0, 1.0),
                _ => P2::new(-1.0, 0.0),
            };
            assert!((n - want).norm() < 1e-14, "element {e} from {:?}", m.nodes[a]);
        }
    }

    #[test]
    fn wrong_orientation_open_curves_and_self_intersections_are_refused() {
        let sq = vec![P2::new(0.0, 0.0), P2::new(1.0, 0.0), P2::new(1.0, 1.0), P2::new(0.0, 1.0)];
        let names = vec!["a".to_string(); 4];
        let e = BoundaryMesh::from_loops(vec![(sq.clone(), names.clone())], true).unwrap_err().to_string();
        assert!(e.contains("counter-clockwise") && e.contains("exterior"), "{e}");
        let bow = vec![P2::new(0.0, 0.0), P2::new(1.0, 1.0), P2::new(1.0, 0.0), P2::new(0.0, 1.0)];
        assert!(BoundaryMesh::from_loops(vec![(bow, names.clone())], false).is_err());
        let dup = vec![P2::new(0.0, 0.0), P2::new(0.0, 0.0), P2::new(1.0, 0.0), P2::new(0.0, 1.0)];
        let e = BoundaryMesh::from_loops(vec![(dup, names)], false).unwrap_err().to_string();
        assert!(e.contains("zero length"), "{e}");
        assert!(BoundaryMesh::from_loops(vec![(sq[..2].to_vec(), vec!["a".into(); 2])], false).is_err());
    }
}
