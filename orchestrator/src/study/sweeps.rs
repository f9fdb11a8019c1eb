//! Sweep axes of a sub-study (`[sub.sweep]`): lists, ranges `{start, stop, step|n}`,
//! ladders `{pow, n|from,to}`, `{values}` and dependent values `{result_of, metric}`, and
//! how axes combine into points (a grid or zipped).

use super::error::Ctx;
use super::error::StudyError;
use serde_json::Value;
use toml::Spanned;

/// A sweep value before expansion: a literal or a reference to another job's result.
#[derive(Clone, Debug)]
pub(super) enum Item {
    /// A value.
    Literal(Value),
    /// Another job's result.
    Dep(DepRef),
}

/// `{ result_of, metric, where, match }`: a metric of the one job of another sub-study
/// that the filters select.
#[derive(Clone, Debug)]
pub(super) struct DepRef {
    pub(super) result_of: String,
    pub(super) metric: String,
    pub(super) where_: Vec<(String, Value)>,
    pub(super) match_: Vec<String>,
    pub(super) span: std::ops::Range<usize>,
}

/// A TOML value as JSON (job parameters are JSON).
pub(super) fn to_json(v: &toml::Value) -> Value {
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
pub(super) fn sweep_items(
    cx: &Ctx,
    key: &str,
    v: &Spanned<toml::Value>,
) -> Result<Vec<Item>, StudyError> {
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
    // A table with neither key is a value of a table-valued key (a fringe), taken as
    // written; the scene checks its fields.
    if !t.contains_key("result_of") && !t.contains_key("metric") {
        return Ok(Item::Literal(to_json(v)));
    }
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

/// One point of a sub-study's sweep: (parameter, span of its sweep, value) per axis.
pub(super) type Point = Vec<(String, std::ops::Range<usize>, Item)>;

/// The points of the sweep axes, as a grid or zipped (`combine`).
pub(super) fn combine_axes(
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

#[cfg(test)]
mod tests {
    use std::path::Path;

    const ZIPPED_FRINGES: &str = r#"
study = { name = "far", scene = "ch3", description = "boxes that differ in frame and fringe" }
[[sub]]
name = "box"
mode = "driven"
cycles = 2
combine = "zip"
[sub.sweep]
domain = [[3.0, 5.0], [3.0, 8.0]]
frame = ["lab", "follow"]
fringe = [{ start = 0.0, thickness = 0.75, strength = 0.0 }, { start = 7.25, thickness = 0.75, strength = 10.0 }]
"#;

    #[test]
    fn a_table_in_a_sweep_list_is_a_value_unless_it_names_a_result() {
        let study = crate::study::parse(Path::new("far.toml"), ZIPPED_FRINGES).unwrap();
        assert_eq!(study.jobs.len(), 2);
        let fringe = &study.jobs[1].spec.params["fringe"];
        assert_eq!(fringe["start"], 7.25);
        assert_eq!(fringe["strength"], 10.0);
        assert_eq!(study.jobs[1].spec.params["frame"], "follow");
        assert_ne!(study.jobs[0].key, study.jobs[1].key);

        // A fringe the scene cannot read is refused at the key, as in `set`.
        let bad = ZIPPED_FRINGES.replace("strength = 10.0", "strenght = 10.0");
        let e = crate::study::parse(Path::new("far.toml"), &bad).unwrap_err();
        assert!(e.to_string().contains("fringe"), "{e}");

        // A dependent value that lost its `result_of` is still an error, not a value.
        let lost = ZIPPED_FRINGES.replace(
            "{ start = 7.25, thickness = 0.75, strength = 10.0 }",
            "{ metric = \"window.mean_speed\" }",
        );
        let e = crate::study::parse(Path::new("far.toml"), &lost).unwrap_err();
        assert!(e.to_string().contains("dependent value"), "{e}");
    }
}
