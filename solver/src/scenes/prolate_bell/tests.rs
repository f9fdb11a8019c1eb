//! The bell's geometry, its drive and its overrides, checked without running the fluid.

use super::geometry::width;
use super::{Mode, ProlateBell};

#[test]
fn geometry_is_symmetric_uniform_and_on_the_ellipse() {
    let p = ProlateBell {
        cells_per_length: 32,
        ..Default::default()
    };
    let g = p.geometry(Mode::FreeVibration);
    let m = g.apex;
    let c = [p.center[0] * p.domain[0], p.center[1] * p.domain[1]];
    for i in 0..=2 * m {
        let (a, b) = (g.preferred[i], g.preferred[g.mirror(i)]);
        assert!((a[0] + b[0] - 2.0 * c[0]).abs() < 1e-12 && (a[1] - b[1]).abs() < 1e-12);
        let r = ((a[0] - c[0]) / p.a).powi(2) + ((a[1] - c[1]) / p.b).powi(2);
        assert!((r - 1.0).abs() < 1e-12, "marker {i} off the ellipse: {r}");
        let s = g.start[i];
        let r = ((s[0] - c[0]) / (0.9 * p.a)).powi(2) + ((s[1] - c[1]) / p.b).powi(2);
        assert!(
            (r - 1.0).abs() < 1e-12,
            "start marker {i} off the squeezed ellipse"
        );
    }
    let gaps: Vec<f64> = (0..2 * m).map(|i| width(&g.preferred, i, i + 1)).collect();
    let (lo, hi) = gaps
        .iter()
        .fold((f64::MAX, 0.0f64), |(l, h), &v| (l.min(v), h.max(v)));
    // Chords of equal arcs differ only by the curvature's second-order effect.
    assert!((hi - lo) / g.ds < 1e-3, "spacing {lo}..{hi}");
    assert!((g.ds - 0.5 * p.h()).abs() / g.ds < 0.05);
    // The widest pair sits at the equator, the lowest marker at y_c − d.
    assert!((g.preferred[g.widest][1] - c[1]).abs() < g.ds);
    assert!((g.preferred[0][1] - (c[1] - p.d)).abs() < 1e-12);
    let w = width(&g.start, g.widest, g.mirror(g.widest));
    assert!((w - 0.9).abs() < 2e-3, "squeezed diameter {w}");
}

#[test]
fn drive_force_is_equal_and_opposite_and_contracts() {
    let p = ProlateBell {
        cells_per_length: 32,
        ..Default::default()
    };
    let g = p.geometry(Mode::Driven);
    let model = p.model(&g, Mode::Driven);
    let t = 0.25 / p.f;
    let mut f = vec![[0.0; 2]; g.preferred.len()];
    model.total_forces(t, &g.preferred, &mut f);
    let net = f.iter().fold([0.0, 0.0], |s, v| [s[0] + v[0], s[1] + v[1]]);
    let scale = p.force_density() * g.ds;
    assert!(net[0].abs() < 1e-12 * scale && net[1].abs() < 1e-12 * scale);
    // At the peak of the sine the left margin is pushed right, toward the axis.
    assert!(f[0][0] > 0.9 * scale && f[g.mirror(0)][0] < -0.9 * scale);
    assert!(
        f[g.driven + 2][0].abs() < 1e-9,
        "undriven marker has a force"
    );
}

#[test]
fn overrides_reach_the_model() {
    let p = ProlateBell::default()
        .with_overrides(&[
            ("kb_scale".into(), "4".into()),
            ("table_reading".into(), "per_length".into()),
        ])
        .unwrap();
    assert!((p.k_b() - 4.0 * 0.0528 * 0.86f64.powi(2)).abs() < 1e-12);
    let e = ProlateBell::default()
        .with_overrides(&[("kb".into(), "4".into())])
        .unwrap_err();
    assert!(e.to_string().contains("unknown parameter `kb`"));
    let e = ProlateBell::default()
        .with_overrides(&[("mu_scale".into(), "-1".into())])
        .unwrap_err();
    assert!(e.to_string().contains("mu_scale"), "{e}");
}
