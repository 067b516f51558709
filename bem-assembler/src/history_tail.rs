//! The fast history's tail (issue 15, docs/fast-history.md): a weight sequence A^(k) kept
//! directly for its near window k <= J and, beyond it, as a short sum of geometric sequences
//!
//! A^(k) ~ sum_r lambda_r^(k - J - 1) B_r,   k > J,   0 < lambda_r < 1 real,
//!
//! so that the history of the tail is sum_r B_r z_r^(n) with
//! z_r^(n) = lambda_r z_r^(n-1) + x^(n-J-1): constant work and memory per step, however long
//! the run ([`crate::history::History`] steps it). The poles are fixed, log-spaced time
//! constants; the B_r are the least-squares fit over every lag the assembler computed.
//!
//! Why real poles: the tail of a 2D exterior problem is a smooth algebraic decay (its
//! generating function has a branch point at zeta = 1), which real exponentials of
//! log-spaced rates follow over many decades. What they do not follow is the band of the
//! mesh's own waves near c_s / (2h), which rings on in the weights of long lags; the fit
//! leaves it out, and the error it measures says how much that is (issue 15's note).

use crate::Result;
pub use crate::history::{Decimation, TailView};
use crate::history::{Stack, StackView};
use crate::mesh::{P2, Region};
use bemdem_model::case::FastHistory;
use faer::linalg::matmul::matmul;
use faer::{Accum, Mat, MatRef, Par};

/// A tail as the store keeps it: poles lambda_r and coefficients B_r (one matrix per pole,
/// of the weights' shape, pole-major, row-major).
#[derive(Debug, Clone, PartialEq)]
pub struct Tail {
    /// lambda_r, in (0, 1) (none for a decimated tail).
    pub poles: Vec<f64>,
    /// B_r, or a decimated tail's coarse samples.
    pub coefficients: Stack,
    /// Some for a decimated tail ([`decimate_tail`]).
    pub decimation: Option<Decimation>,
}

impl Tail {
    /// The tail as a borrowed view.
    pub fn view(&self) -> TailView<'_> {
        TailView {
            poles: &self.poles,
            coefficients: self.coefficients.view().into(),
            decimation: self.decimation,
            fft: true,
        }
    }
}

/// `count` poles lambda = exp(-1 / tau) with time constants tau (in steps) log-spaced from
/// 2 steps to four times the `lags` the fit covers: from the fastest change a tail of the
/// near window still has to its slowest, past the fitted lags.
pub fn log_spaced_poles(count: usize, lags: usize) -> Vec<f64> {
    let (lo, hi) = (2.0f64, (4.0 * lags as f64).max(4.0));
    (0..count)
        .map(|r| {
            let f = if count > 1 { r as f64 / (count - 1) as f64 } else { 1.0 };
            (-1.0 / (lo * (hi / lo).powf(f))).exp()
        })
        .collect()
}

/// A fitted tail and how well it stands for the weights it replaces.
#[derive(Debug, Clone)]
pub struct TailFit {
    /// The tail.
    pub tail: Tail,
    /// max over the fitted lags k > J and entries of |fit - A^(k)|, over max |A^(k)| of all lags.
    pub max_error: f64,
    /// sum over the fitted lags k > J of max_entry |fit - A^(k)|, over max |A^(k)| of all lags
    /// (for S that is S^(0)'s): a bound on the history's error for inputs of size one, relative
    /// to the largest single weight.
    pub sum_error: f64,
}

