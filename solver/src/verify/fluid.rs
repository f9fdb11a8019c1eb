//! The fluid solver against exact solutions: Taylor–Green decay (Stokes and Navier–Stokes,
//! observed order) and the 3D ABC flow, for each convection scheme.

use super::check::Check;
use crate::fluid::grid::Grid;
use crate::fluid::{Advection, FluidParams, FluidSolver};
use std::f64::consts::PI;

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

pub(super) fn taylor_green_stokes() -> Vec<Check> {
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
