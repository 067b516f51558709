//! Lubich's convolution quadrature (CQ): time weights of a Laplace-domain operator K(s).
//!
//! For a multistep method with generating function gamma(z), the weights are the Taylor
//! coefficients of K(gamma(z) / Δt); on a circle of radius R < 1 they are (DESIGN §4)
//!
//! omega_n = R^-n / L sum_{l=0}^{L-1} K(s_l) zeta^{-n l},  s_l = gamma(R zeta^l) / Δt,
//! zeta = exp(2 pi i / L),  L >= N + 1,  R^L = sqrt(eps).
//!
//! The sum over l is one FFT per matrix entry. Real operators satisfy K(conj s) = conj K(s)
//! and gamma has real coefficients, so s_{L-l} = conj s_l: only l = 0..=L/2 are evaluated
//! ([`Contour::samples_needed`]) and the weights come out real. The aliasing error of the
//! contour is about R^L = sqrt(eps) relative; rounding is amplified by R^-N, so eps near the
//! accuracy of the K(s) evaluations is the right choice.

use num_complex::Complex64 as C64;
use rustfft::FftPlanner;
use std::f64::consts::PI;

/// The time scheme behind the CQ: a linear multistep method (one stage) or a Radau IIA
/// Runge-Kutta method (`stages` stages, stiffly accurate: the last stage is the step's end).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CqScheme {
    /// Backward Euler, gamma(z) = 1 - z (first order).
    Bdf1,
    /// BDF2, gamma(z) = (1 - z) + (1 - z)^2 / 2 (second order, A-stable).
    Bdf2,
    /// Radau IIA with 2 stages (order 3, stage order 2; L-stable).
    Radau2,
    /// Radau IIA with 3 stages (order 5, stage order 3; L-stable).
    Radau3,
}

impl CqScheme {
    /// gamma(z) of a multistep scheme (the Radau schemes have a matrix instead:
    /// [`Contour::stage_frequencies`]).
    pub fn gamma(self, z: C64) -> C64 {
        let w = C64::new(1.0, 0.0) - z;
        match self {
            Self::Bdf1 => w,
            Self::Bdf2 => w + w * w * 0.5,
            Self::Radau2 | Self::Radau3 => unreachable!("a Runge-Kutta scheme has no scalar gamma"),
        }
    }

    /// Stages per step: 1 for BDF.
    pub fn stages(self) -> usize {
        match self {
            Self::Bdf1 | Self::Bdf2 => 1,
            Self::Radau2 => 2,
            Self::Radau3 => 3,
        }
    }

    /// Weights a march of `steps` steps reads of a direct stack: omega_0..=omega_N for a
    /// multistep scheme (its levels are t_0..=t_N, and a BEM-only march's level 0 may be
    /// loaded), W_0..W_(N-1) for a Runge-Kutta one (its levels are the stage vectors of the N
    /// steps, so W_N would only ever meet the rest before t_0). What an operator file stores.
    pub fn lags_read(self, steps: usize) -> usize {
        if self.stages() == 1 { steps + 1 } else { steps }
    }

    /// Butcher matrix A (row-major, stages x stages) and nodes c of a Radau IIA scheme.
    pub fn butcher(self) -> (Vec<f64>, Vec<f64>) {
        match self {
            Self::Bdf1 | Self::Bdf2 => (vec![1.0], vec![1.0]),
            Self::Radau2 => (vec![5.0 / 12.0, -1.0 / 12.0, 3.0 / 4.0, 1.0 / 4.0], vec![1.0 / 3.0, 1.0]),
            Self::Radau3 => {
                let r6 = 6f64.sqrt();
                (
                    vec![
                        (88.0 - 7.0 * r6) / 360.0,
                        (296.0 - 169.0 * r6) / 1800.0,
                        (-2.0 + 3.0 * r6) / 225.0,
                        (296.0 + 169.0 * r6) / 1800.0,
                        (88.0 + 7.0 * r6) / 360.0,
                        (-2.0 - 3.0 * r6) / 225.0,
                        (16.0 - r6) / 36.0,
                        (16.0 + r6) / 36.0,
                        1.0 / 9.0,
                    ],
                    vec![(4.0 - r6) / 10.0, (4.0 + r6) / 10.0, 1.0],
                )
            }
        }
    }

    /// Parses a scheme's name (the case key `bem.cq` and the operator file's `cq_method`).
    pub fn parse(name: &str) -> Option<Self> {
        match name {
            "bdf1" => Some(Self::Bdf1),
            "bdf2" => Some(Self::Bdf2),
            "radau2" => Some(Self::Radau2),
            "radau3" => Some(Self::Radau3),
            _ => None,
        }
    }

