//! Interpolation `R u`: the delta-weighted velocity at each marker, markers split over
//! threads in fixed chunks; in 3D through the offset kernels, compiled for AVX2 where the
//! processor has it.

use super::lattice::Lattice;
use super::simd::has_avx2;
use super::stencils::{ComponentStencil, MarkerStencil, Offsets3};
use crate::fluid::grid::Grid;

/// The delta-weighted value of one component at a marker: the x run of each row is
/// summed lane by lane (four independent sums, which vectorise), the lanes are weighted
/// last. The order is the same whether the run is contiguous or wraps.
///
/// # Safety
/// `field` plus every offset must lie in one component's array.
#[inline(always)]
#[allow(clippy::needless_range_loop)] // lanes index several arrays alike
unsafe fn interpolate_component(field: *const f64, s: ComponentStencil) -> f64 {
    let ComponentStencil {
        x,
        contiguous,
        y,
        z,
        w: [wx, wy, wz],
    } = s;
    let mut q = [0.0f64; 4];
    for e in 0..4 {
        let slab = field.add(z[e]);
        let mut p = [0.0f64; 4];
        for b in 0..4 {
            let row = slab.add(y[b]);
            let run: [f64; 4] = if contiguous {
                std::ptr::read_unaligned(row.add(x[0]) as *const [f64; 4])
            } else {
                [
                    *row.add(x[0]),
                    *row.add(x[1]),
                    *row.add(x[2]),
                    *row.add(x[3]),
                ]
            };
            for a in 0..4 {
                p[a] += run[a] * wy[b];
            }
        }
        for a in 0..4 {
            q[a] += p[a] * wz[e];
        }
    }
    (q[0] * wx[0] + q[1] * wx[1]) + (q[2] * wx[2] + q[3] * wx[3])
}

/// Interpolates one marker's velocity in 3D (see [`interpolate_component`]).
///
/// # Safety
/// `u[d]` must point to `n[0]·n[1]·n[2]` values.
#[inline(always)]
unsafe fn interpolate_point_3d(s: &Offsets3, u: [*const f64; 3], v: &mut [f64; 3]) {
    for d in 0..3 {
        v[d] = interpolate_component(u[d], s.component(d));
    }
}

/// Interpolates `u` at the 3D markers `points` into `out`. Inlined into
/// [`interpolate_markers`] and its AVX2 twin.
#[inline(always)]
fn interpolate_markers_body(
    lat: &Lattice,
    n: [usize; 3],
    u: &[Vec<f64>],
    points: &[[f64; 3]],
    out: &mut [[f64; 3]],
) {
    let cells = n[0] * n[1] * n[2];
    assert!(u.len() == 3 && u.iter().all(|c| c.len() == cells));
    let u: [*const f64; 3] = std::array::from_fn(|d| u[d].as_ptr());
    for (x, v) in points.iter().zip(out.iter_mut()) {
        // SAFETY: every component holds the grid (checked above), and the stencil's
        // indices are reduced modulo the grid.
        unsafe { interpolate_point_3d(&Offsets3::new(lat, x), u, v) };
    }
}

/// [`interpolate_markers_body`] compiled for AVX2.
///
/// # Safety
/// The processor must have AVX2.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn interpolate_markers_avx2(
    lat: &Lattice,
    n: [usize; 3],
    u: &[Vec<f64>],
    points: &[[f64; 3]],
    out: &mut [[f64; 3]],
) {
    interpolate_markers_body(lat, n, u, points, out)
}

/// Interpolates at the 3D markers (see [`interpolate_markers_body`]), on AVX2 where it
/// exists.
fn interpolate_markers(
    lat: &Lattice,
    n: [usize; 3],
    u: &[Vec<f64>],
    points: &[[f64; 3]],
    out: &mut [[f64; 3]],
) {
    #[cfg(target_arch = "x86_64")]
    if has_avx2() {
        // SAFETY: the processor has AVX2.
        return unsafe { interpolate_markers_avx2(lat, n, u, points, out) };
    }
    interpolate_markers_body(lat, n, u, points, out)
}

/// Markers per task of a parallel interpolation: below a few thousand the threads cost
/// more than they save (the fibres of ch. 3 have ~1000).
const PARALLEL_CHUNK: usize = 2048;

/// Writes `R u` at `points` into `out`: the delta-weighted velocity at each marker.
/// Markers are independent, so the work is split over rayon's threads (in chunks of
/// `PARALLEL_CHUNK`) with the same result for any number of them.
pub fn interpolate<const D: usize>(
    grid: &Grid,
    u: &[Vec<f64>],
    points: &[[f64; D]],
    out: &mut [[f64; D]],
) {
    use rayon::prelude::*;
    assert_eq!(grid.dim(), D);
    assert_eq!(points.len(), out.len());
    if points.len() > PARALLEL_CHUNK && rayon::current_num_threads() > 1 {
        points
            .par_chunks(PARALLEL_CHUNK)
            .zip(out.par_chunks_mut(PARALLEL_CHUNK))
            .for_each(|(p, o)| interpolate_serial(grid, u, p, o));
    } else {
        interpolate_serial(grid, u, points, out);
    }
}

fn interpolate_serial<const D: usize>(
    grid: &Grid,
    u: &[Vec<f64>],
    points: &[[f64; D]],
    out: &mut [[f64; D]],
) {
    let lat = Lattice::of(grid);
    let [nx, _, _] = grid.n();
    if D == 3 {
        let cells = grid.cells();
        assert!(u.len() == 3 && u.iter().all(|c| c.len() == cells));
        // SAFETY: D == 3, so `[f64; D]` is `[f64; 3]`.
        let points =
            unsafe { std::slice::from_raw_parts(points.as_ptr() as *const [f64; 3], points.len()) };
        // SAFETY: D == 3, so `[f64; D]` is `[f64; 3]`.
        let out =
            unsafe { std::slice::from_raw_parts_mut(out.as_mut_ptr() as *mut [f64; 3], out.len()) };
        interpolate_markers(&lat, grid.n(), u, points, out);
        return;
    }
    for (x, v) in points.iter().zip(out.iter_mut()) {
        let s = MarkerStencil::new(&lat, x);
        for d in 0..D {
            let lx = MarkerStencil::lattice(d, 0);
            let ly = MarkerStencil::lattice(d, 1);
            let (ix, wx) = (&s.idx[lx][0], &s.w[lx][0]);
            let (iy, wy) = (&s.idx[ly][1], &s.w[ly][1]);
            let field = &u[d];
            let mut acc = 0.0;
            for b in 0..4 {
                let row = iy[b] * nx;
                let mut r = 0.0;
                for a in 0..4 {
                    r += field[row + ix[a]] * wx[a];
                }
                acc += r * wy[b];
            }
            v[d] = acc;
        }
    }
}
