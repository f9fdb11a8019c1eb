//! Material laws: first Piola–Kirchhoff stress `P(F)` per cell, and the strain energy
//! density `W(F)` where the law has one (the force is then exactly `−∂E/∂x`).

use super::tensor::{ddot, det, identity, inverse_transpose, mul, mul_vec, Mat};
use serde::{Deserialize, Serialize};

/// A stress law. `cell` indexes per-cell parameter fields; `t` is time (active laws).
pub trait Law<const D: usize>: Send + Sync {
    /// `P(F)` in cell `cell` at time `t`.
    fn pk1(&self, cell: usize, f: &Mat<D>, t: f64) -> Mat<D>;
    /// `W(F)` per reference volume, if the law is hyperelastic.
    fn energy_density(&self, cell: usize, f: &Mat<D>, t: f64) -> Option<f64>;
    /// A stiffness scale (shear-modulus-like, force per reference area) for the stable-step
    /// estimate and the wave speed.
    fn stiffness(&self, cell: usize) -> f64;
    /// The modulus `κ` of a volumetric term `κ/2 (ln J)²` that [`Law::pk1`] includes (0:
    /// none). An element that evaluates that term from its own dilatation
    /// ([`crate::fe::quadratic::QuadraticSolid`]) takes the rest from [`Law::pk1_shear`].
    fn bulk_modulus(&self, _cell: usize) -> f64 {
        0.0
    }
    /// `P(F)` without the volumetric term of [`Law::bulk_modulus`].
    fn pk1_shear(&self, cell: usize, f: &Mat<D>, t: f64) -> Mat<D> {
        self.pk1(cell, f, t)
    }
    /// `W(F)` without the volumetric term of [`Law::bulk_modulus`].
    fn energy_shear(&self, cell: usize, f: &Mat<D>, t: f64) -> Option<f64> {
        self.energy_density(cell, f, t)
    }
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

/// The shear part of a neo-Hookean law (docs/model-notes.md, "The locking-free solid").
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ShearForm {
    /// The seed's eq. 4.2.2 as printed: `P = η (F − F⁻ᵀ)`, `W = η/2 (I₁ − D) − η ln J`.
    /// Its `−η ln J` carries a small volumetric stiffness of its own (Lamé's λ = κ, μ = η).
    #[default]
    Seed,
    /// Modified invariants (IBAMR's `fe_mechanics` ex0): `P = η J^{-2/D} (F − I₁/D F⁻ᵀ)`,
    /// `W = η/2 (J^{-2/D} I₁ − D)`: no volume change in it at all, so the bulk modulus is
    /// `κ` alone.
    Isochoric,
}

impl ShearForm {
    /// Whether this is the default (the seed's), left out of serialised parameters.
    pub fn is_seed(&self) -> bool {
        *self == ShearForm::Seed
    }
}

/// The seed's neo-Hookean law (eq. 4.2.2) `P = η (F − F⁻ᵀ)` (or its isochoric form,
/// [`ShearForm`]), with an optional volumetric term `κ ln J F⁻ᵀ` (energy `κ/2 (ln J)²`):
/// `W = η/2 (tr FᵀF − D) − η ln J + κ/2 (ln J)²`. `η` may vary by cell (eqs.
/// 4.2.11–4.2.12).
#[derive(Clone, Debug, PartialEq)]
pub struct NeoHookean {
    /// Shear modulus per cell (one value: uniform).
    pub eta: Vec<f64>,
    /// Bulk modulus of the volumetric term (0: none).
    pub kappa: f64,
    /// The shear part's form.
    pub shear: ShearForm,
}

impl NeoHookean {
    /// A uniform law.
    pub fn uniform(eta: f64, kappa: f64) -> Self {
        NeoHookean {
            eta: vec![eta],
            kappa,
            shear: ShearForm::Seed,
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
    fn pk1(&self, cell: usize, f: &Mat<D>, t: f64) -> Mat<D> {
        let mut p = self.pk1_shear(cell, f, t);
        let j = det(f);
        if self.kappa != 0.0 && j > 0.0 {
            let Some(fit) = inverse_transpose(f) else {
                return [[f64::NAN; D]; D];
            };
            let vol = self.kappa * j.ln();
            for a in 0..D {
                for b in 0..D {
                    p[a][b] += vol * fit[a][b];
                }
            }
        }
        p
    }
    fn energy_density(&self, cell: usize, f: &Mat<D>, t: f64) -> Option<f64> {
        let j = det(f);
        if j <= 0.0 {
            return Some(f64::INFINITY);
        }
        let lj = j.ln();
        self.energy_shear(cell, f, t)
            .map(|w| w + 0.5 * self.kappa * lj * lj)
    }
    fn stiffness(&self, cell: usize) -> f64 {
        self.eta(cell) + self.kappa
    }
    fn bulk_modulus(&self, _cell: usize) -> f64 {
        self.kappa
    }
    fn pk1_shear(&self, cell: usize, f: &Mat<D>, _: f64) -> Mat<D> {
        let eta = self.eta(cell);
        let Some(fit) = inverse_transpose(f) else {
            return [[f64::NAN; D]; D];
        };
        match self.shear {
            ShearForm::Seed => {
                std::array::from_fn(|a| std::array::from_fn(|b| eta * (f[a][b] - fit[a][b])))
            }
            ShearForm::Isochoric => {
                let j = det(f);
                if j <= 0.0 {
                    return [[f64::NAN; D]; D];
                }
                let s = eta * j.powf(-2.0 / D as f64);
                let i1 = ddot(f, f) / D as f64;
                std::array::from_fn(|a| std::array::from_fn(|b| s * (f[a][b] - i1 * fit[a][b])))
            }
        }
    }
    fn energy_shear(&self, cell: usize, f: &Mat<D>, _: f64) -> Option<f64> {
        let j = det(f);
        if j <= 0.0 {
            return Some(f64::INFINITY);
        }
        let eta = self.eta(cell);
        Some(match self.shear {
            ShearForm::Seed => 0.5 * eta * (ddot(f, f) - D as f64) - eta * j.ln(),
            ShearForm::Isochoric => 0.5 * eta * (j.powf(-2.0 / D as f64) * ddot(f, f) - D as f64),
        })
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
