//! The seed's oblate bell as tetrahedra (§4.2.2): the shell between the subumbrellar and
//! exumbrellar hemiellipsoids (eq. 4.2.9) above the centre, and the margin ring below it
//! (eq. 4.2.10), both surfaces sharing the margin's vertical axis `b_m`, cut off `d` below
//! the centre.
//!
//! The shell is meshed as a structured block in (meridian arc ψ, azimuth φ, thickness t)
//! — surfaces blended linearly through the thickness, meridian points at uniform arc length
//! of the exumbrella — and each block cell split into Kuhn's six tetrahedra. At the apex the
//! block collapses onto the axis; the tetrahedra that degenerate there are dropped (they
//! have no volume), the rest still tile the shell.

use crate::structure::fe::mesh::Mesh;
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;

/// Shape and meshing of the bell (Table 4.1, L = 1).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct BellShape {
    /// Exumbrellar horizontal semi-axis `a_ex`.
    pub a_ex: f64,
    /// Subumbrellar horizontal semi-axis `a_sub`.
    pub a_sub: f64,
    /// Exumbrellar vertical semi-axis `b_ex`.
    pub b_ex: f64,
    /// Subumbrellar vertical semi-axis `b_sub`.
    pub b_sub: f64,
    /// Vertical semi-axis of the margin `b_m`.
    pub b_m: f64,
    /// Margin length `d` (below the centre).
    pub d: f64,
    /// Element edge along the surfaces, in units of the grid spacing h.
    pub edge_per_h: f64,
    /// Element layers through the thickness (at least one through the thin margin); 0
    /// picks [`BellShape::auto_layers`].
    pub layers: usize,
    /// Mesh one quadrant (x ≥ 0, y ≥ 0) and reflect it into the other three, so that the
    /// mesh is exactly symmetric about the planes x = 0 and y = 0 (the azimuths are
    /// rounded up to a multiple of 4). The default (false) splits every block cell the
    /// same way round, which no reflection maps onto itself. A bell in a mirror box uses
    /// this mesh's quadrant or half ([`BellMesh::reduce`]); a full box with it is that
    /// run's exact reference. Left out of the JSON form while false.
    #[serde(skip_serializing_if = "std::ops::Not::not")]
    pub mirrored: bool,
}

impl Default for BellShape {
    fn default() -> Self {
        BellShape {
            a_ex: 0.6125,
            a_sub: 0.5925,
            b_ex: 0.5,
            b_sub: 0.35,
            b_m: 0.5,
            d: 0.1,
            edge_per_h: 1.0,
            layers: 0,
            mirrored: false,
        }
    }
}

/// The meshed bell: mesh, reference node positions (centre at the origin, axis along z),
/// and per node its surface parameters.
pub struct BellMesh {
    /// The tetrahedra.
    pub mesh: Mesh<3>,
    /// Reference positions.
    pub nodes: Vec<[f64; 3]>,
    /// Meridian rings of the block (for the apex and margin nodes).
    pub rings: usize,
    /// Nodes per ring.
    pub azimuths: usize,
    /// Per cell, the through-thickness column of the block it was cut from (numbered from
    /// 0 in the order the cells first meet them): what a dilatation patch spans.
    pub columns: Vec<u32>,
    /// Per node, its depth through the shell: 0 on the subumbrella, 1 on the exumbrella
    /// (the blend parameter `t` of [`BellShape::point`]).
    pub depth: Vec<f64>,
}

/// One quadrant or half of a mirrored [`BellMesh`] (see [`BellMesh::reduce`]).
pub struct ReducedBell {
    /// The tetrahedra of the part.
    pub mesh: Mesh<3>,
    /// Their nodes' reference positions.
    pub nodes: Vec<[f64; 3]>,
    /// For every node of the whole mesh, the node of the part it is an image of and the
    /// signs of the image's x and y relative to it.
    pub images: Vec<(u32, [f64; 2])>,
    /// Per node of the part, which of x and y it lies on the plane of (bit 0: x = 0,
    /// bit 1: y = 0), for the mirror axes of the part only.
    pub on_plane: Vec<u8>,
    /// Per cell of the part, its column ([`BellMesh::columns`]).
    pub columns: Vec<u32>,
    /// Per node of the part, its depth ([`BellMesh::depth`]).
    pub depth: Vec<f64>,
}

