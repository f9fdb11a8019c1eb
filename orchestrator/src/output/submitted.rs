//! What `submit` says beyond its counts: the jobs an edit of the study dropped and what
//! became of them, jobs an earlier edit cancelled that are back, and results the database
//! holds from another version of the code.

use crate::db::SubmitSummary;
use crate::platform::provenance::CODE_VERSION;

/// The lines `submit` prints under a study's count line (none when nothing needs saying).
pub fn edit_lines(study: &str, r: &SubmitSummary) -> Vec<String> {
    let mut out = Vec::new();
    if r.removed > 0 {
        let mut parts = Vec::new();
        if r.removed_cancelled > 0 {
            parts.push(format!(
                "{} queued cancelled (no other study holds them)",
                r.removed_cancelled
            ));
        }
        if r.removed_kept > 0 {
            parts.push(format!(
                "{} queued kept (--keep-removed; not run while no study holds them)",
                r.removed_kept
            ));
        }
        if r.removed_running > 0 {
            parts.push(format!(
                "{} running (its attempt ends as it would; nothing follows it)",
                r.removed_running
            ));
        }
        if r.removed_shared > 0 {
            parts.push(format!("{} held by another study", r.removed_shared));
        }
        let finished =
            r.removed - r.removed_cancelled - r.removed_kept - r.removed_running - r.removed_shared;
        if finished > 0 {
            parts.push(format!(
                "{finished} finished or cancelled (their results stay in the database)"
            ));
        }
        out.push(format!(
            "the edit removed {} jobs from {study}: {}",
            r.removed,
            parts.join(", ")
        ));
    }
    if r.restored > 0 {
        out.push(format!(
            "{} jobs an earlier edit had cancelled are queued again",
            r.restored
        ));
    }
    if !r.other_code.is_empty() {
        let mut versions: Vec<&str> = r.other_code.iter().map(|(_, v)| v.as_str()).collect();
        versions.sort_unstable();
        versions.dedup();
        out.push(format!(
            "warning: {} finished jobs hold results made by another code version ({}; this is {CODE_VERSION}); `jellybatch retry --key KEY` does not redo a succeeded job: to recompute, use another database",
            r.other_code.len(),
            versions.join(", ")
        ));
    }
    out
}
