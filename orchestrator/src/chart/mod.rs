//! Small chart renderer for study reports.
//!
//! Every figure the orchestrator produces (convergence curves, resonance sweeps, stability
//! maps, vorticity snapshots) goes through this module so that figures look alike, and so
//! that a study with bad numbers (NaN, zeros on a log axis, a single sample) still yields a
//! figure instead of aborting a batch. Each figure is written twice from the same drawing
//! code: a PNG for quick looks and an SVG for papers.
//!
//! The module is a leaf: it depends only on `plotters`, `serde` and `std`.
//!
//! Layout: [`model`] (the data a caller hands in) stands alone; `theme` and `text`
//! (font, metrics, glyph placement) come next, then `axis` and `geometry`; [`render`]
//! writes one drawing to both formats; `panel` and `field` draw the figure kinds. This
//! file only names the entry points.

mod axis;
mod field;
mod geometry;
pub mod model;
mod panel;
mod render;
mod text;
mod theme;

#[cfg(test)]
mod tests;

pub use model::*;

use field::{check_field, FieldJob};
use panel::{FigureJob, MapJob};
use render::{guarded, write_both};
use std::path::{Path, PathBuf};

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
