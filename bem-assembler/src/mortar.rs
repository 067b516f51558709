//! The non-conforming interface (issue 14, DESIGN §5, docs/mortar.md): BEM elements along the
//! DEM-BEM interface longer than the particle spacing, joined to the particles by an L2
//! (mortar) projection.
//!
//! Both sides live on one curve, the closed polyline through the centres of the particles
//! lining the interface (the conforming BEM mesh), parametrised by its arc length s:
//! - the DEM side is the piecewise-linear interpolant of the particle displacements, hats
//!   φ_a(s) at the particles' arc lengths s_a;
//! - the BEM side has hats ψ_c(s) at `bem_nodes` points of the same polyline, equally spaced in
//!   s from the first particle; the BEM's elements are the chords between them.
//!
//! The BEM nodal displacements are the L2 projection of the particles' trace,
//! ∫ (u_B - u_D) ψ_c ds = 0 for all c, i.e. u_B = P u_D with P = M_BB^-1 M_BD,
//! M_BB = ∫ ψ_c ψ_c' ds, M_BD = ∫ ψ_c φ_a ds (per component). The BEM's nodal forces go back to
//! the particles by the transpose, f_D = P^T f_B, so that f_D . u_D = f_B . u_B: the interface
//! conserves power whatever P is. Exact transfers: a translation (the constants are in both
//! spaces); where the interface is straight between BEM nodes also a rotation and a uniform
//! traction (linear in s on both sides); on a curved interface a rotation is transferred to
//! O((h_B κ)^2) of it (κ the curvature), because the particles' trace of a rotation is not
//! linear in s between BEM nodes.

use crate::linalg::DenseLu;
use crate::mesh::P2;
use crate::{Error, Result};
use faer::Mat;

/// The projection u_B = P u_D of the particles' displacements onto the BEM interface nodes.
#[derive(Debug, Clone, PartialEq)]
pub struct MortarProjection {
    /// BEM interface nodes, n_B.
    pub bem_nodes: usize,
    /// Interface particles, n_D.
    pub particles: usize,
    /// P, n_B x n_D row-major, the same for x and y.
    pub p: Vec<f64>,
}

/// Arc lengths of the vertices of the closed polyline `pts` (s_0 = 0) and its length.
fn arc_lengths(pts: &[P2]) -> (Vec<f64>, f64) {
    let n = pts.len();
    let mut s = Vec::with_capacity(n);
    let mut acc = 0.0;
    for i in 0..n {
        s.push(acc);
        acc += (pts[(i + 1) % n] - pts[i]).norm();
    }
    (s, acc)
}

/// The element [s_i, s_(i+1)) of the closed parametrisation `s` (length `len`) holding `t`.
fn element_at(s: &[f64], t: f64) -> usize {
    s.partition_point(|&x| x <= t).saturating_sub(1)
}

/// The weight at `t` of the first node of element `i` of the closed parametrisation `s`.
fn first_weight(s: &[f64], len: f64, i: usize, t: f64) -> f64 {
    let end = if i + 1 < s.len() { s[i + 1] } else { len };
    (end - t) / (end - s[i])
}

