//! Unit tests of `freespace-core` on the target (Cortex-M4F under QEMU, defmt-test): the
//! embedded LUT's checked view, the streaming kernel against the frame-based kernel, evidence
//! fusion, the wire format's round trip and rejection of corrupt frames, and the long-term
//! layers (blocks against a plain reference, filter, static layer, obstacles, tracking) in
//! fixed storage; map and layer sizes whose product overflows 32 bits as typed errors; and
//! the firmware's uptime clock across SysTick wraps. A failed assertion exits QEMU with
//! status 1.
#![no_std]
#![no_main]

use freespace_firmware as _;

use freespace_core::evidence::Evidence;
use freespace_core::kernel::{compute, FrameSet, Variant};
use freespace_core::layers::active::ActiveUpdate;
use freespace_core::layers::blocks::{BlockRule, Blocks};
use freespace_core::layers::filter::{FilterParams, TemporalFilter};
use freespace_core::layers::obstacles::ObstacleSet;
use freespace_core::layers::statics::{StaticError, StaticLayer};
use freespace_core::layers::tracking::{TrackParams, Tracker};
use freespace_core::map::{Cell, Grid, MapError, OccupancyMap};
use freespace_core::stream::StreamKernel;
use freespace_core::wire::{self, Deframer, FrameMeta, WireError};
use freespace_firmware::{
    backgrounds, start_clock, uptime_ticks, BACKGROUNDS, CAMERAS, CELLS, COLS, HEIGHT, LUT, ROWS,
    WIDTH,
};
use freespace_luts::{Lut, LutError};

const PIXELS: usize = WIDTH * HEIGHT;

fn lut() -> Lut<'static> {
    defmt::unwrap!(Lut::parse(LUT))
}

