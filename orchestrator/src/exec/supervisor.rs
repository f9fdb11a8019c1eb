//! `jellybatch run`: the dispatcher. It claims jobs from the database, longest expected
//! first, hands each attempt to an executor — [`local`] child
//! processes `jellybatch run-one DIR`, at most `jobs` at once, or [`slurm`] job arrays of
//! the same command — and records how each attempt ended. It is the only writer of the
//! database; attempts write only to their run directories.
//!
//! Local: the first SIGINT/SIGTERM stops claiming and asks every child to checkpoint and
//! stop (their attempts end `interrupted`, their jobs go back to the queue); a second one
//! kills them at once. Slurm: a signal stops the supervisor and leaves the tasks running;
//! the next `run --executor slurm` follows them. Attempts left open by a supervisor that
//! died (`kill -9`, a reboot) are found at the next start: a task Slurm still holds is
//! adopted, a finished result in the run dir is accepted, anything else is re-queued and
//! resumes from its checkpoint.

use crate::db::{Claim, Db, Finish, Usage};
use crate::exec::local::{self, Exits};
use crate::exec::progress::Display;
use crate::exec::rundir::RunDir;
use crate::exec::slurm::{self, SlurmExecutor};
use crate::model::slurm::SlurmOptions;
use std::collections::HashMap;
use std::path::PathBuf;
use std::time::{Duration, Instant};
use tokio::signal::unix::{signal, SignalKind};

/// Where attempts run.
#[derive(Clone, Debug, PartialEq)]
pub enum Executor {
    /// Child processes on this machine.
    Local,
    /// Slurm job arrays, with the options of `run`'s flags (over each study's `[slurm]`).
    Slurm(SlurmOptions),
}

/// Options of `jellybatch run`.
#[derive(Clone, Debug)]
pub struct RunOptions {
    /// The database.
    pub db: PathBuf,
    /// Jobs at once (Slurm: tasks submitted and not finished, and each array's throttle).
    pub jobs: usize,
    /// Heartbeat and progress interval (Slurm: also how often `squeue` is asked).
    pub heartbeat: Duration,
    /// How long children get to checkpoint after SIGTERM.
    pub grace: Duration,
    /// Stop after starting this many attempts.
    pub max_attempts: Option<usize>,
    /// The executable to run children with.
    pub exe: PathBuf,
    /// Cores the jobs may use in all (threads of the last jobs).
    pub cores: usize,
    /// Where attempts run.
    pub executor: Executor,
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
    /// Slurm tasks left running when it stopped (the next `run` follows them).
    pub left_in_slurm: usize,
    /// Jobs it ran that ended without success (failed or diverged, retries spent).
    pub unsuccessful: usize,
    /// The jobs it had to do (queued, blocked or running in a study when it started, and
    /// any it claimed), by their state when it stopped: `dep_failed` and `blocked` count.
    pub jobs: Vec<(String, usize)>,
}

struct Running {
    claim: Claim,
    pid: u32,
    started: Instant,
    threads: usize,
}

/// Threads for a job about to start: its share of the cores (`cores / jobs`) while others
/// wait behind it — one each with a job per core, all of them with `--jobs 1`; with nothing
/// left queued or blocked, every core the running jobs leave idle (so a study's tail, or a
/// lone job, uses the machine). `busy` is the threads the running jobs hold.
fn threads_for(cores: usize, jobs: usize, busy: usize, waiting: i64) -> usize {
    let idle = cores.saturating_sub(busy).max(1);
    if waiting > 0 {
        (cores / jobs.max(1)).clamp(1, idle)
    } else {
        idle
    }
}

/// Why `run` stopped with an error.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    /// It refused to start (Slurm would not take the tasks): nothing was claimed and the
    /// database is as it was.
    #[error("{0}")]
    Refused(String),
    /// It failed while running.
    #[error("{0}")]
    Failed(String),
}

