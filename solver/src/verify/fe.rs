//! Verification of the finite-element pieces of IBFE: forces against energies, rigid
//! motions, analytic stresses, and the adjoint coupling at quadrature points.

use super::check::Check;
use crate::fluid::grid::Grid;
use crate::structure::fe::body::FeBody;
use crate::structure::fe::material::{
    cauchy, ActiveForm, ActiveTension, Law, LinearFibres, NeoHookean,
};
use crate::structure::fe::mesh::{box_simplices, Mesh};
use crate::structure::fe::tensor::{det, Mat};
use crate::structure::Immersed;

pub(super) fn lcg(seed: u64) -> impl FnMut() -> f64 {
    let mut s = seed.wrapping_mul(0x9E37_79B9_7F4A_7C15).wrapping_add(1);
    move || {
        s = s
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (s >> 11) as f64 / (1u64 << 53) as f64 - 0.5
    }
}

/// A small box mesh and a smooth, well-within-invertible random deformation of it.
pub(super) fn deformed_box<const D: usize>(seed: u64) -> (Mesh<D>, Vec<[f64; D]>) {
    let n = if D == 2 { [4; D] } else { [2; D] };
    let (mesh, x0) = box_simplices::<D>(n, [1.0; D]);
    let mut r = lcg(seed);
    let a: Mat<D> = std::array::from_fn(|i| {
        std::array::from_fn(|j| if i == j { 1.1 } else { 0.0 } + 0.2 * r())
    });
    let x = x0
        .iter()
        .map(|p| {
            let q: [f64; D] = std::array::from_fn(|i| (0..D).map(|j| a[i][j] * p[j]).sum::<f64>());
            std::array::from_fn(|i| q[i] + 0.03 * r())
        })
        .collect();
    (mesh, x)
}

/// Largest relative difference between the nodal forces and `−∂E/∂x` by central
/// differences.
fn force_vs_energy<const D: usize>(law: Box<dyn Law<D>>, seed: u64) -> f64 {
    let (mesh, x) = deformed_box::<D>(seed);
    let mut body = FeBody::new(mesh, vec![law]);
    let mut f = vec![[0.0; D]; x.len()];
    body.nodal_forces(0.0, &x, &mut f);
    fd_error(&body, &x, &f)
}

/// Largest difference between the forces `f` at `x` and `−∂E/∂x` by central differences,
/// relative to the largest force.
pub(super) fn fd_error<const D: usize>(body: &FeBody<D>, x: &[[f64; D]], f: &[[f64; D]]) -> f64 {
    let scale = f.iter().flatten().fold(0.0f64, |m, v| m.max(v.abs()));
    let eps = 1e-6;
    let mut worst = 0.0f64;
    let mut xp = x.to_vec();
    for k in 0..x.len() {
        for i in 0..D {
            xp[k][i] = x[k][i] + eps;
            let ep = body.energy(&xp);
            xp[k][i] = x[k][i] - eps;
            let em = body.energy(&xp);
            xp[k][i] = x[k][i];
            let fd = -(ep - em) / (2.0 * eps);
            worst = worst.max((fd - f[k][i]).abs() / scale);
        }
    }
    worst
}

/// Largest nodal force and stress under a rigid motion (rotation and translation).
fn rigid<const D: usize>(law: Box<dyn Law<D>>) -> f64 {
    let (mesh, x0) = box_simplices::<D>([2; D], [1.0; D]);
    let th: f64 = 0.7;
    let rot: Mat<D> = std::array::from_fn(|i| {
        std::array::from_fn(|j| match (i, j) {
            (0, 0) | (1, 1) => th.cos(),
            (0, 1) => -th.sin(),
            (1, 0) => th.sin(),
            _ if i == j => 1.0,
            _ => 0.0,
        })
    });
    let x: Vec<[f64; D]> = x0
        .iter()
        .map(|p| std::array::from_fn(|i| 0.3 + (0..D).map(|j| rot[i][j] * p[j]).sum::<f64>()))
        .collect();
    let mut body = FeBody::new(mesh, vec![law]);
    let mut f = vec![[0.0; D]; x.len()];
    body.nodal_forces(0.0, &x, &mut f);
    f.iter().flatten().fold(0.0f64, |m, v| m.max(v.abs()))
}

