//! The fast image-based kernel and the paper's parallel decompositions (sections 4.3-4.5).
//!
//! The hot loop is `span`: over the pixels of one image row that can view a cell (the row's
//! span from the LUT; pixels outside it are never read), `LANES` pixels at a time, it computes
//! "no difference" for all lanes at once (a loop the compiler vectorises), turns each lane into
//! a cell index or the sentinel without a branch, and stores `Free` to each. Every store goes
//! to `cells[index]` of a slice exactly `sentinel + 1` long, so the index is in range by
//! construction (`Lut::parse` proved every entry `<= sentinel`) and is stored without a
//! bounds check (the one `unsafe` of the kernel, checked in debug builds).
//!
//! Write hazards: in every decomposition workers only ever store `Free`, never clear it, so
//! the order of their stores cannot matter. The image-level and pixel-level workers each write
//! a map of their own (sharing one map makes two cores fight over every cache line they both
//! write, which was measured to cost more than the work); [`merge`] then folds the workers'
//! maps into one, free winning, which equals the sequential map. The map-level workers write
//! disjoint rows of one map and need no merge.

use super::{Entry, FrameError, FrameSet, FREE, U16, U32};
use crate::luts::compact::{self, Block, BLOCK, PAD};
use crate::luts::{IndexWidth, Lut};
use crate::map::OccupancyMap;
use core::ops::Range;

/// Pixels processed per step of the hot loop: as many as a block of the compact `L_I`.
pub const LANES: usize = BLOCK;

/// Where the kernel stores free cells: a plain byte slice, or a map shared between workers.
trait FreeStore {
    /// Marks cell `index` free; `index` is at most the sentinel.
    fn set_free(&mut self, index: u32);
}

/// Cells of one map frame, the sentinel included, for a single worker.
///
/// Invariant: `cells.len() == sentinel + 1` for the LUT of the frames it is used with, so every
/// index `span` can produce (an `L_I` entry, which `Lut::parse` proved `<= sentinel`, or the
/// sentinel itself) and every cell of an extra mapping (proved `< sentinel`) is in range.
struct Plain<'a> {
    cells: &'a mut [u8],
}

impl FreeStore for Plain<'_> {
    #[inline(always)]
    fn set_free(&mut self, index: u32) {
        debug_assert!(
            (index as usize) < self.cells.len(),
            "cell {index} out of range"
        );
        // SAFETY: by the invariant of `Plain`, `index <= sentinel < cells.len()`. Debug builds
        // check it above; the property tests of the kernel run every variant in debug builds
        // over random LUTs (`variants_agree_with_reference`, `wide_images_agree`).
        #[allow(unsafe_code)]
        unsafe {
            *self.cells.get_unchecked_mut(index as usize) = FREE;
        }
    }
}

/// Extra mappings per group of [`extras_loop`]: as many cell indices as stay in registers.
const GROUP: usize = 8;

/// The hot loop (paper, eq. 5 over one row span, section 4.1 with sentinel addressing): for
/// every pixel with `|live - background| <= tau`, store `Free` to its cell.
#[inline(always)]
fn span<E: Entry, S: FreeStore>(
    entries: &[u8],
    live: &[u8],
    bg: &[u8],
    tau: u8,
    sentinel: u32,
    store: &mut S,
) {
    let mut target = [0u32; LANES];
    let chunks = entries
        .chunks_exact(LANES * E::BYTES)
        .zip(live.chunks_exact(LANES).zip(bg.chunks_exact(LANES)));
    let mut same = [0u8; LANES];
    for (e, (l, b)) in chunks {
        // Eq. 4 for all lanes at once: 0xff where the pixel shows no difference.
        for ((s, &l), &b) in same.iter_mut().zip(l).zip(b) {
            *s = if l.abs_diff(b) <= tau { 0xff } else { 0 };
        }
        // Each lane's cell, or the sentinel, selected by mask rather than by branch.
        for (k, (t, &s)) in target.iter_mut().zip(&same).enumerate() {
            let m = s as i8 as i32 as u32;
            *t = (E::read(e, k, sentinel) & m) | (sentinel & !m);
        }
        for &t in &target {
            store.set_free(t);
        }
    }
    let done = live.len() / LANES * LANES;
    let tail = live
        .get(done..)
        .unwrap_or(&[])
        .iter()
        .zip(bg.get(done..).unwrap_or(&[]));
    for (k, (&l, &b)) in tail.enumerate() {
        if l.abs_diff(b) <= tau {
            store.set_free(E::read(entries, done + k, sentinel));
        }
    }
}

