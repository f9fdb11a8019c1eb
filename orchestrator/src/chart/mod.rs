//! Small chart renderer for study reports.
//!
//! Every figure the orchestrator produces (convergence curves, resonance sweeps, stability
//! maps, vorticity snapshots) goes through this module so that figures look alike, and so
//! that a study with bad numbers (NaN, zeros on a log axis, a single sample) still yields a
//! figure instead of aborting a batch. Each figure is written twice from the same drawing
//! code: a PNG for quick looks and an SVG for papers.
//!
//! The module is a leaf: it depends only on `plotters`, `serde` and `std`.

use std::fmt;
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use plotters::backend::RGBPixel;
use plotters::coord::ranged1d::{DefaultFormatting, KeyPointHint, Ranged};
use plotters::coord::types::RangedCoordf64;
use plotters::coord::Shift;
use plotters::element::{DashedPathElement, DynElement, IntoDynElement};
use plotters::prelude::*;
use plotters::style::register_font;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use serde::{Deserialize, Serialize};

/// How a series is drawn.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub enum Style {
    /// A polyline; non-finite points break the line rather than bridging the gap.
    #[default]
    Line,
    /// Markers only.
    Points,
    /// A polyline with (smaller) markers on the samples.
    LinePoints,
}

/// One curve or point set.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Series {
    /// Legend text; an empty label keeps the series out of the legend.
    pub label: String,
    /// Data points in data coordinates (never log-transformed by the caller).
    pub points: Vec<(f64, f64)>,
    /// How the points are drawn.
    pub style: Style,
}

impl Series {
    /// Shorthand used by report code, which builds many series.
    pub fn new(label: impl Into<String>, points: Vec<(f64, f64)>, style: Style) -> Self {
        Self {
            label: label.into(),
            points,
            style,
        }
    }
}

/// One panel: axes, series, optional vertical marker lines `(x, label)` (e.g. the natural
/// frequency, drawn as a dashed red line) and an optional note printed in a panel corner
/// (e.g. "fitted exponent 0.49"; `\n` starts a new line).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Chart {
    /// Panel caption.
    pub title: String,
    /// X axis description.
    pub x_label: String,
    /// Y axis description.
    pub y_label: String,
    /// Logarithmic x axis; points with x <= 0 are skipped.
    pub log_x: bool,
    /// Logarithmic y axis; points with y <= 0 are skipped.
    pub log_y: bool,
    /// Curves, drawn in order (later ones on top).
    pub series: Vec<Series>,
    /// Vertical marker lines `(x, label)`; their x positions are kept inside the axis range.
    pub vlines: Vec<(f64, String)>,
    /// Text placed in whichever plot corner is least covered by data.
    pub note: Option<String>,
}

/// A figure of panels laid out in `cols` columns (row-major; `cols == 0` means one column).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Figure {
    /// Figure title printed above all panels; empty means no title strip.
    pub title: String,
    /// The panels.
    pub charts: Vec<Chart>,
    /// Number of panel columns.
    pub cols: usize,
}

/// Categorical scatter map (for stability maps): each category gets a distinct
/// marker/colour, plus optional overlay lines (e.g. the stable-dt estimate).
///
/// The axis range follows the categories only, so an overlay spanning a wider range is
/// clipped instead of squashing the map. Categories are always listed in the legend (a map
/// is unreadable without one), even when there is a single category.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct MapChart {
    /// Panel caption.
    pub title: String,
    /// X axis description.
    pub x_label: String,
    /// Y axis description.
    pub y_label: String,
    /// Logarithmic x axis.
    pub log_x: bool,
    /// Logarithmic y axis.
    pub log_y: bool,
    /// `(category name, points)`.
    pub categories: Vec<(String, Vec<(f64, f64)>)>,
    /// Overlay lines, clipped to the categories' range.
    pub lines: Vec<Series>,
}

/// A scalar field heat map on a uniform grid (e.g. vorticity) with overlaid polylines (the
/// structure), a symmetric diverging colour map (blue-white-red) clipped at `clip` (if
/// `None`: the 99th percentile of |value|), and a colour bar.
///
/// `extent` gives the outer edges of the grid cells (like matplotlib's `imshow` extent), so
/// cell `(i, j)` covers `x0 + i*dx .. x0 + (i+1)*dx`. Pixels keep the physical aspect ratio.
/// Non-finite values are shown in grey.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct FieldPlot {
    /// Caption.
    pub title: String,
    /// Number of cells along x.
    pub nx: usize,
    /// Number of cells along y.
    pub ny: usize,
    /// `[x0, x1, y0, y1]`; if not finite and increasing, cell indices are used instead.
    pub extent: [f64; 4],
    /// Row-major values, index `i + nx*j` with `j` the y index (j = 0 at the bottom).
    pub values: Vec<f64>,
    /// Colour scale limit; values beyond ±clip saturate. A non-positive or non-finite limit
    /// is treated like `None`.
    pub clip: Option<f64>,
    /// Polylines in data coordinates drawn on top of the field (black).
    pub overlays: Vec<Vec<(f64, f64)>>,
}

/// Why a figure could not be written.
#[derive(Debug)]
pub enum ChartError {
    /// Creating the output directory or writing a file failed.
    Io {
        /// The file or directory involved.
        path: PathBuf,
        /// The underlying error.
        source: std::io::Error,
    },
    /// The embedded font could not be registered with plotters.
    Font,
    /// plotters reported an error (stringified: its error types are generic over backends).
    Draw(String),
    /// The input cannot be drawn at all (e.g. field values not matching `nx*ny`).
    InvalidInput(String),
    /// plotters panicked; caught so that one bad figure cannot take down a batch run.
    Panic(String),
}

impl fmt::Display for ChartError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            ChartError::Io { path, source } => write!(f, "{}: {}", path.display(), source),
            ChartError::Font => write!(f, "could not register the embedded DejaVuSans font"),
            ChartError::Draw(msg) => write!(f, "drawing failed: {msg}"),
            ChartError::InvalidInput(msg) => write!(f, "invalid chart input: {msg}"),
            ChartError::Panic(msg) => write!(f, "plotting panicked: {msg}"),
        }
    }
}

impl std::error::Error for ChartError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            ChartError::Io { source, .. } => Some(source),
            _ => None,
        }
    }
}

/// Writes `<stem>.png` and `<stem>.svg` (creating parent dirs), returns both paths.
///
/// The extensions are appended, so a stem such as `sweep.dt0.5` keeps its dots.
pub fn render(fig: &Figure, stem: &Path) -> Result<(PathBuf, PathBuf), ChartError> {
    guarded(|| write_both(&FigureJob(fig), stem))
}

/// Writes a categorical map to `<stem>.png` and `<stem>.svg`, returns both paths.
pub fn render_map(chart: &MapChart, stem: &Path) -> Result<(PathBuf, PathBuf), ChartError> {
    guarded(|| write_both(&MapJob(chart), stem))
}

/// Writes a field heat map to `<stem>.png` and `<stem>.svg`, returns both paths.
pub fn render_field(plot: &FieldPlot, stem: &Path) -> Result<(PathBuf, PathBuf), ChartError> {
    guarded(|| {
        check_field(plot)?;
        write_both(&FieldJob(plot), stem)
    })
}

// ---------------------------------------------------------------------------------------------
// Rendering plumbing shared by all figure kinds.

const FONT_BYTES: &[u8] = include_bytes!("../../assets/DejaVuSans.ttf");
const FONT: &str = "sans-serif";

const PANEL_W: u32 = 640;
const PANEL_H: u32 = 420;
const TITLE_H: u32 = 44;
/// Beyond this the RGB buffer alone would be hundreds of MB; a caller asking for it has a bug.
const MAX_PIXELS: u64 = 60_000_000;

/// Colour-blind-friendly-ish tab10 subset; red is left out because it marks vlines.
const PALETTE: [RGBColor; 8] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(188, 189, 34),
    RGBColor(23, 190, 207),
];
const VLINE_COLOR: RGBColor = RGBColor(214, 39, 40);
const GRID_BOLD: RGBColor = RGBColor(210, 210, 210);
const GRID_LIGHT: RGBColor = RGBColor(238, 238, 238);
const MISSING_COLOR: RGBColor = RGBColor(190, 190, 190);

/// plotters (without fontconfig) knows no fonts at all; every text measurement fails until
/// one is registered, so each entry point calls this first.
fn ensure_font() -> Result<(), ChartError> {
    static REGISTERED: OnceLock<bool> = OnceLock::new();
    let ok = *REGISTERED.get_or_init(|| register_font(FONT, FontStyle::Normal, FONT_BYTES).is_ok());
    if ok {
        Ok(())
    } else {
        Err(ChartError::Font)
    }
}

/// plotters has `unwrap`s on paths we cannot rule out for arbitrary data; a report figure is
/// never worth aborting a study for.
fn guarded<T>(f: impl FnOnce() -> Result<T, ChartError>) -> Result<T, ChartError> {
    match catch_unwind(AssertUnwindSafe(|| ensure_font().and_then(|()| f()))) {
        Ok(r) => r,
        Err(payload) => {
            let msg = payload
                .downcast_ref::<&str>()
                .map(|s| s.to_string())
                .or_else(|| payload.downcast_ref::<String>().cloned())
                .unwrap_or_else(|| "unknown panic".to_string());
            Err(ChartError::Panic(msg))
        }
    }
}

fn draw_err(e: impl fmt::Display) -> ChartError {
    ChartError::Draw(e.to_string())
}

/// The SVG backend would turn a blitted bitmap into one `<rect>` per pixel, so field rasters
/// are drawn natively only on bitmaps; SVG gets a placeholder that is later swapped for an
/// embedded PNG `<image>`.
#[derive(Clone, Copy, PartialEq, Eq)]
enum Target {
    Bitmap,
    Svg,
}

/// A raster to embed in the SVG at a pixel rectangle of the canvas.
struct Embed {
    x: i32,
    y: i32,
    w: u32,
    h: u32,
    img_w: u32,
    img_h: u32,
    rgb: Vec<u8>,
}

const EMBED_MARKER: &str = "jellybatchfieldraster";

/// One drawable figure; generic over the backend so that PNG and SVG share all drawing code.
trait Job {
    fn size(&self) -> Result<(u32, u32), ChartError>;
    fn draw<DB: DrawingBackend>(
        &self,
        root: &DrawingArea<DB, Shift>,
        target: Target,
    ) -> Result<Option<Embed>, ChartError>;
}

fn check_size((w, h): (u32, u32)) -> Result<(u32, u32), ChartError> {
    if w == 0 || h == 0 || u64::from(w) * u64::from(h) > MAX_PIXELS {
        return Err(ChartError::InvalidInput(format!(
            "figure size {w}x{h} px is out of range"
        )));
    }
    Ok((w, h))
}

/// Renders into an in-memory RGB buffer; the PNG file is encoded from this buffer and the
/// tests inspect it directly (there is no PNG decoder among our dependencies).
fn render_rgb<J: Job>(job: &J) -> Result<(Vec<u8>, (u32, u32)), ChartError> {
    let (w, h) = check_size(job.size()?)?;
    let mut buf = vec![255u8; 3 * w as usize * h as usize];
    {
        let backend = BitMapBackend::<RGBPixel>::with_buffer_and_format(&mut buf, (w, h))
            .map_err(draw_err)?;
        let root = backend.into_drawing_area();
        root.fill(&WHITE).map_err(draw_err)?;
        job.draw(&root, Target::Bitmap)?;
        root.present().map_err(draw_err)?;
    }
    Ok((buf, (w, h)))
}

