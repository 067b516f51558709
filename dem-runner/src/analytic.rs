//! Analytic solutions the runner compares against (DESIGN §10). The project computes these
//! itself; no reference numbers are copied from elsewhere.

/// Axial displacement u(x, t) of a rod fixed at x = 0 under an end force P0 H(t) at x = L
/// (1D wave equation, d'Alembert with reflections):
/// u(x,t) = P0/(E A) sum_n (-1)^n [R(ct - (2n+1)L + x) - R(ct - (2n+1)L - x)], R(z) = max(z, 0).
/// Positive P0 pulls (u > 0).
pub fn rod_step_displacement(x: f64, t: f64, length: f64, c: f64, p0_over_ea: f64) -> f64 {
    let ramp = |z: f64| z.max(0.0);
    let ct = c * t;
    let mut sum = 0.0;
    let mut n = 0usize;
    // Terms vanish once (2n+1)L - x exceeds ct.
    while (2 * n + 1) as f64 * length - x < ct {
        let a = ct - (2 * n + 1) as f64 * length;
        let sign = if n.is_multiple_of(2) { 1.0 } else { -1.0 };
        sum += sign * (ramp(a + x) - ramp(a - x));
        n += 1;
    }
    p0_over_ea * sum
}

/// RMS and max of |a - b| over two equally long series, divided by `scale`.
pub fn normalised_errors(numeric: &[f64], exact: &[f64], scale: f64) -> (f64, f64) {
    let n = numeric.len().min(exact.len()).max(1);
    let (mut sq, mut max) = (0.0f64, 0.0f64);
    for (a, b) in numeric.iter().zip(exact) {
        let e = (a - b).abs();
        sq += e * e;
        max = max.max(e);
    }
    ((sq / n as f64).sqrt() / scale, max / scale)
}

use bemdem_model::case::{At, Case, Geometry, HistoryName, LoadKind, ProbeKind};

