//! Meshes of linear simplices (triangles in 2D, tetrahedra in 3D) with their reference
//! geometry: per-cell reference volumes and shape-function gradients ∇_X φ_k, which are
//! constant on a linear simplex.
//!
//! The reference coordinates are given per cell vertex, not per node, so that a reference
//! configuration may be periodic (IBAMR's thick ring is a strip [0, 2πR) × [0, w] whose
//! last column of cells wraps onto the first nodes).

use super::tensor::{det, Mat};

/// A simplex mesh in `D` dimensions. Cell `c` has nodes `cells[c*(D+1) .. (c+1)*(D+1)]`.
#[derive(Clone, Debug)]
pub struct Mesh<const D: usize> {
    nodes: usize,
    cells: Vec<u32>,
    volume: Vec<f64>,
    grad: Vec<[f64; D]>,
}

/// Size and shape of a mesh's cells.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct MeshQuality {
    /// Cells.
    pub cells: usize,
    /// Nodes.
    pub nodes: usize,
    /// Smallest and largest reference cell volume (area in 2D).
    pub volume: [f64; 2],
    /// Smallest and largest angle in degrees (interior angles in 2D, dihedral in 3D).
    pub angle_deg: [f64; 2],
    /// Shortest and longest edge.
    pub edge: [f64; 2],
    /// Sum of the cell volumes.
    pub total_volume: f64,
}

fn sub<const D: usize>(a: &[f64; D], b: &[f64; D]) -> [f64; D] {
    std::array::from_fn(|i| a[i] - b[i])
}

fn norm<const D: usize>(a: &[f64; D]) -> f64 {
    a.iter().map(|v| v * v).sum::<f64>().sqrt()
}

fn factorial(d: usize) -> f64 {
    (1..=d).map(|k| k as f64).product()
}

