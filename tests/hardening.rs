//! The binary against a hostile world: readers that close the pipe, terminals that hang up
//! (SIGHUP, `nohup`, a pty that disappears, a tmux session killed), a full disk, absurd
//! values. Nothing panics, nothing aborts, nothing is left `running`, and the database
//! changes only when the command succeeded.

mod common;

use common::{ended, wait_for, wait_output, Scratch, BIN};
use std::path::Path;
use std::process::{Command, Output, Stdio};
use std::time::Duration;

/// The bound on every wait for a run: generous, so that only a hang reaches it.
const LIMIT: Duration = Duration::from_secs(300);

trait Hostile {
    fn sh(&self, script: &str) -> Output;
    fn states(&self) -> Vec<String>;
    fn supervisor_stopped(&self) -> bool;
}

impl Hostile for Scratch {
    /// `bash -c` with `$JB` the binary with this database.
    fn sh(&self, script: &str) -> Output {
        Command::new("bash")
            .arg("-c")
            .arg(script)
            .env("JB", format!("{BIN} --db {}", self.db().display()))
            .current_dir(&self.0)
            .output()
            .unwrap()
    }
    fn states(&self) -> Vec<String> {
        self.rows("SELECT state FROM jobs ORDER BY id")
    }
    /// Whether a supervisor registered and stopped (it ended by itself).
    fn supervisor_stopped(&self) -> bool {
        self.query("SELECT COUNT(*) > 0 AND COUNT(*) = COUNT(stopped_at) FROM workers")
    }
}

/// Three ch. 3 jobs of a second or two each.
const SMALL: &str = r#"
[study]
name = "small"
scene = "ch3"
checkpoint_seconds = 0.3

[base]
cells_per_length = 32
domain = [2, 2.5]

[[sub]]
name = "drive"
mode = "driven"
cycles = 1
[sub.sweep]
f = [0.8, 1.0, 1.2]
"#;

fn no_panic(out: &Output, what: &str) {
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        !err.contains("panicked") && !err.contains("failed printing"),
        "{what}: {err}"
    );
}

#[test]
fn readers_that_close_the_pipe_end_quietly_and_a_run_piped_to_head_still_finishes() {
    let s = Scratch::new("hard", "pipe");
    let study = s.file("small.toml", SMALL);
    let tiny = Path::new(env!("CARGO_MANIFEST_DIR")).join("../studies/tiny.toml");
    for cmd in [
        format!("$JB plan {} | head -n 1", tiny.display()),
        format!("$JB plan --json {} | head -c 10", tiny.display()),
        format!("$JB submit {} | head -c 1", study.display()),
        "$JB status | head -n 1".to_string(),
        "$JB export --csv | head -n 1".to_string(),
        "$JB verify --list | head -n 1".to_string(),
    ] {
        let out = s.sh(&format!("{cmd}; echo \"status ${{PIPESTATUS[0]}}\" >&2"));
        no_panic(&out, &cmd);
        let err = String::from_utf8_lossy(&out.stderr);
        // Done (0) or ended by the closed pipe (141 = 128 + SIGPIPE), never a panic (101).
        assert!(
            err.contains("status 0") || err.contains("status 141"),
            "{cmd}: {err}"
        );
    }
    // The supervisor's stderr closes after two lines: it runs on to the end.
    let out =
        s.sh("$JB run --jobs 2 2>&1 | head -n 2 >/dev/null; echo \"status ${PIPESTATUS[0]}\" >&2");
    no_panic(&out, "run | head");
    assert!(String::from_utf8_lossy(&out.stderr).contains("status 0"));
    assert_eq!(s.states(), ["succeeded", "succeeded", "succeeded"]);
}

