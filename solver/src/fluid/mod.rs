//! Incompressible Navier–Stokes on the periodic MAC grid (seed eqs. 2.2.1–2.2.2).
//!
//! One step from `t^n` to `t^{n+1}`:
//!
//! ```text
//! ρ (u* − u^n)/Δt + ρ N^{n+1/2} = μ L (u* + u^n)/2 + f^{n+1/2}
//! u^{n+1} = u* − G (D G)^{-1} D u*
//! ```
//!
//! with `N^{n+1/2} = 3/2 N(u^n) − 1/2 N(u^{n−1})` (Adams–Bashforth; forward Euler on the
//! first step), `N` the conservative centred MAC convection term `∇·(u u)` (it sums to zero
//! over the box, so the total momentum changes only through the net body force; centred by
//! default, upwinded with [`Advection::Cui`]), `L` the
//! standard 2d+1 point Laplacian, `D` the face-to-centre divergence and `G` the
//! centre-to-face gradient. On a periodic box every one of these operators is diagonal in
//! Fourier space, so the Crank–Nicolson solve and the projection are exact: one forward
//! and one inverse FFT per velocity component per step, nothing iterative. Pressure has
//! mean zero.
//!
//! The folder holds what the solver is built of: [`grid`] (the MAC layout, periodic or
//! mirror axes), [`fft`] and [`mirror_fft`] (the transforms that make the solves exact),
//! the momentum sweep (`momentum_rhs`, centred or CUI, over `planes`), and [`fringe`], the
//! slab that brings the far field to rest.

pub mod fft;
pub mod fringe;
pub mod grid;
pub mod mirror_fft;
mod momentum_rhs;
mod planes;

use crate::fluid::fft::PeriodicFft;
use crate::fluid::fringe::Fringe;
use crate::fluid::grid::Grid;
use crate::fluid::mirror_fft::MirrorFft;
use crate::fluid::momentum_rhs::{sweep, sweep_cui, Outputs, RhsCoeffs};
use crate::fluid::planes::{for_planes, tasks_for, PlaneSlices};
use rustfft::num_complex::Complex64;
use serde::{Deserialize, Serialize};

/// How the convection term `∇·(u u)` is discretised (see `crate::fluid::momentum_rhs`). Both are
/// in conservative flux form with the centred average as advecting velocity and
/// Adams–Bashforth in time, and both conserve the total momentum.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Advection {
    /// The centred MAC (Harlow–Welch) form: second order, no numerical dissipation; at
    /// cell Reynolds numbers `|u| h/ν` well above 2 it makes grid-scale wiggles.
    #[default]
    #[serde(alias = "centered")]
    Centred,
    /// Upwinded: the advected velocity at each face is reconstructed from the upwind side
    /// by IBAMR's CUI limiter (cubic upwind interpolation, Waterson & Deconinck 1995),
    /// third order for cell averages where the data are smooth and monotone, first-order
    /// upwind at extrema and fronts. With the centred advecting velocity, the convection
    /// term is second order on smooth flows (measured: `jellybatch verify taylor-green`,
    /// `abc-flow`); its dissipation is where the flow is under-resolved.
    Cui,
}

impl Advection {
    /// Whether this is the default (centred), left out of serialised parameters.
    pub fn is_centred(&self) -> bool {
        *self == Advection::Centred
    }
}

/// Physical parameters of the fluid.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FluidParams {
    /// Density ρ.
    pub rho: f64,
    /// Dynamic viscosity μ.
    pub mu: f64,
    /// Whether the convection term is included (off gives the unsteady Stokes equations).
    pub convection: bool,
    /// The discretisation of the convection term. Left out of the JSON form while
    /// centred, so that parameters serialised before it existed keep their identity.
    #[serde(default, skip_serializing_if = "Advection::is_centred")]
    pub advection: Advection,
}

impl FluidParams {
    /// Navier–Stokes (convection on, centred) with density `rho` and viscosity `mu`.
    pub fn new(rho: f64, mu: f64) -> Self {
        FluidParams {
            rho,
            mu,
            convection: true,
            advection: Advection::Centred,
        }
    }

    /// The same parameters with the convection term discretised by `advection`.
    pub fn with_advection(mut self, advection: Advection) -> Self {
        self.advection = advection;
        self
    }

    /// Checks that ρ > 0 and μ ≥ 0 are finite.
    pub fn validate(&self) -> Result<(), String> {
        if !(self.rho.is_finite() && self.rho > 0.0) {
            return Err(format!("density must be positive, got {}", self.rho));
        }
        if !(self.mu.is_finite() && self.mu >= 0.0) {
            return Err(format!("viscosity must be non-negative, got {}", self.mu));
        }
        Ok(())
    }
}

