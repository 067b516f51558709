//! Plane regions bounded by polygons and circles, with the exact geometry that packings need:
//! areas, inside tests, distances to the boundary and the exact area of a disk inside a region.
//!
//! Conventions: polygons are closed (the last vertex joins the first) and are stored
//! counter-clockwise; every edge carries the name of the boundary it belongs to ("end",
//! "interface", ...), so loads and probes can address boundaries by name.

use crate::{Error, Result};
use nalgebra::Vector2;
use std::f64::consts::PI;

/// The name of the boundary between the DEM region and the BEM region: the particles lining it
/// are coupled, and they are the BEM nodes of the interface.
pub const INTERFACE: &str = "interface";

/// A point or vector in the plane, metres.
pub type P2 = Vector2<f64>;

/// z-component of the cross product a x b.
pub fn cross(a: P2, b: P2) -> f64 {
    a.x * b.y - a.y * b.x
}

/// A closed boundary curve.
#[derive(Debug, Clone, PartialEq)]
pub enum Curve {
    /// A simple polygon, counter-clockwise, with a name per edge (edge k joins vertex k to k+1).
    Polygon {
        /// Vertices, counter-clockwise.
        vertices: Vec<P2>,
        /// Boundary name of each edge.
        edge_names: Vec<String>,
    },
    /// A circle.
    Circle {
        /// Centre.
        centre: P2,
        /// Radius (> 0).
        radius: f64,
        /// Boundary name.
        name: String,
    },
}

impl Curve {
    /// A polygon from vertices in either orientation (made counter-clockwise), checked: at
    /// least three vertices, no zero-length edge, no self-intersection.
    pub fn polygon(mut vertices: Vec<P2>, mut edge_names: Vec<String>, key: &str) -> Result<Self> {
        let n = vertices.len();
        if n < 3 {
            return Err(Error::invalid(key, format!("a polygon needs at least 3 vertices, got {n}")));
        }
        if edge_names.len() != n {
            return Err(Error::invalid(key, format!("{n} vertices but {} edge names", edge_names.len())));
        }
        if vertices.iter().any(|v| !v.x.is_finite() || !v.y.is_finite()) {
            return Err(Error::invalid(key, "vertices must be finite"));
        }
        let scale = vertices.iter().map(|v| v.norm()).fold(0.0, f64::max).max(1e-300);
        for k in 0..n {
            if (vertices[(k + 1) % n] - vertices[k]).norm() <= 1e-12 * scale {
                return Err(Error::invalid(key, format!("edge {k} has zero length")));
            }
        }
        for a in 0..n {
            for b in a + 1..n {
                // Adjacent edges share a vertex; only non-adjacent ones may not touch.
                if b == a + 1 || (a == 0 && b == n - 1) {
                    continue;
                }
                let (p, q) = (vertices[a], vertices[(a + 1) % n]);
                let (r, s) = (vertices[b], vertices[(b + 1) % n]);
                if segments_intersect(p, q, r, s) {
                    return Err(Error::invalid(key, format!("polygon intersects itself: edges {a} and {b}")));
                }
            }
        }
        if signed_polygon_area(&vertices) < 0.0 {
            vertices.reverse();
            // Edge k joined v[k]..v[k+1]; after reversal it joins v'[n-2-k]..v'[n-1-k].
            edge_names.reverse();
            edge_names.rotate_left(1);
        }
        Ok(Self::Polygon { vertices, edge_names })
    }

    /// A circle, checked.
    pub fn circle(centre: P2, radius: f64, name: &str, key: &str) -> Result<Self> {
        if !(radius.is_finite() && radius > 0.0) {
            return Err(Error::invalid(key, format!("radius must be > 0, got {radius}")));
        }
        Ok(Self::Circle { centre, radius, name: name.to_owned() })
    }

    /// Enclosed area (positive).
    pub fn area(&self) -> f64 {
        match self {
            Self::Polygon { vertices, .. } => signed_polygon_area(vertices),
            Self::Circle { radius, .. } => PI * radius * radius,
        }
    }

