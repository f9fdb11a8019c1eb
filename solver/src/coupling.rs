//! Force spreading and velocity interpolation on the staggered grid (seed eqs. 2.2.19–2.2.23).
//!
//! Both use the same tensor-product four-point weights, evaluated per velocity component at
//! that component's staggered lattice, so that with nodal forces `F_q` (force, not force
//! density: `F_q = F(q) Δq`)
//!
//! ```text
//! Σ_faces (S F) · u  h^d  =  Σ_q F_q · (R u)_q
//! ```
//!
//! holds to round-off: spreading is exactly the adjoint of interpolation, which is what
//! makes the coupling conserve energy.
//!
//! Markers are visited in the order given. Keep them in an order that walks the grid
//! locally (along a fibre, or by cell, see [`cell_order`]): random order costs ~3× in 3D.

use crate::delta::stencil;
use crate::grid::Grid;

/// Indices and weights of the 4 lattice points per axis that a marker touches, for the
/// face lattice (offset 0) and the centre lattice (offset ½) of every axis.
struct MarkerStencil {
    idx: [[[usize; 4]; 3]; 2],
    w: [[[f64; 4]; 3]; 2],
}

impl MarkerStencil {
    #[inline(always)]
    fn new<const D: usize>(grid: &Grid, x: &[f64; D]) -> Self {
        let n = grid.n();
        let h = grid.h();
        let mut s = MarkerStencil {
            idx: [[[0; 4]; 3]; 2],
            w: [[[0.0; 4]; 3]; 2],
        };
        for a in 0..D {
            for (lattice, shift) in [(0usize, 0.0f64), (1, 0.5)] {
                let (m, w) = stencil(x[a] / h[a] - shift);
                let na = n[a] as i64;
                let first = (m - 1).rem_euclid(na);
                for b in 0..4 {
                    let mut v = first + b as i64;
                    if v >= na {
                        v -= na;
                    }
                    s.idx[lattice][a][b] = v as usize;
                }
                s.w[lattice][a] = w;
            }
        }
        s
    }

    /// Lattice choice for component `d` along axis `a`: faces along `d`, centres elsewhere.
    #[inline(always)]
    fn lattice(d: usize, a: usize) -> usize {
        usize::from(d != a)
    }
}

/// Adds `S F` to the staggered force field `f` (one array per component): each marker's
/// force `forces[q]` (a force, not a density) is spread at `points[q]`.
pub fn spread<const D: usize>(
    grid: &Grid,
    points: &[[f64; D]],
    forces: &[[f64; D]],
    f: &mut [Vec<f64>],
) {
    assert_eq!(grid.dim(), D);
    assert_eq!(points.len(), forces.len());
    let [nx, ny, _] = grid.n();
    let inv_vol = 1.0 / grid.cell_volume();
    for (x, force) in points.iter().zip(forces) {
        let s = MarkerStencil::new(grid, x);
        for d in 0..D {
            let fd = force[d] * inv_vol;
            let lx = MarkerStencil::lattice(d, 0);
            let ly = MarkerStencil::lattice(d, 1);
            let (ix, wx) = (&s.idx[lx][0], &s.w[lx][0]);
            let (iy, wy) = (&s.idx[ly][1], &s.w[ly][1]);
            let out = &mut f[d];
            if D == 2 {
                for b in 0..4 {
                    let row = iy[b] * nx;
                    let c = fd * wy[b];
                    for a in 0..4 {
                        out[row + ix[a]] += c * wx[a];
                    }
                }
            } else {
                let lz = MarkerStencil::lattice(d, 2);
                let (iz, wz) = (&s.idx[lz][2], &s.w[lz][2]);
                for e in 0..4 {
                    let cz = fd * wz[e];
                    let slab = iz[e] * ny;
                    for b in 0..4 {
                        let row = (slab + iy[b]) * nx;
                        let c = cz * wy[b];
                        for a in 0..4 {
                            out[row + ix[a]] += c * wx[a];
                        }
                    }
                }
            }
        }
    }
}

