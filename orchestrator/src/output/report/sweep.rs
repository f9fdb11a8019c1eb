//! The figures of a sweep: each plotted metric against the swept parameter, one curve per
//! combination of the others, and the driven scenes' values per pulse cycle.

use super::axes::{axes, curve_keys, log_axis, metric_axis, param_axis, symbol};
use super::fit::power_law_fit;
use super::footer::footer;
use super::values::{metric, metric_name, param};
use crate::chart::{Chart, Figure, Series, Style};
use crate::db::JobRow;
use crate::model::metric::plotted;
use crate::model::number::fmt;
use serde_json::Value;

/// The curves of one chart: label, the values that name it (for a numeric sort), points.
type Curves = Vec<(Vec<f64>, String, Vec<(f64, f64)>)>;

/// Adds a point to the curve of a job named by `others`' values (created on first use).
fn add_point(curves: &mut Curves, scene: &str, j: &JobRow, others: &[String], p: (f64, f64)) {
    let values: Vec<f64> = others
        .iter()
        .map(|k| param(j, k).unwrap_or(f64::NAN))
        .collect();
    let label: Vec<String> = others
        .iter()
        .filter_map(|k| param(j, k).map(|v| format!("{} = {}", symbol(scene, k), fmt(v))))
        .collect();
    let label = label.join(", ");
    match curves.iter_mut().find(|c| c.1 == label) {
        Some(c) => c.2.push(p),
        None => curves.push((values, label, vec![p])),
    }
}

/// Curves as series, sorted by the values that name them (0.5, 1, 2, 16 — not as text),
/// each by x; a point with no value (NaN) breaks its line.
fn sorted_series(mut curves: Curves, style: Style) -> Vec<Series> {
    curves.sort_by(|a, b| {
        a.0.iter()
            .zip(&b.0)
            .map(|(x, y)| x.total_cmp(y))
            .find(|o| o.is_ne())
            .unwrap_or(std::cmp::Ordering::Equal)
    });
    curves
        .into_iter()
        .map(|(_, label, mut pts)| {
            pts.sort_by(|a, b| a.0.total_cmp(&b.0));
            Series {
                label,
                points: pts,
                style,
            }
        })
        .collect()
}

/// Why a job has no value of a metric at its x (None: it has one, or it is not done).
fn missing(j: &JobRow, value: Option<f64>) -> Option<String> {
    match j.state.as_str() {
        "succeeded" if value.is_none() => Some("undefined".into()),
        "diverged" | "failed" | "dep_failed" => Some(j.state.replace('_', " ")),
        _ => None,
    }
}

/// The curves of one chart, the value of each job at its `xkey` by `value`, and the marks
/// of the jobs without one: such a job puts a NaN into its curve, which breaks there
/// rather than bridging the gap.
fn points(
    jobs: &[&JobRow],
    scene: &str,
    xkey: &str,
    others: &[String],
    value: impl Fn(&JobRow) -> Option<f64>,
) -> (Curves, Vec<(f64, String)>) {
    let mut curves: Curves = Vec::new();
    let mut marks = Vec::new();
    for j in jobs {
        let Some(x) = param(j, xkey) else { continue };
        let y = value(j);
        if let Some(why) = missing(j, y) {
            add_point(&mut curves, scene, j, others, (x, f64::NAN));
            marks.push((x, why));
        } else if let (Some(y), "succeeded") = (y, j.state.as_str()) {
            add_point(&mut curves, scene, j, others, (x, y));
        }
    }
    (curves, marks)
}

