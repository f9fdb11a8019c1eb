//! The 2D fibre IB method on problems with a known answer: the oscillating ellipse
//! (period, decay, area), the pressurised membrane (Laplace jump), spreading and
//! interpolation adjoint, momentum conservation, and the stable-step estimate.

use super::check::{lcg, pressure_plateaus, Check};
use crate::coupling::{interpolate, spread};
use crate::fluid::grid::Grid;
use crate::fluid::FluidParams;
use crate::guard::Diverged;
use crate::integrator::{Coupling, ImplicitSettings, Observer, Simulation, StepParams};
use crate::observe::{enclosed_area, Recorder};
use crate::structure::fibre::{CurveSpec, FiberModel, Vec2};
use std::f64::consts::PI;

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
    let spec = CurveSpec::closed(k, k_b, dq);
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

/// The band for the measured n = 2 period of the ellipse (linear theory 0.502). IB's
/// smeared interface makes the period first-order long in h: 0.539 at N = 64 and 0.527 at
/// N = 128 (0.5 × the stable step, to t = 1.5), so the band reaches 0.545 and the
/// approach to theory with N is asserted on its own (`solver/tests/verification.rs`).
pub const ELLIPSE_PERIOD_BAND: (f64, f64) = (0.50, 0.545);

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
        Check::within(
            &format!("N = {}: n = 2 period", case.n),
            period,
            ELLIPSE_PERIOD_BAND.0,
            ELLIPSE_PERIOD_BAND.1,
        )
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

pub(super) fn adjoint() -> Vec<Check> {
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
