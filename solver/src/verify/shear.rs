//! The doubly periodic thin shear layer of Minion & Brown (1997, J. Comput. Phys. 138,
//! 734): a test of convection schemes on an under-resolved flow.
//!
//! On `[0, 1]²`, `u = tanh(ρ_s (y − 1/4))` for `y ≤ 1/2` and `tanh(ρ_s (3/4 − y))` above,
//! `v = δ sin(2π (x + 1/4))`, with `ρ_s = 80` (the "thin" layer), `δ = 0.05`,
//! `ν = 10⁻⁴` (Re = 10 000), run to `t = 1`. The perturbation rolls each layer up into one
//! vortex joined to the next by a thinning braid. Minion & Brown found that every method
//! they tried (Godunov projection, ENO, upwind and centred schemes, pseudospectral) makes
//! spurious extra vortices, here at the middle of each braid, once the layer is
//! under-resolved; a centred scheme also fills the flow with grid-scale oscillations.
//!
//! Two measures at `t = 1`:
//! * the fraction of the kinetic energy at wave numbers `|k| > N/4`: grid-scale noise;
//! * the peak `|ω|` near the braid centre over the peak `|ω|` near the main vortex: about
//!   one half for a clean braid, near or above one with a spurious vortex.
//!
//! Measured (`jellybatch verify shear-layer` runs N = 64 and 128; `shear_layer(&[256])`
//! the resolved grid): the centred scheme has 115× (N = 64) and 15× (N = 128) CUI's
//! grid-scale energy, and the same at N = 256; both make the spurious braid vortex at
//! N = 64 and 128 (ratios 1.47, 1.63 centred; 1.09, 0.97 CUI); at N = 256 the centred
//! braid is clean (0.54) and CUI's has a bump (0.69) (model notes, "Upwinded
//! convection").

use super::check::Check;
use crate::fluid::fft::PeriodicFft;
use crate::fluid::grid::Grid;
use crate::fluid::{Advection, FluidParams, FluidSolver};
use crate::observe::vorticity::vorticity_2d;
use std::f64::consts::PI;
use std::time::Instant;

/// Layer thickness parameter `ρ_s` (thin layer).
pub const RHO_S: f64 = 80.0;
/// Amplitude `δ` of the perturbation.
pub const DELTA: f64 = 0.05;
/// Kinematic viscosity (ρ = 1).
pub const NU: f64 = 1e-4;
/// End time.
pub const T_END: f64 = 1.0;
/// Advective CFL number of the fixed step `Δt = CFL h / max|u₀|` (`max|u₀|` = 1).
pub const CFL: f64 = 0.25;

/// What one shear-layer run measured at `t = 1`.
#[derive(Clone, Debug)]
pub struct ShearLayerRun {
    /// Grid cells per side.
    pub n: usize,
    /// Convection scheme.
    pub advection: Advection,
    /// Fraction of the kinetic energy in wave numbers `|k| > N/4`.
    pub high_k_energy: f64,
    /// Largest `|ω|` within 0.15 of a braid centre over the largest `|ω|` within 0.15 of
    /// a main vortex (the two of each are images of each other under the flow's point
    /// symmetry).
    pub braid_ratio: f64,
    /// Largest `|ω|`.
    pub max_vorticity: f64,
    /// Kinetic energy relative to the start.
    pub energy_ratio: f64,
    /// Whether the run stayed finite.
    pub finite: bool,
    /// Wall time.
    pub seconds: f64,
}

/// Where the lower layer's main vortex and braid centre are at `t = 1` (the upper
/// layer's are these shifted by (1/2, 1/2)).
pub const CORE: [f64; 2] = [0.25, 0.25];
/// See [`CORE`].
pub const BRAID: [f64; 2] = [0.75, 0.25];

/// The initial velocity on `grid` (discretely divergence-free: `u` depends on `y` only,
/// `v` on `x` only).
pub fn initial_velocity(grid: &Grid) -> Vec<Vec<f64>> {
    vec![
        grid.sample(Some(0), |x| {
            if x[1] <= 0.5 {
                (RHO_S * (x[1] - 0.25)).tanh()
            } else {
                (RHO_S * (0.75 - x[1])).tanh()
            }
        }),
        grid.sample(Some(1), |x| DELTA * (2.0 * PI * (x[0] + 0.25)).sin()),
    ]
}

/// Runs the layer on an `n²` grid to `t = 1` with `advection`.
pub fn shear_layer_run(n: usize, advection: Advection) -> ShearLayerRun {
    let start = Instant::now();
    let grid = Grid::new_2d(n, n, 1.0, 1.0).unwrap();
    let mut fluid = FluidSolver::new(&grid, FluidParams::new(1.0, NU).with_advection(advection));
    fluid.set_velocity(initial_velocity(&grid));
    let e0 = fluid.kinetic_energy();
    let steps = (T_END / (CFL / n as f64)).ceil() as usize;
    let dt = T_END / steps as f64;
    for _ in 0..steps {
        fluid.step(dt);
        if !fluid.is_finite() {
            break;
        }
    }
    let u = fluid.velocity();
    let w = vorticity_2d(&grid, u);
    let peak = |c: [f64; 2]| {
        peak_near(n, &w, c, 0.15).max(peak_near(n, &w, [c[0] + 0.5, c[1] + 0.5], 0.15))
    };
    ShearLayerRun {
        n,
        advection,
        braid_ratio: peak(BRAID) / peak(CORE),
        high_k_energy: high_k_energy(&grid, u, n as f64 / 4.0),
        max_vorticity: w.iter().fold(0.0, |a: f64, b| a.max(b.abs())),
        energy_ratio: fluid.kinetic_energy() / e0,
        finite: fluid.is_finite(),
        seconds: start.elapsed().as_secs_f64(),
    }
}

