//! The job database: studies, jobs, their dependencies, attempts, metrics and events in one
//! SQLite file (WAL; every write a short `BEGIN IMMEDIATE` transaction; never a transaction
//! held while a job runs). Readers (`status`, `report`, `export`) open it read-only.

use crate::model::jobspec::JobSpec;
use crate::scene::{JobResult, Scene};
use crate::study::Study;
use rusqlite::{params, Connection, OpenFlags, OptionalExtension, TransactionBehavior};
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::time::Duration;

/// The schema version this build writes (`PRAGMA user_version`).
pub const SCHEMA_VERSION: i64 = 2;

/// Errors of the database layer.
#[derive(Debug)]
pub enum DbError {
    /// SQLite said no.
    Sql(rusqlite::Error),
    /// The file does not exist (read-only open).
    Missing(PathBuf),
    /// Written by a newer jellybatch.
    TooNew(i64),
    /// Anything else.
    Other(String),
}

impl std::fmt::Display for DbError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            DbError::Sql(e) => write!(f, "database: {e}"),
            DbError::Missing(p) => write!(
                f,
                "no job database at {} (submit a study first: jellybatch submit FILE)",
                p.display()
            ),
            DbError::TooNew(v) => write!(
                f,
                "the database has schema version {v}, newer than this jellybatch ({SCHEMA_VERSION})"
            ),
            DbError::Other(s) => write!(f, "{s}"),
        }
    }
}

impl std::error::Error for DbError {}

impl From<rusqlite::Error> for DbError {
    fn from(e: rusqlite::Error) -> Self {
        DbError::Sql(e)
    }
}

type Result<T> = std::result::Result<T, DbError>;

/// (id, key, spec_json, resolved_json, checkpoint_seconds, cost_estimate, dt_factor).
type ClaimedRow = (i64, String, String, Option<String>, f64, f64, f64);

/// (attempt number, outcome, reason) of one attempt.
pub type AttemptSummary = (i64, Option<String>, Option<String>);

