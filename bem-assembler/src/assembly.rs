//! Collocation of the boundary integral equation at the nodes (paper eqs. 30-32, 34-35):
//! G_ie = int_e U*(xi_i, x) dGamma (constant traction on element e), H_ij = C delta_ij +
//! int T*(xi_i, x) phi_j(x) dGamma (linear shape function phi_j of node j), at one Laplace
//! parameter s. Layout: node j owns columns 2j, 2j+1 of H (x, y); element e columns 2e, 2e+1
//! of G; collocation node i rows 2i, 2i+1 (the load direction).
//!
//! Singular integrals (DESIGN §4): on the two elements touching the collocation node, the
//! static log part of U* is integrated analytically (int_0^L ln r dr = L (ln L - 1)) and
//! U* - U_Kelvin by Gauss; the strongly singular static part of T* enters through the
//! rigid-body condition on the static H (H_ii = -sum_{j != i} H_ij, plus I for an exterior
//! domain), and T* - T_Kelvin, bounded, by Gauss. Gauss orders grow as the element comes
//! closer to the collocation point and with |k2| L (the kernel varies on the scale 1/|k2|).

use crate::Result;
use crate::kernels::{Elastic, LaplaceKernel, kelvin};
use crate::mesh::{BoundaryMesh, P2};
use crate::quadrature::{MAX_ORDER, gauss_legendre};
use faer::{Mat, c64};
use nalgebra::Matrix2;
use num_complex::Complex64 as C64;

/// Gauss order for an element of length `len` seen from a point at `dist` from its midpoint,
/// at wave number modulus `k` (0 for statics).
fn order(dist: f64, len: f64, k: f64, singular: bool) -> usize {
    let base = if singular {
        16
    } else {
        match dist / len {
            x if x > 8.0 => 3,
            x if x > 4.0 => 4,
            x if x > 2.0 => 6,
            x if x > 1.0 => 8,
            _ => 12,
        }
    };
    (base + (0.5 * k * len).ceil() as usize).min(MAX_ORDER)
}

fn add_block(m: &mut Mat<c64>, row: usize, col: usize, b: &Matrix2<C64>, w: f64) {
    for l in 0..2 {
        for c in 0..2 {
            let v = b[(l, c)] * w;
            m[(2 * row + l, 2 * col + c)] += c64::new(v.re, v.im);
        }
    }
}

/// The static H (Kelvin kernel) with its diagonal from the rigid-body condition.
pub fn static_h(mesh: &BoundaryMesh, mat: &Elastic) -> Mat<f64> {
    let n = mesh.node_count();
    let mut h = Mat::<f64>::zeros(2 * n, 2 * n);
    for i in 0..n {
        let xi = mesh.nodes[i];
        for (e, &[a, b]) in mesh.elements.iter().enumerate() {
            let (pa, pb) = (mesh.nodes[a], mesh.nodes[b]);
            let (len, nrm) = (mesh.length(e), mesh.normal(e));
            let singular = a == i || b == i;
            let (qx, qw) = gauss_legendre(order((xi - (pa + pb) / 2.0).norm(), len, 0.0, singular));
            for (&q, &w) in qx.iter().zip(qw) {
                let x = pa + (pb - pa) * q;
                let (_, t) = kelvin(mat, x - xi, nrm);
                for (node, phi) in [(a, 1.0 - q), (b, q)] {
                    if node == i {
                        continue; // the diagonal comes from the rigid-body condition
                    }
                    for l in 0..2 {
                        for c in 0..2 {
                            h[(2 * i + l, 2 * node + c)] += t[(l, c)] * phi * w * len;
                        }
                    }
                }
            }
        }
        for l in 0..2 {
            for c in 0..2 {
                let off: f64 = (0..n).filter(|&j| j != i).map(|j| h[(2 * i + l, 2 * j + c)]).sum();
                let free = if mesh.exterior && l == c { 1.0 } else { 0.0 };
                h[(2 * i + l, 2 * i + c)] = free - off;
            }
        }
    }
    h
}

/// G and H of the boundary at one Laplace parameter.
#[derive(Debug, Clone)]
pub struct Influence {
    /// G, 2 nodes x 2 elements.
    pub g: Mat<c64>,
    /// H, 2 nodes x 2 nodes.
    pub h: Mat<c64>,
}

/// Whether element e is so far from `xi` that the kernels have decayed to nothing on it
/// (Re(k1) times the nearest distance beyond the kernels' cut-off).
fn decayed(xi: P2, pa: P2, pb: P2, re_k1: f64) -> bool {
    let t = ((xi - pa).dot(&(pb - pa)) / (pb - pa).norm_squared()).clamp(0.0, 1.0);
    re_k1 * (pa + (pb - pa) * t - xi).norm() > crate::kernels::DECAYED
}