/// Runs until nothing is left to claim, or a signal.
pub fn run(opts: RunOptions) -> Result<RunSummary, RunError> {
    // One thread: children get PR_SET_PDEATHSIG, which fires when the *thread* that spawned
    // them ends, so every spawn must come from the thread that lives as long as we do.
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .map_err(|e| RunError::Failed(e.to_string()))?;
    rt.block_on(async {
        let slurm = match &opts.executor {
            Executor::Local => None,
            Executor::Slurm(flags) => {
                // Checked on a read-only view, so that a refusal changes nothing.
                let view =
                    Db::open_read_only(&opts.db).map_err(|e| RunError::Refused(e.to_string()))?;
                let s =
                    SlurmExecutor::new(flags.clone(), opts.exe.clone(), &view, &opts.db, opts.jobs);
                s.preflight(&view).map_err(RunError::Refused)?;
                Some(s)
            }
        };
        let db = Db::open(&opts.db).map_err(|e| RunError::Failed(e.to_string()))?;
        dispatch(opts, db, slurm).await.map_err(RunError::Failed)
    })
}

/// A run's state: the database, what runs where, what the user sees.
struct Dispatcher {
    opts: RunOptions,
    db: Db,
    worker: i64,
    display: Display,
    running: HashMap<i64, Running>,
    exits: Exits,
    slurm: Option<SlurmExecutor>,
    summary: RunSummary,
    outcomes: HashMap<String, usize>,
    /// The jobs this run claimed.
    touched: std::collections::BTreeSet<i64>,
    /// Attempts that ended but whose end the database did not take (a full disk): `abort`
    /// tries them again with the rest.
    unrecorded: Vec<(i64, Finish, Usage)>,
}

async fn dispatch(
    opts: RunOptions,
    mut db: Db,
    slurm: Option<SlurmExecutor>,
) -> Result<RunSummary, String> {
    let worker = db.register_worker().map_err(|e| e.to_string())?;
    let to_do = db.pending_ids().map_err(|e| e.to_string())?;
    let mut d = Dispatcher {
        opts,
        db,
        worker,
        display: Display::new(),
        running: HashMap::new(),
        exits: Exits::new(),
        slurm,
        summary: RunSummary::default(),
        outcomes: HashMap::new(),
        touched: Default::default(),
        unrecorded: Vec::new(),
    };
    // Released when the disk fills, so that the end of every attempt can be recorded.
    let reserve = crate::platform::proc::Reserve::hold(d.opts.db.with_extension("reserve"));
    d.recover().await?;
    if let Err(e) = d.serve().await {
        if let Some(r) = &reserve {
            r.release();
        }
        return Err(d.abort(e).await);
    }
    drop(reserve);
    d.db.stop_worker(d.worker).map_err(|e| e.to_string())?;
    let ids: Vec<i64> = d.touched.iter().copied().collect();
    let mut all: std::collections::BTreeSet<i64> = to_do.into_iter().collect();
    all.extend(&ids);
    let all: Vec<i64> = all.into_iter().collect();
    let mut by_state: HashMap<String, usize> = HashMap::new();
    for st in d.db.job_states(&all).map_err(|e| e.to_string())? {
        *by_state.entry(st).or_default() += 1;
    }
    let mut jobs: Vec<(String, usize)> = by_state.into_iter().collect();
    jobs.sort();
    d.summary.jobs = jobs;
    d.summary.unsuccessful =
        d.db.job_states(&ids)
            .map_err(|e| e.to_string())?
            .iter()
            .filter(|s| matches!(s.as_str(), "failed" | "diverged"))
            .count();
    d.display.done();
    let mut o: Vec<(String, usize)> = d.outcomes.into_iter().collect();
    o.sort();
    d.summary.outcomes = o;
    Ok(d.summary)
}

