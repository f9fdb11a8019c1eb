//! Implicit coupling of a stiff structure to the fluid: the step is set by accuracy and
//! the advective CFL, not by the structure's stiffness.
//!
//! A θ-scheme for the structure's elastic force with the Lagrangian operators frozen at
//! the midpoint predictor (Newren, Fogelson, Guy & Kirby 2007; the energy-stable
//! "CN-like" scheme for θ = ½, backward Euler for θ = 1; [`Coupling::Implicit`] is
//! off-centred, θ = 0.55). From `t^n`:
//!
//! 1. `X* = X^n + Δt/2 V^n`, `V^n = (X^n − X^{n−1})/Δt` the markers' velocity over the
//!    step before (`R u^0` at the start); `S = S[X*]`, `J = J[X*]`. The explicit rule's
//!    `R[X^n] u^n` would carry the end-point alternation of the stiff modes (below) into
//!    the operators' positions: at L/32 and the advective step the bell's margin speed
//!    then had a step-to-step roughness of 0.97 against the explicit rule's 0.14;
//! 2. the fluid steps from `u^n` with the known part of the force,
//!    `S[(1 − θ) F(X^n) + F_ext(X*, t^{n+1/2})]`, to `u_a`;
//! 3. `X^{n+1}` solves
//!    `X^{n+1} = X^n + Δt J[(1 − θ) u^n + θ u^{n+1}]`, `u^{n+1} = u_a + R S θ F(X^{n+1})`,
//!    i.e. `X − b − θ²Δt M F(X) = 0` with `b = X^n + Δt J[(1 − θ) u^n + θ u_a]` and
//!    `M = J R S` the Lagrangian mobility of the step ([`crate::coupling::mobility`]), by Newton's
//!    method, each linear system `(I + θ²Δt M K) δ = −r` (`K = ∂²E/∂X²`) by FGMRES
//!    preconditioned with overlapping blocks of nodes (below);
//! 4. the fluid's velocity gets the response to `S θ F(X^{n+1})`.
//!
//! The first few steps of a run use θ = 1 (Rannacher's start, [`ImplicitSettings`]): an
//! impulsive start — a squeezed bell let go — excites stiff modes that θ = ½ does not
//! damp.
//!
//! For θ = ½ and forces linear in `X`, `⟨S F̄, ū⟩ = ⟨F̄, J ū⟩ = −(E^{n+1} − E^n)/Δt`, so
//! kinetic plus elastic energy changes only by viscous dissipation and the explicit
//! convection term, at any Δt. The scheme is second order (midpoint operators, trapezoidal
//! force); θ = 1 is first order and damps the stiff modes instead of keeping them. A
//! stiff mode with `λΔt ≫ 1` keeps its energy under θ = ½ by flipping sign every step
//! (amplification `(1 − λΔt/2)/(1 + λΔt/2) → −1`): the fluid velocity at the step's ends
//! alternates, while the mean of two consecutive ends — what moves the markers — does not.
//! Everything downstream of a step therefore reads the markers' step velocity.
//!
//! A mode that keeps its energy exactly is at the mercy of everything the linear analysis
//! leaves out: the explicit convection, the operators moving with `X*` from step to step,
//! the springs' nonlinearity. On the ch. 3 bell at L/64 and 1/4 or 1/8 of the advective
//! step, θ = ½ ran 7 cycles as well as the explicit rule, then, as the bell swam into its
//! own wake, a mode at the bell's wall grew (fluid speed 4 → 14 beside markers moving at
//! 1.1, peak force 170 → 1000 in 0.35 s) until the CFL guard stopped the run. Off-centring
//! (θ = 0.55: stiff modes shrink by 0.82 a step) ran the same steps cleanly.
//!
//! The preconditioner is restricted additive Schwarz on index blocks of nodes: the
//! stiffness couples neighbours along a fibre and the mobility is largest between nearby
//! nodes, so the stiff part of `I + θ²Δt M K` lives in blocks of consecutive nodes.
//! Each block is factorised with partial pivoting in work space of its own, made at
//! construction.

