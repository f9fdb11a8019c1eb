//! `jellybatch run --executor slurm` against a real Slurm: a one-node cluster on this
//! machine (`tests/slurm/start-cluster.sh` installs and starts it). A study through Slurm
//! gives a local run's physics bit for bit; a cancelled task, a killed supervisor and a
//! task past its time limit lose nothing and run no job twice; bad Slurm settings are
//! refused before anything is submitted.

mod common;

use common::{wait_for, wait_output, Scratch, BIN};
use std::path::Path;
use std::process::{Command, Stdio};
use std::sync::{Mutex, Once};
use std::time::Duration;

/// The tests share the cluster's two CPUs: one at a time.
static SERIAL: Mutex<()> = Mutex::new(());
static CLUSTER: Once = Once::new();

fn cluster() -> std::sync::MutexGuard<'static, ()> {
    let guard = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    CLUSTER.call_once(|| {
        let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("../tests/slurm/start-cluster.sh");
        let out = Command::new("bash").arg(&script).output().unwrap();
        assert!(
            out.status.success(),
            "the Slurm test cluster did not start: {}",
            String::from_utf8_lossy(&out.stderr)
        );
    });
    guard
}

trait SlurmRun {
    fn spawn_slurm_run(&self, extra: &[&str]) -> std::process::Child {
        self.spawn_slurm_run_env(extra, &[])
    }
    fn spawn_slurm_run_env(&self, extra: &[&str], env: &[(&str, &str)]) -> std::process::Child;
}

/// Makes a job's first attempt wait after its first checkpoint until a signal comes
/// (`run-one`'s test mode; sbatch passes the environment on to the tasks).
const HOLD: (&str, &str) = ("JELLYBATCH_TEST_HOLD_FOR_SIGNAL", "1");

impl SlurmRun for Scratch {
    fn spawn_slurm_run_env(&self, extra: &[&str], env: &[(&str, &str)]) -> std::process::Child {
        Command::new(BIN)
            .arg("--db")
            .arg(self.db())
            .args([
                "run",
                "--executor",
                "slurm",
                "--jobs",
                "2",
                "--heartbeat",
                "0.5",
            ])
            .args(extra)
            .envs(env.iter().copied())
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap()
    }
}

/// The exported physics by job key (metrics and parameters, not costs or attempt counts).
fn physics(s: &Scratch) -> std::collections::BTreeMap<String, Vec<(String, String)>> {
    let text = s.ok(&["export", "--csv"]);
    let text = &text[..text.rfind('\n').map_or(text.len(), |i| i + 1)];
    let mut rdr = csv::Reader::from_reader(text.as_bytes());
    let header: Vec<String> = rdr.headers().unwrap().iter().map(String::from).collect();
    let key = header
        .iter()
        .position(|h| h == "key")
        .expect("a key column");
    let mut out = std::collections::BTreeMap::new();
    for r in rdr.records() {
        let r = r.unwrap();
        let cols = (0..header.len())
            .filter(|&i| header[i] != "attempts" && !header[i].starts_with("cost."))
            .map(|i| (header[i].clone(), r[i].to_string()))
            .collect();
        out.insert(r[key].to_string(), cols);
    }
    out
}

/// How long a supervisor may take to finish a test's jobs: minutes, not the seconds they
/// take on an idle host (a loaded CI machine, a busy cluster's queue).
const RUN_LIMIT: Duration = Duration::from_secs(900);

fn finish(child: std::process::Child) -> String {
    let out = wait_output(child, "run --executor slurm", RUN_LIMIT);
    let err = String::from_utf8_lossy(&out.stderr).into_owned();
    // Shown with --nocapture: the Slurm job ids the run saw.
    eprintln!("{err}");
    assert!(out.status.success(), "run --executor slurm: {err}");
    err
}