/// Fits the tail of `stack` beyond its first `window + 1` weights (lags 0..=J) with `poles`,
/// by least squares over every further lag of the stack (one fit for all entries: the poles
/// are shared, so it is one small SVD and two passes over the weights).
///
/// # Panics
/// If a stack with entries holds no lag beyond the window, or there are no poles.
pub fn fit_tail(stack: StackView<'_>, window: usize, poles: &[f64]) -> TailFit {
    let (rows, cols, size) = (stack.rows, stack.cols, stack.rows * stack.cols);
    if size == 0 {
        // P of a case without point probes in the BEM region.
        let coefficients = Stack { rows, cols, data: vec![] };
        return TailFit {
            tail: Tail { poles: poles.to_vec(), coefficients, decimation: None },
            max_error: 0.0,
            sum_error: 0.0,
        };
    }
    let lags = stack.len().checked_sub(window + 1).filter(|&l| l > 0).expect("lags beyond the window");
    assert!(!poles.is_empty(), "at least one pole");
    let r = poles.len();
    // V (lags x R): V[m][r] = lambda_r^m, m = k - J - 1.
    let v = nalgebra::DMatrix::<f64>::from_fn(lags, r, |m, c| poles[c].powi(m as i32));
    let svd = v.clone().svd(true, true);
    let (u, vt) = (svd.u.expect("U"), svd.v_t.expect("V^T"));
    let cut = svd.singular_values.max() * 1e-13;
    // B = V^+ T = W diag(1/sigma) U^T T, T the tail's weights (lags x size, row-major).
    let t = MatRef::from_row_major_slice(&stack.data[(window + 1) * size..], lags, size);
    let ut = Mat::<f64>::from_fn(r, lags, |i, m| u[(m, i)]);
    let mut utt = Mat::<f64>::zeros(r, size);
    matmul(utt.as_mut(), Accum::Replace, ut.as_ref(), t, 1.0, Par::Seq);
    let pinv = Mat::<f64>::from_fn(r, r, |i, j| {
        let s = svd.singular_values[j];
        if s > cut { vt[(j, i)] / s } else { 0.0 }
    });
    let mut b = Mat::<f64>::zeros(r, size);
    matmul(b.as_mut(), Accum::Replace, pinv.as_ref(), utt.as_ref(), 1.0, Par::Seq);
    let coefficients: Vec<f64> =
        (0..r).flat_map(|i| (0..size).map(move |j| (i, j))).map(|(i, j)| b[(i, j)]).collect();
    let tail = Tail {
        poles: poles.to_vec(),
        coefficients: Stack { rows, cols, data: coefficients },
        decimation: None,
    };
    // The error, lag by lag (one lag's fit in memory at a time).
    let largest = stack.data.iter().fold(0.0f64, |a, x| a.max(x.abs()));
    let (mut max_err, mut sum_err) = (0.0f64, 0.0);
    for m in 0..lags {
        let fit = tail.view().weight(window, m);
        let e = fit.iter().zip(stack.matrix(window + 1 + m)).map(|(f, t)| (f - t).abs()).fold(0.0, f64::max);
        max_err = max_err.max(e);
        sum_err += e;
    }
    let ratio = |a: f64, b: f64| if b > 0.0 { a / b } else { 0.0 };
    TailFit { tail, max_error: ratio(max_err, largest), sum_error: ratio(sum_err, largest) }
}

/// p of a decimated tail: coarse samples on either side of a lag in its interpolation.
pub const DECIMATION_HALF_WIDTH: usize = 12;

/// The Kaiser shape of a decimated tail's sinc. Its pass band's ripple, about 1e-5 of the
/// weights at 9 with p = 8, sets the error's floor where the tail is long. Measured on the
/// 20 cm cavity (stride 4 from lag 200, sum of the lags' largest errors over the largest
/// weight): 1.1e-6 (9, p = 8), 1.4e-7 (12, p = 12), 6.1e-8 (15, p = 16); from lag 104,
/// 9.4e-6, 4.5e-6 and 3.3e-6.
pub const DECIMATION_BETA: f64 = 12.0;

/// The strides tried, largest first.
pub const DECIMATION_STRIDES: [usize; 5] = [8, 6, 4, 3, 2];

