//! The queue protocol: workers register, claim the next runnable job (resolving its
//! dependencies and any halved step), beat their heart, finish attempts with their
//! results, and find attempts whose worker died.

use crate::model::jobspec::JobSpec;
use crate::scene::{JobResult, Scene};
use rusqlite::{params, OptionalExtension};
use serde_json::Value;
use std::path::{Path, PathBuf};

use super::store::*;

/// (id, key, spec_json, resolved_json, checkpoint_seconds, cost_estimate, dt_factor).
pub(super) type ClaimedRow = (i64, String, String, Option<String>, f64, f64, f64);

/// A claimed job, ready to run.
#[derive(Clone, Debug)]
pub struct Claim {
    /// Job row id.
    pub job_id: i64,
    /// Attempt row id.
    pub attempt_id: i64,
    /// Attempt number of the job (1, 2, ...).
    pub attempt_no: i64,
    /// Job key.
    pub key: String,
    /// The resolved spec (dependent values filled in, dt scaled on diverged retries).
    pub spec: JobSpec,
    /// Wall seconds between checkpoints.
    pub checkpoint_seconds: f64,
    /// Expected wall seconds.
    pub cost_estimate: f64,
    /// The run directory.
    pub run_dir: PathBuf,
    /// Its sub-study and swept values, for people (`drive f=0.86 force_scale=1`).
    pub labels: String,
}

/// How an attempt ended.
#[derive(Clone, Debug)]
pub enum Finish {
    /// `result.json` arrived (succeeded or diverged).
    Result(Box<JobResult>),
    /// Checkpointed and stopped on a signal.
    Interrupted,
    /// Declared dead (its supervisor is gone).
    Lost,
    /// Slurm lost its task: cancelled, timed out, preempted or on a failed node before it
    /// could checkpoint on a signal.
    LostInSlurm(SlurmLoss),
    /// Crashed or exited with an error.
    Failed(String),
}

/// A task Slurm lost.
#[derive(Clone, Debug, PartialEq)]
pub struct SlurmLoss {
    /// Slurm's last word on how it ended (`TIMEOUT`, `CANCELLED`, …), where it still knows.
    pub state: Option<String>,
    /// Whether the job's checkpoint moved while the task was held (progress was kept).
    pub progressed: bool,
    /// Losses in a row without progress after which the job ends failed.
    pub max_losses: u32,
}

/// An attempt with no outcome whose supervisor is gone.
#[derive(Clone, Debug)]
pub struct StaleAttempt {
    /// Attempt id.
    pub attempt_id: i64,
    /// Job id.
    pub job_id: i64,
    /// The child's pid, if it started.
    pub pid: Option<i64>,
    /// Its run dir.
    pub run_dir: PathBuf,
}

/// Resources an attempt used.
#[derive(Clone, Copy, Debug, Default)]
pub struct Usage {
    /// Wall seconds of the attempt.
    pub wall_seconds: Option<f64>,
    /// CPU seconds of the child.
    pub cpu_seconds: Option<f64>,
    /// Peak resident memory of the child, KiB.
    pub peak_rss_kb: Option<i64>,
    /// Exit code.
    pub exit_code: Option<i64>,
}

/// A job's first sub-study and swept values, for people (`drive f=0.86 force_scale=1`).
pub(super) fn labels_of(conn: &rusqlite::Connection, job_id: i64) -> Result<String> {
    let row: Option<(String, String)> = conn
        .query_row(
            "SELECT sub, labels_json FROM study_jobs WHERE job_id = ?1 ORDER BY study_id, ord LIMIT 1",
            [job_id],
            |r| Ok((r.get(0)?, r.get(1)?)),
        )
        .optional()?;
    Ok(row.map_or_else(String::new, |(sub, json)| {
        let swept =
            serde_json::from_str::<serde_json::Map<String, Value>>(&json).unwrap_or_default();
        format!("{sub} {}", crate::model::jobspec::swept_text(&swept))
            .trim_end()
            .to_string()
    }))
}

impl Db {
    /// Registers this process as a worker (supervisor).
    pub fn register_worker(&mut self) -> Result<i64> {
        let me = crate::platform::proc::Identity::of_self();
        let t = now();
        let tx = self.immediate()?;
        tx.execute(
            "INSERT INTO workers (host, pid, pid_start, boot_id, started_at, heartbeat_at) VALUES (?1, ?2, ?3, ?4, ?5, ?5)",
            params![me.host, me.pid, me.start, me.boot_id, t],
        )?;
        let id = tx.last_insert_rowid();
        tx.commit()?;
        Ok(id)
    }

