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

use super::dilatation::Patches;
use super::material::Law;
use super::mesh::Mesh;
use super::quadratic::{QuadraticMesh, QuadraticSolid};
use super::quadrature::Rules;
use super::tensor::{det, inverse_transpose, transpose, Mat};
use crate::coupling::{cell_order_into, interpolate, spread, Spreader};
use crate::fluid::grid::Grid;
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
    /// The nodal force at the second configuration of a force difference.
    nodal_b: Vec<[f64; D]>,
    qp_x: Vec<[f64; D]>,
    qp_v: Vec<[f64; D]>,
    /// The quadrature rule in use, in grid-cell order of the points when it was built.
    qp: Vec<Qp>,
    stack: Vec<Piece<D>>,
    /// Positions and spacing the points were last placed for: a step spreads and then
    /// interpolates at the same midpoint positions, and placing once serves both.
    placed_x: Vec<[f64; D]>,
    placed_spacing: f64,
    /// The rule's validity: per cell, `F⁻¹` of the configuration it was built at and the
    /// square of its pieces' longest edge then; the spacing it was built for.
    built_inv_f: Vec<Mat<D>>,
    built_edge2: Vec<f64>,
    built_spacing: f64,
    /// Node positions the rule was built at (a checkpoint keeps them: the rule is part of
    /// the state a resumed run must reproduce).
    built_x: Vec<[f64; D]>,
    rebuilds: u64,
    order_keys: Vec<(u64, u32)>,
    order_index: Vec<u32>,
    order_qp: Vec<Qp>,
    spreader: Spreader,
    /// Each cell's contribution to the nodal forces of its nodes, computed in parallel and
    /// summed into the nodes in cell order (the serial order, so the same bits).
    cell_forces: Vec<[[f64; D]; 4]>,
    /// The quadrature points that touch each node, as `(point, λ_j w)` in point order
    /// (the order of the serial scatter, so that a parallel gather sums the same way):
    /// node `n`'s are `gather[gather_start[n]..gather_start[n + 1]]`.
    gather_start: Vec<u32>,
    gather: Vec<(u32, f64)>,
    /// Per node, the axes whose velocity component is held at zero (bit `a` for axis
    /// `a`): nodes on a mirror plane of the box stay on it (empty: none).
    plane_nodes: Vec<u8>,
    /// Break ties between equally long edges of the bisection (to a relative 1e-10) by
    /// where the edge lies, about the vertical axis through this point (`mirror_longer`),
    /// rather than by its vertices' order, which a reflected cell reverses: a mesh made
    /// of reflected copies then gets reflected rules. `None` (the default) keeps the rule
    /// of every body built before this existed.
    pub mirror_ties: Option<[f64; D]>,
    /// The quadratic elements that carry the stress, when the body has them
    /// ([`FeBody::quadratic`]); `mesh` is then their linear pieces, which the fluid sees.
    solid: Option<QuadraticSolid<D>>,
    /// Linear cells: the volumetric term over patches of cells ([`FeBody::set_dilatation_patches`]),
    /// with per-cell scratch `V_c J_c`, `κ_c V_c`; `None`: per cell, inside the laws.
    dilatation: Option<Patches>,
    vj: Vec<f64>,
    kv: Vec<f64>,
}

/// Whether edge `(i, j)` of a piece, `d2` long squared, beats the longest so far. Lengths
/// within a relative 1e-10 tie, and a tie goes to the edge whose midpoint is higher (the
/// last coordinate), then farther from the axis along the first, then the second
/// coordinate: what reflections about vertical planes through `axis` leave alone, to the
/// same tolerance (the rounding of a mirrored position differs in its last bits).
fn mirror_longer<const D: usize>(
    p: &[[f64; D]; 4],
    axis: &[f64; D],
    d2: f64,
    (i, j): (usize, usize),
    (best, bi, bj): (f64, usize, usize),
) -> bool {
    const TIE: f64 = 1e-10;
    if d2 > best * (1.0 + TIE) {
        return true;
    }
    if d2 < best * (1.0 - TIE) {
        return false;
    }
    let key = |i: usize, j: usize| -> [f64; D] {
        let m: [f64; D] = std::array::from_fn(|a| 0.5 * (p[i][a] + p[j][a]) - axis[a]);
        std::array::from_fn(|a| if a == 0 { m[D - 1] } else { m[a - 1].abs() })
    };
    let (a, b) = (key(i, j), key(bi, bj));
    let scale = d2.sqrt().max(f64::MIN_POSITIVE);
    for c in 0..D {
        if a[c] > b[c] + TIE * scale {
            return true;
        }
        if a[c] < b[c] - TIE * scale {
            return false;
        }
    }
    false
}

