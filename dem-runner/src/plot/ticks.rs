//! Axis ticks and their labels: multiples of a 1-2-5 step, one number format per axis, and an
//! SI prefix on the unit instead of exponents on every label (`t [ms]` with ticks 0, 1, ... 5,
//! not `5.0e-4` beside `0.0010`).

/// A plotted quantity: its symbol and its SI unit (`"m"`, `"s"`, `"m/s"`; empty if none).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Quantity<'a> {
    /// Symbol or name, e.g. `"u"`, `"speed"`.
    pub name: &'a str,
    /// SI unit without prefix, e.g. `"m"`; `""` for a pure number.
    pub unit: &'a str,
}

/// The ticks of one axis over `[lo, hi]` and how to write them.
#[derive(Debug, Clone, PartialEq)]
pub struct Axis {
    /// Tick positions, in data units: `k * step` for whole `k`, so zero is exactly zero.
    pub ticks: Vec<f64>,
    /// Distance between ticks, data units.
    pub step: f64,
    /// Labels are written as multiples of `10^exponent` (a multiple of 3).
    pub exponent: i32,
    /// Digits after the decimal point, the same for every label of the axis.
    pub digits: usize,
}

/// A 1-2-5 step giving about `about` intervals over `span` (> 0).
pub fn nice_step(span: f64, about: f64) -> f64 {
    let raw = span / about;
    let mag = 10f64.powf(raw.log10().floor());
    let f = raw / mag;
    let m = if f < 1.5 {
        1.0
    } else if f < 3.5 {
        2.0
    } else if f < 7.5 {
        5.0
    } else {
        10.0
    };
    m * mag
}

impl Axis {
    /// Ticks for `[lo, hi]` with about `about` intervals. An empty or non-finite range gets the
    /// ticks of [0, 1].
    pub fn new(lo: f64, hi: f64, about: f64) -> Self {
        let (lo, hi) = if lo.is_finite() && hi.is_finite() && lo < hi { (lo, hi) } else { (0.0, 1.0) };
        let step = nice_step(hi - lo, about);
        // Whole multiples (with a relative slack so that a tick on an end is kept).
        let slack = 1e-9;
        let first = (lo / step - slack).ceil() as i64;
        let last = (hi / step + slack).floor() as i64;
        let ticks: Vec<f64> = (first..=last).map(|k| k as f64 * step).collect();
        let largest = ticks.iter().fold(0.0f64, |m, t| m.max(t.abs()));
        // Engineering exponent: labels between 0.01 and 9999 are written as they are.
        let exponent = if largest >= 1e4 || (largest > 0.0 && largest < 1e-2) {
            3 * (largest.log10().floor() as i32).div_euclid(3)
        } else {
            0
        };
        let scaled_step = step / 10f64.powi(exponent);
        let digits = (-(scaled_step.log10() + 1e-9).floor()).max(0.0) as usize;
        Self { ticks, step, exponent, digits }
    }

    /// The label of a value on this axis (a tick, or any value written the same way).
    pub fn label(&self, v: f64) -> String {
        let scaled = v / 10f64.powi(self.exponent);
        // The axis's fixed digits absorb rounding (3 * 0.1 prints as 0.3); a rounded negative
        // zero prints as zero.
        let s = format!("{:.*}", self.digits, scaled);
        if s.trim_start_matches('-').chars().all(|c| c == '0' || c == '.') {
            s.trim_start_matches('-').to_owned()
        } else {
            s
        }
    }

    /// The axis title, `name [unit]` with the unit prefixed for the exponent (`u [mm]`), or
    /// `name [×10^e unit]` where there is no SI prefix.
    pub fn title(&self, q: Quantity<'_>) -> String {
        let prefix = match self.exponent {
            0 => Some(""),
            -3 => Some("m"),
            -6 => Some("µ"),
            -9 => Some("n"),
            3 => Some("k"),
            6 => Some("M"),
            9 => Some("G"),
            _ => None,
        };
        match (prefix, q.unit.is_empty()) {
            (Some(""), true) => q.name.to_owned(),
            (Some(p), false) => format!("{} [{p}{}]", q.name, q.unit),
            _ => {
                let unit = if q.unit.is_empty() { String::new() } else { format!(" {}", q.unit) };
                format!("{} [×10{}{unit}]", q.name, superscript(self.exponent))
            }
        }
    }
}

/// `-6` as `⁻⁶`.
fn superscript(n: i32) -> String {
    n.to_string()
        .chars()
        .map(|c| match c {
            '-' => '⁻',
            '0' => '⁰',
            '1' => '¹',
            '2' => '²',
            '3' => '³',
            '4' => '⁴',
            '5' => '⁵',
            '6' => '⁶',
            '7' => '⁷',
            '8' => '⁸',
            _ => '⁹',
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn labels(a: &Axis) -> Vec<String> {
        a.ticks.iter().map(|&t| a.label(t)).collect()
    }

    #[test]
    fn a_zero_tick_is_exactly_zero_and_written_as_zero() {
        // The old plots printed this range's zero tick as -1.4e-17.
        let a = Axis::new(-6.0e-4, 0.0126, 6.0);
        assert!(a.ticks.contains(&0.0));
        assert_eq!(a.exponent, 0);
        assert_eq!(labels(&a), ["0.000", "0.002", "0.004", "0.006", "0.008", "0.010", "0.012"]);
    }

    #[test]
    fn one_axis_has_one_format_and_a_prefixed_unit() {
        // 0 .. 5 ms: the old plots mixed 5.0e-4 and 0.0010 on this axis.
        let a = Axis::new(0.0, 0.005, 8.0);
        assert_eq!(a.exponent, -3);
        assert_eq!(a.title(Quantity { name: "t", unit: "s" }), "t [ms]");
        let l = labels(&a);
        assert_eq!(l.first().map(String::as_str), Some("0.0"));
        assert_eq!(l.last().map(String::as_str), Some("5.0"));
        assert!(l.iter().all(|s| s.len() == 3), "{l:?}");
        // Micrometres for the rod's displacements.
        let u = Axis::new(-8e-8, 1.68e-6, 6.0);
        assert_eq!(u.title(Quantity { name: "u", unit: "m" }), "u [µm]");
        assert_eq!(labels(&u), ["0.0", "0.2", "0.4", "0.6", "0.8", "1.0", "1.2", "1.4", "1.6"]);
    }

    #[test]
    fn the_end_ticks_are_kept_and_large_values_get_a_prefix() {
        let a = Axis::new(0.0, 0.6, 8.0);
        assert_eq!(labels(&a).last().map(String::as_str), Some("0.6"));
        let p = Axis::new(0.0, 2.5e6, 5.0);
        assert_eq!(p.title(Quantity { name: "p", unit: "Pa" }), "p [MPa]");
        assert_eq!(labels(&p), ["0.0", "0.5", "1.0", "1.5", "2.0", "2.5"]);
        let n = Axis::new(0.0, 1.0, 5.0);
        assert_eq!(n.title(Quantity { name: "intact fraction", unit: "" }), "intact fraction");
        let tiny = Axis::new(0.0, 3e-13, 3.0);
        assert_eq!(tiny.title(Quantity { name: "e", unit: "" }), "e [×10⁻¹⁵]");
    }

    #[test]
    fn a_degenerate_range_gets_usable_ticks() {
        for (lo, hi) in [(1.0, 1.0), (f64::NAN, 2.0), (3.0, 1.0)] {
            let a = Axis::new(lo, hi, 5.0);
            assert_eq!(labels(&a), ["0.0", "0.2", "0.4", "0.6", "0.8", "1.0"], "{lo} {hi}");
        }
    }
}