    /// Whether `p` lies strictly inside the curve.
    pub fn contains(&self, p: P2) -> bool {
        match self {
            Self::Circle { centre, radius, .. } => (p - centre).norm() < *radius,
            Self::Polygon { vertices, .. } => {
                let n = vertices.len();
                let mut inside = false;
                for k in 0..n {
                    let (a, b) = (vertices[k], vertices[(k + 1) % n]);
                    if (a.y > p.y) != (b.y > p.y) {
                        let x = a.x + (p.y - a.y) * (b.x - a.x) / (b.y - a.y);
                        if p.x < x {
                            inside = !inside;
                        }
                    }
                }
                inside
            }
        }
    }

    /// Distance from `p` to the curve, with the nearest boundary point.
    pub fn nearest(&self, p: P2) -> (f64, P2) {
        match self {
            Self::Circle { centre, radius, .. } => {
                let d = p - centre;
                let norm = d.norm();
                let dir = if norm > 0.0 { d / norm } else { P2::new(1.0, 0.0) };
                ((norm - radius).abs(), centre + dir * *radius)
            }
            Self::Polygon { vertices, .. } => {
                let n = vertices.len();
                (0..n)
                    .map(|k| {
                        let q = nearest_on_segment(p, vertices[k], vertices[(k + 1) % n]);
                        ((p - q).norm(), q)
                    })
                    .fold((f64::INFINITY, p), |best, c| if c.0 < best.0 { c } else { best })
            }
        }
    }

    /// Exact area of the disk (c, r) inside the curve.
    pub fn disk_area_inside(&self, c: P2, r: f64) -> f64 {
        match self {
            Self::Circle { centre, radius, .. } => disk_disk_area(c, r, *centre, *radius),
            Self::Polygon { vertices, .. } => {
                let n = vertices.len();
                (0..n).map(|k| disk_triangle_area(vertices[k] - c, vertices[(k + 1) % n] - c, r)).sum::<f64>()
            }
        }
    }
}

/// A region: inside `outer`, outside every hole. Holes lie inside `outer` and apart.
#[derive(Debug, Clone, PartialEq)]
pub struct Region {
    /// Outer boundary.
    pub outer: Curve,
    /// Holes (cavities).
    pub holes: Vec<Curve>,
}

impl Region {
    /// The point a packing of the region is generated about ([`crate::packing::generate`]):
    /// the centre of a circular outer curve (a cavity's annulus), else the origin. A region
    /// moved by d has its anchor moved by d exactly, so its packing is the same bits, moved.
    pub fn anchor(&self) -> P2 {
        match &self.outer {
            Curve::Circle { centre, .. } => *centre,
            Curve::Polygon { .. } => P2::zeros(),
        }
    }

    /// The region moved by `d`.
    pub fn translated(&self, d: P2) -> Self {
        let moved = |c: &Curve| match c {
            Curve::Polygon { vertices, edge_names } => Curve::Polygon {
                vertices: vertices.iter().map(|v| v + d).collect(),
                edge_names: edge_names.clone(),
            },
            Curve::Circle { centre, radius, name } => {
                Curve::Circle { centre: centre + d, radius: *radius, name: name.clone() }
            }
        };
        Self { outer: moved(&self.outer), holes: self.holes.iter().map(moved).collect() }
    }

    /// Every boundary curve, outer first.
    pub fn curves(&self) -> impl Iterator<Item = &Curve> {
        std::iter::once(&self.outer).chain(&self.holes)
    }

    /// Area of the region.
    pub fn area(&self) -> f64 {
        self.outer.area() - self.holes.iter().map(Curve::area).sum::<f64>()
    }

    /// Whether `p` lies strictly inside the region.
    pub fn contains(&self, p: P2) -> bool {
        self.outer.contains(p) && !self.holes.iter().any(|h| h.contains(p))
    }

    /// Distance from `p` to the nearest boundary, with the nearest boundary point.
    pub fn nearest_boundary(&self, p: P2) -> (f64, P2) {
        self.curves().map(|c| c.nearest(p)).fold((f64::INFINITY, p), |b, c| if c.0 < b.0 { c } else { b })
    }

    /// Exact fraction of the disk (c, r) that lies inside the region, in [0, 1].
    pub fn disk_fraction_inside(&self, c: P2, r: f64) -> f64 {
        let inside = self.outer.disk_area_inside(c, r)
            - self.holes.iter().map(|h| h.disk_area_inside(c, r)).sum::<f64>();
        (inside / (PI * r * r)).clamp(0.0, 1.0)
    }

