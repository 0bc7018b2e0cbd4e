//! Resource limits of a site, computed from its grid and cameras before anything is allocated:
//! pixels per camera and in all, the byte size of the LUT the site implies (every table of
//! [`freespace_luts`]'s layout, `L_M`'s `K` slots per cell included), and the memory LUT
//! generation needs. Each check fails with a [`LimitError`] that names the limit and the
//! figure that exceeds it.
//!
//! Before the pixels are traced, `K` is known only when the user gives it; otherwise the
//! smallest LUT (`K = 1`, nothing spilled) is the bound ([`check_generation`]). After tracing,
//! [`lut_size`] gives the exact size for the `K` the encoder will use, before the encoder
//! allocates the slots.
//!
//! May use [`crate::setup::site`] and [`freespace_luts`]'s layout constants; nothing here
//! reads files except `/proc/meminfo` ([`available_memory`]).

use crate::setup::site::Site;
use freespace_luts::{choose_k, CameraTable, CAMERA_LEN, CRC_LEN, HEADER_LEN, NO_CELL, SPAN_LEN};

/// The largest LUT record the format can describe: its length field is a `u32`.
pub const MAX_LUT_BYTES: u64 = u32::MAX as u64;

/// The most pixels of all cameras together: pixel ids and their sentinel fit a `u32`.
pub const MAX_PIXELS: u64 = u32::MAX as u64 - 1;

/// A limit a site exceeds.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum LimitError {
    /// One camera has more pixels than the LUT format's pixel ids can number.
    #[error(
        "camera \"{camera}\" has {width}x{height} = {pixels} pixels, more than the LUT \
         format's limit of {MAX_PIXELS} pixels"
    )]
    CameraPixels {
        /// The camera's name.
        camera: String,
        /// Image width.
        width: u32,
        /// Image height.
        height: u32,
        /// `width * height`.
        pixels: u64,
    },
    /// All cameras together have more pixels than the LUT format's pixel ids can number.
    #[error(
        "the cameras have {pixels} pixels in all, more than the LUT format's limit of \
         {MAX_PIXELS} pixels"
    )]
    TotalPixels {
        /// Pixels of all cameras.
        pixels: u64,
    },
    /// The LUT would be larger than the format's length field allows.
    #[error(
        "the LUT of a {cols}x{rows} map with K = {k} would be {bytes} bytes{at_least}, more \
         than the LUT format's limit of {MAX_LUT_BYTES} bytes (4 GiB)",
        at_least = if *.exact { "" } else { " at least" }
    )]
    LutBytes {
        /// Map columns.
        cols: u32,
        /// Map rows.
        rows: u32,
        /// Pixel slots per cell of `L_M`.
        k: u16,
        /// The LUT's size in bytes.
        bytes: u64,
        /// Whether `bytes` is the exact size (after tracing) or a lower bound (before).
        exact: bool,
    },
    /// Generating the LUT needs more memory than the machine has available.
    #[error(
        "generating the LUT of a {cols}x{rows} map needs about {needed} bytes of memory, \
         the machine has {available} bytes available"
    )]
    Memory {
        /// Map columns.
        cols: u32,
        /// Map rows.
        rows: u32,
        /// Estimated peak memory of generation.
        needed: u64,
        /// `MemAvailable` of `/proc/meminfo`.
        available: u64,
    },
}

/// The sizes that determine a LUT record's length.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct LutSize {
    /// Map columns.
    pub cols: u32,
    /// Map rows.
    pub rows: u32,
    /// Number of cameras.
    pub cameras: u64,
    /// Pixels of all cameras.
    pub pixels: u64,
    /// Image rows of all cameras.
    pub image_rows: u64,
    /// Pixel slots per cell of `L_M`.
    pub k: u16,
    /// Mappings that do not fit the slots.
    pub spill: u64,
    /// Extra mappings (cells in view that no pixel centre falls in).
    pub extras: u64,
    /// Bytes of the compact `L_I`'s blocks (0 before the pixels are traced: the smallest).
    pub compact_blocks: u64,
}

impl LutSize {
    /// Map cells.
    pub fn cells(&self) -> u64 {
        u64::from(self.cols) * u64::from(self.rows)
    }

    /// Bytes of a cell index (2 or 4), as the encoder picks them.
    fn cell_width(&self) -> u64 {
        if self.cells() <= u16::MAX as u64 {
            2
        } else {
            4
        }
    }

    /// Bytes of a pixel id (2 or 4), as the encoder picks them.
    fn pixel_width(&self) -> u64 {
        if self.pixels <= u16::MAX as u64 {
            2
        } else {
            4
        }
    }

