//! Boxes with mirror axes checked against the periodic boxes they stand for.
//!
//! A box of `n` cells along a mirror axis is one half of a periodic box of `2n` cells
//! whose fields are symmetric about the planes at `0` and `n`. A field on the small box
//! is extended to the large one by reflection ([`extend`]: the normal component odd,
//! everything else even) and a field of the large box is restricted to its first `n`
//! cells ([`restrict`]). What the small box computes must be the restriction of what the
//! large box computes from the extension, to round-off.

use super::check::Check;
use crate::coupling::{interpolate, spread};
use crate::fluid::grid::{image, Grid};
use crate::fluid::{Advection, FluidParams, FluidSolver};
use std::f64::consts::PI;

/// The periodic box a box with mirror axes stands for: twice the cells and the length
/// along every mirror axis.
pub fn full_box(grid: &Grid) -> Grid {
    let dim = grid.dim();
    let m = grid.mirror();
    let n: Vec<usize> = (0..dim)
        .map(|a| grid.n()[a] * if m[a] { 2 } else { 1 })
        .collect();
    let l: Vec<f64> = (0..dim)
        .map(|a| grid.len()[a] * if m[a] { 2.0 } else { 1.0 })
        .collect();
    Grid::new(&n, &l).expect("doubling keeps a valid grid")
}

/// Component `comp` (`None`: a cell field) of a field on `grid` extended by reflection to
/// [`full_box`]`(grid)`.
pub fn extend(grid: &Grid, comp: Option<usize>, field: &[f64]) -> Vec<f64> {
    let full = full_box(grid);
    let n = grid.n();
    let m = grid.mirror();
    let nf = full.n();
    let mut out = full.zeros();
    for k in 0..nf[2] {
        for j in 0..nf[1] {
            for i in 0..nf[0] {
                let mut idx = [i, j, k];
                let mut sign = 1.0;
                for a in 0..grid.dim() {
                    if m[a] {
                        let (ia, s) = image(idx[a] as i64, n[a], true, comp == Some(a));
                        idx[a] = ia;
                        sign *= s;
                    }
                }
                out[full.index(i, j, k)] = sign * field[grid.index(idx[0], idx[1], idx[2])];
            }
        }
    }
    out
}

/// A field on [`full_box`]`(grid)` restricted to the cells of `grid`.
pub fn restrict(grid: &Grid, full_field: &[f64]) -> Vec<f64> {
    let full = full_box(grid);
    let n = grid.n();
    let mut out = Vec::with_capacity(grid.cells());
    for k in 0..n[2] {
        for j in 0..n[1] {
            for i in 0..n[0] {
                out.push(full_field[full.index(i, j, k)]);
            }
        }
    }
    out
}

/// Reproducible values in [−½, ½).
fn lcg(seed: u64) -> impl FnMut() -> f64 {
    let mut r = super::check::lcg(seed);
    move || r() - 0.5
}

fn max_abs(v: impl Iterator<Item = f64>) -> f64 {
    v.fold(0.0, |a: f64, b| a.max(b.abs()))
}

/// Largest relative difference, over velocity and pressure, between `steps` steps of
/// Navier–Stokes on `grid` (which has mirror axes) and on its [`full_box`], from the
/// same random symmetric velocity (projected) under the same random symmetric body force.
pub fn fluid_against_full_box(grid: &Grid, advection: Advection, steps: usize) -> f64 {
    let dim = grid.dim();
    let full = full_box(grid);
    let mut r = lcg(17 + dim as u64);
    let random = |r: &mut dyn FnMut() -> f64| -> Vec<Vec<f64>> {
        (0..dim)
            .map(|_| (0..grid.cells()).map(|_| r()).collect())
            .collect()
    };
    let u0 = random(&mut r);
    let force = random(&mut r);
    let params = FluidParams::new(1.0, 0.02).with_advection(advection);
    let mut big = FluidSolver::new(&full, params.clone());
    let mut small = FluidSolver::new(grid, params);
    let mut u_full: Vec<Vec<f64>> = (0..dim).map(|d| extend(grid, Some(d), &u0[d])).collect();
    big.project(&mut u_full);
    let u_small: Vec<Vec<f64>> = u_full.iter().map(|c| restrict(grid, c)).collect();
    big.set_velocity(u_full);
    small.set_velocity(u_small);
    big.enable_pressure();
    small.enable_pressure();
    let f_full: Vec<Vec<f64>> = (0..dim).map(|d| extend(grid, Some(d), &force[d])).collect();
    let speed = max_abs(small.velocity().iter().flatten().copied());
    let dt = 0.25 * grid.h_min() / speed;
    for _ in 0..steps {
        for d in 0..dim {
            big.force_mut()[d].copy_from_slice(&f_full[d]);
            small.force_mut()[d].copy_from_slice(&force[d]);
        }
        big.step(dt);
        small.step(dt);
    }
    let mut worst = 0.0f64;
    for d in 0..dim {
        let want = restrict(grid, &big.velocity()[d]);
        let scale = max_abs(want.iter().copied());
        let diff = max_abs(want.iter().zip(&small.velocity()[d]).map(|(a, b)| a - b));
        worst = worst.max(diff / scale);
    }
    let want = restrict(grid, big.pressure().expect("enabled"));
    let got = small.pressure().expect("enabled");
    let scale = max_abs(want.iter().copied());
    worst.max(max_abs(want.iter().zip(got).map(|(a, b)| a - b)) / scale)
}

