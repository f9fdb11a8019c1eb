//! Locking: what the linear simplices get wrong and the quadratic element with one
//! dilatation per element gets right, on problems with known answers.
//!
//! * Bending: a cantilever `L × b × t = 10 × 1 × 1` under a tip shear, two quadratic
//!   elements through the thickness (the linear one on the same nodes: four), at ν = 0.3
//!   and 0.49, against Timoshenko's tip deflection `P L³/(3 E I) + P L/(κ_s G A)`.
//! * Volume: Cook's membrane in plane strain at ν = 0.4999 (E = 250, a shear of 100 on the
//!   free edge) against its converged tip displacement.
//!
//! Both are static and small: the linear problem `K u = f` at the reference state, solved
//! by conjugate gradients with `K v` from a fourth-order central difference of the body's
//! own nodal forces, so it is the body's force code that is tested, not a copy of it.

use super::check::Check;
use super::fe::{deformed_box, fd_error, lcg};
use crate::structure::fe::body::FeBody;
use crate::structure::fe::material::{Law, NeoHookean, ShearForm};
use crate::structure::fe::mesh::{box_simplices, Mesh};
use crate::structure::fe::quadratic::{Element, QuadraticMesh};
use crate::structure::fe::tensor::Mat;

/// Cook's membrane's vertical tip displacement at ν = 0.4999, E = 250, plane strain, a
/// uniform shear of 100 on the edge x = 48: the quadratic element with mean dilatation
/// gave 7.72734, 7.75328 and 7.76333 on 8 × 8, 16 × 16 and 32 × 32 parent meshes, an
/// observed order of 1.37 (the clamped corner is singular) and a Richardson limit of
/// 7.7697 (`cargo test -p solver --release -- --ignored locking_references --nocapture`
/// reruns it, in about a minute). Mixed and enhanced elements in the literature converge
/// to about 7.7 for this problem.
pub const COOK_REFERENCE: f64 = 7.7697;

/// Conjugate-gradient iterations the cases allow (the finest, Cook's 16 × 16 TRI6, needs
/// about 18 000).
const CG_ITERATIONS: usize = 40_000;

/// Lamé's `λ` of a law `NeoHookean { eta: μ, kappa: λ }` (seed form, linearised) for
/// Poisson ratio `nu`, with `μ = 1`: `λ = 2ν / (1 − 2ν)`.
fn lambda(nu: f64, mu: f64) -> f64 {
    2.0 * nu * mu / (1.0 - 2.0 * nu)
}

/// A body of `element` on the nodes of the quadratic mesh `q`: its elements, or their
/// linear pieces (a linear mesh with the same nodes).
fn body_of<const D: usize>(q: QuadraticMesh<D>, element: Element, law: NeoHookean) -> FeBody<D> {
    let laws: Vec<Box<dyn Law<D>>> = vec![Box::new(law)];
    match element {
        Element::Quadratic => FeBody::quadratic(q, laws),
        Element::Linear => FeBody::new(q.pieces, laws),
    }
}

