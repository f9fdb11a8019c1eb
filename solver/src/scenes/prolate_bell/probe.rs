//! [`BellProbe`]: the observer that sees every step of a bell and keeps its per-cycle
//! statistics, turning points and thinned time series.

use super::geometry::{width, BellGeometry};
use super::measurements::{CycleMetrics, Extremum};
use crate::integrator::{Observer, Simulation};
use crate::scenes::metrics;
use crate::structure::fibre::{FiberModel, Waveform};
use serde::{Deserialize, Serialize};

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
    pub(super) frequency: f64,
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
    pub(super) fn new(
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
