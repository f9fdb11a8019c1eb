//! The seed's 3D oblate bell (ch. 4–6) on the IBFE method: a tetrahedral shell (eqs.
//! 4.2.9–4.2.10) with the neo-Hookean law (eq. 4.2.2) whose modulus grows from the margin
//! to the apex (eqs. 4.2.11–4.2.12), and circumferential active tension
//! `T = T_max α(t) β(z)` on the margin (eqs. 4.2.13–4.2.16), uniform (ch. 4–5) or a
//! bidirectional travelling wave (eqs. 6.2.1–6.2.2, ch. 6).
//!
//! Readings of the seed (docs/model-notes.md, "Chapter 4"): `z` in β and in the margin
//! metrics is measured from the margin tip (so "the margin, reference z < 0.1 L" is the
//! flap of length `d`); `η_tot` in Table 4.1 is the modulus at the apex, so
//! `η_var = η_tot − η_base`; the period is `1/frequency` (ω = f = 0.5 in ch. 4–5).

use crate::delta::Kernel;
use crate::fe::bell_mesh::{thickness_directions, BellShape};
use crate::fe::body::FeBody;
use crate::fe::dilatation::DilatationPatch;
use crate::fe::material::{
    ActiveTension, InversionBarrier, Law, NeoHookean, ShearForm, ThicknessStiffness,
};
use crate::fe::quadratic::{Element, QuadraticMesh};
use crate::fluid::{Advection, FluidParams};
use crate::fringe::Fringe;
use crate::grid::Grid;
use crate::guard::Diverged;
use crate::guard::Divergence;
use crate::integrator::{DtEstimate, PowerIteration, Simulation, StepParams, POWER_ITERATIONS};
use crate::scenes::overrides::{self, OverrideError};
pub use crate::scenes::Frame;
use crate::scenes::{limits, metrics};
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;

/// Parameters of one bell job: the seed's tables and the numerics.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct OblateBell {
    /// Modulus at the margin, `η_base`.
    pub eta_base: f64,
    /// Modulus at the apex, Table 4.1's `η_tot` (`η_var = eta_top − eta_base`).
    pub eta_top: f64,
    /// Bulk modulus of the volumetric term `κ ln J F⁻ᵀ` (0: the seed's law alone; 2000
    /// holds the solid volume within 1 % at h = L/16, a Poisson ratio of 0.48–0.49).
    pub kappa: f64,
    /// Largest active tension `T_max` as Table 4.1 gives it.
    pub t_max: f64,
    /// Factor on `T_max`: the table's ratio of tension to modulus collapses the bell in
    /// this model; 0.15 (ch. 4–5) and 0.1 (ch. 6) both put the applied tension at about
    /// 30 η_base, the reading that contracts and swims (model notes, ch. 4).
    pub tension_scale: f64,
    /// Spatial transition of the musculature `θ_s`.
    pub theta_s: f64,
    /// Activation rate `θ_a`, per cycle (the sigmoid's argument is `θ_a τ`, τ in cycles).
    pub theta_a: f64,
    /// Release rate `θ_r`, per cycle.
    pub theta_r: f64,
    /// Contraction length `τ_len`, as a fraction of a cycle.
    pub tau_len: f64,
    /// Phase offset `t_0` of eq. 4.2.16, in cycles (the seed gives none; −0.1 starts each
    /// ch. 4 cycle at α ≈ 0.14 and ends it at α ≈ 0.08, and each ch. 6 cycle at α ≈ 0).
    pub t0: f64,
    /// Pulse frequency `f` (period `1/f`).
    pub frequency: f64,
    /// Reynolds number `ρ f L² / μ` (eq. 5.2.1).
    pub re: f64,
    /// Height above the margin tip below which the muscle acts (eq. 4.2.14's 0.035).
    pub beta_cutoff: f64,
    /// Travel time `v` of the turning wave (eq. 6.2.1); 0: uniform activation.
    pub wave_travel: f64,
    /// Bell shape and meshing.
    pub shape: BellShape,
    /// Grid cells per bell diameter L.
    pub cells_per_length: usize,
    /// Box size in L.
    pub domain: [f64; 3],
    /// Bell centre `(x_c, y_c, z_c)` in the box, in L.
    pub center: [f64; 3],
    /// Quadrature points per grid cell per direction.
    pub point_density: f64,
    /// Time step (0: `dt_fraction` × the stable estimate).
    pub dt: f64,
    /// Fraction of the estimated stable step.
    pub dt_fraction: f64,
    /// Re-choose the step every 1/20 cycle as `dt_fraction` × the stable estimate of the
    /// current shape, the strongest tension of the coming twentieth and the current flow
    /// (false: one step for the whole run, from the undeformed bell at peak tension).
    /// Left out of the JSON form while false, so that adding it did not change the
    /// identity of fixed-step jobs.
    #[serde(skip_serializing_if = "std::ops::Not::not")]
    pub adaptive_dt: bool,
    /// Each point of the margin runs its own periodic activation, delayed by its travel
    /// time (true, ch. 6's default), instead of every point's phase restarting together
    /// at each cycle's start (false, eq. 6.2.2 read literally). They differ only where a
    /// delayed contraction outlasts the cycle: for v = 2 the far side is at α = 0.995 when
    /// the literal reading cuts it to zero (model notes, "Turning wave"). Left out of the
    /// JSON form while false, so that adding it did not change the identity of old jobs.
    #[serde(skip_serializing_if = "std::ops::Not::not")]
    pub wave_periodic: bool,
    /// Adaptive runs: re-estimate within a segment once the margin radius has moved this
    /// many grid cells since the last estimate, and shorten the step if the estimate
    /// falls (0: only at segment starts). A fast contraction stiffens the margin within a
    /// twentieth of a cycle: ch. 6 at L/32 diverged with the radius falling 3 h within
    /// one segment (model notes, "Adaptive step"). Left out of the JSON form while 0.
    #[serde(skip_serializing_if = "is_zero")]
    pub reestimate_radius: f64,
    /// The fluid's convection scheme: `centred` (the MAC form, the reference) or `cui`
    /// (upwinded, IBAMR's CUI limiter). Left out of the JSON when centred, so that old
    /// jobs keep their keys.
    #[serde(skip_serializing_if = "Advection::is_centred")]
    pub convection: Advection,
    /// The mirror symmetry the box exploits: `none` (the whole periodic box), `half`
    /// (y ≥ y_c: the plane of the bell's axis and the turn) or `quarter` (x ≥ x_c and
    /// y ≥ y_c: uniform activation only). The box then holds that part of the bell and
    /// of the domain, bounded by mirror planes, and every metric is of the whole bell.
    /// It uses the mirrored mesh ([`BellShape::mirrored`]), whose full-box run it
    /// reproduces to round-off. Left out of the JSON form while `none`.
    #[serde(skip_serializing_if = "Symmetry::is_none")]
    pub symmetry: Symmetry,
    /// The solid's element: `tet4` (linear tetrahedra, one stress per cell) or `tet10`
    /// (quadratic tetrahedra with one dilatation each, [`crate::fe::quadratic`]), which
    /// locks neither in volume nor in bending. A `tet10` bell is meshed with elements of
    /// twice `shape.edge_per_h`, so that its nodes (vertices and edge midpoints) stand as
    /// far apart as a `tet4` bell's. Left out of the JSON form while `tet4`.
    #[serde(skip_serializing_if = "Element::is_linear")]
    pub element: Element,
    /// The shear part of the passive law: `seed` (eq. 4.2.2 as printed) or `isochoric`
    /// (modified invariants). Left out of the JSON form while `seed`.
    #[serde(skip_serializing_if = "ShearForm::is_seed")]
    pub shear: ShearForm,
    /// What one dilatation of the volumetric term `κ` spans: `cell` (each cell or
    /// element) or `column` (each through-thickness column of the bell's block, all its
    /// layers: [`crate::fe::dilatation`]). Left out of the JSON form while `cell`.
    #[serde(skip_serializing_if = "DilatationPatch::is_cell")]
    pub dilatation: DilatationPatch,
    /// With `dilatation = "column"`: the modulus `k` of each cell's deviation from its
    /// column's dilatation, `k/2 (ln J_c − ln J̄)²` per volume, which stops the cells of
    /// a column from trading volume for nothing and turning over (a modulus of its own,
    /// like `η`, not a share of `κ`). Left out of the JSON form while 0.
    #[serde(skip_serializing_if = "is_zero")]
    pub cell_dilatation: f64,
    /// The modulus `k_t` of a stiffness against the shell's thickness change alone,
    /// `k_t/2 (ln λ₃)²` per volume ([`crate::fe::material::ThicknessStiffness`]): it
    /// holds cells far thinner than the grid against being crushed by interpolation
    /// error without stiffening the shell's area or bending. Left out of the JSON form
    /// while 0.
    #[serde(skip_serializing_if = "is_zero")]
    pub thickness_modulus: f64,
    /// The modulus `k_b` of a barrier against a cell's turning over that is idle while
    /// the cell's volume ratio stays above `barrier_onset`
    /// ([`crate::fe::material::InversionBarrier`]). Left out of the JSON form while 0.
    #[serde(skip_serializing_if = "is_zero")]
    pub barrier_modulus: f64,
    /// `J₀` of the barrier, in (0, 1]. Left out of the JSON form while 0.8.
    #[serde(skip_serializing_if = "is_default_onset")]
    pub barrier_onset: f64,
    /// The delta kernel of spreading and interpolation: `ib4` (Peskin's four-point) or
    /// `composite_bspline` ([`crate::delta::Kernel::CompositeBspline`]), whose
    /// interpolated velocity is divergence-free, so that the bell keeps its volume by its
    /// kinematics rather than by `κ`. Left out of the JSON form while `ib4`.
    #[serde(skip_serializing_if = "Kernel::is_ib4")]
    pub kernel: Kernel,
    /// A slab across the box's height where the fluid is relaxed toward rest
    /// ([`crate::fringe`]): `{ start, thickness, strength, ramp }` in units of L, the
    /// slab at `start ≤ z < start + thickness` of the whole box (wrapping across the
    /// periodic boundary). Each cycle then reports the momentum it took. Left out of the
    /// JSON form while absent.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub fringe: Option<Fringe>,
    /// `lab` (the box stays put) or `follow`: whenever the centroid of the bell's nodes
    /// has drifted a whole cell from where it started along a periodic axis, the box is
    /// shifted by whole cells after it ([`Simulation::shift_cells`]), exactly. Everything
    /// the job reports stays in the lab frame. Left out of the JSON form while `lab`.
    #[serde(skip_serializing_if = "Frame::is_lab")]
    pub frame: Frame,
}

fn is_default_onset(v: &f64) -> bool {
    *v == 0.8
}

/// Which mirror symmetry of a bell scene its box exploits (see [`OblateBell::symmetry`]).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Symmetry {
    /// The whole periodic box.
    #[default]
    None,
    /// The half y ≥ y_c: a mirror plane through the axis, normal to y.
    Half,
    /// The quadrant x ≥ x_c, y ≥ y_c.
    Quarter,
}

impl Symmetry {
    /// Whether this is the default (the whole box), left out of serialised parameters.
    pub fn is_none(&self) -> bool {
        *self == Symmetry::None
    }

    /// The mirror axes of the box.
    pub fn mirrors(&self) -> [bool; 3] {
        match self {
            Symmetry::None => [false; 3],
            Symmetry::Half => [false, true, false],
            Symmetry::Quarter => [true, true, false],
        }
    }

