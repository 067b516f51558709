//! The free surface of a half-plane beyond its mesh (issue 14).
//!
//! A half-plane's mesh is a truncated piece of its ground surface (and holes below). Its static
//! operators take the strongly singular part of T_Kelvin from the rigid-body condition, which
//! for a half-plane reads, at a collocation point xi (c the free term),
//!
//!   c(xi) + PV int_mesh T_Kelvin(xi, x) dGamma + int_rays T_Kelvin(xi, x) dGamma = I / 2,
//!
//! the two rays being where the surface goes on past the mesh's ends along the line of its end
//! elements (I / 2 because the lower semicircle at infinity gives -I / 2 where the whole circle
//! gives -I, as for an exterior domain). [`surface_tail`] is the rays' integral in closed form.
//! The dynamic remainders T(s) - T_Kelvin decay as e^(-s r / c) and are not continued: the
//! truncation is felt once waves have travelled to an end and back.
//!
//! On a ray x = E + rho d (rho > 0, normal n), with a = (E - xi).d, h = (E - xi).n and
//! u = a + rho, r^2 = u^2 + h^2, dr/dn = h / r, T_Kelvin (kernels::kelvin) in the (d, n) basis
//! integrates to (c0 = -1 / (4 pi (1 - nu)), q = 1 - 2 nu, phi = sgn(h) pi / 2 - atan(a / h))
//!
//!   c0 q phi I + 2 c0 [[(phi + s) / 2, h^2 / (2 w)], [h^2 / (2 w), (phi - s) / 2]]
//!     + c0 q ln(w) / 2 [[0, 1], [-1, 0]],          w = a^2 + h^2, s = h a / w,
//!
//! where the antisymmetric part is the finite part of int_a^R u / r^2 du = ln R - ln(w) / 2:
//! the two rays run in opposite directions on one line, so their ln R cancel.

use crate::mesh::{BoundaryMesh, P2};
use nalgebra::Matrix2;
use std::f64::consts::PI;

/// Where a half-plane's surface goes on past its mesh: from `origin` in direction `dir`, the
/// outward normal being `normal`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SurfaceRay {
    /// The mesh's end node.
    pub origin: P2,
    /// Unit direction away from the mesh.
    pub dir: P2,
    /// Unit normal out of the domain.
    pub normal: P2,
}

/// The two rays of a half-plane mesh (none for other regions).
pub fn surface_rays(mesh: &BoundaryMesh) -> Option<[SurfaceRay; 2]> {
    let ends = mesh.surface_rays()?;
    // The normal is the right-hand normal of the chain's direction, which is -dir at the
    // first node and dir at the last.
    let rhn = |t: P2| P2::new(t.y, -t.x);
    let [(p0, d0), (p1, d1)] = ends;
    Some([
        SurfaceRay { origin: p0, dir: d0, normal: rhn(-d0) },
        SurfaceRay { origin: p1, dir: d1, normal: rhn(d1) },
    ])
}

