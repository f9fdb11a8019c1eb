//! Mesh size against quadrature-point count for the ch. 4 bell in its reference shape:
//! `cargo run --release -p solver --example bell_points -- 32 1.0:2 1.0:4` (edge per h : layers).
use solver::scenes::oblate_bell::mesh::BellShape;
use solver::structure::fe::body::FeBody;
use solver::structure::fe::material::{Law, NeoHookean};
use solver::Grid;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let n: usize = args[1].parse().unwrap();
    let h = 1.0 / n as f64;
    let grid = Grid::new_3d([2 * n; 3], [2.0; 3]).unwrap();
    for e in &args[2..] {
        let (edge, layers) = e.split_once(':').unwrap_or((e, "2"));
        let shape = BellShape {
            edge_per_h: edge.parse().unwrap(),
            layers: layers.parse().unwrap(),
            ..Default::default()
        };
        let bell = shape.mesh(h).unwrap();
        let cells = bell.mesh.cell_count();
        let laws: Vec<Box<dyn Law<3>>> = vec![Box::new(NeoHookean {
            eta: vec![1.0; cells],
            kappa: 0.0,
            shear: Default::default(),
        })];
        let mut body = FeBody::new(bell.mesh, laws);
        let x: Vec<[f64; 3]> = bell
            .nodes
            .iter()
            .map(|p| [p[0] + 1.0, p[1] + 1.0, p[2] + 1.0])
            .collect();
        body.place_points(&grid, &x);
        let q = body.quadrature_points();
        println!(
            "L/{n} edge {e}: {cells} tets, {} nodes, {q} points ({:.1}/tet, {:.1} per (h/2)^3 of solid)",
            body.mesh.node_count(),
            q as f64 / cells as f64,
            q as f64 / (body.mesh.reference_volume() / (h / 2.0).powi(3))
        );
    }
}
