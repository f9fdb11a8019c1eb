//! The `[study]` table: the study's name, scene and description, and its options (retries,
//! checkpoint interval, priority).

use super::error::Ctx;
use super::error::StudyError;
use super::file::HeaderToml;
use super::planned::StudyOptions;
use crate::scene::Scene;
use toml::Spanned;

/// The `[study]` table, checked.
pub(super) struct Header {
    pub(super) name: String,
    pub(super) scene: Scene,
    pub(super) description: String,
    pub(super) options: StudyOptions,
}

/// Checks the `[study]` table.
pub(super) fn read(cx: &Ctx, header: &HeaderToml) -> Result<Header, StudyError> {
    let scene = Scene::by_name(header.scene.get_ref())
        .map_err(|e| cx.err(header.scene.span(), "study.scene", e.to_string()))?;
    let name = header.name.get_ref().trim().to_string();
    if name.is_empty() || name.contains(char::is_whitespace) {
        return Err(cx.err(
            header.name.span(),
            "study.name",
            "must be a non-empty name without spaces",
        ));
    }
    let count = |v: &Option<Spanned<i64>>, key: &str| -> Result<u32, StudyError> {
        match v {
            None => Ok(0),
            Some(s) if (0..=10).contains(s.get_ref()) => Ok(*s.get_ref() as u32),
            Some(s) => Err(cx.err(s.span(), key, "must be between 0 and 10")),
        }
    };
    let checkpoint_seconds = match &header.checkpoint_seconds {
        None => 120.0,
        Some(s) if s.get_ref().is_finite() && *s.get_ref() > 0.0 => *s.get_ref(),
        Some(s) => return Err(cx.err(s.span(), "study.checkpoint_seconds", "must be positive")),
    };
    Ok(Header {
        name,
        scene,
        description: header.description.clone(),
        options: StudyOptions {
            retry_diverged: count(&header.retry_diverged, "study.retry_diverged")?,
            retry_failed: count(&header.retry_failed, "study.retry_failed")?,
            checkpoint_seconds,
            priority: header.priority.unwrap_or(0),
        },
    })
}
