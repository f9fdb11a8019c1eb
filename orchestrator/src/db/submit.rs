//! Writing studies in: submit (jobs, dependencies, the study text) and the user's
//! cancel and retry, each one transaction.

use crate::study::Study;
use rusqlite::{params, OptionalExtension};

use super::store::*;

/// What `submit` did.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct SubmitSummary {
    /// Jobs created.
    pub new: usize,
    /// Jobs that already existed.
    pub existing: usize,
    /// Of those, already finished.
    pub finished: usize,
    /// Of the finished ones, those whose accepted result another code version made.
    pub other_code: Vec<(String, String)>,
    /// Jobs the study held before and the file no longer has (an edit dropped them).
    pub removed: usize,
    /// Of those, jobs another study still holds (left as they are).
    pub removed_shared: usize,
    /// Of those, queued or blocked jobs that belong to no study now and were cancelled.
    pub removed_cancelled: usize,
    /// Of those, queued or blocked jobs kept (`keep_removed`): they stay in the database
    /// but `run` does not run a job outside every study.
    pub removed_kept: usize,
    /// Of those, jobs running now: their attempt ends as it would, nothing follows it.
    pub removed_running: usize,
    /// Jobs an earlier edit had cancelled that the file holds again: queued again.
    pub restored: usize,
}

/// How `submit` treats an edited study.
#[derive(Clone, Copy, Debug, Default)]
pub struct SubmitOptions {
    /// Leave the queued jobs that the edit dropped (and no other study holds) queued
    /// instead of cancelling them.
    pub keep_removed: bool,
}

impl Db {
    /// Adds a study and its jobs in one transaction, cancelling queued jobs that an edit of
    /// the study dropped (see [`Db::submit_with`]).
    pub fn submit(&mut self, study: &Study) -> Result<SubmitSummary> {
        self.submit_with(study, SubmitOptions::default())
    }

