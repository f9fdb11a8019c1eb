//! Reading: studies, jobs with their latest metrics and series, counts and remaining
//! work, for status, report and export.

use crate::model::jobspec::JobSpec;
use rusqlite::OptionalExtension;
use serde_json::Value;
use std::path::PathBuf;

use super::store::*;

/// (attempt number, outcome, reason) of one attempt.
pub type AttemptSummary = (i64, Option<String>, Option<String>);

/// One job row for status, export and report.
#[derive(Clone, Debug)]
pub struct JobRow {
    /// Job id.
    pub id: i64,
    /// Key.
    pub key: String,
    /// Sub-study.
    pub sub: String,
    /// Swept values.
    pub labels: serde_json::Map<String, Value>,
    /// State.
    pub state: String,
    /// Reason of a diverged/failed state.
    pub reason: Option<String>,
    /// Spec as submitted.
    pub spec: JobSpec,
    /// Spec as run: dependent values resolved, the step of a diverged retry scaled by
    /// `dt_factor`.
    pub resolved: Option<JobSpec>,
    /// The factor a diverged job's retries scaled its step by (1: as submitted).
    pub dt_factor: f64,
    /// Estimated wall seconds of the job at the step it runs (or will run) with: a
    /// diverged retry at dt × dt_factor costs 1/dt_factor times the submitted estimate.
    pub cost_estimate: f64,
    /// Accepted attempt's metrics (physics and cost).
    pub metrics: Vec<(String, f64, String)>,
    /// Attempts made.
    pub attempts: i64,
    /// Progress of a running attempt.
    pub progress: Option<f64>,
    /// Age of a running attempt's heartbeat, seconds.
    pub heartbeat_age: Option<f64>,
    /// Path of the time series, if kept.
    pub series: Option<PathBuf>,
    /// The Slurm task of a running attempt and its last state (`1234_5 RUNNING`).
    pub slurm: Option<String>,
    /// Who made the accepted result: code version, build profile and host.
    pub provenance: Option<Provenance>,
}

/// The code, build and machine an attempt ran with.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Provenance {
    /// Git commit (`-dirty` with uncommitted changes) or crate version; empty for an
    /// attempt made before versions were recorded.
    pub code_version: String,
    /// Cargo build profile.
    pub build_profile: String,
    /// Host name.
    pub host: String,
}

impl JobRow {
    /// A metric of its accepted attempt by name and kind (`"physics"` or `"cost"`).
    pub fn metric(&self, name: &str, kind: &str) -> Option<f64> {
        self.metrics
            .iter()
            .find(|(n, _, k)| n == name && k == kind)
            .map(|m| m.1)
    }

    /// A parameter as run (dependent values resolved); an array (a box size) counts by
    /// its first component.
    pub fn param(&self, key: &str) -> Option<f64> {
        let v = self
            .resolved
            .as_ref()
            .unwrap_or(&self.spec)
            .params
            .get(key)?;
        v.as_f64()
            .or_else(|| v.as_array().and_then(|a| a.first()).and_then(Value::as_f64))
    }
}

/// A study row.
#[derive(Clone, Debug)]
pub struct StudyRow {
    /// Id.
    pub id: i64,
    /// Name.
    pub name: String,
    /// Scene.
    pub scene: String,
    /// Description.
    pub description: String,
    /// File it was submitted from.
    pub path: String,
    /// The study file's text as submitted.
    pub text: String,
}

impl Db {
    /// The full key of the one job whose key starts with `prefix`.
    pub fn find_key(&self, prefix: &str) -> Result<String> {
        let mut stmt = self
            .conn
            .prepare("SELECT key FROM jobs WHERE key LIKE ?1 || '%'")?;
        let found: Vec<String> = stmt
            .query_map([prefix], |r| r.get(0))?
            .collect::<std::result::Result<_, _>>()?;
        match found.len() {
            1 => Ok(found.into_iter().next().expect("one")),
            0 => Err(DbError::Other(format!("no job with key {prefix}"))),
            n => Err(DbError::Other(format!(
                "{n} jobs have keys starting with {prefix}"
            ))),
        }
    }

    pub(super) fn select_ids(&self, study: Option<&str>, keys: &[String]) -> Result<Vec<i64>> {
        let mut ids = Vec::new();
        if let Some(s) = study {
            let sid = self.study_id(s)?;
            let mut stmt = self
                .conn
                .prepare("SELECT DISTINCT job_id FROM study_jobs WHERE study_id = ?1")?;
            for r in stmt.query_map([sid], |r| r.get(0))? {
                ids.push(r?);
            }
        }
        for k in keys {
            let key = self.find_key(k)?;
            ids.push(
                self.conn
                    .query_row("SELECT id FROM jobs WHERE key = ?1", [&key], |r| r.get(0))?,
            );
        }
        Ok(ids)
    }

