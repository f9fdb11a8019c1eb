//! What the IB integrator needs from an immersed structure.
//!
//! The integrator owns the Lagrangian positions and the fluid; a structure knows how to
//! turn a configuration into a force on the grid (fibres spread nodal forces; finite
//! elements spread at quadrature points) and how to read the grid velocity back at its
//! nodes, with the two operations adjoint to each other.

use crate::grid::Grid;
use crate::guard::Divergence;

/// An immersed structure in `D` dimensions.
pub trait Immersed<const D: usize> {
    /// Number of Lagrangian nodes (the integrator's position array has this length).
    fn node_count(&self) -> usize;

    /// Computes the structure's force at configuration `x` and time `t` and adds its
    /// Eulerian density to `f` (one array per velocity component).
    fn spread_force(&mut self, grid: &Grid, t: f64, x: &[[f64; D]], f: &mut [Vec<f64>]);

    /// Writes the velocity of each node at configuration `x` into `out`.
    fn interpolate_velocity(
        &mut self,
        grid: &Grid,
        u: &[Vec<f64>],
        x: &[[f64; D]],
        out: &mut [[f64; D]],
    );

    /// Elastic energy of configuration `x` (external forcing excluded).
    fn energy(&self, x: &[[f64; D]]) -> f64;

    /// Checks a configuration after a step; `Err` stops the run.
    fn check(
        &self,
        grid: &Grid,
        x: &[[f64; D]],
        limits: &crate::guard::GuardLimits,
    ) -> Result<(), Divergence>;
}
