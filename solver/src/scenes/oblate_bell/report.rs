//! What a bell job reports: the figures of each cycle ([`BellCycle`]), the whole report
//! ([`OblateReport`]), and the cycle-mean rate of a sampled angle.

use super::params::OblateBell;
use super::sample::BellSample;
use crate::guard::Diverged;
use crate::integrator::DtEstimate;
use serde::{Deserialize, Serialize};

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

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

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
}
