//! A bell run ([`OblateBellRun`]): the bell, its laws, the fluid and the starting step
//! built from the parameters, and its stepping, with an adaptive run's step re-chosen from
//! a warm estimate of the current shape.

use super::activation::BETA_LEVEL;
use super::params::OblateBell;
use super::sample::{BellNodes, BellSample};
use crate::fluid::FluidParams;
use crate::guard::Diverged;
use crate::guard::Divergence;
use crate::integrator::{DtEstimate, PowerIteration, Simulation, StepParams, POWER_ITERATIONS};
use crate::scenes::oblate_bell::mesh::{thickness_directions, BellShape};
use crate::scenes::Frame;
use crate::structure::fe::body::FeBody;
use crate::structure::fe::dilatation::DilatationPatch;
use crate::structure::fe::material::{
    ActiveTension, InversionBarrier, Law, NeoHookean, ThicknessStiffness,
};
use crate::structure::fe::quadratic::{Element, QuadraticMesh};
use std::f64::consts::PI;

/// Peak flow speed expected of a swimming bell, in diameters per period.
const PEAK_SPEED: f64 = 2.0;

/// CFL number of the advective step limit.
const ADVECTIVE_CFL: f64 = 0.5;

/// Power iterations of each re-estimate, started from the last eigenvector. Four follow
/// the largest frequency of the deforming bell to within 2 % of sixty cold ones (test
/// `adaptive_estimate_tracks_a_cold_one`), well inside the estimate's safety (the
/// boundary lies 1.3–2× beyond it). Each iteration costs about half a step (one spread of
/// the nodal force difference, one projection, one interpolation), so a re-estimate costs
/// about two steps; eight, as the ladders before issue 20 ran, cost ~5.
pub(super) const WARM_ITERATIONS: usize = 4;

/// Largest growth of the step from one segment to the next: the variable-step
/// Adams–Bashforth weights stay moderate, and a step the structure has not yet been
/// tested at is approached, not jumped to.
pub(super) const MAX_STEP_GROWTH: f64 = 1.5;

/// Smallest step of an adaptive run, as a fraction of its first: below it the run is
/// stopped as collapsed rather than left to crawl.
const STEP_FLOOR: f64 = 1.0 / 16.0;

/// A bell job.
pub struct OblateBellRun {
    /// The simulation.
    pub sim: Simulation<FeBody<3>, 3>,
    /// Measured nodes.
    pub nodes: BellNodes,
    /// Parameters.
    pub params: OblateBell,
    /// The stable-step estimate.
    pub estimate: DtEstimate,
    /// The step the run started with.
    pub dt0: f64,
    /// The power iteration of the estimate, kept warm for an adaptive step.
    pub(super) power: Option<PowerIteration<3>>,
    pub(super) reference_volume: f64,
    /// Margin cells (reference height above the tip below `d`), their azimuth ϑ and their
    /// weight `β · volume / margin volume`, for the margin-mean tension of eq. 5.2.2.
    pub(super) margin_cells: Vec<(f64, f64)>,
    /// In a mirror box: for each node of the whole bell, its image in the part and the
    /// signs of x and y (see [`crate::scenes::oblate_bell::mesh::ReducedBell::images`]).
    pub(super) images: Option<Vec<(u32, [f64; 2])>>,
    /// Where the box's origin lies in the whole box.
    pub(super) origin: [f64; 3],
    /// The buffer of [`OblateBellRun::whole_positions`] in a mirror box.
    pub(super) whole: std::cell::RefCell<Vec<[f64; 3]>>,
}

