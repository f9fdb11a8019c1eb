//! Dependent values between sub-studies: each `{ result_of, metric, where, match }` is
//! matched to exactly one upstream job, then the jobs are put in dependency order (a cycle
//! is an error) and each dependent job's identity takes its upstream keys.

use super::error::Ctx;
use super::error::StudyError;
use super::planned::PlannedJob;
use super::sweeps::DepRef;
use crate::model::jobspec::DepSpec;
use crate::scene::Scene;
use serde_json::Value;
use std::collections::BTreeMap;

/// The sub-studies of a file, for matching: their names in file order and their modes.
pub(super) struct Subs<'a> {
    pub(super) names: &'a [String],
    pub(super) modes: &'a BTreeMap<String, String>,
}

/// Where each link of a job stands in the file: (parameter, span of its `result_of`), in
/// the order of the job's `upstream`.
pub(super) type LinkSpans = Vec<Vec<(String, std::ops::Range<usize>)>>;

/// Links each job's dependencies (`pending[i]`: parameter and reference, per job) to the
/// one upstream job each selects.
pub(super) fn link(
    cx: &Ctx,
    scene: Scene,
    keys: &[String],
    jobs: &mut [PlannedJob],
    pending: &[Vec<(String, DepRef)>],
    subs: &Subs,
) -> Result<LinkSpans, StudyError> {
    let (sub_names, sub_modes) = (subs.names, subs.modes);
    let mut spans: LinkSpans = vec![Vec::new(); jobs.len()];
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
                if !keys.iter().any(|x| x == k) {
                    return Err(cx.err(
                        d.span.clone(),
                        &key,
                        format!("where: unknown parameter `{k}`"),
                    ));
                }
            }
            for k in &d.match_ {
                if !keys.iter().any(|x| x == k) {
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
                    spans[i].push((param.clone(), d.span.clone()));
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
    Ok(spans)
}

/// Puts upstream jobs first (a cycle is an error) and fills in upstream keys, which are part
/// of a dependent job's identity.
pub(super) fn order_and_key(
    cx: &Ctx,
    jobs: Vec<PlannedJob>,
    spans: &LinkSpans,
) -> Result<Vec<PlannedJob>, StudyError> {
    let n = jobs.len();
    let mut order = Vec::with_capacity(n);
    let mut state = vec![0u8; n];
    /// Depth-first; a link back into the path is the cycle: (job, index of its link).
    fn visit(
        i: usize,
        jobs: &[PlannedJob],
        state: &mut [u8],
        order: &mut Vec<usize>,
    ) -> Result<(), (usize, usize)> {
        if state[i] == 2 {
            return Ok(());
        }
        state[i] = 1;
        for (k, &u) in jobs[i].upstream.iter().enumerate() {
            if state[u] == 1 {
                return Err((i, k));
            }
            visit(u, jobs, state, order)?;
        }
        state[i] = 2;
        order.push(i);
        Ok(())
    }
    for i in 0..n {
        if let Err((j, k)) = visit(i, &jobs, &mut state, &mut order) {
            let (param, span) = spans[j][k].clone();
            return Err(cx.err(
                span,
                &format!("sub.{}.sweep.{param}", jobs[j].sub),
                format!(
                    "result_of = \"{}\" closes a cycle: the sub-studies depend on each other",
                    jobs[jobs[j].upstream[k]].sub
                ),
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
            d.upstream_key = out[u].key.clone();
        }
        // Its identity is complete now: computed once, read by plan and submit.
        job.key = job.spec.key();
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