    /// Copies of the box's part in the whole bell.
    pub fn copies(&self) -> usize {
        match self {
            Symmetry::None => 1,
            Symmetry::Half => 2,
            Symmetry::Quarter => 4,
        }
    }
}

fn is_zero(v: &f64) -> bool {
    *v == 0.0
}

impl Default for OblateBell {
    fn default() -> Self {
        OblateBell {
            eta_base: 30.0,
            eta_top: 150.0,
            kappa: 2000.0,
            t_max: 6000.0,
            tension_scale: 0.15,
            theta_s: 350.0,
            theta_a: 16.0,
            theta_r: 6.0,
            tau_len: 0.5,
            t0: -0.1,
            frequency: 0.5,
            re: 500.0,
            beta_cutoff: 0.035,
            wave_travel: 0.0,
            shape: BellShape::default(),
            cells_per_length: 16,
            domain: [3.0, 3.0, 3.0],
            center: [1.5, 1.5, 1.5],
            point_density: 2.0,
            dt: 0.0,
            dt_fraction: 1.0,
            adaptive_dt: false,
            wave_periodic: false,
            reestimate_radius: 0.0,
            convection: Advection::Centred,
            symmetry: Symmetry::None,
            element: Element::Linear,
            shear: ShearForm::Seed,
            dilatation: DilatationPatch::Cell,
            cell_dilatation: 0.0,
            thickness_modulus: 0.0,
            barrier_modulus: 0.0,
            barrier_onset: 0.8,
            kernel: Kernel::Ib4,
            fringe: None,
            frame: Frame::Lab,
        }
    }
}

/// Red-refinement level of the cell average of β (8³ = 512 equal-volume points).
const BETA_LEVEL: usize = 3;

/// Peak flow speed expected of a swimming bell, in diameters per period.
const PEAK_SPEED: f64 = 2.0;

/// CFL number of the advective step limit.
const ADVECTIVE_CFL: f64 = 0.5;

/// Pieces of a cycle of an adaptive run: each has its own step, and ends at a sample.
pub const SEGMENTS_PER_CYCLE: u64 = 20;

/// Power iterations of each re-estimate, started from the last eigenvector. Four follow
/// the largest frequency of the deforming bell to within 2 % of sixty cold ones (test
/// `adaptive_estimate_tracks_a_cold_one`), well inside the estimate's safety (the
/// boundary lies 1.3–2× beyond it). Each iteration costs about half a step (one spread of
/// the nodal force difference, one projection, one interpolation), so a re-estimate costs
/// about two steps; eight, as the ladders before issue 20 ran, cost ~5.
const WARM_ITERATIONS: usize = 4;

/// A re-estimate inside a segment shortens the step only below this fraction of it.
const MID_SEGMENT_SHRINK: f64 = 0.99;

/// Largest growth of the step from one segment to the next: the variable-step
/// Adams–Bashforth weights stay moderate, and a step the structure has not yet been
/// tested at is approached, not jumped to.
const MAX_STEP_GROWTH: f64 = 1.5;

/// Smallest step of an adaptive run, as a fraction of its first: below it the run is
/// stopped as collapsed rather than left to crawl.
const STEP_FLOOR: f64 = 1.0 / 16.0;

/// Table 6.1's activation and release rates `θ_a = θ_r`, as printed.
const TABLE_6_1_THETA: f64 = 32.0;

/// Table 6.1's contraction length `τ_len = .4T`, as printed.
const TABLE_6_1_TAU_LEN: f64 = 0.4;

fn sigmoid(x: f64) -> f64 {
    1.0 / (1.0 + (-x).exp())
}

impl OblateBell {
    /// Table 6.1's turning bell (v = 1).
    pub fn turning() -> Self {
        let f = 1.0 / 3.0;
        OblateBell {
            eta_base: 45.0,
            eta_top: 180.0,
            t_max: 15000.0,
            // 0.1 × 15000 / 45 = 33, the ratio to η_base of ch. 4's 0.15 × 6000 / 30 = 30.
            tension_scale: 0.1,
            // Table 6.1's pulse in seconds (T = 1 s, the unit in which ω = 1/(3T) gives
            // ch. 6's 3-s cycle): each point pulls for τ_len = 0.4 s and its sigmoids are
            // 1/32 s wide, i.e. 0.4/3 of a cycle and θ = 96 per cycle. Read in cycles
            // instead (`turning_cycle_pulse`), the slow wave turned the bell almost as
            // much as v = 1 at L/32 (model notes, "Table 6.1's pulse in seconds").
            theta_a: TABLE_6_1_THETA / f,
            theta_r: TABLE_6_1_THETA / f,
            tau_len: TABLE_6_1_TAU_LEN * f,
            frequency: f,
            re: 3333.3,
            wave_travel: 1.0,
            wave_periodic: true,
            // Its stronger tension moves the margin faster than the estimate assumes: at
            // the estimated step the first run stopped with CFL 1.008 (model notes, ch. 6).
            dt_fraction: 0.5,
            // The bell rises about 0.25 L per cycle; a taller box keeps it off its own
            // periodic image for several cycles.
            domain: [3.0, 3.0, 5.0],
            center: [1.5, 1.5, 1.2],
            ..Default::default()
        }
    }

    /// Table 6.1's pulse read in cycles (`τ_len` = 0.4 of a cycle, θ = 32 per cycle): the
    /// reading of the ch. 6 jobs run before the pulse was read in seconds
    /// (`studies/ch6-grid.toml` pins it).
    pub fn turning_cycle_pulse() -> Self {
        OblateBell {
            theta_a: TABLE_6_1_THETA,
            theta_r: TABLE_6_1_THETA,
            tau_len: TABLE_6_1_TAU_LEN,
            ..Self::turning()
        }
    }

    /// The parameters with `key=value` overrides applied and checked.
    pub fn with_overrides(&self, sets: &[(String, String)]) -> Result<Self, OverrideError> {
        let sets: Vec<(String, serde_json::Value)> = sets
            .iter()
            .map(|(k, v)| (k.clone(), overrides::parse_value(v)))
            .collect();
        let p: OblateBell = overrides::apply(self, &sets)?;
        p.validate()
            .map_err(|(key, reason)| OverrideError::Invalid {
                key: key.to_string(),
                reason,
            })?;
        Ok(p)
    }

    /// Checks the parameters; `Err((key, reason))` names the first bad one.
    pub fn validate(&self) -> Result<(), (&'static str, String)> {
        for (k, v) in [
            ("eta_base", self.eta_base),
            ("frequency", self.frequency),
            ("re", self.re),
            ("tau_len", self.tau_len),
            ("point_density", self.point_density),
            ("dt_fraction", self.dt_fraction),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err((k, format!("must be positive and finite, got {v}")));
            }
        }
        for (k, v) in [
            ("eta_top", self.eta_top),
            ("kappa", self.kappa),
            ("t_max", self.t_max),
            ("tension_scale", self.tension_scale),
            ("wave_travel", self.wave_travel),
            ("dt", self.dt),
            ("reestimate_radius", self.reestimate_radius),
            ("cell_dilatation", self.cell_dilatation),
            ("thickness_modulus", self.thickness_modulus),
            ("barrier_modulus", self.barrier_modulus),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err((k, format!("must be non-negative and finite, got {v}")));
            }
        }
        if !(self.barrier_onset > 0.0 && self.barrier_onset <= 1.0) {
            return Err((
                "barrier_onset",
                format!("must be in (0, 1], got {}", self.barrier_onset),
            ));
        }
        if let Some(f) = &self.fringe {
            f.validate(self.domain[2])
                .map_err(|(k, r)| (Fringe::key(k), r))?;
        }
        if self.cell_dilatation != 0.0 && self.dilatation == DilatationPatch::Cell {
            return Err((
                "cell_dilatation",
                "holds a cell to its column's dilatation: set dilatation = \"column\"".into(),
            ));
        }
        if self.cells_per_length < 4 {
            return Err(("cells_per_length", "at least 4".into()));
        }
        if self.adaptive_dt && self.dt > 0.0 {
            return Err((
                "adaptive_dt",
                format!(
                    "the step comes from the estimate; set dt = 0, not {}",
                    self.dt
                ),
            ));
        }
        self.shape.validate()?;
        limits::check_box(&self.domain, self.cells_per_length)?;
        limits::check_step(self.dt, self.dt_fraction, self.frequency)?;
        if self.symmetry == Symmetry::Quarter && self.wave_travel != 0.0 {
            return Err((
                "symmetry",
                format!(
                    "the turning wave (wave_travel = {}) breaks the mirror x -> -x that \"quarter\" \
                     needs; a turning bell keeps only the y mirror: use \"half\"",
                    self.wave_travel
                ),
            ));
        }
        let cells = self.grid_cells();
        for (a, &m) in self.symmetry.mirrors().iter().enumerate() {
            if !m {
                continue;
            }
            let at = self.center[a] * self.cells_per_length as f64;
            if (at - at.round()).abs() > 1e-9 {
                return Err((
                    "center",
                    format!(
                        "a mirror plane runs through the bell's axis, which must lie on a grid \
                         face: center[{a}] = {} is {at} cells, not a whole number",
                        self.center[a]
                    ),
                ));
            }
            if !cells[a].is_multiple_of(4) {
                return Err((
                    "domain",
                    format!(
                        "the mirror box holds half of the {} cells along axis {a}, which must \
                         be a multiple of 4 (an even half)",
                        cells[a]
                    ),
                ));
            }
        }
        let half = [self.shape.a_ex, self.shape.a_ex, self.shape.b_ex];
        for (a, half) in half.iter().enumerate() {
            let lo = self.center[a] - half - if a == 2 { self.shape.d } else { 0.0 };
            if lo < 0.0 || self.center[a] + half > self.domain[a] {
                return Err((
                    "center",
                    format!("the bell does not fit in the box along axis {a}"),
                ));
            }
        }
        Ok(())
    }

    /// The tension applied at full activation, `T_max · tension_scale`.
    pub fn tension(&self) -> f64 {
        self.t_max * self.tension_scale
    }

    /// Grid spacing.
    pub fn h(&self) -> f64 {
        1.0 / self.cells_per_length as f64
    }

    /// Viscosity `μ = ρ f L² / Re`.
    pub fn mu(&self) -> f64 {
        self.frequency / self.re
    }

    /// `α` of eq. 4.2.15 (uniform) or 6.2.1 (travelling, at azimuth ϑ ∈ [0, π]). The wave
    /// reaches ϑ after `v ϑ / π` time units, i.e. `f v ϑ / π` of a cycle (eq. 6.2.1's
    /// `v ϑ / 2`, read literally, would delay the far side by `v π / 2` cycles, past the end
    /// of the cycle for v ≥ 0.64; model notes).
    pub fn alpha(&self, t: f64, vartheta: f64) -> f64 {
        let wt = self.frequency * t;
        let delay = self.frequency * self.wave_travel * vartheta / PI;
        let tau = if self.wave_periodic {
            // The point's own phase; before the first pulse reaches it, none.
            let p = wt - delay;
            if p < 0.0 {
                p + self.t0
            } else {
                p - p.floor() + self.t0
            }
        } else {
            wt - wt.floor() + self.t0 - delay
        };
        sigmoid(self.theta_a * tau) - sigmoid(self.theta_r * (tau - self.tau_len))
    }

    /// `β` of eq. 4.2.14 at height `z` above the margin tip.
    pub fn beta(&self, z: f64) -> f64 {
        if z < self.beta_cutoff {
            1.0 - sigmoid(self.theta_s * (z - self.shape.d))
        } else {
            0.0
        }
    }

    /// `β` averaged over a reference cell (corners relative to the bell centre, margin tip
    /// at height `tip`): the muscle band is 0.035 L high, less than an element at h = L/16,
    /// and β taken at centroids made its volume resolution-dependent (+12 % at L/16, −16 %
    /// at L/32 against the converged value); averaged over 512 points per cell it is
    /// within a few tenths of a percent at every h (model notes, ch. 4).
    pub fn cell_beta(
        &self,
        corners: &[[f64; 3]; 4],
        tip: f64,
        rules: &crate::fe::quadrature::Rules,
    ) -> f64 {
        let z: [f64; 4] = std::array::from_fn(|j| corners[j][2] - tip);
        let (lo, hi) = z
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &v| {
                (a.min(v), b.max(v))
            });
        if lo >= self.beta_cutoff {
            return 0.0;
        }
        if hi < self.beta_cutoff && (self.beta(hi) - self.beta(lo)).abs() < 1e-12 {
            return self.beta(0.25 * z.iter().sum::<f64>());
        }
        let pts = rules.points(BETA_LEVEL);
        let n = pts.len() / 4;
        pts.chunks_exact(4)
            .map(|l| self.beta(l.iter().zip(&z).map(|(a, b)| a * b).sum()))
            .sum::<f64>()
            / n as f64
    }

    /// `γ` of eq. 4.2.11 at a reference point relative to the bell centre.
    pub fn gamma(p: &[f64; 3]) -> f64 {
        if p[2] > 0.0 {
            (PI / 2.0 - ((p[0] * p[0] + p[1] * p[1]).sqrt() / p[2]).atan()) / (PI / 2.0)
        } else {
            0.0
        }
    }

    /// Cells of the whole periodic box per axis.
    fn grid_cells(&self) -> [usize; 3] {
        let n = |len: f64| {
            let c = (len * self.cells_per_length as f64).round() as usize;
            c + c % 2
        };
        [n(self.domain[0]), n(self.domain[1]), n(self.domain[2])]
    }

    /// The box: the whole periodic one, or its part beyond the mirror planes through the
    /// bell's axis (half the cells along each mirror axis, the planes at 0 and L/2 of
    /// the part).
    fn grid(&self) -> Result<Grid, String> {
        let mirrors = self.symmetry.mirrors();
        let ns: [usize; 3] =
            std::array::from_fn(|a| self.grid_cells()[a] / if mirrors[a] { 2 } else { 1 });
        let h = self.h();
        Grid::new_3d(ns, ns.map(|c| c as f64 * h))
            .and_then(|g| g.with_mirrors(mirrors))
            .and_then(|g| g.with_kernel(self.kernel))
            .map_err(|e| e.to_string())
    }

    /// Where the box's origin lies in the whole box: the bell's axis along a mirror axis.
    fn origin(&self) -> [f64; 3] {
        let m = self.symmetry.mirrors();
        std::array::from_fn(|a| if m[a] { self.center[a] } else { 0.0 })
    }
}