#[test]
fn a_supervisor_runs_on_when_its_terminal_goes_away() {
    // SIGHUP straight, under nohup, a pseudo-terminal that disappears (`script` killed),
    // and a tmux session killed.
    for (name, launch, hang_up) in [
        (
            "sighup",
            "exec $JB run --jobs 2 2>/dev/null",
            "kill -HUP $(cat pid)",
        ),
        (
            "nohup",
            "exec nohup $JB run --jobs 2 >/dev/null 2>&1",
            "kill -HUP $(cat pid)",
        ),
        (
            "pty",
            "exec setsid script -qfec \"$JB run --jobs 2\" /dev/null >/dev/null 2>&1",
            "kill -KILL $(cat pid)",
        ),
        (
            "tmux",
            "exec tmux -L jb-hard-$$ new-session -d \"$JB run --jobs 2\"",
            "tmux -L jb-hard-$(cat pid) display-message -p '#{pid}' > server; tmux -L jb-hard-$(cat pid) kill-server",
        ),
    ] {
        let s = Scratch::new("hard", name);
        let study = s.file("small.toml", SMALL);
        s.ok(&["submit", study.to_str().unwrap()]);
        let mut child = Command::new("bash")
            .arg("-c")
            .arg(format!("echo $$ > pid; {launch}"))
            .env("JB", format!("{BIN} --db {}", s.db().display()))
            .current_dir(&s.0)
            .stdin(Stdio::null())
            .spawn()
            .unwrap();
        // The supervisor, and one of its jobs held (SIGSTOP) so that the run cannot end
        // before the terminal goes away, however fast the host.
        let mut supervisor = 0;
        wait_for("the supervisor to register", LIMIT, || {
            let pids = s.rows("SELECT CAST(pid AS TEXT) FROM workers");
            pids.first().is_some_and(|p| {
                supervisor = p.parse().unwrap();
                true
            })
        });
        let held = s.hold_attempts(supervisor, 1, "a running job", LIMIT, |_| true);
        let out = s.sh(hang_up);
        assert!(
            out.status.success(),
            "{name}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        // The terminal is gone once what held it open has ended (`script`, the tmux server).
        match name {
            "pty" => {
                child.wait().unwrap();
            }
            "tmux" => {
                let server: i32 = std::fs::read_to_string(s.0.join("server"))
                    .unwrap()
                    .trim()
                    .parse()
                    .unwrap();
                wait_for("the tmux server to end", LIMIT, || ended(server));
            }
            _ => {}
        }
        assert!(
            !ended(supervisor as i32) && !s.supervisor_stopped(),
            "{name}: the supervisor ended with its terminal"
        );
        held.release();
        wait_for("the run to end by itself", LIMIT, || s.supervisor_stopped());
        let _ = child.wait();
        assert_eq!(
            s.states(),
            ["succeeded", "succeeded", "succeeded"],
            "{name}: the run stopped before its jobs were done"
        );
    }
}

/// The tiny study with `key = value` in its `[base]` table (in place of the key's line).
fn tiny_with(key_value: &str) -> String {
    let tiny =
        std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("../studies/tiny.toml"))
            .unwrap();
    let key = key_value.split(' ').next().unwrap();
    let kept: Vec<&str> = tiny
        .lines()
        .filter(|l| !l.starts_with(&format!("{key} =")))
        .collect();
    kept.join("\n")
        .replace("[base]\n", &format!("[base]\n{key_value}\n"))
}

