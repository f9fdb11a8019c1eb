//! The dissertation's scenes: each turns a parameter set into a ready-to-run simulation
//! and measures what its chapter reports.
//!
//! | scene | chapter | module |
//! |---|---|---|
//! | 2D prolate bell, springs + beams, sinusoidal drive | 3 | [`prolate_bell`] |

pub mod overrides;
pub mod prolate_bell;
