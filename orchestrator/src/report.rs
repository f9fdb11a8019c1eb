//! `jellybatch report [STUDY]`: per sub-study, a table in the terminal and charts (PNG and
//! SVG) of its metrics against its swept parameters, one curve per combination of the
//! other swept parameters, e.g. amplitude, speed, St⁻¹ and COT against driving frequency per
//! force magnitude (seed Figs. 3.6–3.8), or natural frequency against k_b with the fitted
//! power-law exponent (Fig. 3.3).

use crate::chart::{render, Chart, Figure, Series, Style};
use crate::db::{Db, JobRow};
use serde_json::Value;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// A metric drawn in a report: its name in the database, axis label, and whether it is
/// the reciprocal of the stored value.
struct Plotted {
    name: &'static str,
    label: &'static str,
    inverse: bool,
}

fn plotted(mode: &str) -> &'static [Plotted] {
    match mode {
        "free-vibration" => &[
            Plotted {
                name: "vibration.natural_frequency",
                label: "natural frequency",
                inverse: false,
            },
            Plotted {
                name: "vibration.amplitude_ratio",
                label: "amplitude ratio (2nd/1st swing)",
                inverse: false,
            },
        ],
        _ => &[
            Plotted {
                name: "window.amplitude",
                label: "max amplitude D_s",
                inverse: false,
            },
            Plotted {
                name: "window.mean_speed",
                label: "mean forward speed U",
                inverse: false,
            },
            Plotted {
                name: "window.strouhal",
                label: "inverse Strouhal 1/St",
                inverse: true,
            },
            Plotted {
                name: "window.cot",
                label: "cost of transport",
                inverse: false,
            },
        ],
    }
}

fn metric(j: &JobRow, name: &str) -> Option<f64> {
    j.metrics
        .iter()
        .find(|(n, _, k)| n == name && k == "physics")
        .map(|m| m.1)
}

