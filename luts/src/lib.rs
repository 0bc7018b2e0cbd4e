//! The freespace LUT format: what the host computes offline and the device reads from flash.
//!
//! One versioned little-endian binary holds the paper's two look-up tables (section 4 of A.
//! Hoover and B. D. Olsen, "A real-time occupancy map from multiple video streams": the
//! image-based table `L_I` and the map-based table `L_M`), `L_I` once more in a compact
//! encoding of about a byte per pixel ([`compact`]), the per-cell camera coverage, the camera
//! descriptions and the extra mappings, closed by a CRC-32 over everything before it. A file
//! may leave out the tables its reader does not use: the host's LUT holds all three, a
//! device's only the compact `L_I` (see "Tables" below).
//! [`Lut::parse`] checks the bytes once (length, magic, version, CRC, every index against its
//! table, and that the tables agree: see "Agreement" below) and returns a zero-copy view over
//! `&[u8]` of any alignment; after a successful check no accessor of the view panics.
//!
//! # Layout (version 3)
//!
//! | offset | size | field |
//! |---|---|---|
//! | 0 | 4 | magic `b"FSLT"` |
//! | 4 | 2 | format version, `3` (versions `1` and `2` are read too, see below) |
//! | 6 | 1 | cell index width in bytes (2 or 4): entries of `L_I` and cells of the spill and extra lists |
//! | 7 | 1 | pixel index width in bytes (2 or 4): entries of `L_M` and pixels of the spill and extra lists |
//! | 8 | 2 | camera count `C` (1..=255) |
//! | 10 | 2 | `K`, pixel slots per cell in `L_M` |
//! | 12 | 4 | map columns |
//! | 16 | 4 | map rows |
//! | 20 | 4 | spill count `S`: mappings that did not fit in `K` slots |
//! | 24 | 4 | total length of the file in bytes, CRC included |
//! | 28 | 4 | plane height `z` above the floor, i32 mm: `0` for the floor LUT |
//! | 32 | 1 | tables present: bit 0 `L_I`, bit 1 `L_M` and the spill list, bit 2 the compact `L_I`; other bits zero |
//! | 33 | 3 | reserved, zero |
//! | 36 | 4 | `B`, bytes of the compact `L_I`'s blocks |
//! | 40 | 16 C | cameras: width u32, height u32, threshold u8, 3 reserved zero bytes, extra count u32 (see below) |
//! | | P w_c | `L_I` (bit 0): per camera, row-major, one cell index per pixel; `P` = all pixels |
//! | | 8 R | spans: per camera row (`R` = all rows), start u32 and end u32 of the pixels whose entry is not the sentinel; outside `start..end` every entry is the sentinel |
//! | | 4 R | compact `L_I` (bit 2): per camera row, the byte offset of its first block in the blocks |
//! | | B | compact `L_I` (bit 2): the blocks of every row in order ([`compact`]) |
//! | | N | coverage: per cell, the number of cameras with a pixel on it (`N` = cells) |
//! | | N K w_p | `L_M` (bit 1): per cell, `K` global pixel ids, used slots first |
//! | | S (w_c + w_p) | spill (bit 1): `(cell, pixel)` pairs sorted by cell, then pixel |
//! | | E (w_p + w_c) | extras: `(pixel, cell)` pairs, camera by camera, sorted by pixel, then cell; `E` = the sum of the cameras' extra counts |
//! | | 4 | CRC-32 (ISO-HDLC) of every byte before it |
//!
//! A cell index equal to the cell count is the sentinel: the pixel views no map cell or lies
//! outside the floor mask (paper, section 4.1, sentinel addressing). A pixel id is global:
//! camera `c`'s pixel `(x, y)` is `first_pixel(c) + y * width + x`; a pixel id equal to the
//! total pixel count is the sentinel of an unused `L_M` slot.
//!
//! # Extra mappings
//!
//! `L_I` gives each pixel the one cell under its centre. Far from a camera a pixel's footprint
//! spans several cells, and a cell that no pixel centre falls in would get no pixel although
//! the camera sees it. Such a cell gets an *extra* mapping of the camera: the pixel its centre
//! projects to. The pair `(pixel, cell)` is in the extra list (never the pixel's `L_I` cell),
//! and it is a mapping like any other: in the cell's `L_M` slots or spill list, in its
//! coverage. The image-based kernels apply a camera's extras after (or while) walking its
//! `L_I`: a pixel of an extra that shows no difference frees the extra's cell, so every variant
//! computes the same map (the paper's rule: a cell is free when a pixel that views it sees the
//! floor).
//!
//! # Tables
//!
//! At least one `L_I` (plain or compact) is present. Without `L_M` (bit 1 clear) `K` and the
//! spill count are zero: such a LUT serves the image-based kernels only, which is all a device
//! runs ([`Tables::DEVICE`], about a quarter of the bytes). When both `L_I` are present they
//! agree pixel by pixel.
//!
//! # Versions
//!
//! Version 3 added the table bits and the compact `L_I`, and its header is 40 bytes. Version 2
//! added the extra mappings: the camera record's bytes 12..16 hold its extra count and the
//! extra list follows the spill list. Files of versions 1 and 2 have a 32-byte header, hold
//! `L_I` and `L_M` and no compact `L_I`, and read unchanged (a version-1 file has zero
//! reserved bytes where the extra count is and no extra list: a LUT without extras). This crate
//! writes version 3; `freespace lutgen` regenerates a LUT of an older version.
//!
//! # Agreement
//!
//! Besides every index being inside its table, [`Lut::parse`] proves that the tables describe
//! one set of mappings, so the kernels (image-based over `L_I` and the extras, map-based over
//! `L_M` and the spill list) may assume it and compute the same map:
//!
//! - the compact `L_I` decodes, pixel by pixel, to cells below the sentinel (or the sentinel
//!   in a raw block), equal to the plain `L_I` when both are present;
//! - per cell, the pixels of its used `L_M` slots, then those of its spill entries, are
//!   strictly ascending;
//! - each `(cell, pixel)` of `L_M` or the spill list is an `L_I` entry (`L_I[pixel] == cell`)
//!   or an extra mapping, and their counts are equal, so the two are the same set;
//! - the extra list of each camera is strictly sorted, names pixels of that camera only and
//!   cells of the map only, never the pixel's `L_I` cell;
//! - the coverage of a cell is the number of distinct cameras among its pixels (checked where
//!   `L_M` is present: without it the check would need a buffer per cell).
//!
//! The check reads each table once (binary searches in the extra list aside) and allocates
//! nothing.
//!
//! # Planes
//!
//! A LUT record maps pixels to the cells of the horizontal plane at height `z` (header offset
//! 28): `z = 0` is the floor, the paper's LUT; a record with `z > 0` is a plane of the 2.5-D
//! extension (a pixel whose ray reaches the floor unobstructed frees every plane cell it
//! crosses, so the freespace rule applies per plane). One LUT file holds one record or
//! several back to back: the floor first, then planes of increasing `z`, all with the same
//! cameras and grid. [`LutStack::parse`] checks every record and their agreement;
//! [`Lut::parse`] reads a file of one record.
//!
//! # Example
//!
//! A small LUT, written out field by field as the layout above gives them: one camera of 2 x 1
//! pixels over a map of 3 x 1 cells, pixel `x` viewing cell `x` and pixel 1 also viewing cell
//! 2 by an extra mapping. (The host builds LUTs with `encode`, feature `std`.)
//!
//! ```
//! use freespace_luts::{IndexWidth, Lut, LutError, CRC, MAGIC, VERSION};
//!
//! let mut b = Vec::new();
//! b.extend(MAGIC);
//! b.extend(VERSION.to_le_bytes());
//! b.extend([2, 2]); // cell and pixel indices of 2 bytes
//! b.extend(1u16.to_le_bytes()); // one camera
//! b.extend(1u16.to_le_bytes()); // K = 1 pixel slot per cell
//! for field in [3u32, 1, 0, 85, 0] {
//!     b.extend(field.to_le_bytes()); // columns, rows, no spill, 85 bytes in all, floor
//! }
//! b.extend([0b011, 0, 0, 0]); // tables: L_I and L_M, no compact L_I; reserved
//! b.extend(0u32.to_le_bytes()); // no compact blocks
//! b.extend(2u32.to_le_bytes()); // camera: width,
//! b.extend(1u32.to_le_bytes()); // height,
//! b.extend([25, 0, 0, 0]); // threshold, reserved,
//! b.extend(1u32.to_le_bytes()); // one extra mapping
//! b.extend([0u16, 1].map(u16::to_le_bytes).concat()); // L_I: pixel 0 -> cell 0, 1 -> 1
//! b.extend([0u32, 2].map(u32::to_le_bytes).concat()); // span of row 0: pixels 0..2
//! b.extend([1, 1, 1]); // coverage: one camera on each cell
//! b.extend([0u16, 1, 1].map(u16::to_le_bytes).concat()); // L_M: cells 0, 1, 2 <- 0, 1, 1
//! b.extend([1u16, 2].map(u16::to_le_bytes).concat()); // extra: pixel 1 -> cell 2
//! b.extend(CRC.checksum(&b).to_le_bytes());
//!
//! let lut = Lut::parse(&b)?;
//! assert_eq!((lut.cols(), lut.rows(), lut.cell_sentinel()), (3, 1, 3));
//! assert_eq!(lut.cell_index_width(), IndexWidth::U16);
//! let camera = lut.camera(0).unwrap();
//! assert_eq!((camera.width, camera.height, camera.threshold), (2, 1, 25));
//! let l_i: Vec<u32> = lut.image_table(0).unwrap().iter().collect();
//! assert_eq!(l_i, [0, 1]);
//! assert_eq!(lut.row_span(0, 0), Some((0, 2)));
//! assert_eq!(lut.map_slots(2).unwrap().get(0), Some(1));
//! let extras: Vec<(u32, u32)> = lut.extras(0).unwrap().iter().collect();
//! assert_eq!(extras, [(1, 2)]);
//! assert_eq!(lut.locate_pixel(1), Some((0, 1)));
//!
//! // Every damage is found before any table is read.
//! let reseal = |b: &mut Vec<u8>| {
//!     let crc = CRC.checksum(&b[..81]);
//!     b[81..].copy_from_slice(&crc.to_le_bytes());
//! };
//! assert!(matches!(Lut::parse(&b[..84]), Err(LutError::Truncated { .. })));
//! let mut flipped = b.clone();
//! flipped[48] ^= 1;
//! assert!(matches!(Lut::parse(&flipped), Err(LutError::CrcMismatch { .. })));
//! let mut far = b.clone();
//! far[56] = 4; // L_I entry past the sentinel cell, CRC made valid again
//! reseal(&mut far);
//! assert_eq!(Lut::parse(&far).unwrap_err(), LutError::CellIndexOutOfRange);
//! // Tables that disagree: L_M gives cell 0 pixel 1, which views cell 1.
//! let mut stray = b.clone();
//! stray[71] = 1;
//! reseal(&mut stray);
//! assert_eq!(
//!     Lut::parse(&stray).unwrap_err(),
//!     LutError::StrayMapping { cell: 0, pixel: 1 }
//! );
//! # Ok::<(), LutError>(())
//! ```
#![cfg_attr(not(any(test, feature = "std")), no_std)]
#![deny(unsafe_code)]
#![warn(missing_docs)]

