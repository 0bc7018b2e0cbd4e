//! The freespace LUT format: what the host computes offline and the device reads from flash.
//!
//! One versioned little-endian binary holds the paper's two look-up tables (section 4: the
//! image-based table `L_I` and the map-based table `L_M`), the per-cell camera coverage and the
//! camera descriptions, closed by a CRC-32 over everything before it. [`Lut::parse`] checks the
//! bytes once (length, magic, version, CRC, and every index against its table) and returns a
//! zero-copy view over `&[u8]` of any alignment; after a successful check no accessor of the
//! view panics.
//!
//! # Layout (version 1)
//!
//! | offset | size | field |
//! |---|---|---|
//! | 0 | 4 | magic `b"FSLT"` |
//! | 4 | 2 | format version, `1` |
//! | 6 | 1 | cell index width in bytes (2 or 4): entries of `L_I` and cells of the spill list |
//! | 7 | 1 | pixel index width in bytes (2 or 4): entries of `L_M` and pixels of the spill list |
//! | 8 | 2 | camera count `C` (1..=255) |
//! | 10 | 2 | `K`, pixel slots per cell in `L_M` |
//! | 12 | 4 | map columns |
//! | 16 | 4 | map rows |
//! | 20 | 4 | spill count `S`: mappings that did not fit in `K` slots |
//! | 24 | 4 | total length of the file in bytes, CRC included |
//! | 28 | 4 | plane height `z` above the floor, i32 mm: `0` for the floor LUT |
//! | 32 | 16 C | cameras: width u32, height u32, threshold u8, 7 reserved zero bytes |
//! | | P w_c | `L_I`: per camera, row-major, one cell index per pixel; `P` = all pixels |
//! | | 8 R | spans: per camera row (`R` = all rows), start u32 and end u32 of the pixels whose entry is not the sentinel; outside `start..end` every entry is the sentinel |
//! | | N | coverage: per cell, the number of cameras with a pixel on it (`N` = cells) |
//! | | N K w_p | `L_M`: per cell, `K` global pixel ids, used slots first |
//! | | S (w_c + w_p) | spill: `(cell, pixel)` pairs sorted by cell, then pixel |
//! | | 4 | CRC-32 (ISO-HDLC) of every byte before it |
//!
//! A cell index equal to the cell count is the sentinel: the pixel views no map cell or lies
//! outside the floor mask (paper, section 4.1, sentinel addressing). A pixel id is global:
//! camera `c`'s pixel `(x, y)` is `first_pixel(c) + y * width + x`; a pixel id equal to the
//! total pixel count is the sentinel of an unused `L_M` slot.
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
//! The smallest useful LUT, written out field by field as the layout above gives them: one
//! camera of 2 x 1 pixels over a map of 2 x 1 cells, pixel `x` viewing cell `x`. (The host
//! builds LUTs with `encode`, feature `std`.)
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
//! for field in [2u32, 1, 0, 70, 0] {
//!     b.extend(field.to_le_bytes()); // columns, rows, no spill, 70 bytes in all, floor
//! }
//! b.extend(2u32.to_le_bytes()); // camera: width,
//! b.extend(1u32.to_le_bytes()); // height,
//! b.extend([25, 0, 0, 0, 0, 0, 0, 0]); // threshold, reserved
//! b.extend([0u16, 1].map(u16::to_le_bytes).concat()); // L_I: pixel 0 -> cell 0, 1 -> 1
//! b.extend([0u32, 2].map(u32::to_le_bytes).concat()); // span of row 0: pixels 0..2
//! b.extend([1, 1]); // coverage: one camera on each cell
//! b.extend([0u16, 1].map(u16::to_le_bytes).concat()); // L_M: cell 0 <- pixel 0, 1 <- 1
//! b.extend(CRC.checksum(&b).to_le_bytes());
//!
//! let lut = Lut::parse(&b)?;
//! assert_eq!((lut.cols(), lut.rows(), lut.cell_sentinel()), (2, 1, 2));
//! assert_eq!(lut.cell_index_width(), IndexWidth::U16);
//! let camera = lut.camera(0).unwrap();
//! assert_eq!((camera.width, camera.height, camera.threshold), (2, 1, 25));
//! let l_i: Vec<u32> = lut.image_table(0).unwrap().iter().collect();
//! assert_eq!(l_i, [0, 1]);
//! assert_eq!(lut.row_span(0, 0), Some((0, 2)));
//! assert_eq!(lut.map_slots(1).unwrap().get(0), Some(1));
//! assert_eq!(lut.locate_pixel(1), Some((0, 1)));
//!
//! // Every damage is found before any table is read.
//! assert!(matches!(Lut::parse(&b[..69]), Err(LutError::Truncated { .. })));
//! let mut flipped = b.clone();
//! flipped[40] ^= 1;
//! assert!(matches!(Lut::parse(&flipped), Err(LutError::CrcMismatch { .. })));
//! let mut far = b.clone();
//! far[48] = 3; // L_I entry past the sentinel cell, CRC made valid again
//! let crc = CRC.checksum(&far[..66]);
//! far[66..].copy_from_slice(&crc.to_le_bytes());
//! assert_eq!(Lut::parse(&far).unwrap_err(), LutError::CellIndexOutOfRange);
//! # Ok::<(), LutError>(())
//! ```
#![cfg_attr(not(any(test, feature = "std")), no_std)]
#![deny(unsafe_code)]
#![warn(missing_docs)]

