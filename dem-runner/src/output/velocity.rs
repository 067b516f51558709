//! Probe velocities (issue 14, item 4): each probe column's velocity series, written beside
//! its displacement (probe_velocity.csv, `/probe_velocity` in results.h5) and the series the
//! PPV of summary.json is taken from.
//!
//! The velocity at row i is the derivative of the quadratic through rows i - 1, i, i + 1
//! (the first and last rows use their own row and the next two inwards): second order in the
//! row spacing, and on uniform rows it is the central difference (u_(i+1) - u_(i-1)) / 2Δt,
//! which is the DEM's own velocity of a particle and, away from the ends, the BDF2-consistent
//! derivative of a BEM point's CQ displacement to the same order.

/// The velocity column of a displacement column: `C.ux` -> `C.vx`, `C.uy` -> `C.vy`,
/// `A.ur` -> `A.vr`, any other `tip` -> `tip.v`.
pub fn velocity_column(column: &str) -> String {
    match column.rsplit_once('.') {
        Some((name, part)) if part.starts_with('u') => format!("{name}.v{}", &part[1..]),
        _ => format!("{column}.v"),
    }
}

/// du/dt at every time of `time` (strictly increasing; fewer than two rows give zeros).
///
/// Row i uses rows i - 1, i, i + 1 (interior), 0, 1, 2 (first) or n - 2, n - 1, n (last):
/// the exact derivative of the interpolating quadratic at t_i.
pub fn derivative(time: &[f64], u: &[f64]) -> Vec<f64> {
    let n = time.len().min(u.len());
    if n < 2 {
        return vec![0.0; n];
    }
    if n == 2 {
        let v = (u[1] - u[0]) / (time[1] - time[0]);
        return vec![v, v];
    }
    (0..n)
        .map(|i| {
            let c = i.clamp(1, n - 2); // the middle row of the three used
            let (t0, t1, t2) = (time[c - 1], time[c], time[c + 1]);
            let (u0, u1, u2) = (u[c - 1], u[c], u[c + 1]);
            let t = time[i];
            // d/dt of the Lagrange quadratic through (t0,u0), (t1,u1), (t2,u2), at t.
            u0 * ((t - t1) + (t - t2)) / ((t0 - t1) * (t0 - t2))
                + u1 * ((t - t0) + (t - t2)) / ((t1 - t0) * (t1 - t2))
                + u2 * ((t - t0) + (t - t1)) / ((t2 - t0) * (t2 - t1))
        })
        .collect()
}

/// The velocity rows of displacement `rows` (`rows[i][c]` at `times[i]`), column by column.
pub fn velocity_rows(times: &[f64], rows: &[Vec<f64>]) -> Vec<Vec<f64>> {
    let columns = rows.first().map_or(0, Vec::len);
    let series: Vec<Vec<f64>> =
        (0..columns).map(|c| derivative(times, &rows.iter().map(|r| r[c]).collect::<Vec<f64>>())).collect();
    (0..rows.len()).map(|i| series.iter().map(|s| s[i]).collect()).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn velocity_columns_say_which_component() {
        let names: Vec<String> = ["C.ux", "C.uy", "A.ur", "tip"].map(velocity_column).to_vec();
        assert_eq!(names, ["C.vx", "C.vy", "A.vr", "tip.v"]);
    }

    #[test]
    fn the_derivative_of_a_quadratic_is_exact_on_uneven_rows() {
        let t = [0.0, 0.1, 0.25, 0.3, 0.7, 1.0];
        let u: Vec<f64> = t.iter().map(|&t| 2.0 - 3.0 * t + 5.0 * t * t).collect();
        for (v, &t) in derivative(&t, &u).iter().zip(&t) {
            assert!((v - (-3.0 + 10.0 * t)).abs() < 1e-12, "at {t}: {v}");
        }
    }

    /// A sine at two row spacings: the worst error over the rows (ends included) falls by 4
    /// when the spacing halves, the second order the module documents.
    #[test]
    fn the_velocity_of_a_sine_converges_at_second_order() {
        let (a, w) = (2e-3, 40.0);
        let worst = |dt: f64| {
            let t: Vec<f64> = (0..=(0.5 / dt).round() as usize).map(|k| k as f64 * dt).collect();
            let u: Vec<f64> = t.iter().map(|&t| a * (w * t).sin()).collect();
            let v = derivative(&t, &u);
            t.iter().zip(&v).map(|(&t, v)| (v - a * w * (w * t).cos()).abs()).fold(0.0, f64::max) / (a * w)
        };
        let (coarse, fine) = (worst(1e-3), worst(5e-4));
        let order = (coarse / fine).log2();
        assert!(coarse < (40.0f64 * 1e-3).powi(2), "error {coarse:e}");
        assert!((1.8..2.2).contains(&order), "observed order {order}");
    }

    #[test]
    fn short_series_do_not_panic() {
        assert_eq!(derivative(&[], &[]), Vec::<f64>::new());
        assert_eq!(derivative(&[0.0], &[1.0]), vec![0.0]);
        assert_eq!(derivative(&[0.0, 0.5], &[1.0, 2.0]), vec![2.0, 2.0]);
        assert_eq!(velocity_rows(&[0.0, 1.0], &[vec![0.0, 1.0], vec![2.0, 1.0]]), [[2.0, 0.0], [2.0, 0.0]]);
    }
}
