//! The change-driven kernel: equation 5 by counting, so that a pixel showing no difference
//! costs a read and nothing more.
//!
//! The image-based kernels store `Free` for every pixel that sees the floor, one store per
//! mapping, and on a scene that is mostly empty floor that is nearly every mapped pixel. Eq. 5
//! says the same thing the other way round: a cell is occupied exactly when *every* mapping
//! that views it differs. So [`Tally`] knows, for each cell, how many mappings view it (counted
//! once per LUT), starts every viewed cell free, and per frame counts only the mappings whose
//! pixel differs; the cell whose count reaches its number of mappings is occupied. A block of
//! [`LANES`] pixels without a difference is read and skipped, so the work per frame follows the
//! share of pixels that differ: less than the image-based kernels on a floor that is mostly
//! free, more on a frame that differs nearly everywhere (`freespace bench` prints both).
//!
//! The map equals every other variant's (tested against the plain reference on random LUTs,
//! the host's and the device's tables). The tallies live in storage the caller gives, four
//! bytes per cell and four per spare count ([`SPARE`]), so the kernel stays allocation-free.
//! Where no cell has more than 255 mappings, as on maps about as fine as their images, a count
//! takes a byte and the kernel uses half of that storage: half the bytes its counting and its
//! last pass move through the caches per frame.

use super::{check_map, Entry, FrameError, FrameSet, FREE, OCCUPIED, U16, U32, UNKNOWN};
use crate::luts::compact::{self, Block, PAD};
use crate::luts::{IndexWidth, Lut};
use crate::map::OccupancyMap;

/// Pixels tested together before any of them is looked at one by one.
pub const LANES: usize = compact::BLOCK;

/// Why a [`Tally`] cannot be made for a LUT.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum TallyError {
    /// The storage holds fewer bytes than the tallies need ([`Tally::storage_len`]).
    Storage {
        /// Bytes needed: [`Tally::storage_len`] of the LUT.
        needed: usize,
        /// Bytes given.
        got: usize,
    },
    /// A cell is viewed by more mappings than a `u16` counts (65,535): a map far coarser than
    /// its images. The image-based kernels have no such limit.
    TooManyMappings {
        /// The cell's index.
        cell: u32,
    },
    /// A cell the LUT's coverage says no camera views has mappings, or one it says some camera
    /// views has none: the file's tables disagree (its CRC holds, so it was written so).
    Coverage {
        /// The cell's index.
        cell: u32,
    },
}

impl core::fmt::Display for TallyError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match *self {
            TallyError::Storage { needed, got } => write!(
                f,
                "the tallies need {needed} bytes (four per cell, and 128 spare), the storage \
                 holds {got}"
            ),
            TallyError::TooManyMappings { cell } => write!(
                f,
                "cell {cell} is viewed by more than 65535 mappings: too many to count in a u16 \
                 (use an image-based variant, or a finer map)"
            ),
            TallyError::Coverage { cell } => write!(
                f,
                "cell {cell}: the LUT's coverage and its mappings disagree on whether a camera \
                 views it; regenerate the LUT with `freespace lutgen`"
            ),
        }
    }
}

impl core::error::Error for TallyError {}

/// What identifies the LUT a [`Tally`] was counted for: its length and its CRC (the file's
/// last four bytes), which differ for any two LUTs a site is likely to hold.
fn fingerprint(lut: &Lut<'_>) -> (usize, [u8; 4]) {
    let b = lut.as_bytes();
    let crc = b
        .len()
        .checked_sub(4)
        .and_then(|at| b.get(at..))
        .and_then(|s| <[u8; 4]>::try_from(s).ok())
        .unwrap_or([0; 4]);
    (b.len(), crc)
}

/// The change-driven kernel's state for one LUT: per cell, the number of mappings that view it
/// (fixed) and the number of them not yet seen to differ in the frame being computed.
///
/// Storage layout, for `n` cells and `m = n + SPARE` counts (the last [`SPARE`] are spares,
/// which the kernel counts down for every lane that views no cell or shows no difference, so
/// that no lane needs a branch, and which are never read): the number of mappings of each
/// cell, then the number of them not yet seen to differ in the frame (counted down during a
/// frame, restored at its end). Where every cell has at most 255 mappings, as bytes: the first
/// in `0..m`, the second in `m..2m`; else as little-endian `u16`: the first in `0..2m`, the
/// second in `2m..4m`.
#[derive(Debug)]
pub struct Tally<S> {
    storage: S,
    cells: usize,
    lut: (usize, [u8; 4]),
    /// Whether the counts are bytes.
    narrow: bool,
}

