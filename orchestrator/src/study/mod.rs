//! Study files: TOML that names a scene, its base parameters and sub-studies of sweeps,
//! parsed, checked and expanded into jobs before anything touches the database.
//!
//! ```toml
//! [study]
//! name = "ch3-tiny"
//! scene = "ch3"
//!
//! [base]                         # scene parameters for every job
//! cells_per_length = 16
//!
//! [[sub]]
//! name = "fv"
//! mode = "free-vibration"
//! cycles = 2
//! [sub.sweep]
//! kb_scale = { pow = 2, from = -1, to = 1 }
//!
//! [[sub]]
//! name = "drive"
//! mode = "driven"
//! cycles = 3
//! [sub.sweep]
//! f = [1.0, { result_of = "fv", metric = "vibration.natural_frequency", where = { kb_scale = 1 } }]
//! force_scale = { start = 0.5, stop = 1.0, n = 2 }
//! ```
//!
//! Every error names the file, line, column and key (`file:line:col: key: reason`).

pub mod analyses;
mod error;
mod file;

pub use error::StudyError;
use error::{key_at, Ctx};
use file::StudyToml;

use crate::model::jobspec::{DepSpec, JobSpec};
use crate::scene::Scene;
use serde_json::Value;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use toml::Spanned;

/// Options of a study that are not job parameters.
#[derive(Clone, Debug, PartialEq)]
pub struct StudyOptions {
    /// Retries at half the time step for a diverged job.
    pub retry_diverged: u32,
    /// Retries for a failed job.
    pub retry_failed: u32,
    /// Wall seconds between checkpoints.
    pub checkpoint_seconds: f64,
    /// Priority of the study's jobs.
    pub priority: i64,
}

/// A parsed, checked and expanded study.
#[derive(Clone, Debug)]
pub struct Study {
    /// The file it came from.
    pub path: PathBuf,
    /// Its text (stored with the study).
    pub text: String,
    /// Its name.
    pub name: String,
    /// One-line description.
    pub description: String,
    /// The scene.
    pub scene: Scene,
    /// Options.
    pub options: StudyOptions,
    /// The sub-studies' names, in file order.
    pub subs: Vec<String>,
    /// The profiles the file defines (`[profile.NAME]`).
    pub profiles: Vec<String>,
    /// The jobs, upstream jobs before the jobs that depend on them.
    pub jobs: Vec<PlannedJob>,
}

/// One job of a study.
#[derive(Clone, Debug)]
pub struct PlannedJob {
    /// The sub-study it belongs to.
    pub sub: String,
    /// The values its sweep gave it (for tables and chart axes); dependent values appear as
    /// `"<result_of>.<metric>"` strings.
    pub labels: BTreeMap<String, Value>,
    /// What runs.
    pub spec: JobSpec,
    /// Index (into `jobs`) of each upstream job, per dependency in `spec.deps`.
    pub upstream: Vec<usize>,
    /// Estimated wall seconds on one core.
    pub cost_seconds: f64,
}

/// A sweep value before expansion: a literal or a reference to another job's result.
#[derive(Clone, Debug)]
enum Item {
    Literal(Value),
    Dep(DepRef),
}

#[derive(Clone, Debug)]
struct DepRef {
    result_of: String,
    metric: String,
    where_: Vec<(String, Value)>,
    match_: Vec<String>,
    span: std::ops::Range<usize>,
}

/// Reads and expands a study file.
pub fn load(path: &Path) -> Result<Study, StudyError> {
    load_profile(path, None)
}

/// Reads and expands a study file under a profile (`None`: the file as written). The
/// profile's study is named `<name>-<profile>`, so its jobs and results stay apart.
pub fn load_profile(path: &Path, profile: Option<&str>) -> Result<Study, StudyError> {
    let text = std::fs::read_to_string(path).map_err(|e| StudyError {
        file: path.to_path_buf(),
        line: 0,
        col: 0,
        key: String::new(),
        reason: format!("cannot read: {e}"),
    })?;
    parse_profile(path, &text, profile)
}

