//! A job's time step and step counts: from the structure's largest coupled frequency and
//! the grid alone, so that a planner can plan many jobs without building any.

use super::params::{DtBasis, Mode, ProlateBell};
use crate::integrator::DtEstimate;

/// The parameters that change a job's step count but not its grid, its structure or the
/// structure's stiffness, hence not `ω_max`: jobs that differ only in these share one
/// stable-step estimate ([`ProlateBell::plan_steps`]). The drive's frequency and size act
/// on the markers from outside (no force derivative), the coupling is chosen after the
/// estimate, the rest scale or sample the step.
pub const STEP_ONLY_KEYS: &[&str] = &[
    "f",
    "force_scale",
    "f_mag_bar",
    "drive_fraction",
    "dt",
    "dt_fraction",
    "dt_basis",
    "samples_per_cycle",
    "coupling",
];

/// A job's step and step counts.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StepPlan {
    /// The step: a whole number of steps per cycle.
    pub dt: f64,
    /// Steps per cycle.
    pub steps_per_cycle: u64,
    /// Steps in all.
    pub steps: u64,
    /// The limits it came from.
    pub estimate: DtEstimate,
}

impl ProlateBell {
    /// The frequency of the job's cycles: the drive's, or the reference for a free
    /// vibration.
    pub fn frequency(&self, mode: Mode) -> f64 {
        match mode {
            Mode::Driven => self.f,
            Mode::FreeVibration => self.f_ref,
        }
    }

    /// Peak speeds stay well below a few diameters per period; the structure binds the
    /// explicit rule, the advective limit an implicit coupling. Driven below its
    /// resonance the bell still snaps at its own frequency, so the expected speed follows
    /// the larger of the two.
    pub(super) fn expected_speed(&self, mode: Mode) -> f64 {
        2.0 * self.frequency(mode).max(self.f_ref)
    }

    /// The step and step counts of a job whose structure's largest coupled frequency is
    /// `omega_max` on a grid of smallest spacing `h_min` (what [`BellRun::new`] computes,
    /// without building anything: a planner that knows `omega_max` for the job's
    /// structure, see [`STEP_ONLY_KEYS`], plans thousands of jobs a second).
    ///
    /// [`BellRun::new`]: crate::scenes::prolate_bell::BellRun::new
    pub fn plan_steps(
        &self,
        mode: Mode,
        cycles: f64,
        omega_max: f64,
        h_min: f64,
    ) -> Result<StepPlan, String> {
        let period = 1.0 / self.frequency(mode);
        let estimate = DtEstimate::new(omega_max, h_min, self.expected_speed(mode), 0.5);
        let dt_target = if self.dt > 0.0 {
            self.dt
        } else if self.coupling.is_explicit() || self.dt_basis == DtBasis::Explicit {
            self.dt_fraction * estimate.limit()
        } else {
            self.dt_fraction * estimate.advective
        };
        if !(dt_target.is_finite() && dt_target > 0.0) {
            return Err(format!("no usable time step (estimate {dt_target})"));
        }
        let steps_per_cycle = (period / dt_target).ceil().max(1.0) as u64;
        Ok(StepPlan {
            dt: period / steps_per_cycle as f64,
            steps_per_cycle,
            steps: (cycles * steps_per_cycle as f64).round().max(1.0) as u64,
            estimate,
        })
    }
}
