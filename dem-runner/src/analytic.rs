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