/// Parses and expands study text (`path` is used in messages).
pub fn parse(path: &Path, text: &str) -> Result<Study, StudyError> {
    parse_profile(path, text, None)
}

/// [`parse`] under a profile (see [`load_profile`]).
pub fn parse_profile(path: &Path, text: &str, profile: Option<&str>) -> Result<Study, StudyError> {
    let cx = Ctx { path, text };
    let raw: StudyToml = toml::from_str(text).map_err(|e| {
        let span = e.span().unwrap_or(0..0);
        let mut reason = e.message().to_string();
        if let Some(k) = reason.strip_prefix("missing field ") {
            reason = format!("missing key {k}");
        }
        cx.err(span.clone(), &key_at(text, span.start), reason)
    })?;
    let header = raw.study.get_ref();
    let scene = Scene::by_name(header.scene.get_ref())
        .map_err(|e| cx.err(header.scene.span(), "study.scene", e.to_string()))?;
    let mut name = header.name.get_ref().trim().to_string();
    if name.is_empty() || name.contains(char::is_whitespace) {
        return Err(cx.err(
            header.name.span(),
            "study.name",
            "must be a non-empty name without spaces",
        ));
    }
    let mut description = header.description.clone();
    let mut max_cycles = f64::INFINITY;
    if let Some(pname) = profile {
        let names: Vec<String> = raw.profile.keys().map(|k| k.get_ref().clone()).collect();
        let Some((_, prof)) = raw.profile.iter().find(|(k, _)| k.get_ref() == pname) else {
            return Err(cx.err(
                0..0,
                &format!("profile.{pname}"),
                if names.is_empty() {
                    "the file defines no [profile.*] tables".to_string()
                } else {
                    format!("no such profile; the file defines: {}", names.join(", "))
                },
            ));
        };
        let prof = prof.get_ref();
        if let Some(m) = &prof.max_cycles {
            if !(m.get_ref().is_finite() && *m.get_ref() > 0.0) {
                return Err(cx.err(
                    m.span(),
                    &format!("profile.{pname}.max_cycles"),
                    "must be a positive number of cycles",
                ));
            }
            max_cycles = *m.get_ref();
        }
        name = format!("{name}-{pname}");
        description = prof
            .description
            .clone()
            .unwrap_or_else(|| format!("{description} (profile {pname})"));
    }
    let count = |v: &Option<Spanned<i64>>, key: &str| -> Result<u32, StudyError> {
        match v {
            None => Ok(0),
            Some(s) if (0..=10).contains(s.get_ref()) => Ok(*s.get_ref() as u32),
            Some(s) => Err(cx.err(s.span(), key, "must be between 0 and 10")),
        }
    };
    let checkpoint_seconds = match &header.checkpoint_seconds {
        None => 120.0,
        Some(s) if s.get_ref().is_finite() && *s.get_ref() > 0.0 => *s.get_ref(),
        Some(s) => return Err(cx.err(s.span(), "study.checkpoint_seconds", "must be positive")),
    };
    let options = StudyOptions {
        retry_diverged: count(&header.retry_diverged, "study.retry_diverged")?,
        retry_failed: count(&header.retry_failed, "study.retry_failed")?,
        checkpoint_seconds,
        priority: header.priority.unwrap_or(0),
    };
    if raw.sub.is_empty() {
        return Err(cx.err(
            raw.study.span(),
            "sub",
            "a study needs at least one [[sub]] table",
        ));
    }
    let keys = scene.keys();
    let check_key = |k: &Spanned<String>, section: &str| -> Result<(), StudyError> {
        if keys.iter().any(|x| x == k.get_ref()) {
            Ok(())
        } else {
            Err(cx.err(
                k.span(),
                &format!("{section}.{}", k.get_ref()),
                format!(
                    "unknown parameter of scene `{}`; the parameters are: {}",
                    scene.name(),
                    keys.join(", ")
                ),
            ))
        }
    };
    let mut base = Vec::new();
    for (k, v) in &raw.base {
        check_key(k, "base")?;
        base.push((k.get_ref().clone(), v.span(), to_json(v.get_ref())));
    }
    if let Some(pname) = profile {
        let prof = raw
            .profile
            .iter()
            .find(|(k, _)| k.get_ref() == pname)
            .map(|(_, p)| p.get_ref())
            .expect("checked above");
        let section = format!("profile.{pname}.base");
        for (k, v) in &prof.base {
            check_key(k, &section)?;
            base.retain(|(b, _, _)| b != k.get_ref());
            base.push((k.get_ref().clone(), v.span(), to_json(v.get_ref())));
        }
    }

    // Expand every sub-study; dependencies are matched afterwards, once all jobs exist.
    let mut jobs: Vec<PlannedJob> = Vec::new();
    let mut pending: Vec<Vec<(String, DepRef)>> = Vec::new();
    let mut sub_names: Vec<String> = Vec::new();
    let mut sub_modes: BTreeMap<String, String> = BTreeMap::new();
    for sub in &raw.sub {
        let s = sub.get_ref();
        let sname = s.name.get_ref().trim().to_string();
        if sname.is_empty() {
            return Err(cx.err(s.name.span(), "sub.name", "must not be empty"));
        }
        if sub_names.contains(&sname) {
            return Err(cx.err(
                s.name.span(),
                "sub.name",
                format!("sub-study `{sname}` is defined twice"),
            ));
        }
        let ctx_key = |k: &str| format!("sub.{sname}.{k}");
        scene
            .check_mode(s.mode.get_ref())
            .map_err(|e| cx.err(s.mode.span(), &ctx_key("mode"), e.to_string()))?;
        let cycles = *s.cycles.get_ref();
        if !(cycles.is_finite() && cycles > 0.0 && cycles <= 1e4) {
            return Err(cx.err(
                s.cycles.span(),
                &ctx_key("cycles"),
                "must be a positive number of cycles",
            ));
        }
        let cycles = cycles.min(max_cycles);
        let combine = match &s.combine {
            None => "grid".to_string(),
            Some(c) if c.get_ref() == "grid" || c.get_ref() == "zip" => c.get_ref().clone(),
            Some(c) => {
                return Err(cx.err(
                    c.span(),
                    &ctx_key("combine"),
                    format!("must be \"grid\" or \"zip\", not \"{}\"", c.get_ref()),
                ))
            }
        };
        let mut fixed = Vec::new();
        for (k, v) in &s.set {
            check_key(k, &format!("sub.{sname}.set"))?;
            fixed.push((k.get_ref().clone(), v.span(), to_json(v.get_ref())));
        }
        let mut axes: Vec<(String, std::ops::Range<usize>, Vec<Item>)> = Vec::new();
        for (k, v) in &s.sweep {
            check_key(k, &format!("sub.{sname}.sweep"))?;
            let key = ctx_key(&format!("sweep.{}", k.get_ref()));
            let items = sweep_items(&cx, &key, v)?;
            if items.is_empty() {
                return Err(cx.err(v.span(), &key, "the sweep is empty"));
            }
            axes.push((k.get_ref().clone(), v.span(), items));
        }
        let points = combine_axes(&cx, &sname, &combine, &axes, sub.span())?;
        for point in points {
            let mut sets: Vec<(String, Value)> = Vec::new();
            // (parameter, its full key in the file, span) to point errors at their source.
            let mut spans: Vec<(String, String, std::ops::Range<usize>)> = Vec::new();
            for (k, span, v) in &base {
                sets.push((k.clone(), v.clone()));
                spans.push((k.clone(), format!("base.{k}"), span.clone()));
            }
            for (k, span, v) in &fixed {
                sets.push((k.clone(), v.clone()));
                spans.push((k.clone(), ctx_key(&format!("set.{k}")), span.clone()));
            }
            let mut labels = BTreeMap::new();
            let mut deps = Vec::new();
            for (k, span, item) in point {
                match item {
                    Item::Literal(v) => {
                        labels.insert(k.clone(), v.clone());
                        sets.push((k.clone(), v));
                        spans.push((k.clone(), ctx_key(&format!("sweep.{k}")), span));
                    }
                    Item::Dep(d) => {
                        labels.insert(
                            k.clone(),
                            Value::from(format!("{}.{}", d.result_of, d.metric)),
                        );
                        deps.push((k.clone(), d));
                    }
                }
            }
            let params = scene.resolve(&sets).map_err(|e| {
                let bad = match &e {
                    crate::scene::SceneError::Param(
                        solver::scenes::overrides::OverrideError::Invalid { key, .. }
                        | solver::scenes::overrides::OverrideError::UnknownKey { key, .. },
                    ) => key.clone(),
                    _ => String::new(),
                };
                let (full, span) = spans
                    .iter()
                    .rev()
                    .find(|(k, _, _)| *k == bad)
                    .map(|(_, full, s)| (full.clone(), s.clone()))
                    .unwrap_or((ctx_key(&bad), sub.span()));
                cx.err(span, &full, e.to_string())
            })?;
            let mode = s.mode.get_ref().clone();
            let cost_seconds = scene.estimate_seconds(&params, &mode, cycles);
            jobs.push(PlannedJob {
                sub: sname.clone(),
                labels,
                spec: JobSpec {
                    scene: scene.name().to_string(),
                    mode,
                    cycles,
                    params,
                    deps: Vec::new(),
                },
                upstream: Vec::new(),
                cost_seconds,
            });
            pending.push(deps);
        }
        sub_modes.insert(sname.clone(), s.mode.get_ref().clone());
        sub_names.push(sname);
    }

    // Match each dependency to exactly one upstream job.
    for (i, deps) in pending.iter().enumerate() {
        for (param, d) in deps {
            let key = format!("sub.{}.sweep.{param}", jobs[i].sub);
            let Some(up_mode) = sub_modes.get(&d.result_of) else {
                return Err(cx.err(
                    d.span.clone(),
                    &key,
                    format!(
                        "result_of names sub-study `{}`, which does not exist; the sub-studies are: {}",
                        d.result_of,
                        sub_names.join(", ")
                    ),
                ));
            };
            if !scene.has_metric(up_mode, &d.metric) {
                return Err(cx.err(
                    d.span.clone(),
                    &key,
                    format!(
                        "sub-study `{}` ({up_mode}) does not report metric `{}`",
                        d.result_of, d.metric
                    ),
                ));
            }
            for (k, _) in &d.where_ {
                if !keys.contains(k) {
                    return Err(cx.err(
                        d.span.clone(),
                        &key,
                        format!("where: unknown parameter `{k}`"),
                    ));
                }
            }
            for k in &d.match_ {
                if !keys.contains(k) {
                    return Err(cx.err(
                        d.span.clone(),
                        &key,
                        format!("match: unknown parameter `{k}`"),
                    ));
                }
            }
            let candidates: Vec<usize> = (0..jobs.len())
                .filter(|&j| j != i && jobs[j].sub == d.result_of)
                .filter(|&j| {
                    let up = &jobs[j].spec.params;
                    d.where_.iter().all(|(k, v)| same(&up[k.as_str()], v))
                        && d.match_
                            .iter()
                            .all(|k| same(&up[k.as_str()], &jobs[i].spec.params[k.as_str()]))
                })
                .collect();
            match candidates.as_slice() {
                [j] => {
                    jobs[i].upstream.push(*j);
                    jobs[i].spec.deps.push(DepSpec {
                        param: param.clone(),
                        upstream_key: String::new(),
                        metric: d.metric.clone(),
                    });
                }
                [] => {
                    return Err(cx.err(
                        d.span.clone(),
                        &key,
                        format!(
                            "no job of sub-study `{}` matches `where`/`match`",
                            d.result_of
                        ),
                    ))
                }
                many => {
                    return Err(cx.err(
                        d.span.clone(),
                        &key,
                        format!(
                            "{} jobs of sub-study `{}` match; narrow it with `where` or `match`",
                            many.len(),
                            d.result_of
                        ),
                    ))
                }
            }
        }
    }
    analyses::check(
        &cx,
        scene,
        &keys,
        &raw.ladder,
        &raw.stability,
        &sub_modes,
        &sub_names,
    )?;
    let jobs = order_and_key(&cx, jobs)?;
    Ok(Study {
        path: path.to_path_buf(),
        text: text.to_string(),
        name,
        description,
        scene,
        options,
        subs: sub_names,
        profiles: raw.profile.keys().map(|k| k.get_ref().clone()).collect(),
        jobs,
    })
}