/// Which nodes the measurements use.
#[derive(Clone, Debug)]
pub struct BellNodes {
    /// Margin nodes (reference height above the tip below `d`).
    pub margin: Vec<u32>,
    /// The apex node on the exumbrella.
    pub apex: u32,
    /// Margin nodes within 30° of the side where the turning wave starts (ϑ = 0, +x, the
    /// inside of the turn) and of the opposite side (ϑ = π, −x, the outside).
    pub sides: [Vec<u32>; 2],
    /// Reference positions relative to the bell centre.
    pub reference: Vec<[f64; 3]>,
}

/// One sample of the bell's state.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct BellSample {
    /// Time.
    pub t: f64,
    /// Circumferential mean of the margin nodes' distance from the bell axis.
    pub margin_radius: f64,
    /// Apex height.
    pub apex_z: f64,
    /// Solid volume over its reference value.
    pub volume_ratio: f64,
    /// Mean tension applied on the margin.
    pub margin_tension: f64,
    /// Tilt of the bell axis (margin centroid → apex) from +z toward +x, degrees.
    pub tilt_deg: f64,
    /// Angle above horizontal, in the x–z plane, of the line from the outside of the turn
    /// to the inside (mean positions of the margin within 30° of ϑ = π and of ϑ = 0),
    /// degrees: the seed's "vertical offset" of the inside and outside of the turn.
    pub offset_deg: f64,
}

/// Columns of a bell job's time series, the order of [`BellSample::row`].
pub const SAMPLE_COLUMNS: [&str; 7] = [
    "t",
    "margin_radius",
    "apex_z",
    "volume_ratio",
    "margin_tension",
    "tilt_deg",
    "offset_deg",
];

impl BellSample {
    /// The sample as a row of [`SAMPLE_COLUMNS`].
    pub fn row(&self) -> [f64; 7] {
        [
            self.t,
            self.margin_radius,
            self.apex_z,
            self.volume_ratio,
            self.margin_tension,
            self.tilt_deg,
            self.offset_deg,
        ]
    }
}

/// The whole bell's node positions ([`OblateBellRun::whole_positions`]).
pub enum WholePositions<'a> {
    /// A whole box: the simulated positions themselves.
    Simulated(&'a [[f64; 3]]),
    /// A mirror box: rebuilt from the part by reflection.
    Reflected(std::cell::Ref<'a, Vec<[f64; 3]>>),
}

impl std::ops::Deref for WholePositions<'_> {
    type Target = [[f64; 3]];

    fn deref(&self) -> &[[f64; 3]] {
        match self {
            WholePositions::Simulated(x) => x,
            WholePositions::Reflected(b) => b,
        }
    }
}

/// A bell job.
pub struct OblateBellRun {
    /// The simulation.
    pub sim: Simulation<FeBody<3>, 3>,
    /// Measured nodes.
    pub nodes: BellNodes,
    /// Parameters.
    pub params: OblateBell,
    /// The stable-step estimate.
    pub estimate: DtEstimate,
    /// The step the run started with.
    pub dt0: f64,
    /// The power iteration of the estimate, kept warm for an adaptive step.
    power: Option<PowerIteration<3>>,
    reference_volume: f64,
    /// Margin cells (reference height above the tip below `d`), their azimuth ϑ and their
    /// weight `β · volume / margin volume`, for the margin-mean tension of eq. 5.2.2.
    margin_cells: Vec<(f64, f64)>,
    /// In a mirror box: for each node of the whole bell, its image in the part and the
    /// signs of x and y (see [`crate::fe::bell_mesh::ReducedBell::images`]).
    images: Option<Vec<(u32, [f64; 2])>>,
    /// Where the box's origin lies in the whole box.
    origin: [f64; 3],
    /// The buffer of [`OblateBellRun::whole_positions`] in a mirror box.
    whole: std::cell::RefCell<Vec<[f64; 3]>>,
}

impl OblateBellRun {
    /// Builds the bell, its laws, the fluid and the step.
    pub fn new(p: &OblateBell) -> Result<Self, String> {
        p.validate()
            .map_err(|(k, r)| format!("parameter `{k}`: {r}"))?;
        let grid = p.grid()?;
        let mirrors = p.symmetry.mirrors();
        let quadratic = p.element == Element::Quadratic;
        let shape = BellShape {
            mirrored: p.shape.mirrored || !p.symmetry.is_none(),
            edge_per_h: if quadratic {
                2.0 * p.shape.edge_per_h
            } else {
                p.shape.edge_per_h
            },
            ..p.shape.clone()
        };
        let whole = shape.mesh(p.h())?;
        // The box's part of the bell: all of it, or the quadrant or half beyond the
        // mirror planes, whose nodes on a plane keep their normal velocity zero.
        let part = if p.symmetry.is_none() {
            None
        } else {
            Some(whole.reduce([mirrors[0], mirrors[1]])?)
        };
        let whole_nodes = whole.nodes;
        let (mesh, part_nodes, images, on_plane, columns, depth) = match part {
            Some(r) => (
                r.mesh,
                r.nodes,
                Some(r.images),
                r.on_plane,
                r.columns,
                r.depth,
            ),
            None => (
                whole.mesh,
                whole_nodes.clone(),
                None,
                Vec::new(),
                whole.columns,
                whole.depth,
            ),
        };
        let cells = mesh.cell_count();
        let tip = -p.shape.d;
        let mut eta = Vec::with_capacity(cells);
        let mut fibres = Vec::with_capacity(cells);
        let mut beta = Vec::with_capacity(cells);
        let mut vartheta = Vec::with_capacity(cells);
        let mut margin_cell = Vec::with_capacity(cells);
        let mesh_volume: Vec<f64> = (0..cells).map(|c| mesh.volume(c)).collect();
        let rules = crate::fe::quadrature::Rules::new(3, BETA_LEVEL);
        for c in 0..cells {
            let v = mesh.cell(c);
            let centroid: [f64; 3] = std::array::from_fn(|i| {
                v.iter().map(|&n| part_nodes[n as usize][i]).sum::<f64>() / 4.0
            });
            eta.push(p.eta_base + (p.eta_top - p.eta_base) * OblateBell::gamma(&centroid));
            let r = (centroid[0].powi(2) + centroid[1].powi(2))
                .sqrt()
                .max(1e-12);
            fibres.push([-centroid[1] / r, centroid[0] / r, 0.0]);
            let mut corners: [[f64; 3]; 4] = std::array::from_fn(|j| part_nodes[v[j] as usize]);
            if shape.mirrored {
                // The 512-point rule is not symmetric under a swap of vertices, which a
                // reflected cell has: β (a function of height) is averaged over the
                // corners taken by height, the same for a cell and its images.
                corners.sort_by(|a, b| a[2].total_cmp(&b[2]));
            }
            beta.push(p.cell_beta(&corners, tip, &rules));
            vartheta.push((centroid[0] / r).clamp(-1.0, 1.0).acos());
            margin_cell.push(centroid[2] - tip < p.shape.d);
        }
        let passive = NeoHookean {
            eta,
            kappa: p.kappa,
            shear: p.shear,
        };
        let q = p.clone();
        let b = beta.clone();
        let theta = vartheta.clone();
        let active = ActiveTension {
            fibres,
            tension: Box::new(move |c, t| {
                if b[c] == 0.0 {
                    0.0
                } else {
                    q.tension() * b[c] * q.alpha(t, theta[c])
                }
            }),
            max_tension: p.tension(),
        };
        let mut laws: Vec<Box<dyn Law<3>>> = vec![Box::new(passive), Box::new(active)];
        if p.barrier_modulus > 0.0 {
            laws.push(Box::new(InversionBarrier {
                modulus: p.barrier_modulus,
                onset: p.barrier_onset,
            }));
        }
        if p.thickness_modulus > 0.0 {
            let across = thickness_directions(&mesh, &depth);
            laws.push(Box::new(ThicknessStiffness::across(
                &across,
                p.thickness_modulus,
            )));
        }
        // The fluid sees every node: a quadratic bell's midpoints follow its vertices.
        let (mut body, part_nodes) = if quadratic {
            let q = QuadraticMesh::promote(mesh, &part_nodes)?;
            let on_plane = q.extend_mask(&on_plane);
            let nodes = q.nodes.clone();
            let mut body = FeBody::quadratic(q, laws);
            body.set_plane_nodes(on_plane);
            (body, nodes)
        } else {
            let mut body = FeBody::new(mesh, laws);
            body.set_plane_nodes(on_plane);
            (body, part_nodes)
        };
        body.point_density = p.point_density;
        if p.dilatation == DilatationPatch::Column {
            body.set_dilatation_patches(columns, p.cell_dilatation);
        }
        let origin = p.origin();
        if shape.mirrored {
            body.mirror_ties = Some(std::array::from_fn(|a| p.center[a] - origin[a]));
        }
        let x0: Vec<[f64; 3]> = part_nodes
            .iter()
            .map(|n| std::array::from_fn(|i| n[i] + p.center[i] - origin[i]))
            .collect();
        let margin: Vec<u32> = (0..whole_nodes.len() as u32)
            .filter(|&n| whole_nodes[n as usize][2] - tip < p.shape.d)
            .collect();
        let apex = (0..whole_nodes.len())
            .filter(|&n| whole_nodes[n][0] == 0.0 && whole_nodes[n][1] == 0.0)
            .max_by(|&a, &b| whole_nodes[a][2].total_cmp(&whole_nodes[b][2]))
            .ok_or("no apex node")? as u32;
        let side = |theta0: f64| -> Vec<u32> {
            margin
                .iter()
                .copied()
                .filter(|&n| {
                    let p = whole_nodes[n as usize];
                    let theta = p[1].atan2(p[0]).abs();
                    (theta - theta0).abs() < PI / 6.0
                })
                .collect()
        };
        let sides = [side(0.0), side(PI)];
        if sides.iter().any(|s| s.is_empty()) {
            return Err("no margin nodes on the sides of the turn".into());
        }
        let margin_volume: f64 = (0..cells)
            .filter(|&c| margin_cell[c])
            .map(|c| mesh_volume[c])
            .sum();
        let margin_cells = (0..cells)
            .filter(|&c| margin_cell[c] && beta[c] > 0.0)
            .map(|c| (vartheta[c], beta[c] * mesh_volume[c] / margin_volume))
            .collect();
        let reference_volume = body.volume(&x0);
        let mut sim = Simulation::new(
            &grid,
            FluidParams::new(1.0, p.mu()).with_advection(p.convection),
            body,
            x0,
            StepParams::new(0.0),
        );
        sim.fluid_mut().set_fringe(p.fringe.clone());
        // Peak speeds of a swimming bell stay near a diameter per period. The tension
        // stiffens the margin most at full activation: the estimate is taken there.
        let period = 1.0 / p.frequency;
        let peak = (0..200)
            .map(|k| k as f64 * period / 200.0)
            .max_by(|a, b| p.alpha(*a, 0.0).total_cmp(&p.alpha(*b, 0.0)))
            .unwrap_or(0.0);
        let mut power = PowerIteration::new(&sim);
        let omega = power.omega_max(&mut sim, peak, POWER_ITERATIONS);
        let estimate = sim.dt_estimate_from(omega, PEAK_SPEED * p.frequency, ADVECTIVE_CFL);
        let dt = if p.dt > 0.0 {
            p.dt
        } else {
            p.dt_fraction * estimate.limit()
        };
        let steps_per_cycle = (1.0 / (p.frequency * dt)).ceil().max(1.0);
        let dt0 = 1.0 / (p.frequency * steps_per_cycle);
        sim.set_dt(dt0);
        if p.frame == Frame::Follow {
            sim.follow_from_here();
        }
        Ok(OblateBellRun {
            sim,
            dt0,
            power: p.adaptive_dt.then_some(power),
            nodes: BellNodes {
                margin,
                apex,
                sides,
                reference: whole_nodes,
            },
            params: p.clone(),
            estimate,
            reference_volume,
            margin_cells,
            images,
            origin,
            whole: std::cell::RefCell::new(Vec::new()),
        })
    }