    /// Axis-aligned bounding box (min, max).
    pub fn bounding_box(&self) -> (P2, P2) {
        match &self.outer {
            Curve::Circle { centre, radius, .. } => {
                (centre - P2::new(*radius, *radius), centre + P2::new(*radius, *radius))
            }
            Curve::Polygon { vertices, .. } => {
                let lo = vertices.iter().fold(P2::repeat(f64::INFINITY), |m, v| m.inf(v));
                let hi = vertices.iter().fold(P2::repeat(f64::NEG_INFINITY), |m, v| m.sup(v));
                (lo, hi)
            }
        }
    }
}

/// Signed area (shoelace), positive for counter-clockwise vertices.
pub fn signed_polygon_area(v: &[P2]) -> f64 {
    let n = v.len();
    0.5 * (0..n).map(|k| cross(v[k], v[(k + 1) % n])).sum::<f64>()
}

fn nearest_on_segment(p: P2, a: P2, b: P2) -> P2 {
    let ab = b - a;
    let t = ((p - a).dot(&ab) / ab.norm_squared()).clamp(0.0, 1.0);
    a + ab * t
}

/// Whether an edge of polygon `a` crosses or touches an edge of polygon `b` (false for
/// circles, which are never checked against).
pub fn curves_cross(a: &Curve, b: &Curve) -> bool {
    let (Curve::Polygon { vertices: va, .. }, Curve::Polygon { vertices: vb, .. }) = (a, b) else {
        return false;
    };
    let edges = |v: &[P2]| (0..v.len()).map(|k| (v[k], v[(k + 1) % v.len()])).collect::<Vec<_>>();
    let (ea, eb) = (edges(va), edges(vb));
    ea.iter().any(|&(p, q)| eb.iter().any(|&(r, s)| segments_intersect(p, q, r, s)))
}

/// Whether two polygon curves meet: their edges cross or touch, or one lies inside the other.
pub fn curves_meet(a: &Curve, b: &Curve) -> bool {
    let first = |c: &Curve| match c {
        Curve::Polygon { vertices, .. } => vertices[0],
        Curve::Circle { centre, .. } => *centre,
    };
    curves_cross(a, b) || a.contains(first(b)) || b.contains(first(a))
}

fn segments_intersect(p: P2, q: P2, r: P2, s: P2) -> bool {
    let d1 = cross(q - p, r - p);
    let d2 = cross(q - p, s - p);
    let d3 = cross(s - r, p - r);
    let d4 = cross(s - r, q - r);
    let on = |a: P2, b: P2, c: P2| {
        cross(b - a, c - a) == 0.0
            && c.x >= a.x.min(b.x)
            && c.x <= a.x.max(b.x)
            && c.y >= a.y.min(b.y)
            && c.y <= a.y.max(b.y)
    };
    ((d1 > 0.0) != (d2 > 0.0) && (d3 > 0.0) != (d4 > 0.0) && d1 != 0.0 && d2 != 0.0 && d3 != 0.0 && d4 != 0.0)
        || on(p, q, r)
        || on(p, q, s)
        || on(r, s, p)
        || on(r, s, q)
}

/// Whether an open polyline's first and last edges lie on one straight line, in the same
/// direction (a free surface goes on along it past its ends).
pub fn ends_collinear(line: &[P2]) -> bool {
    let n = line.len();
    let (first, last) = ((line[1] - line[0]).normalize(), (line[n - 1] - line[n - 2]).normalize());
    let span = line[n - 1] - line[0];
    first.dot(&last) >= 1.0 - 1e-12 && first.perp(&span).abs() <= 1e-9 * span.norm()
}

/// Whether `q` is in the ground under a free surface: the open polyline `surface` with the
/// ground on its right as it runs, its first and last edges on one line. A ray from q along
/// the line's outward (left) normal crosses the surface an odd number of times (half-open rule
/// at vertices), and q lies between the surface's ends along the line.
pub fn below_surface(surface: &[P2], q: P2) -> bool {
    let (first, last) = (surface[0], surface[surface.len() - 1]);
    let d = (last - first).normalize();
    let n = P2::new(-d.y, d.x);
    let along = (q - first).dot(&d);
    if along <= 0.0 || along >= (last - first).norm() {
        return false;
    }
    let crossings = surface
        .windows(2)
        .filter(|w| {
            let (pa, pb) = (w[0] - q, w[1] - q);
            let (sa, sb) = (pa.dot(&d), pb.dot(&d));
            (sa > 0.0) != (sb > 0.0) && pa.dot(&n) + (pb.dot(&n) - pa.dot(&n)) * (-sa) / (sb - sa) > 0.0
        })
        .count();
    crossings % 2 == 1
}