#[cfg(any(test, feature = "std"))]
mod write;
#[cfg(any(test, feature = "std"))]
pub use write::{choose_k, encode, CameraTable, EncodeError, Encoded, NO_CELL};

use core::fmt;

/// The magic bytes that open every LUT file.
pub const MAGIC: [u8; 4] = *b"FSLT";
/// The format version this crate reads and writes.
pub const VERSION: u16 = 1;
/// Length of the fixed header.
pub const HEADER_LEN: usize = 32;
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
pub const CRC: crc::Crc<u32> = crc::Crc::<u32>::new(&crc::CRC_32_ISO_HDLC);

mod field {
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
    pub const CAM_WIDTH: Range<usize> = 0..4;
    pub const CAM_HEIGHT: Range<usize> = 4..8;
    pub const CAM_THRESHOLD: usize = 8;
}

/// Why bytes are not a valid LUT. Each failure of the checked parse is its own variant.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[non_exhaustive]
pub enum LutError {
    /// Fewer bytes than the header, or than the length the header announces.
    Truncated {
        /// Bytes needed.
        needed: u64,
        /// Bytes present.
        got: u64,
    },
    /// More bytes than the header announces.
    TrailingBytes {
        /// Bytes announced.
        expected: u64,
        /// Bytes present.
        got: u64,
    },
    /// The file does not start with [`MAGIC`].
    BadMagic,
    /// A format version this build does not read.
    UnsupportedVersion(u16),
    /// The CRC trailer does not match the content.
    CrcMismatch {
        /// CRC stored in the file.
        stored: u32,
        /// CRC computed over the content.
        computed: u32,
    },
    /// An index width other than 2 or 4, or too narrow for the sentinel it must hold.
    BadIndexWidth(u8),
    /// Camera count of zero or more than 255, a camera of zero size, a map of zero cells, or
    /// sizes whose product overflows.
    BadDimensions,
    /// The announced length disagrees with the one the dimensions imply.
    LengthMismatch {
        /// Length implied by the dimensions.
        implied: u64,
        /// Length announced in the header.
        announced: u64,
    },
    /// A reserved field is not zero.
    ReservedNotZero,
    /// The first record of a LUT file is not the floor (`z = 0`).
    FloorNotFirst,
    /// A plane record's `z` is not above the record before it.
    PlaneOrder {
        /// Record index in the file.
        index: u16,
    },
    /// A plane record's cameras or grid differ from the floor's.
    PlaneMismatch {
        /// Record index in the file.
        index: u16,
    },
    /// More plane records than [`MAX_PLANES`].
    TooManyPlanes,
    /// An `L_I` entry points past the sentinel cell.
    CellIndexOutOfRange,
    /// An `L_M` entry points past the sentinel pixel, or a used slot follows an unused one.
    PixelIndexOutOfRange,
    /// A spill entry is out of range or the list is not sorted by cell.
    BadSpill,
    /// A row span is out of the row, or a pixel outside its row's span views a cell.
    BadSpan,
}

