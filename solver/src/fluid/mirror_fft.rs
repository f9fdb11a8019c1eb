//! Transforms of grid fields on a box with mirror axes ([`Grid::with_mirrors`]).
//!
//! Along a mirror axis of `n` cells a field is continued by reflection about the planes at
//! `0` and `n` into a periodic field of period `2n`, so its Fourier series holds only
//! sines (the velocity component normal to the planes, which is odd and lives on faces,
//! zero on the planes) or only cosines (everything else, even, at cell centres):
//!
//! ```text
//! odd, face i:      u_i = Σ_{m=1}^{n−1} û_m sin(π m i / n)          DST-I of u_1 … u_{n−1}
//! even, centre i:   p_i = Σ_{m=0}^{n−1} p̂_m cos(π m (i + ½) / n)    DCT-II / DCT-III
//! ```
//!
//! On these modes the MAC operators are diagonal with real symbols: the face → centre
//! difference maps sine `m` to cosine `m` times `d_m = 2 sin(π m / 2n) / h`, the centre →
//! face difference maps cosine `m` to sine `m` times `−d_m`, and the Laplacian of either is
//! `−d_m²`, the periodic symbol of wave number `m` on the doubled axis. The fluid's exact
//! Crank–Nicolson solve and projection therefore carry over mode by mode
//! ([`crate::fluid`]). Both families are kept unnormalised (the DCT-II and DST-I of
//! `rustdct`'s conventions, computed here on real FFTs, `TrigPlans`), which scales every
//! mode `m ≥ 1` of both alike, so the symbols act on them unchanged; the inverse divides
//! by `n/2` per mirror axis.
//!
//! The last axis (the one a body swims along) stays periodic: it takes the real-to-complex
//! transform, and any other periodic axis a complex one. The spectrum is then
//! `n_0 × n_1 × (n_last/2 + 1)` (x fastest). Lines along an axis other than x are
//! gathered a few neighbouring columns at a time into a contiguous buffer, as in
//! [`crate::fluid::fft`]; in 3D the passes are shared among rayon's threads, each task with its
//! own work space, and every line is transformed by the same plan whatever the thread
//! count, so the result does not depend on it.

use crate::fluid::grid::Grid;
use rustfft::num_complex::Complex64;
use rustfft::{Fft, FftPlanner};
use std::ops::Range;
use std::sync::Arc;

/// How many columns one batched pass gathers.
const BLOCK: usize = 8;

/// Plans and work space for the transforms of one grid with at least one mirror axis.
pub struct MirrorFft {
    dim: usize,
    n: [usize; 3],
    mirror: [bool; 3],
    /// The spectrum's shape: the last axis halved (plus one), the others as the grid.
    shape: [usize; 3],
    trig: [Option<TrigPlans>; 3],
    /// The complex FFTs along the last axis, which take its real lines in pairs.
    last_fwd: Arc<dyn Fft<f64>>,
    last_inv: Arc<dyn Fft<f64>>,
    fwd: [Option<Arc<dyn Fft<f64>>>; 3],
    inv: [Option<Arc<dyn Fft<f64>>>; 3],
    work: Vec<Work>,
    lens: [usize; 3],
}

/// One task's buffers: gathered complex lines, the packed pairs of real lines that the
/// complex FFTs take, and the plans' scratch.
struct Work {
    cplx: Vec<Complex64>,
    pairs: Vec<Complex64>,
    /// Zeros: the partner of an odd line out.
    spare: Vec<f64>,
    cplx_scratch: Vec<Complex64>,
}

impl Work {
    fn new([spare, cplx, cplx_scratch]: [usize; 3]) -> Self {
        let zero = Complex64::new(0.0, 0.0);
        Work {
            cplx: vec![zero; cplx],
            pairs: vec![zero; cplx],
            spare: vec![0.0; spare],
            cplx_scratch: vec![zero; cplx_scratch],
        }
    }
}

/// The cosine and sine transforms along one mirror axis of `n` cells (n even), two real
/// lines at a time on one complex FFT (`z = a + i b`, the two spectra parted by the
/// symmetry of real transforms), the pre- and post-processing of each folded into the
/// packing and the unpacking. The DCT-II is Makhoul's: the FFT of length n of the line
/// reordered (evens up, odds down), twiddled by `e^{−iπk/2n}`; its inverse the same way
/// back; the DST-I of the `n − 1` interior faces the FFT of length 2n of their odd
/// extension, which is imaginary. The pairs of a block go to the FFT in one call.
/// (callgrind, the ch. 4 quarter box at L/32, 40 × 40 × 160: 30 M instructions per
/// round trip of a velocity component, against 51 M with one real FFT per gathered line
/// and its own reordering passes.)
struct TrigPlans {
    n: usize,
    fwd: Arc<dyn Fft<f64>>,
    inv: Arc<dyn Fft<f64>>,
    odd: Arc<dyn Fft<f64>>,
    /// `(cos, sin)` of `π k / 2n`, `k = 0 … n − 1`.
    twiddle: Vec<(f64, f64)>,
}

