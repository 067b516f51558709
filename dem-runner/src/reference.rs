//! A reference probe history for calibration (`dem-runner calibrate --reference FILE`): the
//! `probes.csv` of another run (a finer packing, the BEM alone) or measurements in the same
//! layout. It stands in for the analytic solution where a case has none (a tunnel, two
//! cavities, a Gmsh domain).
//!
//! Layout: a header `t,NAME.col,...`, then one row of numbers per time, times increasing;
//! blank lines and `#` comments are skipped.

use crate::{Error, Result};
use std::path::{Path, PathBuf};

/// Largest reference file read, bytes.
const MAX_REFERENCE_BYTES: u64 = 1 << 30;

/// A probe history to compare runs with.
#[derive(Debug, Clone, PartialEq)]
pub struct Reference {
    /// Where it was read from.
    pub path: PathBuf,
    /// Column names after `t`.
    pub columns: Vec<String>,
    /// Times, increasing.
    pub times: Vec<f64>,
    /// One row per time, one value per column.
    pub rows: Vec<Vec<f64>>,
}

impl Reference {
    /// Reads a reference; errors name the file, the line and the problem.
    pub fn read(path: &Path) -> Result<Self> {
        let bad = |problem: String| Error::case("--reference", format!("{}: {problem}", path.display()));
        let text = bemdem_model::files::read_text_capped(path, MAX_REFERENCE_BYTES).map_err(bad)?;
        let mut lines = text
            .lines()
            .enumerate()
            .map(|(i, l)| (i + 1, l.trim()))
            .filter(|(_, l)| !l.is_empty() && !l.starts_with('#'));
        let (_, header) =
            lines.next().ok_or_else(|| bad("empty: expected a header t,NAME.col,...".into()))?;
        let names: Vec<String> = header.split(',').map(|s| s.trim().to_owned()).collect();
        if names.len() < 2 || !matches!(names[0].as_str(), "t" | "time") {
            return Err(bad(format!("line 1: expected a header t,NAME.col,..., got \"{header}\"")));
        }
        let (mut times, mut rows) = (vec![], vec![]);
        for (line, l) in lines {
            let values: Vec<f64> = l
                .split(',')
                .map(|v| v.trim().parse::<f64>().ok().filter(|x| x.is_finite()))
                .collect::<Option<_>>()
                .ok_or_else(|| {
                    bad(format!("line {line}: expected {} finite numbers, got \"{l}\"", names.len()))
                })?;
            if values.len() != names.len() {
                return Err(bad(format!("line {line}: {} values for {} columns", values.len(), names.len())));
            }
            if times.last().is_some_and(|&t| values[0] <= t) {
                return Err(bad(format!("line {line}: times must increase")));
            }
            times.push(values[0]);
            rows.push(values[1..].to_vec());
        }
        if times.len() < 2 {
            return Err(bad("needs at least two rows".into()));
        }
        Ok(Self { path: path.to_path_buf(), columns: names[1..].to_vec(), times, rows })
    }

    /// The value of column `c` at `t` in `[times[0], times[last]]`, linear between rows.
    fn at(&self, c: usize, t: f64) -> f64 {
        let i = self.times.partition_point(|&x| x <= t).clamp(1, self.times.len() - 1);
        let (t0, t1) = (self.times[i - 1], self.times[i]);
        let w = ((t - t0) / (t1 - t0)).clamp(0.0, 1.0);
        self.rows[i - 1][c] * (1.0 - w) + self.rows[i][c] * w
    }