#[test]
fn sizes_no_machine_can_hold_are_errors_naming_the_key_not_aborts() {
    let s = Scratch::new("hard", "sizes");
    for (value, key, needle) in [
        (
            "cells_per_length = 100000",
            "base.cells_per_length",
            "at most 65536 along an axis",
        ),
        ("dt = 1e-300", "base.dt", "steps per cycle; at most 1e8"),
        (
            "dt_fraction = 1e-300",
            "base.dt_fraction",
            "at least 0.0001",
        ),
        (
            "domain = [1e300, 1e300]",
            "base.domain",
            "at most 65536 along an axis",
        ),
        (
            "cells_per_length = 12000",
            "base.cells_per_length",
            "GiB of memory; this machine has",
        ),
    ] {
        let f = s.file("big.toml", &tiny_with(value));
        for cmd in ["plan", "submit"] {
            let out = s.jb(&[cmd, f.to_str().unwrap()]);
            let err = String::from_utf8_lossy(&out.stderr);
            assert_eq!(out.status.code(), Some(2), "{cmd} {value}: {err}");
            assert!(
                err.contains("big.toml:") && err.contains(key) && err.contains(needle),
                "{cmd} {value}: {err}"
            );
            assert!(err.lines().count() == 1 && err.len() < 500, "{err}");
        }
        assert!(!s.db().exists(), "{value}: the database was touched");
    }
    for (scene, set) in [
        ("ch3", "dt=1e-300"),
        ("ch3", "cells_per_length=100000"),
        ("ch4", "cells_per_length=1000"),
        ("ch4", "domain=[1e300,1e300,1e300]"),
    ] {
        let out = s.jb(&["simulate", scene, "--set", set]);
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{scene} {set}: {err}");
        let key = set.split('=').next().unwrap();
        assert!(
            err.contains(&format!("parameter `{key}`")),
            "{scene} {set}: {err}"
        );
    }
}

#[test]
fn every_export_column_is_unique_and_a_retried_job_shows_the_step_it_ran_with() {
    let s = Scratch::new("hard", "export");
    let text = r#"
[study]
name = "retried"
scene = "ch3"
retry_diverged = 1

[base]
cells_per_length = 16
domain = [2, 2.5]

[[sub]]
name = "fv"
mode = "free-vibration"
cycles = 2
[sub.sweep]
dt_fraction = [2.0]
"#;
    let f = s.file("retried.toml", text);
    s.ok(&["submit", f.to_str().unwrap()]);
    s.ok(&["run", "--jobs", "1"]);
    assert_eq!(s.rows("SELECT state FROM jobs"), ["succeeded"]);
    let csv = s.ok(&["export", "--csv"]);
    let mut rdr = csv::Reader::from_reader(csv.as_bytes());
    let header: Vec<String> = rdr.headers().unwrap().iter().map(String::from).collect();
    let mut names = header.clone();
    names.sort();
    names.dedup();
    assert_eq!(names.len(), header.len(), "duplicate columns in {header:?}");
    let row = rdr.records().next().unwrap().unwrap();
    let at = |name: &str| {
        let i = header
            .iter()
            .position(|h| h == name)
            .unwrap_or_else(|| panic!("{name}"));
        row[i].to_string()
    };
    // Diverged at 2 × the estimate, succeeded at 1 ×: the row says both.
    assert_eq!(at("dt_fraction"), "1.0");
    assert_eq!(at("asked.dt_fraction"), "2.0");
    assert_eq!(at("dt_factor"), "0.5");
    assert!(at("dt_used").parse::<f64>().unwrap() > 0.0);
    assert_eq!(at("dt"), "0.0");
}

/// A one-job study whose job diverges on every attempt.
const DIVERGES: &str = r#"
[study]
name = "diverges"
scene = "ch3"

[base]
cells_per_length = 16
domain = [2, 2.5]

[[sub]]
name = "fv"
mode = "free-vibration"
cycles = 1
[sub.sweep]
dt_fraction = [40.0]
"#;

