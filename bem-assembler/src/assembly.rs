//! Collocation of the boundary integral equation (paper eqs. 30-32, 34-35) at the points of a
//! [`TractionSpace`]: G_ik = int U*(xi_i, x) psi_k(x) dGamma (linear traction shape psi_k of
//! traction node k), H_ij = c_ij + int T*(xi_i, x) phi_j(x) dGamma (linear displacement shape
//! phi_j of node j), at one Laplace parameter s. Layout: traction node k owns columns 2k, 2k+1
//! of G, displacement node j columns 2j, 2j+1 of H, collocation point i rows 2i, 2i+1 (the load
//! direction).
//!
//! G(s) = G_s + int (U*(s) - U_Kelvin) psi and H(s) = H_s + int (T*(s) - T_Kelvin) phi: the
//! differences are bounded and integrated by Gauss rules (split at a collocation point inside
//! an element); the static G_s, H_s are assembled once per geometry (DESIGN §4): on an element
//! through the collocation point the log part of U_Kelvin is integrated analytically and the
//! strongly singular part of T_Kelvin enters through the rigid-body condition
//! (sum_j H_ij = 0 for a bounded domain, I for an exterior one, I / 2 less the surface beyond
//! the mesh for a half-plane, [`crate::half_plane`]) plus, inside an element, the
//! analytic principal value of its linear part. Gauss orders grow as the element comes closer
//! to the collocation point and with |k| L, where k is the largest wave number whose part of the
//! kernels the pair still meets, over the whole CQ contour ([`WaveBound`]): the orders must not
//! change from one s to the next. Each pair's terms are summed over its Gauss points before they
//! are added to G and H (`PairSums`).

use crate::Result;
use crate::cq::Contour;
use crate::half_plane::{surface_rays, surface_tail};
use crate::kernels::{Elastic, LaplaceKernel, PointGeometry, decayed, kelvin};
use crate::mesh::{BoundaryMesh, P2, Region};
use crate::quadrature::{MAX_ORDER, gauss_legendre};
use crate::traction_space::{Collocation, TractionSpace};
use faer::{Mat, c64};
use nalgebra::Matrix2;
use num_complex::Complex64 as C64;
use std::f64::consts::PI;

/// How a collocation point sees an element.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Relation {
    /// Apart.
    Regular,
    /// The point is the element's node at local coordinate 0 or 1.
    AtEnd(f64),
    /// The point is inside the element at local coordinate q.
    Inside(f64),
}

fn relation(ts: &TractionSpace, mesh: &BoundaryMesh, i: usize, e: usize) -> Relation {
    let [a, b] = mesh.elements[e];
    match ts.collocation[i] {
        Collocation::Node(j) if j == a => Relation::AtEnd(0.0),
        Collocation::Node(j) if j == b => Relation::AtEnd(1.0),
        Collocation::InElement { element, q } if element == e => Relation::Inside(q),
        _ => Relation::Regular,
    }
}

/// An element as the integrator sees it: its ends, length and normal, and the nodes of its
/// two linear traction shapes (columns of G) and two displacement shapes (columns of H).
#[derive(Debug, Clone, Copy)]
struct Element {
    pa: P2,
    pb: P2,
    len: f64,
    normal: P2,
    traction: [usize; 2],
    nodes: [usize; 2],
}

impl Element {
    fn of(mesh: &BoundaryMesh, ts: &TractionSpace, e: usize) -> Self {
        let [a, b] = mesh.elements[e];
        let (len, normal) = (mesh.length(e), mesh.normal(e));
        Self {
            pa: mesh.nodes[a],
            pb: mesh.nodes[b],
            len,
            normal,
            traction: ts.element_nodes[e],
            nodes: [a, b],
        }
    }
}

/// An entry of G or H: `f64` for the static operators, `c64` in the Laplace domain, with the
/// scalar type of its kernel blocks.
trait Entry: Copy {
    type Block: Term;
    /// The block scalar 0.
    const ZERO: Self::Block;
    /// `self += b`.
    fn add(&mut self, b: Self::Block);
}

impl Entry for f64 {
    type Block = f64;
    const ZERO: f64 = 0.0;
    fn add(&mut self, b: f64) {
        *self += b;
    }
}

impl Entry for c64 {
    type Block = C64;
    const ZERO: C64 = C64::new(0.0, 0.0);
    fn add(&mut self, b: C64) {
        *self += c64::new(b.re, b.im);
    }
}

/// Adds the 2x2 block `b * w` at block row `row`, block column `col` of `m`.
fn add_block<E: Entry>(m: &mut Mat<E>, row: usize, col: usize, b: &Matrix2<E::Block>, w: f64) {
    for l in 0..2 {
        for c in 0..2 {
            m[(2 * row + l, 2 * col + c)].add(b[(l, c)] * w);
        }
    }
}

