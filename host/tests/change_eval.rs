//! `freespace change-eval` as a user runs it: skipped with a reason when the shared data set is
//! absent, one JSON document with `--json`, and on the shared CDnet highway subset (when
//! present) an exit code that follows the headline.

use std::path::PathBuf;
use std::process::{Command, Output};

fn freespace(args: &[&str], shared: Option<&std::path::Path>) -> Output {
    let mut c = Command::new(env!("CARGO_BIN_EXE_freespace"));
    c.args(args);
    match shared {
        Some(p) => c.env("FREESPACE_SHARED", p),
        None => c.env_remove("FREESPACE_SHARED"),
    };
    c.output().expect("run freespace")
}

#[test]
fn absent_data_set_is_skipped_with_a_reason() {
    let empty = tempfile::tempdir().unwrap();
    let o = freespace(&["change-eval"], Some(empty.path()));
    assert_eq!(o.status.code(), Some(0));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.starts_with("skipping: ") && err.contains("cdnet-highway-subset"),
        "{err}"
    );
    let o = freespace(&["change-eval", "--json"], Some(empty.path()));
    assert_eq!(o.status.code(), Some(0));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert!(v["skipped"].as_str().unwrap().contains("FREESPACE_SHARED"));
}

/// The shared data root, as the library finds it, if the highway subset is there.
fn shared_root() -> Option<PathBuf> {
    freespace_host::reference_data::data_dir("cdnet-highway-subset")?;
    Some(freespace_host::reference_data::root())
}

#[test]
fn highway_json_is_one_document_and_the_exit_code_follows_the_headline() {
    let Some(root) = shared_root() else { return };
    let dir = tempfile::tempdir().unwrap();
    let png = dir.path().join("change.png");
    let o = freespace(
        &["change-eval", "--json", "--plot", png.to_str().unwrap()],
        Some(&root),
    );
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).expect("one JSON document");
    let tests = v["tests"].as_array().unwrap();
    let names: Vec<&str> = tests.iter().map(|t| t["name"].as_str().unwrap()).collect();
    assert_eq!(names, ["luminance", "colour", "shadow"]);
    for t in tests {
        assert_eq!(t["rows"].as_array().unwrap().len(), 255);
    }
    let met = v["headline"]["met"].as_bool().unwrap();
    assert_eq!(o.status.code(), Some(if met { 0 } else { 1 }));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("best F-measure per test"), "{err}");
    assert!(png.is_file());
}