impl fmt::Display for LutError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            LutError::Truncated { needed, got } => {
                write!(f, "LUT truncated: {got} bytes, at least {needed} needed")
            }
            LutError::TrailingBytes { expected, got } => {
                write!(f, "LUT has {got} bytes, its header announces {expected}")
            }
            LutError::BadMagic => write!(f, "not a freespace LUT (bad magic)"),
            LutError::UnsupportedVersion(v) => {
                write!(
                    f,
                    "LUT format version {v} is not supported (this build reads {VERSION})"
                )
            }
            LutError::CrcMismatch { stored, computed } => write!(
                f,
                "LUT CRC mismatch: stored {stored:#010x}, computed {computed:#010x} (corrupted)"
            ),
            LutError::BadIndexWidth(w) => write!(f, "LUT index width {w} is not usable"),
            LutError::BadDimensions => write!(f, "LUT dimensions are zero, too many or overflow"),
            LutError::LengthMismatch { implied, announced } => write!(
                f,
                "LUT header announces {announced} bytes, its dimensions imply {implied}"
            ),
            LutError::ReservedNotZero => write!(f, "LUT reserved field is not zero"),
            LutError::FloorNotFirst => write!(f, "LUT file does not start with the floor (z = 0)"),
            LutError::PlaneOrder { index } => {
                write!(
                    f,
                    "LUT plane record {index} is not above the record before it"
                )
            }
            LutError::PlaneMismatch { index } => write!(
                f,
                "LUT plane record {index} has other cameras or another grid than the floor"
            ),
            LutError::TooManyPlanes => {
                write!(f, "LUT file has more than {MAX_PLANES} plane records")
            }
            LutError::CellIndexOutOfRange => write!(f, "LUT image table points outside the map"),
            LutError::PixelIndexOutOfRange => {
                write!(f, "LUT map table points outside the images")
            }
            LutError::BadSpill => write!(f, "LUT spill list is out of range or unsorted"),
            LutError::BadSpan => write!(f, "LUT row spans disagree with the image table"),
        }
    }
}

impl core::error::Error for LutError {}

/// Width of the entries of an index table.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum IndexWidth {
    /// Little-endian `u16` entries.
    U16,
    /// Little-endian `u32` entries.
    U32,
}

impl IndexWidth {
    /// Size of one entry in bytes.
    pub const fn bytes(self) -> usize {
        match self {
            IndexWidth::U16 => 2,
            IndexWidth::U32 => 4,
        }
    }

    /// The narrowest width that holds every value up to and including `max`.
    pub const fn for_max(max: u64) -> Option<IndexWidth> {
        if max <= u16::MAX as u64 {
            Some(IndexWidth::U16)
        } else if max <= u32::MAX as u64 {
            Some(IndexWidth::U32)
        } else {
            None
        }
    }

    fn from_byte(b: u8) -> Option<IndexWidth> {
        match b {
            2 => Some(IndexWidth::U16),
            4 => Some(IndexWidth::U32),
            _ => None,
        }
    }
}

/// A read-only table of little-endian indices over bytes of any alignment.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct IndexTable<'a> {
    bytes: &'a [u8],
    width: IndexWidth,
}

impl<'a> IndexTable<'a> {
    fn new(bytes: &'a [u8], width: IndexWidth) -> Self {
        IndexTable { bytes, width }
    }

    /// Width of the entries.
    pub fn width(&self) -> IndexWidth {
        self.width
    }

    /// Number of entries.
    pub fn len(&self) -> usize {
        self.bytes.len() / self.width.bytes()
    }

    /// Whether the table has no entries.
    pub fn is_empty(&self) -> bool {
        self.bytes.is_empty()
    }

    /// The raw little-endian bytes of the table.
    pub fn as_bytes(&self) -> &'a [u8] {
        self.bytes
    }

    /// Entry `i`, or `None` past the end.
    #[inline]
    pub fn get(&self, i: usize) -> Option<u32> {
        let w = self.width.bytes();
        let b = self
            .bytes
            .get(i.checked_mul(w)?..i.checked_mul(w)?.checked_add(w)?)?;
        Some(match *b {
            [a, b] => u16::from_le_bytes([a, b]) as u32,
            [a, b, c, d] => u32::from_le_bytes([a, b, c, d]),
            _ => return None,
        })
    }

    /// The entries `start..end` as a table, or `None` when out of range.
    pub fn slice(&self, start: usize, end: usize) -> Option<IndexTable<'a>> {
        let w = self.width.bytes();
        let bytes = self.bytes.get(start.checked_mul(w)?..end.checked_mul(w)?)?;
        Some(IndexTable::new(bytes, self.width))
    }

    /// Iterates over the entries in order.
    pub fn iter(&self) -> impl Iterator<Item = u32> + 'a {
        let w = self.width;
        self.bytes.chunks_exact(w.bytes()).map(move |c| match w {
            IndexWidth::U16 => u16::from_le_bytes([c[0], c[1]]) as u32,
            IndexWidth::U32 => u32::from_le_bytes([c[0], c[1], c[2], c[3]]),
        })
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
    total_pixels: u32,
    image_start: usize,
    span_start: usize,
    coverage_start: usize,
    map_start: usize,
    spill_start: usize,
    end: usize,
}