/// Writes `R u` at `points` into `out`: the delta-weighted velocity at each marker.
pub fn interpolate<const D: usize>(
    grid: &Grid,
    u: &[Vec<f64>],
    points: &[[f64; D]],
    out: &mut [[f64; D]],
) {
    assert_eq!(grid.dim(), D);
    assert_eq!(points.len(), out.len());
    let [nx, ny, _] = grid.n();
    for (x, v) in points.iter().zip(out.iter_mut()) {
        let s = MarkerStencil::new(grid, x);
        for d in 0..D {
            let lx = MarkerStencil::lattice(d, 0);
            let ly = MarkerStencil::lattice(d, 1);
            let (ix, wx) = (&s.idx[lx][0], &s.w[lx][0]);
            let (iy, wy) = (&s.idx[ly][1], &s.w[ly][1]);
            let field = &u[d];
            let mut acc = 0.0;
            if D == 2 {
                for b in 0..4 {
                    let row = iy[b] * nx;
                    let mut r = 0.0;
                    for a in 0..4 {
                        r += field[row + ix[a]] * wx[a];
                    }
                    acc += r * wy[b];
                }
            } else {
                let lz = MarkerStencil::lattice(d, 2);
                let (iz, wz) = (&s.idx[lz][2], &s.w[lz][2]);
                for e in 0..4 {
                    let slab = iz[e] * ny;
                    let mut p = 0.0;
                    for b in 0..4 {
                        let row = (slab + iy[b]) * nx;
                        let mut r = 0.0;
                        for a in 0..4 {
                            r += field[row + ix[a]] * wx[a];
                        }
                        p += r * wy[b];
                    }
                    acc += p * wz[e];
                }
            }
            v[d] = acc;
        }
    }
}

/// A permutation that visits `points` cell by cell (z slowest, x fastest), for structures
/// whose own order does not follow the grid.
pub fn cell_order<const D: usize>(grid: &Grid, points: &[[f64; D]]) -> Vec<u32> {
    let n = grid.n();
    let h = grid.h();
    let key = |x: &[f64; D]| {
        let mut k = 0usize;
        for a in (0..D).rev() {
            let c = (x[a] / h[a]).floor().rem_euclid(n[a] as f64) as usize;
            k = k * n[a] + c;
        }
        k
    };
    let mut order: Vec<u32> = (0..points.len() as u32).collect();
    order.sort_by_key(|&q| key(&points[q as usize]));
    order
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn spread_total_equals_force_and_is_periodic() {
        let grid = Grid::new_2d(8, 12, 1.0, 1.5).unwrap();
        let mut f = grid.zeros_vector();
        // A marker near the corner touches lattice points across both periodic seams.
        spread(&grid, &[[0.01, 1.49]], &[[1.0, -2.0]], &mut f);
        let vol = grid.cell_volume();
        let tot: Vec<f64> = f.iter().map(|c| c.iter().sum::<f64>() * vol).collect();
        assert!((tot[0] - 1.0).abs() < 1e-14 && (tot[1] + 2.0).abs() < 1e-14);
    }

    #[test]
    fn interpolation_reproduces_linear_fields_locally() {
        // The four-point kernel has zero first moment: linear fields are exact away from seams.
        let grid = Grid::new_3d([16, 16, 16], [1.0, 1.0, 1.0]).unwrap();
        let u: Vec<Vec<f64>> = (0..3)
            .map(|d| grid.sample(Some(d), |x| 1.0 + x[0] + 2.0 * x[1] - x[2] + d as f64))
            .collect();
        let p = [[0.43, 0.51, 0.47]];
        let mut out = [[0.0; 3]];
        interpolate(&grid, &u, &p, &mut out);
        for d in 0..3 {
            let exact = 1.0 + 0.43 + 2.0 * 0.51 - 0.47 + d as f64;
            assert!((out[0][d] - exact).abs() < 1e-13);
        }
    }

    #[test]
    fn cell_order_sorts_by_cell() {
        let grid = Grid::new_2d(4, 4, 1.0, 1.0).unwrap();
        let pts = [[0.9, 0.9], [0.1, 0.1], [0.6, 0.1], [0.1, 0.6]];
        assert_eq!(cell_order(&grid, &pts), vec![1, 2, 3, 0]);
    }
}