impl OblateBellRun {
    /// Builds the bell, its laws, the fluid and the step.
    pub fn new(p: &OblateBell) -> Result<Self, String> {
        p.validate()
            .map_err(|(k, r)| format!("parameter `{k}`: {r}"))?;
        let grid = p.grid()?;
        let mirrors = p.symmetry.mirrors();
        let quadratic = p.element == Element::Quadratic;
        let shape = BellShape {
            mirrored: p.shape.mirrored || !p.symmetry.is_none(),
            edge_per_h: if quadratic {
                2.0 * p.shape.edge_per_h
            } else {
                p.shape.edge_per_h
            },
            ..p.shape.clone()
        };
        let whole = shape.mesh(p.h())?;
        // The box's part of the bell: all of it, or the quadrant or half beyond the
        // mirror planes, whose nodes on a plane keep their normal velocity zero.
        let part = if p.symmetry.is_none() {
            None
        } else {
            Some(whole.reduce([mirrors[0], mirrors[1]])?)
        };
        let whole_nodes = whole.nodes;
        let (mesh, part_nodes, images, on_plane, columns, depth) = match part {
            Some(r) => (
                r.mesh,
                r.nodes,
                Some(r.images),
                r.on_plane,
                r.columns,
                r.depth,
            ),
            None => (
                whole.mesh,
                whole_nodes.clone(),
                None,
                Vec::new(),
                whole.columns,
                whole.depth,
            ),
        };
        let cells = mesh.cell_count();
        let tip = -p.shape.d;
        let mut eta = Vec::with_capacity(cells);
        let mut fibres = Vec::with_capacity(cells);
        let mut beta = Vec::with_capacity(cells);
        let mut vartheta = Vec::with_capacity(cells);
        let mut margin_cell = Vec::with_capacity(cells);
        let mesh_volume: Vec<f64> = (0..cells).map(|c| mesh.volume(c)).collect();
        let rules = crate::structure::fe::quadrature::Rules::new(3, BETA_LEVEL);
        for c in 0..cells {
            let v = mesh.cell(c);
            let centroid: [f64; 3] = std::array::from_fn(|i| {
                v.iter().map(|&n| part_nodes[n as usize][i]).sum::<f64>() / 4.0
            });
            eta.push(p.eta_base + (p.eta_top - p.eta_base) * OblateBell::gamma(&centroid));
            let r = (centroid[0].powi(2) + centroid[1].powi(2))
                .sqrt()
                .max(1e-12);
            fibres.push([-centroid[1] / r, centroid[0] / r, 0.0]);
            let mut corners: [[f64; 3]; 4] = std::array::from_fn(|j| part_nodes[v[j] as usize]);
            if shape.mirrored {
                // The 512-point rule is not symmetric under a swap of vertices, which a
                // reflected cell has: β (a function of height) is averaged over the
                // corners taken by height, the same for a cell and its images.
                corners.sort_by(|a, b| a[2].total_cmp(&b[2]));
            }
            beta.push(p.cell_beta(&corners, tip, &rules));
            vartheta.push((centroid[0] / r).clamp(-1.0, 1.0).acos());
            margin_cell.push(centroid[2] - tip < p.shape.d);
        }
        let passive = NeoHookean {
            eta,
            kappa: p.kappa,
            shear: p.shear,
        };
        let q = p.clone();
        let b = beta.clone();
        let theta = vartheta.clone();
        let active = ActiveTension {
            fibres,
            tension: Box::new(move |c, t| {
                if b[c] == 0.0 {
                    0.0
                } else {
                    q.tension() * b[c] * q.alpha(t, theta[c])
                }
            }),
            max_tension: p.tension(),
            form: p.active,
        };
        let mut laws: Vec<Box<dyn Law<3>>> = vec![Box::new(passive), Box::new(active)];
        if p.barrier_modulus > 0.0 {
            laws.push(Box::new(InversionBarrier {
                modulus: p.barrier_modulus,
                onset: p.barrier_onset,
            }));
        }
        if p.thickness_modulus > 0.0 {
            let across = thickness_directions(&mesh, &depth);
            laws.push(Box::new(ThicknessStiffness::across(
                &across,
                p.thickness_modulus,
            )));
        }
        // The fluid sees every node: a quadratic bell's midpoints follow its vertices.
        let (mut body, part_nodes) = if quadratic {
            let q = QuadraticMesh::promote(mesh, &part_nodes)?;
            let on_plane = q.extend_mask(&on_plane);
            let nodes = q.nodes.clone();
            let mut body = FeBody::quadratic(q, laws);
            body.set_plane_nodes(on_plane);
            (body, nodes)
        } else {
            let mut body = FeBody::new(mesh, laws);
            body.set_plane_nodes(on_plane);
            (body, part_nodes)
        };
        body.point_density = p.point_density;
        if p.dilatation == DilatationPatch::Column {
            body.set_dilatation_patches(columns, p.cell_dilatation);
        }
        let origin = p.origin();
        if shape.mirrored {
            body.mirror_ties = Some(std::array::from_fn(|a| p.center[a] - origin[a]));
        }
        let x0: Vec<[f64; 3]> = part_nodes
            .iter()
            .map(|n| std::array::from_fn(|i| n[i] + p.center[i] - origin[i]))
            .collect();
        let margin: Vec<u32> = (0..whole_nodes.len() as u32)
            .filter(|&n| whole_nodes[n as usize][2] - tip < p.shape.d)
            .collect();
        let apex = (0..whole_nodes.len())
            .filter(|&n| whole_nodes[n][0] == 0.0 && whole_nodes[n][1] == 0.0)
            .max_by(|&a, &b| whole_nodes[a][2].total_cmp(&whole_nodes[b][2]))
            .ok_or("no apex node")? as u32;
        let side = |theta0: f64| -> Vec<u32> {
            margin
                .iter()
                .copied()
                .filter(|&n| {
                    let p = whole_nodes[n as usize];
                    let theta = p[1].atan2(p[0]).abs();
                    (theta - theta0).abs() < PI / 6.0
                })
                .collect()
        };
        let sides = [side(0.0), side(PI)];
        if sides.iter().any(|s| s.is_empty()) {
            return Err("no margin nodes on the sides of the turn".into());
        }
        let margin_volume: f64 = (0..cells)
            .filter(|&c| margin_cell[c])
            .map(|c| mesh_volume[c])
            .sum();
        let margin_cells = (0..cells)
            .filter(|&c| margin_cell[c] && beta[c] > 0.0)
            .map(|c| (vartheta[c], beta[c] * mesh_volume[c] / margin_volume))
            .collect();
        let reference_volume = body.volume(&x0);
        let mut sim = Simulation::new(
            &grid,
            FluidParams::new(1.0, p.mu()).with_advection(p.convection),
            body,
            x0,
            StepParams::new(0.0),
        );
        sim.fluid_mut().set_fringe(p.fringe.clone());
        // Peak speeds of a swimming bell stay near a diameter per period. The tension
        // stiffens the margin most at full activation: the estimate is taken there.
        let period = 1.0 / p.frequency;
        let peak = (0..200)
            .map(|k| k as f64 * period / 200.0)
            .max_by(|a, b| p.alpha(*a, 0.0).total_cmp(&p.alpha(*b, 0.0)))
            .unwrap_or(0.0);
        let mut power = PowerIteration::new(&sim);
        let omega = power.omega_max(&mut sim, peak, POWER_ITERATIONS);
        let estimate = sim.dt_estimate_from(omega, PEAK_SPEED * p.frequency, ADVECTIVE_CFL);
        let dt = if p.dt > 0.0 {
            p.dt
        } else {
            p.dt_fraction * estimate.limit()
        };
        let steps_per_cycle = (1.0 / (p.frequency * dt)).ceil().max(1.0);
        let dt0 = 1.0 / (p.frequency * steps_per_cycle);
        sim.set_dt(dt0);
        if p.frame == Frame::Follow {
            sim.follow_from_here();
        }
        Ok(OblateBellRun {
            sim,
            dt0,
            power: p.adaptive_dt.then_some(power),
            nodes: BellNodes {
                margin,
                apex,
                sides,
                reference: whole_nodes,
            },
            params: p.clone(),
            estimate,
            reference_volume,
            margin_cells,
            images,
            origin,
            whole: std::cell::RefCell::new(Vec::new()),
        })
    }

