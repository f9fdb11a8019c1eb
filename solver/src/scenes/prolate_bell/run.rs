//! A ch. 3 job: set up from the parameters, advanced in pieces, checkpointed and
//! resumed, and reported with the values it derived.

use super::measurements::{
    vibration_metrics, window_metrics, Conservation, CycleMetrics, VibrationMetrics, WindowMetrics,
};
use super::params::{Mode, ProlateBell};
use super::probe::BellProbe;
use crate::checkpoint::{self, CheckpointError};
use crate::guard::Diverged;
use crate::integrator::{
    Coupling, DtEstimate, ImplicitSettings, ImplicitStats, Simulation, StepParams,
};
use crate::scenes::Frame;
use crate::structure::fibre::FiberModel;
use crate::FluidParams;
use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};
use std::path::Path;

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
    pub fn field_slice(&self) -> crate::observe::vorticity::FieldSlice {
        let g = self.sim.grid();
        let [nx, ny, _] = g.n();
        let [hx, hy, _] = g.h();
        let [lx, ly, _] = g.len();
        let w = crate::observe::vorticity::vorticity_2d(g, self.sim.fluid().velocity());
        crate::observe::vorticity::FieldSlice {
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

/// Runs one job to the end and reports it.
pub fn run(params: &ProlateBell, mode: Mode, cycles: f64) -> Result<BellReport, String> {
    let mut r = BellRun::new(params, mode, cycles)?;
    r.run_to_end();
    Ok(r.report())
}