/// The part of the fluid state that a checkpoint must hold to resume bit for bit.
#[derive(Clone, Debug, PartialEq)]
pub struct FluidState {
    /// Face velocities, one array per component.
    pub u: Vec<Vec<f64>>,
    /// Convection term of the previous step (for Adams–Bashforth).
    pub conv_prev: Vec<Vec<f64>>,
    /// Whether `conv_prev` holds a real previous step.
    pub have_prev: bool,
    /// The step that produced `conv_prev` (the Adams–Bashforth weights depend on the
    /// ratio of the current step to it).
    pub dt_prev: f64,
}

/// Diagonal symbols of the discrete operators along one axis, per wave number index.
struct AxisSymbols {
    /// Eigenvalue of the 1D second difference, `−(2 − 2 cos θ)/h²`.
    lap: Vec<f64>,
    /// Symbol of the forward difference face → centre, `(e^{iθ} − 1)/h`.
    div: Vec<Complex64>,
}

impl AxisSymbols {
    /// A mirror axis of `n` cells: sine and cosine modes `m < n` (see
    /// [`crate::fluid::mirror_fft`]), with the real symbol `d_m = 2 sin(π m / 2n) / h` of the
    /// face → centre difference and `−d_m²` of the second difference.
    fn mirror(n: usize, h: f64) -> Self {
        let d = |m: usize| 2.0 * (std::f64::consts::PI * m as f64 / (2 * n) as f64).sin() / h;
        AxisSymbols {
            lap: (0..n).map(|m| -d(m) * d(m)).collect(),
            div: (0..n).map(|m| Complex64::new(d(m), 0.0)).collect(),
        }
    }

    fn new(n: usize, h: f64, count: usize) -> Self {
        let theta = |m: usize| 2.0 * std::f64::consts::PI * m as f64 / n as f64;
        AxisSymbols {
            lap: (0..count)
                .map(|m| -(2.0 - 2.0 * theta(m).cos()) / (h * h))
                .collect(),
            div: (0..count)
                .map(|m| (Complex64::from_polar(1.0, theta(m)) - 1.0) / h)
                .collect(),
        }
    }
}

/// The transforms that diagonalise the operators: Fourier on a periodic box, Fourier and
/// cosine/sine series on a box with mirror axes.
enum Transform {
    Periodic(PeriodicFft),
    Mirror(Box<MirrorFft>),
}

impl Transform {
    /// The spectrum's shape, x fastest.
    fn shape(&self) -> [usize; 3] {
        match self {
            Transform::Periodic(f) => f.shape(),
            Transform::Mirror(f) => f.shape(),
        }
    }

    fn zeros_spectrum(&self) -> Vec<Complex64> {
        match self {
            Transform::Periodic(f) => f.zeros_spectrum(),
            Transform::Mirror(f) => f.zeros_spectrum(),
        }
    }

    /// Forward transform of component `comp` of a face field (`None`: a cell field).
    fn forward(&mut self, real: &mut [f64], spec: &mut [Complex64], comp: Option<usize>) {
        match self {
            Transform::Periodic(f) => f.forward(real, spec),
            Transform::Mirror(f) => f.forward(real, spec, comp),
        }
    }

    fn inverse(&mut self, spec: &mut [Complex64], real: &mut [f64], comp: Option<usize>) {
        match self {
            Transform::Periodic(f) => f.inverse(spec, real),
            Transform::Mirror(f) => f.inverse(spec, real, comp),
        }
    }
}

/// The Navier–Stokes integrator with its state and preallocated work space.
pub struct FluidSolver {
    grid: Grid,
    params: FluidParams,
    fft: Transform,
    symbols: [AxisSymbols; 3],
    u: Vec<Vec<f64>>,
    force: Vec<Vec<f64>>,
    conv_prev: Vec<Vec<f64>>,
    have_prev: bool,
    dt_prev: f64,
    rhs: Vec<Vec<f64>>,
    spec: Vec<Vec<Complex64>>,
    pressure: Option<(Vec<Complex64>, Vec<f64>)>,
    /// Work space for the pressure of [`FluidSolver::add_force_response`].
    pressure_increment: Option<(Vec<Complex64>, Vec<f64>)>,
    max_speed: [f64; 3],
    finite: bool,
    fringe: Option<FringeForcing>,
}

