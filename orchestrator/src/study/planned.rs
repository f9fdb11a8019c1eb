//! A study as data: its options, and the jobs it expands into.

use crate::model::jobspec::JobSpec;
use crate::model::slurm::SlurmOptions;
use crate::scene::Scene;
use serde_json::Value;
use std::collections::BTreeMap;
use std::path::PathBuf;

/// Options of a study that are not job parameters.
#[derive(Clone, Debug, PartialEq)]
pub struct StudyOptions {
    /// Retries at half the time step for a diverged job.
    pub retry_diverged: u32,
    /// Retries for a failed job.
    pub retry_failed: u32,
    /// Wall seconds between checkpoints.
    pub checkpoint_seconds: f64,
    /// Priority of the study's jobs.
    pub priority: i64,
}

/// A parsed, checked and expanded study.
#[derive(Clone, Debug)]
pub struct Study {
    /// The file it came from.
    pub path: PathBuf,
    /// Its text (stored with the study).
    pub text: String,
    /// Its name.
    pub name: String,
    /// One-line description.
    pub description: String,
    /// The scene.
    pub scene: Scene,
    /// Options.
    pub options: StudyOptions,
    /// The `[slurm]` table, if the file has one.
    pub slurm: Option<SlurmOptions>,
    /// The sub-studies' names, in file order.
    pub subs: Vec<String>,
    /// The profiles the file defines (`[profile.NAME]`).
    pub profiles: Vec<String>,
    /// The jobs, upstream jobs before the jobs that depend on them.
    pub jobs: Vec<PlannedJob>,
}

/// One job of a study.
#[derive(Clone, Debug)]
pub struct PlannedJob {
    /// The sub-study it belongs to.
    pub sub: String,
    /// The values its sweep gave it (for tables and chart axes); dependent values appear as
    /// `"<result_of>.<metric>"` strings.
    pub labels: BTreeMap<String, Value>,
    /// What runs.
    pub spec: JobSpec,
    /// Its key (`spec.key()`, computed once its dependencies are known).
    pub key: String,
    /// Index (into `jobs`) of each upstream job, per dependency in `spec.deps`.
    pub upstream: Vec<usize>,
    /// Estimated wall seconds on one core.
    pub cost_seconds: f64,
}