impl<S: AsRef<[u8]> + AsMut<[u8]>> Tally<S> {
    /// The bytes of storage a LUT's tallies take: four per cell and four per spare count (of
    /// which the kernel uses half where no cell has more than 255 mappings).
    pub fn storage_len(lut: &Lut<'_>) -> usize {
        4 * (lut.cell_count() + SPARE)
    }

    /// Counts, for every cell of `lut`, the mappings that view it (its `L_I` entries and its
    /// extra mappings, walked as [`Tally::compute`] walks them), into `storage`. Fails when a
    /// cell has more mappings than a `u16` counts, or when the counts disagree with the LUT's
    /// coverage on which cells some camera views.
    pub fn new(lut: &Lut<'_>, mut storage: S) -> Result<Self, TallyError> {
        let cells = lut.cell_count();
        let counts = cells + SPARE;
        let got = storage.as_ref().len();
        let needed = Self::storage_len(lut);
        let Some(views) = storage.as_mut().get_mut(..2 * counts) else {
            return Err(TallyError::Storage { needed, got });
        };
        if got < needed {
            return Err(TallyError::Storage { needed, got });
        }
        views.fill(0);
        // The cells' counts; the spares stay zero.
        let views = <[u8; 2]>::view(views.get_mut(..2 * cells).unwrap_or(&mut []));
        let mut overflow = None;
        let mut count = |cells: &[u32]| {
            for &cell in cells {
                if let Some(v) = views.get_mut(cell as usize) {
                    match u16::from_le_bytes(*v).checked_add(1) {
                        Some(n) => *v = n.to_le_bytes(),
                        None => overflow = overflow.or(Some(cell)),
                    }
                }
            }
        };
        // Every block counts, with every lane of it inside its stretch.
        let mut every = |at: usize, end: usize| (0, ones(end.saturating_sub(at).min(LANES)));
        for c in 0..lut.camera_count() {
            walk(lut, c, &mut every, &mut count);
        }
        if let Some(cell) = overflow {
            return Err(TallyError::TooManyMappings { cell });
        }
        // The last pass of a frame tells a viewed cell by its count of mappings, not by the
        // coverage: the two must agree (`Lut::parse` checks it only where `L_M` is present).
        let disagree = views
            .iter()
            .zip(lut.coverage())
            .position(|(v, &cov)| (*v != [0, 0]) != (cov != 0));
        if let Some(cell) = disagree {
            return Err(TallyError::Coverage { cell: cell as u32 });
        }
        let all = storage.as_mut();
        let narrow = all
            .get(..2 * counts)
            .unwrap_or(&[])
            .chunks_exact(2)
            .all(|v| v.get(1) == Some(&0));
        // The counts of the first frame: [`Tally::compute`] restores them after every frame.
        let half = if narrow {
            // In place, front to back: byte `i` is written after byte `2i`, the count's low
            // byte, was read.
            for i in 0..counts {
                if let Some(&v) = all.get(2 * i) {
                    if let Some(b) = all.get_mut(i) {
                        *b = v;
                    }
                }
            }
            counts
        } else {
            2 * counts
        };
        let (views, left) = all.split_at_mut(half);
        if let (Some(views), Some(left)) = (views.get(..half), left.get_mut(..half)) {
            left.copy_from_slice(views);
        }
        Ok(Tally {
            storage,
            cells,
            lut: fingerprint(lut),
            narrow,
        })
    }

    /// The number of mappings that view cell `cell`, or `None` past the map.
    pub fn views(&self, cell: usize) -> Option<u16> {
        let all = self.storage.as_ref();
        if cell >= self.cells {
            return None;
        }
        if self.narrow {
            return all.get(cell).map(|&v| u16::from(v));
        }
        let v = all.get(2 * cell..2 * cell + 2)?;
        Some(u16::from_le_bytes([*v.first()?, *v.get(1)?]))
    }

