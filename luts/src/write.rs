//! Encoding LUT files on the host (feature `std`).

use crate::compact::{self, BLOCK, PAD, RAW};
use crate::{IndexWidth, Tables, CAMERA_LEN, CRC, HEADER_LEN, MAGIC, SPAN_LEN, VERSION};
use std::fmt;

/// Marks a pixel that views no map cell in [`CameraTable::cells`].
pub const NO_CELL: u32 = u32::MAX;

/// The image-to-map mapping of one camera, as LUT generation computes it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct CameraTable {
    /// Image width in pixels.
    pub width: u32,
    /// Image height in pixels.
    pub height: u32,
    /// Difference threshold `tau` recorded for the camera.
    pub threshold: u8,
    /// Per pixel, row-major: the linear index of the cell it views, or [`NO_CELL`].
    pub cells: Vec<u32>,
    /// Extra mappings `(pixel offset, cell)` (see "Extra mappings" in the crate
    /// documentation): cells this camera views that no pixel's entry of `cells` names, each
    /// with the pixel its centre projects to. Any order; no pair twice, and never the
    /// pixel's own entry of `cells`.
    pub extra: Vec<(u32, u32)>,
}

/// An encoded LUT with the figures of its map table.
#[derive(Debug, Clone, PartialEq)]
pub struct Encoded {
    /// The file.
    pub bytes: Vec<u8>,
    /// `K`, the pixel slots per cell of `L_M`.
    pub k: u16,
    /// All pixel-to-cell mappings, the extra mappings included.
    pub mappings: u64,
    /// The extra mappings of all cameras.
    pub extras: u64,
    /// Mappings held in the `K` slots; the rest are in the spill list.
    pub in_slots: u64,
    /// The tables written.
    pub tables: Tables,
    /// The compact `L_I` in figures (computed whatever the tables written).
    pub compact: CompactFigures,
}

/// How well the compact `L_I` ([`crate::compact`]) encodes a LUT's tables.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct CompactFigures {
    /// Pixels whose `L_I` entry is a cell.
    pub mapped_pixels: u64,
    /// Bytes of the compact `L_I`: the row offsets and the blocks.
    pub bytes: u64,
    /// Bytes of the plain `L_I`: one cell index per pixel of every image.
    pub plain_bytes: u64,
    /// Blocks in all.
    pub blocks: u64,
    /// Raw blocks among them (a step that did not fit, or a pixel inside a span viewing no
    /// cell).
    pub raw_blocks: u64,
    /// Entropy of the step from one mapped pixel to the next along a span, bits (the
    /// information a per-pixel code must carry at the least).
    pub step_entropy_bits: f64,
}

impl CompactFigures {
    /// Bytes of the compact `L_I` per mapped pixel.
    pub fn bytes_per_mapped_pixel(&self) -> f64 {
        self.bytes as f64 / self.mapped_pixels.max(1) as f64
    }

    /// Bytes of the plain `L_I` per mapped pixel.
    pub fn plain_bytes_per_mapped_pixel(&self) -> f64 {
        self.plain_bytes as f64 / self.mapped_pixels.max(1) as f64
    }
}

impl Encoded {
    /// Marks the record as the LUT of the plane `z_mm` above the floor (header offset 28, see
    /// "Planes" in the crate documentation) and recomputes the CRC.
    pub fn set_plane_z(&mut self, z_mm: i32) {
        let n = self.bytes.len();
        if n < crate::HEADER_LEN + crate::CRC_LEN {
            return;
        }
        self.bytes[28..32].copy_from_slice(&z_mm.to_le_bytes());
        let crc = crate::CRC.checksum(&self.bytes[..n - crate::CRC_LEN]);
        self.bytes[n - crate::CRC_LEN..].copy_from_slice(&crc.to_le_bytes());
    }

    /// Share of all mappings that fit in the `K` slots (1.0 when there are none).
    pub fn slot_coverage(&self) -> f64 {
        if self.mappings == 0 {
            1.0
        } else {
            self.in_slots as f64 / self.mappings as f64
        }
    }
}

