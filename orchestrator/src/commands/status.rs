//! `jellybatch status` and `jellybatch log JOB`: what the queue holds and what one job
//! went through.

use super::exit::{parse_filter, with_reader, with_selection};
use std::path::Path;
use std::process::ExitCode;

/// Prints the jobs by state (of `study`, or all), or with `filter` those it selects.
pub fn status(db: &Path, study: Option<&str>, filter: Option<&str>, json: bool) -> ExitCode {
    match parse_filter(filter) {
        Ok(f) => with_selection(db, |d| {
            crate::output::status::print(d, study, f.as_ref(), json)
        }),
        Err(code) => code,
    }
}

/// Prints a job's history and the last `lines` of its run log.
pub fn log(db: &Path, job: &str, lines: usize) -> ExitCode {
    with_reader(db, |d| crate::output::log::print(d, job, lines))
}
