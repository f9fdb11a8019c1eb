//! The model in the run's units: Table 3.1's stiffnesses, viscosity and drive force (read
//! per length or per marker), and the fibre model they build, the drive included.

use super::geometry::BellGeometry;
use super::params::{Mode, ProlateBell, TableReading};
use crate::structure::fibre::{CurveSpec, FiberModel, PairForce, Waveform};

/// The seed's Lagrangian spacing (Table 3.2), the unit of the per-marker reading.
pub const TABLE_DS: f64 = 1.0 / 128.0;

impl ProlateBell {
    fn table_factor(&self) -> f64 {
        match self.table_reading {
            TableReading::PerMarker => 1.0 / TABLE_DS,
            TableReading::PerLength => 1.0,
        }
    }

    /// Dynamic viscosity `μ = mu_scale · ρ f_ref L² / Re_ref`.
    pub fn mu(&self) -> f64 {
        self.mu_scale * self.f_ref / self.re_ref
    }

    /// Spring stiffness per unit length.
    pub fn k_s(&self) -> f64 {
        self.ks_scale * self.ks_bar * self.f_ref.powi(2) * self.table_factor()
    }

    /// Beam stiffness per unit length.
    pub fn k_b(&self) -> f64 {
        self.kb_scale * self.kb_bar * self.f_ref.powi(2) * self.table_factor()
    }

    /// Peak drive force per unit length of the driven band.
    pub fn force_density(&self) -> f64 {
        self.force_scale * self.f_mag_bar * self.f_ref.powi(2) * self.table_factor()
    }

    /// The fibre model: springs and beams preferring the resting bell, and in driven mode
    /// the pair force on the lower `drive_fraction` of each half.
    pub fn model(&self, geom: &BellGeometry, mode: Mode) -> FiberModel {
        let mut b = FiberModel::builder();
        b.curve(
            &geom.preferred,
            0,
            &CurveSpec::open(self.k_s(), self.k_b(), geom.ds),
            |len| len,
        );
        if mode == Mode::Driven && self.force_density() > 0.0 {
            b.external(Box::new(PairForce {
                pairs: (0..geom.driven)
                    .map(|i| (i as u32, geom.mirror(i) as u32, geom.ds))
                    .collect(),
                waveform: self.waveform(),
            }));
        }
        b.build(geom.preferred.len())
    }

    /// `F_D(t)` per unit length (eq. 3.2.2).
    pub fn waveform(&self) -> Waveform {
        Waveform::Sine {
            amplitude: self.force_density(),
            frequency: self.f,
            phase: 0.0,
        }
    }
}
