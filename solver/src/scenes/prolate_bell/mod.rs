//! The seed's 2D prolate bell (ch. 3): a hemielliptical fibre bell of springs and beams,
//! left to vibrate freely from a squeezed start or driven by a sinusoidal force on its
//! lower quarter, with the chapter's measurements.
//!
//! Units (seed §3.2.2): `L` = preferred bell diameter = 1, `ρ` = 1, time in the seed's
//! seconds. The reference speed `U = f_ref L` turns Table 3.1's dimensionless numbers into
//! the model's: `μ = ρ f_ref L² / Re_ref`, `k_s = k̄_s ρU²L · c`, `k_b = k̄_b ρU²L³ · c`,
//! drive force density `F = F̄_Mag ρU² · c`, where `c` is 1 if the table is read per unit
//! length and `L/ds_table = 128` if its values are per marker at the seed's `ds = L/128`
//! (see `docs/model-notes.md`: only the per-marker reading gives the seed's 0.86). The
//! stiffnesses and force are fixed in these units while a study varies the driving
//! frequency `f`, so `Re = ρ f L²/μ` changes with `f` as in the seed.
//!
//! The bell (eq. 3.2.1) is the arc `x = x_c ± a cos θ, y = y_c + b sin θ` for
//! `y ≥ y_c − d`, markers at uniform arc length `ds ≈ ds_per_h · h`, ordered from the left
//! margin over the apex to the right margin, so that marker `i` mirrors `2M − i`. The
//! opening faces −y; the bell swims toward +y.
//!
//! The parameters are in `params`, the model in the run's units in `model`, the bell's
//! markers in `geometry`, the step plan in `steps`; `probe` watches a run, `measurements`
//! holds what it reports, `run` sets a job up, advances, checkpoints and reports it, and
//! `job` is the adapter a runner drives it by.

mod geometry;
mod job;
mod measurements;
mod model;
mod params;
mod probe;
mod run;
mod steps;

pub use geometry::BellGeometry;
pub use measurements::{Conservation, CycleMetrics, Extremum, VibrationMetrics, WindowMetrics};
pub use model::TABLE_DS;
pub use params::{DtBasis, Mode, ProlateBell, SqueezeStart, TableReading};
pub use probe::{BellProbe, SERIES_COLUMNS};
pub use run::{run, BellReport, BellRun, Derived, RunOutcome};
pub use steps::{StepPlan, STEP_ONLY_KEYS};

#[cfg(test)]
mod tests;

#[cfg(test)]
mod far_field_tests;
