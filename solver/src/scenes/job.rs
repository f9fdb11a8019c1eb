//! One job of a scene as a batch runner drives it ([`SceneJob`]): advance in pieces, look
//! at a stop flag between them, checkpoint and resume, take field snapshots, and report
//! its outcome, metrics and cost. Both bells implement it, so a runner holds one trait
//! object and needs no table of scenes.

use super::oblate_bell::{OblateJob, SAMPLE_COLUMNS};
use super::prolate_bell::{BellRun, RunOutcome, SERIES_COLUMNS};
use crate::guard::Diverged;
use crate::observe::vorticity::FieldSlice;
use serde_json::{Map, Value};
use std::path::Path;

/// What a finished (or stopped) job reports.
#[derive(Clone, Debug)]
pub struct JobReport {
    /// Why it stopped early, if it diverged.
    pub diverged: Option<Diverged>,
    /// Its physics, flattened to `name = value` (`cycleN.field`, `window.cot`, …).
    pub metrics: Vec<(String, f64)>,
    /// What it cost (steps, wall seconds, ms per step).
    pub cost: Vec<(String, f64)>,
    /// The scene's whole report, as JSON.
    pub report: Value,
    /// The columns of its time series.
    pub columns: &'static [&'static str],
}

/// A job of a scene, driven in pieces by a runner.
pub trait SceneJob: Send {
    /// Advances by about `steps` steps; true once the run is over (done or diverged).
    fn advance(&mut self, steps: u64) -> bool;
    /// Steps taken and in all.
    fn steps(&self) -> (u64, u64);
    /// Steps per driving cycle.
    fn steps_per_cycle(&self) -> u64;
    /// Looks at the stop flag per cycle.
    fn checks_per_cycle(&self) -> u64;
    /// Field snapshots per cycle.
    fn snapshots_per_cycle(&self) -> u64;
    /// The field snapshot now (vorticity with the structure's outline).
    fn field_slice(&self) -> FieldSlice;
    /// Writes a checkpoint (atomically).
    fn save_checkpoint(&self, path: &Path) -> Result<(), String>;
    /// Continues from a checkpoint of the same configuration.
    fn resume(&mut self, path: &Path) -> Result<(), String>;
    /// The columns of the time series.
    fn series_columns(&self) -> &'static [&'static str];
    /// The time series so far, one row per sample, in the order of the columns.
    fn series_rows(&self) -> Vec<Vec<f64>>;
    /// The outcome, metrics and cost so far.
    fn job_report(&self) -> JobReport;
    /// Simulated time now.
    fn time(&self) -> f64;
    /// One line on the job's discretisation (grid, structure, step), for a log.
    fn describe(&self) -> String;

    /// Steps between looks at a stop request.
    fn check_interval(&self) -> u64 {
        (self.steps_per_cycle() / self.checks_per_cycle()).max(1)
    }
    /// Steps between field snapshots.
    fn snapshot_interval(&self) -> u64 {
        (self.steps_per_cycle() / self.snapshots_per_cycle()).max(1)
    }
}

impl SceneJob for BellRun {
    fn advance(&mut self, steps: u64) -> bool {
        BellRun::advance(self, steps)
    }
    fn steps(&self) -> (u64, u64) {
        (self.sim.steps(), self.derived().steps)
    }
    fn steps_per_cycle(&self) -> u64 {
        self.derived().steps_per_cycle
    }
    /// A tenth of a cycle is well under a second in 2D.
    fn checks_per_cycle(&self) -> u64 {
        10
    }
    /// A quarter cycle (245 kB a snapshot at L/64).
    fn snapshots_per_cycle(&self) -> u64 {
        4
    }
    fn field_slice(&self) -> FieldSlice {
        BellRun::field_slice(self)
    }
    fn save_checkpoint(&self, path: &Path) -> Result<(), String> {
        BellRun::save_checkpoint(self, path).map_err(|e| e.to_string())
    }
    fn resume(&mut self, path: &Path) -> Result<(), String> {
        BellRun::resume(self, path).map_err(|e| e.to_string())
    }
    fn series_columns(&self) -> &'static [&'static str] {
        &SERIES_COLUMNS
    }
    fn series_rows(&self) -> Vec<Vec<f64>> {
        self.probe.series.iter().map(|r| r.to_vec()).collect()
    }
    fn job_report(&self) -> JobReport {
        let report = self.report();
        let value = serde_json::to_value(&report).expect("report serialises");
        let mut metrics = Vec::new();
        if let Some(v) = value.get("vibration") {
            flatten("vibration", v, &mut metrics);
        }
        flatten_cycles(&value, &mut metrics);
        if let Some(v) = value.get("window") {
            flatten("window", v, &mut metrics);
            // The cycles the window averages, so that an export can say which.
            if let Some(w) = &report.window {
                metrics.push(("window.first_cycle".into(), w.cycles[0] as f64));
                metrics.push(("window.last_cycle".into(), w.cycles[1] as f64));
            }
        }
        if let Some(v) = value.get("conservation") {
            flatten("conservation", v, &mut metrics);
        }
        metrics.push(("time".into(), report.time));
        metrics.push(("dt".into(), report.derived.dt));
        let cost = vec![
            ("steps".to_string(), report.steps_taken as f64),
            ("wall_seconds".to_string(), report.wall_seconds),
            ("ms_per_step".to_string(), report.ms_per_step),
        ];
        let diverged = match &report.outcome {
            RunOutcome::Completed => None,
            RunOutcome::Diverged(d) => Some(d.clone()),
        };
        JobReport {
            diverged,
            metrics,
            cost,
            report: value,
            columns: self.series_columns(),
        }
    }
    fn time(&self) -> f64 {
        self.sim.time()
    }
    fn describe(&self) -> String {
        let d = self.derived();
        format!(
            "grid {}x{}, {} markers, dt {:.3e} (estimate {:.3e}), {} steps",
            d.grid[0], d.grid[1], d.markers, d.dt, d.dt_estimate.structural, d.steps
        )
    }
}

