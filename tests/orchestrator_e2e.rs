//! End-to-end tests of the study runner: submit, plan, run with 2 jobs, `kill -9` and
//! Ctrl-C in the middle, resume, concurrent readers and writers, malformed study files,
//! diverged jobs, export and report. Each uses tiny ch. 3 jobs that run in seconds.
//!
//! A test that interrupts a job holds it first (SIGSTOP, once it has checkpointed:
//! [`Scratch::hold_attempts`]), so that the job is certainly still running when the
//! interrupt comes, on a fast host as on a slow or loaded one.

mod common;

use common::{checkpointed, ended, signal_pending, wait_for, wait_output, Held, Scratch, BIN};
use orchestrator::db::Db;
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::Duration;

/// The bound on every wait for a run: generous, so that only a hang reaches it.
const LIMIT: Duration = Duration::from_secs(300);

trait Runs {
    fn spawn_run(&self, jobs: usize) -> std::process::Child;
    fn spawn_run_with(&self, jobs: usize, extra: &[&str]) -> std::process::Child;
}

impl Runs for Scratch {
    fn spawn_run(&self, jobs: usize) -> std::process::Child {
        self.spawn_run_with(jobs, &[])
    }
    fn spawn_run_with(&self, jobs: usize, extra: &[&str]) -> std::process::Child {
        use std::os::unix::process::CommandExt;
        Command::new(BIN)
            .arg("--db")
            .arg(self.db())
            .args(["run", "--jobs", &jobs.to_string(), "--heartbeat", "0.2"])
            .args(extra)
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .process_group(0)
            .spawn()
            .unwrap()
    }
}

/// Four ch. 3 jobs of under a second to a few seconds each at h = L/32, with a checkpoint
/// every 0.1 s of wall time (so that each checkpoints on a fast host), one of them waiting
/// for another's result.
const STUDY: &str = r#"
[study]
name = "e2e"
scene = "ch3"
checkpoint_seconds = 0.1

[base]
cells_per_length = 32
domain = [2, 2.5]

[[sub]]
name = "fv"
mode = "free-vibration"
cycles = 0.6
[sub.sweep]
kb_scale = [1.0, 2.0]

[[sub]]
name = "drive"
mode = "driven"
cycles = 1
[sub.sweep]
f = [2.0, { result_of = "fv", metric = "vibration.half_period_frequency", where = { kb_scale = 2.0 } }]
"#;

/// Export without the columns that legitimately differ between an interrupted and an
/// uninterrupted run: attempt counts and wall-clock costs.
fn physics_csv(s: &Scratch) -> Vec<Vec<String>> {
    let text = s.ok(&["export", "--csv"]);
    let mut rdr = csv::Reader::from_reader(text.as_bytes());
    let header: Vec<String> = rdr.headers().unwrap().iter().map(String::from).collect();
    let keep: Vec<usize> = (0..header.len())
        .filter(|&i| header[i] != "attempts" && !header[i].starts_with("cost."))
        .collect();
    let mut rows = vec![keep.iter().map(|&i| header[i].clone()).collect::<Vec<_>>()];
    for r in rdr.records() {
        let r = r.unwrap();
        rows.push(keep.iter().map(|&i| r[i].to_string()).collect());
    }
    rows
}

fn children_of(pid: u32) -> Vec<i32> {
    let mut out = Vec::new();
    for e in std::fs::read_dir("/proc").unwrap().flatten() {
        let Ok(p) = e.file_name().to_string_lossy().parse::<i32>() else {
            continue;
        };
        if let Ok(stat) = std::fs::read_to_string(format!("/proc/{p}/stat")) {
            if let Some(rest) = stat.rfind(')').map(|i| &stat[i + 2..]) {
                if rest.split_whitespace().nth(1) == Some(&pid.to_string()) {
                    out.push(p);
                }
            }
        }
    }
    out
}

fn kill(pid: i32, sig: i32) {
    unsafe {
        libc::kill(pid, sig);
    }
}

/// Holds one running attempt of `run` that has written a checkpoint.
fn hold_checkpointed(s: &Scratch, run: &std::process::Child) -> Held {
    s.hold_attempts(
        run.id(),
        1,
        "a running job with a checkpoint",
        LIMIT,
        checkpointed,
    )
}

/// Waits until the supervisor has passed the stop signal on to every held child (it waits,
/// undelivered, at the stopped child).
fn wait_for_sigterm_at(held: &Held) {
    wait_for("the supervisor's SIGTERM at the held jobs", LIMIT, || {
        held.pids()
            .iter()
            .all(|&p| signal_pending(p, libc::SIGTERM))
    });
}

fn succeeded_attempts(s: &Scratch) -> Vec<(String, usize)> {
    let db = Db::open_read_only(&s.db()).unwrap();
    db.jobs_of("e2e")
        .unwrap()
        .iter()
        .map(|j| {
            let n = db
                .attempts_of(j.id)
                .unwrap()
                .iter()
                .filter(|a| a.1.as_deref() == Some("succeeded"))
                .count();
            (j.state.clone(), n)
        })
        .collect()
}

