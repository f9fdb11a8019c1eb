//! The convection schemes: the centred default unchanged, the upwinded (CUI) one
//! conservative, convergent on smooth flows and free of the centred scheme's grid-scale
//! noise on an under-resolved shear layer.

use solver::scenes::oblate_bell::OblateBell;
use solver::scenes::prolate_bell::ProlateBell;
use solver::verify::shear::shear_layer_run;
use solver::verify::{self, taylor_green_field};
use solver::{Advection, FluidParams, FluidSolver, Grid};
use std::f64::consts::PI;

/// FNV-1a over the bits of every velocity value.
fn fingerprint(u: &[Vec<f64>]) -> u64 {
    let mut h: u64 = 0xcbf29ce484222325;
    for v in u.iter().flatten() {
        for b in v.to_bits().to_le_bytes() {
            h ^= u64::from(b);
            h = h.wrapping_mul(0x100000001b3);
        }
    }
    h
}

/// A Taylor–Green vortex plus a shear (so that convection is not a pure gradient), a few
/// steps with `params`.
fn short_run(grid: &Grid, params: FluidParams, steps: usize) -> Vec<Vec<f64>> {
    let mut fluid = FluidSolver::new(grid, params);
    let (mut u, _) = taylor_green_field(grid);
    let l = grid.len();
    let shear = grid.sample(Some(0), |x| 0.5 * (2.0 * PI * x[1] / l[1]).sin());
    for (a, b) in u[0].iter_mut().zip(&shear) {
        *a += b;
    }
    if grid.dim() == 3 {
        u[2] = grid.sample(Some(2), |x| 0.3 * (2.0 * PI * x[0] / l[0]).cos());
    }
    fluid.set_velocity(u);
    for _ in 0..steps {
        fluid.step(0.01);
    }
    fluid.velocity().to_vec()
}

#[test]
fn centred_default_is_bit_identical_to_the_code_before_the_option() {
    // Fingerprints of these runs taken with the solver as it was before `Advection`
    // existed (commit 76d24c8): the default path must not change by one bit.
    let g2 = Grid::new_2d(32, 24, 1.0, 0.75).unwrap();
    let g3 = Grid::new_3d([12, 10, 8], [1.0, 0.8, 0.7]).unwrap();
    let a = short_run(&g2, FluidParams::new(1.0, 0.01), 20);
    let b = short_run(&g3, FluidParams::new(1.0, 0.01), 10);
    let explicit = short_run(
        &g2,
        FluidParams::new(1.0, 0.01).with_advection(Advection::Centred),
        20,
    );
    assert_eq!(fingerprint(&a), fingerprint(&explicit));
    assert_eq!(
        fingerprint(&a),
        FINGERPRINT_2D,
        "2D: {:#x}",
        fingerprint(&a)
    );
    assert_eq!(
        fingerprint(&b),
        FINGERPRINT_3D,
        "3D: {:#x}",
        fingerprint(&b)
    );
    // And the schemes really differ.
    let cui = short_run(
        &g2,
        FluidParams::new(1.0, 0.01).with_advection(Advection::Cui),
        20,
    );
    assert_ne!(fingerprint(&a), fingerprint(&cui));
}

const FINGERPRINT_2D: u64 = 0x3298c48edf54f139;
const FINGERPRINT_3D: u64 = 0x139dbba479c97af9;

