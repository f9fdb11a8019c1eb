//! Verification cases: problems with a known answer, each returning measured values beside
//! the expected value or band.
//!
//! `jellybatch verify` runs them at full size; the test suite runs the same functions on
//! smaller grids.

use crate::coupling::{interpolate, spread};
use crate::fiber::{CurveSpec, FiberModel, Vec2};
use crate::fluid::{Advection, FluidParams, FluidSolver};
use crate::grid::Grid;
use crate::guard::Diverged;
use crate::integrator::{Coupling, ImplicitSettings, Observer, Simulation, StepParams};
use crate::observe::{enclosed_area, Recorder};
use serde::Serialize;
use std::f64::consts::PI;
use std::time::Instant;

/// One measured quantity and what it must be.
#[derive(Clone, Debug, Serialize)]
pub struct Check {
    /// What was measured.
    pub name: String,
    /// The measured value.
    pub measured: f64,
    /// Lower end of the accepted band, if any.
    pub min: Option<f64>,
    /// Upper end of the accepted band, if any.
    pub max: Option<f64>,
    /// A reference value (theory), if there is one.
    pub reference: Option<f64>,
    /// Whether `measured` lies in the band.
    pub pass: bool,
}

impl Check {
    /// `measured` must lie in `[min, max]`.
    pub fn within(name: &str, measured: f64, min: f64, max: f64) -> Self {
        Check {
            name: name.into(),
            measured,
            min: Some(min),
            max: Some(max),
            reference: None,
            pass: measured >= min && measured <= max,
        }
    }

    /// `measured` must be at most `max`.
    pub fn at_most(name: &str, measured: f64, max: f64) -> Self {
        Check {
            name: name.into(),
            measured,
            min: None,
            max: Some(max),
            reference: None,
            pass: measured <= max,
        }
    }

    /// `measured` must be at least `min`.
    pub fn at_least(name: &str, measured: f64, min: f64) -> Self {
        Check {
            name: name.into(),
            measured,
            min: Some(min),
            max: None,
            reference: None,
            pass: measured >= min,
        }
    }

    /// Attaches a reference (theoretical) value for the reader.
    pub fn reference(mut self, value: f64) -> Self {
        self.reference = Some(value);
        self
    }

    /// The accepted band as text.
    pub fn band(&self) -> String {
        match (self.min, self.max) {
            (Some(a), Some(b)) => format!("[{a:.4e}, {b:.4e}]"),
            (Some(a), None) => format!(">= {a:.4e}"),
            (None, Some(b)) => format!("<= {b:.4e}"),
            (None, None) => "-".into(),
        }
    }
}

/// The outcome of one verification case.
#[derive(Clone, Debug, Serialize)]
pub struct CaseReport {
    /// Case name.
    pub case: String,
    /// What it checks, in one line.
    pub description: String,
    /// The measurements.
    pub checks: Vec<Check>,
    /// Wall time of the case.
    pub seconds: f64,
    /// Whether every check passed.
    pub pass: bool,
}

/// Names and one-line descriptions of the cases, in the order `verify` runs them.
pub const CASES: &[(&str, &str)] = &[
    (
        "taylor-green-stokes",
        "one Stokes step of a discrete Laplacian eigenmode equals the Crank-Nicolson factor (2D and 3D, non-square)",
    ),
    (
        "taylor-green",
        "Navier-Stokes Taylor-Green vortex, nu = 0.01, T = 1, N = 16..128: second-order velocity error, centred and CUI convection",
    ),
    (
        "abc-flow",
        "3D Navier-Stokes: the Arnold-Beltrami-Childress flow decays as exp(-nu t), N = 16..64: second order, centred and CUI convection",
    ),
    (
        "shear-layer",
        "Minion-Brown thin doubly periodic shear layer (rho = 80, delta = 0.05, Re = 10 000) to t = 1, N = 64, 128: centred convection's grid-scale noise (15-115x CUI's); both schemes make the spurious braid vortex",
    ),
    (
        "mirror",
        "mirror-symmetric boxes: fluid in half and quarter boxes = the full periodic box restricted (random field and force, centred and CUI, 20 steps, 1e-12); folded spreading and interpolation = the full box with images (1e-14); Taylor-Green with mirror axes keeps its order",
    ),
    (
        "ellipse",
        "IBAMR's fibre ellipse (K = 1, mu = 0.01): n = 2 period, decay rate, area conservation",
    ),
    (
        "membrane-pressure",
        "pressurised circular membrane (K = 1, R = 1/4): mean-zero pressure with the Laplace jump K/R",
    ),
    (
        "adjoint",
        "spreading is the adjoint of interpolation in 2D and 3D; a unit force spreads to unit total",
    ),
    (
        "momentum",
        "internal forces only: the total fluid momentum stays zero",
    ),
    (
        "stability",
        "4x the estimated stable dt diverges with a typed reason; the estimate itself does not",
    ),
    (
        "thick-shell",
        "IBFE ex0: pressurised thick ring, u = 0 and p_in - p_out = 0.8 at N = 128; spurious speed falls with N",
    ),
    (
        "shell-relax",
        "IBFE ex1: thick ring stretched by 0.15 relaxes in fluid: enclosed area conserved, period converges (N = 32..128)",
    ),
    (
        "implicit-ellipse",
        "implicit fibre coupling (theta = 0.55): the ellipse (K = 1, mu = 0.01, N = 128) at 1x, 2x and 3x the explicit stable step (3x reaches the advective CFL) keeps period and decay in band, energy never rises",
    ),
    (
        "implicit-order",
        "implicit fibre coupling: observed order in time against a fine-step reference, >= 1.8 (theta = 1/2), >= 0.9 (off-centred theta = 0.55, backward Euler), energy never rises",
    ),
    (
        "fe-forces",
        "IBFE: nodal forces = -dE/dx (FD) for each law in 2D and 3D, rigid motions, analytic stresses, power balance",
    ),
];

