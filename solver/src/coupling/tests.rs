//! Spreading and interpolation against their definitions: totals, linear fields, the
//! plain loops bit for bit, thread-count independence, adjointness, the kernels.

use super::lattice::Lattice;
use super::stencils::MarkerStencil;
use super::{cell_order, interpolate, spread, Spreader};
use crate::coupling::delta::{stencil, Kernel};
use crate::fluid::grid::Grid;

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

/// Markers on a wavy sheet across a 3D box (crossing the periodic seams), in cell order,
/// with pseudo-random forces.
fn sheet(grid: &Grid, count: usize) -> (Vec<[f64; 3]>, Vec<[f64; 3]>) {
    let l = grid.len();
    let mut r = 0x2545_F491_4F6C_DD1Du64;
    let mut next = move || {
        r ^= r << 13;
        r ^= r >> 7;
        r ^= r << 17;
        (r >> 11) as f64 / (1u64 << 53) as f64
    };
    let mut pts: Vec<[f64; 3]> = (0..count)
        .map(|_| {
            let (u, v) = (next(), next());
            [
                u * l[0],
                (0.2 + 0.9 * v) * l[1],
                (0.1 + 1.1 * u * v + 0.05 * (7.0 * u).sin()) * l[2],
            ]
        })
        .collect();
    let order = cell_order(grid, &pts);
    pts = order.iter().map(|&q| pts[q as usize]).collect();
    let forces = (0..count)
        .map(|_| [next() - 0.5, next() - 0.5, next() - 0.5])
        .collect();
    (pts, forces)
}

fn pool(threads: usize) -> rayon::ThreadPool {
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap()
}

#[test]
fn slab_spreading_matches_plain_spreading_and_not_the_thread_count() {
    let grid = Grid::new_3d([12, 10, 40], [1.2, 1.0, 4.0]).unwrap();
    let (pts, forces) = sheet(&grid, 6000);
    let mut plain = grid.zeros_vector();
    spread(&grid, &pts, &forces, &mut plain);
    let by_slab = |threads| {
        let mut f = grid.zeros_vector();
        pool(threads).install(|| Spreader::new().spread(&grid, &pts, &forces, &mut f));
        f
    };
    let (one, two) = (by_slab(1), by_slab(2));
    let scale = plain.iter().flatten().fold(0.0f64, |m, v| m.max(v.abs()));
    for d in 0..3 {
        for (a, (b, c)) in plain[d].iter().zip(one[d].iter().zip(&two[d])) {
            assert_eq!(b.to_bits(), c.to_bits(), "1 and 2 threads differ");
            assert!((a - b).abs() <= 1e-13 * scale, "{a} vs {b}");
        }
        let total: f64 = one[d].iter().sum::<f64>() * grid.cell_volume();
        let exact: f64 = forces.iter().map(|f| f[d]).sum();
        assert!(
            (total - exact).abs() < 1e-11,
            "component {d}: {total} vs {exact}"
        );
    }
}

