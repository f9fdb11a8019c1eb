//! Vorticity of the staggered (MAC) velocity and planar cuts of a finite-element body: what
//! a snapshot plot of a job draws (seed Figs. 3.4, 4.2: vorticity with the bell on top).

use crate::fluid::grid::Grid;
use crate::structure::fe::mesh::Mesh;

/// A 2D scalar field on a uniform lattice with the structure's outline, in the plane's own
/// coordinates `(a, b)` (`(x, y)` in 2D, `(x, z)` for a 3D slice).
#[derive(Clone, Debug, PartialEq)]
pub struct FieldSlice {
    /// Simulation time.
    pub t: f64,
    /// What the values are, e.g. `vorticity ω_z`.
    pub label: String,
    /// Lattice points along `a`.
    pub na: usize,
    /// Lattice points along `b`.
    pub nb: usize,
    /// Outer edges `[a0, a1, b0, b1]` of the lattice cells centred on the points.
    pub extent: [f64; 4],
    /// Row-major values, index `i + na * j`.
    pub values: Vec<f32>,
    /// The structure's outline as polylines in `(a, b)`.
    pub outline: Vec<Vec<[f64; 2]>>,
}

/// `ω = ∂v/∂x − ∂u/∂y` of a 2D MAC velocity at the cell corners `(i h_x, j h_y)`
/// (second-order, periodic): index `i + n_x j`.
pub fn vorticity_2d(grid: &Grid, u: &[Vec<f64>]) -> Vec<f64> {
    let [nx, ny, _] = grid.n();
    let h = grid.h();
    let mut w = vec![0.0; nx * ny];
    for j in 0..ny {
        let jm = (j + ny - 1) % ny;
        for i in 0..nx {
            let im = (i + nx - 1) % nx;
            let dv_dx = (u[1][grid.index(i, j, 0)] - u[1][grid.index(im, j, 0)]) / h[0];
            let du_dy = (u[0][grid.index(i, j, 0)] - u[0][grid.index(i, jm, 0)]) / h[1];
            w[i + nx * j] = dv_dx - du_dy;
        }
    }
    w
}

/// `ω_y = ∂u/∂z − ∂w/∂x` of a 3D MAC velocity on the plane `y = (j + ½) h_y`, at the
/// points `(i h_x, k h_z)` (second-order, periodic): index `i + n_x k`.
pub fn vorticity_y_plane(grid: &Grid, u: &[Vec<f64>], j: usize) -> Vec<f64> {
    let [nx, _, nz] = grid.n();
    let h = grid.h();
    let mut w = vec![0.0; nx * nz];
    for k in 0..nz {
        let km = (k + nz - 1) % nz;
        for i in 0..nx {
            // Across a mirror plane at x = 0, w is even: no x-difference there (and u,
            // odd, is zero on it).
            let im = if i == 0 && grid.mirror()[0] {
                0
            } else {
                (i + nx - 1) % nx
            };
            let du_dz = (u[0][grid.index(i, j, k)] - u[0][grid.index(i, j, km)]) / h[2];
            let dw_dx = (u[2][grid.index(i, j, k)] - u[2][grid.index(im, j, k)]) / h[0];
            w[i + nx * k] = du_dz - dw_dx;
        }
    }
    w
}

/// The plane index `j` of [`vorticity_y_plane`] nearest to `y`.
pub fn plane_index(grid: &Grid, y: f64) -> usize {
    let ny = grid.n()[1];
    let j = (y / grid.h()[1] - 0.5).round();
    (j.rem_euclid(ny as f64) as usize).min(ny - 1)
}

/// The cut of a tetrahedral body's boundary by the plane `y = y0`: one segment in `(x, z)`
/// per boundary triangle that the plane crosses. `facets` are the mesh's
/// [`Mesh::boundary_facets`] (computed once by the caller).
pub fn plane_cut(
    mesh: &Mesh<3>,
    facets: &[(u32, u8)],
    x: &[[f64; 3]],
    y0: f64,
) -> Vec<[[f64; 2]; 2]> {
    let mut out = Vec::new();
    for &(c, m) in facets {
        let v = mesh.cell(c as usize);
        let tri: Vec<[f64; 3]> = (0..4)
            .filter(|&k| k != m as usize)
            .map(|k| x[v[k] as usize])
            .collect();
        let mut pts: Vec<[f64; 2]> = Vec::with_capacity(2);
        for (a, b) in [(0, 1), (1, 2), (2, 0)] {
            let (da, db) = (tri[a][1] - y0, tri[b][1] - y0);
            if (da < 0.0) != (db < 0.0) {
                let s = da / (da - db);
                pts.push([
                    tri[a][0] + s * (tri[b][0] - tri[a][0]),
                    tri[a][2] + s * (tri[b][2] - tri[a][2]),
                ]);
            }
        }
        if pts.len() == 2 {
            out.push([pts[0], pts[1]]);
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    #[test]
    fn vorticity_of_a_shear_wave_converges_at_second_order() {
        // u = sin(2πy), v = sin(2πx): ω = 2π cos(2πx) − 2π cos(2πy).
        let err = |n: usize| {
            let g = Grid::new_2d(n, n, 1.0, 1.0).unwrap();
            let u = vec![
                g.sample(Some(0), |p| (2.0 * PI * p[1]).sin()),
                g.sample(Some(1), |p| (2.0 * PI * p[0]).sin()),
            ];
            let w = vorticity_2d(&g, &u);
            let h = 1.0 / n as f64;
            let mut e = 0.0f64;
            for j in 0..n {
                for i in 0..n {
                    let (x, y) = (i as f64 * h, j as f64 * h);
                    let exact = 2.0 * PI * ((2.0 * PI * x).cos() - (2.0 * PI * y).cos());
                    e = e.max((w[i + n * j] - exact).abs());
                }
            }
            e
        };
        let (e1, e2) = (err(32), err(64));
        let order = (e1 / e2).log2();
        assert!(
            e2 < 1e-2 && (1.9..2.1).contains(&order),
            "{e1} {e2} {order}"
        );
    }

    #[test]
    fn y_vorticity_of_a_3d_shear_is_exact_in_the_plane() {
        // u = sin(2πz), w = 0: ω_y = 2π cos(2πz), same at every y-plane.
        let n = 32;
        let g = Grid::new_3d([n, 8, n], [1.0, 0.25, 1.0]).unwrap();
        let u = vec![
            g.sample(Some(0), |p| (2.0 * PI * p[2]).sin()),
            g.zeros(),
            g.zeros(),
        ];
        let w = vorticity_y_plane(&g, &u, plane_index(&g, 0.1));
        let h = 1.0 / n as f64;
        let k = 5;
        let exact = 2.0 * PI * (2.0 * PI * k as f64 * h).cos();
        assert!((w[3 + n * k] - exact).abs() < 0.02 * 2.0 * PI);
        assert_eq!(plane_index(&g, 0.1), 3);
    }

    #[test]
    fn a_plane_through_a_cube_cuts_its_boundary_into_a_closed_square() {
        let (mesh, x) = crate::structure::fe::mesh::box_simplices([2, 2, 2], [1.0, 1.0, 1.0]);
        let facets = mesh.boundary_facets();
        let segs = plane_cut(&mesh, &facets, &x, 0.3);
        let perimeter: f64 = segs
            .iter()
            .map(|[a, b]| ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt())
            .sum();
        assert!((perimeter - 4.0).abs() < 1e-12, "{perimeter}");
    }
}