    /// Steps per cycle (of the starting step, for an adaptive run).
    pub fn steps_per_cycle(&self) -> u64 {
        (1.0 / (self.params.frequency * self.dt0)).round() as u64
    }

    /// The time in `[t0, t1]` when the activation is strongest anywhere on the margin
    /// (sampled): the structure is stiffest then.
    fn stiffest_time(&self, t0: f64, t1: f64) -> f64 {
        let strongest = |t: f64| {
            (0..=8)
                .map(|k| self.params.alpha(t, PI * k as f64 / 8.0))
                .fold(f64::MIN, f64::max)
        };
        (0..=8)
            .map(|k| t0 + (t1 - t0) * k as f64 / 8.0)
            .max_by(|a, b| strongest(*a).total_cmp(&strongest(*b)))
            .unwrap_or(t0)
    }

    /// The step for `[now, t_end]` of an adaptive run: `dt_fraction` × the estimate at the
    /// current shape, the strongest tension of the interval and the current peak flow
    /// speed, at most [`MAX_STEP_GROWTH`] × the last step, shortened so that a whole
    /// number of steps ends exactly at `t_end`. Returns the step and their number.
    pub(super) fn adaptive_step(&mut self, t_end: f64) -> Result<(f64, u64), Diverged> {
        let now = self.sim.time();
        let probe = self.stiffest_time(now, t_end);
        let mut power = self
            .power
            .take()
            .expect("an adaptive run keeps its power iteration");
        let omega = power.omega_max(&mut self.sim, probe, WARM_ITERATIONS);
        self.power = Some(power);
        let flow = self.sim.fluid().max_speed().into_iter().fold(0.0, f64::max);
        let speed = flow.max(PEAK_SPEED * self.params.frequency);
        let estimate = self.sim.dt_estimate_from(omega, speed, ADVECTIVE_CFL);
        let target = (self.params.dt_fraction * estimate.limit())
            .min(MAX_STEP_GROWTH * self.sim.params().dt);
        let floor = self.dt0 * STEP_FLOOR;
        if target.is_nan() || target < floor {
            return Err(Diverged {
                reason: Divergence::StepCollapsed { dt: target, floor },
                step: self.sim.steps(),
                time: now,
            });
        }
        let n = ((t_end - now) / target).ceil().max(1.0);
        Ok(((t_end - now) / n, n as u64))
    }

    /// Moves the box `cells` whole cells along periodic axis `axis` (see
    /// [`Simulation::shift_cells`]); the reported positions stay in the lab frame.
    pub fn shift_cells(&mut self, axis: usize, cells: i64) {
        self.sim.shift_cells(axis, cells);
    }

    /// Advances `n` steps, sampling every `every`; stops at a divergence.
    pub fn run(&mut self, n: u64, every: u64, out: &mut Vec<BellSample>) -> Result<(), Diverged> {
        for k in 0..n {
            self.sim.step()?;
            if (k + 1) % every.max(1) == 0 {
                out.push(self.sample());
            }
        }
        Ok(())
    }
}
