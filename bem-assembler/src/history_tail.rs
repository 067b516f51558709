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
pub use crate::history::TailView;
use crate::history::{Stack, StackView};
use crate::mesh::{P2, Region};
use bemdem_model::case::FastHistory;
use faer::linalg::matmul::matmul;
use faer::{Accum, Mat, MatRef, Par};

/// A tail as the store keeps it: poles lambda_r and coefficients B_r (one matrix per pole,
/// of the weights' shape, pole-major, row-major).
#[derive(Debug, Clone, PartialEq)]
pub struct Tail {
    /// lambda_r, in (0, 1).
    pub poles: Vec<f64>,
    /// B_r.
    pub coefficients: Stack,
}

impl Tail {
    /// The tail as a borrowed view.
    pub fn view(&self) -> TailView<'_> {
        TailView { poles: &self.poles, coefficients: self.coefficients.view() }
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
            tail: Tail { poles: poles.to_vec(), coefficients },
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
    let tail = Tail { poles: poles.to_vec(), coefficients: Stack { rows, cols, data: coefficients } };
    // The error, lag by lag (one lag's fit in memory at a time).
    let largest = stack.data.iter().fold(0.0f64, |a, x| a.max(x.abs()));
    let (mut max_err, mut sum_err) = (0.0f64, 0.0);
    for m in 0..lags {
        let fit = tail.view().weight(m);
        let e = fit.iter().zip(stack.matrix(window + 1 + m)).map(|(f, t)| (f - t).abs()).fold(0.0, f64::max);
        max_err = max_err.max(e);
        sum_err += e;
    }
    let ratio = |a: f64, b: f64| if b > 0.0 { a / b } else { 0.0 };
    TailFit { tail, max_error: ratio(max_err, largest), sum_error: ratio(sum_err, largest) }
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
}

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
    radiates(mesh.region)?;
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
}

#[cfg(test)]
mod tests {
    use super::*;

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
            let w = fit.tail.view().weight(m);
            let want = &data[(window + 1 + m) * rows * cols..][..rows * cols];
            let err = w.iter().zip(want).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
            assert!(err < 1e-10, "lag {m}: {err:e}");
        }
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