/// Whether an edge of the open polyline `line` crosses or touches an edge of polygon `c`
/// (false for circles, which are checked by [`below_surface`] of their points).
pub fn polyline_crosses(line: &[P2], c: &Curve) -> bool {
    let Curve::Polygon { vertices: v, .. } = c else { return false };
    line.windows(2).any(|w| (0..v.len()).any(|k| segments_intersect(w[0], w[1], v[k], v[(k + 1) % v.len()])))
}

/// Area of the intersection of two disks (lens formula).
pub fn disk_disk_area(c1: P2, r1: f64, c2: P2, r2: f64) -> f64 {
    let d = (c1 - c2).norm();
    if d >= r1 + r2 {
        return 0.0;
    }
    if d <= (r1 - r2).abs() {
        let r = r1.min(r2);
        return PI * r * r;
    }
    let a1 = ((d * d + r1 * r1 - r2 * r2) / (2.0 * d * r1)).clamp(-1.0, 1.0).acos();
    let a2 = ((d * d + r2 * r2 - r1 * r1) / (2.0 * d * r2)).clamp(-1.0, 1.0).acos();
    let k = ((-d + r1 + r2) * (d + r1 - r2) * (d - r1 + r2) * (d + r1 + r2)).max(0.0).sqrt();
    r1 * r1 * a1 + r2 * r2 * a2 - 0.5 * k
}

