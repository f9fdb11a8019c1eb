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

use crate::fluid::grid::Grid;
use crate::fluid::{FluidParams, FluidSolver};
use crate::guard::{Diverged, Divergence, GuardLimits};
use crate::structure::Immersed;

mod implicit;
pub mod krylov;
use implicit::StepParts;
pub use implicit::{Coupling, ImplicitCoupling, ImplicitSettings, ImplicitStats, OFF_CENTRING};

/// Numerical parameters of a run.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct StepParams {
    /// Time step.
    pub dt: f64,
    /// What the guard enforces.
    pub limits: GuardLimits,
}

impl StepParams {
    /// A step of `dt` with the default guard limits.
    pub fn new(dt: f64) -> Self {
        StepParams {
            dt,
            limits: GuardLimits::default(),
        }
    }
}

/// Something that wants to look at the simulation every few steps.
pub trait Observer<S: Immersed<D>, const D: usize> {
    /// Called after every `interval()` steps (and at step 0).
    fn observe(&mut self, sim: &Simulation<S, D>);
    /// Sampling interval in steps (at least 1).
    fn interval(&self) -> u64;
}

/// The mean of the positions.
fn centroid<const D: usize>(x: &[[f64; D]]) -> [f64; D] {
    let mut c = [0.0; D];
    for p in x {
        for a in 0..D {
            c[a] += p[a];
        }
    }
    c.map(|v| v / x.len().max(1) as f64)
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
    /// `(u^n + u^{n+1}) / 2` during a step: interpolation is linear, so one interpolation
    /// of the mean field replaces two of the fields.
    u_mean: Vec<Vec<f64>>,
    time: f64,
    step: u64,
    /// The implicit coupling's solver, when the coupling is not the explicit rule.
    implicit: Option<Box<ImplicitCoupling<D>>>,
    /// Whole cells the box has been shifted by along each axis
    /// ([`Simulation::shift_cells`]): a position in the lab is the box's plus this times h.
    shift: [i64; D],
    /// A frame that follows the structure: where the centroid of its nodes started, in
    /// the box ([`Simulation::follow_from_here`]).
    follow: Option<[f64; D]>,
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
            u_mean: grid.zeros_vector(),
            time: 0.0,
            step: 0,
            implicit: None,
            shift: [0; D],
            follow: None,
        };
        sim.refresh_node_velocity();
        sim
    }

    /// Moves the box `cells` whole cells along periodic axis `axis` (a frame that follows
    /// the structure): the fluid's fields are relabelled and every position moves by
    /// `−cells h`, exactly what the flow looks like from the moved box; nothing is
    /// interpolated. The shifts add up in [`Simulation::shift`].
    pub fn shift_cells(&mut self, axis: usize, cells: i64) {
        if cells == 0 {
            return;
        }
        self.fluid.shift_cells(axis, cells);
        let delta = -(cells as f64) * self.fluid.grid().h()[axis];
        for x in self.x.iter_mut().chain(self.x_half.iter_mut()) {
            x[axis] += delta;
        }
        let mut d = [0.0; D];
        d[axis] = delta;
        self.structure.translate(d);
        self.shift[axis] += cells;
        self.invalidate_implicit();
    }

    /// From now on, after every step, moves the box by the whole cells the centroid of the
    /// nodes has drifted from where it is now, along every periodic axis (a frame that
    /// follows the structure; [`Simulation::shift_cells`]).
    pub fn follow_from_here(&mut self) {
        self.follow = Some(centroid(&self.x));
    }

    fn follow_step(&mut self) {
        let Some(anchor) = self.follow else {
            return;
        };
        let c = centroid(&self.x);
        let h = self.fluid.grid().h();
        let mirror = self.fluid.grid().mirror();
        for a in 0..D {
            let cells = ((c[a] - anchor[a]) / h[a]).trunc() as i64;
            if !mirror[a] && cells != 0 {
                self.shift_cells(a, cells);
            }
        }
    }

    /// Whole cells the box has been shifted by along each axis: lab = box + shift · h.
    pub fn shift(&self) -> [i64; D] {
        self.shift
    }

    /// The lab-frame offset of the box, `shift · h` per axis.
    pub fn offset(&self) -> [f64; D] {
        let h = self.fluid.grid().h();
        std::array::from_fn(|a| self.shift[a] as f64 * h[a])
    }

    /// Sets the accumulated shift (a checkpoint's; the fields and positions it restores
    /// are the shifted box's).
    pub(crate) fn set_shift(&mut self, shift: [i64; D]) {
        self.shift = shift;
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

    /// The structure, mutably: for measurements that drive its parts one at a time (the
    /// benchmarks); changing it between steps changes the run.
    pub fn structure_mut(&mut self) -> &mut S {
        &mut self.structure
    }

    /// Node positions `X^n`.
    pub fn positions(&self) -> &[[f64; D]] {
        &self.x
    }

    /// Node velocities: `U^n = R[X^n] u^n` under the explicit rule; under an implicit
    /// coupling the markers' velocity over the last step, `(X^n − X^{n−1}) / Δt` (`U^0`
    /// before the first step). A θ = ½ step's end-point fluid velocity carries the stiff
    /// modes' undamped step-to-step alternation (its trapezoidal force), which the markers,
    /// moved by the step's mean velocity, never follow; the predictor and the observers
    /// read this velocity so that the alternation reaches neither.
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

    /// Replaces time, step count, positions, the fluid state and, under an implicit
    /// coupling, the node velocities of [`Simulation::node_velocities`] (used by
    /// checkpoints; without them the velocities are interpolated afresh).
    pub(crate) fn restore_raw(
        &mut self,
        time: f64,
        step: u64,
        x: Vec<[f64; D]>,
        fluid: crate::fluid::FluidState,
        velocities: Option<Vec<[f64; D]>>,
    ) {
        assert_eq!(x.len(), self.x.len());
        self.time = time;
        self.step = step;
        self.x = x;
        self.fluid.restore(fluid);
        match velocities {
            Some(v) if self.implicit.is_some() => {
                assert_eq!(v.len(), self.vel.len());
                self.vel = v;
            }
            _ => self.refresh_node_velocity(),
        }
        self.invalidate_implicit();
    }

    /// Recomputes the node velocities the next predictor reads, after something the
    /// interpolation depends on changed (a restored quadrature rule).
    pub(crate) fn refresh_node_velocity(&mut self) {
        let grid = self.fluid.grid().clone();
        self.structure
            .interpolate_velocity(&grid, self.fluid.velocity(), &self.x, &mut self.vel);
    }

    /// One step of the coupling in use (the explicit midpoint rule unless
    /// [`Simulation::set_coupling`] chose an implicit one); `Err` if the state afterwards
    /// is not fit to go on.
    pub fn step(&mut self) -> Result<(), Diverged> {
        if self.implicit.is_some() {
            let solved = self.step_implicit();
            return self.finish_step(solved);
        }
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
        for (m, u) in self.u_mean.iter_mut().zip(self.fluid.velocity()) {
            m.copy_from_slice(u);
        }
        self.fluid.step(dt);
        for (m, u) in self.u_mean.iter_mut().zip(self.fluid.velocity()) {
            for (a, b) in m.iter_mut().zip(u) {
                *a = 0.5 * (*a + b);
            }
        }
        self.structure
            .interpolate_velocity(&grid, &self.u_mean, &self.x_half, &mut self.vel_half);
        for (x, v) in self.x.iter_mut().zip(&self.vel_half) {
            for d in 0..D {
                x[d] += dt * v[d];
            }
        }
        self.finish_step(Ok(()))
    }

    /// Node velocities, clock and guard after a step's positions and fluid are done.
    fn finish_step(&mut self, solved: Result<(), Divergence>) -> Result<(), Diverged> {
        let dt = self.params.dt;
        let at = |reason, sim: &Self| Diverged {
            reason,
            step: sim.step,
            time: sim.time,
        };
        if let Err(reason) = solved {
            // The step did not complete: the clock stays where it was.
            return Err(at(reason, self));
        }
        if self.implicit.is_none() {
            self.refresh_node_velocity();
        }
        self.time += dt;
        self.step += 1;
        self.check().map_err(|reason| at(reason, self))?;
        self.follow_step();
        Ok(())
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
                if self.step.is_multiple_of(o.interval().max(1)) {
                    o.observe(self);
                }
            }
        }
        Ok(())
    }
}