fn stretch<const D: usize>() -> Mat<D> {
    std::array::from_fn(|i| {
        std::array::from_fn(|j| {
            if i == j {
                1.0 + 0.1 * (i + 1) as f64
            } else {
                0.0
            }
        })
    })
}

/// `|P − P_exact|` for a uniform stretch `F = diag(1.1, 1.2[, 1.3])`: neo-Hookean
/// `P_ii = η(λ_i − 1/λ_i) + κ ln J / λ_i`.
fn neo_hookean_stretch<const D: usize>() -> f64 {
    let (eta, kappa) = (2.0, 5.0);
    let law = NeoHookean::uniform(eta, kappa);
    let f = stretch::<D>();
    let p = Law::<D>::pk1(&law, 0, &f, 0.0);
    let j = det(&f);
    let mut err = 0.0f64;
    for (i, row) in p.iter().enumerate() {
        for (k, v) in row.iter().enumerate() {
            let l = f[i][i];
            let exact = if i == k {
                eta * (l - 1.0 / l) + kappa * j.ln() / l
            } else {
                0.0
            };
            err = err.max((v - exact).abs());
        }
    }
    err
}

/// Active tension under a sheared, stretched `F`: the Cauchy stress must be `T a aᵀ`, or
/// `T (a aᵀ − I/D)` for its deviator; the net force on a body, zero.
fn active_cauchy<const D: usize>() -> f64 {
    let t = 3.0;
    let f0: [f64; D] = std::array::from_fn(|i| {
        if i == 0 {
            0.6
        } else if i == 1 {
            0.8
        } else {
            0.0
        }
    });
    let mut f = stretch::<D>();
    f[0][1] = 0.25;
    let a: [f64; D] = std::array::from_fn(|i| (0..D).map(|j| f[i][j] * f0[j]).sum());
    let n = a.iter().map(|v| v * v).sum::<f64>().sqrt();
    let mut err = 0.0f64;
    // The seed's `T a aᵀ`, and its deviator `T (a aᵀ − I/D)`.
    for (form, mean) in [
        (ActiveForm::Seed, 0.0),
        (ActiveForm::Deviatoric, t / D as f64),
    ] {
        let law = ActiveTension::<D> {
            fibres: vec![f0],
            tension: Box::new(move |_, _| t),
            max_tension: t,
            form,
        };
        let s = cauchy(&law.pk1(0, &f, 0.0), &f);
        for i in 0..D {
            for j in 0..D {
                let iso = if i == j { mean } else { 0.0 };
                err = err.max((s[i][j] - t * a[i] * a[j] / (n * n) + iso).abs());
            }
        }
    }
    // The body pulls itself together along the fibre: Σ nodal forces is zero.
    let (mesh, x) = deformed_box::<D>(11);
    let cells = mesh.cell_count();
    let mut body = FeBody::new(
        mesh,
        vec![Box::new(ActiveTension::<D> {
            fibres: vec![f0; cells],
            tension: Box::new(move |_, _| t),
            max_tension: t,
            form: ActiveForm::Deviatoric,
        })],
    );
    let mut nf = vec![[0.0; D]; x.len()];
    body.nodal_forces(0.0, &x, &mut nf);
    let net: f64 = (0..D)
        .map(|i| nf.iter().map(|v| v[i]).sum::<f64>().abs())
        .fold(0.0, f64::max);
    err.max(net)
}