    /// The whole bell's node positions in the whole box: the simulated ones, or, in a
    /// mirror box, every node of the whole mesh as the reflection of its image in the
    /// part (rebuilt in a buffer kept for it, so a step's measurement allocates nothing).
    pub fn whole_positions(&self) -> WholePositions<'_> {
        let x = self.sim.positions();
        let shifted = self.sim.shift() != [0; 3];
        let lab = self.sim.offset();
        let Some(images) = &self.images else {
            // The whole mesh's vertices: a quadratic bell's midpoints come after them.
            let x = &x[..self.nodes.reference.len()];
            if !shifted {
                return WholePositions::Simulated(x);
            }
            let mut buf = self.whole.borrow_mut();
            buf.clear();
            buf.extend(x.iter().map(|p| std::array::from_fn(|a| p[a] + lab[a])));
            drop(buf);
            return WholePositions::Reflected(self.whole.borrow());
        };
        // A mirror axis never shifts, so the offset is along the others only.
        let o: [f64; 3] = std::array::from_fn(|a| self.origin[a] + lab[a]);
        let mut buf = self.whole.borrow_mut();
        buf.clear();
        buf.extend(images.iter().map(|&(k, s)| {
            let p = x[k as usize];
            [o[0] + s[0] * p[0], o[1] + s[1] * p[1], p[2] + o[2]]
        }));
        drop(buf);
        WholePositions::Reflected(self.whole.borrow())
    }

    /// The y-vorticity on the xz-plane through the bell's initial axis, with the cut of the
    /// bell's surface by that plane as its outline (seed Fig. 4.2).
    pub fn field_slice(&self) -> crate::vorticity::FieldSlice {
        use crate::vorticity::{plane_cut, plane_index, vorticity_y_plane};
        let g = self.sim.grid();
        let [nx, _, nz] = g.n();
        let [hx, hy, hz] = g.h();
        let [lx, _, lz] = g.len();
        let o = self.origin;
        // The cell-centre plane just above the axis (a whole box rounds the half up).
        let j = if g.mirror()[1] {
            0
        } else {
            plane_index(g, self.params.center[1])
        };
        let y0 = (j as f64 + 0.5) * hy;
        let w = vorticity_y_plane(g, self.sim.fluid().velocity(), j);
        let mesh = &self.sim.structure().mesh;
        let facets = mesh.boundary_facets();
        // The part's faces on the mirror plane x = 0 are inside the whole bell: no outline.
        let mut outline: Vec<Vec<[f64; 2]>> = plane_cut(mesh, &facets, self.sim.positions(), y0)
            .into_iter()
            .filter(|s| !(g.mirror()[0] && s.iter().all(|p| p[0] == 0.0)))
            .map(|s| s.iter().map(|p| [p[0] + o[0], p[1]]).collect())
            .collect();
        let (na, extent, values) = if g.mirror()[0] {
            // The whole plane: ω_y is odd under x -> 2 x_c - x, and the lattice points
            // i h, i = -(n - 1) ... n - 1, about the axis stand for the whole box's.
            let na = 2 * nx - 1;
            let mut v = vec![0.0f32; na * nz];
            for k in 0..nz {
                for i in 0..nx {
                    let val = w[i + nx * k] as f32;
                    v[(nx - 1 + i) + na * k] = val;
                    v[(nx - 1 - i) + na * k] = -val;
                }
            }
            let mirrored: Vec<Vec<[f64; 2]>> = outline
                .iter()
                .map(|s| s.iter().map(|p| [2.0 * o[0] - p[0], p[1]]).collect())
                .collect();
            outline.extend(mirrored);
            let half = (nx as f64 - 0.5) * hx;
            (na, [o[0] - half, o[0] + half, -0.5 * hz, lz - 0.5 * hz], v)
        } else {
            (
                nx,
                [-0.5 * hx, lx - 0.5 * hx, -0.5 * hz, lz - 0.5 * hz],
                w.iter().map(|&v| v as f32).collect(),
            )
        };
        crate::vorticity::FieldSlice {
            t: self.sim.time(),
            label: format!("ω_y at y = {:.2}", y0 + o[1]),
            na,
            nb: nz,
            extent,
            values,
            outline,
        }
    }

    /// Steps per cycle (of the starting step, for an adaptive run).
    pub fn steps_per_cycle(&self) -> u64 {
        (1.0 / (self.params.frequency * self.dt0)).round() as u64
    }

    /// The time in `[t0, t1]` when the activation is strongest anywhere on the margin
    /// (sampled): the structure is stiffest then.
    fn stiffest_time(&self, t0: f64, t1: f64) -> f64 {
        let strongest = |t: f64| {
            (0..=8)
                .map(|k| self.params.alpha(t, PI * k as f64 / 8.0))
                .fold(f64::MIN, f64::max)
        };
        (0..=8)
            .map(|k| t0 + (t1 - t0) * k as f64 / 8.0)
            .max_by(|a, b| strongest(*a).total_cmp(&strongest(*b)))
            .unwrap_or(t0)
    }

    /// The step for `[now, t_end]` of an adaptive run: `dt_fraction` × the estimate at the
    /// current shape, the strongest tension of the interval and the current peak flow
    /// speed, at most [`MAX_STEP_GROWTH`] × the last step, shortened so that a whole
    /// number of steps ends exactly at `t_end`. Returns the step and their number.
    fn adaptive_step(&mut self, t_end: f64) -> Result<(f64, u64), Diverged> {
        let now = self.sim.time();
        let probe = self.stiffest_time(now, t_end);
        let mut power = self
            .power
            .take()
            .expect("an adaptive run keeps its power iteration");
        let omega = power.omega_max(&mut self.sim, probe, WARM_ITERATIONS);
        self.power = Some(power);
        let flow = self.sim.fluid().max_speed().into_iter().fold(0.0, f64::max);
        let speed = flow.max(PEAK_SPEED * self.params.frequency);
        let estimate = self.sim.dt_estimate_from(omega, speed, ADVECTIVE_CFL);
        let target = (self.params.dt_fraction * estimate.limit())
            .min(MAX_STEP_GROWTH * self.sim.params().dt);
        let floor = self.dt0 * STEP_FLOOR;
        if target.is_nan() || target < floor {
            return Err(Diverged {
                reason: Divergence::StepCollapsed { dt: target, floor },
                step: self.sim.steps(),
                time: now,
            });
        }
        let n = ((t_end - now) / target).ceil().max(1.0);
        Ok(((t_end - now) / n, n as u64))
    }

    /// The bell axis `(x, y)`: the centroid of the whole bell's nodes `x`.
    fn axis(x: &[[f64; 3]]) -> [f64; 2] {
        let n = x.len() as f64;
        [
            x.iter().map(|p| p[0]).sum::<f64>() / n,
            x.iter().map(|p| p[1]).sum::<f64>() / n,
        ]
    }

    /// Mean distance of the margin nodes of `x` (the whole bell) from the axis.
    fn margin_radius(&self, x: &[[f64; 3]], axis: [f64; 2]) -> f64 {
        let m = &self.nodes.margin;
        m.iter()
            .map(|&k| {
                let p = x[k as usize];
                ((p[0] - axis[0]).powi(2) + (p[1] - axis[1]).powi(2)).sqrt()
            })
            .sum::<f64>()
            / m.len().max(1) as f64
    }

    /// Active tension averaged over the margin's volume (eq. 5.2.2's `T_i`).
    pub fn margin_tension(&self, t: f64) -> f64 {
        let p = &self.params;
        if p.wave_travel == 0.0 {
            let w: f64 = self.margin_cells.iter().map(|&(_, w)| w).sum();
            return p.tension() * p.alpha(t, 0.0) * w;
        }
        p.tension()
            * self
                .margin_cells
                .iter()
                .map(|&(theta, w)| w * p.alpha(t, theta))
                .sum::<f64>()
    }

    /// What the per-step work and cost of transport need: time, margin radius, apex height.
    fn stroke_state(&self) -> [f64; 3] {
        let x = self.whole_positions();
        let radius = self.margin_radius(&x, Self::axis(&x));
        [self.sim.time(), radius, x[self.nodes.apex as usize][2]]
    }

    /// The bell's state now.
    pub fn sample(&self) -> BellSample {
        let whole = self.whole_positions();
        let x = &whole[..];
        let axis = Self::axis(x);
        let m = &self.nodes.margin;
        let radius = self.margin_radius(x, axis);
        let t = self.sim.time();
        let tension = self.margin_tension(t);
        let mz = m.iter().map(|&k| x[k as usize][2]).sum::<f64>() / m.len().max(1) as f64;
        let apex = x[self.nodes.apex as usize];
        let tilt_deg = (apex[0] - axis[0]).atan2(apex[2] - mz).to_degrees();
        let mean = |nodes: &[u32]| -> [f64; 3] {
            let n = nodes.len() as f64;
            std::array::from_fn(|i| nodes.iter().map(|&k| x[k as usize][i]).sum::<f64>() / n)
        };
        let (a, b) = (mean(&self.nodes.sides[0]), mean(&self.nodes.sides[1]));
        let offset_deg = (a[2] - b[2]).atan2(a[0] - b[0]).to_degrees();
        BellSample {
            t,
            margin_radius: radius,
            apex_z: apex[2],
            volume_ratio: self.sim.structure().volume(self.sim.positions()) / self.reference_volume,
            margin_tension: tension,
            tilt_deg,
            offset_deg,
        }
    }

    /// The downward momentum and the energy the fringe took in the steps since the last
    /// call, of the whole box (a mirror box holds a half or a quarter of it); zeros
    /// without one.
    fn fringe_taken(&mut self) -> [f64; 2] {
        let parts = self
            .params
            .symmetry
            .mirrors()
            .iter()
            .filter(|&&m| m)
            .count();
        let whole = (1 << parts) as f64;
        self.sim.fluid_mut().take_fringe().map_or([0.0; 2], |t| {
            [whole * t.downward_momentum, whole * t.energy]
        })
    }

    /// Moves the box `cells` whole cells along periodic axis `axis` (see
    /// [`Simulation::shift_cells`]); the reported positions stay in the lab frame.
    pub fn shift_cells(&mut self, axis: usize, cells: i64) {
        self.sim.shift_cells(axis, cells);
    }

    /// Advances `n` steps, sampling every `every`; stops at a divergence.
    pub fn run(&mut self, n: u64, every: u64, out: &mut Vec<BellSample>) -> Result<(), Diverged> {
        for k in 0..n {
            self.sim.step()?;
            if (k + 1) % every.max(1) == 0 {
                out.push(self.sample());
            }
        }
        Ok(())
    }
}

