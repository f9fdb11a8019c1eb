//! The seed's 2D prolate bell (ch. 3): a hemielliptical fibre bell of springs and beams,
//! left to vibrate freely from a squeezed start or driven by a sinusoidal force on its
//! lower quarter, with the chapter's measurements.
//!
//! Units (seed §3.2.2): `L` = preferred bell diameter = 1, `ρ` = 1, time in the seed's
//! seconds. The reference speed `U = f_ref L` turns Table 3.1's dimensionless numbers into
//! the model's: `μ = ρ f_ref L² / Re_ref`, `k_s = k̄_s ρU²L · c`, `k_b = k̄_b ρU²L³ · c`,
//! drive force density `F = F̄_Mag ρU² · c`, where `c` is 1 if the table is read per unit
//! length and `L/ds_table = 128` if its values are per marker at the seed's `ds = L/128`
//! (see `docs/model-notes.md`: only the per-marker reading gives the seed's 0.86). The
//! stiffnesses and force are fixed in these units while a study varies the driving
//! frequency `f`, so `Re = ρ f L²/μ` changes with `f` as in the seed.
//!
//! The bell (eq. 3.2.1) is the arc `x = x_c ± a cos θ, y = y_c + b sin θ` for
//! `y ≥ y_c − d`, markers at uniform arc length `ds ≈ ds_per_h · h`, ordered from the left
//! margin over the apex to the right margin, so that marker `i` mirrors `2M − i`. The
//! opening faces −y; the bell swims toward +y.

use crate::checkpoint::{self, CheckpointError};
use crate::fiber::{CurveSpec, FiberModel, PairForce, Vec2, Waveform};
use crate::fringe::Fringe;
use crate::guard::Diverged;
use crate::integrator::{
    Coupling, DtEstimate, ImplicitSettings, ImplicitStats, Observer, Simulation, StepParams,
};
use crate::scenes::overrides::{self, OverrideError};
use crate::scenes::{limits, metrics, Frame};
use crate::{Advection, FluidParams, Grid};
use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};
use std::path::Path;

/// How Table 3.1's stiffnesses and force magnitude are read.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TableReading {
    /// Per marker at the seed's Lagrangian spacing `ds = L/128` (Table 3.2): the per-length
    /// values are 128 times the table's.
    PerMarker,
    /// Literally, as per-unit-length coefficients.
    PerLength,
}

/// How the free-vibration start is squeezed (§3.3.1: "nodes initialized with uniform
/// spacing, ds, so that the spring forces would be minimized").
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SqueezeStart {
    /// The squeezed ellipse, markers at the preferred spacing `ds` from the apex: every
    /// spring starts at its rest length, and the squeezed bell reaches a little lower.
    SameLength,
    /// The squeezed ellipse cut at the same height, markers evenly spaced on it: springs
    /// start ~4 % compressed.
    SameCutoff,
}

/// Every parameter of the scene: Table 3.1, the knobs a study varies, and the numerics.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ProlateBell {
    /// Reference resonance frequency `f_ref` (Table 3.1), sets the unit of speed.
    pub f_ref: f64,
    /// Reference Reynolds number `ρ f_ref L²/μ_ref` (Table 3.1).
    pub re_ref: f64,
    /// Dimensionless spring stiffness `k̄_s` (Table 3.1).
    pub ks_bar: f64,
    /// Dimensionless beam stiffness `k̄_b` (Table 3.1).
    pub kb_bar: f64,
    /// Dimensionless drive force magnitude `F̄_Mag` (Table 3.1).
    pub f_mag_bar: f64,
    /// How the table's `k̄_s`, `k̄_b`, `F̄_Mag` are read.
    pub table_reading: TableReading,
    /// Bell half width `a / L`.
    pub a: f64,
    /// Bell height above the centre, `b / L`.
    pub b: f64,
    /// Cut-off below the centre, `d / L`.
    pub d: f64,
    /// Driving frequency `f` (driven mode).
    pub f: f64,
    /// Drive force magnitude in units of `F_Mag^ref`.
    pub force_scale: f64,
    /// Beam stiffness in units of `k_b^ref`.
    pub kb_scale: f64,
    /// Spring stiffness in units of `k_s^ref`.
    pub ks_scale: f64,
    /// Viscosity in units of `μ_ref`.
    pub mu_scale: f64,
    /// Free vibration: initial diameter as a fraction of the preferred one (seed: 0.9).
    pub squeeze: f64,
    /// How the squeezed start keeps "uniform spacing ds" (§3.3.1).
    pub squeeze_start: SqueezeStart,
    /// Fraction of each half's arc length, from the margin, that the drive acts on (Ω_D).
    pub drive_fraction: f64,
    /// Grid cells per bell diameter (`h = L / cells_per_length`).
    pub cells_per_length: usize,
    /// Periodic box `[Lx, Ly]` in units of `L`.
    pub domain: [f64; 2],
    /// Where the ellipse centre starts, as fractions of the box.
    pub center: [f64; 2],
    /// Marker spacing in grid cells (seed: ds = h/2).
    pub ds_per_h: f64,
    /// How the fibres' force is coupled to the fluid: `explicit` (the midpoint rule, the
    /// reference), `implicit` (off-centred, θ = 0.55: the one for studies), `implicit_cn`
    /// (θ = ½, second order, stiff modes undamped) or `implicit_euler` (θ = 1). Left out
    /// of the parameters' JSON when explicit, so that explicit jobs keep their keys.
    #[serde(skip_serializing_if = "Coupling::is_explicit")]
    pub coupling: Coupling,
    /// The fluid's convection scheme: `centred` (the MAC form, the reference) or `cui`
    /// (upwinded, IBAMR's CUI limiter). Left out of the JSON when centred, so that old
    /// jobs keep their keys.
    #[serde(skip_serializing_if = "Advection::is_centred")]
    pub convection: Advection,
    /// Time step; 0 means `dt_fraction` × the estimate: the stable step of the explicit
    /// rule, or the advective limit of an implicit coupling.
    pub dt: f64,
    /// Fraction of the estimate used when `dt` = 0.
    pub dt_fraction: f64,
    /// Which estimate `dt_fraction` multiplies: `coupling` (the coupling's own: the
    /// explicit rule's stable step, or an implicit coupling's advective limit) or
    /// `explicit` (the explicit rule's stable step whatever the coupling: the unit of a
    /// stability map). Left out of the JSON at its default.
    #[serde(skip_serializing_if = "DtBasis::is_coupling")]
    pub dt_basis: DtBasis,
    /// Time-series rows per cycle.
    pub samples_per_cycle: usize,
    /// A slab across the box's height where the fluid is relaxed toward rest
    /// ([`crate::fringe`]), in units of L. Left out of the JSON form while absent.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub fringe: Option<Fringe>,
    /// `lab` or `follow` (the box follows the bell by whole cells; every figure stays in
    /// the lab frame). Left out of the JSON form while `lab`.
    #[serde(default, skip_serializing_if = "Frame::is_lab")]
    pub frame: Frame,
}