    /// Whether the counts are bytes (no cell has more than 255 mappings) rather than `u16`.
    pub fn narrow(&self) -> bool {
        self.narrow
    }

    /// Computes the occupancy map of `frames` into `map` (eq. 4 and 5): per mapping whose pixel
    /// differs, its cell's count of mappings one down; a viewed cell counted down to zero is
    /// occupied, the other viewed cells free. Cells no pixel views are unknown.
    ///
    /// Fails when the map's size differs from the LUT's, or when `frames` are for a LUT other
    /// than the one this tally was counted for.
    pub fn compute<M: AsRef<[u8]> + AsMut<[u8]>>(
        &mut self,
        frames: &FrameSet<'_>,
        map: &mut OccupancyMap<M>,
    ) -> Result<(), FrameError> {
        let lut = frames.lut;
        check_map(lut, map)?;
        if fingerprint(lut) != self.lut {
            return Err(FrameError::OtherLut);
        }
        let out = map.cells_mut();
        let storage = self.storage.as_mut();
        if self.narrow {
            frame::<u8>(frames, storage, self.cells, out);
        } else {
            frame::<[u8; 2]>(frames, storage, self.cells, out);
        }
        Ok(())
    }
}

/// A count of the tallies' storage: a byte, or the two bytes of a little-endian `u16`.
trait Count: Copy + Eq {
    /// The count of a cell whose every mapping differs.
    const ZERO: Self;
    /// The count one down (wrapping: a spare is counted down without end, and never read).
    fn down(self) -> Self;
    /// `bytes` as counts of this width (a trailing odd byte left out).
    fn view(bytes: &mut [u8]) -> &mut [Self];
}

impl Count for u8 {
    const ZERO: Self = 0;
    #[inline(always)]
    fn down(self) -> Self {
        self.wrapping_sub(1)
    }
    fn view(bytes: &mut [u8]) -> &mut [Self] {
        bytes
    }
}

impl Count for [u8; 2] {
    const ZERO: Self = [0, 0];
    #[inline(always)]
    fn down(self) -> Self {
        u16::from_le_bytes(self).wrapping_sub(1).to_le_bytes()
    }
    fn view(bytes: &mut [u8]) -> &mut [Self] {
        bytes.as_chunks_mut().0
    }
}

/// [`Tally::compute`] on counts `C`, in `storage` as [`Tally`] lays them out for `cells`
/// cells, into the map's cells `out`.
#[inline(never)]
fn frame<C: Count>(frames: &FrameSet<'_>, storage: &mut [u8], cells: usize, out: &mut [u8]) {
    let all = C::view(storage);
    let (views, left) = all.split_at_mut((cells + SPARE).min(all.len()));
    // `left` holds `views` here: `new` copied them, and every frame's last pass restores them.
    let Some(left) = left.get_mut(..cells + SPARE) else {
        return;
    };
    count_down(frames, &mut |batch: &[u32]| {
        // The batch's cells were all read before this: the core need not hold a load of a
        // tally back until it knows the address of the store before it.
        core::sync::atomic::compiler_fence(core::sync::atomic::Ordering::SeqCst);
        for part in batch.chunks(LANES) {
            // A whole block's lanes as an array: the loop over them is unrolled, with each
            // lane's spare count known when compiled.
            match <&[u32; LANES]>::try_from(part) {
                Ok(block) => count_lanes(block, left, cells),
                Err(_) => count_lanes(part, left, cells),
            }
        }
    });
    // Eq. 5: a viewed cell (one with mappings, which `new` checked against the coverage) whose
    // every mapping differs is occupied, the others free; and the counts restored for the next
    // frame, in the same pass.
    for ((m, n), &v) in out.iter_mut().zip(left.iter_mut()).zip(views.iter()) {
        *m = cell_state(v != C::ZERO, *n == C::ZERO);
        *n = v;
    }
}

