//! The CQ history sums: the one home of the discrete convolutions that every BEM march steps
//! (eqs. 34-39), and the seam where a faster history algorithm or a Runge-Kutta method plugs in.
//!
//! A march at level n needs, for one or more weight sequences A_t^(k) with inputs x_t^(k),
//!
//! y^(n) = sum_t sign_t sum_{k<n} A_t^(n-k) x_t^(k)      (the part of eq. 34 known at step n),
//!
//! before it solves for x^(n). [`History`] keeps the inputs and computes y^(n) per block of
//! [`BLOCK`] levels: the part from levels before the block (the *far* part) is one matrix
//! product per lag for the whole block, so each A^(j) is read once per block rather than once
//! per step (the march is memory-bound otherwise); the part from the block's earlier levels
//! is the same per sub-block of [`SUB_BLOCK`] levels, and only the part from inside the
//! sub-block (the *near* part) is summed level by level. The far part's products run on the
//! thread pool in tasks of a fixed number of lags, whose sums are added in lag order: both
//! parts run in a fixed order, so the results do not depend on the thread count. A history
//! with a tail sums its lags of at least one block of [`FFT_BLOCK`] levels by FFT instead
//! (module `history_fft`), and its blocks start at multiples of the block.

use std::sync::Arc;

use faer::linalg::matmul::matmul;
use faer::{Accum, Mat, MatRef, Par};

use crate::history_fft::{DyadicSpectra, InputSpectra, Lags};

/// Levels per block of the history sums: each weight matrix is read once per block. On the
/// 20 cm cavity (N = 2400, 2 threads, medians of 3 interleaved), BEM seconds at 64 and 128:
/// direct 1.67 and 1.54, fast 1.01 and 0.92, decimated 0.95 and 0.88 (32 to 64, one thread,
/// before the sub-blocks: direct 3.58 to 3.10).
pub const BLOCK: usize = 128;

/// Levels per block of a history with a tail (fast or decimated), whose lags from one block
/// on are summed by FFT (module `history_fft`): the shorter the block, the fewer lags in the
/// direct products of a block's earlier levels, but the more often the FFT's shortest level
/// reads its spectra. 64 was the fastest of 32, 64 and 128 in `dem-runner bench-history` on
/// the 20 cm cavity's decimated history (N = 2400), 32 clearly slower, 128 within noise.
pub const FFT_BLOCK: usize = 64;

/// Levels per sub-block: the sums from a block's levels to a later sub-block of it are matrix
/// products, so the level-by-level near part covers at most this many lags.
pub const SUB_BLOCK: usize = 8;

/// One vector per time level, n = 0..=N.
pub type Levels = Vec<Vec<f64>>;

/// A borrowed stack of matrices (k-major, row-major), in memory or memory-mapped; of f64
/// unless a single-precision history's (`T = f32`).
#[derive(Debug)]
pub struct StackView<'a, T = f64> {
    /// Rows of each matrix.
    pub rows: usize,
    /// Columns of each matrix.
    pub cols: usize,
    /// All values.
    pub data: &'a [T],
}

impl<T> Clone for StackView<'_, T> {
    fn clone(&self) -> Self {
        *self
    }
}

impl<T> Copy for StackView<'_, T> {}

impl<'a, T> StackView<'a, T> {
    /// Number of matrices.
    pub fn len(&self) -> usize {
        self.data.len().checked_div(self.rows * self.cols).unwrap_or(0)
    }

    /// Whether it holds none.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The first `count` matrices (all of them if there are fewer).
    pub fn first(self, count: usize) -> Self {
        let m = self.rows * self.cols;
        Self { data: &self.data[..(count * m).min(self.data.len())], ..self }
    }

    /// Matrix k, row-major.
    pub fn matrix(&self, k: usize) -> &'a [T] {
        let m = self.rows * self.cols;
        &self.data[k * m..(k + 1) * m]
    }
}

/// A weight sequence as the march reads it: f64, or the single-precision lags of a decimated
/// history built with `bem.history_precision = "f32"` (docs/fast-history.md, "Single
/// precision"), whose lag 0, which enters the step's system rather than the history, is kept
/// in f64 beside them.
#[derive(Debug, Clone, Copy)]
pub enum StackRef<'a> {
    /// Every lag in f64.
    F64(StackView<'a>),
    /// The lags in f32, and lag 0 in f64 (empty for a tail's coarse samples).
    F32 {
        /// The lags, lag 0 among them (rounded; the history does not sum it).
        lags: StackView<'a, f32>,
        /// Lag 0 in f64, row-major.
        lag0: &'a [f64],
    },
}

impl<'a> From<StackView<'a>> for StackRef<'a> {
    fn from(v: StackView<'a>) -> Self {
        Self::F64(v)
    }
}

impl<'a> StackRef<'a> {
    /// Rows of each matrix.
    pub fn rows(&self) -> usize {
        match self {
            Self::F64(v) => v.rows,
            Self::F32 { lags, .. } => lags.rows,
        }
    }

    /// Columns of each matrix.
    pub fn cols(&self) -> usize {
        match self {
            Self::F64(v) => v.cols,
            Self::F32 { lags, .. } => lags.cols,
        }
    }

    /// Number of matrices.
    pub fn len(&self) -> usize {
        match self {
            Self::F64(v) => v.len(),
            Self::F32 { lags, .. } => lags.len(),
        }
    }

    /// Whether it holds none.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Lag 0 in f64, row-major.
    pub fn lag0(&self) -> &'a [f64] {
        match self {
            Self::F64(v) => v.matrix(0),
            Self::F32 { lag0, .. } => lag0,
        }
    }

    /// The f64 stack, None for single precision.
    pub fn as_f64(&self) -> Option<StackView<'a>> {
        match self {
            Self::F64(v) => Some(*v),
            Self::F32 { .. } => None,
        }
    }

    /// Matrix k in f64, row-major (converted from single precision).
    pub fn matrix_f64(&self, k: usize) -> std::borrow::Cow<'a, [f64]> {
        match self {
            Self::F64(v) => std::borrow::Cow::Borrowed(v.matrix(k)),
            Self::F32 { lags, .. } => {
                std::borrow::Cow::Owned(lags.matrix(k).iter().map(|&x| f64::from(x)).collect())
            }
        }
    }

    /// Whether its lags are in single precision.
    pub fn is_single(&self) -> bool {
        matches!(self, Self::F32 { .. })
    }

    /// y += A^(k) x at `rows`: an f64 dot product whatever the weights' precision.
    fn gemv_rows(&self, k: usize, rows: &[usize], x: &[f64], y: &mut [f64]) {
        match self {
            Self::F64(v) => gemv_rows(v.matrix(k), v.cols, rows, x, y),
            Self::F32 { lags, .. } => gemv_rows(lags.matrix(k), lags.cols, rows, x, y),
        }
    }
}

/// A decimated tail's coarse grid (docs/fast-history.md, "A decimated tail"): the weights of
/// lags l_m = `first_lag` + `stride` m are kept, and every lag k between them is their
/// interpolation R^(k) = sum_m phi(k - l_m) A^(l_m) by a Kaiser-windowed sinc of `half_width`
/// coarse samples either side (shape `beta`), normalised so that its weights at each lag sum to
/// one. The weights of lags before the coarse grid's reach are kept less R^(k), so the history
/// is sum_k (A^(k) - R^(k)) x^(n-k) over the window plus sum_m A^(l_m) v^(n - l_m), with v the
/// inputs filtered by phi.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Decimation {
    /// l_0, the first coarse lag.
    pub first_lag: usize,
    /// d, the lags between coarse samples.
    pub stride: usize,
    /// p, the coarse samples on either side of a lag that its interpolation uses.
    pub half_width: usize,
    /// The Kaiser window's shape.
    pub beta: f64,
}

impl Decimation {
    /// p d - 1: phi(j) is nonzero for |j| <= this.
    pub fn reach(&self) -> usize {
        self.half_width * self.stride - 1
    }

    /// The first lag whose weight the coarse samples reach, l_0 - p d + 1.
    pub fn first_reached_lag(&self) -> usize {
        self.first_lag - self.reach()
    }

    /// How many of the first coarse samples (of `count`) reach a lag below `lag`:
    /// l_m - reach < `lag`.
    pub fn samples_reaching_below(&self, lag: usize, count: usize) -> usize {
        (lag + self.reach()).saturating_sub(self.first_lag).div_ceil(self.stride).min(count)
    }

    /// The coarse samples m (of `count`) whose phi reaches lag k: |k - l_m| <= reach.
    pub fn samples_reaching(&self, k: usize, count: usize) -> std::ops::Range<usize> {
        let lo = (k.saturating_sub(self.reach()).max(self.first_lag) - self.first_lag).div_ceil(self.stride);
        let hi = ((k + self.reach()).checked_sub(self.first_lag)).map_or(0, |x| x / self.stride + 1);
        lo..hi.min(count).max(lo)
    }

