//! A site file's text: `Site::parse` never panics (its calibration and mask files do not
//! exist here, so those are errors too).
#![no_main]

use libfuzzer_sys::fuzz_target;
use std::path::Path;

fuzz_target!(|data: &[u8]| {
    if let Ok(text) = std::str::from_utf8(data) {
        let _ = freespace_host::setup::site::Site::parse(text, Path::new("/nonexistent/site.toml"));
    }
});
