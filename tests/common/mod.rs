//! What the end-to-end tests share: a scratch directory with its own job database, the
//! binary run against it, and reads of that database.

#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output};
use std::time::{Duration, Instant};

/// The binary under test.
pub const BIN: &str = env!("CARGO_BIN_EXE_jellybatch");

/// A scratch directory, removed on drop, whose database is `results/jellybatch.db`.
pub struct Scratch(pub PathBuf);

impl Scratch {
    /// A fresh directory `jb-<kind>-<name>-<pid>` in the temporary directory.
    pub fn new(kind: &str, name: &str) -> Scratch {
        let d = std::env::temp_dir().join(format!("jb-{kind}-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        Scratch(d)
    }
    /// The database.
    pub fn db(&self) -> PathBuf {
        self.0.join("results").join("jellybatch.db")
    }
    /// Writes a file into the directory.
    pub fn file(&self, name: &str, text: &str) -> PathBuf {
        let p = self.0.join(name);
        std::fs::write(&p, text).unwrap();
        p
    }
    /// Runs the binary with this database.
    pub fn jb(&self, args: &[&str]) -> Output {
        Command::new(BIN)
            .arg("--db")
            .arg(self.db())
            .args(args)
            .output()
            .expect("jellybatch runs")
    }
    /// Runs the binary, asserts success, returns its stdout.
    pub fn ok(&self, args: &[&str]) -> String {
        let out = self.jb(args);
        assert!(
            out.status.success(),
            "jellybatch {args:?} failed: {}\n{}",
            String::from_utf8_lossy(&out.stderr),
            String::from_utf8_lossy(&out.stdout)
        );
        String::from_utf8(out.stdout).unwrap()
    }
    fn connection(&self) -> rusqlite::Connection {
        let c = rusqlite::Connection::open(self.db()).unwrap();
        c.busy_timeout(Duration::from_secs(10)).unwrap();
        c
    }
    /// One value of a query of the database.
    pub fn query<T: rusqlite::types::FromSql>(&self, sql: &str) -> T {
        self.connection().query_row(sql, [], |r| r.get(0)).unwrap()
    }
    /// The first column of a query's rows, as text.
    pub fn rows(&self, sql: &str) -> Vec<String> {
        let c = self.connection();
        let mut st = c.prepare(sql).unwrap();
        st.query_map([], |r| r.get::<_, String>(0))
            .unwrap()
            .map(|r| r.unwrap())
            .collect()
    }
}

impl Drop for Scratch {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// Polls `done` every 100 ms; fails the test after `limit`.
pub fn wait_for(what: &str, limit: Duration, mut done: impl FnMut() -> bool) {
    let t0 = Instant::now();
    while !done() {
        assert!(t0.elapsed() < limit, "timed out waiting for {what}");
        std::thread::sleep(Duration::from_millis(100));
    }
}

/// Waits for `child` to exit and returns its output; fails the test after `limit` (killing
/// the child first, so that a hung run does not outlive the test).
pub fn wait_output(child: Child, what: &str, limit: Duration) -> Output {
    let pid = child.id() as libc::pid_t;
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        let _ = tx.send(child.wait_with_output());
    });
    match rx.recv_timeout(limit) {
        Ok(out) => out.expect("the child's output"),
        Err(_) => {
            // SAFETY: kill only sends a signal to the child this test started.
            unsafe { libc::kill(pid, libc::SIGKILL) };
            panic!("timed out after {limit:?} waiting for {what} to exit");
        }
    }
}

/// The state letter of a process in `/proc` (R, S, D, T, Z, …), None once it is gone.
pub fn proc_state(pid: i32) -> Option<char> {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    // The command name may hold spaces and parentheses: fields count from the last ')'.
    stat[stat.rfind(')')? + 2..].chars().next()
}

/// The parent of a process, None once it is gone.
pub fn parent_of(pid: i32) -> Option<i32> {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    stat[stat.rfind(')')? + 2..]
        .split_whitespace()
        .nth(1)?
        .parse()
        .ok()
}

/// Whether signal `sig` waits, undelivered, at process `pid` (`ShdPnd` or `SigPnd` of
/// `/proc/PID/status`): a stopped process keeps what it was sent until it continues.
pub fn signal_pending(pid: i32, sig: i32) -> bool {
    let Ok(status) = std::fs::read_to_string(format!("/proc/{pid}/status")) else {
        return false;
    };
    status.lines().any(|l| {
        let mask = l
            .strip_prefix("ShdPnd:")
            .or_else(|| l.strip_prefix("SigPnd:"));
        mask.and_then(|m| u64::from_str_radix(m.trim(), 16).ok())
            .is_some_and(|m| m & (1u64 << (sig - 1)) != 0)
    })
}

/// Whether the process is gone or has ended (a zombie waiting for its parent).
pub fn ended(pid: i32) -> bool {
    matches!(proc_state(pid), None | Some('Z') | Some('X'))
}

/// The run directory's log of its current attempt: the text from the attempt's first line
/// (`attempt N of job …`) on.
pub fn attempt_log(run_dir: &Path) -> String {
    let log = std::fs::read_to_string(run_dir.join("log.txt")).unwrap_or_default();
    match log.rfind("] attempt ") {
        Some(i) => log[i..].to_string(),
        None => String::new(),
    }
}

/// Whether the current attempt in `run_dir` has logged a checkpoint.
pub fn checkpointed(run_dir: &Path) -> bool {
    attempt_log(run_dir).contains("checkpoint at step")
}

/// Attempts (child process groups of a supervisor) held with SIGSTOP, so that a test can
/// act on a job that is certainly still running, however fast the host. They continue
/// (SIGCONT) on `release` or when this is dropped.
pub struct Held {
    /// (attempt id, child pid, run directory) of each held attempt.
    pub attempts: Vec<(i64, i32, PathBuf)>,
}

impl Held {
    /// The held children's pids.
    pub fn pids(&self) -> Vec<i32> {
        self.attempts.iter().map(|a| a.1).collect()
    }
    /// Sends `sig` to each held child's process group.
    pub fn signal(&self, sig: i32) {
        for &(_, pid, _) in &self.attempts {
            // SAFETY: kill only sends a signal, to a process group this test holds.
            unsafe { libc::kill(-pid, sig) };
        }
    }
    /// Lets the held children go on.
    pub fn release(self) {}
}

impl Drop for Held {
    fn drop(&mut self) {
        self.signal(libc::SIGCONT);
    }
}

impl Scratch {
    /// Stops (SIGSTOP) `n` running attempts of the supervisor `supervisor` whose run
    /// directories pass `ready`, and returns them held. Each is checked after it stopped: its
    /// child is still a stopped child of the supervisor, its attempt still open and `ready`
    /// still true; one that ended first is left alone and another is looked for. Fails the
    /// test after `limit`.
    pub fn hold_attempts(
        &self,
        supervisor: u32,
        n: usize,
        what: &str,
        limit: Duration,
        ready: impl Fn(&Path) -> bool,
    ) -> Held {
        let mut held = Held {
            attempts: Vec::new(),
        };
        let t0 = Instant::now();
        while held.attempts.len() < n {
            assert!(
                t0.elapsed() < limit,
                "timed out after {limit:?} waiting for {what} (held {})",
                held.attempts.len()
            );
            let open = self.open_attempts();
            for (id, pid, dir) in open {
                if held.attempts.len() == n || held.attempts.iter().any(|a| a.0 == id) {
                    continue;
                }
                if parent_of(pid) != Some(supervisor as i32) || ended(pid) || !ready(&dir) {
                    continue;
                }
                // SAFETY: kill only sends a signal, to the child's own process group.
                unsafe { libc::kill(-pid, libc::SIGSTOP) };
                let t1 = Instant::now();
                while !matches!(proc_state(pid), Some('T') | Some('Z') | Some('X') | None) {
                    assert!(t1.elapsed() < limit, "pid {pid} did not stop");
                    std::thread::sleep(Duration::from_millis(5));
                }
                let still_open = self.open_attempts().iter().any(|a| a.0 == id);
                if proc_state(pid) == Some('T')
                    && parent_of(pid) == Some(supervisor as i32)
                    && still_open
                    && ready(&dir)
                {
                    held.attempts.push((id, pid, dir));
                } else {
                    unsafe { libc::kill(-pid, libc::SIGCONT) };
                }
            }
            std::thread::sleep(Duration::from_millis(10));
        }
        held
    }

    /// (attempt id, child pid, run directory) of the attempts without an outcome whose child
    /// has started.
    pub fn open_attempts(&self) -> Vec<(i64, i32, PathBuf)> {
        let c = self.connection();
        let mut st = c
            .prepare("SELECT id, pid, run_dir FROM attempts WHERE outcome IS NULL AND pid IS NOT NULL ORDER BY id")
            .unwrap();
        st.query_map([], |r| {
            Ok((
                r.get::<_, i64>(0)?,
                r.get::<_, i64>(1)? as i32,
                PathBuf::from(r.get::<_, String>(2)?),
            ))
        })
        .unwrap()
        .map(|r| r.unwrap())
        .collect()
    }
}