/// Solves `K u = load` at the reference positions `x0` (nodal forces zero there) for the
/// free components (`fixed[k][i]` false), by conjugate gradients to a relative residual
/// of 1e-9. `K v = −∂f/∂x v` by a fourth-order central difference of step `scale 1e-4`
/// along the unit-max direction. Returns the displacement and the iterations.
fn solve_static<const D: usize>(
    body: &mut FeBody<D>,
    x0: &[[f64; D]],
    fixed: &[[bool; D]],
    load: &[[f64; D]],
    scale: f64,
    max_iterations: usize,
) -> Result<(Vec<[f64; D]>, usize), String> {
    let n = x0.len();
    let mask = |v: &mut Vec<[f64; D]>| {
        for (a, f) in v.iter_mut().zip(fixed) {
            for i in 0..D {
                if f[i] {
                    a[i] = 0.0;
                }
            }
        }
    };
    let dot = |a: &[[f64; D]], b: &[[f64; D]]| -> f64 {
        a.iter()
            .zip(b)
            .map(|(p, q)| (0..D).map(|i| p[i] * q[i]).sum::<f64>())
            .sum()
    };
    let mut xs = x0.to_vec();
    let mut fs = vec![[0.0; D]; n];
    let mut apply = |body: &mut FeBody<D>, p: &[[f64; D]], out: &mut Vec<[f64; D]>| {
        let big = p.iter().flatten().fold(0.0f64, |m, v| m.max(v.abs()));
        out.iter_mut().for_each(|o| *o = [0.0; D]);
        if big == 0.0 {
            return;
        }
        let eps = 1e-4 * scale / big;
        for (s, w) in [(2.0, -1.0), (1.0, 8.0), (-1.0, -8.0), (-2.0, 1.0)] {
            for ((xk, x0k), pk) in xs.iter_mut().zip(x0).zip(p) {
                *xk = std::array::from_fn(|i| x0k[i] + s * eps * pk[i]);
            }
            body.nodal_forces(0.0, &xs, &mut fs);
            for (o, f) in out.iter_mut().zip(&fs) {
                for i in 0..D {
                    // K = −∂f/∂x.
                    o[i] -= w * f[i] / (12.0 * eps);
                }
            }
        }
        mask(out);
    };
    let mut b = load.to_vec();
    mask(&mut b);
    let bnorm = dot(&b, &b).sqrt();
    let mut u = vec![[0.0; D]; n];
    let mut r = b.clone();
    let mut p = r.clone();
    let mut ap = vec![[0.0; D]; n];
    let mut rr = dot(&r, &r);
    for it in 0..max_iterations {
        if rr.sqrt() <= 1e-9 * bnorm {
            return Ok((u, it));
        }
        apply(body, &p, &mut ap);
        let pap = dot(&p, &ap);
        if pap.is_nan() || pap <= 0.0 {
            return Err(format!("the stiffness is not positive (p·Kp = {pap:e})"));
        }
        let alpha = rr / pap;
        for k in 0..n {
            for i in 0..D {
                u[k][i] += alpha * p[k][i];
                r[k][i] -= alpha * ap[k][i];
            }
        }
        let rr_new = dot(&r, &r);
        let beta = rr_new / rr;
        rr = rr_new;
        for k in 0..n {
            for i in 0..D {
                p[k][i] = r[k][i] + beta * p[k][i];
            }
        }
    }
    Err(format!(
        "conjugate gradients did not converge in {max_iterations} iterations"
    ))
}

/// Consistent nodal loads of a uniform traction `t` on the boundary facets of `q` whose
/// vertices all satisfy `on`, for `element`'s interpolation: a linear facet shares its
/// load equally among its vertices; a quadratic edge gives 1/6 to each end and 2/3 to
/// its midpoint, a quadratic triangle 1/3 to each edge midpoint and nothing to its
/// corners.
fn traction_loads<const D: usize>(
    q: &QuadraticMesh<D>,
    element: Element,
    on: impl Fn(&[f64; D]) -> bool,
    t: [f64; D],
) -> Vec<[f64; D]> {
    let mut load = vec![[0.0; D]; q.nodes.len()];
    let mut add = |n: u32, w: f64| {
        for i in 0..D {
            load[n as usize][i] += w * t[i];
        }
    };
    let mesh: &Mesh<D> = match element {
        Element::Quadratic => &q.parent,
        Element::Linear => &q.pieces,
    };
    for (c, m) in mesh.boundary_facets() {
        let (c, m) = (c as usize, m as usize);
        let cell = mesh.cell(c);
        let verts: Vec<usize> = (0..=D).filter(|&j| j != m).collect();
        if !verts.iter().all(|&j| on(&q.nodes[cell[j] as usize])) {
            continue;
        }
        let n = mesh.facet_normal(c, m);
        let area = n.iter().map(|v| v * v).sum::<f64>().sqrt();
        match (element, D) {
            (Element::Linear, _) => {
                for &j in &verts {
                    add(cell[j], area / D as f64);
                }
            }
            (Element::Quadratic, 2) => {
                add(cell[verts[0]], area / 6.0);
                add(cell[verts[1]], area / 6.0);
                add(q.edge_node(c, verts[0], verts[1]), 2.0 * area / 3.0);
            }
            (Element::Quadratic, _) => {
                for (a, b) in [(0, 1), (0, 2), (1, 2)] {
                    add(q.edge_node(c, verts[a], verts[b]), area / 3.0);
                }
            }
        }
    }
    load
}

