//! Load histories: the time factor that multiplies a load's magnitude.

use crate::{Error, Result};

/// Time factor g(t) of a load P(t) = magnitude * g(t). Loads start at t = 0.
#[derive(Debug, Clone, PartialEq)]
pub enum History {
    /// Heaviside step: g = 1 for t >= 0.
    Step,
    /// Rectangular pulse: g = 1 for 0 <= t < duration, 0 after.
    Pulse {
        /// Pulse length in seconds (> 0).
        duration: f64,
    },
    /// Piecewise-linear table of (t, g), times strictly increasing; g is held constant
    /// before the first and after the last point.
    Table {
        /// The (t, g) points.
        points: Vec<(f64, f64)>,
    },
}

impl History {
    /// A pulse, checked: `key` names the case key for the error message.
    pub fn pulse(duration: f64, key: &str) -> Result<Self> {
        if !(duration.is_finite() && duration > 0.0) {
            return Err(Error::invalid(key, format!("pulse duration must be > 0 s, got {duration}")));
        }
        Ok(Self::Pulse { duration })
    }

    /// A table, checked for finite values and strictly increasing times.
    pub fn table(points: Vec<(f64, f64)>, key: &str) -> Result<Self> {
        if points.is_empty() {
            return Err(Error::invalid(key, "table needs at least one [t, value] point"));
        }
        for (i, &(t, g)) in points.iter().enumerate() {
            if !t.is_finite() || !g.is_finite() {
                return Err(Error::invalid(key, format!("point {i} = [{t}, {g}] is not finite")));
            }
            if i > 0 && t <= points[i - 1].0 {
                return Err(Error::invalid(
                    key,
                    format!("times must increase strictly: point {i} has t = {t}"),
                ));
            }
        }
        Ok(Self::Table { points })
    }

    /// g(t).
    pub fn factor(&self, t: f64) -> f64 {
        match self {
            Self::Step => 1.0,
            Self::Pulse { duration } => {
                if t < *duration {
                    1.0
                } else {
                    0.0
                }
            }
            Self::Table { points } => {
                let k = points.partition_point(|&(tk, _)| tk <= t);
                match k {
                    0 => points[0].1,
                    k if k == points.len() => points[k - 1].1,
                    k => {
                        let ((t0, g0), (t1, g1)) = (points[k - 1], points[k]);
                        g0 + (g1 - g0) * (t - t0) / (t1 - t0)
                    }
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn step_and_pulse_switch_at_their_edges() {
        assert_eq!(History::Step.factor(0.0), 1.0);
        let p = History::pulse(0.01, "load.duration").unwrap();
        assert_eq!(p.factor(0.0), 1.0);
        assert_eq!(p.factor(0.009_999), 1.0);
        assert_eq!(p.factor(0.01), 0.0);
    }

    #[test]
    fn table_interpolates_linearly_and_holds_its_ends() {
        let h = History::table(vec![(0.0, 0.0), (1.0, 2.0), (3.0, -2.0)], "load.points").unwrap();
        assert_eq!(h.factor(-1.0), 0.0);
        assert_eq!(h.factor(0.5), 1.0);
        assert_eq!(h.factor(1.0), 2.0);
        assert_eq!(h.factor(2.0), 0.0);
        assert_eq!(h.factor(10.0), -2.0);
    }

    #[test]
    fn bad_histories_name_the_key() {
        let e = History::table(vec![(0.0, 1.0), (0.0, 2.0)], "load.points").unwrap_err().to_string();
        assert!(e.starts_with("load.points:") && e.contains("increase"), "{e}");
        let e = History::pulse(-1.0, "load.duration").unwrap_err().to_string();
        assert!(e.starts_with("load.duration:"), "{e}");
        assert!(History::table(vec![], "load.points").is_err());
    }
}