/// A fringe ([`crate::fluid::fringe`]) with its decay factors for the step they were made for.
struct FringeForcing {
    fringe: Fringe,
    dt: f64,
    faces: Vec<f64>,
    centres: Vec<f64>,
    /// What it took in the last step alone.
    last_step: FringeTaken,
}

/// What a fringe took out of the fluid over some steps (ρ included, whole cells of the box).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct FringeTaken {
    /// Momentum along the last axis, `∫∫ ρ (1 − e^{−λΔt})/Δt · u dV dt`. In a periodic box
    /// every plane across that axis carries the same flux, so this is the mean flow's
    /// share only: zero for a body's own wake.
    pub momentum: f64,
    /// The same over the fluid moving toward lower coordinates only (`u < 0` along the
    /// last axis): the momentum of a downward jet the fringe brings to rest (≤ 0).
    pub downward_momentum: f64,
    /// Kinetic energy, `∫∫ ρ (1 − e^{−λΔt})/Δt · |u|² dV dt` (the work of the fringe's
    /// force at the step's start, with the sign that makes it ≥ 0).
    pub energy: f64,
}

impl FluidSolver {
    /// A fluid at rest on `grid`.
    pub fn new(grid: &Grid, params: FluidParams) -> Self {
        let fft = if grid.has_mirror() {
            Transform::Mirror(Box::new(MirrorFft::new(grid)))
        } else {
            Transform::Periodic(PeriodicFft::new(grid))
        };
        let n = grid.n();
        let h = grid.h();
        let counts = fft.shape();
        let mirror = grid.mirror();
        let symbols = [0, 1, 2].map(|a| {
            if mirror[a] {
                AxisSymbols::mirror(n[a], h[a])
            } else {
                AxisSymbols::new(n[a], h[a], counts[a])
            }
        });
        let spec = (0..grid.dim()).map(|_| fft.zeros_spectrum()).collect();
        FluidSolver {
            grid: grid.clone(),
            params,
            symbols,
            u: grid.zeros_vector(),
            force: grid.zeros_vector(),
            conv_prev: grid.zeros_vector(),
            have_prev: false,
            dt_prev: 0.0,
            rhs: grid.zeros_vector(),
            spec,
            fft,
            pressure: None,
            pressure_increment: None,
            max_speed: [0.0; 3],
            finite: true,
            fringe: None,
        }
    }

    /// Relaxes the velocity toward rest in `fringe`'s slab of the last axis from the next
    /// step on (`None`: no fringe).
    pub fn set_fringe(&mut self, fringe: Option<Fringe>) {
        self.fringe = fringe.map(|fringe| FringeForcing {
            fringe,
            dt: f64::NAN,
            faces: Vec::new(),
            centres: Vec::new(),
            last_step: FringeTaken::default(),
        });
    }

    /// What the fringe took out of the fluid in the last step alone (`None` without a
    /// fringe). A run that wants the total sums these, step by step; the fluid keeps no
    /// running count, so there is nothing to reset or to checkpoint.
    pub fn fringe_last_step(&self) -> Option<FringeTaken> {
        self.fringe.as_ref().map(|f| f.last_step)
    }

    /// Relabels every field by `cells` whole cells along periodic axis `axis`: the value
    /// at cell `i` becomes the one at `i + cells` (wrapping), which is the flow seen from
    /// a box moved `cells` cells along the axis. Exact: nothing is interpolated.
    pub fn shift_cells(&mut self, axis: usize, cells: i64) {
        assert!(
            axis < self.grid.dim() && !self.grid.mirror()[axis],
            "a shift needs a periodic axis"
        );
        let n = self.grid.n();
        let k = cells.rem_euclid(n[axis] as i64) as usize;
        if k == 0 {
            return;
        }
        // Along axis a the field is a sequence of runs of `stride` values, `n[a]` of them
        // per block; rotating each block by `k` runs is the shift.
        let stride: usize = n[..axis].iter().product();
        let block = stride * n[axis];
        let rotate = |v: &mut [f64]| {
            for b in v.chunks_mut(block) {
                b.rotate_left(k * stride);
            }
        };
        for d in 0..self.grid.dim() {
            rotate(&mut self.u[d]);
            rotate(&mut self.conv_prev[d]);
            rotate(&mut self.force[d]);
        }
        if let Some((_, p)) = self.pressure.as_mut() {
            rotate(p);
        }
    }

