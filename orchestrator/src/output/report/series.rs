//! The time-series figure of the swimming and turning 3D bell, one curve per job.

use super::axes::axes;
use super::footer::footer;
use super::values::{metric, param, read_series};
use crate::chart::{Chart, Figure, Series, Style};
use crate::db::JobRow;
use crate::model::number::fmt;

/// Central differences of `y(t)` (one-sided at the ends).
fn rate(t: &[f64], y: &[f64]) -> Vec<(f64, f64)> {
    let n = t.len().min(y.len());
    (0..n)
        .filter_map(|i| {
            let (a, b) = (i.saturating_sub(1), (i + 1).min(n - 1));
            (t[b] > t[a]).then(|| (t[i], (y[b] - y[a]) / (t[b] - t[a])))
        })
        .collect()
}

/// The curve name of a job: its swept values.
fn curve_label(j: &JobRow) -> String {
    let v: Vec<String> = axes(&[j])
        .iter()
        .filter_map(|(k, _)| param(j, k).map(|v| format!("{k}={}", fmt(v))))
        .collect();
    if v.is_empty() {
        j.key[..10].to_string()
    } else {
        v.join(", ")
    }
}

/// Time series of the 3D bell, one curve per job: apex displacement, mean margin radius
/// and forward speed against time, and distance per cycle (seed Figs. 4.9, 4.13, 4.17,
/// 4.20, 5.1); for turning, the offset angle and axis tilt too, and both at the end of
/// each cycle (Fig. 6.3 plots the offset angle; the tilt is the rotation of the axis).
pub(super) fn series_figure(study: &str, sub: &str, jobs: &[&JobRow]) -> Option<Figure> {
    let mode = jobs.first()?.spec.mode.clone();
    if mode != "swim" && mode != "turn" {
        return None;
    }
    let mut panels: Vec<(&str, &str, &str, Vec<Series>)> = vec![
        (
            "apex displacement",
            "t [s]",
            "z_apex(t) - z_apex(0) [L]",
            Vec::new(),
        ),
        ("mean margin radius", "t [s]", "R [L]", Vec::new()),
        ("forward speed", "t [s]", "dz_apex/dt [L/s]", Vec::new()),
        ("distance per cycle", "cycle", "U^P / f [L]", Vec::new()),
    ];
    if mode == "turn" {
        panels.push((
            "offset angle (Fig. 6.3)",
            "t [s]",
            "angle [deg]",
            Vec::new(),
        ));
        panels.push(("axis tilt", "t [s]", "tilt [deg]", Vec::new()));
        panels.push((
            "offset angle at cycle ends",
            "cycle",
            "angle [deg]",
            Vec::new(),
        ));
        panels.push(("axis tilt at cycle ends", "cycle", "tilt [deg]", Vec::new()));
    }
    let mut any = false;
    for j in jobs.iter().filter(|j| j.state == "succeeded") {
        let Some(cols) = j.series.as_deref().and_then(read_series) else {
            continue;
        };
        let (Some(t), Some(z), Some(r)) =
            (cols.get("t"), cols.get("apex_z"), cols.get("margin_radius"))
        else {
            continue;
        };
        any = true;
        let label = curve_label(j);
        let z0 = z.first().copied().unwrap_or(0.0);
        let line = |pts: Vec<(f64, f64)>| Series::new(label.clone(), pts, Style::Line);
        panels[0]
            .3
            .push(line(t.iter().zip(z).map(|(&a, &b)| (a, b - z0)).collect()));
        panels[1]
            .3
            .push(line(t.iter().zip(r).map(|(&a, &b)| (a, b)).collect()));
        panels[2].3.push(line(rate(t, z)));
        let f = param(j, "frequency").unwrap_or(1.0);
        let cycles = j.spec.cycles.round() as u32;
        let per_cycle = |what: &str, scale: f64| -> Vec<(f64, f64)> {
            (1..=cycles)
                .filter_map(|c| {
                    metric(j, &format!("cycle{c}.{what}")).map(|v| (c as f64, v * scale))
                })
                .collect()
        };
        panels[3].3.push(Series::new(
            label.clone(),
            per_cycle("mean_speed", 1.0 / f),
            Style::LinePoints,
        ));
        if mode == "turn" {
            for (i, col) in [(4, "offset_deg"), (5, "tilt_deg")] {
                if let Some(y) = cols.get(col) {
                    panels[i]
                        .3
                        .push(line(t.iter().zip(y).map(|(&a, &b)| (a, b)).collect()));
                }
            }
            for (i, what) in [(6, "offset_end_deg"), (7, "tilt_end_deg")] {
                panels[i].3.push(Series::new(
                    label.clone(),
                    per_cycle(what, 1.0),
                    Style::LinePoints,
                ));
            }
        }
    }
    if !any {
        return None;
    }
    let charts: Vec<Chart> = panels
        .into_iter()
        .map(|(title, x, y, series)| Chart {
            title: title.to_string(),
            x_label: x.to_string(),
            y_label: y.to_string(),
            log_x: false,
            log_y: false,
            series,
            vlines: Vec::new(),
            note: None,
            marks: Vec::new(),
        })
        .collect();
    Some(Figure {
        title: format!("{study} / {sub} ({mode}): time series"),
        cols: if charts.len() > 4 { 4 } else { 2 },
        charts,
        footer: footer(jobs, false),
    })
}
