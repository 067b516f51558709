//! Laplace-domain fundamental solutions of 2D plane-strain elastodynamics (Domínguez,
//! *Boundary Elements in Dynamics*, 1993, §2.7), and the static Kelvin solution.
//!
//! With k1 = s / c_p, k2 = s / c_s, beta = c_s / c_p, r = |x - xi|, rh = (x - xi) / r:
//!
//! U*_ik = (1 / 2 pi mu) [psi delta_ik - chi rh_i rh_k],
//! psi = K0(k2 r) + [K1(k2 r) - beta K1(k1 r)] / (k2 r),  chi = K2(k2 r) - beta^2 K2(k1 r).
//!
//! Written with f(z) = K1(z)/z - 1/z^2 and g(z) = K0(z) + 2 f(z) = K2(z) - 2/z^2, the 1/z^2
//! parts cancel exactly (beta k2 = k1): psi = K0(k2 r) + f(k2 r) - beta^2 f(k1 r) and
//! chi = g(k2 r) - beta^2 g(k1 r). f comes from its power series for |z| < 1 (where
//! K1/z - 1/z^2 would lose digits) and from scaled Bessel functions otherwise (the unscaled
//! ones underflow for |z| > ~700). Derivatives: psi' = -k2 K1(k2 r) - chi / r and
//! chi' = -k2 K1(k2 r) + beta^2 k1 K1(k1 r) - 2 chi / r.
//!
//! T*_lm (traction component m at x, normal n at x, for a unit load in direction l at xi) is
//! the traction of the stress of U*: sigma = lambda div(u) I + mu (grad u + grad u^T).
//! Matrices are indexed (load direction, component).

use crate::bessel_k::RayBessel;
use crate::{Error, Result};
use nalgebra::{Matrix2, Vector2};
use num_complex::Complex64 as C64;
use std::f64::consts::PI;

/// Re(k r) beyond which the kernels are taken as zero.
const DECAYED: f64 = 50.0;

/// Whether the kernels are taken as zero at distance `r` for Re k1 = `re_k1` (k1 = s / c_p,
/// the slower-decaying wave). The kernels and the assembly's shortcut use this one test, so
/// they switch together. The Gauss orders of [`WaveBound`](crate::assembly::WaveBound) stop
/// following a wave earlier, at e^-23 ([`RESOLVED_DECAY`](crate::assembly::RESOLVED_DECAY)):
/// they are fixed per pair, so nothing jumps where this test switches.
pub(crate) fn decayed(re_k1: f64, r: f64) -> bool {
    re_k1 * r > DECAYED
}

/// Elastic constants of an isotropic medium in plane strain.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Elastic {
    /// Shear modulus mu, Pa.
    pub mu: f64,
    /// Lame's lambda, Pa.
    pub lambda: f64,
    /// Density, kg/m^3.
    pub rho: f64,
}

impl Elastic {
    /// From Young's modulus, Poisson's ratio and density.
    pub fn from_young(young: f64, poisson: f64, rho: f64) -> Self {
        let mu = young / (2.0 * (1.0 + poisson));
        let lambda = young * poisson / ((1.0 + poisson) * (1.0 - 2.0 * poisson));
        Self { mu, lambda, rho }
    }
    /// Young's modulus, Pa.
    pub fn young(&self) -> f64 {
        self.mu * (3.0 * self.lambda + 2.0 * self.mu) / (self.lambda + self.mu)
    }
    /// Poisson's ratio.
    pub fn poisson(&self) -> f64 {
        self.lambda / (2.0 * (self.lambda + self.mu))
    }
    /// P-wave speed.
    pub fn c_p(&self) -> f64 {
        ((self.lambda + 2.0 * self.mu) / self.rho).sqrt()
    }
    /// S-wave speed.
    pub fn c_s(&self) -> f64 {
        (self.mu / self.rho).sqrt()
    }
}

/// K0(z), K1(z) and f(z) = K1(z)/z - 1/z^2 at one z, without a table: the fallback should a
/// [`RayBessel`] fail to build.
fn k0_k1_f(z: C64) -> Result<(C64, C64, C64)> {
    crate::bessel_k::k0_k1_f_at(z).ok_or_else(|| Error::Kernel { what: format!("K0/K1 at z = {z}") })
}

