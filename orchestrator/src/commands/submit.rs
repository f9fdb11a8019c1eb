//! `jellybatch submit FILES`: study files checked, then their jobs added to the database.

use super::exit::{bad_input, with_writer};
use crate::db;
use crate::study;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

/// Checks the executor's flags, then submits the files (each under `profile`).
pub fn submit(
    db: &Path,
    files: &[PathBuf],
    profile: Option<&str>,
    keep_removed: bool,
    executor: &str,
    partition: Option<&str>,
) -> ExitCode {
    let partition = match partition.map(crate::model::slurm::parse_name).transpose() {
        Ok(p) => p,
        Err(e) => return bad_input(&format!("--partition: {e}")),
    };
    match executor {
        "local" if partition.is_some() => return bad_input("--partition needs --executor slurm"),
        "local" => {}
        "slurm" => {
            if let Err(e) = bound_memory_by_slurm(partition.as_deref()) {
                return e;
            }
        }
        other => {
            return bad_input(&format!(
                "--executor: `{other}` is not an executor; use local or slurm"
            ))
        }
    }
    add(db, files, profile, db::SubmitOptions { keep_removed })
}

fn add(
    db_path: &Path,
    files: &[PathBuf],
    profile: Option<&str>,
    opts: db::SubmitOptions,
) -> ExitCode {
    // Every file is checked before the database is opened: one bad file changes nothing.
    let mut studies = Vec::new();
    for f in files {
        match study::load_profile(f, profile) {
            Ok(s) => studies.push(s),
            Err(e) => return bad_input(&e.to_string()),
        }
    }
    let mut names = std::collections::HashSet::new();
    for s in &studies {
        if !names.insert(s.name.clone()) {
            return bad_input(&format!(
                "{}: study name `{}` is used by two of the files given",
                s.path.display(),
                s.name
            ));
        }
    }
    with_writer(db_path, |d| {
        for s in &studies {
            let r = d.submit_with(s, opts).map_err(|e| e.to_string())?;
            println!(
                "{}: {} jobs ({} new, {} already in the database, {} of them finished)",
                s.name,
                s.jobs.len(),
                r.new,
                r.existing,
                r.finished
            );
            for line in crate::output::submitted::edit_lines(&s.name, &r) {
                println!("  {line}");
            }
        }
        Ok(())
    })
}

/// Checks jobs' memory against Slurm's nodes (of `partition`, or all), not this machine.
fn bound_memory_by_slurm(partition: Option<&str>) -> Result<(), ExitCode> {
    match crate::exec::slurm::memory_bound(partition) {
        Ok(b) => {
            crate::scene::run_jobs_on(b);
            Ok(())
        }
        Err(e) => Err(bad_input(&format!(
            "--executor slurm: cannot read the memory of Slurm's nodes: {e}"
        ))),
    }
}