#[test]
fn slabs_go_across_the_axis_whose_fullest_slab_is_smallest() {
    // A thin disc (a bell's dome, in the large) piles its markers into one z slab but
    // spreads them across y; in a mirror box, markers a round-off outside the planes
    // must fall in the slab whose planes their folded stencils reach. Slabs across x,
    // never chosen here, are forced once to check them too.
    let base = Grid::new_3d([40, 36, 32], [4.0, 3.6, 3.2]).unwrap();
    for grid in [
        base.clone(),
        base.with_mirrors([true, true, false]).unwrap(),
    ] {
        let (mut pts, forces) = sheet(&grid, 8000);
        for (q, p) in pts.iter_mut().enumerate() {
            p[2] = 1.55 + 0.05 * (q as f64 * 0.37).sin();
            let off = -1e-15 * (q % 3) as f64;
            match q % 7 {
                0 => p[0] = off,
                1 => p[1] = off,
                2 => p[0] = 4.0 + off,
                3 => p[1] = 3.6 + off,
                _ => {}
            }
        }
        let mut plain = grid.zeros_vector();
        spread(&grid, &pts, &forces, &mut plain);
        let scale = plain.iter().flatten().fold(0.0f64, |m, v| m.max(v.abs()));
        for forced in [None, Some(0)] {
            let by_slab = |threads| {
                let mut f = grid.zeros_vector();
                let mut spreader = Spreader::new();
                spreader.force_axis(forced);
                pool(threads).install(|| spreader.spread(&grid, &pts, &forces, &mut f));
                (f, spreader.axis())
            };
            let ((one, axis_one), (two, axis_two)) = (by_slab(1), by_slab(2));
            let expected = forced.unwrap_or(1);
            assert_eq!((axis_one, axis_two), (expected, expected));
            for d in 0..3 {
                for (a, (b, c)) in plain[d].iter().zip(one[d].iter().zip(&two[d])) {
                    assert_eq!(b.to_bits(), c.to_bits(), "1 and 2 threads differ");
                    assert!((a - b).abs() <= 1e-13 * scale, "{a} vs {b}");
                }
            }
        }
    }
}

#[test]
fn parallel_interpolation_is_the_serial_one() {
    let grid = Grid::new_3d([12, 10, 40], [1.2, 1.0, 4.0]).unwrap();
    let (pts, _) = sheet(&grid, 9000);
    let u: Vec<Vec<f64>> = (0..3)
        .map(|d| {
            grid.sample(Some(d), |x| {
                (x[0] * 5.0).sin() + (x[1] * 6.0 + d as f64).cos() * (x[2] * 1.5).sin()
            })
        })
        .collect();
    let run = |threads| {
        let mut out = vec![[0.0; 3]; pts.len()];
        pool(threads).install(|| interpolate(&grid, &u, &pts, &mut out));
        out
    };
    let (one, two) = (run(1), run(2));
    assert!(one
        .iter()
        .flatten()
        .zip(two.iter().flatten())
        .all(|(a, b)| a.to_bits() == b.to_bits()));
    // Adjointness with the slab spreading, to round-off.
    let forces: Vec<[f64; 3]> = pts.iter().map(|p| [p[2], -p[0], 0.5]).collect();
    let mut f = grid.zeros_vector();
    Spreader::new().spread(&grid, &pts, &forces, &mut f);
    let euler: f64 = (0..3)
        .map(|d| f[d].iter().zip(&u[d]).map(|(a, b)| a * b).sum::<f64>())
        .sum::<f64>()
        * grid.cell_volume();
    let lagrange: f64 = forces
        .iter()
        .zip(&one)
        .map(|(a, b)| a[0] * b[0] + a[1] * b[1] + a[2] * b[2])
        .sum();
    assert!((euler - lagrange).abs() < 1e-10 * lagrange.abs().max(1.0));
}

#[test]
fn the_3d_stencil_is_the_1d_one() {
    let grid = Grid::new_3d([16, 12, 20], [1.0, 0.75, 1.25]).unwrap();
    let lat = Lattice::of(&grid);
    for k in 0..200 {
        let x = [
            -0.3 + 0.0171 * k as f64,
            0.7 - 0.0093 * k as f64,
            0.011 * k as f64 + 1e-3,
        ];
        let s = MarkerStencil::new_3d(&lat, &x);
        let h = grid.h();
        let n = grid.n();
        for a in 0..3 {
            for (lattice, shift) in [(0usize, 0.0f64), (1, 0.5)] {
                let (m, w) = stencil(x[a] / h[a] - shift);
                for b in 0..4 {
                    assert!((s.w[lattice][a][b] - w[b]).abs() < 1e-14);
                    let i = (m - 1 + b as i64).rem_euclid(n[a] as i64) as usize;
                    assert_eq!(s.idx[lattice][a][b], i);
                }
            }
        }
    }
}