/// A scalar of the kernel blocks: summed, and scaled by real weights.
trait Term: nalgebra::Scalar + Copy + std::ops::AddAssign + std::ops::Mul<f64, Output = Self> {}

impl<T: nalgebra::Scalar + Copy + std::ops::AddAssign + std::ops::Mul<f64, Output = T>> Term for T {}

/// The terms of one collocation point and one element summed over the element's Gauss
/// points, then added to G and H once ([`Self::add_to`]): the blocks of G's columns of the
/// element's two traction nodes and of H's columns of its two displacement nodes. Summing
/// here first writes each matrix entry once per element, not once per Gauss point (in the
/// Laplace domain the writes cost as much as the kernels' Bessel functions did).
#[derive(Clone, Copy)]
struct PairSums<B: nalgebra::Scalar> {
    g: [Matrix2<B>; 2],
    h: [Matrix2<B>; 2],
}

impl<B: Term> PairSums<B> {
    fn zero(zero: B) -> Self {
        let z = Matrix2::from_element(zero);
        Self { g: [z; 2], h: [z; 2] }
    }

    /// One Gauss point (q, weight w) of `el`: the kernel blocks `u`, `t` there, times the
    /// shapes 1 - q and q and the element's length.
    fn add_point(&mut self, el: &Element, (q, w): (f64, f64), (u, t): (&Matrix2<B>, &Matrix2<B>)) {
        let shape = [(1.0 - q) * w * el.len, q * w * el.len];
        for ((g, h), &f) in self.g.iter_mut().zip(&mut self.h).zip(&shape) {
            for (sum, &x) in g.iter_mut().zip(u.iter()) {
                *sum += x * f;
            }
            for (sum, &x) in h.iter_mut().zip(t.iter()) {
                *sum += x * f;
            }
        }
    }

    /// Adds the sums to block row `row` of G and H.
    fn add_to<E: Entry<Block = B>>(&self, el: &Element, row: usize, (g, h): (&mut Mat<E>, &mut Mat<E>)) {
        for k in 0..2 {
            add_block(g, row, el.traction[k], &self.g[k], 1.0);
            add_block(h, row, el.nodes[k], &self.h[k], 1.0);
        }
    }

    /// [`Self::add_to`] into G and H held transposed: the same sums added to the same entries,
    /// at block column `row` of G^T and H^T.
    fn add_to_transposed<E: Entry<Block = B>>(
        &self,
        el: &Element,
        row: usize,
        (g_t, h_t): (&mut Mat<E>, &mut Mat<E>),
    ) {
        for k in 0..2 {
            add_block_transposed(g_t, row, el.traction[k], &self.g[k]);
            add_block_transposed(h_t, row, el.nodes[k], &self.h[k]);
        }
    }
}

/// Adds the 2x2 block `b` of block (row, col) of a matrix to `m_t`, its transpose.
fn add_block_transposed<E: Entry>(m_t: &mut Mat<E>, row: usize, col: usize, b: &Matrix2<E::Block>) {
    for l in 0..2 {
        for c in 0..2 {
            m_t[(2 * col + c, 2 * row + l)].add(b[(l, c)]);
        }
    }
}

/// The element integrator of eqs. (30)-(32): adds int_e U(x - xi) psi_k dGamma to G's columns
/// of the element's traction nodes and int_e T(x - xi) phi_j dGamma to H's columns of its
/// displacement nodes, block row `row`. `rule` holds points q in [0, 1] with weights in q; the
/// shapes are 1 - q at the first end and q at the second. `kernel(x - xi, n)` gives the (U, T)
/// blocks: Kelvin's, the Laplace-domain kernels, their difference, or its negative.
fn integrate_element<E: Entry, Fail>(
    el: &Element,
    xi: P2,
    rule: &[(f64, f64)],
    row: usize,
    gh: (&mut Mat<E>, &mut Mat<E>),
    mut kernel: impl FnMut(P2, P2) -> std::result::Result<(Matrix2<E::Block>, Matrix2<E::Block>), Fail>,
) -> std::result::Result<(), Fail> {
    let mut sums = PairSums::zero(E::ZERO);
    for &(q, w) in rule {
        let (u, t) = kernel(el.pa + (el.pb - el.pa) * q - xi, el.normal)?;
        sums.add_point(el, (q, w), (&u, &t));
    }
    sums.add_to(el, row, gh);
    Ok(())
}

