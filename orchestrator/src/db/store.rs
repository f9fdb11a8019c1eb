//! The database file: its schema and migrations, opening it (WAL, busy timeout), its
//! transactions and the event log, and the error type of this layer.

use rusqlite::{params, Connection, OpenFlags, TransactionBehavior};
use std::path::{Path, PathBuf};
use std::time::Duration;

/// The schema version this build writes (`PRAGMA user_version`).
pub const SCHEMA_VERSION: i64 = 5;

/// Errors of the database layer.
#[derive(Debug, thiserror::Error)]
pub enum DbError {
    /// SQLite said no.
    #[error("database: {0}")]
    Sql(#[from] rusqlite::Error),
    /// The file does not exist (read-only open).
    #[error("no job database at {} (submit a study first: jellybatch submit FILE)", .0.display())]
    Missing(PathBuf),
    /// Written by a newer jellybatch.
    #[error("the database has schema version {0}, newer than this jellybatch ({SCHEMA_VERSION})")]
    TooNew(i64),
    /// Anything else.
    #[error("{0}")]
    Other(String),
}

pub(super) type Result<T> = std::result::Result<T, DbError>;

/// Each migration takes the schema from version `i` to `i + 1`.
pub(super) const MIGRATIONS: &[&str] = &[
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
    // 3: attempts run by Slurm. A submission (one `sbatch` of a job array) is recorded
    // before `sbatch` runs, so a supervisor killed in between finds its tasks by the
    // submission's job name; each attempt keeps its array index and the task's last state.
    // A study keeps its `[slurm]` table.
    r#"
CREATE TABLE slurm_submissions (
    id INTEGER PRIMARY KEY,
    job_name TEXT NOT NULL,
    slurm_job_id TEXT,
    tasks INTEGER NOT NULL,
    script TEXT NOT NULL,
    submitted_at REAL NOT NULL
);
ALTER TABLE attempts ADD COLUMN slurm_submission INTEGER REFERENCES slurm_submissions(id);
ALTER TABLE attempts ADD COLUMN slurm_index INTEGER;
ALTER TABLE attempts ADD COLUMN slurm_state TEXT;
ALTER TABLE studies ADD COLUMN slurm_json TEXT;
"#,
    // 4: provenance, edited studies and observed speed. Each attempt records the code that ran it (git
    // commit and dirty flag at build time, or the crate version) and the build profile; a
    // job that an edit of its study dropped, and that no other study holds, is cancelled
    // with `removed_by` naming the study, so that submitting the old file again brings it
    // back; an attempt keeps the progress it resumed from, so that its speed can be
    // measured while it runs.
    r#"
ALTER TABLE attempts ADD COLUMN code_version TEXT;
ALTER TABLE attempts ADD COLUMN build_profile TEXT;
ALTER TABLE attempts ADD COLUMN progress_start REAL NOT NULL DEFAULT 0;
ALTER TABLE jobs ADD COLUMN removed_by TEXT;
"#,
    // 5: Slurm's losses. A Slurm attempt records the checkpoint it was submitted to resume
    // from (`RunDir::checkpoint_stamp`) and, when Slurm loses its task, whether a new
    // checkpoint came in the meantime; a job counts its losses in a row without one
    // (`retry` starts it again), and ends failed at `max_losses` instead of being
    // re-queued forever.
    r#"
ALTER TABLE attempts ADD COLUMN resumes_from TEXT;
ALTER TABLE attempts ADD COLUMN progressed INTEGER;
ALTER TABLE jobs ADD COLUMN lost_streak INTEGER NOT NULL DEFAULT 0;
"#,
];

/// SQL condition on `jobs`: the job belongs to at least one study. Jobs outside every
/// study are not run, counted as pending, or costed.
pub(super) const IN_A_STUDY: &str =
    "EXISTS (SELECT 1 FROM study_jobs sj WHERE sj.job_id = jobs.id)";

/// Seconds since the Unix epoch.
pub fn now() -> f64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_secs_f64())
        .unwrap_or(0.0)
}

/// An open job database.
pub struct Db {
    pub(super) conn: Connection,
    pub(super) path: PathBuf,
}

pub(super) fn configure(conn: &Connection) -> Result<()> {
    conn.busy_timeout(Duration::from_secs(30))?;
    conn.pragma_update(None, "foreign_keys", "ON")?;
    Ok(())
}

pub(super) fn event(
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
            // An older database is migrated first (a short transaction that only adds),
            // so that reading it needs no writing command before; one that cannot be
            // written stays as it is.
            drop(conn);
            if Db::open(path).is_err() {
                return Err(DbError::Other(format!(
                    "the database has schema version {version}; run any writing command (submit, run) to migrate it"
                )));
            }
            return Db::open_read_only(path);
        }
        Ok(Db {
            conn,
            path: path.to_path_buf(),
        })
    }

    /// The database file.
    pub fn path(&self) -> &Path {
        &self.path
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

    pub(super) fn immediate(&mut self) -> Result<rusqlite::Transaction<'_>> {
        Ok(self
            .conn
            .transaction_with_behavior(TransactionBehavior::Immediate)?)
    }
}
