//! The Lagrangian mobility of one fluid step: the dense matrix `M = J (Δt/ρ)(I − νΔt/2 L)⁻¹ P S`
//! that maps nodal forces spread at positions `X` to the velocity change the fluid step
//! gives those nodes.
//!
//! On the periodic grid every operator between spreading and interpolation is a
//! convolution, so the fluid's response to a unit force at one face — the lattice Green's
//! function `G^{dd'}` of component `d` to a force along `d'` — is tabulated once per step
//! size with one Fourier solve per `d'`. An entry of `M` is then the kernel weights of the
//! two nodes correlated through `G`:
//!
//! ```text
//! M_(a,d),(b,d') = Σ_i Σ_j w_a^d(i) G^{dd'}(i − j) w_b^{d'}(j) = Σ_k c_ab(k) G^{dd'}(m_a − m_b + k)
//! ```
//!
//! with `c_ab` the per-axis correlation of the two 4-point stencils (7 values an axis).
//! That is exact — the same numbers an FFT solve per column would give, to round-off — and
//! costs `7^D` table reads per entry instead of a Fourier solve per node.

use crate::coupling::delta::stencil;
use crate::fluid::grid::Grid;
use crate::fluid::FluidSolver;
use nalgebra::DMatrix;
use wide::f64x4;

/// The tabulated response of the fluid step to a unit nodal force at one face.
pub struct LatticeMobility<const D: usize> {
    n: [usize; 3],
    h: [f64; 3],
    /// `padded[d][e]`: component `d` of the velocity change for a unit force along `e`
    /// spread entirely onto the `e`-face with index 0, extended periodically by 7 points
    /// past the top of every axis so that a correlation reads 8 consecutive values (7
    /// used, the eighth weighted 0, which lets the row sums vectorise) without wrapping.
    padded: Vec<Vec<Vec<f64>>>,
    dt: f64,
}

/// First lattice index (unwrapped) and the 4 weights of a node along one axis, for the
/// lattice of velocity component `d` (faces along `d`, centres along the others).
#[inline(always)]
fn axis_stencil(x: f64, h: f64, on_faces: bool) -> (i64, [f64; 4]) {
    let shift = if on_faces { 0.0 } else { 0.5 };
    let (m, w) = stencil(x / h - shift);
    (m - 1, w)
}

impl<const D: usize> LatticeMobility<D> {
    /// Tabulates the response of `fluid`'s step of `dt` (one Fourier solve per component;
    /// the fluid's state is not touched).
    pub fn new(fluid: &mut FluidSolver, dt: f64) -> Self {
        let grid: Grid = fluid.grid().clone();
        assert_eq!(grid.dim(), D, "grid and mobility dimension differ");
        let inv_vol = 1.0 / grid.cell_volume();
        let mut green = Vec::with_capacity(D);
        for _ in 0..D {
            green.push(vec![Vec::new(); D]);
        }
        let mut field = grid.zeros_vector();
        for e in 0..D {
            for c in field.iter_mut() {
                c.iter_mut().for_each(|v| *v = 0.0);
            }
            field[e][0] = inv_vol;
            fluid.force_response(&mut field, dt);
            for (d, c) in field.iter().enumerate() {
                green[d][e] = c.clone();
            }
        }
        let n = grid.n();
        let pad = |t: &Vec<f64>| -> Vec<f64> {
            let p = [n[0] + 7, n[1] + 7, if D == 3 { n[2] + 7 } else { 1 }];
            let mut out = vec![0.0; p[0] * p[1] * p[2]];
            for k in 0..p[2] {
                for j in 0..p[1] {
                    for i in 0..p[0] {
                        let src = (i % n[0]) + n[0] * ((j % n[1]) + n[1] * (k % n[2]));
                        out[i + p[0] * (j + p[1] * k)] = t[src];
                    }
                }
            }
            out
        };
        let padded = green
            .iter()
            .map(|row| row.iter().map(pad).collect())
            .collect();
        LatticeMobility {
            n,
            h: grid.h(),
            padded,
            dt,
        }
    }

