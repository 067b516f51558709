//! Time stepping of a BEM region through its CQ stiffness sequence (eq. 34 in the form of
//! eqs. 36-39): sum_{k=0}^{n} S^(n-k) u^(k) = f^(n), with each degree of freedom either
//! displacement-prescribed (fixed, or given by a coupled method) or force-prescribed (free or
//! loaded: f = N t_applied). Unknown displacements solve
//! S^(0)_FF u_F^(n) = f_F^(n) - S^(0)_FD u_D^(n) - sum_{k<n} (S^(n-k) u^(k))_F
//! with S^(0)_FF factorised once. Internal points follow from the probe sequence,
//! u_int^(n) = sum_k P^(n-k) u^(k) (eq. 35).

use crate::history::{History, StackRef, Term, full_convolution, gemv_rows};
pub use crate::history::{Levels, StackView};
use crate::history_tail::TailView;
use crate::linalg::DenseLu;
use crate::{Error, Result};
use faer::linalg::matmul::matmul;
use faer::{Accum, Mat, MatRef, Par};

/// What is prescribed at a degree of freedom.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Prescribed {
    /// Its displacement.
    Displacement,
    /// Its (equivalent nodal) force.
    Force,
}

/// Marches `steps + 1` time levels. `prescribed(n, values)` fills, for every degree of
/// freedom, the prescribed displacement or force at step n. Returns u^(0..=steps).
///
/// The history sum is a [`History`] (blocked, in a fixed order whatever the thread count).
pub fn march(
    stiffness: StackRef<'_>,
    tail: Option<TailView<'_>>,
    kinds: &[Prescribed],
    steps: usize,
    mut prescribed: impl FnMut(usize, &mut [f64]),
) -> Result<Vec<Vec<f64>>> {
    let m = kinds.len();
    // With a tail (a fast history), the stack is its near window only.
    if stiffness.rows() != m || stiffness.cols() != m || (tail.is_none() && stiffness.len() < steps + 1) {
        return Err(Error::Shape {
            what: "stiffness sequence",
            expected: format!(
                "{} matrices of {m}x{m}, got {} of {}x{}",
                steps + 1,
                stiffness.len(),
                stiffness.rows(),
                stiffness.cols()
            ),
        });
    }
    let free: Vec<usize> = (0..m).filter(|&i| kinds[i] == Prescribed::Force).collect();
    let given: Vec<usize> = (0..m).filter(|&i| kinds[i] == Prescribed::Displacement).collect();
    let s0 = stiffness.lag0();
    let a = Mat::<f64>::from_fn(free.len(), free.len(), |i, j| s0[free[i] * m + free[j]]);
    let lu = if free.is_empty() { None } else { Some(DenseLu::factor(a.as_ref())?) };
    let mut history = History::new(vec![Term { weights: stiffness, sign: 1.0, tail }], steps + 1);
    let mut values = vec![0.0; m];
    for n in 0..=steps {
        prescribed(n, &mut values);
        let mut un = vec![0.0; m];
        for &d in &given {
            un[d] = values[d];
        }
        if let Some(lu) = &lu {
            // rhs = f_F - S0_FD u_D - history (far part + this block's part).
            let mut sub = history.far(&free);
            gemv_rows(s0, m, &free, &un, &mut sub); // only the u_D part is non-zero yet
            history.add_near(&free, &mut sub);
            let mut x = Mat::<f64>::from_fn(free.len(), 1, |i, _| values[free[i]] - sub[i]);
            lu.solve_in_place(x.as_mut());
            for (i, &f) in free.iter().enumerate() {
                un[f] = x[(i, 0)];
            }
        }
        history.push(vec![un]);
    }
    Ok(history.into_inputs().swap_remove(0))
}

