//! Boundary meshes: closed polylines of straight 2-node elements.
//!
//! Element e joins nodes a -> b; its unit normal is the right-hand normal of b - a and points
//! out of the BEM domain. A bounded domain is therefore traversed counter-clockwise, the
//! exterior of a closed curve (an infinite medium) clockwise. Displacements are linear and
//! continuous (nodal), tractions constant per element: G is square (one traction per element,
//! as many elements as nodes on closed curves) and corners need no special treatment.

use crate::{Error, Result};
use nalgebra::Vector2;

/// A point, m.
pub type P2 = Vector2<f64>;

/// A boundary mesh with named element groups.
#[derive(Debug, Clone, PartialEq)]
pub struct BoundaryMesh {
    /// Node coordinates.
    pub nodes: Vec<P2>,
    /// Elements (a, b).
    pub elements: Vec<[usize; 2]>,
    /// Boundary name of each element ("interface", "end", "fixed", "inner", ...).
    pub element_names: Vec<String>,
    /// Whether the domain is the infinite exterior of the curve(s).
    pub exterior: bool,
}

impl BoundaryMesh {
    /// A mesh from closed loops of nodes, each with one name per edge (edge k joins node k to
    /// k + 1). Checks orientation against `exterior`, zero-length edges and self-intersection.
    pub fn from_loops(loops: Vec<(Vec<P2>, Vec<String>)>, exterior: bool) -> Result<Self> {
        let mut mesh = Self { nodes: vec![], elements: vec![], element_names: vec![], exterior };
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

    /// Elements touching each node (one or two on closed curves).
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
