//! Fibre structures in 2D (seed §2.2.2): springs, beams with a preferred shape, target
//! points and prescribed forces on marker subsets.
//!
//! Every stiffness is given as a continuum coefficient, so that a model means the same
//! thing at every resolution; the builder turns it into the per-marker constant with the
//! material spacing `Δq` of the element:
//!
//! | element | continuum energy | per-marker constant |
//! |---|---|---|
//! | spring, rest length `R` | `k_s/2 ∫ (|∂X/∂q| − R/Δq)² dq` | `k = k_s/Δq` on `½ k (|ΔX| − R)²` |
//! | beam | `k_b/2 ∫ |∂²(X − X_b)/∂q²|² dq` | `κ = k_b/Δq³` on `½ κ |Δ²X − C|²` |
//! | target | `k_t/2 ∫ |X − Y|² dq` | `κ = k_t Δq` on `½ κ |X − Y|²` |
//!
//! With `R = Δq` the spring tension is `k_s` × strain (eq. 2.2.10); with `R = 0` the force
//! density is `k_s ∂²X/∂q²`. Beams use the seed's form (eq. 2.2.16): the preferred second
//! difference `C` is a fixed vector in the lab frame, so the beam energy is *not*
//! invariant under rotation of the whole structure. That is the seed's and IBAMR's
//! "non-invariant beam"; it is exact for a bell that translates along its axis and is
//! what ch. 3 uses. Nodal forces are `−∂E/∂X`, so they sum to zero for every internal
//! element.

use crate::coupling::{interpolate, spread};
use crate::fluid::grid::Grid;
use crate::guard::{Divergence, GuardLimits};
use crate::structure::{Immersed, ImplicitForces};

/// A 2D point or vector.
pub type Vec2 = [f64; 2];

/// A spring between markers `a` and `b`.
#[derive(Clone, Debug, PartialEq)]
pub struct Spring {
    /// First marker.
    pub a: u32,
    /// Second marker.
    pub b: u32,
    /// Per-marker stiffness `k = k_s/Δq` (force per length).
    pub stiffness: f64,
    /// Rest length.
    pub rest: f64,
    /// Whether this spring joins neighbours along the structure, so that its length is
    /// the marker spacing the guard watches (muscle springs across a bell are not).
    pub neighbour: bool,
}

/// A beam over markers `a`, `b`, `c` (with `b` in the middle).
#[derive(Clone, Debug, PartialEq)]
pub struct Beam {
    /// Markers `q − 1`, `q`, `q + 1`.
    pub nodes: [u32; 3],
    /// Per-marker stiffness `κ = k_b/Δq³`.
    pub stiffness: f64,
    /// Preferred second difference `C = X_b(q−1) − 2X_b(q) + X_b(q+1)`.
    pub curvature: Vec2,
}

/// A tether pulling marker `node` toward a fixed point.
#[derive(Clone, Debug, PartialEq)]
pub struct Target {
    /// The marker.
    pub node: u32,
    /// Per-marker stiffness `κ = k_t Δq`.
    pub stiffness: f64,
    /// The point it is tied to.
    pub anchor: Vec2,
}

/// Time dependence of a prescribed force.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub enum Waveform {
    /// A constant value.
    Constant(f64),
    /// `amplitude sin(2π frequency t + phase)`.
    Sine {
        /// Peak value.
        amplitude: f64,
        /// Frequency (cycles per unit time).
        frequency: f64,
        /// Phase in radians.
        phase: f64,
    },
}

impl Waveform {
    /// The value at time `t`.
    pub fn at(&self, t: f64) -> f64 {
        match *self {
            Waveform::Constant(v) => v,
            Waveform::Sine {
                amplitude,
                frequency,
                phase,
            } => amplitude * (2.0 * std::f64::consts::PI * frequency * t + phase).sin(),
        }
    }
}