/// The cantilever's tip deflection (mean over the end face's nodes) against Timoshenko's,
/// for `element` at Poisson ratio `nu` on a parent mesh of `n` cells (length, width,
/// thickness). The root x = 0 holds u_x and u_z, and u_y along y = 0, so that it is free
/// to contract sideways as the beam theory's section is.
pub fn cantilever(element: Element, nu: f64, n: [usize; 3]) -> Result<(f64, usize), String> {
    cantilever_of(element, nu, n, 1.0)
}

/// [`cantilever`] of thickness `t` (and width 1, length 10).
pub fn cantilever_of(
    element: Element,
    nu: f64,
    n: [usize; 3],
    t: f64,
) -> Result<(f64, usize), String> {
    let (len, b) = (10.0, 1.0);
    let (parent, x) = box_simplices::<3>(n, [len, b, t]);
    let q = QuadraticMesh::promote(parent, &x)?;
    let mu = 1.0;
    let lam = lambda(nu, mu);
    let e_mod = mu * (3.0 * lam + 2.0 * mu) / (lam + mu);
    let p_total = 1.0;
    let load = traction_loads(&q, element, |p| p[0] == len, [0.0, 0.0, p_total / (b * t)]);
    let x0 = q.nodes.clone();
    let fixed: Vec<[bool; 3]> = x0
        .iter()
        .map(|p| [p[0] == 0.0, p[0] == 0.0 && p[1] == 0.0, p[0] == 0.0])
        .collect();
    let mut body = body_of(q, element, NeoHookean::uniform(mu, lam));
    let (u, iterations) = solve_static(&mut body, &x0, &fixed, &load, t, CG_ITERATIONS)?;
    let end: Vec<usize> = (0..x0.len()).filter(|&k| x0[k][0] == len).collect();
    let tip = end.iter().map(|&k| u[k][2]).sum::<f64>() / end.len() as f64;
    let inertia = b * t.powi(3) / 12.0;
    let timoshenko =
        p_total * len.powi(3) / (3.0 * e_mod * inertia) + p_total * len / (5.0 / 6.0 * mu * b * t);
    Ok((tip / timoshenko, iterations))
}

/// Cook's membrane's vertical tip displacement for `element` at Poisson ratio `nu` (E =
/// 250, plane strain) on an `n × n` parent mesh of the trapezoid (0,0), (48,44), (48,60),
/// (0,44), clamped at x = 0, a uniform shear of total 100 on x = 48.
pub fn cook(element: Element, nu: f64, n: usize) -> Result<(f64, usize), String> {
    cook_with(element, nu, n, CG_ITERATIONS)
}

