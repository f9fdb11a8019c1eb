//! Verification of the finite-element pieces of IBFE: forces against energies, rigid
//! motions, analytic stresses, and the adjoint coupling at quadrature points.

use crate::fe::body::FeBody;
use crate::fe::material::{cauchy, ActiveTension, Law, LinearFibres, NeoHookean};
use crate::fe::mesh::{box_simplices, Mesh};
use crate::fe::tensor::{det, Mat};
use crate::grid::Grid;
use crate::structure::Immersed;
use crate::verify::Check;

fn lcg(seed: u64) -> impl FnMut() -> f64 {
    let mut s = seed.wrapping_mul(0x9E37_79B9_7F4A_7C15).wrapping_add(1);
    move || {
        s = s
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (s >> 11) as f64 / (1u64 << 53) as f64 - 0.5
    }
}

/// A small box mesh and a smooth, well-within-invertible random deformation of it.
fn deformed_box<const D: usize>(seed: u64) -> (Mesh<D>, Vec<[f64; D]>) {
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
    let body = FeBody::new(mesh, vec![law]);
    let mut f = vec![[0.0; D]; x.len()];
    body.nodal_forces(0.0, &x, &mut f);
    let scale = f.iter().flatten().fold(0.0f64, |m, v| m.max(v.abs()));
    let eps = 1e-6;
    let mut worst = 0.0f64;
    let mut xp = x.clone();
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
    let body = FeBody::new(mesh, vec![law]);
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

/// Active tension under a sheared, stretched `F`: the Cauchy stress must be `T a aᵀ`.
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
    let law = ActiveTension::<D> {
        fibres: vec![f0],
        tension: Box::new(move |_, _| t),
        max_tension: t,
    };
    let mut f = stretch::<D>();
    f[0][1] = 0.25;
    let p = law.pk1(0, &f, 0.0);
    let s = cauchy(&p, &f);
    let a: [f64; D] = std::array::from_fn(|i| (0..D).map(|j| f[i][j] * f0[j]).sum());
    let n = a.iter().map(|v| v * v).sum::<f64>().sqrt();
    let mut err = 0.0f64;
    for i in 0..D {
        for j in 0..D {
            err = err.max((s[i][j] - t * a[i] * a[j] / (n * n)).abs());
        }
    }
    // The body pulls itself together along the fibre: Σ nodal forces is zero.
    let (mesh, x) = deformed_box::<D>(11);
    let cells = mesh.cell_count();
    let body = FeBody::new(
        mesh,
        vec![Box::new(ActiveTension::<D> {
            fibres: vec![f0; cells],
            tension: Box::new(move |_, _| t),
            max_tension: t,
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
        "2D active tension: |sigma - T a a^T|, net force",
        active_cauchy::<2>(),
        1e-13,
    ));
    checks.push(Check::at_most(
        "3D active tension: |sigma - T a a^T|, net force",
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