/// Which transform of a mirror axis a block of lines gets.
#[derive(Clone, Copy, PartialEq, Eq, Debug)]
enum Kind {
    /// `X_k = Σ_i x_i cos(π k (i + ½) / n)` (rustdct's unnormalised DCT-II).
    Dct2,
    /// Its inverse times `n/2` (rustdct's DCT-III).
    Dct3,
    /// `S_k = Σ_{i=1}^{n−1} x_i sin(π k i / n)`, `k = 1 … n − 1` (rustdct's DST-I of
    /// `x[1..]`); entry 0, on the plane, comes out zero. Its own inverse times n/2.
    Dst1,
}

impl TrigPlans {
    fn new(n: usize, planner: &mut FftPlanner<f64>) -> Self {
        assert!(n.is_multiple_of(2), "mirror axes have an even cell count");
        TrigPlans {
            n,
            fwd: planner.plan_fft_forward(n),
            inv: planner.plan_fft_inverse(n),
            odd: planner.plan_fft_forward(2 * n),
            twiddle: (0..n)
                .map(|k| {
                    let t = std::f64::consts::PI * k as f64 / (2 * n) as f64;
                    (t.cos(), t.sin())
                })
                .collect(),
        }
    }

    fn scratch_len(&self) -> usize {
        self.fwd
            .get_inplace_scratch_len()
            .max(self.inv.get_inplace_scratch_len())
            .max(self.odd.get_inplace_scratch_len())
    }

    /// Applies `kind` in place to each of `lines`, two at a time; `pairs` holds `n`
    /// complex values per pair (`2n` for the DST-I), and `spare` (at least `n` values,
    /// zero on entry and on return) stands in for the partner of an odd last line.
    ///
    /// # Safety
    /// Every line must be valid for reads and writes of its `n` entries, no two lines may
    /// share an entry, and no one else may touch them during the call.
    unsafe fn apply(
        &self,
        kind: Kind,
        lines: &[Line],
        pairs: &mut [Complex64],
        spare: &mut [f64],
        scratch: &mut [Complex64],
    ) {
        let n = self.n;
        let count = lines.len().div_ceil(2);
        let len = if kind == Kind::Dst1 { 2 * n } else { n };
        let pairs = &mut pairs[..count * len];
        let spare = Line {
            ptr: spare[..n].as_mut_ptr(),
            step: 1,
        };
        let partner = |p: usize| lines.get(2 * p + 1).copied().unwrap_or(spare);
        for (p, z) in pairs.chunks_exact_mut(len).enumerate() {
            let (a, b) = (lines[2 * p], partner(p));
            match kind {
                Kind::Dct2 => self.pack_dct2(a, b, z),
                Kind::Dct3 => self.pack_dct3(a, b, z),
                Kind::Dst1 => pack_dst1(n, a, b, z),
            }
        }
        let plan = match kind {
            Kind::Dct2 => &self.fwd,
            Kind::Dct3 => &self.inv,
            Kind::Dst1 => &self.odd,
        };
        plan.process_with_scratch(pairs, scratch);
        for (p, z) in pairs.chunks_exact(len).enumerate() {
            let (a, b) = (lines[2 * p], partner(p));
            match kind {
                Kind::Dct2 => self.unpack_dct2(z, a, b),
                Kind::Dct3 => unpack_dct3(z, a, b),
                Kind::Dst1 => unpack_dst1(n, z, a, b),
            }
        }
        for m in 0..n {
            spare.set(m, 0.0);
        }
    }

    /// Makhoul's reordering of two lines (evens up, odds down from the end) into `z`.
    #[inline(always)]
    unsafe fn pack_dct2(&self, a: Line, b: Line, z: &mut [Complex64]) {
        let n = self.n;
        let (up, down) = z.split_at_mut(n / 2);
        for (m, (u, d)) in up.iter_mut().zip(down.iter_mut().rev()).enumerate() {
            *u = Complex64::new(a.get(2 * m), b.get(2 * m));
            *d = Complex64::new(a.get(2 * m + 1), b.get(2 * m + 1));
        }
    }

