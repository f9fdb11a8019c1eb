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
//! `rustdct`'s conventions, computed here on real FFTs, [`TrigPlans`]), which scales every
//! mode `m ≥ 1` of both alike, so the symbols act on them unchanged; the inverse divides
//! by `n/2` per mirror axis.
//!
//! The last axis (the one a body swims along) stays periodic: it takes the real-to-complex
//! transform, and any other periodic axis a complex one. The spectrum is then
//! `n_0 × n_1 × (n_last/2 + 1)` (x fastest). Lines along an axis other than x are
//! gathered a few neighbouring columns at a time into a contiguous buffer, as in
//! [`crate::fft`]; in 3D the passes are shared among rayon's threads, each task with its
//! own work space, and every line is transformed by the same plan whatever the thread
//! count, so the result does not depend on it.

use crate::grid::Grid;
use realfft::{ComplexToReal, RealFftPlanner, RealToComplex};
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
    r2c: Arc<dyn RealToComplex<f64>>,
    c2r: Arc<dyn ComplexToReal<f64>>,
    fwd: [Option<Arc<dyn Fft<f64>>>; 3],
    inv: [Option<Arc<dyn Fft<f64>>>; 3],
    work: Vec<Work>,
    lens: [usize; 4],
}

/// One task's buffers: gathered real and complex lines and the plans' scratch.
struct Work {
    real: Vec<f64>,
    cplx: Vec<Complex64>,
    cplx_scratch: Vec<Complex64>,
    line: LineWork,
}

/// The buffers of one cosine or sine transform of a line.
struct LineWork {
    real: Vec<f64>,
    cplx: Vec<Complex64>,
    scratch: Vec<Complex64>,
}

impl Work {
    fn new([real, line, cplx, cplx_scratch]: [usize; 4]) -> Self {
        let zero = Complex64::new(0.0, 0.0);
        Work {
            real: vec![0.0; real],
            cplx: vec![zero; cplx],
            cplx_scratch: vec![zero; cplx_scratch],
            line: LineWork {
                real: vec![0.0; 2 * line],
                cplx: vec![zero; line + 1],
                scratch: vec![zero; cplx_scratch],
            },
        }
    }
}

/// The cosine and sine transforms along one mirror axis of `n` cells (n even), on real
/// FFTs: the DCT-II by Makhoul's reordering (one real FFT of length n), its inverse the
/// same way back, the DST-I of the `n − 1` interior faces from the real FFT of their odd
/// extension (length 2n). Half the work of `rustdct`'s complex FFTs of length n and 2n
/// (measured: the quarter box's round trip fell from 6.5 ms to 3.6 ms).
struct TrigPlans {
    n: usize,
    r2c: Arc<dyn RealToComplex<f64>>,
    c2r: Arc<dyn ComplexToReal<f64>>,
    odd: Arc<dyn RealToComplex<f64>>,
    /// `(cos, sin)` of `π k / 2n`, `k = 0 … n/2`.
    twiddle: Vec<(f64, f64)>,
}

impl TrigPlans {
    fn new(n: usize, planner: &mut RealFftPlanner<f64>) -> Self {
        assert!(n.is_multiple_of(2), "mirror axes have an even cell count");
        TrigPlans {
            n,
            r2c: planner.plan_fft_forward(n),
            c2r: planner.plan_fft_inverse(n),
            odd: planner.plan_fft_forward(2 * n),
            twiddle: (0..=n / 2)
                .map(|k| {
                    let t = std::f64::consts::PI * k as f64 / (2 * n) as f64;
                    (t.cos(), t.sin())
                })
                .collect(),
        }
    }

    fn scratch_len(&self) -> usize {
        self.r2c
            .get_scratch_len()
            .max(self.c2r.get_scratch_len())
            .max(self.odd.get_scratch_len())
    }

    /// `X_k = Σ_i x_i cos(π k (i + ½) / n)` in place (rustdct's unnormalised DCT-II).
    fn dct2(&self, x: &mut [f64], w: &mut LineWork) {
        let n = self.n;
        let (v, spec) = (&mut w.real[..n], &mut w.cplx[..n / 2 + 1]);
        for m in 0..n / 2 {
            v[m] = x[2 * m];
            v[n - 1 - m] = x[2 * m + 1];
        }
        self.r2c
            .process_with_scratch(v, spec, &mut w.scratch)
            .expect("line buffers are sized by the plan");
        for (k, (&c, &(cs, sn))) in spec.iter().zip(&self.twiddle).enumerate() {
            x[k] = c.re * cs + c.im * sn;
            if k > 0 && k < n / 2 {
                x[n - k] = c.re * sn - c.im * cs;
            }
        }
    }

