//! Any map encodes into its worst-case buffer and decodes to the same header and cells, in
//! whichever encoding the encoder picks.
#![no_main]

use freespace_core::map::OccupancyMap;
use freespace_core::wire::{self, FrameMeta, MapFrame, SizeLimit};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let [a, b, rest @ ..] = data else {
        return;
    };
    let (cols, rows) = (1 + (*a as u32 % 96), 1 + (*b as u32 % 96));
    let cells = (cols * rows) as usize;
    let mut storage = vec![0u8; cells + 1];
    // The input's bytes as runs: each byte a state (low 2 bits, 3 counts as unknown) and a
    // run length (high 6 bits), so that long runs and noise both occur.
    let mut i = 0;
    for &x in rest.iter().cycle().take(if rest.is_empty() { 0 } else { cells }) {
        if i == cells {
            break;
        }
        let run = (1 + usize::from(x >> 2)).min(cells - i);
        storage[i..i + run].fill((x & 3).min(2));
        i += run;
    }
    let mut map = OccupancyMap::from_storage(cols, rows, storage).unwrap();
    let meta = FrameMeta {
        site_id: u32::from_le_bytes([*a, *b, 0, 1]),
        seq: rest.len() as u32,
        timestamp_us: u64::MAX - rest.len() as u64,
    };
    let mut out = vec![0u8; wire::max_frame_len(cells)];
    let n = wire::encode_frame(&meta, &map, &mut out).unwrap();
    assert_eq!(out[n - 1], 0);
    assert!(!out[..n - 1].contains(&0));
    let f = MapFrame::decode_limited(&mut out[..n - 1], SizeLimit::Exactly { cols, rows }).unwrap();
    assert_eq!(f.header().meta, meta);
    assert!(f.cells().eq(map.cells()));
    let want: Vec<u8> = map.as_bytes().to_vec();
    map.cells_mut().fill(1);
    f.write_map(&mut map).unwrap();
    assert_eq!(map.as_bytes(), &want[..]);
});