impl SceneJob for OblateJob {
    fn advance(&mut self, steps: u64) -> bool {
        OblateJob::advance(self, steps)
    }
    fn steps(&self) -> (u64, u64) {
        (self.run.sim.steps(), self.total_steps())
    }
    fn steps_per_cycle(&self) -> u64 {
        self.run.steps_per_cycle()
    }
    /// A hundredth of a cycle: a 3D step costs 0.2–0.7 s, and a tenth of a cycle (about
    /// 100 steps) kept a Ctrl-C waiting for up to a minute under load.
    fn checks_per_cycle(&self) -> u64 {
        100
    }
    /// An eighth of a cycle (the xz-slice is small; seed Fig. 4.2 draws eight per cycle).
    fn snapshots_per_cycle(&self) -> u64 {
        8
    }
    fn field_slice(&self) -> FieldSlice {
        self.run.field_slice()
    }
    fn save_checkpoint(&self, path: &Path) -> Result<(), String> {
        OblateJob::save_checkpoint(self, path).map_err(|e| e.to_string())
    }
    fn resume(&mut self, path: &Path) -> Result<(), String> {
        OblateJob::resume(self, path).map_err(|e| e.to_string())
    }
    fn series_columns(&self) -> &'static [&'static str] {
        &SAMPLE_COLUMNS
    }
    fn series_rows(&self) -> Vec<Vec<f64>> {
        self.series().iter().map(|s| s.row().to_vec()).collect()
    }
    fn job_report(&self) -> JobReport {
        let mut report = self.report();
        report.series.clear();
        let value = serde_json::to_value(&report).expect("report serialises");
        let mut metrics = Vec::new();
        flatten_cycles(&value, &mut metrics);
        metrics.push(("max_volume_drift".into(), report.max_volume_drift));
        for (k, v) in [
            ("turn_rate_deg", report.turn_rate_deg),
            ("tilt_rate_deg", report.tilt_rate_deg),
            ("turn_rate_mean_deg", report.turn_rate_mean_deg),
            ("tilt_rate_mean_deg", report.tilt_rate_mean_deg),
        ] {
            if let Some(v) = v {
                metrics.push((k.into(), v));
            }
        }
        metrics.push(("dt".into(), report.dt));
        if let Some([lo, hi]) = report.dt_range {
            metrics.push(("dt_min".into(), lo));
            metrics.push(("dt_max".into(), hi));
        }
        let steps = self.run.sim.steps() as f64;
        let cost = vec![
            ("steps".to_string(), steps),
            ("wall_seconds".to_string(), report.wall_seconds),
            (
                "ms_per_step".to_string(),
                1e3 * report.wall_seconds / steps.max(1.0),
            ),
        ];
        JobReport {
            diverged: report.diverged.clone(),
            metrics,
            cost,
            report: value,
            columns: self.series_columns(),
        }
    }
    fn time(&self) -> f64 {
        self.run.sim.time()
    }
    fn describe(&self) -> String {
        let run = &self.run;
        format!(
            "grid {:?}, {} cells, dt {:.3e} (estimate {:.3e}), {} steps per cycle{}",
            run.sim.grid().n(),
            run.sim.structure().mesh.cell_count(),
            run.sim.params().dt,
            run.estimate.limit(),
            run.steps_per_cycle(),
            if run.params.adaptive_dt {
                " at the start; re-estimated every 1/20 cycle"
            } else {
                ""
            }
        )
    }
}

/// Appends each entry of the report's `cycles` as `cycleN.key`, without the cycle number
/// itself.
pub fn flatten_cycles(report: &Value, out: &mut Vec<(String, f64)>) {
    if let Some(Value::Array(cycles)) = report.get("cycles") {
        for c in cycles {
            let n = c.get("cycle").and_then(Value::as_u64).unwrap_or(0);
            flatten(&format!("cycle{n}"), c, out);
        }
    }
    out.retain(|(k, _)| !k.ends_with(".cycle"));
}

/// Appends the finite numeric leaves of `v` as `prefix.key` (arrays and strings skipped:
/// metrics are scalars).
pub fn flatten(prefix: &str, v: &Value, out: &mut Vec<(String, f64)>) {
    match v {
        Value::Number(n) => {
            if let Some(x) = n.as_f64().filter(|x| x.is_finite()) {
                out.push((prefix.to_string(), x));
            }
        }
        Value::Object(m) => flatten_map(prefix, m, out),
        _ => {}
    }
}

fn flatten_map(prefix: &str, m: &Map<String, Value>, out: &mut Vec<(String, f64)>) {
    for (k, v) in m {
        flatten(&format!("{prefix}.{k}"), v, out);
    }
}
