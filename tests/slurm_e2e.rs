//! `jellybatch run --executor slurm` against a real Slurm: a one-node cluster on this
//! machine (`tests/slurm/start-cluster.sh` installs and starts it). A study through Slurm
//! gives a local run's physics bit for bit; a cancelled task, a killed supervisor and a
//! task past its time limit lose nothing and run no job twice; bad Slurm settings are
//! refused before anything is submitted.

mod common;

use common::{wait_for, Scratch, BIN};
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
    fn spawn_slurm_run(&self, extra: &[&str]) -> std::process::Child;
}

impl SlurmRun for Scratch {
    fn spawn_slurm_run(&self, extra: &[&str]) -> std::process::Child {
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

fn finish(child: std::process::Child) -> String {
    let out = child.wait_with_output().unwrap();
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

/// The Slurm task of the first open attempt, once it runs and has checkpointed.
fn running_task(s: &Scratch) -> String {
    let mut task = String::new();
    wait_for(
        "a running task with a checkpoint",
        Duration::from_secs(120),
        || {
            let t = s.rows(
                "SELECT ss.slurm_job_id || '_' || a.slurm_index FROM attempts a
             JOIN slurm_submissions ss ON ss.id = a.slurm_submission
             WHERE a.outcome IS NULL AND a.slurm_state = 'RUNNING' AND ss.slurm_job_id IS NOT NULL",
            );
            let logs = s.rows("SELECT run_dir FROM attempts WHERE outcome IS NULL");
            let checkpointed = logs.iter().any(|d| {
                std::fs::read_to_string(Path::new(d).join("log.txt"))
                    .is_ok_and(|l| l.contains("checkpoint at step"))
            });
            match t.first() {
                Some(id) if checkpointed => {
                    task = id.clone();
                    true
                }
                _ => false,
            }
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
    let run = s.spawn_slurm_run(&[]);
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
    let run = s.spawn_slurm_run(&[]);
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
        Duration::from_secs(120),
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
    wait_for("the tasks to end", Duration::from_secs(120), || {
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

/// One ch. 3 job of about 45 s on one core.
const OVERTIME: &str = r#"
[study]
name = "overtime"
scene = "ch3"
checkpoint_seconds = 5

[base]
cells_per_length = 64
domain = [2, 2.5]

[[sub]]
name = "drive"
mode = "driven"
cycles = 1.2
[sub.sweep]
f = [1.0]
"#;

#[test]
fn a_task_past_its_time_limit_checkpoints_on_the_signal_and_finishes_in_a_later_task() {
    let _c = cluster();
    let s = Scratch::new("slurm", "overtime");
    let study = s.file("overtime.toml", OVERTIME);
    s.ok(&["submit", study.to_str().unwrap()]);
    // A one-minute limit, warned 30 s ahead (Slurm sends the warning up to ~30 s late).
    let err = finish(s.spawn_slurm_run(&["--time", "1", "--signal-seconds", "60"]));
    let outcomes = s.rows("SELECT outcome FROM attempts ORDER BY id");
    assert!(outcomes.len() >= 2, "{outcomes:?}\n{err}");
    assert_eq!(outcomes.last().map(String::as_str), Some("succeeded"));
    assert!(
        outcomes[..outcomes.len() - 1]
            .iter()
            .all(|o| o == "interrupted"),
        "{outcomes:?}"
    );
    let dir: String = s.query("SELECT run_dir FROM attempts LIMIT 1");
    let log = std::fs::read_to_string(Path::new(&dir).join("log.txt")).unwrap();
    assert!(log.contains("resumed at step"), "{log}");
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