#[cfg(any(test, feature = "std"))]
mod write;
#[cfg(any(test, feature = "std"))]
pub use write::{
    choose_k, compact_block_bytes, encode, encode_tables, CameraTable, CompactFigures, EncodeError,
    Encoded, NO_CELL,
};

mod agree;
pub mod compact;
mod error;
mod stack;
mod table;

pub use agree::Extras;
pub use compact::{Block, CompactRow, RowCells};
pub use error::LutError;
pub use stack::LutStack;
pub use table::{Entries, IndexTable, IndexWidth};

/// The magic bytes that open every LUT file.
pub const MAGIC: [u8; 4] = *b"FSLT";
/// The format version this crate writes, and the newest it reads.
pub const VERSION: u16 = 3;
/// The oldest format version this crate reads (see "Versions" in the crate documentation).
pub const MIN_VERSION: u16 = 1;
/// Length of the fixed header (version 3).
pub const HEADER_LEN: usize = 40;
/// Length of the fixed header of versions 1 and 2.
pub const HEADER_LEN_V2: usize = 32;
/// Length of one camera record.
pub const CAMERA_LEN: usize = 16;
/// Length of the CRC trailer.
pub const CRC_LEN: usize = 4;
/// Length of one row span record.
pub const SPAN_LEN: usize = 8;
/// Most plane records a LUT file holds after the floor.
pub const MAX_PLANES: usize = 8;

