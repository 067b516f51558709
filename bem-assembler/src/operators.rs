//! The time-domain operators of a BEM region: CQ weights of G, H (paper path) and of the
//! Laplace-domain condensed forms (fast path, DESIGN §5), assembled frequency by frequency.
//!
//! At each CQ frequency s_l: G(s), H(s) (eq. 34's kernels), the dynamic stiffness
//! S(s) = N G(s)^-1 H(s) that maps nodal displacements to equivalent nodal forces
//! (eqs. 37-38 before the time discretisation), and the probe transfer
//! P(s) = G_int G^-1 H - H_int (eq. 35 with t = G^-1 H u) from boundary displacements to
//! internal-point displacements. One FFT per entry turns the samples into weights. The
//! frequencies are independent and assembled in parallel; each is sequential inside, so the
//! result does not depend on the thread count.

use crate::Result;
use crate::assembly::{StaticOperators, WaveBound, assemble, internal, static_operators, traction_to_force};
use crate::cq::Contour;
use crate::kernels::Elastic;
use crate::linalg::DenseLu;
use crate::mesh::{BoundaryMesh, P2};
use crate::traction_space::TractionSpace;
use faer::{Mat, c64};
use num_complex::Complex64 as C64;
use rayon::prelude::{IntoParallelIterator, ParallelIterator};
use rustfft::FftPlanner;
use std::ops::Range;

pub use crate::history::Stack;

/// Which operators to build.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Wanted {
    /// G^(k), H^(k) stacks (the paper path).
    pub g_and_h: bool,
}

/// The CQ operators of one BEM region.
#[derive(Debug, Clone)]
pub struct Operators {
    /// The contour they were built on.
    pub contour: Contour,
    /// S^(k): nodal displacements -> equivalent nodal forces, 2n x 2n.
    pub stiffness: Stack,
    /// P^(k): nodal displacements -> internal-point displacements, 2p x 2n.
    pub probes: Stack,
    /// G^(k) (2nt x 2nt, nt traction nodes) and H^(k) (2nt x 2n), when asked for.
    pub g_and_h: Option<(Stack, Stack)>,
    /// N, 2n x 2nt, row-major.
    pub traction_to_force: Vec<f64>,
    /// A fast history's tails of S and P (their stacks then hold the near window only).
    pub tails: Option<crate::history_tail::OperatorTails>,
}

/// The Laplace-domain operators at one contour point (stage blocks for a Runge-Kutta scheme):
/// what a part file of a distributed assembly holds, before the FFT turns them into weights.
#[derive(Debug, Clone, PartialEq)]
pub struct Sample {
    /// S(s): displacements -> equivalent nodal forces (condensed onto the interface when the
    /// target has a condensation).
    pub s: Mat<c64>,
    /// P(s): displacements -> internal-point displacements.
    pub p: Mat<c64>,
    /// G(s), H(s) of the whole boundary (paper path), when asked for.
    pub gh: Option<(Mat<c64>, Mat<c64>)>,
}

/// The geometry-only data every frequency needs.
struct Geometry<'a> {
    mesh: &'a BoundaryMesh,
    ts: TractionSpace,
    stat: StaticOperators,
    n_mat: Mat<c64>,
    points: &'a [P2],
    /// Where each point lies on a half-plane's free surface (element, local coordinate).
    on_surface: Vec<Option<(usize, f64)>>,
    /// The points not on it, whose rows come from eq. (35).
    inner: Vec<P2>,
    waves: WaveBound,
}

impl<'a> Geometry<'a> {
    /// Traction space, static operators, N of `mesh` and the Gauss orders for `contour`; N
    /// also as a real matrix.
    fn new(
        mesh: &'a BoundaryMesh,
        mat: &Elastic,
        thickness: f64,
        points: &'a [P2],
        contour: &Contour,
    ) -> (Self, Mat<f64>) {
        let ts = TractionSpace::new(mesh);
        let stat = static_operators(mesh, &ts, mat);
        let n_real = traction_to_force(mesh, &ts, thickness);
        let n_mat = Mat::<c64>::from_fn(n_real.nrows(), n_real.ncols(), |i, j| c64::new(n_real[(i, j)], 0.0));
        let on_surface: Vec<_> = points.iter().map(|&q| mesh.surface_point(q)).collect();
        let inner = points.iter().zip(&on_surface).filter(|(_, on)| on.is_none()).map(|(&q, _)| q).collect();
        let waves = WaveBound::of_contour(mat, contour);
        (Self { mesh, ts, stat, n_mat, points, on_surface, inner, waves }, n_real)
    }
}

