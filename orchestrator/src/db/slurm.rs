//! What the database keeps of Slurm: each submission (one `sbatch` of a job array),
//! recorded before `sbatch` runs, the array task of each attempt and its last state, a
//! study's `[slurm]` table, and the peak memory of earlier jobs of a size.

use crate::model::slurm::SlurmOptions;
use rusqlite::{params, OptionalExtension};
use serde_json::Value;

use super::store::*;

/// An attempt's Slurm task.
#[derive(Clone, Debug, PartialEq)]
pub struct SlurmTask {
    /// The submission's row id.
    pub submission: i64,
    /// The submission's job name (how `squeue` finds it when its id was never recorded).
    pub job_name: String,
    /// Slurm's job id of the array, once `sbatch` answered.
    pub array_id: Option<String>,
    /// The task's index in the array.
    pub index: i64,
    /// The checkpoint the attempt was submitted to resume from (`RunDir::checkpoint_stamp`;
    /// None for attempts submitted before schema 5).
    pub resumes_from: Option<String>,
}

impl SlurmTask {
    /// Slurm's name of the task, `ARRAY_INDEX` (None until the array id is known).
    pub fn task_id(&self) -> Option<String> {
        self.array_id
            .as_ref()
            .map(|id| format!("{id}_{}", self.index))
    }
}

/// The parameters that size a job: jobs that agree on them use about the same memory.
const SIZE_KEYS: &[&str] = &[
    "cells_per_length",
    "domain",
    "point_density",
    "symmetry",
    "markers_per_length",
    "coupling",
];

impl Db {
    /// Records a submission of `attempts` (attempt id, array index, the checkpoint it
    /// resumes from) under a job name made of `prefix` and the submission's id, before
    /// `sbatch` runs. Returns the submission id and the job name.
    pub fn slurm_submission_begin(
        &mut self,
        prefix: &str,
        attempts: &[(i64, i64, String)],
        script: &str,
    ) -> Result<(i64, String)> {
        let tx = self.immediate()?;
        tx.execute(
            "INSERT INTO slurm_submissions (job_name, tasks, script, submitted_at)
             VALUES ('', ?1, ?2, ?3)",
            params![attempts.len() as i64, script, now()],
        )?;
        let id = tx.last_insert_rowid();
        let name = format!("{prefix}-s{id}");
        tx.execute(
            "UPDATE slurm_submissions SET job_name = ?2 WHERE id = ?1",
            params![id, name],
        )?;
        for (attempt, index, stamp) in attempts {
            tx.execute(
                "UPDATE attempts SET slurm_submission = ?2, slurm_index = ?3, slurm_state = 'SUBMITTING',
                     resumes_from = ?4
                 WHERE id = ?1",
                params![attempt, id, index, stamp],
            )?;
        }
        tx.commit()?;
        Ok((id, name))
    }

    /// Records the array's job id once `sbatch` answered.
    pub fn slurm_submission_done(&mut self, submission: i64, array_id: &str) -> Result<()> {
        let tx = self.immediate()?;
        tx.execute(
            "UPDATE slurm_submissions SET slurm_job_id = ?2 WHERE id = ?1",
            params![submission, array_id],
        )?;
        tx.execute(
            "UPDATE attempts SET slurm_state = 'PENDING'
             WHERE slurm_submission = ?1 AND outcome IS NULL",
            [submission],
        )?;
        event(
            &tx,
            None,
            None,
            "slurm_submitted",
            &format!("submission {submission}: Slurm job {array_id}"),
        )?;
        tx.commit()?;
        Ok(())
    }

    /// Records the array id a restarted supervisor found by job name.
    pub fn slurm_submission_found(&mut self, submission: i64, array_id: &str) -> Result<()> {
        let tx = self.immediate()?;
        tx.execute(
            "UPDATE slurm_submissions SET slurm_job_id = ?2 WHERE id = ?1 AND slurm_job_id IS NULL",
            params![submission, array_id],
        )?;
        tx.commit()?;
        Ok(())
    }