/// Counts down, for each lane `k` of `lanes`, the count of its cell in `left`, or a spare
/// ([`slot`]).
#[inline(always)]
fn count_lanes<C: Count>(lanes: &[u32], left: &mut [C], cells: usize) {
    let Some(left) = left.get_mut(..cells + SPARE) else {
        return;
    };
    for (k, &cell) in lanes.iter().enumerate() {
        let at = slot(cell, cells, k);
        debug_assert!(at < left.len(), "count {at} out of range");
        // SAFETY: `slot` is at most `cells + SPARE - 1`, and `left` is `cells + SPARE` long
        // (sliced above). Debug builds check it above; the change-driven kernel's tests run it
        // in debug builds over random LUTs (`variants_agree_with_reference`) and over chunks
        // of extras of every kind (`tally_many_extras`).
        #[allow(unsafe_code)]
        let n = unsafe { left.get_unchecked_mut(at) };
        *n = n.down();
    }
}

/// Spare counts after the cells': where the lanes of a batch that count nothing go.
///
/// One per lane of a block, so that two such lanes of one block never count down the same
/// byte: a run of read-modify-writes of one address waits for each to finish before the next.
pub const SPARE: usize = LANES;

/// The count lane `k` of a batch counts down for `cell`, `cells` the map's cell count: the
/// cell's own, or for the sentinel and any index past it a spare.
#[inline(always)]
fn slot(cell: u32, cells: usize, k: usize) -> usize {
    (cell as usize).min(cells + (k % SPARE))
}

/// A cell's state (eq. 5) without a branch, so that the compiler vectorises the last pass:
/// unknown when no pixel views it, else occupied when every mapping differs, else free.
#[inline(always)]
fn cell_state(seen: bool, occupied: bool) -> u8 {
    let seen = u8::from(seen).wrapping_neg();
    let occupied = u8::from(occupied).wrapping_neg();
    (seen & ((occupied & OCCUPIED) | (!occupied & FREE))) | (!seen & UNKNOWN)
}

/// Every camera of `frames` walked ([`walk`]) with its difference test (eq. 4), `hit` given,
/// a batch at a time, the lanes of the blocks with a difference: the cell of a mapping whose
/// pixel differs (possibly the sentinel), an index past the sentinel for the others.
#[inline(always)]
fn count_down(frames: &FrameSet<'_>, hit: &mut impl FnMut(&[u32])) {
    let lut = frames.lut;
    for c in 0..lut.camera_count() {
        let (Some(live), Some(bg)) = (frames.live.get(c), frames.background.get(c)) else {
            continue;
        };
        let tau = frames.threshold(c);
        // The first block of pixels `at..end` with a difference (eq. 4), see [`scan`].
        let mut next = |at: usize, end: usize| -> (usize, u32) {
            match (live.get(at..end), bg.get(at..end)) {
                // One pixel, as an extra mapping's: tested here, without a call.
                (Some(&[l]), Some(&[b])) => (0, u32::from(l.abs_diff(b) > tau)),
                (Some(l), Some(b)) => scan(l, b, tau),
                _ => (0, 0),
            }
        };
        walk(lut, c, &mut next, hit);
    }
}