/// The kernels at one Laplace parameter s (Re s > 0).
#[derive(Debug, Clone)]
pub struct LaplaceKernel {
    mat: Elastic,
    k1: C64,
    k2: C64,
    beta2: f64,
    /// |k1|, |k2|: the distances along the ray per unit r (kept: `norm` is a hypot, and
    /// [`Self::radial`] runs at every Gauss point and s).
    k_abs: (f64, f64),
    /// K0, K1 along arg s, for both waves ([`RayBessel`]; None: Amos at every point).
    ray: Option<RayBessel>,
}

/// U* and T* at one point pair.
#[derive(Debug, Clone, Copy)]
pub struct KernelPair {
    /// U*_lm.
    pub u: Matrix2<C64>,
    /// T*_lm.
    pub t: Matrix2<C64>,
}

impl LaplaceKernel {
    /// Kernels of `mat` at s.
    pub fn new(mat: Elastic, s: C64) -> Self {
        let (cp, cs) = (mat.c_p(), mat.c_s());
        let (k1, k2) = (s / cp, s / cs);
        Self { mat, k1, k2, beta2: (cs / cp).powi(2), k_abs: (k1.norm(), k2.norm()), ray: RayBessel::new(s) }
    }

    /// psi, psi', chi, chi' at distance r. Where even the slower wave has decayed by e^-50
    /// (Re k1 r > 50; k1 = beta k2 is the smaller wave number) all four are below 1e-21 of
    /// their near-field size and are returned as zero: no Bessel evaluation, no underflow.
    fn radial(&self, r: f64) -> Result<(C64, C64, C64, C64)> {
        if decayed(self.k1.re, r) {
            let zero = C64::new(0.0, 0.0);
            return Ok((zero, zero, zero, zero));
        }
        let ((a0, a1, fa), (b0, b1, fb)) = match &self.ray {
            Some(ray) => (ray.k0_k1_f(self.k_abs.1 * r), ray.k0_k1_f(self.k_abs.0 * r)),
            None => (k0_k1_f(self.k2 * r)?, k0_k1_f(self.k1 * r)?),
        };
        let b2 = self.beta2;
        let psi = a0 + fa - fb * b2;
        let chi = (a0 + fa * 2.0) - (b0 + fb * 2.0) * b2;
        let dpsi = -self.k2 * a1 - chi / r;
        let dchi = -self.k2 * a1 + self.k1 * b1 * b2 - chi * (2.0 / r);
        Ok((psi, dpsi, chi, dchi))
    }

    /// U*(xi, x) for d = x - xi (d != 0).
    pub fn u(&self, d: Vector2<f64>) -> Result<Matrix2<C64>> {
        let r = d.norm();
        let (psi, _, chi, _) = self.radial(r)?;
        let rh = d / r;
        Ok(u_from(psi, chi, &(rh * rh.transpose()), self.mat.mu))
    }

    /// U* and T* for d = x - xi (d != 0) and the unit normal n at x.
    pub fn eval(&self, d: Vector2<f64>, n: Vector2<f64>) -> Result<KernelPair> {
        self.eval_at(&PointGeometry::new(&self.mat, d, n))
    }

    /// [`Self::eval`] at a point pair's geometry, made once for every s (`geo` of this
    /// kernel's material).
    pub fn eval_at(&self, geo: &PointGeometry) -> Result<KernelPair> {
        let (psi, dpsi, chi, dchi) = self.radial(geo.r)?;
        let c = 1.0 / (2.0 * PI * self.mat.mu);
        let (da, db, b_r) = (dpsi * c, dchi * c, chi * c / geo.r);
        Ok(KernelPair {
            u: u_from(psi, chi, &geo.rh_rh, self.mat.mu),
            t: Matrix2::from_fn(|l, m| {
                da * geo.traction[0][(l, m)] + db * geo.traction[1][(l, m)] + b_r * geo.traction[2][(l, m)]
            }),
        })
    }
}

/// U*_lm = (psi delta_lm - chi rh_l rh_m) / (2 pi mu).
fn u_from(psi: C64, chi: C64, rh_rh: &Matrix2<f64>, mu: f64) -> Matrix2<C64> {
    let c = 1.0 / (2.0 * PI * mu);
    Matrix2::from_fn(|l, m| (if l == m { psi } else { C64::new(0.0, 0.0) } - chi * rh_rh[(l, m)]) * c)
}