#[test]
fn runs_exit_code_says_whether_its_jobs_succeeded_and_messages_are_short_and_exact() {
    // A job that diverged: exit 3, and the summary says so.
    let s = Scratch::new("hard", "exit");
    let f = s.file("d.toml", DIVERGES);
    s.ok(&["submit", f.to_str().unwrap()]);
    let out = s.jb(&["run", "--jobs", "1"]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(3), "{err}");
    assert!(
        err.contains("1 diverged") && err.contains("did not succeed"),
        "{err}"
    );

    // Attempts that could not start (their run directories cannot be made) are counted.
    let s = Scratch::new("hard", "nostart");
    let f = s.file("small.toml", SMALL);
    s.ok(&["submit", f.to_str().unwrap()]);
    std::fs::write(s.0.join("results").join("runs"), "not a directory").unwrap();
    let out = s.jb(&["run", "--jobs", "1"]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(3), "{err}");
    assert!(err.contains("3 could not start"), "{err}");

    // A write that fails names its file.
    let s = Scratch::new("hard", "write");
    let f = s.file(
        "small.toml",
        &SMALL.replace("f = [0.8, 1.0, 1.2]", "f = [1.0]"),
    );
    s.ok(&["submit", f.to_str().unwrap()]);
    let key: String = s.query("SELECT key FROM jobs");
    let run_dir = s.0.join("results/runs").join(&key[..2]).join(&key);
    std::fs::create_dir_all(run_dir.join("checkpoint.bin")).unwrap();
    let out = s.jb(&["run", "--jobs", "1"]);
    assert_eq!(out.status.code(), Some(3));
    let reason: String = s.query("SELECT reason FROM jobs");
    assert!(
        reason.contains(&format!("{}", run_dir.join("checkpoint.bin").display())),
        "{reason}"
    );

    // plot-field of a job whose run directory was deleted says so.
    std::fs::remove_dir_all(&run_dir).unwrap();
    let out = s.jb(&["plot-field", &key[..8], "--time", "0.1"]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.status.success() && err.contains("run directory is gone"),
        "{err}"
    );

    // A dependency cycle is reported at the `result_of` that closes it.
    let cycle = r#"[study]
name = "cycle"
scene = "ch3"

[[sub]]
name = "a"
mode = "driven"
cycles = 1
[sub.sweep]
f = [{ result_of = "b", metric = "window.mean_speed" }]

[[sub]]
name = "b"
mode = "driven"
cycles = 1
[sub.sweep]
f = [{ result_of = "a", metric = "window.mean_speed" }]
"#;
    let f = s.file("cycle.toml", cycle);
    let out = s.jb(&["plan", f.to_str().unwrap()]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(
        err.contains("cycle.toml:10:") || err.contains("cycle.toml:17:"),
        "{err}"
    );
    assert!(err.contains("closes a cycle"), "{err}");

    // A 50 MB line of garbage: one short line naming the file.
    let garbage = "x".repeat(50 << 20);
    let f = s.file("garbage.toml", &garbage);
    let out = s.jb(&["submit", f.to_str().unwrap()]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2));
    assert!(
        err.contains("garbage.toml:1:") && err.len() < 500,
        "{} bytes",
        err.len()
    );
}

/// A deterministic generator of malformed study files: syntax, types, ranges and references
/// broken in a real study (studies/tiny.toml).
struct Mutator {
    state: u64,
}

