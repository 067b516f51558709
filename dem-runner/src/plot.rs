//! PNG pictures without a plotting stack: line plots of probe histories against the analytic
//! solution (DESIGN §7 `plots/*.png`) and particle pictures coloured by a field (velocity,
//! damage; paper Figs. 14, 16, 17). A small RGB canvas, a built-in 5x7 bitmap font, and the
//! `png` encoder: no system fonts or libraries, so plots come out the same on every machine.

use crate::{Error, Result};
use std::path::Path;

/// 5x7 glyphs: seven rows of five bits, most significant bit on the left.
const FONT: &[(char, [u8; 7])] = &[
    ('0', [14, 17, 19, 21, 25, 17, 14]),
    ('1', [4, 12, 4, 4, 4, 4, 14]),
    ('2', [14, 17, 1, 2, 4, 8, 31]),
    ('3', [30, 1, 1, 14, 1, 1, 30]),
    ('4', [2, 6, 10, 18, 31, 2, 2]),
    ('5', [31, 16, 30, 1, 1, 17, 14]),
    ('6', [6, 8, 16, 30, 17, 17, 14]),
    ('7', [31, 1, 2, 4, 8, 8, 8]),
    ('8', [14, 17, 17, 14, 17, 17, 14]),
    ('9', [14, 17, 17, 15, 1, 2, 12]),
    ('.', [0, 0, 0, 0, 0, 12, 12]),
    (',', [0, 0, 0, 0, 12, 4, 8]),
    ('-', [0, 0, 0, 31, 0, 0, 0]),
    ('+', [0, 4, 4, 31, 4, 4, 0]),
    ('=', [0, 0, 31, 0, 31, 0, 0]),
    (':', [0, 12, 12, 0, 12, 12, 0]),
    ('/', [1, 1, 2, 4, 8, 16, 16]),
    ('(', [2, 4, 8, 8, 8, 4, 2]),
    (')', [8, 4, 2, 2, 2, 4, 8]),
    ('[', [14, 8, 8, 8, 8, 8, 14]),
    (']', [14, 2, 2, 2, 2, 2, 14]),
    ('%', [24, 25, 2, 4, 8, 19, 3]),
    ('_', [0, 0, 0, 0, 0, 0, 31]),
    ('\'', [4, 4, 0, 0, 0, 0, 0]),
    ('A', [14, 17, 17, 31, 17, 17, 17]),
    ('B', [30, 17, 17, 30, 17, 17, 30]),
    ('C', [14, 17, 16, 16, 16, 17, 14]),
    ('D', [28, 18, 17, 17, 17, 18, 28]),
    ('E', [31, 16, 16, 30, 16, 16, 31]),
    ('F', [31, 16, 16, 30, 16, 16, 16]),
    ('G', [14, 17, 16, 23, 17, 17, 15]),
    ('H', [17, 17, 17, 31, 17, 17, 17]),
    ('I', [14, 4, 4, 4, 4, 4, 14]),
    ('J', [7, 2, 2, 2, 2, 18, 12]),
    ('K', [17, 18, 20, 24, 20, 18, 17]),
    ('L', [16, 16, 16, 16, 16, 16, 31]),
    ('M', [17, 27, 21, 21, 17, 17, 17]),
    ('N', [17, 17, 25, 21, 19, 17, 17]),
    ('O', [14, 17, 17, 17, 17, 17, 14]),
    ('P', [30, 17, 17, 30, 16, 16, 16]),
    ('Q', [14, 17, 17, 17, 21, 18, 13]),
    ('R', [30, 17, 17, 30, 20, 18, 17]),
    ('S', [15, 16, 16, 14, 1, 1, 30]),
    ('T', [31, 4, 4, 4, 4, 4, 4]),
    ('U', [17, 17, 17, 17, 17, 17, 14]),
    ('V', [17, 17, 17, 17, 17, 10, 4]),
    ('W', [17, 17, 17, 21, 21, 21, 10]),
    ('X', [17, 17, 10, 4, 10, 17, 17]),
    ('Y', [17, 17, 10, 4, 4, 4, 4]),
    ('Z', [31, 1, 2, 4, 8, 16, 31]),
    ('a', [0, 0, 14, 1, 15, 17, 15]),
    ('b', [16, 16, 22, 25, 17, 17, 30]),
    ('c', [0, 0, 14, 16, 16, 17, 14]),
    ('d', [1, 1, 13, 19, 17, 17, 15]),
    ('e', [0, 0, 14, 17, 31, 16, 14]),
    ('f', [6, 9, 8, 28, 8, 8, 8]),
    ('g', [0, 15, 17, 17, 15, 1, 14]),
    ('h', [16, 16, 22, 25, 17, 17, 17]),
    ('i', [4, 0, 12, 4, 4, 4, 14]),
    ('j', [2, 0, 6, 2, 2, 18, 12]),
    ('k', [16, 16, 18, 20, 24, 20, 18]),
    ('l', [12, 4, 4, 4, 4, 4, 14]),
    ('m', [0, 0, 26, 21, 21, 17, 17]),
    ('n', [0, 0, 22, 25, 17, 17, 17]),
    ('o', [0, 0, 14, 17, 17, 17, 14]),
    ('p', [0, 0, 30, 17, 30, 16, 16]),
    ('q', [0, 0, 13, 19, 15, 1, 1]),
    ('r', [0, 0, 22, 25, 16, 16, 16]),
    ('s', [0, 0, 14, 16, 14, 1, 30]),
    ('t', [8, 8, 28, 8, 8, 9, 6]),
    ('u', [0, 0, 17, 17, 17, 19, 13]),
    ('v', [0, 0, 17, 17, 17, 10, 4]),
    ('w', [0, 0, 17, 17, 21, 21, 10]),
    ('x', [0, 0, 17, 10, 4, 10, 17]),
    ('y', [0, 0, 17, 17, 15, 1, 14]),
    ('z', [0, 0, 31, 2, 4, 8, 31]),
];

