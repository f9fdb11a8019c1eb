//! `jellybatch export --csv`: one row per job, parameters then metrics.
//!
//! Columns, in order (stable; README "Export"):
//! `study, sub, key, state, reason, scene, mode, cycles, attempts`, then every scene
//! parameter under its own name (arrays as JSON text; dependent values as resolved), then
//! `asked.dt_fraction`, `asked.dt` (what was submitted; the parameter columns hold what the
//! job ran with, which differs after a diverged retry at a smaller step) and `dt_factor`,
//! then the physics metrics of succeeded jobs (`vibration.*`, `cycleN.*`, `window.*`,
//! `conservation.*`, `time`, `dt_used`: a metric named as a parameter takes `_used`) in
//! natural order, then cost columns `cost.*` (wall seconds and the like, which differ
//! between runs of the same job). Every column name is unique.

use crate::db::{Db, JobRow};
use serde_json::Value;
use std::collections::BTreeSet;

/// Splits a name into text and number runs so that `cycle2` sorts before `cycle10`.
pub fn natural_key(s: &str) -> Vec<(String, u64)> {
    let mut out = Vec::new();
    let mut text = String::new();
    let mut digits = String::new();
    for c in s.chars() {
        if c.is_ascii_digit() {
            digits.push(c);
        } else {
            if !digits.is_empty() {
                out.push((
                    std::mem::take(&mut text),
                    digits.parse().unwrap_or(u64::MAX),
                ));
                digits.clear();
            }
            text.push(c);
        }
    }
    out.push((text, digits.parse().unwrap_or(0)));
    out
}

fn cell(v: &Value) -> String {
    match v {
        Value::Null => String::new(),
        Value::String(s) => s.clone(),
        Value::Number(n) => n.to_string(),
        other => other.to_string(),
    }
}

fn fmt_f64(x: f64) -> String {
    // Shortest text that reads back to the same f64: exports compare bit for bit.
    let v = Value::from(x);
    if v.is_null() {
        String::new()
    } else {
        v.to_string()
    }
}

/// The CSV text for the given studies (all when empty).
pub fn csv_text(db: &Db, studies: &[String]) -> Result<String, String> {
    let names: Vec<String> = if studies.is_empty() {
        db.studies()
            .map_err(|e| e.to_string())?
            .into_iter()
            .map(|s| s.name)
            .collect()
    } else {
        studies.to_vec()
    };
    let mut rows: Vec<(String, JobRow)> = Vec::new();
    for n in &names {
        for j in db.jobs_of(n).map_err(|e| e.to_string())? {
            rows.push((n.clone(), j));
        }
    }
    let mut params: Vec<String> = Vec::new();
    let mut metrics: BTreeSet<(Vec<(String, u64)>, String)> = BTreeSet::new();
    let mut costs: BTreeSet<String> = BTreeSet::new();
    for (_, j) in &rows {
        if let Some(m) = j.spec.params.as_object() {
            for k in m.keys() {
                if !params.contains(k) {
                    params.push(k.clone());
                }
            }
        }
        if j.state == "succeeded" {
            for (name, _, kind) in &j.metrics {
                if kind == "cost" {
                    costs.insert(name.clone());
                } else {
                    metrics.insert((natural_key(name), name.clone()));
                }
            }
        }
    }
    let mut w = csv::Writer::from_writer(Vec::new());
    let mut header: Vec<String> = [
        "study", "sub", "key", "state", "reason", "scene", "mode", "cycles", "attempts",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    header.extend(params.iter().cloned());
    // What was asked where a diverged retry ran at a smaller step (the columns before
    // hold what it ran with), and by how much it was scaled.
    let asked: Vec<&str> = ["dt_fraction", "dt"]
        .into_iter()
        .filter(|k| params.iter().any(|p| p == k))
        .collect();
    header.extend(asked.iter().map(|k| format!("asked.{k}")));
    header.push("dt_factor".into());
    // A metric named as a parameter (the step the run used, `dt`) gets a column of its
    // own: every column name is unique.
    header.extend(metrics.iter().map(|(_, n)| {
        if params.contains(n) {
            format!("{n}_used")
        } else {
            n.clone()
        }
    }));
    header.extend(costs.iter().map(|c| format!("cost.{c}")));
    w.write_record(&header).map_err(|e| e.to_string())?;
    for (study, j) in &rows {
        let spec = j.resolved.as_ref().unwrap_or(&j.spec);
        let mut rec = vec![
            study.clone(),
            j.sub.clone(),
            j.key.clone(),
            j.state.clone(),
            j.reason.clone().unwrap_or_default(),
            spec.scene.clone(),
            spec.mode.clone(),
            fmt_f64(spec.cycles),
            j.attempts.to_string(),
        ];
        for p in &params {
            let v = spec.params.get(p).cloned().unwrap_or(Value::Null);
            rec.push(match v {
                Value::Number(n) if n.is_f64() => fmt_f64(n.as_f64().unwrap_or(f64::NAN)),
                other => cell(&other),
            });
        }
        for k in &asked {
            let v = j.spec.params.get(*k).cloned().unwrap_or(Value::Null);
            rec.push(match v {
                Value::Number(n) if n.is_f64() => fmt_f64(n.as_f64().unwrap_or(f64::NAN)),
                other => cell(&other),
            });
        }
        rec.push(fmt_f64(j.dt_factor));
        let ok = j.state == "succeeded";
        for (_, m) in &metrics {
            let v = j.metrics.iter().find(|(n, _, k)| n == m && k == "physics");
            rec.push(match v {
                Some((_, x, _)) if ok => fmt_f64(*x),
                _ => String::new(),
            });
        }
        for c in &costs {
            let v = j.metrics.iter().find(|(n, _, k)| n == c && k == "cost");
            rec.push(match v {
                Some((_, x, _)) if ok => fmt_f64(*x),
                _ => String::new(),
            });
        }
        w.write_record(&rec).map_err(|e| e.to_string())?;
    }
    let bytes = w.into_inner().map_err(|e| e.to_string())?;
    String::from_utf8(bytes).map_err(|e| e.to_string())
}

#[cfg(test)]
mod tests {
    use super::natural_key;

    #[test]
    fn natural_order_puts_cycle2_before_cycle10() {
        let mut v = vec!["cycle10.a", "cycle2.a", "window.a", "cycle1.b"];
        v.sort_by_key(|s| natural_key(s));
        assert_eq!(v, ["cycle1.b", "cycle2.a", "cycle10.a", "window.a"]);
    }
}