/// The analytic solution of a case at its probes, one value per probe column, for the cavity (pressure on `inner`) and the rod (end force,
/// nu = 0), step or pulse histories, with the static displacement that normalises errors
/// (at r = a for the cavity, at the loaded end for the rod). One load only (`[load]`).
pub fn case_solution(case: &Case, times: &[f64]) -> Option<(Vec<Vec<f64>>, f64)> {
    let m = &case.material;
    let load = case.load.single()?;
    let pulse = match load.history {
        HistoryName::Step => None,
        HistoryName::Pulse => Some(load.duration?),
        HistoryName::Table => return None,
    };
    let with_pulse = |f: &dyn Fn(f64) -> f64, t: f64| match pulse {
        Some(d) if t > d => f(t) - f(t - d),
        _ => f(t),
    };
    match case.geometry {
        Geometry::Cavity { inner_radius: a, .. } if load.kind == LoadKind::Pressure => {
            let p0 = load.magnitude;
            let mu = m.young / (2.0 * (1.0 + m.poisson));
            let mut rows = vec![vec![]; times.len()];
            for p in &case.probes {
                match (p.kind, p.at, p.radius) {
                    (ProbeKind::Ring, _, Some(r)) => {
                        for (row, &t) in rows.iter_mut().zip(times) {
                            row.push(with_pulse(
                                &|t| cavity_step_displacement(m.young, m.poisson, m.density, a, r, p0, t),
                                t,
                            ));
                        }
                    }
                    (ProbeKind::Point, Some(At::Point([x, y])), _) => {
                        let o = case.geometry.centre();
                        let (x, y) = (x - o.x, y - o.y);
                        let r = x.hypot(y);
                        for (row, &t) in rows.iter_mut().zip(times) {
                            let ur = with_pulse(
                                &|t| cavity_step_displacement(m.young, m.poisson, m.density, a, r, p0, t),
                                t,
                            );
                            row.push(ur * x / r);
                            row.push(ur * y / r);
                        }
                    }
                    _ => return None,
                }
            }
            Some((rows, (p0 * a / (2.0 * mu)).abs()))
        }
        Geometry::Rod { length, height, .. } if load.kind == LoadKind::Force && m.poisson == 0.0 => {
            let k = load.magnitude / (m.young * height * case.model.thickness);
            let c = (m.young / m.density).sqrt();
            let mut rows = vec![vec![]; times.len()];
            for p in &case.probes {
                let (ProbeKind::Section, Some(At::X(x))) = (p.kind, p.at) else { return None };
                for (row, &t) in rows.iter_mut().zip(times) {
                    row.push(with_pulse(&|t| rod_step_displacement(x, t, length, c, k), t));
                }
            }
            Some((rows, (k * length).abs()))
        }
        _ => None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rod_end_is_a_triangle_wave_of_period_4l_over_c() {
        let (l, c, k) = (2.0, 5000.0, 1.0);
        let period = 4.0 * l / c;
        // Peak 2 P0 L/(EA) at half period, back to zero at a full period, linear in between.
        assert!((rod_step_displacement(l, period / 2.0, l, c, k) - 2.0 * l).abs() < 1e-12);
        assert!(rod_step_displacement(l, period, l, c, k).abs() < 1e-12);
        assert!((rod_step_displacement(l, period / 4.0, l, c, k) - l).abs() < 1e-12);
        assert!((rod_step_displacement(l, 1.25 * period, l, c, k) - l).abs() < 1e-9);
        // The fixed end never moves; the middle starts once the front arrives at L/(2c).
        assert_eq!(rod_step_displacement(0.0, 0.7 * period, l, c, k), 0.0);
        assert_eq!(rod_step_displacement(1.0, 0.99 * (1.0 / c), l, c, k), 0.0);
        // Time average over a period is the static displacement P0 L/(EA).
        let m = 4000;
        let mean: f64 = (0..m)
            .map(|i| rod_step_displacement(l, (i as f64 + 0.5) * period / m as f64, l, c, k))
            .sum::<f64>()
            / m as f64;
        assert!((mean - l).abs() < 1e-9);
    }
}

/// Numerical inverse Laplace transform by the fixed Talbot contour (Abate & Valkó 2004):
/// f(t) = (r / M) [ F(r) e^{r t} / 2 + sum_{k=1}^{M-1} Re( e^{t s_k} F(s_k) (1 + i sigma_k) ) ],
/// s_k = r theta_k (cot theta_k + i), sigma_k = theta_k + (theta_k cot theta_k - 1) cot theta_k,
/// theta_k = k pi / M, r = 2 M / (5 t). About 0.6 M correct digits for smooth f (t > 0).
pub fn talbot(f: impl Fn(num_complex::Complex64) -> num_complex::Complex64, t: f64, m: usize) -> f64 {
    use num_complex::Complex64 as C;
    let r = 2.0 * m as f64 / (5.0 * t);
    let mut sum = 0.5 * (f(C::new(r, 0.0)) * (r * t).exp()).re;
    for k in 1..m {
        let th = k as f64 * std::f64::consts::PI / m as f64;
        let cot = th.cos() / th.sin();
        let s = C::new(r * th * cot, r * th);
        let sigma = th + (th * cot - 1.0) * cot;
        sum += ((s * t).exp() * f(s) * C::new(1.0, sigma)).re;
    }
    r / m as f64 * sum
}

/// Radial displacement u_r(r, t) of an infinite plane-strain medium (E, nu, rho) around a
/// cylindrical cavity of radius a under a sudden pressure p0 H(t) (DESIGN §10):
/// u_r(r, s) = (p0 / s) K1(k r) / [(lambda + 2 mu) k K0(k a) + (2 mu / a) K1(k a)], k = s / c_p.
/// The delay e^{-s (r - a) / c_p} is factored out (scaled Bessel functions), so the Talbot
/// inversion sees a smooth function of the retarded time t - (r - a) / c_p; u = 0 before the
/// front arrives. Static limit: p0 a^2 / (2 mu r).
pub fn cavity_step_displacement(
    young: f64,
    poisson: f64,
    density: f64,
    a: f64,
    r: f64,
    p0: f64,
    t: f64,
) -> f64 {
    use complex_bessel::{Scaling, besselk_seq_into};
    use num_complex::Complex64 as C;
    let mu = young / (2.0 * (1.0 + poisson));
    let m_p = young * (1.0 - poisson) / ((1.0 + poisson) * (1.0 - 2.0 * poisson));
    let cp = (m_p / density).sqrt();
    let tau = t - (r - a) / cp;
    if tau <= 0.0 {
        return 0.0;
    }
    let transform = |s: C| {
        let k = s / cp;
        let (mut kr, mut ka) = ([C::new(0.0, 0.0); 2], [C::new(0.0, 0.0); 2]);
        // Scaled: K_nu(z) e^{z}. The ratio below carries e^{-k (r - a)}, moved into tau.
        if besselk_seq_into(0.0, k * r, Scaling::Exponential, &mut kr).is_err()
            || besselk_seq_into(0.0, k * a, Scaling::Exponential, &mut ka).is_err()
        {
            return C::new(f64::NAN, 0.0);
        }
        (p0 / s) * kr[1] / (k * m_p * ka[0] + ka[1] * (2.0 * mu / a))
    };
    talbot(transform, tau, 32)
}

#[cfg(test)]
mod laplace_tests {
    use super::*;

    #[test]
    fn talbot_inverts_known_transforms() {
        use num_complex::Complex64 as C;
        for t in [0.1, 1.0, 5.0] {
            let e = talbot(|s: C| (s + 1.0).inv(), t, 32);
            assert!((e - (-t).exp()).abs() < 1e-9, "t {t}: {e}");
            let sin = talbot(|s: C| (s * s + 1.0).inv(), t, 32);
            assert!((sin - f64::sin(t)).abs() < 1e-9, "t {t}: {sin}");
        }
    }

    #[test]
    fn cavity_solution_is_causal_and_tends_to_the_static_displacement() {
        let (e, nu, rho, a, p0) = (1.0e5, 0.0, 1000.0, 1.0, 1.0e3);
        let mu = e / 2.0;
        assert_eq!(cavity_step_displacement(e, nu, rho, a, 4.0, p0, 0.29), 0.0); // front at 0.3 s
        for r in [1.0, 4.0] {
            let late = cavity_step_displacement(e, nu, rho, a, r, p0, 60.0);
            let stat = p0 * a * a / (2.0 * mu * r);
            assert!((late / stat - 1.0).abs() < 2e-2, "r {r}: {late} vs {stat}");
        }
        // Early times at the wall: the wall starts with velocity p0 / (rho c_p).
        let cp = (e / rho).sqrt();
        let dt = 1e-4;
        let v0 = cavity_step_displacement(e, nu, rho, a, a, p0, dt) / dt;
        assert!((v0 / (p0 / (rho * cp)) - 1.0).abs() < 1e-2, "initial wall velocity {v0}");
    }
}