/// The outcome of attempt `id`.
fn outcome(s: &Scratch, id: i64) -> Option<String> {
    s.query(&format!("SELECT outcome FROM attempts WHERE id = {id}"))
}

fn reference_run() -> Vec<Vec<String>> {
    let s = Scratch::new("e2e", "reference");
    let f = s.file("e2e.toml", STUDY);
    s.ok(&["submit", f.to_str().unwrap()]);
    s.ok(&["run", "--jobs", "2"]);
    physics_csv(&s)
}

#[test]
fn submitting_twice_adds_nothing_and_plan_matches_submit() {
    let s = Scratch::new("e2e", "submit");
    let f = s.file("e2e.toml", STUDY);
    let plan: serde_json::Value =
        serde_json::from_str(&s.ok(&["plan", f.to_str().unwrap(), "--json"])).unwrap();
    assert!(!s.db().exists(), "plan must not create the database");
    let first = s.ok(&["submit", f.to_str().unwrap()]);
    let second = s.ok(&["submit", f.to_str().unwrap()]);
    assert!(first.contains("4 jobs (4 new"), "{first}");
    assert!(second.contains("4 jobs (0 new, 4 already"), "{second}");
    let db = Db::open_read_only(&s.db()).unwrap();
    let jobs = db.jobs_of("e2e").unwrap();
    let mut planned: Vec<String> = plan["jobs"]
        .as_array()
        .unwrap()
        .iter()
        .map(|j| j["key"].as_str().unwrap().to_string())
        .collect();
    let mut stored: Vec<String> = jobs.iter().map(|j| j.key.clone()).collect();
    planned.sort();
    stored.sort();
    assert_eq!(planned, stored);
    // The dependent job waits for the free-vibration result.
    assert_eq!(jobs.iter().filter(|j| j.state == "blocked").count(), 1);
    assert_eq!(db.counts().unwrap().iter().map(|c| c.1).sum::<i64>(), 4);
}