    /// `A_k = (Z_k + conj Z_{n−k})/2`, `B_k = (Z_k − conj Z_{n−k})/2i`, each twiddled by
    /// `e^{−iπk/2n}`: the real parts are the two lines' coefficients.
    #[inline(always)]
    unsafe fn unpack_dct2(&self, z: &[Complex64], a: Line, b: Line) {
        let n = self.n;
        a.set(0, z[0].re);
        b.set(0, z[0].im);
        for k in 1..n {
            let (v, w) = (z[k], z[n - k].conj());
            let (sum, dif) = (v + w, v - w);
            let (cs, sn) = self.twiddle[k];
            a.set(k, 0.5 * (sum.re * cs + sum.im * sn));
            b.set(k, 0.5 * (dif.im * cs - dif.re * sn));
        }
    }

    /// `V_k = e^{iπk/2n} (X_k − i X_{n−k})` of each line (`X_n = 0`), packed as `V_a + i V_b`:
    /// the spectrum whose inverse FFT is the reordered line, times n.
    #[inline(always)]
    unsafe fn pack_dct3(&self, a: Line, b: Line, z: &mut [Complex64]) {
        let n = self.n;
        z[0] = Complex64::new(a.get(0), b.get(0));
        for (k, (zk, &(cs, sn))) in z.iter_mut().zip(&self.twiddle).enumerate().skip(1) {
            let (xa, ya, xb, yb) = (a.get(k), a.get(n - k), b.get(k), b.get(n - k));
            let va = Complex64::new(xa * cs + ya * sn, xa * sn - ya * cs);
            let vb = Complex64::new(xb * cs + yb * sn, xb * sn - yb * cs);
            *zk = Complex64::new(va.re - vb.im, va.im + vb.re);
        }
    }
}

/// A line of a real array: entry `m` at `ptr + m · step`.
#[derive(Clone, Copy)]
struct Line {
    ptr: *mut f64,
    step: usize,
}

impl Line {
    /// # Safety
    /// Entry `m` must be within the array.
    #[inline(always)]
    unsafe fn get(self, m: usize) -> f64 {
        *self.ptr.add(m * self.step)
    }

    /// # Safety
    /// Entry `m` must be within the array, and no one else may touch it.
    #[inline(always)]
    unsafe fn set(self, m: usize, v: f64) {
        *self.ptr.add(m * self.step) = v
    }
}

/// The reordered lines back in their order, halved (the DCT-III's scale).
#[inline(always)]
unsafe fn unpack_dct3(z: &[Complex64], a: Line, b: Line) {
    let n = z.len();
    let (up, down) = z.split_at(n / 2);
    for (m, (u, d)) in up.iter().zip(down.iter().rev()).enumerate() {
        a.set(2 * m, 0.5 * u.re);
        b.set(2 * m, 0.5 * u.im);
        a.set(2 * m + 1, 0.5 * d.re);
        b.set(2 * m + 1, 0.5 * d.im);
    }
}

/// The odd extensions of two lines' interior faces (`0, x_1 … x_{n−1}, 0, −x_{n−1} … −x_1`)
/// into `z` of length `2n`.
#[inline(always)]
unsafe fn pack_dst1(n: usize, a: Line, b: Line, z: &mut [Complex64]) {
    let zero = Complex64::new(0.0, 0.0);
    z[0] = zero;
    z[n] = zero;
    let (lo, hi) = z.split_at_mut(n);
    for i in 1..n {
        let v = Complex64::new(a.get(i), b.get(i));
        lo[i] = v;
        hi[n - i] = -v;
    }
}

/// Each line's spectrum is imaginary, `Z = i Im Y_a − Im Y_b`: `S_k = −Im Y_k / 2`.
#[inline(always)]
unsafe fn unpack_dst1(n: usize, z: &[Complex64], a: Line, b: Line) {
    a.set(0, 0.0);
    b.set(0, 0.0);
    for (k, zk) in z.iter().enumerate().take(n).skip(1) {
        a.set(k, -0.5 * zk.im);
        b.set(k, 0.5 * zk.re);
    }
}

/// A pointer to a field that may cross threads: the tasks of a pass own disjoint lines.
#[derive(Clone, Copy)]
struct Shared<T>(*mut T);
// SAFETY: see the passes of `MirrorFft`: tasks address disjoint lines.
unsafe impl<T> Send for Shared<T> {}
unsafe impl<T> Sync for Shared<T> {}

impl<T> Shared<T> {
    fn get(self) -> *mut T {
        self.0
    }
}

/// The lines along one axis of an array: line `(o, i)` starts at `o · outer_stride + i`
/// and steps by `stride`, for `o < outer` and `i < stride`.
#[derive(Clone, Copy)]
struct Lines {
    len: usize,
    stride: usize,
    outer: usize,
    outer_stride: usize,
}

impl Lines {
    fn along(shape: [usize; 3], axis: usize) -> Self {
        let stride: usize = shape[..axis].iter().product();
        let outer: usize = shape[axis + 1..].iter().product();
        Lines {
            len: shape[axis],
            stride,
            outer,
            outer_stride: stride * shape[axis],
        }
    }