/// `⟨S F, u⟩ h^D` against `Σ_k f_k · U_k`: the power balance of spreading and interpolation
/// at quadrature points with the lumped projection.
fn coupling_power<const D: usize>() -> (f64, usize) {
    let grid = if D == 2 {
        Grid::new_2d(32, 32, 1.0, 1.0).unwrap()
    } else {
        Grid::new_3d([16, 16, 16], [1.0, 1.0, 1.0]).unwrap()
    };
    let (mesh, x) = deformed_box::<D>(5);
    let x: Vec<[f64; D]> = x
        .iter()
        .map(|p| std::array::from_fn(|i| 0.2 + 0.4 * p[i]))
        .collect();
    let mut body = FeBody::new(mesh, vec![Box::new(NeoHookean::uniform(1.0, 2.0))]);
    let mut r = lcg(3);
    let u: Vec<Vec<f64>> = (0..D)
        .map(|_| (0..grid.cells()).map(|_| r()).collect())
        .collect();
    let mut f = grid.zeros_vector();
    body.spread_force(&grid, 0.0, &x, &mut f);
    let lhs: f64 = (0..D)
        .map(|d| f[d].iter().zip(&u[d]).map(|(a, b)| a * b).sum::<f64>())
        .sum::<f64>()
        * grid.cell_volume();
    let mut vel = vec![[0.0; D]; x.len()];
    body.interpolate_velocity(&grid, &u, &x, &mut vel);
    let mut nf = vec![[0.0; D]; x.len()];
    body.nodal_forces(0.0, &x, &mut nf);
    let rhs: f64 = nf
        .iter()
        .zip(&vel)
        .map(|(a, b)| (0..D).map(|i| a[i] * b[i]).sum::<f64>())
        .sum();
    (
        (lhs - rhs).abs() / rhs.abs().max(1e-300),
        body.quadrature_points(),
    )
}

/// The `fe-forces` case.
pub fn fe_forces() -> Vec<Check> {
    let mut checks = Vec::new();
    let laws2: Vec<(&str, Box<dyn Law<2>>)> = vec![
        ("neo-Hookean", Box::new(NeoHookean::uniform(1.5, 0.0))),
        (
            "neo-Hookean + volumetric",
            Box::new(NeoHookean::uniform(1.5, 4.0)),
        ),
        ("linear fibres", Box::new(LinearFibres { c: 2.0 })),
    ];
    for (name, law) in laws2 {
        checks.push(Check::at_most(
            &format!("2D {name}: |f + dE/dx| / max|f|"),
            force_vs_energy::<2>(law, 1),
            1e-6,
        ));
    }
    let laws3: Vec<(&str, Box<dyn Law<3>>)> = vec![
        ("neo-Hookean", Box::new(NeoHookean::uniform(1.5, 0.0))),
        (
            "neo-Hookean + volumetric",
            Box::new(NeoHookean::uniform(1.5, 4.0)),
        ),
        ("linear fibres", Box::new(LinearFibres { c: 2.0 })),
    ];
    for (name, law) in laws3 {
        checks.push(Check::at_most(
            &format!("3D {name}: |f + dE/dx| / max|f|"),
            force_vs_energy::<3>(law, 2),
            1e-6,
        ));
    }
    checks.push(Check::at_most(
        "2D neo-Hookean, rigid motion: max |f|",
        rigid::<2>(Box::new(NeoHookean::uniform(1.5, 4.0))),
        1e-13,
    ));
    checks.push(Check::at_most(
        "3D neo-Hookean, rigid motion: max |f|",
        rigid::<3>(Box::new(NeoHookean::uniform(1.5, 4.0))),
        1e-13,
    ));
    checks.push(Check::at_most(
        "2D uniform stretch: |P - P_exact|",
        neo_hookean_stretch::<2>(),
        1e-14,
    ));
    checks.push(Check::at_most(
        "3D uniform stretch: |P - P_exact|",
        neo_hookean_stretch::<3>(),
        1e-14,
    ));
    checks.push(Check::at_most(
        "2D active tension: |sigma - T a a^T| (and deviator), net force",
        active_cauchy::<2>(),
        1e-13,
    ));
    checks.push(Check::at_most(
        "3D active tension: |sigma - T a a^T| (and deviator), net force",
        active_cauchy::<3>(),
        1e-13,
    ));
    let (e2, n2) = coupling_power::<2>();
    let (e3, n3) = coupling_power::<3>();
    checks.push(Check::at_most(
        &format!("2D power balance <SF,u> = f.U ({n2} quadrature points)"),
        e2,
        1e-12,
    ));
    checks.push(Check::at_most(
        &format!("3D power balance <SF,u> = f.U ({n3} quadrature points)"),
        e3,
        1e-12,
    ));
    checks
}