fn u16_at(b: &[u8], r: core::ops::Range<usize>) -> u16 {
    match b.get(r) {
        Some(&[x, y]) => u16::from_le_bytes([x, y]),
        _ => 0,
    }
}

fn u32_at(b: &[u8], r: core::ops::Range<usize>) -> u32 {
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
    coverage: u64,
    map: u64,
    spill: u64,
    total: u64,
}

fn sizes(
    cameras: &[u8],
    cells: u64,
    k: u64,
    spill: u64,
    cw: IndexWidth,
    pw: IndexWidth,
) -> Option<Sizes> {
    let mut total_pixels: u64 = 0;
    let mut total_rows: u64 = 0;
    for rec in cameras.chunks_exact(CAMERA_LEN) {
        let w = u32_at(rec, field::CAM_WIDTH) as u64;
        let h = u32_at(rec, field::CAM_HEIGHT) as u64;
        if w == 0 || h == 0 {
            return None;
        }
        total_pixels = total_pixels.checked_add(w.checked_mul(h)?)?;
        total_rows = total_rows.checked_add(h)?;
    }
    let spans = total_rows.checked_mul(SPAN_LEN as u64)?;
    let image = total_pixels.checked_mul(cw.bytes() as u64)?;
    let coverage = cells;
    let map = cells.checked_mul(k)?.checked_mul(pw.bytes() as u64)?;
    let spill_bytes = spill.checked_mul((cw.bytes() + pw.bytes()) as u64)?;
    let total = (HEADER_LEN as u64)
        .checked_add(cameras.len() as u64)?
        .checked_add(image)?
        .checked_add(spans)?
        .checked_add(coverage)?
        .checked_add(map)?
        .checked_add(spill_bytes)?
        .checked_add(CRC_LEN as u64)?;
    // Every offset must be addressable on the device that reads the file.
    if total > u32::MAX as u64 || total > usize::MAX as u64 {
        return None;
    }
    Some(Sizes {
        total_pixels,
        image,
        spans,
        coverage,
        map,
        spill: spill_bytes,
        total,
    })
}

