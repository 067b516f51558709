//! PNG pictures drawn with `plotters`: probe histories against the analytic solution (DESIGN §7
//! `plots/*.png`) and particle pictures coloured by a field (velocity, damage; paper Figs. 14,
//! 16, 17). Text uses DejaVu Sans embedded in the binary (`assets/fonts`, Bitstream Vera
//! licence beside it), so no system fonts are needed and the pixels are the same everywhere.
//! For publication figures from `results.h5`, see `examples/python/plot_results.py`.

mod line;
mod particles;
pub mod ticks;

pub use line::{Series, line_plot};
pub use particles::{BondState, ColourScale, colour_map, crack_picture, particle_picture};
pub use ticks::{Axis, Quantity};

use crate::{Error, Result};
use std::path::Path;

/// A colour.
pub type Rgb = [u8; 3];

/// Line colours of the plots, in order (colour-blind safe, as matplotlib's `tab10`).
pub const PALETTE: [Rgb; 6] =
    [[31, 119, 180], [214, 39, 40], [44, 160, 44], [148, 103, 189], [255, 127, 14], [23, 190, 207]];

/// The font family every picture uses; registered once from the embedded file.
const FAMILY: &str = "sans-serif";

static FONT: &[u8] = include_bytes!("../../assets/fonts/DejaVuSans.ttf");

/// Registers the embedded font with plotters (idempotent).
fn register_font() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        // The file is a valid TrueType font (tested); a failure would only lose the text.
        let _ = plotters::style::register_font(FAMILY, plotters::style::FontStyle::Normal, FONT);
    });
}

/// An RGB image, rows top to bottom, three bytes per pixel.
#[derive(Debug, Clone)]
pub struct Picture {
    /// Width, px.
    pub width: u32,
    /// Height, px.
    pub height: u32,
    /// `3 * width * height` bytes.
    pub rgb: Vec<u8>,
}

impl Picture {
    /// Draws on a white picture of `width x height` px with `draw`, which gets the plotters
    /// drawing area.
    pub(crate) fn draw(
        width: u32,
        height: u32,
        what: &str,
        draw: impl FnOnce(&Area<'_>) -> std::result::Result<(), Box<dyn std::error::Error>>,
    ) -> Result<Self> {
        use plotters::prelude::*;
        register_font();
        let mut rgb = vec![255u8; 3 * width as usize * height as usize];
        {
            let root = BitMapBackend::with_buffer(&mut rgb, (width, height)).into_drawing_area();
            draw(&root)
                .and_then(|()| Ok(root.present()?))
                .map_err(|e| Error::Plot { what: what.to_owned(), problem: e.to_string() })?;
        }
        Ok(Self { width, height, rgb })
    }

    /// Writes the picture as a PNG, through a temporary name.
    pub fn save(&self, path: &Path) -> Result<()> {
        let encode = |e: png::EncodingError| Error::Io {
            path: path.to_path_buf(),
            what: "encoding PNG".into(),
            source: std::io::Error::other(e),
        };
        let mut bytes = Vec::new();
        {
            let mut enc = png::Encoder::new(&mut bytes, self.width, self.height);
            enc.set_color(png::ColorType::Rgb);
            enc.set_depth(png::BitDepth::Eight);
            let mut w = enc.write_header().map_err(encode)?;
            w.write_image_data(&self.rgb).map_err(encode)?;
        }
        crate::output::write_atomic(path, &bytes)
    }

    /// The colour of pixel (x, y).
    pub fn pixel(&self, x: u32, y: u32) -> Rgb {
        let k = 3 * (y as usize * self.width as usize + x as usize);
        [self.rgb[k], self.rgb[k + 1], self.rgb[k + 2]]
    }
}

/// The drawing area of a picture.
pub(crate) type Area<'a> =
    plotters::drawing::DrawingArea<plotters::backend::BitMapBackend<'a>, plotters::coord::Shift>;

/// A plotters coordinate over `[lo, hi]` whose ticks are exactly the given ones (plotters'
/// own key points are not whole multiples of the step, hence ticks like -1.4e-17).
pub(crate) struct Ticked {
    inner: plotters::coord::types::RangedCoordf64,
    ticks: Vec<f64>,
}

impl Ticked {
    /// `[lo, hi]` with the ticks of `axis`.
    pub(crate) fn new(lo: f64, hi: f64, axis: &Axis) -> Self {
        Self { inner: (lo..hi).into(), ticks: axis.ticks.clone() }
    }

    /// `[lo, hi]` without ticks.
    pub(crate) fn bare(lo: f64, hi: f64) -> Self {
        Self { inner: (lo..hi).into(), ticks: vec![] }
    }
}

impl plotters::coord::ranged1d::Ranged for Ticked {
    type FormatOption = plotters::coord::ranged1d::DefaultFormatting;
    type ValueType = f64;

    fn map(&self, value: &f64, limit: (i32, i32)) -> i32 {
        self.inner.map(value, limit)
    }

    fn key_points<Hint: plotters::coord::ranged1d::KeyPointHint>(&self, hint: Hint) -> Vec<f64> {
        // Bold points only: the mesh has no minor lines.
        if hint.weight().allow_light_points() { vec![] } else { self.ticks.clone() }
    }

    fn range(&self) -> std::ops::Range<f64> {
        self.inner.range()
    }
}

/// A plotters colour.
fn rgb(c: Rgb) -> plotters::style::RGBColor {
    plotters::style::RGBColor(c[0], c[1], c[2])
}

/// The text style at `size` px.
fn font(size: u32) -> plotters::style::TextStyle<'static> {
    plotters::style::IntoFont::into_font((FAMILY, size)).color(&plotters::style::BLACK)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_embedded_font_is_valid_and_draws_text() {
        assert!(
            plotters::style::register_font("test-family", plotters::style::FontStyle::Normal, FONT).is_ok()
        );
        let pic = Picture::draw(200, 60, "text", |root| {
            root.draw_text("0.012 µm", &font(24), (10, 10))?;
            Ok(())
        })
        .unwrap();
        let inked = pic.rgb.chunks_exact(3).filter(|p| p[0] < 128).count();
        assert!(inked > 200, "{inked} dark pixels of text");
    }

    #[test]
    fn a_picture_saves_as_a_valid_png_of_its_size() {
        let pic = Picture::draw(64, 32, "blank", |_| Ok(())).unwrap();
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("p.png");
        pic.save(&path).unwrap();
        let bytes = std::fs::read(&path).unwrap();
        let reader = png::Decoder::new(std::io::Cursor::new(bytes)).read_info().unwrap();
        assert_eq!((reader.info().width, reader.info().height), (64, 32));
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1, "no temporary file left");
    }
}
