//! A recording's `index.csv`: the parser never panics, and every file it keeps stays inside
//! the recording (relative, no `..`).
#![no_main]

use libfuzzer_sys::fuzz_target;
use std::path::{Component, Path};

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let index = freespace_host::io::recording::Index::parse(text, Path::new("index.csv"), 4);
    for f in index.files() {
        assert!(Path::new(f)
            .components()
            .all(|c| matches!(c, Component::Normal(_) | Component::CurDir)));
    }
});