    /// Adds a study and its jobs in one transaction. Jobs that exist are linked, not added.
    /// Re-submitting a study replaces its list of jobs with the file's: the jobs the edit
    /// dropped that no other study holds are cancelled if still queued or blocked (unless
    /// `keep_removed`), and jobs an earlier edit cancelled that the file holds again are
    /// queued again.
    pub fn submit_with(&mut self, study: &Study, opts: SubmitOptions) -> Result<SubmitSummary> {
        let t = now();
        let sha = crate::model::jobspec::sha256_hex(study.text.as_bytes());
        let tx = self.immediate()?;
        tx.execute(
            "INSERT INTO studies (name, path, scene, description, spec_text, spec_sha256, submitted_at, slurm_json)
             VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8)
             ON CONFLICT(name) DO UPDATE SET path = ?2, scene = ?3, description = ?4,
                 spec_text = ?5, spec_sha256 = ?6, submitted_at = ?7, slurm_json = ?8",
            params![
                study.name,
                study.path.display().to_string(),
                study.scene.name(),
                study.description,
                study.text,
                sha,
                t,
                study
                    .slurm
                    .as_ref()
                    .map(|o| serde_json::to_string(o).expect("options serialise"))
            ],
        )?;
        let study_id: i64 = tx.query_row(
            "SELECT id FROM studies WHERE name = ?1",
            [&study.name],
            |r| r.get(0),
        )?;
        let before: std::collections::BTreeSet<i64> = {
            let mut stmt =
                tx.prepare("SELECT DISTINCT job_id FROM study_jobs WHERE study_id = ?1")?;
            let rows = stmt.query_map([study_id], |r| r.get(0))?;
            rows.collect::<std::result::Result<_, _>>()?
        };
        tx.execute("DELETE FROM study_jobs WHERE study_id = ?1", [study_id])?;
        let mut ids: Vec<i64> = Vec::with_capacity(study.jobs.len());
        let mut summary = SubmitSummary::default();
        for (ord, job) in study.jobs.iter().enumerate() {
            let key = job.key.clone();
            let spec_json = serde_json::to_string(&job.spec).expect("spec serialises");
            let state = if job.spec.deps.is_empty() {
                "queued"
            } else {
                "blocked"
            };
            let added = tx.execute(
                "INSERT INTO jobs (key, scene, mode, spec_json, state, priority, cost_estimate,
                     checkpoint_seconds, retry_diverged, retry_failed, created_at, updated_at)
                 VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9, ?10, ?11, ?11)
                 ON CONFLICT(key) DO NOTHING",
                params![
                    key,
                    job.spec.scene,
                    job.spec.mode,
                    spec_json,
                    state,
                    study.options.priority,
                    job.cost_seconds,
                    study.options.checkpoint_seconds,
                    study.options.retry_diverged,
                    study.options.retry_failed,
                    t
                ],
            )?;
            let (id, state): (i64, String) =
                tx.query_row("SELECT id, state FROM jobs WHERE key = ?1", [&key], |r| {
                    Ok((r.get(0)?, r.get(1)?))
                })?;
            if added == 1 {
                summary.new += 1;
                for (d, &u) in job.spec.deps.iter().zip(&job.upstream) {
                    tx.execute(
                        "INSERT INTO job_deps (job_id, upstream_id, param, metric) VALUES (?1, ?2, ?3, ?4)",
                        params![id, ids[u], d.param, d.metric],
                    )?;
                }
                event(&tx, Some(id), None, "submitted", &study.name)?;
            } else {
                summary.existing += 1;
                if matches!(
                    state.as_str(),
                    "succeeded" | "diverged" | "failed" | "dep_failed"
                ) {
                    summary.finished += 1;
                    let made_by: Option<String> = tx
                        .query_row(
                            "SELECT a.code_version FROM jobs j JOIN attempts a ON a.id = j.accepted_attempt
                             WHERE j.id = ?1",
                            [id],
                            |r| r.get(0),
                        )
                        .optional()?
                        .flatten();
                    if let Some(v) =
                        made_by.filter(|v| v != crate::platform::provenance::CODE_VERSION)
                    {
                        summary.other_code.push((key.clone(), v));
                    }
                }
                let restored = tx.execute(
                    "UPDATE jobs SET state = CASE WHEN EXISTS (SELECT 1 FROM job_deps WHERE job_id = ?1)
                                     THEN 'blocked' ELSE 'queued' END,
                         reason = NULL, removed_by = NULL, updated_at = ?2
                     WHERE id = ?1 AND state = 'cancelled' AND removed_by IS NOT NULL",
                    params![id, t],
                )?;
                if restored == 1 {
                    summary.restored += 1;
                    event(&tx, Some(id), None, "restored", &study.name)?;
                }
            }
            let labels = serde_json::to_string(&job.labels).expect("labels serialise");
            tx.execute(
                "INSERT OR IGNORE INTO study_jobs (study_id, job_id, sub, labels_json, ord) VALUES (?1, ?2, ?3, ?4, ?5)",
                params![study_id, id, job.sub, labels, ord as i64],
            )?;
            ids.push(id);
        }
        let kept: std::collections::BTreeSet<i64> = ids.iter().copied().collect();
        for &id in before.difference(&kept) {
            summary.removed += 1;
            let (state, shared): (String, bool) = tx.query_row(
                "SELECT state, EXISTS (SELECT 1 FROM study_jobs WHERE job_id = ?1) FROM jobs WHERE id = ?1",
                [id],
                |r| Ok((r.get(0)?, r.get(1)?)),
            )?;
            if shared {
                summary.removed_shared += 1;
            } else if state == "running" {
                summary.removed_running += 1;
            } else if matches!(state.as_str(), "queued" | "blocked") {
                if opts.keep_removed {
                    summary.removed_kept += 1;
                } else {
                    tx.execute(
                        "UPDATE jobs SET state = 'cancelled', removed_by = ?2, updated_at = ?3,
                             reason = 'dropped by an edit of study ' || ?2
                         WHERE id = ?1",
                        params![id, study.name, t],
                    )?;
                    event(&tx, Some(id), None, "removed", &study.name)?;
                    summary.removed_cancelled += 1;
                }
            }
        }
        tx.commit()?;
        Ok(summary)
    }

    /// Cancels queued or blocked jobs of a study (or the given keys); running ones are
    /// cancelled when their attempt ends. Returns how many.
    pub fn cancel(&mut self, study: Option<&str>, keys: &[String]) -> Result<usize> {
        self.update_each(
            study,
            keys,
            "cancel",
            "UPDATE jobs SET state = 'cancelled', updated_at = ?2
             WHERE id = ?1 AND state IN ('queued','blocked')",
        )
    }

    /// Re-queues failed, diverged, cancelled and dep_failed jobs (fresh budgets). Returns
    /// how many, and the keys of those that had ended failed or diverged: their run
    /// directories still hold that attempt's result, which the next attempt would take
    /// as its own (see [`crate::exec::rundir::RunDir::clear_for_fresh_start`]).
    pub fn retry(&mut self, study: Option<&str>, keys: &[String]) -> Result<(usize, Vec<String>)> {
        let mut ended = Vec::new();
        for id in self.select_ids(study, keys)? {
            let (key, state): (String, String) =
                self.conn
                    .query_row("SELECT key, state FROM jobs WHERE id = ?1", [id], |r| {
                        Ok((r.get(0)?, r.get(1)?))
                    })?;
            if state == "failed" || state == "diverged" {
                ended.push(key);
            }
        }
        let n = self.update_each(
            study,
            keys,
            "retry",
            "UPDATE jobs SET state = CASE WHEN EXISTS (SELECT 1 FROM job_deps WHERE job_id = ?1)
                               THEN 'blocked' ELSE 'queued' END,
                 reason = NULL, failures = 0, diverged_count = 0, accepted_attempt = NULL,
                 lost_streak = 0, dt_factor = 1, updated_at = ?2
             WHERE id = ?1 AND state IN ('failed','diverged','cancelled','dep_failed')",
        )?;
        Ok((n, ended))
    }

    /// Runs `sql` (parameters: job id, now) for each selected job in one transaction.
    pub(super) fn update_each(
        &mut self,
        study: Option<&str>,
        keys: &[String],
        what: &str,
        sql: &str,
    ) -> Result<usize> {
        let ids = self.select_ids(study, keys)?;
        let tx = self.immediate()?;
        let mut n = 0;
        for id in ids {
            n += tx.execute(sql, params![id, now()])?;
        }
        event(&tx, None, None, what, &format!("{n} jobs"))?;
        tx.commit()?;
        Ok(n)
    }
}
