//! `jellybatch plan FILE...`: the jobs study files would create, with their estimated
//! cost and the projected wall time on this machine, without writing anything. Against a
//! job database (when it exists) a finished job costs nothing and a running one what it
//! has left; `plan --calibrate` measures the estimates against the jobs that finished.

use crate::db::Db;
use crate::model::number::human;
use crate::study::Study;
use std::collections::HashMap;

/// What the database knows of a planned job.
#[derive(Clone, Debug, PartialEq)]
pub struct Known {
    /// Its state.
    pub state: String,
    /// The fraction of it left (0 finished, 1 not started; a diverged job re-queued at a
    /// smaller step counts at that step's cost).
    pub left: f64,
}

/// The planned jobs the database holds, by key.
pub fn known(db: &Db, studies: &[Study]) -> Result<HashMap<String, Known>, String> {
    let mut out = HashMap::new();
    for s in studies {
        for j in &s.jobs {
            if out.contains_key(&j.key) {
                continue;
            }
            if let Some((state, progress, dt_factor)) =
                db.job_progress(&j.key).map_err(|e| e.to_string())?
            {
                let left = match state.as_str() {
                    "queued" | "blocked" => 1.0 / dt_factor,
                    "running" => (1.0 - progress).max(0.0) / dt_factor,
                    _ => 0.0,
                };
                out.insert(j.key.clone(), Known { state, left });
            }
        }
    }
    Ok(out)
}

/// Each job's cost, with a job that appears twice (two sub-studies share it: it runs
/// once) counted at its first appearance only.
pub fn distinct_costs(study: &Study) -> Vec<f64> {
    costs_left(
        study,
        &HashMap::new(),
        &mut std::collections::HashSet::new(),
    )
}

/// Each job's cost still to pay: counted once across everything `seen` (shared jobs run
/// once), scaled by what the database says is left of it.
fn costs_left(
    study: &Study,
    known: &HashMap<String, Known>,
    seen: &mut std::collections::HashSet<String>,
) -> Vec<f64> {
    study
        .jobs
        .iter()
        .map(|j| {
            if seen.insert(j.key.clone()) {
                j.cost_seconds * known.get(&j.key).map_or(1.0, |k| k.left)
            } else {
                0.0
            }
        })
        .collect()
}

/// Projected wall seconds with `slots` jobs at once: longest expected first onto the least
/// loaded slot, a job starting no earlier than its upstream jobs end.
pub fn makespan(study: &Study, slots: usize) -> f64 {
    makespan_of(study, &distinct_costs(study), slots)
}

