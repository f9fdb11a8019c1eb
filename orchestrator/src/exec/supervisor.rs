//! `jellybatch run`: claims jobs from the database and runs each attempt as a child
//! process `jellybatch run-one DIR`, at most `jobs` at once, longest expected first.
//!
//! The first SIGINT/SIGTERM stops claiming and asks every child to checkpoint and stop
//! (their attempts end `interrupted`, their jobs go back to the queue); a second one kills
//! them at once. Attempts left open by a supervisor that died (`kill -9`, a reboot) are
//! found at the next start: a finished result in the run dir is accepted, anything else is
//! re-queued and resumes from its checkpoint.

use crate::db::{Claim, Db, Finish, Usage};
use crate::exec::progress::Display;
use crate::exec::rundir::{RunDir, RunSpec};
use crate::exec::runone::EXIT_INTERRUPTED;
use solver::checkpoint::write_atomically;
use std::collections::HashMap;
use std::path::PathBuf;
use std::time::{Duration, Instant};
use tokio::signal::unix::{signal, SignalKind};
use tokio::task::JoinSet;

/// Options of `jellybatch run`.
#[derive(Clone, Debug)]
pub struct RunOptions {
    /// The database.
    pub db: PathBuf,
    /// Jobs at once.
    pub jobs: usize,
    /// Heartbeat and progress interval.
    pub heartbeat: Duration,
    /// How long children get to checkpoint after SIGTERM.
    pub grace: Duration,
    /// Stop after starting this many attempts.
    pub max_attempts: Option<usize>,
    /// The executable to run children with.
    pub exe: PathBuf,
    /// Cores the jobs may use in all (threads of the last jobs).
    pub cores: usize,
}

/// What a run did.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct RunSummary {
    /// Attempts started.
    pub started: usize,
    /// Attempts by outcome.
    pub outcomes: Vec<(String, usize)>,
    /// Whether a signal stopped it.
    pub interrupted: bool,
}

struct Running {
    claim: Claim,
    pid: u32,
    started: Instant,
    threads: usize,
}

/// Threads for a job about to start: one while others wait behind it; with nothing left
/// queued or blocked, every core the running jobs leave idle (so a study's tail, or a lone
/// job, uses the machine).
/// `busy` is the threads the running jobs hold.
fn threads_for(cores: usize, busy: usize, waiting: i64) -> usize {
    if waiting > 0 {
        return 1;
    }
    cores.saturating_sub(busy).max(1)
}

/// Runs until nothing is left to claim, or a signal.
pub fn run(opts: RunOptions) -> Result<RunSummary, String> {
    // One thread: children get PR_SET_PDEATHSIG, which fires when the *thread* that spawned
    // them ends, so every spawn must come from the thread that lives as long as we do.
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .map_err(|e| e.to_string())?;
    rt.block_on(supervise(opts))
}