/// The submissions Slurm accepted and the tasks they held.
fn submissions(s: &Scratch) -> (i64, i64) {
    (
        s.query("SELECT COUNT(*) FROM slurm_submissions WHERE slurm_job_id IS NOT NULL"),
        s.query(
            "SELECT COALESCE(SUM(tasks), 0) FROM slurm_submissions WHERE slurm_job_id IS NOT NULL",
        ),
    )
}

fn tiny() -> String {
    std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("../studies/tiny.toml"))
        .unwrap()
}

#[test]
fn the_tiny_study_through_slurm_gives_a_local_runs_physics_bit_for_bit() {
    let _c = cluster();
    let local = Scratch::new("slurm", "tiny-local");
    let study = local.file("tiny.toml", &tiny());
    local.ok(&["submit", study.to_str().unwrap()]);
    local.ok(&["run", "--jobs", "2"]);
    let slurm = Scratch::new("slurm", "tiny-slurm");
    let study = slurm.file("tiny.toml", &tiny());
    slurm.ok(&["submit", study.to_str().unwrap()]);
    let err = finish(slurm.spawn_slurm_run(&[]));
    assert!(err.contains("submitted"), "{err}");
    let states = slurm.rows("SELECT state FROM jobs");
    assert_eq!(states.len(), 9);
    assert!(states.iter().all(|s| s == "succeeded"), "{states:?}");
    // Every attempt ran as a Slurm task, one per job, and each task was one attempt.
    let attempts: i64 = slurm.query("SELECT COUNT(*) FROM attempts");
    let in_slurm: i64 =
        slurm.query("SELECT COUNT(*) FROM attempts WHERE slurm_submission IS NOT NULL");
    assert_eq!((attempts, in_slurm), (9, 9));
    assert_eq!(submissions(&slurm).1, 9);
    assert_eq!(physics(&slurm), physics(&local));
    let status = slurm.ok(&["status"]);
    assert!(
        status.contains("tiny (ch3): 9 jobs: 9 succeeded"),
        "{status}"
    );
}

/// One ch. 3 job of about 15 s on one core, checkpointing every 0.5 s.
const LONG: &str = r#"
[study]
name = "long"
scene = "ch3"
checkpoint_seconds = 0.5

[base]
cells_per_length = 48
domain = [2, 2.5]

[[sub]]
name = "drive"
mode = "driven"
cycles = 1.5
[sub.sweep]
f = [1.0]
"#;

/// The Slurm task of an open attempt that runs and has checkpointed.
fn running_task(s: &Scratch) -> String {
    let mut task = String::new();
    wait_for(
        "a running task with a checkpoint",
        Duration::from_secs(300),
        || {
            let running = s.rows(
                "SELECT ss.slurm_job_id || '_' || a.slurm_index || ' ' || a.run_dir FROM attempts a
             JOIN slurm_submissions ss ON ss.id = a.slurm_submission
             WHERE a.outcome IS NULL AND a.slurm_state = 'RUNNING' AND ss.slurm_job_id IS NOT NULL
             ORDER BY a.id",
            );
            let checkpointed = running.iter().find_map(|r| {
                let (id, dir) = r.split_once(' ')?;
                std::fs::read_to_string(Path::new(dir).join("log.txt"))
                    .is_ok_and(|l| l.contains("checkpoint at step"))
                    .then(|| id.to_string())
            });
            checkpointed.map(|id| task = id).is_some()
        },
    );
    task
}

