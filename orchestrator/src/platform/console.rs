//! Writing to a terminal that may go away. A supervisor runs overnight: its stderr may be a
//! pipe whose reader quit (`run 2>&1 | head`), a terminal that hung up (ssh dropped, the
//! tmux window killed), a full disk. None of these may stop it, so its messages go through
//! [`line()`], which drops what cannot be written instead of panicking as `eprintln!` does.
//! Commands that only print (status, plan, export, …) take the Unix convention instead: a
//! closed stdout ends them quietly by SIGPIPE ([`quit_on_closed_pipe`]).

use std::io::Write;
use std::sync::atomic::{AtomicBool, Ordering};

static GONE: AtomicBool = AtomicBool::new(false);

/// Writes `msg` and a newline to stderr, unless the terminal went away; a failed write is
/// dropped.
pub fn line(msg: &str) {
    if GONE.load(Ordering::Relaxed) {
        return;
    }
    let mut err = std::io::stderr().lock();
    if writeln!(err, "{msg}").and_then(|()| err.flush()).is_err() {
        // A closed pipe or a hung-up terminal does not come back.
        GONE.store(true, Ordering::Relaxed);
    }
}

/// The terminal hung up (SIGHUP): nothing more is written to it.
pub fn terminal_gone() {
    GONE.store(true, Ordering::Relaxed);
}

/// Lets a closed stdout end the process by SIGPIPE, as `cat` or `grep` end, instead of the
/// panic Rust's ignored SIGPIPE leads `println!` to. For commands that only print.
pub fn quit_on_closed_pipe() {
    // SAFETY: restoring a signal's default disposition at start-up, before any thread.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
}