    pub(super) fn study_id(&self, name: &str) -> Result<i64> {
        self.conn
            .query_row("SELECT id FROM studies WHERE name = ?1", [name], |r| {
                r.get(0)
            })
            .optional()?
            .ok_or_else(|| {
                let names = self
                    .studies()
                    .map(|s| s.into_iter().map(|s| s.name).collect::<Vec<_>>().join(", "));
                DbError::Other(format!(
                    "no study `{name}` in the database; the studies are: {}",
                    names.unwrap_or_default()
                ))
            })
    }

    /// All studies.
    pub fn studies(&self) -> Result<Vec<StudyRow>> {
        let mut stmt = self.conn.prepare(
            "SELECT id, name, scene, description, path, spec_text FROM studies ORDER BY id",
        )?;
        let rows = stmt.query_map([], |r| {
            Ok(StudyRow {
                id: r.get(0)?,
                name: r.get(1)?,
                scene: r.get(2)?,
                description: r.get(3)?,
                path: r.get(4)?,
                text: r.get(5)?,
            })
        })?;
        Ok(rows.collect::<std::result::Result<_, _>>()?)
    }

    /// The study named `name`.
    pub fn study(&self, name: &str) -> Result<StudyRow> {
        let id = self.study_id(name)?;
        Ok(self
            .studies()?
            .into_iter()
            .find(|s| s.id == id)
            .expect("the study exists"))
    }

    /// The jobs of a study, in the file's order, with their accepted metrics.
    pub fn jobs_of(&self, study: &str) -> Result<Vec<JobRow>> {
        let sid = self.study_id(study)?;
        let t = now();
        let mut stmt = self.conn.prepare(
            "SELECT j.id, j.key, sj.sub, sj.labels_json, j.state, j.reason, j.spec_json, j.resolved_json,
                    j.cost_estimate, j.accepted_attempt, j.dt_factor,
                    (SELECT COUNT(*) FROM attempts a WHERE a.job_id = j.id),
                    (SELECT progress FROM attempts a WHERE a.job_id = j.id AND a.outcome IS NULL),
                    (SELECT heartbeat_at FROM attempts a WHERE a.job_id = j.id AND a.outcome IS NULL),
                    (SELECT path FROM series s WHERE s.job_id = j.id),
                    (SELECT COALESCE(ss.slurm_job_id || '_' || a.slurm_index, ss.job_name)
                            || ' ' || COALESCE(a.slurm_state, '')
                     FROM attempts a JOIN slurm_submissions ss ON ss.id = a.slurm_submission
                     WHERE a.job_id = j.id AND a.outcome IS NULL),
                    pa.code_version, pa.build_profile, pa.host
             FROM study_jobs sj JOIN jobs j ON j.id = sj.job_id
             LEFT JOIN attempts pa ON pa.id = j.accepted_attempt
             WHERE sj.study_id = ?1 ORDER BY sj.ord",
        )?;
        let rows = stmt.query_map([sid], |r| {
            Ok((
                r.get::<_, i64>(0)?,
                r.get::<_, String>(1)?,
                r.get::<_, String>(2)?,
                r.get::<_, String>(3)?,
                r.get::<_, String>(4)?,
                r.get::<_, Option<String>>(5)?,
                r.get::<_, String>(6)?,
                r.get::<_, Option<String>>(7)?,
                r.get::<_, f64>(8)?,
                r.get::<_, Option<i64>>(9)?,
                r.get::<_, f64>(10)?,
                r.get::<_, i64>(11)?,
                r.get::<_, Option<f64>>(12)?,
                r.get::<_, Option<f64>>(13)?,
                r.get::<_, Option<String>>(14)?,
                r.get::<_, Option<String>>(15)?,
                (
                    r.get::<_, Option<String>>(16)?,
                    r.get::<_, Option<String>>(17)?,
                    r.get::<_, Option<String>>(18)?,
                ),
            ))
        })?;
        // One statement for every job's metrics, not one prepared per job.
        let mut metrics_of = self
            .conn
            .prepare("SELECT name, value, kind FROM metrics WHERE attempt_id = ?1")?;
        let mut out = Vec::new();
        for row in rows {
            let (
                id,
                key,
                sub,
                labels,
                state,
                reason,
                spec,
                resolved,
                cost,
                accepted,
                dt_factor,
                attempts,
                progress,
                hb,
                series,
                slurm,
                (code_version, build_profile, host),
            ) = row?;
            let bad = |e: serde_json::Error| DbError::Other(format!("job {key}: {e}"));
            let spec: JobSpec = serde_json::from_str(&spec).map_err(bad)?;
            let mut resolved: Option<JobSpec> = match resolved {
                Some(r) => Some(serde_json::from_str(&r).map_err(bad)?),
                None => None,
            };
            if dt_factor != 1.0 {
                // A diverged job retried at a smaller step ran with that step: "as run"
                // means it, so a stability map or a ladder puts the point where it ran.
                let mut run = resolved.clone().unwrap_or_else(|| spec.clone());
                if let Ok(scene) = crate::scene::Scene::by_name(&run.scene) {
                    run.params = scene.scale_dt(&run.params, dt_factor);
                }
                resolved = Some(run);
            }
            let labels = match serde_json::from_str::<Value>(&labels).map_err(bad)? {
                Value::Object(m) => m,
                _ => Default::default(),
            };
            let metrics: Vec<(String, f64, String)> = match accepted {
                Some(a) => metrics_of
                    .query_map([a], |r| r.try_into())?
                    .collect::<std::result::Result<_, _>>()?,
                None => Vec::new(),
            };
            out.push(JobRow {
                id,
                key,
                sub,
                labels,
                state,
                reason,
                spec,
                resolved,
                cost_estimate: cost / dt_factor,
                dt_factor,
                metrics,
                attempts,
                progress,
                heartbeat_age: hb.map(|h| t - h),
                series: series.map(PathBuf::from),
                slurm: slurm.map(|s| s.trim().to_string()),
                provenance: host.map(|host| Provenance {
                    code_version: code_version.unwrap_or_default(),
                    build_profile: build_profile.unwrap_or_default(),
                    host,
                }),
            });
        }
        Ok(out)
    }

