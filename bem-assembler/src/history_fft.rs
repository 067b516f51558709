//! A block's far part by FFT: the sums of a history's block from the levels before it, for
//! the weights of lags at least one block long, as partitioned overlap-save convolution (the
//! FFT idea of Hairer, Lubich and Schlichte, SIAM J. Sci. Stat. Comput. 1985, applied per
//! block as a step-by-step march needs it; docs/fast-history.md, "The far part by FFT").
//! [`WeightSpectra`] is one length B of partitions; [`DyadicSpectra`] puts the lags in
//! partitions that double in length with the lag, each summed once per its length.
//!
//! Split the lags into partitions p of B lags, [pB, pB + B). Partition p's sum at level
//! n = bB + i of block b, sum_{r<B} W^(pB+r) x^(n-pB-r), reads only the inputs of levels
//! [(b-p-1)B, (b-p+1)B), and a 2B-point circular convolution of that window with the
//! partition's weights gives it at its last B points. With X_q the 2B-point DFT of the inputs
//! of levels [(q-1)B, (q+1)B) and H_p that of the partition's weights (zero-padded),
//!
//! ```text
//! Y_b(f) = sum_{1 <= p <= b} H_p(f) X_{b-p}(f),    y^(bB + i) = IDFT(Y_b)[B + i],
//! ```
//!
//! and p >= 1 (lags >= B) touches no level of block b. A level's sum then costs about 8 (2m)^2
//! flops per partition instead of 2 (2m)^2 per lag. A decimated tail keeps one lag in d: where
//! d divides 2B, H_p(f) = w^(f rho_p) G_p(f mod L), w = e^(-2 pi i / 2B), with G_p the
//! L = 2B / d point DFT of the partition's samples and rho_p their offset in it, so only G_p is
//! kept (a d-th of H_p) and each G_p(f') multiplies every bin f = +-f' mod L in one product.
//!
//! Every bin sums its partitions in ascending order and the bins and rows run as separate
//! tasks, so the bits do not depend on the thread count.

use std::f64::consts::PI;
use std::sync::Arc;

use faer::linalg::matmul::matmul;
use faer::{Accum, Mat, MatMut, MatRef, Par, c32, c64};
use rayon::prelude::*;
use rustfft::num_complex::Complex;
use rustfft::{Fft, FftPlanner};

/// Where a stack's matrices stand: matrix m at lag `first + stride m`, for m in `samples`.
#[derive(Debug, Clone)]
pub(crate) struct Lags {
    /// The lag of matrix 0.
    pub first: usize,
    /// Lags between consecutive matrices.
    pub stride: usize,
    /// The matrices taken.
    pub samples: std::ops::Range<usize>,
}

/// A planned FFT of one length and direction.
#[derive(Clone)]
struct Plan(Arc<dyn Fft<f64>>);

impl std::fmt::Debug for Plan {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "Plan({})", self.0.len())
    }
}

impl Plan {
    fn forward(len: usize) -> Self {
        Self(FftPlanner::new().plan_fft_forward(len))
    }

    fn inverse(len: usize) -> Self {
        Self(FftPlanner::new().plan_fft_inverse(len))
    }
}

/// One partition's G_p(f') for f' = 0..=L/2 ([`partition_spectra`]'s layout); in f32 for
/// weights in single precision.
#[derive(Debug)]
enum Spectra {
    F64(Vec<c64>),
    F32(Vec<c32>),
}

/// A partition's matrices: (slot s, matrix m), lag pB + rho_p + d s.
type Members = Vec<(usize, usize)>;

#[derive(Debug)]
struct Partition {
    /// p: the partition holds lags [pB, pB + B).
    index: usize,
    /// rho_p: its samples sit at lags pB + rho_p + d s.
    offset: usize,
    spectra: Spectra,
}