/// Why tables cannot be encoded.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EncodeError {
    /// Zero or more than 255 cameras.
    CameraCount(usize),
    /// A map of zero cells, or of so many that indices overflow.
    MapSize,
    /// Camera `camera`'s cell list is not `width * height` long, or its size is zero.
    TableSize {
        /// Camera index.
        camera: usize,
    },
    /// Camera `camera`'s pixel `pixel` names a cell outside the map.
    CellOutOfRange {
        /// Camera index.
        camera: usize,
        /// Pixel offset in the image.
        pixel: usize,
    },
    /// Camera `camera`'s extra mapping `index` names a pixel outside the image or a cell
    /// outside the map, repeats another, or repeats the pixel's own cell.
    BadExtra {
        /// Camera index.
        camera: usize,
        /// Index in [`CameraTable::extra`].
        index: usize,
    },
    /// The file would exceed 4 GiB or the pixel ids 32 bits.
    TooLarge,
    /// Neither the plain nor the compact `L_I` was asked for.
    NoImageTable,
}

impl fmt::Display for EncodeError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            EncodeError::CameraCount(n) => write!(f, "{n} cameras: a LUT holds 1 to 255"),
            EncodeError::MapSize => write!(f, "map size is zero or too large for 32-bit indices"),
            EncodeError::TableSize { camera } => {
                write!(
                    f,
                    "camera {camera}: cell table size does not match width x height"
                )
            }
            EncodeError::CellOutOfRange { camera, pixel } => {
                write!(
                    f,
                    "camera {camera}: pixel {pixel} names a cell outside the map"
                )
            }
            EncodeError::BadExtra { camera, index } => write!(
                f,
                "camera {camera}: extra mapping {index} is out of range, repeated, or the \
                 pixel's own cell"
            ),
            EncodeError::TooLarge => write!(f, "LUT would be larger than the format allows"),
            EncodeError::NoImageTable => write!(f, "a LUT needs the plain or the compact L_I"),
        }
    }
}

impl std::error::Error for EncodeError {}

/// The smallest `K` such that at least `share` of all mappings fit in `K` slots per cell
/// (paper, section 4.2: "at least 95% of the mappings").
pub fn choose_k(per_cell: &[u32], share: f64) -> u16 {
    let total: u64 = per_cell.iter().map(|&n| n as u64).sum();
    if total == 0 {
        return 0;
    }
    let max = per_cell
        .iter()
        .copied()
        .max()
        .unwrap_or(0)
        .min(u16::MAX as u32);
    // hist[n] = number of cells with exactly n mappings (capped).
    let mut hist = vec![0u64; max as usize + 1];
    for &n in per_cell {
        hist[(n.min(max)) as usize] += 1;
    }
    // fit(K) = sum min(n, K); fit(K) - fit(K-1) = cells with n >= K.
    let mut at_least: u64 = per_cell.len() as u64 - hist[0];
    let mut fit = 0u64;
    for k in 1..=max {
        fit += at_least;
        if fit as f64 >= share * total as f64 {
            return k as u16;
        }
        at_least -= hist[k as usize];
    }
    max as u16
}

/// Encodes the tables of a site as a LUT file with every table ([`Tables::HOST`]). `k = None`
/// chooses `K` by [`choose_k`] at 95%.
pub fn encode(
    cols: u32,
    rows: u32,
    cameras: &[CameraTable],
    k: Option<u16>,
) -> Result<Encoded, EncodeError> {
    encode_tables(cols, rows, cameras, k, Tables::HOST)
}

