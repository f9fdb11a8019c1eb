//! The locking-free solid: quadratic simplices (TRI6 in 2D, TET10 in 3D) whose volumetric
//! term is evaluated from one dilatation per element (mean dilatation, the P2/P0 pair of
//! Nagtegaal, Parks & Rice 1974 and Simo, Taylor & Pister 1985; docs/model-notes.md,
//! "The locking-free solid").
//!
//! Why this element: a linear tetrahedron has one strain per cell, so a near-incompressible
//! law forces its volume to hold cell by cell (volumetric locking), and a plate two or three
//! cells thick cannot bend without shearing them (parasitic shear). A quadratic element's
//! strain varies linearly within it, which bends a plate of one or two elements; and one
//! dilatation per element asks for one volume constraint per ten nodes instead of one per
//! cell, which the quadratic field meets without locking (P2/P0 satisfies the inf-sup
//! condition).
//!
//! Only the stress sees the quadratic element. The coupling to the fluid (lumped mass,
//! quadrature points, spreading, interpolation, the guard's cells) uses the linear
//! sub-simplices on the same nodes: each element split into 2^D pieces at its edge
//! midpoints. The body's nodal forces are still `−∂E/∂x` of an energy, so the power the
//! body puts into the fluid is still `Σ_k f_k · U_k` exactly.

use super::dilatation::Patches;
use super::material::Law;
use super::mesh::Mesh;
use super::tensor::{det, inverse_transpose, Mat};
use serde::{Deserialize, Serialize};

/// Which finite element carries the solid's stress.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub enum Element {
    /// Linear simplices (TET4, TRI3): one stress per cell, the volumetric term per cell.
    /// It locks in volume and in bending; kept so that the comparison can be rerun.
    #[default]
    #[serde(rename = "tet4")]
    Linear,
    /// Quadratic simplices (TET10, TRI6) with one dilatation per element for the
    /// volumetric term ([`QuadraticSolid`]).
    #[serde(rename = "tet10")]
    Quadratic,
}

impl Element {
    /// Whether this is the default (linear), left out of serialised parameters.
    pub fn is_linear(&self) -> bool {
        *self == Element::Linear
    }
}

/// Nodes of a quadratic simplex: `D + 1` vertices and one per edge.
pub const fn nodes_per_element(d: usize) -> usize {
    (d + 1) * (d + 2) / 2
}

/// The edges of a simplex in the order their midpoints follow the vertices.
fn edges(d: usize) -> &'static [(usize, usize)] {
    if d == 2 {
        &[(0, 1), (0, 2), (1, 2)]
    } else {
        &[(0, 1), (0, 2), (0, 3), (1, 2), (1, 3), (2, 3)]
    }
}

/// The degree-2 Gauss rule of the simplex: barycentric points (padded to four) and weights
/// that sum to one. It integrates the quadratic element's stiffness exactly.
fn gauss(d: usize) -> &'static [([f64; 4], f64)] {
    const A2: f64 = 2.0 / 3.0;
    const B2: f64 = 1.0 / 6.0;
    const A3: f64 = 0.585_410_196_624_968_5;
    const B3: f64 = 0.138_196_601_125_010_5;
    if d == 2 {
        &[
            ([A2, B2, B2, 0.0], 1.0 / 3.0),
            ([B2, A2, B2, 0.0], 1.0 / 3.0),
            ([B2, B2, A2, 0.0], 1.0 / 3.0),
        ]
    } else {
        &[
            ([A3, B3, B3, B3], 0.25),
            ([B3, A3, B3, B3], 0.25),
            ([B3, B3, A3, B3], 0.25),
            ([B3, B3, B3, A3], 0.25),
        ]
    }
}

