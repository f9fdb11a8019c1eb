//! `jellybatch plan FILES`: the jobs study files would create and their cost; writes
//! nothing.

use super::exit::{bad_input, with_reader};
use crate::db;
use crate::output::plan;
use crate::study;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

/// Prints the plan of `files` (under `profile`) for `jobs` at once, or with `calibrate`
/// the database's estimates against the CPU its jobs took.
pub fn plan(
    db: &Path,
    files: &[PathBuf],
    calibrate: bool,
    profile: Option<&str>,
    jobs: usize,
    json: bool,
) -> ExitCode {
    if calibrate {
        return with_reader(db, |d| {
            plan::print_calibration(&plan::calibrate(d)?);
            Ok(())
        });
    }
    let mut studies = Vec::new();
    for f in files {
        match study::load_profile(f, profile) {
            Ok(s) => studies.push(s),
            Err(e) => return bad_input(&e.to_string()),
        }
    }
    // Against the database when there is one; plan never creates it.
    let known = if db.exists() {
        match db::Db::open_read_only(db)
            .map_err(|e| e.to_string())
            .and_then(|d| plan::known(&d, &studies))
        {
            Ok(k) => k,
            Err(e) => return bad_input(&e),
        }
    } else {
        Default::default()
    };
    plan::print_all(&studies, &known, jobs, json);
    ExitCode::SUCCESS
}
