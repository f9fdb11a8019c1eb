//! The small built-in example: IBAMR's elastic ellipse relaxing toward a circle in a
//! periodic box of fluid, printed as a short time series and a summary.

use solver::integrator::{Simulation, StepParams};
use solver::observe::{enclosed_area, Recorder};
use solver::structure::fibre::{CurveSpec, FiberModel};
use solver::verify::ellipse_markers;
use solver::{FluidParams, Grid};
use std::process::ExitCode;
use std::time::Instant;

/// Runs the example on an `n` x `n` grid to `t_end` and prints its series and summary (as
/// JSON with `json`); bad input exits 2.
pub fn run(n: usize, t_end: f64, json: bool) -> ExitCode {
    let grid = match Grid::new_2d(n, n, 1.0, 1.0) {
        Ok(g) => g,
        Err(e) => {
            eprintln!("jellybatch example: --n: {e}");
            return ExitCode::from(2);
        }
    };
    if !(t_end.is_finite() && t_end > 0.0) {
        eprintln!("jellybatch example: --t-end must be positive, got {t_end}");
        return ExitCode::from(2);
    }
    let (a, b) = (0.35, 5.0 / 28.0);
    let markers = (2.0 * 1.7 * n as f64).ceil() as usize;
    let (x0, dq) = ellipse_markers(markers, a, b);
    let mut builder = FiberModel::builder();
    builder.curve(&x0, 0, &CurveSpec::closed(1.0, 0.0, dq), |_| 0.0);
    let model = builder.build(x0.len());
    let fluid = FluidParams::new(1.0, 0.01);
    let area0 = enclosed_area(&x0);
    let mut sim = Simulation::new(&grid, fluid, model, x0, StepParams::new(0.0));
    let estimate = sim.estimate_dt(2.0, 0.5);
    let steps = (t_end / (0.5 * estimate.limit())).ceil() as u64;
    let dt = t_end / steps as f64;
    sim.set_dt(dt);
    let every = (steps / 10).max(1);
    let mut rec = Recorder::new(every)
        .column("x_extent", |s: &Simulation<FiberModel, 2>| extent(s, 0))
        .column("y_extent", |s: &Simulation<FiberModel, 2>| extent(s, 1))
        .column("kinetic_energy", |s| s.fluid().kinetic_energy())
        .column("total_energy", |s| s.total_energy())
        .column("area", |s| enclosed_area(s.positions()));
    let start = Instant::now();
    let outcome = sim.run(steps, &mut [&mut rec]);
    let wall = start.elapsed().as_secs_f64();
    let area_change = (enclosed_area(sim.positions()) - area0) / area0;
    if json {
        let summary = serde_json::json!({
            "grid": n, "markers": markers, "dt": dt, "steps": sim.steps(),
            "t": sim.time(), "relative_area_change": area_change,
            "wall_seconds": wall, "ms_per_step": 1e3 * wall / sim.steps().max(1) as f64,
            "outcome": match &outcome { Ok(()) => serde_json::json!("completed"),
                Err(e) => serde_json::to_value(e).unwrap() },
            "series": { "header": rec.header(), "rows": rec.rows() },
        });
        println!("{}", serde_json::to_string_pretty(&summary).unwrap());
    } else {
        println!(
            "elastic ellipse in a periodic box: {n}x{n} grid, {markers} markers, dt = {dt:.3e}, {steps} steps"
        );
        println!(
            "{:>8} {:>10} {:>10} {:>13} {:>13} {:>10}",
            "t", "x extent", "y extent", "kinetic E", "total E", "area"
        );
        for r in rec.rows() {
            println!(
                "{:>8.4} {:>10.5} {:>10.5} {:>13.6e} {:>13.6e} {:>10.6}",
                r[0], r[2], r[3], r[4], r[5], r[6]
            );
        }
        println!(
            "relative area change {area_change:.3e}; {:.2} s wall, {:.3} ms/step",
            wall,
            1e3 * wall / sim.steps().max(1) as f64
        );
    }
    match outcome {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("jellybatch example: {e}");
            ExitCode::FAILURE
        }
    }
}

fn extent(s: &Simulation<FiberModel, 2>, d: usize) -> f64 {
    let (lo, hi) = s
        .positions()
        .iter()
        .fold((f64::MAX, f64::MIN), |(lo, hi), p| {
            (lo.min(p[d]), hi.max(p[d]))
        });
    hi - lo
}