fn render_svg<J: Job>(job: &J) -> Result<String, ChartError> {
    let (w, h) = check_size(job.size()?)?;
    let mut svg = String::new();
    let embed = {
        let root = SVGBackend::with_string(&mut svg, (w, h)).into_drawing_area();
        root.fill(&WHITE).map_err(draw_err)?;
        let embed = job.draw(&root, Target::Svg)?;
        root.present().map_err(draw_err)?;
        embed
    };
    if let Some(e) = embed {
        svg = inject_raster(svg, &e)?;
    }
    Ok(svg)
}

fn with_suffix(stem: &Path, ext: &str) -> PathBuf {
    let mut s = stem.as_os_str().to_owned();
    s.push(".");
    s.push(ext);
    PathBuf::from(s)
}

fn write_both<J: Job>(job: &J, stem: &Path) -> Result<(PathBuf, PathBuf), ChartError> {
    let png = with_suffix(stem, "png");
    let svg = with_suffix(stem, "svg");
    if let Some(dir) = png.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(|source| ChartError::Io {
            path: dir.to_path_buf(),
            source,
        })?;
    }
    let (rgb, (w, h)) = render_rgb(job)?;
    {
        // The file-backed bitmap backend owns the image-crate PNG encoder (with real
        // compression), so the finished buffer is copied into it rather than re-drawn.
        let mut out = BitMapBackend::new(&png, (w, h));
        out.blit_bitmap((0, 0), (w, h), &rgb).map_err(draw_err)?;
        out.present().map_err(draw_err)?;
    }
    let text = render_svg(job)?;
    std::fs::write(&svg, text).map_err(|source| ChartError::Io {
        path: svg.clone(),
        source,
    })?;
    Ok((png, svg))
}

// ---------------------------------------------------------------------------------------------
// Text.
//
// plotters 0.3.7's ab_glyph renderer places every glyph's ink box at the pen position,
// dropping the glyph's left side bearing, so narrow glyphs get lopsided gaps ("0. 49",
// "s weep"). plotters does not export the backend types needed to wrap a backend, so on
// bitmaps all text (including tick labels, which plotters' mesh is told to leave blank) is
// drawn one glyph at a time at positions computed from the embedded font's metrics. SVG text
// is emitted whole: viewers lay it out themselves.

/// Horizontal metrics of the embedded font (just enough TrueType parsing for that).
struct FontMetrics {
    data: &'static [u8],
    hmtx: usize,
    n_hmetrics: usize,
    /// Offset of a cmap format-4 subtable.
    cmap4: usize,
    seg_count: usize,
    /// `loca`/`glyf` offsets and whether `loca` has 32-bit entries, for glyph bounding boxes.
    loca: usize,
    glyf: usize,
    long_loca: bool,
    /// ascent - descent in font units: ab_glyph's pixel size is this height.
    height: f64,
    units_per_em: f64,
}

/// Where one glyph goes, relative to the text origin, in pixels.
struct GlyphPos {
    /// Pen position along the baseline.
    pen: f64,
    /// Offset of the ink box from the pen (the left side bearing plotters drops).
    dx: i32,
    /// Baseline correction: plotters truncates each glyph's vertical offset towards zero,
    /// which lifts short glyphs such as "." by a pixel or two relative to digits.
    dy: i32,
}

fn rd16(d: &[u8], o: usize) -> Option<u16> {
    let b = d.get(o..o.checked_add(2)?)?;
    Some(u16::from_be_bytes([b[0], b[1]]))
}

fn rd32(d: &[u8], o: usize) -> Option<u32> {
    let b = d.get(o..o.checked_add(4)?)?;
    Some(u32::from_be_bytes([b[0], b[1], b[2], b[3]]))
}

