//! What blasting engineers report of a probe (issue 14, item 4): its peak displacement and
//! its peak particle velocity (PPV), each with its time, in summary.json. The velocity is the
//! series of probe_velocity.csv ([`super::velocity::derivative`]: second order, at the rows'
//! times). A probe with both an `.ux` and a `.uy` column also gets its vector peaks, of |u|
//! and of |v| (the peak vector sum, PVS).

use serde::Serialize;

/// The peaks of one probe column (or of a probe's vector, `NAME.vector`).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ProbePeak {
    /// The column (`C.ux`), or `C.vector` for the magnitude of (C.ux, C.uy).
    pub column: String,
    /// Largest |u|, m.
    pub peak: f64,
    /// Its time, s.
    pub peak_time: f64,
    /// Largest |du/dt|, m/s.
    pub ppv: f64,
    /// Its time, s.
    pub ppv_time: f64,
}

/// Peak |u| and PPV with their times for the components `u` (one series each, the magnitude
/// of the vector when more than one) sampled at `time`.
pub fn peak_and_ppv(time: &[f64], u: &[&[f64]]) -> ProbePeak {
    let v: Vec<Vec<f64>> = u.iter().map(|c| super::velocity::derivative(time, c)).collect();
    let rows = u.iter().map(|c| c.len()).min().unwrap_or(0);
    let mut p = ProbePeak { column: String::new(), peak: 0.0, peak_time: 0.0, ppv: 0.0, ppv_time: 0.0 };
    for (i, &t) in time.iter().enumerate().take(rows) {
        let here = u.iter().map(|c| c[i].powi(2)).sum::<f64>().sqrt();
        let speed = v.iter().map(|c| c[i].powi(2)).sum::<f64>().sqrt();
        if here > p.peak {
            (p.peak, p.peak_time) = (here, t);
        }
        if speed > p.ppv {
            (p.ppv, p.ppv_time) = (speed, t);
        }
    }
    p
}

/// The peaks of every column of the rows (`rows[i][c]` at `times[i]`), then of every probe
/// with `.ux` and `.uy` columns as a vector.
pub fn probe_peaks(columns: &[String], times: &[f64], rows: &[Vec<f64>]) -> Vec<ProbePeak> {
    let series: Vec<Vec<f64>> = (0..columns.len()).map(|c| rows.iter().map(|r| r[c]).collect()).collect();
    let mut out: Vec<ProbePeak> = columns
        .iter()
        .zip(&series)
        .map(|(name, u)| ProbePeak { column: name.clone(), ..peak_and_ppv(times, &[u]) })
        .collect();
    for (c, name) in columns.iter().enumerate() {
        let Some(probe) = name.strip_suffix(".ux") else { continue };
        if let Some(y) = columns.iter().position(|n| *n == format!("{probe}.uy")) {
            let vector = peak_and_ppv(times, &[&series[c], &series[y]]);
            out.push(ProbePeak { column: format!("{probe}.vector"), ..vector });
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_ppv_of_a_sine_is_its_amplitude_times_its_angular_frequency_at_its_zero() {
        let (a, w, dt) = (2e-3, 40.0, 1e-4);
        let t: Vec<f64> = (0..=2000).map(|k| k as f64 * dt).collect();
        let u: Vec<f64> = t.iter().map(|&t| a * (w * t).sin()).collect();
        let p = peak_and_ppv(&t, &[&u]);
        assert!((p.peak / a - 1.0).abs() < 1e-6, "{p:?}");
        // The velocity series is second order: O((w dt)^2).
        assert!((p.ppv / (a * w) - 1.0).abs() < (w * dt).powi(2), "{p:?}");
        // |sin| peaks at odd multiples of π / 2w, its slope at multiples of π / w.
        let half = std::f64::consts::FRAC_PI_2 / w;
        let k = (p.peak_time / half).round();
        assert!(k as i64 % 2 == 1 && (p.peak_time - k * half).abs() <= dt, "{p:?}");
        let k = (p.ppv_time / (2.0 * half)).round();
        assert!((p.ppv_time - 2.0 * k * half).abs() <= dt, "{p:?}");
    }

    #[test]
    fn a_probe_with_x_and_y_columns_gets_its_vector_peaks() {
        // A circle of radius 3 traced at angular speed 2: |u| = 3, |v| = 6 throughout, while
        // each component alone peaks at the same values at other times.
        let dt = 1e-4;
        let times: Vec<f64> = (0..=40000).map(|k| k as f64 * dt).collect();
        let rows: Vec<Vec<f64>> =
            times.iter().map(|&t| vec![3.0 * (2.0 * t).cos(), 3.0 * (2.0 * t).sin(), t]).collect();
        let columns: Vec<String> = ["C.ux", "C.uy", "A.ur"].iter().map(|s| s.to_string()).collect();
        let peaks = probe_peaks(&columns, &times, &rows);
        let names: Vec<&str> = peaks.iter().map(|p| p.column.as_str()).collect();
        assert_eq!(names, ["C.ux", "C.uy", "A.ur", "C.vector"]);
        let v = &peaks[3];
        assert!((v.peak - 3.0).abs() < 1e-9 && (v.ppv - 6.0).abs() < 1e-6, "{v:?}");
        // A.ur = t: its peak is at the end, its velocity 1 at every row (ends included).
        assert_eq!(peaks[2].peak_time, 4.0);
        assert!((peaks[2].ppv - 1.0).abs() < 1e-9);
    }
}