/// Builds the figure of one sub-study (None if it has nothing to draw).
pub(super) fn sub_figure(study: &str, sub: &str, jobs: &[&JobRow]) -> Option<Figure> {
    let mode = jobs.first()?.spec.mode.clone();
    let scene = jobs.first()?.spec.scene.clone();
    let axes = axes(jobs);
    let (xkey, xs) = axes.first().filter(|a| a.1.len() >= 2)?.clone();
    let log_x = log_axis(&xs);
    let others = curve_keys(jobs, &xkey, &axes[1..]);
    // A dependent value on the x axis (e.g. the measured natural frequency) gets a
    // marker, from the jobs whose dependency delivered one (a dep_failed job keeps the
    // default). Many (one per curve) are labelled once.
    let mut vlines: Vec<(f64, String)> = Vec::new();
    for j in jobs
        .iter()
        .filter(|j| j.state != "dep_failed" && j.resolved.is_some())
    {
        if let Some(Value::String(s)) = j.labels.get(&xkey) {
            if let Some(x) = param(j, &xkey) {
                if !vlines.iter().any(|(v, _)| *v == x) {
                    vlines.push((x, s.rsplit('.').next().unwrap_or(s).replace('_', " ")));
                }
            }
        }
    }
    if vlines.len() > 2 {
        for (k, v) in vlines.iter_mut().enumerate() {
            v.1 = if k == 0 {
                format!("{} (one per curve)", v.1)
            } else {
                String::new()
            };
        }
    }
    let mut charts = Vec::new();
    let mut any_marks = false;
    for m in plotted(&mode) {
        let (curves, marks) = points(jobs, &scene, &xkey, &others, |j| {
            metric(j, m.name)
                .map(|y| if m.inverse { 1.0 / y } else { y })
                .filter(|y| y.is_finite())
        });
        any_marks |= !marks.is_empty();
        let series = sorted_series(curves, Style::LinePoints);
        let mut note = None;
        if log_x && m.name == "vibration.natural_frequency" {
            let fits: Vec<String> = series
                .iter()
                .filter_map(|s| power_law_fit(&s.points))
                .map(|(e, r2)| {
                    if r2 >= 0.98 {
                        format!("fitted exponent {e:.3} (R² {r2:.3})")
                    } else {
                        format!("not a power law (R² {r2:.2} of a log-log line)")
                    }
                })
                .collect();
            if !fits.is_empty() {
                note = Some(fits.join("\n"));
            }
        }
        let ys: Vec<f64> = series
            .iter()
            .flat_map(|s| s.points.iter().map(|p| p.1))
            .filter(|y| y.is_finite())
            .collect();
        charts.push(Chart {
            title: m.label.to_string(),
            x_label: param_axis(&scene, &xkey),
            y_label: metric_axis(&scene, m.label, &metric_name(jobs[0], m.name), m.inverse),
            log_x,
            // COT spans decades where a bell barely moves: a log axis keeps the rest
            // readable, if every value is positive (else the non-positive would vanish).
            log_y: (log_x && m.name == "vibration.natural_frequency")
                || (m.spans_decades
                    && !ys.is_empty()
                    && ys.iter().all(|y| *y > 0.0)
                    && log_axis(&ys)),
            series,
            vlines: vlines.clone(),
            note,
            marks,
        });
    }
    Some(Figure {
        title: format!("{study} / {sub} ({mode})"),
        cols: 2.min(charts.len()).max(1),
        charts,
        footer: footer(jobs, any_marks),
    })
}

/// A figure per pulse cycle P of a driven sub-study: speed against the swept parameter at
/// P = 5, 10, 15, 20, 25 (those the runs reached), as the seed's Figs. 3.6–3.8 do.
pub(super) fn per_pulse_figure(study: &str, sub: &str, jobs: &[&JobRow]) -> Option<Figure> {
    let first = jobs.first()?;
    if first.spec.mode != "driven" {
        return None;
    }
    let scene = first.spec.scene.clone();
    let axes = axes(jobs);
    let (xkey, xs) = axes.first().filter(|a| a.1.len() >= 2)?.clone();
    let others = curve_keys(jobs, &xkey, &axes[1..]);
    let max_cycle = jobs.iter().map(|j| j.spec.cycles).fold(0.0, f64::max) as u32;
    let pulses: Vec<u32> = [5, 10, 15, 20, 25]
        .into_iter()
        .filter(|p| *p <= max_cycle)
        .collect();
    if pulses.len() < 2 {
        return None;
    }
    let mut charts = Vec::new();
    let mut any_marks = false;
    for (what, label) in [
        ("amplitude", "amplitude D_s^P"),
        ("mean_speed", "speed U^P"),
        ("inverse_strouhal", "inverse Strouhal 1/St"),
    ] {
        for &p in &pulses {
            let name = format!("cycle{p}.{what}");
            let (curves, marks) = points(jobs, &scene, &xkey, &others, |j| metric(j, &name));
            any_marks |= !marks.is_empty();
            charts.push(Chart {
                title: format!("{label}, P = {p}"),
                x_label: param_axis(&scene, &xkey),
                y_label: metric_axis(&scene, label, &name, false),
                log_x: log_axis(&xs),
                log_y: false,
                series: sorted_series(curves, Style::LinePoints),
                vlines: Vec::new(),
                note: None,
                marks,
            });
        }
    }
    Some(Figure {
        title: format!("{study} / {sub}: per pulse cycle"),
        cols: pulses.len(),
        charts,
        footer: footer(jobs, any_marks),
    })
}