fn makespan_of(study: &Study, cost: &[f64], slots: usize) -> f64 {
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

/// Prints the plan of several study files: each, then their total (a job shared between
/// files runs once). With `known` (from the database), finished jobs cost nothing.
pub fn print_all(studies: &[Study], known: &HashMap<String, Known>, slots: usize, as_json: bool) {
    let mut seen = std::collections::HashSet::new();
    let (mut total, mut wall, mut worst) = (0.0, 0.0, 0.0);
    let mut docs = Vec::new();
    for s in studies {
        let cost = costs_left(s, known, &mut seen);
        let t: f64 = cost.iter().sum();
        total += t;
        // Studies run one after another in the worst case, side by side at best; their
        // sum is what a user can count on.
        wall += makespan_of(s, &cost, slots);
        worst += retry_bound(s, &cost);
        docs.push(print(s, &cost, known, slots, as_json));
    }
    if as_json {
        let doc = if docs.len() == 1 {
            docs.pop().expect("one")
        } else {
            serde_json::json!({"studies": docs, "estimated_core_seconds": total,
                               "projected_wall_seconds": wall, "slots": slots})
        };
        println!(
            "{}",
            serde_json::to_string_pretty(&doc).expect("plan serialises")
        );
    } else if studies.len() > 1 {
        println!(
            "all {} files: {} of work left; {} wall with {slots} jobs at once (up to {} of work if every job spent its diverged retries)",
            studies.len(),
            human(total),
            human(wall),
            human(worst)
        );
    }
}

/// The work if every job diverged and retried as its study allows, each retry at half
/// the step (twice the cost): `cost × (2^(r+1) − 1)` for `r` retries.
fn retry_bound(study: &Study, cost: &[f64]) -> f64 {
    let r = study.options.retry_diverged.clamp(0, 10) as i32;
    cost.iter().sum::<f64>() * (2f64.powi(r + 1) - 1.0)
}

/// Prints (or, with `as_json`, returns) the plan of one study with the given costs left.
fn print(
    study: &Study,
    cost: &[f64],
    known: &HashMap<String, Known>,
    slots: usize,
    as_json: bool,
) -> serde_json::Value {
    let total: f64 = cost.iter().sum();
    let distinct = {
        let mut k = std::collections::HashSet::new();
        study.jobs.iter().filter(|j| k.insert(&j.key)).count()
    };
    let finished = study
        .jobs
        .iter()
        .filter(|j| known.get(&j.key).is_some_and(|k| k.left == 0.0))
        .count();
    let wall = makespan_of(study, cost, slots);
    if as_json {
        let jobs: Vec<_> = study
            .jobs
            .iter()
            .map(|j| {
                serde_json::json!({
                    "key": j.key, "sub": j.sub, "mode": j.spec.mode, "cycles": j.spec.cycles,
                    "labels": j.labels, "depends_on": j.upstream.iter().map(|&u| study.jobs[u].key.clone()).collect::<Vec<_>>(),
                    "estimated_seconds": j.cost_seconds,
                    "state": known.get(&j.key).map(|k| k.state.clone()),
                })
            })
            .collect();
        return serde_json::json!({
            "study": study.name, "scene": study.scene.name(), "jobs": jobs,
            "job_count": study.jobs.len(), "distinct_jobs": distinct,
            "finished_jobs": finished,
            "profiles": study.profiles, "estimated_core_seconds": total,
            "projected_wall_seconds": wall, "slots": slots,
            "retry_bound_core_seconds": retry_bound(study, cost),
        });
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
        let done = jobs
            .iter()
            .filter(|(_, j)| known.get(&j.key).is_some_and(|k| k.left == 0.0))
            .count();
        println!(
            "  {sub}: {} jobs{}, ~{} on one core",
            jobs.len(),
            if done > 0 {
                format!(" ({done} finished)")
            } else {
                String::new()
            },
            human(sub_cost)
        );
        for (i, j) in jobs {
            let state = known.get(&j.key);
            let shared = match state {
                Some(k) if k.left == 0.0 => format!("  ({} in the database)", k.state),
                Some(k) if k.state == "running" => {
                    format!("  (running: {:.0} % left)", 100.0 * k.left)
                }
                _ if cost[i] == 0.0 && j.cost_seconds > 0.0 => "  (also above: runs once)".into(),
                _ => String::new(),
            };
            let labels = crate::model::jobspec::swept_text(&j.labels);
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
                labels,
                human(j.cost_seconds)
            );
        }
    }
    println!(
        "estimated {} of work{}; {} wall with {slots} jobs at once",
        human(total),
        if finished > 0 {
            format!(" left ({finished} jobs finished in the database)")
        } else {
            String::new()
        },
        human(wall)
    );
    if study.options.retry_diverged > 0 {
        let r = study.options.retry_diverged;
        println!(
            "  up to {} if every job diverged and spent its {r} {} at half the step",
            human(retry_bound(study, cost)),
            if r == 1 { "retry" } else { "retries" }
        );
    }
    if !study.profiles.is_empty() {
        println!("profiles: {} (--profile NAME)", study.profiles.join(", "));
    }
    serde_json::Value::Null
}

