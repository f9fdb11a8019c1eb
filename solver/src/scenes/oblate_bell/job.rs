//! A bell job of a fixed number of cycles that advances in pieces ([`OblateJob`]): it
//! closes the cycles, re-chooses an adaptive run's step per segment, and checkpoints and
//! resumes bit for bit. A runner drives it through [`crate::scenes::job::SceneJob`],
//! implemented here: the job adapter, with the figures a study records from its report.

use super::params::OblateBell;
use super::report::{cycle_mean_rate, BellCycle, OblateReport};
use super::run::OblateBellRun;
use super::sample::BellSample;
use super::sample::SAMPLE_COLUMNS;
use crate::guard::Diverged;
use crate::observe::vorticity::FieldSlice;
use crate::scenes::job::{flatten_cycles, JobReport, SceneJob};
use crate::scenes::{metrics, Frame};
use serde::{Deserialize, Serialize};
use std::path::Path;

/// Pieces of a cycle of an adaptive run: each has its own step, and ends at a sample.
pub const SEGMENTS_PER_CYCLE: u64 = 20;

/// A re-estimate inside a segment shortens the step only below this fraction of it.
const MID_SEGMENT_SHRINK: f64 = 0.99;

/// Progress of a bell job between steps: everything its report needs, so that a
/// checkpoint carries it and a resumed job reports bit for bit what an uninterrupted one
/// does.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
struct Progress {
    series: Vec<BellSample>,
    done: Vec<BellCycle>,
    cycle_start: BellSample,
    min_radius: f64,
    /// Largest margin radius of the open cycle.
    max_radius: f64,
    /// Work of the open cycle so far.
    work: f64,
    /// `[t, margin radius, apex z]` after the last step.
    last: [f64; 3],
    diverged: Option<Diverged>,
    wall_seconds: f64,
    /// Segments completed (adaptive runs).
    #[serde(default)]
    segment: u64,
    /// Steps left in the open segment (adaptive runs).
    #[serde(default)]
    segment_steps_left: u64,
    /// Smallest and largest step taken so far.
    #[serde(default)]
    dt_range: Option<[f64; 2]>,
    /// The power iteration's vector, in a checkpoint only (adaptive runs).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    power: Vec<[f64; 3]>,
    /// Node positions the quadrature rule in use was built at, in a checkpoint only.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    rule: Vec<[f64; 3]>,
    /// Margin radius at the last estimate (adaptive runs).
    #[serde(default)]
    estimate_radius: f64,
    /// Estimates made so far (adaptive runs).
    #[serde(default)]
    estimates: u64,
    /// Downward momentum and energy the fringe took in the open cycle so far.
    #[serde(default)]
    fringe: [f64; 2],
}

impl Progress {
    fn start(run: &OblateBellRun) -> Self {
        let first = run.sample();
        Progress {
            series: vec![first],
            done: Vec::new(),
            cycle_start: first,
            min_radius: first.margin_radius,
            max_radius: first.margin_radius,
            work: 0.0,
            last: run.stroke_state(),
            diverged: None,
            wall_seconds: 0.0,
            segment: 0,
            segment_steps_left: 0,
            dt_range: None,
            power: Vec::new(),
            rule: Vec::new(),
            estimate_radius: first.margin_radius,
            estimates: 0,
            fringe: [0.0; 2],
        }
    }
}

/// A bell job of a fixed number of cycles that advances in pieces.
pub struct OblateJob {
    /// The run.
    pub run: OblateBellRun,
    cycles: u64,
    progress: Progress,
}

impl OblateJob {
    /// A job of `cycles` cycles.
    pub fn new(params: &OblateBell, cycles: u64) -> Result<Self, String> {
        if cycles == 0 {
            return Err("cycles must be at least 1".into());
        }
        let run = OblateBellRun::new(params)?;
        let progress = Progress::start(&run);
        Ok(OblateJob {
            run,
            cycles,
            progress,
        })
    }

    /// Steps of the whole job (projected from the steps so far for an adaptive run).
    pub fn total_steps(&self) -> u64 {
        let fixed = self.cycles * self.run.steps_per_cycle();
        if !self.adaptive() || self.progress.segment == 0 {
            return fixed;
        }
        let segments = self.cycles * SEGMENTS_PER_CYCLE;
        let per_segment = self.run.sim.steps() as f64 / self.progress.segment as f64;
        (per_segment * segments as f64).round() as u64
    }

    fn adaptive(&self) -> bool {
        self.run.power.is_some()
    }

    /// Whether nothing is left to do.
    pub fn done(&self) -> bool {
        self.progress.diverged.is_some()
            || if self.adaptive() {
                self.progress.segment >= self.cycles * SEGMENTS_PER_CYCLE
            } else {
                self.run.sim.steps() >= self.total_steps()
            }
    }