/// Runs case `name` at full size.
pub fn run(name: &str) -> Result<CaseReport, String> {
    let start = Instant::now();
    let checks = match name {
        "taylor-green-stokes" => taylor_green_stokes(),
        "taylor-green" => {
            let ns = [16, 32, 64, 128];
            let mut c = taylor_green(&ns).1;
            c.extend(taylor_green_with(&ns, Advection::Cui).1);
            c
        }
        "abc-flow" => {
            let ns = [16, 32, 64];
            let mut c = abc_flow(&ns).1;
            c.extend(abc_flow_with(&ns, Advection::Cui).1);
            c
        }
        "shear-layer" => crate::verify_shear::shear_layer(&[64, 128]),
        "mirror" => crate::verify_mirror::mirror_checks(),
        "ellipse" => ellipse(&EllipseCase::default()).checks,
        "membrane-pressure" => membrane_pressure(64),
        "adjoint" => adjoint(),
        "momentum" => momentum(64, 400),
        "stability" => stability(64, 0.5).checks,
        "fe-forces" => crate::verify_fe::fe_forces(),
        "thick-shell" => crate::verify_fe::thick_shell(&[32, 64, 128], 100),
        "shell-relax" => crate::verify_fe::shell_relax(&[32, 64, 128], 1.5).0,
        "implicit-ellipse" => crate::verify_implicit::implicit_ellipse(128, 1.5, &[1.0, 2.0, 3.0]),
        "implicit-order" => crate::verify_implicit::implicit_order(
            64,
            0.2,
            [&[64, 128, 256], &[64, 128, 256], &[128, 256, 512]],
            2048,
        ),
        _ => {
            return Err(format!(
                "unknown verification case '{name}'; known: {}",
                CASES.iter().map(|c| c.0).collect::<Vec<_>>().join(", ")
            ))
        }
    };
    let description = CASES
        .iter()
        .find(|c| c.0 == name)
        .map(|c| c.1)
        .unwrap_or("");
    Ok(CaseReport {
        case: name.into(),
        description: description.into(),
        pass: checks.iter().all(|c| c.pass),
        checks,
        seconds: start.elapsed().as_secs_f64(),
    })
}

/// A discretely divergence-free Taylor–Green field with wave number one per box length:
/// `u = sin(kx x) cos(ky y) [cos(kz z)] / s_x`, `v = −cos(kx x) sin(ky y) [cos(kz z)] / s_y`,
/// `w = 0`, with `s_a = 2 sin(k_a h_a / 2)/h_a`, so that the discrete divergence vanishes
/// on any aspect ratio. Returns the field and the eigenvalue of the discrete Laplacian.
pub fn taylor_green_field(grid: &Grid) -> (Vec<Vec<f64>>, f64) {
    let l = grid.len();
    let h = grid.h();
    let dim = grid.dim();
    let k: Vec<f64> = (0..3).map(|a| 2.0 * PI / l[a]).collect();
    let s: Vec<f64> = (0..3)
        .map(|a| 2.0 * (0.5 * k[a] * h[a]).sin() / h[a])
        .collect();
    let zf = |x: [f64; 3]| if dim == 3 { (k[2] * x[2]).cos() } else { 1.0 };
    let mut u = vec![
        grid.sample(Some(0), |x| {
            (k[0] * x[0]).sin() * (k[1] * x[1]).cos() * zf(x) / s[0]
        }),
        grid.sample(Some(1), |x| {
            -(k[0] * x[0]).cos() * (k[1] * x[1]).sin() * zf(x) / s[1]
        }),
    ];
    if dim == 3 {
        u.push(grid.zeros());
    }
    let lambda: f64 = (0..dim).map(|a| -s[a] * s[a]).sum();
    (u, lambda)
}