impl BellShape {
    /// Checks the shape; `Err((key, reason))`.
    pub fn validate(&self) -> Result<(), (&'static str, String)> {
        for (k, v) in [
            ("a_ex", self.a_ex),
            ("a_sub", self.a_sub),
            ("b_ex", self.b_ex),
            ("b_sub", self.b_sub),
            ("b_m", self.b_m),
            ("edge_per_h", self.edge_per_h),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err((k, format!("must be positive, got {v}")));
            }
        }
        if self.a_sub >= self.a_ex || self.b_sub >= self.b_ex {
            return Err((
                "a_sub",
                "the subumbrella must lie inside the exumbrella".into(),
            ));
        }
        if !(self.d >= 0.0 && self.d < self.b_m) {
            return Err(("d", format!("must be in [0, b_m), got {}", self.d)));
        }
        Ok(())
    }

    /// The angle ψ at the margin tip: `cos ψ_m = −d / b_m`.
    fn psi_end(&self) -> f64 {
        (-self.d / self.b_m).acos()
    }

    /// Point of a surface (`t = 0` subumbrella, `1` exumbrella) at meridian angle ψ (0 at
    /// the apex) and azimuth φ; the lower part (ψ > π/2) is the margin ellipse.
    pub fn point(&self, psi: f64, phi: f64, t: f64) -> [f64; 3] {
        let (a, b) = if psi <= PI / 2.0 {
            (
                self.a_sub + t * (self.a_ex - self.a_sub),
                self.b_sub + t * (self.b_ex - self.b_sub),
            )
        } else {
            (self.a_sub + t * (self.a_ex - self.a_sub), self.b_m)
        };
        let r = a * psi.sin();
        [r * phi.cos(), r * phi.sin(), b * psi.cos()]
    }

    /// [`BellShape::point`] at azimuth `j` of `n_phi` (a multiple of 4), computed in the
    /// first quadrant and reflected exactly, with the coordinates on the planes x = 0
    /// and y = 0 exactly zero.
    fn mirrored_point(&self, psi: f64, j: usize, n_phi: usize, t: f64) -> [f64; 3] {
        let quarter = n_phi / 4;
        let (jq, sx, sy) = match j / quarter {
            0 => (j, 1.0, 1.0),
            1 => (2 * quarter - j, -1.0, 1.0),
            2 => (j - 2 * quarter, -1.0, -1.0),
            _ => (n_phi - j, 1.0, -1.0),
        };
        let phi = 2.0 * PI * jq as f64 / n_phi as f64;
        let mut p = self.point(psi, phi, t);
        if jq == 0 {
            p[1] = 0.0;
        }
        if jq == quarter {
            p[0] = 0.0;
        }
        [sx * p[0] + 0.0, sy * p[1] + 0.0, p[2]]
    }

    /// The exact volume of the shell: the hemiellipsoid difference plus the margin ring.
    pub fn exact_volume(&self) -> f64 {
        let cap =
            2.0 / 3.0 * PI * (self.a_ex.powi(2) * self.b_ex - self.a_sub.powi(2) * self.b_sub);
        let ring = PI
            * (self.a_ex.powi(2) - self.a_sub.powi(2))
            * (self.d - self.d.powi(3) / (3.0 * self.b_m.powi(2)));
        cap + ring
    }

    /// Layers that keep the elements under the thick apex (`b_ex − b_sub` = 0.15 L against
    /// 0.02 L at the margin) no more than about 1.6 edges deep, and at least two: deeper
    /// elements are cut into many slivers by the quadrature-point bisection (two layers
    /// at h = L/64 gave 43.6 points per element, 8.1 M in all; six give 4.6, 2.6 M).
    pub fn auto_layers(&self, edge: f64) -> usize {
        let deepest = (self.b_ex - self.b_sub).max(self.a_ex - self.a_sub);
        ((deepest / (1.6 * edge)).round() as usize).max(2)
    }

    /// Meshes the bell for grid spacing `h`.
    pub fn mesh(&self, h: f64) -> Result<BellMesh, String> {
        self.validate().map_err(|(k, r)| format!("{k}: {r}"))?;
        let edge = self.edge_per_h * h;
        // Meridian of the exumbrella at uniform arc length.
        let samples = 4000;
        let psi_end = self.psi_end();
        let mut arc = vec![0.0; samples + 1];
        let mut prev = self.point(0.0, 0.0, 1.0);
        for k in 1..=samples {
            let p = self.point(psi_end * k as f64 / samples as f64, 0.0, 1.0);
            arc[k] = arc[k - 1] + ((p[0] - prev[0]).powi(2) + (p[2] - prev[2]).powi(2)).sqrt();
            prev = p;
        }
        let length = arc[samples];
        let n_psi = ((length / edge).ceil() as usize).max(3);
        let psis: Vec<f64> = (0..=n_psi)
            .map(|i| {
                let target = length * i as f64 / n_psi as f64;
                let k = arc.partition_point(|&s| s < target).clamp(1, samples);
                let f = (target - arc[k - 1]) / (arc[k] - arc[k - 1]).max(1e-300);
                psi_end * (k as f64 - 1.0 + f) / samples as f64
            })
            .collect();
        let mut n_phi = ((2.0 * PI * self.a_ex / edge).ceil() as usize).max(8);
        if self.mirrored {
            n_phi = n_phi.div_ceil(4) * 4;
        }
        let layers = if self.layers == 0 {
            self.auto_layers(edge)
        } else {
            self.layers
        };
        // Nodes: ring i (ψ), azimuth j, layer k; ring 0 is one node per layer (the axis).
        let mut nodes = Vec::new();
        let mut depth = Vec::new();
        let mut id = vec![0u32; (n_psi + 1) * n_phi * (layers + 1)];
        let slot = |i: usize, j: usize, k: usize| (i * n_phi + j % n_phi) * (layers + 1) + k;
        for i in 0..=n_psi {
            for j in 0..n_phi {
                for k in 0..=layers {
                    if i == 0 && j > 0 {
                        id[slot(i, j, k)] = id[slot(0, 0, k)];
                        continue;
                    }
                    id[slot(i, j, k)] = nodes.len() as u32;
                    let t = k as f64 / layers as f64;
                    depth.push(t);
                    nodes.push(if self.mirrored {
                        self.mirrored_point(psis[i], j, n_phi, t)
                    } else {
                        let phi = 2.0 * PI * j as f64 / n_phi as f64;
                        self.point(psis[i], phi, t)
                    });
                }
            }
        }
        let mut cells = Vec::new();
        let mut columns = Vec::new();
        let mut column_of = std::collections::HashMap::new();
        let perms: [[usize; 3]; 6] = [
            [0, 1, 2],
            [0, 2, 1],
            [1, 0, 2],
            [1, 2, 0],
            [2, 0, 1],
            [2, 1, 0],
        ];
        // A mirrored mesh splits the first quadrant's block cells and reflects them, in
        // the order x ≥ 0 ≤ y, x ≤ 0 ≤ y, x ≤ 0 ≥ y, x ≥ 0 ≥ y; a reflection turns a
        // tetrahedron inside out, so two of its vertices swap.
        let quadrants = if self.mirrored { 4 } else { 1 };
        let sector = n_phi / quadrants;
        for q in 0..quadrants {
            let flip = |j: usize, n: usize| -> isize {
                match q {
                    0 => j as isize,
                    1 => (n / 2) as isize - j as isize,
                    2 => (n / 2 + j) as isize,
                    _ => -(j as isize),
                }
            };
            let reflects = q % 2 == 1;
            for i in 0..n_psi {
                for j in 0..sector {
                    for k in 0..layers {
                        for perm in perms {
                            let mut p = [i, j, k];
                            let at = |p: [usize; 3]| {
                                let jj = flip(p[1], n_phi).rem_euclid(n_phi as isize) as usize;
                                id[slot(p[0], jj, p[2])]
                            };
                            let mut tet = vec![at(p)];
                            for a in perm {
                                p[a] += 1;
                                tet.push(at(p));
                            }
                            let mut uniq = tet.clone();
                            uniq.sort_unstable();
                            uniq.dedup();
                            if uniq.len() == 4 {
                                if reflects {
                                    tet.swap(1, 2);
                                }
                                cells.extend(tet);
                                let next = column_of.len() as u32;
                                columns.push(*column_of.entry((q, i, j)).or_insert(next));
                            }
                        }
                    }
                }
            }
        }
        let mesh = Mesh::from_nodes(&nodes, cells)?;
        Ok(BellMesh {
            mesh,
            nodes,
            rings: n_psi + 1,
            azimuths: n_phi,
            columns,
            depth,
        })
    }
}