use crate::coupling::mobility::{LatticeMobility, NodeStencil};
use crate::coupling::{interpolate, spread};
use crate::fluid::grid::Grid;
use crate::fluid::FluidSolver;
use crate::guard::Divergence;
use crate::integrator::krylov::Gmres;
use crate::structure::{Immersed, ImplicitForces};
use nalgebra::DMatrix;
use serde::{Deserialize, Serialize};

/// How the structure's force is coupled to the fluid.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Coupling {
    /// IBAMR's explicit midpoint rule (the reference): the step must resolve the
    /// structure's fastest coupled mode.
    #[default]
    Explicit,
    /// The off-centred scheme, θ = ½ + [`OFF_CENTRING`]: damps the stiff modes that θ = ½
    /// keeps, at a first-order error `ε Δt` small beside the second-order one at the
    /// steps used. The implicit scheme for studies.
    Implicit,
    /// The θ = ½ (Crank–Nicolson-like) scheme: second order and energy-conserving in the
    /// linear analysis, but its stiff modes neither decay nor settle: on the ch. 3 bell at
    /// L/64 they grew once the bell met its wake and stopped two runs (model notes).
    ImplicitCn,
    /// The θ = 1 (backward-Euler) implicit scheme: first order, damps stiff modes.
    ImplicitEuler,
}

/// How far above the tolerance a Newton residual that no longer falls (by half an
/// iteration) is accepted: that is the round-off floor, not a failure to converge.
const STALL_FACTOR: f64 = 100.0;

/// `θ − ½` of [`Coupling::Implicit`]: a stiff mode's amplification per step tends to
/// `−(1 − θ)/θ = −0.82` instead of −1 (semi-implicit atmospheric models off-centre for
/// the same reason); 0.05 ran the ch. 3 bell cleanly where θ = ½ diverged
/// (docs/model-notes.md).
pub const OFF_CENTRING: f64 = 0.05;

impl Coupling {
    /// Whether this is the explicit rule.
    pub fn is_explicit(&self) -> bool {
        *self == Coupling::Explicit
    }

    /// The θ of an implicit scheme.
    pub fn theta(&self) -> Option<f64> {
        match self {
            Coupling::Explicit => None,
            Coupling::Implicit => Some(0.5 + OFF_CENTRING),
            Coupling::ImplicitCn => Some(0.5),
            Coupling::ImplicitEuler => Some(1.0),
        }
    }
}

impl std::fmt::Display for Coupling {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Coupling::Explicit => "explicit",
            Coupling::Implicit => "implicit",
            Coupling::ImplicitCn => "implicit_cn",
            Coupling::ImplicitEuler => "implicit_euler",
        })
    }
}

/// Solver settings of the implicit coupling.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ImplicitSettings {
    /// Newton stops when every component of the position residual is below this
    /// fraction of the grid spacing.
    pub tolerance: f64,
    /// Newton iterations before the step fails.
    pub max_newton: usize,
    /// FGMRES iterations per Newton iteration before the step fails.
    pub max_krylov: usize,
    /// FGMRES restart length.
    pub restart: usize,
    /// Steps at the start of a run taken with θ = 1 whatever the scheme (Rannacher's
    /// start): backward Euler damps the stiff modes an impulsive start excites, which
    /// θ = ½ would carry on at the grid's Nyquist frequency. A fixed number of first-order
    /// steps keeps the scheme second order.
    pub startup_euler_steps: u64,
    /// Nodes per preconditioner block (its core).
    pub block_nodes: usize,
    /// Nodes each block extends past its core on either side.
    pub block_overlap: usize,
}

impl Default for ImplicitSettings {
    fn default() -> Self {
        ImplicitSettings {
            tolerance: 1e-8,
            max_newton: 12,
            max_krylov: 300,
            restart: 60,
            startup_euler_steps: 2,
            block_nodes: 96,
            block_overlap: 24,
        }
    }
}