/// The paper's path (eqs. 34, 36-39): marches the stored G^(k), H^(k) themselves. At each
/// step G0 t^(n) = H0 u^(n) + sum_{k<n} (H^(n-k) u^(k) - G^(n-k) t^(k)); with
/// b = G0^-1 (history), f = N t = K_B u + N b, K_B = N G0^-1 H0 (eq. 38, h_B = -N b of eq. 39).
/// Returns (u^(n), t^(n)) for n = 0..=steps. `n_mat` is N (2n x 2nt, row-major).
pub fn march_paper(
    g: StackView<'_>,
    h: StackView<'_>,
    n_mat: &[f64],
    kinds: &[Prescribed],
    steps: usize,
    mut prescribed: impl FnMut(usize, &mut [f64]),
) -> Result<(Levels, Levels)> {
    let (m, mt) = (kinds.len(), g.rows);
    if h.rows != mt
        || h.cols != m
        || g.cols != mt
        || n_mat.len() != m * mt
        || g.len() < steps + 1
        || h.len() < steps + 1
    {
        return Err(Error::Shape {
            what: "G, H, N sequences",
            expected: format!("G {mt}x{mt}, H {mt}x{m}, N {m}x{mt}, {} steps", steps + 1),
        });
    }
    let g0 = DenseLu::factor(MatRef::from_row_major_slice(g.matrix(0), mt, mt))?;
    let n_ref = MatRef::from_row_major_slice(n_mat, m, mt);
    let a = g0.solve(MatRef::from_row_major_slice(h.matrix(0), mt, m)); // G0^-1 H0
    let mut kb = Mat::<f64>::zeros(m, m);
    matmul(kb.as_mut(), Accum::Replace, n_ref, a.as_ref(), 1.0, Par::Seq);
    let free: Vec<usize> = (0..m).filter(|&i| kinds[i] == Prescribed::Force).collect();
    let given: Vec<usize> = (0..m).filter(|&i| kinds[i] == Prescribed::Displacement).collect();
    let kff = Mat::<f64>::from_fn(free.len(), free.len(), |i, j| kb[(free[i], free[j])]);
    let lu = if free.is_empty() { None } else { Some(DenseLu::factor(kff.as_ref())?) };
    let all: Vec<usize> = (0..mt).collect();
    // hist = sum_{k<n} (H^(n-k) u^(k) - G^(n-k) t^(k)): inputs u (term 0) and t (term 1).
    let mut history = History::new(vec![Term::direct(h, 1.0), Term::direct(g, -1.0)], steps + 1);
    let mut values = vec![0.0; m];
    for n in 0..=steps {
        prescribed(n, &mut values);
        let hist = history.sum(&all);
        let mut b = Mat::<f64>::from_fn(mt, 1, |r, _| hist[r]);
        g0.solve_in_place(b.as_mut());
        let nb = n_ref * &b;
        let mut un = vec![0.0; m];
        for &d in &given {
            un[d] = values[d];
        }
        if let Some(lu) = &lu {
            let mut x = Mat::<f64>::from_fn(free.len(), 1, |i, _| {
                let f = free[i];
                values[f] - nb[(f, 0)] - given.iter().map(|&d| kb[(f, d)] * un[d]).sum::<f64>()
            });
            lu.solve_in_place(x.as_mut());
            for (i, &f) in free.iter().enumerate() {
                un[f] = x[(i, 0)];
            }
        }
        let uvec = Mat::<f64>::from_fn(m, 1, |r, _| un[r]);
        let tn = &a * &uvec + &b;
        history.push(vec![un, (0..mt).map(|r| tn[(r, 0)]).collect()]);
    }
    let mut inputs = history.into_inputs();
    let t = inputs.pop().expect("two terms");
    let u = inputs.pop().expect("two terms");
    Ok((u, t))
}

/// Internal points, eq. (35): u_int^(n) = sum_{k<=n} P^(n-k) u^(k) for every n.
pub fn internal_history(p: StackView<'_>, tail: Option<TailView<'_>>, u: &[Vec<f64>]) -> Levels {
    full_convolution(p, tail, u)
}

/// The values at the step ends of a Runge-Kutta march's stage levels (stiffly accurate: the
/// last stage, the last `size` entries of each level), after the rest at t = 0.
pub fn stage_ends(levels: &[Vec<f64>], size: usize) -> Levels {
    std::iter::once(vec![0.0; size]).chain(levels.iter().map(|x| x[x.len() - size..].to_vec())).collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cq::{Contour, CqScheme};
    use num_complex::Complex64 as C64;
    use rustfft::FftPlanner;

    /// A two-DOF "BEM region" S(s) = k + c s (uncoupled spring-dampers, one held): the march
    /// must integrate c u' + k u = f. With k = 4, c = 1 and f = (2t + 3t^2) e^-t the exact
    /// solution is u = t^2 e^-t (smooth data: no order reduction at t = 0).
    #[test]
    fn march_of_a_spring_damper_operator_converges_at_second_order() {
        let (k, c) = (4.0f64, 1.0f64);
        let t_end = 2.0;
        let err = |steps: usize| {
            let dt = t_end / steps as f64;
            let contour = Contour::new(CqScheme::Bdf2, dt, steps, 1e-14);
            let samples: Vec<C64> =
                (0..contour.samples_needed()).map(|l| k + c * contour.frequency(l)).collect();
            let wts = contour.weights(&samples, &mut FftPlanner::new(), &mut Vec::new());
            let mut data = vec![0.0; (steps + 1) * 4];
            for (n, &x) in wts.iter().enumerate() {
                data[n * 4] = x;
                data[n * 4 + 3] = x;
            }
            let view = StackView { rows: 2, cols: 2, data: &data };
            let u =
                march(view.into(), None, &[Prescribed::Force, Prescribed::Displacement], steps, |n, v| {
                    let t = n as f64 * dt;
                    v[0] = (2.0 * t + 3.0 * t * t) * (-t).exp();
                    v[1] = 0.0;
                })
                .unwrap();
            assert!(u.iter().all(|x| x[1] == 0.0));
            u.iter()
                .enumerate()
                .map(|(n, x)| (x[0] - (n as f64 * dt).powi(2) * (-(n as f64) * dt).exp()).abs())
                .fold(0.0, f64::max)
        };
        let e: Vec<f64> = [100, 200, 400].iter().map(|&n| err(n)).collect();
        let order = (e[1] / e[2]).log2();
        assert!(e[2] < 1e-3 && (order - 2.0).abs() < 0.2, "errors {e:?}, order {order}");
    }
}