/// The time-step limits of a run.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct DtEstimate {
    /// Largest step the explicit structure coupling tolerates (`2/ω_max`).
    pub structural: f64,
    /// `cfl · h / speed` for the expected peak speed.
    pub advective: f64,
    /// The largest coupled frequency `ω_max` found.
    pub omega_max: f64,
}

impl DtEstimate {
    /// The limits for the largest coupled frequency `omega_max` on a grid of smallest
    /// spacing `h_min`, at an expected peak `speed` and Courant number `cfl`.
    pub fn new(omega_max: f64, h_min: f64, speed: f64, cfl: f64) -> DtEstimate {
        DtEstimate {
            structural: if omega_max > 0.0 {
                STRUCTURAL_SAFETY * 2.0 / omega_max
            } else {
                f64::INFINITY
            },
            advective: if speed > 0.0 {
                cfl * h_min / speed
            } else {
                f64::INFINITY
            },
            omega_max,
        }
    }

    /// The binding limit.
    pub fn limit(&self) -> f64 {
        self.structural.min(self.advective)
    }
}

/// Fraction of `2/ω_max` that the structural estimate returns: the measured stability
/// boundary lies at 0.75–1.5 times `2/ω_max`, so the estimate sits 1–2× below it.
pub const STRUCTURAL_SAFETY: f64 = 0.75;

