//! `jellybatch export --csv`: one row per job, parameters then metrics, and a companion
//! `columns.json` with the unit and meaning of every column.
//!
//! Columns, in order (stable; docs/reference.md, "Export columns"): `study, sub, key, state, reason, scene,
//! mode, cycles, attempts`; then every scene parameter as the job ran with it (dependent
//! values resolved, the step of a diverged retry scaled), arrays split by axis
//! (`domain_x`, `domain_y`, `domain_z`) and tables by key (`shape.a_ex`); then
//! `asked.dt_fraction`, `asked.dt` (what was submitted) and `dt_factor`; then the physics
//! metrics (`vibration.*`, `cycleN.*`, `window.*` with `window.first_cycle` and
//! `window.last_cycle` naming the cycles it averages, `conservation.*`, `time`,
//! `dt_used`: a metric named as a parameter takes `_used`) in natural order; then the
//! cost columns `cost.*`; then the provenance of the accepted result: `code_version`,
//! `build_profile`, `host`. Every column name is unique.
//!
//! A metric cell is a number; `NaN` where the job measured the metric and it has no value
//! (a cost of transport of a bell that did not move forward: *undefined*); `NA` where the
//! metric does not apply to the job (a cycle it did not run, a metric of another mode:
//! *not applicable*); empty where the job has no result (*not measured*: queued, failed,
//! diverged).

use crate::db::{Db, JobRow};
use crate::model::filter::Filter;
use crate::model::quantity::{self, UNIT_SYSTEM};
use crate::output::select::{jobs_where, AXES};
use serde_json::{json, Value};
use std::collections::{BTreeSet, HashMap};

/// The cell of a metric the job measured that has no value.
pub const UNDEFINED: &str = "NaN";
/// The cell of a metric that does not apply to the job.
pub const NOT_APPLICABLE: &str = "NA";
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

/// One exported column: its name and what it is.
#[derive(Clone, Debug)]
pub struct Column {
    /// The header.
    pub name: String,
    /// `id`, `parameter`, `asked`, `metric`, `cost` or `provenance`.
    pub kind: &'static str,
    /// The seed's symbol, unit and meaning, where known.
    pub quantity: Option<quantity::Quantity>,
}

/// An export: the CSV text and what its columns are.
pub struct Table {
    /// The CSV (header and one row per job).
    pub csv: String,
    /// Data rows.
    pub rows: usize,
    /// The columns, in order.
    pub columns: Vec<Column>,
    /// The averaging windows of the `window.*` columns: (first, last) cycle and rows.
    pub windows: Vec<((u64, u64), usize)>,
}

impl Table {
    /// The companion file: unit system, cell markers, windows and every column's unit
    /// and meaning.
    pub fn columns_json(&self) -> String {
        let columns: Vec<Value> = self
            .columns
            .iter()
            .map(|c| {
                let q = c.quantity;
                json!({
                    "name": c.name,
                    "kind": c.kind,
                    "symbol": q.map(|q| q.symbol).filter(|s| !s.is_empty()),
                    "unit": q.map(|q| q.unit).filter(|s| !s.is_empty()),
                    "meaning": q.map(|q| q.meaning),
                })
            })
            .collect();
        let windows: Vec<Value> = self
            .windows
            .iter()
            .map(|((a, b), n)| json!({"cycles": [a, b], "rows": n}))
            .collect();
        serde_json::to_string_pretty(&json!({
            "unit_system": UNIT_SYSTEM,
            "markers": {
                UNDEFINED: "undefined: the job measured it and it has no value (e.g. a cost of transport of a bell that did not move forward)",
                NOT_APPLICABLE: "not applicable: the metric does not exist for this job (a cycle it did not run, a metric of another mode)",
                "": "not measured: the job has no result (queued, running, failed, diverged)",
            },
            "window": "window.* columns average the cycles window.first_cycle..window.last_cycle of their row (the seed's pulses 20-25, or a shorter run's last five)",
            "windows": windows,
            "columns": columns,
        }))
        .expect("columns serialise")
            + "\n"
    }
}

