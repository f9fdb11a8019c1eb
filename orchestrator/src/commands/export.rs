//! `jellybatch export --csv`: finished jobs as CSV, one row per job.

use super::exit::{parse_filter, say, with_selection};
use crate::db;
use crate::model::filter::Filter;
use std::path::Path;
use std::process::ExitCode;

/// Writes the jobs of `studies` (all if none), or those `filter` selects, to `output` or
/// to standard output.
pub fn export(
    db: &Path,
    studies: &[String],
    output: Option<&Path>,
    filter: Option<&str>,
) -> ExitCode {
    match parse_filter(filter) {
        Ok(f) => with_selection(db, |d| export_csv(d, studies, f.as_ref(), output)),
        Err(code) => code,
    }
}

/// `export --csv`: the table to a file (with its `columns.json` beside it) or to stdout.
fn export_csv(
    d: &db::Db,
    studies: &[String],
    filter: Option<&Filter>,
    output: Option<&Path>,
) -> Result<(), String> {
    let table = crate::output::export::table(d, studies, filter)?;
    match output {
        Some(p) => {
            solver::checkpoint::write_atomically(p, table.csv.as_bytes())
                .map_err(|e| e.to_string())?;
            // `ch4.csv` → `ch4.columns.json`: exports side by side keep their own.
            let columns = p.with_extension("columns.json");
            solver::checkpoint::write_atomically(&columns, table.columns_json().as_bytes())
                .map_err(|e| e.to_string())?;
            say(&format!(
                "{} rows to {} (columns: {})",
                table.rows,
                p.display(),
                columns.display()
            ));
        }
        None => print!("{}", table.csv),
    }
    Ok(())
}
