//! Study files: TOML that names a scene, its base parameters and sub-studies of sweeps,
//! parsed, checked and expanded into jobs before anything touches the database.
//!
//! ```toml
//! [study]
//! name = "ch3-tiny"
//! scene = "ch3"
//!
//! [base]                         # scene parameters for every job
//! cells_per_length = 16
//!
//! [[sub]]
//! name = "fv"
//! mode = "free-vibration"
//! cycles = 2
//! [sub.sweep]
//! kb_scale = { pow = 2, from = -1, to = 1 }
//!
//! [[sub]]
//! name = "drive"
//! mode = "driven"
//! cycles = 3
//! [sub.sweep]
//! f = [1.0, { result_of = "fv", metric = "vibration.natural_frequency", where = { kb_scale = 1 } }]
//! force_scale = { start = 0.5, stop = 1.0, n = 2 }
//! ```
//!
//! Every error names the file, line, column and key (`file:line:col: key: reason`).
//!
//! One file per element of the file: `header` (`[study]`), `profiles` (`[profile.*]`),
//! `subs` (`[base]`, `[[sub]]`), `sweeps` (`[sub.sweep]` axes), `dependencies`
//! (`result_of` values and the job order), [`analyses`] (`[[ladder]]`, `[[stability]]`),
//! `slurm` (`[slurm]`).

pub mod analyses;
mod dependencies;
mod error;
mod file;
mod header;
mod planned;
mod profiles;
mod slurm;
mod subs;
mod sweeps;

pub use error::StudyError;
use error::{key_at, Ctx};
use file::StudyToml;
pub use planned::{PlannedJob, Study, StudyOptions};

use std::path::Path;

/// Reads and expands a study file.
pub fn load(path: &Path) -> Result<Study, StudyError> {
    load_profile(path, None)
}

/// Reads and expands a study file under a profile (`None`: the file as written). The
/// profile's study is named `<name>-<profile>`, so its jobs and results stay apart.
pub fn load_profile(path: &Path, profile: Option<&str>) -> Result<Study, StudyError> {
    let text = std::fs::read_to_string(path).map_err(|e| StudyError {
        file: path.to_path_buf(),
        line: 0,
        col: 0,
        key: String::new(),
        reason: format!("cannot read: {e}"),
    })?;
    parse_profile(path, &text, profile)
}

/// Parses and expands study text (`path` is used in messages).
pub fn parse(path: &Path, text: &str) -> Result<Study, StudyError> {
    parse_profile(path, text, None)
}

/// [`parse`] under a profile (see [`load_profile`]).
pub fn parse_profile(path: &Path, text: &str, profile: Option<&str>) -> Result<Study, StudyError> {
    let cx = Ctx { path, text };
    let raw: StudyToml = toml::from_str(text).map_err(|e| {
        let span = e.span().unwrap_or(0..0);
        let mut reason = e.message().to_string();
        if let Some(k) = reason.strip_prefix("missing field ") {
            reason = format!("missing key {k}");
        }
        cx.err(span.clone(), &key_at(text, span.start), reason)
    })?;
    let header = header::read(&cx, raw.study.get_ref())?;
    let profile = profile
        .map(|name| profiles::select(&cx, &raw, name))
        .transpose()?;
    if raw.sub.is_empty() {
        return Err(cx.err(
            raw.study.span(),
            "sub",
            "a study needs at least one [[sub]] table",
        ));
    }
    let params = subs::Params::of(header.scene);
    let mut base = Vec::new();
    params.add_table(&cx, &raw.base, "base", &mut base)?;
    if let Some(p) = &profile {
        let section = format!("profile.{}.base", p.name);
        params.add_table(&cx, &p.table.base, &section, &mut base)?;
    }
    let max_cycles = profile.as_ref().map_or(f64::INFINITY, |p| p.max_cycles);
    let subs::Expanded {
        mut jobs,
        pending,
        sub_names,
        sub_modes,
    } = subs::expand(&cx, &params, &base, &raw.sub, max_cycles)?;
    let subs = dependencies::Subs {
        names: &sub_names,
        modes: &sub_modes,
    };
    let links = dependencies::link(&cx, header.scene, &params.keys, &mut jobs, &pending, &subs)?;
    analyses::check(
        &cx,
        header.scene,
        &params.keys,
        &raw.ladder,
        &raw.stability,
        &sub_modes,
        &sub_names,
    )?;
    let slurm = raw
        .slurm
        .as_ref()
        .map(|t| slurm::read(&cx, t.get_ref()))
        .transpose()?;
    let jobs = dependencies::order_and_key(&cx, jobs, &links)?;
    let (name, description) = match &profile {
        Some(p) => (
            p.study_name(&header.name),
            p.description(&header.description),
        ),
        None => (header.name, header.description),
    };
    Ok(Study {
        path: path.to_path_buf(),
        text: text.to_string(),
        name,
        description,
        scene: header.scene,
        options: header.options,
        slurm,
        subs: sub_names,
        profiles: raw.profile.keys().map(|k| k.get_ref().clone()).collect(),
        jobs,
    })
}
