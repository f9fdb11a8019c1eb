//! Text: the embedded font, its metrics, and text placed glyph by glyph on bitmaps.

use std::sync::OnceLock;

use super::model::*;
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::register_font;
use plotters::style::text_anchor::{HPos, Pos, VPos};

pub(super) const FONT_BYTES: &[u8] = include_bytes!("../../assets/DejaVuSans.ttf");
pub(super) const FONT: &str = "sans-serif";

/// plotters (without fontconfig) knows no fonts at all; every text measurement fails until
/// one is registered, so each entry point calls this first.
pub(super) fn ensure_font() -> Result<(), ChartError> {
    static REGISTERED: OnceLock<bool> = OnceLock::new();
    let ok = *REGISTERED.get_or_init(|| register_font(FONT, FontStyle::Normal, FONT_BYTES).is_ok());
    if ok {
        Ok(())
    } else {
        Err(ChartError::Font)
    }
}

/// The SVG backend would turn a blitted bitmap into one `<rect>` per pixel, so field rasters
/// are drawn natively only on bitmaps; SVG gets a placeholder that is later swapped for an
/// embedded PNG `<image>`.
#[derive(Clone, Copy, PartialEq, Eq)]
pub(super) enum Target {
    Bitmap,
    Svg,
}

//
// plotters 0.3.7's ab_glyph renderer places every glyph's ink box at the pen position,
// dropping the glyph's left side bearing, so narrow glyphs get lopsided gaps ("0. 49",
// "s weep"). plotters does not export the backend types needed to wrap a backend, so on
// bitmaps all text (including tick labels, which plotters' mesh is told to leave blank) is
// drawn one glyph at a time at positions computed from the embedded font's metrics. SVG text
// is emitted whole: viewers lay it out themselves.

/// Horizontal metrics of the embedded font, read through `ab_glyph` (the crate plotters
/// draws with, so the metrics are the renderer's own).
pub(super) struct FontMetrics {
    pub(super) font: ab_glyph::FontRef<'static>,
    /// ascent - descent in font units: ab_glyph's pixel size is this height.
    pub(super) height: f64,
    pub(super) units_per_em: f64,
}

/// Where one glyph goes, relative to the text origin, in pixels.
pub(super) struct GlyphPos {
    /// Pen position along the baseline.
    pub(super) pen: f64,
    /// Offset of the ink box from the pen (the left side bearing plotters drops).
    pub(super) dx: i32,
    /// Baseline correction: plotters truncates each glyph's vertical offset towards zero,
    /// which lifts short glyphs such as "." by a pixel or two relative to digits.
    pub(super) dy: i32,
}

impl FontMetrics {
    pub(super) fn get() -> Option<&'static FontMetrics> {
        static M: OnceLock<Option<FontMetrics>> = OnceLock::new();
        M.get_or_init(|| FontMetrics::parse(FONT_BYTES)).as_ref()
    }

    pub(super) fn parse(d: &'static [u8]) -> Option<FontMetrics> {
        use ab_glyph::Font;
        let font = ab_glyph::FontRef::try_from_slice(d).ok()?;
        let height = f64::from(font.ascent_unscaled() - font.descent_unscaled());
        let units_per_em = f64::from(font.units_per_em()?);
        (height > 0.0).then_some(FontMetrics {
            font,
            height,
            units_per_em,
        })
    }

    /// The total advance of `text` in pixels at font size `size` (what [`Self::layout`]
    /// returns beside the placements, without building each glyph's outline).
    pub(super) fn advance(&self, text: &str, size: f64) -> f64 {
        use ab_glyph::Font;
        let scale = size / self.height;
        text.chars()
            .map(|c| f64::from(self.font.h_advance_unscaled(self.font.glyph_id(c))) * scale)
            .sum()
    }

    /// Glyph placements and the total advance in pixels at font size `size`.
    pub(super) fn layout(&self, text: &str, size: f64) -> Option<(Vec<GlyphPos>, f64)> {
        use ab_glyph::Font;
        let scale = size / self.height;
        let mut pen = 0.0;
        let mut out = Vec::with_capacity(text.len());
        for c in text.chars() {
            let g = self.font.glyph_id(c);
            let adv = f64::from(self.font.h_advance_unscaled(g));
            let lsb = f64::from(self.font.h_side_bearing_unscaled(g));
            let (dx, dy) = match self.font.outline(g) {
                Some(o) => {
                    // Mirrors ab_glyph's px_bounds and plotters' vertical offset.
                    // ab_glyph's unscaled bounds are y-down: `min.y` is the top, yMax.
                    let (x_min, y_max) = (f64::from(o.bounds.min.x), f64::from(o.bounds.min.y));
                    let min_y = (-y_max * scale).floor();
                    let plotters = ((size as f32) / 2.0 + min_y as f32) as i32;
                    let ideal = (size / 2.0).round() as i32 + min_y as i32;
                    ((x_min * scale).floor() as i32, ideal - plotters)
                }
                None => ((lsb * scale).floor() as i32, 0),
            };
            out.push(GlyphPos { pen, dx, dy });
            pen += adv * scale;
        }
        Some((out, pen))
    }
}