/// Work of the implicit solve, per step and accumulated.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct ImplicitStats {
    /// Steps taken with the implicit coupling.
    pub steps: u64,
    /// Newton iterations, summed.
    pub newton: u64,
    /// FGMRES iterations, summed.
    pub krylov: u64,
    /// Newton iterations of the last step.
    pub last_newton: usize,
    /// FGMRES iterations of the last step.
    pub last_krylov: usize,
    /// Final residual of the last step, in grid spacings.
    pub last_residual: f64,
}

/// An LU factorisation with partial pivoting in place, in storage made once.
#[derive(Clone, Debug)]
struct DenseLu {
    n: usize,
    a: Vec<f64>,
    piv: Vec<usize>,
}

impl DenseLu {
    fn new(n: usize) -> Self {
        DenseLu {
            n,
            a: vec![0.0; n * n],
            piv: vec![0; n],
        }
    }

    /// Factorises the matrix now in `a` (row-major). A zero pivot is left as is: the
    /// solve then yields non-finite values and the Krylov iteration reports failure.
    fn factor(&mut self) {
        let n = self.n;
        let a = &mut self.a;
        for k in 0..n {
            let mut p = k;
            let mut best = a[k * n + k].abs();
            for i in k + 1..n {
                let v = a[i * n + k].abs();
                if v > best {
                    best = v;
                    p = i;
                }
            }
            self.piv[k] = p;
            if p != k {
                for j in 0..n {
                    a.swap(k * n + j, p * n + j);
                }
            }
            let pivot = a[k * n + k];
            let (top, bottom) = a.split_at_mut((k + 1) * n);
            let row_k = &top[k * n..];
            for i in 0..n - k - 1 {
                let row = &mut bottom[i * n..(i + 1) * n];
                let l = row[k] / pivot;
                row[k] = l;
                if l != 0.0 {
                    for j in k + 1..n {
                        row[j] -= l * row_k[j];
                    }
                }
            }
        }
    }

    /// Solves in place.
    fn solve(&self, b: &mut [f64]) {
        let n = self.n;
        let a = &self.a;
        for k in 0..n {
            b.swap(k, self.piv[k]);
        }
        for i in 0..n {
            let mut s = b[i];
            for j in 0..i {
                s -= a[i * n + j] * b[j];
            }
            b[i] = s;
        }
        for i in (0..n).rev() {
            let mut s = b[i];
            for j in i + 1..n {
                s -= a[i * n + j] * b[j];
            }
            b[i] = s / a[i * n + i];
        }
    }
}

/// One block of the preconditioner: nodes `start..end`, of which `core` it owns.
#[derive(Clone, Debug)]
struct Block {
    start: usize,
    end: usize,
    core: (usize, usize),
    lu: DenseLu,
    work: Vec<f64>,
}

/// What [`crate::structure::ImplicitForces::visit_stiffness`] calls per element block.
type BlockVisitor<'a, const D: usize> = dyn FnMut(usize, usize, [[f64; D]; D]) + 'a;

/// The stiffness in a fixed block pattern: the `c`-th contribution a structure visits
/// goes to `slot[c]`; `blocks` are sorted by column node, then row node.
#[derive(Clone, Debug)]
struct Stiffness<const D: usize> {
    slot: Vec<u32>,
    pairs: Vec<(u32, u32)>,
    values: Vec<[[f64; D]; D]>,
    /// `column_start[j]..column_start[j + 1]`: the blocks of column node `j`.
    column_start: Vec<usize>,
}