impl Mutator {
    fn next(&mut self) -> u64 {
        // xorshift64*: the same variants on every run.
        self.state ^= self.state >> 12;
        self.state ^= self.state << 25;
        self.state ^= self.state >> 27;
        self.state.wrapping_mul(0x2545_f491_4f6c_dd1d)
    }
    fn pick<'a, T>(&mut self, items: &'a [T]) -> &'a T {
        &items[(self.next() % items.len() as u64) as usize]
    }
    fn variant(&mut self, base: &str) -> String {
        let lines: Vec<&str> = base.lines().collect();
        let assignments: Vec<usize> = (0..lines.len())
            .filter(|&i| lines[i].contains(" = ") && !lines[i].starts_with('#'))
            .collect();
        let mut out: Vec<String> = lines.iter().map(|l| l.to_string()).collect();
        match self.next() % 6 {
            // Syntax: a character inserted, a character deleted, the text cut short.
            0 => {
                let i = *self.pick(&assignments);
                let c = *self.pick(&['[', ']', '{', '}', '=', '"', '\'', ',', '.', '\\']);
                let at = (self.next() as usize) % (out[i].len() + 1);
                out[i].insert(at, c);
            }
            1 => {
                let i = *self.pick(&assignments);
                let (k, _) = out[i].split_once(" = ").unwrap();
                out[i] = format!("{k} = ");
            }
            // Types and ranges: a value replaced by one of the wrong kind or size.
            2 | 3 => {
                let i = *self.pick(&assignments);
                let (k, _) = out[i].split_once(" = ").unwrap();
                let k = k.to_string();
                let v = *self.pick(&[
                    "\"text\"",
                    "true",
                    "[1, 2]",
                    "{ a = 1 }",
                    "1e999",
                    "-1",
                    "0",
                    "nan",
                    "inf",
                    "-inf",
                    "99999999999999999999",
                    "1e300",
                    "-1e-300",
                    "\"\"",
                    "[]",
                    "{}",
                    "0.0",
                    "1e-320",
                    "[\"a\", 1]",
                    "{ pow = -2, from = 0, to = 3 }",
                    "{ start = 1, stop = 0, n = 3 }",
                    "{ start = 0, stop = 1, step = 0 }",
                    "{ values = 3 }",
                    "{ pow = 2, from = 0.5, to = 3 }",
                ]);
                out[i] = format!("{k} = {v}");
            }
            // References: a dependent value to nowhere.
            4 => {
                let i = lines.iter().position(|l| l.contains("result_of")).unwrap();
                let broken = *self.pick(&[
                    ("result_of = \"fv\"", "result_of = \"nope\""),
                    (
                        "metric = \"vibration.natural_frequency\"",
                        "metric = \"nope\"",
                    ),
                    ("where = { kb_scale = 1 }", "where = { kb_scale = 7 }"),
                    ("where = { kb_scale = 1 }", "where = { nope = 1 }"),
                    ("where = { kb_scale = 1 }", "match = [\"nope\"]"),
                    (
                        "where = { kb_scale = 1 }",
                        "where = { kb_scale = 1 }, extra = 2",
                    ),
                    ("where = { kb_scale = 1 }", ""),
                ]);
                out[i] = out[i].replace(broken.0, broken.1);
            }
            // Structure: a key or table that does not exist, a table twice.
            _ => {
                let i = *self.pick(&assignments);
                let what = *self.pick(&[
                    "nonsense = 1",
                    "[study]",
                    "[[sub]]",
                    "[slurm]\npartition = 3",
                    "[profile.quick]\nmax_cycles = -1",
                    "[[ladder]]\nsub = \"nope\"",
                ]);
                out.insert(i + 1, what.to_string());
            }
        }
        out.join("\n") + "\n"
    }
}

#[test]
fn hundreds_of_malformed_study_files_are_each_one_clear_error_and_change_nothing() {
    let s = Scratch::new("hard", "fuzz");
    let base =
        std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("../studies/tiny.toml"))
            .unwrap();
    let mut m = Mutator {
        state: 0x9e37_79b9_7f4a_7c15,
    };
    let (mut malformed, mut valid) = (0, 0);
    for n in 0..400 {
        let text = m.variant(&base);
        let f = s.file(&format!("variant{n}.toml"), &text);
        let out = s.jb(&["submit", f.to_str().unwrap()]);
        let err = String::from_utf8_lossy(&out.stderr);
        if out.status.success() {
            // Still a valid study (a change that kept it well formed): start afresh.
            valid += 1;
            std::fs::remove_dir_all(s.0.join("results")).unwrap();
            continue;
        }
        malformed += 1;
        let file = format!("variant{n}.toml:");
        assert_eq!(out.status.code(), Some(2), "variant {n}:\n{text}\n{err}");
        assert!(
            err.lines().count() == 1 && err.len() < 500 && err.contains(&file),
            "variant {n}: {err}\n{text}"
        );
        assert!(!err.contains("panicked"), "variant {n}: {err}");
        assert!(
            !s.db().exists() || s.query::<i64>("SELECT COUNT(*) FROM studies") == 0,
            "variant {n} changed the database"
        );
    }
    eprintln!("{malformed} malformed variants, each one clear error; {valid} still valid");
    assert!(
        malformed >= 300,
        "{malformed} malformed, {valid} valid variants"
    );
}

/// A tmpfs of `mb` MiB mounted at `dir` (root only), unmounted on drop.
struct SmallDisk(std::path::PathBuf);