/// Puts upstream jobs first (a cycle is an error) and fills in upstream keys, which are part
/// of a dependent job's identity.
fn order_and_key(cx: &Ctx, jobs: Vec<PlannedJob>) -> Result<Vec<PlannedJob>, StudyError> {
    let n = jobs.len();
    let mut order = Vec::with_capacity(n);
    let mut state = vec![0u8; n];
    fn visit(i: usize, jobs: &[PlannedJob], state: &mut [u8], order: &mut Vec<usize>) -> bool {
        match state[i] {
            2 => return true,
            1 => return false,
            _ => {}
        }
        state[i] = 1;
        for &u in &jobs[i].upstream {
            if !visit(u, jobs, state, order) {
                return false;
            }
        }
        state[i] = 2;
        order.push(i);
        true
    }
    for i in 0..n {
        if !visit(i, &jobs, &mut state, &mut order) {
            return Err(cx.err(
                0..0,
                &format!("sub.{}", jobs[i].sub),
                "the dependencies between sub-studies form a cycle",
            ));
        }
    }
    let mut new_index = vec![0; n];
    for (new, &old) in order.iter().enumerate() {
        new_index[old] = new;
    }
    let mut slots: Vec<Option<PlannedJob>> = jobs.into_iter().map(Some).collect();
    let mut out: Vec<PlannedJob> = Vec::with_capacity(n);
    for &old in &order {
        let mut job = slots[old].take().expect("each job once");
        job.upstream = job.upstream.iter().map(|&u| new_index[u]).collect();
        for (d, &u) in job.spec.deps.iter_mut().zip(&job.upstream) {
            d.upstream_key = out[u].spec.key();
        }
        out.push(job);
    }
    Ok(out)
}