/// An RGB image.
#[derive(Debug, Clone)]
pub struct Canvas {
    /// Width, px.
    pub width: usize,
    /// Height, px.
    pub height: usize,
    rgb: Vec<u8>,
}

/// A colour.
pub type Rgb = [u8; 3];

/// Line colours of the plots, in order.
pub const PALETTE: [Rgb; 6] =
    [[31, 119, 180], [214, 39, 40], [44, 160, 44], [148, 103, 189], [255, 127, 14], [23, 190, 207]];

impl Canvas {
    /// A white canvas.
    pub fn new(width: usize, height: usize) -> Self {
        Self { width, height, rgb: vec![255; 3 * width * height] }
    }

    /// Sets one pixel (ignored outside).
    pub fn put(&mut self, x: i64, y: i64, c: Rgb) {
        if x >= 0 && y >= 0 && (x as usize) < self.width && (y as usize) < self.height {
            let k = 3 * (y as usize * self.width + x as usize);
            self.rgb[k..k + 3].copy_from_slice(&c);
        }
    }

    /// A line of the given width from (x0, y0) to (x1, y1); `dash` > 0 draws dashes of that
    /// many pixels.
    pub fn line(&mut self, (x0, y0): (f64, f64), (x1, y1): (f64, f64), width: f64, dash: f64, c: Rgb) {
        let len = ((x1 - x0).powi(2) + (y1 - y0).powi(2)).sqrt();
        let n = (len * 2.0).ceil().max(1.0) as usize;
        let h = (width / 2.0).max(0.5);
        for k in 0..=n {
            let s = k as f64 / n as f64;
            if dash > 0.0 && ((s * len) / dash) as i64 % 2 == 1 {
                continue;
            }
            let (x, y) = (x0 + s * (x1 - x0), y0 + s * (y1 - y0));
            for yy in (y - h).round() as i64..=(y + h).round() as i64 {
                for xx in (x - h).round() as i64..=(x + h).round() as i64 {
                    self.put(xx, yy, c);
                }
            }
        }
    }