    /// The step size the table was made for.
    pub fn dt(&self) -> f64 {
        self.dt
    }

    /// Writes `M` at positions `x` into `out` (`D·N × D·N`, node-major: row `D q + d`).
    /// `M` is symmetric: each pair of nodes is computed once. `stencils` is work space of
    /// one entry per node.
    pub fn assemble(
        &self,
        x: &[[f64; D]],
        stencils: &mut Vec<NodeStencil<D>>,
        out: &mut DMatrix<f64>,
    ) {
        let nn = x.len();
        assert_eq!(out.nrows(), D * nn);
        assert_eq!(out.ncols(), D * nn);
        stencils.clear();
        stencils.extend(x.iter().map(|p| NodeStencil::new(p, &self.h)));
        let n = self.n;
        for a in 0..nn {
            let sa = &stencils[a];
            for b in a..nn {
                let sb = &stencils[b];
                // Per axis and pair of lattices (faces 0, centres 1): the correlation of the
                // two stencils and the table offset it starts at, wrapped once.
                let mut corr = [[[[0.0f64; 8]; 2]; 2]; 3];
                let mut base = [[[0usize; 2]; 2]; 3];
                for ax in 0..D {
                    for la in 0..2 {
                        for lb in 0..2 {
                            let (ma, wa) = sa.axis[ax][la];
                            let (mb, wb) = sb.axis[ax][lb];
                            base[ax][la][lb] = wrap(ma - mb - 3, n[ax] as i64);
                            let c = &mut corr[ax][la][lb];
                            for (r, &wr) in wb.iter().enumerate() {
                                for (p, &wp) in wa.iter().enumerate() {
                                    c[p + 3 - r] += wp * wr;
                                }
                            }
                        }
                    }
                }
                for d in 0..D {
                    for e in 0..D {
                        if a == b && e < d {
                            continue;
                        }
                        // Component d sits on faces along d, centres elsewhere.
                        let lat = |ax: usize, comp: usize| usize::from(ax != comp);
                        let v = self.correlate(
                            &self.padded[d][e],
                            std::array::from_fn(|ax| base[ax][lat(ax, d)][lat(ax, e)]),
                            std::array::from_fn(|ax| &corr[ax][lat(ax, d)][lat(ax, e)]),
                        );
                        out[(D * a + d, D * b + e)] = v;
                        out[(D * b + e, D * a + d)] = v;
                    }
                }
            }
        }
    }

    /// `Σ_k corr(k) table(base + k)` over the `7^D` offsets, on the padded table: rows
    /// of 8 along x are summed with their y (and z) weights first, then dotted with the
    /// x weights.
    #[inline(always)]
    fn correlate(&self, table: &[f64], base: [usize; D], corr: [&[f64; 8]; D]) -> f64 {
        let px = self.n[0] + 7;
        let py = self.n[1] + 7;
        let (mut lo, mut hi) = (f64x4::ZERO, f64x4::ZERO);
        let mut add_rows = |start: usize, weight: f64| {
            for (ky, cy) in corr[1][..7].iter().enumerate() {
                let s = start + ky * px;
                let w = f64x4::splat(weight * cy);
                let a: [f64; 4] = table[s..s + 4].try_into().expect("4 values");
                let b: [f64; 4] = table[s + 4..s + 8].try_into().expect("4 values");
                lo = w.mul_add(f64x4::from(a), lo);
                hi = w.mul_add(f64x4::from(b), hi);
            }
        };
        if D == 2 {
            add_rows(base[1] * px + base[0], 1.0);
        } else {
            for (kz, cz) in corr[D - 1][..7].iter().enumerate() {
                add_rows(((base[D - 1] + kz) * py + base[1]) * px + base[0], *cz);
            }
        }
        let cx: [f64; 8] = *corr[0];
        let x_lo = f64x4::from([cx[0], cx[1], cx[2], cx[3]]);
        let x_hi = f64x4::from([cx[4], cx[5], cx[6], cx[7]]);
        (lo * x_lo + hi * x_hi).reduce_add()
    }
}

