//! `StaticLayer::load` on raw bytes and with the CRC rewritten (so that it reaches the size
//! and content checks): never a panic; a record that loads saves to a record that loads to
//! the same static and pinned cells.
#![no_main]

use freespace_core::layers::statics::StaticLayer;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    // The layer's size from the record's own header when there is one, else a small one.
    let dim = |o: usize| {
        data.get(o..o + 4)
            .map(|b| u32::from_le_bytes([b[0], b[1], b[2], b[3]]))
            .unwrap_or(3)
    };
    let (mut cols, mut rows) = (dim(8), dim(12));
    if cols == 0 || rows == 0 || cols as u64 * rows as u64 > 1 << 16 {
        (cols, rows) = (7, 5);
    }
    let n = (cols * rows) as usize;
    let mut layer = StaticLayer::new(cols, rows, 3, 3, vec![0u16; n]).unwrap();
    let _ = layer.load(data);
    let mut fixed = data.to_vec();
    if fixed.len() >= 4 {
        let body = fixed.len() - 4;
        let crc = freespace_luts::CRC.checksum(&fixed[..body]);
        fixed[body..].copy_from_slice(&crc.to_le_bytes());
    }
    if layer.load(&fixed).is_ok() {
        let mut saved = vec![0u8; layer.saved_len()];
        layer.save(&mut saved).unwrap();
        let mut again = StaticLayer::new(cols, rows, 3, 3, vec![0u16; n]).unwrap();
        again.load(&saved).unwrap();
        for i in 0..n {
            assert_eq!(again.is_static(i), layer.is_static(i));
            assert_eq!(again.is_pinned(i), layer.is_pinned(i));
        }
    }
});