    /// Jobs by state over the whole database.
    pub fn counts(&self) -> Result<Vec<(String, i64)>> {
        let mut stmt = self
            .conn
            .prepare("SELECT state, COUNT(*) FROM jobs GROUP BY state ORDER BY state")?;
        let rows = stmt.query_map([], |r| Ok((r.get(0)?, r.get(1)?)))?;
        Ok(rows.collect::<std::result::Result<_, _>>()?)
    }

    /// Jobs that belong to no study, by state (an edit of their study dropped them).
    pub fn outside_studies(&self) -> Result<Vec<(String, i64)>> {
        let mut stmt = self.conn.prepare(&format!(
            "SELECT state, COUNT(*) FROM jobs WHERE NOT {IN_A_STUDY} GROUP BY state ORDER BY state"
        ))?;
        let rows = stmt.query_map([], |r| Ok((r.get(0)?, r.get(1)?)))?;
        Ok(rows.collect::<std::result::Result<_, _>>()?)
    }

    /// Number of jobs that could still be claimed or are running.
    pub fn pending(&self) -> Result<(i64, i64)> {
        Ok(self.conn.query_row(
            &format!("SELECT COALESCE(SUM(state IN ('queued','blocked')), 0), COALESCE(SUM(state = 'running'), 0)
                      FROM jobs WHERE state = 'running' OR {IN_A_STUDY}"),
            [],
            |r| Ok((r.get(0)?, r.get(1)?)),
        )?)
    }

    /// Jobs not finished and their expected wall seconds on one core: queued and blocked
    /// jobs whole, running ones by the fraction their attempt has left.
    pub fn remaining_work(&self) -> Result<(i64, f64)> {
        Ok(self.conn.query_row(
            &format!("SELECT COUNT(*), COALESCE(SUM(cost_estimate / dt_factor * (1 - COALESCE(
                 (SELECT progress FROM attempts a WHERE a.job_id = jobs.id AND a.outcome IS NULL), 0))), 0)
             FROM jobs WHERE state = 'running' OR (state IN ('queued','blocked') AND {IN_A_STUDY})"),
            [],
            |r| Ok((r.get(0)?, r.get(1)?)),
        )?)
    }

    /// The states of the jobs with these ids.
    pub fn job_states(&self, ids: &[i64]) -> Result<Vec<String>> {
        let mut stmt = self.conn.prepare("SELECT state FROM jobs WHERE id = ?1")?;
        let mut out = Vec::with_capacity(ids.len());
        for id in ids {
            out.push(stmt.query_row([id], |r| r.get(0))?);
        }
        Ok(out)
    }

    /// Attempts of a job: (attempt_no, outcome, reason).
    pub fn attempts_of(&self, job_id: i64) -> Result<Vec<AttemptSummary>> {
        let mut stmt = self.conn.prepare(
            "SELECT attempt_no, outcome, reason FROM attempts WHERE job_id = ?1 ORDER BY attempt_no",
        )?;
        let rows = stmt.query_map([job_id], |r| Ok((r.get(0)?, r.get(1)?, r.get(2)?)))?;
        Ok(rows.collect::<std::result::Result<_, _>>()?)
    }
}