fn taylor_green_stokes() -> Vec<Check> {
    let mut checks = Vec::new();
    for (label, grid) in [
        ("2D 32x16 on 2x1", Grid::new_2d(32, 16, 2.0, 1.0).unwrap()),
        (
            "3D 16x12x8 on 1x1.5x0.5",
            Grid::new_3d([16, 12, 8], [1.0, 1.5, 0.5]).unwrap(),
        ),
    ] {
        let params = FluidParams {
            rho: 1.3,
            mu: 0.07,
            convection: false,
            advection: Advection::Centred,
        };
        let (u0, lambda) = taylor_green_field(&grid);
        let mut fluid = FluidSolver::new(&grid, params.clone());
        fluid.set_velocity(u0.clone());
        let dt = 0.01;
        let steps = 5;
        for _ in 0..steps {
            fluid.step(dt);
        }
        let nu = params.mu / params.rho;
        let g = (1.0 + 0.5 * nu * dt * lambda) / (1.0 - 0.5 * nu * dt * lambda);
        let num: f64 = (0..grid.dim())
            .map(|d| {
                fluid.velocity()[d]
                    .iter()
                    .zip(&u0[d])
                    .map(|(a, b)| a * b)
                    .sum::<f64>()
            })
            .sum();
        let den: f64 = u0.iter().flatten().map(|v| v * v).sum();
        let measured = (num / den).powf(1.0 / steps as f64);
        let resid = (0..grid.dim())
            .flat_map(|d| {
                let gs = g.powi(steps);
                fluid.velocity()[d]
                    .iter()
                    .zip(&u0[d])
                    .map(move |(a, b)| (a - gs * b).abs())
                    .collect::<Vec<_>>()
            })
            .fold(0.0, f64::max);
        checks.push(
            Check::at_most(
                &format!("{label}: |per-step factor - CN factor|"),
                (measured - g).abs(),
                1e-12,
            )
            .reference(g),
        );
        checks.push(Check::at_most(
            &format!("{label}: max |u - g^n u0| (mode shape kept)"),
            resid,
            1e-12,
        ));
    }
    checks
}

/// Max-norm velocity errors of the Taylor–Green vortex at T = 1 on `[0, 2π]²`, ν = 0.01,
/// `Δt = 1/N`, and checks on the observed orders. Returns the errors too.
pub fn taylor_green(ns: &[usize]) -> (Vec<f64>, Vec<Check>) {
    taylor_green_with(ns, Advection::Centred)
}

/// Smallest observed order accepted of each convection scheme on the smooth cases. The
/// centred scheme is second order. CUI's limiter falls back to first-order upwind faces
/// in a band about each velocity extremum, which narrows with `h`: its max-norm error at
/// N = 16…128 is dominated by that band (Taylor–Green orders 1.56, 2.37, 3.40; ABC 2.21,
/// 2.30), so it is held to 1.4 (model notes, "Upwinded convection").
fn min_order(advection: Advection) -> f64 {
    match advection {
        Advection::Centred => 1.9,
        Advection::Cui => 1.4,
    }
}

/// The check-name prefix of a convection scheme (none for the default).
fn scheme_label(advection: Advection) -> &'static str {
    match advection {
        Advection::Centred => "",
        Advection::Cui => "CUI: ",
    }
}

/// [`taylor_green`] with the convection term discretised by `advection`.
pub fn taylor_green_with(ns: &[usize], advection: Advection) -> (Vec<f64>, Vec<Check>) {
    let nu = 0.01;
    let t_end = 1.0;
    let mut errors = Vec::new();
    for &n in ns {
        let l = 2.0 * PI;
        let grid = Grid::new_2d(n, n, l, l).unwrap();
        let mut fluid =
            FluidSolver::new(&grid, FluidParams::new(1.0, nu).with_advection(advection));
        let exact = |t: f64| {
            let a = (-2.0 * nu * t).exp();
            vec![
                grid.sample(Some(0), |x| a * x[0].sin() * x[1].cos()),
                grid.sample(Some(1), |x| -a * x[0].cos() * x[1].sin()),
            ]
        };
        fluid.set_velocity(exact(0.0));
        let steps = n;
        let dt = t_end / steps as f64;
        for _ in 0..steps {
            fluid.step(dt);
        }
        errors.push(max_error(fluid.velocity(), &exact(t_end)));
    }
    let checks = order_checks(ns, &errors, advection);
    (errors, checks)
}

