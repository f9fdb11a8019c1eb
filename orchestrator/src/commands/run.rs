//! `jellybatch run`: the supervisor runs queued jobs until none are left, and says how
//! they ended.

use super::exit::{bad_input, say};
use super::flags::RunArgs;
use crate::exec::supervisor;
use std::path::Path;
use std::process::ExitCode;

/// `run`'s exit code when a job it ran ended failed or diverged (docs/reference.md, "Exit codes").
const EXIT_JOBS_FAILED: u8 = 3;
/// `run`'s exit code when a signal stopped it.
const EXIT_INTERRUPTED_RUN: u8 = 130;

/// Runs the queue of the database at `db_path`; exits 0, 3 if a job it ran did not
/// succeed, 130 if a signal stopped it (2 for bad input, 1 for other errors).
pub fn run(db_path: &Path, a: RunArgs) -> ExitCode {
    let positive = a.heartbeat.is_finite() && a.heartbeat > 0.0;
    if a.jobs == 0 || a.cores == 0 || !positive || !(a.grace.is_finite() && a.grace >= 0.0) {
        return bad_input(
            "--jobs and --cores must be at least 1, --heartbeat positive, --grace non-negative",
        );
    }
    let executor = match a.executor.as_str() {
        "local" => supervisor::Executor::Local,
        "slurm" => match a.slurm.options() {
            Ok(o) => supervisor::Executor::Slurm(o),
            Err(e) => return bad_input(&e),
        },
        other => {
            return bad_input(&format!(
                "--executor: `{other}` is not an executor; use local or slurm"
            ))
        }
    };
    if executor == supervisor::Executor::Local && a.slurm.any() {
        return bad_input("--partition, --account, --qos, --time, --cpus-per-task, --mem, --signal-seconds, --max-losses and --sbatch-arg need --executor slurm");
    }
    if let supervisor::Executor::Slurm(o) = &executor {
        // Where sinfo cannot tell (a partition that does not exist: the preflight says so in
        // Slurm's words), jobs stay checked against this machine.
        if let Ok(b) = crate::exec::slurm::memory_bound(o.partition.as_deref()) {
            crate::scene::run_jobs_on(b);
        }
    }
    if !db_path.exists() {
        // An empty database made here would only hide a wrong --db or directory.
        return bad_input(&format!(
            "run: no job database at {} (submit a study first: jellybatch submit FILE, or pass --db)",
            db_path.display()
        ));
    }
    let exe = match std::env::current_exe() {
        Ok(e) => e,
        Err(e) => return bad_input(&format!("cannot find my own executable: {e}")),
    };
    let opts = supervisor::RunOptions {
        db: db_path.to_path_buf(),
        jobs: a.jobs,
        heartbeat: std::time::Duration::from_secs_f64(a.heartbeat),
        grace: std::time::Duration::from_secs_f64(a.grace),
        max_attempts: a.max_attempts,
        exe,
        cores: a.cores,
        executor,
    };
    match supervisor::run(opts) {
        Ok(summary) => {
            let parts: Vec<String> = summary
                .outcomes
                .iter()
                .map(|(k, n)| format!("{n} {k}"))
                .collect();
            let jobs: usize = summary.jobs.iter().map(|(_, n)| n).sum();
            let job_parts: Vec<String> = summary
                .jobs
                .iter()
                .map(|(k, n)| format!("{n} {k}"))
                .collect();
            say(&format!(
                "jellybatch run: {jobs} jobs{}; {} attempts{}{}",
                if job_parts.is_empty() {
                    String::new()
                } else {
                    format!(": {}", job_parts.join(", "))
                },
                summary.started,
                if parts.is_empty() {
                    String::new()
                } else {
                    format!(": {}", parts.join(", "))
                },
                if summary.left_in_slurm > 0 {
                    format!(
                        " (stopped; {} tasks run on in Slurm: `jellybatch run --executor slurm` follows them)",
                        summary.left_in_slurm
                    )
                } else if summary.interrupted {
                    " (interrupted; `jellybatch run` resumes)".to_string()
                } else {
                    String::new()
                }
            ));
            if summary.unsuccessful > 0 {
                say(&format!(
                    "jellybatch run: {} of the jobs it ran did not succeed (failed or diverged; `jellybatch status` says why)",
                    summary.unsuccessful
                ));
            }
            if summary.interrupted {
                ExitCode::from(EXIT_INTERRUPTED_RUN)
            } else if summary.unsuccessful > 0 {
                ExitCode::from(EXIT_JOBS_FAILED)
            } else {
                ExitCode::SUCCESS
            }
        }
        Err(supervisor::RunError::Refused(e)) => bad_input(&format!("run: {e}")),
        Err(e) => {
            say(&format!("jellybatch run: {e}"));
            ExitCode::FAILURE
        }
    }
}