impl FontMetrics {
    fn get() -> Option<&'static FontMetrics> {
        static M: OnceLock<Option<FontMetrics>> = OnceLock::new();
        M.get_or_init(|| FontMetrics::parse(FONT_BYTES)).as_ref()
    }

    fn parse(d: &'static [u8]) -> Option<FontMetrics> {
        let table = |tag: &[u8; 4]| -> Option<usize> {
            (0..rd16(d, 4)? as usize).find_map(|i| {
                let rec = 12 + 16 * i;
                (d.get(rec..rec + 4)? == tag).then(|| rd32(d, rec + 8).map(|o| o as usize))?
            })
        };
        let hhea = table(b"hhea")?;
        let (mut asc, mut desc) = (rd16(d, hhea + 4)? as i16, rd16(d, hhea + 6)? as i16);
        // ttf-parser (under ab_glyph) prefers the typographic metrics when the font asks.
        if let Some(os2) = table(b"OS/2") {
            if rd16(d, os2 + 62)? & 0x80 != 0 {
                asc = rd16(d, os2 + 68)? as i16;
                desc = rd16(d, os2 + 70)? as i16;
            }
        }
        let height = f64::from(asc) - f64::from(desc);
        let n_hmetrics = rd16(d, hhea + 34)? as usize;
        let cmap = table(b"cmap")?;
        let cmap4 = (0..rd16(d, cmap + 2)? as usize).find_map(|i| {
            let rec = cmap + 4 + 8 * i;
            let (platform, encoding) = (rd16(d, rec)?, rd16(d, rec + 2)?);
            let sub = cmap + rd32(d, rec + 4)? as usize;
            let unicode = platform == 0 || (platform == 3 && encoding == 1);
            (unicode && rd16(d, sub)? == 4).then_some(sub)
        })?;
        let seg_count = rd16(d, cmap4 + 6)? as usize / 2;
        let head = table(b"head")?;
        let long_loca = rd16(d, head + 50)? != 0;
        let units_per_em = f64::from(rd16(d, head + 18)?);
        (height > 0.0 && n_hmetrics > 0).then_some(FontMetrics {
            data: d,
            hmtx: table(b"hmtx")?,
            n_hmetrics,
            cmap4,
            seg_count,
            loca: table(b"loca")?,
            glyf: table(b"glyf")?,
            long_loca,
            height,
            units_per_em,
        })
    }

    fn glyph(&self, c: char) -> Option<usize> {
        let (d, base, n) = (self.data, self.cmap4, self.seg_count);
        let c = u16::try_from(u32::from(c)).ok()?;
        let ends = base + 14;
        let seg = (0..n).find(|&i| rd16(d, ends + 2 * i).is_some_and(|e| e >= c))?;
        let start = rd16(d, ends + 2 + 2 * n + 2 * seg)?;
        if start > c {
            return Some(0);
        }
        let delta = rd16(d, ends + 2 + 4 * n + 2 * seg)?;
        let ro_at = ends + 2 + 6 * n + 2 * seg;
        let ro = rd16(d, ro_at)? as usize;
        if ro == 0 {
            return Some(c.wrapping_add(delta) as usize);
        }
        let g = rd16(d, ro_at + ro + 2 * (c - start) as usize)?;
        Some(if g == 0 {
            0
        } else {
            g.wrapping_add(delta) as usize
        })
    }

    /// (advance, left side bearing) in font units.
    fn h_metrics(&self, c: char) -> Option<(f64, f64)> {
        let g = self.glyph(c)?;
        let (d, n) = (self.data, self.n_hmetrics);
        let adv = rd16(d, self.hmtx + 4 * g.min(n - 1))?;
        let lsb = if g < n {
            rd16(d, self.hmtx + 4 * g + 2)?
        } else {
            rd16(d, self.hmtx + 4 * n + 2 * (g - n))?
        };
        Some((f64::from(adv), f64::from(lsb as i16)))
    }

    /// Pen position before each glyph, the glyphs' ink offsets, and the total advance, in
    /// pixels at font size `size`.
    /// (xMin, yMax) of a glyph's bounding box in font units; `None` for empty glyphs.
    fn bbox(&self, g: usize) -> Option<(f64, f64)> {
        let d = self.data;
        let (start, end) = if self.long_loca {
            (
                rd32(d, self.loca + 4 * g)? as usize,
                rd32(d, self.loca + 4 * g + 4)? as usize,
            )
        } else {
            (
                2 * rd16(d, self.loca + 2 * g)? as usize,
                2 * rd16(d, self.loca + 2 * g + 2)? as usize,
            )
        };
        if end <= start {
            return None;
        }
        let at = self.glyf + start;
        let x_min = rd16(d, at + 2)? as i16;
        let y_max = rd16(d, at + 8)? as i16;
        Some((f64::from(x_min), f64::from(y_max)))
    }

    /// Glyph placements and the total advance in pixels at font size `size`.
    fn layout(&self, text: &str, size: f64) -> Option<(Vec<GlyphPos>, f64)> {
        let scale = size / self.height;
        let mut pen = 0.0;
        let mut out = Vec::with_capacity(text.len());
        for c in text.chars() {
            let (adv, lsb) = self.h_metrics(c)?;
            let (dx, dy) = match self.glyph(c).and_then(|g| self.bbox(g)) {
                Some((x_min, y_max)) => {
                    // Mirrors ab_glyph's px_bounds and plotters' vertical offset.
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
struct Txt {
    size: f64,
    color: RGBColor,
    h: HPos,
    v: VPos,
    vertical: bool,
}

impl Txt {
    fn new(size: f64, h: HPos, v: VPos) -> Self {
        Self {
            size,
            color: BLACK,
            h,
            v,
            vertical: false,
        }
    }
    fn color(self, color: RGBColor) -> Self {
        Self { color, ..self }
    }
    fn vertical(self) -> Self {
        Self {
            vertical: true,
            ..self
        }
    }
    fn style(&self, h: HPos) -> TextStyle<'_> {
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
fn text_width(text: &str, size: f64) -> u32 {
    match FontMetrics::get().and_then(|m| m.layout(text, size)) {
        Some((_, w)) => w.round() as u32,
        None => (text.chars().count() as f64 * size * 0.55) as u32,
    }
}

/// The largest font size up to `size` at which `text` fits in `width` pixels with a
/// small margin each side (not below 9 px: a title that long should be shortened).
fn fitted_size(text: &str, size: f64, width: u32) -> f64 {
    let room = 0.94 * width as f64;
    let natural = text_width(text, size) as f64;
    if natural <= room || natural == 0.0 {
        size
    } else {
        (size * room / natural).max(9.0)
    }
}

/// Draws `text` anchored at `pos` (coordinates of `area`).
fn put_text<DB: DrawingBackend>(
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

// ---------------------------------------------------------------------------------------------
// Axes: ranges, ticks and labels.

/// One axis in "axis space": log10 of the data on log axes, the data itself otherwise.
/// Drawing in axis space keeps a single coordinate type for all four lin/log combinations and
/// lets us choose ticks ourselves (plotters' log axis shows no ticks within one decade).
#[derive(Debug, Clone, Copy, PartialEq)]
struct Axis {
    log: bool,
    lo: f64,
    hi: f64,
}

impl Axis {
    fn to_axis(log: bool, v: f64) -> Option<f64> {
        if !v.is_finite() {
            None
        } else if log {
            (v > 0.0).then(|| v.log10())
        } else {
            Some(v)
        }
    }

    /// Range covering `vals` (already in axis space), padded 5% per side, never degenerate.
    fn fit(log: bool, vals: impl IntoIterator<Item = f64>) -> Axis {
        let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
        for v in vals.into_iter().filter(|v| v.is_finite()) {
            lo = lo.min(v);
            hi = hi.max(v);
        }
        if lo > hi {
            // No data: a unit range (1..10 on log axes) so the empty axes still look sane.
            return Axis {
                log,
                lo: 0.0,
                hi: 1.0,
            };
        }
        let scale = lo.abs().max(hi.abs());
        if hi - lo <= 1e-12 * scale || hi - lo == 0.0 {
            let half = if log {
                0.5
            } else if scale == 0.0 {
                1.0
            } else {
                0.1 * scale
            };
            lo -= half;
            hi += half;
        }
        // Halves first: the span itself can overflow for values near f64::MAX. The range is
        // capped at ±MAX/2 so that hi - lo stays finite and ticks can still be placed.
        let pad = 0.05 * (0.5 * hi - 0.5 * lo) * 2.0;
        Axis {
            log,
            lo: (lo - pad).max(-f64::MAX / 2.0),
            hi: (hi + pad).min(f64::MAX / 2.0),
        }
    }

    fn contains(&self, a: f64) -> bool {
        let tol = 1e-9 * (self.hi - self.lo);
        a >= self.lo - tol && a <= self.hi + tol
    }

    fn ticks(&self) -> Ticks {
        if self.log {
            log_ticks(self.lo, self.hi)
        } else {
            let (bold, light, step) = linear_ticks(self.lo, self.hi, 6);
            Ticks {
                bold,
                light,
                fmt: TickFmt::Linear(LinFmt::new(step, self.lo, self.hi)),
            }
        }
    }
}

struct Ticks {
    bold: Vec<f64>,
    light: Vec<f64>,
    fmt: TickFmt,
}

enum TickFmt {
    Linear(LinFmt),
    /// Log axis with decade-ish ticks, labelled from the value with 3 significant digits;
    /// `sci` puts every label in power-of-ten form so that one axis never mixes "0.001"
    /// with "10⁻⁴".
    Log {
        sci: bool,
    },
    /// Log axis spanning so little that linearly spaced ticks were needed.
    LogLinear(LinFmt),
}

impl Ticks {
    fn label(&self, a: f64) -> String {
        match &self.fmt {
            TickFmt::Linear(f) => f.format(a),
            TickFmt::Log { sci } => fmt_log_value(a, *sci),
            TickFmt::LogLinear(f) => f.format(10f64.powf(a)),
        }
    }
}

/// Label format for ticks spaced `step` apart: as many decimals as the step needs, or
/// scientific notation when the numbers are very large or small.
struct LinFmt {
    step: f64,
    sci_digits: Option<usize>,
    decimals: usize,
}

impl LinFmt {
    fn new(step: f64, lo: f64, hi: f64) -> Self {
        let step = if step.is_finite() && step > 0.0 {
            step
        } else {
            1.0
        };
        let big = lo.abs().max(hi.abs());
        let step_exp = step.log10().floor();
        let decimals = (-step_exp).clamp(0.0, 12.0) as usize;
        let sci_digits = if big.is_finite() && !(1e-3..1e5).contains(&big) && big > 0.0 {
            Some((big.log10().floor() - step_exp).clamp(0.0, 6.0) as usize)
        } else {
            None
        };
        Self {
            step,
            sci_digits,
            decimals,
        }
    }

    fn format(&self, v: f64) -> String {
        // Snap to zero so that tick 0 never prints as "-0.0" or "1.2e-17".
        let v = if (v / self.step).abs() < 1e-6 { 0.0 } else { v };
        match self.sci_digits {
            Some(_) if v == 0.0 => "0".to_string(),
            Some(d) => format!("{v:.d$e}"),
            None => format!("{:.*}", self.decimals, v),
        }
    }
}

fn superscript(n: i64) -> String {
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

/// Formats `10^a` for a log-axis tick.
fn fmt_log_value(a: f64, sci: bool) -> String {
    if !a.is_finite() {
        return String::new();
    }
    let e = a.floor();
    let mut mant = 10f64.powf(a - e);
    let mut e = e as i64;
    if mant >= 9.9995 {
        mant = 1.0;
        e += 1;
    }
    let mant = (mant * 100.0).round() / 100.0;
    if !sci {
        let v = mant * 10f64.powi(e as i32);
        let decimals = (2 - e).max(0) as usize;
        let s = format!("{v:.decimals$}");
        if s.contains('.') {
            s.trim_end_matches('0').trim_end_matches('.').to_string()
        } else {
            s
        }
    } else if (mant - 1.0).abs() < 1e-9 {
        format!("10{}", superscript(e))
    } else {
        let m = format!("{mant:.2}");
        let m = m.trim_end_matches('0').trim_end_matches('.');
        format!("{m}×10{}", superscript(e))
    }
}

/// Nice steps of 1, 2 or 5 times a power of ten; returns (bold, light, step).
fn linear_ticks(lo: f64, hi: f64, target: usize) -> (Vec<f64>, Vec<f64>, f64) {
    let span = hi - lo;
    if !(span.is_finite() && span > 0.0) {
        return (Vec::new(), Vec::new(), 1.0);
    }
    let raw = span / target.max(1) as f64;
    let mag = 10f64.powf(raw.log10().floor());
    let m = raw / mag;
    let (mant, sub) = if m < 1.5 {
        (1.0, 5.0)
    } else if m < 3.0 {
        (2.0, 4.0)
    } else if m < 7.0 {
        (5.0, 5.0)
    } else {
        (10.0, 5.0)
    };
    let step = mant * mag;
    let at = |lo: f64, hi: f64, step: f64, cap: usize| -> Vec<f64> {
        let k0 = (lo / step).ceil();
        let k1 = (hi / step).floor();
        if !(k0.is_finite() && k1.is_finite()) || k1 < k0 || k1 - k0 > cap as f64 {
            return Vec::new();
        }
        (0..=(k1 - k0) as usize)
            .map(|i| (k0 + i as f64) * step)
            .collect()
    };
    let bold = at(lo, hi, step, 100);
    let light = at(lo, hi, step / sub, 500);
    (bold, light, step)
}

/// Ticks on a log axis whose axis-space range is `lo..hi` (log10 units).
fn log_ticks(lo: f64, hi: f64) -> Ticks {
    let mut t = log_tick_positions(lo, hi);
    if let TickFmt::Log { sci } = &mut t.fmt {
        *sci = t
            .bold
            .iter()
            .any(|a| !(-3.0..5.0).contains(&(a + 1e-9).floor()));
    }
    t
}

fn log_tick_positions(lo: f64, hi: f64) -> Ticks {
    let in_range = |a: f64| a >= lo - 1e-9 && a <= hi + 1e-9;
    let (d0, d1) = (lo.floor(), hi.ceil());
    if !(d0.is_finite() && d1.is_finite()) || d1 - d0 > 1000.0 {
        return Ticks {
            bold: Vec::new(),
            light: Vec::new(),
            fmt: TickFmt::Log { sci: false },
        };
    }
    let decades: Vec<i64> = (d0 as i64..=d1 as i64).collect();
    let with = |mults: &[f64]| -> Vec<f64> {
        decades
            .iter()
            .flat_map(|&d| mults.iter().map(move |m| m.log10() + d as f64))
            .filter(|&a| in_range(a))
            .collect()
    };
    let exact: Vec<i64> = decades
        .iter()
        .copied()
        .filter(|&d| in_range(d as f64))
        .collect();
    if exact.len() >= 3 {
        let stride = exact.len().div_ceil(8) as i64;
        let bold: Vec<f64> = exact
            .iter()
            .filter(|d| d.rem_euclid(stride) == 0)
            .map(|&d| d as f64)
            .collect();
        let light = if stride == 1 {
            if exact.len() <= 8 {
                with(&[2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0])
            } else {
                Vec::new()
            }
        } else {
            exact
                .iter()
                .filter(|d| d.rem_euclid(stride) != 0)
                .map(|&d| d as f64)
                .collect()
        };
        return Ticks {
            bold,
            light,
            fmt: TickFmt::Log { sci: false },
        };
    }
    let coarse = with(&[1.0, 2.0, 5.0]);
    if coarse.len() >= 3 {
        return Ticks {
            bold: coarse,
            light: with(&[3.0, 4.0, 6.0, 7.0, 8.0, 9.0]),
            fmt: TickFmt::Log { sci: false },
        };
    }
    let fine = with(&[1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0]);
    if fine.len() >= 3 {
        return Ticks {
            bold: fine,
            light: Vec::new(),
            fmt: TickFmt::Log { sci: false },
        };
    }
    let (vlo, vhi) = (10f64.powf(lo), 10f64.powf(hi));
    let (bold, light, step) = linear_ticks(vlo, vhi, 4);
    let to_log = |v: Vec<f64>| -> Vec<f64> {
        v.into_iter()
            .filter(|&v| v > 0.0)
            .map(f64::log10)
            .filter(|&a| in_range(a))
            .collect()
    };
    Ticks {
        bold: to_log(bold),
        light: to_log(light),
        fmt: TickFmt::LogLinear(LinFmt::new(step, vlo, vhi)),
    }
}

// ---------------------------------------------------------------------------------------------
// Geometry helpers.

/// Data points in axis space; `None` marks a point that cannot be shown (a gap).
fn to_axis_points(points: &[(f64, f64)], log_x: bool, log_y: bool) -> Vec<Option<(f64, f64)>> {
    points
        .iter()
        .map(|&(x, y)| Some((Axis::to_axis(log_x, x)?, Axis::to_axis(log_y, y)?)))
        .collect()
}

type Polyline = Vec<(f64, f64)>;

/// Liang–Barsky clipping. plotters clamps out-of-range points onto the border, which would
/// draw phantom segments along the frame, so lines are clipped before drawing.
fn clip_segment(
    p: (f64, f64),
    q: (f64, f64),
    (x0, x1, y0, y1): (f64, f64, f64, f64),
) -> Option<((f64, f64), (f64, f64))> {
    let (dx, dy) = (q.0 - p.0, q.1 - p.1);
    let mut t0 = 0.0f64;
    let mut t1 = 1.0f64;
    for (pk, qk) in [
        (-dx, p.0 - x0),
        (dx, x1 - p.0),
        (-dy, p.1 - y0),
        (dy, y1 - p.1),
    ] {
        if pk == 0.0 {
            if qk < 0.0 {
                return None;
            }
        } else {
            let r = qk / pk;
            if pk < 0.0 {
                t0 = t0.max(r);
            } else {
                t1 = t1.min(r);
            }
        }
    }
    if t0 > t1 || t0.is_nan() || t1.is_nan() {
        return None;
    }
    let at = |t: f64| {
        if t == 0.0 {
            p
        } else if t == 1.0 {
            q
        } else {
            (p.0 + t * dx, p.1 + t * dy)
        }
    };
    Some((at(t0), at(t1)))
}

/// Splits a polyline (with gaps) into visible pieces inside the box, plus the isolated
/// points that have no visible neighbour segment (otherwise a one-sample line is invisible).
fn clip_polyline(
    pts: &[Option<(f64, f64)>],
    bx: (f64, f64, f64, f64),
) -> (Vec<Polyline>, Polyline) {
    let inside = |p: (f64, f64)| p.0 >= bx.0 && p.0 <= bx.1 && p.1 >= bx.2 && p.1 <= bx.3;
    let mut pieces: Vec<Polyline> = Vec::new();
    let mut cur: Polyline = Vec::new();
    let mut isolated = Vec::new();
    let flush = |cur: &mut Polyline, pieces: &mut Vec<Polyline>| {
        if cur.len() >= 2 {
            pieces.push(std::mem::take(cur));
        } else {
            cur.clear();
        }
    };
    for (k, p) in pts.iter().enumerate() {
        let prev = if k > 0 { pts[k - 1] } else { None };
        let next = pts.get(k + 1).copied().flatten();
        if let Some(p) = p {
            if prev.is_none() && next.is_none() && inside(*p) {
                isolated.push(*p);
            }
        }
        match (prev, *p) {
            (Some(a), Some(b)) => match clip_segment(a, b, bx) {
                Some((s, e)) => {
                    if cur.last() != Some(&s) {
                        flush(&mut cur, &mut pieces);
                        cur.push(s);
                    }
                    cur.push(e);
                    if e != b {
                        flush(&mut cur, &mut pieces);
                    }
                }
                None => flush(&mut cur, &mut pieces),
            },
            _ => flush(&mut cur, &mut pieces),
        }
    }
    flush(&mut cur, &mut pieces);
    (pieces, isolated)
}

#[derive(Debug, Clone, Copy)]
struct Rect {
    x0: i32,
    y0: i32,
    x1: i32,
    y1: i32,
}

impl Rect {
    fn overlaps(&self, o: &Rect) -> bool {
        self.x0 < o.x1 && o.x0 < self.x1 && self.y0 < o.y1 && o.y0 < self.y1
    }
    fn contains(&self, (x, y): (i32, i32)) -> bool {
        x >= self.x0 && x < self.x1 && y >= self.y0 && y < self.y1
    }
}

/// Candidate boxes of size `(w, h)` in the four corners of a `(pw, ph)` area, in order of
/// preference: top right, top left, bottom right, bottom left.
fn corners((w, h): (u32, u32), (pw, ph): (u32, u32)) -> [Rect; 4] {
    let (w, h, pw, ph) = (w as i32, h as i32, pw as i32, ph as i32);
    let m = 8;
    let (l, r) = (m, (pw - m - w).max(m));
    let (t, b) = (m, (ph - m - h).max(m));
    [(r, t), (l, t), (r, b), (l, b)].map(|(x, y)| Rect {
        x0: x,
        y0: y,
        x1: x + w,
        y1: y + h,
    })
}

fn marker<'a, DB: DrawingBackend + 'a, C: Clone + 'a>(
    kind: usize,
    at: C,
    r: i32,
    color: RGBColor,
) -> DynElement<'a, DB, C> {
    let fill = color.filled();
    let stroke = color.stroke_width(2);
    let e = EmptyElement::at(at);
    let s = r + 1;
    match kind % 8 {
        0 => (e + Circle::new((0, 0), r, fill)).into_dyn(),
        1 => (e + Rectangle::new([(-r, -r), (r, r)], fill)).into_dyn(),
        2 => (e + Polygon::new(vec![(0, -s), (s, r), (-s, r)], fill)).into_dyn(),
        3 => (e + Polygon::new(vec![(0, -s), (s, 0), (0, s), (-s, 0)], fill)).into_dyn(),
        4 => (e + Polygon::new(vec![(0, s), (s, -r), (-s, -r)], fill)).into_dyn(),
        5 => (e
            + PathElement::new(vec![(-r, -r), (r, r)], stroke)
            + PathElement::new(vec![(-r, r), (r, -r)], stroke))
        .into_dyn(),
        6 => (e
            + PathElement::new(vec![(-s, 0), (s, 0)], stroke)
            + PathElement::new(vec![(0, -s), (0, s)], stroke))
        .into_dyn(),
        _ => (e + Circle::new((0, 0), r, stroke)).into_dyn(),
    }
}

// ---------------------------------------------------------------------------------------------
// Line/scatter panels (shared by Chart and MapChart).

struct Layer<'a> {
    label: &'a str,
    points: &'a [(f64, f64)],
    style: Style,
    color: RGBColor,
    marker: usize,
    /// Whether the layer decides the axis range (map overlays do not).
    ranges: bool,
}

struct Panel<'a> {
    title: &'a str,
    x_label: &'a str,
    y_label: &'a str,
    log_x: bool,
    log_y: bool,
    layers: Vec<Layer<'a>>,
    vlines: &'a [(f64, String)],
    note: Option<&'a str>,
    /// Labelled layers needed before a legend is drawn.
    legend_min: usize,
    /// Legend to the right of the plot instead of in a corner (maps fill every corner).
    legend_outside: bool,
}

fn style_of(i: usize) -> (RGBColor, usize) {
    // Colour and marker cycle together for the first 8 series, then drift apart so that the
    // first 64 series are all distinguishable.
    (PALETTE[i % PALETTE.len()], (i + i / PALETTE.len()) % 8)
}

impl<'a> Panel<'a> {
    fn from_chart(c: &'a Chart) -> Self {
        let layers = c
            .series
            .iter()
            .enumerate()
            .map(|(i, s)| {
                let (color, marker) = style_of(i);
                Layer {
                    label: &s.label,
                    points: &s.points,
                    style: s.style,
                    color,
                    marker,
                    ranges: true,
                }
            })
            .collect();
        Panel {
            title: &c.title,
            x_label: &c.x_label,
            y_label: &c.y_label,
            log_x: c.log_x,
            log_y: c.log_y,
            layers,
            vlines: &c.vlines,
            note: c.note.as_deref(),
            legend_min: 2,
            legend_outside: false,
        }
    }

    fn from_map(m: &'a MapChart) -> Self {
        let mut layers: Vec<Layer<'a>> = m
            .categories
            .iter()
            .enumerate()
            .map(|(i, (label, points))| {
                let (color, marker) = style_of(i);
                Layer {
                    label,
                    points,
                    style: Style::Points,
                    color,
                    marker,
                    ranges: true,
                }
            })
            .collect();
        let n = layers.len();
        layers.extend(m.lines.iter().enumerate().map(|(i, s)| {
            let (color, marker) = style_of(n + i);
            Layer {
                label: &s.label,
                points: &s.points,
                style: s.style,
                color,
                marker,
                ranges: false,
            }
        }));
        Panel {
            title: &m.title,
            x_label: &m.x_label,
            y_label: &m.y_label,
            log_x: m.log_x,
            log_y: m.log_y,
            layers,
            vlines: &[],
            note: None,
            legend_min: 1,
            legend_outside: true,
        }
    }
}

/// A linear axis-space coordinate with our own tick positions. plotters' `WithKeyPoints`
/// cannot be used because it loses the tick-label formatter bound for `f64`.
#[derive(Clone)]
struct AxisCoord {
    inner: RangedCoordf64,
    bold: Vec<f64>,
    light: Vec<f64>,
}

impl AxisCoord {
    fn new(a: &Axis, t: &Ticks, light: bool) -> Self {
        Self {
            inner: (a.lo..a.hi).into(),
            bold: t.bold.clone(),
            light: if light { t.light.clone() } else { Vec::new() },
        }
    }
}

impl Ranged for AxisCoord {
    type FormatOption = DefaultFormatting;
    type ValueType = f64;

    fn map(&self, value: &f64, limit: (i32, i32)) -> i32 {
        self.inner.map(value, limit)
    }

    fn key_points<Hint: KeyPointHint>(&self, hint: Hint) -> Vec<f64> {
        if hint.weight().allow_light_points() {
            self.light.clone()
        } else {
            self.bold.clone()
        }
    }

    fn range(&self) -> std::ops::Range<f64> {
        self.inner.range()
    }
}

const LABEL_SIZE: f64 = 13.0;
const DESC_SIZE: f64 = 15.0;
const TICK: i32 = 5;
const CAPTION_H: u32 = 32;
const LEGEND_ROW: u32 = 18;

fn legend_size(entries: &[&Layer<'_>]) -> (u32, u32) {
    let text_w = entries
        .iter()
        .map(|l| text_width(l.label, LABEL_SIZE))
        .max()
        .unwrap_or(0);
    (text_w + 52, entries.len() as u32 * LEGEND_ROW + 8)
}

/// Splits off a caption strip when there is a caption; returns the remaining area.
fn caption<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    target: Target,
    text: &str,
    height: u32,
    size: f64,
) -> Result<DrawingArea<DB, Shift>, ChartError> {
    if text.is_empty() {
        return Ok(area.clone());
    }
    let (top, body) = area.split_vertically(height);
    let (w, h) = top.dim_in_pixel();
    let t = Txt::new(fitted_size(text, size, w), HPos::Center, VPos::Center);
    put_text(&top, target, text, (w as i32 / 2, h as i32 / 2 + 2), t)?;
    Ok(body)
}

/// Blank mesh labels: tick labels and axis descriptions are drawn by `axis_labels`.
fn blank(_: &f64) -> String {
    String::new()
}

/// Tick labels and axis descriptions around the plotting area `pa`, drawn onto `area`.
fn axis_labels<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    pa: &DrawingArea<DB, Cartesian2d<AxisCoord, AxisCoord>>,
    target: Target,
    (xa, xt): (&Axis, &Ticks),
    (ya, yt): (&Axis, &Ticks),
    (x_label, y_label): (&str, &str),
    y_label_w: u32,
) -> Result<(), ChartError> {
    let (xr, yr) = pa.get_pixel_range();
    let base = area.get_base_pixel();
    let rel = |(x, y): (i32, i32)| (x - base.0, y - base.1);
    for &a in &xt.bold {
        let (px, _) = pa.map_coordinate(&(a, ya.lo));
        let t = Txt::new(LABEL_SIZE, HPos::Center, VPos::Top);
        put_text(area, target, &xt.label(a), rel((px, yr.end + TICK + 4)), t)?;
    }
    for &a in &yt.bold {
        let (_, py) = pa.map_coordinate(&(xa.lo, a));
        let t = Txt::new(LABEL_SIZE, HPos::Right, VPos::Center);
        put_text(
            area,
            target,
            &yt.label(a),
            rel((xr.start - TICK - 5, py)),
            t,
        )?;
    }
    let mid = ((xr.start + xr.end) / 2, (yr.start + yr.end) / 2);
    let t = Txt::new(DESC_SIZE, HPos::Center, VPos::Top);
    put_text(area, target, x_label, rel((mid.0, yr.end + TICK + 24)), t)?;
    let x = xr.start - TICK - 8 - y_label_w as i32 - 22;
    put_text(area, target, y_label, rel((x, mid.1)), t.vertical())
}

fn draw_panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    target: Target,
    p: &Panel<'_>,
) -> Result<(), ChartError> {
    let pts: Vec<Vec<Option<(f64, f64)>>> = p
        .layers
        .iter()
        .map(|l| to_axis_points(l.points, p.log_x, p.log_y))
        .collect();
    let has = |ranging: bool| {
        p.layers
            .iter()
            .zip(&pts)
            .any(|(l, v)| l.ranges == ranging && v.iter().any(Option::is_some))
    };
    let has_data = has(true) || has(false);
    // Map overlays decide the range only when there is nothing else to show.
    let use_all = !has(true);
    let chosen = || {
        p.layers
            .iter()
            .zip(&pts)
            .filter(move |(l, _)| use_all || l.ranges)
            .flat_map(|(_, v)| v.iter().flatten().copied())
    };
    let vline_xs: Vec<f64> = p
        .vlines
        .iter()
        .filter_map(|(x, _)| Axis::to_axis(p.log_x, *x))
        .collect();
    let xa = Axis::fit(
        p.log_x,
        chosen().map(|q| q.0).chain(vline_xs.iter().copied()),
    );
    let ya = Axis::fit(p.log_y, chosen().map(|q| q.1));
    let (xt, yt) = (xa.ticks(), ya.ticks());

    let entries: Vec<&Layer<'_>> = p.layers.iter().filter(|l| !l.label.is_empty()).collect();
    let show_legend = !entries.is_empty() && entries.len() >= p.legend_min;
    let legend = legend_size(&entries);
    let outside = show_legend && p.legend_outside;

    let body = caption(area, target, p.title, CAPTION_H, 19.0)?;
    let y_label_w = yt
        .bold
        .iter()
        .map(|&a| text_width(&yt.label(a), LABEL_SIZE))
        .max()
        .unwrap_or(20);
    let mut chart = ChartBuilder::on(&body)
        .margin(10)
        .margin_right(if outside { legend.0 + 30 } else { 22 })
        .x_label_area_size(48)
        .y_label_area_size(y_label_w + TICK as u32 + 8 + 26)
        .build_cartesian_2d(
            AxisCoord::new(&xa, &xt, true),
            AxisCoord::new(&ya, &yt, true),
        )
        .map_err(draw_err)?;
    chart
        .configure_mesh()
        .x_label_formatter(&blank)
        .y_label_formatter(&blank)
        .set_all_tick_mark_size(TICK)
        .bold_line_style(GRID_BOLD)
        .light_line_style(GRID_LIGHT)
        .axis_style(BLACK)
        .draw()
        .map_err(draw_err)?;
    let pa = chart.plotting_area().clone();
    axis_labels(
        area,
        &pa,
        target,
        (&xa, &xt),
        (&ya, &yt),
        (p.x_label, p.y_label),
        y_label_w,
    )?;

    let plot = pa.strip_coord_spec();
    let (pw, ph) = plot.dim_in_pixel();
    let base = pa.get_base_pixel();
    let to_px = |q: (f64, f64)| {
        let (x, y) = pa.map_coordinate(&q);
        (x - base.0, y - base.1)
    };
    let bx = (xa.lo, xa.hi, ya.lo, ya.hi);

    if !has_data {
        let t = Txt::new(26.0, HPos::Center, VPos::Center).color(RGBColor(140, 140, 140));
        put_text(&plot, target, "no data", (pw as i32 / 2, ph as i32 / 2), t)?;
    }

    // Obstacles (relative pixels) steer the legend and note to empty corners.
    let mut obstacles: Vec<(i32, i32)> = Vec::new();
    let obstacle_step = (pts.iter().map(Vec::len).sum::<usize>() / 20_000).max(1);

    for (l, v) in p.layers.iter().zip(&pts) {
        let line_style = l.color.stroke_width(2);
        if matches!(l.style, Style::Line | Style::LinePoints) {
            let (pieces, isolated) = clip_polyline(v, bx);
            for piece in &pieces {
                for w in piece.windows(2).step_by(obstacle_step) {
                    let (a, b) = (to_px(w[0]), to_px(w[1]));
                    let n = ((a.0 - b.0).abs().max((a.1 - b.1).abs()) / 6).clamp(1, 200);
                    obstacles.extend(
                        (0..=n).map(|k| (a.0 + (b.0 - a.0) * k / n, a.1 + (b.1 - a.1) * k / n)),
                    );
                }
            }
            for piece in pieces {
                pa.draw(&PathElement::new(piece, line_style))
                    .map_err(draw_err)?;
            }
            if l.style == Style::Line {
                for q in isolated {
                    obstacles.push(to_px(q));
                    pa.draw(&Circle::new(q, 3, l.color.filled()))
                        .map_err(draw_err)?;
                }
            }
        }
        if matches!(l.style, Style::Points | Style::LinePoints) {
            let r = if l.style == Style::Points { 4 } else { 3 };
            let inside: Vec<(f64, f64)> = v
                .iter()
                .flatten()
                .copied()
                .filter(|q| xa.contains(q.0) && ya.contains(q.1))
                .collect();
            obstacles.extend(inside.iter().step_by(obstacle_step).map(|&q| to_px(q)));
            for q in inside {
                pa.draw(&marker(l.marker, q, r, l.color))
                    .map_err(draw_err)?;
            }
        }
    }

    let mut reserved: Vec<Rect> = Vec::new();
    for (k, (x, label)) in p.vlines.iter().enumerate() {
        let Some(a) = Axis::to_axis(p.log_x, *x).filter(|&a| xa.contains(a)) else {
            continue;
        };
        pa.draw(&DashedPathElement::new(
            vec![(a, ya.lo), (a, ya.hi)],
            7,
            5,
            VLINE_COLOR.stroke_width(2),
        ))
        .map_err(draw_err)?;
        let (px, _) = to_px((a, ya.hi));
        obstacles.extend((0..ph as i32).step_by(6).map(|y| (px, y)));
        if label.is_empty() {
            continue;
        }
        let w = text_width(label, LABEL_SIZE) as i32;
        let y = 5 + 17 * (k as i32 % 4);
        // Right of the line unless that would run off the plot.
        let left = px + 5 + w > pw as i32 - 4;
        let (tx, h, x0) = if left {
            (px - 5, HPos::Right, px - 5 - w)
        } else {
            (px + 5, HPos::Left, px + 5)
        };
        reserved.push(Rect {
            x0,
            y0: y,
            x1: x0 + w,
            y1: y + 16,
        });
        let t = Txt::new(LABEL_SIZE, h, VPos::Top).color(VLINE_COLOR);
        put_text(&plot, target, label, (tx, y), t)?;
    }

    // Legend, then the note, each into the least cluttered remaining corner.
    let mut taken: Vec<Rect> = Vec::new();
    let pick = |size: (u32, u32), taken: &mut Vec<Rect>| -> Rect {
        let cands = corners(size, (pw, ph));
        let score = |r: &Rect| -> usize {
            let grown = Rect {
                x0: r.x0 - 4,
                y0: r.y0 - 4,
                x1: r.x1 + 4,
                y1: r.y1 + 4,
            };
            let hits = obstacles.iter().filter(|&&q| grown.contains(q)).count();
            let clash = reserved
                .iter()
                .chain(taken.iter())
                .filter(|o| o.overlaps(r));
            hits + 100_000 * clash.count()
        };
        let best = cands
            .iter()
            .min_by_key(|r| score(r))
            .copied()
            .unwrap_or(cands[0]);
        taken.push(best);
        best
    };
    if show_legend {
        if outside {
            // In panel coordinates, right of the plot, top-aligned with it.
            let (xr, yr) = pa.get_pixel_range();
            let ab = area.get_base_pixel();
            let (x0, y0) = (xr.end - ab.0 + 14, yr.start - ab.1);
            let r = Rect {
                x0,
                y0,
                x1: x0 + legend.0 as i32,
                y1: y0 + legend.1 as i32,
            };
            draw_legend(area, target, r, &entries)?;
        } else {
            let r = pick(legend, &mut taken);
            draw_legend(&plot, target, r, &entries)?;
        }
    }
    if let Some(note) = p.note.filter(|n| !n.trim().is_empty()) {
        let lines: Vec<&str> = note.lines().collect();
        let line_h = 17;
        let text_w = lines
            .iter()
            .map(|s| text_width(s, LABEL_SIZE))
            .max()
            .unwrap_or(0);
        let r = pick((text_w + 14, lines.len() as u32 * line_h + 8), &mut taken);
        draw_box(&plot, r)?;
        for (k, s) in lines.iter().enumerate() {
            let at = (r.x0 + 7, r.y0 + 5 + (line_h * k as u32) as i32);
            put_text(
                &plot,
                target,
                s,
                at,
                Txt::new(LABEL_SIZE, HPos::Left, VPos::Top),
            )?;
        }
    }
    Ok(())
}

fn draw_legend<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    target: Target,
    r: Rect,
    entries: &[&Layer<'_>],
) -> Result<(), ChartError> {
    draw_box(area, r)?;
    for (k, l) in entries.iter().enumerate() {
        let cy = r.y0 + 4 + (LEGEND_ROW * k as u32 + LEGEND_ROW / 2) as i32;
        let (sx0, sx1) = (r.x0 + 8, r.x0 + 36);
        if matches!(l.style, Style::Line | Style::LinePoints) {
            area.draw(&PathElement::new(
                vec![(sx0, cy), (sx1, cy)],
                l.color.stroke_width(2),
            ))
            .map_err(draw_err)?;
        }
        if matches!(l.style, Style::Points | Style::LinePoints) {
            let rad = if l.style == Style::Points { 4 } else { 3 };
            area.draw(&marker(l.marker, ((sx0 + sx1) / 2, cy), rad, l.color))
                .map_err(draw_err)?;
        }
        let t = Txt::new(LABEL_SIZE, HPos::Left, VPos::Center);
        put_text(area, target, l.label, (sx1 + 8, cy), t)?;
    }
    Ok(())
}

fn draw_box<DB: DrawingBackend>(area: &DrawingArea<DB, Shift>, r: Rect) -> Result<(), ChartError> {
    area.draw(&Rectangle::new(
        [(r.x0, r.y0), (r.x1, r.y1)],
        WHITE.mix(0.88).filled(),
    ))
    .map_err(draw_err)?;
    area.draw(&Rectangle::new(
        [(r.x0, r.y0), (r.x1, r.y1)],
        RGBColor(170, 170, 170).stroke_width(1),
    ))
    .map_err(draw_err)
}

struct FigureJob<'a>(&'a Figure);