impl MortarProjection {
    /// The BEM nodes (`bem_nodes` points of the closed polyline `particles`, equally spaced in
    /// arc length from its first vertex) and the projection onto them.
    pub fn on_loop(particles: &[P2], bem_nodes: usize) -> Result<(Vec<P2>, Self)> {
        let nd = particles.len();
        if bem_nodes < 3 || bem_nodes > nd {
            return Err(Error::Mesh {
                problem: format!(
                    "a non-conforming interface needs 3 to {nd} BEM nodes (one per particle at most), got {bem_nodes}"
                ),
            });
        }
        let (s, len) = arc_lengths(particles);
        let sigma: Vec<f64> = (0..bem_nodes).map(|c| len * c as f64 / bem_nodes as f64).collect();
        let nodes = sigma
            .iter()
            .map(|&t| {
                let i = element_at(&s, t);
                let w = first_weight(&s, len, i, t);
                particles[i] * w + particles[(i + 1) % nd] * (1.0 - w)
            })
            .collect();
        // Every sub-interval between the breakpoints of both sides carries a product of two
        // linear functions: Simpson's rule integrates it exactly.
        let mut cuts: Vec<f64> = s.iter().chain(&sigma).copied().chain([len]).collect();
        cuts.sort_by(f64::total_cmp);
        cuts.dedup_by(|a, b| (*a - *b).abs() <= 1e-14 * len);
        let mut m_bb = Mat::<f64>::zeros(bem_nodes, bem_nodes);
        let mut m_bd = Mat::<f64>::zeros(bem_nodes, nd);
        for w in cuts.windows(2) {
            let (t0, t1) = (w[0], w[1]);
            let (i, j) = (element_at(&s, 0.5 * (t0 + t1)), element_at(&sigma, 0.5 * (t0 + t1)));
            let (fd, fb) = ([i, (i + 1) % nd], [j, (j + 1) % bem_nodes]);
            for (t, q) in [(t0, 1.0), (0.5 * (t0 + t1), 4.0), (t1, 1.0)] {
                let q = q * (t1 - t0) / 6.0;
                let (a, b) = (first_weight(&s, len, i, t), first_weight(&sigma, len, j, t));
                let (phi, psi) = ([a, 1.0 - a], [b, 1.0 - b]);
                for (x, &c) in psi.iter().zip(&fb) {
                    for (y, &c2) in psi.iter().zip(&fb) {
                        m_bb[(c, c2)] += q * x * y;
                    }
                    for (y, &a) in phi.iter().zip(&fd) {
                        m_bd[(c, a)] += q * x * y;
                    }
                }
            }
        }
        let p = DenseLu::factor(m_bb.as_ref())?.solve(m_bd.as_ref());
        let p = (0..bem_nodes).flat_map(|c| (0..nd).map(move |a| (c, a))).map(|(c, a)| p[(c, a)]).collect();
        Ok((nodes, Self { bem_nodes, particles: nd, p }))
    }

    /// u_B = P u_D for `u` in blocks (stages) of 2 n_D DOFs (x, y per particle); blocks of
    /// 2 n_B out.
    pub fn to_bem(&self, u: &[f64]) -> Vec<f64> {
        let (nb, nd) = (self.bem_nodes, self.particles);
        let mut out = vec![0.0; u.len() / (2 * nd) * 2 * nb];
        for (ub, ob) in u.chunks_exact(2 * nd).zip(out.chunks_exact_mut(2 * nb)) {
            for c in 0..nb {
                let row = &self.p[c * nd..(c + 1) * nd];
                let (mut x, mut y) = (0.0, 0.0);
                for (a, w) in row.iter().enumerate() {
                    x += w * ub[2 * a];
                    y += w * ub[2 * a + 1];
                }
                (ob[2 * c], ob[2 * c + 1]) = (x, y);
            }
        }
        out
    }

    /// f_D = P^T f_B for `f` in blocks of 2 n_B DOFs; blocks of 2 n_D out.
    pub fn to_particles(&self, f: &[f64]) -> Vec<f64> {
        let (nb, nd) = (self.bem_nodes, self.particles);
        let mut out = vec![0.0; f.len() / (2 * nb) * 2 * nd];
        for (fb, ob) in f.chunks_exact(2 * nb).zip(out.chunks_exact_mut(2 * nd)) {
            for c in 0..nb {
                let row = &self.p[c * nd..(c + 1) * nd];
                for (a, w) in row.iter().enumerate() {
                    ob[2 * a] += w * fb[2 * c];
                    ob[2 * a + 1] += w * fb[2 * c + 1];
                }
            }
        }
        out
    }
}

/// Solves K x = r for K = K_D + P^T A P on the particles' DOFs (K_D the DEM's diagonal
/// inertia, A = w S^(0) on the BEM's interface DOFs, any number of stage blocks) without
/// forming K, by the Woodbury identity
/// K^-1 = K_D^-1 - K_D^-1 P^T A (I + P K_D^-1 P^T A)^-1 P K_D^-1:
/// one factorisation of the capacitance matrix I + P K_D^-1 P^T A (BEM-sized), then per solve
/// two products with P and one BEM-sized solve.
#[derive(Debug, Clone)]
pub struct ProjectedSolve {
    kd: Vec<f64>,
    a: Mat<f64>,
    capacitance: DenseLu<f64>,
}

