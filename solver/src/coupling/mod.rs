//! Force spreading and velocity interpolation on the staggered grid (seed eqs. 2.2.19–2.2.23).
//!
//! Both use the same tensor-product four-point weights, evaluated per velocity component at
//! that component's staggered lattice, so that with nodal forces `F_q` (force, not force
//! density: `F_q = F(q) Δq`)
//!
//! ```text
//! Σ_faces (S F) · u  h^d  =  Σ_q F_q · (R u)_q
//! ```
//!
//! holds to round-off: spreading is exactly the adjoint of interpolation, which is what
//! makes the coupling conserve energy.
//!
//! Markers are visited in the order given. Keep them in an order that walks the grid
//! locally (along a fibre, or by cell, see [`cell_order`]): random order costs ~3× in 3D.
//!
//! The stencil arithmetic lives in `lattice` (the seams and mirror planes), `simd` (the 3D
//! lanes, AVX2) and `stencils`; `spreading` and `interpolation` are the two operators,
//! `spreader` the parallel 3D spreading, `ordering` the cell order. [`delta`] holds the
//! kernels' weights, [`mobility`] the implicit fibre coupling's mobility matrix built from
//! them.

pub mod delta;
mod interpolation;
mod lattice;
pub mod mobility;
mod ordering;
mod simd;
mod spreader;
mod spreading;
mod stencils;

pub use interpolation::interpolate;
pub use ordering::{cell_order, cell_order_into};
pub use spreader::Spreader;
pub use spreading::spread;
pub use stencils::stencils_only;

#[cfg(test)]
mod tests;
