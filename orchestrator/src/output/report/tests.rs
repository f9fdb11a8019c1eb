//! The report's own checks: axis choice, the power-law fits, and a sweep's figure with the
//! gaps and marks of jobs without a value.

use super::axes::{axes, curve_keys, geometric};
use super::fit::{power_law_exponent, power_law_fit};
use super::sweep::sub_figure;
use crate::db::JobRow;
use crate::model::jobspec::JobSpec;

#[test]
fn power_law_exponent_of_a_square_root_is_a_half() {
    let pts: Vec<(f64, f64)> = (-2..=2)
        .map(|n| (2f64.powi(n), 3.0 * 2f64.powi(n).sqrt()))
        .collect();
    assert!((power_law_exponent(&pts).unwrap() - 0.5).abs() < 1e-12);
    assert!(geometric(&pts.iter().map(|p| p.0).collect::<Vec<_>>()));
    assert!(!geometric(&[0.25, 0.5, 0.75]));
}

fn job(params: serde_json::Value) -> JobRow {
    let labels = params.as_object().unwrap().clone();
    let spec = JobSpec {
        scene: "ch6".into(),
        mode: "turn".into(),
        cycles: 1.0,
        params,
        deps: Vec::new(),
    };
    JobRow {
        id: 0,
        key: spec.key(),
        sub: "s".into(),
        labels,
        state: "succeeded".into(),
        reason: None,
        spec,
        resolved: None,
        cost_estimate: 0.0,
        metrics: Vec::new(),
        attempts: 1,
        progress: None,
        heartbeat_age: None,
        series: None,
        slurm: None,
        provenance: None,
        dt_factor: 1.0,
    }
}

#[test]
fn a_key_zipped_with_x_names_no_curve_and_a_crossed_one_does() {
    use serde_json::json;
    // Zipped: the re-estimate setting follows the travel time (left out at default).
    let zipped = [
        job(json!({"wave_travel": 0.2, "reestimate_radius": 0.5})),
        job(json!({"wave_travel": 1.0})),
        job(json!({"wave_travel": 2.0})),
    ];
    let crossed = [
        job(json!({"wave_travel": 0.2, "re": 500.0})),
        job(json!({"wave_travel": 0.2, "re": 3333.3})),
        job(json!({"wave_travel": 1.0, "re": 500.0})),
        job(json!({"wave_travel": 1.0, "re": 3333.3})),
    ];
    for (jobs, want) in [(&zipped[..], 0), (&crossed[..], 1)] {
        let refs: Vec<&JobRow> = jobs.iter().collect();
        let axes = axes(&refs);
        assert_eq!(axes.len(), 2);
        assert_eq!(curve_keys(&refs, &axes[0].0, &axes[1..]).len(), want);
    }
}

/// A driven ch. 3 job at (f, force_scale) with its window speed, or none.
fn driven(f: f64, force: f64, state: &str, speed: Option<f64>) -> JobRow {
    let mut j = job(serde_json::json!({"f": f, "force_scale": force}));
    j.spec.scene = "ch3".into();
    j.spec.mode = "driven".into();
    j.state = state.into();
    j.metrics = speed
        .map(|v| vec![("window.mean_speed".to_string(), v, "physics".to_string())])
        .unwrap_or_default();
    j
}

#[test]
fn a_point_without_a_value_is_marked_and_breaks_its_curve_and_legends_sort_by_value() {
    let mut jobs = Vec::new();
    for force in [16.0, 2.0, 0.5] {
        for f in [0.5, 1.0, 1.5, 2.0] {
            let (state, v) = match (force, f) {
                (2.0, 1.0) => ("diverged", None),
                (0.5, 1.5) => ("succeeded", None),
                _ => ("succeeded", Some(f * force)),
            };
            jobs.push(driven(f, force, state, v));
        }
    }
    let refs: Vec<&JobRow> = jobs.iter().collect();
    let fig = sub_figure("t", "drive", &refs).unwrap();
    let speed = fig
        .charts
        .iter()
        .find(|c| c.title == "mean forward speed U")
        .unwrap();
    assert_eq!(speed.x_label, "f [1/s]");
    assert_eq!(speed.y_label, "mean forward speed U [L/s]");
    let labels: Vec<&str> = speed.series.iter().map(|s| s.label.as_str()).collect();
    assert_eq!(
        labels,
        [
            "F_Mag / F_Mag,ref = 0.5",
            "F_Mag / F_Mag,ref = 2",
            "F_Mag / F_Mag,ref = 16"
        ]
    );
    let mut marks = speed.marks.clone();
    marks.sort_by(|a, b| a.0.total_cmp(&b.0));
    assert_eq!(
        marks,
        [
            (1.0, "diverged".to_string()),
            (1.5, "undefined".to_string())
        ]
    );
    // The diverged point is a gap in its curve, not bridged from 0.5 to 1.5.
    let two = &speed.series[1].points;
    assert_eq!(two.len(), 4);
    assert!(two[1].0 == 1.0 && two[1].1.is_nan());
    assert!(fig.footer.iter().any(|l| l.contains("units: lengths in L")));
}

#[test]
fn a_power_law_is_reported_only_where_one_fits() {
    let straight: Vec<(f64, f64)> = (0..5)
        .map(|k| (2f64.powi(k), 3.0 * 2f64.powi(k).powf(0.5)))
        .collect();
    let (e, r2) = power_law_fit(&straight).unwrap();
    assert!((e - 0.5).abs() < 1e-12 && r2 > 0.999_999);
    let curved: Vec<(f64, f64)> = (0..5)
        .map(|k| (2f64.powi(k), 1.0 + (k as f64 - 2.0).powi(2)))
        .collect();
    assert!(power_law_fit(&curved).unwrap().1 < 0.98);
}