/// [`cook`] with a cap on the conjugate-gradient iterations.
fn cook_with(
    element: Element,
    nu: f64,
    n: usize,
    max_iterations: usize,
) -> Result<(f64, usize), String> {
    let (parent, unit) = box_simplices::<2>([n, n], [1.0, 1.0]);
    let map = |p: &[f64; 2]| -> [f64; 2] {
        let (s, e) = (p[0], p[1]);
        [48.0 * s, 44.0 * s + 44.0 * e - 28.0 * s * e]
    };
    let x: Vec<[f64; 2]> = unit.iter().map(map).collect();
    let parent = Mesh::from_nodes(
        &x,
        (0..parent.cell_count())
            .flat_map(|c| parent.cell(c).to_vec())
            .collect(),
    )?;
    let q = QuadraticMesh::promote(parent, &x)?;
    let e_mod = 250.0;
    let mu = e_mod / (2.0 * (1.0 + nu));
    let lam = lambda(nu, mu);
    let load = traction_loads(&q, element, |p| p[0] == 48.0, [0.0, 100.0 / 16.0]);
    let x0 = q.nodes.clone();
    let fixed: Vec<[bool; 2]> = x0.iter().map(|p| [p[0] == 0.0; 2]).collect();
    let tip = x0
        .iter()
        .position(|p| p[0] == 48.0 && p[1] == 60.0)
        .ok_or("no node at the tip")?;
    let mut body = body_of(q, element, NeoHookean::uniform(mu, lam));
    let (u, iterations) = solve_static(&mut body, &x0, &fixed, &load, 44.0, max_iterations)?;
    Ok((u[tip][1], iterations))
}

/// Largest relative difference between the quadratic body's nodal forces and `−∂E/∂x`
/// by central differences, on a randomly deformed box.
fn quadratic_force_vs_energy<const D: usize>(law: NeoHookean, seed: u64) -> f64 {
    let (mesh, x) = deformed_box::<D>(seed);
    // The deformed box's reference is the regular lattice: promote that, then move its
    // midpoints with their edges and a little off them (a curved deformation).
    let (_, x_ref) = box_simplices::<D>(if D == 2 { [4; D] } else { [2; D] }, [1.0; D]);
    let q = QuadraticMesh::promote(mesh, &x_ref).expect("a valid box");
    let mut r = lcg(seed + 17);
    let mut xq = x.clone();
    for &[a, b] in &q.midpoint_of {
        xq.push(std::array::from_fn(|i| {
            0.5 * (x[a as usize][i] + x[b as usize][i]) + 0.01 * r()
        }));
    }
    let mut body = FeBody::quadratic(q, vec![Box::new(law)]);
    let mut f = vec![[0.0; D]; xq.len()];
    body.nodal_forces(0.0, &xq, &mut f);
    fd_error(&body, &xq, &f)
}

/// Largest relative difference between the nodal forces and `−∂E/∂x` with the
/// volumetric term taken over patches of three cells (of elements), each held to its
/// patch's dilatation by a modulus of 2, for the linear and
/// the quadratic body on a randomly deformed box.
fn patched_force_vs_energy<const D: usize>() -> f64 {
    let mut worst = 0.0f64;
    for element in [Element::Linear, Element::Quadratic] {
        let (mesh, x) = deformed_box::<D>(11);
        let (_, x_ref) = box_simplices::<D>(if D == 2 { [4; D] } else { [2; D] }, [1.0; D]);
        let q = QuadraticMesh::promote(mesh, &x_ref).expect("a valid box");
        let mut r = lcg(23);
        let mut xq = x.clone();
        for &[a, b] in &q.midpoint_of {
            xq.push(std::array::from_fn(|i| {
                0.5 * (x[a as usize][i] + x[b as usize][i]) + 0.01 * r()
            }));
        }
        let law = NeoHookean::uniform(1.3, 40.0);
        let (mut body, xs) = match element {
            Element::Quadratic => (FeBody::quadratic(q, vec![Box::new(law)]), xq),
            Element::Linear => {
                let (mesh, _) = deformed_box::<D>(11);
                (FeBody::new(mesh, vec![Box::new(law)]), x)
            }
        };
        let cells = body.law_cells();
        body.set_dilatation_patches((0..cells as u32).map(|c| c / 3).collect(), 2.0);
        let mut f = vec![[0.0; D]; xs.len()];
        body.nodal_forces(0.0, &xs, &mut f);
        worst = worst.max(fd_error(&body, &xs, &f));
    }
    worst
}