async fn supervise(opts: RunOptions) -> Result<RunSummary, String> {
    let mut db = Db::open(&opts.db).map_err(|e| e.to_string())?;
    let worker = db.register_worker().map_err(|e| e.to_string())?;
    let mut display = Display::new();
    recover(&mut db, &mut display, opts.grace).await?;
    let mut sigint = signal(SignalKind::interrupt()).map_err(|e| e.to_string())?;
    let mut sigterm = signal(SignalKind::terminate()).map_err(|e| e.to_string())?;
    let mut ticker = tokio::time::interval(opts.heartbeat);
    let mut running: HashMap<i64, Running> = HashMap::new();
    let mut set: JoinSet<(i64, std::io::Result<std::process::ExitStatus>)> = JoinSet::new();
    let mut summary = RunSummary::default();
    let mut outcomes: HashMap<String, usize> = HashMap::new();
    let mut stopping = false;
    let mut stop_at: Option<Instant> = None;
    let mut idle_since: Option<Instant> = None;
    loop {
        while !stopping
            && running.len() < opts.jobs
            && opts.max_attempts.is_none_or(|m| summary.started < m)
        {
            let Some(claim) = db.claim(worker).map_err(|e| e.to_string())? else {
                break;
            };
            let (waiting, _) = db.pending().map_err(|e| e.to_string())?;
            let busy = running.values().map(|r| r.threads).sum();
            let threads = threads_for(opts.cores, busy, waiting);
            match spawn(&opts, &claim, threads, &mut set) {
                Ok(pid) => {
                    db.attempt_started(claim.attempt_id, pid)
                        .map_err(|e| e.to_string())?;
                    display.started(&claim, threads);
                    summary.started += 1;
                    running.insert(
                        claim.attempt_id,
                        Running {
                            claim,
                            pid,
                            started: Instant::now(),
                            threads,
                        },
                    );
                }
                Err(e) => {
                    db.finish(
                        claim.attempt_id,
                        &Finish::Failed(e.clone()),
                        Usage::default(),
                    )
                    .map_err(|e| e.to_string())?;
                    display.line(&format!("cannot start job {}: {e}", &claim.key[..12]));
                }
            }
        }
        if running.is_empty() {
            let (waiting, elsewhere) = db.pending().map_err(|e| e.to_string())?;
            let limit_reached = opts.max_attempts.is_some_and(|m| summary.started >= m);
            // Blocked jobs may wait on jobs another supervisor runs; wait for those a while.
            if stopping || limit_reached || waiting == 0 || elsewhere == 0 {
                break;
            }
            let since = *idle_since.get_or_insert_with(Instant::now);
            if since.elapsed() > Duration::from_secs(3600) {
                break;
            }
        } else {
            idle_since = None;
        }
        tokio::select! {
            Some(joined) = set.join_next(), if !set.is_empty() => {
                let (attempt, status) = joined.map_err(|e| e.to_string())?;
                let Some(r) = running.remove(&attempt) else { continue };
                let (finish, usage) = conclude(&r, status, stopping);
                let state = db.finish(attempt, &finish, usage).map_err(|e| e.to_string())?;
                let rd = RunDir(r.claim.run_dir.clone());
                // The part of the job this attempt ran (read before a retry clears it).
                let ran = rd.read_progress() - rd.read_progress_start();
                if state == "queued" && matches!(&finish, Finish::Result(x) if x.outcome == "diverged") {
                    // A retry at a smaller dt starts from scratch.
                    rd.clear_for_fresh_start();
                }
                let label = outcome_label(&finish);
                *outcomes.entry(label.clone()).or_default() += 1;
                display.finished(&r.claim, &label, &finish, r.started.elapsed(), ran);
            }
            _ = sigint.recv() => {
                summary.interrupted = true;
                stop_at = on_stop_signal(&running, stop_at, &mut display, "interrupt");
            }
            _ = sigterm.recv() => {
                summary.interrupted = true;
                stop_at = on_stop_signal(&running, stop_at, &mut display, "terminate");
            }
            _ = ticker.tick() => {
                let beats: Vec<(i64, f64)> = running
                    .values()
                    .map(|r| (r.claim.attempt_id, RunDir(r.claim.run_dir.clone()).read_progress()))
                    .collect();
                db.heartbeat(worker, &beats).map_err(|e| e.to_string())?;
                let shown: Vec<(&Claim, f64)> = running
                    .values()
                    .zip(&beats)
                    .map(|(r, b)| (&r.claim, b.1))
                    .collect();
                let (left, seconds) = db.remaining_work().map_err(|e| e.to_string())?;
                display.tick(&shown, left, seconds / opts.jobs as f64);
                if stop_at.is_some_and(|t| t.elapsed() > opts.grace) {
                    kill_all(&running, libc::SIGKILL);
                }
            }
        }
        stopping = stop_at.is_some();
    }
    db.stop_worker(worker).map_err(|e| e.to_string())?;
    display.done();
    let mut o: Vec<(String, usize)> = outcomes.into_iter().collect();
    o.sort();
    summary.outcomes = o;
    Ok(summary)
}

/// First signal: ask children to checkpoint and stop; a second: kill them.
fn on_stop_signal(
    running: &HashMap<i64, Running>,
    stop_at: Option<Instant>,
    display: &mut Display,
    what: &str,
) -> Option<Instant> {
    match stop_at {
        Some(t) => {
            display.line(&format!("{what} again: killing running jobs"));
            kill_all(running, libc::SIGKILL);
            Some(t)
        }
        None => {
            display.line(&format!(
                "{what}: asking running jobs to checkpoint and stop (again to kill them)"
            ));
            kill_all(running, libc::SIGTERM);
            Some(Instant::now())
        }
    }
}

fn outcome_label(f: &Finish) -> String {
    match f {
        Finish::Result(r) => r.outcome.clone(),
        Finish::Interrupted => "interrupted".into(),
        Finish::Lost => "lost".into(),
        Finish::Failed(_) => "failed".into(),
    }
}

fn kill_all(running: &HashMap<i64, Running>, sig: i32) {
    for r in running.values() {
        crate::platform::proc::signal_group(r.pid as i64, sig);
    }
}