impl Default for ProlateBell {
    fn default() -> Self {
        ProlateBell {
            f_ref: 0.86,
            re_ref: 172.0,
            ks_bar: 1.0563,
            kb_bar: 0.0528,
            f_mag_bar: 0.0406,
            table_reading: TableReading::PerMarker,
            a: 0.5,
            b: 0.75,
            d: 0.25,
            f: 0.86,
            force_scale: 1.0,
            kb_scale: 1.0,
            ks_scale: 1.0,
            mu_scale: 1.0,
            squeeze: 0.9,
            squeeze_start: SqueezeStart::SameLength,
            drive_fraction: 0.25,
            cells_per_length: 64,
            domain: [3.0, 5.0],
            center: [0.5, 0.4],
            ds_per_h: 0.5,
            coupling: Coupling::Explicit,
            convection: Advection::Centred,
            dt: 0.0,
            dt_fraction: 1.0,
            dt_basis: DtBasis::Coupling,
            samples_per_cycle: 100,
            fringe: None,
            frame: Frame::Lab,
        }
    }
}

/// The estimate a job's `dt_fraction` multiplies.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DtBasis {
    /// The coupling's own limit.
    #[default]
    Coupling,
    /// The explicit rule's stable-step estimate.
    Explicit,
}

impl DtBasis {
    /// Whether this is the default.
    pub fn is_coupling(&self) -> bool {
        *self == DtBasis::Coupling
    }
}

/// The seed's Lagrangian spacing (Table 3.2), the unit of the per-marker reading.
pub const TABLE_DS: f64 = 1.0 / 128.0;

/// Which experiment a run is.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Mode {
    /// Released from a squeezed shape, no drive (§3.3.1).
    FreeVibration,
    /// Driven by `F_Mag sin(2πft)` on the lower quarter (§3.3.2).
    Driven,
}

impl std::str::FromStr for Mode {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "free-vibration" => Ok(Mode::FreeVibration),
            "driven" => Ok(Mode::Driven),
            _ => Err(format!(
                "unknown mode `{s}`; the modes are free-vibration, driven"
            )),
        }
    }
}

/// The parameters that change a job's step count but not its grid, its structure or the
/// structure's stiffness, hence not `ω_max`: jobs that differ only in these share one
/// stable-step estimate ([`ProlateBell::plan_steps`]). The drive's frequency and size act
/// on the markers from outside (no force derivative), the coupling is chosen after the
/// estimate, the rest scale or sample the step.
pub const STEP_ONLY_KEYS: &[&str] = &[
    "f",
    "force_scale",
    "f_mag_bar",
    "drive_fraction",
    "dt",
    "dt_fraction",
    "dt_basis",
    "samples_per_cycle",
    "coupling",
];

/// A job's step and step counts.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StepPlan {
    /// The step: a whole number of steps per cycle.
    pub dt: f64,
    /// Steps per cycle.
    pub steps_per_cycle: u64,
    /// Steps in all.
    pub steps: u64,
    /// The limits it came from.
    pub estimate: DtEstimate,
}

/// Model values in the units of the run, derived from the parameters.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Derived {
    /// Fluid density.
    pub rho: f64,
    /// Dynamic viscosity.
    pub mu: f64,
    /// Reynolds number `ρ f L²/μ` at this run's frequency.
    pub re: f64,
    /// Spring stiffness per unit length.
    pub k_s: f64,
    /// Beam stiffness per unit length.
    pub k_b: f64,
    /// Drive force per unit length of bell.
    pub force_density: f64,
    /// Grid cells.
    pub grid: [usize; 2],
    /// Grid spacing.
    pub h: f64,
    /// Markers.
    pub markers: usize,
    /// Marker spacing along the preferred bell.
    pub ds: f64,
    /// Markers per half driven.
    pub driven_markers: usize,
    /// The coupling of the fibres' force to the fluid.
    #[serde(default)]
    pub coupling: Coupling,
    /// Time step used.
    pub dt: f64,
    /// The solver's stable-step estimate at the start.
    pub dt_estimate: DtEstimate,
    /// The period that counts as a cycle (`1/f` driven, `1/f_ref` free vibration).
    pub period: f64,
    /// Steps per cycle.
    pub steps_per_cycle: u64,
    /// Steps of the whole run.
    pub steps: u64,
}

impl ProlateBell {
    /// The parameters with `key=value` overrides applied and checked.
    pub fn with_overrides(&self, sets: &[(String, String)]) -> Result<Self, OverrideError> {
        let sets: Vec<(String, serde_json::Value)> = sets
            .iter()
            .map(|(k, v)| (k.clone(), overrides::parse_value(v)))
            .collect();
        let p: ProlateBell = overrides::apply(self, &sets)?;
        p.validate()
            .map_err(|(key, reason)| OverrideError::Invalid {
                key: key.to_string(),
                reason,
            })?;
        Ok(p)
    }

    /// Checks the parameters; `Err((key, reason))` names the first bad one.
    pub fn validate(&self) -> Result<(), (&'static str, String)> {
        let positive = [
            ("f_ref", self.f_ref),
            ("re_ref", self.re_ref),
            ("ks_bar", self.ks_bar),
            ("kb_bar", self.kb_bar),
            ("a", self.a),
            ("b", self.b),
            ("f", self.f),
            ("ks_scale", self.ks_scale),
            ("kb_scale", self.kb_scale),
            ("mu_scale", self.mu_scale),
            ("squeeze", self.squeeze),
            ("drive_fraction", self.drive_fraction),
            ("ds_per_h", self.ds_per_h),
            ("dt_fraction", self.dt_fraction),
        ];
        for (k, v) in positive {
            if !(v.is_finite() && v > 0.0) {
                return Err((k, format!("must be positive and finite, got {v}")));
            }
        }
        let non_negative = [
            ("f_mag_bar", self.f_mag_bar),
            ("force_scale", self.force_scale),
            ("dt", self.dt),
        ];
        for (k, v) in non_negative {
            if !(v.is_finite() && v >= 0.0) {
                return Err((k, format!("must be zero or positive, got {v}")));
            }
        }
        if !(self.d >= 0.0 && self.d < self.b) {
            return Err((
                "d",
                format!("must lie in [0, b = {}), got {}", self.b, self.d),
            ));
        }
        if self.squeeze > 1.5 {
            return Err((
                "squeeze",
                format!("must be at most 1.5, got {}", self.squeeze),
            ));
        }
        if self.drive_fraction > 1.0 {
            return Err((
                "drive_fraction",
                format!("must be at most 1, got {}", self.drive_fraction),
            ));
        }
        if self.ds_per_h > 1.0 {
            return Err((
                "ds_per_h",
                format!(
                    "markers more than one cell apart let fluid through the bell, got {}",
                    self.ds_per_h
                ),
            ));
        }
        if self.cells_per_length < 8 {
            return Err((
                "cells_per_length",
                format!("must be at least 8, got {}", self.cells_per_length),
            ));
        }
        if self.samples_per_cycle == 0 {
            return Err(("samples_per_cycle", "must be at least 1".into()));
        }
        let width = 2.0 * self.a.max(self.a * self.squeeze);
        let height = self.b + self.d;
        let margin = 8.0 / self.cells_per_length as f64;
        if !(self.domain[0].is_finite() && self.domain[0] >= width + margin) {
            return Err((
                "domain",
                format!(
                    "the box must be wider than the bell ({width} plus 8 cells), got {}",
                    self.domain[0]
                ),
            ));
        }
        if !(self.domain[1].is_finite() && self.domain[1] >= height + margin) {
            return Err((
                "domain",
                format!(
                    "the box must be taller than the bell ({height} plus 8 cells), got {}",
                    self.domain[1]
                ),
            ));
        }
        if !self.center.iter().all(|c| (0.0..=1.0).contains(c)) {
            return Err(("center", "fractions of the box must lie in [0, 1]".into()));
        }
        if let Some(f) = &self.fringe {
            f.validate(self.domain[1])
                .map_err(|(k, r)| (Fringe::key(k), r))?;
        }
        limits::check_box(&self.domain, self.cells_per_length)?;
        // Free vibration runs cycles of 1/f_ref, a driven job of 1/f.
        limits::check_step(self.dt, self.dt_fraction, self.f.min(self.f_ref))?;
        Ok(())
    }

