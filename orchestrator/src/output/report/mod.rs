//! `jellybatch report [STUDY]`: per sub-study, a table in the terminal and charts (PNG and
//! SVG) of its metrics against its swept parameters, one curve per combination of the
//! other swept parameters, e.g. amplitude, speed, St⁻¹ and COT against driving frequency per
//! force magnitude (seed Figs. 3.6–3.8), or natural frequency against k_b with the fitted
//! power-law exponent (Fig. 3.3).

use crate::chart::{render, Chart, Figure, Series, Style};
use crate::db::{Db, JobRow};
use crate::model::metric::{self, plotted};
use crate::model::number::fmt;
use crate::model::quantity;
use serde_json::Value;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// `name` with `{last}` replaced by the job's last cycle.
fn metric_name(j: &JobRow, name: &str) -> String {
    metric::at_last_cycle(name, j.spec.cycles)
}

/// A physics metric of the job's accepted attempt. The cycle-mean turning rates of jobs
/// that ran before the solver reported them come from the stored series, through the
/// solver's own function.
fn metric(j: &JobRow, name: &str) -> Option<f64> {
    let name = metric_name(j, name);
    j.metric(&name, "physics")
        .or_else(|| series_metric(j, &name))
}

fn series_metric(j: &JobRow, name: &str) -> Option<f64> {
    let column = match name {
        "turn_rate_mean_deg" => "offset_deg",
        "tilt_rate_mean_deg" => "tilt_deg",
        _ => return None,
    };
    if j.state != "succeeded" {
        return None;
    }
    let cols = read_series(j.series.as_deref()?)?;
    let samples: Vec<(f64, f64)> = cols
        .get("t")?
        .iter()
        .copied()
        .zip(cols.get(column)?.iter().copied())
        .collect();
    solver::scenes::oblate_bell::cycle_mean_rate(
        &samples,
        j.spec.cycles.round() as usize,
        param(j, "frequency")?,
    )
}

fn param(j: &JobRow, key: &str) -> Option<f64> {
    j.param(key)
}

/// Whether an axis reads best on a log scale: a geometric ladder, or positive values that
/// span more than a decade and a quarter (Re = 500 … 16 000).
fn log_axis(xs: &[f64]) -> bool {
    let lo = xs.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = xs.iter().copied().fold(0.0, f64::max);
    geometric(xs) || (lo > 0.0 && hi / lo >= 20.0)
}

fn geometric(xs: &[f64]) -> bool {
    let mut v: Vec<f64> = xs.to_vec();
    v.sort_by(f64::total_cmp);
    v.dedup();
    if v.len() < 3 || v[0] <= 0.0 {
        return false;
    }
    let r = v[1] / v[0];
    r > 1.0 && v.windows(2).all(|w| ((w[1] / w[0]) / r - 1.0).abs() < 1e-6)
}

/// Least-squares slope of ln y against ln x.
pub fn power_law_exponent(points: &[(f64, f64)]) -> Option<f64> {
    let pts: Vec<(f64, f64)> = points
        .iter()
        .filter(|(x, y)| *x > 0.0 && *y > 0.0 && x.is_finite() && y.is_finite())
        .map(|(x, y)| (x.ln(), y.ln()))
        .collect();
    if pts.len() < 2 {
        return None;
    }
    let n = pts.len() as f64;
    let mx = pts.iter().map(|p| p.0).sum::<f64>() / n;
    let my = pts.iter().map(|p| p.1).sum::<f64>() / n;
    let sxx: f64 = pts.iter().map(|p| (p.0 - mx).powi(2)).sum();
    let sxy: f64 = pts.iter().map(|p| (p.0 - mx) * (p.1 - my)).sum();
    (sxx > 0.0).then(|| sxy / sxx)
}

/// The swept keys of a sub-study and, for each, its distinct numeric values.
fn axes(jobs: &[&JobRow]) -> Vec<(String, Vec<f64>)> {
    let mut keys: BTreeMap<String, Vec<f64>> = BTreeMap::new();
    for j in jobs {
        for k in j.labels.keys() {
            if let Some(x) = param(j, k) {
                let e = keys.entry(k.clone()).or_default();
                if !e.contains(&x) {
                    e.push(x);
                }
            }
        }
    }
    let mut v: Vec<(String, Vec<f64>)> = keys.into_iter().collect();
    // The axis with the most values goes on x; the rest name the curves.
    v.sort_by(|a, b| b.1.len().cmp(&a.1.len()).then(a.0.cmp(&b.0)));
    v
}