/// How the estimates compared with the jobs of one study that succeeded.
#[derive(Clone, Debug, PartialEq)]
pub struct Calibration {
    /// The study.
    pub study: String,
    /// Jobs measured.
    pub jobs: usize,
    /// Their estimated seconds of one core, in all, by this build's cost model.
    pub estimated: f64,
    /// The CPU seconds they took, in all (every attempt since the last fresh start).
    pub measured: f64,
    /// Median of `|measured / estimated − 1|` over the jobs.
    pub median_error: f64,
    /// The job furthest off: its key and `measured / estimated`.
    pub worst: (String, f64),
}

impl Calibration {
    /// `measured / estimated − 1` of the whole study: the plan's error.
    pub fn total_error(&self) -> f64 {
        self.measured / self.estimated - 1.0
    }
}

/// The estimates of each study's succeeded jobs against the CPU they took.
pub fn calibrate(db: &Db) -> Result<Vec<Calibration>, String> {
    let mut out = Vec::new();
    for s in db.studies().map_err(|e| e.to_string())? {
        let mut seen = std::collections::HashSet::new();
        let mut pairs: Vec<(String, f64, f64)> = Vec::new();
        for j in db.jobs_of(&s.name).map_err(|e| e.to_string())? {
            if j.state != "succeeded" || !seen.insert(j.id) || j.cost_estimate <= 0.0 {
                continue;
            }
            let cpu = j
                .metric("cpu_seconds_total", "cost")
                .or_else(|| j.metric("cpu_seconds", "cost"));
            // The model as this build has it, for the job as it ran (its step scaled by
            // a diverged retry), so that a change of the model is judged on history.
            let ran = j.resolved.as_ref().unwrap_or(&j.spec);
            let now = crate::scene::Scene::by_name(&ran.scene)
                .map(|sc| sc.estimate_seconds(&ran.params, &ran.mode, ran.cycles))
                .unwrap_or(0.0);
            if let Some(cpu) = cpu.filter(|c| *c > 0.0) {
                pairs.push((
                    j.key.clone(),
                    if now > 0.0 { now } else { j.cost_estimate },
                    cpu,
                ));
            }
        }
        if pairs.is_empty() {
            continue;
        }
        let mut errors: Vec<f64> = pairs.iter().map(|p| (p.2 / p.1 - 1.0).abs()).collect();
        errors.sort_by(f64::total_cmp);
        let worst = pairs
            .iter()
            .max_by(|a, b| (a.2 / a.1).ln().abs().total_cmp(&(b.2 / b.1).ln().abs()))
            .map(|p| (p.0.clone(), p.2 / p.1))
            .expect("a pair");
        out.push(Calibration {
            study: s.name.clone(),
            jobs: pairs.len(),
            estimated: pairs.iter().map(|p| p.1).sum(),
            measured: pairs.iter().map(|p| p.2).sum(),
            median_error: errors[errors.len() / 2],
            worst,
        });
    }
    Ok(out)
}

/// Prints [`calibrate`]'s table.
pub fn print_calibration(rows: &[Calibration]) {
    if rows.is_empty() {
        println!("no succeeded jobs with a measured cost to compare the estimates with");
        return;
    }
    println!(
        "{:<16} {:>5} {:>12} {:>12} {:>12} {:>14}  worst job",
        "study", "jobs", "estimated", "measured", "study error", "median |error|"
    );
    for r in rows {
        println!(
            "{:<16} {:>5} {:>12} {:>12} {:>+11.1}% {:>13.1}%  {} at {:.2}x",
            r.study,
            r.jobs,
            human(r.estimated),
            human(r.measured),
            100.0 * r.total_error(),
            100.0 * r.median_error,
            &r.worst.0[..10],
            r.worst.1
        );
    }
    println!("(estimated: seconds of one core by this build's cost model, for each job as it ran; measured: CPU seconds of its attempts since its last fresh start)");
}