/// The project's one CRC: CRC-32/ISO-HDLC (the zlib / PNG CRC), over a LUT file, a map frame
/// (`freespace_core::wire`) and a saved static layer (`freespace_core::layers::statics`).
/// With the `std` feature (a host, which checks LUTs of tens of megabytes) it runs on
/// `crc32fast` (carry-less multiplication where the CPU has it); without it (a device) on the
/// `crc` crate's 1 KiB table in flash. Both compute the same CRC (tested).
pub const CRC: Crc32 = Crc32 { _private: () };

/// The type of [`CRC`]: a whole-buffer [`Crc32::checksum`] and an incremental
/// [`Crc32::digest`].
#[derive(Debug, Clone, Copy)]
pub struct Crc32 {
    _private: (),
}

#[cfg(not(feature = "std"))]
static TABLE: crc::Crc<u32> = crc::Crc::<u32>::new(&crc::CRC_32_ISO_HDLC);

impl Crc32 {
    /// The CRC of `bytes`.
    pub fn checksum(&self, bytes: &[u8]) -> u32 {
        let mut d = self.digest();
        d.update(bytes);
        d.finalize()
    }

    /// A CRC computed over bytes given piece by piece.
    pub fn digest(&self) -> CrcDigest {
        CrcDigest {
            #[cfg(feature = "std")]
            inner: crc32fast::Hasher::new(),
            #[cfg(not(feature = "std"))]
            inner: TABLE.digest(),
        }
    }
}

/// A CRC in progress: [`Crc32::digest`].
#[derive(Clone)]
pub struct CrcDigest {
    #[cfg(feature = "std")]
    inner: crc32fast::Hasher,
    #[cfg(not(feature = "std"))]
    inner: crc::Digest<'static, u32>,
}

impl CrcDigest {
    /// Adds `bytes`.
    pub fn update(&mut self, bytes: &[u8]) {
        self.inner.update(bytes);
    }

    /// The CRC of every byte added.
    pub fn finalize(self) -> u32 {
        self.inner.finalize()
    }
}

impl core::fmt::Debug for CrcDigest {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str("CrcDigest")
    }
}

pub(crate) mod field {
    use core::ops::Range;
    pub const MAGIC: Range<usize> = 0..4;
    pub const VERSION: Range<usize> = 4..6;
    pub const CELL_WIDTH: usize = 6;
    pub const PIXEL_WIDTH: usize = 7;
    pub const CAMERAS: Range<usize> = 8..10;
    pub const K: Range<usize> = 10..12;
    pub const COLS: Range<usize> = 12..16;
    pub const ROWS: Range<usize> = 16..20;
    pub const SPILL: Range<usize> = 20..24;
    pub const TOTAL: Range<usize> = 24..28;
    pub const PLANE_Z: Range<usize> = 28..32;
    pub const TABLES: usize = 32;
    pub const TABLES_RESERVED: Range<usize> = 33..36;
    pub const COMPACT_LEN: Range<usize> = 36..40;
    pub const CAM_WIDTH: Range<usize> = 0..4;
    pub const CAM_HEIGHT: Range<usize> = 4..8;
    pub const CAM_THRESHOLD: usize = 8;
    /// Reserved bytes of a camera record in every version.
    pub const CAM_RESERVED: Range<usize> = 9..12;
    /// The extra count of a camera record (version 2; reserved zero in version 1).
    pub const CAM_EXTRAS: Range<usize> = 12..16;
}

/// Length of one extra mapping record: a pixel id and a cell index.
fn extra_len(cw: IndexWidth, pw: IndexWidth) -> usize {
    cw.bytes() + pw.bytes()
}

/// Which tables a LUT file holds (header offset 32, see "Tables" in the crate documentation).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct Tables {
    /// The plain `L_I`, one cell index per pixel.
    pub image: bool,
    /// `L_M` and its spill list, for the map-based kernel.
    pub map: bool,
    /// The compact `L_I` ([`compact`]).
    pub compact: bool,
}

impl Tables {
    /// What the host reads: every table.
    pub const HOST: Tables = Tables {
        image: true,
        map: true,
        compact: true,
    };
    /// What a device reads: the compact `L_I` only.
    pub const DEVICE: Tables = Tables {
        image: false,
        map: false,
        compact: true,
    };
    /// The tables of a version 1 or 2 file.
    const V2: Tables = Tables {
        image: true,
        map: true,
        compact: false,
    };

    /// The header byte.
    pub const fn bits(self) -> u8 {
        self.image as u8 | (self.map as u8) << 1 | (self.compact as u8) << 2
    }

