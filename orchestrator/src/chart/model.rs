//! What a caller hands the renderer: series, charts, figures, maps and field plots, as
//! plain data, and the errors it can get back.

use std::fmt;
use std::path::PathBuf;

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
    /// x positions where a job has no value `(x, why)` (diverged, failed, undefined):
    /// hollow markers on the x axis, one legend entry per reason. The curves break there.
    #[serde(default)]
    pub marks: Vec<(f64, String)>,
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
    /// Lines printed under the panels: what was averaged, the grid, the step, the units.
    #[serde(default)]
    pub footer: Vec<String>,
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
/// `None`: the 95th percentile of |value| where the field is active), and a colour bar.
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
    /// Axis descriptions (`x [L]`, `z [L]`).
    #[serde(default)]
    pub x_label: String,
    /// See `x_label`.
    #[serde(default)]
    pub y_label: String,
    /// The colour bar's quantity and unit (`ω_y [1/s]`).
    #[serde(default)]
    pub bar_label: String,
}

/// Why a figure could not be written.
#[derive(Debug, thiserror::Error)]
pub enum ChartError {
    /// Creating the output directory or writing a file failed.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file or directory involved.
        path: PathBuf,
        /// The underlying error.
        source: std::io::Error,
    },
    /// The embedded font could not be registered with plotters.
    #[error("could not register the embedded DejaVuSans font")]
    Font,
    /// plotters reported an error (stringified: its error types are generic over backends).
    #[error("drawing failed: {0}")]
    Draw(String),
    /// The input cannot be drawn at all (e.g. field values not matching `nx*ny`).
    #[error("invalid chart input: {0}")]
    InvalidInput(String),
    /// plotters panicked; caught so that one bad figure cannot take down a batch run.
    #[error("plotting panicked: {0}")]
    Panic(String),
}

pub(super) fn draw_err(e: impl fmt::Display) -> ChartError {
    ChartError::Draw(e.to_string())
}
