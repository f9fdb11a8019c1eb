//! The Slurm executor: claimed attempts go to Slurm as job arrays of `jellybatch run-one
//! DIR`, their run directories on the filesystem the nodes share; the supervisor follows
//! the tasks with `squeue`, takes results from the run directories as it does for local
//! children, and re-queues what Slurm lost.
//!
//! Nothing is submitted twice: a submission is recorded (with its job name) before
//! `sbatch` runs, so a supervisor killed at any point is followed by one that finds the
//! array by name and adopts its tasks instead of running their jobs again.

pub mod cli;
pub mod script;

use crate::db::{Claim, Db, Finish, SlurmLoss, SlurmTask, Usage};
use crate::exec::local::result_of;
use crate::exec::rundir::RunDir;
use crate::exec::runone::EXIT_INTERRUPTED;
use crate::model::slurm::{SlurmOptions, DEFAULT_MAX_LOSSES};
use crate::scene::Scene;
use cli::Ended;
use script::ArrayOptions;
use solver::checkpoint::write_atomically;
use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// How long a task that left the queue may take to show its exit code or result in its
/// run directory (a shared filesystem's attribute cache) before Slurm's word decides.
const SETTLE: Duration = Duration::from_secs(30);
/// The default lead of the checkpoint signal before the time limit.
pub const DEFAULT_SIGNAL_SECONDS: u64 = 120;

/// An attempt Slurm holds.
#[derive(Clone, Debug)]
pub struct Task {
    /// The attempt's claim.
    pub claim: Claim,
    /// Its place in Slurm.
    pub slurm: SlurmTask,
    /// Slurm's last word on it.
    pub state: String,
    /// When it was first seen running (its wall time counts from there).
    pub running_since: Option<Instant>,
    /// CPUs it asked for (its threads).
    pub cpus: u32,
    /// Losses in a row without a checkpoint after which its job ends failed.
    pub max_losses: u32,
    /// When it was first missing from the queue.
    gone_since: Option<Instant>,
}

impl Task {
    /// Slurm's name for the task, or the submission's while its id is unknown.
    pub fn label(&self) -> String {
        self.slurm
            .task_id()
            .unwrap_or_else(|| format!("{}[{}]", self.slurm.job_name, self.slurm.index))
    }
}

/// What a submission did.
pub struct Submitted {
    /// Arrays Slurm accepted: its job id, the job name, the tasks.
    pub arrays: Vec<(String, String, usize)>,
    /// Claims that could not be submitted, with the reason.
    pub failed: Vec<(Claim, String)>,
}

/// The Slurm executor of one supervisor.
pub struct SlurmExecutor {
    flags: SlurmOptions,
    exe: PathBuf,
    dir: PathBuf,
    prefix: String,
    throttle: usize,
    tasks: HashMap<i64, Task>,
}

/// A short tag of the database, so arrays of two databases never share a name.
fn db_tag(db: &Path) -> String {
    let path = db
        .canonicalize()
        .unwrap_or_else(|_| db.to_path_buf())
        .display()
        .to_string();
    let hex = crate::model::jobspec::sha256_hex(path.as_bytes());
    format!("jb-{}", &hex[..8])
}

impl SlurmExecutor {
    /// An executor submitting with `flags` (over each study's `[slurm]` table), tasks
    /// running `exe`, at most `throttle` of an array at once; scripts and Slurm's output
    /// files go to `<runs root>/../slurm`.
    pub fn new(
        flags: SlurmOptions,
        exe: PathBuf,
        db: &Db,
        db_path: &Path,
        throttle: usize,
    ) -> Self {
        let runs = absolute(&db.runs_root());
        let dir = runs
            .parent()
            .map(|p| p.join("slurm"))
            .unwrap_or_else(|| runs.join("slurm"));
        SlurmExecutor {
            flags,
            exe,
            dir,
            prefix: db_tag(db_path),
            throttle,
            tasks: HashMap::new(),
        }
    }

    /// Checks, before anything is claimed, that Slurm is here and would accept the tasks
    /// of every study with jobs to run (partition, account, QoS, limits): `sbatch
    /// --test-only` with each option set.
    pub fn preflight(&self, db: &Db) -> Result<(), String> {
        if !cli::available() {
            return Err("sbatch is not available: is Slurm installed and on PATH?".into());
        }
        for table in db.pending_slurm_tables().map_err(|e| e.to_string())? {
            let o = self.array_options(&table, 10, 256);
            let args = script::site_args(&o);
            cli::sbatch_test_only(&args).map_err(|e| {
                format!("Slurm would not accept the tasks ({}): {e}", args.join(" "))
            })?;
        }
        Ok(())
    }

    /// Attempts Slurm holds for this supervisor.
    pub fn in_flight(&self) -> usize {
        self.tasks.len()
    }