impl FigureJob<'_> {
    fn grid(&self) -> (usize, usize) {
        let n = self.0.charts.len().max(1);
        let cols = self.0.cols.clamp(1, n);
        (n.div_ceil(cols), cols)
    }
}

impl Job for FigureJob<'_> {
    fn size(&self) -> Result<(u32, u32), ChartError> {
        let (rows, cols) = self.grid();
        let title = if self.0.title.is_empty() { 0 } else { TITLE_H };
        let w = u32::try_from(cols)
            .unwrap_or(u32::MAX)
            .saturating_mul(PANEL_W);
        let h = u32::try_from(rows)
            .unwrap_or(u32::MAX)
            .saturating_mul(PANEL_H)
            .saturating_add(title);
        Ok((w, h))
    }

    fn draw<DB: DrawingBackend>(
        &self,
        root: &DrawingArea<DB, Shift>,
        target: Target,
    ) -> Result<Option<Embed>, ChartError> {
        let body = caption(root, target, &self.0.title, TITLE_H, 23.0)?;
        let (rows, cols) = self.grid();
        let empty = Chart::default();
        let charts: Vec<&Chart> = if self.0.charts.is_empty() {
            vec![&empty]
        } else {
            self.0.charts.iter().collect()
        };
        for (area, chart) in body.split_evenly((rows, cols)).iter().zip(charts) {
            draw_panel(area, target, &Panel::from_chart(chart))?;
        }
        Ok(None)
    }
}

