//! The look all figures share: panel sizes and colours.

use plotters::prelude::*;

pub(super) const PANEL_W: u32 = 640;
pub(super) const PANEL_H: u32 = 420;
pub(super) const TITLE_H: u32 = 44;
/// Colour-blind-friendly-ish tab10 subset; red is left out because it marks vlines.
pub(super) const PALETTE: [RGBColor; 8] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(188, 189, 34),
    RGBColor(23, 190, 207),
];
pub(super) const VLINE_COLOR: RGBColor = RGBColor(214, 39, 40);
pub(super) const GRID_BOLD: RGBColor = RGBColor(210, 210, 210);
pub(super) const GRID_LIGHT: RGBColor = RGBColor(238, 238, 238);
pub(super) const MISSING_COLOR: RGBColor = RGBColor(190, 190, 190);
