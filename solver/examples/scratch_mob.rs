use solver::mobility::LatticeMobility;
use solver::scenes::prolate_bell::{BellRun, Mode, ProlateBell};
fn main() {
    let p = ProlateBell::default();
    let mut r = BellRun::new(&p, Mode::Driven, 1.0).unwrap();
    let x = r.sim.positions().to_vec();
    let mob = LatticeMobility::<2>::new(r.sim.fluid_mut(), 3e-3);
    let n = 2 * x.len();
    let mut m = nalgebra::DMatrix::zeros(n, n);
    let mut st = Vec::new();
    let t = std::time::Instant::now();
    for _ in 0..20 {
        mob.assemble(&x, &mut st, &mut m);
    }
    println!("assemble {:.2} ms", t.elapsed().as_secs_f64() * 1e3 / 20.0);
}