struct MapJob<'a>(&'a MapChart);

impl Job for MapJob<'_> {
    fn size(&self) -> Result<(u32, u32), ChartError> {
        let panel = Panel::from_map(self.0);
        let entries: Vec<&Layer<'_>> = panel
            .layers
            .iter()
            .filter(|l| !l.label.is_empty())
            .collect();
        let extra = if entries.is_empty() {
            0
        } else {
            legend_size(&entries).0 + 8
        };
        Ok((PANEL_W + 120 + extra, PANEL_H + 120))
    }

    fn draw<DB: DrawingBackend>(
        &self,
        root: &DrawingArea<DB, Shift>,
        target: Target,
    ) -> Result<Option<Embed>, ChartError> {
        draw_panel(root, target, &Panel::from_map(self.0))?;
        Ok(None)
    }
}

// ---------------------------------------------------------------------------------------------
// Field heat maps.

const FIELD_MAX_W: f64 = 620.0;
const FIELD_MAX_H: f64 = 520.0;
const FIELD_MARGIN: u32 = 12;
const FIELD_X_AREA: u32 = 46;
/// Tick marks and spacing left of the y tick labels.
const FIELD_Y_PAD: u32 = 20;
const FIELD_BAR_AREA: u32 = 100;

fn check_field(p: &FieldPlot) -> Result<(), ChartError> {
    match p.nx.checked_mul(p.ny) {
        Some(n) if n == p.values.len() => Ok(()),
        _ => Err(ChartError::InvalidInput(format!(
            "field has {} values but nx*ny = {}x{}",
            p.values.len(),
            p.nx,
            p.ny
        ))),
    }
}

