//! The far field: the fringe that brings the fluid back to rest ([`crate::fluid::fringe`]).

use super::check::Check;
use crate::fluid::fringe::Fringe;
use crate::fluid::grid::Grid;
use crate::fluid::{FluidParams, FluidSolver};

/// A parallel flow `u_a(z)` (component `a`, varying along the last axis only) under the
/// fringe, inviscid, with convection on: it stays parallel, the convection term and the
/// pressure are zero, so every plane decays by itself as `u₀ e^{−λ(z) t}`, and the planes
/// outside the slab keep their values. Checks that, the energy left against its
/// prediction, and that the fringe's momentum count is the momentum the box lost (a
/// uniform flow along the last axis, whose forcing is not divergence-free: the projection
/// moves it, the box's total momentum keeps the count).
fn parallel_flow(grid: &Grid, a: usize, label: &str) -> Vec<Check> {
    let last = grid.dim() - 1;
    let lz = grid.len()[last];
    let fringe = Fringe {
        start: 0.7 * lz,
        thickness: 0.25 * lz,
        strength: 8.0,
        ramp: None,
    };
    let (dt, steps) = (0.01, 60);
    let t = dt * steps as f64;
    let profile = |x: [f64; 3]| {
        let z = x[last] / lz * std::f64::consts::TAU;
        z.sin() + 0.3 * (2.0 * z).cos() + 0.1
    };
    let mut fluid = FluidSolver::new(grid, FluidParams::new(1.0, 0.0));
    let mut u = grid.zeros_vector();
    u[a] = grid.sample(Some(a), profile);
    fluid.set_velocity(u.clone());
    fluid.set_fringe(Some(fringe.clone()));
    for _ in 0..steps {
        fluid.step(dt);
    }
    let n = grid.n()[last];
    let plane = grid.cells() / n;
    let (mut decay_err, mut outside_err, mut outside_planes) = (0.0f64, 0.0f64, 0);
    let (mut e0, mut e_pred) = (0.0, 0.0);
    for k in 0..n {
        let z = if a == last { k as f64 } else { k as f64 + 0.5 } * grid.h()[last];
        let lambda = fringe.rate(z, lz);
        let factor = (-lambda * t).exp();
        let range = k * plane..(k + 1) * plane;
        for (&start, &now) in u[a][range.clone()].iter().zip(&fluid.velocity()[a][range]) {
            decay_err = decay_err.max((now - start * factor).abs());
            if lambda == 0.0 {
                outside_err = outside_err.max((now - start).abs());
            }
            e0 += start * start;
            e_pred += (start * factor).powi(2);
        }
        outside_planes += usize::from(lambda == 0.0);
    }
    let e_now: f64 = fluid.velocity()[a].iter().map(|v| v * v).sum();
    let others: f64 = (0..grid.dim())
        .filter(|&d| d != a)
        .flat_map(|d| fluid.velocity()[d].iter())
        .fold(0.0f64, |m, v| m.max(v.abs()));

    // A uniform flow along the last axis, for the momentum count.
    let mut fluid = FluidSolver::new(grid, FluidParams::new(1.0, 0.01));
    let mut u = grid.zeros_vector();
    u[last].iter_mut().for_each(|v| *v = 1.0);
    fluid.set_velocity(u);
    fluid.set_fringe(Some(fringe));
    let before = fluid.momentum()[last];
    let mut removed = 0.0;
    for _ in 0..steps {
        fluid.step(dt);
        removed += fluid.fringe_last_step().map_or(f64::NAN, |t| t.momentum);
    }
    let lost = before - fluid.momentum()[last];
    vec![
        Check::at_most(
            &format!("{label}: |u - u0 exp(-lambda(z) t)|, every plane"),
            decay_err,
            1e-12,
        ),
        Check::at_most(
            &format!("{label}: |u - u0| outside the slab ({outside_planes} of {n} planes)"),
            outside_err,
            1e-13,
        ),
        Check::at_most(
            &format!("{label}: the flow stays parallel (largest other component)"),
            others,
            1e-13,
        ),
        Check::within(
            &format!(
                "{label}: energy left / predicted (predicted {:.6} of the start)",
                e_pred / e0
            ),
            e_now / e_pred,
            1.0 - 1e-12,
            1.0 + 1e-12,
        ),
        Check::within(
            &format!("{label}: the box's lost momentum / the fringe's count"),
            lost / removed,
            1.0 - 1e-10,
            1.0 + 1e-10,
        ),
        Check::at_least(
            &format!("{label}: momentum the fringe took"),
            removed,
            0.05 * before,
        ),
    ]
}