/// What U* and T* need of a point pair besides s: the distance r, rh rh^T (rh = d / r), and
/// T* split by the radial functions it is linear in. T*_lm is the traction t_m at x with unit
/// normal n of u_i = A delta_il - B rh_i rh_l (a unit load in direction l; A = psi / 2 pi mu,
/// B = chi / 2 pi mu): with grad_ij = d u_i / d x_j =
/// A' rh_j delta_il - B' rh_i rh_j rh_l - (B / r) [(delta_ij - rh_i rh_j) rh_l + rh_i (delta_lj - rh_l rh_j)]
/// and sigma = lambda div u I + mu (grad + grad^T), T*_lm = sum_j sigma_mj n_j, so
/// T* = A' T_0 + B' T_1 + (B / r) T_2 with real T_k of the geometry alone.
#[derive(Debug, Clone, Copy)]
pub struct PointGeometry {
    r: f64,
    rh_rh: Matrix2<f64>,
    /// T_0, T_1, T_2.
    traction: [Matrix2<f64>; 3],
}

impl PointGeometry {
    /// The geometry of d = x - xi (d != 0) and the unit normal n at x, for `mat`.
    pub fn new(mat: &Elastic, d: Vector2<f64>, n: Vector2<f64>) -> Self {
        let r = d.norm();
        let rh = d / r;
        fn delta(a: usize, b: usize) -> f64 {
            if a == b { 1.0 } else { 0.0 }
        }
        /// The part of grad_ij for load direction l that multiplies A', B' or B / r: (i, j, l, rh).
        type GradPart = fn(usize, usize, usize, &Vector2<f64>) -> f64;
        let parts: [GradPart; 3] = [
            |i: usize, j: usize, l: usize, rh: &Vector2<f64>| rh[j] * delta(i, l),
            |i: usize, j: usize, l: usize, rh: &Vector2<f64>| -(rh[j] * rh[i] * rh[l]),
            |i: usize, j: usize, l: usize, rh: &Vector2<f64>| {
                -((delta(i, j) - rh[i] * rh[j]) * rh[l] + rh[i] * (delta(l, j) - rh[l] * rh[j]))
            },
        ];
        let traction = parts.map(|part| {
            Matrix2::from_fn(|l, m| {
                let grad = Matrix2::from_fn(|i, j| part(i, j, l, &rh));
                let div = grad[(0, 0)] + grad[(1, 1)];
                (0..2)
                    .map(|j| (div * mat.lambda * delta(m, j) + (grad[(m, j)] + grad[(j, m)]) * mat.mu) * n[j])
                    .sum()
            })
        });
        Self { r, rh_rh: rh * rh.transpose(), traction }
    }
}