/// Per cell of `mesh`, the direction across the shell: the gradient of the nodes'
/// `depth`, normal to the layers.
pub fn thickness_directions(mesh: &Mesh<3>, depth: &[f64]) -> Vec<[f64; 3]> {
    (0..mesh.cell_count())
        .map(|c| {
            let mut g = [0.0; 3];
            for (&n, grad) in mesh.cell(c).iter().zip(mesh.gradients(c)) {
                for i in 0..3 {
                    g[i] += depth[n as usize] * grad[i];
                }
            }
            g
        })
        .collect()
}

impl BellMesh {
    /// The part of a mirrored mesh ([`BellShape::mirrored`]) on the positive side of the
    /// planes x = 0 (if `mirror[0]`) and y = 0 (if `mirror[1]`): the first quadrant, or
    /// the half y ≥ 0. Its cells are those of the part in the whole mesh's order, its
    /// nodes those they use in the whole mesh's order.
    pub fn reduce(&self, mirror: [bool; 2]) -> Result<ReducedBell, String> {
        if mirror[0] && !mirror[1] {
            return Err("a bell reduces to the half y >= 0 or to a quadrant, not to x >= 0".into());
        }
        let parts = match mirror {
            [true, true] => 4,
            [false, true] => 2,
            _ => 1,
        };
        if !self.azimuths.is_multiple_of(4) {
            return Err("only a mirrored bell mesh (shape.mirrored) can be reduced".into());
        }
        let cells = self.mesh.cell_count();
        if !cells.is_multiple_of(4) {
            return Err("a mirrored bell has four copies of each cell".into());
        }
        let kept = cells / parts;
        let mut keep = vec![u32::MAX; self.nodes.len()];
        let mut nodes = Vec::new();
        let mut depth = Vec::new();
        let mut conn = Vec::with_capacity(4 * kept);
        let mut used = vec![false; self.nodes.len()];
        for c in 0..kept {
            for &n in self.mesh.cell(c) {
                used[n as usize] = true;
            }
        }
        for (n, &u) in used.iter().enumerate() {
            if u {
                keep[n] = nodes.len() as u32;
                nodes.push(self.nodes[n]);
                depth.push(self.depth[n]);
            }
        }
        for c in 0..kept {
            conn.extend(self.mesh.cell(c).iter().map(|&n| keep[n as usize]));
        }
        // Every node is the image of one of the part: reflect it into the part.
        let index: std::collections::HashMap<[u64; 3], u32> = nodes
            .iter()
            .enumerate()
            .map(|(i, p)| (p.map(|v: f64| (v + 0.0).to_bits()), i as u32))
            .collect();
        let mut images = Vec::with_capacity(self.nodes.len());
        for p in &self.nodes {
            let sx = if mirror[0] && p[0] < 0.0 { -1.0 } else { 1.0 };
            let sy = if mirror[1] && p[1] < 0.0 { -1.0 } else { 1.0 };
            let q = [sx * p[0] + 0.0, sy * p[1] + 0.0, p[2]];
            let r = index
                .get(&q.map(|v| v.to_bits()))
                .ok_or("a node of the bell has no image in its part: the mesh is not mirrored")?;
            images.push((*r, [sx, sy]));
        }
        let on_plane = nodes
            .iter()
            .map(|p| u8::from(mirror[0] && p[0] == 0.0) | (u8::from(mirror[1] && p[1] == 0.0) << 1))
            .collect();
        Ok(ReducedBell {
            mesh: Mesh::from_nodes(&nodes, conn)?,
            nodes,
            images,
            on_plane,
            columns: self.columns[..kept].to_vec(),
            depth,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_mirrored_bell_is_four_reflected_quadrants() {
        let shape = BellShape {
            mirrored: true,
            ..Default::default()
        };
        let b = shape.mesh(1.0 / 16.0).unwrap();
        assert_eq!(b.azimuths % 4, 0);
        let q = b.mesh.quality(&b.nodes);
        assert!(q.volume[0] > 0.0, "{q:?}");
        let exact = shape.exact_volume();
        assert!((q.total_volume / exact - 1.0).abs() < 0.03, "{q:?}");
        for (mirror, parts) in [([true, true], 4.0), ([false, true], 2.0)] {
            let r = b.reduce(mirror).unwrap();
            let v = r.mesh.reference_volume();
            // The parts are exact copies: the same volume to round-off.
            assert!((parts * v / q.total_volume - 1.0).abs() < 1e-12, "{v}");
            assert!(r
                .nodes
                .iter()
                .all(|p| p[1] >= 0.0 && (!mirror[0] || p[0] >= 0.0)));
            for (n, &(k, s)) in r.images.iter().enumerate() {
                let (p, q) = (b.nodes[n], r.nodes[k as usize]);
                assert_eq!(
                    [s[0] * q[0] + 0.0, s[1] * q[1] + 0.0, q[2]],
                    [p[0] + 0.0, p[1] + 0.0, p[2]]
                );
            }
            assert!(r.on_plane.contains(&2));
        }
        let plain = BellShape::default().mesh(1.0 / 16.0).unwrap();
        assert!(plain.reduce([true, true]).is_err() || plain.azimuths % 4 == 0);
    }

    #[test]
    fn the_meshed_bell_has_the_analytic_shell_volume_and_no_bad_cells() {
        let shape = BellShape::default();
        let exact = shape.exact_volume();
        let mut errors = Vec::new();
        for h in [1.0 / 16.0, 1.0 / 32.0] {
            let b = shape.mesh(h).unwrap();
            let q = b.mesh.quality(&b.nodes);
            assert!(q.volume[0] > 0.0, "{q:?}");
            assert!(q.angle_deg[0] > 1.0, "{q:?}");
            errors.push((q.total_volume / exact - 1.0).abs());
        }
        // The polyhedral shell converges to the smooth one at second order.
        assert!(errors[1] < 0.01, "{errors:?}");
        assert!(errors[1] < 0.4 * errors[0], "{errors:?}");
    }
}