    /// The tables of a header byte, or `None` for unknown bits or no `L_I` at all.
    pub const fn from_bits(b: u8) -> Option<Tables> {
        let t = Tables {
            image: b & 1 != 0,
            map: b & 2 != 0,
            compact: b & 4 != 0,
        };
        if b & !7 != 0 || !(t.image || t.compact) {
            None
        } else {
            Some(t)
        }
    }
}

/// The cells of every pixel of one camera: [`Lut::image_cells`].
#[derive(Debug, Clone)]
pub struct ImageCells<'a> {
    lut: Lut<'a>,
    camera: usize,
    plain: Option<Entries<'a>>,
    next: usize,
    width: u32,
    pixels: usize,
    row: Option<(CompactRow<'a>, compact::RowCells<'a>)>,
}

impl Iterator for ImageCells<'_> {
    type Item = u32;

    #[inline]
    fn next(&mut self) -> Option<u32> {
        let i = self.next;
        if i >= self.pixels {
            return None;
        }
        self.next += 1;
        if let Some(t) = &mut self.plain {
            return t.next();
        }
        let w = self.width as usize;
        let x = (i % w) as u32;
        if x == 0 {
            let row = self.lut.compact_row(self.camera, (i / w) as u32);
            self.row = row.map(|r| (r, r.cells()));
        }
        match &mut self.row {
            Some((r, cells)) if x >= r.start && x < r.end => cells.next(),
            _ => Some(self.lut.cell_sentinel()),
        }
    }

    fn size_hint(&self) -> (usize, Option<usize>) {
        let n = self.pixels - self.next;
        (n, Some(n))
    }
}

/// One camera as the LUT records it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct CameraInfo {
    /// Image width in pixels.
    pub width: u32,
    /// Image height in pixels.
    pub height: u32,
    /// Difference threshold `tau` of the site file (paper, eq. 4).
    pub threshold: u8,
    /// Global id of the camera's first pixel.
    pub first_pixel: u32,
}

impl CameraInfo {
    /// Number of pixels, `width * height`.
    pub fn pixel_count(&self) -> usize {
        self.width as usize * self.height as usize
    }
}

/// A checked, zero-copy view of a LUT file.
///
/// Built only by [`Lut::parse`], which has proved every size, offset and index; no method
/// panics afterwards.
#[derive(Debug, Clone, Copy)]
pub struct Lut<'a> {
    bytes: &'a [u8],
    cell_width: IndexWidth,
    pixel_width: IndexWidth,
    cameras: u16,
    k: u16,
    cols: u32,
    rows: u32,
    spill: u32,
    extras: u32,
    version: u16,
    tables: Tables,
    total_pixels: u32,
    header_len: usize,
    image_start: usize,
    span_start: usize,
    offsets_start: usize,
    blocks_start: usize,
    coverage_start: usize,
    map_start: usize,
    spill_start: usize,
    extra_start: usize,
    end: usize,
}

fn u16_at(b: &[u8], r: core::ops::Range<usize>) -> u16 {
    match b.get(r) {
        Some(&[x, y]) => u16::from_le_bytes([x, y]),
        _ => 0,
    }
}

pub(crate) fn u32_at(b: &[u8], r: core::ops::Range<usize>) -> u32 {
    match b.get(r) {
        Some(&[a, b, c, d]) => u32::from_le_bytes([a, b, c, d]),
        _ => 0,
    }
}

/// Byte sizes of the sections, computed once with overflow checks.
struct Sizes {
    total_pixels: u64,
    image: u64,
    spans: u64,
    offsets: u64,
    blocks: u64,
    coverage: u64,
    map: u64,
    spill: u64,
    extras: u64,
    extra_bytes: u64,
    total: u64,
}

#[allow(clippy::too_many_arguments)]
fn sizes(
    header_len: usize,
    cameras: &[u8],
    cells: u64,
    k: u64,
    spill: u64,
    cw: IndexWidth,
    pw: IndexWidth,
    tables: Tables,
    blocks: u64,
) -> Option<Sizes> {
    let mut total_pixels: u64 = 0;
    let mut total_rows: u64 = 0;
    let mut extras: u64 = 0;
    for rec in cameras.chunks_exact(CAMERA_LEN) {
        let w = u32_at(rec, field::CAM_WIDTH) as u64;
        let h = u32_at(rec, field::CAM_HEIGHT) as u64;
        if w == 0 || h == 0 {
            return None;
        }
        total_pixels = total_pixels.checked_add(w.checked_mul(h)?)?;
        total_rows = total_rows.checked_add(h)?;
        extras = extras.checked_add(u32_at(rec, field::CAM_EXTRAS) as u64)?;
    }
    let spans = total_rows.checked_mul(SPAN_LEN as u64)?;
    let image = if tables.image {
        total_pixels.checked_mul(cw.bytes() as u64)?
    } else {
        0
    };
    let (offsets, blocks) = if tables.compact {
        (total_rows.checked_mul(4)?, blocks)
    } else {
        (0, 0)
    };
    let coverage = cells;
    let map = cells.checked_mul(k)?.checked_mul(pw.bytes() as u64)?;
    let spill_bytes = spill.checked_mul((cw.bytes() + pw.bytes()) as u64)?;
    let extra_bytes = extras.checked_mul(extra_len(cw, pw) as u64)?;
    let total = (header_len as u64)
        .checked_add(cameras.len() as u64)?
        .checked_add(image)?
        .checked_add(spans)?
        .checked_add(offsets)?
        .checked_add(blocks)?
        .checked_add(coverage)?
        .checked_add(map)?
        .checked_add(spill_bytes)?
        .checked_add(extra_bytes)?
        .checked_add(CRC_LEN as u64)?;
    // Every offset must be addressable on the device that reads the file.
    if total > u32::MAX as u64 || total > usize::MAX as u64 {
        return None;
    }
    Some(Sizes {
        total_pixels,
        image,
        spans,
        offsets,
        blocks,
        coverage,
        map,
        spill: spill_bytes,
        extras,
        extra_bytes,
        total,
    })
}