    /// A filled disk.
    pub fn disk(&mut self, (cx, cy): (f64, f64), r: f64, c: Rgb) {
        let r2 = r * r;
        for y in (cy - r).floor() as i64..=(cy + r).ceil() as i64 {
            for x in (cx - r).floor() as i64..=(cx + r).ceil() as i64 {
                let (dx, dy) = (x as f64 + 0.5 - cx, y as f64 + 0.5 - cy);
                if dx * dx + dy * dy <= r2 {
                    self.put(x, y, c);
                }
            }
        }
    }

    /// Text with its top-left corner at (x, y), glyphs scaled by `scale`; returns its width.
    pub fn text(&mut self, x: i64, y: i64, s: &str, scale: i64, c: Rgb) -> i64 {
        let mut pen = x;
        for ch in s.chars() {
            if let Some((_, rows)) = FONT.iter().find(|(g, _)| *g == ch) {
                for (ry, bits) in rows.iter().enumerate() {
                    for rx in 0..5 {
                        if bits & (0x10 >> rx) != 0 {
                            for sy in 0..scale {
                                for sx in 0..scale {
                                    self.put(pen + rx * scale + sx, y + ry as i64 * scale + sy, c);
                                }
                            }
                        }
                    }
                }
            }
            pen += 6 * scale;
        }
        pen - x
    }

    /// Width of `s` in pixels at `scale`.
    pub fn text_width(s: &str, scale: i64) -> i64 {
        6 * scale * s.chars().count() as i64
    }

    /// Writes the canvas as a PNG (through a temporary name).
    pub fn save(&self, path: &Path) -> Result<()> {
        let io = |what: &str| {
            let (path, what) = (path.to_path_buf(), what.to_owned());
            move |e: std::io::Error| Error::Io { path, what, source: e }
        };
        let mut bytes = Vec::new();
        {
            let mut enc = png::Encoder::new(&mut bytes, self.width as u32, self.height as u32);
            enc.set_color(png::ColorType::Rgb);
            enc.set_depth(png::BitDepth::Eight);
            let mut w = enc.write_header().map_err(|e| io("encoding PNG")(std::io::Error::other(e)))?;
            w.write_image_data(&self.rgb).map_err(|e| io("encoding PNG")(std::io::Error::other(e)))?;
        }
        crate::output::write_atomic(path, &bytes)
    }
}

/// A "nice" tick step for a range of `span` with about `n` ticks.
fn tick_step(span: f64, n: f64) -> f64 {
    let raw = span / n;
    let mag = 10f64.powf(raw.log10().floor());
    let f = raw / mag;
    mag * if f < 1.5 {
        1.0
    } else if f < 3.5 {
        2.0
    } else if f < 7.5 {
        5.0
    } else {
        10.0
    }
}

fn label(v: f64, step: f64) -> String {
    if v == 0.0 {
        return "0".into();
    }
    let digits = (-step.log10().floor()).max(0.0) as usize;
    if v.abs() >= 1e-3 && v.abs() < 1e4 { format!("{v:.digits$}") } else { format!("{v:.1e}") }
}

/// One curve of a line plot.
#[derive(Debug, Clone)]
pub struct Series<'a> {
    /// Legend text.
    pub name: String,
    /// x values.
    pub x: &'a [f64],
    /// y values.
    pub y: Vec<f64>,
    /// Colour.
    pub colour: Rgb,
    /// Dashed (the analytic solution).
    pub dashed: bool,
}

