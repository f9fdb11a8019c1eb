//! Does the stable-step estimate change as the bell deforms? Steps the ch. 4 bell (or the
//! ch. 6 turning bell) at a safe fraction of the estimate and repeats the power-iteration
//! estimate at chosen times on the current, deformed configuration.
//! `cargo run --release -p solver --example bell_estimate_deformed -- 32 0.5 ch4 0.2 0.4 0.6 0.8`
use solver::scenes::oblate_bell::{OblateBell, OblateBellRun};

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let n: usize = args.get(1).and_then(|s| s.parse().ok()).unwrap_or(32);
    let frac: f64 = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(0.5);
    let turning = args.get(3).is_some_and(|s| s == "ch6");
    let times: Vec<f64> = args.iter().skip(4).filter_map(|s| s.parse().ok()).collect();
    let base = if turning {
        OblateBell::turning()
    } else {
        OblateBell {
            domain: [2.0, 2.0, 3.0],
            center: [1.0, 1.0, 1.0],
            ..Default::default()
        }
    };
    let p = OblateBell {
        cells_per_length: n,
        dt_fraction: frac,
        ..base
    };
    let mut run = OblateBellRun::new(&p).unwrap();
    let first = run.estimate.structural;
    println!(
        "L/{n}, dt {:.4e} ({frac} x the estimate {:.4e} taken at peak activation on the reference bell)",
        run.sim.params().dt,
        first
    );
    for t in times {
        while run.sim.time() < t - 1e-12 {
            if let Err(e) = run.sim.step() {
                println!("diverged at t = {:.4}: {e:?}", run.sim.time());
                return;
            }
        }
        let now = run.sim.time();
        let e = run.sim.estimate_dt_at(now, 0.0, 1.0);
        println!(
            "t {now:.3}: margin radius {:.3}, estimate on the current bell {:.4e} ({:.2} x the first)",
            run.sample().margin_radius,
            e.structural,
            e.structural / first
        );
    }
}