    /// The task of an attempt, if Slurm runs it.
    pub fn slurm_task(&self, attempt: i64) -> Result<Option<SlurmTask>> {
        Ok(self
            .conn
            .query_row(
                "SELECT s.id, s.job_name, s.slurm_job_id, a.slurm_index, a.resumes_from
                 FROM attempts a JOIN slurm_submissions s ON s.id = a.slurm_submission
                 WHERE a.id = ?1",
                [attempt],
                |r| {
                    Ok(SlurmTask {
                        submission: r.get(0)?,
                        job_name: r.get(1)?,
                        array_id: r.get(2)?,
                        index: r.get(3)?,
                        resumes_from: r.get(4)?,
                    })
                },
            )
            .optional()?)
    }

    /// Records the states Slurm reported for attempts (those that changed).
    pub fn slurm_states(&mut self, states: &[(i64, String)]) -> Result<()> {
        if states.is_empty() {
            return Ok(());
        }
        let tx = self.immediate()?;
        for (attempt, state) in states {
            tx.execute(
                "UPDATE attempts SET slurm_state = ?2 WHERE id = ?1",
                params![attempt, state],
            )?;
        }
        tx.commit()?;
        Ok(())
    }

    /// Makes `worker` the owner of an open attempt whose task Slurm still holds (a
    /// restarted supervisor follows it instead of running the job again).
    pub fn adopt_attempt(&mut self, attempt: i64, worker: i64) -> Result<()> {
        let tx = self.immediate()?;
        tx.execute(
            "UPDATE attempts SET worker_id = ?2, heartbeat_at = ?3 WHERE id = ?1 AND outcome IS NULL",
            params![attempt, worker, now()],
        )?;
        event(
            &tx,
            None,
            Some(attempt),
            "adopted",
            &format!("by worker {worker}"),
        )?;
        tx.commit()?;
        Ok(())
    }

    /// The `[slurm]` table of the job's study (of the first study that holds it).
    pub fn study_slurm_options(&self, job_id: i64) -> Result<SlurmOptions> {
        let text: Option<String> = self
            .conn
            .query_row(
                "SELECT s.slurm_json FROM study_jobs sj JOIN studies s ON s.id = sj.study_id
                 WHERE sj.job_id = ?1 AND s.slurm_json IS NOT NULL ORDER BY s.id LIMIT 1",
                [job_id],
                |r| r.get(0),
            )
            .optional()?;
        match text {
            None => Ok(SlurmOptions::default()),
            Some(t) => serde_json::from_str(&t)
                .map_err(|e| DbError::Other(format!("a study's [slurm] table: {e}"))),
        }
    }

    /// The `[slurm]` tables of studies with jobs still to run, and the ids of those jobs'
    /// first studies: what `run --executor slurm` checks before it claims anything.
    pub fn pending_slurm_tables(&self) -> Result<Vec<SlurmOptions>> {
        let mut stmt = self.conn.prepare(
            "SELECT DISTINCT s.slurm_json FROM jobs j
             JOIN study_jobs sj ON sj.job_id = j.id JOIN studies s ON s.id = sj.study_id
             WHERE j.state IN ('queued','blocked','running')",
        )?;
        let rows = stmt.query_map([], |r| r.get::<_, Option<String>>(0))?;
        let mut out = vec![SlurmOptions::default()];
        for row in rows {
            if let Some(t) = row? {
                let o: SlurmOptions = serde_json::from_str(&t)
                    .map_err(|e| DbError::Other(format!("a study's [slurm] table: {e}")))?;
                if !out.contains(&o) {
                    out.push(o);
                }
            }
        }
        Ok(out)
    }