    /// The record's length in bytes as the layout of [`freespace_luts`] gives it; saturates
    /// at `u64::MAX` (far beyond any limit).
    pub fn bytes(&self) -> u64 {
        let (cw, pw) = (self.cell_width(), self.pixel_width());
        let cells = self.cells();
        [
            HEADER_LEN as u64,
            self.cameras.saturating_mul(CAMERA_LEN as u64),
            self.pixels.saturating_mul(cw),
            self.image_rows.saturating_mul(SPAN_LEN as u64),
            self.image_rows.saturating_mul(4),
            self.compact_blocks,
            cells,
            cells.saturating_mul(u64::from(self.k)).saturating_mul(pw),
            self.spill.saturating_mul(cw + pw),
            self.extras.saturating_mul(cw + pw),
            CRC_LEN as u64,
        ]
        .iter()
        .fold(0u64, |a, &b| a.saturating_add(b))
    }

    /// Estimated peak memory of generating the record: the traced tables (twice, while rows
    /// are joined), the encoder's per-cell counters and slots, and the output.
    pub fn generation_memory(&self) -> u64 {
        let cells = self.cells();
        [
            self.pixels.saturating_mul(8),
            cells.saturating_mul(10),
            cells.saturating_mul(u64::from(self.k)).saturating_mul(4),
            self.spill.saturating_mul(8),
            self.bytes(),
        ]
        .iter()
        .fold(0u64, |a, &b| a.saturating_add(b))
    }

    /// `Ok` when the record fits the format; `exact` says whether this is the size after
    /// tracing or a lower bound before.
    pub fn check(&self, exact: bool) -> Result<(), LimitError> {
        let bytes = self.bytes();
        if bytes > MAX_LUT_BYTES {
            return Err(LimitError::LutBytes {
                cols: self.cols,
                rows: self.rows,
                k: self.k,
                bytes,
                exact,
            });
        }
        Ok(())
    }
}

/// Checks the pixel counts of cameras given as `(name, width, height)`: each and all together
/// within [`MAX_PIXELS`]. Returns the pixels and image rows of all cameras.
pub fn check_pixels<'a>(
    cameras: impl IntoIterator<Item = (&'a str, u32, u32)>,
) -> Result<(u64, u64), LimitError> {
    let (mut pixels, mut rows) = (0u64, 0u64);
    for (name, width, height) in cameras {
        let n = u64::from(width) * u64::from(height);
        if n > MAX_PIXELS {
            return Err(LimitError::CameraPixels {
                camera: name.to_string(),
                width,
                height,
                pixels: n,
            });
        }
        pixels += n;
        rows += u64::from(height);
        if pixels > MAX_PIXELS {
            return Err(LimitError::TotalPixels { pixels });
        }
    }
    Ok((pixels, rows))
}

/// The smallest LUT `site` implies before its pixels are traced: `K` as given, or 1 (the
/// least a LUT with a mapping has), nothing spilled.
pub fn smallest_lut(site: &Site, k: Option<u16>) -> Result<LutSize, LimitError> {
    let (pixels, image_rows) = check_pixels(
        site.cameras
            .iter()
            .map(|c| (c.name.as_str(), c.width, c.height)),
    )?;
    Ok(LutSize {
        cols: site.grid.cols,
        rows: site.grid.rows,
        cameras: site.cameras.len() as u64,
        pixels,
        image_rows,
        k: k.unwrap_or(1).max(1),
        spill: 0,
        extras: 0,
        compact_blocks: 0,
    })
}

/// The checks before LUT generation starts: the pixels, and the smallest LUT the site
/// implies ([`smallest_lut`]) within [`MAX_LUT_BYTES`].
pub fn check_generation(site: &Site, k: Option<u16>) -> Result<LutSize, LimitError> {
    let size = smallest_lut(site, k)?;
    size.check(false)?;
    Ok(size)
}

/// [`check_generation`], then the estimated memory of generation against `available` bytes
/// (e.g. [`available_memory`]; `None` skips that check).
pub fn check_generation_memory(
    site: &Site,
    k: Option<u16>,
    available: Option<u64>,
) -> Result<LutSize, LimitError> {
    let size = check_generation(site, k)?;
    let needed = size.generation_memory();
    match available {
        Some(available) if needed > available => Err(LimitError::Memory {
            cols: size.cols,
            rows: size.rows,
            needed,
            available,
        }),
        _ => Ok(size),
    }
}

