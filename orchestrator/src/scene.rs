//! The scenes a study may name, seen from the orchestrator: their parameters, modes,
//! metrics, cost estimates, and how one job of each runs in pieces with checkpoints.
//!
//! The solver knows nothing of studies; this module is the one place that maps a job's
//! JSON specification onto a solver run and its report onto named scalar metrics.

use serde_json::Value;
use solver::scenes::job::SceneJob;
use solver::scenes::oblate_bell::{OblateBell, OblateJob, Symmetry};
use solver::scenes::overrides::{self, OverrideError};
use solver::scenes::prolate_bell::{BellRun, Mode, ProlateBell, STEP_ONLY_KEYS};
use solver::Diverged;
use std::collections::HashMap;
use std::path::Path;

/// The scenes, with a one-line description each.
pub const SCENES: &[(&str, &str)] = &[
    (
        "ch3",
        "2D prolate bell of springs and beams (seed ch. 3); modes free-vibration, driven",
    ),
    (
        "ch4",
        "3D oblate IBFE bell, uniform tension (seed ch. 4, Table 4.1); mode swim",
    ),
    (
        "ch5",
        "the ch. 4 bell, Re set by viscosity (seed ch. 5); mode swim",
    ),
    (
        "ch6",
        "3D oblate IBFE bell turning on a tension wave (seed ch. 6, Table 6.1); mode turn",
    ),
];

/// A scene by name.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Scene {
    /// The seed's ch. 3 prolate bell.
    Ch3,
    /// The ch. 4 oblate bell (uniform tension).
    Ch4,
    /// The ch. 5 oblate bell (the ch. 4 bell; studies vary Re).
    Ch5,
    /// The ch. 6 turning bell.
    Ch6,
}

/// The scenes' names, for messages.
fn scene_names() -> String {
    SCENES.iter().map(|s| s.0).collect::<Vec<_>>().join(", ")
}

/// Why a scene could not be used.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum SceneError {
    /// No scene of that name.
    #[error("unknown scene `{0}`; the scenes are: {names}", names = scene_names())]
    UnknownScene(String),
    /// The scene has no such mode.
    #[error("unknown mode `{mode}`; the modes are: {}", known.join(", "))]
    UnknownMode { mode: String, known: Vec<String> },
    /// A parameter override was rejected.
    #[error("{0}")]
    Param(OverrideError),
    /// Anything else about the job.
    #[error("{0}")]
    Invalid(String),
}

/// The end of a job, as the orchestrator records it.
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize, PartialEq)]
pub struct JobResult {
    /// `succeeded` or `diverged`.
    pub outcome: String,
    /// The solver's typed reason when diverged.
    pub reason: Option<String>,
    /// Simulated time at which it diverged.
    pub diverged_at: Option<f64>,
    /// Named scalars (physics), sorted by name.
    pub metrics: Vec<(String, f64)>,
    /// Cost scalars (wall seconds, steps, ...): they differ between an interrupted and an
    /// uninterrupted run, so they are kept apart from the physics.
    pub cost: Vec<(String, f64)>,
    /// The scene's full report.
    pub report: Value,
    /// Time-series column names (rows are in `series.csv`).
    pub series_columns: Vec<String>,
}

/// A job of a scene that advances in pieces: the solver's [`SceneJob`] of whichever bell.
pub struct SceneRun {
    job: Box<dyn SceneJob>,
}

