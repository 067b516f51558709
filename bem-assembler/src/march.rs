//! Time stepping of a BEM region through its CQ stiffness sequence (eq. 34 in the form of
//! eqs. 36-39): sum_{k=0}^{n} S^(n-k) u^(k) = f^(n), with each degree of freedom either
//! displacement-prescribed (fixed, or given by a coupled method) or force-prescribed (free or
//! loaded: f = N t_applied). Unknown displacements solve
//! S^(0)_FF u_F^(n) = f_F^(n) - S^(0)_FD u_D^(n) - sum_{k<n} (S^(n-k) u^(k))_F
//! with S^(0)_FF factorised once. Internal points follow from the probe sequence,
//! u_int^(n) = sum_k P^(n-k) u^(k) (eq. 35).

use crate::linalg::DenseLu;
use crate::{Error, Result};
use faer::linalg::matmul::matmul;
use faer::{Accum, Mat, MatRef, Par};

/// A borrowed stack of matrices (k-major, row-major), in memory or memory-mapped.
#[derive(Debug, Clone, Copy)]
pub struct StackView<'a> {
    /// Rows of each matrix.
    pub rows: usize,
    /// Columns of each matrix.
    pub cols: usize,
    /// All values.
    pub data: &'a [f64],
}

impl<'a> StackView<'a> {
    /// Number of matrices.
    pub fn len(&self) -> usize {
        self.data.len().checked_div(self.rows * self.cols).unwrap_or(0)
    }

    /// Whether it holds none.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Matrix k, row-major.
    pub fn matrix(&self, k: usize) -> &'a [f64] {
        let m = self.rows * self.cols;
        &self.data[k * m..(k + 1) * m]
    }
}

/// One vector per time level, n = 0..=N.
pub type Levels = Vec<Vec<f64>>;

/// What is prescribed at a degree of freedom.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Prescribed {
    /// Its displacement.
    Displacement,
    /// Its (equivalent nodal) force.
    Force,
}

/// y += A x for a row-major A restricted to `rows`.
fn gemv_rows(a: &[f64], cols: usize, rows: &[usize], x: &[f64], y: &mut [f64]) {
    for (yi, &r) in y.iter_mut().zip(rows) {
        let row = &a[r * cols..(r + 1) * cols];
        *yi += row.iter().zip(x).map(|(a, b)| a * b).sum::<f64>();
    }
}

/// Steps per block of the history sums: each S^(j) is read once per block.
pub(crate) const BLOCK: usize = 32;

/// far[:, n - n0] += sign * sum_j A^(j) x^(n-j) over the levels n - j < n0, for n in
/// [n0, n1): one matrix product per lag j (A^(j) read once).
pub(crate) fn add_far(
    stack: StackView<'_>,
    past: &[Vec<f64>],
    n0: usize,
    n1: usize,
    sign: f64,
    far: &mut Mat<f64>,
) {
    let (rows, cols) = (stack.rows, stack.cols);
    for j in 1..n1 {
        let (lo, hi) = (n0.max(j), n1.min(n0 + j));
        if lo >= hi {
            continue;
        }
        let aj = MatRef::from_row_major_slice(stack.matrix(j), rows, cols);
        let x = Mat::<f64>::from_fn(cols, hi - lo, |r, c| past[lo + c - j][r]);
        matmul(far.as_mut().subcols_mut(lo - n0, hi - lo), Accum::Add, aj, x.as_ref(), sign, Par::Seq);
    }
}

/// out += sign * sum_{k = n0}^{n-1} (A^(n-k) x^(k)) restricted to `rows`.
pub(crate) fn add_near(
    stack: StackView<'_>,
    past: &[Vec<f64>],
    n0: usize,
    n: usize,
    rows: &[usize],
    sign: f64,
    out: &mut [f64],
) {
    let mut acc = vec![0.0; rows.len()];
    for (k, xk) in past.iter().enumerate().take(n).skip(n0) {
        gemv_rows(stack.matrix(n - k), stack.cols, rows, xk, &mut acc);
    }
    for (o, a) in out.iter_mut().zip(acc) {
        *o += sign * a;
    }
}

