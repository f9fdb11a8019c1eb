//! An elastic body of linear simplices coupled to the fluid as in IBAMR's IBFE: nodal
//! forces from the weak form, a lumped-mass projection to a nodal force density, and
//! spreading and interpolation at quadrature points spaced at most `h / point_density` in
//! the current configuration (cells bisected along their longest current edge, recomputed
//! every step as IBAMR recomputes its point counts).
//!
//! Choices (docs/model-notes.md, "IBFE"):
//! * Nodal forces `f_k = −Σ_c V_c P_c ∇φ_k` — the weak form `−∫ P : ∇φ_k dX` (seed eq.
//!   2.3.14) without the boundary term, IBAMR's default (`split_forces = false`): the
//!   unified form carries the surface traction `−P N` as part of the interior term.
//! * Lumped mass `M_kk = Σ_c V_c / (D + 1)`, so `F = M⁻¹ f` is a diagonal scaling and the
//!   pair spread `S F`, interpolate `U = M⁻¹ Sᵀ u h^D` (eq. 2.3.24) is adjoint: the power the
//!   body puts into the fluid is `Σ_k f_k · U_k` exactly.

use super::material::Law;
use super::mesh::Mesh;
use super::quadrature::Rules;
use super::tensor::det;
use crate::coupling::{interpolate, spread};
use crate::grid::Grid;
use crate::guard::{Divergence, GuardLimits};
use crate::structure::Immersed;

/// Points in 3D cells are capped at level 3 (512 per cell), in 2D at level 5 (1024).
fn max_level(dim: usize) -> usize {
    if dim == 3 {
        3
    } else {
        5
    }
}

/// The boundary facets and their quadrature, for split forces.
struct Split<const D: usize> {
    facets: Vec<(u32, u8)>,
    rules: Rules,
    points: Vec<([f64; D], [f64; D])>,
}

/// An IBFE body.
pub struct FeBody<const D: usize> {
    /// The mesh (reference configuration).
    pub mesh: Mesh<D>,
    laws: Vec<Box<dyn Law<D>>>,
    mass: Vec<f64>,
    /// Quadrature points per grid cell per direction (IBAMR's `IB_point_density`, 2).
    pub point_density: f64,
    /// Spread the surface traction `−P N` at the boundary instead of through the nodal
    /// projection (IBAMR's `split_forces`); off by default, as in IBAMR.
    split: Option<Split<D>>,
    nodal: Vec<[f64; D]>,
    qp_x: Vec<[f64; D]>,
    qp_v: Vec<[f64; D]>,
    qp: Vec<Qp>,
    stack: Vec<Piece<D>>,
    /// Positions and spacing the points were last placed for: a step spreads and then
    /// interpolates at the same midpoint positions, and placing once serves both.
    placed_x: Vec<[f64; D]>,
    placed_spacing: f64,
}

/// A piece of a cell being bisected: barycentric and physical vertices, and depth.
type Piece<const D: usize> = ([[f64; 4]; 4], [[f64; D]; 4], u32);

/// A quadrature point: its cell, barycentric coordinates and weight (reference volume).
#[derive(Clone, Copy, Debug)]
struct Qp {
    cell: u32,
    lam: [f64; 4],
    w: f64,
}

/// Deepest bisection of one cell (2^16 points): a cell stretched past that is a lost run,
/// which the guard reports through the marker spacing it leaves.
const MAX_DEPTH: u32 = 16;

impl<const D: usize> FeBody<D> {
    /// A body of `mesh` with the stress laws `laws` (their stresses add).
    pub fn new(mesh: Mesh<D>, laws: Vec<Box<dyn Law<D>>>) -> Self {
        let mut mass = vec![0.0; mesh.node_count()];
        for c in 0..mesh.cell_count() {
            let share = mesh.volume(c) / (D + 1) as f64;
            for &n in mesh.cell(c) {
                mass[n as usize] += share;
            }
        }
        let n = mesh.node_count();
        FeBody {
            mesh,
            laws,
            mass,
            point_density: 2.0,
            split: None,
            nodal: vec![[0.0; D]; n],
            qp_x: Vec::new(),
            qp_v: Vec::new(),
            qp: Vec::new(),
            stack: Vec::new(),
            placed_x: Vec::new(),
            placed_spacing: 0.0,
        }
    }

    /// Spreads the surface traction `−P N` from points on the boundary facets, and only the
    /// interior part of the force through the nodal projection (IBAMR's `split_forces =
    /// true`, its examples ex0–ex3). The pair is then adjoint only up to that surface term.
    pub fn with_split_forces(mut self) -> Self {
        self.split = Some(Split {
            facets: self.mesh.boundary_facets(),
            rules: Rules::new(D - 1, max_level(D)),
            points: Vec::new(),
        });
        self
    }