/// The 3D kernels written plainly, from the index and weight arrays, in the order the
/// fast loops use.
fn plain_3d(
    grid: &Grid,
    pts: &[[f64; 3]],
    forces: &[[f64; 3]],
    u: &[Vec<f64>],
) -> (Vec<Vec<f64>>, Vec<[f64; 3]>) {
    let lat = Lattice::of(grid);
    let [nx, ny, _] = grid.n();
    let at = |i: usize, j: usize, k: usize| (k * ny + j) * nx + i;
    let mut f = grid.zeros_vector();
    let mut v = vec![[0.0; 3]; pts.len()];
    let inv_vol = 1.0 / grid.cell_volume();
    for (q, x) in pts.iter().enumerate() {
        let s = MarkerStencil::new_3d(&lat, x);
        for d in 0..3 {
            let l = |a: usize| MarkerStencil::lattice(d, a);
            let (ix, iy, iz) = (&s.idx[l(0)][0], &s.idx[l(1)][1], &s.idx[l(2)][2]);
            let (wx, wy, wz) = (&s.w[l(0)][0], &s.w[l(1)][1], &s.w[l(2)][2]);
            let fd = forces[q][d] * inv_vol;
            let mut acc = [0.0f64; 4];
            for e in 0..4 {
                let mut p = [0.0f64; 4];
                for b in 0..4 {
                    let c = fd * wz[e] * wy[b];
                    for a in 0..4 {
                        f[d][at(ix[a], iy[b], iz[e])] += c * wx[a];
                        p[a] += u[d][at(ix[a], iy[b], iz[e])] * wy[b];
                    }
                }
                for a in 0..4 {
                    acc[a] += p[a] * wz[e];
                }
            }
            v[q][d] = (acc[0] * wx[0] + acc[1] * wx[1]) + (acc[2] * wx[2] + acc[3] * wx[3]);
        }
    }
    (f, v)
}

#[test]
fn the_3d_kernels_are_the_plain_loops_bit_for_bit() {
    let periodic = Grid::new_3d([12, 10, 40], [1.2, 1.0, 4.0]).unwrap();
    let quarter = periodic.clone().with_mirrors([true, true, false]).unwrap();
    for grid in [periodic, quarter] {
        // The sheet crosses the periodic seams and, in the mirror box, both planes.
        let (pts, forces) = sheet(&grid, 5000);
        let u: Vec<Vec<f64>> = (0..3)
            .map(|d| {
                grid.sample(Some(d), |x| {
                    (x[0] * 5.0 + d as f64).sin() * (x[1] * 3.0).cos() + x[2]
                })
            })
            .collect();
        let (f_plain, v_plain) = plain_3d(&grid, &pts, &forces, &u);
        let mut f = grid.zeros_vector();
        spread(&grid, &pts, &forces, &mut f);
        let mut v = vec![[0.0; 3]; pts.len()];
        interpolate(&grid, &u, &pts, &mut v);
        for d in 0..3 {
            assert!(f[d]
                .iter()
                .zip(&f_plain[d])
                .all(|(a, b)| a.to_bits() == b.to_bits()));
        }
        assert!(v
            .iter()
            .flatten()
            .zip(v_plain.iter().flatten())
            .all(|(a, b)| a.to_bits() == b.to_bits()));
        // The mirror box folds stencils: the test must have reached some.
        let lat = Lattice::of(&grid);
        let crossing = pts
            .iter()
            .filter(|x| {
                let s = MarkerStencil::new_3d(&lat, x);
                (0..2).any(|l| s.idx[l][0][3] != s.idx[l][0][0] + 3)
            })
            .count();
        assert!(crossing > 100, "{crossing} markers off the fast x path");
    }
}

#[test]
fn cell_order_sorts_by_cell() {
    let grid = Grid::new_2d(4, 4, 1.0, 1.0).unwrap();
    let pts = [[0.9, 0.9], [0.1, 0.1], [0.6, 0.1], [0.1, 0.6]];
    assert_eq!(cell_order(&grid, &pts), vec![1, 2, 3, 0]);
}