#[test]
fn a_task_cancelled_in_slurm_resumes_from_its_checkpoint_in_a_new_task() {
    let _c = cluster();
    let s = Scratch::new("slurm", "scancel");
    let study = s.file("long.toml", LONG);
    s.ok(&["submit", study.to_str().unwrap()]);
    // Held after its first checkpoint: still running when cancelled, on any host.
    let run = s.spawn_slurm_run_env(&[], &[HOLD]);
    let task = running_task(&s);
    let status = s.ok(&["status"]);
    assert!(
        status.contains(&format!("Slurm task {task} RUNNING")),
        "{status}"
    );
    let out = Command::new("scancel").arg(&task).output().unwrap();
    assert!(out.status.success());
    let err = finish(run);
    let outcomes = s.rows("SELECT outcome FROM attempts ORDER BY id");
    assert_eq!(outcomes, ["interrupted", "succeeded"], "{err}");
    let dir: String = s.query("SELECT run_dir FROM attempts LIMIT 1");
    let log = std::fs::read_to_string(Path::new(&dir).join("log.txt")).unwrap();
    assert!(
        log.contains("stopped by a signal") && log.contains("resumed at step"),
        "{log}"
    );
    // The job was submitted twice, once per attempt, never twice for one attempt.
    assert_eq!(submissions(&s), (2, 2));
    let local = Scratch::new("slurm", "scancel-local");
    let study = local.file("long.toml", LONG);
    local.ok(&["submit", study.to_str().unwrap()]);
    local.ok(&["run", "--jobs", "1"]);
    assert_eq!(physics(&s), physics(&local));
}

#[test]
fn cancel_ends_a_job_whose_task_runs_in_slurm_and_scancels_the_task() {
    let _c = cluster();
    let s = Scratch::new("slurm", "cancel");
    let study = s.file("long.toml", LONG);
    s.ok(&["submit", study.to_str().unwrap()]);
    let run = s.spawn_slurm_run_env(&[], &[HOLD]);
    let task = running_task(&s);
    let out = s.ok(&["cancel", "long"]);
    assert!(
        out.contains(&format!("cancelled Slurm tasks {task}")),
        "{out}"
    );
    let err = finish(run);
    assert_eq!(s.rows("SELECT state FROM jobs"), ["cancelled"], "{err}");
    assert_eq!(
        s.rows("SELECT outcome FROM attempts"),
        ["interrupted"],
        "{err}"
    );
    let queue = Command::new("squeue")
        .args(["-h", "-j", &task])
        .output()
        .unwrap();
    assert!(String::from_utf8_lossy(&queue.stdout).trim().is_empty());
}

/// Four ch. 3 jobs of 4-8 s each.
const FOUR: &str = r#"
[study]
name = "four"
scene = "ch3"
checkpoint_seconds = 0.5

[base]
cells_per_length = 40
domain = [2, 2.5]

[[sub]]
name = "drive"
mode = "driven"
cycles = 1
[sub.sweep]
f = [0.8, 1.0, 1.2, 1.4]
"#;

/// Tasks of this database's arrays that Slurm still holds.
fn in_queue(s: &Scratch) -> usize {
    let names = s.rows("SELECT job_name FROM slurm_submissions");
    if names.is_empty() {
        return 0;
    }
    let out = Command::new("squeue")
        .args([
            "-h",
            "-r",
            "-o",
            "%i",
            &format!("--name={}", names.join(",")),
        ])
        .output()
        .unwrap();
    String::from_utf8_lossy(&out.stdout).lines().count()
}