/// Runs `span` over rows `rows` of camera `c`, skipping the pixels outside the rows' spans,
/// then the camera's extra mappings whose pixel lies in those rows.
///
/// Spans of consecutive rows closer than [`LANES`] pixels (in row-major order) are joined, and
/// every run is widened to a whole number of lanes where the image allows. Pixels added this
/// way are real pixels of the image: those outside any span hold the sentinel and store
/// nowhere that matters, the others are simply processed twice, which cannot change a map in
/// which free is only ever set. So the scalar tail runs at most once per camera.
fn camera_rows<S: FreeStore>(frames: &FrameSet<'_>, c: usize, rows: Range<u32>, store: &mut S) {
    let lut: &Lut<'_> = frames.lut;
    // The plain `L_I` where the file holds it: on the host the kernel is bound by its work
    // per pixel, not by the bytes it reads, and the compact table's running sum costs more
    // than the bytes it saves (`freespace bench` measures both). A device's LUT holds the
    // compact table alone.
    if !lut.tables().image {
        compact_rows(frames, c, rows, store);
        return;
    }
    let (Some(cam), Some(table), Some(live), Some(bg)) = (
        lut.camera(c),
        lut.image_table(c),
        frames.live.get(c),
        frames.background.get(c),
    ) else {
        return;
    };
    let tau = frames.threshold(c);
    let sentinel = lut.cell_sentinel();
    let w = cam.width as usize;
    let total = live.len();
    let width = table.width();
    let eb = width.bytes();
    let mut run = |a: usize, b: usize| {
        let padded = (b - a).div_ceil(LANES) * LANES;
        let b = (a + padded).min(total);
        let a = b.saturating_sub(padded);
        let (Some(e), Some(l), Some(g)) = (
            table.as_bytes().get(a * eb..b * eb),
            live.get(a..b),
            bg.get(a..b),
        ) else {
            return;
        };
        match width {
            IndexWidth::U16 => span::<U16, S>(e, l, g, tau, sentinel, store),
            IndexWidth::U32 => span::<U32, S>(e, l, g, tau, sentinel, store),
        }
    };
    let rows = rows.start.min(cam.height)..rows.end.min(cam.height);
    let mut current: Option<(usize, usize)> = None;
    for (row, (start, end)) in lut
        .row_spans(c)
        .enumerate()
        .skip(rows.start as usize)
        .take(rows.len())
    {
        if start >= end {
            continue;
        }
        let (a, b) = (row * w + start as usize, row * w + end as usize);
        current = match current {
            Some((ca, cb)) if a <= cb + LANES => Some((ca, b)),
            Some((ca, cb)) => {
                run(ca, cb);
                Some((a, b))
            }
            None => Some((a, b)),
        };
    }
    if let Some((a, b)) = current {
        run(a, b);
    }
    // Row ranges are clamped to the image, whose pixel count fits a u32 (`Lut::parse`).
    let (first, last) = (rows.start * cam.width, rows.end * cam.width);
    free_extras(frames, c, first, last, store);
}