    /// The ranges of outer and inner indices task `k` of `tasks` takes: the outer index
    /// is split where there is more than one, else the inner one.
    fn share(&self, k: usize, tasks: usize) -> (Range<usize>, Range<usize>) {
        let cut = |count: usize| {
            let per = count.div_ceil(tasks);
            (k * per).min(count)..((k + 1) * per).min(count)
        };
        if self.outer > 1 {
            (cut(self.outer), 0..self.stride)
        } else {
            (0..1, cut(self.stride))
        }
    }

    fn count_to_share(&self) -> usize {
        if self.outer > 1 {
            self.outer
        } else {
            self.stride
        }
    }
}

/// The lines `(o, i)`, `o ∈ outer`, `i ∈ inner`, up to `BLOCK` neighbours at a time:
/// `each(first, count)` gets the offset of a block's first line and how many it holds.
/// Along x (stride 1) the neighbours are consecutive rows (offsets `outer_stride` apart),
/// along another axis consecutive columns (offsets 1 apart).
fn line_blocks(
    g: Lines,
    outer: Range<usize>,
    inner: Range<usize>,
    mut each: impl FnMut(usize, usize),
) {
    if g.stride == 1 {
        let mut o = outer.start;
        while o < outer.end {
            let b = BLOCK.min(outer.end - o);
            each(o * g.outer_stride, b);
            o += b;
        }
        return;
    }
    for o in outer {
        let mut i0 = inner.start;
        while i0 < inner.end {
            let b = BLOCK.min(inner.end - i0);
            each(o * g.outer_stride + i0, b);
            i0 += b;
        }
    }
}

/// Gathers the lines `(o, i)`, `o ∈ outer`, `i ∈ inner`, of an array a block of
/// neighbouring columns at a time into `buf` (`b` lines of `g.len`, one after another),
/// applies `op` to the block and scatters it back. Lines along x are contiguous, and a
/// run of them is such a block already: `op` gets up to `BLOCK` of them in place.
/// (The periodic passes of a box with mirror axes.)
///
/// # Safety
/// Every line addressed must lie within the array behind `data`, and no other thread
/// may touch those lines.
unsafe fn gathered_lines<T: Copy>(
    data: *mut T,
    g: Lines,
    outer: Range<usize>,
    inner: Range<usize>,
    buf: &mut [T],
    mut op: impl FnMut(&mut [T]),
) {
    let len = g.len;
    line_blocks(g, outer, inner, |first, b| {
        if g.stride == 1 {
            op(std::slice::from_raw_parts_mut(data.add(first), b * len));
            return;
        }
        let buf = &mut buf[..b * len];
        for m in 0..len {
            let src = data.add(first + m * g.stride);
            for c in 0..b {
                buf[c * len + m] = *src.add(c);
            }
        }
        op(buf);
        for m in 0..len {
            let dst = data.add(first + m * g.stride);
            for c in 0..b {
                *dst.add(c) = buf[c * len + m];
            }
        }
    });
}

/// Applies `plans`' transform `kind` in place to the lines `(o, i)`, `o ∈ outer`, `i ∈
/// inner`, of a real array, up to `BLOCK` at a time: along x a run of rows, along
/// another axis neighbouring columns (read where they lie: two neighbouring entries of
/// a row are one complex value of a pair).
///
/// # Safety
/// As for [`gathered_lines`].
unsafe fn real_lines(
    data: *mut f64,
    g: Lines,
    outer: Range<usize>,
    inner: Range<usize>,
    work: &mut Work,
    plans: &TrigPlans,
    kind: Kind,
) {
    let Work {
        pairs,
        spare,
        cplx_scratch,
        ..
    } = work;
    let mut block = [Line { ptr: data, step: 1 }; BLOCK];
    // Neighbouring lines along x are rows `outer_stride` apart, elsewhere columns 1 apart.
    let (apart, step) = if g.stride == 1 {
        (g.outer_stride, 1)
    } else {
        (1, g.stride)
    };
    line_blocks(g, outer, inner, |first, b| {
        for (c, line) in block[..b].iter_mut().enumerate() {
            *line = Line {
                ptr: data.add(first + c * apart),
                step,
            };
        }
        plans.apply(kind, &block[..b], pairs, spare, cplx_scratch);
    });
}

/// Applies the complex transform `plan` to lines of a complex array (see
/// [`gathered_lines`]).
///
/// # Safety
/// As for [`gathered_lines`].
unsafe fn complex_lines(
    data: *mut Complex64,
    g: Lines,
    outer: Range<usize>,
    inner: Range<usize>,
    work: &mut Work,
    plan: &dyn Fft<f64>,
) {
    let Work {
        cplx, cplx_scratch, ..
    } = work;
    gathered_lines(data, g, outer, inner, cplx, |lines| {
        plan.process_with_scratch(lines, cplx_scratch)
    });
}

