//! Cost of the ch. 4 reference bell (IBFE) at 64³, 96³ and 128³ (a 2L box, so h = L/32,
//! L/48, L/64 and the mesh refined with it): ms per step beside the parts a step is made
//! of, each measured alone in the same run on the same state — FFT round trip, fluid
//! step, FE nodal forces, quadrature-point placement, spreading, interpolation and the
//! inverted-element check — and the projected wall time of one 8-cycle (16 s) ch. 4 job.
//!
//! `cargo bench -p solver --bench oblate_bell` (criterion times the 64³ step; the table
//! after it covers every size). `JELLYBATCH_BENCH_SIZES=64,96` limits the sizes.

mod common;
use common::median_ms;
use criterion::{criterion_group, Criterion};
use solver::coupling::{interpolate, spread};
use solver::fft::PeriodicFft;
use solver::scenes::oblate_bell::{OblateBell, OblateBellRun};
use solver::structure::Immersed;
use solver::{FluidParams, FluidSolver, GuardLimits};

fn bell(n: usize) -> OblateBellRun {
    let p = OblateBell {
        cells_per_length: n / 2,
        domain: [2.0, 2.0, 2.0],
        center: [1.0, 1.0, 1.0],
        ..Default::default()
    };
    let mut run = OblateBellRun::new(&p).expect("reference parameters are valid");
    // Into the contraction, so that the tension, the flow and the deformation are on.
    for _ in 0..3 {
        run.sim.step().expect("a stable start");
    }
    run
}

fn benches(c: &mut Criterion) {
    let mut g = c.benchmark_group("ch4_bell_64");
    g.sample_size(10);
    let mut run = bell(64);
    g.bench_function("step", |b| b.iter(|| run.sim.step().unwrap()));
    g.finish();
}

/// Every part of one step, timed alone.
struct Parts {
    fft_round_trip: f64,
    fluid_step: f64,
    fe_forces: f64,
    placement: f64,
    spread: f64,
    interpolate: f64,
    check: f64,
}

impl Parts {
    /// What a step does: one fluid step (three FFT round trips inside), one force
    /// evaluation, two placements (the midpoint and the end positions), one spread, two
    /// interpolations (the mean velocity at the midpoint, the new one at the end) and one
    /// check.
    fn step_sum(&self) -> f64 {
        self.fluid_step
            + self.fe_forces
            + 2.0 * self.placement
            + self.spread
            + 2.0 * self.interpolate
            + self.check
    }
}

fn measure(n: usize) {
    let reps = if n <= 64 { 9 } else { 5 };
    let t0 = std::time::Instant::now();
    let mut run = bell(n);
    let setup = t0.elapsed().as_secs_f64();
    let step = median_ms(|| run.sim.step().unwrap(), reps);
    let grid = run.sim.grid().clone();
    let dt = run.sim.params().dt;
    let t = run.sim.time();
    let x = run.sim.positions().to_vec();
    let mut x_moved = x.clone();
    x_moved.iter_mut().for_each(|p| p[2] += 1e-9);

    let mut fft = PeriodicFft::new(&grid);
    let mut real = run.sim.fluid().velocity()[0].clone();
    let mut spec = fft.zeros_spectrum();
    let fft_round_trip = median_ms(
        || {
            fft.forward(&mut real, &mut spec);
            fft.inverse(&mut spec, &mut real);
        },
        reps,
    );
    let mut fluid = FluidSolver::new(&grid, FluidParams::new(1.0, run.params.mu()));
    fluid.set_velocity(run.sim.fluid().velocity().to_vec());
    let fluid_step = median_ms(|| fluid.step(dt), reps);

    let u = run.sim.fluid().velocity().to_vec();
    let steps_8 = 8 * run.steps_per_cycle();
    let body = run.sim.structure_mut();
    let mut nodal = vec![[0.0; 3]; x.len()];
    let fe_forces = median_ms(|| body.nodal_forces(t, &x, &mut nodal), reps);
    let mut flip = false;
    let placement = median_ms(
        || {
            flip = !flip;
            body.place_points(&grid, if flip { &x_moved } else { &x });
        },
        reps,
    );
    body.place_points(&grid, &x);
    let points = body.quadrature_positions().to_vec();
    let forces = vec![[1e-3, -2e-3, 3e-3]; points.len()];
    let mut field = grid.zeros_vector();
    let spread_ms = median_ms(|| spread(&grid, &points, &forces, &mut field), reps);
    let mut values = vec![[0.0; 3]; points.len()];
    let interp_ms = median_ms(|| interpolate(&grid, &u, &points, &mut values), reps);
    let limits = GuardLimits::default();
    let check = median_ms(
        || {
            let _ = std::hint::black_box(body.check(&grid, &x, &limits));
        },
        reps,
    );
    let parts = Parts {
        fft_round_trip,
        fluid_step,
        fe_forces,
        placement,
        spread: spread_ms,
        interpolate: interp_ms,
        check,
    };
    let sum = parts.step_sum();
    let hours = steps_8 as f64 * step * 1e-3 / 3600.0;
    println!(
        "\n{n}³ (h = L/{}): {} tets, {} nodes, {} quadrature points, dt {dt:.3e}, setup {setup:.1} s",
        n / 2,
        body.mesh.cell_count(),
        body.mesh.node_count(),
        points.len()
    );
    println!("  step                 {step:9.1} ms");
    println!(
        "  sum of the parts     {sum:9.1} ms   (step / sum = {:.2})",
        step / sum
    );
    println!(
        "    fluid step         {:9.1} ms   (FFT round trip {:.1} ms: {:.0} % of it in 3 round trips)",
        parts.fluid_step,
        parts.fft_round_trip,
        300.0 * parts.fft_round_trip / parts.fluid_step
    );
    println!("    FE nodal forces    {:9.1} ms", parts.fe_forces);
    println!("    placement ×2       {:9.1} ms", 2.0 * parts.placement);
    println!("    spread             {:9.1} ms", parts.spread);
    println!("    interpolate ×2     {:9.1} ms", 2.0 * parts.interpolate);
    println!("    element check      {:9.1} ms", parts.check);
    println!("  8-cycle ch. 4 job (16 s): {steps_8} steps, projected {hours:.1} h on one core");
}

criterion_group!(ch4, benches);

fn main() {
    ch4();
    Criterion::default().configure_from_args().final_summary();
    let sizes: Vec<usize> = std::env::var("JELLYBATCH_BENCH_SIZES")
        .ok()
        .map(|s| s.split(',').filter_map(|v| v.trim().parse().ok()).collect())
        .unwrap_or_else(|| vec![64, 96, 128]);
    for n in sizes {
        measure(n);
    }
}