fn cross(a: &[f64], b: &[f64]) -> [f64; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

impl<const D: usize> Mesh<D> {
    /// A mesh from cells and the reference coordinates of each cell's vertices (stride
    /// `D + 1`, in the cells' order). Cells of negative orientation are flipped; a
    /// degenerate cell is an error naming it.
    pub fn from_cells(
        nodes: usize,
        mut cells: Vec<u32>,
        mut reference: Vec<[f64; D]>,
    ) -> Result<Self, String> {
        let k = D + 1;
        if !cells.len().is_multiple_of(k) || reference.len() != cells.len() {
            return Err(format!(
                "{} cell indices and {} reference vertices for cells of {k} nodes",
                cells.len(),
                reference.len()
            ));
        }
        if let Some(bad) = cells.iter().find(|&&n| n as usize >= nodes) {
            return Err(format!("cell refers to node {bad} of {nodes}"));
        }
        let n_cells = cells.len() / k;
        let mut volume = Vec::with_capacity(n_cells);
        let mut grad = Vec::with_capacity(cells.len());
        for c in 0..n_cells {
            let v = &mut reference[c * k..(c + 1) * k];
            let mut e: Mat<D> =
                std::array::from_fn(|i| std::array::from_fn(|j| v[j + 1][i] - v[0][i]));
            let mut d = det(&e);
            if d < 0.0 {
                // Swap the last two vertices to orient the cell positively.
                v.swap(D - 1, D);
                cells.swap(c * k + D - 1, c * k + D);
                e = std::array::from_fn(|i| std::array::from_fn(|j| v[j + 1][i] - v[0][i]));
                d = det(&e);
            }
            let scale = v
                .iter()
                .flat_map(|p| p.iter())
                .fold(0.0f64, |m, x| m.max(x.abs()))
                .max(1e-300);
            if !(d.is_finite() && d > 1e-14 * scale.powi(D as i32)) {
                return Err(format!("cell {c} is degenerate (det {d:e})"));
            }
            volume.push(d / factorial(D));
            // ∇φ_j (j ≥ 1) is row j-1 of E⁻¹ = columns of E⁻ᵀ; ∇φ_0 = -Σ.
            let it = super::tensor::inverse_transpose(&e).expect("non-degenerate");
            let gs: Vec<[f64; D]> = (0..D).map(|j| std::array::from_fn(|i| it[i][j])).collect();
            grad.push(std::array::from_fn(|i| {
                -gs.iter().map(|g| g[i]).sum::<f64>()
            }));
            grad.extend(gs);
        }
        Ok(Mesh {
            nodes,
            cells,
            volume,
            grad,
        })
    }

    /// A mesh whose reference configuration is the node positions themselves.
    pub fn from_nodes(nodes: &[[f64; D]], cells: Vec<u32>) -> Result<Self, String> {
        if let Some(bad) = cells.iter().find(|&&n| n as usize >= nodes.len()) {
            return Err(format!("cell refers to node {bad} of {}", nodes.len()));
        }
        let reference = cells.iter().map(|&n| nodes[n as usize]).collect();
        Self::from_cells(nodes.len(), cells, reference)
    }

    /// Number of nodes.
    pub fn node_count(&self) -> usize {
        self.nodes
    }

    /// Number of cells.
    pub fn cell_count(&self) -> usize {
        self.volume.len()
    }

    /// The nodes of cell `c`.
    #[inline]
    pub fn cell(&self, c: usize) -> &[u32] {
        &self.cells[c * (D + 1)..(c + 1) * (D + 1)]
    }

    /// Reference volume of cell `c`.
    #[inline]
    pub fn volume(&self, c: usize) -> f64 {
        self.volume[c]
    }

    /// ∇_X φ_k of cell `c`, k = 0..=D.
    #[inline]
    pub fn gradients(&self, c: usize) -> &[[f64; D]] {
        &self.grad[c * (D + 1)..(c + 1) * (D + 1)]
    }

    /// The deformation gradient `F = Σ_k x_k ⊗ ∇φ_k` of cell `c` at node positions `x`.
    #[inline]
    pub fn deformation_gradient(&self, c: usize, x: &[[f64; D]]) -> Mat<D> {
        let mut f = [[0.0; D]; D];
        for (&n, g) in self.cell(c).iter().zip(self.gradients(c)) {
            let p = &x[n as usize];
            for i in 0..D {
                for j in 0..D {
                    f[i][j] += p[i] * g[j];
                }
            }
        }
        f
    }

    /// The boundary facets: `(cell, m)` for each facet of `cell` opposite its local vertex
    /// `m` that no other cell shares.
    pub fn boundary_facets(&self) -> Vec<(u32, u8)> {
        let mut count: std::collections::HashMap<Vec<u32>, (u32, (u32, u8))> =
            std::collections::HashMap::new();
        for c in 0..self.cell_count() {
            let v = self.cell(c);
            for m in 0..=D {
                let mut key: Vec<u32> = (0..=D).filter(|&j| j != m).map(|j| v[j]).collect();
                key.sort_unstable();
                let e = count.entry(key).or_insert((0, (c as u32, m as u8)));
                e.0 += 1;
            }
        }
        let mut out: Vec<(u32, u8)> = count
            .into_values()
            .filter(|(n, _)| *n == 1)
            .map(|(_, f)| f)
            .collect();
        out.sort_unstable();
        out
    }

    /// The outward area-weighted reference normal `N dA` of the facet of `cell` opposite
    /// its vertex `m`: `−D V ∇φ_m`.
    pub fn facet_normal(&self, cell: usize, m: usize) -> [f64; D] {
        let g = self.gradients(cell)[m];
        let s = -(D as f64) * self.volume(cell);
        std::array::from_fn(|i| s * g[i])
    }

    /// Total reference volume.
    pub fn reference_volume(&self) -> f64 {
        self.volume.iter().sum()
    }

    /// Total current volume `Σ V_c det F_c` at node positions `x`.
    pub fn current_volume(&self, x: &[[f64; D]]) -> f64 {
        (0..self.cell_count())
            .map(|c| self.volume[c] * det(&self.deformation_gradient(c, x)))
            .sum()
    }

    /// Longest edge of cell `c` at positions `x`.
    #[inline]
    pub fn longest_edge(&self, c: usize, x: &[[f64; D]]) -> f64 {
        let v = self.cell(c);
        let mut m = 0.0f64;
        for a in 0..v.len() {
            for b in a + 1..v.len() {
                m = m.max(norm(&sub(&x[v[a] as usize], &x[v[b] as usize])));
            }
        }
        m
    }

    /// Cell sizes and angles at positions `x` (the reference configuration if `x` are the
    /// reference node positions).
    pub fn quality(&self, x: &[[f64; D]]) -> MeshQuality {
        let mut vol = [f64::INFINITY, 0.0f64];
        let mut ang = [f64::INFINITY, 0.0f64];
        let mut edge = [f64::INFINITY, 0.0f64];
        let mut total = 0.0;
        for c in 0..self.cell_count() {
            let v: Vec<[f64; D]> = self.cell(c).iter().map(|&n| x[n as usize]).collect();
            let vc = self.volume[c] * det(&self.deformation_gradient(c, x));
            total += vc;
            vol = [vol[0].min(vc), vol[1].max(vc)];
            for a in 0..v.len() {
                for b in a + 1..v.len() {
                    let l = norm(&sub(&v[a], &v[b]));
                    edge = [edge[0].min(l), edge[1].max(l)];
                }
            }
            let mut angles = Vec::new();
            if D == 2 {
                for a in 0..3 {
                    let p = sub(&v[(a + 1) % 3], &v[a]);
                    let q = sub(&v[(a + 2) % 3], &v[a]);
                    let cos = (0..D).map(|i| p[i] * q[i]).sum::<f64>() / (norm(&p) * norm(&q));
                    angles.push(cos.clamp(-1.0, 1.0).acos());
                }
            } else if D == 3 {
                // Dihedral angle along each edge (a, b), between faces (a, b, c) and (a, b, d).
                for (a, b, c2, d2) in [
                    (0, 1, 2, 3),
                    (0, 2, 1, 3),
                    (0, 3, 1, 2),
                    (1, 2, 0, 3),
                    (1, 3, 0, 2),
                    (2, 3, 0, 1),
                ] {
                    let e = sub(&v[b], &v[a]);
                    let n1 = cross(&e[..], &sub(&v[c2], &v[a])[..]);
                    let n2 = cross(&e[..], &sub(&v[d2], &v[a])[..]);
                    let l = (norm(&n1) * norm(&n2)).max(1e-300);
                    let cos = (0..3).map(|i| n1[i] * n2[i]).sum::<f64>() / l;
                    angles.push(cos.clamp(-1.0, 1.0).acos());
                }
            }
            for t in angles {
                let deg = t.to_degrees();
                ang = [ang[0].min(deg), ang[1].max(deg)];
            }
        }
        MeshQuality {
            cells: self.cell_count(),
            nodes: self.nodes,
            volume: vol,
            angle_deg: ang,
            edge,
            total_volume: total,
        }
    }
}

/// Triangles of the strip `[0, length) × [0, width]`, periodic in the first coordinate,
/// (mapped onto a ring by `X = (R + s1)(sin(s0/R), cos(s0/R))`, which keeps `J > 0`),
/// `n_s × n_w` quads each split in two: the reference of IBAMR's thick rings. Returns the
/// mesh and the node coordinates `(s0, s1)` (node `i + n_s j` at `s0 = i·length/n_s`).
pub fn periodic_strip(length: f64, width: f64, n_s: usize, n_w: usize) -> (Mesh<2>, Vec<[f64; 2]>) {
    strip_columns(length / n_s as f64, width / n_w as f64, n_s, n_w, true)
}

/// The first `n_s / 2` columns of [`periodic_strip`] (`n_s` even), not wrapped: the
/// half `s0 ∈ [0, length/2]` of the ring on one side of the plane through the nodes at
/// `s0 = 0` and `length/2`. With `n_s` even the alternating diagonals of the whole strip
/// are symmetric about that plane, so the whole ring is this half and its reflection.
/// Node `i + (n_s/2 + 1) j` is at `s0 = i·length/n_s`.
pub fn half_strip(length: f64, width: f64, n_s: usize, n_w: usize) -> (Mesh<2>, Vec<[f64; 2]>) {
    assert!(
        n_s.is_multiple_of(2),
        "a half strip needs an even n_s, got {n_s}"
    );
    strip_columns(length / n_s as f64, width / n_w as f64, n_s / 2, n_w, false)
}

/// `cols × n_w` quads of `ds × dw`, each split in two with alternating diagonals; the
/// last column wraps onto the first when `wrap`.
fn strip_columns(
    ds: f64,
    dw: f64,
    cols: usize,
    n_w: usize,
    wrap: bool,
) -> (Mesh<2>, Vec<[f64; 2]>) {
    let row = if wrap { cols } else { cols + 1 };
    let node = |i: usize, j: usize| (i % row + row * j) as u32;
    let coords: Vec<[f64; 2]> = (0..=n_w)
        .flat_map(|j| (0..row).map(move |i| [i as f64 * ds, j as f64 * dw]))
        .collect();
    let mut cells = Vec::with_capacity(6 * cols * n_w);
    let mut reference = Vec::with_capacity(6 * cols * n_w);
    for j in 0..n_w {
        for i in 0..cols {
            let p = |a: usize, b: usize| [(i + a) as f64 * ds, (j + b) as f64 * dw];
            // Alternate the diagonal so that the mesh has no preferred direction.
            let tris: [[(usize, usize); 3]; 2] = if (i + j) % 2 == 0 {
                [[(0, 0), (1, 0), (1, 1)], [(0, 0), (1, 1), (0, 1)]]
            } else {
                [[(0, 0), (1, 0), (0, 1)], [(1, 0), (1, 1), (0, 1)]]
            };
            for t in tris {
                for (a, b) in t {
                    cells.push(node(i + a, j + b));
                    reference.push(p(a, b));
                }
            }
        }
    }
    let mesh = Mesh::from_cells(row * (n_w + 1), cells, reference).expect("strip cells are valid");
    (mesh, coords)
}

/// Triangles (`D = 2`) or tetrahedra (`D = 3`) filling the box `[0, l_0] × … ` with
/// `n[a]` cells per direction: each square split in two, each cube in Kuhn's six
/// tetrahedra around its main diagonal (conforming across cubes). Returns the mesh and its
/// node positions (node `i + (n_0+1)(j + (n_1+1) k)`).
pub fn box_simplices<const D: usize>(n: [usize; D], l: [f64; D]) -> (Mesh<D>, Vec<[f64; D]>) {
    let m: [usize; D] = std::array::from_fn(|a| n[a] + 1);
    let index = |p: [usize; D]| -> u32 {
        let mut i = 0;
        for a in (0..D).rev() {
            i = i * m[a] + p[a];
        }
        i as u32
    };
    let total: usize = m.iter().product();
    let nodes: Vec<[f64; D]> = (0..total)
        .map(|mut i| {
            std::array::from_fn(|a| {
                let p = i % m[a];
                i /= m[a];
                p as f64 * l[a] / n[a] as f64
            })
        })
        .collect();
    let cubes: usize = n.iter().product();
    let mut cells = Vec::new();
    let perms: &[&[usize]] = if D == 2 {
        &[&[0, 1], &[1, 0]]
    } else {
        &[
            &[0, 1, 2],
            &[0, 2, 1],
            &[1, 0, 2],
            &[1, 2, 0],
            &[2, 0, 1],
            &[2, 1, 0],
        ]
    };
    for mut c in 0..cubes {
        let base: [usize; D] = std::array::from_fn(|a| {
            let p = c % n[a];
            c /= n[a];
            p
        });
        for perm in perms {
            let mut p = base;
            cells.push(index(p));
            for &a in perm.iter() {
                p[a] += 1;
                cells.push(index(p));
            }
        }
    }
    let mesh = Mesh::from_nodes(&nodes, cells).expect("box cells are valid");
    (mesh, nodes)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gradients_reproduce_linear_fields_and_volumes_add_up() {
        let nodes = [
            [0.0, 0.0, 0.0],
            [1.0, 0.1, 0.0],
            [0.2, 1.1, 0.1],
            [0.1, 0.2, 0.9],
        ];
        // One cell given in negative orientation: it is flipped.
        let m = Mesh::<3>::from_nodes(&nodes, vec![0, 2, 1, 3]).unwrap();
        let f = m.deformation_gradient(0, &nodes);
        for (i, row) in f.iter().enumerate() {
            for (j, v) in row.iter().enumerate() {
                assert!((v - if i == j { 1.0 } else { 0.0 }).abs() < 1e-14, "{f:?}");
            }
        }
        let g: [f64; 3] = (0..4).fold([0.0; 3], |s, k| {
            std::array::from_fn(|i| s[i] + m.gradients(0)[k][i])
        });
        assert!(g.iter().all(|v| v.abs() < 1e-14));
        assert!(m.volume(0) > 0.0);
        let (strip, coords) = periodic_strip(2.0, 0.5, 32, 2);
        assert!((strip.reference_volume() - 1.0).abs() < 1e-14);
        assert_eq!(strip.node_count(), 96);
        // Mapped onto an annulus, the area is the polygonal one, (n/2π) sin(2π/n) of π((R+w)² − R²).
        let r = 2.0 / (2.0 * std::f64::consts::PI);
        let x: Vec<[f64; 2]> = coords
            .iter()
            .map(|s| {
                // Clockwise in s0 with s1 outward keeps the orientation positive.
                let th = s[0] / r;
                [(r + s[1]) * th.sin(), (r + s[1]) * th.cos()]
            })
            .collect();
        let exact = std::f64::consts::PI * ((r + 0.5f64).powi(2) - r * r);
        let polygon =
            32.0 / (2.0 * std::f64::consts::PI) * (2.0 * std::f64::consts::PI / 32.0).sin();
        assert!((strip.current_volume(&x) / exact - polygon).abs() < 1e-12);
        assert!(strip.quality(&x).angle_deg[0] > 10.0);
    }

    #[test]
    fn box_meshes_fill_their_box() {
        let (m2, x2) = box_simplices([3, 2], [1.5, 1.0]);
        assert_eq!(m2.cell_count(), 12);
        assert!((m2.current_volume(&x2) - 1.5).abs() < 1e-14);
        let (m3, x3) = box_simplices([2, 2, 3], [1.0, 2.0, 3.0]);
        assert_eq!(m3.cell_count(), 72);
        assert!((m3.current_volume(&x3) - 6.0).abs() < 1e-13);
        let q = m3.quality(&x3);
        assert!(q.volume[0] > 0.0 && (q.total_volume - 6.0).abs() < 1e-13);
    }
}