/// How far a piece of the quadrature rule may stretch past `h / point_density` before the
/// rule is rebuilt (docs/model-notes.md, "IBFE"): the rule is kept while every piece's
/// longest edge, bounded through the cell's deformation since the rule was built, stays
/// below `(1 + PATTERN_SLACK) h / point_density`.
pub const PATTERN_SLACK: f64 = 0.1;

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

/// `out[q] = Σ_j coeff(q, j) · nodal[node j of q's cell]` at every point of the rule, in
/// parallel (each point is independent): the positions of the points from the nodes'
/// (`coeff = λ_j`), or their forces from the nodal force density (`coeff = λ_j w`).
fn at_points<const D: usize>(
    mesh: &Mesh<D>,
    qp: &[Qp],
    nodal: &[[f64; D]],
    out: &mut Vec<[f64; D]>,
    coeff: impl Fn(&Qp, usize) -> f64 + Sync,
) {
    use rayon::prelude::*;
    out.resize(qp.len(), [0.0; D]);
    out.par_iter_mut()
        .with_min_len(4096)
        .zip(qp.par_iter())
        .for_each(|(v, q)| {
            *v = [0.0; D];
            for (j, &n) in mesh.cell(q.cell as usize).iter().enumerate() {
                let c = coeff(q, j);
                for i in 0..D {
                    v[i] += c * nodal[n as usize][i];
                }
            }
        });
}