/// R^(k) = sum_m phi(k - l_m) A^(l_m) of the coarse samples of `stack` on the grid of `dec`
/// (row-major, one lag), the samples up to lag `last`.
fn interpolated(stack: StackView<'_>, dec: &Decimation, phi: &[f64], k: usize, last: usize) -> Vec<f64> {
    let mut w = vec![0.0; stack.rows * stack.cols];
    let count = (last - dec.first_lag) / dec.stride + 1;
    dec.interpolate_into(phi, k, count, |m| stack.matrix(dec.first_lag + dec.stride * m), &mut w);
    w
}

/// The largest entry of |R^(k) - A^(k)| for each lag k in `lags`, on the grid of `dec`. By
/// chunks of entries, so that the coarse samples a run of lags shares stay in cache (the
/// weights of a few hundred lags do not fit).
fn lag_errors(stack: StackView<'_>, dec: &Decimation, lags: std::ops::Range<usize>) -> Vec<f64> {
    use rayon::prelude::*;
    const CHUNK: usize = 512;
    let (phi, size) = (dec.kernel(), stack.rows * stack.cols);
    let count = (stack.len() - 1 - dec.first_lag) / dec.stride + 1;
    let chunks: Vec<Vec<f64>> = (0..size.div_ceil(CHUNK))
        .into_par_iter()
        .map(|c| {
            let (lo, hi) = (c * CHUNK, ((c + 1) * CHUNK).min(size));
            let mut acc = vec![0.0; hi - lo];
            lags.clone()
                .map(|k| {
                    acc.iter_mut().for_each(|a| *a = 0.0);
                    let sample = |m: usize| &stack.matrix(dec.first_lag + dec.stride * m)[lo..hi];
                    dec.interpolate_into(&phi, k, count, sample, &mut acc);
                    acc.iter().zip(&stack.matrix(k)[lo..hi]).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max)
                })
                .collect()
        })
        .collect();
    (0..lags.len()).map(|i| chunks.iter().map(|c| c[i]).fold(0.0, f64::max)).collect()
}

/// A decimated tail of `stack` beyond the window J (lags 0..=J kept): the coarse samples of
/// `dec` up to the lag that lag N = `steps` needs (the stack must hold N + reach lags), its
/// error over the lags J < k <= N, and the window's weights less the interpolation where the
/// grid reaches into it.
///
/// # Panics
/// If the stack is shorter than N + reach + 1 lags, or the grid starts before its reach.
pub fn decimate_tail(
    stack: StackView<'_>,
    window: usize,
    dec: Decimation,
    steps: usize,
) -> (TailFit, Vec<f64>) {
    let (rows, cols, size) = (stack.rows, stack.cols, stack.rows * stack.cols);
    let reach = dec.reach();
    if size == 0 {
        // P of a case without point probes in the BEM region.
        let tail =
            Tail { poles: vec![], coefficients: Stack { rows, cols, data: vec![] }, decimation: Some(dec) };
        return (TailFit { tail, max_error: 0.0, sum_error: 0.0 }, vec![]);
    }
    assert!(dec.first_lag > reach && stack.len() > steps + reach, "a decimated tail's grid and lags");
    let last = steps + reach;
    let count = (last - dec.first_lag) / dec.stride + 1;
    let data: Vec<f64> =
        (0..count).flat_map(|m| stack.matrix(dec.first_lag + dec.stride * m).iter().copied()).collect();
    let tail = Tail { poles: vec![], coefficients: Stack { rows, cols, data }, decimation: Some(dec) };
    let phi = dec.kernel();
    let mut near = stack.first(window + 1).data.to_vec();
    for k in dec.first_reached_lag()..=window {
        let r = interpolated(stack, &dec, &phi, k, last);
        for (w, x) in near[k * size..(k + 1) * size].iter_mut().zip(r) {
            *w -= x;
        }
    }
    let errors = if size == 0 { vec![] } else { lag_errors(stack, &dec, window + 1..steps + 1) };
    let largest = stack.first(steps + 1).data.iter().fold(0.0f64, |a, x| a.max(x.abs()));
    let ratio = |a: f64| if largest > 0.0 { a / largest } else { 0.0 };
    let fit = TailFit {
        tail,
        max_error: ratio(errors.iter().fold(0.0, |a: f64, &b| a.max(b))),
        sum_error: ratio(errors.iter().sum()),
    };
    (fit, near)
}

