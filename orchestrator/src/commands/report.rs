//! `jellybatch report`, `recommend` and `plot-field`: tables and figures of finished jobs.

use super::exit::with_reader;
use crate::exec::fields;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

/// Prints the tables of `study` (or all) and writes its charts into `out` (default:
/// `reports/` beside the database), with `html` also one page.
pub fn report(db: &Path, study: Option<&str>, out: Option<PathBuf>, html: bool) -> ExitCode {
    with_reader(db, |d| {
        let out = out.unwrap_or_else(|| reports_beside(db));
        crate::output::report::run(d, study, &out, html).map(|_| ())
    })
}

/// Prints each ladder of `study` and the rung it recommends.
pub fn recommend(db: &Path, study: &str) -> ExitCode {
    use crate::output::report as r;
    with_reader(db, |d| {
        let ladders = r::ladders(d, study)?;
        if ladders.is_empty() {
            return Err(format!("study `{study}` declares no [[ladder]]"));
        }
        for e in &ladders {
            r::print_ladder(e);
            println!("{}", r::recommendation(e));
        }
        Ok(())
    })
}

/// Draws the job's snapshots nearest to `times` into `out` (default: `reports/` beside
/// the database).
pub fn plot_field(db: &Path, job: &str, times: &[f64], out: Option<PathBuf>) -> ExitCode {
    with_reader(db, |d| {
        let out = out.unwrap_or_else(|| reports_beside(db));
        let key = d.find_key(job).map_err(|e| e.to_string())?;
        let (_, _, _, studies) = d.job_overview(&key).map_err(|e| e.to_string())?;
        let about = format!(
            "{} {}",
            &key[..10],
            studies.first().map(String::as_str).unwrap_or("")
        );
        for png in fields::plot(&d.run_dir(&key), &key[..10], about.trim(), times, &out)? {
            println!("{} (and .svg)", png.display());
        }
        Ok(())
    })
}

/// `reports/` beside the database, where `report` and `plot-field` write by default (as
/// run output goes to `runs/` beside it).
fn reports_beside(db: &Path) -> PathBuf {
    db.parent()
        .filter(|p| !p.as_os_str().is_empty())
        .map_or_else(|| PathBuf::from("reports"), |p| p.join("reports"))
}