/// Seconds per step of the bell's Lagrangian work at L/32, whole box (see
/// `Scene::estimate_seconds`), with two jobs at once: 75.0 ms on one idle core in `cargo
/// bench --bench oblate_bell` (placement ×2, spreading in slab order, interpolation ×2, FE
/// forces, check; 2026-12-21, after issue 20's third pass), times 1.8, the slow-down of a
/// job beside another that the ch4-ladder quarter rungs showed (L/32: 481 s of CPU for
/// 6321 steps and 160 re-estimates, against 477 s from this model).
const OBLATE_STRUCTURE_S: f64 = 0.135;
/// How the bell's quadrature points grow with the point density: 322 045 points at
/// density 2 and 1 302 613 at 3 for the ch. 4 bell at L/32 (a ratio of 4.04 = 1.5^3.44;
/// the rule bisects tets in three dimensions).
const OBLATE_POINTS_EXPONENT: f64 = 3.44;
/// Seconds per grid cell per step of the bell scenes' fluid solve, two jobs at once: the
/// L/32 whole box's fluid step, 57.3 ms for 1 024 000 cells on one idle core, times 1.8 as
/// above.
const OBLATE_CELL_S: f64 = 1.0e-7;
/// Cost per quadrature point of a mirror box's Lagrangian work over the whole box's (the
/// stencils that cross a plane are folded): 20.7 against 75.0 ms for a quarter of the
/// points (ch. 4 bell, L/32, the run above), mirrored mesh in both boxes.
const MIRROR_STRUCTURE_FACTOR: f64 = 1.10;
/// Cost per grid cell of a mirror box's fluid step over the whole box's (its cosine and
/// sine transforms cost more per value than the periodic FFT), quarter and half box: fluid
/// step 18.5 against 57.3 ms (ch. 4, L/32, the run above) and 74.8 against 122.8 ms (ch. 6,
/// before the transforms' second pass; no study runs in a half box).
const MIRROR_CELL_FACTOR: [f64; 2] = [1.29, 1.22];
/// Mean step of an adaptive bell run over `dt_fraction` × the step model below:
/// measured 0.82 for the ch. 4 bell at L/32, 0.75 at L/24 and 0.70 for the ch. 6 bell
/// at L/32 (docs/model-notes.md, "Adaptive step"); the deforming bell is stiffer than the
/// reference one for most of a cycle.
const ADAPTIVE_MEAN_STEP: f64 = 0.75;
/// Cost of one warm re-estimate of an adaptive run, in steps: four power iterations of
/// one spread of the nodal force difference, a projection and an interpolation each (no
/// fluid solve, no point placement); the bench measures eight at 5.2–6 steps.
const ADAPTIVE_ESTIMATE_STEPS: f64 = 3.0;
/// CPU seconds per step that do not shrink with the grid (the bell's minimum of layers
/// through the thickness, the per-step probes and the observers): the quick profiles'
/// L/16 jobs took 1.25–1.6 × their estimate, 27–33 ms of CPU per step against the model's
/// 21 (`plan --calibrate`, 27 jobs of ch4-, ch5- and ch6-quick beside the ch3-quick jobs);
/// at L/32 it is under 3 % of a step.
const OBLATE_STEP_FLOOR_S: f64 = 7.0e-3;
/// Cost per grid cell of the bell scene's fluid step with the upwinded (CUI) convection
/// over the centred one: the ch. 5 jobs at Re = 1000 in the quarter box at L/32, one
/// thread each beside another job, took 950.7 s of CPU with CUI against 453.5 s centred
/// (2.10× the job); with the Lagrangian work unchanged that is 3.5× the fluid's share
/// (the limiter branches per face and reads a 5-point stencil per axis).
const OBLATE_CUI_CELL_FACTOR: f64 = 3.5;
/// The same for the 2D bell's fluid step: the shear-layer runs took 1.7× and 2.2× the
/// centred scheme's time at N = 64 and 128 (docs/model-notes.md, "Upwinded convection").
const PROLATE_CUI_CELL_FACTOR: f64 = 2.0;

/// The memory of the machines that run this process's jobs, when they are not this one.
#[derive(Clone, Debug, PartialEq)]
pub struct MemoryBound {
    /// MiB of the largest machine a job may land on.
    pub mb: f64,
    /// Which machines, for the message: "the largest node of Slurm partition `p` has".
    pub what: String,
}

static MEMORY_BOUND: std::sync::OnceLock<MemoryBound> = std::sync::OnceLock::new();