/// The real ↔ complex pass along the last axis, columns `inner` (the last axis is the
/// outermost, so there is one outer index). `forward`: `real` → `spec`; else `spec` →
/// `real`, times `scale`. Two columns go through one complex FFT of length n (`z = a +
/// i b`; forward, `A_k = (Z_k + conj Z_{n−k})/2` and `B_k = (Z_k − conj Z_{n−k})/2i`;
/// back, `Z_k = A_k + i B_k` over the whole circle), the pairs of a block in one call,
/// read from and written to the arrays where the values lie.
///
/// # Safety
/// `real` and `spec` must hold `stride · n` and `stride · (n/2 + 1)` values, and no other
/// thread may touch the columns `inner` of either.
#[allow(clippy::too_many_arguments)]
unsafe fn real_complex_lines(
    real: *mut f64,
    spec: *mut Complex64,
    n: usize,
    stride: usize,
    inner: Range<usize>,
    work: &mut Work,
    plans: (&dyn Fft<f64>, &dyn Fft<f64>),
    forward: bool,
    scale: f64,
) {
    let nh = n / 2 + 1;
    let zero = Complex64::new(0.0, 0.0);
    let mut i0 = inner.start;
    while i0 < inner.end {
        let b = BLOCK.min(inner.end - i0);
        let count = b.div_ceil(2);
        let zbuf = &mut work.pairs[..count * n];
        if forward {
            for (p, z) in zbuf.chunks_exact_mut(n).enumerate() {
                let (ca, cb) = (i0 + 2 * p, i0 + 2 * p + 1);
                let has_b = 2 * p + 1 < b;
                for (m, zm) in z.iter_mut().enumerate() {
                    let row = real.add(m * stride);
                    let im = if has_b { *row.add(cb) } else { 0.0 };
                    *zm = Complex64::new(*row.add(ca), im);
                }
            }
            plans.0.process_with_scratch(zbuf, &mut work.cplx_scratch);
            for (p, z) in zbuf.chunks_exact(n).enumerate() {
                let (ca, cb) = (i0 + 2 * p, i0 + 2 * p + 1);
                let has_b = 2 * p + 1 < b;
                for k in 0..nh {
                    let (v, w) = (z[k], z[(n - k) % n].conj());
                    let (sum, dif) = (v + w, v - w);
                    let row = spec.add(k * stride);
                    *row.add(ca) = 0.5 * sum;
                    if has_b {
                        *row.add(cb) = Complex64::new(0.5 * dif.im, -0.5 * dif.re);
                    }
                }
            }
        } else {
            for (p, z) in zbuf.chunks_exact_mut(n).enumerate() {
                let (ca, cb) = (i0 + 2 * p, i0 + 2 * p + 1);
                let has_b = 2 * p + 1 < b;
                // The half spectrum of a real column, over the whole circle; as a real
                // inverse FFT does, the imaginary parts of the zero and Nyquist bins are
                // left out.
                let half = |c: usize, k: usize| -> Complex64 {
                    let v = *spec.add(k * stride + c);
                    if k == 0 || 2 * k == n {
                        Complex64::new(v.re, 0.0)
                    } else {
                        v
                    }
                };
                for k in 0..nh {
                    let va = half(ca, k);
                    let vb = if has_b { half(cb, k) } else { zero };
                    z[k] = Complex64::new(va.re - vb.im, va.im + vb.re);
                    if k > 0 && 2 * k < n {
                        // conj(va) + i conj(vb) at n − k.
                        z[n - k] = Complex64::new(va.re + vb.im, vb.re - va.im);
                    }
                }
            }
            plans.1.process_with_scratch(zbuf, &mut work.cplx_scratch);
            for (p, z) in zbuf.chunks_exact(n).enumerate() {
                let (ca, cb) = (i0 + 2 * p, i0 + 2 * p + 1);
                let has_b = 2 * p + 1 < b;
                for (m, zm) in z.iter().enumerate() {
                    let row = real.add(m * stride);
                    *row.add(ca) = zm.re * scale;
                    if has_b {
                        *row.add(cb) = zm.im * scale;
                    }
                }
            }
        }
        i0 += b;
    }
}

/// Runs `body` on the outer and inner line ranges of each of `t` tasks, each with its own
/// work space; with one task directly, so that a serial job never touches rayon's queues.
fn run_tasks(
    work: &mut [Work],
    g: Lines,
    t: usize,
    body: impl Fn(Range<usize>, Range<usize>, &mut Work) + Sync,
) {
    use rayon::prelude::*;
    if t == 1 {
        body(0..g.outer, 0..g.stride, &mut work[0]);
        return;
    }
    work[..t].par_iter_mut().enumerate().for_each(|(k, w)| {
        let (outer, inner) = g.share(k, t);
        body(outer, inner, w)
    });
}

