//! An OpenCV FileStorage text (YAML or XML): the parser never panics, and a matrix it returns
//! holds exactly rows x cols values.
#![no_main]

use libfuzzer_sys::fuzz_target;
use std::path::Path;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    for name in ["c.yml", "c.xml"] {
        if let Ok(s) = freespace_host::calibrate::opencv::parse(text, Path::new(name)) {
            for key in ["camera_matrix", "distortion_coefficients", "rvec", "tvec", "m"] {
                if let Some(m) = s.matrix(key) {
                    assert_eq!(Some(m.data.len()), m.rows.checked_mul(m.cols));
                }
            }
        }
    }
});
