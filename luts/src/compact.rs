//! The compact `L_I` of format version 3: about one byte per pixel instead of two or four.
//!
//! Along an image row neighbouring pixels view the same or a neighbouring cell: on the demo
//! site, the paper's 640 x 480 map and the PETS 2009 cameras every step from one mapped pixel
//! to the next is within 8 cells in columns and 7 in rows, and the entropy of that step is 1.7
//! to 3.4 bits. So each row's span (see [`crate::Lut::row_span`]) is cut into blocks of
//! [`BLOCK`] pixels, and a block holds
//!
//! - a coded block: a 4-byte cell `start`, then one code byte per pixel, the step from the
//!   cell before (`start` for the first pixel) in two signed nibbles: the low one the column
//!   step `-8..=7`, the high one the row step `-7..=7` ([`step`]); every pixel of the block
//!   inside the span views a cell, and a pixel past the span's end holds [`PAD`];
//! - or, where a step does not fit or a pixel inside the span views no cell, a raw block: the
//!   marker [`RAW`] in place of `start`, then one cell index per pixel (the LUT's cell index
//!   width), the sentinel for pixels that view no cell and for those past the span's end.
//!
//! A row with an empty span has no block. Blocks of one camera row follow each other; a table
//! of byte offsets, one per camera row, says where each row's blocks begin, so rows can be
//! read in any order (the pixel-level decomposition, a line-buffered capture).
//!
//! Decoding a coded block is a running sum, `cell = cell + step[code]` in wrapping `u32`
//! arithmetic, which [`crate::Lut::parse`] has replayed for every pixel: each decoded cell is
//! below the sentinel, and where the file also holds the plain `L_I` the two agree pixel by
//! pixel. A kernel may therefore use the decoded index without a bounds check.
//!
//! May use the crate's table views only.

use crate::{IndexTable, IndexWidth};

/// Pixels per block.
pub const BLOCK: usize = 32;
/// The code of a pixel past the span's end in a coded block (row step -8, never a real step).
pub const PAD: u8 = 0x80;
/// The `start` of a raw block.
pub const RAW: u32 = u32::MAX;
/// Bytes of a block's `start` (or of the raw marker).
pub const START_LEN: usize = 4;

/// The cell index step of a code on a map of `cols` columns, as a wrapping `u32`: column step
/// (low nibble, signed) plus row step (high nibble, signed) times `cols`. [`PAD`] steps by 0.
#[inline(always)]
pub const fn step(code: u8, cols: u32) -> u32 {
    if code == PAD {
        return 0;
    }
    let dcol = ((code << 4) as i8 >> 4) as i32;
    let drow = (code as i8 >> 4) as i32;
    (dcol as u32).wrapping_add((drow as u32).wrapping_mul(cols))
}

/// The code of a step of `dcol` columns and `drow` rows, or `None` when it does not fit.
pub const fn code(dcol: i64, drow: i64) -> Option<u8> {
    if dcol < -8 || dcol > 7 || drow < -7 || drow > 7 {
        return None;
    }
    Some(((drow as i8 as u8) << 4) | (dcol as i8 as u8 & 0x0f))
}

/// Every code's step on a map of `cols` columns: what a kernel looks up per pixel.
pub fn steps(cols: u32) -> [u32; 256] {
    let mut t = [0u32; 256];
    let mut c = 0;
    while c < 256 {
        t[c] = step(c as u8, cols);
        c += 1;
    }
    t
}

/// Bytes of one block of a table whose cell indices are `width` wide: coded or raw.
pub(crate) fn block_len(raw: bool, width: IndexWidth) -> usize {
    START_LEN + if raw { BLOCK * width.bytes() } else { BLOCK }
}

/// Blocks of a span of `len` pixels.
pub const fn blocks_of(len: usize) -> usize {
    len.div_ceil(BLOCK)
}

/// One block of a row, as [`CompactRow::blocks`] yields it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Block<'a> {
    /// A coded block: the running cell starts at `start`; one code per pixel (exactly
    /// [`BLOCK`]).
    Coded {
        /// The cell before the first pixel's step.
        start: u32,
        /// One code per pixel.
        codes: &'a [u8],
    },
    /// A raw block: one cell index per pixel (exactly [`BLOCK`]).
    Raw(IndexTable<'a>),
}

/// The compact `L_I` of one row: its span and its blocks. Built by [`crate::Lut::compact_row`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CompactRow<'a> {
    /// First pixel of the span.
    pub start: u32,
    /// One past the last pixel of the span.
    pub end: u32,
    pub(crate) bytes: &'a [u8],
    pub(crate) width: IndexWidth,
    pub(crate) cols: u32,
}

impl<'a> CompactRow<'a> {
    /// The row's blocks in pixel order; block `i` covers pixels `start + i * BLOCK ..`, the
    /// last one past `end` padded.
    pub fn blocks(&self) -> impl Iterator<Item = Block<'a>> + 'a {
        let mut rest = self.bytes;
        let width = self.width;
        let n = blocks_of((self.end - self.start) as usize);
        core::iter::from_fn(move || {
            let (head, tail) = rest.split_at_checked(START_LEN)?;
            let start = u32::from_le_bytes(head.try_into().ok()?);
            let raw = start == RAW;
            let (body, tail) = tail.split_at_checked(block_len(raw, width) - START_LEN)?;
            rest = tail;
            Some(if raw {
                Block::Raw(IndexTable::new(body, width))
            } else {
                Block::Coded { start, codes: body }
            })
        })
        .take(n)
    }

