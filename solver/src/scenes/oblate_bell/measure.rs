//! How a run measures its bell: the whole bell's positions (rebuilt from a mirror box), a
//! sample of its state, the margin's mean tension, what the fringe took, and the
//! vorticity slice of seed Fig. 4.2.

use super::run::OblateBellRun;
use super::sample::{BellSample, WholePositions};

impl OblateBellRun {
    /// The whole bell's node positions in the whole box: the simulated ones, or, in a
    /// mirror box, every node of the whole mesh as the reflection of its image in the
    /// part (rebuilt in a buffer kept for it, so a step's measurement allocates nothing).
    pub fn whole_positions(&self) -> WholePositions<'_> {
        let x = self.sim.positions();
        let shifted = self.sim.shift() != [0; 3];
        let lab = self.sim.offset();
        let Some(images) = &self.images else {
            // The whole mesh's vertices: a quadratic bell's midpoints come after them.
            let x = &x[..self.nodes.reference.len()];
            if !shifted {
                return WholePositions::Simulated(x);
            }
            let mut buf = self.whole.borrow_mut();
            buf.clear();
            buf.extend(x.iter().map(|p| std::array::from_fn(|a| p[a] + lab[a])));
            drop(buf);
            return WholePositions::Reflected(self.whole.borrow());
        };
        // A mirror axis never shifts, so the offset is along the others only.
        let o: [f64; 3] = std::array::from_fn(|a| self.origin[a] + lab[a]);
        let mut buf = self.whole.borrow_mut();
        buf.clear();
        buf.extend(images.iter().map(|&(k, s)| {
            let p = x[k as usize];
            [o[0] + s[0] * p[0], o[1] + s[1] * p[1], p[2] + o[2]]
        }));
        drop(buf);
        WholePositions::Reflected(self.whole.borrow())
    }

    /// The y-vorticity on the xz-plane through the bell's initial axis, with the cut of the
    /// bell's surface by that plane as its outline (seed Fig. 4.2).
    pub fn field_slice(&self) -> crate::observe::vorticity::FieldSlice {
        use crate::observe::vorticity::{plane_cut, plane_index, vorticity_y_plane};
        let g = self.sim.grid();
        let [nx, _, nz] = g.n();
        let [hx, hy, hz] = g.h();
        let [lx, _, lz] = g.len();
        let o = self.origin;
        // The cell-centre plane just above the axis (a whole box rounds the half up).
        let j = if g.mirror()[1] {
            0
        } else {
            plane_index(g, self.params.center[1])
        };
        let y0 = (j as f64 + 0.5) * hy;
        let w = vorticity_y_plane(g, self.sim.fluid().velocity(), j);
        let mesh = &self.sim.structure().mesh;
        let facets = mesh.boundary_facets();
        // The part's faces on the mirror plane x = 0 are inside the whole bell: no outline.
        let mut outline: Vec<Vec<[f64; 2]>> = plane_cut(mesh, &facets, self.sim.positions(), y0)
            .into_iter()
            .filter(|s| !(g.mirror()[0] && s.iter().all(|p| p[0] == 0.0)))
            .map(|s| s.iter().map(|p| [p[0] + o[0], p[1]]).collect())
            .collect();
        let (na, extent, values) = if g.mirror()[0] {
            // The whole plane: ω_y is odd under x -> 2 x_c - x, and the lattice points
            // i h, i = -(n - 1) ... n - 1, about the axis stand for the whole box's.
            let na = 2 * nx - 1;
            let mut v = vec![0.0f32; na * nz];
            for k in 0..nz {
                for i in 0..nx {
                    let val = w[i + nx * k] as f32;
                    v[(nx - 1 + i) + na * k] = val;
                    v[(nx - 1 - i) + na * k] = -val;
                }
            }
            let mirrored: Vec<Vec<[f64; 2]>> = outline
                .iter()
                .map(|s| s.iter().map(|p| [2.0 * o[0] - p[0], p[1]]).collect())
                .collect();
            outline.extend(mirrored);
            let half = (nx as f64 - 0.5) * hx;
            (na, [o[0] - half, o[0] + half, -0.5 * hz, lz - 0.5 * hz], v)
        } else {
            (
                nx,
                [-0.5 * hx, lx - 0.5 * hx, -0.5 * hz, lz - 0.5 * hz],
                w.iter().map(|&v| v as f32).collect(),
            )
        };
        crate::observe::vorticity::FieldSlice {
            t: self.sim.time(),
            label: format!("ω_y at y = {:.2}", y0 + o[1]),
            na,
            nb: nz,
            extent,
            values,
            outline,
        }
    }

    /// The bell axis `(x, y)`: the centroid of the whole bell's nodes `x`.
    fn axis(x: &[[f64; 3]]) -> [f64; 2] {
        let n = x.len() as f64;
        [
            x.iter().map(|p| p[0]).sum::<f64>() / n,
            x.iter().map(|p| p[1]).sum::<f64>() / n,
        ]
    }

    /// Mean distance of the margin nodes of `x` (the whole bell) from the axis.
    fn margin_radius(&self, x: &[[f64; 3]], axis: [f64; 2]) -> f64 {
        let m = &self.nodes.margin;
        m.iter()
            .map(|&k| {
                let p = x[k as usize];
                ((p[0] - axis[0]).powi(2) + (p[1] - axis[1]).powi(2)).sqrt()
            })
            .sum::<f64>()
            / m.len().max(1) as f64
    }

    /// Active tension averaged over the margin's volume (eq. 5.2.2's `T_i`).
    pub fn margin_tension(&self, t: f64) -> f64 {
        let p = &self.params;
        if p.wave_travel == 0.0 {
            let w: f64 = self.margin_cells.iter().map(|&(_, w)| w).sum();
            return p.tension() * p.alpha(t, 0.0) * w;
        }
        p.tension()
            * self
                .margin_cells
                .iter()
                .map(|&(theta, w)| w * p.alpha(t, theta))
                .sum::<f64>()
    }

    /// What the per-step work and cost of transport need: time, margin radius, apex height.
    pub(super) fn stroke_state(&self) -> [f64; 3] {
        let x = self.whole_positions();
        let radius = self.margin_radius(&x, Self::axis(&x));
        [self.sim.time(), radius, x[self.nodes.apex as usize][2]]
    }

    /// The bell's state now.
    pub fn sample(&self) -> BellSample {
        let whole = self.whole_positions();
        let x = &whole[..];
        let axis = Self::axis(x);
        let m = &self.nodes.margin;
        let radius = self.margin_radius(x, axis);
        let t = self.sim.time();
        let tension = self.margin_tension(t);
        let mz = m.iter().map(|&k| x[k as usize][2]).sum::<f64>() / m.len().max(1) as f64;
        let apex = x[self.nodes.apex as usize];
        let tilt_deg = (apex[0] - axis[0]).atan2(apex[2] - mz).to_degrees();
        let mean = |nodes: &[u32]| -> [f64; 3] {
            let n = nodes.len() as f64;
            std::array::from_fn(|i| nodes.iter().map(|&k| x[k as usize][i]).sum::<f64>() / n)
        };
        let (a, b) = (mean(&self.nodes.sides[0]), mean(&self.nodes.sides[1]));
        let offset_deg = (a[2] - b[2]).atan2(a[0] - b[0]).to_degrees();
        BellSample {
            t,
            margin_radius: radius,
            apex_z: apex[2],
            volume_ratio: self.sim.structure().volume(self.sim.positions()) / self.reference_volume,
            margin_tension: tension,
            tilt_deg,
            offset_deg,
        }
    }

    /// The downward momentum and the energy the fringe took in the last step, of the
    /// whole box (a mirror box holds a half or a quarter of it); zeros without one.
    pub(super) fn fringe_taken(&self) -> [f64; 2] {
        let parts = self
            .params
            .symmetry
            .mirrors()
            .iter()
            .filter(|&&m| m)
            .count();
        let whole = (1 << parts) as f64;
        self.sim.fluid().fringe_last_step().map_or([0.0; 2], |t| {
            [whole * t.downward_momentum, whole * t.energy]
        })
    }
}
