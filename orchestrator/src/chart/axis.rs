//! Axes: ranges, ticks and labels.

/// One axis in "axis space": log10 of the data on log axes, the data itself otherwise.
/// Drawing in axis space keeps a single coordinate type for all four lin/log combinations and
/// lets us choose ticks ourselves (plotters' log axis shows no ticks within one decade).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct Axis {
    pub(super) log: bool,
    pub(super) lo: f64,
    pub(super) hi: f64,
}

impl Axis {
    pub(super) fn to_axis(log: bool, v: f64) -> Option<f64> {
        if !v.is_finite() {
            None
        } else if log {
            (v > 0.0).then(|| v.log10())
        } else {
            Some(v)
        }
    }

    /// Range covering `vals` (already in axis space), padded 5% per side, never degenerate.
    pub(super) fn fit(log: bool, vals: impl IntoIterator<Item = f64>) -> Axis {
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

    pub(super) fn contains(&self, a: f64) -> bool {
        let tol = 1e-9 * (self.hi - self.lo);
        a >= self.lo - tol && a <= self.hi + tol
    }

    pub(super) fn ticks(&self) -> Ticks {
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

pub(super) struct Ticks {
    pub(super) bold: Vec<f64>,
    pub(super) light: Vec<f64>,
    pub(super) fmt: TickFmt,
}

pub(super) enum TickFmt {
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
    pub(super) fn label(&self, a: f64) -> String {
        match &self.fmt {
            TickFmt::Linear(f) => f.format(a),
            TickFmt::Log { sci } => fmt_log_value(a, *sci),
            TickFmt::LogLinear(f) => f.format(10f64.powf(a)),
        }
    }
}

/// Label format for ticks spaced `step` apart: as many decimals as the step needs, or
/// scientific notation when the numbers are very large or small.
pub(super) struct LinFmt {
    pub(super) step: f64,
    pub(super) sci_digits: Option<usize>,
    pub(super) decimals: usize,
}

impl LinFmt {
    pub(super) fn new(step: f64, lo: f64, hi: f64) -> Self {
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

    pub(super) fn format(&self, v: f64) -> String {
        // Snap to zero so that tick 0 never prints as "-0.0" or "1.2e-17".
        let v = if (v / self.step).abs() < 1e-6 { 0.0 } else { v };
        match self.sci_digits {
            Some(_) if v == 0.0 => "0".to_string(),
            Some(d) => format!("{v:.d$e}"),
            None => format!("{:.*}", self.decimals, v),
        }
    }
}

pub(super) fn superscript(n: i64) -> String {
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
pub(super) fn fmt_log_value(a: f64, sci: bool) -> String {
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
pub(super) fn linear_ticks(lo: f64, hi: f64, target: usize) -> (Vec<f64>, Vec<f64>, f64) {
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
pub(super) fn log_ticks(lo: f64, hi: f64) -> Ticks {
    let mut t = log_tick_positions(lo, hi);
    if let TickFmt::Log { sci } = &mut t.fmt {
        *sci = t
            .bold
            .iter()
            .any(|a| !(-3.0..5.0).contains(&(a + 1e-9).floor()));
    }
    t
}

pub(super) fn log_tick_positions(lo: f64, hi: f64) -> Ticks {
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