    /// Adds the fringe's force `−ρ (1 − e^{−λΔt})/Δt · u^n` to the body force.
    fn add_fringe_force(&mut self, dt: f64) {
        let Some(fr) = self.fringe.as_mut() else {
            return;
        };
        let dim = self.grid.dim();
        let last = dim - 1;
        let n = self.grid.n()[last];
        if fr.dt != dt {
            let h = self.grid.h()[last];
            (fr.faces, fr.centres) = fr.fringe.factors(n, h, self.params.rho, dt);
            fr.dt = dt;
        }
        let plane = self.grid.cells() / n;
        let vol = self.grid.cell_volume();
        let mut step = FringeTaken::default();
        for d in 0..dim {
            let factors = if d == last { &fr.faces } else { &fr.centres };
            let (u, f) = (&self.u[d], &mut self.force[d]);
            for (k, &c) in factors.iter().enumerate() {
                if c == 0.0 {
                    continue;
                }
                let range = k * plane..(k + 1) * plane;
                let (mut sum, mut down, mut sq) = (0.0, 0.0, 0.0);
                for (fv, &uv) in f[range.clone()].iter_mut().zip(&u[range]) {
                    *fv -= c * uv;
                    sum += uv;
                    down += uv.min(0.0);
                    sq += uv * uv;
                }
                let w = c * vol * dt;
                step.energy += w * sq;
                if d == last {
                    step.momentum += w * sum;
                    step.downward_momentum += w * down;
                }
            }
        }
        fr.last_step = step;
    }

    /// The grid.
    pub fn grid(&self) -> &Grid {
        &self.grid
    }

    /// The fluid parameters.
    pub fn params(&self) -> &FluidParams {
        &self.params
    }

    /// Face velocities, one array per component.
    pub fn velocity(&self) -> &[Vec<f64>] {
        &self.u
    }

    /// Sets the velocity (e.g. an initial condition) and forgets the convection history.
    pub fn set_velocity(&mut self, u: Vec<Vec<f64>>) {
        assert_eq!(u.len(), self.grid.dim());
        assert!(u.iter().all(|c| c.len() == self.grid.cells()));
        self.u = u;
        self.have_prev = false;
        self.update_speed();
    }

    /// The body force of the next step, one array per component. Spread into it before
    /// calling [`FluidSolver::step`]; the step consumes it and leaves it zeroed.
    pub fn force_mut(&mut self) -> &mut [Vec<f64>] {
        &mut self.force
    }

    /// The body force accumulated for the next step.
    pub fn force(&self) -> &[Vec<f64>] {
        &self.force
    }

    /// Computes the pressure every step from now on (one more inverse FFT per step).
    pub fn enable_pressure(&mut self) {
        if self.pressure.is_none() {
            self.pressure = Some((self.fft.zeros_spectrum(), self.grid.zeros()));
            self.pressure_increment = Some((self.fft.zeros_spectrum(), self.grid.zeros()));
        }
    }

    /// The mean-zero cell-centred pressure of the last step, if enabled: the pressure of
    /// the time-discrete momentum equation (not smoothed by the Crank–Nicolson factor).
    pub fn pressure(&self) -> Option<&[f64]> {
        self.pressure.as_ref().map(|(_, p)| p.as_slice())
    }

    /// Largest |u_d| per component after the last step or `set_velocity`.
    pub fn max_speed(&self) -> [f64; 3] {
        self.max_speed
    }

    /// Whether every velocity value is finite.
    pub fn is_finite(&self) -> bool {
        self.finite
    }

    /// Kinetic energy `ρ/2 Σ |u|² h^d`.
    pub fn kinetic_energy(&self) -> f64 {
        let sum: f64 = self.u.iter().flatten().map(|v| v * v).sum();
        0.5 * self.params.rho * sum * self.grid.cell_volume()
    }

    /// Total momentum `ρ Σ u h^d` per component.
    pub fn momentum(&self) -> [f64; 3] {
        let mut m = [0.0; 3];
        for (d, c) in self.u.iter().enumerate() {
            m[d] = self.params.rho * c.iter().sum::<f64>() * self.grid.cell_volume();
        }
        m
    }

    /// The discrete divergence at cell centres (for checks; allocates).
    pub fn divergence(&self) -> Vec<f64> {
        let n = self.grid.n();
        let h = self.grid.h();
        let mut div = self.grid.zeros();
        for k in 0..n[2] {
            for j in 0..n[1] {
                for i in 0..n[0] {
                    let idx = [i, j, k];
                    let mut s = 0.0;
                    for a in 0..self.grid.dim() {
                        let mut p = idx;
                        p[a] = (p[a] + 1) % n[a];
                        s += (self.u[a][self.grid.index(p[0], p[1], p[2])]
                            - self.u[a][self.grid.index(i, j, k)])
                            / h[a];
                    }
                    div[self.grid.index(i, j, k)] = s;
                }
            }
        }
        div
    }

