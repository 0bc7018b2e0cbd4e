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
//! bytes per cell, so the kernel stays allocation-free. Where no cell has more than 255
//! mappings, as on maps about as fine as their images, a count takes a byte and the kernel
//! uses half of that storage: half the bytes its counting and its last pass move through the
//! caches per frame.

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
    /// The storage holds fewer than the four bytes per cell the tallies need.
    Storage {
        /// Bytes needed: four times the LUT's cell count.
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
}

impl core::fmt::Display for TallyError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match *self {
            TallyError::Storage { needed, got } => write!(
                f,
                "the tallies need {needed} bytes (four per cell), the storage holds {got}"
            ),
            TallyError::TooManyMappings { cell } => write!(
                f,
                "cell {cell} is viewed by more than 65535 mappings: too many to count in a u16 \
                 (use an image-based variant, or a finer map)"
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
/// Storage layout, for `n` cells: the number of mappings of each cell, then the number of
/// them not yet seen to differ in the frame (counted down during a frame, restored at its
/// end). Where every cell has at most 255 mappings, as bytes: the first in `0..n`, the second
/// in `n..2n`; else as little-endian `u16`: the first in `0..2n`, the second in `2n..4n`.
#[derive(Debug)]
pub struct Tally<S> {
    storage: S,
    cells: usize,
    lut: (usize, [u8; 4]),
    /// Whether the counts are bytes.
    narrow: bool,
}

impl<S: AsRef<[u8]> + AsMut<[u8]>> Tally<S> {
    /// The bytes of storage a LUT's tallies take: four per cell (of which the kernel uses
    /// half where no cell has more than 255 mappings).
    pub fn storage_len(lut: &Lut<'_>) -> usize {
        4 * lut.cell_count()
    }

    /// Counts, for every cell of `lut`, the mappings that view it (its `L_I` entries and its
    /// extra mappings, walked as [`Tally::compute`] walks them), into `storage`.
    pub fn new(lut: &Lut<'_>, mut storage: S) -> Result<Self, TallyError> {
        let cells = lut.cell_count();
        let got = storage.as_ref().len();
        let needed = Self::storage_len(lut);
        let Some(views) = storage.as_mut().get_mut(..2 * cells) else {
            return Err(TallyError::Storage { needed, got });
        };
        if got < needed {
            return Err(TallyError::Storage { needed, got });
        }
        views.fill(0);
        let mut overflow = None;
        let mut count = |cells: &[u32]| {
            for &cell in cells {
                if let Some(v) = wide(views, cell) {
                    match u16::from_le_bytes(*v).checked_add(1) {
                        Some(n) => *v = n.to_le_bytes(),
                        None => overflow = overflow.or(Some(cell)),
                    }
                }
            }
        };
        for c in 0..lut.camera_count() {
            walk(lut, c, &mut |_, _| u32::MAX, &mut count);
        }
        if let Some(cell) = overflow {
            return Err(TallyError::TooManyMappings { cell });
        }
        let all = storage.as_mut();
        let narrow = all
            .get(..2 * cells)
            .unwrap_or(&[])
            .chunks_exact(2)
            .all(|v| v.get(1) == Some(&0));
        // The counts of the first frame: [`Tally::compute`] restores them after every frame.
        let half = if narrow {
            // In place, front to back: byte `i` is written after byte `2i`, the count's low
            // byte, was read.
            for i in 0..cells {
                if let Some(&v) = all.get(2 * i) {
                    if let Some(b) = all.get_mut(i) {
                        *b = v;
                    }
                }
            }
            cells
        } else {
            2 * cells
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
            frame_narrow(frames, storage, self.cells, out);
        } else {
            frame_wide(frames, storage, self.cells, out);
        }
        Ok(())
    }
}

/// [`Tally::compute`] on counts of a byte, in `storage` as [`Tally`] lays them out for
/// `cells` cells, into the map's cells `out`.
#[inline(never)]
fn frame_narrow(frames: &FrameSet<'_>, storage: &mut [u8], cells: usize, out: &mut [u8]) {
    let (views, left) = storage.split_at_mut(cells.min(storage.len()));
    // `left` holds `views` here: `new` copied them, and every frame's last pass restores them.
    let left = left.get_mut(..cells).unwrap_or(&mut []);
    count_down(frames, &mut |cells: &[u32]| {
        // The block's cells were all read before this: the core need not hold a load of a
        // tally back until it knows the address of the store before it.
        core::sync::atomic::compiler_fence(core::sync::atomic::Ordering::SeqCst);
        for &cell in cells {
            // The sentinel, and the `u32::MAX` of an entry past the table, are past the
            // counts: skipped by the same test.
            if let Some(n) = left.get_mut(cell as usize) {
                *n = n.wrapping_sub(1);
            }
        }
    });
    // Eq. 5: a viewed cell whose every mapping differs is occupied, the others free; and the
    // counts restored for the next frame, in the same pass.
    let cells = out
        .iter_mut()
        .zip(frames.lut.coverage())
        .zip(left.iter_mut());
    for (((m, &cov), n), &v) in cells.zip(views.iter()) {
        *m = cell_state(cov != 0, *n == 0);
        *n = v;
    }
}

/// [`frame_narrow`] on counts of a little-endian `u16`.
#[inline(never)]
fn frame_wide(frames: &FrameSet<'_>, storage: &mut [u8], cells: usize, out: &mut [u8]) {
    let (views, left) = storage.split_at_mut((2 * cells).min(storage.len()));
    let left = left.get_mut(..2 * cells).unwrap_or(&mut []);
    count_down(frames, &mut |cells: &[u32]| {
        core::sync::atomic::compiler_fence(core::sync::atomic::Ordering::SeqCst);
        for &cell in cells {
            if let Some(n) = wide(left, cell) {
                *n = u16::from_le_bytes(*n).wrapping_sub(1).to_le_bytes();
            }
        }
    });
    let cells = out
        .iter_mut()
        .zip(frames.lut.coverage())
        .zip(left.chunks_exact_mut(2));
    for (((m, &cov), n), v) in cells.zip(views.chunks_exact(2)) {
        *m = cell_state(cov != 0, n == [0, 0]);
        n.copy_from_slice(v);
    }
}

/// The two bytes of `u16` count `cell` of `counts`, or `None` past them (the sentinel, the
/// `u32::MAX` of an entry past the table).
#[inline(always)]
fn wide(counts: &mut [u8], cell: u32) -> Option<&mut [u8; 2]> {
    let at = (cell as usize).checked_mul(2)?;
    counts.get_mut(at..at.checked_add(2)?)?.try_into().ok()
}

/// A cell's state (eq. 5) without a branch, so that the compiler vectorises the last pass:
/// unknown when no pixel views it, else occupied when every mapping differs, else free.
#[inline(always)]
fn cell_state(seen: bool, occupied: bool) -> u8 {
    let seen = u8::from(seen).wrapping_neg();
    let occupied = u8::from(occupied).wrapping_neg();
    (seen & ((occupied & OCCUPIED) | (!occupied & FREE))) | (!seen & UNKNOWN)
}

/// Every camera of `frames` walked ([`walk`]) with its difference test (eq. 4), `hit` given
/// the cells (possibly the sentinel, or `u32::MAX` for an entry past the table) of the
/// mappings whose pixel differs, a batch at a time.
#[inline(always)]
fn count_down(frames: &FrameSet<'_>, hit: &mut impl FnMut(&[u32])) {
    let lut = frames.lut;
    for c in 0..lut.camera_count() {
        let (Some(live), Some(bg)) = (frames.live.get(c), frames.background.get(c)) else {
            continue;
        };
        let tau = frames.threshold(c);
        // Bit k of the mask: pixel `at + k` differs (eq. 4), over the `n` pixels from `at`.
        let mut differs = |at: usize, n: usize| -> u32 {
            match (live.get(at..at + n), bg.get(at..at + n)) {
                // One pixel, as an extra mapping's: tested here, without a call.
                (Some(&[l]), Some(&[b])) => u32::from(l.abs_diff(b) > tau),
                (Some(l), Some(b)) => mask(l, b, tau),
                _ => 0,
            }
        };
        walk(lut, c, &mut differs, hit);
    }
}

/// Bit `k` set where `|live[k] - bg[k]| > tau` (eq. 4 negated) for the first [`LANES`]
/// pixels, and nonzero exactly when some pixel of the slices differs, however long they are:
/// a stretch without a difference is found by one vectorised pass before any bit is made.
///
/// Out of line and not generic, so compiled once, here: the same code in every program that
/// uses the kernel. Inlined into the walk, its code was left to the crate using the kernel,
/// and on configuration (a) of `freespace bench` the kernel took up to a fifth more time
/// where that code came out longer.
#[inline(never)]
fn mask(live: &[u8], bg: &[u8], tau: u8) -> u32 {
    // How far a pixel differs beyond tau: zero for a pixel that sees the floor.
    let beyond = |(&l, &b): (&u8, &u8)| l.abs_diff(b).saturating_sub(tau);
    if let (Ok(l), Ok(b)) = (<&[u8; LANES]>::try_from(live), <&[u8; LANES]>::try_from(bg)) {
        // The test first, on registers, and the bits only for a block that has a difference
        // (made again from the images: an array of the differences would go through memory).
        if l.iter().zip(b).map(beyond).fold(0u8, |a, x| a | x) == 0 {
            return 0;
        }
        return l
            .iter()
            .zip(b)
            .enumerate()
            .fold(0u32, |m, (k, p)| m | (u32::from(beyond(p) != 0) << k));
    }
    // Any other stretch (one pixel's is tested by the caller, inline): one accumulator per
    // lane, reduced once at the end.
    let mut acc = [0u8; LANES];
    for (l, b) in live.chunks_exact(LANES).zip(bg.chunks_exact(LANES)) {
        for (a, p) in acc.iter_mut().zip(l.iter().zip(b)) {
            *a |= beyond(p);
        }
    }
    let mut any = acc.iter().fold(0u8, |a, &x| a | x);
    let done = live.len() / LANES * LANES;
    let (l, b) = (
        live.get(done..).unwrap_or(&[]),
        bg.get(done..).unwrap_or(&[]),
    );
    let mut bits = 0u32;
    for (k, p) in l.iter().zip(b).enumerate() {
        let x = beyond(p);
        any |= x;
        bits |= u32::from(x != 0) << (k % LANES);
    }
    if any == 0 {
        0
    } else if live.len() <= LANES {
        bits
    } else {
        1
    }
}

/// Walks camera `c`'s mappings in blocks of [`LANES`] pixels: `differs(at, n)` gives the bits
/// of the block's pixels (offsets `at..at + n` of the image) that count (nonzero for a longer
/// stretch with a difference, see [`mask`]), and `hit` receives the cells of the mappings
/// whose bit is set (possibly the sentinel, for a pixel inside a span that views no cell), a
/// batch at a time. Then the camera's extra mappings, in chunks. Every mapping of the camera is
/// visited exactly once when every bit is set.
fn walk(
    lut: &Lut<'_>,
    c: usize,
    differs: &mut impl FnMut(usize, usize) -> u32,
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
            IndexWidth::U16 => walk_plain::<U16>(lut, c, w, t.as_bytes(), differs, hit),
            IndexWidth::U32 => walk_plain::<U32>(lut, c, w, t.as_bytes(), differs, hit),
        },
        None => walk_compact(lut, c, cam.height, w, differs, hit),
    }
    if let Some(x) = lut.extras(c) {
        let args = (x.as_bytes(), x.first_pixel());
        match (x.pixel_width(), x.cell_width()) {
            (IndexWidth::U16, IndexWidth::U16) => walk_extras::<U16, U16>(args, differs, hit),
            (IndexWidth::U16, IndexWidth::U32) => walk_extras::<U16, U32>(args, differs, hit),
            (IndexWidth::U32, IndexWidth::U16) => walk_extras::<U32, U16>(args, differs, hit),
            (IndexWidth::U32, IndexWidth::U32) => walk_extras::<U32, U32>(args, differs, hit),
        }
    }
}