/// A force prescribed from outside the elastic model (e.g. the bell's driving force).
pub trait ExternalForce: Send {
    /// Adds the force at time `t` and configuration `x` to the nodal forces `f`.
    fn add(&self, t: f64, x: &[Vec2], f: &mut [Vec2]);
}

/// Equal and opposite forces on marker pairs along the line joining them: marker `i` is
/// pulled toward `j` (and `j` toward `i`) with magnitude `waveform(t) · weight`. Positive
/// values contract the pair. The net force is zero by construction.
#[derive(Clone, Debug, PartialEq)]
pub struct PairForce {
    /// `(i, j, weight)`: the two markers and a per-pair factor (e.g. `Δq`, to turn a force
    /// density into a nodal force).
    pub pairs: Vec<(u32, u32, f64)>,
    /// Magnitude in time.
    pub waveform: Waveform,
}

impl ExternalForce for PairForce {
    fn add(&self, t: f64, x: &[Vec2], f: &mut [Vec2]) {
        let m = self.waveform.at(t);
        for &(i, j, w) in &self.pairs {
            let (i, j) = (i as usize, j as usize);
            let d = [x[j][0] - x[i][0], x[j][1] - x[i][1]];
            let len = (d[0] * d[0] + d[1] * d[1]).sqrt();
            if len == 0.0 {
                continue;
            }
            let s = m * w / len;
            f[i][0] += s * d[0];
            f[i][1] += s * d[1];
            f[j][0] -= s * d[0];
            f[j][1] -= s * d[1];
        }
    }
}

/// A set of fibres: the elastic elements plus prescribed forces.
pub struct FiberModel {
    nodes: usize,
    springs: Vec<Spring>,
    beams: Vec<Beam>,
    targets: Vec<Target>,
    external: Vec<Box<dyn ExternalForce>>,
    forces: Vec<Vec2>,
}

/// Elastic properties of a curve of markers for [`FiberBuilder::curve`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CurveSpec {
    /// Whether the last marker joins the first.
    pub closed: bool,
    /// Spring stiffness per unit length (force).
    pub k_s: f64,
    /// Beam stiffness (force · length²); 0 for no beams.
    pub k_b: f64,
    /// Material spacing of the markers.
    pub dq: f64,
}

impl CurveSpec {
    /// A closed curve (the last marker joins the first).
    pub fn closed(k_s: f64, k_b: f64, dq: f64) -> Self {
        CurveSpec {
            closed: true,
            k_s,
            k_b,
            dq,
        }
    }

    /// An open curve (two free ends).
    pub fn open(k_s: f64, k_b: f64, dq: f64) -> Self {
        CurveSpec {
            closed: false,
            ..Self::closed(k_s, k_b, dq)
        }
    }
}

/// Collects the elements of a [`FiberModel`].
pub struct FiberBuilder {
    model: FiberModel,
}

impl FiberBuilder {
    /// A spring with continuum stiffness `k_s` (force), rest length `rest`, over a piece of
    /// material of length `dq`.
    pub fn spring(&mut self, a: usize, b: usize, k_s: f64, rest: f64, dq: f64) -> &mut Self {
        self.push_spring(a, b, k_s / dq, rest, true)
    }

    /// A spring that does not join structural neighbours (the spacing guard ignores it),
    /// with a per-marker stiffness given directly.
    pub fn spring_across(&mut self, a: usize, b: usize, k: f64, rest: f64) -> &mut Self {
        self.push_spring(a, b, k, rest, false)
    }

    fn push_spring(&mut self, a: usize, b: usize, k: f64, rest: f64, neighbour: bool) -> &mut Self {
        self.touch(a.max(b));
        self.model.springs.push(Spring {
            a: a as u32,
            b: b as u32,
            stiffness: k,
            rest,
            neighbour,
        });
        self
    }

