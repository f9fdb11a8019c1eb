//! A study file as TOML gives it: `[study]`, `[base]`, `[[sub]]`, `[profile.NAME]`,
//! `[[ladder]]`, `[[stability]]` and `[slurm]`, each value with its span for error messages. Checking
//! and expansion happen in `study` (sweeps, dependencies) and `analyses` (the tables).

use serde::Deserialize;
use std::collections::BTreeMap;
use toml::Spanned;

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct StudyToml {
    pub(super) study: Spanned<HeaderToml>,
    #[serde(default)]
    pub(super) base: BTreeMap<Spanned<String>, Spanned<toml::Value>>,
    #[serde(default)]
    pub(super) sub: Vec<Spanned<SubToml>>,
    #[serde(default)]
    pub(super) profile: BTreeMap<Spanned<String>, Spanned<ProfileToml>>,
    #[serde(default)]
    pub(super) ladder: Vec<Spanned<super::analyses::LadderSpec>>,
    #[serde(default)]
    pub(super) stability: Vec<Spanned<super::analyses::StabilitySpec>>,
    #[serde(default)]
    pub(super) slurm: Option<Spanned<BTreeMap<Spanned<String>, Spanned<toml::Value>>>>,
}

/// A named variant of a study: the same sweeps with other base numerics and at most
/// `max_cycles` cycles per job (e.g. `[profile.quick]` for smoke tests).
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct ProfileToml {
    #[serde(default)]
    pub(super) description: Option<String>,
    #[serde(default)]
    pub(super) base: BTreeMap<Spanned<String>, Spanned<toml::Value>>,
    #[serde(default)]
    pub(super) max_cycles: Option<Spanned<f64>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct HeaderToml {
    pub(super) name: Spanned<String>,
    pub(super) scene: Spanned<String>,
    #[serde(default)]
    pub(super) description: String,
    /// Retries of a diverged job, each at half the previous time step.
    #[serde(default)]
    pub(super) retry_diverged: Option<Spanned<i64>>,
    /// Retries of a failed job (a crash, not a divergence).
    #[serde(default)]
    pub(super) retry_failed: Option<Spanned<i64>>,
    /// Wall seconds between checkpoints.
    #[serde(default)]
    pub(super) checkpoint_seconds: Option<Spanned<f64>>,
    /// Jobs of higher priority start first.
    #[serde(default)]
    pub(super) priority: Option<i64>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct SubToml {
    pub(super) name: Spanned<String>,
    pub(super) mode: Spanned<String>,
    pub(super) cycles: Spanned<f64>,
    #[serde(default)]
    pub(super) combine: Option<Spanned<String>>,
    #[serde(default)]
    pub(super) set: BTreeMap<Spanned<String>, Spanned<toml::Value>>,
    #[serde(default)]
    pub(super) sweep: BTreeMap<Spanned<String>, Spanned<toml::Value>>,
}