/// IBAMR IBFE ex0/ex1's thick ring: the strip `[0, 2πR) × [0, w]` (R = 1/4, w = 1/16) of
/// linear triangles about `h` across, mapped onto a ring centred in the unit box, with
/// `P = (μ_s/w) F`, μ_s = 1. `gamma` stretches it along y into an ellipse (ex1).
fn thick_ring(n: usize, gamma: f64) -> (FeBody<2>, Vec<[f64; 2]>) {
    thick_ring_with(n, gamma, 1.0, 2.0, false)
}

/// The thick ring with elements `mfac · h` across, `density` quadrature points per cell,
/// and optionally the radial column of `P` zeroed (IBAMR's "smooth case").
pub fn thick_ring_with(
    n: usize,
    gamma: f64,
    mfac: f64,
    density: f64,
    smooth: bool,
) -> (FeBody<2>, Vec<[f64; 2]>) {
    thick_ring_split(n, gamma, mfac, density, smooth, false)
}

/// [`thick_ring_with`], optionally with split forces.
pub fn thick_ring_split(
    n: usize,
    gamma: f64,
    mfac: f64,
    density: f64,
    smooth: bool,
    split: bool,
) -> (FeBody<2>, Vec<[f64; 2]>) {
    let (r, w) = (0.25, 0.0625);
    let h = mfac / n as f64;
    let n_s = ((2.0 * std::f64::consts::PI * r) / h).ceil() as usize;
    let n_w = ((w / h).round() as usize).max(1);
    let (mesh, s) =
        crate::structure::fe::mesh::periodic_strip(2.0 * std::f64::consts::PI * r, w, n_s, n_w);
    let x = s
        .iter()
        .map(|p| {
            let th = p[0] / r;
            [
                0.5 + (r + p[1]) * th.sin(),
                0.5 + (r + gamma + p[1]) * th.cos(),
            ]
        })
        .collect();
    let law: Box<dyn Law<2>> = if smooth {
        Box::new(HoopFibres { c: 1.0 / w })
    } else {
        Box::new(LinearFibres { c: 1.0 / w })
    };
    let mut body = FeBody::new(mesh, vec![law]);
    if split {
        body = body.with_split_forces();
    }
    body.point_density = density;
    (body, x)
}

/// `P = c F` with its second (radial, reference s1) column zeroed: IBAMR ex0's smooth case.
struct HoopFibres {
    c: f64,
}

impl Law<2> for HoopFibres {
    fn pk1(&self, _: usize, f: &Mat<2>, _: f64) -> Mat<2> {
        [[self.c * f[0][0], 0.0], [self.c * f[1][0], 0.0]]
    }
    fn energy_density(&self, _: usize, f: &Mat<2>, _: f64) -> Option<f64> {
        Some(0.5 * self.c * (f[0][0] * f[0][0] + f[1][0] * f[1][0]))
    }
    fn stiffness(&self, _: usize) -> f64 {
        self.c
    }
}

/// The inner boundary of the ring (node row s1 = 0), in order.
fn inner_ring(x: &[[f64; 2]], n: usize) -> Vec<[f64; 2]> {
    let r = 0.25;
    let n_s = ((2.0 * std::f64::consts::PI * r) * n as f64).ceil() as usize;
    x[..n_s].to_vec()
}