/// The exact size of the LUT record of traced `tables` on a `cols x rows` map, with `K` as
/// given or as the encoder chooses it (95% of the mappings), checked against
/// [`MAX_LUT_BYTES`]. Call it between tracing and encoding: it allocates one counter per
/// cell, the encoder's slots would take `K` per cell.
pub fn lut_size(
    cols: u32,
    rows: u32,
    tables: &[CameraTable],
    k: Option<u16>,
) -> Result<LutSize, LimitError> {
    let (pixels, image_rows) =
        check_pixels(tables.iter().map(|t| ("(traced)", t.width, t.height)))?;
    let cells = u64::from(cols) * u64::from(rows);
    let mut per_cell = vec![0u32; usize::try_from(cells).unwrap_or(usize::MAX)];
    let extra_cells = tables.iter().flat_map(|t| t.extra.iter().map(|&(_, c)| c));
    for c in tables
        .iter()
        .flat_map(|t| t.cells.iter().copied())
        .chain(extra_cells)
    {
        if let Some(n) = (c != NO_CELL)
            .then(|| per_cell.get_mut(c as usize))
            .flatten()
        {
            *n = n.saturating_add(1);
        }
    }
    let k = k.unwrap_or_else(|| choose_k(&per_cell, 0.95));
    let spill = per_cell
        .iter()
        .map(|&n| u64::from(n.saturating_sub(u32::from(k))))
        .sum();
    let size = LutSize {
        cols,
        rows,
        cameras: tables.len() as u64,
        pixels,
        image_rows,
        k,
        spill,
        extras: tables.iter().map(|t| t.extra.len() as u64).sum(),
        compact_blocks: freespace_luts::compact_block_bytes(tables, cols, rows),
    };
    size.check(true)?;
    Ok(size)
}

/// `MemAvailable` of `/proc/meminfo` in bytes, when the system tells it.
pub fn available_memory() -> Option<u64> {
    let text = std::fs::read_to_string("/proc/meminfo").ok()?;
    let line = text.lines().find(|l| l.starts_with("MemAvailable:"))?;
    let kib: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    kib.checked_mul(1024)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn size(cols: u32, rows: u32, pixels: u64, k: u16) -> LutSize {
        LutSize {
            cols,
            rows,
            cameras: 1,
            pixels,
            image_rows: 480,
            k,
            spill: 0,
            extras: 0,
            compact_blocks: 0,
        }
    }

    #[test]
    fn the_size_follows_the_layout_of_a_real_lut() {
        // The module example of freespace_luts (2 x 1 pixels on 2 x 1 cells, K = 1: 78 bytes)
        // with the compact `L_I` of its one row: a row offset (4 bytes) and one coded block
        // (36 bytes).
        let s = LutSize {
            cols: 2,
            rows: 1,
            cameras: 1,
            pixels: 2,
            image_rows: 1,
            k: 1,
            spill: 0,
            extras: 0,
            compact_blocks: 0,
        };
        assert_eq!(s.bytes(), 82);
        assert_eq!(
            LutSize {
                compact_blocks: 36,
                ..s
            }
            .bytes(),
            118
        );
        let table = CameraTable {
            width: 2,
            height: 1,
            threshold: 25,
            cells: vec![0, 1],
            extra: Vec::new(),
        };
        let enc = freespace_luts::encode(2, 1, std::slice::from_ref(&table), None).unwrap();
        let exact = lut_size(2, 1, &[table], None).unwrap();
        assert_eq!(exact.bytes(), enc.bytes.len() as u64);
    }

    #[test]
    fn huge_grids_and_cameras_name_the_limit() {
        // 46000 x 46000 cells (under 2^31): at least 3 bytes a cell even with K = 1.
        let e = size(46_000, 46_000, 307_200, 1).check(false).unwrap_err();
        assert!(matches!(e, LimitError::LutBytes { k: 1, .. }), "{e}");
        assert!(e.to_string().contains("4 GiB"), "{e}");
        assert!(e.to_string().contains("at least"), "{e}");
        // 20000 x 20000 fits with K = 1 but not with the K = 49 that asked 78 GB.
        assert!(size(20_000, 20_000, 307_200, 1).check(false).is_ok());
        assert!(size(20_000, 20_000, 307_200, 49).check(false).is_err());
        // A camera of 100000 x 100000 pixels.
        let e = check_pixels([("big", 100_000, 100_000)]).unwrap_err();
        assert_eq!(
            e.to_string(),
            "camera \"big\" has 100000x100000 = 10000000000 pixels, more than the LUT format's \
             limit of 4294967294 pixels"
        );
        // Cameras that fit one by one but not together.
        let e = check_pixels([("a", 60_000, 60_000), ("b", 60_000, 60_000)]).unwrap_err();
        assert!(matches!(e, LimitError::TotalPixels { .. }), "{e}");
        // Memory: a small LUT fits a small budget, a big one does not.
        let s = size(160, 120, 307_200, 4);
        assert!(s.generation_memory() < 10_000_000);
        assert!(s.generation_memory() > s.bytes());
    }
}