impl Dispatcher {
    /// The dispatch loop: claim, start, wait for exits, signals and the heartbeat, until
    /// nothing is left or a signal stopped it. An error (the database cannot be written:
    /// a full disk) ends it; the caller then stops what runs ([`Dispatcher::abort`]).
    async fn serve(&mut self) -> Result<(), String> {
        let d = self;
        let mut sigint = signal(SignalKind::interrupt()).map_err(|e| e.to_string())?;
        let mut sigterm = signal(SignalKind::terminate()).map_err(|e| e.to_string())?;
        // The terminal going away (ssh dropped, the tmux window killed) is no reason to stop:
        // the run goes on, silently (its record is the database and the run directories).
        let mut sighup = signal(SignalKind::hangup()).map_err(|e| e.to_string())?;
        let mut ticker = tokio::time::interval(d.opts.heartbeat);
        let mut stop_at: Option<Instant> = None;
        let mut idle_since: Option<Instant> = None;
        loop {
            let stopping = stop_at.is_some();
            if !stopping {
                d.fill()?;
            }
            if d.in_flight() == 0 {
                let (waiting, elsewhere) = d.db.pending().map_err(|e| e.to_string())?;
                let limit_reached = d.limit_reached();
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
                Some(joined) = d.exits.join_next(), if !d.exits.is_empty() => {
                    let (attempt, status) = joined.map_err(|e| e.to_string())?;
                    let Some(r) = d.running.remove(&attempt) else { continue };
                    let (finish, usage) = local::conclude(&r.claim.run_dir, r.started, status, stopping);
                    if let Err(e) = d.record(&r.claim, finish.clone(), usage, r.started.elapsed()) {
                        d.unrecorded.push((attempt, finish, usage));
                        return Err(e);
                    }
                }
                _ = sigint.recv() => {
                    d.summary.interrupted = true;
                    stop_at = d.on_stop_signal(stop_at, "interrupt");
                }
                _ = sigterm.recv() => {
                    d.summary.interrupted = true;
                    stop_at = d.on_stop_signal(stop_at, "terminate");
                }
                _ = sighup.recv() => {
                    d.display.line("hangup: the terminal went away; running on without it");
                    crate::platform::console::terminal_gone();
                    d.display.terminal_gone();
                }
                _ = ticker.tick() => {
                    d.tick()?;
                    if stop_at.is_some_and(|t| t.elapsed() > d.opts.grace) {
                        local::signal_all(d.running.values().map(|r| r.pid), libc::SIGKILL);
                    }
                }
            }
            if stop_at.is_some() {
                if let Some(s) = d.slurm.as_mut() {
                    // Slurm's tasks do not need us: leave them to the next supervisor.
                    let left = s.release();
                    d.summary.left_in_slurm = left.len();
                    if !left.is_empty() {
                        d.display.line(&format!(
                            "left {} Slurm tasks running ({}); `jellybatch run --executor slurm` follows them",
                            left.len(),
                            left.iter().map(|t| t.label()).collect::<Vec<_>>().join(", ")
                        ));
                    }
                }
            }
        }
        Ok(())
    }

    /// After an error in the loop: stops like Ctrl-C — children are asked to checkpoint
    /// and stop, and how each ended is recorded if the database takes it (a few tries, a
    /// second apart: a full disk may free the space their checkpoints held) — and returns
    /// the error with what became of them. What could not be recorded is recovered by the
    /// next `run`, as after a `kill -9`.
    async fn abort(&mut self, error: String) -> String {
        self.display.line(&format!(
            "stopping: {error}; asking running jobs to checkpoint and stop"
        ));
        local::signal_all(self.running.values().map(|r| r.pid), libc::SIGTERM);
        let deadline = Instant::now() + self.opts.grace + Duration::from_secs(5);
        let (mut recorded, mut lost) = (0, 0);
        let mut ended = std::mem::take(&mut self.unrecorded);
        loop {
            for (attempt, finish, usage) in ended.drain(..) {
                if self.finish_with_retries(attempt, &finish, usage).await {
                    recorded += 1;
                } else {
                    lost += 1;
                }
            }
            if self.exits.is_empty() {
                break;
            }
            let left = deadline.saturating_duration_since(Instant::now());
            let joined = match tokio::time::timeout(left, self.exits.join_next()).await {
                Ok(Some(Ok(j))) => j,
                Ok(_) => break,
                Err(_) => {
                    local::signal_all(self.running.values().map(|r| r.pid), libc::SIGKILL);
                    continue;
                }
            };
            let (attempt, status) = joined;
            let Some(r) = self.running.remove(&attempt) else {
                continue;
            };
            let (finish, usage) = local::conclude(&r.claim.run_dir, r.started, status, true);
            ended.push((attempt, finish, usage));
        }
        if let Some(s) = self.slurm.as_mut() {
            s.release();
        }
        let _ = self.db.stop_worker(self.worker);
        self.display.done();
        format!(
            "{error} (stopped: {recorded} running attempts recorded{})",
            if lost > 0 {
                format!(", {lost} could not be; the next `jellybatch run` recovers them")
            } else {
                String::new()
            }
        )
    }