#[test]
fn a_killed_supervisor_is_followed_by_one_that_submits_nothing_twice() {
    let _c = cluster();
    let s = Scratch::new("slurm", "kill9");
    let study = s.file("four.toml", FOUR);
    s.ok(&["submit", study.to_str().unwrap()]);
    // Killed while its tasks run: the next supervisor follows them.
    let mut run = s.spawn_slurm_run(&[]);
    running_task(&s);
    run.kill().unwrap();
    run.wait().unwrap();
    let mut run = s.spawn_slurm_run(&[]);
    wait_for(
        "the second supervisor's own task",
        Duration::from_secs(300),
        || {
            let n: i64 =
                s.query("SELECT COUNT(*) FROM slurm_submissions WHERE slurm_job_id IS NOT NULL");
            n >= 2 && in_queue(&s) > 0
        },
    );
    run.kill().unwrap();
    let out = run.wait_with_output().unwrap();
    let second = String::from_utf8_lossy(&out.stderr).into_owned();
    assert!(second.contains("following Slurm task"), "{second}");
    // Killed again, and its tasks end while no supervisor runs: their results are taken.
    wait_for("the tasks to end", Duration::from_secs(300), || {
        in_queue(&s) == 0
    });
    let err = finish(s.spawn_slurm_run(&[]));
    assert!(err.contains("recovered Slurm task"), "{err}");
    let states = s.rows("SELECT state FROM jobs");
    assert!(states.iter().all(|x| x == "succeeded"), "{states:?}\n{err}");
    let attempts: i64 = s.query("SELECT COUNT(*) FROM attempts");
    let (_, tasks) = submissions(&s);
    // No job ran twice: one attempt per job, one task per attempt.
    assert_eq!(attempts, 4, "{second}\n{err}");
    assert_eq!(tasks, attempts, "{second}\n{err}");
    let local = Scratch::new("slurm", "kill9-local");
    let study = local.file("four.toml", FOUR);
    local.ok(&["submit", study.to_str().unwrap()]);
    local.ok(&["run", "--jobs", "2"]);
    assert_eq!(physics(&s), physics(&local));
}

/// One ch. 3 job of 5-15 s on one core, checkpointing every second.
const OVERTIME: &str = r#"
[study]
name = "overtime"
scene = "ch3"
checkpoint_seconds = 1

[base]
cells_per_length = 48
domain = [2, 2.5]

[[sub]]
name = "drive"
mode = "driven"
cycles = 1
[sub.sweep]
f = [1.0]
"#;

#[test]
fn a_task_past_its_time_limit_checkpoints_on_the_signal_and_finishes_in_a_later_task() {
    let _c = cluster();
    let s = Scratch::new("slurm", "overtime");
    let study = s.file("overtime.toml", OVERTIME);
    s.ok(&["submit", study.to_str().unwrap()]);
    // A one-minute limit whose warning comes 60 s ahead: at once, or as soon as Slurm's
    // clock looks (tens of seconds). The first attempt holds after its first checkpoint
    // until a signal comes, so on any host only that warning, passed on by the batch script
    // and checkpointed by run-one, can end its task: otherwise Slurm kills it at the limit
    // and it is lost, not interrupted.
    let err = finish(s.spawn_slurm_run_env(&["--time", "1", "--signal-seconds", "60"], &[HOLD]));
    let outcomes = s.rows("SELECT outcome FROM attempts ORDER BY id");
    assert!(outcomes.len() >= 2, "{outcomes:?}\n{err}");
    assert_eq!(outcomes.last().map(String::as_str), Some("succeeded"));
    assert!(
        outcomes[..outcomes.len() - 1]
            .iter()
            .all(|o| o == "interrupted"),
        "{outcomes:?}\n{err}"
    );
    let codes = s.rows("SELECT CAST(exit_code AS TEXT) FROM attempts ORDER BY id LIMIT 1");
    assert_eq!(codes, ["75"], "the first task exited as interrupted");
    let dir: String = s.query("SELECT run_dir FROM attempts LIMIT 1");
    let log = std::fs::read_to_string(Path::new(&dir).join("log.txt")).unwrap();
    let held = log
        .find("holding for a signal")
        .expect("the first attempt held");
    let stopped = log
        .find("stopped by a signal")
        .expect("it checkpointed on the signal");
    let resumed = log
        .find("resumed at step")
        .expect("a later attempt resumed");
    assert!(held < stopped && stopped < resumed, "{log}");
}

/// The `LONG` job, its tasks held by Slurm until they are released (`--hold`), failed
/// after two losses in a row without a checkpoint.
fn held() -> String {
    format!("{LONG}\n[slurm]\nmax_losses = 2\nsbatch_args = [\"--hold\"]\n")
}

