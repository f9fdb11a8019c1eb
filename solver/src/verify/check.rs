//! What a verification case returns: measured values beside the expected value or band
//! ([`Check`]), and the small helpers the cases share.

use crate::fluid::grid::Grid;
use serde::Serialize;

/// One measured quantity and what it must be.
#[derive(Clone, Debug, Serialize)]
pub struct Check {
    /// What was measured.
    pub name: String,
    /// The measured value.
    pub measured: f64,
    /// Lower end of the accepted band, if any.
    pub min: Option<f64>,
    /// Upper end of the accepted band, if any.
    pub max: Option<f64>,
    /// A reference value (theory), if there is one.
    pub reference: Option<f64>,
    /// Whether `measured` lies in the band.
    pub pass: bool,
}

impl Check {
    /// `measured` must lie in `[min, max]`.
    pub fn within(name: &str, measured: f64, min: f64, max: f64) -> Self {
        Check {
            name: name.into(),
            measured,
            min: Some(min),
            max: Some(max),
            reference: None,
            pass: measured >= min && measured <= max,
        }
    }

    /// `measured` must be at most `max`.
    pub fn at_most(name: &str, measured: f64, max: f64) -> Self {
        Check {
            name: name.into(),
            measured,
            min: None,
            max: Some(max),
            reference: None,
            pass: measured <= max,
        }
    }

    /// `measured` must be at least `min`.
    pub fn at_least(name: &str, measured: f64, min: f64) -> Self {
        Check {
            name: name.into(),
            measured,
            min: Some(min),
            max: None,
            reference: None,
            pass: measured >= min,
        }
    }

    /// Attaches a reference (theoretical) value for the reader.
    pub fn reference(mut self, value: f64) -> Self {
        self.reference = Some(value);
        self
    }

    /// The accepted band as text.
    pub fn band(&self) -> String {
        match (self.min, self.max) {
            (Some(a), Some(b)) => format!("[{a:.4e}, {b:.4e}]"),
            (Some(a), None) => format!(">= {a:.4e}"),
            (None, Some(b)) => format!("<= {b:.4e}"),
            (None, None) => "-".into(),
        }
    }
}

/// Reproducible values in [0, 1).
pub(crate) fn lcg(seed: u64) -> impl FnMut() -> f64 {
    let mut s = seed
        .wrapping_mul(6364136223846793005)
        .wrapping_add(1442695040888963407);
    move || {
        s = s
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (s >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// Mean cell pressure of a 2D unit box closer than `inside` to its centre, and farther
/// than `outside` from it.
pub(crate) fn pressure_plateaus(grid: &Grid, p: &[f64], inside: f64, outside: f64) -> (f64, f64) {
    let [nx, ny, _] = grid.n();
    let (mut sin, mut nin, mut sout, mut nout) = (0.0, 0, 0.0, 0);
    for j in 0..ny {
        for i in 0..nx {
            let x = grid.position(None, i, j, 0);
            let d = ((x[0] - 0.5).powi(2) + (x[1] - 0.5).powi(2)).sqrt();
            let v = p[grid.index(i, j, 0)];
            if d < inside {
                sin += v;
                nin += 1;
            } else if d > outside {
                sout += v;
                nout += 1;
            }
        }
    }
    (sin / nin as f64, sout / nout as f64)
}

/// Least-squares line `p ≈ a + b ρ` through the cell-centred values of `p` whose distance
/// `ρ` from the box centre lies in `[lo, hi]`: returns `(a, b)`.
pub(crate) fn radial_fit(grid: &Grid, p: &[f64], lo: f64, hi: f64) -> (f64, f64) {
    let [nx, ny, _] = grid.n();
    let (mut n, mut sx, mut sy, mut sxx, mut sxy) = (0.0, 0.0, 0.0, 0.0, 0.0);
    for j in 0..ny {
        for i in 0..nx {
            let x = grid.position(None, i, j, 0);
            let d = ((x[0] - 0.5).powi(2) + (x[1] - 0.5).powi(2)).sqrt();
            if (lo..=hi).contains(&d) {
                let v = p[grid.index(i, j, 0)];
                n += 1.0;
                sx += d;
                sy += v;
                sxx += d * d;
                sxy += d * v;
            }
        }
    }
    let b = (n * sxy - sx * sy) / (n * sxx - sx * sx);
    ((sy - b * sx) / n, b)
}