    /// The total stress `P` of cell `c`.
    fn stress(&self, c: usize, x: &[[f64; D]], t: f64) -> super::tensor::Mat<D> {
        let f = self.mesh.deformation_gradient(c, x);
        let mut p = [[0.0; D]; D];
        for law in &self.laws {
            let q = law.pk1(c, &f, t);
            for i in 0..D {
                for j in 0..D {
                    p[i][j] += q[i][j];
                }
            }
        }
        p
    }

    /// Positions of the quadrature points last placed.
    pub fn quadrature_positions(&self) -> &[[f64; D]] {
        &self.qp_x
    }

    /// Lumped nodal masses (reference volumes).
    pub fn lumped_mass(&self) -> &[f64] {
        &self.mass
    }

    /// The nodal forces `f_k = −∫ P : ∇φ_k dX` at positions `x`, into `out`.
    pub fn nodal_forces(&self, t: f64, x: &[[f64; D]], out: &mut [[f64; D]]) {
        out.iter_mut().for_each(|f| *f = [0.0; D]);
        for c in 0..self.mesh.cell_count() {
            let p = self.stress(c, x, t);
            let v = self.mesh.volume(c);
            for (&n, g) in self.mesh.cell(c).iter().zip(self.mesh.gradients(c)) {
                let node = &mut out[n as usize];
                for i in 0..D {
                    node[i] -= v * (0..D).map(|j| p[i][j] * g[j]).sum::<f64>();
                }
            }
        }
    }

    /// Places the quadrature points of every cell at positions `x`: each cell is bisected
    /// along its longest current edge until no edge of a piece exceeds `h / point_density`,
    /// and each piece contributes its centroid with its (exactly halved) share of the
    /// volume. Flat and stretched cells get points only where they are long — the thin
    /// bell needs a tenth of the points an isotropic rule would give it.
    /// Does nothing when the points already stand for these positions and this grid.
    pub fn place_points(&mut self, grid: &Grid, x: &[[f64; D]]) {
        let spacing = grid.h_min() / self.point_density;
        if spacing == self.placed_spacing && self.placed_x.as_slice() == x {
            return;
        }
        self.placed_spacing = spacing;
        self.placed_x.clear();
        self.placed_x.extend_from_slice(x);
        // Neighbouring centroids of pieces no longer than 2s lie about s apart.
        let s2 = 4.0 * spacing * spacing;
        self.qp_x.clear();
        self.qp.clear();
        let k = D + 1;
        let mut stack = std::mem::take(&mut self.stack);
        for c in 0..self.mesh.cell_count() {
            let nodes = self.mesh.cell(c);
            let mut bary = [[0.0; 4]; 4];
            let mut phys = [[0.0; D]; 4];
            for j in 0..k {
                bary[j][j] = 1.0;
                phys[j] = x[nodes[j] as usize];
            }
            let volume = self.mesh.volume(c);
            stack.push((bary, phys, 0));
            while let Some((b, p, depth)) = stack.pop() {
                let mut longest = (0.0, 0, 0);
                for i in 0..k {
                    for j in i + 1..k {
                        let d2: f64 = (0..D).map(|a| (p[i][a] - p[j][a]).powi(2)).sum();
                        if d2 > longest.0 {
                            longest = (d2, i, j);
                        }
                    }
                }
                if longest.0 <= s2 || depth >= MAX_DEPTH {
                    let mut lam = [0.0; 4];
                    let mut pos = [0.0; D];
                    for v in 0..k {
                        for j in 0..k {
                            lam[j] += b[v][j] / k as f64;
                        }
                        for a in 0..D {
                            pos[a] += p[v][a] / k as f64;
                        }
                    }
                    self.qp.push(Qp {
                        cell: c as u32,
                        lam,
                        w: volume / (1u64 << depth) as f64,
                    });
                    self.qp_x.push(pos);
                    continue;
                }
                let (_, i, j) = longest;
                let mb: [f64; 4] = std::array::from_fn(|a| 0.5 * (b[i][a] + b[j][a]));
                let mp: [f64; D] = std::array::from_fn(|a| 0.5 * (p[i][a] + p[j][a]));
                let (mut b1, mut p1) = (b, p);
                b1[i] = mb;
                p1[i] = mp;
                let (mut b2, mut p2) = (b, p);
                b2[j] = mb;
                p2[j] = mp;
                stack.push((b1, p1, depth + 1));
                stack.push((b2, p2, depth + 1));
            }
        }
        self.stack = stack;
    }

    /// Number of quadrature points placed at the last spread or interpolation.
    pub fn quadrature_points(&self) -> usize {
        self.qp_x.len()
    }

    /// Current volume `Σ V_c J_c`.
    pub fn volume(&self, x: &[[f64; D]]) -> f64 {
        self.mesh.current_volume(x)
    }

    /// Largest stiffness of the laws (for the stable-step estimate).
    pub fn stiffness(&self) -> f64 {
        (0..self.mesh.cell_count())
            .map(|c| self.laws.iter().map(|l| l.stiffness(c)).sum::<f64>())
            .fold(0.0, f64::max)
    }
}