/// Marches `steps + 1` time levels. `prescribed(n, values)` fills, for every degree of
/// freedom, the prescribed displacement or force at step n. Returns u^(0..=steps).
///
/// The history sum is split per block of `BLOCK` (32) steps: the part from levels before the
/// block is one matrix product per lag (each S^(j) read once per block, not once per step:
/// the march is memory-bound otherwise), the part from inside the block is summed step by
/// step. The order of the floating-point sums is fixed, whatever the thread count.
pub fn march(
    stiffness: StackView<'_>,
    kinds: &[Prescribed],
    steps: usize,
    mut prescribed: impl FnMut(usize, &mut [f64]),
) -> Result<Vec<Vec<f64>>> {
    let m = kinds.len();
    if stiffness.rows != m || stiffness.cols != m || stiffness.len() < steps + 1 {
        return Err(Error::Shape {
            what: "stiffness sequence",
            expected: format!(
                "{} matrices of {m}x{m}, got {} of {}x{}",
                steps + 1,
                stiffness.len(),
                stiffness.rows,
                stiffness.cols
            ),
        });
    }
    let free: Vec<usize> = (0..m).filter(|&i| kinds[i] == Prescribed::Force).collect();
    let given: Vec<usize> = (0..m).filter(|&i| kinds[i] == Prescribed::Displacement).collect();
    let s0 = stiffness.matrix(0);
    let a = Mat::<f64>::from_fn(free.len(), free.len(), |i, j| s0[free[i] * m + free[j]]);
    let lu = if free.is_empty() { None } else { Some(DenseLu::factor(a.as_ref())?) };
    let mut u: Vec<Vec<f64>> = Vec::with_capacity(steps + 1);
    let mut values = vec![0.0; m];
    let mut n0 = 0;
    while n0 <= steps {
        let n1 = (n0 + BLOCK).min(steps + 1);
        // far[n - n0] = sum_{k < n0} S^(n-k) u^(k), all rows.
        let mut far = Mat::<f64>::zeros(m, n1 - n0);
        add_far(stiffness, &u, n0, n1, 1.0, &mut far);
        for n in n0..n1 {
            prescribed(n, &mut values);
            let mut un = vec![0.0; m];
            for &d in &given {
                un[d] = values[d];
            }
            if let Some(lu) = &lu {
                // rhs = f_F - S0_FD u_D - history (far part + this block's part).
                let mut sub: Vec<f64> = free.iter().map(|&f| far[(f, n - n0)]).collect();
                gemv_rows(s0, m, &free, &un, &mut sub); // only the u_D part is non-zero yet
                add_near(stiffness, &u, n0, n, &free, 1.0, &mut sub);
                let mut x = Mat::<f64>::from_fn(free.len(), 1, |i, _| values[free[i]] - sub[i]);
                lu.solve_in_place(x.as_mut());
                for (i, &f) in free.iter().enumerate() {
                    un[f] = x[(i, 0)];
                }
            }
            u.push(un);
        }
        n0 = n1;
    }
    Ok(u)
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
    let (mut u, mut t): (Vec<Vec<f64>>, Vec<Vec<f64>>) = (vec![], vec![]);
    let mut values = vec![0.0; m];
    let mut n0 = 0;
    while n0 <= steps {
        let n1 = (n0 + BLOCK).min(steps + 1);
        let mut far = Mat::<f64>::zeros(mt, n1 - n0);
        add_far(h, &u, n0, n1, 1.0, &mut far);
        add_far(g, &t, n0, n1, -1.0, &mut far);
        for n in n0..n1 {
            prescribed(n, &mut values);
            let mut hist: Vec<f64> = (0..mt).map(|r| far[(r, n - n0)]).collect();
            add_near(h, &u, n0, n, &all, 1.0, &mut hist);
            add_near(g, &t, n0, n, &all, -1.0, &mut hist);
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
            u.push(un);
            t.push((0..mt).map(|r| tn[(r, 0)]).collect());
        }
        n0 = n1;
    }
    Ok((u, t))
}

/// u_int^(n) = sum_{k<=n} P^(n-k) u^(k) for every n.
pub fn internal_history(p: StackView<'_>, u: &[Vec<f64>]) -> Vec<Vec<f64>> {
    let rows: Vec<usize> = (0..p.rows).collect();
    (0..u.len())
        .map(|n| {
            let mut y = vec![0.0; p.rows];
            for (k, uk) in u.iter().enumerate().take(n + 1) {
                gemv_rows(p.matrix(n - k), p.cols, &rows, uk, &mut y);
            }
            y
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cq::{Contour, Multistep};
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
            let contour = Contour::new(Multistep::Bdf2, dt, steps, 1e-14);
            let samples: Vec<C64> =
                (0..contour.samples_needed()).map(|l| k + c * contour.frequency(l)).collect();
            let wts = contour.weights(&samples, &mut FftPlanner::new(), &mut Vec::new());
            let mut data = vec![0.0; (steps + 1) * 4];
            for (n, &x) in wts.iter().enumerate() {
                data[n * 4] = x;
                data[n * 4 + 3] = x;
            }
            let view = StackView { rows: 2, cols: 2, data: &data };
            let u = march(view, &[Prescribed::Force, Prescribed::Displacement], steps, |n, v| {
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
    use crate::cq::{Contour, Multistep};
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
        let c = Contour::new(Multistep::Bdf2, 0.01, steps, 1e-14);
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
        let fast = march(view(&ss), &kinds, steps, load).unwrap();
        let (paper, _) =
            march_paper(view(&gs), view(&hs), &[2.0, 0.0, 0.0, 3.0], &kinds, steps, load).unwrap();
        let scale = fast.iter().flatten().fold(0.0f64, |a, &b| a.max(b.abs()));
        let diff =
            fast.iter().flatten().zip(paper.iter().flatten()).fold(0.0f64, |a, (x, y)| a.max((x - y).abs()));
        eprintln!("rational operators: paper vs condensed path {:.2e}", diff / scale);
        assert!(diff < 1e-7 * scale, "{diff:e} of {scale:e}");
    }
}