    /// out += R^(k) = sum_m phi(k - l_m) A^(l_m) over the first `count` coarse samples,
    /// `sample(m)` giving A^(l_m) (or a slice of it), `phi` from [`Self::kernel`].
    pub fn interpolate_into<'s>(
        &self,
        phi: &[f64],
        k: usize,
        count: usize,
        sample: impl Fn(usize) -> &'s [f64],
        out: &mut [f64],
    ) {
        for m in self.samples_reaching(k, count) {
            let f = phi[k + self.reach() - (self.first_lag + self.stride * m)];
            for (o, b) in out.iter_mut().zip(sample(m)) {
                *o += f * b;
            }
        }
    }

    /// phi(j) for j = -reach..=reach (index j + reach).
    pub fn kernel(&self) -> Vec<f64> {
        let (d, r) = (self.stride as f64, self.reach() as isize);
        let p = self.half_width as f64;
        let i0 = |x: f64| {
            // The modified Bessel function I0 by its series (x up to about 20 here).
            let (mut term, mut sum, q) = (1.0f64, 1.0f64, x * x / 4.0);
            for k in 1..200 {
                term *= q / (k * k) as f64;
                sum += term;
                if term < sum * 1e-17 {
                    break;
                }
            }
            sum
        };
        let raw = |j: isize| {
            let x = j as f64 / d;
            if x.abs() >= p {
                return 0.0;
            }
            let sinc =
                if j == 0 { 1.0 } else { (std::f64::consts::PI * x).sin() / (std::f64::consts::PI * x) };
            sinc * i0(self.beta * (1.0 - (x / p).powi(2)).sqrt()) / i0(self.beta)
        };
        (-r..=r)
            .map(|j| {
                // Normalised over the coarse samples lag j's interpolation uses: j - d m.
                let phase = j.rem_euclid(self.stride as isize);
                let total: f64 =
                    (-r..=r).filter(|i| i.rem_euclid(self.stride as isize) == phase).map(raw).sum();
                raw(j) / total
            })
            .collect()
    }
}

/// A borrowed [`crate::history_tail::Tail`], in memory or memory-mapped.
#[derive(Debug, Clone, Copy)]
pub struct TailView<'a> {
    /// lambda_r (none for a decimated tail).
    pub poles: &'a [f64],
    /// B_r, or a decimated tail's coarse samples A^(l_m) (in f32 for a single-precision
    /// history).
    pub coefficients: StackRef<'a>,
    /// Some for a decimated tail.
    pub decimation: Option<Decimation>,
    /// Whether the history sums the window's and tail's lags of at least one block by FFT
    /// (`bem.history_sum`; module `history_fft`), else by matrix products.
    pub fft: bool,
}

impl TailView<'_> {
    /// The same tail, summed by FFT or not.
    pub fn summed_by_fft(self, fft: bool) -> Self {
        Self { fft, ..self }
    }

    /// The weight of lag k = J + 1 + m the tail stands for, row-major: sum_r lambda_r^m B_r
    /// (J = `window`), or a decimated tail's interpolation at lag k.
    pub fn weight(&self, window: usize, m: usize) -> Vec<f64> {
        let c = self.coefficients;
        let mut w = vec![0.0; c.rows() * c.cols()];
        if let Some(dec) = self.decimation {
            let samples: Vec<_> = (0..c.len()).map(|i| c.matrix_f64(i)).collect();
            dec.interpolate_into(&dec.kernel(), window + 1 + m, c.len(), |i| &samples[i], &mut w);
            return w;
        }
        for (r, &lam) in self.poles.iter().enumerate() {
            let f = lam.powi(m as i32);
            for (wi, b) in w.iter_mut().zip(c.matrix_f64(r).iter()) {
                *wi += f * b;
            }
        }
        w
    }

    /// The smallest lag the tail contributes to: J + 1 for poles, the coarse grid's reach for
    /// a decimated tail (its history at level n needs the inputs up to n minus this).
    fn first_lag(&self, window: usize) -> usize {
        self.decimation.map_or(window + 1, |d| d.first_reached_lag())
    }
}

/// A stack of N+1 real matrices, k-major, each row-major: entry (k, i, j) at
/// `data[(k * rows + i) * cols + j]`; of f64 unless a single-precision history's.
#[derive(Debug, Clone, PartialEq)]
pub struct Stack<T = f64> {
    /// Rows of each matrix.
    pub rows: usize,
    /// Columns of each matrix.
    pub cols: usize,
    /// The values.
    pub data: Vec<T>,
}

impl<T> Stack<T> {
    /// The stack as a borrowed view.
    pub fn view(&self) -> StackView<'_, T> {
        StackView { rows: self.rows, cols: self.cols, data: &self.data }
    }
}

impl Stack {
    /// The stack rounded to single precision.
    pub fn to_f32(&self) -> Stack<f32> {
        Stack { rows: self.rows, cols: self.cols, data: self.data.iter().map(|&x| x as f32).collect() }
    }
}

/// y += A x for a row-major A (`cols` columns, f64 or f32) restricted to `rows`, summed in f64.
pub(crate) fn gemv_rows<W: Copy + Into<f64>>(a: &[W], cols: usize, rows: &[usize], x: &[f64], y: &mut [f64]) {
    for (yi, &r) in y.iter_mut().zip(rows) {
        *yi += dot(&a[r * cols..(r + 1) * cols], x);
    }
}

/// Lanes of [`dot`]'s partial sums.
const LANES: usize = 8;

/// sum_i a_i b_i over `LANES` partial sums in a fixed order: the compiler may not reorder a
/// single running sum of floats, so that one would be a chain of dependent additions (the
/// near part of a history was a third of a decimated run); these vectorise, and the order
/// does not depend on anything but the length. The weights are f64, or f32 converted exactly.
fn dot<W: Copy + Into<f64>>(a: &[W], b: &[f64]) -> f64 {
    let n = a.len().min(b.len());
    let (a, b) = (&a[..n], &b[..n]);
    let mut lanes = [0.0; LANES];
    let (ca, cb) = (a.chunks_exact(LANES), b.chunks_exact(LANES));
    let (ra, rb) = (ca.remainder(), cb.remainder());
    for (pa, pb) in ca.zip(cb) {
        for ((l, &x), y) in lanes.iter_mut().zip(pa).zip(pb) {
            *l += x.into() * y;
        }
    }
    let mut tail = 0.0;
    for (&x, y) in ra.iter().zip(rb) {
        tail += x.into() * y;
    }
    let [l0, l1, l2, l3, l4, l5, l6, l7] = lanes;
    ((l0 + l4) + (l2 + l6)) + ((l1 + l5) + (l3 + l7)) + tail
}

/// One convolution of a history: the weights A^(k) and the sign it enters with.
#[derive(Debug, Clone, Copy)]
pub struct Term<'a> {
    /// A^(k), k = 0..=J; only lags k >= 1 enter the history. Without a tail, every lag the
    /// march reaches.
    pub weights: StackRef<'a>,
    /// +1 or -1.
    pub sign: f64,
    /// The lags k > J as a sum of geometric sequences ([`crate::history_tail`]), or none.
    pub tail: Option<TailView<'a>>,
}

impl<'a> Term<'a> {
    /// A term of direct weights only.
    pub fn direct(weights: StackView<'a>, sign: f64) -> Self {
        Self { weights: weights.into(), sign, tail: None }
    }

    /// An empty store of its inputs, in f32 too for single-precision weights.
    fn columns(&self) -> Columns {
        Columns::for_weights(&self.weights)
    }
}

/// One term's inputs (or a decimated tail's filtered inputs) as the columns of one
/// column-major matrix, so that the products take them without a copy; in f32 beside the f64
/// for weights in single precision, whose products run in f32.
#[derive(Debug, Clone, Default)]
struct Columns {
    rows: usize,
    f64: Vec<f64>,
    f32: Option<Vec<f32>>,
}

impl Columns {
    /// Empty, for the inputs of `weights` (one column per level, of its columns' length).
    fn for_weights(weights: &StackRef<'_>) -> Self {
        Self { rows: weights.cols(), f64: vec![], f32: weights.is_single().then(Vec::new) }
    }

    fn len(&self) -> usize {
        self.f64.len().checked_div(self.rows).unwrap_or(0)
    }

    fn push(&mut self, x: &[f64]) {
        self.f64.extend_from_slice(x);
        if let Some(s) = &mut self.f32 {
            s.extend(x.iter().map(|&v| v as f32));
        }
    }

    /// Column c, f64.
    fn column(&self, c: usize) -> &[f64] {
        &self.f64[c * self.rows..(c + 1) * self.rows]
    }
}