/// Signed area of (disk of radius r at the origin) ∩ (triangle 0, a, b): positive when a -> b
/// turns counter-clockwise about the origin. Summed over a polygon's edges, it gives the area
/// of the disk inside the polygon. The segment is cut where it crosses the circle; each piece
/// contributes a triangle (inside the circle) or a circular sector (outside).
fn disk_triangle_area(a: P2, b: P2, r: f64) -> f64 {
    let ab = b - a;
    let (qa, qb, qc) = (ab.norm_squared(), 2.0 * a.dot(&ab), a.norm_squared() - r * r);
    let mut ts = vec![0.0];
    let disc = qb * qb - 4.0 * qa * qc;
    if disc > 0.0 {
        let sq = disc.sqrt();
        for t in [(-qb - sq) / (2.0 * qa), (-qb + sq) / (2.0 * qa)] {
            if t > 0.0 && t < 1.0 {
                ts.push(t);
            }
        }
    }
    ts.push(1.0);
    ts.windows(2)
        .map(|w| {
            let (p, q) = (a + ab * w[0], a + ab * w[1]);
            let mid = a + ab * (0.5 * (w[0] + w[1]));
            if mid.norm_squared() <= r * r {
                0.5 * cross(p, q)
            } else {
                0.5 * r * r * cross(p, q).atan2(p.dot(&q))
            }
        })
        .sum()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rect(w: f64, h: f64) -> Curve {
        let v = vec![P2::new(0.0, 0.0), P2::new(w, 0.0), P2::new(w, h), P2::new(0.0, h)];
        let names = ["bottom", "end", "top", "start"].map(String::from).to_vec();
        Curve::polygon(v, names, "geometry").unwrap()
    }

    #[test]
    fn disk_fractions_are_a_half_on_edges_and_a_quarter_at_right_corners() {
        let region = Region { outer: rect(2.0, 0.25), holes: vec![] };
        let r = 0.0125;
        assert!((region.disk_fraction_inside(P2::new(1.0, 0.0), r) - 0.5).abs() < 1e-14);
        assert!((region.disk_fraction_inside(P2::new(2.0, 0.1), r) - 0.5).abs() < 1e-14);
        assert!((region.disk_fraction_inside(P2::new(2.0, 0.25), r) - 0.25).abs() < 1e-14);
        assert!((region.disk_fraction_inside(P2::new(1.0, 0.1), r) - 1.0).abs() < 1e-14);
        assert_eq!(region.disk_fraction_inside(P2::new(3.0, 0.1), r), 0.0);
    }

    #[test]
    fn disk_in_polygon_area_matches_a_monte_carlo_count() {
        // A disk straddling a slanted edge and a vertex of a triangle.
        let tri = Curve::polygon(
            vec![P2::new(0.0, 0.0), P2::new(1.0, 0.2), P2::new(0.3, 0.9)],
            vec!["a".into(), "b".into(), "c".into()],
            "t",
        )
        .unwrap();
        let (c, r) = (P2::new(0.9, 0.25), 0.3);
        let exact = tri.disk_area_inside(c, r);
        let mut g = crate::rng::SplitMix64::new(3);
        let n = 400_000;
        let hits = (0..n)
            .filter(|_| {
                let p = c + P2::new(g.range(-r, r), g.range(-r, r));
                (p - c).norm() < r && tri.contains(p)
            })
            .count();
        let mc = hits as f64 / n as f64 * 4.0 * r * r;
        let sigma = 4.0 * r * r * (0.25f64 / n as f64).sqrt();
        assert!((exact - mc).abs() < 4.0 * sigma, "exact {exact} mc {mc}");
    }

    #[test]
    fn lens_area_has_its_limits() {
        let o = P2::new(0.0, 0.0);
        assert_eq!(disk_disk_area(o, 1.0, P2::new(3.0, 0.0), 1.0), 0.0);
        assert!((disk_disk_area(o, 1.0, P2::new(0.2, 0.0), 3.0) - PI).abs() < 1e-15);
        // Two unit disks at distance 1: 2 pi/3 - sqrt(3)/2.
        let want = 2.0 * PI / 3.0 - 3f64.sqrt() / 2.0;
        assert!((disk_disk_area(o, 1.0, P2::new(1.0, 0.0), 1.0) - want).abs() < 1e-14);
    }

    #[test]
    fn annulus_area_and_membership() {
        let o = P2::new(0.0, 0.0);
        let region = Region {
            outer: Curve::circle(o, 2.0, "outer", "g").unwrap(),
            holes: vec![Curve::circle(o, 1.0, "inner", "g").unwrap()],
        };
        assert!((region.area() - 3.0 * PI).abs() < 1e-14);
        assert!(region.contains(P2::new(1.5, 0.0)));
        assert!(!region.contains(P2::new(0.5, 0.0)));
        // A disk centred on the inner circle: slightly more than half lies outside it.
        let f = region.disk_fraction_inside(P2::new(1.0, 0.0), 0.05);
        assert!(f > 0.5 && f < 0.52, "{f}");
    }

    #[test]
    fn clockwise_polygons_are_reoriented_with_their_edge_names() {
        let v = vec![P2::new(0.0, 0.0), P2::new(0.0, 1.0), P2::new(1.0, 1.0), P2::new(1.0, 0.0)];
        let names = ["left", "top", "right", "bottom"].map(String::from).to_vec();
        let Curve::Polygon { vertices, edge_names } = Curve::polygon(v, names, "g").unwrap() else {
            unreachable!()
        };
        assert!(signed_polygon_area(&vertices) > 0.0);
        for k in 0..4 {
            let mid = (vertices[k] + vertices[(k + 1) % 4]) / 2.0;
            let want = match (mid.x, mid.y) {
                (0.0, _) => "left",
                (1.0, _) => "right",
                (_, 0.0) => "bottom",
                _ => "top",
            };
            assert_eq!(edge_names[k], want, "edge {k}");
        }
    }

    #[test]
    fn bad_polygons_are_refused() {
        let n = |k: usize| (0..k).map(|i| format!("e{i}")).collect::<Vec<_>>();
        let bowtie = vec![P2::new(0.0, 0.0), P2::new(1.0, 1.0), P2::new(1.0, 0.0), P2::new(0.0, 1.0)];
        let e = Curve::polygon(bowtie, n(4), "geometry.outer").unwrap_err().to_string();
        assert!(e.contains("geometry.outer") && e.contains("intersects itself"), "{e}");
        let dup = vec![P2::new(0.0, 0.0), P2::new(0.0, 0.0), P2::new(1.0, 0.0)];
        assert!(Curve::polygon(dup, n(3), "g").unwrap_err().to_string().contains("zero length"));
        assert!(Curve::polygon(vec![P2::new(0.0, 0.0)], n(1), "g").is_err());
    }
}
