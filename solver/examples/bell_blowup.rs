//! Where an L/32 bell run first goes wrong: steps the ch. 4 bell at the estimated step
//! and, every few steps, prints the largest fluid speed, where it is, and the nearest
//! node (its reference height above the margin tip and its layer radius).
//! `cargo run --release -p solver --example bell_blowup -- 32 1.0`
use solver::scenes::oblate_bell::{OblateBell, OblateBellRun};

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let n: usize = args.get(1).and_then(|s| s.parse().ok()).unwrap_or(32);
    let frac: f64 = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(1.0);
    let p = OblateBell {
        cells_per_length: n,
        domain: [2.0, 2.0, 3.0],
        center: [1.0, 1.0, 1.0],
        dt_fraction: frac,
        ..Default::default()
    };
    let mut run = OblateBellRun::new(&p).unwrap();
    let grid = run.sim.grid().clone();
    let h = grid.h()[0];
    for k in 0..400 {
        let res = run.sim.step();
        if k % 5 == 0 || res.is_err() {
            let u = run.sim.fluid().velocity();
            let mut best = (0.0, 0, 0);
            for (d, c) in u.iter().enumerate() {
                for (i, v) in c.iter().enumerate() {
                    if v.abs() > best.0 {
                        best = (v.abs(), d, i);
                    }
                }
            }
            let [nx, ny, _] = grid.n();
            let (i, j, l) = (best.2 % nx, (best.2 / nx) % ny, best.2 / (nx * ny));
            let pos = [i as f64 * h, j as f64 * h, l as f64 * h];
            let x = run.sim.positions();
            let (node, dist) = x
                .iter()
                .enumerate()
                .map(|(q, y)| {
                    (
                        q,
                        ((y[0] - pos[0]).powi(2)
                            + (y[1] - pos[1]).powi(2)
                            + (y[2] - pos[2]).powi(2))
                        .sqrt(),
                    )
                })
                .min_by(|a, b| a.1.total_cmp(&b.1))
                .unwrap();
            let r = run.nodes.reference[node];
            println!(
                "step {k} t {:.3}: max |u| {:.3} (comp {}) at {:?}; nearest node {node} at {:.3} h, reference z above tip {:.4}, r {:.4}; radius {:.3}",
                run.sim.time(), best.0, best.1, pos.map(|v| (v * 100.0).round() / 100.0), dist / h,
                r[2] + p.shape.d, (r[0] * r[0] + r[1] * r[1]).sqrt(), run.sample().margin_radius
            );
        }
        if let Err(e) = res {
            println!("{e:?}");
            break;
        }
    }
}