/// The `thick-shell` case (IBAMR IBFE ex0): a pressurised thick ring at rest is an exact
/// steady state with `u = 0` and `p_in − p_out = μ_s w / (R (R + w)) = 0.8`. Measured
/// after `steps` steps at `dt = h/4`, on each grid of `ns`.
pub fn thick_shell(ns: &[usize], steps: u64) -> Vec<Check> {
    use crate::fluid::FluidParams;
    use crate::integrator::{Simulation, StepParams};
    let (r, w) = (0.25f64, 0.0625f64);
    let exact = w / (r * (r + w));
    let mut checks = Vec::new();
    let mut speeds = Vec::new();
    for &n in ns {
        let grid = Grid::new_2d(n, n, 1.0, 1.0).expect("grid");
        // Split forces, as IBAMR's ex0: the surface traction is spread from the surface.
        let (body, x0) = thick_ring_split(n, 0.0, 1.0, 2.0, false, true);
        let mut sim = Simulation::new(
            &grid,
            FluidParams::new(1.0, 1.0),
            body,
            x0,
            StepParams::new(0.25 / n as f64),
        );
        sim.fluid_mut().enable_pressure();
        if let Err(e) = sim.run(steps, &mut []) {
            checks.push(Check::at_most(
                &format!("N = {n}: run diverged: {e}"),
                1.0,
                0.0,
            ));
            return checks;
        }
        let p = sim.fluid().pressure().expect("pressure enabled");
        let (p_in, p_out) = super::check::pressure_plateaus(&grid, p, 0.25 * r, 0.6);
        let jump = p_in - p_out;
        if n >= 128 {
            checks.extend(shell_profile(&grid, p, (p_in, p_out), n));
        }
        let s = sim.fluid().max_speed();
        let speed = s[0].max(s[1]);
        speeds.push(speed);
        if n >= 128 {
            checks.push(
                Check::within(
                    &format!("N = {n}: (p_in - p_out) / 0.8"),
                    jump / exact,
                    0.99,
                    1.01,
                )
                .reference(1.0),
            );
        }
        checks.push(Check::at_most(
            &format!("N = {n}: max |u| (exact 0)"),
            speed,
            1e-2,
        ));
    }
    for (k, pair) in speeds.windows(2).enumerate() {
        checks.push(Check::at_most(
            &format!("max |u| at N = {} over N = {}", ns[k + 1], ns[k]),
            pair[1] / pair[0],
            0.9,
        ));
    }
    checks
}

/// The pressure profile of the pressurised thick ring (`P = F/w`, reference strip of
/// length 2πR wrapped onto the annulus R ≤ ρ ≤ R + w, so the hoop stretch is ρ/R). The
/// solid's Cauchy stress is `σ_θθ = ρ/(wR)`, `σ_ρρ = R/(wρ)`; radial balance of the total
/// stress `σ − p I` gives `p' = −1/(wR)` through the shell, and continuity of the total
/// radial traction gives jumps of `+1/w` at the inner surface and `−R/(w(R + w))` at the
/// outer one: net `p_in − p_out = w/(R(R + w)) = 0.8`. Measured: a straight-line fit of `p`
/// against ρ over the shell's interior (2.5 cells in from each surface, clear of the
/// kernel's smearing), extrapolated to the surfaces and compared with the plateaus.
fn shell_profile(grid: &Grid, p: &[f64], (p_in, p_out): (f64, f64), n: usize) -> Vec<Check> {
    let (r, w) = (0.25f64, 0.0625f64);
    let h = 1.0 / n as f64;
    let (a, b) = super::check::radial_fit(grid, p, r + 2.5 * h, r + w - 2.5 * h);
    let slope = -1.0 / (w * r);
    let inner = 1.0 / w;
    let outer = -r / (w * (r + w));
    vec![
        Check::within(
            &format!("N = {n}: slope of p through the shell / exact -1/(wR) = {slope}"),
            b / slope,
            0.98,
            1.02,
        )
        .reference(1.0),
        Check::within(
            &format!("N = {n}: jump of p at the inner surface / exact 1/w = {inner}"),
            (a + b * r - p_in) / inner,
            0.98,
            1.02,
        )
        .reference(1.0),
        Check::within(
            &format!("N = {n}: jump of p at the outer surface / exact -R/(w(R+w)) = {outer}"),
            (p_out - (a + b * (r + w))) / outer,
            0.98,
            1.02,
        )
        .reference(1.0),
    ]
}