/// Blue-white-red stops (ColorBrewer RdBu, with a pure white centre).
const DIVERGING: [(f64, [f64; 3]); 5] = [
    (-1.0, [33.0, 102.0, 172.0]),
    (-0.5, [146.0, 197.0, 222.0]),
    (0.0, [255.0, 255.0, 255.0]),
    (0.5, [244.0, 165.0, 130.0]),
    (1.0, [178.0, 24.0, 43.0]),
];

fn diverging(t: f64) -> [u8; 3] {
    if !t.is_finite() {
        return [MISSING_COLOR.0, MISSING_COLOR.1, MISSING_COLOR.2];
    }
    let t = t.clamp(-1.0, 1.0);
    let k = DIVERGING
        .windows(2)
        .position(|w| t <= w[1].0)
        .unwrap_or(DIVERGING.len() - 2);
    let ((t0, c0), (t1, c1)) = (DIVERGING[k], DIVERGING[k + 1]);
    let f = (t - t0) / (t1 - t0);
    [0, 1, 2].map(|i| (c0[i] + f * (c1[i] - c0[i])).round().clamp(0.0, 255.0) as u8)
}

struct FieldGeom {
    /// Extent actually used (falls back to cell indices when the given one is unusable).
    ext: [f64; 4],
    clip: f64,
    plot_w: u32,
    plot_h: u32,
}

impl FieldGeom {
    fn new(p: &FieldPlot) -> Self {
        let [x0, x1, y0, y1] = p.extent;
        let ok = p.extent.iter().all(|v| v.is_finite()) && x1 > x0 && y1 > y0;
        let ext = if ok {
            p.extent
        } else {
            [0.0, p.nx.max(1) as f64, 0.0, p.ny.max(1) as f64]
        };
        let aspect = ((ext[1] - ext[0]) / (ext[3] - ext[2])).clamp(0.2, 5.0);
        let (w, h) = if aspect >= FIELD_MAX_W / FIELD_MAX_H {
            (FIELD_MAX_W, FIELD_MAX_W / aspect)
        } else {
            (FIELD_MAX_H * aspect, FIELD_MAX_H)
        };
        Self {
            ext,
            clip: field_clip(p),
            plot_w: w.round().max(1.0) as u32,
            plot_h: h.round().max(1.0) as u32,
        }
    }
}

/// The colour limit: the caller's, else the 99th percentile of |value| so that a few
/// singular cells (e.g. at the sharp bell margin) do not wash out the wake.
fn field_clip(p: &FieldPlot) -> f64 {
    if let Some(c) = p.clip.filter(|c| c.is_finite() && *c > 0.0) {
        return c;
    }
    let mut mags: Vec<f64> = p
        .values
        .iter()
        .filter(|v| v.is_finite())
        .map(|v| v.abs())
        .collect();
    if mags.is_empty() {
        return 1.0;
    }
    let k = ((mags.len() - 1) as f64 * 0.99).round() as usize;
    let (_, q, _) = mags.select_nth_unstable_by(k, f64::total_cmp);
    let q = *q;
    if q > 0.0 {
        return q;
    }
    let max = mags.iter().copied().fold(0.0, f64::max);
    if max > 0.0 {
        max
    } else {
        1.0
    }
}

/// Nearest-cell sampling of the field onto a `w x h` RGB image (row 0 = top = y1).
fn field_raster(p: &FieldPlot, g: &FieldGeom, w: u32, h: u32) -> Vec<u8> {
    let (w, h) = (w as usize, h as usize);
    let mut out = vec![255u8; 3 * w * h];
    if p.nx == 0 || p.ny == 0 {
        return out;
    }
    let cols: Vec<usize> = (0..w)
        .map(|px| (((px as f64 + 0.5) / w as f64 * p.nx as f64) as usize).min(p.nx - 1))
        .collect();
    for py in 0..h {
        let j = (((h - 1 - py) as f64 + 0.5) / h as f64 * p.ny as f64) as usize;
        let row = &p.values[p.nx * j.min(p.ny - 1)..][..p.nx];
        for (px, &i) in cols.iter().enumerate() {
            let c = diverging(row[i] / g.clip);
            out[3 * (py * w + px)..][..3].copy_from_slice(&c);
        }
    }
    out
}

/// Three significant digits, for colour-bar labels.
fn fmt_sig(v: f64) -> String {
    if v == 0.0 || !v.is_finite() {
        return if v == 0.0 { "0".into() } else { v.to_string() };
    }
    let e = v.abs().log10().floor();
    if (-3.0..5.0).contains(&e) {
        let d = (2.0 - e).max(0.0) as usize;
        let s = format!("{v:.d$}");
        if s.contains('.') {
            s.trim_end_matches('0').trim_end_matches('.').to_string()
        } else {
            s
        }
    } else {
        format!("{v:.2e}")
    }
}

struct FieldJob<'a>(&'a FieldPlot);

impl FieldJob<'_> {
    fn axes(&self, g: &FieldGeom) -> ((Axis, Ticks), (Axis, Ticks)) {
        let xa = Axis {
            log: false,
            lo: g.ext[0],
            hi: g.ext[1],
        };
        let ya = Axis {
            log: false,
            lo: g.ext[2],
            hi: g.ext[3],
        };
        ((xa, xa.ticks()), (ya, ya.ticks()))
    }

    fn y_label_w(yt: &Ticks) -> u32 {
        yt.bold
            .iter()
            .map(|&a| text_width(&yt.label(a), LABEL_SIZE))
            .max()
            .unwrap_or(20)
    }
}

impl Job for FieldJob<'_> {
    fn size(&self) -> Result<(u32, u32), ChartError> {
        let g = FieldGeom::new(self.0);
        let (_, (_, yt)) = self.axes(&g);
        let title = if self.0.title.is_empty() { 0 } else { TITLE_H };
        Ok((
            g.plot_w + Self::y_label_w(&yt) + FIELD_Y_PAD + FIELD_BAR_AREA + FIELD_MARGIN,
            g.plot_h + FIELD_X_AREA + 2 * FIELD_MARGIN + title,
        ))
    }

    fn draw<DB: DrawingBackend>(
        &self,
        root: &DrawingArea<DB, Shift>,
        target: Target,
    ) -> Result<Option<Embed>, ChartError> {
        let p = self.0;
        let g = FieldGeom::new(p);
        let body = caption(root, target, &p.title, TITLE_H, 21.0)?;
        let ((xa, xt), (ya, yt)) = self.axes(&g);
        let y_label_w = Self::y_label_w(&yt);
        let mut chart = ChartBuilder::on(&body)
            .margin(FIELD_MARGIN)
            .margin_right(FIELD_BAR_AREA)
            .x_label_area_size(FIELD_X_AREA)
            .y_label_area_size(y_label_w + FIELD_Y_PAD)
            .build_cartesian_2d(
                AxisCoord::new(&xa, &xt, false),
                AxisCoord::new(&ya, &yt, false),
            )
            .map_err(draw_err)?;
        chart
            .configure_mesh()
            .disable_mesh()
            .x_label_formatter(&blank)
            .y_label_formatter(&blank)
            .set_all_tick_mark_size(TICK)
            .axis_style(BLACK)
            .draw()
            .map_err(draw_err)?;
        let pa = chart.plotting_area().clone();
        axis_labels(
            root,
            &pa,
            target,
            (&xa, &xt),
            (&ya, &yt),
            ("", ""),
            y_label_w,
        )?;

        let (xr, yr) = pa.get_pixel_range();
        let (pw, ph) = (
            (xr.end - xr.start).max(1) as u32,
            (yr.end - yr.start).max(1) as u32,
        );
        let has_data = p.nx > 0 && p.ny > 0;
        let mut embed = None;
        if has_data {
            match target {
                Target::Bitmap => {
                    let rgb = field_raster(p, &g, pw, ph);
                    let img = BitMapElement::<_, RGBPixel>::with_owned_buffer(
                        (xr.start, yr.start),
                        (pw, ph),
                        rgb,
                    )
                    .ok_or_else(|| ChartError::Draw("field raster size mismatch".into()))?;
                    root.draw(&img).map_err(draw_err)?;
                }
                Target::Svg => {
                    // Native grid resolution when coarser than the screen: smaller files, and
                    // `image-rendering: pixelated` keeps cells crisp at any zoom.
                    let (iw, ih) = ((p.nx as u32).min(pw), (p.ny as u32).min(ph));
                    embed = Some(Embed {
                        x: xr.start,
                        y: yr.start,
                        w: pw,
                        h: ph,
                        img_w: iw,
                        img_h: ih,
                        rgb: field_raster(p, &g, iw, ih),
                    });
                    let style = TextStyle::from((FONT, 10.0).into_font());
                    root.draw(&Text::new(EMBED_MARKER, (xr.start, yr.start), style))
                        .map_err(draw_err)?;
                }
            }
        }

        let bx = (xa.lo, xa.hi, ya.lo, ya.hi);
        for poly in &p.overlays {
            let (pieces, _) = clip_polyline(&to_axis_points(poly, false, false), bx);
            for piece in pieces {
                pa.draw(&PathElement::new(piece, BLACK.stroke_width(2)))
                    .map_err(draw_err)?;
            }
        }
        // The frame again, since the raster covers the inner edge of the axis lines.
        root.draw(&Rectangle::new(
            [(xr.start - 1, yr.start - 1), (xr.end, yr.end)],
            BLACK.stroke_width(1),
        ))
        .map_err(draw_err)?;
        if !has_data {
            let t = Txt::new(26.0, HPos::Center, VPos::Center).color(RGBColor(140, 140, 140));
            let mid = ((xr.start + xr.end) / 2, (yr.start + yr.end) / 2);
            put_text(root, target, "no data", mid, t)?;
        }

        // Colour bar: one rectangle per pixel row is cheap even in SVG (~500 elements).
        let (bx0, bx1) = (xr.end + 16, xr.end + 34);
        for k in 0..ph as i32 {
            let t = 1.0 - 2.0 * (k as f64 + 0.5) / ph as f64;
            let [r, gc, b] = diverging(t);
            root.draw(&Rectangle::new(
                [(bx0, yr.start + k), (bx1, yr.start + k + 1)],
                RGBColor(r, gc, b).filled(),
            ))
            .map_err(draw_err)?;
        }
        root.draw(&Rectangle::new(
            [(bx0, yr.start), (bx1, yr.end)],
            BLACK.stroke_width(1),
        ))
        .map_err(draw_err)?;
        for k in 0..=4 {
            let frac = k as f64 / 4.0;
            let y = yr.start + (frac * (ph as f64 - 1.0)).round() as i32;
            let v = g.clip * (1.0 - 2.0 * frac);
            root.draw(&PathElement::new(
                vec![(bx1, y), (bx1 + 5, y)],
                BLACK.stroke_width(1),
            ))
            .map_err(draw_err)?;
            let t = Txt::new(12.0, HPos::Left, VPos::Center);
            put_text(root, target, &fmt_sig(v), (bx1 + 8, y), t)?;
        }
        Ok(embed)
    }
}

