//! A job's run directory: the only place a running job writes. The files and their roles:
//!
//! | file | written by | when |
//! |---|---|---|
//! | `spec.json` | supervisor | before each attempt: the resolved job and its options |
//! | `log.txt` | child | appended through the run |
//! | `checkpoint.bin` | child | every `checkpoint_seconds` of wall time and on SIGINT/SIGTERM |
//! | `progress.json` | child | about once a second: fraction done |
//! | `fields/stepN.bin` | child | every `snapshot_interval` steps: a field slice |
//! | `series.csv` | child | at the end |
//! | `result.json` | child | last: its presence means the job is done |
//! | `exit-code` | Slurm task's batch script | when `run-one` exits: its exit code (Slurm keeps none without accounting) |
//!
//! Every file but the log is written to a temporary file, fsynced and renamed, and the
//! directory fsynced, so a reader sees the old file or the new one, never a torn one.
//! A retry from scratch (a diverged job at a smaller step) clears all but the spec and
//! the log first (`RunDir::clear_for_fresh_start`).

use crate::model::jobspec::JobSpec;
use crate::scene::JobResult;
use serde::{Deserialize, Serialize};
use std::path::PathBuf;

/// What `run-one` reads.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct RunSpec {
    /// The job key.
    pub key: String,
    /// The job, resolved.
    pub job: JobSpec,
    /// Wall seconds between checkpoints.
    pub checkpoint_seconds: f64,
    /// The attempt number.
    pub attempt: i64,
}

/// The paths of a run directory.
pub struct RunDir(pub PathBuf);

impl RunDir {
    /// `spec.json`.
    pub fn spec(&self) -> PathBuf {
        self.0.join("spec.json")
    }
    /// `checkpoint.bin`.
    pub fn checkpoint(&self) -> PathBuf {
        self.0.join("checkpoint.bin")
    }
    /// Which checkpoint the directory holds, as the supervisor sees it: its inode, length
    /// and modification time (every checkpoint is a new file renamed into place, so a new
    /// one differs), or `none`. Two readings differ exactly when a checkpoint was written
    /// between them: an attempt that made no checkpoint made no progress.
    pub fn checkpoint_stamp(&self) -> String {
        use std::os::unix::fs::MetadataExt;
        match std::fs::metadata(self.checkpoint()) {
            Ok(m) => format!(
                "{}:{}:{}.{:09}",
                m.ino(),
                m.len(),
                m.mtime(),
                m.mtime_nsec()
            ),
            Err(_) => "none".into(),
        }
    }
    /// `result.json`.
    pub fn result(&self) -> PathBuf {
        self.0.join("result.json")
    }
    /// `progress.json`.
    pub fn progress(&self) -> PathBuf {
        self.0.join("progress.json")
    }
    /// `series.csv`.
    pub fn series(&self) -> PathBuf {
        self.0.join("series.csv")
    }
    /// `log.txt`.
    pub fn log(&self) -> PathBuf {
        self.0.join("log.txt")
    }
    /// `exit-code`: `run-one`'s exit code, written by a Slurm task's batch script.
    pub fn exit_code(&self) -> PathBuf {
        self.0.join("exit-code")
    }
    /// The exit code a Slurm task recorded, if any.
    pub fn read_exit_code(&self) -> Option<i32> {
        std::fs::read_to_string(self.exit_code())
            .ok()
            .and_then(|t| t.trim().parse().ok())
    }
    /// `cpu_carry.json`: CPU seconds that earlier attempts spent reaching the checkpoint,
    /// written after each checkpoint so an interrupted job's cost is not lost with it.
    pub fn cpu_carry(&self) -> PathBuf {
        self.0.join("cpu_carry.json")
    }
    /// The carried CPU seconds (None when there is no carry file or it is unreadable).
    pub fn read_cpu_carry(&self) -> Option<f64> {
        std::fs::read_to_string(self.cpu_carry())
            .ok()
            .and_then(|t| t.trim().parse::<f64>().ok())
            .filter(|c| c.is_finite() && *c >= 0.0)
    }

    /// Reads `result.json` if the job finished.
    pub fn read_result(&self) -> Option<Result<JobResult, String>> {
        let text = std::fs::read(self.result()).ok()?;
        Some(serde_json::from_slice(&text).map_err(|e| format!("result.json: {e}")))
    }

    /// The fraction done reported by the child (0 if none yet).
    pub fn read_progress(&self) -> f64 {
        self.progress_field("fraction")
    }

    /// The fraction the current attempt started from (its checkpoint's; 0 if it started
    /// from scratch or has not reported yet).
    pub fn read_progress_start(&self) -> f64 {
        self.progress_field("start")
    }

    fn progress_field(&self, name: &str) -> f64 {
        std::fs::read(self.progress())
            .ok()
            .and_then(|b| serde_json::from_slice::<serde_json::Value>(&b).ok())
            .and_then(|v| v.get(name).and_then(|f| f.as_f64()))
            .unwrap_or(0.0)
    }

    /// Removes everything an attempt leaves for the next one to resume from or read:
    /// result, checkpoint, carried CPU, progress, series and field snapshots. A retry with
    /// other numerics (a smaller step) numbers its steps differently, so a snapshot left
    /// behind would sit among the new ones under a step it does not belong to. The spec
    /// and the log stay: the log is the job's history across attempts.
    pub fn clear_for_fresh_start(&self) {
        for f in [
            self.result(),
            self.checkpoint(),
            self.cpu_carry(),
            self.progress(),
            self.series(),
            self.exit_code(),
        ] {
            let _ = std::fs::remove_file(f);
        }
        let _ = std::fs::remove_dir_all(crate::exec::fields::dir_of(&self.0));
    }

    /// The last `n` lines of the log.
    pub fn log_tail(&self, n: usize) -> String {
        let text = std::fs::read_to_string(self.log()).unwrap_or_default();
        let lines: Vec<&str> = text.lines().collect();
        lines[lines.len().saturating_sub(n)..].join("\n")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_fresh_start_clears_what_an_attempt_leaves_and_keeps_spec_and_log() {
        let dir = std::env::temp_dir().join(format!("jb-rundir-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let rd = RunDir(dir.clone());
        for f in [
            rd.spec(),
            rd.log(),
            rd.result(),
            rd.checkpoint(),
            rd.cpu_carry(),
            rd.progress(),
            rd.series(),
            crate::exec::fields::dir_of(&dir).join("step0000000119.bin"),
        ] {
            solver::checkpoint::write_atomically(&f, b"x").unwrap();
        }
        rd.clear_for_fresh_start();
        assert!(rd.spec().exists() && rd.log().exists());
        for gone in [
            rd.result(),
            rd.checkpoint(),
            rd.cpu_carry(),
            rd.progress(),
            rd.series(),
            crate::exec::fields::dir_of(&dir),
        ] {
            assert!(!gone.exists(), "{} left behind", gone.display());
        }
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