/// `F` at vertex `v` of an element from `F` at its Gauss points `fg`. `F` is affine in λ,
/// and the Gauss points `λ_g = b + (a − b) δ_g` are an affine basis: the vertex is
/// `Σ_g c_g λ_g` with `c_g = (δ_gv − b) / (a − b)`, which sum to one.
fn vertex_f<const D: usize>(fg: &[Mat<D>; 4], v: usize) -> Mat<D> {
    let rule = gauss(D);
    let (a, b) = (rule[0].0[0], rule[0].0[1]);
    let mut f = [[0.0; D]; D];
    for (g, fg) in fg.iter().enumerate().take(rule.len()) {
        let c = if g == v {
            (1.0 - b) / (a - b)
        } else {
            -b / (a - b)
        };
        for i in 0..D {
            for k in 0..D {
                f[i][k] += c * fg[i][k];
            }
        }
    }
    f
}

/// The pieces of a quadratic simplex, as local node numbers. 2D: three corner triangles
/// and the middle one. 3D: four corner tetrahedra, and the middle octahedron split along
/// one of its three diagonals into four (see [`octahedron`]).
fn corner_pieces(d: usize) -> &'static [[usize; 4]] {
    if d == 2 {
        &[[0, 3, 4, 0], [3, 1, 5, 0], [4, 5, 2, 0], [3, 5, 4, 0]]
    } else {
        &[[0, 4, 5, 6], [4, 1, 7, 8], [5, 7, 2, 9], [6, 8, 9, 3]]
    }
}

/// The octahedron of a TET10's edge midpoints (local nodes 4–9) split along diagonal
/// `diag` (0: e01–e23, 1: e02–e13, 2: e03–e12): four tetrahedra around it.
fn octahedron(diag: usize) -> [[usize; 4]; 4] {
    // The diagonal and the ring of the four other midpoints around it.
    let (a, b, ring) = match diag {
        0 => (4, 9, [5, 6, 8, 7]),
        1 => (5, 8, [4, 6, 9, 7]),
        _ => (6, 7, [4, 5, 9, 8]),
    };
    std::array::from_fn(|i| [a, b, ring[i], ring[(i + 1) % 4]])
}

/// Picks the octahedron's diagonal: the shortest in the reference configuration (the best
/// pieces), a tie within a relative 1e-10 broken by what a reflection about a vertical
/// plane leaves alone — the endpoints' heights (the last coordinate), then their squared
/// distances from the vertical axis — so that a mirrored mesh gets mirrored pieces.
fn pick_diagonal<const D: usize>(p: &[[f64; D]]) -> usize {
    const TIE: f64 = 1e-10;
    let diag = [(4usize, 9usize), (5, 8), (6, 7)];
    let key = |(a, b): (usize, usize)| -> (f64, [f64; 4]) {
        let d2: f64 = (0..D).map(|i| (p[a][i] - p[b][i]).powi(2)).sum();
        let end = |n: usize| -> (f64, f64) {
            let r2: f64 = (0..D - 1).map(|i| p[n][i] * p[n][i]).sum();
            (p[n][D - 1], r2)
        };
        let (mut hi, mut lo) = (end(a), end(b));
        if lo > hi {
            std::mem::swap(&mut hi, &mut lo);
        }
        (d2, [hi.0, hi.1, lo.0, lo.1])
    };
    let mut best = 0;
    let mut best_key = key(diag[0]);
    for (k, &d) in diag.iter().enumerate().skip(1) {
        let kk = key(d);
        let shorter = if kk.0 < best_key.0 * (1.0 - TIE) {
            true
        } else if kk.0 > best_key.0 * (1.0 + TIE) {
            false
        } else {
            // A tie: the lexicographically smaller key, to the same tolerance.
            let scale = best_key.0.sqrt().max(f64::MIN_POSITIVE);
            let mut smaller = false;
            for c in 0..4 {
                if kk.1[c] < best_key.1[c] - TIE * scale {
                    smaller = true;
                    break;
                }
                if kk.1[c] > best_key.1[c] + TIE * scale {
                    break;
                }
            }
            smaller
        };
        if shorter {
            best = k;
            best_key = kk;
        }
    }
    best
}