impl ProjectedSolve {
    /// The capacitance matrix I + P K_D^-1 P^T A for `a` (row-major, square on the BEM's
    /// DOFs) and `kd` (one per particle DOF, repeated per stage).
    pub fn capacitance(mortar: &MortarProjection, a: &[f64], kd: &[f64]) -> Mat<f64> {
        let n = (a.len() as f64).sqrt().round() as usize;
        let a = faer::MatRef::from_row_major_slice(a, n, n);
        // Column j of P K_D^-1 P^T A: P (K_D^-1 (P^T a_j)).
        let mut out = Mat::<f64>::identity(n, n);
        for j in 0..n {
            let col: Vec<f64> = (0..n).map(|i| a[(i, j)]).collect();
            let y: Vec<f64> = mortar.to_particles(&col).iter().zip(kd).map(|(v, d)| v / d).collect();
            for (i, v) in mortar.to_bem(&y).into_iter().enumerate() {
                out[(i, j)] += v;
            }
        }
        out
    }

    /// Factorises the capacitance matrix of `a` = w S^(0) (row-major) and `kd`.
    pub fn new(mortar: &MortarProjection, a: &[f64], kd: Vec<f64>) -> Result<Self> {
        let capacitance = DenseLu::factor(Self::capacitance(mortar, a, &kd).as_ref())?;
        Self::from_parts(a, kd, capacitance)
    }

    /// With the capacitance matrix already factorised (an operator file's).
    pub fn from_parts(a: &[f64], kd: Vec<f64>, capacitance: DenseLu<f64>) -> Result<Self> {
        let n = capacitance.dim();
        if a.len() != n * n {
            return Err(Error::Shape {
                what: "capacitance matrix",
                expected: format!("{n} square, as A; A has {} entries", a.len()),
            });
        }
        let a = faer::MatRef::from_row_major_slice(a, n, n).to_owned();
        Ok(Self { kd, a, capacitance })
    }

    /// The factors of the capacitance matrix.
    pub fn factors(&self) -> &DenseLu<f64> {
        &self.capacitance
    }

    /// x = K^-1 r.
    pub fn solve(&self, mortar: &MortarProjection, r: &[f64]) -> Vec<f64> {
        let y: Vec<f64> = r.iter().zip(&self.kd).map(|(v, d)| v / d).collect();
        let q = self.capacitance.solve_vec(&mortar.to_bem(&y));
        let n = q.len();
        let aq: Vec<f64> = (0..n).map(|i| (0..n).map(|j| self.a[(i, j)] * q[j]).sum()).collect();
        let back = mortar.to_particles(&aq);
        y.iter().zip(back).zip(&self.kd).map(|((y, b), d)| y - b / d).collect()
    }
}

/// The transfer between the interface particles' DOFs and the BEM's interface DOFs: P and
/// P^T of a non-conforming interface, the identity of a conforming one (no copy, no change of
/// a bit).
#[derive(Debug, Clone, Copy)]
pub struct InterfaceTransfer<'a>(pub Option<&'a MortarProjection>);

