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
    /// ([`crate::structure::fe::quadratic::QuadraticSolid`]) takes the rest from [`Law::pk1_shear`].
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

/// Which part of the active tension's Cauchy stress `T a aᵀ` acts (docs/model-notes.md,
/// "The active tension's mean stress").
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ActiveForm {
    /// Eq. 4.2.8 as printed: all of `T a aᵀ`, whose mean `T/D` is a pressure the solid's
    /// volumetric term must carry where the fluid cannot.
    #[default]
    Seed,
    /// Its deviator `T (a aᵀ − I/D)`: the same motion for an incompressible body (the
    /// mean goes into the pressure), and no mean stress for the volumetric term to carry.
    Deviatoric,
}

impl ActiveForm {
    /// Whether this is the default (the seed's), left out of serialised parameters.
    pub fn is_seed(&self) -> bool {
        *self == ActiveForm::Seed
    }
}

/// Active tension along a fibre field (eq. 4.2.8, the corrected form of 4.2.3):
/// `P = J T F f₀ f₀ᵀ / |F f₀|²`, whose Cauchy stress `P Fᵀ / J = T a aᵀ` is a tension `T`
/// along the current fibre direction `a = F f₀ / |F f₀|`; with [`ActiveForm::Deviatoric`]
/// less its mean, `P − J T/D F⁻ᵀ`. Not hyperelastic for a given `T`.
pub struct ActiveTension<const D: usize> {
    /// Unit fibre direction per cell, in the reference configuration.
    pub fibres: Vec<[f64; D]>,
    /// `T(cell, t)`.
    pub tension: Box<dyn Fn(usize, f64) -> f64 + Send + Sync>,
    /// Largest tension, for the stable-step estimate.
    pub max_tension: f64,
    /// All of the stress, or its deviator.
    pub form: ActiveForm,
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
        let j = det(f);
        let s = j * tension / a2;
        let mut p: Mat<D> = std::array::from_fn(|i| std::array::from_fn(|k| s * a[i] * f0[k]));
        if self.form == ActiveForm::Deviatoric {
            let mean = j * tension / D as f64;
            if let Some(f_it) = inverse_transpose(f) {
                for (row, inv) in p.iter_mut().zip(&f_it) {
                    for (v, w) in row.iter_mut().zip(inv) {
                        *v -= mean * w;
                    }
                }
            }
        }
        p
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

/// A stiffness against the change of a shell's thickness alone (docs/model-notes.md, "The
/// shell's thickness"): with `N` the reference through-thickness direction of a cell and
/// `T₁, T₂` an orthonormal pair across it, `λ₃ = J / |F T₁ × F T₂|` is the stretch across
/// the shell (the current thickness over the reference one, at the current area), and
/// `W = k/2 (ln λ₃)²`. It leaves the in-plane stretches, the area and the bending alone:
/// what the fluid resolves of a shell thinner than its grid. Hyperelastic.
#[derive(Clone, Debug, PartialEq)]
pub struct ThicknessStiffness {
    /// Per cell, the tangent pair `[T₁, T₂]` across its reference thickness direction.
    pub tangents: Vec<[[f64; 3]; 2]>,
    /// `k`.
    pub modulus: f64,
}

fn cross(a: &[f64; 3], b: &[f64; 3]) -> [f64; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

impl ThicknessStiffness {
    /// The tangent pairs across per-cell thickness directions `normals` (any length).
    pub fn across(normals: &[[f64; 3]], modulus: f64) -> Self {
        let tangents = normals
            .iter()
            .map(|n| {
                let l = n.iter().map(|v| v * v).sum::<f64>().sqrt();
                let n = n.map(|v| v / l);
                // Any unit vector not along n starts the pair.
                let seed = if n[0].abs() < 0.9 {
                    [1.0, 0.0, 0.0]
                } else {
                    [0.0, 1.0, 0.0]
                };
                let t1 = cross(&n, &seed);
                let l1 = t1.iter().map(|v| v * v).sum::<f64>().sqrt();
                let t1 = t1.map(|v| v / l1);
                [t1, cross(&n, &t1)]
            })
            .collect();
        ThicknessStiffness { tangents, modulus }
    }

    /// `ln λ₃` and the tangent frame of cell `cell` at `F`, or `None` if it has turned
    /// over.
    fn stretch(&self, cell: usize, f: &Mat<3>) -> Option<(f64, Frame)> {
        let [t1, t2] = &self.tangents[cell];
        let (a1, a2) = (mul_vec(f, t1), mul_vec(f, t2));
        let area = cross(&a1, &a2);
        let jp = area.iter().map(|v| v * v).sum::<f64>().sqrt();
        let j = det(f);
        if !(j > 0.0 && jp > 0.0) {
            return None;
        }
        Some((
            (j / jp).ln(),
            Frame {
                a1,
                a2,
                n: area.map(|v| v / jp),
                jp,
            },
        ))
    }
}

/// The current tangents `a₁ = F T₁`, `a₂ = F T₂`, their unit normal `n` and area ratio
/// `J_p = |a₁ × a₂|`.
struct Frame {
    a1: [f64; 3],
    a2: [f64; 3],
    n: [f64; 3],
    jp: f64,
}

impl Law<3> for ThicknessStiffness {
    fn pk1(&self, cell: usize, f: &Mat<3>, _: f64) -> Mat<3> {
        let Some((l3, Frame { a1, a2, n, jp })) = self.stretch(cell, f) else {
            return [[f64::NAN; 3]; 3];
        };
        let Some(fit) = inverse_transpose(f) else {
            return [[f64::NAN; 3]; 3];
        };
        // ∂ ln J / ∂F = F⁻ᵀ; ∂ ln J_p / ∂F = ((a₂ × n) ⊗ T₁ + (n × a₁) ⊗ T₂) / J_p.
        let [t1, t2] = &self.tangents[cell];
        let (g1, g2) = (cross(&a2, &n), cross(&n, &a1));
        let s = self.modulus * l3;
        std::array::from_fn(|i| {
            std::array::from_fn(|j| s * (fit[i][j] - (g1[i] * t1[j] + g2[i] * t2[j]) / jp))
        })
    }
    fn energy_density(&self, cell: usize, f: &Mat<3>, _: f64) -> Option<f64> {
        Some(match self.stretch(cell, f) {
            Some((l3, ..)) => 0.5 * self.modulus * l3 * l3,
            None => f64::INFINITY,
        })
    }
    fn stiffness(&self, _: usize) -> f64 {
        self.modulus
    }
}

/// A barrier against a cell's turning over that is idle while the cell keeps its volume
/// (docs/model-notes.md, "A barrier, not a bulk modulus"): `W = k/2 (ln(J/J₀))²` for
/// `J < J₀`, 0 above. In an immersed body the fluid holds the volume; a bulk modulus
/// fights the interpolated velocity's small divergence with a stress that grows with the
/// modulus, while this acts only on a cell the interpolation error is crushing.
/// Hyperelastic (the stress is continuous at `J₀`).
#[derive(Clone, Debug, PartialEq)]
pub struct InversionBarrier {
    /// `k`.
    pub modulus: f64,
    /// `J₀`, in (0, 1].
    pub onset: f64,
}

impl<const D: usize> Law<D> for InversionBarrier {
    fn pk1(&self, _: usize, f: &Mat<D>, _: f64) -> Mat<D> {
        let j = det(f);
        if j >= self.onset {
            return [[0.0; D]; D];
        }
        let Some(fit) = inverse_transpose(f) else {
            return [[f64::NAN; D]; D];
        };
        if j <= 0.0 {
            return [[f64::NAN; D]; D];
        }
        let s = self.modulus * (j / self.onset).ln();
        fit.map(|r| r.map(|v| s * v))
    }
    fn energy_density(&self, _: usize, f: &Mat<D>, _: f64) -> Option<f64> {
        let j = det(f);
        Some(if j >= self.onset {
            0.0
        } else if j <= 0.0 {
            f64::INFINITY
        } else {
            0.5 * self.modulus * (j / self.onset).ln().powi(2)
        })
    }
    fn stiffness(&self, _: usize) -> f64 {
        self.modulus
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn thickness_law() -> ThicknessStiffness {
        ThicknessStiffness::across(&[[0.3, -0.2, 0.9]], 7.0)
    }

    #[test]
    fn the_thickness_stiffness_is_the_derivative_of_its_energy() {
        let law = thickness_law();
        let f = [[1.1, 0.2, -0.1], [0.05, 0.9, 0.15], [-0.2, 0.1, 1.3]];
        let p = law.pk1(0, &f, 0.0);
        let h = 1e-6;
        for i in 0..3 {
            for j in 0..3 {
                let (mut a, mut b) = (f, f);
                a[i][j] += h;
                b[i][j] -= h;
                let fd = (law.energy_density(0, &a, 0.0).unwrap()
                    - law.energy_density(0, &b, 0.0).unwrap())
                    / (2.0 * h);
                assert!((fd - p[i][j]).abs() < 1e-8, "{i}{j}: {fd} vs {}", p[i][j]);
            }
        }
    }

    #[test]
    fn the_thickness_stiffness_ignores_the_shells_area_and_resists_its_thickness() {
        let law = thickness_law();
        let n = [0.3f64, -0.2, 0.9].map(|v| v / (0.94f64).sqrt());
        let [t1, t2] = law.tangents[0];
        // Any in-plane stretch and shear, with the fibres across the shell kept normal
        // and as long: F = A ⊗ (T₁, T₂) + n ⊗ n. No energy, no stress.
        let (u1, u2) = (
            [
                1.4 * t1[0] + 0.3 * t2[0],
                1.4 * t1[1] + 0.3 * t2[1],
                1.4 * t1[2] + 0.3 * t2[2],
            ],
            t2.map(|v| 0.6 * v),
        );
        let plane: Mat<3> = std::array::from_fn(|i| {
            std::array::from_fn(|j| u1[i] * t1[j] + u2[i] * t2[j] + n[i] * n[j])
        });
        // u1 × u2 is along n (both in the plane), so the thickness stretch is 1.
        assert!(law.energy_density(0, &plane, 0.0).unwrap() < 1e-24);
        assert!(law
            .pk1(0, &plane, 0.0)
            .iter()
            .flatten()
            .all(|v| v.abs() < 1e-12));
        // Thinning the shell by half costs k/2 (ln 2)².
        let thin: Mat<3> = std::array::from_fn(|i| {
            std::array::from_fn(|j| if i == j { 1.0 } else { 0.0 } - 0.5 * n[i] * n[j])
        });
        let w = law.energy_density(0, &thin, 0.0).unwrap();
        assert!((w - 3.5 * 2f64.ln().powi(2)).abs() < 1e-12, "{w}");
        // A rotation changes nothing.
        let (c, s) = (0.6f64, 0.8f64);
        let r = [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]];
        let wr = law.energy_density(0, &mul(&r, &thin), 0.0).unwrap();
        assert!((wr - w).abs() < 1e-12);
    }
}
