//! Which swept parameter goes on a chart's x axis, which name its curves, whether an axis
//! is logarithmic, and the axis texts (symbol and unit) of parameters and metrics.

use super::values::param;
use crate::db::JobRow;
use crate::model::quantity;
use std::collections::BTreeMap;

/// Whether an axis reads best on a log scale: a geometric ladder, or positive values that
/// span more than a decade and a quarter (Re = 500 … 16 000).
pub(super) fn log_axis(xs: &[f64]) -> bool {
    let lo = xs.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = xs.iter().copied().fold(0.0, f64::max);
    geometric(xs) || (lo > 0.0 && hi / lo >= 20.0)
}

/// Whether the distinct values form a geometric ladder of three or more.
pub(super) fn geometric(xs: &[f64]) -> bool {
    let mut v: Vec<f64> = xs.to_vec();
    v.sort_by(f64::total_cmp);
    v.dedup();
    if v.len() < 3 || v[0] <= 0.0 {
        return false;
    }
    let r = v[1] / v[0];
    r > 1.0 && v.windows(2).all(|w| ((w[1] / w[0]) / r - 1.0).abs() < 1e-6)
}

/// The swept keys of a sub-study and, for each, its distinct numeric values.
pub(super) fn axes(jobs: &[&JobRow]) -> Vec<(String, Vec<f64>)> {
    let mut keys: BTreeMap<String, Vec<f64>> = BTreeMap::new();
    for j in jobs {
        for k in j.labels.keys() {
            if let Some(x) = param(j, k) {
                let e = keys.entry(k.clone()).or_default();
                if !e.contains(&x) {
                    e.push(x);
                }
            }
        }
    }
    let mut v: Vec<(String, Vec<f64>)> = keys.into_iter().collect();
    // The axis with the most values goes on x; the rest name the curves.
    v.sort_by(|a, b| b.1.len().cmp(&a.1.len()).then(a.0.cmp(&b.0)));
    v
}

/// The swept keys that name a sub-study's curves: all but x and the keys swept together
/// with it (`combine = "zip"`), which take one value per x and so would split one curve
/// into points of their own.
pub(super) fn curve_keys(jobs: &[&JobRow], xkey: &str, rest: &[(String, Vec<f64>)]) -> Vec<String> {
    rest.iter()
        .map(|a| a.0.clone())
        .filter(|k| !follows(jobs, xkey, k))
        .collect()
}

/// Whether `key` takes a single value (absent, at its default, counting as one) for each
/// value of `x` among the jobs.
fn follows(jobs: &[&JobRow], x: &str, key: &str) -> bool {
    let mut seen: Vec<(f64, Option<f64>)> = Vec::new();
    for j in jobs {
        let Some(xv) = param(j, x) else { continue };
        let kv = param(j, key);
        match seen.iter().find(|(a, _)| *a == xv) {
            Some((_, b)) if *b != kv => return false,
            Some(_) => {}
            None => seen.push((xv, kv)),
        }
    }
    true
}

/// `name [unit]`, or the name alone for a pure number.
fn with_unit(name: &str, unit: &str) -> String {
    if unit.is_empty() || unit == "1" {
        name.to_string()
    } else {
        format!("{name} [{unit}]")
    }
}

/// A parameter's symbol in the seed (`k_b / k_b,ref`, `Re`), or its key.
pub(super) fn symbol(scene: &str, key: &str) -> String {
    quantity::parameter(scene, key)
        .map(|q| q.symbol)
        .filter(|s| !s.is_empty())
        .map_or_else(|| key.to_string(), str::to_string)
}

/// The x-axis text of a swept parameter: its symbol and unit (`f [1/s]`).
pub(super) fn param_axis(scene: &str, key: &str) -> String {
    let unit = quantity::parameter(scene, key).map_or("", |q| q.unit);
    with_unit(&symbol(scene, key), unit)
}

/// The y-axis text of a plotted metric: its label and unit.
pub(super) fn metric_axis(scene: &str, label: &str, name: &str, inverse: bool) -> String {
    let unit = quantity::metric(scene, name).map_or("", |q| q.unit);
    match (inverse, unit) {
        (true, "1") | (true, "") => label.to_string(),
        (true, u) => format!("{label} [1/({u})]"),
        (false, u) => with_unit(label, u),
    }
}