fn sample(geo: &Geometry<'_>, mat: &Elastic, s: C64, want: Wanted) -> Result<Sample> {
    let (mesh, ts, n_mat) = (geo.mesh, &geo.ts, &geo.n_mat);
    let inf = assemble(mesh, ts, mat, s, &geo.stat, &geo.waves)?;
    let lu = DenseLu::factor(inf.g.as_ref())?;
    let g_inv_h = lu.solve(inf.h.as_ref()); // tractions per unit nodal displacement
    let stiff = n_mat * &g_inv_h;
    let p = probe_transfer(geo, mat, s, &g_inv_h)?;
    Ok(Sample { s: stiff, p, gh: want.g_and_h.then_some((inf.g, inf.h)) })
}

/// Probe displacements per unit nodal displacement at `s`, rows (x, y) per point: eq. (35),
/// G_int G^-1 H - H_int, for internal points; the element's linear interpolation for points on
/// a half-plane's free surface (where eq. (35) becomes the boundary equation itself).
fn probe_transfer(geo: &Geometry<'_>, mat: &Elastic, s: C64, g_inv_h: &Mat<c64>) -> Result<Mat<c64>> {
    let mesh = geo.mesh;
    let from_kernels = if geo.inner.is_empty() {
        Mat::zeros(0, 2 * mesh.node_count())
    } else {
        let int = internal(mesh, &geo.ts, mat, s, &geo.inner, &geo.waves)?;
        &int.g * g_inv_h - &int.h
    };
    if geo.inner.len() == geo.points.len() {
        return Ok(from_kernels);
    }
    let mut p = Mat::<c64>::zeros(2 * geo.points.len(), 2 * mesh.node_count());
    let mut k = 0;
    for (i, on) in geo.on_surface.iter().enumerate() {
        if let &Some((e, t)) = on {
            let [a, b] = mesh.elements[e];
            for c in 0..2 {
                p[(2 * i + c, 2 * a + c)] += c64::new(1.0 - t, 0.0);
                p[(2 * i + c, 2 * b + c)] += c64::new(t, 0.0);
            }
        } else {
            for c in 0..2 {
                for j in 0..p.ncols() {
                    p[(2 * i + c, j)] = from_kernels[(2 * k + c, j)];
                }
            }
            k += 1;
        }
    }
    Ok(p)
}

/// Weights of every entry of a matrix-valued function from its samples (l = 0..=L/2).
fn to_stack(contour: &Contour, samples: &[&Mat<c64>]) -> Stack {
    let (rows, cols) = (samples[0].nrows(), samples[0].ncols());
    let steps = contour.steps + 1;
    let entries: Vec<Vec<f64>> = (0..rows * cols)
        .into_par_iter()
        .map_init(
            || (FftPlanner::new(), Vec::new()),
            |(planner, scratch), idx| {
                let (i, j) = (idx / cols, idx % cols);
                let v: Vec<C64> = samples.iter().map(|m| C64::new(m[(i, j)].re, m[(i, j)].im)).collect();
                contour.weights(&v, planner, scratch)
            },
        )
        .collect();
    let mut data = vec![0.0; steps * rows * cols];
    for (idx, w) in entries.iter().enumerate() {
        for (k, &x) in w.iter().enumerate() {
            data[k * rows * cols + idx] = x;
        }
    }
    Stack { rows, cols, data }
}

fn g_and_h_stacks(contour: &Contour, samples: &[Sample], want: Wanted) -> Option<(Stack, Stack)> {
    want.g_and_h.then(|| {
        let g: Vec<&Mat<c64>> = samples.iter().filter_map(|x| x.gh.as_ref().map(|gh| &gh.0)).collect();
        let h: Vec<&Mat<c64>> = samples.iter().filter_map(|x| x.gh.as_ref().map(|gh| &gh.1)).collect();
        (to_stack(contour, &g), to_stack(contour, &h))
    })
}