    /// The frequency of the job's cycles: the drive's, or the reference for a free
    /// vibration.
    pub fn frequency(&self, mode: Mode) -> f64 {
        match mode {
            Mode::Driven => self.f,
            Mode::FreeVibration => self.f_ref,
        }
    }

    /// Peak speeds stay well below a few diameters per period; the structure binds the
    /// explicit rule, the advective limit an implicit coupling. Driven below its
    /// resonance the bell still snaps at its own frequency, so the expected speed follows
    /// the larger of the two.
    fn expected_speed(&self, mode: Mode) -> f64 {
        2.0 * self.frequency(mode).max(self.f_ref)
    }

    /// The step and step counts of a job whose structure's largest coupled frequency is
    /// `omega_max` on a grid of smallest spacing `h_min` (what [`BellRun::new`] computes,
    /// without building anything: a planner that knows `omega_max` for the job's
    /// structure, see [`STEP_ONLY_KEYS`], plans thousands of jobs a second).
    pub fn plan_steps(
        &self,
        mode: Mode,
        cycles: f64,
        omega_max: f64,
        h_min: f64,
    ) -> Result<StepPlan, String> {
        let period = 1.0 / self.frequency(mode);
        let estimate = DtEstimate::new(omega_max, h_min, self.expected_speed(mode), 0.5);
        let dt_target = if self.dt > 0.0 {
            self.dt
        } else if self.coupling.is_explicit() || self.dt_basis == DtBasis::Explicit {
            self.dt_fraction * estimate.limit()
        } else {
            self.dt_fraction * estimate.advective
        };
        if !(dt_target.is_finite() && dt_target > 0.0) {
            return Err(format!("no usable time step (estimate {dt_target})"));
        }
        let steps_per_cycle = (period / dt_target).ceil().max(1.0) as u64;
        Ok(StepPlan {
            dt: period / steps_per_cycle as f64,
            steps_per_cycle,
            steps: (cycles * steps_per_cycle as f64).round().max(1.0) as u64,
            estimate,
        })
    }

    fn table_factor(&self) -> f64 {
        match self.table_reading {
            TableReading::PerMarker => 1.0 / TABLE_DS,
            TableReading::PerLength => 1.0,
        }
    }

    /// Dynamic viscosity `μ = mu_scale · ρ f_ref L² / Re_ref`.
    pub fn mu(&self) -> f64 {
        self.mu_scale * self.f_ref / self.re_ref
    }

    /// Spring stiffness per unit length.
    pub fn k_s(&self) -> f64 {
        self.ks_scale * self.ks_bar * self.f_ref.powi(2) * self.table_factor()
    }

    /// Beam stiffness per unit length.
    pub fn k_b(&self) -> f64 {
        self.kb_scale * self.kb_bar * self.f_ref.powi(2) * self.table_factor()
    }

    /// Peak drive force per unit length of the driven band.
    pub fn force_density(&self) -> f64 {
        self.force_scale * self.f_mag_bar * self.f_ref.powi(2) * self.table_factor()
    }

    /// Grid spacing.
    pub fn h(&self) -> f64 {
        1.0 / self.cells_per_length as f64
    }

    fn grid(&self) -> Result<Grid, String> {
        let n = |len: f64| {
            let c = (len * self.cells_per_length as f64).round() as usize;
            c + c % 2
        };
        let (nx, ny) = (n(self.domain[0]), n(self.domain[1]));
        let h = self.h();
        Grid::new_2d(nx, ny, nx as f64 * h, ny as f64 * h).map_err(|e| e.to_string())
    }
}

/// The bell's markers and the indices the measurements use.
#[derive(Clone, Debug, PartialEq)]
pub struct BellGeometry {
    /// Preferred shape (rest lengths and beam curvatures come from it).
    pub preferred: Vec<Vec2>,
    /// Starting shape.
    pub start: Vec<Vec2>,
    /// Index of the apex marker `M`; marker `i` mirrors `2M − i`.
    pub apex: usize,
    /// Marker spacing along the preferred bell.
    pub ds: f64,
    /// Left marker of the pair at the widest cross-section of the preferred bell.
    pub widest: usize,
    /// Driven markers of the left half (`0..driven`), each paired with its mirror.
    pub driven: usize,
}

impl BellGeometry {
    /// The mirror of marker `i`.
    pub fn mirror(&self, i: usize) -> usize {
        2 * self.apex - i
    }
}

/// Points at uniform arc length along the right half `x = a cos θ, y = b sin θ`, from the
/// apex (θ = π/2) down to `y = −d`, relative to the ellipse centre: `m + 1` points.
///
/// With `length`, the points instead cover that arc length from the apex, continuing past
/// the cut-off if need be (a squeezed bell of the preferred length).
fn right_half(a: f64, b: f64, d: f64, length: Option<f64>, m: usize) -> Vec<Vec2> {
    const K: usize = 20_000;
    let t0 = std::f64::consts::FRAC_PI_2;
    let t1 = match length {
        None => -(d / b).asin(),
        Some(_) => -std::f64::consts::FRAC_PI_2,
    };
    let speed = ellipse_speed(a, b);
    let dt = (t1 - t0) / K as f64;
    let s = cumulative_arc(a, b, t1, K);
    let total = length.unwrap_or(s[K]).min(s[K]);
    let mut out = Vec::with_capacity(m + 1);
    let mut k = 0;
    for q in 0..=m {
        let target = total * q as f64 / m as f64;
        while k + 1 < K && s[k + 1] < target {
            k += 1;
        }
        // Newton on θ within the piece, from linear interpolation.
        let frac = ((target - s[k]) / (s[k + 1] - s[k])).clamp(0.0, 1.0);
        let mut t = t0 + (k as f64 + frac) * dt;
        let ta = t0 + k as f64 * dt;
        for _ in 0..3 {
            let len = s[k] + simpson(&speed, ta, t);
            t -= (len - target) / -speed(t);
        }
        out.push([a * t.cos(), b * t.sin()]);
    }
    out
}