/// Each migration takes the schema from version `i` to `i + 1`.
const MIGRATIONS: &[&str] = &[
    r#"
CREATE TABLE studies (
    id INTEGER PRIMARY KEY,
    name TEXT NOT NULL UNIQUE,
    path TEXT NOT NULL,
    scene TEXT NOT NULL,
    description TEXT NOT NULL,
    spec_text TEXT NOT NULL,
    spec_sha256 TEXT NOT NULL,
    submitted_at REAL NOT NULL
);
CREATE TABLE jobs (
    id INTEGER PRIMARY KEY,
    key TEXT NOT NULL UNIQUE,
    scene TEXT NOT NULL,
    mode TEXT NOT NULL,
    spec_json TEXT NOT NULL,
    resolved_json TEXT,
    state TEXT NOT NULL CHECK (state IN
        ('blocked','queued','running','succeeded','diverged','failed','cancelled','dep_failed')),
    reason TEXT,
    priority INTEGER NOT NULL DEFAULT 0,
    cost_estimate REAL NOT NULL DEFAULT 0,
    checkpoint_seconds REAL NOT NULL DEFAULT 120,
    retry_diverged INTEGER NOT NULL DEFAULT 0,
    retry_failed INTEGER NOT NULL DEFAULT 0,
    diverged_count INTEGER NOT NULL DEFAULT 0,
    failures INTEGER NOT NULL DEFAULT 0,
    interruptions INTEGER NOT NULL DEFAULT 0,
    dt_factor REAL NOT NULL DEFAULT 1,
    accepted_attempt INTEGER,
    created_at REAL NOT NULL,
    updated_at REAL NOT NULL
);
CREATE INDEX jobs_claim ON jobs (state, priority DESC, cost_estimate DESC, id);
CREATE TABLE study_jobs (
    study_id INTEGER NOT NULL REFERENCES studies(id) ON DELETE CASCADE,
    job_id INTEGER NOT NULL REFERENCES jobs(id),
    sub TEXT NOT NULL,
    labels_json TEXT NOT NULL,
    ord INTEGER NOT NULL,
    PRIMARY KEY (study_id, job_id)
);
CREATE TABLE job_deps (
    job_id INTEGER NOT NULL REFERENCES jobs(id),
    upstream_id INTEGER NOT NULL REFERENCES jobs(id),
    param TEXT NOT NULL,
    metric TEXT NOT NULL,
    PRIMARY KEY (job_id, param)
);
CREATE TABLE workers (
    id INTEGER PRIMARY KEY,
    host TEXT NOT NULL,
    pid INTEGER NOT NULL,
    pid_start TEXT NOT NULL,
    boot_id TEXT NOT NULL,
    started_at REAL NOT NULL,
    heartbeat_at REAL NOT NULL,
    stopped_at REAL
);
CREATE TABLE attempts (
    id INTEGER PRIMARY KEY,
    job_id INTEGER NOT NULL REFERENCES jobs(id),
    attempt_no INTEGER NOT NULL,
    worker_id INTEGER REFERENCES workers(id),
    host TEXT NOT NULL,
    pid INTEGER,
    run_dir TEXT NOT NULL,
    started_at REAL NOT NULL,
    heartbeat_at REAL NOT NULL,
    ended_at REAL,
    outcome TEXT CHECK (outcome IS NULL OR outcome IN
        ('succeeded','diverged','failed','interrupted','lost','cancelled')),
    exit_code INTEGER,
    reason TEXT,
    progress REAL NOT NULL DEFAULT 0,
    wall_seconds REAL,
    cpu_seconds REAL,
    peak_rss_kb INTEGER,
    UNIQUE (job_id, attempt_no)
);
CREATE INDEX attempts_open ON attempts (job_id) WHERE outcome IS NULL;
CREATE TABLE metrics (
    attempt_id INTEGER NOT NULL REFERENCES attempts(id),
    name TEXT NOT NULL,
    value REAL NOT NULL,
    kind TEXT NOT NULL CHECK (kind IN ('physics','cost')),
    PRIMARY KEY (attempt_id, name)
);
CREATE TABLE series (
    job_id INTEGER PRIMARY KEY REFERENCES jobs(id),
    attempt_id INTEGER NOT NULL REFERENCES attempts(id),
    path TEXT NOT NULL,
    columns TEXT NOT NULL
);
CREATE TABLE events (
    id INTEGER PRIMARY KEY,
    ts REAL NOT NULL,
    job_id INTEGER,
    attempt_id INTEGER,
    kind TEXT NOT NULL,
    detail TEXT NOT NULL
);
"#,
    // 2: a job shared by two sub-studies of one study belongs to both (the ch. 4 reference
    // bell is in three of its sweeps): the key of study_jobs gains the sub-study.
    r#"
CREATE TABLE study_jobs_v2 (
    study_id INTEGER NOT NULL REFERENCES studies(id) ON DELETE CASCADE,
    job_id INTEGER NOT NULL REFERENCES jobs(id),
    sub TEXT NOT NULL,
    labels_json TEXT NOT NULL,
    ord INTEGER NOT NULL,
    PRIMARY KEY (study_id, job_id, sub)
);
INSERT INTO study_jobs_v2 (study_id, job_id, sub, labels_json, ord)
    SELECT study_id, job_id, sub, labels_json, ord FROM study_jobs;
DROP TABLE study_jobs;
ALTER TABLE study_jobs_v2 RENAME TO study_jobs;
"#,
];

/// Seconds since the Unix epoch.
pub fn now() -> f64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_secs_f64())
        .unwrap_or(0.0)
}

/// An open job database.
pub struct Db {
    conn: Connection,
    path: PathBuf,
}

/// What `submit` did.
#[derive(Clone, Debug, PartialEq)]
pub struct SubmitSummary {
    /// Jobs created.
    pub new: usize,
    /// Jobs that already existed.
    pub existing: usize,
    /// Of those, already finished.
    pub finished: usize,
}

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
    /// Crashed or exited with an error.
    Failed(String),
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
    /// Spec as run.
    pub resolved: Option<JobSpec>,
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