/// A quadratic mesh on a linear one.
pub struct QuadraticMesh<const D: usize> {
    /// The linear mesh of the vertices (its cells are the elements; its reference
    /// gradients and volumes are theirs, the elements being straight-sided).
    pub parent: Mesh<D>,
    /// Reference positions of every node: the parent's vertices first, with their numbers,
    /// then the edge midpoints in the order the elements first meet them.
    pub nodes: Vec<[f64; D]>,
    /// Per element, its [`nodes_per_element`] nodes: vertices, then edge midpoints.
    pub conn: Vec<u32>,
    /// The linear pieces on all the nodes: the mesh the fluid sees.
    pub pieces: Mesh<D>,
    /// Per edge-midpoint node (node `vertices + i`), the two vertices of its edge.
    pub midpoint_of: Vec<[u32; 2]>,
}

impl<const D: usize> QuadraticMesh<D> {
    /// Promotes `parent` (cells on the vertices `vertices`) to quadratic elements.
    pub fn promote(parent: Mesh<D>, vertices: &[[f64; D]]) -> Result<Self, String> {
        assert!(D == 2 || D == 3, "quadratic simplices in 2D and 3D");
        if vertices.len() != parent.node_count() {
            return Err(format!(
                "{} vertex positions for a mesh of {} nodes",
                vertices.len(),
                parent.node_count()
            ));
        }
        let k = nodes_per_element(D);
        let mut nodes = vertices.to_vec();
        let mut midpoint_of = Vec::new();
        let mut index: std::collections::HashMap<(u32, u32), u32> =
            std::collections::HashMap::new();
        let mut conn = Vec::with_capacity(k * parent.cell_count());
        let mut pieces = Vec::new();
        for c in 0..parent.cell_count() {
            let v = parent.cell(c);
            let start = conn.len();
            conn.extend_from_slice(v);
            for &(a, b) in edges(D) {
                let key = (v[a].min(v[b]), v[a].max(v[b]));
                let n = *index.entry(key).or_insert_with(|| {
                    let (pa, pb) = (vertices[key.0 as usize], vertices[key.1 as usize]);
                    nodes.push(std::array::from_fn(|i| 0.5 * (pa[i] + pb[i])));
                    midpoint_of.push([key.0, key.1]);
                    (nodes.len() - 1) as u32
                });
                conn.push(n);
            }
            let local = &conn[start..start + k];
            let mut add = |piece: &[usize]| pieces.extend(piece.iter().map(|&j| local[j]));
            for piece in corner_pieces(D) {
                add(&piece[..D + 1]);
            }
            if D == 3 {
                let p: Vec<[f64; D]> = local.iter().map(|&n| nodes[n as usize]).collect();
                for piece in octahedron(pick_diagonal(&p)) {
                    add(&piece);
                }
            }
        }
        let pieces = Mesh::from_nodes(&nodes, pieces)?;
        Ok(QuadraticMesh {
            parent,
            nodes,
            conn,
            pieces,
            midpoint_of,
        })
    }

    /// The midpoint node of the edge between local vertices `i` and `j` of element `e`.
    pub fn edge_node(&self, e: usize, i: usize, j: usize) -> u32 {
        let k = nodes_per_element(D);
        let (i, j) = (i.min(j), i.max(j));
        let slot = edges(D)
            .iter()
            .position(|&p| p == (i, j))
            .expect("an edge of the simplex");
        self.conn[e * k + D + 1 + slot]
    }

    /// Number of vertices (the parent's nodes).
    pub fn vertex_count(&self) -> usize {
        self.parent.node_count()
    }

    /// A per-node mask of a linear mesh's vertices extended to the midpoints: a midpoint
    /// has the bits both ends of its edge have (an edge in a plane has its midpoint there).
    pub fn extend_mask(&self, vertex_mask: &[u8]) -> Vec<u8> {
        if vertex_mask.is_empty() {
            return Vec::new();
        }
        let mut mask = vertex_mask.to_vec();
        mask.extend(
            self.midpoint_of
                .iter()
                .map(|&[a, b]| vertex_mask[a as usize] & vertex_mask[b as usize]),
        );
        mask
    }
}