/// The decimation of S that stores the fewest weights with its error (sum over the lags of
/// the largest entry error, over the largest weight) within `tol`: strides from
/// [`DECIMATION_STRIDES`] (or `stride`), windows J + 1 a multiple of the stride from where the
/// grid's reach clears a history block (or `window`, rounded up so). None when no stride and
/// window meet `tol` with fewer weights than the direct history.
pub fn choose_decimation(
    s: StackView<'_>,
    steps: usize,
    tol: f64,
    window: Option<usize>,
    stride: Option<usize>,
) -> Option<(usize, Decimation)> {
    let half_width = DECIMATION_HALF_WIDTH;
    let strides: Vec<usize> = stride.map_or(DECIMATION_STRIDES.to_vec(), |d| vec![d]);
    let largest = s.first(steps + 1).data.iter().fold(0.0f64, |a, x| a.max(x.abs()));
    if s.rows * s.cols == 0 || largest == 0.0 {
        return None;
    }
    let mut best: Option<(usize, usize, Decimation)> = None;
    for d in strides {
        let reach = half_width * d - 1;
        // J + 1 = a, a multiple of d, the grid from l_0 = a - p d, reaching back to
        // l_0 - reach = a - 2 p d + 1, at least lag 1: level n's tail needs inputs before n.
        let a_min = 2 * half_width * d;
        let a_from = window.map_or(a_min, |j| (j + 1).max(a_min).next_multiple_of(d));
        if a_from >= steps || s.len() <= steps + reach {
            continue;
        }
        let grid =
            Decimation { first_lag: a_from - half_width * d, stride: d, half_width, beta: DECIMATION_BETA };
        // The error from each lag to N, relative to the largest weight.
        let e = lag_errors(s, &grid, a_from..steps + 1);
        let mut suffix = vec![0.0; e.len() + 1];
        for i in (0..e.len()).rev() {
            suffix[i] = suffix[i + 1] + e[i] / largest;
        }
        let last = if window.is_some() { a_from } else { steps - 1 };
        // The smallest window within tol stores the fewest weights with this stride.
        if let Some(a) = (a_from..=last).step_by(d).find(|&a| suffix[a - a_from] <= tol) {
            let first_lag = a - half_width * d;
            let stored = a + (steps + reach - first_lag) / d + 1;
            if stored < steps + 1 && best.is_none_or(|b| stored < b.0) {
                best = Some((stored, a, Decimation { first_lag, ..grid }));
            }
        }
    }
    best.map(|(_, a, dec)| (a - 1, dec))
}

/// A fast history's windows, poles and fitted lags for one geometry ([`plan`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HistoryPlan {
    /// J of S.
    pub window: usize,
    /// J_P of P, at least J.
    pub probe_window: usize,
    /// Poles of both tails.
    pub poles: usize,
    /// The lags the tails are fitted over (more than either window plus the poles).
    pub fit_lags: usize,
    /// The fit error of S accepted.
    pub tol: f64,
    /// N, the steps the run marches (the fitted lags may be fewer).
    pub steps: usize,
    /// Some for a decimated history ([`decimate_tail`]): its stride, when the case gives it.
    /// The window is then the case's, or 0 for the assembler's choice.
    pub decimated: Option<Option<usize>>,
    /// A decimated history's weights in single precision.
    pub single: bool,
}

impl HistoryPlan {
    /// The contour the assembly samples: the fitted lags' for poles, N plus the reach of the
    /// widest grid for a decimated history (its coarse samples lie up to p d - 1 lags past N).
    pub fn sampled_contour(&self, contour: &crate::cq::Contour) -> crate::cq::Contour {
        match self.decimated {
            Some(stride) => contour
                .shortened(self.steps + DECIMATION_HALF_WIDTH * stride.unwrap_or(DECIMATION_STRIDES[0])),
            None => contour.shortened(self.fit_lags),
        }
    }
}