/// The newest open attempt, once Slurm holds its task pending: (attempt id, task).
fn pending_task(s: &Scratch, after: i64) -> (i64, String) {
    let mut found = (0, String::new());
    wait_for("a pending task", Duration::from_secs(300), || {
        let t = s.rows(&format!(
            "SELECT a.id || ' ' || ss.slurm_job_id || '_' || a.slurm_index FROM attempts a
             JOIN slurm_submissions ss ON ss.id = a.slurm_submission
             WHERE a.id > {after} AND a.outcome IS NULL AND a.slurm_state = 'PENDING'
               AND ss.slurm_job_id IS NOT NULL"
        ));
        match t.first().and_then(|x| x.split_once(' ')) {
            Some((id, task)) => {
                found = (id.parse().unwrap(), task.to_string());
                true
            }
            None => false,
        }
    });
    found
}

fn scancel(task: &str, extra: &[&str]) {
    let out = Command::new("scancel")
        .args(extra)
        .arg(task)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

/// Cancels the attempt's task and waits until the supervisor concluded the attempt.
fn lose(s: &Scratch, attempt: i64, task: &str) -> String {
    scancel(task, &[]);
    let mut outcome = String::new();
    wait_for("the attempt to end", Duration::from_secs(300), || {
        let o = s.rows(&format!(
            "SELECT outcome FROM attempts WHERE id = {attempt} AND outcome IS NOT NULL"
        ));
        o.first().map(|x| outcome = x.clone()).is_some()
    });
    outcome
}

#[test]
fn a_job_whose_tasks_are_lost_again_and_again_before_a_checkpoint_ends_failed() {
    let _c = cluster();
    let s = Scratch::new("slurm", "losses");
    let study = s.file("held.toml", &held());
    s.ok(&["submit", study.to_str().unwrap()]);
    let run = s.spawn_slurm_run_env(&[], &[HOLD]);
    // A loss: cancelled while pending, no checkpoint.
    let (a1, t1) = pending_task(&s, 0);
    assert_eq!(lose(&s, a1, &t1), "lost");
    // Progress between losses: released, checkpointed, interrupted.
    let (a2, t2) = pending_task(&s, a1);
    let out = Command::new("scontrol")
        .args(["release", &t2])
        .output()
        .unwrap();
    assert!(out.status.success());
    assert_eq!(running_task(&s), t2);
    assert_eq!(lose(&s, a2, &t2), "interrupted");
    // Two losses in a row without a checkpoint: the second ends the job.
    let (a3, t3) = pending_task(&s, a2);
    assert_eq!(lose(&s, a3, &t3), "lost");
    let state = s.rows("SELECT state FROM jobs");
    assert!(state == ["queued"] || state == ["running"], "{state:?}");
    let (a4, t4) = pending_task(&s, a3);
    assert_eq!(lose(&s, a4, &t4), "lost");
    let out = wait_output(run, "run --executor slurm", RUN_LIMIT);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(3), "{err}");
    assert_eq!(
        s.rows("SELECT outcome FROM attempts ORDER BY id"),
        ["lost", "interrupted", "lost", "lost"]
    );
    assert_eq!(s.rows("SELECT state FROM jobs"), ["failed"]);
    let reason: String = s.query("SELECT reason FROM jobs");
    assert!(
        reason.contains("Slurm lost its task 2 times in a row before it could checkpoint"),
        "{reason}"
    );
    assert_eq!(in_queue(&s), 0);
}

/// `n` ch. 3 jobs whose tasks Slurm holds until they are released.
fn many_held(n: usize) -> String {
    let fs: Vec<String> = (0..n)
        .map(|i| format!("{}", 0.5 + 0.01 * i as f64))
        .collect();
    format!(
        "[study]\nname = \"many\"\nscene = \"ch3\"\n[base]\ncells_per_length = 24\n\
         domain = [2, 2.5]\n[[sub]]\nname = \"drive\"\nmode = \"driven\"\ncycles = 1\n\
         [sub.sweep]\nf = [{}]\n[slurm]\nsbatch_args = [\"--hold\"]\n",
        fs.join(", ")
    )
}