/// A line plot with axes, ticks, labels, a title and a legend.
pub fn line_plot(title: &str, x_label: &str, y_label: &str, series: &[Series<'_>]) -> Canvas {
    let (w, h) = (960usize, 600usize);
    let mut cv = Canvas::new(w, h);
    let (left, right, top, bottom) = (110.0, 30.0, 50.0, 70.0);
    let finite = |v: &f64| v.is_finite();
    let xs = series.iter().flat_map(|s| s.x.iter()).copied().filter(finite);
    let ys = series.iter().flat_map(|s| s.y.iter()).copied().filter(finite);
    let (mut x0, mut x1) = xs.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| (a.min(v), b.max(v)));
    let (mut y0, mut y1) = ys.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| (a.min(v), b.max(v)));
    if x0.partial_cmp(&x1) != Some(std::cmp::Ordering::Less) {
        (x0, x1) = (0.0, 1.0);
    }
    if y0.partial_cmp(&y1) != Some(std::cmp::Ordering::Less) {
        (y0, y1) = (y0.min(0.0) - 1.0, y1.max(0.0) + 1.0);
    }
    let pad = 0.05 * (y1 - y0);
    (y0, y1) = (y0 - pad, y1 + pad);
    let (pw, ph) = (w as f64 - left - right, h as f64 - top - bottom);
    let px = |x: f64| left + (x - x0) / (x1 - x0) * pw;
    let py = |y: f64| top + (y1 - y) / (y1 - y0) * ph;
    let grey = [200, 200, 200];
    let black = [0, 0, 0];
    for (step, lo, hi, horizontal) in
        [(tick_step(x1 - x0, 8.0), x0, x1, false), (tick_step(y1 - y0, 6.0), y0, y1, true)]
    {
        let mut v = (lo / step).ceil() * step;
        while v <= hi + 1e-9 * step {
            let text = label(v, step);
            if horizontal {
                cv.line((left, py(v)), (left + pw, py(v)), 1.0, 0.0, grey);
                let tw = Canvas::text_width(&text, 2);
                cv.text(left as i64 - tw - 8, py(v) as i64 - 7, &text, 2, black);
            } else {
                cv.line((px(v), top), (px(v), top + ph), 1.0, 0.0, grey);
                let tw = Canvas::text_width(&text, 2);
                cv.text(px(v) as i64 - tw / 2, (top + ph) as i64 + 10, &text, 2, black);
            }
            v += step;
        }
    }
    cv.line((left, top), (left, top + ph), 2.0, 0.0, black);
    cv.line((left, top + ph), (left + pw, top + ph), 2.0, 0.0, black);
    for s in series {
        let pts: Vec<(f64, f64)> =
            s.x.iter()
                .zip(&s.y)
                .filter(|(x, y)| x.is_finite() && y.is_finite())
                .map(|(&x, &y)| (px(x), py(y)))
                .collect();
        for p in pts.windows(2) {
            cv.line(p[0], p[1], 2.0, if s.dashed { 8.0 } else { 0.0 }, s.colour);
        }
    }
    let tw = Canvas::text_width(title, 3);
    cv.text((w as i64 - tw) / 2, 12, title, 3, black);
    let tw = Canvas::text_width(x_label, 2);
    cv.text(left as i64 + (pw as i64 - tw) / 2, h as i64 - 30, x_label, 2, black);
    cv.text(10, 20, y_label, 2, black);
    // Legend, bottom right inside the plot.
    let mut ly = (top + ph) as i64 - 12 - 22 * series.len() as i64;
    let lx = (left + pw) as i64
        - 20
        - series.iter().map(|s| Canvas::text_width(&s.name, 2)).max().unwrap_or(0)
        - 50;
    for s in series {
        cv.line(
            (lx as f64, ly as f64 + 7.0),
            (lx as f64 + 36.0, ly as f64 + 7.0),
            3.0,
            if s.dashed { 8.0 } else { 0.0 },
            s.colour,
        );
        cv.text(lx + 44, ly, &s.name, 2, black);
        ly += 22;
    }
    cv
}