/// Encodes the tables of a site as a LUT file holding `tables` (at least one `L_I`; without
/// `L_M`, `K` is 0 whatever `k` says). `k = None` chooses `K` by [`choose_k`] at 95%.
pub fn encode_tables(
    cols: u32,
    rows: u32,
    cameras: &[CameraTable],
    k: Option<u16>,
    tables: Tables,
) -> Result<Encoded, EncodeError> {
    if Tables::from_bits(tables.bits()).is_none() {
        return Err(EncodeError::NoImageTable);
    }
    if cameras.is_empty() || cameras.len() > 255 {
        return Err(EncodeError::CameraCount(cameras.len()));
    }
    let cells = cols as u64 * rows as u64;
    if cells == 0 || cells >= u32::MAX as u64 {
        return Err(EncodeError::MapSize);
    }
    let cells = cells as usize;
    let mut total_pixels: u64 = 0;
    for (c, cam) in cameras.iter().enumerate() {
        let n = cam.width as u64 * cam.height as u64;
        if n == 0 || cam.cells.len() as u64 != n {
            return Err(EncodeError::TableSize { camera: c });
        }
        if let Some(p) = cam
            .cells
            .iter()
            .position(|&x| x != NO_CELL && x as usize >= cells)
        {
            return Err(EncodeError::CellOutOfRange {
                camera: c,
                pixel: p,
            });
        }
        total_pixels += n;
    }
    let extras = sorted_extras(cameras, cells)?;
    if total_pixels >= u32::MAX as u64 {
        return Err(EncodeError::TooLarge);
    }
    let cw = IndexWidth::for_max(cells as u64).ok_or(EncodeError::MapSize)?;
    let pw = IndexWidth::for_max(total_pixels).ok_or(EncodeError::TooLarge)?;

    // The mappings per cell, counted only to choose `K`.
    let mut per_cell = vec![0u32; if k.is_none() && tables.map { cells } else { 0 }];
    let mut coverage = vec![0u8; cells];
    // The last camera that counted each cell, plus one (at most 255 cameras).
    let mut counted_by = vec![0u8; cells];
    for (c, (cam, extra)) in cameras.iter().zip(&extras).enumerate() {
        // Below 255 cameras, checked above.
        let mark = (c + 1) as u8;
        let extra_cells = extra.iter().map(|&(_, x)| x);
        for x in cam
            .cells
            .iter()
            .copied()
            .filter(|&x| x != NO_CELL)
            .chain(extra_cells)
        {
            if let Some(n) = per_cell.get_mut(x as usize) {
                *n += 1;
            }
            if counted_by[x as usize] != mark {
                counted_by[x as usize] = mark;
                coverage[x as usize] += 1;
            }
        }
    }
    let k = if tables.map {
        k.unwrap_or_else(|| choose_k(&per_cell, 0.95))
    } else {
        0
    };
    let ku = k as usize;
    let sentinel = total_pixels as u32;
    let mut slots = vec![sentinel; cells * ku];
    let mut used = vec![0u32; cells];
    let mut spill: Vec<(u32, u32)> = Vec::new();
    let mut first = 0u32;
    let mut mappings = 0u64;
    // Pixels in ascending global order, each with its `L_I` cell and then its extra cells, so
    // that every cell's slots and spill entries come out ascending.
    let mut put = |x: u32, pixel: u32| {
        mappings += 1;
        let u = &mut used[x as usize];
        if (*u as usize) < ku {
            slots[x as usize * ku + *u as usize] = pixel;
            *u += 1;
        } else {
            spill.push((x, pixel));
        }
    };
    for (cam, extra) in cameras.iter().zip(&extras) {
        // The extras are sorted by pixel: each pixel's come after its `L_I` cell.
        let mut extra = extra.iter().copied().peekable();
        for (offset, &x) in (0u32..).zip(&cam.cells) {
            let pixel = first + offset;
            if x != NO_CELL {
                put(x, pixel);
            }
            while let Some((_, x)) = extra.next_if(|e| e.0 == offset) {
                put(x, pixel);
            }
        }
        first += cam.cells.len() as u32;
    }
    let extra_count: u64 = extras.iter().map(|e| e.len() as u64).sum();
    // Pushed in ascending pixel order: sorted by cell, they are sorted by (cell, pixel).
    sort_by_first(&mut spill, cells);
    let in_slots = mappings - spill.len() as u64;
    if !tables.map {
        spill.clear();
    }
    let cell_sentinel = cells as u32;
    let spans: Vec<Vec<(u32, u32)>> = cameras.iter().map(row_spans).collect();
    let (offsets, blocks, mut figures) = compact_table(cameras, &spans, cols, cell_sentinel, cw);
    figures.plain_bytes = total_pixels * cw.bytes() as u64;

    let total_rows: u64 = cameras.iter().map(|c| c.height as u64).sum();
    let plain = if tables.image { total_pixels } else { 0 };
    let (offsets, blocks) = if tables.compact {
        (offsets, blocks)
    } else {
        (Vec::new(), Vec::new())
    };
    let total = HEADER_LEN as u64
        + (cameras.len() * CAMERA_LEN) as u64
        + plain * cw.bytes() as u64
        + total_rows * SPAN_LEN as u64
        + offsets.len() as u64 * 4
        + blocks.len() as u64
        + cells as u64
        + (cells * ku * pw.bytes()) as u64
        + spill.len() as u64 * (cw.bytes() + pw.bytes()) as u64
        + extra_count * (cw.bytes() + pw.bytes()) as u64
        + 4;
    if total > u32::MAX as u64 {
        return Err(EncodeError::TooLarge);
    }
    let mut out = Vec::with_capacity(total as usize);
    out.extend_from_slice(&MAGIC);
    out.extend_from_slice(&VERSION.to_le_bytes());
    out.push(cw.bytes() as u8);
    out.push(pw.bytes() as u8);
    out.extend_from_slice(&(cameras.len() as u16).to_le_bytes());
    out.extend_from_slice(&k.to_le_bytes());
    out.extend_from_slice(&cols.to_le_bytes());
    out.extend_from_slice(&rows.to_le_bytes());
    out.extend_from_slice(&(spill.len() as u32).to_le_bytes());
    out.extend_from_slice(&(total as u32).to_le_bytes());
    out.extend_from_slice(&0u32.to_le_bytes());
    out.extend_from_slice(&[tables.bits(), 0, 0, 0]);
    out.extend_from_slice(&(blocks.len() as u32).to_le_bytes());
    for (cam, extra) in cameras.iter().zip(&extras) {
        out.extend_from_slice(&cam.width.to_le_bytes());
        out.extend_from_slice(&cam.height.to_le_bytes());
        out.push(cam.threshold);
        out.extend_from_slice(&[0u8; 3]);
        out.extend_from_slice(&(extra.len() as u32).to_le_bytes());
    }
    if tables.image {
        for cam in cameras {
            let cells = cam.cells.iter();
            put_all(
                &mut out,
                cw,
                cells.map(|&x| if x == NO_CELL { cell_sentinel } else { x }),
            );
        }
    }
    for &(start, end) in spans.iter().flatten() {
        out.extend_from_slice(&start.to_le_bytes());
        out.extend_from_slice(&end.to_le_bytes());
    }
    for &o in &offsets {
        out.extend_from_slice(&o.to_le_bytes());
    }
    out.extend_from_slice(&blocks);
    out.extend_from_slice(&coverage);
    put_all(&mut out, pw, slots.iter().copied());
    put_pairs(&mut out, (cw, pw), spill.iter().copied());
    let mut first = 0u32;
    for (cam, extra) in cameras.iter().zip(&extras) {
        put_pairs(
            &mut out,
            (pw, cw),
            extra.iter().map(|&(p, c)| (first + p, c)),
        );
        first += cam.cells.len() as u32;
    }
    let crc = CRC.checksum(&out);
    out.extend_from_slice(&crc.to_le_bytes());
    debug_assert_eq!(out.len() as u64, total);
    Ok(Encoded {
        bytes: out,
        k,
        mappings,
        extras: extra_count,
        in_slots,
        tables,
        compact: figures,
    })
}

