//! `[profile.NAME]` tables: a named variant of a study (other base numerics, at most
//! `max_cycles` cycles per job) whose study is named `<name>-<profile>`, so its jobs and
//! results stay apart from the file's own.

use super::error::Ctx;
use super::error::StudyError;
use super::file::{ProfileToml, StudyToml};

/// The profile a study is read under.
pub(super) struct Profile<'a> {
    /// Its name.
    pub(super) name: &'a str,
    /// Its table.
    pub(super) table: &'a ProfileToml,
    /// Cycles per job at most.
    pub(super) max_cycles: f64,
}

/// The profile called `name` of the file, checked.
pub(super) fn select<'a>(
    cx: &Ctx,
    raw: &'a StudyToml,
    name: &'a str,
) -> Result<Profile<'a>, StudyError> {
    let names: Vec<String> = raw.profile.keys().map(|k| k.get_ref().clone()).collect();
    let Some((_, table)) = raw.profile.iter().find(|(k, _)| k.get_ref() == name) else {
        return Err(cx.err(
            0..0,
            &format!("profile.{name}"),
            if names.is_empty() {
                "the file defines no [profile.*] tables".to_string()
            } else {
                format!("no such profile; the file defines: {}", names.join(", "))
            },
        ));
    };
    let table = table.get_ref();
    let mut max_cycles = f64::INFINITY;
    if let Some(m) = &table.max_cycles {
        if !(m.get_ref().is_finite() && *m.get_ref() > 0.0) {
            return Err(cx.err(
                m.span(),
                &format!("profile.{name}.max_cycles"),
                "must be a positive number of cycles",
            ));
        }
        max_cycles = *m.get_ref();
    }
    Ok(Profile {
        name,
        table,
        max_cycles,
    })
}

impl Profile<'_> {
    /// The study's name under the profile.
    pub(super) fn study_name(&self, name: &str) -> String {
        format!("{name}-{}", self.name)
    }

    /// The study's description under the profile.
    pub(super) fn description(&self, description: &str) -> String {
        self.table
            .description
            .clone()
            .unwrap_or_else(|| format!("{description} (profile {})", self.name))
    }
}