/// Camera `c`'s extra mappings whose pixel offset is in `first..last` (eq. 4 and 5 for each):
/// the records read in place, with the widths of the file chosen once for the whole list.
fn free_extras<S: FreeStore>(
    frames: &FrameSet<'_>,
    c: usize,
    first: u32,
    last: u32,
    store: &mut S,
) {
    let (Some(extras), Some(live), Some(bg)) = (
        frames.lut.extras(c),
        frames.live.get(c),
        frames.background.get(c),
    ) else {
        return;
    };
    let x = extras.pixels(first, last);
    let (tau, sentinel) = (frames.threshold(c), frames.lut.cell_sentinel());
    let args = (x.as_bytes(), x.first_pixel(), *live, *bg, tau, sentinel);
    match (x.pixel_width(), x.cell_width()) {
        (IndexWidth::U16, IndexWidth::U16) => extras_loop::<U16, U16, S>(args, store),
        (IndexWidth::U16, IndexWidth::U32) => extras_loop::<U16, U32, S>(args, store),
        (IndexWidth::U32, IndexWidth::U16) => extras_loop::<U32, U16, S>(args, store),
        (IndexWidth::U32, IndexWidth::U32) => extras_loop::<U32, U32, S>(args, store),
    }
}

/// The loop of [`free_extras`] for one pair of field widths: per record, its pixel's test and
/// a store of `Free` to its cell, or to the sentinel when the pixel shows a difference (no
/// branch on the image's content).
#[inline(always)]
fn extras_loop<P: Entry, C: Entry, S: FreeStore>(
    (bytes, first_pixel, live, bg, tau, sentinel): (&[u8], u32, &[u8], &[u8], u8, u32),
    store: &mut S,
) {
    let target = |rec: &[u8]| {
        let p = P::read(rec, 0, 0).wrapping_sub(first_pixel) as usize;
        let cell = C::read(rec.get(P::BYTES..).unwrap_or(&[]), 0, sentinel);
        let floor = match (live.get(p), bg.get(p)) {
            (Some(&l), Some(&b)) => l.abs_diff(b) <= tau,
            _ => false,
        };
        // An extra's cell is below the sentinel (`Lut::parse`), as `Plain` requires. Selected
        // by mask, not by branch: the image's content decides it.
        let m = (floor as u32).wrapping_neg();
        (cell & m) | (sentinel & !m)
    };
    let len = P::BYTES + C::BYTES;
    let mut groups = bytes.chunks_exact(len * GROUP);
    for g in &mut groups {
        let mut t = [0u32; GROUP];
        for (t, rec) in t.iter_mut().zip(g.chunks_exact(len)) {
            *t = target(rec);
        }
        // All of the group's reads before its stores: a core that holds a load back until
        // the addresses of older stores are known would otherwise wait, for every record, on
        // the store before it, whose address came from the record before (three dependent
        // loads per extra). On the benchmark's AMD EPYC a loop that reads an index and stores
        // through it takes about 5 cycles a store, and 1 when eight indices are read first.
        core::sync::atomic::compiler_fence(core::sync::atomic::Ordering::SeqCst);
        for &t in &t {
            store.set_free(t);
        }
    }
    for rec in groups.remainder().chunks_exact(len) {
        store.set_free(target(rec));
    }
}

/// The hot loop over one coded block of the compact `L_I` (eq. 5 over `LANES` pixels): the
/// running cell of the block's codes, and for every pixel inside the span (code not [`PAD`])
/// with `|live - background| <= tau` a store of `Free` to it, the others to the sentinel.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn coded<S: FreeStore>(
    start: u32,
    codes: &[u8; LANES],
    live: &[u8; LANES],
    bg: &[u8; LANES],
    tau: u8,
    sentinel: u32,
    steps: &[u32; 256],
    store: &mut S,
) {
    let mut cell = start;
    let mut target = [0u32; LANES];
    for (t, &code) in target.iter_mut().zip(codes) {
        cell = cell.wrapping_add(steps[code as usize]);
        *t = cell;
    }
    let mut same = [0u8; LANES];
    for (((s, &l), &b), &code) in same.iter_mut().zip(live).zip(bg).zip(codes) {
        *s = if l.abs_diff(b) <= tau && code != PAD {
            0xff
        } else {
            0
        };
    }
    for (t, &s) in target.iter_mut().zip(&same) {
        let m = s as i8 as i32 as u32;
        *t = (*t & m) | (sentinel & !m);
    }
    for &t in &target {
        // A decoded cell of a pixel inside the span is below the sentinel (`Lut::parse`
        // replayed every block), the others were replaced by the sentinel: as `Plain` needs.
        store.set_free(t);
    }
}