#[test]
fn kill_9_of_everything_mid_job_then_resume_gives_the_same_numbers() {
    let reference = reference_run();
    let s = Scratch::new("e2e", "kill9");
    let f = s.file("e2e.toml", STUDY);
    s.ok(&["submit", f.to_str().unwrap()]);
    let mut run = s.spawn_run(2);
    // A job that has checkpointed, held so that it cannot finish before the kill.
    let held = hold_checkpointed(&s, &run);
    let (attempt, _, held_dir) = held.attempts[0].clone();
    let kids = children_of(run.id());
    assert!(!kids.is_empty(), "the supervisor runs child processes");
    // Everything at once, as a power cut would: the supervisor's group and each child's.
    kill(-(run.id() as i32), libc::SIGKILL);
    for k in &kids {
        kill(-*k, libc::SIGKILL);
    }
    run.wait().unwrap();
    drop(held);
    wait_for("the killed jobs to end", LIMIT, || {
        kids.iter().all(|&k| ended(k))
    });
    let mid = Db::open_read_only(&s.db()).unwrap().jobs_of("e2e").unwrap();
    assert!(mid.iter().any(|j| j.state == "running"), "killed mid-job");
    assert_eq!(
        outcome(&s, attempt),
        None,
        "the held job was killed mid-job"
    );
    let out = s.jb(&["run", "--jobs", "2"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let log = String::from_utf8_lossy(&out.stderr);
    assert!(log.contains("recovered attempt"), "{log}");
    for (state, n) in succeeded_attempts(&s) {
        assert_eq!((state.as_str(), n), ("succeeded", 1));
    }
    // At least one job resumed from a checkpoint rather than starting over, and its
    // progress file says where the last attempt started (the ETA correction uses it).
    let dirs: Vec<std::path::PathBuf> = std::fs::read_dir(s.0.join("results/runs"))
        .unwrap()
        .flatten()
        .flat_map(|d| std::fs::read_dir(d.path()).unwrap().flatten())
        .map(|d| d.path())
        .collect();
    let log_of = |d: &std::path::PathBuf| std::fs::read_to_string(d.join("log.txt")).unwrap();
    let resumed: Vec<&std::path::PathBuf> = dirs
        .iter()
        .filter(|d| log_of(d).contains("resumed at step"))
        .collect();
    assert!(
        !resumed.is_empty(),
        "{:?}",
        dirs.iter().map(log_of).collect::<Vec<_>>()
    );
    assert!(resumed.contains(&&held_dir), "{}", log_of(&held_dir));
    for d in resumed {
        let p: serde_json::Value =
            serde_json::from_slice(&std::fs::read(d.join("progress.json")).unwrap()).unwrap();
        let (start, fraction) = (
            p["start"].as_f64().unwrap(),
            p["fraction"].as_f64().unwrap(),
        );
        assert!(start > 0.0 && start < 1.0 && fraction == 1.0, "{p}");
    }
    assert_eq!(physics_csv(&s), reference);
}

#[test]
fn ctrl_c_checkpoints_and_records_interrupted_then_resume_completes() {
    let reference = reference_run();
    let s = Scratch::new("e2e", "sigint");
    let f = s.file("e2e.toml", STUDY);
    s.ok(&["submit", f.to_str().unwrap()]);
    let run = s.spawn_run(2);
    // A job that has checkpointed, held until the supervisor has asked it to stop.
    let held = hold_checkpointed(&s, &run);
    let (attempt, _, held_dir) = held.attempts[0].clone();
    kill(run.id() as i32, libc::SIGINT);
    wait_for_sigterm_at(&held);
    held.release();
    let out = wait_output(run, "the interrupted run", LIMIT);
    assert_eq!(
        out.status.code(),
        Some(130),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let db = Db::open_read_only(&s.db()).unwrap();
    let jobs = db.jobs_of("e2e").unwrap();
    assert!(
        jobs.iter().all(|j| j.state != "running"),
        "no job left RUNNING"
    );
    let interrupted: usize = jobs
        .iter()
        .map(|j| {
            db.attempts_of(j.id)
                .unwrap()
                .iter()
                .filter(|a| a.1.as_deref() == Some("interrupted"))
                .count()
        })
        .sum();
    assert!(interrupted >= 1);
    // The held job checkpointed on the signal and was recorded interrupted.
    assert_eq!(outcome(&s, attempt).as_deref(), Some("interrupted"));
    let log = common::attempt_log(&held_dir);
    assert!(
        log.contains("stopped by a signal; checkpoint at step"),
        "{log}"
    );
    assert!(
        jobs.iter().all(|j| j.heartbeat_age.is_none()),
        "no open attempts"
    );
    s.ok(&["run", "--jobs", "2"]);
    for (state, n) in succeeded_attempts(&s) {
        assert_eq!((state.as_str(), n), ("succeeded", 1));
    }
    assert_eq!(physics_csv(&s), reference);
    // The CPU an interrupted attempt spent reaching its checkpoint is carried into the
    // job's total; a job that ran in one attempt has total = its attempt's CPU.
    let text = s.ok(&["export", "--csv"]);
    let mut rdr = csv::Reader::from_reader(text.as_bytes());
    let header: Vec<String> = rdr.headers().unwrap().iter().map(String::from).collect();
    let col = |name: &str| header.iter().position(|h| h == name).expect(name);
    let (attempt_cpu, total_cpu, attempts) = (
        col("cost.cpu_seconds"),
        col("cost.cpu_seconds_total"),
        col("attempts"),
    );
    let mut carried = 0;
    for r in rdr.records() {
        let r = r.unwrap();
        let (a, t): (f64, f64) = (
            r[attempt_cpu].parse().unwrap(),
            r[total_cpu].parse().unwrap(),
        );
        if r[attempts].parse::<usize>().unwrap() > 1 {
            // (A job stopped before its first checkpoint has nothing to carry.)
            assert!(t >= a, "{t} vs {a}");
            carried += usize::from(t > a);
        } else {
            assert_eq!(t, a);
        }
    }
    assert!(carried >= 1, "at least the interrupted job was resumed");
}

#[test]
fn status_and_submit_while_running_never_hit_a_locked_database() {
    let s = Scratch::new("e2e", "busy");
    let f = s.file("e2e.toml", STUDY);
    let other = s.file(
        "other.toml",
        &STUDY
            .replace("name = \"e2e\"", "name = \"other\"")
            .replace("kb_scale = [1.0, 2.0]", "kb_scale = [2.0, 4.0]"),
    );
    s.ok(&["submit", f.to_str().unwrap()]);
    let mut run = s.spawn_run(2);
    let reads = std::cell::Cell::new(0);
    let read_all = || {
        for args in [
            vec!["status"],
            vec!["status", "--json"],
            vec!["export", "--csv"],
        ] {
            let out = s.jb(&args);
            let err = String::from_utf8_lossy(&out.stderr);
            assert!(
                out.status.success() && !err.contains("locked"),
                "{args:?}: {err}"
            );
            reads.set(reads.get() + 1);
        }
    };
    // While a job is held the supervisor cannot end, and writes its heartbeat every 0.2 s:
    // two rounds of reads and a submit certainly meet a running supervisor.
    let held = s.hold_attempts(run.id(), 1, "a running job", LIMIT, |_| true);
    read_all();
    s.ok(&["submit", other.to_str().unwrap()]);
    read_all();
    assert!(run.try_wait().unwrap().is_none(), "the run is still going");
    held.release();
    // Then on while it claims, finishes and records jobs, until it ends.
    let t0 = std::time::Instant::now();
    while run.try_wait().unwrap().is_none() {
        assert!(t0.elapsed() < LIMIT, "the run did not end");
        read_all();
        std::thread::sleep(Duration::from_millis(100));
    }
    let out = wait_output(run, "the run", LIMIT);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(!String::from_utf8_lossy(&out.stderr).contains("locked"));
    // The supervisor picked up the study submitted while it ran, or left it queued.
    let db = Db::open_read_only(&s.db()).unwrap();
    assert_eq!(db.jobs_of("other").unwrap().len(), 4);
    assert!(reads.get() >= 6);
}

#[test]
fn malformed_study_files_are_rejected_with_file_line_and_key_and_change_nothing() {
    let s = Scratch::new("e2e", "malformed");
    let good = s.file("good.toml", STUDY);
    s.ok(&["submit", good.to_str().unwrap()]);
    let before = s.ok(&["export", "--csv"]);
    let db_bytes = std::fs::read(s.db()).unwrap();
    // (replace what, with what, the key the message must name, a phrase of the reason)
    let cases: &[(&str, &str, &str, &str)] = &[
        (
            "cells_per_length = 32",
            "cells_per_lenght = 32",
            "base.cells_per_lenght",
            "unknown parameter",
        ),
        (
            "[base]",
            "[base]\nmu_scale = -2.0",
            "base.mu_scale",
            "must be positive",
        ),
        (
            "kb_scale = [1.0, 2.0]",
            "kb_scale = []",
            "sweep.kb_scale",
            "empty",
        ),
        (
            "kb_scale = [1.0, 2.0]",
            "kb_scale = [\"stiff\"]",
            "kb_scale",
            "invalid type",
        ),
        (
            "result_of = \"fv\"",
            "result_of = \"nope\"",
            "sweep.f",
            "does not exist",
        ),
        (
            "metric = \"vibration.half_period_frequency\"",
            "metric = \"speed\"",
            "sweep.f",
            "does not report",
        ),
        (
            "where = { kb_scale = 2.0 }",
            "where = { kb_scale = 3.0 }",
            "sweep.f",
            "no job",
        ),
        (
            "where = { kb_scale = 2.0 }",
            "where = { }",
            "sweep.f",
            "2 jobs",
        ),
        (
            "mode = \"driven\"",
            "mode = \"swim\"",
            "mode",
            "unknown mode",
        ),
        (
            "scene = \"ch3\"",
            "scene = \"ch9\"",
            "study.scene",
            "unknown scene",
        ),
        ("cycles = 1\n", "cycles = -1\n", "cycles", "positive"),
        (
            "cycles = 1\n",
            "cycles = \"long\"\n",
            "cycles",
            "invalid type",
        ),
        (
            "checkpoint_seconds = 0.1",
            "checkpoint_secs = 0.1",
            "checkpoint_secs",
            "unknown field",
        ),
        (
            "kb_scale = [1.0, 2.0]",
            "kb_scale = { start = 1, stop = 0, step = 1 }",
            "sweep.kb_scale",
            "stop >= start",
        ),
        (
            "name = \"drive\"",
            "name = \"fv\"",
            "sub.name",
            "defined twice",
        ),
        (
            "[sub.sweep]\nf",
            "combine = \"zap\"\n[sub.sweep]\nf",
            "combine",
            "grid",
        ),
        (
            "name = \"e2e\"",
            "name = \"e2e\"\nname = \"again\"",
            "name",
            "duplicate",
        ),
        (
            "cells_per_length = 32",
            "cells_per_length = 32 32",
            "cells_per_length",
            "",
        ),
    ];
    for (i, (from, to, key, phrase)) in cases.iter().enumerate() {
        assert!(STUDY.contains(from), "case {i}: `{from}` not in the study");
        let text = STUDY.replacen(from, to, 1);
        let path = s.file(&format!("bad{i}.toml"), &text);
        let out = s.jb(&["submit", path.to_str().unwrap()]);
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "case {i}: {err}");
        let prefix = format!("{}:", path.display());
        assert!(err.contains(&prefix), "case {i}: no file name in: {err}");
        let line_no = err[err.find(&prefix).unwrap() + prefix.len()..]
            .split(':')
            .next()
            .unwrap()
            .parse::<usize>();
        assert!(
            line_no.is_ok_and(|l| l > 0),
            "case {i}: no line number in: {err}"
        );
        assert!(
            err.contains(key),
            "case {i}: key `{key}` not named in: {err}"
        );
        assert!(err.contains(phrase), "case {i}: `{phrase}` not in: {err}");
        // plan rejects it the same way.
        assert_eq!(
            s.jb(&["plan", path.to_str().unwrap()]).status.code(),
            Some(2)
        );
    }
    assert_eq!(s.ok(&["export", "--csv"]), before);
    assert_eq!(
        std::fs::read(s.db()).unwrap(),
        db_bytes,
        "database file unchanged"
    );
    // A bad file among good ones: nothing of the good one is written either.
    let fresh = Scratch::new("e2e", "malformed-fresh");
    let good2 = fresh.file("good.toml", STUDY);
    let bad = fresh.file(
        "bad.toml",
        &STUDY.replace("kb_scale = [1.0, 2.0]", "kb_scale = []"),
    );
    let out = fresh.jb(&["submit", good2.to_str().unwrap(), bad.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(2));
    assert!(!fresh.db().exists());
}

#[test]
fn a_diverged_job_is_recorded_with_its_reason_and_the_rest_run() {
    let s = Scratch::new("e2e", "diverge");
    let text = r#"
[study]
name = "e2e"
scene = "ch3"
retry_diverged = 2

[base]
cells_per_length = 16
domain = [2, 2.5]

[[sub]]
name = "dt"
mode = "free-vibration"
cycles = 2
[sub.sweep]
dt_fraction = [1.0, 40.0]
"#;
    let f = s.file("d.toml", text);
    s.ok(&["submit", f.to_str().unwrap()]);
    let out = s.jb(&["run", "--jobs", "2"]);
    // Exit 3: a job it ran did not succeed.
    assert_eq!(
        out.status.code(),
        Some(3),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let db = Db::open_read_only(&s.db()).unwrap();
    let jobs = db.jobs_of("e2e").unwrap();
    let by = |x: f64| {
        jobs.iter()
            .find(|j| j.spec.params["dt_fraction"].as_f64() == Some(x))
            .unwrap()
    };
    assert_eq!(by(1.0).state, "succeeded");
    let bad = by(40.0);
    assert_eq!(bad.state, "diverged");
    let reason = bad.reason.clone().unwrap_or_default();
    assert!(
        reason.contains("CFL") || reason.contains("non-finite"),
        "{reason}"
    );
    // Two retries, each at half the step: the job's cost is that of its last attempt's
    // step count, four times the submitted estimate.
    let conn = rusqlite::Connection::open(s.db()).unwrap();
    let (submitted, dt_factor, attempts): (f64, f64, i64) = conn
        .query_row(
            "SELECT cost_estimate, dt_factor, (SELECT COUNT(*) FROM attempts WHERE job_id = ?1)
             FROM jobs WHERE id = ?1",
            [bad.id],
            |r| Ok((r.get(0)?, r.get(1)?, r.get(2)?)),
        )
        .unwrap();
    assert_eq!((dt_factor, attempts), (0.25, 3));
    assert!(submitted > 0.0 && (bad.cost_estimate - 4.0 * submitted).abs() < 1e-9 * submitted);
    let status = s.ok(&["status"]);
    assert!(
        status.contains("diverged") && status.contains(&reason),
        "{status}"
    );
    // Exported as diverged with its reason and no metrics.
    let csv = s.ok(&["export", "--csv"]);
    let mut rdr = csv::Reader::from_reader(csv.as_bytes());
    let header = rdr.headers().unwrap().clone();
    let col = header
        .iter()
        .position(|h| h == "vibration.natural_frequency")
        .unwrap();
    for r in rdr.records() {
        let r = r.unwrap();
        if &r[3] == "diverged" {
            assert_eq!(&r[4], reason.as_str());
            assert_eq!(&r[col], "");
        } else {
            assert!(r[col].parse::<f64>().unwrap() > 0.0);
        }
    }
    // A manual retry runs the job afresh (at the submitted step, with its retries), not
    // the result its last attempt left in the run directory.
    let bad_key = bad.key.clone();
    assert!(s.ok(&["retry", "e2e"]).contains("re-queued 1 jobs"));
    let out = s.jb(&["run", "--jobs", "1"]);
    assert_eq!(
        out.status.code(),
        Some(3),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let attempts: i64 = conn
        .query_row(
            "SELECT COUNT(*) FROM attempts WHERE job_id = ?1",
            [bad.id],
            |r| r.get(0),
        )
        .unwrap();
    assert_eq!(attempts, 6, "three more attempts, each a run");
    let log = std::fs::read_to_string(db.run_dir(&bad_key).join("log.txt")).unwrap();
    assert!(!log.contains("already present"), "{log}");
    assert!(log.contains("attempt 6 of job"), "{log}");
}

#[test]
fn export_and_report_on_a_finished_study() {
    let s = Scratch::new("e2e", "report");
    let f = s.file("e2e.toml", STUDY);
    s.ok(&["submit", f.to_str().unwrap()]);
    s.ok(&["run", "--jobs", "2"]);
    let out_csv = s.0.join("out.csv");
    s.ok(&["export", "--csv", "-o", out_csv.to_str().unwrap()]);
    let text = std::fs::read_to_string(&out_csv).unwrap();
    // Its runs are too short to measure everything (0.6 cycles of free vibration give no
    // natural frequency, one driven cycle no Strouhal number): here the names are checked;
    // the fixture's 8-cycle free vibrations are checked with their values in
    // `a_database_from_before_the_layout_change…`.
    assert_eq!(
        plotted_metrics_exported(&text, &["driven"], false),
        ["driven"]
    );
    let mut rdr = csv::Reader::from_reader(text.as_bytes());
    let header: Vec<String> = rdr.headers().unwrap().iter().map(String::from).collect();
    assert_eq!(&header[..4], ["study", "sub", "key", "state"]);
    let f_col = header.iter().position(|h| h == "f").unwrap();
    let speed = header
        .iter()
        .position(|h| h == "window.mean_speed")
        .unwrap();
    assert!(f_col < speed, "parameters before metrics");
    let rows: Vec<csv::StringRecord> = rdr.records().map(|r| r.unwrap()).collect();
    assert_eq!(rows.len(), 4);
    // The dependent job ran at the measured frequency.
    let fv: f64 = rows
        .iter()
        .find(|r| {
            &r[1] == "fv" && r[header.iter().position(|h| h == "kb_scale").unwrap()] == *"2.0"
        })
        .map(|r| {
            r[header
                .iter()
                .position(|h| h == "vibration.half_period_frequency")
                .unwrap()]
            .parse()
            .unwrap()
        })
        .unwrap();
    assert!(rows
        .iter()
        .any(|r| &r[1] == "drive" && r[f_col].parse::<f64>().unwrap() == fv));
    let reports = s.0.join("reports");
    let stdout = s.ok(&["report", "e2e", "--out", reports.to_str().unwrap()]);
    assert!(
        stdout.contains("natural_frequency") || stdout.contains("mean_speed"),
        "{stdout}"
    );
    let png = reports.join("e2e-drive.png");
    let bytes = std::fs::read(&png).unwrap_or_else(|e| panic!("{}: {e}\n{stdout}", png.display()));
    assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n");
    assert!(bytes.len() > 5000);
    assert!(reports.join("e2e-drive.svg").exists());
    assert!(Path::new(&reports.join("e2e-fv.png")).exists() || stdout.contains("fv"));
}

#[test]
fn a_second_ctrl_c_stops_at_once_and_still_leaves_nothing_running() {
    let s = Scratch::new("e2e", "sigint2");
    let f = s.file("e2e.toml", STUDY);
    s.ok(&["submit", f.to_str().unwrap()]);
    // An hour's grace: the run can end within the bound below only by killing its jobs.
    let run = s.spawn_run_with(2, &["--grace", "3600"]);
    // A job held so that it cannot checkpoint and stop on the first Ctrl-C.
    let held = s.hold_attempts(run.id(), 1, "a running job", LIMIT, |_| true);
    let (attempt, _, held_dir) = held.attempts[0].clone();
    kill(run.id() as i32, libc::SIGINT);
    // The first was taken (it asked the jobs to stop) before the second is sent.
    wait_for_sigterm_at(&held);
    kill(run.id() as i32, libc::SIGINT);
    let out = wait_output(run, "the run after a second Ctrl-C", LIMIT);
    assert_eq!(
        out.status.code(),
        Some(130),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    // The held job was killed, not left to checkpoint, and recorded interrupted.
    assert!(held.pids().iter().all(|&p| ended(p)));
    assert_eq!(outcome(&s, attempt).as_deref(), Some("interrupted"));
    let log = common::attempt_log(&held_dir);
    assert!(!log.contains("stopped by a signal"), "{log}");
    drop(held);
    let db = Db::open_read_only(&s.db()).unwrap();
    let jobs = db.jobs_of("e2e").unwrap();
    assert!(jobs
        .iter()
        .all(|j| j.state != "running" && j.heartbeat_age.is_none()));
    s.ok(&["run", "--jobs", "2"]);
    for (state, n) in succeeded_attempts(&s) {
        assert_eq!((state.as_str(), n), ("succeeded", 1));
    }
}

#[test]
fn a_3d_bell_study_runs_checkpoints_and_exports() {
    let s = Scratch::new("e2e", "bell3d");
    let text = r#"
[study]
name = "bell"
scene = "ch4"
checkpoint_seconds = 0.5

[base]
cells_per_length = 8
domain = [2, 2, 2.5]
center = [1, 1, 1]

[[sub]]
name = "tension"
mode = "swim"
cycles = 1
[sub.sweep]
tension_scale = [0.05, 0.1]

[[sub]]
name = "adaptive"
mode = "swim"
cycles = 1
set = { tension_scale = 0.1, adaptive_dt = true, dt_fraction = 0.8 }
"#;
    let f = s.file("bell.toml", text);
    s.ok(&["submit", f.to_str().unwrap()]);
    let bad = s.file(
        "bad.toml",
        &text
            .replace("cycles = 1", "cycles = 1.5")
            .replace("name = \"bell\"", "name = \"half\""),
    );
    // Half cycles of a 3D bell are refused at submit, where the file says so.
    let out = s.jb(&["submit", bad.to_str().unwrap()]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(
        err.contains("bad.toml:") && err.contains("cycles") && err.contains("whole cycles"),
        "{err}"
    );
    let out = s.jb(&["run", "--jobs", "2"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let csv = s.ok(&["export", "--csv", "bell"]);
    assert_eq!(plotted_metrics_exported(&csv, &["swim"], true), ["swim"]);
    let mut rdr = csv::Reader::from_reader(csv.as_bytes());
    let header = rdr.headers().unwrap().clone();
    let col = |name: &str| {
        header
            .iter()
            .position(|h| h == name)
            .unwrap_or_else(|| panic!("no column {name} in {csv}"))
    };
    let rows: Vec<csv::StringRecord> = rdr.records().map(|r| r.unwrap()).collect();
    assert_eq!(rows.len(), 3);
    let contraction = |r: &csv::StringRecord| r[col("cycle1.contraction")].parse::<f64>().unwrap();
    let of_sub = |sub: &str, ts: &str| {
        rows.iter()
            .find(|r| &r[col("sub")] == sub && &r[col("tension_scale")] == ts)
            .unwrap_or_else(|| panic!("no {sub} job at {ts} in {csv}"))
    };
    let (weak, strong) = (of_sub("tension", "0.05"), of_sub("tension", "0.1"));
    // More tension, more contraction.
    assert!(contraction(strong) > contraction(weak), "{csv}");
    // The adaptive step, set from a study file, moved with the bell and measured the same
    // contraction as the fixed step.
    let adaptive = of_sub("adaptive", "0.1");
    let num = |r: &csv::StringRecord, c: &str| r[col(c)].parse::<f64>().unwrap();
    assert!(num(adaptive, "dt_max") > num(adaptive, "dt_min"), "{csv}");
    let (a, b) = (contraction(adaptive), contraction(strong));
    assert!(
        (a / b - 1.0).abs() < 0.1,
        "contraction {a} adaptive, {b} fixed"
    );
    let studies = Db::open_read_only(&s.db()).unwrap().studies().unwrap();
    assert!(studies.iter().all(|st| st.name != "half"));
}

#[test]
fn a_ladder_a_stability_map_and_field_snapshots_run_end_to_end() {
    // Quick variants of issue 7's studies: a three-rung ladder of the free-vibration
    // frequency (h = L/16, L/24, L/36: one ratio, so a Richardson estimate) and a 2 × 2
    // stability map of the driven bell, in seconds.
    let s = Scratch::new("e2e", "ladder");
    let f = s.file(
        "ladder.toml",
        r#"
[study]
name = "lad"
scene = "ch3"
[base]
domain = [2.0, 2.5]
[[sub]]
name = "fv"
mode = "free-vibration"
cycles = 2
[sub.sweep]
cells_per_length = [16, 24, 36]
[[sub]]
name = "map"
mode = "driven"
cycles = 0.2
set = { cells_per_length = 16 }
[sub.sweep]
kb_scale = [1.0, 16.0]
dt_fraction = [1.0, 2.0]
[[ladder]]
sub = "fv"
by = "cells_per_length"
metrics = ["vibration.natural_frequency"]
tolerance = 0.5
[[stability]]
sub = "map"
x = "kb_scale"
"#,
    );
    s.ok(&["submit", f.to_str().unwrap()]);
    // The map's diverged jobs make the exit code 3.
    assert_eq!(s.jb(&["run", "--jobs", "2"]).status.code(), Some(3));
    let out = s.0.join("reports");
    let report = s.ok(&["report", "lad", "--out", out.to_str().unwrap()]);
    // The map: stable at the estimate, diverged (CFL, with its time) at twice it, at
    // both stiffnesses.
    for kb in ["1", "16"] {
        let line = report
            .lines()
            .find(|l| l.contains(&format!("kb_scale={kb} ")) && l.contains("largest stable"))
            .unwrap_or_else(|| panic!("no boundary line for k_b {kb}:\n{report}"));
        assert!(
            line.contains("largest stable      1") && line.contains("smallest diverged      2"),
            "{line}"
        );
    }
    assert!(
        report.contains("diverged: CFL exceeded at t = "),
        "{report}"
    );
    assert!(report.contains("Richardson: order"), "{report}");
    for stem in ["lad-ladder1-cells_per_length", "lad-stability1-kb_scale"] {
        assert!(out.join(format!("{stem}.png")).exists(), "{stem}.png");
        assert!(out.join(format!("{stem}.svg")).exists(), "{stem}.svg");
    }
    // With a 50 % tolerance a coarser rung qualifies, and recommend names it.
    let rec = s.ok(&["recommend", "lad"]);
    let line = rec
        .lines()
        .find(|l| l.contains("recommended: cells_per_length = "))
        .unwrap_or_else(|| panic!("{rec}"));
    assert!(!line.contains("= 36"), "{line}");
    // Every job saved snapshots; plot-field draws one.
    let db = Db::open_read_only(&s.db()).unwrap();
    let key = db.jobs_of("lad").unwrap()[0].key.clone();
    let plot = s.ok(&[
        "plot-field",
        &key[..12],
        "--time",
        "0.5",
        "--out",
        out.to_str().unwrap(),
    ]);
    let png = plot.split_whitespace().next().unwrap();
    assert!(Path::new(png).exists(), "{plot}");
}

/// Checks that every metric a report draws for a job's mode (`model::metric::plotted`) is
/// a column of the export, and with `values` that each succeeded job of the `modes` given
/// has a value in it (runs long enough to measure them all), so that a renamed solver
/// field fails here rather than emptying a chart; returns the modes it checked.
fn plotted_metrics_exported(csv_text: &str, modes_to_check: &[&str], values: bool) -> Vec<String> {
    use orchestrator::model::metric::{at_last_cycle, plotted};
    let mut r = csv::Reader::from_reader(csv_text.as_bytes());
    let header: Vec<String> = r.headers().unwrap().iter().map(String::from).collect();
    let mut modes = std::collections::BTreeSet::new();
    for rec in r.records() {
        let rec = rec.unwrap();
        let get = |h: &str| {
            header
                .iter()
                .position(|x| x == h)
                .map(|i| rec[i].to_string())
        };
        if get("state").as_deref() != Some("succeeded") {
            continue;
        }
        let mode = get("mode").unwrap();
        if !modes_to_check.contains(&mode.as_str()) {
            continue;
        }
        let cycles: f64 = get("cycles").unwrap().parse().unwrap();
        for m in plotted(&mode) {
            let name = at_last_cycle(m.name, cycles);
            let v = get(&name).unwrap_or_else(|| panic!("{mode}: `{name}` is not exported"));
            assert!(!values || !v.is_empty(), "{mode}: `{name}` has no value");
        }
        modes.insert(mode);
    }
    modes.into_iter().collect()
}

fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for e in std::fs::read_dir(from).unwrap() {
        let e = e.unwrap();
        let target = to.join(e.file_name());
        if e.file_type().unwrap().is_dir() {
            copy_dir(&e.path(), &target);
        } else {
            std::fs::copy(e.path(), target).unwrap();
        }
    }
}

/// Each exported job's physics (the metrics, not `cost.*`), by key.
fn physics_by_key(csv_text: &str) -> std::collections::BTreeMap<String, Vec<(String, String)>> {
    let mut r = csv::Reader::from_reader(csv_text.as_bytes());
    let header: Vec<String> = r.headers().unwrap().iter().map(String::from).collect();
    let metric = |h: &str| h.contains('.') && !h.starts_with("cost.");
    r.records()
        .map(|rec| {
            let rec = rec.unwrap();
            let key = rec[header.iter().position(|h| h == "key").unwrap()].to_string();
            let values = header
                .iter()
                .zip(rec.iter())
                .filter(|(h, _)| metric(h))
                .map(|(h, v)| (h.clone(), v.to_string()))
                .collect();
            (key, values)
        })
        .collect()
}

/// A database written before the orchestrator's layout change (issue 22) by the binary of
/// 98a3bf2 (`tests/fixtures/pre-layout`): of its two jobs one succeeded and the other was
/// killed with `kill -9` after its first checkpoint (step 650), leaving the attempt
/// open and SQLite's write-ahead log unmerged. Today's binary must find the study, resume
/// the job from that checkpoint, end with an uninterrupted run's numbers, and report.
#[test]
fn a_database_from_before_the_layout_change_is_found_resumed_and_reported() {
    let fixture = Path::new(env!("CARGO_MANIFEST_DIR")).join("../tests/fixtures/pre-layout");
    // The database records its run directories by absolute path, so the fixture is
    // opened where it was written.
    let root = Path::new("/tmp/jb-fixture-pre-layout");
    let _ = std::fs::remove_dir_all(root);
    copy_dir(&fixture, root);
    let old = Scratch(root.to_path_buf());
    let db = root.join("jb.db");
    let jb = |args: &[&str]| -> String {
        let out = Command::new(BIN)
            .arg("--db")
            .arg(&db)
            .args(args)
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "{args:?}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        String::from_utf8(out.stdout).unwrap()
    };
    let status = jb(&["status"]);
    assert!(
        status.contains("pre-layout (ch3): 2 jobs: 1 running, 1 succeeded"),
        "{status}"
    );
    let killed = "03a0a6dac7f639d502f3c117116c2cdb49078d76814f5f1ce59731bf2eac2738";
    let log_path = root.join("runs/03").join(killed).join("log.txt");
    // The step of the checkpoint the killed attempt left (its log's last one).
    let before = std::fs::read_to_string(&log_path).unwrap();
    let step = before
        .lines()
        .filter_map(|l| l.split("checkpoint at step ").nth(1))
        .next_back()
        .expect("the killed attempt logged a checkpoint")
        .to_string();
    jb(&["run", "--jobs", "1"]);
    let log = std::fs::read_to_string(&log_path).unwrap();
    assert!(log.contains(&format!("resumed at step {step} ")), "{log}");
    assert!(jb(&["status"]).contains("2 jobs: 2 succeeded"));
    let exported = jb(&["export", "--csv"]);
    assert_eq!(
        plotted_metrics_exported(&exported, &["free-vibration"], true),
        ["free-vibration"]
    );
    let resumed = physics_by_key(&exported);
    assert_eq!(resumed.len(), 2);
    let charts = root.join("reports");
    let report = jb(&["report", "pre-layout", "--out", charts.to_str().unwrap()]);
    assert!(report.contains("pre-layout"), "{report}");
    let pngs = std::fs::read_dir(&charts)
        .unwrap()
        .filter(|e| {
            e.as_ref()
                .unwrap()
                .path()
                .extension()
                .is_some_and(|x| x == "png")
        })
        .count();
    assert!(pngs >= 1, "no chart in {}", charts.display());

    // The same study, submitted and run afresh by today's binary: the same keys, and the
    // resumed job's numbers to the last digit.
    let fresh = Scratch::new("e2e", "pre-layout-fresh");
    fresh.ok(&["submit", root.join("study.toml").to_str().unwrap()]);
    fresh.ok(&["run", "--jobs", "2"]);
    let straight = physics_by_key(&fresh.ok(&["export", "--csv"]));
    assert_eq!(
        straight.keys().collect::<Vec<_>>(),
        resumed.keys().collect::<Vec<_>>()
    );
    let values = &resumed[killed];
    assert!(values
        .iter()
        .any(|(h, v)| h == "vibration.natural_frequency" && !v.is_empty()));
    assert_eq!(values, &straight[killed]);
    drop(old);
}