/// The swept keys that name a sub-study's curves: all but x and the keys swept together
/// with it (`combine = "zip"`), which take one value per x and so would split one curve
/// into points of their own.
fn curve_keys(jobs: &[&JobRow], xkey: &str, rest: &[(String, Vec<f64>)]) -> Vec<String> {
    rest.iter()
        .map(|a| a.0.clone())
        .filter(|k| !follows(jobs, xkey, k))
        .collect()
}

/// Whether `key` takes a single value (absent, at its default, counting as one) for each
/// value of `x` among the jobs.
fn follows(jobs: &[&JobRow], x: &str, key: &str) -> bool {
    let mut seen: Vec<(f64, Option<f64>)> = Vec::new();
    for j in jobs {
        let Some(xv) = param(j, x) else { continue };
        let kv = param(j, key);
        match seen.iter().find(|(a, _)| *a == xv) {
            Some((_, b)) if *b != kv => return false,
            Some(_) => {}
            None => seen.push((xv, kv)),
        }
    }
    true
}

/// `name [unit]`, or the name alone for a pure number.
fn with_unit(name: &str, unit: &str) -> String {
    if unit.is_empty() || unit == "1" {
        name.to_string()
    } else {
        format!("{name} [{unit}]")
    }
}

/// A parameter's symbol in the seed (`k_b / k_b,ref`, `Re`), or its key.
fn symbol(scene: &str, key: &str) -> String {
    quantity::parameter(scene, key)
        .map(|q| q.symbol)
        .filter(|s| !s.is_empty())
        .map_or_else(|| key.to_string(), str::to_string)
}

/// The x-axis text of a swept parameter: its symbol and unit (`f [1/s]`).
fn param_axis(scene: &str, key: &str) -> String {
    let unit = quantity::parameter(scene, key).map_or("", |q| q.unit);
    with_unit(&symbol(scene, key), unit)
}

/// The y-axis text of a plotted metric: its label and unit.
fn metric_axis(scene: &str, label: &str, name: &str, inverse: bool) -> String {
    let unit = quantity::metric(scene, name).map_or("", |q| q.unit);
    match (inverse, unit) {
        (true, "1") | (true, "") => label.to_string(),
        (true, u) => format!("{label} [1/({u})]"),
        (false, u) => with_unit(label, u),
    }
}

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

/// What a figure's numbers are, under its panels: the averaging window, the grid, the box,
/// the step and the units.
fn footer(jobs: &[&JobRow], marks: bool) -> Vec<String> {
    let distinct = |f: &dyn Fn(&JobRow) -> Option<String>| -> String {
        let mut v: Vec<String> = Vec::new();
        for j in jobs {
            if let Some(x) = f(j) {
                if !v.contains(&x) {
                    v.push(x);
                }
            }
        }
        v.join(" / ")
    };
    let mut parts = Vec::new();
    let window = distinct(&|j| {
        let a = j.metric("window.first_cycle", "physics")?;
        let b = j.metric("window.last_cycle", "physics")?;
        Some(format!("{a}-{b}"))
    });
    let mode = jobs.first().map(|j| j.spec.mode.as_str()).unwrap_or("");
    if !window.is_empty() {
        parts.push(format!("window: averages over cycles {window}"));
    } else if matches!(mode, "swim" | "turn") {
        let last = distinct(&|j| Some(format!("{}", j.spec.cycles.round())));
        parts.push(format!("last cycle: cycle {last}"));
    }
    let grid = distinct(&|j| param(j, "cells_per_length").map(|n| format!("L/{n}")));
    if !grid.is_empty() {
        parts.push(format!("grid h = {grid}"));
    }
    let boxes = distinct(&|j| {
        let d = j
            .resolved
            .as_ref()
            .unwrap_or(&j.spec)
            .params
            .get("domain")?;
        let v: Vec<String> = d
            .as_array()?
            .iter()
            .filter_map(|x| x.as_f64())
            .map(fmt)
            .collect();
        Some(format!("{} L", v.join(" x ")))
    });
    if !boxes.is_empty() {
        parts.push(format!("box {boxes}"));
    }
    let step = distinct(&|j| {
        let ps = &j.resolved.as_ref().unwrap_or(&j.spec).params;
        match ps.get("dt").and_then(Value::as_f64).filter(|dt| *dt > 0.0) {
            Some(dt) => Some(format!("dt = {}", fmt(dt))),
            None => Some(format!(
                "{} x the stable estimate{}",
                fmt(ps.get("dt_fraction").and_then(Value::as_f64).unwrap_or(1.0)),
                if ps.get("adaptive_dt").and_then(Value::as_bool) == Some(true) {
                    ", re-estimated"
                } else {
                    ""
                }
            )),
        }
    });
    parts.push(format!("step {step}"));
    let mut lines = vec![parts.join("  ·  ")];
    let mut units = "units: lengths in L, times in s (a cycle lasts 1/f), rho = 1".to_string();
    if marks {
        units.push_str(
            "  ·  x on the axis: a job without a value there (diverged, failed, undefined)",
        );
    }
    lines.push(units);
    lines
}