/// int over both rays of T_Kelvin(xi, x) dGamma_x (module docs), for Poisson's ratio `nu`.
/// `xi` must not lie on a ray.
pub fn surface_tail(rays: &[SurfaceRay; 2], xi: P2, nu: f64) -> Matrix2<f64> {
    let c0 = -1.0 / (4.0 * PI * (1.0 - nu));
    let q = 1.0 - 2.0 * nu;
    let mut total = Matrix2::zeros();
    for ray in rays {
        let (a, h) = ((ray.origin - xi).dot(&ray.dir), (ray.origin - xi).dot(&ray.normal));
        let w = a * a + h * h;
        let (phi, s) = if h.abs() <= 1e-14 * w.sqrt() {
            (0.0, 0.0)
        } else {
            (h.signum() * PI / 2.0 - (a / h).atan(), h * a / w)
        };
        let uh = h * h / (2.0 * w);
        let basis = Matrix2::new(
            c0 * q * phi + c0 * (phi + s),
            2.0 * c0 * uh + c0 * q * 0.5 * w.ln(),
            2.0 * c0 * uh - c0 * q * 0.5 * w.ln(),
            c0 * q * phi + c0 * (phi - s),
        );
        let frame = Matrix2::from_columns(&[ray.dir, ray.normal]);
        total += frame * basis * frame.transpose();
    }
    total
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kernels::{Elastic, kelvin};
    use crate::quadrature::gauss_legendre;

    /// int_0^R T_Kelvin(xi, E + rho d) d rho on geometric panels (ratio 2 from 1e-3).
    fn ray_numeric(mat: &Elastic, ray: &SurfaceRay, xi: P2, reach: f64) -> Matrix2<f64> {
        let (x, w) = gauss_legendre(20);
        let mut total = Matrix2::zeros();
        let (mut lo, mut hi) = (0.0, 1e-3);
        while lo < reach {
            for (q, wq) in x.iter().zip(w.iter()) {
                let rho = lo + (hi - lo) * q;
                total += kelvin(mat, ray.origin + ray.dir * rho - xi, ray.normal).1 * (wq * (hi - lo));
            }
            (lo, hi) = (hi, (2.0 * hi).min(reach));
        }
        total
    }

    fn surface_mesh(half: f64) -> BoundaryMesh {
        // The ground y = 0 from x = half to -half (right to left: the domain below).
        let pts: Vec<P2> = (0..=8).map(|k| P2::new(half - 2.0 * half * k as f64 / 8.0, 0.0)).collect();
        BoundaryMesh::half_plane((pts, vec!["surface".into(); 8]), vec![]).unwrap()
    }

    #[test]
    fn the_closed_form_tail_equals_the_integral_over_both_rays() {
        let mat = Elastic::from_young(1.0e5, 0.25, 1000.0);
        let rays = surface_rays(&surface_mesh(2.0)).unwrap();
        assert!((rays[0].origin - P2::new(2.0, 0.0)).norm() < 1e-15 && rays[0].dir.x > 0.0);
        assert!(rays.iter().all(|r| (r.normal - P2::new(0.0, 1.0)).norm() < 1e-15));
        for xi in [
            P2::new(0.3, 0.0),
            P2::new(-1.1, 0.0),
            P2::new(0.5, -0.7),
            P2::new(1.9, -0.2),
            P2::new(-3.0, -4.0),
        ] {
            let reach = 1e8;
            let numeric = ray_numeric(&mat, &rays[0], xi, reach) + ray_numeric(&mat, &rays[1], xi, reach);
            let closed = surface_tail(&rays, xi, 0.25);
            let err = (numeric - closed).abs().max();
            assert!(err < 1e-7 * (1.0 + closed.abs().max()), "xi {xi:?}: {err:e}\n{numeric}\n{closed}");
        }
    }

    /// Lamb's strip problem in the Laplace domain: a pressure p0 on |x| < a of a half-plane's
    /// surface, meshed over |x| < 20 m with elements of 5 cm, solved with S(s) = N G^-1 H; the
    /// surface displacements against the Fourier integrals of data/studies/lamb-strip.py
    /// (`transformed(x, s) * s`, the load's transform p0 rather than the step's p0 / s), which
    /// do not use the BEM. At these s the waves reaching the mesh's ends have decayed to 1e-5.
    #[test]
    fn the_strip_load_on_a_truncated_surface_gives_lambs_laplace_domain_displacements() {
        use crate::assembly::{WaveBound, assemble, static_operators, traction_to_force};
        use crate::linalg::DenseLu;
        use crate::traction_space::TractionSpace;
        use faer::{Mat, c64};
        use num_complex::Complex64 as C64;
        let mat = Elastic::from_young(1.0e5, 0.25, 1000.0);
        let (half, h, a, p0): (f64, f64, f64, f64) = (20.0, 0.05, 0.5, 1.0e3);
        let m = (2.0 * half / h).round() as usize;
        let pts: Vec<P2> = (0..=m).map(|k| P2::new(half - h * k as f64, 0.0)).collect();
        let names: Vec<String> = (0..m)
            .map(|k| if (half - h * (k as f64 + 0.5)).abs() < a { "strip" } else { "surface" }.to_string())
            .collect();
        let mesh = BoundaryMesh::half_plane((pts, names), vec![]).unwrap();
        let ts = TractionSpace::new(&mesh);
        let stat = static_operators(&mesh, &ts, &mat);
        let n_force = traction_to_force(&mesh, &ts, 1.0);
        let mut t = vec![0.0; 2 * ts.len()];
        for e in (0..mesh.elements.len()).filter(|&e| mesh.element_names[e] == "strip") {
            for k in ts.element_nodes[e] {
                t[2 * k + 1] = -p0; // the traction of a pressure on a surface whose normal is +y
            }
        }
        let force: Vec<f64> =
            (0..n_force.nrows()).map(|i| (0..t.len()).map(|j| n_force[(i, j)] * t[j]).sum()).collect();
        let node_at = |x: f64| mesh.nodes.iter().position(|p| (p.x - x).abs() < 1e-9).unwrap();
        // (s, x, u_z, u_x): z down, so u_z = -u_y.
        let lamb = [
            (
                C64::new(10.0, 0.0),
                1.5,
                C64::new(2.1014219047647625e-4, 0.0),
                C64::new(-2.1128007252848216e-4, 0.0),
            ),
            (
                C64::new(10.0, 0.0),
                5.0,
                C64::new(-1.5705294337524977e-6, 0.0),
                C64::new(3.0769350156068633e-6, 0.0),
            ),
            (
                C64::new(8.0, 12.0),
                1.5,
                C64::new(-2.840462515964903e-4, 2.6492109590484764e-4),
                C64::new(3.9581568458361895e-4, 1.4687220629824892e-5),
            ),
            (
                C64::new(8.0, 12.0),
                5.0,
                C64::new(3.6134795425394686e-7, 1.113330707148082e-6),
                C64::new(1.0982164979524287e-5, 5.668411971410501e-6),
            ),
        ];
        for s in [C64::new(10.0, 0.0), C64::new(8.0, 12.0)] {
            let inf = assemble(&mesh, &ts, &mat, s, &stat, &WaveBound::new(&mat, [s])).unwrap();
            let g_inv_h = DenseLu::factor(inf.g.as_ref()).unwrap().solve(inf.h.as_ref());
            let n_c =
                Mat::<c64>::from_fn(n_force.nrows(), n_force.ncols(), |i, j| c64::new(n_force[(i, j)], 0.0));
            let stiff = &n_c * &g_inv_h;
            let rhs: Vec<c64> = force.iter().map(|&f| c64::new(f, 0.0)).collect();
            let u = DenseLu::factor(stiff.as_ref()).unwrap().solve_vec(&rhs);
            // The largest displacement, under the strip's centre, sets the scale.
            let scale = u[2 * node_at(0.0) + 1].norm();
            for &(_, x, uz, ux) in lamb.iter().filter(|l| l.0 == s) {
                let j = node_at(x);
                let (bz, bx) = (-u[2 * j + 1], u[2 * j]);
                let (ez, ex) = (
                    (C64::new(bz.re, bz.im) - uz).norm() / scale,
                    (C64::new(bx.re, bx.im) - ux).norm() / scale,
                );
                println!(
                    "s = {s}, x = {x}: u_z {bz:?} against {uz}, u_x {bx:?} against {ux}; errors {ez:.2e}, {ex:.2e} of |u| under the centre"
                );
                assert!(ez < 1e-3 && ex < 1e-3, "s = {s}, x = {x}: {ez:e} {ex:e}");
            }
        }
    }

    /// At a point below the surface (c = I) the rigid-body condition of the half-plane gives
    /// int_mesh T + tail = -I / 2: the mesh by Gauss rules, the rays in closed form.
    #[test]
    fn a_rigid_translation_of_the_half_plane_balances_at_an_inner_point() {
        let mat = Elastic::from_young(1.0e5, 0.3, 1000.0);
        let mesh = surface_mesh(3.0);
        let rays = surface_rays(&mesh).unwrap();
        let (x, w) = gauss_legendre(40);
        for xi in [P2::new(0.2, -0.5), P2::new(-2.5, -1.5), P2::new(4.0, -0.3)] {
            let mut sum = surface_tail(&rays, xi, 0.3);
            for e in 0..mesh.elements.len() {
                let [a, b] = mesh.elements[e];
                let (pa, pb) = (mesh.nodes[a], mesh.nodes[b]);
                // Panels in q: the point may be close to the surface.
                for p in 0..16 {
                    for (q, wq) in x.iter().zip(w.iter()) {
                        let t = (p as f64 + q) / 16.0;
                        let (_, tk) = kelvin(&mat, pa + (pb - pa) * t - xi, mesh.normal(e));
                        sum += tk * (wq / 16.0 * mesh.length(e));
                    }
                }
            }
            let err = (sum + Matrix2::identity() * 0.5).abs().max();
            assert!(err < 1e-9, "xi {xi:?}: {err:e}\n{sum}");
        }
    }
}
