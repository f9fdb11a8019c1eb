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
