//! The guard stops a bad run with a typed reason instead of stepping on garbage.

use solver::integrator::{Simulation, StepParams};
use solver::structure::fibre::{CurveSpec, FiberModel};
use solver::verify::ellipse_markers;
use solver::{Divergence, FluidParams, Grid, GuardLimits};

fn ellipse_sim(n: usize, k_s: f64, limits: GuardLimits) -> Simulation<FiberModel, 2> {
    let grid = Grid::new_2d(n, n, 1.0, 1.0).unwrap();
    let (x0, dq) = ellipse_markers(4 * n, 0.3, 0.2);
    let model = FiberModel::from_curve(&x0, &CurveSpec::closed(k_s, 0.0, dq), |_| 0.0);
    let fluid = FluidParams::new(1.0, 0.01);
    Simulation::new(&grid, fluid, model, x0, StepParams { dt: 1e-3, limits })
}

#[test]
fn nan_in_the_fluid_is_reported_as_non_finite() {
    let mut sim = ellipse_sim(32, 1.0, GuardLimits::default());
    let mut u = sim.fluid().velocity().to_vec();
    u[1][17] = f64::NAN;
    sim.fluid_mut().set_velocity(u);
    let err = sim.run(10, &mut []).unwrap_err();
    assert!(matches!(err.reason, Divergence::NonFinite { .. }), "{err}");
    assert_eq!(err.step, 1);
}

#[test]
fn too_large_a_step_is_a_cfl_violation() {
    let mut sim = ellipse_sim(32, 1.0, GuardLimits::default());
    sim.set_dt(0.2);
    let err = sim.run(50, &mut []).unwrap_err();
    assert!(
        matches!(err.reason, Divergence::CflExceeded { .. }),
        "{err}"
    );
}

#[test]
fn markers_pulled_apart_are_reported() {
    // Markers start 0.5 cells apart; a limit of 0.3 cells must trip on the first check,
    // while the default limit of 2 cells does not.
    let tight = GuardLimits {
        cfl: 1.0,
        marker_spacing: 0.3,
    };
    let err = ellipse_sim(32, 1.0, tight).step().unwrap_err();
    match err.reason {
        Divergence::MarkerSpacing { ratio, limit } => {
            assert!(ratio > 0.3 && ratio < 0.5 && limit == 0.3, "ratio {ratio}")
        }
        other => panic!("wrong reason {other}"),
    }
    assert!(ellipse_sim(32, 1.0, GuardLimits::default()).step().is_ok());
}