/// Appends `values` little-endian in `w` bytes each (a `u32` cut to `u16` for two).
fn put_all(out: &mut Vec<u8>, w: IndexWidth, values: impl ExactSizeIterator<Item = u32>) {
    let start = out.len();
    out.resize(start + values.len() * w.bytes(), 0);
    let dst = &mut out[start..];
    // A constant chunk size per width: each entry is one store.
    match w {
        IndexWidth::U16 => {
            for (d, v) in dst.chunks_exact_mut(2).zip(values) {
                d.copy_from_slice(&(v as u16).to_le_bytes());
            }
        }
        IndexWidth::U32 => {
            for (d, v) in dst.chunks_exact_mut(4).zip(values) {
                d.copy_from_slice(&v.to_le_bytes());
            }
        }
    }
}

/// Appends `pairs` as [`put_all`] would each value, the first in `w.0` bytes, the second in
/// `w.1`.
fn put_pairs(
    out: &mut Vec<u8>,
    w: (IndexWidth, IndexWidth),
    pairs: impl ExactSizeIterator<Item = (u32, u32)>,
) {
    fn put<const A: usize, const B: usize>(
        out: &mut Vec<u8>,
        pairs: impl ExactSizeIterator<Item = (u32, u32)>,
    ) {
        let start = out.len();
        out.resize(start + pairs.len() * (A + B), 0);
        for (d, (a, b)) in out[start..].chunks_exact_mut(A + B).zip(pairs) {
            d[..A].copy_from_slice(&a.to_le_bytes()[..A]);
            d[A..].copy_from_slice(&b.to_le_bytes()[..B]);
        }
    }
    match (w.0.bytes(), w.1.bytes()) {
        (2, 2) => put::<2, 2>(out, pairs),
        (2, 4) => put::<2, 4>(out, pairs),
        (4, 2) => put::<4, 2>(out, pairs),
        _ => put::<4, 4>(out, pairs),
    }
}

