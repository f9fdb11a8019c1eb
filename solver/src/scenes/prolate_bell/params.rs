//! The scene's parameters: Table 3.1, the knobs a study varies and the numerics, with
//! their defaults, their `key=value` overrides and the checks that name a bad one.

use crate::fluid::fringe::Fringe;
use crate::integrator::Coupling;
use crate::scenes::overrides::{self, OverrideError};
use crate::scenes::{limits, Frame};
use crate::Advection;
use serde::{Deserialize, Serialize};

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
    /// ([`crate::fluid::fringe`]), in units of L. Left out of the JSON form while absent.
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

impl ProlateBell {
    /// The parameters with `key=value` overrides applied and checked.
    pub fn with_overrides(&self, sets: &[(String, String)]) -> Result<Self, OverrideError> {
        overrides::apply_checked(self, sets, Self::validate)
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
}