/// The DFTs of a weight sequence's partitions (module docs), for lags of at least one block.
#[derive(Debug)]
pub(crate) struct WeightSpectra {
    block: usize,
    rows: usize,
    cols: usize,
    /// L = 2B / d, d the samples' stride where it divides 2B, else 1 (every bin kept).
    period: usize,
    partitions: Vec<Partition>,
    forward: Plan,
    inverse: Plan,
}

impl WeightSpectra {
    /// The spectra of the matrices `lags.samples` (`row(m, i, out)` puts row i of matrix m,
    /// `rows` x `cols`, into `out`) at lags of at least `block`; for single-precision weights
    /// transformed and kept in f32. None for no matrices.
    ///
    /// # Panics
    /// If a lag is below `block`.
    pub(crate) fn new(
        row: impl Fn(usize, usize, &mut [f64]) + Sync,
        (rows, cols): (usize, usize),
        single: bool,
        lags: &Lags,
        block: usize,
    ) -> Option<Self> {
        if lags.samples.is_empty() {
            return None;
        }
        assert!(lags.first + lags.stride * lags.samples.start >= block, "lags of at least one block");
        let stride = if (2 * block).is_multiple_of(lags.stride) { lags.stride } else { 1 };
        let period = 2 * block / stride;
        // (p, rho_p, [(slot s, matrix m)]), in ascending lags.
        let mut groups: Vec<(usize, usize, Members)> = vec![];
        for m in lags.samples.clone() {
            let lag = lags.first + lags.stride * m;
            let (p, r) = (lag / block, lag % block);
            match groups.last_mut() {
                Some(g) if g.0 == p => g.2.push((r / stride, m)),
                _ => groups.push((p, r % stride, vec![(r / stride, m)])),
            }
        }
        let partitions = groups
            .into_iter()
            .map(|(index, offset, members)| {
                let spectra = if single {
                    let fft = FftPlanner::<f32>::new().plan_fft_forward(period);
                    Spectra::F32(partition_spectra(&*fft, &members, &row, (rows, cols)))
                } else {
                    let fft = FftPlanner::<f64>::new().plan_fft_forward(period);
                    Spectra::F64(partition_spectra(&*fft, &members, &row, (rows, cols)))
                };
                Partition { index, offset, spectra }
            })
            .collect();
        let (forward, inverse) = (Plan::forward(2 * block), Plan::inverse(2 * block));
        Some(Self { block, rows, cols, period, partitions, forward, inverse })
    }

    /// The largest partition index: block b reads X_q from q = b - this on.
    fn reach(&self) -> usize {
        self.partitions.last().map_or(0, |p| p.index)
    }

    /// B, the levels of the blocks it sums.
    pub(crate) fn block(&self) -> usize {
        self.block
    }

    /// Bytes the spectra take.
    fn bytes(&self) -> usize {
        let one = match self.partitions.first().map(|p| &p.spectra) {
            Some(Spectra::F32(_)) => 8,
            _ => 16,
        };
        self.partitions.len() * (self.period / 2 + 1) * self.rows * self.cols * one
    }