/// out += sign A x for the row-major A = matrix `k` of `a` and the `count` columns of `x` from
/// `first` on: in f64, or for single-precision weights in f32 (x rounded), the product's
/// entries then added to `out` in f64.
fn add_product(
    a: StackRef<'_>,
    k: usize,
    x: &Columns,
    (first, count): (usize, usize),
    sign: f64,
    out: faer::MatMut<'_, f64>,
    near: Option<&[f32]>,
) {
    let (rows, cols) = (a.rows(), a.cols());
    let range = first * cols..(first + count) * cols;
    match a {
        StackRef::F64(v) => {
            let ak = MatRef::from_row_major_slice(v.matrix(k), rows, cols);
            let xk = MatRef::from_column_major_slice(&x.f64[range], cols, count);
            matmul(out, Accum::Add, ak, xk, sign, Par::Seq);
        }
        StackRef::F32 { lags, .. } => {
            let x32 = x.f32.as_ref().expect("single-precision inputs beside single-precision weights");
            let size = rows * cols;
            let ak = match near.filter(|c| c.len() >= (k + 1) * size) {
                Some(c) => MatRef::from_column_major_slice(&c[k * size..(k + 1) * size], rows, cols),
                None => MatRef::from_row_major_slice(lags.matrix(k), rows, cols),
            };
            let xk = MatRef::from_column_major_slice(&x32[range], cols, count);
            let mut p = Mat::<f32>::zeros(rows, count);
            matmul(p.as_mut(), Accum::Replace, ak, xk, 1.0f32, Par::Seq);
            let mut out = out;
            for c in 0..count {
                let dst = out.as_mut().col_mut(c).try_as_col_major_mut().expect("a contiguous column");
                for (o, &v) in dst.as_slice_mut().iter_mut().zip(p.col_as_slice(c)) {
                    *o += sign * f64::from(v);
                }
            }
        }
    }
}

/// The running state of one term's tail: for poles, z_r^(n) = sum_{k > J}
/// lambda_r^(k - J - 1) x^(n-k), one vector per pole, after folding in the inputs
/// x^(0..folded); for a decimated tail, the filtered inputs v^(t) = sum_j phi(j) x^(t-j) for
/// t = -reach.. (column t + reach of `v`, column-major, `cols` rows), extended as the inputs
/// come.
#[derive(Debug, Clone)]
struct TailState {
    z: Vec<Vec<f64>>,
    v: Columns,
    folded: usize,
    phi: Vec<f64>,
}

impl TailState {
    fn new(tail: &TailView<'_>) -> Self {
        let (cols, v) = (tail.coefficients.cols(), Columns::for_weights(&tail.coefficients));
        match tail.decimation {
            Some(dec) => Self { z: vec![], v, folded: 0, phi: dec.kernel() },
            None => Self { z: vec![vec![0.0; cols]; tail.poles.len()], v, folded: 0, phi: vec![] },
        }
    }

    /// Folds in the inputs up to x^(n-J-1), for the tail of level n (J = `window`); for a
    /// decimated tail, filters every input there is: v^(t) for t + reach < the inputs' length
    /// (v^(t) needs x up to t + reach; each v^(t) is the same sum whenever it is made).
    fn advance(&mut self, tail: &TailView<'_>, input: &[Vec<f64>], n: usize, window: usize) {
        if let Some(dec) = tail.decimation {
            let reach = dec.reach();
            while self.v.len() < input.len() {
                let t = self.v.len() as isize - reach as isize;
                let mut v = vec![0.0; self.v.rows];
                for (i, &f) in self.phi.iter().enumerate() {
                    let level = t - (i as isize - reach as isize);
                    if level >= 0 && (level as usize) < input.len() {
                        for (vi, xi) in v.iter_mut().zip(&input[level as usize]) {
                            *vi += f * xi;
                        }
                    }
                }
                self.v.push(&v);
            }
            return;
        }
        while self.folded + window < n {
            let x = &input[self.folded];
            for (z, &lam) in self.z.iter_mut().zip(tail.poles) {
                for (zi, xi) in z.iter_mut().zip(x) {
                    *zi = lam * *zi + xi;
                }
            }
            self.folded += 1;
        }
    }

    /// The filtered input v^(n - l) of a decimated tail, None where it is zero (n - l below
    /// -reach).
    fn filtered(&self, dec: &Decimation, n: usize, l: usize) -> Option<&[f64]> {
        (n + dec.reach()).checked_sub(l).map(|i| {
            assert!(i < self.v.len(), "a decimated tail ahead of its inputs");
            self.v.column(i)
        })
    }

    /// out += sign sum_r B_r z_r at `rows` (level n), or sign sum_m A^(l_m) v^(n - l_m), over
    /// the poles r or coarse samples m in `samples`.
    fn add(
        &self,
        tail: &TailView<'_>,
        n: usize,
        rows: &[usize],
        sign: f64,
        samples: std::ops::Range<usize>,
        out: &mut [f64],
    ) {
        let mut acc = vec![0.0; rows.len()];
        let c = tail.coefficients;
        if let Some(dec) = tail.decimation {
            // The coarse lags grow with m: past the first whose v^(n - l_m) is zero, all are.
            for m in samples.start..samples.end.min(c.len()) {
                let Some(v) = self.filtered(&dec, n, dec.first_lag + dec.stride * m) else { break };
                c.gemv_rows(m, rows, v, &mut acc);
            }
        } else {
            for r in samples {
                c.gemv_rows(r, rows, &self.z[r], &mut acc);
            }
        }
        for (o, a) in out.iter_mut().zip(acc) {
            *o += sign * a;
        }
    }
}

/// A [`History`] as a checkpoint keeps it ([`History::saved`], [`History::resume`]).
#[derive(Debug, Clone, PartialEq)]
pub struct SavedHistory {
    /// x_t^(0..n), one sequence per term.
    pub inputs: Vec<Levels>,
    /// The first level of the current block.
    pub block_start: usize,
    /// Whether the current block's far part has been computed.
    pub block_computed: bool,
}

/// The history y^(n) of one or more convolutions with a common result (module docs), with
/// their inputs x_t^(0..n).
#[derive(Debug, Clone)]
pub struct History<'a> {
    terms: Vec<Term<'a>>,
    inputs: Vec<Levels>,
    /// The same inputs per term as the columns of one column-major matrix, so that the
    /// products take them without a copy.
    columns: Vec<Columns>,
    /// far[:, n - n0] = sum_t sign_t sum_{k < n0} A_t^(n-k) x_t^(k), levels n of this block,
    /// plus, for the levels of the current sub-block, the sum over k from n0 to its start.
    far: Mat<f64>,
    n0: usize,
    /// The start of the sub-block whose part from the block's earlier levels is in `far`.
    sub0: usize,
    /// Levels that will be asked for: blocks end there.
    end: usize,
    /// The tails' running sums, one per term (none for a direct term).
    tails: Vec<Option<TailState>>,
    /// Levels per block ([`block_for`]).
    block: usize,
    /// The far part by FFT of each term with a tail (none for a direct term).
    ffts: Vec<Option<TermFft>>,
    /// Per term with single-precision weights, its lags 0..block ([`near_columns`]).
    near32: Vec<Option<Vec<f32>>>,
    /// Lags or coarse samples per task of the products ([`items_per_task`]).
    per_task: usize,
    /// Wall time spent in [`Self::sum`] so far, for the run's report (nothing reads it back).
    summing: std::time::Duration,
}

/// A term's far part by FFT ([`crate::history_fft`]): its window's lags of at least one
/// block, and a decimated tail's coarse samples clear of the block (from sample `coarse.0`
/// on), in dyadic levels, with each level's running state.
#[derive(Debug, Clone)]
struct TermFft {
    window: Option<Arc<DyadicSpectra>>,
    coarse: Option<(usize, Arc<DyadicSpectra>)>,
    /// Per level of the window's, then the coarse samples'.
    levels: Vec<LevelState>,
}

/// One dyadic level's sums for the levels it was last summed for (their first level and the
/// sums), and the input spectra its partitions read.
#[derive(Debug, Clone, Default)]
struct LevelState {
    sums: Option<(usize, Mat<f64>)>,
    inputs: InputSpectra,
}

impl TermFft {
    /// None for a direct term, and for a tail whose window and samples are all within a block.
    fn new(term: &Term<'_>, block: usize) -> Option<Self> {
        let tail = term.tail.filter(|t| t.fft)?;
        let spectra = |s: StackRef<'_>, lags: Lags| {
            let cols = s.cols();
            let row = move |m: usize, i: usize, out: &mut [f64]| match s {
                StackRef::F64(v) => out.copy_from_slice(&v.matrix(m)[i * cols..(i + 1) * cols]),
                StackRef::F32 { lags, .. } => {
                    let r = &lags.matrix(m)[i * cols..(i + 1) * cols];
                    out.iter_mut().zip(r).for_each(|(o, &x)| *o = f64::from(x));
                }
            };
            DyadicSpectra::new(row, (s.rows(), cols), s.is_single(), &lags, block).map(Arc::new)
        };
        let w = term.weights;
        let window = spectra(w, Lags { first: 0, stride: 1, samples: block.min(w.len())..w.len() });
        let c = tail.coefficients;
        let coarse = tail.decimation.and_then(|dec| {
            // Sample m stands at lag l_m - reach of the filtered inputs' columns.
            let from = dec.samples_reaching_below(block, c.len());
            let lags = Lags { first: dec.first_reached_lag(), stride: dec.stride, samples: from..c.len() };
            spectra(c, lags).map(|s| (from, s))
        });
        let mut fft = Self { window, coarse, levels: vec![] };
        let levels: usize = fft.spectra().map(|d| d.levels.len()).sum();
        fft.levels = vec![LevelState::default(); levels];
        (levels > 0).then_some(fft)
    }

    /// The window's spectra, then the coarse samples'.
    fn spectra(&self) -> impl Iterator<Item = &DyadicSpectra> {
        self.window.iter().chain(self.coarse.iter().map(|c| &c.1)).map(|d| &**d)
    }

    /// The window's levels: the first of [`Self::levels`].
    fn window_levels(&self) -> usize {
        self.window.as_ref().map_or(0, |w| w.levels.len())
    }

    /// The first coarse sample the FFT sums (none: past every sample).
    fn coarse_from(&self) -> usize {
        self.coarse.as_ref().map_or(usize::MAX, |c| c.0)
    }
}