/// The largest wave number |k| that each element pair must resolve over a set of Laplace
/// parameters (a CQ contour); it fixes the pair's Gauss orders for all of them.
///
/// Why one order for all s: a rule that gains points as |s| grows makes G(s) and H(s)
/// piecewise in s, with jumps of the size of the quadrature error (about 1e-6 here). The CQ
/// weights of such a function are not those of an analytic one: measured on the 35 cm cavity,
/// sum_i G^(i) X^(k-i) = H^(k) (X the weights of G^-1 H) then fails by 1e-6 |H^(0)| at every k
/// whatever eps, while with orders fixed per pair it fails by sqrt(eps) / 10, as the
/// contour's aliasing predicts.
///
/// Which waves a pair must resolve: the kernels are a P part (k1 = s / c_p) and an S part
/// (k2 = s / c_s), each of size e^{-Re k r} at distance r. A part that has fallen below
/// e^{-[`RESOLVED_DECAY`]} over the pair's distance is integrated with the points the other
/// waves need: its quadrature error is then at most its own size, far below the rule's own
/// error, and the rule is still fixed per pair. This matters for Radau IIA contours, whose
/// largest |s| have small real parts (s Δt = 1 ± i sqrt(11) for radau2 at zeta = -1): with
/// the bound taken at every s that has not decayed to e^-50 (the kernels' own cut-off,
/// `kernels::decayed`), nearly every pair got the points of the largest |k2|.
#[derive(Debug, Clone)]
pub struct WaveBound {
    /// (Re k, largest |k| among the waves with Re k up to this one), by Re k, for the P and
    /// the S wave of every parameter.
    by_decay: Vec<(f64, f64)>,
}

/// Re(k r) beyond which a wave's part of the kernels (of size e^{-Re k r}) no longer sets a
/// pair's Gauss order: e^-23 = 1e-10, four orders below the rule's own error.
pub const RESOLVED_DECAY: f64 = 23.0;

impl WaveBound {
    /// The bound over `frequencies` for `mat`.
    pub fn new(mat: &Elastic, frequencies: impl IntoIterator<Item = C64>) -> Self {
        let (cp, cs) = (mat.c_p(), mat.c_s());
        let mut by_decay: Vec<(f64, f64)> = frequencies
            .into_iter()
            .flat_map(|s| [(s.re / cp, s.norm() / cp), (s.re / cs, s.norm() / cs)])
            .collect();
        by_decay.sort_by(|a, b| a.0.total_cmp(&b.0));
        let mut largest: f64 = 0.0;
        for entry in &mut by_decay {
            largest = largest.max(entry.1);
            entry.1 = largest;
        }
        Self { by_decay }
    }

    /// The bound over the frequencies a CQ contour evaluates.
    pub fn of_contour(mat: &Elastic, contour: &Contour) -> Self {
        Self::new(mat, (0..contour.samples_needed()).flat_map(|l| contour.stage_frequencies(l).s))
    }

    /// Largest |k| among the waves (P or S, at any of the parameters) whose part of the kernels
    /// has not fallen below e^{-RESOLVED_DECAY} over `near`; 0 when none is left.
    pub fn k_within(&self, near: f64) -> f64 {
        let alive = self.by_decay.partition_point(|&(re_k, _)| re_k * near <= RESOLVED_DECAY);
        if alive == 0 { 0.0 } else { self.by_decay[alive - 1].1 }
    }
}

/// The |k| L beyond which a pair's Gauss points stop growing with its wave number: more than
/// three wavelengths on one element, where linear elements carry no wave (they resolve |k| L up
/// to about pi). The samples at those wave numbers are then integrated less accurately, with the
/// rule still fixed per pair, so G(s) and H(s) stay analytic in s. Measured against the uncapped
/// rule (docs/mortar.md, "Assembly"): BEM-only cavity probes move by 1e-9 (0.05 m elements) and
/// 1.4e-7 (0.2 m) of their largest value, the rods' and the coupled cavity's printed errors not
/// at all, and a non-conforming interface of 0.4 m elements assembles 2.3 times faster.
pub const RESOLVED_K_LEN: f64 = 20.0;

/// Quadrature points (q, weight in q) on an element for a relation, at wave number modulus
/// `k` (0: statics): the distance's order plus 0.5 |k| L points, |k| L capped at
/// [`RESOLVED_K_LEN`].
fn rule(rel: Relation, near_over_len: f64, k_len: f64) -> Vec<(f64, f64)> {
    let extra = (0.5 * k_len.min(RESOLVED_K_LEN)).ceil() as usize;
    let seg = |lo: f64, hi: f64, n: usize, out: &mut Vec<(f64, f64)>| {
        let (x, w) = gauss_legendre((n + extra).min(MAX_ORDER));
        out.extend(x.iter().zip(w).map(|(x, w)| (lo + (hi - lo) * x, (hi - lo) * w)));
    };
    let mut out = vec![];
    match rel {
        Relation::Regular => {
            let n = match near_over_len {
                x if x > 4.0 => 4,
                x if x > 2.0 => 6,
                x if x > 1.0 => 8,
                x if x > 0.4 => 10,
                x if x > 0.15 => 14,
                _ => 20,
            };
            seg(0.0, 1.0, n, &mut out);
        }
        Relation::AtEnd(_) => seg(0.0, 1.0, 16, &mut out),
        Relation::Inside(q) => {
            seg(0.0, q, 12, &mut out);
            seg(q, 1.0, 12, &mut out);
        }
    }
    out
}