/// A power law fitted to `pts` in log–log: the exponent and R² of the line.
pub fn power_law_fit(points: &[(f64, f64)]) -> Option<(f64, f64)> {
    let pts: Vec<(f64, f64)> = points
        .iter()
        .filter(|(x, y)| *x > 0.0 && *y > 0.0 && x.is_finite() && y.is_finite())
        .map(|(x, y)| (x.ln(), y.ln()))
        .collect();
    let e = power_law_exponent(points)?;
    let n = pts.len() as f64;
    let mx = pts.iter().map(|p| p.0).sum::<f64>() / n;
    let my = pts.iter().map(|p| p.1).sum::<f64>() / n;
    let ss_tot: f64 = pts.iter().map(|p| (p.1 - my).powi(2)).sum();
    let ss_res: f64 = pts
        .iter()
        .map(|p| (p.1 - (my + e * (p.0 - mx))).powi(2))
        .sum();
    let r2 = if ss_tot > 0.0 {
        1.0 - ss_res / ss_tot
    } else {
        1.0
    };
    Some((e, r2))
}

/// Builds the figure of one sub-study (None if it has nothing to draw).
fn sub_figure(study: &str, sub: &str, jobs: &[&JobRow]) -> Option<Figure> {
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
fn per_pulse_figure(study: &str, sub: &str, jobs: &[&JobRow]) -> Option<Figure> {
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

/// A job's time series (`series.csv`) as named columns.
fn read_series(path: &std::path::Path) -> Option<BTreeMap<String, Vec<f64>>> {
    let mut r = csv::Reader::from_path(path).ok()?;
    let names: Vec<String> = r.headers().ok()?.iter().map(str::to_string).collect();
    let mut cols: Vec<Vec<f64>> = vec![Vec::new(); names.len()];
    for rec in r.records() {
        for (c, v) in cols.iter_mut().zip(rec.ok()?.iter()) {
            c.push(v.parse().ok()?);
        }
    }
    Some(names.into_iter().zip(cols).collect())
}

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
fn series_figure(study: &str, sub: &str, jobs: &[&JobRow]) -> Option<Figure> {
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

/// A table row's cells and the reason of a job that did not succeed.
type TableRow = (Vec<String>, Option<String>);

/// A sub-study's table: key, swept values, state, the plotted metrics; and per row the
/// reason of a job that did not succeed.
fn table(jobs: &[&JobRow]) -> Option<(Vec<String>, Vec<TableRow>)> {
    let first = jobs.first()?;
    let keys: Vec<String> = axes(jobs).into_iter().map(|a| a.0).collect();
    let metrics = plotted(&first.spec.mode);
    let mut header: Vec<String> = vec!["key".into()];
    header.extend(keys.iter().cloned());
    header.push("state".into());
    header.extend(
        metrics
            .iter()
            .map(|m| metric_name(first, m.name).replace(".", " ")),
    );
    let mut rows = Vec::new();
    for j in jobs {
        let mut row: Vec<String> = vec![j.key[..10].to_string()];
        for k in &keys {
            // A parameter at its default is left out of the job's JSON (so that adding
            // an option kept old jobs' keys): say so rather than leave the cell blank.
            row.push(param(j, k).map(fmt).unwrap_or_else(|| "default".into()));
        }
        row.push(j.state.clone());
        for m in metrics {
            row.push(match (j.state.as_str(), metric(j, m.name)) {
                ("succeeded", Some(v)) => fmt(v),
                ("succeeded", None) => "-".into(),
                _ => String::new(),
            });
        }
        let reason = match (j.state == "succeeded", &j.reason) {
            (false, Some(r)) => {
                // A queued or running job's reason is that of the attempt it is retrying.
                let earlier = matches!(j.state.as_str(), "queued" | "running");
                let what = if earlier { "earlier attempt: " } else { "" };
                Some(format!("{what}{r}"))
            }
            _ => None,
        };
        rows.push((row, reason));
    }
    Some((header, rows))
}

fn print_table(sub: &str, jobs: &[&JobRow]) {
    let Some((header, rows)) = table(jobs) else {
        return;
    };
    println!("  {sub} ({}, {} jobs)", jobs[0].spec.mode, jobs.len());
    let widths: Vec<usize> = header.iter().map(|h| h.len().max(10) + 2).collect();
    let line = |cells: &[String]| -> String {
        cells
            .iter()
            .zip(&widths)
            .map(|(c, w)| format!("{c:>w$}"))
            .collect()
    };
    println!("    {}", line(&header));
    for (row, reason) in &rows {
        println!("    {}", line(row));
        if let Some(r) = reason {
            println!("{:>18}{r}", "");
        }
    }
}

/// Prints a ladder's table: per rung its setting, cost, metric values and errors.
pub fn print_ladder(e: &crate::analysis::ladder::Evaluated) {
    for line in ladder_lines(e) {
        println!("{line}");
    }
}

/// A ladder's table as lines: per rung its setting, cost, metric values and errors.
pub fn ladder_lines(e: &crate::analysis::ladder::Evaluated) -> Vec<String> {
    let mut out = Vec::new();
    let l = &e.spec;
    out.push(format!(
        "  ladder over {} in `{}` (finest: {}), tolerance {} %",
        l.by,
        l.sub,
        l.finest,
        fmt(100.0 * l.tolerance)
    ));
    for (m, name) in l.metrics.iter().enumerate() {
        out.push(format!("    {name}:"));
        for (i, r) in e.rungs.iter().enumerate() {
            let mark = if e.recommended == Some(i) {
                "  <- recommended"
            } else {
                ""
            };
            let v = r.values[m].map(fmt).unwrap_or_else(|| "-".into());
            let err = r.errors[m]
                .map(|x| format!("{:.1} %", 100.0 * x))
                .unwrap_or_else(|| "-".into());
            let cost = r
                .cost_seconds
                .map(|w| format!("{w:.0} s"))
                .unwrap_or_else(|| "-".into());
            let state = if r.state == "succeeded" {
                String::new()
            } else {
                format!("  ({})", r.state)
            };
            out.push(format!(
                "      {}={:<8} value {v:>12}  error vs finest {err:>8}  cost {cost:>8}{mark}{state}",
                l.by,
                r.label()
            ));
        }
        // The cheapest rung that this metric alone would accept.
        let one: Vec<crate::analysis::ladder::Rung> = e
            .rungs
            .iter()
            .map(|r| crate::analysis::ladder::Rung {
                errors: vec![r.errors[m]],
                values: vec![r.values[m]],
                ..r.clone()
            })
            .collect();
        let alone = crate::analysis::ladder::recommend(&one, l.tolerance)
            .filter(|&i| i + 1 < e.rungs.len())
            .and_then(|i| Some((e.rungs[i].cost_seconds?, &e.rungs[i])));
        if let Some((w, r)) = alone {
            let finest = e.rungs.last().and_then(|f| f.cost_seconds).unwrap_or(w);
            out.push(format!(
                "      alone, this metric accepts {}={} ({:.1} % at 1/{:.1} of the finest rung's cost)",
                l.by,
                r.label(),
                100.0 * r.errors[m].unwrap_or(0.0),
                finest / w.max(1e-9)
            ));
        }
        if let Some(rich) = &e.richardson[m] {
            out.push(format!(
                "      Richardson: order {:.2}, extrapolated {}, finest rung's error {:.1} %",
                rich.order,
                fmt(rich.value),
                100.0 * rich.finest_error
            ));
        }
    }
    out
}

/// The error-vs-cost chart of a ladder: one curve per metric (relative error against the
/// finest rung, log–log over the cost in seconds of one core), the tolerance as a line,
/// the recommended rung's cost as a dashed marker.
fn ladder_figure(study: &str, e: &crate::analysis::ladder::Evaluated) -> Option<Figure> {
    let l = &e.spec;
    let mut series = Vec::new();
    let mut xs: Vec<f64> = Vec::new();
    for (m, name) in l.metrics.iter().enumerate() {
        let pts: Vec<(f64, f64)> = e
            .rungs
            .iter()
            .filter_map(|r| Some((r.cost_seconds?, r.errors[m]?)))
            .filter(|(w, err)| *w > 0.0 && *err > 0.0)
            .collect();
        xs.extend(pts.iter().map(|p| p.0));
        series.push(Series::new(name.clone(), pts, Style::LinePoints));
        if let (Some(rich), Some(last)) = (&e.richardson[m], e.rungs.last()) {
            if let Some(w) = last.cost_seconds {
                if rich.finest_error > 0.0 {
                    series.push(Series::new(
                        format!("{name}: finest vs Richardson"),
                        vec![(w, rich.finest_error)],
                        Style::Points,
                    ));
                }
            }
        }
    }
    if xs.is_empty() {
        return None;
    }
    let lo = xs.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = xs.iter().copied().fold(0.0, f64::max);
    series.push(Series::new(
        format!("tolerance {} %", fmt(100.0 * l.tolerance)),
        vec![(lo * 0.8, l.tolerance), (hi * 1.25, l.tolerance)],
        Style::Line,
    ));
    let vlines = e
        .recommended
        .and_then(|i| {
            let r = &e.rungs[i];
            Some((
                r.cost_seconds?,
                format!("recommended {}={}", l.by, r.label()),
            ))
        })
        .into_iter()
        .collect();
    let labels: Vec<String> = e
        .rungs
        .iter()
        .map(|r| {
            format!(
                "{}={}: {}",
                l.by,
                r.label(),
                r.cost_seconds
                    .map(|w| format!("{w:.0} s"))
                    .unwrap_or_default()
            )
        })
        .collect();
    Some(Figure {
        title: format!("{study}: error vs cost over {} (sub-study {})", l.by, l.sub),
        cols: 1,
        charts: vec![Chart {
            title: "relative error against the finest rung".into(),
            x_label: "cost, seconds of one core".into(),
            y_label: "relative error".into(),
            log_x: true,
            log_y: true,
            series,
            vlines,
            // One rung a line: five rungs with array settings overflow a single one.
            note: Some(labels.join("\n")),
            marks: Vec::new(),
        }],
        footer: vec![format!(
            "cost: seconds of one core of each rung's accepted attempt; error: |value / finest - 1| of each metric; tolerance {} %",
            fmt(100.0 * l.tolerance)
        )],
    })
}

/// What `recommend` says about a ladder: the rung to adopt, its worst error and its cost
/// against the finest rung, as a line to put in a study's `[base]`.
pub fn recommendation(e: &crate::analysis::ladder::Evaluated) -> String {
    let l = &e.spec;
    let Some(i) = e.recommended else {
        return format!(
            "  no recommendation: the finest rung of `{}` has not succeeded with every metric",
            l.sub
        );
    };
    let r = &e.rungs[i];
    let finest = e.rungs.last().expect("a rung");
    let worst = r.errors.iter().flatten().copied().fold(0.0, f64::max);
    let cost = match (r.cost_seconds, finest.cost_seconds) {
        (Some(a), Some(b)) if i + 1 < e.rungs.len() && a > 0.0 => {
            format!(
                " at 1/{:.1} of the finest rung's cost ({a:.0} s vs {b:.0} s)",
                b / a
            )
        }
        _ => String::new(),
    };
    let what = if i + 1 == e.rungs.len() {
        format!(
            "no cheaper rung is within {} %: keep the finest",
            fmt(100.0 * l.tolerance)
        )
    } else {
        format!("{:.1} % worst error{cost}", 100.0 * worst)
    };
    format!("  recommended: {} = {}   # {what}", l.by, r.setting)
}

/// The ladders of a study, evaluated.
pub fn ladders(db: &Db, study: &str) -> Result<Vec<crate::analysis::ladder::Evaluated>, String> {
    let row = db.study(study).map_err(|e| e.to_string())?;
    let specs = crate::study::analyses::ladders_of(&row.text)?;
    let jobs = db.jobs_of(study).map_err(|e| e.to_string())?;
    specs
        .iter()
        .map(|l| crate::analysis::ladder::evaluate(l, &jobs))
        .collect()
}

/// The provenance of a study's results: which code versions, builds and hosts made its
/// accepted results, with counts.
fn provenance_line(jobs: &[JobRow]) -> String {
    let mut by: BTreeMap<String, usize> = BTreeMap::new();
    let mut seen = std::collections::HashSet::new();
    for j in jobs.iter().filter(|j| seen.insert(j.id)) {
        if let Some(p) = &j.provenance {
            let v = if p.code_version.is_empty() {
                "a version not recorded".to_string()
            } else {
                p.code_version.clone()
            };
            *by.entry(format!("code {v} ({}) on {}", p.build_profile, p.host))
                .or_default() += 1;
        }
    }
    if by.is_empty() {
        return "no results yet".into();
    }
    let parts: Vec<String> = by
        .iter()
        .map(|(k, n)| format!("{n} results by {k}"))
        .collect();
    let mixed = if by.len() > 1 {
        " (mixed: compare with care)"
    } else {
        ""
    };
    format!("{}{mixed}", parts.join("; "))
}

/// Writes the report of one study (or all) and prints its tables; returns the chart files.
/// With `html`, also one self-contained page, `<study>.html` (`report.html` for all),
/// in `out`, which is the last file returned.
pub fn run(db: &Db, study: Option<&str>, out: &Path, html: bool) -> Result<Vec<PathBuf>, String> {
    use crate::output::html::{Block, Page};
    let studies = match study {
        Some(s) => vec![db.study(s).map_err(|e| e.to_string())?],
        None => db.studies().map_err(|e| e.to_string())?,
    };
    let mut page = Page {
        title: match study {
            Some(s) => format!("jellybatch report: {s}"),
            None => "jellybatch report".into(),
        },
        blocks: vec![Block::Para(format!(
            "Units: {}. Made by jellybatch {} ({}, {} build) from {}.",
            crate::model::quantity::UNIT_SYSTEM,
            env!("CARGO_PKG_VERSION"),
            crate::platform::provenance::CODE_VERSION,
            crate::platform::provenance::BUILD_PROFILE,
            db_name(db)
        ))],
    };
    let mut files = Vec::new();
    for s in &studies {
        let jobs = db.jobs_of(&s.name).map_err(|e| e.to_string())?;
        println!("{} ({}): {}", s.name, s.scene, s.description);
        let prov = provenance_line(&jobs);
        println!("  provenance: {prov}");
        page.blocks.push(Block::Heading(2, s.name.clone()));
        page.blocks.push(Block::Para(format!(
            "{} (scene {}, from {}).",
            s.description, s.scene, s.path
        )));
        page.blocks
            .push(Block::Para(format!("Provenance: {prov}.")));
        let mut subs: Vec<String> = Vec::new();
        for j in &jobs {
            if !subs.contains(&j.sub) {
                subs.push(j.sub.clone());
            }
        }
        for sub in &subs {
            let these: Vec<&JobRow> = jobs.iter().filter(|j| &j.sub == sub).collect();
            print_table(sub, &these);
            page.blocks.push(Block::Heading(
                3,
                format!(
                    "{} / {sub} ({}, {} jobs)",
                    s.name,
                    these[0].spec.mode,
                    these.len()
                ),
            ));
            if let Some((mut header, rows)) = table(&these) {
                header.push("reason".into());
                page.blocks.push(Block::Table {
                    header,
                    rows: rows
                        .into_iter()
                        .map(|(mut r, why)| {
                            r.push(why.unwrap_or_default());
                            r
                        })
                        .collect(),
                });
            }
            let figs = [
                sub_figure(&s.name, sub, &these).map(|f| (f, format!("{}-{sub}", s.name))),
                per_pulse_figure(&s.name, sub, &these)
                    .map(|f| (f, format!("{}-{sub}-per-pulse", s.name))),
                series_figure(&s.name, sub, &these)
                    .map(|f| (f, format!("{}-{sub}-series", s.name))),
            ];
            for (fig, stem) in figs.into_iter().flatten() {
                let (png, svg) = render(&fig, &out.join(&stem)).map_err(|e| e.to_string())?;
                println!("    chart: {} (and .svg)", png.display());
                page.blocks.push(Block::Figure {
                    svg: svg.clone(),
                    caption: fig.title.clone(),
                });
                files.push(png);
                files.push(svg);
            }
        }
        for (i, spec) in crate::study::analyses::maps_of(&s.text)?.iter().enumerate() {
            let map = crate::analysis::stability::evaluate(spec, &jobs);
            let mut lines = vec![format!(
                "  stability map of `{}`: {} against {} ({} finished jobs)",
                spec.sub,
                spec.y,
                spec.x,
                map.points.len()
            )];
            for b in &map.boundaries {
                let f = |v: Option<f64>| v.map(fmt).unwrap_or_else(|| "-".into());
                lines.push(format!(
                    "    {}={:<8} largest stable {:>6}  smallest diverged {:>6}  (x the estimate)",
                    spec.x,
                    fmt(b.x),
                    f(b.stable),
                    f(b.diverged)
                ));
            }
            for (x, y, kind, t) in map.points.iter().filter(|p| p.2 != "stable") {
                let at = t.map(|t| format!(" at t = {}", fmt(t))).unwrap_or_default();
                lines.push(format!(
                    "      {}={} {}={}: {kind}{at}",
                    spec.x,
                    fmt(*x),
                    spec.y,
                    fmt(*y)
                ));
            }
            for l in &lines {
                println!("{l}");
            }
            let title = format!("{}: stability of `{}`", s.name, spec.sub);
            let chart = map.chart(&title);
            let stem = out.join(format!("{}-stability{}-{}", s.name, i + 1, spec.x));
            let (png, svg) = crate::chart::render_map(&chart, &stem).map_err(|e| e.to_string())?;
            println!("    chart: {} (and .svg)", png.display());
            page.blocks.push(Block::Heading(3, title.clone()));
            page.blocks.push(Block::Pre(lines));
            page.blocks.push(Block::Figure {
                svg: svg.clone(),
                caption: title,
            });
            files.push(png);
            files.push(svg);
        }
        for (i, e) in ladders(db, &s.name)?.iter().enumerate() {
            let mut lines = ladder_lines(e);
            lines.push(recommendation(e));
            for l in &lines[..lines.len() - 1] {
                println!("{l}");
            }
            page.blocks.push(Block::Heading(
                3,
                format!("{}: ladder over {} (`{}`)", s.name, e.spec.by, e.spec.sub),
            ));
            page.blocks.push(Block::Pre(lines));
            if let Some(fig) = ladder_figure(&s.name, e) {
                let stem = out.join(format!("{}-ladder{}-{}", s.name, i + 1, e.spec.by));
                let (png, svg) = render(&fig, &stem).map_err(|e| e.to_string())?;
                println!("    chart: {} (and .svg)", png.display());
                page.blocks.push(Block::Figure {
                    svg: svg.clone(),
                    caption: fig.title.clone(),
                });
                files.push(png);
                files.push(svg);
            }
        }
    }
    if html {
        let name = study.map_or("report".to_string(), str::to_string);
        let path = out.join(format!("{name}.html"));
        let text = page.render()?;
        solver::checkpoint::write_atomically(&path, text.as_bytes())
            .map_err(|e| format!("{}: {e}", path.display()))?;
        println!("page: {}", path.display());
        files.push(path);
    }
    Ok(files)
}

/// The database's path, for the page's header (absolute where it can be).
fn db_name(db: &Db) -> String {
    std::fs::canonicalize(db.path())
        .unwrap_or_else(|_| db.path().to_path_buf())
        .display()
        .to_string()
}

#[cfg(test)]
mod tests {
    use super::*;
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
}
