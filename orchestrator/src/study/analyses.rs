//! The analysis tables of a study file, as plain data: `[[ladder]]` (a resolution ladder,
//! judged by `analysis::ladder`) and `[[stability]]` (a stability map, drawn by
//! `analysis::stability`), with the metric expressions a ladder names.

use super::error::{Ctx, StudyError};
use crate::scene::Scene;
use serde::Deserialize;
use std::collections::BTreeMap;
use toml::Spanned;

/// The `[[name]]` tables of a study file's text (e.g. its ladders), the rest ignored:
/// what `report` and `recommend` read back from the text stored with a study.
pub fn tables_of<T: serde::de::DeserializeOwned>(text: &str, name: &str) -> Result<Vec<T>, String> {
    let v: toml::Value = toml::from_str(text).map_err(|e| e.message().to_string())?;
    match v.get(name) {
        None => Ok(Vec::new()),
        Some(t) => t
            .clone()
            .try_into()
            .map_err(|e: toml::de::Error| format!("[[{name}]]: {}", e.message())),
    }
}

/// One `[[ladder]]` table.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct LadderSpec {
    /// The sub-study whose jobs are the rungs.
    pub sub: String,
    /// The parameter that differs between rungs.
    pub by: String,
    /// Which end is finest: "max" or "min".
    #[serde(default = "default_finest")]
    pub finest: String,
    /// Metric expressions: a metric name, or `mean(…)`, `max(…)`, `min(…)` of a cycle
    /// range `cycleA..B.field`.
    pub metrics: Vec<String>,
    /// Relative error under which a rung is good enough.
    #[serde(default = "default_tolerance")]
    pub tolerance: f64,
}

fn default_finest() -> String {
    "max".into()
}

fn default_tolerance() -> f64 {
    0.05
}

/// The ladders of a study file's text (the rest of the file is ignored here).
pub fn ladders_of(text: &str) -> Result<Vec<LadderSpec>, String> {
    tables_of(text, "ladder")
}

/// A metric expression, parsed.
#[derive(Clone, Debug, PartialEq)]
pub enum MetricExpr {
    /// One metric by name.
    Name(String),
    /// An aggregate over cycles `from..=to` of `cycleN.field`.
    Cycles {
        /// "mean", "max" or "min".
        op: String,
        /// First cycle.
        from: u32,
        /// Last cycle.
        to: u32,
        /// The per-cycle field.
        field: String,
    },
}

impl MetricExpr {
    /// Parses `name` or `op(cycleA..B.field)`.
    pub fn parse(s: &str) -> Result<Self, String> {
        let s = s.trim();
        let Some((op, rest)) = s.split_once('(') else {
            return if s.is_empty() {
                Err("an empty metric".into())
            } else {
                Ok(MetricExpr::Name(s.to_string()))
            };
        };
        let bad = || format!("`{s}`: expected mean|max|min(cycleA..B.field)");
        if !matches!(op, "mean" | "max" | "min") {
            return Err(bad());
        }
        let inner = rest.strip_suffix(')').ok_or_else(bad)?;
        let range = inner.strip_prefix("cycle").ok_or_else(bad)?;
        let (a, rest) = range.split_once("..").ok_or_else(bad)?;
        let (b, field) = rest.split_once('.').ok_or_else(bad)?;
        let (from, to): (u32, u32) = (a.parse().map_err(|_| bad())?, b.parse().map_err(|_| bad())?);
        if from == 0 || to < from || field.is_empty() {
            return Err(bad());
        }
        Ok(MetricExpr::Cycles {
            op: op.to_string(),
            from,
            to,
            field: field.to_string(),
        })
    }

    /// A metric name it reads (for checking against the scene's metrics).
    pub fn sample_name(&self) -> String {
        match self {
            MetricExpr::Name(n) => n.clone(),
            MetricExpr::Cycles { from, field, .. } => format!("cycle{from}.{field}"),
        }
    }

    /// Its value from a lookup of metrics by name (None if any part is missing).
    pub fn eval(&self, get: impl Fn(&str) -> Option<f64>) -> Option<f64> {
        match self {
            MetricExpr::Name(n) => get(n),
            MetricExpr::Cycles {
                op,
                from,
                to,
                field,
            } => {
                let v: Option<Vec<f64>> = (*from..=*to)
                    .map(|c| get(&format!("cycle{c}.{field}")))
                    .collect();
                let v = v?;
                Some(match op.as_str() {
                    "mean" => v.iter().sum::<f64>() / v.len() as f64,
                    "max" => v.iter().copied().fold(f64::NEG_INFINITY, f64::max),
                    _ => v.iter().copied().fold(f64::INFINITY, f64::min),
                })
            }
        }
    }
}

/// One `[[stability]]` table.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct StabilitySpec {
    /// The sub-study of the map.
    pub sub: String,
    /// The stiffness (or Re) parameter.
    pub x: String,
    /// The time-step parameter, a multiple of the estimate.
    #[serde(default = "default_y")]
    pub y: String,
}

