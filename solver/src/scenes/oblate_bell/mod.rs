//! The seed's 3D oblate bell (ch. 4–6) on the IBFE method: a tetrahedral shell (eqs.
//! 4.2.9–4.2.10) with the neo-Hookean law (eq. 4.2.2) whose modulus grows from the margin
//! to the apex (eqs. 4.2.11–4.2.12), and circumferential active tension
//! `T = T_max α(t) β(z)` on the margin (eqs. 4.2.13–4.2.16), uniform (ch. 4–5) or a
//! bidirectional travelling wave (eqs. 6.2.1–6.2.2, ch. 6).
//!
//! Readings of the seed (docs/model-notes.md, "Chapter 4"): `z` in β and in the margin
//! metrics is measured from the margin tip (so "the margin, reference z < 0.1 L" is the
//! flap of length `d`); `η_tot` in Table 4.1 is the modulus at the apex, so
//! `η_var = η_tot − η_base`; the period is `1/frequency` (ω = f = 0.5 in ch. 4–5).
//!
//! The files follow the data: `mesh` (the bell's shape as tetrahedra), `params` (the
//! parameter set) and `activation` (the active tension's fields) feed `run`, which builds
//! and steps the bell; `sample` and `measure`
//! read its state; `report` holds the figures that a `job` closes cycle by cycle.

mod activation;
mod job;
mod measure;
pub mod mesh;
mod params;
mod report;
mod run;
mod sample;

pub use crate::scenes::Frame;
pub use job::{OblateJob, SEGMENTS_PER_CYCLE};
pub use params::{OblateBell, Symmetry};
pub use report::{cycle_mean_rate, BellCycle, OblateReport};
pub use run::OblateBellRun;
pub use sample::{BellNodes, BellSample, WholePositions, SAMPLE_COLUMNS};

#[cfg(test)]
mod tests;