    /// The name written to operator files.
    pub fn name(self) -> &'static str {
        match self {
            Self::Bdf1 => "bdf1",
            Self::Bdf2 => "bdf2",
            Self::Radau2 => "radau2",
            Self::Radau3 => "radau3",
        }
    }
}

impl From<bemdem_model::case::CqMethod> for CqScheme {
    fn from(m: bemdem_model::case::CqMethod) -> Self {
        match m {
            bemdem_model::case::CqMethod::Bdf1 => Self::Bdf1,
            bemdem_model::case::CqMethod::Bdf2 => Self::Bdf2,
            bemdem_model::case::CqMethod::Radau2 => Self::Radau2,
            bemdem_model::case::CqMethod::Radau3 => Self::Radau3,
        }
    }
}

/// The Laplace parameters of one contour point of a Runge-Kutta CQ and how they combine: with
/// B(zeta) = A + zeta / (1 - zeta) 1 b^T = V diag(mu) V^-1, Delta(zeta) = B^-1 and
/// K(Delta(zeta) / Δt) = V diag(K(s_k)) V^-1, s_k = 1 / (mu_k Δt) (Lubich and Ostermann 1993;
/// Banjai, Messner and Schanz 2012). For a multistep scheme: one s, V = 1.
#[derive(Debug, Clone, PartialEq)]
pub struct StageFrequencies {
    /// s_k, k = 0..stages.
    pub s: Vec<C64>,
    /// V, row-major stages x stages.
    pub v: Vec<C64>,
    /// V^-1, row-major.
    pub v_inv: Vec<C64>,
}

impl StageFrequencies {
    /// Entry (i, j) of K(Delta / Δt) from the values K(s_k) of one scalar entry.
    pub fn combine(&self, i: usize, j: usize, k_of_s: &[C64]) -> C64 {
        let st = self.s.len();
        (0..st).map(|k| self.v[i * st + k] * k_of_s[k] * self.v_inv[k * st + j]).sum()
    }
}

/// The CQ contour for N steps of Δt.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Contour {
    /// Method.
    pub method: CqScheme,
    /// Time step, s.
    pub dt: f64,
    /// Number of steps N: weights omega_0..=omega_N.
    pub steps: usize,
    /// Number of contour points L (>= N + 1).
    pub points: usize,
    /// Radius R, with R^L = sqrt(eps).
    pub radius: f64,
}

impl Contour {
    /// The contour with L = N + 1 points and R^L = sqrt(eps).
    pub fn new(method: CqScheme, dt: f64, steps: usize, eps: f64) -> Self {
        Self::with_points(method, dt, steps, eps, steps + 1)
    }

    /// The same method, Δt and R^L for the first `steps` weights only (L = steps + 1): what a
    /// fast history computes of a longer run's weights.
    pub fn shortened(&self, steps: usize) -> Self {
        let sqrt_eps = self.radius.powf(self.points as f64);
        Self::with_points(self.method, self.dt, steps, sqrt_eps * sqrt_eps, steps + 1)
    }

    /// The contour with L points (at least N + 1) and R^L = sqrt(eps).
    pub fn with_points(method: CqScheme, dt: f64, steps: usize, eps: f64, points: usize) -> Self {
        let points = points.max(steps + 1);
        let radius = eps.sqrt().powf(1.0 / points as f64);
        Self { method, dt, steps, points, radius }
    }

    /// Number of distinct frequencies to evaluate: l = 0..=L/2.
    pub fn samples_needed(&self) -> usize {
        self.points / 2 + 1
    }

    /// The Laplace parameter s_l = gamma(R zeta^l) / Δt of a multistep scheme.
    pub fn frequency(&self, l: usize) -> C64 {
        let z = C64::from_polar(self.radius, 2.0 * PI * l as f64 / self.points as f64);
        self.method.gamma(z) / self.dt
    }

    /// The Laplace parameters of contour point l (one per stage) and their combination.
    pub fn stage_frequencies(&self, l: usize) -> StageFrequencies {
        let st = self.method.stages();
        if st == 1 {
            let one = vec![C64::new(1.0, 0.0)];
            return StageFrequencies { s: vec![self.frequency(l)], v: one.clone(), v_inv: one };
        }
        let z = C64::from_polar(self.radius, 2.0 * PI * l as f64 / self.points as f64);
        let (a, _) = self.method.butcher();
        // b^T is the last row of A (stiffly accurate).
        let r = z / (C64::new(1.0, 0.0) - z);
        let b = faer::Mat::<faer::c64>::from_fn(st, st, |i, j| {
            let v = C64::new(a[i * st + j], 0.0) + r * a[(st - 1) * st + j];
            faer::c64::new(v.re, v.im)
        });
        let eig = b.eigen().expect("the eigendecomposition of a 3x3 matrix converges");
        let (u, mu) = (eig.U(), eig.S());
        let v: Vec<C64> = (0..st * st)
            .map(|k| {
                let x = u[(k / st, k % st)];
                C64::new(x.re, x.im)
            })
            .collect();
        use faer::linalg::solvers::DenseSolveCore;
        let inv = faer::linalg::solvers::FullPivLu::new(u).inverse();
        let v_inv: Vec<C64> = (0..st * st)
            .map(|k| {
                let x = inv[(k / st, k % st)];
                C64::new(x.re, x.im)
            })
            .collect();
        let s = (0..st)
            .map(|k| {
                let m = mu[k];
                C64::new(1.0, 0.0) / (C64::new(m.re, m.im) * self.dt)
            })
            .collect();
        StageFrequencies { s, v, v_inv }
    }

