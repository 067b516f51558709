//! Line plots of probe histories: numerical curves solid, analytic curves dashed and drawn on
//! top, the legend in its own panel beside the axes so that it never covers a curve.

use super::{Area, Axis, Picture, Quantity, Rgb, Ticked, font, rgb};
use crate::Result;
use plotters::prelude::*;

/// One curve of a line plot.
#[derive(Debug, Clone)]
pub struct Series<'a> {
    /// Legend text.
    pub name: String,
    /// x values.
    pub x: &'a [f64],
    /// y values (non-finite points are left out).
    pub y: Vec<f64>,
    /// Colour.
    pub colour: Rgb,
    /// Dashed and drawn above the solid curves (the analytic solution).
    pub dashed: bool,
}

/// Picture size, px.
const SIZE: (u32, u32) = (1100, 620);
/// Dash length and gap, px.
const DASH: (u32, u32) = (10, 6);

/// A line plot of `series` with a title, axis titles with units, ticks and a legend.
pub fn line_plot(title: &str, x: Quantity<'_>, y: Quantity<'_>, series: &[Series<'_>]) -> Result<Picture> {
    let finite = |v: &f64| v.is_finite();
    let range = |vals: &mut dyn Iterator<Item = f64>| {
        vals.filter(finite).fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| (a.min(v), b.max(v)))
    };
    let (x0, x1) = range(&mut series.iter().flat_map(|s| s.x.iter().copied()));
    let (mut y0, mut y1) = range(&mut series.iter().flat_map(|s| s.y.iter().copied()));
    let (x0, x1) = if x0 < x1 { (x0, x1) } else { (0.0, 1.0) };
    if y0 >= y1 || !y0.is_finite() {
        (y0, y1) = (y0.min(0.0) - 1.0, y1.max(0.0) + 1.0);
        if !y0.is_finite() || !y1.is_finite() {
            (y0, y1) = (-1.0, 1.0);
        }
    }
    let pad = 0.05 * (y1 - y0);
    let (y0, y1) = (y0 - pad, y1 + pad);
    let (xa, ya) = (Axis::new(x0, x1, 8.0), Axis::new(y0, y1, 6.0));

    Picture::draw(SIZE.0, SIZE.1, title, |root| {
        let body = root.titled(title, font(24))?;
        let legend_w = legend_width(series);
        let (plot, legend) = body.split_horizontally(SIZE.0 - legend_w);
        let mut chart = ChartBuilder::on(&plot)
            .margin(12)
            .margin_right(36)
            .x_label_area_size(56)
            .y_label_area_size(84)
            .build_cartesian_2d(Ticked::new(x0, x1, &xa), Ticked::new(y0, y1, &ya))?;
        chart
            .configure_mesh()
            .x_desc(xa.title(x))
            .y_desc(ya.title(y))
            .x_label_formatter(&|v| xa.label(*v))
            .y_label_formatter(&|v| ya.label(*v))
            .label_style(font(16))
            .axis_desc_style(font(18))
            .bold_line_style(RGBColor(225, 225, 225))
            .draw()?;
        let points = |s: &Series<'_>| -> Vec<(f64, f64)> {
            s.x.iter()
                .zip(&s.y)
                .filter(|(a, b)| a.is_finite() && b.is_finite())
                .map(|(&a, &b)| (a, b))
                .collect()
        };
        // Solid first, dashed after: the analytic curve stays visible where the two agree.
        for s in series.iter().filter(|s| !s.dashed) {
            chart.draw_series(LineSeries::new(points(s), rgb(s.colour).stroke_width(2)))?;
        }
        for s in series.iter().filter(|s| s.dashed) {
            let style = rgb(s.colour).stroke_width(2);
            chart.draw_series(DashedLineSeries::new(points(s), DASH.0, DASH.1, style))?;
        }
        draw_legend(&legend, series)
    })
}

/// Width of the legend panel: the longest name plus the line sample and margins.
fn legend_width(series: &[Series<'_>]) -> u32 {
    super::register_font();
    let text = |s: &Series<'_>| font(16).font.box_size(&s.name).map_or(10 * s.name.len() as u32, |b| b.0);
    (series.iter().map(text).max().unwrap_or(0) + 76).clamp(140, SIZE.0 / 3)
}

/// One row per series: a line sample in its style and its name.
fn draw_legend(
    area: &Area<'_>,
    series: &[Series<'_>],
) -> std::result::Result<(), Box<dyn std::error::Error>> {
    for (k, s) in series.iter().enumerate() {
        let y = 30 + 28 * k as i32;
        let style = rgb(s.colour).stroke_width(2);
        if s.dashed {
            for x in [4, 4 + (DASH.0 + DASH.1) as i32, 4 + 2 * (DASH.0 + DASH.1) as i32] {
                area.draw(&PathElement::new(vec![(x, y), ((x + DASH.0 as i32).min(48), y)], style))?;
            }
        } else {
            area.draw(&PathElement::new(vec![(4, y), (48, y)], style))?;
        }
        area.draw_text(&s.name, &font(16), (58, y - 9))?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn curves_are_drawn_and_the_legend_panel_holds_no_curve() {
        let x: Vec<f64> = (0..200).map(|i| i as f64 * 0.003).collect();
        let colours = [super::super::PALETTE[0], super::super::PALETTE[1]];
        let s = vec![
            Series {
                name: "A.ur".into(),
                x: &x,
                y: x.iter().map(|t| t.sin()).collect(),
                colour: colours[0],
                dashed: false,
            },
            Series {
                name: "A.ur analytic".into(),
                x: &x,
                y: x.iter().map(|t| t.sin()).collect(),
                colour: colours[1],
                dashed: true,
            },
        ];
        let pic = line_plot("test", Quantity { name: "t", unit: "s" }, Quantity { name: "u", unit: "m" }, &s)
            .unwrap();
        assert_eq!((pic.width, pic.height), SIZE);
        let count = |c: Rgb, xs: std::ops::Range<u32>| {
            xs.flat_map(|x| (0..pic.height).map(move |y| (x, y)))
                .filter(|&(x, y)| pic.pixel(x, y) == c)
                .count()
        };
        // The solid curve and the dashes on top of it are both visible.
        let plot_end = SIZE.0 - legend_width(&s);
        assert!(count(colours[0], 0..plot_end) > 300);
        assert!(count(colours[1], 0..plot_end) > 300);
        // Beside the axes only the legend's samples: two rows of at most 45 px, 2-3 px thick.
        let legend = |c| count(c, plot_end..SIZE.0);
        assert!(legend(colours[0]) > 40 && legend(colours[0]) < 200, "{}", legend(colours[0]));
        assert!(legend(colours[1]) > 20 && legend(colours[1]) < 200, "{}", legend(colours[1]));
    }

    #[test]
    fn empty_and_non_finite_data_still_give_a_picture() {
        let x = [0.0, 1.0, f64::NAN];
        let s =
            [Series { name: "nan".into(), x: &x, y: vec![f64::NAN; 3], colour: [0, 0, 0], dashed: false }];
        let q = Quantity { name: "u", unit: "m" };
        assert!(line_plot("nan", q, q, &s).is_ok());
        assert!(line_plot("none", q, q, &[]).is_ok());
    }
}