// ---------------------------------------------------------------------------------------------
// Minimal PNG encoding for the SVG embed (the image crate is not a direct dependency).

fn crc32(chunks: &[&[u8]]) -> u32 {
    static TABLE: OnceLock<[u32; 256]> = OnceLock::new();
    let table = TABLE.get_or_init(|| {
        let mut t = [0u32; 256];
        for (n, e) in t.iter_mut().enumerate() {
            let mut c = n as u32;
            for _ in 0..8 {
                c = if c & 1 != 0 {
                    0xEDB8_8320 ^ (c >> 1)
                } else {
                    c >> 1
                };
            }
            *e = c;
        }
        t
    });
    let mut c = 0xFFFF_FFFFu32;
    for b in chunks.iter().flat_map(|c| c.iter()) {
        c = table[((c ^ u32::from(*b)) & 0xFF) as usize] ^ (c >> 8);
    }
    c ^ 0xFFFF_FFFF
}

fn png_chunk(out: &mut Vec<u8>, kind: &[u8; 4], data: &[u8]) {
    out.extend_from_slice(&(data.len() as u32).to_be_bytes());
    out.extend_from_slice(kind);
    out.extend_from_slice(data);
    out.extend_from_slice(&crc32(&[kind, data]).to_be_bytes());
}

/// RGB8 PNG with uncompressed ("stored") deflate blocks: larger than necessary, but tiny
/// code, and field rasters are only a few hundred kB.
fn encode_png(w: u32, h: u32, rgb: &[u8]) -> Vec<u8> {
    let row = 3 * w as usize;
    let mut raw = Vec::with_capacity((row + 1) * h as usize);
    for r in rgb.chunks(row.max(1)).take(h as usize) {
        raw.push(0); // filter type "None"
        raw.extend_from_slice(r);
    }
    let mut z = vec![0x78, 0x01];
    let blocks: Vec<&[u8]> = raw.chunks(65_535).collect();
    if blocks.is_empty() {
        z.extend_from_slice(&[1, 0, 0, 0xFF, 0xFF]);
    }
    for (k, b) in blocks.iter().enumerate() {
        z.push(u8::from(k + 1 == blocks.len()));
        let len = b.len() as u16;
        z.extend_from_slice(&len.to_le_bytes());
        z.extend_from_slice(&(!len).to_le_bytes());
        z.extend_from_slice(b);
    }
    let (mut a, mut b) = (1u32, 0u32);
    for &byte in &raw {
        a = (a + u32::from(byte)) % 65_521;
        b = (b + a) % 65_521;
    }
    z.extend_from_slice(&((b << 16) | a).to_be_bytes());

    let mut out = vec![0x89, b'P', b'N', b'G', 0x0D, 0x0A, 0x1A, 0x0A];
    let mut ihdr = Vec::with_capacity(13);
    ihdr.extend_from_slice(&w.to_be_bytes());
    ihdr.extend_from_slice(&h.to_be_bytes());
    ihdr.extend_from_slice(&[8, 2, 0, 0, 0]);
    png_chunk(&mut out, b"IHDR", &ihdr);
    png_chunk(&mut out, b"IDAT", &z);
    png_chunk(&mut out, b"IEND", &[]);
    out
}

fn base64(data: &[u8]) -> String {
    const ALPHABET: &[u8; 64] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    let mut s = String::with_capacity(data.len().div_ceil(3) * 4);
    for c in data.chunks(3) {
        let n = (u32::from(c[0]) << 16)
            | (u32::from(*c.get(1).unwrap_or(&0)) << 8)
            | u32::from(*c.get(2).unwrap_or(&0));
        for k in 0..4 {
            if k <= c.len() {
                s.push(ALPHABET[((n >> (18 - 6 * k)) & 63) as usize] as char);
            } else {
                s.push('=');
            }
        }
    }
    s
}

/// Replaces the placeholder text element with an `<image>` holding the raster.
fn inject_raster(svg: String, e: &Embed) -> Result<String, ChartError> {
    let missing = || ChartError::Draw("SVG raster placeholder not found".into());
    let at = svg.find(EMBED_MARKER).ok_or_else(missing)?;
    let start = svg[..at].rfind("<text").ok_or_else(missing)?;
    let end = at + svg[at..].find("</text>").ok_or_else(missing)? + "</text>".len();
    let uri = format!(
        "data:image/png;base64,{}",
        base64(&encode_png(e.img_w, e.img_h, &e.rgb))
    );
    let image = format!(
        "<image x=\"{}\" y=\"{}\" width=\"{}\" height=\"{}\" preserveAspectRatio=\"none\" \
         style=\"image-rendering:optimizeSpeed;image-rendering:pixelated\" \
         href=\"{uri}\" xlink:href=\"{uri}\"/>",
        e.x, e.y, e.w, e.h
    );
    let mut out = String::with_capacity(svg.len() + image.len());
    out.push_str(&svg[..start]);
    out.push_str(&image);
    out.push_str(&svg[end..]);
    // xlink:href is for older viewers (SVG 1.1), which need the namespace declared.
    Ok(out.replacen(
        "xmlns=\"http://www.w3.org/2000/svg\"",
        "xmlns=\"http://www.w3.org/2000/svg\" xmlns:xlink=\"http://www.w3.org/1999/xlink\"",
        1,
    ))
}

