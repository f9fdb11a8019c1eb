//! Line and scatter panels (shared by `Chart` and `MapChart`).

use super::axis::*;
use super::geometry::Rect;
use super::geometry::*;
use super::model::*;
use super::render::*;
use super::text::*;
use super::theme::*;
use plotters::coord::ranged1d::{DefaultFormatting, KeyPointHint, Ranged};
use plotters::coord::types::RangedCoordf64;
use plotters::coord::Shift;
use plotters::element::DashedPathElement;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, VPos};

pub(super) struct Layer<'a> {
    pub(super) label: &'a str,
    pub(super) points: &'a [(f64, f64)],
    pub(super) style: Style,
    pub(super) color: RGBColor,
    pub(super) marker: usize,
    /// Whether the layer decides the axis range (map overlays do not).
    pub(super) ranges: bool,
}

pub(super) struct Panel<'a> {
    pub(super) title: &'a str,
    pub(super) x_label: &'a str,
    pub(super) y_label: &'a str,
    pub(super) log_x: bool,
    pub(super) log_y: bool,
    pub(super) layers: Vec<Layer<'a>>,
    pub(super) vlines: &'a [(f64, String)],
    pub(super) note: Option<&'a str>,
    /// Labelled layers needed before a legend is drawn.
    pub(super) legend_min: usize,
    /// Legend to the right of the plot instead of in a corner, where it cannot cover data.
    pub(super) legend_outside: bool,
    /// x positions without a value, by reason (see [`Chart::marks`]).
    pub(super) marks: &'a [(f64, String)],
}

/// The colour of a reason a point has no value, the same in every panel: diverged red,
/// failed dark red, dep failed grey, undefined (and anything else) orange.
fn mark_color(why: &str) -> RGBColor {
    match why {
        "diverged" => RGBColor(200, 30, 30),
        "failed" => RGBColor(120, 0, 60),
        "dep failed" => RGBColor(120, 120, 120),
        _ => RGBColor(230, 140, 0),
    }
}
/// Their marker: an ×, in the reason's colour.
const MARK_SHAPE: usize = 5;

fn yr_end<DB: DrawingBackend>(pa: &DrawingArea<DB, Cartesian2d<AxisCoord, AxisCoord>>) -> i32 {
    pa.get_pixel_range().1.end
}

pub(super) fn style_of(i: usize) -> (RGBColor, usize) {
    // Colour and marker cycle together for the first 8 series, then drift apart so that the
    // first 64 series are all distinguishable.
    (PALETTE[i % PALETTE.len()], (i + i / PALETTE.len()) % 8)
}

impl<'a> Layer<'a> {
    /// The `i`-th layer of a panel (its colour and marker follow from `i`); `ranges`: whether
    /// its points widen the axes.
    fn new(label: &'a str, points: &'a [(f64, f64)], style: Style, i: usize, ranges: bool) -> Self {
        let (color, marker) = style_of(i);
        Layer {
            label,
            points,
            style,
            color,
            marker,
            ranges,
        }
    }

    fn of(s: &'a Series, i: usize, ranges: bool) -> Self {
        Self::new(&s.label, &s.points, s.style, i, ranges)
    }
}

impl<'a> Panel<'a> {
    pub(super) fn from_chart(c: &'a Chart) -> Self {
        let layers = c
            .series
            .iter()
            .enumerate()
            .map(|(i, s)| Layer::of(s, i, true))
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
            legend_outside: true,
            marks: &c.marks,
        }
    }

    pub(super) fn from_map(m: &'a MapChart) -> Self {
        let mut layers: Vec<Layer<'a>> = m
            .categories
            .iter()
            .enumerate()
            .map(|(i, (label, points))| Layer::new(label, points, Style::Points, i, true))
            .collect();
        let n = layers.len();
        layers.extend(
            m.lines
                .iter()
                .enumerate()
                .map(|(i, s)| Layer::of(s, n + i, false)),
        );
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
            marks: &[],
        }
    }
}

/// A linear axis-space coordinate with our own tick positions. plotters' `WithKeyPoints`
/// cannot be used because it loses the tick-label formatter bound for `f64`.
#[derive(Clone)]
pub(super) struct AxisCoord {
    pub(super) inner: RangedCoordf64,
    pub(super) bold: Vec<f64>,
    pub(super) light: Vec<f64>,
}