    /// far[:, i] += sign y^(bB + i) for the levels of block b (`far`'s columns, at most B):
    /// the partitions' sums from the inputs before the block (module docs). `inputs` holds the
    /// inputs of levels 0 to at least bB - 1, column-major, a column of `cols` per level;
    /// `made` the X_q of earlier calls for ascending b (each is made once and dropped when no
    /// partition reads it again).
    pub(crate) fn add_block(
        &self,
        inputs: &[f64],
        made: &mut InputSpectra,
        b: usize,
        sign: f64,
        mut far: MatMut<'_, f64>,
    ) {
        let (block, rows, cols, period) = (self.block, self.rows, self.cols, self.period);
        let parts: Vec<&Partition> = self.partitions.iter().filter(|p| p.index <= b).collect();
        if parts.is_empty() {
            return;
        }
        for p in &parts {
            made.make(&self.forward, inputs, (cols, block), b - p.index);
        }
        made.drop_below(b.saturating_sub(self.reach()));
        let x: Vec<&Mat<c64>> = parts.iter().map(|p| made.get(b - p.index)).collect();
        // w^(f rho) = e^(-2 pi i f rho / 2B).
        let phase = |f: usize, rho: usize| {
            let angle = -PI * ((f * rho) % (2 * block)) as f64 / block as f64;
            c64::new(angle.cos(), angle.sin())
        };
        let per_class: Vec<(Vec<usize>, Mat<c64>)> = (0..=period / 2)
            .into_par_iter()
            .map(|c| {
                // The bins f in 0..=B with f = c mod L take G(c); those with f = -c mod L its
                // conjugate, so they take conj(G(c) conj(X(f))).
                let mut bins: Vec<usize> = (c..=block).step_by(period).collect();
                let plus = bins.len();
                let minus = (period - c) % period;
                if minus != c {
                    bins.extend((minus..=block).step_by(period));
                }
                let k = bins.len();
                // Partition p adds w^(f rho_p) G_p(c) X(f) to a plus bin f and
                // w^(f rho_p) conj(G_p(c) conj(X(f))) = conj(G_p(c) conj(w^(f rho_p) X(f))) to a
                // minus bin: the phases go into the columns the products take, so that the
                // partitions' products add up in one matrix (conjugated for the minus bins).
                let phases = |rho: usize| -> Vec<c64> { bins.iter().map(|&f| phase(f, rho)).collect() };
                let column = |x: &Mat<c64>, w: &[c64], i: usize, t: usize| {
                    let v = w[t] * x[(i, bins[t])];
                    if t < plus { v } else { v.conj() }
                };
                // G(c): rows i at (i classes + c) cols.
                let (at, stride) = (c * cols, (period / 2 + 1) * cols);
                let z: Mat<c64> = match &parts[0].spectra {
                    Spectra::F64(_) => {
                        let mut z = Mat::<c64>::zeros(rows, k);
                        for (part, x) in parts.iter().zip(&x) {
                            let Spectra::F64(s) = &part.spectra else { unreachable!("one precision") };
                            let g = MatRef::from_row_major_slice_with_stride(&s[at..], rows, cols, stride);
                            let w = phases(part.offset);
                            let xg = Mat::<c64>::from_fn(cols, k, |i, t| column(x, &w, i, t));
                            matmul(z.as_mut(), Accum::Add, g, xg.as_ref(), c64::new(1.0, 0.0), Par::Seq);
                        }
                        z
                    }
                    Spectra::F32(_) => {
                        let mut z = Mat::<c32>::zeros(rows, k);
                        for (part, x) in parts.iter().zip(&x) {
                            let Spectra::F32(s) = &part.spectra else { unreachable!("one precision") };
                            let g = MatRef::from_row_major_slice_with_stride(&s[at..], rows, cols, stride);
                            let w = phases(part.offset);
                            let xg = Mat::<c32>::from_fn(cols, k, |i, t| {
                                let v = column(x, &w, i, t);
                                c32::new(v.re as f32, v.im as f32)
                            });
                            matmul(z.as_mut(), Accum::Add, g, xg.as_ref(), c32::new(1.0, 0.0), Par::Seq);
                        }
                        Mat::from_fn(rows, k, |i, t| {
                            c64::new(f64::from(z[(i, t)].re), f64::from(z[(i, t)].im))
                        })
                    }
                };
                let acc =
                    Mat::<c64>::from_fn(rows, k, |i, t| if t < plus { z[(i, t)] } else { z[(i, t)].conj() });
                (bins, acc)
            })
            .collect();
        let levels = far.ncols();
        let scale = sign / (2 * block) as f64;
        let sums = inverse_rows(&self.inverse, &per_class, (rows, block));
        for (r, pair) in sums.chunks(2 * block).enumerate() {
            for (t, z) in pair[block..block + levels].iter().enumerate() {
                far[(2 * r, t)] += scale * z.re;
                if 2 * r + 1 < rows {
                    far[(2 * r + 1, t)] += scale * z.im;
                }
            }
        }
    }
}

