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

use crate::delta::{bspline2_weights, bspline3_weights, stencil, Kernel};
use crate::grid::{image, Grid};

/// What a stencil needs of the grid, read once per call rather than once per marker
/// (`Grid::h` divides).
#[derive(Clone, Copy)]
struct Lattice {
    n: [i64; 3],
    n_f64: [f64; 3],
    h: [f64; 3],
    inv_h: [f64; 3],
    mirror: [bool; 3],
    any_mirror: bool,
    bspline: bool,
}

impl Lattice {
    fn of(grid: &Grid) -> Self {
        let n = grid.n();
        Lattice {
            n: n.map(|v| v as i64),
            n_f64: n.map(|v| v as f64),
            h: grid.h(),
            inv_h: grid.h().map(|h| 1.0 / h),
            mirror: grid.mirror(),
            any_mirror: grid.has_mirror(),
            bspline: grid.kernel() == Kernel::CompositeBspline,
        }
    }
}

/// Whether the run `first … first + 3` reaches a plane of a mirror axis of `n` cells (its
/// face lattice's first point on the plane at 0 counts: it is no degree of freedom).
/// Runs inside the box are already right as [`wrapped_run`] made them.
#[inline(always)]
fn crosses(first: i64, n: i64) -> bool {
    first <= 0 || first + 3 >= n
}

/// Folds the run `first, first + 1, …` of a stencil back across the mirror planes of
/// axis `a`: each lattice point beyond a plane is replaced by its image and its weight
/// by the weight times the image's sign (the face lattice, `lattice` 0, is the normal
/// component's: odd, zero on a plane; the centre lattice is even). Spreading and
/// interpolation share the folded stencil, so they stay adjoint; an even fold keeps the
/// sum of the weights, so a tangential unit force still spreads to unit total. A run may
/// then name one point twice, which both loops allow.
#[inline(always)]
fn fold(
    lat: &Lattice,
    a: usize,
    lattice: usize,
    first: i64,
    idx: &mut [usize; 4],
    w: &mut [f64; 4],
) {
    for b in 0..4 {
        let (i, sign) = image(first + b as i64, lat.n[a] as usize, true, lattice == 0);
        idx[b] = i;
        w[b] *= sign;
    }
}

/// The four periodic lattice indices `first, first + 1, …` (mod `n`). A marker lies within
/// a period of the box almost always: compares instead of the division `rem_euclid`
/// costs (six per marker).
#[inline(always)]
fn wrapped_run(first: i64, n: i64) -> [usize; 4] {
    let mut first = first;
    if first < 0 {
        first += n;
    } else if first >= n {
        first -= n;
    }
    if !(0..n).contains(&first) {
        first = first.rem_euclid(n);
    }
    std::array::from_fn(|b| {
        let v = first + b as i64;
        (if v >= n { v - n } else { v }) as usize
    })
}

/// The six 1D stencils of a 3D marker (two lattices × three axes) side by side in
/// lanes `l = 3 · lattice + axis` (lanes 6 and 7 are padding): the floor `m[l]` of the
/// marker's lattice coordinate and the four weights `w[b][l]`, computed lane by lane so
/// that the roots and weights vectorise. The arithmetic is [`stencil`]'s, with
/// `x · (1/h)` for `x / h` (the 2D path keeps the division, and with it the fibre runs'
/// bits).
#[inline(always)]
#[allow(clippy::needless_range_loop)] // lanes index several arrays alike
fn lanes_3d(lat: &Lattice, x: &[f64; 3]) -> ([f64; 8], [[f64; 8]; 4]) {
    let mut g = [0.0f64; 8];
    for a in 0..3 {
        g[a] = x[a] * lat.inv_h[a];
        g[a + 3] = g[a] - 0.5;
    }
    let mut m = [0.0f64; 8];
    let mut w = [[0.0f64; 8]; 4];
    if lat.bspline {
        // Faces along the component's own axis take the cubic, centres the quadratic
        // ([`MarkerStencil::lattice`]): lanes 0–2 are the face lattices, 3–5 the centres.
        for l in 0..6 {
            m[l] = g[l].floor();
            let t = g[l] - m[l];
            let wl = if l < 3 {
                bspline3_weights(t)
            } else {
                bspline2_weights(t)
            };
            for b in 0..4 {
                w[b][l] = wl[b];
            }
        }
        return (m, w);
    }
    for l in 0..8 {
        // `floor` is one vector instruction where the loops are compiled for AVX2 (which
        // implies SSE4.1's rounding); a truncation through an integer, as the baseline
        // target would need, has saturating conversions that stay scalar.
        m[l] = g[l].floor();
        let t = g[l] - m[l];
        let q = (1.0 + 4.0 * t - 4.0 * t * t).sqrt();
        w[0][l] = (3.0 - 2.0 * t - q) * 0.125;
        w[1][l] = (3.0 - 2.0 * t + q) * 0.125;
        w[2][l] = (1.0 + 2.0 * t + q) * 0.125;
        w[3][l] = (1.0 + 2.0 * t - q) * 0.125;
    }
    (m, w)
}