/// Checks on the observed orders of a sequence of errors on grids `ns`.
fn order_checks(ns: &[usize], errors: &[f64], advection: Advection) -> Vec<Check> {
    let (label, min_order) = (scheme_label(advection), min_order(advection));
    let mut checks = Vec::new();
    for (w, e) in ns.iter().zip(errors) {
        checks.push(Check::at_most(
            &format!("{label}N = {w}: max velocity error"),
            *e,
            1.0,
        ));
    }
    for i in 1..ns.len() {
        let order = (errors[i - 1] / errors[i]).ln() / (ns[i] as f64 / ns[i - 1] as f64).ln();
        checks.push(
            Check::at_least(
                &format!("{label}observed order N = {} -> {}", ns[i - 1], ns[i]),
                order,
                min_order,
            )
            .reference(2.0),
        );
    }
    checks
}

fn max_error(a: &[Vec<f64>], b: &[Vec<f64>]) -> f64 {
    a.iter()
        .zip(b)
        .flat_map(|(x, y)| x.iter().zip(y).map(|(p, q)| (p - q).abs()))
        .fold(0.0, f64::max)
}

/// The Arnold–Beltrami–Childress flow `u = (A sin z + C cos y, B sin x + A cos z,
/// C sin y + B cos x)` on `[0, 2π]³` is a Beltrami field (`u × ω = 0`), so the convection
/// term is a pure gradient and `u(t) = e^{−νt} u(0)` solves Navier–Stokes exactly. Each
/// component is independent of its own coordinate, so the field is also discretely
/// divergence-free. ν = 0.05, T = 1, `Δt = 1/N`.
pub fn abc_flow(ns: &[usize]) -> (Vec<f64>, Vec<Check>) {
    abc_flow_with(ns, Advection::Centred)
}

/// [`abc_flow`] with the convection term discretised by `advection`.
pub fn abc_flow_with(ns: &[usize], advection: Advection) -> (Vec<f64>, Vec<Check>) {
    let (a, b, c) = (1.0, 0.7, 0.4);
    let nu = 0.05;
    let t_end = 1.0;
    let mut errors = Vec::new();
    for &n in ns {
        let l = 2.0 * PI;
        let grid = Grid::new_3d([n, n, n], [l, l, l]).unwrap();
        let field = |s: f64| {
            vec![
                grid.sample(Some(0), |x| s * (a * x[2].sin() + c * x[1].cos())),
                grid.sample(Some(1), |x| s * (b * x[0].sin() + a * x[2].cos())),
                grid.sample(Some(2), |x| s * (c * x[1].sin() + b * x[0].cos())),
            ]
        };
        let mut fluid =
            FluidSolver::new(&grid, FluidParams::new(1.0, nu).with_advection(advection));
        fluid.set_velocity(field(1.0));
        for _ in 0..n {
            fluid.step(t_end / n as f64);
        }
        errors.push(max_error(fluid.velocity(), &field((-nu * t_end).exp())));
    }
    let checks = order_checks(ns, &errors, advection);
    (errors, checks)
}

/// IBAMR's fibre ellipse in the unit periodic box: semi-axes `a = 0.35`, `b = 5/28`, the
/// circle of equal area has `R = √(ab) = 1/4`; zero-rest-length springs with force density
/// `K ∂²X/∂s²` in the material coordinate `s = R θ` (so the equilibrium circle has tension K).
pub fn ellipse_markers(n_markers: usize, a: f64, b: f64) -> (Vec<Vec2>, f64) {
    let r = (a * b).sqrt();
    let x = (0..n_markers)
        .map(|q| {
            let th = 2.0 * PI * q as f64 / n_markers as f64;
            [0.5 + a * th.cos(), 0.5 + b * th.sin()]
        })
        .collect();
    (x, 2.0 * PI * r / n_markers as f64)
}

/// Markers for an ellipse at spacing about `h/2` on a grid of `n` cells.
fn markers_for(n: usize, a: f64, b: f64) -> usize {
    // Ramanujan's perimeter.
    let p = PI * (3.0 * (a + b) - ((3.0 * a + b) * (a + 3.0 * b)).sqrt());
    (p / (0.5 / n as f64)).ceil() as usize
}

/// Parameters of the ellipse case.
#[derive(Clone, Debug)]
pub struct EllipseCase {
    /// Grid cells per side of the unit box.
    pub n: usize,
    /// A finer grid for the area-conservation comparison (`None` skips it).
    pub n_fine: Option<usize>,
    /// End time.
    pub t_end: f64,
    /// Fraction of the estimated stable time step used.
    pub safety: f64,
}

impl Default for EllipseCase {
    fn default() -> Self {
        EllipseCase {
            n: 128,
            n_fine: Some(256),
            t_end: 1.5,
            safety: 0.5,
        }
    }
}