fn simpson(f: &impl Fn(f64) -> f64, a: f64, b: f64) -> f64 {
    (b - a).abs() / 6.0 * (f(a) + 4.0 * f(0.5 * (a + b)) + f(b))
}

fn ellipse_speed(a: f64, b: f64) -> impl Fn(f64) -> f64 {
    move |t: f64| (a * a * t.sin().powi(2) + b * b * t.cos().powi(2)).sqrt()
}

/// Arc length from the apex (θ = π/2) to θ = t0 + k (t1 − π/2)/pieces, k = 0…pieces,
/// by Simpson on each piece (accurate to ~1e-15 at 20 000 pieces).
fn cumulative_arc(a: f64, b: f64, t1: f64, pieces: usize) -> Vec<f64> {
    let t0 = std::f64::consts::FRAC_PI_2;
    let speed = ellipse_speed(a, b);
    let dt = (t1 - t0) / pieces as f64;
    let mut s = vec![0.0; pieces + 1];
    for k in 0..pieces {
        s[k + 1] = s[k] + simpson(&speed, t0 + k as f64 * dt, t0 + (k + 1) as f64 * dt);
    }
    s
}

fn arc_length(a: f64, b: f64, d: f64) -> f64 {
    cumulative_arc(a, b, -(d / b).asin(), 20_000)[20_000]
}

fn full_bell(half: &[Vec2], center: Vec2) -> Vec<Vec2> {
    let m = half.len() - 1;
    (0..=2 * m)
        .map(|i| {
            if i <= m {
                let p = half[m - i];
                [center[0] - p[0], center[1] + p[1]]
            } else {
                let p = half[i - m];
                [center[0] + p[0], center[1] + p[1]]
            }
        })
        .collect()
}

impl ProlateBell {
    /// The bell's markers for `mode`, centred in the box.
    pub fn geometry(&self, mode: Mode) -> BellGeometry {
        let grid_len = self.grid().map(|g| g.len()).unwrap_or([1.0; 3]);
        let center = [self.center[0] * grid_len[0], self.center[1] * grid_len[1]];
        let s_half = arc_length(self.a, self.b, self.d);
        let m = ((s_half / (self.ds_per_h * self.h())).round() as usize).max(4);
        let half = right_half(self.a, self.b, self.d, None, m);
        let preferred = full_bell(&half, center);
        let start = match mode {
            Mode::Driven => preferred.clone(),
            Mode::FreeVibration => {
                let length = match self.squeeze_start {
                    SqueezeStart::SameLength => Some(s_half),
                    SqueezeStart::SameCutoff => None,
                };
                full_bell(
                    &right_half(self.squeeze * self.a, self.b, self.d, length, m),
                    center,
                )
            }
        };
        let widest = (0..m)
            .max_by(|&i, &j| {
                let w = |k: usize| preferred[2 * m - k][0] - preferred[k][0];
                w(i).total_cmp(&w(j))
            })
            .unwrap_or(0);
        let driven = ((self.drive_fraction * m as f64).round() as usize).clamp(1, m);
        BellGeometry {
            preferred,
            start,
            apex: m,
            ds: s_half / m as f64,
            widest,
            driven,
        }
    }

    /// The fibre model: springs and beams preferring the resting bell, and in driven mode
    /// the pair force on the lower `drive_fraction` of each half.
    pub fn model(&self, geom: &BellGeometry, mode: Mode) -> FiberModel {
        let mut b = FiberModel::builder();
        b.curve(
            &geom.preferred,
            0,
            &CurveSpec::open(self.k_s(), self.k_b(), geom.ds),
            |len| len,
        );
        if mode == Mode::Driven && self.force_density() > 0.0 {
            b.external(Box::new(PairForce {
                pairs: (0..geom.driven)
                    .map(|i| (i as u32, geom.mirror(i) as u32, geom.ds))
                    .collect(),
                waveform: self.waveform(),
            }));
        }
        b.build(geom.preferred.len())
    }

    /// `F_D(t)` per unit length (eq. 3.2.2).
    pub fn waveform(&self) -> Waveform {
        Waveform::Sine {
            amplitude: self.force_density(),
            frequency: self.f,
            phase: 0.0,
        }
    }
}

/// A turning point of the diameter in free vibration.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Extremum {
    /// Time.
    pub t: f64,
    /// Diameter there.
    pub diameter: f64,
    /// `true` for a maximum.
    pub max: bool,
}

/// What one pulse cycle measured.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CycleMetrics {
    /// Cycle number, from 1.
    pub cycle: usize,
    /// Time at its end.
    pub t_end: f64,
    /// Smallest diameter in the cycle.
    pub diameter_min: f64,
    /// Largest diameter in the cycle.
    pub diameter_max: f64,
    /// `D_s^P`: peak-to-peak amplitude of the diameter oscillation.
    pub amplitude: f64,
    /// Forward (+y) distance of the bell centroid over the cycle.
    pub distance: f64,
    /// `U^P`: distance / period.
    pub mean_speed: f64,
    /// `St = f D_s^P / U^P` (eq. 3.3.2); absent unless the bell moved forward.
    pub strouhal: Option<f64>,
    /// `U^P / (f D_s^P)`, defined for any speed (what the seed plots).
    pub inverse_strouhal: Option<f64>,
    /// `P_in`: mean over the cycle's steps of `Σ |F_i| |U_r,i|` over driven markers.
    pub power: f64,
    /// `P_in / D` (eq. 3.3.3); absent unless the bell moved forward.
    pub cot: Option<f64>,
    /// The downward momentum (along y, ≤ 0) the fringe brought to rest over the cycle:
    /// the wake's. Absent without a fringe.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub fringe_momentum: Option<f64>,
    /// The kinetic energy the fringe took out over the cycle. Absent without a fringe.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub fringe_energy: Option<f64>,
}

/// Averages over a window of cycles (the seed's pulses 20–25).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct WindowMetrics {
    /// First and last cycle of the window (1-based, inclusive).
    pub cycles: [usize; 2],
    /// Mean forward speed.
    pub mean_speed: f64,
    /// Mean distance per pulse.
    pub distance_per_pulse: f64,
    /// Mean peak-to-peak diameter amplitude.
    pub amplitude: f64,
    /// Mean `P_in`.
    pub power: f64,
    /// Mean `P_in` over mean distance per pulse; absent unless the bell moved forward.
    pub cot: Option<f64>,
    /// `f · amplitude / speed`; absent unless the bell moved forward.
    pub strouhal: Option<f64>,
}

