//! Resolution ladders: a study's `[[ladder]]` names a sub-study whose jobs differ in one
//! numerical setting (grid cells per length, a time-step fraction, a box size, …) and
//! the metrics to judge them by. For each rung and metric this computes the error against
//! the finest rung, a Richardson estimate where three rungs with one refinement ratio
//! allow it (with the observed order), and the rung's cost; the cheapest rung whose
//! errors are all under the tolerance is the one `jellybatch recommend` prints.
//!
//! ```toml
//! [[ladder]]
//! sub = "driven"                  # the rungs: this sub-study's jobs
//! by = "cells_per_length"         # the setting that differs between them
//! finest = "max"                  # "max" (default) or "min" (e.g. dt_fraction)
//! metrics = ["cycle1.mean_speed", "mean(cycle2..4.mean_speed)", "max(cycle1..4.contraction)"]
//! tolerance = 0.05                # relative error against the finest rung (default 0.05)
//! ```

use crate::db::JobRow;
use crate::model::number::fmt;
use crate::study::analyses::{LadderSpec, MetricExpr};
use serde_json::Value;

impl Rung {
    /// The rung's setting as a label: a number in its shortest form, an array as the
    /// study file writes it (`[5.0,9.0]`), since a box is not named by its width alone.
    pub fn label(&self) -> String {
        let setting = match &self.setting {
            Value::Array(_) => self.setting.to_string(),
            _ => fmt(self.at),
        };
        if self.also.is_empty() {
            setting
        } else {
            format!("{setting} {}", self.also)
        }
    }
}

/// One rung: a job of the ladder's sub-study.
#[derive(Clone, Debug)]
pub struct Rung {
    /// The job's key.
    pub key: String,
    /// Its value of the ladder's parameter; an array (a box) by the product of its
    /// components (its area or volume), see [`rung_at`].
    pub at: f64,
    /// That value as the study file would write it.
    pub setting: Value,
    /// The job's other swept values that are words or numbers (`frame=follow`): what
    /// tells apart rungs of a zipped sweep that share the ladder's setting.
    pub also: String,
    /// What the rung cost, in seconds of one core (see [`cost_seconds`]).
    pub cost_seconds: Option<f64>,
    /// Peak resident memory, kB.
    pub peak_rss_kb: Option<f64>,
    /// The metrics' values (None: missing, or the job did not succeed).
    pub values: Vec<Option<f64>>,
    /// Relative errors against the finest rung.
    pub errors: Vec<Option<f64>>,
    /// The job's state and reason, for rungs that did not succeed.
    pub state: String,
}

/// What a job cost, in seconds of one core: its CPU time summed over the attempts that
/// led to the result (`cpu_seconds_total`); for jobs run before that was recorded, the
/// CPU time of a job that ran in one attempt; else the solver's stepping wall time, which
/// is summed over resumes too but inflated when other work shared the cores (a ch. 3 job
/// at L/48: 677 s wall for 319 s of CPU).
pub fn cost_seconds(j: &JobRow) -> Option<f64> {
    j.metric("cpu_seconds_total", "cost")
        .or_else(|| {
            (j.attempts == 1)
                .then(|| j.metric("cpu_seconds", "cost"))
                .flatten()
        })
        .or_else(|| j.metric("wall_seconds", "cost"))
}

/// The rung to adopt among `rungs` (coarsest first, the finest last): the cheapest whose
/// errors, and those of every finer rung, are all within `tolerance`. A coarse rung that
/// lands near the finest by chance while a finer one is far off is not converged, it is
/// lucky (the ch. 3 box ladder at L/32: 3.1 % at 4L × 7L, 64 % at 5L × 9L). With no such
/// rung, the finest (if it measured every metric).
pub fn recommend(rungs: &[Rung], tolerance: f64) -> Option<usize> {
    let n = rungs.len();
    if n == 0 {
        return None;
    }
    let good = |r: &Rung| r.errors.iter().all(|e| e.is_some_and(|e| e <= tolerance));
    let converged_from = |i: usize| rungs[i..n - 1].iter().all(good);
    (0..n - 1)
        .filter(|&i| converged_from(i))
        .filter_map(|i| Some((rungs[i].cost_seconds?, i)))
        .min_by(|a, b| a.0.total_cmp(&b.0))
        .map(|(_, i)| i)
        .or_else(|| {
            rungs[n - 1]
                .values
                .iter()
                .all(Option::is_some)
                .then_some(n - 1)
        })
}

/// A Richardson estimate from the three finest rungs.
#[derive(Clone, Debug, PartialEq)]
pub struct Richardson {
    /// Observed order of convergence.
    pub order: f64,
    /// The extrapolated value.
    pub value: f64,
    /// The finest rung's relative error against it.
    pub finest_error: f64,
}

