//! `jellybatch plan FILE`: the jobs a study file would create, with their estimated cost
//! and the projected wall time on this machine, without writing anything.

use crate::model::number::human;
use crate::study::Study;

/// Each job's cost, with a job that appears twice (two sub-studies share it: it runs
/// once) counted at its first appearance only.
pub fn distinct_costs(study: &Study) -> Vec<f64> {
    let mut seen = std::collections::HashSet::new();
    study
        .jobs
        .iter()
        .map(|j| {
            if seen.insert(j.key.clone()) {
                j.cost_seconds
            } else {
                0.0
            }
        })
        .collect()
}

/// Projected wall seconds with `slots` jobs at once: longest expected first onto the least
/// loaded slot, a job starting no earlier than its upstream jobs end.
pub fn makespan(study: &Study, slots: usize) -> f64 {
    let cost = distinct_costs(study);
    let n = study.jobs.len();
    let mut end = vec![0.0f64; n];
    let mut free = vec![0.0f64; slots.max(1)];
    // Jobs are stored upstream-first; within that order, longest first where free to choose.
    let mut order: Vec<usize> = (0..n).collect();
    order.sort_by(|&a, &b| {
        let depth = |i: usize| study.jobs[i].upstream.len();
        depth(a).cmp(&depth(b)).then(cost[b].total_cmp(&cost[a]))
    });
    let mut done = vec![false; n];
    let mut remaining = order;
    while !remaining.is_empty() {
        let pos = remaining
            .iter()
            .position(|&i| study.jobs[i].upstream.iter().all(|&u| done[u]))
            .unwrap_or(0);
        let i = remaining.remove(pos);
        let ready = study.jobs[i]
            .upstream
            .iter()
            .map(|&u| end[u])
            .fold(0.0, f64::max);
        let (slot, _) = free
            .iter()
            .enumerate()
            .min_by(|a, b| a.1.total_cmp(b.1))
            .expect("at least one slot");
        let start = free[slot].max(ready);
        end[i] = start + cost[i];
        free[slot] = end[i];
        done[i] = true;
    }
    free.into_iter().fold(0.0, f64::max)
}

/// Prints the plan.
pub fn print(study: &Study, slots: usize, as_json: bool) {
    let cost = distinct_costs(study);
    let total: f64 = cost.iter().sum();
    let distinct = cost
        .iter()
        .zip(&study.jobs)
        .filter(|(c, j)| **c > 0.0 || j.cost_seconds == 0.0)
        .count();
    let wall = makespan(study, slots);
    if as_json {
        let jobs: Vec<_> = study
            .jobs
            .iter()
            .map(|j| {
                serde_json::json!({
                    "key": j.key, "sub": j.sub, "mode": j.spec.mode, "cycles": j.spec.cycles,
                    "labels": j.labels, "depends_on": j.upstream.iter().map(|&u| study.jobs[u].key.clone()).collect::<Vec<_>>(),
                    "estimated_seconds": j.cost_seconds,
                })
            })
            .collect();
        println!(
            "{}",
            serde_json::to_string_pretty(&serde_json::json!({
                "study": study.name, "scene": study.scene.name(), "jobs": jobs,
                "job_count": study.jobs.len(), "distinct_jobs": distinct,
                "profiles": study.profiles, "estimated_core_seconds": total,
                "projected_wall_seconds": wall, "slots": slots,
            }))
            .expect("plan serialises")
        );
        return;
    }
    println!(
        "study {} ({}): {} jobs in {} sub-studies, {distinct} distinct",
        study.name,
        study.scene.name(),
        study.jobs.len(),
        study.subs.len()
    );
    for sub in &study.subs {
        let jobs: Vec<(usize, _)> = study
            .jobs
            .iter()
            .enumerate()
            .filter(|(_, j)| &j.sub == sub)
            .collect();
        let sub_cost: f64 = jobs.iter().map(|(i, _)| cost[*i]).sum();
        println!(
            "  {sub}: {} jobs, ~{} on one core",
            jobs.len(),
            human(sub_cost)
        );
        for (i, j) in jobs {
            let shared = if cost[i] == 0.0 && j.cost_seconds > 0.0 {
                "  (also above: runs once)"
            } else {
                ""
            };
            let labels: Vec<String> = j
                .labels
                .iter()
                .map(|(k, v)| format!("{k}={}", v.to_string().trim_matches('"')))
                .collect();
            let deps = if j.upstream.is_empty() {
                String::new()
            } else {
                format!(
                    "  waits for {}",
                    j.upstream
                        .iter()
                        .map(|&u| study.jobs[u].key[..10].to_string())
                        .collect::<Vec<_>>()
                        .join(", ")
                )
            };
            println!(
                "    {} {} {} cycles {:<40} ~{}{deps}{shared}",
                &j.key[..10],
                j.spec.mode,
                j.spec.cycles,
                labels.join(" "),
                human(j.cost_seconds)
            );
        }
    }
    println!(
        "estimated {} of work; {} wall with {slots} jobs at once",
        human(total),
        human(wall)
    );
    if !study.profiles.is_empty() {
        println!("profiles: {} (--profile NAME)", study.profiles.join(", "));
    }
}