/// Bytes of the compact `L_I`'s blocks that [`encode`] writes for `cameras` on a map of
/// `cols x rows` cells (the row offsets not included): what a size check needs before the
/// file is built.
pub fn compact_block_bytes(cameras: &[CameraTable], cols: u32, rows: u32) -> u64 {
    let cw = IndexWidth::for_max(cols as u64 * rows as u64).unwrap_or(IndexWidth::U32);
    let mut bytes = 0u64;
    for cam in cameras {
        let rows = cam.cells.chunks_exact(cam.width.max(1) as usize);
        for (row, (a, b)) in rows.zip(row_spans(cam)) {
            for block in row[a as usize..b as usize].chunks(BLOCK) {
                let raw = coded_block(block, cols).is_none();
                bytes += compact::block_len(raw, cw) as u64;
            }
        }
    }
    bytes
}

/// Per row of a camera, the span of the pixels that view a cell (`(0, 0)` for none).
fn row_spans(cam: &CameraTable) -> Vec<(u32, u32)> {
    cam.cells
        .chunks_exact(cam.width.max(1) as usize)
        .map(|row| {
            let first = row.iter().position(|&x| x != NO_CELL);
            let last = row.iter().rposition(|&x| x != NO_CELL);
            match (first, last) {
                (Some(a), Some(b)) => (a as u32, b as u32 + 1),
                _ => (0, 0),
            }
        })
        .collect()
}

/// The compact `L_I` of every camera row: the rows' byte offsets, the blocks, and figures.
fn compact_table(
    cameras: &[CameraTable],
    spans: &[Vec<(u32, u32)>],
    cols: u32,
    sentinel: u32,
    cw: IndexWidth,
) -> (Vec<u32>, Vec<u8>, CompactFigures) {
    let mut offsets = Vec::new();
    let mut blocks = Vec::new();
    let mut f = CompactFigures::default();
    // The steps a code can carry, and a few more, are counted in an array; the rest in an
    // ordered map, which takes the array's counts at the end, so that the entropy sums in one
    // order and comes out the same bits each run.
    let mut near = [[0u64; NEAR_SIDE]; NEAR_SIDE];
    let mut steps = std::collections::BTreeMap::<(i64, i64), u64>::new();
    for (cam, spans) in cameras.iter().zip(spans) {
        for (row, &(start, end)) in cam.cells.chunks_exact(cam.width as usize).zip(spans) {
            offsets.push(blocks.len() as u32);
            let span = &row[start as usize..end as usize];
            let mut prev: Option<(i64, i64)> = None;
            for &x in span.iter().filter(|&&x| x != NO_CELL) {
                f.mapped_pixels += 1;
                let here = col_row(x, cols);
                if let Some(p) = prev {
                    let step = (here.0 - p.0, here.1 - p.1);
                    let slot = near_slot(step).and_then(|(i, j)| near.get_mut(i)?.get_mut(j));
                    match slot {
                        Some(n) => *n += 1,
                        None => *steps.entry(step).or_default() += 1,
                    }
                }
                prev = Some(here);
            }
            for block in span.chunks(BLOCK) {
                f.blocks += 1;
                let codes = coded_block(block, cols);
                match codes {
                    Some((start, codes)) => {
                        blocks.extend_from_slice(&start.to_le_bytes());
                        blocks.extend_from_slice(&codes);
                    }
                    None => {
                        f.raw_blocks += 1;
                        blocks.extend_from_slice(&RAW.to_le_bytes());
                        for k in 0..BLOCK {
                            let x = block.get(k).copied().unwrap_or(NO_CELL);
                            let x = if x == NO_CELL { sentinel } else { x };
                            match cw {
                                IndexWidth::U16 => {
                                    blocks.extend_from_slice(&(x as u16).to_le_bytes())
                                }
                                IndexWidth::U32 => blocks.extend_from_slice(&x.to_le_bytes()),
                            }
                        }
                    }
                }
            }
        }
    }
    f.bytes = offsets.len() as u64 * 4 + blocks.len() as u64;
    for (i, row) in near.iter().enumerate() {
        for (j, &n) in row.iter().enumerate().filter(|(_, &n)| n > 0) {
            let d = |k: usize| k as i64 - NEAR_REACH;
            steps.insert((d(i), d(j)), n);
        }
    }
    let n: u64 = steps.values().sum();
    f.step_entropy_bits = steps
        .values()
        .map(|&c| {
            let p = c as f64 / n as f64;
            -p * p.log2()
        })
        .sum();
    (offsets, blocks, f)
}