/// Free-vibration measurements.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct VibrationMetrics {
    /// `1 /` first full period (the seed's natural frequency); absent if the bell did
    /// not complete one.
    pub natural_frequency: Option<f64>,
    /// The first full period.
    pub period: Option<f64>,
    /// `1 / (2 × time to the first turning point)`: defined even when a strongly damped
    /// bell never swings back.
    pub half_period_frequency: Option<f64>,
    /// Ratio of the second swing's amplitude to the first (damping).
    pub amplitude_ratio: Option<f64>,
    /// Diameter turning points, in order.
    pub extrema: Vec<Extremum>,
}

/// Checks of the physics that hold for any parameters.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Conservation {
    /// Largest `|Σ_i F_i|` of the nodal forces (elastic + drive) over the run, relative to
    /// `Σ_i |F_i|`.
    pub max_net_force: f64,
    /// Largest `|fluid momentum|` seen (the structure is massless, the forces internal).
    pub max_momentum: f64,
}

/// Column names of the time series.
pub const SERIES_COLUMNS: [&str; 9] = [
    "t",
    "diameter",
    "centroid_y",
    "apex_y",
    "velocity_y",
    "margin_radial_speed",
    "force",
    "power",
    "momentum_y",
];

/// The running measurements of a bell: sees every step, keeps per-cycle statistics and a
/// thinned time series. Serialisable, so a checkpointed run resumes with it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct BellProbe {
    steps_per_cycle: u64,
    sample_every: u64,
    frequency: f64,
    waveform: Option<Waveform>,
    apex: usize,
    widest: usize,
    driven: usize,
    ds: f64,
    tolerance: f64,
    opening: bool,
    /// Moving-average window of the diameter for turning points (steps), its ring buffer
    /// and sum: stiff beams ring at a period of a few hundredths, the swing is ~1.
    smooth: Vec<f64>,
    smooth_sum: f64,
    smooth_seen: u64,
    /// Completed cycles.
    pub cycles: Vec<CycleMetrics>,
    cycle_start_y: f64,
    cycle_power: f64,
    cycle_steps: u64,
    cycle_dmin: f64,
    cycle_dmax: f64,
    /// The downward momentum and the energy the fringe took in the open cycle.
    #[serde(default)]
    cycle_fringe: [f64; 2],
    /// Time-series rows (see [`SERIES_COLUMNS`]).
    pub series: Vec<[f64; 9]>,
    /// Diameter turning points.
    pub extrema: Vec<Extremum>,
    candidate: Option<Extremum>,
    rising: Option<bool>,
    /// Largest relative net nodal force.
    pub max_net_force: f64,
    /// Largest fluid momentum magnitude.
    pub max_momentum: f64,
}

impl BellProbe {
    fn new(
        geom: &BellGeometry,
        waveform: Option<Waveform>,
        frequency: f64,
        plan: (u64, u64),
    ) -> Self {
        let d_pref = width(&geom.preferred, geom.widest, geom.mirror(geom.widest));
        let d_start = width(&geom.start, geom.widest, geom.mirror(geom.widest));
        BellProbe {
            steps_per_cycle: plan.0,
            sample_every: plan.1,
            frequency,
            waveform,
            apex: geom.apex,
            widest: geom.widest,
            driven: geom.driven,
            ds: geom.ds,
            // Turning points closer than this to the last one are ripples, not swings.
            tolerance: (0.005 * (d_pref - d_start).abs()).max(1e-6 * d_pref),
            opening: d_pref >= d_start,
            smooth: vec![0.0; (plan.0 / 100).max(1) as usize],
            smooth_sum: 0.0,
            smooth_seen: 0,
            cycles: Vec::new(),
            cycle_start_y: 0.0,
            cycle_power: 0.0,
            cycle_steps: 0,
            cycle_dmin: f64::INFINITY,
            cycle_dmax: f64::NEG_INFINITY,
            cycle_fringe: [0.0; 2],
            series: Vec::new(),
            extrema: Vec::new(),
            candidate: None,
            rising: None,
            max_net_force: 0.0,
            max_momentum: 0.0,
        }
    }

    fn track_extrema(&mut self, t: f64, d: f64) {
        let here = Extremum {
            t,
            diameter: d,
            max: false,
        };
        let Some(c) = self.candidate else {
            self.candidate = Some(here);
            return;
        };
        match self.rising {
            None => {
                // The first swing goes toward the preferred shape (a squeezed bell opens);
                // the brief dip the other way while the compressed springs relax is not
                // a swing, nor are the start-up ripples: the swing counts once it has
                // covered half the initial deflection (ripples as markers cross cells reach 20 %
                // of it on coarse grids).
                let arm = 100.0 * self.tolerance;
                let moved = if self.opening {
                    d > c.diameter + arm
                } else {
                    d < c.diameter - arm
                };
                if moved {
                    self.rising = Some(self.opening);
                    self.candidate = Some(here);
                }
            }
            Some(up) => {
                let better = if up { d > c.diameter } else { d < c.diameter };
                // A turning point must hold for 5 % of a cycle: on coarse grids the
                // diameter ripples as markers cross cells (reversals of 2 % of the
                // deflection within a hundredth of a cycle), which would otherwise pass
                // for half periods; a damped overshoot of 1 % holds and counts.
                let held = t - c.t > 0.05 / self.frequency;
                if better {
                    self.candidate = Some(here);
                } else if (d - c.diameter).abs() > self.tolerance && held {
                    self.extrema.push(Extremum { max: up, ..c });
                    self.rising = Some(!up);
                    self.candidate = Some(here);
                }
            }
        }
    }
}

fn width(x: &[Vec2], i: usize, j: usize) -> f64 {
    ((x[j][0] - x[i][0]).powi(2) + (x[j][1] - x[i][1]).powi(2)).sqrt()
}

impl Observer<FiberModel, 2> for BellProbe {
    fn interval(&self) -> u64 {
        1
    }