/// The fringe cases at `n` cells across (a 2D box, a periodic 3D box, and a 3D box with
/// a mirror axis).
pub fn fringe_damping(n: usize) -> Vec<Check> {
    let mut checks = Vec::new();
    let g2 = Grid::new_2d(n, 2 * n, 1.0, 2.0).expect("grid");
    checks.extend(parallel_flow(&g2, 0, "2D, u_x(y)"));
    let g3 = Grid::new_3d([n / 2, n / 2, n], [0.5, 0.5, 1.0]).expect("grid");
    checks.extend(parallel_flow(&g3, 0, "3D, u_x(z)"));
    let mirrored = g3.clone().with_mirrors([true, false, false]).expect("grid");
    checks.extend(parallel_flow(&mirrored, 1, "3D mirror x, u_y(z)"));
    checks
}

/// The largest difference between two velocity fields after relabelling `b` by `cells`
/// whole cells along `axis` (what [`FluidSolver::shift_cells`] does), over the largest
/// value.
fn shifted_difference(grid: &Grid, a: &[Vec<f64>], b: &[Vec<f64>], axis: usize, cells: i64) -> f64 {
    let n = grid.n();
    let (mut diff, mut scale) = (0.0f64, 0.0f64);
    for d in 0..grid.dim() {
        for k in 0..n[2] {
            for j in 0..n[1] {
                for i in 0..n[0] {
                    let mut src = [i, j, k];
                    src[axis] = (src[axis] as i64 + cells).rem_euclid(n[axis] as i64) as usize;
                    let va = a[d][grid.index(i, j, k)];
                    let vb = b[d][grid.index(src[0], src[1], src[2])];
                    diff = diff.max((va - vb).abs());
                    scale = scale.max(vb.abs());
                }
            }
        }
    }
    diff / scale.max(f64::MIN_POSITIVE)
}

/// Shift invariance of the bell: a run shifted by whole cells part-way equals the
/// unshifted run, its fluid relabelled and its positions reported in the lab frame, to
/// round-off. In the quarter box along the swimming axis z and in the half box (the
/// turning bell's) along x, there with a fringe on; `cells` across the bell, `steps` each side
/// of the shift.
pub fn shift_invariance(cells: usize, steps: u64) -> Vec<Check> {
    use crate::scenes::oblate_bell::mesh::BellShape;
    use crate::scenes::oblate_bell::{OblateBell, OblateBellRun, Symmetry};
    let mut checks = Vec::new();
    for (symmetry, axis, shift, wave) in [
        (Symmetry::Quarter, 2, 5i64, 0.0),
        (Symmetry::Half, 0, -3, 1.0),
    ] {
        let p = OblateBell {
            cells_per_length: cells,
            domain: [2.0, 2.0, 3.0],
            center: [1.0, 1.0, 1.0],
            shape: BellShape {
                mirrored: true,
                ..Default::default()
            },
            dt: 0.004,
            wave_travel: wave,
            symmetry,
            fringe: (axis != 2).then_some(Fringe {
                start: 2.4,
                thickness: 0.6,
                strength: 10.0,
                ramp: None,
            }),
            ..Default::default()
        };
        let label = format!("{symmetry:?} box, {shift} cells along axis {axis}");
        let run = || OblateBellRun::new(&p).expect("bell");
        let (mut a, mut b) = (run(), run());
        let mut sink = Vec::new();
        a.run(steps, steps, &mut sink).expect("steps");
        a.shift_cells(axis, shift);
        a.run(steps, steps, &mut sink).expect("steps");
        b.run(2 * steps, 2 * steps, &mut sink).expect("steps");
        let (xa, xb) = (a.whole_positions(), b.whole_positions());
        let moved = xb
            .iter()
            .zip(&b.nodes.reference)
            .fold(0.0f64, |m, (x, r)| m.max((x[2] - r[2] - p.center[2]).abs()));
        let pos = xa.iter().zip(xb.iter()).fold(0.0f64, |m, (u, v)| {
            (0..3).fold(m, |m, i| m.max((u[i] - v[i]).abs()))
        });
        drop((xa, xb));
        let grid = a.sim.grid().clone();
        let fluid = shifted_difference(
            &grid,
            a.sim.fluid().velocity(),
            b.sim.fluid().velocity(),
            axis,
            shift,
        );
        let (sa, sb) = (a.sample(), b.sample());
        checks.push(Check::at_most(
            &format!("{label}: lab positions, shifted - unshifted (the bell moved {moved:.2e})"),
            pos,
            1e-12,
        ));
        checks.push(Check::at_most(
            &format!("{label}: fluid velocity, shifted - relabelled unshifted, / max"),
            fluid,
            1e-11,
        ));
        checks.push(Check::at_most(
            &format!("{label}: apex height, margin radius and offset angle"),
            (sa.apex_z - sb.apex_z)
                .abs()
                .max((sa.margin_radius - sb.margin_radius).abs())
                .max((sa.offset_deg - sb.offset_deg).abs() * 1e-2),
            1e-12,
        ));
        checks.push(Check::within(
            &format!("{label}: the box's shift"),
            a.sim.shift()[axis] as f64,
            shift as f64,
            shift as f64,
        ));
    }
    checks
}
