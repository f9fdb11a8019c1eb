//! The box and the bell in it (eq. 3.2.1): markers at uniform arc length on the
//! hemiellipse, the squeezed start, and the indices the measurements use.

use super::params::{Mode, ProlateBell, SqueezeStart};
use crate::structure::fibre::Vec2;
use crate::Grid;

/// The bell's markers and the indices the measurements use.
#[derive(Clone, Debug, PartialEq)]
pub struct BellGeometry {
    /// Preferred shape (rest lengths and beam curvatures come from it).
    pub preferred: Vec<Vec2>,
    /// Starting shape.
    pub start: Vec<Vec2>,
    /// Index of the apex marker `M`; marker `i` mirrors `2M − i`.
    pub apex: usize,
    /// Marker spacing along the preferred bell.
    pub ds: f64,
    /// Left marker of the pair at the widest cross-section of the preferred bell.
    pub widest: usize,
    /// Driven markers of the left half (`0..driven`), each paired with its mirror.
    pub driven: usize,
}

impl BellGeometry {
    /// The mirror of marker `i`.
    pub fn mirror(&self, i: usize) -> usize {
        2 * self.apex - i
    }
}

/// Points at uniform arc length along the right half `x = a cos θ, y = b sin θ`, from the
/// apex (θ = π/2) down to `y = −d`, relative to the ellipse centre: `m + 1` points.
///
/// With `length`, the points instead cover that arc length from the apex, continuing past
/// the cut-off if need be (a squeezed bell of the preferred length).
fn right_half(a: f64, b: f64, d: f64, length: Option<f64>, m: usize) -> Vec<Vec2> {
    const K: usize = 20_000;
    let t0 = std::f64::consts::FRAC_PI_2;
    let t1 = match length {
        None => -(d / b).asin(),
        Some(_) => -std::f64::consts::FRAC_PI_2,
    };
    let speed = ellipse_speed(a, b);
    let dt = (t1 - t0) / K as f64;
    let s = cumulative_arc(a, b, t1, K);
    let total = length.unwrap_or(s[K]).min(s[K]);
    let mut out = Vec::with_capacity(m + 1);
    let mut k = 0;
    for q in 0..=m {
        let target = total * q as f64 / m as f64;
        while k + 1 < K && s[k + 1] < target {
            k += 1;
        }
        // Newton on θ within the piece, from linear interpolation.
        let frac = ((target - s[k]) / (s[k + 1] - s[k])).clamp(0.0, 1.0);
        let mut t = t0 + (k as f64 + frac) * dt;
        let ta = t0 + k as f64 * dt;
        for _ in 0..3 {
            let len = s[k] + simpson(&speed, ta, t);
            t -= (len - target) / -speed(t);
        }
        out.push([a * t.cos(), b * t.sin()]);
    }
    out
}

fn simpson(f: &impl Fn(f64) -> f64, a: f64, b: f64) -> f64 {
    (b - a).abs() / 6.0 * (f(a) + 4.0 * f(0.5 * (a + b)) + f(b))
}

fn ellipse_speed(a: f64, b: f64) -> impl Fn(f64) -> f64 {
    move |t: f64| (a * a * t.sin().powi(2) + b * b * t.cos().powi(2)).sqrt()
}

/// Arc length from the apex (θ = π/2) to θ = t0 + k (t1 − π/2)/pieces, k = 0…pieces,
/// by Simpson on each piece (accurate to ~1e-15 at 20 000 pieces).
fn cumulative_arc(a: f64, b: f64, t1: f64, pieces: usize) -> Vec<f64> {
    let t0 = std::f64::consts::FRAC_PI_2;
    let speed = ellipse_speed(a, b);
    let dt = (t1 - t0) / pieces as f64;
    let mut s = vec![0.0; pieces + 1];
    for k in 0..pieces {
        s[k + 1] = s[k] + simpson(&speed, t0 + k as f64 * dt, t0 + (k + 1) as f64 * dt);
    }
    s
}

fn arc_length(a: f64, b: f64, d: f64) -> f64 {
    cumulative_arc(a, b, -(d / b).asin(), 20_000)[20_000]
}

fn full_bell(half: &[Vec2], center: Vec2) -> Vec<Vec2> {
    let m = half.len() - 1;
    (0..=2 * m)
        .map(|i| {
            if i <= m {
                let p = half[m - i];
                [center[0] - p[0], center[1] + p[1]]
            } else {
                let p = half[i - m];
                [center[0] + p[0], center[1] + p[1]]
            }
        })
        .collect()
}

impl ProlateBell {
    /// Grid spacing.
    pub fn h(&self) -> f64 {
        1.0 / self.cells_per_length as f64
    }

    /// The periodic box: each side of `domain` rounded to an even number of cells.
    pub(super) fn grid(&self) -> Result<Grid, String> {
        let n = |len: f64| {
            let c = (len * self.cells_per_length as f64).round() as usize;
            c + c % 2
        };
        let (nx, ny) = (n(self.domain[0]), n(self.domain[1]));
        let h = self.h();
        Grid::new_2d(nx, ny, nx as f64 * h, ny as f64 * h).map_err(|e| e.to_string())
    }

    /// The bell's markers for `mode`, centred in the box.
    pub fn geometry(&self, mode: Mode) -> BellGeometry {
        let grid_len = self.grid().map(|g| g.len()).unwrap_or([1.0; 3]);
        let center = [self.center[0] * grid_len[0], self.center[1] * grid_len[1]];
        let s_half = arc_length(self.a, self.b, self.d);
        let m = ((s_half / (self.ds_per_h * self.h())).round() as usize).max(4);
        let half = right_half(self.a, self.b, self.d, None, m);
        let preferred = full_bell(&half, center);
        let start = match mode {
            Mode::Driven => preferred.clone(),
            Mode::FreeVibration => {
                let length = match self.squeeze_start {
                    SqueezeStart::SameLength => Some(s_half),
                    SqueezeStart::SameCutoff => None,
                };
                full_bell(
                    &right_half(self.squeeze * self.a, self.b, self.d, length, m),
                    center,
                )
            }
        };
        let widest = (0..m)
            .max_by(|&i, &j| {
                let w = |k: usize| preferred[2 * m - k][0] - preferred[k][0];
                w(i).total_cmp(&w(j))
            })
            .unwrap_or(0);
        let driven = ((self.drive_fraction * m as f64).round() as usize).clamp(1, m);
        BellGeometry {
            preferred,
            start,
            apex: m,
            ds: s_half / m as f64,
            widest,
            driven,
        }
    }
}

/// The distance between markers `i` and `j` (the diameter, at a mirrored pair).
pub(super) fn width(x: &[Vec2], i: usize, j: usize) -> f64 {
    ((x[j][0] - x[i][0]).powi(2) + (x[j][1] - x[i][1]).powi(2)).sqrt()
}