    /// (RMS, max) error of the run's columns of `probe` against the reference at the run's
    /// times within the reference's span (the reference interpolated linearly), each column's
    /// error divided by the largest |value| of the probe's reference columns; the RMS of the
    /// columns' RMS and the largest max, as against the analytic solution.
    pub fn errors(
        &self,
        probe: &str,
        columns: &[String],
        times: &[f64],
        rows: &[Vec<f64>],
    ) -> Result<(f64, f64)> {
        let prefix = format!("{probe}.");
        let pairs: Vec<(usize, usize)> = columns
            .iter()
            .enumerate()
            .filter(|(_, c)| c.starts_with(&prefix))
            .map(|(k, c)| {
                self.columns.iter().position(|r| r == c).map(|r| (k, r)).ok_or_else(|| {
                    Error::case(
                        "--reference",
                        format!(
                            "{} has no column {c}; it has {}",
                            self.path.display(),
                            self.columns.join(", ")
                        ),
                    )
                })
            })
            .collect::<Result<_>>()?;
        let (t0, t1) = (self.times[0], self.times[self.times.len() - 1]);
        let within: Vec<usize> = (0..times.len()).filter(|&n| times[n] >= t0 && times[n] <= t1).collect();
        if pairs.is_empty() || within.len() < 2 {
            return Err(Error::case(
                "--reference",
                format!(
                    "{}: nothing to compare (probe {probe}: {} columns, {} run times in [{t0}, {t1}] s)",
                    self.path.display(),
                    pairs.len(),
                    within.len()
                ),
            ));
        }
        let scale = pairs
            .iter()
            .flat_map(|&(_, r)| self.rows.iter().map(move |row| row[r].abs()))
            .fold(0.0, f64::max)
            .max(f64::MIN_POSITIVE);
        let (mut sum_sq, mut max) = (0.0, 0.0f64);
        for &(k, r) in &pairs {
            let mut sq = 0.0;
            for &n in &within {
                let e = (rows[n][k] - self.at(r, times[n])).abs() / scale;
                sq += e * e;
                max = max.max(e);
            }
            sum_sq += sq / within.len() as f64;
        }
        Ok(((sum_sq / pairs.len() as f64).sqrt(), max))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn write(text: &str) -> (tempfile::TempDir, PathBuf) {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("ref.csv");
        std::fs::write(&path, text).unwrap();
        (dir, path)
    }

    #[test]
    fn a_run_equal_to_its_reference_has_no_error_and_a_shift_is_measured_on_the_scale() {
        let (_dir, path) = write("t,A.ur,B.ur\n# a comment\n0,0,1\n1,2,1\n2,4,1\n");
        let r = Reference::read(&path).unwrap();
        let cols = ["A.ur".to_owned(), "C.ux".to_owned()];
        // Run times between and beyond the reference's rows: interpolated, and 3 s left out.
        let times = [0.0, 0.5, 1.5, 2.0, 3.0];
        let rows: Vec<Vec<f64>> = times.iter().map(|&t| vec![2.0 * t, 9.0]).collect();
        assert_eq!(r.errors("A", &cols, &times, &rows).unwrap(), (0.0, 0.0));
        let shifted: Vec<Vec<f64>> = rows.iter().map(|row| vec![row[0] + 0.4, 9.0]).collect();
        let (rms, max) = r.errors("A", &cols, &times, &shifted).unwrap();
        assert!((rms - 0.1).abs() < 1e-15 && (max - 0.1).abs() < 1e-15, "{rms} {max}");
        let e = r.errors("C", &cols, &times, &rows).unwrap_err().to_string();
        assert!(e.contains("no column C.ux") && e.contains("A.ur, B.ur"), "{e}");
    }

    #[test]
    fn bad_references_are_refused_with_the_file_and_the_line() {
        for (text, says) in [
            ("", "empty"),
            ("x,A.ur\n0,1\n1,2\n", "line 1: expected a header"),
            ("t,A.ur\n0,1\n1,x\n", "line 3: expected 2 finite numbers"),
            ("t,A.ur\n0,1\n0,2\n", "line 3: times must increase"),
            ("t,A.ur\n0,1\n", "at least two rows"),
        ] {
            let (_dir, path) = write(text);
            let e = Reference::read(&path).unwrap_err().to_string();
            assert!(e.contains("--reference") && e.contains("ref.csv") && e.contains(says), "{text:?}: {e}");
        }
    }
}