impl<const D: usize> Stiffness<D> {
    fn new(visit: &dyn Fn(&mut BlockVisitor<'_, D>), nodes: usize) -> Self {
        let mut seen = Vec::new();
        visit(&mut |i, j, _| seen.push((j as u32, i as u32)));
        let mut unique = seen.clone();
        unique.sort_unstable();
        unique.dedup();
        let slot = seen
            .iter()
            .map(|p| unique.binary_search(p).expect("present") as u32)
            .collect();
        let mut column_start = vec![0; nodes + 1];
        for &(j, _) in &unique {
            column_start[j as usize + 1] += 1;
        }
        for j in 0..nodes {
            column_start[j + 1] += column_start[j];
        }
        Stiffness {
            slot,
            values: vec![[[0.0; D]; D]; unique.len()],
            pairs: unique.into_iter().map(|(j, i)| (i, j)).collect(),
            column_start,
        }
    }

    /// Loads `K` at `x`.
    fn load(&mut self, forces: &dyn ImplicitForces<D>, x: &[[f64; D]]) {
        self.values.iter_mut().for_each(|b| *b = [[0.0; D]; D]);
        let mut count = 0;
        let (values, slot) = (&mut self.values, &self.slot);
        forces.visit_stiffness(x, &mut |_, _, b| {
            let v = &mut values[slot[count] as usize];
            for r in 0..D {
                for q in 0..D {
                    v[r][q] += b[r][q];
                }
            }
            count += 1;
        });
    }

    /// `out = K v` (flat, node-major).
    fn apply(&self, v: &[f64], out: &mut [f64]) {
        out.iter_mut().for_each(|o| *o = 0.0);
        for (&(i, j), b) in self.pairs.iter().zip(&self.values) {
            let (i, j) = (i as usize, j as usize);
            for r in 0..D {
                let mut s = 0.0;
                for c in 0..D {
                    s += b[r][c] * v[D * j + c];
                }
                out[D * i + r] += s;
            }
        }
    }
}

/// The implicit coupling's state: all of it work space or rebuilt from the simulation's
/// own state, so a checkpoint needs nothing of it.
pub struct ImplicitCoupling<const D: usize> {
    coupling: Coupling,
    theta: f64,
    settings: ImplicitSettings,
    lattice: Option<LatticeMobility<D>>,
    mobility: DMatrix<f64>,
    stiffness: Stiffness<D>,
    blocks: Vec<Block>,
    gmres: Gmres,
    /// `F(X^n)` once known (it is `F(X^{n+1})` of the step before).
    force_now: Vec<[f64; D]>,
    force_now_valid: bool,
    force_iter: Vec<[f64; D]>,
    force_spread: Vec<[f64; D]>,
    u_old: Vec<Vec<f64>>,
    b: Vec<f64>,
    xk: Vec<f64>,
    residual: Vec<f64>,
    delta: Vec<f64>,
    work: Vec<f64>,
    work2: Vec<f64>,
    nodes_k: Vec<[f64; D]>,
    stencils: Vec<NodeStencil<D>>,
    stats: ImplicitStats,
}

impl<const D: usize> ImplicitCoupling<D> {
    /// Work space for `nodes` nodes of a structure whose stiffness pattern `visit` shows.
    pub(super) fn new<S: Immersed<D>>(
        coupling: Coupling,
        settings: ImplicitSettings,
        x: &[[f64; D]],
        structure: &mut S,
        grid: &Grid,
    ) -> Result<Self, String> {
        let theta = coupling
            .theta()
            .ok_or_else(|| "the explicit rule needs no implicit solver".to_string())?;
        let nodes = x.len();
        let forces = structure.implicit_forces().ok_or_else(|| {
            "this structure offers no stiffness: the implicit coupling needs fibres".to_string()
        })?;
        let stiffness = Stiffness::new(&|v| forces.visit_stiffness(x, v), nodes);
        let n = D * nodes;
        // The stiff modes reach further along a finer fibre (in nodes): blocks grow as
        // √nodes past 320 (measured on the ch. 3 bell: 96 nodes took 12 Krylov
        // iterations a step at L/64 and failed to converge in 300 at L/256; 192 took 20).
        let grow = (nodes as f64 / 320.0).sqrt().max(1.0);
        let bn = ((settings.block_nodes as f64 * grow) as usize).max(1);
        let overlap = (settings.block_overlap as f64 * grow) as usize;
        let mut blocks = Vec::new();
        let mut s = 0;
        while s < nodes {
            let e = (s + bn).min(nodes);
            let start = s.saturating_sub(overlap);
            let end = (e + overlap).min(nodes);
            let size = D * (end - start);
            blocks.push(Block {
                start,
                end,
                core: (s, e),
                lu: DenseLu::new(size),
                work: vec![0.0; size],
            });
            s = e;
        }
        Ok(ImplicitCoupling {
            coupling,
            theta,
            lattice: None,
            mobility: DMatrix::zeros(n, n),
            stiffness,
            blocks,
            gmres: Gmres::new(n, settings.restart),
            settings,
            force_now: vec![[0.0; D]; nodes],
            force_now_valid: false,
            force_iter: vec![[0.0; D]; nodes],
            force_spread: vec![[0.0; D]; nodes],
            u_old: grid.zeros_vector(),
            b: vec![0.0; n],
            xk: vec![0.0; n],
            residual: vec![0.0; n],
            delta: vec![0.0; n],
            work: vec![0.0; n],
            work2: vec![0.0; n],
            nodes_k: vec![[0.0; D]; nodes],
            stencils: Vec::with_capacity(nodes),
            stats: ImplicitStats::default(),
        })
    }

