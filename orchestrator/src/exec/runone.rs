//! `jellybatch run-one DIR`: one attempt of one job, the same entry point on this machine
//! and on a cluster. It reads `spec.json`, resumes from `checkpoint.bin` if there is one,
//! checkpoints every few minutes of wall time, and ends by writing `result.json`.
//!
//! Exit codes: 0 done (`result.json` written: succeeded or diverged), 75 interrupted by
//! SIGINT/SIGTERM/SIGUSR1 after a checkpoint (resumable), 2 bad run directory, 1 other error.
//!
//! With [`HOLD_FOR_SIGNAL`] set in its environment, an attempt that did not resume waits
//! after its first checkpoint until a signal comes: the tests of the signal paths (a Slurm
//! time limit, a Ctrl-C) then interrupt a job that cannot have finished first, on any host.

use crate::exec::rundir::{RunDir, RunSpec};
use crate::scene::Scene;
use signal_hook::consts::{SIGINT, SIGTERM, SIGUSR1};
use solver::checkpoint::write_atomically;
use solver::scenes::driver::{drive, Cadence, Ended, Observer};
use solver::scenes::job::SceneJob;
use std::io::Write;
use std::path::Path;
use std::process::ExitCode;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, LazyLock};
use std::time::{Duration, Instant};

/// A message on stderr (the log file or Slurm's output file), never a panic on a full disk.
macro_rules! say {
    ($($t:tt)*) => { crate::platform::console::line(&format!($($t)*)) };
}

/// Exit code of an attempt that checkpointed and stopped on a signal.
pub const EXIT_INTERRUPTED: u8 = 75;

/// The environment variable that makes a fresh attempt wait for a signal after its first
/// checkpoint (tests only; see the module's documentation).
pub const HOLD_FOR_SIGNAL: &str = "JELLYBATCH_TEST_HOLD_FOR_SIGNAL";

/// Set by SIGINT, SIGTERM or SIGUSR1: the step loop checkpoints and exits.
static STOP: LazyLock<Arc<AtomicBool>> = LazyLock::new(|| Arc::new(AtomicBool::new(false)));

fn install_handlers() -> std::io::Result<()> {
    for sig in [SIGINT, SIGTERM, SIGUSR1] {
        signal_hook::flag::register(sig, Arc::clone(&STOP))?;
    }
    Ok(())
}

struct Log(std::fs::File);

impl Log {
    fn line(&mut self, msg: &str) {
        let _ = writeln!(self.0, "[{:.3}] {msg}", crate::db::now());
        let _ = self.0.flush();
    }
}

/// CPU seconds and peak resident KiB of this process.
fn own_usage() -> (f64, f64) {
    // SAFETY: getrusage writes into the zeroed struct we own.
    let mut ru: libc::rusage = unsafe { std::mem::zeroed() };
    unsafe { libc::getrusage(libc::RUSAGE_SELF, &mut ru) };
    let cpu = ru.ru_utime.tv_sec as f64
        + ru.ru_utime.tv_usec as f64 * 1e-6
        + ru.ru_stime.tv_sec as f64
        + ru.ru_stime.tv_usec as f64 * 1e-6;
    (cpu, ru.ru_maxrss as f64)
}

/// The thread pool a job runs in. Its work is spawned from inside the pool, so rayon's
/// calls queue on the workers' own deques and a step allocates nothing.
pub fn job_pool(threads: usize) -> Result<rayon::ThreadPool, String> {
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads.max(1))
        .thread_name(|i| format!("jellybatch-job-{i}"))
        .build()
        .map_err(|e| format!("cannot start {threads} threads: {e}"))
}

