//! Material laws: first Piola–Kirchhoff stress `P(F)` per cell, and the strain energy
//! density `W(F)` where the law has one (the force is then exactly `−∂E/∂x`).

use super::tensor::{ddot, det, identity, inverse_transpose, mul, mul_vec, Mat};

/// A stress law. `cell` indexes per-cell parameter fields; `t` is time (active laws).
pub trait Law<const D: usize>: Send + Sync {
    /// `P(F)` in cell `cell` at time `t`.
    fn pk1(&self, cell: usize, f: &Mat<D>, t: f64) -> Mat<D>;
    /// `W(F)` per reference volume, if the law is hyperelastic.
    fn energy_density(&self, cell: usize, f: &Mat<D>, t: f64) -> Option<f64>;
    /// A stiffness scale (shear-modulus-like, force per reference area) for the stable-step
    /// estimate and the wave speed.
    fn stiffness(&self, cell: usize) -> f64;
}

/// `P = c F`, `W = c/2 |F|²`: the law of IBAMR's thick-ring examples (`c = μ_s / w`), a
/// continuum of zero-rest-length springs.
#[derive(Clone, Debug, PartialEq)]
pub struct LinearFibres {
    /// `c`.
    pub c: f64,
}

impl<const D: usize> Law<D> for LinearFibres {
    fn pk1(&self, _: usize, f: &Mat<D>, _: f64) -> Mat<D> {
        f.map(|r| r.map(|v| self.c * v))
    }
    fn energy_density(&self, _: usize, f: &Mat<D>, _: f64) -> Option<f64> {
        Some(0.5 * self.c * ddot(f, f))
    }
    fn stiffness(&self, _: usize) -> f64 {
        self.c
    }
}

/// The seed's neo-Hookean law (eq. 4.2.2) `P = η (F − F⁻ᵀ)`, with an optional volumetric
/// term `κ ln J F⁻ᵀ` (energy `κ/2 (ln J)²`): `W = η/2 (tr FᵀF − D) − η ln J + κ/2 (ln J)²`.
/// `η` may vary by cell (eqs. 4.2.11–4.2.12).
#[derive(Clone, Debug, PartialEq)]
pub struct NeoHookean {
    /// Shear modulus per cell (one value: uniform).
    pub eta: Vec<f64>,
    /// Bulk modulus of the volumetric term (0: none).
    pub kappa: f64,
}

impl NeoHookean {
    /// A uniform law.
    pub fn uniform(eta: f64, kappa: f64) -> Self {
        NeoHookean {
            eta: vec![eta],
            kappa,
        }
    }
    #[inline]
    fn eta(&self, cell: usize) -> f64 {
        if self.eta.len() == 1 {
            self.eta[0]
        } else {
            self.eta[cell]
        }
    }
}

impl<const D: usize> Law<D> for NeoHookean {
    fn pk1(&self, cell: usize, f: &Mat<D>, _: f64) -> Mat<D> {
        let eta = self.eta(cell);
        let Some(fit) = inverse_transpose(f) else {
            return [[f64::NAN; D]; D];
        };
        let j = det(f);
        let vol = if self.kappa != 0.0 && j > 0.0 {
            self.kappa * j.ln()
        } else {
            0.0
        };
        std::array::from_fn(|a| {
            std::array::from_fn(|b| eta * (f[a][b] - fit[a][b]) + vol * fit[a][b])
        })
    }
    fn energy_density(&self, cell: usize, f: &Mat<D>, _: f64) -> Option<f64> {
        let j = det(f);
        if j <= 0.0 {
            return Some(f64::INFINITY);
        }
        let eta = self.eta(cell);
        let lj = j.ln();
        Some(0.5 * eta * (ddot(f, f) - D as f64) - eta * lj + 0.5 * self.kappa * lj * lj)
    }
    fn stiffness(&self, cell: usize) -> f64 {
        self.eta(cell) + self.kappa
    }
}

/// Active tension along a fibre field (eq. 4.2.8, the corrected form of 4.2.3):
/// `P = J T F f₀ f₀ᵀ / |F f₀|²`, whose Cauchy stress `P Fᵀ / J = T a aᵀ` is a tension `T`
/// along the current fibre direction `a = F f₀ / |F f₀|`. Not hyperelastic for a given `T`.
pub struct ActiveTension<const D: usize> {
    /// Unit fibre direction per cell, in the reference configuration.
    pub fibres: Vec<[f64; D]>,
    /// `T(cell, t)`.
    pub tension: Box<dyn Fn(usize, f64) -> f64 + Send + Sync>,
    /// Largest tension, for the stable-step estimate.
    pub max_tension: f64,
}

impl<const D: usize> Law<D> for ActiveTension<D> {
    fn pk1(&self, cell: usize, f: &Mat<D>, t: f64) -> Mat<D> {
        let tension = (self.tension)(cell, t);
        if tension == 0.0 {
            return [[0.0; D]; D];
        }
        let f0 = &self.fibres[cell];
        let a = mul_vec(f, f0);
        let a2: f64 = a.iter().map(|v| v * v).sum();
        let s = det(f) * tension / a2;
        std::array::from_fn(|i| std::array::from_fn(|j| s * a[i] * f0[j]))
    }
    fn energy_density(&self, _: usize, _: &Mat<D>, _: f64) -> Option<f64> {
        None
    }
    fn stiffness(&self, _: usize) -> f64 {
        self.max_tension
    }
}

/// Cauchy stress `σ = P Fᵀ / J`.
pub fn cauchy<const D: usize>(p: &Mat<D>, f: &Mat<D>) -> Mat<D> {
    let j = det(f);
    let ft = super::tensor::transpose(f);
    mul(p, &ft).map(|r| r.map(|v| v / j))
}

/// `F = I`: every law here is stress-free there (tension aside).
pub fn reference_is_stress_free<const D: usize, L: Law<D>>(law: &L) -> bool {
    let p = law.pk1(0, &identity::<D>(), 0.0);
    p.iter().flatten().all(|v| v.abs() < 1e-14)
}