/// `f` at the distinct CQ frequencies of contour points `range`, in parallel (each call sequential inside, so the result
/// does not depend on the thread count); `progress` gets the number of contour points done.
/// A Runge-Kutta scheme evaluates `f` at each stage's s_k of a point and combines them into
/// the stage blocks K(Delta(zeta) / Δt) ([`stage_blocks`]).
fn sample_all(
    contour: &Contour,
    range: Range<usize>,
    progress: &(dyn Fn(usize) + Sync),
    f: impl Fn(C64) -> Result<Sample> + Sync,
) -> Result<Vec<Sample>> {
    let done = std::sync::atomic::AtomicUsize::new(0);
    range
        .into_par_iter()
        .map(|l| {
            let r = if contour.method.stages() == 1 {
                f(contour.frequency(l))
            } else {
                let freqs = contour.stage_frequencies(l);
                let at: Vec<Sample> = freqs.s.iter().map(|&s| f(s)).collect::<Result<_>>()?;
                Ok(stage_blocks(&freqs, &at))
            };
            progress(done.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1);
            r
        })
        .collect()
}

/// The stage blocks of one contour point: entry (i rows + a, j cols + b) of the result is
/// sum_k V_ik K(s_k)_ab V^-1_kj, for S and P (G, H are not built for Runge-Kutta schemes).
fn stage_blocks(freqs: &crate::cq::StageFrequencies, at: &[Sample]) -> Sample {
    let st = freqs.s.len();
    let block = |pick: &dyn Fn(&Sample) -> &Mat<c64>| {
        let (rows, cols) = (pick(&at[0]).nrows(), pick(&at[0]).ncols());
        Mat::<c64>::from_fn(st * rows, st * cols, |r, c| {
            let (i, a, j, b) = (r / rows.max(1), r % rows.max(1), c / cols.max(1), c % cols.max(1));
            // At most 3 stages: the values of entry (a, b) at each s_k, on the stack.
            let mut vals = [C64::new(0.0, 0.0); 3];
            for (k, x) in at.iter().enumerate() {
                let v = pick(x)[(a, b)];
                vals[k] = C64::new(v.re, v.im);
            }
            let v = freqs.combine(i, j, &vals[..st]);
            c64::new(v.re, v.im)
        })
    };
    Sample { s: block(&|x| &x.s), p: block(&|x| &x.p), gh: None }
}

/// The weight stacks of the per-frequency samples; `cols` is the column count of S and P
/// (all boundary DOFs, or the interface DOFs when condensed).
fn finish(contour: &Contour, samples: &[Sample], cols: usize, want: Wanted, n_real: &Mat<f64>) -> Operators {
    let cols = cols * contour.method.stages();
    let stiffness = to_stack(contour, &samples.iter().map(|x| &x.s).collect::<Vec<_>>());
    let probes = if samples[0].p.nrows() == 0 {
        Stack { rows: 0, cols, data: vec![] }
    } else {
        to_stack(contour, &samples.iter().map(|x| &x.p).collect::<Vec<_>>())
    };
    let g_and_h = g_and_h_stacks(contour, samples, want);
    let traction_to_force = (0..n_real.nrows())
        .flat_map(|i| (0..n_real.ncols()).map(move |j| (i, j)))
        .map(|(i, j)| n_real[(i, j)])
        .collect();
    Operators { contour: *contour, stiffness, probes, g_and_h, traction_to_force, tails: None }
}

/// The paper path's G^(k), H^(k) are stepped by a multistep march only: a Runge-Kutta scheme
/// builds S^(k) and P^(k) alone.
pub fn runge_kutta_wants(contour: &Contour, want: Wanted) -> Wanted {
    Wanted { g_and_h: want.g_and_h && contour.method.stages() == 1 }
}

/// Interface condensation (DESIGN §5, fast path): which boundary nodes are coupled to the DEM
/// and which are held fixed; the others are traction-free and are eliminated.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Condensation {
    /// Interface nodes, in the order of the condensed degrees of freedom.
    pub interface: Vec<usize>,
    /// Fixed nodes (displacement zero).
    pub fixed: Vec<usize>,
}

