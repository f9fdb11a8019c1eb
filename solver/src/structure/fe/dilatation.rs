//! The volumetric term over patches of cells (F-bar-patch style, de Souza Neto et al.
//! 2005): `E_vol = Σ_P V_P κ_P/2 (ln J̄_P)²` with `J̄_P = Σ_{c∈P} V_c J_c / V_P`, one
//! dilatation per patch instead of one per cell. Its force on node k is that of the
//! pressure `p̄_P = κ_P ln J̄_P / J̄_P` in every cell of the patch, `−p̄_P Σ_c V_c J_c F_c⁻ᵀ ∇φ_k`.
//!
//! Why: on the immersed bell, the nodes through the thin shell stand much closer than the
//! grid spacing, and their relative motion comes from a velocity interpolated over four
//! cells; a volume constraint per cell turns that motion into volumetric stress. A patch
//! spanning the shell's thickness (a column of the structured bell mesh) asks for one
//! volume per column (docs/model-notes.md, "The locking-free solid").

/// Patches of cells and the scratch of their dilatations.
///
/// With a stabilising modulus `k`, each cell also stores `V_c k/2 (ln J_c − ln J̄_P)²`:
/// the cells of a patch could otherwise trade volume among themselves for nothing (one
/// shrinking as its neighbour grows), and turn over. `k` is a modulus of its own, not a
/// share of `κ`, so that raising `κ` stiffens only the patch's volume.
#[derive(Clone, Debug)]
pub struct Patches {
    patch: Vec<u32>,
    cell_volume: Vec<f64>,
    volume: Vec<f64>,
    current: Vec<f64>,
    kappa_volume: Vec<f64>,
    /// Per patch `Σ_c V_c k d_c` (scratch).
    deviation: Vec<f64>,
    /// Per cell, the coefficient `c` of its volumetric stress `c J F⁻ᵀ`.
    coefficient: Vec<f64>,
    /// The stabilising modulus `k` (0: none).
    pub stabilization: f64,
}

impl Patches {
    /// Patches `patch[c]` (numbered from 0) of cells of reference volume `volume(c)`.
    pub fn new(patch: Vec<u32>, volume: impl Fn(usize) -> f64) -> Self {
        let n = patch.iter().map(|&p| p as usize + 1).max().unwrap_or(0);
        let cell_volume: Vec<f64> = (0..patch.len()).map(volume).collect();
        let mut v = vec![0.0; n];
        for (c, &p) in patch.iter().enumerate() {
            v[p as usize] += cell_volume[c];
        }
        Patches {
            coefficient: vec![0.0; patch.len()],
            patch,
            cell_volume,
            volume: v,
            current: vec![0.0; n],
            kappa_volume: vec![0.0; n],
            deviation: vec![0.0; n],
            stabilization: 0.0,
        }
    }

    /// Number of cells the patches cover.
    pub fn cells(&self) -> usize {
        self.patch.len()
    }

    /// Sets every cell's volumetric coefficient from the cells' `V_c J_c` (`vj`; for a
    /// quadratic element its `V_e J̄_e`) and bulk moduli times volume (`kv`), summing in
    /// cell order (the same sums for any number of threads). The energy
    /// `Σ_P V_P κ_P/2 (ln J̄_P)² + Σ_c V_c k/2 d_c²`, `d_c = ln J_c − ln J̄_P`, has the
    /// stress `c_c J F⁻ᵀ` in cell `c` with `c_c = κ_P ln J̄_P / J̄_P − D_P / (J̄_P V_P) +
    /// k d_c / J_c`, `D_P = Σ_{c∈P} V_c k d_c`. A patch or cell turned inside out gets a
    /// NaN coefficient, which the forces carry to the guard.
    pub fn update(&mut self, vj: &[f64], kv: &[f64]) {
        self.current.iter_mut().for_each(|v| *v = 0.0);
        self.kappa_volume.iter_mut().for_each(|v| *v = 0.0);
        self.deviation.iter_mut().for_each(|v| *v = 0.0);
        for (c, &p) in self.patch.iter().enumerate() {
            self.current[p as usize] += vj[c];
            self.kappa_volume[p as usize] += kv[c];
        }
        let k = self.stabilization;
        if k != 0.0 {
            for (c, &p) in self.patch.iter().enumerate() {
                let p = p as usize;
                let d =
                    (vj[c] / self.cell_volume[c]).ln() - (self.current[p] / self.volume[p]).ln();
                self.deviation[p] += self.cell_volume[c] * k * d;
            }
        }
        for (c, &p) in self.patch.iter().enumerate() {
            let p = p as usize;
            let jp = self.current[p] / self.volume[p];
            let kappa = self.kappa_volume[p] / self.volume[p];
            let jc = vj[c] / self.cell_volume[c];
            if !(jp > 0.0 && jc > 0.0) {
                self.coefficient[c] = if kappa == 0.0 && k == 0.0 {
                    0.0
                } else {
                    f64::NAN
                };
                continue;
            }
            let mut coeff = kappa * jp.ln() / jp;
            if k != 0.0 {
                coeff += -self.deviation[p] / (jp * self.volume[p]) + k * (jc.ln() - jp.ln()) / jc;
            }
            self.coefficient[c] = coeff;
        }
    }

    /// The coefficient `c` of cell `c`'s volumetric stress `c J F⁻ᵀ`, as of the last
    /// [`Patches::update`].
    #[inline]
    pub fn coefficient(&self, c: usize) -> f64 {
        self.coefficient[c]
    }

    /// The volumetric energy for the cells' `V_c J_c` and `κ_c V_c`.
    pub fn energy(&self, vj: &[f64], kv: &[f64]) -> f64 {
        let n = self.volume.len();
        let (mut cur, mut kvp) = (vec![0.0; n], vec![0.0; n]);
        for (c, &p) in self.patch.iter().enumerate() {
            cur[p as usize] += vj[c];
            kvp[p as usize] += kv[c];
        }
        let mut e = 0.0;
        for p in 0..n {
            let j = cur[p] / self.volume[p];
            if kvp[p] != 0.0 {
                e += if j > 0.0 {
                    0.5 * kvp[p] * j.ln().powi(2)
                } else {
                    f64::INFINITY
                };
            }
        }
        if self.stabilization != 0.0 {
            for (c, &p) in self.patch.iter().enumerate() {
                let p = p as usize;
                let (jc, jp) = (vj[c] / self.cell_volume[c], cur[p] / self.volume[p]);
                e += if jc > 0.0 && jp > 0.0 {
                    0.5 * self.cell_volume[c] * self.stabilization * (jc.ln() - jp.ln()).powi(2)
                } else {
                    f64::INFINITY
                };
            }
        }
        e
    }
}

/// Which cells one dilatation is taken over.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DilatationPatch {
    /// Each cell (a linear cell, or a quadratic element) alone.
    #[default]
    Cell,
    /// Each through-thickness column of a structured shell mesh (the bell's block).
    Column,
}

impl DilatationPatch {
    /// Whether this is the default (per cell), left out of serialised parameters.
    pub fn is_cell(&self) -> bool {
        *self == DilatationPatch::Cell
    }
}