/// How a piece of text is placed: size, colour, anchor, and whether it reads bottom-to-top.
#[derive(Clone, Copy)]
pub(super) struct Txt {
    pub(super) size: f64,
    pub(super) color: RGBColor,
    pub(super) h: HPos,
    pub(super) v: VPos,
    pub(super) vertical: bool,
}

impl Txt {
    pub(super) fn new(size: f64, h: HPos, v: VPos) -> Self {
        Self {
            size,
            color: BLACK,
            h,
            v,
            vertical: false,
        }
    }
    pub(super) fn color(self, color: RGBColor) -> Self {
        Self { color, ..self }
    }
    pub(super) fn vertical(self) -> Self {
        Self {
            vertical: true,
            ..self
        }
    }
    pub(super) fn style(&self, h: HPos) -> TextStyle<'_> {
        let st = TextStyle::from((FONT, self.size).into_font())
            .color(&self.color)
            .pos(Pos::new(h, self.v));
        if self.vertical {
            st.transform(FontTransform::Rotate270)
        } else {
            st
        }
    }
}

/// Width of `text` in pixels; layout only needs to be approximately right if the font
/// tables are unreadable.
pub(super) fn text_width(text: &str, size: f64) -> u32 {
    match FontMetrics::get() {
        Some(m) => m.advance(text, size).round() as u32,
        None => (text.chars().count() as f64 * size * 0.55) as u32,
    }
}

/// The largest font size up to `size` at which `text` fits in `width` pixels with a
/// small margin each side (not below 9 px: a title that long should be shortened).
pub(super) fn fitted_size(text: &str, size: f64, width: u32) -> f64 {
    let room = 0.94 * width as f64;
    let natural = text_width(text, size) as f64;
    if natural <= room || natural == 0.0 {
        size
    } else {
        (size * room / natural).max(9.0)
    }
}

/// Draws `text` anchored at `pos` (coordinates of `area`).
pub(super) fn put_text<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    target: Target,
    text: &str,
    pos: (i32, i32),
    t: Txt,
) -> Result<(), ChartError> {
    if text.is_empty() {
        return Ok(());
    }
    let metrics = FontMetrics::get();
    let layout = metrics.and_then(|m| m.layout(text, t.size));
    let (glyphs, width) = match (target, layout) {
        (Target::Bitmap, Some(l)) => l,
        _ => {
            // plotters writes font-size = size / 1.24 into SVG, while ab_glyph treats the
            // size as ascent - descent; match the SVG em to the bitmap's so that boxes sized
            // from our metrics fit the text in both.
            let svg = match metrics {
                Some(m) => Txt {
                    size: t.size * m.units_per_em / m.height * 1.24,
                    ..t
                },
                None => t,
            };
            return area
                .draw(&Text::new(text, pos, svg.style(t.h)))
                .map_err(draw_err);
        }
    };
    let lead = match t.h {
        HPos::Left => 0,
        HPos::Center => (width / 2.0).round() as i32,
        HPos::Right => width.round() as i32,
    };
    let style = t.style(HPos::Left);
    let mut buf = [0u8; 4];
    for (c, g) in text.chars().zip(glyphs) {
        if c.is_whitespace() {
            continue;
        }
        let along = g.pen.round() as i32 + g.dx - lead;
        // Rotate270 maps the glyph's downward axis to +x.
        let at = if t.vertical {
            (pos.0 + g.dy, pos.1 - along)
        } else {
            (pos.0 + along, pos.1 + g.dy)
        };
        area.draw(&Text::new(&*c.encode_utf8(&mut buf), at, style.clone()))
            .map_err(draw_err)?;
    }
    Ok(())
}