/// The stress of quadratic elements with a mean-dilatation volumetric term.
///
/// Energy: `E = Σ_e V_e [Σ_g w_g W_shear(F_g) + U(J̄_e)]`, `J̄_e = Σ_g w_g J_g` (the
/// element's current over reference volume, by the same rule), `U = κ/2 (ln J̄)²`. Its
/// forces are those of the stress `P_g = P_shear(F_g) + p̄_e J_g F_g⁻ᵀ`, `p̄ = U'(J̄)`,
/// at each Gauss point: the pressure is one per element.
pub struct QuadraticSolid<const D: usize> {
    conn: Vec<u32>,
    volume: Vec<f64>,
    /// `∇_X N_k` at Gauss point `g` of element `e`: `grad[(e G + g) K + k]`.
    grad: Vec<[f64; D]>,
    /// Per element, its nodes' force contributions (computed in parallel, summed in
    /// element order: the same bits for any number of threads).
    forces: Vec<[f64; D]>,
    /// The patches one dilatation is taken over: each element alone, unless set
    /// ([`QuadraticSolid::set_patches`]).
    patches: Patches,
    /// Per element, `V_e J̄_e` and `κ_e V_e` (scratch).
    vj: Vec<f64>,
    kv: Vec<f64>,
}

impl<const D: usize> QuadraticSolid<D> {
    /// The solid of a quadratic mesh.
    pub fn new(q: &QuadraticMesh<D>) -> Self {
        let k = nodes_per_element(D);
        let rule = gauss(D);
        let cells = q.parent.cell_count();
        let mut grad = Vec::with_capacity(cells * rule.len() * k);
        let mut volume = Vec::with_capacity(cells);
        for c in 0..cells {
            volume.push(q.parent.volume(c));
            let gl = q.parent.gradients(c);
            for (lam, _) in rule {
                for (i, g) in gl.iter().enumerate() {
                    grad.push(std::array::from_fn(|a| (4.0 * lam[i] - 1.0) * g[a]));
                }
                for &(i, j) in edges(D) {
                    grad.push(std::array::from_fn(|a| {
                        4.0 * (lam[i] * gl[j][a] + lam[j] * gl[i][a])
                    }));
                }
            }
        }
        let patches = Patches::new((0..cells as u32).collect(), |e| volume[e]);
        QuadraticSolid {
            conn: q.conn.clone(),
            volume,
            grad,
            forces: Vec::new(),
            patches,
            vj: Vec::new(),
            kv: Vec::new(),
        }
    }

    /// Takes the dilatation over patches of elements (`patch[e]`, numbered from 0)
    /// instead of each element alone, each element's deviation from its patch's held by
    /// the modulus `stabilization`.
    pub fn set_patches(&mut self, patch: Vec<u32>, stabilization: f64) {
        assert_eq!(patch.len(), self.element_count());
        let volume = &self.volume;
        self.patches = Patches::new(patch, |e| volume[e]);
        self.patches.stabilization = stabilization;
    }

    /// Each element's `V_e J̄_e` and `κ_e V_e` into the scratch, in parallel.
    fn dilatations(&mut self, laws: &[Box<dyn Law<D>>], x: &[[f64; D]]) {
        use rayon::prelude::*;
        let n = self.element_count();
        let (mut vj, mut kv) = (std::mem::take(&mut self.vj), std::mem::take(&mut self.kv));
        vj.resize(n, 0.0);
        kv.resize(n, 0.0);
        vj.par_iter_mut()
            .zip(kv.par_iter_mut())
            .with_min_len(512)
            .enumerate()
            .for_each(|(e, (a, b))| {
                *a = self.volume[e] * self.kinematics(e, x).2;
                *b = self.volume[e] * laws.iter().map(|l| l.bulk_modulus(e)).sum::<f64>();
            });
        self.vj = vj;
        self.kv = kv;
    }

    /// Number of elements.
    pub fn element_count(&self) -> usize {
        self.volume.len()
    }

    /// The nodes of element `e`.
    pub fn element(&self, e: usize) -> &[u32] {
        let k = nodes_per_element(D);
        &self.conn[e * k..(e + 1) * k]
    }

    /// Reference volume of element `e`.
    pub fn volume(&self, e: usize) -> f64 {
        self.volume[e]
    }