    /// Advances by at most `max_steps`; returns whether the job is done.
    pub fn advance(&mut self, max_steps: u64) -> bool {
        let start = std::time::Instant::now();
        let spc = self.run.steps_per_cycle();
        let every = (spc / 20).max(1);
        let adaptive = self.adaptive();
        let reestimate =
            self.run.params.reestimate_radius / self.run.params.cells_per_length as f64;
        let mut left = max_steps;
        while left > 0 && !self.done() {
            if adaptive && self.progress.segment_steps_left == 0 {
                if let Err(e) = self.estimate_step(false) {
                    self.progress.diverged = Some(e);
                    self.close_cycle();
                    break;
                }
            }
            if let Err(e) = self.run.sim.step() {
                self.progress.diverged = Some(e);
                self.close_cycle();
                break;
            }
            left -= 1;
            let dt = self.run.sim.params().dt;
            let now = self.run.stroke_state();
            let taken = self.run.fringe_taken();
            let p = &mut self.progress;
            p.fringe[0] += taken[0];
            p.fringe[1] += taken[1];
            p.work += (now[1] - p.last[1]).abs() * self.run.margin_tension(now[0]);
            p.min_radius = p.min_radius.min(now[1]);
            p.max_radius = p.max_radius.max(now[1]);
            p.last = now;
            p.dt_range = Some(match p.dt_range {
                Some([lo, hi]) => [lo.min(dt), hi.max(dt)],
                None => [dt, dt],
            });
            if adaptive {
                // Segments end at exact times, so samples and cycles are closed by time.
                p.segment_steps_left -= 1;
                let moved = (now[1] - p.estimate_radius).abs();
                if reestimate > 0.0 && p.segment_steps_left > 0 && moved > reestimate {
                    if let Err(e) = self.estimate_step(true) {
                        self.progress.diverged = Some(e);
                        self.close_cycle();
                        break;
                    }
                }
                let p = &mut self.progress;
                if p.segment_steps_left == 0 {
                    p.segment += 1;
                    let closes_cycle = p.segment.is_multiple_of(SEGMENTS_PER_CYCLE);
                    self.progress.series.push(self.run.sample());
                    if closes_cycle {
                        self.close_cycle();
                    }
                }
                continue;
            }
            let n = self.run.sim.steps();
            if n.is_multiple_of(every) {
                self.progress.series.push(self.run.sample());
            }
            if n.is_multiple_of(spc) {
                self.close_cycle();
            }
        }
        self.progress.wall_seconds += start.elapsed().as_secs_f64();
        self.done()
    }

    /// A new step for the rest of the open segment, which still ends on time. At a
    /// segment's start it is taken as estimated; `within` a segment it is taken only if
    /// it shrinks the step (it grows at segment starts).
    fn estimate_step(&mut self, within: bool) -> Result<(), Diverged> {
        let t_end = (self.progress.segment + 1) as f64
            / (SEGMENTS_PER_CYCLE as f64 * self.run.params.frequency);
        let (dt, n) = self.run.adaptive_step(t_end)?;
        // Re-splitting the rest of a segment for a change in the last bits (or 1 %) is
        // not worth a different trajectory.
        if !within || dt < MID_SEGMENT_SHRINK * self.run.sim.params().dt {
            self.run.sim.set_dt(dt);
            self.progress.segment_steps_left = n;
        }
        self.progress.estimate_radius = self.progress.last[1];
        self.progress.estimates += 1;
        Ok(())
    }

    fn close_cycle(&mut self) {
        let p = &mut self.progress;
        let last = self.run.sample();
        let first = p.cycle_start;
        let min = p.min_radius.min(last.margin_radius);
        let f = self.run.params.frequency;
        let advance = last.apex_z - first.apex_z;
        let mean_speed = advance * f;
        let radial_excursion = p.max_radius.max(last.margin_radius) - min;
        p.done.push(BellCycle {
            cycle: p.done.len() as u64 + 1,
            radius: [first.margin_radius, min, last.margin_radius],
            contraction: 1.0 - min / first.margin_radius,
            apex: [first.apex_z, last.apex_z],
            mean_speed,
            tilt_change_deg: last.tilt_deg - first.tilt_deg,
            offset_change_deg: last.offset_deg - first.offset_deg,
            tilt_end_deg: last.tilt_deg,
            offset_end_deg: last.offset_deg,
            radial_excursion,
            work: p.work,
            cot: metrics::cost_of_transport(p.work, advance.abs()),
            strouhal: metrics::strouhal(f, radial_excursion, mean_speed),
            fringe_momentum: self.run.params.fringe.as_ref().map(|_| p.fringe[0]),
            fringe_energy: self.run.params.fringe.as_ref().map(|_| p.fringe[1]),
        });
        p.fringe = [0.0; 2];
        p.cycle_start = last;
        p.min_radius = last.margin_radius;
        p.max_radius = last.margin_radius;
        p.work = 0.0;
    }

