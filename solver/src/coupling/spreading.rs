//! Spreading `S F`: each marker's force onto the staggered force field, in list order; in
//! 3D through the offset kernels, compiled for AVX2 where the processor has it.

use super::lattice::Lattice;
use super::simd::has_avx2;
use super::stencils::{ComponentStencil, MarkerStencil, Offsets3};
use crate::fluid::grid::Grid;

/// Adds `S F` to the staggered force field `f` (one array per component): each marker's
/// force `forces[q]` (a force, not a density) is spread at `points[q]`, in list order.
pub fn spread<const D: usize>(
    grid: &Grid,
    points: &[[f64; D]],
    forces: &[[f64; D]],
    f: &mut [Vec<f64>],
) {
    let lat = Lattice::of(grid);
    assert_eq!(grid.dim(), D);
    assert_eq!(points.len(), forces.len());
    let [nx, ny, _] = grid.n();
    let inv_vol = 1.0 / grid.cell_volume();
    if D == 3 {
        let out = field_pointers(grid, f);
        // SAFETY: D == 3, so `[f64; D]` is `[f64; 3]`.
        let points =
            unsafe { std::slice::from_raw_parts(points.as_ptr() as *const [f64; 3], points.len()) };
        // SAFETY: D == 3 (the forces are `[f64; 3]` too); `field_pointers` checked every
        // component's length, and the stencil's indices are reduced modulo the grid;
        // nothing else holds `f`.
        unsafe {
            let forces =
                std::slice::from_raw_parts(forces.as_ptr() as *const [f64; 3], forces.len());
            spread_markers(&lat, points, forces, None, inv_vol, out)
        };
        return;
    }
    for (x, force) in points.iter().zip(forces) {
        let s = MarkerStencil::new(&lat, x);
        for d in 0..D {
            let fd = force[d] * inv_vol;
            let lx = MarkerStencil::lattice(d, 0);
            let ly = MarkerStencil::lattice(d, 1);
            let (ix, wx) = (&s.idx[lx][0], &s.w[lx][0]);
            let (iy, wy) = (&s.idx[ly][1], &s.w[ly][1]);
            let out = &mut f[d];
            for b in 0..4 {
                let row = iy[b] * nx;
                let c = fd * wy[b];
                for a in 0..4 {
                    out[row + ix[a]] += c * wx[a];
                }
            }
        }
    }
    let _ = ny;
}

/// Raw pointers to the three components of `f`, after checking that each holds the grid.
pub(super) fn field_pointers(grid: &Grid, f: &mut [Vec<f64>]) -> [*mut f64; 3] {
    assert_eq!(f.len(), 3, "three velocity components");
    let cells = grid.cells();
    std::array::from_fn(|d| {
        assert_eq!(f[d].len(), cells, "component {d} holds the grid");
        f[d].as_mut_ptr()
    })
}

/// Spreads `c · wz[e] wy[b] wx[a]` into the 4 × 4 × 4 lattice points of one component,
/// in the order `e, b, a` (the x run as one 4-wide update where it is contiguous; the
/// arithmetic is the same on either path).
///
/// # Safety
/// `out` plus every offset must lie in one component's array, which no other thread
/// touches at these points.
#[inline(always)]
#[allow(clippy::needless_range_loop)] // lanes index several arrays alike
unsafe fn spread_component(out: *mut f64, fd: f64, s: ComponentStencil) {
    let ComponentStencil {
        x,
        contiguous,
        y,
        z,
        w: [wx, wy, wz],
    } = s;
    for e in 0..4 {
        let cz = fd * wz[e];
        let slab = out.add(z[e]);
        for b in 0..4 {
            let row = slab.add(y[b]);
            let c = cz * wy[b];
            let add: [f64; 4] = std::array::from_fn(|a| c * wx[a]);
            if contiguous {
                let p = row.add(x[0]) as *mut [f64; 4];
                let old = std::ptr::read_unaligned(p);
                std::ptr::write_unaligned(p, std::array::from_fn(|a| old[a] + add[a]));
            } else {
                for a in 0..4 {
                    *row.add(x[a]) += add[a];
                }
            }
        }
    }
}

/// Spreads one marker's force in 3D, component by component (see [`spread_component`]).
///
/// # Safety
/// `out[d]` must point to `n[0]·n[1]·n[2]` values that no other thread reads or writes
/// within this marker's support.
#[inline(always)]
unsafe fn spread_point_3d(s: &Offsets3, force: &[f64], inv_vol: f64, out: [*mut f64; 3]) {
    for d in 0..3 {
        spread_component(out[d], force[d] * inv_vol, s.component(d));
    }
}

/// Spreads the 3D markers `order` (indices into `points` and `forces`; all of them, in
/// list order, when `None`). Inlined into [`spread_markers`] and its AVX2 twin.
///
/// # Safety
/// As [`spread_point_3d`], for every marker in `order`.
#[inline(always)]
unsafe fn spread_markers_body(
    lat: &Lattice,
    points: &[[f64; 3]],
    forces: &[[f64; 3]],
    order: Option<&[u32]>,
    inv_vol: f64,
    out: [*mut f64; 3],
) {
    match order {
        None => {
            for (x, force) in points.iter().zip(forces) {
                spread_point_3d(&Offsets3::new(lat, x), force, inv_vol, out);
            }
        }
        Some(order) => {
            for &q in order {
                let q = q as usize;
                spread_point_3d(&Offsets3::new(lat, &points[q]), &forces[q], inv_vol, out);
            }
        }
    }
}

/// [`spread_markers_body`] compiled for AVX2.
///
/// # Safety
/// As [`spread_markers_body`], on a processor with AVX2.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn spread_markers_avx2(
    lat: &Lattice,
    points: &[[f64; 3]],
    forces: &[[f64; 3]],
    order: Option<&[u32]>,
    inv_vol: f64,
    out: [*mut f64; 3],
) {
    spread_markers_body(lat, points, forces, order, inv_vol, out)
}

/// Spreads the 3D markers `order` (see [`spread_markers_body`]), on AVX2 where it exists.
///
/// # Safety
/// As [`spread_point_3d`], for every marker in `order`.
pub(super) unsafe fn spread_markers(
    lat: &Lattice,
    points: &[[f64; 3]],
    forces: &[[f64; 3]],
    order: Option<&[u32]>,
    inv_vol: f64,
    out: [*mut f64; 3],
) {
    #[cfg(target_arch = "x86_64")]
    if has_avx2() {
        return spread_markers_avx2(lat, points, forces, order, inv_vol, out);
    }
    spread_markers_body(lat, points, forces, order, inv_vol, out)
}