/// [`camera_rows`] over the compact `L_I`: per row, its blocks; a coded block by [`coded`], a
/// raw one by `span`; a block that would read past the image's last pixel (only the last
/// row's) one pixel at a time. Then the extra mappings of those rows.
fn compact_rows<S: FreeStore>(frames: &FrameSet<'_>, c: usize, rows: Range<u32>, store: &mut S) {
    let lut: &Lut<'_> = frames.lut;
    let (Some(cam), Some(live), Some(bg)) =
        (lut.camera(c), frames.live.get(c), frames.background.get(c))
    else {
        return;
    };
    let tau = frames.threshold(c);
    let sentinel = lut.cell_sentinel();
    let steps = compact::steps(lut.cols());
    let w = cam.width as usize;
    let rows = rows.start.min(cam.height)..rows.end.min(cam.height);
    for y in rows.clone() {
        let Some(row) = lut.compact_row(c, y) else {
            continue;
        };
        let mut at = y as usize * w + row.start as usize;
        let end = y as usize * w + row.end as usize;
        for block in row.blocks() {
            let lanes = (
                live.get(at..at + LANES)
                    .and_then(|l| <&[u8; LANES]>::try_from(l).ok()),
                bg.get(at..at + LANES)
                    .and_then(|b| <&[u8; LANES]>::try_from(b).ok()),
            );
            match (block, lanes) {
                (Block::Coded { start, codes }, (Some(l), Some(b))) => {
                    if let Ok(codes) = <&[u8; LANES]>::try_from(codes) {
                        coded(start, codes, l, b, tau, sentinel, &steps, store);
                    }
                }
                (Block::Raw(t), (Some(l), Some(b))) => match t.width() {
                    IndexWidth::U16 => span::<U16, S>(t.as_bytes(), l, b, tau, sentinel, store),
                    IndexWidth::U32 => span::<U32, S>(t.as_bytes(), l, b, tau, sentinel, store),
                },
                (block, _) => {
                    // The image ends inside the block: its pixels up to the span's end.
                    let n = end.saturating_sub(at).min(LANES);
                    let mut cell = match block {
                        Block::Coded { start, .. } => start,
                        Block::Raw(_) => 0,
                    };
                    for k in 0..n {
                        let index = match block {
                            Block::Coded { codes, .. } => {
                                let code = codes.get(k).copied().unwrap_or(PAD);
                                cell = cell.wrapping_add(steps[code as usize]);
                                if code == PAD {
                                    sentinel
                                } else {
                                    cell
                                }
                            }
                            Block::Raw(t) => t.get(k).unwrap_or(sentinel),
                        };
                        if let (Some(&l), Some(&b)) = (live.get(at + k), bg.get(at + k)) {
                            if l.abs_diff(b) <= tau {
                                store.set_free(index);
                            }
                        }
                    }
                }
            }
            at += LANES;
        }
    }
    let (first, last) = (rows.start * cam.width, rows.end * cam.width);
    free_extras(frames, c, first, last, store);
}

/// The fast sequential kernel over every camera into the cells (sentinel included) of a map
/// already reset for the frame.
pub(super) fn image_fast(frames: &FrameSet<'_>, cells: &mut [u8]) {
    let mut store = Plain { cells };
    for c in 0..frames.lut.camera_count() {
        camera_rows(frames, c, 0..u32::MAX, &mut store);
    }
}

/// The extra mappings of every camera alone, by the fast kernel's loop: what
/// [`super::add_extras`] runs on a map `begin` or `compute` has checked.
pub(super) fn extras_fast(frames: &FrameSet<'_>, cells: &mut [u8]) {
    let mut store = Plain { cells };
    for c in 0..frames.lut.camera_count() {
        free_extras(frames, c, 0, u32::MAX, &mut store);
    }
}

