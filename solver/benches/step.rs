//! Time per step of the solver core beside the FFT round trips it needs, in one run.
//!
//! * `2d_512`: a 512² periodic fluid with a 1000-marker fibre (springs + beams), one full
//!   IB step, against 2 real FFT round trips (its floor: one per velocity component);
//! * `3d_128`: a 128³ fluid step, against 3 round trips, and with a fringe across a fifth of
//!   the box's height (its cost is the difference);
//! * `3d_spread_order`: spreading 50 000 points on a sphere in surface order, in random
//!   order and re-sorted by cell.
//!
//! After criterion's report a summary prints each step's ratio to its FFT floor, timed
//! again in the same process.

mod common;
use common::{median_ms, min_ms};
use criterion::{criterion_group, Criterion};
use solver::coupling::{cell_order, spread};
use solver::fluid::fft::{Complex64, PeriodicFft};
use solver::fluid::fringe::Fringe;
use solver::integrator::{Simulation, StepParams};
use solver::structure::fibre::{CurveSpec, FiberModel};
use solver::verify::{ellipse_markers, taylor_green_field};
use solver::{FluidParams, FluidSolver, Grid};
use std::hint::black_box;

fn fluid_params() -> FluidParams {
    FluidParams::new(1.0, 0.01)
}

fn ib_2d() -> Simulation<FiberModel, 2> {
    let grid = Grid::new_2d(512, 512, 1.0, 1.0).unwrap();
    let (x0, dq) = ellipse_markers(1000, 0.3, 0.2);
    let model = FiberModel::from_curve(&x0, &CurveSpec::closed(1.0, 1e-4, dq), |l| l);
    let mut sim = Simulation::new(&grid, fluid_params(), model, x0, StepParams::new(0.0));
    let dt = 0.5 * sim.estimate_dt(1.0, 0.5).limit();
    sim.set_dt(dt);
    let (u, _) = taylor_green_field(&grid);
    sim.fluid_mut().set_velocity(
        u.iter()
            .map(|c| c.iter().map(|v| 0.01 * v).collect())
            .collect(),
    );
    sim
}

fn fluid_3d() -> FluidSolver {
    let grid = Grid::new_3d([128, 128, 128], [1.0, 1.0, 1.0]).unwrap();
    let mut f = FluidSolver::new(&grid, fluid_params());
    let (u, _) = taylor_green_field(&grid);
    f.set_velocity(u);
    f
}

/// [`fluid_3d`] with a fringe over a fifth of the height (the slab of a 5 L box, 1 L).
fn fluid_3d_fringe() -> FluidSolver {
    let mut f = fluid_3d();
    f.set_fringe(Some(Fringe {
        start: 0.8,
        thickness: 0.2,
        strength: 10.0,
        ramp: None,
    }));
    f
}

struct RoundTrips {
    fft: PeriodicFft,
    real: Vec<Vec<f64>>,
    spec: Vec<Complex64>,
}

impl RoundTrips {
    fn new(grid: &Grid, count: usize) -> Self {
        let fft = PeriodicFft::new(grid);
        let spec = fft.zeros_spectrum();
        RoundTrips {
            real: (0..count)
                .map(|_| grid.sample(None, |x| x[0].sin() + x[1]))
                .collect(),
            fft,
            spec,
        }
    }
    fn run(&mut self) {
        for r in self.real.iter_mut() {
            self.fft.forward(r, &mut self.spec);
            self.fft.inverse(&mut self.spec, r);
        }
    }
}

/// `sweeps` separate 5-point (2D) or 7-point (3D) Laplacian sweeps: the stencil part of
/// the lower bound in `shared/reference/perf_limits.md` (10 sweeps in 2D, 15 in 3D).
struct StencilFloor {
    n: [usize; 3],
    input: Vec<f64>,
    output: Vec<f64>,
    sweeps: usize,
}

impl StencilFloor {
    fn new(grid: &Grid, sweeps: usize) -> Self {
        StencilFloor {
            n: grid.n(),
            input: grid.sample(None, |x| x[0].sin() * x[1].cos()),
            output: grid.zeros(),
            sweeps,
        }
    }
    fn run(&mut self) {
        let [nx, ny, nz] = self.n;
        for _ in 0..self.sweeps {
            for k in 0..nz {
                let (km, kp) = ((k + nz - 1) % nz, (k + 1) % nz);
                for j in 0..ny {
                    let (jm, jp) = ((j + ny - 1) % ny, (j + 1) % ny);
                    let row = |jj: usize, kk: usize| &self.input[nx * (jj + ny * kk)..][..nx];
                    let (c, s, nn) = (row(j, k), row(jm, k), row(jp, k));
                    let (b, t) = (row(j, km), row(j, kp));
                    let o = &mut self.output[nx * (j + ny * k)..][..nx];
                    let zc = if nz > 1 { 6.0 } else { 4.0 };
                    for i in 1..nx - 1 {
                        let z = if nz > 1 { b[i] + t[i] } else { 0.0 };
                        o[i] = c[i - 1] + c[i + 1] + s[i] + nn[i] + z - zc * c[i];
                    }
                }
            }
            black_box(&mut self.output);
        }
    }
}