    /// Records how an attempt ended, a few tries a second apart (a full disk may free the
    /// space the children's checkpoints held); whether the database took it.
    async fn finish_with_retries(&mut self, attempt: i64, finish: &Finish, usage: Usage) -> bool {
        for _ in 0..3 {
            if self.db.finish(attempt, finish, usage).is_ok() {
                return true;
            }
            tokio::time::sleep(Duration::from_secs(1)).await;
        }
        false
    }

    fn in_flight(&self) -> usize {
        self.running.len() + self.slurm.as_ref().map_or(0, |s| s.in_flight())
    }

    fn limit_reached(&self) -> bool {
        self.opts
            .max_attempts
            .is_some_and(|m| self.summary.started >= m)
    }

    /// Claims jobs while there is room and starts them: each at once as a local child, or
    /// all together as Slurm arrays.
    fn fill(&mut self) -> Result<(), String> {
        let mut batch: Vec<Claim> = Vec::new();
        while self.in_flight() + batch.len() < self.opts.jobs && !self.limit_reached() {
            let Some(claim) = self.db.claim(self.worker).map_err(|e| e.to_string())? else {
                break;
            };
            self.summary.started += 1;
            self.touched.insert(claim.job_id);
            if self.slurm.is_some() {
                match local::prepare(&claim) {
                    Ok(_) => batch.push(claim),
                    Err(e) => self.cannot_start(&claim, e)?,
                }
                continue;
            }
            let (waiting, _) = self.db.pending().map_err(|e| e.to_string())?;
            let busy = self.running.values().map(|r| r.threads).sum();
            let threads = threads_for(self.opts.cores, self.opts.jobs, busy, waiting);
            match local::spawn(&self.opts.exe, &claim, threads, &mut self.exits) {
                Ok(pid) => {
                    self.db
                        .attempt_started(claim.attempt_id, pid)
                        .map_err(|e| e.to_string())?;
                    self.display.started(&claim, threads);
                    self.running.insert(
                        claim.attempt_id,
                        Running {
                            claim,
                            pid,
                            started: Instant::now(),
                            threads,
                        },
                    );
                }
                Err(e) => self.cannot_start(&claim, e)?,
            }
        }
        if batch.is_empty() {
            return Ok(());
        }
        let s = self.slurm.as_mut().expect("a batch is for Slurm");
        let submitted = s.submit(&mut self.db, batch);
        for (id, name, n) in &submitted.arrays {
            self.display.line(&format!(
                "submitted {n} jobs to Slurm: job array {id} ({name})"
            ));
        }
        let failed = submitted.failed;
        if failed.is_empty() {
            return Ok(());
        }
        // sbatch refused what the preflight accepted (the controller is down, a limit
        // changed): the jobs go back to the queue and the supervisor stops, since every
        // further submission would fail the same way.
        let why = failed[0].1.clone();
        for (claim, _) in &failed {
            self.db
                .finish(claim.attempt_id, &Finish::Lost, Usage::default())
                .map_err(|e| e.to_string())?;
        }
        Err(format!(
            "cannot submit to Slurm ({} jobs re-queued): {why}",
            failed.len()
        ))
    }

