//! The job adapter: the ch. 3 bell as a [`SceneJob`] the run loop drives, with the
//! figures a study records from its report.

use super::probe::SERIES_COLUMNS;
use super::run::{BellRun, RunOutcome};
use crate::observe::vorticity::FieldSlice;
use crate::scenes::job::{flatten, flatten_cycles, JobReport, SceneJob};
use std::path::Path;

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
