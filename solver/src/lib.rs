//! # solver
//!
//! The numerical core of jellybatch: the immersed boundary method of Hoover's
//! dissertation (ch. 2.2) on a periodic staggered grid in 2D and 3D.
//!
//! | piece | module |
//! |---|---|
//! | grid and field layout | [`grid`] |
//! | FFTs of periodic fields | [`fft`] |
//! | Navier–Stokes (Crank–Nicolson + AB2, exact projection) | [`fluid`] |
//! | Peskin's 4-point kernel | [`delta`] |
//! | spreading and interpolation | [`coupling`] |
//! | fibres: springs, beams, targets, driving forces | [`fiber`] |
//! | what the integrator needs from a structure | [`structure`] |
//! | the midpoint-rule IB integrator and stable-dt estimate | [`integrator`] |
//! | typed divergence reasons | [`guard`] |
//! | observables | [`observe`] |
//! | checkpoints | [`checkpoint`] |
//! | the dissertation's scenes (ch. 3 prolate bell, ...) | [`scenes`] |
//! | verification cases with known answers | [`verify`] |

// Index loops over components read more plainly in the tests than iterator chains.
#![cfg_attr(test, allow(clippy::needless_range_loop))]

pub mod checkpoint;
pub mod coupling;
pub mod delta;
pub mod fe;
pub mod fft;
pub mod fiber;
pub mod fluid;
pub mod grid;
pub mod guard;
pub mod integrator;
pub mod krylov;
pub mod mirror_fft;
pub mod mobility;
mod momentum_rhs;
pub mod observe;
mod planes;
pub mod scenes;
pub mod structure;
pub mod verify;
pub mod vorticity;

pub use fluid::{Advection, FluidParams, FluidSolver};
pub use grid::Grid;
pub use guard::{Diverged, Divergence, GuardLimits};
pub use integrator::{Simulation, StepParams};
