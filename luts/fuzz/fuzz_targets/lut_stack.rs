//! `LutStack::parse` on raw bytes and with every record's length and CRC rewritten: never a
//! panic; the records of a stack that parses are each a LUT that parses.
#![no_main]

use freespace_luts::LutStack;
use libfuzzer_sys::fuzz_target;

mod fix;

fn check(bytes: &[u8]) {
    if let Ok(stack) = LutStack::parse(bytes) {
        let floor = stack.floor();
        let _ = (floor.cols(), floor.rows(), floor.camera_count());
        for plane in stack.planes() {
            assert_eq!((plane.cols(), plane.rows()), (floor.cols(), floor.rows()));
        }
    }
}

fuzz_target!(|data: &[u8]| {
    check(data);
    let mut fixed = data.to_vec();
    fix::fix_records(&mut fixed);
    check(&fixed);
});