fn to_c(m: &Matrix2<f64>) -> Matrix2<C64> {
    m.map(|v| C64::new(v, 0.0))
}

/// Static operators of a mesh: G_s (2 traction nodes square) and H_s (2 traction nodes x
/// 2 displacement nodes), with the singular parts treated as the module says.
#[derive(Debug, Clone)]
pub struct StaticOperators {
    /// G_s.
    pub g: Mat<f64>,
    /// H_s.
    pub h: Mat<f64>,
}

/// int_{-a}^{b} ln|x| dx and int_{-a}^{b} x ln|x| dx.
fn log_moments(a: f64, b: f64) -> (f64, f64) {
    let xlx = |x: f64| if x > 0.0 { x * x.ln() } else { 0.0 };
    let x2lx = |x: f64| if x > 0.0 { 0.5 * x * x * x.ln() - 0.25 * x * x } else { 0.0 };
    (xlx(b) - b + xlx(a) - a, x2lx(b) - x2lx(a))
}

/// The static operators of `mesh` on `ts`.
pub fn static_operators(mesh: &BoundaryMesh, ts: &TractionSpace, mat: &Elastic) -> StaticOperators {
    let (n, nt) = (mesh.node_count(), ts.len());
    let nu = mat.poisson();
    let cu = 1.0 / (8.0 * PI * mat.mu * (1.0 - nu));
    let kappa = (1.0 - 2.0 * nu) / (4.0 * PI * (1.0 - nu));
    let mut g = Mat::<f64>::zeros(2 * nt, 2 * nt);
    let mut h = Mat::<f64>::zeros(2 * nt, 2 * n);
    let rays = surface_rays(mesh);
    for i in 0..nt {
        let xi = ts.point(mesh, i);
        let mut own: Option<(usize, f64)> = None;
        for (e, &[a, b]) in mesh.elements.iter().enumerate() {
            let (pa, pb) = (mesh.nodes[a], mesh.nodes[b]);
            let (len, nrm) = (mesh.length(e), mesh.normal(e));
            let tau = (pb - pa) / len;
            let [ta, tb] = ts.element_nodes[e];
            let rel = relation(ts, mesh, i, e);
            match rel {
                Relation::Regular => {
                    let pair_rule = rule(rel, mesh.distance_to_element(e, xi) / len, 0.0);
                    let el = Element::of(mesh, ts, e);
                    let statics = |d, n| Ok::<_, std::convert::Infallible>(kelvin(mat, d, n));
                    let Ok(()) = integrate_element(&el, xi, &pair_rule, i, (&mut g, &mut h), statics);
                }
                Relation::AtEnd(qc) | Relation::Inside(qc) => {
                    // G: analytic. x = distance along tau from the point, on [-A, B].
                    let (a_len, b_len) = (qc * len, (1.0 - qc) * len);
                    let (i0, i1) = log_moments(a_len, b_len);
                    let log_b = (qc * len * i0 + i1) / len; // int ln|x| psi_b
                    let log_a = i0 - log_b;
                    for (tnode, lg) in [(ta, log_a), (tb, log_b)] {
                        let blk = Matrix2::from_fn(|l, c| {
                            let delta = if l == c { 1.0 } else { 0.0 };
                            cu * (-(3.0 - 4.0 * nu) * lg * delta + 0.5 * len * tau[l] * tau[c])
                        });
                        add_block(&mut g, i, tnode, &blk, 1.0);
                    }
                    if let Relation::AtEnd(_) = rel {
                        // The far node of the element: T_s phi is bounded there.
                        let other = if qc == 0.0 { b } else { a };
                        for (q, w) in rule(rel, 0.0, 0.0) {
                            let (_, t) = kelvin(mat, pa + (pb - pa) * q - xi, nrm);
                            let phi = if qc == 0.0 { q } else { 1.0 - q };
                            add_block(&mut h, i, other, &t, phi * w * len);
                        }
                    } else {
                        own = Some((e, qc));
                    }
                }
            }
        }
        // sum_j H_ij of the static operators: 0 (bounded), I (exterior), or I / 2 less the
        // surface beyond the mesh (half-plane, crate::half_plane).
        let free_term = match (mesh.region, &rays) {
            (Region::Bounded, _) => Matrix2::zeros(),
            (Region::Exterior, _) => Matrix2::identity(),
            (Region::HalfPlane, Some(rays)) => Matrix2::identity() * 0.5 - surface_tail(rays, xi, nu),
            (Region::HalfPlane, None) => unreachable!("a half-plane mesh has its two surface ends"),
        };
        let free = |l: usize, c: usize| free_term[(l, c)];
        match (ts.collocation[i], own) {
            (Collocation::Node(j), _) => {
                for l in 0..2 {
                    for c in 0..2 {
                        let off: f64 = (0..n).filter(|&k| k != j).map(|k| h[(2 * i + l, 2 * k + c)]).sum();
                        h[(2 * i + l, 2 * j + c)] = free(l, c) - off;
                    }
                }
            }
            (Collocation::InElement { .. }, Some((e, qc))) => {
                let [a, b] = mesh.elements[e];
                let tau = (mesh.nodes[b] - mesh.nodes[a]) / mesh.length(e);
                let nrm = mesh.normal(e);
                // X = c + PV int_own T_s: from the rigid-body condition.
                let x = Matrix2::from_fn(|l, c| {
                    free(l, c) - (0..n).map(|k| h[(2 * i + l, 2 * k + c)]).sum::<f64>()
                });
                let anti = Matrix2::from_fn(|l, c| kappa * (tau[l] * nrm[c] - tau[c] * nrm[l]));
                add_block(&mut h, i, a, &(x * (1.0 - qc) - anti), 1.0);
                add_block(&mut h, i, b, &(x * qc + anti), 1.0);
            }
            (Collocation::InElement { .. }, None) => {
                unreachable!("a collocation point inside an element sees it")
            }
        }
    }
    StaticOperators { g, h }
}