impl InterfaceTransfer<'_> {
    /// u_B = P u_D (any number of stage blocks).
    pub fn to_bem(&self, u: Vec<f64>) -> Vec<f64> {
        match self.0 {
            Some(p) => p.to_bem(&u),
            None => u,
        }
    }

    /// f_D = P^T f_B (any number of stage blocks).
    pub fn to_particles(&self, f: Vec<f64>) -> Vec<f64> {
        match self.0 {
            Some(p) => p.to_particles(&f),
            None => f,
        }
    }

    /// The particle whose displacement weighs most in BEM node `node` (itself when conforming,
    /// where node k is particle k of the interface's list).
    pub fn main_particle(&self, node: usize) -> usize {
        match self.0 {
            None => node,
            Some(p) => {
                let row = &p.p[node * p.particles..(node + 1) * p.particles];
                (0..p.particles).max_by(|&a, &b| row[a].abs().total_cmp(&row[b].abs())).unwrap_or(0)
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use faer::linalg::matmul::matmul;
    use faer::{Accum, Par};

    /// P^T S P for `s` square on the BEM's interface DOFs (row-major, any number of stage
    /// blocks), by dense products: the reference the projection's loops are checked against.
    fn on_particles(mortar: Option<&MortarProjection>, s: &[f64]) -> Vec<f64> {
        let Some(m) = mortar else { return s.to_vec() };
        let (nb, nd) = (m.bem_nodes, m.particles);
        let rows = (s.len() as f64).sqrt().round() as usize;
        let st = rows / (2 * nb);
        let full = Mat::<f64>::from_fn(rows, st * 2 * nd, |r, c| {
            let (br, bc) = (r / (2 * nb), c / (2 * nd));
            let (rr, cc) = (r % (2 * nb), c % (2 * nd));
            if br == bc && rr % 2 == cc % 2 { m.p[(rr / 2) * nd + cc / 2] } else { 0.0 }
        });
        let s = faer::MatRef::from_row_major_slice(s, rows, rows);
        let mut sp = Mat::<f64>::zeros(rows, st * 2 * nd);
        matmul(sp.as_mut(), Accum::Replace, s, full.as_ref(), 1.0, Par::Seq);
        let mut e = Mat::<f64>::zeros(st * 2 * nd, st * 2 * nd);
        matmul(e.as_mut(), Accum::Replace, full.transpose(), sp.as_ref(), 1.0, Par::Seq);
        (0..e.nrows()).flat_map(|i| (0..e.ncols()).map(move |j| (i, j))).map(|(i, j)| e[(i, j)]).collect()
    }

    /// A square of side 2 centred at the origin, clockwise from (-1, -1), with `per_side`
    /// particles per side, jittered along the sides (the projection must not need even spacing).
    fn square(per_side: usize) -> Vec<P2> {
        let corners = [P2::new(-1.0, -1.0), P2::new(-1.0, 1.0), P2::new(1.0, 1.0), P2::new(1.0, -1.0)];
        let mut pts = vec![];
        for k in 0..4 {
            let (a, b) = (corners[k], corners[(k + 1) % 4]);
            for i in 0..per_side {
                let t = if i == 0 {
                    0.0
                } else {
                    (i as f64 + 0.3 * ((i * 7 + k) as f64).sin()) / per_side as f64
                };
                pts.push(a + (b - a) * t);
            }
        }
        pts
    }

    fn circle(n: usize) -> Vec<P2> {
        (0..n)
            .map(|i| {
                let t = -2.0 * std::f64::consts::PI * (i as f64 + 0.2 * (i as f64).cos()) / n as f64;
                P2::new(2.0 * t.cos(), 2.0 * t.sin())
            })
            .collect()
    }

    fn field(pts: &[P2], f: impl Fn(P2) -> [f64; 2]) -> Vec<f64> {
        pts.iter().flat_map(|&p| f(p)).collect()
    }

    fn worst(a: &[f64], b: &[f64]) -> f64 {
        a.iter().zip(b).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max)
    }

    /// Consistent nodal forces of a uniform traction `t` on the closed polyline `pts` (each
    /// node gets half of each adjacent edge).
    fn uniform_traction(pts: &[P2], t: [f64; 2]) -> Vec<f64> {
        let n = pts.len();
        (0..n)
            .flat_map(|i| {
                let l = 0.5 * ((pts[(i + 1) % n] - pts[i]).norm() + (pts[i] - pts[(i + n - 1) % n]).norm());
                [l * t[0], l * t[1]]
            })
            .collect()
    }

    #[test]
    fn rigid_motions_and_a_uniform_traction_pass_the_patch_test_on_a_straight_sided_interface() {
        let fine = square(12);
        for bem_nodes in [24, 12, 8] {
            let (nodes, p) = MortarProjection::on_loop(&fine, bem_nodes).unwrap();
            // The BEM nodes include the corners (equal arc lengths from a corner).
            for motion in
                [|_: P2| [1.5, -0.5], |q: P2| [-q.y, q.x], |q: P2| [0.3 - 2.0 * q.y, -0.7 + 2.0 * q.x]]
            {
                let got = p.to_bem(&field(&fine, motion));
                let want = field(&nodes, motion);
                assert!(
                    worst(&got, &want) < 1e-13,
                    "{bem_nodes} nodes: rigid motion off by {}",
                    worst(&got, &want)
                );
            }
            let t = [2.0, -3.0];
            let got = p.to_particles(&uniform_traction(&nodes, t));
            let want = uniform_traction(&fine, t);
            assert!(worst(&got, &want) < 1e-13, "{bem_nodes} nodes: traction off by {}", worst(&got, &want));
        }
    }

    #[test]
    fn the_transfer_conserves_power_and_a_translation_on_a_curved_interface() {
        let fine = circle(126);
        let (nodes, p) = MortarProjection::on_loop(&fine, 31).unwrap();
        let u: Vec<f64> = (0..2 * 126).map(|i| (i as f64 * 0.37).sin()).collect();
        let f: Vec<f64> = (0..2 * 31).map(|i| (i as f64 * 1.3).cos()).collect();
        let dot = |a: &[f64], b: &[f64]| a.iter().zip(b).map(|(x, y)| x * y).sum::<f64>();
        let (pd, pb) = (dot(&p.to_particles(&f), &u), dot(&f, &p.to_bem(&u)));
        assert!((pd - pb).abs() < 1e-13 * pd.abs().max(1.0), "{pd} vs {pb}");
        let shift = p.to_bem(&field(&fine, |_| [0.25, -1.0]));
        assert!(worst(&shift, &field(&nodes, |_| [0.25, -1.0])) < 1e-14);
        // A rotation: second order in the BEM element length on a curve.
        let errors: Vec<f64> = [31, 63]
            .iter()
            .map(|&nb| {
                let (nodes, p) = MortarProjection::on_loop(&fine, nb).unwrap();
                let rot = |q: P2| [-q.y, q.x];
                worst(&p.to_bem(&field(&fine, rot)), &field(&nodes, rot)) / 2.0
            })
            .collect();
        let order = (errors[0] / errors[1]).log2();
        assert!(errors[0] < 1e-2 && order > 1.7, "rotation errors {errors:?}, order {order}");
    }

    #[test]
    fn expanding_an_operator_is_its_action_through_the_projection() {
        let fine = circle(20);
        let (_, p) = MortarProjection::on_loop(&fine, 7).unwrap();
        for stages in [1, 2] {
            let nb = stages * 14;
            let s: Vec<f64> = (0..nb * nb).map(|i| ((i * 13 % 29) as f64 - 14.0) / 7.0).collect();
            let e = on_particles(Some(&p), &s);
            let nd = stages * 40;
            let u: Vec<f64> = (0..nd).map(|i| (i as f64).cos()).collect();
            let direct: Vec<f64> = (0..nd).map(|i| (0..nd).map(|j| e[i * nd + j] * u[j]).sum()).collect();
            let ub = p.to_bem(&u);
            let su: Vec<f64> = (0..nb).map(|i| (0..nb).map(|j| s[i * nb + j] * ub[j]).sum()).collect();
            assert!(worst(&direct, &p.to_particles(&su)) < 1e-12, "{stages} stages");
        }
    }

    #[test]
    fn the_woodbury_solve_is_the_dense_solve_of_the_projected_matrix() {
        let fine = circle(24);
        let (_, p) = MortarProjection::on_loop(&fine, 9).unwrap();
        for stages in [1, 2] {
            let nb = stages * 18;
            let nd = stages * 48;
            let a: Vec<f64> = (0..nb * nb)
                .map(|i| ((i * 17 % 31) as f64 - 15.0) / 40.0 + if i % (nb + 1) == 0 { 3.0 } else { 0.0 })
                .collect();
            let kd: Vec<f64> = (0..nd).map(|i| 2.0 + (i as f64 * 0.7).sin()).collect();
            let mut k = on_particles(Some(&p), &a);
            for (i, d) in kd.iter().enumerate() {
                k[i * nd + i] += d;
            }
            let dense = DenseLu::factor(faer::MatRef::from_row_major_slice(&k, nd, nd)).unwrap();
            let r: Vec<f64> = (0..nd).map(|i| (i as f64 * 0.3).cos()).collect();
            let want = dense.solve_vec(&r);
            let got = ProjectedSolve::new(&p, &a, kd).unwrap().solve(&p, &r);
            let scale = want.iter().fold(0.0f64, |m, x| m.max(x.abs()));
            assert!(worst(&got, &want) < 1e-12 * scale, "{stages} stages: {}", worst(&got, &want));
        }
    }

    #[test]
    fn too_many_or_too_few_bem_nodes_are_refused() {
        let fine = circle(10);
        assert!(MortarProjection::on_loop(&fine, 11).is_err());
        assert!(MortarProjection::on_loop(&fine, 2).is_err());
    }
}
