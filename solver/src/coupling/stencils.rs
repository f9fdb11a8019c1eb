//! A marker's stencil: the lattice indices and kernel weights it touches, per lattice and
//! axis ([`MarkerStencil`]), and in 3D as memory offsets ([`Offsets3`]) and per velocity
//! component ([`ComponentStencil`]); and the stencils alone, for the benchmarks.

use super::lattice::{crosses, fold, wrapped_run, Lattice};
use super::simd::{has_avx2, lanes_3d};
use crate::coupling::delta::{bspline2_weights, bspline3_weights, stencil};
use crate::fluid::grid::Grid;

/// Indices and weights of the 4 lattice points per axis that a marker touches, for the
/// face lattice (offset 0) and the centre lattice (offset ½) of every axis.
pub(super) struct MarkerStencil {
    pub(super) idx: [[[usize; 4]; 3]; 2],
    pub(super) w: [[[f64; 4]; 3]; 2],
}

impl MarkerStencil {
    #[inline(always)]
    pub(super) fn new<const D: usize>(lat: &Lattice, x: &[f64; D]) -> Self {
        let n = lat.n;
        let h = lat.h;
        let mut s = MarkerStencil {
            idx: [[[0; 4]; 3]; 2],
            w: [[[0.0; 4]; 3]; 2],
        };
        for a in 0..D {
            for (lattice, shift) in [(0usize, 0.0f64), (1, 0.5)] {
                let (m, w) = if lat.bspline {
                    let g = x[a] / h[a] - shift;
                    let m = g.floor();
                    let t = g - m;
                    let w = if lattice == 0 {
                        bspline3_weights(t)
                    } else {
                        bspline2_weights(t)
                    };
                    (m as i64, w)
                } else {
                    stencil(x[a] / h[a] - shift)
                };
                let na = n[a];
                s.idx[lattice][a] = wrapped_run(m - 1, na);
                s.w[lattice][a] = w;
                if lat.mirror[a] && crosses(m - 1, na) {
                    let (idx, w) = (&mut s.idx[lattice][a], &mut s.w[lattice][a]);
                    fold(lat, a, lattice, m - 1, idx, w);
                }
            }
        }
        s
    }

    /// The stencil of a 3D marker: the six 1D stencils (two lattices × three axes) side
    /// by side, so that roots and weights are computed lane by lane and vectorise. The
    /// arithmetic is [`stencil`]'s, with `x · (1/h)` for `x / h` (the 2D path keeps the
    /// division, and with it the fibre runs' bits).
    #[cfg(test)]
    pub(super) fn new_3d(lat: &Lattice, x: &[f64; 3]) -> Self {
        let (m, w) = lanes_3d(lat, x);
        Self::from_lanes(lat, &m, &w)
    }

    /// The stencil from the lanes of [`lanes_3d`]: indices wrapped into the box, runs
    /// that cross a mirror plane folded.
    #[inline(always)]
    #[allow(clippy::needless_range_loop)] // lanes index several arrays alike
    fn from_lanes(lat: &Lattice, m: &[f64; 8], w: &[[f64; 8]; 4]) -> Self {
        let mut s = MarkerStencil {
            idx: [[[0; 4]; 3]; 2],
            w: [[[0.0; 4]; 3]; 2],
        };
        for l in 0..6 {
            let (lattice, a) = (l / 3, l % 3);
            s.idx[lattice][a] = wrapped_run(m[l] as i64 - 1, lat.n[a]);
            for b in 0..4 {
                s.w[lattice][a][b] = w[b][l];
            }
        }
        if lat.any_mirror {
            for l in 0..6 {
                let (lattice, a) = (l / 3, l % 3);
                let first = m[l] as i64 - 1;
                if lat.mirror[a] && crosses(first, lat.n[a]) {
                    let (idx, w) = (&mut s.idx[lattice][a], &mut s.w[lattice][a]);
                    fold(lat, a, lattice, first, idx, w);
                }
            }
        }
        s
    }

    /// Lattice choice for component `d` along axis `a`: faces along `d`, centres elsewhere.
    #[inline(always)]
    pub(super) fn lattice(d: usize, a: usize) -> usize {
        usize::from(d != a)
    }
}

/// A 3D marker's stencil as memory offsets: per lattice (faces, centres), the x indices
/// of the run and whether they are contiguous, the rows' offsets `iy · n_x` and the
/// planes' offsets `iz · n_x n_y`, with the weights. The 3D marker loops of spreading and
/// interpolation then add three offsets per row and nothing else (the multiplications,
/// the checks and the choice of path are made once per marker, not once per row).
pub(super) struct Offsets3 {
    x: [[usize; 4]; 2],
    contiguous: [bool; 2],
    y: [[usize; 4]; 2],
    z: [[usize; 4]; 2],
    w: [[[f64; 4]; 3]; 2],
}