impl AxisCoord {
    pub(super) fn new(a: &Axis, t: &Ticks, light: bool) -> Self {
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

pub(super) const LABEL_SIZE: f64 = 13.0;
pub(super) const DESC_SIZE: f64 = 15.0;
pub(super) const TICK: i32 = 5;
pub(super) const CAPTION_H: u32 = 32;
pub(super) const LEGEND_ROW: u32 = 18;

pub(super) fn legend_size(entries: &[&Layer<'_>]) -> (u32, u32) {
    let text_w = entries
        .iter()
        .map(|l| text_width(l.label, LABEL_SIZE))
        .max()
        .unwrap_or(0);
    (text_w + 52, entries.len() as u32 * LEGEND_ROW + 8)
}

/// Splits off a caption strip when there is a caption; returns the remaining area.
pub(super) fn caption<DB: DrawingBackend>(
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
pub(super) fn blank(_: &f64) -> String {
    String::new()
}

/// Tick labels and axis descriptions around the plotting area `pa`, drawn onto `area`.
pub(super) fn axis_labels<DB: DrawingBackend>(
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

pub(super) fn draw_panel<DB: DrawingBackend>(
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
    let mark_xs: Vec<f64> = p
        .marks
        .iter()
        .filter_map(|(x, _)| Axis::to_axis(p.log_x, *x))
        .collect();
    let xa = Axis::fit(
        p.log_x,
        chosen()
            .map(|q| q.0)
            .chain(vline_xs.iter().copied())
            .chain(mark_xs.iter().copied()),
    );
    let ya = Axis::fit(p.log_y, chosen().map(|q| q.1));
    let (xt, yt) = (xa.ticks(), ya.ticks());

    // One legend entry per reason a point has no value, drawn as a hollow marker.
    let mut reasons: Vec<&str> = Vec::new();
    for (_, why) in p.marks {
        if !reasons.contains(&why.as_str()) {
            reasons.push(why);
        }
    }
    let mark_layers: Vec<Layer<'_>> = reasons
        .iter()
        .map(|why| Layer {
            label: why,
            points: &[],
            style: Style::Points,
            color: mark_color(why),
            marker: MARK_SHAPE,
            ranges: false,
        })
        .collect();
    let mut entries: Vec<&Layer<'_>> = p.layers.iter().filter(|l| !l.label.is_empty()).collect();
    let curves = entries.len();
    entries.extend(mark_layers.iter());
    let show_legend = !entries.is_empty() && (curves >= p.legend_min || !mark_layers.is_empty());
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

    // Points without a value sit on the x axis, a little above it.
    for (x, why) in p.marks {
        let Some(a) = Axis::to_axis(p.log_x, *x).filter(|&a| xa.contains(a)) else {
            continue;
        };
        let (px, _) = pa.map_coordinate(&(a, ya.lo));
        let py = yr_end(&pa) - 9;
        plot.draw(&marker(
            MARK_SHAPE,
            (px - base.0, py - base.1),
            5,
            mark_color(why),
        ))
        .map_err(draw_err)?;
        obstacles.push((px - base.0, py - base.1));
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

pub(super) fn draw_legend<DB: DrawingBackend>(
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

pub(super) fn draw_box<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    r: Rect,
) -> Result<(), ChartError> {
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

pub(super) struct FigureJob<'a>(pub(super) &'a Figure);

/// Height of a footer line.
const FOOTER_ROW: u32 = 18;

/// Width a panel's outside legend takes (0 without one), so that the figure widens by it
/// and the plot keeps its size.
fn legend_room(c: &Chart) -> u32 {
    let labels: Vec<&str> = c
        .series
        .iter()
        .map(|s| s.label.as_str())
        .filter(|l| !l.is_empty())
        .collect();
    let mut names: Vec<&str> = if labels.len() >= 2 {
        labels
    } else {
        Vec::new()
    };
    for (_, why) in &c.marks {
        if !names.contains(&why.as_str()) {
            names.push(why);
        }
    }
    names
        .iter()
        .map(|l| text_width(l, LABEL_SIZE) + 52 + 30)
        .max()
        .unwrap_or(0)
}

impl FigureJob<'_> {
    pub(super) fn grid(&self) -> (usize, usize) {
        let n = self.0.charts.len().max(1);
        let cols = self.0.cols.clamp(1, n);
        (n.div_ceil(cols), cols)
    }

    fn panel_w(&self) -> u32 {
        PANEL_W + self.0.charts.iter().map(legend_room).max().unwrap_or(0)
    }

    fn footer_h(&self) -> u32 {
        if self.0.footer.is_empty() {
            0
        } else {
            self.0.footer.len() as u32 * FOOTER_ROW + 12
        }
    }
}

impl Job for FigureJob<'_> {
    fn size(&self) -> Result<(u32, u32), ChartError> {
        let (rows, cols) = self.grid();
        let title = if self.0.title.is_empty() { 0 } else { TITLE_H };
        let w = u32::try_from(cols)
            .unwrap_or(u32::MAX)
            .saturating_mul(self.panel_w());
        let h = u32::try_from(rows)
            .unwrap_or(u32::MAX)
            .saturating_mul(PANEL_H)
            .saturating_add(title)
            .saturating_add(self.footer_h());
        Ok((w, h))
    }

    fn draw<DB: DrawingBackend>(
        &self,
        root: &DrawingArea<DB, Shift>,
        target: Target,
    ) -> Result<Option<Embed>, ChartError> {
        let body = caption(root, target, &self.0.title, TITLE_H, 23.0)?;
        let body = if self.0.footer.is_empty() {
            body
        } else {
            let (_, h) = body.dim_in_pixel();
            let (top, foot) = body.split_vertically(h.saturating_sub(self.footer_h()));
            for (k, line) in self.0.footer.iter().enumerate() {
                let t = Txt::new(LABEL_SIZE, HPos::Left, VPos::Top).color(RGBColor(70, 70, 70));
                put_text(
                    &foot,
                    target,
                    line,
                    (14, 4 + (k as u32 * FOOTER_ROW) as i32),
                    t,
                )?;
            }
            top
        };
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

pub(super) struct MapJob<'a>(pub(super) &'a MapChart);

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