/// The patch test: an affine deformation `x = A X + c` of an irregular quadratic mesh
/// (interior vertices moved at random) has a uniform stress, so every interior node's
/// force vanishes, and the forces' first moment is the stress's resultant,
/// `Σ_k f_k X_kᵀ = −V P(A)`. Returns the largest interior force and the moment's largest
/// error, both relative to `|P| V`.
fn patch_test() -> (f64, f64) {
    let (mesh, mut x) = box_simplices::<3>([3, 3, 3], [1.0; 3]);
    let mut r = lcg(5);
    for p in x.iter_mut() {
        if p.iter().all(|&v| v > 0.0 && v < 1.0) {
            for v in p.iter_mut() {
                *v += 0.1 * r();
            }
        }
    }
    let cells: Vec<u32> = (0..mesh.cell_count())
        .flat_map(|c| mesh.cell(c).to_vec())
        .collect();
    let parent = Mesh::from_nodes(&x, cells).expect("a valid perturbed box");
    let q = QuadraticMesh::promote(parent, &x).expect("a valid box");
    let law = NeoHookean::uniform(1.0, 30.0);
    let a: Mat<3> = [[1.1, 0.05, -0.02], [0.03, 0.95, 0.04], [-0.01, 0.02, 1.05]];
    let reference = q.nodes.clone();
    let xd: Vec<[f64; 3]> = reference
        .iter()
        .map(|p| std::array::from_fn(|i| 0.2 + (0..3).map(|j| a[i][j] * p[j]).sum::<f64>()))
        .collect();
    let p = Law::<3>::pk1(&law, 0, &a, 0.0);
    let pnorm = p.iter().flatten().fold(0.0f64, |m, v| m.max(v.abs()));
    let mut body = FeBody::quadratic(q, vec![Box::new(law)]);
    let mut f = vec![[0.0; 3]; xd.len()];
    body.nodal_forces(0.0, &xd, &mut f);
    let interior = reference
        .iter()
        .zip(&f)
        .filter(|(p, _)| p.iter().all(|&v| v > 1e-9 && v < 1.0 - 1e-9))
        .map(|(_, f)| f.iter().fold(0.0f64, |m, v| m.max(v.abs())))
        .fold(0.0f64, f64::max);
    let mut moment = [[0.0; 3]; 3];
    for (fk, xk) in f.iter().zip(&reference) {
        for i in 0..3 {
            for j in 0..3 {
                moment[i][j] += fk[i] * xk[j];
            }
        }
    }
    let volume = 1.0;
    let mut err = 0.0f64;
    for i in 0..3 {
        for j in 0..3 {
            err = err.max((moment[i][j] + volume * p[i][j]).abs());
        }
    }
    (interior / (pnorm * volume), err / (pnorm * volume))
}

/// The quadratic element's force checks: `−∂E/∂x` for both shear forms with a bulk term
/// in 2D and 3D, and the patch test.
pub fn quadratic_forces() -> Vec<Check> {
    let mut checks = Vec::new();
    for shear in [ShearForm::Seed, ShearForm::Isochoric] {
        let law = || NeoHookean {
            shear,
            ..NeoHookean::uniform(1.3, 40.0)
        };
        checks.push(Check::at_most(
            &format!("TRI6 {shear:?} + mean dilatation: |f + dE/dx| / |f|"),
            quadratic_force_vs_energy::<2>(law(), 3),
            1e-6,
        ));
        checks.push(Check::at_most(
            &format!("TET10 {shear:?} + mean dilatation: |f + dE/dx| / |f|"),
            quadratic_force_vs_energy::<3>(law(), 4),
            1e-6,
        ));
    }
    for d in [2usize, 3] {
        let worst = if d == 2 {
            patched_force_vs_energy::<2>()
        } else {
            patched_force_vs_energy::<3>()
        };
        checks.push(Check::at_most(
            &format!("{}D linear and quadratic cells, dilatation over patches of cells: |f + dE/dx| / |f|", d),
            worst,
            1e-6,
        ));
    }
    let (interior, moment) = patch_test();
    checks.push(Check::at_most(
        "TET10 patch test: largest interior force / (|P| V)",
        interior,
        1e-12,
    ));
    checks.push(Check::at_most(
        "TET10 patch test: |sum f X^T + V P| / (|P| V)",
        moment,
        1e-12,
    ));
    checks
}