/// G and H at one Laplace parameter.
#[derive(Debug, Clone)]
pub struct Influence {
    /// G: 2 collocation points x 2 traction nodes (square on the boundary; 2 points x 2
    /// traction nodes for internal points).
    pub g: Mat<c64>,
    /// H: 2 collocation points x 2 displacement nodes.
    pub h: Mat<c64>,
}

/// Assembles G(s) and H(s) from the static operators plus the bounded dynamic remainders;
/// `waves` fixes the Gauss orders (it must hold s, and be the same for every s of a contour).
pub fn assemble(
    mesh: &BoundaryMesh,
    ts: &TractionSpace,
    mat: &Elastic,
    s: C64,
    stat: &StaticOperators,
    waves: &WaveBound,
) -> Result<Influence> {
    let mut one = assemble_many(mesh, ts, mat, &[s], stat, waves)?;
    Ok(one.remove(0))
}

/// [`assemble`] at each of `s` in one pass over the element pairs: a pair's Gauss points,
/// distance and Kelvin blocks do not depend on s, so they are computed once for all of them
/// (a Runge-Kutta contour point has one s per stage; the assembler passes a chunk of contour
/// points). Each s's entries receive their terms in the order [`assemble`] alone adds them,
/// so the result is the same bits. Memory: one G and one H per s, and one more of each while
/// they are turned back from the transposes they are built as.
///
/// Why transposed: a collocation point's sweep over the elements fills its two rows of every
/// s's G and H. Column-major, each 2x2 block touched a cache line of its own per s, and the
/// chunk's matrices (tens of MB) do not stay in cache, so the adds cost as much as a fifth of
/// the assembly (the 2.5 cm rod, radau2). In G^T those rows are two contiguous columns that
/// the sweep writes in order.
pub fn assemble_many(
    mesh: &BoundaryMesh,
    ts: &TractionSpace,
    mat: &Elastic,
    s: &[C64],
    stat: &StaticOperators,
    waves: &WaveBound,
) -> Result<Vec<Influence>> {
    let kernels: Vec<(LaplaceKernel, f64)> =
        s.iter().map(|&s| (LaplaceKernel::new(*mat, s), s.re / mat.c_p())).collect();
    let transposed =
        |m: &Mat<f64>| Mat::<c64>::from_fn(m.ncols(), m.nrows(), |r, c| c64::new(m[(c, r)], 0.0));
    let mut out: Vec<(Mat<c64>, Mat<c64>)> =
        s.iter().map(|_| (transposed(&stat.g), transposed(&stat.h))).collect();
    let mut sums = vec![PairSums::zero(C64::new(0.0, 0.0)); s.len()];
    for i in 0..ts.len() {
        let xi = ts.point(mesh, i);
        for e in 0..mesh.elements.len() {
            let el = Element::of(mesh, ts, e);
            let rel = relation(ts, mesh, i, e);
            let near = mesh.distance_to_element(e, xi);
            let pair_rule = rule(rel, near / el.len, waves.k_within(near) * el.len);
            sums.fill(PairSums::zero(C64::new(0.0, 0.0)));
            for &(q, w) in &pair_rule {
                let d = el.pa + (el.pb - el.pa) * q - xi;
                let (us, tst) = kelvin(mat, d, el.normal);
                let (us, tst) = (to_c(&us), to_c(&tst));
                let geo = PointGeometry::new(mat, d, el.normal);
                for ((kernel, re_k1), sum) in kernels.iter().zip(&mut sums) {
                    // Where the dynamic kernels vanish G, H = static + (0 - static), the static
                    // part integrated as in the other branch, so that nothing jumps at the switch.
                    let (u, t) = if rel == Relation::Regular && decayed(*re_k1, near) {
                        (-us, -tst)
                    } else {
                        let kp = kernel.eval_at(&geo)?;
                        (kp.u - us, kp.t - tst)
                    };
                    sum.add_point(&el, (q, w), (&u, &t));
                }
            }
            for (sum, (g_t, h_t)) in sums.iter().zip(&mut out) {
                sum.add_to_transposed(&el, i, (g_t, h_t));
            }
        }
    }
    Ok(out
        .into_iter()
        .map(|(g_t, h_t)| Influence { g: g_t.transpose().to_owned(), h: h_t.transpose().to_owned() })
        .collect())
}