fn sphere_points(n: usize) -> Vec<[f64; 3]> {
    // A Fibonacci sphere, in the order it is generated (neighbours are close).
    let golden = std::f64::consts::PI * (3.0 - 5f64.sqrt());
    (0..n)
        .map(|i| {
            let z = 1.0 - 2.0 * (i as f64 + 0.5) / n as f64;
            let r = (1.0 - z * z).sqrt();
            let th = golden * i as f64;
            [
                0.5 + 0.3 * r * th.cos(),
                0.5 + 0.3 * r * th.sin(),
                0.5 + 0.3 * z,
            ]
        })
        .collect()
}

fn shuffled<T: Clone>(v: &[T]) -> Vec<T> {
    let mut out = v.to_vec();
    let mut s = 88172645463325252u64;
    for i in (1..out.len()).rev() {
        s ^= s << 13;
        s ^= s >> 7;
        s ^= s << 17;
        out.swap(i, (s % (i as u64 + 1)) as usize);
    }
    out
}

fn benches(c: &mut Criterion) {
    let mut g = c.benchmark_group("2d_512");
    g.sample_size(20);
    let mut sim = ib_2d();
    g.bench_function("ib_step_1000_markers", |b| b.iter(|| sim.step().unwrap()));
    let grid2 = Grid::new_2d(512, 512, 1.0, 1.0).unwrap();
    let mut rt2 = RoundTrips::new(&grid2, 2);
    g.bench_function("fft_round_trips_x2", |b| b.iter(|| rt2.run()));
    g.finish();

    let mut g = c.benchmark_group("3d_128");
    g.sample_size(10);
    let mut f3 = fluid_3d();
    g.bench_function("fluid_step", |b| b.iter(|| f3.step(1e-4)));
    let mut f3f = fluid_3d_fringe();
    g.bench_function("fluid_step_with_fringe", |b| b.iter(|| f3f.step(1e-4)));
    let grid3 = Grid::new_3d([128, 128, 128], [1.0, 1.0, 1.0]).unwrap();
    let mut rt3 = RoundTrips::new(&grid3, 3);
    g.bench_function("fft_round_trips_x3", |b| b.iter(|| rt3.run()));
    g.finish();

    let mut g = c.benchmark_group("3d_spread_order");
    g.sample_size(10);
    let pts = sphere_points(50_000);
    let random = shuffled(&pts);
    let order = cell_order(&grid3, &random);
    let sorted: Vec<[f64; 3]> = order.iter().map(|&q| random[q as usize]).collect();
    let forces = vec![[1.0, -0.5, 0.25]; pts.len()];
    let mut field = grid3.zeros_vector();
    for (name, p) in [
        ("surface_order", &pts),
        ("random_order", &random),
        ("cell_sorted", &sorted),
    ] {
        g.bench_function(name, |b| {
            b.iter(|| spread(&grid3, black_box(p), &forces, &mut field))
        });
    }
    g.finish();
}

fn summary() {
    let mut sim = ib_2d();
    let grid2 = Grid::new_2d(512, 512, 1.0, 1.0).unwrap();
    let mut rt2 = RoundTrips::new(&grid2, 2);
    let mut st2 = StencilFloor::new(&grid2, 10);
    let step2 = median_ms(|| sim.step().unwrap(), 31);
    let fft2 = median_ms(|| rt2.run(), 31);
    let sten2 = median_ms(|| st2.run(), 31);
    let mut f3 = fluid_3d();
    let grid3 = Grid::new_3d([128, 128, 128], [1.0, 1.0, 1.0]).unwrap();
    let mut rt3 = RoundTrips::new(&grid3, 3);
    let mut st3 = StencilFloor::new(&grid3, 15);
    let step3 = median_ms(|| f3.step(1e-4), 9);
    // The fringe's share is a few per cent: the two steps are timed in turns and the
    // fastest of each kept (other work on the machine only ever adds time).
    let mut f3f = fluid_3d_fringe();
    let (mut plain, mut fringed) = (f64::MAX, f64::MAX);
    for _ in 0..25 {
        plain = plain.min(min_ms(|| f3.step(1e-4), 1));
        fringed = fringed.min(min_ms(|| f3f.step(1e-4), 1));
    }
    let fft3 = median_ms(|| rt3.run(), 9);
    let sten3 = median_ms(|| st3.run(), 9);
    println!("\nsummary (medians of the same process; floor = FFT round trips + stencil sweeps):");
    for (name, step, fft, sten, sweeps) in [
        ("2D 512² IB step, 1000 markers", step2, fft2, sten2, 10),
        ("3D 128³ fluid step", step3, fft3, sten3, 15),
    ] {
        println!(
            "  {name:30} {step:8.2} ms | FFT {fft:7.2} ms | {sweeps} sweeps {sten:6.2} ms | \
             step/FFT {:.2} | step/floor {:.2}",
            step / fft,
            step / (fft + sten)
        );
    }
    println!(
        "  3D 128³ fluid step with a fringe over 1/5 of the height: {fringed:.2} ms against \
         {plain:.2} ms without (fastest of 25 in turns): {:.3}x, the fringe's share {:.1} %",
        fringed / plain,
        100.0 * (fringed - plain) / plain
    );
}

criterion_group!(core, benches);

fn main() {
    core();
    Criterion::default().configure_from_args().final_summary();
    summary();
}