/// One propulsive cycle of a bell job.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct BellCycle {
    /// 1-based cycle number.
    pub cycle: u64,
    /// Mean margin radius at the cycle's start, its minimum and its end.
    pub radius: [f64; 3],
    /// Largest contraction `1 − min / start` of the margin radius.
    pub contraction: f64,
    /// Apex height at the cycle's start and end.
    pub apex: [f64; 2],
    /// Mean forward speed of the apex over the cycle.
    pub mean_speed: f64,
    /// Change of the axis tilt over the cycle, degrees (turning: the angular displacement).
    pub tilt_change_deg: f64,
    /// Change of the margin-tip offset angle over the cycle, degrees.
    pub offset_change_deg: f64,
    /// Axis tilt at the cycle's end, degrees from the start (+z).
    pub tilt_end_deg: f64,
    /// Offset angle of the inside against the outside of the turn at the cycle's end,
    /// degrees: the seed's angular displacement at the end of each turning cycle (Fig. 6.3).
    pub offset_end_deg: f64,
    /// Largest radial displacement of the margin, `max R − min R` over the cycle
    /// (eq. 5.2.4's `D_max^rad`).
    pub radial_excursion: f64,
    /// Work of the cycle, `Σ_i |ΔR_i| T_i` over its steps (eq. 5.2.3 summed, not averaged
    /// per step, so that it does not depend on dt; model notes).
    pub work: f64,
    /// Cost of transport, the cycle's work per unit distance the apex advanced
    /// (eq. 5.2.2 as a ratio of sums; absent when the apex did not move).
    pub cot: Option<f64>,
    /// Strouhal number `f D_max^rad / U_avg` (eq. 5.2.4; absent unless the bell advanced).
    pub strouhal: Option<f64>,
    /// The downward momentum (along z, ≤ 0) the fringe brought to rest over the cycle, of
    /// the whole box: the wake's jet leaving the box (the net momentum through any plane of
    /// a periodic box is the same, zero for a bell's own wake). Absent without a fringe.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub fringe_momentum: Option<f64>,
    /// The kinetic energy the fringe took out over the cycle, of the whole box. Absent
    /// without a fringe.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub fringe_energy: Option<f64>,
}

/// What one bell job reports.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct OblateReport {
    /// The parameters run.
    pub params: OblateBell,
    /// Grid cells per axis.
    pub grid: [usize; 3],
    /// Tetrahedra and nodes.
    pub cells: usize,
    /// Nodes.
    pub nodes: usize,
    /// Quadrature points at the end.
    pub quadrature_points: usize,
    /// Time step (the last one, for an adaptive run).
    pub dt: f64,
    /// Smallest and largest step taken.
    #[serde(default)]
    pub dt_range: Option<[f64; 2]>,
    /// Steps taken.
    #[serde(default)]
    pub steps: u64,
    /// Step estimates of an adaptive run: one per segment, plus those inside segments.
    #[serde(default)]
    pub estimates: u64,
    /// The stable-step estimate of the undeformed bell at peak tension.
    pub dt_estimate: DtEstimate,
    /// Steps per cycle.
    pub steps_per_cycle: u64,
    /// How it ended: None completed, or the divergence.
    pub diverged: Option<Diverged>,
    /// Per-cycle measurements.
    pub cycles: Vec<BellCycle>,
    /// Largest `|V/V₀ − 1|` of the solid.
    pub max_volume_drift: f64,
    /// Mean change per cycle of the offset angle of the inside against the outside of
    /// the turn, from the end of cycle 1 to the end of the last (the first cycle's
    /// start-up turn left out), degrees; absent before two cycles.
    pub turn_rate_deg: Option<f64>,
    /// The same for the axis tilt.
    pub tilt_rate_deg: Option<f64>,
    /// Mean change per cycle of the cycle-averaged offset angle, from cycle 1 to the last:
    /// the offset swings by ±15° within a cycle, so its mean over the cycle's samples is
    /// a steadier measure of the turn than its value at one instant; absent before two
    /// cycles.
    #[serde(default)]
    pub turn_rate_mean_deg: Option<f64>,
    /// The same for the axis tilt (it swings by about ±5° within a cycle).
    #[serde(default)]
    pub tilt_rate_mean_deg: Option<f64>,
    /// The samples (20 per cycle).
    pub series: Vec<BellSample>,
    /// Wall seconds of the stepping.
    pub wall_seconds: f64,
    /// With a following frame: the whole cells the box has moved along x, y and z.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub box_shift: Option<[i64; 3]>,
}

/// Mean change per cycle of a sampled quantity averaged over each cycle's samples
/// (`(t, value)` with `t` in `((c−1)/f, c/f]`), from cycle 1 to cycle `cycles`; None
/// before two cycles. The turning angles swing by ±5…15° within a cycle, so the cycle
/// means measure the turn more steadily than the value at one instant. Public so that a
/// report can compute it from a stored series for jobs that predate a metric.
pub fn cycle_mean_rate(samples: &[(f64, f64)], cycles: usize, f: f64) -> Option<f64> {
    if cycles < 2 {
        return None;
    }
    let mean = |c: usize| {
        let (t0, t1) = ((c - 1) as f64 / f, c as f64 / f);
        let tol = 1e-9 / f;
        let v: Vec<f64> = samples
            .iter()
            .filter(|s| s.0 > t0 + tol && s.0 <= t1 + tol)
            .map(|s| s.1)
            .collect();
        (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64)
    };
    Some((mean(cycles)? - mean(1)?) / (cycles - 1) as f64)
}

/// Progress of a bell job between steps: everything its report needs, so that a
/// checkpoint carries it and a resumed job reports bit for bit what an uninterrupted one
/// does.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
struct Progress {
    series: Vec<BellSample>,
    done: Vec<BellCycle>,
    cycle_start: BellSample,
    min_radius: f64,
    /// Largest margin radius of the open cycle.
    max_radius: f64,
    /// Work of the open cycle so far.
    work: f64,
    /// `[t, margin radius, apex z]` after the last step.
    last: [f64; 3],
    diverged: Option<Diverged>,
    wall_seconds: f64,
    /// Segments completed (adaptive runs).
    #[serde(default)]
    segment: u64,
    /// Steps left in the open segment (adaptive runs).
    #[serde(default)]
    segment_steps_left: u64,
    /// Smallest and largest step taken so far.
    #[serde(default)]
    dt_range: Option<[f64; 2]>,
    /// The power iteration's vector, in a checkpoint only (adaptive runs).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    power: Vec<[f64; 3]>,
    /// Node positions the quadrature rule in use was built at, in a checkpoint only.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    rule: Vec<[f64; 3]>,
    /// Margin radius at the last estimate (adaptive runs).
    #[serde(default)]
    estimate_radius: f64,
    /// Estimates made so far (adaptive runs).
    #[serde(default)]
    estimates: u64,
    /// Downward momentum and energy the fringe took in the open cycle so far.
    #[serde(default)]
    fringe: [f64; 2],
}

impl Progress {
    fn start(run: &OblateBellRun) -> Self {
        let first = run.sample();
        Progress {
            series: vec![first],
            done: Vec::new(),
            cycle_start: first,
            min_radius: first.margin_radius,
            max_radius: first.margin_radius,
            work: 0.0,
            last: run.stroke_state(),
            diverged: None,
            wall_seconds: 0.0,
            segment: 0,
            segment_steps_left: 0,
            dt_range: None,
            power: Vec::new(),
            rule: Vec::new(),
            estimate_radius: first.margin_radius,
            estimates: 0,
            fringe: [0.0; 2],
        }
    }
}

/// A bell job of a fixed number of cycles that advances in pieces.
pub struct OblateJob {
    /// The run.
    pub run: OblateBellRun,
    cycles: u64,
    progress: Progress,
}

impl OblateJob {
    /// A job of `cycles` cycles.
    pub fn new(params: &OblateBell, cycles: u64) -> Result<Self, String> {
        if cycles == 0 {
            return Err("cycles must be at least 1".into());
        }
        let run = OblateBellRun::new(params)?;
        let progress = Progress::start(&run);
        Ok(OblateJob {
            run,
            cycles,
            progress,
        })
    }

    /// Steps of the whole job (projected from the steps so far for an adaptive run).
    pub fn total_steps(&self) -> u64 {
        let fixed = self.cycles * self.run.steps_per_cycle();
        if !self.adaptive() || self.progress.segment == 0 {
            return fixed;
        }
        let segments = self.cycles * SEGMENTS_PER_CYCLE;
        let per_segment = self.run.sim.steps() as f64 / self.progress.segment as f64;
        (per_segment * segments as f64).round() as u64
    }

    fn adaptive(&self) -> bool {
        self.run.power.is_some()
    }

    /// Whether nothing is left to do.
    pub fn done(&self) -> bool {
        self.progress.diverged.is_some()
            || if self.adaptive() {
                self.progress.segment >= self.cycles * SEGMENTS_PER_CYCLE
            } else {
                self.run.sim.steps() >= self.total_steps()
            }
    }

