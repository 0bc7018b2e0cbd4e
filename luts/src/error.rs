//! Why bytes are not a valid LUT: one variant per failure of [`crate::Lut::parse`].
//!
//! May use the crate's constants only.

use crate::{MAX_PLANES, MIN_VERSION, VERSION};
use core::fmt;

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
    /// The file does not start with [`crate::MAGIC`].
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
    /// The table bits name no `L_I`, unknown tables, or a LUT without `L_M` has slots or
    /// spilled mappings.
    BadTables(u8),
    /// The compact `L_I` of a camera row is malformed: its offset is not where the row
    /// before ended, a block runs past the section, a coded block's pixel decodes to no cell
    /// of the map or its padding is not [`crate::compact::PAD`], a raw block names a cell
    /// past the sentinel, or the decoded cells differ from the plain `L_I`.
    BadCompact {
        /// Camera index.
        camera: u16,
        /// Image row.
        row: u32,
    },
    /// A camera's extra mappings are not strictly sorted by pixel then cell, name a pixel of
    /// another camera or a cell outside the map, or repeat the pixel's `L_I` cell.
    BadExtra {
        /// Camera index.
        camera: u16,
    },
    /// A cell's pixels (used `L_M` slots, then spill entries) are not strictly ascending.
    MappingOrder {
        /// The cell.
        cell: u32,
    },
    /// `L_M` or the spill list gives a cell a pixel that neither `L_I` nor the extra list maps
    /// to it.
    StrayMapping {
        /// The cell.
        cell: u32,
        /// The global pixel id.
        pixel: u32,
    },
    /// `L_M` and the spill list hold another number of mappings than `L_I` and the extras.
    MappingCount {
        /// Mappings of `L_M` and the spill list.
        map: u64,
        /// Mappings of `L_I` (entries that are not the sentinel) and the extra list.
        image: u64,
    },
    /// A cell's coverage is not the number of distinct cameras among its pixels.
    Coverage {
        /// The cell.
        cell: u32,
        /// The coverage stored.
        stored: u8,
        /// Distinct cameras among the cell's pixels.
        cameras: u16,
    },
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
                    "LUT format version {v} is not supported (this build reads {MIN_VERSION} to {VERSION})"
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
            LutError::BadTables(bits) => write!(
                f,
                "LUT table bits {bits:#05b} name no image table, an unknown table, or slots \
                 without a map table"
            ),
            LutError::BadCompact { camera, row } => write!(
                f,
                "LUT compact image table is malformed at camera {camera}, row {row}"
            ),
            LutError::BadExtra { camera } => write!(
                f,
                "LUT extra mappings of camera {camera} are unsorted, out of range or repeat the image table"
            ),
            LutError::MappingOrder { cell } => {
                write!(f, "LUT map table's pixels of cell {cell} are not ascending")
            }
            LutError::StrayMapping { cell, pixel } => write!(
                f,
                "LUT map table gives cell {cell} pixel {pixel}, which the image table and the \
                 extra list do not map there"
            ),
            LutError::MappingCount { map, image } => write!(
                f,
                "LUT map table holds {map} mappings, the image table and extra list {image}"
            ),
            LutError::Coverage {
                cell,
                stored,
                cameras,
            } => write!(
                f,
                "LUT coverage of cell {cell} is {stored}, its pixels are of {cameras} cameras"
            ),
        }
    }
}

impl core::error::Error for LutError {}