/// The locking case: the cantilever at ν = 0.3 and 0.49 on a `n` parent mesh and Cook's
/// membrane on `cook_n × cook_n`, each with both elements (the linear one on the
/// quadratic one's nodes). The quadratic element must be within 5 % of each answer; the
/// linear one must fall outside that band (too stiff), which shows that the case can
/// fail.
pub fn locking(n: [usize; 3], cook_n: usize) -> Vec<Check> {
    let mut checks = quadratic_forces();
    for nu in [0.3, 0.49] {
        for element in [Element::Quadratic, Element::Linear] {
            let name = |what: &str| {
                format!(
                    "cantilever {}x{}x{} {}, nu = {nu}: {what}",
                    n[0],
                    n[1],
                    n[2],
                    element_name(element, 3)
                )
            };
            checks.push(band_check(
                element,
                &name("tip / Timoshenko"),
                cantilever(element, nu, n).map(|r| r.0),
            ));
        }
    }
    let nu = 0.4999;
    for element in [Element::Quadratic, Element::Linear] {
        let name = |what: &str| {
            format!(
                "Cook's membrane {cook_n}x{cook_n} {}, nu = {nu}: {what}",
                element_name(element, 2)
            )
        };
        checks.push(band_check(
            element,
            &name("tip / converged"),
            cook(element, nu, cook_n).map(|r| r.0 / COOK_REFERENCE),
        ));
    }
    checks
}

/// The check of a ratio to its reference: within 5 % for the quadratic element; below
/// the band (too stiff: it locks) for the linear one. A failed solve is a failed check.
fn band_check(element: Element, name: &str, ratio: Result<f64, String>) -> Check {
    const BAND: f64 = 0.05;
    let mut c = match (ratio, element) {
        (Ok(r), Element::Quadratic) => Check::within(name, r, 1.0 - BAND, 1.0 + BAND),
        (Ok(r), Element::Linear) => {
            Check::at_most(&format!("{name} (locks: below the band)"), r, 1.0 - BAND)
        }
        (Err(e), _) => Check::at_most(&format!("{name}: {e}"), f64::NAN, 0.0),
    };
    c.reference = Some(1.0);
    c
}

/// The element's name in `d` dimensions.
pub fn element_name(element: Element, d: usize) -> &'static str {
    match (element, d) {
        (Element::Linear, 2) => "TRI3",
        (Element::Linear, _) => "TET4",
        (Element::Quadratic, 2) => "TRI6/P0",
        (Element::Quadratic, _) => "TET10/P0",
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_quadratic_element_passes_its_force_checks() {
        for c in quadratic_forces() {
            assert!(c.pass, "{c:?}");
        }
    }

    /// Prints the Cook refinement behind [`COOK_REFERENCE`].
    #[test]
    #[ignore]
    fn locking_references() {
        let mut tips = Vec::new();
        for n in [8, 16, 32] {
            let (tip, it) = cook_with(Element::Quadratic, 0.4999, n, 1_000_000).unwrap();
            println!("Cook {n}x{n} TRI6/P0: tip {tip:.5} ({it} CG iterations)");
            tips.push(tip);
        }
        let [.., a, b, c] = tips[..] else {
            unreachable!()
        };
        let ratio = (b - a) / (c - b);
        println!(
            "observed order {:.2}, Richardson limit {:.5}",
            ratio.log2(),
            c + (c - b) / (ratio - 1.0)
        );
    }
}