/// A parameter value split into columns: arrays by axis, tables by key.
fn flat_params(v: &Value) -> Vec<(String, Value)> {
    let mut out = Vec::new();
    if let Some(m) = v.as_object() {
        for (k, v) in m {
            match v {
                Value::Array(a) => {
                    for (i, x) in a.iter().enumerate() {
                        let axis = AXES.get(i).map_or(i.to_string(), |s| s.to_string());
                        out.push((format!("{k}_{axis}"), x.clone()));
                    }
                }
                Value::Object(t) => {
                    for (tk, x) in t {
                        out.push((format!("{k}.{tk}"), x.clone()));
                    }
                }
                other => out.push((k.clone(), other.clone())),
            }
        }
    }
    out
}

fn number_cell(v: &Value) -> String {
    match v {
        Value::Number(n) if n.is_f64() => fmt_f64(n.as_f64().unwrap_or(f64::NAN)),
        other => cell(other),
    }
}

/// `cycleN.x` → N.
fn cycle_of(metric: &str) -> Option<f64> {
    metric
        .strip_prefix("cycle")?
        .split_once('.')?
        .0
        .parse::<f64>()
        .ok()
}

/// The export of the given studies (all when empty) of the jobs matching `filter`.
pub fn table(db: &Db, studies: &[String], filter: Option<&Filter>) -> Result<Table, String> {
    let names: Vec<String> = if studies.is_empty() {
        db.studies()
            .map_err(|e| e.to_string())?
            .into_iter()
            .map(|s| s.name)
            .collect()
    } else {
        studies.to_vec()
    };
    let rows: Vec<(String, JobRow)> = jobs_where(db, &names, filter)?
        .into_iter()
        .flat_map(|(s, jobs)| jobs.into_iter().map(move |j| (s.clone(), j)))
        .collect();
    let scene_of = rows
        .first()
        .map(|(_, j)| j.spec.scene.clone())
        .unwrap_or_default();
    let mut params: Vec<String> = Vec::new();
    let mut metrics: BTreeSet<(Vec<(String, u64)>, String)> = BTreeSet::new();
    let mut costs: BTreeSet<String> = BTreeSet::new();
    // Metrics some succeeded job of a scene and mode measured: absent from another such
    // job, a metric is undefined there rather than not applicable.
    let mut measured: HashMap<(String, String), BTreeSet<String>> = HashMap::new();
    let mut windows: Vec<((u64, u64), usize)> = Vec::new();
    for (_, j) in &rows {
        for (k, _) in flat_params(&j.resolved.as_ref().unwrap_or(&j.spec).params) {
            if !params.contains(&k) {
                params.push(k);
            }
        }
        if j.state == "succeeded" {
            let seen = measured
                .entry((j.spec.scene.clone(), j.spec.mode.clone()))
                .or_default();
            for (name, _, kind) in &j.metrics {
                if kind == "cost" {
                    costs.insert(name.clone());
                } else {
                    metrics.insert((natural_key(name), name.clone()));
                    seen.insert(name.clone());
                }
            }
            if let (Some(a), Some(b)) = (
                j.metric("window.first_cycle", "physics"),
                j.metric("window.last_cycle", "physics"),
            ) {
                let w = (a as u64, b as u64);
                match windows.iter_mut().find(|(x, _)| *x == w) {
                    Some((_, n)) => *n += 1,
                    None => windows.push((w, 1)),
                }
            }
        }
    }
    let mut columns: Vec<Column> = Vec::new();
    let mut push = |name: String, kind: &'static str, q: Option<quantity::Quantity>| {
        columns.push(Column {
            name,
            kind,
            quantity: q,
        })
    };
    let id_meaning = [
        ("study", "the study"),
        ("sub", "its sub-study"),
        ("key", "the job's key (a hash of its spec)"),
        (
            "state",
            "succeeded, diverged, failed, queued, running, blocked, cancelled or dep_failed",
        ),
        ("reason", "why a job diverged, failed or was cancelled"),
        ("scene", "the seed's chapter"),
        ("mode", "the experiment"),
        ("cycles", "duration asked, in cycles"),
        ("attempts", "attempts made"),
    ];
    for (n, m) in id_meaning {
        push(
            n.into(),
            "id",
            Some(quantity::Quantity {
                symbol: "",
                unit: if n == "cycles" { "cycle" } else { "" },
                meaning: m,
            }),
        );
    }
    for p in &params {
        push(p.clone(), "parameter", quantity::parameter(&scene_of, p));
    }
    // What was asked where a diverged retry ran at a smaller step (the columns before
    // hold what it ran with), and by how much it was scaled.
    let asked: Vec<&str> = ["dt_fraction", "dt"]
        .into_iter()
        .filter(|k| params.iter().any(|p| p == k))
        .collect();
    for k in &asked {
        push(
            format!("asked.{k}"),
            "asked",
            quantity::parameter(&scene_of, k),
        );
    }
    push(
        "dt_factor".into(),
        "asked",
        Some(quantity::Quantity {
            symbol: "",
            unit: "1",
            meaning: "factor diverged retries scaled the step by (1: as asked)",
        }),
    );
    // A metric named as a parameter (the step the run used, `dt`) gets a column of its
    // own: every column name is unique.
    for (_, n) in &metrics {
        let name = if params.contains(n) {
            format!("{n}_used")
        } else {
            n.clone()
        };
        push(name, "metric", quantity::metric(&scene_of, n));
    }
    for c in &costs {
        push(format!("cost.{c}"), "cost", quantity::cost(c));
    }
    for (n, m) in [
        ("code_version", "git commit of the code that made the result (-dirty: with uncommitted changes), or its crate version"),
        ("build_profile", "cargo profile of that build"),
        ("host", "machine the result was made on"),
    ] {
        push(
            n.into(),
            "provenance",
            Some(quantity::Quantity {
                symbol: "",
                unit: "",
                meaning: m,
            }),
        );
    }
    let mut unique = BTreeSet::new();
    if let Some(dup) = columns.iter().find(|c| !unique.insert(c.name.as_str())) {
        return Err(format!("export: two columns would be named `{}`", dup.name));
    }
    let mut w = csv::Writer::from_writer(Vec::new());
    w.write_record(columns.iter().map(|c| c.name.as_str()))
        .map_err(|e| e.to_string())?;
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
        let flat: HashMap<String, Value> = flat_params(&spec.params).into_iter().collect();
        for p in &params {
            rec.push(flat.get(p).map(number_cell).unwrap_or_default());
        }
        for k in &asked {
            rec.push(j.spec.params.get(*k).map(number_cell).unwrap_or_default());
        }
        rec.push(fmt_f64(j.dt_factor));
        let ok = j.state == "succeeded";
        let seen = measured.get(&(j.spec.scene.clone(), j.spec.mode.clone()));
        for (_, m) in &metrics {
            let v = j.metrics.iter().find(|(n, _, k)| n == m && k == "physics");
            rec.push(match v {
                _ if !ok => String::new(),
                Some((_, x, _)) => fmt_f64(*x),
                None => {
                    let in_run = cycle_of(m).is_none_or(|c| c <= spec.cycles);
                    if in_run && seen.is_some_and(|s| s.contains(m)) {
                        UNDEFINED.into()
                    } else {
                        NOT_APPLICABLE.into()
                    }
                }
            });
        }
        for c in &costs {
            let v = j.metrics.iter().find(|(n, _, k)| n == c && k == "cost");
            rec.push(match v {
                Some((_, x, _)) if ok => fmt_f64(*x),
                _ => String::new(),
            });
        }
        let p = j.provenance.clone().unwrap_or_default();
        rec.extend([p.code_version, p.build_profile, p.host]);
        w.write_record(&rec).map_err(|e| e.to_string())?;
    }
    let bytes = w.into_inner().map_err(|e| e.to_string())?;
    Ok(Table {
        csv: String::from_utf8(bytes).map_err(|e| e.to_string())?,
        rows: rows.len(),
        columns,
        windows,
    })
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