/// A ladder evaluated on its jobs.
#[derive(Clone, Debug)]
pub struct Evaluated {
    /// The ladder.
    pub spec: LadderSpec,
    /// Rungs, coarsest first.
    pub rungs: Vec<Rung>,
    /// Per metric, a Richardson estimate (if three rungs with one ratio allow it).
    pub richardson: Vec<Option<Richardson>>,
    /// Index of the cheapest rung under the tolerance for every metric, with every finer
    /// rung under it too (the finest rung if no cheaper one is); see [`recommend`].
    pub recommended: Option<usize>,
}

/// Richardson extrapolation from values at spacings `h1 < h2 < h3` (v1 the finest) with
/// one ratio `r = h2/h1 = h3/h2`; None if the differences change sign (no asymptotic
/// range) or the ratio is not constant.
pub fn richardson(h: [f64; 3], v: [f64; 3]) -> Option<Richardson> {
    let r = h[1] / h[0];
    if r.is_nan() || r <= 1.0 || ((h[2] / h[1]) / r - 1.0).abs() > 1e-6 {
        return None;
    }
    let (d21, d32) = (v[1] - v[0], v[2] - v[1]);
    if d21 == 0.0 || d32 / d21 <= 0.0 {
        return None;
    }
    let order = (d32 / d21).ln() / r.ln();
    if !order.is_finite() || order <= 0.0 {
        return None;
    }
    let value = v[0] - d21 / (r.powf(order) - 1.0);
    let finest_error = if value != 0.0 {
        ((v[0] - value) / value).abs()
    } else {
        f64::INFINITY
    };
    Some(Richardson {
        order,
        value,
        finest_error,
    })
}

/// The finest rung (last) and two coarser ones at spacings `r h` and `r² h`, the smallest
/// such `r`: the rungs a Richardson estimate can use.
fn richardson_triple(h: &[f64]) -> Option<[usize; 3]> {
    let f = h.len().checked_sub(1)?;
    let mut best: Option<(f64, [usize; 3])> = None;
    for a in 0..f {
        let r = h[a] / h[f];
        if r <= 1.0 {
            continue;
        }
        for b in 0..f {
            if ((h[b] / h[a]) / r - 1.0).abs() < 1e-6 && best.is_none_or(|(rb, _)| r < rb) {
                best = Some((r, [f, a, b]));
            }
        }
    }
    best.map(|b| b.1)
}

/// Where a setting stands on its ladder: a number as itself, an array of numbers (a box)
/// by their product. A box ladder whose rungs change the height at one width (or mix
/// heights and widths) is then ordered by the fluid it holds, which is also what a rung
/// costs; by the first component alone (the width) such rungs would tie.
pub fn rung_at(setting: &Value) -> Option<f64> {
    match setting {
        Value::Array(a) if !a.is_empty() => a.iter().map(Value::as_f64).product(),
        v => v.as_f64(),
    }
}