/// Relative difference between spreading random forces at random points of `grid` and
/// spreading them with all their mirror images on the [`full_box`], restricted; and the
/// same for interpolating an extended random field.
pub fn coupling_against_full_box<const D: usize>(grid: &Grid, points: usize) -> (f64, f64) {
    let full = full_box(grid);
    let m = grid.mirror();
    let l = grid.len();
    let mut r = lcg(5 + D as u64);
    let x: Vec<[f64; D]> = (0..points)
        .map(|_| std::array::from_fn(|a| (r() + 0.5) * l[a]))
        .collect();
    let f: Vec<[f64; D]> = (0..points).map(|_| std::array::from_fn(|_| r())).collect();
    // Every point's images: reflections about 0 along each subset of the mirror axes.
    let mut xi = Vec::new();
    let mut fi = Vec::new();
    let mirrors: Vec<usize> = (0..D).filter(|&a| m[a]).collect();
    for mask in 0..(1usize << mirrors.len()) {
        for (p, q) in x.iter().zip(&f) {
            let (mut p, mut q) = (*p, *q);
            for (bit, &a) in mirrors.iter().enumerate() {
                if mask >> bit & 1 == 1 {
                    p[a] = -p[a];
                    q[a] = -q[a];
                }
            }
            xi.push(p);
            fi.push(q);
        }
    }
    let mut s_small = grid.zeros_vector();
    spread(grid, &x, &f, &mut s_small);
    let mut s_full = full.zeros_vector();
    spread(&full, &xi, &fi, &mut s_full);
    let mut spread_diff = 0.0f64;
    for d in 0..D {
        let want = restrict(grid, &s_full[d]);
        let scale = max_abs(want.iter().copied());
        let diff = max_abs(want.iter().zip(&s_small[d]).map(|(a, b)| a - b));
        spread_diff = spread_diff.max(diff / scale);
    }
    let u: Vec<Vec<f64>> = (0..D)
        .map(|_| (0..grid.cells()).map(|_| r()).collect())
        .collect();
    let u_full: Vec<Vec<f64>> = (0..D).map(|d| extend(grid, Some(d), &u[d])).collect();
    let mut v_small = vec![[0.0; D]; points];
    let mut v_full = vec![[0.0; D]; points];
    // The restriction of the extension is the field with its normal component zero on
    // the planes, which are no degree of freedom.
    let u_small: Vec<Vec<f64>> = u_full.iter().map(|c| restrict(grid, c)).collect();
    interpolate(grid, &u_small, &x, &mut v_small);
    interpolate(&full, &u_full, &x, &mut v_full);
    let scale = max_abs(v_full.iter().flatten().copied());
    let interp_diff = max_abs(
        v_full
            .iter()
            .flatten()
            .zip(v_small.iter().flatten())
            .map(|(a, b)| a - b),
    ) / scale;
    (spread_diff, interp_diff)
}

