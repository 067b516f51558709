//! Particle pictures: disks to scale on equal x and y axes in metres, coloured by a field on a
//! colour scale fixed for a whole series of frames, with a colour bar that has ticks and a title.

use super::{Area, Axis, Picture, Quantity, Rgb, Ticked, font, rgb};
use crate::Result;
use plotters::prelude::*;

/// Picture size, px, and the height of the colour-bar panel below the particles.
const SIZE: (u32, u32) = (860, 960);
const BAR_PANEL: u32 = 120;
/// Chart margins and label areas, px.
const MARGIN: u32 = 16;
const Y_LABELS: u32 = 80;
const X_LABELS: u32 = 56;
/// Vertices of the polygon that draws a disk.
const DISK_VERTICES: usize = 28;

/// A perceptually ordered colour map (viridis: dark blue -> teal -> yellow) for t in [0, 1].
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

/// The colour scale of a series of pictures: `[0, max]` of a quantity; values above `max` get
/// the top colour and the bar says so.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ColourScale<'a> {
    /// Value of the top colour (> 0).
    pub max: f64,
    /// What is coloured, for the bar's title.
    pub quantity: Quantity<'a>,
    /// Whether some values lie above `max`.
    pub clipped: bool,
}

impl<'a> ColourScale<'a> {
    /// A scale `[0, max]` with nothing clipped.
    pub fn fixed(max: f64, quantity: Quantity<'a>) -> Self {
        Self { max, quantity, clipped: false }
    }

    /// One scale for all `values` (every frame together): the `quantile` (in (0, 1]) of the
    /// values, rounded up to a 1-2-5 tick, so that a few fast fragments do not turn the rest
    /// of every picture dark.
    pub fn covering(values: impl IntoIterator<Item = f64>, quantile: f64, quantity: Quantity<'a>) -> Self {
        let mut v: Vec<f64> = values.into_iter().filter(|x| x.is_finite()).collect();
        if v.is_empty() {
            return Self::fixed(1.0, quantity);
        }
        v.sort_by(f64::total_cmp);
        let largest = v[v.len() - 1];
        let k = ((quantile.clamp(0.0, 1.0) * v.len() as f64).ceil() as usize).clamp(1, v.len()) - 1;
        let at = v[k];
        if at.partial_cmp(&0.0) != Some(std::cmp::Ordering::Greater) {
            return Self::fixed(if largest > 0.0 { largest } else { 1.0 }, quantity);
        }
        let step = super::ticks::nice_step(at, 5.0);
        let max = (at / step - 1e-9).ceil() * step;
        Self { max, quantity, clipped: largest > max }
    }

    /// The colour of a value.
    pub fn colour(&self, v: f64) -> Rgb {
        colour_map(v / self.max)
    }
}

/// The chart of a particle picture: equal-aspect axes in metres.
type Chart<'a, 'b> = ChartContext<'a, BitMapBackend<'b>, Cartesian2d<Ticked, Ticked>>;

/// The bounding box of the disks.
fn extent(centre: &[[f64; 2]], radius: &[f64]) -> ([f64; 2], [f64; 2]) {
    let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
    for (c, &r) in centre.iter().zip(radius) {
        for k in 0..2 {
            lo[k] = lo[k].min(c[k] - r);
            hi[k] = hi[k].max(c[k] + r);
        }
    }
    if lo[0] < hi[0] && lo[1] < hi[1] { (lo, hi) } else { ([0.0; 2], [1.0; 2]) }
}