/// `v mod n` in `0..n`, without a division for the common `−n ≤ v < 2n`.
#[inline(always)]
fn wrap(v: i64, n: i64) -> usize {
    let w = if v < 0 {
        v + n
    } else if v >= n {
        v - n
    } else {
        v
    };
    if (0..n).contains(&w) {
        w as usize
    } else {
        v.rem_euclid(n) as usize
    }
}

/// A node's kernel stencils: per axis, for the face lattice (0) and the centre lattice
/// (1), the first lattice index (unwrapped) and the 4 weights.
#[derive(Clone, Copy, Debug)]
pub struct NodeStencil<const D: usize> {
    axis: [[(i64, [f64; 4]); 2]; D],
}

impl<const D: usize> NodeStencil<D> {
    fn new(x: &[f64; D], h: &[f64; 3]) -> Self {
        NodeStencil {
            axis: std::array::from_fn(|ax| {
                [
                    axis_stencil(x[ax], h[ax], true),
                    axis_stencil(x[ax], h[ax], false),
                ]
            }),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::coupling::{interpolate, spread};
    use crate::FluidParams;

    /// Column `k` of `M` the slow way: spread a unit force, one Fourier solve, interpolate.
    fn column<const D: usize>(
        fluid: &mut FluidSolver,
        x: &[[f64; D]],
        k: usize,
        dt: f64,
    ) -> Vec<f64> {
        let grid = fluid.grid().clone();
        let mut forces = vec![[0.0; D]; x.len()];
        forces[k / D][k % D] = 1.0;
        let mut f = grid.zeros_vector();
        spread(&grid, x, &forces, &mut f);
        fluid.force_response(&mut f, dt);
        let mut v = vec![[0.0; D]; x.len()];
        interpolate(&grid, &f, x, &mut v);
        v.into_iter().flatten().collect()
    }

    fn check<const D: usize>(grid: Grid, x: Vec<[f64; D]>) {
        let mut fluid = FluidSolver::new(&grid, FluidParams::new(1.3, 0.02));
        let dt = 0.01;
        let mob = LatticeMobility::<D>::new(&mut fluid, dt);
        let mut m = DMatrix::zeros(D * x.len(), D * x.len());
        mob.assemble(&x, &mut Vec::new(), &mut m);
        let scale = m.amax();
        for k in 0..D * x.len() {
            let c = column(&mut fluid, &x, k, dt);
            for (r, v) in c.iter().enumerate() {
                assert!(
                    (m[(r, k)] - v).abs() < 1e-12 * scale,
                    "entry ({r}, {k}): table {} against solve {v}",
                    m[(r, k)]
                );
            }
        }
        // Spreading is the adjoint of interpolation and the response is symmetric
        // positive semi-definite, so M is too.
        let eig = m.symmetric_eigenvalues();
        assert!(
            eig.min() > -1e-12 * scale,
            "negative eigenvalue {}",
            eig.min()
        );
    }

    #[test]
    fn table_equals_a_fourier_solve_per_column_2d() {
        let grid = Grid::new_2d(24, 16, 1.5, 1.0).unwrap();
        // Nodes near each other, across the periodic seam and at a lattice point.
        let x = vec![
            [0.31, 0.52],
            [0.335, 0.49],
            [1.49, 0.02],
            [0.75, 0.5],
            [0.05, 0.97],
        ];
        check(grid, x);
    }

    #[test]
    fn table_equals_a_fourier_solve_per_column_3d() {
        let grid = Grid::new_3d([12, 10, 8], [1.2, 1.0, 0.8]).unwrap();
        let x = vec![[0.31, 0.52, 0.4], [0.335, 0.49, 0.43], [1.19, 0.02, 0.79]];
        check(grid, x);
    }
}
