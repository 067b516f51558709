//! A fast history's operators (issue 15, docs/fast-history.md): the assembly of the fitted
//! lags only, the tails fitted beyond the windows ([`crate::history_tail`]), the stacks cut.

use crate::Result;
use crate::history::StackView;
use crate::history_tail::{
    HistoryPlan, OperatorTails, SingleWeights, Tail, TailFit, TailView, choose_decimation, decimate_tail,
    fit_tail, log_spaced_poles,
};
use crate::operators::{Operators, Stack, Target, Wanted};

/// The operators of `target`, with a fast history when `fast` is given: the weights of the
/// first `fast.fit_lags` lags only (a contour of that length, [`crate::cq::Contour::shortened`]:
/// the assembly's cost no longer grows with the run), their tails fitted beyond the window J
/// and the stacks cut to lags 0..=J. Fails naming `bem.history_tol` when S's fit is worse.
pub fn build_operators(
    target: Target<'_>,
    fast: Option<HistoryPlan>,
    want: Wanted,
    progress: &(dyn Fn(usize) + Sync),
) -> Result<Operators> {
    let Some(fast) = fast else { return target.build(want, progress) };
    if want.g_and_h {
        return Err(crate::Error::Case {
            key: "bem.history".into(),
            problem: "the paper's path (G^(k), H^(k)) sums its history directly: leave bem.history out for --g-h / --coupling paper".into(),
        });
    }
    let contour = fast.sampled_contour(target.contour);
    let mut ops = Target { contour: &contour, ..target }.build(want, progress)?;
    ops.contour = *target.contour;
    finish(ops, fast)
}

/// The tails of `ops` (sampled on [`HistoryPlan::sampled_contour`]) for `fast`: fitted poles
/// ([`with_tails`]) or a decimated grid.
pub fn finish(ops: Operators, fast: HistoryPlan) -> Result<Operators> {
    match fast.decimated {
        Some(stride) => with_decimated_tails(ops, fast, stride),
        None => with_tails(ops, fast),
    }
}

/// Fits the tails of `ops` (weights of `fast.fit_lags` lags) and cuts the stacks to the window.
pub fn with_tails(mut ops: Operators, fast: HistoryPlan) -> Result<Operators> {
    let poles = log_spaced_poles(fast.poles, fast.fit_lags - fast.window);
    let stiffness = fit_tail(ops.stiffness.view(), fast.window, &poles);
    if stiffness.sum_error > fast.tol {
        return Err(crate::Error::Case {
            key: "bem.history_tol".into(),
            problem: format!(
                "the tail of S fitted with {} poles beyond a window of {} steps is off by {:.3e} (sum over the lags of the largest error, over the largest weight), above the tolerance {:.3e}: a BEM region that rings on (bounded, undamped) has no decaying tail; else widen bem.history_window or add bem.history_poles",
                fast.poles, fast.window, stiffness.sum_error, fast.tol
            ),
        });
    }
    if fast.fit_lags < fast.steps {
        check_extrapolation(&stiffness.tail.view(), ops.stiffness.view(), fast)?;
    }
    let probes = fit_tail(ops.probes.view(), fast.probe_window, &poles);
    let keep = |s: &mut Stack, window: usize| s.data.truncate((window + 1) * s.rows * s.cols);
    keep(&mut ops.stiffness, fast.window);
    keep(&mut ops.probes, fast.probe_window);
    ops.tails = Some(OperatorTails {
        window: fast.window,
        probe_window: fast.probe_window,
        fit_lags: fast.fit_lags,
        stiffness,
        probes,
        single: None,
    });
    Ok(ops)
}

/// Refuses a tail that grows past the lags it was fitted over: its weights at 1, 2, 5 and 10
/// times the fitted range, and at N, must stay below the largest fitted weight of the tail.
/// Measured on the 20 cm cavity, whose tail is mostly the mesh's own band near c_s / (2h): the
/// fit follows it inside the range and its extrapolation grew 1e4-fold, and the run diverged.
fn check_extrapolation(tail: &TailView<'_>, stack: StackView<'_>, fast: HistoryPlan) -> Result<()> {
    let size = stack.rows * stack.cols;
    let fitted = stack.data[(fast.window + 1) * size..].iter().fold(0.0f64, |a, x| a.max(x.abs()));
    let range = fast.fit_lags - fast.window;
    let far = [range, 2 * range, 5 * range, 10 * range, fast.steps - fast.window]
        .into_iter()
        .map(|m| (m, tail.weight(fast.window, m).iter().fold(0.0f64, |a, x| a.max(x.abs()))))
        .fold((0, 0.0f64), |a, b| if b.1 > a.1 { b } else { a });
    if far.1 > fitted {
        return Err(crate::Error::Case {
            key: "bem.history_fit_lags".into(),
            problem: format!(
                "the tail fitted over lags {}..={} grows past them (largest entry {:.3e} at lag {}, against {:.3e} inside): it cannot stand for the lags up to N = {}; leave bem.history_fit_lags out to fit every lag",
                fast.window + 1,
                fast.fit_lags,
                far.1,
                fast.window + 1 + far.0,
                fitted,
                fast.steps
            ),
        });
    }
    Ok(())
}

/// Decimates S and P of `ops` (weights of N + reach lags) on the grid that stores the fewest
/// weights within `fast.tol` ([`choose_decimation`]), cuts the stacks to the window and the
/// loads' response to N + 1 lags. Fails naming `bem.history_tol` when no grid meets it.
fn with_decimated_tails(mut ops: Operators, fast: HistoryPlan, stride: Option<usize>) -> Result<Operators> {
    let window = (fast.window > 0).then_some(fast.window);
    let chosen = choose_decimation(ops.stiffness.view(), fast.steps, fast.tol, window, stride);
    let Some((window, grid)) = chosen else {
        return Err(crate::Error::Case {
            key: "bem.history_tol".into(),
            problem: format!(
                "no stride ({}) and window reproduce the weights of S within {:.3e} (sum over the lags of the largest error, over the largest weight) with fewer weights than the direct history: raise bem.history_tol, or leave bem.history out",
                stride.map_or("8, 6, 4, 3 or 2".to_string(), |d| d.to_string()),
                fast.tol
            ),
        });
    };
    let (stiffness, s_near) = decimate_tail(ops.stiffness.view(), window, grid, fast.steps);
    ops.stiffness.data = s_near;
    // P stays direct (every lag): it is 2 rows per point, small beside S, and the probes are
    // then the direct history's up to S's error.
    let p = &mut ops.probes;
    p.data.truncate((fast.steps + 1) * p.rows * p.cols);
    let empty = Stack { rows: p.rows, cols: p.cols, data: vec![] };
    let probes = TailFit {
        tail: Tail { poles: vec![], coefficients: empty, decimation: Some(grid) },
        max_error: 0.0,
        sum_error: 0.0,
    };
    if let Some(l) = &mut ops.loads {
        for s in [&mut l.stiffness, &mut l.probes] {
            s.data.truncate((fast.steps + 1) * s.rows * s.cols);
        }
    }
    // Rounded once here, so that a run from memory and one from the file sum the same bits.
    let single =
        fast.single.then(|| SingleWeights::round(&ops.stiffness, &stiffness.tail.coefficients, grid.stride));
    ops.tails = Some(OperatorTails {
        window,
        probe_window: fast.steps,
        fit_lags: fast.steps,
        stiffness,
        probes,
        single,
    });
    Ok(ops)
}