/// far[:, n - n0] += sign y^(n) for n in [n0, n0 + far's columns) from the dyadic `levels`
/// of a term, each level summed afresh for the S_i levels from n0 when n0 starts them
/// (`states`, one per level), of the inputs `columns` (levels 0..n0 at least, column-major).
fn add_levels(
    levels: &DyadicSpectra,
    states: &mut [LevelState],
    columns: &[f64],
    (n0, end): (usize, usize),
    sign: f64,
    far: &mut Mat<f64>,
) {
    for (level, state) in levels.levels.iter().zip(states) {
        let size = level.block();
        let start = n0 / size * size;
        if state.sums.as_ref().is_none_or(|s| s.0 != start) {
            let mut m = Mat::zeros(far.nrows(), size.min(end - start));
            level.add_block(columns, &mut state.inputs, start / size, 1.0, m.as_mut());
            state.sums = Some((start, m));
        }
        let (_, m) = state.sums.as_ref().expect("made above");
        let part = m.as_ref().subcols(n0 - start, far.ncols());
        let mut far = far.as_mut();
        far += faer::Scale(sign) * part;
    }
}

/// The lags 0..`count` of single-precision weights as column-major matrices, one after the
/// other (none for f64 weights): the near lags' products have few columns, and faer takes a
/// column-major f32 matrix without packing it first (1.5..2x in its micro-benchmark with 4..8
/// columns); their 4 MB for 126 DOFs and 64 lags are made once.
fn near_columns(weights: &StackRef<'_>, count: usize) -> Option<Vec<f32>> {
    let StackRef::F32 { lags, .. } = *weights else { return None };
    let (rows, cols, count) = (lags.rows, lags.cols, lags.len().min(count));
    let mut copy = vec![0f32; count * rows * cols];
    for (k, out) in copy.chunks_mut(rows * cols).enumerate() {
        let a = lags.matrix(k);
        for (j, column) in out.chunks_mut(rows).enumerate() {
            column.iter_mut().enumerate().for_each(|(i, v)| *v = a[i * cols + j]);
        }
    }
    Some(copy)
}