#[test]
fn a_restarted_supervisor_asks_squeue_once_for_all_the_tasks_it_follows() {
    let _c = cluster();
    let s = Scratch::new("slurm", "adopt");
    let n = 40;
    let study = s.file("many.toml", &many_held(n));
    s.ok(&["submit", study.to_str().unwrap()]);
    let count = format!("{n}");
    // A supervisor that submits all of them at once.
    let spawn = |heartbeat: &str, path: &str| {
        Command::new(BIN)
            .arg("--db")
            .arg(s.db())
            .args(["run", "--executor", "slurm", "--jobs", &count])
            .args(["--heartbeat", heartbeat])
            .env("PATH", path)
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap()
    };
    let mut run = spawn("0.5", &std::env::var("PATH").unwrap());
    wait_for("every task pending", Duration::from_secs(300), || {
        s.query::<i64>("SELECT COUNT(*) FROM attempts WHERE slurm_state = 'PENDING'") == n as i64
    });
    run.kill().unwrap();
    run.wait().unwrap();
    // The next supervisor, with squeue counting its calls.
    let shim = s.0.join("shim");
    std::fs::create_dir_all(&shim).unwrap();
    let calls = s.0.join("squeue.calls");
    let real =
        String::from_utf8(Command::new("which").arg("squeue").output().unwrap().stdout).unwrap();
    s.file(
        "shim/squeue",
        &format!(
            "#!/bin/sh\necho call >> '{}'\nexec '{}' \"$@\"\n",
            calls.display(),
            real.trim()
        ),
    );
    Command::new("chmod")
        .arg("+x")
        .arg(shim.join("squeue"))
        .status()
        .unwrap();
    let path = format!("{}:{}", shim.display(), std::env::var("PATH").unwrap());
    let mut run = spawn("3600", &path);
    wait_for("every attempt followed", Duration::from_secs(300), || {
        s.query::<i64>("SELECT COUNT(*) FROM events WHERE kind = 'adopted'") == n as i64
    });
    let asked = std::fs::read_to_string(&calls).unwrap().lines().count();
    run.kill().unwrap();
    run.wait().unwrap();
    let array: String = s.query("SELECT slurm_job_id FROM slurm_submissions LIMIT 1");
    scancel(&array, &[]);
    // Once to follow them all, and at most once more for the first heartbeat.
    assert!(
        (1..=2).contains(&asked),
        "{asked} squeue calls for {n} tasks"
    );
}