/// Power iterations of the stable-step estimate (converged to 3 digits by 40 on fibres).
pub const POWER_ITERATIONS: usize = 60;

/// A deterministic start vector for power iterations.
fn start_vector<const D: usize>(n: usize) -> Vec<[f64; D]> {
    let mut s = 0x9E37_79B9_7F4A_7C15u64;
    (0..n)
        .map(|_| {
            std::array::from_fn(|_| {
                s ^= s << 13;
                s ^= s >> 7;
                s ^= s << 17;
                (s >> 11) as f64 / (1u64 << 53) as f64 - 0.5
            })
        })
        .collect()
}

impl<S: Immersed<D>, const D: usize> Simulation<S, D> {
    /// Sets the time step (e.g. after [`Simulation::estimate_dt`]).
    pub fn set_dt(&mut self, dt: f64) {
        self.params.dt = dt;
    }

    /// Estimates the largest stable step at the current configuration.
    ///
    /// The explicit midpoint rule couples structure and fluid like `X'' = −A X` with
    /// `A v = −R P S (∂F/∂X) v / ρ`: a nodal displacement changes the structure's force,
    /// which the fluid (inertia only, `P` the exact projection) turns into an acceleration
    /// that the markers read back. The step map of `x_h = x + Δt/2 u, u⁺ = u − Δt A x_h,
    /// x⁺ = x + Δt (u + u⁺)/2` has trace `2 − Δt²ω²` and determinant 1, so it is stable
    /// for `Δt ω_max ≤ 2`. `ω_max² = λ_max(A)` comes from power iteration with the
    /// structure's own force (central differences) and the fluid's own projection, so it
    /// holds for any structure and any stiffness field. Measured boundaries (fibres with
    /// springs and/or beams, N = 64 and 128, μ = 10⁻⁴ … 1) lie between 0.75 and 1.5 times
    /// `2/ω_max`; viscosity did not move them, so it is left out. The estimate returned is
    /// [`STRUCTURAL_SAFETY`]` · 2/ω_max`. `speed` and `cfl` give the advective limit.
    pub fn estimate_dt(&mut self, speed: f64, cfl: f64) -> DtEstimate {
        self.estimate_dt_at(self.time, speed, cfl)
    }

    /// [`Simulation::estimate_dt`] with the structure's forces taken at time `t`: a
    /// time-dependent force (an active tension) stiffens the structure most at its peak.
    pub fn estimate_dt_at(&mut self, t: f64, speed: f64, cfl: f64) -> DtEstimate {
        let mut work = PowerIteration::new(self);
        let omega_max = work.omega_max(self, t, POWER_ITERATIONS);
        self.dt_estimate_from(omega_max, speed, cfl)
    }

    /// The estimate for a known `ω_max` and expected peak speed.
    pub fn dt_estimate_from(&self, omega_max: f64, speed: f64, cfl: f64) -> DtEstimate {
        DtEstimate::new(omega_max, self.fluid.grid().h_min(), speed, cfl)
    }
}

/// The power iteration behind [`Simulation::estimate_dt`], with its work space and its
/// current vector kept between calls: a run that re-estimates its step as the structure
/// deforms starts each estimate from the last eigenvector, which is already close, so a
/// few iterations do what sixty do from a random start, and nothing is allocated.
#[derive(Clone, Debug)]
pub struct PowerIteration<const D: usize> {
    v: Vec<[f64; D]>,
    av: Vec<[f64; D]>,
    xp: Vec<[f64; D]>,
    xm: Vec<[f64; D]>,
    fp: Vec<Vec<f64>>,
    fm: Vec<Vec<f64>>,
}

impl<const D: usize> PowerIteration<D> {
    /// Work space for `sim`, starting from a deterministic pseudo-random vector.
    pub fn new<S: Immersed<D>>(sim: &Simulation<S, D>) -> Self {
        let n = sim.x.len();
        let grid = sim.fluid.grid();
        PowerIteration {
            v: start_vector::<D>(n),
            av: vec![[0.0; D]; n],
            xp: sim.x.clone(),
            xm: sim.x.clone(),
            fp: grid.zeros_vector(),
            fm: grid.zeros_vector(),
        }
    }

