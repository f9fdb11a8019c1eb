//! # solver
//!
//! The numerical core of jellybatch: the immersed boundary methods of Hoover's
//! dissertation (the 2D fibre IB method, ch. 2.2, and the 3D hybrid IB/finite-element
//! method, ch. 2.3) on a staggered grid in 2D and 3D, periodic or with mirror planes. It
//! knows nothing of studies, databases or files beyond its own checkpoints.
//!
//! How data flows through one step: a scene ([`scenes`]) builds a structure and a
//! [`integrator::Simulation`]; the simulation asks the structure ([`structure::Immersed`]:
//! [`fiber`] or the FE body in [`fe`]) for its forces at the half-step positions,
//! [`coupling`] spreads them onto the grid with the [`delta`] kernel, [`fluid`] advances
//! Navier–Stokes (its FFTs in [`fft`] and [`mirror_fft`]), and [`coupling`] interpolates the
//! new velocity back to move the structure; [`guard`] stops a diverged run with a typed
//! reason, [`observe`] and [`vorticity`] measure, [`checkpoint`] saves and restores the
//! whole state bit for bit. A runner drives a scene's job through one loop
//! ([`scenes::driver`]) in pieces it can stop and checkpoint between. [`verify`] checks each piece on a problem with a known answer.
//!
//! | piece | module |
//! |---|---|
//! | grid and field layout (periodic or mirror axes) | [`grid`] |
//! | FFTs of periodic fields; the mirror transforms | [`fft`], [`mirror_fft`] |
//! | Navier–Stokes (Crank–Nicolson + AB2, centred or CUI convection, exact projection) | [`fluid`] |
//! | the fringe that brings the far field to rest | [`fringe`] |
//! | Peskin's 4-point kernel | [`delta`] |
//! | spreading and interpolation | [`coupling`] |
//! | fibres: springs, beams, targets, driving forces | [`fiber`] |
//! | IBFE: meshes, material laws, the FE body, quadrature, the bell mesh | [`fe`] |
//! | what the integrator needs from a structure | [`structure`] |
//! | the midpoint-rule integrator, the implicit fibre coupling, the stable-dt estimate | [`integrator`] (+ [`krylov`], [`mobility`]) |
//! | typed divergence reasons | [`guard`] |
//! | observables; vorticity snapshots | [`observe`], [`vorticity`] |
//! | checkpoints and the one atomic file writer | [`checkpoint`] |
//! | the dissertation's scenes (ch. 3 prolate bell, ch. 4–6 oblate bell), the one interface and run loop a runner drives them by, their cycle figures | [`scenes`] |
//! | verification cases with known answers | [`verify`] |
//!
//! No module imports one that imports it back (`tests/layout.rs` checks the graph).

// Index loops over components read more plainly in the tests than iterator chains.
#![cfg_attr(test, allow(clippy::needless_range_loop))]

pub mod checkpoint;
pub mod coupling;
pub mod delta;
pub mod fe;
pub mod fft;
pub mod fiber;
pub mod fluid;
pub mod fringe;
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