#[test]
fn with_the_slurm_executor_a_jobs_memory_is_checked_against_the_clusters_nodes() {
    let _c = cluster();
    let s = Scratch::new("slurm", "memory");
    let study = |n: u32| {
        s.file(
            &format!("big{n}.toml"),
            &format!(
                "[study]\nname = \"big{n}\"\nscene = \"ch4\"\n[base]\ncells_per_length = {n}\n\
                 [[sub]]\nname = \"swim\"\nmode = \"swim\"\ncycles = 1\n[sub.sweep]\nt_max = [2000]\n"
            ),
        )
    };
    let submit = |n: u32, extra: &[&str]| {
        let f = study(n);
        let mut args = vec!["submit"];
        args.extend_from_slice(extra);
        args.push(f.to_str().unwrap());
        let out = s.jb(&args);
        (
            out.status.code(),
            String::from_utf8_lossy(&out.stderr).into_owned(),
        )
    };
    // The cluster's node is configured with four times this machine's memory: grids 10 %
    // apart (memory ~ n^3) find one too big for this machine and small enough for the node.
    let mut n = 32;
    let too_big_here = loop {
        let (code, err) = submit(n, &[]);
        if code == Some(2) {
            assert!(err.contains("this machine has"), "{err}");
            break n;
        }
        assert_eq!(code, Some(0), "{err}");
        n = n * 11 / 10;
        assert!(n < 2000, "no grid is too big for this machine");
    };
    let (code, err) = submit(too_big_here, &["--executor", "slurm"]);
    assert_eq!(
        code,
        Some(0),
        "L/{too_big_here} fits the cluster's node: {err}"
    );
    let (code, err) = submit(
        too_big_here,
        &["--executor", "slurm", "--partition", "debug"],
    );
    assert_eq!(code, Some(0), "{err}");
    // Bigger still, it fits no node; and a partition that does not exist has no nodes.
    let mut n = too_big_here;
    loop {
        n = n * 11 / 10;
        let (code, err) = submit(n, &["--executor", "slurm"]);
        if code == Some(2) {
            assert!(err.contains("the largest Slurm node has"), "{err}");
            break;
        }
        assert!(n < 4000, "no grid is too big for the cluster");
    }
    let jobs = s.rows("SELECT key FROM jobs");
    let (code, err) = submit(
        too_big_here,
        &["--executor", "slurm", "--partition", "nope"],
    );
    assert_eq!(code, Some(2));
    assert!(
        err.contains("memory of Slurm's nodes") && err.contains("nope"),
        "{err}"
    );
    assert_eq!(
        s.rows("SELECT key FROM jobs"),
        jobs,
        "a refused submit changes nothing"
    );
}

#[test]
fn bad_slurm_settings_are_refused_before_anything_is_submitted() {
    let _c = cluster();
    let s = Scratch::new("slurm", "bad");
    for (table, key, needle) in [
        (
            "partition = \"two words\"",
            "slurm.partition",
            "not a Slurm name",
        ),
        ("cpus_per_task = 0", "slurm.cpus_per_task", "between 1 and"),
        ("time = \"1h\"", "slurm.time", "not a time limit"),
        ("mem = \"lots\"", "slurm.mem", "not an amount of memory"),
        (
            "sbatch_args = [\"--array=1-9\"]",
            "slurm.sbatch_args",
            "set by jellybatch",
        ),
        ("signal_seconds = 5", "slurm.signal_seconds", "between 60"),
        ("nodes = 3", "slurm.nodes", "unknown key"),
    ] {
        let text = format!("{}\n[slurm]\n{table}\n", tiny());
        let f = s.file("bad.toml", &text);
        let out = s.jb(&["submit", f.to_str().unwrap()]);
        assert_eq!(out.status.code(), Some(2), "{table}");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(
            err.contains("bad.toml:") && err.contains(key) && err.contains(needle),
            "{table}: {err}"
        );
        assert!(!s.db().exists() || s.rows("SELECT name FROM studies").is_empty());
    }
    // A study whose table names a partition the cluster lacks, and a flag that does.
    let text = format!("{}\n[slurm]\npartition = \"nope\"\n", tiny());
    let f = s.file("nope.toml", &text);
    s.ok(&["submit", f.to_str().unwrap()]);
    let dump = |s: &Scratch| {
        s.rows(
            "SELECT 'job ' || key || ' ' || state FROM jobs
             UNION ALL SELECT 'attempt ' || id FROM attempts
             UNION ALL SELECT 'worker ' || id FROM workers
             UNION ALL SELECT 'submission ' || id FROM slurm_submissions",
        )
    };
    let before = dump(&s);
    for flags in [vec![], vec!["--partition", "nowhere"]] {
        let mut args = vec!["run", "--executor", "slurm"];
        args.extend(flags.iter());
        let out = s.jb(&args);
        assert_eq!(out.status.code(), Some(2), "{args:?}");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains("invalid partition"), "{err}");
    }
    assert_eq!(dump(&s), before);
    let out = s.jb(&["run", "--executor", "slurm", "--time", "soon"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--time"));
    let out = s.jb(&["run", "--partition", "debug"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--executor slurm"));
    assert_eq!(dump(&s), before);
}