    /// The inverse of [`TrigPlans::dct2`] times `n/2` in place (rustdct's DCT-III).
    fn dct3(&self, x: &mut [f64], w: &mut LineWork) {
        let n = self.n;
        let (v, spec) = (&mut w.real[..n], &mut w.cplx[..n / 2 + 1]);
        for (k, (c, &(cs, sn))) in spec.iter_mut().zip(&self.twiddle).enumerate() {
            let (a, b) = (x[k], if k == 0 { 0.0 } else { x[n - k] });
            *c = Complex64::new(a * cs + b * sn, a * sn - b * cs);
        }
        // The imaginary parts of the zero and Nyquist bins are zero up to rounding;
        // realfft ignores them (and says so).
        let _ = self.c2r.process_with_scratch(spec, v, &mut w.scratch);
        for m in 0..n / 2 {
            x[2 * m] = 0.5 * v[m];
            x[2 * m + 1] = 0.5 * v[n - 1 - m];
        }
    }

    /// `S_k = Σ_{i=1}^{n−1} x_i sin(π k i / n)` for `k = 1 … n − 1` in place (rustdct's
    /// DST-I of `x[1..]`); `x[0]`, on the plane, is set to zero. Its own inverse times n/2.
    fn dst1(&self, x: &mut [f64], w: &mut LineWork) {
        let n = self.n;
        let (y, spec) = (&mut w.real[..2 * n], &mut w.cplx[..n + 1]);
        y[0] = 0.0;
        y[n] = 0.0;
        for i in 1..n {
            y[i] = x[i];
            y[2 * n - i] = -x[i];
        }
        self.odd
            .process_with_scratch(y, spec, &mut w.scratch)
            .expect("line buffers are sized by the plan");
        x[0] = 0.0;
        for k in 1..n {
            x[k] = -0.5 * spec[k].im;
        }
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

/// A transform of one gathered line.
#[derive(Clone, Copy)]
enum RealOp<'a> {
    Dct2(&'a TrigPlans),
    Dct3(&'a TrigPlans),
    /// A DST-I of the line's entries `1 ..` (entry 0, on the plane, is set to zero).
    Dst1(&'a TrigPlans),
}

impl RealOp<'_> {
    #[inline]
    fn apply(self, line: &mut [f64], w: &mut LineWork) {
        match self {
            RealOp::Dct2(p) => p.dct2(line, w),
            RealOp::Dct3(p) => p.dct3(line, w),
            RealOp::Dst1(p) => p.dst1(line, w),
        }
    }
}

/// Gathers the lines `(o, i)`, `o ∈ outer`, `i ∈ inner`, of an array a block of
/// neighbouring columns at a time into `buf` (`b` lines of `g.len`, one after another),
/// applies `op` to the block and scatters it back. Lines along x are contiguous and
/// handed to `op` in place, one at a time.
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
    for o in outer {
        let base = o * g.outer_stride;
        if g.stride == 1 {
            op(std::slice::from_raw_parts_mut(data.add(base), len));
            continue;
        }
        let mut i0 = inner.start;
        while i0 < inner.end {
            let b = BLOCK.min(inner.end - i0);
            let buf = &mut buf[..b * len];
            for m in 0..len {
                let src = data.add(base + m * g.stride + i0);
                for c in 0..b {
                    buf[c * len + m] = *src.add(c);
                }
            }
            op(buf);
            for m in 0..len {
                let dst = data.add(base + m * g.stride + i0);
                for c in 0..b {
                    *dst.add(c) = buf[c * len + m];
                }
            }
            i0 += b;
        }
    }
}

/// Applies `op` to lines of a real array (see [`gathered_lines`]).
///
/// # Safety
/// As for [`gathered_lines`].
unsafe fn real_lines(
    data: *mut f64,
    g: Lines,
    outer: Range<usize>,
    inner: Range<usize>,
    work: &mut Work,
    op: RealOp<'_>,
) {
    let Work { real, line: w, .. } = work;
    gathered_lines(data, g, outer, inner, real, |lines| {
        for line in lines.chunks_exact_mut(g.len) {
            op.apply(line, w);
        }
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
/// `real`, times `scale`.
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
    plans: (&dyn RealToComplex<f64>, &dyn ComplexToReal<f64>),
    forward: bool,
    scale: f64,
) {
    let nh = n / 2 + 1;
    let mut i0 = inner.start;
    while i0 < inner.end {
        let b = BLOCK.min(inner.end - i0);
        let rbuf = &mut work.real[..b * n];
        let cbuf = &mut work.cplx[..b * nh];
        if forward {
            for m in 0..n {
                let src = real.add(m * stride + i0);
                for c in 0..b {
                    rbuf[c * n + m] = *src.add(c);
                }
            }
            for (r, s) in rbuf.chunks_exact_mut(n).zip(cbuf.chunks_exact_mut(nh)) {
                plans
                    .0
                    .process_with_scratch(r, s, &mut work.cplx_scratch)
                    .expect("line buffers are sized by the plan");
            }
            for m in 0..nh {
                let dst = spec.add(m * stride + i0);
                for c in 0..b {
                    *dst.add(c) = cbuf[c * nh + m];
                }
            }
        } else {
            for m in 0..nh {
                let src = spec.add(m * stride + i0);
                for c in 0..b {
                    cbuf[c * nh + m] = *src.add(c);
                }
            }
            for (r, s) in rbuf.chunks_exact_mut(n).zip(cbuf.chunks_exact_mut(nh)) {
                // The imaginary parts of the zero and Nyquist bins are not exactly zero
                // after the other passes; realfft ignores them (and says so).
                let _ = plans.1.process_with_scratch(s, r, &mut work.cplx_scratch);
            }
            for m in 0..n {
                let dst = real.add(m * stride + i0);
                for c in 0..b {
                    *dst.add(c) = rbuf[c * n + m] * scale;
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
        let mut rplan = RealFftPlanner::<f64>::new();
        let mut fft_planner = FftPlanner::<f64>::new();
        let mut trig: [Option<TrigPlans>; 3] = [None, None, None];
        let mut fwd: [Option<Arc<dyn Fft<f64>>>; 3] = [None, None, None];
        let mut inv: [Option<Arc<dyn Fft<f64>>>; 3] = [None, None, None];
        let mut cplx_scratch = 0;
        for a in 0..last {
            if mirror[a] {
                let t = TrigPlans::new(n[a], &mut rplan);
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
        let r2c = rplan.plan_fft_forward(n[last]);
        let c2r = rplan.plan_fft_inverse(n[last]);
        cplx_scratch = cplx_scratch
            .max(r2c.get_scratch_len())
            .max(c2r.get_scratch_len());
        let longest = n[..dim].iter().copied().max().unwrap_or(1);
        let lens = [BLOCK * longest, longest, BLOCK * longest, cplx_scratch];
        MirrorFft {
            dim,
            n,
            mirror,
            shape,
            trig,
            r2c,
            c2r,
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
        let op = match (odd, forward) {
            (true, _) => RealOp::Dst1(trig),
            (false, true) => RealOp::Dct2(trig),
            (false, false) => RealOp::Dct3(trig),
        };
        let ptr = Shared(real.as_mut_ptr());
        run_tasks(&mut self.work, g, t, |outer, inner, work| {
            // SAFETY: the tasks' ranges are disjoint, and every line lies within `real`
            // (its length is checked above).
            unsafe { real_lines(ptr.get(), g, outer, inner, work, op) }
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
        let plans = (self.r2c.as_ref(), self.c2r.as_ref());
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

    use crate::fft::tests::pseudo_random;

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
    fn the_real_fft_transforms_are_rustdcts() {
        use rustdct::DctPlanner;
        let mut planner = DctPlanner::<f64>::new();
        let mut rplan = RealFftPlanner::<f64>::new();
        for n in [4usize, 6, 10, 30, 40, 64] {
            let t = TrigPlans::new(n, &mut rplan);
            let zero = Complex64::new(0.0, 0.0);
            let mut w = LineWork {
                real: vec![0.0; 2 * n],
                cplx: vec![zero; n + 1],
                scratch: vec![zero; t.scratch_len()],
            };
            let x = pseudo_random(n, n as u64);
            let dct = planner.plan_dct2(n);
            let (mut a, mut b) = (x.clone(), x.clone());
            t.dct2(&mut a, &mut w);
            dct.process_dct2(&mut b);
            let close = |a: &[f64], b: &[f64]| {
                a.iter()
                    .zip(b)
                    .all(|(p, q)| (p - q).abs() < 1e-13 * (1.0 + q.abs()))
            };
            assert!(close(&a, &b), "DCT-II n = {n}");
            let (mut a, mut b) = (x.clone(), x.clone());
            t.dct3(&mut a, &mut w);
            dct.process_dct3(&mut b);
            assert!(close(&a, &b), "DCT-III n = {n}");
            let dst = planner.plan_dst1(n - 1);
            let (mut a, mut b) = (x.clone(), x[1..].to_vec());
            t.dst1(&mut a, &mut w);
            dst.process_dst1(&mut b);
            assert_eq!(a[0], 0.0);
            assert!(close(&a[1..], &b), "DST-I n = {n}");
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