impl<const D: usize> FeBody<D> {
    /// Holds the velocity components of the nodes on mirror planes at zero: `mask[n]`
    /// has bit `a` set for a node on a plane normal to axis `a` (an empty mask: none).
    /// By symmetry their images' velocities cancel those components in the whole body.
    pub fn set_plane_nodes(&mut self, mask: Vec<u8>) {
        assert!(mask.is_empty() || mask.len() == self.mesh.node_count());
        self.plane_nodes = mask;
    }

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
            nodal_b: vec![[0.0; D]; n],
            qp_x: Vec::new(),
            qp_v: Vec::new(),
            qp: Vec::new(),
            stack: Vec::new(),
            placed_x: Vec::new(),
            placed_spacing: 0.0,
            built_inv_f: Vec::new(),
            built_edge2: Vec::new(),
            built_spacing: 0.0,
            built_x: Vec::new(),
            rebuilds: 0,
            order_keys: Vec::new(),
            order_index: Vec::new(),
            order_qp: Vec::new(),
            spreader: Spreader::new(),
            cell_forces: Vec::new(),
            gather_start: Vec::new(),
            gather: Vec::new(),
            plane_nodes: Vec::new(),
            mirror_ties: None,
            solid: None,
            dilatation: None,
            vj: Vec::new(),
            kv: Vec::new(),
        }
    }

    /// Takes the volumetric term of the laws ([`Law::bulk_modulus`]) over patches of the
    /// cells the laws index (`patch[c]`, numbered from 0: the quadratic elements, or the
    /// linear cells), one dilatation per patch ([`crate::structure::fe::dilatation`]), each cell's
    /// deviation from its patch's held by the modulus `stabilization`.
    pub fn set_dilatation_patches(&mut self, patch: Vec<u32>, stabilization: f64) {
        assert_eq!(patch.len(), self.law_cells());
        match &mut self.solid {
            Some(solid) => solid.set_patches(patch, stabilization),
            None => {
                let mesh = &self.mesh;
                let mut d = Patches::new(patch, |c| mesh.volume(c));
                d.stabilization = stabilization;
                self.dilatation = Some(d);
            }
        }
    }

    /// Per linear cell `V_c J_c` and `κ_c V_c` into the scratch.
    fn cell_dilatations(&mut self, x: &[[f64; D]]) {
        use rayon::prelude::*;
        let n = self.mesh.cell_count();
        let (mut vj, mut kv) = (std::mem::take(&mut self.vj), std::mem::take(&mut self.kv));
        vj.resize(n, 0.0);
        kv.resize(n, 0.0);
        let (mesh, laws) = (&self.mesh, &self.laws);
        vj.par_iter_mut()
            .zip(kv.par_iter_mut())
            .with_min_len(1024)
            .enumerate()
            .for_each(|(c, (a, b))| {
                let v = mesh.volume(c);
                *a = v * det(&mesh.deformation_gradient(c, x));
                *b = v * laws.iter().map(|l| l.bulk_modulus(c)).sum::<f64>();
            });
        self.vj = vj;
        self.kv = kv;
    }

    /// The stress of cell `c` with the volumetric term from its patch's pressure.
    fn patched_stress(&self, d: &Patches, c: usize, x: &[[f64; D]], t: f64) -> Mat<D> {
        let f = self.mesh.deformation_gradient(c, x);
        let mut p = self.sum_of_laws(|law| law.pk1_shear(c, &f, t));
        let j = det(&f);
        let pbar = d.coefficient(c);
        if pbar != 0.0 {
            match inverse_transpose(&f) {
                Some(fit) => {
                    let s = pbar * j;
                    for i in 0..D {
                        for j in 0..D {
                            p[i][j] += s * fit[i][j];
                        }
                    }
                }
                None => return [[f64::NAN; D]; D],
            }
        }
        p
    }

    /// A body of quadratic elements ([`crate::structure::fe::quadratic`]): the stress laws (their
    /// per-cell parameters indexed by element) act on the elements, the fluid sees their
    /// linear pieces. The node numbering is `q`'s.
    pub fn quadratic(q: QuadraticMesh<D>, laws: Vec<Box<dyn Law<D>>>) -> Self {
        let solid = QuadraticSolid::new(&q);
        let mut body = FeBody::new(q.pieces, laws);
        body.solid = Some(solid);
        body
    }

    /// The quadratic elements, if the body has them.
    pub fn quadratic_solid(&self) -> Option<&QuadraticSolid<D>> {
        self.solid.as_ref()
    }

    /// Cells the stress laws' per-cell parameters index: the quadratic elements, or the
    /// mesh's cells.
    pub fn law_cells(&self) -> usize {
        match &self.solid {
            Some(s) => s.element_count(),
            None => self.mesh.cell_count(),
        }
    }

    /// Spreads the surface traction `−P N` from points on the boundary facets, and only the
    /// interior part of the force through the nodal projection (IBAMR's `split_forces =
    /// true`, its examples ex0–ex3). The pair is then adjoint only up to that surface term.
    pub fn with_split_forces(mut self) -> Self {
        assert!(
            self.solid.is_none() && self.dilatation.is_none(),
            "split forces take the stress per linear cell"
        );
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
        self.sum_of_laws(|law| law.pk1(c, &f, t))
    }

    /// `Σ_laws stress(law)`, in the laws' order.
    fn sum_of_laws(&self, stress: impl Fn(&dyn Law<D>) -> Mat<D>) -> Mat<D> {
        let mut p = [[0.0; D]; D];
        for law in &self.laws {
            let q = stress(law.as_ref());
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
    pub fn nodal_forces(&mut self, t: f64, x: &[[f64; D]], out: &mut [[f64; D]]) {
        use rayon::prelude::*;
        if let Some(solid) = &mut self.solid {
            solid.nodal_forces(&self.laws, t, x, out);
            self.hold_plane_forces(out);
            return;
        }
        let dilatation = match self.dilatation.take() {
            Some(mut d) => {
                self.cell_dilatations(x);
                d.update(&self.vj, &self.kv);
                Some(d)
            }
            None => None,
        };
        let mut cell_forces = std::mem::take(&mut self.cell_forces);
        cell_forces.resize(self.mesh.cell_count(), [[0.0; D]; 4]);
        cell_forces
            .par_iter_mut()
            .with_min_len(1024)
            .enumerate()
            .for_each(|(c, cf)| {
                let p = match &dilatation {
                    Some(d) => self.patched_stress(d, c, x, t),
                    None => self.stress(c, x, t),
                };
                let v = self.mesh.volume(c);
                for (slot, g) in cf.iter_mut().zip(self.mesh.gradients(c)) {
                    for i in 0..D {
                        slot[i] = v * (0..D).map(|j| p[i][j] * g[j]).sum::<f64>();
                    }
                }
            });
        out.iter_mut().for_each(|f| *f = [0.0; D]);
        for (c, cf) in cell_forces.iter().enumerate() {
            for (&n, slot) in self.mesh.cell(c).iter().zip(cf) {
                let node = &mut out[n as usize];
                for i in 0..D {
                    node[i] -= slot[i];
                }
            }
        }
        self.hold_plane_forces(out);
        self.cell_forces = cell_forces;
        self.dilatation = dilatation;
    }

    /// On a mirror plane the normal force of the missing image cells cancels this part's:
    /// the whole body's nodal force there is tangential.
    fn hold_plane_forces(&self, out: &mut [[f64; D]]) {
        for (node, &mask) in out.iter_mut().zip(&self.plane_nodes) {
            for (i, v) in node.iter_mut().enumerate() {
                if mask >> i & 1 == 1 {
                    *v = 0.0;
                }
            }
        }
    }

    /// Places the quadrature points at positions `x`. The rule — each cell bisected along
    /// its longest current edge until no edge of a piece exceeds `h / point_density`, each
    /// piece contributing its centroid with its (exactly halved) share of the volume — is
    /// kept in barycentric form while it still holds (see [`PATTERN_SLACK`]), so placing
    /// is a weighted sum of four nodes per point; it is rebuilt at `x` when a cell has
    /// stretched past it or the grid changed. Flat and stretched cells get points only
    /// where they are long: the thin bell needs a tenth of the points an isotropic rule
    /// would give it. Does nothing when the points already stand for these positions and
    /// this grid.
    pub fn place_points(&mut self, grid: &Grid, x: &[[f64; D]]) {
        let spacing = grid.h_min() / self.point_density;
        if spacing == self.placed_spacing && self.placed_x.as_slice() == x {
            return;
        }
        self.placed_spacing = spacing;
        self.placed_x.clear();
        self.placed_x.extend_from_slice(x);
        if spacing != self.built_spacing || self.qp.is_empty() || !self.rule_holds(x, spacing) {
            self.build_rule(grid, x, spacing);
        }
        at_points(&self.mesh, &self.qp, x, &mut self.qp_x, |q, j| q.lam[j]);
    }

    /// Whether every piece of the current rule is still short enough at `x`: a piece is an
    /// affine image of what it was at the build, so its longest edge is at most the
    /// largest singular value of `F F_built⁻¹` times what it was, and that is bounded by
    /// Gershgorin's circles of `(F F_built⁻¹)ᵀ(F F_built⁻¹)`.
    fn rule_holds(&self, x: &[[f64; D]], spacing: f64) -> bool {
        use rayon::prelude::*;
        let limit = (2.0 * spacing * (1.0 + PATTERN_SLACK)).powi(2);
        (0..self.mesh.cell_count())
            .into_par_iter()
            .with_min_len(2048)
            .all(|c| {
                let f = self.mesh.deformation_gradient(c, x);
                let r = super::tensor::mul(&f, &self.built_inv_f[c]);
                let mut bound = 0.0f64;
                for i in 0..D {
                    let mut row = 0.0;
                    for j in 0..D {
                        let cij: f64 = (0..D).map(|k| r[k][i] * r[k][j]).sum();
                        row += if i == j { cij } else { cij.abs() };
                    }
                    bound = bound.max(row);
                }
                self.built_edge2[c] * bound <= limit
            })
    }

    /// Builds the rule at `x` by bisection and puts its points in grid-cell order, so that
    /// spreading and interpolation walk the grid locally.
    fn build_rule(&mut self, grid: &Grid, x: &[[f64; D]], spacing: f64) {
        self.rebuilds += 1;
        self.built_spacing = spacing;
        self.built_x.clear();
        self.built_x.extend_from_slice(x);
        // Neighbouring centroids of pieces no longer than 2s lie about s apart.
        let s2 = 4.0 * spacing * spacing;
        self.qp_x.clear();
        self.qp.clear();
        self.built_edge2.clear();
        self.built_inv_f.clear();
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
            let mut edge2 = 0.0f64;
            stack.push((bary, phys, 0));
            while let Some((b, p, depth)) = stack.pop() {
                let mut longest = (0.0, 0, 0);
                for i in 0..k {
                    for j in i + 1..k {
                        let d2: f64 = (0..D).map(|a| (p[i][a] - p[j][a]).powi(2)).sum();
                        let longer = match &self.mirror_ties {
                            None => d2 > longest.0,
                            Some(axis) => mirror_longer(&p, axis, d2, (i, j), longest),
                        };
                        if longer {
                            longest = (d2, i, j);
                        }
                    }
                }
                if longest.0 <= s2 || depth >= MAX_DEPTH {
                    edge2 = edge2.max(longest.0);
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
            match inverse_transpose(&self.mesh.deformation_gradient(c, x)) {
                Some(inv_t) => {
                    self.built_inv_f.push(transpose(&inv_t));
                    self.built_edge2.push(edge2);
                }
                // A degenerate cell: the rule is rebuilt at every placement while it lasts.
                None => {
                    self.built_inv_f.push([[0.0; D]; D]);
                    self.built_edge2.push(f64::INFINITY);
                }
            }
        }
        self.stack = stack;
        cell_order_into(
            grid,
            &self.qp_x,
            &mut self.order_keys,
            &mut self.order_index,
        );
        self.order_qp.clear();
        self.order_qp
            .extend(self.order_index.iter().map(|&q| self.qp[q as usize]));
        std::mem::swap(&mut self.qp, &mut self.order_qp);
        self.build_gather();
    }

    /// Builds the node → points table of the rule in use (see [`FeBody::gather`]).
    fn build_gather(&mut self) {
        let nodes = self.mesh.node_count();
        self.gather_start.clear();
        self.gather_start.resize(nodes + 1, 0);
        for q in &self.qp {
            for &n in self.mesh.cell(q.cell as usize) {
                self.gather_start[n as usize + 1] += 1;
            }
        }
        for n in 0..nodes {
            self.gather_start[n + 1] += self.gather_start[n];
        }
        self.gather.clear();
        self.gather
            .resize(self.gather_start[nodes] as usize, (0, 0.0));
        // The next free slot of each node; `order_index` is done with until the next build
        // and lends its buffer.
        let mut cursor = std::mem::take(&mut self.order_index);
        cursor.clear();
        cursor.extend_from_slice(&self.gather_start[..nodes]);
        for (i, q) in self.qp.iter().enumerate() {
            for (j, &n) in self.mesh.cell(q.cell as usize).iter().enumerate() {
                let slot = &mut cursor[n as usize];
                self.gather[*slot as usize] = (i as u32, q.lam[j] * q.w);
                *slot += 1;
            }
        }
        self.order_index = cursor;
    }

    /// How many times the quadrature rule has been built.
    pub fn rule_builds(&self) -> u64 {
        self.rebuilds
    }

    /// Node positions the quadrature rule in use was built at (empty before the first
    /// placement).
    pub fn rule_positions(&self) -> &[[f64; D]] {
        &self.built_x
    }

    /// Rebuilds the quadrature rule at `x` (restoring a checkpoint: the rule in use is a
    /// function of where it was built, which the positions of the moment do not tell).
    pub fn restore_rule(&mut self, grid: &Grid, x: &[[f64; D]]) {
        let spacing = grid.h_min() / self.point_density;
        self.build_rule(grid, x, spacing);
        self.placed_x.clear();
        self.placed_spacing = 0.0;
    }

    /// The force at each point: the interpolated nodal density times the point's weight.
    fn point_forces(&mut self, nodal: &[[f64; D]]) {
        at_points(&self.mesh, &self.qp, nodal, &mut self.qp_v, |q, j| {
            q.lam[j] * q.w
        });
    }

    /// Spreads the point forces `qp_v` from `qp_x`: in 3D by slabs over the threads
    /// ([`Spreader`]), with the same sums for any number of them.
    fn spread_points(&mut self, grid: &Grid, f: &mut [Vec<f64>]) {
        if D == 3 {
            // SAFETY: D == 3, so `[f64; D]` is `[f64; 3]`.
            let cast = |v: &[[f64; D]]| unsafe {
                std::slice::from_raw_parts(v.as_ptr() as *const [f64; 3], v.len())
            };
            self.spreader
                .spread(grid, cast(&self.qp_x), cast(&self.qp_v), f);
        } else {
            spread(grid, &self.qp_x, &self.qp_v, f);
        }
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
        (0..self.law_cells())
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
        self.point_forces(&nodal);
        if let Some(split) = &split {
            for (pos, force) in &split.points {
                self.qp_x.push(*pos);
                self.qp_v.push(*force);
            }
        }
        self.split = split;
        self.spread_points(grid, f);
        // Back to the volume points alone, which interpolation reuses.
        self.qp_x.truncate(self.qp.len());
        self.nodal = nodal;
    }

    #[allow(clippy::too_many_arguments)]
    fn spread_force_difference(
        &mut self,
        grid: &Grid,
        t: f64,
        x: &[[f64; D]],
        xp: &[[f64; D]],
        xm: &[[f64; D]],
        fp: &mut [Vec<f64>],
        fm: &mut [Vec<f64>],
    ) {
        if self.split.is_some() {
            self.spread_force(grid, t, xp, fp);
            self.spread_force(grid, t, xm, fm);
            return;
        }
        // The forces are linear in the nodal force: the difference is spread once, from the
        // points of `x`, which stay placed from one power iteration to the next.
        let mut nodal = std::mem::take(&mut self.nodal);
        let mut nodal_b = std::mem::take(&mut self.nodal_b);
        self.nodal_forces(t, xp, &mut nodal);
        self.nodal_forces(t, xm, &mut nodal_b);
        for ((a, b), m) in nodal.iter_mut().zip(&nodal_b).zip(&self.mass) {
            for i in 0..D {
                a[i] = (a[i] - b[i]) / m;
            }
        }
        self.place_points(grid, x);
        self.point_forces(&nodal);
        self.spread_points(grid, fp);
        self.nodal = nodal;
        self.nodal_b = nodal_b;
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
        // Each node gathers its points' contributions in point order: the sums of the
        // serial scatter, node by node, so any number of threads gives the same bits.
        use rayon::prelude::*;
        let (start, gather, qp_v) = (&self.gather_start, &self.gather, &self.qp_v);
        let planes = &self.plane_nodes;
        out.par_iter_mut()
            .with_min_len(1024)
            .zip(self.mass.par_iter())
            .enumerate()
            .for_each(|(n, (o, m))| {
                let mut acc = [0.0; D];
                for &(q, c) in &gather[start[n] as usize..start[n + 1] as usize] {
                    let v = &qp_v[q as usize];
                    for i in 0..D {
                        acc[i] += c * v[i];
                    }
                }
                for i in 0..D {
                    o[i] = acc[i] / m;
                }
                if let Some(&mask) = planes.get(n) {
                    for (i, v) in o.iter_mut().enumerate() {
                        if mask >> i & 1 == 1 {
                            *v = 0.0;
                        }
                    }
                }
            });
    }

    fn energy(&self, x: &[[f64; D]]) -> f64 {
        if let Some(solid) = &self.solid {
            return solid.energy(&self.laws, x);
        }
        let mut e = 0.0;
        let n = self.mesh.cell_count();
        let (mut vj, mut kv) = match self.dilatation {
            Some(_) => (vec![0.0; n], vec![0.0; n]),
            None => (Vec::new(), Vec::new()),
        };
        for c in 0..n {
            let f = self.mesh.deformation_gradient(c, x);
            let v = self.mesh.volume(c);
            for law in &self.laws {
                let w = match self.dilatation {
                    Some(_) => law.energy_shear(c, &f, 0.0),
                    None => law.energy_density(c, &f, 0.0),
                };
                if let Some(w) = w {
                    e += v * w;
                }
            }
            if self.dilatation.is_some() {
                vj[c] = v * det(&f);
                kv[c] = v * self.laws.iter().map(|l| l.bulk_modulus(c)).sum::<f64>();
            }
        }
        match &self.dilatation {
            Some(d) => e + d.energy(&vj, &kv),
            None => e,
        }
    }

    fn check(&self, _grid: &Grid, x: &[[f64; D]], _limits: &GuardLimits) -> Result<(), Divergence> {
        // A quadratic body is inverted where its elements are; its linear pieces only
        // place the quadrature points, and a piece of a curved element may turn over
        // while the element itself is sound.
        if let Some(solid) = &self.solid {
            return match solid.inverted(x) {
                Some((element, jacobian)) => Err(Divergence::InvertedElement { element, jacobian }),
                None => Ok(()),
            };
        }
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::structure::fe::material::NeoHookean;
    use crate::structure::fe::mesh::box_simplices;

    fn slab() -> (FeBody<3>, Vec<[f64; 3]>, Grid) {
        // A flat plate of tetrahedra, a few cells of a 1/16 grid across.
        let (mesh, x) = box_simplices([6, 5, 1], [0.3, 0.25, 0.02]);
        let x: Vec<[f64; 3]> = x
            .iter()
            .map(|p| [p[0] + 0.3, p[1] + 0.3, p[2] + 0.5])
            .collect();
        let body = FeBody::new(mesh, vec![Box::new(NeoHookean::uniform(1.0, 0.0))]);
        (
            body,
            x,
            Grid::new_3d([16, 16, 16], [1.0, 1.0, 1.0]).unwrap(),
        )
    }

    fn stretched(x: &[[f64; 3]], s: f64) -> Vec<[f64; 3]> {
        x.iter()
            .map(|p| [0.3 + s * (p[0] - 0.3), p[1], p[2]])
            .collect()
    }

    #[test]
    fn the_rule_is_kept_while_it_holds_and_rebuilt_when_stretched() {
        let (mut body, x, grid) = slab();
        body.place_points(&grid, &x);
        assert_eq!(body.rule_builds(), 1);
        let total: f64 = body.qp.iter().map(|q| q.w).sum();
        assert!((total - body.mesh.reference_volume()).abs() < 1e-14);
        let count = body.quadrature_points();
        // A 1 % stretch keeps the rule: the points are its barycentric images.
        let x1 = stretched(&x, 1.01);
        body.place_points(&grid, &x1);
        assert_eq!(body.rule_builds(), 1);
        assert_eq!(body.quadrature_points(), count);
        for (q, p) in body.qp.iter().zip(body.quadrature_positions()) {
            let nodes = body.mesh.cell(q.cell as usize);
            for a in 0..3 {
                let expect: f64 = (0..4).map(|j| q.lam[j] * x1[nodes[j] as usize][a]).sum();
                assert!((p[a] - expect).abs() < 1e-15);
            }
        }
        // Stretched by half, the pieces would be too long: the rule is rebuilt, with more
        // points, and holds again.
        let x2 = stretched(&x, 1.5);
        body.place_points(&grid, &x2);
        assert_eq!(body.rule_builds(), 2);
        assert!(body.quadrature_points() > count);
        // … the rule a body placed there first would have.
        let (mut fresh, _, _) = slab();
        fresh.place_points(&grid, &x2);
        assert_eq!(fresh.quadrature_positions(), body.quadrature_positions());
        // The rule is a function of where it was built: rebuilt there, it is the same.
        let (pos, qp) = (body.quadrature_positions().to_vec(), body.qp.clone());
        let at = body.rule_positions().to_vec();
        body.restore_rule(&grid, &at);
        body.place_points(&grid, &x2);
        assert_eq!(pos, body.quadrature_positions());
        assert!(qp
            .iter()
            .zip(&body.qp)
            .all(|(a, b)| a.cell == b.cell && a.lam == b.lam && a.w == b.w));
    }

    #[test]
    fn the_force_difference_is_the_spread_nodal_difference() {
        // The estimate's operator: S[x] (F(x + εv) − F(x − εv)), spread from x once.
        let (mut body, x, grid) = slab();
        let v: Vec<[f64; 3]> = (0..x.len())
            .map(|k| [(k as f64 * 0.7).sin(), (k as f64 * 1.3).cos(), 0.2])
            .collect();
        let eps = 1e-6;
        let xp: Vec<_> = x
            .iter()
            .zip(&v)
            .map(|(p, d)| std::array::from_fn(|a| p[a] + eps * d[a]))
            .collect();
        let xm: Vec<_> = x
            .iter()
            .zip(&v)
            .map(|(p, d)| std::array::from_fn(|a| p[a] - eps * d[a]))
            .collect();
        let (mut fp, mut fm) = (grid.zeros_vector(), grid.zeros_vector());
        body.spread_force_difference(&grid, 0.0, &x, &xp, &xm, &mut fp, &mut fm);
        assert!(fm.iter().flatten().all(|&v| v == 0.0));
        // The same from the two configurations spread apart differs only by the motion of
        // the points, O(ε) against the O(ε) difference itself: within a few per cent.
        let (mut gp, mut gm) = (grid.zeros_vector(), grid.zeros_vector());
        body.spread_force(&grid, 0.0, &xp, &mut gp);
        body.spread_force(&grid, 0.0, &xm, &mut gm);
        let (mut num, mut den) = (0.0, 0.0);
        for d in 0..3 {
            for ((a, b), c) in fp[d].iter().zip(&gp[d]).zip(&gm[d]) {
                num += (a - (b - c)).powi(2);
                den += (b - c).powi(2);
            }
        }
        assert!(
            den > 0.0 && (num / den).sqrt() < 0.05,
            "{}",
            (num / den).sqrt()
        );
    }
}