impl<'a> Lut<'a> {
    /// Checks `bytes` and returns the view. Order of checks: header length, magic, version,
    /// announced length, CRC, dimensions, then every table entry.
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
        if version != VERSION {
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
        let cam_bytes_len = cameras as usize * CAMERA_LEN;
        let cam_bytes =
            bytes
                .get(HEADER_LEN..HEADER_LEN + cam_bytes_len)
                .ok_or(LutError::LengthMismatch {
                    implied: (HEADER_LEN + cam_bytes_len + CRC_LEN) as u64,
                    announced,
                })?;
        let s = sizes(
            cam_bytes,
            cells,
            k as u64,
            spill as u64,
            cell_width,
            pixel_width,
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
        for rec in cam_bytes.chunks_exact(CAMERA_LEN) {
            if rec.get(9..16).is_none_or(|r| r.iter().any(|&b| b != 0)) {
                return Err(LutError::ReservedNotZero);
            }
        }
        // Every size was bounded by `u32::MAX` in `sizes`, so these sums fit a usize.
        let image_start = HEADER_LEN + cam_bytes_len;
        let span_start = image_start + s.image as usize;
        let coverage_start = span_start + s.spans as usize;
        let map_start = coverage_start + s.coverage as usize;
        let spill_start = map_start + s.map as usize;
        let end = spill_start + s.spill as usize;
        let lut = Lut {
            bytes,
            cell_width,
            pixel_width,
            cameras,
            k,
            cols,
            rows,
            spill,
            total_pixels: s.total_pixels as u32,
            image_start,
            span_start,
            coverage_start,
            map_start,
            spill_start,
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
            .section(self.span_start, self.coverage_start)
            .chunks_exact(SPAN_LEN);
        for c in 0..self.camera_count() {
            let (Some(cam), Some(table)) = (self.camera(c), self.image_table(c)) else {
                return Err(LutError::BadSpan);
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
            let mut used = true;
            for (i, p) in map.iter().enumerate() {
                if i % k == 0 {
                    used = true;
                }
                if p > pixel_sentinel || (p != pixel_sentinel && !used) {
                    return Err(LutError::PixelIndexOutOfRange);
                }
                used = p != pixel_sentinel;
            }
        }
        let mut last = (0u32, 0u32);
        for (n, (c, p)) in self.spill_entries().enumerate() {
            if c >= cell_sentinel || p >= pixel_sentinel || (n > 0 && (c, p) <= last) {
                return Err(LutError::BadSpill);
            }
            last = (c, p);
        }
        Ok(())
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
        self.section(HEADER_LEN, self.image_start)
            .chunks_exact(CAMERA_LEN)
    }

    /// Iterates over the cameras in order.
    pub fn cameras(&self) -> impl Iterator<Item = CameraInfo> + 'a {
        let lut = *self;
        (0..lut.camera_count()).filter_map(move |c| lut.camera(c))
    }

    /// `L_I` of camera `c`: one cell index per pixel, row-major (paper, section 4.1).
    pub fn image_table(&self, c: usize) -> Option<IndexTable<'a>> {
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
        let mut first_row = 0usize;
        for prev in self.camera_records().take(c) {
            first_row += u32_at(prev, field::CAM_HEIGHT) as usize;
        }
        let at = self.span_start + (first_row + row as usize) * SPAN_LEN;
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
        self.section(self.spill_start, self.end)
            .chunks_exact(rec)
            .map(move |r| {
                let (c, p) = r.split_at(cw.bytes());
                (
                    IndexTable::new(c, cw).get(0).unwrap_or(0),
                    IndexTable::new(p, pw).get(0).unwrap_or(0),
                )
            })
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

/// A LUT file of the floor record followed by up to [`MAX_PLANES`] plane records (see
/// "Planes" in the crate documentation), each checked by [`Lut::parse`] and checked to share
/// the floor's cameras and grid, with `z` increasing.
#[derive(Debug, Clone, Copy)]
pub struct LutStack<'a> {
    floor: Lut<'a>,
    planes: [Option<Lut<'a>>; MAX_PLANES],
    plane_count: usize,
}

impl<'a> LutStack<'a> {
    /// Checks `bytes` as a floor record followed by plane records, back to back. The first
    /// failing record's error is returned; a file of one floor record is a stack without
    /// planes.
    pub fn parse(bytes: &'a [u8]) -> Result<LutStack<'a>, LutError> {
        let mut rest = bytes;
        let mut floor: Option<Lut<'a>> = None;
        let mut planes = [None; MAX_PLANES];
        let mut plane_count = 0;
        // The `z` of the last record read: each plane must lie above it.
        let mut below = 0;
        let mut index: u16 = 0;
        while !rest.is_empty() || floor.is_none() {
            // A record announces its own length; a short or absurd one is reported by the
            // record's own parse below.
            let announced = if rest.len() >= HEADER_LEN {
                u32_at(rest, field::TOTAL) as usize
            } else {
                rest.len()
            };
            let len = announced.clamp(HEADER_LEN.min(rest.len()), rest.len());
            let (record, tail) = rest.split_at(len);
            let lut = Lut::parse(record)?;
            match floor {
                None => {
                    if lut.plane_z_mm() != 0 {
                        return Err(LutError::FloorNotFirst);
                    }
                    floor = Some(lut);
                }
                Some(f) => {
                    if lut.plane_z_mm() <= below {
                        return Err(LutError::PlaneOrder { index });
                    }
                    let same = lut.cols() == f.cols()
                        && lut.rows() == f.rows()
                        && lut.camera_count() == f.camera_count()
                        && lut.cameras().zip(f.cameras()).all(|(a, b)| a == b);
                    if !same {
                        return Err(LutError::PlaneMismatch { index });
                    }
                    let slot = planes.get_mut(plane_count).ok_or(LutError::TooManyPlanes)?;
                    *slot = Some(lut);
                    plane_count += 1;
                    below = lut.plane_z_mm();
                }
            }
            rest = tail;
            index = index.saturating_add(1);
        }
        match floor {
            Some(floor) => Ok(LutStack {
                floor,
                planes,
                plane_count,
            }),
            None => Err(LutError::Truncated {
                needed: (HEADER_LEN + CRC_LEN) as u64,
                got: 0,
            }),
        }
    }

    /// The floor record (`z = 0`), the paper's LUT.
    pub fn floor(&self) -> Lut<'a> {
        self.floor
    }

    /// The plane records, in increasing `z`.
    pub fn planes(&self) -> impl Iterator<Item = Lut<'a>> + '_ {
        self.planes.iter().take(self.plane_count).flatten().copied()
    }

    /// Number of plane records.
    pub fn plane_count(&self) -> usize {
        self.plane_count
    }
}

#[cfg(test)]
mod tests;