// ---------------------------------------------------------------------------------------------

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_title_too_wide_for_the_figure_is_set_smaller_to_fit() {
        let short = "Resonance sweep";
        assert_eq!(fitted_size(short, 23.0, PANEL_W), 23.0);
        let long = "ch4-ladder: error vs cost over cells_per_length (sub-study adaptive)";
        assert!(
            text_width(long, 23.0) > PANEL_W,
            "the case must overflow at 23 px"
        );
        let fitted = fitted_size(long, 23.0, PANEL_W);
        assert!(fitted < 23.0);
        assert!(text_width(long, fitted) <= PANEL_W, "{fitted}");
    }

    /// A fresh directory under the system temp dir, removed again when the test passes.
    struct TestDir(PathBuf);

    impl TestDir {
        fn new(name: &str) -> Self {
            let dir = std::env::temp_dir()
                .join("jellybatch-chart-tests")
                .join(format!("{name}-{}", std::process::id()));
            let _ = std::fs::remove_dir_all(&dir);
            std::fs::create_dir_all(&dir).unwrap();
            Self(dir)
        }

        fn join(&self, p: &str) -> PathBuf {
            self.0.join(p)
        }
    }

    impl Drop for TestDir {
        fn drop(&mut self) {
            // Keep the output of a failed test for inspection.
            if !std::thread::panicking() {
                let _ = std::fs::remove_dir_all(&self.0);
            }
        }
    }

    fn assert_outputs(png: &Path, svg: &Path, texts: &[&str]) {
        let bytes = std::fs::read(png).unwrap();
        assert!(bytes.starts_with(&[0x89, b'P', b'N', b'G', 0x0D, 0x0A, 0x1A, 0x0A]));
        assert!(bytes.len() > 5_000, "PNG only {} bytes", bytes.len());
        let text = std::fs::read_to_string(svg).unwrap();
        assert!(text.contains("<svg"));
        for t in texts {
            assert!(text.contains(t), "SVG lacks {t:?}");
        }
    }

    fn curve(f: impl Fn(f64) -> f64) -> Vec<(f64, f64)> {
        (0..40)
            .map(|k| {
                let x = 10f64.powf(-1.0 + 3.0 * k as f64 / 39.0);
                (x, f(x))
            })
            .collect()
    }

    fn two_panel() -> Figure {
        Figure {
            title: "Resonance sweep".into(),
            cols: 2,
            charts: vec![
                Chart {
                    title: "Thrust vs frequency".into(),
                    x_label: "frequency [Hz]".into(),
                    y_label: "mean thrust".into(),
                    log_x: true,
                    log_y: true,
                    series: vec![
                        Series::new("fitted", curve(|x| 0.3 * x.sqrt()), Style::Line),
                        Series::new("measured", curve(|x| 0.28 * x.powf(0.49)), Style::Points),
                    ],
                    vlines: vec![(1.7, "natural frequency".into())],
                    note: Some("fitted exponent 0.49".into()),
                },
                Chart {
                    title: "Efficiency".into(),
                    x_label: "frequency [Hz]".into(),
                    y_label: "efficiency".into(),
                    log_x: true,
                    log_y: false,
                    series: vec![Series::new(
                        "eta",
                        curve(|x| (-(x.ln() - 0.5).powi(2)).exp()),
                        Style::LinePoints,
                    )],
                    vlines: vec![(1.7, String::new())],
                    note: None,
                },
            ],
        }
    }

    #[test]
    fn renders_two_panel_loglog_figure_with_vline() {
        let dir = TestDir::new("figure");
        let (png, svg) = render(&two_panel(), &dir.join("sub/fig")).unwrap();
        assert_eq!(png, dir.join("sub/fig.png"));
        assert_eq!(svg, dir.join("sub/fig.svg"));
        assert_outputs(
            &png,
            &svg,
            &[
                "fitted",
                "measured",
                "natural frequency",
                "fitted exponent 0.49",
            ],
        );
    }

    #[test]
    fn rendered_figure_is_not_blank() {
        let (rgb, (w, h)) = render_rgb(&FigureJob(&two_panel())).unwrap();
        assert_eq!((w, h), (2 * PANEL_W, PANEL_H + TITLE_H));
        let px: Vec<&[u8]> = rgb.chunks(3).collect();
        let non_white = px.iter().filter(|p| p.iter().any(|&c| c < 200)).count();
        let coloured = px
            .iter()
            .filter(|p| {
                let (mx, mn) = (*p.iter().max().unwrap(), *p.iter().min().unwrap());
                mx - mn > 80
            })
            .count();
        assert!(non_white > 2_000, "only {non_white} dark pixels");
        assert!(coloured > 500, "only {coloured} coloured pixels");
        // The vline red must be present somewhere.
        assert!(px.iter().any(|p| p[0] > 180 && p[1] < 80 && p[2] < 80));
    }

    #[test]
    fn all_nan_and_bad_data_render() {
        let dir = TestDir::new("bad");
        let nan = Chart {
            title: "all NaN".into(),
            log_x: true,
            log_y: true,
            series: vec![Series::new(
                "nan",
                vec![(f64::NAN, 1.0), (1.0, f64::INFINITY), (-1.0, 0.0)],
                Style::LinePoints,
            )],
            vlines: vec![(-3.0, "negative".into()), (f64::NAN, "nan".into())],
            note: Some("".into()),
            ..Chart::default()
        };
        let single = Chart {
            title: "single point".into(),
            series: vec![Series::new("one", vec![(2.0, 5.0)], Style::Line)],
            ..Chart::default()
        };
        let flat = Chart {
            title: "constant".into(),
            log_y: true,
            series: vec![Series::new(
                "flat",
                vec![
                    (0.0, 3.0),
                    (1.0, 3.0),
                    (2.0, 3.0),
                    (3.0, f64::NAN),
                    (4.0, 3.0),
                ],
                Style::Line,
            )],
            ..Chart::default()
        };
        let huge = Chart {
            title: "huge".into(),
            series: vec![Series::new(
                "",
                vec![(-f64::MAX, f64::MAX), (f64::MAX, -f64::MAX), (0.0, 1e-300)],
                Style::LinePoints,
            )],
            ..Chart::default()
        };
        let fig = Figure {
            title: String::new(),
            charts: vec![nan, single, flat, huge, Chart::default()],
            cols: 3,
        };
        let (png, svg) = render(&fig, &dir.join("bad")).unwrap();
        assert_outputs(&png, &svg, &["no data", "single point"]);
        let empty = Figure::default();
        render(&empty, &dir.join("empty")).unwrap();
    }

    #[test]
    fn renders_stability_map() {
        let dir = TestDir::new("map");
        let mut stable = Vec::new();
        let mut unstable = Vec::new();
        for i in 0..8 {
            for j in 0..8 {
                let n = 32.0 * 2f64.powi(i) / 4.0;
                let dt = 1e-4 * 2f64.powi(j);
                if dt < 0.05 / n {
                    stable.push((n, dt));
                } else {
                    unstable.push((n, dt));
                }
            }
        }
        let map = MapChart {
            title: "Stability map".into(),
            x_label: "cells per unit length".into(),
            y_label: "dt".into(),
            log_x: true,
            log_y: true,
            categories: vec![
                ("stable".into(), stable),
                ("blew up".into(), unstable),
                ("empty".into(), vec![]),
            ],
            lines: vec![Series::new(
                "stable-dt estimate",
                vec![(1.0, 0.05), (1e4, 5e-6)],
                Style::Line,
            )],
        };
        let (png, svg) = render_map(&map, &dir.join("map")).unwrap();
        assert_outputs(&png, &svg, &["stable", "blew up", "stable-dt estimate"]);
    }

    fn vortex_field(n: usize) -> FieldPlot {
        let mut values = Vec::with_capacity(n * n);
        for j in 0..n {
            for i in 0..n {
                let x = 2.0 * i as f64 / n as f64 - 1.0;
                let y = 2.0 * j as f64 / n as f64 - 0.5;
                let a = (-((x - 0.3).powi(2) + y.powi(2)) * 20.0).exp();
                let b = (-((x + 0.3).powi(2) + y.powi(2)) * 20.0).exp();
                values.push(a - b);
            }
        }
        values[7] = f64::NAN;
        FieldPlot {
            title: "Vorticity".into(),
            nx: n,
            ny: n,
            extent: [-1.0, 1.0, -0.5, 1.5],
            values,
            clip: None,
            overlays: vec![(0..=20)
                .map(|k| {
                    let t = std::f64::consts::PI * k as f64 / 20.0;
                    (0.5 * t.cos(), 0.3 * t.sin() + 0.2)
                })
                .chain([(3.0, 3.0), (f64::NAN, 0.0), (0.0, 0.0)])
                .collect()],
        }
    }

    #[test]
    fn renders_field_plot() {
        let dir = TestDir::new("field");
        let (png, svg) = render_field(&vortex_field(64), &dir.join("field")).unwrap();
        assert_outputs(&png, &svg, &["Vorticity", "data:image/png;base64,"]);
        let text = std::fs::read_to_string(&svg).unwrap();
        assert!(!text.contains(EMBED_MARKER));
        let (rgb, _) = render_rgb(&FieldJob(&vortex_field(64))).unwrap();
        let px: Vec<&[u8]> = rgb.chunks(3).collect();
        assert!(px.iter().filter(|p| p[0] > 150 && p[2] < 90).count() > 500);
        assert!(px.iter().filter(|p| p[2] > 150 && p[0] < 90).count() > 500);
    }

    #[test]
    fn large_field_renders_quickly() {
        let field = vortex_field(512);
        let t = std::time::Instant::now();
        render_rgb(&FieldJob(&field)).unwrap();
        render_svg(&FieldJob(&field)).unwrap();
        // Generous bound: the machine is shared; this only guards against pathologies.
        assert!(t.elapsed().as_secs_f64() < 10.0, "took {:?}", t.elapsed());
    }

    #[test]
    fn bad_fields_error_or_render() {
        let dir = TestDir::new("badfield");
        let wrong = FieldPlot {
            nx: 3,
            ny: 3,
            values: vec![0.0; 8],
            ..FieldPlot::default()
        };
        assert!(matches!(
            render_field(&wrong, &dir.join("wrong")),
            Err(ChartError::InvalidInput(_))
        ));
        let empty = FieldPlot::default();
        render_field(&empty, &dir.join("empty")).unwrap();
        let zeros = FieldPlot {
            nx: 2,
            ny: 1,
            extent: [0.0, 0.0, f64::NAN, 1.0],
            values: vec![0.0, 0.0],
            ..FieldPlot::default()
        };
        render_field(&zeros, &dir.join("zeros")).unwrap();
    }

    #[test]
    fn degenerate_ranges_are_padded() {
        let a = Axis::fit(false, [5.0]);
        assert!(a.lo < 5.0 && a.hi > 5.0);
        let a = Axis::fit(false, [0.0, 0.0]);
        assert!(a.lo < 0.0 && a.hi > 0.0);
        let a = Axis::fit(true, [2f64.log10()]);
        assert!(a.hi - a.lo > 0.5);
        let a = Axis::fit(false, [0.0, 10.0]);
        assert!((a.lo + 0.5).abs() < 1e-12 && (a.hi - 10.5).abs() < 1e-12);
        let a = Axis::fit(false, [f64::NAN]);
        assert_eq!((a.lo, a.hi), (0.0, 1.0));
        assert_eq!(Axis::to_axis(true, 0.0), None);
        assert_eq!(Axis::to_axis(true, -1.0), None);
        assert_eq!(Axis::to_axis(true, 100.0), Some(2.0));
    }

    #[test]
    fn log_ticks_within_one_decade() {
        let t = log_ticks(2f64.log10(), 8f64.log10());
        assert!(t.bold.len() >= 3);
        let labels: Vec<String> = t.bold.iter().map(|&a| t.label(a)).collect();
        assert!(labels.contains(&"5".to_string()), "{labels:?}");
        let t = log_ticks(-5.2, 1.3);
        let labels: Vec<String> = t.bold.iter().map(|&a| t.label(a)).collect();
        assert!(labels.contains(&"10⁻⁵".to_string()), "{labels:?}");
        assert!(labels.contains(&"10⁻²".to_string()), "{labels:?}");
        let t = log_ticks(-3.0, 2.0);
        let labels: Vec<String> = t.bold.iter().map(|&a| t.label(a)).collect();
        assert_eq!(labels, ["0.001", "0.01", "0.1", "1", "10", "100"]);
        let t = log_ticks(1.0001f64.log10(), 1.0003f64.log10());
        assert!(t.bold.len() >= 2);
        let t = log_ticks(-300.0, 300.0);
        assert!(t.bold.len() <= 9);
    }

    #[test]
    fn linear_tick_labels() {
        let (bold, _, step) = linear_ticks(-0.05, 1.05, 6);
        assert!((step - 0.2).abs() < 1e-12);
        let f = LinFmt::new(step, -0.05, 1.05);
        let labels: Vec<String> = bold.iter().map(|&v| f.format(v)).collect();
        assert_eq!(labels, ["0.0", "0.2", "0.4", "0.6", "0.8", "1.0"]);
        let f = LinFmt::new(2e5, 0.0, 1e6);
        assert_eq!(f.format(6e5), "6.0e5");
        assert_eq!(f.format(0.0), "0");
    }

    #[test]
    fn clipping_splits_lines() {
        let bx = (0.0, 1.0, 0.0, 1.0);
        let pts = [
            Some((0.5, 0.5)),
            Some((2.0, 0.5)),
            Some((0.5, 0.2)),
            None,
            Some((0.1, 0.1)),
            None,
        ];
        let (pieces, isolated) = clip_polyline(&pts, bx);
        assert_eq!(pieces.len(), 2);
        assert_eq!(pieces[0], vec![(0.5, 0.5), (1.0, 0.5)]);
        assert_eq!(isolated, vec![(0.1, 0.1)]);
    }

    #[test]
    fn font_metrics_agree_with_plotters() {
        ensure_font().unwrap();
        let m = FontMetrics::get().expect("embedded font tables unreadable");
        for c in ['0', 'a', '.', '⁻', '⁵', 'η', '×', '₀'] {
            assert!(m.glyph(c).is_some_and(|g| g != 0), "no glyph for {c:?}");
        }
        let mut svg = String::new();
        let area = SVGBackend::with_string(&mut svg, (10, 10)).into_drawing_area();
        for text in [
            "0123456789",
            "frequency [Hz]",
            "fitted exponent 0.49",
            "10⁻⁵",
        ] {
            let style = TextStyle::from((FONT, 13.0).into_font());
            let (theirs, _) = area.estimate_text_size(text, &style).unwrap();
            let ours = text_width(text, 13.0);
            assert!(
                (i64::from(theirs) - i64::from(ours)).abs() <= 2,
                "{text:?}: plotters {theirs} px, ours {ours} px"
            );
        }
    }

    #[test]
    fn png_encoder_is_well_formed() {
        let png = encode_png(2, 1, &[255, 0, 0, 0, 0, 255]);
        assert!(png.starts_with(&[0x89, b'P', b'N', b'G']));
        // The IEND chunk has a fixed CRC.
        assert!(png.ends_with(&[0, 0, 0, 0, b'I', b'E', b'N', b'D', 0xAE, 0x42, 0x60, 0x82]));
        assert_eq!(base64(b"Man"), "TWFu");
        assert_eq!(base64(b"Ma"), "TWE=");
        assert_eq!(base64(b"M"), "TQ==");
    }
}