/// The MAC curl of a pseudo-random edge potential: discretely divergence-free to
/// round-off, and rough at the grid scale (what a shell's force makes of a flow).
fn discrete_curl(grid: &Grid) -> Vec<Vec<f64>> {
    let n = grid.n();
    let h = grid.h();
    let mut seed = 12345u64;
    let mut rnd = move || {
        seed = seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (seed >> 11) as f64 / (1u64 << 53) as f64 - 0.5
    };
    let psi: Vec<Vec<f64>> = (0..3)
        .map(|_| (0..grid.cells()).map(|_| rnd()).collect())
        .collect();
    let at = |c: usize, i: i64, j: i64, k: i64| {
        let w = |v: i64, m: usize| v.rem_euclid(m as i64) as usize;
        psi[c][grid.index(w(i, n[0]), w(j, n[1]), w(k, n[2]))]
    };
    let mut u = grid.zeros_vector();
    for k in 0..n[2] as i64 {
        for j in 0..n[1] as i64 {
            for i in 0..n[0] as i64 {
                let q = grid.index(i as usize, j as usize, k as usize);
                u[0][q] = (at(2, i, j + 1, k) - at(2, i, j, k)) / h[1]
                    - (at(1, i, j, k + 1) - at(1, i, j, k)) / h[2];
                u[1][q] = (at(0, i, j, k + 1) - at(0, i, j, k)) / h[2]
                    - (at(2, i + 1, j, k) - at(2, i, j, k)) / h[0];
                u[2][q] = (at(1, i + 1, j, k) - at(1, i, j, k)) / h[0]
                    - (at(0, i, j + 1, k) - at(0, i, j, k)) / h[1];
            }
        }
    }
    u
}

#[test]
fn the_composite_bspline_kernel_interpolates_a_divergence_free_field_and_ib4_does_not() {
    let base = Grid::new_3d([8, 10, 12], [1.0, 1.25, 1.5]).unwrap();
    let u = discrete_curl(&base);
    // The continuum divergence of the interpolated field, by central differences,
    // relative to its gradient's size.
    let divergence = |grid: &Grid, x: [f64; 3]| {
        let e = 1e-5;
        let (mut div, mut scale) = (0.0, 0.0f64);
        for a in 0..3 {
            let (mut p, mut m) = (x, x);
            p[a] += e;
            m[a] -= e;
            let mut out = [[0.0; 3]; 2];
            interpolate(grid, &u, &[p, m], &mut out);
            for d in 0..3 {
                let g = (out[0][d] - out[1][d]) / (2.0 * e);
                scale = scale.max(g.abs());
                if d == a {
                    div += g;
                }
            }
        }
        (div / scale).abs()
    };
    let bspline = base.clone().with_kernel(Kernel::CompositeBspline).unwrap();
    let (mut worst_b, mut worst_ib4) = (0.0f64, 0.0f64);
    for s in 0..40 {
        let f = s as f64 / 40.0;
        // Points across the box and its periodic seams.
        let x = [
            0.97 * f + 0.013,
            (0.61 + 1.7 * f) % 1.25,
            (0.05 + 2.9 * f) % 1.5,
        ];
        worst_b = worst_b.max(divergence(&bspline, x));
        worst_ib4 = worst_ib4.max(divergence(&base, x));
    }
    eprintln!("relative divergence: composite B-spline {worst_b:.1e}, ib4 {worst_ib4:.1e}");
    assert!(worst_b < 1e-6, "composite B-spline: {worst_b}");
    assert!(worst_ib4 > 1e-2, "ib4: {worst_ib4}");
    // The B-spline kernel still spreads a unit force to unit total, component by
    // component (both splines sum to one).
    let mut f = bspline.zeros_vector();
    spread(&bspline, &[[0.01, 1.2, 0.7]], &[[1.0, -2.0, 0.5]], &mut f);
    let vol = bspline.cell_volume();
    for (d, want) in [1.0, -2.0, 0.5].iter().enumerate() {
        assert!((f[d].iter().sum::<f64>() * vol - want).abs() < 1e-13);
    }
}