    fn cannot_start(&mut self, claim: &Claim, e: String) -> Result<(), String> {
        if crate::platform::proc::is_disk_full(&e) {
            // Not the job's fault: it goes back to the queue, and the run stops.
            self.db
                .finish(claim.attempt_id, &Finish::Lost, Usage::default())
                .map_err(|e| e.to_string())?;
            return Err(format!("cannot start job {}: {e}", &claim.key[..12]));
        }
        self.db
            .finish(
                claim.attempt_id,
                &Finish::Failed(e.clone()),
                Usage::default(),
            )
            .map_err(|e| e.to_string())?;
        *self.outcomes.entry("could not start".into()).or_default() += 1;
        self.display
            .line(&format!("cannot start job {}: {e}", &claim.key[..12]));
        Ok(())
    }

    /// Records how an attempt ended and shows it.
    fn record(
        &mut self,
        claim: &Claim,
        finish: Finish,
        usage: Usage,
        elapsed: Duration,
    ) -> Result<(), String> {
        let state = self
            .db
            .finish(claim.attempt_id, &finish, usage)
            .map_err(|e| e.to_string())?;
        let rd = RunDir(claim.run_dir.clone());
        if state == "queued" && matches!(&finish, Finish::Result(x) if x.outcome == "diverged") {
            // A retry at a smaller dt starts from scratch.
            rd.clear_for_fresh_start();
        }
        let label = outcome_label(&finish);
        *self.outcomes.entry(label.clone()).or_default() += 1;
        let ended = !matches!(state.as_str(), "queued" | "running" | "blocked");
        self.display
            .finished(claim, &label, &finish, elapsed, ended);
        Ok(())
    }

    /// The heartbeat: progress of every attempt into the database and onto the screen;
    /// with Slurm, where its tasks are and which ended.
    fn tick(&mut self) -> Result<(), String> {
        if let Some(s) = self.slurm.as_mut() {
            let before: HashMap<i64, String> = s
                .tasks()
                .map(|t| (t.claim.attempt_id, t.state.clone()))
                .collect();
            let ended = s.poll(&mut self.db)?;
            let started: Vec<(Claim, u32, String)> = s
                .tasks()
                .filter(|t| {
                    t.state == "RUNNING"
                        && before
                            .get(&t.claim.attempt_id)
                            .is_some_and(|b| b != "RUNNING")
                })
                .map(|t| (t.claim.clone(), t.cpus, t.label()))
                .collect();
            for (claim, cpus, label) in started {
                self.display.started(&claim, cpus as usize);
                self.display.line(&format!("  as Slurm task {label}"));
            }
            for (t, finish, usage) in ended {
                let elapsed = Duration::from_secs_f64(usage.wall_seconds.unwrap_or(0.0));
                self.record(&t.claim, finish, usage, elapsed)?;
            }
        }
        let mut claims: Vec<&Claim> = self.running.values().map(|r| &r.claim).collect();
        if let Some(s) = self.slurm.as_ref() {
            claims.extend(s.tasks().map(|t| &t.claim));
        }
        let beats: Vec<(i64, f64, f64)> = claims
            .iter()
            .map(|c| {
                let rd = RunDir(c.run_dir.clone());
                (c.attempt_id, rd.read_progress(), rd.read_progress_start())
            })
            .collect();
        self.db
            .heartbeat(self.worker, &beats)
            .map_err(|e| e.to_string())?;
        let shown: Vec<(&Claim, f64)> = claims
            .iter()
            .copied()
            .zip(beats.iter().map(|b| b.1))
            .collect();
        let eta = self
            .db
            .eta(self.opts.jobs, None)
            .map_err(|e| e.to_string())?;
        self.display.tick(&shown, &eta);
        Ok(())
    }

    /// First signal: ask children to checkpoint and stop; a second: kill them. (Slurm's
    /// tasks are left running: see `dispatch`.)
    fn on_stop_signal(&mut self, stop_at: Option<Instant>, what: &str) -> Option<Instant> {
        let pids = || self.running.values().map(|r| r.pid).collect::<Vec<_>>();
        match stop_at {
            Some(t) => {
                self.display
                    .line(&format!("{what} again: killing running jobs"));
                local::signal_all(pids(), libc::SIGKILL);
                Some(t)
            }
            None => {
                if self.slurm.is_some() {
                    self.display.line(&format!("{what}: stopping"));
                } else {
                    self.display.line(&format!(
                        "{what}: asking running jobs to checkpoint and stop (again to kill them)"
                    ));
                }
                local::signal_all(pids(), libc::SIGTERM);
                Some(Instant::now())
            }
        }
    }