/// The Taylor–Green vortex in the plane of axes `a` (mirror) and `b` (periodic), uniform
/// along the third: `u_a = sin x_a cos x_b`, `u_b = −cos x_a sin x_b`, decaying as
/// `e^{−2νt}`, an exact solution of Navier–Stokes that is symmetric about `x_a = 0, π`.
/// Max velocity error at `t = 1` on boxes of `N/2` cells over `[0, π]` along the mirror
/// axes and `N` over `[0, 2π)` along the others, `Δt = 1/N`.
pub fn taylor_green_mirror(dim: usize, ns: &[usize], advection: Advection) -> Vec<f64> {
    let nu = 0.01;
    let (a, b) = (0, dim - 1);
    let mut errors = Vec::new();
    for &n in ns {
        let mirrors = if dim == 3 {
            [true, true, false]
        } else {
            [true, false, false]
        };
        let cells: Vec<usize> = (0..dim)
            .map(|x| if mirrors[x] { n / 2 } else { n })
            .collect();
        let len: Vec<f64> = (0..dim)
            .map(|x| if mirrors[x] { PI } else { 2.0 * PI })
            .collect();
        let grid = Grid::new(&cells, &len)
            .unwrap()
            .with_mirrors(mirrors)
            .unwrap();
        let exact = |t: f64| -> Vec<Vec<f64>> {
            let s = (-2.0 * nu * t).exp();
            (0..dim)
                .map(|d| {
                    grid.sample(Some(d), |x| {
                        if d == a {
                            s * x[a].sin() * x[b].cos()
                        } else if d == b {
                            -s * x[a].cos() * x[b].sin()
                        } else {
                            0.0
                        }
                    })
                })
                .collect()
        };
        let mut fluid =
            FluidSolver::new(&grid, FluidParams::new(1.0, nu).with_advection(advection));
        fluid.set_velocity(exact(0.0));
        for _ in 0..n {
            fluid.step(1.0 / n as f64);
        }
        let want = exact(1.0);
        errors.push(max_abs(
            want.iter()
                .flatten()
                .zip(fluid.velocity().iter().flatten())
                .map(|(p, q)| p - q),
        ));
    }
    errors
}

/// What [`ring_against_full_box`] monitors: the largest relative difference over the run
/// between the half box (reflected to the whole ring) and the whole box.
#[derive(Clone, Copy, Debug)]
pub struct RingAgreement {
    /// Node positions, relative to the ring's radius.
    pub positions: f64,
    /// The ring's top (largest y), relative.
    pub top: f64,
    /// The area the inner surface encloses, relative.
    pub enclosed_area: f64,
    /// The solid's area (twice the half's), relative.
    pub solid_area: f64,
    /// How far the whole ring's nodes moved over the run, at most, in units of γ: the
    /// comparison is of a moving ring, not of two resting states.
    pub motion: f64,
}

impl RingAgreement {
    /// The largest of the four.
    pub fn worst(&self) -> f64 {
        self.positions
            .max(self.top)
            .max(self.enclosed_area)
            .max(self.solid_area)
    }
}