/// Appends `cell` to the first `*m` of `cells`; dropped when they are full, which the callers'
/// batch sizes rule out.
#[inline(always)]
fn push(cells: &mut [u32], m: &mut usize, cell: u32) {
    if let Some(slot) = cells.get_mut(*m) {
        *slot = cell;
        *m += 1;
    }
}

/// [`walk`] over the compact `L_I` of camera `c` (`height` rows of `w` pixels): per row with a
/// difference, its blocks; a block with a difference decoded (the running cell of its codes,
/// or its raw entries) and its cells of the pixels whose bit is set given to `hit`.
fn walk_compact(
    lut: &Lut<'_>,
    c: usize,
    height: u32,
    w: usize,
    differs: &mut impl FnMut(usize, usize) -> u32,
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
        if at < end && differs(at, end - at) == 0 {
            continue;
        }
        for block in row.blocks() {
            let n = end.saturating_sub(at).min(LANES);
            let bits = differs(at, n) & ones(n);
            at += LANES;
            if bits == 0 {
                continue;
            }
            let mut m = 0;
            match block {
                Block::Coded { start, codes } => {
                    let mut cell = start;
                    for (k, &code) in codes.iter().enumerate().take(n) {
                        cell = cell.wrapping_add(steps[code as usize]);
                        if code != PAD && bits & (1 << k) != 0 {
                            push(&mut cells, &mut m, cell);
                        }
                    }
                }
                Block::Raw(t) => {
                    for (k, cell) in t.iter().enumerate().take(n) {
                        if bits & (1 << k) != 0 {
                            push(&mut cells, &mut m, cell);
                        }
                    }
                }
            }
            hit(cells.get(..m).unwrap_or(&[]));
        }
    }
}

