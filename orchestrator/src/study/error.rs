//! Errors of a study file, with the file, line, column and key at fault.

use std::path::{Path, PathBuf};

/// A study-file error with its position: `file:line:col: key: reason` (`(file)` for no key).
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error("{}:{line}:{col}: {}: {reason}", file.display(), if key.is_empty() { "(file)" } else { key })]
pub struct StudyError {
    /// The file.
    pub file: PathBuf,
    /// 1-based line (0 when unknown).
    pub line: usize,
    /// 1-based column.
    pub col: usize,
    /// The key at fault.
    pub key: String,
    /// Why.
    pub reason: String,
}

/// The file being read, for error positions.
pub(super) struct Ctx<'a> {
    pub(super) path: &'a Path,
    pub(super) text: &'a str,
}

impl Ctx<'_> {
    /// An error at `span` of the text, for `key`.
    pub(super) fn err(
        &self,
        span: std::ops::Range<usize>,
        key: &str,
        reason: impl Into<String>,
    ) -> StudyError {
        let (line, col) = line_col(self.text, span.start);
        StudyError {
            file: self.path.to_path_buf(),
            line,
            col,
            key: key.to_string(),
            reason: reason.into(),
        }
    }
}

pub(super) fn line_col(text: &str, offset: usize) -> (usize, usize) {
    let offset = offset.min(text.len());
    let before = &text[..offset];
    let line = before.matches('\n').count() + 1;
    let col = before.len() - before.rfind('\n').map(|i| i + 1).unwrap_or(0) + 1;
    (line, col)
}

/// The key a TOML error points at: the word under the span, or the key of its line.
pub(super) fn key_at(text: &str, offset: usize) -> String {
    let key = key_at_full(text, offset);
    // A line of garbage is not a key to echo whole.
    if key.chars().count() > 60 {
        format!("{}…", key.chars().take(60).collect::<String>())
    } else {
        key
    }
}

fn key_at_full(text: &str, offset: usize) -> String {
    let offset = offset.min(text.len());
    let start = text[..offset].rfind('\n').map(|i| i + 1).unwrap_or(0);
    let end = text[offset..]
        .find('\n')
        .map(|i| offset + i)
        .unwrap_or(text.len());
    let line = text[start..end].trim();
    if let Some(section) = line.strip_prefix('[') {
        return section
            .trim_matches(|c| c == '[' || c == ']')
            .trim()
            .to_string();
    }
    let word: String = text[offset..]
        .chars()
        .take_while(|c| c.is_alphanumeric() || *c == '_' || *c == '-' || *c == '.')
        .collect();
    match line.split_once('=') {
        Some((k, _)) if !k.trim().is_empty() => k.trim().to_string(),
        _ => word,
    }
}
