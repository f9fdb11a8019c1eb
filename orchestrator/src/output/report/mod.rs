//! `jellybatch report [STUDY]`: per sub-study, a table in the terminal and charts (PNG and
//! SVG) of its metrics against its swept parameters, one curve per combination of the
//! other swept parameters, e.g. amplitude, speed, St⁻¹ and COT against driving frequency per
//! force magnitude (seed Figs. 3.6–3.8), or natural frequency against k_b with the fitted
//! power-law exponent (Fig. 3.3).
//!
//! Layout: `values` reads a job's numbers; `axes` picks and labels a chart's axes,
//! `fit` fits power laws, `footer` says what a figure's numbers are; `sweep` and
//! `series` build the figures of a sub-study, `table` its table, `ladder` a ladder's
//! table, chart and recommendation; `compose` puts them together per study. This file
//! only names the entry points.

mod axes;
mod compose;
mod fit;
mod footer;
mod ladder;
mod series;
mod sweep;
mod table;
mod values;

pub use compose::run;
pub use fit::{power_law_exponent, power_law_fit};
pub use ladder::{ladder_lines, ladders, print_ladder, recommendation};

// Last: the layout test reads a file only up to its first `#[cfg(test)]`.
#[cfg(test)]
mod tests;