/// Extra mappings tested together by [`walk_extras`] before any is looked at alone.
const EXTRAS_CHUNK: usize = 64;

/// [`walk`] over one camera's extra mappings, records of a pixel `P` and a cell `C` read in
/// place (`bytes`, pixels counted from `first_pixel`): the records come sorted by pixel
/// (`Lut::parse` proved it), so a chunk of them whose pixels, first to last, show no
/// difference is skipped after one test of that stretch of the image.
#[inline(always)]
fn walk_extras<P: Entry, C: Entry>(
    (bytes, first_pixel): (&[u8], u32),
    differs: &mut impl FnMut(usize, usize) -> u32,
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
        if first <= last && differs(first, last - first + 1) == 0 {
            continue;
        }
        let mut m = 0;
        for rec in chunk.chunks_exact(len) {
            if differs(pixel(rec), 1) & 1 != 0 {
                push(&mut cells, &mut m, cell(rec));
            }
        }
        hit(cells.get(..m).unwrap_or(&[]));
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
    differs: &mut impl FnMut(usize, usize) -> u32,
    hit: &mut impl FnMut(&[u32]),
) {
    // The blocks with a difference are found first, up to `PENDING` of them; then their
    // entries are read, one run of loads with nothing else between them, so that the misses
    // of different blocks overlap; then their cells are counted.
    let mut pending = [(0usize, 0u32); PENDING];
    let mut np = 0;
    let mut cells = [0u32; PENDING * LANES];
    let mut flush = |pending: &[(usize, u32)]| {
        let mut m = 0;
        for &(at, mut bits) in pending {
            let block = entries.get(at * E::BYTES..).unwrap_or(&[]);
            while bits != 0 {
                let k = bits.trailing_zeros() as usize;
                bits &= bits - 1;
                push(&mut cells, &mut m, E::read(block, k, u32::MAX));
            }
        }
        hit(cells.get(..m).unwrap_or(&[]));
    };
    for (row, (start, end)) in lut.row_spans(c).enumerate() {
        let (mut at, end) = (row * w + start as usize, row * w + end as usize);
        // A span without a difference, as most are on a mostly empty floor, costs one pass.
        if at < end && differs(at, end - at) == 0 {
            continue;
        }
        while at < end {
            let n = (end - at).min(LANES);
            let bits = differs(at, n) & ones(n);
            if bits != 0 {
                if let Some(slot) = pending.get_mut(np) {
                    *slot = (at, bits);
                    np += 1;
                }
                if np == PENDING {
                    flush(&pending);
                    np = 0;
                }
            }
            at += n;
        }
    }
    flush(pending.get(..np).unwrap_or(&[]));
}

/// Blocks with a difference that [`walk_plain`] finds before it reads their entries.
const PENDING: usize = 16;

/// The mask of the lowest `n` bits, `n <= 32`.
#[inline(always)]
fn ones(n: usize) -> u32 {
    u32::MAX.checked_shr(32 - n as u32).unwrap_or(0)
}