    /// The samples so far (20 per cycle).
    pub fn series(&self) -> &[BellSample] {
        &self.progress.series
    }

    /// The report so far.
    pub fn report(&self) -> OblateReport {
        let run = &self.run;
        let p = &self.progress;
        let max_volume_drift = p
            .series
            .iter()
            .map(|s| (s.volume_ratio - 1.0).abs())
            .fold(0.0, f64::max);
        let g = run.sim.grid().n();
        let rate = |f: fn(&BellCycle) -> f64| {
            let (first, last) = (p.done.first()?, p.done.last()?);
            (p.done.len() >= 2).then(|| (f(last) - f(first)) / (p.done.len() - 1) as f64)
        };
        let mean_rate = |value: fn(&BellSample) -> f64| {
            let samples: Vec<(f64, f64)> = p.series.iter().map(|s| (s.t, value(s))).collect();
            cycle_mean_rate(&samples, p.done.len(), run.params.frequency)
        };
        OblateReport {
            params: run.params.clone(),
            grid: [g[0], g[1], g[2]],
            cells: run.sim.structure().mesh.cell_count(),
            nodes: run.sim.structure().mesh.node_count(),
            quadrature_points: run.sim.structure().quadrature_points(),
            dt: run.sim.params().dt,
            dt_range: p.dt_range,
            steps: run.sim.steps(),
            estimates: p.estimates,
            dt_estimate: run.estimate,
            steps_per_cycle: run.steps_per_cycle(),
            diverged: p.diverged.clone(),
            cycles: p.done.clone(),
            max_volume_drift,
            turn_rate_deg: rate(|c| c.offset_end_deg),
            tilt_rate_deg: rate(|c| c.tilt_end_deg),
            turn_rate_mean_deg: mean_rate(|s| s.offset_deg),
            tilt_rate_mean_deg: mean_rate(|s| s.tilt_deg),
            series: p.series.clone(),
            wall_seconds: p.wall_seconds,
            box_shift: (run.params.frame == Frame::Follow).then(|| run.sim.shift()),
        }
    }

    /// Identity of the configuration a checkpoint belongs to.
    pub fn config_id(&self) -> String {
        use sha2::{Digest, Sha256};
        let spec = serde_json::json!({"scene": "oblate_bell", "params": self.run.params, "cycles": self.cycles,
            "dt": self.run.dt0});
        Sha256::digest(spec.to_string().as_bytes())
            .iter()
            .map(|b| format!("{b:02x}"))
            .collect()
    }

    /// Writes a checkpoint (simulation and measurements) atomically.
    pub fn save_checkpoint(
        &self,
        path: &std::path::Path,
    ) -> Result<(), crate::checkpoint::CheckpointError> {
        let mut progress = self.progress.clone();
        if let Some(power) = &self.run.power {
            progress.power = power.vector().to_vec();
        }
        progress.rule = self.run.sim.structure().rule_positions().to_vec();
        let extra = serde_json::to_string(&progress).expect("progress serialises");
        crate::checkpoint::save_with_extra(&self.run.sim, path, &self.config_id(), &extra)
    }

    /// Continues from a checkpoint of this same job.
    pub fn resume(
        &mut self,
        path: &std::path::Path,
    ) -> Result<(), crate::checkpoint::CheckpointError> {
        let id = self.config_id();
        let extra = crate::checkpoint::load_with_extra(&mut self.run.sim, path, &id)?;
        let mut progress: Progress = serde_json::from_str(&extra).map_err(|e| {
            crate::checkpoint::CheckpointError::Corrupt(format!("measurements: {e}"))
        })?;
        if let Some(power) = self.run.power.as_mut() {
            if progress.power.len() != self.run.sim.positions().len() {
                return Err(crate::checkpoint::CheckpointError::Corrupt(
                    "adaptive run without its power-iteration vector".into(),
                ));
            }
            power.set_vector(&progress.power);
        }
        progress.power = Vec::new();
        let rule = std::mem::take(&mut progress.rule);
        if !rule.is_empty() {
            if rule.len() != self.run.sim.positions().len() {
                return Err(crate::checkpoint::CheckpointError::Corrupt(
                    "quadrature rule of another mesh".into(),
                ));
            }
            let grid = self.run.sim.grid().clone();
            self.run.sim.structure_mut().restore_rule(&grid, &rule);
            self.run.sim.refresh_node_velocity();
        }
        self.progress = progress;
        Ok(())
    }
}