impl Offsets3 {
    #[inline(always)]
    pub(super) fn new(lat: &Lattice, x: &[f64; 3]) -> Self {
        let (m, w) = lanes_3d(lat, x);
        let nx = lat.n[0] as usize;
        let plane = nx * lat.n[1] as usize;
        // Almost every marker's six runs lie inside the box, clear of a seam and of a
        // mirror plane (`1 ≤ m − 1` and `m + 2 < n`): their indices are then the runs
        // themselves, with no wrap and no fold (the general path below gives the same).
        if (0..6).all(|l| m[l] >= 2.0 && m[l] + 3.0 <= lat.n_f64[l % 3]) {
            let run = |l: usize| -> [usize; 4] {
                let first = m[l] as usize - 1;
                std::array::from_fn(|b| first + b)
            };
            let weights = |l: usize| -> [f64; 4] { std::array::from_fn(|b| w[b][l]) };
            return Offsets3 {
                x: [run(0), run(3)],
                contiguous: [true, true],
                y: [run(1).map(|i| i * nx), run(4).map(|i| i * nx)],
                z: [run(2).map(|i| i * plane), run(5).map(|i| i * plane)],
                w: std::array::from_fn(|lattice| std::array::from_fn(|a| weights(3 * lattice + a))),
            };
        }
        let s = MarkerStencil::from_lanes(lat, &m, &w);
        Offsets3 {
            x: s.idx.map(|l| l[0]),
            contiguous: s.idx.map(|l| l[0][3] == l[0][0] + 3),
            y: s.idx.map(|l| l[1].map(|i| i * nx)),
            z: s.idx.map(|l| l[2].map(|i| i * plane)),
            w: s.w,
        }
    }
}

/// The stencil of one velocity component at a marker, by value: the kernels of spreading
/// and interpolation write through raw pointers, which the compiler must otherwise assume
/// may alias the weights (it then reloads them after every store and keeps the x run
/// scalar).
#[derive(Clone, Copy)]
pub(super) struct ComponentStencil {
    pub(super) x: [usize; 4],
    pub(super) contiguous: bool,
    pub(super) y: [usize; 4],
    pub(super) z: [usize; 4],
    /// Weights along x, y, z.
    pub(super) w: [[f64; 4]; 3],
}

impl Offsets3 {
    /// Component `d`'s stencil: faces along `d`, centres along the other axes.
    #[inline(always)]
    pub(super) fn component(&self, d: usize) -> ComponentStencil {
        let l = |a: usize| MarkerStencil::lattice(d, a);
        ComponentStencil {
            x: self.x[l(0)],
            contiguous: self.contiguous[l(0)],
            y: self.y[l(1)],
            z: self.z[l(2)],
            w: [self.w[l(0)][0], self.w[l(1)][1], self.w[l(2)][2]],
        }
    }
}

/// The kernel weights and offsets of every marker, and nothing else: the part of
/// spreading and interpolation that does not touch the grid (the benchmarks report it;
/// in 3D compiled as the marker loops are, for AVX2 where it exists). Returns a checksum
/// so that the work cannot be optimised away.
#[doc(hidden)]
pub fn stencils_only<const D: usize>(grid: &Grid, points: &[[f64; D]]) -> f64 {
    let lat = Lattice::of(grid);
    if D == 3 {
        // SAFETY: D == 3, so `[f64; D]` is `[f64; 3]`.
        let points =
            unsafe { std::slice::from_raw_parts(points.as_ptr() as *const [f64; 3], points.len()) };
        #[cfg(target_arch = "x86_64")]
        if has_avx2() {
            // SAFETY: the processor has AVX2.
            return unsafe { stencils_3d_avx2(&lat, points) };
        }
        return stencils_3d(&lat, points);
    }
    points
        .iter()
        .map(|x| {
            let s = MarkerStencil::new(&lat, x);
            s.w[0][0][1] + s.w[1][D - 1][2] + s.idx[0][0][0] as f64 + s.idx[1][D - 1][3] as f64
        })
        .sum()
}

#[inline(always)]
fn stencils_3d(lat: &Lattice, points: &[[f64; 3]]) -> f64 {
    points
        .iter()
        .map(|x| {
            let s = Offsets3::new(lat, x);
            s.w[0][0][1] + s.w[1][2][2] + (s.x[0][0] + s.y[1][3] + s.z[1][2]) as f64
        })
        .sum()
}

/// [`stencils_3d`] compiled for AVX2.
///
/// # Safety
/// The processor must have AVX2.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn stencils_3d_avx2(lat: &Lattice, points: &[[f64; 3]]) -> f64 {
    stencils_3d(lat, points)
}