/// The first block of [`LANES`] pixels of the slices (`live` and `bg` alike long, blocks
/// counted from their start) with a pixel for which `|live - bg| > tau` (eq. 4 negated): its
/// offset in the slices and its bits, bit `k` set where its pixel `k` differs; bits 0 when no
/// pixel of the slices differs. A block without a difference costs one vectorised test, and
/// the bits are made for the block found alone.
///
/// Out of line and not generic, so compiled once, here: the same code in every program that
/// uses the kernel. Inlined into the walk, its code was left to the crate using the kernel,
/// and on configuration (a) of `freespace bench` the kernel took up to a fifth more time
/// where that code came out longer.
#[inline(never)]
fn scan(live: &[u8], bg: &[u8], tau: u8) -> (usize, u32) {
    // How far a pixel differs beyond tau: zero for a pixel that sees the floor.
    let beyond = |(&l, &b): (&u8, &u8)| l.abs_diff(b).saturating_sub(tau);
    // Bit `k` set where pixel `k` differs: a byte of 0 or 1 per pixel (a vectorised pass), and
    // eight such bytes packed into eight bits by one multiplication, which moves byte `i`'s
    // low bit to bit `56 + i` with no carries between them.
    let bits = |l: &[u8], b: &[u8]| {
        let mut d = [0u8; LANES];
        for (d, p) in d.iter_mut().zip(l.iter().zip(b)) {
            *d = u8::from(beyond(p) != 0);
        }
        let (eights, _) = d.as_chunks::<8>();
        eights.iter().enumerate().fold(0u32, |m, (g, x)| {
            let packed = u64::from_le_bytes(*x).wrapping_mul(0x0102_0408_1020_4080) >> 56;
            m | ((packed as u32) << (8 * g))
        })
    };
    let mut l_blocks = live.chunks_exact(LANES);
    let mut b_blocks = bg.chunks_exact(LANES);
    let mut at = 0;
    for (l, b) in (&mut l_blocks).zip(&mut b_blocks) {
        if let (Ok(l), Ok(b)) = (<&[u8; LANES]>::try_from(l), <&[u8; LANES]>::try_from(b)) {
            // The test on registers, and the bits only for the block that has a difference
            // (made again from the images: an array of the differences would go through
            // memory).
            if l.iter().zip(b).map(beyond).fold(0u8, |a, x| a | x) != 0 {
                return (at, bits(l, b));
            }
        }
        at += LANES;
    }
    (at, bits(l_blocks.remainder(), b_blocks.remainder()))
}

/// Walks camera `c`'s mappings in blocks of [`LANES`] pixels: `next(at, end)` finds, among
/// the blocks of pixels `at..end` of the image (counted from `at`), the first one with pixels
/// that count, as `(offset from at, bits)` like [`scan`] (bits 0: none), and `hit` receives,
/// a batch at a time, one value per mapping of a block or chunk with a set bit: its cell where
/// its bit is set (possibly the sentinel, for a pixel inside a span that views no cell), else
/// an index past the sentinel. So a block's lanes are handed over without a branch on each.
/// Then the camera's extra mappings, in chunks. Every mapping of the camera is visited exactly
/// once when every block counts with all its bits set.
fn walk(
    lut: &Lut<'_>,
    c: usize,
    next: &mut impl FnMut(usize, usize) -> (usize, u32),
    hit: &mut impl FnMut(&[u32]),
) {
    let Some(cam) = lut.camera(c) else {
        return;
    };
    let w = cam.width as usize;
    // The plain `L_I` where the file holds it: it needs no decoding, and a block of it is
    // found without reading the blocks before it.
    match lut.image_table(c) {
        Some(t) => match t.width() {
            IndexWidth::U16 => walk_plain::<U16>(lut, c, w, t.as_bytes(), next, hit),
            IndexWidth::U32 => walk_plain::<U32>(lut, c, w, t.as_bytes(), next, hit),
        },
        None => walk_compact(lut, c, cam.height, w, next, hit),
    }
    if let Some(x) = lut.extras(c) {
        let args = (x.as_bytes(), x.first_pixel());
        match (x.pixel_width(), x.cell_width()) {
            (IndexWidth::U16, IndexWidth::U16) => walk_extras::<U16, U16>(args, next, hit),
            (IndexWidth::U16, IndexWidth::U32) => walk_extras::<U16, U32>(args, next, hit),
            (IndexWidth::U32, IndexWidth::U16) => walk_extras::<U32, U16>(args, next, hit),
            (IndexWidth::U32, IndexWidth::U32) => walk_extras::<U32, U32>(args, next, hit),
        }
    }
}

/// `cell` where bit `k` of `bits` is set, else `u32::MAX`: a lane's value for `hit`.
#[inline(always)]
fn lane(cell: u32, bits: u32, k: usize) -> u32 {
    // A test of bit `k` against its own mask rather than a shift by `k`: over a block's lanes
    // the masks are constants, and the lanes are tested together in vector registers.
    let clear = bits & 1u32.checked_shl(k as u32).unwrap_or(0) == 0;
    cell | u32::from(clear).wrapping_neg()
}

