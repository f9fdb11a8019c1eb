//! Processes: who we are, whether a recorded process is still the one we started, and
//! signals to process groups.

/// A process as recorded in the database: enough to tell it from a later process that
/// reused its pid, or from one before a reboot.
#[derive(Clone, Debug, PartialEq)]
pub struct Identity {
    /// Host name.
    pub host: String,
    /// Process id.
    pub pid: i64,
    /// Start time in clock ticks since boot (`/proc/<pid>/stat` field 22).
    pub start: String,
    /// The kernel's boot id.
    pub boot_id: String,
}

/// This machine's host name.
pub fn hostname() -> String {
    let mut buf = [0u8; 256];
    // SAFETY: the buffer is valid for its length; gethostname NUL-terminates within it.
    let rc = unsafe { libc::gethostname(buf.as_mut_ptr() as *mut libc::c_char, buf.len()) };
    if rc != 0 {
        return "localhost".into();
    }
    let end = buf.iter().position(|&b| b == 0).unwrap_or(buf.len());
    String::from_utf8_lossy(&buf[..end]).into_owned()
}

fn boot_id() -> String {
    std::fs::read_to_string("/proc/sys/kernel/random/boot_id")
        .map(|s| s.trim().to_string())
        .unwrap_or_default()
}

/// Start time of a process, or None if there is none with that pid.
pub fn start_time(pid: i64) -> Option<String> {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    // The command name may contain spaces and parentheses: fields count from the last ')'.
    let rest = &stat[stat.rfind(')')? + 2..];
    rest.split_whitespace().nth(19).map(str::to_string)
}

impl Identity {
    /// This process.
    pub fn of_self() -> Identity {
        let pid = std::process::id() as i64;
        Identity {
            host: hostname(),
            pid,
            start: start_time(pid).unwrap_or_default(),
            boot_id: boot_id(),
        }
    }

    /// Whether the recorded process still runs. On another host we cannot tell and say yes.
    pub fn is_alive(&self) -> bool {
        if self.host != hostname() {
            return true;
        }
        if self.pid <= 0 || self.boot_id != boot_id() {
            return false;
        }
        start_time(self.pid).is_some_and(|s| s == self.start)
    }
}

/// Whether a process with this pid exists (a zombie counts).
pub fn pid_exists(pid: i64) -> bool {
    // SAFETY: signal 0 only checks for existence and permission.
    pid > 0 && unsafe { libc::kill(pid as libc::pid_t, 0) } == 0
}

/// Sends `signal` to the process group led by `pgid`.
pub fn signal_group(pgid: i64, signal: i32) {
    if pgid > 1 {
        // SAFETY: kill with a negative pid addresses a process group; no memory is touched.
        unsafe {
            libc::kill(-(pgid as libc::pid_t), signal);
        }
    }
}

/// This machine's memory, MiB (`MemTotal` of `/proc/meminfo`, read once); None where it is
/// unknown.
pub fn memory_total_mb() -> Option<f64> {
    static TOTAL: std::sync::OnceLock<Option<f64>> = std::sync::OnceLock::new();
    *TOTAL.get_or_init(read_memory_total_mb)
}

fn read_memory_total_mb() -> Option<f64> {
    let text = std::fs::read_to_string("/proc/meminfo").ok()?;
    let line = text.lines().find(|l| l.starts_with("MemTotal:"))?;
    let kb: f64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb / 1024.0)
}

/// Whether an error's message is a full disk or a spent quota (ENOSPC, EDQUOT; SQLite's
/// "database or disk is full").
pub fn is_disk_full(message: &str) -> bool {
    message.contains("database or disk is full")
        || [libc::ENOSPC, libc::EDQUOT]
            .iter()
            .any(|code| message.contains(&format!("(os error {code})")))
}

/// Space kept free beside the database: deleted when the disk fills, so that the
/// supervisor can still record how its attempts ended (SQLite needs room for its log).
pub struct Reserve(std::path::PathBuf);

impl Reserve {
    /// Bytes held.
    pub const BYTES: usize = 4 << 20;

    /// Writes the reserve file `path` (an error leaves none: a run without a reserve).
    pub fn hold(path: std::path::PathBuf) -> Option<Reserve> {
        use std::io::Write;
        let mut f = std::fs::File::create(&path).ok()?;
        let chunk = vec![0u8; 1 << 20];
        for _ in 0..Self::BYTES / chunk.len() {
            if f.write_all(&chunk).is_err() {
                drop(f);
                let _ = std::fs::remove_file(&path);
                return None;
            }
        }
        f.sync_all().ok()?;
        Some(Reserve(path))
    }

    /// Gives the space back.
    pub fn release(&self) {
        let _ = std::fs::remove_file(&self.0);
    }
}

impl Drop for Reserve {
    fn drop(&mut self) {
        self.release();
    }
}
