//! What the end-to-end tests share: a scratch directory with its own job database, the
//! binary run against it, and reads of that database.

#![allow(dead_code)]

use std::path::PathBuf;
use std::process::{Command, Output};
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