impl SmallDisk {
    fn mount(dir: &Path, mb: usize) -> SmallDisk {
        std::fs::create_dir_all(dir).unwrap();
        let out = Command::new("mount")
            .args(["-t", "tmpfs", "-o", &format!("size={mb}m"), "tmpfs"])
            .arg(dir)
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "mounting a small disk needs root: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        SmallDisk(dir.to_path_buf())
    }
}

impl Drop for SmallDisk {
    fn drop(&mut self) {
        let _ = Command::new("umount").arg(&self.0).output();
    }
}

#[test]
fn a_full_disk_stops_the_run_like_ctrl_c_and_the_next_run_finishes_the_jobs() {
    let s = Scratch::new("hard", "full");
    let disk = SmallDisk::mount(&s.0.join("results"), 24);
    let text = SMALL
        .replace("f = [0.8, 1.0, 1.2]", "f = [0.8, 1.0]")
        .replace("cells_per_length = 32", "cells_per_length = 48")
        .replace("checkpoint_seconds = 0.3", "checkpoint_seconds = 0.2");
    let f = s.file("small.toml", &text);
    s.ok(&["submit", f.to_str().unwrap()]);
    let child = Command::new(BIN)
        .arg("--db")
        .arg(s.db())
        .args(["run", "--jobs", "2", "--heartbeat", "0.2"])
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // Both jobs held (SIGSTOP) once each has a checkpoint, so that both are still running
    // when the disk fills, however fast the host.
    let held = s.hold_attempts(child.id(), 2, "both jobs to checkpoint", LIMIT, |d| {
        d.join("checkpoint.bin").exists()
    });
    // Fill the disk to the last byte.
    let out = Command::new("dd")
        .args(["if=/dev/zero", "bs=64k"])
        .arg(format!("of={}", disk.0.join("filler").display()))
        .output()
        .unwrap();
    assert!(String::from_utf8_lossy(&out.stderr).contains("No space left"));
    // The supervisor's next heartbeat finds the disk full and it asks the jobs to stop
    // (SIGTERM, waiting at the held jobs); then they go on, to checkpoint and stop. (Let go
    // at once, a job could end first while nothing can be written: the supervisor then
    // tries its end again as it stops, and on a disk still full it could not be recorded
    // until the next run.)
    wait_for("the supervisor to stop on the full disk", LIMIT, || {
        held.pids()
            .iter()
            .all(|&p| common::signal_pending(p, libc::SIGTERM))
    });
    held.release();
    let out = wait_output(child, "the run on a full disk", LIMIT);
    let err = String::from_utf8_lossy(&out.stderr);
    eprintln!("{err}");
    no_panic(&out, "run on a full disk");
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(
        err.contains("stopping:") && err.contains("recorded"),
        "{err}"
    );
    assert!(!err.contains("could not be"), "{err}");
    // Nothing stays running: every attempt ended, interrupted (it resumes) or failed
    // with the reason.
    let open: i64 = s.query("SELECT COUNT(*) FROM attempts WHERE outcome IS NULL");
    assert_eq!(open, 0, "{err}");
    let running: i64 = s.query("SELECT COUNT(*) FROM jobs WHERE state = 'running'");
    assert_eq!(running, 0, "{err}");
    let outcomes = s.rows("SELECT outcome FROM attempts");
    assert!(
        outcomes
            .iter()
            .all(|o| o == "interrupted" || o == "succeeded" || o == "lost"),
        "{outcomes:?}\n{err}"
    );
    // With room again, the next run resumes from the checkpoints and finishes.
    std::fs::remove_file(disk.0.join("filler")).unwrap();
    s.ok(&["run", "--jobs", "2"]);
    assert_eq!(s.rows("SELECT state FROM jobs"), ["succeeded", "succeeded"]);
    let logs: Vec<String> = s
        .rows("SELECT DISTINCT run_dir FROM attempts")
        .iter()
        .map(|d| std::fs::read_to_string(Path::new(d).join("log.txt")).unwrap_or_default())
        .collect();
    assert!(
        logs.iter().any(|l| l.contains("resumed at step")),
        "{logs:?}"
    );
}