    /// The tasks followed.
    pub fn tasks(&self) -> impl Iterator<Item = &Task> {
        self.tasks.values()
    }

    /// Options of an array: the flags, then the study's table, then the defaults (time and
    /// memory from the given estimates).
    fn array_options(&self, table: &SlurmOptions, minutes: u64, mem_mb: u64) -> ArrayOptions {
        let o = self.flags.or(table);
        ArrayOptions {
            partition: o.partition,
            account: o.account,
            qos: o.qos,
            time_minutes: o.time_minutes.unwrap_or(minutes),
            cpus_per_task: o.cpus_per_task.unwrap_or(1),
            mem_mb: o.mem_mb.unwrap_or(mem_mb),
            signal_seconds: o.signal_seconds.unwrap_or(DEFAULT_SIGNAL_SECONDS),
            extra: o.sbatch_args,
        }
    }

    /// Submits `claims` (their run directories written) as job arrays, one per set of
    /// study options. Returns the arrays submitted (Slurm's job id, job name, tasks) and
    /// the claims that could not be, with the reason.
    pub fn submit(&mut self, db: &mut Db, claims: Vec<Claim>) -> Submitted {
        let mut groups: Vec<(SlurmOptions, Vec<Claim>)> = Vec::new();
        let mut failed = Vec::new();
        for c in claims {
            match db.study_slurm_options(c.job_id) {
                Ok(t) => match groups.iter_mut().find(|(g, _)| *g == t) {
                    Some((_, v)) => v.push(c),
                    None => groups.push((t, vec![c])),
                },
                Err(e) => failed.push((c, e.to_string())),
            }
        }
        let mut arrays = Vec::new();
        for (table, group) in groups {
            match self.submit_array(db, &table, &group) {
                Ok(a) => arrays.push(a),
                Err(e) => failed.extend(group.into_iter().map(|c| (c, e.clone()))),
            }
        }
        Submitted { arrays, failed }
    }

    /// The loss cap of a job's tasks: the flag, then its study's table, then the default.
    fn max_losses(&self, table: &SlurmOptions) -> u32 {
        self.flags
            .or(table)
            .max_losses
            .unwrap_or(DEFAULT_MAX_LOSSES)
    }

    fn submit_array(
        &mut self,
        db: &mut Db,
        table: &SlurmOptions,
        group: &[Claim],
    ) -> Result<(String, String, usize), String> {
        let minutes = group.iter().map(default_minutes).max().unwrap_or(10);
        let mem = group
            .iter()
            .map(|c| default_mem_mb(db, c))
            .max()
            .unwrap_or(256);
        let o = self.array_options(table, minutes, mem);
        std::fs::create_dir_all(&self.dir).map_err(|e| format!("{}: {e}", self.dir.display()))?;
        // What each attempt resumes from, to tell a loss that kept progress from one that
        // did not.
        let attempts: Vec<(i64, i64, String)> = group
            .iter()
            .enumerate()
            .map(|(i, c)| {
                let stamp = RunDir(c.run_dir.clone()).checkpoint_stamp();
                (c.attempt_id, i as i64, stamp)
            })
            .collect();
        // The submission's id names its files, so it is recorded first; the script
        // stored with it is the one its files hold.
        let first = group[0].attempt_id;
        let manifest = self.dir.join(format!("array-a{first}.txt"));
        let script_path = self.dir.join(format!("array-a{first}.sh"));
        let script = script::batch_script(&absolute(&self.exe), &manifest);
        let (submission, name) = db
            .slurm_submission_begin(&self.prefix, &attempts, &script)
            .map_err(|e| e.to_string())?;
        let lines: String = group
            .iter()
            .map(|c| format!("{}\n", absolute(&c.run_dir).display()))
            .collect();
        write_atomically(&manifest, lines.as_bytes()).map_err(|e| e.to_string())?;
        write_atomically(&script_path, script.as_bytes()).map_err(|e| e.to_string())?;
        let args = script::sbatch_args(
            &o,
            &name,
            group.len(),
            self.throttle,
            &self.dir,
            &script_path,
        );
        let array_id = cli::sbatch(&args)?;
        db.slurm_submission_done(submission, &array_id)
            .map_err(|e| e.to_string())?;
        let max_losses = self.max_losses(table);
        for (c, (_, index, stamp)) in group.iter().zip(attempts) {
            self.tasks.insert(
                c.attempt_id,
                Task {
                    claim: c.clone(),
                    slurm: SlurmTask {
                        submission,
                        job_name: name.clone(),
                        array_id: Some(array_id.clone()),
                        index,
                        resumes_from: Some(stamp),
                    },
                    state: "PENDING".into(),
                    running_since: None,
                    cpus: o.cpus_per_task,
                    max_losses,
                    gone_since: None,
                },
            );
        }
        Ok((array_id, name, group.len()))
    }