/// Indices and weights of the 4 lattice points per axis that a marker touches, for the
/// face lattice (offset 0) and the centre lattice (offset ½) of every axis.
struct MarkerStencil {
    idx: [[[usize; 4]; 3]; 2],
    w: [[[f64; 4]; 3]; 2],
}

impl MarkerStencil {
    #[inline(always)]
    fn new<const D: usize>(lat: &Lattice, x: &[f64; D]) -> Self {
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
    fn new_3d(lat: &Lattice, x: &[f64; 3]) -> Self {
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
    fn lattice(d: usize, a: usize) -> usize {
        usize::from(d != a)
    }
}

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
fn field_pointers(grid: &Grid, f: &mut [Vec<f64>]) -> [*mut f64; 3] {
    assert_eq!(f.len(), 3, "three velocity components");
    let cells = grid.cells();
    std::array::from_fn(|d| {
        assert_eq!(f[d].len(), cells, "component {d} holds the grid");
        f[d].as_mut_ptr()
    })
}

/// A 3D marker's stencil as memory offsets: per lattice (faces, centres), the x indices
/// of the run and whether they are contiguous, the rows' offsets `iy · n_x` and the
/// planes' offsets `iz · n_x n_y`, with the weights. The loops below then add three
/// offsets per row and nothing else (the multiplications, the checks and the choice of
/// path are made once per marker, not once per row).
struct Offsets3 {
    x: [[usize; 4]; 2],
    contiguous: [bool; 2],
    y: [[usize; 4]; 2],
    z: [[usize; 4]; 2],
    w: [[[f64; 4]; 3]; 2],
}

impl Offsets3 {
    #[inline(always)]
    fn new(lat: &Lattice, x: &[f64; 3]) -> Self {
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

/// The stencil of one velocity component at a marker, by value: the kernels below write
/// through raw pointers, which the compiler must otherwise assume may alias the weights
/// (it then reloads them after every store and keeps the x run scalar).
#[derive(Clone, Copy)]
struct ComponentStencil {
    x: [usize; 4],
    contiguous: bool,
    y: [usize; 4],
    z: [usize; 4],
    /// Weights along x, y, z.
    w: [[f64; 4]; 3],
}

impl Offsets3 {
    /// Component `d`'s stencil: faces along `d`, centres along the other axes.
    #[inline(always)]
    fn component(&self, d: usize) -> ComponentStencil {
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

/// Whether the processor has AVX2: the marker loops then run compiled for it, and the
/// 4-wide stencil rows take one register instead of two. The operations are the same IEEE
/// ones (no fused multiply–add is formed), so the results are the same bits on either path.
#[inline(always)]
fn has_avx2() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::arch::is_x86_feature_detected!("avx2")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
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
unsafe fn spread_markers(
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
/// [`PARALLEL_CHUNK`]) with the same result for any number of them.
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

/// Thickness of a spreading slab in cells: a marker's support spans 5 planes of the two
/// lattices (`⌊x_a/h⌋ − 2 … ⌊x_a/h⌋ + 2` along the slab axis `a`), so markers of slabs two
/// apart never share a plane once a slab is at least 4 thick. Four gives the most slabs,
/// so the few that a bell crosses still share out over the threads.
const SLAB: usize = 4;

/// Parallel spreading in 3D with a result that does not depend on the number of threads.
///
/// Markers are bucketed into slabs of [`SLAB`] planes across one axis (the slab count is
/// even, the last slab taking the remainder). The even slabs are spread first, each by
/// one task, then the odd ones: within a colour no two slabs touch a common plane, and
/// every grid value receives its sums in the same order — its even slab's markers in list
/// order, then its odd slab's — whether one thread runs them or many.
///
/// The axis is the one whose fullest slab holds the fewest markers, chosen from the
/// markers alone (never from the thread count, which would change the sums' order). A
/// colour can go no faster than its fullest slab: across z a bell's dome piles 110k of
/// its 319k L/32 points into two slabs, across x they spread over ten. The buckets are
/// work space kept between calls, so a step allocates nothing.
#[derive(Debug, Default)]
pub struct Spreader {
    slab_of: Vec<u16>,
    order: Vec<u32>,
    starts: Vec<usize>,
    cursor: Vec<usize>,
    counts: [Vec<usize>; 3],
    axis: usize,
    forced_axis: Option<usize>,
}

/// A pointer that may cross threads: the slabs of one colour write disjoint planes.
#[derive(Clone, Copy)]
struct Planes([*mut f64; 3]);
// SAFETY: see `Spreader::spread`; tasks of one colour write disjoint sets of planes.
unsafe impl Send for Planes {}
unsafe impl Sync for Planes {}

impl Planes {
    /// The pointers (a method, so that closures capture the whole `Planes`, which is
    /// `Send`, and not its field).
    fn get(self) -> [*mut f64; 3] {
        self.0
    }
}

/// Slots of the slab order that the chunks of the counting sort fill in parallel.
#[derive(Clone, Copy)]
struct OrderSlots(*mut u32);
// SAFETY: see `Spreader::spread`; the chunks write disjoint slots.
unsafe impl Send for OrderSlots {}
unsafe impl Sync for OrderSlots {}

impl OrderSlots {
    /// The pointer (a method, so that closures capture the whole `OrderSlots`).
    fn get(self) -> *mut u32 {
        self.0
    }
}

/// The slab of lattice coordinate `g = x / h` (computed as the stencils compute it, so
/// that a marker's slab and its stencil's planes agree to the bit) along an axis of `n`
/// planes. Across a mirror plane a marker is clamped into the box, not wrapped: one a
/// round-off outside the plane at 0 folds its stencil onto planes 0 … 2, which slab 0
/// owns, not the last.
#[inline(always)]
fn slab_index(g: f64, n: usize, mirror: bool, slabs: usize) -> u16 {
    let plane = if (0.0..n as f64).contains(&g) {
        g as usize
    } else if mirror {
        g.floor().clamp(0.0, (n - 1) as f64) as usize
    } else {
        g.floor().rem_euclid(n as f64) as usize
    };
    (plane / SLAB).min(slabs - 1) as u16
}

/// Markers per task of the slab bucketing: a fixed size, so that the work does not
/// depend on the thread count.
const BUCKET_CHUNK: usize = 8192;

/// The slab axis is chosen from every `AXIS_SAMPLE`-th marker: a fixed sample, a sixteenth
/// of the bucketing's cost, which tells a dome's pile-up from an even spread as well.
const AXIS_SAMPLE: usize = 16;

impl Spreader {
    /// Empty work space.
    pub fn new() -> Self {
        Self::default()
    }

    /// The axis of the last [`Spreader::spread`] (0 = x, 1 = y, 2 = z).
    pub fn axis(&self) -> usize {
        self.axis
    }

    /// Slabs across `axis` whatever the markers (for benchmarks that compare the axes).
    #[doc(hidden)]
    pub fn force_axis(&mut self, axis: Option<usize>) {
        self.forced_axis = axis;
    }

    /// Adds `S F` to `f` as [`spread`] does, in the slab order described above.
    pub fn spread(
        &mut self,
        grid: &Grid,
        points: &[[f64; 3]],
        forces: &[[f64; 3]],
        f: &mut [Vec<f64>],
    ) {
        let lat = Lattice::of(grid);
        use rayon::prelude::*;
        assert_eq!(grid.dim(), 3);
        assert_eq!(points.len(), forces.len());
        let n = grid.n();
        let mirror = grid.mirror();
        let slabs3 = n.map(|n| (n / SLAB) & !1);
        let planes = Planes(field_pointers(grid, f));
        let inv_vol = 1.0 / grid.cell_volume();
        if slabs3.iter().all(|&k| k < 2) || slabs3.iter().any(|&k| k > u16::MAX as usize) {
            // SAFETY: as in `spread`.
            unsafe { spread_markers(&lat, points, forces, None, inv_vol, planes.0) };
            return;
        }
        // The axis from every `AXIS_SAMPLE`-th marker (a fixed sample: the choice depends on the
        // markers alone), then the slabs of all of them across it.
        let slab = |x: &[f64; 3], a: usize| {
            slab_index(x[a] * lat.inv_h[a], n[a], mirror[a], slabs3[a]) as usize
        };
        for (a, counts) in self.counts.iter_mut().enumerate() {
            counts.clear();
            counts.resize(slabs3[a].max(1), 0);
            if slabs3[a] >= 2 && a > 0 {
                for x in points.iter().step_by(AXIS_SAMPLE) {
                    counts[slab(x, a)] += 1;
                }
            }
        }
        // z or y (ties to z): slabs across x write a few cells of every row, and their
        // edges share cache lines, which measured slower on the bell than y's at equal
        // balance. Only a box too thin in y and z for two slabs takes x.
        let fullest = |a: usize| self.counts[a].iter().copied().max().unwrap_or(0);
        let usable = |a: usize| slabs3[a] >= 2 && self.forced_axis.is_none_or(|f| f == a);
        let axis = [2, 1]
            .into_iter()
            .filter(|&a| usable(a))
            .min_by_key(|&a| fullest(a))
            .or_else(|| [2, 1, 0].into_iter().find(|&a| usable(a)))
            .expect("an axis of at least two slabs");
        self.axis = axis;
        let slabs = slabs3[axis];
        // A stable counting sort by slab, in chunks of a fixed size (so the same for any
        // thread count; its results are integers): each chunk's slabs and counts, then
        // each chunk's place in every slab, then each chunk's scatter into `order`.
        let chunks = points.len().div_ceil(BUCKET_CHUNK);
        self.slab_of.resize(points.len(), 0);
        self.cursor.clear();
        self.cursor.resize(chunks * slabs, 0);
        points
            .par_chunks(BUCKET_CHUNK)
            .zip(self.slab_of.par_chunks_mut(BUCKET_CHUNK))
            .zip(self.cursor.par_chunks_mut(slabs))
            .for_each(|((x, k), count)| {
                for (x, k) in x.iter().zip(k) {
                    let s = slab(x, axis);
                    *k = s as u16;
                    count[s] += 1;
                }
            });
        self.starts.clear();
        self.starts.resize(slabs + 1, 0);
        for k in 0..slabs {
            let mut at = self.starts[k];
            for c in 0..chunks {
                let count = self.cursor[c * slabs + k];
                self.cursor[c * slabs + k] = at;
                at += count;
            }
            self.starts[k + 1] = at;
        }
        self.order.resize(points.len(), 0);
        let order = OrderSlots(self.order.as_mut_ptr());
        self.slab_of
            .par_chunks(BUCKET_CHUNK)
            .zip(self.cursor.par_chunks_mut(slabs))
            .enumerate()
            .for_each(|(c, (k, cursor))| {
                for (i, &k) in k.iter().enumerate() {
                    let slot = &mut cursor[k as usize];
                    // SAFETY: the cursors of all chunks and slabs run over disjoint
                    // ranges of `order` (the prefix sums above), inside its length.
                    unsafe { *order.get().add(*slot) = (c * BUCKET_CHUNK + i) as u32 };
                    *slot += 1;
                }
            });
        let order = &self.order;
        let starts = &self.starts;
        for colour in 0..2 {
            (0..slabs / 2).into_par_iter().for_each(|j| {
                let k = 2 * j + colour;
                let slab = Some(&order[starts[k]..starts[k + 1]]);
                // SAFETY: the markers of slab k (planes kS … (k + 1)S − 1 across the axis,
                // the last slab to n − 1) write planes kS − 2 … (k + 1)S + 1 (mod n, or
                // folded back inside the box across a mirror plane); the other slabs of
                // this colour begin S − 3 > 0 planes beyond, so no two tasks touch one
                // value.
                unsafe { spread_markers(&lat, points, forces, slab, inv_vol, planes.get()) };
            });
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

/// A permutation that visits `points` cell by cell (z slowest, x fastest), for structures
/// whose own order does not follow the grid.
pub fn cell_order<const D: usize>(grid: &Grid, points: &[[f64; D]]) -> Vec<u32> {
    let (mut keys, mut order) = (Vec::new(), Vec::new());
    cell_order_into(grid, points, &mut keys, &mut order);
    order
}

/// [`cell_order`] into `order`, with `keys` as work space: nothing is allocated once the
/// buffers have grown to the point count. Points in one cell keep their list order.
pub fn cell_order_into<const D: usize>(
    grid: &Grid,
    points: &[[f64; D]],
    keys: &mut Vec<(u64, u32)>,
    order: &mut Vec<u32>,
) {
    let n = grid.n();
    let h = grid.h();
    keys.clear();
    keys.extend(points.iter().enumerate().map(|(q, x)| {
        let mut k = 0u64;
        for a in (0..D).rev() {
            let c = (x[a] / h[a]).floor().rem_euclid(n[a] as f64) as u64;
            k = k * n[a] as u64 + c;
        }
        (k, q as u32)
    }));
    // The index breaks ties, so the unstable (allocation-free) sort is stable here.
    keys.sort_unstable();
    order.clear();
    order.extend(keys.iter().map(|&(_, q)| q));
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
}
