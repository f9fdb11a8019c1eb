//! Stability maps: a study's `[[stability]]` names a sub-study that sweeps the time step
//! (as a fraction of the solver's stable-step estimate) against a stiffness or the
//! Reynolds number. Each job's outcome — stable, or diverged with its typed reason and
//! time — becomes a point of the map; per stiffness the measured boundary lies between the
//! largest stable and the smallest diverged step, and the estimate is the line `y = 1`.
//!
//! ```toml
//! [[stability]]
//! sub = "map"
//! x = "kb_scale"           # the stiffness (or Re) axis
//! y = "dt_fraction"        # the step as a multiple of the estimate
//! ```

use crate::chart::{MapChart, Series, Style};
use crate::db::JobRow;
use crate::study::analyses::StabilitySpec;

/// The kind of a job's outcome, from its state and recorded reason.
pub fn outcome_kind(state: &str, reason: Option<&str>) -> String {
    match state {
        "succeeded" => "stable".into(),
        "diverged" => {
            let r = reason.unwrap_or("");
            let kind = if r.contains("CFL") {
                "CFL exceeded"
            } else if r.contains("inverted") {
                "inverted element"
            } else if r.contains("non-finite") || r.contains("NaN") {
                "not finite"
            } else if r.contains("apart") {
                "markers apart"
            } else if r.contains("step collapsed") {
                "step collapsed"
            } else {
                "other"
            };
            format!("diverged: {kind}")
        }
        other => other.to_string(),
    }
}

/// The time a diverged job stopped, from its reason (`… at t = T`).
pub fn diverged_time(reason: Option<&str>) -> Option<f64> {
    reason?.rsplit_once("at t = ")?.1.trim().parse().ok()
}

/// The measured boundary at one stiffness.
#[derive(Clone, Debug, PartialEq)]
pub struct Boundary {
    /// The stiffness (x) value.
    pub x: f64,
    /// The largest step below every diverged one that ran stable.
    pub stable: Option<f64>,
    /// The smallest step that diverged.
    pub diverged: Option<f64>,
}

/// An evaluated map.
#[derive(Clone, Debug)]
pub struct Map {
    /// The spec.
    pub spec: StabilitySpec,
    /// `(x, y, outcome kind, diverged time)` per finished job.
    pub points: Vec<(f64, f64, String, Option<f64>)>,
    /// The boundary per x, in increasing x.
    pub boundaries: Vec<Boundary>,
}

/// Evaluates a map on the jobs of its study (unfinished jobs are left out).
pub fn evaluate(spec: &StabilitySpec, jobs: &[JobRow]) -> Map {
    let points: Vec<(f64, f64, String, Option<f64>)> = jobs
        .iter()
        .filter(|j| j.sub == spec.sub && matches!(j.state.as_str(), "succeeded" | "diverged"))
        .filter_map(|j| {
            Some((
                j.param(&spec.x)?,
                j.param(&spec.y)?,
                outcome_kind(&j.state, j.reason.as_deref()),
                diverged_time(j.reason.as_deref()),
            ))
        })
        .collect();
    let mut xs: Vec<f64> = points.iter().map(|p| p.0).collect();
    xs.sort_by(f64::total_cmp);
    xs.dedup();
    let boundaries = xs
        .into_iter()
        .map(|x| {
            let at: Vec<&(f64, f64, String, Option<f64>)> =
                points.iter().filter(|p| p.0 == x).collect();
            let diverged = at
                .iter()
                .filter(|p| p.2 != "stable")
                .map(|p| p.1)
                .fold(None, |m: Option<f64>, y| Some(m.map_or(y, |m| m.min(y))));
            let stable = at
                .iter()
                .filter(|p| p.2 == "stable" && diverged.is_none_or(|d| p.1 < d))
                .map(|p| p.1)
                .fold(None, |m: Option<f64>, y| Some(m.map_or(y, |m| m.max(y))));
            Boundary {
                x,
                stable,
                diverged,
            }
        })
        .collect();
    Map {
        spec: spec.clone(),
        points,
        boundaries,
    }
}

impl Map {
    /// The map as a chart: one category per outcome kind, the estimate (`y = 1`) and the
    /// measured boundary (midway between the last stable and first diverged step, in log
    /// terms) as lines.
    pub fn chart(&self, title: &str) -> MapChart {
        let mut categories: Vec<(String, Vec<(f64, f64)>)> = Vec::new();
        for (x, y, kind, _) in &self.points {
            match categories.iter_mut().find(|c| &c.0 == kind) {
                Some(c) => c.1.push((*x, *y)),
                None => categories.push((kind.clone(), vec![(*x, *y)])),
            }
        }
        categories.sort_by(|a, b| {
            (a.0 != "stable")
                .cmp(&(b.0 != "stable"))
                .then(a.0.cmp(&b.0))
        });
        let xs: Vec<f64> = self.boundaries.iter().map(|b| b.x).collect();
        let (lo, hi) = (
            xs.first().copied().unwrap_or(1.0),
            xs.last().copied().unwrap_or(1.0),
        );
        let boundary: Vec<(f64, f64)> = self
            .boundaries
            .iter()
            .filter_map(|b| match (b.stable, b.diverged) {
                (Some(s), Some(d)) => Some((b.x, (s * d).sqrt())),
                _ => None,
            })
            .collect();
        let log_x = lo > 0.0 && hi / lo >= 8.0;
        MapChart {
            title: title.to_string(),
            x_label: self.spec.x.clone(),
            y_label: format!("{} (time step / stable estimate)", self.spec.y),
            log_x,
            log_y: true,
            categories,
            lines: vec![
                Series::new(
                    "stable-step estimate",
                    vec![(lo * 0.5, 1.0), (hi * 2.0, 1.0)],
                    Style::Line,
                ),
                Series::new("measured boundary", boundary, Style::LinePoints),
            ],
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn outcome_kinds_and_times_come_from_the_recorded_reason() {
        let r = "CFL number 5.026 above the limit 1 at t = 0.4312";
        assert_eq!(outcome_kind("diverged", Some(r)), "diverged: CFL exceeded");
        assert_eq!(diverged_time(Some(r)), Some(0.4312));
        assert_eq!(
            outcome_kind("diverged", Some("element 5 inverted (J = -1e-2) at t = 1")),
            "diverged: inverted element"
        );
        assert_eq!(outcome_kind("succeeded", None), "stable");
        assert_eq!(diverged_time(None), None);
    }
}