/// [`walk`] over the compact `L_I` of camera `c` (`height` rows of `w` pixels): per row, its
/// blocks up to the last with a difference; a block with a difference decoded (the running
/// cell of its codes, or its raw entries) and given to `hit` lane by lane, a pad code's lane
/// as `u32::MAX`.
fn walk_compact(
    lut: &Lut<'_>,
    c: usize,
    height: u32,
    w: usize,
    next: &mut impl FnMut(usize, usize) -> (usize, u32),
    hit: &mut impl FnMut(&[u32]),
) {
    let steps = compact::steps(lut.cols());
    let mut cells = [0u32; LANES];
    for y in 0..height {
        let Some(row) = lut.compact_row(c, y) else {
            continue;
        };
        let mut at = y as usize * w + row.start as usize;
        let end = y as usize * w + row.end as usize;
        if at >= end {
            continue;
        }
        // The next block with a difference (where it starts, and its bits): the blocks
        // before it are passed over, each a coded block of its own with its first cell.
        let (skip, mut next_bits) = next(at, end);
        let mut next_at = at + skip;
        for block in row.blocks() {
            if next_bits == 0 {
                break;
            }
            let here = at;
            at += LANES;
            if here != next_at {
                continue;
            }
            let bits = next_bits;
            (next_at, next_bits) = if at < end {
                let (skip, bits) = next(at, end);
                (at + skip, bits)
            } else {
                (at, 0)
            };
            cells.fill(u32::MAX);
            match block {
                Block::Coded { start, codes } => {
                    let mut cell = start;
                    for (k, (out, &code)) in cells.iter_mut().zip(codes).enumerate() {
                        cell = cell.wrapping_add(steps[code as usize]);
                        let pad = u32::from(code == PAD).wrapping_neg();
                        *out = lane(cell, bits, k) | pad;
                    }
                }
                Block::Raw(t) => {
                    for (k, (out, cell)) in cells.iter_mut().zip(t.iter()).enumerate() {
                        *out = lane(cell, bits, k);
                    }
                }
            }
            hit(&cells);
        }
    }
}

/// Extra mappings tested together by [`walk_extras`] before any is looked at alone.
const EXTRAS_CHUNK: usize = 64;

/// [`walk`] over one camera's extra mappings, records of a pixel `P` and a cell `C` read in
/// place (`bytes`, pixels counted from `first_pixel`): the records come sorted by pixel
/// (`Lut::parse` proved it), so a chunk of them whose pixels, first to last, show no
/// difference is skipped after one scan of that stretch of the image; the others go to `hit`
/// whole, as [`walk`] says, each record's bit taken from a mask of the stretch's differences
/// where the stretch spans at most two blocks of [`LANES`] pixels (most chunks do), else
/// tested record by record.
#[inline(always)]
fn walk_extras<P: Entry, C: Entry>(
    (bytes, first_pixel): (&[u8], u32),
    next: &mut impl FnMut(usize, usize) -> (usize, u32),
    hit: &mut impl FnMut(&[u32]),
) {
    let len = P::BYTES + C::BYTES;
    let pixel = |rec: &[u8]| P::read(rec, 0, 0).wrapping_sub(first_pixel) as usize;
    let cell = |rec: &[u8]| C::read(rec.get(P::BYTES..).unwrap_or(&[]), 0, u32::MAX);
    let mut cells = [0u32; EXTRAS_CHUNK];
    for chunk in bytes.chunks(len * EXTRAS_CHUNK) {
        let (Some(first), Some(last)) = (
            chunk.get(..len).map(pixel),
            chunk
                .len()
                .checked_sub(len)
                .and_then(|at| chunk.get(at..))
                .map(pixel),
        ) else {
            continue;
        };
        if first > last {
            // Never: `Lut::parse` proved the records sorted by pixel.
            continue;
        }
        let (skip, bits) = next(first, last + 1);
        if bits == 0 {
            continue;
        }
        if last - first < 2 * LANES {
            // A stretch of at most two blocks: its differences as one mask, from the bits of
            // the first block with a difference and, when that is the first block, the
            // second's. Each record's bit is then taken from the mask, without a branch.
            let mask = match skip {
                0 if last - first >= LANES => {
                    u64::from(bits) | (u64::from(next(first + LANES, last + 1).1) << LANES)
                }
                0 => u64::from(bits),
                _ => u64::from(bits) << LANES,
            };
            for (out, rec) in cells.iter_mut().zip(chunk.chunks_exact(len)) {
                let p = pixel(rec).wrapping_sub(first) as u32;
                let bit = mask.checked_shr(p).unwrap_or(0) as u32;
                *out = lane(cell(rec), bit, 0);
            }
        } else {
            for (out, rec) in cells.iter_mut().zip(chunk.chunks_exact(len)) {
                let p = pixel(rec);
                *out = lane(cell(rec), next(p, p + 1).1, 0);
            }
        }
        hit(cells.get(..chunk.len() / len).unwrap_or(&[]));
    }
}