/// Static Kelvin solution (plane strain): U_lm = [-(3 - 4 nu) ln r delta + rh_l rh_m] / (8 pi mu (1 - nu)),
/// T_lm = -[dr/dn ((1 - 2 nu) delta + 2 rh_l rh_m) - (1 - 2 nu)(rh_l n_m - rh_m n_l)] / (4 pi (1 - nu) r).
pub fn kelvin(mat: &Elastic, d: Vector2<f64>, n: Vector2<f64>) -> (Matrix2<f64>, Matrix2<f64>) {
    let nu = mat.poisson();
    let r = d.norm();
    let rh = d / r;
    let drdn = rh.dot(&n);
    let cu = 1.0 / (8.0 * PI * mat.mu * (1.0 - nu));
    let ct = -1.0 / (4.0 * PI * (1.0 - nu) * r);
    let delta = |a: usize, b: usize| if a == b { 1.0 } else { 0.0 };
    let u = Matrix2::from_fn(|l, m| cu * (-(3.0 - 4.0 * nu) * r.ln() * delta(l, m) + rh[l] * rh[m]));
    let t = Matrix2::from_fn(|l, m| {
        ct * (drdn * ((1.0 - 2.0 * nu) * delta(l, m) + 2.0 * rh[l] * rh[m])
            - (1.0 - 2.0 * nu) * (rh[l] * n[m] - rh[m] * n[l]))
    });
    (u, t)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn mat(nu: f64) -> Elastic {
        Elastic::from_young(1.0e5, nu, 1000.0)
    }

    fn max_abs(m: &Matrix2<C64>) -> f64 {
        m.iter().map(|z| z.norm()).fold(0.0, f64::max)
    }

    #[test]
    fn series_and_bessel_forms_of_f_agree_where_they_meet() {
        for z in [C64::new(0.999, 0.0), C64::new(0.6, 0.79), C64::new(0.3, -0.95)] {
            let (_, k1, f) = k0_k1_f(z).unwrap();
            let direct = k1 / z - (z * z).inv();
            assert!((f - direct).norm() < 1e-13 * direct.norm().max(1.0), "z {z}: {f} vs {direct}");
        }
    }

    #[test]
    fn u_star_satisfies_the_navier_equation_in_the_laplace_domain() {
        // mu lap u + (lambda + mu) grad div u - rho s^2 u = 0 away from the source, by
        // central differences of step h.
        for (nu, s) in [(0.0, C64::new(5.0, 3.0)), (0.3, C64::new(20.0, -40.0)), (0.25, C64::new(0.5, 0.1))] {
            let m = mat(nu);
            let k = LaplaceKernel::new(m, s);
            let x = Vector2::new(0.7, -0.4);
            let h = 2.5e-4;
            let u = |p: Vector2<f64>| k.u(p).unwrap();
            let e = [Vector2::new(h, 0.0), Vector2::new(0.0, h)];
            // Second derivatives d_a d_b u.
            let dd = |a: usize, b: usize| {
                if a == b {
                    (u(x + e[a]) - u(x) * C64::new(2.0, 0.0) + u(x - e[a])) / C64::new(h * h, 0.0)
                } else {
                    (u(x + e[a] + e[b]) - u(x + e[a] - e[b]) - u(x - e[a] + e[b]) + u(x - e[a] - e[b]))
                        / C64::new(4.0 * h * h, 0.0)
                }
            };
            let (dxx, dyy, dxy) = (dd(0, 0), dd(1, 1), dd(0, 1));
            let u0 = u(x);
            for l in 0..2 {
                // Component i of the field of load l: entry (l, i).
                let lap = |i: usize| dxx[(l, i)] + dyy[(l, i)];
                let graddiv =
                    |i: usize| if i == 0 { dxx[(l, 0)] + dxy[(l, 1)] } else { dxy[(l, 0)] + dyy[(l, 1)] };
                for i in 0..2 {
                    let res = lap(i) * m.mu + graddiv(i) * (m.lambda + m.mu) - u0[(l, i)] * (m.rho * s * s);
                    let scale = (u0[(l, i)] * (m.rho * s * s)).norm() + (lap(i) * m.mu).norm();
                    assert!(
                        res.norm() < 1e-5 * scale,
                        "nu {nu} s {s} l {l} i {i}: residual {:e} of {scale:e}",
                        res.norm()
                    );
                }
            }
        }
    }

    #[test]
    fn small_s_tends_to_kelvin_up_to_a_constant_in_u() {
        let m = mat(0.3);
        let k = LaplaceKernel::new(m, C64::new(1e-5, 1e-5));
        let n = Vector2::new(0.6, 0.8);
        let (d1, d2) = (Vector2::new(0.3, 0.4), Vector2::new(-1.1, 0.2));
        let (a, b) = (k.eval(d1, n).unwrap(), k.eval(d2, n).unwrap());
        let (ka, ta) = kelvin(&m, d1, n);
        let (kb, _) = kelvin(&m, d2, n);
        let du = (a.u - b.u) - (ka - kb).map(|x| C64::new(x, 0.0));
        assert!(max_abs(&du) < 1e-8 * ka.abs().max(), "U difference {:e}", max_abs(&du));
        let dt = a.t - ta.map(|x| C64::new(x, 0.0));
        assert!(max_abs(&dt) < 1e-8 * ta.abs().max(), "T difference {:e}", max_abs(&dt));
    }

    #[test]
    fn u_star_is_reciprocal_and_symmetric() {
        let k = LaplaceKernel::new(mat(0.2), C64::new(30.0, 12.0));
        let d = Vector2::new(0.25, -0.6);
        let (a, b) = (k.u(d).unwrap(), k.u(-d).unwrap());
        assert!(max_abs(&(a - b)) < 1e-15 * max_abs(&a));
        assert!(max_abs(&(a - a.transpose())) < 1e-15 * max_abs(&a));
    }

    #[test]
    fn traction_split_by_the_radial_functions_is_the_stress_of_the_gradient() {
        // T* from PointGeometry's T_k against sigma(grad u*) n formed per s, entry by entry,
        // at s on and off the real axis, near and far, nu = 0 and 0.3.
        for nu in [0.0, 0.3] {
            let mat = mat(nu);
            let delta = |a: usize, b: usize| if a == b { 1.0 } else { 0.0 };
            for s in [C64::new(50.0, 0.0), C64::new(3.0, 400.0), C64::new(800.0, -900.0)] {
                let k = LaplaceKernel::new(mat, s);
                for (d, n) in [((0.03, -0.02), (0.6, 0.8)), ((1.7, 0.4), (-1.0, 0.0))] {
                    let (d, n) = (Vector2::new(d.0, d.1), Vector2::new(n.0, n.1));
                    let got = k.eval(d, n).unwrap().t;
                    let r = d.norm();
                    let rh = d / r;
                    let (_, dpsi, chi, dchi) = k.radial(r).unwrap();
                    let c = 1.0 / (2.0 * PI * mat.mu);
                    let (da, b, db) = (dpsi * c, chi * c, dchi * c);
                    let mut want = Matrix2::zeros();
                    for l in 0..2 {
                        let grad = Matrix2::from_fn(|i, j| {
                            da * (rh[j] * delta(i, l))
                                - db * (rh[j] * rh[i] * rh[l])
                                - b / r
                                    * ((delta(i, j) - rh[i] * rh[j]) * rh[l]
                                        + rh[i] * (delta(l, j) - rh[l] * rh[j]))
                        });
                        let div = grad[(0, 0)] + grad[(1, 1)];
                        for m in 0..2 {
                            want[(l, m)] = (0..2)
                                .map(|j| {
                                    (div * (mat.lambda * delta(m, j))
                                        + (grad[(m, j)] + grad[(j, m)]) * mat.mu)
                                        * n[j]
                                })
                                .sum::<C64>();
                        }
                    }
                    // (Decayed beyond e^-50, both are zero.)
                    let err = max_abs(&(got - want)) / max_abs(&want).max(f64::MIN_POSITIVE);
                    assert!(err < 1e-14, "nu {nu}, s {s}, d {d:?}: {err:e}");
                }
            }
        }
    }

    #[test]
    fn traction_of_a_small_circle_around_the_load_balances_it() {
        // The tractions of U* on a circle of radius eps around the source, normal pointing
        // away from it, sum to -delta (the rest of the body pulls back on the unit load) up to
        // the inertia of the enclosed disk, O(eps^2 ln eps).
        for s in [C64::new(1e-3, 0.0), C64::new(30.0, 20.0)] {
            let k = LaplaceKernel::new(mat(0.3), s);
            let eps = 1e-4;
            let n = 256;
            let mut sum = Matrix2::<C64>::zeros();
            for i in 0..n {
                let th = 2.0 * PI * (i as f64 + 0.5) / n as f64;
                let dir = Vector2::new(th.cos(), th.sin());
                sum += k.eval(dir * eps, dir).unwrap().t * C64::new(2.0 * PI * eps / n as f64, 0.0);
            }
            let want = -Matrix2::<C64>::identity();
            assert!(max_abs(&(sum - want)) < 1e-6, "s {s}: {sum}");
        }
    }

    #[test]
    fn kernels_decay_without_overflow_at_large_arguments() {
        let k = LaplaceKernel::new(mat(0.0), C64::new(4.0e3, 1.0e3));
        let near = max_abs(&k.u(Vector2::new(1e-3, 0.0)).unwrap());
        // Just inside and far beyond the cut-off (Re k1 r = 50 at r = 0.177 m here).
        for r in [0.1, 0.17, 0.2, 50.0, 5e4] {
            let p = k.eval(Vector2::new(r, 0.0), Vector2::new(1.0, 0.0)).unwrap();
            assert!(p.u.iter().chain(p.t.iter()).all(|z| z.re.is_finite() && z.im.is_finite()));
            assert!(max_abs(&p.u) < 1e-12 * near, "r {r}: {:e}", max_abs(&p.u) / near);
        }
    }
}
