//! `--where` applied to a study's jobs: the names a filter may use (a job's parameters as
//! run, its swept labels, its metrics, `state`, `sub`, `key`, `scene`, `mode`, `study`,
//! and `domain_x`, `domain_y`, `domain_z` for a box) and the jobs that match.

use crate::db::{Db, JobRow};
use crate::model::filter::{Field, Filter};
use serde_json::Value;

/// How the error about a `--where` name that no job has begins (the CLI answers it as
/// bad input).
pub const UNKNOWN_NAME: &str = "--where: no job has";

/// The component names of a parameter that is an array (a box size or a centre).
pub const AXES: [&str; 3] = ["x", "y", "z"];

fn from_json(v: &Value) -> Option<Field> {
    match v {
        Value::Number(n) => n.as_f64().map(Field::Num),
        Value::String(s) => Some(Field::Text(s.clone())),
        Value::Bool(b) => Some(Field::Text(b.to_string())),
        _ => None,
    }
}

/// A field of a job by name, as `--where` sees it.
pub fn field(study: &str, j: &JobRow, name: &str) -> Option<Field> {
    let text = |s: &str| Some(Field::Text(s.to_string()));
    match name {
        "state" => return text(&j.state),
        "sub" => return text(&j.sub),
        "key" => return text(&j.key),
        "study" => return text(study),
        "scene" => return text(&j.spec.scene),
        "mode" => return text(&j.spec.mode),
        "cycles" => return Some(Field::Num(j.spec.cycles)),
        "attempts" => return Some(Field::Num(j.attempts as f64)),
        _ => {}
    }
    let params = &j.resolved.as_ref().unwrap_or(&j.spec).params;
    if let Some(v) = params.get(name) {
        return from_json(v);
    }
    // `domain_x` is component 0 of the array parameter `domain`.
    if let Some((base, axis)) = name.rsplit_once('_') {
        if let (Some(Value::Array(a)), Some(i)) =
            (params.get(base), AXES.iter().position(|x| *x == axis))
        {
            return a.get(i).and_then(from_json);
        }
    }
    if let Some(v) = j.labels.get(name) {
        return from_json(v);
    }
    if let Some(x) = j.metric(name, "physics") {
        return Some(Field::Num(x));
    }
    name.strip_prefix("cost.")
        .and_then(|c| j.metric(c, "cost"))
        .map(Field::Num)
}

/// The jobs of each named study (in the file's order) that match `filter` (all without
/// one). A name that no job of these studies has is an error: a typo would otherwise
/// select nothing, silently.
pub fn jobs_where(
    db: &Db,
    studies: &[String],
    filter: Option<&Filter>,
) -> Result<Vec<(String, Vec<JobRow>)>, String> {
    let mut out = Vec::with_capacity(studies.len());
    for s in studies {
        out.push((s.clone(), db.jobs_of(s).map_err(|e| e.to_string())?));
    }
    if let Some(f) = filter {
        check_names(f, &out)?;
        for (s, jobs) in &mut out {
            jobs.retain(|j| f.matches(&|n| field(s, j, n)));
        }
    }
    Ok(out)
}

/// Every name of `filter` is a field of at least one job of the studies.
pub fn check_names(filter: &Filter, studies: &[(String, Vec<JobRow>)]) -> Result<(), String> {
    for name in filter.names() {
        let known = studies
            .iter()
            .any(|(s, jobs)| jobs.iter().any(|j| field(s, j, name).is_some()));
        if !known {
            let mut params: Vec<&str> = studies
                .iter()
                .flat_map(|(_, jobs)| jobs.iter())
                .filter_map(|j| j.spec.params.as_object())
                .flat_map(|m| m.keys().map(String::as_str))
                .collect();
            params.sort_unstable();
            params.dedup();
            return Err(format!(
                "{UNKNOWN_NAME} a parameter or metric `{name}` (state, sub, key, mode and the parameters: {})",
                params.join(", ")
            ));
        }
    }
    Ok(())
}