    /// A beam over `nodes = [q−1, q, q+1]` with continuum stiffness `k_b` (force·length²),
    /// material spacing `dq` and preferred second difference `curvature`.
    pub fn beam(&mut self, nodes: [usize; 3], k_b: f64, dq: f64, curvature: Vec2) -> &mut Self {
        self.touch(*nodes.iter().max().unwrap());
        self.model.beams.push(Beam {
            nodes: nodes.map(|n| n as u32),
            stiffness: k_b / (dq * dq * dq),
            curvature,
        });
        self
    }

    /// A tether of continuum stiffness `k_t` (force per length²) on a node that carries
    /// material length `dq`.
    pub fn target(&mut self, node: usize, k_t: f64, dq: f64, anchor: Vec2) -> &mut Self {
        self.touch(node);
        self.model.targets.push(Target {
            node: node as u32,
            stiffness: k_t * dq,
            anchor,
        });
        self
    }

    /// A prescribed force.
    pub fn external(&mut self, force: Box<dyn ExternalForce>) -> &mut Self {
        self.model.external.push(force);
        self
    }

    /// Springs between consecutive points of a curve (closed: also last to first) with rest
    /// lengths `rest(initial length)`, and, if `k_b > 0`, beams preferring the initial shape.
    /// Node `q` of the curve is marker `offset + q`.
    pub fn curve(
        &mut self,
        points: &[Vec2],
        offset: usize,
        spec: &CurveSpec,
        rest: impl Fn(f64) -> f64,
    ) -> &mut Self {
        let n = points.len();
        let links = if spec.closed { n } else { n - 1 };
        for q in 0..links {
            let r = (q + 1) % n;
            let len = dist(points[q], points[r]);
            self.spring(offset + q, offset + r, spec.k_s, rest(len), spec.dq);
        }
        if spec.k_b > 0.0 {
            let (first, last) = if spec.closed { (0, n) } else { (1, n - 1) };
            for q in first..last {
                let (p, r) = ((q + n - 1) % n, (q + 1) % n);
                let c = second_difference(points[p], points[q], points[r]);
                self.beam([offset + p, offset + q, offset + r], spec.k_b, spec.dq, c);
            }
        }
        self
    }

    fn touch(&mut self, node: usize) {
        self.model.nodes = self.model.nodes.max(node + 1);
    }

    /// The finished model, for a structure of at least `nodes` markers.
    pub fn build(mut self, nodes: usize) -> FiberModel {
        self.model.nodes = self.model.nodes.max(nodes);
        self.model.forces = vec![[0.0; 2]; self.model.nodes];
        self.model
    }
}

fn dist(a: Vec2, b: Vec2) -> f64 {
    ((b[0] - a[0]).powi(2) + (b[1] - a[1]).powi(2)).sqrt()
}

fn second_difference(a: Vec2, b: Vec2, c: Vec2) -> Vec2 {
    [a[0] - 2.0 * b[0] + c[0], a[1] - 2.0 * b[1] + c[1]]
}

impl FiberModel {
    /// An empty builder.
    pub fn builder() -> FiberBuilder {
        FiberBuilder {
            model: FiberModel {
                nodes: 0,
                springs: Vec::new(),
                beams: Vec::new(),
                targets: Vec::new(),
                external: Vec::new(),
                forces: Vec::new(),
            },
        }
    }

    /// A model of one curve of markers (see [`FiberBuilder::curve`]) and nothing else.
    pub fn from_curve(points: &[Vec2], spec: &CurveSpec, rest: impl Fn(f64) -> f64) -> Self {
        let mut b = Self::builder();
        b.curve(points, 0, spec, rest);
        b.build(points.len())
    }

    /// The springs.
    pub fn springs(&self) -> &[Spring] {
        &self.springs
    }

    /// The beams.
    pub fn beams(&self) -> &[Beam] {
        &self.beams
    }

    /// The targets.
    pub fn targets(&self) -> &[Target] {
        &self.targets
    }

    /// Nodal forces of the last [`Immersed::spread_force`] call (elastic plus external).
    pub fn last_forces(&self) -> &[Vec2] {
        &self.forces
    }

