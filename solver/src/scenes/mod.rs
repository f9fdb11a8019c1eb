//! The dissertation's scenes: each turns a parameter set into a ready-to-run simulation
//! and measures what its chapter reports.
//!
//! | scene | chapter | module |
//! |---|---|---|
//! | 2D prolate bell, springs + beams, sinusoidal drive | 3 | [`prolate_bell`] |
//! | 3D oblate bell, IBFE, neo-Hookean + active tension | 4–6 | [`oblate_bell`] |
//!
//! Both bells are driven through one interface, [`job::SceneJob`], by one run loop,
//! [`driver::drive`]; their cycle figures share one definition of the cost of transport
//! and the Strouhal number ([`metrics`]).

pub mod driver;
pub mod job;
pub mod limits;
pub mod metrics;
pub mod oblate_bell;
pub mod overrides;
pub mod prolate_bell;

use serde::{Deserialize, Serialize};

/// The frame a bell's box moves with: the lab's, or one that follows the bell by whole
/// cells ([`crate::integrator::Simulation::follow_from_here`]).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Frame {
    /// The box stays where it is.
    #[default]
    Lab,
    /// The box follows the bell by whole cells along its periodic axes.
    Follow,
}

impl Frame {
    /// Whether this is the default (the lab), left out of serialised parameters.
    pub fn is_lab(&self) -> bool {
        *self == Frame::Lab
    }
}
