//! How the ch. 6 turning bell (Table 6.1, v = 1, mirrored mesh) keeps its mirror plane
//! y = y_c: steps the bell at a fixed step and prints, every 0.1 time units, the whole
//! bell's mean node offset in y from the plane (zero by symmetry; a half box holds it at
//! zero) beside the sample's margin radius, apex, tilt and offset angle. Run a whole box
//! and a half box at the same step and compare their lines.
//! `cargo run --release -p solver --example turning_symmetry -- 24 0.003 6 none`
use solver::scenes::oblate_bell::{OblateBell, OblateBellRun, Symmetry};

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let n: usize = args.get(1).and_then(|s| s.parse().ok()).unwrap_or(16);
    let dt: f64 = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(0.004);
    let t_end: f64 = args.get(3).and_then(|s| s.parse().ok()).unwrap_or(6.0);
    let symmetry = match args.get(4).map(String::as_str) {
        Some("half") => Symmetry::Half,
        _ => Symmetry::None,
    };
    let base = OblateBell::turning();
    let p = OblateBell {
        cells_per_length: n,
        dt,
        symmetry,
        shape: solver::scenes::oblate_bell::mesh::BellShape {
            mirrored: true,
            ..base.shape.clone()
        },
        ..base
    };
    let mut run = OblateBellRun::new(&p).expect("valid parameters");
    let yc = p.center[1];
    let dt = run.sim.params().dt;
    let every = (0.1 / dt).round().max(1.0) as u64;
    println!("# dt {:e}", run.sim.params().dt);
    println!("t mean_y_offset margin_radius apex_z tilt_deg offset_deg");
    let mut k = 0u64;
    loop {
        if k.is_multiple_of(every) {
            let s = run.sample();
            let offset = {
                let x = run.whole_positions();
                let x: &[[f64; 3]] = &x;
                x.iter().map(|q| q[1] - yc).sum::<f64>() / x.len() as f64
            };
            println!(
                "{:.4} {offset:.6e} {:.15e} {:.15e} {:.15e} {:.15e}",
                s.t, s.margin_radius, s.apex_z, s.tilt_deg, s.offset_deg
            );
        }
        if run.sim.time() >= t_end - 0.5 * dt {
            break;
        }
        if let Err(e) = run.sim.step() {
            println!("stopped: {e:?}");
            break;
        }
        k += 1;
    }
}