/// IBAMR IBFE ex1's stretched thick ring (R = 1/4, w = 1/16, γ = 0.15, `P = F/w`) in fluid
/// of μ = 0.01 on the periodic unit box (`n × n`, dt = h/4), against its half `x ≥ 1/2`
/// in a box of `n/2 × n` cells whose x faces are mirror planes through the ring's axis:
/// the half mesh ([`crate::structure::fe::mesh::half_strip`]) with the nodes on the plane held on it.
/// The ring has an even number of elements around so that the whole mesh is the half and
/// its reflection, node positions included (the left half is built by reflecting the
/// right, so the two boxes start from the same bits).
pub fn ring_against_full_box(n: usize, steps: u64) -> Result<RingAgreement, String> {
    use crate::integrator::{Simulation, StepParams};
    use crate::structure::fe::body::FeBody;
    use crate::structure::fe::material::{Law, LinearFibres};
    use crate::structure::fe::mesh::{half_strip, periodic_strip};
    let (r, w, gamma) = (0.25f64, 0.0625f64, 0.15f64);
    let h = 1.0 / n as f64;
    let n_s = ((2.0 * PI * r) / h).ceil() as usize;
    let n_s = n_s + n_s % 2;
    let n_w = ((w / h).round() as usize).max(1);
    let half_cols = n_s / 2;
    let length = 2.0 * PI * r;
    // Offset from the axis and height of strip node (i, j), for i in 0..=n_s/2.
    let ring = |i: usize, j: usize| -> [f64; 2] {
        let (s0, s1) = (i as f64 * length / n_s as f64, j as f64 * w / n_w as f64);
        let th = s0 / r;
        let x = if i == 0 || i == half_cols {
            0.0
        } else {
            (0.5 + (r + s1) * th.sin()) - 0.5
        };
        [x, 0.5 + (r + gamma + s1) * th.cos()]
    };
    // The whole ring's nodes from the half's (offsets from the axis x = 1/2): column i of
    // the whole strip is column i of the half, or the mirror image of column n_s − i.
    let reflect = |xh: &[[f64; 2]]| -> Vec<[f64; 2]> {
        (0..=n_w)
            .flat_map(|j| {
                (0..n_s).map(move |i| {
                    let (k, side) = if i <= half_cols {
                        (i, 1.0)
                    } else {
                        (n_s - i, -1.0)
                    };
                    let p = xh[k + (half_cols + 1) * j];
                    [0.5 + side * p[0], p[1]]
                })
            })
            .collect()
    };
    let half_x0: Vec<[f64; 2]> = (0..=n_w)
        .flat_map(|j| (0..=half_cols).map(move |i| ring(i, j)))
        .collect();
    let whole_x0 = reflect(&half_x0);
    let law = || -> Vec<Box<dyn Law<2>>> { vec![Box::new(LinearFibres { c: 1.0 / w })] };
    let (mesh, _) = periodic_strip(length, w, n_s, n_w);
    let mut whole = FeBody::new(mesh, law());
    whole.point_density = 2.0;
    whole.mirror_ties = Some([0.5, 0.5]);
    let (mesh, _) = half_strip(length, w, n_s, n_w);
    let mut half = FeBody::new(mesh, law());
    half.point_density = 2.0;
    half.mirror_ties = Some([0.0, 0.5]);
    half.set_plane_nodes(
        (0..=n_w)
            .flat_map(|_| (0..=half_cols).map(|i| u8::from(i == 0 || i == half_cols)))
            .collect(),
    );
    let dt = 0.25 * h;
    let fluid = crate::fluid::FluidParams::new(1.0, 0.01);
    let grid = Grid::new_2d(n, n, 1.0, 1.0).map_err(|e| e.to_string())?;
    let mut big = Simulation::new(&grid, fluid.clone(), whole, whole_x0, StepParams::new(dt));
    let grid = Grid::new_2d(n / 2, n, 0.5, 1.0)
        .and_then(|g| g.with_mirrors([true, false, false]))
        .map_err(|e| e.to_string())?;
    let mut small = Simulation::new(&grid, fluid, half, half_x0, StepParams::new(dt));
    let rel = |a: f64, b: f64| (a - b).abs() / a.abs().max(b.abs()).max(f64::MIN_POSITIVE);
    let mut worst = RingAgreement {
        positions: 0.0,
        top: 0.0,
        enclosed_area: 0.0,
        solid_area: 0.0,
        motion: 0.0,
    };
    let start = big.positions().to_vec();
    for _ in 0..steps {
        big.step().map_err(|e| format!("whole box: {e}"))?;
        small.step().map_err(|e| format!("half box: {e}"))?;
        let xh = small.positions();
        let reflected = reflect(xh);
        let xw = big.positions();
        let dp = max_abs(
            reflected
                .iter()
                .zip(xw)
                .flat_map(|(a, b)| [a[0] - b[0], a[1] - b[1]]),
        );
        worst.positions = worst.positions.max(dp / r);
        let top = |x: &[[f64; 2]]| x.iter().map(|p| p[1]).fold(f64::MIN, f64::max);
        worst.top = worst.top.max(rel(top(&reflected), top(xw)));
        let area = |x: &[[f64; 2]]| crate::observe::enclosed_area(&x[..n_s]).abs();
        worst.enclosed_area = worst.enclosed_area.max(rel(area(&reflected), area(xw)));
        let solid = 2.0 * small.structure().volume(xh);
        worst.solid_area = worst.solid_area.max(rel(solid, big.structure().volume(xw)));
        let moved = max_abs(
            start
                .iter()
                .zip(xw)
                .flat_map(|(a, b)| [a[0] - b[0], a[1] - b[1]]),
        );
        worst.motion = worst.motion.max(moved / gamma);
    }
    Ok(worst)
}

