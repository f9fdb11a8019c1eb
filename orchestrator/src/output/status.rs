//! `jellybatch status [STUDY]`: jobs by state per study, what runs now, what failed and why,
//! and the expected time left. Opens the database read-only.

use crate::db::{Db, JobRow};
use crate::model::filter::Filter;
use crate::model::number::human;
use crate::output::select::jobs_where;
use serde_json::json;

const STATES: [&str; 8] = [
    "blocked",
    "queued",
    "running",
    "succeeded",
    "diverged",
    "failed",
    "cancelled",
    "dep_failed",
];

fn labels(j: &JobRow) -> String {
    crate::model::jobspec::swept_text(&j.labels)
}

/// Prints the status (as text or JSON) of one study or all, of the jobs that match
/// `filter` (all without one); with a filter, each matching job is listed.
pub fn print(
    db: &Db,
    study: Option<&str>,
    filter: Option<&Filter>,
    as_json: bool,
) -> Result<(), String> {
    let studies = match study {
        Some(s) => vec![db.study(s).map_err(|e| e.to_string())?],
        None => db.studies().map_err(|e| e.to_string())?,
    };
    let names: Vec<String> = studies.iter().map(|s| s.name.clone()).collect();
    let selected = jobs_where(db, &names, filter)?;
    let mut out = Vec::new();
    for (s, (_, mut jobs)) in studies.iter().zip(selected) {
        // A job in two sub-studies is one job.
        let mut seen = std::collections::HashSet::new();
        jobs.retain(|j| seen.insert(j.id));
        let count = |st: &str| jobs.iter().filter(|j| j.state == st).count();
        // Remaining work: queued and blocked jobs whole, running ones by what is left.
        let left: f64 = jobs
            .iter()
            .map(|j| match j.state.as_str() {
                "queued" | "blocked" => j.cost_estimate,
                "running" => j.cost_estimate * (1.0 - j.progress.unwrap_or(0.0)),
                _ => 0.0,
            })
            .sum();
        let counts: serde_json::Map<String, serde_json::Value> = STATES
            .iter()
            .map(|st| (st.to_string(), json!(count(st))))
            .collect();
        let running: Vec<_> = jobs
            .iter()
            .filter(|j| j.state == "running")
            .map(|j| {
                json!({"key": j.key, "sub": j.sub, "labels": labels(j),
                       "progress": j.progress, "heartbeat_age_s": j.heartbeat_age,
                       "slurm": j.slurm})
            })
            .collect();
        let problems: Vec<_> = jobs
            .iter()
            .filter(|j| matches!(j.state.as_str(), "diverged" | "failed" | "dep_failed"))
            .map(|j| json!({"key": j.key, "sub": j.sub, "state": j.state, "labels": labels(j), "reason": j.reason}))
            .collect();
        let listed: Vec<_> = if filter.is_some() {
            jobs.iter()
                .map(|j| json!({"key": j.key, "sub": j.sub, "state": j.state, "labels": labels(j), "reason": j.reason}))
                .collect()
        } else {
            Vec::new()
        };
        // As `run` would by default: one job per core; at the speed `run` shows.
        let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
        let eta = db.eta(cores, Some(&s.name)).map_err(|e| e.to_string())?;
        out.push(json!({
            "study": s.name, "scene": s.scene, "jobs": jobs.len(), "counts": counts,
            "running": running, "problems": problems, "estimated_seconds_left_one_core": left,
            "matching": listed,
            "eta": {"jobs_left": eta.jobs_left, "work_seconds": eta.work_seconds,
                    "wall_seconds": eta.wall_seconds, "speed": eta.speed, "source": eta.source,
                    "jobs_at_once": cores},
        }));
    }
    let outside = if study.is_none() {
        db.outside_studies().map_err(|e| e.to_string())?
    } else {
        Vec::new()
    };
    if as_json {
        let doc = if study.is_none() {
            let outside: serde_json::Map<String, serde_json::Value> = outside
                .iter()
                .map(|(st, n)| (st.clone(), json!(n)))
                .collect();
            json!({"studies": out, "outside_studies": outside})
        } else {
            json!({"studies": out})
        };
        println!(
            "{}",
            serde_json::to_string_pretty(&doc).expect("status serialises")
        );
        return Ok(());
    }
    if out.is_empty() {
        println!("no studies (jellybatch submit FILE)");
    }
    for s in &out {
        let c = &s["counts"];
        let parts: Vec<String> = STATES
            .iter()
            .filter(|st| c[**st].as_u64().unwrap_or(0) > 0)
            .map(|st| format!("{} {st}", c[*st]))
            .collect();
        println!(
            "{} ({}): {} jobs: {}",
            s["study"].as_str().unwrap_or(""),
            s["scene"].as_str().unwrap_or(""),
            s["jobs"],
            parts.join(", ")
        );
        // Key, sub-study and labels (a sub-study without sweeps has none).
        let who = |r: &serde_json::Value| {
            [
                &r["key"].as_str().unwrap_or("")[..12],
                r["sub"].as_str().unwrap_or(""),
                r["labels"].as_str().unwrap_or(""),
            ]
            .into_iter()
            .filter(|x| !x.is_empty())
            .collect::<Vec<_>>()
            .join(" ")
        };
        for r in s["running"].as_array().into_iter().flatten() {
            println!(
                "  running {}: {:.0}% (heartbeat {:.0} s ago){}",
                who(r),
                r["progress"].as_f64().unwrap_or(0.0) * 100.0,
                r["heartbeat_age_s"].as_f64().unwrap_or(0.0),
                r["slurm"]
                    .as_str()
                    .map(|t| format!(", Slurm task {t}"))
                    .unwrap_or_default()
            );
        }
        for m in s["matching"].as_array().into_iter().flatten() {
            println!(
                "  {:<10} {}{}",
                m["state"].as_str().unwrap_or(""),
                who(m),
                m["reason"]
                    .as_str()
                    .map(|r| format!(": {r}"))
                    .unwrap_or_default()
            );
        }
        for p in s["problems"].as_array().into_iter().flatten() {
            println!(
                "  {} {}: {}",
                p["state"].as_str().unwrap_or(""),
                who(p),
                p["reason"].as_str().unwrap_or("")
            );
        }
        if let Some(eta) = s["eta"].as_object() {
            if eta["jobs_left"].as_i64().unwrap_or(0) > 0 {
                println!(
                    "  about {} left with {} jobs at once ({} of one core; speed from {}: {:.2} × the estimates)",
                    human(eta["wall_seconds"].as_f64().unwrap_or(0.0)),
                    eta["jobs_at_once"],
                    human(eta["work_seconds"].as_f64().unwrap_or(0.0)),
                    eta["source"].as_str().unwrap_or(""),
                    eta["speed"].as_f64().unwrap_or(1.0)
                );
            }
        }
    }
    let waiting: i64 = outside
        .iter()
        .filter(|(st, _)| matches!(st.as_str(), "queued" | "blocked"))
        .map(|(_, n)| n)
        .sum();
    if waiting > 0 {
        println!(
            "{waiting} queued jobs belong to no study (an edit dropped them, `submit --keep-removed` kept them): `run` does not run them"
        );
    }
    Ok(())
}