/// What an assembly samples: a boundary with its material, thickness, contour and internal
/// probe points, and for a coupled case the condensation onto the interface.
#[derive(Debug, Clone, Copy)]
pub struct Target<'a> {
    /// The boundary mesh.
    pub mesh: &'a BoundaryMesh,
    /// Its material.
    pub material: &'a Elastic,
    /// Thickness t_h, m.
    pub thickness: f64,
    /// The CQ contour.
    pub contour: &'a Contour,
    /// Internal probe points.
    pub points: &'a [P2],
    /// Interface condensation (coupled cases); `None`: S and P of all boundary DOFs.
    pub condensation: Option<&'a Condensation>,
}

impl Target<'_> {
    /// The operators, assembled in one process: [`Self::samples`] of every contour point, then
    /// [`Self::operators`]; `progress` is called with the number of contour points done.
    pub fn build(&self, want: Wanted, progress: &(dyn Fn(usize) + Sync)) -> Result<Operators> {
        let samples = self.samples(want, 0..self.contour.samples_needed(), progress)?;
        Ok(self.operators(want, &samples))
    }

    /// The samples of contour points `range` (a slice of `0..contour.samples_needed()`; a
    /// distributed assembly samples one slice per part).
    ///
    /// Condensed (DESIGN §5, fast path): S_c = S_II - S_IF S_FF^-1 S_FI and the probe transfer
    /// P_c = P_I - P_F S_FF^-1 S_FI (interface displacements -> internal points), per
    /// frequency, so that the runner steps interface-sized operators only. With
    /// `want.g_and_h` the uncondensed G(s), H(s) of the whole boundary come too (paper path).
    pub fn samples(
        &self,
        want: Wanted,
        range: Range<usize>,
        progress: &(dyn Fn(usize) + Sync),
    ) -> Result<Vec<Sample>> {
        let want = runge_kutta_wants(self.contour, want);
        let (geo, _) = Geometry::new(self.mesh, self.material, self.thickness, self.points, self.contour);
        let mat = self.material;
        let Some(cond) = self.condensation else {
            return sample_all(self.contour, range, progress, |s| sample(&geo, mat, s, want));
        };
        let mesh = self.mesh;
        let dofs = |nodes: &[usize]| nodes.iter().flat_map(|&k| [2 * k, 2 * k + 1]).collect::<Vec<usize>>();
        let idof = dofs(&cond.interface);
        let mut held = vec![false; mesh.node_count()];
        for &k in cond.interface.iter().chain(&cond.fixed) {
            held[k] = true;
        }
        let fdof = dofs(&(0..mesh.node_count()).filter(|&k| !held[k]).collect::<Vec<_>>());
        sample_all(self.contour, range, progress, |freq| {
            let smp = sample(&geo, mat, freq, want)?;
            let pick = |m: &Mat<c64>, rows: &[usize], cols: &[usize]| {
                Mat::<c64>::from_fn(rows.len(), cols.len(), |i, j| m[(rows[i], cols[j])])
            };
            let all_p: Vec<usize> = (0..smp.p.nrows()).collect();
            let (s_ii, p_i) = (pick(&smp.s, &idof, &idof), pick(&smp.p, &all_p, &idof));
            let (s, p) = if fdof.is_empty() {
                (s_ii, p_i)
            } else {
                let lu = DenseLu::factor(pick(&smp.s, &fdof, &fdof).as_ref())?;
                let x = lu.solve(pick(&smp.s, &fdof, &idof).as_ref()); // S_FF^-1 S_FI
                (&s_ii - pick(&smp.s, &idof, &fdof) * &x, &p_i - pick(&smp.p, &all_p, &fdof) * &x)
            };
            Ok(Sample { s, p, gh: smp.gh })
        })
    }

    /// The weight stacks of the samples of every contour point, in order (one FFT per entry).
    pub fn operators(&self, want: Wanted, samples: &[Sample]) -> Operators {
        let want = runge_kutta_wants(self.contour, want);
        let n_real = traction_to_force(self.mesh, &TractionSpace::new(self.mesh), self.thickness);
        let cols = self.condensation.map_or(2 * self.mesh.node_count(), |c| 2 * c.interface.len());
        finish(self.contour, samples, cols, want, &n_real)
    }
}