    /// Elastic forces only (no external forcing) at configuration `x`, written into `f`.
    pub fn elastic_forces(&self, x: &[Vec2], f: &mut [Vec2]) {
        for v in f.iter_mut() {
            *v = [0.0; 2];
        }
        for s in &self.springs {
            let (a, b) = (s.a as usize, s.b as usize);
            let d = [x[b][0] - x[a][0], x[b][1] - x[a][1]];
            let scale = if s.rest == 0.0 {
                s.stiffness
            } else {
                let len = (d[0] * d[0] + d[1] * d[1]).sqrt();
                s.stiffness * (len - s.rest) / len
            };
            f[a][0] += scale * d[0];
            f[a][1] += scale * d[1];
            f[b][0] -= scale * d[0];
            f[b][1] -= scale * d[1];
        }
        for beam in &self.beams {
            let [p, q, r] = beam.nodes.map(|n| n as usize);
            let c = second_difference(x[p], x[q], x[r]);
            for k in 0..2 {
                let g = beam.stiffness * (c[k] - beam.curvature[k]);
                f[p][k] -= g;
                f[q][k] += 2.0 * g;
                f[r][k] -= g;
            }
        }
        for t in &self.targets {
            let n = t.node as usize;
            f[n][0] += t.stiffness * (t.anchor[0] - x[n][0]);
            f[n][1] += t.stiffness * (t.anchor[1] - x[n][1]);
        }
    }

    /// Elastic plus external forces at configuration `x` and time `t`, into `f`.
    pub fn total_forces(&self, t: f64, x: &[Vec2], f: &mut [Vec2]) {
        self.elastic_forces(x, f);
        for e in &self.external {
            e.add(t, x, f);
        }
    }
}

impl Immersed<2> for FiberModel {
    fn translate(&mut self, delta: [f64; 2]) {
        // The tethers' fixed points belong to the lab: seen from the moved box they move.
        for t in &mut self.targets {
            t.anchor[0] += delta[0];
            t.anchor[1] += delta[1];
        }
    }

    fn node_count(&self) -> usize {
        self.nodes
    }

    fn spread_force(&mut self, grid: &Grid, t: f64, x: &[Vec2], f: &mut [Vec<f64>]) {
        let mut forces = std::mem::take(&mut self.forces);
        self.total_forces(t, x, &mut forces);
        spread(grid, x, &forces, f);
        self.forces = forces;
    }

    fn interpolate_velocity(&mut self, grid: &Grid, u: &[Vec<f64>], x: &[Vec2], out: &mut [Vec2]) {
        interpolate(grid, u, x, out);
    }

    fn energy(&self, x: &[Vec2]) -> f64 {
        let mut e = 0.0;
        for s in &self.springs {
            let len = dist(x[s.a as usize], x[s.b as usize]);
            e += 0.5 * s.stiffness * (len - s.rest).powi(2);
        }
        for b in &self.beams {
            let [p, q, r] = b.nodes.map(|n| n as usize);
            let c = second_difference(x[p], x[q], x[r]);
            e += 0.5
                * b.stiffness
                * ((c[0] - b.curvature[0]).powi(2) + (c[1] - b.curvature[1]).powi(2));
        }
        for t in &self.targets {
            e += 0.5 * t.stiffness * dist(x[t.node as usize], t.anchor).powi(2);
        }
        e
    }

    fn implicit_forces(&mut self) -> Option<&mut dyn ImplicitForces<2>> {
        Some(self)
    }

    fn check(&self, grid: &Grid, x: &[Vec2], limits: &GuardLimits) -> Result<(), Divergence> {
        let h = grid.h_min();
        let mut worst = 0.0f64;
        for s in self.springs.iter().filter(|s| s.neighbour) {
            worst = worst.max(dist(x[s.a as usize], x[s.b as usize]));
        }
        let ratio = worst / h;
        if ratio > limits.marker_spacing {
            return Err(Divergence::MarkerSpacing {
                ratio,
                limit: limits.marker_spacing,
            });
        }
        Ok(())
    }
}