    /// Follows the open attempts (with their tasks) of a supervisor that stopped, with one
    /// look at Slurm's queue for all of them. Returns each with its task: followed from
    /// now on if Slurm still holds it, else with state `GONE` (the caller concludes it).
    pub fn adopt(
        &mut self,
        db: &mut Db,
        found: Vec<(i64, SlurmTask)>,
        worker: i64,
    ) -> Result<Vec<Task>, String> {
        let mut names: Vec<String> = found.iter().map(|(_, t)| t.job_name.clone()).collect();
        names.sort();
        names.dedup();
        let queued = cli::squeue(&names)?;
        let mut out = Vec::with_capacity(found.len());
        for (attempt, mut slurm) in found {
            if slurm.array_id.is_none() {
                // Killed between sbatch and recording its answer: the name finds the array.
                if let Some(q) = queued.iter().find(|q| q.name == slurm.job_name) {
                    let id = q.task.split('_').next().unwrap_or("").to_string();
                    db.slurm_submission_found(slurm.submission, &id)
                        .map_err(|e| e.to_string())?;
                    slurm.array_id = Some(id);
                }
            }
            let claim = db.attempt_claim(attempt).map_err(|e| e.to_string())?;
            let table = db
                .study_slurm_options(claim.job_id)
                .map_err(|e| e.to_string())?;
            let mut task = Task {
                max_losses: self.max_losses(&table),
                claim,
                slurm,
                state: String::new(),
                running_since: None,
                cpus: 1,
                gone_since: None,
            };
            let id = task.slurm.task_id();
            match queued.iter().find(|q| Some(&q.task) == id.as_ref()) {
                Some(q) => {
                    task.state = q.state.clone();
                    if q.state == "RUNNING" {
                        task.running_since = Some(Instant::now());
                    }
                    db.adopt_attempt(attempt, worker)
                        .map_err(|e| e.to_string())?;
                    self.tasks.insert(attempt, task.clone());
                }
                None => task.state = "GONE".into(),
            }
            out.push(task);
        }
        Ok(out)
    }

    /// Asks Slurm where the tasks are; records changed states, and returns the tasks that
    /// left the queue and whose end is known (from their run directory, or Slurm once the
    /// settle time passed), with how they ended.
    pub fn poll(&mut self, db: &mut Db) -> Result<Vec<(Task, Finish, Usage)>, String> {
        let mut names: Vec<String> = self
            .tasks
            .values()
            .map(|t| t.slurm.job_name.clone())
            .collect();
        names.sort();
        names.dedup();
        let queued = cli::squeue(&names)?;
        let by_task: HashMap<&str, &str> = queued
            .iter()
            .map(|q| (q.task.as_str(), q.state.as_str()))
            .collect();
        let mut changed = Vec::new();
        let mut ended = Vec::new();
        for (attempt, t) in self.tasks.iter_mut() {
            let here = t
                .slurm
                .task_id()
                .and_then(|id| by_task.get(id.as_str()).copied());
            match here {
                Some(state) => {
                    t.gone_since = None;
                    if state != t.state {
                        t.state = state.to_string();
                        changed.push((*attempt, t.state.clone()));
                    }
                    if state == "RUNNING" && t.running_since.is_none() {
                        t.running_since = Some(Instant::now());
                    }
                }
                None => {
                    let since = *t.gone_since.get_or_insert_with(Instant::now);
                    let rd = RunDir(t.claim.run_dir.clone());
                    let settled =
                        rd.exit_code().exists() || rd.result().exists() || never_started(t);
                    if settled || since.elapsed() >= SETTLE {
                        ended.push(*attempt);
                    }
                }
            }
        }
        db.slurm_states(&changed).map_err(|e| e.to_string())?;
        let mut out = Vec::new();
        for attempt in ended {
            let t = self.tasks.remove(&attempt).expect("followed");
            let (finish, usage) = conclude(&t);
            out.push((t, finish, usage));
        }
        Ok(out)
    }

    /// Stops following every task (they run on in Slurm; the next supervisor adopts them).
    pub fn release(&mut self) -> Vec<Task> {
        self.tasks.drain().map(|(_, t)| t).collect()
    }
}

/// The memory a job may use when Slurm runs it: the largest node of `partition`, or of
/// any partition when none is named (`sbatch` itself refuses a `--mem` that no node of
/// the partition it lands in has).
pub fn memory_bound(partition: Option<&str>) -> Result<crate::scene::MemoryBound, String> {
    let mb = cli::node_memory_mb(partition)?;
    Ok(crate::scene::MemoryBound {
        mb,
        what: match partition {
            Some(p) => format!("the largest node of Slurm partition `{p}` has"),
            None => "the largest Slurm node has".into(),
        },
    })
}