/// Checks every job this process resolves against `bound` instead of this machine's
/// memory (`--executor slurm`: a login node may be much smaller than the cluster's nodes).
/// The first call decides; returns whether it was this one.
pub fn run_jobs_on(bound: MemoryBound) -> bool {
    MEMORY_BOUND.set(bound).is_ok()
}

impl Scene {
    /// The scene called `name`.
    pub fn by_name(name: &str) -> Result<Scene, SceneError> {
        match name {
            "ch3" => Ok(Scene::Ch3),
            "ch4" => Ok(Scene::Ch4),
            "ch5" => Ok(Scene::Ch5),
            "ch6" => Ok(Scene::Ch6),
            other => Err(SceneError::UnknownScene(other.to_string())),
        }
    }

    /// Its name.
    pub fn name(self) -> &'static str {
        match self {
            Scene::Ch3 => "ch3",
            Scene::Ch4 => "ch4",
            Scene::Ch5 => "ch5",
            Scene::Ch6 => "ch6",
        }
    }

    /// Its modes.
    pub fn modes(self) -> &'static [&'static str] {
        match self {
            Scene::Ch3 => &["free-vibration", "driven"],
            Scene::Ch4 | Scene::Ch5 => &["swim"],
            Scene::Ch6 => &["turn"],
        }
    }

    /// The parameter keys a study may set, in declaration order.
    pub fn keys(self) -> Vec<String> {
        match self {
            Scene::Ch3 => overrides::keys(&ProlateBell::default()),
            _ => overrides::keys(&self.oblate_base()),
        }
    }

    /// Checks a mode name.
    pub fn check_mode(self, mode: &str) -> Result<(), SceneError> {
        if self.modes().contains(&mode) {
            Ok(())
        } else {
            Err(SceneError::UnknownMode {
                mode: mode.to_string(),
                known: self.modes().iter().map(|s| s.to_string()).collect(),
            })
        }
    }

    /// The full parameter set (defaults with `sets` applied, validated) as JSON: this, not
    /// the overrides, goes into a job's identity, so `f = 1` and `f = 1.0` are one job.
    pub fn resolve(self, sets: &[(String, Value)]) -> Result<Value, SceneError> {
        let params = match self {
            Scene::Ch4 | Scene::Ch5 | Scene::Ch6 => {
                checked(&self.oblate_base(), sets, OblateBell::validate)
            }
            Scene::Ch3 => checked(&ProlateBell::default(), sets, ProlateBell::validate),
        }?;
        self.check_memory(&params)?;
        Ok(params)
    }

    /// A job the machine that will run it cannot hold is a parameter error, before
    /// anything is built: the estimate of its peak memory against this machine's, or
    /// against the nodes' where [`run_jobs_on`] says the jobs run elsewhere.
    fn check_memory(self, params: &Value) -> Result<(), SceneError> {
        let need = self.estimate_memory_mb(params);
        let (have, what) = match MEMORY_BOUND.get() {
            Some(b) => (b.mb, b.what.as_str()),
            None => match crate::platform::proc::memory_total_mb() {
                Some(mb) => (mb, "this machine has"),
                None => return Ok(()),
            },
        };
        if need <= have {
            return Ok(());
        }
        Err(SceneError::Param(OverrideError::Invalid {
            key: "cells_per_length".into(),
            reason: format!(
                "the job would need about {:.1} GiB of memory; {what} {:.1} GiB",
                need / 1024.0,
                have / 1024.0
            ),
        }))
    }

    /// Whether `name` is a metric this scene reports in `mode` (used to check dependent
    /// values before anything runs).
    pub fn has_metric(self, mode: &str, name: &str) -> bool {
        match (self, mode) {
            (Scene::Ch3, "free-vibration") => matches!(
                name,
                "vibration.natural_frequency"
                    | "vibration.period"
                    | "vibration.half_period_frequency"
                    | "vibration.amplitude_ratio"
            ),
            (Scene::Ch4 | Scene::Ch5 | Scene::Ch6, _) => {
                matches!(
                    name,
                    "max_volume_drift"
                        | "turn_rate_deg"
                        | "tilt_rate_deg"
                        | "turn_rate_mean_deg"
                        | "tilt_rate_mean_deg"
                ) || name
                    .strip_prefix("cycle")
                    .and_then(|r| r.split_once('.'))
                    .is_some_and(|(n, _)| n.parse::<u32>().is_ok())
            }
            (Scene::Ch3, "driven") => {
                name.starts_with("window.")
                    || name
                        .strip_prefix("cycle")
                        .and_then(|r| r.split_once('.'))
                        .is_some_and(|(n, _)| n.parse::<u32>().is_ok())
            }
            _ => false,
        }
    }

    /// Checks a job's duration in cycles: the 3D bells run whole cycles (their cycle
    /// figures and adaptive step segments are per cycle).
    pub fn check_cycles(self, cycles: f64) -> Result<(), SceneError> {
        match self {
            Scene::Ch3 => Ok(()),
            _ if cycles.fract() != 0.0 || cycles < 1.0 => Err(SceneError::Invalid(format!(
                "the bell runs whole cycles, not {cycles}"
            ))),
            _ => Ok(()),
        }
    }

    /// Parameters with the time step scaled by `factor` (retries of diverged jobs).
    pub fn scale_dt(self, params: &Value, factor: f64) -> Value {
        let mut p = params.clone();
        if let Some(m) = p.as_object_mut() {
            for key in ["dt_fraction", "dt"] {
                if let Some(v) = m.get(key).and_then(Value::as_f64) {
                    m.insert(key.into(), Value::from(v * factor));
                }
            }
        }
        p
    }

    /// Expected wall seconds of a job on one core of this machine, from its step count and
    /// the measured cost per grid cell and marker (`cargo bench -p solver --bench prolate_bell`, docs/speed.md).
    pub fn estimate_seconds(self, params: &Value, mode: &str, cycles: f64) -> f64 {
        match self {
            Scene::Ch3 => {
                let Some((p, mode, basis)) = ch3_basis(params, mode, cycles) else {
                    return 0.0;
                };
                let Ok(plan) = p.plan_steps(mode, cycles, basis.omega_max, basis.h_min) else {
                    return 0.0;
                };
                // 2.77 ms/step at 192x320 with 319 markers (~4.5e-8 s per cell-step),
                // 0.12 ms/step at 32x40: a fixed ~6e-5 s per step on small grids.
                let convection = fluid_cost_factor(p.convection, PROLATE_CUI_CELL_FACTOR);
                let mut per_step = 6e-5 + 4.5e-8 * basis.cells * convection + 2e-7 * basis.markers;
                if !p.coupling.is_explicit() {
                    // The dense Lagrangian mobility, its block preconditioner and the
                    // Krylov products grow as markers²: 32 ms/step at 319 markers,
                    // averaged over 10 cycles of the reference job. Past that the
                    // mobility (8·(2N)² bytes) leaves the cache and the blocks grow
                    // as √N: measured 0.23–0.35 s/step at 637 markers (L/128) and
                    // 2.5–3.9 s at 1275 (L/256), two jobs sharing two cores.
                    let n = basis.markers;
                    per_step += 2.9e-7 * n * n * (n / 319.0).max(1.0);
                }
                plan.steps as f64 * per_step
            }
            _ => {
                let Ok(p) = serde_json::from_value::<OblateBell>(params.clone()) else {
                    return 0.0;
                };
                let n = p.cells_per_length as f64;
                let cells_grid: f64 = p.domain.iter().map(|l| l * n).product();
                // Measured with two jobs at once (each slows the other through memory
                // bandwidth): the Lagrangian work (placement, spreading, interpolation)
                // costs OBLATE_STRUCTURE_S per step at L/32, the fluid OBLATE_CELL_S per
                // cell.
                // The quadrature points, and with them the Lagrangian work, grow as the
                // point density to the power OBLATE_POINTS_EXPONENT.
                let points = (p.point_density / 2.0).powf(OBLATE_POINTS_EXPONENT);
                // A mirror box holds 1/copies of the cells and of the points; its cosine
                // and sine transforms and the folds at its planes cost more per value.
                let copies = p.symmetry.copies() as f64;
                let (fold, transform) = match p.symmetry {
                    Symmetry::None => (1.0, 1.0),
                    Symmetry::Quarter => (MIRROR_STRUCTURE_FACTOR, MIRROR_CELL_FACTOR[0]),
                    Symmetry::Half => (MIRROR_STRUCTURE_FACTOR, MIRROR_CELL_FACTOR[1]),
                };
                // The quadrature points fill the shell's volume at a spacing ∝ h, so they
                // grow about as n³ (the mesh gains layers through the thickness and the
                // bisection adapts): 172 032, 318 680 and 1 306 932 points at L/24, 32, 48
                // (the ch. 4 bell), against 0.42, 1 and 3.4 × L/32's from n³ (n² gave 0.56
                // and 2.25: L/48 rungs ran at about twice their estimate).
                let convection = fluid_cost_factor(p.convection, OBLATE_CUI_CELL_FACTOR);
                let per_step = (OBLATE_STRUCTURE_S * points * (n / 32.0).powi(3) * fold
                    + OBLATE_CELL_S * cells_grid * transform * convection)
                    / copies
                    + OBLATE_STEP_FLOOR_S;
                // The stable step scales as h: 7.8e-3 at L/16 for every bell we ran.
                let dt = if p.dt > 0.0 {
                    p.dt
                } else {
                    7.8e-3 * (16.0 / n) * p.dt_fraction
                };
                if p.adaptive_dt {
                    let steps = (cycles / p.frequency / (dt * ADAPTIVE_MEAN_STEP)).ceil();
                    let estimates = cycles * solver::scenes::oblate_bell::SEGMENTS_PER_CYCLE as f64;
                    return per_step * (steps + ADAPTIVE_ESTIMATE_STEPS * estimates);
                }
                per_step * (cycles / p.frequency / dt).ceil()
            }
        }
    }

    /// Expected peak resident memory of a job, MiB, from its parameters alone (nothing is
    /// built). Measured peaks: the 2D bell 8.4 MB at 96×160 cells and 12.4 MB at 192×320
    /// (21 MB with the implicit coupling's dense mobility, 319 markers); the 3D bell in a
    /// quarter box 123 MB at L/32 (256 000 cells) and 402 MB at L/48 (864 000), about
    /// 470 bytes per cell with its quadrature points.
    pub fn estimate_memory_mb(self, params: &Value) -> f64 {
        let n = params
            .get("cells_per_length")
            .and_then(Value::as_f64)
            .unwrap_or(0.0);
        let domain: Vec<f64> = params
            .get("domain")
            .and_then(Value::as_array)
            .map(|a| a.iter().filter_map(Value::as_f64).collect())
            .unwrap_or_default();
        let cells: f64 = domain.iter().map(|l| l * n).product();
        const MB: f64 = 1024.0 * 1024.0;
        match self {
            Scene::Ch3 => {
                // Markers grow as the cells per length (319 at L/64); the implicit
                // coupling keeps a dense 2N × 2N mobility and its blocks.
                let markers = 5.0 * n;
                let implicit = params
                    .get("coupling")
                    .and_then(Value::as_str)
                    .is_some_and(|c| c != "explicit");
                let mobility = if implicit {
                    4.0 * 8.0 * (2.0 * markers).powi(2)
                } else {
                    0.0
                };
                8.0 + (80.0 * cells + mobility) / MB
            }
            _ => {
                let copies = serde_json::from_value::<Symmetry>(
                    params.get("symmetry").cloned().unwrap_or(Value::Null),
                )
                .map_or(1.0, |s| s.copies() as f64);
                let points = (params
                    .get("point_density")
                    .and_then(Value::as_f64)
                    .unwrap_or(2.0)
                    / 2.0)
                    .powf(OBLATE_POINTS_EXPONENT);
                30.0 + 470.0 * cells / copies * points.max(1.0) / MB
            }
        }
    }

    /// The base parameter set of an oblate-bell scene.
    fn oblate_base(self) -> OblateBell {
        match self {
            Scene::Ch6 => OblateBell::turning(),
            _ => OblateBell::default(),
        }
    }

    /// Sets up a job (not yet stepped).
    pub fn start(self, params: &Value, mode: &str, cycles: f64) -> Result<SceneRun, SceneError> {
        match self {
            Scene::Ch3 => Ok(SceneRun {
                job: Box::new(ch3_setup(params, mode, cycles)?),
            }),
            _ => {
                self.check_mode(mode)?;
                let p: OblateBell = serde_json::from_value(params.clone())
                    .map_err(|e| SceneError::Invalid(format!("parameters: {e}")))?;
                self.check_cycles(cycles)?;
                let job = OblateJob::new(&p, cycles as u64).map_err(SceneError::Invalid)?;
                Ok(SceneRun { job: Box::new(job) })
            }
        }
    }
}