/// Bin f of the DFTs A and B of two real sequences a and b, from the DFT Z of a + i b (`z`,
/// every bin): A(f) = (Z(f) + conj Z(-f)) / 2, B(f) = (Z(f) - conj Z(-f)) / 2i. So two real
/// sequences take one complex transform.
fn split_pair<T: rustfft::FftNum>(z: &[Complex<T>], f: usize) -> (Complex<T>, Complex<T>) {
    let len = z.len();
    let half = T::from_f64(0.5).expect("a float");
    let (p, q) = (z[f], z[(len - f) % len].conj());
    ((p + q) * half, Complex::new(T::zero(), -half) * (p - q))
}

/// G_p(f') for f' = 0..=L/2 of one partition's matrices `members` (slot s, matrix m; `row`
/// as for [`WeightSpectra::new`]), laid out row by row: entry (i, f', j) at
/// (i (L/2 + 1) + f') cols + j, L the FFT's length. Every row's entries two at a time are the
/// real and imaginary parts of one complex DFT, in the precision T; the rows run on the thread
/// pool.
fn partition_spectra<T: rustfft::FftNum>(
    fft: &dyn Fft<T>,
    members: &[(usize, usize)],
    row: &(impl Fn(usize, usize, &mut [f64]) + Sync),
    (rows, cols): (usize, usize),
) -> Vec<Complex<T>> {
    let period = fft.len();
    let (classes, pairs) = (period / 2 + 1, cols.div_ceil(2));
    let t = |x: f64| T::from_f64(x).expect("a float");
    let zero = Complex::new(t(0.0), t(0.0));
    // Not vec![zero; ..]: its zeroing would touch every page on this thread; the rows' tasks
    // write every entry, so each page is first touched (and faulted in) by one worker.
    let mut g: Vec<Complex<T>> = Vec::with_capacity(rows * classes * cols);
    g.spare_capacity_mut()[..rows * classes * cols].par_chunks_mut(classes * cols).enumerate().for_each_init(
        || (Vec::new(), vec![0.0; cols]),
        |(buf, values), (i, out)| {
            buf.clear();
            buf.resize(pairs * period, zero);
            for &(s, m) in members {
                row(m, i, values);
                for (q, pair) in values.chunks(2).enumerate() {
                    buf[q * period + s] = Complex::new(t(pair[0]), t(pair.get(1).copied().unwrap_or(0.0)));
                }
            }
            fft.process(buf);
            for (f, out) in out.chunks_mut(cols).enumerate() {
                for (q, pair) in out.chunks_mut(2).enumerate() {
                    let (a, b) = split_pair(&buf[q * period..(q + 1) * period], f);
                    pair[0].write(a);
                    if let Some(imag) = pair.get_mut(1) {
                        imag.write(b);
                    }
                }
            }
        },
    );
    // SAFETY: the tasks above wrote every one of the rows * classes * cols entries (each row's
    // classes * cols, as (f, pair) chunks of cols and 2 with the odd last one).
    unsafe { g.set_len(rows * classes * cols) };
    g
}

/// The X_q of one input sequence that a [`WeightSpectra`]'s partitions read, by q.
#[derive(Debug, Clone, Default)]
pub(crate) struct InputSpectra {
    spectra: Vec<Option<Mat<c64>>>,
}

impl InputSpectra {
    /// Makes X_q unless it is made ([`input_spectrum`]).
    fn make(&mut self, forward: &Plan, inputs: &[f64], (dim, block): (usize, usize), q: usize) {
        if self.spectra.len() <= q {
            self.spectra.resize(q + 1, None);
        }
        if self.spectra[q].is_none() {
            self.spectra[q] = Some(input_spectrum(forward, inputs, dim, block, q));
        }
    }

