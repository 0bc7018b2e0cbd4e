//! Locating the shared test data that lives beside a checkout, never inside it.
//!
//! Real calibrations and labelled frames are research data that the repository must not carry.
//! Tests look for them in `$FREESPACE_SHARED/data/<name>` when that variable is set, else in
//! `../shared/data/<name>` next to the workspace root; when the folder is absent the test says
//! so and skips.

use std::path::PathBuf;

/// The root of the shared material: `$FREESPACE_SHARED`, or `../shared` beside the workspace.
pub fn root() -> PathBuf {
    match std::env::var_os("FREESPACE_SHARED") {
        Some(p) => PathBuf::from(p),
        None => PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../../shared")),
    }
}

/// The shared data set `name` (a folder of `data/`), or `None` after printing why a test that
/// needs it is skipped.
pub fn data_dir(name: &str) -> Option<PathBuf> {
    let dir = root().join("data").join(name);
    if dir.is_dir() {
        Some(dir)
    } else {
        eprintln!(
            "skipping: shared data set `{name}` not found at {} (set FREESPACE_SHARED to its root)",
            dir.display()
        );
        None
    }
}
