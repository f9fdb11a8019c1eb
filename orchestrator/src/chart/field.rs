//! Field heat maps (vorticity snapshots) with the structure drawn on top.

use super::axis::*;
use super::geometry::*;
use super::model::*;
use super::panel::*;
use super::render::*;
use super::text::*;
use super::theme::*;
use plotters::backend::RGBPixel;
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, VPos};

pub(super) const FIELD_MAX_W: f64 = 620.0;
pub(super) const FIELD_MAX_H: f64 = 520.0;
pub(super) const FIELD_MARGIN: u32 = 12;
pub(super) const FIELD_X_AREA: u32 = 46;
/// Tick marks and spacing left of the y tick labels.
pub(super) const FIELD_Y_PAD: u32 = 44;
pub(super) const FIELD_BAR_AREA: u32 = 120;

pub(super) fn check_field(p: &FieldPlot) -> Result<(), ChartError> {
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
pub(super) const DIVERGING: [(f64, [f64; 3]); 5] = [
    (-1.0, [33.0, 102.0, 172.0]),
    (-0.5, [146.0, 197.0, 222.0]),
    (0.0, [255.0, 255.0, 255.0]),
    (0.5, [244.0, 165.0, 130.0]),
    (1.0, [178.0, 24.0, 43.0]),
];

pub(super) fn diverging(t: f64) -> [u8; 3] {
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

pub(super) struct FieldGeom {
    /// Extent actually used (falls back to cell indices when the given one is unusable).
    pub(super) ext: [f64; 4],
    pub(super) clip: f64,
    pub(super) plot_w: u32,
    pub(super) plot_h: u32,
}

impl FieldGeom {
    pub(super) fn new(p: &FieldPlot) -> Self {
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

/// The colour limit: the caller's, else the 95th percentile of |value| over the cells
/// where the field is active (above 1 % of its largest magnitude), so that grid-scale
/// peaks at the sharp bell margin do not wash out the wake, and a field that is quiet in
/// most of the box is not scaled by its quiet part.
pub(super) fn field_clip(p: &FieldPlot) -> f64 {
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
    let top = mags.iter().copied().fold(0.0, f64::max);
    mags.retain(|m| *m > 0.01 * top);
    if mags.is_empty() {
        return 1.0;
    }
    let k = ((mags.len() - 1) as f64 * 0.95).round() as usize;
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
pub(super) fn field_raster(p: &FieldPlot, g: &FieldGeom, w: u32, h: u32) -> Vec<u8> {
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
pub(super) fn fmt_sig(v: f64) -> String {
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

pub(super) struct FieldJob<'a>(pub(super) &'a FieldPlot);

impl FieldJob<'_> {
    pub(super) fn axes(&self, g: &FieldGeom) -> ((Axis, Ticks), (Axis, Ticks)) {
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

    pub(super) fn y_label_w(yt: &Ticks) -> u32 {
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
            (&p.x_label, &p.y_label),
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
        if !p.bar_label.is_empty() {
            let t = Txt::new(14.0, HPos::Center, VPos::Top).vertical();
            let mid = (yr.start + yr.end) / 2;
            put_text(root, target, &p.bar_label, (bx1 + 70, mid), t)?;
        }
        Ok(embed)
    }
}