    /// The row's blocks as they are in the file.
    pub fn as_bytes(&self) -> &'a [u8] {
        self.bytes.get(..self.byte_len()).unwrap_or(&[])
    }

    /// Bytes of the row's blocks in the file.
    pub fn byte_len(&self) -> usize {
        self.blocks()
            .map(|b| match b {
                Block::Coded { codes, .. } => START_LEN + codes.len(),
                Block::Raw(t) => START_LEN + t.as_bytes().len(),
            })
            .sum()
    }

    /// The decoded cells of the span's pixels `start..end`, in order (the sentinel where a
    /// raw block says so): the plain reading of the blocks.
    pub fn cells(&self) -> RowCells<'a> {
        RowCells {
            bytes: self.bytes,
            width: self.width,
            cols: self.cols,
            left: (self.end - self.start) as usize,
            lane: BLOCK,
            block: &[],
            raw: false,
            cell: 0,
        }
    }
}

/// The decoded cells of one row's span: [`CompactRow::cells`].
#[derive(Debug, Clone)]
pub struct RowCells<'a> {
    bytes: &'a [u8],
    width: IndexWidth,
    cols: u32,
    left: usize,
    lane: usize,
    block: &'a [u8],
    raw: bool,
    cell: u32,
}

impl Iterator for RowCells<'_> {
    type Item = u32;

    fn next(&mut self) -> Option<u32> {
        if self.left == 0 {
            return None;
        }
        if self.lane == BLOCK {
            let (head, tail) = self.bytes.split_at_checked(START_LEN)?;
            let start = u32::from_le_bytes(head.try_into().ok()?);
            self.raw = start == RAW;
            let (body, tail) =
                tail.split_at_checked(block_len(self.raw, self.width) - START_LEN)?;
            self.bytes = tail;
            self.block = body;
            self.cell = start;
            self.lane = 0;
        }
        let k = self.lane;
        self.lane += 1;
        self.left -= 1;
        Some(if self.raw {
            IndexTable::new(self.block, self.width).get(k)?
        } else {
            let code = self.block.get(k).copied().unwrap_or(PAD);
            self.cell = self.cell.wrapping_add(step(code, self.cols));
            self.cell
        })
    }
}

/// Checks the compact `L_I` of every camera row (see the module documentation), replaying
/// every block: run by [`crate::Lut::parse`] after the spans were checked. Allocates nothing.
pub(crate) fn check(lut: &crate::Lut<'_>) -> Result<(), crate::LutError> {
    let sentinel = lut.cell_sentinel();
    let width = lut.cell_index_width();
    let total = lut.compact_block_bytes();
    let mut at = 0usize;
    for c in 0..lut.camera_count() {
        let Some(cam) = lut.camera(c) else {
            return Err(crate::LutError::BadDimensions);
        };
        let plain = lut.image_table(c);
        for y in 0..cam.height {
            let bad = crate::LutError::BadCompact {
                camera: c as u16,
                row: y,
            };
            let row = lut.compact_row(c, y).ok_or(bad)?;
            if lut.compact_offset(c, y) != Some(at) {
                return Err(bad);
            }
            let len = (row.end - row.start) as usize;
            let mut x = 0usize;
            let mut blocks = 0usize;
            for block in row.blocks() {
                blocks += 1;
                let mut cell = match block {
                    Block::Coded { start, .. } => start,
                    Block::Raw(_) => 0,
                };
                for k in 0..BLOCK {
                    let inside = x + k < len;
                    let decoded = match block {
                        Block::Coded { start, codes } => {
                            let code = codes.get(k).copied().unwrap_or(PAD);
                            if inside == (code == PAD) {
                                return Err(bad);
                            }
                            let _ = start;
                            cell = cell.wrapping_add(step(code, lut.cols()));
                            if inside && cell >= sentinel {
                                return Err(bad);
                            }
                            cell
                        }
                        Block::Raw(t) => {
                            let e = t.get(k).ok_or(bad)?;
                            if e > sentinel || (!inside && e != sentinel) {
                                return Err(bad);
                            }
                            e
                        }
                    };
                    let pixel = y as usize * cam.width as usize + row.start as usize + x + k;
                    if inside && plain.is_some_and(|t| t.get(pixel) != Some(decoded)) {
                        return Err(bad);
                    }
                }
                let raw = matches!(block, Block::Raw(_));
                at += block_len(raw, width);
                x += BLOCK;
            }
            if blocks != blocks_of(len) {
                return Err(bad);
            }
        }
    }
    if at != total {
        return Err(crate::LutError::BadCompact {
            camera: lut.camera_count().saturating_sub(1) as u16,
            row: u32::MAX,
        });
    }
    Ok(())
}