/// What the ellipse case measured.
#[derive(Clone, Debug)]
pub struct EllipseResult {
    /// The checks.
    pub checks: Vec<Check>,
    /// Measured period of the n = 2 mode.
    pub period: f64,
    /// Measured amplitude decay rate.
    pub decay: f64,
    /// Relative area change at the end, per grid.
    pub area_change: Vec<f64>,
}

pub(crate) struct EllipseRun {
    pub(crate) times: Vec<f64>,
    pub(crate) elongation: Vec<f64>,
    pub(crate) area_change: f64,
    /// Largest rise of kinetic plus elastic energy from one step to the next, relative
    /// to the initial energy (≤ 0 when the energy never rises).
    pub(crate) max_energy_rise: f64,
    /// The step used and the explicit rule's stable-step estimate.
    pub(crate) dt: f64,
    pub(crate) dt_explicit: f64,
    /// Final marker positions.
    pub(crate) positions: Vec<Vec2>,
    /// Implicit solver work, if any.
    pub(crate) implicit: Option<crate::integrator::ImplicitStats>,
}

fn ellipse_model(x: &[Vec2], k: f64, dq: f64, rest: impl Fn(f64) -> f64, k_b: f64) -> FiberModel {
    let spec = CurveSpec {
        closed: true,
        k_s: k,
        k_b,
        dq,
    };
    FiberModel::from_curve(x, &spec, rest)
}

fn run_ellipse(n: usize, t_end: f64, safety: f64) -> Result<EllipseRun, Diverged> {
    run_ellipse_with(n, t_end, EllipseStep::Fraction(safety), Coupling::Explicit)
}

/// How the ellipse run picks its step.
#[derive(Clone, Copy, Debug)]
pub(crate) enum EllipseStep {
    /// This multiple of the explicit rule's stable-step estimate (rounded to end on `t_end`).
    Fraction(f64),
    /// This many steps to `t_end`.
    Steps(u64),
}

/// IBAMR's ellipse (K = 1, μ = 0.01) on an `n × n` grid to `t_end`.
pub(crate) fn run_ellipse_with(
    n: usize,
    t_end: f64,
    step: EllipseStep,
    coupling: Coupling,
) -> Result<EllipseRun, Diverged> {
    let (a, b) = (0.35, 5.0 / 28.0);
    let grid = Grid::new_2d(n, n, 1.0, 1.0).unwrap();
    let (x0, dq) = ellipse_markers(markers_for(n, a, b), a, b);
    let model = ellipse_model(&x0, 1.0, dq, |_| 0.0, 0.0);
    let fluid = FluidParams::new(1.0, 0.01);
    let area0 = enclosed_area(&x0);
    let mut sim = Simulation::new(&grid, fluid, model, x0, StepParams::new(0.0));
    let dt_explicit = sim.estimate_dt(2.0, 0.5).limit();
    let steps = match step {
        EllipseStep::Fraction(f) => (t_end / (f * dt_explicit)).ceil() as u64,
        EllipseStep::Steps(s) => s,
    };
    sim.set_dt(t_end / steps as f64);
    sim.set_coupling(coupling, ImplicitSettings::default())
        .expect("fibres offer their stiffness");
    let every = (steps / 600).max(1);
    let mut rec = Recorder::new(every).column("elongation", |s: &Simulation<FiberModel, 2>| {
        let (mut lo, mut hi) = ([f64::MAX; 2], [f64::MIN; 2]);
        for p in s.positions() {
            for d in 0..2 {
                lo[d] = lo[d].min(p[d]);
                hi[d] = hi[d].max(p[d]);
            }
        }
        (hi[0] - lo[0]) - (hi[1] - lo[1])
    });
    let mut energy = EnergyWatch::default();
    sim.run(steps, &mut [&mut rec, &mut energy])?;
    Ok(EllipseRun {
        times: rec.series("t").unwrap(),
        elongation: rec.series("elongation").unwrap(),
        area_change: (enclosed_area(sim.positions()) - area0).abs() / area0,
        max_energy_rise: energy.max_rise / energy.first.max(f64::MIN_POSITIVE),
        dt: sim.params().dt,
        dt_explicit,
        positions: sim.positions().to_vec(),
        implicit: sim.implicit_stats(),
    })
}

/// Watches kinetic plus elastic energy every step for its largest rise.
#[derive(Default)]
struct EnergyWatch {
    first: f64,
    last: Option<f64>,
    max_rise: f64,
}

impl Observer<FiberModel, 2> for EnergyWatch {
    fn observe(&mut self, sim: &Simulation<FiberModel, 2>) {
        let e = sim.total_energy();
        match self.last {
            None => {
                self.first = e;
                self.max_rise = f64::NEG_INFINITY;
            }
            Some(l) => self.max_rise = self.max_rise.max(e - l),
        }
        self.last = Some(e);
    }