impl<'a> Lut<'a> {
    /// Checks `bytes` and returns the view. Order of checks: header length, magic, version,
    /// announced length, CRC, dimensions, then every table entry, then the agreement of the
    /// tables (see "Agreement" in the crate documentation). Allocates nothing.
    pub fn parse(bytes: &'a [u8]) -> Result<Lut<'a>, LutError> {
        let got = bytes.len() as u64;
        if bytes.len() < HEADER_LEN + CRC_LEN {
            return Err(LutError::Truncated {
                needed: (HEADER_LEN + CRC_LEN) as u64,
                got,
            });
        }
        if bytes.get(field::MAGIC) != Some(&MAGIC[..]) {
            return Err(LutError::BadMagic);
        }
        let version = u16_at(bytes, field::VERSION);
        if !(MIN_VERSION..=VERSION).contains(&version) {
            return Err(LutError::UnsupportedVersion(version));
        }
        let announced = u32_at(bytes, field::TOTAL) as u64;
        if got < announced {
            return Err(LutError::Truncated {
                needed: announced,
                got,
            });
        }
        if got > announced {
            return Err(LutError::TrailingBytes {
                expected: announced,
                got,
            });
        }
        let body_len = bytes.len() - CRC_LEN;
        let stored = u32_at(bytes, body_len..bytes.len());
        let computed = CRC.checksum(bytes.get(..body_len).unwrap_or(&[]));
        if stored != computed {
            return Err(LutError::CrcMismatch { stored, computed });
        }
        let cw_byte = bytes.get(field::CELL_WIDTH).copied().unwrap_or(0);
        let pw_byte = bytes.get(field::PIXEL_WIDTH).copied().unwrap_or(0);
        let cell_width = IndexWidth::from_byte(cw_byte).ok_or(LutError::BadIndexWidth(cw_byte))?;
        let pixel_width = IndexWidth::from_byte(pw_byte).ok_or(LutError::BadIndexWidth(pw_byte))?;
        let cameras = u16_at(bytes, field::CAMERAS);
        let k = u16_at(bytes, field::K);
        let cols = u32_at(bytes, field::COLS);
        let rows = u32_at(bytes, field::ROWS);
        let spill = u32_at(bytes, field::SPILL);
        let cells = cols as u64 * rows as u64;
        if cameras == 0 || cameras > 255 || cells == 0 || cells >= u32::MAX as u64 {
            return Err(LutError::BadDimensions);
        }
        let (header_len, tables, blocks) = if version >= 3 {
            let bits = bytes.get(field::TABLES).copied().unwrap_or(0);
            let tables = Tables::from_bits(bits).ok_or(LutError::BadTables(bits))?;
            if bytes
                .get(field::TABLES_RESERVED)
                .is_none_or(|r| r.iter().any(|&b| b != 0))
            {
                return Err(LutError::ReservedNotZero);
            }
            (HEADER_LEN, tables, u32_at(bytes, field::COMPACT_LEN) as u64)
        } else {
            (HEADER_LEN_V2, Tables::V2, 0)
        };
        if !tables.map && (k != 0 || spill != 0) {
            return Err(LutError::BadTables(tables.bits()));
        }
        let cam_bytes_len = cameras as usize * CAMERA_LEN;
        let cam_bytes =
            bytes
                .get(header_len..header_len + cam_bytes_len)
                .ok_or(LutError::LengthMismatch {
                    implied: (header_len + cam_bytes_len + CRC_LEN) as u64,
                    announced,
                })?;
        let s = sizes(
            header_len,
            cam_bytes,
            cells,
            k as u64,
            spill as u64,
            cell_width,
            pixel_width,
            tables,
            blocks,
        )
        .ok_or(LutError::BadDimensions)?;
        if s.total != announced {
            return Err(LutError::LengthMismatch {
                implied: s.total,
                announced,
            });
        }
        if s.total_pixels >= u32::MAX as u64 {
            return Err(LutError::BadDimensions);
        }
        // The sentinels (cell count, pixel count) must be representable.
        if IndexWidth::for_max(cells).is_none_or(|w| w.bytes() > cell_width.bytes()) {
            return Err(LutError::BadIndexWidth(cw_byte));
        }
        if IndexWidth::for_max(s.total_pixels).is_none_or(|w| w.bytes() > pixel_width.bytes()) {
            return Err(LutError::BadIndexWidth(pw_byte));
        }
        // Version 1 reserved the bytes that now hold the extra count: zero, no extras.
        let reserved = if version == 1 {
            field::CAM_RESERVED.start..field::CAM_EXTRAS.end
        } else {
            field::CAM_RESERVED
        };
        for rec in cam_bytes.chunks_exact(CAMERA_LEN) {
            if rec
                .get(reserved.clone())
                .is_none_or(|r| r.iter().any(|&b| b != 0))
            {
                return Err(LutError::ReservedNotZero);
            }
        }
        // Every size was bounded by `u32::MAX` in `sizes`, so these sums fit a usize.
        let image_start = header_len + cam_bytes_len;
        let span_start = image_start + s.image as usize;
        let offsets_start = span_start + s.spans as usize;
        let blocks_start = offsets_start + s.offsets as usize;
        let coverage_start = blocks_start + s.blocks as usize;
        let map_start = coverage_start + s.coverage as usize;
        let spill_start = map_start + s.map as usize;
        let extra_start = spill_start + s.spill as usize;
        let end = extra_start + s.extra_bytes as usize;
        let lut = Lut {
            bytes,
            cell_width,
            pixel_width,
            cameras,
            k,
            cols,
            rows,
            spill,
            // At most the file's length, which is below `u32::MAX` (checked in `sizes`).
            extras: s.extras as u32,
            version,
            tables,
            total_pixels: s.total_pixels as u32,
            header_len,
            image_start,
            span_start,
            offsets_start,
            blocks_start,
            coverage_start,
            map_start,
            spill_start,
            extra_start,
            end,
        };
        lut.check_tables()?;
        Ok(lut)
    }

    fn check_tables(&self) -> Result<(), LutError> {
        let cell_sentinel = self.cell_sentinel();
        if self.image_tables_all().iter().any(|c| c > cell_sentinel) {
            return Err(LutError::CellIndexOutOfRange);
        }
        let mut spans = self
            .section(self.span_start, self.offsets_start)
            .chunks_exact(SPAN_LEN);
        for c in 0..self.camera_count() {
            let Some(cam) = self.camera(c) else {
                return Err(LutError::BadSpan);
            };
            let Some(table) = self.image_table(c) else {
                // No plain `L_I`: the spans must lie in their rows; the compact `L_I` covers
                // the spans only, so nothing outside them views a cell.
                for _ in 0..cam.height {
                    match spans.next().map(|s| (u32_at(s, 0..4), u32_at(s, 4..8))) {
                        Some((start, end)) if start <= end && end <= cam.width => {}
                        _ => return Err(LutError::BadSpan),
                    }
                }
                continue;
            };
            let w = cam.width as usize;
            for entries in table.as_bytes().chunks_exact(w * table.width().bytes()) {
                let span = spans.next().map(|s| (u32_at(s, 0..4), u32_at(s, 4..8)));
                let Some((start, end)) = span else {
                    return Err(LutError::BadSpan);
                };
                if start > end || end as usize > w {
                    return Err(LutError::BadSpan);
                }
                let row_table = IndexTable::new(entries, table.width());
                let outside = row_table
                    .iter()
                    .enumerate()
                    .any(|(x, e)| e != cell_sentinel && (x < start as usize || x >= end as usize));
                if outside {
                    return Err(LutError::BadSpan);
                }
            }
        }
        let pixel_sentinel = self.pixel_sentinel();
        let map = self.map_table_all();
        let k = self.k as usize;
        if k > 0 {
            // Cell by cell: every entry a pixel or the sentinel, the used slots first.
            let w = map.width();
            for slots in map.as_bytes().chunks(k * w.bytes()) {
                let mut used = true;
                for p in IndexTable::new(slots, w).iter() {
                    if p > pixel_sentinel || (p != pixel_sentinel && !used) {
                        return Err(LutError::PixelIndexOutOfRange);
                    }
                    used = p != pixel_sentinel;
                }
            }
        }
        let mut last = (0u32, 0u32);
        for (n, (c, p)) in self.spill_entries().enumerate() {
            if c >= cell_sentinel || p >= pixel_sentinel || (n > 0 && (c, p) <= last) {
                return Err(LutError::BadSpill);
            }
            last = (c, p);
        }
        if self.tables.compact {
            compact::check(self)?;
        }
        agree::check(self)
    }

    fn section(&self, start: usize, end: usize) -> &'a [u8] {
        self.bytes.get(start..end).unwrap_or(&[])
    }