    /// The largest peak memory (KiB) an attempt of a job of `scene` with the same size
    /// parameters as `params` recorded, if any did.
    pub fn peak_rss_of_similar(&self, scene: &str, params: &Value) -> Result<Option<i64>> {
        let mut stmt = self.conn.prepare(
            "SELECT j.spec_json, MAX(a.peak_rss_kb) FROM attempts a JOIN jobs j ON j.id = a.job_id
             WHERE j.scene = ?1 AND a.peak_rss_kb IS NOT NULL GROUP BY j.id",
        )?;
        let rows = stmt.query_map([scene], |r| {
            Ok((r.get::<_, String>(0)?, r.get::<_, i64>(1)?))
        })?;
        let size = |p: &Value| -> Vec<Option<Value>> {
            SIZE_KEYS.iter().map(|k| p.get(*k).cloned()).collect()
        };
        let want = size(params);
        let mut best: Option<i64> = None;
        for row in rows {
            let (spec, rss) = row?;
            let Ok(spec) = serde_json::from_str::<Value>(&spec) else {
                continue;
            };
            if size(&spec["params"]) == want {
                best = Some(best.map_or(rss, |b| b.max(rss)));
            }
        }
        Ok(best)
    }

    /// Marks running jobs cancelled (their Slurm tasks are cancelled by the caller) and
    /// returns the Slurm task ids of their open attempts.
    pub fn cancel_slurm_running(
        &mut self,
        study: Option<&str>,
        keys: &[String],
    ) -> Result<Vec<String>> {
        let ids = self.select_ids(study, keys)?;
        let tx = self.immediate()?;
        let mut tasks = Vec::new();
        for id in ids {
            let task: Option<(String, i64)> = tx
                .query_row(
                    "SELECT s.slurm_job_id, a.slurm_index FROM attempts a
                     JOIN slurm_submissions s ON s.id = a.slurm_submission
                     JOIN jobs j ON j.id = a.job_id
                     WHERE a.job_id = ?1 AND a.outcome IS NULL AND j.state = 'running'
                       AND s.slurm_job_id IS NOT NULL",
                    [id],
                    |r| Ok((r.get(0)?, r.get(1)?)),
                )
                .optional()?;
            if let Some((array, index)) = task {
                tx.execute(
                    "UPDATE jobs SET state = 'cancelled', updated_at = ?2 WHERE id = ?1",
                    params![id, now()],
                )?;
                event(&tx, Some(id), None, "cancel", "its Slurm task is cancelled")?;
                tasks.push(format!("{array}_{index}"));
            }
        }
        tx.commit()?;
        Ok(tasks)
    }
}

impl Db {
    /// The claim an open attempt was made under, rebuilt from the database (a restarted
    /// supervisor follows attempts it did not claim).
    pub fn attempt_claim(&self, attempt: i64) -> Result<super::queue::Claim> {
        let (job_id, attempt_no, run_dir, key, spec, resolved, checkpoint_seconds, cost, dt_factor): (
            i64,
            i64,
            String,
            String,
            String,
            Option<String>,
            f64,
            f64,
            f64,
        ) = self.conn.query_row(
            "SELECT a.job_id, a.attempt_no, a.run_dir, j.key, j.spec_json, j.resolved_json,
                    j.checkpoint_seconds, j.cost_estimate, j.dt_factor
             FROM attempts a JOIN jobs j ON j.id = a.job_id WHERE a.id = ?1",
            [attempt],
            |r| r.try_into(),
        )?;
        let mut spec: crate::model::jobspec::JobSpec =
            serde_json::from_str(resolved.as_deref().unwrap_or(&spec))
                .map_err(|e| DbError::Other(format!("job {key}: bad spec: {e}")))?;
        if dt_factor != 1.0 {
            if let Ok(scene) = crate::scene::Scene::by_name(&spec.scene) {
                spec.params = scene.scale_dt(&spec.params, dt_factor);
            }
        }
        Ok(super::queue::Claim {
            job_id,
            attempt_id: attempt,
            attempt_no,
            key,
            spec,
            checkpoint_seconds,
            cost_estimate: cost / dt_factor,
            run_dir: std::path::PathBuf::from(run_dir),
            labels: super::queue::labels_of(&self.conn, job_id)?,
        })
    }
}