impl MirrorFft {
    /// Plans the transforms of `grid`, which must have a mirror axis.
    pub fn new(grid: &Grid) -> Self {
        let dim = grid.dim();
        let n = grid.n();
        let mirror = grid.mirror();
        let last = dim - 1;
        assert!(!mirror[last], "the last axis stays periodic");
        let mut shape = n;
        shape[last] = n[last] / 2 + 1;
        let mut fft_planner = FftPlanner::<f64>::new();
        let mut trig: [Option<TrigPlans>; 3] = [None, None, None];
        let mut fwd: [Option<Arc<dyn Fft<f64>>>; 3] = [None, None, None];
        let mut inv: [Option<Arc<dyn Fft<f64>>>; 3] = [None, None, None];
        let mut cplx_scratch = 0;
        for a in 0..last {
            if mirror[a] {
                let t = TrigPlans::new(n[a], &mut fft_planner);
                cplx_scratch = cplx_scratch.max(t.scratch_len());
                trig[a] = Some(t);
            } else {
                let f = fft_planner.plan_fft_forward(n[a]);
                let i = fft_planner.plan_fft_inverse(n[a]);
                cplx_scratch = cplx_scratch
                    .max(f.get_inplace_scratch_len())
                    .max(i.get_inplace_scratch_len());
                fwd[a] = Some(f);
                inv[a] = Some(i);
            }
        }
        let last_fwd = fft_planner.plan_fft_forward(n[last]);
        let last_inv = fft_planner.plan_fft_inverse(n[last]);
        cplx_scratch = cplx_scratch
            .max(last_fwd.get_inplace_scratch_len())
            .max(last_inv.get_inplace_scratch_len());
        let longest = n[..dim].iter().copied().max().unwrap_or(1);
        let lens = [longest, BLOCK * longest, cplx_scratch];
        MirrorFft {
            dim,
            n,
            mirror,
            shape,
            trig,
            last_fwd,
            last_inv,
            fwd,
            inv,
            work: vec![Work::new(lens)],
            lens,
        }
    }

    /// The spectrum's shape (x fastest): the grid's, with the last axis `n/2 + 1`.
    pub fn shape(&self) -> [usize; 3] {
        self.shape
    }

    /// Length of a spectrum.
    pub fn spectrum_len(&self) -> usize {
        self.shape.iter().product()
    }

    /// A zeroed spectrum.
    pub fn zeros_spectrum(&self) -> Vec<Complex64> {
        vec![Complex64::new(0.0, 0.0); self.spectrum_len()]
    }

    /// How many tasks a pass of `count` shareable lines takes (2D runs serially, as the
    /// periodic transforms do).
    fn tasks(&mut self, count: usize) -> usize {
        let t = if self.dim == 3 {
            rayon::current_num_threads().min(count).max(1)
        } else {
            1
        };
        while self.work.len() < t {
            self.work.push(Work::new(self.lens));
        }
        t
    }

    /// The real-to-real pass along mirror axis `a` of component `comp` (`None`: a cell
    /// field).
    fn mirror_pass(&mut self, real: &mut [f64], a: usize, comp: Option<usize>, forward: bool) {
        assert_eq!(real.len(), self.n.iter().product::<usize>());
        let g = Lines::along(self.n, a);
        let odd = comp == Some(a);
        let t = self.tasks(g.count_to_share());
        let trig = self.trig[a].as_ref().expect("a mirror axis has its plans");
        let kind = match (odd, forward) {
            (true, _) => Kind::Dst1,
            (false, true) => Kind::Dct2,
            (false, false) => Kind::Dct3,
        };
        let ptr = Shared(real.as_mut_ptr());
        run_tasks(&mut self.work, g, t, |outer, inner, work| {
            // SAFETY: the tasks' ranges are disjoint, and every line lies within `real`
            // (its length is checked above).
            unsafe { real_lines(ptr.get(), g, outer, inner, work, trig, kind) }
        });
    }

    /// The complex pass along periodic axis `a` (not the last) of a spectrum.
    fn periodic_pass(&mut self, spec: &mut [Complex64], a: usize, forward: bool) {
        assert_eq!(spec.len(), self.spectrum_len());
        let g = Lines::along(self.shape, a);
        let plan = if forward { &self.fwd[a] } else { &self.inv[a] };
        let plan = plan.clone().expect("a periodic axis has its plans");
        let t = self.tasks(g.count_to_share());
        let ptr = Shared(spec.as_mut_ptr());
        run_tasks(&mut self.work, g, t, |outer, inner, work| {
            // SAFETY: the tasks' ranges are disjoint, and every line lies within `spec`
            // (its length is checked above).
            unsafe { complex_lines(ptr.get(), g, outer, inner, work, plan.as_ref()) }
        });
    }

