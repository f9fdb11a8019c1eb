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

/// The time left ([`Db::eta`]).
#[derive(Clone, Debug, PartialEq)]
pub struct Eta {
    /// Jobs queued, blocked or running.
    pub jobs_left: i64,
    /// Seconds of one core they need, at the observed speed.
    pub work_seconds: f64,
    /// Wall seconds at the given parallelism (at least the longest running job's rest).
    pub wall_seconds: f64,
    /// Seconds taken per estimated second (1: as estimated).
    pub speed: f64,
    /// Where the speed comes from.
    pub source: &'static str,
}

/// One attempt as `jellybatch log` shows it.
#[derive(Clone, Debug)]
pub struct AttemptDetail {
    /// 1, 2, ...
    pub attempt_no: i64,
    /// Start, seconds since the epoch.
    pub started_at: f64,
    /// End, if it ended.
    pub ended_at: Option<f64>,
    /// How it ended.
    pub outcome: Option<String>,
    /// Why (diverged, failed).
    pub reason: Option<String>,
    /// Wall seconds.
    pub wall_seconds: Option<f64>,
    /// CPU seconds.
    pub cpu_seconds: Option<f64>,
    /// Peak resident memory, KiB.
    pub peak_rss_kb: Option<i64>,
    /// Host.
    pub host: String,
    /// Code version (absent before schema 4).
    pub code_version: Option<String>,
    /// Run directory.
    pub run_dir: String,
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

    /// The time left, as `run` and `status` both show it: each job's estimate scaled by
    /// how fast the jobs running now go against their estimates (failing those, the
    /// attempts that ended in the last day), running jobs by the part they have left;
    /// the wall time with `jobs_at_once` jobs at once. `study` limits it to one study.
    pub fn eta(&self, jobs_at_once: usize, study: Option<&str>) -> Result<Eta> {
        let t = now();
        let in_study = match study {
            Some(name) => format!(
                "EXISTS (SELECT 1 FROM study_jobs sj WHERE sj.job_id = jobs.id AND sj.study_id = {})",
                self.study_id(name)?
            ),
            None => IN_A_STUDY.to_string(),
        };
        // (estimate, progress, progress at start, seconds since the start) of each running
        // attempt; estimates at the step the job runs with.
        let mut stmt = self.conn.prepare(&format!(
            "SELECT jobs.cost_estimate / jobs.dt_factor, a.progress, a.progress_start, ?1 - a.started_at
             FROM jobs JOIN attempts a ON a.job_id = jobs.id AND a.outcome IS NULL
             WHERE jobs.state = 'running' AND {in_study}"
        ))?;
        let running: Vec<(f64, f64, f64, f64)> = stmt
            .query_map([t], |r| r.try_into())?
            .collect::<std::result::Result<_, _>>()?;
        let (queued_n, queued_work): (i64, f64) = self.conn.query_row(
            &format!(
                "SELECT COUNT(*), COALESCE(SUM(cost_estimate / dt_factor), 0) FROM jobs
                 WHERE state IN ('queued','blocked') AND {in_study}"
            ),
            [],
            |r| Ok((r.get(0)?, r.get(1)?)),
        )?;
        // Seconds taken per estimated second, from attempts that have run long enough
        // to tell (20 s and half a percent of their job).
        let (mut took, mut expected) = (0.0, 0.0);
        for &(est, p, p0, elapsed) in &running {
            if elapsed > 20.0 && p - p0 > 0.005 && est > 0.0 {
                took += elapsed;
                expected += est * (p - p0);
            }
        }
        let source = if expected > 0.0 {
            "the running jobs"
        } else {
            let (w, e): (f64, f64) = self.conn.query_row(
                "SELECT COALESCE(SUM(a.wall_seconds), 0),
                        COALESCE(SUM(j.cost_estimate / j.dt_factor * (1 - a.progress_start)), 0)
                 FROM attempts a JOIN jobs j ON j.id = a.job_id
                 WHERE a.outcome = 'succeeded' AND a.ended_at > ?1 AND a.wall_seconds > 0",
                [t - 86_400.0],
                |r| Ok((r.get(0)?, r.get(1)?)),
            )?;
            took = w;
            expected = e;
            if e > 0.0 {
                "the jobs finished in the last day"
            } else {
                "the estimates"
            }
        };
        let speed = if expected > 0.0 { took / expected } else { 1.0 };
        let running_left: Vec<f64> = running
            .iter()
            .map(|&(est, p, _, _)| est * (1.0 - p).max(0.0) * speed)
            .collect();
        let work = running_left.iter().sum::<f64>() + queued_work * speed;
        let longest = running_left.iter().copied().fold(0.0, f64::max);
        Ok(Eta {
            jobs_left: queued_n + running.len() as i64,
            work_seconds: work,
            wall_seconds: (work / jobs_at_once.max(1) as f64).max(longest),
            speed,
            source,
        })
    }