    /// Marks a worker stopped.
    pub fn stop_worker(&mut self, worker: i64) -> Result<()> {
        let tx = self.immediate()?;
        tx.execute(
            "UPDATE workers SET stopped_at = ?2 WHERE id = ?1",
            params![worker, now()],
        )?;
        tx.commit()?;
        Ok(())
    }

    /// Attempts without an outcome whose worker has stopped or is no longer alive (killed,
    /// or the machine rebooted). Attempts of live workers are left alone.
    pub fn stale_attempts(&self) -> Result<Vec<StaleAttempt>> {
        let mut stmt = self.conn.prepare(
            "SELECT a.id, a.job_id, a.pid, a.run_dir, w.host, w.pid, w.pid_start, w.boot_id, w.stopped_at
             FROM attempts a LEFT JOIN workers w ON w.id = a.worker_id
             WHERE a.outcome IS NULL",
        )?;
        let rows = stmt.query_map([], |r| {
            Ok((
                StaleAttempt {
                    attempt_id: r.get(0)?,
                    job_id: r.get(1)?,
                    pid: r.get(2)?,
                    run_dir: PathBuf::from(r.get::<_, String>(3)?),
                },
                crate::platform::proc::Identity {
                    host: r.get::<_, Option<String>>(4)?.unwrap_or_default(),
                    pid: r.get::<_, Option<i64>>(5)?.unwrap_or(0),
                    start: r.get::<_, Option<String>>(6)?.unwrap_or_default(),
                    boot_id: r.get::<_, Option<String>>(7)?.unwrap_or_default(),
                },
                r.get::<_, Option<f64>>(8)?,
            ))
        })?;
        let mut out = Vec::new();
        for row in rows {
            let (a, w, stopped) = row?;
            if stopped.is_some() || !w.is_alive() {
                out.push(a);
            }
        }
        Ok(out)
    }

    /// Moves blocked jobs on: to `queued` with their dependent values filled in once every
    /// upstream job succeeded, or to `dep_failed` when one cannot.
    pub(super) fn unblock(tx: &rusqlite::Transaction<'_>) -> Result<()> {
        let blocked: Vec<(i64, String)> = {
            let mut stmt = tx.prepare("SELECT id, spec_json FROM jobs WHERE state = 'blocked'")?;
            let rows = stmt.query_map([], |r| Ok((r.get(0)?, r.get(1)?)))?;
            rows.collect::<std::result::Result<_, _>>()?
        };
        for (id, spec_json) in blocked {
            let deps: Vec<(String, String, String, Option<i64>, String)> = {
                let mut stmt = tx.prepare(
                    "SELECT d.param, d.metric, u.state, u.accepted_attempt, u.key
                     FROM job_deps d JOIN jobs u ON u.id = d.upstream_id WHERE d.job_id = ?1",
                )?;
                let rows = stmt.query_map([id], |r| {
                    Ok((r.get(0)?, r.get(1)?, r.get(2)?, r.get(3)?, r.get(4)?))
                })?;
                rows.collect::<std::result::Result<_, _>>()?
            };
            let mut spec: JobSpec = serde_json::from_str(&spec_json)
                .map_err(|e| DbError::Other(format!("job {id}: bad spec: {e}")))?;
            let mut failure: Option<String> = None;
            let mut waiting = false;
            let mut sets = Vec::new();
            for (param, metric, state, accepted, ukey) in &deps {
                match state.as_str() {
                    "succeeded" => {
                        let value: Option<f64> = tx
                            .query_row(
                                "SELECT value FROM metrics WHERE attempt_id = ?1 AND name = ?2",
                                params![accepted, metric],
                                |r| r.get(0),
                            )
                            .optional()?;
                        match value {
                            Some(v) => sets.push((param.clone(), Value::from(v))),
                            None => {
                                failure = Some(format!(
                                    "upstream job {} succeeded without metric `{metric}`",
                                    &ukey[..12]
                                ))
                            }
                        }
                    }
                    "diverged" | "failed" | "cancelled" | "dep_failed" => {
                        failure = Some(format!("upstream job {} {state}", &ukey[..12]))
                    }
                    _ => waiting = true,
                }
            }
            if failure.is_none() && !waiting {
                let mut full: Vec<(String, Value)> = spec
                    .params
                    .as_object()
                    .map(|m| m.iter().map(|(k, v)| (k.clone(), v.clone())).collect())
                    .unwrap_or_default();
                full.extend(sets);
                match Scene::by_name(&spec.scene).and_then(|s| s.resolve(&full)) {
                    Ok(p) => {
                        spec.params = p;
                        tx.execute(
                            "UPDATE jobs SET state = 'queued', resolved_json = ?2, updated_at = ?3 WHERE id = ?1",
                            params![id, serde_json::to_string(&spec).expect("spec serialises"), now()],
                        )?;
                        event(tx, Some(id), None, "unblocked", "")?;
                    }
                    Err(e) => failure = Some(format!("dependent value rejected: {e}")),
                }
            }
            if let Some(reason) = failure {
                tx.execute(
                    "UPDATE jobs SET state = 'dep_failed', reason = ?2, updated_at = ?3 WHERE id = ?1",
                    params![id, reason, now()],
                )?;
                event(tx, Some(id), None, "dep_failed", &reason)?;
            }
        }
        Ok(())
    }

