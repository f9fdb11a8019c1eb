//! How a command ends: bad input exits 2, a failure 1, each with a message on stderr; and
//! the database opened around a command's work, its errors ending the command alike.

use crate::db;
use crate::model::filter::Filter;
use std::path::Path;
use std::process::ExitCode;

/// A message on stderr that a closed pipe or a hung-up terminal cannot turn into a panic.
pub(super) fn say(msg: &str) {
    crate::platform::console::line(msg);
}

/// Bad input: the message, exit 2.
pub(super) fn bad_input(msg: &str) -> ExitCode {
    say(&format!("jellybatch: {msg}"));
    ExitCode::from(2)
}

/// A command's result as its exit: 0, or the error's message and 1.
pub(super) fn outcome(r: Result<(), String>) -> ExitCode {
    match r {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            say(&format!("jellybatch: {e}"));
            ExitCode::FAILURE
        }
    }
}

/// Runs `f` on the database opened read-only.
pub(super) fn with_reader(path: &Path, f: impl FnOnce(&db::Db) -> Result<(), String>) -> ExitCode {
    outcome(
        db::Db::open_read_only(path)
            .map_err(|e| e.to_string())
            .and_then(|d| f(&d)),
    )
}

/// [`with_reader`] for a command that selects jobs with `--where`: a name no job has is
/// bad input (exit 2), like a syntax error.
pub(super) fn with_selection(
    path: &Path,
    f: impl FnOnce(&db::Db) -> Result<(), String>,
) -> ExitCode {
    match db::Db::open_read_only(path)
        .map_err(|e| e.to_string())
        .and_then(|d| f(&d))
    {
        Err(e) if e.starts_with(crate::output::select::UNKNOWN_NAME) => bad_input(&e),
        r => outcome(r),
    }
}

/// Runs `f` on the database opened for writing.
pub(super) fn with_writer(
    path: &Path,
    f: impl FnOnce(&mut db::Db) -> Result<(), String>,
) -> ExitCode {
    outcome(
        db::Db::open(path)
            .map_err(|e| e.to_string())
            .and_then(|mut d| f(&mut d)),
    )
}

/// A `--where` expression parsed, or the exit of a command given a bad one.
pub(super) fn parse_filter(text: Option<&str>) -> Result<Option<Filter>, ExitCode> {
    text.map(Filter::parse)
        .transpose()
        .map_err(|e| bad_input(&format!("--where: {e}")))
}