impl<const D: usize> Immersed<D> for FeBody<D> {
    fn node_count(&self) -> usize {
        self.mesh.node_count()
    }

    fn spread_force(&mut self, grid: &Grid, t: f64, x: &[[f64; D]], f: &mut [Vec<f64>]) {
        let mut nodal = std::mem::take(&mut self.nodal);
        self.nodal_forces(t, x, &mut nodal);
        let mut split = self.split.take();
        if let Some(split) = &mut split {
            split.points.clear();
            // Take the boundary term ∫ P N φ_k dA back out of the nodal forces; it is spread
            // from the boundary itself below.
            let spacing = grid.h_min() / self.point_density;
            for &(c, m) in &split.facets {
                let (c, m) = (c as usize, m as usize);
                let p = self.stress(c, x, t);
                let n = self.mesh.facet_normal(c, m);
                let pn: [f64; D] = std::array::from_fn(|i| (0..D).map(|j| p[i][j] * n[j]).sum());
                let cell = self.mesh.cell(c);
                let mut slots = [0usize; 3];
                for (slot, j) in (0..=D).filter(|&j| j != m).enumerate() {
                    slots[slot] = cell[j] as usize;
                }
                let verts = &slots[..D];
                for &k in verts {
                    for i in 0..D {
                        nodal[k][i] += pn[i] / D as f64;
                    }
                }
                let mut edge = 0.0f64;
                for a in 0..verts.len() {
                    for b in a + 1..verts.len() {
                        let d: f64 = (0..D)
                            .map(|i| (x[verts[a]][i] - x[verts[b]][i]).powi(2))
                            .sum();
                        edge = edge.max(d.sqrt());
                    }
                }
                let level = split.rules.level_for(edge, spacing);
                let count = split.rules.count(level) as f64;
                for lam in split.rules.points(level).chunks_exact(D) {
                    let pos: [f64; D] = std::array::from_fn(|i| {
                        verts.iter().zip(lam).map(|(&k, l)| l * x[k][i]).sum()
                    });
                    split
                        .points
                        .push((pos, std::array::from_fn(|i| -pn[i] / count)));
                }
            }
        }
        for (fk, m) in nodal.iter_mut().zip(&self.mass) {
            for v in fk.iter_mut() {
                *v /= m;
            }
        }
        self.place_points(grid, x);
        // The force at a point: the interpolated nodal density times the point's weight.
        self.qp_v.clear();
        for q in &self.qp {
            let nodes = self.mesh.cell(q.cell as usize);
            let mut v = [0.0; D];
            for (j, &n) in nodes.iter().enumerate() {
                for i in 0..D {
                    v[i] += q.lam[j] * q.w * nodal[n as usize][i];
                }
            }
            self.qp_v.push(v);
        }
        if let Some(split) = &split {
            for (pos, force) in &split.points {
                self.qp_x.push(*pos);
                self.qp_v.push(*force);
            }
        }
        self.split = split;
        spread(grid, &self.qp_x, &self.qp_v, f);
        // Back to the volume points alone, which interpolation reuses.
        self.qp_x.truncate(self.qp.len());
        self.nodal = nodal;
    }

    fn interpolate_velocity(
        &mut self,
        grid: &Grid,
        u: &[Vec<f64>],
        x: &[[f64; D]],
        out: &mut [[f64; D]],
    ) {
        self.place_points(grid, x);
        self.qp_v.resize(self.qp_x.len(), [0.0; D]);
        interpolate(grid, u, &self.qp_x, &mut self.qp_v);
        out.iter_mut().for_each(|o| *o = [0.0; D]);
        for (q, v) in self.qp.iter().zip(&self.qp_v) {
            let nodes = self.mesh.cell(q.cell as usize);
            for (j, &n) in nodes.iter().enumerate() {
                for i in 0..D {
                    out[n as usize][i] += q.lam[j] * q.w * v[i];
                }
            }
        }
        for (o, m) in out.iter_mut().zip(&self.mass) {
            for v in o.iter_mut() {
                *v /= m;
            }
        }
    }

    fn energy(&self, x: &[[f64; D]]) -> f64 {
        let mut e = 0.0;
        for c in 0..self.mesh.cell_count() {
            let f = self.mesh.deformation_gradient(c, x);
            for law in &self.laws {
                if let Some(w) = law.energy_density(c, &f, 0.0) {
                    e += self.mesh.volume(c) * w;
                }
            }
        }
        e
    }

    fn check(&self, _grid: &Grid, x: &[[f64; D]], _limits: &GuardLimits) -> Result<(), Divergence> {
        for c in 0..self.mesh.cell_count() {
            let j = det(&self.mesh.deformation_gradient(c, x));
            if j.is_nan() || j <= 0.0 {
                return Err(Divergence::InvertedElement {
                    element: c,
                    jacobian: j,
                });
            }
        }
        Ok(())
    }
}