/// Runs the attempt in `dir` on `threads` threads.
pub fn run_one(dir: &Path, threads: usize) -> ExitCode {
    if let Err(e) = install_handlers() {
        say!("run-one: cannot install the signal handlers: {e}");
        return ExitCode::from(1);
    }
    let rd = RunDir(dir.to_path_buf());
    let log = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(rd.log());
    let mut log = match log {
        Ok(f) => Log(f),
        Err(e) => {
            say!(
                "jellybatch run-one: cannot open {}: {e}",
                rd.log().display()
            );
            return ExitCode::from(2);
        }
    };
    let spec: RunSpec = match std::fs::read(rd.spec())
        .map_err(|e| e.to_string())
        .and_then(|b| serde_json::from_slice(&b).map_err(|e| e.to_string()))
    {
        Ok(s) => s,
        Err(e) => {
            let msg = format!("cannot read {}: {e}", rd.spec().display());
            log.line(&msg);
            say!("jellybatch run-one: {msg}");
            return ExitCode::from(2);
        }
    };
    if rd.result().exists() {
        log.line("result.json already present: nothing to do");
        return ExitCode::SUCCESS;
    }
    let pool = match job_pool(threads) {
        Ok(p) => p,
        Err(e) => {
            log.line(&e);
            return ExitCode::FAILURE;
        }
    };
    if threads > 1 {
        log.line(&format!("{threads} threads"));
    }
    match pool.install(|| attempt(&rd, &spec, &mut log)) {
        Ok(code) => code,
        Err(e) if crate::platform::proc::is_disk_full(&e) => {
            // Every file is written whole or not at all: the last checkpoint stands, and
            // the job resumes from it once there is room (interrupted, not failed).
            log.line(&format!("disk full, stopped at the last checkpoint: {e}"));
            say!("jellybatch run-one: disk full, stopped at the last checkpoint: {e}");
            ExitCode::from(EXIT_INTERRUPTED)
        }
        Err(e) => {
            log.line(&format!("error: {e}"));
            say!("jellybatch run-one: {e}");
            ExitCode::FAILURE
        }
    }
}

fn attempt(rd: &RunDir, spec: &RunSpec, log: &mut Log) -> Result<ExitCode, String> {
    let job = &spec.job;
    let scene = Scene::by_name(&job.scene).map_err(|e| e.to_string())?;
    let mut run = scene
        .start(&job.params, &job.mode, job.cycles)
        .map_err(|e| e.to_string())?;
    let (_, total) = run.steps();
    log.line(&format!(
        "attempt {} of job {}: {} {} for {} cycles, {total} steps",
        spec.attempt, spec.key, job.scene, job.mode, job.cycles
    ));
    // CPU of earlier attempts up to the checkpoint; None when a checkpoint came without
    // a carry file (written by a version that did not keep one): the total is unknown.
    let mut carried = Some(0.0);
    let mut hold = std::env::var_os(HOLD_FOR_SIGNAL).is_some();
    if rd.checkpoint().exists() {
        hold = false;
        match run.resume(&rd.checkpoint()) {
            Ok(()) => {
                carried = rd.read_cpu_carry();
                log.line(&format!(
                    "resumed at step {} ({} CPU s carried)",
                    run.steps().0,
                    carried.map_or("unknown".into(), |c| format!("{c:.0}"))
                ))
            }
            Err(e) => {
                // A checkpoint of other numerics (a retry at a smaller dt) cannot be used.
                log.line(&format!(
                    "checkpoint not usable ({e}); starting from the beginning"
                ));
                run = scene
                    .start(&job.params, &job.mode, job.cycles)
                    .map_err(|e| e.to_string())?;
                rd.clear_for_fresh_start();
            }
        }
    }
    let start = run.steps().0 as f64 / run.steps().1.max(1) as f64;
    let mut observer = Attempt {
        rd,
        log,
        carried,
        start,
        last_progress: Instant::now() - Duration::from_secs(10),
        hold,
    };
    observer.report(run.job())?;
    let cadence = Cadence {
        snapshots: true,
        checkpoint_every: Some(Duration::from_secs_f64(spec.checkpoint_seconds.max(0.01))),
    };
    if drive(run.job_mut(), cadence, &mut observer)? == Ended::Stopped {
        observer.save(run.job())?;
        observer.log.line(&format!(
            "stopped by a signal; checkpoint at step {}",
            run.steps().0
        ));
        return Ok(ExitCode::from(EXIT_INTERRUPTED));
    }
    let log = observer.log;
    let mut result = run.result();
    let (cpu, rss) = own_usage();
    result.cost.push(("cpu_seconds".into(), cpu));
    if let Some(c) = carried {
        result.cost.push(("cpu_seconds_total".into(), c + cpu));
    }
    result.cost.push(("peak_rss_kb".into(), rss));
    write_atomically(&rd.series(), run.series_csv().as_bytes()).map_err(|e| e.to_string())?;
    let text = serde_json::to_vec_pretty(&result).map_err(|e| e.to_string())?;
    write_atomically(&rd.result(), &text).map_err(|e| e.to_string())?;
    let _ = std::fs::remove_file(rd.checkpoint());
    let _ = std::fs::remove_file(rd.cpu_carry());
    log.line(&format!(
        "{}{}",
        result.outcome,
        result
            .reason
            .as_deref()
            .map(|r| format!(": {r}"))
            .unwrap_or_default()
    ));
    Ok(ExitCode::SUCCESS)
}