fn default_y() -> String {
    "dt_fraction".into()
}

/// The stability maps of a study file's text.
pub fn maps_of(text: &str) -> Result<Vec<StabilitySpec>, String> {
    tables_of(text, "stability")
}

/// Checks the `[[ladder]]` and `[[stability]]` tables against the study's sub-studies
/// (`sub_modes`: name → mode, `sub_names` in file order) and the scene's parameters
/// (`keys`) and metrics.
#[allow(clippy::too_many_arguments)]
pub(super) fn check(
    cx: &Ctx,
    scene: Scene,
    keys: &[String],
    ladders: &[Spanned<LadderSpec>],
    maps: &[Spanned<StabilitySpec>],
    sub_modes: &BTreeMap<String, String>,
    sub_names: &[String],
) -> Result<(), StudyError> {
    for l in ladders {
        let (spec, span) = (l.get_ref(), l.span());
        let Some(mode) = sub_modes.get(&spec.sub) else {
            return Err(cx.err(
                span,
                "ladder.sub",
                format!(
                    "names sub-study `{}`, which does not exist; the sub-studies are: {}",
                    spec.sub,
                    sub_names.join(", ")
                ),
            ));
        };
        if !keys.contains(&spec.by) {
            return Err(cx.err(
                span,
                "ladder.by",
                format!("unknown parameter `{}`", spec.by),
            ));
        }
        if spec.finest != "max" && spec.finest != "min" {
            return Err(cx.err(span, "ladder.finest", "must be \"max\" or \"min\""));
        }
        if !(spec.tolerance > 0.0 && spec.tolerance < 1.0) {
            return Err(cx.err(span, "ladder.tolerance", "must be between 0 and 1"));
        }
        if spec.metrics.is_empty() {
            return Err(cx.err(span, "ladder.metrics", "name at least one metric"));
        }
        for m in &spec.metrics {
            let e = MetricExpr::parse(m).map_err(|r| cx.err(span.clone(), "ladder.metrics", r))?;
            if !scene.has_metric(mode, &e.sample_name()) {
                return Err(cx.err(
                    span.clone(),
                    "ladder.metrics",
                    format!("sub-study `{}` ({mode}) does not report `{m}`", spec.sub),
                ));
            }
        }
    }
    for m in maps {
        let (spec, span) = (m.get_ref(), m.span());
        if !sub_modes.contains_key(&spec.sub) {
            return Err(cx.err(
                span,
                "stability.sub",
                format!(
                    "names sub-study `{}`, which does not exist; the sub-studies are: {}",
                    spec.sub,
                    sub_names.join(", ")
                ),
            ));
        }
        for (k, v) in [("stability.x", &spec.x), ("stability.y", &spec.y)] {
            if !keys.contains(v) {
                return Err(cx.err(span.clone(), k, format!("unknown parameter `{v}`")));
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn metric_expressions_parse_and_aggregate_cycle_ranges() {
        let e = MetricExpr::parse("mean(cycle2..4.mean_speed)").unwrap();
        let get = |n: &str| match n {
            "cycle2.mean_speed" => Some(1.0),
            "cycle3.mean_speed" => Some(2.0),
            "cycle4.mean_speed" => Some(6.0),
            _ => None,
        };
        assert_eq!(e.eval(get), Some(3.0));
        assert_eq!(
            MetricExpr::parse("max(cycle2..4.mean_speed)")
                .unwrap()
                .eval(get),
            Some(6.0)
        );
        assert_eq!(
            MetricExpr::parse("mean(cycle2..5.mean_speed)")
                .unwrap()
                .eval(get),
            None
        );
        assert!(MetricExpr::parse("avg(cycle2..4.x)").is_err());
        assert!(MetricExpr::parse("mean(cycle4..2.x)").is_err());
        assert_eq!(
            MetricExpr::parse("window.cot").unwrap(),
            MetricExpr::Name("window.cot".into())
        );
    }

    #[test]
    fn ladders_are_read_from_a_study_text() {
        let text = r#"
[study]
name = "x"
scene = "ch3"
[[ladder]]
sub = "driven"
by = "cells_per_length"
metrics = ["cycle1.mean_speed"]
"#;
        let l = ladders_of(text).unwrap();
        assert_eq!(l.len(), 1);
        assert_eq!(l[0].finest, "max");
        assert_eq!(l[0].tolerance, 0.05);
        assert!(ladders_of("[[ladder]]\nsub = 1").is_err());
    }

    #[test]
    fn maps_are_read_from_a_study_text() {
        let m = maps_of("[[stability]]\nsub = \"map\"\nx = \"kb_scale\"\n").unwrap();
        assert_eq!(m[0].y, "dt_fraction");
        assert!(maps_of("[[stability]]\nsub = \"map\"\nx = \"kb_scale\"\nz = 1\n").is_err());
    }
}