fn same(a: &Value, b: &Value) -> bool {
    match (a.as_f64(), b.as_f64()) {
        (Some(x), Some(y)) => x == y || (x - y).abs() <= 1e-12 * x.abs().max(y.abs()),
        _ => a == b,
    }
}

fn to_json(v: &toml::Value) -> Value {
    match v {
        toml::Value::String(s) => Value::from(s.clone()),
        toml::Value::Integer(i) => Value::from(*i),
        toml::Value::Float(f) => Value::from(*f),
        toml::Value::Boolean(b) => Value::from(*b),
        toml::Value::Datetime(d) => Value::from(d.to_string()),
        toml::Value::Array(a) => Value::Array(a.iter().map(to_json).collect()),
        toml::Value::Table(t) => {
            Value::Object(t.iter().map(|(k, v)| (k.clone(), to_json(v))).collect())
        }
    }
}

fn num(
    cx: &Ctx,
    span: &std::ops::Range<usize>,
    key: &str,
    v: Option<&toml::Value>,
    what: &str,
) -> Result<f64, StudyError> {
    match v {
        Some(toml::Value::Integer(i)) => Ok(*i as f64),
        Some(toml::Value::Float(f)) if f.is_finite() => Ok(*f),
        Some(other) => Err(cx.err(
            span.clone(),
            key,
            format!("`{what}` must be a number, got {}", other.type_str()),
        )),
        None => Err(cx.err(span.clone(), key, format!("missing `{what}`"))),
    }
}