    /// `F` at Gauss point `g` of element `e`.
    #[inline]
    fn gauss_f(&self, e: usize, g: usize, x: &[[f64; D]]) -> Mat<D> {
        let k = nodes_per_element(D);
        let base = (e * gauss(D).len() + g) * k;
        let mut f = [[0.0; D]; D];
        for (&n, gr) in self.element(e).iter().zip(&self.grad[base..base + k]) {
            let p = &x[n as usize];
            for i in 0..D {
                for j in 0..D {
                    f[i][j] += p[i] * gr[j];
                }
            }
        }
        f
    }

    /// `F` and `J` at every Gauss point of `e`, and the element's dilatation `J̄`.
    fn kinematics(&self, e: usize, x: &[[f64; D]]) -> ([Mat<D>; 4], [f64; 4], f64) {
        let rule = gauss(D);
        let mut f = [[[0.0; D]; D]; 4];
        let mut j = [0.0; 4];
        let mut jbar = 0.0;
        for (g, (_, w)) in rule.iter().enumerate() {
            f[g] = self.gauss_f(e, g, x);
            j[g] = det(&f[g]);
            jbar += w * j[g];
        }
        (f, j, jbar)
    }

    /// The element's dilatation `J̄ = Σ_g w_g J_g` at positions `x`.
    pub fn dilatation(&self, e: usize, x: &[[f64; D]]) -> f64 {
        self.kinematics(e, x).2
    }

    /// The nodal forces `f_k = −Σ_e V_e Σ_g w_g P_g ∇N_k(g)` of the stress laws `laws`
    /// (per-cell parameters indexed by element) at time `t`, into `out`.
    pub fn nodal_forces(
        &mut self,
        laws: &[Box<dyn Law<D>>],
        t: f64,
        x: &[[f64; D]],
        out: &mut [[f64; D]],
    ) {
        use rayon::prelude::*;
        let k = nodes_per_element(D);
        let rule = gauss(D);
        self.dilatations(laws, x);
        let (vj, kv) = (std::mem::take(&mut self.vj), std::mem::take(&mut self.kv));
        self.patches.update(&vj, &kv);
        self.vj = vj;
        self.kv = kv;
        let mut forces = std::mem::take(&mut self.forces);
        forces.resize(self.element_count() * k, [0.0; D]);
        forces
            .par_chunks_mut(k)
            .with_min_len(256)
            .enumerate()
            .for_each(|(e, slots)| {
                let (f, j, _) = self.kinematics(e, x);
                let pbar = self.patches.coefficient(e);
                slots.iter_mut().for_each(|s| *s = [0.0; D]);
                for (g, (_, w)) in rule.iter().enumerate() {
                    let mut p = [[0.0; D]; D];
                    for law in laws {
                        let q = law.pk1_shear(e, &f[g], t);
                        for a in 0..D {
                            for b in 0..D {
                                p[a][b] += q[a][b];
                            }
                        }
                    }
                    if pbar != 0.0 {
                        match inverse_transpose(&f[g]) {
                            Some(fit) => {
                                let s = pbar * j[g];
                                for a in 0..D {
                                    for b in 0..D {
                                        p[a][b] += s * fit[a][b];
                                    }
                                }
                            }
                            None => p = [[f64::NAN; D]; D],
                        }
                    }
                    let vw = self.volume[e] * w;
                    let base = (e * rule.len() + g) * k;
                    for (slot, gr) in slots.iter_mut().zip(&self.grad[base..base + k]) {
                        for a in 0..D {
                            slot[a] += vw * (0..D).map(|b| p[a][b] * gr[b]).sum::<f64>();
                        }
                    }
                }
            });
        out.iter_mut().for_each(|f| *f = [0.0; D]);
        for (e, slots) in forces.chunks_exact(k).enumerate() {
            for (&n, slot) in self.element(e).iter().zip(slots) {
                let node = &mut out[n as usize];
                for a in 0..D {
                    node[a] -= slot[a];
                }
            }
        }
        self.forces = forces;
    }