/// The `shell-relax` case (IBAMR IBFE ex1): the thick ring stretched along y by
/// γ = 0.15 oscillates in fluid of μ = 0.01; the area it encloses is conserved, and the
/// period of its y extent converges as N grows. Returns the checks and the periods.
pub fn shell_relax(ns: &[usize], t_end: f64) -> (Vec<Check>, Vec<f64>) {
    use crate::fluid::FluidParams;
    use crate::integrator::{Simulation, StepParams};
    let mut checks = Vec::new();
    let mut periods = Vec::new();
    let mut areas: Vec<f64> = Vec::new();
    for &n in ns {
        let grid = Grid::new_2d(n, n, 1.0, 1.0).expect("grid");
        let (body, x0) = thick_ring(n, 0.15);
        let a0 = crate::observe::enclosed_area(&inner_ring(&x0, n)).abs();
        let v0 = body.volume(&x0);
        let dt = 0.25 / n as f64;
        let mut sim = Simulation::new(
            &grid,
            FluidParams::new(1.0, 0.01),
            body,
            x0,
            StepParams::new(dt),
        );
        let steps = (t_end / dt).round() as u64;
        let (mut ts, mut ys) = (Vec::new(), Vec::new());
        let mut worst_area = 0.0f64;
        let mut worst_volume = 0.0f64;
        for _ in 0..steps {
            if let Err(e) = sim.step() {
                checks.push(Check::at_most(
                    &format!("N = {n}: run diverged: {e}"),
                    1.0,
                    0.0,
                ));
                return (checks, periods);
            }
            let x = sim.positions();
            let ymax = x.iter().map(|p| p[1]).fold(f64::MIN, f64::max);
            ts.push(sim.time());
            ys.push(ymax);
            let a = crate::observe::enclosed_area(&inner_ring(x, n)).abs();
            worst_area = worst_area.max((a / a0 - 1.0).abs());
            worst_volume = worst_volume.max((sim.structure().volume(x) / v0 - 1.0).abs());
        }
        // Period: between the first two maxima of the y extent after the start.
        let peaks: Vec<f64> = (1..ys.len() - 1)
            .filter(|&i| ys[i] > ys[i - 1] && ys[i] >= ys[i + 1])
            .map(|i| ts[i])
            .collect();
        let period = if peaks.len() >= 2 {
            peaks[1] - peaks[0]
        } else {
            f64::NAN
        };
        // The maxima include the start, which is a maximum of the stretched state.
        let period = if peaks.len() == 1 { peaks[0] } else { period };
        periods.push(period);
        areas.push(worst_area);
        if n == *ns.last().expect("grids") {
            checks.push(Check::at_most(
                &format!("N = {n}: max |enclosed area change| / area over t <= {t_end}"),
                worst_area,
                5e-3,
            ));
        }
        checks.push(Check::at_most(
            &format!("N = {n}: max |solid area change| / area"),
            worst_volume,
            5e-2,
        ));
        checks.push(Check::within(
            &format!("N = {n}: period of the y extent"),
            period,
            0.05,
            10.0,
        ));
    }
    for (k, pair) in areas.windows(2).enumerate() {
        checks.push(Check::at_most(
            &format!("area change at N = {} over N = {}", ns[k + 1], ns[k]),
            pair[1] / pair[0],
            0.75,
        ));
    }
    if periods.len() >= 3 {
        let d1 = (periods[1] - periods[0]).abs();
        let d2 = (periods[2] - periods[1]).abs();
        checks.push(Check::at_most(
            "period change, finer pair / coarser pair",
            d2 / d1.max(1e-300),
            0.75,
        ));
    }
    (checks, periods)
}