/// The fewest steps a decimated history is built for: below, its window (at least 2 p d lags,
/// 96 to 192) and the grid's reach past N leave little to decimate, and the history is direct.
pub const MIN_DECIMATED_STEPS: usize = 257;

/// The fast history of `case` on `mesh` ([`plan`] of its settings, `coupled` the nodes the
/// history couples), or None for a direct one; a bounded region is refused ([`radiates`]).
pub fn plan_of(
    case: &bemdem_model::case::Case,
    mesh: &crate::mesh::BoundaryMesh,
    contour: &crate::cq::Contour,
    c_s: f64,
    coupled: &[P2],
    points: &[P2],
) -> Result<Option<HistoryPlan>> {
    let Some(spec) = case.bem.fast_history() else { return Ok(None) };
    if spec.decimated.is_none() {
        // A decimated history needs no decay: a grid that misses the ringing fails its tol.
        radiates(mesh.region)?;
    }
    Ok(plan(spec, contour.steps, contour.dt, c_s, coupled, points))
}

/// Refuses a fast history for a bounded BEM region: its weights ring on undamped (its energy
/// stays in it), so no decaying tail stands for them. Measured on rod-bem.toml at Δt = 1e-5 s:
/// the fit passed `history_tol` (it cannot see the ringing), and the tip's RMS error went from
/// 2.4 % to 372 %.
pub fn radiates(region: Region) -> Result<()> {
    if region == Region::Bounded {
        return Err(crate::Error::Case {
            key: "bem.history".into(),
            problem: "\"fast\" needs a BEM region that radiates (exterior or half-plane): a bounded one rings on undamped and its weights have no decaying tail; leave bem.history out".into(),
        });
    }
    Ok(())
}

/// Steps an S wave takes over `distance`, with a fifth more and 20 steps of margin: what a near
/// window must cover, for the direct arrivals are not a smooth tail.
fn crossing_steps(distance: f64, c_s: f64, dt: f64) -> usize {
    (1.2 * distance / (c_s * dt)).ceil() as usize + 20
}

/// The plan of a fast history for a march of `steps` BEM steps of `dt`: J the S wave's time
/// across the `interface` nodes (unless the case gives it), J_P its time from the farthest
/// interface node to the farthest probe `point`, the fit over every lag of the run unless
/// `fit_lags` is given. None when N is too short for a tail to pay (the history is then
/// direct).
pub fn plan(
    spec: FastHistory,
    steps: usize,
    dt: f64,
    c_s: f64,
    interface: &[P2],
    points: &[P2],
) -> Option<HistoryPlan> {
    if let Some(stride) = spec.decimated {
        let window = spec.window.unwrap_or(0);
        return (steps >= MIN_DECIMATED_STEPS).then_some(HistoryPlan {
            window,
            probe_window: window,
            poles: 0,
            fit_lags: steps,
            tol: spec.tol,
            steps,
            decimated: Some(stride),
            single: spec.single,
        });
    }
    let farthest = |from: &[P2], to: &[P2]| {
        from.iter().flat_map(|a| to.iter().map(move |b| (a - b).norm())).fold(0.0, f64::max)
    };
    let window = spec.window.unwrap_or_else(|| crossing_steps(farthest(interface, interface), c_s, dt));
    let probe_window = window.max(crossing_steps(farthest(points, interface), c_s, dt));
    let fit_lags = spec.fit_lags.unwrap_or(steps).min(steps);
    (fit_lags > probe_window + spec.poles).then_some(HistoryPlan {
        window,
        probe_window,
        poles: spec.poles,
        fit_lags,
        tol: spec.tol,
        steps,
        decimated: None,
        single: false,
    })
}