    fn image_tables_all(&self) -> IndexTable<'a> {
        IndexTable::new(
            self.section(self.image_start, self.span_start),
            self.cell_width,
        )
    }

    fn map_table_all(&self) -> IndexTable<'a> {
        IndexTable::new(
            self.section(self.map_start, self.spill_start),
            self.pixel_width,
        )
    }

    /// The format version of the file ([`MIN_VERSION`] to [`VERSION`]).
    pub fn version(&self) -> u16 {
        self.version
    }

    /// The whole file, CRC included.
    pub fn as_bytes(&self) -> &'a [u8] {
        self.bytes
    }

    /// Height of this record's plane above the floor, mm: `0` for the floor LUT (see
    /// "Planes" in the crate documentation).
    pub fn plane_z_mm(&self) -> i32 {
        u32_at(self.bytes, field::PLANE_Z) as i32
    }

    /// Map columns.
    pub fn cols(&self) -> u32 {
        self.cols
    }

    /// Map rows.
    pub fn rows(&self) -> u32 {
        self.rows
    }

    /// Number of map cells, `cols * rows`.
    pub fn cell_count(&self) -> usize {
        self.cols as usize * self.rows as usize
    }

    /// The sentinel cell index (the cell count): "this pixel views no map cell".
    pub fn cell_sentinel(&self) -> u32 {
        self.cols * self.rows
    }

    /// The sentinel pixel id (the total pixel count): "unused `L_M` slot".
    pub fn pixel_sentinel(&self) -> u32 {
        self.total_pixels
    }

    /// Total pixels over all cameras.
    pub fn total_pixels(&self) -> usize {
        self.total_pixels as usize
    }

    /// Number of cameras.
    pub fn camera_count(&self) -> usize {
        self.cameras as usize
    }

    /// Width of the cell indices of `L_I` and of the spill list.
    pub fn cell_index_width(&self) -> IndexWidth {
        self.cell_width
    }

    /// Width of the pixel ids of `L_M` and of the spill list.
    pub fn pixel_index_width(&self) -> IndexWidth {
        self.pixel_width
    }

    /// Camera `c`, or `None` past the last.
    pub fn camera(&self, c: usize) -> Option<CameraInfo> {
        if c >= self.camera_count() {
            return None;
        }
        let mut first_pixel = 0u32;
        let mut out = None;
        for (i, rec) in self.camera_records().enumerate() {
            let info = CameraInfo {
                width: u32_at(rec, field::CAM_WIDTH),
                height: u32_at(rec, field::CAM_HEIGHT),
                threshold: rec.get(field::CAM_THRESHOLD).copied().unwrap_or(0),
                first_pixel,
            };
            if i == c {
                out = Some(info);
                break;
            }
            // Bounded by the checked total pixel count.
            first_pixel = first_pixel.wrapping_add(info.pixel_count() as u32);
        }
        out
    }

    fn camera_records(&self) -> core::slice::ChunksExact<'a, u8> {
        self.section(self.header_len, self.image_start)
            .chunks_exact(CAMERA_LEN)
    }

    /// Index of camera `c`'s first row among all cameras' rows.
    fn first_row(&self, c: usize) -> usize {
        self.camera_records()
            .take(c)
            .map(|r| u32_at(r, field::CAM_HEIGHT) as usize)
            .sum()
    }

    /// The compact `L_I` of row `row` of camera `c` ([`compact`]): `None` past the last
    /// camera or row, or when the file holds no compact `L_I`.
    pub fn compact_row(&self, c: usize, row: u32) -> Option<CompactRow<'a>> {
        if !self.tables.compact {
            return None;
        }
        let (start, end) = self.row_span(c, row)?;
        let r = self.first_row(c) + row as usize;
        let at = self.offsets_start + r * 4;
        let offset = u32_at(self.bytes, at..at + 4) as usize;
        let raw_bound =
            compact::blocks_of((end - start) as usize) * compact::block_len(true, self.cell_width);
        let blocks = self.section(self.blocks_start, self.coverage_start);
        // The row's blocks are its first `blocks_of(span)` blocks from `offset`; the parse
        // proved they are there. Give the iterator at most that many bytes.
        let bytes = blocks.get(offset..).unwrap_or(&[]);
        let bytes = bytes.get(..raw_bound.min(bytes.len())).unwrap_or(&[]);
        Some(CompactRow {
            start,
            end,
            bytes,
            width: self.cell_width,
            cols: self.cols,
        })
    }

    /// The cell of every pixel of camera `c`, row-major (the sentinel for a pixel that views
    /// none), from the plain `L_I` or else the compact one: what a loop over all pixels reads.
    /// `None` past the last camera.
    pub fn image_cells(&self, c: usize) -> Option<ImageCells<'a>> {
        let cam = self.camera(c)?;
        Some(ImageCells {
            lut: *self,
            camera: c,
            plain: self.image_table(c).map(|t| t.iter()),
            next: 0,
            width: cam.width,
            pixels: cam.pixel_count(),
            row: None,
        })
    }

    /// Bytes of the compact `L_I`'s blocks (header offset 36; 0 without a compact `L_I`).
    pub fn compact_block_bytes(&self) -> usize {
        self.coverage_start - self.blocks_start
    }

    /// Byte offset of the first block of row `row` of camera `c` in the compact `L_I`.
    pub(crate) fn compact_offset(&self, c: usize, row: u32) -> Option<usize> {
        let cam = self.camera(c)?;
        if !self.tables.compact || row >= cam.height {
            return None;
        }
        let at = self.offsets_start + (self.first_row(c) + row as usize) * 4;
        Some(u32_at(self.bytes, at..at + 4) as usize)
    }

    /// The cell pixel `offset` (row-major in its image) of camera `c` views, from the plain
    /// `L_I` or else the compact one: the sentinel for a pixel that views none, `None` past
    /// the image.
    pub fn image_cell(&self, c: usize, offset: usize) -> Option<u32> {
        if let Some(t) = self.image_table(c) {
            return t.get(offset);
        }
        let cam = self.camera(c)?;
        let w = cam.width as usize;
        if offset >= cam.pixel_count() {
            return None;
        }
        let (y, x) = (offset / w, (offset % w) as u32);
        let row = self.compact_row(c, y as u32)?;
        if x < row.start || x >= row.end {
            return Some(self.cell_sentinel());
        }
        row.cells().nth((x - row.start) as usize)
    }

    /// Iterates over the cameras in order.
    pub fn cameras(&self) -> impl Iterator<Item = CameraInfo> + 'a {
        let lut = *self;
        (0..lut.camera_count()).filter_map(move |c| lut.camera(c))
    }

    /// The tables the file holds.
    pub fn tables(&self) -> Tables {
        self.tables
    }

    /// `L_I` of camera `c`: one cell index per pixel, row-major (paper, section 4.1). `None`
    /// past the last camera, or when the file holds only the compact `L_I` (then see
    /// [`Lut::image_cell`] and [`Lut::compact_row`]).
    pub fn image_table(&self, c: usize) -> Option<IndexTable<'a>> {
        if !self.tables.image {
            return None;
        }
        let cam = self.camera(c)?;
        let start = cam.first_pixel as usize;
        self.image_tables_all()
            .slice(start, start + cam.pixel_count())
    }

    /// The span of row `row` of camera `c`: the pixels `start..end` hold every entry of the
    /// row's `L_I` that is not the sentinel (pixels outside it view no cell and can be skipped).
    /// `None` past the last camera or row.
    pub fn row_span(&self, c: usize, row: u32) -> Option<(u32, u32)> {
        let cam = self.camera(c)?;
        if row >= cam.height {
            return None;
        }
        let at = self.span_start + (self.first_row(c) + row as usize) * SPAN_LEN;
        let s = self.bytes.get(at..at + SPAN_LEN)?;
        Some((u32_at(s, 0..4), u32_at(s, 4..8)))
    }

    /// The spans of every row of camera `c`, in row order (see [`Lut::row_span`]).
    pub fn row_spans(&self, c: usize) -> impl Iterator<Item = (u32, u32)> + 'a {
        let mut first_row = 0usize;
        let mut rows = 0usize;
        for (i, rec) in self.camera_records().enumerate() {
            let h = u32_at(rec, field::CAM_HEIGHT) as usize;
            if i == c {
                rows = h;
                break;
            }
            first_row += h;
        }
        let start = self.span_start + first_row * SPAN_LEN;
        self.section(start, start + rows * SPAN_LEN)
            .chunks_exact(SPAN_LEN)
            .map(|s| (u32_at(s, 0..4), u32_at(s, 4..8)))
    }

    /// Per cell, the number of cameras that have at least one pixel on it (0 = unknown).
    pub fn coverage(&self) -> &'a [u8] {
        self.section(self.coverage_start, self.map_start)
    }

    /// `K`: the pixel slots per cell in `L_M`.
    pub fn slots_per_cell(&self) -> usize {
        self.k as usize
    }

    /// The `K` slots of `L_M` for cell `cell` (paper, section 4.2): global pixel ids, used
    /// slots first, then sentinels. `None` past the last cell.
    pub fn map_slots(&self, cell: usize) -> Option<IndexTable<'a>> {
        if cell >= self.cell_count() {
            return None;
        }
        let k = self.k as usize;
        self.map_table_all().slice(cell * k, cell * k + k)
    }

    /// The whole of `L_M`, `cells * K` entries.
    pub fn map_table(&self) -> IndexTable<'a> {
        self.map_table_all()
    }

    /// Number of spilled mappings (those beyond `K` for their cell).
    pub fn spill_count(&self) -> usize {
        self.spill as usize
    }

    /// The spilled `(cell, pixel)` mappings, sorted by cell then pixel.
    pub fn spill_entries(&self) -> impl Iterator<Item = (u32, u32)> + 'a {
        let cw = self.cell_width;
        let pw = self.pixel_width;
        let rec = cw.bytes() + pw.bytes();
        self.section(self.spill_start, self.extra_start)
            .chunks_exact(rec)
            .map(move |r| {
                let (c, p) = r.split_at(cw.bytes());
                (
                    IndexTable::new(c, cw).get(0).unwrap_or(0),
                    IndexTable::new(p, pw).get(0).unwrap_or(0),
                )
            })
    }

    /// Number of extra mappings of all cameras (see "Extra mappings" in the crate
    /// documentation).
    pub fn extra_count(&self) -> usize {
        self.extras as usize
    }

    /// The extra mappings of camera `c`: `(pixel offset in the camera's image, cell)` pairs,
    /// sorted by pixel then cell, none of them the pixel's `L_I` cell. `None` past the last
    /// camera.
    pub fn extras(&self, c: usize) -> Option<Extras<'a>> {
        let cam = self.camera(c)?;
        let before: usize = self
            .camera_records()
            .take(c)
            .map(|r| u32_at(r, field::CAM_EXTRAS) as usize)
            .sum();
        let count = self
            .camera_records()
            .nth(c)
            .map_or(0, |r| u32_at(r, field::CAM_EXTRAS) as usize);
        let rec = extra_len(self.cell_width, self.pixel_width);
        let start = self.extra_start + before * rec;
        let bytes = self.bytes.get(start..start + count * rec)?;
        Some(Extras::new(
            bytes,
            self.pixel_width,
            self.cell_width,
            cam.first_pixel,
        ))
    }

    /// The extra mappings of every camera as global `(pixel, cell)` pairs.
    fn extras_all(&self) -> Extras<'a> {
        Extras::new(
            self.section(self.extra_start, self.end),
            self.pixel_width,
            self.cell_width,
            0,
        )
    }

    /// The site id: a CRC-32 (ISO-HDLC) of the mapping this LUT describes, not of its bytes.
    ///
    /// It digests, in order and little-endian: the map's columns, rows and plane height; the
    /// camera count; per camera its width, height and threshold, the cell of every pixel
    /// (`u32`, row-major, the sentinel where the pixel views none: [`Lut::image_cells`]) and
    /// its extra mappings (`u32` pixel, `u32` cell, as [`Lut::extras`] lists them). A site's
    /// host LUT and its device LUT ([`Tables::DEVICE`]) hold one mapping in other tables, so
    /// they have one id, and map frames from either fuse together; a LUT made from other
    /// calibrations, thresholds, grid or floor mask has another (collisions aside). It reads
    /// every pixel once: compute it at start-up, not per frame.
    pub fn site_id(&self) -> u32 {
        let mut d = CRC.digest();
        d.update(&self.cols.to_le_bytes());
        d.update(&self.rows.to_le_bytes());
        d.update(&self.plane_z_mm().to_le_bytes());
        d.update(&(self.camera_count() as u32).to_le_bytes());
        // Digested in chunks of a fixed buffer: one update per value would cost more than
        // the decoding.
        let mut buf = [0u8; 256];
        let mut flush = |d: &mut CrcDigest, words: &mut dyn Iterator<Item = u32>| {
            let mut n = 0;
            for w in words {
                if let Some(slot) = buf.get_mut(n..n + 4) {
                    slot.copy_from_slice(&w.to_le_bytes());
                    n += 4;
                }
                if n == buf.len() {
                    d.update(&buf);
                    n = 0;
                }
            }
            d.update(buf.get(..n).unwrap_or(&[]));
        };
        for c in 0..self.camera_count() {
            let Some(cam) = self.camera(c) else { break };
            d.update(&cam.width.to_le_bytes());
            d.update(&cam.height.to_le_bytes());
            d.update(&[cam.threshold]);
            flush(&mut d, &mut self.image_cells(c).into_iter().flatten());
            let extras = self.extras(c);
            let mut pairs = extras
                .iter()
                .flat_map(|x| x.iter())
                .flat_map(|(p, x)| [p, x]);
            flush(&mut d, &mut pairs);
        }
        d.finalize()
    }

    /// The camera and in-image offset of a global pixel id, or `None` for the sentinel.
    pub fn locate_pixel(&self, pixel: u32) -> Option<(usize, usize)> {
        if pixel >= self.total_pixels {
            return None;
        }
        let mut first = 0u32;
        for (c, rec) in self.camera_records().enumerate() {
            let n = u32_at(rec, field::CAM_WIDTH).wrapping_mul(u32_at(rec, field::CAM_HEIGHT));
            if pixel - first < n {
                return Some((c, (pixel - first) as usize));
            }
            first = first.wrapping_add(n);
        }
        None
    }
}

#[cfg(test)]
mod tests;