    /// A job's state, its running attempt's progress and its step factor, if it exists.
    pub fn job_progress(&self, key: &str) -> Result<Option<(String, f64, f64)>> {
        Ok(self
            .conn
            .query_row(
                "SELECT state, COALESCE((SELECT progress FROM attempts a
                                         WHERE a.job_id = jobs.id AND a.outcome IS NULL), 0),
                        dt_factor
                 FROM jobs WHERE key = ?1",
                [key],
                |r| Ok((r.get(0)?, r.get(1)?, r.get(2)?)),
            )
            .optional()?)
    }

    /// Ids of the jobs a run has to do: queued, blocked or running, in a study.
    pub fn pending_ids(&self) -> Result<Vec<i64>> {
        let mut stmt = self.conn.prepare(&format!(
            "SELECT id FROM jobs WHERE state = 'running' OR (state IN ('queued','blocked') AND {IN_A_STUDY})"
        ))?;
        let rows = stmt.query_map([], |r| r.get(0))?;
        Ok(rows.collect::<std::result::Result<_, _>>()?)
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

    /// A job's id, state, reason and studies (`study/sub`) by its full key.
    pub fn job_overview(&self, key: &str) -> Result<(i64, String, Option<String>, Vec<String>)> {
        let (id, state, reason): (i64, String, Option<String>) = self.conn.query_row(
            "SELECT id, state, reason FROM jobs WHERE key = ?1",
            [key],
            |r| Ok((r.get(0)?, r.get(1)?, r.get(2)?)),
        )?;
        let mut stmt = self.conn.prepare(
            "SELECT s.name, sj.sub, sj.labels_json
             FROM study_jobs sj JOIN studies s ON s.id = sj.study_id WHERE sj.job_id = ?1 ORDER BY s.id",
        )?;
        let rows: Vec<(String, String, String)> = stmt
            .query_map([id], |r| Ok((r.get(0)?, r.get(1)?, r.get(2)?)))?
            .collect::<std::result::Result<_, _>>()?;
        let studies = rows
            .into_iter()
            .map(|(study, sub, json)| {
                let swept = serde_json::from_str::<serde_json::Map<String, Value>>(&json)
                    .unwrap_or_default();
                format!(
                    "{study}/{sub} {}",
                    crate::model::jobspec::swept_text(&swept)
                )
                .trim_end()
                .to_string()
            })
            .collect();
        Ok((id, state, reason, studies))
    }

    /// Every attempt of a job in order, with its times, resources and provenance.
    pub fn attempt_details(&self, job_id: i64) -> Result<Vec<AttemptDetail>> {
        let mut stmt = self.conn.prepare(
            "SELECT attempt_no, started_at, ended_at, outcome, reason, wall_seconds, cpu_seconds,
                    peak_rss_kb, host, code_version, run_dir
             FROM attempts WHERE job_id = ?1 ORDER BY attempt_no",
        )?;
        let rows = stmt.query_map([job_id], |r| {
            Ok(AttemptDetail {
                attempt_no: r.get(0)?,
                started_at: r.get(1)?,
                ended_at: r.get(2)?,
                outcome: r.get(3)?,
                reason: r.get(4)?,
                wall_seconds: r.get(5)?,
                cpu_seconds: r.get(6)?,
                peak_rss_kb: r.get(7)?,
                host: r.get(8)?,
                code_version: r.get(9)?,
                run_dir: r.get(10)?,
            })
        })?;
        Ok(rows.collect::<std::result::Result<_, _>>()?)
    }

    /// A job's events in order: (time, kind, detail).
    pub fn events_of(&self, job_id: i64) -> Result<Vec<(f64, String, String)>> {
        let mut stmt = self
            .conn
            .prepare("SELECT ts, kind, detail FROM events WHERE job_id = ?1 ORDER BY id")?;
        let rows = stmt.query_map([job_id], |r| Ok((r.get(0)?, r.get(1)?, r.get(2)?)))?;
        Ok(rows.collect::<std::result::Result<_, _>>()?)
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

#[cfg(test)]
mod tests {
    use super::*;

    /// `run` and `status` read the same ETA: the estimates scaled by the running jobs'
    /// speed, the running job by what it has left, and the wall time at least its rest.
    #[test]
    fn the_eta_learns_from_the_running_jobs_speed() {
        let (mut db, study, dir) = super::super::scratch::submitted("eta", "0.5, 1.0, 2.0");
        let before = db.eta(2, None).unwrap();
        let estimates: f64 = study.jobs.iter().map(|j| j.cost_seconds).sum();
        assert_eq!(before.source, "the estimates");
        assert!((before.work_seconds - estimates).abs() < 1e-9 * estimates);
        let worker = db.register_worker().unwrap();
        let c = db.claim(worker).unwrap().unwrap();
        // Half done in 100 s: it goes at 100 / (0.5 E) seconds per estimated second. The
        // seconds since its start are read at `eta`'s own clock, a little past 100 however
        // fast the host; `t0` and `t1` bound them.
        let t0 = now();
        db.conn
            .execute(
                "UPDATE attempts SET started_at = ?2 WHERE id = ?1",
                rusqlite::params![c.attempt_id, t0 - 100.0],
            )
            .unwrap();
        db.heartbeat(worker, &[(c.attempt_id, 0.5, 0.0)]).unwrap();
        let eta = db.eta(2, None).unwrap();
        let t1 = now();
        let speed = |elapsed: f64| elapsed / (0.5 * c.cost_estimate);
        assert_eq!(eta.source, "the running jobs");
        let (lo, hi) = (speed(100.0), speed(100.0 + (t1 - t0)));
        assert!(
            eta.speed >= lo * (1.0 - 1e-12) && eta.speed <= hi * (1.0 + 1e-12),
            "{} not in [{lo}, {hi}]",
            eta.speed
        );
        // The rest of the work, at that speed.
        let work = eta.speed * (estimates - 0.5 * c.cost_estimate);
        assert!((eta.work_seconds / work - 1.0).abs() < 1e-9, "{eta:?}");
        // Its own rest at that speed is as long as it has run (100 s and a little); two
        // jobs at once share the rest of the work.
        let rest = eta.speed * 0.5 * c.cost_estimate;
        let wall = (work / 2.0).max(rest);
        assert!((eta.wall_seconds / wall - 1.0).abs() < 1e-9, "{eta:?}");
        assert_eq!(eta.jobs_left, 3);
        // The same study through its name.
        assert_eq!(db.eta(2, Some("eta")).unwrap().jobs_left, 3);
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