    /// Closes attempts whose supervisor died: waits for any child it left (the kernel sent
    /// it SIGTERM, so it is checkpointing), then accepts its result or re-queues its job.
    /// A Slurm task is followed again if Slurm still holds it (by a Slurm run; a local run
    /// leaves it alone).
    async fn recover(&mut self) -> Result<(), String> {
        let stale = self.db.stale_attempts().map_err(|e| e.to_string())?;
        let grace = self.opts.grace;
        let mut in_slurm = Vec::new();
        for a in &stale {
            if let Some(t) = self
                .db
                .slurm_task(a.attempt_id)
                .map_err(|e| e.to_string())?
            {
                in_slurm.push((a.attempt_id, t));
            }
        }
        let slurm_attempts: std::collections::HashSet<i64> =
            in_slurm.iter().map(|(a, _)| *a).collect();
        if !in_slurm.is_empty() {
            match self.slurm.as_mut() {
                None => {
                    for (a, _) in &in_slurm {
                        self.display.line(&format!(
                            "attempt {a} runs in Slurm: left for `jellybatch run --executor slurm`"
                        ));
                    }
                }
                Some(s) => {
                    for task in s.adopt(&mut self.db, in_slurm, self.worker)? {
                        if task.state != "GONE" {
                            self.display.line(&format!(
                                "following Slurm task {} ({}) of a stopped supervisor",
                                task.label(),
                                task.state
                            ));
                            continue;
                        }
                        let (finish, usage) = slurm::conclude(&task);
                        let state = self
                            .db
                            .finish(task.claim.attempt_id, &finish, usage)
                            .map_err(|e| e.to_string())?;
                        self.display.line(&format!(
                            "recovered Slurm task {} of a stopped supervisor: {} (job now {state})",
                            task.label(),
                            outcome_label(&finish)
                        ));
                    }
                }
            }
        }
        for a in stale {
            if slurm_attempts.contains(&a.attempt_id) {
                continue;
            }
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
            let state = self
                .db
                .finish(a.attempt_id, &finish, Usage::default())
                .map_err(|e| e.to_string())?;
            self.display.line(&format!(
                "recovered attempt {} of a stopped supervisor: {} (job now {state})",
                a.attempt_id,
                outcome_label(&finish)
            ));
        }
        let n = self.db.requeue_orphans().map_err(|e| e.to_string())?;
        if n > 0 {
            self.display.line(&format!(
                "re-queued {n} jobs left running without an attempt"
            ));
        }
        Ok(())
    }
}

fn outcome_label(f: &Finish) -> String {
    match f {
        Finish::Result(r) => r.outcome.clone(),
        Finish::Interrupted => "interrupted".into(),
        Finish::Lost | Finish::LostInSlurm(_) => "lost".into(),
        Finish::Failed(_) => "failed".into(),
    }
}

#[cfg(test)]
mod tests {
    use super::threads_for;

    #[test]
    fn the_last_job_gets_the_idle_cores() {
        // Jobs waiting behind, a job per core: one thread each.
        assert_eq!(threads_for(2, 2, 0, 3), 1);
        // One job at a time on two cores: both, even with others waiting.
        assert_eq!(threads_for(2, 1, 0, 3), 2);
        assert_eq!(threads_for(8, 2, 4, 3), 4);
        // The lone job of an empty queue: the machine.
        assert_eq!(threads_for(2, 2, 0, 0), 2);
        // The last of a study while another runs: what that one leaves.
        assert_eq!(threads_for(2, 2, 1, 0), 1);
        assert_eq!(threads_for(8, 8, 3, 0), 5);
        // Never none.
        assert_eq!(threads_for(2, 2, 4, 0), 1);
        assert_eq!(threads_for(2, 1, 4, 3), 1);
    }
}