fn spawn(
    opts: &RunOptions,
    claim: &Claim,
    threads: usize,
    set: &mut JoinSet<(i64, std::io::Result<std::process::ExitStatus>)>,
) -> Result<u32, String> {
    let rd = RunDir(claim.run_dir.clone());
    std::fs::create_dir_all(&rd.0).map_err(|e| format!("{}: {e}", rd.0.display()))?;
    let spec = RunSpec {
        key: claim.key.clone(),
        job: claim.spec.clone(),
        checkpoint_seconds: claim.checkpoint_seconds,
        attempt: claim.attempt_no,
    };
    let text = serde_json::to_vec_pretty(&spec).map_err(|e| e.to_string())?;
    write_atomically(&rd.spec(), &text).map_err(|e| format!("{}: {e}", rd.spec().display()))?;
    let log = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(rd.log())
        .map_err(|e| e.to_string())?;
    let log2 = log.try_clone().map_err(|e| e.to_string())?;
    let mut cmd = tokio::process::Command::new(&opts.exe);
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
        .map_err(|e| format!("spawn {}: {e}", opts.exe.display()))?;
    let pid = child.id().ok_or("child exited at once")?;
    let attempt = claim.attempt_id;
    set.spawn(async move { (attempt, child.wait().await) });
    Ok(pid)
}

fn conclude(
    r: &Running,
    status: std::io::Result<std::process::ExitStatus>,
    stopping: bool,
) -> (Finish, Usage) {
    use std::os::unix::process::ExitStatusExt;
    let rd = RunDir(r.claim.run_dir.clone());
    let mut usage = Usage {
        wall_seconds: Some(r.started.elapsed().as_secs_f64()),
        ..Usage::default()
    };
    let status = match status {
        Ok(s) => s,
        Err(e) => return (Finish::Failed(format!("wait: {e}")), usage),
    };
    usage.exit_code = status.code().map(i64::from);
    let finish = match (status.code(), status.signal()) {
        (Some(0), _) => match rd.read_result() {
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
        },
        (Some(c), _) if c == EXIT_INTERRUPTED as i32 => Finish::Interrupted,
        (_, Some(_)) if stopping => Finish::Interrupted,
        (Some(c), _) => Finish::Failed(format!("exit code {c}: {}", rd.log_tail(5))),
        (None, Some(s)) => Finish::Failed(format!("killed by signal {s}")),
        (None, None) => Finish::Failed("ended without a status".into()),
    };
    (finish, usage)
}

/// Closes attempts whose supervisor died: waits for any child it left (the kernel sent it
/// SIGTERM, so it is checkpointing), then accepts its result or re-queues its job.
async fn recover(db: &mut Db, display: &mut Display, grace: Duration) -> Result<(), String> {
    let stale = db.stale_attempts().map_err(|e| e.to_string())?;
    for a in stale {
        if let Some(pid) = a.pid {
            let t0 = Instant::now();
            let mut signalled = false;
            while crate::platform::proc::pid_exists(pid)
                && crate::platform::proc::start_time(pid).is_some()
            {
                if !signalled {
                    crate::platform::proc::signal_group(pid, libc::SIGTERM);
                    signalled = true;
                }
                if t0.elapsed() > grace {
                    crate::platform::proc::signal_group(pid, libc::SIGKILL);
                }
                tokio::time::sleep(Duration::from_millis(50)).await;
                if t0.elapsed() > grace + Duration::from_secs(5) {
                    break;
                }
            }
        }
        let rd = RunDir(a.run_dir.clone());
        let finish = match rd.read_result() {
            Some(Ok(r)) => Finish::Result(Box::new(r)),
            _ => Finish::Lost,
        };
        let state = db
            .finish(a.attempt_id, &finish, Usage::default())
            .map_err(|e| e.to_string())?;
        display.line(&format!(
            "recovered attempt {} of a stopped supervisor: {} (job now {state})",
            a.attempt_id,
            outcome_label(&finish)
        ));
    }
    let n = db.requeue_orphans().map_err(|e| e.to_string())?;
    if n > 0 {
        display.line(&format!(
            "re-queued {n} jobs left running without an attempt"
        ));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::threads_for;

    #[test]
    fn the_last_job_gets_the_idle_cores() {
        // Jobs waiting behind: one thread each.
        assert_eq!(threads_for(2, 0, 3), 1);
        // The lone job of an empty queue: the machine.
        assert_eq!(threads_for(2, 0, 0), 2);
        // The last of a study while another runs: what that one leaves.
        assert_eq!(threads_for(2, 1, 0), 1);
        assert_eq!(threads_for(8, 3, 0), 5);
        // Never none.
        assert_eq!(threads_for(2, 4, 0), 1);
    }
}