/// A picture of the box `[lo, hi]` on equal-aspect axes in metres: `body` draws on the chart,
/// `panel` in the strip below it (colour bar or legend).
fn picture_of_region(
    title: &str,
    (lo, hi): ([f64; 2], [f64; 2]),
    body: impl FnOnce(&mut Chart<'_, '_>) -> std::result::Result<(), Box<dyn std::error::Error>>,
    panel: impl FnOnce(&Area<'_>) -> std::result::Result<(), Box<dyn std::error::Error>>,
) -> Result<Picture> {
    Picture::draw(SIZE.0, SIZE.1, title, |root| {
        let area = root.titled(title, font(24))?;
        let (w, h) = area.dim_in_pixel();
        let (top, bottom) = area.split_vertically(h - BAR_PANEL);
        let (x, y) = equal_aspect(lo, hi, (w - 2 * MARGIN - Y_LABELS, h - BAR_PANEL - 2 * MARGIN - X_LABELS));
        let (xa, ya) = (Axis::new(x.0, x.1, 6.0), Axis::new(y.0, y.1, 6.0));
        let mut chart = ChartBuilder::on(&top)
            .margin(MARGIN)
            .x_label_area_size(X_LABELS)
            .y_label_area_size(Y_LABELS)
            .build_cartesian_2d(Ticked::new(x.0, x.1, &xa), Ticked::new(y.0, y.1, &ya))?;
        chart
            .configure_mesh()
            .disable_mesh()
            .x_desc(xa.title(Quantity { name: "x", unit: "m" }))
            .y_desc(ya.title(Quantity { name: "y", unit: "m" }))
            .x_label_formatter(&|v| xa.label(*v))
            .y_label_formatter(&|v| ya.label(*v))
            .label_style(font(16))
            .axis_desc_style(font(18))
            .draw()?;
        body(&mut chart)?;
        panel(&bottom)
    })
}

/// A disk as a polygon.
fn disk(c: [f64; 2], r: f64) -> Vec<(f64, f64)> {
    (0..DISK_VERTICES)
        .map(|i| {
            let a = std::f64::consts::TAU * i as f64 / DISK_VERTICES as f64;
            (c[0] + r * a.cos(), c[1] + r * a.sin())
        })
        .collect()
}

/// Particles (centres, radii, one value each) as disks coloured on `scale`, with axes in
/// metres and a colour bar.
pub fn particle_picture(
    title: &str,
    centre: &[[f64; 2]],
    radius: &[f64],
    value: &[f64],
    scale: &ColourScale<'_>,
) -> Result<Picture> {
    picture_of_region(
        title,
        extent(centre, radius),
        |chart| {
            let disks = centre
                .iter()
                .zip(radius)
                .zip(value)
                .map(|((c, &r), &v)| Polygon::new(disk(*c, r), rgb(scale.colour(v)).filled()));
            chart.draw_series(disks)?;
            Ok(())
        },
        |bar| draw_colour_bar(bar, scale),
    )
}

/// What a line of a crack picture is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BondState {
    /// An intact bond.
    Bonded,
    /// A frictional contact (not a bond).
    Frictional,
    /// A broken bond.
    Broken,
}

impl BondState {
    fn colour(self) -> Rgb {
        match self {
            Self::Bonded => [175, 175, 175],
            Self::Frictional => [31, 119, 180],
            Self::Broken => [214, 39, 40],
        }
    }

    fn label(self) -> &'static str {
        match self {
            Self::Bonded => "intact bond",
            Self::Frictional => "frictional contact",
            Self::Broken => "broken bond",
        }
    }
}

/// The crack network: the particles as pale disks, and a line between the centres of each
/// bond or contact coloured by its state (intact grey, frictional blue, broken red on top),
/// with a legend that counts each.
pub fn crack_picture(
    title: &str,
    centre: &[[f64; 2]],
    radius: &[f64],
    lines: &[(usize, usize, BondState)],
) -> Result<Picture> {
    let states = [BondState::Bonded, BondState::Frictional, BondState::Broken];
    let counts = states.map(|s| lines.iter().filter(|l| l.2 == s).count());
    picture_of_region(
        title,
        extent(centre, radius),
        |chart| {
            chart.draw_series(
                centre
                    .iter()
                    .zip(radius)
                    .map(|(c, &r)| Polygon::new(disk(*c, r), rgb([236, 236, 236]).filled())),
            )?;
            for state in states {
                let width = if state == BondState::Broken { 3 } else { 1 };
                let style = rgb(state.colour()).stroke_width(width);
                chart.draw_series(lines.iter().filter(|l| l.2 == state).map(|&(i, j, _)| {
                    PathElement::new(vec![(centre[i][0], centre[i][1]), (centre[j][0], centre[j][1])], style)
                }))?;
            }
            Ok(())
        },
        |panel| {
            let (w, _) = panel.dim_in_pixel();
            let step = (w as i32 - 2 * MARGIN as i32) / 3;
            for (k, (state, n)) in states.iter().zip(counts).enumerate() {
                let x = MARGIN as i32 + k as i32 * step;
                let style = rgb(state.colour()).stroke_width(4);
                panel.draw(&PathElement::new(vec![(x + 8, 48), (x + 48, 48)], style))?;
                panel.draw(&Text::new(format!("{} ({n})", state.label()), (x + 58, 38), font(18)))?;
            }
            Ok(())
        },
    )
}

/// Ranges around `[lo, hi]` whose aspect matches the plot's pixels, so a disk stays round.
fn equal_aspect(lo: [f64; 2], hi: [f64; 2], (pw, ph): (u32, u32)) -> ((f64, f64), (f64, f64)) {
    let (dx, dy) = (hi[0] - lo[0], hi[1] - lo[1]);
    let per_px = (dx / f64::from(pw)).max(dy / f64::from(ph));
    let (cx, cy) = (0.5 * (lo[0] + hi[0]), 0.5 * (lo[1] + hi[1]));
    let (hx, hy) = (0.5 * per_px * f64::from(pw), 0.5 * per_px * f64::from(ph));
    ((cx - hx, cx + hx), (cy - hy, cy + hy))
}

