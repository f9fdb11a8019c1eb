//! What the IB integrator needs from an immersed structure.
//!
//! The integrator owns the Lagrangian positions and the fluid; a structure knows how to
//! turn a configuration into a force on the grid (fibres spread nodal forces; finite
//! elements spread at quadrature points) and how to read the grid velocity back at its
//! nodes, with the two operations adjoint to each other.
//!
//! The two kinds of structure live below: [`fibre`] (2D springs, beams, targets, driving
//! forces; seed §2.2) and [`fe`] (the IBFE body: meshes, material laws, quadrature, the
//! bell mesh; seed §2.3).

pub mod fe;
pub mod fibre;

use crate::fluid::grid::Grid;
use crate::guard::Divergence;

/// An immersed structure in `D` dimensions.
pub trait Immersed<const D: usize> {
    /// Number of Lagrangian nodes (the integrator's position array has this length).
    fn node_count(&self) -> usize;

    /// Computes the structure's force at configuration `x` and time `t` and adds its
    /// Eulerian density to `f` (one array per velocity component).
    fn spread_force(&mut self, grid: &Grid, t: f64, x: &[[f64; D]], f: &mut [Vec<f64>]);

    /// For the stable-step estimate's `S (∂F/∂X) v`: adds to `fp` and `fm` two Eulerian
    /// force densities whose difference is that of the forces at `xp = x + εv` and
    /// `xm = x − εv`. By default each is spread from its own configuration; a structure
    /// may spread the difference of the nodal forces once from `x` instead (leaving `fm`
    /// alone), which is the operator the estimate stands for and costs half as much.
    #[allow(clippy::too_many_arguments)]
    fn spread_force_difference(
        &mut self,
        grid: &Grid,
        t: f64,
        x: &[[f64; D]],
        xp: &[[f64; D]],
        xm: &[[f64; D]],
        fp: &mut [Vec<f64>],
        fm: &mut [Vec<f64>],
    ) {
        let _ = x;
        self.spread_force(grid, t, xp, fp);
        self.spread_force(grid, t, xm, fm);
    }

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

    /// Moves whatever positions the structure keeps of its own (cached placements, anchors)
    /// by `delta`, after the integrator moved every node by it: the box was shifted by
    /// whole cells ([`crate::integrator::Simulation::shift_cells`]). None by default.
    fn translate(&mut self, delta: [f64; D]) {
        let _ = delta;
    }

    /// The structure's forces split for an implicit coupling, if it offers them.
    fn implicit_forces(&mut self) -> Option<&mut dyn ImplicitForces<D>> {
        None
    }
}

/// What an implicit coupling needs from a structure besides [`Immersed`]: its elastic
/// forces, their derivative, and its prescribed forces, separately.
///
/// The structure must spread nodal forces at its nodes and interpolate at its nodes with
/// the plain kernel ([`crate::coupling::spread`], [`crate::coupling::interpolate`]), as
/// fibres do: the coupling builds the Lagrangian mobility from the node positions.
pub trait ImplicitForces<const D: usize> {
    /// Elastic nodal forces `F = −∂E/∂x` at `x`, written into `f`.
    fn elastic_forces(&self, x: &[[f64; D]], f: &mut [[f64; D]]);

    /// Prescribed (non-elastic) forces at time `t` and configuration `x`, added to `f`.
    fn add_external_forces(&self, t: f64, x: &[[f64; D]], f: &mut [[f64; D]]);

    /// Visits the stiffness `K = ∂²E/∂x²` element by element as `(i, j, block)`: the
    /// block couples the components of node `i` (rows) with those of node `j` (columns).
    /// The sequence of `(i, j)` must not depend on `x` (the caller fixes its pattern on the
    /// first visit).
    fn visit_stiffness(&self, x: &[[f64; D]], visit: &mut dyn FnMut(usize, usize, [[f64; D]; D]));

    /// Records the total nodal force the coupling spread this step (what
    /// [`crate::structure::fibre::FiberModel::last_forces`] reports).
    fn record_forces(&mut self, f: &[[f64; D]]);
}