impl OblateBellRun {
    /// Runs `cycles` cycles (stopping early at a divergence) and reports.
    pub fn run_cycles(self, cycles: u64) -> OblateReport {
        let mut job = OblateJob {
            cycles,
            progress: Progress::start(&self),
            run: self,
        };
        while !job.advance(u64::MAX) {}
        job.report()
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

#[cfg(test)]
mod tests {
    use super::super::run::{MAX_STEP_GROWTH, WARM_ITERATIONS};
    use super::*;
    use crate::integrator::{PowerIteration, POWER_ITERATIONS};

    fn coarse_adaptive() -> OblateBell {
        OblateBell {
            cells_per_length: 8,
            domain: [2.0, 2.0, 2.5],
            center: [1.0, 1.0, 1.0],
            adaptive_dt: true,
            dt_fraction: 0.8,
            ..Default::default()
        }
    }

    #[test]
    fn adaptive_estimate_tracks_a_cold_one() {
        // Through a contraction, the warm re-estimate of a segment (four iterations from
        // the last vector) agrees with sixty iterations from a random start.
        let mut job = OblateJob::new(&coarse_adaptive(), 1).unwrap();
        for _ in 0..4 {
            let target = job.progress.segment + 3;
            while job.progress.segment < target {
                job.advance(1);
            }
            let t = job.run.sim.time();
            let mut warm = job.run.power.clone().unwrap();
            let w = warm.omega_max(&mut job.run.sim, t, WARM_ITERATIONS);
            let mut cold = PowerIteration::new(&job.run.sim);
            let c = cold.omega_max(&mut job.run.sim, t, POWER_ITERATIONS);
            // The top frequencies lie close together, so neither iteration has fully
            // separated them; the warm one may sit a little either side.
            eprintln!("t = {t:.3}: warm/cold − 1 = {:+.4}", w / c - 1.0);
            assert!((w / c - 1.0).abs() < 0.02, "t = {t}: warm {w}, cold {c}");
        }
    }

    #[test]
    fn adaptive_steps_end_segments_on_time_and_follow_the_estimate() {
        let p = coarse_adaptive();
        let mut job = OblateJob::new(&p, 1).unwrap();
        while !job.advance(u64::MAX) {}
        let r = job.report();
        assert!(r.diverged.is_none(), "{:?}", r.diverged);
        assert_eq!(r.cycles.len(), 1);
        // One sample per twentieth of the cycle, each at its exact time.
        assert_eq!(r.series.len(), SEGMENTS_PER_CYCLE as usize + 1);
        for (k, s) in r.series.iter().enumerate() {
            let t = k as f64 / (SEGMENTS_PER_CYCLE as f64 * p.frequency);
            assert!((s.t - t).abs() < 1e-9, "sample {k} at {}", s.t);
        }
        // The step moved with the bell's stiffness, within the growth limit's reach.
        let [lo, hi] = r.dt_range.unwrap();
        assert!(hi > 1.1 * lo, "steps {lo}..{hi}");
        assert!(hi <= MAX_STEP_GROWTH.powi(20) * r.dt_estimate.limit());
    }

    #[test]
    fn re_estimates_within_segments_only_ever_shorten_the_step() {
        let run = |reestimate_radius: f64| {
            let p = OblateBell {
                reestimate_radius,
                ..coarse_adaptive()
            };
            let mut job = OblateJob::new(&p, 1).unwrap();
            while !job.advance(u64::MAX) {}
            job.report()
        };
        let plain = run(0.0);
        assert_eq!(plain.estimates, SEGMENTS_PER_CYCLE);
        // A hundredth of a cell: the contraction re-estimates within most segments.
        let r = run(0.01);
        assert!(r.diverged.is_none(), "{:?}", r.diverged);
        assert!(
            r.estimates > 3 * SEGMENTS_PER_CYCLE,
            "{} estimates",
            r.estimates
        );
        // The extra estimates only shorten steps (and leave the power iteration more
        // converged for the next segment): at L/8 the ch. 4 bell takes a few more steps
        // and moves the same within round-off of the step size.
        assert!(
            r.steps >= plain.steps && r.steps as f64 <= 1.05 * plain.steps as f64,
            "{} steps against {}",
            r.steps,
            plain.steps
        );
        assert!(r.dt_range.unwrap()[0] <= plain.dt_range.unwrap()[0] * 1.001);
        let (a, b) = (&r.cycles[0], &plain.cycles[0]);
        for (x, y) in [
            (a.mean_speed, b.mean_speed),
            (a.contraction, b.contraction),
            (a.work, b.work),
        ] {
            assert!((x - y).abs() <= 0.01 * y.abs(), "{x} vs {y}");
        }
    }
}