    /// Advances by at most `max_steps`; returns whether the job is done.
    pub fn advance(&mut self, max_steps: u64) -> bool {
        let start = std::time::Instant::now();
        let spc = self.run.steps_per_cycle();
        let every = (spc / 20).max(1);
        let adaptive = self.adaptive();
        let reestimate =
            self.run.params.reestimate_radius / self.run.params.cells_per_length as f64;
        let mut left = max_steps;
        while left > 0 && !self.done() {
            if adaptive && self.progress.segment_steps_left == 0 {
                if let Err(e) = self.estimate_step(false) {
                    self.progress.diverged = Some(e);
                    self.close_cycle();
                    break;
                }
            }
            if let Err(e) = self.run.sim.step() {
                self.progress.diverged = Some(e);
                self.close_cycle();
                break;
            }
            left -= 1;
            let dt = self.run.sim.params().dt;
            let now = self.run.stroke_state();
            let taken = self.run.fringe_taken();
            let p = &mut self.progress;
            p.fringe[0] += taken[0];
            p.fringe[1] += taken[1];
            p.work += (now[1] - p.last[1]).abs() * self.run.margin_tension(now[0]);
            p.min_radius = p.min_radius.min(now[1]);
            p.max_radius = p.max_radius.max(now[1]);
            p.last = now;
            p.dt_range = Some(match p.dt_range {
                Some([lo, hi]) => [lo.min(dt), hi.max(dt)],
                None => [dt, dt],
            });
            if adaptive {
                // Segments end at exact times, so samples and cycles are closed by time.
                p.segment_steps_left -= 1;
                let moved = (now[1] - p.estimate_radius).abs();
                if reestimate > 0.0 && p.segment_steps_left > 0 && moved > reestimate {
                    if let Err(e) = self.estimate_step(true) {
                        self.progress.diverged = Some(e);
                        self.close_cycle();
                        break;
                    }
                }
                let p = &mut self.progress;
                if p.segment_steps_left == 0 {
                    p.segment += 1;
                    let closes_cycle = p.segment.is_multiple_of(SEGMENTS_PER_CYCLE);
                    self.progress.series.push(self.run.sample());
                    if closes_cycle {
                        self.close_cycle();
                    }
                }
                continue;
            }
            let n = self.run.sim.steps();
            if n.is_multiple_of(every) {
                self.progress.series.push(self.run.sample());
            }
            if n.is_multiple_of(spc) {
                self.close_cycle();
            }
        }
        self.progress.wall_seconds += start.elapsed().as_secs_f64();
        self.done()
    }

    /// A new step for the rest of the open segment, which still ends on time. At a
    /// segment's start it is taken as estimated; `within` a segment it is taken only if
    /// it shrinks the step (it grows at segment starts).
    fn estimate_step(&mut self, within: bool) -> Result<(), Diverged> {
        let t_end = (self.progress.segment + 1) as f64
            / (SEGMENTS_PER_CYCLE as f64 * self.run.params.frequency);
        let (dt, n) = self.run.adaptive_step(t_end)?;
        // Re-splitting the rest of a segment for a change in the last bits (or 1 %) is
        // not worth a different trajectory.
        if !within || dt < MID_SEGMENT_SHRINK * self.run.sim.params().dt {
            self.run.sim.set_dt(dt);
            self.progress.segment_steps_left = n;
        }
        self.progress.estimate_radius = self.progress.last[1];
        self.progress.estimates += 1;
        Ok(())
    }

    fn close_cycle(&mut self) {
        let p = &mut self.progress;
        let last = self.run.sample();
        let first = p.cycle_start;
        let min = p.min_radius.min(last.margin_radius);
        let f = self.run.params.frequency;
        let advance = last.apex_z - first.apex_z;
        let mean_speed = advance * f;
        let radial_excursion = p.max_radius.max(last.margin_radius) - min;
        p.done.push(BellCycle {
            cycle: p.done.len() as u64 + 1,
            radius: [first.margin_radius, min, last.margin_radius],
            contraction: 1.0 - min / first.margin_radius,
            apex: [first.apex_z, last.apex_z],
            mean_speed,
            tilt_change_deg: last.tilt_deg - first.tilt_deg,
            offset_change_deg: last.offset_deg - first.offset_deg,
            tilt_end_deg: last.tilt_deg,
            offset_end_deg: last.offset_deg,
            radial_excursion,
            work: p.work,
            cot: metrics::cost_of_transport(p.work, advance.abs()),
            strouhal: metrics::strouhal(f, radial_excursion, mean_speed),
            fringe_momentum: self.run.params.fringe.as_ref().map(|_| p.fringe[0]),
            fringe_energy: self.run.params.fringe.as_ref().map(|_| p.fringe[1]),
        });
        p.fringe = [0.0; 2];
        p.cycle_start = last;
        p.min_radius = last.margin_radius;
        p.max_radius = last.margin_radius;
        p.work = 0.0;
    }

    /// The samples so far (20 per cycle).
    pub fn series(&self) -> &[BellSample] {
        &self.progress.series
    }

    /// The report so far.
    pub fn report(&self) -> OblateReport {
        let run = &self.run;
        let p = &self.progress;
        let max_volume_drift = p
            .series
            .iter()
            .map(|s| (s.volume_ratio - 1.0).abs())
            .fold(0.0, f64::max);
        let g = run.sim.grid().n();
        let rate = |f: fn(&BellCycle) -> f64| {
            let (first, last) = (p.done.first()?, p.done.last()?);
            (p.done.len() >= 2).then(|| (f(last) - f(first)) / (p.done.len() - 1) as f64)
        };
        let mean_rate = |value: fn(&BellSample) -> f64| {
            let samples: Vec<(f64, f64)> = p.series.iter().map(|s| (s.t, value(s))).collect();
            cycle_mean_rate(&samples, p.done.len(), run.params.frequency)
        };
        OblateReport {
            params: run.params.clone(),
            grid: [g[0], g[1], g[2]],
            cells: run.sim.structure().mesh.cell_count(),
            nodes: run.sim.structure().mesh.node_count(),
            quadrature_points: run.sim.structure().quadrature_points(),
            dt: run.sim.params().dt,
            dt_range: p.dt_range,
            steps: run.sim.steps(),
            estimates: p.estimates,
            dt_estimate: run.estimate,
            steps_per_cycle: run.steps_per_cycle(),
            diverged: p.diverged.clone(),
            cycles: p.done.clone(),
            max_volume_drift,
            turn_rate_deg: rate(|c| c.offset_end_deg),
            tilt_rate_deg: rate(|c| c.tilt_end_deg),
            turn_rate_mean_deg: mean_rate(|s| s.offset_deg),
            tilt_rate_mean_deg: mean_rate(|s| s.tilt_deg),
            series: p.series.clone(),
            wall_seconds: p.wall_seconds,
            box_shift: (run.params.frame == Frame::Follow).then(|| run.sim.shift()),
        }
    }

    /// Identity of the configuration a checkpoint belongs to.
    pub fn config_id(&self) -> String {
        use sha2::{Digest, Sha256};
        let spec = serde_json::json!({"scene": "oblate_bell", "params": self.run.params, "cycles": self.cycles,
            "dt": self.run.dt0});
        Sha256::digest(spec.to_string().as_bytes())
            .iter()
            .map(|b| format!("{b:02x}"))
            .collect()
    }

    /// Writes a checkpoint (simulation and measurements) atomically.
    pub fn save_checkpoint(
        &self,
        path: &std::path::Path,
    ) -> Result<(), crate::checkpoint::CheckpointError> {
        let mut progress = self.progress.clone();
        if let Some(power) = &self.run.power {
            progress.power = power.vector().to_vec();
        }
        progress.rule = self.run.sim.structure().rule_positions().to_vec();
        let extra = serde_json::to_string(&progress).expect("progress serialises");
        crate::checkpoint::save_with_extra(&self.run.sim, path, &self.config_id(), &extra)
    }

    /// Continues from a checkpoint of this same job.
    pub fn resume(
        &mut self,
        path: &std::path::Path,
    ) -> Result<(), crate::checkpoint::CheckpointError> {
        let id = self.config_id();
        let extra = crate::checkpoint::load_with_extra(&mut self.run.sim, path, &id)?;
        let mut progress: Progress = serde_json::from_str(&extra).map_err(|e| {
            crate::checkpoint::CheckpointError::Corrupt(format!("measurements: {e}"))
        })?;
        if let Some(power) = self.run.power.as_mut() {
            if progress.power.len() != self.run.sim.positions().len() {
                return Err(crate::checkpoint::CheckpointError::Corrupt(
                    "adaptive run without its power-iteration vector".into(),
                ));
            }
            power.set_vector(&progress.power);
        }
        progress.power = Vec::new();
        let rule = std::mem::take(&mut progress.rule);
        if !rule.is_empty() {
            if rule.len() != self.run.sim.positions().len() {
                return Err(crate::checkpoint::CheckpointError::Corrupt(
                    "quadrature rule of another mesh".into(),
                ));
            }
            let grid = self.run.sim.grid().clone();
            self.run.sim.structure_mut().restore_rule(&grid, &rule);
            self.run.sim.refresh_node_velocity();
        }
        self.progress = progress;
        Ok(())
    }
}

