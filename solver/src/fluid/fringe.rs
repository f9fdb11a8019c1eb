//! The fringe: a slab across the box's last axis in which the velocity is relaxed toward
//! rest, so that a wake leaving through the periodic boundary is brought to rest before it
//! comes back in (Spalart 1988; Nordström, Nordin & Henningson 1999, "The fringe region
//! technique and the Fourier method used in the direct numerical simulation of spatially
//! evolving viscous flows", SIAM J. Sci. Comput. 20).
//!
//! The forcing is `f = −ρ λ(s) (u − u_∞)` with `u_∞ = 0` (the far field is at rest) and the
//! smooth profile of Nordström et al. (their step function S):
//!
//! ```text
//! λ(s) = λ_max [S(s / r) − S((s − t) / r + 1)],
//! S(x) = 0 (x ≤ 0),  1 / (1 + exp(1/(x − 1) + 1/x)) (0 < x < 1),  1 (x ≥ 1)
//! ```
//!
//! where `s` is the distance from the slab's start along the last axis (periodic), `t` its
//! thickness and `r` the length over which it rises and falls. In a step of `Δt` the force
//! is `−ρ (1 − e^{−λΔt}) / Δt · u^n`: the exact decay of `du/dt = −λu` over the step, so
//! no strength makes the step unstable. The projection then removes the part of it that
//! is a gradient.

use serde::{Deserialize, Serialize};

/// Where and how strongly the fringe acts (all lengths in the box's units).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Fringe {
    /// Where the slab starts along the last axis (it extends toward larger coordinates and
    /// wraps across the periodic boundary).
    pub start: f64,
    /// The slab's thickness `t`.
    pub thickness: f64,
    /// `λ_max`, the relaxation rate in the slab's middle (per unit time).
    pub strength: f64,
    /// The length `r` over which the rate rises and falls; `None` (the default): a quarter
    /// of the thickness.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ramp: Option<f64>,
}

/// Nordström et al.'s smooth step.
fn smooth_step(x: f64) -> f64 {
    if x <= 0.0 {
        0.0
    } else if x >= 1.0 {
        1.0
    } else {
        1.0 / (1.0 + (1.0 / (x - 1.0) + 1.0 / x).exp())
    }
}

impl Fringe {
    /// The ramp length `r`.
    pub fn ramp(&self) -> f64 {
        self.ramp.unwrap_or(0.25 * self.thickness)
    }

    /// Checks the fringe against a box whose last axis is `length` long; `Err((key,
    /// reason))` with the key under `fringe`.
    pub fn validate(&self, length: f64) -> Result<(), (&'static str, String)> {
        if !(self.thickness.is_finite() && self.thickness > 0.0) {
            return Err((
                "thickness",
                format!("must be positive, got {}", self.thickness),
            ));
        }
        if self.thickness > 0.5 * length {
            return Err((
                "thickness",
                format!(
                    "{} is more than half the box's height {length}: the fringe would take the box",
                    self.thickness
                ),
            ));
        }
        if !(self.start.is_finite() && (0.0..length).contains(&self.start)) {
            return Err((
                "start",
                format!("must be in [0, {length}), got {}", self.start),
            ));
        }
        if !(self.strength.is_finite() && self.strength >= 0.0) {
            return Err((
                "strength",
                format!("must be non-negative and finite, got {}", self.strength),
            ));
        }
        let r = self.ramp();
        if !(r.is_finite() && r > 0.0 && r <= 0.5 * self.thickness) {
            return Err(("ramp", format!("must be in (0, thickness/2], got {r}")));
        }
        Ok(())
    }

    /// The scene key of one of [`Fringe::validate`]'s keys (`fringe.thickness`, …).
    pub fn key(k: &str) -> &'static str {
        match k {
            "start" => "fringe.start",
            "thickness" => "fringe.thickness",
            "strength" => "fringe.strength",
            _ => "fringe.ramp",
        }
    }

    /// `λ` at coordinate `z` along a last axis `length` long.
    pub fn rate(&self, z: f64, length: f64) -> f64 {
        let s = (z - self.start).rem_euclid(length);
        let r = self.ramp();
        self.strength * (smooth_step(s / r) - smooth_step((s - self.thickness) / r + 1.0))
    }

    /// Per plane `k` of `n` along a last axis of spacing `h`, the step's decay factor
    /// `ρ (1 − e^{−λΔt}) / Δt` at the faces normal to that axis (`z = k h`, `faces`) and at
    /// the cell centres (`z = (k + ½) h`, where the other components live).
    pub fn factors(&self, n: usize, h: f64, rho: f64, dt: f64) -> (Vec<f64>, Vec<f64>) {
        let length = n as f64 * h;
        let factor = |z: f64| rho * -(-self.rate(z, length) * dt).exp_m1() / dt;
        (
            (0..n).map(|k| factor(k as f64 * h)).collect(),
            (0..n).map(|k| factor((k as f64 + 0.5) * h)).collect(),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn slab() -> Fringe {
        Fringe {
            start: 4.0,
            thickness: 1.0,
            strength: 10.0,
            ramp: None,
        }
    }

    #[test]
    fn the_rate_is_zero_outside_the_slab_full_in_its_middle_and_smooth_between() {
        let f = slab();
        let l = 5.0;
        assert_eq!(f.rate(3.99, l), 0.0);
        assert_eq!(f.rate(0.01, l), 0.0);
        assert!((f.rate(4.5, l) - 10.0).abs() < 1e-12);
        // Symmetric rise and fall, half strength at the middle of each ramp.
        assert!((f.rate(4.125, l) - 5.0).abs() < 1e-12);
        assert!((f.rate(4.875, l) - 5.0).abs() < 1e-12);
        // The slab wraps across the periodic boundary.
        let wrapped = Fringe {
            start: 4.5,
            ..slab()
        };
        assert!((wrapped.rate(0.0, l) - 10.0).abs() < 1e-12);
        assert!((wrapped.rate(0.375, l) - 5.0).abs() < 1e-12);
        let mut last = 0.0;
        for k in 0..=100 {
            let v = f.rate(4.0 + 0.0025 * k as f64, l);
            assert!(v >= last - 1e-12, "monotone on the rise");
            last = v;
        }
    }

    #[test]
    fn a_fringe_that_does_not_fit_is_refused_by_key() {
        let key = |f: Fringe| f.validate(5.0).unwrap_err().0;
        assert_eq!(
            key(Fringe {
                thickness: 3.0,
                ..slab()
            }),
            "thickness"
        );
        assert_eq!(
            key(Fringe {
                thickness: 0.0,
                ..slab()
            }),
            "thickness"
        );
        assert_eq!(
            key(Fringe {
                start: 5.0,
                ..slab()
            }),
            "start"
        );
        assert_eq!(
            key(Fringe {
                strength: -1.0,
                ..slab()
            }),
            "strength"
        );
        assert_eq!(
            key(Fringe {
                ramp: Some(0.6),
                ..slab()
            }),
            "ramp"
        );
        assert!(slab().validate(5.0).is_ok());
    }
}