fn configure(conn: &Connection) -> Result<()> {
    conn.busy_timeout(Duration::from_secs(30))?;
    conn.pragma_update(None, "foreign_keys", "ON")?;
    Ok(())
}

impl Db {
    /// Opens (creating if needed) for writing, and migrates to the current schema.
    pub fn open(path: &Path) -> Result<Db> {
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir)
                .map_err(|e| DbError::Other(format!("cannot create {}: {e}", dir.display())))?;
        }
        let mut conn = Connection::open(path)?;
        configure(&conn)?;
        // WAL lets readers run beside the writer; FULL makes every commit survive power loss.
        let _: String = conn.query_row("PRAGMA journal_mode=WAL", [], |r| r.get(0))?;
        conn.pragma_update(None, "synchronous", "FULL")?;
        let tx = conn.transaction_with_behavior(TransactionBehavior::Exclusive)?;
        let version: i64 = tx.query_row("PRAGMA user_version", [], |r| r.get(0))?;
        if version > SCHEMA_VERSION {
            return Err(DbError::TooNew(version));
        }
        for (i, m) in MIGRATIONS.iter().enumerate().skip(version as usize) {
            tx.execute_batch(m)?;
            tx.pragma_update(None, "user_version", (i + 1) as i64)?;
        }
        tx.commit()?;
        Ok(Db {
            conn,
            path: path.to_path_buf(),
        })
    }

    /// Opens an existing database read-only.
    pub fn open_read_only(path: &Path) -> Result<Db> {
        if !path.exists() {
            return Err(DbError::Missing(path.to_path_buf()));
        }
        let conn = Connection::open_with_flags(
            path,
            OpenFlags::SQLITE_OPEN_READ_ONLY | OpenFlags::SQLITE_OPEN_NO_MUTEX,
        )?;
        configure(&conn)?;
        let version: i64 = conn.query_row("PRAGMA user_version", [], |r| r.get(0))?;
        if version > SCHEMA_VERSION {
            return Err(DbError::TooNew(version));
        }
        if version < SCHEMA_VERSION {
            return Err(DbError::Other(format!(
                "the database has schema version {version}; run any writing command (submit, run) to migrate it"
            )));
        }
        Ok(Db {
            conn,
            path: path.to_path_buf(),
        })
    }

    /// Where run directories live: `runs/` beside the database.
    pub fn runs_root(&self) -> PathBuf {
        self.path
            .parent()
            .map(|p| p.join("runs"))
            .unwrap_or_else(|| PathBuf::from("runs"))
    }

    /// The run directory of a job.
    pub fn run_dir(&self, key: &str) -> PathBuf {
        self.runs_root().join(&key[..2]).join(key)
    }

    fn immediate(&mut self) -> Result<rusqlite::Transaction<'_>> {
        Ok(self
            .conn
            .transaction_with_behavior(TransactionBehavior::Immediate)?)
    }

    /// Adds a study and its jobs in one transaction. Jobs that exist are linked, not added.
    /// Re-submitting a study replaces its list of jobs with the file's.
    pub fn submit(&mut self, study: &Study) -> Result<SubmitSummary> {
        let t = now();
        let sha = crate::model::jobspec::sha256_hex(study.text.as_bytes());
        let tx = self.immediate()?;
        tx.execute(
            "INSERT INTO studies (name, path, scene, description, spec_text, spec_sha256, submitted_at)
             VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7)
             ON CONFLICT(name) DO UPDATE SET path = ?2, scene = ?3, description = ?4,
                 spec_text = ?5, spec_sha256 = ?6, submitted_at = ?7",
            params![
                study.name,
                study.path.display().to_string(),
                study.scene.name(),
                study.description,
                study.text,
                sha,
                t
            ],
        )?;
        let study_id: i64 = tx.query_row(
            "SELECT id FROM studies WHERE name = ?1",
            [&study.name],
            |r| r.get(0),
        )?;
        tx.execute("DELETE FROM study_jobs WHERE study_id = ?1", [study_id])?;
        let mut ids: Vec<i64> = Vec::with_capacity(study.jobs.len());
        let mut summary = SubmitSummary {
            new: 0,
            existing: 0,
            finished: 0,
        };
        for (ord, job) in study.jobs.iter().enumerate() {
            let key = job.spec.key();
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
                }
            }
            let labels = serde_json::to_string(&job.labels).expect("labels serialise");
            tx.execute(
                "INSERT OR IGNORE INTO study_jobs (study_id, job_id, sub, labels_json, ord) VALUES (?1, ?2, ?3, ?4, ?5)",
                params![study_id, id, job.sub, labels, ord as i64],
            )?;
            ids.push(id);
        }
        tx.commit()?;
        Ok(summary)
    }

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
    fn unblock(tx: &rusqlite::Transaction<'_>) -> Result<()> {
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
    pub fn claim(&mut self, worker: i64) -> Result<Option<Claim>> {
        let runs = self.runs_root();
        let tx = self.immediate()?;
        Self::unblock(&tx)?;
        let row: Option<ClaimedRow> = tx
            .query_row(
                "UPDATE jobs SET state = 'running', updated_at = ?1
                 WHERE id = (SELECT id FROM jobs WHERE state = 'queued'
                             ORDER BY priority DESC, cost_estimate DESC, id LIMIT 1)
                 RETURNING id, key, spec_json, resolved_json, checkpoint_seconds, cost_estimate, dt_factor",
                [now()],
                |r| {
                    Ok((
                        r.get(0)?,
                        r.get(1)?,
                        r.get(2)?,
                        r.get(3)?,
                        r.get(4)?,
                        r.get(5)?,
                        r.get(6)?,
                    ))
                },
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
            "INSERT INTO attempts (job_id, attempt_no, worker_id, host, run_dir, started_at, heartbeat_at)
             VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?6)",
            params![job_id, attempt_no, worker, crate::platform::proc::hostname(), run_dir.display().to_string(), t],
        )?;
        let attempt_id = tx.last_insert_rowid();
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

    /// Heartbeat of the worker and its running attempts (with their progress).
    pub fn heartbeat(&mut self, worker: i64, attempts: &[(i64, f64)]) -> Result<()> {
        let t = now();
        let tx = self.immediate()?;
        tx.execute(
            "UPDATE workers SET heartbeat_at = ?2 WHERE id = ?1",
            params![worker, t],
        )?;
        for (a, p) in attempts {
            tx.execute(
                "UPDATE attempts SET heartbeat_at = ?2, progress = ?3 WHERE id = ?1 AND outcome IS NULL",
                params![a, t, p],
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
        let (job_id, open, job_state, accepted, retry_d, retry_f, diverged_count, failures): (
            i64,
            bool,
            String,
            Option<i64>,
            i64,
            i64,
            i64,
            i64,
        ) = tx.query_row(
            "SELECT a.job_id, a.outcome IS NULL, j.state, j.accepted_attempt, j.retry_diverged,
                    j.retry_failed, j.diverged_count, j.failures
             FROM attempts a JOIN jobs j ON j.id = a.job_id WHERE a.id = ?1",
            [attempt],
            |r| {
                Ok((
                    r.get(0)?,
                    r.get(1)?,
                    r.get(2)?,
                    r.get(3)?,
                    r.get(4)?,
                    r.get(5)?,
                    r.get(6)?,
                    r.get(7)?,
                ))
            },
        )?;
        let (outcome, reason) = match finish {
            Finish::Result(r) => (r.outcome.clone(), r.reason.clone()),
            Finish::Interrupted => ("interrupted".to_string(), None),
            Finish::Lost => ("lost".to_string(), None),
            Finish::Failed(why) => ("failed".to_string(), Some(why.clone())),
        };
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
        let job_open = matches!(job_state.as_str(), "running" | "queued");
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
            Finish::Interrupted | Finish::Lost if job_open => {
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
            params![job_id, new_state, reason, t, accepted_now, attempt],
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
                 dt_factor = 1, updated_at = ?2
             WHERE id = ?1 AND state IN ('failed','diverged','cancelled','dep_failed')",
        )?;
        Ok((n, ended))
    }

    /// Runs `sql` (parameters: job id, now) for each selected job in one transaction.
    fn update_each(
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

    fn select_ids(&self, study: Option<&str>, keys: &[String]) -> Result<Vec<i64>> {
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

    fn study_id(&self, name: &str) -> Result<i64> {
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
                    (SELECT path FROM series s WHERE s.job_id = j.id)
             FROM study_jobs sj JOIN jobs j ON j.id = sj.job_id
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
            ))
        })?;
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
            ) = row?;
            let bad = |e: serde_json::Error| DbError::Other(format!("job {key}: {e}"));
            let spec: JobSpec = serde_json::from_str(&spec).map_err(bad)?;
            let resolved: Option<JobSpec> = match resolved {
                Some(r) => Some(serde_json::from_str(&r).map_err(bad)?),
                None => None,
            };
            let labels = match serde_json::from_str::<Value>(&labels).map_err(bad)? {
                Value::Object(m) => m,
                _ => Default::default(),
            };
            let metrics = match accepted {
                Some(a) => {
                    let mut ms = self
                        .conn
                        .prepare("SELECT name, value, kind FROM metrics WHERE attempt_id = ?1")?;
                    let v: Vec<(String, f64, String)> = ms
                        .query_map([a], |r| Ok((r.get(0)?, r.get(1)?, r.get(2)?)))?
                        .collect::<std::result::Result<_, _>>()?;
                    v
                }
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
                metrics,
                attempts,
                progress,
                heartbeat_age: hb.map(|h| t - h),
                series: series.map(PathBuf::from),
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

    /// Number of jobs that could still be claimed or are running.
    pub fn pending(&self) -> Result<(i64, i64)> {
        Ok(self.conn.query_row(
            "SELECT COALESCE(SUM(state IN ('queued','blocked')), 0), COALESCE(SUM(state = 'running'), 0) FROM jobs",
            [],
            |r| Ok((r.get(0)?, r.get(1)?)),
        )?)
    }

    /// Jobs not finished and their expected wall seconds on one core: queued and blocked
    /// jobs whole, running ones by the fraction their attempt has left.
    pub fn remaining_work(&self) -> Result<(i64, f64)> {
        Ok(self.conn.query_row(
            "SELECT COUNT(*), COALESCE(SUM(j.cost_estimate / j.dt_factor * (1 - COALESCE(
                 (SELECT progress FROM attempts a WHERE a.job_id = j.id AND a.outcome IS NULL), 0))), 0)
             FROM jobs j WHERE j.state IN ('queued','blocked','running')",
            [],
            |r| Ok((r.get(0)?, r.get(1)?)),
        )?)
    }

    /// Attempts of a job: (attempt_no, outcome, reason).
    pub fn attempts_of(&self, job_id: i64) -> Result<Vec<AttemptSummary>> {
        let mut stmt = self.conn.prepare(
            "SELECT attempt_no, outcome, reason FROM attempts WHERE job_id = ?1 ORDER BY attempt_no",
        )?;
        let rows = stmt.query_map([job_id], |r| Ok((r.get(0)?, r.get(1)?, r.get(2)?)))?;
        Ok(rows.collect::<std::result::Result<_, _>>()?)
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

fn event(
    tx: &rusqlite::Transaction<'_>,
    job: Option<i64>,
    attempt: Option<i64>,
    kind: &str,
    detail: &str,
) -> Result<()> {
    tx.execute(
        "INSERT INTO events (ts, job_id, attempt_id, kind, detail) VALUES (?1, ?2, ?3, ?4, ?5)",
        params![now(), job, attempt, kind, detail],
    )?;
    Ok(())
}