/// G_int and H_int of eq. (35) for internal points (C = I): u(p) = G_int t - H_int u.
pub fn internal(
    mesh: &BoundaryMesh,
    ts: &TractionSpace,
    mat: &Elastic,
    s: C64,
    points: &[P2],
    waves: &WaveBound,
) -> Result<Influence> {
    let (n, nt, np) = (mesh.node_count(), ts.len(), points.len());
    let kernel = LaplaceKernel::new(*mat, s);
    let mut g = Mat::<c64>::zeros(2 * np, 2 * nt);
    let mut h = Mat::<c64>::zeros(2 * np, 2 * n);
    for (p, &xi) in points.iter().enumerate() {
        for e in 0..mesh.elements.len() {
            let el = Element::of(mesh, ts, e);
            let near = mesh.distance_to_element(e, xi);
            let pair_rule = rule(Relation::Regular, near / el.len, waves.k_within(near) * el.len);
            let laplace = |d, n| kernel.eval(d, n).map(|kp| (kp.u, kp.t));
            integrate_element(&el, xi, &pair_rule, p, (&mut g, &mut h), laplace)?;
        }
    }
    Ok(Influence { g, h })
}

/// N of eq. (37): equivalent nodal forces of the linear tractions (virtual work),
/// N_jk = t_h int phi_j psi_k dGamma, the consistent "mass" matrix of each element,
/// L t_h [1/3 1/6; 1/6 1/3]. 2 displacement nodes x 2 traction nodes.
pub fn traction_to_force(mesh: &BoundaryMesh, ts: &TractionSpace, thickness: f64) -> Mat<f64> {
    let mut m = Mat::<f64>::zeros(2 * mesh.node_count(), 2 * ts.len());
    for (e, &[a, b]) in mesh.elements.iter().enumerate() {
        let [ta, tb] = ts.element_nodes[e];
        let l = mesh.length(e) * thickness;
        for (node, tnode, w) in [(a, ta, l / 3.0), (a, tb, l / 6.0), (b, ta, l / 6.0), (b, tb, l / 3.0)] {
            m[(2 * node, 2 * tnode)] += w;
            m[(2 * node + 1, 2 * tnode + 1)] += w;
        }
    }
    m
}

#[cfg(test)]
mod tests {
    use super::*;

    /// max |H u - G t| / max |G t| for fields given at displacement nodes and traction nodes.
    fn residual(
        mesh: &BoundaryMesh,
        mat: &Elastic,
        s: C64,
        u: &dyn Fn(P2) -> P2,
        t: &dyn Fn(P2, P2) -> P2,
    ) -> f64 {
        let ts = TractionSpace::new(mesh);
        let stat = static_operators(mesh, &ts, mat);
        let inf = assemble(mesh, &ts, mat, s, &stat, &WaveBound::new(mat, [s])).unwrap();
        let n = mesh.node_count();
        let uvec = Mat::<c64>::from_fn(2 * n, 1, |r, _| c64::new(u(mesh.nodes[r / 2])[r % 2], 0.0));
        let tvec = Mat::<c64>::from_fn(2 * ts.len(), 1, |r, _| {
            let k = r / 2;
            let e = ts.owner[k];
            let [a, b] = mesh.elements[e];
            // The traction node's position: the element end it sits at.
            let at = if ts.element_nodes[e][0] == k { mesh.nodes[a] } else { mesh.nodes[b] };
            c64::new(t(at, mesh.normal(e))[r % 2], 0.0)
        });
        let lhs = &inf.h * &uvec;
        let rhs = &inf.g * &tvec;
        let err = (0..lhs.nrows()).map(|r| (lhs[(r, 0)] - rhs[(r, 0)]).norm()).fold(0.0, f64::max);
        let scale = (0..rhs.nrows()).map(|r| rhs[(r, 0)].norm()).fold(0.0, f64::max);
        err / scale
    }

