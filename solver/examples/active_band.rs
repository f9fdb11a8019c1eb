//! Volume of the bell's active band, `Σ_c V_c β(z_c)` with β at cell centroids, against
//! mesh resolution: `cargo run --release -p solver --example active_band`.
use solver::scenes::oblate_bell::OblateBell;

fn main() {
    let p = OblateBell::default();
    for n in [16usize, 32, 64, 128] {
        let bell = p.shape.mesh(1.0 / n as f64).unwrap();
        let m = &bell.mesh;
        let tip = -p.shape.d;
        let rules = solver::structure::fe::quadrature::Rules::new(3, 3);
        let (mut centroid, mut vertices, mut averaged) = (0.0, 0.0, 0.0);
        for c in 0..m.cell_count() {
            let v = m.cell(c);
            let z: Vec<f64> = v.iter().map(|&k| bell.nodes[k as usize][2] - tip).collect();
            let zc = z.iter().sum::<f64>() / 4.0;
            centroid += m.volume(c) * p.beta(zc);
            vertices += m.volume(c) * z.iter().map(|&z| p.beta(z)).sum::<f64>() / 4.0;
            let corners: [[f64; 3]; 4] = std::array::from_fn(|j| bell.nodes[v[j] as usize]);
            averaged += m.volume(c) * p.cell_beta(&corners, tip, &rules);
        }
        println!("L/{n}: active volume Σ V β: β at centroids {centroid:.4e}, at vertices {vertices:.4e}, cell average {averaged:.4e}");
    }
}
