//! The parameters of a bell job ([`OblateBell`]): the seed's tables, the numerics and the
//! box ([`Symmetry`]), the presets of ch. 6, overrides and their checks, and what follows
//! from the parameters alone (tension, spacing, viscosity, the modulus field γ, the grid).

use crate::coupling::delta::Kernel;
use crate::fluid::fringe::Fringe;
use crate::fluid::grid::Grid;
use crate::fluid::Advection;
use crate::scenes::oblate_bell::mesh::BellShape;
use crate::scenes::overrides::{self, OverrideError};
use crate::scenes::{limits, Frame};
use crate::structure::fe::dilatation::DilatationPatch;
use crate::structure::fe::material::{ActiveForm, ShearForm};
use crate::structure::fe::quadratic::Element;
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
    /// (quadratic tetrahedra with one dilatation each, [`crate::structure::fe::quadratic`]), which
    /// locks neither in volume nor in bending. A `tet10` bell is meshed with elements of
    /// twice `shape.edge_per_h`, so that its nodes (vertices and edge midpoints) stand as
    /// far apart as a `tet4` bell's. Left out of the JSON form while `tet4`.
    #[serde(skip_serializing_if = "Element::is_linear")]
    pub element: Element,
    /// The shear part of the passive law: `seed` (eq. 4.2.2 as printed) or `isochoric`
    /// (modified invariants). Left out of the JSON form while `seed`.
    #[serde(skip_serializing_if = "ShearForm::is_seed")]
    pub shear: ShearForm,
    /// The active tension's stress: `seed` (eq. 4.2.8, all of `T a aᵀ`) or `deviatoric`
    /// (`T (a aᵀ − I/3)`, the mean left to the pressure; docs/model-notes.md, "The active
    /// tension's mean stress"). Left out of the JSON form while `seed`.
    #[serde(skip_serializing_if = "ActiveForm::is_seed")]
    pub active: ActiveForm,
    /// What one dilatation of the volumetric term `κ` spans: `cell` (each cell or
    /// element) or `column` (each through-thickness column of the bell's block, all its
    /// layers: [`crate::structure::fe::dilatation`]). Left out of the JSON form while `cell`.
    #[serde(skip_serializing_if = "DilatationPatch::is_cell")]
    pub dilatation: DilatationPatch,
    /// With `dilatation = "column"`: the modulus `k` of each cell's deviation from its
    /// column's dilatation, `k/2 (ln J_c − ln J̄)²` per volume, which stops the cells of
    /// a column from trading volume for nothing and turning over (a modulus of its own,
    /// like `η`, not a share of `κ`). Left out of the JSON form while 0.
    #[serde(skip_serializing_if = "is_zero")]
    pub cell_dilatation: f64,
    /// The modulus `k_t` of a stiffness against the shell's thickness change alone,
    /// `k_t/2 (ln λ₃)²` per volume ([`crate::structure::fe::material::ThicknessStiffness`]): it
    /// holds cells far thinner than the grid against being crushed by interpolation
    /// error without stiffening the shell's area or bending. Left out of the JSON form
    /// while 0.
    #[serde(skip_serializing_if = "is_zero")]
    pub thickness_modulus: f64,
    /// The modulus `k_b` of a barrier against a cell's turning over that is idle while
    /// the cell's volume ratio stays above `barrier_onset`
    /// ([`crate::structure::fe::material::InversionBarrier`]). Left out of the JSON form while 0.
    #[serde(skip_serializing_if = "is_zero")]
    pub barrier_modulus: f64,
    /// `J₀` of the barrier, in (0, 1]. Left out of the JSON form while 0.8.
    #[serde(skip_serializing_if = "is_default_onset")]
    pub barrier_onset: f64,
    /// The delta kernel of spreading and interpolation: `ib4` (Peskin's four-point) or
    /// `composite_bspline` ([`crate::coupling::delta::Kernel::CompositeBspline`]), whose
    /// interpolated velocity is divergence-free, so that the bell keeps its volume by its
    /// kinematics rather than by `κ`. Left out of the JSON form while `ib4`.
    #[serde(skip_serializing_if = "Kernel::is_ib4")]
    pub kernel: Kernel,
    /// A slab across the box's height where the fluid is relaxed toward rest
    /// ([`crate::fluid::fringe`]): `{ start, thickness, strength, ramp }` in units of L, the
    /// slab at `start ≤ z < start + thickness` of the whole box (wrapping across the
    /// periodic boundary). Each cycle then reports the momentum it took. Left out of the
    /// JSON form while absent.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub fringe: Option<Fringe>,
    /// `lab` (the box stays put) or `follow`: whenever the centroid of the bell's nodes
    /// has drifted a whole cell from where it started along a periodic axis, the box is
    /// shifted by whole cells after it
    /// ([`Simulation::shift_cells`](crate::integrator::Simulation::shift_cells)), exactly.
    /// Everything the job reports stays in the lab frame. Left out of the JSON form while
    /// `lab`.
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
            active: ActiveForm::Seed,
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

/// Table 6.1's activation and release rates `θ_a = θ_r`, as printed.
const TABLE_6_1_THETA: f64 = 32.0;

/// Table 6.1's contraction length `τ_len = .4T`, as printed.
const TABLE_6_1_TAU_LEN: f64 = 0.4;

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
        overrides::apply_checked(self, sets, Self::validate)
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
    pub(super) fn grid(&self) -> Result<Grid, String> {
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
    pub(super) fn origin(&self) -> [f64; 3] {
        let m = self.symmetry.mirrors();
        std::array::from_fn(|a| if m[a] { self.center[a] } else { 0.0 })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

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
            "active",
        ] {
            assert!(json.get(key).is_none(), "{key}");
        }
        let set: OblateBell = serde_json::from_value(serde_json::json!({
            "kernel": "composite_bspline", "thickness_modulus": 100.0, "active": "deviatoric"
        }))
        .unwrap();
        assert_eq!(set.kernel, Kernel::CompositeBspline);
        assert_eq!(set.active, ActiveForm::Deviatoric);
        let json = serde_json::to_value(&set).unwrap();
        assert_eq!(json["kernel"], "composite_bspline");
        assert_eq!(json["active"], "deviatoric");
        assert_eq!(json["thickness_modulus"], 100.0);
    }
}
