//! Restarted flexible GMRES with right preconditioning, in work space made once.
//!
//! Saad's FGMRES(m): the Arnoldi basis is built on `A M⁻¹`, the preconditioned vectors
//! `z_j = M⁻¹ v_j` are kept, so the update needs no extra preconditioner application and
//! the residual it reports is the true residual of `A x = b` (Givens rotations keep it
//! without forming it).

/// The outcome of [`Gmres::solve`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GmresOutcome {
    /// Iterations (operator applications) used.
    pub iterations: usize,
    /// Euclidean norm of the final residual `b − A x`.
    pub residual: f64,
    /// Whether `residual ≤ tol` was reached within the limit.
    pub converged: bool,
}

/// Work space for systems of one size.
#[derive(Clone, Debug)]
pub struct Gmres {
    n: usize,
    m: usize,
    v: Vec<Vec<f64>>,
    z: Vec<Vec<f64>>,
    h: Vec<f64>,
    cs: Vec<f64>,
    sn: Vec<f64>,
    g: Vec<f64>,
    y: Vec<f64>,
    w: Vec<f64>,
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

impl Gmres {
    /// Work space for `n` unknowns and restarts after `m` iterations.
    pub fn new(n: usize, m: usize) -> Self {
        let m = m.max(1);
        Gmres {
            n,
            m,
            v: vec![vec![0.0; n]; m + 1],
            z: vec![vec![0.0; n]; m],
            h: vec![0.0; (m + 1) * m],
            cs: vec![0.0; m],
            sn: vec![0.0; m],
            g: vec![0.0; m + 1],
            y: vec![0.0; m],
            w: vec![0.0; n],
        }
    }

    /// Solves `A x = b` from the guess in `x` until `‖b − A x‖₂ ≤ tol` or `max_iter`
    /// operator applications. `op(v, out)` writes `A v`, `prec(v, out)` writes `M⁻¹ v`.
    pub fn solve(
        &mut self,
        op: &mut dyn FnMut(&[f64], &mut [f64]),
        prec: &mut dyn FnMut(&[f64], &mut [f64]),
        b: &[f64],
        x: &mut [f64],
        tol: f64,
        max_iter: usize,
    ) -> GmresOutcome {
        assert_eq!(b.len(), self.n);
        assert_eq!(x.len(), self.n);
        let m = self.m;
        let mut total = 0;
        loop {
            // r = b − A x into v[0].
            op(x, &mut self.w);
            for ((v, bi), wi) in self.v[0].iter_mut().zip(b).zip(&self.w) {
                *v = bi - wi;
            }
            let beta = dot(&self.v[0], &self.v[0]).sqrt();
            if beta <= tol || total >= max_iter || !beta.is_finite() {
                return GmresOutcome {
                    iterations: total,
                    residual: beta,
                    converged: beta <= tol,
                };
            }
            self.v[0].iter_mut().for_each(|v| *v /= beta);
            self.g.iter_mut().for_each(|v| *v = 0.0);
            self.g[0] = beta;
            let mut k = 0;
            while k < m && total < max_iter {
                prec(&self.v[k], &mut self.z[k]);
                op(&self.z[k], &mut self.w);
                total += 1;
                for i in 0..=k {
                    let hik = dot(&self.w, &self.v[i]);
                    self.h[i * m + k] = hik;
                    for (wj, vj) in self.w.iter_mut().zip(&self.v[i]) {
                        *wj -= hik * vj;
                    }
                }
                let hk1 = dot(&self.w, &self.w).sqrt();
                self.h[(k + 1) * m + k] = hk1;
                if hk1 > 0.0 {
                    for (vj, wj) in self.v[k + 1].iter_mut().zip(&self.w) {
                        *vj = wj / hk1;
                    }
                }
                for i in 0..k {
                    let (a, b) = (self.h[i * m + k], self.h[(i + 1) * m + k]);
                    self.h[i * m + k] = self.cs[i] * a + self.sn[i] * b;
                    self.h[(i + 1) * m + k] = -self.sn[i] * a + self.cs[i] * b;
                }
                let (a, b) = (self.h[k * m + k], self.h[(k + 1) * m + k]);
                let r = a.hypot(b);
                let (c, s) = if r > 0.0 { (a / r, b / r) } else { (1.0, 0.0) };
                self.cs[k] = c;
                self.sn[k] = s;
                self.h[k * m + k] = r;
                self.h[(k + 1) * m + k] = 0.0;
                self.g[k + 1] = -s * self.g[k];
                self.g[k] *= c;
                k += 1;
                if self.g[k].abs() <= tol || hk1 == 0.0 {
                    break;
                }
            }
            // Back substitution for y, then x += Z y.
            for i in (0..k).rev() {
                let mut s = self.g[i];
                for j in i + 1..k {
                    s -= self.h[i * m + j] * self.y[j];
                }
                self.y[i] = s / self.h[i * m + i];
            }
            for j in 0..k {
                let yj = self.y[j];
                for (xi, zi) in x.iter_mut().zip(&self.z[j]) {
                    *xi += yj * zi;
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn solves_a_nonsymmetric_system_with_restarts_and_a_preconditioner() {
        let n = 60;
        // A diagonally weighted convection–diffusion matrix: nonsymmetric, well posed.
        let a = |i: usize, j: usize| -> f64 {
            if i == j {
                2.0 + i as f64 * 0.1
            } else if j == i + 1 {
                -1.3
            } else if i == j + 1 {
                -0.6
            } else {
                0.0
            }
        };
        let exact: Vec<f64> = (0..n).map(|i| (i as f64 * 0.37).sin()).collect();
        let b: Vec<f64> = (0..n)
            .map(|i| (0..n).map(|j| a(i, j) * exact[j]).sum())
            .collect();
        let mut op = |v: &[f64], out: &mut [f64]| {
            for i in 0..n {
                out[i] = (0..n).map(|j| a(i, j) * v[j]).sum();
            }
        };
        for (m, jacobi) in [(8usize, false), (8, true), (80, false)] {
            let mut prec = |v: &[f64], out: &mut [f64]| {
                for i in 0..n {
                    out[i] = if jacobi { v[i] / a(i, i) } else { v[i] };
                }
            };
            let mut g = Gmres::new(n, m);
            let mut x = vec![0.0; n];
            let out = g.solve(&mut op, &mut prec, &b, &mut x, 1e-11, 2000);
            assert!(out.converged, "m = {m}: {out:?}");
            let err = x
                .iter()
                .zip(&exact)
                .fold(0.0f64, |e, (p, q)| e.max((p - q).abs()));
            assert!(err < 1e-9, "m = {m}, jacobi {jacobi}: error {err}");
            let mut r = vec![0.0; n];
            op(&x, &mut r);
            let res = r
                .iter()
                .zip(&b)
                .map(|(p, q)| (p - q).powi(2))
                .sum::<f64>()
                .sqrt();
            assert!((res - out.residual).abs() < 1e-9, "{res} against {out:?}");
        }
    }
}
