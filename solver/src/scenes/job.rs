//! One job of a scene as a batch runner drives it ([`SceneJob`]): advance in pieces, look
//! at a stop flag between them, checkpoint and resume, take field snapshots, and report
//! its outcome, metrics and cost. Both bells implement it, each in its own folder
//! (`prolate_bell/job.rs`, `oblate_bell/job.rs`), so a runner holds one trait
//! object and needs no table of scenes.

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