    fn observe(&mut self, sim: &Simulation<FiberModel, 2>) {
        let x = sim.positions();
        let u = sim.node_velocities();
        let n = x.len();
        let m = self.apex;
        let t = sim.time();
        let step = sim.steps();
        let diameter = width(x, self.widest, 2 * m - self.widest);
        // In the lab frame: a following box has moved by whole cells.
        let centroid_y = x.iter().map(|p| p[1]).sum::<f64>() / n as f64 + sim.offset()[1];
        let velocity_y = u.iter().map(|p| p[1]).sum::<f64>() / n as f64;
        let margin_radial_speed = 0.5 * (u[2 * m][0] - u[0][0]);
        let force = self.waveform.as_ref().map_or(0.0, |w| w.at(t));
        // Drive power: each driven marker carries |F_D| ds along the line to its mirror.
        let mut power = 0.0;
        for i in 0..self.driven {
            let j = 2 * m - i;
            let dx = [x[j][0] - x[i][0], x[j][1] - x[i][1]];
            let len = (dx[0] * dx[0] + dx[1] * dx[1]).sqrt();
            if len == 0.0 {
                continue;
            }
            let e = [dx[0] / len, dx[1] / len];
            let fi = force * self.ds;
            power += fi.abs()
                * ((u[i][0] * e[0] + u[i][1] * e[1]).abs()
                    + (u[j][0] * e[0] + u[j][1] * e[1]).abs());
        }
        // The force the structure last spread (elastic + drive, at the step's midpoint)
        // must sum to zero: every element and the drive act in equal and opposite pairs.
        let f = sim.structure().last_forces();
        let net = f
            .iter()
            .fold([0.0f64; 2], |s, v| [s[0] + v[0], s[1] + v[1]]);
        let total: f64 = f.iter().map(|v| v[0].hypot(v[1])).sum();
        if total > 0.0 {
            let rel = net[0].hypot(net[1]) / total;
            self.max_net_force = self.max_net_force.max(rel);
        }
        let mom = sim.fluid().momentum();
        self.max_momentum = self.max_momentum.max(mom[0].hypot(mom[1]));
        if step.is_multiple_of(self.sample_every) {
            self.series.push([
                t,
                diameter,
                centroid_y,
                x[m][1],
                velocity_y,
                margin_radial_speed,
                force,
                power,
                mom[1],
            ]);
        }
        let w = self.smooth.len();
        let slot = (self.smooth_seen % w as u64) as usize;
        self.smooth_sum += diameter - self.smooth[slot];
        self.smooth[slot] = diameter;
        self.smooth_seen += 1;
        if self.smooth_seen >= w as u64 {
            // The mean of the last w samples belongs to the middle of the window.
            let lag = 0.5 * (w - 1) as f64 * sim.params().dt;
            self.track_extrema(t - lag, self.smooth_sum / w as f64);
        }
        self.cycle_dmin = self.cycle_dmin.min(diameter);
        self.cycle_dmax = self.cycle_dmax.max(diameter);
        if step == 0 {
            self.cycle_start_y = centroid_y;
            return;
        }
        self.cycle_power += power;
        self.cycle_steps += 1;
        let fringe = sim.fluid().fringe_last_step();
        if let Some(taken) = fringe {
            self.cycle_fringe[0] += taken.downward_momentum;
            self.cycle_fringe[1] += taken.energy;
        }
        if step.is_multiple_of(self.steps_per_cycle) {
            let period = 1.0 / self.frequency;
            let distance = centroid_y - self.cycle_start_y;
            let mean_speed = distance / period;
            let amplitude = self.cycle_dmax - self.cycle_dmin;
            let p = self.cycle_power / self.cycle_steps as f64;
            self.cycles.push(CycleMetrics {
                cycle: self.cycles.len() + 1,
                t_end: t,
                diameter_min: self.cycle_dmin,
                diameter_max: self.cycle_dmax,
                amplitude,
                distance,
                mean_speed,
                strouhal: metrics::strouhal(self.frequency, amplitude, mean_speed),
                inverse_strouhal: metrics::inverse_strouhal(self.frequency, amplitude, mean_speed),
                power: p,
                cot: metrics::cost_of_transport(p, distance),
                fringe_momentum: fringe.map(|_| self.cycle_fringe[0]),
                fringe_energy: fringe.map(|_| self.cycle_fringe[1]),
            });
            self.cycle_fringe = [0.0; 2];
            self.cycle_start_y = centroid_y;
            self.cycle_power = 0.0;
            self.cycle_steps = 0;
            self.cycle_dmin = diameter;
            self.cycle_dmax = diameter;
        }
    }
}

/// How a run ended.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "status", rename_all = "snake_case")]
pub enum RunOutcome {
    /// All steps done.
    Completed,
    /// Stopped by the guard.
    Diverged(Diverged),
}

/// Everything one job of the ch. 3 study reports.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct BellReport {
    /// Which experiment.
    pub mode: Mode,
    /// The parameters run.
    pub params: ProlateBell,
    /// Model values and numerics derived from them.
    pub derived: Derived,
    /// How it ended.
    pub outcome: RunOutcome,
    /// Steps taken.
    pub steps_taken: u64,
    /// Simulated time reached.
    pub time: f64,
    /// Free-vibration measurements (free-vibration mode).
    pub vibration: Option<VibrationMetrics>,
    /// One entry per completed cycle (driven mode).
    pub cycles: Vec<CycleMetrics>,
    /// Averages over cycles 20–25, or over the last five the run has.
    pub window: Option<WindowMetrics>,
    /// Physics checks.
    pub conservation: Conservation,
    /// Wall-clock seconds of the time stepping.
    pub wall_seconds: f64,
    /// Milliseconds per step.
    pub ms_per_step: f64,
    /// Newton and Krylov iterations of an implicit coupling.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub implicit: Option<ImplicitStats>,
}

/// A ch. 3 job that can be advanced in pieces (for checkpoints) and reported at the end.
pub struct BellRun {
    /// The simulation.
    pub sim: Simulation<FiberModel, 2>,
    /// Its measurements so far.
    pub probe: BellProbe,
    params: ProlateBell,
    mode: Mode,
    derived: Derived,
    wall_seconds: f64,
    diverged: Option<Diverged>,
}

impl BellRun {
    /// Sets up a run of `cycles` cycles (of `1/f` driven, `1/f_ref` in free vibration).
    pub fn new(params: &ProlateBell, mode: Mode, cycles: f64) -> Result<Self, String> {
        params
            .validate()
            .map_err(|(k, r)| format!("parameter `{k}`: {r}"))?;
        if !(cycles.is_finite() && cycles > 0.0) {
            return Err(format!("cycles must be positive, got {cycles}"));
        }
        let grid = params.grid()?;
        let geom = params.geometry(mode);
        let model = params.model(&geom, mode);
        let fluid = FluidParams::new(1.0, params.mu()).with_advection(params.convection);
        let mut sim = Simulation::new(
            &grid,
            fluid,
            model,
            geom.start.clone(),
            StepParams::new(0.0),
        );
        sim.fluid_mut().set_fringe(params.fringe.clone());
        if params.frame == Frame::Follow {
            sim.follow_from_here();
        }
        let frequency = params.frequency(mode);
        let period = 1.0 / frequency;
        let estimate = sim.estimate_dt(params.expected_speed(mode), 0.5);
        sim.set_coupling(params.coupling, ImplicitSettings::default())?;
        let plan = params.plan_steps(mode, cycles, estimate.omega_max, grid.h_min())?;
        let (dt, steps_per_cycle, steps) = (plan.dt, plan.steps_per_cycle, plan.steps);
        sim.set_dt(dt);
        let sample_every = (steps_per_cycle / params.samples_per_cycle as u64).max(1);
        let waveform = (mode == Mode::Driven).then(|| params.waveform());
        let probe = BellProbe::new(&geom, waveform, frequency, (steps_per_cycle, sample_every));
        let derived = Derived {
            rho: 1.0,
            mu: params.mu(),
            re: frequency / params.mu(),
            k_s: params.k_s(),
            k_b: params.k_b(),
            force_density: if mode == Mode::Driven {
                params.force_density()
            } else {
                0.0
            },
            grid: [grid.n()[0], grid.n()[1]],
            h: params.h(),
            markers: geom.preferred.len(),
            ds: geom.ds,
            driven_markers: if mode == Mode::Driven { geom.driven } else { 0 },
            coupling: params.coupling,
            dt,
            dt_estimate: estimate,
            period,
            steps_per_cycle,
            steps,
        };
        Ok(BellRun {
            sim,
            probe,
            params: params.clone(),
            mode,
            derived,
            wall_seconds: 0.0,
            diverged: None,
        })
    }

