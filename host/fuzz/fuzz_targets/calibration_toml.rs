//! A native calibration file's text: `parse_toml` never panics.
#![no_main]

use libfuzzer_sys::fuzz_target;
use std::path::Path;

fuzz_target!(|data: &[u8]| {
    if let Ok(text) = std::str::from_utf8(data) {
        let _ = freespace_host::setup::camera_file::parse_toml(text, Path::new("cam.toml"));
    }
});
