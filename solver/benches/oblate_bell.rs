//! Cost of the ch. 4 study bell (IBFE, `studies/ch4.toml`: a 2.5 L × 2.5 L × 5 L box, the
//! bell centre 1 L above the floor) at h = L/32 (80 × 80 × 160 cells) and, on request,
//! other resolutions: ms per step beside the parts a step is made of, each measured alone
//! in the same run on the same state — FFT round trip, fluid step, FE nodal forces,
//! quadrature-point placement, spreading, interpolation and the inverted-element check —
//! and the projected wall time of one 8-cycle (16 s) ch. 4 job.
//!
//! `cargo bench -p solver --bench oblate_bell` (criterion times the L/16 step; the table
//! after it covers every size). `JELLYBATCH_BENCH_SIZES=32,48` picks the cells per
//! length, `JELLYBATCH_BENCH_DENSITY=2,1` the quadrature point densities,
//! `JELLYBATCH_BENCH_SYMMETRY=none,quarter` the boxes (default: the whole box and the
//! quarter, on the mirrored mesh both, with the ratio of their steps), and
//! `JELLYBATCH_BENCH_SCENE=ch6` the turning bell of ch. 6 (its 3 L × 3 L × 5 L box; give it
//! `none,half`), `JELLYBATCH_BENCH_SOLID=cell,column,tet10` the solids (default: all three,
//! each against the first, today's TET4 with a dilatation per cell). Every figure is the
//! fastest of 5–9 calls (the machine is shared).

mod common;
use common::min_ms;
use criterion::{criterion_group, Criterion};
use solver::coupling::{interpolate, spread};
use solver::fluid::fft::PeriodicFft;
use solver::fluid::mirror_fft::MirrorFft;
use solver::scenes::oblate_bell::mesh::BellShape;
use solver::scenes::oblate_bell::{OblateBell, OblateBellRun, Symmetry};
use solver::structure::fe::dilatation::DilatationPatch;
use solver::structure::fe::quadratic::Element;
use solver::structure::Immersed;
use solver::{FluidParams, FluidSolver, GuardLimits};

/// The ch. 4 study bell (or ch. 6's with `turning`); `symmetry: None` the default mesh,
/// else the mirrored mesh in that box.
fn bell(n: usize, point_density: f64, symmetry: Option<Symmetry>, turning: bool) -> OblateBellRun {
    bell_with(n, point_density, symmetry, turning, Solid::CELL)
}

/// The solid a bell is built of: its element and what one dilatation spans.
#[derive(Clone, Copy, Debug)]
struct Solid {
    name: &'static str,
    element: Element,
    dilatation: DilatationPatch,
    /// The modulus k holding each cell to its column (`cell_dilatation`).
    cell_dilatation: f64,
}

impl Solid {
    /// Today's: TET4, the volumetric term per cell (the baseline).
    const CELL: Solid = Solid {
        name: "tet4, dilatation per cell",
        element: Element::Linear,
        dilatation: DilatationPatch::Cell,
        cell_dilatation: 0.0,
    };
}

/// [`bell`] built of `solid`.
fn bell_with(
    n: usize,
    point_density: f64,
    symmetry: Option<Symmetry>,
    turning: bool,
    solid: Solid,
) -> OblateBellRun {
    let base = if turning {
        OblateBell::turning()
    } else {
        OblateBell {
            domain: [2.5, 2.5, 5.0],
            center: [1.25, 1.25, 1.0],
            ..Default::default()
        }
    };
    let p = OblateBell {
        cells_per_length: n,
        point_density,
        dilatation: solid.dilatation,
        element: solid.element,
        cell_dilatation: solid.cell_dilatation,
        symmetry: symmetry.unwrap_or_default(),
        shape: BellShape {
            mirrored: symmetry.is_some(),
            ..base.shape.clone()
        },
        ..base
    };
    let mut run = OblateBellRun::new(&p).expect("reference parameters are valid");
    // Into the contraction, so that the tension, the flow and the deformation are on.
    for _ in 0..3 {
        run.sim.step().expect("a stable start");
    }
    run
}

