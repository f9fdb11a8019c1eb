//! Real-to-complex FFTs of periodic grid fields in 2D and 3D.
//!
//! Rows (x) use realfft; the y and z passes gather a few neighbouring columns into a
//! contiguous buffer, transform them as one batch and scatter them back. This avoids full
//! transposes and a second field-sized array (measured 1.07–1.36× faster than transposes
//! on this machine, `shared/reference/perf_limits.md`). In 3D the planes (and, for the z
//! pass, the rows) are shared out over rayon's threads, each with its own work space; every
//! line is transformed by the same plan whatever the thread count, so the result does not
//! depend on it. Work spaces are allocated in [`PeriodicFft::new`] and, once, when a pool
//! with more threads first calls; a transform allocates nothing after that.

use crate::fluid::grid::Grid;
use realfft::{ComplexToReal, RealFftPlanner, RealToComplex};
pub use rustfft::num_complex::Complex64;
use rustfft::{Fft, FftPlanner};
use std::sync::Arc;

/// How many columns one batched y/z pass gathers (8 × 16 bytes = two cache lines).
const BLOCK: usize = 8;

/// Forward and inverse FFT plans and scratch space for one grid.
pub struct PeriodicFft {
    n: [usize; 3],
    nxh: usize,
    r2c: Arc<dyn RealToComplex<f64>>,
    c2r: Arc<dyn ComplexToReal<f64>>,
    fwd: [Arc<dyn Fft<f64>>; 2],
    inv: [Arc<dyn Fft<f64>>; 2],
    work: Vec<Work>,
    lens: [usize; 3],
}

/// One thread's scratch space.
struct Work {
    row_scratch: Vec<Complex64>,
    col_buf: Vec<Complex64>,
    col_scratch: Vec<Complex64>,
}

impl Work {
    fn new([row, col, scratch]: [usize; 3]) -> Self {
        let zero = Complex64::new(0.0, 0.0);
        Work {
            row_scratch: vec![zero; row],
            col_buf: vec![zero; col],
            col_scratch: vec![zero; scratch],
        }
    }
}

/// A pointer to the spectrum that may cross threads: the tasks of a z pass own disjoint
/// sets of rows.
#[derive(Clone, Copy)]
struct Shared(*mut Complex64);
// SAFETY: see `PeriodicFft::columns`.
unsafe impl Send for Shared {}
unsafe impl Sync for Shared {}

impl Shared {
    /// The pointer (a method, so that closures capture the whole `Shared`).
    fn get(self) -> *mut Complex64 {
        self.0
    }
}

/// Transforms `count` lines of `len` along `stride`, the line `o` starting at
/// `base + o · outer_stride`, in blocks of [`BLOCK`] neighbouring columns.
///
/// # Safety
/// `spec` must be valid for every element addressed, and no other thread may touch them.
#[allow(clippy::too_many_arguments)]
unsafe fn lines(
    spec: *mut Complex64,
    plan: &dyn Fft<f64>,
    work: &mut Work,
    nxh: usize,
    len: usize,
    stride: usize,
    outer: std::ops::Range<usize>,
    outer_stride: usize,
) {
    for o in outer {
        let base = o * outer_stride;
        let mut i0 = 0;
        while i0 < nxh {
            let b = BLOCK.min(nxh - i0);
            let buf = &mut work.col_buf[..b * len];
            for m in 0..len {
                let src = spec.add(base + m * stride + i0);
                for c in 0..b {
                    buf[c * len + m] = *src.add(c);
                }
            }
            plan.process_with_scratch(buf, &mut work.col_scratch);
            for m in 0..len {
                let dst = spec.add(base + m * stride + i0);
                for c in 0..b {
                    *dst.add(c) = buf[c * len + m];
                }
            }
            i0 += b;
        }
    }
}

impl PeriodicFft {
    /// Plans the transforms of `grid`.
    pub fn new(grid: &Grid) -> Self {
        let n = grid.n();
        let mut rplan = RealFftPlanner::<f64>::new();
        let r2c = rplan.plan_fft_forward(n[0]);
        let c2r = rplan.plan_fft_inverse(n[0]);
        let mut cplan = FftPlanner::<f64>::new();
        let fwd = [cplan.plan_fft_forward(n[1]), cplan.plan_fft_forward(n[2])];
        let inv = [cplan.plan_fft_inverse(n[1]), cplan.plan_fft_inverse(n[2])];
        let row_scratch_len = r2c.get_scratch_len().max(c2r.get_scratch_len());
        let col_scratch_len = fwd
            .iter()
            .chain(inv.iter())
            .map(|p| p.get_inplace_scratch_len())
            .max()
            .unwrap_or(0);
        let lens = [row_scratch_len, BLOCK * n[1].max(n[2]), col_scratch_len];
        PeriodicFft {
            n,
            nxh: n[0] / 2 + 1,
            r2c,
            c2r,
            fwd,
            inv,
            work: vec![Work::new(lens)],
            lens,
        }
    }

