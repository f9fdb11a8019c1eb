//! The binary against a hostile world: readers that close the pipe, terminals that hang up
//! (SIGHUP, `nohup`, a pty that disappears, a tmux session killed), a full disk, absurd
//! values. Nothing panics, nothing aborts, nothing is left `running`, and the database
//! changes only when the command succeeded.

mod common;

use common::{wait_for, Scratch, BIN};
use std::path::Path;
use std::process::{Command, Output, Stdio};
use std::time::Duration;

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
            "tmux -L jb-hard-$(cat pid) kill-server",
        ),
    ] {
        let s = Scratch::new("hard", name);
        let study = s.file("small.toml", SMALL);
        s.ok(&["submit", study.to_str().unwrap()]);
        let child = Command::new("bash")
            .arg("-c")
            .arg(format!("echo $$ > pid; {launch}"))
            .env("JB", format!("{BIN} --db {}", s.db().display()))
            .current_dir(&s.0)
            .stdin(Stdio::null())
            .spawn()
            .unwrap();
        wait_for("a job to start", Duration::from_secs(60), || {
            s.states().iter().any(|x| x != "queued")
        });
        let out = s.sh(hang_up);
        assert!(
            out.status.success(),
            "{name}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        let mut child = child;
        wait_for("the run to end by itself", Duration::from_secs(120), || {
            s.supervisor_stopped()
        });
        let _ = child.wait();
        assert_eq!(
            s.states(),
            ["succeeded", "succeeded", "succeeded"],
            "{name}: the run stopped before its jobs were done"
        );
    }
}
