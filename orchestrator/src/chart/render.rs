//! Rendering plumbing shared by all figure kinds: one drawing, written to a PNG and an
//! SVG (with a field raster embedded as PNG data), guarded against plotters' panics.

use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::{Path, PathBuf};

use super::model::*;
use super::text::*;
use plotters::backend::RGBPixel;
use plotters::coord::Shift;
use plotters::prelude::*;

/// plotters has `unwrap`s on paths we cannot rule out for arbitrary data; a report figure is
/// never worth aborting a study for.
pub(super) fn guarded<T>(f: impl FnOnce() -> Result<T, ChartError>) -> Result<T, ChartError> {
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

/// A raster to embed in the SVG at a pixel rectangle of the canvas.
pub(super) struct Embed {
    pub(super) x: i32,
    pub(super) y: i32,
    pub(super) w: u32,
    pub(super) h: u32,
    pub(super) img_w: u32,
    pub(super) img_h: u32,
    pub(super) rgb: Vec<u8>,
}

pub(super) const EMBED_MARKER: &str = "jellybatchfieldraster";

/// One drawable figure; generic over the backend so that PNG and SVG share all drawing code.
pub(super) trait Job {
    fn size(&self) -> Result<(u32, u32), ChartError>;
    fn draw<DB: DrawingBackend>(
        &self,
        root: &DrawingArea<DB, Shift>,
        target: Target,
    ) -> Result<Option<Embed>, ChartError>;
}

pub(super) fn check_size((w, h): (u32, u32)) -> Result<(u32, u32), ChartError> {
    if w == 0 || h == 0 || u64::from(w) * u64::from(h) > MAX_PIXELS {
        return Err(ChartError::InvalidInput(format!(
            "figure size {w}x{h} px is out of range"
        )));
    }
    Ok((w, h))
}

/// Renders into an in-memory RGB buffer; the PNG file is encoded from this buffer and the
/// tests inspect it directly (there is no PNG decoder among our dependencies).
pub(super) fn render_rgb<J: Job>(job: &J) -> Result<(Vec<u8>, (u32, u32)), ChartError> {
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

pub(super) fn render_svg<J: Job>(job: &J) -> Result<String, ChartError> {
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

pub(super) fn with_suffix(stem: &Path, ext: &str) -> PathBuf {
    let mut s = stem.as_os_str().to_owned();
    s.push(".");
    s.push(ext);
    PathBuf::from(s)
}

pub(super) fn write_both<J: Job>(job: &J, stem: &Path) -> Result<(PathBuf, PathBuf), ChartError> {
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

/// Beyond this the RGB buffer alone would be hundreds of MB; a caller asking for it has a bug.
pub(super) const MAX_PIXELS: u64 = 60_000_000;

/// An RGB8 image as PNG bytes.
pub(super) fn encode_png(w: u32, h: u32, rgb: &[u8]) -> Result<Vec<u8>, ChartError> {
    let mut out = Vec::new();
    let mut enc = png::Encoder::new(&mut out, w, h);
    enc.set_color(png::ColorType::Rgb);
    enc.set_depth(png::BitDepth::Eight);
    enc.write_header()
        .and_then(|mut wr| wr.write_image_data(rgb))
        .map_err(|e| ChartError::Draw(format!("PNG of the field raster: {e}")))?;
    Ok(out)
}

/// Replaces the placeholder text element with an `<image>` holding the raster.
pub(super) fn inject_raster(svg: String, e: &Embed) -> Result<String, ChartError> {
    let missing = || ChartError::Draw("SVG raster placeholder not found".into());
    let at = svg.find(EMBED_MARKER).ok_or_else(missing)?;
    let start = svg[..at].rfind("<text").ok_or_else(missing)?;
    let end = at + svg[at..].find("</text>").ok_or_else(missing)? + "</text>".len();
    use base64::Engine;
    let uri = format!(
        "data:image/png;base64,{}",
        base64::engine::general_purpose::STANDARD.encode(encode_png(e.img_w, e.img_h, &e.rgb)?)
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
