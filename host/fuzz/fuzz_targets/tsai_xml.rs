//! A Tsai camera XML file's text: `parse_tsai_xml` never panics.
#![no_main]

use libfuzzer_sys::fuzz_target;
use std::path::Path;

fuzz_target!(|data: &[u8]| {
    if let Ok(text) = std::str::from_utf8(data) {
        let _ = freespace_host::setup::camera_file::parse_tsai_xml(text, Path::new("View.xml"));
    }
});