/// Levels per block of a history of `terms`: [`BLOCK`] without the FFT; with it
/// [`FFT_BLOCK`], unless a decimated tail's stride d does not divide twice that; then the
/// multiple of d / gcd(d, 2) nearest it, so that the FFT keeps a d-th of its coarse samples'
/// spectra ([`crate::history_fft`]).
fn block_for(terms: &[Term<'_>]) -> usize {
    let Some(tail) = terms.iter().find_map(|t| t.tail.filter(|t| t.fft)) else { return BLOCK };
    let stride = tail.decimation.map_or(1, |d| d.stride);
    let h = if stride.is_multiple_of(2) { stride / 2 } else { stride };
    if (2 * FFT_BLOCK).is_multiple_of(stride) { FFT_BLOCK } else { ((FFT_BLOCK + h / 2) / h * h).max(h) }
}

impl<'a> History<'a> {
    /// An empty history of `terms` (all with the same number of rows) whose levels will be
    /// asked for up to `end - 1`.
    ///
    /// # Panics
    /// If the terms do not have the same number of rows, or there are none.
    pub fn new(terms: Vec<Term<'a>>, end: usize) -> Self {
        let rows = terms.first().expect("a history of at least one convolution").weights.rows();
        assert!(terms.iter().all(|t| t.weights.rows() == rows), "every term has the same rows");
        // Not vec![..; n]: its clones would drop the capacity.
        let inputs = (0..terms.len()).map(|_| Vec::with_capacity(end.min(1 << 16))).collect();
        let tails = terms.iter().map(|t| t.tail.as_ref().map(TailState::new)).collect();
        let columns = terms.iter().map(Term::columns).collect();
        let block = block_for(&terms);
        let ffts: Vec<_> = terms.iter().map(|t| TermFft::new(t, block)).collect();
        let near32 = terms.iter().map(|t| near_columns(&t.weights, block)).collect();
        let per_task = items_per_task(&ffts);
        Self {
            terms,
            inputs,
            columns,
            far: Mat::zeros(rows, 0),
            n0: 0,
            sub0: 0,
            end,
            tails,
            block,
            ffts,
            near32,
            per_task,
            summing: std::time::Duration::ZERO,
        }
    }

    /// Bytes of the weights' spectra its FFT keeps (none for direct terms).
    pub fn spectra_bytes(&self) -> usize {
        self.ffts.iter().flatten().flat_map(TermFft::spectra).map(DyadicSpectra::bytes).sum()
    }

    /// Wall seconds spent in [`Self::sum`] so far (the march's share of the history's time;
    /// its making is timed by whoever makes it).
    pub fn summing_seconds(&self) -> f64 {
        self.summing.as_secs_f64()
    }

    /// Levels pushed so far: the level n whose history [`Self::far`] gives next.
    pub fn levels(&self) -> usize {
        self.inputs[0].len()
    }

    /// Input t, x_t^(0..n).
    pub fn input(&self, t: usize) -> &Levels {
        &self.inputs[t]
    }

    /// The inputs, one sequence per term.
    pub fn into_inputs(self) -> Vec<Levels> {
        self.inputs
    }

    /// Appends level n of every input, one vector per term.
    pub fn push(&mut self, level: Vec<Vec<f64>>) {
        assert_eq!(level.len(), self.terms.len(), "one vector per term");
        for ((input, columns), x) in self.inputs.iter_mut().zip(&mut self.columns).zip(level) {
            columns.push(&x);
            input.push(x);
        }
    }

    /// The far part of y^(n) at `rows`, n = [`Self::levels`]: from the levels before the
    /// current sub-block (a new block starts at n when n is past the last one), and the tails'
    /// terms summed level by level.
    pub fn far(&mut self, rows: &[usize]) -> Vec<f64> {
        let n = self.levels();
        if n >= self.n0 + self.far.ncols() {
            // The FFT's levels are whole blocks from level 0, so a history with them starts its
            // blocks at multiples of the block (a march may push level 0 before it asks for
            // level 1); a direct one where it is asked, as it always has.
            let fft = self.ffts.iter().any(Option::is_some);
            self.compute_block(if fft { n / self.block * self.block } else { n });
        }
        let sub = self.n0 + (n - self.n0) / SUB_BLOCK * SUB_BLOCK;
        if sub > self.sub0 {
            self.add_sub_block(sub);
        }
        let mut y: Vec<f64> = rows.iter().map(|&r| self.far[(r, n - self.n0)]).collect();
        let block = self.far.ncols();
        for ((term, input), state) in self.terms.iter().zip(&self.inputs).zip(&mut self.tails) {
            if let (Some(tail), Some(state)) = (&term.tail, state) {
                let by_level = tail_by_level(term, block);
                if !by_level.is_empty() {
                    state.advance(tail, input, n, term.weights.len() - 1);
                    state.add(tail, n, rows, term.sign, by_level, &mut y);
                }
            }
        }
        y
    }

    /// Starts the block at level `n0`: its far part from the levels before it, and the tails
    /// of the terms whose window covers the block.
    fn compute_block(&mut self, n0: usize) {
        self.n0 = n0;
        self.sub0 = n0;
        let n1 = (n0 + self.block).min(self.end).max(n0 + 1);
        self.far = Mat::zeros(self.far.nrows(), n1 - n0);
        // The FFT's partitions are whole blocks from level 0 (a block starts elsewhere only when
        // resumed from a checkpoint of a history without the FFT's blocks).
        let aligned = n0.is_multiple_of(self.block);
        let inputs = self.inputs.iter().zip(&self.columns);
        let terms = self.terms.iter().zip(inputs).zip(&mut self.tails).zip(&mut self.ffts).zip(&self.near32);
        for ((((term, (input, columns)), state), fft), near) in terms {
            let fft = fft.as_mut().filter(|_| aligned);
            let windows = fft.as_ref().map_or(0, |f| f.window_levels());
            let below = if windows > 0 { self.block } else { usize::MAX };
            let (far, block, tasks) = (&mut self.far, (n0, n1), self.per_task);
            add_far((term.weights, near.as_deref()), columns, 0, block, (term.sign, tasks), far, below);
            add_fft_and_tail(term, (input, columns), state, fft, (block, self.end), tasks, far);
        }
    }

    /// Adds to the far part of the sub-block starting at `sub` the sums from the block's levels
    /// before it: one matrix product per lag, so that a lag's weight is read once per sub-block
    /// rather than once per level.
    fn add_sub_block(&mut self, sub: usize) {
        self.sub0 = sub;
        let end = (sub + SUB_BLOCK).min(self.n0 + self.far.ncols());
        let mut part = Mat::zeros(self.far.nrows(), end - sub);
        for ((term, columns), near) in self.terms.iter().zip(&self.columns).zip(&self.near32) {
            let weights = (term.weights, near.as_deref());
            let how = (term.sign, self.per_task);
            add_far(weights, columns, self.n0, (sub, end), how, &mut part, usize::MAX);
        }
        let mut cols = self.far.as_mut().subcols_mut(sub - self.n0, end - sub);
        cols += part;
    }

    /// out += the near part of y^(n) at `rows`: from the levels of the current sub-block before
    /// n. Call after [`Self::far`] for the same n.
    pub fn add_near(&self, rows: &[usize], out: &mut [f64]) {
        let n = self.levels();
        for (term, input) in self.terms.iter().zip(&self.inputs) {
            let mut acc = vec![0.0; rows.len()];
            let from = self.sub0.max((n + 1).saturating_sub(term.weights.len()));
            for (k, xk) in input.iter().enumerate().take(n).skip(from) {
                term.weights.gemv_rows(n - k, rows, xk, &mut acc);
            }
            for (o, a) in out.iter_mut().zip(acc) {
                *o += term.sign * a;
            }
        }
    }

    /// What a checkpoint needs to continue bit for bit: the inputs and where the current
    /// block starts (0 when none has been computed).
    pub fn saved(&self) -> SavedHistory {
        SavedHistory {
            inputs: self.inputs.clone(),
            block_start: self.n0,
            block_computed: self.far.ncols() > 0,
        }
    }

    /// Continues from `saved` (of a history of the same terms): the inputs are put back and the
    /// current block's far part is recomputed from the same levels in the same order, so the
    /// sums that follow are the same bits as without the interruption.
    pub fn resume(&mut self, saved: SavedHistory) -> Result<(), String> {
        let SavedHistory { inputs, block_start, block_computed } = saved;
        let sizes_differ = inputs.len() != self.terms.len()
            || inputs.iter().zip(&self.terms).any(|(i, t)| i.iter().any(|x| x.len() != t.weights.cols()));
        if sizes_differ {
            return Err(format!(
                "the saved history has {} inputs of other sizes than this one's",
                inputs.len()
            ));
        }
        let n = inputs[0].len();
        if inputs.iter().any(|i| i.len() != n) || block_start > n || n > self.end {
            return Err(format!("the saved history is inconsistent ({n} levels, block at {block_start})"));
        }
        self.columns = self.terms.iter().map(Term::columns).collect();
        for (columns, input) in self.columns.iter_mut().zip(&inputs) {
            input.iter().for_each(|x| columns.push(x));
        }
        self.inputs = inputs;
        // The tails' sums are folded again from the first input, in the same order.
        self.tails = self.terms.iter().map(|t| t.tail.as_ref().map(TailState::new)).collect();
        self.ffts.iter_mut().flatten().for_each(|f| f.levels.fill(LevelState::default()));
        self.n0 = block_start;
        self.far = Mat::zeros(self.far.nrows(), 0);
        if block_computed {
            self.compute_block(block_start);
        }
        Ok(())
    }

    /// y^(n) at `rows`: far part, then near part.
    pub fn sum(&mut self, rows: &[usize]) -> Vec<f64> {
        let start = std::time::Instant::now();
        let mut y = self.far(rows);
        self.add_near(rows, &mut y);
        self.summing += start.elapsed();
        y
    }
}

/// far += a term's far part from its FFT's levels (window, then coarse samples) and its tail
/// summed per block, for the levels `block` = [n0, n1) of a history asked up to `end`.
fn add_fft_and_tail(
    term: &Term<'_>,
    (input, columns): (&[Vec<f64>], &Columns),
    state: &mut Option<TailState>,
    mut fft: Option<&mut TermFft>,
    ((n0, n1), end): ((usize, usize), usize),
    per_task: usize,
    far: &mut Mat<f64>,
) {
    let windows = fft.as_ref().map_or(0, |f| f.window_levels());
    if let Some(f) = fft.as_deref_mut()
        && let Some(w) = &f.window
    {
        add_levels(w, &mut f.levels[..windows], &columns.f64, (n0, end), term.sign, far);
    }
    if let (Some(tail), Some(state)) = (&term.tail, state)
        && (tail.decimation.is_some() || tail_by_block(term, n1 - n0))
    {
        let (window, fft_from) =
            (term.weights.len() - 1, fft.as_ref().map_or(usize::MAX, |f| f.coarse_from()));
        let how = (term.sign, per_task);
        add_tail_block(tail, state, input, window, (n0, n1), (how, fft_from), far);
        if let Some(f) = fft
            && let Some((_, c)) = &f.coarse
        {
            add_levels(c, &mut f.levels[windows..], &state.v.f64, (n0, end), term.sign, far);
        }
    }
}

/// Whether a term's tail is summed per block of `block` levels: when the first lag it
/// contributes to is at least the block's length, the tail of every level in it needs only
/// inputs from before the block.
fn tail_by_block(term: &Term<'_>, block: usize) -> bool {
    term.tail.is_some_and(|t| block <= t.first_lag(term.weights.len() - 1))
}

/// The terms of a tail (poles or coarse samples) summed level by level in blocks of `block`
/// levels: every pole unless [`tail_by_block`]; of a decimated tail, the first coarse samples,
/// whose reach enters the block (l_m - reach < `block`). The others are summed per block
/// ([`add_tail_block`]).
fn tail_by_level(term: &Term<'_>, block: usize) -> std::ops::Range<usize> {
    match term.tail {
        Some(TailView { decimation: Some(dec), coefficients, .. }) => {
            0..dec.samples_reaching_below(block, coefficients.len())
        }
        Some(t) if !tail_by_block(term, block) => 0..t.poles.len(),
        _ => 0..0,
    }
}

/// far[:, n - n0] += sign sum_r B_r z_r^(n) for the levels n in [n0, n1) (the tail's first
/// lag at least the block's length): the running sums z_r^(n) of the block as the columns of
/// one matrix per pole, so that each B_r is read once per block. The state is left at level
/// n0. A decimated tail: sign sum_m A^(l_m) [v^(n0 - l_m) .. v^(n1 - 1 - l_m)], one product
/// per coarse sample, over the samples whose reach clears the block (the first few, which
/// need inputs from inside it, are summed level by level: [`tail_by_level`]), below sample
/// `fft_from` (those from it on are the FFT's).
fn add_tail_block(
    tail: &TailView<'_>,
    state: &mut TailState,
    input: &[Vec<f64>],
    window: usize,
    (n0, n1): (usize, usize),
    ((sign, per_task), fft_from): ((f64, usize), usize),
    far: &mut Mat<f64>,
) {
    let b = tail.coefficients;
    if let Some(dec) = tail.decimation {
        state.advance(tail, input, n0, window);
        let state = &*state;
        // The samples reaching into the block are summed level by level; those whose v^(n - l_m)
        // is zero at every level of it (n - l_m < -reach) not at all.
        let by_level = dec.samples_reaching_below(n1 - n0, b.len());
        let reached = dec.samples_reaching_below(n1, b.len()).min(fft_from);
        add_by_tasks(by_level..reached, per_task, far, |m, far| {
            let l = dec.first_lag + dec.stride * m;
            // Below `reached`, l - reach < n1: the sample reaches a level of the block.
            let lo = n0.max(l.saturating_sub(dec.reach()));
            // v^(lo - l) .. v^(n1 - 1 - l): columns lo - l + reach on, all made (advanced to n0).
            let columns = (lo + dec.reach() - l, n1 - lo);
            add_product(b, m, &state.v, columns, sign, far.as_mut().subcols_mut(lo - n0, n1 - lo), None);
        });
        return;
    }
    state.advance(tail, input, n0, window);
    let b = b.as_f64().expect("a tail of poles in f64");
    for (r, (z0, &lam)) in state.z.iter().zip(tail.poles).enumerate() {
        let mut z = Mat::<f64>::zeros(b.cols, n1 - n0);
        let mut zi = z0.clone();
        for i in 0..n1 - n0 {
            if i > 0 && n0 + i > window {
                let x = &input[n0 + i - 1 - window];
                for (a, xv) in zi.iter_mut().zip(x) {
                    *a = lam * *a + xv;
                }
            }
            for (c, &a) in zi.iter().enumerate() {
                z[(c, i)] = a;
            }
        }
        let br = MatRef::from_row_major_slice(b.matrix(r), b.rows, b.cols);
        matmul(far.as_mut(), Accum::Add, br, z.as_ref(), sign, Par::Seq);
    }
}

/// far[:, n - n0] += sign * sum_j A^(j) x^(n-j) over the levels `from` <= n - j < n0 and the
/// lags j the stack holds below `lags_below`, for n in [n0, n1): one matrix product per lag j
/// (A^(j) read once), with single-precision weights from their column-major lags where given
/// ([`near_columns`]). `past` holds x^(0..n0) as the columns of a column-major matrix.
fn add_far(
    (stack, near): (StackRef<'_>, Option<&[f32]>),
    past: &Columns,
    from: usize,
    (n0, n1): (usize, usize),
    (sign, per_task): (f64, usize),
    far: &mut Mat<f64>,
    lags_below: usize,
) {
    add_by_tasks(1..(n1 - from).min(stack.len()).min(lags_below), per_task, far, |j, far| {
        let (lo, hi) = (n0.max(from + j), n1.min(n0 + j));
        if lo < hi {
            add_product(
                stack,
                j,
                past,
                (lo - j, hi - lo),
                sign,
                far.as_mut().subcols_mut(lo - n0, hi - lo),
                near,
            );
        }
    });
}

/// Items (lags or coarse samples) per task of [`add_by_tasks`] in a history without the FFT:
/// its blocks' far parts have hundreds of lags.
const ITEMS_PER_TASK: usize = 64;

/// Items per task of [`add_by_tasks`] in a history whose far lags go by FFT: its products are
/// the 63 lags below one block, which one task of [`ITEMS_PER_TASK`] would leave to one thread
/// (rayon runs a single task on the calling thread).
const NEAR_ITEMS_PER_TASK: usize = 8;

/// The task size of a history's products: fixed by its terms, never by the thread count, so
/// that the bits do not depend on it. A history without FFT keeps [`ITEMS_PER_TASK`] and the
/// bits it has always had.
fn items_per_task(ffts: &[Option<TermFft>]) -> usize {
    if ffts.iter().any(Option::is_some) { NEAR_ITEMS_PER_TASK } else { ITEMS_PER_TASK }
}

/// far += the sum over `items` of what `add(item, part)` adds to a zero matrix `part`: the
/// items in fixed tasks of `per_task` on the thread pool, each task's part added to `far` in
/// the items' order, so the bits depend on the items only, not on the thread count.
fn add_by_tasks(
    items: std::ops::Range<usize>,
    per_task: usize,
    far: &mut Mat<f64>,
    add: impl Fn(usize, &mut Mat<f64>) + Sync,
) {
    use rayon::prelude::*;
    let (rows, cols) = (far.nrows(), far.ncols());
    let starts: Vec<usize> = items.clone().step_by(per_task).collect();
    let parts: Vec<Mat<f64>> = starts
        .into_par_iter()
        .map(|a| {
            let mut part = Mat::zeros(rows, cols);
            for item in a..(a + per_task).min(items.end) {
                add(item, &mut part);
            }
            part
        })
        .collect();
    for part in parts {
        *far += part;
    }
}

/// The full convolution sum_{k<=n} P^(n-k) u^(k) for every n (lag 0 included): the internal
/// points of eq. (35), evaluated after a march from its whole history. With a tail, the lags
/// beyond P's near window come from it.
///
/// The inputs are all known, so the direct lags are one matrix product per lag and block of
/// [`BLOCK`] levels, the blocks on the thread pool; each level sums its lags in ascending
/// order whatever the threads. With a decimated tail, everything is one FFT convolution
/// instead (docs/fast-history.md, "Where the time went").
pub fn full_convolution(p: StackView<'_>, tail: Option<TailView<'_>>, u: &[Vec<f64>]) -> Levels {
    use rayon::prelude::*;
    if let Some(tail) = tail.filter(|t| t.decimation.is_some())
        && !u.is_empty()
    {
        return full_convolution_decimated(p, tail, u);
    }
    let levels = u.len();
    let inputs = Mat::<f64>::from_fn(p.cols, levels, |r, c| u[c][r]);
    let starts: Vec<usize> = (0..levels).step_by(BLOCK).collect();
    let blocks: Vec<Mat<f64>> = starts
        .into_par_iter()
        .map(|n0| {
            let n1 = (n0 + BLOCK).min(levels);
            let mut y = Mat::zeros(p.rows, n1 - n0);
            for j in 0..p.len().min(n1) {
                let lo = n0.max(j);
                let pj = MatRef::from_row_major_slice(p.matrix(j), p.rows, p.cols);
                let x = inputs.as_ref().subcols(lo - j, n1 - lo);
                matmul(y.as_mut().subcols_mut(lo - n0, n1 - lo), Accum::Add, pj, x, 1.0, Par::Seq);
            }
            y
        })
        .collect();
    let rows: Vec<usize> = (0..p.rows).collect();
    let mut state = tail.as_ref().map(TailState::new);
    (0..levels)
        .map(|n| {
            let block = &blocks[n / BLOCK];
            let mut y: Vec<f64> = (0..p.rows).map(|r| block[(r, n % BLOCK)]).collect();
            if let (Some(tail), Some(state)) = (&tail, &mut state) {
                state.advance(tail, u, n, p.len() - 1);
                state.add(tail, n, &rows, 1.0, 0..tail.coefficients.len(), &mut y);
            }
            y
        })
        .collect()
}

/// [`full_convolution`] with a decimated tail, by FFT: the window's lags convolve the inputs,
/// the coarse samples (at lags l_m - reach) the filtered inputs v^(t - reach) (t from 0),
/// every level at once ([`crate::history_fft::convolve_known`]). Summed by level it cost a
/// matrix-vector product per coarse sample and level: 87 ms of the 20 cm cavity's 2.4 s run,
/// against 22 to 34 by FFT.
fn full_convolution_decimated(p: StackView<'_>, tail: TailView<'_>, u: &[Vec<f64>]) -> Levels {
    let dec = tail.decimation.expect("a decimated tail");
    let (levels, cols, c) = (u.len(), p.cols, tail.coefficients);
    let mut state = TailState::new(&tail);
    state.advance(&tail, u, levels, p.len() - 1);
    let x: Vec<f64> = u.iter().flatten().copied().collect();
    let v = &state.v.f64[..levels * cols];
    let entry = |m: usize, q: usize| match c {
        StackRef::F64(s) => s.matrix(m)[q],
        StackRef::F32 { lags, .. } => f64::from(lags.matrix(m)[q]),
    };
    let sequences = |i: usize, j: usize, w: &mut [f64], cs: &mut [f64]| {
        for (k, wk) in w.iter_mut().enumerate().take(p.len()) {
            *wk = p.matrix(k)[i * cols + j];
        }
        for m in 0..c.len() {
            match (dec.first_lag + dec.stride * m).checked_sub(dec.reach()) {
                Some(k) if k < levels => cs[k] = entry(m, i * cols + j),
                _ => break,
            }
        }
    };
    crate::history_fft::convolve_known((p.rows, cols, levels), sequences, &x, v)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// sum_{k = from..=n} A^(k) x^(n-k) at row r, for weights by lag `weight` (cols columns).
    fn naive(weight: &dyn Fn(usize) -> Vec<f64>, x: &[Vec<f64>], n: usize, from: usize, r: usize) -> f64 {
        let cols = x[0].len();
        (from..=n).map(|k| (0..cols).map(|c| weight(k)[r * cols + c] * x[n - k][c]).sum::<f64>()).sum()
    }

    /// A history of `term` marched to `stop` with inputs `x(n)`, saved and resumed, gives the
    /// `sums` of a straight march (all rows, every level) bit for bit from there on.
    fn assert_resumes_with_the_same_bits(
        term: Term<'_>,
        sums: &[Vec<f64>],
        stop: usize,
        x: &dyn Fn(usize) -> Vec<f64>,
    ) {
        let (len, all): (usize, Vec<usize>) = (sums.len(), (0..term.weights.rows()).collect());
        let mut straight = History::new(vec![term], len);
        for n in 0..stop {
            straight.sum(&all);
            straight.push(vec![x(n)]);
        }
        let mut resumed = History::new(vec![term], len);
        resumed.resume(straight.saved()).unwrap();
        for (n, want) in sums.iter().enumerate().skip(stop) {
            let got = resumed.sum(&all);
            assert!(got.iter().zip(want).all(|(a, b)| a.to_bits() == b.to_bits()), "resumed, level {n}");
            resumed.push(vec![x(n)]);
        }
    }

    /// The largest difference of [`full_convolution`] of `u` from the naive sum of `weight`.
    fn full_convolution_error(
        near: StackView<'_>,
        tail: TailView<'_>,
        weight: &dyn Fn(usize) -> Vec<f64>,
        u: &[Vec<f64>],
    ) -> f64 {
        let full = full_convolution(near, Some(tail), u);
        let mut worst = 0.0f64;
        for (n, y) in full.iter().enumerate() {
            for (r, g) in y.iter().enumerate() {
                worst = worst.max((g - naive(weight, u, n, 0, r)).abs());
            }
        }
        worst
    }

    /// The lanes' sum equals the plain sum at every length around a multiple of the lanes,
    /// the remainder included.
    #[test]
    fn a_dot_in_lanes_equals_the_plain_sum_at_every_length() {
        for n in 0..4 * LANES + 3 {
            let a: Vec<f64> = (0..n).map(|i| (i as f64 * 0.7).sin()).collect();
            let b: Vec<f64> = (0..n).map(|i| (i as f64 * 1.3).cos()).collect();
            let plain: f64 = a.iter().zip(&b).map(|(x, y)| x * y).sum();
            let scale: f64 = a.iter().zip(&b).map(|(x, y)| (x * y).abs()).sum();
            assert!((dot(&a, &b) - plain).abs() <= 4.0 * f64::EPSILON * scale, "length {n}");
        }
    }

    /// The far part's tasks are fixed by the lags and the coarse samples, not by the threads: a
    /// history of a direct term and a decimated one, each over several tasks, gives the same
    /// bits on one thread as on three.
    #[test]
    fn a_history_gives_the_same_bits_on_any_number_of_threads() {
        use crate::history_tail::Tail;
        use crate::operators::Stack;
        let (rows, cols, len) = (4, 11, 4 * BLOCK + 7);
        let a: Vec<f64> = (0..len * rows * cols).map(|q| (q as f64 * 0.37).sin()).collect();
        let direct = StackView { rows, cols, data: &a };
        let window = BLOCK + 10;
        let near: Vec<f64> = (0..(window + 1) * rows * cols).map(|q| (q as f64 * 0.53).cos()).collect();
        let near = StackView { rows, cols, data: &near };
        let dec = Decimation { first_lag: BLOCK + 8, stride: 2, half_width: 2, beta: 9.0 };
        let count = (len + dec.reach() - dec.first_lag) / dec.stride + 1;
        assert!(len - 1 > ITEMS_PER_TASK && count > ITEMS_PER_TASK, "several tasks in each term");
        let c: Vec<f64> = (0..count * rows * cols).map(|q| (q as f64 * 0.61).cos()).collect();
        let tail = Tail { poles: vec![], coefficients: Stack { rows, cols, data: c }, decimation: Some(dec) };
        let decimated = Term { weights: near.into(), sign: -1.0, tail: Some(tail.view()) };
        assert!(tail_by_block(&decimated, BLOCK));
        let x = |n: usize, s: f64| (0..cols).map(|c| ((n * cols + c) as f64 * s).sin()).collect::<Vec<_>>();
        let all: Vec<usize> = (0..rows).collect();
        let run = |threads: usize| {
            let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
            pool.install(|| {
                let mut h = History::new(vec![Term::direct(direct, 1.0), decimated], len);
                let mut sums = vec![];
                for n in 0..len {
                    sums.push(h.sum(&all));
                    h.push(vec![x(n, 0.3), x(n, 0.7)]);
                }
                sums
            })
        };
        let (one, three) = (run(1), run(3));
        for (n, (a, b)) in one.iter().zip(&three).enumerate() {
            assert!(a.iter().zip(b).all(|(p, q)| p.to_bits() == q.to_bits()), "level {n}");
        }
    }

    /// A decimated history in single precision (window and coarse samples in f32) equals the
    /// naive double loop over the f64 values of its f32 weights, to the rounding of its inputs
    /// and of its per-lag f32 sums (at most 1e-6 of the sum of the terms' sizes, measured 2e-8;
    /// f32's epsilon is 1.2e-7), with its grid reaching into the first block and clear of it;
    /// and it gives the same bits on one thread as on three, and resumed.
    #[test]
    fn a_single_precision_history_equals_the_naive_sum_of_its_rounded_weights() {
        use crate::history_tail::Tail;
        let (rows, cols, len) = (3, 5, 5 * BLOCK + 3);
        let x = |n: usize| (0..cols).map(|c| ((n * cols + c) as f64 * 0.21).cos()).collect::<Vec<f64>>();
        let all: Vec<usize> = (0..rows).collect();
        for (window, first_lag) in [(12, 8), (2 * BLOCK + 20, 2 * BLOCK + 10)] {
            let dec = Decimation { first_lag, stride: 3, half_width: 2, beta: 9.0 };
            let count = (len + dec.reach() - first_lag) / 3 + 1;
            let c: Vec<f64> = (0..count * rows * cols).map(|q| (q as f64 * 0.61).cos()).collect();
            let near: Vec<f64> = (0..(window + 1) * rows * cols).map(|q| (q as f64 * 0.37).sin()).collect();
            let (near, c) = (Stack { rows, cols, data: near }, Stack { rows, cols, data: c });
            let (near32, c32) = (near.to_f32(), c.to_f32());
            // The f64 values of the rounded weights, as an f64 history of them sums them.
            let back =
                |s: &Stack<f32>| Stack { rows, cols, data: s.data.iter().map(|&v| f64::from(v)).collect() };
            let (near_r, c_r) = (back(&near32), back(&c32));
            let tail = Tail { poles: vec![], coefficients: c_r.clone(), decimation: Some(dec) };
            let view = tail.view();
            let weight = |k: usize| {
                let mut w = if k >= 1 { view.weight(0, k - 1) } else { vec![0.0; rows * cols] };
                if k <= window {
                    for (a, b) in w.iter_mut().zip(near_r.view().matrix(k)) {
                        *a += b;
                    }
                }
                w
            };
            let single = Term {
                weights: StackRef::F32 { lags: near32.view(), lag0: near.view().matrix(0) },
                sign: -1.0,
                tail: Some(TailView {
                    poles: &[],
                    coefficients: StackRef::F32 { lags: c32.view(), lag0: &[] },
                    decimation: Some(dec),
                    fft: true,
                }),
            };
            let u: Vec<Vec<f64>> = (0..len).map(x).collect();
            let run = |threads: usize| {
                let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
                pool.install(|| {
                    let mut h = History::new(vec![single], len);
                    let mut sums = vec![];
                    for n in 0..len {
                        sums.push(h.sum(&all));
                        h.push(vec![x(n)]);
                    }
                    sums
                })
            };
            let (one, three) = (run(1), run(3));
            let w: Vec<Vec<f64>> = (0..len).map(weight).collect();
            let mut worst = 0.0f64;
            for (n, (a, b)) in one.iter().zip(&three).enumerate() {
                assert!(
                    a.iter().zip(b).all(|(p, q)| p.to_bits() == q.to_bits()),
                    "window {window}, level {n}"
                );
                for (r, g) in a.iter().enumerate() {
                    let terms = (1..=n).flat_map(|k| (0..cols).map(move |c| (k, c)));
                    let (want, scale) = terms.fold((0.0, 0.0), |(s, a), (k, c)| {
                        let t = w[k][r * cols + c] * u[n - k][c];
                        (s - t, a + t.abs())
                    });
                    worst = worst.max((g - want).abs() / f64::max(scale, 1.0));
                }
            }
            // A resumed one continues with the same bits (its f32 inputs are rounded again).
            assert_resumes_with_the_same_bits(single, &one, 2 * BLOCK + 5, &x);
            eprintln!("window {window}: single precision vs naive {worst:.2e} of the terms' sizes");
            assert!(worst < 1e-6 && worst > 0.0, "window {window}: single precision vs naive {worst:e}");
        }
    }

    /// Two random-ish stacks: the blocked sum equals the naive double loop, level by level,
    /// across several block boundaries, for a history of one and of two signed terms.
    #[test]
    fn blocked_history_equals_the_naive_sum() {
        let (rows, cols, len) = (3, 2, 3 * BLOCK + 5);
        let val = |k: usize, i: usize, j: usize, seed: f64| ((k * 7 + i * 3 + j) as f64 * seed).sin();
        let a: Vec<f64> = (0..len * rows * cols).map(|q| val(q / 6, q % 6 / 2, q % 2, 0.37)).collect();
        let b: Vec<f64> = (0..len * rows * cols).map(|q| val(q / 6, q % 6 / 2, q % 2, 0.91)).collect();
        let (va, vb) = (StackView { rows, cols, data: &a }, StackView { rows, cols, data: &b });
        let x = |n: usize, s: f64| vec![(n as f64 * s).cos(), (n as f64 * s * 1.3).sin()];
        let all: Vec<usize> = (0..rows).collect();
        let mut h = History::new(vec![Term::direct(va, 1.0), Term::direct(vb, -1.0)], len);
        let mut worst = 0.0f64;
        for n in 0..len {
            let got = h.sum(&all);
            for (r, g) in got.iter().enumerate() {
                let mut want = 0.0;
                for k in 0..n {
                    for c in 0..cols {
                        want += va.matrix(n - k)[r * cols + c] * x(k, 0.2)[c]
                            - vb.matrix(n - k)[r * cols + c] * x(k, 0.5)[c];
                    }
                }
                worst = worst.max((g - want).abs());
            }
            h.push(vec![x(n, 0.2), x(n, 0.5)]);
        }
        assert!(worst < 1e-12, "blocked vs naive: {worst:e}");
        assert_eq!(h.input(1).len(), len);
    }

    /// A history whose weights end at a near window of J lags and go on as a tail equals the
    /// naive double loop over the weights the tail stands for, across block boundaries and
    /// for windows shorter and longer than a block; and so does the full convolution.
    #[test]
    fn a_history_with_a_tail_equals_the_naive_sum_of_its_weights() {
        use crate::history_tail::Tail;
        use crate::operators::Stack;
        let (rows, cols, len) = (3, 2, 4 * BLOCK + 7);
        let poles = [0.5, 0.9, 0.99];
        let b: Vec<f64> = (0..poles.len() * rows * cols).map(|q| (q as f64 * 0.73).cos()).collect();
        let tail =
            Tail { poles: poles.to_vec(), coefficients: Stack { rows, cols, data: b }, decimation: None };
        let x = |n: usize| vec![(n as f64 * 0.2).cos(), (n as f64 * 0.3).sin()];
        let all: Vec<usize> = (0..rows).collect();
        for window in [3, BLOCK + 5] {
            let near: Vec<f64> = (0..(window + 1) * rows * cols).map(|q| (q as f64 * 0.37).sin()).collect();
            let near = StackView { rows, cols, data: &near };
            let view = tail.view();
            let weight = |k: usize| {
                if k <= window { near.matrix(k).to_vec() } else { view.weight(window, k - window - 1) }
            };
            let mut h = History::new(vec![Term { weights: near.into(), sign: -1.0, tail: Some(view) }], len);
            let mut worst = 0.0f64;
            let u: Vec<Vec<f64>> = (0..len).map(x).collect();
            for n in 0..len {
                let got = h.sum(&all);
                for (r, g) in got.iter().enumerate() {
                    worst = worst.max((g + naive(&weight, &u, n, 1, r)).abs());
                }
                h.push(vec![x(n)]);
            }
            assert!(worst < 1e-11, "window {window}: tail vs naive {worst:e}");
            let worst = full_convolution_error(near, view, &weight, &u);
            assert!(worst < 1e-11, "window {window}: full convolution vs naive {worst:e}");
        }
    }

    /// A history with a decimated tail equals the naive double loop over the weights it stands
    /// for (the window's plus the coarse samples' interpolation, where both reach), with its
    /// grid reaching into the first block (summed per level) or clear of it (per block); so
    /// does the full convolution; and a resumed one continues with the same bits.
    #[test]
    fn a_history_with_a_decimated_tail_equals_the_naive_sum_of_its_weights() {
        use crate::history_tail::Tail;
        use crate::operators::Stack;
        let (rows, cols, len) = (3, 2, 5 * BLOCK + 3);
        let x = |n: usize| vec![(n as f64 * 0.2).cos(), (n as f64 * 0.3).sin()];
        let all: Vec<usize> = (0..rows).collect();
        for (window, first_lag) in [(12, 8), (2 * BLOCK + 20, 2 * BLOCK + 10)] {
            let dec = Decimation { first_lag, stride: 3, half_width: 2, beta: 9.0 };
            let count = (len + dec.reach() - first_lag) / 3 + 1;
            let c: Vec<f64> = (0..count * rows * cols).map(|q| (q as f64 * 0.61).cos()).collect();
            let tail =
                Tail { poles: vec![], coefficients: Stack { rows, cols, data: c }, decimation: Some(dec) };
            let view = tail.view();
            let near: Vec<f64> = (0..(window + 1) * rows * cols).map(|q| (q as f64 * 0.37).sin()).collect();
            let near = StackView { rows, cols, data: &near };
            // Lag k's weight: the window's (k <= J) plus the interpolation (weight(0, k - 1) is lag k).
            let weight = |k: usize| {
                let mut w = if k >= 1 { view.weight(0, k - 1) } else { vec![0.0; rows * cols] };
                if k <= window {
                    for (a, b) in w.iter_mut().zip(near.matrix(k)) {
                        *a += b;
                    }
                }
                w
            };
            let u: Vec<Vec<f64>> = (0..len).map(x).collect();
            // Its far lags by FFT (bem.history_sum = "fft") and by matrix products ("products").
            for fft in [true, false] {
                let term = Term { weights: near.into(), sign: -1.0, tail: Some(view.summed_by_fft(fft)) };
                assert_eq!(
                    tail_by_block(&term, BLOCK),
                    first_lag > BLOCK + dec.reach() - 1,
                    "window {window}"
                );
                let mut h = History::new(vec![term], len);
                assert_eq!(h.spectra_bytes() > 0, fft && len > FFT_BLOCK, "window {window}, fft {fft}");
                // Stride 3 does not divide 2 x 64: the FFT's block is 63; the products keep 128.
                assert_eq!(h.block, if fft { 63 } else { BLOCK }, "window {window}, fft {fft}");
                let (mut worst, mut sums) = (0.0f64, vec![]);
                for n in 0..len {
                    let got = h.sum(&all);
                    for (r, g) in got.iter().enumerate() {
                        worst = worst.max((g + naive(&weight, &u, n, 1, r)).abs());
                    }
                    sums.push(got);
                    h.push(vec![x(n)]);
                }
                assert!(worst < 1e-11, "window {window}, fft {fft}: decimated tail vs naive {worst:e}");
                assert_resumes_with_the_same_bits(term, &sums, 2 * BLOCK + 5, &x);
            }
            let worst = full_convolution_error(near, view, &weight, &u);
            assert!(worst < 1e-11, "window {window}: full convolution vs naive {worst:e}");
        }
    }

    /// A resumed history with a tail continues with the same bits, its tail summed per level
    /// (window shorter than a block) or per block.
    #[test]
    fn a_resumed_history_with_a_tail_gives_the_same_bits() {
        for window in [10, BLOCK + 2] {
            let (rows, cols, len) = (2, 2, 4 * BLOCK);
            let near: Vec<f64> = (0..(window + 1) * rows * cols).map(|q| (q as f64 * 0.37).sin()).collect();
            let near = StackView { rows, cols, data: &near };
            let b: Vec<f64> = (0..2 * rows * cols).map(|q| (q as f64 * 0.5).cos()).collect();
            let poles = [0.7, 0.95];
            let tail = TailView {
                poles: &poles,
                coefficients: StackView { rows, cols, data: &b }.into(),
                decimation: None,
                fft: true,
            };
            let term = Term { weights: near.into(), sign: 1.0, tail: Some(tail) };
            let x = |n: usize| vec![(n as f64 * 0.2).cos(), (n as f64 * 0.3).sin()];
            let all: Vec<usize> = (0..rows).collect();
            for stop in [BLOCK + 3, 2 * BLOCK] {
                let mut straight = History::new(vec![term], len);
                let (mut sums, mut saved) = (vec![], None);
                for n in 0..len {
                    if n == stop {
                        saved = Some(straight.saved());
                    }
                    sums.push(straight.sum(&all));
                    straight.push(vec![x(n)]);
                }
                let mut resumed = History::new(vec![term], len);
                resumed.resume(saved.unwrap()).unwrap();
                for (n, want) in sums.iter().enumerate().skip(stop) {
                    let got = resumed.sum(&all);
                    let same = got.iter().zip(want).all(|(a, b)| a.to_bits() == b.to_bits());
                    assert!(same, "window {window}, stop {stop}, level {n}");
                    resumed.push(vec![x(n)]);
                }
            }
        }
    }

    #[test]
    fn a_resumed_history_gives_the_same_bits_mid_block_and_at_a_boundary() {
        let (rows, cols, len) = (3, 2, 3 * BLOCK + 5);
        let a: Vec<f64> = (0..len * rows * cols).map(|q| (q as f64 * 0.37).sin()).collect();
        let va = StackView { rows, cols, data: &a };
        let x = |n: usize| vec![(n as f64 * 0.2).cos(), (n as f64 * 0.3).sin()];
        let all: Vec<usize> = (0..rows).collect();
        for stop in
            [0, 1, BLOCK / 2, BLOCK, BLOCK + 3, BLOCK + SUB_BLOCK, BLOCK + 2 * SUB_BLOCK + 3, 2 * BLOCK]
        {
            let mut straight = History::new(vec![Term::direct(va, 1.0)], len);
            let mut sums = vec![];
            let mut saved = None;
            for n in 0..len {
                if n == stop {
                    saved = Some(straight.saved());
                }
                sums.push(straight.sum(&all));
                straight.push(vec![x(n)]);
            }
            let mut resumed = History::new(vec![Term::direct(va, 1.0)], len);
            resumed.resume(saved.unwrap()).unwrap();
            for (n, want) in sums.iter().enumerate().skip(stop) {
                let got = resumed.sum(&all);
                assert!(
                    got.iter().zip(want).all(|(a, b)| a.to_bits() == b.to_bits()),
                    "stop {stop}, level {n}"
                );
                resumed.push(vec![x(n)]);
            }
        }
    }
}