/// [`walk`] over a plain `L_I` of entries `E`, `entries` its bytes: the row spans of camera
/// `c`, `w` pixels wide.
#[inline(always)]
fn walk_plain<E: Entry>(
    lut: &Lut<'_>,
    c: usize,
    w: usize,
    entries: &[u8],
    next: &mut impl FnMut(usize, usize) -> (usize, u32),
    hit: &mut impl FnMut(&[u32]),
) {
    let mut cells = [0u32; LANES];
    for (row, (start, end)) in lut.row_spans(c).enumerate() {
        let (mut at, end) = (row * w + start as usize, row * w + end as usize);
        // Block by block from one with a difference to the next: on a mostly empty floor most
        // spans have none, and cost one pass of tests.
        while at < end {
            let (skip, bits) = next(at, end);
            if bits == 0 {
                break;
            }
            at += skip;
            {
                // Every lane of the block, those without a difference (or past the span) as
                // `u32::MAX`: on a blob of differing pixels most lanes differ, and a lane
                // costs less than a branch on its bit would.
                match entries.get(at * E::BYTES..(at + LANES) * E::BYTES) {
                    Some(block) => {
                        for (k, out) in cells.iter_mut().enumerate() {
                            *out = lane(E::read(block, k, u32::MAX), bits, k);
                        }
                    }
                    None => {
                        let block = entries.get(at * E::BYTES..).unwrap_or(&[]);
                        for (k, out) in cells.iter_mut().enumerate() {
                            *out = lane(E::read(block, k, u32::MAX), bits, k);
                        }
                    }
                }
                hit(&cells);
            }
            at += LANES;
        }
    }
}

/// The mask of the lowest `n` bits, `n <= 32`.
#[inline(always)]
fn ones(n: usize) -> u32 {
    u32::MAX.checked_shr(32 - n as u32).unwrap_or(0)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// [`scan`] against a pixel-by-pixel reading of its contract, on random stretches of
    /// every length up to a few blocks, with differences sparse, dense and absent.
    #[test]
    fn scan_finds_the_first_block_with_a_difference_and_its_bits() {
        let mut x = 0x9e37_79b9_u32;
        let mut next = || {
            x ^= x << 13;
            x ^= x >> 17;
            x ^= x << 5;
            x
        };
        for round in 0..3000 {
            let n = (next() % (4 * LANES as u32 + 7)) as usize;
            let tau = (next() % 40) as u8;
            let dense = [0, 2, 30, 100][round % 4];
            let bg: std::vec::Vec<u8> = (0..n).map(|_| next() as u8).collect();
            let live: std::vec::Vec<u8> = bg
                .iter()
                .map(|&b| match next() % 100 < dense {
                    true => b.wrapping_add(next() as u8),
                    false => b,
                })
                .collect();
            let differs = |p: usize| live[p].abs_diff(bg[p]) > tau;
            let want = match (0..n).find(|&p| differs(p)) {
                None => None,
                Some(p) => {
                    let at = p / LANES * LANES;
                    let bits = (at..n.min(at + LANES))
                        .filter(|&q| differs(q))
                        .fold(0u32, |m, q| m | 1 << (q - at));
                    Some((at, bits))
                }
            };
            let (at, bits) = scan(&live, &bg, tau);
            let got = (bits != 0).then_some((at, bits));
            assert_eq!(got, want, "round {round}: {n} pixels, tau {tau}");
        }
    }
}