fn worker_cells<'m, S: AsRef<[u8]> + AsMut<[u8]>>(
    frames: &FrameSet<'_>,
    map: &'m mut OccupancyMap<S>,
) -> Result<&'m mut [u8], FrameError> {
    super::check_map(frames.lut, map)?;
    Ok(map.storage_mut())
}

/// Image-level decomposition (paper, section 4.3): the fast kernel over cameras `cameras`
/// only, into `map`, this worker's own map started with [`super::begin`]. The workers' maps,
/// for camera ranges that together cover all cameras, [`merge`] into the map of
/// [`super::compute`].
pub fn image_level<S: AsRef<[u8]> + AsMut<[u8]>>(
    frames: &FrameSet<'_>,
    cameras: Range<usize>,
    map: &mut OccupancyMap<S>,
) -> Result<(), FrameError> {
    let mut store = Plain {
        cells: worker_cells(frames, map)?,
    };
    for c in cameras {
        camera_rows(frames, c, 0..u32::MAX, &mut store);
    }
    Ok(())
}

/// Pixel-level decomposition (paper, section 4.4): the fast kernel over image rows `rows` of
/// every camera, into this worker's own map started with [`super::begin`]. The workers' maps,
/// for row ranges that together cover all rows, [`merge`] into the map of [`super::compute`].
pub fn pixel_level<S: AsRef<[u8]> + AsMut<[u8]>>(
    frames: &FrameSet<'_>,
    rows: Range<u32>,
    map: &mut OccupancyMap<S>,
) -> Result<(), FrameError> {
    let mut store = Plain {
        cells: worker_cells(frames, map)?,
    };
    for c in 0..frames.lut.camera_count() {
        camera_rows(frames, c, rows.clone(), &mut store);
    }
    Ok(())
}

/// Folds a worker's cells into `into`, cell by cell, free winning: with the states ordered
/// `Free < Occupied < Unknown` this is the minimum, and since every worker's map started from
/// the same frame ([`super::begin`]) a cell ends free exactly when some worker saw it free.
/// `into` and `from` are the same rows of two maps ([`OccupancyMap::cells_mut`] and
/// [`OccupancyMap::as_bytes`]); workers may merge disjoint row ranges in parallel.
pub fn merge(into: &mut [u8], from: &[u8]) {
    for (a, &b) in into.iter_mut().zip(from) {
        *a = (*a).min(b);
    }
}

/// Map-level decomposition (paper, section 4.5): the map-based algorithm over map rows
/// `rows`, writing only `cells`, the bytes of those rows (`rows.len() * cols`, as split from
/// [`crate::map::OccupancyMap::cells_mut`] after [`super::begin`]). No two workers write the
/// same cell, so there are no write hazards.
pub fn map_level(frames: &FrameSet<'_>, rows: Range<u32>, cells: &mut [u8]) {
    let lut = frames.lut;
    let cols = lut.cols() as usize;
    let rows = rows.start.min(lut.rows())..rows.end.min(lut.rows());
    let first = rows.start as usize * cols;
    let last = rows.end as usize * cols;
    let sentinel = lut.pixel_sentinel();
    for (cell, out) in (first..last).zip(cells.iter_mut()) {
        let Some(slots) = lut.map_slots(cell) else {
            continue;
        };
        if slots
            .iter()
            .take_while(|&p| p != sentinel)
            .any(|p| frames.pixel_sees_floor(p))
        {
            *out = FREE;
        }
    }
    // The spill list is sorted by cell: skip to this range and stop after it.
    for (cell, pixel) in lut.spill_entries() {
        let cell = cell as usize;
        if cell >= last {
            break;
        }
        if cell < first {
            continue;
        }
        if let Some(out) = cells.get_mut(cell - first) {
            if *out != FREE && frames.pixel_sees_floor(pixel) {
                *out = FREE;
            }
        }
    }
}