/// A perceptually ordered colour map (dark blue -> teal -> yellow) for t in [0, 1].
pub fn colour_map(t: f64) -> Rgb {
    const STOPS: [[f64; 3]; 5] = [
        [68.0, 1.0, 84.0],
        [59.0, 82.0, 139.0],
        [33.0, 145.0, 140.0],
        [94.0, 201.0, 98.0],
        [253.0, 231.0, 37.0],
    ];
    let t = if t.is_finite() { t.clamp(0.0, 1.0) } else { 0.0 } * 4.0;
    let k = (t.floor() as usize).min(3);
    let f = t - k as f64;
    let c = |i: usize| (STOPS[k][i] + f * (STOPS[k + 1][i] - STOPS[k][i])).round() as u8;
    [c(0), c(1), c(2)]
}

/// Particles as disks coloured by `value` scaled to [0, vmax], with a colour bar.
pub fn particle_picture(
    title: &str,
    centre: &[[f64; 2]],
    radius: &[f64],
    value: &[f64],
    vmax: f64,
    unit: &str,
) -> Canvas {
    let (w, h) = (800usize, 860usize);
    let mut cv = Canvas::new(w, h);
    let black = [0, 0, 0];
    let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
    for (c, &r) in centre.iter().zip(radius) {
        for k in 0..2 {
            lo[k] = lo[k].min(c[k] - r);
            hi[k] = hi[k].max(c[k] + r);
        }
    }
    let size = 720.0;
    let scale = size / (hi[0] - lo[0]).max(hi[1] - lo[1]).max(1e-300);
    let (ox, oy) = (40.0, 60.0);
    for ((c, &r), &v) in centre.iter().zip(radius).zip(value) {
        let p = (ox + (c[0] - lo[0]) * scale, oy + (hi[1] - c[1]) * scale);
        cv.disk(p, (r * scale).max(1.0), colour_map(v / vmax));
    }
    let tw = Canvas::text_width(title, 3);
    cv.text((w as i64 - tw) / 2, 14, title, 3, black);
    // Colour bar along the bottom.
    let (bx, by, bw) = (100.0, 800.0, 600.0);
    for i in 0..bw as usize {
        let c = colour_map(i as f64 / bw);
        cv.line((bx + i as f64, by), (bx + i as f64, by + 16.0), 1.0, 0.0, c);
    }
    cv.text(bx as i64 - 20, by as i64 + 22, "0", 2, black);
    let top = format!("{} {unit}", label(vmax, vmax / 10.0));
    cv.text((bx + bw) as i64 - Canvas::text_width(&top, 2) / 2, by as i64 + 22, &top, 2, black);
    cv
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_glyph_has_five_columns_and_is_unique() {
        for (i, (c, rows)) in FONT.iter().enumerate() {
            assert!(rows.iter().all(|&r| r < 32), "{c}");
            assert!(FONT[..i].iter().all(|(d, _)| d != c), "{c} twice");
        }
    }

    #[test]
    fn a_plot_is_a_valid_png_with_the_curves_drawn() {
        let x: Vec<f64> = (0..50).map(|i| i as f64 * 0.01).collect();
        let s = vec![Series {
            name: "A.ur".into(),
            x: &x,
            y: x.iter().map(|t| t.sin()).collect(),
            colour: PALETTE[0],
            dashed: false,
        }];
        let cv = line_plot("test", "t [s]", "u [m]", &s);
        let blue = cv.rgb.chunks_exact(3).filter(|p| p == &PALETTE[0]).count();
        assert!(blue > 500, "{blue} pixels of the curve");
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("p.png");
        cv.save(&path).unwrap();
        let bytes = std::fs::read(&path).unwrap();
        assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n");
        let decoder = png::Decoder::new(std::io::Cursor::new(bytes));
        let reader = decoder.read_info().unwrap();
        assert_eq!((reader.info().width, reader.info().height), (960, 600));
    }
}