    /// The current vector (a checkpoint stores it so that a resumed run re-estimates
    /// exactly as an uninterrupted one).
    pub fn vector(&self) -> &[[f64; D]] {
        &self.v
    }

    /// Replaces the current vector (restoring a checkpoint); it must have one entry
    /// per node.
    pub fn set_vector(&mut self, v: &[[f64; D]]) {
        assert_eq!(v.len(), self.v.len(), "one entry per node");
        self.v.copy_from_slice(v);
    }

    /// `ω_max = √λ_max(A)` after `iterations` more power iterations with the structure's
    /// forces at time `t` (see [`Simulation::estimate_dt`]).
    pub fn omega_max<S: Immersed<D>>(
        &mut self,
        sim: &mut Simulation<S, D>,
        t: f64,
        iterations: usize,
    ) -> f64 {
        let n = sim.x.len();
        if n == 0 {
            return 0.0;
        }
        let grid = sim.fluid.grid().clone();
        let eps = 1e-6 * grid.h_min();
        let rho = sim.fluid.params().rho;
        let norm = |v: &[[f64; D]]| v.iter().flatten().map(|x| x * x).sum::<f64>().sqrt();
        let mut omega2 = 0.0f64;
        for _ in 0..iterations {
            let nv = norm(&self.v);
            if nv == 0.0 {
                break;
            }
            self.v.iter_mut().flatten().for_each(|x| *x /= nv);
            for q in 0..n {
                for d in 0..D {
                    self.xp[q][d] = sim.x[q][d] + eps * self.v[q][d];
                    self.xm[q][d] = sim.x[q][d] - eps * self.v[q][d];
                }
            }
            for c in self.fp.iter_mut().chain(self.fm.iter_mut()) {
                c.iter_mut().for_each(|x| *x = 0.0);
            }
            sim.structure.spread_force_difference(
                &grid,
                t,
                &sim.x,
                &self.xp,
                &self.xm,
                &mut self.fp,
                &mut self.fm,
            );
            for (a, b) in self.fp.iter_mut().zip(&self.fm) {
                for (x, y) in a.iter_mut().zip(b) {
                    *x = -(*x - y) / (2.0 * eps * rho);
                }
            }
            sim.fluid.project(&mut self.fp);
            sim.structure
                .interpolate_velocity(&grid, &self.fp, &sim.x, &mut self.av);
            // With |v| = 1, |A v| converges to |λ_max|, which is what limits the step.
            omega2 = norm(&self.av);
            std::mem::swap(&mut self.v, &mut self.av);
        }
        omega2.sqrt()
    }
}

impl<S: Immersed<D>, const D: usize> Simulation<S, D> {
    /// Chooses how the structure's force is coupled to the fluid. An implicit coupling
    /// needs a structure that offers its stiffness ([`Immersed::implicit_forces`]).
    pub fn set_coupling(
        &mut self,
        coupling: Coupling,
        settings: ImplicitSettings,
    ) -> Result<(), String> {
        self.implicit = match coupling {
            Coupling::Explicit => None,
            _ => Some(Box::new(ImplicitCoupling::new(
                coupling,
                settings,
                &self.x,
                &mut self.structure,
                self.fluid.grid(),
            )?)),
        };
        Ok(())
    }

    /// The coupling in use.
    pub fn coupling(&self) -> Coupling {
        self.implicit
            .as_ref()
            .map_or(Coupling::Explicit, |c| c.coupling())
    }

    /// The implicit solver's work so far, if the coupling is implicit.
    pub fn implicit_stats(&self) -> Option<ImplicitStats> {
        self.implicit.as_ref().map(|c| c.stats())
    }

    /// Replaces the implicit solver's work counters (restoring a checkpoint, so that a
    /// resumed run reports what an uninterrupted one would).
    pub fn set_implicit_stats(&mut self, stats: ImplicitStats) {
        if let Some(c) = self.implicit.as_mut() {
            c.set_stats(stats);
        }
    }

    pub(super) fn invalidate_implicit(&mut self) {
        if let Some(c) = self.implicit.as_mut() {
            c.invalidate();
        }
    }

    /// One step of the implicit coupling (see the module documentation).
    pub(super) fn step_implicit(&mut self) -> Result<(), Divergence> {
        let ic = self.implicit.as_mut().expect("implicit coupling set");
        ic.step(StepParts {
            fluid: &mut self.fluid,
            structure: &mut self.structure,
            x: &mut self.x,
            x_half: &mut self.x_half,
            vel: &mut self.vel,
            vel_half: &mut self.vel_half,
            u_mean: &mut self.u_mean,
            time: self.time,
            step: self.step,
            dt: self.params.dt,
        })
    }
}