/// The tails of a fast history's operators: S kept for lags 0..=J, P for 0..=J_P, the rest
/// fitted.
#[derive(Debug, Clone)]
pub struct OperatorTails {
    /// The near window J of S.
    pub window: usize,
    /// The near window J_P of P.
    pub probe_window: usize,
    /// The lags the tails were fitted over (the weights the assembly computed).
    pub fit_lags: usize,
    /// S's tail.
    pub stiffness: TailFit,
    /// P's tail (no rows when the case has no point probes in the BEM region).
    pub probes: TailFit,
    /// A single-precision decimated history's weights as the march sums them: S's window
    /// (lags 0..=J, lag 0 rounded too but not summed) and its coarse samples, rounded to f32.
    pub single: Option<SingleWeights>,
}

/// The f32 weights of a single-precision decimated history ([`OperatorTails::single`]).
#[derive(Debug, Clone, PartialEq)]
pub struct SingleWeights {
    /// S^(0..=J), the window less the interpolation where the grid reaches it.
    pub window: Stack<f32>,
    /// The coarse samples S^(l_m).
    pub coarse: Stack<f32>,
    /// The rounding's error measured as a decimated tail's is ([`TailFit::sum_error`]): the
    /// sum over the lags 1..=J of the largest entry's rounding, plus d times that over the
    /// coarse samples (each stands for d lags), over the largest weight.
    pub rounding_error: f64,
}

