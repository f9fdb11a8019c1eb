//! `jellybatch cancel` and `jellybatch retry`: jobs taken out of the queue and put back.

use super::exit::with_writer;
use crate::exec::rundir;
use std::path::Path;
use std::process::ExitCode;

/// Cancels the queued and blocked jobs of `study`, or those with the key prefixes `keys`,
/// and their attempts in Slurm.
pub fn cancel(db: &Path, study: Option<&str>, keys: &[String]) -> ExitCode {
    with_writer(db, |d| {
        let n = d.cancel(study, keys).map_err(|e| e.to_string())?;
        // Jobs whose attempt Slurm holds end too: their tasks are cancelled (they
        // checkpoint on Slurm's SIGTERM) and the jobs stay cancelled.
        let tasks = d
            .cancel_slurm_running(study, keys)
            .map_err(|e| e.to_string())?;
        if !tasks.is_empty() {
            crate::exec::slurm::cli::scancel(&tasks)?;
            println!("cancelled Slurm tasks {}", tasks.join(", "));
        }
        println!("cancelled {} jobs", n + tasks.len());
        Ok(())
    })
}

/// Re-queues the jobs of `study`, or those with the key prefixes `keys`, that ended
/// without success.
pub fn retry(db: &Path, study: Option<&str>, keys: &[String]) -> ExitCode {
    with_writer(db, |d| {
        let (n, ended) = d.retry(study, keys).map_err(|e| e.to_string())?;
        // Their results are in the database; the retry starts them afresh.
        for key in &ended {
            rundir::RunDir(d.run_dir(key)).clear_for_fresh_start();
        }
        println!("re-queued {n} jobs");
        Ok(())
    })
}