/// The values of one sweep axis.
fn sweep_items(cx: &Ctx, key: &str, v: &Spanned<toml::Value>) -> Result<Vec<Item>, StudyError> {
    let span = v.span();
    match v.get_ref() {
        toml::Value::Array(a) => a.iter().map(|x| item(cx, key, &span, x)).collect(),
        toml::Value::Table(t) => {
            let has = |k: &str| t.contains_key(k);
            let allow = |allowed: &[&str]| -> Result<(), StudyError> {
                for k in t.keys() {
                    if !allowed.contains(&k.as_str()) {
                        return Err(cx.err(
                            span.clone(),
                            key,
                            format!(
                                "unknown sweep key `{k}`; this form takes: {}",
                                allowed.join(", ")
                            ),
                        ));
                    }
                }
                Ok(())
            };
            if has("result_of") {
                return Ok(vec![item(cx, key, &span, v.get_ref())?]);
            }
            if has("values") {
                allow(&["values"])?;
                return match &t["values"] {
                    toml::Value::Array(a) => a.iter().map(|x| item(cx, key, &span, x)).collect(),
                    _ => Err(cx.err(span, key, "`values` must be an array")),
                };
            }
            if has("pow") {
                allow(&["pow", "n", "from", "to", "times"])?;
                let base = num(cx, &span, key, t.get("pow"), "pow")?;
                let times = match t.get("times") {
                    None => 1.0,
                    v => num(cx, &span, key, v, "times")?,
                };
                if base <= 0.0 {
                    return Err(cx.err(span, key, "`pow` must be positive"));
                }
                let exps: Vec<f64> = if let Some(n) = t.get("n") {
                    match n {
                        toml::Value::Array(a) => a
                            .iter()
                            .map(|x| num(cx, &span, key, Some(x), "n"))
                            .collect::<Result<_, _>>()?,
                        _ => return Err(cx.err(span, key, "`n` must be an array of exponents")),
                    }
                } else {
                    let from = num(cx, &span, key, t.get("from"), "from")?;
                    let to = num(cx, &span, key, t.get("to"), "to")?;
                    if from.fract() != 0.0 || to.fract() != 0.0 || to < from || to - from > 1000.0 {
                        return Err(cx.err(
                            span,
                            key,
                            "`from` and `to` must be integers with from <= to",
                        ));
                    }
                    (from as i64..=to as i64).map(|e| e as f64).collect()
                };
                return Ok(exps
                    .into_iter()
                    .map(|e| Item::Literal(Value::from(times * base.powf(e))))
                    .collect());
            }
            if has("start") {
                allow(&["start", "stop", "step", "n"])?;
                let start = num(cx, &span, key, t.get("start"), "start")?;
                let stop = num(cx, &span, key, t.get("stop"), "stop")?;
                let values: Vec<f64> = match (t.get("step"), t.get("n")) {
                    (Some(step), None) => {
                        let step = num(cx, &span, key, Some(step), "step")?;
                        if step <= 0.0 || stop < start {
                            return Err(cx.err(
                                span,
                                key,
                                "a range needs step > 0 and stop >= start",
                            ));
                        }
                        let count = ((stop - start) / step + 1e-9).floor() as usize + 1;
                        if count > 100_000 {
                            return Err(cx.err(span, key, "the range has more than 100000 values"));
                        }
                        // Multiply, never accumulate: 0.25 + 7 x 0.25 must be exactly 2.0.
                        (0..count).map(|i| start + i as f64 * step).collect()
                    }
                    (None, Some(n)) => {
                        let n = num(cx, &span, key, Some(n), "n")?;
                        if n < 1.0 || n.fract() != 0.0 || n > 100_000.0 {
                            return Err(cx.err(span, key, "`n` must be a positive integer"));
                        }
                        let n = n as usize;
                        if n == 1 {
                            vec![start]
                        } else {
                            (0..n)
                                .map(|i| start + (stop - start) * i as f64 / (n - 1) as f64)
                                .collect()
                        }
                    }
                    _ => {
                        return Err(cx.err(span, key, "a range takes exactly one of `step` or `n`"))
                    }
                };
                return Ok(values
                    .into_iter()
                    .map(|x| Item::Literal(Value::from(x)))
                    .collect());
            }
            Err(cx.err(
                span,
                key,
                "a sweep table must be a range {start, stop, step|n}, a ladder {pow, n|from,to}, \
                 {values = [...]} or a dependent value {result_of, metric}",
            ))
        }
        scalar => Ok(vec![item(cx, key, &span, scalar)?]),
    }
}