    /// A copy of the state a checkpoint needs.
    pub fn state(&self) -> FluidState {
        FluidState {
            u: self.u.clone(),
            conv_prev: self.conv_prev.clone(),
            have_prev: self.have_prev,
            dt_prev: self.dt_prev,
        }
    }

    /// Restores a state taken by [`FluidSolver::state`].
    pub fn restore(&mut self, s: FluidState) {
        assert_eq!(s.u.len(), self.grid.dim());
        self.u = s.u;
        self.conv_prev = s.conv_prev;
        self.have_prev = s.have_prev;
        self.dt_prev = s.dt_prev;
        self.update_speed();
    }

    /// Advances the velocity by `dt` with the body force in [`FluidSolver::force_mut`],
    /// which is zeroed on return.
    pub fn step(&mut self, dt: f64) {
        self.add_fringe_force(dt);
        self.explicit_rhs(dt);
        for d in 0..self.grid.dim() {
            self.fft
                .forward(&mut self.rhs[d], &mut self.spec[d], Some(d));
        }
        self.solve_in_fourier_space(dt);
        for d in 0..self.grid.dim() {
            self.fft.inverse(&mut self.spec[d], &mut self.u[d], Some(d));
        }
        if let Some((pspec, p)) = self.pressure.as_mut() {
            self.fft.inverse(pspec, p, None);
        }
        self.have_prev = self.params.convection;
        self.dt_prev = dt;
        self.update_speed();
    }

    fn update_speed(&mut self) {
        let u = &self.u;
        let speed = |d: usize| max_abs_and_finite(&u[d]);
        let s: [(f64, bool); 3] = if self.grid.dim() == 3 && tasks_for(3) > 1 {
            let (a, (b, c)) = rayon::join(|| speed(0), || rayon::join(|| speed(1), || speed(2)));
            [a, b, c]
        } else {
            std::array::from_fn(|d| {
                if d < self.grid.dim() {
                    speed(d)
                } else {
                    (0.0, true)
                }
            })
        };
        self.max_speed = s.map(|(m, _)| m);
        self.finite = s.iter().all(|&(_, f)| f);
    }

    /// The explicit right-hand side of every component (see [`crate::fluid::momentum_rhs`]).
    fn explicit_rhs(&mut self, dt: f64) {
        let h = self.grid.h();
        // Adams–Bashforth extrapolation of the convection term to t + dt/2 over steps of
        // any length: N(u^n) + (dt/2)(N(u^n) − N(u^{n−1}))/dt_prev. A constant step gives
        // the familiar 3/2, −1/2.
        let (w_now, w_prev) = if self.have_prev && self.dt_prev > 0.0 {
            let r = dt / self.dt_prev;
            (1.0 + 0.5 * r, -0.5 * r)
        } else {
            (1.0, 0.0)
        };
        let c = RhsCoeffs {
            dt_rho: dt / self.params.rho,
            rho: self.params.rho,
            half_nu_dt: 0.5 * self.params.mu / self.params.rho * dt,
            w_now,
            w_prev,
            convection: self.params.convection,
            inv_h: h.map(|x| 1.0 / x),
            inv_h2: h.map(|x| 1.0 / (x * x)),
            mirror: self.grid.mirror(),
        };
        let n = self.grid.n();
        let mut arrays: [&mut [f64]; 9] = Default::default();
        let outputs = [&mut self.force, &mut self.conv_prev, &mut self.rhs];
        for (set, field) in outputs.into_iter().enumerate() {
            for (d, a) in field.iter_mut().enumerate() {
                arrays[3 * set + d] = &mut a[..];
            }
        }
        let out = Outputs {
            arrays,
            k0: 0,
            planes: n[2],
        };
        let u = &self.u;
        let tasks = tasks_for(n[2]);
        let plane = n[0] * n[1];
        match (self.grid.dim(), self.params.advection) {
            (2, Advection::Cui) if c.convection => sweep_cui::<2>(n, u, out, &c),
            (2, _) => sweep::<2>(n, u, out, &c),
            (_, Advection::Cui) if c.convection => {
                for_planes(out, plane, tasks, &|o| sweep_cui::<3>(n, u, o, &c))
            }
            _ => for_planes(out, plane, tasks, &|o| sweep::<3>(n, u, o, &c)),
        }
    }