impl SingleWeights {
    /// `window` (S^(0..=J)) and `coarse` (samples d lags apart) rounded to f32, and their
    /// rounding's error.
    pub fn round(window: &Stack, coarse: &Stack, stride: usize) -> Self {
        let (window32, coarse32) = (window.to_f32(), coarse.to_f32());
        let size = window.rows * window.cols;
        let largest = window.data.iter().chain(&coarse.data).fold(0.0f64, |a, x| a.max(x.abs()));
        let worst = |a: &[f64], b: &[f32]| {
            a.chunks(size.max(1))
                .zip(b.chunks(size.max(1)))
                .map(|(x, y)| x.iter().zip(y).map(|(p, &q)| (p - f64::from(q)).abs()).fold(0.0, f64::max))
                .collect::<Vec<f64>>()
        };
        let near: f64 = worst(&window.data, &window32.data).iter().skip(1).sum();
        let far: f64 = worst(&coarse.data, &coarse32.data).iter().sum();
        let rounding_error = if largest > 0.0 { (near + stride as f64 * far) / largest } else { 0.0 };
        Self { window: window32, coarse: coarse32, rounding_error }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A decimated history is planned from [`MIN_DECIMATED_STEPS`] steps on, and a shorter
    /// run's history is direct (the build says so).
    #[test]
    fn a_decimated_history_is_planned_from_its_fewest_steps_on() {
        let spec = FastHistory {
            window: None,
            poles: 16,
            fit_lags: None,
            tol: 1e-7,
            decimated: Some(None),
            single: false,
        };
        let at = |steps| plan(spec, steps, 1e-3, 1.0, &[P2::new(1.0, 0.0)], &[]);
        assert!(at(MIN_DECIMATED_STEPS - 1).is_none());
        let planned = at(MIN_DECIMATED_STEPS).expect("planned");
        assert_eq!((planned.steps, planned.decimated), (MIN_DECIMATED_STEPS, Some(None)));
    }

    /// A stack whose tail is exactly a sum of the poles' sequences is fitted to rounding, and
    /// the fitted tail's weights are the stack's.
    #[test]
    fn a_tail_made_of_the_poles_is_recovered_to_rounding() {
        let (rows, cols, window, lags) = (3, 2, 5, 400);
        let poles = log_spaced_poles(6, lags);
        let b = |r: usize, j: usize| ((r * 7 + j) as f64 * 0.61).sin();
        let mut data = vec![];
        for k in 0..=window + lags {
            for j in 0..rows * cols {
                data.push(if k <= window {
                    (k + j) as f64
                } else {
                    (0..poles.len()).map(|r| poles[r].powi((k - window - 1) as i32) * b(r, j)).sum()
                });
            }
        }
        let fit = fit_tail(StackView { rows, cols, data: &data }, window, &poles);
        assert!(fit.max_error < 1e-10, "max error {:e}", fit.max_error);
        for m in [0, 17, lags - 1] {
            let w = fit.tail.view().weight(window, m);
            let want = &data[(window + 1 + m) * rows * cols..][..rows * cols];
            let err = w.iter().zip(want).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
            assert!(err < 1e-10, "lag {m}: {err:e}");
        }
    }

    /// A band-limited decaying stack (its frequencies below a fifth of the coarsest grid's
    /// Nyquist) is decimated at the widest stride, with each lag's error at the window's pass-band
    /// ripple (about 1e-5 of the tail: measured sum 2.9e-6 here); the
    /// window plus the interpolation gives the stack's weights back; white noise finds no stride.
    #[test]
    fn a_band_limited_stack_is_decimated_at_the_widest_stride_and_noise_is_not() {
        let (rows, cols, steps) = (2, 3, 1200);
        let lags = steps + DECIMATION_HALF_WIDTH * DECIMATION_STRIDES[0];
        // As CQ weights: a large first lag, then a small slow tail.
        let smooth = |k: usize, j: usize| {
            let t = k as f64;
            let tail = (-t / 400.0).exp() * ((0.011 + 0.002 * j as f64) * t).cos() + 0.5 * (-t / 100.0).exp();
            if k == 0 { 1.0 } else { 1e-3 * tail }
        };
        let data: Vec<f64> = (0..=lags).flat_map(|k| (0..rows * cols).map(move |j| smooth(k, j))).collect();
        let stack = StackView { rows, cols, data: &data };
        let (window, dec) = choose_decimation(stack, steps, 1e-5, None, None).expect("a stride");
        assert_eq!(dec.stride, 8, "{dec:?}");
        let (fit, near) = decimate_tail(stack, window, dec, steps);
        eprintln!("window {window}, {dec:?}: sum error {:e}", fit.sum_error);
        assert!(fit.sum_error <= 1e-5, "{}", fit.sum_error);
        let view = fit.tail.view();
        let near = StackView { rows, cols, data: &near };
        for k in [1, dec.first_reached_lag(), window, window + 1, steps / 2, steps] {
            let mut w = view.weight(0, k - 1);
            if k <= window {
                for (a, b) in w.iter_mut().zip(near.matrix(k)) {
                    *a += b;
                }
            }
            let err = w.iter().zip(stack.matrix(k)).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
            let bound = if k <= window { 1e-15 } else { 1e-7 };
            assert!(err < bound, "lag {k}: {err:e}");
        }
        // A sequence with no band limit: every stride misses it.
        let mut seed = 1u64;
        let noise: Vec<f64> = (0..=lags * rows * cols)
            .map(|_| {
                seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
                (seed >> 11) as f64 / (1u64 << 53) as f64 - 0.5
            })
            .take((lags + 1) * rows * cols)
            .collect();
        let noisy = StackView { rows, cols, data: &noise };
        assert!(choose_decimation(noisy, steps, 1e-2, None, None).is_none());
    }

    /// An algebraic tail, (k + 1)^-2 as a 2D wake decays, is followed to a small fraction of
    /// its size by 16 log-spaced poles, and more poles follow it better.
    #[test]
    fn an_algebraic_tail_is_followed_by_log_spaced_poles() {
        let (window, lags) = (50, 2000);
        let data: Vec<f64> = (0..=window + lags).map(|k| ((k + 1) as f64).powi(-2)).collect();
        let view = StackView { rows: 1, cols: 1, data: &data };
        let e8 = fit_tail(view, window, &log_spaced_poles(8, lags)).sum_error;
        let e16 = fit_tail(view, window, &log_spaced_poles(16, lags)).sum_error;
        assert!(e16 < 1e-4 && e16 < e8 / 10.0, "8 poles {e8:e}, 16 poles {e16:e}");
    }
}
