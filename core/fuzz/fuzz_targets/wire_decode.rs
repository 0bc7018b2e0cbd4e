//! `MapFrame::decode` on raw COBS bytes, and on the input taken as a raw frame with a valid
//! CRC appended and COBS-encoded (so that it reaches the header and payload checks), with and
//! without a size limit: never a panic; a frame that decodes yields exactly its cells.
#![no_main]

use freespace_core::wire::{MapFrame, SizeLimit};
use libfuzzer_sys::fuzz_target;

fn exercise(frame: &mut [u8], limit: SizeLimit) {
    if let Ok(f) = MapFrame::decode_limited(frame, limit) {
        let h = *f.header();
        let n = h.cols as u64 * h.rows as u64;
        if let SizeLimit::AtMost(max) = limit {
            assert!(n <= max as u64);
        }
        // Counting every cell of a huge run-length frame takes long: only small ones.
        if n <= 1 << 16 {
            assert_eq!(f.cells().count() as u64, n);
        }
    }
}

fuzz_target!(|data: &[u8]| {
    let Some((&mode, rest)) = data.split_first() else {
        return;
    };
    let limit = if mode & 1 == 0 {
        SizeLimit::AtMost(1 << 16)
    } else {
        SizeLimit::Exactly { cols: 16, rows: 8 }
    };
    let mut raw = rest.to_vec();
    exercise(&mut raw, limit);
    // As a raw frame with its CRC, COBS-encoded.
    let mut body = rest.to_vec();
    body.extend_from_slice(&freespace_luts::CRC.checksum(rest).to_le_bytes());
    let mut enc = vec![0u8; cobs::max_encoding_length(body.len())];
    let n = cobs::encode(&body, &mut enc);
    exercise(&mut enc[..n], limit);
    if mode & 2 != 0 {
        let mut enc2 = enc[..n].to_vec();
        let _ = MapFrame::decode(&mut enc2).map(|f| f.cell_count());
    }
});
