//! Resolution ladders in the report and in `recommend`: the table of rungs, the
//! error-vs-cost chart and the rung to adopt.

use crate::chart::{Chart, Figure, Series, Style};
use crate::db::Db;
use crate::model::number::fmt;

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
pub(super) fn ladder_figure(study: &str, e: &crate::analysis::ladder::Evaluated) -> Option<Figure> {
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
