//! Where tractions live and where the boundary integral equation is collocated.
//!
//! Displacements are linear and continuous, one value per geometric node. Tractions are
//! linear too, continuous along smooth parts of the boundary and double at corners (turns
//! above [`CORNER_ANGLE_DEG`] or where the boundary name changes): each element then has
//! its own traction value at the corner. There is one collocation point per traction node:
//! the geometric node itself at smooth nodes, and for the two traction nodes of a corner a
//! point a quarter of the element inside each element (there, the displacement is
//! interpolated). A free surface's two end nodes are collocated the same way inside their one
//! element. G is square and, unlike constant tractions collocated at nodes, has no spurious
//! alternating mode at high frequencies.

use crate::mesh::{BoundaryMesh, P2};

/// Direction change above which a node is a corner, degrees.
pub const CORNER_ANGLE_DEG: f64 = 20.0;

/// Position, as a fraction of the element from the corner, of a corner's collocation points.
pub const CORNER_OFFSET: f64 = 0.25;

/// A collocation point.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Collocation {
    /// At a smooth geometric node.
    Node(usize),
    /// Inside element `element` at local coordinate `q` in (0, 1).
    InElement {
        /// Element.
        element: usize,
        /// Local coordinate (0 at its first node).
        q: f64,
    },
}

/// Traction nodes of a mesh and their collocation points.
#[derive(Debug, Clone, PartialEq)]
pub struct TractionSpace {
    /// Traction nodes (start, end) of each element.
    pub element_nodes: Vec<[usize; 2]>,
    /// Collocation point of each traction node.
    pub collocation: Vec<Collocation>,
    /// An element each traction node belongs to.
    pub owner: Vec<usize>,
}

impl TractionSpace {
    /// The traction space of `mesh`.
    pub fn new(mesh: &BoundaryMesh) -> Self {
        let n = mesh.node_count();
        let (mut incoming, mut outgoing) = (vec![usize::MAX; n], vec![usize::MAX; n]);
        for (e, &[a, b]) in mesh.elements.iter().enumerate() {
            outgoing[a] = e;
            incoming[b] = e;
        }
        let dir = |e: usize| {
            let [a, b] = mesh.elements[e];
            (mesh.nodes[b] - mesh.nodes[a]).normalize()
        };
        let limit = CORNER_ANGLE_DEG.to_radians().cos();
        let mut element_nodes = vec![[usize::MAX; 2]; mesh.elements.len()];
        let (mut collocation, mut owner) = (vec![], vec![]);
        for j in 0..n {
            let (ein, eout) = (incoming[j], outgoing[j]);
            // A free surface's ends: one element, collocated inside it as at a corner (at the
            // end node itself the surface beyond would be a logarithmic singularity).
            if ein == usize::MAX || eout == usize::MAX {
                let (e, end, q) =
                    if ein == usize::MAX { (eout, 0, CORNER_OFFSET) } else { (ein, 1, 1.0 - CORNER_OFFSET) };
                element_nodes[e][end] = collocation.len();
                collocation.push(Collocation::InElement { element: e, q });
                owner.push(e);
                continue;
            }
            let corner =
                dir(ein).dot(&dir(eout)) < limit || mesh.element_names[ein] != mesh.element_names[eout];
            if corner {
                element_nodes[ein][1] = collocation.len();
                collocation.push(Collocation::InElement { element: ein, q: 1.0 - CORNER_OFFSET });
                owner.push(ein);
                element_nodes[eout][0] = collocation.len();
                collocation.push(Collocation::InElement { element: eout, q: CORNER_OFFSET });
                owner.push(eout);
            } else {
                element_nodes[ein][1] = collocation.len();
                element_nodes[eout][0] = collocation.len();
                collocation.push(Collocation::Node(j));
                owner.push(eout);
            }
        }
        Self { element_nodes, collocation, owner }
    }

    /// Number of traction nodes (= collocation points).
    pub fn len(&self) -> usize {
        self.collocation.len()
    }

    /// Whether there are none.
    pub fn is_empty(&self) -> bool {
        self.collocation.is_empty()
    }

    /// The boundary's unit normal at traction node k (pointing out of the BEM domain, as
    /// [`BoundaryMesh::normal`]): at a smooth node the length-weighted mean of its two
    /// elements' normals, normalised (on a mesh inscribed in a circle, the radius there); at a
    /// corner its own element's. A load given as a traction times the normal takes its nodal
    /// values from here: one element's normal at a smooth node would tilt every nodal value
    /// the same way round the boundary, a spurious shear (on the paper's cavity it set the
    /// wall turning, with u_y at (4, 0) 1 % of u_x).
    pub fn normal(&self, mesh: &BoundaryMesh, k: usize) -> P2 {
        let sum: P2 = match self.collocation[k] {
            Collocation::InElement { element, .. } => mesh.normal(element),
            Collocation::Node(_) => (0..mesh.elements.len())
                .filter(|&e| self.element_nodes[e].contains(&k))
                .map(|e| mesh.normal(e) * mesh.length(e))
                .sum(),
        };
        sum.normalize()
    }

    /// Position of collocation point i.
    pub fn point(&self, mesh: &BoundaryMesh, i: usize) -> P2 {
        match self.collocation[i] {
            Collocation::Node(j) => mesh.nodes[j],
            Collocation::InElement { element, q } => {
                let [a, b] = mesh.elements[element];
                mesh.nodes[a] * (1.0 - q) + mesh.nodes[b] * q
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_rectangle_has_double_traction_nodes_at_its_four_corners_only() {
        let m = BoundaryMesh::rectangle(0.0, 2.0, 0.5, 0.25, ["bottom", "end", "top", "fixed"]).unwrap();
        let ts = TractionSpace::new(&m);
        assert_eq!(ts.len(), m.node_count() + 4);
        let inside = ts.collocation.iter().filter(|c| matches!(c, Collocation::InElement { .. })).count();
        assert_eq!(inside, 8);
        // Every element has two distinct traction nodes, and neighbours share theirs except
        // at corners.
        assert!(ts.element_nodes.iter().all(|t| t[0] != t[1] && t[0] != usize::MAX && t[1] != usize::MAX));
    }

    #[test]
    fn traction_node_normals_are_radial_on_a_circle_and_the_elements_own_at_corners() {
        let m = BoundaryMesh::circle_exterior(1.0, 0.1, "inner").unwrap();
        let ts = TractionSpace::new(&m);
        for k in 0..ts.len() {
            let Collocation::Node(j) = ts.collocation[k] else { panic!("a corner on a circle") };
            // Exterior of the circle: the normal out of the BEM domain points to the centre.
            assert!((ts.normal(&m, k) + m.nodes[j].normalize()).norm() < 1e-14, "node {j}");
        }
        let r = BoundaryMesh::rectangle(0.0, 2.0, 0.5, 0.25, ["bottom", "end", "top", "fixed"]).unwrap();
        let ts = TractionSpace::new(&r);
        for k in 0..ts.len() {
            assert!((ts.normal(&r, k) - r.normal(ts.owner[k])).norm() < 1e-15, "traction node {k}");
        }
    }

    #[test]
    fn a_circle_is_smooth_everywhere() {
        let m = BoundaryMesh::circle_exterior(1.0, 0.1, "inner").unwrap();
        let ts = TractionSpace::new(&m);
        assert_eq!(ts.len(), m.node_count());
        assert!(ts.collocation.iter().enumerate().all(|(i, c)| *c == Collocation::Node(i)));
    }
}