/// `base` with `sets` applied and validated, as JSON.
fn checked<T: serde::Serialize + serde::de::DeserializeOwned>(
    base: &T,
    sets: &[(String, Value)],
    validate: impl Fn(&T) -> Result<(), (&'static str, String)>,
) -> Result<Value, SceneError> {
    let p: T = overrides::apply(base, sets).map_err(SceneError::Param)?;
    validate(&p).map_err(|(key, reason)| {
        SceneError::Param(OverrideError::Invalid {
            key: key.to_string(),
            reason,
        })
    })?;
    Ok(serde_json::to_value(&p).expect("parameters serialise"))
}

/// What planning needs of a ch. 3 job's structure and grid: its largest coupled frequency
/// (the costly part: a power iteration on the built simulation), grid spacing, cells and
/// markers.
#[derive(Clone, Copy, Debug)]
struct Ch3Basis {
    omega_max: f64,
    h_min: f64,
    cells: f64,
    markers: f64,
}

/// The bases of the ch. 3 structures planned so far, by their parameters without the
/// step-only ones: a study of 10⁵ jobs sweeping drive, force or step builds one
/// simulation per structure, not one per job.
static CH3_BASES: std::sync::LazyLock<std::sync::Mutex<HashMap<String, Ch3Basis>>> =
    std::sync::LazyLock::new(Default::default);

/// The fluid step's cost per cell under `convection` over the centred scheme's, given
/// the scene's measured factor for CUI.
fn fluid_cost_factor(convection: solver::fluid::Advection, cui: f64) -> f64 {
    if convection.is_centred() {
        1.0
    } else {
        cui
    }
}

fn ch3_basis(params: &Value, mode: &str, cycles: f64) -> Option<(ProlateBell, Mode, Ch3Basis)> {
    let p: ProlateBell = serde_json::from_value(params.clone()).ok()?;
    let parsed: Mode = mode.parse().ok()?;
    let mut structure = params.clone();
    if let Some(m) = structure.as_object_mut() {
        for k in STEP_ONLY_KEYS {
            m.remove(*k);
        }
    }
    let key = format!("{mode} {structure}");
    let cached = CH3_BASES.lock().ok()?.get(&key).copied();
    let basis = match cached {
        Some(b) => b,
        None => {
            let run = ch3_setup(params, mode, cycles).ok()?;
            let d = run.derived();
            let b = Ch3Basis {
                omega_max: d.dt_estimate.omega_max,
                h_min: d.h,
                cells: (d.grid[0] * d.grid[1]) as f64,
                markers: d.markers as f64,
            };
            CH3_BASES.lock().ok()?.insert(key, b);
            b
        }
    };
    Some((p, parsed, basis))
}

fn ch3_setup(params: &Value, mode: &str, cycles: f64) -> Result<BellRun, SceneError> {
    let p: ProlateBell = serde_json::from_value(params.clone())
        .map_err(|e| SceneError::Invalid(format!("parameters: {e}")))?;
    let mode: Mode = mode.parse().map_err(SceneError::Invalid)?;
    BellRun::new(&p, mode, cycles).map_err(SceneError::Invalid)
}

impl SceneRun {
    /// The job, for the run loop ([`solver::scenes::driver::drive`]).
    pub fn job(&self) -> &dyn SceneJob {
        self.job.as_ref()
    }

    /// The job, to advance.
    pub fn job_mut(&mut self) -> &mut dyn SceneJob {
        self.job.as_mut()
    }

    /// The field snapshot now (vorticity with the structure's outline).
    pub fn field_slice(&self) -> solver::observe::vorticity::FieldSlice {
        self.job.field_slice()
    }

    /// Steps taken and in all.
    pub fn steps(&self) -> (u64, u64) {
        self.job.steps()
    }

    /// Writes a checkpoint (atomically: temporary file and rename).
    pub fn save(&self, path: &Path) -> Result<(), String> {
        self.job.save_checkpoint(path)
    }

    /// Continues from a checkpoint of the same configuration.
    pub fn resume(&mut self, path: &Path) -> Result<(), String> {
        self.job.resume(path)
    }

    /// The time series so far, as CSV text.
    pub fn series_csv(&self) -> String {
        series_text(self.job.series_columns(), &self.job.series_rows())
    }

    /// The result of the finished run.
    pub fn result(&self) -> JobResult {
        let r = self.job.job_report();
        JobResult::new(
            outcome_of(r.diverged.as_ref()),
            r.metrics,
            r.cost,
            r.report,
            r.columns,
        )
    }
}

impl JobResult {
    /// A result from its outcome (`outcome_of`), metrics, cost, report and series columns.
    fn new(
        (outcome, reason, diverged_at): (String, Option<String>, Option<f64>),
        metrics: Vec<(String, f64)>,
        cost: Vec<(String, f64)>,
        report: Value,
        columns: &[&str],
    ) -> JobResult {
        JobResult {
            outcome,
            reason,
            diverged_at,
            metrics,
            cost,
            report,
            series_columns: columns.iter().map(|s| s.to_string()).collect(),
        }
    }
}

/// Outcome, reason and time of divergence of a run that stopped at `diverged`, if any.
fn outcome_of(diverged: Option<&Diverged>) -> (String, Option<String>, Option<f64>) {
    match diverged {
        None => ("succeeded".to_string(), None, None),
        Some(d) => (
            "diverged".to_string(),
            // The time goes into the recorded reason: a stability map reads where it failed.
            Some(format!("{} at t = {:.4}", d.reason, d.time)),
            Some(d.time),
        ),
    }
}

/// CSV text of a time series: a header of `columns`, then one line per row.
pub fn series_text<R: AsRef<[f64]>>(columns: &[&str], rows: &[R]) -> String {
    let mut w = csv::Writer::from_writer(Vec::new());
    let cell = |v: &f64| format!("{v:e}");
    let written = w.write_record(columns).and_then(|()| {
        rows.iter()
            .try_for_each(|row| w.write_record(row.as_ref().iter().map(cell)))
    });
    written.expect("CSV into memory");
    String::from_utf8(w.into_inner().expect("CSV into memory")).expect("CSV of numbers is UTF-8")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_ch3_structure_planned_once_gives_every_job_the_steps_building_it_would() {
        let base = [("cells_per_length", "16"), ("domain", "[2, 2.5]")];
        let variants: [&[(&str, &str)]; 5] = [
            &[("f", "1.0")],
            &[("f", "1.5"), ("force_scale", "0.5")],
            &[
                ("f", "0.6"),
                ("dt_fraction", "0.5"),
                ("drive_fraction", "0.3"),
            ],
            &[("coupling", "\"implicit\""), ("dt_fraction", "0.5")],
            &[
                ("dt", "1e-3"),
                ("f_mag_bar", "0.08"),
                ("samples_per_cycle", "20"),
            ],
        ];
        for v in variants {
            let sets: Vec<(String, Value)> = base
                .iter()
                .chain(v.iter())
                .map(|(k, x)| (k.to_string(), serde_json::from_str(x).unwrap()))
                .collect();
            let params = Scene::Ch3.resolve(&sets).unwrap();
            let (p, mode, basis) = ch3_basis(&params, "driven", 2.0).unwrap();
            let plan = p
                .plan_steps(mode, 2.0, basis.omega_max, basis.h_min)
                .unwrap();
            let built = ch3_setup(&params, "driven", 2.0).unwrap();
            assert_eq!(plan.steps, built.derived().steps, "{v:?}");
            assert_eq!(plan.dt, built.derived().dt, "{v:?}");
        }
    }

    #[test]
    fn series_are_plain_csv_in_shortest_exponent_form() {
        let text = series_text(&["t", "x"], &[[0.0, 2.5], [1e-3, -4.0]]);
        assert_eq!(text, "t,x\n0e0,2.5e0\n1e-3,-4e0\n");
    }

    #[test]
    fn the_upwinded_convection_is_planned_at_its_measured_cost() {
        // ch. 5 at Re = 1000, quarter box, L/32: CUI took 2.10x the centred job's CPU.
        let set = |cui: bool| {
            let mut kv: Vec<(String, Value)> = vec![
                ("cells_per_length".into(), Value::from(32)),
                ("adaptive_dt".into(), Value::from(true)),
                ("dt_fraction".into(), Value::from(0.8)),
                ("domain".into(), serde_json::json!([2.5, 2.5, 5.0])),
                ("center".into(), serde_json::json!([1.25, 1.25, 1.0])),
                ("symmetry".into(), Value::from("quarter")),
                ("re".into(), Value::from(1000)),
            ];
            if cui {
                kv.push(("convection".into(), Value::from("cui")));
            }
            Scene::Ch4.estimate_seconds(&Scene::Ch4.resolve(&kv).unwrap(), "swim", 8.0)
        };
        let ratio = set(true) / set(false);
        assert!((1.9..2.3).contains(&ratio), "CUI over centred {ratio}");
        let ch3 = |cui: &str| {
            let kv = [
                ("cells_per_length".into(), Value::from(16)),
                ("convection".into(), Value::from(cui)),
            ];
            Scene::Ch3.estimate_seconds(&Scene::Ch3.resolve(&kv).unwrap(), "driven", 2.0)
        };
        assert!(ch3("cui") > 1.5 * ch3("centred"));
    }

    #[test]
    fn integer_and_float_spellings_resolve_to_one_parameter_set() {
        let a = Scene::Ch3
            .resolve(&[
                ("f".into(), Value::from(1)),
                ("cells_per_length".into(), Value::from(16)),
            ])
            .unwrap();
        let b = Scene::Ch3
            .resolve(&[
                ("f".into(), Value::from(1.0)),
                ("cells_per_length".into(), Value::from(16)),
            ])
            .unwrap();
        assert_eq!(a, b);
    }

    #[test]
    fn unknown_keys_and_bad_values_are_rejected() {
        assert!(matches!(
            Scene::Ch3.resolve(&[("nope".into(), Value::from(1))]),
            Err(SceneError::Param(OverrideError::UnknownKey { .. }))
        ));
        assert!(Scene::Ch3
            .resolve(&[("mu_scale".into(), Value::from(-1.0))])
            .is_err());
        assert!(Scene::by_name("ch9").is_err());
        assert!(Scene::Ch3.check_mode("swim").is_err());
    }

    #[test]
    fn metric_names_are_checked_per_mode() {
        assert!(Scene::Ch3.has_metric("free-vibration", "vibration.natural_frequency"));
        assert!(!Scene::Ch3.has_metric("driven", "vibration.natural_frequency"));
        assert!(Scene::Ch3.has_metric("driven", "cycle10.mean_speed"));
        assert!(!Scene::Ch3.has_metric("driven", "cyclex.mean_speed"));
    }
}