impl OblateBellRun {
    /// Runs `cycles` cycles (stopping early at a divergence) and reports.
    pub fn run_cycles(self, cycles: u64) -> OblateReport {
        let mut job = OblateJob {
            cycles,
            progress: Progress::start(&self),
            run: self,
        };
        while !job.advance(u64::MAX) {}
        job.report()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stiffness_and_activation_fields_follow_the_seed() {
        let p = OblateBell::default();
        // γ: 1 on the axis above the centre, 0 at and below the equator.
        assert!((OblateBell::gamma(&[0.0, 0.0, 0.5]) - 1.0).abs() < 1e-12);
        assert_eq!(OblateBell::gamma(&[0.6, 0.0, -0.05]), 0.0);
        assert!((OblateBell::gamma(&[0.5, 0.0, 0.5]) - 0.5).abs() < 1e-12);
        // β: the muscle acts on the lowest 0.035 L of the margin only.
        assert!((p.beta(0.0) - 1.0).abs() < 1e-9 && p.beta(0.034) > 0.99);
        assert_eq!(p.beta(0.036), 0.0);
        // α rises during the first half of the cycle and is released in the second.
        let a: Vec<f64> = (0..20).map(|k| p.alpha(k as f64 * 0.1, 0.0)).collect();
        assert!(a.iter().all(|&v| (0.0..=1.0).contains(&v)));
        let peak = a.iter().cloned().fold(0.0, f64::max);
        // The seed's slow release (θ_r = 6) caps the peak near 0.82.
        assert!(peak > 0.8 && a[0] < 0.2 && a[19] < 0.2, "{a:?}");
        // Periodic with period 1/f.
        assert!((p.alpha(0.3, 0.0) - p.alpha(2.3, 0.0)).abs() < 1e-12);
        // The turning wave reaches the far side (ϑ = π) v time units later.
        let q = OblateBell::turning();
        let t = 2.5;
        assert!((q.alpha(t, PI) - q.alpha(t - q.wave_travel, 0.0)).abs() < 1e-12);
        assert!(p.validate().is_ok() && q.validate().is_ok());
        assert!(p.with_overrides(&[("t_max".into(), "-1".into())]).is_err());
    }

    #[test]
    fn a_slow_turning_wave_completes_its_contraction_across_the_cycle_boundary() {
        let periodic = OblateBell {
            wave_travel: 2.0,
            ..OblateBell::turning_cycle_pulse()
        };
        let literal = OblateBell {
            wave_periodic: false,
            ..periodic.clone()
        };
        let period = 1.0 / periodic.frequency;
        let (before, after) = (period - 1e-9, period + 1e-9);
        // The far side contracts from 2/3 to 1.07 of a cycle: the literal reading cuts it.
        assert!(literal.alpha(before, PI) > 0.99 && literal.alpha(after, PI) < 1e-3);
        // Its own periodic phase carries it through, continuously.
        let jump = (periodic.alpha(after, PI) - periodic.alpha(before, PI)).abs();
        assert!(periodic.alpha(after, PI) > 0.99 && jump < 1e-6, "{jump}");
        // Every point's activation is periodic, and the far side is the near side late
        // (times away from a phase wrap, where eq. 4.2.16's offset t0 = −0.1 makes α
        // step from 1e-7 to 0.04 in both readings, as it does at ϑ = 0 every cycle).
        for t in [0.4, 2.1, 3.7, 4.4] {
            let t = t + 2.0 * period;
            assert!((periodic.alpha(t, PI) - periodic.alpha(t + period, PI)).abs() < 1e-12);
            assert!((periodic.alpha(t, PI) - periodic.alpha(t - 2.0, 0.0)).abs() < 1e-12);
        }
        // Before the first pulse reaches the far side there is no phantom earlier one.
        assert!(periodic.alpha(0.5, PI) < 1e-3);
        // Where no contraction outlasts the cycle the readings agree: the near side, and
        // the uniform activation of ch. 4.
        let ch4 = OblateBell::default();
        let ch4p = OblateBell {
            wave_periodic: true,
            ..ch4.clone()
        };
        for k in 0..60 {
            let t = k as f64 * 0.1;
            assert_eq!(periodic.alpha(t, 0.0), literal.alpha(t, 0.0));
            assert_eq!(ch4.alpha(t, 1.0), ch4p.alpha(t, 1.0));
        }
    }

    #[test]
    fn table_6_1_pulse_lasts_0_4_time_units_and_ends_within_the_cycle() {
        let p = OblateBell::turning();
        let period = 1.0 / p.frequency;
        for v in [0.2, 1.0, 2.0] {
            let q = OblateBell {
                wave_travel: v,
                ..p.clone()
            };
            let literal = OblateBell {
                wave_periodic: false,
                ..q.clone()
            };
            for vartheta in [0.0, 1.0, PI] {
                // Time above half activation over one cycle, sampled at 1e-4: τ_len = 0.4 s,
                // not 0.4 cycles.
                let above = (0..(period / 1e-4).round() as usize)
                    .filter(|&k| q.alpha(k as f64 * 1e-4, vartheta) > 0.5)
                    .count() as f64
                    * 1e-4;
                assert!((above - 0.4).abs() < 2e-3, "v {v}, ϑ {vartheta}: {above}");
                // Every point, the far side of the slow wave too, has let go before the
                // next pulse: the two readings of eq. 6.2.2 agree (to the sigmoid's tail).
                assert!(q.alpha(period - 1e-9, vartheta) < 1e-3);
                for k in 0..90 {
                    let t = period + k as f64 * 0.1;
                    let d = (q.alpha(t, vartheta) - literal.alpha(t, vartheta)).abs();
                    assert!(d < 1e-3, "v {v}, ϑ {vartheta}, t {t}: {d}");
                }
            }
        }
    }

    #[test]
    fn the_cycle_mean_rate_ignores_the_swing_within_a_cycle() {
        // A turn of 2° per cycle under a ±15° swing at the pulse frequency: the
        // end-of-cycle samples see the swing's phase, the cycle means do not.
        let f = 1.0 / 3.0;
        let series: Vec<(f64, f64)> = (0..=100)
            .map(|k| {
                let t = k as f64 / (20.0 * f);
                (t, 2.0 * f * t + 15.0 * (2.0 * PI * f * t + 0.3).sin())
            })
            .collect();
        let rate = cycle_mean_rate(&series, 5, f).unwrap();
        assert!((rate - 2.0).abs() < 1e-9, "{rate}");
        assert_eq!(cycle_mean_rate(&series, 1, f), None);
    }

    fn coarse_adaptive() -> OblateBell {
        OblateBell {
            cells_per_length: 8,
            domain: [2.0, 2.0, 2.5],
            center: [1.0, 1.0, 1.0],
            adaptive_dt: true,
            dt_fraction: 0.8,
            ..Default::default()
        }
    }

    #[test]
    fn adaptive_estimate_tracks_a_cold_one() {
        // Through a contraction, the warm re-estimate of a segment (four iterations from
        // the last vector) agrees with sixty iterations from a random start.
        let mut job = OblateJob::new(&coarse_adaptive(), 1).unwrap();
        for _ in 0..4 {
            let target = job.progress.segment + 3;
            while job.progress.segment < target {
                job.advance(1);
            }
            let t = job.run.sim.time();
            let mut warm = job.run.power.clone().unwrap();
            let w = warm.omega_max(&mut job.run.sim, t, WARM_ITERATIONS);
            let mut cold = PowerIteration::new(&job.run.sim);
            let c = cold.omega_max(&mut job.run.sim, t, POWER_ITERATIONS);
            // The top frequencies lie close together, so neither iteration has fully
            // separated them; the warm one may sit a little either side.
            eprintln!("t = {t:.3}: warm/cold − 1 = {:+.4}", w / c - 1.0);
            assert!((w / c - 1.0).abs() < 0.02, "t = {t}: warm {w}, cold {c}");
        }
    }

    #[test]
    fn adaptive_steps_end_segments_on_time_and_follow_the_estimate() {
        let p = coarse_adaptive();
        let mut job = OblateJob::new(&p, 1).unwrap();
        while !job.advance(u64::MAX) {}
        let r = job.report();
        assert!(r.diverged.is_none(), "{:?}", r.diverged);
        assert_eq!(r.cycles.len(), 1);
        // One sample per twentieth of the cycle, each at its exact time.
        assert_eq!(r.series.len(), SEGMENTS_PER_CYCLE as usize + 1);
        for (k, s) in r.series.iter().enumerate() {
            let t = k as f64 / (SEGMENTS_PER_CYCLE as f64 * p.frequency);
            assert!((s.t - t).abs() < 1e-9, "sample {k} at {}", s.t);
        }
        // The step moved with the bell's stiffness, within the growth limit's reach.
        let [lo, hi] = r.dt_range.unwrap();
        assert!(hi > 1.1 * lo, "steps {lo}..{hi}");
        assert!(hi <= MAX_STEP_GROWTH.powi(20) * r.dt_estimate.limit());
    }

    #[test]
    fn re_estimates_within_segments_only_ever_shorten_the_step() {
        let run = |reestimate_radius: f64| {
            let p = OblateBell {
                reestimate_radius,
                ..coarse_adaptive()
            };
            let mut job = OblateJob::new(&p, 1).unwrap();
            while !job.advance(u64::MAX) {}
            job.report()
        };
        let plain = run(0.0);
        assert_eq!(plain.estimates, SEGMENTS_PER_CYCLE);
        // A hundredth of a cell: the contraction re-estimates within most segments.
        let r = run(0.01);
        assert!(r.diverged.is_none(), "{:?}", r.diverged);
        assert!(
            r.estimates > 3 * SEGMENTS_PER_CYCLE,
            "{} estimates",
            r.estimates
        );
        // The extra estimates only shorten steps (and leave the power iteration more
        // converged for the next segment): at L/8 the ch. 4 bell takes a few more steps
        // and moves the same within round-off of the step size.
        assert!(
            r.steps >= plain.steps && r.steps as f64 <= 1.05 * plain.steps as f64,
            "{} steps against {}",
            r.steps,
            plain.steps
        );
        assert!(r.dt_range.unwrap()[0] <= plain.dt_range.unwrap()[0] * 1.001);
        let (a, b) = (&r.cycles[0], &plain.cycles[0]);
        for (x, y) in [
            (a.mean_speed, b.mean_speed),
            (a.contraction, b.contraction),
            (a.work, b.work),
        ] {
            assert!((x - y).abs() <= 0.01 * y.abs(), "{x} vs {y}");
        }
    }

    /// The coarse bell on the mirrored mesh at a pinned step, in the box `symmetry`.
    fn mirrored_bell(symmetry: Symmetry, wave_travel: f64) -> OblateBell {
        OblateBell {
            cells_per_length: 12,
            domain: [2.0, 2.0, 2.5],
            center: [1.0, 1.0, 1.0],
            shape: BellShape {
                mirrored: true,
                ..Default::default()
            },
            dt: 0.01,
            wave_travel,
            symmetry,
            ..Default::default()
        }
    }

    fn samples(p: &OblateBell, steps: u64) -> Vec<BellSample> {
        let mut run = OblateBellRun::new(p).unwrap();
        let mut out = vec![run.sample()];
        run.run(steps, 5, &mut out).unwrap();
        out
    }

    #[test]
    fn a_quarter_or_half_box_is_the_whole_box_to_round_off() {
        for (symmetry, wave) in [(Symmetry::Quarter, 0.0), (Symmetry::Half, 1.0)] {
            let whole = samples(&mirrored_bell(Symmetry::None, wave), 20);
            let part = samples(&mirrored_bell(symmetry, wave), 20);
            for (a, b) in whole.iter().zip(&part) {
                for (x, y) in [
                    (a.margin_radius, b.margin_radius),
                    (a.apex_z, b.apex_z),
                    (a.volume_ratio, b.volume_ratio),
                    (a.margin_tension, b.margin_tension),
                ] {
                    assert!((x - y).abs() <= 1e-11 * x.abs(), "{symmetry:?}: {x} vs {y}");
                }
                // Angles in degrees: the whole box's are round-off about zero (quarter)
                // or the turn itself (half).
                for (x, y) in [(a.tilt_deg, b.tilt_deg), (a.offset_deg, b.offset_deg)] {
                    assert!(
                        (x - y).abs() <= 1e-9 * (1.0 + x.abs()),
                        "{symmetry:?}: {x} vs {y}"
                    );
                }
            }
            // The half box's turning bell does turn: the test compares something.
            if wave > 0.0 {
                assert!(
                    whole.last().unwrap().tilt_deg.abs() > 1e-6,
                    "{:?}",
                    whole.last()
                );
            }
        }
    }

    /// A one-cycle quarter-box job at the adaptive step, run in a pool of `threads[0]`;
    /// with `stop`, checkpointed after that many steps and resumed in a new job in a pool
    /// of `threads[1]`.
    fn quarter_job_report(threads: [usize; 2], stop: Option<u64>) -> String {
        quarter_job_report_of(Element::Linear, threads, stop)
    }

    /// [`quarter_job_report`] of a bell of `element`s.
    fn quarter_job_report_of(element: Element, threads: [usize; 2], stop: Option<u64>) -> String {
        quarter_job_report_with(element, DilatationPatch::Cell, threads, stop)
    }

    /// [`quarter_job_report`] of a bell of `element`s whose dilatation spans `dilatation`.
    fn quarter_job_report_with(
        element: Element,
        dilatation: DilatationPatch,
        threads: [usize; 2],
        stop: Option<u64>,
    ) -> String {
        let p = OblateBell {
            element,
            dilatation,
            dt: 0.0,
            adaptive_dt: true,
            dt_fraction: 0.8,
            ..mirrored_bell(Symmetry::Quarter, 0.0)
        };
        let tag = format!("{element:?}-{dilatation:?}");
        job_report_of(&p, threads, stop, &tag)
    }

    /// The report of job `p` run on `threads[0]` threads up to step `stop`, checkpointed,
    /// resumed in a new job and finished on `threads[1]` (straight through if `stop` is
    /// None), with the wall time zeroed.
    fn job_report_of(p: &OblateBell, threads: [usize; 2], stop: Option<u64>, tag: &str) -> String {
        let p = p.clone();
        let element = p.element;
        let pool = |t: usize| {
            rayon::ThreadPoolBuilder::new()
                .num_threads(t)
                .build()
                .unwrap()
        };
        let mut job = pool(threads[0]).install(|| {
            let mut job = OblateJob::new(&p, 1).unwrap();
            if let Some(stop) = stop {
                assert!(!job.advance(stop), "the job ends after the checkpoint");
            }
            job
        });
        if stop.is_some() {
            let dir = std::env::temp_dir().join(format!(
                "jellybatch-quarter-resume-{}-{}-{}-{tag}",
                std::process::id(),
                threads[0],
                threads[1]
            ));
            std::fs::create_dir_all(&dir).unwrap();
            let path = dir.join("checkpoint.bin");
            job.save_checkpoint(&path).unwrap();
            job = OblateJob::new(&p, 1).unwrap();
            job.resume(&path).unwrap();
            std::fs::remove_dir_all(&dir).unwrap();
        }
        pool(threads[1]).install(|| {
            while !job.advance(u64::MAX) {}
            let mut report = job.report();
            assert!(report.diverged.is_none(), "{:?}", report.diverged);
            let least = if element.is_linear() { 0.1 } else { 0.02 };
            assert!(report.cycles[0].contraction > least, "the bell contracts");
            report.wall_seconds = 0.0;
            serde_json::to_string(&report).unwrap()
        })
    }

    #[test]
    fn a_quarter_box_job_resumes_and_ignores_the_thread_count() {
        let straight = quarter_job_report([1, 1], None);
        // Mid-segment, between two re-estimates of the step.
        assert_eq!(quarter_job_report([1, 1], Some(37)), straight, "resumed");
        assert_eq!(quarter_job_report([2, 2], None), straight, "two threads");
        assert_eq!(
            quarter_job_report([2, 1], Some(37)),
            straight,
            "checkpointed on two threads, resumed on one"
        );
        assert_eq!(
            quarter_job_report([1, 2], Some(37)),
            straight,
            "checkpointed on one thread, resumed on two"
        );
    }

    #[test]
    fn a_quadratic_bell_resumes_ignores_the_thread_count_and_keeps_its_mirror_symmetry() {
        let straight = quarter_job_report_of(Element::Quadratic, [1, 1], None);
        assert_eq!(
            quarter_job_report_of(Element::Quadratic, [2, 1], Some(37)),
            straight,
            "checkpointed on two threads, resumed on one"
        );
        assert_eq!(
            quarter_job_report_of(Element::Quadratic, [1, 2], None),
            straight,
            "two threads"
        );
        // The quarter box is the whole box of the mirrored quadratic mesh to round-off:
        // the pieces of reflected elements are reflected.
        // Its stable step is shorter than the linear bell's 0.01.
        let bell = |symmetry| OblateBell {
            element: Element::Quadratic,
            dt: 0.004,
            ..mirrored_bell(symmetry, 0.0)
        };
        let whole = quarter_is_whole(bell);
        assert!(whole.last().unwrap().margin_radius < whole[0].margin_radius);
    }

    /// Asserts that 20 steps of `bell(Quarter)` are those of `bell(None)` to round-off;
    /// returns the whole box's samples.
    fn quarter_is_whole(bell: impl Fn(Symmetry) -> OblateBell) -> Vec<BellSample> {
        let whole = samples(&bell(Symmetry::None), 20);
        let part = samples(&bell(Symmetry::Quarter), 20);
        for (a, b) in whole.iter().zip(&part) {
            for (x, y) in [
                (a.margin_radius, b.margin_radius),
                (a.apex_z, b.apex_z),
                (a.volume_ratio, b.volume_ratio),
            ] {
                assert!((x - y).abs() <= 1e-11 * x.abs(), "{x} vs {y}");
            }
        }
        whole
    }

    #[test]
    fn a_bell_with_column_dilatations_resumes_ignores_threads_and_keeps_its_mirror_symmetry() {
        let col = DilatationPatch::Column;
        let straight = quarter_job_report_with(Element::Linear, col, [1, 1], None);
        assert_ne!(
            straight,
            quarter_job_report([1, 1], None),
            "the patches change the bell"
        );
        assert_eq!(
            quarter_job_report_with(Element::Linear, col, [2, 1], Some(37)),
            straight,
            "checkpointed on two threads, resumed on one"
        );
        assert_eq!(
            quarter_job_report_with(Element::Linear, col, [1, 2], None),
            straight,
            "two threads"
        );
        // A column of the mirrored mesh never crosses a mirror plane: the quarter box is
        // the whole box to round-off.
        let bell = |symmetry| OblateBell {
            dilatation: col,
            ..mirrored_bell(symmetry, 0.0)
        };
        quarter_is_whole(bell);
    }

    #[test]
    fn the_divergence_free_kernel_the_stabilisers_and_the_fringe_keep_the_quarter_box_the_whole_box(
    ) {
        // The folds at the mirror planes are kernel-blind: the composite B-spline bell in
        // the quarter box is still the whole box's to round-off.
        let bell = |symmetry| OblateBell {
            kernel: Kernel::CompositeBspline,
            thickness_modulus: 50.0,
            barrier_modulus: 50.0,
            fringe: Some(Fringe {
                start: 1.9,
                thickness: 0.5,
                strength: 10.0,
                ramp: None,
            }),
            dt: 0.004,
            ..mirrored_bell(symmetry, 0.0)
        };
        let with = quarter_is_whole(bell);
        let without = quarter_is_whole(|symmetry| OblateBell {
            dt: 0.004,
            ..mirrored_bell(symmetry, 0.0)
        });
        assert_ne!(with.last(), without.last(), "the kernel changes the bell");
    }

    #[test]
    fn the_stabiliser_keys_are_checked_and_left_out_of_the_json_while_unset() {
        for (bell, key) in [
            (
                OblateBell {
                    thickness_modulus: -1.0,
                    ..OblateBell::default()
                },
                "thickness_modulus",
            ),
            (
                OblateBell {
                    barrier_modulus: f64::NAN,
                    ..OblateBell::default()
                },
                "barrier_modulus",
            ),
            (
                OblateBell {
                    barrier_onset: 1.5,
                    ..OblateBell::default()
                },
                "barrier_onset",
            ),
        ] {
            assert_eq!(bell.validate().unwrap_err().0, key);
        }
        let json = serde_json::to_value(OblateBell::default()).unwrap();
        for key in [
            "thickness_modulus",
            "barrier_modulus",
            "barrier_onset",
            "kernel",
        ] {
            assert!(json.get(key).is_none(), "{key}");
        }
        let set: OblateBell = serde_json::from_value(serde_json::json!({
            "kernel": "composite_bspline", "thickness_modulus": 100.0
        }))
        .unwrap();
        assert_eq!(set.kernel, Kernel::CompositeBspline);
        let json = serde_json::to_value(&set).unwrap();
        assert_eq!(json["kernel"], "composite_bspline");
        assert_eq!(json["thickness_modulus"], 100.0);
    }

    #[test]
    fn a_following_box_with_a_fringe_resumes_bit_for_bit_and_reports_in_the_lab() {
        // h = L/24: the bell's centroid drifts whole cells within the cycle.
        let bell = |frame| OblateBell {
            cells_per_length: 24,
            domain: [2.0, 2.0, 2.5],
            dt: 0.0,
            adaptive_dt: true,
            dt_fraction: 0.8,
            frame,
            fringe: Some(Fringe {
                start: 2.0,
                thickness: 0.5,
                strength: 10.0,
                ramp: None,
            }),
            ..mirrored_bell(Symmetry::Quarter, 0.0)
        };
        let follow = bell(Frame::Follow);
        let straight = job_report_of(&follow, [1, 1], None, "follow");
        assert_eq!(
            job_report_of(&follow, [2, 1], Some(41), "follow"),
            straight,
            "checkpointed on two threads mid-run, resumed on one"
        );
        let report: OblateReport = serde_json::from_str(&straight).unwrap();
        let shift = report
            .box_shift
            .expect("a following frame reports its shift");
        assert_eq!(shift[..2], [0, 0], "a quarter box moves along z only");
        assert!(shift[2] >= 1, "the box followed the bell: {shift:?}");
        // The apex rises in the lab, not in the box: its lab height is what the box
        // started with plus the shift.
        let lab: OblateReport =
            serde_json::from_str(&job_report_of(&bell(Frame::Lab), [1, 1], None, "lab")).unwrap();
        let (rise_follow, rise_lab) = (
            report.cycles[0].apex[1] - report.cycles[0].apex[0],
            lab.cycles[0].apex[1] - lab.cycles[0].apex[0],
        );
        assert!(rise_follow > 0.0);
        // The fringe stays 1 L ahead of the following bell but closes in on the lab one;
        // in one cycle they swim alike.
        assert!(
            (rise_follow / rise_lab - 1.0).abs() < 0.05,
            "{rise_follow} vs {rise_lab}"
        );
        let fringe = report.cycles[0]
            .fringe_momentum
            .expect("the fringe reports");
        assert!(fringe < 0.0, "the fringe stops the downward jet: {fringe}");
    }

    #[test]
    fn a_box_that_would_break_the_scene_symmetry_is_refused() {
        let turning_quarter = mirrored_bell(Symmetry::Quarter, 1.0)
            .validate()
            .unwrap_err();
        assert_eq!(turning_quarter.0, "symmetry");
        assert!(turning_quarter.1.contains("half"), "{}", turning_quarter.1);
        let off_face = OblateBell {
            center: [1.01, 1.0, 1.0],
            ..mirrored_bell(Symmetry::Quarter, 0.0)
        };
        assert_eq!(off_face.validate().unwrap_err().0, "center");
        let odd_half = OblateBell {
            domain: [2.0, 2.0 + 1.0 / 6.0, 2.5],
            ..mirrored_bell(Symmetry::Half, 0.0)
        };
        assert_eq!(odd_half.validate().unwrap_err().0, "domain");
        // The key is left out of the whole box's JSON, so old jobs keep their identity.
        let json = serde_json::to_value(OblateBell::default()).unwrap();
        assert!(json.get("symmetry").is_none());
        let json = serde_json::to_value(mirrored_bell(Symmetry::Half, 0.0)).unwrap();
        assert_eq!(json["symmetry"], "half");
    }

    #[test]
    fn a_quarter_box_plots_the_whole_plane_of_the_whole_box() {
        let run = |symmetry| {
            let mut r = OblateBellRun::new(&mirrored_bell(symmetry, 0.0)).unwrap();
            r.run(15, 15, &mut Vec::new()).unwrap();
            r.field_slice()
        };
        let (whole, quarter) = (run(Symmetry::None), run(Symmetry::Quarter));
        assert_eq!(quarter.na, whole.na - 1);
        assert_eq!(whole.label, quarter.label);
        // The quarter's lattice is the whole box's from its second column on.
        assert!((quarter.extent[0] - (whole.extent[0] + 1.0 / 12.0)).abs() < 1e-12);
        let scale = whole.values.iter().fold(0.0f32, |a, b| a.max(b.abs()));
        assert!(scale > 0.0);
        for k in 0..whole.nb {
            for i in 0..quarter.na {
                let (a, b) = (
                    whole.values[i + 1 + whole.na * k],
                    quarter.values[i + quarter.na * k],
                );
                assert!((a - b).abs() <= 1e-5 * scale, "({i}, {k}): {a} vs {b}");
            }
        }
        assert_eq!(quarter.outline.len(), whole.outline.len());
    }
}