    /// Weights omega_0..=omega_N of one scalar entry from its samples K(s_l), l = 0..=L/2.
    /// `scratch` must hold L values; `planner` caches the FFT plan.
    pub fn weights(
        &self,
        samples: &[C64],
        planner: &mut FftPlanner<f64>,
        scratch: &mut Vec<C64>,
    ) -> Vec<f64> {
        let l_pts = self.points;
        scratch.clear();
        scratch.resize(l_pts, C64::new(0.0, 0.0));
        for (l, &v) in samples.iter().enumerate().take(self.samples_needed()) {
            scratch[l] = v;
            if l > 0 && l < l_pts - l {
                scratch[l_pts - l] = v.conj();
            }
        }
        planner.plan_fft_forward(l_pts).process(scratch);
        let inv_r = self.radius.recip();
        let mut scale = 1.0 / l_pts as f64;
        (0..=self.steps)
            .map(|n| {
                let w = scratch[n].re * scale;
                scale *= inv_r;
                w
            })
            .collect()
    }

    /// The weights of two scalar entries at once (into `out_a`, `out_b`, N + 1 values each) from
    /// one FFT: the Hermitian extensions of both sets of samples have real transforms, so the
    /// transform of a + i b holds A in its real part and B in its imaginary part.
    pub fn weights_of_two_into(
        &self,
        (a, b): (&[C64], &[C64]),
        planner: &mut FftPlanner<f64>,
        scratch: &mut Vec<C64>,
        (out_a, out_b): (&mut [f64], &mut [f64]),
    ) {
        let l_pts = self.points;
        let i = C64::new(0.0, 1.0);
        scratch.clear();
        scratch.resize(l_pts, C64::new(0.0, 0.0));
        for (l, (&x, &y)) in a.iter().zip(b).enumerate().take(self.samples_needed()) {
            if l > 0 && l < l_pts - l {
                scratch[l] = x + i * y;
                scratch[l_pts - l] = x.conj() + i * y.conj();
            } else {
                // zeta real (l = 0, and l = L/2 for even L): the samples of a real sequence are
                // real there; their round-off imaginary parts would leak into the other entry.
                scratch[l] = C64::new(x.re, y.re);
            }
        }
        planner.plan_fft_forward(l_pts).process(scratch);
        let inv_r = self.radius.recip();
        let mut scale = 1.0 / l_pts as f64;
        for ((wa, wb), x) in out_a.iter_mut().zip(out_b.iter_mut()).zip(&scratch[..=self.steps]) {
            *wa = x.re * scale;
            *wb = x.im * scale;
            scale *= inv_r;
        }
    }
}