fn item(
    cx: &Ctx,
    key: &str,
    span: &std::ops::Range<usize>,
    v: &toml::Value,
) -> Result<Item, StudyError> {
    let toml::Value::Table(t) = v else {
        return Ok(Item::Literal(to_json(v)));
    };
    if !t.contains_key("result_of") {
        return Err(cx.err(
            span.clone(),
            key,
            "a table inside a sweep list must be a dependent value {result_of, metric}",
        ));
    }
    for k in t.keys() {
        if !["result_of", "metric", "where", "match"].contains(&k.as_str()) {
            return Err(cx.err(
                span.clone(),
                key,
                format!("unknown key `{k}` in a dependent value; it takes result_of, metric, where, match"),
            ));
        }
    }
    let text = |k: &str| -> Result<String, StudyError> {
        match t.get(k) {
            Some(toml::Value::String(s)) => Ok(s.clone()),
            _ => Err(cx.err(
                span.clone(),
                key,
                format!("a dependent value needs `{k}` as a string"),
            )),
        }
    };
    let where_ = match t.get("where") {
        None => Vec::new(),
        Some(toml::Value::Table(w)) => w.iter().map(|(k, v)| (k.clone(), to_json(v))).collect(),
        Some(_) => {
            return Err(cx.err(
                span.clone(),
                key,
                "`where` must be a table of parameter values",
            ))
        }
    };
    let match_ = match t.get("match") {
        None => Vec::new(),
        Some(toml::Value::Array(a)) => a
            .iter()
            .map(|x| match x {
                toml::Value::String(s) => Ok(s.clone()),
                _ => Err(cx.err(span.clone(), key, "`match` must list parameter names")),
            })
            .collect::<Result<_, _>>()?,
        Some(_) => return Err(cx.err(span.clone(), key, "`match` must list parameter names")),
    };
    Ok(Item::Dep(DepRef {
        result_of: text("result_of")?,
        metric: text("metric")?,
        where_,
        match_,
        span: span.clone(),
    }))
}

