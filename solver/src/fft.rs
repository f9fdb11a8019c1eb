//! Real-to-complex FFTs of periodic grid fields in 2D and 3D.
//!
//! Rows (x) use realfft; the y and z passes gather a few neighbouring columns into a
//! contiguous buffer, transform them as one batch and scatter them back. This avoids full
//! transposes and a second field-sized array (measured 1.07–1.36× faster than transposes
//! on this machine, `shared/reference/perf_limits.md`). All buffers are allocated in
//! [`PeriodicFft::new`]; a transform allocates nothing.

use crate::grid::Grid;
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
    row_scratch: Vec<Complex64>,
    col_buf: Vec<Complex64>,
    col_scratch: Vec<Complex64>,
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
        let zero = Complex64::new(0.0, 0.0);
        PeriodicFft {
            n,
            nxh: n[0] / 2 + 1,
            r2c,
            c2r,
            fwd,
            inv,
            row_scratch: vec![zero; row_scratch_len],
            col_buf: vec![zero; BLOCK * n[1].max(n[2])],
            col_scratch: vec![zero; col_scratch_len],
        }
    }

    /// Length of a spectrum: `(Nx/2 + 1) · Ny · Nz`, x fastest.
    pub fn spectrum_len(&self) -> usize {
        self.nxh * self.n[1] * self.n[2]
    }

    /// Entries along x of the half spectrum, `Nx/2 + 1`.
    pub fn nxh(&self) -> usize {
        self.nxh
    }

    /// A zeroed spectrum.
    pub fn zeros_spectrum(&self) -> Vec<Complex64> {
        vec![Complex64::new(0.0, 0.0); self.spectrum_len()]
    }

    /// Unnormalised forward transform. `real` is used as scratch and left undefined.
    pub fn forward(&mut self, real: &mut [f64], spec: &mut [Complex64]) {
        let [nx, ny, nz] = self.n;
        let nxh = self.nxh;
        debug_assert_eq!(real.len(), nx * ny * nz);
        debug_assert_eq!(spec.len(), self.spectrum_len());
        for (row, out) in real.chunks_exact_mut(nx).zip(spec.chunks_exact_mut(nxh)) {
            self.r2c
                .process_with_scratch(row, out, &mut self.row_scratch)
                .expect("row buffers are sized by the plan");
        }
        self.columns(spec, 0, true);
        if nz > 1 {
            self.columns(spec, 1, true);
        }
    }

    /// Inverse transform, normalised so that `inverse(forward(u)) = u`. `spec` is used as
    /// scratch and left undefined.
    pub fn inverse(&mut self, spec: &mut [Complex64], real: &mut [f64]) {
        let [nx, ny, nz] = self.n;
        let nxh = self.nxh;
        if nz > 1 {
            self.columns(spec, 1, false);
        }
        self.columns(spec, 0, false);
        let scale = 1.0 / (nx * ny * nz) as f64;
        for (row, inp) in real.chunks_exact_mut(nx).zip(spec.chunks_exact_mut(nxh)) {
            // The imaginary parts of the kx = 0 and Nyquist entries are round-off of a real
            // field; realfft drops them and says so, which is what we want.
            let _ = self
                .c2r
                .process_with_scratch(inp, row, &mut self.row_scratch);
            for v in row.iter_mut() {
                *v *= scale;
            }
        }
    }

    /// Batched complex FFTs along y (`axis = 0`) or z (`axis = 1`).
    fn columns(&mut self, spec: &mut [Complex64], axis: usize, forward: bool) {
        let [_, ny, nz] = self.n;
        let nxh = self.nxh;
        let plan = if forward {
            &self.fwd[axis]
        } else {
            &self.inv[axis]
        };
        // Columns run along `len` entries spaced `stride` apart; `outer` counts the
        // independent families of columns, each holding `nxh` adjacent columns.
        let (len, stride, outer, outer_stride) = if axis == 0 {
            (ny, nxh, nz, nxh * ny)
        } else {
            (nz, nxh * ny, ny, nxh)
        };
        for o in 0..outer {
            let base = o * outer_stride;
            let mut i0 = 0;
            while i0 < nxh {
                let b = BLOCK.min(nxh - i0);
                let buf = &mut self.col_buf[..b * len];
                for m in 0..len {
                    let src = &spec[base + m * stride + i0..base + m * stride + i0 + b];
                    for (c, v) in src.iter().enumerate() {
                        buf[c * len + m] = *v;
                    }
                }
                plan.process_with_scratch(buf, &mut self.col_scratch);
                for m in 0..len {
                    let dst = &mut spec[base + m * stride + i0..base + m * stride + i0 + b];
                    for (c, v) in dst.iter_mut().enumerate() {
                        *v = buf[c * len + m];
                    }
                }
                i0 += b;
            }
        }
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
mod tests {
    use super::*;

    fn pseudo_random(n: usize, seed: u64) -> Vec<f64> {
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
