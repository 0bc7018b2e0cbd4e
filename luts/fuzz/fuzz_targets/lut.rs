//! `Lut::parse` on raw bytes and on the same bytes with length and CRC rewritten: never a
//! panic; a LUT that parses answers every accessor without panicking.
#![no_main]

use freespace_luts::Lut;
use libfuzzer_sys::fuzz_target;

mod fix;

fn exercise(lut: &Lut<'_>) {
    let _ = (lut.cols(), lut.rows(), lut.cell_sentinel(), lut.camera_count());
    for c in 0..lut.camera_count() {
        let _ = lut.camera(c);
        if let Some(t) = lut.image_table(c) {
            let _ = t.iter().fold(0u64, |a, x| a.wrapping_add(x as u64));
        }
    }
}

fuzz_target!(|data: &[u8]| {
    if let Ok(lut) = Lut::parse(data) {
        exercise(&lut);
    }
    let mut fixed = data.to_vec();
    fix::fix_records(&mut fixed);
    if let Ok(lut) = Lut::parse(&fixed) {
        exercise(&lut);
    }
});