    /// The real ↔ complex pass along the last axis.
    fn last_pass(&mut self, real: &mut [f64], spec: &mut [Complex64], forward: bool, scale: f64) {
        use rayon::prelude::*;
        let last = self.dim - 1;
        let n = self.n[last];
        let stride: usize = self.n[..last].iter().product();
        assert_eq!(real.len(), stride * n);
        assert_eq!(spec.len(), self.spectrum_len());
        let t = self.tasks(stride);
        let (r, s) = (Shared(real.as_mut_ptr()), Shared(spec.as_mut_ptr()));
        let plans = (self.last_fwd.as_ref(), self.last_inv.as_ref());
        if t == 1 {
            // SAFETY: lengths checked above; this call owns both arrays.
            unsafe {
                real_complex_lines(
                    r.0,
                    s.0,
                    n,
                    stride,
                    0..stride,
                    &mut self.work[0],
                    plans,
                    forward,
                    scale,
                )
            };
            return;
        }
        let per = stride.div_ceil(t);
        self.work[..t]
            .par_iter_mut()
            .enumerate()
            .for_each(|(k, work)| {
                let inner = (k * per).min(stride)..((k + 1) * per).min(stride);
                // SAFETY: the tasks' column ranges are disjoint and within both arrays.
                unsafe {
                    real_complex_lines(
                        r.get(),
                        s.get(),
                        n,
                        stride,
                        inner,
                        work,
                        plans,
                        forward,
                        scale,
                    )
                };
            });
    }

    /// Unnormalised forward transform of component `comp` of a face field (`None`: a
    /// cell field), which fixes the parity along each mirror axis. `real` is used as
    /// scratch and left undefined.
    pub fn forward(&mut self, real: &mut [f64], spec: &mut [Complex64], comp: Option<usize>) {
        let last = self.dim - 1;
        for a in 0..last {
            if self.mirror[a] {
                self.mirror_pass(real, a, comp, true);
            }
        }
        self.last_pass(real, spec, true, 1.0);
        for a in 0..last {
            if !self.mirror[a] {
                self.periodic_pass(spec, a, true);
            }
        }
    }

