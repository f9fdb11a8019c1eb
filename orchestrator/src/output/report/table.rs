//! A sub-study's table: one row per job, its swept values, state and plotted metrics,
//! printed in the terminal (and put on the page by the caller).

use super::axes::axes;
use super::values::{metric, metric_name, param};
use crate::db::JobRow;
use crate::model::metric::plotted;
use crate::model::number::fmt;

/// A table row's cells and the reason of a job that did not succeed.
pub(super) type TableRow = (Vec<String>, Option<String>);

/// A sub-study's table: key, swept values, state, the plotted metrics; and per row the
/// reason of a job that did not succeed.
pub(super) fn table(jobs: &[&JobRow]) -> Option<(Vec<String>, Vec<TableRow>)> {
    let first = jobs.first()?;
    let keys: Vec<String> = axes(jobs).into_iter().map(|a| a.0).collect();
    let metrics = plotted(&first.spec.mode);
    let mut header: Vec<String> = vec!["key".into()];
    header.extend(keys.iter().cloned());
    header.push("state".into());
    header.extend(
        metrics
            .iter()
            .map(|m| metric_name(first, m.name).replace(".", " ")),
    );
    let mut rows = Vec::new();
    for j in jobs {
        let mut row: Vec<String> = vec![j.key[..10].to_string()];
        for k in &keys {
            // A parameter at its default is left out of the job's JSON (so that adding
            // an option kept old jobs' keys): say so rather than leave the cell blank.
            row.push(param(j, k).map(fmt).unwrap_or_else(|| "default".into()));
        }
        row.push(j.state.clone());
        for m in metrics {
            row.push(match (j.state.as_str(), metric(j, m.name)) {
                ("succeeded", Some(v)) => fmt(v),
                ("succeeded", None) => "-".into(),
                _ => String::new(),
            });
        }
        let reason = match (j.state == "succeeded", &j.reason) {
            (false, Some(r)) => {
                // A queued or running job's reason is that of the attempt it is retrying.
                let earlier = matches!(j.state.as_str(), "queued" | "running");
                let what = if earlier { "earlier attempt: " } else { "" };
                Some(format!("{what}{r}"))
            }
            _ => None,
        };
        rows.push((row, reason));
    }
    Some((header, rows))
}

/// Prints a sub-study's table, each unsuccessful job's reason under its row.
pub(super) fn print_table(sub: &str, jobs: &[&JobRow]) {
    let Some((header, rows)) = table(jobs) else {
        return;
    };
    println!("  {sub} ({}, {} jobs)", jobs[0].spec.mode, jobs.len());
    let widths: Vec<usize> = header.iter().map(|h| h.len().max(10) + 2).collect();
    let line = |cells: &[String]| -> String {
        cells
            .iter()
            .zip(&widths)
            .map(|(c, w)| format!("{c:>w$}"))
            .collect()
    };
    println!("    {}", line(&header));
    for (row, reason) in &rows {
        println!("    {}", line(row));
        if let Some(r) = reason {
            println!("{:>18}{r}", "");
        }
    }
}