    /// Replaces `field` (one array per component) by its divergence-free part `P field`
    /// (for the stable-step estimate; not part of a time step).
    pub fn project(&mut self, field: &mut [Vec<f64>]) {
        for (d, c) in field.iter_mut().enumerate() {
            self.rhs[d].copy_from_slice(c);
            self.fft
                .forward(&mut self.rhs[d], &mut self.spec[d], Some(d));
        }
        let saved = self.pressure.take();
        self.solve_in_fourier_space(0.0);
        self.pressure = saved;
        for (d, c) in field.iter_mut().enumerate() {
            self.fft.inverse(&mut self.spec[d], c, Some(d));
        }
    }

    /// Replaces the force `field` (a density, one array per component) by the velocity
    /// change it causes in one step of `dt`: `(Δt/ρ) (I − νΔt/2 L)⁻¹ P field`. The step is
    /// linear in its force, so this is what [`FluidSolver::step`] adds for it; the
    /// implicit coupling applies it to the part of the force it solves for.
    pub fn force_response(&mut self, field: &mut [Vec<f64>], dt: f64) {
        let scale = dt / self.params.rho;
        for (d, c) in field.iter_mut().enumerate() {
            for (r, v) in self.rhs[d].iter_mut().zip(c.iter()) {
                *r = scale * v;
            }
            self.fft
                .forward(&mut self.rhs[d], &mut self.spec[d], Some(d));
        }
        let saved = self.pressure.take();
        self.solve_in_fourier_space(dt);
        self.pressure = saved;
        for (d, c) in field.iter_mut().enumerate() {
            self.fft.inverse(&mut self.spec[d], c, Some(d));
        }
    }

    /// Adds the response to the force in [`FluidSolver::force_mut`] (see
    /// [`FluidSolver::force_response`]) to the velocity of the last step, and zeroes the
    /// force: a correction of that step by a force found after it. With the pressure
    /// enabled, the pressure that force carries is added too.
    pub fn add_force_response(&mut self, dt: f64) {
        let scale = dt / self.params.rho;
        for d in 0..self.grid.dim() {
            for (r, f) in self.rhs[d].iter_mut().zip(self.force[d].iter_mut()) {
                *r = scale * *f;
                *f = 0.0;
            }
            self.fft
                .forward(&mut self.rhs[d], &mut self.spec[d], Some(d));
        }
        // The pressure spectrum of the correction goes to a buffer of its own.
        let main = self.pressure.take();
        let with_pressure = main.is_some();
        if with_pressure {
            self.pressure = self.pressure_increment.take();
        }
        self.solve_in_fourier_space(dt);
        for d in 0..self.grid.dim() {
            self.fft
                .inverse(&mut self.spec[d], &mut self.rhs[d], Some(d));
            for (u, r) in self.u[d].iter_mut().zip(&self.rhs[d]) {
                *u += r;
            }
        }
        if with_pressure {
            if let Some((ispec, inc)) = self.pressure.as_mut() {
                self.fft.inverse(ispec, inc, None);
            }
            self.pressure_increment = self.pressure.take();
        }
        self.pressure = main;
        if let (Some((_, p)), Some((_, inc))) =
            (self.pressure.as_mut(), self.pressure_increment.as_ref())
        {
            for (a, b) in p.iter_mut().zip(inc) {
                *a += b;
            }
        }
        self.update_speed();
    }

    /// Crank–Nicolson solve and exact projection, mode by mode, one spectrum row at a time
    /// (planes shared among the pool's threads: every mode is independent).
    fn solve_in_fourier_space(&mut self, dt: f64) {
        let dim = self.grid.dim();
        let [nxh, ny, nz] = self.fft.shape();
        let half_nu_dt = 0.5 * self.params.mu / self.params.rho * dt;
        let p_scale = if dt > 0.0 { self.params.rho / dt } else { 0.0 };
        let [sx, sy, sz] = &self.symbols;
        let mut arrays: [&mut [Complex64]; 4] = Default::default();
        for (d, s) in self.spec.iter_mut().enumerate() {
            arrays[d] = &mut s[..];
        }
        if let Some((s, _)) = self.pressure.as_mut() {
            arrays[3] = &mut s[..];
        }
        let planes = PlaneSlices {
            arrays,
            k0: 0,
            planes: nz,
        };
        let (lap_x, div_x) = (&sx.lap[..nxh], &sx.div[..nxh]);
        let body = |p: PlaneSlices<'_, Complex64, 4>| {
            let [s0, s1, s2, sp] = p.arrays;
            for k in p.k0..p.k0 + p.planes {
                for j in 0..ny {
                    let base = nxh * (j + ny * (k - p.k0));
                    let lap_yz = sy.lap[j] + if dim == 3 { sz.lap[k] } else { 0.0 };
                    let (dy, dz) = (sy.div[j], sz.div[k]);
                    let r0 = &mut s0[base..base + nxh];
                    let r1 = &mut s1[base..base + nxh];
                    let r2 = if s2.is_empty() {
                        &mut [][..]
                    } else {
                        &mut s2[base..base + nxh]
                    };
                    let rp = if sp.is_empty() {
                        &mut [][..]
                    } else {
                        &mut sp[base..base + nxh]
                    };
                    let row = ProjectRow {
                        lap_x,
                        div_x,
                        lap_yz,
                        dy,
                        dz,
                        half_nu_dt,
                        p_scale,
                    };
                    match (r2.is_empty(), rp.is_empty()) {
                        (true, true) => row.apply::<false, false>(r0, r1, r2, rp),
                        (true, false) => row.apply::<false, true>(r0, r1, r2, rp),
                        (false, true) => row.apply::<true, false>(r0, r1, r2, rp),
                        (false, false) => row.apply::<true, true>(r0, r1, r2, rp),
                    }
                }
            }
        };
        for_planes(planes, nxh * ny, tasks_for(nz), &body);
    }
}