/// Evaluates a ladder on the jobs of its study.
pub fn evaluate(spec: &LadderSpec, jobs: &[JobRow]) -> Result<Evaluated, String> {
    let exprs: Vec<MetricExpr> = spec
        .metrics
        .iter()
        .map(|m| MetricExpr::parse(m))
        .collect::<Result<_, _>>()?;
    let finest_is_max = spec.finest != "min";
    let mut rungs: Vec<Rung> = jobs
        .iter()
        .filter(|j| j.sub == spec.sub)
        .filter_map(|j| {
            let setting = j
                .resolved
                .as_ref()
                .unwrap_or(&j.spec)
                .params
                .get(&spec.by)?;
            let at = rung_at(setting)?;
            let ok = j.state == "succeeded";
            Some(Rung {
                key: j.key.clone(),
                at,
                setting: setting.clone(),
                also: j
                    .labels
                    .iter()
                    .filter(|(k, v)| *k != &spec.by && (v.is_string() || v.is_number()))
                    .map(|(k, v)| match v {
                        Value::String(s) => format!("{k}={s}"),
                        v => format!("{k}={v}"),
                    })
                    .collect::<Vec<_>>()
                    .join(" "),
                cost_seconds: cost_seconds(j),
                peak_rss_kb: j.metric("peak_rss_kb", "cost"),
                values: exprs
                    .iter()
                    .map(|e| {
                        if ok {
                            e.eval(|n| j.metric(n, "physics"))
                        } else {
                            None
                        }
                    })
                    .collect(),
                errors: Vec::new(),
                state: match (&j.reason, ok) {
                    (_, true) => j.state.clone(),
                    (Some(r), false) => format!("{}: {r}", j.state),
                    (None, false) => j.state.clone(),
                },
            })
        })
        .collect();
    if rungs.is_empty() {
        return Err(format!(
            "sub-study `{}` has no jobs with `{}`",
            spec.sub, spec.by
        ));
    }
    // Coarsest first.
    rungs.sort_by(|a, b| {
        if finest_is_max {
            a.at.total_cmp(&b.at)
        } else {
            b.at.total_cmp(&a.at)
        }
    });
    let finest = rungs.last().expect("not empty").values.clone();
    for r in &mut rungs {
        r.errors = r
            .values
            .iter()
            .zip(&finest)
            .map(|(v, f)| match (v, f) {
                (Some(v), Some(f)) if *f != 0.0 => Some(((v - f) / f).abs()),
                _ => None,
            })
            .collect();
    }
    // Spacing ∝ 1/at when finer means larger (cells per length), ∝ at otherwise.
    let h: Vec<f64> = rungs
        .iter()
        .map(|r| if finest_is_max { 1.0 / r.at } else { r.at })
        .collect();
    let triple = richardson_triple(&h);
    let richardson = (0..exprs.len())
        .map(|m| {
            let [a, b, c] = triple?;
            let v = [
                rungs[a].values[m]?,
                rungs[b].values[m]?,
                rungs[c].values[m]?,
            ];
            richardson([h[a], h[b], h[c]], v)
        })
        .collect();
    let recommended = recommend(&rungs, spec.tolerance);
    Ok(Evaluated {
        spec: spec.clone(),
        rungs,
        richardson,
        recommended,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_box_stands_on_its_ladder_by_its_volume_so_heights_at_one_width_do_not_tie() {
        let at = |v: Value| rung_at(&v).unwrap();
        assert_eq!(at(serde_json::json!(32)), 32.0);
        assert_eq!(at(serde_json::json!([2.5, 2.5, 5.0])), 31.25);
        assert!(at(serde_json::json!([2.5, 2.5, 8.0])) < at(serde_json::json!([2.5, 2.5, 10.0])));
        assert!(at(serde_json::json!([2.5, 2.5, 15.0])) < at(serde_json::json!([4.0, 4.0, 8.0])));
        assert_eq!(rung_at(&serde_json::json!([2.5, "x"])), None);
        assert_eq!(rung_at(&serde_json::json!("lab")), None);
    }

    #[test]
    fn a_rung_is_recommended_only_if_every_finer_rung_agrees_too() {
        let rung = |at: f64, error: f64, wall: f64| Rung {
            key: format!("k{at}"),
            at,
            setting: Value::from(at),
            also: String::new(),
            cost_seconds: Some(wall),
            peak_rss_kb: None,
            values: vec![Some(1.0)],
            errors: vec![Some(error)],
            state: "succeeded".into(),
        };
        // The box ladder's pattern: the cheap rung is within 3 %, the next finer 64 % off.
        let lucky = vec![
            rung(2.0, 0.55, 36.0),
            rung(4.0, 0.03, 176.0),
            rung(5.0, 0.64, 145.0),
            rung(6.0, 0.0, 217.0),
        ];
        assert_eq!(recommend(&lucky, 0.05), Some(3));
        // Converging: the cheapest rung whose finer rungs all agree.
        let steady = vec![
            rung(2.0, 0.2, 10.0),
            rung(3.0, 0.04, 20.0),
            rung(4.0, 0.01, 40.0),
            rung(6.0, 0.0, 80.0),
        ];
        assert_eq!(recommend(&steady, 0.05), Some(1));
        assert_eq!(recommend(&steady, 0.5), Some(0));
    }

    #[test]
    fn richardson_recovers_the_limit_and_order_of_a_second_order_sequence() {
        // v(h) = 1 + 3 h²: exact limit 1, order 2.
        let h = [0.01, 0.02, 0.04];
        let v = h.map(|h| 1.0 + 3.0 * h * h);
        let r = richardson(h, v).unwrap();
        assert!(
            (r.order - 2.0).abs() < 1e-9 && (r.value - 1.0).abs() < 1e-12,
            "{r:?}"
        );
        // Oscillating differences: no estimate.
        assert!(richardson(h, [1.0, 1.1, 1.05]).is_none());
        // Unequal ratios: no estimate.
        assert!(richardson([0.01, 0.02, 0.05], v).is_none());
        // Rungs 16, 24, 32, 48, 64 cells per length: the estimate uses 64, 32 and 16.
        let h: Vec<f64> = [16.0, 24.0, 32.0, 48.0, 64.0]
            .iter()
            .map(|n| 1.0 / n)
            .collect();
        assert_eq!(richardson_triple(&h), Some([4, 2, 0]));
        assert_eq!(richardson_triple(&h[1..4]), None);
    }
}