    /// The derived values and numerics.
    pub fn derived(&self) -> &Derived {
        &self.derived
    }

    /// The vorticity now, with the bell's markers as its outline (a snapshot plot's data).
    pub fn field_slice(&self) -> crate::vorticity::FieldSlice {
        let g = self.sim.grid();
        let [nx, ny, _] = g.n();
        let [hx, hy, _] = g.h();
        let [lx, ly, _] = g.len();
        let w = crate::vorticity::vorticity_2d(g, self.sim.fluid().velocity());
        crate::vorticity::FieldSlice {
            t: self.sim.time(),
            label: "ω_z".into(),
            na: nx,
            nb: ny,
            extent: [-0.5 * hx, lx - 0.5 * hx, -0.5 * hy, ly - 0.5 * hy],
            values: w.iter().map(|&v| v as f32).collect(),
            outline: vec![self.sim.positions().to_vec()],
        }
    }

    /// Whether the run has nothing left to do.
    pub fn done(&self) -> bool {
        self.diverged.is_some() || self.sim.steps() >= self.derived.steps
    }

    /// Advances by at most `max_steps`; returns whether the run is now done. A divergence
    /// ends the run (it is kept for the report), it is not an error of this call.
    pub fn advance(&mut self, max_steps: u64) -> bool {
        if self.done() {
            return true;
        }
        let n = max_steps.min(self.derived.steps - self.sim.steps());
        let start = std::time::Instant::now();
        if let Err(d) = self.sim.run(n, &mut [&mut self.probe]) {
            self.diverged = Some(d);
        }
        self.wall_seconds += start.elapsed().as_secs_f64();
        self.done()
    }

    /// A fingerprint of everything that defines this run (parameters, mode, length):
    /// a checkpoint of another run is refused.
    pub fn config_id(&self) -> String {
        let spec = serde_json::json!({
            "scene": "ch3", "mode": self.mode, "params": self.params,
            "steps": self.derived.steps, "dt": self.derived.dt,
        });
        let digest = Sha256::digest(spec.to_string().as_bytes());
        digest.iter().map(|b| format!("{b:02x}")).collect()
    }

    /// Writes a checkpoint (simulation and measurements) atomically to `path`.
    pub fn save_checkpoint(&self, path: &Path) -> Result<(), CheckpointError> {
        let extra = serde_json::json!({
            "probe": self.probe,
            "wall_seconds": self.wall_seconds,
            "implicit": self.sim.implicit_stats(),
        });
        checkpoint::save_with_extra(&self.sim, path, &self.config_id(), &extra.to_string())
    }

    /// Continues from a checkpoint of this same run; the run then ends bit for bit where
    /// an uninterrupted one would.
    pub fn resume(&mut self, path: &Path) -> Result<(), CheckpointError> {
        let id = self.config_id();
        let extra = checkpoint::load_with_extra(&mut self.sim, path, &id)?;
        #[derive(Deserialize)]
        struct Extra {
            probe: BellProbe,
            wall_seconds: f64,
            #[serde(default)]
            implicit: Option<ImplicitStats>,
        }
        let e: Extra = serde_json::from_str(&extra)
            .map_err(|e| CheckpointError::Corrupt(format!("measurements: {e}")))?;
        self.probe = e.probe;
        self.wall_seconds = e.wall_seconds;
        if let Some(stats) = e.implicit {
            self.sim.set_implicit_stats(stats);
        }
        Ok(())
    }

    /// Runs to the end.
    pub fn run_to_end(&mut self) {
        while !self.advance(u64::MAX) {}
    }

    /// The report of what has run so far.
    pub fn report(&self) -> BellReport {
        let p = &self.probe;
        let vibration = (self.mode == Mode::FreeVibration).then(|| vibration_metrics(&p.extrema));
        let window = window_metrics(&p.cycles, self.probe.frequency);
        let taken = self.sim.steps();
        BellReport {
            mode: self.mode,
            params: self.params.clone(),
            derived: self.derived.clone(),
            outcome: match &self.diverged {
                None => RunOutcome::Completed,
                Some(d) => RunOutcome::Diverged(d.clone()),
            },
            steps_taken: taken,
            time: self.sim.time(),
            vibration,
            cycles: if self.mode == Mode::Driven {
                p.cycles.clone()
            } else {
                Vec::new()
            },
            window: if self.mode == Mode::Driven {
                window
            } else {
                None
            },
            conservation: Conservation {
                max_net_force: p.max_net_force,
                max_momentum: p.max_momentum,
            },
            wall_seconds: self.wall_seconds,
            ms_per_step: 1e3 * self.wall_seconds / taken.max(1) as f64,
            implicit: self.sim.implicit_stats(),
        }
    }
}

fn vibration_metrics(extrema: &[Extremum]) -> VibrationMetrics {
    let period = extrema.get(1).map(|e| e.t);
    let amplitude_ratio = match extrema {
        [a, b, c, ..] => Some((c.diameter - b.diameter).abs() / (b.diameter - a.diameter).abs()),
        _ => None,
    };
    VibrationMetrics {
        natural_frequency: period.map(|p| 1.0 / p),
        period,
        half_period_frequency: extrema.first().map(|e| 0.5 / e.t),
        amplitude_ratio,
        extrema: extrema.to_vec(),
    }
}

/// The seed's window is pulses 20–25; a shorter run uses its last five.
fn window_metrics(cycles: &[CycleMetrics], f: f64) -> Option<WindowMetrics> {
    if cycles.is_empty() {
        return None;
    }
    let last = cycles.len().min(25);
    let first = last.saturating_sub(4).max(1);
    let w = &cycles[first - 1..last];
    let n = w.len() as f64;
    let mean = |g: &dyn Fn(&CycleMetrics) -> f64| w.iter().map(g).sum::<f64>() / n;
    let distance = mean(&|c| c.distance);
    let power = mean(&|c| c.power);
    let amplitude = mean(&|c| c.amplitude);
    let speed = distance * f;
    Some(WindowMetrics {
        cycles: [first, last],
        mean_speed: speed,
        distance_per_pulse: distance,
        amplitude,
        power,
        cot: metrics::cost_of_transport(power, distance),
        strouhal: metrics::strouhal(f, amplitude, speed),
    })
}