    /// Length of a spectrum: `(Nx/2 + 1) · Ny · Nz`, x fastest.
    pub fn spectrum_len(&self) -> usize {
        self.nxh * self.n[1] * self.n[2]
    }

    /// The spectrum's shape, x fastest: `[Nx/2 + 1, Ny, Nz]`.
    pub fn shape(&self) -> [usize; 3] {
        [self.nxh, self.n[1], self.n[2]]
    }

    /// Entries along x of the half spectrum, `Nx/2 + 1`.
    pub fn nxh(&self) -> usize {
        self.nxh
    }

    /// A zeroed spectrum.
    pub fn zeros_spectrum(&self) -> Vec<Complex64> {
        vec![Complex64::new(0.0, 0.0); self.spectrum_len()]
    }

    /// How many tasks a pass is shared into: one per thread of the current pool, with a
    /// work space each (planes are the unit, so 2D runs serially).
    fn tasks(&mut self) -> usize {
        let t = if self.n[2] > 1 {
            rayon::current_num_threads().min(self.n[2]).max(1)
        } else {
            1
        };
        while self.work.len() < t {
            self.work.push(Work::new(self.lens));
        }
        t
    }

    /// Unnormalised forward transform. `real` is used as scratch and left undefined.
    pub fn forward(&mut self, real: &mut [f64], spec: &mut [Complex64]) {
        use rayon::prelude::*;
        let [nx, ny, nz] = self.n;
        let nxh = self.nxh;
        debug_assert_eq!(real.len(), nx * ny * nz);
        debug_assert_eq!(spec.len(), self.spectrum_len());
        let t = self.tasks();
        let planes = nz.div_ceil(t);
        let r2c = &self.r2c;
        if t == 1 {
            // Without rayon at all: a call from outside a pool would queue a job there.
            let work = &mut self.work[0];
            for (row, out) in real.chunks_exact_mut(nx).zip(spec.chunks_exact_mut(nxh)) {
                r2c.process_with_scratch(row, out, &mut work.row_scratch)
                    .expect("row buffers are sized by the plan");
            }
        } else {
            real.par_chunks_mut(planes * nx * ny)
                .zip(spec.par_chunks_mut(planes * nxh * ny))
                .zip(self.work.par_iter_mut())
                .for_each(|((real, spec), work)| {
                    for (row, out) in real.chunks_exact_mut(nx).zip(spec.chunks_exact_mut(nxh)) {
                        r2c.process_with_scratch(row, out, &mut work.row_scratch)
                            .expect("row buffers are sized by the plan");
                    }
                });
        }
        self.columns(spec, 0, true);
        if nz > 1 {
            self.columns(spec, 1, true);
        }
    }

    /// Inverse transform, normalised so that `inverse(forward(u)) = u`. `spec` is used as
    /// scratch and left undefined.
    pub fn inverse(&mut self, spec: &mut [Complex64], real: &mut [f64]) {
        use rayon::prelude::*;
        let [nx, ny, nz] = self.n;
        let nxh = self.nxh;
        if nz > 1 {
            self.columns(spec, 1, false);
        }
        self.columns(spec, 0, false);
        let scale = 1.0 / (nx * ny * nz) as f64;
        let t = self.tasks();
        let planes = nz.div_ceil(t);
        let c2r = &self.c2r;
        let rows = |real: &mut [f64], spec: &mut [Complex64], work: &mut Work| {
            for (row, inp) in real.chunks_exact_mut(nx).zip(spec.chunks_exact_mut(nxh)) {
                // The imaginary parts of the zero and Nyquist bins are not exactly zero
                // after the column passes; realfft ignores them (and says so).
                let _ = c2r.process_with_scratch(inp, row, &mut work.row_scratch);
                for v in row.iter_mut() {
                    *v *= scale;
                }
            }
        };
        if t == 1 {
            rows(real, spec, &mut self.work[0]);
        } else {
            real.par_chunks_mut(planes * nx * ny)
                .zip(spec.par_chunks_mut(planes * nxh * ny))
                .zip(self.work.par_iter_mut())
                .for_each(|((real, spec), work)| rows(real, spec, work));
        }
    }

