//! Verification cases: problems with a known answer, each returning measured values beside
//! the expected value or band.
//!
//! `jellybatch verify` runs them at full size; the test suite runs the same functions on
//! smaller grids.
//!
//! Layout: [`check`] (the result type), [`fluid`] (Taylor–Green, ABC), [`fibre`] (2D IB
//! cases), [`fe`] (IBFE forces and shells), [`implicit`] (implicit fibre coupling),
//! [`mirror`] (mirror-symmetric boxes), [`locking`] (the solid's elements), [`shear`] (the under-resolved shear layer), [`far_field`]
//! (the fringe); this
//! file names the cases and runs one by name. The cases import only [`check`] and each
//! other's building blocks, never this file.

pub mod check;
pub mod far_field;
pub mod fe;
pub mod fibre;
pub mod fluid;
pub mod implicit;
pub mod locking;
pub mod mirror;
pub mod shear;

pub use check::Check;
pub use fibre::{
    ellipse, ellipse_markers, membrane_pressure, momentum, stability, EllipseCase, EllipseResult,
    StabilityResult,
};
pub use fluid::{abc_flow, abc_flow_with, taylor_green, taylor_green_field, taylor_green_with};

use crate::fluid::Advection;
use serde::Serialize;
use std::time::Instant;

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
        "fringe",
        "the fringe (Nordstrom et al. 1999): a parallel flow decays as u0 exp(-lambda(z) t) plane by plane (1e-12), untouched outside the slab (1e-13), energy as predicted; its momentum count is what the box lost (2D, 3D, 3D with a mirror axis)",
    ),
    (
        "frame-shift",
        "a bell run shifted by whole cells part-way (quarter box along z; half box along x, with a fringe) equals the unshifted run: lab positions and cycle figures to 1e-12, the fluid relabelled to 1e-11",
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
        "IBFE ex0: pressurised thick ring, u = 0 and the exact pressure profile (slope in the shell, both jumps, net 0.8) at N = 128, 256; spurious speed falls with N",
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
    (
        "locking",
        "the solid's elements: a 10 x 1 x 1 cantilever (2 elements through the thickness) at nu = 0.3, 0.49 against Timoshenko, Cook's membrane (plane strain, nu = 0.4999) against its converged tip; TET10/TRI6 with mean dilatation within 5 %, TET4/TRI3 on the same nodes below; FD forces (also with the dilatation over patches of cells) and a patch test of the quadratic element",
    ),
];

/// Runs case `name` at full size.
pub fn run(name: &str) -> Result<CaseReport, String> {
    let start = Instant::now();
    let checks = match name {
        "taylor-green-stokes" => fluid::taylor_green_stokes(),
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
        "shear-layer" => shear::shear_layer(&[64, 128]),
        "mirror" => mirror::mirror_checks(),
        "fringe" => far_field::fringe_damping(32),
        "frame-shift" => far_field::shift_invariance(16, 25),
        "ellipse" => ellipse(&EllipseCase::default()).checks,
        "membrane-pressure" => membrane_pressure(64),
        "adjoint" => fibre::adjoint(),
        "momentum" => momentum(64, 400),
        "stability" => stability(64, 0.5).checks,
        "fe-forces" => fe::fe_forces(),
        "locking" => locking::locking([20, 2, 2], 16),
        "thick-shell" => fe::thick_shell(&[32, 64, 128, 256], 100),
        "shell-relax" => fe::shell_relax(&[32, 64, 128], 1.5).0,
        "implicit-ellipse" => implicit::implicit_ellipse(128, 1.5, &[1.0, 2.0, 3.0]),
        "implicit-order" => implicit::implicit_order(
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
