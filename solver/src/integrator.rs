//! The IB time integrator: IBAMR's default explicit midpoint rule.
//!
//! One step from `t^n`:
//!
//! 1. `X^{n+1/2} = X^n + Δt/2 U^n`, with `U^n = R[X^n] u^n`;
//! 2. `f^{n+1/2} = S[X^{n+1/2}] F(X^{n+1/2}, t^{n+1/2})`;
//! 3. the fluid goes from `u^n` to `u^{n+1}` with that force;
//! 4. `X^{n+1} = X^n + Δt R[X^{n+1/2}] (u^n + u^{n+1})/2`;
//! 5. `U^{n+1} = R[X^{n+1}] u^{n+1}` for the next predictor.
//!
//! All work arrays are allocated at construction; a step allocates nothing.

use crate::fluid::{FluidParams, FluidSolver};
use crate::grid::Grid;
use crate::guard::{Diverged, Divergence, GuardLimits};
use crate::structure::Immersed;

/// Numerical parameters of a run.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct StepParams {
    /// Time step.
    pub dt: f64,
    /// What the guard enforces.
    pub limits: GuardLimits,
}

/// Something that wants to look at the simulation every few steps.
pub trait Observer<S: Immersed<D>, const D: usize> {
    /// Called after every `interval()` steps (and at step 0).
    fn observe(&mut self, sim: &Simulation<S, D>);
    /// Sampling interval in steps (at least 1).
    fn interval(&self) -> u64;
}

/// A fluid, an immersed structure and the positions of its nodes.
pub struct Simulation<S: Immersed<D>, const D: usize> {
    fluid: FluidSolver,
    structure: S,
    params: StepParams,
    x: Vec<[f64; D]>,
    x_half: Vec<[f64; D]>,
    vel: Vec<[f64; D]>,
    vel_half: Vec<[f64; D]>,
    time: f64,
    step: u64,
}

impl<S: Immersed<D>, const D: usize> Simulation<S, D> {
    /// A run starting at rest with the structure at `x0`.
    pub fn new(
        grid: &Grid,
        fluid: FluidParams,
        structure: S,
        x0: Vec<[f64; D]>,
        params: StepParams,
    ) -> Self {
        assert_eq!(
            grid.dim(),
            D,
            "grid dimension and structure dimension differ"
        );
        assert_eq!(x0.len(), structure.node_count(), "one position per node");
        let n = x0.len();
        let mut sim = Simulation {
            fluid: FluidSolver::new(grid, fluid),
            structure,
            params,
            x_half: x0.clone(),
            x: x0,
            vel: vec![[0.0; D]; n],
            vel_half: vec![[0.0; D]; n],
            time: 0.0,
            step: 0,
        };
        sim.refresh_node_velocity();
        sim
    }

    /// The fluid solver.
    pub fn fluid(&self) -> &FluidSolver {
        &self.fluid
    }

    /// The fluid solver, mutable (initial conditions, pressure output).
    pub fn fluid_mut(&mut self) -> &mut FluidSolver {
        &mut self.fluid
    }

    /// The structure.
    pub fn structure(&self) -> &S {
        &self.structure
    }

    /// Node positions `X^n`.
    pub fn positions(&self) -> &[[f64; D]] {
        &self.x
    }

    /// Node velocities `U^n = R[X^n] u^n`.
    pub fn node_velocities(&self) -> &[[f64; D]] {
        &self.vel
    }

    /// Current time.
    pub fn time(&self) -> f64 {
        self.time
    }

    /// Steps taken.
    pub fn steps(&self) -> u64 {
        self.step
    }

    /// The step parameters.
    pub fn params(&self) -> &StepParams {
        &self.params
    }

    /// The grid.
    pub fn grid(&self) -> &Grid {
        self.fluid.grid()
    }

    /// Fluid kinetic energy plus the structure's elastic energy.
    pub fn total_energy(&self) -> f64 {
        self.fluid.kinetic_energy() + self.structure.energy(&self.x)
    }