    fn interval(&self) -> u64 {
        1
    }
}

/// Period of the n = 2 mode (from zero crossings of the elongation) and the decay rate of
/// its amplitude (least squares on the log of the peaks).
pub(crate) fn period_and_decay(times: &[f64], elongation: &[f64]) -> (f64, f64) {
    let (zeros, peaks) = crossings_and_peaks(times, elongation);
    let period = if zeros.len() >= 2 {
        2.0 * (zeros[zeros.len() - 1] - zeros[0]) / (zeros.len() - 1) as f64
    } else {
        f64::NAN
    };
    let decay = if peaks.len() >= 2 {
        let m = peaks.len() as f64;
        let (st, sl) = peaks
            .iter()
            .fold((0.0, 0.0), |(a, b), p| (a + p.0, b + p.1.ln()));
        let (tm, lm) = (st / m, sl / m);
        let num: f64 = peaks.iter().map(|p| (p.0 - tm) * (p.1.ln() - lm)).sum();
        let den: f64 = peaks.iter().map(|p| (p.0 - tm).powi(2)).sum();
        -num / den
    } else {
        f64::NAN
    };
    (period, decay)
}

/// Zero crossings (linearly interpolated) and extrema of a sampled signal.
fn crossings_and_peaks(t: &[f64], y: &[f64]) -> (Vec<f64>, Vec<(f64, f64)>) {
    let mut zeros = Vec::new();
    let mut peaks = vec![(t[0], y[0].abs())];
    for i in 1..y.len() {
        if y[i - 1] == 0.0 || y[i - 1].signum() != y[i].signum() {
            let s = y[i - 1] / (y[i - 1] - y[i]);
            zeros.push(t[i - 1] + s * (t[i] - t[i - 1]));
        }
        if i + 1 < y.len() && y[i].abs() >= y[i - 1].abs() && y[i].abs() > y[i + 1].abs() {
            // Parabolic refinement of |y| around the sample maximum.
            let (a, b, c) = (y[i - 1].abs(), y[i].abs(), y[i + 1].abs());
            let den = a - 2.0 * b + c;
            let off = if den != 0.0 { 0.5 * (a - c) / den } else { 0.0 };
            let dt = t[i + 1] - t[i];
            peaks.push((t[i] + off * dt, b - 0.25 * (a - c) * off));
        }
    }
    (zeros, peaks)
}

/// Runs the ellipse case.
pub fn ellipse(case: &EllipseCase) -> EllipseResult {
    let mut checks = Vec::new();
    let coarse = match run_ellipse(case.n, case.t_end, case.safety) {
        Ok(r) => r,
        Err(e) => {
            checks.push(Check::at_most(
                &format!("N = {}: run diverged: {e}", case.n),
                1.0,
                0.0,
            ));
            return EllipseResult {
                checks,
                period: f64::NAN,
                decay: f64::NAN,
                area_change: vec![],
            };
        }
    };
    let (period, decay) = period_and_decay(&coarse.times, &coarse.elongation);
    checks.push(
        Check::within(&format!("N = {}: n = 2 period", case.n), period, 0.50, 0.54)
            .reference(0.502),
    );
    checks.push(
        Check::within(
            &format!("N = {}: amplitude decay rate [1/s]", case.n),
            decay,
            1.3,
            1.6,
        )
        .reference(1.43),
    );
    checks.push(Check::at_most(
        &format!("N = {}: relative area change at t = {}", case.n, case.t_end),
        coarse.area_change,
        0.005,
    ));
    let mut area_change = vec![coarse.area_change];
    if let Some(nf) = case.n_fine {
        match run_ellipse(nf, case.t_end, case.safety) {
            Ok(fine) => {
                checks.push(Check::at_most(
                    &format!("N = {nf}: area change over the N = {} change", case.n),
                    fine.area_change / coarse.area_change,
                    1.0,
                ));
                area_change.push(fine.area_change);
            }
            Err(e) => checks.push(Check::at_most(
                &format!("N = {nf}: run diverged: {e}"),
                1.0,
                0.0,
            )),
        }
    }
    EllipseResult {
        checks,
        period,
        decay,
        area_change,
    }
}