    /// The stored energy of the hyperelastic laws at positions `x`.
    pub fn energy(&self, laws: &[Box<dyn Law<D>>], x: &[[f64; D]]) -> f64 {
        let rule = gauss(D);
        let n = self.element_count();
        let (mut vj, mut kv) = (vec![0.0; n], vec![0.0; n]);
        let mut total = 0.0;
        for e in 0..n {
            let (f, _, jbar) = self.kinematics(e, x);
            let mut w_e = 0.0;
            for (g, (_, w)) in rule.iter().enumerate() {
                for law in laws {
                    if let Some(wd) = law.energy_shear(e, &f[g], 0.0) {
                        w_e += w * wd;
                    }
                }
            }
            total += self.volume[e] * w_e;
            vj[e] = self.volume[e] * jbar;
            kv[e] = self.volume[e] * laws.iter().map(|l| l.bulk_modulus(e)).sum::<f64>();
        }
        total + self.patches.energy(&vj, &kv)
    }

    /// The first element whose Jacobian is at or below zero (or NaN) at a Gauss point, at
    /// a vertex or in its dilatation, with that Jacobian.
    pub fn inverted(&self, x: &[[f64; D]]) -> Option<(usize, f64)> {
        (0..self.element_count()).find_map(|e| {
            let (f, j, jbar) = self.kinematics(e, x);
            let n = gauss(D).len();
            let mut worst = j[..n].iter().copied().fold(jbar, f64::min);
            for v in 0..=D {
                worst = worst.min(det(&vertex_f(&f, v)));
            }
            (worst.is_nan() || worst <= 0.0).then_some((e, worst))
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::structure::fe::mesh::box_simplices;

    #[test]
    fn a_promoted_mesh_has_shared_midpoints_and_pieces_that_tile_it() {
        let (mesh, x) = box_simplices::<3>([2, 2, 1], [1.0, 1.0, 0.5]);
        let cells = mesh.cell_count();
        let volume = mesh.reference_volume();
        let q = QuadraticMesh::promote(mesh, &x).unwrap();
        // A 3 × 3 × 2 lattice of vertices; Kuhn's split has one diagonal per face and
        // per cube, so the nodes are the 5 × 5 × 3 lattice.
        assert_eq!(q.vertex_count(), 18);
        assert_eq!(q.nodes.len(), 75);
        assert_eq!(q.pieces.cell_count(), 8 * cells);
        assert!((q.pieces.reference_volume() - volume).abs() < 1e-14);
        let qs = q.pieces.quality(&q.nodes);
        assert!(qs.volume[0] > 0.0);
        // Every node is used, and a midpoint lies halfway along its edge.
        for (i, &[a, b]) in q.midpoint_of.iter().enumerate() {
            let m = q.nodes[q.vertex_count() + i];
            for c in 0..3 {
                assert_eq!(
                    m[c],
                    0.5 * (q.nodes[a as usize][c] + q.nodes[b as usize][c])
                );
            }
        }
        let (mesh2, x2) = box_simplices::<2>([3, 2], [1.0, 1.0]);
        let q2 = QuadraticMesh::promote(mesh2, &x2).unwrap();
        assert_eq!(q2.nodes.len(), 7 * 5);
    }

    #[test]
    fn the_gauss_rule_integrates_quadratics_and_the_gradients_sum_to_zero() {
        for d in [2usize, 3] {
            let rule = gauss(d);
            let w: f64 = rule.iter().map(|r| r.1).sum();
            assert!((w - 1.0).abs() < 1e-15);
            // ∫ λ_0² dV / V = 2 / ((d + 1)(d + 2)).
            let m2: f64 = rule.iter().map(|(l, w)| w * l[0] * l[0]).sum();
            assert!((m2 - 2.0 / ((d + 1) * (d + 2)) as f64).abs() < 1e-15, "{d}");
        }
        let (mesh, x) = box_simplices::<3>([1, 1, 1], [1.0, 2.0, 0.5]);
        let q = QuadraticMesh::promote(mesh, &x).unwrap();
        let s = QuadraticSolid::new(&q);
        // The shape functions sum to one: their gradients to zero at every point.
        for chunk in s.grad.chunks_exact(10) {
            for a in 0..3 {
                assert!(chunk.iter().map(|g| g[a]).sum::<f64>().abs() < 1e-13);
            }
        }
    }
}