    /// Drops X_q for q below `q0`.
    fn drop_below(&mut self, q0: usize) {
        self.spectra.iter_mut().take(q0).for_each(|x| *x = None);
    }

    /// X_q, made.
    fn get(&self, q: usize) -> &Mat<c64> {
        self.spectra[q].as_ref().expect("an input spectrum made for its partition")
    }
}

/// X_q: the 2B-point DFT (bins 0..=B, a row per component) of the inputs of levels
/// [(q-1)B, (q+1)B) (`inputs` column-major, `dim` per level; those below level 0 are zero).
/// The components are real, so two of them are transformed as the real and imaginary parts of
/// one complex sequence and told apart by symmetry, as [`partition_spectra`] does.
fn input_spectrum(forward: &Plan, inputs: &[f64], dim: usize, block: usize, q: usize) -> Mat<c64> {
    assert!(inputs.len() >= (q + 1) * block * dim, "the inputs of the window");
    let len = 2 * block;
    // One transform per pair of components, the pairs on the thread pool (each is the same
    // transform whatever the threads).
    let pairs: Vec<Vec<c64>> = (0..dim.div_ceil(2))
        .into_par_iter()
        .with_min_len(PAIRS_PER_TASK)
        .map(|r| {
            let mut buf = vec![c64::new(0.0, 0.0); len];
            for (t, z) in buf.iter_mut().enumerate() {
                if let Some(level) = (q * block + t).checked_sub(block) {
                    let x = &inputs[level * dim + 2 * r..];
                    *z = c64::new(x[0], if 2 * r + 1 < dim { x[1] } else { 0.0 });
                }
            }
            forward.0.process(&mut buf);
            buf
        })
        .collect();
    Mat::from_fn(dim, block + 1, |i, f| {
        let (a, b) = split_pair(&pairs[i / 2], f);
        if i % 2 == 0 { a } else { b }
    })
}

/// Pairs of input components per task of [`input_spectrum`].
const PAIRS_PER_TASK: usize = 8;

/// The inverse 2B-point DFTs of real sequences, `rows` of them, whose bins 0..=B are
/// `per_class` (each class's bins and their values, a row per sequence; the bins above B are
/// their conjugates): two sequences at a time as the real and imaginary parts of one inverse
/// transform (pair r at `r 2B..(r + 1) 2B`), the pairs on the thread pool. Bins 0 and B of a
/// real sequence are real: their imaginary parts (rounding) are dropped, as a transform of the
/// sequence alone would drop them from its real part.
fn inverse_rows(
    inverse: &Plan,
    per_class: &[(Vec<usize>, Mat<c64>)],
    (rows, block): (usize, usize),
) -> Vec<c64> {
    let len = 2 * block;
    let mut buf = vec![c64::new(0.0, 0.0); rows.div_ceil(2) * len];
    for (bins, acc) in per_class {
        for (t, &f) in bins.iter().enumerate() {
            for (r, pair) in buf.chunks_mut(len).enumerate() {
                let a = acc[(2 * r, t)];
                let b = if 2 * r + 1 < rows { acc[(2 * r + 1, t)] } else { c64::new(0.0, 0.0) };
                if f == 0 || f == block {
                    pair[f] = c64::new(a.re, b.re);
                } else {
                    pair[f] = a + c64::new(-b.im, b.re);
                    pair[len - f] = a.conj() + c64::new(b.im, b.re);
                }
            }
        }
    }
    buf.par_chunks_mut(len).for_each(|pair| inverse.0.process(pair));
    buf
}

/// The largest level of [`DyadicSpectra`]: the lags from it on are its partitions. Levels of
/// 256, 512 and 1024 gave the same time per step on the 20 cm cavity's history (N = 2400)
/// within this machine's noise; the larger, the fewer partitions at large N, but the more
/// spectra are made for lags past the run's last (up to a level's length) and the longer the
/// spectra take to make.
pub(crate) const LARGEST_LEVEL: usize = 512;

