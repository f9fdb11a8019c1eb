//! A job's numbers as a report reads them: its parameters as run, its metrics (the last
//! cycle's where a name asks for it), and its stored time series.

use crate::db::JobRow;
use crate::model::metric;
use std::collections::BTreeMap;

/// `name` with `{last}` replaced by the job's last cycle.
pub(super) fn metric_name(j: &JobRow, name: &str) -> String {
    metric::at_last_cycle(name, j.spec.cycles)
}

/// A physics metric of the job's accepted attempt. The cycle-mean turning rates of jobs
/// that ran before the solver reported them come from the stored series, through the
/// solver's own function.
pub(super) fn metric(j: &JobRow, name: &str) -> Option<f64> {
    let name = metric_name(j, name);
    j.metric(&name, "physics")
        .or_else(|| series_metric(j, &name))
}

fn series_metric(j: &JobRow, name: &str) -> Option<f64> {
    let column = match name {
        "turn_rate_mean_deg" => "offset_deg",
        "tilt_rate_mean_deg" => "tilt_deg",
        _ => return None,
    };
    if j.state != "succeeded" {
        return None;
    }
    let cols = read_series(j.series.as_deref()?)?;
    let samples: Vec<(f64, f64)> = cols
        .get("t")?
        .iter()
        .copied()
        .zip(cols.get(column)?.iter().copied())
        .collect();
    solver::scenes::oblate_bell::cycle_mean_rate(
        &samples,
        j.spec.cycles.round() as usize,
        param(j, "frequency")?,
    )
}

/// A parameter as run (see [`JobRow::param`]).
pub(super) fn param(j: &JobRow, key: &str) -> Option<f64> {
    j.param(key)
}

/// A job's time series (`series.csv`) as named columns.
pub(super) fn read_series(path: &std::path::Path) -> Option<BTreeMap<String, Vec<f64>>> {
    let mut r = csv::Reader::from_path(path).ok()?;
    let names: Vec<String> = r.headers().ok()?.iter().map(str::to_string).collect();
    let mut cols: Vec<Vec<f64>> = vec![Vec::new(); names.len()];
    for rec in r.records() {
        for (c, v) in cols.iter_mut().zip(rec.ok()?.iter()) {
            c.push(v.parse().ok()?);
        }
    }
    Some(names.into_iter().zip(cols).collect())
}
