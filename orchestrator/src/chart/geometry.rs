//! Geometry helpers: axis transforms, clipping, panel corners and markers.

use super::axis::*;
use plotters::element::{DynElement, IntoDynElement};
use plotters::prelude::*;

/// Data points in axis space; `None` marks a point that cannot be shown (a gap).
pub(super) fn to_axis_points(
    points: &[(f64, f64)],
    log_x: bool,
    log_y: bool,
) -> Vec<Option<(f64, f64)>> {
    points
        .iter()
        .map(|&(x, y)| Some((Axis::to_axis(log_x, x)?, Axis::to_axis(log_y, y)?)))
        .collect()
}

pub(super) type Polyline = Vec<(f64, f64)>;

/// Liang–Barsky clipping. plotters clamps out-of-range points onto the border, which would
/// draw phantom segments along the frame, so lines are clipped before drawing.
pub(super) fn clip_segment(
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
pub(super) fn clip_polyline(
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
pub(super) struct Rect {
    pub(super) x0: i32,
    pub(super) y0: i32,
    pub(super) x1: i32,
    pub(super) y1: i32,
}

impl Rect {
    pub(super) fn overlaps(&self, o: &Rect) -> bool {
        self.x0 < o.x1 && o.x0 < self.x1 && self.y0 < o.y1 && o.y0 < self.y1
    }
    pub(super) fn contains(&self, (x, y): (i32, i32)) -> bool {
        x >= self.x0 && x < self.x1 && y >= self.y0 && y < self.y1
    }
}

/// Candidate boxes of size `(w, h)` in the four corners of a `(pw, ph)` area, in order of
/// preference: top right, top left, bottom right, bottom left.
pub(super) fn corners((w, h): (u32, u32), (pw, ph): (u32, u32)) -> [Rect; 4] {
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

pub(super) fn marker<'a, DB: DrawingBackend + 'a, C: Clone + 'a>(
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