/// A weight sequence's lags from `base` on in dyadic levels (Hairer, Lubich and Schlichte's
/// splitting): level i holds lags [S_i, 2 S_i), S_i = base 2^i, as one partition of S_i lags,
/// summed once per S_i levels for the S_i levels that follow, up to [`LARGEST_LEVEL`], which
/// holds every lag from it on in partitions of its length. A level's partition costs about
/// 8 (2m)^2 flops per output level whatever its length.
#[derive(Debug)]
pub(crate) struct DyadicSpectra {
    /// The levels that hold lags, in ascending S_i.
    pub(crate) levels: Vec<WeightSpectra>,
}

impl DyadicSpectra {
    /// The spectra of `lags.samples` (all at lags of at least `base`) by level; None for none.
    pub(crate) fn new(
        row: impl Fn(usize, usize, &mut [f64]) + Sync + Copy,
        dims: (usize, usize),
        single: bool,
        lags: &Lags,
        base: usize,
    ) -> Option<Self> {
        let Lags { first, stride, samples } = lags.clone();
        let last = first + stride * samples.end.checked_sub(1)?;
        // The first sample at a lag of at least `lag`.
        let from = |lag: usize| lag.saturating_sub(first).div_ceil(stride).clamp(samples.start, samples.end);
        let mut levels = vec![];
        let mut size = base;
        while size <= last {
            let upto = if size >= LARGEST_LEVEL { usize::MAX } else { 2 * size };
            let part = Lags { first, stride, samples: from(size)..from(upto) };
            levels.extend(WeightSpectra::new(row, dims, single, &part, size));
            if upto == usize::MAX {
                break;
            }
            size *= 2;
        }
        (!levels.is_empty()).then_some(Self { levels })
    }

    /// Bytes the spectra take.
    pub(crate) fn bytes(&self) -> usize {
        self.levels.iter().map(WeightSpectra::bytes).sum()
    }
}

/// y_i^(n) = sum_j sum_k (w_ij^(k) x_j^(n-k) + c_ij^(k) v_j^(n-k)) for every level n below
/// `levels` at once, all inputs known: one FFT convolution of length L >= 2 `levels` per
/// entry (i, j), the inputs' and the entries' real sequences two at a time in one complex
/// transform (module docs). `sequences(i, j, w, c)` fills the two weight sequences of entry
/// (i, j) over lags 0..levels (zero where it has none); `x` and `v` hold `levels` columns of
/// `cols`, column-major. The rows run on the thread pool, each summing its entries in
/// ascending j: the bits do not depend on the thread count. Returns y^(n) by level.
pub(crate) fn convolve_known(
    (rows, cols, levels): (usize, usize, usize),
    sequences: impl Fn(usize, usize, &mut [f64], &mut [f64]) + Sync,
    x: &[f64],
    v: &[f64],
) -> Vec<Vec<f64>> {
    let len = smooth_length(2 * levels);
    let half = len / 2 + 1;
    let (forward, inverse) = (Plan::forward(len), Plan::inverse(len));
    // The DFT of a + i b (their first `levels` values, zero-padded) into `z`.
    let pair = |a: &[f64], b: &[f64], z: &mut Vec<c64>| {
        z.clear();
        z.extend(a.iter().zip(b).map(|(&a, &b)| c64::new(a, b)));
        z.resize(len, c64::new(0.0, 0.0));
        forward.0.process(z);
    };
    let inputs: Vec<(Vec<c64>, Vec<c64>)> = (0..cols)
        .into_par_iter()
        .map(|j| {
            let column = |s: &[f64]| -> Vec<f64> { (0..levels).map(|t| s[t * cols + j]).collect() };
            let mut z = vec![];
            pair(&column(x), &column(v), &mut z);
            (0..half).map(|f| split_pair(&z, f)).unzip()
        })
        .collect();
    let outputs: Vec<Vec<f64>> = (0..rows)
        .into_par_iter()
        .map(|i| {
            let mut acc = vec![c64::new(0.0, 0.0); half];
            let (mut w, mut c, mut z) = (vec![0.0; levels], vec![0.0; levels], Vec::with_capacity(len));
            for (j, (xj, vj)) in inputs.iter().enumerate() {
                w.fill(0.0);
                c.fill(0.0);
                sequences(i, j, &mut w, &mut c);
                pair(&w, &c, &mut z);
                for (f, a) in acc.iter_mut().enumerate() {
                    let (wf, cf) = split_pair(&z, f);
                    *a += wf * xj[f] + cf * vj[f];
                }
            }
            z.clear();
            z.extend((0..len).map(|f| if f < half { acc[f] } else { acc[len - f].conj() }));
            inverse.0.process(&mut z);
            z[..levels].iter().map(|z| z.re / len as f64).collect()
        })
        .collect();
    (0..levels).map(|n| outputs.iter().map(|y| y[n]).collect()).collect()
}