/// Live images: the backgrounds with a dark box in every camera (a different place each), and
/// an object on a patch of floor that every camera sees wholly (so some cells are occupied
/// whatever pixels the LUT gives them).
fn live(lut: &Lut<'_>) -> &'static mut [u8; CAMERAS * PIXELS] {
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
    // An object on the floor: every pixel of every camera on cells 70..90 x 50..70, by `L_I`
    // or an extra mapping, differs from its background by 128.
    let on_object =
        |cell: u32| (70..90).contains(&(cell % COLS)) && (50..70).contains(&(cell / COLS));
    for c in 0..CAMERAS {
        let table = lut.image_cells(c).into_iter().flat_map(|t| t.enumerate());
        let extras = lut.extras(c).into_iter().flat_map(|x| x.iter());
        let extras = extras.map(|(p, cell)| (p as usize, cell));
        for (p, _) in table.chain(extras).filter(|&(_, cell)| on_object(cell)) {
            let i = c * PIXELS + p;
            if let (Some(v), Some(&b)) = (live.get_mut(i), BACKGROUNDS.get(i)) {
                *v = b ^ 0x80;
            }
        }
    }
    live
}

/// Kernel map of the layers test: 160 x 120 cells of 12.5 mm, layer cells of 4 x 4 of them.
const KC: u32 = COLS;
const KR: u32 = ROWS;
const LC: u32 = KC / 4;
const LR: u32 = KR / 4;
const LCELLS: usize = (LC * LR) as usize;
const WORDS: usize = ActiveUpdate::<[u64; 0]>::storage_len(LC, LR);

/// Kernel map of frame `f`: free, with an unknown first column and an unknown 4 x 4 block,
/// a 16 x 16 square moving 3 cells a frame along x from column 8 (rows 40..56), and a
/// 12 x 12 square standing at columns 120..132, rows 80..92.
fn kernel_frame(f: u32, map: &mut OccupancyMap<&mut [u8]>) {
    let cells = map.cells_mut();
    cells.fill(Cell::Free as u8);
    let mut paint = |cols: core::ops::Range<u32>, rows: core::ops::Range<u32>, cell: Cell| {
        for r in rows {
            for c in cols.clone() {
                cells[(r * KC + c) as usize] = cell as u8;
            }
        }
    };
    paint(0..1, 0..KR, Cell::Unknown);
    paint(40..44, 100..104, Cell::Unknown);
    let x0 = 8 + 3 * f;
    paint(x0..x0 + 16, 40..56, Cell::Occupied);
    paint(120..132, 80..92, Cell::Occupied);
}

#[defmt_test::tests]
mod tests {
    use super::*;

    /// Starts the clock of the log's timestamps before the first test.
    #[init]
    fn init() {
        let core = defmt::unwrap!(cortex_m::Peripherals::take());
        start_clock(core.SYST);
    }

    #[test]
    fn the_clock_runs_forward_across_systick_wraps() {
        // Read back to back over wraps of SysTick (2^24 core clocks each): never backwards,
        // every wrap counted once. Two wraps with the exception free to run, then one with
        // interrupts masked (as while defmt logs), where only its pending bit tells.
        let forward_over = |wraps: u64| {
            let start = uptime_ticks();
            let mut last = start;
            while last - start < wraps << 24 {
                let now = uptime_ticks();
                defmt::assert!(now >= last, "clock went back from {} to {}", last, now);
                defmt::assert!(
                    now - last < 1 << 20,
                    "clock jumped from {} to {}",
                    last,
                    now
                );
                last = now;
            }
        };
        forward_over(2);
        cortex_m::interrupt::free(|_| forward_over(1));
    }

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
        let live = live(&lut);
        let l: [&[u8]; CAMERAS] = core::array::from_fn(|c| &live[c * PIXELS..(c + 1) * PIXELS]);
        let frames = defmt::unwrap!(FrameSet::new(&lut, &l, &bg));
        let (want, build, front) = defmt::unwrap!(cortex_m::singleton!(:
            ([u8; CELLS + 1], [u8; CELLS + 1], [u8; CELLS + 1]) =
            ([0; CELLS + 1], [0; CELLS + 1], [0; CELLS + 1])));
        let mut want = defmt::unwrap!(OccupancyMap::new(COLS, ROWS, &mut want[..]));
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
        let mut check = defmt::unwrap!(OccupancyMap::new(COLS, ROWS, [0u8; CELLS + 1]));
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

    #[test]
    fn long_term_layers_follow_a_moving_square_and_keep_a_standing_one() {
        let (fine, layer, active, filt, stat, words, obstacles, saved) =
            defmt::unwrap!(cortex_m::singleton!(:
            ([u8; CELLS + 1], [u8; LCELLS + 1], [u8; LCELLS + 1], [i8; LCELLS], [u16; LCELLS],
             [u64; WORDS], ObstacleSet<256, 16>, [u8; 512]) =
            ([0; CELLS + 1], [0; LCELLS + 1], [0; LCELLS + 1], [0; LCELLS], [0; LCELLS],
             [0; WORDS], ObstacleSet::new(), [0; 512])));
        let mut fine = defmt::unwrap!(OccupancyMap::new(KC, KR, &mut fine[..]));
        let mut layer = defmt::unwrap!(OccupancyMap::new(LC, LR, &mut layer[..]));
        let mut active = defmt::unwrap!(OccupancyMap::new(LC, LR, &mut active[..]));
        let mut filter = defmt::unwrap!(TemporalFilter::new(
            LCELLS,
            FilterParams::FREESPACE,
            &mut filt[..]
        ));
        let mut statics = defmt::unwrap!(StaticLayer::new(LC, LR, 10, 5, &mut stat[..]));
        let mut update = defmt::unwrap!(ActiveUpdate::new(LC, LR, &mut words[..]));
        let blocks = defmt::unwrap!(Blocks::new(BlockRule::for_cell_size(12.5, 50.0), KC, KR));
        defmt::assert_eq!(blocks.shape(), (LC, LR));
        let grid = Grid {
            origin_x: 0.0,
            origin_y: 0.0,
            cell_size: 50.0,
            cols: LC,
            rows: LR,
        };
        let mut tracker: Tracker<8> = Tracker::new(TrackParams::for_cell_size(50.0));
        let mut id = None;
        for f in 0..24 {
            kernel_frame(f, &mut fine);
            defmt::unwrap!(blocks.reduce(&fine, &mut layer));
            // Hoover and Olsen's rule (eq. 5) per block, cell by cell: free if one cell is
            // free, occupied if every viewed cell is, unknown if none is viewed.
            for br in 0..LR {
                for bc in 0..LC {
                    let (mut free, mut occ, mut seen) = (false, true, false);
                    for r in 4 * br..4 * br + 4 {
                        for c in 4 * bc..4 * bc + 4 {
                            match fine.get(c, r) {
                                Some(Cell::Free) => (free, seen) = (true, true),
                                Some(Cell::Occupied) => seen = true,
                                _ => {}
                            }
                            occ &= fine.get(c, r) != Some(Cell::Free);
                        }
                    }
                    let want = match (seen, free, occ) {
                        (false, _, _) => Cell::Unknown,
                        (true, true, _) => Cell::Free,
                        _ => Cell::Occupied,
                    };
                    defmt::assert_eq!(layer.get(bc, br), Some(want));
                }
            }
            defmt::unwrap!(update.update(&layer, &mut filter, &mut statics, &mut active, true));
            obstacles.extract_mask(update.obstacle_mask(), LC, &grid, 1);
            tracker.update(obstacles.obstacles());
            // The moving square's centre, mm.
            let x = (8.0 + 3.0 * f as f32 + 8.0) * 12.5;
            let y = 48.0 * 12.5;
            let near = tracker.tracks().iter().find(|t| {
                let (dx, dy) = (t.position[0] - x, t.position[1] - y);
                t.id != 0 && dx * dx + dy * dy < 100.0 * 100.0
            });
            if f >= 6 {
                let t = defmt::unwrap!(near);
                // One id from its confirmation on, moving along +x at about 37.5 mm a frame.
                defmt::assert_eq!(*id.get_or_insert(t.id), t.id);
                defmt::assert!(t.velocity[0] > 20.0 && t.velocity[0] < 60.0);
            }
        }
        // The standing square is static, the moving one never was.
        for r in 0..LR {
            for c in 0..LC {
                let i = (r * LC + c) as usize;
                let standing = (30..33).contains(&c) && (20..23).contains(&r);
                defmt::assert_eq!(statics.is_static(i), standing);
            }
        }
        // The static layer survives a restart.
        let n = defmt::unwrap!(statics.save(&mut saved[..]));
        let mut again = defmt::unwrap!(StaticLayer::new(LC, LR, 10, 5, [0u16; LCELLS]));
        defmt::unwrap!(again.load(&saved[..n]));
        defmt::assert!((0..LCELLS).all(|i| again.is_static(i) == statics.is_static(i)));
        defmt::assert!(again.load(&saved[..n - 1]).is_err());
    }

    /// The combined update (with its short cut for resting cells, taken on this target)
    /// equals the temporal filter and the static layer updated one after the other, on a
    /// random sequence: a moving blob, flicker, unknown holes, furniture, untrusted frames
    /// and a pin from outside.
    #[test]
    fn the_combined_layer_update_equals_the_separate_ones() {
        const C: u32 = 100; // two words a row, the second short
        const R: u32 = 6;
        const N: usize = (C * R) as usize;
        const W: usize = ActiveUpdate::<[u64; 0]>::storage_len(C, R);
        let (fa, fb, sa, sb, aa, ab, cells, words) = defmt::unwrap!(cortex_m::singleton!(:
            ([i8; N], [i8; N], [u16; N], [u16; N], [u8; N + 1], [u8; N + 1], [u8; N + 1],
             [u64; W]) =
            ([0; N], [0; N], [0; N], [0; N], [0; N + 1], [0; N + 1], [0; N + 1], [0; W])));
        let p = FilterParams::FREESPACE;
        let mut fa = defmt::unwrap!(TemporalFilter::new(N, p, &mut fa[..]));
        let mut fb = defmt::unwrap!(TemporalFilter::new(N, p, &mut fb[..]));
        let mut sa = defmt::unwrap!(StaticLayer::new(C, R, 6, 4, &mut sa[..]));
        let mut sb = defmt::unwrap!(StaticLayer::new(C, R, 6, 4, &mut sb[..]));
        let mut aa = defmt::unwrap!(OccupancyMap::new(C, R, &mut aa[..]));
        let mut ab = defmt::unwrap!(OccupancyMap::new(C, R, &mut ab[..]));
        let mut up = defmt::unwrap!(ActiveUpdate::new(C, R, &mut words[..]));
        let mut seed = 0x9e37_79b9u32;
        let mut rnd = move || {
            seed ^= seed << 13;
            seed ^= seed >> 17;
            seed ^= seed << 5;
            seed
        };
        let mut base = [0u8; N];
        for (i, b) in base.iter_mut().enumerate() {
            *b = match rnd() % 50 {
                0..=4 => Cell::Unknown as u8,
                5 if i % 7 == 0 => Cell::Occupied as u8,
                _ => Cell::Free as u8,
            };
        }
        let mut skipped = 0;
        for frame in 0..48u32 {
            let mut map = defmt::unwrap!(OccupancyMap::new(C, R, &mut cells[..]));
            let m = map.cells_mut();
            m.copy_from_slice(&base);
            let x = (frame * 3 % C) as usize;
            for r in 0..2 {
                for c in x..(x + 5).min(C as usize) {
                    m[r * C as usize + c] = Cell::Occupied as u8;
                }
            }
            if frame < 24 {
                for _ in 0..5 {
                    m[rnd() as usize % N] = (rnd() % 3) as u8;
                }
            }
            let trusted = !(16..19).contains(&frame);
            if frame == 30 {
                sa.pin_static();
                sb.pin_static();
            }
            let rep = defmt::unwrap!(up.update(&map, &mut fb, &mut sb, &mut ab, trusted));
            if trusted {
                defmt::unwrap!(fa.update(&map, &mut aa));
                let ra = defmt::unwrap!(sa.update(&aa));
                defmt::assert_eq!(ra, rep.statics);
            } else {
                defmt::unwrap!(fa.update_free_only(&map, &mut aa));
            }
            defmt::assert!(fa.log_odds() == fb.log_odds());
            defmt::assert!(aa == ab);
            defmt::assert!((0..N)
                .all(|i| sa.is_static(i) == sb.is_static(i) && sa.is_pinned(i) == sb.is_pinned(i)));
            if frame >= 40 {
                skipped += rep.skipped;
            }
        }
        defmt::assert!(sa.static_count() > 0);
        defmt::assert!(skipped > 0);
    }

    #[test]
    fn four_lane_differences_equal_the_portable_rule() {
        // The streaming kernel's eq. 4 for four pixels at once (UQSUB8 and ORR here), against
        // `|l - b| - tau` saturating, lane by lane: every live value, every third background
        // value, in every lane, for thresholds at and around the ends.
        for tau in [0u8, 1, 25, 128, 254, 255] {
            let tau4 = u32::from(tau) * 0x0101_0101;
            for l in 0..=255u8 {
                for b in (0..=255u8).step_by(3) {
                    let lw = [l, b, l.wrapping_mul(7), 255 - l];
                    let bw = [b, l, b.wrapping_add(13), b];
                    let got = freespace_core::stream::far4_for_tests(
                        u32::from_le_bytes(lw),
                        u32::from_le_bytes(bw),
                        tau4,
                    );
                    let lane = |i: usize| lw[i].abs_diff(bw[i]).saturating_sub(tau);
                    let want = u32::from_le_bytes([lane(0), lane(1), lane(2), lane(3)]);
                    defmt::assert_eq!(got, want);
                }
            }
        }
    }

    #[test]
    fn sizes_whose_product_overflows_32_bits_are_typed_errors() {
        // 65536 x 65536 cells is 2^32: a 32-bit product wraps to 0, so storage of one byte
        // (0 cells + the sentinel) or of no words would pass for such a map or layer.
        let big = 65_536u32;
        defmt::assert_eq!(
            OccupancyMap::new(big, big, [0u8; 1]).err(),
            Some(MapError::TooLarge {
                cols: big,
                rows: big
            })
        );
        defmt::assert_eq!(
            StaticLayer::new(big, big, 5, 5, [0u16; 0]).err(),
            Some(StaticError::TooLarge {
                cols: big,
                rows: big
            })
        );
        // A saved record that claims the overflowing size, with a valid CRC.
        let mut rec = [0u8; 20];
        rec[..4].copy_from_slice(&freespace_core::layers::statics::MAGIC);
        rec[4..6].copy_from_slice(&freespace_core::layers::statics::VERSION.to_le_bytes());
        rec[8..12].copy_from_slice(&big.to_le_bytes());
        rec[12..16].copy_from_slice(&big.to_le_bytes());
        let crc = freespace_luts::CRC.checksum(&rec[..16]);
        rec[16..].copy_from_slice(&crc.to_le_bytes());
        let mut layer = defmt::unwrap!(StaticLayer::new(4, 4, 5, 5, [0u16; 16]));
        defmt::assert_eq!(
            layer.load(&rec).err(),
            Some(StaticError::TooLarge {
                cols: big,
                rows: big
            })
        );
    }
}