/// A circle of zero-rest-length springs (K = 1, R = 1/4, `s = Rθ`) in the unit box: the
/// fluid cannot leave the disc, so the membrane stays put with tension K and a pressure
/// jump K/R (Laplace). With zero-mean pressure, `p_in = (1 − πR²) K/R` and
/// `p_out = −πR² K/R` (IBAMR `tests/IB/explicit_ex0`). Averages are taken away from the
/// kernel-smeared interface.
pub fn membrane_pressure(n: usize) -> Vec<Check> {
    let r = 0.25;
    let k = 1.0;
    let grid = Grid::new_2d(n, n, 1.0, 1.0).unwrap();
    let (x0, dq) = ellipse_markers(markers_for(n, r, r), r, r);
    let model = ellipse_model(&x0, k, dq, |_| 0.0, 0.0);
    let fluid = FluidParams::new(1.0, 0.1);
    let mut sim = Simulation::new(&grid, fluid, model, x0, StepParams::new(0.0));
    let dt = 0.5 * sim.estimate_dt(1.0, 0.5).limit();
    sim.set_dt(dt);
    sim.fluid_mut().enable_pressure();
    if let Err(e) = sim.run(100, &mut []) {
        return vec![Check::at_most(&format!("run diverged: {e}"), 1.0, 0.0)];
    }
    let p = sim.fluid().pressure().expect("pressure enabled");
    let (p_in, p_out) = pressure_plateaus(&grid, p, 0.6 * r, 1.6 * r);
    let jump = k / r;
    let area = PI * r * r;
    let mean = p.iter().sum::<f64>() / p.len() as f64;
    let speed = sim.fluid().max_speed()[0].max(sim.fluid().max_speed()[1]);
    vec![
        Check::at_most("|mean pressure|", mean.abs(), 1e-12),
        Check::within(
            "p_in / ((1 - pi R^2) K/R)",
            p_in / ((1.0 - area) * jump),
            0.98,
            1.02,
        )
        .reference(1.0),
        Check::within("p_out / (-pi R^2 K/R)", p_out / (-area * jump), 0.98, 1.02).reference(1.0),
        Check::at_most("spurious max |u| / (K / mu)", speed / (k / 0.1), 1e-3),
    ]
}

/// Mean cell pressure of a 2D unit box closer than `inside` to its centre, and farther
/// than `outside` from it.
pub(crate) fn pressure_plateaus(grid: &Grid, p: &[f64], inside: f64, outside: f64) -> (f64, f64) {
    let [nx, ny, _] = grid.n();
    let (mut sin, mut nin, mut sout, mut nout) = (0.0, 0, 0.0, 0);
    for j in 0..ny {
        for i in 0..nx {
            let x = grid.position(None, i, j, 0);
            let d = ((x[0] - 0.5).powi(2) + (x[1] - 0.5).powi(2)).sqrt();
            let v = p[grid.index(i, j, 0)];
            if d < inside {
                sin += v;
                nin += 1;
            } else if d > outside {
                sout += v;
                nout += 1;
            }
        }
    }
    (sin / nin as f64, sout / nout as f64)
}

/// Reproducible values in [0, 1).
pub(crate) fn lcg(seed: u64) -> impl FnMut() -> f64 {
    let mut s = seed
        .wrapping_mul(6364136223846793005)
        .wrapping_add(1442695040888963407);
    move || {
        s = s
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (s >> 11) as f64 / (1u64 << 53) as f64
    }
}

fn adjoint_case<const D: usize>(grid: &Grid, points: usize, label: &str) -> Vec<Check> {
    let mut r = lcg(points as u64 + D as u64);
    let l = grid.len();
    let x: Vec<[f64; D]> = (0..points)
        .map(|_| std::array::from_fn(|a| r() * l[a]))
        .collect();
    let f: Vec<[f64; D]> = (0..points)
        .map(|_| std::array::from_fn(|_| r() - 0.5))
        .collect();
    let u: Vec<Vec<f64>> = (0..D)
        .map(|_| (0..grid.cells()).map(|_| r() - 0.5).collect())
        .collect();
    let mut sf = grid.zeros_vector();
    spread(grid, &x, &f, &mut sf);
    let mut ru = vec![[0.0; D]; points];
    interpolate(grid, &u, &x, &mut ru);
    let lhs: f64 = (0..D)
        .map(|d| sf[d].iter().zip(&u[d]).map(|(a, b)| a * b).sum::<f64>())
        .sum::<f64>()
        * grid.cell_volume();
    let rhs: f64 = f
        .iter()
        .zip(&ru)
        .map(|(a, b)| (0..D).map(|d| a[d] * b[d]).sum::<f64>())
        .sum();
    // A unit force on a point near the periodic corner, where the stencil wraps.
    let mut unit = grid.zeros_vector();
    let corner: [f64; D] = std::array::from_fn(|a| l[a] * (1.0 - 1e-3));
    let mut one = [0.0; D];
    one[D - 1] = 1.0;
    spread(grid, &[corner], &[one], &mut unit);
    let total = unit[D - 1].iter().sum::<f64>() * grid.cell_volume();
    vec![
        Check::at_most(
            &format!("{label}: |<S F, u> - <F, R u>| / |<F, R u>|"),
            (lhs - rhs).abs() / rhs.abs(),
            1e-12,
        ),
        Check::at_most(
            &format!("{label}: |total of a spread unit force - 1|"),
            (total - 1.0).abs(),
            1e-12,
        ),
    ]
}