impl ImplicitForces<2> for FiberModel {
    fn elastic_forces(&self, x: &[Vec2], f: &mut [Vec2]) {
        FiberModel::elastic_forces(self, x, f);
    }

    fn add_external_forces(&self, t: f64, x: &[Vec2], f: &mut [Vec2]) {
        for e in &self.external {
            e.add(t, x, f);
        }
    }

    fn visit_stiffness(&self, x: &[Vec2], visit: &mut dyn FnMut(usize, usize, [[f64; 2]; 2])) {
        for s in &self.springs {
            let (a, b) = (s.a as usize, s.b as usize);
            let d = [x[b][0] - x[a][0], x[b][1] - x[a][1]];
            let len = (d[0] * d[0] + d[1] * d[1]).sqrt();
            // ∂²/∂d² of ½k(|d| − R)²: k[(1 − R/|d|) I + (R/|d|) n nᵀ]; it loses
            // positivity under compression, which the Krylov solve does not need.
            let h = if s.rest == 0.0 || len == 0.0 {
                [[s.stiffness, 0.0], [0.0, s.stiffness]]
            } else {
                let r = s.rest / len;
                let n = [d[0] / len, d[1] / len];
                std::array::from_fn(|i| {
                    std::array::from_fn(|j| {
                        s.stiffness * ((1.0 - r) * f64::from(u8::from(i == j)) + r * n[i] * n[j])
                    })
                })
            };
            let neg = h.map(|row| row.map(|v| -v));
            visit(a, a, h);
            visit(b, b, h);
            visit(a, b, neg);
            visit(b, a, neg);
        }
        const C: [f64; 3] = [1.0, -2.0, 1.0];
        for beam in &self.beams {
            for (i, &ni) in beam.nodes.iter().enumerate() {
                for (j, &nj) in beam.nodes.iter().enumerate() {
                    let k = beam.stiffness * C[i] * C[j];
                    visit(ni as usize, nj as usize, [[k, 0.0], [0.0, k]]);
                }
            }
        }
        for t in &self.targets {
            let n = t.node as usize;
            visit(n, n, [[t.stiffness, 0.0], [0.0, t.stiffness]]);
        }
    }