    #[test]
    fn the_element_integrator_gives_the_moments_of_the_linear_shapes() {
        // Kernel blocks U = I, T = x-component of the distance times I: G gets int psi_k = L/2
        // per traction node, H gets int (x - xi) phi_j = L^2 (1/6, 1/3) along x from the first end.
        let el = Element {
            pa: P2::new(0.0, 0.0),
            pb: P2::new(2.0, 0.0),
            len: 2.0,
            normal: P2::new(0.0, -1.0),
            traction: [1, 2],
            nodes: [0, 2],
        };
        let (mut g, mut h) = (Mat::<f64>::zeros(2, 6), Mat::<f64>::zeros(2, 6));
        let rule: Vec<(f64, f64)> = {
            let (x, w) = gauss_legendre(4);
            x.iter().copied().zip(w.iter().copied()).collect()
        };
        let blocks =
            |d: P2, _| Ok::<_, std::convert::Infallible>((Matrix2::identity(), Matrix2::identity() * d.x));
        let Ok(()) = integrate_element(&el, P2::zeros(), &rule, 0, (&mut g, &mut h), blocks);
        let close = |a: f64, b: f64| (a - b).abs() < 1e-14;
        for (col, want) in [(0, 0.0), (2, 1.0), (4, 1.0)] {
            assert!(
                close(g[(0, col)], want) && close(g[(1, col + 1)], want) && g[(0, col + 1)] == 0.0,
                "G col {col}"
            );
        }
        for (col, want) in [(0, 4.0 / 6.0), (2, 0.0), (4, 4.0 / 3.0)] {
            assert!(close(h[(0, col)], want) && close(h[(1, col + 1)], want), "H col {col}: {}", h[(0, col)]);
        }
    }

    #[test]
    fn uniform_stress_passes_the_patch_test_in_the_static_limit() {
        // u = eps x, sigma = lambda tr(eps) I + 2 mu eps: exact in the discrete spaces (linear
        // u, piecewise-constant t with double nodes at the corners), so H u = G t to
        // quadrature accuracy, at smooth nodes and at the corners' collocation points alike.
        let mat = Elastic::from_young(1.0e5, 0.3, 1000.0);
        let mesh = BoundaryMesh::rectangle(0.0, 2.0, 0.5, 0.1, ["b", "r", "t", "l"]).unwrap();
        let (exx, eyy, exy) = (1e-3, -4e-4, 2.5e-4);
        let u = |p: P2| P2::new(exx * p.x + exy * p.y, exy * p.x + eyy * p.y);
        let tr = exx + eyy;
        let (sxx, syy, sxy) =
            (mat.lambda * tr + 2.0 * mat.mu * exx, mat.lambda * tr + 2.0 * mat.mu * eyy, 2.0 * mat.mu * exy);
        let t = |_: P2, n: P2| P2::new(sxx * n.x + sxy * n.y, sxy * n.x + syy * n.y);
        let r = residual(&mesh, &mat, C64::new(1e-7, 0.0), &u, &t);
        eprintln!("patch test: residual {r:e} relative");
        assert!(r < 1e-7, "patch test residual {r:e}");
    }

    #[test]
    fn static_cavity_solution_satisfies_the_exterior_equation_at_second_order() {
        // Pressure p in a cavity of radius a: u = p a^2 / (2 mu r) e_r, traction on the wall
        // (normal into the cavity) t = p e_r.
        let mat = Elastic::from_young(1.0e5, 0.25, 1000.0);
        let p = 1.0e3;
        let u = |x: P2| x * (p / (2.0 * mat.mu * x.norm_squared()));
        let t = |x: P2, _: P2| x.normalize() * p;
        let errs: Vec<f64> = [0.2, 0.1, 0.05]
            .iter()
            .map(|&h| {
                residual(
                    &BoundaryMesh::circle_exterior(1.0, h, "inner").unwrap(),
                    &mat,
                    C64::new(1e-7, 0.0),
                    &u,
                    &t,
                )
            })
            .collect();
        let order = (errs[1] / errs[2]).log2();
        eprintln!("static cavity residuals {errs:?}, order {order:.2}");
        assert!(errs[2] < 1e-2 && order > 1.5, "relative residuals {errs:?}, order {order}");
    }

    #[test]
    fn gauss_points_grow_with_the_wave_number_up_to_the_resolved_k_len() {
        // A far pair (4 points) gains ceil(|k| L / 2), up to |k| L = RESOLVED_K_LEN; an element
        // through the point gains as many on each side.
        for (k_len, extra) in [(0.0, 0), (3.0, 2), (19.5, 10), (20.0, 10), (37.0, 10), (1e4, 10)] {
            assert_eq!(rule(Relation::Regular, 5.0, k_len).len(), 4 + extra, "|k| L = {k_len}");
            assert_eq!(rule(Relation::Inside(0.3), 0.0, k_len).len(), 2 * (12 + extra), "|k| L = {k_len}");
        }
    }