    /// Claims the next job (highest priority, then longest expected first) for `worker`.
    /// A job that belongs to no study (an edit of its study dropped it and it was kept) is
    /// never claimed.
    pub fn claim(&mut self, worker: i64) -> Result<Option<Claim>> {
        let runs = self.runs_root();
        let tx = self.immediate()?;
        Self::unblock(&tx)?;
        let row: Option<ClaimedRow> = tx
            .query_row(
                &format!("UPDATE jobs SET state = 'running', updated_at = ?1
                 WHERE id = (SELECT id FROM jobs WHERE state = 'queued' AND {IN_A_STUDY}
                             ORDER BY priority DESC, cost_estimate DESC, id LIMIT 1)
                 RETURNING id, key, spec_json, resolved_json, checkpoint_seconds, cost_estimate, dt_factor"),
                [now()],
                |r| r.try_into(),
            )
            .optional()?;
        let Some((job_id, key, spec_json, resolved, checkpoint_seconds, cost, dt_factor)) = row
        else {
            tx.commit()?;
            return Ok(None);
        };
        let mut spec: JobSpec = serde_json::from_str(resolved.as_deref().unwrap_or(&spec_json))
            .map_err(|e| DbError::Other(format!("job {key}: bad spec: {e}")))?;
        if dt_factor != 1.0 {
            if let Ok(scene) = Scene::by_name(&spec.scene) {
                spec.params = scene.scale_dt(&spec.params, dt_factor);
            }
        }
        let attempt_no: i64 = tx.query_row(
            "SELECT COALESCE(MAX(attempt_no), 0) + 1 FROM attempts WHERE job_id = ?1",
            [job_id],
            |r| r.get(0),
        )?;
        let run_dir = runs.join(&key[..2]).join(&key);
        let t = now();
        tx.execute(
            "INSERT INTO attempts (job_id, attempt_no, worker_id, host, run_dir, started_at, heartbeat_at,
                 code_version, build_profile)
             VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?6, ?7, ?8)",
            params![
                job_id,
                attempt_no,
                worker,
                crate::platform::proc::hostname(),
                run_dir.display().to_string(),
                t,
                crate::platform::provenance::CODE_VERSION,
                crate::platform::provenance::BUILD_PROFILE
            ],
        )?;
        let attempt_id = tx.last_insert_rowid();
        let labels = labels_of(&tx, job_id)?;
        event(
            &tx,
            Some(job_id),
            Some(attempt_id),
            "claimed",
            &format!("attempt {attempt_no}"),
        )?;
        tx.commit()?;
        Ok(Some(Claim {
            job_id,
            attempt_id,
            attempt_no,
            key,
            spec,
            checkpoint_seconds,
            // A diverged retry at dt × dt_factor takes 1/dt_factor as many steps.
            cost_estimate: cost / dt_factor,
            run_dir,
            labels,
        }))
    }

    /// Records the child's pid.
    pub fn attempt_started(&mut self, attempt: i64, pid: u32) -> Result<()> {
        let tx = self.immediate()?;
        tx.execute(
            "UPDATE attempts SET pid = ?2 WHERE id = ?1",
            params![attempt, pid],
        )?;
        tx.commit()?;
        Ok(())
    }

    /// Heartbeat of the worker and its running attempts: (attempt, progress, the progress
    /// it resumed from).
    pub fn heartbeat(&mut self, worker: i64, attempts: &[(i64, f64, f64)]) -> Result<()> {
        let t = now();
        let tx = self.immediate()?;
        tx.execute(
            "UPDATE workers SET heartbeat_at = ?2 WHERE id = ?1",
            params![worker, t],
        )?;
        for (a, p, start) in attempts {
            tx.execute(
                "UPDATE attempts SET heartbeat_at = ?2, progress = ?3, progress_start = ?4
                 WHERE id = ?1 AND outcome IS NULL",
                params![a, t, p, start],
            )?;
        }
        tx.commit()?;
        Ok(())
    }

    /// Records how an attempt ended and moves its job on, in one transaction. Returns the
    /// job's new state.
    pub fn finish(&mut self, attempt: i64, finish: &Finish, usage: Usage) -> Result<String> {
        let t = now();
        let tx = self.immediate()?;
        let (job_id, open, job_state, accepted, retry_d, retry_f, diverged_count, failures, streak): (
            i64,
            bool,
            String,
            Option<i64>,
            i64,
            i64,
            i64,
            i64,
            i64,
        ) = tx.query_row(
            "SELECT a.job_id, a.outcome IS NULL, j.state, j.accepted_attempt, j.retry_diverged,
                    j.retry_failed, j.diverged_count, j.failures, j.lost_streak
             FROM attempts a JOIN jobs j ON j.id = a.job_id WHERE a.id = ?1",
            [attempt],
            |r| r.try_into(),
        )?;
        let (outcome, reason) = match finish {
            Finish::Result(r) => (r.outcome.clone(), r.reason.clone()),
            Finish::Interrupted => ("interrupted".to_string(), None),
            Finish::Lost => ("lost".to_string(), None),
            Finish::LostInSlurm(l) => (
                "lost".to_string(),
                Some(format!(
                    "Slurm: {}, {}",
                    l.state.as_deref().unwrap_or("state unknown"),
                    if l.progressed {
                        "after a new checkpoint"
                    } else {
                        "no new checkpoint"
                    }
                )),
            ),
            Finish::Failed(why) => ("failed".to_string(), Some(why.clone())),
        };
        let mut job_reason = reason.clone();
        // Fencing: only an open attempt is closed here; a late result of an attempt that was
        // declared lost is still accepted below if the job has no result yet.
        tx.execute(
            "UPDATE attempts SET outcome = ?2, reason = ?3, ended_at = ?4, wall_seconds = ?5,
                 cpu_seconds = ?6, peak_rss_kb = ?7, exit_code = ?8,
                 progress = CASE WHEN ?2 IN ('succeeded','diverged') THEN 1 ELSE progress END
             WHERE id = ?1 AND outcome IS NULL",
            params![
                attempt,
                outcome,
                reason,
                t,
                usage.wall_seconds,
                usage.cpu_seconds,
                usage.peak_rss_kb,
                usage.exit_code
            ],
        )?;
        // Slurm's losses in a row with no checkpoint between them; anything else that
        // ends an attempt of an open job kept (or made) progress. A local `Lost` (the
        // supervisor died) says nothing either way.
        let lost_streak = match finish {
            Finish::LostInSlurm(l) => {
                tx.execute(
                    "UPDATE attempts SET progressed = ?2 WHERE id = ?1",
                    params![attempt, l.progressed],
                )?;
                if l.progressed {
                    0
                } else {
                    streak + 1
                }
            }
            Finish::Lost => streak,
            _ => 0,
        };
        let job_open = matches!(job_state.as_str(), "running" | "queued");
        if open || job_open {
            tx.execute(
                "UPDATE jobs SET lost_streak = ?2 WHERE id = ?1",
                params![job_id, lost_streak],
            )?;
        }
        let new_state: String = match finish {
            Finish::Result(r) if accepted.is_none() && (open || job_open) => {
                for (name, v) in &r.metrics {
                    tx.execute(
                        "INSERT OR REPLACE INTO metrics (attempt_id, name, value, kind) VALUES (?1, ?2, ?3, 'physics')",
                        params![attempt, name, v],
                    )?;
                }
                for (name, v) in &r.cost {
                    tx.execute(
                        "INSERT OR REPLACE INTO metrics (attempt_id, name, value, kind) VALUES (?1, ?2, ?3, 'cost')",
                        params![attempt, name, v],
                    )?;
                }
                if r.outcome == "succeeded" {
                    let run_dir: String = tx.query_row(
                        "SELECT run_dir FROM attempts WHERE id = ?1",
                        [attempt],
                        |row| row.get(0),
                    )?;
                    tx.execute(
                        "INSERT OR REPLACE INTO series (job_id, attempt_id, path, columns) VALUES (?1, ?2, ?3, ?4)",
                        params![
                            job_id,
                            attempt,
                            Path::new(&run_dir).join("series.csv").display().to_string(),
                            r.series_columns.join(",")
                        ],
                    )?;
                    "succeeded".into()
                } else if diverged_count < retry_d {
                    tx.execute(
                        "UPDATE jobs SET dt_factor = dt_factor * 0.5, diverged_count = diverged_count + 1 WHERE id = ?1",
                        [job_id],
                    )?;
                    "queued".into()
                } else {
                    "diverged".into()
                }
            }
            Finish::Result(_) => job_state.clone(),
            Finish::LostInSlurm(l) if job_open && lost_streak >= i64::from(l.max_losses) => {
                job_reason = Some(format!(
                    "Slurm lost its task {} times in a row before it could checkpoint \
                     (last: {}); a longer time limit (--time or [slurm] time) lets it reach \
                     one, [slurm] max_losses allows more",
                    l.max_losses,
                    l.state.as_deref().unwrap_or("state unknown")
                ));
                "failed".into()
            }
            Finish::Interrupted | Finish::Lost | Finish::LostInSlurm(_) if job_open => {
                tx.execute(
                    "UPDATE jobs SET interruptions = interruptions + 1 WHERE id = ?1",
                    [job_id],
                )?;
                "queued".into()
            }
            Finish::Failed(_) if job_open => {
                tx.execute(
                    "UPDATE jobs SET failures = failures + 1 WHERE id = ?1",
                    [job_id],
                )?;
                if failures < retry_f {
                    "queued".into()
                } else {
                    "failed".into()
                }
            }
            _ => job_state.clone(),
        };
        let accepted_now = matches!(finish, Finish::Result(r) if r.outcome == "succeeded" || new_state == "diverged")
            && accepted.is_none()
            && (open || job_open);
        tx.execute(
            "UPDATE jobs SET state = ?2, reason = ?3, updated_at = ?4,
                 accepted_attempt = CASE WHEN ?5 THEN ?6 ELSE accepted_attempt END
             WHERE id = ?1",
            params![job_id, new_state, job_reason, t, accepted_now, attempt],
        )?;
        event(
            &tx,
            Some(job_id),
            Some(attempt),
            &outcome,
            reason.as_deref().unwrap_or(""),
        )?;
        Self::unblock(&tx)?;
        tx.commit()?;
        Ok(new_state)
    }

    /// Jobs stuck in `running` with no open attempt (a crash between claim and spawn)
    /// go back to the queue.
    pub fn requeue_orphans(&mut self) -> Result<usize> {
        let tx = self.immediate()?;
        let n = tx.execute(
            "UPDATE jobs SET state = 'queued', updated_at = ?1 WHERE state = 'running'
             AND NOT EXISTS (SELECT 1 FROM attempts a WHERE a.job_id = jobs.id AND a.outcome IS NULL)",
            [now()],
        )?;
        tx.commit()?;
        Ok(n)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn loss(progressed: bool) -> Finish {
        Finish::LostInSlurm(SlurmLoss {
            state: Some("TIMEOUT".into()),
            progressed,
            max_losses: 3,
        })
    }

    /// Slurm's losses end a job only when they come `max_losses` times in a row with no
    /// checkpoint between them: a loss after a new checkpoint, or an interruption (which
    /// checkpoints), starts the count again.
    #[test]
    fn losses_without_progress_end_a_job_only_when_they_come_in_a_row() {
        let (mut db, _, dir) = super::super::scratch::submitted("losses", "1.0");
        let worker = db.register_worker().unwrap();
        let end = |db: &mut Db, f: Finish| {
            let c = db.claim(worker).unwrap().expect("the job is queued");
            db.finish(c.attempt_id, &f, Usage::default()).unwrap()
        };
        let kept = [
            loss(false),
            loss(false),
            loss(true),
            loss(false),
            loss(false),
            Finish::Interrupted,
            loss(false),
            loss(false),
        ];
        for f in kept {
            assert_eq!(end(&mut db, f), "queued");
        }
        assert_eq!(end(&mut db, loss(false)), "failed");
        // `retry` gives it the count afresh.
        assert_eq!(db.retry(Some("losses"), &[]).unwrap().0, 1);
        assert_eq!(end(&mut db, loss(false)), "queued");
        assert_eq!(end(&mut db, loss(false)), "queued");
        assert_eq!(end(&mut db, loss(false)), "failed");
        let reason: String = db
            .conn
            .query_row("SELECT reason FROM jobs", [], |r| r.get(0))
            .unwrap();
        assert!(
            reason.contains("lost its task 3 times in a row") && reason.contains("TIMEOUT"),
            "{reason}"
        );
        let attempt: String = db
            .conn
            .query_row(
                "SELECT reason FROM attempts ORDER BY id DESC LIMIT 1",
                [],
                |r| r.get(0),
            )
            .unwrap();
        assert_eq!(attempt, "Slurm: TIMEOUT, no new checkpoint");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