fn adjoint() -> Vec<Check> {
    let mut c = adjoint_case::<2>(
        &Grid::new_2d(32, 24, 1.0, 0.8).unwrap(),
        500,
        "2D 32x24, 500 random markers",
    );
    c.extend(adjoint_case::<3>(
        &Grid::new_3d([16, 12, 20], [1.0, 0.9, 1.3]).unwrap(),
        500,
        "3D 16x12x20, 500 random markers",
    ));
    c
}

/// A stretched ellipse of springs (rest length 3/4 of the initial spacing) and beams on an
/// `n²` grid, `steps` steps with convection: internal forces only.
pub fn momentum(n: usize, steps: u64) -> Vec<Check> {
    let grid = Grid::new_2d(n, n, 1.0, 1.0).unwrap();
    let (x0, dq) = ellipse_markers(markers_for(n, 0.3, 0.2), 0.3, 0.2);
    let model = ellipse_model(&x0, 2.0, dq, |l| 0.75 * l, 1e-4);
    let fluid = FluidParams::new(1.0, 0.01);
    let mut sim = Simulation::new(&grid, fluid, model, x0, StepParams::new(0.0));
    let dt = 0.5 * sim.estimate_dt(2.0, 0.5).limit();
    sim.set_dt(dt);
    let mut worst = 0.0f64;
    let mut peak_speed = 0.0f64;
    for _ in 0..steps {
        if let Err(e) = sim.step() {
            return vec![Check::at_most(&format!("run diverged: {e}"), 1.0, 0.0)];
        }
        let p = sim.fluid().momentum();
        worst = worst.max(p[0].abs()).max(p[1].abs());
        peak_speed = peak_speed.max(sim.fluid().max_speed()[0]);
    }
    vec![
        Check::at_least(
            "peak fluid speed (the structure really moves)",
            peak_speed,
            1e-3,
        ),
        Check::at_most("max |total fluid momentum| over the run", worst, 1e-10),
    ]
}

/// What the stability case measured.
pub struct StabilityResult {
    /// The checks.
    pub checks: Vec<Check>,
    /// The estimated stable step.
    pub dt_estimate: f64,
    /// The outcome at 4× the estimate.
    pub diverged: Option<Diverged>,
}

/// A stiff closed fibre (springs and beams preferring an ellipse), started from its rest
/// shape plus a perturbation of 10⁻⁶ h, run at the estimated stable step and at four
/// times it for `t_end` (at least 400 steps). A stable run keeps the perturbation small;
/// an unstable one blows it up until the guard stops it.
pub fn stability(n: usize, t_end: f64) -> StabilityResult {
    let grid = Grid::new_2d(n, n, 1.0, 1.0).unwrap();
    let (rest, dq) = ellipse_markers(markers_for(n, 0.3, 0.2), 0.3, 0.2);
    let mut r = lcg(11);
    let h = grid.h_min();
    let x0: Vec<Vec2> = rest
        .iter()
        .map(|p| [p[0] + 1e-6 * h * (r() - 0.5), p[1] + 1e-6 * h * (r() - 0.5)])
        .collect();
    let model = || ellipse_model(&rest, 50.0, dq, |l| l, 1e-3);
    let fluid = FluidParams::new(1.0, 0.01);
    let new_sim = || {
        Simulation::new(
            &grid,
            fluid.clone(),
            model(),
            x0.clone(),
            StepParams::new(0.0),
        )
    };
    let estimate = new_sim().estimate_dt(0.0, 0.5).limit();
    let run = |dt: f64| {
        let mut sim = new_sim();
        sim.set_dt(dt);
        let steps = ((t_end / dt).ceil() as u64).max(400);
        sim.run(steps, &mut [])
    };
    let at_estimate = run(estimate);
    let at_four = run(4.0 * estimate);
    let mut checks = vec![Check::at_most(
        "diverged at the estimate (1 = yes)",
        f64::from(u8::from(at_estimate.is_err())),
        0.0,
    )
    .reference(estimate)];
    checks.push(Check::at_least(
        "diverged at 4x the estimate (1 = yes)",
        f64::from(u8::from(at_four.is_err())),
        1.0,
    ));
    if let Err(e) = &at_four {
        checks.push(Check::at_most(
            &format!("steps to divergence at 4x ({})", e.reason),
            e.step as f64,
            400.0,
        ));
    }
    StabilityResult {
        checks,
        dt_estimate: estimate,
        diverged: at_four.err(),
    }
}