type Point = Vec<(String, std::ops::Range<usize>, Item)>;

fn combine_axes(
    cx: &Ctx,
    sub: &str,
    combine: &str,
    axes: &[(String, std::ops::Range<usize>, Vec<Item>)],
    span: std::ops::Range<usize>,
) -> Result<Vec<Point>, StudyError> {
    if axes.is_empty() {
        return Ok(vec![Vec::new()]);
    }
    if combine == "zip" {
        let n = axes[0].2.len();
        if let Some((k, s, items)) = axes.iter().find(|a| a.2.len() != n) {
            return Err(cx.err(
                s.clone(),
                &format!("sub.{sub}.sweep.{k}"),
                format!(
                    "combine = \"zip\" needs sweeps of one length: `{}` has {n} values, `{k}` has {}",
                    axes[0].0,
                    items.len()
                ),
            ));
        }
        return Ok((0..n)
            .map(|i| {
                axes.iter()
                    .map(|(k, s, items)| (k.clone(), s.clone(), items[i].clone()))
                    .collect()
            })
            .collect());
    }
    let total: usize = axes.iter().map(|a| a.2.len()).product();
    if total > 100_000 {
        return Err(cx.err(
            span,
            &format!("sub.{sub}.sweep"),
            format!("the grid has {total} points (limit 100000)"),
        ));
    }
    let mut points: Vec<Point> = vec![Vec::new()];
    for (k, s, items) in axes {
        let mut next = Vec::with_capacity(points.len() * items.len());
        for p in &points {
            for it in items {
                let mut q = p.clone();
                q.push((k.clone(), s.clone(), it.clone()));
                next.push(q);
            }
        }
        points = next;
    }
    Ok(points)
}