/// The least 2^a 3^b 5^c at least `n` (and at least 2): a length the FFT takes at full speed,
/// without a power of two's up to twofold padding.
fn smooth_length(n: usize) -> usize {
    (n.max(2)..)
        .find(|&m| {
            let mut r = m;
            for p in [2, 3, 5] {
                while r.is_multiple_of(p) {
                    r /= p;
                }
            }
            r == 1
        })
        .expect("a 5-smooth number")
}

#[cfg(test)]
mod tests {
    use super::*;

    /// y^(n) from the levels before n0 over `lags`, the naive sum the FFT stands for, and the
    /// sum of its terms' sizes.
    fn naive(
        w: &[f64],
        (rows, cols): (usize, usize),
        lags: &Lags,
        x: &[f64],
        n0: usize,
        n: usize,
    ) -> (Vec<f64>, f64) {
        let (mut y, mut size) = (vec![0.0; rows], 0.0);
        for m in lags.samples.clone() {
            let lag = lags.first + lags.stride * m;
            if let Some(level) = n.checked_sub(lag).filter(|&l| l < n0) {
                for (i, yi) in y.iter_mut().enumerate() {
                    for j in 0..cols {
                        let t = w[(m * rows + i) * cols + j] * x[level * cols + j];
                        *yi += t;
                        size += t.abs();
                    }
                }
            }
        }
        (y, size)
    }

    /// The cases: (block, first, stride, samples, single). Dense lags (a window), strided ones
    /// whose stride divides 2B (kept a d-th; also one that divides 2B but not B) and one that
    /// does not (kept whole), in f64 and f32.
    const CASES: [(usize, usize, usize, std::ops::Range<usize>, bool); 6] = [
        (16, 0, 1, 16..70, false),
        (16, 5, 4, 3..40, false),
        (12, 5, 8, 1..20, false),
        (16, 7, 3, 4..30, false),
        (16, 5, 4, 3..40, true),
        (16, 0, 1, 16..70, true),
    ];

    /// Weights of `count` matrices (rounded to f32 for `single`: the values the spectra stand
    /// for) and the inputs of `levels` levels.
    fn case_data(
        count: usize,
        levels: usize,
        (rows, cols): (usize, usize),
        single: bool,
    ) -> (Vec<f64>, Vec<f64>) {
        let w = (0..count * rows * cols).map(|q| (q as f64 * 0.37).sin());
        let w = w.map(|v| if single { f64::from(v as f32) } else { v }).collect();
        (w, (0..levels * cols).map(|q| (q as f64 * 0.23).cos()).collect())
    }

