//! Verification of the implicit fibre coupling ([`crate::integrator::Coupling`]): IBAMR's
//! ellipse far beyond the explicit rule's stable step, its energy, and the order of the
//! schemes in time.

use super::check::Check;
use super::fibre::{period_and_decay, run_ellipse_with, EllipseStep, ELLIPSE_PERIOD_BAND};
use crate::integrator::Coupling;

/// The ellipse (K = 1, μ = 0.01) on an `n × n` grid to `t_end` with the off-centred
/// coupling (θ = 0.55, the studies' scheme) at
/// each multiple of the explicit stable-step estimate in `factors`: period and decay in
/// the explicit case's bands, and kinetic plus elastic energy never rising.
pub fn implicit_ellipse(n: usize, t_end: f64, factors: &[f64]) -> Vec<Check> {
    let mut checks = Vec::new();
    for &f in factors {
        let label = format!("N = {n}, {f}x the explicit step");
        match run_ellipse_with(n, t_end, EllipseStep::Fraction(f), Coupling::Implicit) {
            Ok(r) => {
                let (period, decay) = period_and_decay(&r.times, &r.elongation);
                checks.push(
                    Check::within(
                        &format!("{label}: n = 2 period"),
                        period,
                        ELLIPSE_PERIOD_BAND.0,
                        ELLIPSE_PERIOD_BAND.1,
                    )
                    .reference(0.502),
                );
                checks.push(
                    Check::within(&format!("{label}: decay rate [1/s]"), decay, 1.3, 1.6)
                        .reference(1.43),
                );
                checks.push(Check::at_most(
                    &format!("{label}: largest step-to-step energy rise / E0"),
                    r.max_energy_rise,
                    0.0,
                ));
                if let Some(s) = r.implicit {
                    checks.push(Check::at_most(
                        &format!("{label}: Krylov iterations per step"),
                        s.krylov as f64 / s.steps.max(1) as f64,
                        100.0,
                    ));
                }
            }
            Err(e) => checks.push(Check::at_most(
                &format!("{label}: run diverged: {e}"),
                1.0,
                0.0,
            )),
        }
    }
    checks
}

/// Observed orders in time of the implicit schemes: the ellipse on an `n × n` grid to
/// `t_end` in each count of `ladders` steps (θ = ½, θ = 0.55, backward Euler) against
/// one reference run of the θ = ½ scheme in `reference` steps (same grid, same markers;
/// its own error is far below either scheme's on its ladder); the error is the largest
/// marker displacement from the reference. Also checks that no run's energy rose from
/// one step to the next.
pub fn implicit_order(n: usize, t_end: f64, ladders: [&[u64]; 3], reference: u64) -> Vec<Check> {
    let mut checks = Vec::new();
    let fine = match run_ellipse_with(
        n,
        t_end,
        EllipseStep::Steps(reference),
        Coupling::ImplicitCn,
    ) {
        Ok(r) => r,
        Err(e) => {
            checks.push(Check::at_most(
                &format!("reference diverged: {e}"),
                1.0,
                0.0,
            ));
            return checks;
        }
    };
    // The off-centred scheme is first order with a small constant: asserted as such.
    let schemes = [
        (Coupling::ImplicitCn, 1.8),
        (Coupling::Implicit, 0.9),
        (Coupling::ImplicitEuler, 0.9),
    ];
    for ((coupling, min_order), steps) in schemes.into_iter().zip(ladders) {
        let mut errors = Vec::new();
        let mut dts = Vec::new();
        for &s in steps {
            match run_ellipse_with(n, t_end, EllipseStep::Steps(s), coupling) {
                Ok(r) => {
                    let err = r
                        .positions
                        .iter()
                        .zip(&fine.positions)
                        .map(|(a, b)| (a[0] - b[0]).hypot(a[1] - b[1]))
                        .fold(0.0f64, f64::max);
                    checks.push(Check::at_most(
                        &format!(
                            "{coupling}, dt = {:.2}x explicit: largest step-to-step energy rise / E0",
                            r.dt / r.dt_explicit
                        ),
                        r.max_energy_rise,
                        0.0,
                    ));
                    errors.push(err);
                    dts.push(r.dt);
                }
                Err(e) => checks.push(Check::at_most(
                    &format!("{coupling}, {s} steps: diverged: {e}"),
                    1.0,
                    0.0,
                )),
            }
        }
        for i in 1..errors.len() {
            let order = (errors[i - 1] / errors[i]).ln() / (dts[i - 1] / dts[i]).ln();
            checks.push(Check::at_least(
                &format!(
                    "{coupling}: order from dt = {:.3e} to {:.3e} (errors {:.3e}, {:.3e})",
                    dts[i - 1],
                    dts[i],
                    errors[i - 1],
                    errors[i]
                ),
                order,
                min_order,
            ));
        }
    }
    checks
}