/// Discrete convolution y_n = sum_{k=0}^{n} omega_{n-k} g_k.
pub fn convolve(omega: &[f64], g: &[f64]) -> Vec<f64> {
    (0..g.len()).map(|n| (0..=n).map(|k| omega[n - k] * g[k]).sum()).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn weights_of(f: impl Fn(C64) -> C64, c: &Contour) -> Vec<f64> {
        let samples: Vec<C64> = (0..c.samples_needed()).map(|l| f(c.frequency(l))).collect();
        c.weights(&samples, &mut FftPlanner::new(), &mut Vec::new())
    }

    #[test]
    fn integrator_weights_are_a_running_sum_and_a_ramp() {
        let dt = 0.01;
        let c = Contour::new(CqScheme::Bdf1, dt, 200, 1e-16);
        let w = weights_of(|s| s.inv(), &c);
        assert!(w.iter().all(|&x| (x / dt - 1.0).abs() < 1e-7), "1/s, BDF1: {:?}", &w[..4]);
        // Growing weights alias more (R^L omega_{n+L}): compare with the largest one.
        let w2 = weights_of(|s| (s * s).inv(), &c);
        let largest = dt * dt * w2.len() as f64;
        for (n, &x) in w2.iter().enumerate() {
            assert!((x - dt * dt * (n as f64 + 1.0)).abs() < 1e-7 * largest, "1/s^2 at {n}: {x}");
        }
        // BDF2: 2 dt / ((1 - z)(3 - z)) = dt sum z^n (1 - 3^-(n+1)).
        let c2 = Contour::new(CqScheme::Bdf2, dt, 200, 1e-16);
        let w = weights_of(|s| s.inv(), &c2);
        for (n, &x) in w.iter().enumerate() {
            let exact = dt * (1.0 - 3f64.powi(-(n as i32 + 1)));
            assert!((x - exact).abs() < 1e-7 * dt, "1/s BDF2 at {n}: {x} vs {exact}");
        }
    }

    #[test]
    fn default_contour_error_is_about_sqrt_eps() {
        let c = Contour::new(CqScheme::Bdf2, 0.01, 300, 1e-10);
        let w = weights_of(|s| s.inv(), &c);
        let worst = w
            .iter()
            .enumerate()
            .map(|(n, &x)| (x / (0.01 * (1.0 - 3f64.powi(-(n as i32 + 1)))) - 1.0).abs())
            .fold(0.0, f64::max);
        assert!(worst < 3e-5 && worst > 1e-9, "worst relative weight error {worst:e}");
    }

    /// Error at t = 1 of the CQ approximation of (e^-t * sin)(t) = (sin t - cos t + e^-t) / 2.
    fn convolution_error(method: CqScheme, steps: usize) -> f64 {
        let dt = 1.0 / steps as f64;
        let c = Contour::new(method, dt, steps, 1e-16);
        let w = weights_of(|s| (s + 1.0).inv(), &c);
        let g: Vec<f64> = (0..=steps).map(|n| (n as f64 * dt).sin()).collect();
        let y = convolve(&w, &g);
        let exact = 0.5 * (1f64.sin() - 1f64.cos() + (-1f64).exp());
        (y[steps] - exact).abs()
    }

    /// The same error for a Radau IIA scheme: stage blocks W_j (entry (i, j) of each block from
    /// its own FFT), Y_n = sum_j W_j G_{n-j} with G at the stage times, y(t_{n+1}) the last stage.
    fn rk_convolution_error(method: CqScheme, steps: usize) -> f64 {
        let dt = 1.0 / steps as f64;
        let st = method.stages();
        let c = Contour::new(method, dt, steps, 1e-16);
        let (_, nodes) = method.butcher();
        let freqs: Vec<StageFrequencies> = (0..c.samples_needed()).map(|l| c.stage_frequencies(l)).collect();
        let mut w = vec![vec![0.0; st * st]; steps + 1];
        for i in 0..st {
            for j in 0..st {
                let samples: Vec<C64> = freqs
                    .iter()
                    .map(|f| f.combine(i, j, &f.s.iter().map(|&s| (s + 1.0).inv()).collect::<Vec<_>>()))
                    .collect();
                for (n, x) in
                    c.weights(&samples, &mut FftPlanner::new(), &mut Vec::new()).into_iter().enumerate()
                {
                    w[n][i * st + j] = x;
                }
            }
        }
        let g = |n: usize, i: usize| ((n as f64 + nodes[i]) * dt).sin();
        let last = st - 1;
        let y: f64 =
            (0..steps).map(|k| (0..st).map(|j| w[steps - 1 - k][last * st + j] * g(k, j)).sum::<f64>()).sum();
        let exact = 0.5 * (1f64.sin() - 1f64.cos() + (-1f64).exp());
        (y - exact).abs()
    }

    #[test]
    fn radau_convolutions_converge_at_their_orders() {
        // Radau3 reaches the contour's rounding floor (about 1e-9 here) by 10 steps: coarser.
        for (method, order, steps) in
            [(CqScheme::Radau2, 3.0, [10, 20, 40]), (CqScheme::Radau3, 4.0, [2, 4, 8])]
        {
            let e: Vec<f64> = steps.iter().map(|&n| rk_convolution_error(method, n)).collect();
            let observed = (e[1] / e[2]).log2();
            eprintln!("{method:?}: errors {e:?}, order {observed:.2}");
            assert!(observed > order - 0.4, "{method:?}: errors {e:?}, order {observed:.2}");
        }
    }

    #[test]
    fn bdf2_convolution_converges_at_second_order_and_bdf1_at_first() {
        for (method, order) in [(CqScheme::Bdf2, 2.0), (CqScheme::Bdf1, 1.0)] {
            let e: Vec<f64> = [20, 40, 80, 160].iter().map(|&n| convolution_error(method, n)).collect();
            for k in 1..e.len() {
                let observed = (e[k - 1] / e[k]).log2();
                assert!((observed - order).abs() < 0.15, "{method:?}: errors {e:?}, order {observed}");
            }
        }
    }
}