/// Whether a task that left the queue while pending was cancelled before it ever ran: it
/// leaves nothing in its run directory, so there is nothing to wait for. Slurm forgets a
/// pending array task that is cancelled at once (`scontrol` no longer finds it), while one
/// that ran between two looks at the queue is remembered with how it ended.
fn never_started(t: &Task) -> bool {
    t.state == "PENDING"
        && t.running_since.is_none()
        && t.slurm.task_id().is_some_and(|id| {
            let end = cli::ended(&id);
            match end.state.as_deref() {
                None => true,
                Some("CANCELLED") => end.started == Some(false),
                Some(_) => false,
            }
        })
}

/// How a task that left Slurm's queue ended: its exit code (recorded by the batch script),
/// else a result it left, else Slurm's state (`sacct`/`scontrol`) where Slurm still knows
/// it. A task Slurm cancelled, timed out or preempted before it could checkpoint is lost:
/// its job resumes from its last checkpoint.
pub fn conclude(t: &Task) -> (Finish, Usage) {
    let rd = RunDir(t.claim.run_dir.clone());
    // A task that ran between two looks at the queue was never seen running: its own
    // count of wall time is the better one.
    let own_wall = rd.read_result().and_then(|r| r.ok()).and_then(|r| {
        r.cost
            .iter()
            .find(|(k, _)| k == "wall_seconds")
            .map(|(_, v)| *v)
    });
    let mut usage = Usage {
        wall_seconds: own_wall.or(t.running_since.map(|s| s.elapsed().as_secs_f64())),
        ..Usage::default()
    };
    if let Some(code) = rd.read_exit_code() {
        usage.exit_code = Some(code as i64);
        let finish = match code {
            0 => result_of(&rd, &mut usage),
            c if c == EXIT_INTERRUPTED as i32 => Finish::Interrupted,
            c => Finish::Failed(format!("exit code {c}: {}", rd.log_tail(5))),
        };
        return (finish, usage);
    }
    if rd.result().exists() {
        return (result_of(&rd, &mut usage), usage);
    }
    let end = t
        .slurm
        .task_id()
        .map(|id| cli::ended(&id))
        .unwrap_or_default();
    usage.exit_code = end.exit_code.map(i64::from);
    (finish_of(&end, t, &rd), usage)
}

fn finish_of(end: &Ended, t: &Task, rd: &RunDir) -> Finish {
    match end.state.as_deref() {
        Some("OUT_OF_MEMORY") => {
            Finish::Failed("Slurm: OUT_OF_MEMORY (the task needed more than its --mem)".into())
        }
        Some("FAILED") => Finish::Failed(format!(
            "Slurm: FAILED, exit code {}: {}",
            end.exit_code.map_or("unknown".into(), |c| c.to_string()),
            rd.log_tail(5)
        )),
        Some("COMPLETED") => {
            Finish::Failed("Slurm: COMPLETED without an exit code or a result".into())
        }
        _ => Finish::LostInSlurm(SlurmLoss {
            state: end.state.clone(),
            // An attempt submitted before the database kept stamps is not counted.
            progressed: t
                .slurm
                .resumes_from
                .as_ref()
                .is_none_or(|before| *before != rd.checkpoint_stamp()),
            max_losses: t.max_losses,
        }),
    }
}

/// Minutes a task gets by default: twice the job's estimate and ten minutes more (the
/// estimate assumes two jobs sharing a machine's memory bandwidth; a cluster node may
/// be slower or busier).
fn default_minutes(c: &Claim) -> u64 {
    ((2.0 * c.cost_estimate + 600.0) / 60.0).ceil().max(10.0) as u64
}

/// MiB a task gets by default: 1.5 times the largest peak an attempt of a job of the
/// same size recorded, or the scene's estimate; at least 256.
fn default_mem_mb(db: &Db, c: &Claim) -> u64 {
    let seen = db
        .peak_rss_of_similar(&c.spec.scene, &c.spec.params)
        .ok()
        .flatten()
        .map(|kb| kb as f64 / 1024.0);
    let need = seen.unwrap_or_else(|| {
        Scene::by_name(&c.spec.scene)
            .map(|s| s.estimate_memory_mb(&c.spec.params))
            .unwrap_or(1024.0)
    });
    let mb = (1.5 * need).max(256.0);
    (mb / 64.0).ceil() as u64 * 64
}

fn absolute(p: &Path) -> PathBuf {
    if p.is_absolute() {
        p.to_path_buf()
    } else {
        std::env::current_dir()
            .map(|d| d.join(p))
            .unwrap_or_else(|_| p.to_path_buf())
    }
}