    #[test]
    fn wave_bound_is_the_largest_wave_number_whose_part_has_not_decayed_over_the_distance() {
        let mat = Elastic::from_young(1.0e5, 0.0, 1000.0);
        let (cp, cs) = (mat.c_p(), mat.c_s());
        // A damped high s, an oscillating one with a small real part (a Radau IIA stage), a
        // small one.
        let freqs = [C64::new(1000.0, 0.0), C64::new(10.0, 500.0), C64::new(2.0, 1.0)];
        let w = WaveBound::new(&mat, freqs);
        let at = |re: f64, cut: f64| RESOLVED_DECAY / (re / cut);
        // Close by, every wave counts: the S wave of the largest |s|.
        assert_eq!(w.k_within(0.0), 1000.0 / cs);
        // Beyond the S wave of s = 1000, its P wave; beyond that, the oscillating s's S wave
        // (Re k2 r = 0.14 there), although s = 1000's P part is still above e^-50.
        assert_eq!(w.k_within(0.99 * at(1000.0, cp)), 1000.0 / cp);
        assert_eq!(w.k_within(1.01 * at(1000.0, cp)), freqs[1].norm() / cs);
        assert!(!decayed(1000.0 / cp, 1.01 * at(1000.0, cp)));
        // Then its P wave, then the small s's S and P waves, then nothing.
        assert_eq!(w.k_within(1.01 * at(10.0, cs)), freqs[1].norm() / cp);
        assert_eq!(w.k_within(1.01 * at(10.0, cp)), freqs[2].norm() / cs);
        assert_eq!(w.k_within(1.01 * at(2.0, cs)), freqs[2].norm() / cp);
        assert_eq!(w.k_within(1.01 * at(2.0, cp)), 0.0);
    }

    #[test]
    fn g_has_no_spurious_mode_at_high_frequency_on_even_meshes() {
        // Constant tractions collocated at nodes make G singular at high |s| L / c on meshes
        // with an even number of elements (alternating tractions); linear tractions do not.
        let mat = Elastic::from_young(1.0e5, 0.0, 1000.0);
        let mesh = BoundaryMesh::circle_exterior(1.0, 0.05, "inner").unwrap();
        assert_eq!(mesh.node_count() % 2, 0);
        let ts = TractionSpace::new(&mesh);
        let stat = static_operators(&mesh, &ts, &mat);
        for s in [C64::new(19.4, 0.0), C64::new(1000.0, 1000.0), C64::new(4000.0, 0.0)] {
            let g = assemble(&mesh, &ts, &mat, s, &stat, &WaveBound::new(&mat, [s])).unwrap().g;
            let sv = faer::linalg::solvers::Svd::new(g.as_ref()).unwrap();
            let sigma = sv.S();
            let ratio = sigma[sigma.dim() - 1].re / sigma[0].re;
            assert!(ratio > 1e-3, "s {s}: smallest / largest singular value {ratio:e}");
        }
    }
    #[test]
    fn one_pass_at_several_s_gives_the_bits_of_each_s_alone() {
        // s of a contour: one small (no pair decayed), one large (far pairs decayed: the
        // static branch), Gauss orders fixed by all three as in an assembly.
        let mat = Elastic::from_young(1.0e5, 0.25, 1000.0);
        let mesh = BoundaryMesh::circle_exterior(1.0, 0.2, "inner").unwrap();
        let ts = TractionSpace::new(&mesh);
        let stat = static_operators(&mesh, &ts, &mat);
        let s = [C64::new(2.0, 1.0), C64::new(3000.0, -500.0), C64::new(40.0, 90.0)];
        let waves = WaveBound::new(&mat, s);
        assert!(decayed(s[1].re / mat.c_p(), 1.5) && !decayed(s[0].re / mat.c_p(), 2.0));
        let together = assemble_many(&mesh, &ts, &mat, &s, &stat, &waves).unwrap();
        for (k, &sk) in s.iter().enumerate() {
            let alone = assemble(&mesh, &ts, &mat, sk, &stat, &waves).unwrap();
            let bits = |m: &Mat<c64>| {
                (0..m.nrows())
                    .flat_map(|r| (0..m.ncols()).map(move |c| (r, c)))
                    .map(|rc| (m[rc].re.to_bits(), m[rc].im.to_bits()))
                    .collect::<Vec<_>>()
            };
            assert!(
                bits(&together[k].g) == bits(&alone.g) && bits(&together[k].h) == bits(&alone.h),
                "s {sk}"
            );
        }
    }
}