/// What an attempt does at the run loop's moments: look at the signal flag, write field
/// snapshots and the progress file, and checkpoint with the CPU time it carries.
struct Attempt<'a> {
    rd: &'a RunDir,
    log: &'a mut Log,
    /// CPU of earlier attempts up to the checkpoint (None: unknown, see `attempt`).
    carried: Option<f64>,
    /// The fraction this attempt started from, so the supervisor can tell the work an
    /// attempt did from the work its checkpoint carried (its ETA correction needs it).
    start: f64,
    last_progress: Instant,
    /// Wait for a signal after the next checkpoint ([`HOLD_FOR_SIGNAL`]).
    hold: bool,
}

impl Attempt<'_> {
    /// The checkpoint first, then the CPU it took: a crash between the two undercounts by
    /// one checkpoint interval at most, never counts work that was lost.
    fn save(&self, job: &dyn SceneJob) -> Result<(), String> {
        job.save_checkpoint(&self.rd.checkpoint())?;
        match self.carried {
            Some(c) => write_atomically(
                &self.rd.cpu_carry(),
                format!("{}", c + own_usage().0).as_bytes(),
            )
            .map_err(|e| e.to_string()),
            None => Ok(()),
        }
    }

    fn report(&self, job: &dyn SceneJob) -> Result<(), String> {
        let (done, total) = job.steps();
        let f = done as f64 / total.max(1) as f64;
        let text =
            serde_json::json!({"fraction": f, "steps": done, "total": total, "start": self.start});
        write_atomically(&self.rd.progress(), text.to_string().as_bytes())
            .map_err(|e| e.to_string())
    }
}

impl Observer for Attempt<'_> {
    type Error = String;

    fn stop_requested(&mut self) -> bool {
        STOP.load(Ordering::SeqCst)
    }

    fn progressed(&mut self, job: &dyn SceneJob, finished: bool) -> Result<(), String> {
        if finished || self.last_progress.elapsed() >= Duration::from_secs(1) {
            self.report(job)?;
            self.last_progress = Instant::now();
        }
        Ok(())
    }

    fn snapshot(&mut self, job: &dyn SceneJob) -> Result<(), String> {
        crate::exec::fields::write(&self.rd.0, job.steps().0, &job.field_slice())
            .map(drop)
            .map_err(|e| e.to_string())
    }

    fn checkpoint(&mut self, job: &dyn SceneJob) -> Result<(), String> {
        self.save(job)?;
        self.log
            .line(&format!("checkpoint at step {}", job.steps().0));
        if std::mem::take(&mut self.hold) {
            self.log.line("holding for a signal (test mode)");
            while !STOP.load(Ordering::SeqCst) {
                std::thread::sleep(Duration::from_millis(20));
            }
        }
        Ok(())
    }
}
