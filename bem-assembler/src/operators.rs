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
use crate::assembly::{
    Influence, StaticOperators, WaveBound, assemble_many, internal, static_operators, traction_to_force,
};
use crate::cq::Contour;
use crate::kernels::Elastic;
use crate::linalg::DenseLu;
use crate::mesh::{BoundaryMesh, P2};
use crate::traction_space::TractionSpace;
use faer::{Mat, c64};
use num_complex::Complex64 as C64;
use rayon::prelude::{
    IndexedParallelIterator, IntoParallelRefMutIterator, ParallelIterator, ParallelSlice, ParallelSliceMut,
};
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
    /// The response to the loads on the BEM side of a coupled case, when it has any.
    pub loads: Option<LoadResponse>,
}

impl Operators {
    /// Lags of a direct stack that a march of the contour's N steps reads
    /// ([`crate::cq::CqScheme::lags_read`]; a fast history's window is shorter).
    pub fn lags_read(&self) -> usize {
        self.contour.method.lags_read(self.contour.steps)
    }

    /// S^(k), the lags a march reads.
    pub fn stiffness_view(&self) -> crate::history::StackView<'_> {
        self.stiffness.view().first(self.lags_read())
    }

    /// P^(k), the lags a march reads.
    pub fn probes_view(&self) -> crate::history::StackView<'_> {
        self.probes.view().first(self.lags_read())
    }

    /// S^(k) as the march sums it: the stack, or a single-precision history's f32 window with
    /// lag 0 in f64 beside it.
    pub fn history_weights(&self) -> crate::history::StackRef<'_> {
        match self.tails.as_ref().and_then(|t| t.single.as_ref()) {
            Some(w) => {
                crate::history::StackRef::F32 { lags: w.window.view(), lag0: self.stiffness.view().matrix(0) }
            }
            None => self.stiffness_view().into(),
        }
    }

    /// The tails of S and P of a fast or decimated history (S's coarse samples in f32 for a
    /// single-precision one).
    pub fn tail_views(&self) -> Option<(crate::history::TailView<'_>, crate::history::TailView<'_>)> {
        self.tails.as_ref().map(|t| {
            let mut s = t.stiffness.tail.view();
            if let Some(w) = &t.single {
                s.coefficients = crate::history::StackRef::F32 { lags: w.coarse.view(), lag0: &[] };
            }
            (s, t.probes.tail.view())
        })
    }
}

/// The response of a coupled case's BEM region to the loads on its free surface (issue 14),
/// with the interface held at rest: for load l of unit nodal forces b_l on the free DOFs F,
/// u_F = S_FF^-1 b_l, so the interface force is L_l(s) = S_IF S_FF^-1 b_l and the probes move
/// by Q_l(s) = P_F S_FF^-1 b_l. The interface equation becomes f_I = S_c u_I + L p (p the
/// loads' magnitude times history), and the probes u = P_c u_I + Q p: the runner adds the
/// convolutions of L^(k) and Q^(k) with the loads to the history sums. Stage blocks for a
/// Runge-Kutta scheme, as S and P.
#[derive(Debug, Clone, PartialEq)]
pub struct LoadResponse {
    /// L^(k): 2m x loads (st 2m x st loads with stages), every lag 0..=N.
    pub stiffness: Stack,
    /// Q^(k): 2p x loads, every lag.
    pub probes: Stack,
}

/// The Laplace-domain operators at one contour point (stage blocks for a Runge-Kutta scheme):
/// what a part file of a distributed assembly holds, before the FFT turns them into weights.
#[derive(Debug, Clone, PartialEq)]
pub struct Sample {
    /// S(s): displacements -> equivalent nodal forces (condensed onto the interface when the
    /// target has a condensation), followed by the columns of L(s) ([`LoadResponse`]) when it
    /// has loads (in each stage block).
    pub s: Mat<c64>,
    /// P(s): displacements -> internal-point displacements, followed by the columns of Q(s).
    pub p: Mat<c64>,
    /// G(s), H(s) of the whole boundary (paper path), when asked for.
    pub gh: Option<(Mat<c64>, Mat<c64>)>,
}