/// Assembles G(s) and H(s); `h_static` is [`static_h`] of the same mesh and material.
pub fn assemble(mesh: &BoundaryMesh, mat: &Elastic, s: C64, h_static: &Mat<f64>) -> Result<Influence> {
    let (n, ne) = (mesh.node_count(), mesh.elements.len());
    let kernel = LaplaceKernel::new(*mat, s);
    let k2 = s.norm() / mat.c_s();
    let mut g = Mat::<c64>::zeros(2 * n, 2 * ne);
    let mut h = Mat::<c64>::from_fn(2 * n, 2 * n, |r, c| {
        // The static diagonal blocks; the dynamic remainder is added below.
        if r / 2 == c / 2 { c64::new(h_static[(r, c)], 0.0) } else { c64::new(0.0, 0.0) }
    });
    let nu = mat.poisson();
    let cu = 1.0 / (8.0 * std::f64::consts::PI * mat.mu * (1.0 - nu));
    let re_k1 = s.re / mat.c_p();
    for i in 0..n {
        let xi = mesh.nodes[i];
        for (e, &[a, b]) in mesh.elements.iter().enumerate() {
            let (pa, pb) = (mesh.nodes[a], mesh.nodes[b]);
            let (len, nrm) = (mesh.length(e), mesh.normal(e));
            let singular = a == i || b == i;
            if !singular && decayed(xi, pa, pb, re_k1) {
                continue;
            }
            let (qx, qw) = gauss_legendre(order((xi - (pa + pb) / 2.0).norm(), len, k2, singular));
            for (&q, &w) in qx.iter().zip(qw) {
                let x = pa + (pb - pa) * q;
                let d = x - xi;
                let kp = kernel.eval(d, nrm)?;
                let wl = w * len;
                if singular {
                    let (us, ts) = kelvin(mat, d, nrm);
                    let (us, ts) = (us.map(|v| C64::new(v, 0.0)), ts.map(|v| C64::new(v, 0.0)));
                    add_block(&mut g, i, e, &(kp.u - us), wl);
                    for (node, phi) in [(a, 1.0 - q), (b, q)] {
                        if node == i {
                            add_block(&mut h, i, node, &(kp.t - ts), phi * wl);
                        } else {
                            add_block(&mut h, i, node, &kp.t, phi * wl);
                        }
                    }
                } else {
                    add_block(&mut g, i, e, &kp.u, wl);
                    add_block(&mut h, i, a, &kp.t, (1.0 - q) * wl);
                    add_block(&mut h, i, b, &kp.t, q * wl);
                }
            }
            if singular {
                // int_e U_Kelvin: -(3 - 4 nu) L (ln L - 1) delta + L tau tau^T, times cu.
                let tau: P2 = (pb - pa) / len;
                let blk = Matrix2::from_fn(|l, c| {
                    let delta = if l == c { 1.0 } else { 0.0 };
                    C64::new(
                        cu * (-(3.0 - 4.0 * nu) * len * (len.ln() - 1.0) * delta + len * tau[l] * tau[c]),
                        0.0,
                    )
                });
                add_block(&mut g, i, e, &blk, 1.0);
            }
        }
    }
    Ok(Influence { g, h })
}

/// G_int and H_int of eq. (35) for internal points (C = I): u(p) = G_int t - H_int u.
pub fn internal(mesh: &BoundaryMesh, mat: &Elastic, s: C64, points: &[P2]) -> Result<Influence> {
    let (n, ne, np) = (mesh.node_count(), mesh.elements.len(), points.len());
    let kernel = LaplaceKernel::new(*mat, s);
    let k2 = s.norm() / mat.c_s();
    let mut g = Mat::<c64>::zeros(2 * np, 2 * ne);
    let mut h = Mat::<c64>::zeros(2 * np, 2 * n);
    for (p, &xi) in points.iter().enumerate() {
        for (e, &[a, b]) in mesh.elements.iter().enumerate() {
            let (pa, pb) = (mesh.nodes[a], mesh.nodes[b]);
            let (len, nrm) = (mesh.length(e), mesh.normal(e));
            let (qx, qw) = gauss_legendre(order((xi - (pa + pb) / 2.0).norm(), len, k2, false));
            for (&q, &w) in qx.iter().zip(qw) {
                let x = pa + (pb - pa) * q;
                let kp = kernel.eval(x - xi, nrm)?;
                add_block(&mut g, p, e, &kp.u, w * len);
                add_block(&mut h, p, a, &kp.t, (1.0 - q) * w * len);
                add_block(&mut h, p, b, &kp.t, q * w * len);
            }
        }
    }
    Ok(Influence { g, h })
}