    /// Inverse transform, normalised so that `inverse(forward(u)) = u` for a field of the
    /// mirror symmetry (the normal component's values on the planes come back zero).
    /// `spec` is used as scratch and left undefined.
    pub fn inverse(&mut self, spec: &mut [Complex64], real: &mut [f64], comp: Option<usize>) {
        let last = self.dim - 1;
        for a in (0..last).rev() {
            if !self.mirror[a] {
                self.periodic_pass(spec, a, false);
            }
        }
        let scale = (0..self.dim)
            .map(|a| {
                if self.mirror[a] {
                    2.0 / self.n[a] as f64
                } else {
                    1.0 / self.n[a] as f64
                }
            })
            .product();
        self.last_pass(real, spec, false, scale);
        for a in (0..last).rev() {
            if self.mirror[a] {
                self.mirror_pass(real, a, comp, false);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    use crate::fluid::fft::tests::pseudo_random;

    fn grids() -> Vec<Grid> {
        vec![
            Grid::new_2d(12, 20, 1.0, 2.0)
                .unwrap()
                .with_mirrors([true, false, false])
                .unwrap(),
            Grid::new_3d([8, 6, 10], [1.0, 1.0, 1.0])
                .unwrap()
                .with_mirrors([true, true, false])
                .unwrap(),
            Grid::new_3d([8, 6, 10], [1.0, 1.0, 1.0])
                .unwrap()
                .with_mirrors([false, true, false])
                .unwrap(),
            Grid::new_3d([30, 28, 12], [1.0, 1.0, 1.0])
                .unwrap()
                .with_mirrors([true, false, false])
                .unwrap(),
        ]
    }

    #[test]
    fn round_trip_for_every_parity_and_thread_count() {
        for grid in grids() {
            let mut fft = MirrorFft::new(&grid);
            for comp in [None, Some(0), Some(1), Some(2)] {
                if comp.is_some_and(|c| c >= grid.dim()) {
                    continue;
                }
                let mut u = pseudo_random(grid.cells(), 7);
                // The normal component is zero on a mirror plane.
                if let Some(c) = comp.filter(|&c| grid.mirror()[c]) {
                    let n = grid.n();
                    for k in 0..n[2] {
                        for j in 0..n[1] {
                            for i in 0..n[0] {
                                if [i, j, k][c] == 0 {
                                    u[grid.index(i, j, k)] = 0.0;
                                }
                            }
                        }
                    }
                }
                let mut results = Vec::new();
                for threads in [1, 2, 3] {
                    let pool = rayon::ThreadPoolBuilder::new()
                        .num_threads(threads)
                        .build()
                        .unwrap();
                    let (back, spec) = pool.install(|| {
                        let mut work = u.clone();
                        let mut spec = fft.zeros_spectrum();
                        fft.forward(&mut work, &mut spec, comp);
                        let kept = spec.clone();
                        let mut back = grid.zeros();
                        fft.inverse(&mut spec, &mut back, comp);
                        (back, kept)
                    });
                    let err = u
                        .iter()
                        .zip(&back)
                        .map(|(a, b)| (a - b).abs())
                        .fold(0.0, f64::max);
                    assert!(
                        err < 1e-14,
                        "{:?} {comp:?}: round trip error {err}",
                        grid.n()
                    );
                    results.push((back, spec));
                }
                assert!(
                    results.windows(2).all(|w| w[0] == w[1]),
                    "thread counts differ"
                );
            }
        }
    }

    #[test]
    fn the_paired_transforms_are_rustdcts() {
        use rustdct::DctPlanner;
        let mut planner = DctPlanner::<f64>::new();
        let mut fplan = FftPlanner::<f64>::new();
        let zero = Complex64::new(0.0, 0.0);
        let close = |a: &[f64], b: &[f64]| {
            a.iter()
                .zip(b)
                .all(|(p, q)| (p - q).abs() < 1e-13 * (1.0 + q.abs()))
        };
        for n in [4usize, 6, 10, 30, 40, 64] {
            let t = TrigPlans::new(n, &mut fplan);
            let mut pairs = vec![zero; BLOCK * n];
            let mut spare = vec![0.0; n];
            let mut scratch = vec![zero; t.scratch_len()];
            let dct = planner.plan_dct2(n);
            let dst = planner.plan_dst1(n - 1);
            // One, two and three lines: either half of a pair, and a line paired with zeros.
            for count in 1..=3 {
                let x = pseudo_random(count * n, (n + count) as u64);
                for kind in [Kind::Dct2, Kind::Dct3, Kind::Dst1] {
                    let mut got = x.clone();
                    let lines: Vec<Line> = (0..count)
                        .map(|l| Line {
                            ptr: got[l * n..].as_mut_ptr(),
                            step: 1,
                        })
                        .collect();
                    // SAFETY: the lines are the disjoint rows of `got`.
                    unsafe { t.apply(kind, &lines, &mut pairs, &mut spare, &mut scratch) };
                    assert!(spare.iter().all(|&v| v == 0.0));
                    for (l, (got, x)) in got.chunks_exact(n).zip(x.chunks_exact(n)).enumerate() {
                        let mut want = x.to_vec();
                        match kind {
                            Kind::Dct2 => dct.process_dct2(&mut want),
                            Kind::Dct3 => dct.process_dct3(&mut want),
                            Kind::Dst1 => {
                                dst.process_dst1(&mut want[1..]);
                                want[0] = 0.0;
                            }
                        }
                        assert!(close(got, &want), "{kind:?} n = {n}, line {l} of {count}");
                    }
                }
            }
        }
    }

    #[test]
    fn coefficients_are_the_sine_and_cosine_sums() {
        // x mirror, y periodic: the analysis sums of the module's comment.
        let grid = Grid::new_2d(6, 4, 1.0, 1.0)
            .unwrap()
            .with_mirrors([true, false, false])
            .unwrap();
        let mut fft = MirrorFft::new(&grid);
        let [nx, ny, _] = grid.n();
        let pi = std::f64::consts::PI;
        for comp in [Some(0), Some(1)] {
            let mut u = pseudo_random(grid.cells(), 11);
            if comp == Some(0) {
                for j in 0..ny {
                    u[grid.index(0, j, 0)] = 0.0;
                }
            }
            let mut work = u.clone();
            let mut spec = fft.zeros_spectrum();
            fft.forward(&mut work, &mut spec, comp);
            for (m, q) in [(1usize, 1usize), (2, 0), (5, 2)] {
                let mut direct = Complex64::new(0.0, 0.0);
                for j in 0..ny {
                    for i in 0..nx {
                        let basis = if comp == Some(0) {
                            (pi * (m * i) as f64 / nx as f64).sin()
                        } else {
                            (pi * m as f64 * (i as f64 + 0.5) / nx as f64).cos()
                        };
                        let phase = -2.0 * pi * (q * j) as f64 / ny as f64;
                        direct +=
                            u[grid.index(i, j, 0)] * basis * Complex64::from_polar(1.0, phase);
                    }
                }
                let got = spec[m + nx * q];
                assert!(
                    (got - direct).norm() < 1e-12,
                    "{comp:?} ({m},{q}): {got} vs {direct}"
                );
            }
        }
    }
}
