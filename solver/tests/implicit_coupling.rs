//! What a θ = ½ step's stiff modes do to the ch. 3 bell, and what its markers and
//! observers see of them.

use solver::coupling::interpolate;
use solver::integrator::Coupling;
use solver::scenes::prolate_bell::{BellRun, Mode, ProlateBell, RunOutcome};

/// `rms(v_{n+1} − 2 v_n + v_{n−1}) / rms(v_n)`: about 0.15 for a signal sampled ~100
/// times per cycle of this bell (the explicit rule's margin speed, docs/model-notes.md),
/// near 2 for one that flips sign every sample.
fn roughness(v: &[f64]) -> f64 {
    let d2: f64 = v
        .windows(3)
        .map(|w| (w[2] - 2.0 * w[1] + w[0]).powi(2))
        .sum();
    let v2: f64 = v[1..v.len() - 1].iter().map(|x| x * x).sum();
    (d2 / v2).sqrt()
}

/// The margin's radial speed over cycle 2 of the driven bell at L/32 and the implicit
/// coupling's own step (the advective limit: one step per sample), as the markers move
/// and as the fluid at the step's end would move them: their roughness.
fn margin_speed_roughness(coupling: Coupling) -> (f64, f64) {
    let p = ProlateBell {
        cells_per_length: 32,
        domain: [3.0, 5.0],
        center: [0.5, 0.4],
        coupling,
        ..Default::default()
    };
    let mut run = BellRun::new(&p, Mode::Driven, 2.0).unwrap();
    let cycle = run.derived().steps_per_cycle;
    let grid = run.sim.grid().clone();
    let nodes = run.sim.positions().len();
    let apex = nodes / 2;
    let (mut marker, mut end_point) = (Vec::new(), Vec::new());
    let mut end = vec![[0.0; 2]; nodes];
    while !run.done() {
        let before = run.sim.positions().to_vec();
        run.advance(1);
        let dt = run.sim.params().dt;
        for (q, v) in run.sim.node_velocities().iter().enumerate() {
            for d in 0..2 {
                let moved = (run.sim.positions()[q][d] - before[q][d]) / dt;
                assert!((v[d] - moved).abs() <= 1e-9 * (1.0 + moved.abs()));
            }
        }
        if run.sim.steps() > cycle {
            let u = run.sim.node_velocities();
            marker.push(0.5 * (u[2 * apex][0] - u[0][0]));
            interpolate(
                &grid,
                run.sim.fluid().velocity(),
                run.sim.positions(),
                &mut end,
            );
            end_point.push(0.5 * (end[2 * apex][0] - end[0][0]));
        }
    }
    let outcome = run.report().outcome;
    assert_eq!(outcome, RunOutcome::Completed, "the run stopped");
    let (m, e) = (roughness(&marker), roughness(&end_point));
    eprintln!("{coupling}: cycle 2 margin-speed roughness: markers {m:.3}, fluid at the step's end {e:.3}");
    (m, e)
}

#[test]
fn the_bells_markers_follow_the_step_mean_not_the_alternating_end_point_velocity() {
    // Under θ = ½ the fluid's end-point velocity alternates; the markers' speed is as
    // smooth as the explicit rule's (0.14 in cycle 2). Before the markers read their
    // step velocity, the predictor fed the alternation back and the observed speed's
    // roughness reached 0.97.
    let (m, e) = margin_speed_roughness(Coupling::ImplicitCn);
    assert!(e > 0.5, "θ = ½: no alternation at the step's end: {e:.3}");
    assert!(m < 0.3, "θ = ½: markers' margin speed rough: {m:.3}");
    // Off-centring damps the alternation itself.
    let (m, e) = margin_speed_roughness(Coupling::Implicit);
    assert!(e < 0.3, "θ = 0.55: the step's end alternates: {e:.3}");
    assert!(m < 0.3, "θ = 0.55: markers' margin speed rough: {m:.3}");
}
