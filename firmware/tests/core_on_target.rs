//! Unit tests of `freespace-core` on the target (Cortex-M4F under QEMU, defmt-test): the
//! embedded LUT's checked view, the streaming kernel against the frame-based kernel, evidence
//! fusion, and the wire format's round trip and rejection of corrupt frames. A failed
//! assertion exits QEMU with status 1.
#![no_std]
#![no_main]

use freespace_firmware as _;

use freespace_core::evidence::Evidence;
use freespace_core::kernel::{compute, FrameSet, Variant};
use freespace_core::map::{Cell, OccupancyMap};
use freespace_core::stream::StreamKernel;
use freespace_core::wire::{self, Deframer, FrameMeta, WireError};
use freespace_firmware::{BACKGROUNDS, CAMERAS, CELLS, HEIGHT, LUT, WIDTH};
use freespace_luts::{Lut, LutError};

const PIXELS: usize = WIDTH * HEIGHT;

fn lut() -> Lut<'static> {
    defmt::unwrap!(Lut::parse(LUT))
}

fn backgrounds() -> [&'static [u8]; CAMERAS] {
    core::array::from_fn(|c| &BACKGROUNDS[c * PIXELS..(c + 1) * PIXELS])
}

/// Live images: the backgrounds with a dark box in every camera (a different place each).
fn live() -> &'static mut [u8; CAMERAS * PIXELS] {
    let live =
        defmt::unwrap!(cortex_m::singleton!(: [u8; CAMERAS * PIXELS] = [0; CAMERAS * PIXELS]));
    live.copy_from_slice(BACKGROUNDS);
    for c in 0..CAMERAS {
        for y in 100 + 10 * c..150 + 10 * c {
            for x in 120..180 + 5 * c {
                live[c * PIXELS + y * WIDTH + x] = 30;
            }
        }
    }
    live
}

#[defmt_test::tests]
mod tests {
    use super::*;

    #[test]
    fn the_embedded_lut_parses_and_a_damaged_one_does_not() {
        let lut = lut();
        defmt::assert_eq!(lut.camera_count(), CAMERAS);
        defmt::assert_eq!(lut.cell_count(), CELLS);
        defmt::assert!(matches!(
            Lut::parse(&LUT[..LUT.len() - 1]),
            Err(LutError::Truncated { .. })
        ));
        defmt::assert_eq!(Lut::parse(&LUT[1..]).err(), Some(LutError::BadMagic));
    }

    #[test]
    fn streaming_equals_the_frame_kernel_and_evidence_fuses() {
        let lut = lut();
        let bg = backgrounds();
        let live = live();
        let l: [&[u8]; CAMERAS] = core::array::from_fn(|c| &live[c * PIXELS..(c + 1) * PIXELS]);
        let frames = defmt::unwrap!(FrameSet::new(&lut, &l, &bg));
        let (want, build, front) = defmt::unwrap!(cortex_m::singleton!(:
            ([u8; CELLS + 1], [u8; CELLS + 1], [u8; CELLS + 1]) =
            ([0; CELLS + 1], [0; CELLS + 1], [0; CELLS + 1])));
        let mut want = defmt::unwrap!(OccupancyMap::new(160, 120, &mut want[..]));
        defmt::unwrap!(compute(&frames, Variant::ImageSentinel, &mut want));
        defmt::assert!(want.count(Cell::Occupied) > 0);
        let mut k: StreamKernel<'_, &mut [u8], CAMERAS> =
            defmt::unwrap!(StreamKernel::new(&lut, &bg, &mut build[..], &mut front[..]));
        k.begin_frame();
        // Cameras interleaved, camera 2 bottom-up.
        for r in 0..HEIGHT {
            for c in [3, 1, 0, 2] {
                let row = if c == 2 { HEIGHT - 1 - r } else { r };
                let px = &l[c][row * WIDTH..(row + 1) * WIDTH];
                defmt::unwrap!(k.push_line(c, row, px));
            }
        }
        defmt::assert!(k.finish_frame().is_complete());
        defmt::assert!(*k.map() == want);

        let (a, b) = defmt::unwrap!(cortex_m::singleton!(:
            ([u8; 4800], [u8; 4800]) = ([0; 4800], [0; 4800])));
        let mut fused = defmt::unwrap!(Evidence::new(CELLS, &mut a[..]));
        let mut one = defmt::unwrap!(Evidence::new(CELLS, &mut b[..]));
        for c in [2, 0, 3, 1] {
            one.clear();
            defmt::unwrap!(one.add_camera(&lut, c, l[c], bg[c]));
            defmt::unwrap!(fused.merge(&one));
        }
        let mut check = defmt::unwrap!(OccupancyMap::new(160, 120, [0u8; CELLS + 1]));
        defmt::unwrap!(fused.write_map(&mut check));
        defmt::assert!(check == want);
    }

    #[test]
    fn wire_frames_round_trip_and_corruption_is_rejected() {
        let mut cells = [Cell::Free as u8; 401];
        cells[17] = Cell::Occupied as u8;
        cells[399] = Cell::Unknown as u8;
        let map = defmt::unwrap!(OccupancyMap::from_storage(20, 20, &mut cells[..]));
        let meta = FrameMeta {
            site_id: 7,
            seq: 3,
            timestamp_us: 120_000,
        };
        let mut out = [0u8; wire::max_frame_len(400)];
        let n = defmt::unwrap!(wire::encode_frame(&meta, &map, &mut out));
        let mut bad = out;
        bad[n / 2] ^= 0x21;
        let mut d = Deframer::new([0u8; wire::max_frame_len(400)]);
        let mut results = 0;
        for &byte in bad[..n].iter().chain(&out[..n]) {
            if let Some(r) = d.push(byte) {
                results += 1;
                match r {
                    Ok(f) => {
                        defmt::assert_eq!(f.header().meta, meta);
                        defmt::assert!(f.cells().eq(map.cells()));
                    }
                    Err(e) => defmt::assert!(e != WireError::Overflow),
                }
            }
        }
        defmt::assert!(results >= 2);
    }
}