/// N of eq. (37): equivalent nodal forces of constant element tractions (virtual work),
/// half of each element's traction resultant L t_h t_e to each end node. 2 nodes x 2 elements.
pub fn traction_to_force(mesh: &BoundaryMesh, thickness: f64) -> Mat<f64> {
    let (n, ne) = (mesh.node_count(), mesh.elements.len());
    let mut m = Mat::<f64>::zeros(2 * n, 2 * ne);
    for (e, &[a, b]) in mesh.elements.iter().enumerate() {
        let half = 0.5 * mesh.length(e) * thickness;
        for node in [a, b] {
            m[(2 * node, 2 * e)] += half;
            m[(2 * node + 1, 2 * e + 1)] += half;
        }
    }
    m
}

#[cfg(test)]
mod tests {
    use super::*;

    fn residual(
        mesh: &BoundaryMesh,
        mat: &Elastic,
        s: C64,
        u: &dyn Fn(P2) -> P2,
        t: &dyn Fn(P2, P2) -> P2,
    ) -> (f64, f64) {
        let hs = static_h(mesh, mat);
        let inf = assemble(mesh, mat, s, &hs).unwrap();
        let n = mesh.node_count();
        let uvec = Mat::<c64>::from_fn(2 * n, 1, |r, _| c64::new(u(mesh.nodes[r / 2])[r % 2], 0.0));
        let tvec = Mat::<c64>::from_fn(2 * mesh.elements.len(), 1, |r, _| {
            let e = r / 2;
            let [a, b] = mesh.elements[e];
            let mid = (mesh.nodes[a] + mesh.nodes[b]) / 2.0;
            c64::new(t(mid, mesh.normal(e))[r % 2], 0.0)
        });
        let lhs = &inf.h * &uvec;
        let rhs = &inf.g * &tvec;
        let err = (0..2 * n).map(|r| (lhs[(r, 0)] - rhs[(r, 0)]).norm()).fold(0.0, f64::max);
        let scale = (0..2 * n).map(|r| rhs[(r, 0)].norm()).fold(0.0, f64::max);
        (err, scale)
    }

    #[test]
    fn uniform_stress_passes_the_patch_test_in_the_static_limit() {
        // u = eps x, sigma = lambda tr(eps) I + 2 mu eps: exact in the discrete spaces (linear
        // u, constant t per straight element), so H u = G t to quadrature accuracy.
        let mat = Elastic::from_young(1.0e5, 0.3, 1000.0);
        let mesh = BoundaryMesh::rectangle(0.0, 2.0, 0.5, 0.1, ["b", "r", "t", "l"]).unwrap();
        let (exx, eyy, exy) = (1e-3, -4e-4, 2.5e-4);
        let u = |p: P2| P2::new(exx * p.x + exy * p.y, exy * p.x + eyy * p.y);
        let tr = exx + eyy;
        let (sxx, syy, sxy) =
            (mat.lambda * tr + 2.0 * mat.mu * exx, mat.lambda * tr + 2.0 * mat.mu * eyy, 2.0 * mat.mu * exy);
        let t = |_: P2, n: P2| P2::new(sxx * n.x + sxy * n.y, sxy * n.x + syy * n.y);
        let (err, scale) = residual(&mesh, &mat, C64::new(1e-7, 0.0), &u, &t);
        eprintln!("patch test: residual {:e} relative", err / scale);
        assert!(err < 1e-7 * scale, "patch test residual {err:e} of {scale:e}");
    }

    #[test]
    fn static_cavity_solution_satisfies_the_exterior_equation_at_second_order() {
        // Pressure p in a cavity of radius a: u = p a^2 / (2 mu r) e_r, traction on the wall
        // (normal into the cavity) t = p e_r.
        let mat = Elastic::from_young(1.0e5, 0.25, 1000.0);
        let p = 1.0e3;
        let u = |x: P2| x * (p / (2.0 * mat.mu * x.norm_squared()));
        let t = |x: P2, _: P2| x.normalize() * p;
        let mut errs = vec![];
        for h in [0.2, 0.1, 0.05] {
            let mesh = BoundaryMesh::circle_exterior(1.0, h, "inner").unwrap();
            let (err, scale) = residual(&mesh, &mat, C64::new(1e-7, 0.0), &u, &t);
            errs.push(err / scale);
        }
        let order = (errs[1] / errs[2]).log2();
        eprintln!("static cavity residuals {errs:?}, order {order:.2}");
        assert!(errs[2] < 1e-2 && order > 1.5, "relative residuals {errs:?}, order {order}");
    }
}