/// The mode-by-mode solve of one spectrum row (fixed y and z wave numbers).
struct ProjectRow<'a> {
    lap_x: &'a [f64],
    div_x: &'a [Complex64],
    lap_yz: f64,
    dy: Complex64,
    dz: Complex64,
    half_nu_dt: f64,
    p_scale: f64,
}

impl ProjectRow<'_> {
    /// `THREE`: a z component exists; `PRESSURE`: store the pressure spectrum.
    #[inline(always)]
    fn apply<const THREE: bool, const PRESSURE: bool>(
        &self,
        r0: &mut [Complex64],
        r1: &mut [Complex64],
        r2: &mut [Complex64],
        rp: &mut [Complex64],
    ) {
        let n = self.lap_x.len();
        let (r0, r1) = (&mut r0[..n], &mut r1[..n]);
        let div_x = &self.div_x[..n];
        for i in 0..n {
            let lap = self.lap_x[i] + self.lap_yz;
            // The explicit half of Crank–Nicolson is in the rhs; λ ≤ 0.
            let inv_a = 1.0 / (1.0 - self.half_nu_dt * lap);
            let inv_lap = if lap != 0.0 { 1.0 / lap } else { 0.0 };
            let dx = div_x[i];
            let a0 = r0[i] * inv_a;
            let a1 = r1[i] * inv_a;
            let mut div = dx * a0 + self.dy * a1;
            let mut a2 = Complex64::new(0.0, 0.0);
            if THREE {
                a2 = r2[i] * inv_a;
                div += self.dz * a2;
            }
            let phi = div * inv_lap;
            // G = −conj(D): the centre-to-face difference.
            r0[i] = a0 + dx.conj() * phi;
            r1[i] = a1 + self.dy.conj() * phi;
            if THREE {
                r2[i] = a2 + self.dz.conj() * phi;
            }
            if PRESSURE {
                // φ projects the velocity already divided by the Crank–Nicolson factor
                // A = 1 − νΔt/2 λ; the pressure of the momentum equation, A û = r̂ − Δt/ρ Ĝp̂,
                // is A times (ρ/Δt) φ. Without A it would be (I − νΔt/2 Δ_h)⁻¹ p: the
                // pressure smoothed over a width that grows with νΔt.
                rp[i] = phi * (self.p_scale / inv_a);
            }
        }
    }
}