    /// The scheme.
    pub fn coupling(&self) -> Coupling {
        self.coupling
    }

    /// Work done so far.
    pub fn stats(&self) -> ImplicitStats {
        self.stats
    }

    /// Replaces the work counters (restoring a checkpoint).
    pub(super) fn set_stats(&mut self, stats: ImplicitStats) {
        self.stats = stats;
    }

    /// Forgets cached state derived from the positions (after a restore).
    pub(super) fn invalidate(&mut self) {
        self.force_now_valid = false;
    }

    /// Builds the block preconditioner of `I + c M K` from the current `M` and `K`.
    fn build_preconditioner(&mut self, c: f64) {
        let m = &self.mobility;
        let k = &self.stiffness;
        for blk in self.blocks.iter_mut() {
            let size = D * (blk.end - blk.start);
            let a = &mut blk.lu.a;
            a.iter_mut().for_each(|v| *v = 0.0);
            for r in 0..size {
                a[r * size + r] = 1.0;
            }
            let row0 = D * blk.start;
            for j in blk.start..blk.end {
                for p in k.column_start[j]..k.column_start[j + 1] {
                    let i = k.pairs[p].0 as usize;
                    let kb = &k.values[p];
                    for r in 0..size {
                        let mrow = row0 + r;
                        for cc in 0..D {
                            let mut s = 0.0;
                            for q in 0..D {
                                s += m[(mrow, D * i + q)] * kb[q][cc];
                            }
                            a[r * size + D * (j - blk.start) + cc] += c * s;
                        }
                    }
                }
            }
            blk.lu.factor();
        }
    }
}

/// `out = c M v`.
fn mobility_apply(m: &DMatrix<f64>, v: &[f64], out: &mut [f64], c: f64) {
    let n = v.len();
    let v = nalgebra::DVectorView::from_slice(v, n);
    let mut o = nalgebra::DVectorViewMut::from_slice(out, n);
    o.gemv(c, m, &v, 0.0);
}

/// What an implicit step reads and moves: the parts of a simulation, borrowed, so that the
/// coupling does not depend on the simulation type that holds it.
pub(super) struct StepParts<'a, S, const D: usize> {
    pub fluid: &'a mut FluidSolver,
    pub structure: &'a mut S,
    pub x: &'a mut [[f64; D]],
    pub x_half: &'a mut [[f64; D]],
    pub vel: &'a mut [[f64; D]],
    pub vel_half: &'a mut [[f64; D]],
    pub u_mean: &'a mut [Vec<f64>],
    pub time: f64,
    pub step: u64,
    pub dt: f64,
}