/// The checks of `jellybatch verify mirror`.
pub fn mirror_checks() -> Vec<Check> {
    let mut checks = Vec::new();
    let g2 = Grid::new_2d(12, 16, 0.75, 1.0)
        .unwrap()
        .with_mirrors([true, false, false])
        .unwrap();
    let g3 = Grid::new_3d([6, 8, 12], [0.5, 0.5, 1.0])
        .unwrap()
        .with_mirrors([true, true, false])
        .unwrap();
    let g3h = Grid::new_3d([8, 6, 12], [0.5, 0.5, 1.0])
        .unwrap()
        .with_mirrors([false, true, false])
        .unwrap();
    for (label, grid) in [
        ("2D half box 12x16", &g2),
        ("3D quarter box 6x8x12", &g3),
        ("3D half box 8x6x12", &g3h),
    ] {
        for adv in [Advection::Centred, Advection::Cui] {
            let d = fluid_against_full_box(grid, adv, 20);
            checks.push(Check::at_most(
                &format!("{label}, {adv:?}: 20 steps against the full box, max rel. difference"),
                d,
                1e-12,
            ));
        }
    }
    let (s, i) = coupling_against_full_box::<2>(&g2, 300);
    checks.push(Check::at_most(
        "2D half box: spread against the full box with images",
        s,
        1e-14,
    ));
    checks.push(Check::at_most(
        "2D half box: interpolation against the full box",
        i,
        1e-14,
    ));
    let (s, i) = coupling_against_full_box::<3>(&g3, 300);
    checks.push(Check::at_most(
        "3D quarter box: spread against the full box with images",
        s,
        1e-14,
    ));
    checks.push(Check::at_most(
        "3D quarter box: interpolation against the full box",
        i,
        1e-14,
    ));
    match ring_against_full_box(64, 100) {
        Ok(a) => {
            for (what, v) in [
                ("node positions / R", a.positions),
                ("top", a.top),
                ("enclosed area", a.enclosed_area),
                ("solid area", a.solid_area),
            ] {
                checks.push(Check::at_most(
                    &format!("2D IBFE stretched thick ring, N = 64, half box against the whole, 100 steps: {what}, max rel. difference"),
                    v,
                    1e-10,
                ));
            }
            checks.push(Check::at_least(
                "2D IBFE stretched thick ring, N = 64: largest node travel over the run / gamma (a moving ring)",
                a.motion,
                0.1,
            ));
        }
        Err(e) => checks.push(Check::at_most(
            &format!("2D IBFE thick ring in a half box: {e}"),
            1.0,
            0.0,
        )),
    }
    for (dim, ns) in [(2, &[16usize, 32, 64, 128][..]), (3, &[16, 32, 64][..])] {
        for adv in [Advection::Centred, Advection::Cui] {
            let e = taylor_green_mirror(dim, ns, adv);
            let min = if adv == Advection::Centred { 1.9 } else { 1.4 };
            for w in 1..ns.len() {
                let order = (e[w - 1] / e[w]).ln() / 2f64.ln();
                checks.push(
                    Check::at_least(
                        &format!(
                            "{dim}D Taylor-Green, mirror axes, {adv:?}: order N = {} -> {}",
                            ns[w - 1],
                            ns[w]
                        ),
                        order,
                        min,
                    )
                    .reference(2.0),
                );
            }
        }
    }
    checks
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_mirrored_fluid_is_the_full_box_restricted() {
        let g = Grid::new_3d([6, 8, 8], [0.5, 0.5, 1.0])
            .unwrap()
            .with_mirrors([true, true, false])
            .unwrap();
        for adv in [Advection::Centred, Advection::Cui] {
            let d = fluid_against_full_box(&g, adv, 10);
            assert!(d < 1e-12, "{adv:?}: {d}");
        }
        let g = Grid::new_2d(10, 8, 0.75, 1.0)
            .unwrap()
            .with_mirrors([true, false, false])
            .unwrap();
        let d = fluid_against_full_box(&g, Advection::Cui, 10);
        assert!(d < 1e-12, "2D: {d}");
    }

    #[test]
    fn folded_coupling_is_the_full_box_with_images() {
        let g = Grid::new_3d([6, 8, 12], [0.5, 0.5, 1.0])
            .unwrap()
            .with_mirrors([true, true, false])
            .unwrap();
        let (s, i) = coupling_against_full_box::<3>(&g, 200);
        assert!(s < 1e-14 && i < 1e-14, "{s} {i}");
    }

    #[test]
    fn a_thick_ring_in_a_half_box_is_the_whole_ring() {
        let a = ring_against_full_box(32, 100).unwrap();
        assert!(a.worst() < 1e-10, "{a:?}");
        // The ring moves (its stretch relaxes by a sizeable fraction of γ), so the
        // comparison is not of two resting states.
        assert!(a.motion > 0.1, "{a:?}");
    }

    #[test]
    fn taylor_green_keeps_second_order_with_mirror_axes() {
        let e = taylor_green_mirror(2, &[16, 32, 64], Advection::Centred);
        for w in e.windows(2) {
            let order = (w[0] / w[1]).log2();
            assert!(order > 1.9, "{e:?}");
        }
        let e = taylor_green_mirror(3, &[16, 32], Advection::Centred);
        assert!((e[0] / e[1]).log2() > 1.9, "{e:?}");
    }
}
