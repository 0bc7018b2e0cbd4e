//! The deframer after any garbage: once a delimiter and a valid frame follow, that frame comes
//! back decoded, with its cells, whatever came before.
#![no_main]

use freespace_core::map::{Cell, OccupancyMap};
use freespace_core::wire::{self, Deframer, FrameMeta, SizeLimit};
use libfuzzer_sys::fuzz_target;

const COLS: u32 = 12;
const ROWS: u32 = 7;
const CELLS: usize = (COLS * ROWS) as usize;

fuzz_target!(|data: &[u8]| {
    let mut storage = vec![0u8; CELLS + 1];
    for (i, c) in storage[..CELLS].iter_mut().enumerate() {
        *c = data.get(i).map_or(0, |b| b % 3);
    }
    let map = OccupancyMap::from_storage(COLS, ROWS, storage).unwrap();
    let meta = FrameMeta {
        site_id: 5,
        seq: data.len() as u32,
        timestamp_us: 9,
    };
    let mut frame = vec![0u8; wire::max_frame_len(CELLS)];
    let n = wire::encode_frame(&meta, &map, &mut frame).unwrap();
    let limit = SizeLimit::Exactly {
        cols: COLS,
        rows: ROWS,
    };
    let mut d = Deframer::with_limit(vec![0u8; wire::max_frame_len(CELLS)], limit);
    for &b in data {
        let _ = d.push(b);
    }
    let _ = d.push(0);
    let mut last = None;
    for &b in &frame[..n] {
        if let Some(r) = d.push(b) {
            last = Some(r.map(|f| (*f.header(), f.cells().collect::<Vec<Cell>>())));
        }
    }
    let (h, cells) = last.expect("the frame's delimiter closes it").expect("the frame decodes");
    assert_eq!(h.meta, meta);
    assert!(cells.iter().copied().eq(map.cells()));
});