fn benches(c: &mut Criterion) {
    let mut g = c.benchmark_group("ch4_bell_L16");
    g.sample_size(10);
    let mut run = bell(16, 2.0, None, false);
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

/// Measures one bell; returns its one-thread step in ms.
fn measure(n: usize, density: f64, symmetry: Option<Symmetry>, turning: bool, solid: Solid) -> f64 {
    let t0 = std::time::Instant::now();
    let mut run = bell_with(n, density, symmetry, turning, solid);
    println!(
        "\n{} bell, {}, box {:?}{}",
        if turning { "ch. 6" } else { "ch. 4" },
        solid.name,
        run.params.symmetry,
        if symmetry.is_some() {
            " (mirrored mesh)"
        } else {
            ""
        }
    );
    let setup = t0.elapsed().as_secs_f64();
    let mut one = 0.0;
    for threads in [1, 2] {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .expect("a thread pool");
        let step = pool.install(|| measure_parts(n, &mut run, setup, threads));
        if threads == 1 {
            one = step;
        } else {
            println!("  2 threads: step {:.2}× faster than on 1", one / step);
        }
    }
    one
}

/// The one-thread steps of the whole box and of the `part` box (mirrored mesh both),
/// taken in turns, so that both see the same load on a shared machine: the fastest of 9
/// each.
fn alternating(n: usize, density: f64, part: Symmetry, turning: bool) -> (f64, f64) {
    let mut whole = bell(n, density, Some(Symmetry::None), turning);
    let mut reduced = bell(n, density, Some(part), turning);
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .expect("a thread pool");
    pool.install(|| {
        let (mut w, mut p) = (f64::MAX, f64::MAX);
        for _ in 0..9 {
            w = w.min(min_ms(|| whole.sim.step().unwrap(), 1));
            p = p.min(min_ms(|| reduced.sim.step().unwrap(), 1));
        }
        (w, p)
    })
}

/// One FFT round trip of a velocity component on `grid` (mirror axes or not).
enum RoundTrip {
    Periodic(PeriodicFft),
    Mirror(Box<MirrorFft>),
}

fn measure_parts(n: usize, run: &mut OblateBellRun, setup: f64, threads: usize) -> f64 {
    let reps = if n <= 32 { 9 } else { 5 };
    let step = min_ms(|| run.sim.step().unwrap(), reps);
    let mut power = solver::integrator::PowerIteration::new(&run.sim);
    let t_now = run.sim.time();
    let reestimate = min_ms(
        || {
            std::hint::black_box(power.omega_max(&mut run.sim, t_now, 8));
        },
        3.min(reps),
    );
    let grid = run.sim.grid().clone();
    let dt = run.sim.params().dt;
    let t = run.sim.time();
    let x = run.sim.positions().to_vec();
    let mut x_moved = x.clone();
    x_moved.iter_mut().for_each(|p| p[2] += 1e-9);

    let mut fft = if grid.has_mirror() {
        RoundTrip::Mirror(Box::new(MirrorFft::new(&grid)))
    } else {
        RoundTrip::Periodic(PeriodicFft::new(&grid))
    };
    let mut real = run.sim.fluid().velocity()[0].clone();
    let mut spec = match &fft {
        RoundTrip::Periodic(f) => f.zeros_spectrum(),
        RoundTrip::Mirror(f) => f.zeros_spectrum(),
    };
    let fft_round_trip = min_ms(
        || match &mut fft {
            RoundTrip::Periodic(f) => {
                f.forward(&mut real, &mut spec);
                f.inverse(&mut spec, &mut real);
            }
            RoundTrip::Mirror(f) => {
                f.forward(&mut real, &mut spec, Some(0));
                f.inverse(&mut spec, &mut real, Some(0));
            }
        },
        reps,
    );
    let mut fluid = FluidSolver::new(
        &grid,
        FluidParams::new(1.0, run.params.mu()).with_advection(run.params.convection),
    );
    fluid.set_velocity(run.sim.fluid().velocity().to_vec());
    let fluid_step = min_ms(|| fluid.step(dt), reps);

    let u = run.sim.fluid().velocity().to_vec();
    let steps_8 = 8 * run.steps_per_cycle();
    let body = run.sim.structure_mut();
    let mut nodal = vec![[0.0; 3]; x.len()];
    let fe_forces = min_ms(|| body.nodal_forces(t, &x, &mut nodal), reps);
    let mut flip = false;
    let placement = min_ms(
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
    let spread_ms = min_ms(|| spread(&grid, &points, &forces, &mut field), reps);
    let stencils_ms = min_ms(
        || {
            std::hint::black_box(solver::coupling::stencils_only(&grid, &points));
        },
        reps,
    );
    let mut spreader = solver::coupling::Spreader::new();
    let spreader_ms = min_ms(
        || spreader.spread(&grid, &points, &forces, &mut field),
        reps,
    );
    // Slabs across z, the order before the axis was chosen, as a baseline in the run.
    let mut z_spreader = solver::coupling::Spreader::new();
    z_spreader.force_axis(Some(2));
    let z_slabs_ms = min_ms(
        || z_spreader.spread(&grid, &points, &forces, &mut field),
        reps,
    );
    let mut values = vec![[0.0; 3]; points.len()];
    let interp_ms = min_ms(|| interpolate(&grid, &u, &points, &mut values), reps);
    let limits = GuardLimits::default();
    let check = min_ms(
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
        "\nh = L/{n}, grid {:?}, {threads} thread(s): {} tets, {} nodes, {} quadrature points (point density {}), dt {dt:.3e}, setup {setup:.1} s",
        grid.n(),
        body.mesh.cell_count(),
        body.mesh.node_count(),
        points.len(),
        run.params.point_density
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
    let per_point = |ms: f64| ms * 1e6 / (3 * points.len()) as f64;
    println!(
        "    spread             {:9.1} ms   ({:.1} ns per point and component)",
        parts.spread,
        per_point(parts.spread)
    );
    println!(
        "      in slab order    {:9.1} ms   ({:.1} ns per point and component; slabs across {}, {:.2}× faster than across z)",
        spreader_ms,
        per_point(spreader_ms),
        ["x", "y", "z"][spreader.axis()],
        z_slabs_ms / spreader_ms
    );
    println!(
        "      weights alone    {:9.1} ms   ({:.1} ns per point)",
        stencils_ms,
        stencils_ms * 1e6 / points.len() as f64
    );
    println!(
        "    interpolate ×2     {:9.1} ms   ({:.1} ns per point and component)",
        2.0 * parts.interpolate,
        per_point(parts.interpolate)
    );
    println!("    element check      {:9.1} ms", parts.check);
    println!(
        "  FFT floor (3 round trips) {:.1} ms: step / floor = {:.1}",
        3.0 * parts.fft_round_trip,
        step / (3.0 * parts.fft_round_trip)
    );
    println!(
        "  re-estimate of the step (8 power iterations) {reestimate:.1} ms = {:.1} steps",
        reestimate / step
    );
    println!("  8-cycle ch. 4 job (16 s): {steps_8} steps, projected {hours:.1} h on one core");
    step
}

criterion_group!(ch4, benches);

fn main() {
    ch4();
    Criterion::default().configure_from_args().final_summary();
    let sizes: Vec<usize> = std::env::var("JELLYBATCH_BENCH_SIZES")
        .ok()
        .map(|s| s.split(',').filter_map(|v| v.trim().parse().ok()).collect())
        .unwrap_or_else(|| vec![32]);
    let densities: Vec<f64> = std::env::var("JELLYBATCH_BENCH_DENSITY")
        .ok()
        .map(|s| s.split(',').filter_map(|v| v.trim().parse().ok()).collect())
        .unwrap_or_else(|| vec![2.0]);
    let turning = std::env::var("JELLYBATCH_BENCH_SCENE").is_ok_and(|s| s.trim() == "ch6");
    let symmetries: Vec<Option<Symmetry>> = std::env::var("JELLYBATCH_BENCH_SYMMETRY")
        .unwrap_or_else(|_| "none,quarter".into())
        .split(',')
        .map(|v| match v.trim() {
            "quarter" => Some(Symmetry::Quarter),
            "half" => Some(Symmetry::Half),
            "none" => Some(Symmetry::None),
            _ => None,
        })
        .collect();
    // Today's solid (the baseline), the volumetric term per through-thickness column
    // (k = 300), and TET10 with one dilatation per element.
    let solids: Vec<Solid> = std::env::var("JELLYBATCH_BENCH_SOLID")
        .unwrap_or_else(|_| "cell,column,tet10".into())
        .split(',')
        .filter_map(|v| match v.trim() {
            "cell" => Some(Solid::CELL),
            "column" => Some(Solid {
                name: "tet4, dilatation per column (k = 300)",
                dilatation: DilatationPatch::Column,
                cell_dilatation: 300.0,
                ..Solid::CELL
            }),
            "tet10" => Some(Solid {
                name: "tet10, one dilatation per element",
                element: Element::Quadratic,
                ..Solid::CELL
            }),
            _ => None,
        })
        .collect();
    for n in sizes {
        for &d in &densities {
            let mut by_solid = Vec::new();
            for &solid in &solids {
                let steps: Vec<(Option<Symmetry>, f64)> = symmetries
                    .iter()
                    .map(|&s| (s, measure(n, d, s, turning, solid)))
                    .collect();
                by_solid.push((solid, steps));
            }
            if let [(base, first), rest @ ..] = &by_solid[..] {
                for (solid, steps) in rest {
                    for ((s, a), (_, b)) in first.iter().zip(steps) {
                        println!(
                            "\nL/{n}, density {d}, box {s:?}: the step of {} is {:.2}× the step of {} (1 thread, same run)",
                            solid.name,
                            b / a,
                            base.name
                        );
                    }
                }
            }
            let Some((_, steps)) = by_solid.into_iter().next() else {
                continue;
            };
            if let Some(&(_, whole)) = steps.iter().find(|s| s.0 == Some(Symmetry::None)) {
                for (s, step) in steps.iter().filter(|s| s.0.is_some_and(|s| !s.is_none())) {
                    let s = s.expect("filtered");
                    println!(
                        "\nL/{n}, density {d}: the {s:?} box's step is {:.2}× faster than the whole box's (1 thread, same run)",
                        whole / step
                    );
                    let (w, p) = alternating(n, d, s, turning);
                    println!(
                        "L/{n}, density {d}, steps taken in turns: whole {w:.1} ms, {s:?} {p:.1} ms: {:.2}× faster",
                        w / p
                    );
                }
            }
        }
    }
}
