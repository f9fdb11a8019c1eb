//! A time step allocates nothing: fluid, spreading, interpolation, forces and guard all
//! work in buffers made at construction (IBFE: after the first steps size them).

use solver::integrator::{Coupling, ImplicitSettings, PowerIteration, Simulation, StepParams};
use solver::scenes::oblate_bell::{OblateBell, OblateBellRun};
use solver::structure::fibre::{CurveSpec, FiberModel, PairForce, Waveform};
use solver::verify::ellipse_markers;
use solver::{FluidParams, FluidSolver, Grid};
use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::sync::atomic::{AtomicUsize, Ordering};

struct Counting;
static ALLOCS: AtomicUsize = AtomicUsize::new(0);

thread_local! {
    /// Whether this thread's allocations count: the test's own thread and the workers of
    /// the pool it builds, not the harness's or any other thread of the process (they
    /// allocated now and then while the steps ran, 2–4 times in one run in a dozen).
    static COUNTED: Cell<bool> = const { Cell::new(false) };
}

fn counted() -> bool {
    COUNTED.try_with(|c| c.get()).unwrap_or(false)
}

fn count_this_thread() {
    COUNTED.with(|c| c.set(true));
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        if counted() {
            ALLOCS.fetch_add(1, Ordering::Relaxed);
        }
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        if counted() {
            ALLOCS.fetch_add(1, Ordering::Relaxed);
        }
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

// One test per binary: the counter is global.
#[test]
fn steps_do_not_allocate() {
    count_this_thread();
    let grid = Grid::new_2d(64, 32, 2.0, 1.0).unwrap();
    let (x0, dq) = ellipse_markers(200, 0.3, 0.2);
    let x0: Vec<[f64; 2]> = x0.iter().map(|p| [p[0] + 0.5, p[1]]).collect();
    let mut b = FiberModel::builder();
    b.curve(&x0, 0, &CurveSpec::closed(1.0, 1e-4, dq), |l| 0.9 * l);
    b.target(0, 10.0, dq, x0[0]);
    b.external(Box::new(PairForce {
        pairs: vec![(10, 90, dq)],
        waveform: Waveform::Sine {
            amplitude: 1.0,
            frequency: 1.0,
            phase: 0.0,
        },
    }));
    let model = b.build(x0.len());
    let fluid = FluidParams::new(1.0, 0.01);
    let mut sim = Simulation::new(&grid, fluid.clone(), model, x0, StepParams::new(1e-3));
    sim.step().unwrap();
    let before = ALLOCS.load(Ordering::Relaxed);
    for _ in 0..20 {
        sim.step().unwrap();
    }
    let ib_allocs = ALLOCS.load(Ordering::Relaxed) - before;

    // The implicit coupling: mobility, stiffness, Newton, FGMRES and the block
    // preconditioner work in space made when the coupling is set (the mobility's table
    // on the first step).
    sim.set_coupling(Coupling::Implicit, ImplicitSettings::default())
        .unwrap();
    sim.set_dt(4e-3);
    sim.step().unwrap();
    let before = ALLOCS.load(Ordering::Relaxed);
    for _ in 0..5 {
        sim.step().unwrap();
    }
    let implicit_allocs = ALLOCS.load(Ordering::Relaxed) - before;
    assert!(sim.implicit_stats().unwrap().krylov > 0);
    assert_eq!(
        implicit_allocs, 0,
        "implicit 2D IB steps allocated {implicit_allocs} times"
    );

    // The IBFE bell: nodal forces, point placement, spreading, interpolation, active
    // tension and the element check all reuse their buffers once the point count settles.
    let p = OblateBell {
        cells_per_length: 8,
        domain: [2.0, 2.0, 2.0],
        center: [1.0, 1.0, 1.0],
        ..Default::default()
    };
    assert_eq!(ib_allocs, 0, "2D IB steps allocated {ib_allocs} times");
    // On two threads (spreading by slabs, interpolation, placement and the FFT passes
    // shared out), whatever this machine has.
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(2)
        .start_handler(|_| count_this_thread())
        .build()
        .unwrap();
    pool.install(|| bell_allocations(&p));
}

/// Jobs run inside their own pool (`jellybatch run-one`, `simulate`): from outside one,
/// rayon queues each parallel call through a global injector that allocates as it grows.
fn bell_allocations(p: &OblateBell) {
    let grid3 = Grid::new_3d([16, 12, 8], [1.0, 1.0, 1.0]).unwrap();
    let mut fluid3 = FluidSolver::new(&grid3, FluidParams::new(1.0, 0.01));
    fluid3.enable_pressure();
    fluid3.step(1e-3);
    // Two windows of steps: an allocation in the loop shows in both, a one-time one of
    // a worker's lazily made state (when it first runs depends on timing) in at most one.
    let mut windows = [0usize; 2];
    for w in &mut windows {
        let before = ALLOCS.load(Ordering::Relaxed);
        for _ in 0..5 {
            fluid3.step(1e-3);
        }
        *w = ALLOCS.load(Ordering::Relaxed) - before;
    }
    assert!(
        windows.contains(&0) && windows.iter().sum::<usize>() <= 4,
        "3D fluid steps allocated {windows:?} times in two windows of 5 steps"
    );
    let mut bell = OblateBellRun::new(p).unwrap();
    for _ in 0..3 {
        bell.sim.step().unwrap();
    }
    let before = ALLOCS.load(Ordering::Relaxed);
    for _ in 0..10 {
        bell.sim.step().unwrap();
    }
    let fe_allocs = ALLOCS.load(Ordering::Relaxed) - before;
    // The warm re-estimate of an adaptive step runs inside the step loop too.
    let mut power = PowerIteration::new(&bell.sim);
    power.omega_max(&mut bell.sim, 0.3, 2);
    let before = ALLOCS.load(Ordering::Relaxed);
    let omega = power.omega_max(&mut bell.sim, 0.3, 8);
    let estimate_allocs = ALLOCS.load(Ordering::Relaxed) - before;
    assert!(omega > 0.0);
    assert_eq!(
        estimate_allocs, 0,
        "the warm re-estimate allocated {estimate_allocs} times"
    );
    assert_eq!(fe_allocs, 0, "IBFE bell steps allocated {fe_allocs} times");
}
