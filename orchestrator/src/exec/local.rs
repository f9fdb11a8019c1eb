//! The local executor: each attempt is a child process `jellybatch run-one DIR` in its own
//! process group, which the kernel asks to checkpoint and stop (SIGTERM) if the supervisor
//! dies.

use super::rundir::{RunDir, RunSpec};
use super::runone::EXIT_INTERRUPTED;
use crate::db::{Claim, Finish, Usage};
use solver::checkpoint::write_atomically;
use std::path::Path;
use std::time::Instant;
use tokio::task::JoinSet;

/// The children's exits, by attempt id.
pub type Exits = JoinSet<(i64, std::io::Result<std::process::ExitStatus>)>;

/// Writes the attempt's `spec.json` into its run directory (created if needed), and clears
/// what a previous attempt's task left that this one would be read by.
pub fn prepare(claim: &Claim) -> Result<RunDir, String> {
    let rd = RunDir(claim.run_dir.clone());
    std::fs::create_dir_all(&rd.0).map_err(|e| format!("{}: {e}", rd.0.display()))?;
    let spec = RunSpec {
        key: claim.key.clone(),
        job: claim.spec.clone(),
        checkpoint_seconds: claim.checkpoint_seconds,
        attempt: claim.attempt_no,
    };
    let text = serde_json::to_vec_pretty(&spec).map_err(|e| e.to_string())?;
    write_atomically(&rd.spec(), &text).map_err(|e| e.to_string())?;
    match std::fs::remove_file(rd.exit_code()) {
        Err(e) if e.kind() != std::io::ErrorKind::NotFound => {
            return Err(format!("{}: {e}", rd.exit_code().display()))
        }
        _ => {}
    }
    Ok(rd)
}

/// Starts the attempt of `claim` as a child on `threads` threads; its exit arrives in
/// `exits`.
pub fn spawn(exe: &Path, claim: &Claim, threads: usize, exits: &mut Exits) -> Result<u32, String> {
    let rd = prepare(claim)?;
    let log = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(rd.log())
        .map_err(|e| e.to_string())?;
    let log2 = log.try_clone().map_err(|e| e.to_string())?;
    let mut cmd = tokio::process::Command::new(exe);
    cmd.arg("run-one")
        .arg(&rd.0)
        .arg("--threads")
        .arg(threads.to_string())
        .stdin(std::process::Stdio::null())
        .stdout(log)
        .stderr(log2)
        .env("JELLYBATCH_JOB_KEY", &claim.key)
        .env("JELLYBATCH_ATTEMPT", claim.attempt_no.to_string())
        .process_group(0)
        .kill_on_drop(false);
    // SAFETY: prctl is async-signal-safe; it asks the kernel to SIGTERM the child when we
    // die, so a `kill -9` of the supervisor still lets children checkpoint and stop.
    unsafe {
        cmd.pre_exec(|| {
            libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGTERM);
            Ok(())
        });
    }
    let mut child = cmd
        .spawn()
        .map_err(|e| format!("spawn {}: {e}", exe.display()))?;
    let pid = child.id().ok_or("child exited at once")?;
    let attempt = claim.attempt_id;
    exits.spawn(async move { (attempt, child.wait().await) });
    Ok(pid)
}

/// How a child's exit ends its attempt: its result, a checkpointed stop (exit 75, or a
/// signal while the supervisor was stopping them), or a failure with the log's last lines.
pub fn conclude(
    run_dir: &Path,
    started: Instant,
    status: std::io::Result<std::process::ExitStatus>,
    stopping: bool,
) -> (Finish, Usage) {
    use std::os::unix::process::ExitStatusExt;
    let rd = RunDir(run_dir.to_path_buf());
    let mut usage = Usage {
        wall_seconds: Some(started.elapsed().as_secs_f64()),
        ..Usage::default()
    };
    let status = match status {
        Ok(s) => s,
        Err(e) => return (Finish::Failed(format!("wait: {e}")), usage),
    };
    usage.exit_code = status.code().map(i64::from);
    let finish = match (status.code(), status.signal()) {
        (Some(0), _) => result_of(&rd, &mut usage),
        (Some(c), _) if c == EXIT_INTERRUPTED as i32 => Finish::Interrupted,
        (_, Some(_)) if stopping => Finish::Interrupted,
        (Some(c), _) => Finish::Failed(format!("exit code {c}: {}", rd.log_tail(5))),
        (None, Some(s)) => Finish::Failed(format!("killed by signal {s}")),
        (None, None) => Finish::Failed("ended without a status".into()),
    };
    (finish, usage)
}

/// The result an attempt that exited 0 left in its run directory, with the CPU and memory
/// it reports.
pub fn result_of(rd: &RunDir, usage: &mut Usage) -> Finish {
    match rd.read_result() {
        Some(Ok(res)) => {
            for (k, v) in &res.cost {
                match k.as_str() {
                    "cpu_seconds" => usage.cpu_seconds = Some(*v),
                    "peak_rss_kb" => usage.peak_rss_kb = Some(*v as i64),
                    _ => {}
                }
            }
            Finish::Result(Box::new(res))
        }
        Some(Err(e)) => Finish::Failed(e),
        None => Finish::Failed("exited 0 without result.json".into()),
    }
}

/// Sends `sig` to the process groups of `pids`.
pub fn signal_all(pids: impl IntoIterator<Item = u32>, sig: i32) {
    for pid in pids {
        crate::platform::proc::signal_group(pid as i64, sig);
    }
}
