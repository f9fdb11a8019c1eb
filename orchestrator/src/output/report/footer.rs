//! The lines under a figure's panels that say what its numbers are.

use super::values::param;
use crate::db::JobRow;
use crate::model::number::fmt;
use serde_json::Value;

/// What a figure's numbers are, under its panels: the averaging window, the grid, the box,
/// the step and the units.
pub(super) fn footer(jobs: &[&JobRow], marks: bool) -> Vec<String> {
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
