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

/// The linear multistep method behind the CQ.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Multistep {
    /// Backward Euler, gamma(z) = 1 - z (first order).
    Bdf1,
    /// BDF2, gamma(z) = (1 - z) + (1 - z)^2 / 2 (second order, A-stable).
    Bdf2,
}

impl Multistep {
    /// gamma(z).
    pub fn gamma(self, z: C64) -> C64 {
        let w = C64::new(1.0, 0.0) - z;
        match self {
            Self::Bdf1 => w,
            Self::Bdf2 => w + w * w * 0.5,
        }
    }

    /// Parses "bdf1" / "bdf2" (the names of the case key and of the operator file).
    pub fn parse(name: &str) -> Option<Self> {
        match name {
            "bdf1" => Some(Self::Bdf1),
            "bdf2" => Some(Self::Bdf2),
            _ => None,
        }
    }

    /// The name written to operator files.
    pub fn name(self) -> &'static str {
        match self {
            Self::Bdf1 => "bdf1",
            Self::Bdf2 => "bdf2",
        }
    }
}

impl From<bemdem_model::case::CqMethod> for Multistep {
    fn from(m: bemdem_model::case::CqMethod) -> Self {
        match m {
            bemdem_model::case::CqMethod::Bdf1 => Self::Bdf1,
            bemdem_model::case::CqMethod::Bdf2 => Self::Bdf2,
        }
    }
}

/// The CQ contour for N steps of Δt.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Contour {
    /// Method.
    pub method: Multistep,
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
    pub fn new(method: Multistep, dt: f64, steps: usize, eps: f64) -> Self {
        Self::with_points(method, dt, steps, eps, steps + 1)
    }

    /// The contour with L points (at least N + 1) and R^L = sqrt(eps).
    pub fn with_points(method: Multistep, dt: f64, steps: usize, eps: f64, points: usize) -> Self {
        let points = points.max(steps + 1);
        let radius = eps.sqrt().powf(1.0 / points as f64);
        Self { method, dt, steps, points, radius }
    }

    /// Number of distinct frequencies to evaluate: l = 0..=L/2.
    pub fn samples_needed(&self) -> usize {
        self.points / 2 + 1
    }

    /// The Laplace parameter s_l = gamma(R zeta^l) / Δt.
    pub fn frequency(&self, l: usize) -> C64 {
        let z = C64::from_polar(self.radius, 2.0 * PI * l as f64 / self.points as f64);
        self.method.gamma(z) / self.dt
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
        let c = Contour::new(Multistep::Bdf1, dt, 200, 1e-16);
        let w = weights_of(|s| s.inv(), &c);
        assert!(w.iter().all(|&x| (x / dt - 1.0).abs() < 1e-7), "1/s, BDF1: {:?}", &w[..4]);
        // Growing weights alias more (R^L omega_{n+L}): compare with the largest one.
        let w2 = weights_of(|s| (s * s).inv(), &c);
        let largest = dt * dt * w2.len() as f64;
        for (n, &x) in w2.iter().enumerate() {
            assert!((x - dt * dt * (n as f64 + 1.0)).abs() < 1e-7 * largest, "1/s^2 at {n}: {x}");
        }
        // BDF2: 2 dt / ((1 - z)(3 - z)) = dt sum z^n (1 - 3^-(n+1)).
        let c2 = Contour::new(Multistep::Bdf2, dt, 200, 1e-16);
        let w = weights_of(|s| s.inv(), &c2);
        for (n, &x) in w.iter().enumerate() {
            let exact = dt * (1.0 - 3f64.powi(-(n as i32 + 1)));
            assert!((x - exact).abs() < 1e-7 * dt, "1/s BDF2 at {n}: {x} vs {exact}");
        }
    }

    #[test]
    fn default_contour_error_is_about_sqrt_eps() {
        let c = Contour::new(Multistep::Bdf2, 0.01, 300, 1e-10);
        let w = weights_of(|s| s.inv(), &c);
        let worst = w
            .iter()
            .enumerate()
            .map(|(n, &x)| (x / (0.01 * (1.0 - 3f64.powi(-(n as i32 + 1)))) - 1.0).abs())
            .fold(0.0, f64::max);
        assert!(worst < 3e-5 && worst > 1e-9, "worst relative weight error {worst:e}");
    }

    /// Error at t = 1 of the CQ approximation of (e^-t * sin)(t) = (sin t - cos t + e^-t) / 2.
    fn convolution_error(method: Multistep, steps: usize) -> f64 {
        let dt = 1.0 / steps as f64;
        let c = Contour::new(method, dt, steps, 1e-16);
        let w = weights_of(|s| (s + 1.0).inv(), &c);
        let g: Vec<f64> = (0..=steps).map(|n| (n as f64 * dt).sin()).collect();
        let y = convolve(&w, &g);
        let exact = 0.5 * (1f64.sin() - 1f64.cos() + (-1f64).exp());
        (y[steps] - exact).abs()
    }

    #[test]
    fn bdf2_convolution_converges_at_second_order_and_bdf1_at_first() {
        for (method, order) in [(Multistep::Bdf2, 2.0), (Multistep::Bdf1, 1.0)] {
            let e: Vec<f64> = [20, 40, 80, 160].iter().map(|&n| convolution_error(method, n)).collect();
            for k in 1..e.len() {
                let observed = (e[k - 1] / e[k]).log2();
                assert!((observed - order).abs() < 0.15, "{method:?}: errors {e:?}, order {observed}");
            }
        }
    }
}
