//! # solver
//!
//! The numerical core of jellybatch: the immersed boundary methods of Hoover's
//! dissertation (the 2D fibre IB method, ch. 2.2, and the 3D hybrid IB/finite-element
//! method, ch. 2.3) on a staggered grid in 2D and 3D, periodic or with mirror planes. It
//! knows nothing of studies, databases or files beyond its own checkpoints.
//!
//! How data flows through one step, and where each piece lives: a scene ([`scenes`])
//! builds a structure and a [`integrator::Simulation`]; the simulation asks the structure
//! ([`structure::Immersed`]: [`structure::fibre`] or the FE body in [`structure::fe`]) for
//! its forces at the half-step positions, [`coupling`] spreads them onto the grid with the
//! [`coupling::delta`] kernel, [`fluid`] advances Navier–Stokes, and [`coupling`]
//! interpolates the new velocity back to move the structure; [`guard`] stops a
//! diverged run with a typed reason, [`observe`] measures, [`checkpoint`] saves and
//! restores the whole state bit for bit. A runner drives a scene's job through one loop
//! ([`scenes::driver`]) in pieces it can stop and checkpoint between. [`verify`] checks
//! each piece on a problem with a known answer.
//!
//! | piece | module |
//! |---|---|
//! | grid and field layout (periodic or mirror axes) | [`fluid::grid`] |
//! | FFTs of periodic fields; the mirror transforms | [`fluid::fft`], [`fluid::mirror_fft`] |
//! | Navier–Stokes (Crank–Nicolson + AB2, centred or CUI convection, exact projection) | [`fluid`] (+ `fluid::momentum_rhs`, `fluid::planes`) |
//! | the fringe that brings the far field to rest | [`fluid::fringe`] |
//! | Peskin's 4-point kernel and the B-spline kernels | [`coupling::delta`] |
//! | spreading and interpolation; the implicit coupling's mobility | [`coupling`], [`coupling::mobility`] |
//! | what the integrator needs from a structure | [`structure`] |
//! | fibres: springs, beams, targets, driving forces | [`structure::fibre`] |
//! | IBFE: meshes, material laws, the FE body, quadrature | [`structure::fe`] |
//! | the midpoint-rule integrator, the implicit fibre coupling, the stable-dt estimate | [`integrator`] (+ [`integrator::krylov`]) |
//! | typed divergence reasons (every stage may raise one) | [`guard`] |
//! | observables; vorticity snapshots | [`observe`], [`observe::vorticity`] |
//! | checkpoints and the one atomic file writer | [`checkpoint`] |
//! | the one interface and run loop a runner drives a scene by, its cycle figures | [`scenes`] ([`scenes::job`], [`scenes::driver`], [`scenes::metrics`]) |
//! | the ch. 3 prolate fibre bell; the ch. 4–6 oblate IBFE bell and its mesh | [`scenes::prolate_bell`], [`scenes::oblate_bell`] ([`scenes::oblate_bell::mesh`]) |
//! | verification cases with known answers | [`verify`] |
//!
//! No module imports one that imports it back (`tests/layout.rs` checks the graph).

// Index loops over components read more plainly in the tests than iterator chains.
#![cfg_attr(test, allow(clippy::needless_range_loop))]

pub mod checkpoint;
pub mod coupling;
pub mod fluid;
pub mod guard;
pub mod integrator;
pub mod observe;
pub mod scenes;
pub mod structure;
pub mod verify;

pub use fluid::grid::Grid;
pub use fluid::{Advection, FluidParams, FluidSolver};
pub use guard::{Diverged, Divergence, GuardLimits};
pub use integrator::{Simulation, StepParams};