#[cfg(test)]
mod paper_path_tests {
    use super::*;
    use crate::cq::{Contour, CqScheme};
    use num_complex::Complex64 as C64;
    use rustfft::FftPlanner;

    /// Stacks of the CQ weights of a 2x2 matrix function given entry-wise.
    fn stack(c: &Contour, f: &dyn Fn(C64) -> [[C64; 2]; 2]) -> Vec<f64> {
        let samples: Vec<[[C64; 2]; 2]> = (0..c.samples_needed()).map(|l| f(c.frequency(l))).collect();
        let mut data = vec![0.0; (c.steps + 1) * 4];
        let mut planner = FftPlanner::new();
        for i in 0..2 {
            for j in 0..2 {
                let v: Vec<C64> = samples.iter().map(|m| m[i][j]).collect();
                for (k, w) in c.weights(&v, &mut planner, &mut Vec::new()).into_iter().enumerate() {
                    data[k * 4 + i * 2 + j] = w;
                }
            }
        }
        data
    }

    #[test]
    fn paper_path_equals_the_condensed_path_on_rational_operators() {
        // G(s), H(s) rational and coupled; N = diag(2, 3); S = N G^-1 H. One DOF held.
        let steps = 200;
        let c = Contour::new(CqScheme::Bdf2, 0.01, steps, 1e-14);
        let g = |s: C64| {
            [
                [(s + 1.0).inv() + 1.0, C64::new(0.2, 0.0) / (s + 2.0)],
                [C64::new(0.1, 0.0) / (s + 3.0), (s + 0.5).inv() + 2.0],
            ]
        };
        let h = |s: C64| {
            [[s / (s + 4.0) + 1.0, C64::new(0.3, 0.0)], [C64::new(-0.1, 0.0) * s / (s + 1.0), s + 2.0]]
        };
        let n_diag = [2.0, 3.0];
        let s_fn = |s: C64| {
            let (a, b) = (g(s), h(s));
            let det = a[0][0] * a[1][1] - a[0][1] * a[1][0];
            let inv = [[a[1][1] / det, -a[0][1] / det], [-a[1][0] / det, a[0][0] / det]];
            let mut out = [[C64::new(0.0, 0.0); 2]; 2];
            for i in 0..2 {
                for j in 0..2 {
                    out[i][j] = n_diag[i] * (inv[i][0] * b[0][j] + inv[i][1] * b[1][j]);
                }
            }
            out
        };
        let (gs, hs, ss) = (stack(&c, &g), stack(&c, &h), stack(&c, &s_fn));
        fn view(d: &[f64]) -> StackView<'_> {
            StackView { rows: 2, cols: 2, data: d }
        }
        let kinds = [Prescribed::Force, Prescribed::Displacement];
        let load = |n: usize, v: &mut [f64]| {
            let t = n as f64 * 0.01;
            v[0] = (3.0 * t).sin() * t;
            v[1] = 0.1 * t * t;
        };
        let fast = march(view(&ss).into(), None, &kinds, steps, load).unwrap();
        let (paper, _) =
            march_paper(view(&gs), view(&hs), &[2.0, 0.0, 0.0, 3.0], &kinds, steps, load).unwrap();
        let scale = fast.iter().flatten().fold(0.0f64, |a, &b| a.max(b.abs()));
        let diff =
            fast.iter().flatten().zip(paper.iter().flatten()).fold(0.0f64, |a, (x, y)| a.max((x - y).abs()));
        eprintln!("rational operators: paper vs condensed path {:.2e}", diff / scale);
        assert!(diff < 1e-7 * scale, "{diff:e} of {scale:e}");
    }
}