impl<const D: usize> ImplicitCoupling<D> {
    /// One step of the implicit coupling (see the module documentation) on the parts of
    /// a simulation it reads and moves.
    pub(super) fn step<S: Immersed<D>>(
        &mut self,
        st: StepParts<'_, S, D>,
    ) -> Result<(), Divergence> {
        let dt = st.dt;
        let theta = if st.step < self.settings.startup_euler_steps {
            1.0
        } else {
            self.theta
        };
        let c = theta * theta * dt;
        let nodes = st.x.len();
        let grid = st.fluid.grid().clone();
        if self.lattice.as_ref().is_none_or(|l| l.dt() != dt) {
            self.lattice = Some(LatticeMobility::new(st.fluid, dt));
        }
        for ((xh, x), v) in st.x_half.iter_mut().zip(st.x.iter()).zip(st.vel.iter()) {
            for d in 0..D {
                xh[d] = x[d] + 0.5 * dt * v[d];
            }
        }
        let t_half = st.time + 0.5 * dt;
        let forces = st
            .structure
            .implicit_forces()
            .expect("checked when the coupling was set");
        if !self.force_now_valid {
            forces.elastic_forces(st.x, &mut self.force_now);
            self.force_now_valid = true;
        }
        // The known part of the force: (1 − θ) F(X^n) + F_ext(X*, t^{n+1/2}).
        for (s, f) in self.force_spread.iter_mut().zip(&self.force_now) {
            for d in 0..D {
                s[d] = (1.0 - theta) * f[d];
            }
        }
        forces.add_external_forces(t_half, st.x_half, &mut self.force_spread);
        spread(&grid, st.x_half, &self.force_spread, st.fluid.force_mut());
        for (o, u) in self.u_old.iter_mut().zip(st.fluid.velocity()) {
            o.copy_from_slice(u);
        }
        st.fluid.step(dt);
        // b = X^n + Δt J[(1 − θ) u^n + θ u_a].
        for (m, (o, u)) in st
            .u_mean
            .iter_mut()
            .zip(self.u_old.iter().zip(st.fluid.velocity()))
        {
            for (a, (p, q)) in m.iter_mut().zip(o.iter().zip(u)) {
                *a = (1.0 - theta) * p + theta * q;
            }
        }
        interpolate(&grid, st.u_mean, st.x_half, st.vel_half);
        for q in 0..nodes {
            for d in 0..D {
                self.b[D * q + d] = st.x[q][d] + dt * st.vel_half[q][d];
                // Newton starts from the explicit extrapolation.
                self.xk[D * q + d] = st.x[q][d] + dt * st.vel[q][d];
            }
        }
        self.lattice.as_ref().expect("made above").assemble(
            st.x_half,
            &mut self.stencils,
            &mut self.mobility,
        );
        let tol = self.settings.tolerance * grid.h_min();
        let mut newton = 0;
        let mut krylov = 0;
        let mut last_worst = f64::INFINITY;
        let residual = loop {
            for q in 0..nodes {
                for d in 0..D {
                    self.nodes_k[q][d] = self.xk[D * q + d];
                }
            }
            forces.elastic_forces(&self.nodes_k, &mut self.force_iter);
            for (w, f) in self.work.chunks_exact_mut(D).zip(&self.force_iter) {
                w.copy_from_slice(f);
            }
            mobility_apply(&self.mobility, &self.work, &mut self.work2, c);
            let mut worst = 0.0f64;
            for i in 0..D * nodes {
                self.residual[i] = -(self.xk[i] - self.b[i] - self.work2[i]);
                worst = worst.max(self.residual[i].abs());
            }
            if !worst.is_finite() {
                return Err(Divergence::ImplicitSolveFailed {
                    iterations: newton,
                    residual: worst / grid.h_min(),
                });
            }
            // Below `tol`, or stalled at the round-off floor of `θ²Δt M F` (its terms
            // grow with the beams' stiffness, ∝ h⁻³: 1e-7 h at L/256) not far above it.
            let stalled = newton > 0 && worst > 0.5 * last_worst && worst <= STALL_FACTOR * tol;
            if worst <= tol || stalled {
                break worst;
            }
            last_worst = worst;
            if newton == self.settings.max_newton {
                return Err(Divergence::ImplicitSolveFailed {
                    iterations: newton,
                    residual: worst / grid.h_min(),
                });
            }
            self.stiffness.load(&*forces, &self.nodes_k);
            if newton == 0 {
                self.build_preconditioner(c);
            }
            self.delta.iter_mut().for_each(|v| *v = 0.0);
            let (mobility, stiffness, blocks) = (&self.mobility, &self.stiffness, &mut self.blocks);
            let kv = &mut self.work;
            let mut op = |v: &[f64], out: &mut [f64]| {
                stiffness.apply(v, kv);
                mobility_apply(mobility, kv, out, c);
                for (o, vi) in out.iter_mut().zip(v) {
                    *o += vi;
                }
            };
            let mut prec = |v: &[f64], out: &mut [f64]| {
                for blk in blocks.iter_mut() {
                    let lo = D * blk.start;
                    blk.work.copy_from_slice(&v[lo..D * blk.end]);
                    blk.lu.solve(&mut blk.work);
                    let (cs, ce) = blk.core;
                    out[D * cs..D * ce]
                        .copy_from_slice(&blk.work[D * (cs - blk.start)..D * (ce - blk.start)]);
                }
            };
            // Each Newton step solves to a fraction of its residual, and never below
            // what the Newton tolerance needs.
            let rnorm = self.residual.iter().map(|v| v * v).sum::<f64>().sqrt();
            let ktol = (1e-4 * rnorm).max(0.1 * tol);
            let out = self.gmres.solve(
                &mut op,
                &mut prec,
                &self.residual,
                &mut self.delta,
                ktol,
                self.settings.max_krylov,
            );
            krylov += out.iterations;
            if !out.residual.is_finite()
                || (!out.converged && out.iterations >= self.settings.max_krylov)
            {
                return Err(Divergence::ImplicitSolveFailed {
                    iterations: krylov,
                    residual: out.residual / grid.h_min(),
                });
            }
            for (x, d) in self.xk.iter_mut().zip(&self.delta) {
                *x += d;
            }
            newton += 1;
        };
        // The fluid's share of θ F(X^{n+1}).
        for (s, f) in self.force_spread.iter_mut().zip(&self.force_iter) {
            for d in 0..D {
                s[d] = theta * f[d];
            }
        }
        spread(&grid, st.x_half, &self.force_spread, st.fluid.force_mut());
        st.fluid.add_force_response(dt);
        // The total force of the step, for observers: (1 − θ) F^n + θ F^{n+1} + F_ext.
        for (s, f) in self.force_spread.iter_mut().zip(&self.force_now) {
            for d in 0..D {
                s[d] += (1.0 - theta) * f[d];
            }
        }
        forces.add_external_forces(t_half, st.x_half, &mut self.force_spread);
        forces.record_forces(&self.force_spread);
        for q in 0..nodes {
            for d in 0..D {
                st.vel[q][d] = (self.xk[D * q + d] - st.x[q][d]) / dt;
                st.x[q][d] = self.xk[D * q + d];
            }
        }
        std::mem::swap(&mut self.force_now, &mut self.force_iter);
        self.stats.steps += 1;
        self.stats.newton += newton as u64;
        self.stats.krylov += krylov as u64;
        self.stats.last_newton = newton;
        self.stats.last_krylov = krylov;
        self.stats.last_residual = residual / grid.h_min();
        Ok(())
    }
}
