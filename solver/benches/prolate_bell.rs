//! Cost of the ch. 3 reference job at the scene's default numerics: ms per step, per
//! simulated second, and the projected wall time of the study's longest job (f = 0.25,
//! 25 cycles), beside the bare fluid step on the same grid measured in the same run; then
//! the same job with the implicit coupling at its own step (the advective limit), and the
//! ratio of the two costs per simulated second.
//!
//! `cargo bench -p solver --bench prolate_bell`

mod common;
use common::median_ms;
use criterion::{criterion_group, Criterion};
use solver::integrator::Coupling;
use solver::scenes::prolate_bell::{BellRun, Mode, ProlateBell};
use solver::{FluidParams, FluidSolver, Grid};

fn reference_run(f: f64) -> BellRun {
    reference_run_with(f, Coupling::Explicit)
}

fn reference_run_with(f: f64, coupling: Coupling) -> BellRun {
    let p = ProlateBell {
        f,
        coupling,
        ..Default::default()
    };
    let mut r = BellRun::new(&p, Mode::Driven, 25.0).expect("reference parameters are valid");
    // Move off the rest state so that every force is non-zero.
    r.advance(20);
    r
}

fn bare_fluid(run: &BellRun) -> FluidSolver {
    let g: Grid = run.sim.grid().clone();
    let mut s = FluidSolver::new(&g, FluidParams::new(1.0, run.derived().mu));
    s.set_velocity(run.sim.fluid().velocity().to_vec());
    s
}

fn benches(c: &mut Criterion) {
    let mut g = c.benchmark_group("ch3_reference");
    g.sample_size(20);
    let mut run = reference_run(0.86);
    g.bench_function("bell_step_with_probe", |b| b.iter(|| run.advance(1)));
    let mut fluid = bare_fluid(&run);
    let dt = run.derived().dt;
    g.bench_function("fluid_step_alone", |b| b.iter(|| fluid.step(dt)));
    let mut implicit = reference_run_with(0.86, Coupling::Implicit);
    g.bench_function("implicit_bell_step_with_probe", |b| {
        b.iter(|| implicit.advance(1))
    });
    g.finish();
}

fn summary() {
    let mut run = reference_run(0.86);
    let mut fluid = bare_fluid(&run);
    let d = run.derived().clone();
    let dt = d.dt;
    let step = median_ms(
        || {
            run.advance(1);
        },
        201,
    );
    let bare = median_ms(|| fluid.step(dt), 201);
    let per_second = step * 1e-3 / dt;
    let slow = reference_run(0.25);
    let slow_steps = slow.derived().steps;
    let projected_h = slow_steps as f64 * step * 1e-3 / 3600.0;
    println!(
        "\nch3 reference job (defaults: grid {}x{}, {} markers, dt {:.3e}):",
        d.grid[0], d.grid[1], d.markers, dt
    );
    println!(
        "  {step:.3} ms/step (bare fluid step {bare:.3} ms, ratio {:.2}); {per_second:.0} s wall per simulated second",
        step / bare
    );
    println!("  f = 0.25, 25 cycles: {slow_steps} steps, projected {projected_h:.1} h on one core");

    // The implicit solve's work grows with the wake, so its cost is timed over a whole
    // cycle (the second), not a few steps.
    let mut imp = reference_run_with(0.86, Coupling::Implicit);
    let di = imp.derived().clone();
    let first = di.steps_per_cycle - imp.sim.steps();
    imp.advance(first);
    let before = imp.sim.implicit_stats().expect("implicit coupling");
    let start = std::time::Instant::now();
    imp.advance(di.steps_per_cycle);
    let imp_step = start.elapsed().as_secs_f64() * 1e3 / di.steps_per_cycle as f64;
    let after = imp.sim.implicit_stats().expect("implicit coupling");
    let stats = solver::integrator::ImplicitStats {
        steps: after.steps - before.steps,
        newton: after.newton - before.newton,
        krylov: after.krylov - before.krylov,
        ..after
    };
    let imp_per_second = imp_step * 1e-3 / di.dt;
    println!(
        "ch3 reference job, implicit coupling: dt {:.3e} ({:.0}x the explicit step), {imp_step:.2} ms/step over cycle 2, \
         {:.1} Newton and {:.1} Krylov iterations per step; {imp_per_second:.1} s wall per simulated second",
        di.dt,
        di.dt / dt,
        stats.newton as f64 / stats.steps as f64,
        stats.krylov as f64 / stats.steps as f64,
    );
    println!(
        "  explicit / implicit wall time per simulated second: {:.1}",
        per_second / imp_per_second
    );
}

criterion_group!(ch3, benches);

fn main() {
    ch3();
    Criterion::default().configure_from_args().final_summary();
    summary();
}