/// The steps `(dcol, drow)` with both parts in `-NEAR_REACH..=NEAR_REACH` are counted in an
/// array by [`compact_table`].
const NEAR_REACH: i64 = 15;

/// The side of that array.
const NEAR_SIDE: usize = 2 * NEAR_REACH as usize + 1;

/// The array slot of `step`, or `None` beyond [`NEAR_REACH`].
fn near_slot((dcol, drow): (i64, i64)) -> Option<(usize, usize)> {
    let i = usize::try_from(dcol + NEAR_REACH).ok()?;
    let j = usize::try_from(drow + NEAR_REACH).ok()?;
    (i < NEAR_SIDE && j < NEAR_SIDE).then_some((i, j))
}

/// Cell `x`'s column and row on a map of `cols` columns (`cols > 0`: every caller has a map
/// of at least one cell; `(x, 0)` for none).
fn col_row(x: u32, cols: u32) -> (i64, i64) {
    match x.checked_div(cols) {
        Some(row) => (i64::from(x % cols), i64::from(row)),
        None => (i64::from(x), 0),
    }
}

/// A block's `start` and codes, or `None` when a step does not fit or a pixel views no cell.
fn coded_block(block: &[u32], cols: u32) -> Option<(u32, [u8; BLOCK])> {
    let first = *block.first()?;
    let mut codes = [PAD; BLOCK];
    let mut prev = col_row(first, cols);
    for (code, &x) in codes.iter_mut().zip(block) {
        if x == NO_CELL {
            return None;
        }
        let here = col_row(x, cols);
        *code = compact::code(here.0 - prev.0, here.1 - prev.1)?;
        prev = here;
    }
    Some((first, codes))
}

/// Every camera's extra mappings checked (pixel inside the image, cell inside the map, not
/// the pixel's own cell, no pair twice) and sorted by pixel then cell.
fn sorted_extras(
    cameras: &[CameraTable],
    cells: usize,
) -> Result<Vec<Vec<(u32, u32)>>, EncodeError> {
    let mut out = Vec::with_capacity(cameras.len());
    for (camera, cam) in cameras.iter().enumerate() {
        let bad = |index| EncodeError::BadExtra { camera, index };
        for (index, &(p, c)) in cam.extra.iter().enumerate() {
            let own = cam.cells.get(p as usize);
            if own.is_none() || c as usize >= cells || own == Some(&c) {
                return Err(bad(index));
            }
        }
        let mut sorted = cam.extra.clone();
        sort_by_first(&mut sorted, cam.cells.len());
        // Within one pixel, by cell (a LUT generator lists them by cell already).
        for run in sorted.chunk_by_mut(|a, b| a.0 == b.0) {
            run.sort_unstable();
        }
        if let Some(w) = sorted.windows(2).find(|w| w[0] == w[1]) {
            // The second of the two in the caller's order.
            let index = cam
                .extra
                .iter()
                .enumerate()
                .filter(|(_, e)| **e == w[0])
                .nth(1)
                .map_or(0, |(i, _)| i);
            return Err(bad(index));
        }
        out.push(sorted);
    }
    Ok(out)
}

/// Sorts `pairs` by their first value, stably (pairs of one first value keep their order), in
/// time linear in `pairs.len() + bound`: a counting sort. Every first value is below `bound`.
fn sort_by_first(pairs: &mut Vec<(u32, u32)>, bound: usize) {
    if pairs.is_sorted_by_key(|p| p.0) {
        return;
    }
    let mut start = vec![0u32; bound + 1];
    for &(a, _) in pairs.iter() {
        if let Some(n) = start.get_mut(a as usize + 1) {
            *n += 1;
        }
    }
    for i in 1..start.len() {
        start[i] += start[i - 1];
    }
    let mut out = vec![(0, 0); pairs.len()];
    for &p in pairs.iter() {
        if let Some(at) = start.get_mut(p.0 as usize) {
            out[*at as usize] = p;
            *at += 1;
        }
    }
    *pairs = out;
}
