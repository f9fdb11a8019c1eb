//! The verification cases of `jellybatch verify`, on grids small enough for the test suite.

use solver::verify::{self, EllipseCase};

fn assert_all_pass(checks: &[verify::Check]) {
    for c in checks {
        assert!(
            c.pass,
            "{}: measured {} outside {}",
            c.name,
            c.measured,
            c.band()
        );
    }
}

#[test]
fn stokes_step_is_the_crank_nicolson_factor() {
    let report = verify::run("taylor-green-stokes").unwrap();
    assert_all_pass(&report.checks);
}

#[test]
fn taylor_green_converges_at_second_order() {
    let (errors, checks) = verify::taylor_green(&[16, 32, 64]);
    assert_all_pass(&checks);
    assert!(errors[2] < errors[1] && errors[1] < errors[0]);
}

#[test]
fn abc_flow_converges_at_second_order_in_3d() {
    let (errors, checks) = verify::abc_flow(&[16, 32]);
    assert_all_pass(&checks);
    assert!(errors[1] < 3e-4, "ABC error at N = 32: {}", errors[1]);
}

#[test]
fn ellipse_oscillates_with_the_linear_theory_period_and_decay() {
    let fine = verify::ellipse(&EllipseCase {
        n: 64,
        n_fine: Some(128),
        t_end: 1.5,
        safety: 0.5,
    });
    // The period's band is `verify::fibre::ELLIPSE_PERIOD_BAND`, the one `jellybatch verify`
    // uses; its approach to theory with N is asserted below.
    for c in &fine.checks {
        assert!(c.pass, "{}: {} outside {}", c.name, c.measured, c.band());
    }
    let coarse = verify::ellipse(&EllipseCase {
        n: 32,
        n_fine: None,
        t_end: 1.5,
        safety: 0.5,
    });
    assert!(
        (fine.period - 0.502).abs() < (coarse.period - 0.502).abs(),
        "period does not approach theory: N=32 {} N=64 {}",
        coarse.period,
        fine.period
    );
    assert!((fine.decay - 1.43).abs() < (coarse.decay - 1.43).abs());
    assert!(fine.area_change[1] < fine.area_change[0]);
}

#[test]
fn membrane_pressure_has_the_laplace_jump_and_zero_mean() {
    assert_all_pass(&verify::membrane_pressure(32));
}

#[test]
fn spreading_is_adjoint_to_interpolation() {
    assert_all_pass(&verify::run("adjoint").unwrap().checks);
}

#[test]
fn internal_forces_conserve_fluid_momentum() {
    assert_all_pass(&verify::momentum(32, 300));
}

#[test]
fn four_times_the_stable_dt_diverges_with_a_reason() {
    let r = verify::stability(32, 0.5);
    assert_all_pass(&r.checks);
    let d = r.diverged.expect("4x run diverged");
    assert!(d.step > 0 && d.time > 0.0);
    // The reason is typed and serialisable for the job database.
    let json = serde_json::to_string(&d).unwrap();
    assert!(json.contains("\"kind\""), "{json}");
}

#[test]
fn fe_forces_match_energies_rigid_motions_stresses_and_power() {
    let checks = solver::verify::fe::fe_forces();
    assert_eq!(checks.len(), 14);
    assert_all_pass(&checks);
}

#[test]
fn the_quadratic_solid_does_not_lock_and_the_linear_one_does() {
    // Two quadratic elements through the cantilever's thickness, Cook's membrane on 8 x 8:
    // TET10/TRI6 within 5 % of Timoshenko and of the converged tip, TET4/TRI3 below.
    let checks = solver::verify::locking::locking([10, 1, 2], 8);
    assert_eq!(checks.len(), 14);
    assert_all_pass(&checks);
}

#[test]
fn thick_shell_is_a_steady_state_with_the_exact_pressure_jump() {
    assert_all_pass(&solver::verify::run("thick-shell").unwrap().checks);
}

#[test]
fn stretched_thick_shell_conserves_its_area_and_its_period_converges() {
    let (checks, periods) = solver::verify::fe::shell_relax(&[32, 64, 128], 1.5);
    assert_all_pass(&checks);
    assert!(periods.windows(2).all(|w| w[1] > w[0]), "{periods:?}");
}

#[test]
fn implicit_coupling_keeps_the_ellipse_period_decay_and_energy() {
    // N = 96 and the largest steps the advective CFL lets this non-stiff ellipse take.
    assert_all_pass(&solver::verify::implicit::implicit_ellipse(
        96,
        1.5,
        &[1.0, 3.0],
    ));
}

#[test]
fn implicit_schemes_converge_at_their_orders_in_time() {
    assert_all_pass(&solver::verify::implicit::implicit_order(
        32,
        0.2,
        [&[16, 32, 64], &[16, 32, 64], &[64, 128, 256]],
        512,
    ));
}

#[test]
fn the_fringe_brings_a_parallel_flow_to_rest_inside_its_slab_only_and_counts_the_momentum() {
    let checks = verify::far_field::fringe_damping(16);
    assert_eq!(checks.len(), 18);
    assert_all_pass(&checks);
}

#[test]
fn a_bell_shifted_by_whole_cells_is_the_unshifted_bell_in_the_lab_frame() {
    let checks = verify::far_field::shift_invariance(12, 12);
    assert_eq!(checks.len(), 8);
    assert_all_pass(&checks);
}