    /// The batched pass along y (`axis` 0: lines within each z plane, the planes shared
    /// out) or z (`axis` 1: lines across the planes, the y rows shared out).
    fn columns(&mut self, spec: &mut [Complex64], axis: usize, forward: bool) {
        use rayon::prelude::*;
        let [_, ny, nz] = self.n;
        let nxh = self.nxh;
        let t = self.tasks();
        let plan: &dyn Fft<f64> = if forward {
            self.fwd[axis].as_ref()
        } else {
            self.inv[axis].as_ref()
        };
        let (len, stride, outer, outer_stride) = if axis == 0 {
            (ny, nxh, nz, nxh * ny)
        } else {
            (nz, nxh * ny, ny, nxh)
        };
        assert_eq!(spec.len(), nxh * ny * nz);
        let per = outer.div_ceil(t);
        let ptr = Shared(spec.as_mut_ptr());
        if t == 1 {
            // SAFETY: every line lies within `spec` (checked above), which this call owns.
            unsafe {
                lines(
                    ptr.0,
                    plan,
                    &mut self.work[0],
                    nxh,
                    len,
                    stride,
                    0..outer,
                    outer_stride,
                )
            };
            return;
        }
        self.work[..t]
            .par_iter_mut()
            .enumerate()
            .for_each(|(k, work)| {
                let range = (k * per).min(outer)..((k + 1) * per).min(outer);
                // SAFETY: task k transforms the lines of outer indices `range` alone, and
                // every element of those lines lies within `spec` (checked above); the
                // ranges of the tasks are disjoint.
                unsafe { lines(ptr.get(), plan, work, nxh, len, stride, range, outer_stride) };
            });
    }

    /// Wave number index along each axis of spectrum entry `(i, j, k)`, as signed integers
    /// in `(-N/2, N/2]`.
    pub fn wavenumber(&self, i: usize, j: usize, k: usize) -> [i64; 3] {
        let signed = |m: usize, n: usize| {
            if m <= n / 2 {
                m as i64
            } else {
                m as i64 - n as i64
            }
        };
        [i as i64, signed(j, self.n[1]), signed(k, self.n[2])]
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// Reproducible values in [−½, ½).
    pub(crate) fn pseudo_random(n: usize, seed: u64) -> Vec<f64> {
        let mut s = seed;
        (0..n)
            .map(|_| {
                s ^= s << 13;
                s ^= s >> 7;
                s ^= s << 17;
                (s >> 11) as f64 / (1u64 << 53) as f64 - 0.5
            })
            .collect()
    }

    #[test]
    fn round_trip_2d_and_3d() {
        for grid in [
            Grid::new_2d(12, 20, 1.0, 2.0).unwrap(),
            Grid::new_3d([8, 6, 10], [1.0, 1.0, 1.0]).unwrap(),
        ] {
            let mut fft = PeriodicFft::new(&grid);
            let u = pseudo_random(grid.cells(), 7);
            let mut work = u.clone();
            let mut spec = fft.zeros_spectrum();
            fft.forward(&mut work, &mut spec);
            let mut back = grid.zeros();
            fft.inverse(&mut spec, &mut back);
            let err = u
                .iter()
                .zip(&back)
                .map(|(a, b)| (a - b).abs())
                .fold(0.0, f64::max);
            assert!(err < 1e-14, "round trip error {err}");
        }
    }

    #[test]
    fn matches_direct_dft() {
        let grid = Grid::new_3d([6, 4, 4], [1.0, 1.0, 1.0]).unwrap();
        let mut fft = PeriodicFft::new(&grid);
        let u = pseudo_random(grid.cells(), 3);
        let mut work = u.clone();
        let mut spec = fft.zeros_spectrum();
        fft.forward(&mut work, &mut spec);
        let n = grid.n();
        for (p, q, r) in [(1usize, 3usize, 2usize), (3, 0, 1), (2, 2, 3)] {
            let mut direct = Complex64::new(0.0, 0.0);
            for k in 0..n[2] {
                for j in 0..n[1] {
                    for i in 0..n[0] {
                        let phase = -2.0
                            * std::f64::consts::PI
                            * ((p * i) as f64 / n[0] as f64
                                + (q * j) as f64 / n[1] as f64
                                + (r * k) as f64 / n[2] as f64);
                        direct += u[grid.index(i, j, k)] * Complex64::from_polar(1.0, phase);
                    }
                }
            }
            let got = spec[p + fft.nxh() * (q + n[1] * r)];
            assert!((got - direct).norm() < 1e-12);
        }
    }
}