    fn record_forces(&mut self, f: &[Vec2]) {
        self.forces.copy_from_slice(f);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn wobbly_curve(n: usize) -> Vec<Vec2> {
        (0..n)
            .map(|q| {
                let th = 2.0 * std::f64::consts::PI * q as f64 / n as f64;
                let r = 0.25 + 0.03 * (3.0 * th).cos();
                [0.5 + r * th.cos(), 0.5 + 0.8 * r * th.sin()]
            })
            .collect()
    }

    fn model(points: &[Vec2]) -> FiberModel {
        let dq = 0.01;
        let mut b = FiberModel::builder();
        b.curve(points, 0, &CurveSpec::closed(2.0, 0.3, dq), |l| 0.9 * l);
        b.target(3, 50.0, dq, [0.4, 0.45]);
        b.spring_across(0, 10, 5.0, 0.1);
        b.build(points.len())
    }

    /// `x0` moved by `ax sin(kx q)` along x and `ay cos(ky q)` along y at marker `q`.
    fn perturbed(x0: &[Vec2], [ax, kx]: [f64; 2], [ay, ky]: [f64; 2]) -> Vec<Vec2> {
        x0.iter()
            .enumerate()
            .map(|(q, p)| {
                let q = q as f64;
                [p[0] + ax * (kx * q).sin(), p[1] + ay * (ky * q).cos()]
            })
            .collect()
    }

    #[test]
    fn forces_are_minus_the_energy_gradient() {
        let x0 = wobbly_curve(40);
        let m = model(&x0);
        // Perturb away from the rest state so that every term contributes.
        let x = perturbed(&x0, [0.004, 1.0], [0.003, 1.0]);
        let mut f = vec![[0.0; 2]; x.len()];
        m.elastic_forces(&x, &mut f);
        let eps = 1e-6;
        let mut worst = 0.0f64;
        for q in 0..x.len() {
            for k in 0..2 {
                let mut xp = x.clone();
                let mut xm = x.clone();
                xp[q][k] += eps;
                xm[q][k] -= eps;
                let fd = -(m.energy(&xp) - m.energy(&xm)) / (2.0 * eps);
                worst = worst.max((fd - f[q][k]).abs() / (1.0 + f[q][k].abs()));
            }
        }
        assert!(worst < 1e-6, "force vs energy gradient mismatch {worst}");
    }

    #[test]
    fn stiffness_is_the_derivative_of_minus_the_force() {
        let x0 = wobbly_curve(40);
        let m = model(&x0);
        // Off the rest state, with springs both stretched and compressed.
        let x = perturbed(&x0, [0.006, 1.7], [0.004, 0.9]);
        let n = x.len();
        let mut k = vec![0.0; 4 * n * n];
        m.visit_stiffness(&x, &mut |i, j, b| {
            for (r, row) in b.iter().enumerate() {
                for (c, v) in row.iter().enumerate() {
                    k[(2 * i + r) * 2 * n + 2 * j + c] += v;
                }
            }
        });
        let eps = 1e-6;
        let mut fp = vec![[0.0; 2]; n];
        let mut fm = vec![[0.0; 2]; n];
        let mut worst = 0.0f64;
        let scale = k.iter().fold(0.0f64, |a, v| a.max(v.abs()));
        for j in 0..n {
            for c in 0..2 {
                let mut xp = x.clone();
                let mut xm = x.clone();
                xp[j][c] += eps;
                xm[j][c] -= eps;
                m.elastic_forces(&xp, &mut fp);
                m.elastic_forces(&xm, &mut fm);
                for i in 0..n {
                    for r in 0..2 {
                        let fd = -(fp[i][r] - fm[i][r]) / (2.0 * eps);
                        worst = worst.max((fd - k[(2 * i + r) * 2 * n + 2 * j + c]).abs());
                    }
                }
            }
        }
        assert!(
            worst < 1e-6 * scale,
            "stiffness vs force derivative {worst} (scale {scale})"
        );
    }

    #[test]
    fn internal_forces_sum_to_zero_and_pair_forces_too() {
        let x0 = wobbly_curve(30);
        let mut m = model(&x0);
        m.targets.clear();
        m.external.push(Box::new(PairForce {
            pairs: vec![(2, 20, 0.5), (5, 17, 0.5)],
            waveform: Waveform::Sine {
                amplitude: 3.0,
                frequency: 1.3,
                phase: 0.2,
            },
        }));
        let mut f = vec![[0.0; 2]; x0.len()];
        m.total_forces(0.37, &x0, &mut f);
        let sx: f64 = f.iter().map(|v| v[0]).sum();
        let sy: f64 = f.iter().map(|v| v[1]).sum();
        assert!(sx.abs() < 1e-12 && sy.abs() < 1e-12);
        assert!(f[2][0].abs() > 0.1);
    }

    #[test]
    fn rest_shape_has_zero_beam_force() {
        let x0 = wobbly_curve(30);
        let mut b = FiberModel::builder();
        b.curve(&x0, 0, &CurveSpec::closed(1.0, 2.0, 0.01), |l| l);
        let m = b.build(30);
        let mut f = vec![[0.0; 2]; 30];
        m.elastic_forces(&x0, &mut f);
        assert!(f.iter().all(|v| v[0].abs() < 1e-9 && v[1].abs() < 1e-9));
        assert!(m.energy(&x0) < 1e-20);
    }
}