/// The colour bar: the map over `[0, max]` with ticks, and the quantity as its title.
fn draw_colour_bar(
    area: &Area<'_>,
    scale: &ColourScale<'_>,
) -> std::result::Result<(), Box<dyn std::error::Error>> {
    let axis = Axis::new(0.0, scale.max, 5.0);
    let mut chart = ChartBuilder::on(area)
        .margin(MARGIN)
        .margin_top(8)
        .x_label_area_size(X_LABELS)
        .y_label_area_size(Y_LABELS)
        .build_cartesian_2d(Ticked::new(0.0, scale.max, &axis), Ticked::bare(0.0, 1.0))?;
    let mut title = axis.title(scale.quantity);
    if scale.clipped {
        title.push_str(&format!(" (above {} in the top colour)", axis.label(scale.max)));
    }
    chart
        .configure_mesh()
        .disable_mesh()
        .x_desc(title)
        .x_label_formatter(&|v| axis.label(*v))
        .label_style(font(16))
        .axis_desc_style(font(18))
        .draw()?;
    const SLICES: usize = 256;
    let slice = scale.max / SLICES as f64;
    chart.draw_series((0..SLICES).map(|i| {
        let v = i as f64 * slice;
        Rectangle::new(
            [(v, 0.0), (v + slice, 1.0)],
            rgb(colour_map((i as f64 + 0.5) / SLICES as f64)).filled(),
        )
    }))?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_crack_picture_draws_broken_bonds_red_over_intact_grey() {
        let centre = [[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]];
        let radius = [0.5; 3];
        let lines = [(0, 1, BondState::Bonded), (0, 2, BondState::Broken)];
        let pic = crack_picture("t", &centre, &radius, &lines).unwrap();
        let count = |c: Rgb| {
            (0..pic.height)
                .flat_map(|y| (0..pic.width).map(move |x| (x, y)))
                .filter(|&(x, y)| pic.pixel(x, y) == c)
                .count()
        };
        // The broken bond is drawn three pixels wide, the intact one one pixel; both show.
        let (red, grey) = (count(BondState::Broken.colour()), count(BondState::Bonded.colour()));
        assert!(red > 2 * grey / 3 && grey > 50, "red {red}, grey {grey}");
        assert!(count(BondState::Frictional.colour()) > 0, "the legend shows every state");
    }

    #[test]
    fn the_colour_map_runs_from_dark_blue_to_yellow() {
        assert_eq!(colour_map(0.0), [68, 1, 84]);
        assert_eq!(colour_map(1.0), [253, 231, 37]);
        assert_eq!(colour_map(f64::NAN), colour_map(0.0));
        assert_eq!(colour_map(2.0), colour_map(1.0));
    }

    #[test]
    fn one_scale_covers_all_frames_and_says_what_it_clips() {
        let q = Quantity { name: "speed", unit: "m/s" };
        // 999 slow values and one fast fragment: the 99.5 % quantile, rounded up to a tick.
        let values = (0..999).map(|i| 0.3 * i as f64 / 998.0).chain([5.0]);
        let s = ColourScale::covering(values, 0.995, q);
        assert!((s.max - 0.3).abs() < 1e-12, "{}", s.max);
        assert!(s.clipped);
        let all = ColourScale::covering([0.1, 0.43], 1.0, q);
        assert!((all.max - 0.5).abs() < 1e-12 && !all.clipped, "{all:?}");
        assert_eq!(ColourScale::covering([0.0, 0.0], 1.0, q).max, 1.0);
        assert_eq!(ColourScale::covering([], 1.0, q).max, 1.0);
    }

    #[test]
    fn disks_keep_their_colour_and_stay_round() {
        let scale = ColourScale::fixed(1.0, Quantity { name: "v", unit: "m/s" });
        let pic =
            particle_picture("one", &[[0.0, 0.0], [3.0, 0.0]], &[1.0, 1.0], &[1.0, 0.0], &scale).unwrap();
        let yellow = colour_map(1.0);
        let (mut xs, mut ys) = (vec![], vec![]);
        for y in 0..pic.height - BAR_PANEL {
            for x in 0..pic.width {
                if pic.pixel(x, y) == yellow {
                    xs.push(x);
                    ys.push(y);
                }
            }
        }
        let extent = |v: &[u32]| v.iter().max().unwrap() - v.iter().min().unwrap();
        let (w, h) = (extent(&xs), extent(&ys));
        assert!(w > 100 && w.abs_diff(h) <= 2, "disk {w} x {h} px");
        // The colour bar is drawn below, from the bottom colour to the top one.
        let bar = (pic.height - BAR_PANEL..pic.height).flat_map(|y| (0..pic.width).map(move |x| (x, y)));
        let in_bar: Vec<Rgb> = bar.map(|(x, y)| pic.pixel(x, y)).collect();
        assert!(in_bar.contains(&colour_map(0.5 / 256.0)) && in_bar.contains(&colour_map(255.5 / 256.0)));
    }
}
