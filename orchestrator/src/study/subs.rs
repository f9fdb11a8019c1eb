//! `[base]` and the `[[sub]]` tables: each sub-study's mode, cycles, fixed values and sweep
//! points expand into planned jobs, every value checked against the scene's parameters and
//! every error pointed at the key it came from.

use super::error::Ctx;
use super::error::StudyError;
use super::file::SubToml;
use super::planned::PlannedJob;
use super::sweeps::{combine_axes, sweep_items, to_json, DepRef, Item};
use crate::model::jobspec::JobSpec;
use crate::scene::Scene;
use serde_json::Value;
use std::collections::BTreeMap;
use toml::Spanned;

/// The parameters a study may set: the scene's keys.
pub(super) struct Params {
    pub(super) scene: Scene,
    pub(super) keys: Vec<String>,
}

/// `(parameter, span of its value, value)` for each key of a table of parameters.
pub(super) type Sets = Vec<(String, std::ops::Range<usize>, Value)>;

impl Params {
    /// The parameters of `scene`.
    pub(super) fn of(scene: Scene) -> Params {
        Params {
            scene,
            keys: scene.keys(),
        }
    }

    /// Checks that `k` (in table `section`) is a parameter of the scene.
    pub(super) fn check(
        &self,
        cx: &Ctx,
        k: &Spanned<String>,
        section: &str,
    ) -> Result<(), StudyError> {
        if self.keys.iter().any(|x| x == k.get_ref()) {
            Ok(())
        } else {
            Err(cx.err(
                k.span(),
                &format!("{section}.{}", k.get_ref()),
                format!(
                    "unknown parameter of scene `{}`; the parameters are: {}",
                    self.scene.name(),
                    self.keys.join(", ")
                ),
            ))
        }
    }

    /// Adds the parameters of a table (`section`) to `sets`, replacing any already there.
    pub(super) fn add_table(
        &self,
        cx: &Ctx,
        table: &BTreeMap<Spanned<String>, Spanned<toml::Value>>,
        section: &str,
        sets: &mut Sets,
    ) -> Result<(), StudyError> {
        for (k, v) in table {
            self.check(cx, k, section)?;
            sets.retain(|(b, _, _)| b != k.get_ref());
            sets.push((k.get_ref().clone(), v.span(), to_json(v.get_ref())));
        }
        Ok(())
    }
}

/// The sub-studies expanded: their jobs (dependencies not yet linked) and names and modes.
#[derive(Default)]
pub(super) struct Expanded {
    pub(super) jobs: Vec<PlannedJob>,
    /// Per job, its dependent values: (parameter, reference).
    pub(super) pending: Vec<Vec<(String, DepRef)>>,
    pub(super) sub_names: Vec<String>,
    pub(super) sub_modes: BTreeMap<String, String>,
}

/// Expands every sub-study; dependencies are matched afterwards, once all jobs exist.
pub(super) fn expand(
    cx: &Ctx,
    params: &Params,
    base: &Sets,
    subs: &[Spanned<SubToml>],
    max_cycles: f64,
) -> Result<Expanded, StudyError> {
    let mut out = Expanded::default();
    for sub in subs {
        let s = sub.get_ref();
        let sname = s.name.get_ref().trim().to_string();
        if sname.is_empty() {
            return Err(cx.err(s.name.span(), "sub.name", "must not be empty"));
        }
        if out.sub_names.contains(&sname) {
            return Err(cx.err(
                s.name.span(),
                "sub.name",
                format!("sub-study `{sname}` is defined twice"),
            ));
        }
        let ctx_key = |k: &str| format!("sub.{sname}.{k}");
        params
            .scene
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
        params
            .scene
            .check_cycles(cycles)
            .map_err(|e| cx.err(s.cycles.span(), &ctx_key("cycles"), e.to_string()))?;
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
            params.check(cx, k, &format!("sub.{sname}.set"))?;
            fixed.push((k.get_ref().clone(), v.span(), to_json(v.get_ref())));
        }
        let mut axes: Vec<(String, std::ops::Range<usize>, Vec<Item>)> = Vec::new();
        for (k, v) in &s.sweep {
            params.check(cx, k, &format!("sub.{sname}.sweep"))?;
            let key = ctx_key(&format!("sweep.{}", k.get_ref()));
            let items = sweep_items(cx, &key, v)?;
            if items.is_empty() {
                return Err(cx.err(v.span(), &key, "the sweep is empty"));
            }
            axes.push((k.get_ref().clone(), v.span(), items));
        }
        let points = combine_axes(cx, &sname, &combine, &axes, sub.span())?;
        for point in points {
            let mut sets: Vec<(String, Value)> = Vec::new();
            // (parameter, its full key in the file, span) to point errors at their source.
            let mut spans: Vec<(String, String, std::ops::Range<usize>)> = Vec::new();
            for (k, span, v) in base {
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
            let resolved = params.scene.resolve(&sets).map_err(|e| {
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
            let cost_seconds = params.scene.estimate_seconds(&resolved, &mode, cycles);
            out.jobs.push(PlannedJob {
                sub: sname.clone(),
                labels,
                spec: JobSpec {
                    scene: params.scene.name().to_string(),
                    mode,
                    cycles,
                    params: resolved,
                    deps: Vec::new(),
                },
                key: String::new(),
                upstream: Vec::new(),
                cost_seconds,
            });
            out.pending.push(deps);
        }
        out.sub_modes
            .insert(sname.clone(), s.mode.get_ref().clone());
        out.sub_names.push(sname);
    }

    Ok(out)
}
