//! What the database's own tests share: a fresh database in a scratch folder, with one
//! small ch. 3 free-vibration study submitted.

use super::Db;
use crate::study::Study;
use std::path::{Path, PathBuf};

/// A new database in `jb-NAME-PID` under the temporary folder (what was there is removed),
/// with the study `NAME` submitted: one free-vibration sub over `kb_scale = [KB_SCALES]`.
/// Returns the database, the study and the folder, which the test removes when done.
pub(super) fn submitted(name: &str, kb_scales: &str) -> (Db, Study, PathBuf) {
    let dir = std::env::temp_dir().join(format!("jb-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let mut db = Db::open(&dir.join("jb.db")).unwrap();
    let text = format!(
        r#"
[study]
name = "{name}"
scene = "ch3"
[base]
cells_per_length = 24
domain = [2, 2.5]
[[sub]]
name = "fv"
mode = "free-vibration"
cycles = 1
[sub.sweep]
kb_scale = [{kb_scales}]
"#
    );
    let study = crate::study::parse(Path::new(&format!("{name}.toml")), &text).unwrap();
    db.submit(&study).unwrap();
    (db, study, dir)
}