/// Runs one job to the end and reports it.
pub fn run(params: &ProlateBell, mode: Mode, cycles: f64) -> Result<BellReport, String> {
    let mut r = BellRun::new(params, mode, cycles)?;
    r.run_to_end();
    Ok(r.report())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn geometry_is_symmetric_uniform_and_on_the_ellipse() {
        let p = ProlateBell {
            cells_per_length: 32,
            ..Default::default()
        };
        let g = p.geometry(Mode::FreeVibration);
        let m = g.apex;
        let c = [p.center[0] * p.domain[0], p.center[1] * p.domain[1]];
        for i in 0..=2 * m {
            let (a, b) = (g.preferred[i], g.preferred[g.mirror(i)]);
            assert!((a[0] + b[0] - 2.0 * c[0]).abs() < 1e-12 && (a[1] - b[1]).abs() < 1e-12);
            let r = ((a[0] - c[0]) / p.a).powi(2) + ((a[1] - c[1]) / p.b).powi(2);
            assert!((r - 1.0).abs() < 1e-12, "marker {i} off the ellipse: {r}");
            let s = g.start[i];
            let r = ((s[0] - c[0]) / (0.9 * p.a)).powi(2) + ((s[1] - c[1]) / p.b).powi(2);
            assert!(
                (r - 1.0).abs() < 1e-12,
                "start marker {i} off the squeezed ellipse"
            );
        }
        let gaps: Vec<f64> = (0..2 * m).map(|i| width(&g.preferred, i, i + 1)).collect();
        let (lo, hi) = gaps
            .iter()
            .fold((f64::MAX, 0.0f64), |(l, h), &v| (l.min(v), h.max(v)));
        // Chords of equal arcs differ only by the curvature's second-order effect.
        assert!((hi - lo) / g.ds < 1e-3, "spacing {lo}..{hi}");
        assert!((g.ds - 0.5 * p.h()).abs() / g.ds < 0.05);
        // The widest pair sits at the equator, the lowest marker at y_c − d.
        assert!((g.preferred[g.widest][1] - c[1]).abs() < g.ds);
        assert!((g.preferred[0][1] - (c[1] - p.d)).abs() < 1e-12);
        let w = width(&g.start, g.widest, g.mirror(g.widest));
        assert!((w - 0.9).abs() < 2e-3, "squeezed diameter {w}");
    }

    #[test]
    fn drive_force_is_equal_and_opposite_and_contracts() {
        let p = ProlateBell {
            cells_per_length: 32,
            ..Default::default()
        };
        let g = p.geometry(Mode::Driven);
        let model = p.model(&g, Mode::Driven);
        let t = 0.25 / p.f;
        let mut f = vec![[0.0; 2]; g.preferred.len()];
        model.total_forces(t, &g.preferred, &mut f);
        let net = f.iter().fold([0.0, 0.0], |s, v| [s[0] + v[0], s[1] + v[1]]);
        let scale = p.force_density() * g.ds;
        assert!(net[0].abs() < 1e-12 * scale && net[1].abs() < 1e-12 * scale);
        // At the peak of the sine the left margin is pushed right, toward the axis.
        assert!(f[0][0] > 0.9 * scale && f[g.mirror(0)][0] < -0.9 * scale);
        assert!(
            f[g.driven + 2][0].abs() < 1e-9,
            "undriven marker has a force"
        );
    }

    #[test]
    fn overrides_reach_the_model() {
        let p = ProlateBell::default()
            .with_overrides(&[
                ("kb_scale".into(), "4".into()),
                ("table_reading".into(), "per_length".into()),
            ])
            .unwrap();
        assert!((p.k_b() - 4.0 * 0.0528 * 0.86f64.powi(2)).abs() < 1e-12);
        let e = ProlateBell::default()
            .with_overrides(&[("kb".into(), "4".into())])
            .unwrap_err();
        assert!(e.to_string().contains("unknown parameter `kb`"));
        let e = ProlateBell::default()
            .with_overrides(&[("mu_scale".into(), "-1".into())])
            .unwrap_err();
        assert!(e.to_string().contains("mu_scale"), "{e}");
    }
}

#[cfg(test)]
mod far_field_tests {
    use super::*;

    #[test]
    fn a_following_box_swims_like_the_lab_box_its_fringe_reports_the_wake_and_one_that_does_not_fit_is_refused(
    ) {
        let p = ProlateBell {
            cells_per_length: 16,
            domain: [3.0, 4.0],
            ..ProlateBell::default()
        };
        let report = |p: &ProlateBell| {
            let mut r = run(p, Mode::Driven, 2.0).unwrap();
            r.wall_seconds = 0.0;
            r.ms_per_step = 0.0;
            r
        };
        let lab = report(&p);
        let follow = report(&ProlateBell {
            frame: Frame::Follow,
            ..p.clone()
        });
        assert!(
            matches!(lab.outcome, RunOutcome::Completed),
            "{:?}",
            lab.outcome
        );
        assert_eq!(lab.cycles.len(), follow.cycles.len());
        // Relabelled, not re-solved: the same swimming to round-off, in the lab frame.
        for (a, b) in lab.cycles.iter().zip(&follow.cycles) {
            let (a, b) = (
                serde_json::to_value(a).unwrap(),
                serde_json::to_value(b).unwrap(),
            );
            for key in ["mean_speed", "amplitude"] {
                let (x, y) = (a[key].as_f64().unwrap(), b[key].as_f64().unwrap());
                assert!(
                    (x - y).abs() <= 1e-9 * x.abs().max(1e-3),
                    "{key}: {x} vs {y}"
                );
            }
        }
        assert!(
            lab.cycles[1].mean_speed > 0.05,
            "the bell swims a few cells"
        );
        assert!(lab.cycles.iter().all(|c| c.fringe_momentum.is_none()));

        // A slab of strength 0 changes no bit; one of strength 10 reports, per cycle, the
        // wake's downward momentum it brought to rest and the energy it took.
        let slab = |strength| Fringe {
            start: 3.25,
            thickness: 0.75,
            strength,
            ramp: None,
        };
        let idle = report(&ProlateBell {
            frame: Frame::Follow,
            fringe: Some(slab(0.0)),
            ..p.clone()
        });
        for (a, b) in follow.cycles.iter().zip(&idle.cycles) {
            assert_eq!(a.mean_speed.to_bits(), b.mean_speed.to_bits());
            assert_eq!(b.fringe_momentum, Some(0.0));
        }
        let damped = report(&ProlateBell {
            frame: Frame::Follow,
            fringe: Some(slab(10.0)),
            ..p.clone()
        });
        for c in &damped.cycles {
            let (m, e) = (c.fringe_momentum.unwrap(), c.fringe_energy.unwrap());
            assert!(m <= 0.0 && e >= 0.0, "cycle {}: {m} {e}", c.cycle);
        }
        assert!(
            damped.cycles[1].fringe_momentum.unwrap() < 0.0,
            "by the second cycle the wake reaches the slab"
        );
        let bad = ProlateBell {
            fringe: Some(Fringe {
                start: 3.0,
                thickness: 2.5,
                strength: 5.0,
                ramp: None,
            }),
            ..p.clone()
        };
        assert_eq!(bad.validate().unwrap_err().0, "fringe.thickness");
    }
}