fn param(j: &JobRow, key: &str) -> Option<f64> {
    j.resolved
        .as_ref()
        .unwrap_or(&j.spec)
        .params
        .get(key)
        .and_then(Value::as_f64)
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

fn fmt(x: f64) -> String {
    if x == 0.0 || (1e-3..1e4).contains(&x.abs()) {
        let s = format!("{x:.4}");
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    } else {
        format!("{x:.3e}")
    }
}

/// Builds the figure of one sub-study (None if it has nothing to draw).
fn sub_figure(study: &str, sub: &str, jobs: &[&JobRow]) -> Option<Figure> {
    let mode = jobs.first()?.spec.mode.clone();
    let axes = axes(jobs);
    let (xkey, xs) = axes.first().filter(|a| a.1.len() >= 2)?.clone();
    let log_x = geometric(&xs);
    let others: Vec<String> = axes[1..].iter().map(|a| a.0.clone()).collect();
    // A dependent value on the x axis (e.g. the measured natural frequency) gets a marker.
    let mut vlines = Vec::new();
    for j in jobs {
        if let Some(Value::String(s)) = j.labels.get(&xkey) {
            if let Some(x) = param(j, &xkey) {
                if !vlines.iter().any(|(v, _): &(f64, String)| *v == x) {
                    vlines.push((x, s.rsplit('.').next().unwrap_or(s).replace('_', " ")));
                }
            }
        }
    }
    let mut charts = Vec::new();
    for m in plotted(&mode) {
        let mut curves: BTreeMap<String, Vec<(f64, f64)>> = BTreeMap::new();
        for j in jobs.iter().filter(|j| j.state == "succeeded") {
            let (Some(x), Some(mut y)) = (param(j, &xkey), metric(j, m.name)) else {
                continue;
            };
            if m.inverse {
                y = 1.0 / y;
            }
            let name: Vec<String> = others
                .iter()
                .filter_map(|k| param(j, k).map(|v| format!("{k}={}", fmt(v))))
                .collect();
            curves.entry(name.join(", ")).or_default().push((x, y));
        }
        let mut note = None;
        let series: Vec<Series> = curves
            .into_iter()
            .map(|(label, mut pts)| {
                pts.sort_by(|a, b| a.0.total_cmp(&b.0));
                if log_x && m.name == "vibration.natural_frequency" {
                    if let Some(e) = power_law_exponent(&pts) {
                        let prev: String = note.take().unwrap_or_default();
                        let sep = if prev.is_empty() { "" } else { "; " };
                        note = Some(format!("{prev}{sep}fitted exponent {e:.3}"));
                    }
                }
                Series {
                    label,
                    points: pts,
                    style: Style::LinePoints,
                }
            })
            .collect();
        charts.push(Chart {
            title: m.label.to_string(),
            x_label: xkey.clone(),
            y_label: m.label.to_string(),
            log_x,
            log_y: log_x && m.name == "vibration.natural_frequency",
            series,
            vlines: vlines.clone(),
            note,
        });
    }
    Some(Figure {
        title: format!("{study} / {sub} ({mode})"),
        cols: 2.min(charts.len()).max(1),
        charts,
    })
}

/// A figure per pulse cycle P of a driven sub-study: speed against the swept parameter at
/// P = 5, 10, 15, 20, 25 (those the runs reached), as the seed's Figs. 3.6–3.8 do.
fn per_pulse_figure(study: &str, sub: &str, jobs: &[&JobRow]) -> Option<Figure> {
    let first = jobs.first()?;
    if first.spec.mode != "driven" {
        return None;
    }
    let axes = axes(jobs);
    let (xkey, xs) = axes.first().filter(|a| a.1.len() >= 2)?.clone();
    let others: Vec<String> = axes[1..].iter().map(|a| a.0.clone()).collect();
    let max_cycle = jobs.iter().map(|j| j.spec.cycles).fold(0.0, f64::max) as u32;
    let pulses: Vec<u32> = [5, 10, 15, 20, 25]
        .into_iter()
        .filter(|p| *p <= max_cycle)
        .collect();
    if pulses.len() < 2 {
        return None;
    }
    let mut charts = Vec::new();
    for (what, label) in [
        ("mean_speed", "speed U^P"),
        ("amplitude", "amplitude D_s^P"),
    ] {
        for &p in &pulses {
            let mut curves: BTreeMap<String, Vec<(f64, f64)>> = BTreeMap::new();
            for j in jobs.iter().filter(|j| j.state == "succeeded") {
                if let (Some(x), Some(y)) =
                    (param(j, &xkey), metric(j, &format!("cycle{p}.{what}")))
                {
                    let name: Vec<String> = others
                        .iter()
                        .filter_map(|k| param(j, k).map(|v| format!("{k}={}", fmt(v))))
                        .collect();
                    curves.entry(name.join(", ")).or_default().push((x, y));
                }
            }
            charts.push(Chart {
                title: format!("{label}, P = {p}"),
                x_label: xkey.clone(),
                y_label: label.to_string(),
                log_x: geometric(&xs),
                log_y: false,
                series: curves
                    .into_iter()
                    .map(|(l, mut pts)| {
                        pts.sort_by(|a, b| a.0.total_cmp(&b.0));
                        Series {
                            label: l,
                            points: pts,
                            style: Style::LinePoints,
                        }
                    })
                    .collect(),
                vlines: Vec::new(),
                note: None,
            });
        }
    }
    Some(Figure {
        title: format!("{study} / {sub}: per pulse cycle"),
        cols: pulses.len(),
        charts,
    })
}

fn print_table(sub: &str, jobs: &[&JobRow]) {
    let Some(first) = jobs.first() else { return };
    let keys: Vec<String> = axes(jobs).into_iter().map(|a| a.0).collect();
    let metrics = plotted(&first.spec.mode);
    println!("  {sub} ({}, {} jobs)", first.spec.mode, jobs.len());
    let mut header: Vec<String> = vec!["key".into()];
    header.extend(keys.iter().cloned());
    header.push("state".into());
    header.extend(metrics.iter().map(|m| m.name.to_string()));
    let widths: Vec<usize> = header.iter().map(|h| h.len().max(10) + 2).collect();
    let line = |cells: &[String]| -> String {
        cells
            .iter()
            .zip(&widths)
            .map(|(c, w)| format!("{c:>w$}"))
            .collect()
    };
    println!("    {}", line(&header));
    for j in jobs {
        let mut row: Vec<String> = vec![j.key[..10].to_string()];
        for k in &keys {
            row.push(param(j, k).map(fmt).unwrap_or_default());
        }
        row.push(j.state.clone());
        for m in metrics {
            row.push(match (j.state.as_str(), metric(j, m.name)) {
                ("succeeded", Some(v)) => fmt(v),
                ("succeeded", None) => "-".into(),
                _ => String::new(),
            });
        }
        println!("    {}", line(&row));
        if let (false, Some(r)) = (j.state == "succeeded", &j.reason) {
            println!("{:>18}{r}", "");
        }
    }
}

/// Writes the report of one study (or all) and prints its tables; returns the chart files.
pub fn run(db: &Db, study: Option<&str>, out: &Path) -> Result<Vec<PathBuf>, String> {
    let studies = match study {
        Some(s) => vec![db.study(s).map_err(|e| e.to_string())?],
        None => db.studies().map_err(|e| e.to_string())?,
    };
    let mut files = Vec::new();
    for s in &studies {
        let jobs = db.jobs_of(&s.name).map_err(|e| e.to_string())?;
        println!("{} ({}): {}", s.name, s.scene, s.description);
        let mut subs: Vec<String> = Vec::new();
        for j in &jobs {
            if !subs.contains(&j.sub) {
                subs.push(j.sub.clone());
            }
        }
        for sub in &subs {
            let these: Vec<&JobRow> = jobs.iter().filter(|j| &j.sub == sub).collect();
            print_table(sub, &these);
            let figs = [
                sub_figure(&s.name, sub, &these).map(|f| (f, format!("{}-{sub}", s.name))),
                per_pulse_figure(&s.name, sub, &these)
                    .map(|f| (f, format!("{}-{sub}-per-pulse", s.name))),
            ];
            for (fig, stem) in figs.into_iter().flatten() {
                let (png, svg) = render(&fig, &out.join(&stem)).map_err(|e| e.to_string())?;
                println!("    chart: {} (and .svg)", png.display());
                files.push(png);
                files.push(svg);
            }
        }
    }
    Ok(files)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn power_law_exponent_of_a_square_root_is_a_half() {
        let pts: Vec<(f64, f64)> = (-2..=2)
            .map(|n| (2f64.powi(n), 3.0 * 2f64.powi(n).sqrt()))
            .collect();
        assert!((power_law_exponent(&pts).unwrap() - 0.5).abs() < 1e-12);
        assert!(geometric(&pts.iter().map(|p| p.0).collect::<Vec<_>>()));
        assert!(!geometric(&[0.25, 0.5, 0.75]));
    }
}