    /// Replaces time, step count, positions and the fluid state (used by checkpoints).
    pub(crate) fn restore_raw(
        &mut self,
        time: f64,
        step: u64,
        x: Vec<[f64; D]>,
        fluid: crate::fluid::FluidState,
    ) {
        assert_eq!(x.len(), self.x.len());
        self.time = time;
        self.step = step;
        self.x = x;
        self.fluid.restore(fluid);
        self.refresh_node_velocity();
    }

    fn refresh_node_velocity(&mut self) {
        let grid = self.fluid.grid().clone();
        self.structure
            .interpolate_velocity(&grid, self.fluid.velocity(), &self.x, &mut self.vel);
    }

    /// One step of the midpoint rule; `Err` if the state afterwards is not fit to go on.
    pub fn step(&mut self) -> Result<(), Diverged> {
        let dt = self.params.dt;
        for ((xh, x), v) in self.x_half.iter_mut().zip(&self.x).zip(&self.vel) {
            for d in 0..D {
                xh[d] = x[d] + 0.5 * dt * v[d];
            }
        }
        // Splitting the borrow: the grid is read while the force field is written.
        let grid = self.fluid.grid().clone();
        self.structure.spread_force(
            &grid,
            self.time + 0.5 * dt,
            &self.x_half,
            self.fluid.force_mut(),
        );
        self.structure.interpolate_velocity(
            &grid,
            self.fluid.velocity(),
            &self.x_half,
            &mut self.vel_half,
        );
        self.fluid.step(dt);
        self.structure.interpolate_velocity(
            &grid,
            self.fluid.velocity(),
            &self.x_half,
            &mut self.vel,
        );
        for ((x, a), b) in self.x.iter_mut().zip(&self.vel_half).zip(&self.vel) {
            for d in 0..D {
                x[d] += dt * 0.5 * (a[d] + b[d]);
            }
        }
        self.refresh_node_velocity();
        self.time += dt;
        self.step += 1;
        self.check().map_err(|reason| Diverged {
            reason,
            step: self.step,
            time: self.time,
        })
    }

    fn check(&self) -> Result<(), Divergence> {
        if !self.fluid.is_finite() {
            return Err(Divergence::NonFinite {
                quantity: "fluid velocity".into(),
            });
        }
        if !self.x.iter().flatten().all(|v| v.is_finite()) {
            return Err(Divergence::NonFinite {
                quantity: "marker positions".into(),
            });
        }
        let h = self.fluid.grid().h();
        let speed = self.fluid.max_speed();
        let cfl = (0..D)
            .map(|d| speed[d] * self.params.dt / h[d])
            .fold(0.0, f64::max);
        if cfl > self.params.limits.cfl {
            return Err(Divergence::CflExceeded {
                cfl,
                limit: self.params.limits.cfl,
            });
        }
        self.structure
            .check(self.fluid.grid(), &self.x, &self.params.limits)
    }

    /// Runs `steps` steps, calling each observer at step 0 (if the run starts there) and
    /// after every multiple of its interval.
    pub fn run(
        &mut self,
        steps: u64,
        observers: &mut [&mut dyn Observer<S, D>],
    ) -> Result<(), Diverged> {
        if self.step == 0 {
            for o in observers.iter_mut() {
                o.observe(self);
            }
        }
        for _ in 0..steps {
            self.step()?;
            for o in observers.iter_mut() {
                if self.step % o.interval().max(1) == 0 {
                    o.observe(self);
                }
            }
        }
        Ok(())
    }
}

/// A stable time step for `structure` on `grid`: the structural estimate and the advective
/// CFL bound for an expected peak speed `speed`, times `safety` (≤ 1).
pub fn stable_dt<S: Immersed<D>, const D: usize>(
    structure: &S,
    grid: &Grid,
    fluid: &FluidParams,
    speed: f64,
    cfl: f64,
    safety: f64,
) -> f64 {
    let advective = if speed > 0.0 {
        cfl * grid.h_min() / speed
    } else {
        f64::INFINITY
    };
    safety * structure.stable_dt(grid, fluid).min(advective)
}
