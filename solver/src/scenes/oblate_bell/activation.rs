//! The active tension's fields (eqs. 4.2.13–4.2.16, 6.2.1–6.2.2): the musculature β(z) on
//! the margin and its average over a cell, and the activation α(t, ϑ), uniform (ch. 4–5)
//! or a bidirectional travelling wave (ch. 6).

use super::params::OblateBell;
use std::f64::consts::PI;

/// Red-refinement level of the cell average of β (8³ = 512 equal-volume points).
pub(super) const BETA_LEVEL: usize = 3;

fn sigmoid(x: f64) -> f64 {
    1.0 / (1.0 + (-x).exp())
}

impl OblateBell {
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
        rules: &crate::structure::fe::quadrature::Rules,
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
}
