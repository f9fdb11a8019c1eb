//! `jellybatch log KEY`: one job's history — its studies, every attempt (times in UTC,
//! outcome, resources, host, code version), its events, and the end of its run log.

use crate::db::Db;
use crate::model::number::{human, utc};
use std::path::Path;

/// Prints the history of the job whose key starts with `prefix`, with the last `lines`
/// lines of its run log.
pub fn print(db: &Db, prefix: &str, lines: usize) -> Result<(), String> {
    let key = db.find_key(prefix).map_err(|e| e.to_string())?;
    let (id, state, reason, studies) = db.job_overview(&key).map_err(|e| e.to_string())?;
    println!(
        "job {key}: {state}{}",
        reason.map(|r| format!(" ({r})")).unwrap_or_default()
    );
    for s in &studies {
        println!("  in {s}");
    }
    if studies.is_empty() {
        println!("  in no study (an edit dropped it)");
    }
    let attempts = db.attempt_details(id).map_err(|e| e.to_string())?;
    if !attempts.is_empty() {
        println!("attempts:");
    }
    for a in &attempts {
        let ended = match (a.ended_at, &a.outcome) {
            (Some(t), Some(o)) => format!("{o} at {}", utc(t)),
            _ => "running".into(),
        };
        let took = a
            .wall_seconds
            .map(|w| {
                format!(
                    ", {} wall, {} CPU",
                    human(w),
                    human(a.cpu_seconds.unwrap_or(0.0))
                )
            })
            .unwrap_or_default();
        let rss = a
            .peak_rss_kb
            .map(|k| format!(", peak {:.0} MiB", k as f64 / 1024.0))
            .unwrap_or_default();
        println!(
            "  {}. {} .. {ended}{took}{rss} on {}, code {}",
            a.attempt_no,
            utc(a.started_at),
            a.host,
            a.code_version.as_deref().unwrap_or("not recorded")
        );
        if let Some(r) = &a.reason {
            println!("     {}", r.lines().next().unwrap_or(""));
        }
    }
    println!("events:");
    for (t, kind, detail) in db.events_of(id).map_err(|e| e.to_string())? {
        let detail = detail.lines().next().unwrap_or("").to_string();
        println!(
            "  {} {kind}{}",
            utc(t),
            if detail.is_empty() {
                String::new()
            } else {
                format!(": {detail}")
            }
        );
    }
    let log = Path::new(&db.run_dir(&key)).join("log.txt");
    match std::fs::read_to_string(&log) {
        Ok(text) => {
            let all: Vec<&str> = text.lines().collect();
            let from = all.len().saturating_sub(lines);
            println!(
                "{} (last {} of {} lines):",
                log.display(),
                all.len() - from,
                all.len()
            );
            for l in &all[from..] {
                println!("  {l}");
            }
        }
        Err(_) => println!("{}: no run log yet", log.display()),
    }
    Ok(())
}