    /// `row(m, i, out)` of the weights `w`, as [`WeightSpectra::new`] takes them.
    fn rows_of(
        w: &[f64],
        (rows, cols): (usize, usize),
    ) -> impl Fn(usize, usize, &mut [f64]) + Sync + Copy + '_ {
        move |m, i, out| out.copy_from_slice(&w[(m * rows + i) * cols..(m * rows + i + 1) * cols])
    }

    /// The FFT's block sums equal the naive sums of the lags they stand for, to 1e-13 of the
    /// terms' sizes in f64 and 1e-6 in f32, over several blocks with a short last one,
    /// rectangular weights ([`CASES`]).
    #[test]
    fn the_fft_block_sums_equal_the_naive_sums_of_their_lags() {
        let dims = (3, 4);
        for (block, first, stride, samples, single) in CASES {
            let lags = Lags { first, stride, samples: samples.clone() };
            let levels = 6 * block + 5;
            let (w, x) = case_data(samples.end, levels, dims, single);
            let spectra = WeightSpectra::new(rows_of(&w, dims), dims, single, &lags, block).unwrap();
            let (mut worst, mut made) = (0.0f64, InputSpectra::default());
            for b in 0..levels.div_ceil(block) {
                let (n0, n1) = (b * block, (b * block + block).min(levels));
                let mut far = Mat::<f64>::zeros(dims.0, n1 - n0);
                spectra.add_block(&x[..n0 * dims.1], &mut made, b, -1.0, far.as_mut());
                for n in n0..n1 {
                    let (want, size) = naive(&w, dims, &lags, &x, n0, n);
                    for (i, v) in want.iter().enumerate() {
                        worst = worst.max((far[(i, n - n0)] + v).abs() / size.max(1.0));
                    }
                }
            }
            eprintln!("block {block}, stride {stride}, single {single}: {worst:.1e} of the terms' sizes");
            let bound = if single { 1e-6 } else { 1e-13 };
            assert!(worst < bound, "block {block}, stride {stride}, single {single}: {worst:e}");
        }
    }

    /// The dyadic levels, each summed once per S_i levels for the S_i that follow, add up to
    /// the naive sum over every lag from the base on, to the same tolerances.
    #[test]
    fn the_dyadic_levels_add_up_to_the_naive_sum_of_every_lag() {
        let dims = (3, 4);
        for (base, first, stride, samples, single) in CASES {
            let lags = Lags { first, stride, samples: samples.clone() };
            let levels = 9 * base + 5;
            let (w, x) = case_data(samples.end, levels, dims, single);
            let dyadic = DyadicSpectra::new(rows_of(&w, dims), dims, single, &lags, base).unwrap();
            assert!(dyadic.levels.len() >= 2, "base {base}, stride {stride}: several levels");
            let mut sums = Mat::<f64>::zeros(dims.0, levels);
            for level in &dyadic.levels {
                let (s, mut made) = (level.block(), InputSpectra::default());
                for start in (0..levels).step_by(s) {
                    let end = (start + s).min(levels);
                    level.add_block(
                        &x[..start * dims.1],
                        &mut made,
                        start / s,
                        1.0,
                        sums.as_mut().subcols_mut(start, end - start),
                    );
                }
            }
            let mut worst = 0.0f64;
            for n in 0..levels {
                let (want, size) = naive(&w, dims, &lags, &x, n + 1, n);
                for (i, v) in want.iter().enumerate() {
                    worst = worst.max((sums[(i, n)] - v).abs() / size.max(1.0));
                }
            }
            eprintln!(
                "base {base}, stride {stride}, single {single}: dyadic {worst:.1e} of the terms' sizes"
            );
            let bound = if single { 1e-6 } else { 1e-13 };
            assert!(worst < bound, "base {base}, stride {stride}, single {single}: {worst:e}");
        }
    }

    /// The FFT length of a one-shot convolution is the least 5-smooth number at least the one
    /// asked for.
    #[test]
    fn the_smooth_length_is_the_least_2_3_5_number_at_least_n() {
        for (n, want) in [(0, 2), (2, 2), (7, 8), (11, 12), (4802, 4860), (1025, 1080)] {
            assert_eq!(smooth_length(n), want, "n = {n}");
        }
    }
}
