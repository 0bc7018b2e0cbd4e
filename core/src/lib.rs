//! The freespace kernel: a `no_std`, allocation-free occupancy map from several calibrated
//! cameras.
//!
//! Each live image is differenced against its background; every pixel that still sees the
//! empty floor marks the map cell it views as free (the freespace paradigm of the source
//! paper, equation 5). A cell no pixel views free stays occupied, a cell no pixel views at all
//! is unknown. The look-up tables come from [`freespace_luts`] (checked once, then read without
//! failure); the camera model and the map grid live here so that host tools and the device agree
//! on them.
//!
//! Contract of the kernel: inputs are validated once by [`kernel::FrameSet::new`]; after that
//! no function of the hot path can panic or allocate.
//!
//! # Examples
//!
//! The examples share one site: two cameras over a map of 4 x 1 cells. Camera 0 (4 x 1
//! pixels) views cells 0, 1 and 2 and, with its last pixel, no cell (beyond the floor); camera
//! 1 (2 x 1 pixels) views cells 1 and 2; no pixel views cell 3. LUTs are made on the host with
//! `freespace_luts::encode` (feature `std` of `freespace-luts`) and read everywhere with the
//! checked view [`luts::Lut::parse`].
//!
//! ## One map frame
//!
//! [`kernel::FrameSet::new`] checks the images against the LUT, [`kernel::compute`] runs a
//! kernel variant into a map over storage the caller owns (here an array: cells + 1 sentinel).
//!
//! ```
//! use freespace_core::kernel::{compute, FrameSet, Variant};
//! use freespace_core::luts::Lut;
//! use freespace_core::map::{Cell, OccupancyMap};
//! use freespace_luts::{encode, CameraTable, NO_CELL};
//!
//! let cameras = [
//!     CameraTable {
//!         width: 4, height: 1, threshold: 10, cells: vec![0, 1, 2, NO_CELL], extra: vec![],
//!     },
//!     CameraTable { width: 2, height: 1, threshold: 10, cells: vec![1, 2], extra: vec![] },
//! ];
//! let bytes = encode(4, 1, &cameras, None)?.bytes;
//! let lut = Lut::parse(&bytes)?;
//!
//! // Camera 0 sees something over cells 1 and 2, camera 1 only over cell 2.
//! let background: [&[u8]; 2] = [&[100, 100, 100, 100], &[100, 100]];
//! let live: [&[u8]; 2] = [&[105, 200, 200, 0], &[100, 200]];
//! let frames = FrameSet::new(&lut, &live, &background)?;
//!
//! for variant in Variant::ALL {
//!     let mut map = OccupancyMap::new(4, 1, [0u8; 5])?;
//!     compute(&frames, variant, &mut map)?;
//!     // |105 - 100| <= 10: camera 0 sees the floor on cell 0.
//!     assert_eq!(map.get(0, 0), Some(Cell::Free));
//!     // Camera 1 sees the floor on cell 1, so it is free although camera 0 does not (eq. 5).
//!     assert_eq!(map.get(1, 0), Some(Cell::Free));
//!     // Every pixel on cell 2 differs from its background.
//!     assert_eq!(map.get(2, 0), Some(Cell::Occupied));
//!     // No pixel views cell 3.
//!     assert_eq!(map.get(3, 0), Some(Cell::Unknown));
//! }
//!
//! // Images of the wrong size are refused before any kernel runs.
//! let short: [&[u8]; 2] = [&[100, 100, 100], &[100, 100]];
//! assert!(FrameSet::new(&lut, &short, &background).is_err());
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
//!
//! ## Evidence fused from two nodes
//!
//! Each capture node turns its own cameras into [`evidence::Evidence`] (two bit planes over
//! caller storage); OR-ing them gives the map of all cameras at once.
//!
//! ```
//! use freespace_core::evidence::Evidence;
//! use freespace_core::kernel::{compute, FrameSet, Variant};
//! use freespace_core::luts::Lut;
//! use freespace_core::map::{Cell, OccupancyMap};
//! use freespace_luts::{encode, CameraTable, NO_CELL};
//!
//! # let cameras = [
//! #     CameraTable {
//! #         width: 4, height: 1, threshold: 10, cells: vec![0, 1, 2, NO_CELL], extra: vec![],
//! #     },
//! #     CameraTable { width: 2, height: 1, threshold: 10, cells: vec![1, 2], extra: vec![] },
//! # ];
//! # let bytes = encode(4, 1, &cameras, None)?.bytes;
//! let lut = Lut::parse(&bytes)?;
//! let background: [&[u8]; 2] = [&[100, 100, 100, 100], &[100, 100]];
//! let live: [&[u8]; 2] = [&[105, 200, 200, 0], &[100, 200]];
//!
//! // Node A has camera 0, node B camera 1.
//! const LEN: usize = Evidence::<[u8; 0]>::storage_len(4);
//! let mut a = Evidence::new(lut.cell_count(), [0u8; LEN])?;
//! a.add_camera(&lut, 0, live[0], background[0])?;
//! let mut b = Evidence::new(lut.cell_count(), [0u8; LEN])?;
//! b.add_camera(&lut, 1, live[1], background[1])?;
//! assert!(a.seen(1) && !a.free(1)); // camera 0 alone: cell 1 occupied
//! assert!(b.free(1)); // camera 1 sees the floor there
//!
//! a.merge(&b)?;
//! let mut fused = OccupancyMap::new(4, 1, [0u8; 5])?;
//! a.write_map(&mut fused)?;
//! let cells: Vec<Cell> = fused.cells().collect();
//! assert_eq!(cells, [Cell::Free, Cell::Free, Cell::Occupied, Cell::Unknown]);
//!
//! // The same map as the kernel computes from both cameras together.
//! let mut whole = OccupancyMap::new(4, 1, [0u8; 5])?;
//! compute(&FrameSet::new(&lut, &live, &background)?, Variant::Fast, &mut whole)?;
//! assert!(fused == whole);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
//!
//! ## A map frame over a byte link
//!
//! [`wire::encode_frame`] writes one framed, CRC-checked frame into the caller's buffer; on
//! the other end a [`wire::Deframer`] takes the bytes one at a time and hands out each frame,
//! checked, at its delimiter.
//!
//! ```
//! use freespace_core::map::{Cell, OccupancyMap};
//! use freespace_core::wire::{self, Deframer, FrameMeta};
//!
//! let mut map = OccupancyMap::new(4, 1, [0u8; 5])?;
//! let cells = [Cell::Free, Cell::Free, Cell::Occupied, Cell::Unknown];
//! for (byte, cell) in map.cells_mut().iter_mut().zip(cells) {
//!     *byte = cell as u8;
//! }
//! let meta = FrameMeta { site_id: 0x5eed, seq: 7, timestamp_us: 280_000 };
//!
//! let mut out = [0u8; wire::max_frame_len(4)];
//! let n = wire::encode_frame(&meta, &map, &mut out)?;
//! let sent = &out[..n];
//! assert_eq!(sent.last(), Some(&0)); // the delimiter
//! assert!(!sent[..n - 1].contains(&0)); // and the only zero byte
//!
//! let mut rx = Deframer::new([0u8; wire::max_frame_len(4)]);
//! let mut got = OccupancyMap::new(4, 1, [0u8; 5])?;
//! let mut frames = 0;
//! for &byte in sent {
//!     if let Some(frame) = rx.push(byte) {
//!         let frame = frame?;
//!         assert_eq!(frame.header().meta, meta);
//!         assert_eq!((frame.header().cols, frame.header().rows), (4, 1));
//!         frame.write_map(&mut got)?;
//!         frames += 1;
//!     }
//! }
//! assert_eq!(frames, 1);
//! assert!(got == map);
//!
//! // A byte damaged on the link: the frame is rejected, never half-applied.
//! let mut bad = out;
//! bad[n / 2] ^= 0x01;
//! let mut rx = Deframer::new([0u8; wire::max_frame_len(4)]);
//! let mut verdicts = Vec::new();
//! for &byte in &bad[..n] {
//!     if let Some(frame) = rx.push(byte) {
//!         verdicts.push(frame.is_ok());
//!     }
//! }
//! assert!(!verdicts.is_empty() && !verdicts.contains(&true));
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
//!
//! # Unsafe code
//!
//! The crate denies `unsafe_code`; these six sites allow it, each for speed the safe code did
//! not reach, and each under a comment that says why it is sound. A site, what it does, why
//! it is sound, and what would catch a violation:
//!
//! 1. `kernel/fast.rs`, `Plain::set_free`: the fast kernel's hot loop stores `Free` at a cell
//!    index without a bounds check. Sound: the index is an `L_I` entry, which
//!    [`luts::Lut::parse`] proved at most the sentinel, or the sentinel itself, and `Plain`
//!    wraps exactly `sentinel + 1` bytes. Caught by the `debug_assert!` beside the store, which
//!    the kernel's property tests `variants_agree_with_reference` and `wide_images_agree` run
//!    over random LUTs in debug builds.
//! 2. `stream.rs`, `free_line_u16` (an `unsafe fn`) and its one call in
//!    [`stream::StreamKernel::push_line`]: the streaming kernel's inner loop stores `Free` at
//!    the cell of each pixel's 2-byte `L_I` entry without a bounds check. Sound: the entries
//!    of a parsed LUT's row are at most the sentinel and the map storage is `sentinel + 1`
//!    bytes ([`map::OccupancyMap::new`]); the function returns before the loop when the map
//!    is not longer than the sentinel. Caught by the `debug_assert!` beside the store, which
//!    the stream's property tests `complete_frames_equal_the_frame_kernel` and
//!    `missing_lines_give_the_map_of_the_delivered_pixels` run over random LUTs in debug
//!    builds (Miri, `cargo +nightly miri test -p freespace-core --lib stream::`, finds no
//!    undefined behaviour in them); the LUT side by
//!    `out_of_range_indices_rejected_even_with_valid_crc` in `freespace-luts`.
//! 3. `stream.rs`, `abs_diff`, only on Arm with feature `arm-dsp`: `|live - background|` in
//!    one `usad8` instruction (inline assembly). Sound: it reads two registers and writes one,
//!    touching no memory, stack or flags. Caught by the firmware's map frames, computed with
//!    it, having to equal the host's byte for byte (`tests/run.sh` in QEMU), and by the
//!    on-target test `streaming_equals_the_frame_kernel_and_evidence_fuses`.
//! 4. `layers/active.rs`, `masks64_sse2`, only on x86-64: the free and occupied bit masks of
//!    64 cell bytes with SSE2 compares. Sound: SSE2 is part of every x86-64 target, and the
//!    intrinsics read no memory (the bytes come in as values). Caught by
//!    `layers::active::tests::masks_of_cell_bytes` (equal to the portable path for every
//!    byte value in every position).
//! 5. `layers/blocks.rs`, `Blocks::reduce_band4_sse2`, only on x86-64: the 4 x 4 block
//!    reduction, 16 columns at a time with SSE2 loads and byte sums. Sound: SSE2 as above, and
//!    each unaligned load reads one 16-byte chunk of `chunks_exact(16)`. Caught by
//!    `layers::blocks::tests::sse2_equals_reference`.
//! 6. `kernel/changes.rs`, `count_lanes`: the change-driven kernel counts down the count of
//!    each lane of a batch without a bounds check. Sound: the count's index is the lane's
//!    cell capped at a spare (`slot`), at most `cells + SPARE - 1`, and the counts are sliced
//!    to `cells + SPARE` first. Caught by the `debug_assert!` beside it, which the kernel's
//!    tests `variants_agree_with_reference` and `tally_many_extras` run in debug builds.
#![cfg_attr(not(test), no_std)]
#![deny(unsafe_code)]
#![warn(missing_docs)]

pub mod camera;
pub mod capture;
pub mod difference;
pub mod evidence;
pub mod kernel;
pub mod layers;
pub mod map;
pub mod stream;
pub mod wire;

#[cfg(test)]
mod testcase;

pub use freespace_luts as luts;