#[test]
fn fluid_params_serialise_as_before_when_centred() {
    let centred = serde_json::to_value(FluidParams::new(1.0, 0.01)).unwrap();
    assert_eq!(
        centred,
        serde_json::json!({"rho": 1.0, "mu": 0.01, "convection": true})
    );
    let old: FluidParams =
        serde_json::from_str(r#"{"rho": 1.0, "mu": 0.01, "convection": true}"#).unwrap();
    assert_eq!(old.advection, Advection::Centred);
    let cui = FluidParams::new(1.0, 0.01).with_advection(Advection::Cui);
    let v = serde_json::to_value(&cui).unwrap();
    assert_eq!(v["advection"], "cui");
    assert_eq!(serde_json::from_value::<FluidParams>(v).unwrap(), cui);
}

#[test]
fn scenes_take_a_convection_key_left_out_at_its_default() {
    for (json, keys) in [
        (
            serde_json::to_value(ProlateBell::default()).unwrap(),
            solver::scenes::overrides::keys(&ProlateBell::default()),
        ),
        (
            serde_json::to_value(OblateBell::default()).unwrap(),
            solver::scenes::overrides::keys(&OblateBell::default()),
        ),
    ] {
        assert!(json.get("convection").is_none());
        assert!(keys.iter().any(|k| k == "convection"), "{keys:?}");
    }
    let set = |v: &str| vec![("convection".to_string(), v.to_string())];
    let p = ProlateBell::default().with_overrides(&set("cui")).unwrap();
    assert_eq!(p.convection, Advection::Cui);
    assert_eq!(serde_json::to_value(&p).unwrap()["convection"], "cui");
    let o = OblateBell::default().with_overrides(&set("cui")).unwrap();
    assert_eq!(o.convection, Advection::Cui);
    let c = OblateBell::default()
        .with_overrides(&set("centred"))
        .unwrap();
    assert_eq!(c, OblateBell::default());
    let e = ProlateBell::default()
        .with_overrides(&set("upwind"))
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("convection") && e.contains("centred") && e.contains("cui"),
        "{e}"
    );
}

#[test]
fn cui_conserves_momentum_to_round_off() {
    for grid in [
        Grid::new_2d(32, 24, 1.0, 0.75).unwrap(),
        Grid::new_3d([12, 10, 8], [1.0, 0.8, 0.7]).unwrap(),
    ] {
        let mut fluid = FluidSolver::new(
            &grid,
            FluidParams::new(1.0, 0.001).with_advection(Advection::Cui),
        );
        // A rough field with a mean flow: the limiter is active all over it.
        let mut s = 7u64;
        let mut r = move || {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (s >> 11) as f64 / (1u64 << 53) as f64 - 0.5
        };
        let mut u: Vec<Vec<f64>> = (0..grid.dim())
            .map(|d| (0..grid.cells()).map(|_| r() + 0.2 * d as f64).collect())
            .collect();
        fluid.project(&mut u);
        for (d, c) in u.iter_mut().enumerate() {
            for v in c.iter_mut() {
                *v += 0.3 + 0.2 * d as f64;
            }
        }
        fluid.set_velocity(u);
        let m0 = fluid.momentum();
        for _ in 0..50 {
            fluid.step(0.002);
        }
        assert!(fluid.is_finite());
        let m = fluid.momentum();
        for d in 0..grid.dim() {
            assert!(
                (m[d] - m0[d]).abs() < 1e-13,
                "component {d}: {} -> {}",
                m0[d],
                m[d]
            );
        }
    }
}

#[test]
fn cui_taylor_green_and_abc_converge_at_second_order() {
    let (errors, checks) = verify::taylor_green_with(&[16, 32, 64], Advection::Cui);
    for c in &checks {
        assert!(c.pass, "{}: {} outside {}", c.name, c.measured, c.band());
    }
    assert!(errors[2] < errors[1] && errors[1] < errors[0]);
    let (_, checks) = verify::abc_flow_with(&[16, 32], Advection::Cui);
    for c in &checks {
        assert!(c.pass, "{}: {} outside {}", c.name, c.measured, c.band());
    }
}

#[test]
fn shear_layer_centred_is_noisy_and_both_make_the_spurious_braid_vortex_at_n_64() {
    let centred = shear_layer_run(64, Advection::Centred);
    let cui = shear_layer_run(64, Advection::Cui);
    assert!(centred.finite && cui.finite);
    // Grid-scale energy: the centred scheme's wiggles (measured 115x CUI's).
    assert!(
        centred.high_k_energy > 20.0 * cui.high_k_energy,
        "{centred:?} {cui:?}"
    );
    assert!(cui.high_k_energy < 1e-4, "{cui:?}");
    // A braid-centre peak as strong as the main vortex: the spurious vortex (a clean
    // braid is about half; N = 256 centred: 0.54).
    assert!(centred.braid_ratio > 1.2, "{centred:?}");
    assert!(cui.braid_ratio > 0.8, "{cui:?}");
}