/// The geometry-only data every frequency needs.
struct Geometry<'a> {
    mesh: &'a BoundaryMesh,
    ts: TractionSpace,
    stat: StaticOperators,
    /// N by rows: (column, value) of each nonzero (at most four per row: N couples a node with
    /// the traction nodes of its two elements).
    n_rows: Vec<Vec<(usize, f64)>>,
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
        let n_rows = (0..n_real.nrows())
            .map(|i| {
                (0..n_real.ncols()).filter(|&j| n_real[(i, j)] != 0.0).map(|j| (j, n_real[(i, j)])).collect()
            })
            .collect();
        let on_surface: Vec<_> = points.iter().map(|&q| mesh.surface_point(q)).collect();
        let inner = points.iter().zip(&on_surface).filter(|(_, on)| on.is_none()).map(|(&q, _)| q).collect();
        let waves = WaveBound::of_contour(mat, contour);
        (Self { mesh, ts, stat, n_rows, points, on_surface, inner, waves }, n_real)
    }
}

/// The sample at s of G(s), H(s) (`inf`, from [`assemble_many`]).
fn sample(geo: &Geometry<'_>, mat: &Elastic, s: C64, inf: Influence, want: Wanted) -> Result<Sample> {
    let lu = DenseLu::factor(inf.g.as_ref())?;
    let g_inv_h = lu.solve(inf.h.as_ref()); // tractions per unit nodal displacement
    // N G^-1 H with N sparse: a dense product would cost as much as the factorisation.
    let stiff = Mat::<c64>::from_fn(geo.n_rows.len(), g_inv_h.ncols(), |r, c| {
        geo.n_rows[r].iter().fold(c64::new(0.0, 0.0), |acc, &(k, w)| {
            let x = g_inv_h[(k, c)];
            acc + c64::new(x.re * w, x.im * w)
        })
    });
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

/// Weights of every entry of a matrix-valued function from its samples (l = 0..=L/2): one FFT
/// per pair of entries ([`Contour::weights_of_two_into`]), in parallel over tiles of entries,
/// then moved to the stack's lag-major layout in parallel over lags.
///
/// Memory order, which sets the speed (samples and stack are up to GBs): a tile is
/// [`TILE_ROWS`] x [`TILE_COLS`] entries, so that its samples are read a cache line of a
/// column (faer is column-major) at a time; its weights are kept lag by lag, each lag's
/// entries row by row, so that the second pass reads a tile's lags as one contiguous run and
/// writes whole runs of a stack row. (An entry-by-entry buffer made the second pass read each
/// entry's few lags a page apart: on the 2.5 cm rod's G and H, 5001 lags, that pass alone took
/// 10 s of 49.)
fn to_stack(contour: &Contour, samples: &[&Mat<c64>]) -> Stack {
    const LAGS_PER_PASS: usize = 8;
    let (rows, cols) = (samples[0].nrows(), samples[0].ncols());
    let (steps, entries) = (contour.steps + 1, rows * cols);
    let tiles = Tile::cover(rows, cols);
    let mut by_tile = vec![0.0; entries * steps];
    let mut parts: Vec<(&Tile, &mut [f64])> = Vec::with_capacity(tiles.len());
    let mut rest = &mut by_tile[..];
    for tile in &tiles {
        let (part, after) = rest.split_at_mut(tile.len() * steps);
        parts.push((tile, part));
        rest = after;
    }
    parts.par_iter_mut().for_each_init(
        || (FftPlanner::new(), Vec::new(), Vec::new(), Vec::new(), vec![0.0; 2 * steps]),
        |(planner, scratch, a, b, out), (tile, part)| {
            // Entries in pairs, down each column of the tile (the last one alone if odd).
            let cells: Vec<(usize, usize)> =
                (tile.j0..tile.j1).flat_map(|j| (tile.i0..tile.i1).map(move |i| (i, j))).collect();
            for pair in cells.chunks(2) {
                let gather = |at: Option<&(usize, usize)>, v: &mut Vec<C64>| {
                    v.clear();
                    match at {
                        Some(&(i, j)) => {
                            v.extend(samples.iter().map(|m| C64::new(m[(i, j)].re, m[(i, j)].im)))
                        }
                        None => v.resize(samples.len(), C64::new(0.0, 0.0)),
                    }
                };
                gather(pair.first(), a);
                gather(pair.get(1), b);
                let (out_a, out_b) = out.split_at_mut(steps);
                contour.weights_of_two_into((a, b), planner, scratch, (out_a, out_b));
                for (&(i, j), w) in pair.iter().zip([&*out_a, &*out_b]) {
                    let at = tile.position(i, j);
                    for (k, &x) in w.iter().enumerate() {
                        part[k * tile.len() + at] = x;
                    }
                }
            }
        },
    );
    let mut data = vec![0.0; steps * entries];
    if entries > 0 {
        data.par_chunks_mut(LAGS_PER_PASS * entries).enumerate().for_each(|(pass, block)| {
            let (k0, lags) = (pass * LAGS_PER_PASS, block.len() / entries);
            for (tile, part) in &parts {
                let (n, width) = (tile.len(), tile.j1 - tile.j0);
                for dk in 0..lags {
                    let lag = &part[(k0 + dk) * n..][..n];
                    for (r, run) in lag.chunks_exact(width).enumerate() {
                        let at = dk * entries + (tile.i0 + r) * cols + tile.j0;
                        block[at..at + width].copy_from_slice(run);
                    }
                }
            }
        });
    }
    Stack { rows, cols, data }
}

/// Rows of a [`to_stack`] tile: four `c64`, one cache line of a sample's column.
const TILE_ROWS: usize = 4;
/// Columns of a [`to_stack`] tile: sixteen `f64`, two cache lines of a stack's row.
const TILE_COLS: usize = 16;

/// Entries i0..i1 x j0..j1 of a matrix, a tile of [`to_stack`] (cut at the matrix's edges).
#[derive(Debug, Clone, Copy)]
struct Tile {
    i0: usize,
    i1: usize,
    j0: usize,
    j1: usize,
}

impl Tile {
    /// The tiles of a rows x cols matrix, row of tiles by row of tiles.
    fn cover(rows: usize, cols: usize) -> Vec<Tile> {
        (0..rows)
            .step_by(TILE_ROWS)
            .flat_map(|i0| {
                (0..cols).step_by(TILE_COLS).map(move |j0| Tile {
                    i0,
                    i1: (i0 + TILE_ROWS).min(rows),
                    j0,
                    j1: (j0 + TILE_COLS).min(cols),
                })
            })
            .collect()
    }

    fn len(&self) -> usize {
        (self.i1 - self.i0) * (self.j1 - self.j0)
    }

    /// Where entry (i, j) sits among the tile's entries of one lag (row by row).
    fn position(&self, i: usize, j: usize) -> usize {
        (i - self.i0) * (self.j1 - self.j0) + (j - self.j0)
    }
}

fn g_and_h_stacks(contour: &Contour, samples: &[Sample], want: Wanted) -> Option<(Stack, Stack)> {
    want.g_and_h.then(|| {
        let g: Vec<&Mat<c64>> = samples.iter().filter_map(|x| x.gh.as_ref().map(|gh| &gh.0)).collect();
        let h: Vec<&Mat<c64>> = samples.iter().filter_map(|x| x.gh.as_ref().map(|gh| &gh.1)).collect();
        (to_stack(contour, &g), to_stack(contour, &h))
    })
}

/// `f` at the distinct CQ frequencies of contour points `range`, given G(s), H(s) there, in
/// parallel over chunks of contour points (each chunk sequential inside, and no sample depends
/// on how the points are chunked, so the result does not depend on the thread count);
/// `progress` gets the number of contour points done. A chunk's G(s), H(s) come from one
/// [`assemble_many`] pass. A Runge-Kutta scheme evaluates `f` at each stage's s_k of a point
/// and combines them into the stage blocks K(Delta(zeta) / Δt) ([`stage_blocks`]).
fn sample_all(
    contour: &Contour,
    range: Range<usize>,
    progress: &(dyn Fn(usize) + Sync),
    (geo, mat): (&Geometry<'_>, &Elastic),
    f: impl Fn(C64, Influence) -> Result<Sample> + Sync,
) -> Result<Vec<Sample>> {
    let done = std::sync::atomic::AtomicUsize::new(0);
    let stages = contour.method.stages();
    let chunk = points_per_chunk(geo, stages, range.len());
    let points: Vec<usize> = range.collect();
    let chunks: Vec<Vec<Sample>> = points
        .par_chunks(chunk)
        .map(|ls| {
            let by_point: Vec<_> = ls.iter().map(|&l| contour.stage_frequencies(l)).collect();
            let all_s: Vec<C64> = by_point.iter().flat_map(|x| x.s.iter().copied()).collect();
            let mut infs = assemble_many(geo.mesh, &geo.ts, mat, &all_s, &geo.stat, &geo.waves)?.into_iter();
            let mut out = Vec::with_capacity(ls.len());
            for freqs in &by_point {
                let at: Vec<Sample> =
                    freqs.s.iter().zip(infs.by_ref()).map(|(&s, inf)| f(s, inf)).collect::<Result<_>>()?;
                out.push(if stages == 1 {
                    at.into_iter().next().expect("one stage")
                } else {
                    stage_blocks(freqs, &at)
                });
            }
            progress(done.fetch_add(ls.len(), std::sync::atomic::Ordering::Relaxed) + ls.len());
            Ok(out)
        })
        .collect::<Result<_>>()?;
    Ok(chunks.into_iter().flatten().collect())
}

/// G(s) and H(s) held per chunk of [`sample_all`], at most: the chunk's s share the pairs'
/// geometry ([`assemble_many`]) and each thread holds one chunk.
const CHUNK_BYTES: usize = 64 << 20;

/// Contour points per chunk: as many as [`CHUNK_BYTES`] holds, at most 16, and few enough
/// that every thread gets four chunks (the last chunk is the short one).
fn points_per_chunk(geo: &Geometry<'_>, stages: usize, points: usize) -> usize {
    let per_s = 16 * (geo.stat.g.nrows() * geo.stat.g.ncols() + geo.stat.h.nrows() * geo.stat.h.ncols());
    let by_memory = CHUNK_BYTES / (per_s * stages).max(1);
    let by_balance = points.div_ceil(4 * rayon::current_num_threads());
    by_memory.min(16).min(by_balance).max(1)
}

/// The stage blocks of one contour point: entry (i rows + a, j cols + b) of the result is
/// sum_k V_ik K(s_k)_ab V^-1_kj, for S and P (G, H are not built for Runge-Kutta schemes).
fn stage_blocks(freqs: &crate::cq::StageFrequencies, at: &[Sample]) -> Sample {
    let st = freqs.s.len();
    let block = |parts: Vec<&Mat<c64>>| {
        let (rows, cols) = (parts[0].nrows(), parts[0].ncols());
        let mut out = Mat::<c64>::zeros(st * rows, st * cols);
        // At most 3 stages: the values of entry (a, b) at each s_k, on the stack.
        let mut vals = [C64::new(0.0, 0.0); 3];
        for b in 0..cols {
            for a in 0..rows {
                for (v, part) in vals.iter_mut().zip(&parts) {
                    let x = part[(a, b)];
                    *v = C64::new(x.re, x.im);
                }
                for i in 0..st {
                    for j in 0..st {
                        let v = freqs.combine(i, j, &vals[..st]);
                        out[(i * rows + a, j * cols + b)] = c64::new(v.re, v.im);
                    }
                }
            }
        }
        out
    };
    Sample {
        s: block(at.iter().map(|x| &x.s).collect()),
        p: block(at.iter().map(|x| &x.p).collect()),
        gh: None,
    }
}

/// The weight stacks of the per-frequency samples; `cols` is the column count of S and P
/// (all boundary DOFs, or the interface DOFs when condensed).
fn finish(contour: &Contour, samples: &[Sample], cols: usize, want: Wanted, n_real: &Mat<f64>) -> Operators {
    let st = contour.method.stages();
    let loads = samples[0].s.ncols() / st - cols;
    // With loads, each sample split into S, P and the loads' L, Q ([`LoadResponse`]).
    let split: Vec<[Mat<c64>; 4]> = if loads == 0 {
        vec![]
    } else {
        samples
            .iter()
            .map(|x| {
                let ((s, l), (p, q)) =
                    (split_load_columns(&x.s, st, cols), split_load_columns(&x.p, st, cols));
                [s, p, l, q]
            })
            .collect()
    };
    let part = |i: usize| -> Vec<&Mat<c64>> {
        match (loads, i) {
            (0, 0) => samples.iter().map(|x| &x.s).collect(),
            (0, _) => samples.iter().map(|x| &x.p).collect(),
            _ => split.iter().map(|x| &x[i]).collect(),
        }
    };
    let stacked = |m: Vec<&Mat<c64>>, cols: usize| {
        if m[0].nrows() == 0 { Stack { rows: 0, cols, data: vec![] } } else { to_stack(contour, &m) }
    };
    let stiffness = to_stack(contour, &part(0));
    let probes = stacked(part(1), cols * st);
    let loads = (loads > 0).then(|| LoadResponse {
        stiffness: to_stack(contour, &part(2)),
        probes: stacked(part(3), loads * st),
    });
    let g_and_h = g_and_h_stacks(contour, samples, want);
    let traction_to_force = crate::linalg::row_major(n_real.as_ref());
    Operators { contour: *contour, stiffness, probes, g_and_h, traction_to_force, tails: None, loads }
}

/// A sample's matrix whose stage blocks each hold `cols` operator columns followed by load
/// columns, split into the operator's stage blocks and the loads'.
fn split_load_columns(m: &Mat<c64>, stages: usize, cols: usize) -> (Mat<c64>, Mat<c64>) {
    let width = m.ncols() / stages;
    let loads = width - cols;
    let op = Mat::from_fn(m.nrows(), stages * cols, |i, j| m[(i, (j / cols) * width + j % cols)]);
    let ld = Mat::from_fn(m.nrows(), stages * loads, |i, j| m[(i, (j / loads) * width + cols + j % loads)]);
    (op, ld)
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
    /// The unit nodal forces (2n each) of the loads on the free DOFs of a condensed target,
    /// whose response [`LoadResponse`] is assembled with S and P; none otherwise.
    pub loads: &'a [Vec<f64>],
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
            return sample_all(self.contour, range, progress, (&geo, mat), |s, inf| {
                sample(&geo, mat, s, inf, want)
            });
        };
        let mesh = self.mesh;
        let dofs = |nodes: &[usize]| nodes.iter().flat_map(|&k| [2 * k, 2 * k + 1]).collect::<Vec<usize>>();
        let idof = dofs(&cond.interface);
        let mut held = vec![false; mesh.node_count()];
        for &k in cond.interface.iter().chain(&cond.fixed) {
            held[k] = true;
        }
        let fdof = dofs(&(0..mesh.node_count()).filter(|&k| !held[k]).collect::<Vec<_>>());
        sample_all(self.contour, range, progress, (&geo, mat), |freq, inf| {
            let smp = sample(&geo, mat, freq, inf, want)?;
            let pick = |m: &Mat<c64>, rows: &[usize], cols: &[usize]| {
                Mat::<c64>::from_fn(rows.len(), cols.len(), |i, j| m[(rows[i], cols[j])])
            };
            let all_p: Vec<usize> = (0..smp.p.nrows()).collect();
            let (s_ii, p_i) = (pick(&smp.s, &idof, &idof), pick(&smp.p, &all_p, &idof));
            let loads = self.loads.len();
            let (s, p) =
                if fdof.is_empty() {
                    // No free DOFs, so no load acts (loads lie on the free surface): zero columns.
                    let pad = |m: Mat<c64>| {
                        Mat::from_fn(m.nrows(), m.ncols() + loads, |i, j| {
                            if j < m.ncols() { m[(i, j)] } else { c64::new(0.0, 0.0) }
                        })
                    };
                    if loads == 0 { (s_ii, p_i) } else { (pad(s_ii), pad(p_i)) }
                } else {
                    let lu = DenseLu::factor(pick(&smp.s, &fdof, &fdof).as_ref())?;
                    // S_FF^-1 [S_FI | b]: the condensation and the loads' free motion.
                    let rhs = Mat::<c64>::from_fn(fdof.len(), idof.len() + loads, |i, j| {
                        match j.checked_sub(idof.len()) {
                            None => smp.s[(fdof[i], idof[j])],
                            Some(l) => c64::new(self.loads[l][fdof[i]], 0.0),
                        }
                    });
                    let x = lu.solve(rhs.as_ref());
                    let (s_if, p_f) = (pick(&smp.s, &idof, &fdof), pick(&smp.p, &all_p, &fdof));
                    let (sx, px) = (&s_if * &x, &p_f * &x);
                    // [S_c | L] and [P_c | Q] (L = S_IF S_FF^-1 b, Q = P_F S_FF^-1 b).
                    let ni = idof.len();
                    let s = Mat::from_fn(ni, ni + loads, |i, j| {
                        if j < ni { s_ii[(i, j)] - sx[(i, j)] } else { sx[(i, j)] }
                    });
                    let p = Mat::from_fn(px.nrows(), ni + loads, |i, j| {
                        if j < ni { p_i[(i, j)] - px[(i, j)] } else { px[(i, j)] }
                    });
                    (s, p)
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cq::CqScheme;

    /// Deterministic test matrices of `rows` x `cols` for contour point `l`.
    fn sample_matrix(rows: usize, cols: usize, l: usize) -> Mat<c64> {
        Mat::from_fn(rows, cols, |i, j| {
            let x = (i * 7 + j * 13 + l * 3) as f64;
            c64::new((0.37 * x).sin(), (0.11 * x).cos() / (1.0 + l as f64))
        })
    }

    #[test]
    fn the_sparse_rows_of_n_hold_every_nonzero_of_n() {
        let mesh = BoundaryMesh::rectangle(0.0, 2.0, 0.5, 0.25, ["b", "r", "t", "l"]).unwrap();
        let mat = Elastic::from_young(1.0e5, 0.3, 1000.0);
        let contour = Contour::new(CqScheme::Bdf2, 1e-3, 8, 1e-10);
        let (geo, n_real) = Geometry::new(&mesh, &mat, 0.7, &[], &contour);
        assert_eq!(geo.n_rows.len(), n_real.nrows());
        for (i, row) in geo.n_rows.iter().enumerate() {
            assert!(row.len() <= 4, "row {i}: {} nonzeros", row.len());
            for j in 0..n_real.ncols() {
                let sparse = row.iter().find(|&&(k, _)| k == j).map_or(0.0, |&(_, w)| w);
                assert_eq!(sparse, n_real[(i, j)], "({i}, {j})");
            }
        }
    }

    #[test]
    fn to_stack_holds_each_entrys_weights_at_each_lag() {
        // Entries transformed in pairs agree with one at a time to round-off (amplified by the
        // contour's R^-k, about 1e5 here), also for the unpaired last entry (407 entries:
        // tiles whole and cut at both edges).
        let contour = Contour::new(CqScheme::Bdf2, 1e-3, 37, 1e-10);
        let (rows, cols) = (11, 37);
        let mats: Vec<Mat<c64>> =
            (0..contour.samples_needed()).map(|l| sample_matrix(rows, cols, l)).collect();
        let stack = to_stack(&contour, &mats.iter().collect::<Vec<_>>());
        assert_eq!(stack.data.len(), (contour.steps + 1) * rows * cols);
        let (mut planner, mut scratch) = (FftPlanner::new(), Vec::new());
        let mut worst: f64 = 0.0;
        for i in 0..rows {
            for j in 0..cols {
                let v: Vec<C64> = mats.iter().map(|m| C64::new(m[(i, j)].re, m[(i, j)].im)).collect();
                let w = contour.weights(&v, &mut planner, &mut scratch);
                let scale = w.iter().fold(0.0f64, |a, x| a.max(x.abs()));
                for (k, &x) in w.iter().enumerate() {
                    worst = worst.max((stack.data[k * rows * cols + i * cols + j] - x).abs() / scale);
                }
            }
        }
        assert!(worst < 1e-10, "paired weights off by {worst:e} of each entry's largest");
    }

    #[test]
    fn load_columns_split_from_each_stage_block() {
        // Two stages of 3 operator columns and 2 load columns each: [S_0 L_0 | S_1 L_1].
        let m = sample_matrix(4, 10, 1);
        let (op, ld) = split_load_columns(&m, 2, 3);
        assert_eq!((op.ncols(), ld.ncols()), (6, 4));
        for i in 0..4 {
            for (j, src) in [0, 1, 2, 5, 6, 7].into_iter().enumerate() {
                assert_eq!(op[(i, j)], m[(i, src)], "operator ({i}, {j})");
            }
            for (j, src) in [3, 4, 8, 9].into_iter().enumerate() {
                assert_eq!(ld[(i, j)], m[(i, src)], "load ({i}, {j})");
            }
        }
    }

    #[test]
    fn stage_blocks_are_the_combination_of_each_entry() {
        let contour = Contour::new(CqScheme::Radau3, 4e-3, 20, 1e-10);
        let freqs = contour.stage_frequencies(3);
        let st = freqs.s.len();
        let at: Vec<Sample> = (0..st)
            .map(|k| Sample { s: sample_matrix(4, 4, k), p: sample_matrix(2, 4, k + 5), gh: None })
            .collect();
        let blocks = stage_blocks(&freqs, &at);
        for (got, pick) in [(&blocks.s, 0), (&blocks.p, 1)] {
            let (rows, cols) = if pick == 0 { (4, 4) } else { (2, 4) };
            for r in 0..st * rows {
                for c in 0..st * cols {
                    let vals: Vec<C64> = at
                        .iter()
                        .map(|x| {
                            let m = if pick == 0 { &x.s } else { &x.p };
                            C64::new(m[(r % rows, c % cols)].re, m[(r % rows, c % cols)].im)
                        })
                        .collect();
                    let want = freqs.combine(r / rows, c / cols, &vals);
                    let g = got[(r, c)];
                    assert_eq!(
                        (g.re.to_bits(), g.im.to_bits()),
                        (want.re.to_bits(), want.im.to_bits()),
                        "({r}, {c})"
                    );
                }
            }
        }
    }
}