/// The largest |v| of `values`, and whether all are finite. Eight independent lanes let
/// this vectorise; a NaN or infinity anywhere makes the lane sums non-finite, which is
/// cheaper than testing every value.
fn max_abs_and_finite(values: &[f64]) -> (f64, bool) {
    let mut m = [0.0f64; 8];
    let mut s = [0.0f64; 8];
    let chunks = values.chunks_exact(8);
    let tail = chunks.remainder();
    for ch in chunks {
        for l in 0..8 {
            let a = ch[l].abs();
            m[l] = if a > m[l] { a } else { m[l] };
            s[l] += ch[l];
        }
    }
    for (l, v) in tail.iter().enumerate() {
        m[l] = m[l].max(v.abs());
        s[l] += v;
    }
    let max = m.iter().cloned().fold(0.0, f64::max);
    (max, s.iter().all(|v| v.is_finite()) && max.is_finite())
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    fn taylor_green(grid: &Grid) -> Vec<Vec<f64>> {
        // Amplitudes 1/s_a, s_a = 2 sin(k_a h_a/2)/h_a, make the field discretely
        // divergence-free on any cell aspect ratio.
        let l = grid.len();
        let h = grid.h();
        let (kx, ky) = (2.0 * PI / l[0], 2.0 * PI / l[1]);
        let sx = 2.0 * (0.5 * kx * h[0]).sin() / h[0];
        let sy = 2.0 * (0.5 * ky * h[1]).sin() / h[1];
        vec![
            grid.sample(Some(0), |x| (kx * x[0]).sin() * (ky * x[1]).cos() / sx),
            grid.sample(Some(1), |x| -(kx * x[0]).cos() * (ky * x[1]).sin() / sy),
        ]
    }

    #[test]
    fn projection_leaves_a_discretely_divergence_free_field() {
        let grid = Grid::new_2d(16, 8, 1.0, 0.5).unwrap();
        let mut fluid = FluidSolver::new(
            &grid,
            FluidParams {
                rho: 1.0,
                mu: 0.1,
                convection: true,
                advection: Advection::Centred,
            },
        );
        // A force with divergence drives a divergence-free flow after the projection.
        let f = grid.sample(Some(0), |x| {
            (2.0 * PI * x[0]).sin() + (4.0 * PI * x[1]).cos()
        });
        fluid.force_mut()[0].copy_from_slice(&f);
        fluid.step(0.01);
        let div = fluid.divergence();
        let max_div = div.iter().cloned().fold(0.0, |a: f64, b| a.max(b.abs()));
        assert!(max_div < 1e-12, "divergence {max_div}");
        assert!(fluid.force()[0].iter().all(|&v| v == 0.0));
        assert!(fluid.max_speed()[0] > 1e-4);
    }

    /// Runs a Taylor–Green vortex plus a shear layer (so that convection is not a pure
    /// gradient) to `t_end` with the given steps.
    fn convected(grid: &Grid, steps: &[f64]) -> Vec<Vec<f64>> {
        let mut fluid = FluidSolver::new(grid, FluidParams::new(1.0, 0.01));
        let mut u = taylor_green(grid);
        let shear = grid.sample(Some(0), |x| 0.5 * (2.0 * PI * x[1]).sin());
        for (a, b) in u[0].iter_mut().zip(&shear) {
            *a += b;
        }
        fluid.set_velocity(u);
        for &dt in steps {
            fluid.step(dt);
        }
        fluid.u
    }

    #[test]
    fn variable_steps_keep_second_order_in_time() {
        // Steps alternating 1.4 Δ and 0.6 Δ: the Adams–Bashforth weights must follow the
        // ratio of consecutive steps, or the scheme drops to first order.
        let grid = Grid::new_2d(32, 32, 1.0, 1.0).unwrap();
        let t_end = 0.25;
        let reference = convected(&grid, &vec![t_end / 2560.0; 2560]);
        let errors: Vec<f64> = [40usize, 80, 160]
            .iter()
            .map(|&m| {
                let d = t_end / m as f64;
                let steps: Vec<f64> = (0..m)
                    .map(|k| if k % 2 == 0 { 1.4 * d } else { 0.6 * d })
                    .collect();
                let u = convected(&grid, &steps);
                u.iter()
                    .zip(&reference)
                    .flat_map(|(a, b)| a.iter().zip(b).map(|(x, y)| (x - y).abs()))
                    .fold(0.0, f64::max)
            })
            .collect();
        for w in errors.windows(2) {
            let order = (w[0] / w[1]).log2();
            assert!(order > 1.8, "orders from errors {errors:?}");
        }
    }

    #[test]
    fn stokes_decay_matches_crank_nicolson_factor() {
        let grid = Grid::new_2d(32, 16, 2.0, 1.0).unwrap();
        let params = FluidParams {
            rho: 2.0,
            mu: 0.05,
            convection: false,
            advection: Advection::Centred,
        };
        let mut fluid = FluidSolver::new(&grid, params.clone());
        let u0 = taylor_green(&grid);
        fluid.set_velocity(u0.clone());
        let dt = 0.02;
        fluid.step(dt);
        let h = grid.h();
        let lam = -(2.0 - 2.0 * (2.0 * PI / 32.0).cos()) / (h[0] * h[0])
            - (2.0 - 2.0 * (2.0 * PI / 16.0).cos()) / (h[1] * h[1]);
        let nu = params.mu / params.rho;
        let g = (1.0 + 0.5 * nu * dt * lam) / (1.0 - 0.5 * nu * dt * lam);
        for d in 0..2 {
            for (a, b) in fluid.velocity()[d].iter().zip(&u0[d]) {
                assert!((a - g * b).abs() < 1e-13);
            }
        }
    }
}
