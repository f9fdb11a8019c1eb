//! What the chapter reports of a run: per-cycle figures, their window averages, the
//! free vibration's turning points and frequency, and the conservation checks.

use crate::scenes::metrics;
use serde::{Deserialize, Serialize};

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

pub(super) fn vibration_metrics(extrema: &[Extremum]) -> VibrationMetrics {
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
pub(super) fn window_metrics(cycles: &[CycleMetrics], f: f64) -> Option<WindowMetrics> {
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