/// Largest `|w|` of the corner lattice `(i/n, j/n)` of the unit box within `r` of `c`
/// (periodic).
pub fn peak_near(n: usize, w: &[f64], c: [f64; 2], r: f64) -> f64 {
    let mut best = 0.0f64;
    for j in 0..n {
        for i in 0..n {
            let d = |x: f64, c: f64| (x - c + 0.5).rem_euclid(1.0) - 0.5;
            let (dx, dy) = (d(i as f64 / n as f64, c[0]), d(j as f64 / n as f64, c[1]));
            if dx * dx + dy * dy <= r * r {
                best = best.max(w[i + n * j].abs());
            }
        }
    }
    best
}

/// Fraction of the kinetic energy of the MAC velocity `u` in wave numbers `|k| > k_cut`.
pub fn high_k_energy(grid: &Grid, u: &[Vec<f64>], k_cut: f64) -> f64 {
    let mut fft = PeriodicFft::new(grid);
    let nxh = fft.nxh();
    let [nx, ny, _] = grid.n();
    let (mut total, mut high) = (0.0, 0.0);
    for c in u {
        let mut real = c.clone();
        let mut spec = fft.zeros_spectrum();
        fft.forward(&mut real, &mut spec);
        for j in 0..ny {
            for i in 0..nxh {
                // The half spectrum holds each x wave number other than 0 and N/2 once for
                // itself and once for its conjugate.
                let weight = if i == 0 || 2 * i == nx { 1.0 } else { 2.0 };
                let e = weight * spec[i + nxh * j].norm_sqr();
                let k = fft.wavenumber(i, j, 0);
                total += e;
                if ((k[0] * k[0] + k[1] * k[1]) as f64).sqrt() > k_cut {
                    high += e;
                }
            }
        }
    }
    high / total
}

/// Accepted bands per grid: (centred high-k fraction at least, CUI high-k fraction at
/// most, centred braid ratio, CUI braid ratio). Measured values in the model notes.
fn bands(n: usize) -> Option<(f64, f64, [f64; 2], [f64; 2])> {
    match n {
        64 => Some((1e-3, 1e-4, [1.2, 2.0], [0.8, 1.3])),
        128 => Some((2e-5, 1.5e-5, [1.3, 2.0], [0.8, 1.2])),
        256 => Some((0.0, f64::INFINITY, [0.0, 0.65], [0.55, 0.85])),
        _ => None,
    }
}

/// The case at each grid of `ns`, both schemes.
pub fn shear_layer(ns: &[usize]) -> Vec<Check> {
    let mut checks = Vec::new();
    for &n in ns {
        let c = shear_layer_run(n, Advection::Centred);
        let u = shear_layer_run(n, Advection::Cui);
        let (hk_c, hk_u, br_c, br_u) =
            bands(n).unwrap_or((0.0, f64::INFINITY, [0.0, 10.0], [0.0, 10.0]));
        for r in [&c, &u] {
            checks.push(Check::at_least(
                &format!(
                    "N = {n}, {}: finite at t = 1 (1 = yes; {:.2} s)",
                    name(r.advection),
                    r.seconds
                ),
                f64::from(u8::from(r.finite)),
                1.0,
            ));
        }
        checks.push(Check::at_least(
            &format!("N = {n}, centred: energy fraction at |k| > N/4"),
            c.high_k_energy,
            hk_c,
        ));
        checks.push(Check::at_most(
            &format!("N = {n}, CUI: energy fraction at |k| > N/4"),
            u.high_k_energy,
            hk_u,
        ));
        if n <= 128 {
            checks.push(Check::at_least(
                &format!("N = {n}: grid-scale energy centred / CUI"),
                c.high_k_energy / u.high_k_energy,
                5.0,
            ));
        }
        checks.push(
            Check::within(
                &format!("N = {n}, centred: braid-centre / core peak |w| (~1+: spurious vortex)"),
                c.braid_ratio,
                br_c[0],
                br_c[1],
            )
            .reference(0.5),
        );
        checks.push(
            Check::within(
                &format!("N = {n}, CUI: braid-centre / core peak |w| (~1+: spurious vortex)"),
                u.braid_ratio,
                br_u[0],
                br_u[1],
            )
            .reference(0.5),
        );
    }
    checks
}

fn name(a: Advection) -> &'static str {
    match a {
        Advection::Centred => "centred",
        Advection::Cui => "CUI",
    }
}
